"""``agrefine bag recover BAG_DIR``: make the bag of a killed recorder readable again.

A recorder killed with ``kill -9`` (:mod:`agrefine_ros.recorder_node`) leaves
``BAG_DIR/<name>.mcap`` as a sequence of complete MCAP chunks (one closed every
``flush_period`` s) followed perhaps by a truncated record, without the MCAP summary and
footer and without ``metadata.yaml``: neither the ``rosbags`` nor the ``mcap`` reader opens
it. :func:`recover_bag` reads the file linearly, record by record (schemas, channels and
messages inside the chunks, as written by ``rosbags``' MCAP writer), stops at the first
record that is incomplete or malformed (the *lost tail*: those bytes are reported, not
guessed at), and writes every message read into a new bag with ``rosbags.rosbag2.Writer``
(summary, footer, ``metadata.yaml``; same topics, types, offered QoS and timestamps).

Never destructive: the new bag is written into ``BAG_DIR/.recover/`` and moved in only once
it is complete. The damaged file is first hard-linked as ``<file>.damaged``, then the new
MCAP replaces it atomically (``os.replace``), then ``metadata.yaml`` appears (a bag with a
``metadata.yaml`` is complete). A bag that ``rosbags`` opens already is left alone.

CLI (``argv`` starts after the word ``bag``)::

    bag recover BAG_DIR

prints one line per topic (``  /topic: N messages``), the lost tail (bytes and offset) and
where the damaged file is kept; exit 0 when recovered or already complete, 2 when
``BAG_DIR`` has no single MCAP file or the file is not an MCAP bag at all.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from struct import unpack_from
from typing import Any, BinaryIO, Dict, Iterator, List, Optional, Sequence, Tuple

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import decompress, get_qos

from .recorder_node import BAG_VERSION, typestore

__all__ = ["MAGIC", "BagError", "Recovery", "bag_main", "read_records", "recover_bag"]

#: The 8 bytes that open (and close) every MCAP file.
MAGIC = b"\x89MCAP0\r\n"
_FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _DATA_END = 0x02, 0x03, 0x04, 0x05, 0x06, 0x0F


class BagError(Exception):
    """BAG_DIR is not a recoverable bag (no or several MCAP files, not MCAP)."""


@dataclass
class Recovery:
    """What :func:`recover_bag` found: messages per topic, the lost tail, the files."""

    bag: Path
    counts: Dict[str, int] = field(default_factory=dict)  # topic -> messages recovered
    file_size: int = 0  # bytes of the damaged file
    good_bytes: int = 0  # bytes read as complete records
    lost_reason: str = ""  # why reading stopped before the end ("" if it did not)
    skipped: List[str] = field(default_factory=list)  # channels of a type rosbags lacks
    damaged: Optional[Path] = None  # where the damaged file is kept
    complete: bool = False  # the bag opened already; nothing was changed

    @property
    def lost_bytes(self) -> int:
        """Bytes of the truncated or malformed tail that were not recovered."""
        return self.file_size - self.good_bytes

    def report(self) -> str:
        """The lines ``agrefine bag recover`` prints."""
        if self.complete:
            return f"{self.bag}: complete (opens as a bag), nothing to recover"
        total = sum(self.counts.values())
        lines = [f"recovered {total} messages on {len(self.counts)} topics into {self.bag}:"]
        lines += [f"  {topic}: {n} messages" for topic, n in sorted(self.counts.items())]
        if self.lost_bytes:
            lines.append(f"lost: the last {self.lost_bytes} of {self.file_size} bytes (from offset "
                         f"{self.good_bytes}: {self.lost_reason})")
        else:
            lines.append(f"lost: no bytes of the file (all {self.file_size} are complete records)")
        lines.append("(what the recorder received after its last flush was never on disk)")
        if self.skipped:
            lines.append(f"skipped (type unknown to the rosbags Jazzy typestore): "
                         f"{', '.join(self.skipped)}")
        lines.append(f"the damaged file is kept as {self.damaged}")
        return "\n".join(lines)


def _string(buf: bytes, pos: int) -> Tuple[str, int]:
    (n,) = unpack_from("<I", buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise ValueError("string runs past its record")
    return buf[pos + 4:end].decode(), end


def _next_record(bio: BinaryIO, end: int) -> Tuple[Optional[Tuple[int, bytes]], str]:
    """The next complete ``(opcode, body)`` record of ``bio`` before offset ``end``, or
    ``(None, why)``: ``why`` is "" at ``end``, else how the record is cut."""
    pos = bio.tell()
    if pos >= end:
        return None, ""
    head = bio.read(min(9, end - pos))
    if len(head) < 9:
        return None, f"a record header cut after {len(head)} of 9 bytes"
    op, length = head[0], int.from_bytes(head[1:], "little")
    if pos + 9 + length > end:
        return None, f"record 0x{op:02x} cut after {end - pos - 9} of {length} bytes"
    return (op, bio.read(length)), ""


def _chunk_records(body: bytes) -> List[Tuple[int, bytes]]:
    """The records inside a Chunk record's ``body`` (decompressed); ValueError if cut."""
    _, _, raw_size, crc = unpack_from("<QQQI", body, 0)
    compression, pos = _string(body, 28)
    (csize,) = unpack_from("<Q", body, pos)
    raw = decompress(body[pos + 8:pos + 8 + csize], compression, raw_size, crc)
    sub, out = BytesIO(raw), []
    while True:
        record, why = _next_record(sub, len(raw))
        if why:
            raise ValueError(f"inside a chunk: {why}")
        if record is None:
            return out
        out.append(record)


def read_records(path: Path, result: Recovery) -> Iterator[Tuple[str, Optional[int], Any]]:
    """Parse the MCAP file ``path`` linearly, one top-level record at a time, yielding
    ``("schema", id, (name, encoding, data))``, ``("channel", id, (schema_id, topic,
    message_encoding, metadata bytes))`` and ``("message", None, (channel_id, log_time_ns,
    data))`` in file order. At the end ``result.good_bytes`` is the offset after the last
    complete record and ``result.lost_reason`` why reading stopped there ("" if the file ends
    there). Raises :class:`BagError` if the file is not MCAP.
    """
    size = path.stat().st_size
    with path.open("rb") as bio:
        if bio.read(8) != MAGIC:
            raise BagError(f"{path} is not an MCAP file (bad magic)")
        result.good_bytes = 8
        while True:
            record, result.lost_reason = _next_record(bio, size)
            if record is None:
                return
            op, body = record
            try:
                parsed = [_parse(o, b) for o, b in (_chunk_records(body) if op == _CHUNK else [record])]
            except Exception as exc:  # any decoding failure (struct, lz4, zstd, ...) ends the good data
                result.lost_reason = f"malformed record 0x{op:02x}: {type(exc).__name__}: {exc}"
                return
            yield from filter(None, parsed)
            result.good_bytes = bio.tell()
            if op in (_FOOTER, _DATA_END):  # what follows is the summary (indexes): rebuilt
                result.good_bytes = size
                return


def _parse(op: int, body: bytes):
    """One record inside the data section -> ``(kind, key, value)`` or None (ignored)."""
    if op == _SCHEMA:
        (sid,) = unpack_from("<H", body, 0)
        name, pos = _string(body, 2)
        encoding, pos = _string(body, pos)
        data, _ = _string(body, pos)
        return "schema", sid, (name, encoding, data)
    if op == _CHANNEL:
        cid, sid = unpack_from("<HH", body, 0)
        topic, pos = _string(body, 4)
        encoding, pos = _string(body, pos)
        (n,) = unpack_from("<I", body, pos)
        return "channel", cid, (sid, topic, encoding, body[pos + 4:pos + 4 + n])
    if op == _MESSAGE:
        cid, _, log_time = unpack_from("<HIQ", body, 0)
        return "message", None, (cid, log_time, body[22:])
    return None  # header, message indexes, statistics...: rebuilt or not needed


def _opens(bag: Path) -> bool:
    try:
        with Reader(bag):
            return True
    except Exception:  # any reason: not a complete bag
        return False


def recover_bag(bag: os.PathLike | str) -> Recovery:
    """Rewrite the damaged bag directory ``bag`` as a complete bag (see module docs)."""
    bag = Path(bag).resolve()
    found = sorted(bag.glob("*.mcap")) if bag.is_dir() else []
    if len(found) != 1:
        raise BagError(f"{bag} holds {len(found)} .mcap files, not 1")
    result = Recovery(bag, file_size=found[0].stat().st_size)
    if (bag / "metadata.yaml").exists() and _opens(bag):
        result.complete = True
        return result
    work = bag / ".recover"
    shutil.rmtree(work, ignore_errors=True)  # a recovery that was interrupted
    work.mkdir()
    new = work / bag.name
    store = typestore()
    writer = Writer(new, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    schemas: Dict[int, str] = {}  # schema id -> message type
    conns: Dict[int, Any] = {}  # channel id -> the new bag's connection
    for kind, key, value in read_records(found[0], result):
        if kind == "schema":
            schemas[key] = value[0]
        elif kind == "channel" and key not in conns:
            sid, topic, encoding, meta = value
            msgtype = schemas.get(sid, "")
            if msgtype not in store.types:  # the recorder records only typestore types
                result.skipped.append(f"{topic} [{msgtype or 'no schema'}]")
                continue
            conns[key] = writer.add_connection(topic, msgtype, typestore=store, serialization_format=encoding,
                                               offered_qos_profiles=get_qos(meta))
            result.counts[topic] = 0
        elif kind == "message" and value[0] in conns:
            conn = conns[value[0]]
            writer.write(conn, value[1], value[2])
            result.counts[conn.topic] += 1
    writer.close()
    target = bag / f"{bag.name}.mcap"
    result.damaged = found[0].with_name(found[0].name + ".damaged")
    if result.damaged.exists():
        result.damaged.unlink()
    os.link(found[0], result.damaged)  # keep the damaged bytes under a second name first
    os.replace(new / target.name, target)  # then swap the complete file in, atomically
    if found[0] != target:
        found[0].unlink()
    os.replace(new / "metadata.yaml", bag / "metadata.yaml")  # last: the bag is complete
    shutil.rmtree(work)
    return result


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="agrefine bag", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("recover", help="rewrite the bag of a killed recorder as a complete bag")
    rec.add_argument("bag_dir", help="the bag directory, e.g. <run_dir>/bag")
    return p


def bag_main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI entry: ``bag_main(["recover", "runs/x/bag"])``; returns the exit status."""
    opts = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        result = recover_bag(opts.bag_dir)
    except (BagError, OSError) as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
        return 2
    print(result.report())
    return 0


if __name__ == "__main__":
    sys.exit(bag_main())
