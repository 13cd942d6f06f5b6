"""Issue 18 §1: replay across runs, with messages recorded in an earlier run's bag.

The keystore outlives a run: everything an earlier run's recorder wrote is genuinely signed.
Replayed into a later run (same keystore, no key needed), the final state of the earlier run
made a fresh coordinator "resume at step 4" and end ``satisfied`` without actuating anything,
and its state of step 0 got an input computed for the old ``x⁰`` that the real simulator
applied (``violated``). Every envelope now names its run (:mod:`agrefine.trust.run`): each row
below replays the earlier run's messages and shows them refused (and reported on
``diagnostics``). The earlier run is one ``agrefine launch`` of ``building8.launch.yaml`` with
the session keystore; the attacks use ``forger.py`` (replaying the bag's envelopes verbatim,
and standing in for the subsystem nodes of the new run where a test needs controllers).
"""
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from agrefine import exit_status, wire
from agrefine.problem import load_problem
from agrefine.solve import solve_problem
from agrefine.trust.run import load_run
from agrefine.trust.signing import ANY_RUN, COORDINATOR, SIMULATOR, Verifier, init_keystore, keystore_principals
from agrefine_ros.recorder_node import read_bag
from agrefine_ros.rosenv import ros_environment

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
PROBLEM = REPO / "config" / "building8.yaml"
LAUNCH = REPO / "config" / "building8.launch.yaml"
SUBSYSTEMS = ["S1", "S2", "S3", "S4", "S5"]
R = 4


@pytest.fixture(scope="module")
def problem():
    return load_problem(PROBLEM)


@pytest.fixture(scope="module")
def controllers(problem):
    return {r.name: wire.controller_document(r) for r in solve_problem(problem)["results"]}


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    """The keystore that outlives the runs of this module (every node and forger is given it)."""
    return init_keystore(tmp_path_factory.mktemp("keys") / "ks", keystore_principals(SUBSYSTEMS))


#: The tests of the earlier run's bag on one worker: the run is made once, not once per worker.
EARLIER_GROUP = pytest.mark.xdist_group("replay_earlier")


@pytest.fixture(scope="module")
def earlier(tmp_path_factory, problem, keys):
    """An earlier run (seed 0, satisfied) with ``keys``: its run id, its x⁰ and the envelopes its
    bag holds, ``{topic: [envelope text, ...]}`` (fully qualified topics)."""
    run_dir = tmp_path_factory.mktemp("earlier")
    out = subprocess.run([sys.executable, "-m", "agrefine_ros.launcher", str(LAUNCH), f"problem:={PROBLEM}",
                          "rate:=3600.0", "plot:=false", f"keystore:={keys}", "--run-dir", str(run_dir)],
                         env=ros_environment(), capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout[-3000:]
    bag = read_bag(run_dir / "bag")
    envelopes = {topic: [m.data for _, m in msgs] for topic, msgs in bag.items()
                 if msgs and isinstance(getattr(msgs[0][1], "data", None), str)}
    run = load_run(run_dir, problem.hash)
    states = [wire.decode_state(Verifier(keys, problem.hash).verify(
        e, wire.resolve(wire.SIGNED_STATE_TOPIC), SIMULATOR, run=run).body, 8) for e in
        dict.fromkeys(envelopes[wire.resolve(wire.SIGNED_STATE_TOPIC)])]  # a state sent again: once
    assert [k for _, k, _ in states] == list(range(R + 1))
    return {"run": run, "envelopes": envelopes, "x0": states[0][2], "run_dir": run_dir}


@pytest.fixture
def env(keys):
    """The environment of this module's processes: its keystore (and ``AGREFINE_PROBLEM`` for the forger)."""
    return dict(os.environ, AGREFINE_KEYSTORE=str(keys), AGREFINE_PROBLEM=str(PROBLEM))


def _replayed(earlier, topic, index):
    """The earlier run's ``index``-th envelope on ``topic``, verbatim."""
    return earlier["envelopes"][wire.resolve(topic)][index]


def _string(topic, data, wait=False):
    return {"topic": topic, "type": "String", "data": data, "wait": wait}


def _live(principal, topic, body, wait=False):
    return {"topic": topic, "type": "String", "sign": principal, "body": body, "wait": wait}


def _forge(procs, env, tmp_path, messages, name):
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(messages))
    return procs.python(str(HERE / "forger.py"), str(path), "--ros-args", "-r", f"__node:={name}", env=env)


def _node(procs, env, name, *params):
    """``agrefine node NAME -p P ...``; a coordinator draws no plot (these tests read verdicts)."""
    args = [sys.executable, "-m", "agrefine_ros.cli", name, "--ros-args"]
    for p in params + (("plot:=false",) if name == "coordinator" else ()):
        args += ["-p", p]
    return procs.spawn(args, env=env)


def _summary(run_dir):
    return wire.decode_run_summary(json.loads((run_dir / wire.SUMMARY_FILE).read_text()))


def _statuses(bag_dir, name):
    arrays = read_bag(bag_dir).get(wire.resolve(wire.DIAGNOSTICS_TOPIC), [])
    return [(st.level, st.message, {kv.key: kv.value for kv in st.values})
            for _, arr in arrays for st in arr.status if st.name == name]


def _recorder(procs, env, run_dir):
    rec = procs.python("-m", "agrefine_ros.recorder_node", "--ros-args", "-p", f"run_dir:={run_dir}",
                       "-p", "flush_period:=0.5", env=env)
    rec.wait_for_line(r"recording into ", 30, "err")
    return rec


ANOTHER_RUN = r"signed by 'simulator' for run '{}', not this run '[0-9a-f]{{16}}': a message of another run"


@EARLIER_GROUP
def test_a_replayed_final_state_of_an_earlier_run_is_refused_never_satisfied(procs, env, tmp_path, problem,
                                                                           controllers, earlier):
    """Before: ``resuming at step 4 … from the latched state``, ``satisfied``, exit 0, nothing actuated."""
    rec = _recorder(procs, env, tmp_path / "rec")
    state = wire.SIGNED_STATE_TOPIC
    _forge(procs, env, tmp_path, [_live(n, wire.controller_topic(n), controllers[n]) for n in SUBSYSTEMS]
           + [_string(state, _replayed(earlier, state, R))], "replayer")
    coord = _node(procs, env, "coordinator", f"problem:={PROBLEM}", "timeout:=60.0", "liveness_grace:=3.0",
                  f"run_dir:={tmp_path}")
    assert coord.wait(90) == exit_status.STALLED, coord.stderr[-3000:]
    err = coord.stderr
    assert re.search(r"state on /plant/state/signed refused: message on /plant/state/signed: "
                     + ANOTHER_RUN.format(earlier["run"][:16]), err), err[-3000:]
    assert "resuming" not in err and "step 4:" not in err and "input u=" not in err
    final = _summary(tmp_path).final
    assert final.final == "stalled" and final.steps_checked is None
    rec.signal(signal.SIGTERM)
    assert rec.wait(30) == 0
    statuses = _statuses(tmp_path / "rec" / "bag", wire.COORDINATOR_STATUS)
    # Reported on diagnostics: the refusal under "errors" of every status from the first that has it on (the
    # recorder may have matched the topic before the replayed state came), and the run's end ERROR.
    reported = ["a message of another run" in values.get("errors", "") for _, _, values in statuses]
    assert True in reported and all(reported[reported.index(True):]), statuses
    assert statuses[-1][0] == 2 and statuses[-1][1].startswith("stalled: no state of step 0")


@EARLIER_GROUP
def test_a_replayed_step_0_gets_no_input_and_the_real_run_is_satisfied(procs, env, tmp_path, problem, controllers,
                                                                     earlier):
    """Before: the coordinator answered the earlier run's x⁰ and the real simulator applied that input
    (``violated``). Now the replayed state, input and run announcement are all refused; the
    simulator (another x⁰) gets only inputs that answer its own states."""
    state, inputs = wire.SIGNED_STATE_TOPIC, wire.SIGNED_INPUT_TOPIC
    env = dict(env, AGREFINE_RUN_DIR=str(tmp_path))
    _forge(procs, env, tmp_path, [_string(state, _replayed(earlier, state, 0)),
                                  _string(inputs, _replayed(earlier, inputs, 0)),
                                  _string(wire.RUN_TOPIC, _replayed(earlier, wire.RUN_TOPIC, -1))], "replayer")
    # Another x⁰ than the earlier run's (seed 0): drawn from the guaranteed region with seed 3.
    sim = _node(procs, env, "simulator", f"problem:={PROBLEM}", "seed:=3", "rate:=3600.0")
    sim.wait_for_line(r"nonce [0-9a-f]{8}: waiting for a run that answers it", 30, "err")
    _forge(procs, env, tmp_path, [_live(n, wire.controller_topic(n), controllers[n]) for n in SUBSYSTEMS],
           "subsystems")
    coord = _node(procs, env, "coordinator", f"problem:={PROBLEM}", "rate:=3600.0", f"run_dir:={tmp_path}")
    assert coord.wait(90) == 0, coord.stderr[-3000:]
    final = _summary(tmp_path).final
    assert final.final == "satisfied" and final.steps_checked == list(range(R + 1))
    assert re.search(r"state on /plant/state/signed refused: .*" + ANOTHER_RUN.format(earlier["run"][:16]),
                     coord.stderr)
    sim.wait_for_line(r"published state k=4 \(last plan step\)", 30, "err")
    err = sim.stderr
    assert re.search(rf"input refused: message on /plant/input/signed: signed by 'coordinator' for run "
                     rf"'{earlier['run'][:16]}', not this run", err), err[-3000:]
    assert re.findall(r"input of step (\d+) applied", err) == [str(k) for k in range(R)]
    run = load_run(tmp_path, problem.hash)
    assert f"adopted run {run[:12]} (new)" in err and f"adopted run {earlier['run'][:12]}" not in err
    x0 = wire.read_trajectory(tmp_path / wire.TRAJECTORY_FILE, 8)[1][0].tolist()
    assert x0 != earlier["x0"] and _summary(tmp_path).states[0] == x0  # its own x⁰ was the one checked
    sim.signal(signal.SIGTERM)
    assert sim.wait(20) == 0


def test_a_coordinator_without_the_runs_record_does_not_resume_a_latched_state(procs, env, tmp_path):
    """A restarted coordinator resumes a run only from its record (``run.json`` of its run directory):
    one started elsewhere makes a new run, refuses the latched state of the old one, and the
    simulator, mid-plan, refuses the new run. (The same run directory: ``test_system.py``'s
    restarted coordinator resumes and ends satisfied.)"""
    env = dict(env, AGREFINE_RUN_DIR=str(tmp_path / "a"))
    subs = [_node(procs, env, "subsystem", f"problem:={PROBLEM}", f"subsystem:={n}") for n in SUBSYSTEMS]
    sim = _node(procs, env, "simulator", f"problem:={PROBLEM}", "scenario:=corners", "seed:=5", "rate:=1800.0")
    first = _node(procs, env, "coordinator", f"problem:={PROBLEM}", "rate:=1800.0")
    first.wait_for_line(r"step 1: x in σ\^1", 90, "err")
    first.signal(signal.SIGKILL)
    assert first.wait(20) == -signal.SIGKILL
    second = _node(procs, env, "coordinator", f"problem:={PROBLEM}", "rate:=1800.0", "liveness_grace:=3.0",
                   f"run_dir:={tmp_path / 'b'}")
    assert second.wait(90) == exit_status.STALLED, second.stderr[-3000:]
    err = second.stderr
    assert "new run" in err and "resuming" not in err
    assert re.search(r"state on /plant/state/signed refused: .*a message of another run", err), err[-3000:]
    sim.wait_for_line(r"run announcement refused: run [0-9a-f]{12} announced while this simulator is mid-plan in "
                      r"run [0-9a-f]{12} \(inputs applied\)", 30, "err")
    assert _summary(tmp_path / "b").final.final == "stalled"
    for p in subs + [sim]:
        p.signal(signal.SIGTERM)
    assert [p.wait(30) for p in subs + [sim]] == [0] * (len(subs) + 1)


@EARLIER_GROUP
def test_the_bag_of_a_run_verifies_in_that_run_only(problem, keys, earlier):
    """What a tool can check afterwards: every signed envelope of the bag names the run of the run
    directory's record (the simulator's first hello: none yet)."""
    signers = {wire.resolve(wire.SIGNED_STATE_TOPIC): SIMULATOR, wire.resolve(wire.HELLO_TOPIC): SIMULATOR,
               wire.resolve(wire.SIGNED_INPUT_TOPIC): COORDINATOR, wire.resolve(wire.VERDICT_TOPIC): COORDINATOR,
               wire.resolve(wire.COMPOSED_TOPIC): COORDINATOR, wire.resolve(wire.RUN_TOPIC): COORDINATOR,
               **{wire.resolve(wire.controller_topic(n)): n for n in SUBSYSTEMS}}
    runs = set()
    for topic, signer in signers.items():
        for envelope in earlier["envelopes"][topic]:
            runs.add(Verifier(keys, problem.hash).verify(envelope, topic, signer, run=ANY_RUN).run)
    assert earlier["run"] in runs and runs <= {earlier["run"], ""}
    assert len(earlier["envelopes"][wire.resolve(wire.RUN_TOPIC)]) >= 1


def test_a_controller_computed_before_the_coordinator_started_serves_its_run(procs, env, tmp_path, problem):
    """The subsystems refine before the loop, perhaps before any coordinator: a controller waits for
    a run and is signed into the run the coordinator then announces."""
    env = dict(env, AGREFINE_RUN_DIR=str(tmp_path))
    subs = [_node(procs, env, "subsystem", f"problem:={PROBLEM}", f"subsystem:={n}") for n in SUBSYSTEMS]
    for sub, name in zip(subs, SUBSYSTEMS):
        sub.wait_for_line(rf"{name}: solved .*the controller waits for a run", 90, "err")
    sim = _node(procs, env, "simulator", f"problem:={PROBLEM}", "rate:=3600.0")
    coord = _node(procs, env, "coordinator", f"problem:={PROBLEM}", "rate:=3600.0")
    assert coord.wait(90) == 0, coord.stderr[-3000:]
    run = load_run(tmp_path, problem.hash)
    for sub, name in zip(subs, SUBSYSTEMS):
        sub.wait_for_line(rf"{name}: controller published, signed into run {run[:12]}", 10, "err")
    assert _summary(tmp_path).final.final == "satisfied"
    for p in subs + [sim]:
        p.signal(signal.SIGTERM)
    assert [p.wait(30) for p in subs + [sim]] == [0] * (len(subs) + 1)
