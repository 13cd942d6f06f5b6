"""The testbed's observer: a ROS 2 node on one host that reports what reaches it, as JSON lines.

``python -m agrefine_ros.testbed.observer --expect recorder,S1,... --clock-host h2``

Prints one JSON object per line on stdout, ``t`` being wall-clock seconds (``time.time()``,
the same clock for every host of the testbed):

* ``{"event": "up", "t": …}`` once the node exists;
* ``{"event": "seen", "node": NAME, "t": …}`` the first time node ``NAME`` is in the graph;
* ``{"event": "graph", "t": …}`` once every ``--expect`` node has been seen;
* ``{"event": "state", "k": k, "t": …}`` for every ``plant/state`` message;
* ``{"event": "heard", "host": HOST, "t": …}`` when a message from ``HOST`` arrives after
  ``--quiet`` seconds (0.25) or more without one: ``/diagnostics`` statuses name their host
  (``hardware_id``, the publisher's hostname), ``/clock`` and ``plant/state`` come from
  ``--clock-host`` (the simulator's host).

Runs until SIGINT/SIGTERM (exit 0).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Dict, List, Optional, Sequence

__all__ = ["main"]


def _emit(event: str, **fields) -> None:
    print(json.dumps({"event": event, "t": time.time(), **fields}), flush=True)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the observer (see the module docstring)."""
    p = argparse.ArgumentParser(prog="agrefine_ros.testbed.observer")
    p.add_argument("--expect", default="", help="comma-separated node names")
    p.add_argument("--clock-host", default="", help="host of the /clock and state publisher")
    p.add_argument("--quiet", type=float, default=0.25, help="seconds of silence before 'heard'")
    opts = p.parse_args(argv)

    from ..rosenv import init_node_process, spin_until
    stop = init_node_process([])
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from agrefine import wire

    from ..messages import qos_profile

    expected: List[str] = [n for n in opts.expect.split(",") if n]
    seen: set = set()
    last_heard: Dict[str, float] = {}

    def heard(host: str) -> None:
        now = time.monotonic()
        if now - last_heard.get(host, -1e9) >= opts.quiet:
            _emit("heard", host=host)
        last_heard[host] = now

    node = Node("testbed_observer")
    def on_state(msg: Float64MultiArray) -> None:
        if opts.clock_host:
            heard(opts.clock_host)
        if len(msg.data) > 1:
            _emit("state", k=int(msg.data[1]))

    node.create_subscription(Float64MultiArray, wire.STATE_TOPIC, on_state,
                             qos_profile(wire.STATE_QOS))
    node.create_subscription(DiagnosticArray, wire.DIAGNOSTICS_TOPIC,
                             lambda m: [heard(s.hardware_id) for s in m.status if s.hardware_id],
                             qos_profile(wire.DIAGNOSTICS_QOS))
    if opts.clock_host:
        node.create_subscription(Clock, wire.CLOCK_TOPIC, lambda _m: heard(opts.clock_host),
                                 qos_profile(wire.CLOCK_QOS))

    def check_graph() -> None:
        names = set(node.get_node_names())
        for name in expected:
            if name in names and name not in seen:
                seen.add(name)
                _emit("seen", node=name)
                if len(seen) == len(expected):
                    _emit("graph")

    node.create_timer(0.05, check_graph)
    _emit("up")
    try:
        spin_until(node, lambda: False, timeout=None, stop_flag=stop)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
