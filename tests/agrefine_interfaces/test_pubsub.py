"""Two processes exchange a SignedEnvelope (body: a serialized Verdict) over DDS, latched, in the
session's private network namespace: the subscriber, started after the publisher published, gets
it and decodes the body to the message that was sent."""
import json
import subprocess
import sys
from pathlib import Path

from agrefine_ros.rosenv import ros_environment

NODES = str(Path(__file__).with_name("pubsub_nodes.py"))


def test_a_publisher_and_a_subscriber_exchange_a_signed_envelope(isolated):
    topic = "/interfaces_test/verdict"
    env = ros_environment()
    publisher = subprocess.Popen([sys.executable, NODES, "publish", topic], env=env, stdin=subprocess.PIPE,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        received = subprocess.run([sys.executable, NODES, "receive", topic], env=env, capture_output=True,
                                  text=True, timeout=60)
        assert received.returncode == 0, received.stderr[-2000:]
        publisher.stdin.close()  # done: the publisher exits
        assert publisher.wait(timeout=30) == 0, publisher.stderr.read()[-2000:]
    finally:
        if publisher.poll() is None:
            publisher.kill()
            publisher.wait()
    got = json.loads(received.stdout.strip().splitlines()[-1])
    assert got == {"signer": "coordinator", "topic": topic, "seq": 7, "type": "agrefine_interfaces/msg/Verdict",
                   "signature": list(range(64)), "final": "satisfied", "reason": "x^k in σ^k for every checked step",
                   "steps_checked": [0, 1, 2, 3, 4], "worst_margin": 0.125, "stamp": 14400, "same_body": True}
