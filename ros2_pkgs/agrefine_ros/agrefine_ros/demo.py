"""``agrefine demo [name:=value ...]``: the 8-room building, end to end, as ROS 2 processes.

Runs ``building8.launch.yaml`` with :mod:`agrefine_ros.launcher` (five subsystem nodes,
the simulator, the coordinator and the recorder), streams their prefixed logs as they
happen, and finally prints the run directory, the final verdict and the artifacts written.
Extra ``name:=value`` arguments are passed to the launch file (``scenario:=corners``,
``seed:=3``, ``rate:=3600.0``, ``problem:=config/building8_paper.yaml``). Exit status: the
launch's status (the coordinator's: 0 iff the plan was satisfied).

The launch file is looked up, in order: next to the package sources
(``ros2_pkgs/agrefine_ros/launch``, i.e. an editable install from a clone), then in
``<prefix>/share/agrefine_ros/launch`` (a regular install). The default problem is
``config/building8.yaml`` of the current directory, else of the source checkout; a
relative ``problem:=`` is resolved against the current directory.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional, Sequence

from .launcher import launch_main, make_run_dir

__all__ = ["demo_main", "find_launch_file", "default_problem"]

LAUNCH_NAME = "building8.launch.yaml"
PKG_DIR = Path(__file__).resolve().parent


def find_launch_file(name: str = LAUNCH_NAME) -> Path:
    """The installed or source copy of launch file ``name`` (FileNotFoundError if none)."""
    candidates = [PKG_DIR.parents[2] / "config" / name, PKG_DIR.parent / "launch" / name,
                  Path(sys.prefix) / "share" / "agrefine_ros" / "launch" / name]
    try:  # an ament index / colcon install prefix
        from importlib.metadata import distribution
        for f in distribution("agrefine_ros").files or []:
            if f.name == name:
                candidates.append(Path(f.locate()).resolve())
    except Exception:  # pragma: no cover
        pass
    for c in candidates:
        if c.is_file():
            return c
    raise FileNotFoundError(f"{name} not found (looked in {', '.join(map(str, candidates))})")


def default_problem() -> Path:
    """``config/building8.yaml`` of the current directory or of the source checkout."""
    for base in (Path.cwd(), PKG_DIR.parents[2]):
        p = base / "config" / "building8.yaml"
        if p.is_file():
            return p.resolve()
    raise FileNotFoundError("config/building8.yaml not found; pass problem:=PATH")


def demo_main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI entry of ``agrefine demo``; returns the launch's exit status."""
    args: List[str] = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0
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
        if not any(a.startswith("problem:=") for a in launch_args):
            launch_args.insert(0, f"problem:={default_problem()}")
    except FileNotFoundError as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
        return 2
    if run_dir_opt:
        run_dir = Path(run_dir_opt)
        run_dir.mkdir(parents=True, exist_ok=True)
    else:
        run_dir = make_run_dir("runs")
    run_dir = run_dir.resolve()
    print(f"[demo] {launch_file} {' '.join(launch_args)}", flush=True)
    status = launch_main([str(launch_file), *launch_args, "--run-dir", str(run_dir)])
    print(report(run_dir, status), flush=True)
    return status


def report(run_dir: Path, status: int) -> str:
    """The demo's closing lines: run directory, verdict, artifacts."""
    lines = [f"[demo] run directory: {run_dir}"]
    summary = run_dir / "summary.json"
    final = None
    if summary.is_file():
        try:
            final = json.loads(summary.read_text()).get("final")
        except ValueError:
            final = None
    if final:
        lines.append(f"[demo] verdict: {final.get('final')} — {final.get('reason')}")
    else:
        lines.append("[demo] verdict: none (no summary.json written)")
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
