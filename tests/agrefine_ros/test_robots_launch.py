"""The robots' launch file runs the same node programs as the building's to a satisfied verdict.

config/robots3.launch.yaml (one subsystem node per robot, coordinator, simulator, recorder)
on config/robots3.yaml cut to its first two plan cells, so the three refinements take
seconds (the whole plan: docs/models.md, "The second problem"). Runs inside the session's
private network namespace (conftest).
"""
import json
from pathlib import Path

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
