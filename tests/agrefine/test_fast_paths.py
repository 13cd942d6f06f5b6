"""The speed-ups compute exactly what the plain code computes.

rk4's chunked stage min/max, the building model's ``bind`` and its sparse conduction,
the ``np.unique`` replacements of :mod:`agrefine.boxes`: bitwise the same arrays; what
``agrefine solve`` no longer imports; and every decision of the refinement (the input searches'
bookkeeping) bit for bit the stored reference on 13 cases (:mod:`decisions`).
"""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agrefine.boxes import BoxUnion, _sorted_unique, _unique_rows, split_boxes_along
from agrefine.systems import rk4
from decisions import CASES, STORED, fingerprint  # tests/agrefine (conftest puts it on sys.path)

ROOT = Path(__file__).resolve().parents[2]


def rk4_per_step(f, x, duration, steps):
    """The integrator before the change: a fresh array per stage, min/max taken every step."""
    h = duration / steps
    x = np.array(x, dtype=float)
    mn, mx = x.copy(), x.copy()
    for i in range(steps):
        k1 = f(x, 2 * i)
        x2 = x + (h / 2) * k1
        k2 = f(x2, 2 * i + 1)
        x3 = x + (h / 2) * k2
        k3 = f(x3, 2 * i + 1)
        x4 = x + h * k3
        k4 = f(x4, 2 * i + 2)
        x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        for state in (x2, x3, x4, x):
            np.minimum(mn, state, out=mn)
            np.maximum(mx, state, out=mx)
    return x, mn, mx


@pytest.mark.parametrize("rows", [3, 1200])  # one chunk of all 10 steps; chunks of 6 steps (2^18 // (4 x 1200 x 9))
def test_rk4_chunked_observer_is_bitwise_the_per_step_one(rows):
    rng = np.random.default_rng(3)
    a = rng.normal(size=(9, 9))
    f = lambda x, j: np.sin(x @ a) - 0.1 * x * (1 + j)  # noqa: E731 - depends on the node j too
    x0 = rng.normal(size=(rows, 9))
    want, want_mn, want_mx = rk4_per_step(f, x0, 2.0, 10)
    got = {}
    x = rk4(f, x0, 2.0, 10, observer=lambda mn, mx: got.update(mn=mn, mx=mx))
    assert np.array_equal(x, want) and np.array_equal(got["mn"], want_mn) and np.array_equal(got["mx"], want_mx)
    traj = rk4(f, x0, 2.0, 10, observer=lambda mn, mx: None, trajectory=True)
    assert traj.shape == (11, rows, 9) and np.array_equal(traj[-1], want)
    assert np.array_equal(traj[0], x0) and not np.array_equal(traj[5], traj[6])  # every step its own copy


@pytest.mark.parametrize("rooms", [8, 40])  # dense conduction (n <= 32) and sparse (scipy's CSR product)
def test_building_rhs_and_bind_are_bitwise_the_plain_formula(rooms):
    from scipy.sparse import csr_matrix

    from agrefine_sim.building import KELVIN, building

    names = list(range(1, rooms + 1))
    doors = [[i, i + 1] for i in names[:-1:2]]
    walls = [[i, i + 1] for i in names[1:-1:2]]
    system = building(names, doors, walls, {1: 2, rooms: 1}, ventilation={2: {2: 0.75, 3: 0.25}})
    rng = np.random.default_rng(rooms)
    x = rng.uniform(20, 30, (7, rooms))
    u = rng.uniform(-1, 0, (7, rooms))
    w = np.tile([15.0, 26.0, 28.0, 37.0], (7, 1))
    plain = system.rhs(x, u, w)
    assert np.array_equal(system.bind(u, w)(x), plain)
    # The same sums with the public scipy operator: bit for bit.
    a, ext, mix = system.params["coupling"], system.params["exterior_walls"], system.params["mix"]
    if rooms > 32:  # the model keeps them sparse: the reference forms the dense matrices
        assert a.nnz < rooms * rooms / 4 and mix.nnz < rooms * rooms / 4
        a, mix = a.toarray(), mix.toarray()
    leak = 1e-5 + 1e-5 + 1e-5 * ext
    linear = a - np.diag(a.sum(axis=1) + leak)
    ref = (csr_matrix(linear) @ x.T).T if rooms > 32 else x @ np.ascontiguousarray(linear.T)
    w_map = np.zeros((4, rooms))
    w_map[0], w_map[1], w_map[2] = 1e-5, 1e-5, 1e-5 * ext
    ref = ref + w @ w_map
    ref = ref + (u @ np.ascontiguousarray(mix.T)) * (x - w[:, 0:1]) * 2e-4
    y, tb = (x + KELVIN) ** 2, (w[:, 3:4] + KELVIN) ** 2
    ref = ref + 1e-13 * (tb * tb - y * y)
    assert np.array_equal(ref, plain)


def test_sorted_unique_and_unique_rows_match_numpy():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 6, 40).astype(float)
    assert np.array_equal(_sorted_unique(a), np.unique(a)) and _sorted_unique(a[:0]).size == 0
    dims = rng.random((30, 4)) < 0.5
    patterns, which = _unique_rows(dims)
    want_p, want_w = np.unique(dims, axis=0, return_inverse=True)
    assert np.array_equal(patterns, want_p) and np.array_equal(which, want_w.reshape(-1))
    lo, hi = rng.random((30, 4)), 1 + rng.random((30, 4))
    dims[~dims.any(axis=1), 0] = True
    c_lo, c_hi, counts = split_boxes_along(lo, hi, 2, dims)
    assert counts.sum() == c_lo.shape[0] and np.all(c_lo >= np.repeat(lo, counts, axis=0))
    union = BoxUnion(c_lo, c_hi)
    assert union.contains(lo, hi).all() and not union.contains(lo - 0.5, hi).any()


def test_solve_does_not_import_what_it_does_not_use():
    """``agrefine solve`` without --plots/--controllers: no plugin lookup, no cryptography,
    matplotlib, scipy or numpy.ma (each costs 0.03-0.3 s of a ~0.5 s process)."""
    code = ("import sys; from agrefine.cli import main; rc = main(['solve', 'config/building8.yaml', '--quiet']); "
            "print(rc, *sorted(m for m in ('importlib.metadata', 'cryptography', 'matplotlib', 'scipy', 'numpy.ma') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "0", out.stdout.strip().splitlines()[-1]


DOCUMENTS = [
    "a: 1\nb: [1, 2.5, -3e-2, .inf]\nc: {d: null, e: ~, f: yes, g: '0x1F', h: 0x1F, i: 2026-12-18}\n",
    "x: &a [1, 2]\ny: *a\nz: !!str 12\n",
    "text: |\n  two\n  lines\n\nfolded: >\n  one\n  line\n",
    "a: 1\na: 2\n",                 # duplicate key
    "a: [1, 2\n",                  # malformed
    "a: *nope\n",                  # unknown alias
    "a: \x07\n",                   # non-printable
    "a: &x [*x]\n",                # recursive alias
    "a: " + "[" * 40 + "]" * 40 + "\n",  # too deep
    "a: !!python/object:os.system x\n",  # not a safe tag
    "- " + "&a [" + ", ".join(["1"] * 50) + "]\n- [" + ", ".join(["*a"] * 100) + "]\n",  # alias budget
    "\ufeffkey: 'caf\u00e9'\n",
    "a: 2026-13-01\n",             # a 13th month
]


@pytest.mark.parametrize("text", DOCUMENTS)
def test_libyaml_fast_path_gives_the_reference_loaders_value_or_message(text, monkeypatch):
    from agrefine.io import bounded
    from agrefine.errors import ProblemError

    def load():
        try:
            return bounded.load_yaml_bounded(text.encode("utf-8"), max_nodes=2000)
        except ProblemError as exc:
            return ("refused", str(exc))

    fast = load()
    if not isinstance(fast, tuple):  # accepted: by libyaml's loader itself, not through the fallback
        direct = bounded._FastBoundedLoader(text, max_nodes=2000, max_depth=32, max_aliases=100).get_single_data()
        assert repr(direct) == repr(fast)
    monkeypatch.setattr(bounded, "_FastBoundedLoader", None)
    reference = load()
    assert repr(fast) == repr(reference)


@pytest.mark.parametrize("case", sorted(CASES))
def test_decisions_are_bitwise_the_reference_fingerprints(case, monkeypatch):
    """Every symbol's bounds, level, id and chosen input, the input values and sets, the reach
    cache, valid symbols per step, refinement sequences, evaluation and cache-hit counts and the
    guaranteed region: as the plain code computed them (``decisions_reference.json``). On the numpy
    path of the building model (its compiled kernel sums BLAS's products in another order:
    ``tests/agrefine_sim/test_building_kernel.py`` compares the kernel's decisions with these)."""
    import json

    monkeypatch.setenv("AGREFINE_NO_KERNEL", "1")
    assert fingerprint(case) == json.loads(STORED.read_text())[case]


def sat_before(union):
    """The summed-area table of ``BoxUnion`` before its fast paths (corners of the boxes one dimension at a time)."""
    shape = tuple(c.size - 1 for c in union.coords)
    diff = np.zeros(tuple(s + 1 for s in shape), dtype=np.int32)
    strides = np.array(diff.strides, dtype=np.int64) // diff.itemsize
    flat, sign = np.zeros((1, union.lo.shape[0]), dtype=np.int64), np.ones((1, 1), dtype=np.int64)
    for j, c in enumerate(union.coords):
        flat = np.concatenate([flat + np.searchsorted(c, union.lo[:, j]) * strides[j],
                               flat + np.searchsorted(c, union.hi[:, j]) * strides[j]])
        sign = np.concatenate([sign, -sign])
    weights = np.broadcast_to(sign, flat.shape).reshape(-1)
    diff += np.bincount(flat.reshape(-1), weights, minlength=diff.size).astype(np.int32).reshape(diff.shape)
    cover = diff
    for j in range(union.dim):
        cover = np.cumsum(cover, axis=j)
    acc = (cover[tuple(slice(0, s) for s in shape)] <= 0).astype(np.int64)
    for j in range(union.dim):
        acc = np.cumsum(acc, axis=j)
    sat = np.zeros(tuple(s + 1 for s in shape), dtype=np.int64)
    sat[tuple(slice(1, None) for _ in shape)] = acc
    return sat.reshape(-1)


def contains_before(union, lo, hi):
    """``BoxUnion.contains`` before its fast paths: per dimension, then the 2^d corners of the table."""
    lo, hi = np.atleast_2d(np.asarray(lo, dtype=float)), np.atleast_2d(np.asarray(hi, dtype=float))
    n = lo.shape[0]
    if union.empty or n == 0:
        return np.zeros(n, dtype=bool)
    ok = ~np.any(lo > hi, axis=-1)
    a_idx, b_idx = [], []
    for j, c in enumerate(union.coords):
        ok &= (lo[:, j] >= c[0]) & (hi[:, j] <= c[-1])
        a = np.minimum(np.maximum(np.searchsorted(c, lo[:, j], side="right") - 1, 0), c.size - 2)
        b = np.minimum(np.maximum(np.searchsorted(c, hi[:, j], side="left") - 1, a), c.size - 2)
        a_idx.append(a)
        b_idx.append(b + 1)
    shape = tuple(c.size for c in union.coords)
    strides = np.array([int(np.prod(shape[j + 1:])) for j in range(len(shape))], dtype=np.int64)
    flat, sign = np.zeros((1, n), dtype=np.int64), np.ones((1, 1), dtype=np.int64)
    for j in range(union.dim):
        flat = np.concatenate([flat + a_idx[j] * strides[j], flat + b_idx[j] * strides[j]])
        sign = np.concatenate([-sign, sign])
    return ok & ((sat_before(union)[flat] * sign).sum(axis=0) == 0)


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_box_union_contains_is_the_plain_test_for_few_and_many_queries(d):
    """Few queries and many (in chunks) get the answers of the code before; queries on, inside and beyond
    faces, empty, degenerate, infinite."""
    rng = np.random.default_rng(d)
    seen = set()
    for trial in range(20):
        m = int(rng.integers(1, 12))
        lo = rng.integers(0, 6, (m, d)).astype(float) / 2
        hi = lo + rng.integers(0, 4, (m, d)) / 2  # some degenerate
        union = BoxUnion(lo, hi)
        assert np.array_equal(union.sat, sat_before(union))
        q_lo = rng.integers(-1, 8, (300, d)).astype(float) / 2
        q_hi = q_lo + rng.integers(-1, 4, (300, d)) / 2  # some empty
        q_lo[::17], q_hi[::23] = -np.inf, np.inf
        want = contains_before(union, q_lo, q_hi)
        assert np.array_equal(union.contains(q_lo, q_hi), want)
        for n in (1, 2, 3, 4, 5, 8, 17, 32, 33):
            for s in range(0, 80, n):
                assert np.array_equal(union.contains(q_lo[s:s + n], q_hi[s:s + n]), want[s:s + n])
        assert union.contains(q_lo[0], q_hi[0]).tolist() == want[:1].tolist()  # one box (d,)
        seen.update(want.tolist())
    assert seen == {True, False}
    many = np.repeat(q_lo, (2 ** 20 >> d) // 300 + 2, axis=0), np.repeat(q_hi, (2 ** 20 >> d) // 300 + 2, axis=0)
    assert np.array_equal(union.contains(*many), contains_before(union, *many))  # more than one chunk
