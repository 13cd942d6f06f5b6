"""SCOTS's vehicle: a kinematic bicycle (``examples/vehicle`` of SCOTS v0.2), not monotone.

State ``(x, y, θ)`` (m, m, rad), inputs ``u1`` (speed, m/s) and ``u2`` (steering angle, rad), and an
additive disturbance ``w`` (m/s, m/s, rad/s; zero in SCOTS's example):

    dx/dt = u1 cos(α + θ) / cos α + w_x
    dy/dt = u1 sin(α + θ) / cos α + w_y          α = atan(tan(u2) / 2)
    dθ/dt = u1 tan u2 + w_θ

(Rungger & Zamani, "SCOTS: A Tool for the Synthesis of Symbolic Controllers", HSCC 2016; the model
after Åström & Murray, "Feedback Systems", 2008, Sec. 2.4). With ``t = tan u2`` and
``m = sqrt(1 + t²/4)``, ``cos(α + θ) / cos α = cos θ - (t/2) sin θ = m cos(θ + α)`` and
``sin(α + θ) / cos α = m sin(θ + α)``: the form both the right-hand side and the Jacobian bounds use.

Not monotone: ``∂ẋ/∂θ = -u1 m sin(θ + α)`` changes sign with ``θ``. :func:`vehicle` attaches
exact interval Jacobian bounds over boxes (interval sine and cosine of :mod:`agrefine_sim.robots`,
interval products), valid for ``|u2| < π/2``, for the mixed-monotone and growth-bound reach methods,
and a plot plug-in (:func:`plot_paths`): the paths in the x–y plane with the specification's
obstacles and target.
"""
from __future__ import annotations

import numpy as np

from agrefine.systems import System

from .robots import _times, cos_range, sin_range

__all__ = ["vehicle", "plot_paths", "tan_range", "square_range"]

#: Steering angles must stay below this (rad): ``tan`` is finite and increasing on ``(-π/2, π/2)``.
MAX_STEER = 1.5


def tan_range(a, b):
    """``(lo, hi)`` of ``tan`` over ``[a, b] ⊂ (-π/2, π/2)`` (increasing there)."""
    return np.tan(a), np.tan(b)


def square_range(a, b):
    """``(lo, hi)`` of ``x²`` over ``[a, b]`` elementwise."""
    lo = np.where((a <= 0) & (b >= 0), 0.0, np.minimum(a * a, b * b))
    return lo, np.maximum(a * a, b * b)


def vehicle():
    """The :class:`~agrefine.systems.System` of SCOTS's vehicle (states ``x, y, theta``; inputs ``u1, u2``;
    disturbances ``wx, wy, wtheta``).

    The Jacobian bounds hold for steering angles in ``[-1.5, 1.5]`` rad (``tan`` finite): the problem's
    input bounds must lie there (checked when the bounds are first used).
    """

    def rhs(x, u, w):
        th, v, t = x[:, 2], u[:, 0], np.tan(u[:, 1])
        c, s = np.cos(th), np.sin(th)
        out = np.empty(np.shape(x))
        out[:, 0] = v * (c - 0.5 * t * s)
        out[:, 1] = v * (s + 0.5 * t * c)
        out[:, 2] = v * t
        return out + w

    jx_template = np.zeros((3, 3))
    jw = np.eye(3)

    def jacobian_bounds(x_lo, x_hi, u_lo, u_hi, w_lo, w_hi):
        """Bounds of ``∂f/∂x (N,3,3)``, ``∂f/∂u (N,3,2)``, ``∂f/∂w (N,3,3)`` over the boxes."""
        if np.any(np.abs(u_lo[:, 1]) > MAX_STEER) or np.any(np.abs(u_hi[:, 1]) > MAX_STEER):
            raise ValueError(f"vehicle: steering angles beyond ±{MAX_STEER} rad (tan u2 unbounded near π/2)")
        nbox = x_lo.shape[0]
        v_lo, v_hi = u_lo[:, 0], u_hi[:, 0]
        t_lo, t_hi = tan_range(u_lo[:, 1], u_hi[:, 1])
        t2_lo, t2_hi = square_range(t_lo, t_hi)
        m_lo, m_hi = np.sqrt(1 + t2_lo / 4), np.sqrt(1 + t2_hi / 4)      # m = sqrt(1 + t²/4) > 0
        a_lo, a_hi = np.arctan(t_lo / 2), np.arctan(t_hi / 2)          # α, increasing in t
        ph_lo, ph_hi = x_lo[:, 2] + a_lo, x_hi[:, 2] + a_hi            # θ + α
        c_lo, c_hi = cos_range(ph_lo, ph_hi)
        s_lo, s_hi = sin_range(ph_lo, ph_hi)
        g1 = _times(m_lo, m_hi, c_lo, c_hi)                            # cos θ - (t/2) sin θ = m cos(θ + α)
        g2 = _times(m_lo, m_hi, s_lo, s_hi)                            # sin θ + (t/2) cos θ = m sin(θ + α)
        jx_lo = np.repeat(jx_template[None], nbox, axis=0)
        jx_hi = jx_lo.copy()
        jx_lo[:, 0, 2], jx_hi[:, 0, 2] = _times(v_lo, v_hi, -g2[1], -g2[0])  # ∂ẋ/∂θ = -u1 g2
        jx_lo[:, 1, 2], jx_hi[:, 1, 2] = _times(v_lo, v_hi, *g1)             # ∂ẏ/∂θ = u1 g1
        ju_lo, ju_hi = np.zeros((nbox, 3, 2)), np.zeros((nbox, 3, 2))
        ju_lo[:, 0, 0], ju_hi[:, 0, 0] = g1                                   # ∂f/∂u1 = (g1, g2, t)
        ju_lo[:, 1, 0], ju_hi[:, 1, 0] = g2
        ju_lo[:, 2, 0], ju_hi[:, 2, 0] = t_lo, t_hi
        sec2 = (1 + t2_lo, 1 + t2_hi)                                         # sec² u2 = 1 + tan² u2
        vs = _times(v_lo, v_hi, *sec2)                                        # u1 sec² u2
        sn_lo, sn_hi = sin_range(x_lo[:, 2], x_hi[:, 2])
        cs_lo, cs_hi = cos_range(x_lo[:, 2], x_hi[:, 2])
        ju_lo[:, 0, 1], ju_hi[:, 0, 1] = _times(*vs, -0.5 * sn_hi, -0.5 * sn_lo)  # ∂ẋ/∂u2 = -u1 sec² u2 sin θ / 2
        ju_lo[:, 1, 1], ju_hi[:, 1, 1] = _times(*vs, 0.5 * cs_lo, 0.5 * cs_hi)    # ∂ẏ/∂u2 = u1 sec² u2 cos θ / 2
        ju_lo[:, 2, 1], ju_hi[:, 2, 1] = vs                                       # ∂θ̇/∂u2 = u1 sec² u2
        return jx_lo, jx_hi, ju_lo, ju_hi, jw, jw

    return System(
        rhs=rhs,
        states=["x", "y", "theta"],
        inputs=["u1", "u2"],
        disturbances=["wx", "wy", "wtheta"],
        kind="continuous",
        description="SCOTS's vehicle (kinematic bicycle, α = atan(tan(u2)/2))",
        jacobian_bounds=jacobian_bounds,
        plot=plot_paths,
        units=["m", "m", "rad"],
        input_units=["m/s", "rad"],
        disturbance_units=["m/s", "m/s", "rad/s"],
    )


def plot_paths(problem, times, trajectories, path, title="closed loop"):
    """The paths in the x–y plane over the specification's obstacles and target, and the plan's cells
    (``System.plot`` of :func:`vehicle`).

    times: ``(T,)`` s; trajectories: ``(runs, T, 3)``; the obstacles (``spec.avoid``) are filled grey,
    the target (``spec.reach``) green, every plan cell outlined; starts are dots, ends crosses.
    Returns the PNG's path.
    """
    import matplotlib

    matplotlib.use("Agg")
    from agrefine.io.plots import save_figure

    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    spec = getattr(problem, "spec", None)
    xy = [0, 1]
    if problem.plan is not None:
        for cell in problem.plan:
            lo, hi = cell.lo[xy], cell.hi[xy]
            ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, edgecolor="tab:blue", linewidth=0.5, alpha=0.35))
    if spec is not None:
        for box in spec.avoid:
            lo, hi = np.maximum(box.lo[xy], problem.x_lo[xy]), np.minimum(box.hi[xy], problem.x_hi[xy])
            ax.add_patch(Rectangle(lo, *(hi - lo), color="0.35"))
        lo, hi = spec.reach.lo[xy], spec.reach.hi[xy]
        ax.add_patch(Rectangle(lo, *(hi - lo), color="tab:green", alpha=0.6, label="target"))
    ax.plot(trajectories[:, :, 0].T, trajectories[:, :, 1].T, color="tab:red", linewidth=0.8, alpha=0.7)
    ax.plot(trajectories[:, 0, 0], trajectories[:, 0, 1], "o", color="tab:red", markersize=3, label="start")
    ax.plot(trajectories[:, -1, 0], trajectories[:, -1, 1], "x", color="k", markersize=4, label="end")
    ax.set_xlim(problem.x_lo[0], problem.x_hi[0])
    ax.set_ylim(problem.x_lo[1], problem.x_hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, fontsize=8)
    runs = trajectories.shape[0]
    ax.set_title(f"{title}: {runs} run{'s' if runs != 1 else ''}, {times[-1]:g} s; obstacles grey, plan cells blue")
    fig.tight_layout()
    return save_figure(fig, path)
