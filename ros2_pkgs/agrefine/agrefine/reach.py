"""Sound over-approximation of reachable sets: the monotone operator ``RS̄``.

For a system monotone with respect to orthant orders (signs ``ε`` on states,
``δ`` on inputs, ``γ`` on disturbances, i.e. ``ε_i ε_j ∂f_i/∂x_j ≥ 0`` for
``i ≠ j``, ``ε_i δ_k ∂f_i/∂u_k ≥ 0`` and ``ε_i γ_l ∂f_i/∂w_l ≥ 0``), the
trajectories from the two extreme corners of a box, under the extreme
constant inputs and disturbances, bound every trajectory from the box under
any input in the box and any (time-varying) disturbance in ``W`` (Angeli &
Sontag, 2003). One evaluation returns the box spanned by the two corner
states at ``τ``, widened by an absolute ``margin`` for integration error.

Every box evaluated is counted in :attr:`MonotoneReach.evaluations` — the
paper's cost measure.
"""
from __future__ import annotations

import numpy as np

from .errors import ProblemError
from .systems import System, flow

__all__ = ["MonotoneReach", "TubeReach", "jacobian_signs", "orthant_signs"]


def jacobian_signs(system: System, lo, hi, u_lo, u_hi, w_lo, w_hi, samples: int = 2000, seed: int = 0):
    """Sign patterns of ``∂f/∂x``, ``∂f/∂u``, ``∂f/∂w`` observed on random samples.

    Central finite differences at ``samples`` points drawn uniformly from the
    given boxes. Returns three int arrays ``(n,n)``, ``(n,p)``, ``(n,q)`` with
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
    for which, base, width in ((0, x, np.asarray(hi, float) - lo), (1, u, np.asarray(u_hi, float) - u_lo),
                               (2, w, np.asarray(w_hi, float) - w_lo)):
        k = base.shape[1]
        pattern = np.zeros((n, k), dtype=int)
        for j in range(k):
            h = max(1e-6 * max(abs(float(width[j])), 1.0), 1e-9)
            plus, minus = [x, u, w], [x, u, w]
            bp, bm = base.copy(), base.copy()
            bp[:, j] += h
            bm[:, j] -= h
            plus[which], minus[which] = bp, bm
            d = (system.rhs(*plus) - system.rhs(*minus)) / (2 * h)
            scale = np.max(np.abs(d)) if d.size else 0.0
            tol = 1e-9 * max(scale, 1e-30)
            pos, neg = np.any(d > tol, axis=0), np.any(d < -tol, axis=0)
            pattern[:, j] = np.where(pos & neg, 2, np.where(pos, 1, np.where(neg, -1, 0)))
        out.append(pattern)
    return tuple(out)


def orthant_signs(jx, ju, jw, states=None, inputs=None, disturbances=None, discrete=False):
    """Find (or check given) orthant signs ``ε, δ, γ`` that make the system monotone.

    jx, ju, jw: sign patterns from :func:`jacobian_signs`. Given signs (each +1 or -1)
    are checked; missing ones are derived (state signs by 2-colouring the interaction
    graph). A discrete-time map must also be nondecreasing in each state's own value
    (``∂F_i/∂x_i ≥ 0``). Raises :class:`ProblemError` naming the offending derivative.
    """
    n = jx.shape[0]
    for label, given in (("states", states), ("inputs", inputs), ("disturbances", disturbances)):
        if given is not None and not np.all(np.isin(np.asarray(given), (-1, 1))):
            raise ProblemError(f"declared {label} signs must be +1 or -1, got {list(given)}")
    if discrete:
        for i in range(n):
            if jx[i, i] in (-1, 2):
                raise ProblemError(f"discrete-time system is not monotone: ∂F_{i + 1}/∂x_{i + 1} is negative "
                                   "somewhere on the sampled domain")
    for i in range(n):
        for j in range(n):
            if i != j and jx[i, j] == 2:
                raise ProblemError(f"system is not monotone: ∂f_{i + 1}/∂x_{j + 1} changes sign on the sampled domain")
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
                        raise ProblemError(
                            f"system is not monotone for any orthant order: the signs of ∂f/∂x around "
                            f"x_{i + 1}, x_{j + 1} are inconsistent")
    else:
        eps = np.asarray(states, dtype=int)
    for i in range(n):
        for j in range(n):
            if i != j and jx[i, j] and eps[i] * eps[j] * jx[i, j] < 0:
                raise ProblemError(f"declared state signs violate monotonicity: ∂f_{i + 1}/∂x_{j + 1} has sign {jx[i, j]}")

    def column_signs(jm, given, label):
        k = jm.shape[1]
        if given is not None:
            sig = np.asarray(given, dtype=int)
        else:
            sig = np.ones(k, dtype=int)
        for c in range(k):
            col = jm[:, c]
            if np.any(col == 2):
                raise ProblemError(f"system is not monotone in {label} {c + 1}: a derivative changes sign")
            nz = [eps[i] * col[i] for i in range(n) if col[i]]
            if given is None and nz:
                sig[c] = nz[0]
            if any(v * sig[c] < 0 for v in nz):
                raise ProblemError(f"system is not monotone in {label} {c + 1}: rooms disagree on its sign")
        return sig

    return eps, column_signs(ju, inputs, "input"), column_signs(jw, disturbances, "disturbance")


class MonotoneReach:
    """The monotone over-approximation ``RS̄(τ, [x_lo, x_hi], [u_lo, u_hi])`` with ``W`` fixed.

    system: the model; tau: sampling period (s); w_lo, w_hi: ``(q,)`` disturbance bounds;
    signs: ``(ε (n,), δ (p,), γ (q,))``; steps: RK4 steps per period; margin: absolute
    widening of every reach box (state units) covering integration error.
    """

    def __init__(self, system: System, tau: float, w_lo, w_hi, signs, steps: int = 20, margin: float = 1e-6,
                 domain=None):
        self.system = system
        # States where the sign structure was checked (default: the model's domain).
        self.domain = system.domain if domain is None else (np.asarray(domain[0], float), np.asarray(domain[1], float))
        self.tau = float(tau)
        self.w_lo = np.asarray(w_lo, dtype=float)
        self.w_hi = np.asarray(w_hi, dtype=float)
        self.eps, self.delta, self.gamma = (np.asarray(s, dtype=int) for s in signs)
        self.steps = int(steps)
        self.margin = float(margin)
        self.evaluations = 0
        self.out_of_domain = 0
        # Extreme disturbances for the lower and the upper corner trajectory.
        self._w_low = np.where(self.gamma > 0, self.w_lo, self.w_hi)
        self._w_up = np.where(self.gamma > 0, self.w_hi, self.w_lo)

    #: Boxes integrated together: larger batches are split so the RK4 arrays stay in cache
    #: (measured on the 8-room model: 2.2e5 evaluations/s in blocks of 512, 6.6e4 in one of 10^4).
    block = 512

    def __call__(self, x_lo, x_hi, u_lo, u_hi, cell=None):
        """Reach boxes for a batch: ``x (N, n)``, ``u (N, p)`` -> ``(lo (N, n), hi (N, n))``.

        Boxes whose corner trajectories leave the checked domain come back as
        ``[-inf, inf]`` (sound: nothing is ever contained in them). ``cell`` (the plan
        cell the boxes lie in) is ignored here; :class:`TubeReach` uses it.
        """
        x_lo, x_hi = np.atleast_2d(x_lo).astype(float), np.atleast_2d(x_hi).astype(float)
        u_lo, u_hi = np.atleast_2d(u_lo).astype(float), np.atleast_2d(u_hi).astype(float)
        nbox = x_lo.shape[0]
        if nbox <= self.block:
            return self._boxes(x_lo, x_hi, u_lo, u_hi, cell)
        parts = [self._boxes(x_lo[i:i + self.block], x_hi[i:i + self.block], u_lo[i:i + self.block],
                             u_hi[i:i + self.block], cell) for i in range(0, nbox, self.block)]
        return np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts])

    def _boxes(self, x_lo, x_hi, u_lo, u_hi, cell=None):
        nbox = x_lo.shape[0]
        self.evaluations += nbox
        if nbox == 0:
            return x_lo.copy(), x_hi.copy()
        pos, upos = self.eps > 0, self.delta > 0
        x0 = np.concatenate([np.where(pos, x_lo, x_hi), np.where(pos, x_hi, x_lo)])
        u0 = np.concatenate([np.where(upos, u_lo, u_hi), np.where(upos, u_hi, u_lo)])
        w0 = np.concatenate([np.broadcast_to(self._w_low, (nbox, self.system.q)),
                             np.broadcast_to(self._w_up, (nbox, self.system.q))])
        dom_lo, dom_hi = self.domain
        outside = np.zeros(2 * nbox, dtype=bool)

        def observe(mn, mx):  # NaN fails both comparisons, so it counts as outside
            outside[:] |= ~(np.all(mn >= dom_lo, axis=1) & np.all(mx <= dom_hi, axis=1))

        xt = flow(self.system, x0, u0, w0, self.tau, self.steps, observe)
        low, up = xt[:nbox], xt[nbox:]
        lo = np.where(pos, low, up) - self.margin
        hi = np.where(pos, up, low) + self.margin
        bad = outside[:nbox] | outside[nbox:]
        if np.any(bad):
            self.out_of_domain += int(bad.sum())
            lo[bad], hi[bad] = -np.inf, np.inf
        return lo, hi


class TubeReach(MonotoneReach):
    """``RS^AG1`` integrating only a subsystem's states against a reach tube of the rest.

    For the plan cell ``σ^k``, the two corner trajectories of the *whole* system from
    ``σ^k`` under every input in ``U`` and disturbance in ``W`` bound every state at
    every time in ``[0, τ]`` (monotonicity); that tube is computed once per cell (one
    counted evaluation). A box of the subsystem is then evaluated by integrating only
    ``dims`` with ``f_dims`` (:meth:`System.restricted`), the other states it depends
    on held at the tube's ε-lower (resp. ε-upper) values for the ε-lower (upper) corner.
    Sound by the same comparison argument; at most as tight as :class:`MonotoneReach`
    because the tube lets the unobserved states see every input. Each evaluation costs
    ``O(|deps|)`` instead of ``O(n)``.

    dims: the subsystem's modelled states ``I_i``; u_lo, u_hi: bounds of ``U`` (p,).
    """

    def __init__(self, system, tau, w_lo, w_hi, signs, dims, u_lo, u_hi, steps=20, margin=1e-6, domain=None):
        super().__init__(system, tau, w_lo, w_hi, signs, steps, margin, domain)
        self.dims = np.asarray(dims, dtype=int)
        self.deps, self.rhs_dims = system.restricted(self.dims)
        self.others = np.setdiff1d(self.deps, self.dims)  # states taken from the tube
        self._pos_dims = np.searchsorted(self.deps, self.dims)
        self._pos_others = np.searchsorted(self.deps, self.others)
        self.u_lo, self.u_hi = np.asarray(u_lo, float), np.asarray(u_hi, float)
        self._tubes = {}

    def tube(self, cell_lo, cell_hi):
        """``(low, up)``: ε-lower/upper states ``(2 steps + 1, n)`` at every half step of ``[0, τ]``."""
        key = (np.asarray(cell_lo, float).tobytes(), np.asarray(cell_hi, float).tobytes())
        if key not in self._tubes:
            self.evaluations += 1
            pos, upos = self.eps > 0, self.delta > 0
            x = np.stack([np.where(pos, cell_lo, cell_hi), np.where(pos, cell_hi, cell_lo)]).astype(float)
            u = np.stack([np.where(upos, self.u_lo, self.u_hi), np.where(upos, self.u_hi, self.u_lo)])
            w = np.stack([self._w_low, self._w_up])
            nodes = [x]
            ok = [True]  # every RK4 stage state inside the checked domain

            def observe(mn, mx):
                ok[0] = ok[0] and bool(np.all(mn >= self.domain[0]) and np.all(mx <= self.domain[1]))

            if self.system.kind == "continuous":
                h = self.tau / (2 * self.steps)
                for _ in range(2 * self.steps):
                    x = flow(self.system, x, u, w, h, 1, observe)
                    nodes.append(x)
            nodes = np.stack(nodes)  # (T, 2, n)
            bad = not ok[0] or not np.all((nodes >= self.domain[0]) & (nodes <= self.domain[1]))  # NaN fails too
            self._tubes[key] = (nodes[:, 0], nodes[:, 1], bool(bad))
        return self._tubes[key]

    def _boxes(self, x_lo, x_hi, u_lo, u_hi, cell=None):
        if cell is None:
            raise ValueError("TubeReach needs the plan cell of the boxes")
        nbox = x_lo.shape[0]
        low, up, tube_bad = self.tube(cell.lo, cell.hi)
        self.evaluations += nbox
        if nbox == 0:
            return x_lo.copy(), x_hi.copy()
        pos, upos = self.eps > 0, self.delta > 0
        d = self.dims
        xi = np.concatenate([np.where(pos, x_lo, x_hi)[:, d], np.where(pos, x_hi, x_lo)[:, d]])
        u = np.concatenate([np.where(upos, u_lo, u_hi), np.where(upos, u_hi, u_lo)])
        w = np.concatenate([np.broadcast_to(self._w_low, (nbox, self.system.q)),
                            np.broadcast_to(self._w_up, (nbox, self.system.q))])
        # The tube's values of the other states, per row and node: (2 nbox, T, |others|).
        others = np.concatenate([np.broadcast_to(low[None, :, self.others], (nbox,) + low[:, self.others].shape),
                                 np.broadcast_to(up[None, :, self.others], (nbox,) + up[:, self.others].shape)])
        xd = np.zeros((2 * nbox, self.deps.size))
        bind = getattr(self.rhs_dims, "bind", None)  # u, w are held over the period
        g = bind(u, w) if bind is not None else (lambda xs: self.rhs_dims(xs, u, w))

        def f(x_dims, node):
            xd[:, self._pos_dims] = x_dims
            xd[:, self._pos_others] = others[:, node]
            return g(xd)

        if self.system.kind == "discrete":
            xt = f(xi, 0)
            mn = mx = xt
        else:
            h = self.tau / self.steps
            x = xi
            mn, mx = x.copy(), x.copy()
            for i in range(self.steps):
                k1 = f(x, 2 * i)
                x2 = x + (h / 2) * k1
                k2 = f(x2, 2 * i + 1)
                x3 = x + (h / 2) * k2
                k3 = f(x3, 2 * i + 1)
                x4 = x + h * k3
                k4 = f(x4, 2 * i + 2)
                x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
                for state in (x2, x3, x4, x):  # every stage and every step
                    np.minimum(mn, state, out=mn)
                    np.maximum(mx, state, out=mx)
            xt = x
        # NaN fails both comparisons, so it counts as outside.
        outside = ~(np.all(mn >= self.domain[0][d], axis=1) & np.all(mx <= self.domain[1][d], axis=1))
        lo = np.repeat(np.where(pos, low[-1], up[-1])[None], nbox, axis=0) - self.margin
        hi = np.repeat(np.where(pos, up[-1], low[-1])[None], nbox, axis=0) + self.margin
        lo[:, d] = np.where(pos[d], xt[:nbox], xt[nbox:]) - self.margin
        hi[:, d] = np.where(pos[d], xt[nbox:], xt[:nbox]) + self.margin
        bad = outside[:nbox] | outside[nbox:] | tube_bad
        if np.any(bad):
            self.out_of_domain += int(bad.sum())
            lo[bad], hi[bad] = -np.inf, np.inf
        return lo, hi
