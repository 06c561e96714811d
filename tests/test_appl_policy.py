"""APPL .policy files: written in the file's indices, read back, refused for another model, simulated."""

from pathlib import Path

import numpy as np
import pytest

from launch_scripts.cli import main
from nvp.errors import ModelFileError
from planning.formats.appl_policy import (
    ApplPolicy,
    PolicyIndex,
    read_appl_policy,
    to_file_terms,
    to_momdp_terms,
    write_appl_policy,
)
from planning.formats.cassandra import read_pomdp
from planning.formats.pomdpx import read_pomdpx_indexed
from planning.solver.full_vectors import full_vectors, policy_from_full_vectors
from planning.solver.point_based import Solver, SolverConfig
from planning.solver.simulate import simulate

TIGER = Path(__file__).parent / "fixtures" / "pomdp" / "tiger.pomdp"
ROVER = Path(__file__).parent / "data" / "rover_2x2_two_rocks.pomdpx"

# Tiger's policy as APPL writes it (element and attribute names of APPL's AlphaPlanePoolSet::writeToFile),
# hand-written: listen (0) unless sure, open the left door (1) when the tiger is surely right; one vector sparse.
HAND = """<?xml version="1.0" encoding="ISO-8859-1"?>
<Policy version="0.1" type="value" model="tiger.pomdp"
 xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="policyx.xsd">
<AlphaVector vectorLength="2" numObsValue="1" numVectors="4">
<Vector action="0" obsValue="0">19.37 19.37 </Vector>
<Vector action="1" obsValue="0">-81.6 28.4 </Vector>
<Vector action="2" obsValue="0">28.4 -81.6 </Vector>
<SparseVector action="0" obsValue="0"><Entry>0 10.0</Entry></SparseVector>
</AlphaVector> </Policy>
"""


def _problem(path):
    if path.suffix == ".pomdpx":
        model, index = read_pomdpx_indexed(path)
        return model, PolicyIndex.from_file_index(index)
    model = read_pomdp(path).to_momdp()
    return model, PolicyIndex.identity(model)


def _solved(model):
    return Solver(model, SolverConfig(target_gap=0.05, time_limit_s=3.0)).solve().policy


@pytest.mark.parametrize("path", [TIGER, ROVER], ids=["tiger", "rover"])
def test_write_read_round_trip_and_same_simulated_returns(path, tmp_path):
    model, index = _problem(path)
    policy = _solved(model)
    vectors, xs, actions = full_vectors(policy)
    rng = np.random.default_rng(0)
    for x in range(model.n_x):  # the full vectors are the policy's value function
        b = rng.dirichlet(np.ones(model.n_y))
        best = max(v @ b for v, xx in zip(vectors, xs) if xx == x)
        assert best == pytest.approx(policy.value(x, b), abs=1e-9)
    out = write_appl_policy(to_file_terms(model, index, vectors, xs, actions, path.name), tmp_path / "p.policy")
    appl = read_appl_policy(out)
    assert appl.num_obs_value == index.num_obs_value and appl.model == path.name
    back, bxs, bacts = to_momdp_terms(appl, model, index, out)
    order = np.lexsort((actions, xs))
    border = np.lexsort((bacts, bxs))
    np.testing.assert_array_equal(back[border], vectors[order])  # exact: values are written as repr
    np.testing.assert_array_equal(bxs[border], xs[order])
    np.testing.assert_array_equal(bacts[border], actions[order])
    # the file's actions are the file's (the rover's split actions map back to the 7 file actions)
    assert appl.actions.max() < index.n_file_actions
    read_back = policy_from_full_vectors(model, back, bxs, bacts)
    a = simulate(model, policy, 300, seed=3)
    b = simulate(model, read_back, 300, seed=3)
    np.testing.assert_allclose(b.returns, a.returns, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b.steps, a.steps)


def test_absorbing_values_get_a_zero_vector_so_every_observed_value_has_one(tmp_path):
    model, index = _problem(ROVER)
    assert index.num_obs_value > model.n_x  # the rover's cells off the grid's edge are absorbing
    appl = to_file_terms(model, index, *full_vectors(_solved(model)))
    assert set(appl.obs_values) == set(range(index.num_obs_value))
    rest = ~np.isin(appl.obs_values, index.x_index)
    assert np.all(appl.vectors[rest] == 0)


def test_hand_written_appl_policy_is_read_and_simulated(tmp_path, capsys):
    path = tmp_path / "tiger.policy"
    path.write_text(HAND)
    appl = read_appl_policy(path)
    assert appl.vectors.shape == (4, 2) and list(appl.actions) == [0, 1, 2, 0]
    np.testing.assert_array_equal(appl.vectors[3], [10.0, 0.0])
    model, index = _problem(TIGER)
    vectors, xs, actions = to_momdp_terms(appl, model, index, path)
    pol = policy_from_full_vectors(model, vectors, xs, actions)
    assert pol.action(0, [0.5, 0.5]) == 0 and pol.action(0, [0.0, 1.0]) == 1 and pol.action(0, [1.0, 0.0]) == 2
    args = ["solve", "--evaluate", str(path), str(TIGER), "--simulate", "200", "--seed", "1", "--json"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert '"episodes": 200' in out and '"alpha_vectors": 4' in out


def test_nvp_solve_writes_and_evaluates_an_appl_policy(tmp_path, capsys):
    out = tmp_path / "rover.policy"
    assert main(["solve", str(ROVER), "--time-limit", "3", "--policy-out", str(out), "--quiet", "--json"]) == 0
    capsys.readouterr()
    assert out.read_text().startswith('<?xml version="1.0" encoding="ISO-8859-1"?>\n<Policy version="0.1"')
    assert main(["solve", "--evaluate", str(out), str(ROVER), "--simulate", "100", "--json"]) == 0
    assert '"mean_return"' in capsys.readouterr().out


def _bad(text):
    return HAND.replace(*text)


BAD = {
    "not_xml": ("<Policy", "<Policy <"),
    "root": ("<Policy version", "<Plan version"),
    "type": ('type="value"', 'type="action"'),
    "short_vector": ("19.37 19.37 ", "19.37 "),
    "vector_count": ('numVectors="4"', 'numVectors="5"'),
    "obs_value_range": ('action="1" obsValue="0"', 'action="1" obsValue="1"'),
    "not_number": ("-81.6 28.4", "-81.6 abc"),
    "sparse_index": ("<Entry>0 10.0</Entry>", "<Entry>7 10.0</Entry>"),
    "wrong_length": ('vectorLength="2"', 'vectorLength="3"'),  # consistent rows below, for another model
    "wrong_obs_values": ('numObsValue="1"', 'numObsValue="2"'),
    "action_out_of_range": ('action="2" obsValue', 'action="3" obsValue'),
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_bad_policy_files_are_one_line_and_exit_2(kind, tmp_path, capsys):
    text = _bad(BAD[kind])
    if kind == "wrong_length":
        text = text.replace("19.37 19.37 ", "19.37 19.37 1 ").replace("-81.6 28.4 ", "-81.6 28.4 1 ")
        text = text.replace("28.4 -81.6 ", "28.4 -81.6 1 ")
    path = tmp_path / "bad.policy"
    path.write_text(text)
    assert main(["solve", "--evaluate", str(path), str(TIGER), "--simulate", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0], err


def test_policy_for_another_model_names_what_does_not_match(tmp_path):
    model, index = _problem(ROVER)
    tiger = ApplPolicy(np.zeros((1, 2)), np.zeros(1, np.int64), np.zeros(1, np.int64), 1)
    with pytest.raises(ModelFileError, match="2 entries but the model has 4 hidden states"):
        to_momdp_terms(tiger, model, index, "t.policy")
    empty_x = ApplPolicy(np.zeros((1, 4)), np.zeros(1, np.int64), np.zeros(1, np.int64), index.num_obs_value)
    with pytest.raises(ModelFileError, match="no vector for observed value"):
        to_momdp_terms(empty_x, model, index, "r.policy")
