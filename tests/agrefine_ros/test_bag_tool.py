"""agrefine_ros.bag_tool without ROS: a bag cut as a ``kill -9`` leaves it is recovered.

The damaged bags are written by rosbags' own Writer, chunk by chunk as the recorder does
(``close_chunk`` + flush), and never closed; then cut inside a chunk.
"""
import os

import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from agrefine_ros.bag_tool import bag_main, recover_bag
from agrefine_ros.recorder_node import BAG_VERSION, read_bag, typestore

STRING = "std_msgs/msg/String"


def _killed_bag(path, chunks):
    """A bag as a killed recorder leaves it: ``chunks`` is ``[[(topic, text), ...], ...]``,
    each closed and flushed; no summary, no metadata.yaml. Returns the offsets after each chunk."""
    store = typestore()
    writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns, ends, stamp = {}, [], 1_000
    for chunk in chunks:
        for topic, text in chunk:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, STRING, typestore=store)
            raw = store.serialize_cdr(store.types[STRING](data=text), STRING)
            writer.write(conns[topic], stamp, raw)
            stamp += 1_000
        writer.storage.close_chunk()
        writer.storage.bio.flush()
        ends.append(writer.storage.bio.tell())
    writer.storage.bio.close()  # the process died: no close(), no summary
    return ends


def _texts(bag, topic):
    return [m.data for _, m in read_bag(bag).get(topic, [])]


def test_a_bag_cut_inside_a_chunk_keeps_every_complete_chunk(tmp_path, capsys):
    bag = tmp_path / "bag"
    chunks = [[("/a", f"a{i}") for i in range(5)] + [("/b", "b0")],
              [("/a", f"a{i}") for i in range(5, 9)],
              [("/a", "a9"), ("/b", "b1")]]
    ends = _killed_bag(bag, chunks)
    mcap = bag / "bag.mcap"
    original = mcap.read_bytes()
    cut = ends[1] + (ends[2] - ends[1]) // 2  # half of the third chunk's record on disk
    mcap.write_bytes(original[:cut])
    with pytest.raises(Exception):
        Reader(bag).open()  # no metadata.yaml, no footer: unreadable as it is

    assert bag_main(["recover", str(bag)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"recovered 10 messages on 2 topics into {bag.resolve()}:"
    assert out[1:3] == ["  /a: 9 messages", "  /b: 1 messages"]
    assert out[3] == (f"lost: the last {cut - ends[1]} of {cut} bytes (from offset {ends[1]}: "
                      f"record 0x06 cut after {cut - ends[1] - 9} of {_chunk_length(original, ends[1])} bytes)")
    assert out[4] == "(what the recorder received after its last flush was never on disk)"
    assert out[5] == f"the damaged file is kept as {bag.resolve() / 'bag.mcap.damaged'}"

    assert _texts(bag, "/a") == [f"a{i}" for i in range(9)] and _texts(bag, "/b") == ["b0"]
    assert (bag / "bag.mcap.damaged").read_bytes() == original[:cut]
    assert not (bag / ".recover").exists()
    with Reader(bag) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {"/a": 9, "/b": 1}
        assert [t for _, t, _ in reader.messages()] == [1_000 * (i + 1) for i in range(10)]
    with open(bag / "bag.mcap", "rb") as f:  # the mcap library reads it through its summary
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 10
        assert sorted(c.topic for c in summary.channels.values()) == ["/a", "/b"]
        texts = [typestore().deserialize_cdr(m.data, STRING).data for _, _, m in reader.iter_messages()]
    assert texts == [f"a{i}" for i in range(5)] + ["b0"] + [f"a{i}" for i in range(5, 9)]

    # Run again: the bag is complete now and is left alone.
    before = (bag / "bag.mcap").read_bytes()
    assert bag_main(["recover", str(bag)]) == 0
    assert capsys.readouterr().out.strip().endswith("complete (opens as a bag), nothing to recover")
    assert (bag / "bag.mcap").read_bytes() == before


def _chunk_length(data, offset):
    assert data[offset] == 0x06
    return int.from_bytes(data[offset + 1:offset + 9], "little")


@pytest.mark.parametrize("cut", [0, 3, 9, 20])
def test_cuts_in_a_record_header_or_before_any_chunk(tmp_path, cut):
    """Cut right after the MCAP header (+0 bytes), inside the next record's 9-byte head, or
    inside the first chunk: nothing but the header survives, and the bag is still a bag."""
    bag = tmp_path / "bag"
    _killed_bag(bag, [[("/a", "a0")]])
    mcap = bag / "bag.mcap"
    data = mcap.read_bytes()
    header_end = 8 + 9 + int.from_bytes(data[9:17], "little")
    mcap.write_bytes(data[:header_end + cut])
    result = recover_bag(bag)
    assert result.good_bytes == header_end and result.lost_bytes == cut
    assert sum(result.counts.values()) == 0 and read_bag(bag) == {}


def test_not_a_bag_is_a_user_error(tmp_path, capsys):
    assert bag_main(["recover", str(tmp_path / "missing")]) == 2
    assert "holds 0 .mcap files, not 1" in capsys.readouterr().err
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "x.mcap").write_bytes(b"not mcap at all")
    assert bag_main(["recover", str(tmp_path / "x")]) == 2
    assert "is not an MCAP file (bad magic)" in capsys.readouterr().err
    assert (tmp_path / "x" / "x.mcap").read_bytes() == b"not mcap at all"  # untouched


def test_an_interrupted_recovery_is_redone_and_the_original_never_lost(tmp_path):
    bag = tmp_path / "bag"
    _killed_bag(bag, [[("/a", "a0"), ("/a", "a1")]])
    original = (bag / "bag.mcap").read_bytes()
    (bag / ".recover" / "bag").mkdir(parents=True)  # left by a recovery killed half-way
    (bag / ".recover" / "bag" / "bag.mcap").write_bytes(b"half")
    result = recover_bag(bag)
    assert result.counts == {"/a": 2} and result.lost_bytes == 0
    assert "lost: no bytes of the file (all" in result.report()
    assert (bag / "bag.mcap.damaged").read_bytes() == original
    assert _texts(bag, "/a") == ["a0", "a1"]
    assert sorted(os.listdir(bag)) == ["bag.mcap", "bag.mcap.damaged", "metadata.yaml"]


def test_the_agrefine_command_has_bag_recover(tmp_path):
    import subprocess
    import sys
    from pathlib import Path
    bag = tmp_path / "bag"
    _killed_bag(bag, [[("/a", "a0")]])
    agrefine = str(Path(sys.executable).parent / "agrefine")
    done = subprocess.run([agrefine, "bag", "recover", str(bag)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[:2] == [f"recovered 1 messages on 1 topics into {bag}:", "  /a: 1 messages"]
    assert _texts(bag, "/a") == ["a0"]


def test_a_malformed_chunk_ends_the_good_data(tmp_path):
    """A chunk whose first inner record claims 2^40 bytes: that chunk and all after it are lost."""
    bag = tmp_path / "bag"
    ends = _killed_bag(bag, [[("/a", "a0"), ("/a", "a1")], [("/a", "a2")], [("/a", "a3")]])
    mcap = bag / "bag.mcap"
    data = bytearray(mcap.read_bytes())
    inner = ends[0] + 9 + 8 + 8 + 8 + 4 + 4 + 8  # chunk 2: times, sizes, crc, "" compression, records length
    assert data[ends[0]] == 0x06 and data[inner] == 0x05  # its first record is the message a2
    data[inner + 1:inner + 9] = (2**40).to_bytes(8, "little")
    mcap.write_bytes(bytes(data))
    result = recover_bag(bag)
    assert result.counts == {"/a": 2} and result.good_bytes == ends[0]
    assert result.lost_bytes == len(data) - ends[0]
    assert result.lost_reason.startswith("malformed record 0x06: ValueError: inside a chunk: record 0x05 cut")
    assert _texts(bag, "/a") == ["a0", "a1"]
