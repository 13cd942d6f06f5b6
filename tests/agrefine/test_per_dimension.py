"""``refinement.input_search: per_dimension`` and the centralized 8-room problem (Table 1 (c)).

The search works on the input grid's axes (:class:`~agrefine.problem.input_grid.ProductGrid`); here:
the lazy grid indexes like the array it stands for, the search is sound and (on building8.yaml,
where the exhaustive search is affordable) misses no valid input, and the centralized problem
(5^8 inputs) solves within 10 000 evaluations, certifies and has no closed-loop violation.
"""
import copy
import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

from agrefine.certify import certify_controller
from agrefine.closed_loop import closed_loop
from agrefine.controller import LocalController
from agrefine.disturbances import SCENARIOS
from agrefine.errors import ProblemError
from agrefine.obligations import make_reach
from agrefine.problem import load_problem
from agrefine.problem.input_grid import ProductGrid, product_axes
from agrefine.refinement import Refiner
from agrefine.search import ReachCache, all_valid_inputs
from agrefine.solve import solve_problem
from agrefine.wire import controller_document

CONFIG = Path(__file__).resolve().parents[2] / "config"


def _with(problem, **settings):
    return dataclasses.replace(problem, refinement=dataclasses.replace(problem.refinement, **settings))


def test_product_grid_indexes_like_the_enumerated_grid():
    axes = [[-1.0, -0.5, 0.0], [2.0, 3.0], [5.0, 6.0, 7.0, 8.0]]
    full = np.array(list(itertools.product(*axes)))
    grid = ProductGrid(axes)
    assert grid.shape == full.shape and len(grid) == 24
    assert np.array_equal(np.asarray(grid), full)
    rows = np.array([0, 5, 23, -1, 11])
    assert np.array_equal(grid[rows], full[rows]) and np.array_equal(grid[7], full[7])
    assert np.array_equal(grid.flat(grid.multi(np.arange(24))), np.arange(24))
    with pytest.raises(IndexError):
        grid[24]
    assert [list(a) for a in product_axes(full)] == axes
    assert product_axes(full[::-1]) is not None and product_axes(full[[1, 0] + list(range(2, 24))]) is None


@pytest.fixture(scope="module")
def central():
    return load_problem(CONFIG / "building8_centralized.yaml")


def test_the_centralized_grid_is_never_enumerated(central, monkeypatch):
    """5^8 inputs are kept as axes; solving decodes only the rows it evaluates."""
    sub = central.subsystems[0]
    assert isinstance(sub.input_values, ProductGrid) and sub.input_values.shape == (5 ** 8, 8)

    def enumerate_(*args, **kwargs):
        raise AssertionError("the input grid was enumerated")

    monkeypatch.setattr(ProductGrid, "__array__", enumerate_)
    res = Refiner(_with(central, max_depth=1), sub).run()  # fails at depth 1: no (390 625, 8) array either
    assert res.status == "failed" and res.evaluations > 0
    doc = controller_document(res)
    assert doc["subsystem"]["input_values"] == {"per_dimension": [np.linspace(-1, 0, 5).tolist()] * 8}


def test_per_dimension_needs_a_product_grid_in_grid_order(building8):
    problem = _with(building8, input_search="per_dimension")
    sub = dataclasses.replace(problem.subsystems[0])
    sub.input_values = sub.input_values[np.argsort(np.abs(sub.input_values).sum(axis=1), kind="stable")]
    with pytest.raises(ProblemError, match="per_dimension: needs the input values as a product grid"):
        Refiner(problem, sub).run()


def test_per_dimension_on_building8_is_sound_and_misses_no_valid_input(building8, solved8):
    """Against the exhaustive search at every ValidSets call (344 symbol searches): every chosen input
    is valid and no symbol the exhaustive search finds valid is missed; so the partitions and valid
    sets are the guided search's, in fewer evaluations (445 instead of 495); every entry certifies."""
    problem = _with(building8, input_search="per_dimension")
    counts = {"calls": 0, "symbols": 0, "missed": 0}
    results = []
    for sub, guided in zip(problem.subsystems, solved8["results"]):
        ref = Refiner(problem, sub)
        search, reach = ref.search, make_reach(problem, sub)

        def checked(part, todo, target, search=search, reach=reach):
            choice, hits = search(part, todo, target)
            fresh = copy.copy(part)
            fresh.cache = ReachCache(part.cell.dim)
            sets, _ = all_valid_inputs(reach, problem.plan, fresh, todo, target)
            chosen = np.flatnonzero(choice >= 0)
            assert np.all(sets[chosen, choice[chosen]]), "a chosen input is not valid"
            counts["calls"] += 1
            counts["symbols"] += todo.size
            counts["missed"] += int((sets.any(axis=1) & (choice < 0)).sum())
            return choice, hits

        ref.search = checked
        res = ref.run()
        results.append(res)
        assert res.status == "solved"
        for mine, theirs in zip(res.steps, guided.steps):
            assert np.array_equal(mine.lo, theirs.lo) and np.array_equal(mine.valid, theirs.valid)
        cert = certify_controller(problem, LocalController.from_result(res))
        assert cert.ok and cert.checked > 0, cert.failures[:3]
    assert counts == {"calls": 59, "symbols": 344, "missed": 0}
    assert sum(r.evaluations for r in results) == 445 < sum(r.evaluations for r in solved8["results"]) == 495


@pytest.fixture(scope="module")
def central_solved(central):
    out = solve_problem(central)
    assert out["composed"] is not None, out["composition_error"]
    return out


def test_the_centralized_problem_solves_within_10000_evaluations_and_certifies(central, central_solved):
    (res,) = central_solved["results"]
    assert res.status == "solved"
    assert res.evaluations == 8021 <= 10_000  # deterministic: a decision count, not a timing
    assert res.refinement_sequence == [3, 3, 3, 2, 3, 2, 2, 2, 1, 1, 1, 0]
    cert = certify_controller(central, central_solved["controllers"][0])
    assert cert.ok and cert.checked == sum(int(p.valid.sum()) for p in res.steps) == 740, cert.failures[:3]
    # The guaranteed region: 1/64 of σ⁰, 16 times the compositional 1/1024.
    region, fraction = central_solved["composed"].guaranteed_region()
    assert fraction == pytest.approx(1 / 64)


def test_the_centralized_controller_has_no_closed_loop_violation(central, central_solved):
    """Random and adversarial (vertex, switching, bounds) disturbances, fine integration."""
    res = closed_loop(central, central_solved["composed"], runs=300, seed=5, pieces=20, substeps=6)
    assert set(res["scenarios"]) == set(SCENARIOS)
    assert res["violations"] == 0 and res["outside_guarantee"] == 0 and res["worst_margin"] >= 0


def test_the_overshoot_split_checks_the_symbols_per_step_when_splitting(central, monkeypatch):
    """The loader cannot bound ``split_dims: overshoot`` by ``split^(d·max_depth)`` (2^32 here), so a split
    beyond the bound ends the run failed, naming it."""
    import agrefine.refinement as refinement
    monkeypatch.setattr(refinement, "MAX_SYMBOLS_PER_STEP", 100)
    res = Refiner(central, central.subsystems[0]).run()
    assert res.status == "failed" and "symbols, more than 100" in res.reason
    assert all(p.size <= 100 for p in res.steps)
