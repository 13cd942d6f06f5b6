"""The robots' launch file runs the same node programs as the building's to a satisfied verdict.

config/robots3.launch.yaml (one subsystem node per robot, coordinator, simulator, recorder)
on config/robots3.yaml cut to its first two plan cells, so the three refinements take
seconds (the whole plan: docs/models.md, "The second problem"). Runs inside the session's
private network namespace (conftest).
"""
import json
import math
from pathlib import Path

import pytest
import yaml

from agrefine import wire
from agrefine.problem import load_problem
from agrefine_ros.recorder_node import read_bag

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / "config" / "robots3.launch.yaml"


def test_robots_launch_satisfies_a_two_cell_plan(procs, tmp_path):
    data = yaml.safe_load((REPO / "config" / "robots3.yaml").read_text())
    data["plan"] = data["plan"][:2]
    problem = tmp_path / "robots3_short.yaml"
    problem.write_text(yaml.safe_dump(data))
    run_dir = tmp_path / "run"
    proc = procs.python("-m", "agrefine_ros.launcher", str(LAUNCH), f"problem:={problem}", "rate:=20.0",
                        "--run-dir", str(run_dir))
    assert proc.wait(150) == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    summary = wire.decode_run_summary(json.loads((run_dir / wire.SUMMARY_FILE).read_text()))
    assert summary.final.final == "satisfied", summary.final
    assert [s.step for s in summary.steps] == [0, 1] and all(s.in_cell for s in summary.steps)
    assert sorted(summary.subsystems) == ["R1", "R2", "R3"]
    assert all(s["status"] == "solved" for s in summary.subsystems.values())
    states = load_problem(problem).system.states
    rows = (run_dir / wire.TRAJECTORY_FILE).read_text().splitlines()
    assert rows[0] == "t," + ",".join(states)
    # Plant-neutral topics (issue 11): the model's own typed copies, no Temperature anywhere.
    bag = read_bag(run_dir / "bag")
    types = {topic: {m.__msgtype__ for _, m in msgs} for topic, msgs in bag.items()}
    assert not any("building" in topic for topic in bag), sorted(bag)
    assert "sensor_msgs/msg/Temperature" not in set().union(*types.values())
    (layout,) = [wire.decode_layout(m.data, states) for _, m in bag[wire.resolve(wire.LAYOUT_TOPIC)]]
    assert layout.state_units == ["s", ""] + ["m", "m", "rad"] * 3
    assert [(e["name"], e["unit"], e["kind"]) for e in layout.states] == [
        (name, unit, "scalar") for name, unit in zip(states, ["m", "m", "rad"] * 3)]
    x = [list(m.data)[2:] for _, m in bag[wire.resolve(wire.STATE_TOPIC)]]
    assert len(x) == 2  # σ^0, σ^1
    for i, entry in enumerate(layout.states):
        topic = wire.resolve(entry["topic"])
        assert types[topic] == {"std_msgs/msg/Float64"}
        assert [m.data for _, m in bag[topic]] == [xk[i] for xk in x]
    assert (run_dir / "trajectory.png").stat().st_size > 10_000  # the robots' x–y plot plug-in
    # Robots that look like robots: one namespace per robot, a PoseStamped at each kτ (sim time, frame map)
    # and the input as a TwistStamped stamped at the state it answers (the simulator acts on the signed one).
    tau = load_problem(problem).tau
    u = [list(m.data)[1:] for _, m in bag[wire.resolve(wire.INPUT_TOPIC)]]
    assert len(u) == 1  # the input of step 0 (step 1 is the last)
    assert [p.name for p in layout.poses] == [c.name for c in layout.commands] == ["robot1", "robot2", "robot3"]
    for i, (pose, command) in enumerate(zip(layout.poses, layout.commands)):
        assert types[f"/{pose.name}/pose"] == {"geometry_msgs/msg/PoseStamped"} and pose.frame == "map"
        poses = [m for _, m in bag[f"/{pose.name}/pose"]]
        assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in poses] == [(0, 0), (int(tau), 0)]
        assert {m.header.frame_id for m in poses} == {"map"}
        ix, iy, ith = (states.index(s) for s in (pose.x, pose.y, pose.theta))
        for m, xk in zip(poses, x):
            assert (m.pose.position.x, m.pose.position.y, m.pose.position.z) == (xk[ix], xk[iy], 0.0)
            assert 2 * math.atan2(m.pose.orientation.z, m.pose.orientation.w) == pytest.approx(xk[ith], abs=1e-12)
        assert types[f"/{command.name}/cmd_vel"] == {"geometry_msgs/msg/TwistStamped"}
        (twist,) = [m for _, m in bag[f"/{command.name}/cmd_vel"]]
        assert (twist.header.stamp.sec, twist.header.stamp.nanosec, twist.header.frame_id) == (
            0, 0, f"robot{i + 1}/base_link")
        inputs = load_problem(problem).system.inputs
        assert (twist.twist.linear.x, twist.twist.angular.z) == (
            u[0][inputs.index(command.linear)], u[0][inputs.index(command.angular)])
    # Every stamp is sim time, the simulator's diagnostics too (it makes the sim time; its clock is wall).
    stamps = [arr.header.stamp.sec for _, arr in bag[wire.resolve(wire.DIAGNOSTICS_TOPIC)]
              if arr.status[0].name == wire.SIMULATOR_STATUS]
    assert stamps and max(stamps) <= tau
    # The cell each state was checked against, for plots of the states against their cells.
    plan = load_problem(problem).plan
    cells = [list(m.data) for _, m in bag[wire.resolve(wire.CELL_TOPIC)]]
    assert cells == [[*plan[k].lo, *plan[k].hi] for k in range(2)]
