"""``agrefine demo [name:=value ...]``: the 8-room building, end to end, as ROS 2 processes.

Runs ``building8.launch.yaml`` with :mod:`agrefine_ros.launcher` (five subsystem nodes,
the simulator, the coordinator and the recorder), streams their prefixed logs as they
happen, and finally prints the run directory, the final verdict and the artifacts written.
Extra ``name:=value`` arguments are passed to the launch file (``scenario:=corners``,
``seed:=3``, ``rate:=3600.0``, ``problem:=config/building8_paper.yaml``). Exit status: the
launch's status (the coordinator's: 0 iff the plan was satisfied).

The launch file is ``$(find-pkg-share agrefine_ros)/launch/building8.launch.yaml`` (an
install's ``share/agrefine_ros``, or the venv's links to the checkout made by ``./run
setup``), and so is the default problem (``.../config/building8.yaml``), so the demo runs from
any directory; a relative ``problem:=`` is resolved against the current directory. The run
directory is ``--run-dir DIR``, else the launcher's default
(:func:`agrefine_ros.run_dir.make_run_dir`: ``$ROS_HOME/agrefine/<start>-<pgid>``, made new).

The demo first starts the launcher's fork server (:mod:`agrefine_ros.forkserver`;
``--no-fork-server``: one interpreter per node), whose imports overlap its own. The verdict is
printed as soon as the coordinator wrote ``summary.json`` with its final verdict (it rewrites the
file after each step, final ``null`` until then); the demo then draws
``trajectory.png`` itself (``plot:=false`` for the coordinator) while the launcher stops the
nodes, so neither is on the way to the verdict, and it exits once both are done. The drawing
is mostly done before: matplotlib is imported from the start, and once the closed loop runs
(``trajectory.csv`` exists; the loop leaves the CPU idle) the figure's frame — axes, plan
cells, labels, ticks — is built and drawn once (:func:`agrefine.io.plots.prepare_run_plot`);
after the verdict only the data, the legends and the title are added (the same PNG as
drawn from scratch).
"""

from __future__ import annotations

import json
import sys
import threading
from pathlib import Path
from typing import List, Optional, Sequence

from agrefine.errors import ProblemError

from . import forkserver
from .rosenv import end_node_process, ros_environment
from .run_dir import PackageNotFound, find_package_share, make_run_dir

__all__ = ["default_problem", "demo_main", "find_launch_file"]

LAUNCH_NAME = "building8.launch.yaml"
#: The node modules of ``building8.launch.yaml``: the fork server imports them before the
#: launcher has read the file (it adds any other the plan names).
NODE_MODULES = ("agrefine_ros.coordinator_node", "agrefine_ros.recorder_node",
                "agrefine_ros.simulator_node", "agrefine_ros.subsystem_node")


def find_launch_file(name: str = LAUNCH_NAME) -> Path:
    """``<share of agrefine_ros>/launch/<name>`` (FileNotFoundError if absent)."""
    try:
        path = find_package_share("agrefine_ros") / "launch" / name
    except PackageNotFound as exc:
        raise FileNotFoundError(str(exc)) from None
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    return path


def default_problem() -> Path:
    """The launch file's default problem, ``<share of agrefine_ros>/config/building8.yaml``."""
    return find_launch_file().parents[1] / "config" / "building8.yaml"


def demo_main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI entry of ``agrefine demo``: ends the process with the launch's exit status (returns
    only for ``--help``)."""
    args: List[str] = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0
    server = None
    env = ros_environment()
    try:
        use_server = forkserver.wanted("--no-fork-server" in args, env)
    except ProblemError as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
        return 2
    if use_server:
        # First thing: the fork server's imports (numpy, rclpy) overlap the demo's own.
        server = forkserver.ForkServer(sys.executable, env, NODE_MODULES)
    try:
        status = _demo(args, server)
    finally:
        if server is not None:
            server.close()
    # Everything is written and closed: skip the interpreter's teardown (matplotlib's, numpy's
    # objects), as a node process does.
    end_node_process(status)


def _demo(args: List[str], server: Optional[forkserver.ForkServer]) -> int:
    from .launcher import launch_main

    run_dir_opt = None
    launch_args: List[str] = []
    it = iter(args)
    for a in it:
        if a == "--run-dir":
            run_dir_opt = next(it, None)
        elif a.startswith("--run-dir="):
            run_dir_opt = a.split("=", 1)[1]
        elif a.startswith("problem:="):
            launch_args.append("problem:=" + str(Path(a[len("problem:="):]).resolve()))
        else:
            launch_args.append(a)
    try:
        launch_file = find_launch_file()
    except FileNotFoundError as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
        return 2
    try:
        run_dir = make_run_dir(run_dir_opt)
    except OSError as exc:
        print(f"agrefine: error: cannot make the run directory: {exc}", file=sys.stderr)
        return 2
    print(f"[demo] {launch_file} {' '.join(launch_args)}", flush=True)
    problem = next((a.split(":=", 1)[1] for a in launch_args if a.startswith("problem:=")),
                   str(default_problem()))
    done = threading.Event()
    plotter = threading.Thread(target=_verdict_then_plot, args=(run_dir, problem, done), daemon=True)
    plotter.start()
    status = launch_main([str(launch_file), *launch_args, "plot:=false", "--run-dir", str(run_dir)],
                         fork_server=server)
    done.set()
    plotter.join()
    print(report(run_dir, status), flush=True)
    return status


def _verdict_then_plot(run_dir: Path, problem_path: str, done: threading.Event) -> None:
    """Prepare the plot in its own thread (:func:`_prepare_plot`: import matplotlib now, build
    and draw the figure's frame once the loop runs); once ``summary.json`` has a final verdict:
    print it, then draw ``trajectory.png`` (the same picture as a plot drawn from scratch)."""
    from agrefine.wire import SUMMARY_FILE, TRAJECTORY_FILE

    summary, trajectory = run_dir / SUMMARY_FILE, run_dir / TRAJECTORY_FILE
    prepared: dict = {}
    loop_runs = threading.Event()
    preparing = threading.Thread(target=_prepare_plot, args=(problem_path, loop_runs, prepared), daemon=True)
    preparing.start()
    while not _final(summary):
        if trajectory.is_file():
            loop_runs.set()
        if done.wait(0.05) and not _final(summary):
            loop_runs.set()
            return
    print(verdict_line(run_dir), flush=True)
    loop_runs.set()
    preparing.join()
    try:
        from agrefine.io.plots import plot_run
        from agrefine.problem import load_problem

        problem = prepared.get("problem") or load_problem(problem_path)
        print(f"[demo] wrote {plot_run(problem, run_dir, prepared.get('frame'))}", flush=True)
        if problem.plan.lasso:
            from agrefine.io.plots import plot_run_margins
            print(f"[demo] wrote {plot_run_margins(problem, run_dir)}", flush=True)
    except Exception as exc:  # a plot never hides the verdict
        print(f"[demo] cannot plot the trajectory: {type(exc).__name__}: {exc}", flush=True)


def _final(summary: Path) -> bool:
    """Whether ``summary.json`` holds a final verdict (a run's summary has none while it runs)."""
    try:
        return bool(json.loads(summary.read_text()).get("final"))
    except (OSError, ValueError, AttributeError):
        return False


def _prepare_plot(problem_path: str, loop_runs: threading.Event, prepared: dict) -> None:
    """Import matplotlib (partly while the demo waits for the fork server) and load
    the problem; once ``loop_runs`` is set (the closed loop leaves the CPU idle), build and draw
    the frame of the trajectory plot (:func:`agrefine.io.plots.prepare_run_plot`) into
    ``prepared`` (``problem``, ``frame``). A failure is the plot's to report, after the verdict."""
    try:
        from agrefine.io.plots import preload, prepare_run_plot
        from agrefine.problem import load_problem

        preload()
        prepared["problem"] = load_problem(problem_path)
        loop_runs.wait()
        prepared["frame"] = prepare_run_plot(prepared["problem"])
    except Exception:  # pragma: no cover
        pass


def verdict_line(run_dir: Path) -> str:
    """``[demo] verdict: <final> — <reason>`` of ``summary.json`` (or that there is none)."""
    final = None
    try:
        final = json.loads((run_dir / "summary.json").read_text()).get("final")
    except (OSError, ValueError):
        pass
    if final:
        return f"[demo] verdict: {final.get('final')} — {final.get('reason')}"
    return "[demo] verdict: none (no summary.json written)"


def report(run_dir: Path, status: int) -> str:
    """The demo's closing lines: run directory, verdict, artifacts."""
    lines = [f"[demo] run directory: {run_dir}", verdict_line(run_dir)]
    artifacts = sorted(p for p in run_dir.rglob("*") if p.is_file())
    lines.append(f"[demo] artifacts ({len(artifacts)} files):")
    shown = [p for p in artifacts if p.parent == run_dir or p.parent.name in ("bag", "controllers")]
    for p in shown:
        lines.append(f"[demo]   {p.relative_to(run_dir)} ({p.stat().st_size} bytes)")
    logs = [p for p in artifacts if p.parent.name == "log"]
    if logs:
        lines.append(f"[demo]   log/ ({len(logs)} node logs)")
    lines.append(f"[demo] exit status {status}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(demo_main())
