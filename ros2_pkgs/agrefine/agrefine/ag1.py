"""The forms of ``RS_i^AG1`` (:mod:`agrefine.obligations`): one interface, a registry.

An :class:`AG1Reach` is the ``RS_i^AG1`` operator of one subsystem, built on a reach
method's operator (:data:`agrefine.reach.METHODS`), whose evaluation counters it
shares. ``form(cell, sym_lo, sym_hi, inputs)`` returns, for a batch of pairs (symbol,
input) of the plan step whose cell is ``σ^k``, boxes ``(N, n)`` of the full state space
that contain ``RS_i^AG1``. :data:`FORMS` maps ``reach.operator`` to the form:

- ``exact`` (:class:`ExactAG1`): the definition, ``RS̄`` of the whole system;
- ``tube`` (:class:`TubeAG1`): only the subsystem's states integrated, against a
  reach tube of the others (monotone method only).
"""
from __future__ import annotations

import numpy as np

from .boxes import Box
from .obligations import AG1Starts
from .systems import in_blocks, rk4

__all__ = ["AG1Reach", "ExactAG1", "TubeAG1", "FORMS"]


class AG1Reach:
    """``RS_i^AG1`` of subsystem ``sub`` on the reach operator ``method``.

    u_lo, u_hi: ``(p,)`` bounds of ``U`` (the foreign inputs' range). ``evaluations`` and
    ``out_of_domain`` are the method's counters; ``eps``, ``delta`` its orthant signs; ``starts``
    the sets it starts from (:class:`~agrefine.obligations.AG1Starts`).
    """

    def __init__(self, method, sub, u_lo, u_hi):
        self.method = method
        self.sub = sub
        self.u_lo, self.u_hi = np.asarray(u_lo, float), np.asarray(u_hi, float)
        self.starts = AG1Starts(sub, self.u_lo, self.u_hi)

    @property
    def evaluations(self) -> int:
        return self.method.evaluations

    @property
    def out_of_domain(self) -> int:
        return self.method.out_of_domain

    @property
    def eps(self) -> np.ndarray:
        return self.method.eps

    @property
    def delta(self) -> np.ndarray:
        return self.method.delta

    def __call__(self, cell: Box, sym_lo, sym_hi, inputs):
        """Boxes ``(lo, hi)`` ``(N, n)`` containing ``RS_i^AG1`` of each pair.

        cell: ``σ^k`` (n,); sym_lo, sym_hi: ``(N, |I_i|)`` symbols; inputs: ``(N, |J_i|)``.
        """
        raise NotImplementedError


class ExactAG1(AG1Reach):
    """``RS_i^AG1`` by its definition: ``RS̄`` of the whole system from ``σ^k ∩ π_{I_i}^{-1}(s_i)``
    under ``U ∩ π_{J_i}^{-1}(u_i)`` (:func:`~agrefine.obligations.ag1_sets`, stacked by
    :class:`~agrefine.obligations.AG1Starts`). A method with ``stacked`` (the monotone one) takes the
    stacked rows of a batch of at most ``block`` boxes as they are."""

    def __init__(self, method, sub, u_lo, u_hi):
        super().__init__(method, sub, u_lo, u_hi)
        self._stacked = getattr(method, "stacked", None)

    def __call__(self, cell, sym_lo, sym_hi, inputs):
        x, u = self.starts(cell, sym_lo, sym_hi, inputs)
        nbox = x.shape[0] // 2
        if self._stacked is not None and nbox <= self.method.block:
            return self._stacked(x, u)
        return self.method(x[:nbox], x[nbox:], u[:nbox], u[nbox:])


class TubeAG1(AG1Reach):
    """``RS_i^AG1`` integrating only the subsystem's states against a reach tube of the rest.

    For the plan cell ``σ^k``, the two corner trajectories of the *whole* system from
    ``σ^k`` under every input in ``U`` and disturbance in ``W`` bound every state at
    every time in ``[0, τ]`` (monotonicity); that tube is computed once per cell (one
    counted evaluation, :meth:`MonotoneReach.tube`). A box of the subsystem is then
    evaluated by integrating only its modelled states ``I_i`` with ``f_{I_i}``
    (:meth:`System.restricted`), the other states it depends on held at the tube's
    ε-lower (resp. ε-upper) values for the ε-lower (upper) corner. Sound by the same
    comparison argument; at most as tight as :class:`ExactAG1` because the tube lets the
    unobserved states see every input. Each evaluation costs ``O(|deps|)`` instead of ``O(n)``.

    method: a :class:`~agrefine.reach.MonotoneReach` (its corner trajectories and counters).
    """

    def __init__(self, method, sub, u_lo, u_hi):
        super().__init__(method, sub, u_lo, u_hi)
        self.dims = sub.modelled
        self.deps, self.rhs_dims = method.system.restricted(self.dims)
        self.others = np.setdiff1d(self.deps, self.dims)  # states taken from the tube
        self._pos_dims = np.searchsorted(self.deps, self.dims)
        self._pos_others = np.searchsorted(self.deps, self.others)
        self._tubes = {}

    def tube(self, cell: Box):
        """``(low, up, outside)`` of :meth:`MonotoneReach.tube` from ``cell`` under ``U``, cached per cell."""
        key = (np.asarray(cell.lo, float).tobytes(), np.asarray(cell.hi, float).tobytes())
        if key not in self._tubes:
            self._tubes[key] = self.method.tube(cell.lo, cell.hi, self.u_lo, self.u_hi)
        return self._tubes[key]

    def __call__(self, cell, sym_lo, sym_hi, inputs):
        x, u = self.starts(cell, sym_lo, sym_hi, inputs)
        nbox = x.shape[0] // 2
        x_lo, x_hi, u_lo, u_hi = x[:nbox], x[nbox:], u[:nbox], u[nbox:]
        return in_blocks(lambda *boxes: self._boxes(cell, *boxes), self.method.block, x_lo, x_hi, u_lo, u_hi)

    def _boxes(self, cell, x_lo, x_hi, u_lo, u_hi):
        m, d = self.method, self.dims
        low, up, tube_bad = self.tube(cell)
        nbox = x_lo.shape[0]
        if nbox == 0:
            return x_lo.copy(), x_hi.copy()
        x0, u, w = m.corners(x_lo, x_hi, u_lo, u_hi)
        # The tube's values of the other states, per row and node: (2 nbox, T, |others|).
        others = np.concatenate([np.broadcast_to(low[None, :, self.others], (nbox,) + low[:, self.others].shape),
                                 np.broadcast_to(up[None, :, self.others], (nbox,) + up[:, self.others].shape)])
        compiled = getattr(self.rhs_dims, "flow", None)  # the model's own compiled rk4 of f (same steps)
        if compiled is not None and m.system.kind == "continuous":
            xt, mn, mx = compiled(x0[:, d], others, u, w, m.tau, m.steps)
        else:
            xt, mn, mx = self._integrate(x0[:, d], others, u, w)
        # NaN fails both comparisons, so it counts as outside.
        outside = ~(np.all(mn >= m.domain[0][d], axis=1) & np.all(mx <= m.domain[1][d], axis=1))
        low_end = np.repeat(low[-1][None], nbox, axis=0)
        up_end = np.repeat(up[-1][None], nbox, axis=0)
        low_end[:, d], up_end[:, d] = xt[:nbox], xt[nbox:]
        return m.span(low_end, up_end, outside[:nbox] | outside[nbox:] | tube_bad)

    def _integrate(self, x_dims, others, u, w):
        """``(x_end, lo, hi)`` ``(N, |dims|)``: :func:`rk4` of ``f_dims`` from ``x_dims`` with the other
        states at every node from ``others`` ``(N, T, |others|)``, and the stage states' min/max
        (discrete time: one application, at node 0)."""
        m = self.method
        xd = np.zeros((x_dims.shape[0], self.deps.size))
        bind = getattr(self.rhs_dims, "bind", None)  # u, w are held over the period
        g = bind(u, w) if bind is not None else (lambda xs: self.rhs_dims(xs, u, w))

        def f(xs, node):
            xd[:, self._pos_dims] = xs
            xd[:, self._pos_others] = others[:, node]
            return g(xd)

        if m.system.kind == "discrete":
            xt = f(x_dims, 0)
            return xt, xt, xt
        bounds = []
        xt = rk4(f, x_dims, m.tau, m.steps, lambda mn, mx: bounds.append((mn, mx)))
        return (xt,) + bounds[0]


#: ``reach.operator`` -> the form of ``RS_i^AG1``.
FORMS = {"exact": ExactAG1, "tube": TubeAG1}
