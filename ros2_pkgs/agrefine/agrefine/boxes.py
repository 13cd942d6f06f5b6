"""Closed axis-aligned boxes, projections and exact containment in unions of boxes.

A box of dimension ``d`` is a pair of arrays ``lo, hi`` of shape ``(d,)``; a batch of
``N`` boxes is a pair of arrays of shape ``(N, d)``. Boxes are closed:
``[lo_1, hi_1] x ... x [lo_d, hi_d]``. A box with ``lo > hi`` in some dimension is empty.

Dimensions are addressed by integer index arrays (0-based) in the order of the
full state vector; ``project(lo, hi, I)`` is the paper's ``pi_I``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

__all__ = [
    "Box",
    "project",
    "intersect",
    "is_empty",
    "contains",
    "volume",
    "split_boxes",
    "split_boxes_along",
    "BoxUnion",
    "MAX_UNION_CELLS",
    "UnionTooLarge",
]

#: Default bound on the elementary cells of a :class:`BoxUnion`'s grid (its tables hold 12 bytes
#: a cell, and the construction's temporaries about as much again).
MAX_UNION_CELLS = 50_000_000
#: Table corners read per chunk of query boxes in :meth:`BoxUnion.contains` and :meth:`BoxUnion.meets`
#: (``2^d`` per box): a chunk's index temporaries hold ``d * 2^20`` int64, whatever the number of queries.
_CORNERS_PER_CHUNK = 2 ** 20


class UnionTooLarge(MemoryError):
    """The grid a union of boxes induces has more cells than allowed (checked before any table)."""


@dataclass(frozen=True)
class Box:
    """One closed box ``[lo, hi]``; ``lo`` and ``hi`` have shape ``(d,)``."""

    lo: np.ndarray
    hi: np.ndarray

    def __post_init__(self):
        lo = np.asarray(self.lo, dtype=float).reshape(-1)
        hi = np.asarray(self.hi, dtype=float).reshape(-1)
        if lo.shape != hi.shape:
            raise ValueError(f"box bounds differ in size: {lo.shape} vs {hi.shape}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @property
    def dim(self) -> int:
        return self.lo.size

    def project(self, dims) -> "Box":
        """``pi_dims(self)``."""
        dims = np.asarray(dims, dtype=int)
        return Box(self.lo[dims], self.hi[dims])

    def contains_point(self, x, tol: float = 0.0) -> bool:
        x = np.asarray(x, dtype=float)
        return bool(np.all(x >= self.lo - tol) and np.all(x <= self.hi + tol))

    def volume(self) -> float:
        return float(np.prod(np.maximum(self.hi - self.lo, 0.0)))

    def as_list(self) -> list:
        """``[[lo_1, hi_1], ...]``, the JSON form."""
        return np.column_stack((self.lo, self.hi)).astype(float, copy=False).tolist()

    @classmethod
    def from_list(cls, intervals) -> "Box":
        arr = np.asarray(intervals, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError("a box is a list of [lo, hi] pairs")
        return cls(arr[:, 0], arr[:, 1])

    def __eq__(self, other):
        return isinstance(other, Box) and np.array_equal(self.lo, other.lo) and np.array_equal(self.hi, other.hi)

    def __hash__(self):
        return hash((self.lo.tobytes(), self.hi.tobytes()))

    def __repr__(self):
        return "Box(" + " x ".join(f"[{a:g}, {b:g}]" for a, b in zip(self.lo, self.hi)) + ")"


def project(lo, hi, dims):
    """Project boxes ``(..., n)`` onto the index array ``dims``: ``pi_dims``."""
    dims = np.asarray(dims, dtype=int)
    return np.asarray(lo)[..., dims], np.asarray(hi)[..., dims]


def intersect(lo_a, hi_a, lo_b, hi_b):
    """Elementwise (broadcast) intersection of boxes; may be empty (see :func:`is_empty`)."""
    return np.maximum(lo_a, lo_b), np.minimum(hi_a, hi_b)


def is_empty(lo, hi):
    """``(...,)`` bool: the closed box is empty (``lo > hi`` in some dimension)."""
    return np.any(np.asarray(lo) > np.asarray(hi), axis=-1)


def contains(outer_lo, outer_hi, lo, hi):
    """``(...,)`` bool: box ``[lo, hi]`` lies inside box ``[outer_lo, outer_hi]`` (broadcast)."""
    return np.all(lo >= outer_lo, axis=-1) & np.all(hi <= outer_hi, axis=-1)


def volume(lo, hi):
    """``(...,)`` volumes of boxes (0 for empty ones)."""
    return np.prod(np.maximum(np.asarray(hi) - np.asarray(lo), 0.0), axis=-1)


def split_boxes(lo, hi, parts: int = 2):
    """Split every box of a batch ``(N, d)`` uniformly into ``parts**d`` sub-boxes.

    Returns ``(N * parts**d, d)`` arrays; the children of box ``i`` are rows
    ``i*parts**d ... (i+1)*parts**d - 1``, in C order of the per-dimension index.
    """
    lo = np.atleast_2d(np.asarray(lo, dtype=float))
    hi = np.atleast_2d(np.asarray(hi, dtype=float))
    n, d = lo.shape
    grid = _child_grid(parts, d)
    width = (hi - lo) / parts
    child_lo = lo[:, None, :] + grid[None, :, :] * width[:, None, :]
    child_hi = lo[:, None, :] + (grid[None, :, :] + 1) * width[:, None, :]
    # The last child ends exactly on the parent's bound (no rounding gaps).
    child_hi = np.where(grid[None, :, :] == parts - 1, hi[:, None, :], child_hi)
    return child_lo.reshape(-1, d), child_hi.reshape(-1, d)


@lru_cache(maxsize=None)
def _child_grid(parts: int, d: int) -> np.ndarray:
    """``(parts**d, d)`` the per-dimension index of each child, in C order (read only)."""
    grid = np.stack(np.meshgrid(*([np.arange(parts)] * d), indexing="ij"), axis=-1).reshape(-1, d)
    grid.flags.writeable = False
    return grid


def _sorted_unique(a):
    """``np.unique`` of a 1-D array without NaN (same values, same order), without its ``numpy.ma`` import
    and Python overhead."""
    s = np.sort(a)
    return s[np.concatenate(([True], s[1:] != s[:-1]))] if s.size else s


def _unique_rows(dims):
    """``np.unique(dims, axis=0, return_inverse=True)`` of a ``(N, d)`` bool array: the distinct rows
    in lexicographic order, and the row of each."""
    d = dims.shape[1]
    if d > 62:
        patterns, which = np.unique(dims, axis=0, return_inverse=True)
        return patterns, which.reshape(-1)
    code = dims.astype(np.int64) @ (np.int64(1) << np.arange(d - 1, -1, -1, dtype=np.int64))
    codes = _sorted_unique(code)
    patterns = (codes[:, None] >> np.arange(d - 1, -1, -1, dtype=np.int64)[None, :]) & 1 == 1
    return patterns, np.searchsorted(codes, code)


def split_boxes_along(lo, hi, parts: int, dims):
    """Split box ``i`` of a batch ``(N, d)`` into ``parts`` pieces along each dimension of ``dims[i]``.

    dims: ``(N, d)`` bool, at least one per row. Returns ``(child_lo, child_hi, counts)``: the
    children of box ``i`` are ``counts[i] = parts**dims[i].sum()`` consecutive rows, in C order
    of the per-dimension index (with every dimension: exactly :func:`split_boxes`).
    """
    lo = np.atleast_2d(np.asarray(lo, dtype=float))
    hi = np.atleast_2d(np.asarray(hi, dtype=float))
    dims = np.asarray(dims, dtype=bool).reshape(lo.shape)
    d = lo.shape[1]
    counts = parts ** dims.sum(axis=1)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    out_lo, out_hi = np.zeros((int(counts.sum()), d)), np.zeros((int(counts.sum()), d))
    patterns, which = _unique_rows(dims) if lo.shape[0] else (dims, np.zeros(0, int))
    for p, pattern in enumerate(patterns):  # the boxes cut along the same dimensions, split together
        rows, axes = np.flatnonzero(which.reshape(-1) == p), np.flatnonzero(pattern)
        c_lo, c_hi = split_boxes(lo[rows][:, axes], hi[rows][:, axes], parts)
        m = parts ** axes.size
        dest = (start[rows][:, None] + np.arange(m)[None, :]).reshape(-1)
        out_lo[dest], out_hi[dest] = np.repeat(lo[rows], m, axis=0), np.repeat(hi[rows], m, axis=0)
        out_lo[dest[:, None], axes[None, :]], out_hi[dest[:, None], axes[None, :]] = c_lo, c_hi
    return out_lo, out_hi, counts


class _Corners(NamedTuple):
    """The ``2^d`` corners of a box in C order of the per-dimension choice: ``upper (2^d, d)`` bool
    (the upper face in that dimension); ``parity (2^d,)`` +1 for an even number of upper faces, -1
    odd (a box's corners in a difference array); ``sign (2^d,)`` +1 for an even number of lower
    faces (inclusion-exclusion on a summed-area table)."""

    upper: np.ndarray
    parity: np.ndarray
    sign: np.ndarray


@lru_cache(maxsize=None)
def _corners(d: int) -> _Corners:
    upper = (np.arange(2 ** d)[:, None] >> np.arange(d - 1, -1, -1)[None, :]) & 1
    parity = 1 - 2 * (upper.sum(axis=1) & 1)
    sign = -parity if d % 2 else parity
    out = _Corners(upper.astype(bool), parity, sign)
    for a in out:
        a.flags.writeable = False  # shared by every union of this dimension
    return out


class BoxUnion:
    """A finite union of closed boxes with an exact, vectorised containment test.

    The coordinates of all box faces induce a grid of elementary cells in every
    dimension; each box of the union is a union of elementary cells, so a query
    box is contained in the union iff every elementary cell it meets (with
    positive measure, or the cell holding it in a degenerate dimension) is
    covered. Coverage is stored as a summed-area table (:attr:`sat`), which makes each query
    ``O(2**d)`` independent of the number of boxes.

    ``lo``, ``hi``: arrays ``(M, d)``; ``M`` may be 0 (the empty union). ``max_cells``: the
    most elementary cells the grid may have; more raise :class:`UnionTooLarge` once the faces are
    sorted, before any table is built (:meth:`grid_cells` computes the number alone). The grid:
    ``coords`` (per dimension the sorted distinct faces, a single one doubled), ``top (d,)`` int64
    its last cell per dimension, ``strides (d,)`` int64 the table's strides in entries.
    """

    @staticmethod
    def grid_cells(lo, hi) -> int:
        """The number of elementary cells the union of the non-empty boxes ``lo, hi (M, d)`` would
        induce (the product over dimensions of its distinct faces less one, at least 1 each);
        ``O(M d log M)``, no table."""
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        if lo.ndim != 2 or lo.shape[0] == 0:
            return 0
        keep = ~(lo > hi).any(axis=1)
        lo, hi = lo[keep], hi[keep]
        if lo.shape[0] == 0:
            return 0
        cells = 1
        for j in range(lo.shape[1]):
            cells *= max(1, _sorted_unique(np.concatenate([lo[:, j], hi[:, j]])).size - 1)
        return cells

    def __init__(self, lo, hi, max_cells: int = MAX_UNION_CELLS):
        lo = np.asarray(lo, dtype=float).reshape(-1, np.shape(lo)[-1] if np.ndim(lo) else 0)
        hi = np.asarray(hi, dtype=float).reshape(lo.shape)
        keep = ~(lo > hi).any(axis=1) if lo.size else np.zeros(0, bool)
        self.lo, self.hi = lo[keep], hi[keep]
        self.dim = d = lo.shape[1]
        self.empty = self.lo.shape[0] == 0
        self._bounds = self._sat = None
        if self.empty:
            return
        faces = np.concatenate([self.lo, self.hi]).T  # (d, 2M)
        # Degenerate unions (a box of zero width everywhere) still need one cell per dim.
        self.coords = [c if c.size > 1 else np.array([c[0], c[0]]) for c in map(_sorted_unique, faces)]
        sizes = [c.size for c in self.coords]
        cells = 1
        for size in sizes:  # Python integers: no overflow
            cells *= size - 1
        if cells > max_cells:
            raise UnionTooLarge(f"a union of {self.lo.shape[0]} boxes induces a grid of "
                                f"{' x '.join(str(size - 1) for size in sizes)} = {cells} cells, more than {max_cells}")
        strides = [1] * d
        for j in range(d - 2, -1, -1):
            strides[j] = strides[j + 1] * sizes[j + 1]
        self.top = np.array(sizes, dtype=np.int64) - 2
        self.strides = np.array(strides, dtype=np.int64)
        # For contains: the grid's first and last faces per dimension.
        self._first, self._last = np.array([c[0] for c in self.coords]), np.array([c[-1] for c in self.coords])

    @property
    def bounds(self):
        """The bounding box ``(lo (d,), hi (d,))`` of the (non-empty) union."""
        if self._bounds is None:
            self._bounds = (self.lo.min(axis=0), self.hi.max(axis=0))
        return self._bounds

    @property
    def sat(self) -> np.ndarray:
        """The summed-area table of the uncovered elementary cells with a zero border, flat in C order
        (shape ``len(coords[j])`` per dimension), int64, read only; built at the first use (the numpy
        reference of :func:`agrefine.search._pairs.union_table`)."""
        if self._sat is None:
            shape = tuple(c.size - 1 for c in self.coords)
            d = self.dim
            # Difference array: +1/-1 at the corners of every box, then prefix sums = cover count.
            diff = np.zeros(tuple(s + 1 for s in shape), dtype=np.int32)
            faces = np.concatenate([c.searchsorted(self.lo[:, j]) for j, c in enumerate(self.coords)]
                                   + [c.searchsorted(self.hi[:, j]) for j, c in enumerate(self.coords)])
            faces = faces.reshape(2, d, -1) * self.strides[:, None]  # (2, d, M) flat offsets of the faces
            flat = np.where(_corners(d).upper[:, :, None], faces[1][None], faces[0][None]).sum(axis=1)  # (2^d, M)
            weights = np.broadcast_to(_corners(d).parity[:, None], flat.shape).reshape(-1)
            diff += np.bincount(flat.reshape(-1), weights, minlength=diff.size).astype(np.int32).reshape(diff.shape)
            for j in range(d):
                diff = np.cumsum(diff, axis=j)  # the cover count
            uncovered = (diff[tuple(slice(0, s) for s in shape)] <= 0).astype(np.int64)
            # Summed-area table with a zero border: sat[i+1, ...] = sum of uncovered[:i+1, ...].
            sat = np.zeros(tuple(s + 1 for s in shape), dtype=np.int64)
            for j in range(d):
                uncovered = np.cumsum(uncovered, axis=j)
            sat[tuple(slice(1, None) for _ in shape)] = uncovered
            sat = sat.reshape(-1)
            sat.flags.writeable = False
            self._sat = sat
        return self._sat

    def contains(self, lo, hi):
        """``(N,)`` bool: each query box ``[lo_i, hi_i]`` (``(N, d)``, or one ``(d,)``) lies in the union.

        Empty query boxes are reported as not contained (callers treat an empty
        reach set separately, as the paper does).
        """
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        if lo.ndim < 2:
            lo, hi = lo.reshape(1, -1), hi.reshape(1, -1)
        n = lo.shape[0]
        if self.empty or n == 0:
            return np.zeros(n, dtype=bool)
        sat = self.sat
        ok = ~(lo > hi).any(axis=1) & (lo >= self._first).all(axis=1) & (hi <= self._last).all(axis=1)
        # Per dimension (d, N): the cell a with c[a] <= lo < c[a+1], the cell b with c[b] < hi <= c[b+1],
        # both clipped into the grid (b >= a), b + 1 the exclusive end in summed-area coordinates.
        a = np.concatenate([c.searchsorted(lo[:, j], "right") for j, c in enumerate(self.coords)]).reshape(-1, n)
        b = np.concatenate([c.searchsorted(hi[:, j], "left") for j, c in enumerate(self.coords)]).reshape(-1, n)
        top = self.top[:, None]
        a = np.minimum(np.maximum(a - 1, 0), top)
        b = np.minimum(np.maximum(b - 1, a), top) + 1
        a *= self.strides[:, None]
        b *= self.strides[:, None]  # flat offsets
        # Inclusion-exclusion over the 2^d corners, all at once on the flat table (in chunks of queries).
        corners = _corners(self.dim)
        total = np.empty(n, dtype=np.int64)
        step = max(1, _CORNERS_PER_CHUNK >> self.dim)
        for s in range(0, n, step):
            flat = np.where(corners.upper[:, :, None], b[None, :, s:s + step], a[None, :, s:s + step]).sum(axis=1)
            total[s:s + step] = corners.sign @ sat[flat]
        return ok & (total == 0)

    def meets(self, lo, hi):
        """``(N,)`` bool: each closed query box ``[lo_i, hi_i]`` (``(N, d)``) shares a point with the closed
        union (touching a face or a corner counts). Every elementary cell the query meets or touches is
        read: the query meets the union iff one of them is covered."""
        lo, hi = np.atleast_2d(np.asarray(lo, dtype=float)), np.atleast_2d(np.asarray(hi, dtype=float))
        n = lo.shape[0]
        if self.empty or n == 0:
            return np.zeros(n, dtype=bool)
        ok = ~(lo > hi).any(axis=1) & (hi >= self._first).all(axis=1) & (lo <= self._last).all(axis=1)
        # Per dimension (d, N): the cells [a, b) from the one ending at or after lo to the one starting at or
        # before hi (a cell whose face touches the query is read), clipped into the grid.
        a = np.concatenate([c.searchsorted(lo[:, j], "left") for j, c in enumerate(self.coords)]).reshape(-1, n)
        b = np.concatenate([c.searchsorted(hi[:, j], "right") for j, c in enumerate(self.coords)]).reshape(-1, n)
        top = self.top[:, None]
        a = np.minimum(np.maximum(a - 1, 0), top)
        b = np.minimum(np.maximum(b, a + 1), top + 1)
        cells = np.prod(b - a, axis=0)
        a *= self.strides[:, None]
        b *= self.strides[:, None]
        sat, corners = self.sat, _corners(self.dim)
        uncovered = np.empty(n, dtype=np.int64)
        step = max(1, _CORNERS_PER_CHUNK >> self.dim)
        for s in range(0, n, step):
            flat = np.where(corners.upper[:, :, None], b[None, :, s:s + step], a[None, :, s:s + step]).sum(axis=1)
            uncovered[s:s + step] = corners.sign @ sat[flat]
        return ok & (uncovered < cells)
