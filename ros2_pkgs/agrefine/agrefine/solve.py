"""Solve a whole problem in process: refine every subsystem, then compose.

This is what ``agrefine solve`` runs; the ROS graph does the same with one
process per subsystem and a coordinator. A problem with a specification (``spec:``) first has its
plan derived: :func:`agrefine.spec.search_plans` refines along candidate plans until one succeeds.
"""
from __future__ import annotations

import time

from .composition import ComposedController
from .controller import LocalController
from .errors import CompositionError
from .refinement import refine
from .wire import region_document

__all__ = ["solve_problem"]


def solve_problem(problem, names=None, progress=None) -> dict:
    """Refine the subsystems ``names`` (default: all) and compose them.

    Returns ``{"results": [RefinementResult], "controllers": [LocalController],
    "composed": ComposedController or None, "composition_error": str or None,
    "guaranteed_region": dict (wire.region_document) or None, "seconds": float,
    "problem": the problem along its plan}``; a specification's problem also ``"plans"``: the
    :class:`~agrefine.spec.PlanSearch` (``"problem"`` is ``None`` if no plan succeeded; the results are
    those of the last plan refined).
    """
    if problem.plan is None:
        from .spec import search_plans
        search = search_plans(problem, progress=progress)
        return dict(search.out, plans=search, problem=search.planned)
    start = time.perf_counter()
    names = names or [s.name for s in problem.subsystems]
    results = [refine(problem, name, progress=progress) for name in names]
    controllers = [LocalController.from_result(r) for r in results]
    composed, error, region = None, None, None
    try:
        composed = ComposedController(controllers)
        region = region_document(composed)
    except CompositionError as exc:
        error = str(exc)
    return {"results": results, "controllers": controllers, "composed": composed, "composition_error": error,
            "guaranteed_region": region, "seconds": time.perf_counter() - start, "problem": problem}
