"""Composition of local controllers (Sec. 5): the operator ⋒, ``d_i``, ``C_c`` and ``C_c^X``.

``X_i ⋒ X_j`` keeps the largest boxes over ``I_i ∪ I_j`` whose projections lie in a
symbol of each operand. For boxes this is, for every pair of symbols that overlap
with positive measure on the common dimensions ``I_i ∩ I_j``, the box that equals
``s_i`` on ``I_i \\ I_j``, ``s_j`` on ``I_j \\ I_i`` and ``s_i ∩ s_j`` on the common ones;
for partitions the result is a partition (Prop. 5).

The runtime controller ``C_c^X(x, k) = C_c(H(x))`` needs only ``d_i(H(x))``: the
valid symbol of subsystem ``i`` at step ``k`` that contains ``π_{I_i}(x)``. It is
computed directly from the local controllers, without enumerating ``X_c``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .boxes import volume
from .errors import CompositionError

__all__ = ["SymbolSet", "compose", "compose_all", "decompose", "connected_groups", "ComposedController",
           "region_phrase"]


@dataclass
class SymbolSet:
    """Boxes over the state dimensions ``dims`` (sorted 0-based indices): ``lo, hi (N, |dims|)``."""

    dims: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def __post_init__(self):
        self.dims = np.asarray(self.dims, dtype=int)
        self.lo = np.asarray(self.lo, dtype=float).reshape(-1, self.dims.size)
        self.hi = np.asarray(self.hi, dtype=float).reshape(-1, self.dims.size)

    def __len__(self):
        return self.lo.shape[0]


def compose(a: SymbolSet, b: SymbolSet, max_boxes: int = 5_000_000) -> SymbolSet:
    """``a ⋒ b`` (Eq. 13–14), vectorised over all pairs of symbols."""
    # union1d / intersect1d of the sorted, distinct dims (not those functions: they import numpy.ma).
    a_dims, b_dims = set(a.dims.tolist()), set(b.dims.tolist())
    shared = np.array([i in b_dims for i in a.dims.tolist()], dtype=bool).reshape(a.dims.shape)
    dims = np.sort(np.concatenate([a.dims, b.dims[[i not in a_dims for i in b.dims.tolist()]]]))
    common = a.dims[shared]
    ia = np.searchsorted(a.dims, common)
    ib = np.searchsorted(b.dims, common)
    na, nb = len(a), len(b)
    if na * nb > max_boxes * 4:
        raise MemoryError(f"composition of {na} x {nb} symbols is too large")
    if common.size:
        lo_c = np.maximum(a.lo[:, None, ia], b.lo[None, :, ib])
        hi_c = np.minimum(a.hi[:, None, ia], b.hi[None, :, ib])
        keep = np.all(hi_c > lo_c, axis=-1)  # overlap with positive measure
        pa, pb = np.nonzero(keep)
    else:
        pa, pb = (g.ravel() for g in np.meshgrid(np.arange(na), np.arange(nb), indexing="ij"))
    if pa.size > max_boxes:
        raise MemoryError(f"composition has {pa.size} boxes (limit {max_boxes})")
    lo = np.empty((pa.size, dims.size))
    hi = np.empty((pa.size, dims.size))
    pos_a, pos_b = np.searchsorted(dims, a.dims), np.searchsorted(dims, b.dims)
    lo[:, pos_a], hi[:, pos_a] = a.lo[pa], a.hi[pa]
    lo[:, pos_b], hi[:, pos_b] = b.lo[pb], b.hi[pb]
    if common.size:
        pc = np.searchsorted(dims, common)
        lo[:, pc] = np.maximum(a.lo[pa][:, ia], b.lo[pb][:, ib])
        hi[:, pc] = np.minimum(a.hi[pa][:, ia], b.hi[pb][:, ib])
    return SymbolSet(dims, lo, hi)


def compose_all(sets, max_boxes: int = 5_000_000) -> SymbolSet:
    """``X_1 ⋒ … ⋒ X_m``, folded left to right."""
    sets = list(sets)
    out = sets[0]
    for s in sets[1:]:
        out = compose(out, s, max_boxes)
    return out


def connected_groups(sets) -> list:
    """Indices of ``sets`` grouped by shared dimensions (connected components of the overlap graph).

    The composition of the whole is the Cartesian product of the compositions of the
    groups, which keeps it tractable when many subsystems are independent.
    """
    sets = list(sets)
    parent = list(range(len(sets)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    dims = [set(s.dims.tolist()) for s in sets]
    for i in range(len(sets)):
        for j in range(i + 1, len(sets)):
            if not dims[i].isdisjoint(dims[j]):
                parent[find(i)] = find(j)
    groups = {}
    for i in range(len(sets)):
        groups.setdefault(find(i), []).append(i)
    return list(groups.values())


def decompose(composed: SymbolSet, part: SymbolSet) -> np.ndarray:
    """``d_i``: for each composed box, the index of the symbol of ``part`` containing its projection.

    Returns ``(N,)`` int, ``-1`` where no symbol contains the projection.
    """
    pos = np.searchsorted(composed.dims, part.dims)
    lo, hi = composed.lo[:, pos], composed.hi[:, pos]
    inside = np.all((lo[:, None, :] >= part.lo[None]) & (hi[:, None, :] <= part.hi[None]), axis=-1)
    return np.where(inside.any(axis=1), inside.argmax(axis=1), -1)


class ComposedController:
    """``C_c^X(x, k)`` composed from local controllers (:class:`~agrefine.controller.LocalController`).

    All controllers must come from the same problem (hash) and together hold every
    subsystem of it; otherwise :class:`CompositionError` names what is wrong.
    """

    def __init__(self, controllers):
        controllers = list(controllers)
        if not controllers:
            raise CompositionError("no local controller to compose")
        ref = controllers[0]
        for c in controllers[1:]:
            if c.problem_hash != ref.problem_hash:
                raise CompositionError(
                    f"controller {c.name} belongs to problem {c.problem_hash[:12]}, "
                    f"controller {ref.name} to {ref.problem_hash[:12]}")
        names = [c.name for c in controllers]
        expected = list(ref.all_subsystems)
        missing = [s for s in expected if s not in names]
        extra = [s for s in names if s not in expected or names.count(s) > 1]
        if missing or extra:
            raise CompositionError(f"controllers do not match the problem's subsystems: "
                                   f"missing {missing or 'none'}, unexpected or repeated {extra or 'none'}")
        failed = [c.name for c in controllers if c.status != "solved"]
        if failed:
            raise CompositionError(f"subsystem{'s' if len(failed) > 1 else ''} {', '.join(failed)} not solved: "
                                   "no guaranteed composed controller")
        self.controllers = sorted(controllers, key=lambda c: expected.index(c.name))
        self.problem_hash = ref.problem_hash
        self.plan = ref.plan
        self.n = len(ref.states)
        self.p = len(ref.input_names)
        self.states = ref.states
        self.input_names = ref.input_names
        self._components = {}  # k -> guaranteed_components(k) (the controllers do not change)

    @property
    def steps(self):
        """Number of control steps ``r`` of a finite plan; ``None`` for a lasso plan (controlled for ever)."""
        return self.plan.horizon

    def local_symbols(self, x, k: int) -> dict:
        """``d_i(H(x))`` at step ``k`` for every subsystem: name -> symbol index or ``-1``."""
        return {c.name: c.symbol_at(x, k) for c in self.controllers}

    def input(self, x, k: int) -> np.ndarray:
        """``C_c^X(x, k)``: the composed input ``(p,)``; raises :class:`OutsideGuarantee`."""
        x = np.asarray(x, dtype=float).reshape(-1)
        u = np.full(self.p, np.nan)
        for c in self.controllers:
            u[c.inputs] = c.input(x, k)
        return u

    def inputs(self, xs, k: int) -> np.ndarray:
        """:meth:`input` of every state of ``xs (R, n)``: ``(R, p)``, a NaN row for a state outside the
        guarantee (no valid symbol of some subsystem)."""
        xs = np.atleast_2d(np.asarray(xs, dtype=float))
        u = np.full((xs.shape[0], self.p), np.nan)
        for c in self.controllers:
            u[:, c.inputs] = c.inputs_at(xs, k)
        return u

    def valid_sets(self, k: int):
        """The local valid sets ``V_i^k`` of plan position ``k`` as :class:`SymbolSet`."""
        return [c.valid_set(k) for c in self.controllers]

    def guaranteed_components(self, k: int = 0):
        """``V_1^k ⋒ … ⋒ V_m^k`` as independent factors: one :class:`SymbolSet` per group of
        subsystems sharing states; the region is their Cartesian product (composed once per ``k``;
        the list is new, the sets are shared: read only)."""
        if k not in self._components:
            sets = self.valid_sets(k)
            self._components[k] = [compose_all([sets[i] for i in g]) for g in connected_groups(sets)]
        return list(self._components[k])

    def guaranteed_volume_fraction(self) -> float:
        """Share of ``vol(σ^0)`` covered by the guaranteed region (product over the factors)."""
        cell = self.plan[0]
        frac = 1.0
        for c in self.guaranteed_components(0):
            total = float(np.prod(cell.hi[c.dims] - cell.lo[c.dims]))
            frac *= float(volume(c.lo, c.hi).sum() / total) if len(c) else 0.0
        return frac

    def guaranteed_box_count(self) -> int:
        """The number of boxes of ``V_1^0 ⋒ … ⋒ V_m^0``: the product of the factors' counts, exact."""
        return math.prod(len(c) for c in self.guaranteed_components(0))

    def guaranteed_log10_volume_fraction(self) -> float:
        """``log10`` of :meth:`guaranteed_volume_fraction`, summed over the factors: finite where the
        product underflows (hundreds of subsystems); ``-inf`` for an empty region."""
        cell, total = self.plan[0], 0.0
        for c in self.guaranteed_components(0):
            covered = float(volume(c.lo, c.hi).sum()) if len(c) else 0.0
            if covered <= 0.0:
                return -math.inf
            total += math.log10(covered / float(np.prod(cell.hi[c.dims] - cell.lo[c.dims])))
        return total

    def guaranteed_region(self, max_boxes: int = 5_000_000):
        """``V_1^0 ⋒ … ⋒ V_m^0`` as ``(SymbolSet over all states, share of vol(σ^0))``.

        Enumerates the boxes; raises :class:`MemoryError` beyond ``max_boxes`` (use
        :meth:`guaranteed_components` then).
        """
        comps = self.guaranteed_components(0)
        count = self.guaranteed_box_count()
        if count > max_boxes:
            raise MemoryError(f"the guaranteed region has {_power_of_ten(math.log10(count), 3)} boxes "
                              f"(limit {max_boxes})")
        region = comps[0]
        for c in comps[1:]:
            region = compose(region, c, max_boxes)
        return region, self.guaranteed_volume_fraction()

    def contains(self, x, k: int) -> bool:
        """Whether ``x`` lies in ``V_1^k ⋒ … ⋒ V_m^k`` (every subsystem has a valid symbol)."""
        return all(s >= 0 for s in self.local_symbols(x, k).values())


def _power_of_ten(log10: float, digits: int = 4) -> str:
    """``10**log10`` as ``m.mmme±XX`` (mantissa of ``digits`` significant digits), for any finite ``log10``."""
    exponent = math.floor(log10)
    mantissa = 10 ** (log10 - exponent)
    if round(mantissa, digits - 1) >= 10:
        mantissa, exponent = mantissa / 10, exponent + 1
    return f"{mantissa:.{digits - 1}f}".rstrip("0").rstrip(".") + f"e{exponent:+03d}"


def region_phrase(controller: ComposedController) -> str:
    """``"<count> boxes, <share>% of σ^0 by volume"`` of the guaranteed region: the count in full
    below 10^9 boxes, else as a power of ten, with the number of factors; the share as ``%.4g`` while a
    float holds it (above 1e-300), else as a power of ten (``3.2e-371%``)."""
    count, factors = controller.guaranteed_box_count(), len(controller.guaranteed_components(0))
    boxes = (f"{count} boxes" if count < 10**9
             else f"{_power_of_ten(math.log10(count))} boxes (the product of {factors} factors' counts)")
    fraction = controller.guaranteed_volume_fraction()
    if fraction > 1e-300 or count == 0:
        share = f"{100 * fraction:.4g}"
    else:  # the product underflowed: its logarithm, summed over the factors
        log10 = controller.guaranteed_log10_volume_fraction() + 2  # of the percentage
        share = "0" if log10 == -math.inf else _power_of_ten(log10)
    return f"{boxes}, {share}% of σ^0 by volume"
