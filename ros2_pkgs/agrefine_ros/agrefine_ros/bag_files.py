"""A rosbag2 bag of MCAP files split by size or duration, as rosbag2's ``max_bag_size`` and
``max_bag_duration`` split one.

The bag directory ``<bag>`` holds ``<bag>_0.mcap``, ``<bag>_1.mcap``, … (rosbag2's names; ``<bag>``
is the directory's name) and, once the bag is closed, one ``metadata.yaml`` (rosbag2 version 9, as
Jazzy's ``ros2 bag`` reads it) listing them in order, each with its start, duration and message count,
and each topic with its count over them all. Rosbag2's rule: a new file starts before the message
that finds the current one at ``max_file_bytes`` or more (on disk plus the chunk not yet written), or
``max_file_seconds`` or more after the current file's first message (receive time stamps); a file
therefore holds at most that and one message more. Each file, once closed, is a complete MCAP file of
its own (the schemas and channels of every connection, its messages, summary and footer): readable
alone (``rosbags.rosbag2.Reader(file)``, the ``mcap`` library). The file being written is closed at
the next split or when the bag is: a killed recorder leaves the files before it complete and that
one as the chunks flushed so far, and no ``metadata.yaml`` (``agrefine bag recover``,
:mod:`agrefine_ros.bag_tool`, rewrites that file and writes it).

``max_files``: when a new file starts and more than that many would be on disk, the oldest are
deleted (their messages are gone; ``metadata.yaml`` lists the files kept, and the topics' counts are
theirs), so the bag's disk use stays below about ``max_files × max_file_bytes``. 0: every file kept.

Built on rosbags' ``Writer`` (connections, message definitions, type hashes, QoS) with its storage
replaced by :class:`_SplitStorage`: one rosbags ``McapWriter`` per file (rosbags 0.11, pinned).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapWriter
from ruamel.yaml import YAML

__all__ = ["BAG_VERSION", "BagFile", "SplitWriter", "TopicCount", "bag_files", "bag_metadata", "file_name",
           "write_metadata"]

#: rosbag2 metadata version written (Jazzy's rosbag2 writes and reads version 9).
BAG_VERSION = 9
_INDEXED = re.compile(r"_(\d+)\.mcap$")
_NO_MESSAGE = 2**63 - 1  # McapWriter's start time of a file without messages


def file_name(bag: Path, index: int) -> Path:
    """``<bag>/<bag name>_<index>.mcap``: rosbag2's name of the bag's file ``index``."""
    return bag / f"{bag.name}_{index}.mcap"


def bag_files(bag: Path) -> List[Path]:
    """The ``.mcap`` files of the bag directory ``bag`` in the bag's order: by the index of rosbag2's
    ``<name>_<index>.mcap``, then the others by name."""
    def key(p: Path) -> Tuple[int, int, str]:
        m = _INDEXED.search(p.name)
        return (0, int(m.group(1)), p.name) if m else (1, 0, p.name)
    return sorted((p for p in Path(bag).glob("*.mcap")), key=key)


@dataclass
class BagFile:
    """A closed file of a bag: its ``path``, the receive times (ns) of its first and last message, its
    messages per connection id (``counts``) and its size in bytes."""

    path: Path
    start: int
    end: int
    counts: Dict[int, int]
    size: int

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


@dataclass
class TopicCount:
    """A topic of a bag's metadata: ``topic``, ``msgtype``, ``serialization_format``, the offered QoS
    profiles (rosbags ``Qos``), the type hash and its messages over the files listed."""

    topic: str
    msgtype: str
    serialization_format: str
    offered_qos_profiles: list
    digest: str
    count: int = 0


def bag_metadata(files: Sequence[Tuple[str, int, int, int]], topics: Sequence[TopicCount],
                 version: int = BAG_VERSION) -> dict:
    """The ``rosbag2_bagfile_information`` of a bag of ``files`` ``[(name, start ns, end ns, messages)]``
    (in order) and ``topics``, laid out as rosbags' Writer writes it (start ``2**63 - 1`` for a file
    without messages)."""
    starts = [s for _, s, _, n in files if n]
    ends = [e for _, _, e, n in files if n]
    start = min(starts) if starts else _NO_MESSAGE
    duration = max(0, (max(ends) if ends else 0) - start)
    return {
        "version": version,
        "storage_identifier": "mcap",
        "relative_file_paths": [name for name, *_ in files],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(n for *_, n in files),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.topic, "type": t.msgtype, "serialization_format": t.serialization_format,
                                "offered_qos_profiles": dump_qos_v9(list(t.offered_qos_profiles)),
                                "type_description_hash": t.digest},
             "message_count": t.count}
            for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": s},
                   "duration": {"nanoseconds": max(0, e - s) if n else 0}, "message_count": n}
                  for name, s, e, n in files],
        "custom_data": None,
        "ros_distro": "rosbags",
    }


def _yaml(doc: dict) -> str:
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    out = StringIO()
    yaml.dump(doc, out)
    return out.getvalue()


def write_metadata(bag: Path, info: dict) -> Path:
    """Write ``<bag>/metadata.yaml`` of ``info`` (:func:`bag_metadata`) atomically (written aside,
    then renamed: a bag with a ``metadata.yaml`` is complete)."""
    path = Path(bag) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(_yaml({"rosbag2_bagfile_information": info}), "utf8")
    os.replace(tmp, path)
    return path


class _FileName:
    """What rosbags' ``McapWriter(path, …)`` needs of ``path`` to write the file ``file``: it opens
    ``path / f"{path.name}.mcap"``."""

    def __init__(self, file: Path):
        self.file, self.name = file, file.stem

    def __truediv__(self, _name: str) -> Path:
        return self.file


class _SplitStorage:
    """rosbags' storage protocol (``add_msgtype``, ``add_connection``, ``write``, ``close``, ``abort``)
    over the files of a :class:`SplitWriter`."""

    def __init__(self, bag: "SplitWriter"):
        self.bag = bag
        bag._open_file()

    @property
    def path(self) -> Path:
        return self.bag.current_path

    def add_msgtype(self, connection: Any) -> None:
        self.bag._msgtypes.append(connection)
        self.bag.current.add_msgtype(connection)

    def add_connection(self, connection: Any, offered_qos_profiles: str) -> None:
        self.bag._channels.append((connection, offered_qos_profiles))
        self.bag.current.add_connection(connection, offered_qos_profiles)

    def write(self, connection: Any, timestamp: int, data: Any) -> None:
        self.bag._write(connection, timestamp, data)

    def close(self, version: int, metadata: str) -> None:  # noqa: ARG002  (Writer.close: not used)
        self.bag.close()

    def abort(self) -> None:
        if self.bag.current is not None:
            self.bag.current.abort()


@dataclass
class SplitWriter:
    """Writes the bag directory ``path`` (new) as files split by size, duration, and the last
    ``max_files`` kept (see the module docstring; each 0: no limit). :meth:`add_connection` and
    :meth:`write` as rosbags' ``Writer``; :meth:`flush` writes the pending chunk to disk;
    :meth:`close` closes the file being written and writes ``metadata.yaml``. ``on_split(closed, dropped)``
    is told each file closed by a split and the names of the files deleted then. ``rosbags``'
    ``WriterError`` if ``path`` exists."""

    path: Path
    max_file_bytes: int = 0
    max_file_seconds: float = 0.0
    max_files: int = 0
    files: List[BagFile] = field(default_factory=list)  # closed and kept, in order
    dropped: List[str] = field(default_factory=list)    # names of the files deleted (max_files)
    current: Optional[McapWriter] = None
    current_path: Optional[Path] = None
    closed: bool = False
    on_split: Optional[Callable[[BagFile, List[str]], None]] = None

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if min(self.max_file_bytes, self.max_file_seconds, self.max_files) < 0:
            raise ValueError("the bag's file size, duration and count limits must be >= 0 (0: none)")
        self.writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.writer.STORAGE_PLUGINS = {StoragePlugin.MCAP: lambda _path, _mode: _SplitStorage(self)}
        self._msgtypes: List[Any] = []   # one connection per message type, in the order added
        self._channels: List[Tuple[Any, str]] = []  # every connection with its dumped QoS
        self._index = -1
        self._first: Optional[int] = None  # receive time of the current file's first message

    # -- the bag ----------------------------------------------------------------------------------

    def open(self) -> "SplitWriter":
        """Create the directory and its first file."""
        self.writer.open()
        return self

    def add_connection(self, topic: str, msgtype: str, **kwargs: Any) -> Any:
        """A connection (rosbags ``Writer.add_connection``); in every file from the current one on."""
        return self.writer.add_connection(topic, msgtype, **kwargs)

    def write(self, connection: Any, timestamp: int, data: Any) -> None:
        """Write a message (``timestamp``: its receive time, ns), in a new file if one is due."""
        self.writer.write(connection, timestamp, data)

    @property
    def file_bytes(self) -> int:
        """The current file's size: on disk and in the chunk not yet written."""
        cur = self.current
        return 0 if cur is None else cur.bio.tell() + cur.chunk.bio.tell()

    @property
    def disk_bytes(self) -> int:
        """The bag's size: the files kept and the current one (:attr:`file_bytes`)."""
        return sum(f.size for f in self.files) + self.file_bytes

    def flush(self) -> None:
        """Write the pending chunk of the current file to disk (complete chunks only)."""
        cur = self.current
        if cur is not None:
            if cur.chunk.bio.tell():
                cur.close_chunk()
            cur.bio.flush()

    def close(self) -> Path:
        """Close the current file and write ``metadata.yaml`` (idempotent); its path."""
        if not self.closed:
            self.closed = True
            self._close_file()
            write_metadata(self.path, self.metadata())
        return self.path / "metadata.yaml"

    def metadata(self) -> dict:
        """:func:`bag_metadata` of the closed files kept."""
        counts: Dict[int, int] = {}
        for f in self.files:
            for cid, n in f.counts.items():
                counts[cid] = counts.get(cid, 0) + n
        topics = [TopicCount(c.topic, c.msgtype, c.ext.serialization_format, c.ext.offered_qos_profiles,
                             c.digest, counts.get(c.id, 0)) for c in self.writer.connections]
        return bag_metadata([(f.path.name, f.start, f.end, f.message_count) for f in self.files], topics)

    # -- the files --------------------------------------------------------------------------------

    def _write(self, connection: Any, timestamp: int, data: Any) -> None:
        if self._first is not None and (
                (self.max_file_bytes and self.file_bytes >= self.max_file_bytes)
                or (self.max_file_seconds and timestamp - self._first >= self.max_file_seconds * 1e9)):
            self._split()
        self.current.write(connection, timestamp, data)
        if self._first is None:
            self._first = timestamp

    def _split(self) -> None:
        self._close_file()
        self._open_file()
        dropped = []
        while self.max_files and len(self.files) + 1 > self.max_files:
            old = self.files.pop(0)
            old.path.unlink()
            dropped.append(old.path.name)
        self.dropped += dropped
        if self.on_split is not None:
            self.on_split(self.files[-1] if self.files else None, dropped)

    def _open_file(self) -> None:
        self._index += 1
        self.current_path = file_name(self.path, self._index)
        self.current = McapWriter(_FileName(self.current_path), CompressionMode.NONE)
        for conn in self._msgtypes:
            self.current.add_msgtype(conn)
        for conn, qos in self._channels:
            self.current.add_connection(conn, qos)
        self._first = None

    def _close_file(self) -> None:
        cur, self.current = self.current, None
        if cur is None:
            return
        counts = {cid: n for cid, n in cur.channel_stats.items()}
        start, end = cur.message_start_time, cur.message_end_time
        topics = [TopicCount(c.topic, c.msgtype, c.ext.serialization_format, c.ext.offered_qos_profiles,
                             c.digest, counts.get(c.id, 0)) for c, _ in self._channels]
        own = bag_metadata([(self.current_path.name, start, end, sum(counts.values()))], topics)
        cur.close(BAG_VERSION, _yaml(own).strip())  # a file readable alone carries its own metadata
        self.files.append(BagFile(self.current_path, start, end, counts, self.current_path.stat().st_size))
