"""Thermal model of a building with underfloor air distribution (Meyer & Dimarogonas, Sec. 6).

Room ``i`` (temperature ``T_i`` in °C) follows

    dT_i/dt = Σ_j a_ij (T_j - T_i) + a_u (T_u - T_i) + a_c (T_c - T_i) + e_i a_o (T_o - T_i)
              + b (T_i - T_u) Σ_k B_ik u_k + c ((T_b + 273.15)^4 - (T_i + 273.15)^4)

with neighbours ``j`` through doors or walls, ``e_i`` exterior walls, ventilation
``u_k ∈ [-1, 0]`` (cooling) mixed by ``B`` and disturbances
``w = (T_u, T_c, T_o, T_b)``: underfloor, ceiling, outside and body temperature.
Time is in seconds. The layout is data (see ``config/building8.yaml``), so a
building of any size is one problem file away.

One numpy formula (:func:`_slope`) is the model: ``rhs``, its ``bind`` (the input and disturbance
terms held) and its restriction to a subset of rooms (``restrict``) evaluate it. The model's ``flow``
integrates one sampling period in compiled code (``_rk4.c``, built by ``sim/setup.py`` as an optional
extension; :func:`agrefine.systems.flow` uses it), the restriction's likewise. Where it is not built, or
with ``AGREFINE_NO_KERNEL=1`` set when the model is made, ``System.flow`` is ``None`` and numpy
integrates (``bind``).
"""
from __future__ import annotations

import numpy as np

from agrefine.env import env_flag
from agrefine.systems import FlowResult, Restriction, System

__all__ = ["building", "coupling_matrix"]

KELVIN = 273.15


def _coupling_entries(rooms, doors, walls, a_door, a_wall) -> dict:
    """``{(i, j): a_ij}`` of the symmetric conduction matrix from door and wall lists of room-name pairs."""
    index = {r: i for i, r in enumerate(rooms)}
    entries = {}
    for pairs, coef, label in ((doors, a_door, "doors"), (walls, a_wall, "walls")):
        for pair in pairs:
            if len(pair) != 2:
                raise ValueError(f"{label}: {pair!r} is not a pair of rooms")
            try:
                i, j = index[pair[0]], index[pair[1]]
            except KeyError as exc:
                raise ValueError(f"{label}: unknown room {exc.args[0]!r} in {pair!r}") from None
            if i == j or entries.get((i, j), 0.0):
                raise ValueError(f"{label}: pair {pair!r} repeats a room or an earlier pair")
            entries[i, j] = entries[j, i] = float(coef)
    return entries


def coupling_matrix(rooms, doors, walls, a_door, a_wall):
    """Symmetric ``(n, n)`` conduction matrix from door and wall lists of room-name pairs."""
    return _dense(_coupling_entries(rooms, doors, walls, a_door, a_wall), len(rooms))


def _dense(entries, n):
    """The ``(n, n)`` array of ``{(i, j): value}``."""
    m = np.zeros((n, n))
    for (i, j), v in entries.items():
        m[i, j] = v
    return m


def _sparse(entries, n):
    """The CSR ``(n, n)`` matrix of ``{(i, j): value}``, sorted indices, no stored zeros (``csr_matrix`` of the
    dense matrix)."""
    from scipy.sparse import csr_matrix

    keys = [k for k, v in entries.items() if v != 0.0]
    rows = np.array([i for i, _ in keys], dtype=np.int64)
    cols = np.array([j for _, j in keys], dtype=np.int64)
    m = csr_matrix((np.array([entries[k] for k in keys], dtype=float), (rows, cols)), shape=(n, n))
    m.sort_indices()
    return m


def _rows(m, dims):
    """Rows ``dims`` of ``m`` (dense or CSR) as a dense ``(|dims|, n)`` array."""
    return m[dims].toarray() if hasattr(m, "toarray") else m[dims]


def _kernel():
    """The compiled RK4 module (``_rk4.c``), or ``None``: not built, or ``AGREFINE_NO_KERNEL=1`` (numpy)."""
    if env_flag("AGREFINE_NO_KERNEL"):
        return None
    try:
        from agrefine_sim import _rk4
    except ImportError:
        return None
    return _rk4


def _slope(conduction, x, held, c):
    """The model's right-hand side from its conduction term: ``conduction + const + (vent (x - tu)) scale
    + c (tb4 - (x + 273.15)^4)``, in that order, for the rooms' states ``x`` ``(N, k)``, their conduction
    ``conduction`` ``(N, k)`` (a fresh array: the result is written into it) and the terms the input and
    the disturbance fix, ``held = (const (N, k), vent (N, k), scale, tu (N, 1), tb4 (N, 1) or a float)``.
    The one formula of the full model (:func:`building`'s ``rhs`` and ``bind``), of its restriction to a
    subset of rooms and of ``_rk4.c``'s ``slope``."""
    const, vent, scale, tu, tb4 = held
    out = conduction
    out += const
    v = np.subtract(x, tu)  # one temporary, reused: each product keeps its operands' order
    np.multiply(vent, v, out=v)
    v *= scale
    out += v
    y = np.add(x, KELVIN, out=v)
    y *= y
    y *= y
    np.subtract(tb4, y, out=y)
    np.multiply(c, y, out=y)
    out += y
    return out


def _csr(m, pad=False):
    """``(indptr (n+1,), indices (nnz,), data (nnz,))`` of the matrix ``m``'s nonzeros, row by row (int64,
    int64, float64): scipy's ``csr_matrix(m)`` arrays, in the same order. ``pad``: every row filled up
    to the longest with entries ``(column n, 0.0)`` after its own (``_rk4.c`` reads them as ``+= 0.0``,
    which keeps its inner loop's branch predictable), unless that would double the entries."""
    if hasattr(m, "tocsr"):  # a CSR matrix of sorted indices without stored zeros (_sparse): its own arrays
        m = m.tocsr()
        count = np.diff(m.indptr)
        rows = np.repeat(np.arange(m.shape[0]), count)
        cols, data = m.indices.astype(np.int64), np.ascontiguousarray(m.data, dtype=float)
    else:
        rows, cols = np.nonzero(m)
        count = np.bincount(rows, minlength=m.shape[0])
        data = np.ascontiguousarray(m[rows, cols], dtype=float)
    width = int(count.max(initial=0))
    if pad and 0 < width * m.shape[0] <= 2 * rows.size:
        cell = np.full((m.shape[0], width), m.shape[1], dtype=np.int64)
        value = np.zeros((m.shape[0], width))
        filled = np.arange(width) < count[:, None]  # row-major: the nonzeros in their order
        cell[filled], value[filled] = cols, data
        return np.arange(0, cell.size + 1, width, dtype=np.int64), cell.ravel(), value.ravel()
    indptr = np.zeros(m.shape[0] + 1, dtype=np.int64)
    np.cumsum(count, out=indptr[1:])
    return indptr, cols.astype(np.int64), data


def building(rooms, doors, walls, exterior_walls, ventilation=None, a_door=3e-5, a_wall=1e-5,
             a_floor=1e-5, a_ceiling=1e-5, a_outside=1e-5, b=2e-4, c=1e-13, valid_above=16.0):
    """Build the :class:`~agrefine.systems.System` of a building.

    rooms:          room names; state ``T<name>`` and input ``u<name>`` per room.
    doors, walls:   lists of ``[room, room]`` pairs (coefficients ``a_door``, ``a_wall``, 1/s).
    exterior_walls: ``{room: count}`` (missing rooms: 0).
    ventilation:    ``{room: {room: share}}`` overrides of the mixing matrix ``B``
                    (default identity), e.g. ``{6: {6: 0.75, 8: 0.25}}``.
    valid_above:    lowest room temperature (°C) for which the model is declared
                    monotone: ``∂f_i/∂u_k = b (T_i - T_u) B_ik ≥ 0`` needs ``T_i ≥ T_u``,
                    so use the warmest underfloor temperature.

    ``System.params["coupling"]`` (``a``) and ``["mix"]`` (``B``) are ``(n, n)`` arrays up to 32 rooms and
    scipy CSR matrices above (never formed dense: 800 MB each at 10 000 rooms).
    """
    rooms = list(rooms)
    n = len(rooms)
    index = {r: i for i, r in enumerate(rooms)}
    coupling = _coupling_entries(rooms, doors, walls, a_door, a_wall)
    ext = np.zeros(n)
    for room, count in (exterior_walls or {}).items():
        if room not in index:
            raise ValueError(f"exterior_walls: unknown room {room!r}")
        ext[index[room]] = float(count)
    shares_of = {i: {i: 1.0} for i in range(n)}  # B: the identity, but the ventilated rooms' rows
    for room, shares in (ventilation or {}).items():
        if room not in index:
            raise ValueError(f"ventilation: unknown room {room!r}")
        row = {}
        for src, share in shares.items():
            if src not in index:
                raise ValueError(f"ventilation of room {room!r}: unknown input room {src!r}")
            row[index[src]] = float(share)
        shares_of[index[room]] = row
    ext_a = a_outside * ext
    leak = a_floor + a_ceiling + ext_a  # (n,) total exchange with the plenums and outside
    # Large buildings (n > 32) keep the conduction a and the mixing B sparse, never as n x n arrays, and
    # integrate sparsely: O(n) per state instead of O(n^2). Every value is the dense model's, bit for bit:
    # a row's degree is the sum numpy forms over the dense row (its pairwise order), a_ii - v is 0 - v.
    mix_entries = {(i, j): v for i, row in shares_of.items() for j, v in row.items()}
    if n > 32:
        a, mix = _sparse(coupling, n), _sparse(mix_entries, n)
        degree, dense_row = np.empty(n), np.zeros(n)
        for i in range(n):
            lo, hi = a.indptr[i], a.indptr[i + 1]
            dense_row[a.indices[lo:hi]] = a.data[lo:hi]
            degree[i] = dense_row.sum()
            dense_row[a.indices[lo:hi]] = 0.0
        linear = _sparse({**coupling, **{(i, i): 0.0 - (degree[i] + leak[i]) for i in range(n)}}, n)

        def linear_part(x):  # C order, as the other terms: mixed layouts make every later ufunc strided
            return np.ascontiguousarray((linear @ x.T).T)

        def mixed(u):
            return np.ascontiguousarray((mix @ u.T).T)
    else:
        a, mix = _dense(coupling, n), _dense(mix_entries, n)
        degree = a.sum(axis=1)
        linear = a - np.diag(degree + leak)  # conduction and the -x part of the leaks
        linear_t, mix_t = np.ascontiguousarray(linear.T), np.ascontiguousarray(mix.T)

        def linear_part(x):
            return x @ linear_t

        def mixed(u):
            return u @ mix_t

    w_map = np.zeros((4, n))  # the plenum and outside temperatures enter linearly
    w_map[0], w_map[1], w_map[2] = a_floor, a_ceiling, ext_a

    def held_w(w):
        """The disturbance terms of ``w`` ``(N, 4)``: ``w @ w_map`` ``(N, n)``, ``T_u`` and ``(T_b + 273.15)^4``
        ``(N, 1)``."""
        tb = w[:, 3:4] + KELVIN
        tb *= tb
        tb *= tb
        return w @ w_map, w[:, 0:1], tb

    def held(u, w):
        """:func:`_slope`'s held terms of the full model for ``u`` ``(N, p)``, ``w`` ``(N, 4)``."""
        w_term, tu, tb = held_w(w)
        return w_term, mixed(u), b, tu, tb

    def rhs(x, u, w):
        return _slope(linear_part(x), x, held(u, w), c)

    def bind(u, w):
        """``g(x)`` = ``rhs(x, u, w)`` for fixed ``u`` ``(N, p)``, ``w`` ``(N, 4)``: the held terms once."""
        terms = held(u, w)
        return lambda x: _slope(linear_part(x), x, terms, c)

    kernel = _kernel()
    flow = None
    if kernel is not None:
        l_indptr, l_indices, l_data = _csr(linear, pad=True)
        m_indptr, m_indices, m_data = _csr(mix)
        compiled = kernel.Model(l_indptr=l_indptr, l_indices=l_indices, l_data=l_data, m_indptr=m_indptr,
                                m_indices=m_indices, m_data=m_data, inputs=n, b=b, c=c)
        held_terms = {}  # (shape, bytes of w) -> held_w(w), C-contiguous: the kernel's read-only inputs

        def flow(x, u, w, duration, steps):
            """:func:`agrefine.systems.rk4` of ``bind(u, w)`` from ``x`` ``(N, n)`` over ``duration`` s in
            ``steps`` steps, compiled (``_rk4.c``): a :class:`~agrefine.systems.FlowResult` of ``(N, n)``
            arrays. The same operations in the same order, except the products ``x @ L.T`` (conduction)
            and ``u @ mix.T`` of a dense model (n ≤ 32), which numpy leaves to BLAS: sums over the nonzeros in
            column order here, as scipy's sparse products of the large model."""
            w = np.asarray(w, dtype=float)
            key = w.shape, w.tobytes()  # the reach operators pass the same few w again and again
            terms = held_terms.get(key)
            if terms is None:
                terms = tuple(np.ascontiguousarray(t) for t in held_w(w))
                if len(held_terms) >= 64:
                    held_terms.clear()
                held_terms[key] = terms
            x = np.ascontiguousarray(x, dtype=float)
            u = np.ascontiguousarray(u, dtype=float)
            rows = terms[1].shape[0]
            if x.shape != (rows, n) or u.shape != (rows, n):
                raise ValueError(f"building flow: x {x.shape}, u {u.shape} for {n} rooms and {rows} rows of w")
            buf = np.empty((3, rows, n))
            out, lo, hi = buf[0], buf[1], buf[2]  # (unpacking the array itself iterates it: ~3x slower)
            least, greatest = kernel.flow(compiled, x, u, *terms, duration / steps, steps, out, lo, hi)
            return FlowResult(out, lo, hi, least, greatest)

    def restrict(dims):
        """``f`` of the rooms ``dims`` from those rooms and their neighbours only (a
        :class:`~agrefine.systems.Restriction` with ``bind`` and, where the kernel is built, ``flow``)."""
        dims = np.asarray(dims, dtype=int)
        a_rows, mix_rows = _rows(a, dims), _rows(mix, dims)
        deps = np.union1d(dims, np.flatnonzero(a_rows.any(axis=0)))
        pos = np.searchsorted(deps, dims)
        linear_d = a_rows[:, deps].T.copy()  # (|deps|, |dims|): conduction ...
        linear_d[pos, np.arange(dims.size)] -= degree[dims] + leak[dims]  # ... and the -x part of the leaks
        w_map_d = w_map[:3, dims]
        cols = np.flatnonzero(mix_rows.any(axis=0))
        mix_d = mix_rows[:, cols].T.copy()

        def held_d(u, w):
            """:func:`_slope`'s held terms of the rooms ``dims``: the occupants' term ``c (T_b + 273.15)^4``
            is in ``const`` and ``b`` in ``vent`` (so ``scale`` 1 and ``tb4`` -0: ``c (-0 - y)`` is
            ``-(c y)`` exactly)."""
            tb = w[:, 3:4] + KELVIN
            tb *= tb
            tb *= tb
            return w[:, :3] @ w_map_d + c * tb, b * (u[:, cols] @ mix_d), 1.0, w[:, 0:1], -0.0

        def bind_d(u, w):
            terms = held_d(u, w)
            return lambda xd: _slope(xd @ linear_d, xd[:, pos], terms, c)

        def rhs_d(xd, u, w):
            return bind_d(u, w)(xd)

        flow_d = None
        if kernel is not None:
            others = np.setdiff1d(deps, dims)
            ld_indptr, ld_indices, ld_data = _csr(linear_d.T, pad=True)
            compiled_d = kernel.Restricted(pos=pos.astype(np.int64),
                                           pos_others=np.searchsorted(deps, others).astype(np.int64),
                                           l_indptr=ld_indptr, l_indices=ld_indices, l_data=ld_data, c=c)

            def flow_d(x, others_nodes, u, w, duration, steps):
                """:func:`agrefine.systems.rk4` of ``x`` ``(N, |dims|)`` under ``bind_d(u, w)``, the other
                states ``deps \\ dims`` (ascending) at every half-step node taken from ``others_nodes``
                ``(N, 2 steps + 1, |deps| - |dims|)``, compiled: a :class:`~agrefine.systems.FlowResult` of
                ``(N, |dims|)`` arrays, as ``flow`` (here the BLAS product is ``xd @ linear_d``)."""
                const, vent, _, tu, _ = held_d(u, np.asarray(w, dtype=float))
                x = np.ascontiguousarray(x, dtype=float)
                others_nodes = np.ascontiguousarray(others_nodes, dtype=float)
                rows = tu.shape[0]
                if x.shape != (rows, dims.size) or others_nodes.shape != (rows, 2 * steps + 1, others.size):
                    raise ValueError(f"building flow_d: x {x.shape}, others {others_nodes.shape} for {dims.size} "
                                     f"rooms, {others.size} others, {steps} steps and {rows} rows of w")
                out, lo, hi = np.empty_like(x), np.empty_like(x), np.empty_like(x)
                least, greatest = kernel.flow_dims(compiled_d, x, others_nodes, np.ascontiguousarray(const),
                                                   np.ascontiguousarray(vent), np.ascontiguousarray(tu),
                                                   duration / steps, steps, out, lo, hi)
                return FlowResult(out, lo, hi, least, greatest)

        return Restriction(deps=deps, rhs=rhs_d, bind=bind_d, flow=flow_d)

    return System(
        rhs=rhs,
        states=[f"T{r}" for r in rooms],
        inputs=[f"u{r}" for r in rooms],
        disturbances=["T_u", "T_c", "T_o", "T_b"],
        kind="continuous",
        # Cooperative: every off-diagonal ∂f/∂T ≥ 0, ∂f/∂u ≥ 0 above T_u, ∂f/∂w ≥ 0 for u ≤ 0.
        signs={"states": [1] * n, "inputs": [1] * n, "disturbances": [1, 1, 1, 1]},
        domain=(np.full(n, float(valid_above)), np.full(n, np.inf)),
        description=f"{n}-room building, underfloor air distribution",
        params={"coupling": a, "mix": mix, "exterior_walls": ext,
                "legend": {"T_u": "underfloor air", "T_c": "ceiling", "T_o": "outside", "T_b": "occupants' bodies"}},
        bind=bind,
        flow=flow,
        restrict=restrict,
        units=["°C"] * n,
        input_units=["1"] * n,  # ventilation: a fraction of the full flow, -1 (full cooling) to 0
        disturbance_units=["°C"] * 4,
        state_kinds=["temperature"] * n,
    )
