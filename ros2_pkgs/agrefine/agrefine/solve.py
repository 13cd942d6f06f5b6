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
    """``{count, volume_fraction, boxes, factors}`` of the guaranteed region ``V_1^0 ⋒ … ⋒ V_m^0``.

    The region is the Cartesian product of ``factors`` (``[{states, boxes}]``, one per group
    of subsystems sharing states; boxes as ``[[lo, hi] per state]``). ``boxes`` lists the
    product's boxes over all states when there are at most ``max_listed``, else ``None``.
    """
    def as_lists(s):
        return [[[float(a), float(b)] for a, b in zip(s.lo[i], s.hi[i])] for i in range(len(s))]

    comps = controller.guaranteed_components(0)
    count = int(np.prod([len(c) for c in comps], dtype=float))
    boxes = None
    if count <= max_listed:
        region, _ = controller.guaranteed_region(max_listed)
        boxes = as_lists(region)
    factors = [{"states": [controller.states[i] for i in c.dims], "boxes": as_lists(c)} for c in comps]
    return {"count": count, "volume_fraction": controller.guaranteed_volume_fraction(), "boxes": boxes,
            "factors": factors}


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
