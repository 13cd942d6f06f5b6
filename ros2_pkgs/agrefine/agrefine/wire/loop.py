"""Documents of the closed loop: composed region, verdicts, run summary, ``trajectory.csv``,
``applied.csv`` (the input and disturbance applied on each piece of each period).

The two CSV files are appended for as long as a run goes on; their readers take the whole file, its
rows from a time on read from the end (``since``: the window of a long run's plot, in memory
bounded by the window), or its rows in blocks (:func:`iter_trajectory`, in bounded memory).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..composition import SymbolSet
from .schema import (COMPOSED_SCHEMA, FINAL_VERDICT_KEYS, FINAL_VERDICT_OPTIONAL_KEYS,
                     RUN_SUMMARY_SCHEMA, STEP_VERDICT_KEYS, STEP_VERDICT_OPTIONAL_KEYS,
                     VERDICT_SCHEMA, WireError, expect_schema)

#: Bytes read at a time from the end of a CSV file (:func:`read_trajectory` with ``since``).
_TAIL_BLOCK = 1 << 16

__all__ = ["ComposedRegion", "Verdict", "RunSummary", "TrajectoryWriter", "region_document",
           "composed_document", "decode_composed", "step_verdict_document",
           "final_verdict_document", "decode_verdict", "run_summary_document",
           "decode_run_summary", "read_trajectory", "iter_trajectory", "APPLIED_FILE", "AppliedWriter",
           "read_applied"]

#: The simulator's log of what it applied: one row per disturbance piece.
APPLIED_FILE = "applied.csv"


def _box_lists(lo: np.ndarray, hi: np.ndarray) -> List[List[List[float]]]:
    return [[[float(a), float(b)] for a, b in zip(lo[i], hi[i])] for i in range(len(lo))]


def region_document(controller, max_listed: int = 10_000) -> dict:
    """``{count, volume_fraction, boxes, factors}`` of the guaranteed region ``V_1^0 ⋒ … ⋒ V_m^0``.

    ``controller``: a :class:`~agrefine.composition.ComposedController`. The region is the
    Cartesian product of ``factors`` (``[{states, boxes}]``, one per group of subsystems
    sharing states; boxes as ``[[lo, hi] per state]``). ``boxes`` lists the product's boxes
    over all states when there are at most ``max_listed``, else ``None``.
    """
    comps = controller.guaranteed_components(0)
    count = controller.guaranteed_box_count()
    boxes = None
    if count <= max_listed:
        region, _ = controller.guaranteed_region(max_listed)
        boxes = _box_lists(region.lo, region.hi)
    factors = [{"states": [controller.states[i] for i in c.dims], "boxes": _box_lists(c.lo, c.hi)}
               for c in comps]
    return {"count": count, "volume_fraction": controller.guaranteed_volume_fraction(), "boxes": boxes,
            "factors": factors}


def composed_document(problem_hash: str, subsystems: Sequence[str], region: dict) -> dict:
    """The ``agrefine.composed/1`` document: ``region`` is a :func:`region_document`."""
    return {"schema": COMPOSED_SCHEMA, "problem_hash": problem_hash,
            "subsystems": list(subsystems), "guaranteed_region": region}


@dataclass(frozen=True)
class ComposedRegion:
    """A decoded composed document: the region as ``factors`` (SymbolSets over all states)."""

    problem_hash: str
    subsystems: List[str]
    count: int
    volume_fraction: float
    factors: List[SymbolSet]

    @property
    def empty(self) -> bool:
        return not self.factors or any(len(f) == 0 for f in self.factors)


def decode_composed(doc: dict, states: Sequence[str]) -> ComposedRegion:
    """Decode a composed document; ``states``: the problem's state names (factor dims)."""
    expect_schema(doc, COMPOSED_SCHEMA)
    try:
        region = doc["guaranteed_region"]
        factors = []
        for f in region["factors"]:
            boxes = np.asarray(f["boxes"], dtype=float).reshape(-1, len(f["states"]), 2)
            if not np.all(np.isfinite(boxes)):
                raise ValueError("a box bound is not finite")
            dims = np.array([list(states).index(name) for name in f["states"]], dtype=int)
            factors.append(SymbolSet(dims, boxes[:, :, 0], boxes[:, :, 1]))
        return ComposedRegion(problem_hash=str(doc["problem_hash"]),
                              subsystems=list(doc["subsystems"]), count=int(region["count"]),
                              volume_fraction=float(region["volume_fraction"]), factors=factors)
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise WireError(f"malformed composed document: {type(exc).__name__}: {exc}") from None


# --- verdict/1 -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Verdict:
    """A decoded verdict: a step check (``final`` is ``None``) or the final verdict."""

    final: Optional[str]
    step: Optional[int] = None
    t: Optional[float] = None
    in_cell: Optional[bool] = None
    margin: Optional[float] = None
    source: Optional[str] = None
    problem_hash: Optional[str] = None
    reason: Optional[str] = None
    steps_checked: Optional[List[int]] = None
    unverified_steps: Optional[List[int]] = None
    worst_margin: Optional[float] = None
    resumed_from_step: Optional[int] = None
    position: Optional[int] = None
    checked_ranges: Optional[List[List[int]]] = None
    unverified_ranges: Optional[List[List[int]]] = None


def step_verdict_document(check) -> dict:
    """``{"schema", "step", "t", "in_cell", "margin", "final": null[, "source"][, "position"]}`` of a
    :class:`~agrefine.plan_monitor.StepCheck` (``position``: a lasso plan's step)."""
    doc = {"schema": VERDICT_SCHEMA, "step": check.k, "t": check.t, "in_cell": check.in_cell,
           "margin": check.margin, "final": None}
    if check.source is not None:
        doc["source"] = check.source
    if check.position is not None:
        doc["position"] = check.position
    return doc


def final_verdict_document(problem_hash: str, verdict) -> dict:
    """``{"schema", "problem_hash", "final", "reason"[, steps_checked, unverified_steps,
    worst_margin, resumed_from_step, checked_ranges, unverified_ranges]}`` of a
    :class:`~agrefine.plan_monitor.PlanVerdict` (the keys it has)."""
    doc = {"schema": VERDICT_SCHEMA, "problem_hash": problem_hash, "final": verdict.final,
           "reason": verdict.reason}
    for key in FINAL_VERDICT_OPTIONAL_KEYS:
        value = getattr(verdict, key)
        if value is not None:
            doc[key] = value
    return doc


def decode_verdict(doc: dict) -> Verdict:
    """Decode a step or final verdict document; :class:`WireError`."""
    expect_schema(doc, VERDICT_SCHEMA)
    if "final" not in doc:
        raise WireError("verdict without 'final'")
    known = set(STEP_VERDICT_KEYS + STEP_VERDICT_OPTIONAL_KEYS + FINAL_VERDICT_KEYS
                + FINAL_VERDICT_OPTIONAL_KEYS) - {"schema"}
    return Verdict(**{k: v for k, v in doc.items() if k in known})


# --- run_summary/1 -------------------------------------------------------------------------

@dataclass(frozen=True)
class RunSummary:
    """A decoded ``summary.json``: ``steps`` are :class:`Verdict` step checks."""

    problem: dict
    final: Optional[Verdict]
    steps: List[Verdict]
    states: Dict[int, List[float]]
    subsystems: Dict[str, dict]
    guaranteed_region: Optional[dict] = field(default=None)
    progress: Optional[dict] = field(default=None)
    positions: Optional[List[dict]] = field(default=None)


def run_summary_document(problem, final: Optional[dict], steps: Sequence[dict],
                         states: Dict[int, Sequence[float]], subsystems: Dict[str, dict],
                         region: Optional[dict], progress: Optional[dict] = None,
                         positions: Optional[Sequence[dict]] = None) -> dict:
    """The ``agrefine.run_summary/1`` document (``summary.json``) of a coordinator run.

    ``final``: a final verdict document (``None`` while the run goes on); ``steps``: step verdict
    documents in step order (a long run's last ones); ``states``: ``{k: x^k}`` observed live (of those
    steps); ``subsystems``: ``{name: ControllerData.summary()}``; ``region``: a :func:`region_document`
    (only its count and volume fraction are kept); ``progress``: ``{first_step, last_step,
    last_run_step, steps_checked, worst_margin, steps_outside}`` over the whole run; ``positions``:
    ``[{position, steps, violations, worst_margin, worst_step}]`` per plan position, over the whole
    run (:meth:`agrefine.plan_monitor.PlanMonitor.summary`). ``problem``: ``{name, hash, r, tau}``
    (``r``: the plan's last step, ``None`` for a lasso plan, which also has ``prefix`` and ``cycle``,
    its numbers of positions).
    """
    plan = problem.plan
    about = {"name": problem.name, "hash": problem.hash, "r": plan.horizon, "tau": problem.tau}
    if plan.lasso:
        about.update(prefix=len(plan.prefix), cycle=len(plan.cycle))
    return {
        "schema": RUN_SUMMARY_SCHEMA,
        "problem": about,
        "final": final,
        "steps": list(steps),
        "states": {str(k): [float(v) for v in x] for k, x in sorted(states.items())},
        "subsystems": dict(subsystems),
        "guaranteed_region": None if region is None else {
            "count": region["count"], "volume_fraction": region["volume_fraction"]},
        "progress": progress,
        "positions": None if positions is None else list(positions),
    }


def decode_run_summary(doc: dict) -> RunSummary:
    """Decode a ``summary.json`` document; :class:`WireError`."""
    expect_schema(doc, RUN_SUMMARY_SCHEMA)
    try:
        return RunSummary(
            problem=dict(doc["problem"]),
            final=None if doc["final"] is None else decode_verdict(doc["final"]),
            steps=[decode_verdict(s) for s in doc["steps"]],
            states={int(k): list(v) for k, v in doc["states"].items()},
            subsystems=dict(doc["subsystems"]), guaranteed_region=doc["guaranteed_region"],
            progress=None if doc.get("progress") is None else dict(doc["progress"]),
            positions=None if doc.get("positions") is None else [dict(p) for p in doc["positions"]])
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise WireError(f"malformed run summary: {type(exc).__name__}: {exc}") from None


# --- trajectory.csv ------------------------------------------------------------------------

class TrajectoryWriter:
    """``trajectory.csv``: header ``t,<state names>``, then one row ``t, x…`` per sample."""

    def __init__(self, path, states: Sequence[str]):
        self.path = Path(path)
        self.states = list(states)

    def start(self, t0: float, x0) -> None:
        """Create (truncate) the file with its header and the first sample."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "w", encoding="utf-8") as f:
            f.write(",".join(["t", *self.states]) + "\n")
        self.append([(t0, x0)])

    def append(self, rows) -> None:
        """Append samples ``[(t, x (n,))]`` (exact float reprs)."""
        with open(self.path, "a", encoding="utf-8") as f:
            for t, x in rows:
                f.write(",".join([repr(float(t)), *(repr(float(v)) for v in x)]) + "\n")


def _time(line: bytes) -> Optional[float]:
    """The first field of a CSV row as a number, else ``None``."""
    try:
        return float(line.split(b",", 1)[0])
    except ValueError:
        return None


def _rows(path, since: Optional[float]):
    """The data rows (lists of fields) of a CSV file with a header line whose rows start with a time:
    all of them, or (``since``) those from the last row at a time ``<= since`` on (all if none is),
    read from the end of the file in blocks (memory: those rows and a block; the times increase down
    the file); ``None`` if the file cannot be read or is not UTF-8."""
    try:
        if since is None:
            with open(path, encoding="utf-8") as f:
                return [line.strip().split(",") for line in f if line.strip()][1:]
        blocks = []  # complete lines, the last block first
        with open(path, "rb") as f:
            pos, carry = f.seek(0, 2), b""  # carry: the first, partial line of what was read
            while pos > 0:
                step = min(_TAIL_BLOCK, pos)
                pos -= step
                f.seek(pos)
                parts = (f.read(step) + carry).split(b"\n")
                carry, new = (b"", parts[1:]) if pos == 0 else (parts[0], parts[1:])
                new = [line for line in new if line.strip()]
                first = _time(new[0]) if new else None
                if first is not None and first <= since:
                    cut = max(i for i, line in enumerate(new) if (_time(line) or since) <= since)
                    blocks.append(new[cut:])
                    break
                blocks.append(new)  # at the file's start: the header (parts[0]) left out
        return [line.decode("utf-8").strip().split(",") for block in reversed(blocks) for line in block]
    except (OSError, UnicodeDecodeError):
        return None


def _table(rows, width: int) -> Optional[np.ndarray]:
    """``rows`` as a ``(T, width)`` float array, ``None`` if empty or any row is not ``width`` numbers."""
    if rows is None:
        return None
    try:
        data = np.array([[float(v) for v in r] for r in rows], dtype=float)
    except ValueError:
        return None
    if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] != width:
        return None
    return data


def read_trajectory(path, n: int, since: Optional[float] = None):
    """``(times (T,), states (T, n))`` of a ``trajectory.csv``, or ``None`` if unreadable (or a row
    read is malformed). ``since`` (s): only the samples from the last one at ``t <= since`` on, read
    from the end of the file (a long run's window: time and memory of the window, not the file)."""
    data = _table(_rows(path, since), n + 1)
    return None if data is None else (data[:, 0], data[:, 1:])


def iter_trajectory(path, n: int, rows: int = 4096):
    """The samples of a ``trajectory.csv`` in blocks ``(times (≤ rows,), states (≤ rows, n))``, in file
    order, in bounded memory; stops before a malformed row (a missing file: no block)."""
    try:
        f = open(path, encoding="utf-8")
    except OSError:
        return
    with f:
        f.readline()  # the header
        block = []
        for line in f:
            if not line.strip():
                continue
            fields = line.strip().split(",")
            try:
                values = [float(v) for v in fields]
            except ValueError:
                break
            if len(values) != n + 1:
                break
            block.append(values)
            if len(block) == rows:
                data = np.array(block)
                yield data[:, 0], data[:, 1:]
                block = []
        if block:
            data = np.array(block)
            yield data[:, 0], data[:, 1:]


class AppliedWriter:
    """``applied.csv``: header ``t0,t1,<inputs>,<disturbances>``, then one row per piece
    ``[t0, t1)`` (sim s) with the input ``u`` and the disturbance ``w`` held on it."""

    def __init__(self, path, inputs: Sequence[str], disturbances: Sequence[str]):
        self.path = Path(path)
        self.header = ["t0", "t1", *inputs, *disturbances]

    def start(self) -> None:
        """Create (truncate) the file with its header."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(",".join(self.header) + "\n", encoding="utf-8")

    def append(self, rows) -> None:
        """Append pieces ``[(t0, t1, u (p,), w (q,))]`` (exact float reprs)."""
        with open(self.path, "a", encoding="utf-8") as f:
            for t0, t1, u, w in rows:
                values = [t0, t1, *u, *w]
                f.write(",".join(repr(float(v)) for v in values) + "\n")


def read_applied(path, p: int, q: int, since: Optional[float] = None):
    """``(t0 (P,), t1 (P,), u (P, p), w (P, q))`` of an ``applied.csv``, or ``None``; ``since`` (s):
    only the pieces from the last one starting at ``t0 <= since`` on, read from the end of the file."""
    data = _table(_rows(path, since), 2 + p + q)
    if data is None:
        return None
    return data[:, 0], data[:, 1], data[:, 2:2 + p], data[:, 2 + p:]
