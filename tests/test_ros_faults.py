"""The fault specification parser and the injector's draws (pure Python; no rclpy needed)."""

import numpy as np
import pytest

from nvp.errors import InputError
from robot.ros.faults import FAULTS, FaultInjector, corrupt_cloud, offset_positions, parse_faults


def test_a_spec_parses_rates_values_ranges_and_probabilities():
    spec = parse_faults("drop_cloud:0.2, delay_cloud:0.1-0.5,stall_joint_states:2.0@0.3,arm_ignore,clock_drift:-1.5")
    assert [f.name for f in spec.faults] == [
        "drop_cloud",
        "delay_cloud",
        "stall_joint_states",
        "arm_ignore",
        "clock_drift",
    ]
    drop, delay, stall, ignore, drift = spec.faults
    assert (drop.value, drop.probability) == (0.2, 1.0)
    assert (delay.value, delay.high) == (0.1, 0.5)
    assert (stall.value, stall.probability) == (2.0, 0.3)
    assert ignore.value == 1.0  # a rate fault without a value strikes every time
    assert drift.value == -1.5
    assert parse_faults(spec.text()) == spec  # the text round-trips (what the demo forwards)
    assert not parse_faults("") and not parse_faults(" , ")


@pytest.mark.parametrize(
    "spec, words",
    [
        ("drop_clod:0.2", "unknown fault 'drop_clod'"),
        ("drop_cloud:1.5", "between 0 and 1"),
        ("drop_cloud:x", "must be a number"),
        ("drop_cloud:0.1@0.5", "not @P"),
        ("stall_joint_states:2@2", "between 0 and 1"),
        ("delay_pose:0.5-0.1", "LOW ≤ HIGH"),
        ("stall_joint_states:-1", "≥ 0"),
        ("arm_stop:1.0", "[0, 1)"),
        ("drop_pose,drop_pose:0.5", "given twice"),
        ("clock_drift:nan", "finite"),
    ],
)
def test_a_bad_spec_is_one_line_naming_the_item(spec, words):
    with pytest.raises(InputError) as err:
        parse_faults(spec)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_the_injector_strikes_at_the_rate_given_with_its_seed_and_counts():
    spec = parse_faults("drop_cloud:0.25,stall_joint_states:1.0@0.5,arm_ignore:0")
    a, b = FaultInjector(spec, seed=3), FaultInjector(spec, seed=3)
    draws = [a.strikes("drop_cloud") is not None for _ in range(4000)]
    assert draws == [b.strikes("drop_cloud") is not None for _ in range(4000)]  # seeded
    assert 0.22 < np.mean(draws) < 0.28 and a.counts["drop_cloud"] == sum(draws)
    assert 0.45 < np.mean([a.strikes("stall_joint_states") is not None for _ in range(2000)]) < 0.55
    assert a.strikes("arm_ignore") is None and a.strikes("nan_joint") is None  # rate 0; not in the spec
    assert a.clock_offset_ns() == 0 and FaultInjector(parse_faults("clock_drift:0.25")).clock_offset_ns() == 250_000_000
    drifting = FaultInjector(parse_faults("clock_drift:0.25,clock_rate:-0.01"))
    assert drifting.clock_offset_ns(0.0) == 250_000_000 and drifting.clock_offset_ns(10.0) == 150_000_000
    assert drifting.counts["clock_drift"] == drifting.counts["clock_rate"] == 2  # per capture stamped off
    r = FaultInjector(parse_faults("delay_cloud:0.1-0.3"))
    delays = [r.delay(r.spec.faults[0]) for _ in range(200)]
    assert 0.1 <= min(delays) < 0.15 and 0.25 < max(delays) <= 0.3


def test_corrupted_clouds_and_offset_motions():
    pts = np.random.default_rng(0).uniform(-1, 1, (50, 3))
    nan = corrupt_cloud("nan_cloud", pts, 10)
    assert np.isnan(nan).any() and np.isinf(nan).any() and nan.shape == pts.shape
    assert corrupt_cloud("empty_cloud", pts, 10).shape == (0, 3)
    big = corrupt_cloud("big_cloud", pts, 1001)
    assert big.shape == (1001, 3)
    np.testing.assert_array_equal(corrupt_cloud("frame_cloud", pts, 10), pts)
    P = np.zeros((5, 3))
    lo, hi = np.full(3, -1.0), np.full(3, 1.0)
    out = offset_positions(P, 0.1, lo, hi)
    np.testing.assert_allclose(out[:, 0], [0, 0.025, 0.05, 0.075, 0.1])
    np.testing.assert_array_equal(out[:, 1:], 0)
    near = offset_positions(np.full((2, 3), 0.95), 0.1, lo, hi)  # no room above: it goes below
    np.testing.assert_allclose(near[:, 0], [0.95, 0.85])


def test_every_fault_is_documented():
    from pathlib import Path

    doc = (Path(__file__).resolve().parent.parent / "docs" / "ros.md").read_text()
    missing = [name for name in FAULTS if f"`{name}" not in doc]
    assert not missing, f"docs/ros.md does not describe {missing}"
