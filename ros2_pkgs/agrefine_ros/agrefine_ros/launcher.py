"""A small launcher for ROS 2 YAML launch files, without ``launch``/``launch_ros``.

The PyPI ROS wheels have no ``ros2 launch``; this module runs the subset of the ROS 2 YAML
launch format that agrefine uses, so the same file also works with ``ros2 launch`` on a
full ROS 2 (Jazzy or newer) install::

    launch:
    - arg:
        name: problem
        default: config/building8.yaml
    - node:
        pkg: agrefine_ros
        exec: subsystem_node
        name: S1
        namespace: agrefine          # optional
        param:
        - {name: problem, value: $(var problem)}
        - {name: subsystem, value: S1}
        remap:                       # optional
        - {from: chatter, to: /other}
        args: "--verbose"            # optional, extra argv before --ros-args
        output: screen               # screen (default) | log | both
    - node:
        pkg: agrefine_ros
        exec: coordinator_node
        name: coordinator
        on_exit: shutdown            # launch >= 3.4 (Jazzy) supports this in YAML too

Supported substitutions: ``$(var NAME)`` (launch arguments) and ``$(env NAME [default])``.
Anything else (``include``, ``group``, ``respawn``, ``$(find-pkg-share ...)``, ...) is
rejected with a :class:`LaunchFileError` that names the offending key.

Execution: every node is its own process, ``sys.executable -c "import sys; from MODULE
import FUNC; sys.exit(FUNC())" [args] --ros-args -r __node:=NAME [-r __ns:=NS] -p
NAME:PARAM:=VALUE ...``, where ``MODULE:FUNC`` is the ``console_scripts`` entry point
``exec`` of the installed distribution ``pkg``. (Parameters use the node-specific
``-p NAME:PARAM:=VALUE`` rule; rcl cannot express a namespaced node name there, so nodes
with a namespace get the plain ``-p PARAM:=VALUE`` rule, which is equivalent for a
one-node process.) Children get :func:`agrefine_ros.rosenv.ros_environment` plus
``AGREFINE_RUN_DIR``, run in their own session (so a terminal's Ctrl-C reaches only the
launcher) and get SIGTERM if the launcher dies. Their output is streamed line by line as
``[name] line`` and also written to ``<run_dir>/log/<name>.log``.

Stopping: on SIGINT/SIGTERM, or when a node marked ``on_exit: shutdown`` exits, every
remaining child gets SIGTERM, then SIGKILL after ``--sigterm-timeout`` seconds. Any other
node's exit (also a crash or a kill) is only logged with its status and the run goes on
(as in ``ros2 launch``): e.g. a subsystem node killed after it published its controller
does not stop the coordinator. Exit status of :func:`launch_main`:

* the ``on_exit: shutdown`` node's status, if it exited by itself (a signal ``N`` maps to
  ``128 + N``);
* if every node exited by itself and none has ``on_exit: shutdown``: 0 if all exited with
  0, else 1;
* 130 on SIGINT (Ctrl-C), 143 on SIGTERM;
* 2 for a malformed launch file or bad command line (``agrefine: error: ...``).
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import datetime as _dt
import importlib.metadata
import os
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Dict, List, Mapping, Optional, Sequence, Tuple

import yaml

from .rosenv import ros_environment

__all__ = [
    "LaunchArg",
    "LaunchFileError",
    "LaunchPlan",
    "Launcher",
    "NodeSpec",
    "format_param_value",
    "launch_main",
    "load_launch_file",
    "make_run_dir",
    "node_command",
    "parse_launch",
    "parse_launch_arguments",
    "resolve_executable",
]

PROG = "agrefine launch"


class LaunchFileError(ValueError):
    """A launch file (or a launch argument) is malformed; the message names the key."""


@dataclass
class LaunchArg:
    """A declared launch argument (``- arg: {name, default, description}``)."""

    name: str
    default: Optional[str] = None
    description: str = ""


@dataclass
class NodeSpec:
    """One ``node`` entry, with substitutions already applied."""

    pkg: str
    exec: str
    name: str
    namespace: str = ""
    params: List[Tuple[str, Any]] = field(default_factory=list)
    remaps: List[Tuple[str, str]] = field(default_factory=list)
    args: List[str] = field(default_factory=list)
    output: str = "screen"
    on_exit_shutdown: bool = False
    where: str = ""  # key path in the launch file, for error messages


@dataclass
class LaunchPlan:
    """A parsed launch file: resolved argument values and the nodes to start, in order."""

    args: Dict[str, str]
    nodes: List[NodeSpec]
    source: str = "<string>"


# --- parsing -----------------------------------------------------------------------------

_SUBST = re.compile(r"\$\(([^()]*)\)")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_OUTPUTS = ("screen", "log", "both")
_NODE_KEYS = {"pkg", "exec", "name", "namespace", "param", "remap", "args", "output", "on_exit"}
_KNOWN_UNSUPPORTED = {"ros_args", "respawn", "respawn_delay", "launch-prefix", "env", "if",
                      "unless", "cwd", "exec_name", "emulate_tty", "launch_prefix"}


def _substitute(value: str, args: Mapping[str, str], where: str) -> str:
    def repl(match: "re.Match[str]") -> str:
        parts = match.group(1).split()
        if not parts:
            raise LaunchFileError(f"{where}: empty substitution '$()'")
        kind, rest = parts[0], parts[1:]
        if kind == "var":
            if len(rest) != 1:
                raise LaunchFileError(f"{where}: '$(var NAME)' takes exactly one name")
            if rest[0] not in args:
                raise LaunchFileError(
                    f"{where}: unknown launch argument '{rest[0]}' in '$(var {rest[0]})' "
                    f"(declared: {', '.join(sorted(args)) or 'none'})")
            return args[rest[0]]
        if kind == "env":
            if len(rest) not in (1, 2):
                raise LaunchFileError(f"{where}: '$(env NAME [default])' takes 1 or 2 words")
            if rest[0] in os.environ:
                return os.environ[rest[0]]
            if len(rest) == 2:
                return rest[1]
            raise LaunchFileError(f"{where}: environment variable '{rest[0]}' is not set")
        raise LaunchFileError(
            f"{where}: unsupported substitution '$({match.group(1)})' "
            "(only $(var NAME) and $(env NAME [default]))")

    return _SUBST.sub(repl, value)


def _scalar_str(value: Any, where: str, args: Mapping[str, str]) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return _substitute(str(value), args, where)
    raise LaunchFileError(f"{where}: expected a string, got {type(value).__name__}")


def _param_value(value: Any, args: Mapping[str, str], where: str) -> Any:
    if isinstance(value, str):
        return _substitute(value, args, where)
    if isinstance(value, (bool, int, float)):
        return value
    if isinstance(value, list):
        if any(isinstance(v, (dict, list)) for v in value):
            raise LaunchFileError(
                f"{where}: nested parameter groups are not supported; use dotted names")
        return [_param_value(v, args, f"{where}[{i}]") for i, v in enumerate(value)]
    if value is None:
        raise LaunchFileError(f"{where}: missing value")
    raise LaunchFileError(f"{where}: unsupported parameter value of type {type(value).__name__}")


def _mapping(obj: Any, where: str) -> dict:
    if not isinstance(obj, dict):
        raise LaunchFileError(f"{where}: expected a mapping, got {type(obj).__name__}")
    return obj


def _check_keys(obj: dict, allowed: set, where: str) -> None:
    for key in obj:
        if key not in allowed:
            hint = (" (valid ROS 2 launch key, but not supported by the agrefine launcher)"
                    if key in _KNOWN_UNSUPPORTED else "")
            raise LaunchFileError(
                f"{where}.{key}: unknown key{hint}; allowed: {', '.join(sorted(allowed))}")


def _required(obj: dict, key: str, where: str) -> Any:
    if key not in obj or obj[key] is None or obj[key] == "":
        raise LaunchFileError(f"{where}.{key}: missing required key")
    return obj[key]


def parse_launch_arguments(items: Sequence[str]) -> Dict[str, str]:
    """Parse command-line launch arguments ``name:=value`` into a dict."""
    result: Dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not _NAME.match(name):
            raise LaunchFileError(f"launch argument '{item}': expected NAME:=VALUE")
        result[name] = value
    return result


def parse_launch(data: Any, launch_args: Optional[Mapping[str, str]] = None,
                 source: str = "<string>") -> LaunchPlan:
    """Validate a loaded YAML launch document and return its :class:`LaunchPlan`.

    ``launch_args`` are the ``name:=value`` overrides; every override must be declared by
    an ``arg`` entry, and every ``arg`` without ``default`` must be overridden.
    Raises :class:`LaunchFileError` naming the key on any problem.
    """
    overrides = dict(launch_args or {})
    top = _mapping(data, source)
    if "launch" not in top:
        raise LaunchFileError(f"{source}: missing top-level key 'launch'")
    _check_keys(top, {"launch"}, source)
    entries = top.get("launch")
    if not isinstance(entries, list):
        raise LaunchFileError(f"{source}: 'launch' must be a list of entries")
    values: Dict[str, str] = {}
    declared: set = set()
    nodes: List[NodeSpec] = []
    for i, entry in enumerate(entries):
        where = f"launch[{i}]"
        entry = _mapping(entry, where)
        if len(entry) != 1:
            raise LaunchFileError(
                f"{where}: each entry must have exactly one key (arg or node), got "
                f"{', '.join(map(str, entry)) or 'none'}")
        (kind, body), = entry.items()
        if kind == "arg":
            where = f"{where}.arg"
            body = _mapping(body, where)
            _check_keys(body, {"name", "default", "description"}, where)
            name = str(_required(body, "name", where))
            if not _NAME.match(name):
                raise LaunchFileError(f"{where}.name: invalid argument name '{name}'")
            if name in declared:
                raise LaunchFileError(f"{where}.name: argument '{name}' declared twice")
            declared.add(name)
            if name in overrides:
                values[name] = overrides[name]
            elif body.get("default") is not None:
                values[name] = _scalar_str(body["default"], f"{where}.default", values)
            else:
                raise LaunchFileError(
                    f"{where}: launch argument '{name}' has no default; pass {name}:=VALUE")
        elif kind == "node":
            nodes.append(_parse_node(body, values, f"{where}.node"))
        else:
            raise LaunchFileError(
                f"{where}.{kind}: unsupported entry (the agrefine launcher knows arg, node)")
    unknown = sorted(set(overrides) - declared)
    if unknown:
        raise LaunchFileError(
            f"launch argument(s) {', '.join(unknown)} not declared in {source} "
            f"(declared: {', '.join(sorted(declared)) or 'none'})")
    names: Dict[str, str] = {}
    for spec in nodes:
        fq = f"{spec.namespace}/{spec.name}"
        if fq in names:
            raise LaunchFileError(
                f"{spec.where}.name: duplicate node name '{spec.name}' (also {names[fq]})")
        names[fq] = spec.where
    if not nodes:
        raise LaunchFileError(f"{source}: no node entries")
    return LaunchPlan(args=values, nodes=nodes, source=source)


def _parse_node(body: Any, args: Mapping[str, str], where: str) -> NodeSpec:
    body = _mapping(body, where)
    _check_keys(body, _NODE_KEYS, where)
    pkg = _scalar_str(_required(body, "pkg", where), f"{where}.pkg", args)
    exe = _scalar_str(_required(body, "exec", where), f"{where}.exec", args)
    name = _scalar_str(body.get("name", exe), f"{where}.name", args)
    if not re.match(r"^[A-Za-z][A-Za-z0-9_]*$", name):
        raise LaunchFileError(f"{where}.name: invalid ROS node name '{name}'")
    namespace = ""
    if body.get("namespace") not in (None, ""):
        namespace = _scalar_str(body["namespace"], f"{where}.namespace", args)
        if not namespace.startswith("/"):
            namespace = "/" + namespace
        namespace = namespace.rstrip("/")
        if not re.match(r"^(/[A-Za-z][A-Za-z0-9_]*)*$", namespace):
            raise LaunchFileError(f"{where}.namespace: invalid namespace '{namespace}'")
    params: List[Tuple[str, Any]] = []
    raw_params = body.get("param", [])
    if not isinstance(raw_params, list):
        raise LaunchFileError(f"{where}.param: expected a list of {{name, value}}")
    for j, p in enumerate(raw_params):
        pw = f"{where}.param[{j}]"
        p = _mapping(p, pw)
        if "from" in p:
            raise LaunchFileError(f"{pw}.from: parameter files are not supported")
        _check_keys(p, {"name", "value"}, pw)
        pname = _scalar_str(_required(p, "name", pw), f"{pw}.name", args)
        if not re.match(r"^[A-Za-z_][A-Za-z0-9_.]*$", pname):
            raise LaunchFileError(f"{pw}.name: invalid parameter name '{pname}'")
        if "value" not in p:
            raise LaunchFileError(f"{pw}.value: missing required key")
        params.append((pname, _param_value(p["value"], args, f"{pw}.value")))
    remaps: List[Tuple[str, str]] = []
    raw_remaps = body.get("remap", [])
    if not isinstance(raw_remaps, list):
        raise LaunchFileError(f"{where}.remap: expected a list of {{from, to}}")
    for j, r in enumerate(raw_remaps):
        rw = f"{where}.remap[{j}]"
        r = _mapping(r, rw)
        _check_keys(r, {"from", "to"}, rw)
        remaps.append((_scalar_str(_required(r, "from", rw), f"{rw}.from", args),
                       _scalar_str(_required(r, "to", rw), f"{rw}.to", args)))
    extra: List[str] = []
    if body.get("args") not in (None, ""):
        try:
            extra = shlex.split(_scalar_str(body["args"], f"{where}.args", args))
        except ValueError as exc:
            raise LaunchFileError(f"{where}.args: {exc}") from None
    output = _scalar_str(body.get("output", "screen"), f"{where}.output", args)
    if output not in _OUTPUTS:
        raise LaunchFileError(
            f"{where}.output: expected one of {', '.join(_OUTPUTS)}, got '{output}'")
    on_exit = body.get("on_exit")
    if on_exit is not None and on_exit != "shutdown":
        raise LaunchFileError(f"{where}.on_exit: only 'shutdown' is supported, got '{on_exit}'")
    return NodeSpec(pkg=pkg, exec=exe, name=name, namespace=namespace, params=params,
                    remaps=remaps, args=extra, output=output,
                    on_exit_shutdown=on_exit == "shutdown", where=where)


def load_launch_file(path: os.PathLike | str,
                     launch_args: Optional[Mapping[str, str]] = None) -> LaunchPlan:
    """Read and validate a YAML launch file (see :func:`parse_launch`)."""
    from agrefine.problem import read_yaml

    path = Path(path)
    data = read_yaml(path, LaunchFileError, "launch file")
    return parse_launch(data, launch_args, source=str(path))


# --- commands ----------------------------------------------------------------------------

def resolve_executable(pkg: str, exe: str, where: str = "node") -> Tuple[str, str]:
    """Return ``(module, attr)`` of console script ``exe`` of installed distribution ``pkg``."""
    try:
        dist = importlib.metadata.distribution(pkg)
    except importlib.metadata.PackageNotFoundError:
        raise LaunchFileError(f"{where}.pkg: no installed Python distribution '{pkg}'") from None
    scripts = [ep for ep in dist.entry_points if ep.group == "console_scripts"]
    for ep in scripts:
        if ep.name == exe:
            if not ep.attr:
                raise LaunchFileError(f"{where}.exec: entry point '{ep.value}' has no function")
            return ep.module, ep.attr
    raise LaunchFileError(
        f"{where}.exec: package '{pkg}' has no console script '{exe}' "
        f"(available: {', '.join(sorted(e.name for e in scripts)) or 'none'})")


def format_param_value(value: Any) -> str:
    """Render a parameter value for an rcl ``-p NAME:=VALUE`` rule (rcl reads it as YAML).

    Strings that YAML reads as a scalar are passed as-is (``"5"`` becomes an integer, as in
    ``ros2 launch``); others (``"a: b"``, ``""``) are quoted so that they stay strings.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(format_param_value(v) for v in value) + "]"
    text = str(value)
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError:
        loaded = None
    if text.strip() == text and isinstance(loaded, (str, int, float, bool)) \
            and "," not in text and "#" not in text:
        return text
    return yaml.safe_dump(text, default_style="'").strip().removesuffix("\n...").strip()


def node_command(spec: NodeSpec, python: str = sys.executable) -> List[str]:
    """The argv that starts ``spec`` with ``python`` (see the module docstring)."""
    module, attr = resolve_executable(spec.pkg, spec.exec, spec.where or "node")
    head = attr.split(".")[0]
    code = (f"import sys; from {module} import {head}; "
            f"sys.exit({attr}())")
    cmd = [python, "-c", code, *spec.args, "--ros-args", "-r", f"__node:={spec.name}"]
    if spec.namespace:
        cmd += ["-r", f"__ns:={spec.namespace}"]
    for src, dst in spec.remaps:
        cmd += ["-r", f"{src}:={dst}"]
    for pname, pvalue in spec.params:
        target = f"{pname}" if spec.namespace else f"{spec.name}:{pname}"
        cmd += ["-p", f"{target}:={format_param_value(pvalue)}"]
    return cmd


def make_run_dir(base: os.PathLike | str = "runs", when: Optional[_dt.datetime] = None) -> Path:
    """Create and return ``<base>/<YYYYmmdd-HHMMSS>`` (``-2``, ``-3``… if it exists)."""
    stamp = (when or _dt.datetime.now()).strftime("%Y%m%d-%H%M%S")
    base = Path(base)
    base.mkdir(parents=True, exist_ok=True)
    candidate, n = base / stamp, 1
    while True:
        try:
            candidate.mkdir()
            return candidate
        except FileExistsError:
            n += 1
            candidate = base / f"{stamp}-{n}"


# --- supervision -------------------------------------------------------------------------

_PR_SET_PDEATHSIG = 1
try:
    _LIBC = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
except OSError:  # pragma: no cover
    _LIBC = None


def _child_setup() -> None:  # runs in the child between fork and exec
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def _status(returncode: int) -> int:
    return 128 - returncode if returncode < 0 else returncode


@dataclass
class _Child:
    spec: NodeSpec
    proc: subprocess.Popen
    threads: List[threading.Thread]
    log: IO[str]
    returncode: Optional[int] = None


class Launcher:
    """Starts the nodes of a :class:`LaunchPlan` and supervises them (see module docs).

    ``run()`` blocks and returns the launch's exit status. ``request_stop(signum)`` may be
    called from a signal handler or another thread.
    """

    def __init__(self, plan: LaunchPlan, run_dir: os.PathLike | str, *,
                 env: Optional[Mapping[str, str]] = None, sigterm_timeout: float = 5.0,
                 stdout: Optional[IO[str]] = None, stderr: Optional[IO[str]] = None,
                 python: str = sys.executable) -> None:
        self.plan = plan
        self.run_dir = Path(run_dir).resolve()
        self.sigterm_timeout = sigterm_timeout
        self.python = python
        self.out = stdout or sys.stdout
        self.err = stderr or sys.stderr
        self.env = ros_environment(env)
        self.env["AGREFINE_RUN_DIR"] = str(self.run_dir)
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
              log: IO[str]) -> None:
        for raw in iter(stream.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip("\r\n")
            with self._lock:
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
        for spec, cmd in commands:
            log = open(logdir / f"{spec.name}.log", "w", encoding="utf-8")
            proc = subprocess.Popen(
                cmd, env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.PIPE, start_new_session=True, preexec_fn=_child_setup)
            show = spec.output in ("screen", "both")
            threads = [
                threading.Thread(target=self._pump, daemon=True,
                                 args=(spec.name, proc.stdout, self.out if show else None, log)),
                threading.Thread(target=self._pump, daemon=True,
                                 args=(spec.name, proc.stderr, self.err if show else None, log)),
            ]
            for t in threads:
                t.start()
            self.children.append(_Child(spec, proc, threads, log))
            self.say(f"started {spec.name} (pid {proc.pid})")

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

    def _signal(self, child: _Child, sig: int) -> None:
        try:
            child.proc.send_signal(sig)  # by PID; a no-op if already reaped
        except ProcessLookupError:
            pass

    def run(self) -> int:
        """Start, supervise until done, stop everything; return the exit status."""
        result: Optional[int] = None
        try:
            self.start()
            while result is None:
                if self._stop_signum is not None:
                    self.say(f"received {signal.Signals(self._stop_signum).name}, stopping")
                    result = 128 + self._stop_signum
                    break
                for c in self.children:
                    if c.returncode is not None:
                        continue
                    rc = c.proc.poll()
                    if rc is None:
                        continue
                    c.returncode = rc
                    self.say(f"{c.spec.name} (pid {c.proc.pid}) exited with status {_status(rc)}")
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
                    self._wake.wait(0.05)
                    self._wake.clear()
        finally:
            self.stop_all()
        return result


def _build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Run a ROS 2 YAML launch file.")
    p.add_argument("launch_file", help="YAML launch file")
    p.add_argument("launch_args", nargs="*", metavar="name:=value", help="launch arguments")
    p.add_argument("--dry-run", action="store_true", help="print the commands, start nothing")
    p.add_argument("--run-dir", help="run directory (default: runs/<timestamp>)")
    p.add_argument("--sigterm-timeout", type=float, default=5.0,
                   help="seconds between SIGTERM and SIGKILL when stopping (default 5)")
    return p


class _ArgError(Exception):
    pass


def launch_main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI: ``agrefine launch FILE [name:=value ...] [--dry-run] [--run-dir DIR]``."""
    parser = _build_parser()

    def _error(message: str) -> None:
        raise _ArgError(message)

    parser.error = _error  # type: ignore[method-assign]
    try:
        opts = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
        plan = load_launch_file(opts.launch_file, parse_launch_arguments(opts.launch_args))
        if opts.dry_run:
            run_dir = Path(opts.run_dir or "runs/<timestamp>")
            print(f"# AGREFINE_RUN_DIR={run_dir}")
            for spec in plan.nodes:
                flag = "  # on_exit: shutdown" if spec.on_exit_shutdown else ""
                print(f"[{spec.name}] {shlex.join(node_command(spec))}{flag}")
            return 0
        for spec in plan.nodes:  # resolve everything before creating the run directory
            node_command(spec)
    except (LaunchFileError, _ArgError) as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
        return 2
    if opts.run_dir:
        run_dir = Path(opts.run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
    else:
        run_dir = make_run_dir("runs")
    launcher = Launcher(plan, run_dir, sigterm_timeout=opts.sigterm_timeout)
    launcher.say(f"run directory {launcher.run_dir}")

    def _handler(signum: int, _frame: Any) -> None:
        launcher.request_stop(signum)

    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        status = launcher.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    launcher.say(f"exit status {status}")
    return status


if __name__ == "__main__":
    sys.exit(launch_main())
