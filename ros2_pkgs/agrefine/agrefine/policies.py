"""Refinement policies beyond the paper's (issue 10), each an option, off by default.

- :func:`overshoot_dims` (``refinement.split_dims: overshoot``): the dimensions ``Split``
  cuts, read from how the best reach box of each invalid symbol leaves the target;
- :func:`input_midpoints` (``refinement.refine_inputs: true``): joint state + input
  refinement, input midpoints where a symbol has an input gap;
- :func:`input_cost` (``controller.choice: min_cost``): the cost ``Σ_j w_j |u_j|`` the
  runtime minimises over a symbol's valid inputs.

All read the step's reach cache (:class:`~agrefine.search.cache.ReachCache`) only: they
evaluate nothing themselves. ``part`` is a :class:`~agrefine.refinement.StepPartition`,
``target`` its ``V_X^{k+1}`` (:class:`~agrefine.boxes.BoxUnion`).
"""
from __future__ import annotations

import numpy as np

from .boxes import BoxUnion

__all__ = ["own_boxes", "adjacent_symbols", "overshoot_dims", "input_midpoints", "input_cost"]


def own_boxes(part, target):
    """The step's evaluated, bounded reach boxes of its invalid symbols, and the target's bounding
    box: ``(row (E,) among the invalid symbols, input (E,), lo, hi (E, d), b_lo, b_hi (d,))``."""
    bad = np.flatnonzero(~part.valid)
    c = part.cache
    b_lo, b_hi = target.bounds  # read only
    if bad.size == 0 or len(c) == 0:
        none = np.zeros(0, dtype=int)
        return none, none, np.zeros((0, part.cell.dim)), np.zeros((0, part.cell.dim)), b_lo, b_hi
    order = np.argsort(part.ids[bad])
    sorted_ids = part.ids[bad][order]
    pos = np.clip(np.searchsorted(sorted_ids, c.sym), 0, bad.size - 1)
    ok = (sorted_ids[pos] == c.sym) & c.ok  # c.ok: a non-empty, bounded clipped box
    return order[pos][ok], c.inp[ok], c.lo[ok], c.hi[ok], b_lo, b_hi


def adjacent_symbols(part):
    """``(N,)`` bool: the invalid symbols of ``part`` that touch a valid one (``split_symbols: adjacent``);
    every invalid symbol while none is valid."""
    bad = ~part.valid
    if not part.valid.any():
        return bad
    return bad & BoxUnion(part.lo[part.valid], part.hi[part.valid]).meets(part.lo, part.hi)


def overshoot_dims(part, sub, target):
    """``(invalid symbols, d)`` bool: the dimensions ``Split`` cuts for each invalid symbol.

    Per invalid symbol and its evaluated reach boxes, against the bounding box of ``V_X^{k+1}``:
    the controlled dimensions in which *every* box leaves it on the same side (above, or
    below) — the inputs tried did not bring it in, so the symbol is too wide or too far there;
    if there is none, the dimensions where its best box (the one leaving it least: smallest
    largest excess) exceeds it; all controlled dimensions if that box exceeds in none, or if
    the symbol has no evaluated bounded box. Observed dimensions are not cut.
    sub: the :class:`~agrefine.problem.decomposition.Subsystem`.
    """
    nbad = int((~part.valid).sum())
    row, _, lo, hi, b_lo, b_hi = own_boxes(part, target)
    controlled = np.isin(sub.modelled, sub.controlled)
    excess = np.maximum(np.maximum(hi - b_hi, b_lo - lo), 0.0) * controlled  # (E, d)
    worst = excess.max(axis=1)
    best = np.full(nbad, np.inf)
    np.minimum.at(best, row, worst)
    over, under = (hi > b_hi) & controlled, (lo < b_lo) & controlled
    dims = np.repeat(controlled[None], nbad, axis=0)
    for i in np.unique(row):
        mine = row == i
        one_sided = ((over[mine].all(axis=0) & ~under[mine].any(axis=0))
                     | (under[mine].all(axis=0) & ~over[mine].any(axis=0)))
        if one_sided.any():
            dims[i] = one_sided
        elif best[i] > 0:
            dims[i] = excess[np.flatnonzero(mine & (worst == best[i]))[0]] > 0
    return dims


def input_midpoints(part, grid, target, max_depth: int) -> np.ndarray:
    """``(A, |J|)`` inputs to add to step ``part.k``: midpoints at the input gaps of its invalid symbols.

    An invalid symbol has an input gap in a dimension ``x_j`` when one of its evaluated reach
    boxes is above the target's bounding box there (and not below it) and another is below
    (and not above), both no wider than the bounding box there: an input between them may
    land inside. For the nearest such pair of inputs (max-norm), their midpoint is proposed,
    once, and only if it is new to the step; an input spacing finer than the grid's
    (``grid``: the subsystem's ``(M, |J|)`` input values) / ``2**max_depth`` is not split further.
    """
    row, inp, lo, hi, b_lo, b_hi = own_boxes(part, target)
    fits = hi - lo <= b_hi - b_lo
    above = (hi > b_hi) & (lo >= b_lo) & fits
    below = (lo < b_lo) & (hi <= b_hi) & fits
    spacing = np.array([np.min(np.diff(np.unique(c))) if np.unique(c).size > 1 else np.inf for c in grid.T])
    finest = spacing / 2 ** max_depth
    known = part.inputs
    new = []
    for i in np.unique(row):
        mine = row == i
        for j in range(part.cell.dim):
            a, b = np.flatnonzero(mine & above[:, j]), np.flatnonzero(mine & below[:, j])
            if a.size == 0 or b.size == 0:
                continue
            ua, ub = known[inp[a]], known[inp[b]]
            gap = np.abs(ua[:, None, :] - ub[None, :, :])  # (A, B, |J|)
            ia, ib = np.unravel_index(np.argmin(gap.max(axis=2)), gap.shape[:2])
            moved = gap[ia, ib] > 0
            if not moved.any() or np.any(gap[ia, ib][moved] < 2 * finest[moved]):
                continue
            u = (ua[ia] + ub[ib]) / 2
            if not np.any(np.all(np.isclose(known, u, rtol=0, atol=1e-12), axis=1)):
                known = np.concatenate([known, u[None]])
                new.append(u)
    return np.array(new).reshape(-1, grid.shape[1])


def input_cost(inputs, weights) -> np.ndarray:
    """``(M,)`` cost ``Σ_j w_j |u_j|`` of inputs ``(M, |J|)`` with weights ``(|J|,)``."""
    return np.abs(np.asarray(inputs, dtype=float)) @ np.asarray(weights, dtype=float)
