"""Lasso plans (a prefix, then a cycle for ever): the plan, the loader, the cycle's greatest fixed point,
controller documents of schema 3, certification of the closure, and closed loops that never end."""
import copy
import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from toy_models import doubling_problem

from agrefine.boxes import Box, BoxUnion
from agrefine.certify import certify_controller
from agrefine.closed_loop import closed_loop
from agrefine.controller import LocalController
from agrefine.errors import ControllerFileError, OutsideGuarantee, ProblemError
from agrefine.obligations import make_reach, reach_ag2
from agrefine.plan import Plan
from agrefine.problem import load_problem, problem_from_dict
from agrefine.refinement import Refiner, refine
from agrefine.solve import solve_problem
from agrefine.wire import CONTROLLER_LASSO_SCHEMA, controller_document
from agrefine_sim.building_bounds import building_jacobian_bounds

CONFIG = Path(__file__).resolve().parents[2] / "config"

CELLS = [Box([c], [c + 1]) for c in range(4)]


def _doubling(plan, inputs=(-4.0, -3.5, -3.0, -2.5, -2.0, -1.5, -1.0), max_depth=6, w=(-0.1, 0.1), **refinement):
    """The doubling map ``x+ = 2x + u + w`` on [0, 4] (unit cells) with a lasso ``plan`` of cell indices."""
    d = doubling_problem([0, 1], inputs=inputs, max_depth=max_depth, w=w)
    d["inputs"] = {"lower": -4, "upper": 0}
    d["plan"] = {key: [[[c, c + 1]] for c in cells] for key, cells in plan.items()}
    d["refinement"].update(refinement)
    return problem_from_dict(d, source="doubling")


def test_a_plan_maps_steps_to_positions_and_positions_to_successors():
    finite = Plan(CELLS[:3])
    assert not finite.lasso and finite.horizon == 2 and list(finite.controlled) == [0, 1]
    assert finite.successor(1) == 2 and finite.cell_at(2) == CELLS[2]
    with pytest.raises(IndexError):
        finite.successor(2)
    with pytest.raises(IndexError):
        finite.position(3)
    lasso = Plan(CELLS, cycle_start=1)  # prefix [0, 1], cycle [1, 2], [2, 3], [3, 4]
    assert lasso.lasso and lasso.horizon is None and list(lasso.controlled) == [0, 1, 2, 3]
    assert [lasso.successor(j) for j in range(4)] == [1, 2, 3, 1]
    assert [lasso.position(k) for k in range(9)] == [0, 1, 2, 3, 1, 2, 3, 1, 2]
    assert lasso.steps_for(2) == 7 and list(lasso.cycle_positions) == [1, 2, 3]
    invariance = Plan(CELLS[1:2], cycle_start=0)
    assert [invariance.position(k) for k in (0, 1, 100)] == [0, 0, 0] and invariance.successor(0) == 0
    for plan in (finite, lasso, invariance):
        assert Plan.from_document(json.loads(json.dumps(plan.document()))) == plan
    assert finite != Plan(CELLS[:3], cycle_start=2) and lasso != Plan(CELLS, cycle_start=2)


@pytest.mark.parametrize("plan, message", [
    ({"cycle": []}, "plan.cycle: expected a list of at least one cell (repeated forever)"),
    ({"prefix": [[[0, 1]]]}, "plan.cycle: expected a list of at least one cell (repeated forever)"),
    ({"prefix": "cell", "cycle": [[[0, 1]]]}, "plan.prefix: expected a list of cells"),
    ({"cycle": [[[0, 1]]], "loop": 1}, "plan: unknown key 'loop' (allowed: cycle, prefix)"),
    ({"cycle": [[[0, 0.5]]]}, "plan.cycle[0].x: [0, 0.5] is not a cell of the grid"),
    ({"prefix": [[[0, 1]]] * 999, "cycle": [[[0, 1]]] * 2}, "plan: 999 + 2 cells, more than 1000"),
])
def test_malformed_lasso_plans_are_refused_with_one_line(plan, message):
    d = doubling_problem([0, 1])
    d["plan"] = plan
    with pytest.raises(ProblemError) as err:
        problem_from_dict(d, source="doubling")
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def _greatest_fixed_point(problem, name, position_symbols):
    """An independent greatest fixed point of the cycle on given partitions: every symbol under every
    input of a fresh exact operator (no cache, no pruning), then the valid sets shrunk until stable.

    position_symbols: ``{position: (lo, hi)}`` of the cycle. Returns ``{position: valid (N,) bool}``."""
    plan, sub = problem.plan, problem.subsystem(name)
    reach = make_reach(problem, sub, operator="exact")
    inputs = np.asarray(sub.input_values)
    ok = {}
    for j, (lo, hi) in position_symbols.items():
        rl, rh = reach(plan[j], np.repeat(lo, len(inputs), 0), np.repeat(hi, len(inputs), 0),
                       np.tile(inputs, (len(lo), 1)))
        ok[j] = reach_ag2(sub, plan.next_cell(j), rl, rh)
    valid = {j: np.ones(len(lo), bool) for j, (lo, _) in position_symbols.items()}
    while True:
        new = {}
        for j, (lo, hi) in position_symbols.items():
            nxt = plan.successor(j)
            n_lo, n_hi = position_symbols[nxt]
            target = BoxUnion(n_lo[valid[nxt]], n_hi[valid[nxt]])
            l2, h2, empty = ok[j]
            fits = (~empty & target.contains(l2, h2)).reshape(len(lo), len(inputs))
            new[j] = valid[j] & fits.any(axis=1)
        if all((new[j] == valid[j]).all() for j in valid):
            return valid
        valid = new


@pytest.mark.parametrize("search", ["exhaustive", "ordered", "guided", "aimed"])
def test_the_cycle_fixed_point_is_the_greatest_one_found_independently(search):
    # Invariance of [1, 2] for the expanding doubling map with u in {-4, -3.5, …, -1}, |w| ≤ 0.1: the points
    # that can be held are [1.1, 2] (derived by hand: x+ = 2x + u + w ≥ 2x - 1.1 is below 1 for x < 1.05,
    # and below 1.1 for x < 1.1; every x in [1.1, 2] has a u placing [2x + u - 0.1, 2x + u + 0.1] in
    # [1.1, 2], e.g. x = 2 with u = -2.5 in [1.4, 1.6]); no valid symbol may reach below 1.1.
    problem = _doubling({"cycle": [1]}, input_search=search)
    res = refine(problem, "A")
    assert res.status == "solved" and res.fixed_point_passes >= 2 and res.refinement_sequence == [0, 0, 0]
    part = res.steps[0]
    valid = _greatest_fixed_point(problem, "A", {0: (part.lo, part.hi)})[0]
    assert np.array_equal(valid, part.valid)  # the greatest fixed point of this partition, exactly
    v_lo, v_hi = part.lo[part.valid, 0], part.hi[part.valid, 0]
    assert v_lo.min() >= 1.1 and v_hi.max() <= 2  # sound: nothing outside the set that can be held
    assert np.isclose(v_lo.min(), 1.125) and v_hi.max() == 2  # all of it at the resolution 1/8 reached
    assert np.isclose((v_hi - v_lo).sum(), v_hi.max() - v_lo.min())  # one interval, no hole


def test_a_cycle_of_two_cells_and_a_prefix():
    # [2, 3] first, then [1, 2] and [2, 3] in turn for ever (by hand: from [1, 2] only x ≥ 1.55 reaches
    # [2, 3] under u ≥ -1; from [2, 3] only x ≤ 2.95 gets below 2 under u ≥ -4). Inputs 1/8 apart: the
    # image of a point, 0.2 wide, must fit in windows about 0.45 wide.
    problem = _doubling({"prefix": [2], "cycle": [1, 2]}, inputs=tuple(np.arange(-4, -0.99, 0.125)))
    res = refine(problem, "A")
    assert res.status == "solved"
    steps = {p.k: p for p in res.steps}
    valid = _greatest_fixed_point(problem, "A", {j: (steps[j].lo, steps[j].hi) for j in (1, 2)})
    assert all(np.array_equal(valid[j], steps[j].valid) for j in (1, 2))
    ctrl = LocalController.from_result(res)
    # every valid symbol of the prefix lands in the cycle's first valid set, each of the cycle in the next's
    assert certify_controller(problem, ctrl).ok
    x = np.array([steps[0].lo[steps[0].valid][0, 0] + 1e-3])
    for k in range(40):  # the true map under the worst disturbances, alternating
        assert problem.plan.cell_at(k).contains_point(x)
        x = 2 * x + ctrl.input(x, k) + (0.1 if k % 3 else -0.1)


def test_an_empty_fixed_point_fails_with_the_cycle_named():
    # With inputs a unit apart no interval of [1, 2] can be held (derived by hand in the docstring above).
    problem = _doubling({"cycle": [1]}, inputs=(-2.0, -1.0), max_depth=3)
    res = refine(problem, "A")
    assert res.status == "failed" and res.reason.startswith("cycle (steps 0…0): no valid symbol for any input")
    assert res.steps[0].valid.sum() == 0 and res.refinement_sequence == [0, 0, 0]


def test_a_proven_symbol_is_never_searched_again():
    # The fixed point of a refined partition contains the coarser one's: its valid symbols keep their input.
    problem = _doubling({"cycle": [1]})
    refiner = Refiner(problem, problem.subsystem("A"))
    proven, searched, overlap = set(), [], []
    search, fixed_point = refiner.search, refiner.fixed_point

    def spy(part, todo, target):
        ids = set(part.ids[todo].tolist())
        overlap.append(ids & proven)
        searched.append(ids)
        return search(part, todo, target)

    def recorded(new_ids=None):
        count = fixed_point(new_ids)
        part = refiner.steps[0]
        assert proven <= set(part.ids[part.valid].tolist())  # nothing proven is ever dropped
        proven.update(part.ids[part.valid].tolist())
        return count

    refiner.search, refiner.fixed_point = spy, recorded
    res = refiner.run()
    assert res.status == "solved" and len(searched) > 3 and proven
    assert all(not ids for ids in overlap)


@pytest.fixture(scope="module")
def comfort():
    problem = load_problem(CONFIG / "building8_comfort.yaml")
    out = solve_problem(problem)
    assert out["composed"] is not None, out["composition_error"]
    return problem, out


def test_the_comfort_building_holds_every_room_in_its_cell_for_ever(comfort):
    problem, out = comfort
    assert problem.plan.lasso and len(problem.plan.cycle) == 1
    for res in out["results"]:
        assert res.status == "solved" and res.fixed_point_passes >= 1
        assert res.valid_symbols[problem.plan.cycle_start] > 0
        cert = certify_controller(problem, LocalController.from_result(res))
        assert cert.ok, cert.failures[:3]
    assert out["guaranteed_region"]["volume_fraction"] > 0.5
    res = closed_loop(problem, out["composed"], runs=60, seed=3, steps=200)
    assert res["steps"] == 200 and res["violations"] == 0 and res["outside_guarantee"] == 0
    assert set(res["worst_margin_per_position"]) == set(range(len(problem.plan)))
    assert min(res["worst_margin_per_position"].values()) >= 0


def test_the_composed_controller_of_a_lasso_answers_at_any_step(comfort):
    problem, out = comfort
    composed = out["composed"]
    assert composed.steps is None
    x = (problem.plan[-1].lo + problem.plan[-1].hi) / 2
    u = composed.input(x, 10_000)  # the cycle's position, 10 000 periods on
    assert u.shape == (problem.system.p,) and np.all(u <= 0)
    with pytest.raises(OutsideGuarantee):
        composed.input(problem.plan[0].lo - 1, 0)


def test_lasso_controller_documents_have_schema_3_and_round_trip(comfort):
    problem, out = comfort
    doc = controller_document(out["results"][0])
    assert doc["schema"] == CONTROLLER_LASSO_SCHEMA and set(doc["plan"]) == {"prefix", "cycle"}
    assert len(doc["steps"]) == len(problem.plan)
    back = LocalController(json.loads(json.dumps(doc)))
    assert back.plan == problem.plan and len(back.steps) == len(problem.plan)
    broken = {**doc, "steps": doc["steps"][:-1]}
    with pytest.raises(ControllerFileError, match="steps for a plan of 6 cells"):
        LocalController(broken)
    finite = {**doc, "schema": "agrefine.controller/1"}  # a lasso plan needs schema 3
    with pytest.raises(ControllerFileError, match="plan: a agrefine.controller/1 document has a list of cells"):
        LocalController(finite)


def test_certify_catches_a_tampered_closure(comfort):
    problem, out = comfort
    res = next(r for r in out["results"] if r.name == "S3")
    doc = copy.deepcopy(controller_document(res))
    last = doc["steps"][-1]  # the cycle's one position: its entries must land in its own valid set
    # Shrink the cycle's valid set by dropping a valid symbol's input: the entries that relied on it fail.
    valid = [i for i, s in enumerate(last["symbols"]) if s["input"] is not None]
    assert certify_controller(problem, LocalController(doc)).ok
    for i in valid:
        last["symbols"][i]["input"] = None
    last["symbols"][valid[0]]["input"] = res.steps[-1].inputs[0].tolist()  # one entry left, aimed nowhere
    cert = certify_controller(problem, LocalController(doc))
    assert not cert.ok and any(f.startswith(f"step {len(problem.plan) - 1},") for f in cert.failures)
    assert "not inside V^5" in cert.failures[-1] or "RS^AG2" in cert.failures[-1]


@pytest.mark.parametrize("method", ["mixed_monotone", "growth_bound"])
def test_every_reach_method_holds_the_comfort_cell(method):
    problem = load_problem(CONFIG / "building8_comfort.yaml")
    problem.system = dataclasses.replace(problem.system,
                                         jacobian_bounds=building_jacobian_bounds(problem.raw["system"]["params"]))
    problem.reach = dataclasses.replace(problem.reach, method=method)
    res = refine(problem, "S3")
    assert res.status == "solved" and res.reach_method == method
    cert = certify_controller(problem, LocalController.from_result(res))
    assert cert.ok and cert.checked > 0


def test_the_refinement_of_a_finite_plan_is_unchanged_by_lasso_support(building8):
    # Finite plans keep their own last cell as the target and no fixed point (their decisions are checked
    # bit for bit by test_fast_paths.py); here: no pass is counted and the summary has no new key.
    res = refine(building8, "S5")
    assert res.fixed_point_passes == 0 and "fixed_point_passes" not in res.summary()
    assert list(itertools.islice(building8.plan.controlled, 10)) == [0, 1, 2, 3]


def test_the_robots_cross_the_room_then_park_in_formation_for_ever():
    problem = load_problem(CONFIG / "robots3_hold.yaml")
    out = solve_problem(problem)
    assert out["composed"] is not None, out["composition_error"]
    for res in out["results"]:
        assert res.status == "solved" and res.reach_method == "growth_bound"
        assert res.valid_symbols[problem.plan.cycle_start] > 0
        assert certify_controller(problem, LocalController.from_result(res)).ok
    res = closed_loop(problem, out["composed"], runs=30, seed=1, steps=60)
    assert res["violations"] == 0 and res["outside_guarantee"] == 0
    parked = res["trajectories"][:, -1, :]  # the last state of every run: in the last column, in its lane
    assert np.all(parked[:, [0, 3, 6]] >= 6) and np.all(parked[:, [0, 3, 6]] <= 8)


@pytest.mark.parametrize("name, problem", [
    ("A", lambda: _doubling({"prefix": [2], "cycle": [1, 2]}, inputs=tuple(np.arange(-4, -0.99, 0.125)))),
    ("C", lambda: problem_from_dict({**yaml.safe_load((CONFIG / "dcdc.yaml").read_text()),
                                     "refinement": {"max_depth": 6, "split_symbols": "adjacent", "until": "max_depth",
                                                    "input_search": "exhaustive"}}, source="dcdc")),
])
def test_the_fixed_point_band_and_worklist_change_nothing(name, problem):
    prob = problem()
    full = Refiner(prob, prob.subsystem(name), local_updates=False).run()
    local = Refiner(prob, prob.subsystem(name)).run()
    assert full.status == local.status == "solved" and local.refinement_sequence == full.refinement_sequence
    for a, b in zip(full.steps, local.steps):
        assert np.array_equal(a.lo, b.lo) and np.array_equal(a.valid, b.valid) and np.array_equal(a.choice, b.choice)
    assert local.evaluations == full.evaluations
