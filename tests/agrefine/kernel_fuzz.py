"""Hostile arguments for the compiled kernels ``agrefine.search._pairs`` and ``agrefine_sim._rk4``.

Run as a script, ``python -X dev kernel_fuzz.py pairs|rk4 [examples]`` with ``PYTHONMALLOC=debug``
(test_fuzz.py and test_building_kernel.py do), so that a write out of bounds aborts the process
instead of passing silently. Each example draws a valid call (the sizes, the values), then makes
every change it knows of one argument at a time: another dtype, byte order, number of dimensions or
shape, a transposed, strided, read-only or foreign object, an index out of range, a size or an offset
that overflows, a missing or unknown keyword. A change
that keeps the values and their meaning (another memory layout the kernel reads, int64 spelled
``'q'``, ``(rows, 1)`` for ``(rows,)``, a read-only input) must give bitwise the valid call's
result; every other must raise TypeError, ValueError or OverflowError and write nothing. Prints
``{change: {outcome: count}}`` as JSON on its last line.
"""
from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

REFUSALS = (TypeError, ValueError, OverflowError)
#: Integers no index or size may take (with each array's own bound added).
HOSTILE_INTS = [-1, -2**63, 2**63 - 1, 2**62, 2**31]
VALUES = np.array([-1.5, -0.5, -0.0, 0.0, 0.5, 1.0, 2.0, np.nan, np.inf, -np.inf])
SEEN = defaultdict(Counter)


def _readonly(a):
    b = a.copy()
    b.flags.writeable = False
    return b


def layouts(a, contiguous_only: bool):
    """``(label, value, same)`` for ``a`` in other memory layouts with the same values: ``same`` where the
    kernel must read it as ``a`` (any strides; or, ``contiguous_only``, only where it is still C-contiguous)."""
    out = [("memoryview", memoryview(a), True)]
    if a.ndim and a.shape[0]:
        strided = np.repeat(a, 2, axis=0)[::2]  # the same values, every other row
        reverse = a[::-1].copy()[::-1]  # negative strides
        out += [("strided", strided, not contiguous_only or strided.flags.c_contiguous),
                ("negative strides", reverse, not contiguous_only or reverse.flags.c_contiguous)]
    if a.ndim >= 2:
        fortran = np.asfortranarray(a)
        out.append(("Fortran order", fortran, not contiguous_only or fortran.flags.c_contiguous))
    if a.dtype == np.int64:
        out.append(("int64 as 'q'", a.astype(np.longlong), True))
    return out


def malformed(a, free_axes=()):
    """``(label, value)``: ``a`` changed so that no kernel may accept it (``free_axes``: axes whose length
    no other argument fixes, left alone)."""
    out = []
    for dt in (np.float64, np.float32, np.int64, np.int32, np.bool_, np.uint8, np.complex128):
        if np.dtype(dt) != a.dtype:
            with np.errstate(invalid="ignore", over="ignore"):  # NaN, inf, 1e10 as integers: any value
                out.append((f"dtype {np.dtype(dt).name}", a.astype(dt)))
    if a.dtype.itemsize > 1:
        out.append(("big-endian", a.astype(a.dtype.newbyteorder(">"))))
    out += [("ndim + 1 (leading)", a[None]), ("ndim + 1 (trailing)", a[..., None])]
    out.append(("ndim - 1", a.reshape(-1) if a.ndim > 1 else np.asarray(a.flat[0] if a.size else 0, a.dtype)))
    for k in range(a.ndim):
        if k in free_axes:
            continue
        pad = list(a.shape)
        pad[k] = 1
        more = np.concatenate([a, np.zeros(pad, a.dtype)], k)
        out.append((f"axis {k} + 1", more))
        if a.shape[k]:
            out.append((f"axis {k} - 1", a.take(range(a.shape[k] - 1), axis=k)))
    if a.ndim >= 2 and a.T.shape != a.shape:
        out.append(("transposed", np.ascontiguousarray(a.T)))
    out += [("None", None), ("list", a.tolist()), ("int", 3), ("bytes", a.tobytes()),
            ("bytearray", bytearray(a.tobytes()))]
    return out


def out_of_range(a, bound, any_change: bool):
    """``(label, value)``: ``a`` (int64) with one entry an index that is not one: negative, ``bound`` or
    beyond, or (``any_change``: every value is fixed by the others) any other value."""
    out = []
    if not a.size:
        return out
    for v in HOSTILE_INTS + [bound] + ([int(a.flat[0]) + 1] if any_change else []):
        for where in sorted({0, a.size - 1}):
            b = a.copy()
            if int(b.flat[where]) != v:
                b.flat[where] = v
                out.append((f"index {'any' if v == int(a.flat[0]) + 1 else v}", b))
    return out


def variants(name, value, writable=False, free_axes=(), index_bound=None, any_change=False, contiguous_only=False,
             skip=()):
    """Every change of the argument ``name``: ``(name, label, value, same)`` (``skip``: labels left out)."""
    out = [(name, label, v, same) for label, v, same in layouts(value, contiguous_only)]
    out.append((name, "read-only", _readonly(value), not writable))
    out += [(name, label, v, False) for label, v in malformed(value, free_axes) if label not in skip]
    if index_bound is not None:
        out += [(name, label, v, False) for label, v in out_of_range(value, index_bound, any_change)]
    return out


def check(run, base, changes):
    """Run the valid call ``base``, then each change of it: the same result, or refused with nothing
    written."""
    want = run(copy.deepcopy(base))[0]
    for name, label, value, same in changes:
        args = copy.deepcopy(base)
        where, key = name.split(".", 1)
        if label == "missing":
            del args[where][key]
        elif label == "unknown keyword":
            args[where]["unknown"] = 1
        else:
            args[where][key] = value
        before = snapshot(args)
        try:
            got = run(args)[0]
        except REFUSALS as exc:
            assert not same, f"{name} {label}: refused ({exc!r}) but it is the same call"
            assert str(exc), f"{name} {label}: {exc!r} says nothing"
            assert snapshot(args) == before, f"{name} {label}: written before it was refused"
            SEEN[label]["refused"] += 1
            continue
        assert same, f"{name} {label}: accepted"
        assert got == want, f"{name} {label}: another result"
        SEEN[label]["same"] += 1


def snapshot(args):
    """The bytes of every array in the call (what a refused call must leave as it was)."""
    out = []
    for part in args.values():
        for v in part.values() if isinstance(part, dict) else ():
            if isinstance(v, dict):
                out += [np.asarray(x).tobytes() for x in v.values() if isinstance(x, np.ndarray)]
            elif isinstance(v, (np.ndarray, memoryview)):
                out.append(np.asarray(v).tobytes())
        for v in part.get("cache", {}).values() if isinstance(part.get("cache"), dict) else ():
            if isinstance(v, memoryview):
                out.append(np.asarray(v).tobytes())
    return out


FUZZ = settings(deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck))


# ---- agrefine.search._pairs ----

def pairs_setting(draw):
    """A valid search set-up as :class:`agrefine.search.pairs.Pairs` makes it, and a call of it:
    ``{"ctx": Context keywords, "call": evaluate's, reuse's, undecided's or centre's arguments}``, or
    ``{"call": union_table's arguments}`` (the target union's table)."""
    from agrefine.boxes import BoxUnion
    from agrefine.search import _pairs
    from agrefine.search.pairs import _union_arrays
    from agrefine.search.cache import ReachCache, signed_corners

    d, t, m, nu = draw(st.integers(1, 3)), draw(st.integers(0, 5)), draw(st.integers(0, 4)), draw(st.integers(1, 2))
    nfull = d + draw(st.integers(0, 2))
    e = draw(st.integers(0, 6)) if m else 0  # cached entries
    n = draw(st.integers(0, 5)) if t * m else 0  # the batch to evaluate
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    eps = rng.choice([-1.0, 1.0], size=d)
    j, pos = np.arange(d), eps > 0
    kinds = np.stack([np.where(pos, j, d + j), np.where(pos, d + j, j),
                      np.where(pos, 2 * d + j, 3 * d + j), np.where(pos, 3 * d + j, 2 * d + j)]).astype(np.int64)
    lo = rng.choice(VALUES[:7], size=(t, d))
    z_up, z_low = signed_corners(lo, lo + 1.0, eps)
    ids = rng.permutation(3 * t)[:t].astype(np.int64)
    order = np.argsort(ids, kind="stable")
    su = rng.choice(VALUES[:7], size=(m, nu))
    boxes = rng.choice(VALUES[:7], size=(draw(st.integers(0, 3)), d))
    target = BoxUnion(boxes, boxes + rng.choice([0.5, 1.0, 2.0], size=boxes.shape))
    coords, ints, sat = _union_arrays(target, _pairs)
    ctx = dict(alive=np.ones((t, m), bool), known_valid=rng.random((t, m)) < 0.2, evaluated=np.zeros((t, m), bool),
               ids=ids, z_up=z_up, z_low=z_low, sorted_ids=ids[order], order=order,
               modelled=np.sort(rng.choice(nfull, size=d, replace=False)).astype(np.int64),
               observed=rng.random(d) < 0.5, clip_lo=rng.choice(VALUES, size=d), clip_hi=rng.choice(VALUES, size=d),
               thresholds=rng.choice(VALUES, size=4 * d), kinds=kinds,
               zrows=np.concatenate([z_up, -z_low, z_low, -z_up]).reshape(4, t, d), su2=np.stack([su, -su]),
               coords=coords, ints=ints, sat=sat, prune=bool(rng.random() < 0.8))
    cache = ReachCache(d)
    if e:
        raw_lo = rng.choice(VALUES, size=(e, d))
        cache.add(sym=rng.choice(np.concatenate([ids, [-5, 3 * t + 1]]), size=e), z_up=rng.choice(VALUES, size=(e, d)),
                  z_low=rng.choice(VALUES, size=(e, d)), inp=rng.integers(0, m, size=e), lo=raw_lo,
                  hi=raw_lo + rng.choice([-0.5, 0.0, 1.0], size=(e, d)), raw_lo=raw_lo, raw_hi=raw_lo + 1.0,
                  empty=rng.random(e) < 0.2)
    sizes = dict(t=t, m=m, d=d, nfull=nfull, rows=cache.reserve(0)["sym"].shape[0])
    kind = draw(st.sampled_from(["evaluate", "reuse", "undecided", "centre", "union_table"]))
    if kind == "centre" and not m:
        kind = "undecided"
    if kind == "union_table" and target.empty:
        kind = "reuse"
    if kind == "evaluate":
        lo_b = rng.choice(VALUES, size=(n, nfull))
        call = dict(kernel="evaluate", cache=cache.reserve(n), start=len(cache),
                    rows=rng.integers(0, max(t, 1), size=n), inp=rng.integers(0, max(m, 1), size=n), lo=lo_b,
                    hi=lo_b + rng.choice([-0.5, 0.0, 1.0], size=(n, nfull)))
    elif kind == "reuse":
        call = dict(kernel="reuse", cache=cache.reserve(0), n=len(cache))
    elif kind == "undecided":
        ctx["alive"] = rng.random((t, m)) < 0.5
        call = dict(kernel="undecided", rows=rng.permutation(t)[:draw(st.integers(0, t))].astype(np.int64),
                    choice=np.full(t, -7, np.int64))
    elif kind == "centre":
        ctx["alive"] = rng.random((t, m)) < 0.6
        k = draw(st.integers(0, 4)) if t else 0
        call = dict(kernel="centre", rows=rng.integers(0, max(t, 1), size=k).astype(np.int64),
                    unit=rng.choice(VALUES[:7], size=(m, draw(st.integers(1, 9)))), picks=np.full(k, -7, np.int64))
    else:
        call = dict(kernel="union_table", coords=coords, ints=ints, lo=target.lo, hi=target.hi,
                    sat=np.full(sat.size, -7, np.int64))
        return dict(call=call), sizes
    return dict(ctx=ctx, call=call), sizes


def run_pairs(args):
    from agrefine.search import _pairs

    call = dict(args["call"])
    kernel = getattr(_pairs, call.pop("kernel"))
    if "ctx" not in args:  # union_table
        kernel(**call)
        return ([np.asarray(args["call"]["sat"]).tobytes()], None), None
    ctx = _pairs.Context(**args["ctx"])
    out = kernel(ctx, **call)
    state = [np.asarray(args["ctx"][k]).tobytes() for k in ("alive", "known_valid", "evaluated")]
    if "cache" in args["call"]:
        state += [np.asarray(v).tobytes() for v in args["call"]["cache"].values()]
    state += [np.asarray(args["call"][k]).tobytes() for k in ("rows", "choice", "picks") if k in args["call"]]
    return (state, out), ctx


def pairs_changes(base, size):
    call = base["call"]
    t, m, d, nfull, rows = size["t"], size["m"], size["d"], size["nfull"], size["rows"]
    if "ctx" not in base:
        return union_changes(call, d)
    ctx = base["ctx"]
    out = []
    bounds = dict(order=(t, True), kinds=(4 * d, False), modelled=(nfull, False), ints=(0, True),
                  ids=(10**6, True), sorted_ids=(10**6, True))  # ids: sorted_ids must be ids[order]
    for name, value in ctx.items():
        if name == "prune" or value is None:
            continue
        bound, any_change = bounds.get(name, (None, False))
        changes = variants("ctx." + name, value, writable=name in ("alive", "known_valid", "evaluated"),
                           free_axes=(2,) if name == "su2" else (), index_bound=bound, any_change=any_change)
        if name == "modelled" and call["kernel"] != "evaluate":  # columns of evaluate's boxes: only it reads them
            changes = [(c[0], c[1], c[2], c[3] or (c[1].startswith("index") and bool(c[2].min() >= 0)))
                       for c in changes]
        out += changes
        out.append(("ctx." + name, "missing", None, False))
    if ctx["coords"] is not None:  # the ints' sizes that wrap around 2^64: top 3, stride 2^62 and the like
        for top, stride in ((3, 2**62), (4, 3689348814741910324), (2**62, 4), (1, -2**63)):
            bad = ctx["ints"].copy()
            bad[d + 1], bad[2 * d + 1] = top, stride
            out.append(("ctx.ints", "top, stride overflow", bad, False))
        out.append(("ctx.coords", "None (one of three)", None, False))
    out.append(("ctx.alive", "unknown keyword", None, False))
    if call["kernel"] == "undecided":
        out += variants("call.rows", call["rows"], writable=True, free_axes=(0,), index_bound=t)  # any rows
        out += variants("call.choice", call["choice"], writable=True)
        return out + [("call.rows", "missing", None, False), ("call.choice", "unknown keyword", None, False)]
    if call["kernel"] == "centre":
        out += variants("call.rows", call["rows"], index_bound=t)
        out += variants("call.unit", call["unit"], free_axes=(1,))
        out += variants("call.picks", call["picks"], writable=True)
        out.append(("call.unit", "no components", np.zeros((m, 0)), False))
        return out + [("call.unit", "missing", None, False), ("call.picks", "unknown keyword", None, False)]
    cache = call["cache"]
    for name, value in cache.items():
        out += [("call.cache", f"{name}: {label}", dict(cache, **{name: v}), same)
                for _, label, v, same in variants("", value, writable=True)
                if label not in ("list", "int", "bytes", "None") or name == "sym"]
    out += [("call.cache", "missing zkeys", {k: v for k, v in cache.items() if k != "zkeys"}, False),
            ("call.cache", "a tuple", tuple(cache.values()), False), ("call.cache", "None", None, False)]
    if call["kernel"] == "evaluate":
        n = call["rows"].size
        for name in ("rows", "inp", "lo", "hi"):
            out += variants("call." + name, call[name], index_bound={"rows": t, "inp": m}.get(name))
        out += [("call.start", f"start {v!r}", v, False)
                for v in (-1, -2**63, 2**63 - 1, 2**62, 2**63, 2**64, rows - n + 1, 3.0, "3", None)]
    else:
        out += [("call.n", f"n {v!r}", v, False) for v in (-1, -2**63, 2**63 - 1, rows + 1, 2**63, 2.0, None)]
        if call["n"]:
            inp = cache["inp"].copy()
            inp[0] = m
            out.append(("call.cache", "inp out of range", dict(cache, inp=inp), False))
    return out


def union_changes(call, d):
    """Every change of one argument of ``union_table`` (the grid as a Context's, the boxes, the table)."""
    out = variants("call.coords", call["coords"], index_bound=None)
    out += variants("call.ints", call["ints"], index_bound=0, any_change=True)
    for top, stride in ((3, 2**62), (4, 3689348814741910324), (2**62, 4), (1, -2**63)):
        bad = call["ints"].copy()
        bad[d + 1], bad[2 * d + 1] = top, stride
        out.append(("call.ints", "top, stride overflow", bad, False))
    for name in ("lo", "hi"):
        out += variants("call." + name, call[name])
        beyond = call[name].copy()
        beyond[0, 0] = call["coords"][0] - 1.0 if name == "lo" else call["coords"][-1] + 1.0
        out.append(("call." + name, "beyond the grid", beyond, False))
        nan = call[name].copy()
        nan[0, 0] = np.nan
        out.append(("call." + name, "NaN face", nan, False))
    out += variants("call.sat", call["sat"], writable=True)
    return out + [("call.sat", "missing", None, False), ("call.lo", "unknown keyword", None, False)]


@given(st.data())
def fuzz_pairs(data):
    base, size = pairs_setting(data.draw)
    check(run_pairs, base, pairs_changes(base, size))


# ---- agrefine_sim._rk4 ----

def rk4_setting(draw):
    """A valid call of ``flow`` (a building model) or ``flow_dims`` (a restricted one)."""
    from agrefine_sim.building import _csr

    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    rows, steps, pad = draw(st.integers(0, 6)), draw(st.integers(0, 3)), draw(st.booleans())
    h = float(rng.choice([1.0, 30.0, np.nan]))
    if draw(st.booleans()):
        n = draw(st.integers(1, 5))
        a = np.where(rng.random((n, n)) < 0.5, rng.random((n, n)) * 1e-3, 0.0) - np.eye(n) * 2e-3
        mix = np.where(rng.random((n, n)) < 0.4, rng.random((n, n)), 0.0)
        lp, li, ld = _csr(a, pad=pad)
        mp, mi, md = _csr(mix)
        model = dict(l_indptr=lp, l_indices=li, l_data=ld, m_indptr=mp, m_indices=mi, m_data=md, inputs=n, b=2e-4,
                     c=1e-13)
        x = 20 + 5 * rng.random((rows, n))
        x[rng.random((rows, n)) < 0.05] = np.nan
        call = dict(kernel="flow", x=x, u=-rng.random((rows, n)), w_term=1e-4 * rng.random((rows, n)),
                    tu=18 + rng.random((rows, 1)), tb=1e10 * rng.random((rows, 1)), h=h, steps=steps,
                    out=np.empty((rows, n)), lo=np.empty((rows, n)), hi=np.empty((rows, n)))
        return dict(model=model, call=call), dict(n=n, cols=n + 1, p=n)
    d, o = draw(st.integers(0, 3)), draw(st.integers(0, 3))
    perm = rng.permutation(d + o).astype(np.int64)
    lp, li, ld = _csr(np.where(rng.random((d, d + o)) < 0.6, rng.random((d, d + o)) * 1e-3, 0.0), pad=pad)
    model = dict(pos=perm[:d].copy(), pos_others=perm[d:].copy(), l_indptr=lp, l_indices=li, l_data=ld, c=1e-13)
    call = dict(kernel="flow_dims", x=20 + 5 * rng.random((rows, d)), others=20 + rng.random((rows, 2 * steps + 1, o)),
                cst=1e-4 * rng.random((rows, d)), vent=-1e-4 * rng.random((rows, d)), tu=18 + rng.random((rows, 1)),
                h=h, steps=steps, out=np.empty((rows, d)), lo=np.empty((rows, d)), hi=np.empty((rows, d)))
    return dict(model=model, call=call), dict(n=d, cols=d + o + 1, p=None)


def run_rk4(args):
    from agrefine_sim import _rk4

    call = dict(args["call"])
    kernel = call.pop("kernel")
    model = (_rk4.Model if kernel == "flow" else _rk4.Restricted)(**args["model"])
    extent = getattr(_rk4, kernel)(model, **call)
    return ([np.asarray(call[k]).tobytes() for k in ("out", "lo", "hi")] + [np.array(extent).tobytes()], None), model


def rk4_changes(base, size):
    model, call = base["model"], base["call"]
    cols, p = size["cols"], size["p"]
    out = []
    for name, value in model.items():
        if isinstance(value, np.ndarray):
            bound = {"l_indices": cols, "m_indices": p, "pos": cols - 1, "pos_others": cols - 1}.get(name, 0)
            out += variants("model." + name, value, index_bound=bound if "data" not in name else None,
                            any_change=name.startswith("pos"))
        else:
            out += [("model." + name, f"{name} {v!r}", v, False) for v in ("x", None, [1.0])]
        out.append(("model." + name, "missing", None, False))
    if p is not None:
        out += [("model.inputs", f"inputs {v}", v, False) for v in (-1, p - 1, p + 1, 2**63, -2**63)]
    out.append(("model.c", "unknown keyword", None, False))
    for name, value in call.items():
        if isinstance(value, np.ndarray):  # tu, tb (rows, 1): also (rows,)
            out += variants("call." + name, value, writable=name in ("out", "lo", "hi"), contiguous_only=True,
                            skip=("ndim - 1",) if name in ("tu", "tb") else ())
    out += [("call.tu", "(rows,)", call["tu"].reshape(-1), True),
            ("call.tu", "(rows, 2)", np.repeat(call["tu"], 2, 1), False)]
    if "tb" in call:
        out.append(("call.tb", "(rows,)", call["tb"].reshape(-1), True))
    out += [("call.steps", f"steps {v!r}", v, False) for v in (-1, -2**63, 2**63, "1", 1.5, None)]
    out += [("call.h", f"h {v!r}", v, False) for v in ("1", None)]
    if call["kernel"] == "flow_dims":  # others for other steps (2 steps + 1 nodes, times |others|, overflowing)
        out += [("call.steps", f"steps {v} beyond others", v, False) for v in (2**60, 2**61, 2**62, 2**63 - 1)]
        out.append(("call.steps", "steps + 1 beyond others", call["steps"] + 1, False))
    out.append(("call.x", "unknown keyword", None, False))
    return out


@given(st.data())
def fuzz_rk4(data):
    base, size = rk4_setting(data.draw)
    check(run_rk4, base, rk4_changes(base, size))


def run_child(which: str, examples: int) -> dict:
    """This script for the kernel ``which`` in a child process under the debug allocator
    (``PYTHONMALLOC=debug``, ``-X dev``): ``{change: {outcome: count}}``; AssertionError with the
    child's stderr if it failed, crashed or the allocator found a memory error."""
    env = dict(os.environ, PYTHONMALLOC="debug", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-X", "dev", str(Path(__file__).resolve()), which, str(examples)], env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, f"exit {out.returncode}:\n{out.stderr[-6000:]}"
    return json.loads(out.stdout.splitlines()[-1])


def main(argv):
    which, examples = argv[0], int(argv[1]) if len(argv) > 1 else 30
    assert sys.flags.dev_mode and os.environ.get("PYTHONMALLOC") == "debug", "run under -X dev, PYTHONMALLOC=debug"
    test = {"pairs": fuzz_pairs, "rk4": fuzz_rk4}[which]
    settings(FUZZ, max_examples=examples)(test)()
    print(json.dumps({label: dict(outcomes) for label, outcomes in sorted(SEEN.items())}))


if __name__ == "__main__":
    main(sys.argv[1:])
