"""The Foxglove layouts next to the launch files name only topics a run records, with their types.

A short run of each graph (the building's whole plan; the robots' first two cells) is recorded by
its recorder; every topic a layout names must be in that bag with the type the layout's panels
expect, and every plotted message path must give a finite number on every message. The files
shipped are :mod:`agrefine_ros.foxglove`'s output for the two problems (regenerate with
``python -m agrefine_ros.foxglove config/robots3.yaml ros2_pkgs/agrefine_ros/launch/robots3.foxglove.json``).
Runs inside the session's private network namespace (conftest).
"""
import json
import math
import re
from pathlib import Path

import pytest
import yaml

from agrefine import wire
from agrefine.problem import load_problem
from agrefine_ros import foxglove
from agrefine_ros.recorder_node import read_bag

REPO = Path(__file__).resolve().parents[2]
LAUNCH_DIR = REPO / "ros2_pkgs" / "agrefine_ros" / "launch"


def _named(layout: dict) -> dict:
    """``{topic: [message path after the topic, …]}`` of every topic a layout's panels name."""
    out = {}
    for pid, config in layout["configById"].items():
        kind = pid.split("!")[0]
        if kind == "Plot":
            for series in config["paths"]:
                topic, field = re.fullmatch(r"(/[^.]+)\.(.+)", series["value"]).groups()
                out.setdefault(topic, []).append(field)
        elif kind == "RawMessages":
            out.setdefault(config["topicPath"], [])
        elif kind == "DiagnosticSummary":
            out.setdefault(config["topicToRender"], [])
        elif kind == "3D":
            for topic in config["topics"]:
                out.setdefault(topic, [])
        else:
            raise AssertionError(f"a panel this test does not read: {pid}")
    return out


def _value(msg, field: str):
    """The value at a Foxglove message path (``pose.position.x``, ``data[3]``) of a message."""
    for part in field.split("."):
        name, index = re.fullmatch(r"(\w+)(?:\[(\d+)\])?", part).groups()
        msg = getattr(msg, name)
        if index is not None:
            msg = msg[int(index)]
    return msg


def _check(layout_file: Path, problem_file: Path, bag_dir: Path) -> dict:
    problem = load_problem(problem_file)
    layout = json.loads(layout_file.read_text())
    named, expected = _named(layout), foxglove.topics(problem)
    assert set(named) == set(expected), sorted(set(named) ^ set(expected))
    bag = read_bag(bag_dir)
    for topic, fields in named.items():
        assert topic in bag, f"{topic} named by {layout_file.name} is not in the bag"
        messages = [m for _, m in bag[topic]]
        assert {m.__msgtype__ for m in messages} == {expected[topic]}, topic
        for field in fields:
            values = [_value(m, field) for m in messages]
            assert values and all(isinstance(v, float) and math.isfinite(v) for v in values), (topic, field)
    return named


def test_the_shipped_layouts_are_the_generators(tmp_path):
    for name in ("building8", "robots3"):
        problem = load_problem(REPO / "config" / f"{name}.yaml")
        shipped = LAUNCH_DIR / f"{name}.foxglove.json"
        assert json.loads(shipped.read_text()) == foxglove.layout(problem), f"regenerate {shipped.name}"
        assert foxglove.main([str(REPO / "config" / f"{name}.yaml"), str(tmp_path / "out.json")]) == 0
        assert (tmp_path / "out.json").read_bytes() == shipped.read_bytes()
    assert foxglove.main([str(tmp_path / "missing.yaml"), str(tmp_path / "x.json")]) == 2


@pytest.mark.parametrize("name", ["building8", "robots3"])
def test_every_topic_a_layout_names_is_recorded_with_its_type(procs, tmp_path, name):
    problem_file = REPO / "config" / f"{name}.yaml"
    if name == "robots3":  # its first two cells: the three refinements take seconds
        data = yaml.safe_load(problem_file.read_text())
        data["plan"] = data["plan"][:2]
        problem_file = tmp_path / "robots3_short.yaml"
        problem_file.write_text(yaml.safe_dump(data))
    run_dir = tmp_path / "run"
    proc = procs.python("-m", "agrefine_ros.launcher", str(REPO / "config" / f"{name}.launch.yaml"),
                        f"problem:={problem_file}", "rate:=3600.0" if name == "building8" else "rate:=20.0",
                        "plot:=false", "--run-dir", str(run_dir))
    assert proc.wait(150) == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    named = _check(LAUNCH_DIR / f"{name}.foxglove.json", problem_file, run_dir / "bag")
    system = load_problem(problem_file).system
    if name == "building8":  # each room against its cell, the inputs, margins, verdicts, diagnostics
        assert named[wire.resolve(wire.state_topic("T1"))] == ["temperature"]
        assert named[wire.resolve(wire.CELL_TOPIC)] == [f"data[{i}]" for j in range(8) for i in (j, 8 + j)]
        assert all(wire.resolve(wire.applied_input_topic(u)) in named for u in system.inputs)
    else:  # the robots' poses (3D, x and y) and commands
        assert named["/robot1/pose"] == ["pose.position.x", "pose.position.y"]
        assert named["/robot2/cmd_vel"] == ["twist.linear.x", "twist.angular.z"]
        assert not any(wire.resolve(wire.applied_input_topic(u)) in named for u in system.inputs)
    assert wire.resolve(wire.VERDICT_TOPIC) in named and wire.resolve(wire.MARGIN_TOPIC) in named
