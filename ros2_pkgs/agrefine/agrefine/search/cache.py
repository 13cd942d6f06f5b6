"""The reach cache of one plan step: every evaluated pair (symbol, input) and its boxes.

Reach boxes do not depend on the target, so :mod:`agrefine.search`'s strategies (and
:mod:`agrefine.policies`, :mod:`agrefine.search.aimed`) read them again at every later check
of the step; the arrays an evaluation adds are derived once here for those reads.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

__all__ = ["ReachCache", "signed_corners"]


class ReachCache:
    """Evaluated pairs of one plan step: symbol id, its signed corners, input index, boxes.
    Each array is a view (read only by convention) of a buffer that doubles when full.

    ``z_up``/``z_low`` are the symbol's ε-upper/ε-lower corners in signed coordinates
    (``ε x``, so the order is componentwise); ``lo``/``hi`` the clipped ``π_I(RS^AG2)``,
    ``raw_lo``/``raw_hi`` the unclipped ``π_I(RS^AG1)``, all ``(E, d)``. Derived per entry, for
    the searches: ``ok`` (E,) the clipped box is bounded and non-empty; ``bounded`` (E,) the raw
    box is; ``keys`` ``(E, 4d)`` ``[hi, -lo, raw_lo, -raw_hi]`` (every failure is a key above a
    threshold, :func:`agrefine.search.pairs._failures`); ``zkeys`` ``(E, 4, d)`` ``[z_up, -z_low, z_low, -z_up]`` (the
    corner each failure kind prunes beyond, :meth:`agrefine.search.pairs.Pairs.absorb`).
    """

    FIELDS = ("sym", "z_up", "z_low", "inp", "lo", "hi", "raw_lo", "raw_hi", "empty")
    DERIVED = ("ok", "bounded", "keys", "zkeys")

    def __init__(self, d: int):
        self._d, self._n = d, 0
        self._buf = {name: np.zeros((16,) + shape, dtype=dtype) for name, shape, dtype in (
            ("sym", (), np.int64), ("inp", (), np.int64), ("empty", (), bool), ("ok", (), bool),
            ("bounded", (), bool), ("z_up", (d,), float), ("z_low", (d,), float), ("lo", (d,), float),
            ("hi", (d,), float), ("raw_lo", (d,), float), ("raw_hi", (d,), float), ("keys", (4 * d,), float),
            ("zkeys", (4, d), float))}

    def __getattr__(self, name):
        """Each array of :attr:`FIELDS` and :attr:`DERIVED`: a view of its buffer's first ``len(self)`` rows."""
        buf = self.__dict__.get("_buf")
        if buf is None or name not in buf:
            raise AttributeError(name)
        return buf[name][:self._n]

    def reserve(self, e: int) -> dict:
        """Room for ``e`` more entries: the buffers (whole) by name (:attr:`FIELDS` and :attr:`DERIVED`)
        that :mod:`agrefine.search._pairs` fills from row ``len(self)`` on (then :meth:`commit`)."""
        n, end = self._n, self._n + e
        if end > self._buf["sym"].shape[0]:
            size = max(2 * self._buf["sym"].shape[0], end)
            for name, buf in self._buf.items():
                grown = np.zeros((size,) + buf.shape[1:], dtype=buf.dtype)
                grown[:n] = buf[:n]
                self._buf[name] = grown
        return self._buf

    def commit(self, end: int):
        """The entries up to ``end`` (written into :meth:`reserve`'s buffers) are the cache's."""
        self._n = end

    def add(self, **fields):
        """Append ``E`` entries (every name of :attr:`FIELDS`: arrays of ``E`` rows); the derived ones follow."""
        n, d = self._n, self._d
        e = len(fields["sym"])
        end = n + e
        self.reserve(e)
        buf = self._buf
        for name in self.FIELDS:
            buf[name][n:end] = fields[name]
        keys, zkeys = buf["keys"][n:end], buf["zkeys"][n:end]
        keys[:, :d] = fields["hi"]
        np.negative(fields["lo"], out=keys[:, d:2 * d])
        keys[:, 2 * d:3 * d] = fields["raw_lo"]
        np.negative(fields["raw_hi"], out=keys[:, 3 * d:])
        finite = np.isfinite(keys).reshape(e, 2, 2 * d).all(axis=2)  # (E, 2): the clipped box, the raw box
        np.logical_and(finite[:, 0], ~buf["empty"][n:end], out=buf["ok"][n:end])
        buf["bounded"][n:end] = finite[:, 1]
        zkeys[:, 0], zkeys[:, 2] = fields["z_up"], fields["z_low"]
        np.negative(zkeys[:, 2], out=zkeys[:, 1])
        np.negative(zkeys[:, 0], out=zkeys[:, 3])
        self._n = end

    def tail(self, start: int) -> SimpleNamespace:
        """The entries from ``start`` on, as views: what a search absorbs of them (``inp``, ``lo``, ``hi``,
        ``empty``, ``bounded``, ``keys``, ``zkeys``)."""
        buf, end = self._buf, self._n
        return SimpleNamespace(inp=buf["inp"][start:end], lo=buf["lo"][start:end], hi=buf["hi"][start:end],
                               empty=buf["empty"][start:end], bounded=buf["bounded"][start:end],
                               keys=buf["keys"][start:end], zkeys=buf["zkeys"][start:end])

    def __len__(self):
        return self._n


def signed_corners(lo, hi, eps):
    """ε-upper and ε-lower corners in signed coordinates ``ε x``: ``(z_up, z_low)``."""
    pos = eps > 0
    return np.where(pos, hi, -lo), np.where(pos, lo, -hi)
