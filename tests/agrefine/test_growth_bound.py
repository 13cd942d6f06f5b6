"""The growth-bound reach operator: it contains the true corners (soundness and the shared
checks: test_jacobian_reach.py)."""
import numpy as np
from jacobian_reach import building_operator, monotone_boxes
from sampled_reach import random_boxes

from agrefine.reach.growth_bound import GrowthBoundReach


def test_building_boxes_contain_the_monotone_corner_states(building8):
    """The monotone box is spanned by two true trajectories (plus its margin): any sound box holds them."""
    rng = np.random.default_rng(21)
    boxes = random_boxes(rng, building8.x_lo, building8.x_hi, building8.u_lo, building8.u_hi, 2000, np.full(8, 1.0))
    reach = building_operator(GrowthBoundReach, building8)
    lo, hi = reach(*boxes)
    m_lo, m_hi = monotone_boxes(building8, boxes)
    margin = building8.reach.margin
    assert reach.evaluations == 2000 and reach.out_of_domain == 0
    assert np.all(lo <= m_lo + margin) and np.all(hi >= m_hi - margin)
    assert np.mean(hi - lo) > np.mean(m_hi - m_lo)  # looser: it ignores the cooperative signs
