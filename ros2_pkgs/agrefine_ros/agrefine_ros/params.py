"""The parameters of a node as data: declared from one table, listed by ``--help``.

Each node module has ``PARAMETERS``, a tuple of :class:`Param`; the node declares them with
:func:`declare` and its ``main`` answers ``-h``/``--help`` with :func:`help_text`
(``agrefine node NAME --help``). A command-line value of the wrong type (``-p seed:=abc``)
becomes a one-line :class:`ParameterError` naming the parameter (the node exits 2).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence

__all__ = ["RATE_PARAM", "STEPS_PARAM", "Param", "ParameterError", "declare", "help_text", "last_step",
           "wants_help"]

_TYPES = {bool: "bool", int: "int", float: "float", str: "string"}


class ParameterError(ValueError):
    """A parameter's value has the wrong type or is invalid (one line, names the parameter)."""


@dataclass(frozen=True)
class Param:
    """``name``, ``default`` (its Python type is the parameter's, unless ``type`` is given),
    ``description``; ``dynamic``: any type accepted (rclpy ``dynamic_typing``)."""

    name: str
    default: Any
    description: str
    type: str = ""
    dynamic: bool = False

    @property
    def default_text(self) -> str:
        """The default as written on a command line (``true``, ``0``, ``''``, ``None`` = unset)."""
        return ("true" if self.default else "false") if isinstance(self.default, bool) else repr(self.default)

    @property
    def type_name(self) -> str:
        if self.type:
            return self.type
        if isinstance(self.default, list):
            return f"{_TYPES.get(type(self.default[0]), 'any') if self.default else 'any'}[]"
        return _TYPES.get(type(self.default), "any")


#: The simulator's speed, which the coordinator's liveness deadline needs too: one row for both.
RATE_PARAM = Param("rate", 7200.0, "the simulator's sim seconds per wall second (7200: tau = 1800 s "
                                   "in 0.25 s); the coordinator's liveness deadline", type="float", dynamic=True)


#: The run's last plan step, which the coordinator (its final verdict) and the simulator (where it holds
#: the clock) both need: one row for both. Unset (or ``''``, what a launch file passes for an empty
#: argument): ``r`` of a finite plan; a lasso plan runs until it is stopped.
STEPS_PARAM = Param("steps", None, "the run's last plan step (unset or '': r of a finite plan, none for a "
                                   "lasso plan: it runs until stopped)", type="int", dynamic=True)


def last_step(value: Any, plan: Any) -> Optional[int]:
    """The last plan step of a run of ``plan`` (:class:`agrefine.plan.Plan`) given the ``steps``
    parameter's ``value``: ``None`` (a lasso run until stopped) or an int; :class:`ParameterError`
    unless ``value`` is unset, ``''`` or an integer ≥ 0 (≤ ``r`` for a finite plan)."""
    if value is None or value == "":
        return plan.horizon
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ParameterError(f"parameter 'steps': expected an integer >= 0 or '' (none), got {value!r}")
    if not plan.lasso and value > plan.horizon:
        raise ParameterError(f"parameter 'steps': {value} is beyond the plan's last step, {plan.horizon}")
    return int(value)


def declare(node: Any, params: Sequence[Param]) -> Dict[str, Any]:
    """Declare ``params`` on ``node``; return ``{name: value}``. Raises :class:`ParameterError`."""
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    values: Dict[str, Any] = {}
    for p in params:
        descriptor = ParameterDescriptor(description=p.description, dynamic_typing=p.dynamic)
        try:
            values[p.name] = node.declare_parameter(p.name, p.default, descriptor).value
        except InvalidParameterTypeException as exc:
            raise ParameterError(f"parameter '{p.name}': expected {p.type_name} "
                                 f"(default {p.default!r}), got {_given(exc)}") from None
        except InvalidParameterValueException as exc:
            raise ParameterError(f"parameter '{p.name}': invalid value ({exc})") from None
    return values


def _given(exc: Exception) -> str:
    """``'abc' (string)`` out of rclpy's "Trying to set parameter 'x' to 'abc' of type 'STRING'..."."""
    m = re.search(r" to '(.*)' of type '(\w+)'", str(exc))
    return f"'{m.group(1)}' ({m.group(2).lower()})" if m else str(exc).splitlines()[0]


def wants_help(argv: Optional[Sequence[str]]) -> bool:
    """Whether ``argv`` asks for help (``-h``/``--help`` before any ``--ros-args``)."""
    args = list(argv or [])
    if "--ros-args" in args:
        args = args[:args.index("--ros-args")]
    return "-h" in args or "--help" in args


def help_text(prog: str, summary: str, params: Sequence[Param]) -> str:
    """``usage``, ``summary`` and one line per parameter: name, type, default, description."""
    width = max(len(p.name) for p in params)
    tw = max(len(p.type_name) for p in params)
    lines = [f"usage: {prog} [--ros-args -p NAME:=VALUE ... | --params-file FILE]", "",
             summary.strip(), "", "parameters (name, type, default):"]
    for p in params:
        lines.append(f"  {p.name:<{width}}  {p.type_name:<{tw}}  {p.default_text:<10}  {p.description}")
    return "\n".join(lines)
