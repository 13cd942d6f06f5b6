"""Specifications instead of plans (``spec:``): the loader's checks, plans satisfying a specification,
the plan search (fewest steps first, retried on failure, bounded by ``spec.max_plans``) and the CLI."""
import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agrefine.boxes import Box
from agrefine.errors import ProblemError
from agrefine.obligations import make_reach
from agrefine.plan import Plan
from agrefine.problem import load_problem, problem_from_dict
from agrefine.solve import solve_problem
from agrefine.spec import search_plans
from agrefine.spec.memo import MemoAG1

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config"


def shift(spec=None, vmax=0.4, w=0.05, max_depth=4):
    """``x+ = x + u + w`` on [0, 4] (unit cells), |u| ≤ 0.4 on 5 values, |w| ≤ 0.05: from x = 0.5 reach [3, 4]
    and stay. The coarse abstraction's dwell (the fastest point: 0.45 per period) is optimistic: the
    first plans fail, a slower one succeeds."""
    return {"name": "shift", "system": {"model": "toy_models:shift"}, "sampling_period": 1,
            "state_space": {"lower": 0, "upper": 4, "cells": 4}, "inputs": {"lower": -vmax, "upper": vmax},
            "disturbances": {"lower": -w, "upper": w},
            "spec": spec if spec is not None else {"initial": {"x": 0.5}, "reach": {"x": [3, 4]}, "stay": True},
            "subsystems": [{"name": "A", "controlled": ["x"], "inputs": ["u"],
                            "input_values": [[-vmax, -vmax / 2, 0.0, vmax / 2, vmax]]}],
            "reach": {"margin": 0.0}, "refinement": {"max_depth": max_depth}}


def two_d(spec):
    """A 2-D problem (the shift map in x and y, one subsystem each) for the loader's checks."""
    d = shift(spec)
    d["system"]["model"] = "toy_models:shift2"
    d["state_space"] = {"lower": [0, 0], "upper": [4, 4], "cells": [4, 4]}
    d["inputs"] = {"lower": [-0.4, -0.4], "upper": [0.4, 0.4]}
    d["disturbances"] = {"lower": [-0.05, -0.05], "upper": [0.05, 0.05]}
    d["subsystems"] = [{"name": "A", "controlled": ["x"], "inputs": ["u"], "input_values": 5},
                       {"name": "B", "controlled": ["y"], "inputs": ["v"], "input_values": 5}]
    return d


GOOD = {"initial": {"x": 0.5, "y": 0.5}, "reach": {"x": [3, 4], "y": [3, 4]},
        "avoid": [{"x": [1.2, 1.8], "y": [1.2, 1.8]}]}


@pytest.mark.parametrize("edit, message", [
    ({"plan": [[[0, 1], [0, 1]], [[1, 2], [0, 1]]]}, r"^give exactly one of 'plan' \(the cells to visit\) and 'spec'"),
    ({"spec": "drop"}, r"^missing required key 'plan' \(the cells to visit; or 'spec', a specification"),
    ({"spec": None}, "spec: expected a mapping, got NoneType"),
    ({"spec": {"reach": {"x": [3, 4]}}}, "spec: give exactly one of 'initial'"),
    ({"spec": {"initial": {"x": 0.5}}}, r"spec: missing key 'reach' \(the target box\)"),
    ({"spec": dict(GOOD, goal=1)}, "spec: unknown key 'goal'"),
    ({"spec": dict(GOOD, reach={"x": [5, 6]})}, r"spec.reach: \[5, 6\] for x is outside the state space \[0, 4\]"),
    ({"spec": dict(GOOD, reach={"z": [1, 2]})}, "spec.reach: unknown key 'z'"),
    ({"spec": dict(GOOD, reach={"x": [3, 2]})}, "spec.reach.x: lower bound 3 above upper bound 2"),
    ({"spec": dict(GOOD, reach={"x": [3.2, 3.8]})}, "spec.reach: no cell of the grid lies inside the target in x"),
    ({"spec": dict(GOOD, avoid=[{"x": [3, 4], "y": [2.5, 4]}])},
     r"spec.reach: the target lies inside the obstacle spec.avoid\[0\]"),
    ({"spec": dict(GOOD, reach={"x": [2, 4], "y": [3, 4]}, avoid=[{"x": [2.5, 4], "y": [2.5, 4]}])},
     "spec.reach: every cell of the grid inside the target meets an obstacle"),
    ({"spec": dict(GOOD, avoid=[{"x": [0, 1]}])}, r"spec.initial: meets the obstacle spec.avoid\[0\]"),
    ({"spec": dict(GOOD, avoid=[{"x": [-3, -1]}])}, r"spec.avoid\[0\]: \[-3, -1\] for x is outside the state space"),
    ({"spec": dict(GOOD, avoid={"x": [1, 2]})}, "spec.avoid: expected a list of boxes"),
    ({"spec": dict(GOOD, initial={"x": 5, "y": 1})}, r"spec.initial: \[5, 5\] for x is not inside the state space"),
    ({"spec": dict(GOOD, initial={"x": [0.5, 1.5], "y": 0.5})},
     r"spec.initial: \[0.5, 1.5\] for x spans several cells of the grid; a plan starts in one cell"),
    ({"spec": dict(GOOD, stay="yes")}, "spec.stay: expected true or false, got 'yes'"),
    ({"spec": dict(GOOD, horizon=0)}, r"spec.horizon: expected an integer 1 … \d+, got 0"),
    ({"spec": dict(GOOD, max_plans=1000)}, r"spec.max_plans: expected an integer 1 … 100, got 1000"),
    ({"spec": {k: v for k, v in dict(GOOD, start={"x": [0, 1], "y": [0.5, 1]}).items() if k != "initial"}},
     "spec.start"),
])
def test_bad_specifications_get_one_line_errors(edit, message):
    d = two_d(GOOD)
    d.update(edit)
    if "spec" in d and d["spec"] == "drop":
        del d["spec"]
    with pytest.raises(ProblemError, match=message) as err:
        problem_from_dict(d, source="t")
    assert "\n" not in str(err.value)


def test_a_plan_satisfies_the_specification_or_says_why():
    p = problem_from_dict(two_d(dict(GOOD, stay=True, horizon=3)), source="t")
    cells = lambda *xy: [Box([x, y], [x + 1, y + 1]) for x, y in xy]  # noqa: E731
    ok = Plan(cells((0, 0), (1, 0), (2, 1), (3, 2), (3, 3)), cycle_start=4)
    assert p.spec.violation(ok, p.grid) == "4 steps before the target, more than the horizon 3"
    ok = Plan(cells((0, 0), (1, 0), (2, 2), (3, 3)), cycle_start=3)
    assert p.spec.violation(ok, p.grid) is None
    assert p.with_plan(ok).plan == ok
    assert p.spec.violation(Plan(cells((0, 0), (1, 1), (3, 3)), cycle_start=2), p.grid) == \
        "plan cell 1 meets an avoid box"
    assert p.spec.violation(Plan(cells((1, 0), (2, 2), (3, 3)), cycle_start=2), p.grid) == \
        "the plan's first cell does not hold the initial set"
    assert p.spec.violation(Plan(cells((0, 0), (2, 2), (3, 3))), p.grid) == \
        "the specification holds the target for ever: the plan must be a lasso"
    assert p.spec.violation(Plan(cells((0, 0), (2, 2), (3, 3), (2, 3)), cycle_start=2), p.grid) == \
        "cycle cell 3 is not inside the target"
    with pytest.raises(ProblemError, match="the plan does not satisfy the specification: plan cell 1 meets"):
        p.with_plan(Plan(cells((0, 0), (1, 1), (3, 3)), cycle_start=2))
    with pytest.raises(ProblemError, match=r"^the problem gives a specification \(spec:\), not a plan: 'agrefine"):
        p.r


def test_the_search_retries_slower_plans_until_one_succeeds():
    p = problem_from_dict(shift(), source="t")
    s = search_plans(p)
    summary = [(a.number, a.steps, a.status) for a in s.attempts]
    assert summary == [(1, 9, "failed"), (0, 10, "skipped"), (2, 10, "failed"), (0, 11, "skipped"), (3, 11, "solved")]
    first = s.attempts[0]
    assert first.change == "the fastest path of every subsystem" and first.subsystem == "A"
    assert first.reason.startswith("A failed: step ")
    # a skipped candidate has the tail plan 1 failed on (more time before the failing step cannot help)
    assert s.attempts[1].reason == "A failed on its last 6 steps"
    assert s.attempts[1].change == "A: one more period in [1, 2] (plan 1 failed)"
    assert list(s.attempts[1].plan)[-7:] == list(first.plan)[-7:]
    assert s.planned is not None and p.spec.violation(s.planned.plan, p.grid) is None
    assert s.planned.plan == s.attempts[-1].plan and s.planned.plan.lasso
    region = s.out["guaranteed_region"]
    assert region["count"] > 0
    assert any(lo <= 0.5 <= hi for [[lo, hi]] in region["boxes"])  # the initial state is guaranteed
    again = search_plans(problem_from_dict(shift(), source="t"))  # deterministic
    assert [a.plan for a in again.attempts] == [a.plan for a in s.attempts]


def test_max_plans_bounds_the_search_and_says_so():
    spec = {"initial": {"x": 0.5}, "reach": {"x": [3, 4]}, "stay": True, "max_plans": 2}
    out = solve_problem(problem_from_dict(shift(spec), source="t"))
    s = out["plans"]
    assert len(s.tried) == 2 and s.planned is None and out["problem"] is None
    assert s.reason == "no candidate plan succeeded: 2 refined (spec.max_plans 2), 1 skipped"


def test_no_path_on_the_coarse_abstraction_is_reported():
    spec = {"initial": {"x": 0.5}, "reach": {"x": [3, 4]}, "stay": True, "avoid": [{"x": [1.5, 1.6]}]}
    s = search_plans(problem_from_dict(shift(spec), source="t"))
    assert s.planned is None and not s.tried
    assert s.reason.startswith("A: no path of the coarse abstraction from the start to the target")


def test_the_horizon_bounds_the_plans():
    spec = {"initial": {"x": 0.5}, "reach": {"x": [3, 4]}, "stay": True, "horizon": 10}
    s = search_plans(problem_from_dict(shift(spec), source="t"))
    assert s.planned is None and max(a.steps for a in s.attempts) <= 10


def test_memo_gives_the_inner_operators_boxes_bit_for_bit():
    p = problem_from_dict(shift(), source="t")
    sub = p.subsystems[0]
    inner, memo = make_reach(p, sub), MemoAG1(make_reach(p, sub))
    cell = Box([1.0], [2.0])
    rng = np.random.default_rng(0)
    lo = 1 + rng.random((20, 1)) * 0.5
    hi = lo + 0.25
    u = rng.choice([-0.4, 0.0, 0.4], size=(20, 1))
    a = inner(cell, lo, hi, u)
    b1, b2 = memo(cell, lo, hi, u), memo(cell, lo, hi, u)
    for x, y, z in zip(a, b1, b2):
        assert x.tobytes() == y.tobytes() == z.tobytes()
    assert memo.memo_hits == 20 and memo.evaluations == inner.evaluations


def agrefine(*args):
    return subprocess.run([sys.executable, "-m", "agrefine.cli", *args], cwd=ROOT, capture_output=True, text=True)


def test_building8_spec_finds_a_plan_where_the_hand_written_one_fails():
    """config/building8_spec.yaml (the paper's 5 inputs everywhere): the first derived plan is solved; along
    the hand-written plan of building8_paper.yaml, with the same settings, S2 fails at step 0."""
    problem = load_problem(CONFIG / "building8_spec.yaml")
    s = search_plans(problem)
    assert [(a.number, a.status) for a in s.attempts] == [(1, "solved")]
    plan = s.planned.plan
    assert plan.lasso and list(plan.cycle) == [Box([20] * 8, [22] * 8)] and plan.cycle_start == 5
    assert s.out["guaranteed_region"]["count"] > 0 and s.out["composed"] is not None
    paper = load_problem(CONFIG / "building8_paper.yaml")
    hand = problem_from_dict(dict(copy.deepcopy(paper.raw), refinement=problem.raw["refinement"]), source="t")
    s2 = solve_problem(hand, names=["S2"])["results"][0]
    assert s2.status == "failed" and s2.reason.startswith("step 0:")


def test_cli_prints_the_plans_tried_and_simulates_the_derived_plan(tmp_path):
    (tmp_path / "shift.yaml").write_text(json.dumps(shift()))
    env_path = str(Path(__file__).resolve().parent)
    run = lambda *a: subprocess.run([sys.executable, "-m", "agrefine.cli", *a], cwd=ROOT, capture_output=True,  # noqa
                                    text=True, env=dict(os.environ, PYTHONPATH=env_path,
                                                        AGREFINE_TRUSTED_MODULES="toy_models"))
    out = run("solve", str(tmp_path / "shift.yaml"), "--controllers", str(tmp_path / "c"), "--quiet")
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "plan search: 3 plans refined, 2 skipped, 20 reach sets of whole cells (coarse abstraction)"
    assert lines[1].startswith("  plan 1     9 steps (the fastest path of every subsystem) failed: A failed: step ")
    assert lines[2] == "  skipped   10 steps (A: one more period in [1, 2] (plan 1 failed)) skipped: A failed on its " \
                       "last 6 steps"
    assert lines[5].startswith("  plan 3    11 steps (") and lines[5].endswith(") solved")
    assert lines[6].startswith("plan 3 succeeded; cells (lower corners; '|': the cycle starts): (0) (0)")
    cert = run("certify", str(tmp_path / "shift.yaml"), "--controllers", str(tmp_path / "c"))
    assert cert.returncode == 0 and "all controller entries certified" in cert.stdout
    sim = run("simulate", str(tmp_path / "shift.yaml"), "--controllers", str(tmp_path / "c"), "--runs", "20",
              "--steps", "200")
    assert sim.returncode == 0 and "runs violating the plan: 0, outside the guarantee: 0" in sim.stdout


def test_the_derived_plan_written_as_plan_solves_the_same():
    """A specification's derived plan (``--json``'s ``"plan"``) given as ``plan:`` is solved the same way."""
    out = solve_problem(problem_from_dict(shift(), source="t"))
    d = shift()
    del d["spec"]
    d["plan"] = json.loads(json.dumps(out["problem"].plan.document()))
    again = solve_problem(problem_from_dict(d, source="t"))
    assert again["problem"].plan == out["problem"].plan
    assert again["guaranteed_region"] == out["guaranteed_region"]
    assert [r.refinement_sequence for r in again["results"]] == [r.refinement_sequence for r in out["results"]]
