"""The assume-guarantee reach sets ``RS_i^AG1`` and ``RS_i^AG2`` (Sec. 3.2), batched.

``RS_i^AG1(s_i, u_i) = RS̄(τ, σ^k ∩ π_{I_i}^{-1}(s_i), U ∩ π_{J_i}^{-1}(u_i))``: the *whole*
system evolves from the plan cell with the modelled states restricted to the symbol
(A/G obligation 1: the unobserved states start in ``π_K(σ^k)``) under the subsystem's
input and every foreign input in its range. Unobserved states are not frozen.

``RS_i^AG2`` intersects the observed dimensions ``I_i^o`` with ``σ^{k+1}`` (A/G
obligation 2); an empty intersection makes the pair invalid.

:func:`ag1_sets` gives the sets ``RS_i^AG1`` starts from (:class:`AG1Starts` the same, stacked, with the
plan cell's rows kept); its two forms (the definition, and a cheaper tube form) are the operators of
:mod:`agrefine.ag1`.
"""
from __future__ import annotations

import numpy as np

from .boxes import Box

__all__ = ["ag1_sets", "AG1Starts", "reach_ag2"]


def ag1_sets(sub, cell: Box, sym_lo, sym_hi, inputs, u_lo, u_hi):
    """The initial states and inputs of ``RS_i^AG1`` for every pair (symbol, input) of a batch.

    sym_lo, sym_hi: ``(N, |I_i|)`` symbols; inputs: ``(N, |J_i|)`` values of ``u_{J_i}``;
    u_lo, u_hi: ``(p,)`` bounds of ``U``. Returns ``x_lo, x_hi (N, n)``: ``σ^k`` with the
    modelled states restricted to the symbol (``σ^k ∩ π_{I_i}^{-1}(s_i)``), and ``u_lo, u_hi (N, p)``:
    ``U`` with ``u_{J_i}`` fixed to the input (views of :class:`AG1Starts`' stacked rows).
    """
    x, u = AG1Starts(sub, u_lo, u_hi)(cell, sym_lo, sym_hi, inputs)
    n = x.shape[0] // 2
    return x[:n], x[n:], u[:n], u[n:]


class AG1Starts:
    """:func:`ag1_sets` of subsystem ``sub`` under ``U = [u_lo, u_hi]`` (``(p,)``), stacked, for the
    operators that evaluate many batches: ``(cell, sym_lo, sym_hi, inputs) -> (x (2N, n), u (2N, p))``,
    the rows ``x_lo`` then ``x_hi`` and ``u_lo`` then ``u_hi``; the arrays are new (the caller's).

    Each is one ``repeat`` of two rows (``σ^k``'s bounds, kept per cell with those on ``I_i``, or ``U``'s)
    written in place; ``I_i`` and ``J_i`` are slices where they are evenly spaced (views instead of fancy
    indexing). The values are :func:`ag1_sets`' by definition: the same ``maximum``/``minimum`` of the
    same operands.
    """

    def __init__(self, sub, u_lo, u_hi):
        self.dims, self.inp = _as_slice(sub.modelled), _as_slice(sub.inputs)
        self._u = np.stack([np.asarray(u_lo, dtype=float), np.asarray(u_hi, dtype=float)])  # (2, p)
        self._cells = {}  # bytes of σ^k's (lo, hi) -> its bounds (2, n), lo[I_i], hi[I_i]; up to 64 cells

    def __call__(self, cell: Box, sym_lo, sym_hi, inputs):
        if type(sym_lo) is not np.ndarray or sym_lo.ndim != 2:
            sym_lo = np.atleast_2d(np.asarray(sym_lo, dtype=float))
        if type(sym_hi) is not np.ndarray or sym_hi.ndim != 2:
            sym_hi = np.atleast_2d(np.asarray(sym_hi, dtype=float))
        nbox, dims = sym_lo.shape[0], self.dims
        key = cell.lo.tobytes(), cell.hi.tobytes()
        known = self._cells.get(key)
        if known is None:
            if len(self._cells) >= 64:
                self._cells.clear()
            known = self._cells[key] = np.stack([cell.lo, cell.hi]), cell.lo[dims], cell.hi[dims]
        x = known[0].repeat(nbox, axis=0)
        if type(dims) is slice:  # straight into the rows
            np.maximum(known[1], sym_lo, out=x[:nbox, dims])
            np.minimum(known[2], sym_hi, out=x[nbox:, dims])
        else:
            x[:nbox, dims] = np.maximum(known[1], sym_lo)
            x[nbox:, dims] = np.minimum(known[2], sym_hi)
        u = self._u.repeat(nbox, axis=0)
        u[:nbox, self.inp] = inputs
        u[nbox:, self.inp] = inputs
        return x, u


def _as_slice(index):
    """The int array ``index`` as a ``slice`` if it is evenly spaced and increasing (the same
    elements, selected as a view), else itself."""
    index = np.asarray(index, dtype=int)
    step = int(index[1] - index[0]) if index.size > 1 else 1
    if index.size and step > 0 and np.array_equal(index, np.arange(index[0], index[-1] + 1, step)):
        return slice(int(index[0]), int(index[-1]) + 1, step)
    return index


def reach_ag2(sub, next_cell: Box, lo, hi):
    """``π_{I_i}(RS_i^AG2)`` from ``RS_i^AG1`` boxes ``(N, n)``: clip ``I^o`` to ``σ^{k+1}``.

    Returns ``(lo (N, |I_i|), hi (N, |I_i|), empty (N,))``.
    """
    lo = np.asarray(lo, dtype=float)[:, sub.modelled]  # fancy indexing: copies
    hi = np.asarray(hi, dtype=float)[:, sub.modelled]
    obs = sub.observed_in_modelled
    if obs.size:
        lo[:, obs] = np.maximum(lo[:, obs], next_cell.lo[sub.observed])
        hi[:, obs] = np.minimum(hi[:, obs], next_cell.hi[sub.observed])
    empty = (lo > hi).any(axis=1)
    return lo, hi, empty
