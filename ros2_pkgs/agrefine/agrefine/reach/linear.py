"""Reach boxes of a system affine in the state: the exact interval hull of a box's image.

A model declares ``System.affine(u) -> (A (n, n), b (n,), E (n, q))``: for the input value ``u`` ``(p,)``,
``f(x, u, w) = A x + b + E w`` (continuous time: ``dx/dt``; discrete time: ``x+``). Under the constant
``u`` and a disturbance ``w(t) ∈ W`` the state after ``τ`` from ``x⁰`` is

    x(τ) = Φ x⁰ + g + ∫_0^τ e^{A(τ-s)} E w(s) ds,      Φ = e^{Aτ},  g = ∫_0^τ e^{As} ds · b

(discrete time: ``Φ = A``, ``g = b``, the last term ``E w``). The image of the box ``[c - r, c + r]`` has the
exact hull ``Φ c ± |Φ| r``: each coordinate is a linear function of the box. The disturbance adds
``Γ w_c ± Λ Δw / 2`` with ``Γ = ∫_0^τ e^{As} ds E`` and ``Λ ≥ ∫_0^τ |e^{As} E| ds`` elementwise (a
time-varying ``w`` may change sign anywhere, so the absolute value goes inside the integral). ``Φ``,
``g`` and ``Γ`` come from one matrix exponential of the augmented matrix ``[[A, b, E], [0, 0, 0]] τ``
(Van Loan); ``Λ`` is a sound upper sum: on each of 256 intervals ``[t, t + h]``,
``|e^{As} E| ≤ |e^{At}| e^{|A| h} |E|``. All are computed once per input value.

Soundness: exact for the model up to floating-point rounding (``expm``'s relative error, far below the
``margin`` added to every box); the input of a box must be a single value, ``u_lo = u_hi`` (every input of a
subsystem with no foreign input; :func:`agrefine.obligations.make_reach` checks it), and the model
affine on all of ``R^n`` (its ``domain`` unbounded). Boxes are counted in ``evaluations``.
"""
from __future__ import annotations

import numpy as np

from ..problem.settings import ReachSettings
from ..systems import System
from .base import ReachMethod

__all__ = ["LinearReach", "affine_flow"]

#: Intervals of the upper sum bounding ``∫_0^τ |e^{As} E| ds``.
LAMBDA_INTERVALS = 256


def affine_flow(A, b, E, tau: float, discrete: bool):
    """``(Φ (n, n), g (n,), Γ (n, q), Λ (n, q))`` of ``dx/dt = A x + b + E w`` over ``τ`` (see module docstring)."""
    from scipy.linalg import expm  # slow to import: only for a model that declares System.affine

    A, b, E = (np.asarray(a, dtype=float) for a in (A, b, E))
    n, q = A.shape[0], E.shape[1]
    if discrete:
        return A.copy(), b.copy(), E.copy(), np.abs(E)
    aug = np.zeros((n + 1 + q, n + 1 + q))
    aug[:n, :n], aug[:n, n], aug[:n, n + 1:] = A, b, E
    big = expm(aug * tau)
    phi, g, gamma = big[:n, :n], big[:n, n], big[:n, n + 1:]
    if q == 0:
        return phi, g, gamma, np.zeros((n, 0))
    h = tau / LAMBDA_INTERVALS
    step = expm(A * h)
    grow = expm(np.abs(A) * h) @ np.abs(E)  # e^{|A| h} |E| ≥ |e^{A σ} E| for σ ∈ [0, h]
    lam, at = np.zeros((n, q)), np.eye(n)
    for _ in range(LAMBDA_INTERVALS):
        lam += h * (np.abs(at) @ grow)
        at = at @ step
    return phi, g, gamma, lam


class LinearReach(ReachMethod):
    """The exact hull of the image of a box of a system affine in the state (see module docstring).

    The arguments as for :class:`~agrefine.reach.base.ReachMethod`; the model must declare ``affine``.
    """

    name = "linear"
    needs = "affine"
    #: ``Φ`` may have entries of either sign: a box's corners are not ordered trajectories.
    orders_corners = False

    def __init__(self, system: System, tau: float, w_lo, w_hi, steps: int = ReachSettings.rk4_steps,
                 margin: float = ReachSettings.margin, domain=None):
        super().__init__(system, tau, w_lo, w_hi, steps=steps, margin=margin, domain=domain)
        if system.affine is None:
            raise ValueError("the linear reach method needs a model that declares System.affine")
        if np.isfinite(self.domain[0]).any() or np.isfinite(self.domain[1]).any():
            raise ValueError("the linear reach method needs a model affine on all of R^n (an unbounded domain)")
        self._flows = {}  # bytes of u -> (Φᵀ, |Φ|ᵀ, g + Γ w_c, Λ Δw/2 + margin)
        self._w_c, self._w_r = (self.w_lo + self.w_hi) / 2, (self.w_hi - self.w_lo) / 2

    def _flow(self, u):
        key = u.tobytes()
        flow = self._flows.get(key)
        if flow is None:
            A, b, E = self.system.affine(u.copy())
            phi, g, gamma, lam = affine_flow(A, b, E, self.tau, self.system.kind == "discrete")
            flow = self._flows[key] = (phi.T.copy(), np.abs(phi).T.copy(), g + gamma @ self._w_c,
                                       lam @ self._w_r + self.margin)
        return flow

    def __call__(self, x_lo, x_hi, u_lo, u_hi):
        """Reach boxes for a batch: ``x (N, n)``, ``u (N, p)`` with ``u_lo = u_hi`` -> ``(lo (N, n), hi (N, n))``."""
        x_lo, x_hi = np.atleast_2d(np.asarray(x_lo, dtype=float)), np.atleast_2d(np.asarray(x_hi, dtype=float))
        u_lo, u_hi = np.atleast_2d(np.asarray(u_lo, dtype=float)), np.atleast_2d(np.asarray(u_hi, dtype=float))
        nbox = x_lo.shape[0]
        self.evaluations += nbox
        if nbox == 0:
            return x_lo.copy(), x_hi.copy()
        if not np.array_equal(u_lo, u_hi):
            raise ValueError("the linear reach method takes one input value per box (u_lo = u_hi)")
        c, r = (x_lo + x_hi) / 2, (x_hi - x_lo) / 2
        lo, hi = np.empty_like(c), np.empty_like(c)
        values, which = np.unique(u_lo, axis=0, return_inverse=True)
        which = which.reshape(-1)
        for i, u in enumerate(values):
            rows = np.flatnonzero(which == i) if values.shape[0] > 1 else slice(None)
            phi_t, abs_t, offset, pad = self._flow(u)
            centre = c[rows] @ phi_t + offset
            radius = r[rows] @ abs_t + pad
            lo[rows], hi[rows] = centre - radius, centre + radius
        return lo, hi
