"""The planning-step benchmark's verdict is computed from the steps it measured."""

from bench.bench_planning import step_line


def test_a_step_over_one_second_cpu_or_wall_fails_the_target():
    fast = [0.05, 0.1, 0.2, 0.3]
    assert step_line("joint", fast, fast).endswith("| 0 / 0 | met |")
    assert step_line("joint", fast + [1.2], fast + [0.9]).endswith("| 1 / 0 | **not met** |")
    assert step_line("joint", fast + [0.9], fast + [1.01]).endswith("| 0 / 1 | **not met** |")
    assert "| joint | 5 | 0.200 / " in step_line("joint", fast + [0.9], fast + [0.9])
