"""ROS adaptor of the wire format (:mod:`agrefine.wire`): QoS profiles and message objects.

* :func:`qos_profile` turns a :class:`agrefine.wire.QosSpec` into an rclpy ``QoSProfile``.
* ``plant/state`` and ``plant/input`` carry ``std_msgs/Float64MultiArray`` with one layout
  dimension, labelled with its name (:data:`agrefine.wire.STATE_DIM` ``"states"``,
  :data:`agrefine.wire.INPUT_DIM` ``"inputs"``), size = stride = the data's length:

  - state: ``data = [t, k, x_1 … x_n]`` (``t`` in sim seconds, ``k`` the plan step);
  - input: ``data = [k, u_1 … u_p]``.

  The element names and units are in the latched ``plant/layout`` document
  (:func:`agrefine.wire.layout_document`), not in the label. :func:`pack_state`,
  :func:`unpack_state`, :func:`pack_input`, :func:`unpack_input` work on
  ``(label, size, stride, data)``; :func:`to_msg` / :func:`from_msg` convert to and from the
  ROS message.
* :func:`diagnostic_array` builds the one-status ``/diagnostics`` message of a node (stamped now on
  the node's clock, or at a given sim time).
* :func:`pose_msg` and :func:`twist_msg` build a robot's ``geometry_msgs/PoseStamped`` (the planar
  pose: position ``(x, y, 0)``, orientation the yaw ``θ`` about z as the unit quaternion
  ``(0, 0, sin θ/2, cos θ/2)``; :func:`yaw_of` inverts it) and ``geometry_msgs/TwistStamped``
  (``linear.x`` = v, ``angular.z`` = ω), stamped in sim time (:func:`agrefine.wire.plant_poses`).
* :data:`STATE_MESSAGES` maps a model's state kind (``System.state_kinds``) to the message
  type of its typed topic ``plant/<state>``: ``"temperature"`` → ``sensor_msgs/Temperature``
  (°C, stamped in sim time, ``frame_id`` = the state), ``"scalar"`` → ``std_msgs/Float64``
  (in the state's unit of the layout); :func:`state_msg` builds one.
"""
from __future__ import annotations

import math
import os
from typing import Any, Dict, List, NamedTuple, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Temperature
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from agrefine.wire import INPUT_DIM, STATE_DIM, QosSpec

__all__ = [
    "MessageFormatError", "Packed", "STATE_MESSAGES", "cell_msg", "diagnostic_array", "from_msg", "pack_input",
    "pack_state", "pose_msg", "qos_profile", "scalar_msg", "sim_stamp", "state_msg", "temperature_msg", "to_msg",
    "twist_msg", "unpack_input", "unpack_state", "yaw_of",
]


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy ``QoSProfile`` of a wire :class:`~agrefine.wire.QosSpec`."""
    history = dict(history=HistoryPolicy.KEEP_ALL) if spec.depth is None else dict(
        history=HistoryPolicy.KEEP_LAST, depth=spec.depth)
    return QoSProfile(
        **history,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                    else DurabilityPolicy.VOLATILE))


def sim_stamp(t: float) -> Time:
    """``builtin_interfaces/Time`` of sim time ``t`` s (``t ≥ 0``), to the nanosecond."""
    sec = int(t)
    return Time(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def diagnostic_array(node: Any, name: str, level: str, message: str, values: Dict[str, Any],
                     t: Optional[float] = None) -> DiagnosticArray:
    """A DiagnosticArray with one status ``name`` (``level``: OK, WARN or ERROR), stamped now on the
    node's clock, or at sim time ``t`` s if given (a node that makes the sim time rather than reads it)."""
    status = DiagnosticStatus(
        level=getattr(DiagnosticStatus, level), name=name, message=message,
        hardware_id=os.uname().nodename,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = node.get_clock().now().to_msg() if t is None else sim_stamp(t)
    return arr


def temperature_msg(t: float, value: float, room: str) -> Temperature:
    """``sensor_msgs/Temperature``: ``value`` °C of ``room`` (``header.frame_id``) at sim time ``t`` s
    (``variance`` 0: the simulated plant's exact state)."""
    msg = Temperature(temperature=float(value), variance=0.0)
    msg.header.stamp = sim_stamp(t)
    msg.header.frame_id = room
    return msg


def pose_msg(t: float, x: float, y: float, theta: float, frame: str) -> PoseStamped:
    """``geometry_msgs/PoseStamped`` of a planar pose: ``(x, y)`` m, yaw ``theta`` rad, in ``frame`` at sim
    time ``t`` s."""
    msg = PoseStamped()
    msg.header.stamp = sim_stamp(t)
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = float(x), float(y), 0.0
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(theta / 2), math.cos(theta / 2)
    return msg


def yaw_of(orientation: Any) -> float:
    """The yaw (rad) of a rotation about z, ``2 atan2(z, w)``: the ``theta`` of :func:`pose_msg` (``|theta| < 2π``)."""
    return 2.0 * math.atan2(float(orientation.z), float(orientation.w))


def twist_msg(t: float, linear: float, angular: float, frame: str) -> TwistStamped:
    """``geometry_msgs/TwistStamped``: forward speed ``linear`` m/s (``linear.x``), turn rate ``angular`` rad/s
    (``angular.z``), in the body frame ``frame``, at sim time ``t`` s."""
    msg = TwistStamped()
    msg.header.stamp = sim_stamp(t)
    msg.header.frame_id = frame
    msg.twist.linear.x, msg.twist.angular.z = float(linear), float(angular)
    return msg


def scalar_msg(t: float, value: float, name: str) -> Float64:
    """``std_msgs/Float64`` of ``value`` (no header: ``t`` and ``name`` are the layout's and the topic's)."""
    return Float64(data=float(value))


#: ``System.state_kinds`` entry -> (message type of the typed topic ``plant/<state>``, its builder
#: ``(t s, value, state name) -> message``): the one table of state kinds on the ROS side.
_STATE_KINDS = {"temperature": (Temperature, temperature_msg), "scalar": (Float64, scalar_msg)}
#: ``System.state_kinds`` entry -> message type of the state's typed topic ``plant/<state>``.
STATE_MESSAGES = {kind: msg_type for kind, (msg_type, _) in _STATE_KINDS.items()}


def state_msg(kind: str, t: float, value: float, name: str) -> Any:
    """The typed copy of state ``name`` = ``value`` at sim time ``t`` s, a ``STATE_MESSAGES[kind]``."""
    return _STATE_KINDS[kind][1](t, value, name)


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


def _pack(label: str, head: Sequence[float], values: Sequence[float], names: Sequence[str], what: str) -> Packed:
    vs = _floats(values, what)
    if len(vs) != len(names):
        raise MessageFormatError(f"{what} has {len(vs)} values for {len(names)} names")
    data = [*head, *vs]
    return Packed(label, len(data), len(data), data)


def pack_state(t: float, k: int, x: Sequence[float], states: Sequence[str]) -> Packed:
    """``(label "states", size n+2, stride n+2, [t, k, x…])``; ``states`` only give ``n``."""
    return _pack(STATE_DIM, (float(t), float(int(k))), x, states, "state")


def pack_input(k: int, u: Sequence[float], inputs: Sequence[str]) -> Packed:
    """``(label "inputs", size p+1, stride p+1, [k, u…])``; ``inputs`` only give ``p``."""
    return _pack(INPUT_DIM, (float(int(k)),), u, inputs, "input")


def _check(packed: Packed, label: str, head: int, count: Optional[int], what: str) -> None:
    """The label, and size = stride = the data's length = ``head + count`` (if ``count`` given)."""
    if packed.label != label:
        raise MessageFormatError(f"{what}: dimension label {packed.label[:40]!r}, expected {label!r}")
    size, stride, n = packed.size, packed.stride, len(packed.data)
    if size != n or stride != n or n < head or (count is not None and n != head + count):
        want = f"{head + count}" if count is not None else f"at least {head}"
        raise MessageFormatError(f"{what}: size {size}, stride {stride}, {n} values (all must be {want})")


def _step(value: float, what: str) -> int:
    if not math.isfinite(value) or value != int(value) or value < 0:
        raise MessageFormatError(f"{what}: step k = {value} is not a non-negative integer")
    return int(value)


def unpack_state(packed: Packed, n: Optional[int] = None) -> Tuple[float, int, List[float]]:
    """``(t, k, x)`` of a packed state; with ``n``, it must hold ``n`` states."""
    _check(packed, STATE_DIM, 2, n, "state")
    data = packed.data
    return float(data[0]), _step(data[1], "state"), [float(v) for v in data[2:]]


def unpack_input(packed: Packed, p: Optional[int] = None) -> Tuple[int, List[float]]:
    """``(k, u)`` of a packed input; with ``p``, it must hold ``p`` inputs."""
    _check(packed, INPUT_DIM, 1, p, "input")
    data = packed.data
    return _step(data[0], "input"), [float(v) for v in data[1:]]


# --- ROS message objects -------------------------------------------------------------------

def to_msg(packed: Packed) -> Float64MultiArray:
    """A ``std_msgs/Float64MultiArray`` with the labelled layout."""
    return Float64MultiArray(
        layout=MultiArrayLayout(dim=[MultiArrayDimension(
            label=packed.label, size=packed.size, stride=packed.stride)], data_offset=0),
        data=list(packed.data))


def cell_msg(lo: Sequence[float], hi: Sequence[float]) -> Float64MultiArray:
    """The cell ``[lo, hi]`` (n,) as a ``Float64MultiArray`` with dimensions ``"bounds"`` (2) and ``"states"``
    (n): ``data = [lo…, hi…]`` (:data:`agrefine.wire.CELL_TOPIC`)."""
    n = len(lo)
    return Float64MultiArray(
        layout=MultiArrayLayout(dim=[MultiArrayDimension(label="bounds", size=2, stride=2 * n),
                                     MultiArrayDimension(label=STATE_DIM, size=n, stride=n)], data_offset=0),
        data=[float(v) for v in (*lo, *hi)])


def from_msg(msg: Float64MultiArray) -> Packed:
    """The :class:`Packed` view of a ``Float64MultiArray`` (one dimension, offset 0)."""
    dims = list(msg.layout.dim)
    if len(dims) != 1:
        raise MessageFormatError(f"expected one layout dimension, got {len(dims)}")
    if msg.layout.data_offset != 0:
        raise MessageFormatError(f"data_offset is {msg.layout.data_offset}, expected 0")
    d = dims[0]
    return Packed(str(d.label), int(d.size), int(d.stride), [float(v) for v in msg.data])
