"""Coordinator node: composes the local controllers and closes the loop at τ.

Console script ``coordinator_node`` (``agrefine node coordinator --ros-args -p problem:=PATH``;
parameters: :data:`PARAMETERS`, ``--help``; ``use_sim_time`` defaults to **true**). The logic
is the core's: :mod:`agrefine.assembly` (controllers received, certified with the sound
operator, composed), :mod:`agrefine.plan_monitor` (each state checked, then the input or the
verdict), :mod:`agrefine.liveness` (stale and ``stalled`` states), :mod:`agrefine.io.run_files`
(summary.json, trajectory.png); topics and documents are :mod:`agrefine.wire`'s, exit
statuses :mod:`agrefine.exit_status`'s. Controller documents must be signed by their
subsystem and states by ``simulator`` (:mod:`agrefine_ros.trust`); a refused document is
logged and reported as an ERROR on ``diagnostics`` (:mod:`agrefine_ros.status`), and the
node keeps running. It never actuates without a complete certified composed controller
(else verdict ``refused``) and starts the loop once ``wait_for_node`` subscribed to the loop
topics. It publishes, signed, the composed region, the verdicts and the input (also as an
unsigned array, and each step's margin as std_msgs/Float64, for tools and plotters).
SIGINT/SIGTERM: summary.json with final ``interrupted``, exit ``128 + signal``. The full
behaviour: ``ros2_pkgs/agrefine_ros/README.md``.
"""

from __future__ import annotations

import sys
import time
from typing import List, Optional

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray, String

from agrefine import wire
from agrefine.assembly import ControllerAssembly, IgnoredController
from agrefine.errors import MessageFormatError
from agrefine.exit_status import verdict_status
from agrefine.io.run_files import write_run_files
from agrefine.liveness import Liveness
from agrefine.plan_monitor import PlanMonitor, PlanVerdict
from agrefine.problem import load_problem
from agrefine.trust.signing import COORDINATOR, SIMULATOR

from . import messages
from .messages import qos_profile
from .params import RATE_PARAM, Param, declare
from .rosenv import StopFlag, SubscriptionGate, drain, run_node, spin_until
from .run_dir import RUN_DIR_PARAM, resolve_run_dir
from .run_keys import node_keystore
from .status import NodeStatus
from .trust import KEYSTORE_PARAM, NodeTrust

__all__ = ["PARAMETERS", "CoordinatorNode", "main"]

PARAMETERS = (
    Param("problem", "", "path of the problem YAML (required)"),
    Param("timeout", 300.0, "wall seconds to wait for every controller"),
    RUN_DIR_PARAM,
    Param("wait_for_node", "", "start the loop once this node (same namespace) subscribed to "
                               "the loop topics"),
    Param("wait_for_node_timeout", 10.0, "wall seconds to wait for wait_for_node"),
    Param("plot", True, "draw trajectory.png after the verdict"),
    RATE_PARAM,
    Param("liveness_grace", 10.0, "wall seconds a state may be late before the run is stalled"),
    KEYSTORE_PARAM,
)


class CoordinatorNode(Node):
    """The coordinator (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("coordinator")
        param = declare(self, PARAMETERS).get  # ParameterError: run_node
        self.problem, self.timeout = load_problem(param("problem")), float(param("timeout"))  # ProblemError: run_node
        self.trust = NodeTrust(self, COORDINATOR, self.problem.hash, node_keystore(param("keystore"), self.problem))  # KeystoreError: run_node
        self.liveness = Liveness(self.problem.tau, float(param("rate")), float(param("liveness_grace")))
        self.gate = SubscriptionGate(self, str(param("wait_for_node") or ""), wire.LOOP_TOPICS,
                                     float(param("wait_for_node_timeout")))
        self.run_dir, self.plot = resolve_run_dir(param("run_dir")), bool(param("plot"))
        self.assembly = ControllerAssembly(self.problem)  # controllers received, their composition
        self.monitor = PlanMonitor(self.problem.plan, self.problem.tau)
        self.running = False                     # the loop has started
        self.pending_state = None                # newest (t, k, x) received before the loop started
        self.verdict: Optional[PlanVerdict] = None  # the final verdict
        self.exit_code: Optional[int] = None        # set when finished
        self.status = NodeStatus(self, wire.COORDINATOR_STATUS, [wire.VERDICT_TOPIC, wire.COMPOSED_TOPIC,
                                 wire.INPUT_TOPIC, wire.SIGNED_INPUT_TOPIC], self.diagnostic_values,
                                 "waiting for controllers")
        self.verdict_pub = self.create_publisher(String, wire.VERDICT_TOPIC, qos_profile(wire.VERDICT_QOS))
        self.composed_pub = self.create_publisher(String, wire.COMPOSED_TOPIC, qos_profile(wire.COMPOSED_QOS))
        self.input_pub = self.create_publisher(Float64MultiArray, wire.INPUT_TOPIC, qos_profile(wire.INPUT_QOS))
        self.signed_input_pub = self.create_publisher(String, wire.SIGNED_INPUT_TOPIC, qos_profile(wire.INPUT_QOS))
        self.margin_pub = self.create_publisher(Float64, wire.MARGIN_TOPIC, qos_profile(wire.PLOT_QOS))
        for name in self.assembly.names:
            self.create_subscription(String, wire.controller_topic(name), lambda msg, name=name:
                                     self.on_controller(name, msg), qos_profile(wire.CONTROLLER_QOS))
        self.create_subscription(String, wire.SIGNED_STATE_TOPIC, self.on_state, qos_profile(wire.STATE_QOS))
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        for period, callback in ((1.0, self.status.publish), (0.5, self.check_timeout), (0.05, self.check_gate),
                                 (0.2, self.check_liveness)):
            self.create_timer(period, callback, clock=wall)
        self.log, self.started = self.get_logger(), time.monotonic()  # started: for the timeout
        self.log.info(f"problem {self.problem.name} ({self.problem.hash[:12]}): waiting for the controllers of "
                      f"{', '.join(self.assembly.names)} (timeout {self.timeout:g} s)")
        self.status.publish()

    def diagnostic_values(self) -> dict:
        step = self.monitor.last_step
        return {"problem_hash": self.problem.hash, "controllers": ",".join(self.assembly.received),
                "step": "" if step is None else step, "final": self.verdict.final if self.verdict else ""}

    def finish(self, verdict: PlanVerdict) -> None:
        self.verdict, final = verdict, wire.final_verdict_document(self.problem.hash, verdict)
        self.verdict_pub.publish(self.trust.sign(wire.VERDICT_TOPIC, final))
        if verdict.satisfied:
            self.status.set("OK", "satisfied: every plan step in its cell")
            self.log.info(f"final verdict: satisfied ({verdict.reason})")
        else:
            self.status.set("ERROR", f"{verdict.final}: {verdict.reason}")
            self.log.error(f"final verdict: {verdict.final}: {verdict.reason}")
        write_run_files(self.run_dir, self.problem, self.monitor, self.assembly, final, self.log, self.plot)
        self.exit_code = verdict_status(verdict.final)

    def check_timeout(self) -> None:
        if self.assembly.composed is None and self.exit_code is None and time.monotonic() - self.started > self.timeout:
            self.finish(PlanVerdict("refused", self.assembly.timeout_reason(self.timeout)))

    def check_liveness(self) -> None:
        """Report a stale state, end the run ``stalled`` past the deadline (agrefine.liveness)."""
        sim_now = self.get_clock().now().nanoseconds * 1e-9 if self.get_parameter("use_sim_time").value else None
        late = self.liveness.check(time.monotonic(), sim_now) if self.exit_code is None else None
        if late is not None and late.kind == "stalled":
            self.finish(PlanVerdict("stalled", late.reason))
        elif late is not None:
            self.status.set("WARN", late.reason)
            self.log.warning(late.reason)

    def on_controller(self, name: str, msg: String) -> None:
        if self.exit_code is not None or self.assembly.composed is not None:
            return
        topic = self.resolve_topic_name(wire.controller_topic(name))
        try:
            body = self.trust.verify(msg, topic, name)
        except MessageFormatError as exc:  # AuthenticationError too
            return self.status.refused(f"controller on {topic}", str(self.assembly.refuse(name, str(exc))))
        try:
            refusal = self.assembly.add(name, body)  # certifies: ~1 s on this thread
        except IgnoredController as exc:
            return self.status.refused(f"controller on {topic}", str(exc))
        self.log.info(f"controller of {name}: {self.assembly.controllers[name].status} "
                      f"({len(self.assembly.controllers)}/{len(self.assembly.names)})")
        if refusal is not None:
            self.finish(PlanVerdict("refused", refusal))
        elif self.assembly.composed is not None:
            self.gate.start()
            self.check_gate()

    def check_gate(self) -> None:
        """Start the loop once ``wait_for_node`` subscribes to the loop's topics (or times out)."""
        if not self.running and self.exit_code is None and self.gate.opens():
            self.start_loop()

    def start_loop(self) -> None:
        self.running = True
        names, region = self.assembly.names, self.assembly.region
        self.composed_pub.publish(self.trust.sign(wire.COMPOSED_TOPIC,
                                                  wire.composed_document(self.problem.hash, names, region)))
        self.log.info(f"composed {', '.join(names)}: guaranteed region {region['count']} boxes, "
                      f"{100 * region['volume_fraction']:.5f}% of σ^0")
        if region["count"] == 0:
            return self.finish(PlanVerdict("refused", "the guaranteed region V_1^0 ⋒ … ⋒ V_m^0 is empty"))
        self.status.set("OK", "running the closed loop")
        self.liveness.expect(0, time.monotonic())
        if self.pending_state is not None:
            state, self.pending_state = self.pending_state, None
            self.handle_state(*state)

    def on_state(self, msg: String) -> None:
        if self.exit_code is not None:
            return
        topic = self.resolve_topic_name(wire.SIGNED_STATE_TOPIC)
        try:
            t, k, x = wire.decode_state(self.trust.verify(msg, topic, SIMULATOR), self.problem.system.n)
        except MessageFormatError as exc:
            return self.status.refused(f"state on {topic}", str(exc))
        if k > self.problem.r:
            return self.status.refused(f"state of step {k}", f"the plan has steps 0..{self.problem.r}")
        if self.running:
            return self.handle_state(t, k, x)
        self.pending_state = (t, k, x)  # the loop has not started: only the newest matters

    def handle_state(self, t: float, k: int, x: List[float]) -> None:
        out = self.monitor.step(k, x, t, self.assembly.composed, self.run_dir / wire.TRAJECTORY_FILE)
        if out.check is not None:
            if self.liveness.arrived():  # it had been reported stale
                self.status.set("OK", "running the closed loop")
            if out.resumed:
                self.log.info(f"resuming at step {k} (t={t:g} s) from the latched state")
            check = out.check
            self.verdict_pub.publish(self.trust.sign(wire.VERDICT_TOPIC, wire.step_verdict_document(check)))
            self.margin_pub.publish(Float64(data=float(check.margin)))
            self.log.info(f"step {k}: x {'in' if check.in_cell else 'NOT in'} σ^{k} (margin {check.margin:.4f})")
        if out.verdict is not None:
            return self.finish(out.verdict)
        if out.input is not None:
            u = out.input
            self.signed_input_pub.publish(self.trust.sign(wire.SIGNED_INPUT_TOPIC, wire.input_document(k, u)))
            self.input_pub.publish(messages.to_msg(messages.pack_input(k, u, self.problem.system.inputs)))
            self.liveness.expect(k + 1, time.monotonic())
            self.log.info(f"step {k}: input u={np.round(u, 4).tolist()}")

    def interrupt(self, signum: int) -> None:
        """Stopped by a signal before the end: summary.json with final ``interrupted``."""
        self.verdict = self.monitor.interrupted(signum)
        self.log.warning(f"interrupted: {self.verdict.reason}")
        write_run_files(self.run_dir, self.problem, self.monitor, self.assembly,
                        wire.final_verdict_document(self.problem.hash, self.verdict), self.log, plot=False)


def _run(coord: CoordinatorNode, stop: StopFlag) -> int:
    spin_until(coord, lambda: coord.exit_code is not None, None, stop)
    if coord.exit_code is not None:
        drain(coord, coord.verdict_pub, coord.status, [coord.input_pub, coord.signed_input_pub,
                                                       coord.composed_pub], stop, coord.exit_code)
        return coord.exit_code
    if stop.signum is not None:
        coord.interrupt(stop.signum)
    return stop.exit_code(0)


def main(argv: Optional[list] = None) -> int:
    return run_node(CoordinatorNode, argv, "coordinator", __doc__, PARAMETERS, _run, sim_time=True)

if __name__ == "__main__":
    sys.exit(main())
