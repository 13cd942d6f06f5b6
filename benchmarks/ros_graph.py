"""Wall time of the whole ROS 2 graph (one process per subsystem) on generated buildings.

For N = 8, 16, 32 rooms (``building_problem(N, operator=…)``, style ``blocks``, operator
``tube`` unless ``--operator exact``): writes the problem file and a ROS 2 YAML launch
file like ``ros2_pkgs/agrefine_ros/launch/building8.launch.yaml`` (one ``subsystem_node``
per subsystem, the simulator, the coordinator with ``on_exit: shutdown``; the recorder
and the coordinator's ``wait_for_node: recorder`` gate unless ``--no-recorder``) into a
temporary directory and runs ``agrefine launch FILE --run-dir DIR`` as a child in a
private network namespace (a small Python wrapper calls
``agrefine_ros.testbed.netns.isolate_network()`` — unshare(CLONE_NEWNET) + ``lo`` up, needs
root — then execs the launcher), with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a
random ``ROS_DOMAIN_ID``.

Measured from the launch (wall seconds, from the launcher's ``[name] …`` log lines as
they arrive): first and last subsystem ``solved`` line, the coordinator having all
controllers, ``composed``, ``final verdict``, process exit; exit status and final verdict
(``summary.json``); peak total RSS of the process tree (sum of ``VmRSS`` in
``/proc/<pid>/status`` of the launcher and its descendants, sampled every 0.5 s). Every
process of the tree ever seen is checked (and SIGTERMed by PID) at the end.

Usage: ``python benchmarks/ros_graph.py [--rooms 8 16 32] [--operator tube|exact]
[--no-recorder] [--timeout S] [--keep]``
"""
from __future__ import annotations

import argparse
import json
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from _common import ROOT, print_machine
from agrefine_ros.params import RATE_PARAM
from agrefine_sim.generate import building_problem, write_problem

__all__ = ["launch_document", "run_graph", "main"]

AGREFINE = str(Path(sys.executable).with_name("agrefine"))
WRAPPER = ("import os, sys\n"
           "from agrefine_ros.testbed.netns import isolate_network\n"
           "ns = isolate_network()\n"
           "print(f'[bench] network namespace {ns}', flush=True)\n"
           "os.execv(sys.argv[1], sys.argv[1:])\n")


def launch_document(problem_file: str, names, recorder: bool = True, rate: float = RATE_PARAM.default,
                    controller_timeout: float = 1200.0) -> dict:
    """The launch file (as a mapping) for one problem: subsystems, simulator, coordinator (+ recorder);
    its empty ``keystore`` argument has ``agrefine launch`` make a fresh keystore for the run."""
    items = [{"arg": {"name": "problem", "default": problem_file}},
             {"arg": {"name": "seed", "default": "0"}},
             {"arg": {"name": "keystore", "default": ""}}]
    keys = {"name": "keystore", "value": "$(var keystore)"}
    if recorder:
        items.append({"node": {"pkg": "agrefine_ros", "exec": "recorder_node", "name": "recorder"}})
    for n in names:
        items.append({"node": {"pkg": "agrefine_ros", "exec": "subsystem_node", "name": n,
                               "param": [{"name": "problem", "value": "$(var problem)"},
                                         {"name": "subsystem", "value": n}, keys]}})
    items.append({"node": {"pkg": "agrefine_ros", "exec": "simulator_node", "name": "simulator",
                           "param": [{"name": "problem", "value": "$(var problem)"},
                                     {"name": "scenario", "value": "random"},
                                     {"name": "seed", "value": "$(var seed)"},
                                     {"name": "rate", "value": str(rate)}, keys]}})
    coord = [{"name": "problem", "value": "$(var problem)"}, {"name": "timeout", "value": float(controller_timeout)},
             keys]
    if recorder:
        coord.append({"name": "wait_for_node", "value": "recorder"})
    items.append({"node": {"pkg": "agrefine_ros", "exec": "coordinator_node", "name": "coordinator",
                           "param": coord, "on_exit": "shutdown"}})
    return {"launch": items}


def _children_map():
    """``{ppid: [pid]}`` over /proc, and ``{pid: starttime}``."""
    kids, start = {}, {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        kids.setdefault(int(fields[1]), []).append(int(d))
        start[int(d)] = fields[19]
    return kids, start


def _tree(root: int):
    kids, start = _children_map()
    out, todo = [], [root]
    while todo:
        p = todo.pop()
        if p in start:
            out.append(p)
        todo.extend(kids.get(p, []))
    return out, start


def _rss_kib(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def run_graph(rooms: int, operator: str, workdir: Path, recorder: bool, timeout: float) -> dict:
    """One launch; returns the timings, statuses and peak RSS."""
    doc = building_problem(rooms, operator=operator, style="blocks")
    names = [s["name"] for s in doc["subsystems"]]
    pfile = write_problem(doc, workdir / f"building{rooms}_{operator}.yaml")
    lfile = workdir / f"building{rooms}.launch.yaml"
    lfile.write_text(yaml.safe_dump(launch_document(str(pfile.resolve()), names, recorder), sort_keys=False))
    run_dir = workdir / f"run{rooms}"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(random.randint(1, 101)),
               PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    cmd = [sys.executable, "-c", WRAPPER, AGREFINE, "launch", str(lfile), "--run-dir", str(run_dir)]
    load = os.getloadavg()[0]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, cwd=str(ROOT),
                            start_new_session=True)
    marks, solved, failed = {}, {}, {}
    log = (workdir / f"launch{rooms}.log").open("w")
    rx_solved = re.compile(r"^\[(\S+)\] .*?\b(\S+): (solved|failed) after \d+ refinements")

    def reader():
        for raw in iter(proc.stdout.readline, b""):
            t = time.monotonic() - t0
            line = raw.decode("utf-8", "replace").rstrip()
            log.write(f"{t:9.3f} {line}\n")
            m = rx_solved.match(line)
            if m and m.group(1) == m.group(2):
                (solved if m.group(3) == "solved" else failed)[m.group(2)] = t
            if line.startswith("[coordinator]"):
                if re.search(rf"\({len(names)}/{len(names)}\)", line):
                    marks.setdefault("all_controllers", t)
                if re.search(r"\bcomposed \S.*guaranteed region", line):
                    marks.setdefault("composed", t)
                if "final verdict" in line:
                    marks.setdefault("final_verdict", t)
                    marks["verdict_line"] = line.split("final verdict", 1)[1].strip(": ")[:160]
        proc.stdout.close()

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    seen, peak, timed_out = {}, 0, False
    while proc.poll() is None:
        pids, start = _tree(proc.pid)
        for p in pids:
            seen.setdefault(p, start[p])
        peak = max(peak, sum(_rss_kib(p) for p in pids))
        if time.monotonic() - t0 > timeout:
            timed_out = True
            os.kill(proc.pid, signal.SIGTERM)  # the launcher stops its children
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                os.kill(proc.pid, signal.SIGKILL)
            break
        time.sleep(0.5)
    rc = proc.wait()
    t_exit = time.monotonic() - t0
    th.join(10)
    log.close()
    # every process of the tree ever seen must be gone (same pid *and* start time)
    _, start = _children_map()
    left = [p for p, st in seen.items() if start.get(p) == st]
    for p in left:
        try:
            os.kill(p, signal.SIGTERM)
        except ProcessLookupError:
            pass
    summary = {}
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        pass
    final = (summary.get("final") or {}).get("final") if summary else None
    region = summary.get("guaranteed_region") if summary else None
    return {"rooms": rooms, "operator": operator, "subsystems": len(names), "processes": len(seen),
            "first_solved": min(solved.values()) if solved else None,
            "all_solved": max(solved.values()) if len(solved) == len(names) else None,
            "n_solved": len(solved), "n_failed": len(failed),
            "all_controllers": marks.get("all_controllers"), "composed": marks.get("composed"),
            "final_verdict": marks.get("final_verdict"), "exit": t_exit, "exit_status": rc, "final": final,
            "verdict_line": marks.get("verdict_line"), "timed_out": timed_out, "peak_rss_mib": peak / 1024,
            "left_over": left, "load": load, "region": region,
            "refine_s_max": max((d.get("seconds") or 0) for d in summary.get("subsystems", {}).values())
            if summary.get("subsystems") else None}


def _f(v):
    return "–" if v is None else f"{v:.1f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rooms", type=int, nargs="*", default=[8, 16, 32])
    ap.add_argument("--operator", choices=("tube", "exact"), default="tube")
    ap.add_argument("--no-recorder", action="store_true", help="leave the recorder (and the coordinator's gate) out")
    ap.add_argument("--timeout", type=float, default=1500.0, help="wall seconds per launch before SIGTERM")
    ap.add_argument("--keep", action="store_true", help="keep the temporary directory (logs, run dirs)")
    args = ap.parse_args(argv)
    if os.geteuid() != 0:
        print("ros_graph.py needs root (unshare(CLONE_NEWNET) for the private network namespace)")
        return 1
    print_machine()
    tmp = Path(tempfile.mkdtemp(prefix="agrefine_ros_graph_"))
    print(f"operator {args.operator}, recorder {'no' if args.no_recorder else 'yes'}; work dir {tmp}")
    print(f"\n{'N':>3} {'subsys':>6} {'procs':>5} {'1st solved':>10} {'all solved':>10} {'all ctrl':>8} "
          f"{'composed':>8} {'verdict':>7} {'exit':>6} {'status':>6} {'final':>9} {'peak RSS MiB':>12} "
          f"{'load':>5}")
    rows = []
    for n in args.rooms:
        r = run_graph(n, args.operator, tmp, not args.no_recorder, args.timeout)
        rows.append(r)
        print(f"{n:>3} {r['subsystems']:>6} {r['processes']:>5} {_f(r['first_solved']):>10} {_f(r['all_solved']):>10} "
              f"{_f(r['all_controllers']):>8} {_f(r['composed']):>8} {_f(r['final_verdict']):>7} {r['exit']:>6.1f} "
              f"{r['exit_status']:>6} {str(r['final']):>9} {r['peak_rss_mib']:>12.0f} {r['load']:>5.2f}", flush=True)
        if r["timed_out"] or r["left_over"] or r["n_failed"] or r["final"] != "satisfied":
            print(f"    timed out {r['timed_out']}, left over {r['left_over']}, failed {r['n_failed']}, "
                  f"verdict: {r['verdict_line']}; log {tmp / f'launch{n}.log'}")
    print("\nseconds from the launch; processes = the launcher and every descendant seen (the wrapper execs the "
          "launcher, so it is one of them)")
    for r in rows:
        print(f"N={r['rooms']}: guaranteed region {r['region']}, slowest subsystem refinement "
              f"{r['refine_s_max']} s (in its node)")
    if args.keep:
        print(f"kept {tmp}")
    else:
        import shutil
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
