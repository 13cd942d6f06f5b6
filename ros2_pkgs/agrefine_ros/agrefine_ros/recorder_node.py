"""Recorder node: writes every topic of the graph into a ROS 2 MCAP bag.

Console script ``recorder_node`` (``pkg: agrefine_ros, exec: recorder_node`` in a launch
file). There is no ``rosbag2_py`` on PyPI, so this node records with rclpy + ``rosbags``:

* every ``discovery_period`` s (0.5) it polls ``get_topic_names_and_types()``; for each new
  topic that has publishers it subscribes with ``raw=True`` (the CDR bytes rclpy receives,
  encapsulation header included, are exactly what a rosbag2 bag stores and are written
  as-is), ``RELIABLE`` (``BEST_EFFORT`` if some publisher is best effort), ``KEEP_LAST``
  :data:`QUEUE_DEPTH` (bounded memory under a flooding publisher; the loop's topics keep at
  most 20), and ``TRANSIENT_LOCAL`` if any publisher is transient_local, so latched messages that
  were published before the recorder joined are recorded too. The QoS is chosen when the
  topic is first seen;
* messages are written with their receive time (wall clock, ns) by ``rosbags.rosbag2.Writer``
  (storage ``mcap``, bag format version 9 as written and read by Jazzy's ``ros2 bag``; its files
  :class:`agrefine_ros.bag_files.SplitWriter`'s), with message definitions and RIHS01 type hashes
  from rosbags' Jazzy typestore; topics whose type that typestore lacks are skipped with a warning;
* in a namespace (``__ns:=/west``) only the topics under it are recorded (another graph of
  the same domain is not); in ``/``, every topic;
* the bag is ``<run_dir>/bag`` (:func:`agrefine_ros.run_dir.resolve_run_dir`: the parameter,
  else ``AGREFINE_RUN_DIR``, else ``$ROS_HOME/agrefine/<start>-<pgid>``);
* incremental: every ``flush_period`` s (2) the pending MCAP chunk is closed and written to
  disk (rosbags' MCAP writer otherwise keeps up to 1 MiB in memory), so a killed recorder
  leaves every message older than that on disk, in complete chunks (the file it was writing then
  lacks the MCAP summary, and the bag ``metadata.yaml``: ``agrefine bag recover BAG_DIR``,
  :mod:`agrefine_ros.bag_tool`, rewrites that file complete and writes it, as ``agrefine launch``
  does by itself for a recorder that died; :func:`read_bag` reads only complete bags);
* split as rosbag2 splits a bag (:mod:`agrefine_ros.bag_files`): ``bag_0.mcap``, ``bag_1.mcap``, …, a
  new file before the message that finds the current one at ``max_bag_size`` bytes (64 MiB; 0: one
  file) or ``max_bag_duration`` s after its first message (0: no limit), each file complete and
  readable alone once the next one starts; ``max_bag_files`` (0: all kept) deletes the oldest files
  beyond that many, so a recording of any length stays within about ``max_bag_files × max_bag_size``
  on disk; ``metadata.yaml`` lists the files kept once the bag is closed;
* bounded: once the bag's files on disk reach ``max_bytes`` (512 MiB) in all or the recording
  ``max_duration`` s (0 = no limit), recording stops (logged as an error, subscriptions
  dropped) and the bag is closed; the node keeps running until SIGINT/SIGTERM;
* SIGINT/SIGTERM stop the spin loop; the messages already received are written
  (:meth:`RecorderNode.take_pending`) and the bag is closed (metadata.yaml written). Exit
  status 0 after a clean close, 2 on a configuration error.

Parameters: :data:`PARAMETERS` (``agrefine node recorder --help``). The per-topic
"recording …" lines are DEBUG (``--ros-args --log-level recorder:=debug``).

:func:`read_bag` reads a bag back (tests, run summaries).
"""

from __future__ import annotations

import importlib
import os
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

# No agrefine.wire (nor .messages, which imports it): it would load numpy and cryptography,
# which this process never uses, into the start-up of every launch.
from .bag_files import BAG_VERSION, SplitWriter
from .params import Param, declare
from .rosenv import StopFlag, run_node, spin_until
from .run_dir import RUN_DIR_PARAM, resolve_run_dir

__all__ = ["BAG_VERSION", "PARAMETERS", "QUEUE_DEPTH", "RecorderNode", "main", "read_bag",
           "typestore"]

PARAMETERS = (
    RUN_DIR_PARAM,  # the bag is <run_dir>/bag
    Param("discovery_period", 0.5, "seconds between looks for new topics"),
    Param("status_period", 0.0, "seconds between per-topic message counts in the log (0: off)"),
    Param("exclude", [""], "topic names not to record"),
    Param("flush_period", 2.0, "seconds between writes of the pending MCAP chunk to disk"),
    Param("max_bytes", 512 * 2**20, "stop recording once the bag's files on disk reach this size in all"),
    Param("max_duration", 0.0, "stop recording after this many seconds (0: no limit)"),
    Param("max_bag_size", 64 * 2**20, "start a new bag file before a message that finds the current one at "
                                      "this size, bytes (0: one file)"),
    Param("max_bag_duration", 0.0, "start a new bag file this many seconds after the current one's first "
                                   "message (0: no limit)"),
    Param("max_bag_files", 0, "delete the oldest bag files beyond this many (0: keep all)"),
)
#: KEEP_LAST depth of each recording subscription.
QUEUE_DEPTH = 1000

_TYPESTORE = None


def typestore():
    """Rosbags' typestore for ROS 2 Jazzy (cached)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def read_bag(path: os.PathLike | str) -> Dict[str, List[Tuple[int, Any]]]:
    """Read a rosbag2 bag (a complete bag directory, all its files; or one ``.mcap`` file of it):
    ``{topic: [(timestamp_ns, message), ...]}`` in bag order.

    Messages are deserialized by rosbags (dataclass-like objects, e.g. ``msg.data``).
    Topics with connections but no messages map to an empty list.
    """
    store = typestore()
    result: Dict[str, List[Tuple[int, Any]]] = {}
    with Reader(Path(path)) as reader:
        for conn in reader.connections:
            result.setdefault(conn.topic, [])
        for conn, timestamp, raw in reader.messages():
            result[conn.topic].append((timestamp, store.deserialize_cdr(raw, conn.msgtype)))
    return result


def _bag_qos(profile: Any) -> Any:
    """Convert an rclpy QoSProfile to a rosbags Qos (for offered_qos_profiles)."""
    def t(d: Any) -> QosTime:
        ns = d.nanoseconds
        return QosTime(sec=ns // 10**9, nsec=ns % 10**9)

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=t(profile.deadline),
        lifespan=t(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=t(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def _import_type(name: str) -> Any:
    pkg, kind, cls = name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), cls)


class RecorderNode(Node):
    """A node that records every topic into ``<run_dir>/bag`` (see module docs)."""

    def __init__(self, node_name: str = "recorder", run_dir: Optional[str] = None) -> None:
        super().__init__(node_name)
        param = declare(self, PARAMETERS)
        self.max_bytes = int(param["max_bytes"])
        self.max_duration = float(param["max_duration"])
        self.started = time.monotonic()
        self.bag_path = resolve_run_dir(run_dir or param["run_dir"]).resolve() / "bag"
        self.exclude = {t for t in param["exclude"] if t}
        ns = self.get_namespace()
        self.prefix = "/" if ns == "/" else ns + "/"  # only topics under the node's namespace
        self.writer = SplitWriter(self.bag_path, max_file_bytes=int(param["max_bag_size"]),
                                  max_file_seconds=float(param["max_bag_duration"]),
                                  max_files=int(param["max_bag_files"]), on_split=self.split)
        self.writer.open()
        self.connections: Dict[str, Any] = {}
        self.recordings: Dict[str, Any] = {}  # topic -> its raw subscription
        self.counts: Dict[str, int] = {}
        self.skipped: set = set()
        self.closed = False
        self.get_logger().info(f"recording into {self.bag_path}")
        self.discover()
        wall = Clock(clock_type=ClockType.STEADY_TIME)  # discovery goes on under use_sim_time
        self.create_timer(param["discovery_period"], self.discover, clock=wall)
        self.create_timer(float(param["flush_period"]), self.flush, clock=wall)
        if param["status_period"] > 0:
            self.create_timer(param["status_period"], self.log_status, clock=wall)

    def split(self, closed, dropped) -> None:
        """A new bag file started (:class:`agrefine_ros.bag_files.SplitWriter`): say so."""
        gone = f"; deleted {', '.join(dropped)} (max_bag_files {self.writer.max_files})" if dropped else ""
        done = f"{closed.path.name} complete ({closed.message_count} messages, {closed.size} bytes); " if closed else ""
        self.get_logger().info(f"bag file {done}recording into {self.writer.current_path.name}{gone}")

    def flush(self) -> None:
        """Write the pending chunk to disk; stop recording at the size or duration cap."""
        if self.closed:
            return
        self.writer.flush()
        size = self.writer.disk_bytes
        if size >= self.max_bytes or 0 < self.max_duration <= time.monotonic() - self.started:
            self.get_logger().error(
                f"recording stopped: the bag reached {size} bytes (cap {self.max_bytes}) after "
                f"{time.monotonic() - self.started:.1f} s (cap {self.max_duration or 'none'} s); "
                "later messages are not recorded")
            self.close()

    def log_status(self) -> None:
        """Log ``status: /a=3 /b=1`` (messages recorded per topic)."""
        counts = " ".join(f"{t}={n}" for t, n in sorted(self.counts.items()))
        self.get_logger().info(f"status: {counts}")

    def discover(self) -> None:
        """Subscribe to every topic not seen before that has a publisher (until closed)."""
        if self.closed:
            return
        store = typestore()
        for topic, types in self.get_topic_names_and_types():
            if topic in self.recordings or topic in self.skipped or topic in self.exclude \
                    or not topic.startswith(self.prefix):
                continue
            if len(types) != 1:
                self.skipped.add(topic)
                self.get_logger().warning(f"skipping {topic}: several types {types}")
                continue
            msgtype = types[0]
            pubs = self.get_publishers_info_by_topic(topic)
            pubs = [p for p in pubs if p.node_name != self.get_name()
                    or p.node_namespace != self.get_namespace()]
            if not pubs:
                continue  # only subscribers so far; look again later
            if msgtype not in store.types:
                self.skipped.add(topic)
                self.get_logger().warning(f"skipping {topic}: type {msgtype} unknown to "
                                          "the rosbags Jazzy typestore")
                continue
            announced = {str(getattr(p, "topic_type_hash", "")) for p in pubs} - {""}
            if announced and announced != {store.hash_rihs01(msgtype)}:
                self.get_logger().warning(
                    f"{topic}: publishers announce type hash {sorted(announced)}, the rosbags "
                    f"typestore has {store.hash_rihs01(msgtype)}; recording anyway")
            latched = any(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for p in pubs)
            best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                              for p in pubs)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            self.connections[topic] = self.writer.add_connection(
                topic, msgtype, typestore=store,
                offered_qos_profiles=[_bag_qos(p.qos_profile) for p in pubs[:1]])
            self.counts[topic] = 0
            self.recordings[topic] = self.create_subscription(
                _import_type(msgtype), topic, self.writer_of(topic), qos, raw=True)
            self.get_logger().debug(
                f"recording {topic} [{msgtype}] "
                f"{'transient_local' if latched else 'volatile'}"
                f"{' best_effort' if best_effort else ''}")

    def writer_of(self, topic: str):
        """The subscription callback writing the raw messages of ``topic``."""
        def write(raw: bytes) -> None:
            if self.closed:
                return
            self.writer.write(self.connections[topic], time.time_ns(), raw)
            self.counts[topic] += 1
            if self.writer.disk_bytes >= self.max_bytes:
                self.flush()
        return write

    def take_pending(self, timeout: float = 0.5) -> int:
        """Write the messages already received but not yet taken (≤ ``timeout`` s); returns
        how many. Called on SIGINT/SIGTERM before the bag closes: the launch stops the
        recorder right after the coordinator exited, whose last messages were acknowledged
        (:func:`agrefine_ros.rosenv.drain`) but may still wait in the recorder's queues."""
        start, deadline, idle = sum(self.counts.values()), time.monotonic() + timeout, 0
        while idle < 3 and not self.closed and time.monotonic() < deadline:
            before = sum(self.counts.values())
            rclpy.spin_once(self, timeout_sec=0.0)  # one ready callback, if any
            idle = idle + 1 if sum(self.counts.values()) == before else 0  # a timer, or none
        return sum(self.counts.values()) - start

    def close(self) -> None:
        """Close the bag (writes the MCAP summary and metadata.yaml); idempotent."""
        if not self.closed:
            self.closed = True
            for sub in self.recordings.values():
                self.destroy_subscription(sub)
            self.writer.close()
            total = sum(self.counts.values())
            files, dropped = len(self.writer.files), len(self.writer.dropped)
            self.get_logger().info(
                f"closed {self.bag_path}: {total} messages on {len(self.counts)} topics"
                + (f" in {files} files" if files > 1 or dropped else "")
                + (f" ({dropped} older files deleted: max_bag_files {self.writer.max_files})" if dropped else ""))

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.close()
        super().destroy_node()


def _run(recorder: RecorderNode, stop: StopFlag) -> int:
    spin_until(recorder, lambda: False, None, stop)
    recorder.take_pending()
    recorder.close()  # here, not in the node's destruction: that is bounded (agrefine_ros.rosenv.TEARDOWN_SECONDS)
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``recorder_node``."""
    # Exception: rosbags' writer errors are its own (a bag already there, an unwritable run_dir).
    return run_node(RecorderNode, argv, "recorder", __doc__, PARAMETERS, _run, errors=(Exception,))

if __name__ == "__main__":
    sys.exit(main())
