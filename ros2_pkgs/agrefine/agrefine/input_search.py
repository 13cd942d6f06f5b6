"""Finding a valid input for each symbol of a ``ValidSets`` call, with few reach evaluations.

A pair ``(s, u)`` is valid when ``∅ ≠ π_I(RS^AG2(s, u)) ⊆ V_X^{k+1}``. Three strategies,
one class each, registered by name in :data:`SEARCHES` (``refinement.input_search``), and a
fourth for input grids too large to enumerate, :class:`~agrefine.per_dimension.PerDimension`:

- :class:`Exhaustive`: evaluate every input of every symbol, in bounded batches (the reference);
- :class:`Ordered`: walk the inputs in the configured order, evaluating only the first one
  not yet ruled out — the choice is exactly "first valid in the configured order";
- :class:`Guided`: evaluate, per symbol, the surviving input whose reach box — predicted by
  a least-squares fit, linear in the symbol's corners and the input, of the step's cached
  boxes — overflows the target's bounding box least; while fewer boxes are cached than
  twice the fit's coefficients, the survivor nearest the centre of the survivors. The
  choice may differ from ``ordered``'s, the valid sets do not;
- :class:`~agrefine.aimed_search.Aimed`: ``guided`` with the fit over the boxes of every plan
  step searched so far, and, for a symbol predicted invalid under every surviving input,
  the input whose predicted failures rule out the most survivors (a proof aimed at
  invalidity). Again only the evaluation order differs: the valid sets are the exhaustive
  search's.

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
later check against a grown target reuses them (counted as cache hits, not evaluations;
:class:`~agrefine.reach_cache.ReachCache`).
"""
from __future__ import annotations

import numpy as np

from .input_pairs import Pairs
from .reach_cache import ReachCache

__all__ = ["ReachCache", "InputSearch", "Exhaustive", "Ordered", "Guided", "PerDimension", "SEARCHES",
           "all_valid_inputs"]


class InputSearch:
    """Base of the strategies: made once per subsystem, called once per ``ValidSets`` step.

    reach: the subsystem's ``RS^AG1`` operator (:class:`~agrefine.ag1.AG1Reach`, which counts
    the evaluations); plan: ``σ^0 … σ^r``; ``budget()`` is called after every batch of
    evaluations (it may raise to stop the search). A strategy says which symbols are
    decided (:meth:`decide`; :meth:`Guided.choose` inlines it) and which input to evaluate next
    for the others (:meth:`pick`).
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
        pairs = Pairs(self.reach, self.plan, part, todo, target, prune, self.budget)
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
            rows = undecided.nonzero()[0]
            if rows.size == 0:
                return choice
            pairs.evaluate(rows, self.pick(pairs, rows), distinct=True)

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
    """The surviving input predicted to fit best (:func:`_guess`); decided once any is known valid
    (the first in input order), or when none survives."""

    def choose(self, pairs):
        """:meth:`InputSearch.choose` with the decision inlined: a decided symbol stays decided (known
        valid pairs stay valid, ruled out ones stay out), so only the undecided rows are read, up to 4
        of them in plain Python (the same tests: any known valid, its first; any alive)."""
        try:
            return self._choose(pairs)
        finally:
            self._units = None  # the search's state (the fit's query features) goes with it

    def _choose(self, pairs):
        t = pairs.todo.size
        choice = np.full(t, -1, dtype=int)
        rows = np.arange(t)
        while True:
            if rows.size <= 4:
                left = []
                for r in rows.tolist():
                    kv = pairs.known_valid[r].tolist()
                    if True in kv:
                        choice[r] = kv.index(True)
                    elif True in pairs.alive[r].tolist():
                        left.append(r)
                if not left:
                    return choice
                if len(left) < rows.size:
                    rows = np.array(left, dtype=rows.dtype)
            else:
                kv = pairs.known_valid if rows.size == t else pairs.known_valid[rows]
                anyv = kv.any(axis=1)
                decided = anyv | ~(pairs.alive if rows.size == t else pairs.alive[rows]).any(axis=1)
                if decided.any():
                    choice[rows[decided]] = np.where(anyv, kv.argmax(axis=1), -1)[decided]
                    rows = rows[~decided]
                    if rows.size == 0:
                        return choice
            pairs.evaluate(rows, self.pick(pairs, rows), distinct=True)

    _units = None  # (pairs, _guess's state): the last search's
    _lattices = None  # the inputs (shape, bytes) -> (unit (m, nu), its rows as tuples, centre memo)

    def pick(self, pairs, rows):
        if self._units is None or self._units[0] is not pairs:
            if (self._lattices is None or len(self._lattices) > 64
                    or sum(len(v[2]) for v in self._lattices.values()) > 8192):  # bounded memory
                self._lattices = {}
            inputs = pairs.inputs
            key = (inputs.dtype.str, inputs.shape, inputs.tobytes())
            if key not in self._lattices:
                span = np.ptp(inputs, axis=0)
                unit = (inputs - inputs.min(axis=0)) / np.where(span > 0, span, 1.0)  # the lattice in [0, 1]
                self._lattices[key] = (unit, [tuple(u) for u in unit.tolist()], {})
            unit, units, memo = self._lattices[key]
            if pairs.unit is None:
                pairs.unit = unit  # (shared by the searches of these inputs: read only)
            self._units = (pairs, {"units": units, "memo": memo, "xq": None})
        return _guess(pairs, slice(None) if rows.size == pairs.todo.size else rows, self._units[1])


def _guess(pairs, rows, state):
    """Guided choice for the rows ``rows`` (indices, or a slice) of ``pairs``: the surviving input
    whose box, predicted by a linear fit of the step's cached boxes on (symbol, input), overflows
    the target's bounding box least; with too few cached boxes, the survivor nearest the centre of
    the survivors (inputs scaled into [0, 1], ``pairs.unit``; :func:`_centre_pick`).

    state: the search's ``{"units": pairs.unit's rows as tuples, "memo": {alive row: centre pick}
    of this lattice (the same survivors, the same pick; ~60 % of a building8 solve's recur),
    "xq": the fit's query features of every row, once built}``."""
    cache, inputs, alive = pairs.cache, pairs.inputs, pairs.alive[rows]
    ok = cache.ok
    d = pairs.b_lo.size
    m, nu = inputs.shape
    nfeat = 1 + 2 * d + nu
    if np.count_nonzero(ok) >= 2 * nfeat:
        x = np.concatenate([np.ones((ok.size, 1)), cache.z_up, cache.z_low, inputs[cache.inp]], axis=1)[ok]
        coef = lstsq(x, np.concatenate([cache.lo, cache.hi], axis=1)[ok])  # x: [1, z_up, z_low, u] of the bounded boxes
        if state["xq"] is None:
            t = pairs.todo.size
            xq = state["xq"] = np.empty((t, m, nfeat))  # row i m + j: symbol i under input j
            xq[:, :, 0] = 1.0
            xq[:, :, 1:1 + d], xq[:, :, 1 + d:1 + 2 * d] = pairs.z_up[:, None], pairs.z_low[:, None]
            xq[:, :, 1 + 2 * d:] = inputs
        xq = state["xq"][rows]  # the same features (a copy for index rows): the same product
        s = alive.shape[0]
        pred = (xq.reshape(s * m, nfeat) @ coef).reshape(s, m, -1)
        over = np.maximum(pred[:, :, d:] - pairs.b_hi, pairs.b_lo - pred[:, :, :d])
        if d <= 4:  # the maximum over the dimensions, pairwise (exact, NaN kept): numpy's reduction
            worst = over[:, :, 0]  # over so short an axis costs 2-14x more (1-16 symbols of 81 inputs)
            for j in range(1, d):
                worst = np.maximum(worst, over[:, :, j])
        else:
            worst = over.max(axis=2)
        return np.where(alive, worst, np.inf).argmin(axis=1)
    if alive.size <= 128 and _sequential(m, nu):  # beyond ~100 pairs numpy is faster
        picks, memo = [], state["memo"]
        for row in alive.tolist():
            key = tuple(row)
            j = memo.get(key)
            if j is None:
                j = memo[key] = _centre_pick(row, state["units"])
            picks.append(j)
        return np.array(picks, dtype=np.intp)
    unit = pairs.unit
    centre = (alive[:, :, None] * unit[None]).sum(axis=1) / alive.sum(axis=1)[:, None]
    dist = np.where(alive, ((unit[None] - centre[:, None, :]) ** 2).sum(axis=2), np.inf)
    return dist.argmin(axis=1)


def _sequential(m: int, nu: int) -> bool:
    """Numpy sums the centre rule of ``m`` inputs of width ``nu`` in the order :func:`_centre_pick` does."""
    return 1 < nu < 8 or (nu == 1 and m < 8)


def _centre_pick(alive, unit) -> int:
    """The centre rule of :func:`_guess` for one symbol in plain Python: ``alive`` (m bools), ``unit``
    (m tuples of ``nu`` floats, the inputs in [0, 1]); the index of the survivor nearest the mean of
    the survivors (the first of equals; 0 if none survives).

    The floating-point operations and their order are numpy's in :func:`_guess`'s vectorised rule,
    valid where that one sums sequentially: ``(alive[:, :, None] * unit[None]).sum(axis=1)`` runs
    the input axis as the outer loop (elementwise adds, the first input first) when ``nu > 1`` —
    with ``nu == 1`` it is the inner loop and numpy sums pairwise, sequentially only below 8
    inputs — and adding the dead inputs' zeros to a sum of values ≥ 0 changes no bit; each
    distance is summed over ``nu < 8`` coordinates, sequentially from 0
    (``tests/agrefine/test_input_search.py`` checks both against numpy).
    """
    where = [j for j, a in enumerate(alive) if a]
    if not where:
        return 0
    live = [unit[j] for j in where]
    n = len(live)
    if len(live[0]) == 2:  # the common case, unrolled
        sx = sy = 0.0
        for x, y in live:
            sx += x
            sy += y
        cx, cy = sx / n, sy / n
        dist = [(x - cx) * (x - cx) + (y - cy) * (y - cy) for x, y in live]
    else:
        centre = []
        for k in range(len(live[0])):
            acc = 0.0
            for u in live:
                acc += u[k]
            centre.append(acc / n)
        dist = []
        for u in live:
            acc = 0.0
            for x, c in zip(u, centre):
                acc += (x - c) * (x - c)
            dist.append(acc)
    return where[dist.index(min(dist))]


def lstsq(x, y):
    """``np.linalg.lstsq(x, y, rcond=None)[0]`` for float ``x (E, n)``, ``y (E, k)`` (``E, n, k ≥ 1``):
    the same LAPACK call (``_umath_linalg.lstsq``, gelsd, the same ``rcond`` and error state), without
    the wrapper's checks and copies (~20 µs a call); the wrapper itself where numpy has no such routine."""
    if _umath_linalg is None:
        return np.linalg.lstsq(x, y, rcond=None)[0]
    with np.errstate(call=_lstsq_error, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _umath_linalg.lstsq(x, y, _EPS * max(x.shape), signature="ddd->ddid")[0]


try:  # numpy's private linalg module (numpy 2); without it lstsq falls back to the public function
    from numpy.linalg import _linalg, _umath_linalg
    _lstsq_error = _linalg._raise_linalgerror_lstsq
except (ImportError, AttributeError):
    _umath_linalg = None
_EPS = float(np.finfo(float).eps)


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
    pairs = Pairs(reach, plan, part, rows, target, True, budget)
    hits = pairs.reuse(part.cache)
    while True:
        todo = pairs.alive & ~pairs.evaluated
        undecided = todo.any(axis=1).nonzero()[0]
        if undecided.size == 0:
            return pairs.known_valid.copy(), hits
        pairs.evaluate(undecided, todo[undecided].argmax(axis=1), distinct=True)


from .aimed_search import Aimed  # noqa: E402 - the registry's entries in their own modules
from .per_dimension import PerDimension  # noqa: E402

#: ``refinement.input_search`` -> strategy.
SEARCHES = {"exhaustive": Exhaustive, "ordered": Ordered, "guided": Guided, "aimed": Aimed,
            "per_dimension": PerDimension}
