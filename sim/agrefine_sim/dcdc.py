"""The DC-DC boost converter: two switching modes, affine dynamics in each (Girard; SCOTS' ``dcdc`` example).

State ``x = (i_l, v_c)``: the inductor current (A) and the capacitor voltage (V); input: the switch
``mode`` ∈ {1, 2} (a finite input, ``System.finite_inputs``); no disturbance. In mode ``s``,
``dx/dt = A_s x + b`` with ``b = (v_s / x_l, 0)`` and

    A_1 = [[-r_l / x_l, 0], [0, -1 / (x_c (r_o + r_c))]]
    A_2 = [[-(r_l + r_o r_c / (r_o + r_c)) / x_l, -r_o / (5 x_l (r_o + r_c))],
           [5 r_o / (x_c (r_o + r_c)), -1 / (x_c (r_o + r_c))]]

(the factor 5 is SCOTS' scaling of the voltage). The reach methods see the mode on the interval ``[1, 2]``
of ``U``: between the two values ``rhs`` is the convex combination ``(2 - u) f_1 + (u - 1) f_2``, which holds
every switching between the modes within a period, so a reach set over a range of modes stays sound; the
problem's input grid holds the two modes only. ``System.affine`` gives ``A(u)`` and ``b`` for the exact
``linear`` reach method (:mod:`agrefine.reach.linear`).
"""
from __future__ import annotations

import numpy as np

from agrefine.systems import System

__all__ = ["dcdc", "dcdc_matrices"]


def dcdc_matrices(xc=70.0, xl=3.0, rc=0.005, rl=0.05, ro=1.0, vs=1.0):
    """``(A_1, A_2, b)`` of the two modes (``(2, 2)``, ``(2, 2)``, ``(2,)``)."""
    a1 = np.array([[-rl / xl, 0.0], [0.0, -1.0 / (xc * (ro + rc))]])
    a2 = np.array([[-(rl + ro * rc / (ro + rc)) / xl, -ro / (5.0 * xl * (ro + rc))],
                   [5.0 * ro / (xc * (ro + rc)), -1.0 / (xc * (ro + rc))]])
    return a1, a2, np.array([vs / xl, 0.0])


def dcdc(xc=70.0, xl=3.0, rc=0.005, rl=0.05, ro=1.0, vs=1.0):
    """The :class:`~agrefine.systems.System` of the boost converter (parameters as in SCOTS' example)."""
    a1, a2, b = dcdc_matrices(xc, xl, rc, rl, ro, vs)
    a1_t, a2_t = a1.T.copy(), a2.T.copy()

    def rhs(x, u, w):
        s = u[:, :1] - 1.0  # 0 in mode 1, 1 in mode 2 (between: the convex combination)
        return (1.0 - s) * (x @ a1_t) + s * (x @ a2_t) + b

    def affine(u):
        s = float(u[0]) - 1.0
        return (1.0 - s) * a1 + s * a2, b.copy(), np.zeros((2, 0))

    return System(
        rhs=rhs, states=["i_l", "v_c"], inputs=["mode"], disturbances=[], kind="continuous",
        description="DC-DC boost converter, two modes",
        params={"A1": a1, "A2": a2, "b": b},
        affine=affine, finite_inputs={"mode": (1, 2)},
        units=["A", "V"], input_units=[""], disturbance_units=[],
    )
