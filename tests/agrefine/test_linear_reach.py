"""The linear reach method (exact hull of an affine image), finite input sets, and the DC-DC converter's
invariance (config/dcdc.yaml): sound against sampled trajectories, no mode invented, certified, closed loop."""
import dataclasses

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp

from agrefine.certify import certify_controller
from agrefine.closed_loop import closed_loop
from agrefine.controller import LocalController
from agrefine.errors import ProblemError
from agrefine.obligations import make_reach
from agrefine.problem import problem_from_dict
from agrefine.reach import make_method, reach_method
from agrefine.reach.linear import affine_flow
from agrefine.solve import solve_problem
from agrefine_sim.dcdc import dcdc_matrices

CONFIG = Path(__file__).resolve().parents[2] / "config"


def _raw():
    return yaml.safe_load((CONFIG / "dcdc.yaml").read_text())


@pytest.fixture(scope="module")
def problem():
    raw = _raw()
    raw["refinement"]["max_depth"] = 7  # the test's resolution: the file's is the benchmark's
    return problem_from_dict(raw, source="dcdc")


def test_auto_takes_the_linear_method_for_an_affine_model(problem):
    assert problem.reach.method == "auto" and reach_method(problem) == "linear"
    assert make_method(problem).name == "linear"


def test_the_flow_of_an_affine_system_is_its_matrix_exponential():
    a1, a2, b = dcdc_matrices()
    for a in (a1, a2):
        phi, g, gamma, lam = affine_flow(a, b, np.zeros((2, 0)), 0.5, False)
        x0 = np.array([1.3, 5.6])
        ref = solve_ivp(lambda t, x: a @ x + b, (0, 0.5), x0, rtol=1e-12, atol=1e-12).y[:, -1]
        assert np.allclose(phi @ x0 + g, ref, rtol=0, atol=1e-10) and gamma.shape == lam.shape == (2, 0)


def test_the_disturbance_bound_holds_for_every_disturbance_signal():
    # dx/dt = A x + E w with |w| ≤ 1: the worst end point is reached by a bang-bang w; Λ must cover it.
    a = np.array([[-0.3, 1.0], [-1.0, -0.3]])  # a rotation: e^{As} E changes sign along the way
    e = np.array([[1.0], [0.0]])
    _, _, _, lam = affine_flow(a, np.zeros(2), e, 2.0, False)
    rng = np.random.default_rng(0)
    worst = np.zeros(2)
    for _ in range(200):
        switches = np.sort(rng.random(6) * 2.0)
        signs = rng.choice([-1.0, 1.0], size=7)
        w = lambda t: signs[np.searchsorted(switches, t)]  # noqa: E731
        end = solve_ivp(lambda t, x: a @ x + e[:, 0] * w(t), (0, 2.0), np.zeros(2), max_step=0.01).y[:, -1]
        worst = np.maximum(worst, np.abs(end))
    assert np.all(worst <= lam[:, 0] + 1e-6)
    assert np.all(lam[:, 0] <= 1.1 * worst + 0.05)  # and not absurdly wider


def test_linear_boxes_contain_sampled_trajectories_of_both_modes(problem):
    reach = make_reach(problem, problem.subsystem("C"))
    cell = problem.plan[0]
    rng = np.random.default_rng(1)
    lo = cell.lo + (cell.hi - cell.lo) * rng.random((40, 2)) * 0.9
    hi = lo + (cell.hi - cell.lo) * 0.05 * rng.random((40, 2))
    modes = rng.choice([1.0, 2.0], size=(40, 1))
    r_lo, r_hi = reach(cell, lo, hi, modes)
    system = problem.system
    for i in range(40):
        for _ in range(8):
            x0 = lo[i] + (hi[i] - lo[i]) * rng.random(2)
            end = solve_ivp(lambda t, x: system.rhs(x[None], modes[i][None], np.zeros((1, 0)))[0], (0, problem.tau),
                            x0, rtol=1e-11, atol=1e-12).y[:, -1]
            assert np.all(end >= r_lo[i]) and np.all(end <= r_hi[i])


def test_the_box_of_a_box_is_its_exact_hull(problem):
    # The corners of the box map to points on the hull's faces: the box is not wider than the image.
    reach = make_reach(problem, problem.subsystem("C"))
    cell = problem.plan[0]
    lo, hi = np.array([[1.3, 5.6]]), np.array([[1.31, 5.61]])
    r_lo, r_hi = reach(cell, lo, hi, np.array([[2.0]]))
    a1, a2, b = dcdc_matrices()
    phi, g, _, _ = affine_flow(a2, b, np.zeros((2, 0)), 0.5, False)
    corners = np.array([[lo[0, 0], lo[0, 1]], [lo[0, 0], hi[0, 1]], [hi[0, 0], lo[0, 1]], [hi[0, 0], hi[0, 1]]])
    images = corners @ phi.T + g
    assert np.allclose(r_lo[0], images.min(axis=0) - problem.reach.margin, rtol=0, atol=1e-12)
    assert np.allclose(r_hi[0], images.max(axis=0) + problem.reach.margin, rtol=0, atol=1e-12)


@pytest.mark.parametrize("edit, message", [
    (lambda r: r["subsystems"][0].update(input_values=3),
     "subsystems.C.input_values: mode takes only the values 1, 2 (System.finite_inputs), not 1.5"),
    (lambda r: r["refinement"].update(refine_inputs=True),
     "refinement.refine_inputs: mode takes only the values 1, 2 (System.finite_inputs): no input between them may "
     "be added"),
    (lambda r: r.update(controller={"choice": "min_cost", "bisect": 2}),
     "controller.bisect: mode takes only the values 1, 2 (System.finite_inputs): no off-grid input may be added "
     "(bisect: 0)"),
])
def test_no_policy_invents_a_mode(edit, message):
    raw = _raw()
    edit(raw)
    with pytest.raises(ProblemError) as err:
        problem_from_dict(raw, source="dcdc")
    assert str(err.value) == message


def test_a_wrong_affine_declaration_is_caught(problem):
    wrong = dataclasses.replace(problem.system, affine=lambda u: (np.eye(2), np.zeros(2), np.zeros((2, 0))))
    raw = _raw()
    bad = problem_from_dict(raw, source="dcdc")
    bad.system = wrong
    with pytest.raises(ProblemError, match="System.affine disagrees with rhs"):
        reach_method(bad)


def test_the_converter_is_held_in_its_safe_set_for_ever(problem):
    out = solve_problem(problem)
    res = out["results"][0]
    assert res.status == "solved" and res.reach_method == "linear"
    # split_symbols adjacent: fine symbols only along the invariant set's boundary
    part = res.steps[0]
    assert part.level.max() == 7 and (part.level < 7).sum() > part.size / 4
    assert out["guaranteed_region"]["volume_fraction"] > 0.8
    assert np.all(np.isin(part.inputs[part.choice[part.valid]], [1.0, 2.0]))
    cert = certify_controller(problem, LocalController.from_result(res))
    assert cert.ok and cert.checked == int(part.valid.sum())
    loop = closed_loop(problem, out["composed"], runs=200, seed=4, steps=400)
    assert loop["violations"] == 0 and loop["outside_guarantee"] == 0
