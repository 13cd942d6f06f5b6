"""The plan search: derive candidate plans from a specification, refine along them, retry on failure.

:func:`search_plans` builds the coarse abstraction of every subsystem
(:class:`~agrefine.spec.coarse.SubsystemAbstraction`), takes each subsystem's fastest timed path
(:class:`~agrefine.spec.candidates.PathFinder`) and refines every subsystem along their joint plan
(:func:`~agrefine.spec.candidates.joint_plan`), with every policy option of the problem file, as
:func:`agrefine.solve.solve_problem` does along a written plan. A plan succeeds when every subsystem
is solved, the composed guaranteed region is not empty and, with ``spec.initial``, contains the initial
set (each subsystem refines until its ``V_i^0`` contains it: :meth:`agrefine.refinement.Refiner.covers_goal`).

When a subsystem fails, the candidates derived from the plan are queued:

- **slower**: one more period in a cell of the failing subsystem's path *after* the step it failed at
  (the nearest first). A refinement goes backwards, so a failure at step ``k`` depends on the plan's
  tail from ``k`` only: a candidate with the same tail fails the same way and is skipped, not refined
  (the tails each subsystem failed on are kept); more time before step ``k`` is such a candidate.
- **another path** of the failing subsystem (the next in its fewest-periods order).

Candidates are taken fewest plan steps first, then fewest changes, then in the order they were made
(deterministic); at most ``spec.max_plans`` are refined. Reach boxes are shared by every position and
candidate through the same cell (:class:`~agrefine.spec.memo.MemoAG1`): a repeated cell and a shared
tail cost containment checks, not reach evaluations.
"""
from __future__ import annotations

import heapq
import itertools
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..composition import ComposedController
from ..controller import LocalController
from ..errors import CompositionError
from ..obligations import make_reach
from ..reach import make_method
from ..refinement import Refiner
from .candidates import PathFinder, joint_plan
from .coarse import SubsystemAbstraction
from .memo import MemoAG1

__all__ = ["Attempt", "PlanSearch", "search_plans", "MAX_CANDIDATES"]

#: Most candidates taken from the queue (tried or skipped) before the search gives up.
MAX_CANDIDATES = 2000


@dataclass
class Attempt:
    """A candidate plan taken from the queue: refined (``solved``/``failed``) or ``skipped``."""

    number: int                  # 1, 2, … among the refined ones (0: skipped)
    plan: object                 # the Plan
    change: str                  # how it was derived
    status: str
    reason: Optional[str] = None
    subsystem: Optional[str] = None
    evaluations: int = 0
    seconds: float = 0.0

    @property
    def steps(self) -> int:
        return self.plan.cycle_start if self.plan.lasso else len(self.plan) - 1

    def summary(self) -> dict:
        return {"number": self.number, "steps": self.steps, "change": self.change, "status": self.status,
                "reason": self.reason, "subsystem": self.subsystem, "evaluations": self.evaluations,
                "seconds": round(self.seconds, 4), "plan": self.plan.document()}


@dataclass
class PlanSearch:
    """What :func:`search_plans` did: ``attempts`` in order, the ``planned`` problem (the spec problem
    along the plan that succeeded, else ``None``), the outcome of the last refined plan (``out``:
    :func:`~agrefine.solve.solve_problem`'s keys), ``coarse_evaluations`` (the abstraction's reach sets)."""

    attempts: list = field(default_factory=list)
    planned: object = None
    out: dict = field(default_factory=dict)
    coarse_evaluations: int = 0
    skipped: int = 0
    reason: Optional[str] = None  # why no plan succeeded

    @property
    def tried(self) -> list:
        return [a for a in self.attempts if a.status != "skipped"]

    def summary(self, listed: int = 100) -> dict:
        return {"found": self.planned is not None, "tried": len(self.tried), "skipped": self.skipped,
                "coarse_evaluations": self.coarse_evaluations, "reason": self.reason,
                "attempts": [a.summary() for a in self.attempts[:listed]]}


@dataclass(order=True)
class _Candidate:
    key: tuple
    paths: tuple = field(compare=False)    # one (PathFinder, index, TimedPath) per subsystem
    change: str = field(compare=False)


def _tail(plan, k: int) -> tuple:
    """The plan from position ``k`` on, as a key: its cells and where its cycle starts (from its end)."""
    cells = tuple(c.lo.tobytes() + c.hi.tobytes() for c in plan.cells[k:])
    return cells, None if not plan.lasso else len(plan) - plan.cycle_start


def _has_tail(plan, tail) -> bool:
    cells, cycle = tail
    if len(cells) > len(plan):
        return False
    if (None if not plan.lasso else len(plan) - plan.cycle_start) != cycle:
        return False
    return _tail(plan, len(plan) - len(cells))[0] == cells


def search_plans(problem, progress=None) -> PlanSearch:
    """Find a plan for the specification ``problem.spec`` (see module); returns the :class:`PlanSearch`."""
    spec = problem.spec
    t0 = time.perf_counter()
    out = PlanSearch()
    subs = list(problem.subsystems)
    coarse_method = make_method(problem)
    abstractions, finders = [], {}
    start_cell = spec.start if spec.start is not None else None
    for sub in subs:
        ab = SubsystemAbstraction(problem, sub, coarse_method, free=_free_nodes(problem, spec, sub, len(subs)))
        starts = [ab.node_of(start_cell)] if start_cell is not None else _start_nodes(problem, spec, ab)
        targets = ab.nodes_inside(spec.reach)
        abstractions.append(ab)
        finders[len(abstractions) - 1, frozenset(int(t) for t in targets)] = PathFinder(ab, starts, targets)
    first = []
    for sub, finder in zip(subs, finders.values()):
        path = finder.path(0)
        if path is None:
            out.coarse_evaluations = coarse_method.evaluations
            out.reason = (f"{sub.name}: no path of the coarse abstraction from the start to the target "
                          "(every transition left out is impossible: no plan of this grid satisfies the specification)")
            out.out = _empty_out(t0)
            return out
        first.append((finder, 0, path))
    out.coarse_evaluations = coarse_method.evaluations
    reaches = {sub.name: MemoAG1(make_reach(problem, sub)) for sub in subs}
    goals = {sub.name: (spec.initial.project(sub.modelled) if spec.initial is not None else None) for sub in subs}
    failed_tails = {sub.name: [] for sub in subs}
    failures = {sub.name: 0 for sub in subs}
    serial = itertools.count()
    queue = [_Candidate((0, 0, next(serial)), tuple(first), "the fastest path of every subsystem")]
    seen = set()
    taken = 0
    while queue and len(out.tried) < spec.max_plans and taken < MAX_CANDIDATES:
        cand = heapq.heappop(queue)
        taken += 1
        plan = joint_plan(problem, abstractions, [p for _, _, p in cand.paths], spec)
        if plan is None:
            continue
        key = _tail(plan, 0)
        if key in seen:
            continue
        seen.add(key)
        blamed = next(((name, tail) for name, tails in failed_tails.items() for tail in tails if _has_tail(plan, tail)),
                      None)
        if blamed is not None:
            out.skipped += 1
            out.attempts.append(Attempt(0, plan, cand.change, "skipped",
                                        f"{blamed[0]} failed on its last {len(blamed[1][0])} steps", blamed[0]))
            i = next(i for i, s in enumerate(subs) if s.name == blamed[0])
            _push_other_path(queue, serial, cand, i, subs)  # the next path is not skipped with it
            continue
        number = len(out.tried) + 1
        if progress is not None:
            progress({"event": "plan", "number": number, "steps": _steps(plan), "change": cand.change})
        attempt, results = _refine_all(problem, plan, subs, reaches, goals, failures, number, cand.change, progress)
        out.attempts.append(attempt)
        out.out = _outcome(problem.with_plan(plan), results, t0)
        if progress is not None:
            progress({"event": "plan_done", "number": number, "status": attempt.status, "reason": attempt.reason})
        if attempt.status == "solved":
            out.planned = problem.with_plan(plan)
            return out
        if attempt.subsystem is None:  # every subsystem solved, the composition not enough: other paths
            for i in range(len(subs)):
                _push_other_path(queue, serial, cand, i, subs)
            continue
        i = next(i for i, s in enumerate(subs) if s.name == attempt.subsystem)
        res = next(r for r in results if r.name == attempt.subsystem)
        failures[attempt.subsystem] += 1
        failed_tails[attempt.subsystem].append(_tail(plan, res.failed_at or 0))
        finder, idx, path = cand.paths[i]
        if plan.lasso and res.failed_at is not None and res.failed_at >= plan.cycle_start:
            # the subsystem cannot hold its target cell (with the others in theirs): paths to another target
            held = finder.targets - {path.nodes[-1]}
            if held:
                finder = finders.setdefault((i, held), PathFinder(abstractions[i], finder.starts, held))
                other = finder.path(0)
                if other is not None:
                    paths = cand.paths[:i] + ((finder, 0, other),) + cand.paths[i + 1:]
                    cell = abstractions[i].lo_hi([path.nodes[-1]])
                    where = " x ".join(f"[{a:g}, {b:g}]" for a, b in zip(cell[0][0], cell[1][0]))
                    heapq.heappush(queue, _Candidate((max(p.steps for _, _, p in paths), cand.key[1] + 1,
                                                      next(serial)), paths,
                                                     f"{subs[i].name}: a target cell other than {where} "
                                                     f"(plan {number} failed)"))
            continue
        q = path.node_at(res.stuck_at if res.stuck_at is not None else (res.failed_at or 0))
        for q2 in range(q, min(q + 4, len(path.dwell))):
            slower = path.slower(q2)
            paths = cand.paths[:i] + ((finder, idx, slower),) + cand.paths[i + 1:]
            cell = abstractions[i].lo_hi([path.nodes[q2]])
            where = " x ".join(f"[{a:g}, {b:g}]" for a, b in zip(cell[0][0], cell[1][0]))
            heapq.heappush(queue, _Candidate((max(p.steps for _, _, p in paths), cand.key[1] + 1, next(serial)), paths,
                                             f"{subs[i].name}: one more period in {where} (plan {number} failed)"))
        _push_other_path(queue, serial, cand, i, subs, number)
    if out.planned is None and out.reason is None:
        if not out.tried:
            out.reason = "no candidate plan within the horizon avoids the obstacles"
            out.out = _empty_out(t0)
        else:
            out.reason = (f"no candidate plan succeeded: {len(out.tried)} refined (spec.max_plans {spec.max_plans}), "
                          f"{out.skipped} skipped" + ("" if queue else ", no candidate left"))
    return out


def _steps(plan) -> int:
    return plan.cycle_start if plan.lasso else len(plan) - 1


def _push_other_path(queue, serial, cand, i, subs, number=None):
    finder, idx, _ = cand.paths[i]
    other = finder.path(idx + 1)
    if other is None:
        return
    paths = cand.paths[:i] + ((finder, idx + 1, other),) + cand.paths[i + 1:]
    after = f" (plan {number} failed)" if number is not None else ""
    heapq.heappush(queue, _Candidate((max(p.steps for _, _, p in paths), cand.key[1] + 1, next(serial)), paths,
                                     f"{subs[i].name}: path {idx + 2} of the coarse abstraction{after}"))


def _refine_all(problem, plan, subs, reaches, goals, failures, number, change, progress):
    """Refine every subsystem along ``plan`` (those that failed before first; stop at a failure)."""
    planned = problem.with_plan(plan)
    t = time.perf_counter()
    order = sorted(range(len(subs)), key=lambda i: (-failures[subs[i].name], i))
    results, evaluations = [], 0
    for i in order:
        sub = subs[i]
        reach = reaches[sub.name]
        before, hits = reach.evaluations, reach.memo_hits
        res = Refiner(planned, sub, progress=progress, reach=reach, goal=goals[sub.name]).run()
        res.evaluations = reach.evaluations - before  # this plan's, not the search's so far
        res.cache_hits += reach.memo_hits - hits
        evaluations += res.evaluations
        results.append(res)
        if res.status != "solved":
            return Attempt(number, plan, change, "failed", f"{sub.name} failed: {res.reason}", sub.name, evaluations,
                           time.perf_counter() - t), results
    results.sort(key=lambda r: [s.name for s in subs].index(r.name))
    attempt = Attempt(number, plan, change, "solved", None, None, evaluations, time.perf_counter() - t)
    try:
        composed = ComposedController([LocalController.from_result(r) for r in results])
    except CompositionError as exc:
        attempt.status, attempt.reason = "failed", str(exc)
        return attempt, results
    comps = composed.guaranteed_components(0)
    if any(len(c) == 0 for c in comps):
        attempt.status, attempt.reason = "failed", "the guaranteed region is empty (the valid sets do not overlap)"
    elif problem.spec.initial is not None and not _contains(comps, problem.spec.initial):
        attempt.status, attempt.reason = "failed", "the guaranteed region does not contain the initial set"
    return attempt, results


def _contains(components, box) -> bool:
    """Whether the product of ``components`` (SymbolSets over disjoint dims) contains ``box``."""
    from ..boxes import BoxUnion
    for c in components:
        u = BoxUnion(c.lo, c.hi)
        if not u.contains(box.lo[c.dims][None], box.hi[c.dims][None])[0]:
            return False
    return True


def _outcome(planned, results, t0) -> dict:
    """:func:`agrefine.solve.solve_problem`'s dictionary for the refined ``results``."""
    from ..wire import region_document
    controllers = [LocalController.from_result(r) for r in results]
    composed, error, region = None, None, None
    if len(results) == len(planned.subsystems):
        try:
            composed = ComposedController(controllers)
            region = region_document(composed)
        except CompositionError as exc:
            error = str(exc)
    else:
        error = f"subsystem {results[-1].name} not solved: no guaranteed composed controller"
    return {"results": results, "controllers": controllers, "composed": composed, "composition_error": error,
            "guaranteed_region": region, "seconds": time.perf_counter() - t0, "problem": planned}


def _empty_out(t0) -> dict:
    return {"results": [], "controllers": [], "composed": None, "composition_error": "no plan was refined",
            "guaranteed_region": None, "seconds": time.perf_counter() - t0, "problem": None}


def _free_nodes(problem, spec, sub, count):
    """The nodes of ``sub``'s abstraction the search may use: with one subsystem, the cells free of the
    obstacles; with several, every cell (a joint cell is checked when the plan is assembled)."""
    if count > 1 or not spec.avoid:
        return None
    dims = np.sort(np.asarray(sub.controlled, dtype=int))
    shape = tuple(len(problem.grid[j]) - 1 for j in dims)
    idx = np.stack(np.unravel_index(np.arange(int(np.prod(shape))), shape), axis=1)
    lo = np.repeat(problem.x_lo[None], idx.shape[0], axis=0)
    hi = np.repeat(problem.x_hi[None], idx.shape[0], axis=0)
    for c, j in enumerate(dims):
        lo[:, j], hi[:, j] = problem.grid[j][idx[:, c]], problem.grid[j][idx[:, c] + 1]
    return spec.avoids(lo, hi)


def _start_nodes(problem, spec, ab):
    """The nodes whose cell holds the initial set (several when it lies on a face)."""
    per = []
    for b, j in zip(ab.bounds, ab.dims):
        per.append(np.flatnonzero((b[:-1] <= spec.initial.lo[j]) & (spec.initial.hi[j] <= b[1:])))
    mesh = np.stack(np.meshgrid(*per, indexing="ij"), axis=-1).reshape(-1, len(per))
    nodes = np.ravel_multi_index(tuple(mesh.T), ab.shape)
    return [int(n) for n in nodes if ab.free[n]]
