"""The building model's compiled RK4 (``agrefine_sim/_rk4.c``: ``System.flow``, and ``Restriction.flow`` of
the restricted model for the tube operator) against its numpy fallback.

The same reach boxes (bitwise for the sparse model, whose numpy sums are sequential too; within 1e-12
for the dense one, where numpy leaves ``x @ L.T`` and ``u @ mix.T`` to BLAS), the same domain
verdicts, the same decisions of every refinement (status, refinement sequence, valid symbols, every
symbol and its chosen input), and sound against sampled trajectories.
"""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from agrefine.obligations import make_reach
from agrefine.reach import make_method
from agrefine.problem import load_problem, problem_from_dict
from agrefine.solve import solve_problem
from agrefine.systems import FlowResult, flow, rk4
from agrefine_sim.generate import building_problem

TESTS = Path(__file__).resolve().parents[1]
CONFIG = TESTS.parent / "config"
_spec = importlib.util.spec_from_file_location("sampled_reach", TESTS / "agrefine" / "sampled_reach.py")
sampled_reach = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sampled_reach)
_spec = importlib.util.spec_from_file_location("kernel_fuzz", TESTS / "agrefine" / "kernel_fuzz.py")
kernel_fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(kernel_fuzz)

#: config files, or (rooms, mixing) of a generated building: dense with mixed ventilation (8 rooms),
#: sparse with and without (n > 32).
SOURCES = ["building8.yaml", (40, "periodic"), (256, "none")]


def problem(source, monkeypatch, kernel: bool, operator: str = "exact"):
    """The problem ``source`` with the compiled kernel or (``AGREFINE_NO_KERNEL=1``) numpy only."""
    if kernel:
        monkeypatch.delenv("AGREFINE_NO_KERNEL", raising=False)
    else:
        monkeypatch.setenv("AGREFINE_NO_KERNEL", "1")
    if isinstance(source, str):
        prob = load_problem(CONFIG / source)
    else:
        prob = problem_from_dict(building_problem(source[0], mixing=source[1], operator=operator))
    assert (prob.system.flow is not None) == kernel
    assert (prob.system.restricted(prob.subsystems[0].modelled).flow is not None) == kernel
    return prob


def both(source, monkeypatch, operator="exact"):
    return problem(source, monkeypatch, True, operator), problem(source, monkeypatch, False, operator)


def test_the_editable_install_built_the_kernel():
    # gcc and the Python headers are on every machine this project sets up on: a build that failed
    # silently (the extension is optional) would leave only the numpy path.
    from agrefine_sim import _rk4

    assert callable(_rk4.flow)


@pytest.mark.parametrize("source", SOURCES, ids=str)
def test_reach_boxes_and_domain_verdicts_match_the_numpy_path(source, monkeypatch):
    fast, slow = both(source, monkeypatch)
    rng = np.random.default_rng(7)
    n = fast.system.n
    lo, hi, u_lo, u_hi = sampled_reach.random_boxes(rng, fast.x_lo, fast.x_hi, fast.u_lo, fast.u_hi, 60,
                                                    np.full(n, 1.0))
    lo[:10] -= 12.5  # below valid_above (16 °C): these leave the domain
    got, want = make_method(fast), make_method(slow)
    (g_lo, g_hi), (w_lo, w_hi) = got(lo, hi, u_lo, u_hi), want(lo, hi, u_lo, u_hi)
    assert 0 < want.out_of_domain < 60 and got.out_of_domain == want.out_of_domain
    assert np.array_equal(np.isinf(g_lo), np.isinf(w_lo)) and np.array_equal(np.isinf(g_hi), np.isinf(w_hi))
    if n > 32:
        assert np.array_equal(g_lo, w_lo) and np.array_equal(g_hi, w_hi)
    else:
        finite = np.isfinite(w_lo)
        assert np.max(np.abs(g_lo[finite] - w_lo[finite])) <= 1e-12
        assert np.max(np.abs(g_hi[finite] - w_hi[finite])) <= 1e-12


@pytest.mark.parametrize("source", SOURCES[:2], ids=str)
def test_flow_end_state_and_stage_min_max_match_rk4(source, monkeypatch):
    fast, slow = both(source, monkeypatch)
    rng = np.random.default_rng(8)
    rows, n = 9, fast.system.n
    x = fast.x_lo + (fast.x_hi - fast.x_lo) * rng.random((rows, n))
    u = fast.u_lo + (fast.u_hi - fast.u_lo) * rng.random((rows, n))
    w = fast.w_lo + (fast.w_hi - fast.w_lo) * rng.random((rows, 4))
    x[3, 2] = np.nan  # NaN propagates into the min and max, as in numpy
    x[5, 0] = 1e80  # overflows to inf, then NaN
    seen = {}
    g = slow.system.bind(u, w)
    with np.errstate(over="ignore", invalid="ignore"):
        want = rk4(lambda s, j: g(s), x, fast.tau, 10, lambda mn, mx: seen.update(lo=mn, hi=mx))
    got, lo, hi, *extent = fast.system.flow(x, u, w, fast.tau, 10)
    assert np.isnan(extent).all()  # (least of lo, greatest of hi): NaN rows make both NaN
    fine = [0, 1, 2, 4, 6, 7, 8]
    assert fast.system.flow(x[fine], u[fine], w[fine], fast.tau, 10)[3:] == (lo[fine].min(), hi[fine].max())
    for a, b in ((got, want), (lo, seen["lo"]), (hi, seen["hi"])):
        assert np.array_equal(np.isnan(a), np.isnan(b))
        ok = ~np.isnan(b)
        assert np.max(np.abs(a[ok] - b[ok])) <= (0 if n > 32 else 1e-12)
    assert np.isnan(lo[3, 2]) and np.isnan(hi[3]).all() == np.isnan(seen["hi"][3]).all()
    assert np.isnan(got[5]).any() and not np.isnan(got[[0, 1, 2, 4, 6, 7, 8]]).any()
    outside = []
    flow(fast.system, x, u, w, fast.tau, 10, lambda mn, mx: outside.append(~((mn >= 16) & (mx <= np.inf)).all(1)))
    assert np.flatnonzero(outside[0]).tolist() == [3, 5]  # NaN fails both comparisons


@pytest.mark.parametrize("source", SOURCES, ids=str)
def test_kernel_gives_every_row_what_it_gives_the_row_alone(source, monkeypatch):
    """``_rk4.flow`` integrates 4 rows at a time (vector lanes; a last group's spare lanes repeat a row):
    every row's end state and stage min/max are bitwise those of the row alone, wherever it stands.
    (The held terms are given: numpy's ``w @ w_map`` in ``held_w`` may round differently per batch size.)"""
    from agrefine_sim import _rk4

    fast = problem(source, monkeypatch, True)
    flow_fn = fast.system.flow
    closure = dict(zip(flow_fn.__code__.co_freevars, (c.cell_contents for c in flow_fn.__closure__)))
    rng = np.random.default_rng(9)
    rows, n = 11, fast.system.n
    x = fast.x_lo + (fast.x_hi - fast.x_lo) * rng.random((rows, n))
    u = fast.u_lo + (fast.u_hi - fast.u_lo) * rng.random((rows, n))
    x[6, 1] = np.nan
    w_term, tu, tb = (np.ascontiguousarray(a) for a in closure["held_w"](fast.w_lo + (fast.w_hi - fast.w_lo)
                                                                           * rng.random((rows, 4))))

    def run(r):
        out = np.empty((3, r.stop - r.start, n))
        extent = _rk4.flow(closure["compiled"], x[r], u[r], w_term[r], tu[r], tb[r], fast.tau / 10, 10, *out)
        return out, extent

    with np.errstate(invalid="ignore"):
        got, extent = run(slice(0, rows))
        assert np.isnan(extent).all()
        for r in range(rows):
            alone, one = run(slice(r, r + 1))
            assert got[:, r:r + 1].tobytes() == alone.tobytes()
            assert np.isnan(one).all() == (r == 6) and (r == 6 or one == (alone[1].min(), alone[2].max()))


def closure_of(fn) -> dict:
    """The variables a model function closes over, by name."""
    return dict(zip(fn.__code__.co_freevars, (c.cell_contents for c in fn.__closure__)))


def in_its_order(matrix, x):
    """``matrix`` ``(rows, cols)`` times every row of ``x`` ``(N, cols)`` as ``_rk4.c``'s ``product`` sums
    it: over each row's nonzeros in column order from ``+0.0`` (numpy elementwise, no BLAS; rows of fewer
    nonzeros padded with ``0.0 * 0.0``, which adds nothing to a sum that is never -0)."""
    rows, cols = np.nonzero(matrix)
    width = int(np.bincount(rows, minlength=matrix.shape[0]).max(initial=0))
    cell = np.full((matrix.shape[0], width), matrix.shape[1])
    value = np.zeros((matrix.shape[0], width))
    for i in range(matrix.shape[0]):
        mine = cols[rows == i]
        cell[i, :mine.size], value[i, :mine.size] = mine, matrix[i, mine]
    xz = np.concatenate([x, np.zeros((x.shape[0], 1))], axis=1)
    out = np.zeros((x.shape[0], matrix.shape[0]))
    for k in range(width):
        out += value[:, k] * xz[:, cell[:, k]]
    return out


def reference_flow(f, x, tau, steps):
    """:func:`rk4` of ``f(x, node)`` with its stage minima and maxima: a :class:`FlowResult`."""
    seen = {}
    with np.errstate(over="ignore", invalid="ignore"):
        end = rk4(f, x, tau, steps, lambda mn, mx: seen.update(lo=mn, hi=mx))
    return FlowResult(end, seen["lo"], seen["hi"], seen["lo"].min(), seen["hi"].max())


def same_bits(got, want):
    assert len(got) == len(want) == 5
    for a, b in zip(got, want):
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()


@pytest.mark.parametrize("source", SOURCES, ids=str)
def test_kernel_is_bitwise_the_numpy_formula_with_its_products_in_its_order(source, monkeypatch):
    """``_rk4.flow`` and ``_rk4.flow_dims`` against :func:`agrefine.systems.rk4` of the model's one numpy
    formula (``building._slope``) with the products the kernel sums (``L x``, ``M u``, the restriction's
    ``L xd``) summed in its order (:func:`in_its_order`): the end states, the stage minima and maxima and
    the extent bit for bit, NaN and overflowing rows included, for the full model and the restrictions of
    three subsystems (whose other states follow a tube given at every half-step node)."""
    from agrefine_sim.building import _slope

    fast = problem(source, monkeypatch, True)
    system, rng = fast.system, np.random.default_rng(12)
    n, rows, steps = system.n, 9, 10
    x = fast.x_lo + (fast.x_hi - fast.x_lo) * rng.random((rows, n))
    u = fast.u_lo + (fast.u_hi - fast.u_lo) * rng.random((rows, n))
    w = fast.w_lo + (fast.w_hi - fast.w_lo) * rng.random((rows, 4))
    x[3, 2], x[5, 0] = np.nan, 1e80  # NaN, and a state that overflows to inf, then NaN
    model = closure_of(system.restrict)  # the coefficients: a, degree, leak, mix, b, c
    model["a"], model["mix"] = (m.toarray() if hasattr(m, "toarray") else m for m in (model["a"], model["mix"]))
    assert np.array_equal(model["degree"], model["a"].sum(axis=1))  # the dense rows' sums, bit for bit
    linear = model["a"] - np.diag(model["degree"] + model["leak"])
    w_term, tu, tb = closure_of(system.flow)["held_w"](w)
    held = (w_term, in_its_order(model["mix"], u), model["b"], tu, tb)
    want = reference_flow(lambda s, j: _slope(in_its_order(linear, s), s, held, model["c"]), x, fast.tau, steps)
    got = system.flow(x, u, w, fast.tau, steps)
    same_bits(got, want)
    assert np.isnan(got.least) and np.isnan(got.lo[3, 2]) and not np.isnan(got.end[[0, 1, 2, 4, 6, 7, 8]]).any()
    fine = [0, 1, 2, 4, 6, 7, 8]
    same_bits(system.flow(x[fine], u[fine], w[fine], fast.tau, steps), reference_flow(
        lambda s, j: _slope(in_its_order(linear, s), s, tuple(h[fine] if np.ndim(h) else h for h in held),
                            model["c"]), x[fine], fast.tau, steps))
    for sub in fast.subsystems[:3]:
        restriction = system.restricted(sub.modelled)
        inner = closure_of(restriction.bind)  # held_d, linear_d (|deps|, |dims|), pos
        others = np.setdiff1d(restriction.deps, sub.modelled)
        xd0 = x[:, restriction.deps]
        nodes = xd0[:, None, np.searchsorted(restriction.deps, others)] + rng.random((rows, 2 * steps + 1, others.size))
        terms = inner["held_d"](u, w)
        buf = np.empty((rows, restriction.deps.size))

        def f(s, j):
            buf[:, inner["pos"]], buf[:, np.searchsorted(restriction.deps, others)] = s, nodes[:, j]
            return _slope(in_its_order(inner["linear_d"].T, buf), s, terms, model["c"])

        same_bits(restriction.flow(x[:, sub.modelled], nodes, u, w, fast.tau, steps),
                  reference_flow(f, x[:, sub.modelled], fast.tau, steps))


def test_flow_checks_its_arguments(monkeypatch):
    fast = problem("building8.yaml", monkeypatch, True)
    x, u, w = np.full((2, 8), 20.0), np.zeros((2, 8)), np.tile(fast.w_lo, (2, 1))
    with pytest.raises(ValueError, match="building flow: x"):
        fast.system.flow(x[:, :7], u, w, fast.tau, 10)
    with pytest.raises(ValueError, match="building flow: x"):
        fast.system.flow(x, u, w[:1], fast.tau, 10)
    from agrefine_sim import _rk4

    one_room = dict(l_indptr=np.array([0, 1]), l_indices=np.array([0]), l_data=np.array([1.0]),
                    m_indptr=np.array([0, 1]), m_indices=np.array([0]), m_data=np.array([1.0]), inputs=1, b=1.0,
                    c=1.0)
    args = [_rk4.Model(**one_room), x, u, np.zeros((2, 8)), np.zeros(2), np.zeros(2), 1.0, 1,
            *np.empty((3, 2, 8))]
    with pytest.raises(ValueError, match=r"x: shape \(2, 8\), expected \(2, 1\)"):  # a 1-room model, 8-wide rows
        _rk4.flow(*args)
    with pytest.raises(ValueError, match="l_indices: column index out of range"):
        _rk4.Model(**dict(one_room, l_indices=np.array([5])))
    restriction = fast.system.restricted([0])  # room 1 and its neighbours 2, 3
    assert restriction.deps.tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="building flow_d: x"):
        restriction.flow(x[:, :1], np.zeros((2, 20, 2)), u, w, fast.tau, 10)  # 21 nodes for 10 steps
    x1 = x[:, :1].copy()
    dims = dict(pos=np.array([0]), pos_others=np.array([1, 2]), l_indptr=np.array([0, 1]), l_indices=np.array([0]),
                l_data=np.array([1.0]), c=1.0)
    _rk4.flow_dims(_rk4.Restricted(**dims), x1, np.zeros((2, 21, 2)), np.zeros((2, 1)), np.zeros((2, 1)),
                   np.zeros(2), 1.0, 10, *np.empty((3, 2, 1)))
    with pytest.raises(ValueError, match="not a permutation of the deps"):
        _rk4.Restricted(**dict(dims, pos_others=np.array([1, 1])))


def test_flow_refuses_what_it_would_misread(monkeypatch):
    """The attacks of issue 18 item 4: int64, float32 and transposed arrays of the right byte length, and
    ``others`` whose size ``rows (2 steps + 1) |others|`` wraps around 2^64 (steps 2^60)."""
    from agrefine_sim import _rk4

    fast = problem("building8.yaml", monkeypatch, True)
    flow_fn = fast.system.flow
    closure = dict(zip(flow_fn.__code__.co_freevars, (c.cell_contents for c in flow_fn.__closure__)))
    x, u, w_term, tu, tb = np.full((8, 8), 20.0), np.zeros((8, 8)), np.zeros((8, 8)), np.zeros(8), np.zeros(8)
    out = np.empty((3, 8, 8))
    _rk4.flow(closure["compiled"], x, u, w_term, tu, tb, 1.0, 1, *out)
    for bad, match in [(dict(x=x.astype(np.int64)), "x: expected a 2-d float64 array"),
                       (dict(w_term=np.zeros((8, 16), np.float32)), "w_term: expected a 2-d float64 array"),
                       (dict(u=np.zeros((8, 8)).T), "u: not C-contiguous"),
                       (dict(x=np.full((4, 16), 20.0)), r"x: shape \(4, 16\), expected \(4, 8\)")]:
        args = dict(x=x, u=u, w_term=w_term, tu=tu, tb=tb) | bad
        with pytest.raises((TypeError, ValueError), match=match):
            _rk4.flow(closure["compiled"], **args, h=1.0, steps=1, out=out[0], lo=out[1], hi=out[2])
    dims_fn = fast.system.restricted([0]).flow
    model = dict(zip(dims_fn.__code__.co_freevars, (c.cell_contents for c in dims_fn.__closure__)))["compiled_d"]
    x1, out1 = np.full((1, 1), 20.0), np.empty((3, 1, 1))
    for steps, match in [(2**60, r"others: shape \(1, 1, 2\), expected \(1, 2305843009213693953, 2\)"),
                         (2**62, "overflow"), (-1, "negative")]:
        with pytest.raises(ValueError, match=match):
            _rk4.flow_dims(model, x1, np.zeros((1, 1, 2)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), 1.0, steps,
                           *out1)
    with pytest.raises(ValueError, match=r"others: shape \(1, 2, 21\), expected \(1, 21, 2\)"):  # transposed
        _rk4.flow_dims(model, x1, np.zeros((1, 2, 21)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), 1.0, 10, *out1)


def test_the_compiled_rk4_refuses_hostile_arguments():
    """Every argument of ``_rk4.Model``, ``Restricted``, ``flow`` and ``flow_dims`` of 60 drawn models changed
    in every way :mod:`kernel_fuzz` knows, under the debug allocator: refused, or (the same values in a layout
    the kernel reads) the same result."""
    seen = kernel_fuzz.run_child("rk4", 60)
    refused = {label for label, outcome in seen.items() if outcome.get("refused")}
    same = {label for label, outcome in seen.items() if outcome.get("same")}
    assert {"steps 1152921504606846976 beyond others", "steps 4611686018427387904 beyond others",
            "steps 9223372036854775808", "steps -1", "dtype int64", "dtype float32", "transposed", "Fortran order",
            "strided", "index -1", "index 9223372036854775807", "index any", "read-only", "(rows, 2)", "missing",
            "unknown keyword", "inputs -1"} <= refused
    assert {"memoryview", "read-only", "(rows,)", "Fortran order", "strided", "int64 as 'q'"} <= same
    assert sum(sum(outcome.values()) for outcome in seen.values()) > 10_000


def decisions(out) -> list:
    """Per subsystem: status, refinement sequence, valid symbols per step, every step's symbols,
    chosen inputs and input values, evaluations."""
    return [[r.status, list(r.refinement_sequence), sorted(r.valid_symbols.items()), r.evaluations,
             [(s.lo.tolist(), s.hi.tolist(), s.choice.tolist(), np.asarray(s.inputs).tolist()) for s in r.steps]]
            for r in out["results"]]


@pytest.mark.parametrize("source, names", [
    ("building8.yaml", None), ("building8_paper.yaml", None), ("building8_centralized.yaml", None),
    ((16, "none"), None), ((256, "none"), ["B1S1", "B1S5", "B16S3", "B32S5"])], ids=str)
def test_refinement_decisions_are_the_numpy_paths(source, names, monkeypatch):
    fast, slow = both(source, monkeypatch)
    got, want = solve_problem(fast, names), solve_problem(slow, names)
    assert decisions(got) == decisions(want)
    assert got["guaranteed_region"] == want["guaranteed_region"]


@pytest.mark.parametrize("source, count", [("building8.yaml", 200), ((40, "periodic"), 40)], ids=str)
def test_kernel_reach_boxes_contain_sampled_trajectories(source, count, monkeypatch):
    fast, slow = both(source, monkeypatch)
    rng = np.random.default_rng(9)
    boxes = sampled_reach.random_boxes(rng, fast.x_lo, fast.x_hi, fast.u_lo, fast.u_hi, count,
                                       np.full(fast.system.n, 1.0))
    escapes, sampled = sampled_reach.sampled_escapes(rng, slow.system, fast.tau, boxes, make_method(fast)(*boxes),
                                                     fast.w_lo, fast.w_hi)
    assert sampled == 50 * count and escapes == 0


@pytest.mark.parametrize("source", SOURCES[:2], ids=str)
def test_tube_operator_boxes_match_the_numpy_path(source, monkeypatch):
    fast, slow = both(source, monkeypatch)
    rng = np.random.default_rng(10)
    for sub in fast.subsystems[:3]:
        got, want = make_reach(fast, sub, operator="tube"), make_reach(slow, sub, operator="tube")
        for cell in fast.plan[:2]:
            d = sub.modelled
            width = (cell.hi[d] - cell.lo[d]) * rng.random((30, d.size))
            sym_lo = cell.lo[d] + (cell.hi[d] - cell.lo[d] - width) * rng.random((30, d.size))
            inputs = fast.u_lo[sub.inputs] + (fast.u_hi - fast.u_lo)[sub.inputs] * rng.random((30, sub.inputs.size))
            (g_lo, g_hi), (w_lo, w_hi) = (op(cell, sym_lo, sym_lo + width, inputs) for op in (got, want))
            assert np.isfinite(g_lo).all() and np.isfinite(w_lo).all()
            assert np.max(np.abs(g_lo - w_lo)) <= 1e-12 and np.max(np.abs(g_hi - w_hi)) <= 1e-12
        assert got.evaluations == want.evaluations == 60 + 2  # and one tube per cell


@pytest.mark.parametrize("source", [(16, "none"), (40, "periodic")], ids=str)
def test_tube_operator_decisions_are_the_numpy_paths(source, monkeypatch):
    fast, slow = both(source, monkeypatch, operator="tube")
    assert fast.reach.operator == "tube"
    assert decisions(solve_problem(fast)) == decisions(solve_problem(slow))


@pytest.mark.parametrize("source", SOURCES, ids=str)
def test_the_reach_tube_is_the_numpy_paths_node_by_node(source, monkeypatch):
    """``MonotoneReach.tube`` steps the compiled flow one RK4 step at a time: every node of both corner
    trajectories is numpy's (bitwise for the sparse model, within 1e-12 for the dense one), and a cell
    whose trajectories leave the checked domain is flagged on both paths."""
    fast, slow = both(source, monkeypatch)
    got, want = make_method(fast), make_method(slow)
    assert fast.system.flow is not None and slow.system.flow is None
    cells = list(fast.plan[:2]) + [type(fast.plan[0])(fast.plan[0].lo - 12.5, fast.plan[0].hi - 12.5)]
    for cell, leaves in zip(cells, (False, False, True)):
        (g_lo, g_hi, g_out), (w_lo, w_hi, w_out) = (m.tube(cell.lo, cell.hi, fast.u_lo, fast.u_hi) for m in (got, want))
        assert g_out == w_out == leaves
        assert g_lo.shape == w_lo.shape == (2 * fast.reach.rk4_steps + 1, fast.system.n)
        tol = 0 if fast.system.n > 32 else 1e-12
        assert np.max(np.abs(g_lo - w_lo)) <= tol and np.max(np.abs(g_hi - w_hi)) <= tol
        assert np.array_equal(g_lo[0], w_lo[0]) and (g_lo <= g_hi).all()
    assert got.evaluations == want.evaluations == 3
