"""The ``aimed`` input search (``refinement.input_search: aimed``): ``guided``, aimed better.

Two changes to :class:`~agrefine.search.guided.Guided`'s choice of the next input to evaluate,
none to what is ruled out (monotone pruning only), so the valid sets are the exhaustive
search's, like ``guided``'s:

- the reach boxes are predicted from the cached boxes of *every* plan step searched so far
  (:func:`predict_boxes`: slopes shared by the steps, an intercept per step), not only the
  step's own — the first boxes of a fresh step are already aimed;
- a symbol predicted invalid under every surviving input gets the survivor whose predicted
  failures (above the target's bounding box: the inputs ``≥_δ`` it are ruled out too; below:
  those ``≤_δ`` it) rule out the most survivors: a proof of invalidity in few evaluations.
"""
from __future__ import annotations

import numpy as np

from .guided import Guided

__all__ = ["Aimed", "predict_boxes", "MAX_RULED_INPUTS"]

#: Above this many inputs per step the invalidity proofs are not aimed (the count of survivors each
#: input would rule out is an ``(m, m)`` table): the pick is the least predicted overflow alone.
MAX_RULED_INPUTS = 2048


class Aimed(Guided):
    """``guided``, aimed: boxes predicted from every step searched so far (:func:`predict_boxes`);
    a symbol with a predicted valid survivor gets the one that overflows least, a symbol predicted
    invalid everywhere the survivor whose predicted failures rule out the most survivors."""

    def __init__(self, reach, plan, budget=None):
        super().__init__(reach, plan, budget)
        self._parts = {}  # plan step -> its StepPartition (whose cache the fit reads)

    def __call__(self, part, todo, target):
        self._parts[part.k] = part
        return super().__call__(part, todo, target)

    def pick(self, pairs, rows):
        pred = predict_boxes(list(self._parts.values()), pairs.part.k, pairs.z_up[rows], pairs.z_low[rows],
                             pairs.inputs)
        if pred is None:
            return super().pick(pairs, rows)
        d = pairs.b_lo.size
        lo, hi = pred[:, :, :d], pred[:, :, d:]
        over = np.where(pairs.alive[rows], np.maximum(hi - pairs.b_hi, pairs.b_lo - lo).max(axis=2), np.inf)
        choice = over.argmin(axis=1)
        if not pairs.prune or pairs.inputs.shape[0] > MAX_RULED_INPUTS:
            return choice
        # Predicted failures (as in _failures) and the survivors each would rule out.
        pos = pairs.eps_i > 0
        above, below = hi > pairs.b_hi, lo < pairs.b_lo
        up_high = np.any(np.where(pos, above, below), axis=2)  # (rows, m)
        low_low = np.any(np.where(pos, below, above), axis=2)
        su = pairs.signed_u
        geq = np.all(su[None, :, :] >= su[:, None, :], axis=2)  # geq[a, b]: input b ≥_δ input a
        for t in np.flatnonzero(over.min(axis=1) > 0):
            alive = pairs.alive[rows[t]]
            ruled = (up_high[t][:, None] & geq) | (low_low[t][:, None] & geq.T)
            choice[t] = np.where(alive, (ruled & alive[None, :]).sum(axis=1), -1).argmax()
        return choice


def predict_boxes(parts, k, z_up, z_low, inputs):
    """Reach boxes of step ``k`` predicted from the cached boxes of the steps ``parts``, or ``None``.

    A least-squares fit linear in the symbol's signed corners and the input, with slopes shared
    by all steps and an intercept per step (the steps differ in the cells of the states the
    subsystem does not model); a step with no bounded box yet takes the nearest step's
    intercept. ``None`` while fewer bounded boxes are cached than the fit has coefficients.
    z_up, z_low: ``(s, d)`` signed corners; inputs: ``(m, |J|)``. Returns ``(s, m, 2d)``: lo, hi.
    """
    rows, ys, steps = [], [], []
    for part in parts:
        c = part.cache
        ok = np.all(np.isfinite(c.lo) & np.isfinite(c.hi), axis=1) & ~c.empty
        if ok.any():
            rows.append(np.concatenate([c.z_up[ok], c.z_low[ok], part.inputs[c.inp[ok]]], axis=1))
            ys.append(np.concatenate([c.lo[ok], c.hi[ok]], axis=1))
            steps.append(part.k)
    if not steps or sum(map(len, rows)) < len(steps) + rows[0].shape[1]:
        return None
    onehot = [np.repeat(np.eye(len(steps))[i][None], len(r), axis=0) for i, r in enumerate(rows)]
    x = np.concatenate([np.concatenate(onehot), np.concatenate(rows)], axis=1)
    coef, *_ = np.linalg.lstsq(x, np.concatenate(ys), rcond=None)
    s, m = z_up.shape[0], inputs.shape[0]
    near = min(range(len(steps)), key=lambda i: abs(steps[i] - k))
    xq = np.concatenate([np.repeat(z_up, m, axis=0), np.repeat(z_low, m, axis=0), np.tile(inputs, (s, 1))], axis=1)
    return (coef[near] + xq @ coef[len(steps):]).reshape(s, m, -1)
