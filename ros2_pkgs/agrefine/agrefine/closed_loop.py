"""In-process closed loop: the true plant under ``C_c^X``, checked against the plan.

Runs start at random points of the guaranteed region ``V_1^0 ⋒ … ⋒ V_m^0`` (a
quarter of them at vertices of its boxes), each under one disturbance scenario
(cycled through :data:`~agrefine.disturbances.SCENARIOS`). Between sampling
instants the plant is integrated with RK4 on ``pieces × substeps`` steps per
period (a discrete-time plant: its map once, one piece); at every instant ``x^k ∈ σ^k`` is checked by a
:class:`~agrefine.plan_monitor.PlanMonitor` (margin: the smallest distance to the
cell's boundary, negative outside).
"""
from __future__ import annotations

import numpy as np

from .disturbances import SCENARIOS, make_disturbance
from .errors import OutsideGuarantee
from .plan_monitor import PlanMonitor
from .policies import input_cost
from .systems import simulate_piecewise

__all__ = ["sample_region", "closed_loop", "default_steps", "KEEP_STEPS"]


def sample_region(region, count: int, rng, vertex_share: float = 0.25) -> np.ndarray:
    """``(count, n)`` points of a union of boxes: uniform by volume, some at box vertices.

    ``region``: a :class:`~agrefine.composition.SymbolSet` over all states, or a list of
    them over disjoint dimensions (the factors of a product, each sampled independently).
    """
    if isinstance(region, (list, tuple)):
        n = sum(c.dims.size for c in region)
        out = np.empty((count, n))
        for c in region:
            out[:, c.dims] = sample_region(c, count, rng, vertex_share)
        return out
    vol = np.prod(region.hi - region.lo, axis=1)
    prob = vol / vol.sum() if vol.sum() > 0 else np.full(len(vol), 1 / len(vol))
    pick = rng.choice(len(vol), size=count, p=prob)
    lo, hi = region.lo[pick], region.hi[pick]
    t = rng.random(lo.shape)
    vert = rng.random(count) < vertex_share
    t[vert] = rng.integers(0, 2, size=(int(vert.sum()), lo.shape[1]))
    return lo + t * (hi - lo)


#: Plan steps whose sampled trajectories a closed loop keeps (the last ones): memory stays bounded for long runs.
KEEP_STEPS = 48


def default_steps(plan) -> int:
    """The last plan step a closed loop runs to by default: ``r`` of a finite plan, the prefix and 10
    passes of the cycle of a lasso."""
    return plan.steps_for(10)


def closed_loop(problem, controller, runs: int, seed: int = 0, pieces: int = 12, substeps: int = 10,
                scenarios=SCENARIOS, progress=None, steps=None) -> dict:
    """Simulate ``runs`` closed loops over the plan, to plan step ``steps`` (default
    :func:`default_steps`; at most ``r`` for a finite plan); returns figures and trajectories.

    Result keys: ``runs``, ``steps``, ``scenarios`` (name per run), ``violations_per_step``
    (``{k: count}``), ``violations`` (runs with any), ``outside_guarantee``,
    ``worst_margin``, ``worst_margin_per_step`` and ``worst_margin_per_position`` (over the passes of a
    cycle), ``cost`` (``{"per_run", "total"}``: the inputs' cost ``Σ_k Σ_j w_j |u_j(k)|`` of
    ``controller.cost``, per run and summed), ``times`` ``(T,)`` and ``trajectories`` ``(runs, T, n)``
    of the last :data:`KEEP_STEPS` steps.
    """
    rng = np.random.default_rng(seed)
    if problem.system.kind == "discrete":  # F once per period: one piece (its disturbance value holds)
        pieces = 1
    region = controller.guaranteed_components(0)
    if any(len(c) == 0 for c in region):
        raise OutsideGuarantee("the guaranteed region is empty: nothing to simulate")
    x = sample_region(region, runs, rng)
    names = [scenarios[i % len(scenarios)] for i in range(runs)]
    dist = [make_disturbance(s, problem.w_lo, problem.w_hi, problem.tau, pieces, seed=rng.integers(2**32))
            for s in names]
    r = default_steps(problem.plan) if steps is None else int(steps)
    monitor = PlanMonitor(problem.plan, problem.tau, last_step=r, keep=None)  # every step: its figures are per step
    keep_from = max(0, r - KEEP_STEPS)
    traj = [x.copy()] if keep_from == 0 else []
    times = [0.0] if keep_from == 0 else []
    bad = np.zeros(runs, dtype=bool)
    outside = 0
    weights = problem.controller.weights(problem.system.inputs)
    cost = np.zeros(runs)
    for k in range(r + 1):
        check = monitor.check(k, x)
        bad |= ~check.inside
        if k == r:
            break
        u = controller.inputs(x, k)
        off = np.isnan(u).any(axis=1)
        if off.any():
            outside += int(off.sum())
            bad |= off
            u[off] = (problem.u_lo + problem.u_hi) / 2  # any input: the run already counts as violated
        cost += input_cost(u, weights)
        w = np.stack([d.values(k) for d in dist], axis=1)  # (pieces, runs, q)
        if k == keep_from and k:
            traj.append(x.copy())
            times.append(k * problem.tau)
        for j in range(pieces):
            x = simulate_piecewise(problem.system, x, u, w[j:j + 1], problem.tau / pieces, substeps)
            if k >= keep_from:
                traj.append(x.copy())
                times.append((k + (j + 1) / pieces) * problem.tau)
        if progress is not None:
            progress({"event": "step", "k": k + 1, "violations": check.violations})
    worst = monitor.worst_margin_per_step()
    return {
        "runs": runs,
        "steps": r,
        "seed": seed,
        "scenarios": names,
        "violations_per_step": monitor.violations_per_step(),
        "violations": int(bad.sum()),
        "outside_guarantee": outside,
        "worst_margin": float(min(worst.values())),
        "worst_margin_per_step": worst,
        "worst_margin_per_position": monitor.worst_margin_per_position(),
        "cost": {"per_run": [float(c) for c in cost], "total": float(cost.sum())},
        "times": np.array(times),
        "trajectories": np.stack(traj, axis=1),
    }
