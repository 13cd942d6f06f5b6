"""The ``spec:`` section of a problem file: reach-avoid-stay over boxes of the state space.

A :class:`Spec` asks, at the sampling instants ``kτ`` (the paper's semantics, Sec. 2): start in
``initial`` (a point or a box the guaranteed region must contain) or in the cell ``start`` (the paper's
``σ^0``: some part of it guaranteed), never touch an ``avoid`` box, be inside ``reach`` at some step
``r ≤ horizon``, and with ``stay`` remain in ``reach`` for ever after. The state space ``X`` is the set
never left (every plan cell is a cell of its grid). A plan satisfies it (:meth:`Spec.violation`) when its
first cell holds the start, no cell meets an avoid box (boxes are closed: a cell sharing a face with one
is excluded, since ``x^k`` may lie anywhere in its closed cell), a finite plan's last cell lies in ``reach``
(``stay: false``), a lasso's every cycle cell lies in ``reach`` (``stay: true``), and the steps before the
target (the finite plan's ``r``, the lasso's prefix) are at most ``horizon``. Then ``x^k ∈ σ^k`` for every
``k``, the guarantee of the composed controller, gives the specification.

Boxes are written ``{state: [lo, hi], …}`` (``initial`` also ``{state: value}``); a state left out spans
its whole range in ``X``. :func:`spec_from_mapping` validates the section with one-line errors naming
the key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..boxes import Box
from ..errors import ProblemError, shown
from ..problem.validation import MAX_PLAN_CELLS, check_keys

__all__ = ["Spec", "spec_from_mapping", "MAX_AVOID_BOXES", "MAX_PLANS", "MAX_SPEC_CELLS", "DEFAULT_MAX_PLANS"]

#: Most boxes ``spec.avoid`` may list.
MAX_AVOID_BOXES = 1000
#: Most candidate plans ``spec.max_plans`` may allow (each costs a refinement of every subsystem).
MAX_PLANS = 100
#: Candidate plans refined by default before the search gives up.
DEFAULT_MAX_PLANS = 8
#: Most cells of the grid a plan search handles (its free and target masks hold one byte a cell).
MAX_SPEC_CELLS = 10 ** 7

_KEYS = {"initial", "start", "reach", "avoid", "stay", "horizon", "max_plans"}


@dataclass(frozen=True)
class Spec:
    """A validated reach-avoid-stay specification (boxes over all ``n`` states, closed).

    initial: the box (``lo == hi`` for a point) the guaranteed region must contain, or ``None``;
    start: the plan's first cell (``None`` with ``initial``: the cells holding it); reach: the target
    box; avoid: the obstacles; stay: hold ``reach`` for ever (a lasso plan); horizon: most steps
    before the target (``None``: :data:`~agrefine.problem.validation.MAX_PLAN_CELLS` - 1);
    max_plans: most candidate plans refined.
    """

    reach: Box
    avoid: tuple = ()
    initial: Optional[Box] = None
    start: Optional[Box] = None
    stay: bool = False
    horizon: Optional[int] = None
    max_plans: int = DEFAULT_MAX_PLANS
    raw: dict = field(default_factory=dict, compare=False)

    @property
    def steps_bound(self) -> int:
        """The most steps before the target: ``horizon``, else the plan-size bound."""
        return self.horizon if self.horizon is not None else MAX_PLAN_CELLS - 1

    def avoids(self, lo, hi) -> np.ndarray:
        """``(N,)`` bool: the closed boxes ``[lo, hi] (N, n)`` meet no avoid box (not even on a face)."""
        lo, hi = np.atleast_2d(lo), np.atleast_2d(hi)
        free = np.ones(lo.shape[0], dtype=bool)
        for box in self.avoid:
            free &= ~np.all((lo <= box.hi) & (hi >= box.lo), axis=1)
        return free

    def inside_target(self, lo, hi) -> np.ndarray:
        """``(N,)`` bool: the boxes lie in ``reach``."""
        lo, hi = np.atleast_2d(lo), np.atleast_2d(hi)
        return np.all((lo >= self.reach.lo) & (hi <= self.reach.hi), axis=1)

    def holds_start(self, cell: Box) -> bool:
        """Whether a plan may start in ``cell``: it is ``start``, or it contains ``initial``."""
        if self.start is not None:
            return cell == self.start
        return bool(np.all(cell.lo <= self.initial.lo) and np.all(self.initial.hi <= cell.hi))

    def violation(self, plan, grid) -> Optional[str]:
        """Why ``plan`` (a :class:`~agrefine.plan.Plan`) does not satisfy the specification on the cells
        of ``grid`` (per state, the sorted cell boundaries), or ``None`` if it does."""
        for k, cell in enumerate(plan):
            if not _is_cell(cell, grid):
                return f"plan cell {k} is not a cell of the grid"
        lo = np.array([c.lo for c in plan])
        hi = np.array([c.hi for c in plan])
        free = self.avoids(lo, hi)
        if not free.all():
            return f"plan cell {int(np.argmin(free))} meets an avoid box"
        if not self.holds_start(plan[0]):
            what = "the start cell" if self.start is not None else "the initial set"
            return f"the plan's first cell does not hold {what}"
        if self.stay != plan.lasso:
            return ("the specification holds the target for ever: the plan must be a lasso" if self.stay
                    else "the specification reaches the target: the plan must be finite")
        if plan.lasso:
            inside = self.inside_target(lo[plan.cycle_start:], hi[plan.cycle_start:])
            if not inside.all():
                return f"cycle cell {plan.cycle_start + int(np.argmin(inside))} is not inside the target"
            steps = plan.cycle_start
        else:
            if not self.inside_target(lo[-1:], hi[-1:])[0]:
                return "the plan's last cell is not inside the target"
            steps = len(plan) - 1
        if steps > self.steps_bound:
            return f"{steps} steps before the target, more than the horizon {self.steps_bound}"
        return None

    def document(self) -> dict:
        """The JSON form: boxes as ``[[lo, hi], …]`` over all states."""
        return {"initial": self.initial.as_list() if self.initial is not None else None,
                "start": self.start.as_list() if self.start is not None else None,
                "reach": self.reach.as_list(), "avoid": [b.as_list() for b in self.avoid], "stay": self.stay,
                "horizon": self.horizon, "max_plans": self.max_plans}


def _is_cell(cell: Box, grid) -> bool:
    """Whether ``cell`` is a cell of ``grid`` (to rounding)."""
    for j, bounds in enumerate(grid):
        tol = 1e-9 * max(1.0, float(bounds[-1] - bounds[0]))
        i = int(np.argmin(np.abs(bounds - cell.lo[j])))
        if abs(bounds[i] - cell.lo[j]) > tol or i + 1 >= bounds.size or abs(bounds[i + 1] - cell.hi[j]) > tol:
            return False
    return True


def _real(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def _box(raw, states, x_lo, x_hi, where, points: bool = False) -> Box:
    """``{state: [lo, hi]}`` (``points``: also ``{state: value}``) -> a :class:`Box` over all states; a state
    left out spans ``[x_lo, x_hi]``."""
    check_keys(raw, states, where)
    if not raw:
        raise ProblemError(f"{where}: name at least one state")
    lo, hi = np.array(x_lo, dtype=float), np.array(x_hi, dtype=float)
    for name, iv in raw.items():
        j = states.index(name)
        if points and _real(iv):
            lo[j] = hi[j] = float(iv)
            continue
        if not isinstance(iv, list) or len(iv) != 2 or not all(_real(v) for v in iv):
            what = "a value or [lo, hi]" if points else "[lo, hi]"
            raise ProblemError(f"{where}.{name}: expected {what} of finite numbers, got {shown(iv)}")
        if iv[0] > iv[1]:
            raise ProblemError(f"{where}.{name}: lower bound {iv[0]:g} above upper bound {iv[1]:g}")
        lo[j], hi[j] = float(iv[0]), float(iv[1])
    return Box(lo, hi)


def _off_space(box: Box, states, x_lo, x_hi, where, inside: bool):
    """Raise if ``box`` is off the state space: outside it (``inside``: not within it) in some state."""
    for j, name in enumerate(states):
        a, b = box.lo[j], box.hi[j]
        if (inside and (a < x_lo[j] or b > x_hi[j])) or (not inside and (b < x_lo[j] or a > x_hi[j])):
            rel = "not inside" if inside else "outside"
            raise ProblemError(f"{where}: [{a:g}, {b:g}] for {name} is {rel} the state space "
                               f"[{x_lo[j]:g}, {x_hi[j]:g}]")


def _count(value, where, least, most) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not least <= value <= most:
        raise ProblemError(f"{where}: expected an integer {least} … {most}, got {shown(value)}")
    return value


def spec_from_mapping(raw, states, x_lo, x_hi, grid) -> Spec:
    """Validate a file's ``spec:`` mapping against the state names and the grid of ``X``; every
    refusal is a :class:`ProblemError` naming the key."""
    check_keys(raw, _KEYS, "spec")
    states = list(states)
    if "reach" not in raw:
        raise ProblemError("spec: missing key 'reach' (the target box)")
    if ("initial" in raw) == ("start" in raw):
        raise ProblemError("spec: give exactly one of 'initial' (a point or box to guarantee) and 'start' "
                           "(the plan's first cell)")
    cells = math.prod(len(g) - 1 for g in grid)
    if cells > MAX_SPEC_CELLS:
        raise ProblemError(f"spec: the grid of state_space has {cells} cells, more than the {MAX_SPEC_CELLS} "
                           "a plan search handles")
    reach = _box(raw["reach"], states, x_lo, x_hi, "spec.reach")
    _off_space(reach, states, x_lo, x_hi, "spec.reach", inside=False)
    avoid_raw = raw.get("avoid") or []
    if not isinstance(avoid_raw, list):
        raise ProblemError("spec.avoid: expected a list of boxes")
    if len(avoid_raw) > MAX_AVOID_BOXES:
        raise ProblemError(f"spec.avoid: {len(avoid_raw)} boxes, more than {MAX_AVOID_BOXES}")
    avoid = []
    for i, b in enumerate(avoid_raw):
        box = _box(b, states, x_lo, x_hi, f"spec.avoid[{i}]")
        _off_space(box, states, x_lo, x_hi, f"spec.avoid[{i}]", inside=False)
        avoid.append(box)
    initial = start = None
    if "initial" in raw:
        initial = _box(raw["initial"], states, x_lo, x_hi, "spec.initial", points=True)
        _off_space(initial, states, x_lo, x_hi, "spec.initial", inside=True)
    else:
        from ..problem.validation import plan_cell
        start = plan_cell(raw["start"], grid, states, "spec.start")
    stay = raw.get("stay", False)
    if not isinstance(stay, bool):
        raise ProblemError(f"spec.stay: expected true or false, got {shown(stay)}")
    horizon = raw.get("horizon")
    if horizon is not None:
        horizon = _count(horizon, "spec.horizon", 1, MAX_PLAN_CELLS - 1)
    max_plans = _count(raw.get("max_plans", DEFAULT_MAX_PLANS), "spec.max_plans", 1, MAX_PLANS)
    spec = Spec(reach=reach, avoid=tuple(avoid), initial=initial, start=start, stay=stay, horizon=horizon,
                max_plans=max_plans, raw=dict(raw))
    _check_sets(spec, states, grid)
    return spec


def _check_sets(spec: Spec, states, grid):
    """The start and the target against the obstacles and the grid (one-line errors)."""
    for i, box in enumerate(spec.avoid):
        if np.all(box.lo <= spec.reach.lo) and np.all(spec.reach.hi <= box.hi):
            raise ProblemError(f"spec.reach: the target lies inside the obstacle spec.avoid[{i}]")
    first = spec.initial if spec.initial is not None else spec.start
    key = "spec.initial" if spec.initial is not None else "spec.start"
    if not spec.avoids(first.lo, first.hi)[0]:
        i = next(i for i, b in enumerate(spec.avoid) if np.all(first.lo <= b.hi) and np.all(first.hi >= b.lo))
        raise ProblemError(f"{key}: meets the obstacle spec.avoid[{i}]")
    # a cell of the grid inside the target, free of the obstacles: per dimension the cells inside [lo, hi]
    inner = []
    for j, bounds in enumerate(grid):
        lo_ok = bounds[:-1] >= spec.reach.lo[j] - 1e-12 * max(1.0, abs(spec.reach.lo[j]))
        hi_ok = bounds[1:] <= spec.reach.hi[j] + 1e-12 * max(1.0, abs(spec.reach.hi[j]))
        idx = np.flatnonzero(lo_ok & hi_ok)
        if idx.size == 0:
            raise ProblemError(f"spec.reach: no cell of the grid lies inside the target in {states[j]} "
                               f"([{spec.reach.lo[j]:g}, {spec.reach.hi[j]:g}]; cell boundaries "
                               f"{', '.join(f'{b:g}' for b in bounds[:8])}{' …' if bounds.size > 8 else ''})")
        inner.append(idx)
    count = math.prod(len(i) for i in inner)
    if spec.avoid and count <= 100_000:
        mesh = np.stack(np.meshgrid(*inner, indexing="ij"), axis=-1).reshape(-1, len(grid))
        lo = np.stack([grid[j][mesh[:, j]] for j in range(len(grid))], axis=1)
        hi = np.stack([grid[j][mesh[:, j] + 1] for j in range(len(grid))], axis=1)
        if not spec.avoids(lo, hi).any():
            raise ProblemError("spec.reach: every cell of the grid inside the target meets an obstacle")
    if spec.initial is not None:
        for j, bounds in enumerate(grid):
            inside = (bounds[:-1] <= spec.initial.lo[j]) & (spec.initial.hi[j] <= bounds[1:])
            if not inside.any():
                raise ProblemError(f"spec.initial: [{spec.initial.lo[j]:g}, {spec.initial.hi[j]:g}] for {states[j]} "
                                   "spans several cells of the grid; a plan starts in one cell")
