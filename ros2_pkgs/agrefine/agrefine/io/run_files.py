"""The files a closed-loop run leaves in its run directory: ``summary.json`` and ``trajectory.png``.

:func:`write_run_files` is what the coordinator does once it has a verdict (or is
interrupted): the run summary of :meth:`agrefine.plan_monitor.PlanMonitor.summary` and, once
a state was seen, the plot of :func:`agrefine.io.plots.plot_run` (which reads the simulator's
``trajectory.csv`` and ``applied.csv`` of the same directory). A failure is logged, never
raised: a file must not hide the verdict.
"""
from __future__ import annotations

from pathlib import Path

from .. import wire

__all__ = ["write_run_files"]


def write_run_files(run_dir, problem, monitor, assembly, final: dict, log, plot: bool = True) -> None:
    """Write ``<run_dir>/summary.json`` (``final``: the final verdict document) and, with
    ``plot`` and once ``monitor`` saw a state, ``trajectory.png``. ``assembly``: the
    :class:`~agrefine.assembly.ControllerAssembly` of the run; ``log``: a logger (``info``,
    ``error``) told each path written or the reason it was not."""
    run_dir = Path(run_dir)
    summary = monitor.summary(problem, final, assembly.summaries(), assembly.region)
    try:
        log.info(f"wrote {wire.write_json(run_dir / wire.SUMMARY_FILE, summary)}")
    except OSError as exc:
        log.error(f"cannot write {wire.SUMMARY_FILE}: {exc}")
    if not plot or not monitor.states:
        return
    from .plots import plot_run

    try:
        log.info(f"wrote {plot_run(problem, run_dir)}")
    except Exception as exc:  # a plot must never hide the verdict
        log.error(f"cannot plot the trajectory: {type(exc).__name__}: {exc}")
