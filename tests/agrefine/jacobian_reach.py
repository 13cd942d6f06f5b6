"""Shared by the mixed-monotone and growth-bound tests: the robots team, its boxes, both operators."""
import copy
import os

import numpy as np

from agrefine.reach.enclosure import jacobian_bounds_over
from agrefine.reach.checks import sign_domain
from agrefine.reach import make_method
from agrefine.problem import problem_from_dict
from agrefine.systems import System
from agrefine_sim.building_bounds import building_jacobian_bounds
from agrefine_sim.robots import robots

__all__ = ["ROBOT_W", "ROBOT_X", "ROBOT_U", "ROBOT_WIDTHS", "monotone_boxes", "building_operator", "robots_team",
           "robots_operator", "discrete_robots"]

#: Disturbance half-width (9,), state box (lo, hi) (9,) and input box (6,) of the robot queries.
ROBOT_W = np.tile([0.02, 0.02, 0.01], 3)
ROBOT_X = (np.tile([0.0, 0.0, -0.5], 3), np.tile([8.0, 6.0, 0.5], 3))
ROBOT_U = (np.tile([0.5, -0.3], 3), np.tile([1.5, 0.3], 3))
#: Largest box widths (m, m, rad) of the random robot boxes.
ROBOT_WIDTHS = np.tile([1.0, 1.0, 0.5], 3)


def monotone_boxes(problem, boxes):
    """Today's monotone operator on the same boxes (the one place that names its factory), on the
    model's numpy path: the Jacobian-bound methods integrate with numpy, so the two are compared in
    the same arithmetic (the building's compiled kernel sums BLAS's products in another order)."""
    previous = os.environ.get("AGREFINE_NO_KERNEL")
    os.environ["AGREFINE_NO_KERNEL"] = "1"  # read when the model is made
    try:
        problem = problem_from_dict(copy.deepcopy(problem.raw), source=problem.source)
    finally:
        if previous is None:
            del os.environ["AGREFINE_NO_KERNEL"]
        else:
            os.environ["AGREFINE_NO_KERNEL"] = previous
    return make_method(problem)(*boxes)


def building_operator(method, problem):
    """``method`` (MixedMonotoneReach or GrowthBoundReach) on the building, with its Jacobian bounds."""
    return method(problem.system, problem.tau, problem.w_lo, problem.w_hi,
                  building_jacobian_bounds(problem.raw["system"]["params"]),
                  steps=problem.reach.rk4_steps, margin=problem.reach.margin, domain=sign_domain(problem))


def robots_team():
    """Three unicycles in a column (offsets -2 m), gain 0.1/s."""
    return robots(offsets={2: {1: -2.0}, 3: {2: -2.0}}, k=0.1)


def robots_operator(method, system, steps=10, **kw):
    """``method`` on the robots: τ = 2 s, W = [-ROBOT_W, ROBOT_W], margin 1e-4 unless given."""
    kw.setdefault("margin", 1e-4)
    return method(system, 2.0, -ROBOT_W, ROBOT_W, system.jacobian_bounds, steps=steps, **kw)


def discrete_robots(h=0.2):
    """The robots' Euler map ``x+ = x + h f(x, u, w)``: a non-monotone discrete-time system, and its bounds."""
    cont = robots_team()
    bounds = cont.jacobian_bounds

    def jac(*box):
        jx_lo, jx_hi, ju_lo, ju_hi, jw_lo, jw_hi = jacobian_bounds_over(bounds, *box)
        eye = np.eye(cont.n)
        return eye + h * jx_lo, eye + h * jx_hi, h * ju_lo, h * ju_hi, h * jw_lo, h * jw_hi

    return System(rhs=lambda x, u, w: x + h * cont.rhs(x, u, w), states=cont.states, inputs=cont.inputs,
                  disturbances=cont.disturbances, kind="discrete"), jac
