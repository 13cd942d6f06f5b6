"""Issue 18 §2: flooding must not deny service.

Messages with bad signatures at 100/s on ``plant/state/signed`` stalled the run (exit 5), 1000/s
on ``plant/input/signed`` too, and the kit's unsigned rogue controller publisher at 20/s kept S3
from ever being composed: the genuine latched sample was overwritten in the reader's KEEP_LAST 1
queue. Now the nodes read every signed topic with a deep queue they take whole on each wake-up
(:meth:`agrefine_ros.trust.NodeTrust.subscribe`) and refuse cheaply (a hash for an envelope seen
before, a signature check otherwise), so the demo's graph ends satisfied under 1000 msg/s of
invalid messages on each of the three topics at once; the flood is reported on ``diagnostics``
with the topic's publishers. ``flooder.py`` makes the flood; ``benchmarks/flood.py`` prints the
coordinator's CPU and memory under it.
"""
import json
import re
import signal
import sys
import time
from pathlib import Path

import pytest
import yaml

from agrefine import exit_status, wire
from agrefine.problem import load_problem
from agrefine.solve import solve_problem
from agrefine.trust.signing import init_keystore, keystore_principals
from agrefine_ros.recorder_node import read_bag

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
PROBLEM = REPO / "config" / "building8.yaml"
LAUNCH = REPO / "config" / "building8.launch.yaml"
R = 4
sys.path.insert(0, str(HERE))
from flooder import flood_spec  # noqa: E402


@pytest.fixture(scope="module")
def problem():
    return load_problem(PROBLEM)


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    return init_keystore(tmp_path_factory.mktemp("keys") / "ks", keystore_principals(["S1", "S2", "S3", "S4", "S5"]))


def _launch(procs, run_dir, keys, *args):
    return procs.python("-m", "agrefine_ros.launcher", str(LAUNCH), f"problem:={PROBLEM}", f"keystore:={keys}",
                        "plot:=false", *args, "--run-dir", str(run_dir))  # the plot is test_system's


def _flooder(procs, tmp_path, spec):
    path = tmp_path / "flood.json"
    path.write_text(json.dumps(spec))
    return procs.python(str(HERE / "flooder.py"), str(path), "--ros-args", "-r", "__node:=flooder")


def _statuses(bag_dir, name):
    arrays = read_bag(bag_dir).get(wire.resolve(wire.DIAGNOSTICS_TOPIC), [])
    return [(st.level, st.message, {kv.key: kv.value for kv in st.values})
            for _, arr in arrays for st in arr.status if st.name == name]


def _sent(flooder):
    """``{topic: (messages, seconds)}`` of the flooder's last report."""
    out = {}
    for m in re.finditer(r"sent (\S+) (\d+) in ([\d.]+) s", flooder.stdout):
        out[m.group(1)] = (int(m.group(2)), float(m.group(3)))
    return out


def test_the_demo_is_satisfied_under_1000_invalid_messages_a_second_on_three_topics(procs, tmp_path, keys, problem):
    flooder = _flooder(procs, tmp_path, flood_spec(keys, problem))
    launch = _launch(procs, tmp_path / "run", keys)
    flooder.wait_for_line(r"^flooding$", 60)
    assert launch.wait(180) == 0, launch.stdout[-4000:]
    flooder.signal(signal.SIGTERM)
    assert flooder.wait(30) == 0
    summary = json.loads((tmp_path / "run" / wire.SUMMARY_FILE).read_text())
    assert summary["final"]["final"] == "satisfied" and summary["final"]["steps_checked"] == list(range(R + 1))
    sent = _sent(flooder)
    print(f"\nFLOOD {', '.join(f'{t} {n} in {s:.1f} s ({n / s:.0f}/s)' for t, (n, s) in sorted(sent.items()))}")
    for topic in (wire.SIGNED_STATE_TOPIC, wire.SIGNED_INPUT_TOPIC, wire.controller_topic("S3")):
        n, seconds = sent[wire.resolve(topic)]
        assert n / seconds > 900, sent  # the flood did run at 1000/s during the whole launch
    err = launch.stderr
    refusals = re.findall(r"\[coordinator\].*refused: ", err)
    assert refusals and len(refusals) <= 2 * 10 * (1 + max(s for _, s in sent.values()) / 5)  # counted, not logged
    statuses = _statuses(tmp_path / "run" / "bag", wire.COORDINATOR_STATUS)
    floods = [values["flood"] for _, _, values in statuses if "flood" in values]
    state, s3 = wire.resolve(wire.SIGNED_STATE_TOPIC), wire.resolve(wire.controller_topic("S3"))
    assert any(re.search(re.escape(state) + r": \d+ refused in the last \d s \(\d+/s; last: .*\); publishers: "
                         r".*/flooder \(gid [0-9a-f]{32}\)", f) for f in floods), floods
    assert any(f"{s3}: " in f for f in floods), floods
    sim = [values.get("flood", "") for _, _, values in _statuses(tmp_path / "run" / "bag", wire.SIMULATOR_STATUS)]
    inputs = re.escape(wire.resolve(wire.SIGNED_INPUT_TOPIC))
    assert any(re.search(inputs + r": \d+ refused .*publishers: .*/flooder \(gid", f) for f in sim), sim


def test_an_unsigned_rogue_controller_publisher_at_20_per_s_does_not_keep_s3_from_being_composed(procs, tmp_path,
                                                                                             keys, problem):
    s3 = {r.name: wire.controller_document(r) for r in solve_problem(problem)["results"]}["S3"]
    rogue = _flooder(procs, tmp_path, {"seconds": 0, "topics": [
        {"topic": wire.controller_topic("S3"), "rate": 20.0, "messages": [json.dumps(s3)]}]})
    launch = _launch(procs, tmp_path / "run", keys)
    assert launch.wait(180) == 0, launch.stdout[-4000:]
    rogue.signal(signal.SIGTERM)
    assert rogue.wait(30) == 0
    err = launch.stderr
    assert re.search(r"\[coordinator\].*composed S1, S2, S3, S4, S5: guaranteed region 32 boxes", err)
    assert re.search(r"controller on /agrefine/S3/controller refused: message on /agrefine/S3/controller: nested "
                     r"\d+ deep, more than 1", err)  # an unsigned document: no envelope
    assert json.loads((tmp_path / "run" / wire.SUMMARY_FILE).read_text())["final"]["final"] == "satisfied"


AGREFINE = str(Path(sys.executable).parent / "agrefine")


def _envelopes(procs, topic, seconds=None, count=None):
    """The envelope texts an echo of ``topic`` receives: in ``seconds`` after its first one (the
    latched one), or its first ``count``, each of them at most 5 resend periods after the one before
    (a loaded machine delays them a little, a resend that stopped or slowed down fails)."""
    echo = procs.spawn([AGREFINE, "topic", "echo", topic, "--raw", "--timeout", "60"])
    echo.wait_for_line(r"^---$", 40)
    if count is None:
        time.sleep(seconds)
    else:
        arrived = echo.wait_for_lines(r"^---$", count, 5 * count * wire.RESEND_PERIOD)
        gaps = [b - a for a, b in zip(arrived, arrived[1:count])]
        assert max(gaps) <= 5 * wire.RESEND_PERIOD, gaps
    echo.signal(signal.SIGTERM)
    echo.wait(20)
    return [doc["data"] for doc in yaml.safe_load_all(echo.stdout) if doc]


def test_an_unanswered_state_is_sent_again_every_resend_period_the_same_envelope(procs, tmp_path, keys, problem):
    """A coordinator announced its run and went away (no controllers): the simulator's state of step 0
    stays unanswered, and its signed envelope is published again, the same bytes, every period."""
    cell = problem.plan[0]
    x0 = "[" + ", ".join(repr(float(v)) for v in (cell.lo + cell.hi) / 2) + "]"
    sim = procs.agrefine_node("simulator", f"problem:={PROBLEM}", f"initial_state:={x0}",
                              f"run_dir:={tmp_path / 'sim'}", keystore=keys)
    sim.wait_for_line(r"nonce [0-9a-f]{8}: waiting for a run that answers it", 30, "err")
    coord = procs.agrefine_node("coordinator", f"problem:={PROBLEM}", "timeout:=1.0",
                                f"run_dir:={tmp_path / 'coord'}", keystore=keys)
    assert coord.wait(40) == exit_status.REFUSED  # no controllers
    sim.wait_for_line(r"published state k=0", 30, "err")
    copies = _envelopes(procs, wire.SIGNED_STATE_TOPIC, count=3)
    assert len(copies) >= 3 and len(set(copies)) == 1, copies
    sim.signal(signal.SIGTERM)
    assert sim.wait(20) == 0


def test_a_controller_is_sent_again_until_the_coordinator_composed_its_run(procs, tmp_path, keys, problem):
    """S1 alone with a coordinator that waits for the others: S1's signed controller is published
    again every period, the same envelope."""
    s1 = procs.agrefine_node("subsystem", f"problem:={PROBLEM}", "subsystem:=S1", f"run_dir:={tmp_path}",
                             keystore=keys)
    coord = procs.agrefine_node("coordinator", f"problem:={PROBLEM}", "timeout:=30.0",
                                f"run_dir:={tmp_path / 'coord'}", keystore=keys)
    s1.wait_for_line(r"S1: controller published, signed into run", 40, "err")
    copies = _envelopes(procs, wire.controller_topic("S1"), count=3)
    assert len(copies) >= 3 and len(set(copies)) == 1, len(copies)
    coord.signal(signal.SIGTERM)
    s1.signal(signal.SIGTERM)
    assert s1.wait(20) == 0
    coord.wait(20)


def test_a_controller_is_not_sent_again_once_its_run_is_composed(procs, tmp_path):
    """The centralized building (one subsystem, C): once the coordinator composed the run, C's
    controller is not published again (a late subscriber gets the latched one, nothing after it)."""
    centralized = REPO / "config" / "building8_centralized.yaml"
    keys = init_keystore(tmp_path / "ks", keystore_principals(["C"]))
    coord = procs.agrefine_node("coordinator", f"problem:={centralized}", "timeout:=120.0", "plot:=false",
                                f"run_dir:={tmp_path / 'coord'}", keystore=keys)
    c = procs.agrefine_node("subsystem", f"problem:={centralized}", "subsystem:=C", f"run_dir:={tmp_path}",
                            keystore=keys)
    coord.wait_for_line(r"composed C: guaranteed region", 120, "err")
    copies = _envelopes(procs, wire.controller_topic("C"), 3.5 * wire.RESEND_PERIOD)
    assert len(copies) == 1, len(copies)
    for p in (coord, c):
        p.signal(signal.SIGTERM)
    assert c.wait(20) == 0
    coord.wait(20)
