"""Sound reach boxes for non-monotone systems: mixed monotonicity from Jacobian bounds.

A system is *mixed monotone* on a box ``B`` if its Jacobian is bounded there,
``∂f/∂x ∈ [J_lo, J_hi]`` (and likewise for ``u``, ``w``). Its decomposition
function ``g`` (increasing in its first argument, decreasing in its second,
``g(x, x) = f(x)``) defines the *embedding system* of twice the dimension
``ẋ = g(x, x̂), dx̂/dt = g(x̂, x)`` whose solution from ``(x_lo, x_hi)`` bounds every
trajectory from ``[x_lo, x_hi]`` (Coogan & Arcak, HSCC 2015; Yang, Mickelin & Ozay,
IEEE TAC 2019; TIRA's continuous-time mixed-monotonicity method, Meyer, Devonport &
Arcak, HSCC 2019, and their book *Interval Reachability Analysis*, Springer 2021).
Their Jacobian-based ``g_i`` evaluates ``f_i`` at a corner chosen per row
``i``, i.e. ``n`` right-hand-side calls per side. Here every row uses the same corner
and the sign-indefinite entries are paid for linearly, so each RK4 stage costs two
calls of ``f`` — the monotone operator's price (immrax's face embedding, the
alternative, evaluates every face of the box). In signed coordinates ``z = ε x`` (orthant signs
``ε, δ, γ`` as for the monotone operator; default all +1), with
``J̃_ij = ε_i ε_j ∂f_i/∂x_j`` and ``m_ij = max(0, -inf J̃_ij)`` for ``i ≠ j`` (0 on the
diagonal; likewise ``m^u``, ``m^w`` with ``ε_i δ_k``, ``ε_i γ_l`` and no diagonal):

    ż_lo,i = ε_i f_i(x_low, u_low, w_low) - Σ_j m_ij (z_up,j - z_lo,j) - (m^u Δu + m^w Δw)_i
    ż_up,i = ε_i f_i(x_up,  u_up,  w_up)  + Σ_j m_ij (z_up,j - z_lo,j) + (m^u Δu + m^w Δw)_i

``g_i(z, ẑ) = ε_i f_i(z) - Σ_{j≠i} m_ij (ẑ_j - z_j) - …`` has ``∂g_i/∂z_j = J̃_ij + m_ij ≥ 0``
(``j ≠ i``) and ``∂g_i/∂ẑ_j = -m_ij ≤ 0``, so it is a decomposition function; a system
monotone for ``ε`` has ``m = 0`` and the embedding is exactly the monotone operator's
two corner trajectories. The price of the shared corner: an entry of definite sign
against ``ε`` (competitive where ``ε`` says cooperative) is paid as ``sup |J̃| Δ`` where a
per-row corner would pay the exact difference (on the robots, where ``∂ẋ/∂θ`` has the
sign of ``-θ``, the growth bound is then slightly tighter). Discrete time ``x+ = F(x, u, w)`` (TIRA's discrete-time
mixed monotonicity): one step of the same formulas with the diagonal included
(``m_ii = max(0, -inf J̃_ii)``), Jacobian bounds over the box itself.

Soundness conditions. (1) The bounds must hold on a box ``B`` containing every state
the trajectories visit during ``[0, τ]``: the per-box a priori enclosure of
:mod:`agrefine.reach.enclosure` (the embedding's tube, every RK4 stage widened by the
largest step move and the margin, must lie in ``B``; else ``B`` grows, at most
``enclosure_iterations`` times, then the box is unbounded; ``B`` stays in the
domain). The mean-value argument behind ``m`` needs ``B`` convex (a box) and the
input and disturbance sets boxes; ``w`` may vary in time. (2) Integration error:
every box is widened by ``margin``; :meth:`MixedMonotoneReach.integration_error`
is the Richardson estimate (``steps`` vs ``4 steps`` on the embedding itself, the
same Jacobian bounds) that an operator factory compares with ``margin / 4``, as the
monotone operator's check does for ``f``. Jacobian bounds are the model's: sampled
Jacobians would not be sound, and no vectorised interval-arithmetic library fits a
batched numpy right-hand side (immrax needs JAX models and is the slow path above).

Every box evaluated is counted in ``evaluations``; boxes returned unbounded in
``out_of_domain``.
"""
from __future__ import annotations

import numpy as np

from ..problem.settings import ReachSettings
from ..systems import System, rk4
from .base import JacobianReach
from .enclosure import enclose, euler_guess, jacobian_bounds_over

__all__ = ["MixedMonotoneReach"]


class MixedMonotoneReach(JacobianReach):
    """Reach boxes of a mixed-monotone system from Jacobian bounds (see module docstring).

    signs: optional orthant signs ``(ε (n,), δ (p,), γ (q,))`` (default all +1); the other arguments
    as for :class:`~agrefine.reach.base.JacobianReach`.
    """

    name = "mixed_monotone"

    def __init__(self, system: System, tau: float, w_lo, w_hi, jacobian, steps: int = ReachSettings.rk4_steps,
                 margin: float = ReachSettings.margin, signs=None, domain=None, enclosure_iterations: int = 4):
        super().__init__(system, tau, w_lo, w_hi, jacobian, steps=steps, margin=margin, domain=domain,
                         enclosure_iterations=enclosure_iterations)
        if signs is None:
            signs = (np.ones(system.n), np.ones(system.p), np.ones(system.q))
        self.eps, self.delta, self.gamma = (np.asarray(s, dtype=int) for s in signs)
        self._w_low = np.where(self.gamma > 0, self.w_lo, self.w_hi)
        self._w_up = np.where(self.gamma > 0, self.w_hi, self.w_lo)

    # -- the embedding ------------------------------------------------------------------

    def _coefficients(self, b_lo, b_hi, u_lo, u_hi, discrete):
        """``(m (N,n,n), c (N,n))``: the linear spread terms from bounds over ``B × U × W``."""
        nbox = b_lo.shape[0]
        w_lo = np.broadcast_to(self.w_lo, (nbox, self.system.q))
        w_hi = np.broadcast_to(self.w_hi, (nbox, self.system.q))
        jx_lo, jx_hi, ju_lo, ju_hi, jw_lo, jw_hi = jacobian_bounds_over(self.jacobian, b_lo, b_hi, u_lo, u_hi,
                                                                        w_lo, w_hi)
        e = self.eps

        def spread(j_lo, j_hi, col_signs):
            same = (e[:, None] * col_signs[None, :]) > 0
            low = np.where(same, j_lo, -j_hi)  # inf of the signed entry ε_i s_k J_ik
            return np.maximum(-low, 0.0)

        m = spread(jx_lo, jx_hi, e)
        if not discrete:
            m = m.copy()
            m[:, np.arange(self.system.n), np.arange(self.system.n)] = 0.0
        c = (np.einsum("nik,nk->ni", spread(ju_lo, ju_hi, self.delta), u_hi - u_lo)
             + spread(jw_lo, jw_hi, self.gamma) @ (self.w_hi - self.w_lo))
        return m, c

    def _corners(self, x_lo, x_hi, u_lo, u_hi):
        pos, upos = self.eps > 0, self.delta > 0
        x = np.concatenate([np.where(pos, x_lo, x_hi), np.where(pos, x_hi, x_lo)])
        u = np.concatenate([np.where(upos, u_lo, u_hi), np.where(upos, u_hi, u_lo)])
        nbox = x_lo.shape[0]
        w = np.concatenate([np.broadcast_to(self._w_low, (nbox, self.system.q)),
                            np.broadcast_to(self._w_up, (nbox, self.system.q))])
        return x, u, w

    def _integrate(self, x0, u, w, m, c, steps):
        """Embedding from corners ``x0 (2N, n)`` (ε-lower rows first): end corners, tube hull, move.

        Returns ``(x (2N, n), mn (N, n), mx (N, n), move (N, n))`` in state coordinates:
        ``[mn, mx]`` spans every RK4 stage state, ``move`` the largest ``h |k|`` of a step.
        """
        e, nbox = self.eps, x0.shape[0] // 2
        coupled = bool(np.any(m))  # a system monotone for ε needs no state spread term
        flip = bool(np.any(e < 0))

        def g(x, _node):
            dx = np.array(self.system.rhs(x, u, w), dtype=float)  # ẋ = ε ż: f ∓ ε (m (z_up - z_lo) + c)
            if coupled:
                z = e * x if flip else x
                s = np.einsum("nij,nj->ni", m, z[nbox:] - z[:nbox]) + c
            else:
                s = c
            if flip:
                s = e * s
            dx[:nbox] -= s
            dx[nbox:] += s
            return dx

        h = self.tau / steps
        hull, move = [], np.zeros_like(x0)

        def track(_stages, slopes):
            for k in slopes:
                np.maximum(move, h * np.abs(k), out=move)

        x = rk4(g, x0, self.tau, steps, lambda mn, mx: hull.extend((mn, mx)), on_step=track)
        mn, mx = hull
        lo = np.minimum(mn[:nbox], mn[nbox:])
        hi = np.maximum(mx[:nbox], mx[nbox:])
        return x, lo, hi, np.maximum(move[:nbox], move[nbox:])

    def _boxes(self, x_lo, x_hi, u_lo, u_hi):
        nbox = x_lo.shape[0]
        x0, u, w = self._corners(x_lo, x_hi, u_lo, u_hi)
        pos = self.eps > 0
        dom_lo, dom_hi = self.domain
        if self.system.kind == "discrete":
            inside = np.all(x_lo >= dom_lo, axis=1) & np.all(x_hi <= dom_hi, axis=1)
            m, c = self._coefficients(x_lo, x_hi, u_lo, u_hi, discrete=True)
            z = self.eps * x0
            width = z[nbox:] - z[:nbox]
            s = np.einsum("nij,nj->ni", m, width) + c
            fz = self.eps * np.asarray(self.system.rhs(x0, u, w), dtype=float)
            low, up = self.eps * (fz[:nbox] - s), self.eps * (fz[nbox:] + s)
            lo = np.where(pos, low, up) - self.margin
            hi = np.where(pos, up, low) + self.margin
            bad = ~inside | ~np.all(np.isfinite(lo) & np.isfinite(hi), axis=1)
        else:
            two = lambda a: np.concatenate([a, a + nbox])  # noqa: E731 - rows of both corners

            def attempt(rows, b_lo, b_hi):
                m, c = self._coefficients(b_lo, b_hi, u_lo[rows], u_hi[rows], discrete=False)
                xt, t_lo, t_hi, move = self._integrate(x0[two(rows)], u[two(rows)], w[two(rows)], m, c, self.steps)
                k = rows.size
                pad = move + self.margin
                return np.concatenate([xt[:k], xt[k:]], axis=1), t_lo - pad, t_hi + pad

            n = self.system.n
            guess = euler_guess(self.system, self.tau, x_lo, x_hi, x0, u, w)
            res, found = enclose(guess, attempt, self.enclosure_iterations, dom_lo, dom_hi, 2 * n)
            bad = ~found
            low, up = res[:, :n], res[:, n:]
            lo = np.where(pos, low, up) - self.margin
            hi = np.where(pos, up, low) + self.margin
            bad |= ~np.all(np.isfinite(lo) & np.isfinite(hi), axis=1)
        if np.any(bad):
            self.out_of_domain += int(bad.sum())
            lo[bad], hi[bad] = -np.inf, np.inf
        return lo, hi

    def integration_error(self, x_lo, x_hi, u_lo, u_hi) -> float:
        """Richardson estimate of the RK4 error of the embedding: ``max |x_steps - x_4steps|``.

        Both runs use the same Jacobian bounds (over each box's enclosure from the
        ``steps`` run); boxes without an enclosure are skipped. Continuous time only
        (0 for discrete systems). Not counted as evaluations.
        """
        if self.system.kind == "discrete":
            return 0.0
        x_lo, x_hi = np.atleast_2d(x_lo).astype(float), np.atleast_2d(x_hi).astype(float)
        u_lo, u_hi = np.atleast_2d(u_lo).astype(float), np.atleast_2d(u_hi).astype(float)
        nbox = x_lo.shape[0]
        x0, u, w = self._corners(x_lo, x_hi, u_lo, u_hi)
        two = lambda a: np.concatenate([a, a + nbox])  # noqa: E731
        worst = [0.0]

        def attempt(rows, b_lo, b_hi):
            m, c = self._coefficients(b_lo, b_hi, u_lo[rows], u_hi[rows], discrete=False)
            args = (x0[two(rows)], u[two(rows)], w[two(rows)], m, c)
            coarse, t_lo, t_hi, move = self._integrate(*args, self.steps)
            pad = move + self.margin
            ok = np.all(t_lo - pad >= b_lo, axis=1) & np.all(t_hi + pad <= b_hi, axis=1)
            if np.any(ok):
                fine = self._integrate(*args, 4 * self.steps)[0]
                diff = np.abs(coarse - fine)
                worst[0] = max(worst[0], float(np.max(np.concatenate([diff[:rows.size], diff[rows.size:]])[
                    np.concatenate([ok, ok])])))
            return np.zeros((rows.size, 1)), t_lo - pad, t_hi + pad

        enclose(euler_guess(self.system, self.tau, x_lo, x_hi, x0, u, w), attempt, self.enclosure_iterations,
                *self.domain, 1)
        return worst[0]
