"""The ``guided`` input search (the default): the surviving input predicted to fit best.

Per symbol, the surviving input whose reach box — predicted by a least-squares fit, linear in the
symbol's corners and the input, of the step's cached boxes — overflows the target's bounding box
least; while fewer boxes are cached than twice the fit's coefficients, the survivor nearest the
centre of the survivors. Only the evaluation order differs from :class:`~agrefine.search.Ordered`:
the pruning is the same, so the valid sets are the exhaustive search's (the choice may differ).
"""
from __future__ import annotations

import numpy as np

from .base import PairsSearch

__all__ = ["Guided", "lstsq"]


class Guided(PairsSearch):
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
    the wrapper's checks and copies; the wrapper itself where numpy has no such routine."""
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
