"""A team of unicycle robots with lateral formation keeping: coupled and not monotone.

Robot ``i`` (position ``x_i, y_i`` in m, heading ``θ_i`` in rad) follows

    dx_i/dt = v_i cos θ_i + w^x_i
    dy_i/dt = v_i sin θ_i + k Σ_{j ∈ N_i} (y_j + d_ij - y_i) [+ k_lane (ȳ_i - y_i)] + w^y_i
    dθ_i/dt = ω_i + w^θ_i

with speed ``v_i`` (m/s) and turn rate ``ω_i`` (rad/s) as inputs and bounded velocity
disturbances ``w`` (m/s, rad/s); the bracket is there for a robot that keeps a lane ``ȳ_i`` of its
own (``lanes``, e.g. a leader following a marked lane). The formation term is displacement-based formation
control on the lateral offsets (each robot keeps ``y_i - y_j = d_ij`` to its neighbours
``N_i``; Oh, Park & Ahn, "A survey of multi-agent formation control", Automatica 53,
2015), the consensus protocol of Olfati-Saber & Murray (IEEE TAC 49(9), 2004)
acting as a low-level lateral loop on top of the unicycle kinematics, as in
leader-follower formations of unicycles (Lawton, Beard & Young, IEEE Trans. Robot.
Autom. 19(6), 2003). A follower's dynamics depend on its leader's state, so a
decomposition with one subsystem per robot observes the leader's ``y``.

Not monotone: ``∂ẋ_i/∂θ_i = -v_i sin θ_i`` changes sign at ``θ_i = 0`` and
``∂ẏ_i/∂v_i = sin θ_i`` too. :func:`robots` attaches exact Jacobian bounds over boxes
(interval sine and cosine) for the mixed-monotone and growth-bound reach methods, as
``System.jacobian_bounds``, a plot plug-in (``System.plot``, :func:`plot_paths`): the
robots' paths in the x–y plane over the plan cells, and declares each robot ``robot<name>``'s pose
``(x, y, θ)`` and command ``(v, ω)`` in ``System.params`` (``poses``, ``commands``:
:func:`agrefine.wire.plant_poses`), which the ROS graph publishes as ``robot<name>/pose`` and
``robot<name>/cmd_vel``.
"""
from __future__ import annotations

import numpy as np

from agrefine.systems import System

__all__ = ["robots", "plot_paths", "sin_range", "cos_range"]


def sin_range(a, b):
    """``(lo, hi)`` of ``sin`` over ``[a, b]`` elementwise (arrays of equal shape, ``a ≤ b``)."""
    lo = np.minimum(np.sin(a), np.sin(b))
    hi = np.maximum(np.sin(a), np.sin(b))
    # a maximum at π/2 + 2πm, a minimum at -π/2 + 2πm inside [a, b]
    top = np.floor((b - np.pi / 2) / (2 * np.pi)) * 2 * np.pi + np.pi / 2 >= a
    bottom = np.floor((b + np.pi / 2) / (2 * np.pi)) * 2 * np.pi - np.pi / 2 >= a
    return np.where(bottom, -1.0, lo), np.where(top, 1.0, hi)


def cos_range(a, b):
    """``(lo, hi)`` of ``cos`` over ``[a, b]`` elementwise (``cos θ = sin(θ + π/2)``)."""
    return sin_range(a + np.pi / 2, b + np.pi / 2)


def _times(a_lo, a_hi, b_lo, b_hi):
    """Interval product ``[a] · [b]``."""
    c = np.stack([a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi])
    return c.min(axis=0), c.max(axis=0)


def robots(names=("1", "2", "3"), neighbours=None, offsets=None, k=0.1, lanes=None, lane_gain=None):
    """Build the :class:`~agrefine.systems.System` of a team.

    names:      robot names; states ``x<name>, y<name>, th<name>``, inputs ``v<name>, om<name>``,
                disturbances ``wx<name>, wy<name>, wth<name>``.
    neighbours: ``{name: [names]}`` whose ``y`` each robot keeps its offset to (default: each
                robot follows the previous one; the first leads).
    offsets:    ``{name: {neighbour: d}}`` the wanted ``y_i - y_j`` (m; default 0).
    k:          formation gain (1/s).
    lanes:      ``{name: y}`` robots that also keep a lane of their own, ``k_lane (y - y_i)`` (m; e.g. a
                marked lane or a wall followed; default none).
    lane_gain:  ``k_lane`` (1/s; default ``k``).
    """
    names = [str(r) for r in names]
    index = {r: i for i, r in enumerate(names)}
    m = len(names)
    if neighbours is None:
        neighbours = {names[i]: [names[i - 1]] for i in range(1, m)}
    wanted = {str(r): {str(j): float(d) for j, d in (ds or {}).items()} for r, ds in (offsets or {}).items()}
    adj = np.zeros((m, m))
    off = np.zeros(m)  # Σ_j d_ij per robot
    for r, nbrs in neighbours.items():
        r = str(r)
        if r not in index:
            raise ValueError(f"neighbours: unknown robot {r!r}")
        for j in nbrs:
            j = str(j)
            if j not in index or j == r:
                raise ValueError(f"neighbours of robot {r!r}: {j!r} is not another robot")
            adj[index[r], index[j]] = 1.0
            off[index[r]] += wanted.get(r, {}).get(j, 0.0)
    for r, ds in wanted.items():
        for j in ds:
            if r not in index or j not in index or not adj[index[r], index[j]]:
                raise ValueError(f"offsets: robot {r!r} has no neighbour {j!r}")
    lap = np.diag(adj.sum(axis=1)) - adj  # graph Laplacian on the y's
    k = float(k)
    k_lane = k if lane_gain is None else float(lane_gain)
    for r, y in (lanes or {}).items():  # a lane: a fixed neighbour at y, weighted k_lane / k
        r = str(r)
        if r not in index:
            raise ValueError(f"lanes: unknown robot {r!r}")
        lap[index[r], index[r]] += k_lane / k
        off[index[r]] += k_lane / k * float(y)
    ix, iy, ith = (np.arange(m) * 3 + c for c in range(3))
    iv, iom = np.arange(m) * 2, np.arange(m) * 2 + 1

    lap_t = np.ascontiguousarray(lap.T)

    def per_robot(a, nbox):
        """``a`` ``(nbox, 3m)`` or ``(3m,)`` (``2m`` for inputs) as ``(nbox, m, 3)`` (``2``)."""
        if np.ndim(a) != 2 or a.shape[0] != nbox:
            a = np.broadcast_to(a, (nbox, np.shape(a)[-1]))
        return a.reshape(nbox, m, -1)

    def rhs(x, u, w):
        nbox = x.shape[0]
        xs, us, ws = per_robot(x, nbox), per_robot(u, nbox), per_robot(w, nbox)  # (x, y, θ), (v, ω), (w_x, w_y, w_θ)
        th, v = xs[:, :, 2], us[:, :, 0]
        out = np.empty((nbox, m, 3))
        np.multiply(v, np.cos(th), out=out[:, :, 0])
        np.multiply(v, np.sin(th), out=out[:, :, 1])
        out[:, :, 1] -= k * (xs[:, :, 1] @ lap_t - off)  # k Σ_j (y_j + d_ij - y_i) (+ k (y_lane - y_i))
        out[:, :, 2] = us[:, :, 1]
        out += ws
        return out.reshape(nbox, 3 * m)

    n = 3 * m
    jx_const = np.zeros((n, n))
    jx_const[np.ix_(iy, iy)] = -k * lap
    ju_const = np.zeros((n, 2 * m))
    ju_const[ith, iom] = 1.0
    jw_const = np.eye(n)

    def jacobian_bounds(x_lo, x_hi, u_lo, u_hi, w_lo, w_hi):
        """Exact bounds of ``∂f/∂x (N,n,n)``, ``∂f/∂u (N,n,2m)``, ``∂f/∂w (N,n,n)`` over the boxes."""
        nbox = x_lo.shape[0]
        s_lo, s_hi = sin_range(x_lo[:, ith], x_hi[:, ith])
        c_lo, c_hi = cos_range(x_lo[:, ith], x_hi[:, ith])
        v_lo, v_hi = u_lo[:, iv], u_hi[:, iv]
        jx_lo = np.repeat(jx_const[None], nbox, axis=0)
        jx_hi = jx_lo.copy()
        lo, hi = _times(v_lo, v_hi, -s_hi, -s_lo)  # ∂ẋ/∂θ = -v sin θ
        jx_lo[:, ix, ith], jx_hi[:, ix, ith] = lo, hi
        lo, hi = _times(v_lo, v_hi, c_lo, c_hi)  # ∂ẏ/∂θ = v cos θ
        jx_lo[:, iy, ith], jx_hi[:, iy, ith] = lo, hi
        ju_lo = np.repeat(ju_const[None], nbox, axis=0)
        ju_hi = ju_lo.copy()
        ju_lo[:, ix, iv], ju_hi[:, ix, iv] = c_lo, c_hi
        ju_lo[:, iy, iv], ju_hi[:, iy, iv] = s_lo, s_hi
        return jx_lo, jx_hi, ju_lo, ju_hi, jw_const, jw_const

    return System(
        rhs=rhs,
        states=[f"{s}{r}" for r in names for s in ("x", "y", "th")],
        inputs=[f"{s}{r}" for r in names for s in ("v", "om")],
        disturbances=[f"{s}{r}" for r in names for s in ("wx", "wy", "wth")],
        kind="continuous",
        description=f"{m} unicycle robots, lateral formation keeping (gain {k:g}/s)",
        params={"laplacian": lap, "offsets": off,  # the robots' poses and commands (agrefine.wire.plant_poses)
                "poses": {f"robot{r}": {"x": f"x{r}", "y": f"y{r}", "theta": f"th{r}"} for r in names},
                "commands": {f"robot{r}": {"linear": f"v{r}", "angular": f"om{r}"} for r in names}},
        jacobian_bounds=jacobian_bounds,
        plot=plot_paths,
        units=[u for _ in names for u in ("m", "m", "rad")],
        input_units=[u for _ in names for u in ("m/s", "rad/s")],
        disturbance_units=[u for _ in names for u in ("m/s", "m/s", "rad/s")],
    )


def plot_paths(problem, times, trajectories, path, title="closed loop"):
    """The robots' paths in the x–y plane over their plan cells (``System.plot`` of :func:`robots`).

    times: ``(T,)`` s; trajectories: ``(runs, T, n)``; robot ``i``'s cell ``σ^k`` projected on
    ``(x_i, y_i)`` is outlined in its colour and numbered ``k``; its paths are drawn over it,
    starts marked. Returns the PNG's path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    from agrefine.io.plots import save_figure

    states = problem.system.states
    names = [s[1:] for s in states if s.startswith("x")]
    fig, ax = plt.subplots(figsize=(8, 6))
    for c, r in enumerate(names):
        colour = f"C{c}"
        ix, iy = states.index(f"x{r}"), states.index(f"y{r}")
        for k, cell in enumerate(problem.plan):
            lo, hi = cell.lo[[ix, iy]], cell.hi[[ix, iy]]
            ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, edgecolor=colour, linewidth=1.2, alpha=0.6))
            ax.text(lo[0] + 0.05 * (hi[0] - lo[0]), hi[1] - 0.12 * (hi[1] - lo[1]), f"σ{k}", color=colour, fontsize=8)
        ax.plot(trajectories[:, :, ix].T, trajectories[:, :, iy].T, color=colour, linewidth=0.7, alpha=0.6)
        ax.plot(trajectories[:, 0, ix], trajectories[:, 0, iy], "o", color=colour, markersize=3,
                label=f"robot {r} (start: dot)")
    ax.set_xlim(problem.x_lo[states.index(f"x{names[0]}")], problem.x_hi[states.index(f"x{names[0]}")])
    ax.set_ylim(min(problem.x_lo[states.index(f"y{r}")] for r in names),
                max(problem.x_hi[states.index(f"y{r}")] for r in names))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    cell = Rectangle((0, 0), 1, 1, fill=False, edgecolor="grey", linewidth=1.2,
                     label="plan cells σk, in their robot's colour")
    handles = [*ax.get_legend_handles_labels()[0], cell]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=len(handles), fontsize=8)
    runs = trajectories.shape[0]
    ax.set_title(f"{title}: {runs} run{'s' if runs != 1 else ''}, {times[-1]:g} s, plan cells σ^k per robot")
    fig.tight_layout()
    return save_figure(fig, path)
