"""agrefine beside SCOTS v0.2 on SCOTS's own benchmarks, in the same run: seconds, peak memory, cells, region.

    python benchmarks/peers.py [--scots DIR] [--runs N] [--plot FILE]

The DC-DC boost converter (``examples/dcdc`` of SCOTS v0.2; ``config/dcdc.yaml`` here): invariance of
``[1.15, 1.55] × [5.45, 5.85]``. agrefine is timed solving in process (the refinement: what SCOTS's abstraction
and synthesis do) and as a whole process (``agrefine solve``, imports and set-up included); SCOTS's example is
built from ``--scots DIR`` (a checkout of github.com/1vanan/SCOTSv0.2; nothing of it is in this repository) with
``g++ -O3 -DNDEBUG -include limits`` into a temporary directory and run there: its own timers of the abstraction
and the synthesis, and the whole process. Without ``--scots`` only agrefine's rows are printed. Runs of the two
alternate (``--runs``, medians printed) so that both see the same machine. ``--plot`` draws agrefine's
guaranteed invariant region over SCOTS's winning domain (default ``benchmarks/peers_dcdc.png``).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import CONFIG, ROOT, print_machine  # noqa: E402

__all__ = ["agrefine_dcdc", "scots_dcdc", "main"]

AGREFINE = [sys.executable, "-m", "agrefine.cli"]
IN_PROCESS = """
import json, sys, time, resource
from agrefine.problem import load_problem
from agrefine.solve import solve_problem
problem = load_problem(sys.argv[1])
t = time.perf_counter()
out = solve_problem(problem)
seconds = time.perf_counter() - t
res = out["results"][0]
part = res.steps[0]
valid = part.valid
print(json.dumps({"seconds": seconds, "status": res.status, "evaluations": res.evaluations,
                  "symbols": int(part.size), "valid": int(valid.sum()),
                  "volume": float(((part.hi - part.lo)[valid]).prod(axis=1).sum()),
                  "fraction": out["guaranteed_region"]["volume_fraction"],
                  "rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "lo": part.lo[valid].tolist(), "hi": part.hi[valid].tolist()}))
"""


def _run(cmd, **kwargs):
    """``(stdout, wall seconds, peak RSS MiB)`` of one child process (its own rusage: ``os.wait4``)."""
    t = time.perf_counter()
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, **kwargs) as proc:
        out = proc.stdout.read()
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    return out, time.perf_counter() - t, usage.ru_maxrss / 1024


def agrefine_dcdc(config=CONFIG / "dcdc.yaml") -> dict:
    """One in-process solve (in a fresh interpreter: its seconds, peak RSS, partition, region) and one whole
    ``agrefine solve`` (wall seconds)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", IN_PROCESS, str(config)], capture_output=True, text=True,
                         env=env, check=True)
    row = json.loads(out.stdout)
    _, row["process_seconds"], row["process_rss_mib"] = _run([*AGREFINE, "solve", str(config), "--quiet"], env=env)
    return row


def build_scots_dcdc(scots: Path, work: Path) -> Path:
    """SCOTS's dcdc example built from the checkout ``scots`` into ``work``; the binary's path."""
    src = scots / "examples" / "dcdc" / "dcdc.cc"
    if not src.is_file():
        raise SystemExit(f"peers: {src} not found: --scots must be a checkout of SCOTS v0.2")
    binary = work / "dcdc"
    subprocess.run(["g++", "-O3", "-DNDEBUG", "-std=c++11", "-include", "limits", f"-I{scots / 'src'}",
                    f"-I{scots / 'utils'}", str(src), "-o", str(binary)], check=True)
    return binary


def scots_dcdc(binary: Path, work: Path) -> dict:
    """One run of SCOTS's dcdc: its timers, cells, winning domain (and its cells read back), process seconds."""
    text, process, rss = _run([str(binary)], cwd=work)
    times = [float(v) for v in re.findall(r"Elapsed time is ([0-9.eE+-]+) seconds", text)]
    points = int(re.search(r"Number of grid points: (\d+)", text).group(1))
    winning = int(re.search(r"Winning domain size: (\d+)", text).group(1))
    eta = [float(v) for v in re.search(r"Distance of grid points \(eta\): ([0-9.eE+-]+) ([0-9.eE+-]+)",
                                       text).groups()]
    return {"abstraction": times[0], "synthesis": times[1], "process_seconds": process, "cells": points,
            "winning": winning, "volume": winning * eta[0] * eta[1], "eta": eta,
            "rss_mib": rss}


def scots_winning_cells(work: Path):
    """``(centres (W, 2), eta (2,))`` of the winning domain in SCOTS's ``controller.scs``."""
    lines = (work / "controller.scs").read_text().splitlines()
    blocks = [i for i, s in enumerate(lines) if s.startswith("#BEGIN:2")]
    eta = np.array([float(lines[blocks[0] + 1]), float(lines[blocks[0] + 2])])
    ll = np.array([float(lines[blocks[1] + 1]), float(lines[blocks[1] + 2])])
    ur = np.array([float(lines[blocks[2] + 1]), float(lines[blocks[2] + 2])])
    nx = int(round((ur[0] - ll[0]) / eta[0])) + 1
    start = next(i for i, s in enumerate(lines) if s.startswith("#MATRIX:DATA")) + 2
    idx = np.array([int(s.split()[0]) for s in lines[start:] if s and not s.startswith("#")])
    return ll + np.stack([idx % nx, idx // nx], axis=1) * eta, eta


def plot_regions(agr: dict, scots_cells, path: Path) -> Path:
    """agrefine's invariant region (its boxes, filled) over SCOTS's winning domain (its grid), one PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Patch, Rectangle

    fig, ax = plt.subplots(figsize=(7.2, 6.4))
    handles = []
    if scots_cells is not None:
        centres, eta = scots_cells
        ij = np.round((centres - centres.min(axis=0)) / eta).astype(int)
        grid = np.zeros(ij.max(axis=0) + 1)
        grid[ij[:, 0], ij[:, 1]] = 1.0
        lo = centres.min(axis=0) - eta / 2
        hi = centres.max(axis=0) + eta / 2
        ax.imshow(np.ma.masked_equal(grid.T, 0), origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]),
                  cmap="autumn_r", vmin=0, vmax=1.6, alpha=0.55, interpolation="nearest", aspect="auto")
        handles.append(Patch(color="orange", alpha=0.55, label=f"SCOTS winning domain ({len(centres)} cells of "
                                                                 f"{eta[0]:g})"))
    lo, hi = np.array(agr["lo"]), np.array(agr["hi"])
    boxes = [Rectangle(a, *(b - a)) for a, b in zip(lo, hi)]
    ax.add_collection(PatchCollection(boxes, facecolor="tab:blue", edgecolor="none", alpha=0.35))
    handles.append(Patch(color="tab:blue", alpha=0.35, label=f"agrefine invariant region ({len(boxes)} symbols)"))
    ax.set_xlim(1.15, 1.55)
    ax.set_ylim(5.45, 5.85)
    ax.set_xlabel("inductor current i_l (A)")
    ax.set_ylabel("capacitor voltage v_c (V)")
    ax.set_title("DC-DC boost converter: invariance of the safe set (both: the mixed colour)")
    ax.legend(handles=handles, loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scots", type=Path, help="a checkout of SCOTS v0.2 (github.com/1vanan/SCOTSv0.2)")
    p.add_argument("--runs", type=int, default=3, help="alternated runs of each (medians printed)")
    p.add_argument("--plot", type=Path, default=ROOT / "benchmarks" / "peers_dcdc.png")
    args = p.parse_args(argv)
    print_machine()
    with tempfile.TemporaryDirectory(prefix="peers-") as tmp:
        work = Path(tmp)
        binary = build_scots_dcdc(args.scots, work) if args.scots else None
        agr, sco = [], []
        for _ in range(args.runs):
            agr.append(agrefine_dcdc())
            if binary is not None:
                sco.append(scots_dcdc(binary, work))
        cells = scots_winning_cells(work) if binary is not None else None
        med = lambda rows, key: statistics.median(r[key] for r in rows)  # noqa: E731
        a = agr[-1]
        print("\nDC-DC boost converter, invariance of [1.15, 1.55] x [5.45, 5.85] (safe set volume 0.16):")
        print(f"{'':<10} {'seconds (solve)':>16} {'seconds (process)':>18} {'peak RSS (process)':>19} {'cells':>10} "
              f"{'region volume':>14} {'of the safe set':>16}")
        print(f"{'agrefine':<10} {med(agr, 'seconds'):>16.3f} {med(agr, 'process_seconds'):>18.3f} "
              f"{a['process_rss_mib']:>16.0f} MB {a['symbols']:>10} {a['volume']:>14.5f} "
              f"{100 * a['volume'] / 0.16:>15.2f}%")
        if sco:
            s = sco[-1]
            solve = statistics.median(r["abstraction"] + r["synthesis"] for r in sco)
            print(f"{'SCOTS':<10} {solve:>16.3f} {med(sco, 'process_seconds'):>18.3f} {s['rss_mib']:>16.0f} MB "
                  f"{s['cells']:>10} {s['volume']:>14.5f} {100 * s['volume'] / 0.16:>15.2f}%")
            print(f"agrefine / SCOTS: region volume {a['volume'] / s['volume']:.4f}, solve time "
                  f"{med(agr, 'seconds') / solve:.2f}x (SCOTS {solve / med(agr, 'seconds'):.2f}x agrefine's), "
                  f"process time {med(agr, 'process_seconds') / med(sco, 'process_seconds'):.2f}x, "
                  f"cells {a['symbols'] / s['cells']:.4f}")
            print(f"(SCOTS: abstraction {med(sco, 'abstraction'):.3f} s + synthesis {med(sco, 'synthesis'):.3f} s, "
                  f"winning domain {s['winning']} cells; agrefine: {a['evaluations']} reach evaluations, "
                  f"{a['valid']} valid symbols)")
        print(f"plot: {plot_regions(a, cells, args.plot)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
