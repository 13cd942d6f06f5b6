"""The command line that starts one node of a launch plan.

Every node is its own process, ``sys.executable -c "import sys; from MODULE import FUNC;
sys.exit(FUNC())" [args] --ros-args -r __node:=NAME [-r __ns:=NS] -p NAME:PARAM:=VALUE
...``, where ``MODULE:FUNC`` is the ``console_scripts`` entry point ``exec`` of the
installed distribution ``pkg``. (Parameters use the node-specific ``-p NAME:PARAM:=VALUE``
rule; rcl cannot express a namespaced node name there, so nodes with a namespace get the
plain ``-p PARAM:=VALUE`` rule, which is equivalent for a one-node process.)
"""

from __future__ import annotations

import functools
import importlib.metadata
import sys
from typing import Any, List, Tuple

import yaml

from .launch_file import LaunchFileError, NodeSpec

__all__ = ["format_param_value", "node_command", "resolve_executable"]


@functools.lru_cache(maxsize=None)  # the command line and the fork server's preload both ask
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
