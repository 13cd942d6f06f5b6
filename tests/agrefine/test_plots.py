"""The PNG plots (issue 9 §5): axis names and units, legends, plan cells at t = kτ, u and w panels."""
from pathlib import Path

import numpy as np
import pytest

from agrefine.io import plots
from agrefine import wire

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def figures(monkeypatch):
    """The figures the plot functions save (kept open for inspection)."""
    saved = []

    def keep(fig, path):
        saved.append(fig)
        return path

    monkeypatch.setattr(plots, "save_figure", keep)
    yield saved
    import matplotlib.pyplot as plt
    for fig in saved:
        plt.close(fig)


def _run_files(building8, tmp_path):
    """A run directory as the ROS nodes write it: summary.json, trajectory.csv, applied.csv."""
    prob, tau, r = building8, building8.tau, building8.r
    x = np.array([(c.lo + c.hi) / 2 for c in prob.plan])  # x^k at the cell centres
    traj = wire.TrajectoryWriter(tmp_path / wire.TRAJECTORY_FILE, prob.system.states)
    traj.start(0.0, x[0])
    traj.append([((k + 1) * tau, x[k + 1]) for k in range(r)])
    applied = wire.AppliedWriter(tmp_path / wire.APPLIED_FILE, prob.system.inputs, prob.system.disturbances)
    applied.start()
    applied.append([(k * tau, (k + 1) * tau, np.full(len(prob.system.inputs), -0.25 * k),
                     np.asarray(prob.w_lo, dtype=float)) for k in range(r)])
    final = {"schema": wire.VERDICT_SCHEMA, "problem_hash": prob.hash, "final": "satisfied", "reason": "test"}
    wire.write_json(tmp_path / wire.SUMMARY_FILE,
                    wire.run_summary_document(prob, final, [], {k: x[k] for k in range(r + 1)}, {}, None))
    return x


def test_trajectory_png_has_units_legend_cells_at_sampling_instants_and_u_w_panels(building8, tmp_path, figures):
    _run_files(building8, tmp_path)
    assert plots.plot_run(building8, tmp_path) == tmp_path / "trajectory.png"
    fig, = figures
    axes = fig.axes
    n, p, q = building8.system.n, len(building8.system.inputs), len(building8.system.disturbances)
    assert len(axes) == n + 2
    states, (u_ax, w_ax) = axes[:n], axes[n:]
    assert states[0].get_ylabel() == "temperature (°C)" and states[4].get_ylabel() == "temperature (°C)"
    assert all(ax.get_xlabel() == "time (h)" for ax in states[4:] + [u_ax, w_ax])
    # u(t) with its unit (the ventilation, a fraction of the full flow); the disturbances explained.
    assert u_ax.get_ylabel() == "input u(t) (dimensionless)" and w_ax.get_ylabel() == "disturbance w(t) (°C)"
    assert [t.get_text() for t in u_ax.get_legend().get_texts()] == list(building8.system.inputs)
    assert [t.get_text() for t in w_ax.get_legend().get_texts()] == [
        "T_u: underfloor air", "T_c: ceiling", "T_o: outside", "T_b: occupants' bodies"]
    # Tick labels written shortest (0.5, 1, not 1.0), at most six per panel.
    fig.canvas.draw()
    labels = [t.get_text() for t in u_ax.get_xticklabels()]
    assert labels == ["0", "0.5", "1", "1.5", "2"], labels
    assert len(u_ax.patches) == p and len(w_ax.patches) == q  # one step curve each
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == ["state x(t)", r"sample $x(k\tau)$", r"plan cell $\sigma^k$ at $t = k\tau$"]
    # The cells are intervals at t = kτ only (no band over kτ ± τ/2): the error-bar segments
    # are vertical at the sampling instants, from σ^k's lower to its upper bound.
    bars = [c for c in states[0].collections if c.get_segments()]
    segs = np.array(bars[0].get_segments())
    hours = np.arange(building8.r + 1) * building8.tau / 3600
    assert np.allclose(segs[:, 0, 0], hours) and np.allclose(segs[:, 1, 0], hours)
    assert np.allclose(segs[:, 0, 1], [c.lo[0] for c in building8.plan])
    assert np.allclose(segs[:, 1, 1], [c.hi[0] for c in building8.plan])
    assert "satisfied" in fig._suptitle.get_text()


@pytest.mark.parametrize("offset", [0.0, 3.0], ids=["in the cells", "far outside the cells"])
def test_a_prepared_run_plot_is_the_same_png_as_one_drawn_at_once(building8, tmp_path, offset):
    """prepare_run_plot builds and draws the frame before the data exist (the demo does it while
    the loop runs); the PNG is byte for byte the one plot_run draws from scratch, also when the
    data move the y limits and ticks away from the plan cells' (the frame's own)."""
    x = _run_files(building8, tmp_path)
    if offset:  # a trajectory above every cell: other limits, other ticks than the frame's
        traj = wire.TrajectoryWriter(tmp_path / wire.TRAJECTORY_FILE, building8.system.states)
        traj.start(0.0, x[0] + offset)
        traj.append([((k + 1) * building8.tau, x[k + 1] + offset * (k + 2)) for k in range(building8.r)])
    fresh = plots.plot_run(building8, tmp_path).read_bytes()
    prepared = plots.prepare_run_plot(building8)
    assert plots.plot_run(building8, tmp_path, prepared).read_bytes() == fresh
    assert not prepared.fits(building8, building8.system.n, True)  # used once
    # Without applied.csv the frame (made for the u and w panels) does not fit: drawn at once.
    (tmp_path / wire.APPLIED_FILE).unlink()
    other = plots.prepare_run_plot(building8)
    without = plots.plot_run(building8, tmp_path, other).read_bytes()
    assert other.fits(building8, building8.system.n, True) and without != fresh
    assert without == plots.plot_run(building8, tmp_path).read_bytes()


def test_partition_plot_axes_have_names_and_units(solved8, building8, figures):
    s1 = next(c for c in solved8["controllers"] if c.name == "S1")
    plots.plot_partitions(s1, "unused.png", building8.system)
    plots.plot_partitions(s1, "unused.png")  # no units known: the names alone
    with_units, without = figures
    assert with_units.axes[0].get_xlabel() == "T1 (°C)" and with_units.axes[0].get_ylabel() == "T3 (°C)"
    assert without.axes[0].get_xlabel() == "T1" and without.axes[0].get_ylabel() == "T3"
    legend = [t.get_text() for t in with_units.legends[0].get_texts()]
    assert legend == ["valid symbol: the local controller has an input for it",
                      "invalid symbol: no input keeps it on the plan"]
    with_units.canvas.draw()
    assert all(len(ax.get_xticklabels()) <= 6 for ax in with_units.axes)
    assert [t.get_text() for t in with_units.axes[0].get_xticklabels()] == ["28", "28.5", "29", "29.5", "30"]


def test_the_robots_plots_have_legends(tmp_path, figures):
    """The robots' partition plot (projected on a robot's x, y) and their x–y paths: legends that say what is drawn."""
    import yaml

    from agrefine.controller import LocalController
    from agrefine.problem import problem_from_dict
    from agrefine.refinement import refine

    data = yaml.safe_load((ROOT / "config" / "robots3.yaml").read_text())
    data["plan"] = data["plan"][:2]  # two cells: R1 refines in about a second
    short = problem_from_dict(data, str(ROOT / "config" / "robots3.yaml"))
    ctrl = LocalController(wire.controller_document(refine(short, "R1")))
    plots.plot_partitions(ctrl, "unused.png", short.system)
    x = np.array([(c.lo + c.hi) / 2 for c in short.plan])
    short.system.plot(short, np.arange(len(x)) * short.tau, x[None], tmp_path / "paths.png")
    partitions, paths = figures  # the paths plug-in saves with agrefine.io.plots.save_figure too
    legend = [t.get_text() for t in partitions.legends[0].get_texts()]
    assert legend[0].startswith("valid symbol") and legend[1].startswith("invalid symbol")
    assert "projected on x1, y1" in partitions._suptitle.get_text()
    assert any("plan cells" in t.get_text() for t in paths.axes[0].get_legend().get_texts())


def test_state_panels_take_each_states_unit_from_the_model(tmp_path, figures):
    """The robots without their plot plug-in: m and rad per panel, no temperature, no °C."""
    import dataclasses

    from agrefine.problem import load_problem

    robots3 = load_problem(ROOT / "config" / "robots3.yaml")
    problem = dataclasses.replace(robots3, system=dataclasses.replace(robots3.system, plot=None))
    x = np.array([(c.lo + c.hi) / 2 for c in problem.plan])
    times = np.arange(problem.r + 1) * problem.tau
    t0, t1 = times[:-1], times[1:]
    applied = (t0, t1, np.zeros((problem.r, problem.system.p)), np.zeros((problem.r, problem.system.q)))
    plots.plot_trajectories(problem, times, x[None], tmp_path / "t.png", applied=applied)
    fig, = figures
    n = problem.system.n
    assert [ax.get_ylabel() for ax in fig.axes[:3]] == ["state (m)", "state (m)", "state (rad)"]
    assert fig.axes[n + 1].get_ylabel() == "disturbance w(t)"  # m/s and rad/s: no one unit
    assert not any("°C" in ax.get_ylabel() or "temperature" in ax.get_ylabel() for ax in fig.axes)


def test_tight_layout_lays_out_as_figure_tight_layout_and_leaves_no_engine():
    """plots._tight_layout gives the subplot parameters of Figure.tight_layout, without the
    placeholder layout engine for which savefig would draw the whole figure twice."""
    plots.preload()
    import matplotlib.pyplot as plt

    pars = []
    for ours in (False, True):
        fig, axes = plt.subplots(2, 3, figsize=(8, 5))
        for ax in axes.flat:
            ax.set_ylabel("temperature (°C)")
            ax.set_xlabel("time (h)")
        fig.suptitle("a title")
        if ours:
            plots._tight_layout(fig, rect=(0, 0.05, 1, 1))
            assert fig.get_layout_engine() is None
        else:
            fig.tight_layout(rect=(0, 0.05, 1, 1))
            assert fig.get_layout_engine() is not None  # the engine savefig draws an extra time for
        p = fig.subplotpars
        pars.append((p.left, p.right, p.bottom, p.top, p.wspace, p.hspace))
        plt.close(fig)
    assert pars[0] == pytest.approx(pars[1]) and pars[0] != pytest.approx((0.125, 0.9, 0.11, 0.88, 0.2, 0.2))


def test_a_long_lasso_run_plots_its_last_hours_and_its_margins_per_position(tmp_path, figures):
    """10 000 steps of the comfort building (7 MB of trajectory.csv): trajectory.png shows the last
    WINDOW_STEPS steps up to the summary's last step, read from the end of the files; margins.png the
    worst margin per plan position over the whole run."""
    import time

    from agrefine.plan_monitor import PlanMonitor
    from agrefine.problem import load_problem

    comfort = load_problem(ROOT / "config" / "building8_comfort.yaml")
    tau, last = comfort.tau, 10_000
    centre = lambda k: (comfort.plan.cell_at(k).lo + comfort.plan.cell_at(k).hi) / 2  # noqa: E731
    traj = wire.TrajectoryWriter(tmp_path / wire.TRAJECTORY_FILE, comfort.system.states)
    traj.start(0.0, centre(0))
    applied = wire.AppliedWriter(tmp_path / wire.APPLIED_FILE, comfort.system.inputs, comfort.system.disturbances)
    applied.start()
    monitor = PlanMonitor(comfort.plan, tau)
    monitor.check(0, centre(0))
    for k in range(last):
        traj.append([((k + j / 12) * tau, centre(k + 1) + 0.01 * j) for j in range(1, 13)])
        applied.append([((k + j / 12) * tau, (k + (j + 1) / 12) * tau, np.full(8, -0.5), comfort.w_lo)
                        for j in range(12)])
        monitor.check(k + 1, centre(k + 1) - (0.3 if k == 7_000 else 0.0))
    assert (tmp_path / wire.TRAJECTORY_FILE).stat().st_size > 7e6
    final = wire.final_verdict_document(comfort.hash, monitor.stopped(15, tmp_path / wire.TRAJECTORY_FILE))
    wire.write_json(tmp_path / wire.SUMMARY_FILE, monitor.summary(comfort, final, {}, None))
    start = time.perf_counter()
    assert plots.plot_run(comfort, tmp_path) == tmp_path / "trajectory.png"
    seconds = time.perf_counter() - start
    fig, = figures
    t0, t1 = fig.axes[0].get_xlim()
    hours = np.array([(last - plots.WINDOW_STEPS) * tau, last * tau]) / 3600
    assert hours[0] - 2 < t0 <= hours[0] and hours[1] <= t1 < hours[1] + 2  # the last 24 h (and the axes margins)
    assert "satisfied" in fig._suptitle.get_text() and seconds < 20
    assert plots.plot_run_margins(comfort, tmp_path) == tmp_path / "margins.png"
    bars = figures[1].axes[0].patches
    assert len(bars) == len(comfort.plan) == 6
    worst = monitor.worst_margin_per_position()
    assert [b.get_height() for b in bars] == pytest.approx([worst[j] for j in range(6)])
    assert worst[5] == pytest.approx(0.7)  # step 7001, 0.3 °C nearer the boundary than the others
    texts = [t.get_text() for t in figures[1].axes[0].texts]
    assert texts[5] == "9996 steps\nworst at k=7001" and texts[0] == "1 step\nworst at k=0"
    assert "10001 steps" in figures[1].axes[0].get_title()
