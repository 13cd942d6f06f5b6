"""Finding a valid input for each symbol of a ``ValidSets`` call, with few reach evaluations.

A pair ``(s, u)`` is valid when ``∅ ≠ π_I(RS^AG2(s, u)) ⊆ V_X^{k+1}``. Three strategies:

- ``exhaustive``: evaluate every input of every symbol in one batch (the reference);
- ``ordered``: walk the inputs in the configured order, evaluating only the first one
  not yet ruled out — the choice is exactly "first valid in the configured order";
- ``guided``: evaluate the surviving input nearest the centre of the survivors (a
  bisection of the input lattice); the choice may differ, the valid sets do not.

Ruling out uses monotonicity, the property the operator itself rests on. A reach box
is spanned by two corner trajectories: the ε-upper one starts at the symbol's ε-upper
corner, the ε-lower one at its ε-lower corner, both under ``u_J`` (the foreign inputs at
their extremes). Each is order-preserving in its initial state *and* in ``u_J`` (along
the input signs ``δ``). So if the ε-upper trajectory of ``(s, u)`` ends above the
bounding box of ``V_X^{k+1}`` in some dimension, so does that of every pair ``(s', u')``
of the same step whose ε-upper corner is above ``s``'s and ``u' ≥_δ u``: all those pairs
are invalid. Likewise below, and for the emptiness of ``RS^AG2`` (an observed state
beyond ``σ^{k+1}``). Entries of split parents keep pruning their children. Only
provably invalid pairs are dropped, so the valid sets equal the exhaustive search's.

Reach boxes are cached per (symbol, input) — they do not depend on the target — and a
later check against a grown target reuses them (counted as cache hits, not evaluations).
"""
from __future__ import annotations

import numpy as np

from .obligations import reach_ag1, reach_ag2

__all__ = ["SEARCHES", "ReachCache", "search_inputs"]

SEARCHES = ("exhaustive", "ordered", "guided")


class ReachCache:
    """Evaluated pairs of one plan step: symbol id, its signed corners, input index, boxes.

    ``z_up``/``z_low`` are the symbol's ε-upper/ε-lower corners in signed coordinates
    (``ε x``, so the order is componentwise); ``lo``/``hi`` the clipped ``π_I(RS^AG2)``,
    ``raw_lo``/``raw_hi`` the unclipped ``π_I(RS^AG1)``.
    """

    FIELDS = ("sym", "z_up", "z_low", "inp", "lo", "hi", "raw_lo", "raw_hi", "empty")

    def __init__(self, d: int):
        self.sym = np.zeros(0, dtype=np.int64)
        self.inp = np.zeros(0, dtype=np.int64)
        self.empty = np.zeros(0, dtype=bool)
        for name in ("z_up", "z_low", "lo", "hi", "raw_lo", "raw_hi"):
            setattr(self, name, np.zeros((0, d)))

    def add(self, **fields):
        for name in self.FIELDS:
            setattr(self, name, np.concatenate([getattr(self, name), fields[name]]))

    def __len__(self):
        return self.sym.size


def _signed_corners(lo, hi, eps):
    """ε-upper and ε-lower corners in signed coordinates ``ε x``: ``(z_up, z_low)``."""
    pos = eps > 0
    return np.where(pos, hi, -lo), np.where(pos, lo, -hi)


def _failures(c, target, b_lo, b_hi, eps, nxt_lo, nxt_hi, obs):
    """Per cache entry: valid, and the four monotone failure kinds (see module docstring).

    ``up_high``: ε-upper trajectory ends ε-above the bounding box (or σ^{k+1}); ``low_low``:
    ε-lower trajectory ends ε-below it; ``low_high``: ε-lower trajectory ε-above σ^{k+1}
    in an observed dimension (empty RS^AG2); ``up_low``: ε-upper ε-below σ^{k+1} there.
    """
    valid = ~c.empty & target.contains(c.lo, c.hi)
    pos = eps > 0
    finite = np.all(np.isfinite(c.raw_lo) & np.isfinite(c.raw_hi), axis=1) & ~valid
    # Clipped box against the bounding box of the target.
    above, below = c.hi > b_hi, c.lo < b_lo
    up_high = np.any(np.where(pos, above, below), axis=1)
    low_low = np.any(np.where(pos, below, above), axis=1)
    # Raw box against σ^{k+1} in the observed dimensions (emptiness of RS^AG2).
    raw_above, raw_below = (c.raw_lo > nxt_hi) & obs, (c.raw_hi < nxt_lo) & obs
    low_high = np.any(np.where(pos, raw_above, raw_below), axis=1)
    up_low = np.any(np.where(pos, raw_below, raw_above), axis=1)
    return valid, up_high & finite, low_low & finite, low_high & finite, up_low & finite


def search_inputs(reach, problem, sub, k, part, todo, target, cache: ReachCache, mode: str, budget=None):
    """Choose an input for the symbols ``todo`` (indices into ``part``) of plan step ``k``.

    Returns ``(choice (len(todo),) input index or -1, cache_hits)``; evaluations are
    counted by ``reach`` itself. ``budget()`` is called after every batch of evaluations
    (it may raise to stop the search).
    """
    inputs = sub.input_values
    m, t = inputs.shape[0], todo.size
    choice = np.full(t, -1, dtype=int)
    if t == 0 or target.empty:
        return choice, 0  # nothing can be inside an empty target
    d = part.cell.dim
    b_lo, b_hi = target.lo.min(axis=0), target.hi.max(axis=0)
    nxt = problem.plan[k + 1].project(sub.modelled)
    obs = np.zeros(d, dtype=bool)
    obs[sub.observed_in_modelled] = True
    eps_i = reach.eps[sub.modelled]  # the state signs the operator uses
    signed_u = inputs * reach.delta[sub.inputs]  # the lattice in δ-signed coordinates
    z_up, z_low = _signed_corners(part.lo[todo], part.hi[todo], eps_i)
    todo_ids = part.ids[todo]
    order = np.argsort(todo_ids, kind="stable")
    sorted_ids = todo_ids[order]

    def row_of(sym):
        """Row in ``todo`` of each symbol id (``-1``: not a symbol being searched)."""
        pos = np.clip(np.searchsorted(sorted_ids, sym), 0, max(sorted_ids.size - 1, 0))
        return np.where(sorted_ids[pos] == sym, order[pos], -1)

    alive = np.ones((t, m), dtype=bool)
    known_valid = np.zeros((t, m), dtype=bool)
    evaluated = np.zeros((t, m), dtype=bool)

    # Entries per chunk of the pruning step, so that (entries x inputs x |J|) stays ~8M.
    chunk = max(1, 8_000_000 // max(1, m * signed_u.shape[1] + t * d))

    def absorb(c, prune=True):
        """Apply the verdicts of cache entries ``c`` (a ReachCache or a view of one)."""
        valid, up_high, low_low, low_high, up_low = _failures(c, target, b_lo, b_hi, eps_i, nxt.lo, nxt.hi, obs)
        own = row_of(c.sym)
        mine = own >= 0
        known_valid[own[mine & valid], c.inp[mine & valid]] = True
        alive[own[mine & ~valid], c.inp[mine & ~valid]] = False
        if not prune:
            return
        kill = np.zeros((t, m), dtype=bool)
        # (flag, which corner, corner direction, input direction): kill every (row, input)
        # whose corner and input are both beyond the entry's in that direction.
        for flag, z_rows, z_entry, up in ((up_high, z_up, c.z_up, True), (low_low, z_low, c.z_low, False),
                                          (low_high, z_low, c.z_low, True), (up_low, z_up, c.z_up, False)):
            for start in range(0, int(flag.sum()), chunk):
                e = np.flatnonzero(flag)[start:start + chunk]
                if up:
                    rows = np.all(z_rows[None, :, :] >= z_entry[e][:, None, :], axis=2)  # (E, t)
                    cols = np.all(signed_u[None, :, :] >= signed_u[c.inp[e]][:, None, :], axis=2)  # (E, m)
                else:
                    rows = np.all(z_rows[None, :, :] <= z_entry[e][:, None, :], axis=2)
                    cols = np.all(signed_u[None, :, :] <= signed_u[c.inp[e]][:, None, :], axis=2)
                kill |= (rows.T.astype(np.float32) @ cols.astype(np.float32)) > 0
        alive[:] = alive & (~kill | known_valid)

    hits = 0
    if len(cache):
        mine = np.isin(cache.sym, todo_ids)
        hits = int(mine.sum())
        rows = row_of(cache.sym[mine])
        evaluated[rows, cache.inp[mine]] = True
        absorb(cache, prune=mode != "exhaustive")  # own entries decide, all entries (parents, siblings) prune

    def evaluate(rows, inp):
        sym = todo[rows]
        lo, hi = reach_ag1(reach, sub, problem.plan[k], part.lo[sym], part.hi[sym], inputs[inp],
                           problem.u_lo, problem.u_hi)
        lo2, hi2, empty = reach_ag2(sub, problem.plan[k + 1], lo, hi)
        new = ReachCache(d)
        new.add(sym=part.ids[sym], z_up=z_up[rows], z_low=z_low[rows], inp=inp, lo=lo2, hi=hi2,
                raw_lo=lo[:, sub.modelled], raw_hi=hi[:, sub.modelled], empty=empty)
        cache.add(**{name: getattr(new, name) for name in ReachCache.FIELDS})
        evaluated[rows, inp] = True
        absorb(new, prune=mode != "exhaustive")
        if budget is not None:
            budget()

    if mode == "exhaustive":
        rows, inp = np.nonzero(~evaluated)
        step = max(1, 2_000_000 // max(1, problem.system.n))  # bounded memory; the budget is checked per chunk
        for start in range(0, rows.size, step):
            evaluate(rows[start:start + step], inp[start:start + step])
        return np.where(known_valid.any(axis=1), known_valid.argmax(axis=1), -1), hits

    span = np.ptp(inputs, axis=0)
    unit = (inputs - inputs.min(axis=0)) / np.where(span > 0, span, 1.0)
    undecided = np.ones(t, dtype=bool)
    while True:
        if mode == "ordered":
            # The first surviving input in order; decided once it is known valid.
            first = np.where(alive.any(axis=1), alive.argmax(axis=1), -1)
            done = undecided & ((first < 0) | known_valid[np.arange(t), np.maximum(first, 0)])
            choice[done] = first[done]
        else:
            anyv = known_valid.any(axis=1)
            done = undecided & (anyv | ~alive.any(axis=1))
            choice[done] = np.where(anyv[done], known_valid[done].argmax(axis=1), -1)
        undecided &= ~done
        rows = np.flatnonzero(undecided)
        if rows.size == 0:
            return choice, hits
        if mode == "ordered":
            inp = first[rows]
        else:
            inp = _guess(cache, z_up[rows], z_low[rows], alive[rows], inputs, unit, b_lo, b_hi)
        evaluate(rows, inp)


def _guess(cache, z_up, z_low, alive, inputs, unit, b_lo, b_hi):
    """Guided choice: the surviving input whose box, predicted by a linear fit of the step's
    cached boxes on (symbol, input), overflows the target's bounding box least; with too
    few cached boxes, the survivor nearest the centre of the survivors."""
    ok = np.all(np.isfinite(cache.lo) & np.isfinite(cache.hi), axis=1) & ~cache.empty
    feats = lambda z_up, z_low, u: np.concatenate([np.ones((len(u), 1)), z_up, z_low, u], axis=1)
    nfeat = 1 + 2 * z_up.shape[1] + inputs.shape[1]
    if ok.sum() >= 2 * nfeat:
        x = feats(cache.z_up[ok], cache.z_low[ok], inputs[cache.inp[ok]])
        coef, *_ = np.linalg.lstsq(x, np.concatenate([cache.lo[ok], cache.hi[ok]], axis=1), rcond=None)
        s, m = len(z_up), inputs.shape[0]
        xq = feats(np.repeat(z_up, m, axis=0), np.repeat(z_low, m, axis=0), np.tile(inputs, (s, 1)))
        pred = (xq @ coef).reshape(s, m, -1)
        d = b_lo.size
        over = np.maximum(pred[:, :, d:] - b_hi, b_lo - pred[:, :, :d]).max(axis=2)
        return np.where(alive, over, np.inf).argmin(axis=1)
    centre = (alive[:, :, None] * unit[None]).sum(axis=1) / alive.sum(axis=1)[:, None]
    dist = np.where(alive, ((unit[None] - centre[:, None, :]) ** 2).sum(axis=2), np.inf)
    return dist.argmin(axis=1)
