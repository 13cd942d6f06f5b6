"""The refinement policies beyond the paper (issue 10): ``split_dims: overshoot``, ``refine_inputs``.

Each is off by default (the paper's figures are checked elsewhere); here: decisions on a
hand-derived toy and on the building configurations, soundness (certify, sampled closed loop).
"""
import dataclasses

import numpy as np
import pytest

from agrefine.boxes import split_boxes, split_boxes_along
from agrefine.certify import certify_controller
from agrefine.closed_loop import closed_loop
from agrefine.controller import LocalController
from agrefine.errors import ProblemError
from agrefine.problem import problem_from_dict
from agrefine.refinement import refine
from agrefine.problem.settings import RefinementSettings
from agrefine.solve import solve_problem
from agrefine.wire import controller_document
from sampled_reach import sampled_escapes
from toy_models import doubling_problem


def _with(problem, **settings):
    """A copy of ``problem`` with other refinement settings (the loader's objects are shared)."""
    return dataclasses.replace(problem, refinement=dataclasses.replace(problem.refinement, **settings))


def _check_sound(problem, out, runs=100):
    """Every controller entry certified; ``runs`` closed loops on the true plant without violation."""
    for ctrl in out["controllers"]:
        cert = certify_controller(problem, ctrl)
        assert cert.ok and cert.checked > 0, cert.failures[:3]
    res = closed_loop(problem, out["composed"], runs=runs, seed=3)
    assert res["violations"] == 0 and res["outside_guarantee"] == 0
    return res


def _sampled_escapes(problem, result, per_box=20, seed=5):
    """Sampled trajectories of the true plant from every valid (symbol, applied input) of ``result``
    (the other states in the plan cell, the other inputs anywhere in U, any disturbance) that leave
    the reach box the input was chosen by; the boxes are inside V^{k+1} (certified). ``(escapes, sampled)``."""
    from agrefine.obligations import ag1_sets
    from agrefine.obligations import make_reach

    rng = np.random.default_rng(seed)
    sub = result.subsystem
    reach = make_reach(problem, sub)
    escapes = sampled = 0
    for part in result.steps:
        v = np.flatnonzero(part.valid)
        boxes = ag1_sets(sub, problem.plan[part.k], part.lo[v], part.hi[v], part.inputs[part.choice[v]],
                         problem.u_lo, problem.u_hi)
        r = reach(problem.plan[part.k], part.lo[v], part.hi[v], part.inputs[part.choice[v]])
        e, n = sampled_escapes(rng, problem.system, problem.tau, boxes, r, problem.w_lo, problem.w_hi, per_box=per_box)
        escapes, sampled = escapes + e, sampled + n
    return escapes, sampled


def test_split_boxes_along_cuts_only_the_chosen_dimensions():
    lo, hi = np.array([[0.0, 0.0], [2.0, 2.0]]), np.array([[1.0, 1.0], [4.0, 3.0]])
    c_lo, c_hi, counts = split_boxes_along(lo, hi, 2, [[True, True], [False, True]])
    a_lo, a_hi = split_boxes(lo[:1], hi[:1], 2)
    assert counts.tolist() == [4, 2]
    assert np.array_equal(c_lo[:4], a_lo) and np.array_equal(c_hi[:4], a_hi)
    assert c_lo[4:].tolist() == [[2.0, 2.0], [2.0, 2.5]] and c_hi[4:].tolist() == [[4.0, 2.5], [4.0, 3.0]]


def test_policy_settings_are_checked():
    assert RefinementSettings().split_dims == "all" and RefinementSettings().refine_inputs is False
    with pytest.raises(ProblemError, match="split_dims"):
        RefinementSettings(split_dims="some")
    with pytest.raises(ProblemError, match="refine_inputs"):
        RefinementSettings(refine_inputs="yes")


def test_input_gaps_are_closed_by_midpoints_as_derived_by_hand():
    """x+ = 2x + u + 1/2, inputs {-1, 0, 1}, plan [0,1] -> [1,2].

    [0,1] maps to a width-2 set: split (no gap: too wide). [0,0.5] -> [1/2+u, 3/2+u]: u=0 lands
    below [1,2], u=1 above — an input gap, closed by the midpoint u=1/2; likewise [0.5,1] with
    u=-1 below, u=0 above and the midpoint -1/2. No state split is needed any more; without
    input refinement the halves are split again ([0,0.25] -> [1/2+u, 1+u] fits with u=1).
    """
    raw = doubling_problem([[0, 1], [1, 2]], w=(0.5, 0.5))
    plain = refine(problem_from_dict(raw), "A")
    assert plain.status == "solved" and plain.refinement_sequence == [0, 0]
    raw["refinement"]["refine_inputs"] = True
    res = refine(problem_from_dict(raw), "A")
    assert res.status == "solved" and res.refinement_sequence == [0] and res.input_sequence == [0]
    step = res.steps[0]
    assert step.inputs[:, 0].tolist() == [-1.0, 0.0, 1.0, 0.5, -0.5] and res.inputs_added == {0: 2}
    assert step.lo[:, 0].tolist() == [0.0, 0.5] and step.inputs[step.choice, 0].tolist() == [0.5, -0.5]
    assert res.evaluations == 3 + 6 + 4  # the coarse cell, its two halves, the two midpoints for each
    doc = controller_document(res)
    assert doc["steps"][0]["inputs_added"] == [[0.5], [-0.5]]
    assert [s["input"] for s in doc["steps"][0]["symbols"]] == [[0.5], [-0.5]]
    assert res.summary()["inputs_added"] == {0: 2}


@pytest.mark.parametrize("bisect, u, evaluations", [(0, -1.0, 21), (1, -1.0, 22), (4, -0.75, 25)])
def test_min_cost_bisection_as_derived_by_hand(bisect, u, evaluations):
    """x+ = 2x + u + w, w in [0, 1/4], inputs {-1, 0, 1}, plan [0,1] -> [0,1]: quarters are needed
    (3 + 6 + 12 grid evaluations). [0.5,0.75] maps to [1+u, 1.75+u], inside for u in [-1, -0.75]: on
    the grid u=-1. Bisection toward the cheaper grid value 0 (invalid): -0.5 no, -0.75 yes, -0.625
    no, -0.6875 no — one evaluation each. [0,0.25] has u=0 (nothing cheaper), the rest no valid input."""
    raw = doubling_problem([[0, 1], [0, 1]], w=(0.0, 0.25))
    raw["controller"] = {"choice": "min_cost", "bisect": bisect}
    res = refine(problem_from_dict(raw), "A")
    step = res.steps[0]
    assert res.status == "solved" and res.refinement_sequence == [0, 0]
    assert step.lo[step.valid, 0].tolist() == [0.0, 0.5]
    assert step.inputs[step.choice[step.valid], 0].tolist() == [0.0, u] and res.evaluations == evaluations
    assert res.inputs_added == {0: int(u != -1.0)}
    doc = controller_document(res)
    sets = [s["inputs"] for s in doc["steps"][0]["symbols"] if s["inputs"]]
    assert sets == [[[0.0]], [[u], [-1.0]] if u != -1.0 else [[-1.0]]]


def test_overshoot_split_on_building8(building8):
    """Fewer evaluations than the paper's split (495), the same guaranteed volume (1/1024 of σ⁰),
    observed dimensions never cut, certified and 0 violations."""
    prob = _with(building8, split_dims="overshoot")
    out = solve_problem(prob)
    assert all(r.status == "solved" for r in out["results"])
    assert sum(r.evaluations for r in out["results"]) == 385
    assert out["guaranteed_region"]["volume_fraction"] >= 1 / 1024 - 1e-12
    for res in out["results"]:
        sub = res.subsystem
        observed = np.isin(sub.modelled, sub.observed)
        for part in res.steps:
            assert np.all(part.lo[:, observed] == part.cell.lo[observed])
            assert np.all(part.hi[:, observed] == part.cell.hi[observed])
    s2 = next(r for r in out["results"] if r.name == "S2")
    widths = {tuple(np.round(h - l, 6)) for part in s2.steps for l, h in zip(part.lo, part.hi)}
    assert any(w[0] != w[1] for w in widths)  # some symbol was cut along one dimension only
    _check_sound(prob, out)


def test_overshoot_split_with_the_aimed_search_on_building8(building8):
    """Issue 10 item 2's target: at most 300 evaluations for the five subsystems (today's split
    alone: 385, the paper's: 495), a guaranteed region of at least 1/1024 of σ⁰, every decision
    certified, sampled trajectories inside their reach boxes, closed loop without violation."""
    prob = _with(building8, split_dims="overshoot", input_search="aimed")
    out = solve_problem(prob)
    assert all(r.status == "solved" for r in out["results"])
    assert sum(r.evaluations for r in out["results"]) <= 300
    assert out["guaranteed_region"]["volume_fraction"] >= 1 / 1024 - 1e-12
    for res in out["results"]:
        escapes, sampled = _sampled_escapes(prob, res)
        assert escapes == 0 and sampled > 0
    _check_sound(prob, out)


def test_refine_inputs_solves_the_paper_configuration(building8_paper):
    """With input refinement S2 solves on the paper's 5-value grid; every added input is a
    midpoint inside U, certified like any other entry, and the closed loop has 0 violations."""
    prob = _with(building8_paper, refine_inputs=True)
    out = solve_problem(prob)
    assert {r.name: r.status for r in out["results"]} == {f"S{i}": "solved" for i in range(1, 6)}
    assert out["guaranteed_region"]["count"] > 0
    s2 = next(r for r in out["results"] if r.name == "S2")
    grid = s2.subsystem.input_values
    added = sum(s2.inputs_added.values())
    assert added > 0 and s2.input_sequence
    used_new = 0
    for part in s2.steps:
        extra = part.inputs[grid.shape[0]:]
        assert np.array_equal(part.inputs[:grid.shape[0]], grid)
        assert np.all((extra >= -1) & (extra <= 0)) and not np.any(np.all(np.isin(extra, grid[:, 0]), axis=1))
        used_new += int(np.sum(part.choice[part.valid] >= grid.shape[0]))
    assert used_new > 0  # some valid symbol uses an added input
    _check_sound(prob, out)
    # Tampering with an added input is caught by the certifier.
    doc = controller_document(s2)
    for step in doc["steps"]:
        for sym in step["symbols"]:
            if sym["input"] is not None and sym["input"] in step.get("inputs_added", []):
                sym["input"] = [0.0, 0.0]
    assert not certify_controller(prob, LocalController(doc)).ok


def test_controller_settings_are_checked(building8):
    from agrefine.problem.settings import ControllerSettings

    assert ControllerSettings().choice == "first" and building8.controller == ControllerSettings()
    with pytest.raises(ProblemError, match="controller.choice"):
        ControllerSettings(choice="cheapest")
    with pytest.raises(ProblemError, match="controller.cost.u1"):
        ControllerSettings(cost={"u1": -1})
    with pytest.raises(ProblemError, match="unknown inputs"):
        ControllerSettings(cost={"u9": 1}).weights(building8.system.inputs)
    assert ControllerSettings().bisect == 4
    for bad in (-1, 17, 2.5, True):
        with pytest.raises(ProblemError, match="controller.bisect"):
            ControllerSettings(bisect=bad)
    assert ControllerSettings(cost={"u2": 3}).weights(["u1", "u2"]).tolist() == [1.0, 3.0]


@pytest.fixture(scope="module")
def min_cost8(building8):
    from agrefine.problem.settings import ControllerSettings

    prob = dataclasses.replace(building8, controller=ControllerSettings(choice="min_cost"))
    return prob, solve_problem(prob)


def test_min_cost_keeps_the_valid_sets_and_applies_the_cheapest_valid_input(min_cost8, solved8):
    """Same valid symbols and region as ``first``; each symbol's set holds every valid grid input
    (checked against the exhaustive search's boxes), its ``first`` input among them, and the cheaper
    off-grid input found by bisection if any; the applied one is the cheapest of the set."""
    from agrefine.boxes import BoxUnion
    from agrefine.obligations import reach_ag2
    from agrefine.obligations import make_reach

    prob, out = min_cost8
    assert out["guaranteed_region"]["count"] == solved8["guaranteed_region"]["count"]
    for res, first in zip(out["results"], solved8["results"]):
        sub = res.subsystem
        reach = make_reach(prob, sub)
        m = sub.input_values.shape[0]
        for part, fpart in zip(res.steps, first.steps):
            assert np.array_equal(part.valid, fpart.valid) and np.array_equal(part.lo, fpart.lo)
            assert np.array_equal(part.inputs[:m], sub.input_values) and part.inputs.shape[0] == m + part.inputs_added
            v = np.flatnonzero(part.valid)
            sets = part.valid_inputs[v]
            assert sets[np.arange(v.size), fpart.choice[v]].all()  # the first choice is in the set
            cost = np.abs(part.inputs).sum(axis=1)
            assert np.allclose(cost[part.choice[v]], np.where(sets, cost, np.inf).min(axis=1))
            assert np.all(sets[:, m:].sum(axis=1) <= 1)  # at most one off-grid input per symbol: its cheapest
            if part.k != 2 or res.name != "S2":
                continue
            # Exhaustive check of one step: every (symbol, grid input) pair evaluated from scratch.
            rows, inp = np.repeat(v, m), np.tile(np.arange(m), v.size)
            lo, hi = reach(prob.plan[2], part.lo[rows], part.hi[rows], part.inputs[inp])
            l2, h2, empty = reach_ag2(sub, prob.plan[3], lo, hi)
            nxt = res.steps[3]
            ok = ~empty & BoxUnion(nxt.lo[nxt.valid], nxt.hi[nxt.valid]).contains(l2, h2)
            assert np.array_equal(ok.reshape(v.size, -1), sets[:, :m]) and sets[:, :m].sum() > v.size


def test_min_cost_bisects_to_cheaper_off_grid_inputs(min_cost8, solved8, building8):
    """Issue 10 item 3's target: with the off-grid inputs (``controller.bisect: 4``, the default) the
    closed loop costs at least 5 % less than ``first`` on the same 200 runs (seed 0), 0 violations;
    every added input is in U, off the grid, cheaper than the symbol's cheapest valid grid input,
    certified, and sampled trajectories under it stay inside the reach box it was proven by.
    With ``bisect: 0`` nothing is added (the grid's sets only)."""
    from agrefine.problem.settings import ControllerSettings

    prob, out = min_cost8
    added = 0
    for res in out["results"]:
        sub = res.subsystem
        m = sub.input_values.shape[0]
        for part in res.steps:
            extra = part.inputs[m:]
            added += extra.shape[0]
            assert np.all((extra >= -1) & (extra <= 0))
            assert not np.any(np.all(np.isclose(extra[:, None, :], sub.input_values[None]), axis=2))
            v = np.flatnonzero(part.valid)
            cost = np.abs(part.inputs).sum(axis=1)
            grid_best = np.where(part.valid_inputs[v, :m], cost[:m], np.inf).min(axis=1)
            off = part.choice[v] >= m
            assert np.all(cost[part.choice[v]][off] < grid_best[off])
        escapes, sampled = _sampled_escapes(prob, res)
        assert escapes == 0 and sampled > 0
    assert added > 0
    cheap = closed_loop(prob, out["composed"], runs=200, seed=0)
    first = closed_loop(building8, solved8["composed"], runs=200, seed=0)
    assert cheap["violations"] == 0 and first["violations"] == 0
    assert cheap["cost"]["total"] <= 0.95 * first["cost"]["total"]
    grid = solve_problem(dataclasses.replace(building8, controller=ControllerSettings(choice="min_cost", bisect=0)))
    assert all(r.inputs_added == {p.k: 0 for p in r.steps} for r in grid["results"])
    assert sum(r.evaluations for r in grid["results"]) < sum(r.evaluations for r in out["results"])


def test_min_cost_controller_file_is_version_2_certified_and_cheaper_in_closed_loop(min_cost8, solved8, building8):
    prob, out = min_cost8
    s2 = next(r for r in out["results"] if r.name == "S2")
    doc = controller_document(s2)
    assert doc["schema"] == "agrefine.controller/2" and doc["controller"]["weights"] == [1.0, 1.0]
    from agrefine import wire
    assert tuple(doc) == wire.CONTROLLER_SETS_KEYS
    ctrl = LocalController(doc)
    entries = sum(len(s["inputs"]) for st in doc["steps"] for s in st["symbols"])
    cert = certify_controller(prob, ctrl)
    assert cert.ok and cert.checked == entries > sum(int(p.valid.sum()) for p in s2.steps)
    # The runtime applies the cheapest input of the set, whatever order the file lists it in.
    sym = next(s for s in doc["steps"][2]["symbols"] if len(s["inputs"]) > 1)
    cheapest = min(sym["inputs"], key=lambda u: sum(map(abs, u)))
    sym["inputs"] = sym["inputs"][::-1]
    k2 = LocalController(doc).steps[2]
    i = doc["steps"][2]["symbols"].index(sym)
    assert k2[2][i].tolist() == cheapest
    # A tampered input that is not the applied one is still caught: the whole set is certified.
    sym["inputs"][-1] = [0.0, 0.0] if cheapest != [0.0, 0.0] else [-1.0, -1.0]
    assert not certify_controller(prob, LocalController(doc)).ok
    # A version-1 file (the default) still loads, without sets.
    assert LocalController(controller_document(solved8["results"][1])).input_sets is None
    # Same seeds, same starts (same region): the cheapest-input controller costs less, 0 violations.
    cheap = _check_sound(prob, out, runs=200)
    first = closed_loop(building8, solved8["composed"], runs=200, seed=3)
    assert first["violations"] == 0
    assert cheap["cost"]["total"] < first["cost"]["total"]
    assert len(cheap["cost"]["per_run"]) == 200 and np.isclose(sum(cheap["cost"]["per_run"]), cheap["cost"]["total"])
