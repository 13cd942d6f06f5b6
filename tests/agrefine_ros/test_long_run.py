"""A lasso plan run by the ROS graph (issue 20 §2): config/building8_comfort.yaml at a high rate, a
verdict per step, summary.json current while it runs, the bag split and its oldest files dropped, the
coordinator's memory flat; and a run without a last step stopped by SIGINT, its verdict satisfied.

Every process runs inside this session's private network namespace (conftest); the tests wait on
files, log lines and exits, with timeouts."""
import json
import re
import signal
import time
from pathlib import Path

import yaml
from rosbags.rosbag2 import Reader

from agrefine import wire
from agrefine.problem import load_problem
from agrefine.trust.run import load_run
from agrefine.trust.signing import COORDINATOR, Verifier
from agrefine_ros.bag_files import bag_files
from agrefine_ros.recorder_node import read_bag

REPO = Path(__file__).resolve().parents[2]
COMFORT = REPO / "config" / "building8_comfort.yaml"
LAUNCH = REPO / "config" / "building8.launch.yaml"
RATE = "360000.0"  # τ = 1800 s in 5 ms of wall time: the lock-step's own latency sets the pace


def _launch(procs, run_dir, *args):
    return procs.python("-m", "agrefine_ros.launcher", str(LAUNCH), f"problem:={COMFORT}", f"rate:={RATE}",
                        *args, "--run-dir", str(run_dir))


def _vm_rss_kib(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError(f"no VmRSS for {pid}")


def _summary(run_dir):
    try:
        return json.loads((run_dir / wire.SUMMARY_FILE).read_text())
    except FileNotFoundError:
        return None


def test_a_lasso_graph_runs_with_a_current_summary_a_split_bag_and_flat_memory(procs, tmp_path):
    run_dir, last = tmp_path / "run", 400
    launch = _launch(procs, run_dir, f"steps:={last}", "max_bag_size:=262144", "max_bag_files:=3")
    pid = int(launch.wait_for_line(r"\[launch\] started coordinator \(pid (\d+)\)", 60).group(1))
    samples = []  # (the step trajectory.csv reached, summary.json's last step, its final, coordinator VmRSS KiB)
    deadline = time.monotonic() + 150
    while launch.popen.poll() is None and time.monotonic() < deadline:
        data = wire.read_trajectory(run_dir / wire.TRAJECTORY_FILE, 8, since=float("inf"))  # its last row
        doc = _summary(run_dir)
        if data is not None and doc is not None and doc["final"] is None:
            try:
                samples.append((int(data[0][-1] // 1800), doc["progress"]["last_step"], doc["final"], _vm_rss_kib(pid)))
            except (FileNotFoundError, ProcessLookupError):
                break
        time.sleep(0.1)
    assert launch.wait(30) == 0, launch.stdout[-3000:] + launch.stderr[-3000:]

    # summary.json all along: the run so far, at most a step behind the simulator's trajectory.csv.
    assert len(samples) >= 20, samples
    assert all(final is None for _, _, final, _ in samples)
    assert [s for _, s, _, _ in samples] == sorted(s for _, s, _, _ in samples)
    assert all(step >= reached - 1 for reached, step, _, _ in samples), [s for s in samples if s[1] < s[0] - 1]
    doc = _summary(run_dir)
    final = doc["final"]
    assert final["final"] == "satisfied" and final["checked_ranges"] == [[0, last]] and final["unverified_ranges"] == []
    assert final["reason"].startswith(f"x^k in σ^k for every checked step k=0..{last} (worst margin ")
    assert doc["progress"] == {"first_step": 0, "last_step": last, "last_run_step": last, "steps_checked": last + 1,
                               "worst_margin": final["worst_margin"], "steps_outside": 0}
    assert [s["step"] for s in doc["steps"]] == list(range(last - 99, last + 1))  # the last 100 steps
    assert {s["position"] for s in doc["steps"]} == {5} and all(s["in_cell"] for s in doc["steps"])
    assert [p["steps"] for p in doc["positions"]] == [1, 1, 1, 1, 1, last + 1 - 5]
    assert (run_dir / "trajectory.png").is_file() and (run_dir / "margins.png").is_file()
    rows = (run_dir / wire.TRAJECTORY_FILE).read_text().splitlines()
    assert len(rows) == 1 + 1 + 12 * last and float(rows[-1].split(",")[0]) == last * 1800.0

    # The bag: split at 256 KiB, the last 3 files kept, each readable alone; a verdict per step.
    files = bag_files(run_dir / "bag")
    assert len(files) == 3 and files[0].name != "bag_0.mcap", files
    # Each file ends at the first message that finds it at max_bag_size, plus its summary section (the
    # chunk and message indexes, which grow with the chunks flushed under load): bounded by twice the size.
    assert all(f.stat().st_size < 2 * 262144 for f in files), [(f.name, f.stat().st_size) for f in files]
    assert re.search(r"\[recorder\].*deleted bag_0\.mcap \(max_bag_files 3\)", launch.stderr)
    meta = yaml.safe_load((run_dir / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [f.name for f in files]
    for f in files:
        with Reader(f) as reader:
            assert reader.message_count > 0
    problem = load_problem(COMFORT)
    verifier = Verifier(run_dir / "keystore", problem.hash)
    run = load_run(run_dir, problem.hash)
    topic = wire.resolve(wire.VERDICT_TOPIC)
    verdicts = [wire.decode_verdict(verifier.verify(m.data, topic, COORDINATOR, run=run).body)
                for _, m in read_bag(run_dir / "bag")[topic]]
    steps = [v.step for v in verdicts if v.final is None]
    assert steps == list(range(steps[0], last + 1)) and steps[0] > 0  # the files kept: the run's last steps
    assert verdicts[-1].final == "satisfied" and verdicts[-1].checked_ranges == [[0, last]]
    assert {v.position for v in verdicts[:-1]} == {5}

    # The coordinator's memory: flat once warm (the monitor keeps 100 steps, the verifier 4096 envelopes).
    warm = [rss for _, step, _, rss in samples if step >= 150]
    assert len(warm) >= 5 and max(warm) - warm[0] <= 2048, (warm[0], max(warm), samples[-1])
    print(f"\nLONG RUN {last} steps: coordinator VmRSS {warm[0] / 1024:.1f} MiB at step 150, "
          f"at most {max(warm) / 1024:.1f} MiB after; bag {len(files)} files kept of {files[-1].name}")


def test_a_lasso_run_without_a_last_step_ends_satisfied_when_stopped(procs, tmp_path):
    run_dir = tmp_path / "run"
    # The stop draws two plots: on a loaded machine more than the default 5 s before SIGKILL (docs/ros.md).
    launch = _launch(procs, run_dir, "--sigterm-timeout", "30")
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        doc = _summary(run_dir)
        if doc and doc["progress"]["last_step"] >= 30:
            break
        time.sleep(0.1)
    launch.signal(signal.SIGINT)
    assert launch.wait(60) == 130, launch.stdout[-3000:]  # a launch stopped by a signal, as ever
    assert "[launch] coordinator (on_exit: shutdown) exited with status 0 when stopped" in launch.stdout
    doc = _summary(run_dir)
    final, progress = doc["final"], doc["progress"]
    step = progress["last_step"]
    assert step >= 30 and progress["last_run_step"] is None
    assert final["final"] == "satisfied" and final["checked_ranges"] == [[0, step]]
    assert final["reason"].startswith(f"stopped by signal 15 after step {step}: x^k in σ^k for every checked "
                                      f"step k=0..{step} (worst margin ")
    assert re.search(r"\[coordinator\].*final verdict: satisfied \(stopped by signal 15", launch.stderr)
    assert (run_dir / "trajectory.png").is_file() and (run_dir / "margins.png").is_file()
    assert (run_dir / "bag" / "metadata.yaml").is_file() and not (run_dir / "bag" / "bag_1.mcap").exists()
