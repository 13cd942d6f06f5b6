"""The services a user reaches for (issue 17 §3) and /clock for a default subscriber.

A lasso plan (config/building8_comfort.yaml, run until stopped) in this session's private network
namespace: ``agrefine service input`` asks the coordinator's composed controller and a subsystem's
local one, ``agrefine service status`` a subsystem's status and valid sets; each answer is compared
with the same controllers composed here from an in-process solve. A plain rclpy subscription with the
default QoS (reliable, volatile, depth 10) receives /clock."""
import json
import signal
import time
from pathlib import Path

from agrefine import wire
from agrefine.composition import ComposedController
from agrefine.control_query import control_input
from agrefine.problem import load_problem
from agrefine.solve import solve_problem

REPO = Path(__file__).resolve().parents[2]
COMFORT = REPO / "config" / "building8_comfort.yaml"
LAUNCH = REPO / "config" / "building8.launch.yaml"
RATE = "3600.0"  # τ = 1800 s in 0.5 s of wall time: the run lasts while the services are asked

DEFAULT_CLOCK_SUBSCRIBER = """
import sys, rclpy
from rosgraph_msgs.msg import Clock
rclpy.init()
node = rclpy.create_node("default_clock_listener")
got = []
node.create_subscription(Clock, "/clock", got.append, 10)  # the default QoS: reliable, volatile
for _ in range(100):
    rclpy.spin_once(node, timeout_sec=0.1)
    if got:
        print("clock", got[0].clock.sec)
        break
sys.exit(0 if got else 1)
"""


def _service(procs, *args):
    proc = procs.python("-m", "agrefine.cli", "service", *args, "--json", "--timeout", "20")
    rc = proc.wait(60)
    return rc, (json.loads(proc.stdout.strip().splitlines()[-1]) if proc.stdout.strip() else None), proc


def _composed():
    return ComposedController(solve_problem(load_problem(COMFORT))["controllers"])


def test_the_services_answer_with_the_controllers_and_the_status(procs, tmp_path):
    run_dir = tmp_path / "run"
    launch = procs.python("-m", "agrefine_ros.launcher", str(LAUNCH), f"problem:={COMFORT}", f"rate:={RATE}",
                          "plot:=false", "--run-dir", str(run_dir))  # the plot is test_system's
    deadline = time.monotonic() + 90
    while not (run_dir / wire.SUMMARY_FILE).is_file():  # written after the first step: composed
        assert launch.popen.poll() is None and time.monotonic() < deadline, launch.stderr[-3000:]
        time.sleep(0.2)
    composed = _composed()
    region, _ = composed.guaranteed_region()
    x = ((region.lo[0] + region.hi[0]) / 2).tolist()
    expected = control_input(composed, x, 0)
    assert expected.valid

    rc, doc, proc = _service(procs, "input", "--state", *map(str, x), "--step", "0")
    assert rc == 0, proc.stderr
    assert doc["valid"] and list(doc["input"]) == expected.inputs and list(doc["input"].values()) == expected.input

    cycle = composed.plan.cycle_start  # the first cycle position: [20, 22] °C in every room
    x7 = [21.0] * len(x)
    rc, doc, _ = _service(procs, "input", "--state", *map(str, x7), "--step", str(cycle + 1000))
    answer = control_input(composed, x7, cycle + 1000)
    assert rc == (0 if answer.valid else 1) and doc["valid"] == answer.valid and doc["position"] == answer.position

    rc, doc, _ = _service(procs, "input", "--state", *["35.0"] * len(x), "--step", "0")
    assert rc == 1 and not doc["valid"] and doc["reason"].startswith("outside the guaranteed region")
    rc, doc, _ = _service(procs, "input", "--state", "21.0", "--step", "0")
    assert rc == 1 and "the problem has 8 states" in doc["reason"]

    s1 = next(c for c in composed.controllers if c.name == "S1")
    rc, doc, _ = _service(procs, "input", "--subsystem", "S1", "--state", *map(str, x), "--step", "0")
    local = control_input(s1, x, 0)
    assert rc == 0 and list(doc["input"]) == local.inputs and list(doc["input"].values()) == local.input

    rc, doc, _ = _service(procs, "status", "S2", "--valid-sets")
    assert rc == 0 and doc["subsystem"] == "S2" and doc["status"] == "solved" and doc["evaluations"] > 0
    assert doc["problem_hash"] == load_problem(COMFORT).hash
    sets = wire.decode_valid_sets(doc["valid_sets"])
    s2 = next(c for c in composed.controllers if c.name == "S2")
    assert [len(step.valid) for step in sets.steps] == [int(s2.valid_mask(k).sum()) for k in range(len(s2.steps))]

    clock = procs.python("-c", DEFAULT_CLOCK_SUBSCRIBER)
    assert clock.wait(30) == 0, clock.stderr
    assert clock.stdout.startswith("clock ")

    launch.signal(signal.SIGINT)
    assert launch.wait(60) == 130, launch.stdout[-3000:]  # a launch stopped by a signal, as ever
    assert "[launch] coordinator (on_exit: shutdown) exited with status 0 when stopped" in launch.stdout
