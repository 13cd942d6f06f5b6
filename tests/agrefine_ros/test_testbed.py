"""Tests for ``agrefine testbed``: hosts as network namespaces, a link cut, nothing left behind.

The runs start from this session's private network namespace (conftest) and make their own
sandbox below it; a passive listener on the machine's real interfaces (the namespace pytest started in) and one on this
session's namespace count the testbed's packets there (RTPS or 10.231.0.0/24): 0 expected.
"""

import os
import re
import signal
import sys
from pathlib import Path

import pytest

from agrefine import wire
from agrefine_ros.recorder_node import read_bag
from agrefine_ros.testbed import cli as testbed_cli
from agrefine_ros.testbed.placement import Cut, PlacementError, parse_cut, place
from agrefine_ros.testbed.session import host_environment
from agrefine_ros.testbed.sniff import LeakCounter
from agrefine_ros.testbed.topology import Topology

AGREFINE = str(Path(sys.executable).parent / "agrefine")
NODES = [("recorder", "recorder_node"), ("S1", "subsystem_node"), ("S2", "subsystem_node"),
         ("S3", "subsystem_node"), ("S4", "subsystem_node"), ("S5", "subsystem_node"),
         ("simulator", "simulator_node"), ("coordinator", "coordinator_node")]


def test_parse_cut():
    assert parse_cut("h2:5@1") == Cut("h2", 5.0, 1)
    assert parse_cut("simulator:2.5@0") == Cut("simulator", 2.5, 0)
    for bad in ("h2:5", "h2@1", "h2:-1@1", "h2:0@1", ":5@1", "h2:5@x", "h2:1000@1"):
        with pytest.raises(PlacementError):
            parse_cut(bad)


def test_place_puts_each_role_on_its_own_host():
    three = place(NODES, 3)
    assert (three["coordinator"], three["simulator"], three["recorder"]) == ("h1", "h2", "h3")
    assert [three[f"S{i}"] for i in range(1, 6)] == ["h1", "h2", "h3", "h1", "h2"]
    six = place(NODES, 6)
    assert [six[f"S{i}"] for i in range(1, 6)] == ["h4", "h5", "h6", "h4", "h5"]
    with pytest.raises(PlacementError, match="at least 3"):
        place(NODES, 2)
    with pytest.raises(PlacementError, match="no simulator_node"):
        place([n for n in NODES if n[0] != "simulator"], 3)


def test_discovery_environment_is_for_the_private_network_only(tmp_path):
    topo = Topology(3, tmp_path)
    subnet = host_environment(topo, "subnet", 7)
    assert subnet["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and "ROS_STATIC_PEERS" not in subnet
    assert subnet["ROS_DOMAIN_ID"] == "7" and subnet["FASTRTPS_DEFAULT_PROFILES_FILE"]
    static = host_environment(topo, "static", 7)
    assert static["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert static["ROS_STATIC_PEERS"] == "10.231.0.11;10.231.0.12;10.231.0.13"
    # This process's own environment is untouched (LOCALHOST, conftest).
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


@pytest.mark.parametrize("args, message", [
    (["--hosts", "2"], "--hosts 2: expected 3"),
    (["--cut", "h2:5"], "--cut: invalid parse_cut value"),
    (["--cut", "h9:1@1"], "unknown host or node 'h9'"),
    (["--cut", "h2:1@5"], "step 5 is beyond the run's last step 4"),
    (["--problem", "/nonexistent.yaml"], "/nonexistent.yaml"),
    (["--run-dir", "/run/x"], "not under /run"),
])
def test_usage_errors_exit_2_before_anything_starts(args, message, capsys):
    assert testbed_cli.testbed_main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("agrefine: error: ") and message in err, err
    assert err.count("\n") == 1


def _testbed_processes(run_dir):
    """PIDs of processes (outside this test) whose environment names ``run_dir``."""
    mark = f"AGREFINE_RUN_DIR={run_dir}".encode()
    pids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if mark in env:
            pids.append(int(pid))
    return pids


def _time(out, pattern):
    return float(re.search(pattern, out).group(1))


def test_four_hosts_with_a_cut_of_the_simulator_host(procs, tmp_path, netns_ids):
    run_dir = tmp_path / "run"
    real_ns = f"/proc/{os.getppid()}/ns/net"  # pytest's parent: the machine's namespace
    assert os.readlink(real_ns) == netns_ids[0]
    with LeakCounter(real_ns) as real, LeakCounter(include_lo=True) as here:
        # 1 s per step (rate 1800), so the cut surely lands in step 1 even on a busy machine.
        proc = procs.spawn([AGREFINE, "testbed", "--hosts", "4", "--cut", "simulator:4@1",
                            "--rate", "1800", "--run-dir", str(run_dir)])
        status = proc.wait(120)
    out = proc.stdout
    assert status == 0, out + proc.stderr[-3000:]
    assert real.interfaces and real.total == 0 and here.total == 0, (real.counts, here.counts)
    assert "[testbed]   h2 10.231.0.12: simulator" in out
    assert "[testbed]   h4 10.231.0.14: S1, S2, S3, S4, S5" in out
    assert re.search(r"discovery: all 8 nodes on 4 hosts in the observer's graph [\d.]+ s", out)
    assert re.search(r"isolation: 10 processes, all in the testbed's namespaces "
                     r"\(h1 1, h2 1, h3 2, h4 5, sandbox 1\)", out)
    down = _time(out, r"cut: h2 link down at step 1 \(\+([\d.]+) s, [\d.]+ s after its state was "
                      r"observed\), for 4 s")
    up = _time(out, r"cut: h2 link up again \(\+([\d.]+) s\)")
    assert 4.0 - 0.01 <= up - down < 5.0  # each time printed to 0.01 s: their difference within 0.01 of the cut's
    assert "[testbed] verdict: satisfied" in out
    assert "[testbed] lost: nothing" in out
    assert "bag: states 5/5, inputs 4/4, verdicts 6/6, controllers 5/5" in out
    # The cut was real: the loop (simulator on h2 <-> coordinator on h1) stopped during it.
    m = re.search(r"recovery simulator:4@1 \(h2\): first message across the link ([\d.]+) s after "
                  r"it came back; the loop waited during the cut; step 2 ([\d.]+) s after", out)
    assert m and float(m.group(1)) < 3.0 and float(m.group(2)) < 3.0, out
    assert "[testbed] removed 4 hosts and the bridge" in out
    assert "packets of the testbed outside it (RTPS or 10.231.0.0/24 on none): 0" in out
    assert out.splitlines()[-2] == "[testbed] exit status 0"
    assert not _testbed_processes(run_dir)
    # Each host has its own hostname: the nodes' /diagnostics name the host they ran on.
    hosts = {}
    for _, arr in read_bag(run_dir / "bag").get(wire.resolve(wire.DIAGNOSTICS_TOPIC), []):
        for st in arr.status:
            hosts.setdefault(st.name, set()).add(st.hardware_id)
    assert hosts[wire.COORDINATOR_STATUS] == {"h1"}
    assert all(hosts[wire.status_name(f"S{i}")] == {"h4"} for i in range(1, 6)), hosts


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_stopping_the_testbed_leaves_nothing(procs, tmp_path, wait_pid_gone, sig):
    run_dir = tmp_path / "run"
    proc = procs.spawn([AGREFINE, "testbed", "--hosts", "3", "--rate", "360",
                        "--run-dir", str(run_dir)])
    proc.wait_for_line(r"discovery: all 8 nodes", timeout=60)
    pids = _testbed_processes(run_dir)
    assert len(pids) == 9, pids  # 8 nodes + the observer
    proc.signal(sig)
    status = proc.wait(30)
    assert all(wait_pid_gone(pid, 10) for pid in pids)
    assert not _testbed_processes(run_dir)
    if sig == signal.SIGINT:
        assert status == 130, proc.stdout
        assert "[testbed] removed 3 hosts and the bridge" in proc.stdout
        assert "[testbed] exit status 130" in proc.stdout
    else:
        assert status == -signal.SIGKILL
