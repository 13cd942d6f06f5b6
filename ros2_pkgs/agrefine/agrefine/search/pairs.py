"""The pairs (symbol, input) of one input search at one plan step, and what is known of them.

:mod:`agrefine.search`'s strategies decide from :class:`Pairs`: which pairs are alive (not
ruled out), known valid, evaluated. Each batch of reach boxes is cached
(:class:`~agrefine.search.cache.ReachCache`) and absorbed: its own pairs decided, and — for
operators whose corners are ordered — every pair beyond a failed box in the order of the
failure ruled out (monotonicity; see :mod:`agrefine.search`). The numpy code here is the reference;
where the C extension :mod:`agrefine.search._pairs` is built (and ``AGREFINE_NO_KERNEL=1`` is not set
when a search starts), one call does an evaluation's clip, cache entries and absorb, or
:meth:`Pairs.reuse`'s, or :meth:`Pairs.undecided`'s decisions: the same comparisons and copies
(``tests/agrefine/test_input_pairs_kernel.py`` compares every buffer).
"""
from __future__ import annotations

import math
import weakref
from typing import NamedTuple

import numpy as np

from ..env import env_flag
from ..obligations import reach_ag2
from .cache import signed_corners

__all__ = ["Pairs"]

_COMPILED = None  # agrefine.search._pairs, or False once its import failed


def _kernel():
    """The compiled bookkeeping (``_pairs.c``), or ``None``: not built, or ``AGREFINE_NO_KERNEL=1`` (numpy)."""
    global _COMPILED
    if env_flag("AGREFINE_NO_KERNEL"):
        return None
    if _COMPILED is None:
        try:
            from . import _pairs as _COMPILED
        except ImportError:
            _COMPILED = False
    return _COMPILED or None


_UNIONS = weakref.WeakKeyDictionary()  # BoxUnion -> its arrays as _pairs reads them


def _union_arrays(target, kernel):
    """``(coords (Σ c_j,) the faces of every dimension in a row, ints (3d + 1,) [offsets (d + 1), tops (d),
    strides (d)], sat)`` of the non-empty union ``target`` (its grid, and its summed-area table
    :attr:`~agrefine.boxes.BoxUnion.sat` built by ``kernel.union_table``), or ``Nones``."""
    if target.empty:
        return None, None, None
    arrays = _UNIONS.get(target)
    if arrays is None:
        ends = np.cumsum([0] + [c.size for c in target.coords])
        ints = np.concatenate([ends, target.top, target.strides]).astype(np.int64)
        coords = np.concatenate(target.coords).astype(float)
        sat = np.empty(math.prod(c.size for c in target.coords), dtype=np.int64)
        kernel.union_table(coords, ints, target.lo, target.hi, sat)
        sat.flags.writeable = False
        arrays = _UNIONS[target] = coords, ints, sat
    return arrays


def _failures(c, pairs):
    """Per cache entry ``c``: ``valid (E,)`` against ``pairs.target``, and the four monotone failure
    kinds (see :mod:`agrefine.search`) of the bounded boxes that are not valid, as ``(entries (F,), kinds (F,))``:

    0 ``up_high``: ε-upper trajectory ends ε-above the bounding box (or σ^{k+1}); 1 ``low_low``:
    ε-lower trajectory ends ε-below it; 2 ``low_high``: ε-lower trajectory ε-above σ^{k+1}
    in an observed dimension (empty RS^AG2); 3 ``up_low``: ε-upper ε-below σ^{k+1} there.
    Each is "some key above its threshold" (``c.keys (E, 4d)`` against ``pairs.thresholds (4d,)``:
    the bounding box's ``[b_hi, -b_lo]`` and σ^{k+1}'s ``[hi, -lo]``, ``+inf`` in the dimensions
    not observed), over the ``d`` columns ``pairs.kinds (4, d)`` of each kind (ε picks hi or lo).
    """
    valid = ~c.empty & pairs.target.contains(c.lo, c.hi)
    kinds = pairs.kinds
    beyond = (c.keys > pairs.thresholds)[:, kinds.reshape(-1)].reshape(-1, 4, kinds.shape[1]).any(axis=2)
    beyond &= (c.bounded & ~valid)[:, None]
    return valid, beyond.nonzero()


class _Constants(NamedTuple):
    """What a search at one plan step of one operator reads, computed once: the state signs ``eps``
    ``(d,)`` and input signs ``delta`` ``(|J|,)``; ``kinds (4, d)`` the columns of
    :attr:`ReachCache.keys` each failure kind compares (:func:`_failures`);
    ``next_above``, ``next_below`` ``(d,)`` the thresholds from σ^{k+1}: ``hi`` and ``-lo`` in the
    observed dimensions, ``+inf`` elsewhere; for :mod:`agrefine.search._pairs`, ``modelled (d,)`` the modelled
    dimensions, ``observed (d,)`` bool, ``clip_lo``, ``clip_hi`` ``(d,)`` σ^{k+1}'s bounds where observed
    (:func:`~agrefine.obligations.reach_ag2`'s operands; 0 elsewhere)."""

    eps: np.ndarray
    delta: np.ndarray
    kinds: np.ndarray
    next_above: np.ndarray
    next_below: np.ndarray
    modelled: np.ndarray
    observed: np.ndarray
    clip_lo: np.ndarray
    clip_hi: np.ndarray


_CONSTANTS = weakref.WeakKeyDictionary()  # reach operator -> {k: (σ^{k+1}, _Constants)}


def _constants(reach, plan, k) -> _Constants:
    per_step = _CONSTANTS.setdefault(reach, {})
    if k not in per_step or per_step[k][0] is not plan.next_cell(k):
        sub = reach.sub
        eps = reach.eps[sub.modelled]
        d = eps.size
        j, pos = np.arange(d), eps > 0
        kinds = np.stack([np.where(pos, j, d + j), np.where(pos, d + j, j),
                          np.where(pos, 2 * d + j, 3 * d + j), np.where(pos, 3 * d + j, 2 * d + j)])
        obs = np.zeros(d, dtype=bool)
        obs[sub.observed_in_modelled] = True
        nxt = plan.next_cell(k)
        clip_lo, clip_hi = np.zeros(d), np.zeros(d)
        clip_lo[sub.observed_in_modelled] = nxt.lo[sub.observed]
        clip_hi[sub.observed_in_modelled] = nxt.hi[sub.observed]
        per_step[k] = nxt, _Constants(eps, reach.delta[sub.inputs], kinds,
                                      np.where(obs, nxt.hi[sub.modelled], np.inf),
                                      np.where(obs, -nxt.lo[sub.modelled], np.inf),
                                      np.asarray(sub.modelled, np.int64), obs, clip_lo, clip_hi)
    return per_step[k][1]


class Pairs:
    """The pairs (symbol of ``todo``, input) of one search at plan step ``part.k``, and what is
    known of them: ``alive`` (not ruled out), ``known_valid``, ``evaluated``, all ``(t, m)``.

    ``kernel``: :mod:`agrefine.search._pairs` where it is built (and ``AGREFINE_NO_KERNEL`` not set) and the
    modelled dimensions are at most its ``MAXD``, else ``None`` (numpy); ``context``: its
    ``_pairs.Context`` of this search's arrays (``None`` without it)."""

    def __init__(self, reach, plan, part, todo, target, prune: bool, budget):
        self.reach, self.part, self.todo, self.target = reach, part, todo, target
        self.cell, self.next_cell = plan[part.k], plan.next_cell(part.k)
        self.cache, self.prune, self.budget = part.cache, prune, budget
        # the step's input values (the grid, or refined; a ProductGrid enumerated)
        self.inputs = np.asarray(part.inputs)
        m, t = self.inputs.shape[0], todo.size
        d = part.cell.dim
        self.b_lo, self.b_hi = target.bounds
        const = _constants(reach, plan, part.k)
        self.eps_i = eps = const.eps  # the state signs the operator uses
        self.kinds = const.kinds
        self.signed_u = self.inputs * const.delta  # the lattice in δ-signed coordinates
        self._su2 = np.concatenate([self.signed_u, -self.signed_u]).reshape((2,) + self.signed_u.shape)  # ≥, ≤ as ≥
        self.thresholds = np.concatenate([self.b_hi, -self.b_lo, const.next_above, const.next_below])
        self._lo, self._hi = part.lo[todo], part.hi[todo]  # (t, d) the symbols of todo
        self.z_up, self.z_low = signed_corners(self._lo, self._hi, eps)
        self._zrows = np.concatenate([self.z_up, -self.z_low, self.z_low, -self.z_up]).reshape(4, t, d)  # as zkeys
        self.ids = part.ids[todo]
        self._order = np.argsort(self.ids, kind="stable")
        self._sorted_ids = self.ids[self._order]
        self.alive = np.ones((t, m), dtype=bool)
        self.known_valid = np.zeros((t, m), dtype=bool)
        self.evaluated = np.zeros((t, m), dtype=bool)
        self.unit = None  # the inputs scaled into [0, 1] (Guided.pick, once)
        # Entries per chunk of the pruning step, so that its float64 temporaries (entries x (inputs x |J| +
        # rows x d)) stay ~8 MB.
        self.chunk = max(1, 1_000_000 // max(1, m * self.signed_u.shape[1] + t * d))
        kernel = _kernel()  # the compiled bookkeeping (its arrays: context) up to its MAXD dimensions, or numpy
        self.kernel = kernel if kernel is not None and d <= kernel.MAXD else None
        self.context = None
        if self.kernel is not None:
            coords, ints, sat = _union_arrays(target, kernel)
            self.context = kernel.Context(
                alive=self.alive, known_valid=self.known_valid, evaluated=self.evaluated,
                ids=np.asarray(self.ids, np.int64), z_up=self.z_up, z_low=self.z_low,
                sorted_ids=np.asarray(self._sorted_ids, np.int64), order=self._order, modelled=const.modelled,
                observed=const.observed, clip_lo=const.clip_lo, clip_hi=const.clip_hi, thresholds=self.thresholds,
                kinds=self.kinds, zrows=self._zrows, su2=np.asarray(self._su2, float), coords=coords, ints=ints,
                sat=sat, prune=prune)

    def row_of(self, sym):
        """Row in ``todo`` of each symbol id (``-1``: not a symbol being searched)."""
        sorted_ids = self._sorted_ids
        pos = np.minimum(sorted_ids.searchsorted(sym), max(sorted_ids.size - 1, 0))
        return np.where(sorted_ids[pos] == sym, self._order[pos], -1)

    def absorb(self, c, own):
        """Apply the verdicts of cache entries ``c`` (a ReachCache or a :meth:`~ReachCache.tail`), whose
        rows in ``todo`` are ``own`` (``-1``: not searched here)."""
        alive, known_valid = self.alive, self.known_valid
        valid, (entry, kind) = _failures(c, self)
        mine = own >= 0
        yes, no = mine & valid, mine & ~valid
        known_valid[own[yes], c.inp[yes]] = True
        alive[own[no], c.inp[no]] = False
        if not self.prune or entry.size == 0:
            return
        # Each (entry, failure kind) kills every (row, input) whose corner and input are both beyond
        # the entry's in that kind's direction (kinds 0, 2 upwards, 1, 3 downwards: zkeys negate).
        kill = False
        for s in range(0, entry.size, self.chunk):
            e, k = entry[s:s + self.chunk], kind[s:s + self.chunk]
            rows = (self._zrows[k] >= c.zkeys[e, k][:, None, :]).all(axis=2)  # (E, t)
            su = self._su2[k & 1]  # (E, m, J)
            cols = (su >= su[np.arange(e.size), c.inp[e]][:, None, :]).all(axis=2)  # (E, m)
            kill = kill | (rows.T.astype(np.float32) @ cols.astype(np.float32) > 0)
        alive &= ~kill | known_valid

    def undecided(self, rows, choice):
        """Decide the rows ``rows`` ``(k,)`` int64 (of ``todo``) that can be: a row with a known valid input
        gets the first in ``choice`` ``(t,)`` int64, a row with no input alive ``-1``. Returns the others in
        order (the kernel writes them to the front of ``rows`` and returns that view)."""
        if self.kernel is not None:
            return rows[:self.kernel.undecided(self.context, rows, choice)]
        kv = self.known_valid[rows]
        anyv = kv.any(axis=1)
        decided = anyv | ~self.alive[rows].any(axis=1)
        choice[rows[decided]] = np.where(anyv, kv.argmax(axis=1), -1)[decided]
        return rows[~decided]

    def reuse(self, cache) -> int:
        """Take what the step's cache knows: own entries decide, all (parents, siblings) prune.
        Returns the cache hits (entries of symbols being searched)."""
        if not len(cache):
            return 0
        if self.kernel is not None:
            return self.kernel.reuse(self.context, cache.reserve(0), len(cache))
        own = self.row_of(cache.sym)
        mine = own >= 0
        self.evaluated[own[mine], cache.inp[mine]] = True
        self.absorb(cache, own)
        return int(mine.sum())

    def evaluate(self, rows, inp, distinct: bool = False):
        """Evaluate the pairs ``(todo[rows], inp)``; cache and absorb their boxes. ``rows``: any rows,
        or with ``distinct`` sorted and distinct ones (one input per row: then all rows or one are read
        as views)."""
        sub = self.reach.sub
        # Rows as a view where they are all rows or one: the same values, no copy.
        sel = (rows if not distinct else slice(None) if rows.size == self.todo.size
               else slice(rows[0], rows[0] + 1) if rows.size == 1 else rows)
        lo, hi = self.reach(self.cell, self._lo[sel], self._hi[sel], self.inputs[inp])
        if self.kernel is not None:  # the same clip, entries and absorb in one call
            start, rows = len(self.cache), np.asarray(rows, np.int64)
            self.kernel.evaluate(self.context, self.cache.reserve(rows.size), start, rows, np.asarray(inp, np.int64),
                                 np.asarray(lo, float), np.asarray(hi, float))
            self.cache.commit(start + rows.size)
        else:
            lo2, hi2, empty = reach_ag2(sub, self.next_cell, lo, hi)
            start = len(self.cache)
            self.cache.add(sym=self.ids[sel], z_up=self.z_up[sel], z_low=self.z_low[sel], inp=inp, lo=lo2, hi=hi2,
                           raw_lo=lo[:, sub.modelled], raw_hi=hi[:, sub.modelled], empty=empty)
            self.evaluated[rows, inp] = True
            self.absorb(self.cache.tail(start), rows)
        if self.budget is not None:
            self.budget()
