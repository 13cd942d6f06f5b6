"""A test publisher for the trust tests: ``python forger.py MESSAGES.json --ros-args ...``.

``MESSAGES.json`` is a list of ``{"topic", "type": "String" | "Float64MultiArray", "data":
text | [floats], "label": (arrays) str, "wait": bool}``. One RELIABLE + TRANSIENT_LOCAL
publisher per topic (depth 100; latched for late joiners); a message with ``"wait"`` is sent
once its topic has a subscriber (≤ 20 s), 0.3 s after the previous one.

A String message may instead give ``"sign": principal`` and ``"body"``: it is signed at send
time, with that principal's key of ``$AGREFINE_KEYSTORE`` (problem ``$AGREFINE_PROBLEM``), into
the run of the graph (the newest verified ``agrefine/coordinator/run`` announcement, or the run
the simulator's ``plant/hello`` names; waited for ≤ 30 s), and signed and sent again when a newer
announcement names another run: what a genuine node would publish (a stand-in for the subsystem
nodes). ``"answer": true`` on an input body sets its
``"state"`` to the digest of the newest verified state; ``"sign_topic"`` signs for another
topic than the one it is published on. ``"delay": s`` waits that long before the message.

Prints ``forged N`` when all are sent, then idles until SIGTERM.
"""
import json
import os
import sys

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from agrefine import wire
from agrefine.problem import load_problem
from agrefine.trust.signing import ANY_RUN, COORDINATOR, SIMULATOR, Signer, Verifier
from agrefine_ros.rosenv import init_node_process, spin_until


def main():
    stop = init_node_process()
    node = rclpy.create_node("forger")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with open(sys.argv[1], encoding="utf-8") as f:
        messages = json.load(f)
    pubs = {}
    for m in messages:
        kind = String if m["type"] == "String" else Float64MultiArray
        pubs.setdefault(m["topic"], node.create_publisher(kind, m["topic"], qos))
    seen, signers = {"run": None, "state": None}, {}
    if any("sign" in m for m in messages):
        problem = load_problem(os.environ["AGREFINE_PROBLEM"])
        keystore, verifier = os.environ["AGREFINE_KEYSTORE"], Verifier(os.environ["AGREFINE_KEYSTORE"], problem.hash)

        def on_run(msg):
            try:  # a replayed older announcement is refused (seq): the newest one's run wins
                seen["run"] = verifier.verify(msg.data, node.resolve_topic_name(wire.RUN_TOPIC), COORDINATOR,
                                              run=ANY_RUN).run
            except ValueError:
                pass

        def on_hello(msg):
            try:
                hello = wire.decode_hello(verifier.verify(msg.data, node.resolve_topic_name(wire.HELLO_TOPIC),
                                                          SIMULATOR, run=ANY_RUN).body)
                seen["run"] = seen["run"] or hello.run
            except ValueError:
                pass

        def on_state(msg):
            try:
                seen["state"] = wire.state_digest(verifier.verify(
                    msg.data, node.resolve_topic_name(wire.SIGNED_STATE_TOPIC), SIMULATOR, run=ANY_RUN).body)
            except ValueError:
                pass
        node.create_subscription(String, wire.RUN_TOPIC, on_run, qos)
        node.create_subscription(String, wire.HELLO_TOPIC, on_hello, qos)
        node.create_subscription(String, wire.SIGNED_STATE_TOPIC, on_state, qos)

    def send_signed(m):
        body = dict(m["body"], state=seen["state"]) if m.get("answer") else m["body"]
        signer = signers.setdefault(m["sign"], Signer(keystore, m["sign"], problem.hash))
        data = signer.sign(node.resolve_topic_name(m.get("sign_topic", m["topic"])), body, run=seen["run"] or "")
        pubs[m["topic"]].publish(String(data=data))

    for m in messages:
        pub = pubs[m["topic"]]
        if m.get("wait"):
            spin_until(node, lambda: pub.get_subscription_count() > 0, 20.0, stop)
            spin_until(node, lambda: False, 0.3, stop)
        if m.get("delay"):
            spin_until(node, lambda: False, float(m["delay"]), stop)
        if "sign" in m:
            spin_until(node, lambda: seen["run"] is not None and (not m.get("answer") or seen["state"]), 30.0, stop)
            send_signed(m)
        elif m["type"] == "String":
            pub.publish(String(data=m["data"]))
        else:
            msg = Float64MultiArray(data=[float(v) for v in m["data"]])
            msg.layout.dim = [MultiArrayDimension(label=m["label"], size=len(m["data"]), stride=len(m["data"]))]
            pub.publish(msg)
    signed_in = seen["run"]
    print(f"forged {len(messages)}", flush=True)
    live = [m for m in messages if "sign" in m and not m.get("answer")]
    while live and not stop.is_set():  # a newer run announced: what a genuine node would do, again
        spin_until(node, lambda: seen["run"] != signed_in, None, stop)
        if seen["run"] != signed_in:
            signed_in = seen["run"]
            for m in live:
                send_signed(m)
    spin_until(node, lambda: False, None, stop)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
