"""Tests for agrefine_ros.topic_tool: formatting, summaries, list/echo against live nodes."""

import json

import yaml

from agrefine import wire
from agrefine_ros.topic_tool import agrefine_summary, format_message, summarize_valid_sets

TOPIC = wire.resolve(wire.valid_sets_topic("S3"))

VALID_SETS = {
    "schema": "agrefine.valid_sets/1", "subsystem": "S3",
    "problem_hash": "9f2c4e1ab37d55aa0011", "dims": ["T7", "T8"],
    "steps": [
        {"k": 0, "cell": [[28, 30], [28, 30]], "symbols": 4, "valid": [
            {"box": [[28, 29], [28, 30]], "input": [-0.5, -0.25]},
            {"box": [[29, 30], [28, 29.5]], "input": [0.0, 1.0]},
            {"box": [[29, 30], [29.5, 30]], "input": [0.25, 0.5]}]},
        {"k": 1, "cell": [[28, 30], [28, 30]], "symbols": 4, "valid": []},
    ],
}

SUMMARY = """\
valid sets of S3 (problem 9f2c4e1ab37d, dims T7, T8; agrefine.valid_sets/1)
k=0: 3/4 valid in [28, 30] x [28, 30]
  [28, 29] x [28, 30] -> u=(-0.5, -0.25)
  [29, 30] x [28, 29.5] -> u=(0, 1)
  [29, 30] x [29.5, 30] -> u=(0.25, 0.5)
k=1: 0/4 valid in [28, 30] x [28, 30]"""


def test_valid_sets_summary_text():
    assert summarize_valid_sets(VALID_SETS) == SUMMARY
    assert agrefine_summary(json.dumps(VALID_SETS)) == SUMMARY


def test_other_payloads():
    other = {"schema": "agrefine.status/1", "state": "done", "ok": True}
    assert json.loads(agrefine_summary(json.dumps(other))) == other
    assert "\n  " in agrefine_summary(json.dumps(other))  # pretty-printed
    assert agrefine_summary('{"schema": "other/1"}') is None
    assert agrefine_summary("not json") is None
    assert agrefine_summary("[1, 2]") is None


def test_plant_layout_summary_names_units_and_message_types():
    from agrefine_sim.robots import robots

    team = robots(names=("1",), neighbours={"1": []})
    text = agrefine_summary(wire.dumps(wire.layout_document("ab" * 32, team)))
    assert text.splitlines() == [
        "plant layout (problem abababababab; agrefine.plant_layout/2)",
        f"{wire.STATE_TOPIC} (states): t [s], k, x1 [m], y1 [m], th1 [rad]",
        f"{wire.INPUT_TOPIC} (inputs): k, v1 [m/s], om1 [rad/s]",
        "  plant/x1: std_msgs/Float64 [m]",
        "  plant/y1: std_msgs/Float64 [m]",
        "  plant/th1: std_msgs/Float64 [rad]",
        "  robot1/pose: geometry_msgs/PoseStamped in map (x=x1, y=y1, yaw=th1)",
        "  robot1/cmd_vel: geometry_msgs/TwistStamped in robot1/base_link (linear.x=v1, angular.z=om1)",
    ]
    broken = {**wire.layout_document("ab" * 32, team), "states": []}
    assert json.loads(agrefine_summary(json.dumps(broken))) == broken  # malformed: the JSON as it is


def test_format_message_is_yaml_with_nested_sequences():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    msg = DiagnosticArray(status=[
        DiagnosticStatus(level=DiagnosticStatus.ERROR, name="S1", message="a: b",
                         values=[KeyValue(key="k", value="true")]),
        DiagnosticStatus(name="S2")])
    msg.header.stamp.sec = 12
    parsed = yaml.safe_load(format_message(msg))
    assert parsed["header"] == {"stamp": {"sec": 12, "nanosec": 0}, "frame_id": ""}
    assert parsed["status"][0] == {"level": 2, "name": "S1", "message": "a: b",
                                   "hardware_id": "", "values": [{"key": "k", "value": "true"}]}
    assert parsed["status"][1]["values"] == []


def _topic(procs, *args):
    return procs.python("-m", "agrefine_ros.topic_tool", *args)


def test_echo_once_late_joiner_gets_latched_summary(procs, tmp_path):
    payload = tmp_path / "valid.json"
    payload.write_text(json.dumps(VALID_SETS))
    pub = procs.node("latched", "-r", "__node:=S3", "-p", f"topic:={TOPIC}",
                     "-p", f"data_file:={payload}")
    pub.wait_for_line(r"^latched published$")
    # Started only after the message was published: must still receive it (transient_local).
    echo = _topic(procs, "echo", TOPIC, "--once", "--timeout", "15")
    assert echo.wait(30) == 0, echo.stderr
    assert echo.stdout == SUMMARY + "\n---"

    raw = _topic(procs, "echo", TOPIC.lstrip("/"), "--once", "--raw", "--timeout", "15")
    assert raw.wait(30) == 0, raw.stderr
    doc = yaml.safe_load(raw.stdout.split("\n---")[0])
    assert json.loads(doc["data"]) == VALID_SETS

    lst = _topic(procs, "list", "-t", "--wait", "1.5")
    assert lst.wait(30) == 0
    assert f"{TOPIC} [std_msgs/msg/String]" in lst.stdout.splitlines()


def test_echo_without_publisher_fails_with_clear_error(procs):
    echo = _topic(procs, "echo", "/nobody/here", "--once", "--timeout", "1")
    assert echo.wait(30) == 1
    assert "agrefine: error: no publisher on /nobody/here within 1 s" in echo.stderr
