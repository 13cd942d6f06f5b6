"""Reach methods: sound boxes ``RS̄`` of reachable sets, and the reach operators of a problem.

The family (each member implements :class:`~agrefine.reach.base.ReachMethod`):
:class:`~agrefine.reach.monotone.MonotoneReach` (corner trajectories of a monotone system),
:class:`~agrefine.reach.mixed_monotone.MixedMonotoneReach` (the embedding system from Jacobian
bounds) and :class:`~agrefine.reach.growth_bound.GrowthBoundReach` (a centre trajectory and a growth
bound), with the model checks they rest on (:mod:`agrefine.reach.checks`) and the a priori enclosure of
the Jacobian-bound methods (:mod:`agrefine.reach.enclosure`).

``reach.method`` of the problem file picks the method (:data:`METHODS`, with its factory
:func:`make_method`); ``reach.operator``, the form of ``RS_i^AG1`` built on it, is the registry
:data:`agrefine.obligations.FORMS` beside its factory :func:`agrefine.obligations.make_reach`.
:func:`reach_method` resolves
``auto`` and runs the chosen method's checks (:mod:`agrefine.reach.checks`) once per
problem and settings, so no operator exists for a problem whose method does not apply or
whose integration error could exceed its margin. The monotone operator may only use states
of :func:`~agrefine.reach.checks.sign_domain`, where the signs were checked; the methods on
Jacobian bounds those of the model's domain (``System.domain``), where its bounds hold —
beyond it reach sets are unbounded.

``auto`` takes ``monotone`` if the model is monotone for some orthant order on the domain
(its two corner trajectories, true trajectories, are the tightest box); else, if the model
gives Jacobian bounds (``System.jacobian_bounds``), whichever of ``mixed_monotone`` and
``growth_bound`` gives the smaller total width on the
:func:`~agrefine.reach.checks.probe_boxes` (48 boxes; ties: ``mixed_monotone``) — neither
contains the other in general: the embedding pays a sign-indefinite entry over the box's
width, the growth bound pays every entry by its magnitude but around the centre; else an
error naming what is missing.
"""
from __future__ import annotations

import numpy as np

from ..errors import NotMonotone, ProblemError
from .base import JacobianReach, ReachMethod
from .checks import check_affine, check_embedding_integration, check_model, probe_boxes, sign_domain
from .growth_bound import GrowthBoundReach
from .linear import LinearReach
from .mixed_monotone import MixedMonotoneReach
from .monotone import MonotoneReach

__all__ = ["ReachMethod", "JacobianReach", "LinearReach", "MonotoneReach", "MixedMonotoneReach", "GrowthBoundReach",
           "METHODS", "reach_method", "make_method"]

#: ``reach.method`` -> the class computing reach boxes ``RS̄``, tightest first (``auto``'s order).
METHODS = {"linear": LinearReach, "monotone": MonotoneReach, "mixed_monotone": MixedMonotoneReach,
           "growth_bound": GrowthBoundReach}


def reach_method(problem) -> str:
    """The name of the reach method of ``problem`` (``reach.method``, ``auto`` resolved), checked.

    ``auto`` takes ``linear`` for a model that declares ``System.affine``. ``linear``:
    :func:`~agrefine.reach.checks.check_affine`; ``monotone``: :func:`~agrefine.reach.checks.check_model`;
    ``mixed_monotone``,
    ``growth_bound``: the model gives Jacobian bounds and the method's integration error is
    within ``margin / 4`` (:func:`~agrefine.reach.checks.check_embedding_integration`).
    Raises :class:`ProblemError`; the result is kept in ``problem.checked_method``.
    """
    if problem.checked_method is not None and problem.checked_method[0] == problem.reach:
        return problem.checked_method[1]
    wanted = problem.reach.method
    name = wanted
    if wanted == "auto" and problem.system.affine is not None:
        name = "linear"  # the exact hull of an affine image: no box of any method is smaller
    elif wanted == "auto":
        try:
            check_model(problem)
            name = "monotone"
        except NotMonotone as exc:
            if problem.system.jacobian_bounds is None:
                raise ProblemError(f"reach.method auto: the model is not monotone on the domain ({exc}) and gives "
                                   "no Jacobian bounds (System.jacobian_bounds) for mixed_monotone") from None
            name = _tighter(problem, ("mixed_monotone", "growth_bound"))
    if name == "linear":
        check_affine(problem)
    elif name == "monotone":
        check_model(problem)
    else:
        if problem.system.jacobian_bounds is None:
            raise ProblemError(f"reach.method {name}: the model gives no Jacobian bounds (System.jacobian_bounds)")
        check_embedding_integration(problem, _build(problem, name, problem.reach.rk4_steps, None))
    problem.checked_method = (problem.reach, name)
    return name


def _tighter(problem, names):
    """The method of ``names`` with the smallest total box width on the probe boxes (first on ties)."""
    boxes = probe_boxes(problem)
    widths = []
    for name in names:
        lo, hi = _build(problem, name, problem.reach.rk4_steps, None)(*boxes)
        widths.append(float(np.sum(np.where(np.isfinite(hi - lo), hi - lo, 1e300))))
    return names[int(np.argmin(widths))]


def _build(problem, name, steps, signs):
    cls = METHODS[name]
    if cls.needs == "signs":
        need, domain = {"signs": signs}, sign_domain(problem)
    elif cls.needs == "affine":
        need, domain = {}, problem.system.domain
    else:
        need, domain = {"jacobian": problem.system.jacobian_bounds}, problem.system.domain
    return cls(problem.system, problem.tau, problem.w_lo, problem.w_hi, **need, steps=int(steps),
               margin=float(problem.reach.margin), domain=domain)


def make_method(problem, rk4_steps: int = None):
    """A fresh (zero-count) reach-box operator ``RS̄`` of :func:`reach_method` for the whole system.

    rk4_steps: RK4 steps per period (default: the file's ``reach.rk4_steps``).
    """
    name = reach_method(problem)
    signs = check_model(problem) if name == "monotone" else None
    return _build(problem, name, rk4_steps or problem.reach.rk4_steps, signs)
