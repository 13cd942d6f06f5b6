"""CPU time of ``agrefine solve`` on building8: in process, as a whole process, and 256 rooms.

Figures are CPU seconds (``time.process_time`` in the child, and user + system of the child
processes from ``resource.getrusage``): on the shared 2-core machine wall time mostly measures
the other jobs. Every figure is taken in a fresh child process, so that ``--baseline DIR`` (a
checkout or ``git archive`` export holding ``ros2_pkgs/agrefine`` and ``sim``) is measured the
same way, run for run alternately with this checkout: both see the same load.

- in process: :func:`agrefine.solve.solve_problem` on ``config/building8.yaml`` (loaded once,
  one warm-up run, then one timed run per child), median of ``--runs`` (7) children; also the CPU
  time inside the reach calls ``ExactAG1.__call__`` (the AG1 sets, RK4 and the model, the domain test,
  the span) and outside them;
- whole process: ``python -m agrefine.cli solve config/building8.yaml --quiet``, imports and all,
  median of ``--runs`` (7); also the median wall seconds;
- 256 rooms: the generated building (``agrefine generate building --rooms 256``, exact operator),
  every subsystem refined and composed in process, one run (``--rooms 0``: skipped).

Usage: ``python benchmarks/solve_speed.py [--quick] [--runs R] [--rooms N] [--baseline DIR]``
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _common import CONFIG, ROOT, print_machine

__all__ = ["child", "main"]


def child(what: str, rooms: int) -> dict:
    """One measurement in this process: ``in_process`` (building8) or ``rooms`` (generated)."""
    from agrefine.reach.checks import check_model
    from agrefine.problem import load_problem, problem_from_dict
    from agrefine.solve import solve_problem

    inside = [0.0]
    if what == "in_process":
        problem = load_problem(CONFIG / "building8.yaml")
        solve_problem(problem)  # warm-up: first-call costs (lazy imports, caches) are not the refinement's
        from agrefine.obligations import ExactAG1

        call = ExactAG1.__call__

        def timed(self, *args):  # the CPU time inside the reach calls (the rest is the input search's bookkeeping)
            t = time.process_time()
            try:
                return call(self, *args)
            finally:
                inside[0] += time.process_time() - t

        ExactAG1.__call__ = timed
    else:
        from agrefine_sim.generate import building_problem

        problem = problem_from_dict(building_problem(rooms))
        check_model(problem)
    t, w = time.process_time(), time.perf_counter()
    out = solve_problem(problem)
    cpu, wall = time.process_time() - t, time.perf_counter() - w
    res = out["results"]
    return {"cpu": cpu, "wall": wall, "reach": inside[0], "evaluations": sum(r.evaluations for r in res),
            "solved": f"{sum(r.status == 'solved' for r in res)}/{len(res)}",
            "decisions": [[r.status, list(r.refinement_sequence), sorted(r.valid_symbols.items())] for r in res]}


def _env(tree: Path) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    env["PYTHONPATH"] = os.pathsep.join([str(tree / "ros2_pkgs" / "agrefine"), str(tree / "sim")])
    return env


def _measure(tree: Path, what: str, rooms: int = 0) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", what, "--rooms", str(rooms)], env=_env(tree),
                         cwd=Path(__file__).parent, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.splitlines()[-1])


def _process(tree: Path) -> tuple:
    """``(CPU s, wall s)`` of one ``agrefine solve building8.yaml --quiet`` with ``tree``'s packages."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "agrefine.cli", "solve", str(CONFIG / "building8.yaml"), "--quiet"],
                   env=_env(tree), cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime, wall


def _stats(xs) -> str:
    return f"median {statistics.median(xs):.3f} s (min {min(xs):.3f}, max {max(xs):.3f})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 runs, 64 rooms")
    ap.add_argument("--runs", type=int, default=None)
    ap.add_argument("--rooms", type=int, default=None, help="generated building size (0: skip)")
    ap.add_argument("--baseline", type=Path, default=None, help="another tree, measured alternately")
    ap.add_argument("--child", choices=("in_process", "rooms"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child, args.rooms or 0)))
        return 0
    runs = args.runs or (3 if args.quick else 7)
    rooms = args.rooms if args.rooms is not None else (64 if args.quick else 256)
    print_machine()
    trees = {"this checkout": ROOT} | ({f"baseline {args.baseline}": args.baseline.resolve()} if args.baseline else {})
    inproc = {k: [] for k in trees}
    reach = {k: [] for k in trees}
    proc = {k: [] for k in trees}
    evals = {}
    for _ in range(runs):
        for name, tree in trees.items():
            m = _measure(tree, "in_process")
            inproc[name].append(m["cpu"])
            reach[name].append(m["reach"])
            evals[name] = (m["evaluations"], m["decisions"])
            proc[name].append(_process(tree))
    for name in trees:
        print(f"\n{name}:")
        print(f"  in process, building8.yaml: {_stats(inproc[name])} CPU of {runs}, {evals[name][0]} evaluations")
        print(f"    inside the reach calls (ExactAG1): {_stats(reach[name])}; outside (the bookkeeping): "
              f"{_stats([c - r for c, r in zip(inproc[name], reach[name])])}")
        cpu, wall = zip(*proc[name])
        print(f"  whole process, agrefine solve building8.yaml --quiet: {_stats(cpu)} CPU of {runs}, "
              f"median wall {statistics.median(wall):.3f} s", flush=True)
    if len(trees) == 2:
        a, b = trees
        same = evals[a][1] == evals[b][1]
        print(f"\nbuilding8 decisions (status, refinement sequence, valid symbols per step) identical: {same}; "
              f"ratio baseline/this: in process {statistics.median(inproc[b]) / statistics.median(inproc[a]):.2f}x, "
              "whole process "
              f"{statistics.median([c for c, _ in proc[b]]) / statistics.median([c for c, _ in proc[a]]):.2f}x")
    if rooms:
        big = {}
        for name, tree in trees.items():
            big[name] = m = _measure(tree, "rooms", rooms)
            print(f"{rooms} rooms (exact operator), {name}: {m['cpu']:.2f} s CPU, {m['wall']:.2f} s wall, "
                  f"{m['evaluations']} evaluations, {m['solved']} solved", flush=True)
        if len(trees) == 2:
            a, b = trees
            print(f"{rooms} rooms decisions identical: {big[a]['decisions'] == big[b]['decisions']}; ratio "
                  f"baseline/this {big[b]['cpu'] / big[a]['cpu']:.2f}x")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
