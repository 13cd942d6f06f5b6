"""Plan monitor: checks ``x^k ∈ σ^k`` along the plan and gives the final verdict.

Used by the in-process closed loop (:func:`agrefine.closed_loop.closed_loop`, a batch of
runs) and by the coordinator node (one run, possibly restarted mid-plan). At every plan
step ``k`` the sampled state is checked against the cell ``σ^k``; its margin is the
smallest distance to the cell's boundary (negative outside). The final verdict is
``satisfied`` iff every checked step was in its cell; steps nobody observed are listed as
unverified. A monitor started mid-plan (a restarted coordinator) can record the earlier
steps from a sampled trajectory (the simulator's ``trajectory.csv``). :meth:`PlanMonitor.step`
is what the coordinator does with each state: check it, then ask the composed controller
for the input, or end the run (``aborted`` by a state older than one checked, ``violated``
outside the guarantee, the final verdict at step ``r``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from . import wire
from .errors import OutsideGuarantee
from .plan import Plan

__all__ = ["cell_margin", "StepCheck", "PlanVerdict", "StepOutcome", "PlanMonitor"]


def cell_margin(x, cell) -> np.ndarray:
    """``(N,)`` signed distance of points ``(N, n)`` to the boundary of ``cell`` (≥ 0 inside)."""
    x = np.atleast_2d(x)
    return np.min(np.minimum(x - cell.lo, cell.hi - x), axis=1)


@dataclass(frozen=True)
class StepCheck:
    """The check of plan step ``k`` at time ``t`` (s) for ``N`` runs: ``margins (N,)``.

    ``source`` names where the state came from when it was not observed live
    (e.g. ``"trajectory.csv"``), else ``None``.
    """

    k: int
    t: float
    margins: np.ndarray
    source: Optional[str] = None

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
    """``final``: satisfied | violated | refused, with its ``reason``.

    A verdict at the end of the plan also lists the steps checked, the unverified ones,
    the worst margin, and the step a restarted monitor resumed from (``None`` if it did
    not resume).
    """

    final: str
    reason: str
    steps_checked: Optional[List[int]] = None
    unverified_steps: Optional[List[int]] = None
    worst_margin: Optional[float] = None
    resumed_from_step: Optional[int] = None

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


class PlanMonitor:
    """Checks the states of a plan (:class:`~agrefine.plan.Plan`) sampled every ``tau`` s.

    last_step: the plan step whose check ends the run with the final verdict (default: ``r`` of a
    finite plan; a lasso plan has none: its run ends when it is stopped, or at ``last_step``).
    """

    def __init__(self, plan: Plan, tau: float, last_step: Optional[int] = None):
        self.plan = plan
        self.tau = float(tau)
        if last_step is not None and (last_step < 0 or (not plan.lasso and last_step > plan.horizon)):
            raise ValueError(f"last step {last_step} is not a step of the plan (0 … {plan.horizon})")
        self.r = plan.horizon if last_step is None else int(last_step)
        #: ``{k: StepCheck}`` of every step checked so far.
        self.checks: Dict[int, StepCheck] = {}
        #: ``{k: x^k (N, n)}`` of the steps observed live.
        self.states: Dict[int, np.ndarray] = {}
        self.first_step: Optional[int] = None
        self.last_step: Optional[int] = None

    def is_new(self, k: int) -> bool:
        """Whether step ``k`` is neither checked yet nor older than the last one checked."""
        return k not in self.checks and (self.last_step is None or k >= self.last_step)

    def check(self, k: int, x, t: Optional[float] = None) -> StepCheck:
        """Check the live state(s) ``x (n,)`` or ``(N, n)`` of step ``k`` (at ``t``, default ``kτ``)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        chk = StepCheck(k, k * self.tau if t is None else float(t), cell_margin(x, self.plan.cell_at(k)))
        if self.first_step is None:
            self.first_step = k
        self.last_step = k
        self.checks[k] = chk
        self.states[k] = x.copy()
        return chk

    def step(self, k: int, x, t: float, controller, trajectory_csv) -> StepOutcome:
        """Handle the state ``x (n,)`` of step ``k`` at ``t``: check it, then the input of
        ``controller`` (a composed controller, ``input(x, k)``) or the verdict; at step ``r``
        a resumed monitor first records the earlier steps from ``trajectory_csv``."""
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

    def interrupted(self, signum: int) -> PlanVerdict:
        """The verdict ``interrupted`` of a run stopped by signal ``signum``, with the steps so far."""
        step = self.last_step
        reason = f"stopped by signal {signum} " + ("before the first state" if step is None else f"after step {step}")
        return PlanVerdict("interrupted", reason, steps_checked=sorted(self.checks))

    def record_earlier(self, times: np.ndarray, xs: np.ndarray, source: str) -> List[StepCheck]:
        """Check the steps before the first live one from a trajectory ``times (T,)``, ``xs (T, n)``.

        A step is checked if the trajectory has a sample within ``1e-6 τ`` of ``kτ``.
        """
        added = []
        for k in range(self.first_step or 0):
            hit = np.flatnonzero(np.abs(times - k * self.tau) <= 1e-6 * self.tau)
            if hit.size and k not in self.checks:
                chk = StepCheck(k, float(times[hit[0]]), cell_margin(xs[hit[0]], self.plan.cell_at(k)), source)
                self.checks[k] = chk
                added.append(chk)
        return added

    def final_verdict(self) -> PlanVerdict:
        """The verdict at the end of the run: after the check of its last step (``r``), or, for a lasso run
        stopped before one, over the steps up to the last checked."""
        r, steps = (self.r if self.r is not None else self.last_step), self.checks
        unverified = [k for k in range(r + 1) if k not in steps]
        bad = [k for k in sorted(steps) if not steps[k].in_cell]
        worst = min(c.margin for c in steps.values())
        extra = dict(steps_checked=sorted(steps), unverified_steps=unverified, worst_margin=worst,
                     resumed_from_step=self.first_step or None)
        if bad:
            return PlanVerdict("violated", f"x^k outside σ^k at step(s) {bad}", **extra)
        note = f"; steps {unverified} not observed" if unverified else ""
        return PlanVerdict("satisfied", f"x^k in σ^k for every checked step k=0..{r} "
                           f"(worst margin {worst:.4f}){note}", **extra)

    def violations_per_step(self) -> Dict[int, int]:
        """``{k: runs outside σ^k}`` of the steps checked."""
        return {k: c.violations for k, c in sorted(self.checks.items())}

    def worst_margin_per_step(self) -> Dict[int, float]:
        """``{k: worst margin}`` of the steps checked."""
        return {k: c.margin for k, c in sorted(self.checks.items())}

    def worst_margin_per_position(self) -> Dict[int, float]:
        """``{j: worst margin}`` over the steps checked at each plan position ``j`` (a lasso's cycle
        positions gather every pass)."""
        worst: Dict[int, float] = {}
        for k, c in self.checks.items():
            j = self.plan.position(k)
            worst[j] = min(worst.get(j, np.inf), c.margin)
        return dict(sorted(worst.items()))

    def record_earlier_from(self, path) -> List[StepCheck]:
        """:meth:`record_earlier` from a ``trajectory.csv`` (source: its file name), if readable."""
        data = wire.read_trajectory(path, self.plan[0].lo.size)
        return [] if data is None else self.record_earlier(*data, source=Path(path).name)

    def trajectory(self, path) -> Tuple[np.ndarray, np.ndarray]:
        """``(times (T,), states (T, n))`` of ``trajectory.csv`` at ``path`` if readable, else of
        the first run at the steps observed live."""
        data = wire.read_trajectory(path, self.plan[0].lo.size)
        if data is not None:
            return data
        ks = sorted(self.states)
        return np.array([k * self.tau for k in ks]), np.array([self.states[k][0] for k in ks])

    def summary(self, problem, final: Optional[dict], subsystems: Dict[str, dict],
                region: Optional[dict]) -> dict:
        """The run summary document (:func:`agrefine.wire.run_summary_document`) of one run.

        ``final``: the final verdict document, ``subsystems``: ``{name: summary of its
        controller}``, ``region``: the guaranteed region document (or ``None``).
        """
        steps = [wire.step_verdict_document(self.checks[k]) for k in sorted(self.checks)]
        states = {k: x[0] for k, x in self.states.items()}
        return wire.run_summary_document(problem, final, steps, states, subsystems, region)
