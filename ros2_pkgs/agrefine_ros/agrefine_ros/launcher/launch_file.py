"""ROS 2 YAML launch files: the subset agrefine uses, parsed into a :class:`LaunchPlan`.

The same file also works with ``ros2 launch`` on a full ROS 2 (Jazzy or newer) install::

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

Supported substitutions: ``$(var NAME)`` (launch arguments), ``$(env NAME [default])`` and
``$(find-pkg-share PKG)`` (``share/PKG`` of the ament index, see
:func:`agrefine_ros.run_dir.find_package_share`); an unclosed (``$(var seed``) or nested
(``$(var $(var a))``) substitution is an error. Anything else (``include``, ``group``,
``respawn``, ...) is rejected with a :class:`LaunchFileError` that names the offending key.
"""

from __future__ import annotations

import os
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from agrefine.io.yaml_files import read_yaml

from ..run_dir import PackageNotFound, find_package_share

__all__ = [
    "LaunchArg",
    "LaunchFileError",
    "LaunchPlan",
    "NodeSpec",
    "load_launch_file",
    "parse_launch",
    "parse_launch_arguments",
]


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


_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_OUTPUTS = ("screen", "log", "both")
_NODE_KEYS = {"pkg", "exec", "name", "namespace", "param", "remap", "args", "output", "on_exit"}
_KNOWN_UNSUPPORTED = {"ros_args", "respawn", "respawn_delay", "launch-prefix", "env", "if",
                      "unless", "cwd", "exec_name", "emulate_tty", "launch_prefix"}


def _substitute(value: str, args: Mapping[str, str], where: str) -> str:
    """``value`` with every ``$(...)`` replaced; unclosed or nested ones are errors."""
    def repl(body: str) -> str:
        parts = body.split()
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
        if kind == "find-pkg-share":
            if len(rest) != 1:
                raise LaunchFileError(f"{where}: '$(find-pkg-share PKG)' takes exactly one name")
            try:
                return str(find_package_share(rest[0]))
            except PackageNotFound as exc:
                raise LaunchFileError(f"{where}: {exc}") from None
        raise LaunchFileError(
            f"{where}: unsupported substitution '$({body})' "
            "(only $(var NAME), $(env NAME [default]) and $(find-pkg-share PKG))")

    out, i = [], 0
    while (start := value.find("$(", i)) >= 0:
        end = value.find(")", start + 2)
        if end < 0:
            raise LaunchFileError(f"{where}: unclosed substitution '{value[start:]}' (no ')')")
        body = value[start + 2:end]
        if "(" in body:
            raise LaunchFileError(
                f"{where}: nested substitution in '{value[start:end + 1]}' "
                "(a substitution cannot contain '(' or another '$(')")
        out += [value[i:start], repl(body)]
        i = end + 1
    return "".join(out + [value[i:]])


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
    path = Path(path)
    data = read_yaml(path, LaunchFileError, "launch file")
    try:
        return parse_launch(data, launch_args, source=str(path))
    except LaunchFileError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise LaunchFileError(f"{path}: {exc}") from None
