"""``agrefine bag recover BAG_DIR``: make the bag of a killed recorder readable again.

A recorder killed with ``kill -9`` (:mod:`agrefine_ros.recorder_node`) leaves the files of its bag
(``BAG_DIR/bag_0.mcap``, ``bag_1.mcap``, …: :mod:`agrefine_ros.bag_files`) complete but the last,
the one it was writing, a sequence of complete MCAP chunks (one closed every ``flush_period`` s)
followed perhaps by a truncated record, without the MCAP summary and footer, and the bag without
``metadata.yaml``: neither the ``rosbags`` nor the ``mcap`` reader opens it. :func:`recover_bag`
reads each file linearly, record by record (schemas, channels and messages inside the chunks, as
written by ``rosbags``' MCAP writer). A file that ends with its summary and footer is complete and
kept as it is. Another stops at the first record that is incomplete or malformed (the *lost tail*:
those bytes are reported, not guessed at), and every message read is written into a new file with
``rosbags.rosbag2.Writer`` (summary, footer; same topics, types, offered QoS and timestamps). Then
``metadata.yaml`` lists every file in order (:func:`agrefine_ros.bag_files.bag_metadata`).

Never destructive: a new file is written into ``BAG_DIR/.recover/`` and moved in only once it is
complete. The damaged file is first hard-linked as ``<file>.damaged``, then the new MCAP replaces
it atomically (``os.replace``), keeping its name, then ``metadata.yaml`` appears (a bag with a
``metadata.yaml`` is complete). A bag that ``rosbags`` opens already is left alone.

Bounded on any file (a hostile bag is refused with :class:`BagError` before the work or
memory it would take; nothing is changed): the MCAP files and ``metadata.yaml`` must be
regular files (opened non-blocking, so a FIFO or a device never blocks); every record is
at most :data:`MAX_RECORD_BYTES` (checked on its length field, before reading it; records
the recovery does not need are skipped unread); a compressed chunk (``zstd``, ``lz4``)
declares at most :data:`MAX_RECORD_BYTES` of records and is decompressed with that
declared size as the output limit, and all of them together to at most
:data:`MAX_EXPANSION` times the file's size; at most :data:`MAX_CHANNELS` channels and as
many schemas; the channels' metadata (their offered QoS profiles) at most
:data:`MAX_METADATA_BYTES` in all, UTF-8, bounded YAML
(:func:`agrefine.bounded.load_yaml_bounded`) of well-typed profiles; names printable. The
work is then proportional to the file's size (each record read once, each chunk
decompressed once and parsed twice) and memory a small multiple of :data:`MAX_RECORD_BYTES`.
Before ``rosbags`` is asked whether the bag opens already (it reads whatever it is given),
``metadata.yaml`` must be bounded YAML naming exactly the bag's files, with no file compression
(else the bag is recovered), and the whole file, summary and footer included, passes the checks.

CLI (``argv`` starts after the word ``bag``)::

    bag recover BAG_DIR

prints one line per topic (``  /topic: N messages``), the complete files kept, the lost tail of
each file rewritten (bytes and offset) and where the damaged file is kept; exit 0 when recovered
or already complete, 2 (:data:`agrefine.exit_status.USER_ERROR`) with one line ``agrefine: error:
…`` when ``BAG_DIR`` has no MCAP file, a file is not an MCAP file at all, or one is refused.
"""

from __future__ import annotations

import argparse
import os
import shutil
import stat
import sys
from binascii import crc32
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from struct import error as StructError
from struct import unpack_from
from typing import Any, BinaryIO, Dict, Iterator, List, Optional, Sequence, Set, Tuple

import lz4.frame  # lz4 and zstd: rosbags' own decompressors (pinned in constraints.txt)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos

from agrefine.io.bounded import load_yaml_bounded
from agrefine.exit_status import SUCCESS, USER_ERROR

from .bag_files import BAG_VERSION, TopicCount, bag_files, bag_metadata, write_metadata
from .recorder_node import typestore

if sys.version_info >= (3, 14):
    from compression import zstd
else:  # as rosbags does
    from backports import zstd

__all__ = ["MAGIC", "MAX_CHANNELS", "MAX_EXPANSION", "MAX_METADATA_BYTES", "MAX_RECORD_BYTES",
           "BagError", "Recovery", "bag_main", "read_records", "recover_bag"]

#: The 8 bytes that open (and close) every MCAP file.
MAGIC = b"\x89MCAP0\r\n"
MAX_RECORD_BYTES = 64 * 2**20
"""Largest MCAP record, bytes (its length field): a chunk as stored, the records a chunk
declares once decompressed, so each schema, channel and message. The recorder's chunks hold
1 MiB of messages plus the one that crossed it; a signed document is at most 8 MiB."""
MAX_EXPANSION = 100
"""The compressed chunks of a file decompress to at most this many times its size, in total
(zstd makes 5-10x of the loop's messages). At this ratio the worst file, zstd chunks of empty
messages, costs the most work per byte of file to recover; still proportional to its size."""
MAX_CHANNELS = 1024
"""Distinct channel ids (topics) of a file; distinct schema ids, the same."""
MAX_METADATA_BYTES = 512 * 2**10
"""The metadata of a file's channels (their offered QoS profiles), bytes in all (the
recorder writes one profile per channel, ~300 bytes; this bounds the YAML parsed)."""
_METADATA_YAML_BYTES = 4 * 2**20  # metadata.yaml of a complete bag (~1 KB per topic)
_NAME_CHARS = 1024  # a topic, type or encoding name (printed in the report)
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_DATA_END = 0x0F
_READ = {_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK}  # the records whose body is read
_DECOMPRESSORS = {"zstd": zstd.ZstdDecompressor, "lz4": lz4.frame.LZ4FrameDecompressor}
_QOS_TIMES = ("deadline", "lifespan", "liveliness_lease_duration")
_QOS_ENUMS = ("history", "reliability", "durability", "liveliness")


class BagError(Exception):
    """BAG_DIR is not a recoverable bag (no or several MCAP files, not MCAP, refused)."""


@dataclass
class FileRecovery:
    """One file of the bag as :func:`read_records` read it: its size, the bytes read as complete
    records, why reading stopped before the end ("" if it did not), whether it ends with a summary
    and footer that rosbags may read (then it is kept as it is), its messages per topic, the receive
    times of its first and last, and where the damaged file is kept if it was rewritten."""

    path: Path
    file_size: int = 0
    good_bytes: int = 0
    lost_reason: str = ""
    closed: bool = False
    counts: Dict[str, int] = field(default_factory=dict)
    start: int = 2**63 - 1
    end: int = 0
    damaged: Optional[Path] = None
    keys: Dict[tuple, int] = field(default_factory=dict)  # messages per connection (topic, type, encoding, QoS)

    @property
    def lost_bytes(self) -> int:
        """Bytes of the truncated or malformed tail that were not recovered."""
        return self.file_size - self.good_bytes

    @property
    def complete(self) -> bool:
        return self.closed and not self.lost_reason

    def seen(self, topic: str, log_time: int) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.start, self.end = min(self.start, log_time), max(self.end, log_time)


@dataclass
class Recovery:
    """What :func:`recover_bag` found: its files (in the bag's order) and their messages per topic;
    ``file_size``, ``good_bytes``, ``lost_reason``, ``lost_bytes``, ``damaged`` are those of the
    last file rewritten (of a bag of one file: its file)."""

    bag: Path
    files: List[FileRecovery] = field(default_factory=list)
    skipped: List[str] = field(default_factory=list)  # channels of a type rosbags lacks
    complete: bool = False  # the bag opened already; nothing was changed

    @property
    def counts(self) -> Dict[str, int]:
        """Messages per topic in the bag's files."""
        total: Dict[str, int] = {}
        for f in self.files:
            for topic, n in f.counts.items():
                total[topic] = total.get(topic, 0) + n
        return total

    @property
    def rewritten(self) -> List[FileRecovery]:
        return [f for f in self.files if f.damaged is not None]

    def _last(self) -> FileRecovery:
        return (self.rewritten or self.files or [FileRecovery(self.bag)])[-1]

    file_size = property(lambda self: self._last().file_size)
    good_bytes = property(lambda self: self._last().good_bytes)
    lost_reason = property(lambda self: self._last().lost_reason)
    lost_bytes = property(lambda self: self._last().lost_bytes)
    damaged = property(lambda self: self._last().damaged)

    def report(self) -> str:
        """The lines ``agrefine bag recover`` prints."""
        if self.complete:
            return f"{self.bag}: complete (opens as a bag), nothing to recover"
        counts = self.counts
        lines = [f"recovered {sum(counts.values())} messages on {len(counts)} topics into {self.bag}:"]
        lines += [f"  {topic}: {n} messages" for topic, n in sorted(counts.items())]
        kept = [f.path.name for f in self.files if f.damaged is None]
        if kept:
            lines.append(f"kept as they are (complete): {', '.join(kept)}")
        several = len(self.files) > 1
        for f in self.rewritten:
            of = f" of {f.path.name}" if several else ""
            if f.lost_bytes:
                lines.append(f"lost: the last {f.lost_bytes} of {f.file_size} bytes{of} (from offset "
                             f"{f.good_bytes}: {f.lost_reason})")
            else:
                lines.append(f"lost: no bytes{of or ' of the file'} (all {f.file_size} are complete records)")
        if self.rewritten:
            lines.append("(what the recorder received after its last flush was never on disk)")
        else:
            lines.append("lost: nothing (every file is complete; metadata.yaml written)")
        if self.skipped:
            lines.append(f"skipped (type unknown to the rosbags Jazzy typestore): "
                         f"{', '.join(self.skipped)}")
        lines += [f"the damaged file is kept as {f.damaged}" for f in self.rewritten]
        return "\n".join(lines)


def _open_regular(path: Path) -> Tuple[BinaryIO, int]:
    """``(file, size)`` of ``path`` opened for reading; :class:`BagError` unless it is a regular
    file (opened with ``O_NONBLOCK``: a FIFO without a writer or a device never blocks)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError as exc:
        raise BagError(f"{path}: cannot open: {exc.strerror}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        kind = {stat.S_IFIFO: "a FIFO", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
                stat.S_IFSOCK: "a socket", stat.S_IFDIR: "a directory"}.get(stat.S_IFMT(st.st_mode), "special")
        raise BagError(f"{path}: not a regular file ({kind})")
    return os.fdopen(fd, "rb"), st.st_size


def _bytes(buf, pos: int) -> Tuple[memoryview, int]:
    (n,) = unpack_from("<I", buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise ValueError("string runs past its record")
    return buf[pos + 4:end], end


def _string(buf, pos: int) -> Tuple[str, int]:
    raw, end = _bytes(buf, pos)
    return str(raw, "utf-8"), end


def _next_record(bio: BinaryIO, pos: int, end: int,
                 path: Path) -> Tuple[Optional[Tuple[int, Optional[bytes]]], str, int]:
    """``(record, why, next)``: the next complete ``(opcode, body)`` record of ``bio`` (at
    offset ``pos``; offsets are counted here, ``tell()`` is a system call) before offset
    ``end`` and the offset after it; or ``(None, why, pos)``: ``why`` is "" at ``end``, else
    how the record is cut or why it is not one. ``body`` is None for a record the recovery
    does not need (skipped, not read). :class:`BagError` if the record is longer than
    :data:`MAX_RECORD_BYTES`."""
    if pos >= end:
        return None, "", pos
    head = bio.read(min(9, end - pos))
    if len(head) < 9:
        return None, f"a record header cut after {len(head)} of 9 bytes", pos
    op, length = head[0], int.from_bytes(head[1:], "little")
    if pos + 9 + length > end:
        return None, f"record 0x{op:02x} cut after {end - pos - 9} of {length} bytes", pos
    if op == 0:
        return None, "opcode 0x00, not an MCAP record (zeros?)", pos
    if length > MAX_RECORD_BYTES:
        raise BagError(f"{path}: record 0x{op:02x} at offset {pos} has {length} bytes, "
                       f"more than {MAX_RECORD_BYTES} (MAX_RECORD_BYTES)")
    if op not in _READ:
        bio.seek(length, os.SEEK_CUR)
        return (op, None), "", pos + 9 + length
    body = bio.read(length)
    if len(body) < length:  # the file shrank while being read
        return None, f"record 0x{op:02x} cut after {len(body)} of {length} bytes", pos
    return (op, body), "", pos + 9 + length


def _chunk_items(buf: memoryview, check: bool = False) -> Iterator[Tuple[str, Optional[int], Any]]:
    """The records of a chunk's decompressed ``buf`` parsed as :func:`_parse` does (None
    skipped); ValueError if one is cut or malformed. ``check``: only check, yield nothing."""
    pos, end = 0, len(buf)
    while pos < end:
        if end - pos < 9:
            raise ValueError(f"inside a chunk: a record header cut after {end - pos} of 9 bytes")
        op, length = unpack_from("<BQ", buf, pos)
        start, pos = pos + 9, pos + 9 + length
        if pos > end:
            raise ValueError(f"inside a chunk: record 0x{op:02x} cut after {end - start} of {length} bytes")
        if op == _MESSAGE:  # the bulk: parsed here, not through _parse
            if length < 22:
                raise ValueError(f"inside a chunk: message record of {length} bytes, less than 22")
            if not check:
                cid, _, log_time = unpack_from("<HIQ", buf, start)
                yield "message", None, (cid, log_time, buf[start + 22:pos])
        elif op == 0:
            raise ValueError("inside a chunk: opcode 0x00, not an MCAP record")
        elif op in (_SCHEMA, _CHANNEL):
            item = _parse(op, buf[start:pos])
            if not check:
                yield item


def _inflate(data: memoryview, compression: str, size: int) -> memoryview:
    """The ``size`` bytes that ``data`` decompresses to (``compression`` "", "zstd" or "lz4",
    one frame or several); at most ``size + 1`` bytes are ever produced: ValueError if it
    decompresses to anything but ``size`` bytes or cannot be decompressed."""
    if compression == "":
        if len(data) != size:
            raise ValueError(f"{len(data)} bytes of records, {size} declared")
        return data
    new = _DECOMPRESSORS.get(compression)
    if new is None:
        raise ValueError(f"unsupported chunk compression {compression[:40]!r}")
    out, rest = bytearray(), data
    while len(rest):
        frame = new()
        out += frame.decompress(rest, max_length=size + 1 - len(out))
        if len(out) > size:
            raise ValueError(f"decompresses to more than the {size} bytes declared")
        if not frame.eof:
            raise ValueError("compressed data cut")
        rest = frame.unused_data or b""
    if len(out) != size:
        raise ValueError(f"decompresses to {len(out)} bytes, not the {size} declared")
    return memoryview(out)


def _parse(op: int, body):
    """One record inside the data section -> ``(kind, key, value)`` or None (ignored)."""
    if op == _SCHEMA:
        (sid,) = unpack_from("<H", body, 0)
        name, pos = _string(body, 2)
        encoding, pos = _string(body, pos)
        _bytes(body, pos)  # the definition: not needed (the typestore has it)
        return "schema", sid, (name, encoding)
    if op == _CHANNEL:
        cid, sid = unpack_from("<HH", body, 0)
        topic, pos = _string(body, 4)
        encoding, pos = _string(body, pos)
        meta, _ = _bytes(body, pos)
        return "channel", cid, (sid, topic, encoding, meta)
    if op == _MESSAGE:
        if len(body) < 22:
            raise ValueError(f"message record of {len(body)} bytes, less than 22")
        cid, _, log_time = unpack_from("<HIQ", body, 0)
        return "message", None, (cid, log_time, body[22:])
    return None  # header, message indexes, statistics...: rebuilt or not needed


def _uint(value, what: str) -> int:
    if type(value) is not int or not 0 <= value < 2**64:
        raise ValueError(f"{what} is {str(value)[:40]!r}, not an integer in 0..2^64-1")
    return value


def _offered_qos(meta: memoryview, where: str) -> list:
    """The rosbags ``Qos`` list of a channel's ``metadata`` (an MCAP string map): its
    ``offered_qos_profiles`` entry, bounded YAML of well-typed profiles ([] without one).
    :class:`BagError` naming ``where`` for anything else."""
    pos, value = 0, None
    try:
        while pos < len(meta):
            key, pos = _string(meta, pos)
            text, pos = _string(meta, pos)
            if key == "offered_qos_profiles" and value is None:
                value = text
    except UnicodeDecodeError as exc:
        raise BagError(f"{where}: metadata is not UTF-8 ({exc.reason})") from None
    except (ValueError, StructError):
        raise BagError(f"{where}: metadata is not a map of strings (runs past its record)") from None
    if not value:
        return []
    profiles = load_yaml_bounded(value, MAX_METADATA_BYTES, source=f"{where}: offered_qos_profiles",
                                 error=BagError)
    try:
        if not isinstance(profiles, list):
            raise ValueError(f"a {type(profiles).__name__}, not a list of profiles")
        for i, item in enumerate(profiles):
            if not isinstance(item, dict):
                raise ValueError(f"profile {i} is a {type(item).__name__}, not a mapping")
            _uint(item.get("depth"), f"profile {i}: depth")
            for key in _QOS_TIMES:
                t = item.get(key)
                if not isinstance(t, dict):
                    raise ValueError(f"profile {i}: {key} is not a mapping of sec and nsec")
                _uint(t.get("sec"), f"profile {i}: {key}.sec")
                _uint(t.get("nsec"), f"profile {i}: {key}.nsec")
            for key in _QOS_ENUMS:
                if type(item.get(key)) not in (int, str):
                    raise ValueError(f"profile {i}: {key} is missing or neither a name nor a number")
            if type(item.get("avoid_ros_namespace_conventions")) is not bool:
                raise ValueError(f"profile {i}: avoid_ros_namespace_conventions is not true or false")
    except ValueError as exc:
        raise BagError(f"{where}: offered_qos_profiles: {exc}") from None
    return parse_qos(profiles)


def _check_names(where: str, *names: str) -> None:
    """:class:`BagError` naming ``where`` unless each name is printable and short."""
    if not all(len(name) <= _NAME_CHARS and name.isprintable() for name in names):
        raise BagError(f"{where}: a name with unprintable characters or longer than {_NAME_CHARS}")


class _Scan:
    """The bounds of one pass over a file: channel and schema ids seen, bytes decompressed."""

    def __init__(self, path: Path, size: int):
        self.path, self.size = path, size
        self.inflated = 0  # bytes the compressed chunks declare
        self.metadata = 0  # bytes of the channels' metadata
        self.schemas: Set[int] = set()
        self.channels: Set[int] = set()

    def chunk(self, body: bytes, offset: int) -> memoryview:
        """The records of a Chunk record's ``body``, decompressed within the bounds;
        ValueError if malformed, :class:`BagError` past a bound."""
        body = memoryview(body)
        _, _, raw_size, crc = unpack_from("<QQQI", body, 0)
        compression, pos = _string(body, 28)
        (csize,) = unpack_from("<Q", body, pos)
        data = body[pos + 8:pos + 8 + csize]
        if len(data) != csize:
            raise ValueError(f"{csize} compressed bytes declared, {len(data)} in the record")
        if compression:
            if raw_size > MAX_RECORD_BYTES:
                raise BagError(f"{self.path}: the chunk at offset {offset} declares {raw_size} bytes of "
                               f"records, more than {MAX_RECORD_BYTES} (MAX_RECORD_BYTES)")
            if self.inflated + raw_size > MAX_EXPANSION * self.size:
                raise BagError(f"{self.path}: the chunks up to offset {offset} decompress to "
                               f"{self.inflated + raw_size} bytes, more than {MAX_EXPANSION} times the "
                               f"file's {self.size} (MAX_EXPANSION)")
            self.inflated += raw_size
        raw = _inflate(data, compression, raw_size)
        if crc and crc32(raw) != crc:
            raise ValueError("chunk checksum mismatch")
        return raw

    def admit(self, item):
        """``item`` of :func:`_parse` as :func:`read_records` yields it, or None (a repeated
        schema or channel); a first channel's metadata is read as QoS. :class:`BagError` past
        :data:`MAX_CHANNELS` or on malformed metadata."""
        kind, key, value = item
        if kind == "schema":
            if key in self.schemas:
                return None
            if len(self.schemas) >= MAX_CHANNELS:
                raise BagError(f"{self.path}: more than {MAX_CHANNELS} schemas (MAX_CHANNELS)")
            self.schemas.add(key)
            _check_names(f"{self.path}: schema {key} ({value[0][:80]!r})", *value)
        elif kind == "channel":
            if key in self.channels:
                return None
            if len(self.channels) >= MAX_CHANNELS:
                raise BagError(f"{self.path}: more than {MAX_CHANNELS} channels (MAX_CHANNELS)")
            self.channels.add(key)
            sid, topic, encoding, meta = value
            where = f"{self.path}: channel {key} ({topic[:80]!r})"
            self.metadata += len(meta)
            if self.metadata > MAX_METADATA_BYTES:
                raise BagError(f"{where}: the channels' metadata takes more than {MAX_METADATA_BYTES} "
                               "bytes in all (MAX_METADATA_BYTES)")
            _check_names(where, topic, encoding)
            return kind, key, (sid, topic, encoding, _offered_qos(meta, where))
        return item


def read_records(path: Path, result: FileRecovery) -> Iterator[Tuple[str, Optional[int], Any]]:
    """Parse the MCAP file ``path`` linearly, one top-level record at a time, yielding
    ``("schema", id, (name, encoding))`` and ``("channel", id, (schema_id, topic,
    message_encoding, offered QoS profiles))`` once per id, and ``("message", None,
    (channel_id, log_time_ns, data))`` in file order; a chunk's records only once the whole
    chunk has been read. At the end ``result.good_bytes`` is the offset after the last complete
    record, ``result.lost_reason`` why reading stopped there ("" if the file ends there) and
    ``result.closed`` whether the file ends with a summary and footer that passed the same
    bounds. Raises :class:`BagError` if the file is not MCAP or is refused (module docs).
    """
    bio, size = _open_regular(path)
    with bio:
        if bio.read(8) != MAGIC:
            raise BagError(f"{path} is not an MCAP file (bad magic)")
        result.good_bytes, scan, offset = 8, _Scan(path, size), 8
        while True:
            record, result.lost_reason, end = _next_record(bio, offset, size, path)
            if record is None:
                return
            op, body = record
            if body is None and op != _DATA_END:  # skipped unread: nothing to parse
                result.good_bytes = offset = end
                continue
            try:
                if op == _CHUNK:
                    raw = scan.chunk(body, offset)
                    for _ in _chunk_items(raw, check=True):  # the whole chunk or none of it
                        pass
                    items = _chunk_items(raw)
                else:
                    items = [item] if (item := _parse(op, body)) is not None else []
            except BagError:
                raise
            except Exception as exc:  # any decoding failure (struct, lz4, zstd, ...) ends the good data
                result.lost_reason = f"malformed record 0x{op:02x}: {type(exc).__name__}: {exc}"
                return
            for item in items:
                if item[0] == "message" or (item := scan.admit(item)) is not None:
                    yield item
            result.good_bytes = offset = end
            if op in (_FOOTER, _DATA_END):  # what follows is the summary (indexes): rebuilt
                result.good_bytes = size
                result.closed = _summary(bio, offset, size, path, op, body)
                return


def _summary(bio: BinaryIO, pos: int, size: int, path: Path, op: int, body: Optional[bytes]) -> bool:
    """Whether what follows the data section (ended by the record ``op``, Data End or a
    Footer, just read; ``bio`` at offset ``pos``) is a summary and footer ``rosbags`` may read: records within the
    bounds, schemas and channels as :func:`read_records` checks them, a footer whose summary
    offset is 0 or the record after Data End, then the magic that ends the file.
    :class:`BagError` past a bound."""
    scan, start = _Scan(path, size), (pos if op == _DATA_END else 0)
    while op != _FOOTER:
        record, _, pos = _next_record(bio, pos, size, path)
        if record is None:
            return False
        op, body = record
        if op in (_SCHEMA, _CHANNEL):
            try:
                item = _parse(op, body)
            except Exception:  # malformed: rosbags will not open it; the recovery ignores it
                return False
            scan.admit(item)
    if len(body) != 20 or pos != size - 8 or bio.read(8) != MAGIC:
        return False
    return unpack_from("<Q", body, 0)[0] in (0, start)


def _metadata_fits(bag: Path, files: List[Path]) -> bool:
    """Whether ``bag/metadata.yaml`` is one ``rosbags`` may read safely: bounded YAML naming
    exactly ``files`` (in that order), storage ``mcap``, no file or message compression, at most
    :data:`MAX_CHANNELS` topics. :class:`BagError` if it is not a regular file."""
    bio, size = _open_regular(bag / "metadata.yaml")
    with bio:
        if size > _METADATA_YAML_BYTES:
            return False
        text = bio.read(_METADATA_YAML_BYTES + 1)
    try:
        doc = load_yaml_bounded(text, _METADATA_YAML_BYTES, error=BagError)
    except BagError:
        return False
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        return False
    listed, topics = info.get("relative_file_paths"), info.get("topics_with_message_count")
    return (info.get("storage_identifier") == "mcap" and isinstance(listed, list)
            and all(isinstance(x, str) for x in listed)
            and [PurePath(x).name for x in listed] == [f.name for f in files]
            and info.get("compression_mode", "") in ("", "none", "NONE", None)
            and isinstance(topics, list) and len(topics) <= MAX_CHANNELS)


def _opens(bag: Path) -> bool:
    try:
        with Reader(bag):
            return True
    except Exception:  # any reason: not a complete bag
        return False


def _is_complete(bag: Path, files: List[Path]) -> bool:
    """A bag ``rosbags`` opens, asked only once its files passed the bounds (module docs)."""
    if not os.path.lexists(bag / "metadata.yaml") or not _metadata_fits(bag, files):
        return False
    for path in files:
        probe = FileRecovery(path)
        for _ in read_records(path, probe):
            pass
        if not probe.complete:
            return False
    return _opens(bag)


class _Topics:
    """The connections of a bag's files as :func:`read_records` yields them, with their message types
    (typestore types only), one per (topic, type, encoding, QoS) as rosbags adds a connection once."""

    def __init__(self, result: Recovery):
        self.result, self.store = result, typestore()
        self.topics: Dict[tuple, TopicCount] = {}

    def key(self, schemas: Dict[int, str], value) -> Optional[tuple]:
        """The key of a channel record's connection; None (skipped) if its type is not in the typestore."""
        sid, topic, encoding, qos = value
        msgtype = schemas.get(sid, "")
        if msgtype not in self.store.types:  # the recorder records only typestore types
            skipped = f"{topic} [{msgtype or 'no schema'}]"
            if skipped not in self.result.skipped:
                self.result.skipped.append(skipped)
            return None
        key = (topic, msgtype, encoding, tuple(qos))
        if key not in self.topics:
            self.topics[key] = TopicCount(topic, msgtype, encoding, list(qos), self.store.hash_rihs01(msgtype))
        return key

    def counted(self, files: List[FileRecovery]) -> List[TopicCount]:
        """Every connection with its messages in ``files``."""
        for key, t in self.topics.items():
            t.count = sum(f.keys.get(key, 0) for f in files)
        return list(self.topics.values())


def _read(path: Path, found: FileRecovery, topics: _Topics, writer: Any = None) -> None:
    """Read ``path`` (one bounded pass, :func:`read_records`) into ``found``: its messages per topic
    and connection, the times of the first and last; with ``writer`` (rosbags' Writer), write them."""
    schemas: Dict[int, str] = {}
    keys: Dict[int, Optional[tuple]] = {}  # channel id -> connection key
    conns: Dict[tuple, Any] = {}  # connection key -> the writer's connection
    for kind, key, value in read_records(path, found):
        if kind == "schema":
            schemas[key] = value[0]
        elif kind == "channel":
            same = keys[key] = topics.key(schemas, value)
            if same is None:
                continue
            found.counts.setdefault(same[0], 0)
            if writer is not None and same not in conns:
                t = topics.topics[same]
                conns[same] = writer.add_connection(t.topic, t.msgtype, typestore=topics.store,
                                                    serialization_format=t.serialization_format,
                                                    offered_qos_profiles=t.offered_qos_profiles)
        elif kind == "message" and keys.get(value[0]) is not None:
            same = keys[value[0]]
            if writer is not None:
                writer.write(conns[same], value[1], value[2])
            found.seen(same[0], value[1])
            found.keys[same] = found.keys.get(same, 0) + 1


def recover_bag(bag: os.PathLike | str) -> Recovery:
    """Rewrite the damaged bag directory ``bag`` as a complete bag (see module docs)."""
    bag = Path(bag).resolve()
    found = bag_files(bag) if bag.is_dir() else []
    if not found:
        raise BagError(f"{bag} holds no .mcap file")
    sizes = []
    for path in found:
        bio, size = _open_regular(path)
        bio.close()
        sizes.append(size)
    result = Recovery(bag, files=[FileRecovery(p, file_size=n) for p, n in zip(found, sizes)])
    if _is_complete(bag, found):
        result.complete = True
        return result
    work = bag / ".recover"
    shutil.rmtree(work, ignore_errors=True)  # a recovery that was interrupted
    work.mkdir()
    topics, new = _Topics(result), {}
    try:
        for i, (path, size) in enumerate(zip(found, sizes)):
            _read(path, result.files[i], topics)
            if result.files[i].complete:
                continue  # kept as it is
            result.files[i] = FileRecovery(path, file_size=size)  # read again, written into a new file
            with Writer(work / path.stem, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as writer:
                _read(path, result.files[i], topics, writer)
            new[i] = work / path.stem / path.name
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)  # refused or failed: the bag is as it was
        raise
    for i, written in new.items():
        file = result.files[i]
        file.damaged = file.path.with_name(file.path.name + ".damaged")
        if file.damaged.exists():
            file.damaged.unlink()
        os.link(file.path, file.damaged)  # keep the damaged bytes under a second name first
        os.replace(written, file.path)  # then swap the complete file in, atomically
    write_metadata(bag, bag_metadata([(f.path.name, f.start, f.end, sum(f.keys.values())) for f in result.files],
                                     topics.counted(result.files)))  # last: the bag is complete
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
        print(f"agrefine: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return USER_ERROR
    print(result.report())
    return SUCCESS


if __name__ == "__main__":
    sys.exit(bag_main())
