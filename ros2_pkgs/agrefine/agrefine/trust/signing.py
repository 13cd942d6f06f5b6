"""Application-level authentication of the documents nodes exchange (Ed25519).

A *keystore* is a directory with one Ed25519 key pair per *principal* (each subsystem of
the problem, ``coordinator`` and ``simulator``)::

    DIR/manifest.json          {"format": "agrefine-keystore", "version": 1,
                                "algorithm": "Ed25519",
                                "principals": {name: {"sha256": <hex of the raw public key>}}}
    DIR/public/<name>.pub      PEM SubjectPublicKeyInfo, mode 0644: what every receiver needs
    DIR/private/<name>.key     PEM PKCS#8 without passphrase, mode 0600 (dir 0700): only the
                               host that runs <name> needs it

A node refuses at start a keystore that lacks a principal of its problem
(:meth:`Keystore.require`): a keystore made for another problem fails there, not at a timeout.

A signed message is the JSON *envelope* ``{"signer", "signature", "payload"}``. ``payload``
is a string, the canonical JSON (sorted keys, no spaces, ASCII) of::

    {"v": 2, "signer": name, "topic": topic, "problem": problem hash, "run": run id,
     "seq": n, "body": doc}

and ``signature`` is base64 of the Ed25519 signature of ``b"agrefine-signed-v2\\n"`` followed
by the UTF-8 bytes of that string: the exact bytes sent are the bytes signed, so no
re-serialisation can change their meaning. ``run`` is the identity of one run of the loop
(:mod:`agrefine.trust.run`: announced by the coordinator, acknowledged by the simulator,
signed into every document of the run; ``""`` before a node knows its run). A :class:`Verifier`
checks, in this order: the envelope's shape, that the signer is in the keystore and allowed on
the topic (the caller names who may publish there), the signature, and only then parses the
payload and checks its signer, topic, problem hash and run (no cross-topic, cross-problem or
cross-run replay) and that its ``seq`` is above the last accepted from that signer on that topic
(no replay within the run).

``seq`` is ``max(previous + 1, time.time_ns())`` in the signer, so a restarted signer
continues above its earlier numbers. The bound of a restarted verifier: it accepts any first
``seq`` *of its run* — a message of the current run (same signer, topic, problem) can be
replayed once to a verifier restarted during that run, never one of another run, and never
twice (after the first, seq must grow). The loop narrows it further (:mod:`agrefine.trust.run`:
a fresh run starts at step 0; an input answers one state). An envelope seen before is
answered from a bounded cache (:data:`SEEN_CACHE` entries) without checking its signature again:
the one accepted is a :class:`~agrefine.errors.DuplicateMessage` (ignored), one refused is
refused again; so a flood of replayed messages costs a hash each.

Not provided: confidentiality (payloads are readable by anyone on the network), key
distribution and revocation (copy ``public/`` and ``manifest.json`` to every host and
``private/<name>.key`` only to the host of ``name``; re-run ``init_keystore`` with
``overwrite=True`` to replace every key).
"""
from __future__ import annotations

import base64
import binascii
import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any, Dict, Iterable, List, NamedTuple, Optional, Union

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from ..errors import AuthenticationError, DuplicateMessage, KeystoreError, MessageFormatError
from ..io.bounded import JSON_MAX_BYTES, JSON_MAX_DEPTH, JSON_MAX_ITEMS, loads_json

__all__ = [
    "ANY_RUN", "COORDINATOR", "DOMAIN", "ENVELOPE_KEYS", "PAYLOAD_KEYS", "PAYLOAD_VERSION", "SEEN_CACHE",
    "SIMULATOR", "Keystore", "Signed", "Signer", "Verifier", "canonical_json", "init_keystore",
    "keystore_principals",
]

COORDINATOR = "coordinator"
"""Principal of the coordinator node."""
SIMULATOR = "simulator"
"""Principal of the simulator (plant) node."""

FORMAT = "agrefine-keystore"
VERSION = 1
"""Version of the keystore manifest."""
PAYLOAD_VERSION = 2
"""``v`` of a signed payload (2: with ``run``)."""
DOMAIN = b"agrefine-signed-v2\n"
"""Prefix of every signed byte string: a signature made here means nothing elsewhere (nor in v1)."""
MANIFEST = "manifest.json"
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}\Z")
ENVELOPE_KEYS = {"signer", "signature", "payload"}
PAYLOAD_KEYS = {"v", "signer", "topic", "problem", "run", "seq", "body"}
ANY_RUN = None
"""``run`` of :meth:`Verifier.verify` that accepts every run (run announcements, tools reading a bag)."""
SEEN_CACHE = 4096
"""Envelopes whose verdict a :class:`Verifier` remembers (by a 128-bit BLAKE2b digest of the text)."""
_MAX_RUN = 64


def _check_name(name: Any) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise KeystoreError(f"principal {name!r} is not an identifier (letters, digits, _; "
                            "at most 64)")
    return name


def keystore_principals(subsystems: Iterable[str]) -> List[str]:
    """The principals of a problem: its subsystem names, then ``coordinator``, ``simulator``."""
    names = [_check_name(s) for s in subsystems]
    for reserved in (COORDINATOR, SIMULATOR):
        if reserved in names:
            raise KeystoreError(f"subsystem name {reserved!r} is reserved for the {reserved} node")
    return names + [COORDINATOR, SIMULATOR]


def canonical_json(doc: Any) -> str:
    """The one JSON text of ``doc``: sorted keys, no spaces, ASCII; NaN/Infinity refused."""
    try:
        return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                          allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise MessageFormatError(f"cannot encode the document as JSON: {exc}") from None


def _fingerprint(key: Ed25519PublicKey) -> str:
    raw = key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return hashlib.sha256(raw).hexdigest()


def _write_new(path: Path, data: bytes, mode: int) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, mode)                    # whatever the umask


def init_keystore(directory, principals: Iterable[str], overwrite: bool = False) -> Path:
    """Create a keystore in ``directory`` with a fresh key pair per principal; returns its path.

    ``directory`` must not exist, be empty, or (with ``overwrite=True``) be a keystore, all
    of whose keys are then replaced. The keystore is written into a temporary sibling and
    renamed into place, so a failure leaves no half-written keystore.
    """
    names = [_check_name(p) for p in principals]
    if len(set(names)) != len(names) or not names:
        raise KeystoreError(f"principals must be distinct and at least one, got {names}")
    target = Path(directory)
    existing = target.exists() and (not target.is_dir() or any(target.iterdir()))
    if existing:
        if not (target / MANIFEST).is_file():
            raise KeystoreError(f"{target} exists and is not an empty directory nor a keystore; "
                                "refusing to write there")
        if not overwrite:
            raise KeystoreError(f"{target} is already a keystore; pass overwrite to replace "
                                "every key in it")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        os.chmod(tmp, 0o755)
        (tmp / "public").mkdir(mode=0o755)
        (tmp / "private").mkdir(mode=0o700)
        entries = {}
        for name in names:
            key = Ed25519PrivateKey.generate()
            _write_new(tmp / "private" / f"{name}.key", key.private_bytes(
                serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                serialization.NoEncryption()), 0o600)
            public = key.public_key()
            _write_new(tmp / "public" / f"{name}.pub", public.public_bytes(
                serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo), 0o644)
            entries[name] = {"sha256": _fingerprint(public)}
        manifest = {"format": FORMAT, "version": VERSION, "algorithm": "Ed25519",
                    "principals": entries}
        _write_new(tmp / MANIFEST, (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode(),
                   0o644)
        if existing:
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
            os.rename(target, old / "keystore")
            os.rename(tmp, target)
            shutil.rmtree(old)
        else:
            if target.exists():
                target.rmdir()
            os.rename(tmp, target)
    except OSError as exc:
        raise KeystoreError(f"cannot write keystore {target}: {exc.strerror or exc}") from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return target


class Keystore:
    """A keystore directory, read: its principals and their keys (loaded on demand).

    ``Keystore(directory)``; raises :class:`KeystoreError` if the manifest is missing or
    malformed.
    """

    def __init__(self, directory):
        self.directory = Path(directory)
        path = self.directory / MANIFEST
        try:
            text = path.read_bytes()
        except OSError as exc:
            raise KeystoreError(f"cannot read keystore manifest {path}: {exc.strerror}; "
                                "make one with `agrefine keys init`") from None
        try:
            doc = loads_json(text, max_bytes=2**20, max_depth=4, what=str(path))
            if doc.get("format") != FORMAT or doc.get("version") != VERSION:
                raise MessageFormatError(f"{path}: not an {FORMAT} version {VERSION} manifest")
            entries = doc["principals"]
            self._fingerprints = {_check_name(n): str(e["sha256"]) for n, e in entries.items()}
        except (MessageFormatError, AttributeError, KeyError, TypeError) as exc:
            raise KeystoreError(f"{path}: malformed manifest ({exc})") from None
        self._public: Dict[str, Ed25519PublicKey] = {}

    def __contains__(self, name: object) -> bool:
        """Whether ``name`` is a principal of the manifest."""
        return name in self._fingerprints

    @property
    def principals(self) -> List[str]:
        """Names of the principals in the manifest, sorted."""
        return sorted(self._fingerprints)

    def require(self, principals: Iterable[str], what: str = "the problem") -> None:
        """Refuse (:class:`KeystoreError`) a keystore without every one of ``principals`` (the
        problem's, :func:`keystore_principals`) or whose public key of one of them is unreadable:
        a keystore made for another problem is refused at start."""
        missing = [p for p in principals if p not in self._fingerprints]
        if missing:
            raise KeystoreError(f"keystore {self.directory} has no key of {', '.join(missing)} "
                                f"(it has {', '.join(self.principals)}): it is not a keystore of {what}; "
                                "make one with `agrefine keys init DIR --problem FILE`")
        for name in principals:
            self.public_key(name)

    def _known(self, name: str) -> None:
        if name not in self._fingerprints:
            raise KeystoreError(f"principal {name!r} is not in keystore {self.directory} "
                                f"(has: {', '.join(self.principals)})")

    def _matches(self, name: str, key: Ed25519PublicKey, path: Path) -> None:
        if _fingerprint(key) != self._fingerprints[name]:
            raise KeystoreError(f"{path}: key does not match the manifest's fingerprint of {name!r}")

    def public_key(self, name: str) -> Ed25519PublicKey:
        """The public key of principal ``name``, checked against the manifest's fingerprint."""
        if name not in self._public:
            self._known(name)
            path = self.directory / "public" / f"{name}.pub"
            try:
                key = serialization.load_pem_public_key(path.read_bytes())
            except OSError as exc:
                raise KeystoreError(f"cannot read public key {path}: {exc.strerror}") from None
            except ValueError:
                raise KeystoreError(f"{path}: not a PEM public key") from None
            if not isinstance(key, Ed25519PublicKey):
                raise KeystoreError(f"{path}: not an Ed25519 public key")
            self._matches(name, key, path)
            self._public[name] = key
        return self._public[name]

    def private_key(self, name: str) -> Ed25519PrivateKey:
        """The private key of ``name``; refused if group or others may read or write it."""
        self._known(name)
        path = self.directory / "private" / f"{name}.key"
        try:
            mode = path.stat().st_mode
            pem = path.read_bytes()
        except OSError as exc:
            raise KeystoreError(f"cannot read private key {path}: {exc.strerror}") from None
        if os.name == "posix" and mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise KeystoreError(f"{path}: mode {stat.S_IMODE(mode):04o} lets others read the "
                                "private key; chmod 600 it")
        try:
            key = serialization.load_pem_private_key(pem, password=None)
        except (ValueError, TypeError):
            raise KeystoreError(f"{path}: not an unencrypted PEM private key") from None
        if not isinstance(key, Ed25519PrivateKey):
            raise KeystoreError(f"{path}: not an Ed25519 private key")
        self._matches(name, key.public_key(), path)
        return key


class Signer:
    """Signs documents as one principal for one problem, into one run.

    ``Signer(keystore, principal, problem_hash, run="")``; :meth:`sign` returns the envelope
    text to publish; ``run`` (the run id, :mod:`agrefine.trust.run`) may be set once known.
    """

    def __init__(self, keystore, principal: str, problem_hash: str, run: str = ""):
        self.keystore = keystore if isinstance(keystore, Keystore) else Keystore(keystore)
        self.principal = _check_name(principal)
        self.problem_hash = str(problem_hash)
        self.run = str(run)
        self._key = self.keystore.private_key(principal)
        self._seq = 0

    def sign(self, topic: str, body: Any, run: Optional[str] = None) -> str:
        """The envelope (JSON text) of ``body`` (a JSON-serialisable document) for ``topic``, in
        ``run`` (default :attr:`run`)."""
        self._seq = max(self._seq + 1, time.time_ns())
        payload = canonical_json({"v": PAYLOAD_VERSION, "signer": self.principal, "topic": str(topic),
                                  "problem": self.problem_hash, "run": self.run if run is None else str(run),
                                  "seq": self._seq, "body": body})
        signature = self._key.sign(DOMAIN + payload.encode("ascii"))
        return canonical_json({"signer": self.principal, "payload": payload,
                               "signature": base64.b64encode(signature).decode("ascii")})


class Signed(NamedTuple):
    """A verified message: who signed it, its sequence number, its body and its run."""

    signer: str
    seq: int
    body: Any
    run: str = ""


class Verifier:
    """Checks envelopes for one problem against a keystore's public keys.

    ``Verifier(keystore, problem_hash, max_bytes=…, max_depth=…, max_items=…)``: the bounds
    apply to the envelope and to the body (:func:`~agrefine.io.bounded.loads_json`). It keeps
    the last accepted ``seq`` per (signer, topic), and the verdicts of the last
    :data:`SEEN_CACHE` envelopes.
    """

    def __init__(self, keystore, problem_hash: str, max_bytes: int = JSON_MAX_BYTES,
                 max_depth: int = JSON_MAX_DEPTH, max_items: int = JSON_MAX_ITEMS):
        self.keystore = keystore if isinstance(keystore, Keystore) else Keystore(keystore)
        self.problem_hash = str(problem_hash)
        self.max_bytes, self.max_depth, self.max_items = max_bytes, max_depth, max_items
        self._last: Dict[tuple, int] = {}
        self._seen: "OrderedDict[tuple, Any]" = OrderedDict()  # key -> (signer, seq) accepted | the refusal

    def verify(self, envelope, topic: str, allowed: Union[str, Iterable[str]], *, run: Optional[str],
               max_bytes: Optional[int] = None) -> Signed:
        """The :class:`Signed` content of ``envelope`` (text or bytes) received on ``topic``.

        ``allowed`` is the principal (or principals) that may publish on ``topic``; ``run`` the
        run the payload must be signed into (:data:`ANY_RUN`: any); ``max_bytes`` a tighter size
        bound for this topic. Raises :class:`~agrefine.errors.MessageFormatError` for a malformed
        envelope, :class:`~agrefine.errors.AuthenticationError` (a subclass) for a refused one
        (the message names the signer and topic) and :class:`~agrefine.errors.DuplicateMessage`
        (a subclass of that) for the envelope accepted last delivered again.
        """
        where = f"message on {topic}"
        limit = self.max_bytes if max_bytes is None else min(max_bytes, self.max_bytes)
        if isinstance(envelope, str) and len(envelope) > limit:  # before hashing it
            raise AuthenticationError(f"{where}: larger than {limit} bytes")
        raw = envelope.encode("utf-8", "surrogatepass") if isinstance(envelope, str) else bytes(envelope)
        key = (hashlib.blake2b(raw, digest_size=16).digest(), topic, run)
        if key in self._seen:
            self._seen.move_to_end(key)
            seen = self._seen[key]
            if isinstance(seen, MessageFormatError):
                raise type(seen)(str(seen))
            signer, seq = seen
            last = self._last.get((signer, topic), 0)
            if seq == last:
                raise DuplicateMessage(f"{where}: the envelope accepted last, delivered again")
            raise AuthenticationError(f"{where}: replay: seq {seq} of {signer!r} is not above "
                                      f"the last accepted, {last}")
        try:
            signed = self._verify(raw, topic, allowed, run, where, limit)
        except MessageFormatError as exc:  # the same text on this topic, for this run, is refused for good
            self._remember(key, exc)
            raise
        self._remember(key, (signed.signer, signed.seq))
        return signed

    def _remember(self, key: tuple, seen) -> None:
        self._seen[key] = seen
        if len(self._seen) > SEEN_CACHE:
            self._seen.popitem(last=False)

    def _verify(self, raw: bytes, topic: str, allowed, run: Optional[str], where: str, limit: int) -> Signed:
        allowed = {allowed} if isinstance(allowed, str) else set(allowed)
        env = loads_json(raw, limit, 1, 4, what=where)
        if not isinstance(env, dict) or set(env) != ENVELOPE_KEYS \
                or not all(isinstance(env[k], str) for k in ENVELOPE_KEYS):
            raise AuthenticationError(f"{where}: not a signed envelope (expected the string "
                                      "fields signer, signature, payload)")
        signer = env["signer"]
        if signer not in self.keystore:
            raise AuthenticationError(f"{where}: unknown signer {signer[:64]!r}")
        if signer not in allowed:
            raise AuthenticationError(f"{where}: signed by {signer!r}, but only "
                                      f"{', '.join(sorted(allowed))} may publish there")
        try:
            signature = base64.b64decode(env["signature"], validate=True)
        except (binascii.Error, ValueError):
            signature = b""
        try:
            key = self.keystore.public_key(signer)
            key.verify(signature, DOMAIN + env["payload"].encode("utf-8"))
        except (InvalidSignature, UnicodeEncodeError):
            raise AuthenticationError(f"{where}: bad signature of {signer!r}") from None
        except KeystoreError as exc:
            raise AuthenticationError(f"{where}: cannot check {signer!r}: {exc}") from None
        return self._accept(env, signer, topic, run, where, limit)

    def _accept(self, env: dict, signer: str, topic: str, run: Optional[str], where: str, limit: int) -> Signed:
        payload = loads_json(env["payload"], limit, self.max_depth + 1, self.max_items,
                             what=f"{where}, payload of {signer!r}")
        if not isinstance(payload, dict) or set(payload) != PAYLOAD_KEYS \
                or payload["v"] != PAYLOAD_VERSION:
            raise AuthenticationError(f"{where}: payload of {signer!r} is not a version "
                                      f"{PAYLOAD_VERSION} signed payload")
        for key_, expected in (("signer", signer), ("topic", topic), ("problem", self.problem_hash)):
            if payload[key_] != expected:
                raise AuthenticationError(f"{where}: signed by {signer!r} for {key_} "
                                          f"{str(payload[key_])[:64]!r}, not {expected!r}")
        got = payload["run"]
        if not isinstance(got, str) or len(got) > _MAX_RUN:
            raise AuthenticationError(f"{where}: run of {signer!r} is not a string of at most {_MAX_RUN} characters")
        if run is not ANY_RUN and got != run:
            raise AuthenticationError(f"{where}: signed by {signer!r} for run {got[:16] or '(none)'!r}, "
                                      f"not this run {str(run)[:16]!r}: a message of another run")
        seq = payload["seq"]
        if not isinstance(seq, int) or isinstance(seq, bool) or seq < 1:
            raise AuthenticationError(f"{where}: seq {seq!r} of {signer!r} is not a positive integer")
        last = self._last.get((signer, topic), 0)
        if seq <= last:
            raise AuthenticationError(f"{where}: replay: seq {seq} of {signer!r} is not above "
                                      f"the last accepted, {last}")
        self._last[(signer, topic)] = seq
        return Signed(signer, seq, payload["body"], got)
