"""CPU time of ``agrefine solve`` on building8: in process, as a whole process, and 256 rooms.

Figures are CPU seconds (``time.process_time``, and user + system of the child processes from
``resource.getrusage``): on the shared 2-core machine wall time mostly measures the other jobs.

- in process: :func:`agrefine.solve.solve_problem` on ``config/building8.yaml`` (loaded once,
  one warm-up run), median of ``--runs`` (7);
- whole process: ``python -m agrefine.cli solve config/building8.yaml --quiet``, imports and all,
  median of ``--process-runs`` (7); also the wall seconds;
- 256 rooms: the generated building (``agrefine generate building --rooms 256``, exact operator),
  every subsystem refined and composed in process, one run (skip with ``--rooms 0``).

Usage: ``python benchmarks/solve_speed.py [--quick] [--runs R] [--process-runs P] [--rooms N]``
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time

from _common import CONFIG, ROOT, print_machine

__all__ = ["in_process", "whole_process", "generated", "main"]


def in_process(path, runs: int):
    """``(median, min, max)`` CPU seconds of ``solve_problem`` and the total evaluations."""
    from agrefine.problem import load_problem
    from agrefine.solve import solve_problem

    problem = load_problem(path)
    solve_problem(problem)  # warm-up: first-call costs (lazy imports, caches) are not the refinement's
    times, evals = [], None
    for _ in range(runs):
        t = time.process_time()
        out = solve_problem(problem)
        times.append(time.process_time() - t)
        evals = sum(r.evaluations for r in out["results"])
    return statistics.median(times), min(times), max(times), evals


def whole_process(path, runs: int):
    """``(median CPU s, min, max, median wall s)`` of ``python -m agrefine.cli solve PATH --quiet``."""
    cpu, wall = [], []
    cmd = [sys.executable, "-m", "agrefine.cli", "solve", str(path), "--quiet"]
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
        wall.append(time.perf_counter() - t)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return statistics.median(cpu), min(cpu), max(cpu), statistics.median(wall)


def generated(rooms: int):
    """``(CPU s, wall s, evaluations, solved/subsystems)`` of the generated ``rooms``-room building."""
    from agrefine.model_checks import check_model
    from agrefine.problem import problem_from_dict
    from agrefine.solve import solve_problem
    from agrefine_sim.generate import building_problem

    problem = problem_from_dict(building_problem(rooms))
    check_model(problem)
    t, w = time.process_time(), time.perf_counter()
    out = solve_problem(problem)
    cpu, wall = time.process_time() - t, time.perf_counter() - w
    res = out["results"]
    return cpu, wall, sum(r.evaluations for r in res), f"{sum(r.status == 'solved' for r in res)}/{len(res)}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 runs each, 64 rooms")
    ap.add_argument("--runs", type=int, default=None)
    ap.add_argument("--process-runs", type=int, default=None)
    ap.add_argument("--rooms", type=int, default=None, help="generated building size (0: skip)")
    args = ap.parse_args(argv)
    runs = args.runs or (3 if args.quick else 7)
    process_runs = args.process_runs or (3 if args.quick else 7)
    rooms = args.rooms if args.rooms is not None else (64 if args.quick else 256)
    print_machine()
    path = CONFIG / "building8.yaml"
    med, lo, hi, evals = in_process(path, runs)
    print(f"in process, building8.yaml: median {med:.3f} s CPU of {runs} (min {lo:.3f}, max {hi:.3f}), "
          f"{evals} evaluations", flush=True)
    med, lo, hi, wall = whole_process(path, process_runs)
    print(f"whole process, agrefine solve building8.yaml: median {med:.3f} s CPU of {process_runs} "
          f"(min {lo:.3f}, max {hi:.3f}), median wall {wall:.3f} s", flush=True)
    if rooms:
        cpu, wall, evals, solved = generated(rooms)
        print(f"{rooms} rooms (exact operator): {cpu:.2f} s CPU, {wall:.2f} s wall, {evals} evaluations, "
              f"{solved} solved", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
