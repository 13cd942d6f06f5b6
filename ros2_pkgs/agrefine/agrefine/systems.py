"""Control systems ``dx/dt = f(x, u, w)`` and ``x+ = F(x, u, w)``, vectorised over a batch.

A user model is a :class:`System`: a right-hand side that maps arrays
``x (N, n)``, ``u (N, p)``, ``w (N, q)`` to ``(N, n)``, plus names for the
components and (optionally) the sign structure of its Jacobian for the
monotone reach operator. The problem file references a factory returning a
System as ``module:callable``.

Units are the model's own; time is in seconds for continuous-time systems.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Optional, Sequence

import numpy as np

from .errors import ProblemError

__all__ = ["System", "Restriction", "FlowResult", "STATE_KINDS", "rk4", "flow", "simulate_piecewise", "in_blocks"]

#: What a state is, for typed copies of it (the ROS adaptor maps each to a message type):
#: ``"scalar"`` any quantity in its ``unit``; ``"temperature"`` a temperature in °C.
STATE_KINDS = ("scalar", "temperature")


@dataclass
class System:
    """A batched control system.

    rhs:       callable ``(x (N,n), u (N,p), w (N,q)) -> (N,n)``: ``f`` for
               continuous time (state per second), ``F`` for discrete time; row ``r`` of the
               result from row ``r`` of the arguments alone (the checks batch samples).
    kind:      ``"continuous"`` or ``"discrete"``.
    states, inputs, disturbances: component names (their lengths give n, p, q).
    signs:     optional declared orthant signs ``{"states": [...], "inputs": [...],
               "disturbances": [...]}`` (+1/-1 each) for the monotone operator.
    domain:    optional ``(lo, hi)`` arrays ``(n,)``: the states where the model
               and its sign structure are valid (``±inf`` allowed). Reach sets whose
               corner trajectories leave it are reported unbounded (never unsound).
    jacobian_bounds: optional bounds of ``∂f/∂x``, ``∂f/∂u``, ``∂f/∂w`` for the
               ``mixed_monotone`` and ``growth_bound`` reach methods: six constant arrays
               ``(Jx_lo, Jx_hi (n,n), Ju_lo, Ju_hi (n,p), Jw_lo, Jw_hi (n,q))`` valid on the whole
               domain, or a callable ``(x_lo (N,n), x_hi, u_lo (N,p), u_hi, w_lo (N,q), w_hi) ->``
               those six arrays ``(N, n, ·)`` valid over each box (:mod:`agrefine.reach.enclosure`).
    plot:      optional plant-specific closed-loop plot ``(problem, times (T,), trajectories
               (runs, T, n), path, title) -> path`` used instead of
               :func:`agrefine.io.plots.plot_trajectories`' states-against-time panels.
    bind:      optional ``(u (N,p), w (N,q)) -> g``, ``g(x (N,n)) -> (N,n)`` bitwise ``rhs(x, u, w)``: the
               terms ``u`` and ``w`` fix computed once, for integrations that hold them (:func:`flow`).
    flow:      optional compiled :func:`flow` of a continuous system, ``(x (N,n), u (N,p), w (N,q), tau, steps)
               -> FlowResult``: :func:`rk4` of ``rhs`` over ``tau`` s in ``steps`` steps, with the stage
               states' min and max (:class:`FlowResult`).
    restrict:  optional ``dims -> Restriction``: ``f`` of the states ``dims`` alone (:class:`Restriction`).
               Lets the tube operator integrate a subsystem alone; the default (:meth:`restricted`)
               evaluates the full ``rhs``.
    units:     optional unit of each state (``n`` strings, e.g. ``"°C"``, ``"m"``, ``"rad"``;
               ``""`` unknown, the default); ``input_units`` (``p``) and ``disturbance_units`` (``q``) likewise.
    state_kinds: optional kind of each state, one of :data:`STATE_KINDS` (default ``"scalar"``);
               a ``"temperature"`` state must be in ``"°C"``.
    affine:    optional ``u (p,) -> (A (n,n), b (n,), E (n,q))``: the model is affine in the state and the
               disturbance for a fixed input, ``f(x, u, w) = A x + b + E w``, on all of ``R^n`` (the
               ``linear`` reach method's exact hull; checked against ``rhs`` on samples).
    finite_inputs: optional ``{input name: values}``: inputs that take only these values (modes, gears,
               switch positions). ``rhs`` must be defined on the whole interval ``U`` of such an input
               (e.g. the convex combination of the modes, which contains every switching among them), so
               that reach sets over ``U`` stay sound; the problem's input grids may hold only these values
               and no refinement policy adds others (the loader refuses them).
    """

    rhs: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    states: Sequence[str]
    inputs: Sequence[str]
    disturbances: Sequence[str]
    kind: str = "continuous"
    signs: Optional[dict] = None
    domain: Optional[tuple] = None
    description: str = ""
    params: dict = field(default_factory=dict)
    bind: Optional[Callable] = None
    flow: Optional[Callable] = None
    restrict: Optional[Callable] = None
    jacobian_bounds: Optional[object] = None
    plot: Optional[Callable] = None
    units: Optional[Sequence[str]] = None
    input_units: Optional[Sequence[str]] = None
    disturbance_units: Optional[Sequence[str]] = None
    state_kinds: Optional[Sequence[str]] = None
    affine: Optional[Callable] = None
    finite_inputs: Optional[dict] = None

    def __post_init__(self):
        if self.kind not in ("continuous", "discrete"):
            raise ValueError(f"system kind must be 'continuous' or 'discrete', not {self.kind!r}")
        self.states = list(self.states)
        self.inputs = list(self.inputs)
        self.disturbances = list(self.disturbances)
        self.units = _per(self.units, self.states, "", "units")
        self.input_units = _per(self.input_units, self.inputs, "", "input_units")
        self.disturbance_units = _per(self.disturbance_units, self.disturbances, "", "disturbance_units")
        self.state_kinds = _per(self.state_kinds, self.states, "scalar", "state_kinds")
        for name, kind, unit in zip(self.states, self.state_kinds, self.units):
            if kind not in STATE_KINDS:
                raise ValueError(f"state {name}: kind {kind!r} is not one of {', '.join(STATE_KINDS)}")
            if kind == "temperature" and unit != "°C":
                raise ValueError(f"state {name}: a temperature is in °C, not {unit!r}")
        for name, value in (("bind", self.bind), ("flow", self.flow), ("restrict", self.restrict),
                            ("plot", self.plot)):
            if value is not None and not callable(value):
                raise ValueError(f"system {name}: expected a callable or None, got {type(value).__name__}")
        if self.finite_inputs is not None:
            unknown = [name for name in self.finite_inputs if name not in self.inputs]
            if unknown:
                raise ValueError(f"finite_inputs: {', '.join(map(str, unknown))} not among the inputs")
            self.finite_inputs = {name: tuple(float(v) for v in values) for name, values in self.finite_inputs.items()}
        if self.domain is None:
            self.domain = (np.full(self.n, -np.inf), np.full(self.n, np.inf))
        else:
            self.domain = (np.asarray(self.domain[0], float), np.asarray(self.domain[1], float))

    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def p(self) -> int:
        return len(self.inputs)

    @property
    def q(self) -> int:
        return len(self.disturbances)

    @property
    def unit(self) -> Optional[str]:
        """The unit all states share, or ``None`` if they differ or are unknown."""
        return self.units[0] if self.units and len(set(self.units)) == 1 and self.units[0] else None

    def units_text(self) -> str:
        """The states' units for a caption: ``"°C"`` if shared, else ``"m: x1, y1; rad: th1"`` (``?``: unknown)."""
        if self.unit is not None:
            return self.unit
        groups = {}
        for name, unit in zip(self.states, self.units):
            groups.setdefault(unit or "?", []).append(name)
        return "; ".join(f"{unit}: {', '.join(names)}" for unit, names in groups.items())

    def __call__(self, x, u, w):
        return self.rhs(x, u, w)

    def restricted(self, dims) -> "Restriction":
        """``f`` of the state indices ``dims`` (ascending): the model's ``restrict``, else the full ``rhs``
        (``deps`` every state)."""
        dims = np.asarray(dims, dtype=int)
        if self.restrict is not None:
            out = self.restrict(dims)
            if not isinstance(out, Restriction):
                raise ProblemError(f"system.model: restrict returned {type(out).__name__}, not "
                                   "agrefine.systems.Restriction")
            return out
        rhs, bind = self.rhs, self.bind
        held = None if bind is None else (lambda u, w: _rows(bind(u, w), dims))
        return Restriction(deps=np.arange(self.n), rhs=lambda x, u, w: rhs(x, u, w)[:, dims], bind=held)


def _rows(g, dims):
    """``g`` with only the columns ``dims`` of its result."""
    return lambda x: g(x)[:, dims]


@dataclass(frozen=True)
class Restriction:
    """``f_dims``, the right-hand side of the states ``dims`` of a :class:`System`, from the states it reads.

    deps:  ``(|deps|,)`` ascending state indices ``⊇ dims`` that ``f_dims`` depends on.
    rhs:   ``(x_deps (N,|deps|), u (N,p), w (N,q)) -> (N,|dims|)``.
    bind:  optional ``(u, w) -> g``, ``g(x_deps) -> (N,|dims|)`` bitwise ``rhs`` (as :attr:`System.bind`).
    flow:  optional compiled integration of ``dims`` alone, ``(x_dims (N,|dims|), others (N, 2 steps + 1,
           |deps|-|dims|), u, w, tau, steps) -> FlowResult`` (``(N,|dims|)`` arrays): :func:`rk4` of ``rhs``
           with the other states ``deps \\ dims`` (ascending) at every half-step node read from ``others``.
    """

    deps: np.ndarray
    rhs: Callable
    bind: Optional[Callable] = None
    flow: Optional[Callable] = None

    def __post_init__(self):
        object.__setattr__(self, "deps", np.asarray(self.deps, dtype=int))


class FlowResult(NamedTuple):
    """What a compiled flow (:attr:`System.flow`, :attr:`Restriction.flow`) returns for ``N`` rows.

    end: ``(N, k)`` the states at ``tau``; lo, hi: ``(N, k)`` the componentwise min and max over the
    initial state and every RK4 stage state (what :func:`rk4`'s ``observer`` gets; NaN propagates into
    both); least, greatest: floats, the least entry of ``lo`` and the greatest of ``hi`` (NaN if any is
    NaN; ``inf``, ``-inf`` for no rows), with which :class:`~agrefine.reach.MonotoneReach` tests a batch
    against its domain at once.
    """

    end: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    least: float
    greatest: float


def _per(values, names, default, what):
    """``values`` as a list of strings, one per name (``default`` each if ``None``)."""
    if values is None:
        return [default] * len(names)
    values = [str(v) for v in values]
    if len(values) != len(names):
        raise ValueError(f"system {what}: {len(values)} given for {len(names)} names ({', '.join(names)})")
    return values


def rk4(f, x, duration: float, steps: int, observer=None, trajectory: bool = False, on_step=None):
    """Classical fixed-step RK4 of ``dx/dt = f(x, j)`` over ``[0, duration]``, ``h = duration / steps``.

    x: ``(N, n)``. ``f(x (N, n), j) -> (N, n)`` is the derivative at the half-step node ``j``
    (time ``j h/2``): step ``i`` evaluates ``j = 2i, 2i+1, 2i+1, 2i+2``, so a right-hand side
    varying in time (held inputs, a tabulated reach tube) reads its values by node.
    ``observer(lo, hi)`` receives the componentwise min and max ``(N, n)`` over the initial
    state and every stage state (used for domain checks; NaN propagates into both).
    ``on_step(stages, slopes)`` is called after every step with its stage states
    ``(x2, x3, x4, x_next)`` and slopes ``(k1, k2, k3, k4)``, each ``(N, n)`` (read only: the
    arrays are the integrator's own); the reach operators track their tubes with it.
    Returns the state at ``duration`` ``(N, n)``, or with ``trajectory`` the states after
    every step ``(steps + 1, N, n)``.
    """
    h = duration / steps
    x = np.array(x, dtype=float, copy=True)
    states = [x] if trajectory else None
    if observer is not None:
        mn, mx = x.copy(), x.copy()
        # The stage states of up to `chunk` steps are written into one buffer and reduced at
        # once: 4 reductions per chunk instead of 8 small ufunc calls per step (bitwise the same).
        chunk = max(1, min(steps, (1 << 18) // max(1, 4 * x.size)))
        stages = np.empty((chunk, 4) + x.shape)
    for i in range(steps):
        if observer is not None:
            x2, x3, x4, nxt = stages[i % chunk]
        else:
            x2, x3, x4, nxt = (None,) * 4
        k1 = f(x, 2 * i)
        x2 = np.add(x, (h / 2) * k1, out=x2)
        k2 = f(x2, 2 * i + 1)
        x3 = np.add(x, (h / 2) * k2, out=x3)
        k3 = f(x3, 2 * i + 1)
        x4 = np.add(x, h * k3, out=x4)
        k4 = f(x4, 2 * i + 2)
        acc = 2 * k2
        acc += k1
        acc += 2 * k3
        acc += k4
        acc *= h / 6
        x = np.add(x, acc, out=nxt)  # x + (h/6) (k1 + 2 k2 + 2 k3 + k4), in that order
        if observer is not None and (i % chunk == chunk - 1 or i == steps - 1):
            block = stages[:i % chunk + 1]  # every stage and every step
            np.minimum(mn, block.min(axis=(0, 1)), out=mn)
            np.maximum(mx, block.max(axis=(0, 1)), out=mx)
            x = x.copy()  # the buffer is reused by the next chunk
        if on_step is not None:
            on_step((x2, x3, x4, x), (k1, k2, k3, k4))
        if trajectory:
            states.append(x if observer is None else x.copy())
    if observer is not None:
        observer(mn, mx)
    return np.stack(states) if trajectory else x


def flow(system: System, x, u, w, tau: float, steps: int, observer=None):
    """State after one sampling period from ``x (N,n)`` under constant ``u (N,p)``, ``w (N,q)``.

    Continuous systems are integrated by :func:`rk4` with ``steps`` steps over ``tau`` seconds (the
    model's compiled :attr:`System.flow` where it has one, else :func:`rk4` of :attr:`System.bind` or
    ``rhs``); discrete systems apply ``F`` once. ``observer(lo, hi)`` as for :func:`rk4`.
    """
    if system.kind == "discrete":
        out = np.asarray(system.rhs(x, u, w), dtype=float)
        if observer is not None:
            observer(out, out)
        return out
    w = np.asarray(w, dtype=float)
    if system.flow is not None:
        result = system.flow(x, u, w, tau, steps)
        if observer is not None:
            observer(result.lo, result.hi)
        return result.end
    if system.bind is not None:  # u, w are held over the period: their terms computed once
        g = system.bind(u, w)
        return rk4(lambda x, j: g(x), x, tau, steps, observer)
    rhs = system.rhs
    return rk4(lambda x, j: rhs(x, u, w), x, tau, steps, observer)


def simulate_piecewise(system: System, x0, u, w_schedule, tau: float, steps_per_piece: int):
    """Integrate one sampling period with a piecewise-constant disturbance.

    x0: ``(N, n)``; u: ``(N, p)``; w_schedule: ``(P, N, q)`` disturbance values for
    ``P`` equal pieces of ``[0, tau]``. Returns the state at ``tau``, ``(N, n)``.
    """
    w_schedule = np.asarray(w_schedule, dtype=float)
    x = np.asarray(x0, dtype=float)
    if system.kind == "discrete":
        return system.rhs(x, u, w_schedule[0])
    dt = tau / w_schedule.shape[0]
    for wj in w_schedule:
        x = flow(system, x, u, wj, dt, steps_per_piece)
    return x


def in_blocks(fn, size: int, *arrays):
    """``fn(*arrays)`` on row blocks of at most ``size`` rows; its ``(lo, hi)`` results concatenated."""
    rows = arrays[0].shape[0]
    if rows <= size:
        return fn(*arrays)
    parts = [fn(*(a[i:i + size] for a in arrays)) for i in range(0, rows, size)]
    return np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts])
