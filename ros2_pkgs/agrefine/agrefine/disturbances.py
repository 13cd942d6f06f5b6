"""Disturbance scenarios for closed-loop simulation: ``w(t) ∈ W``, piecewise constant.

Every scenario gives, for sampling period ``k``, the values of ``w`` on
``pieces`` equal sub-intervals of ``[kτ, (k+1)τ]`` as an array ``(pieces, q)``.

- ``random``:    every piece uniform in ``W``;
- ``corners``:   one vertex of ``W``, drawn once, held for the whole run;
- ``switching``: a random vertex of ``W`` on every piece;
- ``low``, ``high``: the lower / upper bound of ``W`` held (the monotone extremes);
- ``file``:      a CSV file ``t, w_1 … w_q`` (seconds from the start), zero-order hold.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .errors import ProblemError

__all__ = ["SCENARIOS", "Disturbance", "make_disturbance"]

SCENARIOS = ("random", "corners", "switching", "low", "high")


class Disturbance:
    """A disturbance signal; :meth:`values` returns ``(pieces, q)`` for period ``k``."""

    def __init__(self, kind: str, w_lo, w_hi, tau: float, pieces: int = 12, seed=None, table=None):
        self.kind = kind
        self.w_lo = np.asarray(w_lo, dtype=float)
        self.w_hi = np.asarray(w_hi, dtype=float)
        self.tau = float(tau)
        self.pieces = int(pieces)
        self.rng = np.random.default_rng(seed)
        self.table = table
        self._vertex = self._random_vertex()

    def _random_vertex(self, count=None):
        q = self.w_lo.size
        pick = self.rng.integers(0, 2, size=(q,) if count is None else (count, q)).astype(bool)
        return np.where(pick, self.w_hi, self.w_lo)

    def values(self, k: int) -> np.ndarray:
        p, q = self.pieces, self.w_lo.size
        if self.kind == "random":
            return self.w_lo + (self.w_hi - self.w_lo) * self.rng.random((p, q))
        if self.kind == "corners":
            return np.repeat(self._vertex[None], p, axis=0)
        if self.kind == "switching":
            return self._random_vertex(p)
        if self.kind == "low":
            return np.repeat(self.w_lo[None], p, axis=0)
        if self.kind == "high":
            return np.repeat(self.w_hi[None], p, axis=0)
        if self.kind == "file":
            t = (k + (np.arange(p) + 0.5) / p) * self.tau  # piece midpoints
            times, vals = self.table
            idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
            return vals[idx]
        raise ProblemError(f"unknown disturbance scenario {self.kind!r} (known: {', '.join(SCENARIOS + ('file',))})")


def _read_table(path, q, w_lo, w_hi):
    path = Path(path)
    try:
        rows = [r for r in csv.reader(path.read_text().splitlines()) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise ProblemError(f"disturbance file {path}: {exc.strerror}") from None
    if rows and not _is_number(rows[0][0]):
        rows = rows[1:]  # header
    try:
        arr = np.array([[float(v) for v in r] for r in rows], dtype=float)
    except ValueError as exc:
        raise ProblemError(f"disturbance file {path}: {exc}") from None
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] != q + 1:
        raise ProblemError(f"disturbance file {path}: expected rows 't, w_1 … w_{q}' ({q + 1} columns)")
    if np.any(np.diff(arr[:, 0]) < 0):
        raise ProblemError(f"disturbance file {path}: times must be non-decreasing")
    bad = np.any((arr[:, 1:] < w_lo - 1e-12) | (arr[:, 1:] > w_hi + 1e-12), axis=1)
    if np.any(bad):
        raise ProblemError(f"disturbance file {path}: row {int(np.argmax(bad)) + 1} is outside W")
    return arr[:, 0], arr[:, 1:]


def _is_number(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


def make_disturbance(kind: str, w_lo, w_hi, tau: float, pieces: int = 12, seed=None) -> Disturbance:
    """A scenario by name, or ``file:PATH`` for a CSV table."""
    if kind.startswith("file:"):
        table = _read_table(kind[5:], np.size(w_lo), np.asarray(w_lo, float), np.asarray(w_hi, float))
        return Disturbance("file", w_lo, w_hi, tau, pieces, seed, table)
    if kind not in SCENARIOS:
        raise ProblemError(f"unknown disturbance scenario {kind!r} (known: {', '.join(SCENARIOS)}, file:PATH)")
    return Disturbance(kind, w_lo, w_hi, tau, pieces, seed)
