"""The ROS 2 graph on a lasso plan for 10⁵ steps: memory of every process and disk of the run over time.

In a private network namespace (``agrefine_ros.testbed.netns.isolate_network()``, needs root;
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a random ``ROS_DOMAIN_ID``) this script runs
``agrefine launch config/building8.launch.yaml problem:=config/building8_comfort.yaml`` (five subsystem
nodes, the coordinator, the simulator, the recorder, and the launcher's fork server) with
``steps:=--steps`` (100 000) at ``rate:=--rate`` sim s per wall s (1e9: the period's wall time,
τ/rate = 1.8 µs, is nothing; the lock-step's own latency sets the pace, printed), the recorder's bag
split at ``--max-bag-size`` (64 MiB) with the last ``--max-bag-files`` (4) kept (within its stop cap,
``max_bytes`` 512 MiB).

Every ``--every`` s (10) it samples ``VmRSS`` and ``VmHWM`` (``/proc/PID/status``) of every process of
the launch, the disk use of the run directory by part (``bag/``, ``trajectory.csv``, ``applied.csv``,
``log/``, the rest: ``summary.json``, plots, keys) and the step ``summary.json`` has reached; it prints a
row per sample as it goes. At the end: the steps per second, each process's RSS at the end of the warm-up
(``--warm-up`` of the steps, 10 %), its largest after it and the growth per 10⁴ steps of a line fitted
through the samples after it (``flat`` when under 1 MiB over the run), the same for each part of the
disk, the final verdict; and ``--png`` (``benchmarks/long_run.png``): RSS per process and disk per part
against the step.

Usage: ``sudo .venv/bin/python benchmarks/long_run.py [--steps 100000] [--rate 1e9] [--every 10]
[--png FILE] [--keep] [--quick]`` (``--quick``: 3000 steps, every 2 s).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from _common import ROOT, print_machine

__all__ = ["main", "tree", "vm_kib", "disk_parts"]

WRAPPER = ("import os, sys\n"
           "from agrefine_ros.testbed.netns import isolate_network\n"
           "isolate_network()\n"
           "os.execv(sys.argv[1], sys.argv[1:])\n")
PARTS = ("bag", "trajectory.csv", "applied.csv", "log", "other")


def vm_kib(pid: int) -> tuple:
    """``(VmRSS, VmHWM)`` of ``/proc/pid/status`` in KiB (``(0, 0)`` once gone)."""
    values = {}
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            key, _, rest = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                values[key] = int(rest.split()[0])
    except OSError:
        pass
    return values.get("VmRSS", 0), values.get("VmHWM", 0)


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of ``pid`` so far (``/proc/PID/stat``; 0 once gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def tree(root: int) -> list:
    """``root`` and its descendants (``/proc/PID/task/*/children``)."""
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        try:
            for task in os.listdir(f"/proc/{pid}/task"):
                todo += [int(c) for c in Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
        except OSError:
            pass
    return out


def disk_parts(run_dir: Path) -> dict:
    """Bytes on disk (allocated blocks) of the run directory by part (:data:`PARTS`)."""
    parts = dict.fromkeys(PARTS, 0)
    for path in run_dir.rglob("*"):
        try:
            st = path.lstat()
        except OSError:
            continue
        if not path.is_file():
            continue
        rel = path.relative_to(run_dir).parts
        key = rel[0] if rel[0] in PARTS else "other"
        parts[key] += st.st_blocks * 512
    return parts


def _step(run_dir: Path):
    try:
        doc = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None, None
    return (doc.get("progress") or {}).get("last_step"), doc.get("final")


def _growth(steps: np.ndarray, values: np.ndarray, warm: int) -> tuple:
    """``(at the end of the warm-up, largest after it, growth per 10⁴ steps of a fitted line, total growth)``."""
    after = steps >= warm
    if after.sum() < 3:
        return float("nan"), float("nan"), float("nan"), float("nan")
    s, v = steps[after], values[after]
    slope = np.polyfit(s, v, 1)[0]
    return float(v[0]), float(v.max()), float(slope * 1e4), float(slope * (s[-1] - s[0]))


def _plot(path: Path, steps, rss: dict, disk: dict, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    for name, values in sorted(rss.items()):
        a.plot(steps, np.asarray(values) / 1024, label=name, linewidth=1.2)
    a.set_xlabel("plan step k")
    a.set_ylabel("VmRSS (MiB)")
    a.legend(fontsize=7, ncol=2)
    a.grid(alpha=0.3)
    for name in PARTS:
        b.plot(steps, np.asarray(disk[name]) / 2**20, label=name, linewidth=1.2)
    b.plot(steps, np.sum([disk[n] for n in PARTS], axis=0) / 2**20, label="run directory", color="black",
           linewidth=1.5)
    b.set_xlabel("plan step k")
    b.set_ylabel("disk (MiB)")
    b.legend(fontsize=7)
    b.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000, help="the run's last plan step")
    ap.add_argument("--rate", type=float, default=1e9, help="sim seconds per wall second")
    ap.add_argument("--every", type=float, default=10.0, help="seconds between samples")
    ap.add_argument("--warm-up", type=float, default=0.1, help="share of the steps before memory counts")
    ap.add_argument("--max-bag-size", type=int, default=64 * 2**20, help="the recorder's max_bag_size")
    ap.add_argument("--max-bag-files", type=int, default=4, help="the recorder's max_bag_files")
    ap.add_argument("--png", default=str(ROOT / "benchmarks" / "long_run.png"), help="the plot written")
    ap.add_argument("--keep", action="store_true", help="keep the run directory")
    ap.add_argument("--quick", action="store_true", help="3000 steps, a sample every 2 s")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.every = 3000, 2.0
    if os.geteuid() != 0:
        print("long_run.py needs root (unshare(CLONE_NEWNET) for the private network namespace)")
        return 1
    print_machine()
    tmp = Path(tempfile.mkdtemp(prefix="agrefine_long_run_"))
    run_dir = tmp / "run"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(random.randint(60, 99)),
               PYTHONUNBUFFERED="1", ROS_HOME=str(tmp / "roshome"))
    for var in ("AGREFINE_KEYSTORE", "AGREFINE_RUN_DIR"):
        env.pop(var, None)
    cmd = [sys.executable, "-c", WRAPPER, str(Path(sys.executable).with_name("agrefine")), "launch",
           str(ROOT / "config" / "building8.launch.yaml"), f"problem:={ROOT / 'config' / 'building8_comfort.yaml'}",
           f"steps:={args.steps}", f"rate:={args.rate!r}", f"max_bag_size:={args.max_bag_size}",
           f"max_bag_files:={args.max_bag_files}", "--run-dir", str(run_dir)]
    print(f"work dir {tmp}; {args.steps} steps of building8_comfort at rate {args.rate:g}, bag split at "
          f"{args.max_bag_size / 2**20:g} MiB, the last {args.max_bag_files} kept (the recorder's max_bytes, "
          f"512 MiB, stops a recording only beyond them)")
    launch = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=str(ROOT),
                              start_new_session=True)
    lines: list = []
    names: dict = {}  # pid -> node name

    def pump():
        for raw in iter(launch.stdout.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip()
            lines.append(line)
            m = re.match(r"\[launch\] started (\S+) \(pid (\d+)\)", line)
            if m:
                names[int(m.group(2))] = m.group(1)
    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    samples = []  # (wall s, step, {name: (rss, hwm)}, disk parts)
    t0, next_row, started = time.monotonic(), 0.0, None
    print(f"\n{'wall s':>7} {'step':>7} {'steps/s':>7} " + " ".join(f"{n[:11]:>11}" for n in (
        "coordinator", "simulator", "recorder", "S2", "launch")) + "  RSS MiB | disk MiB: " + " ".join(PARTS))
    try:
        while launch.poll() is None:
            time.sleep(0.5)
            now = time.monotonic() - t0
            step, final = _step(run_dir)
            if step is None or now < next_row:
                continue
            if started is None:
                started = (now, step)
            procs = {}
            for pid in tree(launch.pid):
                name = names.get(pid)
                if name is None:
                    try:
                        comm = Path(f"/proc/{pid}/cmdline").read_bytes()
                    except OSError:
                        continue
                    name = "launch" if pid == launch.pid else ("fork server" if b"forkserver" in comm
                                                               else f"pid {pid}")
                procs[name] = vm_kib(pid) + (cpu_seconds(pid),)
            disk = disk_parts(run_dir)
            if final is None:  # the row at the final verdict shows the coordinator drawing its plots: not fitted
                samples.append((now, step, procs, disk))
            rate = (step - started[1]) / (now - started[0]) if now > started[0] else 0.0
            shown = " ".join(f"{procs.get(n, (0, 0, 0))[0] / 1024:11.1f}" for n in
                             ("coordinator", "simulator", "recorder", "S2", "launch"))
            print(f"{now:7.0f} {step:7d} {rate:7.1f} {shown}  | " + " ".join(
                f"{disk[p] / 2**20:.1f}" for p in PARTS) + ("  (final verdict: plots; not fitted)" if final else ""),
                flush=True)
            next_row = now + args.every
            if final is not None:
                break
        status = launch.wait(120)
    except KeyboardInterrupt:
        os.killpg(launch.pid, signal.SIGINT)
        status = launch.wait(60)
    reader.join(5)
    wall = time.monotonic() - t0
    step, final = _step(run_dir)
    print(f"\nlaunch exit status {status} after {wall:.0f} s; final verdict: "
          f"{final['final'] + ' — ' + final['reason'] if final else 'none'}")
    if len(samples) < 4:
        print("too few samples:\n" + "\n".join(lines[-30:]))
        return 1
    (t_a, s_a), (t_b, s_b) = started, (samples[-1][0], samples[-1][1])
    print(f"steps {s_a} → {s_b} in {t_b - t_a:.0f} s: {(s_b - s_a) / (t_b - t_a):.1f} steps/s "
          f"({1e3 * (t_b - t_a) / max(1, s_b - s_a):.1f} ms a step: the lock-step's latency at rate {args.rate:g})")
    steps = np.array([s[1] for s in samples], dtype=float)
    warm = int(args.warm_up * args.steps)
    everyone = sorted({n for s in samples for n in s[2]})
    rss = {n: [s[2].get(n, (0, 0, 0))[0] for s in samples] for n in everyone}
    hwm = {n: max(s[2].get(n, (0, 0, 0))[1] for s in samples) for n in everyone}
    first, last_sample = samples[0], samples[-1]
    cpu = {n: (last_sample[2][n][2] - first[2][n][2]) if n in first[2] and n in last_sample[2] else float("nan")
           for n in everyone}
    print(f"\nCPU per step (ms, steps {first[1]} → {last_sample[1]}): " + ", ".join(
        f"{n} {1e3 * c / max(1, last_sample[1] - first[1]):.2f}" for n, c in sorted(cpu.items())))
    print(f"\nRSS after the warm-up (step {warm}) — MiB: at it, largest after, growth per 10⁴ steps (fit), VmHWM")
    grows = []
    for n in everyone:
        at, top, per, total = _growth(steps, np.array(rss[n], dtype=float), warm)
        verdict = "flat" if abs(total) < 1024 else f"grows {per / 1024:+.2f} MiB / 10⁴ steps"
        if verdict != "flat":
            grows.append(f"{n} RSS ({verdict})")
        print(f"  {n:<12} {at / 1024:8.1f} {top / 1024:8.1f} {per / 1024:+8.3f}  {hwm[n] / 1024:8.1f}  {verdict}")
    disk = {p: [s[3][p] for s in samples] for p in PARTS}
    print("\ndisk of the run directory — MiB: at the warm-up, at the end, growth per 10⁴ steps (fit)")
    for p in PARTS:
        at, top, per, total = _growth(steps, np.array(disk[p], dtype=float), warm)
        end = disk[p][-1]
        within = p == "bag" and end <= (args.max_bag_files + 1) * args.max_bag_size
        verdict = "bounded" if abs(total) < 2**20 or within \
            else f"grows {per / 2**20:+.2f} MiB / 10⁴ steps"
        if verdict != "bounded":
            grows.append(f"{p} ({verdict})")
        print(f"  {p:<15} {at / 2**20:8.1f} {end / 2**20:8.1f} {per / 2**20:+8.2f}  {verdict}")
    bag = sorted(p.name for p in (run_dir / "bag").glob("*.mcap"))
    print(f"bag: {', '.join(bag)}")
    print("what grows: " + ("; ".join(grows) if grows else "nothing"))
    _plot(Path(args.png), steps, rss, disk, f"building8_comfort in ROS 2, {s_b} steps at "
          f"{(s_b - s_a) / (t_b - t_a):.1f} steps/s: RSS of every process, disk of the run directory")
    print(f"wrote {args.png}")
    if not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        print(f"kept {tmp}")
    return 0 if status == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
