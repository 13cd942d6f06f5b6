"""The compiled bookkeeping (``agrefine.search._pairs``) does exactly what the numpy path of
:class:`agrefine.search.pairs.Pairs` does: the same cache entries (every buffer's bytes), verdicts,
evaluated pairs and pruning, on random searches, and the same decisions (the 13 fingerprints of
:mod:`decisions`, with the building model on its numpy path as there)."""
import copy
import json

import decisions  # tests/agrefine (conftest puts it on sys.path)
import numpy as np
import pytest

from agrefine.plan import Plan
from agrefine.boxes import Box, BoxUnion
from agrefine.search import pairs as input_pairs
from agrefine.search.cache import ReachCache, signed_corners

_pairs = pytest.importorskip("agrefine.search._pairs")

VALUES = np.array([-1.5, -1.0, -0.5, -0.0, 0.0, 0.5, 1.0, 1.5, 2.0])  # few values: ties with every threshold


class Sub:
    def __init__(self, rng, n, d):
        self.modelled = np.sort(rng.choice(n, size=d, replace=False))
        k = rng.integers(0, d + 1)  # no observed dimension, some, or all
        self.observed_in_modelled = np.sort(rng.choice(d, size=k, replace=False))
        self.observed = self.modelled[self.observed_in_modelled]
        self.n = n


class FakeReach:
    """A reach operator whose boxes are drawn at random (NaN, ±inf, empty and degenerate boxes among them)."""

    def __init__(self, rng, n, d, nu):
        self.sub, self.rng = Sub(rng, n, d), rng
        self.eps = rng.choice([-1.0, 1.0], size=n)
        self.delta = rng.choice([-1.0, 1.0], size=nu + 1)
        self.sub.inputs = np.sort(rng.choice(nu + 1, size=nu, replace=False))
        self.calls = []

    def boxes(self, rows):
        rng, n = self.rng, self.sub.n
        lo = rng.choice(VALUES, size=(rows, n))
        hi = lo + rng.choice([-0.5, 0.0, 0.5, 1.0, 2.0], size=(rows, n))  # some empty
        special = rng.random((rows, n))
        lo[special < 0.04], hi[special > 0.96] = np.nan, np.inf
        lo[(special > 0.5) & (special < 0.53)] = -np.inf
        return lo, hi

    def __call__(self, cell, lo, hi, u):
        assert lo.shape[0] == hi.shape[0] == u.shape[0]
        out = self.boxes(lo.shape[0])
        self.calls.append(out)
        return out


class Replay:
    """The boxes another FakeReach returned, call for call."""

    def __init__(self, reach):
        self.sub, self.eps, self.delta, self._calls = reach.sub, reach.eps, reach.delta, iter(reach.calls)

    def __call__(self, cell, lo, hi, u):
        return next(self._calls)


def random_search(seed, entries):
    """A random search set-up: ``(reach, plan, part, todo, target)`` with ``entries`` cached boxes."""
    rng = np.random.default_rng(seed)
    d, nu = int(rng.integers(1, 4)), int(rng.integers(1, 3))
    n = d + int(rng.integers(0, 3))
    reach = FakeReach(rng, n, d, nu)
    s, m = int(rng.integers(1, 12)), int(rng.integers(1, 10))
    lo = rng.choice(VALUES, size=(s, d))
    part = type("Part", (), {})()
    part.k, part.lo, part.hi = 0, lo, lo + rng.choice([0.5, 1.0], size=(s, d))
    part.ids = rng.permutation(3 * s)[:s].astype(np.int64)
    part.inputs = rng.choice(VALUES, size=(m, nu))
    part.cell = Box(np.zeros(d), np.ones(d))
    part.cache = ReachCache(d)
    nxt_lo = rng.choice(VALUES, size=n)
    plan = Plan([Box(np.zeros(n), np.ones(n)), Box(nxt_lo, nxt_lo + rng.choice([0.0, 0.5, 1.0, 2.0], size=n))])
    # The cache: the step's own symbols, their siblings and parents (ids not searched).
    if entries:
        e = entries
        raw_lo, raw_hi = reach.boxes(e)
        sym = rng.choice(np.concatenate([part.ids, [3 * s + 1, 3 * s + 2]]), size=e)
        z_up, z_low = signed_corners(rng.choice(VALUES, size=(e, d)), rng.choice(VALUES, size=(e, d)),
                                     reach.eps[reach.sub.modelled])
        lo2, hi2, empty = input_pairs.reach_ag2(reach.sub, plan[1], raw_lo, raw_hi)
        part.cache.add(sym=sym, z_up=z_up, z_low=z_low, inp=rng.integers(0, m, size=e), lo=lo2, hi=hi2,
                       raw_lo=raw_lo[:, reach.sub.modelled], raw_hi=raw_hi[:, reach.sub.modelled], empty=empty)
    todo = np.sort(rng.choice(s, size=int(rng.integers(1, s + 1)), replace=False))
    k = int(rng.integers(1, 4))  # a union of several boxes
    t_lo = rng.choice(VALUES, size=(k, d))
    target = BoxUnion(t_lo, t_lo + rng.choice([0.5, 1.0, 2.0, 3.0], size=(k, d)))
    return rng, reach, plan, part, todo, target


def state(pairs):
    c = pairs.cache
    bufs = [getattr(c, name) for name in ReachCache.FIELDS + ReachCache.DERIVED]
    return [pairs.alive.tobytes(), pairs.known_valid.tobytes(), pairs.evaluated.tobytes(), len(c)] + [
        (b.dtype.str, b.shape, b.tobytes()) for b in bufs]


@pytest.mark.parametrize("seed", range(150))
def test_compiled_reuse_and_evaluate_are_the_numpy_path(seed, monkeypatch):
    entries = [0, 1, 3, 4, 5, 40][seed % 6]  # few (element by element) and many (vectorised) entries
    rng, reach, plan, part, todo, target = random_search(seed, entries)
    prune = seed % 5 != 0
    part_np = copy.deepcopy(part)
    monkeypatch.delenv("AGREFINE_NO_KERNEL", raising=False)
    fast = input_pairs.Pairs(reach, plan, part, todo, target, prune, None)
    monkeypatch.setenv("AGREFINE_NO_KERNEL", "1")
    slow = input_pairs.Pairs(Replay(reach), plan, part_np, todo, target, prune, None)
    assert fast.kernel is _pairs and slow.kernel is None
    if seed % 3 == 0:
        slow.chunk = 2  # the numpy path's pruning in chunks of entries
    assert fast.reuse(part.cache) == slow.reuse(part_np.cache)
    assert state(fast) == state(slow)
    t, m = todo.size, part.inputs.shape[0]
    for _ in range(4):
        if rng.random() < 0.5:  # sorted distinct rows, one input each (the views of all rows or one)
            rows = np.sort(rng.choice(t, size=int(rng.choice([1, t, rng.integers(1, t + 1)])), replace=False))
            distinct = True
        else:  # any rows, repeated pairs among them, more than a few
            rows, distinct = rng.integers(0, t, size=int(rng.integers(1, 9))), False
        inp = rng.integers(0, m, size=rows.size)
        fast.evaluate(rows, inp, distinct)
        slow.evaluate(rows, inp, distinct)
        assert state(fast) == state(slow)
        some = rng.permutation(t)[:int(rng.integers(0, t + 1))].astype(np.int64)  # the decisions of any rows
        choice_fast, choice_slow = np.full(t, -7, np.int64), np.full(t, -7, np.int64)
        left = fast.undecided(some.copy(), choice_fast)
        assert left.tolist() == slow.undecided(some.copy(), choice_slow).tolist()
        assert choice_fast.tolist() == choice_slow.tolist() and state(fast) == state(slow)
    # A later search at the same step takes the whole cache (its own entries, more than a few).
    monkeypatch.delenv("AGREFINE_NO_KERNEL")
    again = input_pairs.Pairs(reach, plan, part, todo, target, prune, None)
    monkeypatch.setenv("AGREFINE_NO_KERNEL", "1")
    again_np = input_pairs.Pairs(reach, plan, part_np, todo, target, prune, None)
    assert again.reuse(part.cache) == again_np.reuse(part_np.cache)
    assert state(again) == state(again_np)


def test_compiled_union_table_is_the_numpy_sat_bit_for_bit():
    """``_pairs.union_table`` (what a search's kernel reads) against :attr:`BoxUnion.sat` (numpy): every entry,
    for unions of 1-40 boxes in 1-5 dimensions (lattice faces shared by many boxes, random faces, degenerate
    and overlapping boxes, empty ones dropped) and for one of 7 dimensions; a box beyond the grid refused."""
    rng = np.random.default_rng(5)
    holes = {}  # dimension -> unions with and without uncovered cells in their grid
    for trial in range(600):
        d = int(rng.integers(1, 6)) if trial else 7
        m = 1 if rng.random() < 0.15 else int(rng.integers(1, (41, 41, 25, 10, 6, 4, 4)[d - 1]))  # <= ~10^6 cells
        lattice = rng.random() < 0.7
        lo = rng.integers(0, 6, size=(m, d)) * 0.5 if lattice else rng.normal(size=(m, d))
        hi = lo + (rng.integers(0, 4, size=(m, d)) * 0.5 if lattice else rng.random((m, d)))
        if rng.random() < 0.2:
            hi[0, 0] = lo[0, 0] - 1.0  # an empty box, dropped
        union = BoxUnion(lo, hi)
        if union.empty:
            continue
        coords, ints, sat = input_pairs._union_arrays(union, _pairs)
        assert sat.dtype == np.int64 and sat.tobytes() == union.sat.tobytes()
        holes.setdefault(d, set()).add(bool(union.sat.max() > 0))
    assert all(holes[d] == {True, False} for d in range(1, 6)) and 7 in holes, holes
    union = BoxUnion(np.zeros((1, 2)), np.ones((1, 2)))
    coords, ints, sat = input_pairs._union_arrays(union, _pairs)
    out = np.full(sat.size, 7, np.int64)
    with pytest.raises(ValueError, match="lo, hi: a box empty or beyond the grid"):
        _pairs.union_table(coords, ints, np.zeros((1, 2)), np.full((1, 2), 2.0), out)
    assert (out == 7).all()  # refused before anything was written


def test_every_outcome_occurs_in_the_random_cases(monkeypatch):
    """The random cases above are not vacuous: valid and invalid entries, NaN/inf and empty boxes,
    pruned pairs beyond the evaluated ones."""
    monkeypatch.delenv("AGREFINE_NO_KERNEL", raising=False)
    seen = dict(valid=0, empty=0, unbounded=0, pruned=0)
    for seed in range(150):
        rng, reach, plan, part, todo, target = random_search(seed, 40)
        pairs = input_pairs.Pairs(reach, plan, part, todo, target, True, None)
        pairs.reuse(part.cache)
        c = part.cache
        seen["valid"] += int(pairs.known_valid.sum())
        seen["empty"] += int(c.empty.sum())
        seen["unbounded"] += int((~c.bounded).sum())
        seen["pruned"] += int((~pairs.alive & ~pairs.evaluated).sum())
    assert min(seen.values()) > 0, seen


def test_no_kernel_is_read_when_a_search_starts_and_numpy_is_the_fallback(monkeypatch):
    _, reach, plan, part, todo, target = random_search(1, 3)
    monkeypatch.setenv("AGREFINE_NO_KERNEL", "1")
    assert input_pairs.Pairs(reach, plan, part, todo, target, True, None).kernel is None
    monkeypatch.setenv("AGREFINE_NO_KERNEL", "0")
    assert input_pairs.Pairs(reach, plan, part, todo, target, True, None).kernel is _pairs
    monkeypatch.setattr(input_pairs, "_COMPILED", False)  # not built: its import failed once
    assert input_pairs.Pairs(reach, plan, part, todo, target, True, None).kernel is None


def test_the_kernel_refuses_arrays_of_the_wrong_kind_or_size(monkeypatch):
    monkeypatch.delenv("AGREFINE_NO_KERNEL", raising=False)
    _, reach, plan, part, todo, target = random_search(2, 3)
    pairs = input_pairs.Pairs(reach, plan, part, todo, target, True, None)
    bufs, ctx = part.cache.reserve(1), pairs.context
    lo, hi = reach.boxes(1)
    rows, inp = np.zeros(1, np.int64), np.zeros(1, np.int64)
    before = state(pairs)
    with pytest.raises(TypeError, match="rows: expected a 1-d int64 array"):
        _pairs.evaluate(ctx, bufs, 3, rows.astype(np.int32), inp, lo, hi)
    with pytest.raises(ValueError, match="out of range"):
        _pairs.evaluate(ctx, bufs, 3, rows + todo.size, inp, lo, hi)
    with pytest.raises(ValueError, match="too short"):
        _pairs.evaluate(ctx, bufs, bufs["sym"].shape[0], rows, inp, lo, hi)
    with pytest.raises(TypeError, match="cache: no 'zkeys'"):
        _pairs.reuse(ctx, {k: v for k, v in bufs.items() if k != "zkeys"}, 3)
    with pytest.raises(TypeError, match="missing keyword argument 'known_valid'"):
        _pairs.Context(alive=pairs.alive)
    assert state(pairs) == before  # refused before anything was written


def test_the_kernel_refuses_sizes_that_overflow(monkeypatch):
    """The attacks of issue 18 item 4: ``start + n`` past 2^63 (start = 2^63 - 1), and a summed-area table
    whose bound ``sum (top + 1) stride`` wraps around 2^64 (top 3, stride 2^62; top 4, stride (2^64 + 4) / 5,
    which read far outside the table)."""
    monkeypatch.delenv("AGREFINE_NO_KERNEL", raising=False)
    _, reach, plan, part, todo, target = random_search(2, 3)
    pairs = input_pairs.Pairs(reach, plan, part, todo, target, True, None)
    bufs, (lo, hi) = part.cache.reserve(1), reach.boxes(1)
    rows = inp = np.zeros(1, np.int64)
    before = state(pairs)
    with pytest.raises(ValueError, match="start . len.rows. overflows"):
        _pairs.evaluate(pairs.context, bufs, 2**63 - 1, rows, inp, lo, hi)
    coords, ints, sat = input_pairs._union_arrays(target, _pairs)
    d = pairs.z_up.shape[1]
    const = input_pairs._constants(reach, plan, 0)
    ctx = dict(alive=pairs.alive, known_valid=pairs.known_valid, evaluated=pairs.evaluated, ids=pairs.ids,
               z_up=pairs.z_up, z_low=pairs.z_low, sorted_ids=pairs._sorted_ids, order=pairs._order,
               modelled=const.modelled, observed=const.observed, clip_lo=const.clip_lo, clip_hi=const.clip_hi,
               thresholds=pairs.thresholds, kinds=pairs.kinds, zrows=pairs._zrows, su2=pairs._su2, coords=coords,
               ints=ints, sat=sat, prune=True)
    _pairs.Context(**ctx)
    for top, stride in ((3, 2**62), (4, 3689348814741910324)):
        bad = ints.copy()
        bad[d + 1], bad[2 * d + 1] = top, stride
        with pytest.raises(ValueError, match="ints: tops"):
            _pairs.Context(**dict(ctx, ints=bad))
    bad = ints.copy()
    bad[2 * d + 1] = 2**62  # the right tops, strides not those of the table
    with pytest.raises(ValueError, match="ints: strides"):
        _pairs.Context(**dict(ctx, ints=bad))
    assert state(pairs) == before


@pytest.mark.parametrize("case", sorted(decisions.CASES))
def test_decisions_with_the_compiled_bookkeeping_are_the_reference_fingerprints(case, monkeypatch):
    """:func:`decisions.fingerprint` with the building model made on its numpy path
    (``AGREFINE_NO_KERNEL=1``, read when the model is made) and the searches then started without it:
    the compiled bookkeeping, whose every call is counted."""
    stored = json.loads(decisions.STORED.read_text())[case]
    made, calls = decisions.problem_of, []

    def numpy_model(name):
        monkeypatch.setenv("AGREFINE_NO_KERNEL", "1")
        problem = made(name)
        monkeypatch.delenv("AGREFINE_NO_KERNEL")
        return problem

    for name in ("evaluate", "reuse"):
        real = getattr(_pairs, name)
        monkeypatch.setattr(_pairs, name, lambda *a, _f=real, _n=name: (calls.append(_n), _f(*a))[1])
    monkeypatch.setattr(decisions, "problem_of", numpy_model)
    assert decisions.fingerprint(case) == stored
    if case == "building8_centralized":  # input_search per_dimension: its own bookkeeping, no Pairs
        assert calls == []
    else:
        assert "evaluate" in calls and "reuse" in calls
