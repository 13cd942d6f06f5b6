"""``agrefine service``: ask a running graph's services without ros2cli (rclpy only).

CLI (``argv`` starts after the word ``service``)::

    service input --state X [X ...] [--step K] [--subsystem S] [--namespace NS] [--timeout T] [--json]
    service status SUBSYSTEM [--valid-sets] [--namespace NS] [--timeout T] [--json]

``input`` calls ``agrefine/coordinator/control_input`` (the composed controller ``C_c^X(x, k)``;
with ``--subsystem S``: ``agrefine/S/control_input``, the local ``C_i``) with the state ``X`` (one
value per state of the problem, in its order) and plan step ``K`` (default 0) and prints the input
(``u1=… u2=…``, exit 0) or why there is none (exit 1). ``status`` calls ``agrefine/S/status`` and
prints the subsystem's status, evaluations and refinements (and with ``--valid-sets`` its valid sets,
as ``agrefine topic echo`` prints them). ``--json``: the response as one JSON object. Exit 1 also when
no such service answers within ``--timeout`` seconds (default 5), 2 for a bad command line or when
``agrefine_interfaces`` is not installed.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Optional, Sequence

import rclpy

from agrefine import wire
from agrefine.io.bounded import loads_json

from .rosenv import init_node_process, spin_until
from .services import service_types
from .topic_tool import summarize_valid_sets

__all__ = ["service_main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="agrefine service", description="Ask the agrefine graph's services.")
    sub = p.add_subparsers(dest="command", required=True)
    ip = sub.add_parser("input", help="the input a controller applies at a state and plan step")
    ip.add_argument("--state", type=float, nargs="+", required=True, metavar="X",
                    help="the state, one value per state of the problem, in its order")
    ip.add_argument("--step", type=int, default=0, metavar="K", help="plan step k (default 0)")
    ip.add_argument("--subsystem", metavar="S", help="ask subsystem S's local controller (default: the composed)")
    sp = sub.add_parser("status", help="a subsystem's status and valid sets")
    sp.add_argument("subsystem", metavar="SUBSYSTEM")
    sp.add_argument("--valid-sets", action="store_true", help="also print its valid sets")
    for q in (ip, sp):
        q.add_argument("--namespace", default="/", metavar="NS", help="the graph's namespace (default /)")
        q.add_argument("--timeout", type=float, default=5.0, metavar="T",
                       help="seconds to wait for the service and its answer (default 5)")
        q.add_argument("--json", action="store_true", help="print the response as JSON")
    return p


def _call(node: Any, kind: Any, name: str, request: Any, timeout: float, stop: Any) -> Optional[Any]:
    """The response of service ``name``, or ``None`` if none answered within ``timeout`` s."""
    client = node.create_client(kind, name)
    deadline = time.monotonic() + timeout
    if not spin_until(node, client.service_is_ready, timeout, stop):
        return None
    future = client.call_async(request)
    spin_until(node, future.done, max(0.0, deadline - time.monotonic()), stop)
    return future.result() if future.done() else None


def service_main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI entry: ``service_main(["status", "S1"])``; returns the exit status."""
    opts = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    types = service_types()
    if types is None:
        print("agrefine: error: agrefine_interfaces is not installed (./run setup builds it)", file=sys.stderr)
        return 2
    ns = "/" + opts.namespace.strip("/") if opts.namespace.strip("/") else ""
    stop = init_node_process(["service_tool"])
    node = rclpy.create_node(f"agrefine_service_{int(time.time() * 1000) % 10**9}", start_parameter_services=False)
    try:
        if opts.command == "input":
            name = wire.control_input_service(opts.subsystem) if opts.subsystem else wire.COORDINATOR_CONTROL_SERVICE
            request = types.ControlInput.Request(step=opts.step, state=list(opts.state))
            response = _call(node, types.ControlInput, f"{ns}/{name}", request, opts.timeout, stop)
        else:
            name = wire.subsystem_status_service(opts.subsystem)
            response = _call(node, types.SubsystemStatus, f"{ns}/{name}", types.SubsystemStatus.Request(),
                             opts.timeout, stop)
        if response is None:
            print(f"agrefine: error: no answer from {ns}/{name} within {opts.timeout:g} s", file=sys.stderr)
            return 1
        return _show(opts, response)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _show(opts: argparse.Namespace, response: Any) -> int:
    if opts.command == "input":
        doc = {"valid": bool(response.valid), "input": dict(zip(response.inputs, map(float, response.input))),
               "position": int(response.position), "reason": response.reason}
        if opts.json:
            print(json.dumps(doc))
        elif doc["valid"]:
            print(" ".join(f"{k}={v:g}" for k, v in doc["input"].items())
                  + f"  (step {opts.step}, plan position {doc['position']})")
        else:
            print(f"no input: {doc['reason']}")
        return 0 if doc["valid"] else 1
    doc = {"subsystem": response.subsystem, "status": response.status, "reason": response.reason,
           "problem_hash": response.problem_hash, "evaluations": int(response.evaluations),
           "refinements": int(response.refinements), "seconds": float(response.seconds)}
    valid_sets = loads_json(response.valid_sets) if response.valid_sets else None
    if opts.json:
        print(json.dumps({**doc, "valid_sets": valid_sets if opts.valid_sets else None}))
        return 0
    print(f"{doc['subsystem']}: {doc['status']}{' (' + doc['reason'] + ')' if doc['reason'] else ''}, "
          f"{doc['evaluations']} evaluations, {doc['refinements']} refinements, {doc['seconds']:g} s "
          f"(problem {doc['problem_hash'][:12]})")
    if opts.valid_sets:
        print(summarize_valid_sets(valid_sets) if valid_sets else "no valid sets yet")
    return 0
