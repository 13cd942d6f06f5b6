"""agrefine_ros.bag_files without ROS: a bag split by size or duration as rosbag2 splits one, each file
readable alone, the oldest dropped beyond max_files, and a split bag of a killed recorder recovered."""
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from agrefine_ros.bag_files import SplitWriter, bag_files
from agrefine_ros.bag_tool import bag_main
from agrefine_ros.recorder_node import read_bag, typestore

STRING = "std_msgs/msg/String"


def _raw(text):
    store = typestore()
    return store.serialize_cdr(store.types[STRING](data=text), STRING)


def _write(writer, messages, flush_every=None):
    """``messages``: [(topic, text, stamp ns)], connections added on first use."""
    conns = {}
    for i, (topic, text, stamp) in enumerate(messages):
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, STRING, typestore=typestore())
        writer.write(conns[topic], stamp, _raw(text))
        if flush_every and i % flush_every == flush_every - 1:
            writer.flush()
    return conns


def _meta(bag):
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def test_a_bag_split_by_size_is_files_each_readable_alone(tmp_path):
    bag = tmp_path / "bag"
    writer = SplitWriter(bag, max_file_bytes=20_000).open()
    messages = [("/a" if i % 3 else "/b", f"m{i:04d} " + "x" * 300, 1_000 + i) for i in range(400)]
    messages[250:250] = [("/late", "late", 1_249)]  # a connection added in a later file
    _write(writer, messages, flush_every=17)
    assert writer.file_bytes < 20_000 + 400 and not (bag / "metadata.yaml").exists()
    writer.close()
    files = bag_files(bag)
    assert [f.name for f in files] == [f"bag_{i}.mcap" for i in range(len(files))] and len(files) >= 6
    meta = _meta(bag)
    assert meta["relative_file_paths"] == [f.name for f in files] and meta["message_count"] == 401
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]} == {
        "/a": 266, "/b": 134, "/late": 1}
    seen = []
    for f, entry in zip(files, meta["files"]):
        assert f.stat().st_size < 20_000 + 4_000  # the split size, one message, the summary (its own metadata)
        with Reader(f) as reader:  # alone, through rosbags
            texts = [typestore().deserialize_cdr(raw, c.msgtype).data for c, _, raw in reader.messages()]
        with open(f, "rb") as fh:  # alone, through the mcap library's summary
            summary = make_reader(fh).get_summary()
        assert len(texts) == entry["message_count"] == summary.statistics.message_count > 0
        assert entry["path"] == f.name
        seen += texts
    assert seen == [text for _, text, _ in messages]
    whole = read_bag(bag)  # the directory: every file in order
    assert [m.data for _, m in whole["/b"]] == [t for topic, t, _ in messages if topic == "/b"]
    with Reader(files[-1]) as reader:  # the connections known when a file opens are in it
        assert {c.topic for c in reader.connections} == {"/a", "/b", "/late"}


def test_a_bag_split_by_duration_and_the_oldest_files_dropped(tmp_path):
    """A new file 1 s (receive time) after the current one's first message; the last 3 files kept."""
    bag = tmp_path / "bag"
    dropped = []
    writer = SplitWriter(bag, max_file_seconds=1.0, max_files=3,
                         on_split=lambda closed, gone: dropped.append((closed.path.name, gone)))
    writer.open()
    second = 10**9
    messages = [("/a", f"m{i}", 5 * second + i * second // 4) for i in range(40)]  # 4 a second, 10 s
    _write(writer, messages)
    writer.close()
    assert [f.name for f in bag_files(bag)] == ["bag_7.mcap", "bag_8.mcap", "bag_9.mcap"]
    assert writer.dropped == [f"bag_{i}.mcap" for i in range(7)]
    assert dropped[0] == ("bag_0.mcap", []) and dropped[3] == ("bag_3.mcap", ["bag_1.mcap"])
    meta = _meta(bag)
    assert [f["message_count"] for f in meta["files"]] == [4, 4, 4]
    assert meta["topics_with_message_count"][0]["message_count"] == 12
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 5 * second + 28 * second // 4
    assert [m.data for _, m in read_bag(bag)["/a"]] == [f"m{i}" for i in range(28, 40)]
    with pytest.raises(ValueError, match=">= 0"):
        SplitWriter(tmp_path / "other", max_files=-1)


def test_a_killed_split_bag_keeps_its_complete_files_and_recovers_the_last(tmp_path, capsys):
    bag = tmp_path / "bag"
    writer = SplitWriter(bag, max_file_bytes=20_000).open()
    messages = [("/a", f"m{i:04d} " + "x" * 300, 1_000 + i) for i in range(200)]
    _write(writer, messages, flush_every=10)
    writer.flush()  # every message on disk (a recorder flushes every flush_period s)
    writer.current.bio.close()  # killed: the file being written has no summary, the bag no metadata.yaml
    files = bag_files(bag)
    assert len(files) >= 3 and not (bag / "metadata.yaml").exists()
    with pytest.raises(Exception):
        Reader(files[-1]).open()
    before = {f.name: f.read_bytes() for f in files[:-1]}
    assert bag_main(["recover", str(bag)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"recovered 200 messages on 1 topics into {bag.resolve()}:"
    assert out[2] == f"kept as they are (complete): {', '.join(before)}"
    assert out[3].startswith(f"lost: no bytes of {files[-1].name} (all ")
    assert out[-1] == f"the damaged file is kept as {files[-1].resolve()}.damaged"
    assert {f.name: f.read_bytes() for f in bag_files(bag)[:-1]} == before  # untouched
    assert [m.data for _, m in read_bag(bag)["/a"]] == [text for _, text, _ in messages]
    meta = _meta(bag)
    assert meta["relative_file_paths"] == [f.name for f in files] and meta["message_count"] == 200
    assert bag_main(["recover", str(bag)]) == 0
    assert capsys.readouterr().out.strip().endswith("complete (opens as a bag), nothing to recover")
    assert Path(str(files[-1]) + ".damaged").exists()
