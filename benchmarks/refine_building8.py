"""Wall time, evaluations and memory of the compositional refinement on the 8-room building.

For ``config/building8.yaml`` and ``config/building8_paper.yaml``: every subsystem
refined in process (:func:`agrefine.solve.solve_problem`, composition included),
``--runs`` times; median/min/max seconds, evaluations and cache hits per subsystem,
peak memory (``tracemalloc`` on a separate run, and the process ``ru_maxrss``).
``--profile`` adds a cProfile breakdown grouped into reach / containment / bookkeeping.

Usage: ``python benchmarks/refine_building8.py [--quick] [--runs R] [--profile]``
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import time
import tracemalloc

from _common import CONFIG, maxrss_mib, print_machine, spread
from agrefine.reach.checks import check_model
from agrefine.problem import load_problem
from agrefine.solve import solve_problem

__all__ = ["run_once", "profile_groups", "main"]

# cProfile entries (file, function) -> group; first match wins.
GROUPS = [
    ("reach", ("monotone.py", "mixed_monotone.py", "growth_bound.py", "enclosure.py", "systems.py", "building.py",
               "obligations.py")),
    ("containment", ("boxes.py",)),
]


def run_once(path):
    """Load and solve one problem file; ``(seconds, summaries)``. Loading is not timed."""
    problem = load_problem(path)
    check_model(problem)  # sign check on samples: once per problem, not part of the refinement
    t = time.perf_counter()
    out = solve_problem(problem)
    return time.perf_counter() - t, [r.summary() for r in out["results"]]


def _group(filename: str, func: str) -> str:
    for name, files in GROUPS:
        if any(filename.endswith(f) for f in files):
            return name
    return "bookkeeping"


def profile_groups(path, top: int = 12):
    """cProfile one solve; returns ``(total s, {group: s}, [(tottime, 'file:function')])`` by own time."""
    problem = load_problem(path)
    check_model(problem)
    prof = cProfile.Profile()
    prof.enable()
    solve_problem(problem)
    prof.disable()
    stats = pstats.Stats(prof)
    groups, rows = {}, []
    def library(key):
        return key[0] == "~" or "numpy" in key[0] or "scipy" in key[0]

    def owner(key, depth=0):
        # numpy / builtin calls are charged to the group of their nearest agrefine caller.
        if not library(key) or depth > 8:
            return _group(key[0], key[2])
        callers = stats.stats[key][4]
        if not callers:
            return "bookkeeping"
        return owner(max(callers, key=lambda c: callers[c][2]), depth + 1)

    for key, (cc, nc, tt, ct, callers) in stats.stats.items():
        filename, line, func = key
        g = owner(key)
        groups[g] = groups.get(g, 0.0) + tt
        short = filename.rsplit("/", 1)[-1]
        rows.append((tt, f"{short}:{line}({func})", g))
    rows.sort(reverse=True)
    return sum(groups.values()), groups, rows[:top]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 runs instead of 7")
    ap.add_argument("--runs", type=int, default=None)
    ap.add_argument("--profile", action="store_true", help="cProfile breakdown of one run per problem")
    ap.add_argument("problems", nargs="*",
                    default=[str(CONFIG / "building8.yaml"), str(CONFIG / "building8_paper.yaml")])
    args = ap.parse_args(argv)
    runs = args.runs or (3 if args.quick else 7)
    print_machine()
    for path in args.problems:
        times, summaries = [], None
        for _ in range(runs):
            secs, summaries = run_once(path)
            times.append(secs)
        s = spread(times)
        tracemalloc.start()
        run_once(path)
        peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
        tracemalloc.stop()
        print(f"\n{path.rsplit('/', 1)[-1]}: {runs} runs, median {s['median']:.3f} s (min {s['min']:.3f}, max "
              f"{s['max']:.3f}, spread {100 * s['rel']:.0f}%); tracemalloc peak {peak:.1f} MiB; "
              f"ru_maxrss {maxrss_mib():.0f} MiB")
        print(f"  {'subsystem':<10} {'status':<7} {'evaluations':>11} {'cache_hits':>10} {'seconds':>8}")
        for sm in summaries:
            print(f"  {sm['name']:<10} {sm['status']:<7} {sm['evaluations']:>11} {sm['cache_hits']:>10} "
                  f"{sm['seconds']:>8.3f}")
        print(f"  {'total':<10} {'':<7} {sum(x['evaluations'] for x in summaries):>11} "
              f"{sum(x['cache_hits'] for x in summaries):>10}")
        if args.profile:
            total, groups, rows = profile_groups(path)
            print(f"  profile (cProfile, own time, {total:.2f} s under the profiler):")
            for g in ("reach", "containment", "bookkeeping"):
                print(f"    {g:<12} {groups.get(g, 0.0):7.3f} s  {100 * groups.get(g, 0.0) / total:5.1f}%")
            print("  top functions by own time:")
            for tt, name, g in rows:
                print(f"    {tt:7.3f} s {100 * tt / total:5.1f}%  [{g}] {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
