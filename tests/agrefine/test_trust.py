"""What the coordinator trusts (ROS-free): certification before composing, the signed loop
documents, keystores from the CLI, the exit-status table."""
import copy
import json
import math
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
    assert wire.decode_input(wire.input_document(3, [0.5]), 1) == (3, [0.5])
    bad_inputs = [
        ({"schema": wire.INPUT_SCHEMA, "k": 0, "u": [math.nan]}, "nan is not a finite number"),
        ({"schema": wire.INPUT_SCHEMA, "k": 0, "u": [0.1, 0.2]}, "expected a list of 1 numbers, got 2"),
        ({"schema": wire.INPUT_SCHEMA, "k": -1, "u": [0.1]}, "step k = -1"),
        ({"schema": wire.INPUT_SCHEMA, "k": 1.5, "u": [0.1]}, "step k = 1.5"),
        ({"schema": wire.INPUT_SCHEMA, "k": True, "u": [0.1]}, "step k = True"),
        ({"schema": wire.INPUT_SCHEMA, "k": 0, "u": ["1"]}, "1 is not a finite number"),
        ({"schema": wire.INPUT_SCHEMA, "k": 0, "u": [0.1], "extra": 1}, "not an agrefine.input/1"),
        ({"schema": wire.STATE_SCHEMA, "k": 0, "u": [0.1]}, "not an agrefine.input/1"),
        ([0, 0.1], "not an agrefine.input/1"),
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
    envelope = Signer(ks, "S3", building8.hash).sign("/t", {"a": 1})
    assert Verifier(ks, building8.hash).verify(envelope, "/t", "S3").body == {"a": 1}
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
