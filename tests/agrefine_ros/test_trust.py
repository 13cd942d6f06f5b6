"""Issue 8 §1 and §2 against real nodes: forged and malformed messages, a second
coordinator, a dead or restarted simulator, the liveness deadline.

Messages are forged by ``forger.py`` (one latched publisher per topic); genuine controller
documents come from an in-process solve, signed with the session keystore (conftest), so no
test waits for a refinement node. Figures printed with ``-s`` feed the "Faults
survived" table of docs/trust.md.
"""
import base64
import copy
import json
import math
import os
import re
import signal
import sys
import time
from pathlib import Path

import pytest

from agrefine import exit_status, wire
from agrefine.problem import load_problem
from agrefine.trust.signing import COORDINATOR, DOMAIN, SIMULATOR, Keystore, Signer, canonical_json
from agrefine.solve import solve_problem

HERE = Path(__file__).resolve().parent
PROBLEM = HERE.parents[1] / "config" / "building8.yaml"
R = 4


@pytest.fixture(scope="module")
def problem():
    return load_problem(PROBLEM)


@pytest.fixture(scope="module")
def controllers(problem):
    """``{name: controller document}`` of building8, solved in-process."""
    return {r.name: wire.controller_document(r) for r in solve_problem(problem)["results"]}


OTHER_RUN = "0a" * 16  # a run that is not the graph's (an earlier one)


def _signed(keystore, principal, topic, body, problem, run=OTHER_RUN):
    """An envelope for ``topic`` as a node in ``/`` signs it (the name fully qualified) in ``run``."""
    return Signer(keystore, principal, problem.hash, run).sign(wire.resolve(topic), body)


def _forge(procs, tmp_path, keystore, messages, name="forged"):
    """The forger, with ``keystore`` for the messages it signs as a node of the run would."""
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(messages))
    proc = procs.python(str(HERE / "forger.py"), str(path), "--ros-args", "-r", f"__node:={name}",
                        env=dict(os.environ, AGREFINE_PROBLEM=str(PROBLEM), AGREFINE_KEYSTORE=str(keystore)))
    return proc


def _string(topic, data, wait=False):
    return {"topic": topic, "type": "String", "data": data, "wait": wait}


def _live(principal, topic, body, wait=False, **extra):
    """A message the forger signs as ``principal`` into the graph's run when it sends it."""
    return {"topic": topic, "type": "String", "sign": principal, "body": body, "wait": wait, **extra}


def _genuine(keystore, problem, controllers, names, wait=False):
    """The controllers of ``names`` as their subsystem nodes would publish them: signed into the run."""
    return [_live(n, wire.controller_topic(n), controllers[n], wait) for n in names]


def _node(procs, name, *params, env=None):
    """``agrefine node NAME`` with ``-p keystore:=`` the session's keystore; a coordinator draws no
    plot (these tests read verdicts; test_system checks the plot)."""
    if name == "coordinator":
        params = ("plot:=false", *params)
    return procs.agrefine_node(name, *params, env=env)


def _summary(run_dir):
    return wire.decode_run_summary(json.loads((run_dir / wire.SUMMARY_FILE).read_text()))


def _centre(problem, k=0):
    cell = problem.plan[k]
    return "[" + ", ".join(repr(float(v)) for v in (cell.lo + cell.hi) / 2) + "]"


# --- §1 ------------------------------------------------------------------------------------

def test_forged_controller_with_the_right_hash_is_refused_never_composed(procs, tmp_path, keystore,
                                                                       problem, controllers):
    forged = copy.deepcopy(controllers["S3"])
    u_lo = [min(v[j] for v in forged["subsystem"]["input_values"]) for j in range(2)]
    for step in forged["steps"]:
        for sym in step["symbols"]:
            if sym["input"] is not None:
                sym["input"] = list(u_lo)
    assert forged["problem"]["hash"] == problem.hash
    topic = wire.controller_topic("S3")
    # Signed with S3's own key: only the certification can catch it.
    _forge(procs, tmp_path, keystore, _genuine(keystore, problem, controllers, ["S1", "S2", "S4", "S5"])
           + [_live("S3", topic, forged)])
    coord = _node(procs, "coordinator", f"problem:={PROBLEM}", "timeout:=12.0", f"run_dir:={tmp_path}")
    assert coord.wait(60) == exit_status.REFUSED, coord.stderr[-3000:]
    err = coord.stderr
    assert re.search(r"controller on /agrefine/S3/controller refused: controller of S3 does not certify "
                     r"\(\d+ of 18 entries fail; first: step \d, symbol \d+ \(.*\), u=\[.*\]: RS\^AG2", err), err
    assert not re.search(r"\]: composed S1", err) and "input u=" not in err
    final = _summary(tmp_path).final
    assert final.final == "refused"
    assert final.reason.startswith("no controller from S3 within 12 s (controller of S3 does not certify")


def test_forged_inputs_are_ignored_by_the_simulator(procs, tmp_path, keystore, problem):
    env = dict(os.environ, AGREFINE_RUN_DIR=str(tmp_path))
    sim = _node(procs, "simulator", f"problem:={PROBLEM}", f"initial_state:={_centre(problem)}", env=env)
    sim.wait_for_line(r"nonce [0-9a-f]{8}: waiting for a run that answers it", 30, "err")
    # A coordinator came and went (refused, no controllers), after announcing its run to the simulator:
    # the forger is alone with the plant, and knows the run (the simulator's hello names it).
    coord = _node(procs, "coordinator", f"problem:={PROBLEM}", "timeout:=1.0", f"run_dir:={tmp_path / 'c'}")
    assert coord.wait(40) == exit_status.REFUSED
    sim.wait_for_line(r"published state k=0", 30, "err")
    topic, u = wire.SIGNED_INPUT_TOPIC, [0.5] * 8
    some = "0" * 64  # the digest of a state the simulator does not hold
    forger = _forge(procs, tmp_path, keystore, [
        {"topic": wire.INPUT_TOPIC, "type": "Float64MultiArray", "label": wire.INPUT_DIM,
         "data": [0.0, *u], "wait": False},  # the unsigned array: nobody subscribes (the simulator takes signed)
        _string(topic, json.dumps(wire.input_document(0, u, some)), wait=True),       # unsigned document
        _live("S3", topic, wire.input_document(0, u, some), True, answer=True),       # a subsystem's key
        _live(COORDINATOR, topic, wire.input_document(0, u[:3], some), True, answer=True),
        _live(COORDINATOR, topic, wire.input_document(0, u, some), True, answer=True,
              sign_topic=wire.INPUT_TOPIC),                                            # other topic
        _live(COORDINATOR, topic, wire.input_document(1, u, some), True, answer=True),  # other step
        _live(COORDINATOR, topic, wire.input_document(0, u, some), True),              # another state
        _string(topic, _signed(keystore, COORDINATOR, topic, wire.input_document(0, u, some), problem), True),
    ])
    forger.wait_for_line(r"forged 8", 60)
    sim.wait_for_line(r"input refused: message on /plant/input/signed: signed by 'coordinator' for run", 20, "err")
    err = sim.stderr
    assert "input refused: message on /plant/input/signed: nested 2 deep, more than 1" in err  # no envelope
    assert "input refused: message on /plant/input/signed: signed by 'S3', but only coordinator may " \
           "publish there" in err
    assert "input refused: agrefine.input/2 u: expected a list of 8 numbers, got 3" in err
    assert (f"signed by 'coordinator' for topic '{wire.resolve(wire.INPUT_TOPIC)}', "
            f"not '{wire.resolve(wire.SIGNED_INPUT_TOPIC)}'") in err
    assert "input for step 1 ignored (current step 0)" in err
    assert "input refused: the input of step 0 answers another state (digest 000000000000), not the one this " \
           "simulator holds" in err
    assert f"for run '{OTHER_RUN[:16]}', not this run" in err and "a message of another run" in err
    assert "applied" not in err
    assert len((tmp_path / wire.TRAJECTORY_FILE).read_text().splitlines()) == 2  # header and x^0 only
    sim.signal(signal.SIGTERM)
    assert sim.wait(20) == 0


def test_second_coordinator_is_reported(procs, tmp_path):
    first = _node(procs, "coordinator", f"problem:={PROBLEM}", "timeout:=8.0", f"run_dir:={tmp_path / 'a'}")
    second = _node(procs, "coordinator", f"problem:={PROBLEM}", "timeout:=8.0", f"run_dir:={tmp_path / 'b'}")
    pattern = (r"another node publishes on my topics: /agrefine/coordinator/verdict \(2 publishers: "
               r"/coordinator, /coordinator\)")
    for coord in (first, second):
        coord.wait_for_line(pattern, 30, "err")
    assert [first.wait(40), second.wait(40)] == [exit_status.REFUSED] * 2


AGREFINE = str(Path(sys.executable).parent / "agrefine")


def _second_publisher_error(procs, status_name, topic, names):
    """Echo /diagnostics until ``status_name`` reports ERROR for a second publisher on
    ``topic`` naming both publishers ``names``; return that status (a dict from the echo's YAML).
    (Until the other participant's node list arrives, a status may name it ``a node not yet
    discovered``: a later one, every 1 s, names it.)"""
    echo = procs.spawn([AGREFINE, "topic", "echo", wire.DIAGNOSTICS_TOPIC, "--timeout", "30"])
    found = f"{topic} (2 publishers: {names})"
    echo.wait_for_line(rf'message: "another node publishes on my topics: .*{re.escape(found)}', 60)
    echo.signal(signal.SIGTERM)
    echo.wait(20)
    import yaml
    statuses = [st for doc in yaml.safe_load_all(echo.stdout) if doc for st in doc.get("status", [])]
    errors = [st for st in statuses if st["name"] == status_name and st["level"] == 2 and found in st["message"]]
    assert errors, [(st["name"], st["level"], st["message"]) for st in statuses]
    return errors[0]


def test_second_simulator_is_reported(procs, tmp_path):
    sims = [_node(procs, "simulator", f"problem:={PROBLEM}", f"run_dir:={tmp_path / n}") for n in "ab"]
    for sim in sims:
        sim.wait_for_line(r"scenario \S+, seed", 30, "err")
    state, signed = wire.resolve(wire.STATE_TOPIC), wire.resolve(wire.SIGNED_STATE_TOPIC)
    error = _second_publisher_error(procs, wire.SIMULATOR_STATUS, state, "/simulator, /simulator")
    assert error["message"].startswith(f"another node publishes on my topics: {state} (2 publishers: "
                                       f"/simulator, /simulator); {signed} (2 publishers")
    assert f"{wire.resolve(wire.CLOCK_TOPIC)} (2 publishers" in error["message"]
    values = {kv["key"]: kv["value"] for kv in error["values"]}
    assert values["second_publishers"].startswith(f"{state} (2 publishers")
    for sim in sims:
        sim.signal(signal.SIGTERM)
        assert sim.wait(30) == 0


def test_second_subsystem_of_the_same_name_is_reported(procs, tmp_path):
    subs = [_node(procs, "subsystem", f"problem:={PROBLEM}", "subsystem:=S1", f"run_dir:={tmp_path / n}")
            for n in "ab"]
    controller = wire.resolve(wire.controller_topic("S1"))
    error = _second_publisher_error(procs, wire.status_name("S1"), controller, "/subsystem, /subsystem")
    assert error["message"].startswith(f"another node publishes on my topics: {controller} (2 publishers: "
                                       "/subsystem, /subsystem)")  # `agrefine node` does not rename them
    assert f"{wire.resolve(wire.valid_sets_topic('S1'))} (2 publishers" in error["message"]
    for sub in subs:
        sub.signal(signal.SIGTERM)
        assert sub.wait(60) == 0


# --- §2 ------------------------------------------------------------------------------------

def _nan_envelope(keystore, principal, topic, body, problem):
    """An envelope correctly signed by ``principal`` whose payload holds a NaN (no Signer makes one)."""
    payload = json.dumps({"v": 2, "signer": principal, "topic": wire.resolve(topic), "problem": problem.hash,
                          "run": OTHER_RUN, "seq": time.time_ns(), "body": body}, sort_keys=True,
                         separators=(",", ":"))
    signature = Keystore(keystore).private_key(principal).sign(DOMAIN + payload.encode())
    return canonical_json({"signer": principal, "payload": payload,
                           "signature": base64.b64encode(signature).decode()})


def test_malformed_messages_are_refused_and_a_missing_plant_stalls(procs, tmp_path, keystore, problem,
                                                                   controllers):
    state = wire.SIGNED_STATE_TOPIC
    nested = "[" * 100_000 + "]" * 100_000  # 200 KB: a RecursionError in json.loads
    x = [20.0] * 8
    _forge(procs, tmp_path, keystore, [
        _string(wire.controller_topic("S3"), nested, wait=True),
        _string(state, _nan_envelope(keystore, SIMULATOR, state, {"schema": wire.STATE_SCHEMA, "t": 0.0,
                                                                  "k": 0, "x": [math.nan] * 8}, problem), True),
        _live(SIMULATOR, state, wire.state_document(0.0, 0, x[:5]), True),
        _string(state, _signed(keystore, COORDINATOR, state, wire.state_document(0.0, 0, x), problem), True),
    ] + _genuine(keystore, problem, controllers, ["S1", "S2", "S3", "S4", "S5"], wait=True))
    t0 = time.monotonic()
    coord = _node(procs, "coordinator", f"problem:={PROBLEM}", "timeout:=60.0", "liveness_grace:=3.0",
                  f"run_dir:={tmp_path}")
    assert coord.wait(90) == exit_status.STALLED, coord.stderr[-3000:]
    err = coord.stderr
    assert "controller on /agrefine/S3/controller refused: message on /agrefine/S3/controller: nested " \
           "100000 deep, more than 1" in err
    assert re.search(r"state on /plant/state/signed refused: .*payload of 'simulator': non-finite number NaN",
                     err)
    assert "state on /plant/state/signed refused: agrefine.state/1 x: expected a list of 8 numbers, got 5" in err
    assert "state on /plant/state/signed refused: message on /plant/state/signed: signed by " \
           "'coordinator', but only simulator may publish there" in err
    assert "composed S1, S2, S3, S4, S5: guaranteed region 32 boxes" in err
    assert "stale: the state of step 0 is" in err
    final = _summary(tmp_path).final
    assert final.final == "stalled"
    assert final.reason.startswith("no state of step 0 ")
    assert "deadline 3.25 s = τ/rate + liveness_grace" in final.reason
    print(f"\nFAULT no simulator: verdict stalled, exit {exit_status.STALLED}, "
          f"{time.monotonic() - t0:.1f} s from coordinator start (grace 3 s)")


def _loop_with_controllers(procs, tmp_path, keystore, problem, controllers):
    _forge(procs, tmp_path, keystore, _genuine(keystore, problem, controllers, ["S1", "S2", "S3", "S4", "S5"]))


def test_killed_simulator_resumes_and_the_trajectory_is_appended(procs, tmp_path, keystore, problem, controllers):
    env = dict(os.environ, AGREFINE_RUN_DIR=str(tmp_path))
    _loop_with_controllers(procs, tmp_path, keystore, problem, controllers)
    params = [f"problem:={PROBLEM}", "scenario:=corners", "seed:=4", "rate:=900.0"]
    first = _node(procs, "simulator", *params, env=env)
    coord = _node(procs, "coordinator", f"problem:={PROBLEM}", "rate:=900.0", f"run_dir:={tmp_path}", env=env)
    first.wait_for_line(r"published state k=1 ", 90, "err")
    first.signal(signal.SIGKILL)
    killed = time.monotonic()
    assert first.wait(20) == -signal.SIGKILL
    rows_at_kill = len((tmp_path / wire.TRAJECTORY_FILE).read_text().splitlines())
    second = _node(procs, "simulator", *params, env=env)
    m = second.wait_for_line(r"restarted: resuming from trajectory.csv at step (\d+) ", 60, "err")
    resumed = int(m.group(1))
    assert resumed in (1, 2)
    second.wait_for_line(rf"published state k={resumed + 1} ", 60, "err")
    recovery = time.monotonic() - killed
    assert coord.wait(90) == 0, coord.stderr[-3000:]
    summary = _summary(tmp_path)
    assert summary.final.final == "satisfied" and summary.final.steps_checked == list(range(R + 1))
    rows = (tmp_path / wire.TRAJECTORY_FILE).read_text().splitlines()
    assert rows_at_kill >= 1 + 1 + 12 and rows[:rows_at_kill] == rows[:rows_at_kill]
    assert len(rows) == 1 + 1 + R * 12  # appended from the resumed step, nothing lost or repeated
    times = [float(r.split(",")[0]) for r in rows[1:]]
    assert times == sorted(times) and len(set(times)) == len(times)
    applied = re.findall(r"input of step (\d+) applied", first.stderr + second.stderr)
    assert applied == [str(k) for k in range(R)]
    print(f"\nFAULT simulator kill -9 at step 1 + restart: verdict satisfied, resumed at step {resumed}, "
          f"0 samples lost, {recovery:.1f} s from the kill to the next step's state")


def test_simulator_restarted_from_scratch_aborts_the_run(procs, tmp_path, keystore, problem, controllers):
    env = {k: v for k, v in os.environ.items() if k != "AGREFINE_RUN_DIR"}
    _loop_with_controllers(procs, tmp_path, keystore, problem, controllers)
    params = [f"problem:={PROBLEM}", "rate:=900.0"]
    # Each simulator its own run directory: the second has no trajectory to resume from.
    first = _node(procs, "simulator", *params, f"run_dir:={tmp_path / 'first'}", env=env)
    coord = _node(procs, "coordinator", f"problem:={PROBLEM}", "rate:=900.0", f"run_dir:={tmp_path}", env=env)
    first.wait_for_line(r"published state k=1 ", 90, "err")
    first.signal(signal.SIGKILL)
    first.wait(20)
    _node(procs, "simulator", *params, f"run_dir:={tmp_path / 'second'}", env=env)
    assert coord.wait(90) == exit_status.ABORTED, coord.stderr[-3000:]
    final = _summary(tmp_path).final
    assert final.final == "aborted"
    assert re.match(r"simulator restarted at step 0: its state of step 0 came after that of step [12]$",
                    final.reason), final.reason


def _recorder(procs, run_dir):
    """A recorder into ``run_dir/bag`` (to read the diagnostics back); stop it with SIGTERM."""
    rec = procs.python("-m", "agrefine_ros.recorder_node", "--ros-args", "-p", f"run_dir:={run_dir}",
                       "-p", "flush_period:=0.5")
    rec.wait_for_line(r"recording into ", 30, "err")
    return rec


def _statuses(bag_dir, name):
    """``[(level, message)]`` of the DiagnosticStatus ``name`` in the bag, in order."""
    from agrefine_ros.recorder_node import read_bag
    arrays = read_bag(bag_dir).get(wire.resolve(wire.DIAGNOSTICS_TOPIC), [])
    return [(st.level, st.message) for _, arr in arrays for st in arr.status if st.name == name]


def test_sim_time_past_the_deadline_stalls_the_run(procs, tmp_path, keystore, problem, controllers):
    """/clock runs on (400 sim s per wall s) while no state comes: stale (WARN) first, then
    ``stalled`` once sim time passes kτ + τ, long before the wall deadline (grace 120 s)."""
    rec = _recorder(procs, tmp_path / "rec")
    _loop_with_controllers(procs, tmp_path, keystore, problem, controllers)
    coord = _node(procs, "coordinator", f"problem:={PROBLEM}", "timeout:=60.0", "liveness_grace:=120.0",
                  f"run_dir:={tmp_path}")
    coord.wait_for_line(r"composed S1, S2, S3, S4, S5: guaranteed region", 90, "err")
    clock = procs.node("clock", "-p", "period:=0.05", "-p", "step:=20.0", "-p", "report:=600.0")
    t0 = time.monotonic()
    assert coord.wait(60) == exit_status.STALLED, coord.stderr[-3000:]
    stalled_after = time.monotonic() - t0
    clock.wait_for_line(r"clock at 1800", 1)  # the clock did pass kτ + τ = 1800 s
    assert "stale: the state of step 0 is" in coord.stderr
    reason = "sim time passed 1800 s without the state of step 0 (due at 0 s)"
    assert f"final verdict: stalled: {reason}" in coord.stderr
    final = _summary(tmp_path).final
    assert (final.final, final.reason) == ("stalled", reason)
    assert 1800 / 400 - 1 < stalled_after < 30  # by sim time (~4.5 s), not by the 120 s wall grace
    rec.signal(signal.SIGTERM)
    assert rec.wait(30) == 0
    statuses = _statuses(tmp_path / "rec" / "bag", wire.COORDINATOR_STATUS)
    warn = [m for level, m in statuses if level == 1]
    assert warn and warn[0].startswith("stale: the state of step 0 is"), statuses
    assert (2, f"stalled: {reason}") in statuses
    print(f"\nFAULT no state, sim time runs on: verdict stalled, exit {exit_status.STALLED}, "
          f"{stalled_after:.1f} s after /clock started (sim deadline 1800 s at 400 sim s/s)")


def test_a_publisher_not_yet_known_by_name_is_said_so():
    """rmw names the node of a publisher whose participant's node list has not arrived
    ``_NODE_NAME_UNKNOWN_``; the status says so in words instead of printing the placeholder."""
    from types import SimpleNamespace

    from agrefine_ros.trust import second_publishers

    controller, progress = wire.resolve(wire.controller_topic("S1")), wire.resolve(wire.progress_topic("S1"))
    pubs = {controller: [SimpleNamespace(node_namespace="/", node_name="subsystem"),
                         SimpleNamespace(node_namespace="_NODE_NAMESPACE_UNKNOWN_", node_name="_NODE_NAME_UNKNOWN_")],
            progress: [SimpleNamespace(node_namespace="/", node_name="subsystem")]}
    node = SimpleNamespace(get_publishers_info_by_topic=pubs.__getitem__, resolve_topic_name=lambda t: t)
    assert second_publishers(node, list(pubs)) == \
        [f"{controller} (2 publishers: /subsystem, a node not yet discovered)"]


# --- issue 18 §3: certification as a denial of service ---------------------------------------

def _many_boxes(doc, step, count):
    """S3's controller with ``count`` distinct tiny valid boxes at ``step`` (9000 made BoxUnion raise
    MemoryError: the coordinator died with a traceback and no verdict)."""
    hostile = copy.deepcopy(doc)
    (a0, b0), (a1, b1) = hostile["steps"][step]["cell"]
    u = next(s["input"] for s in hostile["steps"][step]["symbols"] if s["input"] is not None)
    hostile["steps"][step]["symbols"] = [
        {"box": [[a0 + (b0 - a0) * i / count, a0 + (b0 - a0) * (i + 1) / count],
                 [a1 + (b1 - a1) * (i * 7919 % count) / count, a1 + (b1 - a1) * (i * 7919 % count + 1) / count]],
         "level": 4, "input": u} for i in range(count)]
    return hostile


def _slow(doc, inputs):
    """S3's controller as ``agrefine.controller/2`` with ``inputs`` inputs per valid symbol: within every
    size bound, but slow to certify (one reach evaluation per input)."""
    slow = copy.deepcopy(doc)
    slow["schema"], slow["controller"] = wire.CONTROLLER_SETS_SCHEMA, {"choice": "min_cost", "weights": [1.0, 1.0]}
    grid = [[-(i % 100) / 100, -(i // 100) / (inputs / 100)] for i in range(inputs)]
    for step in slow["steps"]:
        for sym in step["symbols"]:
            sym["inputs"] = grid if sym["input"] is not None else []
    return slow


def test_a_hostile_controller_neither_kills_nor_blocks_the_coordinator(procs, tmp_path, keystore, problem,
                                                                      controllers):
    """Genuinely signed by S3 (a compromised key): 9000 boxes at one step are refused by the size
    bounds at once; a controller within the bounds but slow to certify is certified off the executor
    (its diagnostics go on every second, naming what it certifies) and refused at certify_timeout;
    the genuine one that follows composes, and the run ends satisfied."""
    rec = _recorder(procs, tmp_path / "rec")
    topic = wire.controller_topic("S3")
    _forge(procs, tmp_path, keystore, _genuine(keystore, problem, controllers, ["S1", "S2", "S4", "S5"])
           + [_live("S3", topic, _many_boxes(controllers["S3"], 1, 9000), True),
              _live("S3", topic, _slow(controllers["S3"], 20000), False, delay=1.0),
              _live("S3", topic, controllers["S3"], False, delay=6.0)])
    env = dict(os.environ, AGREFINE_RUN_DIR=str(tmp_path))
    sim = _node(procs, "simulator", f"problem:={PROBLEM}", "rate:=3600.0", env=env)
    coord = _node(procs, "coordinator", f"problem:={PROBLEM}", "rate:=3600.0", "certify_timeout:=2.0", env=env)
    assert coord.wait(120) == 0, coord.stderr[-3000:]
    err = coord.stderr
    assert "Traceback" not in err and "MemoryError" not in err
    assert "controller on /agrefine/S3/controller refused: controller of S3 refused by certification: step 1 has " \
           "9000 symbols, more than the 256 the problem's refinement can make (split^(d·max_depth)); ignored" in err
    assert re.search(r"controller on /agrefine/S3/controller refused: controller of S3 refused by certification: "
                     r"certification did not finish in time \(\d+ entries checked, step \d of 4\); ignored", err)
    assert re.search(r"composed S1, S2, S3, S4, S5: guaranteed region 32 boxes", err)
    assert _summary(tmp_path).final.final == "satisfied"
    rec.signal(signal.SIGTERM)
    assert rec.wait(30) == 0
    statuses = _statuses_with_values(tmp_path / "rec" / "bag", wire.COORDINATOR_STATUS)
    assert sum(values.get("certifying") == "S3" for _, _, values in statuses) >= 1, statuses  # timers ran
    sim.signal(signal.SIGTERM)
    assert sim.wait(20) == 0


def _statuses_with_values(bag_dir, name):
    from agrefine_ros.recorder_node import read_bag
    arrays = read_bag(bag_dir).get(wire.resolve(wire.DIAGNOSTICS_TOPIC), [])
    return [(st.level, st.message, {kv.key: kv.value for kv in st.values})
            for _, arr in arrays for st in arr.status if st.name == name]


@pytest.mark.parametrize("node", ["coordinator", "simulator", "subsystem"])
def test_a_keystore_of_another_problem_is_refused_at_start(procs, tmp_path, node):
    """Before: every controller refused as of an unknown signer, and the run refused after the 300 s
    controller timeout. Now: one line, exit 2, at start."""
    from agrefine.trust.signing import init_keystore, keystore_principals
    other = init_keystore(tmp_path / "other", keystore_principals(["A", "B"]))
    t0 = time.monotonic()
    proc = procs.agrefine_node(node, f"problem:={PROBLEM}", f"keystore:={other}", f"run_dir:={tmp_path / 'run'}",
                               *(["subsystem:=S1"] if node == "subsystem" else []), keystore=None)
    assert proc.wait(60) == 2
    assert time.monotonic() - t0 < 30
    assert f"keystore {other} has no key of S1, S2, S3, S4, S5 (it has A, B, coordinator, simulator): it is not a " \
           f"keystore of problem building8; make one with `agrefine keys init DIR --problem FILE`" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_simulator_killed_for_good_mid_run_stalls_the_run_within_twice_the_grace(procs, tmp_path, keystore,
                                                                                  problem, controllers):
    """Issue 18 §7: the deadline counts from when the simulator was last seen, and DDS lists a killed
    participant until its lease (10 s) expires; the deadline is at most τ/rate + 2·grace, so a dead
    plant ends the run within it (here grace 3 s: 6.25 s after the state was due)."""
    env = dict(os.environ, AGREFINE_RUN_DIR=str(tmp_path))
    _loop_with_controllers(procs, tmp_path, keystore, problem, controllers)
    sim = _node(procs, "simulator", f"problem:={PROBLEM}", "rate:=900.0", env=env)
    coord = _node(procs, "coordinator", f"problem:={PROBLEM}", "rate:=900.0", "liveness_grace:=3.0",
                  f"run_dir:={tmp_path}", env=env)
    sim.wait_for_line(r"published state k=1 ", 90, "err")
    sim.signal(signal.SIGKILL)
    killed = time.monotonic()
    assert coord.wait(60) == exit_status.STALLED, coord.stderr[-3000:]
    after = time.monotonic() - killed
    final = _summary(tmp_path).final
    assert final.final == "stalled" and re.match(
        r"no state of step [12] 8\.\d s \(wall\) after it was due to start \(deadline 8 s = τ/rate \+ "
        r"2·liveness_grace: the simulator is still listed in the graph \(until its DDS lease expires\) but sends "
        r"nothing\)", final.reason), final.reason
    assert 6.0 < after < 30.0  # the verdict at 8 s; then the summary and the drain
    print(f"\nFAULT simulator kill -9 at step 1, never restarted (rate 900, grace 3 s): verdict stalled, exit "
          f"{exit_status.STALLED}, the coordinator ended {after:.1f} s after the kill (its verdict 8 s after the input "
          "of step 1, then summary, drain)")
