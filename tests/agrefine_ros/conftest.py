"""Test harness for agrefine_ros: network isolation, ROS env, process cleanup.

At import (before anything imports or initialises rclpy) this conftest

* moves the whole pytest process into a private network namespace with only ``lo`` up
  (:func:`agrefine_ros.testbed.netns.isolate_network`, needs root; without root every test in
  this directory is skipped, never run un-isolated),
* picks a ``ROS_DOMAIN_ID`` of its own (:func:`~agrefine_ros.testbed.netns.private_domain_id`: distinct per
  xdist worker), forces ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
  points ``ROS_HOME`` at a temporary directory (the nodes' default run directories),
* writes a throw-away distribution ``agrefine_testnodes`` (console scripts for the nodes
  in ``agrefine_ros_testnodes.py``) and puts it on ``sys.path``/``PYTHONPATH`` so that the
  launcher can resolve ``pkg: agrefine_testnodes``,
* makes a keystore for building8's principals (S1…S5, coordinator, simulator), exported
  nowhere: a test that starts a node by hand passes it as a user does, ``-p keystore:=DIR``
  (fixture ``keystore``: its path; ``procs.agrefine_node`` does it); a launch makes its own in
  the run directory, as ``agrefine launch`` does for a user. ``AGREFINE_KEYSTORE`` and
  ``AGREFINE_RUN_DIR`` of the caller's environment are removed.

Fixture ``procs`` spawns processes and terminates them by PID at teardown
(SIGTERM, then SIGKILL).
"""

import atexit
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from agrefine.trust.signing import init_keystore, keystore_principals
from agrefine_ros.rosenv import ros_environment
from agrefine_ros.testbed.netns import IsolationError, isolate_network, namespace_before_isolation, private_domain_id

HERE = Path(__file__).resolve().parent
PY = sys.executable

assert "rclpy" not in sys.modules or not sys.modules["rclpy"].ok(), \
    "rclpy was initialised before the agrefine_ros conftest could isolate the network"
try:
    NETNS = isolate_network()  # idempotent: tests/agrefine_interfaces' conftest may have isolated us first
    ISOLATION_ERROR = None
except IsolationError as exc:  # not root: skip, never run ROS un-isolated
    NETNS = None
    ISOLATION_ERROR = str(exc)
NETNS_BEFORE = namespace_before_isolation()

os.environ["ROS_DOMAIN_ID"] = str(private_domain_id())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Nodes started without run_dir write under $ROS_HOME/agrefine/: a throw-away one, not ~/.ros.
os.environ["ROS_HOME"] = tempfile.mkdtemp(prefix="agrefine-roshome-")
atexit.register(shutil.rmtree, os.environ["ROS_HOME"], True)

TESTNODES = ["talker", "listener", "latched", "crasher", "stubborn", "clock", "probe"]
_DIST = Path(tempfile.mkdtemp(prefix="agrefine-testdist-"))
atexit.register(shutil.rmtree, _DIST, True)
_info = _DIST / "agrefine_testnodes-0.0.0.dist-info"
_info.mkdir()
(_info / "METADATA").write_text("Metadata-Version: 2.1\nName: agrefine_testnodes\nVersion: 0.0.0\n")
(_info / "entry_points.txt").write_text(
    "[console_scripts]\n"
    + "".join(f"{n} = agrefine_ros_testnodes:{n}\n" for n in TESTNODES))
sys.path.insert(0, str(_DIST))
KEYSTORE = init_keystore(_DIST / "keystore", keystore_principals(["S1", "S2", "S3", "S4", "S5"]))
for _var in ("AGREFINE_KEYSTORE", "AGREFINE_RUN_DIR"):
    os.environ.pop(_var, None)
os.environ["PYTHONPATH"] = os.pathsep.join(
    [str(_DIST), str(HERE)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])


@pytest.fixture(autouse=True)
def _require_isolation():
    if ISOLATION_ERROR:
        pytest.skip(f"agrefine_ros tests need a private network namespace: {ISOLATION_ERROR}")


class Proc:
    """A spawned process whose stdout/stderr lines are collected by reader threads."""

    def __init__(self, args, env, cwd):
        self.args = list(args)
        self.popen = subprocess.Popen(
            self.args, env=env, cwd=cwd, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.pid = self.popen.pid
        self.lines = {"out": [], "err": []}
        self.times = {"out": [], "err": []}  # time.monotonic() at which each line was read
        self._cond = threading.Condition()
        self._threads = [
            threading.Thread(target=self._read, args=(self.popen.stdout, "out"), daemon=True),
            threading.Thread(target=self._read, args=(self.popen.stderr, "err"), daemon=True),
        ]
        for t in self._threads:
            t.start()

    def _read(self, stream, key):
        for raw in iter(stream.readline, b""):
            with self._cond:
                self.lines[key].append(raw.decode("utf-8", "replace").rstrip("\n"))
                self.times[key].append(time.monotonic())
                self._cond.notify_all()
        stream.close()

    @property
    def stdout(self):
        with self._cond:
            return "\n".join(self.lines["out"])

    @property
    def stderr(self):
        with self._cond:
            return "\n".join(self.lines["err"])

    def wait_for_line(self, pattern, timeout=15.0, stream="out"):
        """Return the first re.search match of ``pattern`` in the output, waiting for it."""
        rx = re.compile(pattern)

        def first():
            return next((m for m in map(rx.search, self.lines[stream]) if m), None)
        return self._wait_until(first, lambda: f"no line matching {pattern!r}", timeout)

    def wait_for_lines(self, pattern, count, timeout=15.0, stream="out"):
        """Wait until ``count`` lines match ``pattern`` (re.search); return the times they were read at."""
        rx = re.compile(pattern)

        def times():
            return [t for line, t in zip(self.lines[stream], self.times[stream]) if rx.search(line)]
        return self._wait_until(lambda: times() if len(times()) >= count else None,
                                lambda: f"{len(times())} of {count} lines matching {pattern!r}", timeout)

    def _wait_until(self, found, what, timeout):
        """``found()`` (under the lock) once it is not None, waiting at most ``timeout`` s; else an
        AssertionError saying ``what()`` and both outputs."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                result = found()
                if result is not None:
                    return result
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(
                        f"{what()} within {timeout} s from {self.args[:4]}"
                        f"\n--- stdout:\n{self.stdout_unlocked()}\n--- stderr:\n"
                        f"{chr(10).join(self.lines['err'])}")
                self._cond.wait(min(left, 0.2))

    def stdout_unlocked(self):
        return "\n".join(self.lines["out"])

    def wait(self, timeout=20.0):
        """Wait for exit, join the readers, return the exit code."""
        try:
            rc = self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"{self.args[:4]} did not exit within {timeout} s\n--- stdout:\n{self.stdout}"
                f"\n--- stderr:\n{self.stderr}") from None
        for t in self._threads:
            t.join(timeout=5)
        return rc

    def signal(self, sig):
        if self.popen.poll() is None:
            os.kill(self.pid, sig)


class Procs:
    """Spawner used by the ``procs`` fixture."""

    def __init__(self):
        self.started = []

    def spawn(self, args, env=None, cwd=None):
        proc = Proc(args, ros_environment(env), cwd)
        self.started.append(proc)
        return proc

    def python(self, *args, **kw):
        return self.spawn([PY, *args], **kw)

    def agrefine_node(self, name, *params, env=None, keystore=KEYSTORE):
        """``agrefine node NAME --ros-args -p P ... -p keystore:=KEYSTORE``: a node started by
        hand with the session's keystore, as a user passes theirs (``keystore=None``: none)."""
        args = [PY, "-m", "agrefine_ros.cli", name, "--ros-args"]
        for p in params + ((f"keystore:={keystore}",) if keystore else ()):
            args += ["-p", p]
        return self.spawn(args, env=env)

    def node(self, name, *ros_args, **kw):
        """Start test node ``name`` (see agrefine_ros_testnodes) with ``--ros-args``."""
        return self.python(str(HERE / "agrefine_ros_testnodes.py"), name,
                           "--ros-args", *ros_args, **kw)

    def cleanup(self):
        alive = [p for p in self.started if p.popen.poll() is None]
        for p in alive:
            p.signal(signal.SIGTERM)
        deadline = time.monotonic() + 5
        for p in alive:
            try:
                p.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.kill(p.pid, signal.SIGKILL)
                p.popen.wait()
        return [p.args for p in alive]


@pytest.fixture
def procs():
    spawner = Procs()
    yield spawner
    spawner.cleanup()


def pid_gone(pid, timeout=10.0):
    """True once ``pid`` no longer exists (or is a zombie), False after ``timeout``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
            if state in ("Z", "X"):
                return True
        except (FileNotFoundError, ProcessLookupError):
            return True
        time.sleep(0.05)
    return False


@pytest.fixture
def keystore():
    """The session's keystore (building8's principals); not in the environment."""
    return KEYSTORE


@pytest.fixture
def wait_pid_gone():
    """``wait_pid_gone(pid, timeout) -> bool`` (see :func:`pid_gone`)."""
    return pid_gone


@pytest.fixture
def netns_ids():
    """(network namespace before isolation, after isolation) of this test session."""
    return NETNS_BEFORE, NETNS


def pytest_configure(config):
    # lark (pulled in by rosidl) imports the deprecated sre_* modules; harmless.
    config.addinivalue_line("filterwarnings", r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning")
