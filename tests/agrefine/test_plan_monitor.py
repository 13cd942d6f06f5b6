"""The plan monitor (agrefine.plan_monitor) and the controller assembly (agrefine.assembly)."""
import numpy as np
import pytest

from agrefine import wire
from agrefine.assembly import ControllerAssembly, IgnoredController
from agrefine.boxes import Box
from agrefine.errors import OutsideGuarantee
from agrefine.plan import Plan
from agrefine.plan_monitor import PlanMonitor

PLAN = Plan([Box([0, 0], [1, 1]), Box([1, 1], [2, 2]), Box([2, 2], [3, 3])])
TAU = 10.0


def _centre(k):
    return (PLAN[k].lo + PLAN[k].hi) / 2


def test_batch_checks_count_violations_and_worst_margins():
    monitor = PlanMonitor(PLAN, TAU)
    check = monitor.check(0, np.array([[0.5, 0.5], [1.2, 0.5], [0.9, 0.1]]))
    assert check.margins.round(6).tolist() == [0.5, -0.2, 0.1]
    assert check.violations == 1 and not check.in_cell and check.inside.tolist() == [True, False, True]
    assert check.t == 0.0 and check.margin == pytest.approx(-0.2)
    monitor.check(1, np.array([[1.5, 1.5], [1.5, 1.5], [1.5, 1.5]]))
    assert monitor.violations_per_step() == {0: 1, 1: 0}
    assert monitor.worst_margin_per_step() == {0: pytest.approx(-0.2), 1: 0.5}


def test_one_run_satisfied_and_violated():
    monitor = PlanMonitor(PLAN, TAU)
    for k in range(3):
        assert monitor.is_new(k)
        monitor.check(k, _centre(k), t=k * TAU + 0.25)
    assert not monitor.is_new(2) and not monitor.is_new(1)  # duplicates and older steps
    verdict = monitor.final_verdict()
    assert verdict.satisfied and verdict.steps_checked == [0, 1, 2] and verdict.unverified_steps == []
    assert verdict.reason == "x^k in σ^k for every checked step k=0..2 (worst margin 0.5000)"
    assert verdict.resumed_from_step is None and monitor.checks[1].t == TAU + 0.25

    monitor = PlanMonitor(PLAN, TAU)
    monitor.check(0, _centre(0))
    monitor.check(1, [2.5, 1.5])
    monitor.check(2, _centre(2))
    verdict = monitor.final_verdict()
    assert verdict.final == "violated" and verdict.reason == "x^k outside σ^k at step(s) [1]"
    assert verdict.worst_margin == pytest.approx(-0.5)


class _Controller:
    """A composed controller stand-in: input k at step k, outside the guarantee at step 1 if told."""

    def __init__(self, outside_at=None):
        self.outside_at = outside_at

    def input(self, x, k):
        if k == self.outside_at:
            raise OutsideGuarantee(f"x={x.tolist()} not in the guaranteed region")
        return np.array([float(k)])


def test_step_gives_the_input_the_final_verdict_or_ends_the_run(tmp_path):
    monitor, csv = PlanMonitor(PLAN, TAU), tmp_path / wire.TRAJECTORY_FILE
    out = monitor.step(0, _centre(0), 0.0, _Controller(), csv)
    assert out.check.in_cell and out.input.tolist() == [0.0] and out.verdict is None and not out.resumed
    assert monitor.step(0, _centre(0), 0.0, _Controller(), csv) == type(out)()  # a duplicate: nothing
    out = monitor.step(1, _centre(1), TAU, _Controller(), csv)
    out = monitor.step(2, _centre(2), 2 * TAU, _Controller(), csv)
    assert out.input is None and out.verdict.satisfied
    out = monitor.step(1, _centre(1), TAU, _Controller(), csv)
    assert out.check is None and out.verdict.final == "aborted"
    assert out.verdict.reason == "simulator restarted at step 1: its state of step 1 came after that of step 2"

    monitor = PlanMonitor(PLAN, TAU)
    out = monitor.step(1, _centre(1), TAU, _Controller(outside_at=1), csv)
    assert out.resumed and out.check.in_cell and out.input is None
    assert out.verdict.final == "violated" and out.verdict.reason.startswith("step 1: x=[1.5, 1.5] not in")
    verdict = monitor.interrupted(15)
    assert (verdict.final, verdict.reason, verdict.steps_checked) == ("interrupted", "stopped by signal 15 after step 1", [1])
    assert PlanMonitor(PLAN, TAU).interrupted(2).reason == "stopped by signal 2 before the first state"


def test_restarted_monitor_records_earlier_steps_from_the_trajectory(tmp_path):
    path = tmp_path / wire.TRAJECTORY_FILE
    writer = wire.TrajectoryWriter(path, ["a", "b"])
    writer.start(0.0, _centre(0))
    writer.append([(5.0, [0.9, 0.9]), (TAU * (1 + 1e-9), _centre(1)), (2 * TAU, _centre(2))])
    monitor = PlanMonitor(PLAN, TAU)
    monitor.check(2, _centre(2))
    added = monitor.record_earlier_from(path)
    assert [(c.k, c.source) for c in added] == [(0, wire.TRAJECTORY_FILE), (1, wire.TRAJECTORY_FILE)]
    verdict = monitor.final_verdict()
    assert verdict.satisfied and verdict.steps_checked == [0, 1, 2] and verdict.resumed_from_step == 2
    assert sorted(monitor.states) == [2]  # only live states are states seen

    monitor = PlanMonitor(PLAN, TAU)
    monitor.check(1, _centre(1))
    monitor.check(2, _centre(2))
    assert monitor.record_earlier_from(tmp_path / "missing.csv") == []
    verdict = monitor.final_verdict()
    assert verdict.satisfied and verdict.unverified_steps == [0]
    assert verdict.reason.endswith("; steps [0] not observed")
    times, xs = monitor.trajectory(tmp_path / "missing.csv")
    assert times.tolist() == [TAU, 2 * TAU] and xs.tolist() == [[1.5, 1.5], [2.5, 2.5]]
    assert monitor.trajectory(path)[0].size == 4


def test_assembly_composes_refuses_and_ignores(building8, building8_paper, solved8):
    assembly = ControllerAssembly(building8)
    docs = {r.name: wire.dumps(wire.controller_document(r)) for r in solved8["results"]}
    with pytest.raises(IgnoredController, match="S1: malformed controller document"):
        assembly.add("S1", "{not json")
    other = ControllerAssembly(building8_paper)
    with pytest.raises(IgnoredController, match=f"is for problem {building8.hash}, this coordinator "
                                                f"runs problem {building8_paper.hash}; ignored"):
        other.add("S1", docs["S1"])
    for name in ["S3", "S1", "S5", "S4"]:
        assert assembly.add(name, docs[name]) is None and assembly.composed is None
    assert assembly.received == ["S1", "S3", "S4", "S5"] and assembly.missing == ["S2"]
    assert assembly.timeout_reason(4.0) == "no controller from S2 within 4 s; no guaranteed composed controller"
    assert assembly.add("S2", docs["S2"]) is None
    assert assembly.region["count"] == 32 and assembly.composed is not None
    assert sorted(assembly.summaries()) == ["S1", "S2", "S3", "S4", "S5"]

    failed = {r.name: r for r in [*solved8["results"]]}
    doc = wire.controller_document(failed["S2"])
    doc["status"], doc["reason"] = "failed", "step 0: no valid symbol"
    fresh = ControllerAssembly(building8)
    assert fresh.add("S2", wire.dumps(doc)) == ("subsystem S2 failed: step 0: no valid symbol; "
                                                "no guaranteed composed controller")
