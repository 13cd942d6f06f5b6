"""The N-room building generator: problem files load, decompose and solve."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from agrefine.problem.decomposition import check_decomposition
from agrefine.problem import load_problem, problem_from_dict
from agrefine.solve import solve_problem
from agrefine_sim import generate
from agrefine_sim.generate import building_layout, building_plan, building_problem, main

CONFIG = Path(__file__).resolve().parents[2] / "config"


def test_eight_rooms_repeat_config_layout():
    ref = yaml.safe_load(open(CONFIG / "building8.yaml"))
    got = building_layout(8, mixing="periodic")
    for key, value in ref["system"]["params"].items():
        assert got[key] == value, key
    assert building_plan(8) == ref["plan"]


@pytest.mark.parametrize("rooms", [4, 8, 10, 16, 64])
def test_generated_problem_loads_and_partitions(rooms, tmp_path):
    path = tmp_path / f"b{rooms}.yaml"
    assert main(["building", "--rooms", str(rooms), "--style", "columns", "-o", str(path)]) == 0
    prob = load_problem(path)
    assert prob.system.n == rooms and prob.system.p == rooms
    assert len(prob.plan) == 5 and np.all(prob.plan[0].lo == 28) and np.all(prob.plan[0].hi == 30)
    check_decomposition(prob.subsystems, prob.system.states, prob.system.inputs)
    ctrl = np.sort(np.concatenate([s.controlled for s in prob.subsystems]))
    inputs = np.sort(np.concatenate([s.inputs for s in prob.subsystems]))
    assert np.array_equal(ctrl, np.arange(rooms)) and np.array_equal(inputs, np.arange(rooms))
    for s in prob.subsystems:
        assert s.controlled.size == 2 and s.inputs.size == 2
        assert np.intersect1d(s.controlled, s.observed).size == 0
    # Gradient left to right in the final cell: never warmer to the right.
    final = prob.plan[-1].lo
    assert np.all(np.diff(final[::2]) <= 0) and np.all(np.diff(final[1::2]) <= 0)
    # End columns have 2 exterior walls, the others 1.
    ext = prob.system.params["exterior_walls"]
    assert ext[0] == ext[1] == ext[-1] == ext[-2] == 2 and np.all(ext[2:-2] == 1)


def test_generated_settings_are_the_defaults():
    from agrefine.problem.settings import ReachSettings, RefinementSettings

    prob = problem_from_dict(building_problem(8))
    assert prob.reach == ReachSettings() and prob.refinement == RefinementSettings()
    tube = problem_from_dict(building_problem(8, operator="tube", max_depth=3))
    assert (tube.reach.operator, tube.refinement.max_depth) == ("tube", 3)


@pytest.mark.parametrize("rooms", [8, 16])
def test_generated_column_building_solves(rooms):
    prob = problem_from_dict(building_problem(rooms, style="columns"))
    out = solve_problem(prob)
    assert [r.status for r in out["results"]] == ["solved"] * (rooms // 2)
    assert out["composed"] is not None and out["guaranteed_region"]["count"] > 0


def test_blocks_of_eight_rooms_are_exactly_building8(tmp_path):
    path = tmp_path / "b8.yaml"
    assert main(["building", "--rooms", "8", "-o", str(path)]) == 0
    got, ref = load_problem(path), load_problem(CONFIG / "building8.yaml")
    assert got.plan == ref.plan
    assert [(s.controlled.tolist(), s.observed.tolist(), s.inputs.tolist(), s.input_values.tolist())
            for s in got.subsystems] == [(s.controlled.tolist(), s.observed.tolist(), s.inputs.tolist(),
                                          s.input_values.tolist()) for s in ref.subsystems]
    rng = np.random.default_rng(0)
    x, u = rng.uniform(20, 30, (16, 8)), -rng.random((16, 8))
    w = ref.w_lo + (ref.w_hi - ref.w_lo) * rng.random((16, 4))
    assert np.allclose(got.system.rhs(x, u, w), ref.system.rhs(x, u, w), rtol=0, atol=1e-15)


@pytest.mark.parametrize("rooms", [16, 32])
def test_generated_block_building_solves_with_a_guaranteed_region(rooms):
    prob = problem_from_dict(building_problem(rooms, operator="tube"))
    out = solve_problem(prob)
    assert [r.status for r in out["results"]] == ["solved"] * (5 * rooms // 8)
    region = out["guaranteed_region"]
    assert region["count"] > 0 and region["volume_fraction"] > 0


@pytest.mark.parametrize("argv", [["building", "--rooms", "7"], ["building", "--rooms", "2"],
                                  ["building"], [], ["building", "--rooms", "8", "--input-values", "0"]])
def test_user_errors_exit_2(argv, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err


def test_stdout_is_a_problem(capsys):
    assert main(["building", "--rooms", "6"]) == 0
    doc = yaml.safe_load(capsys.readouterr().out)
    assert problem_from_dict(doc).name == "building6"


def test_cli_entry_point():
    from agrefine.cli import _plugins
    assert _plugins()["generate"].load() is generate.main


def test_bad_values_raise():
    with pytest.raises(ValueError):
        building_layout(9)
    with pytest.raises(ValueError):
        building_layout(8, mixing="mixed")
