"""Cost of the compositional refinement vs the number of rooms N (generated buildings).

For N = 8, 16, …, 256: ``agrefine_sim.generate.building_problem(N)``, every subsystem
refined in process; prints evaluations and seconds vs N, per N (cost linear in N ⇔
these ratios flat) and writes ``benchmarks/scaling.png``. The sound ``RS^AG1`` integrates
the whole system, so one evaluation is itself O(N) (O(N^2) with the dense coupling
matrix of the model): seconds/N is expected to grow even if evaluations/N is flat.

``--operator exact|tube`` is passed as ``reach.operator`` if the problem schema accepts
that key; otherwise the run is skipped with a message.

Usage: ``python benchmarks/scaling.py [--quick] [--rooms 8 16 …] [--operator exact|tube]``
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from _common import ROOT, maxrss_mib, print_machine
from agrefine.errors import ProblemError
from agrefine.problem import problem_from_dict
from agrefine.refinement import refine
from agrefine_sim.generate import building_problem

__all__ = ["run", "plot", "main"]


def run(rooms: int, operator=None, observe: str = "door-right") -> dict:
    """Refine every subsystem of the generated N-room building; ``{rooms, evaluations, seconds, solved, …}``."""
    doc = building_problem(rooms, observe=observe)
    if operator is not None:
        doc["reach"]["operator"] = operator
    problem = problem_from_dict(doc)
    t = time.perf_counter()
    problem.signs()
    t_signs = time.perf_counter() - t
    t = time.perf_counter()
    res = [refine(problem, s.name) for s in problem.subsystems]
    secs = time.perf_counter() - t
    return {"rooms": rooms, "subsystems": len(res), "evaluations": sum(x.evaluations for x in res),
            "seconds": secs, "sign_check_s": t_signs, "solved": sum(x.status == "solved" for x in res),
            "max_sub_evals": max(x.evaluations for x in res)}


def plot(rows, path: Path, title: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["rooms"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    axes[0].loglog(n, [r["evaluations"] for r in rows], "o-", label="evaluations")
    axes[0].loglog(n, [rows[0]["evaluations"] * x / n[0] for x in n], "k--", lw=0.8, label="∝ N")
    axes[0].set_xlabel("rooms N")
    axes[0].set_ylabel("reach evaluations")
    axes[0].legend()
    axes[1].loglog(n, [r["seconds"] for r in rows], "o-", color="C1", label="seconds")
    axes[1].loglog(n, [rows[0]["seconds"] * x / n[0] for x in n], "k--", lw=0.8, label="∝ N")
    axes[1].loglog(n, [rows[0]["seconds"] * (x / n[0]) ** 2 for x in n], "k:", lw=0.8, label="∝ N²")
    axes[1].set_xlabel("rooms N")
    axes[1].set_ylabel("wall time of the refinement (s)")
    axes[1].legend()
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 8, 16, 32 only")
    ap.add_argument("--rooms", type=int, nargs="*", default=None)
    ap.add_argument("--operator", choices=("exact", "tube"), default=None,
                    help="reach.operator passed to the problem (if the core supports the key)")
    ap.add_argument("--observe", choices=("door-right", "none"), default="door-right")
    ap.add_argument("--plot", default=str(ROOT / "benchmarks" / "scaling.png"))
    args = ap.parse_args(argv)
    rooms = args.rooms or ([8, 16, 32] if args.quick else [8, 16, 32, 64, 128, 256])
    print_machine()
    if args.operator is not None:
        try:
            doc = building_problem(8)
            doc["reach"]["operator"] = args.operator
            problem_from_dict(doc)
        except ProblemError as exc:
            print(f"--operator {args.operator}: the core rejects reach.operator ({exc}); skipped")
            return 0
    print(f"operator: {args.operator or '(default)'}, observe: {args.observe}")
    print(f"\n{'N':>5} {'subsys':>6} {'solved':>6} {'evaluations':>11} {'evals/N':>8} {'seconds':>9} {'s/N':>8} "
          f"{'s/eval (µs)':>11} {'signs s':>8} {'RSS MiB':>8}")
    rows = []
    for n in rooms:
        r = run(n, args.operator, args.observe)
        rows.append(r)
        print(f"{n:>5} {r['subsystems']:>6} {r['solved']:>6} {r['evaluations']:>11} {r['evaluations'] / n:>8.0f} "
              f"{r['seconds']:>9.2f} {r['seconds'] / n:>8.3f} {1e6 * r['seconds'] / r['evaluations']:>11.1f} "
              f"{r['sign_check_s']:>8.2f} {maxrss_mib():>8.0f}", flush=True)
    e0, s0 = rows[0]["evaluations"] / rows[0]["rooms"], rows[0]["seconds"] / rows[0]["rooms"]
    print(f"\nevaluations/N relative to N={rows[0]['rooms']}: "
          + ", ".join(f"{r['rooms']}: {r['evaluations'] / r['rooms'] / e0:.2f}" for r in rows))
    print(f"seconds/N relative to N={rows[0]['rooms']}:     "
          + ", ".join(f"{r['rooms']}: {r['seconds'] / r['rooms'] / s0:.2f}" for r in rows))
    path = plot(rows, Path(args.plot), f"compositional refinement, generated buildings "
                f"(operator {args.operator or 'default'})")
    print(f"plot written to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
