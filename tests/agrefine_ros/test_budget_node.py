"""A subsystem node beyond its budget (agrefine.budget): refused before it refines, or its time runs out while
refining; either is an ERROR diagnostic (status ``budget``, the message naming the budget and how to raise it)
and exit status 2 (agrefine.exit_status.USER_ERROR)."""
import sys
from pathlib import Path

from agrefine import exit_status, wire

REPO = Path(__file__).resolve().parents[2]
AGREFINE = str(Path(sys.executable).parent / "agrefine")


def _diagnostics(procs):
    return procs.spawn([AGREFINE, "topic", "echo", wire.resolve(wire.DIAGNOSTICS_TOPIC), "--once", "--timeout", "40"])


def test_a_node_beyond_its_work_budget_is_refused_before_refining(procs):
    diag = _diagnostics(procs)
    node = procs.agrefine_node("subsystem", f"problem:={REPO / 'config/building8.yaml'}", "subsystem:=S2",
                               "budget:=work=1e6")
    assert node.wait(60) == exit_status.USER_ERROR
    message = (f"{REPO / 'config/building8.yaml'}: refining S2 may take up to 6.8e+06 state-steps "
               "(4 × 256 × 81 × 8 × 10; the model's sign check: 1.6e+05), more than the work budget of 1e+06; "
               "raise it with --budget work=6.8e6 (or AGREFINE_BUDGET)")
    assert message in node.stderr and "refining S2 of" not in node.stderr  # never started
    assert diag.wait(60) == 0, diag.stderr
    assert "level: 2" in diag.stdout and "name: agrefine/S2" in diag.stdout
    assert f'message: "budget: {message}"' in diag.stdout and "value: budget" in diag.stdout


def test_a_node_whose_time_runs_out_while_refining_exits_2(procs, tmp_path):
    """R2 of robots3 refines for several seconds; its node's time budget is 1 s."""
    keystore = tmp_path / "keys"
    assert procs.spawn([AGREFINE, "keys", "init", str(keystore), "--problem", str(REPO / "config/robots3.yaml")]) \
        .wait(60) == 0
    diag = _diagnostics(procs)
    node = procs.agrefine_node("subsystem", f"problem:={REPO / 'config/robots3.yaml'}", "subsystem:=R2",
                               "budget:=seconds=1", keystore=str(keystore))
    assert node.wait(60) == exit_status.USER_ERROR
    message = "time budget of 1 s exhausted; raise it with --budget seconds=2 (or AGREFINE_BUDGET)"
    assert "refining R2 of" in node.stderr and message in node.stderr
    assert diag.wait(60) == 0, diag.stderr  # the first status the listener gets: refining, or the budget's
    assert "name: agrefine/R2" in diag.stdout and ("value: budget" in diag.stdout or "value: refining" in diag.stdout)
