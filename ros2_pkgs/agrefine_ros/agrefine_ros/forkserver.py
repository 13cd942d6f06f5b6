"""A pre-importing fork server ("zygote") for the launcher's node processes.

Every node process of a launch imports the same heavy modules (numpy, rclpy, the node module
and agrefine): eight node processes on two cores spend most of
their start-up on that. With the fork server the launcher starts one process (``python -c``
running :func:`serve`) before it starts any node; it imports numpy, rclpy and the node
modules of the plan once, then forks one child per node on request. A child (:func:`_child`)
makes itself what the plain path's ``python -c CODE ARGS`` process would be: its own session
(``setsid``), ``PR_SET_PDEATHSIG`` = SIGTERM, stdin/stdout/stderr = the descriptors the
launcher sent over the socket pair (``socket.send_fds``: /dev/null and the write ends of its
two pipes), the launcher's working directory, ``os.environ`` and ``sys.argv`` exactly as
``subprocess.Popen`` would give them, fresh stdio objects (unbuffered under
``PYTHONUNBUFFERED``, as ``python`` makes them), default signal dispositions; then it runs the
same ``CODE`` and ends with ``os._exit`` (the status of ``SystemExit``, 1 and a traceback for
an exception, as the interpreter would). The server reaps its children and reports each exit
status; the launcher holds a :class:`ForkedProcess` per node (``pid``, ``poll``, ``wait``,
``send_signal`` by PID, ``returncode`` as ``Popen``'s: ``-N`` for signal ``N``).

No fork happens in the launcher (it has threads): the server is started with
``subprocess.Popen`` (fork + exec), is single-threaded Python and starts no thread itself. Two
kinds of native threads exist in it all the same, and each is dealt with:

* OpenBLAS starts ``ncores - 1`` worker threads when numpy is imported, unless
  ``OPENBLAS_NUM_THREADS`` says otherwise: the server sets ``OPENBLAS_NUM_THREADS=1`` unless
  the environment sets it, and the nodes' ``os.environ`` has the value they run with (their
  arrays are small, and 8 processes share 2 cores);
* importing rclpy loads LTTng-UST (ROS ``tracetools``), whose constructor starts its listener
  threads (waiting for an LTTng session daemon): the server forks between LTTng-UST's own
  ``ust_before_fork`` and ``ust_after_fork_parent``/``ust_after_fork_child`` (what its
  ``liblttng-ust-fork.so`` does for ``fork()``), which hold its locks over the fork and start
  the child's listener threads anew.

If the launcher dies, the server gets SIGTERM (``PR_SET_PDEATHSIG``) and dies, and then each
node gets SIGTERM the same way: as on the plain path, no node outlives the launcher. If the
server dies while nodes run, they get SIGTERM and the launcher counts each as ended by it
(``-SIGTERM``) once its PID is gone.

The server can be started before the plan is known (``agrefine demo`` starts it first thing,
so that its imports overlap the demo's own): :meth:`ForkServer.preload` sends it more modules.

Protocol (``AF_UNIX`` ``SOCK_SEQPACKET``, one JSON object per message): launcher → server
``{"preload": [module, ...]}`` or ``{"id", "argv", "env", "cwd", "code"}`` with three
descriptors; server → launcher ``{"id", "pid"}`` (or ``{"id", "error"}``) per request and
``{"pid", "returncode"}`` per reaped child. Closing the socket ends the server.
"""

from __future__ import annotations

import ctypes
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from .run_dir import RUN_DIR_ENV

__all__ = ["ForkServer", "ForkedProcess", "serve", "set_parent_death_signal", "wanted"]

#: ``AGREFINE_FORK_SERVER=0`` in the launcher's environment: the plain ``Popen`` path (:func:`wanted`).
ENV_VAR = "AGREFINE_FORK_SERVER"
#: Imported before the plan's node modules; the last ones are what every rclpy node imports
#: lazily when it creates its node (its type-description service, its message type supports).
_PRELOAD = ("numpy", "rclpy", "numpy.random", "rosidl_generator_py", "service_msgs.msg",
            "type_description_interfaces.srv")
_MAX_MESSAGE = 1 << 20
#: Seconds :meth:`ForkServer.spawn` waits for the server's answer (a fork takes milliseconds; a
#: preload before it, imports of a second or so).
SPAWN_TIMEOUT = 60.0
_PR_SET_PDEATHSIG = 1


def wanted(no_fork_server: bool = False, env: Optional[Mapping[str, str]] = None) -> bool:
    """Whether a launch forks its nodes from the server: not if ``no_fork_server`` (the
    ``--no-fork-server`` option of ``agrefine launch`` and ``agrefine demo``), else
    ``$AGREFINE_FORK_SERVER`` of ``env`` (default ``os.environ``), true if unset
    (:func:`agrefine.env.env_flag`: a value neither true nor false is a user error)."""
    from agrefine.env import env_flag

    return not no_fork_server and env_flag(ENV_VAR, True, env)


try:
    _LIBC: Optional[ctypes.CDLL] = ctypes.CDLL(None, use_errno=True)  # loaded once, before any fork
except OSError:  # pragma: no cover
    _LIBC = None


def set_parent_death_signal(sig: int) -> None:
    """``prctl(PR_SET_PDEATHSIG, sig)``: this process gets ``sig`` when its parent dies (the
    fork server, the launcher's ``Popen`` children and the testbed's sessions use it)."""
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)


def _lttng_ust() -> Optional[ctypes.CDLL]:
    """The loaded LTTng-UST library (the one with the fork hooks), or None."""
    with open("/proc/self/maps") as f:
        paths = {line.split()[-1] for line in f if "liblttng-ust" in line}
    for path in sorted(paths):
        if re.search(r"/liblttng-ust(-[0-9a-f]+)?\.so[.\d]*$", path):
            lib = ctypes.CDLL(path)
            if hasattr(lib, "ust_before_fork"):
                return lib
    return None


def _send(sock: socket.socket, msg: dict, fds: Sequence[int] = ()) -> None:
    data = json.dumps(msg).encode()
    if fds:
        socket.send_fds(sock, [data], list(fds))
    else:
        sock.send(data)


# ---------------------------------------------------------------------------- the server
def serve(argv: Optional[Sequence[str]] = None) -> None:
    """The server's main: ``argv`` = ``[launcher pid, socket fd, module, ...]`` (``sys.argv[1:]``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    launcher_pid, sock_fd, modules = int(args[0]), int(args[1]), args[2:]
    set_parent_death_signal(signal.SIGTERM)
    if os.getppid() != launcher_pid:  # the launcher died before prctl
        os._exit(1)
    sock = socket.socket(fileno=sock_fd)
    _preload([*_PRELOAD, *modules])
    ust = _lttng_ust()
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    signal.set_wakeup_fd(wake_w)
    import select

    while True:
        readable, _, _ = select.select([sock, wake_r], [], [])
        if wake_r in readable:
            os.read(wake_r, 4096)
        _reap(sock)
        if sock not in readable:
            continue
        data, fds, flags, _ = socket.recv_fds(sock, _MAX_MESSAGE, 3)
        if not data:  # the launcher closed the socket (or died)
            os._exit(0)
        req, error = _request(data, fds, flags)
        if error is None and "preload" in req:
            _preload(req["preload"])
            ust = ust or _lttng_ust()  # a preloaded module may be the first to load LTTng-UST
        elif error is None:
            try:
                pid = _fork(ust)
            except OSError as exc:
                error = f"fork: {exc}"
            else:
                if pid == 0:
                    _child(req, fds, (sock.fileno(), wake_r, wake_w))
        for fd in fds:  # the child has its copies; nothing else keeps one
            os.close(fd)
        if error is not None:
            if isinstance(req, dict) and isinstance(req.get("id"), int):
                _send(sock, {"id": req["id"], "error": error})
            continue
        if "preload" not in req:
            _send(sock, {"id": req["id"], "pid": pid})


def _request(data: bytes, fds: Sequence[int], flags: int) -> Tuple[Any, Optional[str]]:
    """``(request, None)`` for a well-formed request, else ``(what was read, why it is refused)``:
    a preload is ``{"preload": [str, ...]}`` without descriptors; a fork request has an integer
    ``id``, ``argv`` (list of str), ``env`` (str -> str), ``cwd`` and ``code`` (str) and exactly
    three descriptors; nothing truncated."""
    if flags & (socket.MSG_TRUNC | socket.MSG_CTRUNC):
        return None, "request truncated"
    try:
        req = json.loads(data)
    except ValueError as exc:
        return None, f"not JSON: {exc}"
    if not isinstance(req, dict):
        return req, "not an object"
    if "preload" in req:
        ok = set(req) == {"preload"} and isinstance(req["preload"], list) \
            and all(isinstance(m, str) for m in req["preload"]) and not fds
        return req, None if ok else "a preload request is {\"preload\": [module, ...]} without descriptors"
    ok = (set(req) == {"id", "argv", "env", "cwd", "code"} and isinstance(req["id"], int)
          and isinstance(req["argv"], list) and all(isinstance(a, str) for a in req["argv"])
          and isinstance(req["env"], dict) and all(isinstance(k, str) and isinstance(v, str)
                                                   for k, v in req["env"].items())
          and isinstance(req["cwd"], str) and isinstance(req["code"], str))
    if not ok:
        return req, "a fork request has id (int), argv, env, cwd and code"
    if len(fds) != 3:
        return req, f"a fork request carries stdin, stdout and stderr, not {len(fds)} descriptors"
    return req, None


def _preload(modules: Sequence[str]) -> None:
    import gc
    import importlib

    for name in modules:
        try:  # a module that fails here fails again, with its traceback, in the node
            importlib.import_module(name)
        except BaseException:  # noqa: BLE001
            pass
    _load_type_supports()
    gc.freeze()  # the children's collector leaves the preloaded objects (and their pages) alone


def _load_type_supports() -> None:
    """Load the C type support of every message and service class imported so far (what
    rclpy does on a node's first publisher, subscription or service of that type)."""
    try:
        from rclpy.type_support import check_for_type_support
    except ImportError:
        return
    for name, module in list(sys.modules.items()):
        if not re.search(r"\.(msg|srv)\._[a-z0-9_]+$", name):
            continue
        for obj in list(vars(module).values()):
            if isinstance(obj, type) and obj.__module__ == name \
                    and hasattr(type(obj), "__import_type_support__"):
                try:
                    check_for_type_support(obj)
                except Exception:  # noqa: BLE001 - the node that uses it will say
                    pass


def _reap(sock: socket.socket) -> None:
    while True:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        _send(sock, {"pid": pid, "returncode": os.waitstatus_to_exitcode(status)})


def _fork(ust: Optional[ctypes.CDLL]) -> int:
    mask = ctypes.create_string_buffer(128)  # a sigset_t
    if ust is not None:
        ust.ust_before_fork(mask)
    pid = os.fork()
    if ust is not None:
        (ust.ust_after_fork_child if pid == 0 else ust.ust_after_fork_parent)(mask)
    return pid


def _child(req: dict, fds: Sequence[int], server_fds: Sequence[int]) -> None:
    """In the forked child: become the node process, run its code, ``os._exit``. Never returns."""
    status = 1
    try:
        zygote = os.getppid()
        os.setsid()
        set_parent_death_signal(signal.SIGTERM)
        if os.getppid() != zygote:
            os._exit(1)
        signal.set_wakeup_fd(-1)
        for fd in server_fds:
            os.close(fd)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
            os.close(fd)
        os.chdir(req["cwd"])
        os.environ.clear()
        os.environ.update(req["env"])
        sys.argv = list(req["argv"])
        _fresh_stdio(bool(req["env"].get("PYTHONUNBUFFERED")))
        status = _run(req["code"])
    except BaseException:  # noqa: BLE001 - the set-up failed: say why, in the node's stderr
        import traceback

        traceback.print_exc()
    finally:
        _flush()
        os._exit(status)


def _fresh_stdio(unbuffered: bool) -> None:
    """New ``sys.stdin/stdout/stderr`` on descriptors 0–2, as the interpreter makes them."""
    import io

    enc, out_errors = (sys.stdout.encoding, sys.stdout.errors) if sys.stdout else ("utf-8", "strict")

    def make(fd: int, mode: str, errors: str) -> io.TextIOWrapper:
        if mode == "r":
            raw = io.FileIO(fd, "r", closefd=False)
            return io.TextIOWrapper(io.BufferedReader(raw), encoding=enc, errors=errors)
        raw = io.FileIO(fd, "w", closefd=False)
        buf = raw if unbuffered else io.BufferedWriter(raw)
        return io.TextIOWrapper(buf, encoding=enc, errors=errors, write_through=unbuffered,
                                line_buffering=fd == 2 and not unbuffered)

    sys.stdin, sys.stdout, sys.stderr = make(0, "r", out_errors), make(1, "w", out_errors), \
        make(2, "w", "backslashreplace")
    sys.__stdin__, sys.__stdout__, sys.__stderr__ = sys.stdin, sys.stdout, sys.stderr


def _run(code: str) -> int:
    """Run ``code`` as ``python -c`` would in ``__main__``; its exit status."""
    import atexit
    import builtins
    import types

    main = types.ModuleType("__main__")
    main.__builtins__ = builtins  # type: ignore[attr-defined]
    sys.modules["__main__"] = main
    try:
        exec(compile(code, "<string>", "exec"), main.__dict__)
        status = 0
    except SystemExit as exc:
        status = _exit_code(exc.code)
    except BaseException:  # noqa: BLE001 - what the interpreter prints for an uncaught one
        import traceback

        traceback.print_exc()
        status = 1
    atexit._run_exitfuncs()
    return status


def _exit_code(code: object) -> int:
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass


# -------------------------------------------------------------------------- the client
class ForkedProcess:
    """A node forked by the :class:`ForkServer`, with the part of ``Popen``'s interface the
    launcher uses: ``pid``, ``returncode``, ``poll()``, ``wait()``, ``send_signal()`` (by PID,
    a no-op once the exit was reported), ``stdout``/``stderr`` (the read ends, binary)."""

    def __init__(self, server: "ForkServer", pid: int, stdout, stderr) -> None:
        self.server, self.pid, self.stdout, self.stderr = server, pid, stdout, stderr
        self.returncode: Optional[int] = None
        self._done = threading.Event()
        self._start = _start_time(pid)

    def _exited(self, returncode: int) -> None:
        self.returncode = returncode
        self._done.set()

    def poll(self) -> Optional[int]:
        if self.returncode is None and self.server.lost:
            now = _start_time(self.pid)
            if now is None or now != self._start:  # its server died: PR_SET_PDEATHSIG sent it SIGTERM
                self._exited(-signal.SIGTERM)
        return self.returncode

    def wait(self, timeout: Optional[float] = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(str(self.pid), timeout)
            self._done.wait(0.05 if left is None else min(0.05, left))
        return self.returncode  # type: ignore[return-value]

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)


def _terminate(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        pass


def _start_time(pid: int) -> Optional[str]:
    """Field 22 of ``/proc/<pid>/stat`` (None if gone or a zombie): a PID's identity."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return None if fields[0] in ("Z", "X") else fields[19]


class ForkServer:
    """The launcher's side: starts :func:`serve` with ``python`` and environment ``env``
    (plus ``OPENBLAS_NUM_THREADS=1`` if unset) preloading ``modules``, forks nodes
    (:meth:`spawn`). ``on_exit()`` is called (from its reader thread) after each exit report."""

    def __init__(self, python: str, env: Mapping[str, str], modules: Sequence[str],
                 on_exit: Callable[[], None] = lambda: None) -> None:
        self.python, self.base_env = python, dict(env)
        self.modules = set(modules)
        self.env = dict(env)
        self.env.setdefault("OPENBLAS_NUM_THREADS", "1")
        self.on_exit = on_exit
        self.closed = False
        self.lost = False
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        code = "import sys; from agrefine_ros.forkserver import serve; serve()"
        self.proc = subprocess.Popen(
            [python, "-c", code, str(os.getpid()), str(theirs.fileno()), *modules], env=self.env,
            stdin=subprocess.DEVNULL, pass_fds=(theirs.fileno(),), start_new_session=True)
        theirs.close()
        self.sock = ours
        self._lock = threading.Lock()
        self._next = 0
        self._replies: Dict[int, Tuple[threading.Event, dict]] = {}
        self._children: Dict[int, ForkedProcess] = {}
        self._early: Dict[int, int] = {}  # exits reported before spawn() registered the pid
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        try:
            self._read_replies()
        except (ValueError, KeyError, TypeError):  # not the server's protocol: treat it as gone
            pass
        with self._lock:
            self.lost = True
            for event, box in self._replies.values():
                box["error"] = "the fork server exited"
                event.set()
        self.on_exit()

    def _read_replies(self) -> None:
        while True:
            try:
                data = self.sock.recv(_MAX_MESSAGE)
            except OSError:
                data = b""
            if not data:
                return
            msg = json.loads(data)
            with self._lock:
                if "id" in msg:
                    entry = self._replies.pop(msg["id"], None)
                    if entry is not None:
                        entry[1].update(msg)
                        entry[0].set()
                    elif "pid" in msg:  # spawn() gave up waiting and reported the node as not started
                        _terminate(msg["pid"])
                elif "returncode" in msg:
                    child = self._children.pop(msg["pid"], None)
                    if child is None:
                        self._early[msg["pid"]] = msg["returncode"]
                    else:
                        child._exited(msg["returncode"])
            if "returncode" in msg:
                self.on_exit()

    def serves(self, python: str, env: Mapping[str, str]) -> bool:
        """Whether this server can fork the nodes of a launcher with ``python`` and ``env``: the
        same interpreter and start-up environment (``AGREFINE_RUN_DIR`` aside, which a node
        reads from its ``os.environ`` only), and still running."""
        def base(e: Mapping[str, str]) -> dict:
            return {k: v for k, v in e.items() if k != RUN_DIR_ENV}
        return (not self.lost and not self.closed and python == self.python
                and base(env) == base(self.base_env))

    def preload(self, modules: Sequence[str]) -> None:
        """Have the server import ``modules`` (and their type supports) before the next fork."""
        new = [m for m in modules if m not in self.modules]
        if new:
            self.modules.update(new)
            _send(self.sock, {"preload": new})

    def spawn(self, cmd: List[str], env: Mapping[str, str], cwd: str,
              stdio: Tuple[int, int, int], stdout, stderr) -> ForkedProcess:
        """Fork ``cmd`` (``[python, "-c", CODE, *args]``, what ``Popen`` would run) with
        ``env``, ``cwd`` and descriptors ``stdio`` (0, 1, 2 of the child; the caller closes
        its copies); ``stdout``/``stderr``: the read ends the handle carries."""
        if len(cmd) < 3 or cmd[1] != "-c":
            raise ValueError(f"the fork server runs only 'python -c CODE ...' commands, not {cmd[:2]}")
        event, box = threading.Event(), {}
        with self._lock:
            if self.lost:
                raise OSError("the fork server exited")
            self._next += 1
            rid = self._next
            self._replies[rid] = (event, box)
        env = {**env, "OPENBLAS_NUM_THREADS": self.env["OPENBLAS_NUM_THREADS"]}
        try:
            _send(self.sock, {"id": rid, "argv": ["-c", *cmd[3:]], "env": env, "cwd": cwd,
                              "code": cmd[2]}, stdio)
            if not event.wait(SPAWN_TIMEOUT):  # the server is alive but does not answer
                box.setdefault("error", f"the fork server did not answer in {SPAWN_TIMEOUT:g} s")
        except OSError as exc:
            box.setdefault("error", f"the fork server cannot be reached: {exc}")
        with self._lock:
            self._replies.pop(rid, None)
        if "error" in box:
            raise OSError(box["error"])
        child = ForkedProcess(self, box["pid"], stdout, stderr)
        with self._lock:
            self._children[child.pid] = child
            if child.pid in self._early:
                child._exited(self._early.pop(child.pid))
        return child

    def close(self, timeout: float = 5.0) -> Optional[int]:
        """End the server (close the socket; SIGKILL after ``timeout`` s); its exit status.
        Closing it again returns the same status."""
        if self.closed:
            return self.proc.returncode
        self.closed = True
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        try:
            status = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            status = self.proc.wait()
        self._reader.join(2.0)
        self.sock.close()
        return status
