"""Problems whose reach sets would be unsound are rejected before any reach set is computed."""
import copy
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from agrefine.certify import certify_controller
from agrefine.controller import LocalController
from agrefine.errors import ControllerFileError, OutsideGuarantee, ProblemError
from agrefine.reach.checks import check_model
from agrefine.problem import problem_from_dict
from agrefine.wire import controller_document

ROOT = Path(__file__).resolve().parents[2]


def scalar(model, plan, boundaries, tau=1.0, **reach):
    return problem_from_dict({
        "system": {"model": f"toy_models:{model}"}, "sampling_period": tau,
        "state_space": {"boundaries": [boundaries]}, "inputs": {"lower": -1, "upper": 1},
        "disturbances": {"lower": 0, "upper": 0.2}, "plan": [[c] for c in plan],
        "subsystems": [{"name": "A", "controlled": ["x"], "inputs": ["u"], "input_values": 9}],
        "reach": reach or None})


def test_a_model_declaring_its_coupling_gets_the_steps_it_needs_from_grouped_differences():
    """The order-of-states bound h·max|∂f_i/∂x_i| ≤ 1 read from columns differenced in groups (the chain's six
    states in two groups): rate 10 over τ = 1 s needs about 10 RK4 steps, not 5."""
    from toy_models import fast_chain

    from agrefine.reach.checks import column_derivatives

    chain = fast_chain()
    rng = np.random.default_rng(3)
    args = [rng.random((20, 6)), rng.random((20, 6)), rng.random((20, 1))]
    h = np.full(6, 1e-6)
    grouped = sorted((j, np.arange(6)[rows].tolist(), d.tolist())
                     for j, rows, d in column_derivatives(chain, args, 0, h, "here"))
    one_by_one = dataclasses.replace(chain, restrict=None)
    alone = [(j, d.tolist()) for j, _, d in column_derivatives(one_by_one, args, 0, h, "here")]
    calls = []
    counted = dataclasses.replace(chain, rhs=lambda x, u, w: calls.append(1) or chain.rhs(x, u, w))
    list(column_derivatives(counted, args, 0, h, "here"))
    assert len(calls) == 2 + 2 * 2  # the pattern at two points (one call each way), then two groups
    for (j, rows, d), (j2, full) in zip(grouped, alone):  # each column's rows: the bits of it alone
        assert j == j2 and all(r[rows.index(i)] == f[i] if i in rows else f[i] == 0 for r, f in zip(d, full)
                               for i in range(6))
    states, inputs = [f"x{i}" for i in range(6)], [f"u{i}" for i in range(6)]
    raw = {"system": {"model": "toy_models:fast_chain"}, "sampling_period": 1.0,
           "state_space": {"lower": 0, "upper": 1, "cells": 1}, "inputs": {"lower": 0, "upper": 1},
           "disturbances": {"lower": 0, "upper": 0}, "plan": {"cycle": [{s: [0, 1] for s in states}]},
           "subsystems": [{"name": "A", "controlled": states, "inputs": inputs, "input_values": 2}],
           "reach": {"rk4_steps": 5, "margin": 1.0}, "refinement": {"max_depth": 1}}
    with pytest.raises(ProblemError, match=r"rk4_steps 5 gives h·max\|∂f_i/∂x_i\| = 2 > 1; use at least"):
        check_model(problem_from_dict(raw))


def test_a_state_whose_own_derivative_vanishes_at_the_bounds_of_u_still_bounds_the_steps():
    """The integration check's first samples sit at U's bounds, where u0 = 1 makes x0 move no row: its pattern is
    found at random samples, so -10 (1 - u0) x0 still asks for about 10 steps."""
    states = ["x0", "x1"]
    raw = {"system": {"model": "toy_models:input_scaled_decay"}, "sampling_period": 1.0,
           "state_space": {"lower": 1, "upper": 2, "cells": 1}, "inputs": {"lower": 0, "upper": 1},
           "disturbances": {"lower": 0, "upper": 0}, "plan": {"cycle": [{s: [1, 2] for s in states}]},
           "subsystems": [{"name": "A", "controlled": states, "inputs": ["u0"], "input_values": 2}],
           "reach": {"rk4_steps": 5, "margin": 1.0}, "refinement": {"max_depth": 1}}
    with pytest.raises(ProblemError, match=r"rk4_steps 5 gives h·max\|∂f_i/∂x_i\| = \d"):
        check_model(problem_from_dict(raw))


def test_discrete_map_decreasing_in_its_own_state_is_rejected():
    prob = scalar("square_map", [[0.3, 1.0], [0.1, 0.2]], [0.1, 0.2, 0.3, 1.0], margin=0.0)
    with pytest.raises(ProblemError, match="∂F_1/∂x_1 is negative"):
        check_model(prob)


def test_declared_sign_zero_is_rejected():
    prob = scalar("zero_sign_decay", [[0.4, 1.0], [0.0, 0.4]], [0.0, 0.4, 1.0])
    with pytest.raises(ProblemError, match="must be \\+1 or -1"):
        check_model(prob)


def test_too_few_rk4_steps_for_the_margin_are_rejected():
    prob = scalar("decay", [[0.0, 1.0], [-0.626, 0.0]], [-0.626, 0.0, 1.0], rk4_steps=1, margin=1e-6)
    with pytest.raises(ProblemError, match="rk4_steps 1 is too few"):
        check_model(prob)
    prob = scalar("decay", [[0.0, 1.0], [-0.626, 0.0]], [-0.626, 0.0, 1.0], rk4_steps=20, margin=1e-5)
    check_model(prob)  # enough steps: accepted


def test_sign_structure_is_checked_where_reach_sets_may_go():
    """With the underfloor up to 19 °C, ∂f/∂u = b (T - T_u) < 0 for rooms at 16–19 °C, which the
    reach sets may visit: the declared cooperative structure is rejected."""
    raw = copy.deepcopy(yaml.safe_load((ROOT / "config" / "building8.yaml").read_text()))
    raw["disturbances"]["upper"][0] = 19
    with pytest.raises(ProblemError, match="violate monotonicity|not monotone"):
        check_model(problem_from_dict(raw))


def test_certify_rejects_a_file_with_another_plan(solved8, building8):
    doc = copy.deepcopy(controller_document(solved8["results"][0]))
    doc["plan"][-1][0] = [24.0, 26.0]
    assert "plan differs" in certify_controller(building8, LocalController(doc)).failures[0]


def test_controller_files_with_misshapen_entries_are_rejected(solved8):
    doc = copy.deepcopy(controller_document(solved8["results"][1]))
    doc["steps"][0]["symbols"][0]["box"] = doc["steps"][0]["symbols"][0]["box"][:1]
    with pytest.raises(ControllerFileError, match="box is not 2"):
        LocalController(doc)
    doc = copy.deepcopy(controller_document(solved8["results"][1]))
    valid = next(s for s in doc["steps"][0]["symbols"] if s["input"] is not None)
    valid["input"] = valid["input"] + [0.0]
    with pytest.raises(ControllerFileError, match="input has 3 values"):
        LocalController(json.loads(json.dumps(doc)))


def test_runtime_controller_rejects_steps_outside_the_plan(solved8):
    with pytest.raises(OutsideGuarantee, match="no control step -1"):
        solved8["composed"].input(np.full(8, 29.0), -1)
