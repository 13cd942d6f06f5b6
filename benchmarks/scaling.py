"""Cost of the compositional refinement vs the number of rooms N (generated buildings).

For N = 8, 16, …, 256: ``agrefine_sim.generate.building_problem(N, operator=…, style=…)``
(default style ``blocks``: the paper's 8-room building repeated per block, N = 8 is
exactly ``config/building8.yaml``), every subsystem refined in process with both reach
operators (``exact``: ``RS^AG1`` integrates the whole N-room system, one evaluation is
O(N); ``tube``: only the subsystem's states against a whole-system reach tube per plan
cell, O(1) per evaluation). Per N and operator it prints subsystems, solved, evaluations,
evaluations/N, refinement seconds (``Problem.signs`` excluded, timed separately; the
composition is timed separately too), seconds/N, µs per evaluation, the guaranteed
region's volume fraction (log10, summed over its factors so it cannot underflow) and,
with both operators, whether any decision differs between them (per subsystem: status,
refinement sequence, valid symbols per step). Writes ``benchmarks/scaling.png``.

Usage: ``python benchmarks/scaling.py [--quick] [--rooms 8 16 …] [--operator exact|tube|both]
[--style blocks|columns] [--max-exact-rooms N]``
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


from _common import ROOT, git_commit, maxrss_mib, print_machine
from agrefine.composition import ComposedController
from agrefine.controller import LocalController
from agrefine.errors import CompositionError
from agrefine.reach.checks import check_model
from agrefine.problem import problem_from_dict
from agrefine.refinement import refine
from agrefine_sim.generate import building_problem

__all__ = ["run", "decisions", "plot", "main"]


def decisions(results) -> dict:
    """``{name: (status, refinement sequence, valid symbols per step)}``: what must agree across operators."""
    return {x.name: (x.status, tuple(x.refinement_sequence), tuple(sorted(x.valid_symbols.items())))
            for x in results}


def run(rooms: int, operator: str, style: str = "blocks") -> dict:
    """Refine every subsystem of the generated N-room building with ``operator``; one row of the table."""
    load = __import__("os").getloadavg()[0]
    problem = problem_from_dict(building_problem(rooms, operator=operator, style=style))
    t = time.perf_counter()
    check_model(problem)
    t_signs = time.perf_counter() - t
    t = time.perf_counter()
    res = [refine(problem, s.name) for s in problem.subsystems]
    secs = time.perf_counter() - t
    t = time.perf_counter()
    log_frac, count = None, 0
    try:
        composed = ComposedController([LocalController.from_result(r) for r in res])
        log_frac = composed.guaranteed_log10_volume_fraction()
        count = composed.guaranteed_box_count()
    except CompositionError as exc:
        log_frac = f"composition error: {exc}"
    t_comp = time.perf_counter() - t
    evals = sum(x.evaluations for x in res)
    return {"rooms": rooms, "operator": operator, "style": style, "subsystems": len(res),
            "solved": sum(x.status == "solved" for x in res), "evaluations": evals, "seconds": secs,
            "us_per_eval": 1e6 * secs / max(evals, 1), "sign_check_s": t_signs, "compose_s": t_comp,
            "log10_volume_fraction": log_frac, "region_boxes": count,
            "max_sub_evals": max(x.evaluations for x in res), "load": load, "rss_mib": maxrss_mib(),
            "decisions": decisions(res)}


def plot(rows, path: Path, title: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for i, op in enumerate(sorted({r["operator"] for r in rows})):
        rr = [r for r in rows if r["operator"] == op]
        n = [r["rooms"] for r in rr]
        for ax, key in ((axes[0], "evaluations"), (axes[1], "seconds")):
            ax.loglog(n, [r[key] for r in rr], "o-", color=f"C{i}", label=f"{op}")
            ax.loglog(n, [rr[0][key] * x / n[0] for x in n], "--", color=f"C{i}", lw=0.8, alpha=0.7,
                      label=f"∝ N (from {op} at N={n[0]})")
    axes[0].set_ylabel("reach evaluations (all subsystems)")
    axes[1].set_ylabel("refinement wall time, in process (s)")
    axes[1].axhline(60, color="k", lw=0.6, ls=":", label="target: 60 s at N=256")
    for ax in axes:
        ax.set_xlabel("rooms N")
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fmt_frac(v):
    return f"{v:.2f}" if isinstance(v, float) else str(v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 8, 16, 32 only")
    ap.add_argument("--rooms", type=int, nargs="*", default=None)
    ap.add_argument("--operator", choices=("exact", "tube", "both"), default="both")
    ap.add_argument("--style", choices=("blocks", "columns"), default="blocks")
    ap.add_argument("--max-exact-rooms", type=int, default=256, help="skip the exact operator above this N")
    ap.add_argument("--plot", default=str(ROOT / "benchmarks" / "scaling.png"))
    ap.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = ap.parse_args(argv)
    rooms = args.rooms or ([8, 16, 32] if args.quick else [8, 16, 32, 64, 128, 256])
    ops = ("exact", "tube") if args.operator == "both" else (args.operator,)
    print_machine()
    print(f"style {args.style}, operators {', '.join(ops)}")
    print(f"\n{'N':>5} {'operator':>8} {'subsys':>6} {'solved':>6} {'evaluations':>11} {'evals/N':>8} "
          f"{'seconds':>9} {'s/N':>8} {'µs/eval':>8} {'signs s':>8} {'comp s':>7} {'log10 vol':>9} "
          f"{'load':>5} {'RSS MiB':>8}")
    rows, differ = [], {}
    for n in rooms:
        here = {}
        for op in ops:
            if op == "exact" and n > args.max_exact_rooms:
                print(f"{n:>5} {op:>8}  skipped (--max-exact-rooms {args.max_exact_rooms})", flush=True)
                continue
            r = run(n, op, args.style)
            rows.append(r)
            here[op] = r
            print(f"{n:>5} {op:>8} {r['subsystems']:>6} {r['solved']:>6} {r['evaluations']:>11} "
                  f"{r['evaluations'] / n:>8.1f} {r['seconds']:>9.2f} {r['seconds'] / n:>8.4f} "
                  f"{r['us_per_eval']:>8.0f} {r['sign_check_s']:>8.2f} {r['compose_s']:>7.2f} "
                  f"{_fmt_frac(r['log10_volume_fraction']):>9} {r['load']:>5.2f} {r['rss_mib']:>8.0f}", flush=True)
        if len(here) == 2:
            a, b = here["exact"]["decisions"], here["tube"]["decisions"]
            differ[n] = sorted(k for k in a if a[k] != b.get(k))
    for op in ops:
        rr = [r for r in rows if r["operator"] == op]
        if not rr:
            continue
        e0, s0 = rr[0]["evaluations"] / rr[0]["rooms"], rr[0]["seconds"] / rr[0]["rooms"]
        print(f"\n{op}: evaluations/N relative to N={rr[0]['rooms']}: "
              + ", ".join(f"{r['rooms']}: {r['evaluations'] / r['rooms'] / e0:.2f}" for r in rr))
        print(f"{op}: seconds/N relative to N={rr[0]['rooms']}:     "
              + ", ".join(f"{r['rooms']}: {r['seconds'] / r['rooms'] / s0:.2f}" for r in rr))
    if differ:
        print("\ndecisions exact vs tube (status, refinement sequence, valid symbols per step):")
        for n, names in differ.items():
            print(f"  N={n}: " + ("identical for every subsystem" if not names else
                                  f"{len(names)} subsystems differ: {', '.join(names[:8])}"
                                  + (" …" if len(names) > 8 else "")))
            for name in names[:3]:
                ex = next(r for r in rows if r["rooms"] == n and r["operator"] == "exact")["decisions"][name]
                tu = next(r for r in rows if r["rooms"] == n and r["operator"] == "tube")["decisions"][name]
                print(f"    {name}: exact {ex}\n    {' ' * len(name)}  tube  {tu}")
    path = plot(rows, Path(args.plot), f"compositional refinement, generated buildings ({args.style}), "
                f"commit {git_commit()}")
    print(f"\nplot written to {path}")
    if args.json:
        Path(args.json).write_text(json.dumps([{k: v for k, v in r.items() if k != "decisions"} for r in rows],
                                              indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
