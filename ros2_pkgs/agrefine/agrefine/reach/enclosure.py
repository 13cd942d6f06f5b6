"""A priori enclosures for reach methods that need Jacobian bounds along the trajectories.

A method's bounds over a box ``B`` are valid for the trajectories only while they stay
in ``B``. :func:`enclose` finds ``B`` per box: from a guess (:func:`euler_guess`) the
method runs with bounds over ``B`` and returns the tube it computed (every RK4 stage
state of its bounding trajectories, widened by the largest per-step move ``h max|k|``
and the margin); the tube inside ``B`` accepts the box — until its first exit from
``B`` a trajectory stays inside the tube, which lies in ``B``, so it never exits —
otherwise ``B`` grows to the tube plus a quarter of its width and the box is retried.
The widening by ``h max|k|`` stands for the motion between RK4 nodes; like the margin,
it assumes the step is small enough for RK4 to resolve the motion (checked by each
method's Richardson estimate). ``B`` is clipped to the domain where the model is valid.
"""
from __future__ import annotations

import numpy as np

from ..systems import System

__all__ = ["jacobian_bounds_over", "euler_guess", "enclose"]


def jacobian_bounds_over(jacobian, x_lo, x_hi, u_lo, u_hi, w_lo, w_hi):
    """Jacobian bounds over a batch of boxes, as six arrays ``(N, n, n|p|q)``.

    jacobian: ``(Jx_lo, Jx_hi, Ju_lo, Ju_hi, Jw_lo, Jw_hi)`` constant arrays ``(n, n|p|q)``,
    or a callable ``(x_lo (N,n), x_hi, u_lo (N,p), u_hi, w_lo (N,q), w_hi) -> that tuple``
    (each entry ``(N, n, ·)`` or broadcastable to it) valid for every ``x, u, w`` in the boxes.
    """
    nbox = x_lo.shape[0]
    out = jacobian(x_lo, x_hi, u_lo, u_hi, w_lo, w_hi) if callable(jacobian) else jacobian
    if len(out) != 6:
        raise ValueError("Jacobian bounds are (Jx_lo, Jx_hi, Ju_lo, Ju_hi, Jw_lo, Jw_hi)")
    n, p, q = x_lo.shape[1], u_lo.shape[1], w_lo.shape[1]
    shapes = [(nbox, n, n)] * 2 + [(nbox, n, p)] * 2 + [(nbox, n, q)] * 2
    return tuple(np.broadcast_to(np.asarray(a, dtype=float), s) for a, s in zip(out, shapes))


def euler_guess(system: System, tau: float, x_lo, x_hi, x0, u, w, pad: float = 0.25):
    """A first enclosure: the box and the Euler images of ``x0 (2N, n)`` under ``u``, ``w`` over ``tau``.

    Rows ``i`` and ``N + i`` of ``x0`` are two states of box ``i`` (e.g. its corners);
    the hull is padded by ``pad`` times its width on each side. Only a
    guess: :func:`enclose` checks it.
    """
    nbox = x_lo.shape[0]
    moved = x0 + tau * np.nan_to_num(np.asarray(system.rhs(x0, u, w), dtype=float))
    lo = np.minimum(x_lo, np.minimum(moved[:nbox], moved[nbox:]))
    hi = np.maximum(x_hi, np.maximum(moved[:nbox], moved[nbox:]))
    grow = pad * (hi - lo) + 1e-9
    return lo - grow, hi + grow


def enclose(first_guess, attempt, iterations: int, dom_lo, dom_hi, width: int):
    """The a priori enclosure loop shared by the Jacobian-bound reach methods.

    first_guess: ``(B_lo, B_hi)`` ``(N, n)``. ``attempt(rows, B_lo, B_hi) -> (result (k, width),
    t_lo, t_hi)`` runs the method for the rows ``rows`` with bounds over ``B`` and returns
    the tube ``[t_lo, t_hi]`` (already widened) that ``B`` must cover. Returns
    ``(results (N, width), found (N,))``; rows without an enclosure after ``iterations``
    tries (or leaving the domain) have ``found`` False.
    """
    b_lo, b_hi = (np.clip(b, dom_lo, dom_hi) for b in first_guess)
    nbox = b_lo.shape[0]
    results = np.full((nbox, width), np.nan)
    found = np.zeros(nbox, dtype=bool)
    rows = np.arange(nbox)
    for _ in range(iterations):
        if rows.size == 0:
            break
        res, t_lo, t_hi = attempt(rows, b_lo[rows], b_hi[rows])
        ok = np.all(t_lo >= b_lo[rows], axis=1) & np.all(t_hi <= b_hi[rows], axis=1)  # NaN fails
        results[rows[ok]] = res[ok]
        found[rows[ok]] = True
        bad, rows = ~ok, rows[~ok]
        grow = 0.1 * (t_hi[bad] - t_lo[bad])
        b_lo[rows] = np.clip(np.nan_to_num(np.minimum(b_lo[rows], t_lo[bad] - grow), nan=-np.inf), dom_lo, dom_hi)
        b_hi[rows] = np.clip(np.nan_to_num(np.maximum(b_hi[rows], t_hi[bad] + grow), nan=np.inf), dom_lo, dom_hi)
    return results, found
