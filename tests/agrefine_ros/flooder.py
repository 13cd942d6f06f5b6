"""A flood of invalid messages for the trust tests: ``python flooder.py SPEC.json --ros-args ...``.

``SPEC.json`` is ``{"seconds": wall s (0: until SIGTERM), "topics": [{"topic", "rate": msg/s,
"messages": [std_msgs/String texts]}]}``. One RELIABLE + TRANSIENT_LOCAL publisher per topic,
depth 100 (a latched burst for every late joiner, the worst case for a KEEP_LAST 1 reader),
each sending its ``messages`` round-robin at its ``rate`` (paced on the wall clock, in bursts of
what is due, so the average holds on a busy machine). Prints ``flooding`` once every topic has a
subscriber (or after 20 s), ``sent <topic> <n> in <s> s (<rate>/s)`` per topic every 5 s and at
the end; stops after ``seconds`` or on SIGTERM.

:func:`invalid_messages` makes what the tests flood with: genuine-looking envelopes of a topic,
each with a distinct payload and a broken signature (the most expensive refusal: a signature
check each), envelopes recorded in an earlier run (genuine, of another run), unsigned documents
and text that is no JSON; :func:`flood_spec` the issue's flood of three topics
(``tests/agrefine_ros/test_flood.py``, ``benchmarks/flood.py``).
"""
import json
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from agrefine_ros.rosenv import init_node_process


def invalid_messages(signer, topic, body, count=500, replays=(), unsigned=None):
    """``count`` envelopes for ``topic`` (fully qualified) of ``body`` by ``signer`` (an
    :class:`agrefine.trust.signing.Signer` of another run) each with a distinct payload and the
    signature of another one, then ``replays`` (recorded envelopes) verbatim, ``unsigned`` (a
    document sent as plain JSON) and a line of text."""
    out = []
    for i in range(count):
        a, b = json.loads(signer.sign(topic, body)), json.loads(signer.sign(topic, body))
        a["signature"] = b["signature"]  # valid for b's payload (another seq), not for a's
        out.append(json.dumps(a, separators=(",", ":")))
    out += list(replays)
    if unsigned is not None:
        out.append(json.dumps(unsigned))
    out.append("not a signed envelope")
    return out


OTHER_RUN = "0a" * 16


def flood_spec(keys, problem, rate=1000.0, seconds=0.0):
    """The flood of issue 18 §2: ``rate`` msg/s of invalid messages on each of plant/state/signed,
    plant/input/signed and S3's controller topic, of a building8-like ``problem`` with keystore
    ``keys``: 500 distinct bad-signature envelopes, 20 genuine ones of another run, the unsigned
    document and a line of text per topic."""
    from agrefine import wire
    from agrefine.solve import solve_problem
    from agrefine.trust.signing import COORDINATOR, SIMULATOR, Signer
    state = wire.state_document(0.0, 0, [29.5] * problem.system.n)
    s3 = {r.name: wire.controller_document(r) for r in solve_problem(problem)["results"]}["S3"]
    topics = []
    for topic, principal, body in ((wire.SIGNED_STATE_TOPIC, SIMULATOR, state),
                                   (wire.SIGNED_INPUT_TOPIC, COORDINATOR,
                                    wire.input_document(0, [0.0] * problem.system.p, wire.state_digest(state))),
                                   (wire.controller_topic("S3"), "S3", s3)):
        signer, full = Signer(keys, principal, problem.hash, OTHER_RUN), wire.resolve(topic)
        replays = [signer.sign(full, body) for _ in range(20)]
        topics.append({"topic": topic, "rate": rate, "messages": invalid_messages(signer, full, body, 500, replays,
                                                                                  body)})
    return {"seconds": seconds, "topics": topics}


def main():
    stop = init_node_process()
    node = rclpy.create_node("flooder")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with open(sys.argv[1], encoding="utf-8") as f:
        spec = json.load(f)
    floods = [{"pub": node.create_publisher(String, t["topic"], qos), "rate": float(t["rate"]), "sent": 0,
               "topic": node.resolve_topic_name(t["topic"]), "messages": [String(data=m) for m in t["messages"]]}
              for t in spec["topics"]]
    deadline = time.monotonic() + 20
    while not stop.is_set() and time.monotonic() < deadline and not all(
            f["pub"].get_subscription_count() for f in floods):
        rclpy.spin_once(node, timeout_sec=0.05)
    print("flooding", flush=True)
    t0 = last = time.monotonic()
    seconds = float(spec.get("seconds", 0))

    def report(now):
        for f in floods:
            print(f"sent {f['topic']} {f['sent']} in {now - t0:.1f} s ({f['sent'] / max(now - t0, 1e-9):.0f}/s)",
                  flush=True)

    while not stop.is_set() and not (seconds and time.monotonic() - t0 > seconds):
        now = time.monotonic()
        for f in floods:
            due = int((now - t0) * f["rate"])
            msgs = f["messages"]
            while f["sent"] < due:
                f["pub"].publish(msgs[f["sent"] % len(msgs)])
                f["sent"] += 1
        if now - last >= 5.0:
            report(now)
            last = now
        time.sleep(0.002)
    report(time.monotonic())
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
