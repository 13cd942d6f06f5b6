"""The input a controller applies at a state and plan step, asked from outside (a service, a tool).

:func:`control_input` answers one request ``(x, k)`` for a local controller ``C_i``
(:class:`~agrefine.controller.LocalController`) or the composed ``C_c^X``
(:class:`~agrefine.composition.ComposedController`): a :class:`ControlAnswer` — the input, or
why there is none. It trusts nothing of the request: the state must have one finite value per
state of the problem, the step be an integer of the plan. ROS-free: the nodes' ``control_input``
services (``agrefine_interfaces/srv/ControlInput``) are thin wrappers around it.
"""
from __future__ import annotations

import math
from typing import Any, List, NamedTuple, Sequence

import numpy as np

from .controller import LocalController
from .errors import OutsideGuarantee

__all__ = ["ControlAnswer", "control_input"]


class ControlAnswer(NamedTuple):
    """``valid``; ``input`` ``(p,)`` (empty unless valid) in the order of ``inputs`` (names);
    ``position`` the plan position of the step (0 when the step is not of the plan); ``reason``
    (empty when valid)."""

    valid: bool
    input: List[float]
    inputs: List[str]
    position: int
    reason: str


def control_input(controller: Any, state: Sequence[float], k: Any) -> ControlAnswer:
    """What ``controller`` applies at state ``state`` (``(n,)``, the problem's state order) and plan
    step ``k``; never raises for a bad request (the answer says what is wrong)."""
    local = isinstance(controller, LocalController)  # its own inputs J_i; else the composed, all
    names = ([controller.input_names[j] for j in controller.inputs] if local else list(controller.input_names))
    n = len(controller.states)

    def refused(reason: str, position: int = 0) -> ControlAnswer:
        return ControlAnswer(False, [], names, position, reason)

    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        return refused(f"step {k!r}: not a plan step (an integer ≥ 0)")
    if len(state) != n:
        return refused(f"state: {len(state)} values, the problem has {n} states ({', '.join(controller.states)})")
    x = np.array(state, dtype=float)
    if not all(math.isfinite(v) for v in x.tolist()):
        return refused("state: not finite")
    first = controller if local else controller.controllers[0]
    try:
        position = first.position(int(k))
    except OutsideGuarantee as exc:
        return refused(str(exc))
    try:
        u = controller.input(x, int(k))
    except OutsideGuarantee as exc:
        return refused(f"outside the guaranteed region: {exc}", position)
    return ControlAnswer(True, [float(v) for v in np.asarray(u).reshape(-1)], names, position, "")
