"""Throughput of the reach methods: monotone, mixed monotone, growth bound (building or robots).

One *evaluation* is one box over one sampling period (``τ = 1800 s``), as each operator
counts it. All three get the same batch of random queries (``reach_throughput.random_boxes``:
boxes up to one coarse cell wide, own inputs points, foreign inputs ranges), integrate with
the problem file's ``rk4_steps`` in blocks of 512 boxes, and are timed over several repeats
(median and spread printed). The mixed-monotone and growth-bound operators use the
model's Jacobian bounds (``System.jacobian_bounds``; for the building, which gives none,
:mod:`agrefine_sim.building_bounds`) over their per-box enclosures; the monotone operator
runs only on a monotone model (not on ``config/robots3.yaml``).

Usage: ``python benchmarks/reach_methods.py [--quick] [--problem FILE] [--batch N]``
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from _common import CONFIG, print_machine, spread
from agrefine.errors import NotMonotone
from agrefine.reach.growth_bound import GrowthBoundReach
from agrefine.reach.mixed_monotone import MixedMonotoneReach
from agrefine.reach.checks import sign_domain
from agrefine.reach import make_method
from agrefine.problem import load_problem
from agrefine_sim.building_bounds import building_jacobian_bounds
from reach_throughput import random_boxes

__all__ = ["operators", "rate", "main"]


def operators(problem):
    """``{name: fresh operator}`` for the methods that apply to ``problem``."""
    jac = problem.system.jacobian_bounds or building_jacobian_bounds(problem.raw["system"]["params"])
    common = dict(steps=int(problem.reach.rk4_steps), margin=float(problem.reach.margin),
                  domain=problem.system.domain if problem.system.jacobian_bounds else sign_domain(problem))
    ops = {}
    as_monotone = dataclasses.replace(problem, reach=dataclasses.replace(problem.reach, method="monotone"),
                                      checked_model=None, checked_method=None)
    try:
        ops["monotone"] = make_method(as_monotone)
    except NotMonotone:
        pass
    ops["mixed_monotone"] = MixedMonotoneReach(problem.system, problem.tau, problem.w_lo, problem.w_hi, jac, **common)
    ops["growth_bound"] = GrowthBoundReach(problem.system, problem.tau, problem.w_lo, problem.w_hi, jac, **common)
    return ops


def rate(reach, boxes, repeats: int):
    """Evaluations per second of ``reach`` on ``boxes``, one figure per repeat."""
    reach(*(b[:8] for b in boxes))  # warm-up
    out = []
    for _ in range(repeats):
        before = reach.evaluations
        t = time.perf_counter()
        reach(*boxes)
        out.append((reach.evaluations - before) / (time.perf_counter() - t))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default=str(CONFIG / "building8.yaml"))
    ap.add_argument("--batch", type=int, default=10_000)
    ap.add_argument("--quick", action="store_true", help="batch 2000, 2 repeats")
    args = ap.parse_args(argv)
    batch, repeats = (2000, 2) if args.quick else (args.batch, 5)
    problem = load_problem(args.problem)
    print_machine()
    boxes = random_boxes(problem, batch, seed=batch)
    print(f"{problem.name}: batch {batch}, rk4_steps {problem.reach.rk4_steps}, {repeats} repeats")
    ref = None
    for name, reach in operators(problem).items():
        rates = spread(rate(reach, boxes, repeats))
        lo, hi = reach(*boxes)
        width = float(np.mean(hi - lo))
        ref = ref or (name, rates["median"], width)
        print(f"  {name:15s} {rates['median']:9.3g} evaluations/s (±{50 * rates['rel']:.0f} %, "
              f"{rates['median'] / ref[1]:.2f}x {ref[0]}); mean box width {width:.4g} "
              f"({width / ref[2]:.3g}x {ref[0]}); unbounded {reach.out_of_domain}")


if __name__ == "__main__":
    main()
