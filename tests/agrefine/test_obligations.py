from types import SimpleNamespace

import numpy as np
import pytest

from agrefine.boxes import Box
from agrefine.obligations import AG1Starts, ag1_sets, reach_ag2
from agrefine.obligations import make_reach
from agrefine.systems import simulate_piecewise


def test_ag1_covers_unobserved_states_and_foreign_inputs_over_their_range(building8):
    """RS^AG1 of S4 (models T2, T4; controls u2) must hold trajectories in which the unobserved
    rooms start anywhere in σ^k and the foreign inputs take any value of U."""
    prob, sub = building8, building8.subsystem("S4")
    k = 2
    cell = prob.plan[k]
    sym = cell.project(sub.modelled)
    u2 = np.array([[-0.5]])
    lo, hi = make_reach(prob, sub, "exact")(cell, sym.lo[None], sym.hi[None], u2)
    rng = np.random.default_rng(5)
    m = 3000
    x = cell.lo + rng.random((m, 8)) * (cell.hi - cell.lo)
    u = prob.u_lo + rng.random((m, 8)) * (prob.u_hi - prob.u_lo)
    u[:, sub.inputs] = u2
    w = prob.w_lo + rng.random((1, m, 4)) * (prob.w_hi - prob.w_lo)
    xt = simulate_piecewise(prob.system, x, u, w, prob.tau, 20)
    assert np.all((xt >= lo) & (xt <= hi))


def test_freezing_unobserved_states_would_be_unsound(building8):
    """Holding the unobserved rooms at their initial values instead of integrating them gives a
    lower bound above a real trajectory (the full system's lower corner trajectory, whose
    neighbours cool under the foreign inputs): freezing would be unsound."""
    prob, sub = building8, building8.subsystem("S4")
    cell = prob.plan[3]
    sym = cell.project(sub.modelled)
    u2 = np.array([[-1.0]])
    lo, _ = make_reach(prob, sub, "exact")(cell, sym.lo[None], sym.hi[None], u2)
    real = lo + prob.reach.margin  # the lower corner trajectory itself: a real trajectory
    frozen = np.array(cell.lo)[None]
    u = prob.u_lo[None].copy()
    u[:, sub.inputs] = u2
    unobserved = sub.unobserved
    steps = 400
    for _ in range(steps):  # explicit Euler: its error is far below the 0.03 °C gap
        d = prob.system.rhs(frozen, u, prob.w_lo[None])
        d[:, unobserved] = 0
        frozen = frozen + (prob.tau / steps) * d
    assert np.any(frozen[0, sub.modelled] > real[0, sub.modelled] + 1e-2)


def test_ag2_clips_observed_states_and_detects_emptiness(building8):
    prob, sub = building8, building8.subsystem("S5")  # models T5, T6; observes T6
    nxt = prob.plan[2]  # T6 in [26, 28]
    lo = np.tile(prob.x_lo, (3, 1))
    hi = np.tile(prob.x_hi, (3, 1))
    lo[0, 5], hi[0, 5] = 27.0, 29.0  # overlaps: clipped to [27, 28]
    lo[1, 5], hi[1, 5] = 28.5, 29.0  # disjoint: empty
    lo[2, 5], hi[2, 5] = 26.5, 27.5  # inside: unchanged
    l2, h2, empty = reach_ag2(sub, nxt, lo, hi)
    col = int(np.flatnonzero(sub.modelled == 5)[0])
    assert empty.tolist() == [False, True, False]
    assert (l2[0, col], h2[0, col]) == (27.0, 28.0) and (l2[2, col], h2[2, col]) == (26.5, 27.5)
    # Controlled states are never clipped.
    assert np.array_equal(l2[:, 1 - col], lo[:, 4])


def reference_ag1_sets(sub, cell, sym_lo, sym_hi, inputs, u_lo, u_hi):
    """``ag1_sets`` before the stacked starts: ``boxes.embed`` of the symbols into ``σ^k``,
    then ``U`` with ``u_J`` fixed."""
    sym_lo, sym_hi = np.atleast_2d(sym_lo), np.atleast_2d(sym_hi)
    dims, n = np.asarray(sub.modelled, dtype=int), sym_lo.shape[0]
    x_lo, x_hi = np.empty((n, cell.lo.size)), np.empty((n, cell.hi.size))
    x_lo[:], x_hi[:] = cell.lo, cell.hi
    x_lo[:, dims] = np.maximum(cell.lo[dims], sym_lo)
    x_hi[:, dims] = np.minimum(cell.hi[dims], sym_hi)
    ulo, uhi = np.empty((n, len(u_lo))), np.empty((n, len(u_hi)))
    ulo[:], uhi[:] = u_lo, u_hi
    ulo[:, sub.inputs] = inputs
    uhi[:, sub.inputs] = inputs
    return x_lo, x_hi, ulo, uhi


def test_ag1_sets_restrict_the_modelled_states_to_the_symbol_and_fix_the_inputs():
    sub = SimpleNamespace(n=3, modelled=np.array([2, 0]), inputs=np.array([1]))
    x_lo, x_hi, u_lo, u_hi = ag1_sets(sub, Box([0, 0, 0], [4, 4, 4]), [[1, 3]], [[2, 5]], [[0.5]], [-1, -1], [0, 0])
    assert x_lo.tolist() == [[3, 0, 1]] and x_hi.tolist() == [[4, 4, 2]]  # σ^k ∩ π^{-1}(s): 5 clipped to 4
    assert u_lo.tolist() == [[-1, 0.5]] and u_hi.tolist() == [[0, 0.5]]


@pytest.mark.parametrize("modelled, inputs", [([0, 2], [0, 2]), ([2, 0], [3, 1]), ([1], [4]), ([0, 1, 3], [0, 1]),
                                              ([0, 1, 2, 3, 4], [0, 1, 2, 3, 4])])
def test_ag1_starts_are_the_reference_sets_bitwise(modelled, inputs):
    """Slices (evenly spaced indices) or fancy indexing, the rows kept per cell and batch size: the
    values of main's ``ag1_sets``, symbols beyond the cell (clipped) and NaN included."""
    rng = np.random.default_rng(3)
    sub = SimpleNamespace(n=5, modelled=np.array(modelled), inputs=np.array(inputs))
    u_lo, u_hi = -rng.random(5), rng.random(5)
    starts = AG1Starts(sub, u_lo, u_hi)
    cells = [Box(c, c + rng.random(5)) for c in rng.random((3, 5))]
    for nbox in (1, 2, 1, 5, 2, 70, 5):  # repeated sizes: the kept rows are copied, not shared
        cell = cells[nbox % 3]
        sym_lo = cell.lo[sub.modelled] + rng.normal(0, 0.3, (nbox, len(modelled)))
        sym_hi = sym_lo + rng.random((nbox, len(modelled)))
        sym_lo[0, 0] = np.nan
        inp = rng.random((nbox, len(inputs)))
        want = reference_ag1_sets(sub, cell, sym_lo, sym_hi, inp, u_lo, u_hi)
        x, u = starts(cell, sym_lo, sym_hi, inp)
        got = x[:nbox], x[nbox:], u[:nbox], u[nbox:]
        assert all(a.tobytes() == b.tobytes() for a, b in zip(got, want))
        assert all(a.tobytes() == b.tobytes() for a, b in zip(ag1_sets(sub, cell, sym_lo, sym_hi, inp, u_lo, u_hi),
                                                              want))
        x[:] = u[:] = 0.0  # the caller's to write
