"""The coordinator's liveness deadline, without ROS: stale once, then stalled (wall or sim time)."""
import pytest

from agrefine.errors import ProblemError
from agrefine.liveness import STALE_AFTER, Liveness


def test_a_late_state_is_stale_once_then_the_run_stalls():
    live = Liveness(tau=1800.0, rate=7200.0, grace=3.0)  # due 0.25 s (wall) after it is awaited
    assert live.check(100.0) is None  # nothing awaited
    live.expect(2, 100.0)
    assert live.check(100.25 + STALE_AFTER - 0.01) is None
    stale = live.check(100.25 + STALE_AFTER + 0.01)
    assert stale.kind == "stale" and stale.reason.startswith("stale: the state of step 2 is 1.0 s late")
    assert live.check(100.25 + 2.0) is None  # reported once
    stalled = live.check(100.25 + 3.01)
    assert stalled.kind == "stalled"
    assert stalled.reason == ("no state of step 2 3.3 s (wall) after it was due to start "
                              "(deadline 3.25 s = τ/rate + liveness_grace)")  # never seen after it was due


def test_sim_time_past_the_next_step_stalls_and_an_arrival_clears():
    live = Liveness(tau=1800.0, rate=7200.0, grace=10.0)
    live.expect(1, 0.0)
    assert live.check(0.5, sim_now=3600.0) is None  # exactly one τ past kτ: not yet
    assert live.check(0.5, sim_now=3600.5).reason == \
        "sim time passed 3600 s without the state of step 1 (due at 1800 s)"
    live.check(0.25 + STALE_AFTER + 0.1)
    assert live.arrived() is True and live.check(100.0) is None
    live.expect(2, 0.0)
    assert live.arrived() is False


@pytest.mark.parametrize("rate, grace", [(0.0, 1.0), (7200.0, 0.0), (-1.0, 1.0)])
def test_rate_and_grace_must_be_positive(rate, grace):
    with pytest.raises(ProblemError, match="rate and liveness_grace must be > 0"):
        Liveness(1800.0, rate, grace)


def test_the_deadline_counts_from_the_last_time_the_simulator_was_seen_at_most_twice_the_grace():
    """Issue 18 §7: a link cut for longer than the grace but shorter than the DDS lease (which
    keeps the simulator listed) + the grace does not stall the run; a listed but silent
    simulator stalls it 2·grace after the state was due."""
    live = Liveness(tau=1800.0, rate=7200.0, grace=10.0)  # due at 0.25 s
    live.expect(2, 0.0)
    live.seen(0.0)
    for t in (0.0, 5.0, 9.5):  # the cut begins; DDS lists the simulator until its lease expires (~10 s)
        live.seen(t)
    assert live.check(10.25 + 0.01).kind == "stale"  # past τ/rate + grace, but seen 0.76 s ago
    assert live.check(19.5) is None                   # 10.0 s after it was last seen: not yet
    stalled = live.check(19.6)
    assert stalled.kind == "stalled" and stalled.reason == (
        "no state of step 2 19.6 s (wall) after it was due to start (deadline: liveness_grace 10 s after "
        "the simulator was last seen in the graph, 10.1 s ago)")
    live.expect(3, 100.0)                    # listed all along, silent: at most 2·grace
    kinds = []
    for t in range(100, 121):
        live.seen(float(t))
        kinds.append(getattr(live.check(float(t)), "kind", None))
    assert kinds.count("stale") == 1 and "stalled" not in kinds and live.check(120.2) is None
    capped = live.check(120.26)
    assert capped.kind == "stalled" and capped.reason.endswith(
        "(deadline 20.2 s = τ/rate + 2·liveness_grace: the simulator is still listed in the graph (until its DDS "
        "lease expires) but sends nothing)")
