"""The ``reach:`` and ``refinement:`` settings of a problem, with their defaults.

The defaults are written here only: the loader (:mod:`agrefine.problem`) and the
problem generator (``agrefine_sim.generate``) take them from these classes. An
instance checks its values when it is made, so ``dataclasses.replace`` with a bad
value fails with the message a problem file would get.

The strategy names are listed here, so that validating a file needs none of the
modules implementing them; their registries (:data:`agrefine.reach.METHODS`,
:data:`agrefine.obligations.FORMS`, :data:`agrefine.search.SEARCHES`) have exactly
these keys (a test checks it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..errors import ProblemError, shown
from .validation import check_keys, vector

__all__ = ["ReachSettings", "RefinementSettings", "ControllerSettings", "CONTROLLER_CHOICES", "REACH_METHODS",
           "AG1_OPERATORS", "INPUT_SEARCHES", "INPUT_ORDERS", "QUEUES", "SPLIT_DIMS", "SPLIT_SYMBOLS", "UNTILS",
           "MAX_MARGIN", "MAX_RK4_STEPS",
           "MAX_SIGN_CHECK_SAMPLES", "MAX_SIGN_CHECK_VALUES", "MAX_REFINEMENT_DEPTH", "MAX_SPLIT", "MAX_BISECT",
           "MAX_SYMBOLS_PER_STEP"]

#: ``reach.method``: how a box over-approximation ``RS̄`` of a reachable set is computed
#: (``auto``, the default, picks the first of these the model supports: :mod:`agrefine.reach`).
REACH_METHODS = ("linear", "monotone", "mixed_monotone", "growth_bound")
#: ``reach.operator``: the form of ``RS^AG1`` computed with it.
AG1_OPERATORS = ("exact", "tube")
#: ``refinement.input_search``: how an input is found for each symbol.
INPUT_SEARCHES = ("exhaustive", "ordered", "guided", "aimed", "per_dimension")
#: ``refinement.input_order`` (and a subsystem's ``input_order``): the order inputs are tried in.
INPUT_ORDERS = ("grid", "reverse", "least-effort")
#: ``refinement.queue``: which cell ``FirstInQueue`` refines.
QUEUES = ("coarsest-oldest", "fifo")
#: ``controller.choice``: which valid input the runtime controller applies.
CONTROLLER_CHOICES = ("first", "min_cost")
#: ``refinement.split_dims``: which dimensions of an invalid symbol ``Split`` cuts.
SPLIT_DIMS = ("all", "overshoot")
#: ``refinement.split_symbols``: which invalid symbols of a cell ``Split`` cuts.
SPLIT_SYMBOLS = ("all", "adjacent")
#: ``refinement.until``: when the refinement stops.
UNTILS = ("solved", "max_depth")

#: Upper bounds (a file beyond one is refused): each bounds the time or memory of one stage.
MAX_MARGIN = 1e300                  # ``reach.margin`` (finite: an infinite margin contains nothing)
MAX_RK4_STEPS = 10_000              # ``reach.rk4_steps`` (the checks and ``certify`` integrate 4x as many)
MAX_SIGN_CHECK_SAMPLES = 100_000    # ``reach.sign_check_samples``
MAX_SIGN_CHECK_VALUES = 4_000_000   # ``sign_check_samples · (n + p + q)``: floats of one sample array
MAX_REFINEMENT_DEPTH = 16           # ``refinement.max_depth``
MAX_SPLIT = 16                      # ``refinement.split``
MAX_BISECT = 16                     # ``controller.bisect``
MAX_SYMBOLS_PER_STEP = 2 ** 16      # ``split^(d · max_depth)``: symbols of a plan step of a d-state subsystem


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _names(cls):
    return [f.name for f in fields(cls)]


@dataclass(frozen=True)
class ReachSettings:
    """``reach:`` — how reach sets are over-approximated.

    method:   ``auto`` or one of :data:`REACH_METHODS`; ``linear``: the exact hull of a box's image for
              a model affine in the state (:class:`agrefine.reach.linear.LinearReach`); ``monotone``: corner
              trajectories of a system monotone for orthant orders (:class:`agrefine.reach.MonotoneReach`);
              ``mixed_monotone``: the embedding system of the model's Jacobian bounds
              (:class:`agrefine.reach.mixed_monotone.MixedMonotoneReach`); ``growth_bound``: a centre
              trajectory plus a radius (:class:`agrefine.reach.growth_bound.GrowthBoundReach`);
              ``auto``: the tightest the model supports (:func:`agrefine.reach.reach_method`).
    operator: one of :data:`AG1_OPERATORS`; ``exact``: ``RS^AG1`` by its definition,
              the whole system integrated; ``tube``: only the subsystem's states,
              against a reach tube of the others (:mod:`agrefine.obligations`).
    signs:    orthant signs ``ε, δ, γ``: ``model`` (declared by the model), ``auto``
              (found) or a mapping ``{states, inputs, disturbances}`` of ±1 lists;
              always checked on samples (:mod:`agrefine.reach.checks`).
    rk4_steps: RK4 steps per sampling period (continuous time); checked against ``margin``.
    margin:   absolute widening of every reach box (state units) covering the RK4 error.
    sign_check_samples: points where the Jacobian signs are checked; ``auto``: 2000 for
              small models, fewer as ``n + p + q`` grows.
    """

    method: str = "auto"
    operator: str = "exact"
    signs: object = "model"
    rk4_steps: int = 10
    margin: float = 1e-5
    sign_check_samples: object = "auto"

    def __post_init__(self):
        if self.operator not in AG1_OPERATORS:
            raise ProblemError(f"reach.operator: must be 'exact' or 'tube', not {shown(self.operator)}")
        if self.method != "auto" and self.method not in REACH_METHODS:
            raise ProblemError(f"reach.method: must be auto or one of {', '.join(REACH_METHODS)}, "
                               f"not {shown(self.method)}")
        if not _is_int(self.rk4_steps) or self.rk4_steps < 1:
            raise ProblemError("reach.rk4_steps: must be a positive integer")
        if self.rk4_steps > MAX_RK4_STEPS:
            raise ProblemError(f"reach.rk4_steps: at most {MAX_RK4_STEPS}, got {self.rk4_steps}")
        samples = self.sign_check_samples
        if not (isinstance(samples, str) and samples == "auto") and (not _is_int(samples) or samples < 1):
            raise ProblemError("reach.sign_check_samples: must be 'auto' or a positive integer")
        if _is_int(samples) and samples > MAX_SIGN_CHECK_SAMPLES:
            raise ProblemError(f"reach.sign_check_samples: at most {MAX_SIGN_CHECK_SAMPLES}, got {samples}")
        if (not isinstance(self.margin, (int, float)) or isinstance(self.margin, bool) or not self.margin >= 0
                or self.margin > MAX_MARGIN or not math.isfinite(self.margin)):
            raise ProblemError("reach.margin: must be a non-negative number")
        if isinstance(self.signs, dict):
            check_keys(self.signs, {"states", "inputs", "disturbances"}, "reach.signs")
        elif not isinstance(self.signs, str) or self.signs not in ("model", "auto"):
            raise ProblemError("reach.signs: expected 'model', 'auto' or a mapping of sign lists")

    @classmethod
    def from_mapping(cls, raw, n: int, p: int, q: int) -> "ReachSettings":
        """The settings of a file's ``reach`` mapping (``None``: the defaults) for ``n`` states,
        ``p`` inputs and ``q`` disturbances (the lengths of declared sign lists)."""
        if raw is None:
            return cls()
        check_keys(raw, _names(cls), "reach")
        settings = cls(**raw)
        if _is_int(settings.sign_check_samples) and settings.sign_check_samples * (n + p + q) > MAX_SIGN_CHECK_VALUES:
            raise ProblemError(f"reach.sign_check_samples: {settings.sign_check_samples} samples of {n + p + q} "
                               f"values exceed {MAX_SIGN_CHECK_VALUES} values")
        if isinstance(settings.signs, dict):
            for key, size in (("states", n), ("inputs", p), ("disturbances", q)):
                if key in settings.signs:
                    v = vector(settings.signs[key], size, f"reach.signs.{key}")
                    if not np.all(np.isin(v, (-1, 1))):
                        raise ProblemError(f"reach.signs.{key}: entries must be +1 or -1")
        return settings


@dataclass(frozen=True)
class RefinementSettings:
    """``refinement:`` — Algorithm 1's choices.

    max_depth:    refinements per plan cell (integer ≥ 0).
    split:        parts per dimension an invalid symbol splits into (integer ≥ 2).
    queue:        one of :data:`QUEUES`; ``coarsest-oldest``: the fewest refinements,
                  ties to the oldest last refinement (the paper's Sec. 6); ``fifo``.
    input_order:  one of :data:`INPUT_ORDERS`: the default order of every subsystem's
                  input values (``least-effort``: smallest ``Σ|u|`` first).
    input_search: one of :data:`INPUT_SEARCHES` (:mod:`agrefine.search`).
    split_dims:   one of :data:`SPLIT_DIMS`; ``all``: every dimension of the symbol (the
                  paper); ``overshoot``: only the controlled dimensions where the symbol's
                  evaluated reach boxes leave the target's bounding box
                  (:func:`agrefine.policies.overshoot_dims`).
    split_symbols: one of :data:`SPLIT_SYMBOLS`; ``all``: every invalid symbol of the cell (the
                  paper); ``adjacent``: only those that touch a valid symbol of the cell, all while it has
                  none (:func:`agrefine.policies.adjacent_symbols`): the partition is refined along the
                  valid set's boundary, and symbols far from it stay coarse; ``max_depth`` then bounds how
                  often a symbol is split (not how often its cell is refined).
    refine_inputs: before splitting a cell, insert input midpoints where a symbol has an
                  input gap (inputs overshooting on opposite sides of the target).
    until:        one of :data:`UNTILS`; ``solved``: stop once every step has a valid symbol (Algorithm 1);
                  ``max_depth``: then go on refining the queued cells (in ``FirstInQueue`` order) until
                  each has ``max_depth`` refinements or no invalid symbol: the valid sets only grow.
    """

    max_depth: int = 4
    split: int = 2
    queue: str = "coarsest-oldest"
    input_order: str = "grid"
    input_search: str = "guided"
    split_dims: str = "all"
    split_symbols: str = "all"
    refine_inputs: bool = False
    until: str = "solved"

    def __post_init__(self):
        for key, least, most in (("max_depth", 0, MAX_REFINEMENT_DEPTH), ("split", 2, MAX_SPLIT)):
            v = getattr(self, key)
            if not _is_int(v) or v < least:
                raise ProblemError(f"refinement.{key}: must be an integer ≥ {least}")
            if v > most:
                raise ProblemError(f"refinement.{key}: at most {most}, got {v}")
        for key in ("queue", "input_search", "input_order"):
            if not isinstance(getattr(self, key), str):
                raise ProblemError(f"refinement.{key}: expected a name, got {shown(getattr(self, key))}")
        if self.queue not in QUEUES:
            raise ProblemError(f"refinement.queue: must be 'coarsest-oldest' or 'fifo', not {shown(self.queue)}")
        if self.input_search not in INPUT_SEARCHES:
            raise ProblemError(f"refinement.input_search: must be one of {', '.join(INPUT_SEARCHES)}, "
                               f"not {shown(self.input_search)}")
        if self.input_order not in INPUT_ORDERS:
            raise ProblemError(f"refinement.input_order: must be one of {', '.join(INPUT_ORDERS)}")
        if self.split_dims not in SPLIT_DIMS:
            raise ProblemError(f"refinement.split_dims: must be one of {', '.join(SPLIT_DIMS)}, "
                               f"not {self.split_dims!r}")
        if self.split_symbols not in SPLIT_SYMBOLS:
            raise ProblemError(f"refinement.split_symbols: must be one of {', '.join(SPLIT_SYMBOLS)}, "
                               f"not {shown(self.split_symbols)}")
        if not isinstance(self.refine_inputs, bool):
            raise ProblemError("refinement.refine_inputs: must be true or false")
        if self.until not in UNTILS:
            raise ProblemError(f"refinement.until: must be one of {', '.join(UNTILS)}, not {shown(self.until)}")

    @classmethod
    def from_mapping(cls, raw) -> "RefinementSettings":
        """The settings of a file's ``refinement`` mapping (``None``: the defaults)."""
        if raw is None:
            return cls()
        check_keys(raw, _names(cls), "refinement")
        return cls(**raw)


@dataclass(frozen=True)
class ControllerSettings:
    """``controller:`` — what the runtime controller applies.

    choice: one of :data:`CONTROLLER_CHOICES`; ``first``: the input ValidSets found (the
            paper's deterministic ``C_i(s, k)``); ``min_cost``: every valid input of a symbol is
            kept (a non-deterministic controller) and the runtime applies the cheapest.
    cost:   the cost of an input ``u``: ``ventilation`` (``Σ_j |u_j|``, the default) or a
            mapping input name -> weight ``w_j ≥ 0`` (``Σ_j w_j |u_j|``, unnamed inputs weigh 1).
    bisect: ``min_cost`` only: bisection steps per input dimension from a symbol's cheapest valid
            grid input toward the next cheaper grid value, each point kept only if proven valid
            (integer 0 … 16; 0: grid inputs only; :func:`agrefine.search.off_grid.cheaper_inputs`).
    """

    choice: str = "first"
    cost: object = "ventilation"
    bisect: int = 4

    def __post_init__(self):
        if self.choice not in CONTROLLER_CHOICES:
            raise ProblemError(f"controller.choice: must be one of {', '.join(CONTROLLER_CHOICES)}, "
                               f"not {self.choice!r}")
        if isinstance(self.cost, dict):
            for name, w in self.cost.items():
                if not isinstance(w, (int, float)) or isinstance(w, bool) or not w >= 0:
                    raise ProblemError(f"controller.cost.{name}: must be a number ≥ 0")
        elif self.cost != "ventilation":
            raise ProblemError("controller.cost: expected 'ventilation' or a mapping input -> weight")
        if not _is_int(self.bisect) or not 0 <= self.bisect <= MAX_BISECT:
            raise ProblemError(f"controller.bisect: must be an integer 0 … {MAX_BISECT}")

    def weights(self, inputs) -> np.ndarray:
        """``(p,)`` weights ``w_j`` of the inputs named ``inputs`` (the system's, in order)."""
        if not isinstance(self.cost, dict):
            return np.ones(len(inputs))
        unknown = set(self.cost) - set(inputs)
        if unknown:
            raise ProblemError(f"controller.cost: unknown inputs {sorted(unknown)}")
        return np.array([float(self.cost.get(name, 1.0)) for name in inputs])

    @classmethod
    def from_mapping(cls, raw) -> "ControllerSettings":
        """The settings of a file's ``controller`` mapping (``None``: the defaults)."""
        if raw is None:
            return cls()
        check_keys(raw, _names(cls), "controller")
        return cls(**raw)
