"""The ``guided`` input search (the default): the surviving input predicted to fit best.

Per symbol, the surviving input whose reach box — predicted by a least-squares fit, linear in the
symbol's corners and the input, of the step's cached boxes — overflows the target's bounding box
least; while fewer boxes are cached than twice the fit's coefficients, the survivor nearest the
centre of the survivors (:func:`centre_rule`). Only the evaluation order differs from
:class:`~agrefine.search.Ordered`: the pruning is the same, so the valid sets are the exhaustive
search's (the choice may differ).
"""
from __future__ import annotations

import numpy as np

from .base import PairsSearch

__all__ = ["Guided", "centre_rule"]


class Guided(PairsSearch):
    """The surviving input predicted to fit best (:func:`_guess`); decided once any is known valid
    (the first in input order), or when none survives."""

    def choose(self, pairs):
        """:meth:`InputSearch.choose` with the decision inlined: a decided symbol stays decided (known
        valid pairs stay valid, ruled out ones stay out), so only the undecided rows are read
        (:meth:`~agrefine.search.pairs.Pairs.undecided`)."""
        try:
            t = pairs.todo.size
            choice = np.full(t, -1, dtype=np.int64)
            rows = np.arange(t, dtype=np.int64)
            while True:
                rows = pairs.undecided(rows, choice)
                if rows.size == 0:
                    return choice
                pairs.evaluate(rows, self.pick(pairs, rows), distinct=True)
        finally:
            self._features = None  # the search's state (the fit's query features) goes with it

    _features = None  # (pairs, the fit's query features of every row, once built): the last search's
    _lattices = None  # the inputs (dtype, shape, bytes) -> the lattice scaled into [0, 1]

    def pick(self, pairs, rows):
        if pairs.unit is None:
            if self._lattices is None or len(self._lattices) >= 64:  # bounded memory
                self._lattices = {}
            inputs = pairs.inputs
            key = (inputs.dtype.str, inputs.shape, inputs.tobytes())
            unit = self._lattices.get(key)
            if unit is None:
                span = np.ptp(inputs, axis=0)
                unit = np.ascontiguousarray((inputs - inputs.min(axis=0)) / np.where(span > 0, span, 1.0))
                unit.flags.writeable = False
                self._lattices[key] = unit
            pairs.unit = unit  # (shared by the searches of these inputs: read only)
        if self._features is None or self._features[0] is not pairs:
            self._features = [pairs, None]
        return _guess(pairs, rows, self._features)


def _guess(pairs, rows, features):
    """Guided choice for the rows ``rows`` ``(k,)`` int64 of ``pairs``: the surviving input whose box,
    predicted by a linear fit of the step's cached boxes on (symbol, input), overflows the target's
    bounding box least; with too few cached boxes, the survivor nearest the centre of the survivors
    (inputs scaled into [0, 1], ``pairs.unit``; :func:`centre_rule`, or the kernel's ``centre``).

    features: ``[pairs, the fit's query features (t, m, 1 + 2d + |J|) of every row, once built]``."""
    cache, inputs = pairs.cache, pairs.inputs
    ok = cache.ok
    d = pairs.b_lo.size
    m, nu = inputs.shape
    nfeat = 1 + 2 * d + nu
    if np.count_nonzero(ok) >= 2 * nfeat:
        x = np.concatenate([np.ones((ok.size, 1)), cache.z_up, cache.z_low, inputs[cache.inp]], axis=1)[ok]
        # x: [1, z_up, z_low, u] of the bounded boxes
        coef = np.linalg.lstsq(x, np.concatenate([cache.lo, cache.hi], axis=1)[ok], rcond=None)[0]
        if features[1] is None:
            t = pairs.todo.size
            xq = features[1] = np.empty((t, m, nfeat))  # row i m + j: symbol i under input j
            xq[:, :, 0] = 1.0
            xq[:, :, 1:1 + d], xq[:, :, 1 + d:1 + 2 * d] = pairs.z_up[:, None], pairs.z_low[:, None]
            xq[:, :, 1 + 2 * d:] = inputs
        every = rows.size == pairs.todo.size  # (rows are sorted and distinct: all rows, as views)
        xq = features[1] if every else features[1][rows]
        alive = pairs.alive if every else pairs.alive[rows]
        s = alive.shape[0]
        pred = (xq.reshape(s * m, nfeat) @ coef).reshape(s, m, -1)
        over = np.maximum(pred[:, :, d:] - pairs.b_hi, pairs.b_lo - pred[:, :, :d])
        worst = over[:, :, 0]  # the maximum over the dimensions, pairwise (exact, NaN kept): numpy's
        for j in range(1, d):  # reduction over so short an axis costs 2-14x more
            worst = np.maximum(worst, over[:, :, j])
        return np.where(alive, worst, np.inf).argmin(axis=1)
    if pairs.kernel is not None:
        picks = np.empty(rows.size, dtype=np.int64)
        pairs.kernel.centre(pairs.context, rows, pairs.unit, picks)
        return picks
    return centre_rule(pairs.alive[rows], pairs.unit)


def centre_rule(alive, unit):
    """Per row of ``alive`` ``(s, m)`` bool, the index of the survivor nearest the mean of the survivors:
    ``unit`` ``(m, nu)`` the inputs scaled into [0, 1] (C-contiguous). Returns ``(s,)`` (the first of
    equals; 0 where none survives). The numpy reference of ``agrefine.search._pairs.centre``."""
    with np.errstate(invalid="ignore"):  # a row with no survivor: NaN centre, every distance inf
        centre = (alive[:, :, None] * unit[None]).sum(axis=1) / alive.sum(axis=1)[:, None]
    dist = np.where(alive, ((unit[None] - centre[:, None, :]) ** 2).sum(axis=2), np.inf)
    return dist.argmin(axis=1)
