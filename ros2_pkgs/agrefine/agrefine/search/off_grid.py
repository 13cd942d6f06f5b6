"""Inputs off the grid for ``controller.choice: min_cost``: cheaper valid inputs by bisection.

After refinement each valid symbol's cheapest valid grid input is known
(:func:`~agrefine.search.valid_inputs.all_valid_inputs`). The cost ``Σ_j w_j |u_j|`` falls toward
``u_j = 0``, and the next grid value that way is invalid (else it would be the cheapest), so
:func:`cheaper_inputs` bisects between the two, per input dimension, keeping a point only if
the sound operator proves it valid. A kept input is an ordinary controller entry, which
``agrefine certify`` re-checks like any other; every point tried is a counted evaluation.
"""
from __future__ import annotations

import numpy as np

from ..obligations import reach_ag2

__all__ = ["cheaper_inputs"]


def cheaper_inputs(reach, plan, part, rows, target, best, weights, depth: int, budget=None):
    """Off-grid inputs cheaper than the cheapest valid grid input of the symbols ``rows`` of step
    ``part.k``, by bisection per input dimension.

    best: ``(len(rows), |J|)`` each symbol's cheapest valid input; weights: ``(|J|,)`` the cost
    ``Σ_j w_j |u_j|``; target: ``V_X^{k+1}``. Dimension by dimension (those with ``w_j > 0``),
    between the current ``u_j`` and the nearest value of the step's inputs in that dimension
    with a smaller ``|u_j|`` (on the way to 0: it costs less), ``depth`` bisection steps; a
    point is taken (``u_j`` moves there) only if the operator proves it valid,
    ``∅ ≠ π_I(RS^AG2(s, u)) ⊆ V_X^{k+1}``. That nearest value itself is tried first, except in
    the first dimension (there, on the subsystem's product grid, it is an input cheaper than the
    cheapest valid one: invalid).

    Returns ``(len(rows), |J|)``: the cheapest input proven valid for each symbol (``best`` where
    no cheaper one was found).
    """
    u = np.array(best, dtype=float)
    if rows.size == 0 or depth <= 0:
        return u
    sub = reach.sub
    cell, nxt = plan[part.k], plan.next_cell(part.k)

    def valid(sel, cand):
        """``(len(sel),)``: the inputs ``cand`` proven valid for the symbols ``rows[sel]``."""
        r_lo, r_hi = reach(cell, part.lo[rows[sel]], part.hi[rows[sel]], cand)
        l2, h2, empty = reach_ag2(sub, nxt, r_lo, r_hi)
        if budget is not None:
            budget()
        return ~empty & target.contains(l2, h2)

    for n, j in enumerate(np.flatnonzero(np.asarray(weights) > 0)):
        values = np.unique(part.inputs[:, j])
        cheaper = (np.abs(values)[None, :] < np.abs(u[:, j:j + 1])) & (values[None, :] * u[:, j:j + 1] >= 0)
        todo = np.flatnonzero(cheaper.any(axis=1))
        if todo.size == 0:
            continue
        a = u[todo, j].copy()  # proven valid
        b = values[np.where(cheaper[todo], np.abs(values)[None, :], -1.0).argmax(axis=1)]  # cheaper, unproven
        if n > 0:
            cand = u[todo].copy()
            cand[:, j] = b
            ok = valid(todo, cand)
            a[ok] = b[ok]
            todo, a, b = todo[~ok], a[~ok], b[~ok]
        for _ in range(depth if todo.size else 0):
            mid = (a + b) / 2
            cand = u[todo].copy()
            cand[:, j] = mid
            ok = valid(todo, cand)
            a, b = np.where(ok, mid, a), np.where(ok, b, mid)
        u[todo, j] = a
    return u
