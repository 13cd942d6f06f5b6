"""The assume-guarantee reach sets ``RS_i^AG1`` and ``RS_i^AG2`` (Sec. 3.2), batched.

``RS_i^AG1(s_i, u_i) = RS̄(τ, σ^k ∩ π_{I_i}^{-1}(s_i), U ∩ π_{J_i}^{-1}(u_i))``: the *whole*
system evolves from the plan cell with the modelled states restricted to the symbol
(A/G obligation 1: the unobserved states start in ``π_K(σ^k)``) under the subsystem's
input and every foreign input in its range. Unobserved states are not frozen.

``RS_i^AG2`` intersects the observed dimensions ``I_i^o`` with ``σ^{k+1}`` (A/G
obligation 2); an empty intersection makes the pair invalid.

:func:`ag1_sets` gives the sets ``RS_i^AG1`` starts from (:class:`AG1Starts` the same, stacked, with the
plan cell's rows kept). An :class:`AG1Reach` is the ``RS_i^AG1`` operator of one subsystem, built on a
reach method (:mod:`agrefine.reach`), whose evaluation counters it shares: ``form(cell, sym_lo, sym_hi,
inputs)`` returns, for a batch of pairs (symbol, input) of the plan step whose cell is ``σ^k``, boxes
``(N, n)`` of the full state space that contain ``RS_i^AG1``. :data:`FORMS` maps ``reach.operator`` to
the form:

- ``exact`` (:class:`ExactAG1`): the definition, ``RS̄`` of the whole system;
- ``tube`` (:class:`TubeAG1`): only the subsystem's states integrated, against a
  reach tube of the others (monotone method only).
"""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .boxes import Box
from .errors import ProblemError
from .reach import make_method
from .systems import in_blocks, rk4

__all__ = ["ag1_sets", "AG1Starts", "reach_ag2", "AG1Reach", "ExactAG1", "TubeAG1", "SharedTubes", "FORMS",
           "make_reach"]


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

class AG1Reach(ABC):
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

    @abstractmethod
    def __call__(self, cell: Box, sym_lo, sym_hi, inputs):
        """Boxes ``(lo, hi)`` ``(N, n)`` containing ``RS_i^AG1`` of each pair.

        cell: ``σ^k`` (n,); sym_lo, sym_hi: ``(N, |I_i|)`` symbols; inputs: ``(N, |J_i|)``.
        """


class ExactAG1(AG1Reach):
    """``RS_i^AG1`` by its definition: ``RS̄`` of the whole system from ``σ^k ∩ π_{I_i}^{-1}(s_i)``
    under ``U ∩ π_{J_i}^{-1}(u_i)`` (:func:`ag1_sets`, stacked by :class:`AG1Starts`); a batch of at
    most ``block`` boxes goes to the method's :meth:`~agrefine.reach.base.ReachMethod.stacked` as it is."""

    def __call__(self, cell, sym_lo, sym_hi, inputs):
        x, u = self.starts(cell, sym_lo, sym_hi, inputs)
        nbox = x.shape[0] // 2
        if nbox <= self.method.block:
            return self.method.stacked(x, u)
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

    method: a reach method that gives tubes (``gives_tubes``: :class:`~agrefine.reach.MonotoneReach`).
    shared: optional :class:`SharedTubes` of the problem: the subsystems refined in one process compute each
    cell's tube once (the same function of the same cell, ``U`` and settings: the same bits); each subsystem
    still counts its tube of a cell as one evaluation, the call of the operator that its own node makes in the
    distributed graph, so the counts do not depend on what else runs in the process.
    """

    def __init__(self, method, sub, u_lo, u_hi, shared=None):
        super().__init__(method, sub, u_lo, u_hi)
        self.shared = shared
        self.dims = sub.modelled
        self.restriction = method.system.restricted(self.dims)
        self.deps = self.restriction.deps
        self.others = np.setdiff1d(self.deps, self.dims)  # states taken from the tube
        self._pos_dims = np.searchsorted(self.deps, self.dims)
        self._pos_others = np.searchsorted(self.deps, self.others)
        self._tubes = {}

    def tube(self, cell: Box):
        """``(low, up, outside)`` of :meth:`MonotoneReach.tube` from ``cell`` under ``U``, cached per cell."""
        key = (np.asarray(cell.lo, float).tobytes(), np.asarray(cell.hi, float).tobytes())
        if key not in self._tubes:
            tube = self.shared.get(self.method, key, self.u_lo, self.u_hi) if self.shared is not None else None
            if tube is None:
                tube = self.method.tube(cell.lo, cell.hi, self.u_lo, self.u_hi)
                if self.shared is not None:
                    self.shared.put(self.method, key, self.u_lo, self.u_hi, tube)
            else:
                self.method.evaluations += 1  # this subsystem's call of the operator (see the class)
            self._tubes[key] = tube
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
        compiled = self.restriction.flow  # the model's own compiled rk4 of f_dims (same steps)
        if compiled is not None and m.system.kind == "continuous":
            xt, mn, mx = compiled(x0[:, d], others, u, w, m.tau, m.steps)[:3]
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
        bind, rhs = self.restriction.bind, self.restriction.rhs  # u, w are held over the period
        g = bind(u, w) if bind is not None else (lambda xs: rhs(xs, u, w))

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


class SharedTubes:
    """The reach tubes (:meth:`MonotoneReach.tube`) of one problem's plan cells, for the :class:`TubeAG1` of
    every subsystem refined in one process (``problem.shared["tube"]``). A tube is a function of the model, the
    method's settings (its class, orthant signs, RK4 steps, period, domain, the corners' disturbances), the cell
    and ``U``; an entry is keyed on all of them (the model by identity: a problem given another model keeps its
    store, not its tubes). At most :data:`MAX_BYTES` of tubes are kept (the oldest go first)."""

    #: Bytes of tube arrays kept (a tube of ``n`` states is ``2 (2 rk4_steps + 1) n`` floats).
    MAX_BYTES = 64 * 2 ** 20

    def __init__(self):
        self._tubes, self._bytes, self._systems = {}, 0, {}

    def _key(self, method, cell_key, u_lo, u_hi):
        m = method
        self._systems[id(m.system)] = m.system  # kept while its tubes are: its id is not reused
        return (id(m.system), type(m).__name__, m.steps, m.tau, m.eps.tobytes(), m.delta.tobytes(),
                m.w_low.tobytes(), m.w_up.tobytes(), m.domain[0].tobytes(), m.domain[1].tobytes(), cell_key,
                u_lo.tobytes(), u_hi.tobytes())

    def get(self, method, cell_key, u_lo, u_hi):
        """The tube of ``cell_key`` (the cell's bounds as bytes) under ``U = [u_lo, u_hi]``, or ``None``."""
        return self._tubes.get(self._key(method, cell_key, u_lo, u_hi))

    def put(self, method, cell_key, u_lo, u_hi, tube):
        low, up, _ = tube
        for a in (low, up):
            a.flags.writeable = False  # read by every subsystem that shares it
        self._tubes[self._key(method, cell_key, u_lo, u_hi)] = tube
        self._bytes += low.nbytes + up.nbytes
        while self._bytes > self.MAX_BYTES and len(self._tubes) > 1:
            old_low, old_up, _ = self._tubes.pop(next(iter(self._tubes)))
            self._bytes -= old_low.nbytes + old_up.nbytes


#: ``reach.operator`` -> the form of ``RS_i^AG1``.
FORMS = {"exact": ExactAG1, "tube": TubeAG1}


def make_reach(problem, subsystem, operator: str = None, rk4_steps: int = None):
    """A fresh (zero-count) sound ``RS_i^AG1`` operator of ``subsystem`` (:class:`AG1Reach`).

    operator: its form (default: the file's ``reach.operator``), ``exact`` or ``tube``
    (``tube`` needs the monotone method's reach tubes); rk4_steps: as for :func:`~agrefine.reach.make_method`.
    """
    operator = operator or problem.reach.operator
    method = make_method(problem, rk4_steps)
    if operator == "tube" and not method.gives_tubes:
        raise ProblemError(f"reach.operator tube: needs the monotone method's reach tubes, not {method.name}")
    if method.name == "linear" and subsystem.foreign_inputs.size:
        names = ", ".join(problem.system.inputs[j] for j in subsystem.foreign_inputs)
        raise ProblemError(f"reach.method linear: subsystem {subsystem.name} has foreign inputs ({names}), which range "
                           f"over U; the linear method takes one input value per box")
    if operator == "tube":
        shared = problem.shared.setdefault("tube", SharedTubes())
        return TubeAG1(method, subsystem, problem.u_lo, problem.u_hi, shared=shared)
    return FORMS[operator](method, subsystem, problem.u_lo, problem.u_hi)
