import xml.etree.ElementTree as ET

import numpy as np
import pytest

from nvp.errors import ModelFileError
from planning.formats.pomdpx import read_pomdpx, write_pomdpx
from planning.model.hypotheses import HypothesisConfig
from planning.model.problem import ProblemConfig, default_problem
from planning.solver.point_based import SolverConfig, solve


@pytest.fixture(scope="module")
def small():
    return default_problem(config=ProblemConfig(n_viewpoints=8, hypotheses=HypothesisConfig(n_yaw=3)))


def test_pomdpx_is_well_formed_with_the_right_sizes(small, tmp_path):
    path = write_pomdpx(small, tmp_path / "p.pomdpx")
    root = ET.parse(path).getroot()
    assert root.tag == "pomdpx" and float(root.findtext("Discount")) == pytest.approx(0.99)
    svars = root.findall("Variable/StateVar")
    assert [s.attrib["fullyObs"] for s in svars] == ["true", "false"]
    assert len(svars[0].findtext("ValueEnum").split()) == 8 + 1  # viewpoints + terminal
    assert len(svars[1].findtext("ValueEnum").split()) == 4  # hypotheses
    assert len(root.findtext("Variable/ObsVar/ValueEnum").split()) == small.n_observations
    assert len(root.findtext("Variable/ActionVar/ValueEnum").split()) == 8 + 4
    assert root.find("Variable/RewardVar") is not None
    # Observation tables carry h itself, rewards are −costs.
    obs_entries = root.findall("ObsFunction/CondProb/Parameter/Entry")
    first = np.array(obs_entries[0].findtext("ProbTable").split(), float).reshape(4, -1)
    np.testing.assert_allclose(first, small.h[0], rtol=1e-9)
    values = [float(e.findtext("ValueTable").split()[0]) for e in root.findall("RewardFunction/Func/Parameter/Entry")]
    assert max(values) <= 0.0 and min(values) == pytest.approx(-small.decision_cost.max())


def test_round_trip_gives_the_same_model_and_value(small, tmp_path):
    path = write_pomdpx(small, tmp_path / "p.pomdpx")
    back = read_pomdpx(path)
    direct = small.to_momdp()
    assert (back.n_x, back.n_y, back.n_a, back.n_z) == (direct.n_x, direct.n_y, direct.n_a, direct.n_z)
    np.testing.assert_allclose(back.reward, direct.reward, atol=1e-9)
    np.testing.assert_array_equal(back.next_x, direct.next_x)
    np.testing.assert_allclose(back.observation[:8], direct.observation[:8], rtol=1e-9)
    np.testing.assert_allclose(back.initial_x, direct.initial_x)
    cfg = SolverConfig(max_trials=5, time_limit_s=60)
    a, b = solve(back, cfg), solve(direct, cfg)
    assert a.lower_bound == pytest.approx(b.lower_bound, abs=1e-6)
    assert a.upper_bound == pytest.approx(b.upper_bound, abs=1e-6)


def test_masked_moves_are_penalised_dead_ends(small, tmp_path):
    mask = np.ones(8, bool)
    mask[[2, 5]] = False
    path = write_pomdpx(small.with_mask(mask), tmp_path / "m.pomdpx")
    back = read_pomdpx(path)
    assert np.all(back.next_x[:, 2] == -1)
    assert back.reward[0, 2, 0] < -1000
    res = solve(back, SolverConfig(max_trials=5))
    pol = res.policy
    for x in range(8):
        assert pol.action(x, small.prior) not in (2, 5)


def test_malformed_pomdpx(tmp_path):
    bad = tmp_path / "bad.pomdpx"
    bad.write_text("<pomdpx><Discount>0.9</Discount>")
    with pytest.raises(ModelFileError, match="cannot parse"):
        read_pomdpx(bad)
    bad.write_text(
        "<pomdpx><Discount>0.9</Discount><Variable><StateVar vnamePrev='a' vnameCurr='b'>"
        "<NumValues>2</NumValues></StateVar><StateVar vnamePrev='c' vnameCurr='d'><NumValues>2</NumValues>"
        "</StateVar><ObsVar vname='o'><NumValues>2</NumValues></ObsVar><ActionVar vname='u'>"
        "<NumValues>2</NumValues></ActionVar></Variable></pomdpx>"
    )
    with pytest.raises(ModelFileError, match="one hidden"):
        read_pomdpx(bad)
