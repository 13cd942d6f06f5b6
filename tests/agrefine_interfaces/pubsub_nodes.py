"""The two processes of test_pubsub.py: ``publish TOPIC`` latches one SignedEnvelope whose body
is a serialized Verdict and serves it until its stdin is closed (exit 0; 1 after 60 s);
``receive TOPIC`` takes one, deserializes the body and prints both as one JSON line (exit 0;
1 if nothing came within 30 s)."""
import json
import select
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from agrefine_interfaces.msg import SignedEnvelope, Verdict

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def verdict() -> Verdict:
    msg = Verdict(final=Verdict.FINAL_SATISFIED, problem_hash="f1" * 32, reason="x^k in σ^k for every checked step",
                  steps_checked=[0, 1, 2, 3, 4], worst_margin=0.125, resumed_from_step=-1)
    msg.header.stamp.sec = 14400
    return msg


def publish(topic: str) -> int:
    node = rclpy.create_node("interfaces_publisher")
    pub = node.create_publisher(SignedEnvelope, topic, LATCHED)
    pub.publish(SignedEnvelope(version=SignedEnvelope.VERSION, signer="coordinator", topic=topic,
                               problem_hash="f1" * 32, seq=7, type="agrefine_interfaces/msg/Verdict",
                               body=serialize_message(verdict()), signature=list(range(64))))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if select.select([sys.stdin], [], [], 0)[0] and not sys.stdin.read(1):  # closed
            return 0
    return 1


def receive(topic: str) -> int:
    node = rclpy.create_node("interfaces_subscriber")
    got = []
    node.create_subscription(SignedEnvelope, topic, got.append, LATCHED)
    deadline = time.monotonic() + 30
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if not got:
        return 1
    env = got[0]
    body = deserialize_message(bytes(env.body), Verdict)
    print(json.dumps({"signer": env.signer, "topic": env.topic, "seq": env.seq, "type": env.type,
                      "signature": env.signature.tolist(), "final": body.final, "reason": body.reason,
                      "steps_checked": list(body.steps_checked), "worst_margin": body.worst_margin,
                      "stamp": body.header.stamp.sec, "same_body": body == verdict()}), flush=True)
    return 0


if __name__ == "__main__":
    rclpy.init()
    try:
        sys.exit({"publish": publish, "receive": receive}[sys.argv[1]](sys.argv[2]))
    finally:
        rclpy.try_shutdown()
