"""Both Jacobian-bound reach operators (mixed monotone, growth bound): soundness on sampled
trajectories, the integration-error check, the domain, and their one RK4 kernel."""
import numpy as np
import pytest
from jacobian_reach import (ROBOT_U, ROBOT_W, ROBOT_WIDTHS, ROBOT_X, building_operator, discrete_robots,
                            robots_operator, robots_team)
from sampled_reach import random_boxes, sampled_escapes

from agrefine.reach import growth_bound, mixed_monotone
from agrefine import systems
from agrefine.reach.growth_bound import GrowthBoundReach
from agrefine.reach.mixed_monotone import MixedMonotoneReach

METHODS = [MixedMonotoneReach, GrowthBoundReach]


@pytest.mark.parametrize("method", METHODS)
def test_building_contains_10k_sampled_trajectories(method, building8):
    rng = np.random.default_rng(12)
    boxes = random_boxes(rng, building8.x_lo, building8.x_hi, building8.u_lo, building8.u_hi, 200, np.full(8, 1.0))
    reach = building_operator(method, building8)
    escapes, count = sampled_escapes(rng, building8.system, building8.tau, boxes, reach(*boxes),
                                     building8.w_lo, building8.w_hi)
    assert count >= 10_000 and escapes == 0


@pytest.mark.parametrize("method", METHODS)
def test_robots_contain_10k_sampled_trajectories(method):
    rng = np.random.default_rng(13)
    system = robots_team()
    boxes = random_boxes(rng, *ROBOT_X, *ROBOT_U, 200, ROBOT_WIDTHS)
    reach = robots_operator(method, system)
    r_lo, r_hi = reach(*boxes)
    assert reach.out_of_domain == 0 and np.all(np.isfinite(r_lo))
    escapes, count = sampled_escapes(rng, system, 2.0, boxes, (r_lo, r_hi), -ROBOT_W, ROBOT_W)
    assert count >= 10_000 and escapes == 0


# The growth bound's centre ± radius is exact at the vertices for the affine rows: 1e-9 covers rounding.
@pytest.mark.parametrize("method, margin", [(MixedMonotoneReach, 0.0), (GrowthBoundReach, 1e-9)])
def test_discrete_time_contains_10k_sampled_successors(method, margin):
    rng = np.random.default_rng(15)
    system, jac = discrete_robots()
    boxes = random_boxes(rng, *ROBOT_X, *ROBOT_U, 200, ROBOT_WIDTHS)
    r_lo, r_hi = method(system, 1.0, -ROBOT_W, ROBOT_W, jac, margin=margin)(*boxes)
    escapes, count = sampled_escapes(rng, system, 1.0, boxes, (r_lo, r_hi), -ROBOT_W, ROBOT_W)
    assert count >= 10_000 and escapes == 0


@pytest.mark.parametrize("method", METHODS)
def test_integration_error_is_within_a_quarter_of_the_margin(method, building8):
    rng = np.random.default_rng(14)
    reach = building_operator(method, building8)
    boxes = random_boxes(rng, building8.x_lo, building8.x_hi, building8.u_lo, building8.u_hi, 48, np.full(8, 1.0))
    assert 0 < reach.integration_error(*boxes) <= reach.margin / 4
    system = robots_team()
    boxes = random_boxes(rng, *ROBOT_X, *ROBOT_U, 48, ROBOT_WIDTHS)
    rob = robots_operator(method, system)
    assert 0 < rob.integration_error(*boxes) <= rob.margin / 4
    assert robots_operator(method, system, steps=1).integration_error(*boxes) > rob.margin / 4  # the check can fail


@pytest.mark.parametrize("method", METHODS)
def test_leaving_the_domain_gives_unbounded_boxes(method):
    system = robots_team()
    dom = (np.tile([-np.inf, -np.inf, -0.6], 3), np.tile([np.inf, np.inf, 0.6], 3))
    reach = robots_operator(method, system, domain=dom)
    lo = np.tile([0.0, 0.0, 0.4], 3)[None].repeat(2, axis=0)
    u = np.tile([1.0, 0.0], 3)[None].repeat(2, axis=0)
    u[0, 1::2] = 0.3  # turning out of |θ| ≤ 0.6 within τ
    r_lo, _ = reach(lo, lo + 0.05, u, u)
    assert reach.out_of_domain == 1 and np.all(np.isinf(r_lo[0])) and np.all(np.isfinite(r_lo[1]))


# --- one RK4 kernel ------------------------------------------------------------------------

def _loop_rk4(g, s, h, steps):
    """The hand-written RK4 loop both operators had before they used ``systems.rk4`` (the
    oracle): the end state, every stage state ``(4 steps, N, m)`` and every slope."""
    stages, slopes = [], []
    for _ in range(steps):
        k1 = g(s)
        s2 = s + (h / 2) * k1
        k2 = g(s2)
        s3 = s + (h / 2) * k2
        k3 = g(s3)
        s4 = s + h * k3
        k4 = g(s4)
        s = s + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        stages += [s2, s3, s4, s]
        slopes += [k1, k2, k3, k4]
    return s, np.stack(stages), np.stack(slopes)


def _mixed_monotone_by_loop(reach, x0, u, w, m, c, steps):
    """:meth:`MixedMonotoneReach._integrate` written out (ε = +1, state spread ``m``)."""
    nbox, h = x0.shape[0] // 2, reach.tau / steps

    def g(x):
        s = np.einsum("nij,nj->ni", m, x[nbox:] - x[:nbox]) + c
        return np.array(reach.system.rhs(x, u, w), dtype=float) + np.concatenate([-s, s])

    x, stages, slopes = _loop_rk4(g, x0.copy(), h, steps)
    mn, mx = np.minimum(x0, stages.min(axis=0)), np.maximum(x0, stages.max(axis=0))
    move = (h * np.abs(slopes)).max(axis=0)
    return x, np.minimum(mn[:nbox], mn[nbox:]), np.maximum(mx[:nbox], mx[nbox:]), np.maximum(move[:nbox], move[nbox:])


def _growth_bound_by_loop(reach, xc, uc, wc, r, big, c, steps):
    """:meth:`GrowthBoundReach._integrate` written out."""
    n, h = xc.shape[1], reach.tau / steps

    def g(s):
        return np.concatenate([reach.system.rhs(s[:, :n], uc, wc), np.einsum("nij,nj->ni", big, s[:, n:]) + c], axis=1)

    s, stages, slopes = _loop_rk4(g, np.concatenate([xc, r], axis=1), h, steps)
    centre, rad = stages[..., :n], stages[..., n:]
    t_lo = np.minimum(xc - r, (centre - rad).min(axis=0))
    t_hi = np.maximum(xc + r, (centre + rad).max(axis=0))
    move = (h * (np.abs(slopes[..., :n]) + np.abs(slopes[..., n:]))).max(axis=0)
    return s[:, :n], s[:, n:], t_lo, t_hi, move


def test_both_methods_integrate_with_systems_rk4(monkeypatch):
    """Both operators call the one kernel, and their tubes equal the written-out loop's within 1e-12."""
    system = robots_team()
    rng = np.random.default_rng(16)
    lo, hi, u_lo, u_hi = random_boxes(rng, *ROBOT_X, *ROBOT_U, 64, ROBOT_WIDTHS)
    calls = []

    def counted(*args, **kw):
        calls.append(kw.get("on_step") is not None)
        return systems.rk4(*args, **kw)

    monkeypatch.setattr(mixed_monotone, "rk4", counted)
    monkeypatch.setattr(growth_bound, "rk4", counted)

    mm = robots_operator(MixedMonotoneReach, system)
    x0, u, w = mm._corners(lo, hi, u_lo, u_hi)
    m, c = mm._coefficients(lo - 1.0, hi + 1.0, u_lo, u_hi, discrete=False)
    assert np.any(m > 0)  # the robots are not monotone: the spread term is exercised
    got, want = mm._integrate(x0, u, w, m, c, 10), _mixed_monotone_by_loop(mm, x0, u, w, m, c, 10)
    assert calls == [True]
    for a, b in zip(got, want):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)

    gb = robots_operator(GrowthBoundReach, system)
    xc, uc, wc = gb._centre(lo, hi, u_lo, u_hi)
    big, c = gb._coefficients(lo - 1.0, hi + 1.0, u_lo, u_hi, discrete=False)
    args = (xc, uc, wc, (hi - lo) / 2, big, c, 10)
    got, want = gb._integrate(*args), _growth_bound_by_loop(gb, *args)
    assert calls == [True, True]
    for a, b in zip(got, want):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    # and a whole call: both operators' boxes go through rk4 (blocks of 512 rows: one call each)
    calls.clear()
    assert np.all(np.isfinite(mm(lo, hi, u_lo, u_hi)[0])) and np.all(np.isfinite(gb(lo, hi, u_lo, u_hi)[0]))
    assert len(calls) >= 2 and all(calls)


def test_rk4_on_step_sees_every_stage():
    """``on_step`` gets the four stage states and slopes of each step; ẋ = -x from 1 over 1 s in 4 steps."""
    seen = []
    x = systems.rk4(lambda x, j: -x, np.ones((1, 1)), 1.0, 4,
                    on_step=lambda stages, slopes: seen.append((len(stages), len(slopes), stages[-1].copy())))
    assert [s[:2] for s in seen] == [(4, 4)] * 4
    assert seen[-1][2][0, 0] == x[0, 0] and abs(x[0, 0] - np.exp(-1.0)) < 1e-4
