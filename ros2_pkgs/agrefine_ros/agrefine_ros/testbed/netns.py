"""Private network namespaces: a process (and its children) that can reach only ``lo``.

Used by the test suite (``tests/agrefine_ros/conftest.py``) and the ROS graph benchmark to
run ROS 2 processes where their DDS traffic cannot leave the machine and no other ROS
process can be discovered. Linux only; needs root (``CAP_SYS_ADMIN``). Imports no rclpy, so
it can run before ``rclpy`` is imported.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import fcntl
import hashlib
import os
import random
import socket
import struct
import threading

__all__ = ["IsolationError", "isolate_network", "private_domain_id"]


class IsolationError(RuntimeError):
    """The process could not be moved into a private network namespace."""


_CLONE_NEWNET = 0x40000000
_SIOCGIFFLAGS = 0x8913
_SIOCSIFFLAGS = 0x8914
_IFF_UP = 0x1
_isolated = ""  # the namespace id before isolate_network() moved this process ("": not moved)


def _netns_id() -> str:
    try:
        return os.readlink("/proc/self/ns/net")
    except OSError:
        return "?"


def isolate_network() -> str:
    """Move this process into a new, private network namespace and bring ``lo`` up.

    Afterwards nothing this process or its children send can leave the machine, and no
    other ROS process outside the namespace can be discovered. Call it before ``rclpy`` is
    initialised and before any thread is started: ``unshare`` affects the calling thread
    only, and children inherit the namespace of the thread that starts them. Needs root
    (``CAP_SYS_ADMIN``); raises :class:`IsolationError` otherwise. Idempotent within a
    process. Returns the new namespace's id (``net:[inode]``).
    """
    global _isolated
    if _isolated:
        return _netns_id()
    if threading.current_thread() is not threading.main_thread() or threading.active_count() > 1:
        raise IsolationError(
            "isolate_network() must be called from the main thread before other threads start")
    if os.geteuid() != 0:
        raise IsolationError(
            "isolate_network() needs root (CAP_SYS_ADMIN) to unshare(CLONE_NEWNET); "
            f"running as uid {os.geteuid()}")
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    before = _netns_id()
    if libc.unshare(_CLONE_NEWNET) != 0:
        err = ctypes.get_errno()
        raise IsolationError(f"unshare(CLONE_NEWNET) failed: {os.strerror(err)} (errno {err})")
    _bring_up("lo")
    after = _netns_id()
    if after == before:
        raise IsolationError("unshare(CLONE_NEWNET) returned 0 but the namespace is unchanged")
    _isolated = before
    return after


def private_domain_id() -> int:
    """A ``ROS_DOMAIN_ID`` (1…101) for this process's ROS graphs. The pytest-xdist workers of one
    run get distinct ones (a hash of the run's id plus the worker's index): their network
    namespaces already keep their DDS traffic apart, distinct domains keep apart what is not
    namespaced (Fast DDS's shared-memory segments and ports). Anything else: a random one."""
    run, worker = os.environ.get("PYTEST_XDIST_TESTRUNUID"), os.environ.get("PYTEST_XDIST_WORKER", "")
    if run and worker.startswith("gw") and worker[2:].isdigit():
        base = int.from_bytes(hashlib.sha256(run.encode()).digest()[:4], "little")
        return (base + int(worker[2:])) % 101 + 1
    return random.SystemRandom().randint(1, 101)


def namespace_before_isolation() -> str:
    """The id of the network namespace this process was in before :func:`isolate_network` (its own if
    never isolated)."""
    return _isolated or _netns_id()


def _bring_up(ifname: str) -> None:
    """Set IFF_UP on ``ifname`` with SIOCGIFFLAGS/SIOCSIFFLAGS (no ``ip`` binary needed)."""
    name = ifname.encode()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        # struct ifreq: char ifr_name[16]; union { short ifr_flags; ... } (40 bytes total)
        req = struct.pack("16sh22x", name, 0)
        try:
            res = fcntl.ioctl(sock.fileno(), _SIOCGIFFLAGS, req)
            flags = struct.unpack("16sh22x", res)[1]
            if not flags & _IFF_UP:
                fcntl.ioctl(sock.fileno(), _SIOCSIFFLAGS,
                            struct.pack("16sh22x", name, flags | _IFF_UP))
            res = fcntl.ioctl(sock.fileno(), _SIOCGIFFLAGS, req)
        except OSError as exc:
            raise IsolationError(f"could not bring {ifname} up: {exc}") from exc
        if not struct.unpack("16sh22x", res)[1] & _IFF_UP:
            raise IsolationError(f"{ifname} is still down after SIOCSIFFLAGS")
