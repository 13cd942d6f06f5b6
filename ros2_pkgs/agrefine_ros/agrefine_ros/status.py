"""A node's DiagnosticStatus on ``diagnostics``: its level and message, the messages it
refused, and a second publisher on the topics it must publish alone.

:class:`NodeStatus` owns the node's ``diagnostics`` publisher; the node sets its level
and message (:meth:`NodeStatus.set`), reports each refused message
(:meth:`NodeStatus.refused`: logged, and the last three under the key ``errors``), and
publishes it on a timer (:meth:`NodeStatus.publish`). A second publisher on the unique
topics makes it ERROR (:func:`agrefine_ros.trust.flag_second_publishers`), logged once
each time the set of them changes; so does a flood of refused messages
(:func:`agrefine_ros.trust.flag_flood`, from ``floods``).
"""
from __future__ import annotations

from typing import Any, Callable, Dict, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray

from agrefine import wire

from .messages import diagnostic_array, qos_profile
from .trust import flag_flood, flag_second_publishers

__all__ = ["NodeStatus"]


class NodeStatus:
    """The status ``name`` (``agrefine/coordinator``) of ``node``; ``unique``: its topics no
    other node may publish on; ``values``: the node's key-values of the moment; ``floods``: the
    flooded topics of the moment (:meth:`agrefine_ros.trust.NodeTrust.floods`)."""

    def __init__(self, node: Any, name: str, unique: Sequence[str], values: Callable[[], Dict[str, Any]],
                 message: str = "", floods: Optional[Callable[[], List[str]]] = None):
        self.node, self.name, self.unique, self.values = node, name, list(unique), values
        self.floods = floods
        self.pub = node.create_publisher(DiagnosticArray, wire.DIAGNOSTICS_TOPIC, qos_profile(wire.DIAGNOSTICS_QOS))
        self.level, self.message, self.errors, self.others = "OK", message, [], ""

    def set(self, level: str, message: str) -> None:
        """Set the level (OK | WARN | ERROR) and message, and publish."""
        self.level, self.message = level, message
        self.publish()

    def refused(self, what: str, why: str) -> None:
        """A refused message: logged, listed under ``errors``, and the status ERROR with it.
        The node keeps running."""
        text = f"{what} refused: {why}"
        self.errors = [*self.errors[-2:], text]  # the last three (a long run refuses many)
        self.node.get_logger().error(text)
        self.set("ERROR", text)

    def publish(self) -> None:
        values = self.values()
        if self.errors:
            values["errors"] = " | ".join(self.errors[-3:])
        level, message = flag_second_publishers(self.node, self.unique, values, self.level, self.message)
        if self.floods is not None:
            level, message = flag_flood(self.floods(), values, level, message)
        others, self.others = self.others, values.get("second_publishers", "")
        if self.others and self.others != others:
            self.node.get_logger().error(message)
        self.pub.publish(diagnostic_array(self.node, self.name, level, message, values))
