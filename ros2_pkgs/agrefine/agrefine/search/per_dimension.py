"""``refinement.input_search: per_dimension``: an input per symbol without enumerating the grid.

For input grids too large to enumerate (the centralized building: 5^8 = 390 625 inputs,
``config/building8_centralized.yaml``), where :mod:`agrefine.search`'s strategies keep
``(symbols × inputs)`` arrays. Inputs are δ-signed grid indices per dimension, states
ε-signed; only rows of the grid that are evaluated are ever decoded
(:class:`~agrefine.problem.input_grid.ProductGrid`).
"""
from __future__ import annotations

import numpy as np

from ..errors import ProblemError
from ..obligations import reach_ag2
from ..problem.input_grid import ProductGrid, product_axes
from .base import InputSearch
from .cache import signed_corners

__all__ = ["PerDimension"]


class PerDimension(InputSearch):
    """Per input dimension, never enumerating the grid: work per symbol grows with ``Σ|U_j|``, not ``Π|U_j|``.

    The step's inputs must be a product ``U_1 × … × U_J`` in grid order (a
    :class:`~agrefine.problem.input_grid.ProductGrid`, or an array that is one). In δ-signed input and
    ε-signed state coordinates both corners of a reach box are nondecreasing in every input
    (the property :class:`~agrefine.search.guided.Guided`'s pruning rests on): raising ``u_j``
    moves the box up, mostly in the state ``u_j`` drives. Per symbol:

    1. a Newton step: the step's linear model of the box centre (:meth:`model`, by finite
       differences at the plan cell's centre, ``1 + d + J`` evaluations once per plan step)
       gives the input centring the box in the target's bounding box, rounded per dimension
       to the grid; evaluated;
    2. the target box to aim at: the nearest one (least centre shift) at least as wide as that box;
    3. bisection per input dimension, all dimensions at once, one evaluation per round: for
       input ``u_j`` and the state it drives most, a box above the aimed box there closes the
       indices ``≥`` the current one, a box below it those ``≤``; the next index is the model's
       estimate within the indices still open; a dimension that fits (or is wider than the aimed
       box: no ``u_j`` helps) keeps its index. It ends when a box is valid, when no dimension
       moves, or after :attr:`rounds` evaluations.

    Every returned input was evaluated and its box passed the exact containment test
    (:meth:`BoxUnion.contains <agrefine.boxes.BoxUnion.contains>`), so the search is sound. It is
    not complete: the bisection takes the inputs' effect as decoupled and can miss a valid
    input that :class:`~agrefine.search.exhaustive.Exhaustive` finds (``tests/agrefine/test_per_dimension.py``
    counts how often on building8.yaml). The failed symbol's last box, near the target in the
    dimensions inputs can fix, tells ``split_dims: overshoot`` where to cut. Operators that do
    not order their corners (``orders_corners`` false) are refused.
    """

    #: Most evaluations per symbol and call (the bisection: about ``log2 |U_j| + 1`` per dimension).
    rounds = 8

    def __init__(self, reach, plan, budget=None):
        super().__init__(reach, plan, budget)
        self._model = {}  # plan step -> its linear model (:meth:`model`)

    def __call__(self, part, todo, target):
        if todo.size == 0 or target.empty:
            return np.full(todo.size, -1, dtype=int), 0
        if not self.reach.method.orders_corners:
            raise ProblemError(f"refinement.input_search per_dimension: needs a reach method whose corners are "
                               f"ordered (monotone), not {self.reach.method.name}")
        axes = product_axes(part.inputs)
        if axes is None:
            raise ProblemError("refinement.input_search per_dimension: needs the input values as a product grid in "
                               "grid order (input_order grid or reverse, no refine_inputs)")
        run = _PerDimensionRun(self, part, todo, target, ProductGrid(axes))
        return run.search(), run.hits

    def model(self, run):
        """The step's linear model of the ε-signed box centre, by finite differences at the plan cell's
        centre (``1 + d + J`` evaluations, once per step): ``(c0 (d,), m0 (d,), v0 (J,), G (d, d), S (d, J))``,
        centre ≈ ``c0 + G (m - m0) + S (v - v0)`` for a symbol of ε-signed centre ``m`` under δ-signed input ``v``."""
        k = run.part.k
        if k not in self._model:
            cell, d, nj = run.part.cell, run.part.cell.dim, run.sizes.size
            a0 = np.array([(n - 1) // 2 for n in run.sizes])
            probes = np.repeat(a0[None], 1 + d + nj, axis=0)
            x = np.repeat(((cell.lo + cell.hi) / 2)[None], 1 + d + nj, axis=0)
            h = (cell.hi - cell.lo) / 4
            x[1 + np.arange(d), np.arange(d)] += h
            for j, n in enumerate(run.sizes):
                probes[1 + d + j, j] = a0[j] + 1 if a0[j] + 1 < n else a0[j] - 1
            lo, hi = self.reach(run.cell, x, x, run.input_values(probes))
            lo, hi = lo[:, run.sub.modelled], hi[:, run.sub.modelled]
            centre = run.eps * (lo + hi) / 2
            dv = (run.signed_value(probes[1 + d:]) - run.signed_value(a0[None]))[np.arange(nj), np.arange(nj)]
            g = (centre[1:1 + d] - centre[0]).T / (run.eps * h)[None, :]
            sens = (centre[1 + d:] - centre[0]).T / np.where(dv != 0, dv, 1.0)[None, :]
            finite = lambda m: np.where(np.isfinite(m), m, 0.0)
            self._model[k] = (finite(centre[0]), run.eps * (cell.lo + cell.hi) / 2, run.signed_value(a0[None])[0],
                              finite(g), finite(sens))
            if self.budget is not None:
                self.budget()
        return self._model[k]


class _PerDimensionRun:
    """One :class:`PerDimension` call: the symbols ``todo`` of step ``part.k`` against ``target``."""

    def __init__(self, search, part, todo, target, grid):
        reach = search.reach
        self.search_, self.part, self.todo, self.target, self.grid = search, part, todo, target, grid
        self.reach, self.sub = reach, reach.sub
        self.cell, self.next_cell = search.plan[part.k], search.plan.next_cell(part.k)
        self.eps = reach.eps[self.sub.modelled].astype(float)
        delta = reach.delta[self.sub.inputs].astype(float)
        self.sizes = grid.sizes
        # Per dimension: grid index of the a-th smallest δ-signed value, and those values.
        self.order = [np.argsort(dl * ax, kind="stable") for dl, ax in zip(delta, grid.axes)]
        self.svals = [(dl * ax)[o] for dl, ax, o in zip(delta, grid.axes, self.order)]
        self.controlled = np.isin(self.sub.modelled, self.sub.controlled)
        self.t_lo, self.t_hi = self._signed(target.lo, target.hi)  # (B, d) the target's boxes
        self.b_lo, self.b_hi = self.t_lo.min(axis=0), self.t_hi.max(axis=0)
        self.hits = 0
        c = part.cache
        mine = np.isin(c.sym, part.ids[todo])
        self.known = {(int(s), int(i)): e for s, i, e in zip(c.sym[mine], c.inp[mine], np.flatnonzero(mine))}

    def _signed(self, lo, hi):
        pos = self.eps > 0
        return np.where(pos, lo, -hi), np.where(pos, hi, -lo)

    def input_values(self, a):
        """Input values ``(R, J)`` of δ-signed indices ``a (R, J)``."""
        return self.grid.values(self.grid_index(a))

    def grid_index(self, a):
        return np.stack([self.order[j][a[:, j]] for j in range(a.shape[1])], axis=1)

    def signed_value(self, a):
        return np.stack([self.svals[j][a[:, j]] for j in range(a.shape[1])], axis=1)

    def evaluate(self, rows, a):
        """Boxes of the pairs ``(todo[rows], a)`` (cached, else evaluated and cached): ``(valid (R,),
        z_lo, z_hi (R, d))``, ``π_I(RS^AG2)`` ε-signed."""
        part, sub = self.part, self.sub
        sym = self.todo[rows]
        ids, flat = part.ids[sym], self.grid.flat(self.grid_index(a))
        entry = np.array([self.known.get((int(s), int(f)), -1) for s, f in zip(ids, flat)], dtype=np.int64)
        miss = np.flatnonzero(entry < 0)
        self.hits += int(entry.size - miss.size)
        if miss.size:
            ms = sym[miss]
            lo, hi = self.reach(self.cell, part.lo[ms], part.hi[ms], self.input_values(a[miss]))
            lo2, hi2, empty = reach_ag2(sub, self.next_cell, lo, hi)
            z_up, z_low = signed_corners(part.lo[ms], part.hi[ms], self.eps)
            start = len(part.cache)
            part.cache.add(sym=ids[miss], z_up=z_up, z_low=z_low, inp=flat[miss], lo=lo2, hi=hi2,
                           raw_lo=lo[:, sub.modelled], raw_hi=hi[:, sub.modelled], empty=empty)
            entry[miss] = start + np.arange(miss.size)
            for s, f, e in zip(ids[miss], flat[miss], entry[miss]):
                self.known[(int(s), int(f))] = int(e)
            if self.search_.budget is not None:
                self.search_.budget()
        c = part.cache
        lo, hi = c.lo[entry], c.hi[entry]
        valid = ~c.empty[entry] & self.target.contains(lo, hi)
        return (valid, *self._signed(lo, hi))

    def search(self):
        t, nj = self.todo.size, self.sizes.size
        choice = np.full(t, -1, dtype=int)
        c = self.controlled
        c0, m0, v0, g, sens = self.search_.model(self)
        g, sens = g[c], sens[c]  # (dc, d), (dc, J)
        drives = np.argmax(np.abs(sens), axis=0)  # (J,) the controlled state each input drives most
        # Newton step from the model towards the centre of the target's bounding box.
        z_up, z_low = signed_corners(self.part.lo[self.todo], self.part.hi[self.todo], self.eps)
        centre = c0[c] + ((z_up + z_low) / 2 - m0) @ g.T
        need = (self.b_lo[c] + self.b_hi[c]) / 2 - centre
        a = self._nearest(v0[None] + np.linalg.lstsq(sens, need.T, rcond=None)[0].T)
        rows = np.arange(t)
        lo_j, hi_j = np.zeros_like(a), np.repeat((self.sizes - 1)[None], t, axis=0)  # per input: indices open
        for round_ in range(self.search_.rounds):
            valid, z_lo, z_hi = self.evaluate(rows, a)
            self._take(choice, rows, a, valid)
            keep = ~valid
            if round_ == 0:  # aim at the target box nearest to the first box that is wide enough for it
                aim_lo, aim_hi = self._aim(z_lo, z_hi)
            rows, a, lo_j, hi_j, z_lo, z_hi = (x[keep] for x in (rows, a, lo_j, hi_j, z_lo, z_hi))
            aim_lo, aim_hi = aim_lo[keep], aim_hi[keep]
            if rows.size == 0:
                break
            # Per input j, the state it drives against the aimed box: too high -> only smaller u_j,
            # too low -> only greater, inside (or wider than the box: no u_j helps) -> keep u_j.
            zl, zh = z_lo[:, c][:, drives], z_hi[:, c][:, drives]
            al, ah = aim_lo[:, drives], aim_hi[:, drives]
            high, low = (zh > ah) & (zl >= al), (zl < al) & (zh <= ah)
            hi_j = np.where(high, a - 1, hi_j)
            lo_j = np.where(low, a + 1, lo_j)
            gain = sens[drives, np.arange(nj)][None]
            shift = ((al + ah) - (zl + zh)) / 2 / np.where(gain > 1e-12, gain, np.inf)
            v = self.signed_value(a)
            target_idx = self._nearest(v + shift)
            nxt = np.where(high | low, np.clip(target_idx, lo_j, hi_j), a)
            nxt = np.where((lo_j > hi_j) | (high & (nxt >= a)) | (low & (nxt <= a)), a, nxt)  # exhausted: stays
            moved = np.any(nxt != a, axis=1)
            rows, a, lo_j, hi_j = rows[moved], nxt[moved], lo_j[moved], hi_j[moved]
            aim_lo, aim_hi = aim_lo[moved], aim_hi[moved]
            if rows.size == 0:
                break
        return choice

    def _take(self, choice, rows, a, valid):
        """Record input ``a`` (δ-signed indices) as the choice of the rows ``rows`` where ``valid``."""
        if valid.any():
            choice[rows[valid]] = self.grid.flat(self.grid_index(a[valid]))

    def _nearest(self, v):
        """The δ-signed grid indices ``(R, J)`` nearest to δ-signed values ``v (R, J)``."""
        return np.stack([np.abs(self.svals[j][None, :] - v[:, j:j + 1]).argmin(axis=1)
                         for j in range(v.shape[1])], axis=1)

    def _aim(self, z_lo, z_hi):
        """Per box ``(R, d)`` (ε-signed), the target box to aim at: of those at least as wide in every
        controlled dimension (else all), the one needing the least shift. Returns ``(lo, hi) (R, dc)``."""
        c = self.controlled
        t_lo, t_hi = self.t_lo[:, c], self.t_hi[:, c]
        widths, which = np.unique(t_hi - t_lo, axis=0, return_inverse=True)  # the target's few box shapes
        fits = np.all(widths[None] >= (z_hi - z_lo)[:, None, c] - 1e-12, axis=2)[:, which.reshape(-1)]  # (R, B)
        fits[~fits.any(axis=1)] = True
        centre = ((z_lo + z_hi)[:, c] / 2).astype(np.float32)
        shift = np.abs(((t_lo + t_hi) / 2).astype(np.float32)[None] - centre[:, None, :]).max(axis=2)  # (R, B)
        b = np.where(fits, shift, np.inf).argmin(axis=1)
        return t_lo[b], t_hi[b]
