"""Sound reach boxes from a growth bound: a centre trajectory plus a radius (SCOTS style).

For ``ẋ = f(x, u, w)`` with the Jacobian bounded on a box ``B``, let ``L`` be the
Metzler matrix ``L_ii = sup ∂f_i/∂x_i``, ``L_ij = sup |∂f_i/∂x_j|`` (``i ≠ j``) and
``G_u = sup |∂f/∂u|``, ``G_w = sup |∂f/∂w|`` over ``B × [u] × W``. The centre
``x_c`` (of the box, under the centre input and disturbance) and the radius

    ẋ_c = f(x_c, u_c, w_c),    ṙ = L r + G_u Δu/2 + G_w Δw/2,    r(0) = Δx/2

give ``|x(τ) - x_c(τ)| ≤ r(τ)`` for every trajectory from the box under any input in
``[u]`` and any measurable disturbance in ``W`` (the growth bound
``β(r, u) = e^{Lτ} r + ∫_0^τ e^{Ls} ds G Δ/2`` of Reissig, Weber & Rungger, "Feedback
refinement relations for the synthesis of symbolic controllers", IEEE TAC 62(4),
2017, as computed by SCOTS' ``radius_post``; TIRA's contraction/growth-bound
method, Meyer, Devonport & Arcak, HSCC 2019). Proof: ``e = x - x_c`` has
``ė = J̄_x e + J̄_u (u - u_c) + J̄_w (w - w_c)`` with mean-value Jacobians of the convex
``B``, so ``D⁺|e_i| ≤ L_ii |e_i| + Σ_{j≠i} L_ij |e_j| + …`` and the comparison theorem for
the Metzler ``L`` gives ``|e| ≤ r``. Both ODEs are integrated together by RK4 with
``steps`` per period. Discrete time ``x+ = F(x, u, w)``: ``x_c+ = F(x_c, u_c, w_c)``,
``r+ = |J| r + G Δ/2`` with ``|J|_ij = sup |∂F_i/∂x_j|`` over the box (diagonal included).

Soundness conditions, as for :mod:`agrefine.reach.mixed_monotone`: the bounds hold on a
per-box enclosure ``B`` (:mod:`agrefine.reach.enclosure`) of the tube ``[x_c - r, x_c + r]``
(every RK4 stage, widened by the largest step move and the margin), found in at most
``enclosure_iterations`` tries, within the domain, or the box is unbounded; every box is
widened by ``margin``, and :meth:`GrowthBoundReach.integration_error` is the Richardson
estimate to compare with ``margin / 4``. Boxes are counted in ``evaluations``.
"""
from __future__ import annotations

import numpy as np

from ..problem.settings import ReachSettings
from ..systems import System, rk4
from .base import JacobianReach
from .enclosure import enclose, euler_guess, jacobian_bounds_over

__all__ = ["GrowthBoundReach"]


class GrowthBoundReach(JacobianReach):
    """The growth-bound reach operator (see module docstring); arguments as for
    :class:`~agrefine.reach.base.JacobianReach`."""

    name = "growth_bound"

    def __init__(self, system: System, tau: float, w_lo, w_hi, jacobian, steps: int = ReachSettings.rk4_steps,
                 margin: float = ReachSettings.margin, domain=None, enclosure_iterations: int = 4):
        super().__init__(system, tau, w_lo, w_hi, jacobian, steps=steps, margin=margin, domain=domain,
                         enclosure_iterations=enclosure_iterations)

    def _coefficients(self, b_lo, b_hi, u_lo, u_hi, discrete):
        """``(L (N,n,n), c (N,n))``: the growth matrix and the constant radius input."""
        nbox = b_lo.shape[0]
        w_lo = np.broadcast_to(self.w_lo, (nbox, self.system.q))
        w_hi = np.broadcast_to(self.w_hi, (nbox, self.system.q))
        jx_lo, jx_hi, ju_lo, ju_hi, jw_lo, jw_hi = jacobian_bounds_over(self.jacobian, b_lo, b_hi, u_lo, u_hi,
                                                                        w_lo, w_hi)
        big = np.maximum(np.abs(jx_lo), np.abs(jx_hi))
        if not discrete:
            d = np.arange(self.system.n)
            big = big.copy()
            big[:, d, d] = jx_hi[:, d, d]
        c = (np.einsum("nik,nk->ni", np.maximum(np.abs(ju_lo), np.abs(ju_hi)), (u_hi - u_lo) / 2)
             + np.maximum(np.abs(jw_lo), np.abs(jw_hi)) @ ((self.w_hi - self.w_lo) / 2))
        return big, c

    def _centre(self, x_lo, x_hi, u_lo, u_hi):
        nbox = x_lo.shape[0]
        return (x_lo + x_hi) / 2, (u_lo + u_hi) / 2, np.broadcast_to((self.w_lo + self.w_hi) / 2, (nbox, self.system.q))

    def _integrate(self, xc, uc, wc, r, big, c, steps):
        """Centre and radius through one period; returns ``(xc, r, t_lo, t_hi, move)``."""
        h = self.tau / steps
        n = xc.shape[1]

        def g(state, _node):
            x, rad = state[:, :n], state[:, n:]
            return np.concatenate([self.system.rhs(x, uc, wc), np.einsum("nij,nj->ni", big, rad) + c], axis=1)

        t_lo, t_hi = xc - r, xc + r
        move = np.zeros_like(xc)

        def track(stages, slopes):
            for st in stages:
                np.minimum(t_lo, st[:, :n] - st[:, n:], out=t_lo)
                np.maximum(t_hi, st[:, :n] + st[:, n:], out=t_hi)
            for k in slopes:
                np.maximum(move, h * (np.abs(k[:, :n]) + np.abs(k[:, n:])), out=move)

        s = rk4(g, np.concatenate([xc, r], axis=1), self.tau, steps, on_step=track)
        return s[:, :n], s[:, n:], t_lo, t_hi, move

    def _guess(self, x_lo, x_hi, u_lo, u_hi):
        """Euler images of the box's lower and upper corners under the input box's, padded by
        their hull's width per side (the radius ignores the signs, so its tube is wider)."""
        nbox = x_lo.shape[0]
        w = np.concatenate([np.broadcast_to(self.w_lo, (nbox, self.system.q)),
                            np.broadcast_to(self.w_hi, (nbox, self.system.q))])
        return euler_guess(self.system, self.tau, x_lo, x_hi, np.concatenate([x_lo, x_hi]),
                           np.concatenate([u_lo, u_hi]), w, pad=1.0)

    def _boxes(self, x_lo, x_hi, u_lo, u_hi):
        xc, uc, wc = self._centre(x_lo, x_hi, u_lo, u_hi)
        r0 = (x_hi - x_lo) / 2
        dom_lo, dom_hi = self.domain
        if self.system.kind == "discrete":
            big, c = self._coefficients(x_lo, x_hi, u_lo, u_hi, discrete=True)
            centre = np.asarray(self.system.rhs(xc, uc, wc), dtype=float)
            rad = np.einsum("nij,nj->ni", big, r0) + c
            lo, hi = centre - rad - self.margin, centre + rad + self.margin
            bad = ~(np.all(x_lo >= dom_lo, axis=1) & np.all(x_hi <= dom_hi, axis=1))
        else:
            def attempt(rows, b_lo, b_hi):
                big, c = self._coefficients(b_lo, b_hi, u_lo[rows], u_hi[rows], discrete=False)
                x, r, t_lo, t_hi, move = self._integrate(xc[rows], uc[rows], wc[rows], r0[rows], big, c, self.steps)
                pad = move + self.margin
                return np.concatenate([x - r, x + r], axis=1), t_lo - pad, t_hi + pad

            n = self.system.n
            res, found = enclose(self._guess(x_lo, x_hi, u_lo, u_hi), attempt, self.enclosure_iterations,
                                 dom_lo, dom_hi, 2 * n)
            lo, hi = res[:, :n] - self.margin, res[:, n:] + self.margin
            bad = ~found
        bad |= ~np.all(np.isfinite(lo) & np.isfinite(hi), axis=1)
        if np.any(bad):
            self.out_of_domain += int(bad.sum())
            lo[bad], hi[bad] = -np.inf, np.inf
        return lo, hi

    def integration_error(self, x_lo, x_hi, u_lo, u_hi) -> float:
        """Richardson estimate ``max |box_steps - box_4steps|`` with the same bounds (0 if discrete)."""
        if self.system.kind == "discrete":
            return 0.0
        x_lo, x_hi = np.atleast_2d(x_lo).astype(float), np.atleast_2d(x_hi).astype(float)
        u_lo, u_hi = np.atleast_2d(u_lo).astype(float), np.atleast_2d(u_hi).astype(float)
        xc, uc, wc = self._centre(x_lo, x_hi, u_lo, u_hi)
        r0 = (x_hi - x_lo) / 2
        worst = [0.0]

        def attempt(rows, b_lo, b_hi):
            big, c = self._coefficients(b_lo, b_hi, u_lo[rows], u_hi[rows], discrete=False)
            args = (xc[rows], uc[rows], wc[rows], r0[rows], big, c)
            x, r, t_lo, t_hi, move = self._integrate(*args, self.steps)
            pad = move + self.margin
            ok = np.all(t_lo - pad >= b_lo, axis=1) & np.all(t_hi + pad <= b_hi, axis=1)
            if np.any(ok):
                xf, rf = self._integrate(*args, 4 * self.steps)[:2]
                diff = np.maximum(np.abs((x - r) - (xf - rf)), np.abs((x + r) - (xf + rf)))
                worst[0] = max(worst[0], float(np.max(diff[ok])))
            return np.zeros((rows.size, 1)), t_lo - pad, t_hi + pad

        enclose(self._guess(x_lo, x_hi, u_lo, u_hi), attempt, self.enclosure_iterations, *self.domain, 1)
        return worst[0]
