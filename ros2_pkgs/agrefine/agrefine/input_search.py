"""Finding a valid input for each symbol of a ``ValidSets`` call, with few reach evaluations.

A pair ``(s, u)`` is valid when ``∅ ≠ π_I(RS^AG2(s, u)) ⊆ V_X^{k+1}``. Three strategies,
one class each, registered by name in :data:`SEARCHES` (``refinement.input_search``):

- :class:`Exhaustive`: evaluate every input of every symbol, in bounded batches (the reference);
- :class:`Ordered`: walk the inputs in the configured order, evaluating only the first one
  not yet ruled out — the choice is exactly "first valid in the configured order";
- :class:`Guided`: evaluate, per symbol, the surviving input whose reach box — predicted by
  a least-squares fit, linear in the symbol's corners and the input, of the step's cached
  boxes — overflows the target's bounding box least; while fewer boxes are cached than
  twice the fit's coefficients, the survivor nearest the centre of the survivors. The
  choice may differ from ``ordered``'s, the valid sets do not.

Ruling out uses monotonicity, the property the operator itself rests on. A reach box
is spanned by two corner trajectories: the ε-upper one starts at the symbol's ε-upper
corner, the ε-lower one at its ε-lower corner, both under ``u_J`` (the foreign inputs at
their extremes). Each is order-preserving in its initial state *and* in ``u_J`` (along
the input signs ``δ``). So if the ε-upper trajectory of ``(s, u)`` ends above the
bounding box of ``V_X^{k+1}`` in some dimension, so does that of every pair ``(s', u')``
of the same step whose ε-upper corner is above ``s``'s and ``u' ≥_δ u``: all those pairs
are invalid. Likewise below, and for the emptiness of ``RS^AG2`` (an observed state
beyond ``σ^{k+1}``). Entries of split parents keep pruning their children. Only
provably invalid pairs are dropped, so the valid sets equal the exhaustive search's.

Operators whose boxes are not spanned by such trajectories (``mixed_monotone``,
``growth_bound``: bounds from Jacobian bounds over a per-box enclosure, which differ from
box to box) declare ``orders_corners = False``; there no pair is ruled out by another's
box, so ``ordered`` evaluates a symbol's inputs in order up to its first valid one and
``guided`` evaluates the predicted best first and stops at any valid one: both still give
the exhaustive search's valid sets (``ordered`` also its choices), with every invalid symbol
costing all its inputs.

Reach boxes are cached per (symbol, input) — they do not depend on the target — and a
later check against a grown target reuses them (counted as cache hits, not evaluations).
"""
from __future__ import annotations

import numpy as np

from .errors import ProblemError
from .input_grid import ProductGrid, product_axes
from .obligations import reach_ag2

__all__ = ["ReachCache", "InputSearch", "Exhaustive", "Ordered", "Guided", "PerDimension", "SEARCHES",
           "all_valid_inputs"]


class ReachCache:
    """Evaluated pairs of one plan step: symbol id, its signed corners, input index, boxes.

    ``z_up``/``z_low`` are the symbol's ε-upper/ε-lower corners in signed coordinates
    (``ε x``, so the order is componentwise); ``lo``/``hi`` the clipped ``π_I(RS^AG2)``,
    ``raw_lo``/``raw_hi`` the unclipped ``π_I(RS^AG1)``.
    """

    FIELDS = ("sym", "z_up", "z_low", "inp", "lo", "hi", "raw_lo", "raw_hi", "empty")

    def __init__(self, d: int):
        self.sym = np.zeros(0, dtype=np.int64)
        self.inp = np.zeros(0, dtype=np.int64)
        self.empty = np.zeros(0, dtype=bool)
        for name in ("z_up", "z_low", "lo", "hi", "raw_lo", "raw_hi"):
            setattr(self, name, np.zeros((0, d)))

    def add(self, **fields):
        for name in self.FIELDS:
            setattr(self, name, np.concatenate([getattr(self, name), fields[name]]))

    def __len__(self):
        return self.sym.size


def _signed_corners(lo, hi, eps):
    """ε-upper and ε-lower corners in signed coordinates ``ε x``: ``(z_up, z_low)``."""
    pos = eps > 0
    return np.where(pos, hi, -lo), np.where(pos, lo, -hi)


def _failures(c, target, b_lo, b_hi, eps, nxt_lo, nxt_hi, obs):
    """Per cache entry: valid, and the four monotone failure kinds (see module docstring).

    ``up_high``: ε-upper trajectory ends ε-above the bounding box (or σ^{k+1}); ``low_low``:
    ε-lower trajectory ends ε-below it; ``low_high``: ε-lower trajectory ε-above σ^{k+1}
    in an observed dimension (empty RS^AG2); ``up_low``: ε-upper ε-below σ^{k+1} there.
    """
    valid = ~c.empty & target.contains(c.lo, c.hi)
    pos = eps > 0
    finite = np.all(np.isfinite(c.raw_lo) & np.isfinite(c.raw_hi), axis=1) & ~valid
    # Clipped box against the bounding box of the target.
    above, below = c.hi > b_hi, c.lo < b_lo
    up_high = np.any(np.where(pos, above, below), axis=1)
    low_low = np.any(np.where(pos, below, above), axis=1)
    # Raw box against σ^{k+1} in the observed dimensions (emptiness of RS^AG2).
    raw_above, raw_below = (c.raw_lo > nxt_hi) & obs, (c.raw_hi < nxt_lo) & obs
    low_high = np.any(np.where(pos, raw_above, raw_below), axis=1)
    up_low = np.any(np.where(pos, raw_below, raw_above), axis=1)
    return valid, up_high & finite, low_low & finite, low_high & finite, up_low & finite


class _Pairs:
    """The pairs (symbol of ``todo``, input) of one search at plan step ``part.k``, and what is
    known of them: ``alive`` (not ruled out), ``known_valid``, ``evaluated``, all ``(t, m)``."""

    def __init__(self, reach, plan, part, todo, target, prune: bool, budget):
        sub = reach.sub
        self.reach, self.part, self.todo, self.target = reach, part, todo, target
        self.cell, self.next_cell = plan[part.k], plan[part.k + 1]
        self.cache, self.prune, self.budget = part.cache, prune, budget
        self.inputs = part.inputs  # the step's input values (the subsystem's grid, or refined)
        m, t = self.inputs.shape[0], todo.size
        d = part.cell.dim
        self.b_lo, self.b_hi = target.lo.min(axis=0), target.hi.max(axis=0)
        self.nxt = self.next_cell.project(sub.modelled)
        self.obs = np.zeros(d, dtype=bool)
        self.obs[sub.observed_in_modelled] = True
        self.eps_i = reach.eps[sub.modelled]  # the state signs the operator uses
        self.signed_u = self.inputs * reach.delta[sub.inputs]  # the lattice in δ-signed coordinates
        self.z_up, self.z_low = _signed_corners(part.lo[todo], part.hi[todo], self.eps_i)
        self.ids = part.ids[todo]
        self._order = np.argsort(self.ids, kind="stable")
        self._sorted_ids = self.ids[self._order]
        self.alive = np.ones((t, m), dtype=bool)
        self.known_valid = np.zeros((t, m), dtype=bool)
        self.evaluated = np.zeros((t, m), dtype=bool)
        # Entries per chunk of the pruning step, so that (entries x inputs x |J|) stays ~8M.
        self.chunk = max(1, 8_000_000 // max(1, m * self.signed_u.shape[1] + t * d))

    def row_of(self, sym):
        """Row in ``todo`` of each symbol id (``-1``: not a symbol being searched)."""
        sorted_ids = self._sorted_ids
        pos = np.clip(np.searchsorted(sorted_ids, sym), 0, max(sorted_ids.size - 1, 0))
        return np.where(sorted_ids[pos] == sym, self._order[pos], -1)

    def absorb(self, c):
        """Apply the verdicts of cache entries ``c`` (a ReachCache or a view of one)."""
        alive, known_valid = self.alive, self.known_valid
        valid, up_high, low_low, low_high, up_low = _failures(c, self.target, self.b_lo, self.b_hi, self.eps_i,
                                                              self.nxt.lo, self.nxt.hi, self.obs)
        own = self.row_of(c.sym)
        mine = own >= 0
        known_valid[own[mine & valid], c.inp[mine & valid]] = True
        alive[own[mine & ~valid], c.inp[mine & ~valid]] = False
        if not self.prune:
            return
        kill = np.zeros(alive.shape, dtype=bool)
        signed_u, chunk = self.signed_u, self.chunk
        # (flag, which corner, corner direction, input direction): kill every (row, input)
        # whose corner and input are both beyond the entry's in that direction.
        for flag, z_rows, z_entry, up in ((up_high, self.z_up, c.z_up, True), (low_low, self.z_low, c.z_low, False),
                                          (low_high, self.z_low, c.z_low, True), (up_low, self.z_up, c.z_up, False)):
            for start in range(0, int(flag.sum()), chunk):
                e = np.flatnonzero(flag)[start:start + chunk]
                if up:
                    rows = np.all(z_rows[None, :, :] >= z_entry[e][:, None, :], axis=2)  # (E, t)
                    cols = np.all(signed_u[None, :, :] >= signed_u[c.inp[e]][:, None, :], axis=2)  # (E, m)
                else:
                    rows = np.all(z_rows[None, :, :] <= z_entry[e][:, None, :], axis=2)
                    cols = np.all(signed_u[None, :, :] <= signed_u[c.inp[e]][:, None, :], axis=2)
                kill |= (rows.T.astype(np.float32) @ cols.astype(np.float32)) > 0
        alive[:] = alive & (~kill | known_valid)

    def reuse(self, cache) -> int:
        """Take what the step's cache knows: own entries decide, all (parents, siblings) prune.
        Returns the cache hits (entries of symbols being searched)."""
        if not len(cache):
            return 0
        mine = np.isin(cache.sym, self.ids)
        self.evaluated[self.row_of(cache.sym[mine]), cache.inp[mine]] = True
        self.absorb(cache)
        return int(mine.sum())

    def evaluate(self, rows, inp):
        """Evaluate the pairs ``(todo[rows], inp)``; cache and absorb their boxes."""
        part, sub = self.part, self.reach.sub
        sym = self.todo[rows]
        lo, hi = self.reach(self.cell, part.lo[sym], part.hi[sym], self.inputs[inp])
        lo2, hi2, empty = reach_ag2(sub, self.next_cell, lo, hi)
        new = ReachCache(part.cell.dim)
        new.add(sym=part.ids[sym], z_up=self.z_up[rows], z_low=self.z_low[rows], inp=inp, lo=lo2, hi=hi2,
                raw_lo=lo[:, sub.modelled], raw_hi=hi[:, sub.modelled], empty=empty)
        self.cache.add(**{name: getattr(new, name) for name in ReachCache.FIELDS})
        self.evaluated[rows, inp] = True
        self.absorb(new)
        if self.budget is not None:
            self.budget()


class InputSearch:
    """Base of the strategies: made once per subsystem, called once per ``ValidSets`` step.

    reach: the subsystem's ``RS^AG1`` operator (:class:`~agrefine.ag1.AG1Reach`, which counts
    the evaluations); plan: ``σ^0 … σ^r``; ``budget()`` is called after every batch of
    evaluations (it may raise to stop the search). A strategy says which symbols are
    decided (:meth:`decide`) and which input to evaluate next for the others (:meth:`pick`).
    """

    #: Cache entries rule out the pairs beyond them (monotonicity), if the operator's method
    #: ``orders_corners``.
    prune = True

    def __init__(self, reach, plan, budget=None):
        self.reach, self.plan, self.budget = reach, plan, budget

    def __call__(self, part, todo, target):
        """Choose an input for the symbols ``todo`` (indices into ``part``) of plan step ``part.k``
        (``target``: ``V_X^{k+1}``; the step's ``part.cache`` is read and grown).

        Returns ``(choice (len(todo),) input index or -1, cache_hits)``.
        """
        if todo.size == 0 or target.empty:
            return np.full(todo.size, -1, dtype=int), 0  # nothing can be inside an empty target
        prune = self.prune and self.reach.method.orders_corners
        pairs = _Pairs(self.reach, self.plan, part, todo, target, prune, self.budget)
        hits = pairs.reuse(part.cache)
        return self.choose(pairs), hits

    def choose(self, pairs):
        """Evaluate one input per undecided symbol until every symbol is decided."""
        t = pairs.todo.size
        choice = np.full(t, -1, dtype=int)
        undecided = np.ones(t, dtype=bool)
        while True:
            decided, picked = self.decide(pairs)
            done = undecided & decided
            choice[done] = picked[done]
            undecided &= ~done
            rows = np.flatnonzero(undecided)
            if rows.size == 0:
                return choice
            pairs.evaluate(rows, self.pick(pairs, rows))

    def decide(self, pairs):
        """``(decided (t,), choice (t,))``: the symbols whose choice is final now, and it."""
        raise NotImplementedError

    def pick(self, pairs, rows):
        """The input to evaluate next for each undecided row ``rows``."""
        raise NotImplementedError


class Exhaustive(InputSearch):
    """Every input of every symbol evaluated (the reference); the first valid one in order."""

    prune = False

    def choose(self, pairs):
        rows, inp = np.nonzero(~pairs.evaluated)
        step = max(1, 2_000_000 // max(1, self.reach.sub.n))  # bounded memory; the budget is checked per chunk
        for start in range(0, rows.size, step):
            pairs.evaluate(rows[start:start + step], inp[start:start + step])
        kv = pairs.known_valid
        return np.where(kv.any(axis=1), kv.argmax(axis=1), -1)


class Ordered(InputSearch):
    """The first surviving input in the configured order; decided once it is known valid."""

    def decide(self, pairs):
        alive = pairs.alive
        first = np.where(alive.any(axis=1), alive.argmax(axis=1), -1)
        return (first < 0) | pairs.known_valid[np.arange(first.size), np.maximum(first, 0)], first

    def pick(self, pairs, rows):
        return pairs.alive[rows].argmax(axis=1)


class Guided(InputSearch):
    """The surviving input predicted to fit best (:func:`_guess`); decided once any is known valid."""

    def decide(self, pairs):
        kv = pairs.known_valid
        anyv = kv.any(axis=1)
        return anyv | ~pairs.alive.any(axis=1), np.where(anyv, kv.argmax(axis=1), -1)

    def pick(self, pairs, rows):
        inputs = pairs.inputs
        span = np.ptp(inputs, axis=0)
        unit = (inputs - inputs.min(axis=0)) / np.where(span > 0, span, 1.0)  # the lattice in [0, 1]
        return _guess(pairs.cache, pairs.z_up[rows], pairs.z_low[rows], pairs.alive[rows], inputs, unit,
                      pairs.b_lo, pairs.b_hi)


def _guess(cache, z_up, z_low, alive, inputs, unit, b_lo, b_hi):
    """Guided choice: the surviving input whose box, predicted by a linear fit of the step's
    cached boxes on (symbol, input), overflows the target's bounding box least; with too
    few cached boxes, the survivor nearest the centre of the survivors."""
    ok = np.all(np.isfinite(cache.lo) & np.isfinite(cache.hi), axis=1) & ~cache.empty
    feats = lambda z_up, z_low, u: np.concatenate([np.ones((len(u), 1)), z_up, z_low, u], axis=1)
    nfeat = 1 + 2 * z_up.shape[1] + inputs.shape[1]
    if ok.sum() >= 2 * nfeat:
        x = feats(cache.z_up[ok], cache.z_low[ok], inputs[cache.inp[ok]])
        coef, *_ = np.linalg.lstsq(x, np.concatenate([cache.lo[ok], cache.hi[ok]], axis=1), rcond=None)
        s, m = len(z_up), inputs.shape[0]
        xq = feats(np.repeat(z_up, m, axis=0), np.repeat(z_low, m, axis=0), np.tile(inputs, (s, 1)))
        pred = (xq @ coef).reshape(s, m, -1)
        d = b_lo.size
        over = np.maximum(pred[:, :, d:] - b_hi, b_lo - pred[:, :, :d]).max(axis=2)
        return np.where(alive, over, np.inf).argmin(axis=1)
    centre = (alive[:, :, None] * unit[None]).sum(axis=1) / alive.sum(axis=1)[:, None]
    dist = np.where(alive, ((unit[None] - centre[:, None, :]) ** 2).sum(axis=2), np.inf)
    return dist.argmin(axis=1)


def all_valid_inputs(reach, plan, part, rows, target, budget=None):
    """Every valid input of the symbols ``rows`` of plan step ``part.k`` (``controller.choice: min_cost``).

    The step's cache decides what it knows and prunes (monotonicity); every surviving pair is
    then evaluated, one per symbol per round in the step's input order, each round's boxes
    pruning the next. Only provably invalid pairs are skipped, so the result is the exact
    set ``{u : ∅ ≠ π_I(RS^AG2(s, u)) ⊆ V_X^{k+1}}`` of each symbol.

    Returns ``(valid (len(rows), M) bool, cache_hits)``.
    """
    if rows.size == 0 or target.empty:
        return np.zeros((rows.size, part.inputs.shape[0]), dtype=bool), 0
    pairs = _Pairs(reach, plan, part, rows, target, True, budget)
    hits = pairs.reuse(part.cache)
    while True:
        todo = pairs.alive & ~pairs.evaluated
        undecided = np.flatnonzero(todo.any(axis=1))
        if undecided.size == 0:
            return pairs.known_valid.copy(), hits
        pairs.evaluate(undecided, todo[undecided].argmax(axis=1))


class PerDimension(InputSearch):
    """Per input dimension, never enumerating the grid: work per symbol grows with ``Σ|U_j|``, not ``Π|U_j|``.

    The step's inputs must be a product ``U_1 × … × U_J`` in grid order (a
    :class:`~agrefine.input_grid.ProductGrid`, or an array that is one). In δ-signed input and
    ε-signed state coordinates both corners of a reach box are nondecreasing in every
    input (the property :class:`Guided`'s pruning rests on), so ``{u : upper corner ≤ the
    target's bounding box}`` is a down-set and ``{u : lower corner ≥ it}`` an up-set. Per symbol:

    1. the two extreme inputs (2 evaluations): if the upper corner under the least input is
       above the bounding box, or the lower corner under the greatest is below it, every
       input is invalid (a proof); if one extreme is valid, it is chosen;
    2. a Newton step on the box centre, with the sensitivity matrix of the step
       (``∂ centre / ∂ u_j`` by finite differences on the plan cell, ``J + 1`` evaluations once
       per step), each row rescaled by the symbol's own change between the extremes, aimed at
       the centre of the target box nearest to the predicted box that is wide enough for it;
       rounded to the grid per dimension;
    3. while that point repeats or fails: the one-step move along one ``u_j`` predicted to
       overflow the aimed box least, skipping inputs beyond a failed one (dominance: above an
       input whose upper corner is too high, below one whose lower corner is too low), at most
       :attr:`rounds` evaluations.

    A symbol whose box is wider than every target box in some controlled dimension under
    both extremes gets only the Newton step (its box, centred, tells ``split_dims: overshoot``
    which dimensions are too wide). Every returned input was evaluated and its box
    checked by the exact containment test, so the search is sound; it may miss a valid
    input the exhaustive search finds (:func:`~agrefine.input_search.all_valid_inputs`
    measures how often). Operators that do not order their corners (``orders_corners``
    false) are refused: the extremes would prove nothing.
    """

    #: Evaluations per symbol after the extremes.
    rounds = 8

    def __init__(self, reach, plan, budget=None):
        super().__init__(reach, plan, budget)
        self._model = {}  # plan step -> its linear model (:meth:`model`)

    def __call__(self, part, todo, target):
        if todo.size == 0 or target.empty:
            return np.full(todo.size, -1, dtype=int), 0
        if not self.reach.method.orders_corners:
            raise ProblemError(f"refinement.input_search per_dimension: needs a reach method whose corners are "
                               f"ordered (monotone), not {self.reach.method.name}")
        axes = product_axes(part.inputs)
        if axes is None:
            raise ProblemError("refinement.input_search per_dimension: needs the input values as a product grid in "
                               "grid order (input_order grid or reverse, no refine_inputs)")
        run = _PerDimensionRun(self, part, todo, target, ProductGrid(axes))
        return run.search(), run.hits

    def model(self, run):
        """The step's linear model of the ε-signed box centre, by finite differences at the plan cell's
        centre (``1 + d + J`` evaluations, once per step): ``(c0 (d,), m0 (d,), v0 (J,), G (d, d), S (d, J))``,
        centre ≈ ``c0 + G (m - m0) + S (v - v0)`` for a symbol of ε-signed centre ``m`` under δ-signed input ``v``."""
        k = run.part.k
        if k not in self._model:
            cell, d, nj = run.part.cell, run.part.cell.dim, run.sizes.size
            a0 = np.array([(n - 1) // 2 for n in run.sizes])
            probes = np.repeat(a0[None], 1 + d + nj, axis=0)
            x = np.repeat(((cell.lo + cell.hi) / 2)[None], 1 + d + nj, axis=0)
            h = (cell.hi - cell.lo) / 4
            x[1 + np.arange(d), np.arange(d)] += h
            for j, n in enumerate(run.sizes):
                probes[1 + d + j, j] = a0[j] + 1 if a0[j] + 1 < n else a0[j] - 1
            lo, hi = self.reach(run.cell, x, x, run.input_values(probes))
            lo, hi = lo[:, run.sub.modelled], hi[:, run.sub.modelled]
            centre = run.eps * (lo + hi) / 2
            dv = (run.signed_value(probes[1 + d:]) - run.signed_value(a0[None]))[np.arange(nj), np.arange(nj)]
            g = (centre[1:1 + d] - centre[0]).T / (run.eps * h)[None, :]
            sens = (centre[1 + d:] - centre[0]).T / np.where(dv != 0, dv, 1.0)[None, :]
            finite = lambda m: np.where(np.isfinite(m), m, 0.0)
            self._model[k] = (finite(centre[0]), run.eps * (cell.lo + cell.hi) / 2, run.signed_value(a0[None])[0],
                              finite(g), finite(sens))
            if self.budget is not None:
                self.budget()
        return self._model[k]


class _PerDimensionRun:
    """One :class:`PerDimension` call: the symbols ``todo`` of step ``part.k`` against ``target``."""

    def __init__(self, search, part, todo, target, grid):
        reach = search.reach
        self.search_, self.part, self.todo, self.target, self.grid = search, part, todo, target, grid
        self.reach, self.sub = reach, reach.sub
        self.cell, self.next_cell = search.plan[part.k], search.plan[part.k + 1]
        self.eps = reach.eps[self.sub.modelled].astype(float)
        delta = reach.delta[self.sub.inputs].astype(float)
        self.sizes = grid.sizes
        # Per dimension: grid index of the a-th smallest δ-signed value, and those values.
        self.order = [np.argsort(dl * ax, kind="stable") for dl, ax in zip(delta, grid.axes)]
        self.svals = [(dl * ax)[o] for dl, ax, o in zip(delta, grid.axes, self.order)]
        self.controlled = np.isin(self.sub.modelled, self.sub.controlled)
        self.obs = ~self.controlled
        nxt = self.next_cell.project(self.sub.modelled)
        self.n_lo, self.n_hi = self._signed(nxt.lo, nxt.hi)
        self.t_lo, self.t_hi = self._signed(target.lo, target.hi)  # (B, d) the target's boxes
        self.b_lo, self.b_hi = self.t_lo.min(axis=0), self.t_hi.max(axis=0)
        self.hits = 0
        c = part.cache
        mine = np.isin(c.sym, part.ids[todo])
        self.known = {(int(s), int(i)): e for s, i, e in zip(c.sym[mine], c.inp[mine], np.flatnonzero(mine))}

    def _signed(self, lo, hi):
        pos = self.eps > 0
        return np.where(pos, lo, -hi), np.where(pos, hi, -lo)

    def input_values(self, a):
        """Input values ``(R, J)`` of δ-signed indices ``a (R, J)``."""
        return self.grid.values(self.grid_index(a))

    def grid_index(self, a):
        return np.stack([self.order[j][a[:, j]] for j in range(a.shape[1])], axis=1)

    def signed_value(self, a):
        return np.stack([self.svals[j][a[:, j]] for j in range(a.shape[1])], axis=1)

    def evaluate(self, rows, a):
        """Boxes of the pairs ``(todo[rows], a)`` (cached or evaluated): ``(valid, z_lo, z_hi, high, low,
        finite)``, the clipped box ε-signed; ``high``/``low``: a failure that every greater/lesser input
        shares (monotonicity), meaningful where ``finite``."""
        part, sub = self.part, self.sub
        sym = self.todo[rows]
        ids, flat = part.ids[sym], self.grid.flat(self.grid_index(a))
        entry = np.array([self.known.get((int(s), int(f)), -1) for s, f in zip(ids, flat)], dtype=np.int64)
        miss = np.flatnonzero(entry < 0)
        self.hits += int(entry.size - miss.size)
        if miss.size:
            ms = sym[miss]
            lo, hi = self.reach(self.cell, part.lo[ms], part.hi[ms], self.input_values(a[miss]))
            lo2, hi2, empty = reach_ag2(sub, self.next_cell, lo, hi)
            z_up, z_low = _signed_corners(part.lo[ms], part.hi[ms], self.eps)
            start = len(part.cache)
            part.cache.add(sym=ids[miss], z_up=z_up, z_low=z_low, inp=flat[miss], lo=lo2, hi=hi2,
                           raw_lo=lo[:, sub.modelled], raw_hi=hi[:, sub.modelled], empty=empty)
            entry[miss] = start + np.arange(miss.size)
            for s, f, e in zip(ids[miss], flat[miss], entry[miss]):
                self.known[(int(s), int(f))] = int(e)
            if self.search_.budget is not None:
                self.search_.budget()
        c = part.cache
        lo, hi, raw_lo, raw_hi, empty = c.lo[entry], c.hi[entry], c.raw_lo[entry], c.raw_hi[entry], c.empty[entry]
        valid = ~empty & self.target.contains(lo, hi)
        z_lo, z_hi = self._signed(lo, hi)
        r_lo, r_hi = self._signed(raw_lo, raw_hi)
        finite = np.all(np.isfinite(raw_lo) & np.isfinite(raw_hi), axis=1) & ~valid
        high = np.any(z_hi > self.b_hi, axis=1) | np.any((r_lo > self.n_hi) & self.obs, axis=1)
        low = np.any(z_lo < self.b_lo, axis=1) | np.any((r_hi < self.n_lo) & self.obs, axis=1)
        return valid, z_lo, z_hi, high & finite, low & finite, finite

    def search(self):
        t, nj = self.todo.size, self.sizes.size
        choice = np.full(t, -1, dtype=int)
        c = self.controlled
        c0, m0, v0, g, sens = self.search_.model(self)
        g, sens = g[c], sens[c]  # (dc, d), (dc, J)
        drives = np.argmax(np.abs(sens), axis=0)  # (J,) the controlled state each input drives most
        # Newton step from the model towards the centre of the target's bounding box.
        z_up, z_low = _signed_corners(self.part.lo[self.todo], self.part.hi[self.todo], self.eps)
        centre = c0[c] + ((z_up + z_low) / 2 - m0) @ g.T
        need = (self.b_lo[c] + self.b_hi[c]) / 2 - centre
        a = self._nearest(v0[None] + np.linalg.lstsq(sens, need.T, rcond=None)[0].T)
        rows = np.arange(t)
        lo_j, hi_j = np.zeros_like(a), np.repeat((self.sizes - 1)[None], t, axis=0)  # per input: indices open
        for round_ in range(self.search_.rounds):
            valid, z_lo, z_hi = self.evaluate(rows, a)[:3]
            self._take(choice, rows, a, valid)
            keep = ~valid
            if round_ == 0:  # aim at the target box nearest to the first box that is wide enough for it
                aim_lo, aim_hi = self._aim(z_lo, z_hi)
            rows, a, lo_j, hi_j, z_lo, z_hi = (x[keep] for x in (rows, a, lo_j, hi_j, z_lo, z_hi))
            aim_lo, aim_hi = aim_lo[keep], aim_hi[keep]
            if rows.size == 0:
                break
            # Per input j, the state it drives against the aimed box: too high -> only smaller u_j,
            # too low -> only greater, inside (or wider than the box: no u_j helps) -> keep u_j.
            zl, zh = z_lo[:, c][:, drives], z_hi[:, c][:, drives]
            al, ah = aim_lo[:, drives], aim_hi[:, drives]
            high, low = (zh > ah) & (zl >= al), (zl < al) & (zh <= ah)
            hi_j = np.where(high, a - 1, hi_j)
            lo_j = np.where(low, a + 1, lo_j)
            gain = sens[drives, np.arange(nj)][None]
            shift = ((al + ah) - (zl + zh)) / 2 / np.where(gain > 1e-12, gain, np.inf)
            v = self.signed_value(a)
            target_idx = self._nearest(v + shift)
            nxt = np.where(high | low, np.clip(target_idx, lo_j, hi_j), a)
            nxt = np.where((lo_j > hi_j) | (high & (nxt >= a)) | (low & (nxt <= a)), a, nxt)  # exhausted: stays
            moved = np.any(nxt != a, axis=1)
            rows, a, lo_j, hi_j = rows[moved], nxt[moved], lo_j[moved], hi_j[moved]
            aim_lo, aim_hi = aim_lo[moved], aim_hi[moved]
            if rows.size == 0:
                break
        return choice

    def _take(self, choice, rows, a, valid):
        """Record input ``a`` (δ-signed indices) as the choice of the rows ``rows`` where ``valid``."""
        if valid.any():
            choice[rows[valid]] = self.grid.flat(self.grid_index(a[valid]))

    def _nearest(self, v):
        """The δ-signed grid indices ``(R, J)`` nearest to δ-signed values ``v (R, J)``."""
        return np.stack([np.abs(self.svals[j][None, :] - v[:, j:j + 1]).argmin(axis=1)
                         for j in range(v.shape[1])], axis=1)

    def _aim(self, z_lo, z_hi):
        """Per box ``(R, d)`` (ε-signed), the target box to aim at: of those at least as wide in every
        controlled dimension (else all), the one needing the least shift. Returns ``(lo, hi) (R, dc)``."""
        c = self.controlled
        t_lo, t_hi = self.t_lo[:, c], self.t_hi[:, c]
        width = (z_hi - z_lo)[:, c]
        fits = np.all((t_hi - t_lo)[None] >= width[:, None, :] - 1e-12, axis=2)  # (R, B)
        fits[~fits.any(axis=1)] = True
        centre = (z_lo + z_hi)[:, c] / 2
        shift = np.abs((t_lo + t_hi)[None] / 2 - centre[:, None, :]).max(axis=2)  # (R, B)
        b = np.where(fits, shift, np.inf).argmin(axis=1)
        return t_lo[b], t_hi[b]


#: ``refinement.input_search`` -> strategy.
SEARCHES = {"exhaustive": Exhaustive, "ordered": Ordered, "guided": Guided, "per_dimension": PerDimension}
