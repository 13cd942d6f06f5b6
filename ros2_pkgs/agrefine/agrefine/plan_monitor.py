"""Plan monitor: checks ``x^k ∈ σ^k`` along the plan and gives the final verdict.

Used by the in-process closed loop (:func:`agrefine.closed_loop.closed_loop`, a batch of
runs) and by the coordinator node (one run, possibly restarted mid-plan, of a lasso plan possibly
without end). At every plan step ``k`` the sampled state is checked against the cell ``σ^k``; its
margin is the smallest distance to the cell's boundary (negative outside). The final verdict is
``satisfied`` iff every checked step was in its cell; steps nobody observed are listed as
unverified. A monitor started mid-plan (a restarted coordinator) can record the earlier
steps from a sampled trajectory (the simulator's ``trajectory.csv``). :meth:`PlanMonitor.step`
is what the coordinator does with each state: check it, then ask the composed controller
for the input, or end the run (``aborted`` by a state older than one checked, ``violated``
outside the guarantee, the final verdict at the run's last step: ``r`` of a finite plan, or the
``last_step`` given; a lasso run without one ends when it is stopped, :meth:`PlanMonitor.stopped`).

Memory is bounded for runs of any length: the monitor keeps the checks and states of the last
``keep`` steps (at least the plan's positions, so every step of a finite plan), and over the whole
run the steps checked (as ranges), the worst margin and the violations, and per plan position the
steps, violations, worst margin and the step it was seen at.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from . import wire
from .errors import OutsideGuarantee
from .plan import Plan

__all__ = ["cell_margin", "StepCheck", "PlanVerdict", "StepOutcome", "PositionRecord", "StepRanges",
           "PlanMonitor", "RECENT_STEPS"]

#: Steps whose checks and states a monitor keeps by default (the last ones, and at least the plan's
#: positions): what a run summary lists step by step.
RECENT_STEPS = 100
#: Steps outside their cell named one by one in a verdict's reason (at least the plan's positions).
_NAMED_BAD = 20


def cell_margin(x, cell) -> np.ndarray:
    """``(N,)`` signed distance of points ``(N, n)`` to the boundary of ``cell`` (≥ 0 inside)."""
    x = np.atleast_2d(x)
    return np.min(np.minimum(x - cell.lo, cell.hi - x), axis=1)


@dataclass(frozen=True)
class StepCheck:
    """The check of plan step ``k`` at time ``t`` (s) for ``N`` runs: ``margins (N,)``.

    ``source`` names where the state came from when it was not observed live
    (e.g. ``"trajectory.csv"``), else ``None``; ``position``: the plan position of ``k`` for a lasso
    plan, else ``None``.
    """

    k: int
    t: float
    margins: np.ndarray
    source: Optional[str] = None
    position: Optional[int] = None

    @property
    def margin(self) -> float:
        """The worst (smallest) margin of the runs."""
        return float(self.margins.min())

    @property
    def inside(self) -> np.ndarray:
        """``(N,)`` whether each run's ``x^k`` is in ``σ^k``."""
        return self.margins >= 0

    @property
    def in_cell(self) -> bool:
        """Whether every run's ``x^k`` is in ``σ^k``."""
        return self.margin >= 0

    @property
    def violations(self) -> int:
        """Number of runs outside ``σ^k``."""
        return int((self.margins < 0).sum())


@dataclass(frozen=True)
class PlanVerdict:
    """``final``: satisfied | violated | refused | aborted | stalled | interrupted, with its ``reason``.

    A verdict at the end of the run also gives the steps checked, the unverified ones (a finite plan:
    ``steps_checked``, ``unverified_steps``, lists of steps; a lasso plan: ``checked_ranges``,
    ``unverified_ranges``, lists of inclusive ranges ``[first, last]``), the worst margin, and the
    step a restarted monitor resumed from (``None`` if it did not resume).
    """

    final: str
    reason: str
    steps_checked: Optional[List[int]] = None
    unverified_steps: Optional[List[int]] = None
    worst_margin: Optional[float] = None
    resumed_from_step: Optional[int] = None
    checked_ranges: Optional[List[List[int]]] = None
    unverified_ranges: Optional[List[List[int]]] = None

    @property
    def satisfied(self) -> bool:
        return self.final == "satisfied"


@dataclass(frozen=True)
class StepOutcome:
    """What a state of one step leads to (:meth:`PlanMonitor.step`): its ``check`` (``None``
    for a duplicate or an aborting state), the ``input`` ``(p,)`` to apply, or the run's
    ``verdict``; ``resumed``: the first state seen, of a step after 0."""

    check: Optional[StepCheck] = None
    input: Optional[np.ndarray] = None
    verdict: Optional[PlanVerdict] = None
    resumed: bool = False


@dataclass
class PositionRecord:
    """The steps checked at one plan position: how many, the runs outside their cell (summed over
    those steps), the worst margin and the step of it."""

    steps: int = 0
    violations: int = 0
    worst_margin: float = np.inf
    worst_step: Optional[int] = None

    def add(self, check: StepCheck) -> None:
        self.steps += 1
        self.violations += check.violations
        if check.margin < self.worst_margin:
            self.worst_margin, self.worst_step = check.margin, check.k

    def document(self, position: int) -> dict:
        """``{position, steps, violations, worst_margin, worst_step}``."""
        return {"position": position, "steps": self.steps, "violations": self.violations,
                "worst_margin": float(self.worst_margin), "worst_step": self.worst_step}


class StepRanges:
    """A set of plan steps as sorted disjoint inclusive ranges ``[first, last]`` (a run's steps are
    contiguous but for the steps nobody observed: a few ranges, whatever the run's length)."""

    def __init__(self):
        self.ranges: List[List[int]] = []
        self.count = 0

    def __contains__(self, k: int) -> bool:
        i = self._index(k)
        return i >= 0 and self.ranges[i][1] >= k

    def _index(self, k: int) -> int:
        """The index of the last range starting at or before ``k`` (-1 if none)."""
        lo, hi = 0, len(self.ranges)
        while lo < hi:
            mid = (lo + hi) // 2
            if self.ranges[mid][0] <= k:
                lo = mid + 1
            else:
                hi = mid
        return lo - 1

    def add(self, k: int) -> None:
        if k in self:
            return
        self.count += 1
        r, i = self.ranges, self._index(k)
        joins_left = i >= 0 and r[i][1] == k - 1
        joins_right = i + 1 < len(r) and r[i + 1][0] == k + 1
        if joins_left and joins_right:
            r[i][1] = r[i + 1][1]
            del r[i + 1]
        elif joins_left:
            r[i][1] = k
        elif joins_right:
            r[i + 1][0] = k
        else:
            r.insert(i + 1, [k, k])

    def missing(self, last: int) -> List[List[int]]:
        """The ranges of ``0 … last`` not in the set."""
        out, start = [], 0
        for a, b in self.ranges:
            if a > last:
                break
            if a > start:
                out.append([start, a - 1])
            start = max(start, b + 1)
        if start <= last:
            out.append([start, last])
        return out

    @staticmethod
    def listed(ranges: List[List[int]]) -> List[int]:
        """Every step of ``ranges``."""
        return [k for a, b in ranges for k in range(a, b + 1)]


class PlanMonitor:
    """Checks the states of a plan (:class:`~agrefine.plan.Plan`) sampled every ``tau`` s.

    last_step: the plan step whose check ends the run with the final verdict (default: ``r`` of a
    finite plan; a lasso plan has none: its run ends when it is stopped, or at ``last_step``).
    keep: how many steps (the last ones; at least ``len(plan)``) keep their check and state, for the
    run summary and :meth:`violations_per_step`; ``None``: every step (a batch of closed loops over
    a bounded number of steps). Everything else is aggregated over the whole run.
    """

    def __init__(self, plan: Plan, tau: float, last_step: Optional[int] = None, keep: Optional[int] = RECENT_STEPS):
        self.plan = plan
        self.tau = float(tau)
        if last_step is not None and (last_step < 0 or (not plan.lasso and last_step > plan.horizon)):
            raise ValueError(f"last step {last_step} is not a step of the plan (0 … {plan.horizon})")
        self.r = plan.horizon if last_step is None else int(last_step)
        self.keep = None if keep is None else max(int(keep), len(plan))
        #: ``{k: StepCheck}`` of the steps kept (every step checked, for a finite plan).
        self.checks: Dict[int, StepCheck] = {}
        #: ``{k: x^k (N, n)}`` of the kept steps observed live.
        self.states: Dict[int, np.ndarray] = {}
        #: ``{position: PositionRecord}`` over every step checked.
        self.positions: Dict[int, PositionRecord] = {}
        self.checked = StepRanges()  # every step checked
        self.worst = np.inf          # the worst margin of every step checked
        self.outside = 0             # steps checked with a run outside its cell
        self.bad: List[int] = []     # the first of them
        self._kept: List[int] = []   # heap of the kept steps
        self._docs: Dict[int, tuple] = {}  # k -> (step verdict document, state list) of kept steps, made once
        self.first_step: Optional[int] = None
        self.last_step: Optional[int] = None

    # -- recording --------------------------------------------------------------------------------

    def is_new(self, k: int) -> bool:
        """Whether step ``k`` is neither checked yet nor older than the last one checked."""
        return k not in self.checked and (self.last_step is None or k >= self.last_step)

    def _check(self, k: int, t: float, x: np.ndarray, source: Optional[str]) -> StepCheck:
        position = self.plan.position(k)
        return StepCheck(k, t, cell_margin(x, self.plan[position]), source,
                         position if self.plan.lasso else None)

    def _record(self, chk: StepCheck, x: Optional[np.ndarray]) -> None:
        """Aggregate ``chk``; keep it (and its live state ``x``) if it is among the last ``keep``."""
        k = chk.k
        self.checked.add(k)
        self.positions.setdefault(self.plan.position(k), PositionRecord()).add(chk)
        self.worst = min(self.worst, chk.margin)
        if not chk.in_cell:
            self.outside += 1
            if len(self.bad) < max(_NAMED_BAD, len(self.plan)):
                self.bad.append(k)
        if self.keep is not None and len(self._kept) >= self.keep:
            if k < self._kept[0]:
                return  # older than every kept step
            old = heapq.heappushpop(self._kept, k)
            self.checks.pop(old, None)
            self.states.pop(old, None)
            self._docs.pop(old, None)
        else:
            heapq.heappush(self._kept, k)
        self.checks[k] = chk
        if x is not None:
            self.states[k] = x.copy()

    def check(self, k: int, x, t: Optional[float] = None) -> StepCheck:
        """Check the live state(s) ``x (n,)`` or ``(N, n)`` of step ``k`` (at ``t``, default ``kτ``)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        chk = self._check(k, k * self.tau if t is None else float(t), x, None)
        if self.first_step is None:
            self.first_step = k
        self.last_step = k
        self._record(chk, x)
        return chk

    def step(self, k: int, x, t: float, controller, trajectory_csv) -> StepOutcome:
        """Handle the state ``x (n,)`` of step ``k`` at ``t``: check it, then the input of
        ``controller`` (a composed controller, ``input(x, k)``) or the verdict; at the run's last
        step a resumed monitor first records the earlier steps from ``trajectory_csv``."""
        last = self.last_step
        if last is not None and k < last:
            return StepOutcome(verdict=PlanVerdict("aborted", f"simulator restarted at step {k}: its "
                                                   f"state of step {k} came after that of step {last}"))
        if not self.is_new(k):
            return StepOutcome()  # already handled (duplicate delivery)
        resumed = self.first_step is None and k > 0
        check = self.check(k, x, t)
        if k == self.r:
            if self.first_step:
                self.record_earlier_from(trajectory_csv)
            return StepOutcome(check, verdict=self.final_verdict(), resumed=resumed)
        try:
            u = controller.input(np.asarray(x, dtype=float), k)
        except OutsideGuarantee as exc:
            return StepOutcome(check, verdict=PlanVerdict("violated", f"step {k}: {exc}"), resumed=resumed)
        return StepOutcome(check, input=u, resumed=resumed)

    def record_earlier(self, times: np.ndarray, xs: np.ndarray, source: str) -> List[StepCheck]:
        """Check the steps before the first live one from a trajectory ``times (T,)``, ``xs (T, n)``.

        A step is checked if the trajectory has a sample within ``1e-6 τ`` of ``kτ`` (the first such).
        """
        times = np.asarray(times, dtype=float)
        steps = np.rint(times / self.tau)
        hit = np.flatnonzero((np.abs(times - steps * self.tau) <= 1e-6 * self.tau) & (steps >= 0)
                             & (steps < (self.first_step or 0)))
        added = []
        for i in hit:
            k = int(steps[i])
            if k not in self.checked:
                chk = self._check(k, float(times[i]), xs[i], source)
                self._record(chk, None)
                added.append(chk)
        return added

    def record_earlier_from(self, path) -> List[StepCheck]:
        """:meth:`record_earlier` from a ``trajectory.csv`` (source: its file name), read in blocks
        (bounded memory) up to a malformed row, if readable; the checks added (those kept)."""
        source, before = Path(path).name, set(self.checks)
        for times, xs in wire.iter_trajectory(path, self.plan[0].lo.size):
            if times[0] >= (self.first_step or 0) * self.tau * (1 + 1e-6):
                break
            self.record_earlier(times, xs, source)
        return [self.checks[k] for k in sorted(set(self.checks) - before) if self.checks[k].source == source]

    # -- verdicts -----------------------------------------------------------------------------------

    def interrupted(self, signum: int) -> PlanVerdict:
        """The verdict ``interrupted`` of a run stopped by signal ``signum``, with the steps so far."""
        step = self.last_step
        reason = f"stopped by signal {signum} " + ("before the first state" if step is None else f"after step {step}")
        ranges = [list(r) for r in self.checked.ranges]
        if self.plan.lasso:
            return PlanVerdict("interrupted", reason, checked_ranges=ranges)
        return PlanVerdict("interrupted", reason, steps_checked=StepRanges.listed(ranges))

    def stopped(self, signum: int, trajectory_csv) -> PlanVerdict:
        """The verdict of a run stopped by signal ``signum``. A lasso run without a last step has no
        other end: once a state was checked, its verdict is :meth:`final_verdict` up to the last step
        checked (a resumed monitor first records the earlier steps from ``trajectory_csv``), the reason
        saying so; any other run was stopped before its end: :meth:`interrupted`."""
        if self.r is not None or self.last_step is None:
            return self.interrupted(signum)
        if self.first_step:
            self.record_earlier_from(trajectory_csv)
        verdict = self.final_verdict()
        return PlanVerdict(verdict.final, f"stopped by signal {signum} after step {self.last_step}: {verdict.reason}",
                           worst_margin=verdict.worst_margin, resumed_from_step=verdict.resumed_from_step,
                           checked_ranges=verdict.checked_ranges, unverified_ranges=verdict.unverified_ranges)

    def final_verdict(self) -> PlanVerdict:
        """The verdict at the end of the run: after the check of its last step (``r``), or, for a lasso run
        stopped before one, over the steps up to the last checked."""
        r = self.r if self.r is not None else self.last_step
        checked = [list(x) for x in self.checked.ranges]
        unverified = self.checked.missing(r)
        if self.plan.lasso:
            extra = dict(checked_ranges=checked, unverified_ranges=unverified)
        else:
            extra = dict(steps_checked=StepRanges.listed(checked), unverified_steps=StepRanges.listed(unverified))
        extra.update(worst_margin=float(self.worst), resumed_from_step=self.first_step or None)
        if self.outside:
            more = f" and {self.outside - len(self.bad)} more" if self.outside > len(self.bad) else ""
            return PlanVerdict("violated", f"x^k outside σ^k at step(s) {self.bad}{more}", **extra)
        note = ""
        if unverified:
            listed = (StepRanges.listed(unverified) if not self.plan.lasso
                      else ", ".join(f"{a}" if a == b else f"{a}..{b}" for a, b in unverified))
            note = f"; steps {listed} not observed"
        return PlanVerdict("satisfied", f"x^k in σ^k for every checked step k=0..{r} "
                           f"(worst margin {self.worst:.4f}){note}", **extra)

    # -- figures ------------------------------------------------------------------------------------

    def violations_per_step(self) -> Dict[int, int]:
        """``{k: runs outside σ^k}`` of the kept steps (every step with ``keep=None``)."""
        return {k: c.violations for k, c in sorted(self.checks.items())}

    def worst_margin_per_step(self) -> Dict[int, float]:
        """``{k: worst margin}`` of the kept steps (every step with ``keep=None``)."""
        return {k: c.margin for k, c in sorted(self.checks.items())}

    def worst_margin_per_position(self) -> Dict[int, float]:
        """``{j: worst margin}`` over every step checked at each plan position ``j`` (a lasso's cycle
        positions gather every pass)."""
        return {j: float(p.worst_margin) for j, p in sorted(self.positions.items())}

    def progress(self) -> dict:
        """``{first_step, last_step, last_run_step, steps_checked, worst_margin, steps_outside}`` of the
        run so far: its first and last live steps, its last step (``None``: a lasso run until stopped),
        the steps checked (live or recorded), their worst margin, the steps with a run outside σ^k."""
        return {"first_step": self.first_step, "last_step": self.last_step, "last_run_step": self.r,
                "steps_checked": self.checked.count,
                "worst_margin": None if self.checked.count == 0 else float(self.worst),
                "steps_outside": self.outside}

    def trajectory(self, path) -> Tuple[np.ndarray, np.ndarray]:
        """``(times (T,), states (T, n))`` of ``trajectory.csv`` at ``path`` if readable, else of
        the first run at the kept steps observed live."""
        data = wire.read_trajectory(path, self.plan[0].lo.size)
        if data is not None:
            return data
        ks = sorted(self.states)
        return np.array([k * self.tau for k in ks]), np.array([self.states[k][0] for k in ks])

    def summary(self, problem, final: Optional[dict], subsystems: Dict[str, dict],
                region: Optional[dict]) -> dict:
        """The run summary document (:func:`agrefine.wire.run_summary_document`) of one run, of
        bounded size: the kept steps and their states, the run's progress and its positions.

        ``final``: the final verdict document (``None`` while the run goes on), ``subsystems``:
        ``{name: summary of its controller}``, ``region``: the guaranteed region document (or ``None``).
        """
        for k in self.checks.keys() - self._docs.keys():
            self._docs[k] = (wire.step_verdict_document(self.checks[k]),
                             None if k not in self.states else [float(v) for v in self.states[k][0]])
        steps = [self._docs[k][0] for k in sorted(self.checks)]
        states = {k: self._docs[k][1] for k in self.states}
        positions = [p.document(j) for j, p in sorted(self.positions.items())]
        return wire.run_summary_document(problem, final, steps, states, subsystems, region,
                                         self.progress(), positions)
