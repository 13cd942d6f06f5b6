"""End-to-end tests of the ROS 2 system: subsystem nodes, coordinator, simulator, launcher.

Every process runs inside this session's private network namespace (conftest) with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. Tests wait on log lines / process exits with
timeouts, never on sleeps.
"""

import json
import os
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from agrefine import exit_status, wire
from agrefine.controller import LocalController, read_controller
from agrefine.problem import load_problem
from agrefine.refinement import refine
from agrefine.trust.run import load_run
from agrefine.trust.signing import COORDINATOR, SIMULATOR, Signer, Verifier
from agrefine_ros.recorder_node import read_bag
from agrefine_ros.topic_tool import summarize_valid_sets

REPO = Path(__file__).resolve().parents[2]
PROBLEM = REPO / "config" / "building8.yaml"
PAPER = REPO / "config" / "building8_paper.yaml"
LAUNCH = REPO / "config" / "building8.launch.yaml"
AGREFINE = str(Path(sys.executable).parent / "agrefine")
SUBSYSTEMS = ["S1", "S2", "S3", "S4", "S5"]
R = 4  # plan steps of building8


def _launch(procs, run_dir, *args):
    """The launch file's graph; ``plot:=false`` where a test does not look at the plot (each costs ~2 s CPU)."""
    return procs.python("-m", "agrefine_ros.launcher", str(LAUNCH), f"problem:={PROBLEM}", *args,
                        "--run-dir", str(run_dir))


def _data(bag, topic):
    return [m.data for _, m in bag.get(wire.resolve(topic), [])]


def _signed(bag, topic, keystore, signer, problem=PROBLEM, ns="/"):
    """The bodies of the envelopes on ``topic`` (in namespace ``ns``), each verified as
    signed by ``signer`` (envelopes name the topic fully qualified) into the run the run
    directory records (``keystore``'s sibling ``run.json``); each envelope once (a state or controller
    unanswered for ``wire.RESEND_PERIOD`` s is sent again, the same bytes, and recorded again)."""
    verifier = Verifier(keystore, load_problem(problem).hash)
    run = load_run(Path(keystore).parent, load_problem(problem).hash)
    full = wire.resolve(topic, ns)
    return [verifier.verify(d, full, signer, run=run).body for d in dict.fromkeys(_data(bag, full))]


def _summary(run_dir):
    return wire.decode_run_summary(json.loads((run_dir / wire.SUMMARY_FILE).read_text()))


def _verdicts(bag, keystore, problem=PROBLEM, ns="/"):
    return [wire.decode_verdict(d) for d in _signed(bag, wire.VERDICT_TOPIC, keystore, COORDINATOR, problem, ns)]


def _check_satisfied_run(run_dir, scenario):
    """Artifacts and bag of a completed, satisfied building8 run."""
    summary = _summary(run_dir)
    assert summary.final.final == "satisfied", summary.final
    assert [s.step for s in summary.steps] == list(range(R + 1))
    assert all(s.in_cell and s.margin >= 0 for s in summary.steps)
    assert sorted(summary.subsystems) == SUBSYSTEMS
    assert all(s["status"] == "solved" and s["evaluations"] > 0 for s in summary.subsystems.values())
    assert summary.guaranteed_region["count"] > 0
    assert (run_dir / "trajectory.png").stat().st_size > 10_000
    rows = (run_dir / wire.TRAJECTORY_FILE).read_text().splitlines()
    assert rows[0] == "t," + ",".join(f"T{i}" for i in range(1, 9))
    assert len(rows) == 1 + 1 + R * 12  # header, x0, 12 pieces per step
    assert float(rows[-1].split(",")[0]) == pytest.approx(R * 1800.0)
    t0, t1, u, w = wire.read_applied(run_dir / wire.APPLIED_FILE, 8, 4)  # the u(t), w(t) panels' data
    assert len(t0) == R * 12 and t1[-1] == pytest.approx(R * 1800.0) and np.all(t1 > t0)
    for name in SUBSYSTEMS:
        assert read_controller(run_dir / "controllers" / f"{name}.json").status == "solved"

    bag = read_bag(run_dir / "bag")
    states = _data(bag, wire.STATE_TOPIC)
    inputs = _data(bag, wire.INPUT_TOPIC)
    assert len(states) == R + 1 and [int(d[1]) for d in states] == list(range(R + 1))
    assert [d[0] for d in states] == [k * 1800.0 for k in range(R + 1)]
    assert len(inputs) == R and [int(d[0]) for d in inputs] == list(range(R))
    # One dimension named "states"/"inputs"; the element names and units are in the latched layout.
    assert bag[wire.resolve(wire.STATE_TOPIC)][0][1].layout.dim[0].label == "states"
    assert bag[wire.resolve(wire.INPUT_TOPIC)][0][1].layout.dim[0].label == "inputs"
    (layout,) = [wire.decode_layout(d, load_problem(PROBLEM).system.states) for d in _data(bag, wire.LAYOUT_TOPIC)]
    assert layout.state_names == ["t", "k", *(f"T{i}" for i in range(1, 9))]
    assert layout.state_units == ["s", ""] + ["°C"] * 8 and layout.problem_hash == summary.problem["hash"]
    keystore = run_dir / "keystore"
    for name in SUBSYSTEMS:
        docs = [LocalController(d) for d in _signed(bag, wire.controller_topic(name), keystore, name)]
        assert len(docs) == 1 and docs[0].status == "solved"
        assert docs[0].problem_hash == summary.problem["hash"]
        assert len(_data(bag, wire.valid_sets_topic(name))) == 1
    states_names = load_problem(PROBLEM).system.states
    composed = [wire.decode_composed(d, states_names)
                for d in _signed(bag, wire.COMPOSED_TOPIC, keystore, COORDINATOR)]
    assert len(composed) == 1 and composed[0].count > 0
    signed_states = _signed(bag, wire.SIGNED_STATE_TOPIC, keystore, SIMULATOR)
    assert [wire.decode_state(d, 8) for d in signed_states] == [(d[0], int(d[1]), list(d[2:])) for d in states]
    signed_inputs = _signed(bag, wire.SIGNED_INPUT_TOPIC, keystore, COORDINATOR)
    decoded = [wire.decode_input(d, 8) for d in signed_inputs]
    assert [(i.k, i.u) for i in decoded] == [(int(d[0]), list(d[1:])) for d in inputs]
    # Each input answers the state of its step (its digest), the one the simulator held.
    assert [i.state for i in decoded] == [wire.state_digest(d) for d in signed_states[:R]]
    verdicts = _verdicts(bag, keystore)
    assert len(verdicts) == R + 2
    assert [v.step for v in verdicts[:-1]] == list(range(R + 1))
    assert verdicts[-1].final == "satisfied"
    # The x^k in the bag are the ones the verdicts judged.
    assert [v.in_cell for v in verdicts[:-1]] == [True] * (R + 1)
    # Typed copies for plotters (issue 9 §3): a Temperature per room (the model's kind)
    # stamped t = kτ in sim time, the applied inputs and the margins as numbers.
    xs = [list(d)[2:] for d in states]
    for i, room in enumerate(states_names):
        temps = [m for _, m in bag[wire.resolve(wire.state_topic(room))]]
        assert {m.__msgtype__ for m in temps} == {"sensor_msgs/msg/Temperature"}
        assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in temps] == [(k * 1800, 0) for k in range(R + 1)]
        assert {m.header.frame_id for m in temps} == {room}
        assert [m.temperature for m in temps] == [x[i] for x in xs]
    for j in range(8):
        assert _data(bag, wire.applied_input_topic(f"u{j + 1}")) == [list(d)[1 + j] for d in inputs]
    assert _data(bag, wire.MARGIN_TOPIC) == [v.margin for v in verdicts[:-1]]
    # Diagnostics: every subsystem reported OK/solved at least once.
    solved = set()
    for _, arr in bag.get(wire.resolve(wire.DIAGNOSTICS_TOPIC), []):
        for st in arr.status:
            if st.message == "solved" and st.level == 0:
                solved.add(st.name)
    assert solved >= {wire.status_name(n) for n in SUBSYSTEMS}
    # Every node runs on sim time (the coordinator's use_sim_time defaults to true, the
    # launch file sets it for the subsystems): all stamps are simulator seconds (<= r*tau).
    stamps = {}
    for _, arr in bag.get(wire.resolve(wire.DIAGNOSTICS_TOPIC), []):
        for st in arr.status:
            stamps.setdefault(st.name, []).append(arr.header.stamp.sec)
    assert max(stamps[wire.COORDINATOR_STATUS]) <= R * 1800
    assert max(stamps[wire.status_name("S1")]) <= R * 1800
    assert len(bag.get(wire.CLOCK_TOPIC, [])) > 0
    return summary


@pytest.mark.parametrize("scenario", ["random", "corners", "high"])
def test_whole_launch_satisfies_plan(procs, tmp_path, scenario):
    run_dir = tmp_path / "run"
    if scenario == "random":
        # Through `agrefine demo`, from a directory without config/: it finds the launch
        # file and the problem itself.
        proc = procs.spawn([AGREFINE, "demo", f"scenario:={scenario}", "seed:=1",
                            "--run-dir", str(run_dir)], cwd=str(tmp_path))
    else:
        proc = _launch(procs, run_dir, f"scenario:={scenario}", "seed:=2")
    assert proc.wait(120) == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    out = proc.stdout
    assert re.search(rf"\[simulator\].*scenario {scenario}, seed \d", out + proc.stderr)
    assert "[launch] coordinator has on_exit: shutdown" in out
    _check_satisfied_run(run_dir, scenario)
    if scenario == "random":
        tail = out.splitlines()[-20:]
        assert f"[demo] run directory: {run_dir.resolve()}" in tail
        assert any(line.startswith("[demo] verdict: satisfied") for line in tail)
        assert "[demo]   summary.json" in "\n".join(tail)
        assert tail[-1] == "[demo] exit status 0"
        # The demo drew its plot from a frame prepared during the loop: the same PNG as drawn at once.
        from agrefine.io.plots import plot_run
        drawn = (run_dir / "trajectory.png").read_bytes()
        assert plot_run(load_problem(PROBLEM), run_dir).read_bytes() == drawn


def test_scenarios_drive_different_trajectories(tmp_path):
    """The disturbance scenarios really differ (guards against a scenario being ignored)."""
    import numpy as np
    from agrefine.disturbances import make_disturbance

    prob = load_problem(PROBLEM)
    low = make_disturbance("low", prob.w_lo, prob.w_hi, prob.tau, 12, 0).values(0)
    high = make_disturbance("high", prob.w_lo, prob.w_hi, prob.tau, 12, 0).values(0)
    assert not np.allclose(low, high)


def test_killed_subsystem_does_not_stop_the_loop(procs, tmp_path):
    run_dir = tmp_path / "run"
    # 1800 sim s per wall s: the loop takes ~4 s, plenty of time to kill S3 mid-run.
    launch = _launch(procs, run_dir, "scenario:=switching", "rate:=1800.0", "plot:=false")
    pid = int(launch.wait_for_line(r"\[launch\] started S3 \(pid (\d+)\)", 30).group(1))
    # Node logs (rclpy logs to stderr) are relayed on the launcher's stderr.
    launch.wait_for_line(r"\[coordinator\].*step 0: x in", 90, "err")
    os.kill(pid, signal.SIGKILL)  # by PID; the launcher itself stays alive
    assert launch.wait(120) == 0, launch.stdout[-4000:]
    lines = launch.stdout.splitlines()
    killed = next(i for i, l in enumerate(lines) if f"S3 (pid {pid}) exited with status 137" in l)
    done = next(i for i, l in enumerate(lines) if re.search(r"coordinator \(pid \d+\) exited", l))
    assert killed < done, "S3 must have died while the coordinator was running"
    assert "final verdict: satisfied" in launch.stderr
    assert "S3 failed (status 137); the run goes on" in launch.stdout
    assert _summary(run_dir).final.final == "satisfied"
    bag = read_bag(run_dir / "bag")
    assert len(_data(bag, wire.INPUT_TOPIC)) == R
    assert len(_data(bag, wire.STATE_TOPIC)) == R + 1


def _node(procs, name, *params, env=None):
    return procs.agrefine_node(name, *params, env=env)  # -p keystore:= the session's keystore


def test_restarted_coordinator_resumes_and_satisfies(procs, tmp_path):
    env = dict(os.environ, AGREFINE_RUN_DIR=str(tmp_path))
    subs = [_node(procs, "subsystem", f"problem:={PROBLEM}", f"subsystem:={n}", env=env)
            for n in SUBSYSTEMS]
    sim = _node(procs, "simulator", f"problem:={PROBLEM}", "scenario:=corners", "seed:=5", env=env)
    first = _node(procs, "coordinator", f"problem:={PROBLEM}", env=env)
    first.wait_for_line(r"step 1: x in σ\^1", 90, "err")
    first.signal(signal.SIGKILL)
    assert first.wait(20) == -signal.SIGKILL
    assert "final verdict" not in first.stderr

    second = _node(procs, "coordinator", f"problem:={PROBLEM}", env=env)
    assert second.wait(90) == 0, second.stderr[-3000:]
    err = second.stderr
    m = re.search(r"resuming run ([0-9a-f]{12}) at step (\d+)", err)  # the run its directory records
    assert m and int(m.group(2)) in (1, 2), err[-3000:]
    assert m.group(1) == load_run(tmp_path, load_problem(PROBLEM).hash)[:12]
    assert f"resumed run {m.group(1)}" in err and re.search(rf"problem building8 \(\w+\), new run {m.group(1)}",
                                                           first.stderr)
    assert "final verdict: satisfied" in err
    summary = _summary(tmp_path)
    final = summary.final
    assert final.final == "satisfied"
    assert final.resumed_from_step == int(m.group(2))
    assert final.steps_checked == list(range(R + 1)) and final.unverified_steps == []
    early = [s for s in summary.steps if s.source == wire.TRAJECTORY_FILE]
    assert [s.step for s in early] == list(range(int(m.group(2))))
    assert (tmp_path / "trajectory.png").is_file()
    # The simulator saw exactly one applied input per step, none twice.
    sim.wait_for_line(r"published state k=4 \(last plan step\)", 30, "err")
    applied = re.findall(r"input of step (\d+) applied", sim.stderr)
    assert applied == [str(k) for k in range(R)]
    for p in subs + [sim]:
        p.signal(signal.SIGTERM)
    assert [p.wait(20) for p in subs + [sim]] == [0] * (len(subs) + 1)


def test_topic_echo_late_joiner_sees_s3_valid_sets(procs, tmp_path):
    s3 = _node(procs, "subsystem", f"problem:={PROBLEM}", "subsystem:=S3",
               f"controllers_dir:={tmp_path}")
    s3.wait_for_line(r"S3: solved .*published valid sets", 60, "err")
    echo = procs.spawn([AGREFINE, "topic", "echo", wire.resolve(wire.valid_sets_topic("S3")), "--once",
                        "--timeout", "15"])
    assert echo.wait(40) == 0, echo.stderr
    expected = summarize_valid_sets(wire.valid_sets_document(wire.controller_document(
        refine(load_problem(PROBLEM), "S3"))))
    assert echo.stdout == expected + "\n---"
    assert echo.stdout.startswith("valid sets of S3 (problem ")
    assert "k=0: 4/4 valid" in echo.stdout
    assert json.loads((tmp_path / "S3.json").read_text())["subsystem"]["name"] == "S3"
    diag = procs.spawn([AGREFINE, "topic", "echo", wire.resolve(wire.DIAGNOSTICS_TOPIC), "--once", "--timeout", "15"])
    assert diag.wait(40) == 0, diag.stderr
    assert "name: agrefine/S3" in diag.stdout and "message: solved" in diag.stdout
    assert "key: problem_hash" in diag.stdout
    s3.signal(signal.SIGTERM)
    assert s3.wait(20) == 0


def test_subsystem_node_bad_problem_exits_2(procs, tmp_path):
    node = _node(procs, "subsystem", f"problem:={tmp_path}/missing.yaml", "subsystem:=S1")
    assert node.wait(30) == 2
    assert "cannot read problem file" in node.stderr


def test_coordinator_ignores_controller_of_other_problem(procs, tmp_path, keystore):
    """A subsystem node of another problem does not serve this run (it refuses the run's announcement,
    signed for another problem); a controller signed for another problem is refused by the coordinator."""
    other = _node(procs, "subsystem", f"problem:={PAPER}", "subsystem:=S3")
    other.wait_for_line(r"S3: solved", 60, "err")
    ours, theirs = load_problem(PROBLEM).hash, load_problem(PAPER).hash
    doc = wire.controller_document(refine(load_problem(PAPER), "S3"))
    envelope = Signer(keystore, "S3", theirs, "0a" * 16).sign(wire.resolve(wire.controller_topic("S3")), doc)
    (tmp_path / "other.json").write_text(json.dumps([{"topic": wire.controller_topic("S3"), "type": "String",
                                                      "data": envelope}]))
    procs.python(str(Path(__file__).with_name("forger.py")), str(tmp_path / "other.json"))
    coord = _node(procs, "coordinator", f"problem:={PROBLEM}", "timeout:=4.0", "plot:=false",
                  f"run_dir:={tmp_path}")
    assert coord.wait(60) == exit_status.REFUSED, coord.stderr[-3000:]
    assert f"controller on /agrefine/S3/controller refused: message on /agrefine/S3/controller: " \
           f"signed by 'S3' for problem '{theirs}', not '{ours}'" in coord.stderr
    other.wait_for_line(rf"run announcement refused: message on /agrefine/coordinator/run: signed by 'coordinator' "
                        rf"for problem '{ours[:64]}', not '{theirs}'", 20, "err")
    assert "controller published" not in other.stderr
    final = _summary(tmp_path).final
    assert final.final == "refused"
    assert final.reason.startswith("no controller from S1, S2, S3, S4, S5 within 4 s")


def test_paper_problem_is_refused_without_actuation(procs, tmp_path):
    run_dir = tmp_path / "run"
    launch = procs.python("-m", "agrefine_ros.launcher", str(LAUNCH), f"problem:={PAPER}",
                          "--run-dir", str(run_dir))
    assert launch.wait(120) == exit_status.REFUSED, launch.stdout[-3000:]
    summary = _summary(run_dir)
    final = summary.final
    assert final.final == "refused"
    assert final.reason.startswith("subsystem S2 failed: step 0: no valid symbol")
    assert final.reason.endswith("; no guaranteed composed controller")
    assert summary.subsystems["S2"]["status"] == "failed"
    assert not (run_dir / "trajectory.png").exists()
    bag = read_bag(run_dir / "bag")
    assert _data(bag, wire.INPUT_TOPIC) == []
    assert _data(bag, wire.STATE_TOPIC) == []
    assert _data(bag, wire.COMPOSED_TOPIC) == []
    verdicts = _verdicts(bag, run_dir / "keystore", PAPER)
    assert [v.final for v in verdicts] == ["refused"]
    assert "subsystem S2 failed" in verdicts[0].reason
    errors = [st for _, arr in bag.get(wire.resolve(wire.DIAGNOSTICS_TOPIC), []) for st in arr.status
              if st.name == wire.COORDINATOR_STATUS and st.level == 2]
    assert errors and errors[-1].message.startswith("refused: subsystem S2 failed")


def test_killed_recorder_is_reported_and_its_bag_recovered(procs, tmp_path):
    """kill -9 of the recorder mid-run: the launch says so and recovers the bag at its end;
    rosbags and mcap both read it; what is missing is at most the last flush period (2 s)."""
    run_dir = tmp_path / "run"
    launch = _launch(procs, run_dir, "scenario:=corners", "rate:=900.0", "plot:=false")
    pid = int(launch.wait_for_line(r"\[launch\] started recorder \(pid (\d+)\)", 30).group(1))
    launch.wait_for_line(r"\[coordinator\].*step 2: x in", 90, "err")  # > flush_period after the start
    import time
    killed = time.time_ns()
    os.kill(pid, signal.SIGKILL)
    assert launch.wait(120) == 0, launch.stdout[-4000:]
    out = launch.stdout.splitlines()
    assert f"[launch] recorder (pid {pid}) exited with status 137" in out
    assert "[launch] died during the run: recorder (status 137)" in out
    bag_dir = run_dir / "bag"
    assert f"[launch] recorder left an incomplete bag; recovered it (as `agrefine bag recover {bag_dir}` does):" in out
    m = re.search(r"\[launch\] recovered (\d+) messages on (\d+) topics into ", launch.stdout)
    assert m and int(m.group(1)) > 0, launch.stdout[-4000:]
    lost = re.search(r"\[launch\] lost: (no bytes of the file|the last \d+ of \d+ bytes)", launch.stdout)
    assert lost
    assert out[-1] == "[launch] exit status 0"
    assert _summary(run_dir).final.final == "satisfied"
    assert (bag_dir / "bag_0.mcap.damaged").read_bytes().startswith(b"\x89MCAP0\r\n")

    bag = read_bag(bag_dir)  # rosbags
    assert sum(len(v) for v in bag.values()) == int(m.group(1))
    clock = [t for t, _ in bag[wire.resolve(wire.CLOCK_TOPIC)]]  # ~20 Hz, wall stamps
    assert clock == sorted(clock) and max(b - a for a, b in zip(clock, clock[1:])) < 1.5e9  # no chunk missing
    assert clock[-1] < killed and (killed - clock[-1]) / 1e9 < 2.0 + 1.0  # the last flush period, + slack
    seen = _summary(run_dir).states  # every x^k of the run, as the coordinator saw it
    full = [seen[k] for k in sorted(seen)]
    states = _data(bag, wire.STATE_TOPIC)
    assert 1 <= len(states) <= R + 1 and [list(d)[2:] for d in states] == [list(x) for x in full[:len(states)]]
    from mcap.reader import make_reader
    from agrefine_ros.recorder_node import typestore
    with open(bag_dir / "bag_0.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary().statistics.message_count == int(m.group(1))
        topic = wire.resolve(wire.STATE_TOPIC)
        rows = [typestore().deserialize_cdr(msg.data, schema.name).data.tolist()
                for schema, channel, msg in reader.iter_messages(topics=[topic])]
    assert rows == [list(d) for d in states]
    print(f"\nFAULT recorder kill -9 at step 2: verdict satisfied, bag recovered at the end of the launch: "
          f"{m.group(1)} messages, lost {lost.group(1)}; the last /clock message {(killed - clock[-1]) / 1e9:.1f} s "
          "before the kill")


def test_two_graphs_in_namespaces_share_a_domain_without_cross_talk(procs, tmp_path):
    """namespace:=/west and namespace:=/east in one ROS domain (issue 9 §2): each graph has
    its own topics (its /clock too), its own verdict and run directory, and `topic list`
    shows both sets."""
    east_problem = tmp_path / "building8_east.yaml"
    east_problem.write_text(PROBLEM.read_text().replace("name: building8", "name: building8_east", 1))
    problems = {"west": PROBLEM, "east": east_problem}
    hashes = {ns: load_problem(path).hash for ns, path in problems.items()}
    assert hashes["west"] != hashes["east"]
    runs = {ns: tmp_path / ns for ns in hashes}
    west = procs.python("-m", "agrefine_ros.launcher", str(LAUNCH), f"problem:={PROBLEM}",
                        "namespace:=/west", "rate:=600.0", "plot:=false", "--run-dir", str(runs["west"]))
    east = procs.python("-m", "agrefine_ros.launcher", str(LAUNCH), f"problem:={east_problem}",
                        "namespace:=/east", "rate:=600.0", "scenario:=corners", "plot:=false",
                        "--run-dir", str(runs["east"]))
    for launch in (west, east):
        launch.wait_for_line(r"\[coordinator\].*step 0: x in", 120, "err")
    # Both graphs run ~12 s more (3 s per step); a listing that discovery has not completed yet
    # (16 participants, a loaded machine) is taken again.
    expected = [wire.STATE_TOPIC, wire.INPUT_TOPIC, wire.VERDICT_TOPIC, wire.COMPOSED_TOPIC,
                wire.DIAGNOSTICS_TOPIC, "clock", *(wire.controller_topic(s) for s in SUBSYSTEMS)]
    wanted = {wire.resolve(t, ns) for ns in ("/west", "/east") for t in expected}
    topics, deadline = set(), time.monotonic() + 8
    while not wanted <= topics and time.monotonic() < deadline:
        listing = procs.spawn([AGREFINE, "topic", "list", "--wait", "1.5"])
        assert listing.wait(40) == 0, listing.stderr
        topics = set(listing.stdout.splitlines())
    assert wanted <= topics, sorted(wanted - topics)
    assert not {wire.resolve(wire.STATE_TOPIC), wire.resolve(wire.VERDICT_TOPIC)} & topics
    assert [west.wait(120), east.wait(120)] == [0, 0], west.stdout[-3000:] + east.stdout[-3000:]
    for ns, launch in (("west", west), ("east", east)):
        summary = _summary(runs[ns])
        assert summary.final.final == "satisfied" and summary.problem["hash"] == hashes[ns]
        assert "is for problem" not in launch.stderr  # no controller of the other graph
        assert "recording /" not in launch.stderr  # the recorder's per-topic lines are DEBUG
        bag = read_bag(runs[ns] / "bag")
        assert bag and all(t.startswith(f"/{ns}/") for t in bag), sorted(bag)
        verdicts = _verdicts(bag, runs[ns] / "keystore", problems[ns], f"/{ns}")
        assert [v.step for v in verdicts[:-1]] == list(range(R + 1))
        assert verdicts[-1].problem_hash == hashes[ns]
        assert len(_data(bag, wire.resolve(wire.STATE_TOPIC, f"/{ns}"))) == R + 1
        assert bag[f"/{ns}/clock"]


def test_sigint_mid_run_writes_an_interrupted_summary(procs, tmp_path):
    """SIGINT to the launcher mid-run: summary.json says ``interrupted`` with the steps so far."""
    run_dir = tmp_path / "run"
    launch = _launch(procs, run_dir, "rate:=600.0", "plot:=false")  # 3 s per plan step
    launch.wait_for_line(r"\[coordinator\].*step 1: x in", 120, "err")
    launch.signal(signal.SIGINT)
    assert launch.wait(60) == 130, launch.stdout[-3000:]
    assert "did not stop" not in launch.stdout
    summary = _summary(run_dir)
    assert summary.final.final == "interrupted"
    assert re.fullmatch(r"stopped by signal 15 after step [12]", summary.final.reason), summary.final
    assert summary.final.steps_checked == [s.step for s in summary.steps]
    assert summary.final.steps_checked[:2] == [0, 1]
    assert sorted(summary.subsystems) == SUBSYSTEMS and summary.guaranteed_region["count"] > 0
