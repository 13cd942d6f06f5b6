"""Foxglove layouts of a run: the states against their plan cells, the inputs, the verdicts and margins.

:func:`layout` builds the layout (the JSON Foxglove imports: *Layouts → Import from file*) of a
problem's graph in the root namespace from its model alone: one Plot panel per state with the
lower and upper bound of its cell ``σ^k`` (``agrefine/coordinator/cell``), the inputs, the
margins, the verdicts (their JSON documents, Raw Messages) and ``/diagnostics``; for a model that
declares robots (:func:`agrefine.wire.plant_poses`) a 3D panel of their poses in ``map`` too, their
x and y plotted from ``<robot>/pose`` and their commands from ``<robot>/cmd_vel``.
:func:`topics` gives the type each topic it names must have. Every series is plotted against the
receive time: the cells, margins and ``std_msgs/Float64`` copies have no header, so one clock
serves every panel (a bag's receive times follow the run at its ``rate``).

The layouts next to the launch files (``share/agrefine_ros/launch/building8.foxglove.json``,
``robots3.foxglove.json``) are this module's output for ``config/building8.yaml`` and
``config/robots3.yaml``; ``python -m agrefine_ros.foxglove PROBLEM OUT.json`` writes one for
another problem.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from agrefine import wire

__all__ = ["layout", "topics", "write_layout", "main"]


def _abs(topic: str) -> str:
    return wire.resolve(topic)


def _series(path: str, label: str, colour: Optional[str] = None) -> dict:
    out = {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label}
    if colour:
        out["color"] = colour
    return out


def _plot(title: str, series: List[dict]) -> dict:
    return {"title": title, "paths": series, "showXAxisLabels": True, "showYAxisLabels": True,
            "showLegend": True, "legendDisplay": "floating", "showPlotValuesInLegend": True,
            "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240}


def _mosaic(ids: Sequence[str], direction: str):
    """A react-mosaic tree splitting ``ids`` evenly along ``direction`` (``row``/``column``)."""
    if len(ids) == 1:
        return ids[0]
    half = len(ids) // 2
    return {"first": _mosaic(ids[:half], direction), "second": _mosaic(ids[half:], direction),
            "direction": direction, "splitPercentage": 100 * half / len(ids)}


def _grid(ids: Sequence[str], cols: int):
    rows = [ids[i:i + cols] for i in range(0, len(ids), cols)]
    return _mosaic([_mosaic(row, "row") for row in rows], "column")


def _state_paths(problem) -> Dict[str, str]:
    """The message path of each state's typed copy: a room's ``.temperature``, a robot's pose
    coordinate, else the ``std_msgs/Float64`` ``.data`` of ``plant/<state>``."""
    system = problem.system
    paths = {}
    for name, kind in zip(system.states, system.state_kinds):
        field = "temperature" if kind == "temperature" else "data"
        paths[name] = f"{_abs(wire.state_topic(name))}.{field}"
    for pose in wire.plant_poses(system)[0]:
        paths[pose.x] = f"{_abs(pose.topic)}.pose.position.x"
        paths[pose.y] = f"{_abs(pose.topic)}.pose.position.y"
    return paths


def layout(problem) -> dict:
    """The Foxglove layout of ``problem``'s graph (root namespace; see the module)."""
    system = problem.system
    n = system.n
    poses, commands = wire.plant_poses(system)
    cell = _abs(wire.CELL_TOPIC)
    config: Dict[str, dict] = {}
    paths = _state_paths(problem)
    by_state = {}
    for j, (name, unit) in enumerate(zip(system.states, system.units)):
        title = f"{name} ({unit}) against its plan cell σ^k" if unit else f"{name} against its plan cell σ^k"
        pid = by_state[name] = f"Plot!state_{name}"
        config[pid] = _plot(title, [_series(paths[name], name, "#d62728"),
                                    _series(f"{cell}.data[{j}]", f"σ^k lower {name}", "#1f77b4"),
                                    _series(f"{cell}.data[{n + j}]", f"σ^k upper {name}", "#1f77b4")])
    commanded = {c.linear for c in commands} | {c.angular for c in commands}
    input_ids = []
    for command in commands:
        pid = f"Plot!cmd_{command.name}"
        topic = _abs(command.topic)
        config[pid] = _plot(f"{command.name}: command (v m/s, ω rad/s)",
                            [_series(f"{topic}.twist.linear.x", f"v ({command.linear})"),
                             _series(f"{topic}.twist.angular.z", f"ω ({command.angular})")])
        input_ids.append(pid)
    others = [u for u in system.inputs if u not in commanded]
    if others:
        units = {system.input_units[system.inputs.index(u)] for u in others}
        unit = units.pop() if len(units) == 1 else ""
        unit = "dimensionless" if unit == "1" else unit
        pid = "Plot!inputs"
        config[pid] = _plot(f"inputs u(t) applied ({unit})" if unit else "inputs u(t) applied",
                            [_series(f"{_abs(wire.applied_input_topic(u))}.data", u) for u in others])
        input_ids.append(pid)
    config["Plot!margin"] = _plot("margin of x^k to σ^k (negative: outside)",
                                  [_series(f"{_abs(wire.MARGIN_TOPIC)}.data", "margin")])
    config["RawMessages!verdict"] = {"topicPath": _abs(wire.VERDICT_TOPIC), "diffEnabled": False,
                                     "diffMethod": "custom", "diffTopicPath": "", "showFullMessageForDiff": False}
    config["DiagnosticSummary!diagnostics"] = {"topicToRender": _abs(wire.DIAGNOSTICS_TOPIC), "pinnedIds": [],
                                               "hardwareIdFilter": "", "sortByLevel": True}
    loop_ids = [*input_ids, "Plot!margin", "RawMessages!verdict", "DiagnosticSummary!diagnostics"]
    if poses:
        config["3D!robots"] = {
            "followTf": wire.POSE_FRAME, "scene": {}, "publish": {},
            "cameraState": {"distance": 14, "perspective": False, "phi": 0, "thetaOffset": 90,
                            "target": [4, 3, 0], "targetOffset": [0, 0, 0], "fovy": 45, "near": 0.5, "far": 500},
            "topics": {_abs(p.topic): {"visible": True, "type": "arrow", "axisScale": 0.6} for p in poses},
            "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "frameLocked": True,
                                "frameId": wire.POSE_FRAME, "size": 10, "divisions": 5, "lineWidth": 1,
                                "color": "#248eff", "position": [4, 3, 0], "rotation": [0, 0, 0]}}}
        per_robot = [[by_state[p.x], by_state[p.y], by_state[p.theta]] for p in poses]
        tree = _mosaic(["3D!robots", _grid([pid for row in per_robot for pid in row], 3)], "row")
        tree = {**tree, "splitPercentage": 30}
        root = {"first": tree, "second": _mosaic(loop_ids, "row"), "direction": "column", "splitPercentage": 70}
    else:
        root = {"first": _grid(list(by_state.values()), 4), "second": _mosaic(loop_ids, "row"), "direction": "column",
                "splitPercentage": 65}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
            "layout": root}


def topics(problem) -> Dict[str, str]:
    """``{fully qualified topic: ROS type}`` of every topic :func:`layout` names (root namespace)."""
    system = problem.system
    poses, commands = wire.plant_poses(system)
    out = {_abs(wire.CELL_TOPIC): "std_msgs/msg/Float64MultiArray",
           _abs(wire.MARGIN_TOPIC): "std_msgs/msg/Float64",
           _abs(wire.VERDICT_TOPIC): "std_msgs/msg/String",
           _abs(wire.DIAGNOSTICS_TOPIC): "diagnostic_msgs/msg/DiagnosticArray"}
    pose_states = {s for p in poses for s in (p.x, p.y)}
    for name, kind in zip(system.states, system.state_kinds):
        if name not in pose_states:
            out[_abs(wire.state_topic(name))] = ("sensor_msgs/msg/Temperature" if kind == "temperature"
                                                 else "std_msgs/msg/Float64")
    commanded = {c.linear for c in commands} | {c.angular for c in commands}
    for u in system.inputs:
        if u not in commanded:
            out[_abs(wire.applied_input_topic(u))] = "std_msgs/msg/Float64"
    out.update({_abs(p.topic): "geometry_msgs/msg/PoseStamped" for p in poses})
    out.update({_abs(c.topic): "geometry_msgs/msg/TwistStamped" for c in commands})
    return out


def write_layout(problem, path) -> Path:
    """Write :func:`layout` of ``problem`` to ``path`` (JSON, 2-space indent, UTF-8); returns the path."""
    path = Path(path)
    path.write_text(json.dumps(layout(problem), indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    return path


def main(argv: Optional[List[str]] = None) -> int:
    """``python -m agrefine_ros.foxglove PROBLEM OUT.json``: write the layout of a problem."""
    from agrefine.errors import ProblemError
    from agrefine.problem import load_problem

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m agrefine_ros.foxglove PROBLEM.yaml OUT.json", file=sys.stderr)
        return 2
    try:
        print(write_layout(load_problem(args[0]), args[1]))
    except (ProblemError, OSError) as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
