"""Specifications instead of hand-written plans: reach-avoid-stay, plans derived and retried.

:mod:`~agrefine.spec.specification` (the ``spec:`` section: :class:`Spec`, whether a plan satisfies it),
:mod:`~agrefine.spec.coarse` (the coarse abstraction of each subsystem: transitions and dwell estimates
from reach sets of whole cells), :mod:`~agrefine.spec.candidates` (timed paths, fewest periods first, and
the joint plan every subsystem refines along), :mod:`~agrefine.spec.memo` (reach boxes shared by positions
and candidates) and :mod:`~agrefine.spec.search` (:func:`search_plans`: refine along a candidate, derive
the next from a failure, skip candidates with a tail a subsystem failed on).
"""
from .search import Attempt, PlanSearch, search_plans
from .specification import Spec, spec_from_mapping

__all__ = ["Spec", "spec_from_mapping", "Attempt", "PlanSearch", "search_plans"]
