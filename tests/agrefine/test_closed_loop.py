import numpy as np
import pytest

from agrefine.closed_loop import closed_loop, sample_region
from agrefine.composition import ComposedController
from agrefine.controller import LocalController
from agrefine.disturbances import SCENARIOS, make_disturbance
from agrefine.errors import CompositionError, OutsideGuarantee, ProblemError
from agrefine.plan_monitor import cell_margin
from agrefine.wire import controller_document


def test_building8_closed_loop_has_no_violation(building8, solved8):
    """300 runs, random and extreme (vertex, switching, bounds) disturbances, fine integration."""
    res = closed_loop(building8, solved8["composed"], runs=300, seed=11, pieces=20, substeps=6)
    assert set(res["scenarios"]) == set(SCENARIOS)
    assert res["violations"] == 0 and res["outside_guarantee"] == 0
    assert all(v == 0 for v in res["violations_per_step"].values())
    assert res["worst_margin"] >= 0
    assert res["trajectories"].shape == (300, 4 * 20 + 1, 8)


def test_closed_loop_detects_a_bad_controller(building8, solved8):
    """The same check fails for a controller whose inputs were tampered with (no cooling)."""
    docs = []
    for r in solved8["results"]:
        doc = controller_document(r)
        for step in doc["steps"]:
            for s in step["symbols"]:
                if s["input"] is not None:
                    s["input"] = [0.0] * len(s["input"])
        docs.append(LocalController(doc))
    res = closed_loop(building8, ComposedController(docs), runs=40, seed=1)
    assert res["violations"] > 0 and res["worst_margin"] < 0


def test_runtime_controller_refuses_states_outside_the_guarantee(solved8):
    composed = solved8["composed"]
    with pytest.raises(OutsideGuarantee, match="in no valid symbol"):
        composed.input(np.full(8, 25.0), 0)


def test_guaranteed_region_points_are_controlled(solved8):
    composed = solved8["composed"]
    region, frac = composed.guaranteed_region()
    assert len(region) > 0 and 0 < frac <= 1
    pts = sample_region(region, 50, np.random.default_rng(0))
    for x in pts:
        assert composed.contains(x, 0)
        u = composed.input(x, 0)
        assert u.shape == (8,) and np.all((u >= -1) & (u <= 0))


def test_composition_rejects_mismatched_controllers(solved8, building8_paper):
    ctrls = solved8["controllers"]
    with pytest.raises(CompositionError, match="missing \\['S5'\\]"):
        ComposedController(ctrls[:4])
    other = dict(controller_document(solved8["results"][0]))
    other["problem"] = {"name": "x", "hash": "0" * 64}
    with pytest.raises(CompositionError, match="belongs to problem"):
        ComposedController([LocalController(other)] + ctrls[1:])


def test_cell_margin_sign():
    from agrefine.boxes import Box
    cell = Box([0, 0], [1, 1])
    assert cell_margin(np.array([[0.5, 0.5], [1.2, 0.5]]), cell).round(6).tolist() == [0.5, -0.2]


def test_disturbance_scenarios_stay_in_w(building8, tmp_path):
    for kind in SCENARIOS:
        d = make_disturbance(kind, building8.w_lo, building8.w_hi, building8.tau, 8, seed=0)
        v = np.concatenate([d.values(k) for k in range(4)])
        assert v.shape == (32, 4) and np.all((v >= building8.w_lo) & (v <= building8.w_hi))
    f = tmp_path / "w.csv"
    f.write_text("t,T_u,T_c,T_o,T_b\n0,15,26,28,37\n3600,16,28,30,37\n")
    d = make_disturbance(f"file:{f}", building8.w_lo, building8.w_hi, building8.tau, 4)
    assert d.values(0)[:, 0].tolist() == [15] * 4 and d.values(2)[:, 0].tolist() == [16] * 4
    f.write_text("0,15,26,28,40\n")
    with pytest.raises(ProblemError, match="outside W"):
        make_disturbance(f"file:{f}", building8.w_lo, building8.w_hi, building8.tau)
