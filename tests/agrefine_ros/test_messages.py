"""Unit tests of the ROS adaptor of the wire format (agrefine_ros.messages)."""

import math

import pytest

from agrefine import wire
from agrefine_ros.messages import (
    MessageFormatError, Packed, diagnostic_array, from_msg, pack_input, pack_state, qos_profile,
    to_msg, unpack_input, unpack_state)

STATES = ["T1", "T2", "T3"]
INPUTS = ["u1", "u2"]


def test_state_layout_and_round_trip():
    p = pack_state(3600.0, 2, [28.5, 29, 27.25], STATES)
    assert p == Packed("states", 5, 5, [3600.0, 2.0, 28.5, 29.0, 27.25])  # a dimension name, no element names
    t, k, x = unpack_state(p, len(STATES))
    assert (t, k, x) == (3600.0, 2, [28.5, 29.0, 27.25]) and isinstance(k, int)
    assert unpack_state(p) == (t, k, x)  # length not checked


def test_input_layout_and_round_trip():
    p = pack_input(3, [-0.5, 0.0], INPUTS)
    assert p == Packed("inputs", 3, 3, [3.0, -0.5, 0.0])
    assert unpack_input(p, len(INPUTS)) == (3, [-0.5, 0.0])


def test_ros_message_round_trip():
    msg = to_msg(pack_state(1.5, 0, [1, 2, 3], STATES))
    assert type(msg).__name__ == "Float64MultiArray"
    (dim,) = msg.layout.dim
    assert (dim.label, dim.size, dim.stride, msg.layout.data_offset) == ("states", 5, 5, 0)
    assert list(msg.data) == [1.5, 0.0, 1.0, 2.0, 3.0]
    assert unpack_state(from_msg(msg), len(STATES)) == (1.5, 0, [1.0, 2.0, 3.0])
    msg.layout.dim.append(msg.layout.dim[0])
    with pytest.raises(MessageFormatError, match="one layout dimension"):
        from_msg(msg)


@pytest.mark.parametrize("packed, n, match", [
    (Packed("states", 5, 5, [0, 0, 1, 2]), 3, "4 values"),
    (Packed("states", 4, 4, [0, 0, 1, 2]), 3, r"all must be 5\)"),  # the array length is checked
    (Packed("states", 6, 5, [0, 0, 1, 2, 3]), 3, "size 6"),
    (Packed("states", 5, 4, [0, 0, 1, 2, 3]), 3, "stride 4"),
    (Packed("t,k,T1,T2,T3", 5, 5, [0, 0, 1, 2, 3]), 3, "dimension label 't,k,T1,T2,T3', expected 'states'"),
    (Packed("inputs", 5, 5, [0, 0, 1, 2, 3]), 3, "expected 'states'"),
    (Packed("states", 5, 5, [0, 1.5, 1, 2, 3]), 3, "not a non-negative integer"),
    (Packed("states", 5, 5, [0, -1, 1, 2, 3]), 3, "not a non-negative integer"),
    (Packed("states", 1, 1, [0]), None, "at least 2"),
])
def test_bad_states_are_rejected(packed, n, match):
    with pytest.raises(MessageFormatError, match=match):
        unpack_state(packed, n)


def test_bad_inputs_are_rejected():
    with pytest.raises(MessageFormatError, match="expected 'inputs'"):
        unpack_input(Packed("k,u1,u2", 3, 3, [0, 1, 2]), len(INPUTS))
    with pytest.raises(MessageFormatError, match="all must be 3"):
        unpack_input(Packed("inputs", 4, 4, [0, 1, 2, 3]), len(INPUTS))
    with pytest.raises(MessageFormatError, match="3 values for 2 names"):
        pack_input(0, [1, 2, 3], INPUTS)
    with pytest.raises(MessageFormatError, match="non-finite"):
        pack_input(0, [math.nan, 0], INPUTS)
    with pytest.raises(MessageFormatError, match="2 values for 3 names"):
        pack_state(0, 0, [1, 2], STATES)


def test_every_state_kind_of_the_core_has_a_message_type():
    from sensor_msgs.msg import Temperature
    from std_msgs.msg import Float64

    from agrefine.systems import STATE_KINDS
    from agrefine_ros.messages import STATE_MESSAGES, state_msg

    assert set(STATE_MESSAGES) == set(STATE_KINDS)
    assert STATE_MESSAGES["temperature"] is Temperature and STATE_MESSAGES["scalar"] is Float64
    for kind in STATE_KINDS:
        assert isinstance(state_msg(kind, 1800.0, 0.25, "th1"), STATE_MESSAGES[kind])
    assert state_msg("scalar", 1800.0, 0.25, "th1").data == 0.25


def test_qos_profiles_of_the_wire_specs():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    verdict = qos_profile(wire.VERDICT_QOS)
    assert (verdict.history, verdict.depth) == (HistoryPolicy.KEEP_LAST, 20)
    assert verdict.reliability == ReliabilityPolicy.RELIABLE
    assert verdict.durability == DurabilityPolicy.TRANSIENT_LOCAL
    clock = qos_profile(wire.CLOCK_QOS)
    assert (clock.reliability, clock.durability, clock.depth) == (
        ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 1)
    everything = qos_profile(wire.QosSpec(reliable=True, transient_local=False, depth=None))
    assert everything.history == HistoryPolicy.KEEP_ALL


def test_diagnostic_array_has_one_stamped_status():
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.clock import Clock

    class Stamper:
        def get_clock(self):
            return Clock()

    arr = diagnostic_array(Stamper(), wire.status_name("S3"), "ERROR", "failed: x", {"evaluations": 7})
    (st,) = arr.status
    assert (st.name, st.level, st.message) == (wire.status_name("S3"), DiagnosticStatus.ERROR, "failed: x")
    assert [(kv.key, kv.value) for kv in st.values] == [("evaluations", "7")]
    assert arr.header.stamp.sec > 10**9  # now, on the node's clock
    arr = diagnostic_array(Stamper(), wire.SIMULATOR_STATUS, "OK", "at step 2", {}, t=3600.5)
    assert (arr.header.stamp.sec, arr.header.stamp.nanosec) == (3600, 500_000_000)  # the sim time given


def test_temperature_msg_is_stamped_in_sim_time():
    from agrefine_ros.messages import temperature_msg
    msg = temperature_msg(3600.25, 27.5, "T3")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3600, 250_000_000)
    assert (msg.header.frame_id, msg.temperature, msg.variance) == ("T3", 27.5, 0.0)


@pytest.mark.parametrize("theta", [0.0, 0.3, -0.3, math.pi / 2, -3.0, 4.0])
def test_pose_msg_is_a_planar_pose_in_sim_time(theta):
    from agrefine_ros.messages import pose_msg, yaw_of
    msg = pose_msg(7.5, 1.25, 4.5, theta, "map")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (7, 500_000_000, "map")
    p, q = msg.pose.position, msg.pose.orientation
    assert (p.x, p.y, p.z, q.x, q.y) == (1.25, 4.5, 0.0, 0.0, 0.0)
    assert q.z ** 2 + q.w ** 2 == pytest.approx(1.0)  # a unit quaternion about z
    assert yaw_of(q) == pytest.approx(theta, abs=1e-12)


def test_twist_msg_and_cell_msg():
    from agrefine_ros.messages import cell_msg, twist_msg
    msg = twist_msg(4.0, 1.2, -0.075, "robot1/base_link")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (4, 0, "robot1/base_link")
    assert (msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z) == (1.2, 0.0, -0.075)
    cell = cell_msg([0.0, 4.0], [2.0, 6.0])
    assert [(d.label, d.size, d.stride) for d in cell.layout.dim] == [("bounds", 2, 4), ("states", 2, 2)]
    assert list(cell.data) == [0.0, 4.0, 2.0, 6.0]
