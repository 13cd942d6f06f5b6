"""Tests for agrefine_ros.testbed.netns (and that this test session really is isolated)."""

import os
from pathlib import Path

import pytest

from agrefine_ros.testbed import netns


def test_session_is_in_private_netns_with_only_lo_up(netns_ids, procs):
    before, after = netns_ids
    assert before != after == os.readlink("/proc/self/ns/net")
    child = procs.python("-c", "import os; print(os.readlink('/proc/self/ns/net'))")
    assert child.wait(30) == 0 and child.stdout == after  # children inherit it
    ifaces = [line.split(":")[0].strip() for line in Path("/proc/net/dev").read_text().splitlines()[2:]]
    assert ifaces == ["lo"]
    import fcntl  # /sys shows the original namespace; ask the kernel
    import socket
    import struct
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        res = fcntl.ioctl(sock.fileno(), 0x8913, struct.pack("16sh22x", b"lo", 0))
    assert struct.unpack("16sh22x", res)[1] & 0x1, "lo is not up"
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 1 <= int(os.environ["ROS_DOMAIN_ID"]) <= 101
    assert netns.isolate_network() == os.readlink("/proc/self/ns/net")  # idempotent


def test_isolate_network_refuses_non_root(monkeypatch):
    monkeypatch.setattr(netns, "_isolated", False)
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    monkeypatch.setattr(netns.threading, "active_count", lambda: 1)
    with pytest.raises(netns.IsolationError, match="needs root"):
        netns.isolate_network()


def test_the_workers_of_one_run_get_distinct_domains(monkeypatch):
    monkeypatch.setenv("PYTEST_XDIST_TESTRUNUID", "0123abcd")
    ids = []
    for i in range(16):
        monkeypatch.setenv("PYTEST_XDIST_WORKER", f"gw{i}")
        ids.append(netns.private_domain_id())
    assert len(set(ids)) == 16 and all(1 <= d <= 101 for d in ids)
    monkeypatch.setenv("PYTEST_XDIST_WORKER", "gw3")
    assert netns.private_domain_id() == ids[3]  # each worker computes the same as the others expect
    monkeypatch.delenv("PYTEST_XDIST_TESTRUNUID")
    assert 1 <= netns.private_domain_id() <= 101  # outside xdist: a random one
