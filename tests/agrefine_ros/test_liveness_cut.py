"""The liveness deadline and the documented cuts agree.

``agrefine testbed --hosts 5 --cut simulator:10@1`` ended ``stalled`` (exit 5: step 2 came 1.04 s
after the link came back, past the 10.25 s deadline = τ/rate + liveness_grace), while the documentation
said a 12 s cut ends satisfied. The deadline now counts from the later of when the state was due
and when the simulator was last seen in the coordinator's graph (:mod:`agrefine.liveness`; DDS
keeps a silent participant listed until its lease, 10 s in the shipped profile, expires), at
most twice the grace: a cut shorter than about lease + grace (20 s) is survived, a longer one
ends stalled ``liveness_grace`` after the simulator was last seen. Both are run here, as the
"Faults survived" table of docs/trust.md states them (with how often DDS rediscovers late).
"""
import os
import re
import sys
from pathlib import Path

from agrefine.trust.signing import init_keystore, keystore_principals

AGREFINE = str(Path(sys.executable).parent / "agrefine")


def _testbed(procs, tmp_path, *args):
    keys = init_keystore(tmp_path / "ks", keystore_principals(["S1", "S2", "S3", "S4", "S5"]))
    proc = procs.spawn([AGREFINE, "testbed", *args, "--run-dir", str(tmp_path / "run")],
                       env=dict(os.environ, AGREFINE_KEYSTORE=str(keys)))
    status = proc.wait(180)
    return status, proc.stdout


def test_a_12_s_cut_of_the_simulator_host_ends_satisfied_or_stalled_when_dds_rediscovers_late(procs, tmp_path):
    """A cut longer than the lease is survived when DDS rediscovers the simulator within the grace left
    (10 s after it was last seen, ~10 s into the cut: 8 s after the link came back). Measured: the observer
    heard the simulator again 0.2–2.2 s after the link came back; once in nine runs the coordinator had not
    rediscovered it 8 s after, and the run ended stalled (5) with the deadline it states. Either is correct;
    a wrong verdict, any other status or a hang fails."""
    status, out = _testbed(procs, tmp_path, "--hosts", "5", "--cut", "simulator:12@1")
    assert re.search(r"cut: h2 link down at step 1 .*, for 12 s", out), out
    if status == 5:
        assert re.search(r"\[testbed\] verdict: stalled — no state of step 2 [\d.]+ s \(wall\) after it was due to "
                         r"start \(deadline: liveness_grace 10 s after the simulator was last seen in the graph, "
                         r"1\d\.\d s ago\)", out), out
        print("\nFAULT simulator host cut 12 s at step 1: stalled (5), not rediscovered within the grace")
        return
    assert status == 0, out
    assert "[testbed] verdict: satisfied" in out  # (what the bag lost is the recorder's, not the loop's)
    m = re.search(r"recovery simulator:12@1 \(h2\): first message across the link ([\d.]+) s after it came back; "
                  r"the loop waited during the cut; step (\d+) ([\d.]+) s after the link came back", out)
    # The first step the observer sees: 2, unless it rematched the simulator only after the loop had gone on
    # (its state topic keeps the last state only), then a later one.
    assert m and int(m.group(2)) >= 2, out
    print(f"\nFAULT simulator host cut 12 s at step 1: satisfied, first message {m.group(1)} s and step "
          f"{m.group(2)} {m.group(3)} s after the link came back")


def test_a_cut_longer_than_lease_plus_grace_ends_stalled_after_the_simulator_was_last_seen(procs, tmp_path):
    status, out = _testbed(procs, tmp_path, "--hosts", "3", "--cut", "simulator:25@1")
    assert status == 5, out
    m = re.search(r"\[testbed\] verdict: stalled — no state of step 2 ([\d.]+) s \(wall\) after it was due to start "
                  r"\(deadline: liveness_grace 10 s after the simulator was last seen in the graph, ([\d.]+) s ago\)",
                  out)
    assert m, out
    waited, seen_ago = float(m.group(1)), float(m.group(2))
    assert 10.0 <= seen_ago < 11.0 and 15.0 < waited < 25.0  # the lease (~10 s into the cut), then the grace
    print(f"\nFAULT simulator host cut 25 s at step 1: stalled (5) {waited:.1f} s after the state was due, "
          f"{seen_ago:.1f} s after the simulator was last seen")
