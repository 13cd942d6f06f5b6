from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from agrefine.errors import ProblemError
from agrefine.problem import problem_from_dict
from agrefine.reach.checks import check_model, jacobian_signs, orthant_signs
from agrefine.reach import make_method
from agrefine.reach import MonotoneReach
from agrefine.systems import System, flow, rk4, simulate_piecewise


def random_boxes(rng, prob, count):
    """Boxes of X of random widths (1/8 … 2 °C) and input boxes (degenerate for a quarter)."""
    n, p = prob.system.n, prob.system.p
    width = 2.0 ** rng.integers(-3, 2, size=(count, n))
    lo = prob.x_lo + (prob.x_hi - prob.x_lo - width) * rng.random((count, n))
    u_lo = prob.u_lo + (prob.u_hi - prob.u_lo) * rng.random((count, p)) * 0.8
    u_hi = np.minimum(u_lo + 0.5 * rng.random((count, p)), prob.u_hi)
    point = rng.random(count) < 0.25
    u_hi[point] = u_lo[point]
    return lo, lo + width, u_lo, u_hi


def test_monotone_reach_contains_10k_sampled_trajectories(building8):
    """Soundness: 200 boxes x 50 trajectories with piecewise-constant, time-varying disturbances."""
    rng = np.random.default_rng(7)
    prob = building8
    reach = make_method(prob)
    nbox, per_box, pieces = 200, 50, 30
    lo, hi, u_lo, u_hi = random_boxes(rng, prob, nbox)
    r_lo, r_hi = reach(lo, hi, u_lo, u_hi)
    assert reach.evaluations == nbox
    idx = np.repeat(np.arange(nbox), per_box)
    t = rng.random((idx.size, prob.system.n))
    t[::5] = rng.integers(0, 2, size=t[::5].shape)  # every fifth start at a vertex of its box
    x0 = lo[idx] + t * (hi[idx] - lo[idx])
    u = u_lo[idx] + rng.random((idx.size, prob.system.p)) * (u_hi[idx] - u_lo[idx])
    w = prob.w_lo + (prob.w_hi - prob.w_lo) * rng.random((pieces, idx.size, prob.system.q))
    vertex = rng.random((pieces, idx.size)) < 0.5  # half of the pieces at vertices of W
    w[vertex] = np.where(rng.random((int(vertex.sum()), prob.system.q)) < 0.5, prob.w_lo, prob.w_hi)
    x = x0
    for j in range(pieces):
        x = simulate_piecewise(prob.system, x, u, w[j:j + 1], prob.tau / pieces, 4)
    escapes = np.any((x < r_lo[idx]) | (x > r_hi[idx]), axis=1)
    assert idx.size >= 10_000
    assert int(escapes.sum()) == 0


def test_monotone_reach_is_tight_at_the_corners(building8):
    """The bounds are attained (up to the margin) by the corner trajectories themselves."""
    prob = building8
    reach = make_method(prob)
    lo, hi = np.full((1, 8), 28.0), np.full((1, 8), 30.0)
    u = np.full((1, 8), -0.5)
    r_lo, r_hi = reach(lo, hi, u, u)
    x_low = flow(prob.system, lo, u, prob.w_lo[None], prob.tau, 400)
    x_up = flow(prob.system, hi, u, prob.w_hi[None], prob.tau, 400)
    assert np.allclose(r_lo, x_low - prob.reach.margin, atol=1e-7)
    assert np.allclose(r_hi, x_up + prob.reach.margin, atol=1e-7)


def test_rk4_step_count_is_accurate_against_dop853(building8):
    """The configured RK4 steps leave an error 10x below the margin added to every box."""
    prob = building8
    rng = np.random.default_rng(3)
    count = 24
    x0 = prob.x_lo + (prob.x_hi - prob.x_lo) * rng.random((count, 8))
    u = prob.u_lo + (prob.u_hi - prob.u_lo) * rng.random((count, 8))
    w = np.where(rng.random((count, 4)) < 0.5, prob.w_lo, prob.w_hi)
    xr = flow(prob.system, x0, u, w, prob.tau, prob.reach.rk4_steps)
    worst = 0.0
    for i in range(count):
        sol = solve_ivp(lambda t, x: prob.system.rhs(x[None], u[i:i + 1], w[i:i + 1])[0], (0, prob.tau), x0[i],
                        method="DOP853", rtol=1e-12, atol=1e-12)
        worst = max(worst, float(np.abs(sol.y[:, -1] - xr[i]).max()))
    assert worst < prob.reach.margin / 10


def test_rk4_kernel_reads_the_right_hand_side_by_half_step_node():
    """One kernel for flows and tubes: nodes 2i, 2i+1, 2i+1, 2i+2 per step; the trajectory ends
    where the plain call does; dx/dt = t integrates exactly (RK4 is exact for quadratics)."""
    seen = []
    h = 0.25
    x = rk4(lambda x, j: (seen.append(j), np.full_like(x, j * h / 2))[1], np.zeros((3, 1)), 1.0, 4)
    assert seen == [0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8]
    assert np.allclose(x, 0.5, rtol=0, atol=1e-15)
    f = lambda x, j: -x
    path = rk4(f, np.ones((2, 1)), 1.0, 10, trajectory=True)
    assert path.shape == (11, 2, 1) and np.array_equal(path[-1], rk4(f, np.ones((2, 1)), 1.0, 10))
    assert np.array_equal(path[0], np.ones((2, 1))) and abs(path[-1, 0, 0] - np.exp(-1)) < 1e-6


def test_building_signs_are_checked_on_samples(building8):
    eps, delta, gamma = check_model(building8)
    assert eps.tolist() == [1] * 8 and delta.tolist() == [1] * 8 and gamma.tolist() == [1] * 4


def toy(model, signs="auto", x=(-1, 1)):
    return problem_from_dict({
        "system": {"model": f"toy_models:{model}"}, "sampling_period": 0.5,
        "state_space": {"lower": x[0], "upper": x[1], "cells": 2}, "inputs": {"lower": -1, "upper": 1},
        "disturbances": {"lower": -0.1, "upper": 0.1}, "plan": [[[-1, 0], [-1, 0]], [[-1, 0], [-1, 0]]],
        "subsystems": [{"name": "A", "controlled": ["x", "y"], "inputs": ["u"], "input_values": 3}],
        "reach": {"signs": signs}})


def test_orthant_signs_found_for_a_competitive_system_and_sound():
    prob = toy("competitive")
    eps, delta, gamma = check_model(prob)
    assert eps.tolist() == [1, -1] and delta.tolist() == [-1] and gamma.tolist() == [1]
    reach = make_method(prob)
    rng = np.random.default_rng(0)
    lo, hi = np.array([[-0.5, 0.0]]), np.array([[0.0, 0.5]])
    u_lo, u_hi = np.array([[-0.2]]), np.array([[0.3]])
    r_lo, r_hi = reach(lo, hi, u_lo, u_hi)
    m = 4000
    x = lo + rng.random((m, 2)) * (hi - lo)
    u = u_lo + rng.random((m, 1)) * (u_hi - u_lo)
    for _ in range(10):
        x = simulate_piecewise(prob.system, x, u, rng.uniform(-0.1, 0.1, (1, m, 1)), prob.tau / 10, 5)
    assert np.all((x >= r_lo) & (x <= r_hi))


def test_non_monotone_system_is_rejected():
    with pytest.raises(ProblemError, match="not monotone"):
        check_model(toy("rotation"))


def test_declared_signs_that_are_wrong_are_rejected():
    with pytest.raises(ProblemError, match="violate monotonicity"):
        check_model(toy("competitive", signs={"states": [1, 1]}))


def test_reach_leaving_the_model_domain_is_unbounded():
    sysm = System(rhs=lambda x, u, w: -x + u, states=["x"], inputs=["u"], disturbances=["w"],
                  domain=(np.array([0.5]), np.array([np.inf])))
    reach = MonotoneReach(sysm, 1.0, [0.0], [0.0], (np.array([1]), np.array([1]), np.array([1])))
    lo, hi = reach(np.array([[0.6], [5.0]]), np.array([[1.0], [6.0]]),
                   np.array([[0.0], [0.0]]), np.array([[0.0], [0.0]]))
    assert np.isinf(lo[0, 0]) and np.isinf(hi[0, 0])  # decays below 0.5: no claim made
    assert np.isfinite(lo[1, 0]) and reach.out_of_domain == 1


def test_jacobian_signs_report_sign_changes():
    sysm = System(rhs=lambda x, u, w: np.stack([x[:, 1] * x[:, 0], x[:, 0]], axis=1), states=["a", "b"],
                  inputs=["u"], disturbances=["w"])
    jx, _, _ = jacobian_signs(sysm, [-1, -1], [1, 1], [0], [0], [0], [0], samples=200)
    assert jx[0, 1] == 2 and jx[1, 0] == 1
    with pytest.raises(ProblemError):
        orthant_signs(jx, np.zeros((2, 1), int), np.zeros((2, 1), int))


def _one_column_at_a_time(system):
    """The same model without its declared coupling: :func:`jacobian_signs` differences every column alone."""
    import dataclasses

    return dataclasses.replace(system, restrict=None)


def test_a_declared_coupling_differences_columns_in_groups_with_the_one_column_patterns():
    from agrefine_sim.generate import building_problem

    prob = problem_from_dict(building_problem(64, operator="tube"))
    calls = []
    rhs = prob.system.rhs

    def counted(x, u, w):
        calls.append(x.shape[0])
        return rhs(x, u, w)

    import dataclasses
    grouped = dataclasses.replace(prob.system, rhs=counted)
    args = (prob.x_lo - 5, prob.x_hi + 5, prob.u_lo, prob.u_hi, prob.w_lo, prob.w_hi)
    got = jacobian_signs(grouped, *args, samples=64)
    want = jacobian_signs(_one_column_at_a_time(prob.system), *args, samples=64)
    assert all(np.array_equal(a, b) for a, b in zip(got, want))
    assert (got[0] == 1).sum() > 64 and (got[1] != 0).sum() >= 64  # the couplings are there
    alone = 2 * (prob.system.n + prob.system.p + prob.system.q)
    assert len(calls) < alone / 4, (len(calls), alone)  # far fewer right-hand sides than one column at a time


def test_a_dependence_the_pattern_points_missed_in_a_row_no_column_of_its_group_moves_is_still_seen():
    """f_2 = -(x_0 - 0.95)+ (a negative coupling, piecewise: zero for x_0 ≤ 0.95) moves row 2 only where x_0 >
    0.95, which the two pattern points miss; row 2 has no other column in x_0's group, so the grouped
    differences move a row no column of the group should: the block is differenced one column at a time."""
    from agrefine.systems import Restriction

    def rhs(x, u, w):
        return np.stack([-x[:, 0], -x[:, 1] + 0.1 * x[:, 0], -np.maximum(x[:, 0] - 0.95, 0.0)], axis=1)

    def restrict(dims):
        return Restriction(deps=np.arange(3), rhs=lambda x, u, w: rhs(x, u, w)[:, dims])

    sysm = System(rhs=rhs, states=["a", "b", "c"], inputs=["u"], disturbances=["w"], restrict=restrict)
    first = np.random.default_rng(0).random((2, 3))  # the draws of jacobian_signs: its first two samples
    assert np.all(first[:, 0] <= 0.95)
    jx, _, _ = jacobian_signs(sysm, [0, 0, 0], [1, 1, 1], [0], [0], [0], [0], samples=2000)
    assert jx[2, 0] == -1 and jx[1, 0] == 1
    assert np.array_equal(jx, jacobian_signs(_one_column_at_a_time(sysm), [0, 0, 0], [1, 1, 1], [0], [0], [0],
                                             [0], samples=2000)[0])
    with pytest.raises(ProblemError):
        orthant_signs(jx, np.zeros((3, 1), int), np.zeros((3, 1), int), states=[1, 1, 1])


@pytest.mark.parametrize("config", ["building8.yaml", "building8_paper.yaml"])
def test_default_integration_decides_like_a_fine_step_reference(config):
    """The configured RK4 steps (a speed choice) leave every refinement decision identical to
    a 200-step reference with the same margin."""
    import copy

    import yaml

    from agrefine.refinement import refine

    raw = yaml.safe_load((Path(__file__).resolve().parents[2] / "config" / config).read_text())
    fine = copy.deepcopy(raw)
    fine["reach"]["rk4_steps"] = 200
    results = []
    for d in (raw, fine):
        prob = problem_from_dict(d)
        results.append([(r.status, r.refinement_sequence, [(p.lo.tolist(), p.valid.tolist(), p.choice.tolist())
                                                          for p in r.steps])
                        for r in (refine(prob, s.name) for s in prob.subsystems)])
    assert results[0] == results[1]


def main_boxes(m, x_lo, x_hi, u_lo, u_hi):
    """``MonotoneReach._boxes`` before the stacked path: corners, :func:`flow` with the rows' domain test, span."""
    x0, u0, w0 = m.corners(x_lo, x_hi, u_lo, u_hi)
    found = []
    xt = flow(m.system, x0, u0, w0, m.tau, m.steps, lambda mn, mx: found.append(m.inside(mn, mx)))
    n = x_lo.shape[0]
    return m.span(xt[:n], xt[n:], ~(found[0][:n] & found[0][n:]))


@pytest.mark.parametrize("kernel", [True, False], ids=["kernel", "numpy"])
def test_exact_ag1_stacked_path_gives_mains_boxes_and_counts(kernel, monkeypatch):
    """``ExactAG1`` hands ``MonotoneReach.stacked`` its rows (the batch's domain test first, one margin
    addition): bitwise the boxes of main's path, out-of-domain and NaN rows, batches beyond ``block``."""
    from agrefine.boxes import Box
    from agrefine.obligations import ag1_sets
    from agrefine.obligations import make_reach
    from agrefine.problem import load_problem
    from agrefine.systems import in_blocks
    CONFIG = Path(__file__).resolve().parents[2] / "config"

    if kernel:
        monkeypatch.delenv("AGREFINE_NO_KERNEL", raising=False)
    else:
        monkeypatch.setenv("AGREFINE_NO_KERNEL", "1")
    prob = load_problem(CONFIG / "building8.yaml")
    assert (prob.system.flow is not None) == kernel
    rng = np.random.default_rng(11)
    cells = [prob.plan[0], prob.plan[3], Box(np.full(8, 15.0), np.full(8, 21.0))]  # the last partly below 16 °C
    outside = 0
    for sub in prob.subsystems:
        op, ref = make_reach(prob, sub, "exact"), make_method(prob)
        for k, nbox in enumerate((1, 2, 3, 1, 2, 7, 600)):
            cell, d = cells[k % 3], sub.modelled.size
            s_lo = cell.lo[sub.modelled] - 0.2 + (cell.hi - cell.lo)[sub.modelled] * rng.random((nbox, d))
            s_hi = s_lo + rng.random((nbox, d))  # some beyond the cell: clipped
            if nbox > 2:
                s_lo[1, 0] = np.nan
            inp = sub.input_values[rng.integers(0, len(sub.input_values), nbox)]
            got = op(cell, s_lo, s_hi, inp)
            sets = ag1_sets(sub, cell, s_lo, s_hi, inp, prob.u_lo, prob.u_hi)
            want = in_blocks(lambda *a: main_boxes(ref, *a), ref.block, *sets)
            assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()
            assert (op.evaluations, op.out_of_domain) == (ref.evaluations, ref.out_of_domain)
        outside += op.out_of_domain
        assert op.out_of_domain < op.evaluations
    assert outside > 0


def test_stacked_path_of_a_non_cooperative_model_with_a_compiled_flow():
    """Signs (+1, -1), δ = -1, and a model ``System.flow`` written in Python (its extent the stage minima's
    least and maxima's greatest): the exact operator's boxes and counts are main's, some rows outside."""
    from agrefine.boxes import Box
    from agrefine.obligations import ag1_sets
    from agrefine.obligations import make_reach
    from agrefine.systems import FlowResult

    prob = toy("competitive")
    rhs, calls = prob.system.rhs, []

    def compiled(x, u, w, tau, steps):
        seen = {}
        xt = rk4(lambda s, j: rhs(s, u, w), x, tau, steps, lambda mn, mx: seen.update(lo=mn, hi=mx))
        calls.append(x.shape[0])
        return FlowResult(xt, seen["lo"], seen["hi"], seen["lo"].min(), seen["hi"].max())

    prob.system.flow = compiled
    sub = prob.subsystems[0]
    op, ref = make_reach(prob, sub, "exact"), make_method(prob)
    assert not op.method._cooperative
    rng = np.random.default_rng(4)
    cell = Box([-2.5, -2.5], [0.0, 0.0])  # reaches beyond the checked domain [-2, 2]^2
    for nbox in (1, 3, 8, 2):
        s_lo = -2.6 + 2.4 * rng.random((nbox, 2))
        s_hi = s_lo + 0.5 * rng.random((nbox, 2))
        inp = sub.input_values[rng.integers(0, len(sub.input_values), nbox)]
        got = op(cell, s_lo, s_hi, inp)
        want = main_boxes(ref, *ag1_sets(sub, cell, s_lo, s_hi, inp, prob.u_lo, prob.u_hi))
        assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()
        assert (op.evaluations, op.out_of_domain) == (ref.evaluations, ref.out_of_domain)
    assert 0 < op.out_of_domain < op.evaluations
    assert calls[-8:] == [2, 2, 6, 6, 16, 16, 4, 4]  # each batch's corners through the model's flow: the operator, main
