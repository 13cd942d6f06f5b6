"""A subsystem's input grid ``U_1 × … × U_J`` without its rows: :class:`ProductGrid`.

A grid of ``Π|U_j|`` rows (5^8 = 390 625 for the centralized building) is kept as its
per-dimension values; row ``m`` is decoded on demand (grid order: the last dimension
fastest, as ``itertools.product``). It indexes like the ``(M, J)`` array it stands for
(``grid[m]``, ``grid[int array]``, ``grid.shape``); ``np.asarray(grid)`` materialises it,
which only the searches that enumerate the inputs do (:mod:`agrefine.search`).
:func:`product_axes` recovers the axes of a materialised grid that is a product in grid order.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["ProductGrid", "product_axes", "LAZY_INPUT_ROWS"]

#: Input grids of more rows than this are kept as a :class:`ProductGrid` by the loader.
LAZY_INPUT_ROWS = 65_536


class ProductGrid:
    """The rows of ``axes[0] × … × axes[J-1]`` in grid order, decoded on demand.

    axes: ``J`` 1-D arrays of input values (each dimension's values, in the order tried).
    """

    ndim = 2
    dtype = np.dtype(float)

    def __init__(self, axes):
        self.axes = [np.asarray(a, dtype=float).reshape(-1) for a in axes]
        self.sizes = np.array([a.size for a in self.axes], dtype=np.int64)
        self.strides = np.array([math.prod(self.sizes[j + 1:].tolist()) for j in range(self.sizes.size)],
                                dtype=np.int64)
        self.shape = (math.prod(self.sizes.tolist()), len(self.axes))

    def __len__(self) -> int:
        return self.shape[0]

    def flat(self, index) -> np.ndarray:
        """Row numbers ``(...)`` of per-dimension indices ``(..., J)``."""
        return np.asarray(index, dtype=np.int64) @ self.strides

    def multi(self, rows) -> np.ndarray:
        """Per-dimension indices ``(..., J)`` of row numbers ``(...)``."""
        rows = np.asarray(rows, dtype=np.int64)
        return (rows[..., None] // self.strides) % self.sizes

    def values(self, index) -> np.ndarray:
        """Input values ``(..., J)`` of per-dimension indices ``(..., J)``."""
        index = np.asarray(index, dtype=np.int64)
        out = np.empty(index.shape, dtype=float)
        for j, ax in enumerate(self.axes):
            out[..., j] = ax[index[..., j]]
        return out

    def __getitem__(self, key):
        if isinstance(key, slice):
            key = np.arange(self.shape[0])[key]
        rows = np.asarray(key)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        if np.any((rows < -self.shape[0]) | (rows >= self.shape[0])):
            raise IndexError(f"input row out of range for a grid of {self.shape[0]} rows")
        return self.values(self.multi(rows % self.shape[0]))

    def __array__(self, dtype=None, copy=None):
        out = self[np.arange(self.shape[0])]
        return out if dtype is None else out.astype(dtype)

    def document(self) -> dict:
        """The JSON form: ``{"per_dimension": [[values of u_j], ...]}``."""
        return {"per_dimension": [ax.tolist() for ax in self.axes]}


def product_axes(values):
    """The axes of an input grid if it is a product in grid order, else ``None``.

    values: a :class:`ProductGrid` (its axes) or an ``(M, J)`` array (checked row by row).
    """
    if isinstance(values, ProductGrid):
        return values.axes
    values = np.asarray(values, dtype=float)
    axes = [list(dict.fromkeys(values[:, j].tolist())) for j in range(values.shape[1])]
    grid = ProductGrid(axes)
    if grid.shape[0] != values.shape[0] or not np.array_equal(np.asarray(grid), values):
        return None
    return grid.axes
