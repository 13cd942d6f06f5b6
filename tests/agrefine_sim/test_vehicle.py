"""SCOTS's vehicle (agrefine_sim.vehicle): its right-hand side is SCOTS's, its Jacobian bounds are sound,
it is not monotone, and its x–y plot is drawn."""
from types import SimpleNamespace

import numpy as np
import pytest

from agrefine.boxes import Box
from agrefine_sim.vehicle import vehicle


def scots_rhs(x, u):
    """examples/vehicle/vehicle.cc of SCOTS v0.2 (e3f1089), as written there."""
    alpha = np.arctan(np.tan(u[:, 1]) / 2.0)
    return np.stack([u[:, 0] * np.cos(alpha + x[:, 2]) / np.cos(alpha),
                     u[:, 0] * np.sin(alpha + x[:, 2]) / np.cos(alpha),
                     u[:, 0] * np.tan(u[:, 1])], axis=1)


def test_the_right_hand_side_is_scots():
    rng = np.random.default_rng(0)
    x = rng.uniform([0, 0, -3.5], [10, 10, 3.5], (1000, 3))
    u = rng.uniform(-1, 1, (1000, 2))
    w = rng.uniform(-0.05, 0.05, (1000, 3))
    system = vehicle()
    assert np.allclose(system.rhs(x, u, np.zeros((1000, 3))), scots_rhs(x, u), rtol=0, atol=1e-12)
    assert np.allclose(system.rhs(x, u, w), scots_rhs(x, u) + w, rtol=0, atol=1e-12)


def finite_differences(system, x, u, w, h=1e-6):
    out = []
    for which, base in ((0, x), (1, u), (2, w)):
        cols = []
        for j in range(base.shape[1]):
            plus, minus = [x, u, w], [x, u, w]
            bp, bm = base.copy(), base.copy()
            bp[:, j] += h
            bm[:, j] -= h
            plus[which], minus[which] = bp, bm
            cols.append((system.rhs(*plus) - system.rhs(*minus)) / (2 * h))
        out.append(np.stack(cols, axis=2))
    return out


def test_jacobian_bounds_contain_sampled_jacobians_and_the_model_is_not_monotone():
    rng = np.random.default_rng(1)
    system = vehicle()
    nbox, per = 400, 25
    x_lo = rng.uniform([0, 0, -3.5], [9, 9, 3.0], (nbox, 3))
    x_hi = x_lo + rng.uniform(0, [1, 1, 1.5], (nbox, 3))
    u_lo = rng.uniform(-1, 0.8, (nbox, 2))
    u_hi = np.minimum(u_lo + rng.uniform(0, 0.6, (nbox, 2)), 1)
    w_lo, w_hi = np.full((nbox, 3), -0.05), np.full((nbox, 3), 0.05)
    bounds = system.jacobian_bounds(x_lo, x_hi, u_lo, u_hi, w_lo, w_hi)
    idx = np.repeat(np.arange(nbox), per)
    draw = lambda lo, hi: lo[idx] + rng.random((idx.size, lo.shape[1])) * (hi[idx] - lo[idx])  # noqa: E731
    jx, ju, jw = finite_differences(system, draw(x_lo, x_hi), draw(u_lo, u_hi), draw(w_lo, w_hi))
    for j, lo, hi in ((jx, bounds[0], bounds[1]), (ju, bounds[2], bounds[3]), (jw, bounds[4], bounds[5])):
        lo, hi = (np.broadcast_to(a, (nbox,) + j.shape[1:])[idx] for a in (lo, hi))
        assert np.all(j >= lo - 1e-6) and np.all(j <= hi + 1e-6)
    one = [np.array([v], dtype=float) for v in ([0, 0, -1], [1, 1, 1], [0.5, 0], [0.6, 0], [0] * 3, [0] * 3)]
    jx_lo, jx_hi = system.jacobian_bounds(*one)[:2]
    assert jx_lo[0, 0, 2] < 0 < jx_hi[0, 0, 2]  # ∂ẋ/∂θ changes sign with θ: no orthant order


def test_steering_beyond_the_bounds_domain_is_refused():
    z = np.zeros((1, 3))
    with pytest.raises(ValueError, match="steering angles beyond"):
        vehicle().jacobian_bounds(z, z + 1, np.array([[0.0, -1.6]]), np.array([[1.0, 0.0]]), z, z)


def test_the_plot_shows_paths_obstacles_and_target(tmp_path):
    problem = SimpleNamespace(
        plan=[Box([0, 0, -1], [1, 1, 1]), Box([1, 0, -1], [2, 1, 1])], x_lo=np.array([0.0, 0, -3.5]),
        x_hi=np.array([10.0, 10, 3.5]),
        spec=SimpleNamespace(avoid=(Box([1, 0, -4], [1.2, 9, 4]),), reach=Box([9, 0, -3.5], [9.5, 0.5, 3.5])))
    t = np.linspace(0, 3, 11)
    traj = np.stack([np.stack([t, 0.5 + 0 * t, 0 * t], axis=1)] * 2)
    path = vehicle().plot(problem, t, traj, tmp_path / "xy.png")
    assert path.stat().st_size > 5000
