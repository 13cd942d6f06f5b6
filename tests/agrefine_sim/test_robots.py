"""The robots plant: coupled, not monotone, sound Jacobian bounds; robots3.yaml refines."""
from pathlib import Path

import numpy as np
import pytest

from agrefine.errors import ProblemError
from agrefine.reach.checks import jacobian_signs, orthant_signs
from agrefine.reach import reach_method
from agrefine.problem import load_problem
from agrefine.refinement import Refiner
from agrefine_sim.building_bounds import building_jacobian_bounds
from agrefine_sim.robots import robots

CONFIG = Path(__file__).resolve().parents[2] / "config"


def robots3():
    return load_problem(CONFIG / "robots3.yaml")


def finite_difference_jacobians(system, x, u, w, h=1e-6):
    out = []
    for which, base in ((0, x), (1, u), (2, w)):
        cols = []
        for j in range(base.shape[1]):
            args_p, args_m = [x, u, w], [x, u, w]
            bp, bm = base.copy(), base.copy()
            bp[:, j] += h
            bm[:, j] -= h
            args_p[which], args_m[which] = bp, bm
            cols.append((system.rhs(*args_p) - system.rhs(*args_m)) / (2 * h))
        out.append(np.stack(cols, axis=2))  # (N, n, k)
    return out


def assert_bounds_hold(system, bounds, x_lo, x_hi, u_lo, u_hi, w_lo, w_hi, rng, per_box=20):
    b = bounds(x_lo, x_hi, u_lo, u_hi, w_lo, w_hi)
    idx = np.repeat(np.arange(x_lo.shape[0]), per_box)
    draw = lambda lo, hi: lo[idx] + rng.random((idx.size, lo.shape[1])) * (hi[idx] - lo[idx])  # noqa: E731
    jx, ju, jw = finite_difference_jacobians(system, draw(x_lo, x_hi), draw(u_lo, u_hi), draw(w_lo, w_hi))
    for j, lo, hi in ((jx, b[0], b[1]), (ju, b[2], b[3]), (jw, b[4], b[5])):
        lo, hi = (np.broadcast_to(a, (x_lo.shape[0],) + j.shape[1:])[idx] for a in (lo, hi))
        assert np.all(j >= lo - 1e-6) and np.all(j <= hi + 1e-6)


def test_robot_jacobian_bounds_contain_sampled_jacobians():
    rng = np.random.default_rng(0)
    system = robots(offsets={2: {1: -2.0}, 3: {2: -2.0}}, k=0.05)
    nbox = 300
    x_lo = rng.uniform(-4, 4, (nbox, 9))
    x_hi = x_lo + rng.uniform(0, 3, (nbox, 9))
    u_lo = rng.uniform(-1, 1, (nbox, 6))
    u_hi = u_lo + rng.uniform(0, 1, (nbox, 6))
    w = np.zeros((nbox, 9))
    assert_bounds_hold(system, system.jacobian_bounds, x_lo, x_hi, u_lo, u_hi, w - 0.1, w + 0.1, rng)


def test_building_jacobian_bounds_contain_sampled_jacobians():
    rng = np.random.default_rng(1)
    prob = load_problem(CONFIG / "building8.yaml")
    nbox = 200
    x_lo = prob.x_lo + rng.random((nbox, 8)) * 8
    x_hi = x_lo + rng.random((nbox, 8)) * 2
    u_lo = prob.u_lo + rng.random((nbox, 8)) * 0.5
    u_hi = np.minimum(u_lo + 0.5, prob.u_hi)
    w_lo, w_hi = np.broadcast_to(prob.w_lo, (nbox, 4)), np.broadcast_to(prob.w_hi, (nbox, 4))
    assert_bounds_hold(prob.system, building_jacobian_bounds(prob.raw["system"]["params"]),
                       x_lo, x_hi, u_lo, u_hi, w_lo, w_hi, rng)


def test_robots3_is_coupled_and_not_monotone():
    prob = robots3()
    assert prob.reach.method == "auto" and reach_method(prob) == "growth_bound"
    jx, ju, jw = jacobian_signs(prob.system, prob.x_lo, prob.x_hi, prob.u_lo, prob.u_hi, prob.w_lo, prob.w_hi)
    i = prob.system.states.index
    assert jx[i("x1"), i("th1")] == 2  # -v sin θ changes sign
    assert jx[i("y2"), i("y1")] == 1 and jx[i("y3"), i("y2")] == 1  # followers depend on their leaders
    with pytest.raises(ProblemError, match="not monotone"):
        orthant_signs(jx, ju, jw)
    observed = {s.name: prob.state_names(s.observed) for s in prob.subsystems}
    assert observed == {"R1": [], "R2": ["y1"], "R3": ["y2"]}


def test_leader_refines_with_the_method_auto_picks():
    prob = robots3()
    result = Refiner(prob, prob.subsystem("R1")).run()
    assert result.status == "solved", result.reason
    assert result.reach_method == "growth_bound" and result.summary()["reach_method"] == "growth_bound"
    assert result.out_of_domain == 0 and all(v > 0 for v in result.valid_symbols.values())
    assert result.evaluations > 0


def test_formation_term_vanishes_in_formation_and_pulls_followers_back():
    prob = robots3()
    i = prob.system.states.index
    x = np.zeros((2, 9))
    x[:, [i("y1"), i("y2"), i("y3")]] = [5.0, 3.0, 1.0]  # offsets -2, -2: in formation
    x[1, i("y2")] = 3.5  # robot 2 half a metre too far up
    f = prob.system.rhs(x, np.zeros((2, 6)), np.zeros((2, 9)))
    assert np.allclose(f[0], 0.0)
    assert f[1, i("y2")] == pytest.approx(-0.05 * 0.5) and f[1, i("y3")] == pytest.approx(0.05 * 0.5)
    with pytest.raises(ValueError, match="no neighbour"):
        robots(offsets={3: {1: 1.0}})  # robot 3 follows robot 2 only
