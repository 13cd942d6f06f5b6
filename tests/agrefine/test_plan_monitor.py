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
    assert (verdict.final, verdict.reason, verdict.steps_checked) == \
        ("interrupted", "stopped by signal 15 after step 1", [1])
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


LASSO = Plan([Box([0, 0], [1, 1]), Box([1, 1], [2, 2]), Box([2, 2], [4, 4]), Box([3, 3], [5, 5])], cycle_start=2)


def _lasso_centre(k):
    cell = LASSO.cell_at(k)
    return (cell.lo + cell.hi) / 2


def test_a_long_lasso_run_keeps_the_last_steps_and_aggregates_the_rest():
    """10 000 steps of a lasso (prefix 2, cycle 2): the monitor keeps the last 100 checks and states, and
    the whole run's figures: the same as a monitor keeping every step."""
    bounded, full = PlanMonitor(LASSO, TAU), PlanMonitor(LASSO, TAU, keep=None)
    rng = np.random.default_rng(0)
    for k in range(10_000):
        x = _lasso_centre(k) + rng.uniform(-0.4, 0.4, 2)
        for m in (bounded, full):
            check = m.check(k, x)
    assert check.position == 2 + (9_999 - 2) % 2 and bounded.checks[9_999].position == 3
    assert sorted(bounded.checks) == list(range(9_900, 10_000)) and sorted(bounded.states) == sorted(bounded.checks)
    assert len(full.checks) == 10_000
    assert bounded.worst_margin_per_position() == full.worst_margin_per_position()
    expected = {j: min(c.margin for c in full.checks.values() if LASSO.position(c.k) == j) for j in range(4)}
    assert bounded.worst_margin_per_position() == expected
    assert {j: p.steps for j, p in bounded.positions.items()} == {0: 1, 1: 1, 2: 4999, 3: 4999}
    assert bounded.final_verdict() == full.final_verdict()
    verdict = bounded.final_verdict()
    assert verdict.satisfied and verdict.checked_ranges == [[0, 9_999]] and verdict.unverified_ranges == []
    assert verdict.steps_checked is None and verdict.reason.startswith("x^k in σ^k for every checked step k=0..9999")
    progress = bounded.progress()
    assert progress == {"first_step": 0, "last_step": 9_999, "last_run_step": None, "steps_checked": 10_000,
                        "worst_margin": verdict.worst_margin, "steps_outside": 0}


def test_a_finite_plan_keeps_every_step_whatever_keep():
    monitor = PlanMonitor(PLAN, TAU, keep=1)
    for k in range(3):
        monitor.check(k, _centre(k))
    assert sorted(monitor.checks) == [0, 1, 2] and monitor.checks[0].position is None
    assert monitor.final_verdict().steps_checked == [0, 1, 2]


def test_a_lasso_run_stopped_without_a_last_step_ends_with_its_verdict(tmp_path):
    csv = tmp_path / wire.TRAJECTORY_FILE
    monitor = PlanMonitor(LASSO, TAU)
    for k in range(7):
        assert monitor.step(k, _lasso_centre(k), k * TAU, _Controller(), csv).verdict is None  # no last step
    verdict = monitor.stopped(15, csv)
    assert verdict.satisfied and verdict.checked_ranges == [[0, 6]]
    assert verdict.reason.startswith("stopped by signal 15 after step 6: x^k in σ^k for every checked step k=0..6")
    # A bound given: stopped before it is interrupted, as is a run stopped before its first state.
    bounded = PlanMonitor(LASSO, TAU, last_step=20)
    bounded.check(0, _lasso_centre(0))
    assert bounded.stopped(2, csv).final == "interrupted" and bounded.stopped(2, csv).checked_ranges == [[0, 0]]
    assert PlanMonitor(LASSO, TAU).stopped(15, csv).reason == "stopped by signal 15 before the first state"
    out = bounded.step(20, _lasso_centre(20), 20 * TAU, _Controller(), csv)
    assert out.verdict.satisfied and out.verdict.unverified_ranges == [[1, 19]]
    assert out.verdict.reason.endswith("; steps 1..19 not observed")
    # Outside its cell at one step (a trajectory.csv of a resumed monitor may show it): violated.
    monitor.check(7, _lasso_centre(7) + 5)
    assert monitor.stopped(15, csv).final == "violated"
    assert monitor.stopped(15, csv).reason.endswith("x^k outside σ^k at step(s) [7]")


def test_a_resumed_lasso_monitor_reads_the_earlier_steps_in_blocks(tmp_path):
    """Resumed at step 5000: the earlier steps come from trajectory.csv (read in blocks, not kept)."""
    path = tmp_path / wire.TRAJECTORY_FILE
    writer = wire.TrajectoryWriter(path, ["a", "b"])
    writer.start(0.0, _lasso_centre(0))
    rows = []
    for k in range(1, 5001):
        rows += [((k - 0.5) * TAU, _lasso_centre(k - 1)), (k * TAU, _lasso_centre(k))]
    writer.append(rows)
    monitor = PlanMonitor(LASSO, TAU)
    monitor.check(5000, _lasso_centre(5000))
    monitor.check(5001, _lasso_centre(5001))
    added = monitor.record_earlier_from(path)
    assert [c.k for c in added] == list(range(4902, 5000))  # the ones kept: the last 100 steps of the run
    assert all(c.source == wire.TRAJECTORY_FILE for c in added) and sorted(monitor.states) == [5000, 5001]
    verdict = monitor.stopped(15, path)
    assert verdict.satisfied and verdict.checked_ranges == [[0, 5001]] and verdict.resumed_from_step == 5000
    assert monitor.positions[2].steps + monitor.positions[3].steps == 5000
