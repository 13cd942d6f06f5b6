"""Subsystem node: refines one subsystem's abstraction and publishes its local controller.

Console script ``subsystem_node`` (``agrefine node subsystem --ros-args -p
problem:=config/building8.yaml -p subsystem:=S3``). All algorithm logic is the core
library's (:func:`agrefine.refinement.refine`); topic names, QoS and documents are
:mod:`agrefine.wire`'s (:func:`~agrefine.wire.controller_document`,
:func:`~agrefine.wire.valid_sets_document`).

Parameters: :data:`PARAMETERS` (``agrefine node subsystem --help``; ``use_sim_time``
defaults to **true**); the node signs its controller document as principal ``<name>``
(:mod:`agrefine_ros.trust`) with the key of its keystore (:func:`agrefine_ros.run_keys.node_keystore`)
into the run the coordinator announces (:mod:`agrefine.trust.run`).

Topics (``<name>`` is the subsystem name; relative, in the node's namespace)
  ``agrefine/<name>/progress`` std_msgs/String, JSON of each progress event of
      :func:`~agrefine.refinement.refine`. RELIABLE, VOLATILE, KEEP_LAST 100: a live log for
      whoever listens (no late-joiner replay needed), deep enough not to drop a burst.
  ``diagnostics`` diagnostic_msgs/DiagnosticArray, one status ``agrefine/<name>``; level OK
      (``refining``/``solved``) or ERROR (``failed: <reason>``, bad problem); key-values
      status, evaluations, refinements, seconds, problem_hash; stamped with the node's clock
      (sim time under ``use_sim_time``); every second (steady wall clock) and
      on every change. RELIABLE, VOLATILE, KEEP_LAST 10: the ROS convention for
      /diagnostics (what diagnostic aggregators subscribe with); it is periodic, so late
      joiners catch up within a second.
  ``agrefine/<name>/controller`` std_msgs/String, ``controller_document(result)`` in an
      envelope signed by ``<name>`` into the run of the coordinator's verified announcement
      (``agrefine/coordinator/run``, read with a deep queue: :meth:`agrefine_ros.trust.NodeTrust.subscribe`):
      published once both the controller and a run are known (the same envelope again every
      :data:`agrefine.wire.RESEND_PERIOD` s until the coordinator's verified composition of that run,
      ``agrefine/coordinator/composed``, shows it was received), and again, signed into the new
      run, when another run is announced (a controller computed before the coordinator started,
      or before it was restarted in a new run directory, serves that run); and
      ``agrefine/<name>/valid_sets`` std_msgs/String, ``valid_sets_document(doc)`` (unsigned, for
      people and tools, published once). RELIABLE + TRANSIENT_LOCAL, KEEP_LAST 1: latched so
      that a coordinator or tool started later (or restarted) still receives them while this
      node lives.

Services (``agrefine_interfaces/srv``; relative names; the default services QoS)
  ``agrefine/<name>/control_input`` ControlInput: the input ``C_i(d_i(H(x)), k)`` of the local
      controller at a state ``x`` (all ``n`` states) and plan step ``k``, or why none
      (:func:`agrefine.control_query.control_input`: not refined yet, outside the valid set, a step
      beyond the plan, a malformed request).
  ``agrefine/<name>/status`` SubsystemStatus: the diagnostics' status, evaluations, refinements,
      seconds, and the valid-sets document once refined (on demand: no late-joining subscriber needed).
  Without ``agrefine_interfaces`` installed (the Docker image) the node logs that it serves none.

Behaviour: the refinement runs in a worker thread while the main thread spins. When done
the node publishes the controller and valid sets, writes ``<controllers_dir>/<name>.json``,
logs a one-line summary and keeps spinning until SIGINT/SIGTERM, then exits 0 — also when
the refinement failed (a failed refinement is a published result, not a crash). A problem
that cannot be loaded (or an unknown subsystem, or no keystore) is logged, reported as an
ERROR diagnostic, and the node exits with status 2; so is a refinement beyond the ``budget``
parameter (:mod:`agrefine.budget`: refused before it starts, or its time or memory ran out):
diagnostic status ``budget``, the message naming the budget and how to raise it. A second publisher on its topics (a
second node of the same subsystem, a forger) is reported every second on /diagnostics
(ERROR, key ``second_publishers``).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path
from typing import Any, Dict, Optional

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String

from agrefine import wire
from agrefine.budget import budget_from, running
from agrefine.control_query import control_input
from agrefine.controller import LocalController, write_controller
from agrefine.errors import BudgetError, DuplicateMessage, MessageFormatError, ProblemError
from agrefine.problem import load_problem
from agrefine.refinement import refine
from agrefine.trust.signing import ANY_RUN, COORDINATOR
from agrefine.work_estimate import check_work

from .messages import diagnostic_array, qos_profile
from .params import Param, declare
from .rosenv import StopFlag, run_node, spin_until
from .run_dir import RUN_DIR_PARAM, resolve_run_dir
from .run_keys import node_keystore
from .services import service_types
from .trust import KEYSTORE_PARAM, NodeTrust, flag_flood, flag_second_publishers

__all__ = ["PARAMETERS", "SubsystemNode", "main"]

PARAMETERS = (
    Param("problem", "", "path of the problem YAML (required)"),
    Param("subsystem", "", "subsystem name, e.g. S3 (default: the node name)"),
    RUN_DIR_PARAM,
    Param("controllers_dir", "", "where <subsystem>.json is written (default <run_dir>/controllers)"),
    KEYSTORE_PARAM,
    Param("budget", "", "the refinement's budget: N (work, state-steps) or work=N,seconds=S,memory=M "
          "(default: $AGREFINE_BUDGET, else work=2e10,seconds=3600,memory=4GiB; agrefine.budget)", dynamic=True),
)


class SubsystemNode(Node):
    """The node of one subsystem (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("subsystem")
        param = declare(self, PARAMETERS)  # ParameterError: run_node
        self.problem_path = param["problem"]
        self.subsystem = param["subsystem"] or self.get_name()
        cdir = param["controllers_dir"]
        self.controllers_dir = Path(cdir) if cdir else resolve_run_dir(param["run_dir"]) / "controllers"
        self.status_name = wire.status_name(self.subsystem)
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS_TOPIC,
                                              qos_profile(wire.DIAGNOSTICS_QOS))
        self.problem = None
        self.error: Optional[str] = None
        self.lock = threading.RLock()
        self.closing = False
        self.status = {"status": "loading", "evaluations": 0, "refinements": 0, "seconds": 0.0,
                       "problem_hash": ""}
        self.level, self.message = "OK", "loading"
        self.started = time.monotonic()
        self.progress_pub = self.controller_pub = self.valid_sets_pub = None
        self.worker: Optional[threading.Thread] = None
        self.document: Optional[dict] = None  # the controller document, once refined
        self.controller: Optional[LocalController] = None  # its C_i, once refined (services)
        self.valid_sets_json = ""  # the valid-sets document, once refined (the status service)
        self.signed_run: Optional[str] = None  # the run it was last published in
        self.controller_msg: Optional[String] = None  # its envelope in that run, and when it was sent last
        self.sent_at = 0.0
        self.composed_run: Optional[str] = None  # the run whose composition by the coordinator was seen
        self.refused = 0
        try:
            if not self.problem_path:
                raise ProblemError("parameter 'problem' is not set (-p problem:=PATH)")
            self.budget = budget_from(str(param["budget"]) if param["budget"] not in ("", None) else None)
            with running(self.budget):  # the loader runs the model factory and probes the model
                self.problem = load_problem(self.problem_path, budget=self.budget)
            self.problem.require_plan()  # the graph runs a written plan (a specification's: agrefine solve)
            names = [s.name for s in self.problem.subsystems]
            if self.subsystem not in names:
                raise ProblemError(f"{self.problem_path}: no subsystem '{self.subsystem}' "
                                   f"(subsystems: {', '.join(names)})")
            check_work(self.problem, self.budget, [self.subsystem])
            self.trust = NodeTrust(self, self.subsystem, self.problem,
                                   node_keystore(param["keystore"], self.problem))
        except ProblemError as exc:
            self.fail(exc)
            return
        self.status["problem_hash"] = self.problem.hash
        name = self.subsystem
        self.progress_pub = self.create_publisher(String, wire.progress_topic(name),
                                                  qos_profile(wire.PROGRESS_QOS))
        self.controller_pub = self.create_publisher(String, wire.controller_topic(name),
                                                    qos_profile(wire.CONTROLLER_QOS))
        self.valid_sets_pub = self.create_publisher(String, wire.valid_sets_topic(name),
                                                    qos_profile(wire.VALID_SETS_QOS))
        self.status["status"] = self.message = "refining"
        self.trust.subscribe(wire.RUN_TOPIC, self.on_run, wire.RUN_QOS)
        self.trust.subscribe(wire.COMPOSED_TOPIC, self.on_composed, wire.COMPOSED_QOS)
        self.create_timer(wire.RESEND_PERIOD, self.resend_controller, clock=Clock(clock_type=ClockType.STEADY_TIME))
        types = service_types()
        if types is None:
            self.get_logger().warning("agrefine_interfaces is not installed: no control_input/status services")
        else:
            self.create_service(types.ControlInput, wire.control_input_service(name), self.on_control_input)
            self.create_service(types.SubsystemStatus, wire.subsystem_status_service(name), self.on_status)
        self.create_timer(1.0, self.publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.publish_diagnostics()
        self.worker = threading.Thread(target=self.run_refinement, name="refine", daemon=True)
        self.worker.start()

    def fail(self, exc: ProblemError) -> None:
        """Log and report ``exc`` (ERROR diagnostic, status ``error``, or ``budget`` for a
        :class:`BudgetError`); the node then exits with status 2 (:func:`_run`)."""
        kind = "budget" if isinstance(exc, BudgetError) else "error"
        with self.lock:
            self.error = str(exc)
            self.level, self.message = "ERROR", f"{'budget' if kind == 'budget' else 'problem error'}: {exc}"
            self.status["status"] = kind
        self.get_logger().error(self.error)
        if not self.closing:
            self.publish_diagnostics()

    # ----------------------------------------------------------------------------------
    def publish_diagnostics(self) -> None:
        name = self.subsystem
        with self.lock:
            values = dict(self.status)
            if values["status"] == "refining":
                values["seconds"] = round(time.monotonic() - self.started, 3)
            level, message = self.level, self.message
        if self.controller_pub is not None:
            values["run"] = self.trust.run
            level, message = flag_second_publishers(
                self, [wire.controller_topic(name), wire.valid_sets_topic(name), wire.progress_topic(name)],
                values, level, message)
            level, message = flag_flood(self.trust.floods(), values, level, message)
        self.diag_pub.publish(diagnostic_array(self, self.status_name, level, message, values))

    def on_progress(self, event: Dict[str, Any]) -> None:
        with self.lock:
            self.status["evaluations"] = int(event.get("evaluations", self.status["evaluations"]))
            self.status["refinements"] = int(event.get("refinements", self.status["refinements"]))
        self.publish(self.progress_pub, String(data=json.dumps(event, default=str)))

    def publish(self, publisher, msg) -> None:
        """Publish from the refinement thread unless the node is closing: after
        :meth:`close` the worker (still refining) must not touch destroyed handles."""
        with self.lock:
            if not self.closing:
                publisher.publish(msg)

    def on_run(self, msg: String) -> None:
        """A verified run announcement: the controller is (re)published signed into its run."""
        topic = self.resolve_topic_name(wire.RUN_TOPIC)
        try:
            signed = self.trust.verify(msg, topic, COORDINATOR, run=ANY_RUN, max_bytes=4096)
            if wire.decode_run(signed.body).problem_hash != self.problem.hash:
                raise MessageFormatError("a run announcement of another problem")
        except DuplicateMessage:
            return
        except MessageFormatError as exc:
            return self.refuse(topic, "run announcement", str(exc))
        with self.lock:
            self.trust.run = signed.run
        self.publish_controller()

    def refuse(self, topic: str, what: str, why: str) -> None:
        """Count a refused message; the first few of a window per topic are logged."""
        self.refused += 1
        if self.trust.refused(topic, why):
            self.get_logger().error(f"{what} refused: {why}")

    def publish_controller(self) -> None:
        """Publish the controller signed into the run, once both are known (and not yet in that run)."""
        with self.lock:
            if self.document is None or not self.trust.run or self.trust.run == self.signed_run or self.closing:
                return
            self.signed_run = self.trust.run
            name = self.subsystem
            self.controller_msg = self.trust.sign(wire.controller_topic(name), self.document)
            self.controller_pub.publish(self.controller_msg)
            self.sent_at = time.monotonic()
        self.get_logger().info(f"{name}: controller published, signed into run {self.signed_run[:12]}")

    def on_composed(self, msg: String) -> None:
        """The coordinator's composition, verified: of the run the controller is published in, the
        controller was received and is no longer sent again."""
        topic = self.resolve_topic_name(wire.COMPOSED_TOPIC)
        try:
            run = self.trust.verify(msg, topic, COORDINATOR, run=ANY_RUN).run
        except DuplicateMessage:
            return
        except MessageFormatError as exc:
            return self.refuse(topic, "composed message", str(exc))
        with self.lock:
            self.composed_run = run  # also before the controller is published in it (a restarted node)

    def resend_controller(self) -> None:
        """The controller's envelope again while the coordinator has not composed the run it was
        published in (:data:`agrefine.wire.RESEND_PERIOD`: a flooded reader may have lost it; the
        coordinator ignores a copy of what it accepted)."""
        with self.lock:
            if (self.controller_msg is None or self.closing or self.composed_run == self.signed_run
                    or time.monotonic() - self.sent_at < wire.RESEND_PERIOD):
                return
            self.controller_pub.publish(self.controller_msg)
            self.sent_at = time.monotonic()

    def on_control_input(self, request, response):
        """ControlInput: the local controller's input at ``(request.state, request.step)``."""
        with self.lock:
            controller = self.controller
        response.states = list(self.problem.system.states)
        if controller is None:
            response.valid, response.reason = False, f"{self.subsystem}: no controller yet ({self.status['status']})"
            return response
        answer = control_input(controller, request.state, int(request.step))
        response.valid, response.input, response.inputs = answer.valid, answer.input, answer.inputs
        response.position, response.reason = answer.position, answer.reason
        return response

    def on_status(self, request, response):
        """SubsystemStatus: the status now and, once refined, the valid-sets document."""
        with self.lock:
            values, valid_sets = dict(self.status), self.valid_sets_json
            reason = self.message[len("failed: "):] if self.message.startswith("failed: ") else ""
        if values["status"] == "refining":
            values["seconds"] = round(time.monotonic() - self.started, 3)
        response.subsystem, response.status, response.reason = self.subsystem, str(values["status"]), reason
        response.problem_hash, response.evaluations = str(values["problem_hash"]), int(values["evaluations"])
        response.refinements, response.seconds = int(values["refinements"]), float(values["seconds"])
        response.valid_sets = valid_sets
        return response

    def destroy_node(self) -> None:
        """Destroy the node; the refinement thread publishes nothing from then on."""
        with self.lock:
            self.closing = True
        super().destroy_node()

    def run_refinement(self) -> None:
        log, name = self.get_logger(), self.subsystem
        log.info(f"refining {name} of {self.problem.name} (problem {self.problem.hash[:12]})")
        try:
            with running(self.budget) as deadline:  # RLIMIT_AS for the process; the time checked between batches
                result = refine(self.problem, name, progress=self.on_progress, check=deadline.check)
        except BudgetError as exc:
            self.fail(exc)
            return
        doc = wire.controller_document(result)
        valid_sets = wire.dumps(wire.valid_sets_document(doc))
        with self.lock:
            self.document = doc
            self.controller = LocalController(doc) if result.status == "solved" else None
        self.publish_controller()  # now if the run is known, else when it is announced
        self.publish(self.valid_sets_pub, String(data=valid_sets))
        try:
            written = f", wrote {write_controller(self.controllers_dir / f'{name}.json', doc)}"
        except OSError as exc:
            written = f", cannot write {self.controllers_dir}: {exc}"
        with self.lock:
            self.status.update(status=result.status, evaluations=int(result.evaluations),
                               refinements=len(result.refinement_sequence),
                               seconds=round(float(result.seconds), 4))
            self.valid_sets_json = valid_sets
            if result.status == "solved":
                self.level, self.message = "OK", "solved"
            else:
                self.level, self.message = "ERROR", f"failed: {result.reason}"
            if not self.closing:
                self.publish_diagnostics()
        seq = " ".join(map(str, result.refinement_sequence)) or "-"
        line = (f"{name}: {result.status} after {len(result.refinement_sequence)} refinements "
                f"(sequence {seq}), {result.evaluations} evaluations, {result.seconds:.2f} s; "
                f"published valid sets{written}; "
                f"the controller {'published' if self.signed_run else 'waits for a run'}")
        if result.status == "solved":
            log.info(line)
        else:
            log.warning(f"{line}; reason: {result.reason}")


def _run(node: SubsystemNode, stop: StopFlag) -> int:
    if node.error is None:  # until stopped, or until the refinement ends beyond its budget
        spin_until(node, lambda: node.error is not None, None, stop)
        if node.error is None:
            return 0
    # Give /diagnostics listeners a moment to receive the error (published 4 times), then exit 2.
    for _ in range(4):
        node.publish_diagnostics()
        deadline = time.monotonic() + 0.25
        spin_until(node, lambda: time.monotonic() > deadline, 0.5, stop)
        if stop is not None and stop.is_set():
            break
    return 2


def main(argv: Optional[list] = None) -> int:
    """``agrefine node subsystem``: run the node until it ends; its exit status (the module docstring)."""
    return run_node(SubsystemNode, argv, "subsystem", __doc__, PARAMETERS, _run, sim_time=True)

if __name__ == "__main__":
    sys.exit(main())
