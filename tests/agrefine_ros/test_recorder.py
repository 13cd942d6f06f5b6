"""Tests for agrefine_ros.recorder_node: MCAP bag written, read back by read_bag."""

import re
import signal
from pathlib import Path

import yaml

from agrefine_ros.recorder_node import BAG_VERSION, read_bag


def test_recorder_process_loads_neither_numpy_nor_cryptography(procs):
    # The recorder uses neither; importing them would only slow every launch's start-up.
    p = procs.python("-c", "import sys, agrefine_ros.recorder_node as r; r.typestore(); "
                     "print(sorted(m for m in ('numpy', 'cryptography', 'agrefine.wire') if m in sys.modules))")
    assert p.wait(60) == 0, p.stderr
    assert p.stdout == "[]"


def test_recorder_writes_mcap_bag_with_latched_and_live_topics(procs, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    # A latched message published *before* the recorder exists must still be recorded.
    latched = procs.node("latched", "-p", "topic:=/latched", "-p", "data:=snapshot")
    latched.wait_for_line(r"^latched published$")
    env = {"AGREFINE_RUN_DIR": str(run_dir)}
    import os
    rec = procs.python("-c", "import sys; from agrefine_ros.recorder_node import main; "
                       "sys.exit(main())", "--ros-args", "-r", "__node:=recorder",
                       "-p", "recorder:status_period:=0.2", "--log-level", "recorder:=debug",
                       env={**os.environ, **env})
    rec.wait_for_line(r"recording /latched \[std_msgs/msg/String\] transient_local", 15, "err")
    talker = procs.node("talker", "-p", "topic:=/chatter", "-p", "count:=20",
                        "-p", "period:=0.01", "-p", "latched:=true")
    talker.wait_for_line(r"^talker published 20$")
    rec.wait_for_line(r"status: .*/chatter=20 .*/latched=1", 20, "err")
    rec.signal(signal.SIGTERM)
    assert rec.wait(20) == 0
    assert "closed" in rec.stderr

    bag = run_dir / "bag"
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    assert meta["version"] == BAG_VERSION
    assert [f["path"] for f in meta["files"]] and all(
        (bag / f["path"]).read_bytes()[:8] == b"\x89MCAP0\r\n" for f in meta["files"])
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics["/chatter"]["message_count"] == 20
    assert topics["/chatter"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")

    msgs = read_bag(bag)
    assert [m.data for _, m in msgs["/chatter"]] == [f"msg {i}" for i in range(20)]
    assert [m.data for _, m in msgs["/latched"]] == ["snapshot"]
    # The bytes rclpy received are stored as-is: rclpy's CDR (encapsulation header
    # included) plus the zero padding to 4 bytes that the DDS payload carries.
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import Reader
    from std_msgs.msg import String
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/chatter"]
        first = next(raw for _, _, raw in reader.messages(connections=conns))
    ser = serialize_message(String(data="msg 0"))
    raw = bytes(first)
    assert raw[:len(ser)] == ser and set(raw[len(ser):]) <= {0} and len(raw) - len(ser) < 4
    stamps = [t for t, _ in msgs["/chatter"]]
    assert stamps == sorted(stamps) and stamps[0] > 0


def test_recorder_without_run_dir_uses_the_shared_default(procs, tmp_path):
    """No run_dir, no AGREFINE_RUN_DIR: <ROS_HOME>/agrefine/<start>-<pgid>/bag (issue 9)."""
    import os
    env = {k: v for k, v in os.environ.items() if k != "AGREFINE_RUN_DIR"}
    env["ROS_HOME"] = str(tmp_path / "roshome")
    rec = procs.python("-m", "agrefine_ros.recorder_node", env=env)
    m = rec.wait_for_line(r"recording into (\S+)", 20, "err")
    bag = Path(m.group(1))
    assert bag.parent.parent == tmp_path / "roshome" / "agrefine"
    assert re.fullmatch(rf"\d{{8}}-\d{{6}}-{os.getpgid(rec.pid)}", bag.parent.name), bag
    rec.signal(signal.SIGTERM)
    assert rec.wait(20) == 0 and (bag / "metadata.yaml").is_file()
    # A bag that exists already is a one-line error, exit 2.
    again = procs.python("-m", "agrefine_ros.recorder_node", "--ros-args", "-p",
                         f"run_dir:={bag.parent}", env=env)
    assert again.wait(20) == 2
    assert "recorder: error:" in again.stderr


def _recorder(procs, run_dir, *params):
    import os
    args = []
    for p in params:
        args += ["-p", f"recorder:{p}"]
    return procs.python("-c", "import sys; from agrefine_ros.recorder_node import main; "
                        "sys.exit(main())", "--ros-args", "-r", "__node:=recorder",
                        "--log-level", "recorder:=debug", *args,  # "recording …" is DEBUG
                        env={**os.environ, "AGREFINE_RUN_DIR": str(run_dir)})


def test_recorder_writes_incrementally_and_a_kill_keeps_what_was_flushed(procs, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    rec = _recorder(procs, run_dir, "flush_period:=0.5")
    talker = procs.node("talker", "-p", "topic:=/chatter", "-p", "count:=50", "-p", "period:=0.01",
                        "-p", "latched:=true")
    rec.wait_for_line(r"recording /chatter", 20, "err")
    talker.wait_for_line(r"^talker published 50$", 20)
    mcap = run_dir / "bag" / "bag_0.mcap"
    import time
    deadline = time.monotonic() + 10
    while b"msg 49" not in mcap.read_bytes() and time.monotonic() < deadline:
        time.sleep(0.1)
    data = mcap.read_bytes()
    # On disk before the bag is closed, within a flush period or two.
    assert all(data.count(f"msg {i}\x00".encode()) == 1 for i in range(50)), len(data)
    rec.signal(signal.SIGKILL)
    assert rec.wait(20) == -signal.SIGKILL
    assert mcap.read_bytes()[:len(data)] == data and not (run_dir / "bag" / "metadata.yaml").exists()


def test_recorder_stops_at_its_size_cap(procs, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    rec = _recorder(procs, run_dir, "max_bytes:=20000", "flush_period:=0.2", "status_period:=0.5")
    procs.node("talker", "-p", "topic:=/flood", "-p", "period:=0.001", "-p", "prefix:=" + "x" * 200)
    rec.wait_for_line(r"recording stopped: the bag reached \d+ bytes \(cap 20000\)", 30, "err")
    rec.wait_for_line(r"closed .*bag: \d+ messages", 10, "err")
    bag = read_bag(run_dir / "bag")
    size = (run_dir / "bag" / "bag_0.mcap").stat().st_size
    assert 20000 <= size < 20000 + 2 * 2**20 and 50 < len(bag["/flood"]) < 2000, (size, len(bag["/flood"]))
    rec.signal(signal.SIGTERM)
    assert rec.wait(20) == 0
