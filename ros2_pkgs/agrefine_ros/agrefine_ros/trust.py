"""What a node trusts: its keystore, the envelopes it signs and checks, its unique topics.

* :data:`KEYSTORE_PARAM`: the ``keystore`` parameter every node declares (in its
  ``PARAMETERS`` table; default ``$AGREFINE_KEYSTORE``, else the run's keystore,
  :func:`agrefine_ros.run_keys.node_keystore`; a node without one exits 2).
* :class:`NodeTrust` opens that keystore (refused at start unless it holds every principal of
  the problem: :meth:`agrefine.trust.signing.Keystore.require`), signs the documents the node
  publishes as its principal into its run (:class:`agrefine.trust.signing.Signer`,
  :mod:`agrefine.trust.run`) and checks the ones it receives
  (:class:`agrefine.trust.signing.Verifier`): an unsigned, wrongly signed, replayed, other-run
  or malformed message raises :class:`~agrefine.errors.MessageFormatError` and the node refuses
  it. Envelopes name the topic fully qualified (``Node.resolve_topic_name``: in the node's
  namespace, remaps applied), so a message of one graph is refused in another (``/west`` vs
  ``/east``).
* :meth:`NodeTrust.subscribe` reads a signed topic so that a refused message never displaces an
  accepted one: the reader's queue is deep (:data:`agrefine.wire.topics.READER_DEPTH`; a
  KEEP_LAST 1 queue is overwritten by a flood before the node sees the genuine sample) and each
  wake-up takes what is queued (up to :data:`DRAIN` messages) without a trip through the
  executor, so the node keeps up with a flood (refusing one costs a hash, a parse or a signature
  check: :mod:`agrefine.trust.signing`).
* :class:`Refusals` counts refused messages per topic: the first :data:`REPORTED` of each
  :data:`WINDOW` s are logged and reported one by one, the rest summed; above
  :data:`FLOOD_RATE` per second the topic is *flooded*, reported on ``diagnostics`` (ERROR, key
  ``flood``) with the topic's publishers (node and GID: rclpy does not say which publisher sent
  a sample, so every publisher of the topic is named).
* :func:`second_publishers` lists the publishers on a unique node's topics that are not
  its own (the coordinator, the simulator and each subsystem are unique in a graph);
  :func:`flag_second_publishers` turns them into the ERROR that nodes report on
  ``diagnostics``.

See :mod:`agrefine.trust.signing` for the envelope and docs/trust.md for how this maps onto SROS2.
"""
from __future__ import annotations

import os
import time
from typing import Any, Callable, Dict, Iterable, List, Optional, Tuple, Union

from std_msgs.msg import String

from agrefine import wire
from agrefine.errors import KeystoreError
from agrefine.trust.signing import Keystore, Signed, Signer, Verifier, keystore_principals

from .messages import qos_profile
from .params import Param
from .run_keys import KEYSTORE_ENV, NO_KEYSTORE

__all__ = ["DRAIN", "FLOOD_RATE", "KEYSTORE_ENV", "KEYSTORE_PARAM", "NodeTrust", "REPORTED", "Refusals",
           "WINDOW", "flag_flood", "flag_second_publishers", "second_publishers"]

KEYSTORE_PARAM = Param("keystore", "", "keystore directory (default $AGREFINE_KEYSTORE, else the "
                                       "keystore its launch made for the run; make one with "
                                       "`agrefine keys init DIR --problem FILE`)")
#: Messages a subscription takes per wake-up beyond the one the executor hands it.
DRAIN = 1000
#: Seconds of one reporting window of :class:`Refusals`.
WINDOW = 5.0
#: Refusals per topic reported one by one in each window (the rest are counted).
REPORTED = 10
#: Refusals per second (over a window) above which a topic is reported flooded.
FLOOD_RATE = 10.0

_USE_RUN = object()


class NodeTrust:
    """The signer and verifier of ``node`` (principal ``principal``) for ``problem``.

    ``keystore`` is the node's ``keystore`` parameter; raises
    :class:`~agrefine.errors.KeystoreError` (a user error) if neither it nor
    ``$AGREFINE_KEYSTORE`` names a readable keystore holding the principal's private key and
    the public key of every principal of ``problem``. :attr:`run` is the run it signs into and
    checks against (``""`` until the node knows it).
    """

    def __init__(self, node: Any, principal: str, problem: Any, keystore: str):
        path = keystore or os.environ.get(KEYSTORE_ENV, "")
        if not path:
            raise KeystoreError(NO_KEYSTORE)
        self.keystore = Keystore(path)
        self.keystore.require(keystore_principals([s.name for s in problem.subsystems]),
                              f"problem {problem.name}")
        self.principal = principal
        self.signer = Signer(self.keystore, principal, problem.hash)
        self.verifier = Verifier(self.keystore, problem.hash)
        self.node, self.resolve = node, node.resolve_topic_name
        self.refusals = Refusals()

    @property
    def run(self) -> str:
        """The run this node signs into and accepts (``""``: none yet)."""
        return self.signer.run

    @run.setter
    def run(self, value: str) -> None:
        self.signer.run = str(value)

    def sign(self, topic: str, body: Any) -> String:
        """The std_msgs/String envelope of ``body`` for ``topic`` (relative or absolute), in :attr:`run`."""
        return String(data=self.signer.sign(self.resolve(topic), body))

    def verify(self, msg: String, topic: str, allowed: Union[str, Iterable[str]], run: Any = _USE_RUN,
               max_bytes: Optional[int] = None) -> Signed:
        """The :class:`~agrefine.trust.signing.Signed` content of the envelope ``msg`` received on
        ``topic`` from one of ``allowed``, of ``run`` (default :attr:`run`;
        :data:`~agrefine.trust.signing.ANY_RUN`: any)."""
        return self.verifier.verify(msg.data, self.resolve(topic), allowed,
                                    run=self.run if run is _USE_RUN else run, max_bytes=max_bytes)

    def subscribe(self, topic: str, callback: Callable[[String], None], spec: wire.QosSpec) -> Any:
        """A std_msgs/String subscription to the signed ``topic`` (writers' QoS ``spec``) read at
        :func:`agrefine.wire.topics.reader_qos`; ``callback(msg)`` gets every message, those the
        executor hands over and those queued behind it (up to :data:`DRAIN` per wake-up)."""
        holder: List[Any] = []

        def take_all(msg: String) -> None:
            callback(msg)
            sub = holder[0]
            for _ in range(DRAIN):
                try:
                    with sub.handle:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:  # noqa: BLE001  the subscription was destroyed meanwhile (InvalidHandle)
                    return
                if taken is None:
                    return
                callback(taken[0])

        holder.append(self.node.create_subscription(String, topic, take_all, qos_profile(wire.reader_qos(spec))))
        return holder[0]

    def refused(self, topic: str, why: str) -> bool:
        """Count a message refused on ``topic`` (:class:`Refusals`); whether to report it one by one."""
        return self.refusals.note(self.resolve(topic), why)

    def floods(self) -> List[str]:
        """:meth:`Refusals.floods` of this node's topics, naming their publishers."""
        return self.refusals.floods(self.node)


class Refusals:
    """Refused messages per topic (``clock``: seconds, monotonic): counted in one-second buckets
    over the last :data:`WINDOW` s; the first :data:`REPORTED` of each window are to be reported
    one by one."""

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self.clock = clock
        self.total: Dict[str, int] = {}
        self._buckets: Dict[str, Dict[int, int]] = {}  # topic -> {whole second: refused}
        self._first: Dict[str, float] = {}             # topic -> time of its first refusal
        self._reported: Dict[str, list] = {}           # topic -> [window start, reported in it]
        self._why: Dict[str, str] = {}                 # topic -> last reason

    def note(self, topic: str, why: str) -> bool:
        """Count a refusal on ``topic`` (fully qualified); ``True`` for the first :data:`REPORTED`
        of a window (report it), ``False`` for the rest (counted only)."""
        now = self.clock()
        buckets = self._buckets.setdefault(topic, {})
        second = int(now)
        buckets[second] = buckets.get(second, 0) + 1
        if len(buckets) > WINDOW + 1:
            for old in [s for s in buckets if s <= now - WINDOW - 1]:
                del buckets[old]
        self._first.setdefault(topic, now)
        self.total[topic] = self.total.get(topic, 0) + 1
        self._why[topic] = why
        rep = self._reported.setdefault(topic, [now, 0])
        if now - rep[0] >= WINDOW:
            rep[0], rep[1] = now, 0
        rep[1] += 1
        return rep[1] <= REPORTED

    def rate(self, topic: str) -> Tuple[int, float]:
        """``(refused, seconds)`` on ``topic`` over the last :data:`WINDOW` s (fewer if its first
        refusal is younger; at least 1 s)."""
        now = self.clock()
        count = sum(n for s, n in self._buckets.get(topic, {}).items() if s > now - WINDOW)
        return count, max(1.0, min(WINDOW, now - self._first.get(topic, now)))

    def floods(self, node: Any = None) -> List[str]:
        """One line per topic refused above :data:`FLOOD_RATE` per second: ``"<topic>: <n> refused in
        the last <s> s (<r>/s; last: <why>); publishers: /ns/node (gid …), …"`` (the publishers from
        ``node``'s graph)."""
        out = []
        for topic in sorted(self._buckets):
            count, seconds = self.rate(topic)
            if count / seconds <= FLOOD_RATE:
                continue
            line = (f"{topic}: {count} refused in the last {seconds:.0f} s ({count / seconds:.0f}/s; "
                    f"last: {self._why[topic][:160]})")
            if node is not None:
                pubs = ", ".join(sorted(f"{_node_of(p)} (gid {_gid(p)})"
                                        for p in node.get_publishers_info_by_topic(topic)))
                line += f"; publishers: {pubs or 'none left'}"
            out.append(line)
        return out


def flag_flood(floods: List[str], values: Dict[str, Any], level: str, message: str) -> Tuple[str, str]:
    """``(level, message)`` of a diagnostic status made ERROR (and ``values`` given the key
    ``flood``) while ``floods`` (:meth:`Refusals.floods`) lists a flooded topic."""
    if not floods:
        return level, message
    values["flood"] = " | ".join(floods)
    text = f"flood of refused messages: {floods[0]}"
    return "ERROR", text if level != "ERROR" else f"{message}; {text}"


def _gid(info: Any) -> str:
    return "".join(f"{int(b):02x}" for b in getattr(info, "endpoint_gid", []) or []) or "?"


#: What rmw reports as the node of a publisher whose participant's node list has not arrived yet.
_UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


def _node_of(info: Any) -> str:
    if info.node_name == _UNKNOWN_NODE:
        return "a node not yet discovered"  # its name follows in a later status (every 1 s)
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def second_publishers(node: Any, topics: Iterable[str]) -> List[str]:
    """``"<topic> (<n> publishers: /ns/a, /ns/b)"`` for each of ``topics`` that has more
    publishers than this node's one (another node, or a second node of the same name); a
    publisher whose node is not known by name yet is ``a node not yet discovered``."""
    found = []
    for topic in topics:
        pubs = node.get_publishers_info_by_topic(topic)
        if len(pubs) > 1:
            names = ", ".join(sorted(_node_of(p) for p in pubs))
            found.append(f"{node.resolve_topic_name(topic)} ({len(pubs)} publishers: {names})")
    return found


def flag_second_publishers(node: Any, topics: Iterable[str], values: Dict[str, Any], level: str,
                           message: str) -> Tuple[str, str]:
    """``(level, message)`` of a diagnostic status, made ERROR (and ``values`` given the key
    ``second_publishers``) if :func:`second_publishers` finds any on ``topics``."""
    others = second_publishers(node, topics)
    if not others:
        return level, message
    values["second_publishers"] = "; ".join(others)
    return "ERROR", f"another node publishes on my topics: {'; '.join(others)}"
