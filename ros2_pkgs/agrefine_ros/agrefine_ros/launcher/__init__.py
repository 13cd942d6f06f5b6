"""A small launcher for ROS 2 YAML launch files, without ``launch``/``launch_ros``.

The PyPI ROS wheels have no ``ros2 launch``; this package runs the subset of the ROS 2
YAML launch format that agrefine uses:

* :mod:`~agrefine_ros.launcher.launch_file`: the format, its substitutions and its
  validation, into a :class:`LaunchPlan` (errors name the key);
* :mod:`~agrefine_ros.launcher.commands`: the argv that starts one node;
* :mod:`~agrefine_ros.launcher.supervisor`: the child processes, their prefixed logs,
  stopping and the exit status (:class:`Launcher`);
* :mod:`~agrefine_ros.launcher.cli`: ``agrefine launch`` and
  ``python -m agrefine_ros.launcher``.
"""

from .cli import launch_main, plan_for_run
from .commands import format_param_value, node_command, resolve_executable
from .launch_file import (LaunchArg, LaunchFileError, LaunchPlan, NodeSpec, load_launch_file,
                          parse_launch, parse_launch_arguments)
from .supervisor import Launcher

__all__ = [
    "LaunchArg",
    "LaunchFileError",
    "LaunchPlan",
    "Launcher",
    "NodeSpec",
    "format_param_value",
    "launch_main",
    "load_launch_file",
    "node_command",
    "parse_launch",
    "parse_launch_arguments",
    "plan_for_run",
    "resolve_executable",
]
