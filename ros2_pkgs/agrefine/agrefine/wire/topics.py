"""Topic names of the agrefine graph and the QoS of each, as plain data (no rclpy).

The plant's topics are plant-neutral (``plant/…``: every plant model runs the same node
programs). Names are *relative* (ROS 2 resolves them in the node's namespace: ``plant/state``
of a node in ``/west`` is ``/west/plant/state``), so ``__ns`` or a launch file's namespace
moves a whole graph and several graphs share one ROS domain. ``/clock`` stays absolute
(rclpy's TimeSource subscribes to it); a namespaced launch remaps ``/clock:=clock`` on every
node. :func:`resolve` gives the fully qualified name.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

__all__ = ["QosSpec", "STATE_TOPIC", "INPUT_TOPIC", "SIGNED_STATE_TOPIC", "SIGNED_INPUT_TOPIC",
           "COMPOSED_TOPIC", "VERDICT_TOPIC", "RUN_TOPIC", "HELLO_TOPIC", "RUN_QOS", "HELLO_QOS",
           "READER_DEPTH", "RESEND_PERIOD", "reader_qos",
           "DIAGNOSTICS_TOPIC", "CLOCK_TOPIC", "LOOP_TOPICS", "controller_topic",
           "valid_sets_topic", "progress_topic", "LAYOUT_TOPIC", "LAYOUT_QOS",
           "STATE_QOS", "INPUT_QOS", "CONTROLLER_QOS",
           "VALID_SETS_QOS", "COMPOSED_QOS", "VERDICT_QOS", "PROGRESS_QOS", "DIAGNOSTICS_QOS",
           "CLOCK_QOS", "COORDINATOR_STATUS", "SIMULATOR_STATUS", "status_name", "resolve",
           "state_topic", "applied_input_topic", "RESERVED_STATE_NAMES", "MARGIN_TOPIC", "CELL_TOPIC",
           "PLOT_QOS", "COORDINATOR_CONTROL_SERVICE", "control_input_service", "subsystem_status_service"]


@dataclass(frozen=True)
class QosSpec:
    """Declarative QoS: ``reliable`` (else best effort), ``transient_local`` (else volatile),
    ``depth`` (KEEP_LAST depth; ``None`` = KEEP_ALL)."""

    reliable: bool = True
    transient_local: bool = False
    depth: Optional[int] = 1


STATE_TOPIC = "plant/state"
INPUT_TOPIC = "plant/input"
#: The signed twins (std_msgs/String envelopes of :mod:`agrefine.trust.signing`) of the state and
#: input arrays: the simulator and the coordinator act only on these; the arrays above are
#: published alongside for plotters, bags and ``agrefine topic``.
SIGNED_STATE_TOPIC = "plant/state/signed"
SIGNED_INPUT_TOPIC = "plant/input/signed"
#: The element names and units of the state and input arrays, the per-state typed topics
#: (std_msgs/String, an ``agrefine.plant_layout/1`` document of :mod:`agrefine.wire.plant`,
#: latched, published by the simulator).
LAYOUT_TOPIC = "plant/layout"
COMPOSED_TOPIC = "agrefine/coordinator/composed"
#: The run of the loop (:mod:`agrefine.trust.run`): the coordinator's signed, latched
#: ``agrefine.run/1`` announcement, and the simulator's signed, latched ``agrefine.plant_hello/1``
#: (its nonce, which the announcement must answer).
RUN_TOPIC = "agrefine/coordinator/run"
HELLO_TOPIC = "plant/hello"
VERDICT_TOPIC = "agrefine/coordinator/verdict"
DIAGNOSTICS_TOPIC = "diagnostics"
CLOCK_TOPIC = "/clock"
#: Typed copies for plotters (beside the JSON/array contract): the coordinator's margin of
#: x^k to σ^k, std_msgs/Float64 once per step.
MARGIN_TOPIC = "agrefine/coordinator/margin"
#: The cell σ^k each state x^k is checked against, std_msgs/Float64MultiArray once per step: dimensions
#: ``"bounds"`` (2: lower, upper) and ``"states"`` (n), ``data = [lo_1 … lo_n, hi_1 … hi_n]``.
CELL_TOPIC = "agrefine/coordinator/cell"
#: The closed loop's topics (the coordinator starts once the recorder subscribed to them).
LOOP_TOPICS = (STATE_TOPIC, INPUT_TOPIC, SIGNED_STATE_TOPIC, SIGNED_INPUT_TOPIC, VERDICT_TOPIC,
               COMPOSED_TOPIC)


#: The coordinator's service: the composed controller's input at a state and step (ControlInput.srv).
COORDINATOR_CONTROL_SERVICE = "agrefine/coordinator/control_input"


def control_input_service(subsystem: str) -> str:
    """A subsystem node's service: its local controller's input at a state and step (ControlInput.srv)."""
    return f"agrefine/{subsystem}/control_input"


def subsystem_status_service(subsystem: str) -> str:
    """A subsystem node's service: its status and valid sets on demand (SubsystemStatus.srv)."""
    return f"agrefine/{subsystem}/status"


def controller_topic(subsystem: str) -> str:
    """``agrefine/<subsystem>/controller`` (a controller document, latched)."""
    return f"agrefine/{subsystem}/controller"


def valid_sets_topic(subsystem: str) -> str:
    """``agrefine/<subsystem>/valid_sets`` (a valid-sets document, latched)."""
    return f"agrefine/{subsystem}/valid_sets"


def progress_topic(subsystem: str) -> str:
    """``agrefine/<subsystem>/progress`` (JSON progress events of the refinement)."""
    return f"agrefine/{subsystem}/progress"


#: State names that would collide with the plant's other topics under ``plant/``.
RESERVED_STATE_NAMES = ("state", "input", "layout", "applied_input")


def state_topic(state: str) -> str:
    """``plant/<state>``: the typed copy of one state at each kτ, stamped t = kτ (sim); its
    message type follows the model's ``System.state_kinds`` (:mod:`agrefine_ros.messages`).
    ``ValueError`` for a name in :data:`RESERVED_STATE_NAMES`."""
    if state in RESERVED_STATE_NAMES:
        raise ValueError(f"a state may not be named {state!r}: plant/{state} is another topic")
    return f"plant/{state}"


def applied_input_topic(name: str) -> str:
    """``plant/applied_input/<name>``: std_msgs/Float64, the input the plant got at kτ."""
    return f"plant/applied_input/{name}"


def resolve(topic: str, namespace: str = "/") -> str:
    """The fully qualified name of ``topic`` for a node in ``namespace`` (``/west``)."""
    if topic.startswith("/"):
        return topic
    return f"{namespace.rstrip('/')}/{topic}"


#: The signed lock-step exchange, newest only; a restarted coordinator gets the last state.
STATE_QOS = QosSpec(reliable=True, transient_local=True, depth=1)
INPUT_QOS = QosSpec(reliable=True, transient_local=True, depth=1)
#: Published once, latched: a late or restarted coordinator (or tool) still gets them.
LAYOUT_QOS = QosSpec(reliable=True, transient_local=True, depth=1)
CONTROLLER_QOS = QosSpec(reliable=True, transient_local=True, depth=1)
VALID_SETS_QOS = QosSpec(reliable=True, transient_local=True, depth=1)
COMPOSED_QOS = QosSpec(reliable=True, transient_local=True, depth=1)
RUN_QOS = QosSpec(reliable=True, transient_local=True, depth=1)
HELLO_QOS = QosSpec(reliable=True, transient_local=True, depth=1)
#: The reader history of every signed topic a node acts on (the writers keep their depth): a
#: refused message must never displace an accepted one, and every writer's latched samples
#: (a forger latches many) reach the reader, so the queue is deep and the node takes it whole
#: on each wake-up (:class:`agrefine_ros.trust.NodeTrust`); 1000 samples are 1 s of a
#: 1000 msg/s flood.
READER_DEPTH = 1000
#: Seconds (wall) after which a latched document that is still unanswered is published again, the
#: same envelope (the reader takes it once: a copy of the envelope it accepted is ignored): the
#: simulator's state until its input arrives, the subsystems' controllers until the coordinator's
#: composition of the run; the coordinator sends its last input again (at most every half period)
#: when the state it answers comes again. Under a flood a deep queue can still overflow while a
#: starved reader falls behind, and a sample published once is then lost for good.
RESEND_PERIOD = 1.0
#: Late joiners see the run's history (the last 20 of its r + 2 verdicts).
VERDICT_QOS = QosSpec(reliable=True, transient_local=True, depth=20)
#: A live log, deep enough not to drop a burst.
PROGRESS_QOS = QosSpec(reliable=True, transient_local=False, depth=100)
#: Typed plotter topics and the unsigned arrays ``plant/state``, ``plant/input`` (for plotters and bags; no
#: node acts on them): like the verdicts, a late joiner (plotter, recorder) gets the history, also a
#: recorder that the coordinator's ``wait_for_node`` saw in the graph before the writer had matched it.
PLOT_QOS = QosSpec(reliable=True, transient_local=True, depth=20)
#: The ROS convention for /diagnostics (what aggregators subscribe with).
DIAGNOSTICS_QOS = QosSpec(reliable=True, transient_local=False, depth=10)
#: /clock written reliably: rclpy's TimeSource subscribes best effort (depth 1), a default
#: subscriber (``ros2 topic echo /clock``, a plain ``create_subscription``) reliable; a reliable
#: writer matches both, a best-effort one only the first.
CLOCK_QOS = QosSpec(reliable=True, transient_local=False, depth=1)



def reader_qos(spec: QosSpec) -> QosSpec:
    """The QoS a node reads a signed topic of writer QoS ``spec`` with: the same reliability and
    durability, depth :data:`READER_DEPTH`."""
    return QosSpec(reliable=spec.reliable, transient_local=spec.transient_local, depth=READER_DEPTH)


COORDINATOR_STATUS = "agrefine/coordinator"
SIMULATOR_STATUS = "agrefine/simulator"


def status_name(node: str) -> str:
    """Name of a node's DiagnosticStatus: ``agrefine/<node>`` (``S3``, ``coordinator``)."""
    return f"agrefine/{node}"
