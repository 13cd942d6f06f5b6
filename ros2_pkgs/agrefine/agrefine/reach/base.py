"""The interface every reach method implements: a sound box ``RS̄`` of a reachable set, counted.

A reach method is made for the whole system of a problem (:func:`agrefine.reach.make_method`) and
called on batches of boxes: ``method(x_lo, x_hi, u_lo, u_hi)`` with ``x (N, n)``, ``u (N, p)``
returns boxes ``(lo (N, n), hi (N, n))`` containing every state reached at ``τ`` from ``[x_lo, x_hi]``
under a constant input in ``[u_lo, u_hi]`` and any disturbance in ``W`` (piecewise continuous in
time), widened by ``margin``; a box whose computation leaves the method's ``domain`` is returned as
``[-inf, inf]`` (sound: nothing is ever contained in it). Every box is counted in ``evaluations`` —
the paper's cost measure — and the unbounded ones in ``out_of_domain``.

:class:`ReachMethod` holds what every method shares (constructor, counters, the batch layout of
:meth:`ReachMethod.stacked`); :class:`JacobianReach` what the two methods on Jacobian bounds share
(the bounds, the per-box enclosure, the integration-error estimate). A new method subclasses one of
them, sets ``name``, ``needs`` and ``orders_corners``, and gets one line in
:data:`agrefine.reach.METHODS`.
"""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..problem.settings import ReachSettings
from ..systems import System, in_blocks

__all__ = ["ReachMethod", "JacobianReach"]


class ReachMethod(ABC):
    """A reach-box operator ``RS̄(τ, [x_lo, x_hi], [u_lo, u_hi])`` of ``system`` with ``W = [w_lo, w_hi]``.

    system: the model; tau: sampling period (s; one application of ``F`` in discrete time); w_lo,
    w_hi: ``(q,)`` disturbance bounds; steps: RK4 steps per period; margin: absolute widening of
    every box (state units) covering the integration error; domain: ``(lo, hi)`` ``(n,)``, the
    states where the method's assumptions hold (default: the model's ``domain``).
    """

    #: ``reach.method``'s name of the method.
    name: str = ""
    #: What the operator factory passes besides the common arguments: ``"signs"`` (orthant signs
    #: found or checked on the domain) or ``"jacobian"`` (the model's Jacobian bounds).
    needs: str = ""
    #: A box's corners are true trajectories, ordered in their initial state and input: the input
    #: searches may rule out pairs beyond an evaluated one (:mod:`agrefine.search`).
    orders_corners: bool = False
    #: The method computes reach tubes (:meth:`tube`), which the ``tube`` form of ``RS^AG1`` needs.
    gives_tubes: bool = False
    #: Boxes integrated together: larger batches are split so the RK4 arrays stay in cache.
    block: int = 512

    def __init__(self, system: System, tau: float, w_lo, w_hi, steps: int = ReachSettings.rk4_steps,
                 margin: float = ReachSettings.margin, domain=None):
        self.system = system
        self.tau = float(tau)
        self.w_lo = np.asarray(w_lo, dtype=float)
        self.w_hi = np.asarray(w_hi, dtype=float)
        self.steps = int(steps)
        self.margin = float(margin)
        self.domain = system.domain if domain is None else (np.asarray(domain[0], float), np.asarray(domain[1], float))
        self.evaluations = 0
        self.out_of_domain = 0
        # The orthant signs of states and inputs the searches key their caches on (all +1: no order).
        self.eps, self.delta = np.ones(system.n, dtype=int), np.ones(system.p, dtype=int)

    @abstractmethod
    def __call__(self, x_lo, x_hi, u_lo, u_hi):
        """Reach boxes for a batch: ``x (N, n)``, ``u (N, p)`` -> ``(lo (N, n), hi (N, n))``; counts ``N``."""

    def stacked(self, x, u):
        """:meth:`__call__` of a batch given one box above the other: ``x (2N, n)`` the rows ``x_lo`` then
        ``x_hi``, ``u (2N, p)`` likewise (the layout of :class:`~agrefine.obligations.AG1Starts`); ``N ≤ block``."""
        nbox = x.shape[0] // 2
        return self(x[:nbox], x[nbox:], u[:nbox], u[nbox:])

    def tube(self, x_lo, x_hi, u_lo, u_hi):
        """Reach tube of one box: ``(low (T, n), up (T, n), outside)`` bounding every trajectory at every
        half step of ``[0, τ]``; only where :attr:`gives_tubes`. Counted as one evaluation."""
        raise NotImplementedError(f"the {self.name} reach method gives no reach tubes")


class JacobianReach(ReachMethod):
    """A reach method on the model's Jacobian bounds, with a per-box a priori enclosure.

    jacobian: bounds as accepted by :func:`~agrefine.reach.enclosure.jacobian_bounds_over`;
    enclosure_iterations: tries to find the enclosure ``B`` of a box's tube before the box is
    unbounded (:func:`~agrefine.reach.enclosure.enclose`); the other arguments as for
    :class:`ReachMethod`.
    """

    needs = "jacobian"
    #: Box bounds are not trajectories and their Jacobian bounds differ per box: no ruling out by order.
    orders_corners = False

    def __init__(self, system: System, tau: float, w_lo, w_hi, jacobian, steps: int = ReachSettings.rk4_steps,
                 margin: float = ReachSettings.margin, domain=None, enclosure_iterations: int = 4):
        super().__init__(system, tau, w_lo, w_hi, steps=steps, margin=margin, domain=domain)
        self.jacobian = jacobian
        self.enclosure_iterations = int(enclosure_iterations)

    def __call__(self, x_lo, x_hi, u_lo, u_hi):
        x_lo, x_hi = np.atleast_2d(x_lo).astype(float), np.atleast_2d(x_hi).astype(float)
        u_lo, u_hi = np.atleast_2d(u_lo).astype(float), np.atleast_2d(u_hi).astype(float)
        self.evaluations += x_lo.shape[0]
        if x_lo.shape[0] == 0:
            return x_lo.copy(), x_hi.copy()
        return in_blocks(self._boxes, self.block, x_lo, x_hi, u_lo, u_hi)

    @abstractmethod
    def _boxes(self, x_lo, x_hi, u_lo, u_hi):
        """The boxes of one block (not counted here)."""

    @abstractmethod
    def integration_error(self, x_lo, x_hi, u_lo, u_hi) -> float:
        """Richardson estimate of the RK4 error on these boxes (``steps`` against ``4 steps``, the same
        Jacobian bounds), which the operator factory compares with ``margin / 4``; 0 in discrete time."""
