"""Where the wall time of ``./run demo`` goes: phases, per-process start-up and CPU.

Runs ``./run demo --run-dir DIR`` ``--runs`` times (default 5), each as a child in a private
network namespace (a small Python wrapper calls
``agrefine_ros.testbed.netns.isolate_network()`` — unshare(CLONE_NEWNET) + ``lo`` up, needs
root — then execs ``./run``), with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a random
``ROS_DOMAIN_ID`` in 60..99. Every output line (stdout and stderr merged) is stamped on
arrival (wall seconds since the command started). Printed, as medians over the runs with
min–max:

* the milestones of the critical path: demo up (``[demo] <launch file>``), first and last
  node started, every node up (its first log line: imports, ``rclpy.init``, node and
  publishers created, problem loaded), first ``refining``, last ``solved``, all controllers
  at the coordinator, ``composed``, ``final verdict``, the demo's verdict line, the
  coordinator's exit, every node stopped (``[launch] exit status``), the plot written, and
  the command's exit — and the phases between them;
* per node: start-up (``started`` → first line), its exit after the final verdict (sampled),
  and CPU seconds (user+sys of ``/proc/<pid>/stat``, sampled every 0.05 s: a lower bound by
  at most one period); the same CPU for the demo process and the launcher's fork server
  (``agrefine_ros.forkserver``, which imports numpy, rclpy and the node modules once: with it,
  "first node started" comes once those imports are done, and a node's CPU is its own after
  the fork);
* the CPU time (user+sys) of the whole process tree (``os.wait4`` of the command: every
  descendant is reaped by its parent), less load-sensitive than the wall time;
* ``--imports``: wall and CPU seconds of ``python -c 'import M'`` for each node module and
  the heavy libraries, one process at a time.

The machine's 1-minute load average is printed before each run: the machine is shared, so a
wall time is only comparable with the load it was measured under.

Usage: ``python benchmarks/demo_time.py [--runs 5] [--quick] [--imports] [--keep]
[--command CMD] [name:=value ...]`` (``--quick``: one run; ``--command``: what runs instead of
``./run demo``, e.g. ``".venv/bin/agrefine demo"`` with ``PYTHONPATH`` pointing at another
commit's packages). Exit status 1 if a run failed (status ≠ 0, no verdict, a process left).
"""
from __future__ import annotations

import argparse
import os
import random
import re
import shlex
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from _common import ROOT, print_machine

__all__ = ["MILESTONES", "PHASES", "import_costs", "main", "run_demo"]

WRAPPER = ("import os, sys\n"
           "from agrefine_ros.testbed.netns import isolate_network\n"
           "isolate_network()\n"
           "os.execv(sys.argv[1], sys.argv[1:])\n")
NODES = ["recorder", "S1", "S2", "S3", "S4", "S5", "simulator", "coordinator"]
_TICK = os.sysconf("SC_CLK_TCK")

#: ``(name, regex)``: a milestone is the arrival time of the first line matching the regex
#: (``solved`` and ``up``: of the last such line, see :func:`run_demo`).
MILESTONES: List[Tuple[str, str]] = [
    ("demo up", r"^\[demo\] /"),
    ("first node started", r"^\[launch\] started "),
    ("last node started", r"^\[launch\] started coordinator "),
    ("every node up", None),
    ("first refining", r"^\[S\d\] .*: refining "),
    ("last solved", None),
    ("all controllers", r"^\[coordinator\] .*controller of \S+: \S+ \((\d+)/\1\)"),
    ("composed", r"^\[coordinator\] .*: composed "),
    ("final verdict", r"^\[coordinator\] .*final verdict"),
    ("demo verdict", r"^\[demo\] verdict: "),
    ("coordinator exit", r"^\[launch\] coordinator \(pid \d+\) exited"),
    ("nodes stopped", r"^\[launch\] exit status"),
    ("plot written", r"^\[demo\] wrote .*trajectory\.png"),
    ("exit", None),
]
#: ``(phase, from milestone, to milestone)`` printed as durations.
PHASES = [
    ("demo start-up (./run, interpreter, imports, keystore)", "start", "first node started"),
    ("spawning the 8 node processes", "first node started", "last node started"),
    ("node start-up (imports, rclpy.init, problem) until the last is up", "last node started", "every node up"),
    ("refinement until the last controller is published", "every node up", "last solved"),
    ("certification and composition", "last solved", "composed"),
    ("closed loop: 5 steps (4 sampling periods)", "composed", "final verdict"),
    ("verdict to the demo's verdict line", "final verdict", "demo verdict"),
    ("coordinator drain and exit", "final verdict", "coordinator exit"),
    ("shutdown of the other nodes", "coordinator exit", "nodes stopped"),
    ("after the nodes stopped (plot, report, exit)", "nodes stopped", "exit"),
    ("total", "start", "exit"),
]


def _cpu_of(pid: int) -> Optional[float]:
    """User+sys CPU seconds of a running process (``None`` once it exited: gone or a zombie)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()
    if fields[0] in ("Z", "X"):
        return None
    return (int(fields[11]) + int(fields[12])) / _TICK


def _fork_server_of(parent: int) -> Optional[int]:
    """The PID of the launcher's fork server among ``parent``'s children, if it runs."""
    try:
        children = Path(f"/proc/{parent}/task/{parent}/children").read_text().split()
    except OSError:
        return None
    for pid in children:
        try:
            if b"agrefine_ros.forkserver" in Path(f"/proc/{pid}/cmdline").read_bytes():
                return int(pid)
        except OSError:
            continue
    return None


def run_demo(work: Path, index: int, demo_args: List[str], timeout: float = 120.0,
             command: Optional[List[str]] = None) -> dict:
    """One ``./run demo`` (or ``command``); returns ``{milestones, node_up, node_exit, node_cpu, cpu, status, ...}``."""
    run_dir = work / f"run{index}"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(random.randint(60, 99)), PYTHONUNBUFFERED="1")
    command = command or [str(ROOT / "run"), "demo"]
    cmd = [sys.executable, "-c", WRAPPER, *command, *demo_args, "--run-dir", str(run_dir)]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, cwd=str(work),
                            start_new_session=True)
    marks: Dict[str, float] = {"start": 0.0}
    started: Dict[str, Tuple[float, int]] = {}
    up: Dict[str, float] = {}
    gone: Dict[str, float] = {}  # when /proc says the node exited (sampled)
    solved: Dict[str, float] = {}
    lines: List[str] = []
    rx = [(name, re.compile(p)) for name, p in MILESTONES if p]
    rx_started = re.compile(r"^\[launch\] started (\S+) \(pid (\d+)\)")
    rx_solved = re.compile(r"^\[(S\d)\] .*: (solved|failed) after")

    def reader() -> None:
        for raw in iter(proc.stdout.readline, b""):
            t = time.monotonic() - t0
            line = raw.decode("utf-8", "replace").rstrip()
            lines.append(f"{t:.3f} {line}")
            for name, r in rx:
                if name not in marks and r.search(line):
                    marks[name] = t
            m = rx_started.match(line)
            if m:
                started[m.group(1)] = (t, int(m.group(2)))
            m = rx_solved.match(line)
            if m:
                solved[m.group(1)] = t
            m = re.match(r"^\[(\w+)\] ", line)
            if m and m.group(1) in NODES:
                up.setdefault(m.group(1), t)
        proc.stdout.close()

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    cpu: Dict[str, float] = {}
    server: List = []  # [pid, cpu] of the fork server, once found
    status, rusage, timed_out = None, None, False
    while status is None:
        pid_done, st, ru = os.wait4(proc.pid, os.WNOHANG)
        if pid_done:
            status, rusage = os.waitstatus_to_exitcode(st), ru
            break
        for name, (_, pid) in list(started.items()):
            c = _cpu_of(pid)
            if c is not None:
                cpu[name] = c
            elif name not in gone:
                gone[name] = time.monotonic() - t0
        c = _cpu_of(proc.pid)
        if c is not None:
            cpu["demo"] = c
        if not server:
            pid = _fork_server_of(proc.pid)
            server[:] = [pid, 0.0] if pid else []
        elif _cpu_of(server[0]) is not None:
            server[1] = _cpu_of(server[0])
        if time.monotonic() - t0 > timeout:
            timed_out = True
            os.killpg(proc.pid, signal.SIGTERM)  # our own child's session
        time.sleep(0.05)
    proc.returncode = status
    if server:
        cpu["fork server"] = server[1]
    marks["exit"] = time.monotonic() - t0
    th.join(10)
    (work / f"run{index}.log").write_text("\n".join(lines) + "\n")
    if len(up) == len(NODES):
        marks["every node up"] = max(up.values())
    if solved:
        marks["last solved"] = max(solved.values())
    left = [n for n, (_, pid) in started.items() if _cpu_of(pid) is not None]
    return {"marks": marks, "node_up": {n: up[n] - started[n][0] for n in started if n in up},
            "node_exit": {n: gone[n] - marks["final verdict"] for n in gone if "final verdict" in marks},
            "node_cpu": cpu, "cpu": rusage.ru_utime + rusage.ru_stime, "user": rusage.ru_utime,
            "sys": rusage.ru_stime, "status": status, "timed_out": timed_out, "left": left,
            "verdict": any(line.split(" ", 1)[1].startswith("[demo] verdict: satisfied")
                           for line in lines[-20:])}


def import_costs(repeat: int = 3) -> List[Tuple[str, float, float]]:
    """``(module, wall s, cpu s)``: median of ``repeat`` runs of ``python -c 'import M'``."""
    mods = ["pass", "numpy", "yaml", "rclpy", "cryptography.hazmat.primitives.asymmetric.ed25519",
            "scipy.sparse", "matplotlib.pyplot", "rosbags.rosbag2", "agrefine.wire", "agrefine_ros.subsystem_node",
            "agrefine_ros.coordinator_node", "agrefine_ros.simulator_node", "agrefine_ros.recorder_node",
            "agrefine_ros.demo"]
    out = []
    for m in mods:
        walls, cpus = [], []
        for _ in range(repeat):
            t = time.monotonic()
            p = subprocess.Popen([sys.executable, "-c", "pass" if m == "pass" else f"import {m}"])
            _, _, ru = os.wait4(p.pid, 0)
            walls.append(time.monotonic() - t)
            cpus.append(ru.ru_utime + ru.ru_stime)
        out.append((m if m != "pass" else "(interpreter, site)", statistics.median(walls), statistics.median(cpus)))
    return out


def _med(values: List[float]) -> str:
    if not values:
        return "–"
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{statistics.median(values):.2f} ({min(values):.2f}–{max(values):.2f})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="one run")
    ap.add_argument("--imports", action="store_true", help="also time the imports of each node module")
    ap.add_argument("--keep", action="store_true", help="keep the work directory (stamped logs, run dirs)")
    ap.add_argument("--command", help="the demo command (default: ROOT/run demo)")
    ap.add_argument("demo_args", nargs="*", metavar="name:=value")
    args = ap.parse_args(argv)
    if os.geteuid() != 0:
        print("demo_time.py needs root (unshare(CLONE_NEWNET) for the private network namespace)")
        return 1
    print_machine()
    runs = 1 if args.quick else args.runs
    print(f"command: {args.command or ROOT / 'run'} {' '.join(args.demo_args)} --run-dir DIR"
          f"{'; PYTHONPATH=' + os.environ['PYTHONPATH'] if os.environ.get('PYTHONPATH') else ''}")
    work = Path(tempfile.mkdtemp(prefix="agrefine_demo_time_"))
    results, bad = [], 0
    for i in range(runs):
        load = os.getloadavg()[0]
        r = run_demo(work, i, args.demo_args, command=shlex.split(args.command) if args.command else None)
        results.append(r)
        ok = r["status"] == 0 and r["verdict"] and not r["left"] and not r["timed_out"]
        bad += not ok
        print(f"run {i + 1}: {r['marks']['exit']:.2f} s wall, {r['cpu']:.2f} s CPU (user {r['user']:.2f}, "
              f"sys {r['sys']:.2f}), exit status {r['status']}, load before {load:.2f}"
              + ("" if ok else f"  FAILED: satisfied verdict {r['verdict']}, left running {r['left']}"),
              flush=True)
    print(f"\nmedian (min–max) over {runs} run(s), wall seconds since the command started")
    print("\nmilestone                          at")
    for name, _ in MILESTONES:
        print(f"  {name:32s} {_med([r['marks'][name] for r in results if name in r['marks']])}")
    print("\nphase                                                               seconds")
    for name, a, b in PHASES:
        vals = [r["marks"][b] - r["marks"][a] for r in results if a in r["marks"] and b in r["marks"]]
        print(f"  {name:66s} {_med(vals)}")
    print("\nnode          start-up (started → first line)   exited, s after the verdict   CPU s (sampled)")
    for n in ["demo", "fork server"] + NODES:
        print(f"  {n:12s} {_med([r['node_up'][n] for r in results if n in r['node_up']]):>32s} "
              f"{_med([r['node_exit'][n] for r in results if n in r['node_exit']]):>30s} "
              f"{_med([r['node_cpu'][n] for r in results if n in r['node_cpu']]):>18s}")
    print(f"\nwhole tree: wall {_med([r['marks']['exit'] for r in results])} s, CPU (user+sys) "
          f"{_med([r['cpu'] for r in results])} s")
    if args.imports:
        print("\nimport (one process at a time)                           wall s   CPU s")
        for m, w, c in import_costs():
            print(f"  {m:54s} {w:6.2f} {c:7.2f}")
    if args.keep:
        print(f"\nkept {work} (run<i>.log: the stamped output)")
    else:
        shutil.rmtree(work, ignore_errors=True)
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
