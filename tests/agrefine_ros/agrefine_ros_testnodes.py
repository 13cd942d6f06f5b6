"""Tiny ROS 2 nodes used only by the agrefine_ros tests.

They are exposed to the launcher as console scripts of a throw-away distribution
``agrefine_testnodes`` that conftest.py writes into a temporary directory:

* ``talker``   publishes ``"<prefix> i"`` on ``topic`` every ``period`` s, ``count`` times
  (0: forever; reliable, depth ``depth``, transient_local if ``latched``), then idles.
* ``listener`` exits with ``exit_code`` after receiving ``expect`` messages on ``topic``
  (99 if none within ``timeout`` s).
* ``latched``  publishes one std_msgs/String (``data``, or the content of ``data_file``)
  transient_local depth 1, then idles until SIGTERM.
* ``crasher``  exits with ``code`` after ``delay`` s.
* ``stubborn`` ignores SIGTERM (for the SIGKILL escalation).
* ``probe``    prints one JSON line describing its own process (argv, environment, working
  directory, session, parent-death signal, stdio, signal dispositions, threads), then exits 0:
  the launcher's two ways of starting a node must give the same.
* ``clock``    publishes rosgraph_msgs/Clock on ``/clock`` (as the simulator does: best effort)
  every ``period`` wall s, from ``start`` sim s on, ``step`` sim s further each time; prints
  ``clock at T`` when T is the first time published at or past a multiple of ``report`` sim s.

Every node prints a line when it is ready/done so tests can wait for events.
"""

import os
import signal
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from agrefine_ros.rosenv import init_node_process, spin_until

__all__ = ["talker", "listener", "latched", "crasher", "stubborn", "clock", "probe"]


def _qos(depth, latched):
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _param(node, name, default):
    node.declare_parameter(name, default)
    return node.get_parameter(name).value


def talker():
    stop = init_node_process()
    node = rclpy.create_node("talker")
    topic = _param(node, "topic", "chatter")
    count = _param(node, "count", 0)
    period = _param(node, "period", 0.05)
    depth = _param(node, "depth", 100)
    prefix = _param(node, "prefix", "msg")
    pub = node.create_publisher(String, topic, _qos(depth, _param(node, "latched", False)))
    sent = [0]

    def tick():
        if count and sent[0] >= count:
            return
        pub.publish(String(data=f"{prefix} {sent[0]}"))
        sent[0] += 1
        if count and sent[0] == count:
            print(f"talker published {count}", flush=True)

    node.create_timer(period, tick)
    print(f"talker ready run_dir={os.environ.get('AGREFINE_RUN_DIR')}", flush=True)
    spin_until(node, lambda: False, None, stop)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def listener():
    stop = init_node_process()
    node = rclpy.create_node("listener")
    topic = _param(node, "topic", "chatter")
    expect = _param(node, "expect", 3)
    code = _param(node, "exit_code", 0)
    timeout = _param(node, "timeout", 30.0)
    got = []
    node.create_subscription(String, topic, lambda m: got.append(m.data), _qos(100, False))
    print("listener ready", flush=True)
    ok = spin_until(node, lambda: len(got) >= expect, timeout, stop)
    node.destroy_node()
    rclpy.try_shutdown()
    if stop.is_set():
        return 0
    print(f"listener got {len(got)}: {got[:expect]}", flush=True)
    return code if ok else 99


def latched():
    stop = init_node_process()
    node = rclpy.create_node("latched")
    topic = _param(node, "topic", "latched")
    data = _param(node, "data", "hello")
    data_file = _param(node, "data_file", "")
    if data_file:
        with open(data_file, encoding="utf-8") as f:
            data = f.read()
    pub = node.create_publisher(String, topic, _qos(1, True))
    pub.publish(String(data=data))
    print("latched published", flush=True)
    spin_until(node, lambda: False, None, stop)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def crasher():
    stop = init_node_process()
    node = rclpy.create_node("crasher")
    code = _param(node, "code", 3)
    delay = _param(node, "delay", 0.5)
    spin_until(node, lambda: False, delay, stop)
    node.destroy_node()
    rclpy.try_shutdown()
    print(f"crasher exiting with {code}", flush=True)
    return code


def stubborn():
    init_node_process()
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print("stubborn ready", flush=True)
    while True:
        time.sleep(1)


def probe():
    import ctypes
    import json
    import threading

    sig = ctypes.c_int()
    ctypes.CDLL(None).prctl(2, ctypes.byref(sig), 0, 0, 0)  # PR_GET_PDEATHSIG
    print(json.dumps({
        "argv": sys.argv, "cwd": os.getcwd(), "env": dict(os.environ), "pdeathsig": sig.value,
        "session_leader": os.getsid(0) == os.getpid(), "stdin": os.readlink("/proc/self/fd/0"),
        "python_threads": threading.active_count(), "main": sys.modules["__main__"].__name__,
        "signals": {s.name: str(signal.getsignal(s)) for s in (signal.SIGINT, signal.SIGTERM,
                                                               signal.SIGCHLD, signal.SIGPIPE)},
        "blocked": sorted(int(s) for s in signal.pthread_sigmask(signal.SIG_BLOCK, [])),
        "stdout_write_through": sys.stdout.write_through, "stderr_write_through": sys.stderr.write_through,
        "sys_path": sys.path, "ppid": os.getppid()}), flush=True)
    return 0


def clock():
    from rosgraph_msgs.msg import Clock

    from agrefine import wire
    from agrefine_ros.messages import qos_profile
    stop = init_node_process()
    node = rclpy.create_node("clock")
    period, step = _param(node, "period", 0.05), _param(node, "step", 100.0)
    report = _param(node, "report", 1000.0)
    pub = node.create_publisher(Clock, wire.CLOCK_TOPIC, qos_profile(wire.CLOCK_QOS))
    t = [float(_param(node, "start", 0.0))]

    def tick():
        msg = Clock()
        msg.clock.sec = int(t[0])
        msg.clock.nanosec = int((t[0] - int(t[0])) * 1e9)
        pub.publish(msg)
        if t[0] // report > (t[0] - step) // report:
            print(f"clock at {t[0]:g}", flush=True)
        t[0] += step

    node.create_timer(period, tick)
    spin_until(node, lambda: False, None, stop)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(globals()[sys.argv[1]]())
