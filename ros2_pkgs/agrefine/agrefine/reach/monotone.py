"""Sound over-approximation of reachable sets: the monotone operator ``RS̄``.

For a system monotone with respect to orthant orders (signs ``ε`` on states,
``δ`` on inputs, ``γ`` on disturbances, i.e. ``ε_i ε_j ∂f_i/∂x_j ≥ 0`` for
``i ≠ j``, ``ε_i δ_k ∂f_i/∂u_k ≥ 0`` and ``ε_i γ_l ∂f_i/∂w_l ≥ 0``), the
trajectories from the two extreme corners of a box, under the extreme
constant inputs and disturbances, bound every trajectory from the box under
any input in the box and any (time-varying) disturbance in ``W`` (Angeli &
Sontag, 2003). One evaluation returns the box spanned by the two corner
states at ``τ``, widened by an absolute ``margin`` for integration error.

The corners are true trajectories, ordered in their initial state and input
(``orders_corners``), and the two corner trajectories at every half step bound every
trajectory at every time (:meth:`MonotoneReach.tube`, which the ``tube`` form of ``RS^AG1``
uses). Every box evaluated is counted (:class:`~agrefine.reach.base.ReachMethod`).
"""
from __future__ import annotations

import numpy as np

from ..problem.settings import ReachSettings
from ..systems import System, flow, in_blocks
from .base import ReachMethod

__all__ = ["MonotoneReach"]


class MonotoneReach(ReachMethod):
    """The monotone over-approximation ``RS̄(τ, [x_lo, x_hi], [u_lo, u_hi])`` with ``W`` fixed.

    signs: ``(ε (n,), δ (p,), γ (q,))``; domain: the states where the sign structure was checked;
    the other arguments as for :class:`~agrefine.reach.base.ReachMethod`.
    """

    name = "monotone"
    needs = "signs"
    orders_corners = True
    gives_tubes = True

    def __init__(self, system: System, tau: float, w_lo, w_hi, signs, steps: int = ReachSettings.rk4_steps,
                 margin: float = ReachSettings.margin, domain=None):
        super().__init__(system, tau, w_lo, w_hi, steps=steps, margin=margin, domain=domain)
        self.eps, self.delta, self.gamma = (np.asarray(s, dtype=int) for s in signs)
        # Extreme disturbances for the lower and the upper corner trajectory.
        self.w_low = np.where(self.gamma > 0, self.w_lo, self.w_hi)
        self.w_up = np.where(self.gamma > 0, self.w_hi, self.w_lo)
        # Cooperative models (every sign +1, e.g. the building): corners and spans without the selections.
        self._cooperative = bool(np.all(self.eps > 0) and np.all(self.delta > 0))
        self._w0 = {}  # nbox -> the corners' disturbances (2 nbox, q), read only
        self._pads = {}  # nbox -> (2 nbox, n): rows -margin, then +margin (cooperative spans), read only
        # The domain sides to test: an infinite side only catches NaN, which is in the stage min and max alike.
        self._test_lo, self._test_hi = bool(np.isfinite(self.domain[0]).any()), bool(np.isfinite(self.domain[1]).any())
        # Every stage state of a batch is inside if its least is >= the highest lower side and its
        # largest <= the lowest upper side (NaN fails): a test of the whole batch before the rows'.
        self._floor = float(self.domain[0].max(initial=-np.inf))
        self._ceiling = float(self.domain[1].min(initial=np.inf))

    def __call__(self, x_lo, x_hi, u_lo, u_hi):
        """Reach boxes for a batch: ``x (N, n)``, ``u (N, p)`` -> ``(lo (N, n), hi (N, n))``.

        Boxes whose corner trajectories leave the checked domain come back as
        ``[-inf, inf]`` (sound: nothing is ever contained in them).
        """
        x_lo, x_hi, u_lo, u_hi = (a if type(a) is np.ndarray and a.ndim == 2 and a.dtype == float
                                  else np.asarray(np.atleast_2d(a), dtype=float) for a in (x_lo, x_hi, u_lo, u_hi))
        return in_blocks(self._boxes, self.block, x_lo, x_hi, u_lo, u_hi)

    def stacked(self, x, u):
        """Reach boxes ``(lo, hi)`` ``(N, n)`` of a batch given one box above the other: ``x (2N, n)``
        the rows ``x_lo`` then ``x_hi``, ``u (2N, p)`` likewise; ``N ≤ block``. The same boxes as
        :meth:`__call__` (for a cooperative model these rows are the corners themselves)."""
        nbox = x.shape[0] // 2
        if nbox == 0 or not self._cooperative:
            return self._boxes(x[:nbox], x[nbox:], u[:nbox], u[nbox:])
        return self._reach(x, u, self._disturbances(nbox))

    def corners(self, x_lo, x_hi, u_lo, u_hi):
        """Starts of the corner trajectories of a batch of ``N`` boxes: the ε-lower ones, then
        the ε-upper ones. Returns ``x (2N, n)``, ``u (2N, p)``, ``w (2N, q)``."""
        if self._cooperative:
            x0, u0 = np.concatenate([x_lo, x_hi]), np.concatenate([u_lo, u_hi])
        else:
            pos, upos = self.eps > 0, self.delta > 0
            x0 = np.concatenate([np.where(pos, x_lo, x_hi), np.where(pos, x_hi, x_lo)])
            u0 = np.concatenate([np.where(upos, u_lo, u_hi), np.where(upos, u_hi, u_lo)])
        return x0, u0, self._disturbances(x_lo.shape[0])

    def _disturbances(self, nbox):
        """The corners' disturbances ``(2 nbox, q)``: ``nbox`` rows ``w_low``, then ``w_up`` (read only)."""
        w0 = self._w0.get(nbox)
        if w0 is None:
            w0 = np.empty((2 * nbox, self.system.q))
            w0[:nbox], w0[nbox:] = self.w_low, self.w_up
            w0.flags.writeable = False
            if len(self._w0) < 64:
                self._w0[nbox] = w0
        return w0

    def inside(self, mn, mx):
        """``(N,)`` bool: the stage minima ``mn`` and maxima ``mx`` ``(N, n)`` lie in the checked domain
        (NaN fails; it is in ``mn`` and ``mx`` alike, so a side of the domain at ``±inf`` is not compared)."""
        dom_lo, dom_hi = self.domain
        if self._test_lo:
            ok = (mn >= dom_lo).all(axis=1)
            return ok & (mx <= dom_hi).all(axis=1) if self._test_hi else ok
        if self._test_hi:
            return (mx <= dom_hi).all(axis=1)
        return ~np.isnan(mn).any(axis=1)

    def span(self, low, up, outside):
        """Reach boxes ``(lo, hi)`` ``(N, n)`` spanned by the ε-lower and ε-upper corner states
        ``low``, ``up`` ``(N, n)`` at ``τ``, widened by the margin; rows ``outside`` ``(N,)`` (a
        trajectory left the domain; ``None``: none) are unbounded. Counts ``N`` evaluations."""
        self.evaluations += low.shape[0]
        if self._cooperative:
            lo, hi = low - self.margin, up + self.margin
        else:
            pos = self.eps > 0
            lo = np.where(pos, low, up) - self.margin
            hi = np.where(pos, up, low) + self.margin
        if outside is not None and outside.any():
            self.out_of_domain += int(outside.sum())
            lo[outside], hi[outside] = -np.inf, np.inf
        return lo, hi

    def _boxes(self, x_lo, x_hi, u_lo, u_hi):
        nbox = x_lo.shape[0]
        if nbox == 0:
            return x_lo.copy(), x_hi.copy()
        return self._reach(*self.corners(x_lo, x_hi, u_lo, u_hi))

    def _reach(self, x0, u0, w0):
        """:meth:`span` of the corner trajectories from ``x0 (2N, n)`` under ``u0 (2N, p)``, ``w0 (2N, q)``
        (:meth:`corners`' rows). The model's compiled flow (:attr:`~agrefine.systems.System.flow`) is called
        as :func:`~agrefine.systems.flow` would; a batch whose stage states are all inside (its extent) skips
        the rows' test."""
        nbox = x0.shape[0] // 2
        compiled = self.system.flow if self.system.kind == "continuous" else None
        if compiled is None:
            found = []
            xt = flow(self.system, x0, u0, w0, self.tau, self.steps, lambda mn, mx: found.append(self.inside(mn, mx)))
            ok = found[0]
            outside = ~(ok[:nbox] & ok[nbox:])
        else:
            xt, mn, mx, least, greatest = compiled(x0, u0, w0, self.tau, self.steps)
            if least >= self._floor and greatest <= self._ceiling:  # NaN fails
                outside = None
            else:
                ok = self.inside(mn, mx)
                outside = ~(ok[:nbox] & ok[nbox:])
        if not self._cooperative or outside is not None:
            return self.span(xt[:nbox], xt[nbox:], outside)
        self.evaluations += nbox
        pad = self._pads.get(nbox)
        if pad is None:
            pad = np.empty_like(xt)
            pad[:nbox], pad[nbox:] = -self.margin, self.margin
            pad.flags.writeable = False
            if len(self._pads) < 64:
                self._pads[nbox] = pad
        box = xt + pad  # low - margin, up + margin: x + (-m) is x - m exactly
        return box[:nbox], box[nbox:]

    def tube(self, x_lo, x_hi, u_lo, u_hi):
        """Reach tube of one box under inputs in a box: ``(low (T, n), up (T, n), outside)``.

        The ε-lower and ε-upper corner trajectories at every half step of ``[0, τ]``
        (``T = 2 steps + 1``; ``T = 1`` in discrete time: the initial corners), which bound
        every trajectory at every time by monotonicity; ``outside``: one left the domain.
        Integrated one RK4 step per call of :func:`~agrefine.systems.flow` (the model's compiled flow
        where it has one). Counted as one evaluation.
        """
        self.evaluations += 1
        x0, u0, w0 = self.corners(*(np.asarray(a, float)[None] for a in (x_lo, x_hi, u_lo, u_hi)))
        ok = [True]  # every RK4 stage state inside the checked domain (NaN fails)

        def observe(mn, mx):
            ok[0] = bool(self.inside(mn, mx).all())

        if self.system.kind == "continuous":
            # One RK4 step per call of systems.flow (the model's compiled flow, else rk4 of bind or rhs;
            # h = tau / steps as in one rk4 over the period): the same states, every node kept.
            steps = 2 * self.steps
            nodes = np.empty((steps + 1,) + x0.shape)
            nodes[0] = x0
            for i in range(steps):
                nodes[i + 1] = flow(self.system, nodes[i], u0, w0, self.tau / steps, 1,
                                    observe if ok[0] else None)  # inside every step's extent: the whole one's
        else:
            nodes = x0[None]
            observe(x0, x0)
        return nodes[:, 0], nodes[:, 1], not ok[0]
