"""Run identity: every signed document of the closed loop is bound to one run.

A keystore outlives a run, so a signature alone does not say *when* a document was made: a
state or an input recorded in an earlier run's bag is genuinely signed. Every envelope
therefore names its run (:mod:`agrefine.trust.signing`, payload key ``run``), and receivers
accept only their run's documents. The run is agreed at start:

1. **The coordinator** makes a fresh run id (:func:`new_run_id`, 128 random bits) unless its run
   directory records one (:data:`RUN_FILE`, :func:`load_run`): a coordinator restarted in the
   same run directory proves it continues that run by holding its record, and is the only one
   that may *resume* it (accept a first state of a step after 0, :meth:`RunIdentity.first_state`);
   a coordinator of a fresh run accepts a first state of step 0 only. It announces the run,
   signed, latched (``agrefine.run/1`` on :data:`~agrefine.wire.topics.RUN_TOPIC`), naming the
   simulator it answers.
2. **The simulator** makes a fresh *nonce* at start and publishes it, signed, latched
   (``agrefine.plant_hello/1`` on :data:`~agrefine.wire.topics.HELLO_TOPIC`); it adopts a run
   only from an announcement that names its own nonce (:class:`SimulatorRun`), so an
   announcement recorded earlier (an old nonce) is never adopted. From then on it signs its
   states into that run and applies only inputs of that run; once an input is applied it
   never changes runs (a mid-plan plant belongs to its run).
3. **The subsystems** compute their controllers before the loop, perhaps before the
   coordinator started: they sign the controller into the run each verified announcement
   names (again when it changes), so a controller published before the coordinator started
   is bound to the run once the coordinator is there.
4. **Inputs answer one state**: an input document carries the digest of the state document it
   was computed for (:func:`agrefine.wire.plant.state_digest`); the simulator applies it only to
   the state it holds.

Bound of replay: a message of another run is refused by every receiver; within a run, a
verifier restarted during it may accept one earlier message of that run per signer and topic
(:mod:`agrefine.trust.signing`) — a coordinator restarted mid-run then resumes from an earlier
genuine state of this run and the simulator ignores the input (another step or state).
"""
from __future__ import annotations

import json
import re
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from ..errors import ProblemError

__all__ = ["RUN_FILE", "RunError", "RunIdentity", "SimulatorRun", "is_run_id", "load_run", "new_nonce",
           "new_run_id", "save_run"]

#: The coordinator's record of its run in the run directory: ``{"run": id, "problem_hash": …}``.
RUN_FILE = "run.json"
_ID = re.compile(r"[0-9a-f]{32}\Z")


class RunError(ProblemError):
    """A run record that cannot be read, or is of another problem."""


def new_run_id() -> str:
    """A fresh run id: 32 hex digits (128 random bits)."""
    return secrets.token_hex(16)


def new_nonce() -> str:
    """A fresh nonce of a simulator instance: 32 hex digits (128 random bits)."""
    return secrets.token_hex(16)


def is_run_id(value) -> bool:
    """Whether ``value`` is a run id or nonce (32 lower-case hex digits)."""
    return isinstance(value, str) and bool(_ID.match(value))


def load_run(run_dir, problem_hash: str) -> Optional[str]:
    """The run id recorded in ``run_dir/run.json`` for ``problem_hash``, ``None`` without a record;
    :class:`RunError` for an unreadable record or one of another problem (a run directory holds
    one run)."""
    path = Path(run_dir) / RUN_FILE
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise RunError(f"cannot read {path}: {exc}") from None
    try:
        doc = json.loads(text) if len(text) < 4096 else None
    except ValueError:
        doc = None
    if not isinstance(doc, dict) or not is_run_id(doc.get("run")):
        raise RunError(f"{path}: not a run record (expected {{\"run\": 32 hex digits, \"problem_hash\": …}}); "
                       "use a fresh run directory")
    if doc.get("problem_hash") != problem_hash:
        raise RunError(f"{path}: the run of problem {str(doc.get('problem_hash'))[:12]!r}, not of this "
                       f"problem ({problem_hash[:12]}); use a fresh run directory")
    return doc["run"]


def save_run(run_dir, run: str, problem_hash: str) -> Path:
    """Record ``run`` for ``problem_hash`` in ``run_dir/run.json`` (written whole: a temporary, renamed)."""
    path = Path(run_dir) / RUN_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({"run": run, "problem_hash": problem_hash}) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


@dataclass(frozen=True)
class RunIdentity:
    """The coordinator's run: ``run`` (id) and whether it ``resumed`` a recorded one."""

    run: str
    resumed: bool

    @classmethod
    def of(cls, run_dir, problem_hash: str) -> "RunIdentity":
        """The run recorded in ``run_dir`` (resumed), else a fresh one, recorded there."""
        run = load_run(run_dir, problem_hash)
        if run is not None:
            return cls(run, True)
        run = new_run_id()
        save_run(run_dir, run, problem_hash)
        return cls(run, False)

    def first_state(self, k: int) -> Optional[str]:
        """Why the first state of this coordinator, of step ``k``, is refused (``None``: accepted):
        a fresh run starts at step 0; only a resumed run may start later."""
        if k == 0 or self.resumed:
            return None
        return (f"a state of step {k} as the first of run {self.run[:12]}, which starts at step 0 "
                f"(only a coordinator holding the run's record, {RUN_FILE} in its run directory, resumes "
                "a run)")


class SimulatorRun:
    """The simulator's side of the agreement: its ``nonce``, the ``run`` it adopted (``None``
    before), and whether it applied an input in that run (``committed``)."""

    def __init__(self, nonce: Optional[str] = None):
        self.nonce = nonce or new_nonce()
        self.run: Optional[str] = None
        self.committed = False

    def offer(self, run: str, answered: Optional[str]) -> str:
        """What to do with a verified announcement of ``run`` answering nonce ``answered``:
        ``"ignore"`` (not answering this simulator: another one's, or recorded before it
        started), ``"same"`` (the run it is in), ``"adopt"`` (its first run), ``"switch"`` (another
        run before any input was applied: the state is published again in it); raises
        :class:`RunError` for another run once committed."""
        if answered != self.nonce:
            return "ignore"
        if run == self.run:
            return "same"
        if self.run is not None and self.committed:
            raise RunError(f"run {run[:12]} announced while this simulator is mid-plan in run "
                           f"{self.run[:12]} (inputs applied): refused; a new run needs a new simulator")
        decision = "adopt" if self.run is None else "switch"
        self.run = run
        return decision
