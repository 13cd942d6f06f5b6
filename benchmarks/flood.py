"""The demo under a flood of invalid messages (issue 18 §2): the verdict, the coordinator's CPU and memory.

In a private network namespace (``agrefine_ros.testbed.netns.isolate_network()``, needs root;
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a random ``ROS_DOMAIN_ID``) this script runs the
demo's graph (``agrefine launch config/building8.launch.yaml`` with a keystore of its own and
``rate:=--sim-rate``) ``--runs`` times without a flood and ``--runs`` times under the flood of
``tests/agrefine_ros/flooder.py`` (:func:`flood_spec`): ``--rate`` msg/s (1000) of invalid
messages on each of ``plant/state/signed``, ``plant/input/signed`` and ``agrefine/S3/controller``
at once (500 distinct bad-signature envelopes per topic, 20 genuine ones of another run, the
unsigned document and a line of text, round-robin), started before the launch so that every
node meets its latched burst. For each run it prints the verdict, the launch's wall time, the
coordinator's CPU seconds (``utime + stime`` of ``/proc/PID/stat``, the last sample before it
exited), its CPU share over its lifetime, its peak RSS (``VmHWM``), and the rate the flooder
achieved per topic.

Usage: ``sudo python benchmarks/flood.py [--runs 3] [--rate 1000] [--sim-rate 7200] [--quick]``
(``--quick``: one run each).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _common import ROOT, print_machine

KIT = ROOT / "tests" / "agrefine_ros"


def _pump(proc: subprocess.Popen, lines: list) -> threading.Thread:
    def run():
        for raw in iter(proc.stdout.readline, b""):
            lines.append(raw.decode("utf-8", "replace").rstrip())
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def _proc_sample(pid: int):
    """``(cpu s, VmHWM KiB)`` of ``pid``, or ``None`` once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        hwm = next(int(line.split()[1]) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
                   if line.startswith("VmHWM:"))
        return cpu, hwm
    except (OSError, StopIteration, IndexError, ValueError):
        return None


def one_run(tmp: Path, env: dict, keys: Path, spec, sim_rate: float) -> dict:
    """One launch (under the flood ``spec`` if not ``None``): verdict, wall s, coordinator CPU s and share,
    VmHWM MiB, the flooder's rates."""
    run_dir = Path(tempfile.mkdtemp(dir=tmp, prefix="run-"))
    flood_lines, lines, flooder = [], [], None
    if spec is not None:
        (run_dir / "flood.json").write_text(json.dumps(spec))
        flooder = subprocess.Popen([sys.executable, str(KIT / "flooder.py"), str(run_dir / "flood.json"),
                                    "--ros-args", "-r", "__node:=flooder"], env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, cwd=str(ROOT))
        _pump(flooder, flood_lines)
    t0 = time.monotonic()
    launch = subprocess.Popen([sys.executable, "-m", "agrefine_ros.launcher",
                               str(ROOT / "config" / "building8.launch.yaml"),
                               f"keystore:={keys}", f"rate:={sim_rate!r}", "--run-dir", str(run_dir / "run")],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=str(ROOT))
    pump = _pump(launch, lines)
    pid, started, last = None, None, None
    while launch.poll() is None and time.monotonic() - t0 < 300:
        if pid is None:
            m = next((re.search(r"\[launch\] started coordinator \(pid (\d+)\)", x) for x in list(lines)
                      if "started coordinator" in x), None)
            if m:
                pid, started = int(m.group(1)), time.monotonic()
        if pid is not None:
            sample = _proc_sample(pid)
            if sample is not None:
                last = (sample, time.monotonic())
        time.sleep(0.05)
    if launch.poll() is None:
        launch.kill()
    status = launch.wait()
    wall = time.monotonic() - t0
    pump.join(5)
    rates = {}
    if flooder is not None:
        flooder.send_signal(signal.SIGTERM)
        try:
            flooder.wait(20)
        except subprocess.TimeoutExpired:
            flooder.kill()
        for x in flood_lines:
            m = re.match(r"sent (\S+) (\d+) in ([\d.]+) s", x)
            if m:
                rates[m.group(1)] = int(m.group(2)) / max(float(m.group(3)), 1e-9)
    try:
        final = json.loads((run_dir / "run" / "summary.json").read_text())["final"]["final"]
    except (OSError, ValueError, KeyError, TypeError):
        final = "none"
    (cpu, hwm), at = last if last else ((float("nan"), 0), started or t0)
    life = max(at - (started or t0), 1e-9)
    shutil.rmtree(run_dir, ignore_errors=True)
    return {"status": status, "final": final, "wall": wall, "cpu": cpu, "share": cpu / life, "hwm": hwm / 1024,
            "rates": rates}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="runs without and with the flood")
    ap.add_argument("--rate", type=float, default=1000.0, help="messages per second on each flooded topic")
    ap.add_argument("--sim-rate", type=float, default=7200.0, help="the simulator's sim s per wall s")
    ap.add_argument("--quick", action="store_true", help="one run each")
    args = ap.parse_args(argv)
    if args.quick:
        args.runs = 1
    if os.geteuid() != 0:
        print("flood.py needs root (unshare(CLONE_NEWNET) for the private network namespace)")
        return 1
    from agrefine_ros.testbed.netns import isolate_network
    ns = isolate_network()
    sys.path.insert(0, str(KIT))
    from flooder import flood_spec
    from agrefine.problem import load_problem
    from agrefine.trust.signing import init_keystore, keystore_principals
    print_machine()
    tmp = Path(tempfile.mkdtemp(prefix="agrefine_flood_"))
    problem = load_problem(ROOT / "config" / "building8.yaml")
    keys = init_keystore(tmp / "ks", keystore_principals([s.name for s in problem.subsystems]))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(random.randint(60, 99)),
               PYTHONUNBUFFERED="1")
    spec = flood_spec(keys, problem, args.rate)
    print(f"network namespace {ns}, domain {env['ROS_DOMAIN_ID']}; flood {args.rate:g} msg/s on each of "
          f"{', '.join(t['topic'] for t in spec['topics'])} ({len(spec['topics'][0]['messages'])} distinct messages "
          f"each); {args.runs} run(s) without and with it, sim rate {args.sim_rate:g}")
    print(f"\n{'flood':>5} {'verdict':>9} {'exit':>4} {'wall s':>6} {'coord CPU s':>11} {'CPU share':>9} "
          f"{'VmHWM MiB':>9}  flooder msg/s (state, input, S3 controller)")
    rows = {False: [], True: []}
    try:
        for flooded in (False, True):
            for _ in range(args.runs):
                row = one_run(tmp, env, keys, spec if flooded else None, args.sim_rate)
                rows[flooded].append(row)
                rates = ", ".join(f"{row['rates'].get(k, 0):.0f}" for k in (
                    "/plant/state/signed", "/plant/input/signed", "/agrefine/S3/controller")) if flooded else "-"
                print(f"{'yes' if flooded else 'no':>5} {row['final']:>9} {row['status']:>4} {row['wall']:6.2f} "
                      f"{row['cpu']:11.2f} {100 * row['share']:8.0f}% {row['hwm']:9.1f}  {rates}", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    for flooded, label in ((False, "without"), (True, "under the flood")):
        r = rows[flooded]
        print(f"{label}: {sum(x['final'] == 'satisfied' for x in r)}/{len(r)} satisfied; median wall "
              f"{statistics.median(x['wall'] for x in r):.2f} s, "
              f"coordinator CPU {statistics.median(x['cpu'] for x in r):.2f} s "
              f"({100 * statistics.median(x['share'] for x in r):.0f}% of a core), VmHWM "
              f"{statistics.median(x['hwm'] for x in r):.1f} MiB")
    return 0 if all(x["final"] == "satisfied" for r in rows.values() for x in r) else 1


if __name__ == "__main__":
    raise SystemExit(main())
