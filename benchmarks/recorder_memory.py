"""The recorder's memory under a flooding publisher (issue 8 §2: 206 MB in 60 s, growing).

In a private network namespace (``agrefine_ros.testbed.netns.isolate_network()``, needs
root; ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a random ``ROS_DOMAIN_ID``) this script
starts ``recorder_node`` (its defaults: ``KEEP_LAST`` 1000 per topic, a chunk flushed every
2 s; ``max_bytes`` raised to ``--max-bytes`` so that the cap does not end the recording
early) and one flooding publisher: ``std_msgs/String`` of ``--size`` bytes (10 000) on
``/flood``, RELIABLE ``KEEP_LAST`` 1000, at ``--rate`` Hz (1000) or as fast as one Python
process can (it publishes in bursts to keep up with the target rate). With ``--graph`` the
building8 launch (five subsystems, coordinator, simulator at ``rate:=120``) runs alongside,
so the recorder also records the normal loop topics.

Every 5 s it prints the recorder's ``VmRSS`` and ``VmHWM`` (peak RSS, from
``/proc/PID/status``), the bag file's size and the messages published so far; at the end
(``--duration`` s, 60) the peak, the growth of RSS over the last half of the run, the
messages recorded (the recorder's closing log line) against those published, and the bag
size. The recorder and the publisher are stopped with SIGTERM by PID (SIGKILL after 20 s).

Usage: ``sudo python benchmarks/recorder_memory.py [--duration 60] [--rate 1000]
[--size 10000] [--graph] [--quick]`` (``--quick``: 15 s).
"""
from __future__ import annotations

import argparse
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

from _common import ROOT, print_machine

__all__ = ["FLOODER", "main", "vm_kib"]

#: The flooding publisher (run with ``python -c``): argv = rate, size.
FLOODER = """
import sys, time
from agrefine_ros.rosenv import init_node_process
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from std_msgs.msg import String
stop = init_node_process([])
node = rclpy.create_node("flooder")
pub = node.create_publisher(String, "/flood", QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                                          reliability=ReliabilityPolicy.RELIABLE))
rate, size = float(sys.argv[1]), int(sys.argv[2])
deadline = time.monotonic() + 20
while pub.get_subscription_count() == 0 and time.monotonic() < deadline and not stop.is_set():
    rclpy.spin_once(node, timeout_sec=0.05)
print("flooder matched", flush=True)
body, sent, t0, last = "x" * (size - 12), 0, time.monotonic(), 0.0
while not stop.is_set():
    due = int((time.monotonic() - t0) * rate)
    while sent < due and not stop.is_set():
        pub.publish(String(data=f"{sent:011d} " + body))
        sent += 1
    now = time.monotonic()
    if now - last >= 1.0:
        print(f"flooder sent {sent}", flush=True)
        last = now
    time.sleep(0.001)
print(f"flooder sent {sent}", flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def vm_kib(pid: int, key: str) -> int:
    """``key`` (``VmRSS``, ``VmHWM``) of ``/proc/pid/status`` in KiB (0 if gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _pump(proc: subprocess.Popen, lines: list) -> threading.Thread:
    def run():
        for raw in iter(proc.stdout.readline, b""):
            lines.append(raw.decode("utf-8", "replace").rstrip())
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            return proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.wait()


def _last(lines: list, pattern: str):
    for line in reversed(lines):
        m = re.search(pattern, line)
        if m:
            return m
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of flooding")
    ap.add_argument("--rate", type=float, default=1000.0, help="messages per second (target)")
    ap.add_argument("--size", type=int, default=10_000, help="bytes per message")
    ap.add_argument("--max-bytes", type=int, default=4 * 2**30, help="the recorder's max_bytes")
    ap.add_argument("--graph", action="store_true", help="run the building8 launch alongside")
    ap.add_argument("--quick", action="store_true", help="15 s")
    args = ap.parse_args(argv)
    if args.quick:
        args.duration = 15.0
    if os.geteuid() != 0:
        print("recorder_memory.py needs root (unshare(CLONE_NEWNET) for the private network namespace)")
        return 1
    from agrefine_ros.testbed.netns import isolate_network
    ns = isolate_network()
    print_machine()
    tmp = Path(tempfile.mkdtemp(prefix="agrefine_recorder_memory_"))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(random.randint(60, 99)),
               PYTHONUNBUFFERED="1", AGREFINE_RUN_DIR=str(tmp / "run"))
    (tmp / "run").mkdir()
    print(f"network namespace {ns}, domain {env['ROS_DOMAIN_ID']}, work dir {tmp}; flood {args.size} B at "
          f"{args.rate:g} Hz for {args.duration:g} s{', with the building8 graph' if args.graph else ''}")
    rec_lines, flood_lines, graph_lines = [], [], []
    rec = subprocess.Popen([sys.executable, "-m", "agrefine_ros.recorder_node", "--ros-args",
                            "-p", f"max_bytes:={args.max_bytes}", "--log-level", "recorder:=debug"],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=str(ROOT))
    threads = [_pump(rec, rec_lines)]
    procs = [rec]
    if args.graph:
        graph = subprocess.Popen([sys.executable, "-m", "agrefine_ros.launcher", str(ROOT / "config" /
                                  "building8.launch.yaml"), "rate:=120.0", "--run-dir", str(tmp / "graph")],
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=str(ROOT))
        threads.append(_pump(graph, graph_lines))
        procs.append(graph)
    flooder = subprocess.Popen([sys.executable, "-c", FLOODER, str(args.rate), str(args.size)], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=str(ROOT))
    threads.append(_pump(flooder, flood_lines))
    procs.append(flooder)
    bag = tmp / "run" / "bag" / "bag.mcap"
    try:
        deadline = time.monotonic() + 30
        while not any("flooder matched" in x for x in flood_lines) and time.monotonic() < deadline:
            time.sleep(0.1)
        if not any("flooder matched" in x for x in flood_lines):
            print("the flooder never matched the recorder:\n" + "\n".join(rec_lines[-20:] + flood_lines[-20:]))
            return 1
        rss_at, t0 = {}, time.monotonic()
        print(f"\n{'t s':>5} {'VmRSS MiB':>9} {'VmHWM MiB':>9} {'bag MiB':>8} {'published':>9}")
        next_print = 5.0
        while (t := time.monotonic() - t0) < args.duration:
            if rec.poll() is not None:
                print(f"the recorder exited with status {rec.returncode}:\n" + "\n".join(rec_lines[-20:]))
                return 1
            rss_at[round(t, 1)] = vm_kib(rec.pid, "VmRSS")
            if t >= next_print:
                sent = _last(flood_lines, r"flooder sent (\d+)")
                size = bag.stat().st_size if bag.exists() else 0
                print(f"{t:5.0f} {vm_kib(rec.pid, 'VmRSS') / 1024:9.1f} {vm_kib(rec.pid, 'VmHWM') / 1024:9.1f} "
                      f"{size / 2**20:8.1f} {sent.group(1) if sent else 0:>9}", flush=True)
                next_print += 5.0
            time.sleep(0.1)
        hwm = vm_kib(rec.pid, "VmHWM")
        half = [v for k, v in rss_at.items() if k >= args.duration / 2]
        first_half = [v for k, v in rss_at.items() if k < args.duration / 2]
    finally:
        statuses = [_stop(p) for p in reversed(procs)]
        for t in threads:
            t.join(5)
    sent = _last(flood_lines, r"flooder sent (\d+)")
    closed = _last(rec_lines, r"closed .*: (\d+) messages on (\d+) topics")
    print(f"\npeak RSS of the recorder (VmHWM): {hwm / 1024:.1f} MiB after {args.duration:g} s; VmRSS max in the "
          f"first half {max(first_half) / 1024:.1f} MiB, in the second half {max(half) / 1024:.1f} MiB "
          f"(growth {(max(half) - max(first_half)) / 1024:+.1f} MiB)")
    from rosbags.rosbag2 import Reader
    with Reader(bag.parent) as reader:  # the counts of metadata.yaml
        flood = sum(c.msgcount for c in reader.connections if c.topic == "/flood")
    print(f"published {sent.group(1) if sent else '?'} messages of {args.size} B "
          f"({int(sent.group(1)) / args.duration if sent else 0:.0f}/s); recorded {flood} of them "
          f"({closed.group(1) if closed else '?'} messages on {closed.group(2) if closed else '?'} topics); "
          f"bag {bag.stat().st_size / 2**20:.1f} MiB; exit statuses {statuses[::-1]} "
          f"(recorder, {'graph, ' if args.graph else ''}flooder)")
    if args.graph:
        verdict = _last(graph_lines, r"final verdict.*")
        print(f"graph: {verdict.group(0) if verdict else 'no final verdict'}")
    import shutil
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
