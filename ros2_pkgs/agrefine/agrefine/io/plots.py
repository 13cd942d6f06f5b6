"""PNG plots: refined partitions with valid symbols (the paper's Fig. 3), closed-loop trajectories and,
for a lasso run of any length, its last hours (:data:`WINDOW_STEPS`) and its worst margin per plan
position (:func:`plot_margins`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_partitions", "plot_run", "plot_trajectories", "plot_margins", "plot_run_margins",
           "prepare_run_plot", "preload", "save_figure", "WINDOW_STEPS"]

_DPI = 110  #: of every PNG
#: Plan steps of a lasso run that :func:`plot_run` draws, the last ones (the last day of the building's
#: half-hour periods; as many as the in-process closed loop keeps, ``agrefine.closed_loop.KEEP_STEPS``).
WINDOW_STEPS = 48


def _shortest(value, _position=None) -> str:
    """A tick label written shortest: ``0``, ``0.5``, ``29`` (not ``0.0``, ``29.0``)."""
    return f"{value:.6g}"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def preload() -> None:
    """Import matplotlib (backend Agg) and pyplot now, e.g. while a run
    leaves the CPU idle, so that a later plot starts drawing at once."""
    _pyplot()


def _tight_layout(fig, rect=None) -> None:
    """``fig.tight_layout(rect=rect)``, without leaving a layout engine on ``fig``:
    ``Figure.tight_layout`` leaves a placeholder engine, for which ``savefig`` draws the
    whole figure once more (a third of a plot's time) before drawing it into the file."""
    from matplotlib.layout_engine import TightLayoutEngine

    TightLayoutEngine(rect=rect if rect is not None else (0, 0, 1, 1)).execute(fig)


def _margins(fig, left: float, right: float, bottom: float, top: float, wspace: float, hspace: float) -> None:
    """Fixed subplot margins, ``left``…``top`` in inches (``wspace``, ``hspace``: fractions of
    an axes): for a figure whose shape is known, what a tight-layout pass would find, without
    its cost (it measures every label's extent: a large part of drawing a building plot)."""
    width, height = fig.get_size_inches()
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height,
                        top=1 - top / height, wspace=wspace, hspace=hspace)


def save_figure(fig, path) -> Path:
    """Write ``fig`` as the PNG ``path`` (its directory made) at the plots' resolution, close it; the path.
    What every plot of agrefine and every plot plug-in of a model ends with."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=_DPI)
    _pyplot().close(fig)
    return path


def _labelled(text: str, unit: str) -> str:
    """``"text (unit)"``, ``"text (dimensionless)"`` for unit ``"1"``, or ``text`` if the unit is unknown (``""``)."""
    return f"{text} ({'dimensionless' if unit == '1' else unit})" if unit else text


def _legend_names(system, names) -> list:
    """Legend labels of ``names`` (inputs or disturbances): ``"T_u: underfloor"`` where the model explains
    the name in ``System.params["legend"]`` (``{name: text}``), else the name."""
    legend = (system.params or {}).get("legend", {})
    return [f"{name}: {legend[name]}" if name in legend else name for name in names]


def _readable_ticks(ax, axis: str = "x", bins: int = 5) -> None:
    """At most ``bins`` + 1 tick labels on ``axis``, written shortest (``0``, ``0.5``, ``29``, not ``29.0``)."""
    from matplotlib.ticker import MaxNLocator

    target = ax.xaxis if axis == "x" else ax.yaxis
    target.set_major_locator(MaxNLocator(nbins=bins, steps=[1, 2, 2.5, 5, 10]))
    target.set_major_formatter(_shortest)


def _shared(units) -> str:
    """The unit all of ``units`` share, else ``""``."""
    return units[0] if units and len(set(units)) == 1 else ""


def plot_partitions(ctrl, path, system=None) -> Path:
    """One panel per plan step: the symbols of ``π_{I_i}(σ^k)``, valid ones filled.

    ``ctrl``: a :class:`~agrefine.controller.LocalController`; ``system``: the model,
    whose ``System.units`` label the axes (none without it). Subsystems with one
    modelled state are drawn as intervals; with more than two, projected on the first two
    controlled states (the first two modelled if fewer are controlled), invalid symbols
    first and valid ones translucent on top, so overlapping projections show how many
    symbols of a column are valid.
    """
    plt = _pyplot()
    from matplotlib.patches import Rectangle

    units = dict(zip(system.states, system.units)) if system is not None else {}

    steps = len(ctrl.steps)
    modelled = list(ctrl.modelled)
    shown = [modelled.index(i) for i in ctrl.controlled][:2] if len(ctrl.controlled) >= 2 else [0, 1]
    shown += [j for j in range(len(modelled)) if j not in shown]  # the drawn columns first
    names = [ctrl.states[modelled[j]] for j in shown]
    fig, axes = plt.subplots(1, steps, figsize=(3.2 * steps, 3.4), squeeze=False)
    for k, ax in enumerate(axes[0]):
        lo, hi, _, valid = ctrl.steps[k]
        cell = ctrl.plan[k].project(ctrl.modelled)
        lo, hi = lo[:, shown[:lo.shape[1]]], hi[:, shown[:hi.shape[1]]]
        cell = type(cell)(cell.lo[shown[:cell.lo.size]], cell.hi[shown[:cell.hi.size]])
        if lo.shape[1] == 1:
            lo = np.concatenate([lo, np.zeros_like(lo)], axis=1)
            hi = np.concatenate([hi, np.ones_like(hi)], axis=1)
            c_lo, c_hi = np.array([cell.lo[0], 0.0]), np.array([cell.hi[0], 1.0])
            ylabel = ""
        else:
            c_lo, c_hi = cell.lo[:2], cell.hi[:2]
            ylabel = _labelled(names[1], units.get(names[1], ""))
        alpha = 0.85 if lo.shape[1] <= 2 else 0.25
        for i in np.concatenate([np.flatnonzero(~valid), np.flatnonzero(valid)]):
            ax.add_patch(Rectangle(lo[i, :2], *(hi[i, :2] - lo[i, :2]), facecolor="tab:green" if valid[i] else "white",
                                   edgecolor="black", linewidth=0.6, alpha=alpha if valid[i] else 1.0))
        ax.set_xlim(c_lo[0], c_hi[0])
        ax.set_ylim(c_lo[1], c_hi[1])
        ax.set_xlabel(_labelled(names[0], units.get(names[0], "")))
        ax.set_ylabel(ylabel)
        _readable_ticks(ax, "x", 4)
        if len(names) == 1:
            ax.set_yticks([])
        else:
            _readable_ticks(ax, "y", 4)
        ax.set_title(f"k={k}: {int(valid.sum())}/{len(valid)} valid")
        ax.set_aspect("auto")
    extra = (f"\n(projected on {names[0]}, {names[1]}: symbols overlap, a darker green = more of them valid)"
             if len(names) > 2 else "")
    fig.suptitle(f"{ctrl.name}: refined partition of each plan cell, valid symbols filled{extra}")
    fig.legend(handles=[Rectangle((0, 0), 1, 1, facecolor="tab:green", edgecolor="black", linewidth=0.6,
                                  alpha=alpha, label="valid symbol: the local controller has an input for it"),
                        Rectangle((0, 0), 1, 1, facecolor="white", edgecolor="black", linewidth=0.6,
                                  label="invalid symbol: no input keeps it on the plan")],
               loc="lower center", ncol=2, fontsize=8, frameon=False)
    _tight_layout(fig, rect=(0, 0.08, 1, 1))
    return save_figure(fig, path)


def plot_trajectories(problem, times, trajectories, path, title="closed loop", applied=None) -> Path:
    """The closed-loop plot: the model's own (``System.plot``, a plug-in of the plant) if it
    has one, else every state against time with the plan cells ``σ^k`` at the sampling
    instants (time in hours once the plan lasts two hours or more, else in seconds; a lasso plan's
    cells at the steps the times span, e.g. the last hours of a long run).

    times: ``(T,)`` seconds; trajectories: ``(runs, T, n)``. Each state is labelled with
    its kind and unit (``System.state_kinds``, ``System.units``), once per row if all agree. The
    guarantee holds at ``t = kτ`` only, so each cell is drawn as an interval at ``kτ``.
    ``applied``: ``(t0 (P,), t1 (P,), u (P, p), w (P, q))`` of one run
    (:func:`agrefine.wire.read_applied`) adds an input panel u(t) and a disturbance panel w(t).
    """
    if problem.system.plot is not None:
        return Path(problem.system.plot(problem, times, trajectories, path, title))
    frame = _TrajectoryFrame(problem, trajectories.shape[2], applied is not None, plotted_steps(problem, times))
    return frame.finish(times, trajectories, path, title, applied)


def plotted_steps(problem, times):
    """The plan steps ``k`` whose instants ``kτ`` the times ``(T,)`` span (a finite plan: all of them)."""
    if not problem.plan.lasso or len(times) == 0:
        return None
    first, last = (int(np.floor(times[0] / problem.tau + 1e-9)), int(np.ceil(times[-1] / problem.tau - 1e-9)))
    return range(first, max(first, last) + 1)


class _TrajectoryFrame:
    """What :func:`plot_trajectories` draws before it knows the data: the figure, its axes, the
    plan cells, titles, labels, ticks and grids (the data's artists come in :meth:`finish`, in
    the same order per axes as if built at once, so the picture is the same)."""

    def __init__(self, problem, n: int, with_applied: bool, ks=None) -> None:
        self.plt = plt = _pyplot()
        self.problem, self.n, self.with_applied = problem, n, with_applied
        cols = self.cols = min(4, n)
        rows = self.rows = int(np.ceil(n / cols))
        extra = 1 if with_applied else 0
        fig = self.fig = plt.figure(figsize=(3.4 * cols, 2.7 * (rows + extra) + 0.6))
        grid = fig.add_gridspec(rows + extra, cols)
        tau, plan = problem.tau, problem.plan
        ks = self.ks = list(range(len(plan)) if ks is None else ks)  # the plan steps drawn
        self.scale, t_unit = (3600.0, "h") if tau * ks[-1] >= 7200 else (1.0, "s")
        self.steps = steps = np.array(ks) * tau / self.scale
        ticks = steps[::-(-len(ks) // 6)]  # six labels at most: readable in a 3.4-inch panel
        first = None
        self.state_axes = []
        system = problem.system
        labels = [_labelled("temperature" if kind == "temperature" else "state", unit)
                  for kind, unit in zip(system.state_kinds, system.units)]
        one_label = len(set(labels)) == 1
        for j in range(n):
            ax = fig.add_subplot(grid[j // cols, j % cols], sharex=first)
            first = first or ax
            self.state_axes.append(ax)
            lo = np.array([plan.cell_at(k).lo[j] for k in ks])
            hi = np.array([plan.cell_at(k).hi[j] for k in ks])
            if len(ks) <= 12:
                ax.errorbar(steps, (lo + hi) / 2, yerr=(hi - lo) / 2, fmt="none", ecolor="tab:blue",
                            elinewidth=3, capsize=5, alpha=0.7, label=r"plan cell $\sigma^k$ at $t = k\tau$")
            else:  # a long window: the cells as a band, each around its instant
                ax.fill_between(steps, lo, hi, step="mid", color="tab:blue", alpha=0.18, linewidth=0,
                                label=r"plan cell $\sigma^k$ at $t = k\tau$")
            ax.set_title(problem.system.states[j], fontsize=9)
            ax.set_ylabel(labels[j] if j % cols == 0 or not one_label else "")
            ax.set_xticks(ticks)
            ax.xaxis.set_major_formatter(_shortest)
            ax.grid(alpha=0.3)
            if j // cols == rows - 1 or j + cols >= n:
                ax.set_xlabel(f"time ({t_unit})")
        self.input_axes = []
        if with_applied:
            half = max(1, cols // 2)
            w_label = _labelled("disturbance w(t)", _shared(system.disturbance_units))
            u_label = _labelled("input u(t)", _shared(system.input_units))
            for col0, col1, label in ((0, half, u_label), (half, cols, w_label)):
                ax = fig.add_subplot(grid[rows, col0:col1], sharex=first)
                ax.set_ylabel(label)
                ax.set_xlabel(f"time ({t_unit})")
                ax.set_xticks(ticks)
                ax.xaxis.set_major_formatter(_shortest)
                ax.grid(alpha=0.3)
                self.input_axes.append(ax)
        _margins(fig, left=0.85, right=0.2, bottom=1.05, top=0.7, wspace=0.25, hspace=0.35)
        self.finished = False

    def warm_up(self) -> None:
        """Draw the frame once into memory, at the PNG's resolution: the ticks, the renderer and
        the text extents that :meth:`finish` needs are then made already (~half of its time)."""
        import io

        self.fig.savefig(io.BytesIO(), dpi=_DPI, format="rgba")

    def fits(self, problem, n: int, with_applied: bool, ks=None) -> bool:
        ks = list(range(len(problem.plan)) if ks is None else ks)
        return (not self.finished and problem is self.problem and (n, with_applied) == (self.n, self.with_applied)
                and ks == self.ks)

    def finish(self, times, trajectories, path, title, applied) -> Path:
        """Add the data (as :func:`plot_trajectories` takes it), the legends and the title; save."""
        self.finished = True
        problem, steps = self.problem, self.steps
        hours = np.asarray(times) / self.scale
        for j, ax in enumerate(self.state_axes):
            lines = ax.plot(hours, trajectories[:, :, j].T, color="tab:red", linewidth=0.8, alpha=0.6)
            lines[0].set_label("state x(t)")
            at_steps = [np.interp(steps, hours, trajectories[r, :, j]) for r in range(trajectories.shape[0])]
            ax.plot(np.tile(steps, len(at_steps)), np.concatenate(at_steps), "o", color="tab:red",
                    markersize=3.5, label=r"sample $x(k\tau)$")
        if applied is not None:
            t0, t1, u, w = (np.asarray(a, dtype=float) for a in applied)
            edges = np.append(t0, t1[-1]) / self.scale
            system = problem.system
            for ax, values, names in zip(self.input_axes, (u, w), (system.inputs, system.disturbances)):
                labels = _legend_names(system, names)
                for i, label in enumerate(labels):
                    ax.stairs(values[:, i], edges, baseline=None, label=label, linewidth=1.0)
                explained = labels != list(names)
                low, high = ax.get_ylim()  # headroom for the legend (cheaper than loc="best")
                ax.set_ylim(low, high + (0.45 if explained else 0.3) * (high - low))
                ax.legend(fontsize=7, ncol=min(2 if explained else 4, len(names)), loc="upper right")
        handles, labels = self.state_axes[0].get_legend_handles_labels()
        self.fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=9, frameon=False)
        runs = trajectories.shape[0]
        self.fig.suptitle(f"{title}: {runs} run{'s' if runs != 1 else ''} against the plan cells " + r"$\sigma^k$")
        return save_figure(self.fig, path)


def prepare_run_plot(problem):
    """The frame of :func:`plot_run`'s figure, built and drawn once now (e.g. while a run
    leaves the CPU idle), for ``plot_run(problem, run_dir, prepared)``: the same picture in
    about half the time. None for a model with its own plot."""
    if problem.system.plot is not None:
        return None
    frame = _TrajectoryFrame(problem, problem.system.n, True)
    frame.warm_up()
    return frame


def _window_start(problem, summary) -> "float | None":
    """The time (s) from which :func:`plot_run` reads a lasso run's files: :data:`WINDOW_STEPS` plan steps
    before its last step checked (``None``: a finite plan, or no step yet: the whole files)."""
    if not problem.plan.lasso:
        return None
    last = (summary.progress or {}).get("last_step")
    if last is None and summary.states:
        last = max(summary.states)
    return None if last is None else max(0, int(last) - WINDOW_STEPS) * problem.tau


def plot_run(problem, run_dir, prepared=None) -> Path:
    """``<run_dir>/trajectory.png`` of a ROS run: ``trajectory.csv`` (else the states of
    ``summary.json``) and ``applied.csv`` if there, titled with ``summary.json``'s verdict; of a lasso
    run, the last :data:`WINDOW_STEPS` plan steps up to its last step checked (read from the end of the
    files: a long run's plot takes the time and memory of the window, not of the run).
    ``prepared``: :func:`prepare_run_plot` of the same problem (used once; ignored if it does
    not fit, e.g. without ``applied.csv``)."""
    from ..wire import (
        APPLIED_FILE,
        SUMMARY_FILE,
        TRAJECTORY_FILE,
        decode_run_summary,
        loads,
        read_applied,
        read_trajectory,
    )

    run_dir = Path(run_dir)
    summary = decode_run_summary(loads((run_dir / SUMMARY_FILE).read_text()))
    since = _window_start(problem, summary)
    data = read_trajectory(run_dir / TRAJECTORY_FILE, problem.system.n, since)
    if data is None:
        ks = sorted(summary.states)
        data = (np.array([k * problem.tau for k in ks]), np.array([summary.states[k] for k in ks]))
    final = summary.final.final if summary.final else "no verdict"
    system = problem.system
    applied = read_applied(run_dir / APPLIED_FILE, len(system.inputs), len(system.disturbances), since)
    trajectories, title = data[1][None], f"{problem.name}: {final}"
    if prepared is not None and prepared.fits(problem, trajectories.shape[2], applied is not None,
                                              plotted_steps(problem, data[0])):
        return prepared.finish(data[0], trajectories, run_dir / "trajectory.png", title, applied)
    return plot_trajectories(problem, data[0], trajectories, run_dir / "trajectory.png", title=title,
                             applied=applied)


def plot_margins(problem, positions, path, title: str) -> Path:
    """The worst margin ``x^k`` kept from the boundary of ``σ^k`` at each plan position over a run: one
    bar per position (``positions``: ``[{position, steps, violations, worst_margin, worst_step}]``, the
    run summary's), the cycle's in another colour, each labelled with its steps and the step of the
    worst; a negative bar (a violation) in red. The margin is in the states' unit when they share one."""
    plt = _pyplot()
    plan = problem.plan
    unit = _shared(list(problem.system.units))
    fig, ax = plt.subplots(figsize=(max(5.0, 0.9 * len(plan) + 2.5), 3.6))
    js = [p["position"] for p in positions]
    worst = [p["worst_margin"] for p in positions]
    colours = ["tab:red" if m < 0 else ("tab:green" if j in plan.cycle_positions else "tab:blue")
               for j, m in zip(js, worst)]
    ax.bar(js, worst, color=colours, width=0.6)
    for p in positions:
        ax.annotate(f"{p['steps']} step{'s' if p['steps'] != 1 else ''}\nworst at k={p['worst_step']}",
                    (p["position"], p["worst_margin"]),
                    textcoords="offset points", xytext=(0, 3), ha="center", va="bottom", fontsize=7)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_xticks(range(len(plan)))
    ax.set_xlabel("plan position j" + (f" (cycle {plan.cycle_start}..{len(plan) - 1})" if plan.lasso else ""))
    ax.set_ylabel(_labelled("worst margin", unit))
    low, high = ax.get_ylim()
    ax.set_ylim(min(low, 0.0), high + 0.35 * (high - min(low, 0.0)))  # room for the labels
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(title, fontsize=10)
    _tight_layout(fig)
    return save_figure(fig, path)


def plot_run_margins(problem, run_dir) -> Path:
    """``<run_dir>/margins.png``: :func:`plot_margins` of ``summary.json``'s positions (every step
    checked over the run), titled with its verdict and its number of steps."""
    from ..wire import SUMMARY_FILE, decode_run_summary, loads

    run_dir = Path(run_dir)
    summary = decode_run_summary(loads((run_dir / SUMMARY_FILE).read_text()))
    if not summary.positions:
        raise ValueError(f"{SUMMARY_FILE} has no steps checked per plan position")
    final = summary.final.final if summary.final else "no verdict"
    steps = sum(p["steps"] for p in summary.positions)
    return plot_margins(problem, summary.positions, run_dir / "margins.png",
                        f"{problem.name}: {final}; worst margin per plan position over {steps} steps")
