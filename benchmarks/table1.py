"""The methods of the paper's Table 1 on the 8-room building, measured where possible.

(a) compositional refinement (agrefine, Algorithm 1 per subsystem);
(b) compositional abstraction without refinement: per subsystem, the full abstraction
    on the finest uniform partition reached in (a), then plan synthesis on it;
(c) centralized refinement: one subsystem with all rooms and 5^8 = 390625 inputs
    (``config/building8_centralized.yaml``: ``input_search: per_dimension``, ``split_dims:
    overshoot``), run under the core's evaluation/time budget and certified, plus the bounds an
    enumerating search would face;
(d) centralized abstraction without refinement: the exact count (cells x inputs).

Counting convention everywhere: one *evaluation* = one box through the sound operator
``RS̄`` (``MonotoneReach.evaluations``), i.e. one (symbol, input[, plan step]) triple.

Convention for (b) (the A/G obligations need the plan): the symbols of subsystem ``i``
are the cells of ``π_{I_i}(P)`` each split ``2^D_i`` times per dimension over the *whole*
``π_{I_i}(X)`` (``D_i``: deepest refinement level of any symbol of ``i`` in (a)). For every
plan step ``k < r`` and every symbol ``s ⊆ π_{I_i}(σ^k)``, every input of ``U_i`` is
evaluated with ``RS^AG1`` w.r.t. ``σ^k`` and ``RS^AG2`` w.r.t. ``σ^{k+1}`` (a symbol under a
repeated cell is evaluated once per step: the unobserved states start in a different
``π_{K_i}(σ^k)``). A symbol in no plan cell has no obligation: it is evaluated once per
input with the unobserved states over ``π_{K_i}(X)`` and no ``AG2`` clipping — that is the
part of the whole abstraction the specification never uses. Synthesis: backward over
the plan, ``V^r = π_{I_i}(σ^r)``, a symbol of step ``k`` is valid with the first input (grid
order) whose ``π_{I_i}(RS^AG2)`` is non-empty and inside ``∪V^{k+1}`` (exact box-union
containment, as in (a)).

Usage: ``python benchmarks/table1.py [--quick] [--problem FILE] [--budget-seconds S]``
"""
from __future__ import annotations

import argparse
import dataclasses
import itertools
import time
from pathlib import Path

import numpy as np

from _common import CONFIG, print_machine
from agrefine.boxes import Box, BoxUnion
from agrefine.certify import certify_controller
from agrefine.composition import ComposedController
from agrefine.controller import LocalController
from agrefine.reach.checks import check_model
from agrefine.obligations import reach_ag2
from agrefine.obligations import make_reach
from agrefine.policies import own_boxes
from agrefine.problem import load_problem
from agrefine.refinement import Refiner, refine

__all__ = ["fine_symbols", "abstraction_without_refinement", "centralized_refinement", "missed_inputs", "main"]

CHUNK = 8192


def fine_symbols(problem, dims, depth: int):
    """All symbols of the uniform partition: every coarse cell of ``π_dims(P)`` split ``2^depth``
    times per dimension. Returns ``(lo, hi)`` of shape ``(M, |dims|)``."""
    axes = []
    for j in dims:
        g = problem.grid[j]
        pts = [np.linspace(g[t], g[t + 1], 2 ** depth + 1)[:-1] for t in range(g.size - 1)] + [g[-1:]]
        b = np.concatenate(pts)
        axes.append((b[:-1], b[1:]))
    lo = np.array(list(itertools.product(*[a[0] for a in axes])))
    hi = np.array(list(itertools.product(*[a[1] for a in axes])))
    return lo, hi


def _ag(reach, sub, cell, next_cell, lo, hi, inputs):
    """``π_I(RS^AG2)`` (or ``π_I(RS^AG1)`` without ``next_cell``) for every (symbol, input), chunked.

    Returns ``(lo (S, M, d), hi (S, M, d), empty (S, M))``."""
    m, d = inputs.shape[0], lo.shape[1]
    out_lo, out_hi = np.empty((lo.shape[0] * m, d)), np.empty((lo.shape[0] * m, d))
    empty = np.zeros(lo.shape[0] * m, dtype=bool)
    sym_lo, sym_hi = np.repeat(lo, m, axis=0), np.repeat(hi, m, axis=0)
    u = np.tile(inputs, (lo.shape[0], 1))
    for s in range(0, sym_lo.shape[0], CHUNK):
        e = s + CHUNK
        rl, rh = reach(cell, sym_lo[s:e], sym_hi[s:e], u[s:e])
        if next_cell is None:
            out_lo[s:e], out_hi[s:e] = rl[:, sub.modelled], rh[:, sub.modelled]
        else:
            out_lo[s:e], out_hi[s:e], empty[s:e] = reach_ag2(sub, next_cell, rl, rh)
    return out_lo.reshape(-1, m, d), out_hi.reshape(-1, m, d), empty.reshape(-1, m)


def abstraction_without_refinement(problem, sub, depth: int) -> dict:
    """Method (b) for one subsystem; see the module docstring for the convention."""
    reach = make_reach(problem, sub, operator="exact")
    dims = sub.modelled
    lo, hi = fine_symbols(problem, dims, depth)
    inputs = sub.input_values
    r = problem.r
    t0 = time.perf_counter()
    in_plan = np.zeros(lo.shape[0], dtype=bool)
    boxes = {}
    for k in range(r):
        c = problem.plan[k].project(dims)
        mask = np.all(lo >= c.lo - 1e-12, axis=1) & np.all(hi <= c.hi + 1e-12, axis=1)
        in_plan |= mask
        boxes[k] = (mask, *_ag(reach, sub, problem.plan[k], problem.plan[k + 1], lo[mask], hi[mask], inputs))
    whole = Box(problem.x_lo, problem.x_hi)
    if np.any(~in_plan):
        _ag(reach, sub, whole, None, lo[~in_plan], hi[~in_plan], inputs)
    t_abs = time.perf_counter() - t0
    t1 = time.perf_counter()
    final = problem.plan[r].project(dims)
    target = BoxUnion(final.lo[None, :], final.hi[None, :])
    valid = {}
    for k in range(r - 1, -1, -1):
        mask, blo, bhi, emp = boxes[k]
        d = dims.size
        ok = target.contains(blo.reshape(-1, d), bhi.reshape(-1, d)).reshape(emp.shape) & ~emp
        v = ok.any(axis=1)
        valid[k] = (int(v.sum()), int(mask.sum()))
        target = BoxUnion(lo[mask][v], hi[mask][v])
    t_syn = time.perf_counter() - t1
    return {"name": sub.name, "depth": depth, "symbols": lo.shape[0], "inputs": inputs.shape[0],
            "in_plan": int(in_plan.sum()), "evaluations": reach.evaluations, "abstraction_s": t_abs,
            "synthesis_s": t_syn, "valid": valid, "solved": valid[0][0] > 0}


def centralized_refinement(problem, budget_s: float, budget_evals: int, search: str = None, check: int = 0) -> dict:
    """Method (c): ``problem`` is the centralized file (one subsystem controlling every state with every
    input, ``config/building8_centralized.yaml``), refined under the core's evaluation/time budget
    (``Refiner(max_evaluations=..., max_seconds=...)``, checked inside the input search: status
    ``failed`` with a reason naming the exhausted budget), then certified when solved.

    ``search``: another ``refinement.input_search`` for this run (default: the file's); ``check``: per
    plan step, that many of the invalid symbols nearest to valid are checked against every input
    (:func:`missed_inputs`, 390 625 evaluations each, not counted in ``evaluations``).
    """
    if search is not None:
        problem = dataclasses.replace(problem, refinement=dataclasses.replace(problem.refinement, input_search=search))
    sub = problem.subsystems[0]
    state = {"refinements": 0, "valid_sets_calls": 0}

    def progress(ev):
        if ev.get("event") == "refine":
            state["refinements"] += 1
        if ev.get("event") == "valid_sets":
            state["valid_sets_calls"] += 1

    start = time.perf_counter()
    ref = Refiner(problem, sub, progress=progress, max_evaluations=budget_evals, max_seconds=budget_s)
    res = ref.run()
    seconds = time.perf_counter() - start
    out = {"status": res.status, "reason": res.reason, "evaluations": res.evaluations, "seconds": seconds,
           "refinements": state["refinements"], "valid_sets_calls": state["valid_sets_calls"],
           "inputs": sub.input_values.shape[0], "search": problem.refinement.input_search,
           "symbols": {p.k: p.size for p in res.steps}, "valid": {p.k: int(p.valid.sum()) for p in res.steps},
           "region": None, "certified": None}
    if res.status == "solved":
        ctrl = LocalController.from_result(res)
        out["region"] = ComposedController([ctrl]).guaranteed_region()[1]
        cert = certify_controller(problem, ctrl)
        out["certified"] = f"{cert.checked} entries {'certified' if cert.ok else 'NOT certified'}"
    if check:
        out["missed"] = missed_inputs(problem, ref, check)
    return out


def missed_inputs(problem, ref, per_step: int) -> list:
    """Incompleteness of the search, sampled: per plan step, the ``per_step`` invalid symbols whose best
    evaluated box overflows the target's bounding box least, each reached under every input of the grid
    (in chunks, with a fresh operator). Returns ``[(k, symbol, best overflow, valid inputs found)]``."""
    sub = ref.subsystem
    reach, grid = make_reach(problem, sub), sub.input_values
    out = []
    for part in ref.steps:
        target = ref.target(part.k)
        row, _, lo, hi, b_lo, b_hi = own_boxes(part, target)
        bad = np.flatnonzero(~part.valid)
        best = np.full(bad.size, np.inf)
        np.minimum.at(best, row, np.maximum(np.maximum(hi - b_hi, b_lo - lo), 0.0).max(axis=1))
        for n in np.argsort(best, kind="stable")[:per_step]:
            i, found = bad[n], 0
            for start in range(0, grid.shape[0], 65536):
                u = grid[np.arange(start, min(start + 65536, grid.shape[0]))]
                rl, rh = reach(problem.plan[part.k], np.repeat(part.lo[i][None], len(u), axis=0),
                               np.repeat(part.hi[i][None], len(u), axis=0), u)
                l2, h2, empty = reach_ag2(sub, problem.plan[part.k + 1], rl, rh)
                found += int((~empty & target.contains(l2, h2)).sum())
            out.append((part.k, int(i), float(best[n]), found))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="(b) capped at depth 2, (c) with a 60 s budget")
    ap.add_argument("--problem", default=str(CONFIG / "building8.yaml"))
    ap.add_argument("--budget-seconds", type=float, default=None, help="(c): wall-time budget (default 600, quick 60)")
    ap.add_argument("--budget-evaluations", type=int, default=20_000_000)
    ap.add_argument("--central-check", type=int, default=0,
                    help="(c): per plan step, check that many invalid symbols (the nearest to valid) against "
                         "every input (390 625 evaluations each): how often the search misses a valid input")
    ap.add_argument("--central-memory-gib", type=float, default=8.0,
                    help="(c): address-space limit (RLIMIT_AS) set before the centralized run, so that an "
                         "oversized allocation raises MemoryError instead of waking the kernel's OOM killer "
                         "(exhaustive search allocated 24 GiB on a 23 GiB machine); 0: no limit")
    ap.add_argument("--central-problem", default=str(CONFIG / "building8_centralized.yaml"),
                    help="(c): the centralized problem file (one subsystem with every state and input)")
    ap.add_argument("--central-search", default=None,
                    help="(c): another refinement.input_search for the centralized run (default: the file's, "
                         "per_dimension; guided and exhaustive enumerate the 390 625 inputs)")
    args = ap.parse_args(argv)
    budget = args.budget_seconds or (60.0 if args.quick else 600.0)
    problem = load_problem(args.problem)
    check_model(problem)
    print_machine()
    print(f"problem: {problem.name}, refinement {dataclasses.asdict(problem.refinement)}")
    n, r = problem.system.n, problem.r
    cells = int(np.prod([g.size - 1 for g in problem.grid]))

    # (a)
    print("\n(a) compositional refinement")
    t = time.perf_counter()
    res = [refine(problem, s.name) for s in problem.subsystems]
    ta = time.perf_counter() - t
    depth = {x.name: max(int(p.level.max()) for p in x.steps) for x in res}
    for x in res:
        print(f"  {x.name:<4} {x.status:<7} {x.evaluations:>9} evaluations  {x.seconds:7.2f} s  deepest level "
              f"{depth[x.name]}")
    ea = sum(x.evaluations for x in res)
    print(f"  total {ea} evaluations, {ta:.2f} s, all solved: {all(x.status == 'solved' for x in res)}")
    region_a = ComposedController([LocalController.from_result(x) for x in res]).guaranteed_region()[1]

    # (b)
    print("\n(b) compositional abstraction without refinement (finest partition of (a), whole π_I(X))")
    eb, tb = 0, 0.0
    for s in problem.subsystems:
        dd = min(depth[s.name], 2) if args.quick else depth[s.name]
        b = abstraction_without_refinement(problem, s, dd)
        eb += b["evaluations"]
        tb += b["abstraction_s"] + b["synthesis_s"]
        vs = " ".join(f"{b['valid'][k][0]}/{b['valid'][k][1]}" for k in range(r))
        print(f"  {s.name:<4} depth {dd}  {b['symbols']:>6} symbols x {b['inputs']:>3} inputs "
              f"({b['in_plan']} under the plan): {b['evaluations']:>9} evaluations, abstraction "
              f"{b['abstraction_s']:7.2f} s, synthesis {b['synthesis_s']:5.2f} s; valid/symbols k=0..{r - 1}: {vs}; "
              f"{'solved' if b['solved'] else 'NOT solved'}", flush=True)
    print(f"  total {eb} evaluations, {tb:.2f} s ({eb / max(ea, 1):.0f}x the evaluations of (a))"
          + ("  [--quick: depth capped at 2]" if args.quick else ""))

    # (c)
    central = load_problem(args.central_problem)
    values = int(round(central.subsystems[0].input_values.shape[0] ** (1 / n)))
    print(f"\n(c) centralized refinement ({Path(args.central_problem).name}): one subsystem, {n} states, "
          f"{values}^{n} = {values ** n} inputs; budget {budget:.0f} s / {args.budget_evaluations} evaluations")
    if args.central_memory_gib > 0:
        import resource
        lim = int(args.central_memory_gib * 2 ** 30)
        resource.setrlimit(resource.RLIMIT_AS, (lim, resource.getrlimit(resource.RLIMIT_AS)[1]))
        print(f"  (address space limited to {args.central_memory_gib:g} GiB for this part)")
    c = centralized_refinement(central, budget, args.budget_evaluations, args.central_search, args.central_check)
    vs = " ".join(f"{c['valid'][k]}/{c['symbols'][k]}" for k in range(r))
    print(f"  input_search={c['search']}: {c['status']} after {c['seconds']:.2f} s: {c['evaluations']} "
          f"evaluations, {c['refinements']} refinements, {c['valid_sets_calls']} ValidSets calls, "
          f"valid/symbols k=0..{r - 1}: {vs}" + (f"; reason: {c['reason']}" if c["reason"] else ""))
    for k, i, over, found in c.get("missed", []):
        print(f"  check: step {k}, invalid symbol {i} (best box {over:.3f} °C beyond the target's bounding box): "
              f"{found} of {c['inputs']} inputs valid" + ("  <- missed by the search" if found else ""))
    if c["region"] is not None:
        print(f"  guaranteed region {c['region']:.6g} of σ^0 ({100 * c['region']:.4g} %; (a): "
              f"{100 * region_a:.4g} %, {c['region'] / region_a:.3g}x); {c['certified']}")
    m = values ** n
    dmax = problem.refinement.max_depth
    split = problem.refinement.split
    per_step = sum(split ** (n * level) for level in range(dmax + 1))
    print(f"  an enumerating search (guided, exhaustive; each (step, symbol, input) at most once) faces at least "
          f"r*|U| = {r * m:.4g} evaluations if no refinement were needed and every input had to be tried; "
          f"one full split of every step: r*|U|*(1+{split}^{n}) = {r * m * (1 + split ** n):.4g}; at most "
          f"r*|U|*Σ_l {split}^({n}l), l=0..{dmax} = {r * m * per_step:.4g}")

    # (d)
    print(f"\n(d) centralized abstraction without refinement: cells x inputs = {cells} x {m} = {cells * m:.6g} "
          f"evaluations on the coarse P;")
    dd = max(depth.values())
    fine_cells = (cells ** (1 / n) * 2 ** dd) ** n
    print(f"    on the finest uniform partition of (a) (each cell split 2^{dd} per dimension): "
          f"{fine_cells:.4g} x {m} = {fine_cells * m:.4g}")
    print("\nsummary (evaluations): (a) {:.4g}  (b) {:.4g}  (c) {:.4g} ({})  (d) {:.6g}".format(
        ea, eb, c["evaluations"], c["status"], cells * m))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
