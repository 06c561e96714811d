import json
from pathlib import Path

import pytest

from launch_scripts.cli import main

FIX = Path(__file__).parent / "fixtures" / "pomdp"


def test_solve_tiger_json(capsys):
    assert main(["solve", str(FIX / "tiger.pomdp"), "--json", "--time-limit", "10", "--target-gap", "0.01"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"lower_bound", "upper_bound", "time_s", "alpha_vectors"} <= set(out)
    assert out["lower_bound"] >= 19.3 and out["upper_bound"] >= out["lower_bound"]
    assert out["convention"] == "reward"


def test_cost_files_report_costs(capsys):
    assert main(["solve", str(FIX / "counts_rows.pomdp"), "--json", "--time-limit", "5"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["convention"] == "cost" and 0 <= out["lower_bound"] <= out["upper_bound"]


def test_default_export_and_solve_the_export(capsys, tmp_path):
    path = tmp_path / "default.pomdpx"
    assert (
        main(
            [
                "solve",
                "--default",
                "--model",
                "synthetic",
                "--viewpoints",
                "8",
                "--yaws",
                "3",
                "--export-pomdpx",
                str(path),
            ]
        )
        == 0
    )
    assert "synthetic" in capsys.readouterr().out and path.exists()
    assert main(["solve", str(path), "--time-limit", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["observed_states"] == 8 and out["hidden_states"] == 4 and out["lower_bound"] < 0


def test_default_problem_says_its_model_is_synthetic(capsys, tmp_path):
    pol = tmp_path / "p.npz"
    assert (
        main(
            [
                "solve",
                "--default",
                "--model",
                "synthetic",
                "--viewpoints",
                "8",
                "--yaws",
                "3",
                "--time-limit",
                "1",
                "--policy-out",
                str(pol),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "synthetic" in text and "reward = -cost" in text and pol.exists()
    lower = float(next(line.split()[-1] for line in text.splitlines() if line.startswith("lower bound")))
    upper = float(next(line.split()[-1] for line in text.splitlines() if line.startswith("upper bound")))
    assert lower <= upper < 0  # rewards are minus costs


@pytest.mark.parametrize(
    "argv",
    [
        ["solve"],
        ["solve", "nope.pomdp"],
        ["solve", str(FIX / "bad_row_sum.pomdp")],
        ["solve", str(FIX / "tiger.pomdp"), "--time-limit", "0"],
    ],
)
def test_bad_input_is_one_error_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("nvp solve: error:")


def test_simulate_prints_the_mean_return_beside_the_bounds(capsys):
    argv = ["solve", str(FIX / "tiger.pomdp"), "--time-limit", "2", "--target-gap", "0.01", "--simulate", "800"]
    assert main([*argv, "--seed", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    sim = out["simulation"]
    assert sim["episodes"] == 800 and sim["seed"] == 1 and sim["ci95"] > 0 and sim["overlaps_bounds"] is True
    assert out["lower_bound"] <= sim["mean_return"] + sim["ci95"]
    assert out["upper_bound"] >= sim["mean_return"] - sim["ci95"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "simulated" in text and "800 episodes, seed 0" in text and "overlaps [lower, upper]" in text


def test_simulated_costs_are_reported_as_costs(capsys):
    assert main(["solve", str(FIX / "counts_rows.pomdp"), "--time-limit", "2", "--simulate", "500", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["convention"] == "cost" and out["simulation"]["mean_return"] > 0  # costs are positive here
    assert out["simulation"]["overlaps_bounds"] is True


def test_simulate_needs_at_least_one_episode(capsys):
    assert main(["solve", str(FIX / "tiger.pomdp"), "--simulate", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--simulate" in err[0]


def test_appl_policy_out_and_evaluate_refuse_the_default_problem_and_mixed_use(tmp_path, capsys):
    base = ["solve", "--default", "--model", "synthetic", "--viewpoints", "8", "--yaws", "3"]
    assert main([*base, "--policy-out", str(tmp_path / "p.policy")]) == 2
    assert "--export-pomdpx" in capsys.readouterr().err
    tiger = str(FIX / "tiger.pomdp")
    assert main(["solve", "--evaluate", str(tmp_path / "p.policy"), tiger, "--policy-out", "x.npz"]) == 2
    assert main(["solve", "--evaluate", str(tmp_path / "missing.policy"), tiger]) == 2
    assert "no such policy file" in capsys.readouterr().err


def test_tiger_policy_out_dot_policy_is_appl_xml_and_evaluates_to_the_solved_simulation(tmp_path, capsys):
    out = tmp_path / "tiger.policy"
    tiger = str(FIX / "tiger.pomdp")
    args = ["solve", tiger, "--time-limit", "5", "--policy-out", str(out), "--simulate", "300", "--seed", "2", "--json"]
    assert main(args) == 0
    solved = json.loads(capsys.readouterr().out)["simulation"]
    assert '<AlphaVector vectorLength="2" numObsValue="1"' in out.read_text()
    assert main(["solve", "--evaluate", str(out), tiger, "--simulate", "300", "--seed", "2", "--json"]) == 0
    evaluated = json.loads(capsys.readouterr().out)["simulation"]
    assert evaluated["mean_return"] == pytest.approx(solved["mean_return"], abs=1e-9)
