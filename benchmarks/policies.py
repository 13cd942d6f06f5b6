"""The refinement and controller policies beyond the paper (issue 10), measured side by side.

Each row is a problem file with some ``refinement:``/``controller:`` keys replaced: solve in
process (:func:`agrefine.solve.solve_problem`), certify every controller entry
(:func:`agrefine.certify.certify_controller`), then ``--runs`` closed loops of the true plant
(:func:`agrefine.closed_loop.closed_loop`, seed ``--seed``, the same starts for every row
with the same guaranteed region) with their cost ``Σ_k Σ_j |u_j(k)|``.

Usage: ``python benchmarks/policies.py [--quick] [--runs N] [--seed S]``
"""
from __future__ import annotations

import argparse
import dataclasses
import time

from _common import CONFIG, print_machine
from agrefine.certify import certify_controller
from agrefine.closed_loop import closed_loop
from agrefine.problem import load_problem
from agrefine.problem.settings import ControllerSettings
from agrefine.solve import solve_problem

__all__ = ["ROWS", "measure", "main"]

#: (problem file, refinement settings replaced, controller settings) per row.
ROWS = [
    ("building8.yaml", {}, {}),
    ("building8.yaml", {"split_dims": "overshoot"}, {}),
    ("building8.yaml", {"input_search": "aimed"}, {}),
    ("building8.yaml", {"split_dims": "overshoot", "input_search": "aimed"}, {}),
    ("building8.yaml", {"refine_inputs": True}, {}),
    ("building8.yaml", {}, {"choice": "min_cost", "bisect": 0}),
    ("building8.yaml", {}, {"choice": "min_cost"}),
    ("building8.yaml", {"split_dims": "overshoot", "refine_inputs": True}, {}),
    ("building8_paper.yaml", {}, {}),
    ("building8_paper.yaml", {"refine_inputs": True}, {}),
    ("building8_paper.yaml", {"refine_inputs": True, "input_search": "aimed"}, {}),
    ("building8_paper.yaml", {"refine_inputs": True}, {"choice": "min_cost"}),
    ("building8_paper.yaml", {"split_dims": "overshoot", "refine_inputs": True}, {}),
    ("building8.yaml", {"input_search": "per_dimension"}, {}),
    ("building8_centralized.yaml", {}, {}),  # the file's own: per_dimension, overshoot, fifo, max_depth 4
]


def measure(path, refinement: dict, controller: dict, runs: int, seed: int) -> dict:
    """Solve, certify and simulate one row; returns its figures."""
    prob = load_problem(path)
    prob = dataclasses.replace(prob, refinement=dataclasses.replace(prob.refinement, **refinement),
                               controller=ControllerSettings(**controller))
    t0 = time.perf_counter()
    out = solve_problem(prob)
    seconds = time.perf_counter() - t0
    solved = [r.status == "solved" for r in out["results"]]
    row = {"solved": f"{sum(solved)}/{len(solved)}", "evaluations": sum(r.evaluations for r in out["results"]),
           "seconds": seconds, "inputs_added": sum(sum(r.inputs_added.values()) for r in out["results"]),
           "region": None, "certified": None, "violations": None, "cost": None}
    region = out["guaranteed_region"]
    if region is None or not region["count"]:
        return row
    row["region"] = (region["count"], region["volume_fraction"])
    certs = [certify_controller(prob, c) for c in out["controllers"]]
    row["certified"] = f"{sum(c.checked for c in certs)} entries, {sum(len(c.failures) for c in certs)} failures"
    res = closed_loop(prob, out["composed"], runs=runs, seed=seed)
    row["violations"], row["cost"] = res["violations"], res["cost"]["total"]
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 closed-loop runs instead of --runs")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", nargs="*", default=None, help="only the rows whose problem file or policy contains "
                                                            "one of these strings")
    args = ap.parse_args(argv)
    runs = 20 if args.quick else args.runs
    print_machine()
    print(f"closed loop: {runs} runs, seed {args.seed}; cost = Σ over runs, steps and inputs of |u_j|\n")
    head = (f"{'problem':<26} {'policy':<52} {'solved':>6} {'evals':>6} {'added':>5} {'s':>6} "
            f"{'region (boxes, % of σ⁰)':>24} {'violations':>10} {'cost':>9}  certify")
    print(head)
    print("-" * len(head))
    for name, refinement, controller in ROWS:
        policy = ", ".join(f"{k}: {v}" for k, v in {**refinement, **controller}.items()) or (
            "the file's" if "centralized" in name else "paper (defaults)")
        if args.only is not None and not any(o in name or o in policy for o in args.only):
            continue
        row = measure(CONFIG / name, refinement, controller, runs, args.seed)
        region = (f"{row['region'][0]}, {100 * row['region'][1]:.5f}" if row["region"] else "none")
        cost = f"{row['cost']:.2f}" if row["cost"] is not None else "-"
        viol = row["violations"] if row["violations"] is not None else "-"
        print(f"{name:<26} {policy:<52} {row['solved']:>6} {row['evaluations']:>6} {row['inputs_added']:>5} "
              f"{row['seconds']:>6.2f} {region:>24} {viol:>10} {cost:>9}  {row['certified'] or '-'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
