"""The work a command may start, estimated before it starts (:mod:`agrefine.budget` holds the budget).

The work of refining a subsystem is counted in *state-steps*, one RK4 step of one integrated state in one
reach evaluation, at the most the refinement can reach: ``positions × symbols × inputs × states ×
rk4_steps`` (:func:`refinement_work`; the module docstring of :mod:`agrefine.budget` says what each factor
counts); the model's sign check adds :func:`model_check_work`, a closed-loop simulation
``runs × steps × pieces × substeps × n`` (:func:`check_simulation`). :func:`check_work` refuses a problem
beyond :attr:`~agrefine.budget.Budget.work` with one line naming the budget and the value to raise it to.
"""
from __future__ import annotations

import math

from .budget import BUDGET_ENV, Budget, round_up
from .errors import BudgetError
from .problem.settings import MAX_SYMBOLS_PER_STEP

__all__ = ["refinement_work", "model_check_work", "check_work", "check_simulation"]


def _symbols(refinement, d: int) -> int:
    exponent = d * refinement.max_depth
    if exponent * math.log2(refinement.split) >= 17:
        return MAX_SYMBOLS_PER_STEP
    return min(refinement.split ** exponent, MAX_SYMBOLS_PER_STEP)


def _axis_sizes(values) -> list:
    """Values per input dimension of an ``(M, |J|)`` input grid."""
    if hasattr(values, "sizes"):  # a ProductGrid
        return [int(m) for m in values.sizes]
    import numpy as np

    return [int(np.unique(col).size) for col in np.asarray(values).T]


def refinement_work(problem, sub) -> tuple:
    """``(state-steps, "positions × symbols × inputs × states × rk4_steps")`` of refining ``sub`` (a
    specification's problem: ``spec.max_plans`` candidate plans of up to ``horizon + 1`` positions)."""
    from .search.per_dimension import PerDimension  # the search's rounds bound its evaluations

    refinement = problem.refinement
    d = int(sub.modelled.size)
    if problem.plan is None:  # a specification: up to max_plans candidates of up to steps_bound + 1 positions
        plans, positions = problem.spec.max_plans, problem.spec.steps_bound + 1
    else:
        plans, positions = 1, len(problem.plan.controlled)
    symbols = _symbols(refinement, d)
    if refinement.input_search == "per_dimension":
        inputs = PerDimension.rounds + 1
    elif refinement.refine_inputs:  # midpoints down to the grid's spacing / 2^max_depth in every dimension
        inputs = math.prod((m - 1) * 2 ** refinement.max_depth + 1 for m in _axis_sizes(sub.input_values))
    else:
        inputs = len(sub.input_values)
    if problem.controller.choice == "min_cost":  # the bisection toward cheaper off-grid inputs
        inputs += problem.controller.bisect * int(sub.inputs.size)
    states = d if problem.reach.operator == "tube" else problem.system.n
    steps = problem.reach.rk4_steps
    factors = (positions, symbols, inputs, states, steps)
    how = " × ".join(map(str, factors))
    return plans * math.prod(factors), (f"{plans} candidate plans × {how}" if problem.plan is None else how)


def _refuse(problem, what: str, work: float, budget: Budget, how: str):
    where = f"{problem.source}: " if problem.source else ""
    raise BudgetError(f"{where}{what} may take up to {work:.3g} state-steps ({how}), more than the work budget of "
                      f"{budget.work:.3g}; raise it with --budget work={round_up(work)} (or {BUDGET_ENV})")


def model_check_work(problem) -> float:
    """State-steps of the model's sign check (:func:`agrefine.reach.checks.jacobian_signs`: central differences
    in each of the ``n + p + q`` variables at ``samples`` points, 4 model evaluations of a state per RK4 step):
    ``2 (n + p + q) · samples · n / 4``; 0 for a model that is affine or with a method that checks no signs."""
    system, reach = problem.system, problem.reach
    if system.affine is not None or reach.method not in ("auto", "monotone"):
        return 0.0
    columns = system.n + system.p + system.q
    samples = reach.sign_check_samples
    if samples == "auto":  # as agrefine.reach.checks.check_model picks it
        samples = min(2000, max(64, 40_000 // columns))
    return 2 * columns * samples * system.n / 4


def check_work(problem, budget: Budget, names=None) -> float:
    """Refuse (:class:`BudgetError`) refining the subsystems ``names`` (default: all) of ``problem`` and
    checking its model beyond ``budget.work``; the estimate (state-steps, their sum) otherwise."""
    subs = [problem.subsystem(n) for n in names] if names else problem.subsystems
    works = [(refinement_work(problem, s), s.name) for s in subs]
    checks = model_check_work(problem)
    total = sum(w for (w, _), _ in works) + checks
    if total > budget.work:
        (worst, how), name = max(works, key=lambda item: item[0][0])
        what = f"refining {name}" if len(works) == 1 else f"refining {len(works)} subsystems"
        detail = how if len(works) == 1 else f"the largest, {name}: {how}"
        if checks >= 0.01 * total:
            detail += f"; the model's sign check: {checks:.3g}"
        _refuse(problem, what, total, budget, detail)
    return total


def check_simulation(problem, budget: Budget, runs: int, steps: int, pieces: int, substeps: int) -> float:
    """Refuse a closed-loop simulation beyond ``budget.work``; its estimate (state-steps) otherwise."""
    factors = (runs, steps, pieces, substeps, problem.system.n)
    work = math.prod(factors)
    if work > budget.work:
        _refuse(problem, "the closed loop", work, budget, " × ".join(map(str, factors)) + ": runs × steps × pieces × "
                "substeps × states")
    return work
