"""reach.method: auto picks the tightest method the model supports; every method is checked at load."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from test_reach import toy

from agrefine.errors import ProblemError
from agrefine.reach.checks import probe_boxes
from agrefine.obligations import make_reach
from agrefine.reach import make_method, reach_method
from agrefine.problem import load_problem
from agrefine.refinement import Refiner
from agrefine.solve import solve_problem
from agrefine_sim.building_bounds import building_jacobian_bounds

CONFIG = Path(__file__).resolve().parents[2] / "config"


def with_method(problem, method, **reach):
    problem.reach = dataclasses.replace(problem.reach, method=method, **reach)
    return problem


def decisions(out):
    return [(r.name, r.status, r.refinement_sequence, r.valid_symbols, r.symbols) for r in out["results"]]


def test_auto_picks_monotone_on_the_building_and_keeps_every_figure():
    prob = with_method(load_problem(CONFIG / "building8.yaml"), "auto")
    assert reach_method(prob) == "monotone"
    out = solve_problem(prob)
    assert [r.evaluations for r in out["results"]] == [94, 224, 76, 61, 40]
    assert sum(r.cache_hits for r in out["results"]) == 87
    assert {r.reach_method for r in out["results"]} == {"monotone"}
    assert out["guaranteed_region"]["count"] == 32


def test_auto_names_what_is_missing_for_a_non_monotone_model_without_bounds():
    prob = with_method(toy("rotation"), "auto")
    with pytest.raises(ProblemError, match="not monotone on the domain .* and gives no Jacobian bounds"):
        make_method(prob)


def test_a_jacobian_method_needs_the_model_s_bounds():
    prob = with_method(load_problem(CONFIG / "building8.yaml"), "growth_bound")
    with pytest.raises(ProblemError, match="reach.method growth_bound: the model gives no Jacobian bounds"):
        make_method(prob)


def test_mixed_monotone_on_the_building_makes_the_monotone_decisions():
    """Same refinement sequences and valid sets; more evaluations (no ruling out by order)."""
    ref = solve_problem(load_problem(CONFIG / "building8.yaml"))
    prob = load_problem(CONFIG / "building8.yaml")
    prob.system = dataclasses.replace(prob.system,
                                      jacobian_bounds=building_jacobian_bounds(prob.raw["system"]["params"]))
    out = solve_problem(with_method(prob, "mixed_monotone"))
    assert decisions(out) == decisions(ref)
    assert {r.reach_method for r in out["results"]} == {"mixed_monotone"}
    assert sum(r.evaluations for r in out["results"]) > sum(r.evaluations for r in ref["results"])


def test_auto_picks_the_tighter_jacobian_method_for_the_robots():
    prob = load_problem(CONFIG / "robots3.yaml")
    assert prob.reach.method == "auto" and reach_method(prob) == "growth_bound"
    boxes = probe_boxes(prob)
    width = {m: np.sum(np.subtract(*make_method(with_method(prob, m))(*boxes)[::-1]))
             for m in ("mixed_monotone", "growth_bound")}
    assert width["growth_bound"] < width["mixed_monotone"]
    assert make_method(with_method(prob, "auto")).name == "growth_bound"
    with pytest.raises(ProblemError, match="reach.operator tube: needs the monotone method"):
        make_reach(with_method(prob, "auto", operator="tube"), prob.subsystem("R1"))


def test_the_integration_check_covers_the_jacobian_methods():
    prob = with_method(load_problem(CONFIG / "robots3.yaml"), "mixed_monotone", rk4_steps=1, margin=1e-6)
    with pytest.raises(ProblemError, match="rk4_steps 1 is too few for margin 1e-06 with mixed_monotone"):
        make_method(prob)


def test_searches_without_ruling_out_keep_the_exhaustive_valid_sets():
    """On the robots (non-monotone): ordered, guided and aimed evaluate fewer pairs, decide the same."""
    runs = {}
    for search in ("exhaustive", "ordered", "guided", "aimed"):
        prob = load_problem(CONFIG / "robots3.yaml")
        prob.refinement = dataclasses.replace(prob.refinement, input_search=search)
        runs[search] = Refiner(prob, prob.subsystem("R1")).run()
    ex = runs["exhaustive"]
    for search in ("ordered", "guided", "aimed"):
        r = runs[search]
        assert (r.refinement_sequence, r.valid_symbols) == (ex.refinement_sequence, ex.valid_symbols)
        assert r.evaluations < ex.evaluations
        for a, b in zip(r.steps, ex.steps):
            assert np.array_equal(a.lo[a.valid], b.lo[b.valid])
    assert all(np.array_equal(a.choice, b.choice) for a, b in zip(runs["ordered"].steps, ex.steps))
