"""agrefine_ros.bag_tool without ROS: a bag cut as a ``kill -9`` leaves it is recovered; a
hostile one is refused.

The damaged bags are written by rosbags' own Writer, chunk by chunk as the recorder does
(``close_chunk`` + flush), and never closed; then cut inside a chunk. The hostile ones are
built record by record.
"""
import os
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import lz4.frame
import pytest
from backports import zstd
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from agrefine_ros.bag_tool import MAGIC, MAX_CHANNELS, MAX_EXPANSION, MAX_RECORD_BYTES, bag_main, recover_bag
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
    assert "holds no .mcap file" in capsys.readouterr().err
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


# --- Hostile bags: refused with one line and exit status 2 (recovered where the damage is only
# a malformed tail), in bounded time and memory. The files are built record by record (the MCAP
# layout rosbags writes); the command runs as a user runs it, capped at 1 GiB of address space.

CAP = 2**30  # bytes of address space for the child
QOS = ("- avoid_ros_namespace_conventions: false\n  deadline:\n    nsec: 0\n    sec: 0\n  depth: 10\n"
       "  durability: volatile\n  history: keep_last\n  lifespan:\n    nsec: 0\n    sec: 0\n"
       "  liveliness: automatic\n  liveliness_lease_duration:\n    nsec: 0\n    sec: 0\n  reliability: reliable")


def _rec(op, body):
    return bytes([op]) + struct.pack("<Q", len(body)) + body


def _s(text):
    raw = text if isinstance(text, bytes) else text.encode()
    return struct.pack("<I", len(raw)) + raw


def _head(meta=b"", topic="/a"):
    """Magic, header, the schema of std_msgs/String and channel 1 on ``topic``."""
    return (MAGIC + _rec(0x01, _s("ros2") + _s("rosbags"))
            + _rec(0x03, struct.pack("<H", 1) + _s(STRING) + _s("ros2msg") + _s("string data"))
            + _channel(1, topic, meta))


def _channel(cid, topic, meta=b""):
    return _rec(0x04, struct.pack("<HH", cid, 1) + _s(topic) + _s("cdr") + _s(meta))


def _qos_meta(value):
    return _s("offered_qos_profiles") + _s(value)


def _message(cid, stamp, text):
    data = typestore().serialize_cdr(typestore().types[STRING](data=text), STRING)
    return _rec(0x05, struct.pack("<HIQQ", cid, 0, stamp, stamp) + data)


def _chunk(raw, compression="", size=None, data=None):
    if data is None:
        data = {"": lambda r: r, "zstd": lambda r: zstd.compress(r, level=3),
                "lz4": lz4.frame.compress}[compression](raw)
    size = len(raw) if size is None else size
    return _rec(0x06, struct.pack("<QQQI", 0, 0, size, zlib.crc32(raw)) + _s(compression)
                + struct.pack("<Q", len(data)) + data)


# A small parent (not pytest, whose pages a forked child would count as its own) that caps the
# address space, runs the command and reports the command's peak resident memory.
_CAPPED = """
import os, resource, subprocess, sys
resource.setrlimit(resource.RLIMIT_AS, (int(sys.argv[1]), int(sys.argv[1])))
proc = subprocess.Popen(sys.argv[3:])
_, status, usage = os.wait4(proc.pid, 0)
open(sys.argv[2], "w").write(str(usage.ru_maxrss))
sys.exit(os.waitstatus_to_exitcode(status))
"""


def _run(bag, timeout=60):
    """``agrefine bag recover BAG`` as a user runs it, capped at CAP bytes of address space:
    ``(status, stdout, stderr, seconds, peak resident MB)``."""
    agrefine = str(Path(sys.executable).parent / "agrefine")
    peak = bag.parent / f"{bag.name}.peak"
    start = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-c", _CAPPED, str(CAP), str(peak), agrefine, "bag", "recover",
                             str(bag)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)  # the wrapper's session: it and the command
        proc.communicate()
        pytest.fail(f"agrefine bag recover {bag} still running after {timeout} s")
    seconds = time.monotonic() - start
    peak_mb = int(peak.read_text()) / 1024
    print(f"{bag.parent.name}: exit {proc.returncode}, {seconds:.2f} s, {peak_mb:.0f} MB peak: {err.strip()}")
    return proc.returncode, out, err, seconds, peak_mb


def _refused(bag, reason, before=None):
    """The run refuses ``bag`` with one line naming ``reason``, exit 2, fast, in bounded memory,
    leaving the directory as it was (``before``: its listing)."""
    status, out, err, seconds, peak_mb = _run(bag)
    assert status == 2, err
    assert out == "" and err.count("\n") == 1 and err.startswith("agrefine: error: "), err
    assert "Traceback" not in err and reason in err, err
    assert seconds < 10 and peak_mb < 200
    assert sorted(os.listdir(bag)) == (before or ["bag.mcap"])  # nothing written, nothing moved
    return err


def test_a_fifo_is_refused_without_blocking(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    os.mkfifo(bag / "bag.mcap")  # no writer: a plain open() would block forever
    _refused(bag, f"{bag / 'bag.mcap'}: not a regular file (a FIFO)")
    os.unlink(bag / "bag.mcap")
    os.symlink("/dev/zero", bag / "bag.mcap")
    _refused(bag, f"{bag / 'bag.mcap'}: not a regular file (a character device)")


def test_a_fifo_as_metadata_yaml_is_refused_without_blocking(tmp_path):
    bag = tmp_path / "bag"
    _killed_bag(bag, [[("/a", "a0")]])
    os.mkfifo(bag / "metadata.yaml")
    _refused(bag, f"{bag / 'metadata.yaml'}: not a regular file (a FIFO)", ["bag.mcap", "metadata.yaml"])


@pytest.mark.parametrize("case", ["zstd 1 KB", "zstd 32 KB", "lz4 270 KB"])
def test_a_decompression_bomb_is_refused_before_decompressing(tmp_path, case):
    """Chunks of 30 MiB (1 KB file) or 16 of 64 MiB (32 KB) of zeros, each read as an empty
    record: the declared sizes pass MAX_EXPANSION times the file's size and are refused."""
    bag = tmp_path / "bag"
    bag.mkdir()
    compression = case.split()[0]
    n, count = {"zstd 1 KB": (30 << 20, 1), "zstd 32 KB": (64 << 20, 16), "lz4 270 KB": (64 << 20, 1)}[case]
    zeros = bytes(n // 9 * 9)
    data = _head() + _chunk(zeros, compression) * count
    (bag / "bag.mcap").write_bytes(data)
    assert len(data) < {"zstd 1 KB": 1200, "zstd 32 KB": 34 * 1024, "lz4 270 KB": 280_000}[case]
    size, zeros = len(zeros), None
    _refused(bag, f"decompress to {size} bytes, more than {MAX_EXPANSION} times the file's {len(data)}")


def test_a_chunk_declaring_more_than_a_record_may_hold_is_refused(tmp_path):
    """300 MiB of messages in 26 KB (2.8 GB and a minute before): refused on the declared size."""
    bag = tmp_path / "bag"
    bag.mkdir()
    raw = _message(1, 1000, "x") * ((300 << 20) // len(_message(1, 1000, "x")))
    (bag / "bag.mcap").write_bytes(_head() + _chunk(raw, "zstd"))
    size, raw = len(raw), None
    _refused(bag, f"declares {size} bytes of records, more than {MAX_RECORD_BYTES}")


def test_a_chunk_that_decompresses_past_its_declared_size_is_cut_there(tmp_path):
    """A chunk declaring 1000 bytes whose zstd data holds 64 MiB: decompression stops at 1001
    bytes; that chunk is the lost tail, the one before it is recovered."""
    bag = tmp_path / "bag"
    bag.mkdir()
    good = _chunk(_message(1, 1000, "a0"), "zstd")
    (bag / "bag.mcap").write_bytes(_head() + good + _chunk(b"", "zstd", size=1000,
                                                             data=zstd.compress(bytes(64 << 20))))
    status, out, err, seconds, peak_mb = _run(bag)
    assert status == 0 and err == "" and seconds < 10 and peak_mb < 200
    assert "  /a: 1 messages" in out.splitlines()
    assert "malformed record 0x06: ValueError: decompresses to more than the 1000 bytes declared" in out
    assert _texts(bag, "/a") == ["a0"]


@pytest.mark.parametrize("where", ["data", "summary"])
def test_a_sparse_5_gib_file_with_a_5_gib_record_is_refused_unread(tmp_path, where):
    """5 GiB of holes (no disk) after one record claiming them: a message in the data section
    (5.3 GB of memory before), or a record of the summary rosbags would read to check whether
    the bag opens (with a metadata.yaml as rosbags writes it)."""
    bag = tmp_path / "bag"
    if where == "summary":
        _killed_bag(bag, [[("/a", "a0")]])
        recover_bag(bag)  # a complete bag: metadata.yaml naming bag.mcap
        os.unlink(bag / "bag.mcap.damaged")
    else:
        bag.mkdir()
    head = _head() + (_message(1, 1000, "a0") + _rec(0x0F, bytes(4)) if where == "summary" else b"")
    claim = 5 * 2**30 - len(head) - 9 - 37
    with open(bag / "bag.mcap", "wb") as f:
        f.write(head + bytes([0x08 if where == "summary" else 0x05]) + struct.pack("<Q", claim))
        f.seek(claim, os.SEEK_CUR)
        f.write(_rec(0x02, struct.pack("<QQI", len(head), 0, 0)) + MAGIC)
    st = os.stat(bag / "bag.mcap")
    assert st.st_size == 5 * 2**30 and st.st_blocks * 512 < 2**20  # sparse
    err = _refused(bag, f"record 0x{8 if where == 'summary' else 5:02x} at offset {len(head)} has {claim} bytes, "
                        f"more than {MAX_RECORD_BYTES}", sorted(os.listdir(bag)))
    assert f"{bag / 'bag.mcap'}:" in err


@pytest.mark.parametrize("meta, reason", [
    (_qos_meta(b"\xff\xfe- history: \xc3"), "metadata is not UTF-8 (invalid start byte)"),
    (_qos_meta("- [history: {"), "offered_qos_profiles: malformed YAML at line 1"),
    (_qos_meta("a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
        for p, c in zip("abcdefgh", "bcdefghi"))), "offered_qos_profiles: refused at line"),
    (_qos_meta("history: keep_last"), "offered_qos_profiles: a dict, not a list of profiles"),
    (_qos_meta(QOS.replace("depth: 10", "depth: ten")), "profile 0: depth is 'ten', not an integer"),
    (_qos_meta(QOS.replace("    sec: 0\n  depth", "    sec: -1\n  depth")), "profile 0: deadline.sec is '-1'"),
    (_qos_meta(QOS.replace("history: keep_last", "history: [1]")), "profile 0: history is missing or"),
    (_s("offered_qos_profiles") + b"\xff\xff\xff\x00", "metadata is not a map of strings"),
])
def test_malformed_qos_metadata_is_refused(tmp_path, meta, reason):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag.mcap").write_bytes(_head(meta) + _message(1, 1000, "a0"))
    err = _refused(bag, reason)
    assert err.startswith(f"agrefine: error: {bag / 'bag.mcap'}: channel 1 ('/a'): ")


def test_an_unprintable_topic_is_refused_on_one_line(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag.mcap").write_bytes(_head(topic="/a\nrecovered 1000 messages") + _message(1, 1000, "a0"))
    _refused(bag, r"channel 1 ('/a\nrecovered 1000 messages'): a name with unprintable characters")


def test_65000_channels_are_refused_past_the_bound(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    data = _head() + b"".join(_channel(i, f"/t{i}") for i in range(2, 65_002)) + _message(1, 1000, "a0")
    (bag / "bag.mcap").write_bytes(data)
    assert len(data) < 2.5e6
    _refused(bag, f"more than {MAX_CHANNELS} channels (MAX_CHANNELS)")


def test_compressed_chunks_and_repeated_channels_are_recovered(tmp_path):
    """zstd and lz4 chunks within the bounds are read; two channel ids with the same topic,
    type and QoS (rosbags adds a connection once) share one; a repeated channel record is
    read once; QoS comes through."""
    bag = tmp_path / "bag"
    bag.mkdir()
    first = _message(1, 1000, "a0") + _message(2, 2000, "a1")
    (bag / "bag.mcap").write_bytes(_head(_qos_meta(QOS)) + _channel(2, "/a", _qos_meta(QOS))
                                   + _chunk(first, "zstd") + _chunk(_channel(1, "/a") + _message(1, 3000, "a2"), "lz4")
                                   + _chunk(_message(2, 4000, "a3")))
    result = recover_bag(bag)
    assert result.counts == {"/a": 4} and result.lost_bytes == 0
    assert _texts(bag, "/a") == ["a0", "a1", "a2", "a3"]
    with Reader(bag) as reader:
        (conn,) = reader.connections
        assert conn.ext.offered_qos_profiles[0].depth == 10


def test_a_complete_looking_bag_is_checked_before_rosbags_opens_it(tmp_path):
    """metadata.yaml naming a FIFO as the bag's file (rosbags would open it and block): the
    bag is not taken as complete; it is rewritten, the FIFO never opened."""
    bag = tmp_path / "bag"
    _killed_bag(bag, [[("/a", "a0"), ("/a", "a1")]])
    recover_bag(bag)
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("- bag.mcap", "- fifo"))
    os.mkfifo(bag / "fifo")
    status, out, err, seconds, peak_mb = _run(bag)
    assert status == 0 and err == "" and seconds < 10
    assert out.splitlines()[:2] == [f"recovered 2 messages on 1 topics into {bag}:", "  /a: 2 messages"]
    assert _texts(bag, "/a") == ["a0", "a1"]
