"""The wire format of agrefine: topic names, their QoS, and every JSON document.

ROS-free (the CLI writes controller files without ROS); :mod:`agrefine_ros.messages`
adapts the QoS specs and the state/input arrays to rclpy. Every document carries a
``"schema"`` string and has one encoder and one decoder here:

========================  ==============================  =================================
document (schema)         encoder                         decoder
========================  ==============================  =================================
controller/1, /2 (sets)   :func:`controller_document`     :func:`decode_controller`
valid_sets/1              :func:`valid_sets_document`     :func:`decode_valid_sets`
composed/1                :func:`composed_document`       :func:`decode_composed`
verdict/1 (step, final)   :func:`step_verdict_document`,  :func:`decode_verdict`
                          :func:`final_verdict_document`
run_summary/1             :func:`run_summary_document`    :func:`decode_run_summary`
state/1, input/2          :func:`state_document`,         :func:`decode_state`,
                          :func:`input_document`          :func:`decode_input`
run/1, plant_hello/1      :func:`run_document`,           :func:`decode_run`,
                          :func:`hello_document`          :func:`decode_hello`
plant_layout/2            :func:`layout_document`         :func:`decode_layout`
trajectory.csv            :class:`TrajectoryWriter`       :func:`read_trajectory`
========================  ==============================  =================================

The JSON keys of each document are exported as ``*_KEYS`` tuples (the encoders write
exactly those, in that order; optional ones in ``*_OPTIONAL_KEYS``). Submodules:
:mod:`~agrefine.wire.topics` (names, :class:`QosSpec` of each topic),
:mod:`~agrefine.wire.schema` (schema strings, keys, JSON text),
:mod:`~agrefine.wire.controller` (controller and valid-sets documents),
:mod:`~agrefine.wire.loop` (composed region, verdicts, run summary, trajectory file),
:mod:`~agrefine.wire.plant` (the signed state and input of the loop, the run's documents, the
plant's array layout).

Signed documents: the controller, composed, verdict, state, input, run and hello documents travel
as :mod:`agrefine.trust.signing` envelopes (std_msgs/String) bound to the run
(:mod:`agrefine.trust.run`), signed by the subsystem, the coordinator, the coordinator, the
simulator, the coordinator, the coordinator and the simulator respectively; valid-sets and
progress documents, the plant layout and the state/input arrays are unsigned (for people and tools; no node
acts on them).
"""
from . import controller, loop, plant, schema, topics
from .controller import *  # noqa: F401,F403
from .loop import *  # noqa: F401,F403
from .plant import *  # noqa: F401,F403
from .schema import *  # noqa: F401,F403
from .topics import *  # noqa: F401,F403

__all__ = [*topics.__all__, *schema.__all__, *controller.__all__, *loop.__all__, *plant.__all__]
