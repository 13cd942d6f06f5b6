"""The coarse abstraction a plan search plans on: cells of ``state_space``'s grid and their successors.

Per subsystem ``i``, on the states it controls (``I_i^c``; the subsystems' controlled states partition
the state vector, so a cell of the whole grid is one controlled cell per subsystem): a node is a cell of
the grid projected on ``I_i^c``, the rest of the state in ``X`` (unknown while planning). Its reach set is
``RS_i^AG1`` of the whole cell (the symbol ``π_{I_i}`` of it) under each input of ``U_i``, the foreign inputs
over ``U`` (the sound operator of the problem: :func:`agrefine.obligations.make_reach`'s reach method).

- **Transitions.** ``c → c'`` (``c'`` a neighbour: every controlled index within one of ``c``'s) when the
  box of some input meets ``c'`` with positive measure. The boxes are sound, so a transition left out is
  impossible from every state of ``c``: a plan the abstraction excludes is infeasible, for any refinement.
- **Dwell.** How many periods the plan stays in ``c`` before ``c'``: ``max_j ⌈w_j / v_j⌉`` over the states in
  which ``c'`` differs (``w_j`` the cell's width), ``v_j`` the fastest progress toward ``c'`` per period of a
  trajectory from a lattice of points of ``c`` (the other states at the centre of ``X``, the foreign inputs and
  the disturbance at the centre of their ranges) under an input of ``U_i`` whose box meets ``c'`` (one RK4
  step per period). An estimate, optimistic by construction (the fastest point, each state on its own);
  the search adds periods where a refinement fails.

Nodes are evaluated all at once (:data:`MAX_COARSE_EVALUATIONS` bounds them), counted as reach
evaluations of the search.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from ..boxes import Box
from ..errors import ProblemError
from ..systems import flow

__all__ = ["SubsystemAbstraction", "MAX_COARSE_EVALUATIONS", "MAX_PLANNED_STATES", "cell_box"]

#: Most reach sets of whole cells a plan search evaluates for one subsystem (nodes × inputs).
MAX_COARSE_EVALUATIONS = 2_000_000
#: Most states a subsystem may control for the plan search (a node has ``3^d - 1`` neighbours).
MAX_PLANNED_STATES = 6
#: Points per cell whose trajectories estimate the dwell (a lattice, about this many).
SAMPLE_POINTS = 64


def cell_box(grid, idx) -> Box:
    """The cell of ``grid`` (per state, its sorted boundaries) with index tuple ``idx``."""
    return Box([grid[j][i] for j, i in enumerate(idx)], [grid[j][i + 1] for j, i in enumerate(idx)])


class SubsystemAbstraction:
    """The coarse abstraction of subsystem ``sub`` of ``problem`` on its controlled states (see module).

    ``dims``: the controlled states (sorted); ``shape``: cells per controlled state; a node is a flat index
    (C order) into ``shape``. ``free (nodes,)``: the nodes the search may use. ``edges(node)``:
    ``[(neighbour, dwell)]``. ``method``: the reach method (its ``evaluations`` count the coarse boxes).
    """

    def __init__(self, problem, sub, method, free=None):
        self.problem, self.sub, self.method = problem, sub, method
        self.dims = np.sort(np.asarray(sub.controlled, dtype=int))
        if self.dims.size > MAX_PLANNED_STATES:
            raise ProblemError(f"spec: subsystem {sub.name} controls {self.dims.size} states; a plan search handles "
                               f"at most {MAX_PLANNED_STATES} per subsystem")
        self.bounds = [np.asarray(problem.grid[j], dtype=float) for j in self.dims]
        self.shape = tuple(b.size - 1 for b in self.bounds)
        self.nodes = math.prod(self.shape)
        self.free = np.ones(self.nodes, dtype=bool) if free is None else np.asarray(free, dtype=bool)
        inputs = np.asarray(sub.input_values, dtype=float)
        if self.free.sum() * inputs.shape[0] > MAX_COARSE_EVALUATIONS:
            raise ProblemError(f"spec: the coarse abstraction of {sub.name} needs {int(self.free.sum())} cells x "
                               f"{inputs.shape[0]} inputs reach sets, more than {MAX_COARSE_EVALUATIONS}")
        self.inputs = inputs
        self._offsets = np.array([o for o in itertools.product((-1, 0, 1), repeat=self.dims.size) if any(o)])
        self._edges = None

    # -- cells ------------------------------------------------------------------------------

    def index(self, node) -> tuple:
        return np.unravel_index(node, self.shape)

    def node(self, idx) -> int:
        return int(np.ravel_multi_index(tuple(int(i) for i in idx), self.shape))

    def node_of(self, box: Box) -> int:
        """The node of a cell of the grid (``box`` over all states)."""
        idx = [int(np.argmin(np.abs(b[:-1] - box.lo[j]))) for b, j in zip(self.bounds, self.dims)]
        return self.node(idx)

    def nodes_inside(self, box: Box) -> np.ndarray:
        """The free nodes whose cell lies in ``box`` (over all states)."""
        per = []
        for b, j in zip(self.bounds, self.dims):
            tol = 1e-12 * max(1.0, float(np.max(np.abs(b))))
            per.append(np.flatnonzero((b[:-1] >= box.lo[j] - tol) & (b[1:] <= box.hi[j] + tol)))
        if any(p.size == 0 for p in per):
            return np.zeros(0, dtype=int)
        mesh = np.stack(np.meshgrid(*per, indexing="ij"), axis=-1).reshape(-1, len(per))
        nodes = np.ravel_multi_index(tuple(mesh.T), self.shape)
        return np.sort(nodes[self.free[nodes]])

    def lo_hi(self, nodes):
        """``(lo, hi)`` ``(N, |dims|)`` of the nodes' cells."""
        idx = np.stack(np.unravel_index(np.asarray(nodes, dtype=int), self.shape), axis=1)
        lo = np.stack([b[idx[:, j]] for j, b in enumerate(self.bounds)], axis=1)
        hi = np.stack([b[idx[:, j] + 1] for j, b in enumerate(self.bounds)], axis=1)
        return lo, hi

    # -- the abstraction --------------------------------------------------------------------

    def edges(self, node: int) -> list:
        """``[(neighbour, dwell)]`` of ``node`` (every node is evaluated on the first call)."""
        if self._edges is None:
            self._edges = self._build()
        return self._edges.get(int(node), [])

    def _build(self) -> dict:
        prob, sub = self.problem, self.sub
        nodes = np.flatnonzero(self.free)
        m = self.inputs.shape[0]
        c_lo, c_hi = self.lo_hi(nodes)
        x_lo = np.repeat(prob.x_lo[None], nodes.size, axis=0)
        x_hi = np.repeat(prob.x_hi[None], nodes.size, axis=0)
        x_lo[:, self.dims], x_hi[:, self.dims] = c_lo, c_hi
        u_lo = np.repeat(prob.u_lo[None], nodes.size * m, axis=0)
        u_hi = np.repeat(prob.u_hi[None], nodes.size * m, axis=0)
        u = np.tile(self.inputs, (nodes.size, 1))
        u_lo[:, sub.inputs], u_hi[:, sub.inputs] = u, u
        r_lo, r_hi = self.method(np.repeat(x_lo, m, axis=0), np.repeat(x_hi, m, axis=0), u_lo, u_hi)
        r_lo = r_lo[:, self.dims].reshape(nodes.size, m, -1)
        r_hi = r_hi[:, self.dims].reshape(nodes.size, m, -1)
        bounded = np.all(np.isfinite(r_lo) & np.isfinite(r_hi), axis=2)  # (N, M)
        width = c_hi - c_lo                                                  # (N, d)
        speed_up, speed_down = self._speeds(c_lo, c_hi)                      # (N, M, d) ≥ 0
        idx = np.stack(np.unravel_index(nodes, self.shape), axis=1)           # (N, d)
        out = {}
        for o in self._offsets:
            nb = idx + o
            inside = np.all((nb >= 0) & (nb < np.array(self.shape)), axis=1)
            if not inside.any():
                continue
            nb_c = np.clip(nb, 0, np.array(self.shape) - 1)
            n_lo = np.stack([b[nb_c[:, j]] for j, b in enumerate(self.bounds)], axis=1)
            n_hi = np.stack([b[nb_c[:, j] + 1] for j, b in enumerate(self.bounds)], axis=1)
            meets = np.all((r_lo < n_hi[:, None, :]) & (r_hi > n_lo[:, None, :]), axis=2) & bounded  # (N, M)
            moving = np.flatnonzero(o)
            periods = np.zeros(nodes.size)
            for j in moving:
                v = np.where(meets, (speed_up if o[j] > 0 else speed_down)[:, :, j], 0.0).max(axis=1)
                with np.errstate(divide="ignore"):
                    periods = np.maximum(periods, np.where(v > 0, width[:, j] / np.where(v > 0, v, 1), np.inf))
            nb_node = np.ravel_multi_index(tuple(nb_c.T), self.shape)
            use = inside & meets.any(axis=1) & np.isfinite(periods) & self.free[nb_node]
            for a, b, d in zip(nodes[use], nb_node[use], periods[use]):
                out.setdefault(int(a), []).append((int(b), max(1, int(math.ceil(d - 1e-9)))))
        for a in out:
            out[a].sort()
        return out

    def _speeds(self, c_lo, c_hi):
        """``(up, down)`` ``(N, M, d)``: per node and input, the fastest progress per period (≥ 0) up and
        down each controlled state over a lattice of :data:`SAMPLE_POINTS` points of the cell (see module)."""
        prob, sub = self.problem, self.sub
        d, m = self.dims.size, self.inputs.shape[0]
        per = max(2, int(round(SAMPLE_POINTS ** (1 / d))))
        frac = (np.arange(per) + 0.5) / per
        lattice = np.stack(np.meshgrid(*([frac] * d), indexing="ij"), axis=-1).reshape(-1, d)   # (S, d)
        s = lattice.shape[0]
        up, down = np.zeros((c_lo.shape[0], m, d)), np.zeros((c_lo.shape[0], m, d))
        chunk = max(1, (1 << 16) // (s * m))  # rows of one flow call: bounded memory
        for a in range(0, c_lo.shape[0], chunk):
            lo, hi = c_lo[a:a + chunk], c_hi[a:a + chunk]
            nodes = lo.shape[0]
            pts = lo[:, None, :] + lattice[None] * (hi - lo)[:, None, :]                       # (N, S, d)
            x = np.repeat(((prob.x_lo + prob.x_hi) / 2)[None], nodes * s * m, axis=0)
            x[:, self.dims] = np.repeat(pts.reshape(-1, d), m, axis=0)
            u = np.repeat(((prob.u_lo + prob.u_hi) / 2)[None], nodes * s * m, axis=0)
            u[:, sub.inputs] = np.tile(self.inputs, (nodes * s, 1))
            w = np.repeat(((prob.w_lo + prob.w_hi) / 2)[None], nodes * s * m, axis=0)
            with np.errstate(all="ignore"):
                end = flow(prob.system, x, u, w, prob.tau, 1)
            move = np.nan_to_num((end - x)[:, self.dims].reshape(nodes, s, m, d), nan=0.0)
            up[a:a + chunk], down[a:a + chunk] = np.maximum(move, 0).max(axis=1), np.maximum(-move, 0).max(axis=1)
        return up, down
