"""Checks of a problem's model, made before any reach set is computed.

- :func:`sign_domain`: the region reach sets may visit (and where signs are checked);
- :func:`jacobian_signs`, :func:`orthant_signs`: the orthant signs ``(ε, δ, γ)`` that make
  the system monotone, found or checked on samples of that region (:func:`column_derivatives`: the
  finite differences, in groups of columns where the model declares its coupling);
- :func:`check_integration`: ``reach.rk4_steps`` integrates within ``margin / 4`` and keeps
  the order of states;
- :func:`check_model`: the last two for a problem, once per reach settings; returns the signs;
- :func:`check_embedding_integration`: the same ``margin / 4`` bound for the reach methods
  built on Jacobian bounds (their own Richardson estimate on :func:`probe_boxes`);
- :func:`check_affine`: a model's declared ``System.affine`` is its ``rhs``, on samples.
"""
from __future__ import annotations

import numpy as np

from ..errors import NotMonotone, ProblemError, one_line
from ..systems import System, flow

__all__ = ["check_affine", "sign_domain", "jacobian_signs", "column_derivatives", "orthant_signs", "check_integration",
           "check_model", "probe_boxes", "check_embedding_integration"]


def sign_domain(problem):
    """``(lo, hi)`` ``(n,)``: where the sign structure is checked and reach sets may go:
    ``X`` widened by half its width per side, within the model's domain."""
    pad = 0.5 * (problem.x_hi - problem.x_lo)
    dom_lo, dom_hi = problem.system.domain
    return np.maximum(problem.x_lo - pad, dom_lo), np.minimum(problem.x_hi + pad, dom_hi)


#: Sample points at which :func:`column_derivatives` differences every column alone to find which rows it moves.
PATTERN_POINTS = 2
#: Floats of the right-hand side's arguments differenced at once while the pattern is found.
PATTERN_BATCH = 2 ** 22
#: Where :func:`jacobian_signs` samples (for the message of a model that is not finite there).
SIGN_DOMAIN = "where its signs are checked (X widened by half its width per side, U, W)"


def jacobian_signs(system: System, lo, hi, u_lo, u_hi, w_lo, w_hi, samples: int = 2000, seed: int = 0):
    """Sign patterns of ``∂f/∂x``, ``∂f/∂u``, ``∂f/∂w`` observed on random samples.

    Central finite differences at ``samples`` points drawn uniformly from the
    given boxes (:func:`column_derivatives`). Returns three int arrays ``(n,n)``, ``(n,p)``, ``(n,q)`` with
    entries +1 (always ≥ 0, sometimes > 0), -1, 0 (always ≈ 0) or 2 (both signs
    seen: not sign-definite).
    """
    rng = np.random.default_rng(seed)
    n, p, q = system.n, system.p, system.q

    def draw(a, b, k):
        a, b = np.asarray(a, float), np.asarray(b, float)
        return a + (b - a) * rng.random((samples, k))

    x, u, w = draw(lo, hi, n), draw(u_lo, u_hi, p), draw(w_lo, w_hi, q)
    out = []
    for which, width in ((0, np.asarray(hi, float) - lo), (1, np.asarray(u_hi, float) - u_lo),
                         (2, np.asarray(w_hi, float) - w_lo)):
        h = np.array([max(1e-6 * max(abs(float(v)), 1.0), 1e-9) for v in width])
        pattern = np.zeros((n, h.size), dtype=int)
        for j, rows, d in column_derivatives(system, [x, u, w], which, h, SIGN_DOMAIN):
            scale = np.max(np.abs(d)) if d.size else 0.0
            tol = 1e-9 * max(scale, 1e-30)
            pos, neg = np.any(d > tol, axis=0), np.any(d < -tol, axis=0)
            pattern[rows, j] = np.where(pos & neg, 2, np.where(pos, 1, np.where(neg, -1, 0)))
        out.append(pattern)
    return tuple(out)


def column_derivatives(system: System, args, which: int, h, where: str, pattern_rows=None):
    """Central differences of ``f`` in each column of argument ``which`` (0: x, 1: u, 2: w) at the samples
    ``args = [x (S,n), u (S,p), w (S,q)]``, step ``h (k,)`` per column: yields ``(j, rows, d)``, ``d (S, |rows|)``
    the derivatives of the rows ``rows (|rows|,)`` of ``f`` (every other row does not move: zero) in column
    ``j``, once per column. :class:`ProblemError` naming ``where`` (the samples) where ``f`` is not finite
    (``where=None``: non-finite differences are yielded, NaN counting as moving its row).
    ``system.rhs`` computes each sample row from that row alone (as :class:`~agrefine.systems.System` says).

    A model that declares its coupling (``System.restrict``, on which the ``tube`` operator already relies) is
    differenced in groups of columns that move disjoint rows (Curtis, Powell and Reid's compression: two
    right-hand sides per group, not per column; 6 groups for the building's 2 000 state and input columns at
    1 000 rooms): which rows a column moves is found at the samples ``pattern_rows`` (default: the first
    :data:`PATTERN_POINTS`), every column alone, and a group
    differences its columns together at every sample, each row read as the derivative by the one column of
    the group that moves it. A row that none of the group's columns moved at those points must not move at
    any sample (bit for bit), or that group's columns are differenced one at a time. Where the groups hold, a
    column's differences are the bits of differencing it alone. What it cannot see: a dependence that
    vanishes at every pattern point (a piecewise model, or a factor that is zero there, such as an input at a
    bound) in a row another column of its group moves; so the pattern points should be interior, random
    samples. Every other model is differenced one column at a time.
    """
    base, n, k = args[which], system.n, len(h)
    every = np.arange(n)

    def differences(cols):
        """``f(base + h e_cols) - f(base - h e_cols)``: ``(S, n)``."""
        plus, minus = list(args), list(args)
        bp, bm = base.copy(), base.copy()
        bp[:, cols] += h[cols]
        bm[:, cols] -= h[cols]
        plus[which], minus[which] = bp, bm
        return _finite(system.rhs(*plus) - system.rhs(*minus), where)

    groups = None
    if k > 1 and system.restrict is not None and base.shape[0]:  # a model that declares its coupling: see above
        rows = np.arange(min(PATTERN_POINTS, base.shape[0])) if pattern_rows is None else np.asarray(pattern_rows)
        groups = _column_groups(lambda cols: _moved_rows(system, args, which, h, cols, rows, where), k, n, rows.size)
    if groups is None:
        groups = [(np.array([j]), None) for j in range(k)]
    for cols, owner in groups:
        if owner is not None:
            diff = differences(cols)
            if not np.any(diff[:, owner < 0] != 0):  # no row the pattern says no column of the group moves
                for j in cols.tolist():
                    mine = np.flatnonzero(owner == j)
                    yield j, mine, diff[:, mine] / (2 * h[j])
                continue
        for j in cols.tolist():
            yield j, every, differences([j]) / (2 * h[j])


def _finite(diff, where):
    if where is not None and not np.all(np.isfinite(diff)):  # NaN compares as neither sign: it would pass as 0
        raise ProblemError(f"system.model: returned NaN/inf {where}")
    return diff


def _moved_rows(system, args, which, h, cols, rows, where):
    """``(len(cols), n)`` bool: the rows of ``f`` that differencing each column of ``cols`` alone moves at the
    samples ``rows`` (one right-hand side call for all of them)."""
    base = args[which]
    m, k, points = len(cols), base.shape[1], rows.size
    stacked = [np.repeat(a[None, rows], m, axis=0).reshape(m * points, a.shape[1]) for a in args]
    bp = np.repeat(base[None, rows], m, axis=0)
    bm = bp.copy()
    at = np.arange(m)
    bp[at, :, cols] += h[cols][:, None]
    bm[at, :, cols] -= h[cols][:, None]
    plus, minus = list(stacked), list(stacked)
    plus[which], minus[which] = bp.reshape(m * points, k), bm.reshape(m * points, k)
    return np.any(_finite(system.rhs(*plus) - system.rhs(*minus), where).reshape(m, points, -1) != 0, axis=1)


def _column_groups(moved_rows, k: int, n: int, points: int):
    """Groups of the ``k`` columns that move disjoint rows, as ``[(cols (g,), owner (n,))]`` (``owner[i]``: the
    column of the group that moves row ``i``, ``-1``: none), from ``moved_rows(cols) -> (len(cols), n)`` bool
    (:func:`_moved_rows`) and a greedy colouring of the columns; ``None`` if grouping saves nothing."""
    per_batch = max(1, PATTERN_BATCH // max(1, points * (n + k)))  # n + p + q floats a row, about
    moves = []  # per column: the rows it moved (ascending)
    for first in range(0, k, per_batch):
        moves.extend(np.flatnonzero(row) for row in moved_rows(np.arange(first, min(k, first + per_batch))))
    readers = [[] for _ in range(n)]  # per row: the columns that move it
    for j, rs in enumerate(moves):
        for i in rs.tolist():
            readers[i].append(j)
    colour = np.full(k, -1)
    for j in range(k):  # the least colour that no column sharing a row with j has
        taken = {int(colour[c]) for i in moves[j].tolist() for c in readers[i] if colour[c] >= 0}
        c = 0
        while c in taken:
            c += 1
        colour[j] = c
    count = int(colour.max()) + 1
    if count >= k:
        return None
    groups = []
    for c in range(count):
        cols = np.flatnonzero(colour == c)
        owner = np.full(n, -1)
        for j in cols.tolist():
            owner[moves[j]] = j
        groups.append((cols, owner))
    return groups


def orthant_signs(jx, ju, jw, states=None, inputs=None, disturbances=None, discrete=False):
    """Find (or check given) orthant signs ``ε, δ, γ`` that make the system monotone.

    jx, ju, jw: sign patterns from :func:`jacobian_signs`. Given signs (each +1 or -1)
    are checked; missing ones are derived (state signs by 2-colouring the interaction
    graph). A discrete-time map must also be nondecreasing in each state's own value
    (``∂F_i/∂x_i ≥ 0``). Raises :class:`~agrefine.errors.NotMonotone` naming the offending
    derivative (:class:`ProblemError` for declared signs that are not ±1 or are violated).
    """
    n = jx.shape[0]
    for label, given in (("states", states), ("inputs", inputs), ("disturbances", disturbances)):
        if given is not None and not np.all(np.isin(np.asarray(given), (-1, 1))):
            raise ProblemError(f"declared {label} signs must be +1 or -1, got {list(given)}")
    if discrete:
        for i in range(n):
            if jx[i, i] in (-1, 2):
                raise NotMonotone(f"discrete-time system is not monotone: ∂F_{i + 1}/∂x_{i + 1} is negative "
                                   "somewhere on the sampled domain")
    for i in range(n):
        for j in range(n):
            if i != j and jx[i, j] == 2:
                raise NotMonotone(f"system is not monotone: ∂f_{i + 1}/∂x_{j + 1} changes sign on the sampled domain")
    if states is None:
        eps = np.zeros(n, dtype=int)
        for start in range(n):
            if eps[start]:
                continue
            eps[start] = 1
            stack = [start]
            while stack:
                i = stack.pop()
                for j in range(n):
                    s = jx[i, j] if jx[i, j] else jx[j, i]
                    if i == j or s == 0:
                        continue
                    want = eps[i] * s
                    if eps[j] == 0:
                        eps[j] = want
                        stack.append(j)
                    elif eps[j] != want:
                        raise NotMonotone(
                            f"system is not monotone for any orthant order: the signs of ∂f/∂x around "
                            f"x_{i + 1}, x_{j + 1} are inconsistent")
    else:
        eps = np.asarray(states, dtype=int)
    for i in range(n):
        for j in range(n):
            if i != j and jx[i, j] and eps[i] * eps[j] * jx[i, j] < 0:
                raise ProblemError("declared state signs violate monotonicity: "
                                   f"∂f_{i + 1}/∂x_{j + 1} has sign {jx[i, j]}")

    def column_signs(jm, given, label):
        k = jm.shape[1]
        if given is not None:
            sig = np.asarray(given, dtype=int)
        else:
            sig = np.ones(k, dtype=int)
        for c in range(k):
            col = jm[:, c]
            if np.any(col == 2):
                raise NotMonotone(f"system is not monotone in {label} {c + 1}: a derivative changes sign")
            nz = [eps[i] * col[i] for i in range(n) if col[i]]
            if given is None and nz:
                sig[c] = nz[0]
            if any(v * sig[c] < 0 for v in nz):
                raise NotMonotone(f"system is not monotone in {label} {c + 1}: rooms disagree on its sign")
        return sig

    return eps, column_signs(ju, inputs, "input"), column_signs(jw, disturbances, "disturbance")


def check_integration(problem, samples: int = 48, seed: int = 1):
    """Raise :class:`ProblemError` unless ``reach.rk4_steps`` integrates accurately enough.

    On ``samples`` trajectories (random and extreme states of X, inputs at the bounds of
    U and random, disturbances at the vertices of W) the RK4 result with the configured
    steps must stay within ``margin / 4`` of one with 4 times as many (a Richardson
    estimate of its error), and ``h · max|∂f_i/∂x_i| ≤ 1`` so that one RK4 step keeps
    the order of states (the input search relies on it).
    """
    system = problem.system
    if system.kind == "discrete":
        return
    steps, margin = int(problem.reach.rk4_steps), float(problem.reach.margin)
    rng = np.random.default_rng(seed)
    n, p, q = system.n, system.p, system.q
    x_lo, x_hi, u_lo, u_hi = problem.x_lo, problem.x_hi, problem.u_lo, problem.u_hi
    x = x_lo + (x_hi - x_lo) * rng.random((samples, n))
    x[: samples // 4] = np.where(rng.random((samples // 4, n)) < 0.5, x_lo, x_hi)
    u = np.where(rng.random((samples, p)) < 0.5, u_lo, u_hi)
    u[samples // 2:] = u_lo + (u_hi - u_lo) * rng.random((samples - samples // 2, p))
    w = np.where(rng.random((samples, q)) < 0.5, problem.w_lo, problem.w_hi)
    coarse = flow(system, x, u, w, problem.tau, steps)
    fine = flow(system, x, u, w, problem.tau, 4 * steps)
    err = float(np.nanmax(np.abs(coarse - fine))) if np.all(np.isfinite(fine)) else np.inf
    if not err <= margin / 4:
        raise ProblemError(f"reach: rk4_steps {steps} is too few for margin {margin:g}: the estimated "
                           f"integration error is {err:.3g} (must be ≤ margin/4); raise rk4_steps or margin")
    h = problem.tau / steps
    diag = 0.0
    e = np.array([1e-6 * max(1.0, float(x_hi[i] - x_lo[i])) for i in range(n)])
    # ∂f_i/∂x_i: row i of column i (none: it does not move, 0), the pattern at the last two samples: random
    # states and inputs (the first ones are X's corners and U's bounds, where a factor may vanish).
    for i, rows, d in column_derivatives(system, [x, u, w], 0, e, None, pattern_rows=[samples - 2, samples - 1]):
        diag = max(diag, float(np.max(np.abs(d[:, rows == i]), initial=0.0)))  # NaN (off the domain): not counted
    if h * diag > 1.0:
        raise ProblemError(f"reach: rk4_steps {steps} gives h·max|∂f_i/∂x_i| = {h * diag:.3g} > 1; "
                           f"use at least {int(np.ceil(problem.tau * diag))} steps")


def check_model(problem):
    """Orthant signs ``(ε (n,), δ (p,), γ (q,))`` of ``problem``: declared by the model or the
    file (``reach.signs``), checked on samples of :func:`sign_domain`; then
    :func:`check_integration`. So no reach operator exists for a problem whose signs are
    wrong or whose RK4 error could exceed its margin. Raises :class:`ProblemError`.

    Computed once per problem and reach settings (kept in ``problem.checked_model``).
    """
    if problem.checked_model is not None and problem.checked_model[0] == problem.reach:
        return problem.checked_model[1]
    system, spec = problem.system, problem.reach.signs
    declared = (system.signs or {}) if spec == "model" else ({} if spec == "auto" else spec)
    lo, hi = sign_domain(problem)
    samples = problem.reach.sign_check_samples
    if samples == "auto":  # 2000 for small models, fewer as the columns to difference grow
        samples = min(2000, max(64, 40_000 // (system.n + system.p + system.q)))
    try:
        jx, ju, jw = jacobian_signs(system, lo, hi, problem.u_lo, problem.u_hi, problem.w_lo, problem.w_hi,
                                    samples=int(samples))
        signs = orthant_signs(jx, ju, jw, declared.get("states"), declared.get("inputs"),
                              declared.get("disturbances"), discrete=system.kind == "discrete")
        check_integration(problem)
    except (ProblemError, MemoryError):  # MemoryError: the memory budget's (agrefine.budget.running)
        raise
    except Exception as exc:  # a user model may raise anything; report it as a problem error
        raise ProblemError(f"system.model: failed while its signs and integration were checked: "
                           f"{type(exc).__name__}: {one_line(exc)}") from None
    problem.checked_model = (problem.reach, signs)
    return signs


def probe_boxes(problem, samples: int = 48, seed: int = 1):
    """``(x_lo, x_hi (samples, n), u_lo, u_hi (samples, p))``: boxes of X up to one coarse cell
    wide, under inputs at the vertices of U (half of them) or at random points, half of the
    input dimensions over all of U (as ``RS^AG1`` queries have them)."""
    rng = np.random.default_rng(seed)
    n, p = problem.system.n, problem.system.p
    cell = np.array([np.max(np.diff(g)) for g in problem.grid])
    width = cell * rng.random((samples, n))
    lo = problem.x_lo + (problem.x_hi - problem.x_lo - width) * rng.random((samples, n))
    u_lo, u_hi = problem.u_lo, problem.u_hi
    u = np.where(rng.random((samples, p)) < 0.5, u_lo, u_hi)
    u[samples // 2:] = u_lo + (u_hi - u_lo) * rng.random((samples - samples // 2, p))
    full = rng.random((samples, p)) < 0.5
    return lo, lo + width, np.where(full, u_lo, u), np.where(full, u_hi, u)


def check_embedding_integration(problem, method):
    """Raise :class:`ProblemError` unless ``method`` (a Jacobian-bound reach operator with
    ``integration_error``) integrates within ``margin / 4``: its Richardson estimate
    (``steps`` against ``4 steps`` on the bounding system itself) on :func:`probe_boxes`."""
    if problem.system.kind == "discrete":
        return
    err = method.integration_error(*probe_boxes(problem))
    margin = float(problem.reach.margin)
    if not err <= margin / 4:
        raise ProblemError(f"reach: rk4_steps {method.steps} is too few for margin {margin:g} with {method.name}: "
                           f"the estimated integration error is {err:.3g} (must be ≤ margin/4); raise rk4_steps "
                           "or margin")


def check_affine(problem, samples: int = 64, seed: int = 2):
    """Raise :class:`ProblemError` unless the model declares ``System.affine``, is affine on all of ``R^n``
    (an unbounded domain) and ``A x + b + E w`` equals ``rhs`` (to ``1e-9`` relative) on samples of ``X``
    widened by half its width, the input values of every subsystem's grid and of ``U``'s corners, and ``W``."""
    system = problem.system
    if system.affine is None:
        raise ProblemError("reach.method linear: the model declares no System.affine (f = A x + b + E w)")
    if np.isfinite(system.domain[0]).any() or np.isfinite(system.domain[1]).any():
        raise ProblemError("reach.method linear: the model must be affine on all of R^n (its domain is bounded)")
    rng = np.random.default_rng(seed)
    lo, hi = sign_domain(problem)
    us = [problem.u_lo, problem.u_hi]
    for sub in problem.subsystems:  # each subsystem's grid values, the others at U's centre
        values = np.asarray(sub.input_values)[:32]
        for v in values:
            u = (problem.u_lo + problem.u_hi) / 2
            u[sub.inputs] = v
            us.append(u)
    for u in us:
        x = lo + (hi - lo) * rng.random((samples, system.n))
        w = problem.w_lo + (problem.w_hi - problem.w_lo) * rng.random((samples, system.q))
        try:
            A, b, E = (np.asarray(a, dtype=float) for a in system.affine(np.array(u, dtype=float)))
            want = x @ A.T + b + w @ E.T
        except (TypeError, ValueError) as exc:
            raise ProblemError(f"System.affine at u={np.round(u, 4).tolist()}: {one_line(exc)}") from None
        got = np.asarray(system.rhs(x, np.repeat(np.asarray(u, float)[None], samples, axis=0), w), dtype=float)
        err = np.abs(got - want).max(axis=1)
        worst = int(np.argmax(err))
        if not err[worst] <= 1e-9 * max(1.0, float(np.abs(got[worst]).max())):
            raise ProblemError(f"System.affine disagrees with rhs at x={np.round(x[worst], 4).tolist()}, "
                               f"u={np.round(u, 4).tolist()}: by {err[worst]:.3g}")
