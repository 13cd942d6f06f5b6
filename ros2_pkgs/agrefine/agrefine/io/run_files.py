"""The files a closed-loop run leaves in its run directory: ``summary.json``, ``trajectory.png`` and, for
a lasso plan, ``margins.png``.

:func:`write_summary` is what the coordinator does after each step: ``summary.json`` of the run so far
(final verdict ``null``; bounded in size, :meth:`agrefine.plan_monitor.PlanMonitor.summary`), written
atomically, so a run killed at any time leaves a true summary up to its last step.
:func:`write_run_files` is what it does once it has a verdict (or is interrupted): the summary with
the final verdict and, once a state was seen, the plot of :func:`agrefine.io.plots.plot_run` (which
reads the simulator's ``trajectory.csv`` and ``applied.csv`` of the same directory; a lasso run's last
hours) and, for a lasso plan, :func:`agrefine.io.plots.plot_run_margins` (the worst margin per plan
position over the run). A failure is logged, never raised: a file must not hide the verdict.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from .. import wire

__all__ = ["write_summary", "write_run_files"]


def write_summary(run_dir, problem, monitor, subsystems: dict, region: Optional[dict],
                  final: Optional[dict] = None) -> Path:
    """Write ``<run_dir>/summary.json`` atomically: the run of ``monitor`` so far, with the final
    verdict document ``final`` (``None`` while the run goes on: then compact JSON, ~1 ms a step);
    ``subsystems``, ``region``: as :meth:`~agrefine.plan_monitor.PlanMonitor.summary` takes them.
    Returns the path; raises ``OSError``."""
    return wire.write_json(Path(run_dir) / wire.SUMMARY_FILE, monitor.summary(problem, final, subsystems, region),
                           indent=None if final is None else 1)


def write_run_files(run_dir, problem, monitor, assembly, final: dict, log, plot: bool = True) -> None:
    """Write ``<run_dir>/summary.json`` (``final``: the final verdict document) and, with
    ``plot`` and once ``monitor`` saw a state, ``trajectory.png`` (and ``margins.png`` of a lasso plan).
    ``assembly``: the :class:`~agrefine.assembly.ControllerAssembly` of the run; ``log``: a logger
    (``info``, ``error``) told each path written or the reason it was not."""
    run_dir = Path(run_dir)
    try:
        log.info(f"wrote {write_summary(run_dir, problem, monitor, assembly.summaries(), assembly.region, final)}")
    except OSError as exc:
        log.error(f"cannot write {wire.SUMMARY_FILE}: {exc}")
    if not plot or not monitor.states:
        return
    from .plots import plot_run, plot_run_margins

    plots = [("the trajectory", plot_run)] + ([("the margins", plot_run_margins)] if problem.plan.lasso else [])
    for what, draw in plots:
        try:
            log.info(f"wrote {draw(problem, run_dir)}")
        except Exception as exc:  # a plot must never hide the verdict
            log.error(f"cannot plot {what}: {type(exc).__name__}: {exc}")
