"""Subsystem node: refines one subsystem's abstraction and publishes its local controller.

Console script ``subsystem_node`` (``agrefine node subsystem --ros-args -p
problem:=config/building8.yaml -p subsystem:=S3``). All algorithm logic is the core
library's: :func:`agrefine.refinement.refine`, :func:`agrefine.controller_file.controller_document`
and :func:`agrefine.controller_file.valid_sets_message`.

Parameters
  ``problem`` (str, path of the problem YAML), ``subsystem`` (str, e.g. ``S3``),
  ``controllers_dir`` (str; default ``$AGREFINE_RUN_DIR/controllers`` when that variable is
  set, else no file is written).

Topics (``<name>`` is the subsystem name)
  ``/agrefine/<name>/progress`` std_msgs/String, JSON of each progress event of
      :func:`~agrefine.refinement.refine`. RELIABLE, VOLATILE, KEEP_LAST 100: a live log for
      whoever listens (no late-joiner replay needed), deep enough not to drop a burst.
  ``/diagnostics`` diagnostic_msgs/DiagnosticArray, one status ``agrefine/<name>``; level OK
      (``refining``/``solved``) or ERROR (``failed: <reason>``, bad problem); key-values
      status, evaluations, refinements, seconds, problem_hash; every second (wall clock) and
      on every change. RELIABLE, VOLATILE, KEEP_LAST 10: the ROS convention for
      /diagnostics (what diagnostic aggregators subscribe with); it is periodic, so late
      joiners catch up within a second.
  ``/agrefine/<name>/controller`` std_msgs/String, ``json.dumps(controller_document(result))``,
      and ``/agrefine/<name>/valid_sets`` std_msgs/String, ``json.dumps(valid_sets_message(doc))``.
      RELIABLE + TRANSIENT_LOCAL, KEEP_LAST 1: published once; latched so that a coordinator
      or tool started later (or restarted) still receives them while this node lives.

Behaviour: the refinement runs in a worker thread while the main thread spins. When done
the node publishes the controller and valid sets, writes ``<controllers_dir>/<name>.json``,
logs a one-line summary and keeps spinning until SIGINT/SIGTERM, then exits 0 — also when
the refinement failed (a failed refinement is a published result, not a crash). A problem
that cannot be loaded (or an unknown subsystem) is logged, reported as an ERROR diagnostic,
and the node exits with status 2.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any, Dict, Optional

from .messages import latched_qos, reliable_qos
from .rosenv import init_node_process, spin_until

__all__ = ["SubsystemNode", "main", "diagnostic_array"]


def diagnostic_array(node: Any, name: str, level: str, message: str, values: Dict[str, Any]) -> Any:
    """A DiagnosticArray with one status (``level``: OK, WARN or ERROR)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    status = DiagnosticStatus(
        level=getattr(DiagnosticStatus, level), name=name, message=message,
        hardware_id=os.uname().nodename,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = node.get_clock().now().to_msg()
    return arr


class SubsystemNode:
    """The rclpy node of one subsystem (see the module docstring)."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String

        self.node = rclpy.create_node("subsystem")
        node = self.node
        node.declare_parameter("problem", "")
        node.declare_parameter("subsystem", "")
        node.declare_parameter("controllers_dir", "")
        self.problem_path = node.get_parameter("problem").value
        self.name = node.get_parameter("subsystem").value or node.get_name()
        cdir = node.get_parameter("controllers_dir").value
        if not cdir and os.environ.get("AGREFINE_RUN_DIR"):
            cdir = str(Path(os.environ["AGREFINE_RUN_DIR"]) / "controllers")
        self.controllers_dir = Path(cdir) if cdir else None
        self.diag_name = f"agrefine/{self.name}"
        self.diag_pub = node.create_publisher(DiagnosticArray, "/diagnostics", reliable_qos(10))
        self.problem = None
        self.error: Optional[str] = None
        self.lock = threading.Lock()
        self.state = {"status": "loading", "evaluations": 0, "refinements": 0, "seconds": 0.0,
                      "problem_hash": ""}
        self.message = "loading"
        self.level = "OK"
        self.result = None
        self.started = time.monotonic()
        self.published = threading.Event()

        from agrefine.errors import ProblemError
        from agrefine.problem import load_problem
        try:
            if not self.problem_path:
                raise ProblemError("parameter 'problem' is not set (-p problem:=PATH)")
            self.problem = load_problem(self.problem_path)
            names = [s.name for s in self.problem.subsystems]
            if self.name not in names:
                raise ProblemError(f"{self.problem_path}: no subsystem '{self.name}' "
                                   f"(subsystems: {', '.join(names)})")
        except ProblemError as exc:
            self.error = str(exc)
            node.get_logger().error(self.error)
            self.level, self.message = "ERROR", f"problem error: {self.error}"
            self.state["status"] = "error"
            self.publish_diagnostics()
            return
        self.state["problem_hash"] = self.problem.hash
        prefix = f"/agrefine/{self.name}"
        self.progress_pub = node.create_publisher(String, f"{prefix}/progress", reliable_qos(100))
        self.controller_pub = node.create_publisher(String, f"{prefix}/controller", latched_qos())
        self.valid_sets_pub = node.create_publisher(String, f"{prefix}/valid_sets", latched_qos())
        self.state["status"] = "refining"
        self.message = "refining"
        node.create_timer(1.0, self.publish_diagnostics)
        self.publish_diagnostics()
        self.worker = threading.Thread(target=self.run_refinement, name="refine", daemon=True)
        self.worker.start()

    # ----------------------------------------------------------------------------------
    def publish_diagnostics(self) -> None:
        with self.lock:
            values = dict(self.state)
            if values["status"] == "refining":
                values["seconds"] = round(time.monotonic() - self.started, 3)
            level, message = self.level, self.message
        self.diag_pub.publish(diagnostic_array(self.node, self.diag_name, level, message, values))

    def on_progress(self, event: Dict[str, Any]) -> None:
        from std_msgs.msg import String

        with self.lock:
            self.state["evaluations"] = int(event.get("evaluations", self.state["evaluations"]))
            self.state["refinements"] = int(event.get("refinements", self.state["refinements"]))
        self.progress_pub.publish(String(data=json.dumps(event, default=str)))

    def run_refinement(self) -> None:
        from std_msgs.msg import String

        from agrefine.controller_file import controller_document, valid_sets_message, write_controller
        from agrefine.refinement import refine

        log = self.node.get_logger()
        log.info(f"refining {self.name} of {self.problem.name} (problem {self.problem.hash[:12]})")
        result = refine(self.problem, self.name, progress=self.on_progress)
        doc = controller_document(result)
        self.controller_pub.publish(String(data=json.dumps(doc)))
        self.valid_sets_pub.publish(String(data=json.dumps(valid_sets_message(doc))))
        written = ""
        if self.controllers_dir is not None:
            path = write_controller(self.controllers_dir / f"{self.name}.json", doc)
            written = f", wrote {path}"
        with self.lock:
            self.result = result
            self.state.update(status=result.status, evaluations=int(result.evaluations),
                              refinements=len(result.refinement_sequence),
                              seconds=round(float(result.seconds), 4))
            if result.status == "solved":
                self.level, self.message = "OK", "solved"
            else:
                self.level, self.message = "ERROR", f"failed: {result.reason}"
        self.publish_diagnostics()
        seq = " ".join(map(str, result.refinement_sequence)) or "-"
        line = (f"{self.name}: {result.status} after {len(result.refinement_sequence)} refinements "
                f"(sequence {seq}), {result.evaluations} evaluations, {result.seconds:.2f} s; "
                f"published controller and valid sets{written}")
        if result.status == "solved":
            log.info(line)
        else:
            log.warning(f"{line}; reason: {result.reason}")
        self.published.set()


def main(argv: Optional[list] = None) -> int:
    import rclpy

    stop = init_node_process(argv)
    sub = SubsystemNode()
    try:
        if sub.error is not None:
            # Give /diagnostics listeners a moment to receive the error, then exit 2.
            deadline = time.monotonic() + 1.0
            spin_until(sub.node, lambda: time.monotonic() > deadline, 1.5, stop)
            return 2
        spin_until(sub.node, lambda: False, None, stop)
        return 0
    finally:
        sub.node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
