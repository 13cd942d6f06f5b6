"""Jacobian bounds of the building model (:mod:`agrefine_sim.building`) over boxes.

For the mixed-monotone and growth-bound reach methods. With ``s_i = Σ_k B_ik u_k``:

    ∂f_i/∂T_j = a_ij (j ≠ i),  ∂f_i/∂T_i = -(Σ_j a_ij + a_u + a_c + e_i a_o) + b s_i - 4c (T_i + 273.15)^3
    ∂f_i/∂u_k = b (T_i - T_u) B_ik,   ∂f_i/∂w = (a_u - b s_i, a_c, e_i a_o, 4c (T_b + 273.15)^3)

each bounded over the box by its monotone dependence on ``u``, ``T_i``, ``T_u``, ``T_b``.
Kept beside the model (not in it) so the model file, and the problem hash, are unchanged.
"""
from __future__ import annotations

import inspect

import numpy as np

from .building import KELVIN, building

__all__ = ["building_jacobian_bounds"]


def building_jacobian_bounds(params: dict):
    """The bound callable ``(x_lo, x_hi, u_lo, u_hi, w_lo, w_hi) -> 6 arrays`` for ``building(**params)``.

    params: the problem file's ``system.params`` (defaults as in :func:`~agrefine_sim.building.building`).
    """
    defaults = {k: v.default for k, v in inspect.signature(building).parameters.items()
                if v.default is not inspect.Parameter.empty}
    prm = {**defaults, **params}
    system = building(**params)
    rooms = list(prm["rooms"])
    # The model's own conduction and mixing matrices (CSR above 32 rooms), dense here.
    a, mix = (m.toarray() if hasattr(m, "toarray") else m for m in (system.params["coupling"], system.params["mix"]))
    ext = system.params["exterior_walls"]
    b, c = float(prm["b"]), float(prm["c"])
    a_u, a_c, a_o = float(prm["a_floor"]), float(prm["a_ceiling"]), float(prm["a_outside"])
    n = len(rooms)
    base = a - np.diag(a.sum(axis=1) + a_u + a_c + a_o * ext)
    diag = np.arange(n)

    def bounds(x_lo, x_hi, u_lo, u_hi, w_lo, w_hi):
        nbox = x_lo.shape[0]
        s_lo, s_hi = u_lo @ mix.T, u_hi @ mix.T  # B ≥ 0: s is monotone in u
        rad_lo, rad_hi = -4 * c * (x_hi + KELVIN) ** 3, -4 * c * (x_lo + KELVIN) ** 3
        jx_lo = np.repeat(base[None], nbox, axis=0)
        jx_hi = jx_lo.copy()
        jx_lo[:, diag, diag] += b * s_lo + rad_lo
        jx_hi[:, diag, diag] += b * s_hi + rad_hi
        d_lo, d_hi = x_lo - w_hi[:, 0:1], x_hi - w_lo[:, 0:1]  # T_i - T_u
        ju_lo = b * np.minimum(d_lo[:, :, None] * mix[None], d_hi[:, :, None] * mix[None])
        ju_hi = b * np.maximum(d_lo[:, :, None] * mix[None], d_hi[:, :, None] * mix[None])
        jw_lo, jw_hi = np.zeros((nbox, n, 4)), np.zeros((nbox, n, 4))
        jw_lo[:, :, 0], jw_hi[:, :, 0] = a_u - b * s_hi, a_u - b * s_lo
        jw_lo[:, :, 1] = jw_hi[:, :, 1] = a_c
        jw_lo[:, :, 2] = jw_hi[:, :, 2] = a_o * ext
        jw_lo[:, :, 3] = 4 * c * (w_lo[:, 3:4] + KELVIN) ** 3
        jw_hi[:, :, 3] = 4 * c * (w_hi[:, 3:4] + KELVIN) ** 3
        return jx_lo, jx_hi, ju_lo, ju_hi, jw_lo, jw_hi

    return bounds
