"""``topic list`` / ``topic echo`` without ros2cli (rclpy only).

CLI (``argv`` starts after the word ``topic``)::

    topic list [-t] [--wait S]
    topic echo TOPIC [--once] [--timeout S] [--raw]

``echo`` discovers the topic's type and its publishers' QoS, waits up to ``--timeout``
seconds (default 5) for a publisher (exit 1 with a clear error if none), subscribes with
matching reliability and durability (``TRANSIENT_LOCAL`` if any publisher is latched, so a
late joiner gets the latched message), and prints each message as YAML-like text followed
by ``---`` (like ``ros2 topic echo``). With ``--once`` it exits 0 after the first message,
or 1 if none arrived within ``--timeout`` seconds of start.

``std_msgs/msg/String`` messages whose ``data`` is a JSON object with a ``"schema"`` that
starts with ``"agrefine."`` are printed readably instead (``--raw`` disables this):
``agrefine.valid_sets/*`` as a per-step summary (:func:`summarize_valid_sets`),
``agrefine.plant_layout/2`` as its arrays' elements and typed topics (:func:`summarize_layout`), other
agrefine schemas as pretty-printed JSON; a signed envelope (:mod:`agrefine.trust.signing`) as
``signed by NAME (signature not checked here):`` and its body so printed.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import time
from typing import Any, Iterable, List, Optional, Sequence

import rclpy
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from agrefine import wire
from agrefine.errors import MessageFormatError
from agrefine.io.bounded import loads_json

from .messages import STATE_MESSAGES, qos_profile
from .rosenv import init_node_process, spin_until

__all__ = [
    "agrefine_summary",
    "format_message",
    "import_message_type",
    "summarize_layout",
    "summarize_valid_sets",
    "topic_main",
]


def import_message_type(name: str) -> Any:
    """Import the message class for ``'pkg/msg/Name'``."""
    parts = name.split("/")
    if len(parts) != 3:
        raise ValueError(f"bad message type name {name!r} (expected pkg/msg/Name)")
    pkg, kind, cls = parts
    return getattr(importlib.import_module(f"{pkg}.{kind}"), cls)


def _num(x: Any) -> str:
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, float) and math.isfinite(x) and x.is_integer():
        return str(int(x))
    return str(x)


def _scalar(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False) if (
            value == "" or value != value.strip() or any(c in value for c in ":#\n'\"{}[],&*!|>%@`")
            or value.lower() in ("true", "false", "null", "yes", "no", "~")) else value
    if isinstance(value, (bytes, bytearray)):
        return "[" + ", ".join(str(b) for b in value) + "]"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bool):
        return str(value).lower()
    return str(value)


def _is_message(value: Any) -> bool:
    return hasattr(value, "get_fields_and_field_types")


def _lines(msg: Any, indent: int) -> Iterable[str]:
    pad = "  " * indent
    fields = msg.get_fields_and_field_types()
    if not fields:
        yield f"{pad}{{}}"
        return
    for name, ftype in fields.items():
        value = getattr(msg, name)
        if ftype == "octet" and isinstance(value, (bytes, bytearray)) and len(value) == 1:
            value = value[0]  # a single byte field: print it as a number
        if _is_message(value):
            yield f"{pad}{name}:"
            yield from _lines(value, indent + 1)
        elif isinstance(value, (list, tuple)) or hasattr(value, "tolist"):  # numpy, array
            items = list(value.tolist() if hasattr(value, "tolist") else value)
            if items and _is_message(items[0]):
                yield f"{pad}{name}:"
                inner = pad + "  "
                for item in items:
                    sub = list(_lines(item, indent + 1))
                    sub[0] = pad + "- " + sub[0][len(inner):]
                    yield from sub
            else:
                yield f"{pad}{name}: [" + ", ".join(_scalar(v) for v in items) + "]"
        else:
            yield f"{pad}{name}: {_scalar(value)}"


def format_message(msg: Any) -> str:
    """YAML-like text of an rclpy message, walking ``get_fields_and_field_types()``."""
    return "\n".join(_lines(msg, 0))


def _box(box: Sequence[Sequence[Any]]) -> str:
    return " x ".join("[" + ", ".join(_num(v) for v in iv) + "]" for iv in box)


def summarize_valid_sets(doc: dict) -> str:
    """Readable summary of a valid-sets document (:func:`agrefine.wire.decode_valid_sets`).

    One header line (subsystem, problem hash prefix, dims), then per step
    ``k=0: 3/4 valid`` and one line per valid box ``[28, 29] x [28, 30] -> u=(-0.5, -0.25)``.
    Raises :class:`agrefine.wire.WireError` if ``doc`` is not one.
    """
    sets = wire.decode_valid_sets(doc)
    out = [f"valid sets of {sets.subsystem} (problem {sets.problem_hash[:12] or '?'}, "
           f"dims {', '.join(sets.dims) or '?'}; {sets.schema})"]
    for step in sets.steps:
        where = f" in {_box(step.cell)}" if step.cell else ""
        out.append(f"k={step.k}: {len(step.valid)}/{step.symbols} valid{where}")
        for box, u in step.valid:
            u_text = "(" + ", ".join(_num(v) for v in u) + ")" if isinstance(u, (list, tuple)) else _num(u)
            out.append(f"  {_box(box)} -> u={u_text}")
    return "\n".join(out)


def summarize_layout(doc: dict) -> str:
    """Readable summary of a plant layout (:func:`agrefine.wire.decode_layout`): the array
    elements with their units, then one line per typed topic with its message type.
    Raises :class:`~agrefine.errors.MessageFormatError` if ``doc`` is not one."""
    layout = wire.decode_layout(doc)

    def fields(names, units):
        return ", ".join(f"{n} [{u}]" if u else n for n, u in zip(names, units))

    out = [f"plant layout (problem {layout.problem_hash[:12] or '?'}; {wire.LAYOUT_SCHEMA})",
           f"{wire.STATE_TOPIC} ({wire.STATE_DIM}): {fields(layout.state_names, layout.state_units)}",
           f"{wire.INPUT_TOPIC} ({wire.INPUT_DIM}): {fields(layout.input_names, layout.input_units)}"]
    for entry in layout.states:
        kind = STATE_MESSAGES[entry["kind"]]
        unit = f" [{entry['unit']}]" if entry["unit"] else ""
        out.append(f"  {entry['topic']}: {kind.__module__.split('.')[0]}/{kind.__name__}{unit}")
    for pose in layout.poses:
        out.append(f"  {pose.topic}: geometry_msgs/PoseStamped in {pose.frame} (x={pose.x}, y={pose.y}, "
                   f"yaw={pose.theta})")
    for command in layout.commands:
        out.append(f"  {command.topic}: geometry_msgs/TwistStamped in {command.frame} (linear.x={command.linear}, "
                   f"angular.z={command.angular})")
    return "\n".join(out)


def agrefine_summary(text: str) -> Optional[str]:
    """Readable form of an agrefine JSON payload, or ``None`` if ``text`` is not one."""
    if not text.lstrip().startswith("{"):
        return None
    try:
        doc = loads_json(text, what="message")
        signed = wire.unverified_envelope(doc)
    except MessageFormatError:
        return None
    if signed is not None:
        body = agrefine_summary(json.dumps(signed.body)) if isinstance(signed.body, dict) else None
        return f"signed by {signed.signer} (signature not checked here):\n" + (
            body if body is not None else json.dumps(signed.body, indent=2, ensure_ascii=False))
    schema = wire.schema_of(doc)
    if schema is None:
        return None
    if schema.split("/")[0] == wire.VALID_SETS_SCHEMA.split("/")[0]:
        try:
            return summarize_valid_sets(doc)
        except wire.WireError:
            pass  # malformed: fall back to pretty JSON
    if schema == wire.LAYOUT_SCHEMA:
        try:
            return summarize_layout(doc)
        except MessageFormatError:
            pass  # malformed: fall back to pretty JSON
    return json.dumps(doc, indent=2, ensure_ascii=False)


def _render(msg: Any, raw: bool) -> str:
    if not raw and type(msg).__name__ == "String" and type(msg).__module__.startswith("std_msgs"):
        summary = agrefine_summary(msg.data)
        if summary is not None:
            return summary
    return format_message(msg)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="agrefine topic", description="Inspect ROS 2 topics.")
    sub = p.add_subparsers(dest="command", required=True)
    lp = sub.add_parser("list", help="list topics")
    lp.add_argument("-t", "--show-types", action="store_true", help="also print the types")
    lp.add_argument("--wait", type=float, default=1.0,
                    help="seconds to let discovery run before listing (default 1)")
    ep = sub.add_parser("echo", help="print messages of a topic")
    ep.add_argument("topic")
    ep.add_argument("--once", action="store_true", help="exit after the first message")
    ep.add_argument("--timeout", type=float, default=5.0,
                    help="seconds to wait for a publisher (and, with --once, a message)")
    ep.add_argument("--raw", action="store_true", help="no agrefine JSON summaries")
    return p


def _wait_publishers(node: Any, topic: str, deadline: float, stop: Any) -> List[Any]:
    found: List[Any] = []

    def ready() -> bool:
        found[:] = node.get_publishers_info_by_topic(topic)
        return bool(found)

    spin_until(node, ready, max(0.0, deadline - time.monotonic()), stop)
    return found


def topic_main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI entry: ``topic_main(["echo", "/x", "--once"])``; returns the exit status."""
    opts = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    stop = init_node_process(["topic_tool"])
    node = rclpy.create_node(f"agrefine_topic_{int(time.time() * 1000) % 10**9}",
                             start_parameter_services=False)
    try:
        if opts.command == "list":
            spin_until(node, lambda: False, opts.wait, stop)
            for name, types in sorted(node.get_topic_names_and_types()):
                print(f"{name} [{', '.join(types)}]" if opts.show_types else name)
            return stop.exit_code(0)
        return _echo(node, opts, stop)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _echo(node: Any, opts: argparse.Namespace, stop: Any) -> int:
    topic = opts.topic if opts.topic.startswith("/") else "/" + opts.topic
    start = time.monotonic()
    deadline = start + opts.timeout
    pubs = _wait_publishers(node, topic, deadline, stop)
    if stop.is_set():
        return stop.exit_code()
    if not pubs:
        print(f"agrefine: error: no publisher on {topic} within {opts.timeout:g} s",
              file=sys.stderr)
        return 1
    types = sorted({p.topic_type for p in pubs})
    if len(types) != 1:
        print(f"agrefine: error: {topic} has several types: {', '.join(types)}", file=sys.stderr)
        return 1
    try:
        msg_type = import_message_type(types[0])
    except (ImportError, AttributeError, ValueError) as exc:
        print(f"agrefine: error: cannot import {types[0]}: {exc}", file=sys.stderr)
        return 1
    latched = any(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
    best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in pubs)
    qos = qos_profile(wire.QosSpec(reliable=not best_effort, transient_local=latched, depth=100))
    received = [0]

    def callback(msg: Any) -> None:
        if opts.once and received[0]:
            return
        received[0] += 1
        sys.stdout.write(_render(msg, opts.raw) + "\n---\n")
        sys.stdout.flush()

    node.create_subscription(msg_type, topic, callback, qos)
    if opts.once:
        ok = spin_until(node, lambda: received[0] > 0, max(0.0, deadline - time.monotonic()), stop)
        if ok:
            return 0
        if stop.is_set():
            return stop.exit_code()
        print(f"agrefine: error: no message on {topic} within {opts.timeout:g} s",
              file=sys.stderr)
        return 1
    spin_until(node, lambda: False, None, stop)
    return stop.exit_code(0)


if __name__ == "__main__":
    sys.exit(topic_main())
