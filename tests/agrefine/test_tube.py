"""The tube-reduced RS^AG1: sound, never tighter than the exact operator, same decisions on building8."""
import copy
from pathlib import Path

import numpy as np
import yaml

from agrefine.obligations import make_reach
from agrefine.problem import problem_from_dict
from agrefine.refinement import refine
from agrefine.systems import simulate_piecewise

ROOT = Path(__file__).resolve().parents[2]


def with_operator(config, op):
    raw = copy.deepcopy(yaml.safe_load((ROOT / "config" / config).read_text()))
    raw["reach"]["operator"] = op
    return problem_from_dict(raw)


def test_tube_ag1_is_sound_and_contains_the_exact_one(building8):
    prob = with_operator("building8.yaml", "tube")
    rng = np.random.default_rng(2)
    for name, k in (("S4", 1), ("S2", 2), ("S3", 3)):
        sub = prob.subsystem(name)
        cell = prob.plan[k]
        sym = cell.project(sub.modelled)
        # Random sub-boxes of the cell as symbols, random inputs of the grid.
        count = 40
        a = sym.lo + (sym.hi - sym.lo) * rng.random((count, sym.dim)) * 0.5
        b = a + (sym.hi - a) * rng.random((count, sym.dim))
        u = sub.input_values[rng.integers(0, len(sub.input_values), count)]
        tube_lo, tube_hi = make_reach(prob, sub)(cell, a, b, u)
        ex_lo, ex_hi = make_reach(building8, sub)(cell, a, b, u)
        d = sub.modelled
        assert np.all(tube_lo[:, d] <= ex_lo[:, d] + 1e-9) and np.all(tube_hi[:, d] >= ex_hi[:, d] - 1e-9)
        # 100 trajectories per box: unobserved rooms anywhere in σ^k, foreign inputs anywhere in U.
        idx = np.repeat(np.arange(count), 100)
        x = cell.lo + (cell.hi - cell.lo) * rng.random((idx.size, 8))
        x[:, d] = a[idx] + (b[idx] - a[idx]) * rng.random((idx.size, d.size))
        uu = prob.u_lo + (prob.u_hi - prob.u_lo) * rng.random((idx.size, 8))
        uu[:, sub.inputs] = u[idx]
        for _ in range(6):
            w = prob.w_lo + (prob.w_hi - prob.w_lo) * rng.random((1, idx.size, 4))
            x = simulate_piecewise(prob.system, x, uu, w, prob.tau / 6, 4)
        assert np.all((x[:, d] >= tube_lo[idx][:, d]) & (x[:, d] <= tube_hi[idx][:, d]))


def test_both_forms_count_every_box_and_the_tube_once_per_cell(building8):
    sub = building8.subsystem("S4")
    cell = building8.plan[1]
    sym = cell.project(sub.modelled)
    lo, hi = np.repeat(sym.lo[None], 3, axis=0), np.repeat(sym.hi[None], 3, axis=0)
    u = sub.input_values[:3]
    for form, first in (("exact", 3), ("tube", 4)):
        op = make_reach(building8, sub, form)
        op(cell, lo, hi, u)
        assert op.evaluations == first
        op(cell, lo, hi, u)
        assert op.evaluations == first + 3 and op.out_of_domain == 0


def test_the_subsystems_of_one_process_share_each_cells_tube_and_each_counts_it(building8, monkeypatch):
    """Each subsystem counts its tube of a cell as one evaluation (its node's call in the graph), but in one
    process the tube is integrated once per cell and settings; the results are those of unshared tubes."""
    from agrefine.reach.monotone import MonotoneReach

    calls = []
    real = MonotoneReach.tube

    def counted(self, *args):
        calls.append(args)
        return real(self, *args)

    monkeypatch.setattr(MonotoneReach, "tube", counted)
    shared, alone = with_operator("building8.yaml", "tube"), with_operator("building8.yaml", "tube")
    a = [refine(shared, s.name) for s in shared.subsystems]
    integrated = len(calls)
    assert integrated == len(shared.plan) - 1  # one tube per plan cell σ^0 … σ^{r-1}, for all five subsystems
    b = []
    for s in alone.subsystems:
        alone.shared.clear()  # each subsystem alone in its process, as in the ROS graph
        b.append(refine(alone, s.name))
    assert len(calls) - integrated == len(alone.subsystems) * integrated  # alone: each its own 4
    for ra, rb in zip(a, b):
        assert ra.evaluations == rb.evaluations and ra.refinement_sequence == rb.refinement_sequence
        assert [(p.lo.tolist(), p.hi.tolist(), p.valid.tolist(), p.choice.tolist()) for p in ra.steps] == \
            [(p.lo.tolist(), p.hi.tolist(), p.valid.tolist(), p.choice.tolist()) for p in rb.steps]
    cell = shared.plan[0]
    method = make_reach(shared, shared.subsystems[0]).method
    tube = shared.shared["tube"].get(method, (cell.lo.tobytes(), cell.hi.tobytes()), shared.u_lo, shared.u_hi)
    assert tube is not None and not tube[0].flags.writeable  # read by every subsystem: nobody may write it


def test_tube_operator_keeps_every_decision_on_building8():
    exact = with_operator("building8.yaml", "exact")
    tube = with_operator("building8.yaml", "tube")
    for sub in exact.subsystems:
        a, b = refine(exact, sub.name), refine(tube, sub.name)
        assert a.refinement_sequence == b.refinement_sequence
        assert [(p.lo.tolist(), p.valid.tolist()) for p in a.steps] == \
            [(p.lo.tolist(), p.valid.tolist()) for p in b.steps]


def test_tube_operator_on_the_paper_config_is_at_most_as_permissive():
    """building8_paper: same outcome per subsystem; the tube may find fewer valid symbols (it does
    at S2, step 1: 50 instead of 51), never more."""
    exact = with_operator("building8_paper.yaml", "exact")
    tube = with_operator("building8_paper.yaml", "tube")
    for sub in exact.subsystems:
        a, b = refine(exact, sub.name), refine(tube, sub.name)
        assert a.status == b.status
        if a.refinement_sequence == b.refinement_sequence:
            for pa, pb in zip(a.steps, b.steps):
                assert np.array_equal(pa.lo, pb.lo) and not np.any(pb.valid & ~pa.valid)


def test_shared_tubes_keep_at_most_their_byte_bound_the_newest_first(building8, monkeypatch):
    from agrefine.obligations import SharedTubes

    prob = with_operator("building8.yaml", "tube")
    method = make_reach(prob, prob.subsystems[0]).method
    store = SharedTubes()
    tubes = [method.tube(c.lo, c.hi, prob.u_lo, prob.u_hi) for c in prob.plan]
    size = tubes[0][0].nbytes + tubes[0][1].nbytes
    monkeypatch.setattr(SharedTubes, "MAX_BYTES", 2 * size)
    keys = [(c.lo.tobytes(), c.hi.tobytes()) for c in prob.plan]
    for key, tube in zip(keys, tubes):
        store.put(method, key, prob.u_lo, prob.u_hi, tube)
    kept = [store.get(method, key, prob.u_lo, prob.u_hi) is not None for key in keys]
    assert kept == [False] * (len(keys) - 2) + [True, True]
    other = make_reach(prob, prob.subsystems[0], rk4_steps=2 * prob.reach.rk4_steps).method
    assert store.get(other, keys[-1], prob.u_lo, prob.u_hi) is None  # other settings: another tube
