"""Small models for tests whose answers can be derived by hand."""
import numpy as np

from agrefine.systems import System


def doubling():
    """Discrete time ``x+ = 2 x + u + w``: expanding, so coarse cells need splitting."""
    return System(rhs=lambda x, u, w: 2.0 * x + u + w, states=["x"], inputs=["u"], disturbances=["w"],
                  kind="discrete", signs={"states": [1], "inputs": [1], "disturbances": [1]})


def rotation():
    """Continuous ``dx/dt = (-y, x)``: not monotone for any orthant order."""
    def rhs(x, u, w):
        return np.stack([-x[:, 1] + u[:, 0], x[:, 0] + w[:, 0]], axis=1)
    return System(rhs=rhs, states=["x", "y"], inputs=["u"], disturbances=["w"])


def competitive():
    """``dx/dt = -x - y``, ``dy/dt = -x - y + u``: monotone for the order with signs (+1, -1)."""
    def rhs(x, u, w):
        return np.stack([-x[:, 0] - x[:, 1] + w[:, 0], -x[:, 0] - x[:, 1] + u[:, 0]], axis=1)
    return System(rhs=rhs, states=["x", "y"], inputs=["u"], disturbances=["w"])


def nan_model():
    """Returns NaN above x = 0.5: a broken user model."""
    return System(rhs=lambda x, u, w: np.where(x > 0.5, np.nan, x), states=["x"], inputs=["u"], disturbances=["w"])


def doubling_problem(plan, inputs=(-1.0, 0.0, 1.0), max_depth=4, w=(0.0, 0.0), search="exhaustive"):
    """The doubling map on X = [0, 4] with 4 unit cells, exact reach (margin 0)."""
    return {
        "name": "doubling",
        "system": {"model": "toy_models:doubling"},
        "sampling_period": 1,
        "state_space": {"lower": 0, "upper": 4, "cells": 4},
        "inputs": {"lower": -1, "upper": 1},
        "disturbances": {"lower": w[0], "upper": w[1]},
        "plan": [[c] for c in plan],
        "subsystems": [{"name": "A", "controlled": ["x"], "inputs": ["u"], "input_values": [list(inputs)]}],
        "reach": {"margin": 0.0},
        "refinement": {"max_depth": max_depth, "input_search": search},
    }


def square_map():
    """Discrete ``x+ = (x - 0.65)^2 + u``: decreasing in x below 0.65, so not monotone."""
    return System(rhs=lambda x, u, w: (x - 0.65) ** 2 + u + w, states=["x"], inputs=["u"], disturbances=["w"],
                  kind="discrete", signs={"states": [1], "inputs": [1], "disturbances": [1]})


def zero_sign_decay():
    """``dx/dt = -x + u + w`` declaring a disturbance sign 0 (invalid: signs are ±1)."""
    return System(rhs=lambda x, u, w: -x + u + w, states=["x"], inputs=["u"], disturbances=["w"],
                  signs={"states": [1], "inputs": [1], "disturbances": [0]})


def decay():
    """``dx/dt = -x + u``."""
    return System(rhs=lambda x, u, w: -x + u + 0 * w, states=["x"], inputs=["u"], disturbances=["w"])


def shift():
    """Discrete time ``x+ = x + u + w``: moves at most ``max u + max w`` per period."""
    return System(rhs=lambda x, u, w: x + u + w, states=["x"], inputs=["u"], disturbances=["w"],
                  kind="discrete", signs={"states": [1], "inputs": [1], "disturbances": [1]})


def shift2():
    """``(x, y)+ = (x + u + w_x, y + v + w_y)``: two independent :func:`shift` maps."""
    return System(rhs=lambda x, u, w: x + u + w, states=["x", "y"], inputs=["u", "v"], disturbances=["wx", "wy"],
                  kind="discrete", signs={"states": [1, 1], "inputs": [1, 1], "disturbances": [1, 1]})


def decay_restricting_to_a_tuple():
    """:func:`decay` whose ``restrict`` returns a tuple, not a Restriction: a broken user model."""
    return System(rhs=lambda x, u, w: -x + u + 0 * w, states=["x"], inputs=["u"], disturbances=["w"],
                  restrict=lambda dims: (dims, None))


def fast_chain(n=6, rate=10.0):
    """``dx_i/dt = -rate x_i + 0.1 x_{i-1} + u_i``: a cooperative chain that declares its coupling (``restrict``),
    fast enough that few RK4 steps per second break the order of states."""
    import numpy as np

    from agrefine.systems import Restriction

    def rhs(x, u, w):
        out = -rate * x + u + 0 * w
        out[:, 1:] += 0.1 * x[:, :-1]
        return out

    def restrict(dims):
        dims = np.asarray(dims)
        deps = np.union1d(dims, np.clip(dims - 1, 0, None))
        return Restriction(deps=deps, rhs=lambda xd, u, w: rhs(_spread(xd, deps, n), u, w)[:, dims])

    return System(rhs=rhs, states=[f"x{i}" for i in range(n)], inputs=[f"u{i}" for i in range(n)],
                  disturbances=["w"], restrict=restrict)


def _spread(xd, deps, n):
    import numpy as np

    x = np.zeros((xd.shape[0], n))
    x[:, deps] = xd
    return x


def input_scaled_decay():
    """``dx0/dt = -10 (1 - u0) x0 + 0.1 x1``, ``dx1/dt = -x1``, declaring its coupling: at ``u0 = 1`` (a bound of
    ``U``) ``x0`` moves no row, so a pattern found there would miss ``∂f_0/∂x_0 = -10`` (10 RK4 steps per second)."""
    import numpy as np

    from agrefine.systems import Restriction

    def rhs(x, u, w):
        return np.stack([-10.0 * (1.0 - u[:, 0]) * x[:, 0] + 0.1 * x[:, 1] + 0 * w[:, 0], -x[:, 1]], axis=1)

    def restrict(dims):
        return Restriction(deps=np.arange(2), rhs=lambda xd, u, w: rhs(xd, u, w)[:, np.asarray(dims)])

    return System(rhs=rhs, states=["x0", "x1"], inputs=["u0"], disturbances=["w"], restrict=restrict)
