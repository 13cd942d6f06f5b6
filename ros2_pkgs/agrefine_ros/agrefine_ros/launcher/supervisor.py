"""Running a launch plan: one supervised child process per node.

Children get :func:`agrefine_ros.rosenv.ros_environment` plus ``AGREFINE_RUN_DIR``, run
in their own session (so a terminal's Ctrl-C reaches only the launcher) and get SIGTERM if
the launcher dies. Their output is streamed line by line as ``[name] line`` and also
written to ``<run_dir>/log/<name>.log``.

Starting: by default the nodes are forked by a pre-importing fork server
(:mod:`agrefine_ros.forkserver`: numpy, rclpy and the node modules imported once, not
once per node; ``fork_server`` may be one started earlier, as ``agrefine demo`` does);
``fork_server=False`` (what ``agrefine launch`` passes when :func:`agrefine_ros.forkserver.wanted`
says no) and a ``wrap`` start each node with ``subprocess.Popen`` of its command. Both give a node the same
argv, environment, working
directory, session, stdio and parent-death signal, and everything below holds for both.

Stopping: on SIGINT/SIGTERM (:meth:`Launcher.request_stop`), or when a node marked
``on_exit: shutdown`` exits, every remaining child gets SIGTERM, then SIGKILL after
``sigterm_timeout`` seconds. Any other node's exit (also a crash or a kill) is only logged
with its status and the run goes on (as in ``ros2 launch``): e.g. a subsystem node killed
after it published its controller does not stop the coordinator — except a node that exits
with status 2 (a bad argument, parameter or file: it will not get better by waiting), which
ends the run with a ``[launch] error:`` line naming it and its last output line. At the end
every node that died during the run is listed (``[launch] died during the run: ...``: the
recorder among them means the bag is incomplete). Exit status of :meth:`Launcher.run`:

* 2 if a node exited with status 2 before the run ended;
* the ``on_exit: shutdown`` node's status, if it exited by itself (a signal ``N`` maps to
  ``128 + N``);
* if every node exited by itself and none has ``on_exit: shutdown``: 0 if all exited with
  0, else 1;
* ``128 + N`` when stopped by signal ``N`` (130 on SIGINT, 143 on SIGTERM); the status the
  ``on_exit: shutdown`` node then exits with is said (the coordinator of a lasso run without a last
  step ends its run there, and exits 0 if it was satisfied);
* 1 if a node could not be started at all (``[launch] error: a node could not be started: ...``;
  the nodes already started are stopped).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Callable, List, Mapping, Optional

from agrefine.exit_status import USER_ERROR

from ..rosenv import ros_environment
from ..run_dir import RUN_DIR_ENV
from .. import forkserver
from .commands import node_command, resolve_executable
from .launch_file import LaunchPlan, NodeSpec

__all__ = ["Launcher"]


def _child_setup() -> None:  # runs in the child between fork and exec
    forkserver.set_parent_death_signal(signal.SIGTERM)


def _status(returncode: int) -> int:
    return 128 - returncode if returncode < 0 else returncode


@dataclass
class _Child:
    spec: NodeSpec
    proc: "subprocess.Popen | forkserver.ForkedProcess"
    threads: List[threading.Thread]
    log: IO[str]
    returncode: Optional[int] = None
    last_line: str = ""


class Launcher:
    """Starts the nodes of a :class:`LaunchPlan` and supervises them (see module docs).

    ``run()`` blocks and returns the launch's exit status. ``request_stop(signum)`` may be
    called from a signal handler or another thread. ``wrap(spec, argv)``, if given, returns
    the argv that actually starts node ``spec`` (``agrefine testbed`` runs it on a host);
    such a launch starts its nodes with ``Popen``, as does ``fork_server=False`` (default: the
    fork server, ``True``; or a :class:`forkserver.ForkServer` already started).
    """

    def __init__(self, plan: LaunchPlan, run_dir: os.PathLike | str, *,
                 env: Optional[Mapping[str, str]] = None, sigterm_timeout: float = 5.0,
                 stdout: Optional[IO[str]] = None, stderr: Optional[IO[str]] = None,
                 python: str = sys.executable,
                 wrap: Optional[Callable[[NodeSpec, List[str]], List[str]]] = None,
                 fork_server: "bool | forkserver.ForkServer" = True) -> None:
        self.plan = plan
        self.wrap = wrap
        self.run_dir = Path(run_dir).resolve()
        self.sigterm_timeout = sigterm_timeout
        self.python = python
        self.out = stdout or sys.stdout
        self.err = stderr or sys.stderr
        self.env = ros_environment(env)
        self.env[RUN_DIR_ENV] = str(self.run_dir)
        given = fork_server if isinstance(fork_server, forkserver.ForkServer) else None
        self.fork_server = wrap is None and bool(fork_server)
        self.server: Optional[forkserver.ForkServer] = None
        self._given_server = given if self.fork_server else None
        self.children: List[_Child] = []
        self._lock = threading.Lock()
        self._stop_signum: Optional[int] = None
        self._kill_now = False
        self._wake = threading.Event()

    # output -----------------------------------------------------------------------------
    def say(self, text: str) -> None:
        """Print a launcher message ``[launch] text``."""
        with self._lock:
            self.out.write(f"[launch] {text}\n")
            self.out.flush()

    def _pump(self, child_name: str, stream: IO[bytes], sink: Optional[IO[str]],
              log: IO[str], child: "_Child") -> None:
        for raw in iter(stream.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip("\r\n")
            with self._lock:
                if line.strip():
                    child.last_line = line
                log.write(line + "\n")
                log.flush()
                if sink is not None:
                    sink.write(f"[{child_name}] {line}\n")
                    sink.flush()
        stream.close()

    # control ----------------------------------------------------------------------------
    def request_stop(self, signum: int = signal.SIGTERM) -> None:
        """Ask ``run()`` to stop all children; a second request skips straight to SIGKILL."""
        if self._stop_signum is not None:
            self._kill_now = True
        else:
            self._stop_signum = signum
        self._wake.set()

    def start(self) -> None:
        """Start every node, in launch-file order."""
        logdir = self.run_dir / "log"
        logdir.mkdir(parents=True, exist_ok=True)
        commands = [(spec, node_command(spec, self.python)) for spec in self.plan.nodes]
        if self.wrap is not None:
            commands = [(spec, self.wrap(spec, cmd)) for spec, cmd in commands]
        if self.fork_server:
            modules = sorted({resolve_executable(spec.pkg, spec.exec, spec.where or "node")[0]
                              for spec in self.plan.nodes})
            given = self._given_server
            if given is not None and given.serves(self.python, self.env):
                given.on_exit = self._wake.set
                given.preload(modules)
                self.server = given
            else:
                self.server = forkserver.ForkServer(self.python, self.env, modules, on_exit=self._wake.set)
        for spec, cmd in commands:
            log = open(logdir / f"{spec.name}.log", "w", encoding="utf-8")
            proc = self._spawn(cmd)
            show = spec.output in ("screen", "both")
            child = _Child(spec, proc, [], log)
            child.threads = [
                threading.Thread(target=self._pump, daemon=True,
                                 args=(spec.name, proc.stdout, self.out if show else None, log, child)),
                threading.Thread(target=self._pump, daemon=True,
                                 args=(spec.name, proc.stderr, self.err if show else None, log, child)),
            ]
            for t in child.threads:
                t.start()
            self.children.append(child)
            self.say(f"started {spec.name} (pid {proc.pid})")

    def _spawn(self, cmd: List[str]):
        """Start ``cmd``: ``Popen``, or forked by the fork server with the same argv, env,
        working directory and stdio (/dev/null, two pipes)."""
        if self.server is None:
            return subprocess.Popen(
                cmd, env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.PIPE, start_new_session=True, preexec_fn=_child_setup)
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        null = os.open(os.devnull, os.O_RDONLY)
        stdout, stderr = os.fdopen(out_r, "rb"), os.fdopen(err_r, "rb")
        try:
            return self.server.spawn(cmd, self.env, os.getcwd(), (null, out_w, err_w), stdout, stderr)
        except BaseException:
            stdout.close()
            stderr.close()
            raise
        finally:
            for fd in (null, out_w, err_w):
                os.close(fd)

    def stop_all(self) -> None:
        """SIGTERM every running child, wait ``sigterm_timeout``, then SIGKILL the rest."""
        alive = [c for c in self.children if c.proc.poll() is None]
        for c in alive:
            self._signal(c, signal.SIGTERM)
        deadline = time.monotonic() + self.sigterm_timeout
        while any(c.proc.poll() is None for c in alive):
            if self._kill_now or time.monotonic() >= deadline:
                for c in alive:
                    if c.proc.poll() is None:
                        self.say(f"{c.spec.name} (pid {c.proc.pid}) did not stop, sending SIGKILL")
                        self._signal(c, signal.SIGKILL)
                for c in alive:
                    c.proc.wait()
                break
            time.sleep(0.02)
        for c in self.children:
            c.proc.wait()
            for t in c.threads:
                t.join(timeout=2.0)
            c.log.close()
        if self.server is not None:
            status = self.server.close()
            if status:
                self.say(f"the fork server (pid {self.server.proc.pid}) exited with status {_status(status)}")

    def _signal(self, child: _Child, sig: int) -> None:
        try:
            child.proc.send_signal(sig)  # by PID; a no-op if already reaped
        except ProcessLookupError:
            pass

    def run(self) -> int:
        """Start, supervise until done, stop everything; return the exit status."""
        result: Optional[int] = None
        stopped = False
        try:
            try:
                self.start()
            except OSError as exc:  # Popen could not run it, or the fork server did not fork it
                self.say(f"error: a node could not be started: {exc}; stopping the run")
                result = 1
            while result is None:
                if self._stop_signum is not None:
                    self.say(f"received {signal.Signals(self._stop_signum).name}, stopping")
                    result, stopped = 128 + self._stop_signum, True
                    break
                for c in self.children:
                    if c.returncode is not None:
                        continue
                    rc = c.proc.poll()
                    if rc is None:
                        continue
                    c.returncode = rc
                    self.say(f"{c.spec.name} (pid {c.proc.pid}) exited with status {_status(rc)}")
                    if rc == USER_ERROR:
                        for t in c.threads:
                            t.join(timeout=1.0)  # its last words
                        self.say(f"error: {c.spec.name} exited with status 2 (a bad argument, parameter "
                                 f"or file): {c.last_line or 'no output'}; stopping the run")
                        result = USER_ERROR
                        break
                    if c.spec.on_exit_shutdown:
                        self.say(f"{c.spec.name} has on_exit: shutdown, stopping the others")
                        result = _status(rc)
                        break
                    if rc != 0:
                        self.say(f"{c.spec.name} failed (status {_status(rc)}); "
                                 "the run goes on (only an on_exit: shutdown node ends it)")
                else:
                    if all(c.returncode is not None for c in self.children):
                        result = 0 if all(c.returncode == 0 for c in self.children) else 1
                        break
                    self._wake.wait(0.02)
                    self._wake.clear()
        finally:
            died = [f"{c.spec.name} (status {_status(c.returncode)})" for c in self.children
                    if c.returncode not in (None, 0) and not c.spec.on_exit_shutdown]
            self.stop_all()
        for c in self.children if stopped else []:
            if c.spec.on_exit_shutdown and c.proc.poll() is not None:
                self.say(f"{c.spec.name} (on_exit: shutdown) exited with status {_status(c.proc.poll())} when stopped")
        if died:
            self.say(f"died during the run: {', '.join(died)}")
        return result
