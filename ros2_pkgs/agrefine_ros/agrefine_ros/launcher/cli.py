"""``agrefine launch FILE [name:=value ...]`` (also ``python -m agrefine_ros.launcher``).

``agrefine launch PKG FILE [name:=value ...]`` runs ``$(find-pkg-share PKG)/launch/FILE``, as
``ros2 launch`` does. Options and ``name:=value`` arguments may come in any order. Parses the launch file and
resolves every node's command before anything starts, creates the run directory
(``--run-dir``, else the launch argument ``run_dir`` if the file declares it and it is set,
else the nodes' default, made new: :func:`agrefine_ros.run_dir.make_run_dir`; the nodes get it
as the launch argument ``run_dir`` and as ``AGREFINE_RUN_DIR``), installs SIGINT/SIGTERM handlers that
stop the :class:`Launcher`, and
returns its exit status (see :mod:`agrefine_ros.launcher.supervisor`), or 2 for a
malformed launch file or bad command line: one line ``agrefine: error: FILE: KEY: reason``,
and no node is started. A recorder (``exec: recorder_node``) that exited with a status other
than 0 (killed, crashed) left its bag without summary and ``metadata.yaml``: at the end of
the launch that bag is recovered (:func:`agrefine_ros.bag_tool.recover_bag`; the damaged
file kept as ``*.damaged``) and the messages kept and bytes lost are printed.

Keystore: a launch file that declares the argument ``keystore`` and leaves it empty gets a
fresh keystore in ``<run dir>/keystore`` (principals: the subsystems of the launch
argument ``problem``, ``coordinator``, ``simulator``; :func:`agrefine_ros.run_keys.fresh_keystore`),
so a demo is signed end to end with nothing to set up; the argument is then that path
(:func:`plan_for_run`, which ``agrefine testbed`` uses too).

Fork server: on unless ``--no-fork-server``, whose default is ``$AGREFINE_FORK_SERVER``
(:func:`agrefine_ros.forkserver.wanted`, the one place the switch is read).
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
import threading
from pathlib import Path
from typing import Any, Optional, Sequence

from agrefine.errors import ProblemError

from .. import forkserver
from ..run_dir import PackageNotFound, default_run_dir, find_package_share, make_run_dir
from .commands import node_command
from .launch_file import LaunchFileError, LaunchPlan, load_launch_file, parse_launch_arguments
from .supervisor import Launcher

__all__ = ["launch_main", "plan_for_run"]

PROG = "agrefine launch"


def _build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Run a ROS 2 YAML launch file.")
    p.add_argument("launch_file", help="YAML launch file, or a package (then the file's name follows)")
    p.add_argument("launch_args", nargs="*", metavar="name:=value", help="launch arguments")
    p.add_argument("--dry-run", action="store_true", help="print the commands, start nothing")
    p.add_argument("--run-dir", help="run directory (default: the launch argument run_dir if "
                   "set, else $AGREFINE_RUN_DIR, else a new $ROS_HOME/agrefine/<start>-<pgid>, "
                   "ROS_HOME defaulting to ~/.ros)")
    p.add_argument("--sigterm-timeout", type=float, default=5.0,
                   help="seconds between SIGTERM and SIGKILL when stopping (default 5)")
    p.add_argument("--no-fork-server", action="store_true",
                   help="start every node with its own interpreter (subprocess), not forked by the "
                   "pre-importing fork server (default: not $AGREFINE_FORK_SERVER, which is true "
                   "unless set to 0/false/no/off)")
    return p


class _ArgError(Exception):
    pass


def plan_for_run(launch_file: str, launch_args: Sequence[str], run_dir: Path) -> LaunchPlan:
    """The plan of ``launch_file`` with ``launch_args`` for a run in ``run_dir``: the launch
    arguments ``run_dir`` (if the file declares it) set to it, and ``keystore`` (if declared and
    empty) to a fresh keystore in ``<run_dir>/keystore`` for the subsystems of ``problem``.
    Raises :class:`LaunchFileError` or :class:`~agrefine.errors.ProblemError`."""
    from agrefine.problem import load_problem

    from ..run_keys import fresh_keystore

    given = parse_launch_arguments(launch_args)
    plan = load_launch_file(launch_file, given)
    extra = {"run_dir": str(run_dir)} if "run_dir" in plan.args else {}
    if plan.args.get("keystore") == "":
        problem = plan.args.get("problem")
        if not problem:
            raise LaunchFileError("arg keystore is empty and there is no launch argument 'problem' "
                                  "to make a keystore for; pass keystore:=DIR")
        extra["keystore"] = str(fresh_keystore(run_dir / "keystore", load_problem(problem)))
    return load_launch_file(launch_file, {**given, **extra}) if extra else plan


def launch_main(argv: Optional[Sequence[str]] = None, fork_server: Any = None) -> int:
    """CLI: ``agrefine launch FILE|PKG FILE [name:=value ...] [--dry-run] [--run-dir DIR]
    [--no-fork-server]``; ``fork_server``: a :class:`agrefine_ros.forkserver.ForkServer` already
    started, for the :class:`Launcher` to use if it fits (it closes it once the nodes exited; the
    caller closes it too, a no-op then)."""
    parser = _build_parser()

    def _error(message: str) -> None:
        raise _ArgError(message)

    parser.error = _error  # type: ignore[method-assign]
    try:
        opts = parser.parse_intermixed_args(list(sys.argv[1:] if argv is None else argv))
        if (opts.launch_args and ":=" not in opts.launch_args[0]
                and not Path(opts.launch_file).is_file()):  # PKG FILE
            pkg, name = opts.launch_file, opts.launch_args.pop(0)
            try:
                opts.launch_file = str(find_package_share(pkg) / "launch" / name)
            except PackageNotFound as exc:
                raise _ArgError(str(exc)) from None
        plan = load_launch_file(opts.launch_file, parse_launch_arguments(opts.launch_args))
        for spec in plan.nodes:  # resolve everything before creating the run directory
            try:
                node_command(spec)
            except LaunchFileError as exc:
                raise LaunchFileError(f"{opts.launch_file}: {exc}") from None
        arg_dir = plan.args.get("run_dir", "")
        if opts.run_dir and arg_dir and Path(opts.run_dir) != Path(arg_dir):
            raise _ArgError(f"--run-dir {opts.run_dir} and run_dir:={arg_dir} disagree; give one")
        opts.run_dir = opts.run_dir or arg_dir
        use_server = forkserver.wanted(opts.no_fork_server)
        if opts.dry_run:
            print(f"# AGREFINE_RUN_DIR={opts.run_dir or default_run_dir()}")
            for spec in plan.nodes:
                flag = "  # on_exit: shutdown" if spec.on_exit_shutdown else ""
                print(f"[{spec.name}] {shlex.join(node_command(spec))}{flag}")
            return 0
        run_dir = make_run_dir(opts.run_dir)
        plan = plan_for_run(opts.launch_file, opts.launch_args, run_dir)
    except (LaunchFileError, ProblemError, OSError, _ArgError) as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
        return 2
    launcher = Launcher(plan, run_dir, sigterm_timeout=opts.sigterm_timeout,
                        fork_server=(fork_server or True) if use_server else False)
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
    _recover_bags(launcher)
    launcher.say(f"exit status {status}")
    return status


def _recover_bags(launcher: Launcher) -> None:
    """Recover the bag of every recorder that did not close it (exit status not 0), as
    ``agrefine bag recover`` does (:mod:`agrefine_ros.bag_tool`), and say what was kept."""
    for child in launcher.children:
        if child.spec.exec != "recorder_node" or child.proc.returncode == 0:
            continue
        bag = Path(dict(child.spec.params).get("run_dir") or launcher.run_dir) / "bag"
        if not bag.is_dir() or (bag / "metadata.yaml").exists():
            continue
        from ..bag_tool import BagError, recover_bag  # rosbags only when needed
        try:
            result = recover_bag(bag)
        except (BagError, OSError) as exc:
            launcher.say(f"{child.spec.name} left an incomplete bag that cannot be recovered: {exc}")
            continue
        launcher.say(f"{child.spec.name} left an incomplete bag; recovered it "
                     f"(as `agrefine bag recover {bag}` does):")
        for line in result.report().splitlines():
            launcher.say(line)
