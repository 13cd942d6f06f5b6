"""The mixed-monotone reach operator: no looser than monotone, tight on the robots, exact where
the map is monotone (soundness and the shared checks: test_jacobian_reach.py)."""
import numpy as np
import pytest
from jacobian_reach import (ROBOT_U, ROBOT_W, ROBOT_WIDTHS, ROBOT_X, building_operator, discrete_robots,
                            monotone_boxes, robots_operator, robots_team)
from sampled_reach import random_boxes

from agrefine.reach.mixed_monotone import MixedMonotoneReach


def test_building_boxes_contain_the_monotone_ones(building8):
    rng = np.random.default_rng(11)
    boxes = random_boxes(rng, building8.x_lo, building8.x_hi, building8.u_lo, building8.u_hi, 2000, np.full(8, 1.0))
    reach = building_operator(MixedMonotoneReach, building8)
    lo, hi = reach(*boxes)
    m_lo, m_hi = monotone_boxes(building8, boxes)
    assert reach.evaluations == 2000 and reach.out_of_domain == 0
    assert np.all(lo <= m_lo) and np.all(hi >= m_hi)
    # The building is cooperative: no spread term, the same two corner trajectories.
    assert np.allclose(lo, m_lo, atol=1e-9) and np.allclose(hi, m_hi, atol=1e-9)


def test_robots_boxes_are_tight_enough_to_plan_with():
    """A quarter-cell box moves about v τ and grows by less than a metre in x."""
    lo = np.array([[0.0, 4.0, -0.125, 0.0, 2.0, -0.125, 0.0, 0.0, -0.125]])
    hi = lo + np.tile([0.5, 0.5, 0.25], 3)
    u = np.tile([1.0, 0.0], 3)[None]
    r_lo, r_hi = robots_operator(MixedMonotoneReach, robots_team())(lo, hi, u, u)
    assert np.all(r_lo[0, ::3] > 1.8) and np.all(r_hi[0, ::3] - r_lo[0, ::3] < 0.5 + 1.0)


def test_discrete_time_is_exact_where_the_map_is_monotone():
    """θ+ = θ + h (ω + w_θ) spans the box, the ω range and W."""
    rng = np.random.default_rng(15)
    system, jac = discrete_robots()
    boxes = random_boxes(rng, *ROBOT_X, *ROBOT_U, 200, ROBOT_WIDTHS)
    r_lo, r_hi = MixedMonotoneReach(system, 1.0, -ROBOT_W, ROBOT_W, jac, margin=0.0)(*boxes)
    th, om = np.arange(2, 9, 3), np.arange(1, 6, 2)
    want = boxes[1][:, th] - boxes[0][:, th] + 0.2 * (boxes[3][:, om] - boxes[2][:, om] + 2 * ROBOT_W[th])
    assert np.allclose(r_hi[:, th] - r_lo[:, th], want, atol=1e-12)


@pytest.mark.parametrize("bad", [(np.zeros((9, 9)),) * 5, "no bounds"])
def test_malformed_jacobian_bounds_are_refused(bad):
    reach = MixedMonotoneReach(robots_team(), 2.0, -ROBOT_W, ROBOT_W, bad)
    with pytest.raises((ValueError, TypeError)):
        reach(np.zeros((1, 9)), np.ones((1, 9)), np.ones((1, 6)), np.ones((1, 6)))
