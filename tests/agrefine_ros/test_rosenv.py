"""Tests for agrefine_ros.rosenv: child environments, node start-up and signals."""

import os
import signal
from pathlib import Path

import pytest

from agrefine_ros.rosenv import FASTDDS_PROFILE, ros_environment


def test_ros_environment_defaults_and_overrides():
    env = ros_environment({"PATH": "/bin"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == FASTDDS_PROFILE
    assert Path(FASTDDS_PROFILE).is_file() and "leaseAnnouncement" in Path(FASTDDS_PROFILE).read_text()
    assert env["PYTHONUNBUFFERED"] == "1" and env["PATH"] == "/bin"
    user = ros_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                            "FASTRTPS_DEFAULT_PROFILES_FILE": "/x.xml"})
    assert user["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert user["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/x.xml"
    base = {"A": "1"}
    ros_environment(base)
    assert base == {"A": "1"}  # not modified


def test_bootstrap_flag_dropped_without_library_path():
    env = ros_environment({"_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1"})
    assert "_ROS_WHEELS_BOOTSTRAP_COMPLETE" not in env
    kept = ros_environment(dict(os.environ))
    assert kept.get("_ROS_WHEELS_BOOTSTRAP_COMPLETE") == os.environ.get("_ROS_WHEELS_BOOTSTRAP_COMPLETE")


def test_child_with_sanitised_env_still_imports_rclpy(procs):
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"),
           "_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1", "ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"]}
    p = procs.python("-c", "import os, rclpy; print('ok', os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'])",
                     env=env)
    assert p.wait(30) == 0, p.stderr
    assert p.stdout == "ok LOCALHOST"


NODE = """
import sys, rclpy
from agrefine_ros.rosenv import init_node_process, spin_until
stop = init_node_process()
node = rclpy.create_node("waiter")
calls = []
assert spin_until(node, lambda: len(calls) > 2 or calls.append(1), 5.0, stop)
assert not spin_until(node, lambda: False, 0.2, stop)
print("ready", flush=True)
spin_until(node, lambda: False, None, stop)
print("stopped by", stop.signum, flush=True)
node.destroy_node(); rclpy.try_shutdown()
sys.exit(stop.exit_code())
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_init_node_process_stops_on_signal(procs, sig):
    p = procs.python("-c", NODE)
    p.wait_for_line("^ready$", 20)
    p.signal(sig)
    assert p.wait(10) == 128 + sig
    assert f"stopped by {int(sig)}" in p.stdout


QUICK_NODE = """
import atexit, io, sys, rclpy
from rclpy.node import Node
from agrefine_ros.params import Param
from agrefine_ros.rosenv import run_node
atexit.register(lambda: print("atexit ran", file=sys.stderr, flush=True))
sys.stdout = io.TextIOWrapper(open(1, "wb", closefd=False), line_buffering=False)

class Quick(Node):
    def __init__(self):
        super().__init__("quick")
        if self.declare_parameter("fail", False).value:
            raise ValueError("parameter 'fail': refused")
        sys.stdout.write(f"sim time {self.get_parameter('use_sim_time').value}; ")

def run(node, stop):
    sys.stdout.write("buffered, not flushed")
    return 3

run_node(Quick, None, "quick", "Quick node: exits 3.", (Param("fail", False, "fail at start"),), run,
         sim_time="--sim" in sys.argv)
print("run_node returned", file=sys.stderr, flush=True)
"""


@pytest.mark.parametrize("args, sim_time", [([], False), (["--sim"], True),
                                            (["--sim", "--ros-args", "-p", "use_sim_time:=false"], False),
                                            (["--sim", "--ros-args", "-p", "quick:use_sim_time:=false"], False)])
def test_run_node_ends_a_node_process_at_once_with_its_status_and_output(procs, args, sim_time):
    # The process ends inside run_node: no "run_node returned", no interpreter exit (atexit),
    # and what the node left in Python's buffers is written; use_sim_time defaults to true
    # with sim_time unless the command line sets it (also as the launcher's NODE:NAME rule).
    p = procs.python("-c", QUICK_NODE, *args)
    assert p.wait(30) == 3, p.stderr
    assert p.stdout == f"sim time {sim_time}; buffered, not flushed"
    assert "run_node returned" not in p.stderr and "atexit ran" not in p.stderr


def test_run_node_help_and_a_bad_parameter(procs):
    p = procs.python("-c", QUICK_NODE, "--help")
    assert p.wait(30) == 0 and "run_node returned" in p.stderr  # --help: returns, no node process
    assert p.stdout.startswith("usage: quick_node [--ros-args") and "Quick node: exits 3." in p.stdout
    assert "  fail  bool  false" in p.stdout
    p = procs.python("-c", QUICK_NODE, "--ros-args", "-p", "fail:=true")
    assert p.wait(30) == 2
    assert p.stderr.strip().splitlines() == ["quick: error: parameter 'fail': refused"]


STUCK_CLEANUP = """
import threading, time
from agrefine_ros.rosenv import exit_watchdog
exit_watchdog(4, 0.5)
threading.Event().wait(60)  # a clean-up that never returns (a peer that never acknowledges)
"""


def test_exit_watchdog_ends_a_stuck_clean_up_with_the_status():
    import subprocess
    import sys
    import time

    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", STUCK_CLEANUP], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 4 and time.monotonic() - t0 < 20
    assert "exit forced after 0.5 s of clean-up" in proc.stderr


STUCK_IN_C = """
from agrefine_ros.rosenv import exit_watchdog
exit_watchdog(5, 0.5)
sum(range(10 ** 13))  # C code that holds the GIL for hours: the watchdog's Python thread never runs
"""


def test_exit_watchdog_ends_a_clean_up_stuck_in_c_holding_the_gil_with_the_status():
    """As a node spinning in rclpy's node destruction: the backstop, a timer of libc's, ends it."""
    import subprocess
    import sys
    import time

    from agrefine_ros.rosenv import BACKSTOP_SECONDS

    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", STUCK_IN_C], capture_output=True, text=True, timeout=60)
    took = time.monotonic() - t0
    assert proc.returncode == 5 and 0.5 + BACKSTOP_SECONDS <= took < 30, (proc.returncode, took, proc.stderr)
    assert "exit forced" not in proc.stderr  # the Python thread never got the GIL


def test_drain_keeps_to_its_budget_when_nobody_acknowledges(procs):
    """A coordinator-like node whose publishers' subscriber never reads: drain returns
    within its budget (3 s), never one wait per publisher."""
    p = procs.python("-c", DRAIN_NODE)
    assert p.wait(60) == 0, p.stderr
    seconds = float(p.stdout.strip().splitlines()[-1])
    assert seconds <= 3.5, seconds


DRAIN_NODE = """
import time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
from std_msgs.msg import String
from agrefine_ros.rosenv import drain, init_node_process

class Status:
    def __init__(self, node):
        self.pub = node.create_publisher(String, "status", 10)
    def publish(self):
        self.pub.publish(String(data="s"))

init_node_process([])
node = rclpy.create_node("drainer")
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
pubs = [node.create_publisher(String, f"t{i}", qos) for i in range(6)]
t0 = time.monotonic()
drain(node, pubs[0], Status(node), pubs[1:], None)
print(f"{time.monotonic() - t0:.2f}")
node.destroy_node()
rclpy.try_shutdown()
"""
