"""Process environment for agrefine's ROS 2 processes.

Every agrefine process that talks ROS 2 goes through this module:

* :func:`ros_environment` builds the environment for a *child* process (used by the
  launcher and by tests): ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the shipped
  fast-discovery Fast DDS profile (``FASTRTPS_DEFAULT_PROFILES_FILE``) are set unless the
  caller already set them, and the ROS wheels' re-exec bootstrap flag is kept consistent
  with ``LD_LIBRARY_PATH`` (the PyPI ROS wheels re-execute the interpreter once with their
  libraries on ``LD_LIBRARY_PATH`` and mark that in ``_ROS_WHEELS_BOOTSTRAP_COMPLETE``; a child
  that inherits the mark without the path cannot import rclpy).
* :func:`prepare_process` applies the same defaults to the current process; call it before
  ``rclpy.init``.
* :func:`init_node_process` is the standard start of a node's ``main``: defaults,
  ``rclpy.init`` *without* rclpy's own signal handlers (they miss some SIGTERMs), and our
  own SIGINT/SIGTERM handlers that set a :class:`StopFlag`.
* :func:`run_node` is the whole ``main`` of a node, the one every agrefine node uses:
  ``--help``, the process start, the node, its one-line errors, its run and its clean-up.
* :func:`sets_parameter` tells whether the command line sets a parameter.
* :func:`drain` lets a finishing node's listeners match and acknowledge its last messages.
* :class:`SubscriptionGate` waits (bounded) until another node of the same namespace
  subscribed to some topics (the coordinator's gate on the recorder).
* :func:`spin_until` spins a node or executor in ``spin_once(timeout_sec=0.1)`` steps until
  a predicate holds, a timeout passes, or the stop flag is set.

Typical node (its ``PARAMETERS`` table: :mod:`agrefine_ros.params`)::

    from agrefine_ros.rosenv import run_node

    def main(argv=None):
        return run_node(MyNode, argv, "mynode", __doc__, PARAMETERS)

This module does not import rclpy at import time (a test session first moves itself into
a private network namespace, :mod:`agrefine_ros.testbed.netns`).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping, MutableMapping, NoReturn, Optional, Sequence

__all__ = [
    "DISCOVERY_RANGE_DEFAULT",
    "FASTDDS_PROFILE",
    "StopFlag",
    "SubscriptionGate",
    "DRAIN_SECONDS",
    "TEARDOWN_SECONDS",
    "exit_watchdog",
    "drain",
    "end_node_process",
    "init_node_process",
    "prepare_process",
    "ros_environment",
    "run_node",
    "sets_parameter",
    "spin_until",
]

#: Default for ``ROS_AUTOMATIC_DISCOVERY_RANGE``: never discover beyond this machine.
DISCOVERY_RANGE_DEFAULT = "LOCALHOST"

#: Absolute path of the Fast DDS profile shipped inside this package.
FASTDDS_PROFILE = str(Path(__file__).resolve().with_name("fastdds_profile.xml"))

_BOOTSTRAP_FLAG = "_ROS_WHEELS_BOOTSTRAP_COMPLETE"


def _apply_defaults(env: MutableMapping[str, str]) -> None:
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", DISCOVERY_RANGE_DEFAULT)
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", FASTDDS_PROFILE)


def ros_environment(base: Optional[Mapping[str, str]] = None) -> dict:
    """Return the environment for a ROS 2 child process started with ``sys.executable``.

    ``base`` defaults to ``os.environ``; it is copied, never modified. Values already in
    ``base`` win (users may override every default). Sets, if missing:

    * ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
    * ``FASTRTPS_DEFAULT_PROFILES_FILE`` = :data:`FASTDDS_PROFILE`
    * ``PYTHONUNBUFFERED=1`` (children's output is streamed line by line)

    If ``base`` carries the ROS wheels' bootstrap flag but an ``LD_LIBRARY_PATH`` without
    this venv's libraries, the flag is dropped so that the child re-bootstraps itself
    (otherwise ``import rclpy`` fails in the child).
    """
    env = dict(os.environ if base is None else base)
    _apply_defaults(env)
    env.setdefault("PYTHONUNBUFFERED", "1")
    if env.get(_BOOTSTRAP_FLAG):
        prefix_lib = os.path.join(sys.prefix, "lib")
        parts = env.get("LD_LIBRARY_PATH", "").split(os.pathsep)
        if prefix_lib not in parts:
            env.pop(_BOOTSTRAP_FLAG, None)
    return env


def prepare_process() -> None:
    """Apply agrefine's ROS defaults to ``os.environ`` (call before ``rclpy.init``)."""
    _apply_defaults(os.environ)


class StopFlag(threading.Event):
    """A :class:`threading.Event` set by SIGINT/SIGTERM; ``signum`` tells which one."""

    def __init__(self) -> None:
        super().__init__()
        self.signum: Optional[int] = None

    def exit_code(self, default: int = 0) -> int:
        """``128 + signum`` if a signal set the flag, else ``default``."""
        return 128 + self.signum if self.signum is not None else default


def init_node_process(args: Optional[Sequence[str]] = None, sim_time: bool = False) -> StopFlag:
    """Start a node process: defaults, ``rclpy.init``, own signal handlers.

    ``args`` is passed to ``rclpy.init`` (``None`` means ``sys.argv``, which is what console
    scripts want: ``--ros-args ...`` is taken from there); ``sim_time``: ``use_sim_time`` defaults
    to true unless the command line sets it. rclpy's signal handlers are
    disabled (``SignalHandlerOptions.NO``); SIGINT and SIGTERM set the returned flag
    instead, so the node's spin loop must poll it (:func:`spin_until` does). Must be called
    from the main thread.
    """
    prepare_process()
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    if sim_time:
        args = list(sys.argv if args is None else args)
        if not sets_parameter(args, "use_sim_time"):
            args += ([] if "--ros-args" in args else ["--ros-args"]) + ["-p", "use_sim_time:=true"]

    stop = StopFlag()

    def _handler(signum: int, _frame: Any) -> None:
        stop.signum = signum
        stop.set()

    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    rclpy.init(args=list(args) if args is not None else None,
               signal_handler_options=SignalHandlerOptions.NO)
    return stop


#: The most a finishing node spends on :func:`drain` (s).
DRAIN_SECONDS = 3.0
#: Seconds a node's destruction and rclpy's shut-down may take before :func:`exit_watchdog` ends
#: the process (they take milliseconds; within the launcher's 5 s between SIGTERM and SIGKILL
#: with the backstop).
TEARDOWN_SECONDS = 2.0


def end_node_process(status: int) -> NoReturn:
    """End this process now with exit ``status``, once its node is destroyed, rclpy shut
    down and its files closed: flush Python's and C's stdio (and save the data of a coverage
    run, if one measures the process), then ``os._exit``. A normal interpreter exit after
    ``rclpy.try_shutdown`` takes noticeably longer (the teardown of rclpy's, Fast DDS's
    and numpy's objects, none of which writes anything), in every node of a launch that stops.
    """
    if "coverage" in sys.modules:
        cov = sys.modules["coverage"].Coverage.current()
        if cov is not None:
            cov.stop()
            cov.save()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # closed, or a broken pipe
            pass
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover
        pass
    os._exit(status)


def run_node(make: Callable[[], Any], argv: Optional[Sequence[str]], name: str, doc: Optional[str],
             params: Sequence[Any], run: Optional[Callable[[Any, StopFlag], int]] = None,
             errors: tuple = (ValueError,), sim_time: bool = False) -> int:
    """The ``main`` of node ``name`` (``argv``: ``None`` = ``sys.argv``): ``-h``/``--help`` prints
    the summary (``doc``'s first line) and the parameter table ``params``, exit 0; else
    :func:`init_node_process` (``sim_time``: ``use_sim_time`` defaults to true), ``make()`` builds
    the node — one of ``errors`` (a bad parameter, problem or keystore: ``ValueError`` covers
    :class:`~agrefine.errors.ProblemError` and :class:`~agrefine_ros.params.ParameterError`) is
    printed as one line ``NAME: error: message``, exit 2 — then ``run(node, stop)`` gives the exit
    status (default: spin until SIGINT/SIGTERM, 0); the node is destroyed and rclpy shut down
    (within :data:`TEARDOWN_SECONDS`, else :func:`exit_watchdog` ends the process with that status),
    and the process ends at once with that status (:func:`end_node_process`)."""
    from agrefine.exit_status import USER_ERROR

    from .params import help_text, wants_help

    if wants_help(sys.argv if argv is None else argv):
        print(help_text(f"{name}_node", (doc or name).strip().splitlines()[0], params))
        return 0
    stop = init_node_process(argv, sim_time=sim_time)
    import rclpy

    try:
        node = make()
    except errors as exc:
        print(f"{name}: error: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        end_node_process(USER_ERROR)
    status: Optional[int] = None
    try:
        if run is None:
            spin_until(node, lambda: False, None, stop)
            status = 0
        else:
            status = run(node, stop)
    finally:
        exit_watchdog(1 if status is None else int(status or 0), TEARDOWN_SECONDS)
        node.destroy_node()
        rclpy.try_shutdown()
    end_node_process(int(status or 0))


def spin_until(
    node_or_executor: Any,
    predicate: Callable[[], bool],
    timeout: Optional[float],
    stop_flag: Optional[threading.Event] = None,
    step: float = 0.1,
) -> bool:
    """Spin in ``spin_once(timeout_sec=step)`` steps until ``predicate()`` is true.

    A signal's handler runs only between two steps: ``step`` bounds how late a node sees
    SIGTERM (a shorter step sees it sooner, and costs an idle node more CPU, the more so the
    more subscriptions it has).

    ``node_or_executor`` is an ``rclpy`` node or executor. ``timeout`` in seconds
    (``None``: no limit). Returns ``True`` when the predicate held, ``False`` on timeout or
    when ``stop_flag`` is set. The predicate is checked before the first spin.
    """
    import rclpy
    from rclpy.executors import Executor

    if isinstance(node_or_executor, Executor):
        def spin_once(t: float) -> None:
            node_or_executor.spin_once(timeout_sec=t)
    else:
        def spin_once(t: float) -> None:
            rclpy.spin_once(node_or_executor, timeout_sec=t)

    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if stop_flag is not None and stop_flag.is_set():
            return False
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            spin_once(min(step, left))
        else:
            spin_once(step)


def sets_parameter(args: Sequence[str], name: str) -> bool:
    """Whether the ROS arguments ``args`` set parameter ``name`` (``-p``/``--param`` or a params file).

    A node uses it to give a parameter its own default without overriding the command line
    (constructor ``parameter_overrides`` would win over it).
    """
    import yaml

    def in_file(path: str) -> bool:
        nodes = yaml.safe_load(Path(path).read_text()) or {}
        return any(name in (node or {}).get("ros__parameters", {}) for node in nodes.values())

    def rule(value: str) -> bool:  # NAME:=V, or NODE:NAME:=V (the launcher's node-specific rule)
        return value.split(":=", 1)[0].rsplit(":", 1)[-1] == name

    return any((flag in ("-p", "--param") and rule(value))
               or (flag == "--params-file" and in_file(value)) for flag, value in zip(args, args[1:]))




class SubscriptionGate:
    """Open once the node named ``other`` (``""``: none awaited), in ``node``'s namespace,
    subscribes to every one of ``topics``, or ``timeout`` wall s after :meth:`start`."""

    def __init__(self, node: Any, other: str, topics: Sequence[str], timeout: float):
        self.node, self.other, self.topics, self.timeout = node, other, list(topics), float(timeout)
        self.since: Optional[float] = None  # started, not open yet

    def start(self) -> None:
        self.since = time.monotonic()

    def missing(self) -> list:
        """The topics ``other`` does not subscribe to yet."""
        ns = self.node.get_namespace()
        return [t for t in self.topics if self.other and not any(
            i.node_name == self.other and i.node_namespace == ns for i in self.node.get_subscriptions_info_by_topic(t))]

    def opens(self) -> bool:
        """Whether the started gate opens now (logged; once: it is then no longer started)."""
        if self.since is None:
            return False
        missing = self.missing()
        if missing and time.monotonic() - self.since < self.timeout:
            return False
        log = self.node.get_logger()
        if missing:
            log.warning(f"node {self.other} has not subscribed to {', '.join(missing)} within "
                        f"{self.timeout:g} s; starting anyway")
        elif self.other:
            log.info(f"{self.other} subscribed to the loop topics")
        self.since = None
        return True


def drain(node: Any, latched: Any, status: Any, others: Sequence[Any], stop_flag: Optional[StopFlag],
          exit_status: Optional[int] = None, budget: float = DRAIN_SECONDS) -> None:
    """Before ``node`` exits, within ``budget`` seconds in all: wait for a subscriber of the
    ``latched`` publisher and of ``status.pub`` (volatile: then ``status.publish()`` again),
    then until every subscriber acknowledged every sample of ``latched``, ``others``,
    ``status.pub`` and the node's other publishers. An acknowledged sample is in the
    subscriber's queue and stays there when this node is gone (the recorder takes its queue
    before closing the bag: :meth:`agrefine_ros.recorder_node.RecorderNode.take_pending`).
    A subscriber that never acknowledges (a peer that died matched) costs the budget, no more.
    ``exit_status``: also start :func:`exit_watchdog` with it (the process is ending)."""
    from rclpy.duration import Duration

    if exit_status is not None:
        exit_watchdog(exit_status, budget + 5.0)
    deadline = time.monotonic() + budget

    def left() -> float:
        return max(0.0, deadline - time.monotonic())

    spin_until(node, lambda: latched.get_subscription_count() > 0, min(2.0, left()), stop_flag)
    if spin_until(node, lambda: status.pub.get_subscription_count() > 0, min(2.0, left()), stop_flag):
        status.publish()
    pubs = [latched, *others, status.pub]
    pubs += [p for p in node.publishers if all(p is not q for q in pubs)]
    for pub in pubs:
        if left() <= 0.0:
            break
        pub.wait_for_all_acked(Duration(nanoseconds=int(left() * 1e9)))


#: Seconds after the Python watchdog of :func:`exit_watchdog` that its backstop in C ends the process.
BACKSTOP_SECONDS = 2.0


def exit_watchdog(status: int, seconds: float) -> threading.Timer:
    """End this process with ``status`` (:func:`end_node_process`) unless it has ended by
    itself within ``seconds``: a node's last clean-up (drain, node destruction, rclpy and DDS
    shut-down) never waits unbounded. A Python timer thread does it (and says so on stderr); as
    the thread needs the GIL, which a call stuck in C may hold for good (seen: a node spinning in
    rclpy's node destruction at full CPU, long after SIGTERM), :func:`_exit_backstop` ends the
    process :data:`BACKSTOP_SECONDS` later without it."""
    def fire() -> None:
        print(f"exit forced after {seconds:g} s of clean-up", file=sys.stderr, flush=True)
        end_node_process(status)

    _exit_backstop(status, seconds + BACKSTOP_SECONDS)
    timer = threading.Timer(seconds, fire)
    timer.daemon = True
    timer.start()
    return timer


class _Sigevent(ctypes.Structure):
    """``struct sigevent`` of Linux (64 bytes) for ``SIGEV_THREAD``: ``value`` is passed to ``function``."""

    _fields_ = [("value", ctypes.c_void_p), ("signo", ctypes.c_int), ("notify", ctypes.c_int),
                ("function", ctypes.c_void_p), ("attribute", ctypes.c_void_p), ("pad", ctypes.c_int * 8)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("interval_sec", ctypes.c_long), ("interval_nsec", ctypes.c_long),
                ("value_sec", ctypes.c_long), ("value_nsec", ctypes.c_long)]


_BACKSTOPS: list = []  # the armed timers' ids


def _exit_backstop(status: int, seconds: float) -> bool:
    """Arm a POSIX timer (``CLOCK_MONOTONIC``, ``SIGEV_THREAD``) whose expiry calls libc's
    ``_exit(status)`` on a thread of libc's: no Python code and no GIL on the way. Whether it is
    armed (not on a libc without ``timer_create``)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if not hasattr(libc, "timer_create"):
            libc = ctypes.CDLL("librt.so.1", use_errno=True)
        event = _Sigevent(value=int(status) & 0xFF, notify=2,  # SIGEV_THREAD
                          function=ctypes.cast(libc._exit, ctypes.c_void_p).value)
        timer = ctypes.c_void_p()
        if libc.timer_create(1, ctypes.byref(event), ctypes.byref(timer)) != 0:  # CLOCK_MONOTONIC
            return False
        whole = int(seconds)
        spec = _Itimerspec(0, 0, whole, int((seconds - whole) * 1e9))
        if libc.timer_settime(timer, 0, ctypes.byref(spec), None) != 0:
            return False
    except (OSError, AttributeError):  # pragma: no cover  (not Linux/glibc)
        return False
    _BACKSTOPS.append(timer)
    return True
