"""Wire format of the closed loop: ``/building/state`` and ``/building/input``.

Both topics carry ``std_msgs/Float64MultiArray`` with a *labelled* one-dimensional layout
(part of the contract between the simulator and the coordinator):

* ``/building/state``: ``layout.dim = [MultiArrayDimension(label="t,k,T1,…,Tn", size=n+2,
  stride=n+2)]``, ``data = [t, k, x_1 … x_n]`` (``t`` in sim seconds, ``k`` the plan step).
* ``/building/input``: label ``"k,u1,…,up"``, ``data = [k, u_1 … u_p]``; the simulator
  applies an input only if its ``k`` is the step it is holding at.

QoS of both: RELIABLE + TRANSIENT_LOCAL, KEEP_LAST depth 1 (:func:`latched_qos`): the
loop is lock-step, only the newest value matters, and a late joiner (a restarted
coordinator) must get the last state.

The array layout logic (:func:`pack_state`, :func:`unpack_state`, :func:`pack_input`,
:func:`unpack_input`) is pure Python and works on ``(label, size, stride, data)``; only
:func:`to_msg` / :func:`from_msg` touch ``std_msgs`` (imported lazily).
"""
from __future__ import annotations

import math
from typing import Any, List, NamedTuple, Optional, Sequence, Tuple

__all__ = [
    "INPUT_TOPIC", "STATE_TOPIC", "MessageFormatError", "Packed", "from_msg", "latched_qos", "reliable_qos",
    "pack_input", "pack_state", "to_msg", "unpack_input", "unpack_state",
]

STATE_TOPIC = "/building/state"
INPUT_TOPIC = "/building/input"


class MessageFormatError(ValueError):
    """A state/input array does not follow the labelled layout."""


class Packed(NamedTuple):
    """A one-dimensional labelled array: ``label``, ``size``, ``stride``, ``data``."""

    label: str
    size: int
    stride: int
    data: List[float]


def _floats(values: Sequence[float], what: str) -> List[float]:
    out = [float(v) for v in values]
    if not all(math.isfinite(v) for v in out):
        raise MessageFormatError(f"{what} has non-finite values: {out}")
    return out


def pack_state(t: float, k: int, x: Sequence[float], states: Sequence[str]) -> Packed:
    """``(label "t,k,T1,…", size n+2, stride n+2, [t, k, x…])``."""
    xs = _floats(x, "state")
    if len(xs) != len(states):
        raise MessageFormatError(f"state has {len(xs)} values for {len(states)} names")
    label = ",".join(["t", "k", *states])
    data = [float(t), float(int(k)), *xs]
    return Packed(label, len(data), len(data), data)


def pack_input(k: int, u: Sequence[float], inputs: Sequence[str]) -> Packed:
    """``(label "k,u1,…", size p+1, stride p+1, [k, u…])``."""
    us = _floats(u, "input")
    if len(us) != len(inputs):
        raise MessageFormatError(f"input has {len(us)} values for {len(inputs)} names")
    label = ",".join(["k", *inputs])
    data = [float(int(k)), *us]
    return Packed(label, len(data), len(data), data)


def _check(packed: Packed, head: Sequence[str], names: Optional[Sequence[str]], what: str) -> List[str]:
    label, size, stride, data = packed
    fields = label.split(",") if label else []
    if fields[:len(head)] != list(head):
        raise MessageFormatError(f"{what}: label {label!r} does not start with {','.join(head)}")
    if size != len(fields) or stride != len(fields) or len(data) != len(fields):
        raise MessageFormatError(
            f"{what}: label has {len(fields)} fields, size {size}, stride {stride}, "
            f"{len(data)} values (all must be equal)")
    if names is not None and fields[len(head):] != list(names):
        raise MessageFormatError(
            f"{what}: names {fields[len(head):]} do not match the problem's {list(names)}")
    return fields


def _step(value: float, what: str) -> int:
    if not math.isfinite(value) or value != int(value) or value < 0:
        raise MessageFormatError(f"{what}: step k = {value} is not a non-negative integer")
    return int(value)


def unpack_state(packed: Packed, states: Optional[Sequence[str]] = None) -> Tuple[float, int, List[float]]:
    """``(t, k, x)`` of a packed state; with ``states``, the labels must match them."""
    _check(packed, ("t", "k"), states, "state")
    data = packed.data
    return float(data[0]), _step(data[1], "state"), [float(v) for v in data[2:]]


def unpack_input(packed: Packed, inputs: Optional[Sequence[str]] = None) -> Tuple[int, List[float]]:
    """``(k, u)`` of a packed input; with ``inputs``, the labels must match them."""
    _check(packed, ("k",), inputs, "input")
    data = packed.data
    return _step(data[0], "input"), [float(v) for v in data[1:]]


# --- ROS message objects -------------------------------------------------------------------

def to_msg(packed: Packed) -> Any:
    """A ``std_msgs/Float64MultiArray`` with the labelled layout."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

    return Float64MultiArray(
        layout=MultiArrayLayout(dim=[MultiArrayDimension(
            label=packed.label, size=packed.size, stride=packed.stride)], data_offset=0),
        data=list(packed.data))


def from_msg(msg: Any) -> Packed:
    """The :class:`Packed` view of a ``Float64MultiArray`` (one dimension, offset 0)."""
    dims = list(msg.layout.dim)
    if len(dims) != 1:
        raise MessageFormatError(f"expected one layout dimension, got {len(dims)}")
    if msg.layout.data_offset != 0:
        raise MessageFormatError(f"data_offset is {msg.layout.data_offset}, expected 0")
    d = dims[0]
    return Packed(str(d.label), int(d.size), int(d.stride), [float(v) for v in msg.data])


def reliable_qos(depth: int) -> Any:
    """RELIABLE + VOLATILE, KEEP_LAST ``depth`` (event streams: progress, diagnostics)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def latched_qos(depth: int = 1) -> Any:
    """RELIABLE + TRANSIENT_LOCAL, KEEP_LAST ``depth`` (latched for late joiners)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
