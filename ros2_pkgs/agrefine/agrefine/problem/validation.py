"""Structural checks of problem-file values; every error names the key and the reason.

The building blocks of :func:`agrefine.problem.problem_from_dict` and of
:mod:`agrefine.problem.settings`: mappings with known keys, numbers and number vectors,
identifiers, name lists, plan cells of
the grid and input grids, and the upper bounds on every size a problem file sets.

A problem file names code (``system.model``): its factory is loaded by
:func:`agrefine.trust.modules.load_factory`, only from a trusted module.
"""
from __future__ import annotations

import itertools
import math
import numbers
import re

import numpy as np

from ..boxes import Box
from ..errors import ProblemError, shown
from .input_grid import LAZY_INPUT_ROWS, ProductGrid

__all__ = ["check_keys", "number", "vector", "identifier", "name_indices", "plan_cell", "input_grid",
           "MAX_PLAN_CELLS", "MAX_CELLS_PER_DIMENSION", "MAX_INPUT_VALUES", "MAX_NAME_LENGTH"]

#: Upper bounds on the sizes a problem file sets (beyond them the file is refused).
MAX_PLAN_CELLS = 1000            # cells σ^0 … σ^r of the plan
MAX_CELLS_PER_DIMENSION = 1000   # coarse grid cells per state (``cells`` or ``boundaries``)
MAX_INPUT_VALUES = 1_000_000     # rows of one subsystem's input grid (values per dimension ^ dimensions)
MAX_NAME_LENGTH = 64             # characters of a name (problem, subsystem)

_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def check_keys(d, allowed, where):
    """Raise unless ``d`` is a mapping whose keys are all in ``allowed``."""
    if not isinstance(d, dict):
        raise ProblemError(f"{where}: expected a mapping, got {type(d).__name__}")
    allowed_set = allowed if isinstance(allowed, (set, frozenset, dict)) else set(allowed)  # a plan cell: n names
    unknown = sorted((k for k in d if k not in allowed_set), key=repr)
    if unknown:
        raise ProblemError(f"{where}: unknown key{'s' if len(unknown) > 1 else ''} "
                           f"{', '.join(shown(k) for k in unknown[:5])}{' …' if len(unknown) > 5 else ''} "
                           f"(allowed: {', '.join(sorted(allowed))})")


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _float(value) -> float:
    """``float(value)``; an integer too large for a float is infinite."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def number(value, where, positive: bool = False) -> float:
    """A finite number (not a boolean, not a string) -> float; ``positive``: also > 0."""
    if not _is_number(value):
        raise ProblemError(f"{where}: expected a number, got {shown(value)}")
    x = _float(value)
    if not math.isfinite(x):
        raise ProblemError(f"{where}: must be finite, got {shown(value)}")
    if positive and not x > 0:
        raise ProblemError(f"{where}: must be positive")
    return x


def vector(value, size, where):
    """A number (broadcast) or a list of ``size`` numbers -> float array ``(size,)``."""
    items = value.tolist() if isinstance(value, np.ndarray) else value
    flat = items if isinstance(items, (list, tuple)) else [items]
    if not all(_is_number(v) for v in flat):
        raise ProblemError(f"{where}: expected a number or a list of numbers, got {shown(value)}")
    try:
        arr = np.asarray(flat if isinstance(items, (list, tuple)) else items, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ProblemError(f"{where}: expected a number or a list of numbers, got {shown(value)}") from None
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ProblemError(f"{where}: expected {size} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ProblemError(f"{where}: values must be finite")
    return arr


def identifier(value, where) -> str:
    """A name usable as a file name and a ROS node name: a letter, then letters, digits, ``_``."""
    if not isinstance(value, str) or not _IDENTIFIER.match(value) or len(value) > MAX_NAME_LENGTH:
        raise ProblemError(f"{where}: {shown(value)} is not a name (a letter, then letters, digits or _, "
                           f"at most {MAX_NAME_LENGTH} characters)")
    return value


def name_indices(items, known, where, kind, positions=None):
    """Positions in ``known`` of a list of distinct names (``None``: none) -> int array.

    positions: ``{name: position}`` of ``known``, if the caller looks up many lists in it."""
    if items is None:
        items = []
    if not isinstance(items, list):
        raise ProblemError(f"{where}: expected a list of {kind} names")
    if positions is None:
        positions = {name: i for i, name in enumerate(known)}
    idx, listed = [], set()
    for item in items:
        if not isinstance(item, str) or item not in positions:
            raise ProblemError(f"{where}: unknown {kind} {shown(item)} (known: {', '.join(known)})")
        if positions[item] in listed:
            raise ProblemError(f"{where}: {kind} {item!r} is listed twice")
        idx.append(positions[item])
        listed.add(positions[item])
    return np.array(idx, dtype=int)


def plan_cell(entry, grid, names, where):
    """A plan cell given as {state: [lo, hi]} or [[lo, hi], ...]; must be a cell of the grid."""
    n = len(names)
    if isinstance(entry, dict):
        check_keys(entry, names, where)
        missing = [s for s in names if s not in entry]
        if missing:
            more = f", … ({len(missing)} states)" if len(missing) > 8 else ""
            raise ProblemError(f"{where}: missing interval for {', '.join(missing[:8])}{more}")
        intervals = [entry[s] for s in names]
    elif isinstance(entry, list):
        if len(entry) != n:
            raise ProblemError(f"{where}: expected {n} intervals, got {len(entry)}")
        intervals = entry
    else:
        raise ProblemError(f"{where}: a plan cell is a mapping state -> [lo, hi] or a list of [lo, hi]")
    lo, hi = np.empty(n), np.empty(n)
    for j, iv in enumerate(intervals):
        key = f"{where}.{names[j]}"
        if not isinstance(iv, (list, tuple)) or len(iv) != 2 or not all(_is_number(v) for v in iv) \
                or not all(math.isfinite(_float(v)) for v in iv):
            raise ProblemError(f"{key}: expected [lo, hi] of finite numbers, got {shown(iv)}")
        a, b = float(iv[0]), float(iv[1])
        bounds = grid[j]
        tol = 1e-9 * max(1.0, float(bounds[-1] - bounds[0]))
        i = int(np.argmin(np.abs(bounds - a)))
        if abs(bounds[i] - a) > tol or i + 1 >= bounds.size or abs(bounds[i + 1] - b) > tol:
            cells = ", ".join(f"[{bounds[t]:g}, {bounds[t + 1]:g}]" for t in range(min(bounds.size - 1, 10)))
            cells += ", …" if bounds.size > 11 else ""
            raise ProblemError(f"{key}: [{a:g}, {b:g}] is not a cell of the grid (cells: {cells})")
        lo[j], hi[j] = bounds[i], bounds[i + 1]
    return Box(lo, hi)


def input_grid(spec, lo, hi, where):
    """``input_values``: a count per dimension (uniform) or explicit per-dimension lists -> ``(M, dims)``
    (a :class:`~agrefine.problem.input_grid.ProductGrid` beyond
    :data:`~agrefine.problem.input_grid.LAZY_INPUT_ROWS` rows)."""
    dims = lo.size
    if isinstance(spec, int) and not isinstance(spec, bool):
        if spec < 1:
            raise ProblemError(f"{where}: needs at least 1 value per dimension")
        _check_grid_size([min(spec, MAX_INPUT_VALUES + 1)] * dims, where)
        axes = [np.linspace(lo[j], hi[j], spec) if spec > 1 else np.array([(lo[j] + hi[j]) / 2]) for j in range(dims)]
    elif isinstance(spec, list) and len(spec) == dims and all(isinstance(v, list) and v for v in spec):
        _check_grid_size([len(v) for v in spec], where)
        axes = [vector(v, len(v), f"{where}[{j}]") for j, v in enumerate(spec)]
        for j, ax in enumerate(axes):
            if np.any(ax < lo[j]) or np.any(ax > hi[j]):
                raise ProblemError(f"{where}[{j}]: values outside the input bounds [{lo[j]:g}, {hi[j]:g}]")
    else:
        raise ProblemError(f"{where}: expected a count or {dims} lists of values")
    if math.prod(len(ax) for ax in axes) > LAZY_INPUT_ROWS:
        return ProductGrid(axes)  # not materialised (refinement.input_search: per_dimension)
    return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, dims)


def _check_grid_size(counts, where):
    total = math.prod(counts)
    if total > MAX_INPUT_VALUES:
        raise ProblemError(f"{where}: {' x '.join(map(str, counts))} input values, more than {MAX_INPUT_VALUES}")
