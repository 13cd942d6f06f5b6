"""Throughput of the batched monotone reach operator ``RS̄`` vs a naive per-corner ``solve_ivp``.

One *evaluation* is one box: the two corner trajectories over one sampling period
(``τ = 1800 s``), as counted by :class:`agrefine.reach.MonotoneReach`. The batched
operator integrates all corners of a batch at once with fixed-step RK4 (``reach.rk4_steps``
of the problem file: 10 in building8.yaml);
the baseline does what a Matlab ``ode45`` user would: one
``scipy.integrate.solve_ivp`` (RK45, default tolerances) per corner per evaluation.

Usage: ``python benchmarks/reach_throughput.py [--quick] [--problem FILE] [--chunk C]``
"""
from __future__ import annotations

import argparse
import os
import time
import tracemalloc

import numpy as np
from scipy.integrate import solve_ivp

from _common import CONFIG, maxrss_mib, print_machine, spread
from agrefine.reach import make_method
from agrefine.problem import load_problem

__all__ = ["random_boxes", "fused_building", "batched_rate", "naive_reach", "naive_rate", "main"]


def fused_building(problem):
    """A copy of the problem whose building rhs is rewritten (same model, fewer array passes).

    Not used by agrefine: it measures what restructuring ``agrefine_sim.building``'s rhs
    would give (one ``(N, n) @ (n, n)`` for all linear terms, a constant vector for the
    disturbance terms, ``y*y*y*y`` instead of ``y**4``). Returns ``(problem copy, max |Δf|)``.
    """
    import copy

    from agrefine.systems import System

    prm = problem.raw["system"]["params"]
    sysm = problem.system
    a, mix, ext = sysm.params["coupling"], sysm.params["mix"], sysm.params["exterior_walls"]
    n = sysm.n
    af, ac, ao, b, c = (float(prm.get(k, d)) for k, d in (("a_floor", 1e-5), ("a_ceiling", 1e-5),
                                                         ("a_outside", 1e-5), ("b", 2e-4), ("c", 1e-13)))
    lin = np.ascontiguousarray((a - np.diag(a.sum(axis=1) + af + ac + ao * ext)).T)
    wmat = np.zeros((4, n))
    wmat[0], wmat[1], wmat[2] = af, ac, ao * ext
    mixt = np.ascontiguousarray(mix.T)

    def rhs(x, u, w):
        tu = w[:, 0:1]
        out = x @ lin
        out += w @ wmat
        v = u @ mixt
        v *= x - tu
        v *= b
        out += v
        y = x + 273.15
        y *= y
        y *= y
        tb = w[:, 3:4] + 273.15
        tb *= tb
        tb *= tb
        out += c * (tb - y)
        return out

    fast = copy.copy(problem)
    fast.system = System(rhs=rhs, states=sysm.states, inputs=sysm.inputs, disturbances=sysm.disturbances,
                         kind=sysm.kind, signs=sysm.signs, domain=sysm.domain, params=sysm.params)
    rng = np.random.default_rng(3)
    x = problem.x_lo + rng.random((1000, n)) * (problem.x_hi - problem.x_lo)
    u = problem.u_lo + rng.random((1000, sysm.p)) * (problem.u_hi - problem.u_lo)
    w = problem.w_lo + rng.random((1000, sysm.q)) * (problem.w_hi - problem.w_lo)
    dev = float(np.max(np.abs(rhs(x, u, w) - sysm.rhs(x, u, w))))
    return fast, dev


def random_boxes(problem, count: int, seed: int = 0):
    """``count`` random reach queries like the refinement's: ``(x_lo, x_hi, u_lo, u_hi)``, ``(count, n|p)``.

    State boxes of width up to one coarse cell inside ``X``; inputs are the full ``U``
    except one random point-valued half (own inputs are points, foreign ones ranges).
    """
    rng = np.random.default_rng(seed)
    n, p = problem.system.n, problem.system.p
    width = rng.uniform(0.1, 2.0, (count, n))
    x_lo = problem.x_lo + rng.random((count, n)) * (problem.x_hi - problem.x_lo - width)
    x_hi = x_lo + width
    u_lo = np.broadcast_to(problem.u_lo, (count, p)).copy()
    u_hi = np.broadcast_to(problem.u_hi, (count, p)).copy()
    own = rng.random((count, p)) < 0.5
    pts = problem.u_lo + rng.random((count, p)) * (problem.u_hi - problem.u_lo)
    u_lo[own], u_hi[own] = pts[own], pts[own]
    return x_lo, x_hi, u_lo, u_hi


def _chunked(reach, boxes, chunk):
    x_lo, x_hi, u_lo, u_hi = boxes
    for s in range(0, x_lo.shape[0], chunk):
        reach(x_lo[s:s + chunk], x_hi[s:s + chunk], u_lo[s:s + chunk], u_hi[s:s + chunk])


def batched_rate(problem, batch: int, repeats: int, chunk: int, min_evals: int):
    """Timings of the batched operator: ``(evaluations/s per repeat, peak traced MiB)``.

    Each repeat evaluates at least ``min_evals`` boxes in calls of ``batch`` boxes
    (calls larger than ``chunk`` are split into chunks of ``chunk``).
    """
    reach = make_method(problem)
    boxes = random_boxes(problem, batch, seed=batch)
    calls = max(1, -(-min_evals // batch))
    _chunked(reach, tuple(b[: min(batch, 8)] for b in boxes), chunk)  # warm-up
    rates = []
    for _ in range(repeats):
        before = reach.evaluations
        t = time.perf_counter()
        for _ in range(calls):
            _chunked(reach, boxes, chunk)
        dt = time.perf_counter() - t
        rates.append((reach.evaluations - before) / dt)
    tracemalloc.start()
    _chunked(reach, boxes, chunk)
    peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    return rates, peak


def naive_reach(problem, x_lo, x_hi, u_lo, u_hi, reach):
    """One evaluation the naive way: two ``solve_ivp`` (RK45, default tolerances), one per corner."""
    sysm = problem.system
    out = []
    for x0, u, w in ((np.where(reach.eps > 0, x_lo, x_hi), np.where(reach.delta > 0, u_lo, u_hi), reach.w_low),
                     (np.where(reach.eps > 0, x_hi, x_lo), np.where(reach.delta > 0, u_hi, u_lo), reach.w_up)):
        u2, w2 = u[None, :], w[None, :]
        sol = solve_ivp(lambda t, x: sysm.rhs(x[None, :], u2, w2)[0], (0.0, problem.tau), x0)
        out.append(sol.y[:, -1])
    low, up = out
    return np.where(reach.eps > 0, low, up), np.where(reach.eps > 0, up, low)


def naive_rate(problem, evaluations: int, repeats: int):
    """Evaluations/s of :func:`naive_reach` over ``evaluations`` boxes, per repeat; max deviation vs RK4 (°C)."""
    reach = make_method(problem)
    boxes = random_boxes(problem, evaluations, seed=1)
    rates, dev = [], 0.0
    ref_lo, ref_hi = reach(*boxes)
    for _ in range(repeats):
        t = time.perf_counter()
        for i in range(evaluations):
            lo, hi = naive_reach(problem, *(b[i] for b in boxes), reach)
            dev = max(dev, float(np.max(np.abs(lo - (ref_lo[i] + reach.margin)))),
                      float(np.max(np.abs(hi - (ref_hi[i] - reach.margin)))))
        rates.append(evaluations / (time.perf_counter() - t))
    return rates, dev


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, no 10^6 batch")
    ap.add_argument("--problem", default=str(CONFIG / "building8.yaml"))
    ap.add_argument("--chunk", type=int, default=8192, help="largest batch integrated at once (memory, cache)")
    args = ap.parse_args(argv)
    problem = load_problem(args.problem)
    print_machine()
    print(f"problem: {problem.name} (n={problem.system.n}), tau={problem.tau:g} s, RK4 steps="
          f"{problem.reach.rk4_steps}, chunk={args.chunk}")
    sizes = [1, 100, 10_000] + ([] if args.quick else [1_000_000])
    repeats = 3 if args.quick else 5
    min_evals = 2_000 if args.quick else 20_000
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(unset)')}")
    fast, dev = fused_building(problem)
    print(f"\n{'operator':<22} {'batch':>9} {'chunk':>7} {'evals/s median':>15} {'min':>10} {'max':>10} "
          f"{'spread':>7} {'peak MiB':>9}")
    best = {}
    runs = [("as installed", problem, b, args.chunk) for b in sizes]
    runs.insert(3, ("as installed", problem, 10_000, 10_000))
    runs += [("fused rhs (benchmark)", fast, b, args.chunk) for b in sizes if b >= 100]
    for label, prob, b, chunk in runs:
        rates, peak = batched_rate(prob, b, 3 if b >= 1_000_000 else repeats, chunk, min_evals if b < 10_000 else b)
        s = spread(rates)
        if label == "as installed":
            best[(b, chunk)] = s["median"]
        print(f"{label:<22} {b:>9} {min(chunk, b):>7} {s['median']:>15.4g} {s['min']:>10.4g} {s['max']:>10.4g} "
              f"{100 * s['rel']:>6.1f}% {peak:>9.1f}", flush=True)
    print(f"(fused rhs: max |f_fused - f| = {dev:.1e} °C/s on 1000 random points)")
    nev = 50 if args.quick else 300
    rates, dev = naive_rate(problem, nev, 1 if args.quick else 3)
    s = spread(rates)
    print(f"\nnaive solve_ivp (RK45, rtol 1e-3, atol 1e-6), {nev} evaluations x {len(rates)}: "
          f"{s['median']:.4g} evals/s (min {s['min']:.4g}, max {s['max']:.4g}); "
          f"max |naive - RK4| = {dev:.2e} °C")
    print("\nratio batched/naive:")
    for (b, chunk), r in best.items():
        print(f"  batch {b:>9} (chunk {min(b, chunk)}): {r / s['median']:10.1f}x")
    top = max(best.values())
    print("\ntargets (operator as installed): >= 1e5 evals/s batched: "
          f"{'met' if top >= 1e5 else 'MISSED'} ({top:.3g}); "
          f"ratio >= 30x: {'met' if top / s['median'] >= 30 else 'MISSED'} ({top / s['median']:.0f}x)")
    print(f"peak RSS of the process: {maxrss_mib():.0f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
