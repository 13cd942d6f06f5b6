"""Specification-guided abstraction refinement of one subsystem (Algorithms 1 and 2).

Each controlled position ``k`` of the plan (:class:`~agrefine.plan.Plan`) has its own partition of
``π_{I_i}(σ^k)`` into symbols (so repeated cells are refined independently and the controller is
``C_i(s, k)``).

A finite plan ``σ^0 … σ^r`` is the paper's Algorithm 1: ``V_i^r = {π_{I_i}(σ^r)}``; going backwards
along the plan, :meth:`Refiner.valid_sets` (Algorithm 2) finds the symbols with an input whose
``π_{I_i}(RS_i^AG2)`` is non-empty and inside ``V_{iX}^{k+1}``; while ``V_i^k`` is empty a cell from the
queue is refined (``Split``) and the valid sets from that cell down to ``k`` are recomputed.

A lasso plan (a prefix, then a cycle repeated forever) has no last cell: the valid sets of the cycle
are a greatest fixed point. A symbol of cycle position ``j`` is valid when some input sends its
``RS^AG2`` into the valid set of the next position (the cycle's first after its last).
:meth:`Refiner.fixed_point` starts from every symbol not yet proven valid taken as valid
(*tentative*) and removes, pass after pass round the cycle, those with no such input, until a pass
removes nothing; then every cycle position has its valid set and each valid symbol an input into
the next one's. While the cycle's valid sets are empty, a queued cycle cell is refined (Algorithm 1's
``FirstInQueue`` and ``Split``) and the fixed point recomputed; then the prefix is Algorithm 1
backwards from the cycle's first position, where refining a cycle cell again recomputes the fixed
point. The fixed point of a refined partition contains that of the coarser one (a symbol valid before
keeps its input, whose reach box lands in a set that is still valid), so proven symbols are never
re-checked; every other symbol starts tentative again.

Decisions (see docs/decisions.md): reach boxes of a (step, symbol, input) are computed once and cached — they
do not depend on the target — and a symbol once valid stays valid (targets only grow), so
:meth:`valid_sets` only re-checks invalid symbols (and a fixed-point pass only the tentative ones).
Both leave the valid sets identical to recomputing everything.
"""
from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .boxes import Box, BoxUnion, split_boxes, split_boxes_along
from .obligations import make_reach
from .policies import adjacent_symbols, input_cost, input_midpoints, overshoot_dims
from .problem.input_grid import ProductGrid
from .problem.settings import MAX_SYMBOLS_PER_STEP
from .search import make_search
from .search.cache import ReachCache
from .search.off_grid import cheaper_inputs
from .search.valid_inputs import all_valid_inputs

__all__ = ["StepPartition", "RefinementResult", "Refiner", "BudgetExhausted", "refine"]


class BudgetExhausted(Exception):
    """The evaluation or time budget of a :class:`Refiner` ran out."""


class StepPartition:
    """The symbols of ``π_{I_i}(σ^k)`` at plan step ``k`` and what is known about them.

    lo, hi: ``(N, d)`` symbols; level: ``(N,)`` refinement level; choice: ``(N,)`` index of
    the chosen input in ``inputs`` (``-1``: invalid); tentative: ``(N,)`` bool, a cycle position's
    symbols taken as valid while its fixed point is computed; ids: ``(N,)`` unique symbol ids, the keys
    of the step's reach cache; inputs: ``(M, |J_i|)`` the step's input values, the subsystem's
    grid followed by the inputs added (``inputs_added`` of them): input refinement's midpoints,
    then ``min_cost``'s cheaper off-grid inputs.
    """

    def __init__(self, k: int, cell: Box, ids, inputs):
        self.k = k
        self.cell = cell
        self.inputs = inputs if isinstance(inputs, ProductGrid) else np.array(inputs, dtype=float)
        self.inputs_added = 0
        self.lo = cell.lo[None, :].copy()
        self.hi = cell.hi[None, :].copy()
        self.level = np.zeros(1, dtype=int)
        self.choice = np.full(1, -1, dtype=int)
        self.tentative = np.zeros(1, dtype=bool)
        self._ids = ids  # shared counter: symbol ids are unique within a subsystem
        self.ids = np.array([next(ids)], dtype=np.int64)
        self.cache = ReachCache(cell.dim)
        self.valid_inputs = None  # (N, M) bool: every valid input of each symbol (controller.choice: min_cost)
        self.refinements = 0
        self.last_refined = -1  # iteration of the last refinement (-1: never)
        self._union = None  # (key, BoxUnion) of valid_union
        self.entry_rows = None  # (ids, entries mapped, row of each): the cache's entries by symbol row

    @property
    def valid(self) -> np.ndarray:
        return self.choice >= 0

    @property
    def size(self) -> int:
        return self.lo.shape[0]

    @property
    def member(self) -> np.ndarray:
        """``(N,)`` the symbols of ``V_{iX}^k`` as a target: the valid and the tentative ones."""
        return self.valid | self.tentative

    def valid_union(self) -> BoxUnion:
        """``V_{iX}^k`` (with the tentative symbols) as a union of boxes (the last one built is kept while
        its symbols stay)."""
        member = self.member
        key = (member.tobytes(), self.lo.tobytes(), self.hi.tobytes())
        if self._union is None or self._union[0] != key:
            self._union = (key, BoxUnion(self.lo[member], self.hi[member]))
        return self._union[1]

    def split_invalid(self, parts: int, dims=None, only=None):
        """``Split``: every invalid symbol into ``parts`` per dimension; valid ones stay. Returns the ids of the
        new symbols (consecutive: the range drawn from the shared counter).

        dims: ``(number of invalid symbols, d)`` bool, the dimensions each one is cut along
        (default: all); an invalid symbol with none stays whole. only: ``(N,)`` bool, the invalid
        symbols to split (default: every one; ``dims`` then has a row per symbol of ``only``).
        """
        bad = ~self.valid if only is None else ~self.valid & only
        if dims is None:  # every invalid symbol, along every dimension: split_boxes_along's own result
            cut, nbad = bad, int(np.count_nonzero(bad))
            size = self.size - nbad + nbad * parts ** self.cell.dim
        else:
            cut = np.zeros(self.size, dtype=bool)
            cut[np.flatnonzero(bad)[dims.any(axis=1)]] = True
            size = int((~cut).sum() + (parts ** dims[dims.any(axis=1)].sum(axis=1)).sum())
        keep = ~cut
        if size > MAX_SYMBOLS_PER_STEP:  # reachable only with split_dims overshoot (the loader bounds 'all')
            raise BudgetExhausted(f"step {self.k}: a split to {size} symbols, more than {MAX_SYMBOLS_PER_STEP}")
        if dims is None:
            c_lo, c_hi = split_boxes(self.lo[cut], self.hi[cut], parts)
            nchild = parts ** self.cell.dim
        else:
            c_lo, c_hi, nchild = split_boxes_along(self.lo[cut], self.hi[cut], parts, dims[dims.any(axis=1)])
        nnew = c_lo.shape[0]
        self.lo = np.concatenate([self.lo[keep], c_lo])
        self.hi = np.concatenate([self.hi[keep], c_hi])
        self.level = np.concatenate([self.level[keep], np.repeat(self.level[cut] + 1, nchild)])
        self.choice = np.concatenate([self.choice[keep], np.full(nnew, -1, dtype=int)])
        self.tentative = np.concatenate([self.tentative[keep], np.zeros(nnew, dtype=bool)])
        new_ids = np.fromiter(itertools.islice(self._ids, nnew), np.int64, nnew)
        self.ids = np.concatenate([self.ids[keep], new_ids])
        self.refinements += 1
        return range(int(new_ids[0]), int(new_ids[-1]) + 1) if nnew else range(0)


@dataclass
class RefinementResult:
    """Outcome of :func:`refine` for one subsystem."""

    subsystem: object
    problem: object
    status: str  # "solved" or "failed"
    reason: Optional[str]
    steps: list  # [StepPartition] of the controlled positions (finite: k = 0 … r-1; lasso: every position)
    refinement_sequence: list
    evaluations: int
    cache_hits: int
    out_of_domain: int
    seconds: float
    input_sequence: list = field(default_factory=list)  # plan steps whose inputs were refined, in order
    reach_method: str = ""  # the name of the reach method used (``reach.method``, ``auto`` resolved)
    fixed_point_passes: int = 0  # lasso plans: passes round the cycle of every fixed point computed
    failed_at: Optional[int] = None  # failed: the first position of the plan's tail the failure depends on
    covers_goal: Optional[bool] = None  # with a goal: whether V_i^0 contains it
    stuck_at: Optional[int] = None  # failed: the position where no refinement could help any more

    @property
    def name(self) -> str:
        return self.subsystem.name

    @property
    def valid_symbols(self) -> dict:
        return {p.k: int(p.valid.sum()) for p in self.steps}

    @property
    def symbols(self) -> dict:
        return {p.k: p.size for p in self.steps}

    def summary(self) -> dict:
        return {
            "name": self.name, "status": self.status, "reason": self.reason,
            "refinement_sequence": list(self.refinement_sequence), "evaluations": self.evaluations,
            "cache_hits": self.cache_hits, "out_of_domain": self.out_of_domain, "reach_method": self.reach_method,
            "valid_symbols": self.valid_symbols, "symbols": self.symbols, "seconds": round(self.seconds, 4),
        } | ({"input_sequence": list(self.input_sequence), "inputs_added": self.inputs_added}
             if self.input_sequence else {}) | ({"fixed_point_passes": self.fixed_point_passes}
                                                 if self.problem.plan.lasso else {})

    @property
    def inputs_added(self) -> dict:
        """Input values added per plan step (``refine_inputs``'s midpoints, ``min_cost``'s off-grid inputs)."""
        return {p.k: p.inputs_added for p in self.steps}


@dataclass
class Refiner:
    """Algorithm 1 for one subsystem, with its state exposed for inspection and tests."""

    problem: object
    subsystem: object
    progress: Optional[Callable[[dict], None]] = None
    reach: object = None  # the subsystem's RS^AG1 operator (default: operators.make_reach)
    steps: list = field(default_factory=list)
    max_evaluations: Optional[int] = None  # budget: stop with status "failed" beyond it
    max_seconds: Optional[float] = None
    #: Called between batches; what it raises ends the run (:meth:`agrefine.budget.Deadline.check`).
    check: Optional[Callable[[], None]] = None
    #: The fixed point's band and worklist (:meth:`fixed_point`); ``False``: every invalid symbol tentative
    #: after a refinement and searched in every pass (the same valid sets, more work).
    local_updates: bool = True
    goal: Optional[Box] = None  # π_{I_i} of a set V_i^0 must contain (a specification's initial set)

    def __post_init__(self):
        self.problem.require_plan()  # a specification's problem: the plan search refines along its candidates
        if self.reach is None:
            self.reach = make_reach(self.problem, self.subsystem)
        self.search = make_search(self.problem.refinement.input_search, self.reach, self.problem.plan,
                                  budget=self._check_budget)
        sub, plan = self.subsystem, self.problem.plan
        dims = sub.modelled
        ids = itertools.count()
        self.steps = [StepPartition(k, plan[k].project(dims), ids, sub.input_values) for k in plan.controlled]
        if not plan.lasso:
            self.final = plan[-1].project(dims)
            self._final_union = BoxUnion(self.final.lo[None, :], self.final.hi[None, :])
        self.cache_hits = 0
        self.sequence = []
        self.input_sequence = []  # plan steps whose input values were refined, in order
        self.iteration = 0
        self.fixed_point_passes = 0
        self.failed_at = None
        self.stuck_at = None

    def _emit(self, **event):
        if self.progress is not None:
            event.setdefault("subsystem", self.subsystem.name)
            event.setdefault("evaluations", self.reach.evaluations)
            event.setdefault("refinements", len(self.sequence))
            self.progress(event)

    def target(self, k: int) -> BoxUnion:
        """``V_{iX}^{k+1}`` for position ``k``: the valid set of the next position (with its tentative
        symbols), or ``π_{I_i}(σ^r)`` after the last controlled position of a finite plan."""
        nxt = self.problem.plan.successor(k)
        if nxt == len(self.steps):
            return self._final_union
        return self.steps[nxt].valid_union()

    def policy_target(self, k: int) -> BoxUnion:
        """What the refinement policies aim the reach boxes of position ``k`` at: :meth:`target`, or, while
        the next position's valid set is empty (a cycle whose fixed point is empty), its whole cell."""
        target = self.target(k)
        if not target.empty:
            return target
        cell = self.problem.plan.next_cell(k).project(self.subsystem.modelled)
        return BoxUnion(cell.lo[None, :], cell.hi[None, :])

    def valid_sets(self, k: int) -> int:
        """Algorithm 2 at step ``k``; returns the number of valid symbols.

        Symbols already valid stay valid (the target only grows), so only the
        invalid ones are searched (:mod:`~agrefine.search`).
        """
        part = self.steps[k]
        todo = (~part.valid).nonzero()[0]  # a prefix position has no tentative symbol
        if todo.size:
            choice, hits = self.search(part, todo, self.target(k))
            part.choice[todo] = choice
            self.cache_hits += hits
        nvalid = int(part.valid.sum())
        self._emit(event="valid_sets", k=k, valid=nvalid, symbols=part.size)
        return nvalid

    def input_sets(self):
        """``controller.choice: min_cost``: every valid input of every valid symbol, against the final
        valid sets (:func:`~agrefine.search.valid_inputs.all_valid_inputs`); the chosen input becomes the
        cheapest of them (``Σ_j w_j |u_j|``, ties to the input order), then, with ``controller.bisect``
        > 0, a cheaper off-grid input where one is proven valid
        (:func:`~agrefine.search.off_grid.cheaper_inputs`; added to the step's inputs and to the
        symbol's set). The valid sets do not change."""
        weights = self.problem.controller.weights(self.problem.system.inputs)[self.subsystem.inputs]
        for part in self.steps:
            rows = np.flatnonzero(part.valid)
            target = self.target(part.k)
            sets, hits = all_valid_inputs(self.reach, self.problem.plan, part, rows, target,
                                          budget=self._check_budget)
            self.cache_hits += hits
            part.valid_inputs = np.zeros((part.size, part.inputs.shape[0]), dtype=bool)
            part.valid_inputs[rows] = sets
            cost = input_cost(part.inputs, weights)
            part.choice[rows] = np.where(sets, cost[None, :], np.inf).argmin(axis=1)
            best = part.inputs[part.choice[rows]]
            u = cheaper_inputs(self.reach, self.problem.plan, part, rows, target, best, weights,
                               self.problem.controller.bisect, budget=self._check_budget)
            moved = np.flatnonzero(np.any(u != best, axis=1))
            for i, ui in zip(rows[moved], u[moved]):
                part.choice[i] = self._input_index(part, ui)
                part.valid_inputs[i, part.choice[i]] = True
            self._emit(event="input_sets", k=part.k, entries=int(part.valid_inputs.sum()), symbols=rows.size,
                       cheaper=int(moved.size))

    @staticmethod
    def _input_index(part, u) -> int:
        """The index of input ``u`` in ``part.inputs``, appended (an added input) if new."""
        same = np.flatnonzero(np.all(np.isclose(part.inputs, u, rtol=0, atol=1e-12), axis=1))
        if same.size:
            return int(same[0])
        part.inputs = np.concatenate([part.inputs, u[None]])
        part.inputs_added += 1
        part.valid_inputs = np.concatenate([part.valid_inputs, np.zeros((part.size, 1), dtype=bool)], axis=1)
        return part.inputs.shape[0] - 1

    def _check_budget(self):
        if self.check is not None:
            self.check()
        if self.max_evaluations is not None and self.reach.evaluations > self.max_evaluations:
            raise BudgetExhausted(f"evaluation budget of {self.max_evaluations} exhausted")
        if self.max_seconds is not None and time.perf_counter() - self._start > self.max_seconds:
            raise BudgetExhausted(f"time budget of {self.max_seconds:g} s exhausted")

    def split_dims(self, k: int):
        """The dimensions ``Split`` cuts for each invalid symbol of step ``k`` (``None``: all;
        ``split_dims: overshoot``: :func:`~agrefine.policies.overshoot_dims`); with ``split_symbols: adjacent``
        none for the symbols that touch no valid one (:func:`~agrefine.policies.adjacent_symbols`)."""
        settings, part = self.problem.refinement, self.steps[k]
        dims = None if settings.split_dims == "all" else overshoot_dims(part, self.subsystem, self.policy_target(k))
        if settings.split_symbols == "adjacent":  # and not finer than max_depth
            near = (adjacent_symbols(part) & (part.level < settings.max_depth))[~part.valid]
            dims = (np.ones((near.size, part.cell.dim), dtype=bool) if dims is None else dims) & near[:, None]
        return dims

    def refine_inputs(self, k: int) -> int:
        """Joint refinement (``refine_inputs: true``): add the input midpoints at the input gaps of
        step ``k`` (:func:`~agrefine.policies.input_midpoints`); returns how many were added."""
        part = self.steps[k]
        grid = np.asarray(self.subsystem.input_values)  # a ProductGrid is enumerated here
        new = input_midpoints(part, grid, self.policy_target(k), self.problem.refinement.max_depth)
        part.inputs = np.concatenate([np.asarray(part.inputs), new])
        part.inputs_added += new.shape[0]
        return new.shape[0]

    def first_in_queue(self, queue):
        """``FirstInQueue``: the candidate cell to refine, or ``None``.

        Candidates are queued cells with an invalid symbol and fewer than
        ``max_depth`` refinements (``split_symbols: adjacent``: with an invalid symbol next to a valid one,
        or any while none is valid, split fewer than ``max_depth`` times). ``coarsest-oldest`` (the paper's Sec. 6)
        takes the fewest refinements, ties to the oldest last refinement, then queue order;
        ``fifo`` takes the first candidate in queue order (refined cells move last).
        """
        max_depth = self.problem.refinement.max_depth
        if self.problem.refinement.split_symbols == "adjacent":  # a cell with a symbol left to split
            cands = [k for k in queue if (adjacent_symbols(self.steps[k]) & (self.steps[k].level < max_depth)).any()]
        else:
            cands = [k for k in queue if self.steps[k].refinements < max_depth and not self.steps[k].valid.all()]
        if not cands:
            return None
        if self.problem.refinement.queue == "fifo":
            return cands[0]
        pos = {k: i for i, k in enumerate(queue)}
        return min(cands, key=lambda k: (self.steps[k].refinements, self.steps[k].last_refined, pos[k]))

    def fixed_point(self, new_ids=None) -> int:
        """The greatest fixed point of the cycle's valid sets on the current partitions (lasso plans).

        Every symbol of the cycle not yet valid is tentative; each pass round the cycle (last position
        first) searches an input for every tentative symbol against the next position's valid set
        (valid and tentative symbols) and drops those with none; a pass that drops nothing ends it, and
        its symbols are valid with the input found in it, which lands in the final valid set. Returns the
        number of valid symbols of the cycle's first position (0: the cycle's valid sets are empty).

        Where the cache holds the box of every input of every symbol concerned (an exhaustive search), two
        things are left out that cannot change the result. After a refinement (``new_ids``: the symbols it
        made), only the *band* is tentative: the new symbols and, transitively, every invalid symbol with a
        box that meets the band — any other invalid symbol stays invalid, since with it the old valid sets
        would not have been the greatest fixed point. And after the first pass a symbol is searched again
        only if one of its boxes meets a symbol dropped in the pass before: its box that fitted still fits.
        """
        cycle = list(self.problem.plan.cycle_positions)
        for j in cycle:
            part = self.steps[j]
            part.tentative = ~part.valid
        local = self.local_updates
        if local and new_ids is not None and all(self._entries(j, skip=new_ids)[1] for j in cycle):
            self._band(cycle, new_ids)  # every old invalid symbol has every input's box
        recheck = {j: None for j in cycle}  # None: every tentative symbol
        while True:
            self.fixed_point_passes += 1
            dropped = {}
            for j in reversed(cycle):
                part = self.steps[j]
                todo = np.flatnonzero(part.tentative if recheck[j] is None else part.tentative & recheck[j])
                dropped[j] = todo[:0]
                if todo.size:
                    choice, hits = self.search(part, todo, self.target(j))
                    self.cache_hits += hits
                    part.choice[todo] = choice
                    out = choice < 0
                    part.tentative[todo[out]] = False
                    dropped[j] = todo[out]
            count = sum(d.size for d in dropped.values())
            self._emit(event="fixed_point_pass", dropped=count,
                       valid={j: int(self.steps[j].member.sum()) for j in cycle})
            if not count:
                break
            if local and all(self._entries(j)[1] for j in cycle):  # every tentative symbol has every input's box
                plan = self.problem.plan
                recheck = {j: self._meeting(j, dropped[plan.successor(j)]) for j in cycle}
        for j in cycle:
            self.steps[j].tentative[:] = False
            self._emit(event="valid_sets", k=j, valid=int(self.steps[j].valid.sum()), symbols=self.steps[j].size)
        return int(self.steps[cycle[0]].valid.sum())

    def _entries(self, j: int, skip=None):
        """``(row (E,), complete)`` of position ``j``'s cache: the symbol row of each entry (``-1``: a symbol
        since split), and whether every tentative symbol (every invalid one but those of ids ``skip``, if
        given) has an entry for every input."""
        part = self.steps[j]
        memo = part.entry_rows  # (ids array, entries mapped, row): the symbols' arrays are new after a split
        if memo is None or memo[0] is not part.ids:
            memo = part.entry_rows = (part.ids, 0, np.zeros(0, dtype=np.int64))
        if memo[1] < len(part.cache):  # map the entries added since
            order = np.argsort(part.ids, kind="stable")
            sym = part.cache.sym[memo[1]:]
            pos = np.minimum(np.searchsorted(part.ids[order], sym), part.size - 1)
            memo = part.entry_rows = (part.ids, len(part.cache),
                                      np.concatenate([memo[2], np.where(part.ids[order][pos] == sym, order[pos], -1)]))
        row = memo[2]
        counts = np.bincount(row[row >= 0], minlength=part.size)
        open_ = part.tentative if skip is None else ~part.valid & ~_among(part.ids, skip)
        return row, bool(np.all(counts[open_] >= part.inputs.shape[0]))

    def _meeting(self, j: int, rows_next) -> np.ndarray:
        """``(N,)`` bool: the symbols of position ``j`` with a cached box meeting the symbols ``rows_next`` of
        the next position."""
        part, nxt = self.steps[j], self.steps[self.problem.plan.successor(j)]
        hit = np.zeros(part.size, dtype=bool)
        if rows_next.size == 0:
            return hit
        row, _ = self._entries(j)
        mine = np.flatnonzero((row >= 0) & ~part.cache.empty)
        mine = mine[part.tentative[row[mine]]]
        if mine.size:
            meets = BoxUnion(nxt.lo[rows_next], nxt.hi[rows_next]).meets(part.cache.lo[mine], part.cache.hi[mine])
            hit[row[mine[meets]]] = True
        return hit

    def _band(self, cycle, new_ids):
        """Make tentative only the symbols a refinement may turn valid: the new ones (ids ``new_ids``) and,
        transitively, every invalid symbol with a cached box meeting a tentative one of the next position."""
        plan = self.problem.plan
        for j in cycle:
            part = self.steps[j]
            part.tentative = ~part.valid & _among(part.ids, new_ids)
        frontier = {j: np.flatnonzero(self.steps[j].tentative) for j in cycle}
        while any(f.size for f in frontier.values()):
            grown = {}
            for j in cycle:
                part = self.steps[j]
                before = part.tentative.copy()
                part.tentative |= ~part.valid & self._meeting_invalid(j, frontier[plan.successor(j)])
                grown[j] = np.flatnonzero(part.tentative & ~before)
            frontier = grown

    def _meeting_invalid(self, j: int, rows_next) -> np.ndarray:
        """:meth:`_meeting` over the invalid, not yet tentative symbols of position ``j``."""
        part, nxt = self.steps[j], self.steps[self.problem.plan.successor(j)]
        hit = np.zeros(part.size, dtype=bool)
        if rows_next.size == 0:
            return hit
        row, _ = self._entries(j)
        mine = np.flatnonzero((row >= 0) & ~part.cache.empty)
        mine = mine[~part.valid[row[mine]] & ~part.tentative[row[mine]]]
        if mine.size:
            meets = BoxUnion(nxt.lo[rows_next], nxt.hi[rows_next]).meets(part.cache.lo[mine], part.cache.hi[mine])
            hit[row[mine[meets]]] = True
        return hit

    def _refine(self, j: int, queue: list):
        """Refine the queued cell of position ``j``: its inputs (``refine_inputs``) or ``Split``. Returns the
        ids of the symbols ``Split`` made (``None`` after an input refinement: every symbol has new pairs)."""
        prob = self.problem
        self.iteration += 1
        added = self.refine_inputs(j) if prob.refinement.refine_inputs else 0
        new_ids = None
        if not added:
            new_ids = self.steps[j].split_invalid(prob.refinement.split, self.split_dims(j))
        self.steps[j].last_refined = self.iteration
        if prob.refinement.queue == "fifo":
            queue.remove(j)
            queue.append(j)
        if added:
            self.input_sequence.append(j)
            self._emit(event="refine_inputs", k=j, inputs=self.steps[j].inputs.shape[0])
        else:
            self.sequence.append(j)
            self._emit(event="refine", k=j, symbols=self.steps[j].size)
        return new_ids

    def _stuck(self, queue: list, where: str, position: int):
        """``("failed", reason)``: no valid symbol at ``where`` and no queued cell left to refine; the
        failure depends on the plan from ``position`` on (:attr:`failed_at`)."""
        self.failed_at = position
        self.stuck_at = max(position, self.stuck_at if self.stuck_at is not None else position)
        max_depth = self.problem.refinement.max_depth
        exhausted = sorted(q for q in queue if self.steps[q].refinements >= max_depth)
        return "failed", (f"{where}: no valid symbol for any input, and no cell left to refine "
                          f"(max_depth {max_depth} reached in steps {exhausted}, the others have no invalid symbol)")

    def _loop(self):
        """Algorithm 1 (a lasso: the cycle's fixed point first); returns ``(status, reason)``."""
        plan = self.problem.plan
        queue = []
        prefix_end = len(self.steps)  # the positions before the cycle, refined as Algorithm 1 does
        if plan.lasso:
            prefix_end = plan.cycle_start
            queue.extend(reversed(plan.cycle_positions))  # AddToQueue: every position is its own cell
            new_ids = None
            while self.fixed_point(new_ids) == 0:
                j = self.first_in_queue(queue)
                if j is None:
                    return self._stuck(queue, f"cycle (steps {plan.cycle_start}…{len(plan) - 1})", plan.cycle_start)
                new_ids = self._refine(j, queue)
        for k in range(prefix_end - 1, -1, -1):
            nvalid = self.valid_sets(k)
            queue.append(k)  # AddToQueue: every step is its own cell, so no duplicates
            while nvalid == 0:
                j = self.first_in_queue(queue)
                if j is None:
                    return self._stuck(queue, f"step {k}", k)
                new_ids = self._refine(j, queue)
                if j >= prefix_end:  # a cycle cell: its fixed point grows, then the prefix after k
                    self.fixed_point(new_ids)
                    j = prefix_end - 1
                for l in range(j, k - 1, -1):
                    nvalid = self.valid_sets(l)
        if self.problem.refinement.until == "max_depth":
            self._deepen(queue, prefix_end)
        return "solved", None

    def _deepen(self, queue: list, prefix_end: int):
        """``until: max_depth``: refine the queued cells on, in ``FirstInQueue`` order, until none is left;
        after each refinement the valid sets it may grow are recomputed (the cycle's fixed point, the
        prefix from the refined cell backwards)."""
        while True:
            j = self.first_in_queue(queue)
            if j is None:
                return
            new_ids = self._refine(j, queue)
            if j >= prefix_end:
                self.fixed_point(new_ids)
                j = prefix_end - 1
            for l in range(j, -1, -1):
                self.valid_sets(l)

    # -- the goal: V_i^0 must contain π_{I_i} of the initial set -----------------------------

    def covers_goal(self) -> bool:
        """Whether the valid set of position 0 contains :attr:`goal` (closed boxes)."""
        part = self.steps[0]
        valid = part.valid
        if not valid.any():
            return False
        union = BoxUnion(part.lo[valid], part.hi[valid])
        return bool(union.contains(self.goal.lo[None], self.goal.hi[None])[0])

    def _landing(self, j: int, rows) -> tuple:
        """Where the symbols ``rows`` of position ``j`` go: ``(lo, hi)`` ``(E, d)`` over ``I_i``, the box of
        each valid one under its input, and of each invalid one the evaluated box that leaves the
        bounding box of ``V_X^{j+1}`` least (none if it has no bounded box)."""
        part = self.steps[j]
        c = part.cache
        d = part.cell.dim
        if rows.size == 0 or len(c) == 0:
            return np.zeros((0, d)), np.zeros((0, d))
        pos = {int(i): r for r, i in enumerate(part.ids[rows])}
        mine = np.fromiter((pos.get(int(i), -1) for i in c.sym), dtype=np.int64, count=len(c))
        keep = (mine >= 0) & c.ok
        lo, hi, inp, row = c.lo[keep], c.hi[keep], c.inp[keep], mine[keep]
        choice = part.choice[rows][row]
        b_lo, b_hi = self.policy_target(j).bounds
        excess = np.maximum(np.maximum(hi - b_hi, b_lo - lo), 0).max(axis=1)
        excess = np.where(choice >= 0, np.where(inp == choice, -1.0, np.inf), excess)  # a valid symbol: its input
        order = np.lexsort((excess, row))
        first = np.concatenate([[True], row[order][1:] != row[order][:-1]]) if order.size else order.astype(bool)
        best = order[first]
        best = best[np.isfinite(excess[best])]
        return lo[best], hi[best]

    def focused(self, k: int, d_lo, d_hi):
        """``(position, rows)``: the symbols to split so that the valid set of position ``k`` grows where the
        demand ``[d_lo, d_hi]`` (boxes ``(D, d)`` over ``I_i``) is, or ``None`` (the goal of a specification's
        initial set: :meth:`_cover`).

        At ``k``, the invalid symbols meeting the demand and with an evaluated box meeting the bounding box
        of the next valid set (or no bounded box yet) are split if any is split fewer than ``max_depth``
        times. Otherwise the next position must grow: the demand moves on to where those symbols go
        (:meth:`_landing`), and the same is asked there. ``None`` when the demand meets only valid symbols,
        reaches a finite plan's last cell, or goes nowhere."""
        plan, max_depth = self.problem.plan, self.problem.refinement.max_depth
        j = k
        for _ in range(len(plan) + len(plan.cycle)):
            self.stuck_at = j
            part = self.steps[j]
            meets = np.any(np.all((part.lo[:, None, :] <= d_hi[None]) & (part.hi[:, None, :] >= d_lo[None]),
                                  axis=2), axis=1)
            bad = meets & ~part.valid
            if not bad.any():
                return None
            can = bad & (part.level < max_depth) & self._promising(j)
            if can.any():
                return j, can
            nxt = plan.successor(j) if (plan.lasso or j + 1 < len(plan)) else None
            if nxt is None or nxt >= len(self.steps):  # a finite plan's last cell: all of it is valid
                return None
            d_lo, d_hi = self._landing(j, np.flatnonzero(bad))
            if d_lo.shape[0] == 0:
                return None
            j = nxt
        return None

    def _promising(self, j: int) -> np.ndarray:
        """``(N,)`` bool: the symbols of position ``j`` with an evaluated box meeting the bounding box of the
        next valid set, or with no bounded box evaluated yet."""
        part = self.steps[j]
        c = part.cache
        out = np.ones(part.size, dtype=bool)
        if len(c) == 0:
            return out
        b_lo, b_hi = self.policy_target(j).bounds
        order = np.argsort(part.ids)
        pos = np.clip(np.searchsorted(part.ids[order], c.sym), 0, part.size - 1)
        row = np.where(part.ids[order][pos] == c.sym, order[pos], -1)
        keep = (row >= 0) & c.ok
        seen = np.zeros(part.size, dtype=bool)
        seen[row[keep]] = True
        meets = keep & np.all((c.lo <= b_hi) & (c.hi >= b_lo), axis=1)
        hit = np.zeros(part.size, dtype=bool)
        hit[row[meets]] = True
        return hit | ~seen

    def _split_focused(self, j: int, rows):
        """Split the symbols ``rows`` of position ``j`` (a focused refinement); returns the new symbols' ids."""
        self.iteration += 1
        part = self.steps[j]
        new_ids = part.split_invalid(self.problem.refinement.split, None, only=rows)
        part.last_refined = self.iteration
        self.sequence.append(j)
        self._emit(event="refine", k=j, symbols=part.size)
        return new_ids

    def _update(self, j: int, k: int, new_ids=None) -> int:
        """After a refinement at position ``j`` (``new_ids``: the symbols it made): the valid sets from ``j``
        back to ``k`` while they grow (a cycle position: the fixed point, then the prefix); returns the valid
        symbols of ``k``."""
        plan = self.problem.plan
        if plan.lasso and j >= plan.cycle_start:
            self.fixed_point(new_ids)
            j = plan.cycle_start - 1
        for l in range(j, k - 1, -1):  # a valid symbol stays valid: an unchanged count is an unchanged set
            was = int(self.steps[l].valid.sum())
            if self.valid_sets(l) == was and l > k:
                break
        return int(self.steps[k].valid.sum())

    def _cover(self):
        """Refine until ``V_i^0`` contains :attr:`goal` (:meth:`focused` from the goal at position 0);
        returns ``(status, reason)``."""
        while not self.covers_goal():
            found = self.focused(0, self.goal.lo[None], self.goal.hi[None])
            if found is None:
                self.failed_at = 0
                return "failed", (f"step 0: the valid set does not contain the initial set, and no symbol on its way "
                                  f"is left to refine (max_depth {self.problem.refinement.max_depth})")
            self._update(found[0], 0, self._split_focused(*found))
        return "solved", None

    def run(self) -> RefinementResult:
        start = self._start = time.perf_counter()
        try:
            status, reason = self._loop()
            if status == "solved" and self.goal is not None:
                status, reason = self._cover()
            if self.problem.controller.choice == "min_cost":
                self.input_sets()
        except BudgetExhausted as exc:
            status, reason = "failed", f"{exc} (after {len(self.sequence)} refinements)"
            for part in self.steps:  # a fixed point cut short proves nothing of its tentative symbols
                part.choice[part.tentative] = -1
                part.tentative[:] = False
        seconds = time.perf_counter() - start
        result = RefinementResult(
            subsystem=self.subsystem, problem=self.problem, status=status, reason=reason, steps=self.steps,
            refinement_sequence=list(self.sequence), evaluations=self.reach.evaluations,
            cache_hits=self.cache_hits, out_of_domain=self.reach.out_of_domain, seconds=seconds,
            input_sequence=list(self.input_sequence),
            reach_method=self.reach.method.name, fixed_point_passes=self.fixed_point_passes,
            failed_at=self.failed_at if status != "solved" else None,
            stuck_at=self.stuck_at if status != "solved" else None,
            covers_goal=None if self.goal is None else (status == "solved" and self.covers_goal()))
        self._emit(event="done", status=status, reason=reason, seconds=seconds)
        return result


def _among(ids, new_ids: range) -> np.ndarray:
    """``(N,)`` bool: the ids in the range ``new_ids``."""
    return (ids >= new_ids.start) & (ids < new_ids.stop)


def refine(problem, name: str, progress=None, check=None) -> RefinementResult:
    """Run Algorithm 1 for subsystem ``name`` of ``problem`` (``check``: :attr:`Refiner.check`)."""
    return Refiner(problem, problem.subsystem(name), progress=progress, check=check).run()
