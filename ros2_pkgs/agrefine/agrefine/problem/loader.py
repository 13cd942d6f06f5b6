"""Problem files: load and validate a YAML problem into a :class:`Problem`.

A problem is the system (a ``module:callable`` factory returning a
:class:`~agrefine.systems.System`), the bounds ``X, U, W``, the coarse grid
``P``, the sampling period ``τ``, the plan (:class:`~agrefine.plan.Plan`: ``σ^0 … σ^r``, or a prefix and a
cycle repeated forever), the decomposition
and the reach/refinement settings (:mod:`agrefine.problem.settings`). Every error names
the file, the offending key and the reason. The file is read with a bounded safe
YAML loader (:func:`agrefine.io.bounded.read_yaml_bounded`: size, nesting, alias and node
budgets) and every size it sets has an upper bound (:mod:`agrefine.problem.validation`,
:mod:`agrefine.problem.settings`), so a hostile file is refused in bounded time and memory.
Problem files name code (``system.model``), imported only from trusted modules. The model is probed here (finite
values of the right shape on X × U × W); its sign structure and integration are checked by
:mod:`agrefine.reach.checks` before the first reach set (:func:`agrefine.obligations.make_reach`).
See ``config/building8.yaml`` for a complete, commented example.
"""
from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import BudgetError, ProblemError, one_line, shown
from ..io.bounded import read_yaml_bounded
from ..io.yaml_files import read_yaml
from ..plan import Plan
from ..systems import System
from ..trust.modules import load_factory
from .decomposition import Subsystem, check_decomposition
from .input_grid import ProductGrid
from .settings import INPUT_ORDERS, MAX_SYMBOLS_PER_STEP, ControllerSettings, ReachSettings, RefinementSettings
from .validation import (
    MAX_CELLS_PER_DIMENSION,
    MAX_NAME_LENGTH,
    MAX_PLAN_CELLS,
    check_keys,
    identifier,
    input_grid,
    name_indices,
    number,
    plan_cell,
    vector,
)

__all__ = ["Problem", "load_problem", "problem_from_dict", "read_yaml", "FORMAT"]

FORMAT = "agrefine/problem-1"

_TOP = {"format", "name", "description", "system", "sampling_period", "state_space", "inputs", "disturbances",
        "plan", "spec", "subsystems", "reach", "refinement", "controller"}
_REQUIRED = ["system", "sampling_period", "state_space", "inputs", "disturbances", "plan", "subsystems"]


@dataclass
class Problem:
    """A validated problem. Arrays are 0-based over the full state/input vectors."""

    name: str
    system: System
    tau: float
    x_lo: np.ndarray
    x_hi: np.ndarray
    grid: list  # per state: sorted cell boundaries, (cells+1,)
    u_lo: np.ndarray
    u_hi: np.ndarray
    w_lo: np.ndarray
    w_hi: np.ndarray
    plan: Optional[Plan]  # σ^0 … σ^r, or a prefix and a cycle; None: a specification's, not yet derived
    subsystems: list  # [Subsystem]
    reach: ReachSettings
    refinement: RefinementSettings
    hash: str
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    source: str = ""
    raw: dict = field(default_factory=dict)
    #: ``(reach settings, signs)`` of the last :func:`~agrefine.reach.checks.check_model` (``None``: not run).
    checked_model: Optional[tuple] = field(default=None, repr=False)
    #: ``(reach settings, method name)`` of the last :func:`~agrefine.reach.reach_method`.
    checked_method: Optional[tuple] = field(default=None, repr=False)
    #: ``spec:`` (:class:`~agrefine.problem.specification.Spec`): the plan is derived from it
    #: (:mod:`agrefine.spec.search`).
    spec: Optional[object] = None
    #: What the subsystems refined in this process share, by use (``"tube"``: the reach tubes of the plan cells,
    #: :class:`agrefine.obligations.SharedTubes`; ``"controller_names"``: the name lists of the controller
    #: documents, :func:`agrefine.wire.controller_document`); the same dict in :meth:`with_plan`'s copies.
    shared: dict = field(default_factory=dict, repr=False, compare=False)

    def with_plan(self, plan: Plan) -> "Problem":
        """This problem along ``plan`` (a specification's candidate): the same hash, model checks and
        settings; the plan must satisfy the specification (:class:`ProblemError` otherwise)."""
        if self.spec is not None:
            why = self.spec.violation(plan, self.grid)
            if why is not None:
                raise ProblemError(f"the plan does not satisfy the specification: {why}")
        return dataclasses.replace(self, plan=plan)

    @property
    def r(self) -> int:
        """Index of the last position of the plan (``r`` of a finite plan)."""
        return len(self.require_plan()) - 1

    def require_plan(self) -> Plan:
        """The plan; :class:`ProblemError` for a specification whose plan is not derived yet."""
        if self.plan is None:
            raise ProblemError("the problem gives a specification (spec:), not a plan: 'agrefine solve --json FILE' "
                               "derives one (its \"plan\"), which a problem file can give as plan:")
        return self.plan

    def subsystem(self, name: str) -> Subsystem:
        for s in self.subsystems:
            if s.name == name:
                return s
        raise ProblemError(f"no subsystem named {name!r} (known: {', '.join(s.name for s in self.subsystems)})")

    def state_names(self, idx) -> list:
        return [self.system.states[i] for i in idx]

    def input_names(self, idx) -> list:
        return [self.system.inputs[i] for i in idx]


def load_problem(path, trusted=None, budget=None) -> Problem:
    """Read and validate a problem file; raises :class:`ProblemError` naming the key.

    trusted: the modules ``system.model`` may come from (default
    :func:`agrefine.trust.modules.trusted_modules`); budget: an :class:`agrefine.budget.Budget` whose
    ``file`` bounds the file (default: ``$AGREFINE_BUDGET``'s, else 1 MiB and 100 000 nodes).
    """
    path = Path(path)
    from ..budget import budget_from, file_limits  # the budget module imports the problem's settings

    data = read_yaml_bounded(path, what="problem file", **file_limits(budget or budget_from()))
    try:
        return problem_from_dict(data, source=str(path), trusted=trusted)
    except ProblemError as exc:
        raise ProblemError(f"{path}: {exc}") from None


def _source_digest(factory) -> str:
    """SHA-256 of the source file defining the model factory ('' if it has none)."""
    try:
        return hashlib.sha256(Path(inspect.getsourcefile(factory)).read_bytes()).hexdigest()
    except (TypeError, OSError):
        return ""


def _system(sysd, trusted):
    """``system:`` -> ``(System, factory)``."""
    check_keys(sysd, {"model", "params"}, "system")
    if "model" not in sysd:
        raise ProblemError("system: missing key 'model'")
    factory = load_factory(sysd["model"], "system.model", trusted)
    params = sysd.get("params") or {}
    if not isinstance(params, dict) or not all(isinstance(k, str) for k in params):
        raise ProblemError("system.params: expected a mapping of parameter names")
    try:
        system = factory(**params)
    except (TypeError, ValueError, KeyError) as exc:
        raise ProblemError(f"system.params: {sysd['model']} rejected the parameters: {one_line(exc)}") from None
    except (MemoryError, BudgetError):  # the budget's, reported as such (agrefine.budget.running)
        raise
    except Exception as exc:  # a model factory may raise anything: a user error, not a crash
        raise ProblemError(f"system.params: {sysd['model']} raised {type(exc).__name__}: "
                           f"{one_line(exc)}") from None
    if not isinstance(system, System):
        raise ProblemError(f"system.model: {sysd['model']} returned {type(system).__name__}, not agrefine.System")
    return system, factory


def _probe_model(system, ref, x_lo, x_hi, u_lo, u_hi, w_lo, w_hi, samples: int = 64):
    """Evaluate the model on random points of X × U × W: right shape, finite values.

    ref: the ``module:callable`` the model came from (for the message).
    """
    rng = np.random.default_rng(0)
    x = x_lo + (x_hi - x_lo) * rng.random((samples, x_lo.size))
    u = u_lo + (u_hi - u_lo) * rng.random((samples, u_lo.size))
    w = w_lo + (w_hi - w_lo) * rng.random((samples, w_lo.size))
    try:
        with np.errstate(all="ignore"):  # NaN/inf are reported below
            out = np.asarray(system.rhs(x, u, w), dtype=float)
    except (MemoryError, BudgetError):
        raise
    except Exception as exc:  # a user model may raise anything; report it as a problem error
        raise ProblemError(f"system.model: {ref} failed on a batch of {samples} states: {exc!r}") from None
    if out.shape != x.shape:
        raise ProblemError(f"system.model: {ref} returned shape {out.shape} for a batch of states of shape {x.shape}")
    bad = ~np.all(np.isfinite(out), axis=1)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ProblemError(f"system.model: {ref} returned NaN/inf at x={x[i].round(4).tolist()}, "
                           f"u={u[i].round(4).tolist()}, w={w[i].round(4).tolist()}")


def _sampling_period(value) -> float:
    return number(value, "sampling_period", positive=True)


def _state_space(ss, system):
    """``state_space:`` (``lower/upper/cells`` or ``boundaries``) -> ``(x_lo, x_hi, grid)``."""
    n = system.n
    check_keys(ss, {"lower", "upper", "cells", "boundaries"}, "state_space")
    if "boundaries" in ss:
        if not isinstance(ss["boundaries"], list) or len(ss["boundaries"]) != n:
            raise ProblemError(f"state_space.boundaries: expected {n} lists of cell boundaries")
        grid = []
        for j, b in enumerate(ss["boundaries"]):
            if isinstance(b, list) and len(b) > MAX_CELLS_PER_DIMENSION + 1:
                raise ProblemError(f"state_space.boundaries[{j}]: more than {MAX_CELLS_PER_DIMENSION} cells")
            arr = vector(b, len(b) if isinstance(b, list) else -1, f"state_space.boundaries[{j}]")
            if arr.size < 2 or np.any(np.diff(arr) <= 0):
                raise ProblemError(f"state_space.boundaries[{j}]: needs at least 2 increasing values")
            grid.append(arr)
        return np.array([g[0] for g in grid]), np.array([g[-1] for g in grid]), grid
    for key in ("lower", "upper", "cells"):
        if key not in ss:
            raise ProblemError(f"state_space: missing key {key!r}")
    x_lo = vector(ss["lower"], n, "state_space.lower")
    x_hi = vector(ss["upper"], n, "state_space.upper")
    cells = vector(ss["cells"], n, "state_space.cells")
    if np.any(cells < 1) or np.any(cells != np.round(cells)):
        raise ProblemError("state_space.cells: must be positive integers")
    if np.any(cells > MAX_CELLS_PER_DIMENSION):
        raise ProblemError(f"state_space.cells: at most {MAX_CELLS_PER_DIMENSION} per dimension")
    if np.any(x_hi <= x_lo):
        raise ProblemError(f"state_space: upper must exceed lower in every dimension "
                           f"(first offender: {system.states[int(np.argmax(x_hi <= x_lo))]})")
    return x_lo, x_hi, [np.linspace(x_lo[j], x_hi[j], int(cells[j]) + 1) for j in range(n)]


def _bounds(d, key, size, names, strict=False):
    """``inputs:`` or ``disturbances:`` -> ``(lo, hi)``; ``strict``: every interval of positive width."""
    check_keys(d, {"lower", "upper"}, key)
    for b in ("lower", "upper"):
        if b not in d:
            raise ProblemError(f"{key}: missing key {b!r}")
    lo, hi = vector(d["lower"], size, f"{key}.lower"), vector(d["upper"], size, f"{key}.upper")
    if np.any(hi < lo):
        raise ProblemError(f"{key}: upper < lower for {names[int(np.argmax(hi < lo))]}")
    if strict and np.any(hi <= lo):
        raise ProblemError(f"{key}: upper must exceed lower (zero width for {names[int(np.argmax(hi <= lo))]})")
    return lo, hi


def _order_inputs(values, order, where):
    if not isinstance(order, str):
        raise ProblemError(f"{where}: input_order must be one of {', '.join(INPUT_ORDERS)}, not {shown(order)}")
    if order == "grid":
        return values
    if order == "reverse":
        if isinstance(values, ProductGrid):  # the reversed product is the product of the reversed axes
            return ProductGrid([ax[::-1] for ax in values.axes])
        return values[::-1].copy()
    if order == "least-effort":
        values = np.asarray(values)
        return values[np.argsort(np.abs(values).sum(axis=1), kind="stable")]
    raise ProblemError(f"{where}: input_order must be one of {', '.join(INPUT_ORDERS)}, not {order!r}")


def _subsystems(subs_raw, system, u_lo, u_hi, refinement):
    """``subsystems:`` -> ``[Subsystem]`` (a checked decomposition)."""
    if not isinstance(subs_raw, list) or not subs_raw:
        raise ProblemError("subsystems: expected a non-empty list")
    subsystems = []
    state_pos = {s: i for i, s in enumerate(system.states)}
    input_pos = {s: i for i, s in enumerate(system.inputs)}
    for i, sd in enumerate(subs_raw):
        where = f"subsystems[{i}]"
        check_keys(sd, {"name", "controlled", "observed", "inputs", "input_values", "input_order"}, where)
        for key in ("name", "controlled", "inputs", "input_values"):
            if key not in sd:
                raise ProblemError(f"{where}: missing key {key!r}")
        name = identifier(sd["name"], f"{where}.name")
        where = f"subsystems.{name}"
        ctrl = name_indices(sd["controlled"], system.states, f"{where}.controlled", "state", state_pos)
        obs = name_indices(sd.get("observed"), system.states, f"{where}.observed", "state", state_pos)
        J = name_indices(sd["inputs"], system.inputs, f"{where}.inputs", "input", input_pos)
        if J.size == 0:
            raise ProblemError(f"{where}.inputs: a subsystem needs at least one input")
        values = input_grid(sd["input_values"], u_lo[J], u_hi[J], f"{where}.input_values")
        values = _order_inputs(values, sd.get("input_order", refinement.input_order), f"{where}.input_order")
        subsystems.append(Subsystem(name, ctrl, obs, J, values, system.n, system.p))
        d = ctrl.size + obs.size
        # split_dims overshoot and split_symbols adjacent cut less: their bound is checked when splitting.
        if (refinement.split_dims == "all" and refinement.split_symbols == "all"
                and refinement.split ** (d * refinement.max_depth) > MAX_SYMBOLS_PER_STEP):
            raise ProblemError(f"refinement: split {refinement.split} and max_depth {refinement.max_depth} allow "
                               f"{refinement.split}^{d * refinement.max_depth} symbols per plan step of {name} "
                               f"({d} states), more than {MAX_SYMBOLS_PER_STEP}")
    check_decomposition(subsystems, system.states, system.inputs)
    return subsystems


def _plan(raw, grid, states) -> Plan:
    """``plan:``, a list of cells (finite: ``σ^0 … σ^r``) or ``{prefix: [cells], cycle: [cells]}`` (a lasso,
    the cycle repeated forever; invariance is ``{cycle: [cell]}``) -> :class:`~agrefine.plan.Plan`."""
    if isinstance(raw, dict):
        check_keys(raw, {"prefix", "cycle"}, "plan")
        prefix, cycle = raw.get("prefix", []), raw.get("cycle")
        if prefix is None:
            prefix = []
        if not isinstance(prefix, list):
            raise ProblemError("plan.prefix: expected a list of cells")
        if not isinstance(cycle, list) or not cycle:
            raise ProblemError("plan.cycle: expected a list of at least one cell (repeated forever)")
        if len(prefix) + len(cycle) > MAX_PLAN_CELLS:
            raise ProblemError(f"plan: {len(prefix)} + {len(cycle)} cells, more than {MAX_PLAN_CELLS}")
        cells = [plan_cell(c, grid, states, f"plan.prefix[{k}]") for k, c in enumerate(prefix)]
        cells += [plan_cell(c, grid, states, f"plan.cycle[{k}]") for k, c in enumerate(cycle)]
        return Plan(cells, cycle_start=len(prefix))
    if not isinstance(raw, list) or not 2 <= len(raw) <= MAX_PLAN_CELLS:
        raise ProblemError(f"plan: expected a list of 2 to {MAX_PLAN_CELLS} cells (σ^0 … σ^r), or "
                           "{prefix: [cells], cycle: [cells]}")
    return Plan([plan_cell(c, grid, states, f"plan[{k}]") for k, c in enumerate(raw)])


def _finite_inputs(system, subsystems, refinement, controller):
    """Inputs that take only a few values (``System.finite_inputs``): every grid value one of them, and no
    policy that adds inputs between grid values (``refine_inputs``, ``min_cost``'s bisection)."""
    finite = system.finite_inputs or {}
    for sub in subsystems:
        for col, j in enumerate(sub.inputs):
            name = system.inputs[j]
            if name not in finite:
                continue
            allowed = ", ".join(f"{v:g}" for v in finite[name])
            values = np.unique(np.asarray(sub.input_values)[:, col])
            odd = [v for v in values if not np.isclose(finite[name], v, rtol=0, atol=1e-12).any()]
            if odd:
                raise ProblemError(f"subsystems.{sub.name}.input_values: {name} takes only the values {allowed} "
                                   f"(System.finite_inputs), not {odd[0]:g}")
            if refinement.refine_inputs:
                raise ProblemError(f"refinement.refine_inputs: {name} takes only the values {allowed} "
                                   "(System.finite_inputs): no input between them may be added")
            if controller.choice == "min_cost" and controller.bisect:
                raise ProblemError(f"controller.bisect: {name} takes only the values {allowed} "
                                   "(System.finite_inputs): no off-grid input may be added (bisect: 0)")


def _name(data, source) -> str:
    name = data.get("name", Path(source).stem if source else "problem")
    if not isinstance(name, str) or not name.isprintable() or not 0 < len(name) <= MAX_NAME_LENGTH:
        raise ProblemError(f"name: expected a printable string of 1 to {MAX_NAME_LENGTH} characters, "
                           f"got {shown(name)}")
    return name


def _digest(data, factory) -> str:
    """SHA-256 of the parsed problem without ``description``, with the model's source digest."""
    content = {k: data[k] for k in sorted(data) if k != "description"}
    content["model_source_sha256"] = _source_digest(factory)  # a changed model invalidates old controllers
    try:
        canonical = json.dumps(content, sort_keys=True, default=str)
    except (TypeError, ValueError) as exc:  # e.g. a mapping whose keys mix numbers and strings
        raise ProblemError(f"system.params: cannot be hashed ({exc})") from None
    return hashlib.sha256(canonical.encode()).hexdigest()


def problem_from_dict(data, source: str = "", trusted=None) -> Problem:
    """Validate a parsed problem mapping; see :func:`load_problem`."""
    if data is None:
        raise ProblemError("the problem file is empty")
    check_keys(data, _TOP, "problem")
    for key in _REQUIRED:
        if key == "plan" and "spec" in data:
            continue
        if key not in data:
            why = " (the cells to visit; or 'spec', a specification the plan is derived from)" if key == "plan" else ""
            raise ProblemError(f"missing required key {key!r}{why}")
    if "plan" in data and "spec" in data:
        raise ProblemError("give exactly one of 'plan' (the cells to visit) and 'spec' (a specification the plan "
                           "is derived from)")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise ProblemError(f"format: {shown(fmt)} is not supported (expected {FORMAT!r})")

    name = _name(data, source)
    system, factory = _system(data["system"], trusted)
    tau = _sampling_period(data["sampling_period"])
    x_lo, x_hi, grid = _state_space(data["state_space"], system)
    u_lo, u_hi = _bounds(data["inputs"], "inputs", system.p, system.inputs, strict=True)
    w_lo, w_hi = _bounds(data["disturbances"], "disturbances", system.q, system.disturbances)
    _probe_model(system, data["system"]["model"], x_lo, x_hi, u_lo, u_hi, w_lo, w_hi)

    plan = spec = None
    if "plan" in data:
        plan = _plan(data["plan"], grid, system.states)
    else:
        from .specification import spec_from_mapping
        spec = spec_from_mapping(data["spec"], system.states, x_lo, x_hi, grid)
    reach = ReachSettings.from_mapping(data.get("reach"), system.n, system.p, system.q)
    refinement = RefinementSettings.from_mapping(data.get("refinement"))
    subsystems = _subsystems(data["subsystems"], system, u_lo, u_hi, refinement)
    controller = ControllerSettings.from_mapping(data.get("controller"))
    controller.weights(system.inputs)  # unknown input names are an error of the file
    _finite_inputs(system, subsystems, refinement, controller)
    digest = _digest(data, factory)
    return Problem(
        name=name,
        system=system, tau=tau, x_lo=x_lo, x_hi=x_hi, grid=grid, u_lo=u_lo, u_hi=u_hi, w_lo=w_lo, w_hi=w_hi,
        plan=plan, subsystems=subsystems, reach=reach, refinement=refinement, hash=digest, controller=controller,
        source=source, raw=data, spec=spec,
    )
