"""Reach boxes shared by the plan positions and candidate plans of a plan search.

``RS_i^AG1(s, u)`` depends on the plan cell ``σ^k``, the symbol ``s`` and the input ``u`` only (not on
the position, the target or the rest of the plan): a repeated cell (a dwell) and every candidate plan
through the same cell need the same boxes. :class:`MemoAG1` wraps a subsystem's operator and computes a
box only the first time its (cell, symbol, input) is asked for; the method's ``evaluations`` count
those computations only, ``memo_hits`` the rest. The boxes returned are the inner operator's, bit for
bit, so every decision is the one a fresh operator would make.
"""
from __future__ import annotations

import numpy as np

from ..obligations import AG1Reach

__all__ = ["MemoAG1", "MEMO_ENTRIES"]

#: Most boxes kept (then new ones are computed and not kept): bounds the memory of a search.
MEMO_ENTRIES = 400_000


class MemoAG1(AG1Reach):
    """``inner`` (an :class:`~agrefine.obligations.AG1Reach`) with its boxes kept per (cell, symbol, input)."""

    def __init__(self, inner: AG1Reach, max_entries: int = MEMO_ENTRIES):
        super().__init__(inner.method, inner.sub, inner.u_lo, inner.u_hi)
        self.inner = inner
        self.max_entries = int(max_entries)
        self.memo_hits = 0
        self._index = {}
        self._used = 0  # rows of the box arrays written
        n = inner.method.system.n
        self._lo = np.zeros((1024, n))
        self._hi = np.zeros((1024, n))

    def __len__(self) -> int:
        return len(self._index)

    def __call__(self, cell, sym_lo, sym_hi, inputs):
        sym_lo = np.atleast_2d(np.asarray(sym_lo, dtype=float))
        sym_hi = np.atleast_2d(np.asarray(sym_hi, dtype=float))
        inputs = np.atleast_2d(np.asarray(inputs, dtype=float))
        nbox = sym_lo.shape[0]
        head = np.asarray(cell.lo, float).tobytes() + np.asarray(cell.hi, float).tobytes()
        rows = np.ascontiguousarray(np.concatenate([sym_lo, sym_hi, inputs.reshape(nbox, -1)], axis=1))
        keys = [head + r.tobytes() for r in rows]
        where = np.fromiter((self._index.get(k, -1) for k in keys), dtype=np.int64, count=nbox)
        miss = np.flatnonzero(where < 0)
        n = self._lo.shape[1]
        lo, hi = np.empty((nbox, n)), np.empty((nbox, n))
        hit = where >= 0
        lo[hit], hi[hit] = self._lo[where[hit]], self._hi[where[hit]]
        self.memo_hits += int(hit.sum())
        if miss.size:
            m_lo, m_hi = self.inner(cell, sym_lo[miss], sym_hi[miss], inputs[miss])
            lo[miss], hi[miss] = m_lo, m_hi
            self._keep([keys[i] for i in miss], m_lo, m_hi)
        return lo, hi

    def _keep(self, keys, lo, hi):
        room = self.max_entries - self._used
        if room <= 0:
            return
        keys, lo, hi = keys[:room], lo[:room], hi[:room]
        start = self._used
        end = self._used = start + len(keys)
        if end > self._lo.shape[0]:
            size = max(2 * self._lo.shape[0], end)
            self._lo = np.concatenate([self._lo, np.zeros((size - self._lo.shape[0], self._lo.shape[1]))])
            self._hi = np.concatenate([self._hi, np.zeros((size - self._hi.shape[0], self._hi.shape[1]))])
        self._lo[start:end], self._hi[start:end] = lo, hi
        for i, k in enumerate(keys):
            self._index.setdefault(k, start + i)
