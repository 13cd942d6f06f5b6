"""The assume-guarantee reach sets ``RS_i^AG1`` and ``RS_i^AG2`` (Sec. 3.2), batched.

``RS_i^AG1(s_i, u_i) = RS̄(τ, σ^k ∩ π_{I_i}^{-1}(s_i), U ∩ π_{J_i}^{-1}(u_i))``: the *whole*
system evolves from the plan cell with the modelled states restricted to the symbol
(A/G obligation 1: the unobserved states start in ``π_K(σ^k)``) under the subsystem's
input and every foreign input in its range. Unobserved states are not frozen.

``RS_i^AG2`` intersects the observed dimensions ``I_i^o`` with ``σ^{k+1}`` (A/G
obligation 2); an empty intersection makes the pair invalid.

:func:`ag1_sets` gives the sets ``RS_i^AG1`` starts from; its two forms (the
definition, and a cheaper tube form) are the operators of :mod:`agrefine.ag1`.
"""
from __future__ import annotations

import numpy as np

from .boxes import Box, embed

__all__ = ["ag1_sets", "reach_ag2"]


def ag1_sets(sub, cell: Box, sym_lo, sym_hi, inputs, u_lo, u_hi):
    """The initial states and inputs of ``RS_i^AG1`` for every pair (symbol, input) of a batch.

    sym_lo, sym_hi: ``(N, |I_i|)`` symbols; inputs: ``(N, |J_i|)`` values of ``u_{J_i}``;
    u_lo, u_hi: ``(p,)`` bounds of ``U``. Returns ``x_lo, x_hi (N, n)``: ``σ^k`` with the
    modelled states restricted to the symbol, and ``u_lo, u_hi (N, p)``: ``U`` with ``u_{J_i}``
    fixed to the input.
    """
    x_lo, x_hi = embed(cell.lo, cell.hi, sub.modelled, sym_lo, sym_hi)
    n = x_lo.shape[0]
    ulo, uhi = np.empty((n, len(u_lo))), np.empty((n, len(u_hi)))
    ulo[:], uhi[:] = u_lo, u_hi
    ulo[:, sub.inputs] = inputs
    uhi[:, sub.inputs] = inputs
    return x_lo, x_hi, ulo, uhi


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
