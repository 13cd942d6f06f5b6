"""Test harness for agrefine_interfaces: ROS isolated as in ``tests/agrefine_ros/conftest.py``.

At import, before any test initialises rclpy, the pytest process moves into a private network
namespace with only ``lo`` up (:func:`agrefine_ros.testbed.netns.isolate_network`, root only;
idempotent, so either conftest may run first), with a ``ROS_DOMAIN_ID`` of its own (distinct per
xdist worker) and discovery on localhost only. Fixture ``isolated`` skips a test that talks ROS
when that was not possible; the serialization tests need no network.
"""
import os

import pytest

from agrefine_ros.testbed.netns import IsolationError, isolate_network, private_domain_id

try:
    isolate_network()
    ISOLATION_ERROR = None
except IsolationError as exc:  # not root: the ROS tests are skipped, never run un-isolated
    ISOLATION_ERROR = str(exc)
os.environ["ROS_DOMAIN_ID"] = str(private_domain_id())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


@pytest.fixture
def isolated():
    if ISOLATION_ERROR:
        pytest.skip(f"ROS tests need a private network namespace: {ISOLATION_ERROR}")
