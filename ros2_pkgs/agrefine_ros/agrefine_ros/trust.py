"""What a node trusts: its keystore, the envelopes it signs and checks, its unique topics.

* :data:`KEYSTORE_PARAM`: the ``keystore`` parameter every node declares (in its
  ``PARAMETERS`` table; default ``$AGREFINE_KEYSTORE``, else the run's keystore,
  :func:`agrefine_ros.run_keys.node_keystore`; a node without one exits 2).
* :class:`NodeTrust` opens that keystore, signs the documents the node publishes as its
  principal (:class:`agrefine.trust.signing.Signer`) and checks the ones it receives
  (:class:`agrefine.trust.signing.Verifier`): an unsigned, wrongly signed, replayed or malformed
  message raises :class:`~agrefine.errors.MessageFormatError` and the node refuses it.
  Envelopes name the topic fully qualified (``Node.resolve_topic_name``: in the node's
  namespace, remaps applied), so a message of one graph is refused in another (``/west``
  vs ``/east``).
* :func:`second_publishers` lists the publishers on a unique node's topics that are not
  its own (the coordinator, the simulator and each subsystem are unique in a graph);
  :func:`flag_second_publishers` turns them into the ERROR that nodes report on
  ``diagnostics``.

See :mod:`agrefine.trust.signing` for the envelope and the README for how this maps onto SROS2.
"""
from __future__ import annotations

import os
from typing import Any, Dict, Iterable, List, Tuple, Union

from std_msgs.msg import String

from agrefine.errors import KeystoreError
from agrefine.trust.signing import Keystore, Signer, Verifier

from .params import Param
from .run_keys import KEYSTORE_ENV, NO_KEYSTORE

__all__ = ["KEYSTORE_ENV", "KEYSTORE_PARAM", "NodeTrust", "flag_second_publishers",
           "second_publishers"]

KEYSTORE_PARAM = Param("keystore", "", "keystore directory (default $AGREFINE_KEYSTORE, else the "
                                       "keystore its launch made for the run; make one with "
                                       "`agrefine keys init DIR --problem FILE`)")


class NodeTrust:
    """The signer and verifier of ``node`` (principal ``principal``) for ``problem_hash``.

    ``keystore`` is the node's ``keystore`` parameter; raises
    :class:`~agrefine.errors.KeystoreError` (a user error) if neither it nor
    ``$AGREFINE_KEYSTORE`` names a readable keystore holding the principal's private key.
    """

    def __init__(self, node: Any, principal: str, problem_hash: str, keystore: str):
        path = keystore or os.environ.get(KEYSTORE_ENV, "")
        if not path:
            raise KeystoreError(NO_KEYSTORE)
        self.keystore = Keystore(path)
        self.principal = principal
        self.signer = Signer(self.keystore, principal, problem_hash)
        self.verifier = Verifier(self.keystore, problem_hash)
        self.resolve = node.resolve_topic_name

    def sign(self, topic: str, body: Any) -> String:
        """The std_msgs/String envelope of ``body`` for ``topic`` (relative or absolute)."""
        return String(data=self.signer.sign(self.resolve(topic), body))

    def verify(self, msg: String, topic: str, allowed: Union[str, Iterable[str]]) -> Any:
        """The body of the envelope ``msg`` received on ``topic`` from one of ``allowed``."""
        return self.verifier.verify(msg.data, self.resolve(topic), allowed).body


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
