"""Keystores, signed envelopes and the verifier's refusals (Ed25519, application level)."""
import base64
import json
import os
import stat

import pytest
from cryptography.hazmat.primitives import serialization
from hypothesis import given, settings, strategies as st

from agrefine.errors import AuthenticationError, DuplicateMessage, KeystoreError, MessageFormatError, ProblemError
from agrefine.trust.signing import (ANY_RUN, COORDINATOR, DOMAIN, SIMULATOR, Keystore, Signer, Verifier,
                                    canonical_json, init_keystore, keystore_principals)
from agrefine.wire.topics import INPUT_TOPIC, VERDICT_TOPIC, controller_topic, resolve, valid_sets_topic

PROBLEM = "3f" * 32
RUN = "5e" * 16  # the run every envelope here is signed into (agrefine.trust.run)
CONTROLLER = resolve(controller_topic("S1"))  # nodes sign the fully qualified names
INPUT = resolve(INPUT_TOPIC)


@pytest.fixture(scope="module")
def keystore(tmp_path_factory):
    return init_keystore(tmp_path_factory.mktemp("keys") / "ks", keystore_principals(["S1", "S2"]))


def forge(keystore, principal, payload: dict, signer=None):
    """An envelope over ``payload`` made with ``principal``'s real key (what a thief could do)."""
    text = canonical_json(payload)
    sig = Keystore(keystore).private_key(principal).sign(DOMAIN + text.encode())
    return canonical_json({"signer": signer or principal, "payload": text,
                           "signature": base64.b64encode(sig).decode()})


def payload(**changes):
    doc = {"v": 2, "signer": "S1", "topic": CONTROLLER, "problem": PROBLEM, "run": RUN, "seq": 1, "body": {}}
    doc.update(changes)
    return doc


# --- keystore --------------------------------------------------------------------------------

def test_keystore_layout_and_modes(keystore):
    names = ["S1", "S2", COORDINATOR, SIMULATOR]
    manifest = json.loads((keystore / "manifest.json").read_text())
    assert manifest["format"] == "agrefine-keystore" and manifest["algorithm"] == "Ed25519"
    assert sorted(manifest["principals"]) == sorted(names) == Keystore(keystore).principals
    assert stat.S_IMODE((keystore / "private").stat().st_mode) == 0o700
    for name in names:
        assert stat.S_IMODE((keystore / "private" / f"{name}.key").stat().st_mode) == 0o600
        pem = (keystore / "public" / f"{name}.pub").read_bytes()
        assert pem.startswith(b"-----BEGIN PUBLIC KEY-----")
        serialization.load_pem_public_key(pem)
    assert not [p for p in keystore.parent.iterdir() if p.name != "ks"]    # no temporaries left


def test_principals_are_identifiers_and_reserved_names_refused():
    assert keystore_principals(["S1"]) == ["S1", COORDINATOR, SIMULATOR]
    for bad in ["../../x", "", "a b", "1x", "x" * 65, "S1/..", None]:
        with pytest.raises(KeystoreError, match="not an identifier"):
            keystore_principals([bad])
    with pytest.raises(KeystoreError, match="reserved"):
        keystore_principals(["S1", "coordinator"])


def test_init_refuses_to_overwrite_unless_told(tmp_path):
    ks = init_keystore(tmp_path / "ks", ["S1", "coordinator"])
    before = (ks / "public" / "S1.pub").read_bytes()
    with pytest.raises(KeystoreError, match="already a keystore; pass overwrite"):
        init_keystore(ks, ["S1", "coordinator"])
    assert (ks / "public" / "S1.pub").read_bytes() == before
    init_keystore(ks, ["S1", "S3"], overwrite=True)
    assert (ks / "public" / "S1.pub").read_bytes() != before
    assert Keystore(ks).principals == ["S1", "S3"]
    assert not (ks / "public" / "coordinator.pub").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ks"]


def test_init_never_writes_into_a_foreign_directory(tmp_path):
    (tmp_path / "home").mkdir()
    (tmp_path / "home" / "notes.txt").write_text("mine")
    for overwrite in (False, True):
        with pytest.raises(KeystoreError, match="not an empty directory nor a keystore"):
            init_keystore(tmp_path / "home", ["S1"], overwrite=overwrite)
    assert [p.name for p in (tmp_path / "home").iterdir()] == ["notes.txt"]
    (tmp_path / "empty").mkdir()
    assert Keystore(init_keystore(tmp_path / "empty", ["S1"])).principals == ["S1"]
    with pytest.raises(KeystoreError, match="distinct"):
        init_keystore(tmp_path / "dup", ["S1", "S1"])
    assert isinstance(KeystoreError("x"), ProblemError)      # a user error: exit 2


def test_missing_or_malformed_keystore(tmp_path):
    with pytest.raises(KeystoreError, match="cannot read keystore manifest .*agrefine keys init"):
        Keystore(tmp_path)
    (tmp_path / "manifest.json").write_text('{"format": "agrefine-keystore", "version": 1}')
    with pytest.raises(KeystoreError, match="malformed manifest"):
        Keystore(tmp_path)
    (tmp_path / "manifest.json").write_text("[" * 10_000)
    with pytest.raises(KeystoreError, match="malformed manifest"):
        Keystore(tmp_path)


def test_readable_private_key_refused(tmp_path):
    ks = init_keystore(tmp_path / "ks", ["S1"])
    key = ks / "private" / "S1.key"
    os.chmod(key, 0o644)
    with pytest.raises(KeystoreError, match="mode 0644 lets others read the private key; chmod 600"):
        Signer(ks, "S1", PROBLEM)
    os.chmod(key, 0o600)
    assert Signer(ks, "S1", PROBLEM, RUN).principal == "S1"
    with pytest.raises(KeystoreError, match="'S2' is not in keystore"):
        Signer(ks, "S2", PROBLEM, RUN)


def test_substituted_public_key_detected_by_the_manifest(tmp_path):
    ks = init_keystore(tmp_path / "ks", ["S1", "S2"])
    (ks / "public" / "S1.pub").write_bytes((ks / "public" / "S2.pub").read_bytes())
    envelope = Signer(ks, "S1", PROBLEM, RUN).sign(CONTROLLER, {})
    with pytest.raises(AuthenticationError, match="does not match the manifest's fingerprint"):
        Verifier(ks, PROBLEM).verify(envelope, CONTROLLER, "S1", run=RUN)


def test_a_host_needs_only_its_own_private_key(tmp_path, keystore):
    host = tmp_path / "host"
    (host / "private").mkdir(parents=True)
    (host / "public").mkdir()
    (host / "manifest.json").write_bytes((keystore / "manifest.json").read_bytes())
    for p in (keystore / "public").iterdir():
        (host / "public" / p.name).write_bytes(p.read_bytes())
    assert Verifier(host, PROBLEM).verify(Signer(keystore, "S1", PROBLEM, RUN).sign(CONTROLLER, 1),
                                          CONTROLLER, "S1", run=RUN).body == 1
    with pytest.raises(KeystoreError, match="cannot read private key"):
        Signer(host, "S1", PROBLEM, RUN)


# --- envelopes -------------------------------------------------------------------------------

def test_round_trip_and_envelope_format(keystore):
    body = {"subsystem": "S1", "cells": [[0.5, 1.5]], "name": "é"}
    envelope = Signer(keystore, "S1", PROBLEM, RUN).sign(CONTROLLER, body)
    doc = json.loads(envelope)
    assert set(doc) == {"signer", "signature", "payload"} and doc["signer"] == "S1"
    assert isinstance(doc["payload"], str) and envelope.isascii()
    assert json.loads(doc["payload"])["topic"] == CONTROLLER
    assert len(base64.b64decode(doc["signature"])) == 64
    signed = Verifier(keystore, PROBLEM).verify(envelope.encode(), CONTROLLER, {"S1", "S2"}, run=RUN)
    assert signed.signer == "S1" and signed.body == body and signed.seq > 0


def test_unknown_signer_refused(keystore, tmp_path):
    other = init_keystore(tmp_path / "other", ["S9"])
    envelope = Signer(other, "S9", PROBLEM, RUN).sign(CONTROLLER, {})
    with pytest.raises(AuthenticationError, match="unknown signer 'S9'"):
        Verifier(keystore, PROBLEM).verify(envelope, CONTROLLER, "S9", run=RUN)


def test_key_of_another_keystore_is_a_bad_signature(keystore, tmp_path):
    other = init_keystore(tmp_path / "other", ["S1"])
    envelope = Signer(other, "S1", PROBLEM, RUN).sign(CONTROLLER, {})
    with pytest.raises(AuthenticationError, match="bad signature of 'S1'"):
        Verifier(keystore, PROBLEM).verify(envelope, CONTROLLER, "S1", run=RUN)


def test_wrong_signer_for_the_topic_refused(keystore):
    """A subsystem (here S3's neighbour S2) may not publish S1's controller nor plant inputs."""
    verifier = Verifier(keystore, PROBLEM)
    with pytest.raises(AuthenticationError, match="signed by 'S2', but only S1 may publish there"):
        verifier.verify(Signer(keystore, "S2", PROBLEM, RUN).sign(CONTROLLER, {}), CONTROLLER, "S1", run=RUN)
    with pytest.raises(AuthenticationError, match="only coordinator may publish"):
        verifier.verify(Signer(keystore, "S1", PROBLEM, RUN).sign(INPUT, [0, 1.0]), INPUT, COORDINATOR, run=RUN)
    good = Signer(keystore, COORDINATOR, PROBLEM, RUN).sign(INPUT, [0, 1.0])
    assert verifier.verify(good, INPUT, COORDINATOR, run=RUN).body == [0, 1.0]


@pytest.mark.parametrize("field", ["payload", "signature"])
def test_tampering_refused(keystore, field):
    doc = json.loads(Signer(keystore, "S1", PROBLEM, RUN).sign(CONTROLLER, {"u": [1.0]}))
    if field == "payload":
        doc["payload"] = doc["payload"].replace("1.0", "9.0")
    else:
        sig = bytearray(base64.b64decode(doc["signature"]))
        sig[0] ^= 1
        doc["signature"] = base64.b64encode(bytes(sig)).decode()
    with pytest.raises(AuthenticationError, match="bad signature of 'S1'"):
        Verifier(keystore, PROBLEM).verify(json.dumps(doc), CONTROLLER, "S1", run=RUN)
    doc["signature"] = "not base64!"
    with pytest.raises(AuthenticationError, match="bad signature"):
        Verifier(keystore, PROBLEM).verify(json.dumps(doc), CONTROLLER, "S1", run=RUN)


def test_replay_refused_per_signer_and_topic(keystore):
    s1, verifier = Signer(keystore, "S1", PROBLEM, RUN), Verifier(keystore, PROBLEM)
    first, second = s1.sign(CONTROLLER, 1), s1.sign(CONTROLLER, 2)
    other_topic = s1.sign(valid_sets_topic("S1"), 3)
    assert verifier.verify(second, CONTROLLER, "S1", run=RUN).body == 2
    with pytest.raises(DuplicateMessage, match="the envelope accepted last, delivered again"):
        verifier.verify(second, CONTROLLER, "S1", run=RUN)    # a latched sample delivered twice: ignored
    with pytest.raises(AuthenticationError, match="replay: seq .* not above the last accepted"):
        verifier.verify(first, CONTROLLER, "S1", run=RUN)
    assert verifier.verify(other_topic, valid_sets_topic("S1"), "S1", run=RUN).body == 3
    restarted = Signer(keystore, "S1", PROBLEM, RUN)            # a restarted node keeps counting up
    assert verifier.verify(restarted.sign(CONTROLLER, 4), CONTROLLER, "S1", run=RUN).body == 4


def test_cross_topic_and_cross_problem_replay_refused(keystore):
    envelope = Signer(keystore, COORDINATOR, PROBLEM, RUN).sign(VERDICT_TOPIC, "ok")
    with pytest.raises(AuthenticationError, match=f"for topic '{VERDICT_TOPIC}', not '{INPUT}'"):
        Verifier(keystore, PROBLEM).verify(envelope, INPUT, COORDINATOR, run=RUN)
    with pytest.raises(AuthenticationError, match=f"for problem '{PROBLEM}', not 'ab'"):
        Verifier(keystore, "ab").verify(envelope, VERDICT_TOPIC, COORDINATOR, run=RUN)


def test_payload_must_name_its_own_signer_and_be_complete(keystore):
    verifier = Verifier(keystore, PROBLEM)
    with pytest.raises(AuthenticationError, match="for signer 'S2', not 'S1'"):
        verifier.verify(forge(keystore, "S1", payload(signer="S2")), CONTROLLER, "S1", run=RUN)
    for bad in (payload(seq=0), payload(seq=True), payload(seq=1.5)):
        with pytest.raises(AuthenticationError, match="not a positive integer"):
            verifier.verify(forge(keystore, "S1", bad), CONTROLLER, "S1", run=RUN)
    extra = dict(payload(), extra=1)
    no_run = {k: v for k, v in payload().items() if k != "run"}
    for bad in (payload(v=1), extra, no_run, [1]):
        with pytest.raises(AuthenticationError, match="not a version 2 signed payload"):
            verifier.verify(forge(keystore, "S1", bad), CONTROLLER, "S1", run=RUN)
    assert verifier.verify(forge(keystore, "S1", payload()), CONTROLLER, "S1", run=RUN).seq == 1


@pytest.mark.parametrize("envelope", [
    "", "[]", "null", '{"signer": "S1"}', '{"signer": "S1", "signature": "", "payload": 1}',
    '{"signer": "S1", "signature": "", "payload": "", "x": ""}', "{" * 100, b"\xff\xfe",
    '{"signer": "S1", "signature": "", "payload": {}}',
])
def test_malformed_envelopes_refused(keystore, envelope):
    with pytest.raises(MessageFormatError, match="message on /agrefine/S1/controller"):
        Verifier(keystore, PROBLEM).verify(envelope, CONTROLLER, "S1", run=RUN)


def test_bounds_apply_to_envelope_and_body(keystore):
    s1 = Signer(keystore, "S1", PROBLEM, RUN)
    verifier = Verifier(keystore, PROBLEM, max_bytes=4096, max_depth=4)
    with pytest.raises(MessageFormatError, match="larger than 4096"):
        verifier.verify(s1.sign(CONTROLLER, "x" * 5000), CONTROLLER, "S1", run=RUN)
    with pytest.raises(MessageFormatError, match="nested 6 deep, more than 5"):
        verifier.verify(s1.sign(CONTROLLER, [[[[[0]]]]]), CONTROLLER, "S1", run=RUN)
    assert verifier.verify(s1.sign(CONTROLLER, [[[[0]]]]), CONTROLLER, "S1", run=RUN).body == [[[[0]]]]
    with pytest.raises(MessageFormatError, match="cannot encode"):
        s1.sign(CONTROLLER, float("nan"))


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.binary(max_size=200), st.text(max_size=200),
                 st.fixed_dictionaries({"signer": st.sampled_from(["S1", "S2", "x"]),
                                        "signature": st.text(max_size=90),
                                        "payload": st.text(max_size=90)}).map(json.dumps)))
def test_fuzz_verify_raises_only_project_errors(keystore, data):
    with pytest.raises(MessageFormatError):
        Verifier(keystore, PROBLEM).verify(data, CONTROLLER, "S1", run=RUN)


# --- runs (issue 18 §1), the verdict cache (§2), a keystore of another problem (§3) ------------

def test_a_message_of_another_run_is_refused_even_to_a_fresh_verifier(keystore):
    """The keystore outlives a run: a state signed in an earlier run (captured from its bag) is
    genuinely signed, and refused by every verifier of another run — also by a fresh one, which
    accepts any first seq *of its run* only."""
    earlier = Signer(keystore, SIMULATOR, PROBLEM, "0a" * 16).sign(CONTROLLER, {"k": 4})
    with pytest.raises(AuthenticationError, match=r"signed by 'simulator' for run '0a0a0a0a0a0a0a0a', not this "
                                                  r"run '5e5e5e5e5e5e5e5e': a message of another run"):
        Verifier(keystore, PROBLEM).verify(earlier, CONTROLLER, SIMULATOR, run=RUN)
    assert Verifier(keystore, PROBLEM).verify(earlier, CONTROLLER, SIMULATOR, run=ANY_RUN).run == "0a" * 16
    unbound = Signer(keystore, SIMULATOR, PROBLEM).sign(CONTROLLER, 1)  # before a run is known: run ""
    with pytest.raises(AuthenticationError, match="for run '\\(none\\)'"):
        Verifier(keystore, PROBLEM).verify(unbound, CONTROLLER, SIMULATOR, run=RUN)
    with pytest.raises(TypeError):  # the run must be named: no default that accepts every run
        Verifier(keystore, PROBLEM).verify(earlier, CONTROLLER, SIMULATOR)


def test_an_envelope_seen_before_is_answered_without_its_signature_checked_again(keystore, monkeypatch):
    verifier = Verifier(keystore, PROBLEM)
    doc = json.loads(Signer(keystore, "S1", PROBLEM, RUN).sign(CONTROLLER, {"u": [1.0]}))
    doc["signature"] = base64.b64encode(bytes(64)).decode()
    bad = json.dumps(doc)
    old = Signer(keystore, "S1", PROBLEM, "0a" * 16).sign(CONTROLLER, 1)
    refusals = []
    for envelope in (bad, old):
        with pytest.raises(AuthenticationError) as first:
            verifier.verify(envelope, CONTROLLER, "S1", run=RUN)
        refusals.append(str(first.value))
    monkeypatch.setattr(verifier.keystore, "public_key", lambda name: pytest.fail("checked again"))
    for envelope, why in zip((bad, old), refusals):
        for _ in range(3):
            with pytest.raises(AuthenticationError) as again:
                verifier.verify(envelope, CONTROLLER, "S1", run=RUN)
            assert str(again.value) == why
    assert len(verifier._seen) == 2


def test_the_verdict_cache_is_bounded(keystore):
    from agrefine.trust.signing import SEEN_CACHE
    verifier = Verifier(keystore, PROBLEM)
    for i in range(SEEN_CACHE + 10):
        with pytest.raises(MessageFormatError):
            verifier.verify(f"not json {i}", CONTROLLER, "S1", run=RUN)
    assert len(verifier._seen) == SEEN_CACHE


def test_a_keystore_without_the_problems_principals_is_refused_at_once(tmp_path, keystore):
    Keystore(keystore).require(keystore_principals(["S1", "S2"]))
    other = init_keystore(tmp_path / "other", keystore_principals(["A", "B"]))
    with pytest.raises(KeystoreError, match=r"has no key of S1, S2 \(it has A, B, coordinator, simulator\): it is "
                                            r"not a keystore of problem p; make one with `agrefine keys init"):
        Keystore(other).require(keystore_principals(["S1", "S2"]), "problem p")
    broken = init_keystore(tmp_path / "broken", keystore_principals(["S1"]))
    (broken / "public" / "S1.pub").write_text("garbage")
    with pytest.raises(KeystoreError, match="not a PEM public key"):
        Keystore(broken).require(keystore_principals(["S1"]))
