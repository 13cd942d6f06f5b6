"""Where the nodes of one run write their files, and where installed packages keep theirs.

The run directory has one parameter row and one default, both here:

* :data:`RUN_DIR_PARAM`: the ``run_dir`` parameter every node that writes files declares
  (in its ``PARAMETERS`` table); the launch files pass their ``run_dir`` argument to it.
* :func:`default_run_dir`: its default — ``$AGREFINE_RUN_DIR`` if set (agrefine's launcher sets
  it for its nodes, as ``$AGREFINE_KEYSTORE`` is the ``keystore`` parameter's default), else
  :func:`group_run_dir`, ``<ROS_HOME>/agrefine/<YYYYmmdd-HHMMSS>-<pgid>`` (``ROS_HOME``
  defaults to ``~/.ros``), named after the start time and id of the process *group*: the nodes
  of one ``ros2 launch`` (or of one shell script) share a process group, so they share the
  directory without being told; nodes started by hand in separate terminals get one each (pass
  ``-p run_dir:=DIR``). Why there: it is the one place every way of starting a node can agree on
  without being told (``ros2 launch`` tells a node nothing), ROS's own home for run data, and
  writable from any working directory.
* :func:`make_run_dir`: a launcher's (``agrefine launch``, ``agrefine demo``, ``agrefine
  testbed``) directory when none is given: that default made new (``-2``, ``-3``… appended if a
  run of the same process group already took the name).
* :func:`resolve_run_dir`: a ``run_dir`` parameter value, or the default.
* :func:`group_identity`: ``<pgid>-<start ticks>``, the process group of this run.
* :func:`find_package_share`: ``$(find-pkg-share PKG)``, the ``share/PKG`` directory of the
  first prefix of ``AMENT_PREFIX_PATH`` (then ``sys.prefix``) whose ament index lists ``PKG``.

No rclpy import.
"""
from __future__ import annotations

import datetime as _dt
import os
import sys
from pathlib import Path
from typing import List, Optional

from .params import Param

__all__ = ["RUN_DIR_ENV", "RUN_DIR_PARAM", "PackageNotFound", "default_run_dir", "find_package_share",
           "group_identity", "group_run_dir", "make_run_dir", "resolve_run_dir", "ros_home"]

#: Environment variable read when a node's ``run_dir`` parameter is empty.
RUN_DIR_ENV = "AGREFINE_RUN_DIR"
RUN_DIR_PARAM = Param("run_dir", "", "run directory (default $AGREFINE_RUN_DIR, else "
                                     "$ROS_HOME/agrefine/<start>-<pgid> of the process group)")


class PackageNotFound(LookupError):
    """No prefix of the ament index lists the package."""


def ros_home() -> Path:
    """``$ROS_HOME``, else ``~/.ros`` (ROS 2's own rule)."""
    return Path(os.environ.get("ROS_HOME") or Path.home() / ".ros")


def _start_ticks(pid: int) -> Optional[int]:
    """Start time of process ``pid`` in clock ticks after boot (/proc), None if unknown."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])  # field 22
    except (OSError, ValueError, IndexError):
        return None


def _started(pid: int) -> Optional[_dt.datetime]:
    """Start time of process ``pid``, None if unknown."""
    ticks = _start_ticks(pid)
    try:
        btime = next(int(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                     if line.startswith("btime "))
    except (OSError, ValueError, IndexError, StopIteration):
        return None
    return None if ticks is None else _dt.datetime.fromtimestamp(btime + ticks / os.sysconf("SC_CLK_TCK"))


def group_identity() -> Optional[str]:
    """``<pgid>-<start ticks of the group leader>``: this process group, unique over time (a
    recycled pgid has another start); None if the leader is gone or /proc unreadable."""
    pgid = os.getpgid(0)
    ticks = _start_ticks(pgid)
    return None if ticks is None else f"{pgid}-{ticks}"


def group_run_dir() -> Path:
    """``<ROS_HOME>/agrefine/<start>-<pgid>`` of this process group; not created."""
    pgid = os.getpgid(0)
    started = _started(pgid) or _dt.datetime.now()
    return ros_home() / "agrefine" / f"{started:%Y%m%d-%H%M%S}-{pgid}"


def default_run_dir() -> Path:
    """The run directory when ``run_dir`` is unset (see the module docstring); not created."""
    return Path(os.environ[RUN_DIR_ENV]) if os.environ.get(RUN_DIR_ENV) else group_run_dir()


def resolve_run_dir(value: str) -> Path:
    """``Path(value)`` if non-empty, else :func:`default_run_dir`."""
    return Path(value) if value else default_run_dir()


def make_run_dir(given: Optional[str] = None) -> Path:
    """A launcher's run directory, created: ``given`` (may exist), else ``$AGREFINE_RUN_DIR``
    (may exist), else :func:`group_run_dir` made new (``-2``, ``-3``… if taken)."""
    if given or os.environ.get(RUN_DIR_ENV):
        path = Path(given or os.environ[RUN_DIR_ENV])
        path.mkdir(parents=True, exist_ok=True)
        return path.resolve()
    base = group_run_dir()
    base.parent.mkdir(parents=True, exist_ok=True)
    candidate, n = base, 1
    while True:
        try:
            candidate.mkdir()
            return candidate.resolve()
        except FileExistsError:
            n += 1
            candidate = base.with_name(f"{base.name}-{n}")


def _prefixes() -> List[Path]:
    paths = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return paths + [Path(sys.prefix)]


def find_package_share(pkg: str) -> Path:
    """``<prefix>/share/<pkg>`` of the first prefix whose ament index has ``pkg``."""
    for prefix in _prefixes():
        if (prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file():
            return prefix / "share" / pkg
    raise PackageNotFound(
        f"package '{pkg}' not found in the ament index of "
        f"{', '.join(map(str, _prefixes()))} (AMENT_PREFIX_PATH and sys.prefix)")
