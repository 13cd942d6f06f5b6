"""What the coordinator trusts (ROS-free): certification before composing, the signed loop
documents, keystores from the CLI, the exit-status table."""
import copy
import json
import math
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from agrefine import exit_status, wire
from agrefine.assembly import ControllerAssembly, IgnoredController
from agrefine.errors import MessageFormatError
from agrefine.trust.signing import Keystore, Signer, Verifier

ROOT = Path(__file__).resolve().parents[2]


def _forged(doc: dict) -> dict:
    """S3's controller with the right problem hash and every valid input moved to U's lower corner."""
    forged = copy.deepcopy(doc)
    u_lo = [min(v[j] for v in forged["subsystem"]["input_values"])
            for j in range(len(forged["subsystem"]["inputs"]))]
    for step in forged["steps"]:
        for sym in step["symbols"]:
            if sym["input"] is not None:
                sym["input"] = list(u_lo)
    return forged


def test_forged_controller_with_the_right_hash_is_refused_never_composed(building8, solved8):
    docs = {r.name: wire.controller_document(r) for r in solved8["results"]}
    forged = _forged(docs["S3"])
    assert forged["problem"]["hash"] == building8.hash and forged != docs["S3"]
    assembly = ControllerAssembly(building8)
    with pytest.raises(IgnoredController, match=r"controller of S3 does not certify \(\d+ of 18 entries fail; "
                                                r"first: step \d, symbol \d+ .*RS\^AG2 .*\); ignored"):
        assembly.add("S3", forged)
    for name in ["S1", "S2", "S4", "S5"]:
        assert assembly.add(name, docs[name]) is None
    assert assembly.composed is None and assembly.missing == ["S3"]
    assert "S3" not in assembly.controllers
    reason = assembly.timeout_reason(4.0)
    assert reason.startswith("no controller from S3 within 4 s (controller of S3 does not certify")
    assert reason.endswith("; no guaranteed composed controller")
    # The genuine one is still accepted afterwards, and composes.
    assert assembly.add("S3", docs["S3"]) is None
    assert assembly.composed is not None and assembly.region["count"] == 32
    assert assembly.refusals == {}


def test_controller_received_under_another_name_or_too_deep_is_ignored(building8, solved8):
    docs = {r.name: wire.controller_document(r) for r in solved8["results"]}
    assembly = ControllerAssembly(building8)
    with pytest.raises(IgnoredController, match="controller of subsystem S1 received as S3's"):
        assembly.add("S3", docs["S1"])
    deep = "[" * 100_000 + "]" * 100_000  # 200 KB: RecursionError in json.loads
    with pytest.raises(IgnoredController, match="S2: malformed controller document .*nested 100000 deep"):
        assembly.add("S2", deep)
    assert assembly.controllers == {}


def test_state_and_input_documents_refuse_nan_wrong_length_and_bad_steps():
    doc = wire.state_document(1800.0, 1, [20.0, 21.0])
    assert doc == {"schema": wire.STATE_SCHEMA, "t": 1800.0, "k": 1, "x": [20.0, 21.0]}
    assert wire.decode_state(doc, 2) == (1800.0, 1, [20.0, 21.0])
    digest = wire.state_digest(doc)
    assert digest == wire.state_digest(json.loads(json.dumps(doc)))  # of the decoded document too
    assert digest != wire.state_digest(wire.state_document(1800.0, 1, [20.0, 21.000000000000004]))
    assert wire.decode_input(wire.input_document(3, [0.5], digest), 1) == (3, [0.5], digest)
    good = {"schema": wire.INPUT_SCHEMA, "state": digest}
    bad_inputs = [
        ({**good, "k": 0, "u": [math.nan]}, "nan is not a finite number"),
        ({**good, "k": 0, "u": [0.1, 0.2]}, "expected a list of 1 numbers, got 2"),
        ({**good, "k": -1, "u": [0.1]}, "step k = -1"),
        ({**good, "k": 1.5, "u": [0.1]}, "step k = 1.5"),
        ({**good, "k": True, "u": [0.1]}, "step k = True"),
        ({**good, "k": 0, "u": ["1"]}, "1 is not a finite number"),
        ({**good, "k": 0, "u": [0.1], "state": "ab"}, "state: 'ab' is not 64 lower-case hex digits"),
        ({**good, "k": 0, "u": [0.1], "extra": 1}, "not an agrefine.input/2"),
        ({"schema": "agrefine.input/1", "k": 0, "u": [0.1]}, "not an agrefine.input/2"),  # no state named
        ({"schema": wire.STATE_SCHEMA, "k": 0, "u": [0.1]}, "not an agrefine.input/2"),
        ([0, 0.1], "not an agrefine.input/2"),
    ]
    for body, message in bad_inputs:
        with pytest.raises(MessageFormatError, match=message.replace("(", r"\(").replace(".", r"\.")):
            wire.decode_input(body, 1)
    with pytest.raises(MessageFormatError, match="inf is not a finite number"):
        wire.decode_state({"schema": wire.STATE_SCHEMA, "t": math.inf, "k": 0, "x": [1.0, 2.0]}, 2)
    with pytest.raises(MessageFormatError, match="expected a list of 2 numbers, got 1"):
        wire.decode_state({"schema": wire.STATE_SCHEMA, "t": 0.0, "k": 0, "x": [1.0]}, 2)


def test_keys_init_makes_a_keystore_for_the_problem(tmp_path, building8):
    run = lambda *a: subprocess.run([sys.executable, "-m", "agrefine.cli", "keys", "init", *a],  # noqa: E731
                                    cwd=ROOT, capture_output=True, text=True)
    out = run(str(tmp_path / "ks"), "--problem", "config/building8.yaml")
    assert out.returncode == 0, out.stderr
    assert "Ed25519 keys of S1, S2, S3, S4, S5, coordinator, simulator" in out.stdout
    ks = Keystore(tmp_path / "ks")
    assert ks.principals == sorted(["S1", "S2", "S3", "S4", "S5", "coordinator", "simulator"])
    assert stat.S_IMODE((tmp_path / "ks" / "private" / "S3.key").stat().st_mode) == 0o600
    envelope = Signer(ks, "S3", building8.hash, "ab" * 16).sign("/t", {"a": 1})
    assert Verifier(ks, building8.hash).verify(envelope, "/t", "S3", run="ab" * 16).body == {"a": 1}
    again = run(str(tmp_path / "ks"), "--problem", "config/building8.yaml")
    assert again.returncode == 2 and "already a keystore" in again.stderr
    assert run(str(tmp_path / "ks"), "--problem", "config/building8.yaml", "--overwrite").returncode == 0
    assert Keystore(tmp_path / "ks").public_key("S3") != ks.public_key("S3")
    missing = run(str(tmp_path / "ks2"), "--problem", "config/missing.yaml")
    assert missing.returncode == 2 and "Traceback" not in missing.stderr


def test_exit_statuses_are_distinct_per_verdict():
    table = exit_status.VERDICT_STATUS
    assert table == {"satisfied": 0, "violated": 1, "refused": 3, "aborted": 4, "stalled": 5}
    assert exit_status.USER_ERROR == 2 and exit_status.USER_ERROR not in table.values()
    assert all(exit_status.verdict_status(final) == code for final, code in table.items())


def test_display_tools_read_an_envelope_without_trusting_it(tmp_path, building8):
    from agrefine.trust.signing import init_keystore, keystore_principals
    ks = init_keystore(tmp_path / "ks", keystore_principals(["S1"]))
    envelope = json.loads(Signer(ks, "S1", building8.hash).sign("/t", {"schema": wire.VERDICT_SCHEMA}))
    signed = wire.unverified_envelope(envelope)
    assert signed.signer == "S1" and signed.body == {"schema": wire.VERDICT_SCHEMA} and signed.seq > 0
    assert wire.unverified_envelope({"schema": wire.VERDICT_SCHEMA}) is None
    with pytest.raises(MessageFormatError, match="payload of 'S1'"):
        wire.unverified_envelope({**envelope, "payload": "[" * 40})


# --- issue 18 §3: certification as a denial of service -----------------------------------------

def _many_boxes(doc: dict, step: int, count: int) -> dict:
    """``doc`` with ``count`` distinct tiny valid boxes at ``step`` (what a compromised S3 key can sign:
    9000 of them made BoxUnion raise MemoryError and killed the coordinator)."""
    hostile = copy.deepcopy(doc)
    (a0, b0), (a1, b1) = hostile["steps"][step]["cell"]
    u = next(s["input"] for s in hostile["steps"][step]["symbols"] if s["input"] is not None)
    hostile["steps"][step]["symbols"] = [
        {"box": [[a0 + (b0 - a0) * i / count, a0 + (b0 - a0) * (i + 1) / count],
                 [a1 + (b1 - a1) * (i * 7919 % count) / count, a1 + (b1 - a1) * (i * 7919 % count + 1) / count]],
         "level": 4, "input": u} for i in range(count)]
    return hostile


@pytest.mark.parametrize("count, step, why", [
    (9000, 1, "step 1 has 9000 symbols, more than the 256 the problem's refinement can make"),
    (6000, 1, "step 1 has 6000 symbols, more than the 256"),
    (9000, 0, "step 0 has 9000 symbols, more than the 256"),
    (250, 1, "V^1 has 251 distinct faces in a dimension, more than the 33 of the refinement's lattice"),
])
def test_a_huge_genuinely_signed_controller_is_refused_by_the_bounds_in_bounded_time(building8, solved8, count,
                                                                                    step, why):
    import resource
    import time
    docs = {r.name: wire.controller_document(r) for r in solved8["results"]}
    hostile = _many_boxes(docs["S3"], step, count)
    assembly = ControllerAssembly(building8)
    rss, t0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, time.monotonic()
    with pytest.raises(IgnoredController, match=re.escape(f"controller of S3 refused by certification: {why}")):
        assembly.add("S3", hostile)
    assert time.monotonic() - t0 < 5  # was 64 s and 869 MB at 6000 boxes; MemoryError at 9000
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss < 200_000  # KiB
    assert "within 1 s (controller of S3 refused by certification: " in assembly.timeout_reason(1.0)


def test_certification_past_its_deadline_or_failing_inside_is_a_refusal(building8, solved8, monkeypatch):
    import time
    from agrefine import certify as certify_module
    from agrefine.controller import LocalController
    docs = {r.name: wire.controller_document(r) for r in solved8["results"]}
    ctrl = LocalController(docs["S2"])
    late = certify_module.certify_controller(building8, ctrl, deadline=time.monotonic() - 1)
    assert not late.ok and late.refused.startswith("certification did not finish in time (0 entries checked")
    assert certify_module.certify_controller(building8, ctrl, deadline=time.monotonic() + 60).ok

    def boom(*args, **kwargs):
        raise MemoryError("out of memory")
    monkeypatch.setattr(certify_module, "BoxUnion", boom)
    broken = certify_module.certify_controller(building8, ctrl)
    assert broken.refused == "V^(k+1) too large: out of memory" or "MemoryError" in broken.refused
    with pytest.raises(IgnoredController, match="controller of S2 refused by certification"):
        ControllerAssembly(building8).add("S2", docs["S2"])


def test_certify_cli_on_the_hostile_file_is_one_line_exit_1(tmp_path, solved8):
    docs = {r.name: wire.controller_document(r) for r in solved8["results"]}
    for name, doc in docs.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(_many_boxes(doc, 1, 9000) if name == "S3" else doc))
    out = subprocess.run([sys.executable, "-m", "agrefine.cli", "certify", "config/building8.yaml", "--controllers",
                          str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and "Traceback" not in out.stderr and out.stderr == ""
    lines = out.stdout.splitlines()
    assert f"S3: {tmp_path}/S3.json: NOT certified: refused: step 1 has 9000 symbols, more than the 256 the " \
           "problem's refinement can make (split^(d·max_depth))" in lines
    assert sum("S3" in line for line in lines) == 1 and lines[-1] == "1 controller file(s) not certified"


# --- issue 18 §1: the run every signed document is bound to --------------------------------------

def test_a_run_is_fresh_unless_its_directory_records_it(tmp_path, building8):
    from agrefine.trust.run import RUN_FILE, RunError, RunIdentity, is_run_id
    first = RunIdentity.of(tmp_path, building8.hash)
    assert is_run_id(first.run) and not first.resumed and (tmp_path / RUN_FILE).is_file()
    assert first.first_state(0) is None
    assert first.first_state(4).startswith("a state of step 4 as the first of run")  # a fresh run starts at 0
    again = RunIdentity.of(tmp_path, building8.hash)  # a coordinator restarted in the same run directory
    assert again == RunIdentity(first.run, True) and again.first_state(4) is None
    assert RunIdentity.of(tmp_path / "other", building8.hash).run != first.run
    with pytest.raises(RunError, match="the run of problem .*, not of this problem"):
        RunIdentity.of(tmp_path, "ab" * 32)
    (tmp_path / RUN_FILE).write_text("{not json")
    with pytest.raises(RunError, match="not a run record"):
        RunIdentity.of(tmp_path, building8.hash)


def test_the_simulator_adopts_only_a_run_that_answers_its_nonce_and_never_leaves_it_mid_plan():
    from agrefine.trust.run import RunError, SimulatorRun, new_run_id
    sim = SimulatorRun()
    old, run, other = new_run_id(), new_run_id(), new_run_id()
    assert sim.offer(old, "0" * 32) == "ignore" and sim.offer(old, None) == "ignore"  # recorded earlier / nobody
    assert sim.run is None
    assert sim.offer(run, sim.nonce) == "adopt" and sim.run == run
    assert sim.offer(run, sim.nonce) == "same"
    assert sim.offer(other, sim.nonce) == "switch" and sim.run == other  # no input applied yet
    sim.committed = True
    with pytest.raises(RunError, match="mid-plan in run"):
        sim.offer(run, sim.nonce)
    assert sim.run == other and SimulatorRun().nonce != sim.nonce
