"""Solve a whole problem in process: refine every subsystem, then compose.

This is what ``agrefine solve`` runs; the ROS graph does the same with one
process per subsystem and a coordinator.
"""
from __future__ import annotations

import time

import numpy as np

from .composition import ComposedController
from .controller_file import LocalController
from .errors import CompositionError
from .refinement import refine

__all__ = ["solve_problem", "region_summary"]


def region_summary(controller: ComposedController, max_listed: int = 10_000) -> dict:
    """``{count, volume_fraction, boxes}`` of the guaranteed region ``V_1^0 ⋒ … ⋒ V_m^0``.

    ``boxes`` lists them (``[[lo, hi] per state]``) up to ``max_listed``; beyond, it is ``None``
    and ``factors`` gives the box counts of the independent factors whose product it is.
    """
    comps = controller.guaranteed_components(0)
    count = int(np.prod([len(c) for c in comps], dtype=float))
    boxes = None
    if count <= max_listed:
        region, _ = controller.guaranteed_region(max_listed)
        boxes = [[[float(a), float(b)] for a, b in zip(region.lo[i], region.hi[i])] for i in range(len(region))]
    return {"count": count, "volume_fraction": controller.guaranteed_volume_fraction(), "boxes": boxes,
            "factors": [len(c) for c in comps]}


def solve_problem(problem, names=None, progress=None) -> dict:
    """Refine the subsystems ``names`` (default: all) and compose them.

    Returns ``{"results": [RefinementResult], "controllers": [LocalController],
    "composed": ComposedController or None, "composition_error": str or None,
    "guaranteed_region": dict or None, "seconds": float}``.
    """
    start = time.perf_counter()
    names = names or [s.name for s in problem.subsystems]
    results = [refine(problem, name, progress=progress) for name in names]
    controllers = [LocalController.from_result(r) for r in results]
    composed, error, region = None, None, None
    try:
        composed = ComposedController(controllers)
        region = region_summary(composed)
    except CompositionError as exc:
        error = str(exc)
    return {"results": results, "controllers": controllers, "composed": composed, "composition_error": error,
            "guaranteed_region": region, "seconds": time.perf_counter() - start}
