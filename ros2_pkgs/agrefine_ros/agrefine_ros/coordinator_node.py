"""Coordinator node: composes the local controllers and closes the loop at τ.

Console script ``coordinator_node`` (``agrefine node coordinator --ros-args -p problem:=PATH``;
parameters: :data:`PARAMETERS`, ``--help``; ``use_sim_time`` defaults to **true**). The logic
is the core's: :mod:`agrefine.assembly` (controllers received, certified with the sound
operator, composed), :mod:`agrefine.plan_monitor` (each state checked, then the input or the
verdict), :mod:`agrefine.liveness` (stale and ``stalled`` states), :mod:`agrefine.io.run_files`
(summary.json, trajectory.png), :mod:`agrefine.trust.run` (the run every signed document is
bound to); topics and documents are :mod:`agrefine.wire`'s, exit statuses
:mod:`agrefine.exit_status`'s.

Controller documents must be signed by their subsystem and states by ``simulator``, all into
this run (:mod:`agrefine_ros.trust`); a refused document is logged and reported as an ERROR on
``diagnostics`` (:mod:`agrefine_ros.status`; a flood of them is counted, not logged one by one,
and reported with the topic's publishers), and the node keeps running. Controllers are
certified in a worker thread (:class:`Certifier`, at most ``certify_timeout`` s each), so the
executor keeps reading its topics and running its timers meanwhile. The run: the id recorded in
``<run_dir>/run.json`` (a coordinator restarted there resumes that run), else a fresh one,
whose first state must be of step 0; announced, signed and latched, on
``agrefine/coordinator/run``, answering the nonce of the simulator's ``plant/hello``.

It never actuates without a complete certified composed controller (else verdict ``refused``)
and starts the loop once ``wait_for_node`` subscribed to the loop topics. It publishes, signed,
the composed region, the verdicts and the input (naming the state it answers; also as an
unsigned array, each step's margin as std_msgs/Float64 and its cell σ^k on ``agrefine/coordinator/cell``,
and per robot the model declares a ``<robot>/cmd_vel`` geometry_msgs/TwistStamped stamped at the answered
state's sim time, for tools and plotters: the simulator acts only on the signed input; when the
state it answered comes again, the simulator has not received it, and its envelope is sent again,
:meth:`CoordinatorNode.answer_again`), and after each step rewrites ``summary.json`` (atomically, of
bounded size: the run so far, final ``null``).

Service ``agrefine/coordinator/control_input`` (``agrefine_interfaces/srv/ControlInput``): the input
``C_c^X(x, k)`` of the composed controller at a state and plan step, or why none (no composed
controller yet, outside the guaranteed region, a step beyond the plan, a malformed request:
:func:`agrefine.control_query.control_input`); none without ``agrefine_interfaces`` installed.

The run ends at its last step (``steps``, default ``r`` of a finite plan) with the final verdict; a
lasso plan without ``steps`` runs until stopped. SIGINT/SIGTERM: a lasso run without a last step
ends there, with the final verdict over the steps so far (``satisfied``, exit 0, if every one was
in its cell: stopping is how such a run ends); any other run gets final ``interrupted``, exit
``128 + signal``. Each step is logged (INFO) up to the first pass round a lasso's cycle, then one
line every :data:`~agrefine_ros.step_log.PROGRESS_PERIOD` s (the steps in between at DEBUG), so a long
run's log grows by a bounded rate. The full behaviour: ``ros2_pkgs/agrefine_ros/README.md``.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Dict, List, Optional

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray, String

from agrefine import wire
from agrefine.assembly import ControllerAssembly, IgnoredController, certify
from agrefine.composition import region_phrase
from agrefine.control_query import control_input
from agrefine.errors import DuplicateMessage, MessageFormatError
from agrefine.exit_status import verdict_status
from agrefine.io.plots import preload
from agrefine.io.run_files import write_run_files, write_summary
from agrefine.liveness import Liveness
from agrefine.plan_monitor import PlanMonitor, PlanVerdict
from agrefine.problem import load_problem
from agrefine.trust.run import RunIdentity
from agrefine.trust.signing import ANY_RUN, COORDINATOR, SIMULATOR

from . import messages
from .messages import qos_profile
from .params import RATE_PARAM, STEPS_PARAM, Param, declare, last_step
from .rosenv import StopFlag, SubscriptionGate, drain, run_node, spin_until
from .run_dir import RUN_DIR_PARAM, resolve_run_dir
from .run_keys import node_keystore
from .services import service_types
from .status import NodeStatus
from .step_log import PROGRESS_PERIOD, StepLog
from .trust import KEYSTORE_PARAM, NodeTrust

__all__ = ["PARAMETERS", "Certifier", "CoordinatorNode", "main"]

PARAMETERS = (
    Param("problem", "", "path of the problem YAML (required)"),
    Param("timeout", 300.0, "wall seconds to wait for every controller"),
    RUN_DIR_PARAM,
    Param("wait_for_node", "", "start the loop once this node (same namespace) subscribed to "
                               "the loop topics"),
    Param("wait_for_node_timeout", 10.0, "wall seconds to wait for wait_for_node"),
    Param("plot", True, "draw trajectory.png after the verdict"),
    RATE_PARAM,
    STEPS_PARAM,
    Param("liveness_grace", 10.0, "wall seconds a state may be late (from when it was due or the "
                                  "simulator was last seen, at most twice) before the run is stalled"),
    Param("certify_timeout", 60.0, "wall seconds the certification of one controller may take"),
    KEYSTORE_PARAM,
)

#: Bytes of a signed hello envelope beyond which it is refused unread.
_HELLO_BYTES = 4096


class Certifier:
    """Certifies controllers in one worker thread (:func:`agrefine.assembly.certify`), so that the
    executor's timers and subscriptions run meanwhile: :meth:`submit` a prepared controller (the
    newest of a subsystem replaces one not started yet), :meth:`results` gives the finished ones,
    ``[(name, controller, refusal or None)]``. Each certification stops after ``seconds``."""

    def __init__(self, problem, seconds: float):
        self.problem, self.seconds = problem, float(seconds)
        self.pending: Dict[str, object] = {}
        self.done: list = []
        self.busy: Optional[str] = None  # the subsystem being certified
        self.cond = threading.Condition()
        threading.Thread(target=self._work, name="certify", daemon=True).start()

    def submit(self, name: str, ctrl) -> None:
        with self.cond:
            self.pending[name] = ctrl
            self.cond.notify()

    def results(self) -> list:
        with self.cond:
            done, self.done = self.done, []
        return done

    def _work(self) -> None:
        while True:
            with self.cond:
                while not self.pending:
                    self.cond.wait()
                name = next(iter(self.pending))
                ctrl = self.pending.pop(name)
                self.busy = name
            try:
                certify(self.problem, ctrl, time.monotonic() + self.seconds)
                error = None
            except IgnoredController as exc:
                error = str(exc)
            except Exception as exc:  # noqa: BLE001  a hostile document costs a refusal, never the node
                error = f"controller of {name} cannot be certified ({type(exc).__name__}: {str(exc)[:200]}); ignored"
            with self.cond:
                self.busy = None
                self.done.append((name, ctrl, error))


class CoordinatorNode(Node):
    """The coordinator (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("coordinator")
        param = declare(self, PARAMETERS).get  # ParameterError: run_node
        self.problem, self.timeout = load_problem(param("problem")), float(param("timeout"))  # ProblemError: run_node
        self.problem.require_plan()  # the graph runs a written plan (a specification's: agrefine solve)
        self.trust = NodeTrust(self, COORDINATOR, self.problem,
                               node_keystore(param("keystore"), self.problem))  # KeystoreError: run_node
        self.liveness = Liveness(self.problem.tau, float(param("rate")), float(param("liveness_grace")))
        self.gate = SubscriptionGate(self, str(param("wait_for_node") or ""), wire.LOOP_TOPICS,
                                     float(param("wait_for_node_timeout")))
        self.run_dir, self.plot = resolve_run_dir(param("run_dir")), bool(param("plot"))
        self.identity = RunIdentity.of(self.run_dir, self.problem.hash)  # RunError (a ProblemError): main
        self.trust.run = self.identity.run
        self.simulator: Optional[str] = None     # the nonce of the simulator the announcement answers
        self.assembly = ControllerAssembly(self.problem)  # controllers received, their composition
        self.certifier = Certifier(self.problem, float(param("certify_timeout")))
        self.monitor = PlanMonitor(self.problem.plan, self.problem.tau,
                                   last_step(param("steps"), self.problem.plan))  # ParameterError: run_node
        self.run_info: tuple = ({}, None)          # (subsystem summaries, region) of the composed controller
        self.summary_error: Optional[str] = None  # why summary.json could not be written last
        self.step_logs = StepLog(self.get_logger(), len(self.problem.plan))  # how loudly each step is logged
        self.running = False                     # the loop has started
        self.pending_state = None                # newest (t, k, x, digest, envelope) received before the loop started
        self.answered: Optional[tuple] = None    # (state envelope text, its input's envelope, when sent last)
        self.verdict: Optional[PlanVerdict] = None  # the final verdict
        self.exit_code: Optional[int] = None        # set when finished
        self.status = NodeStatus(self, wire.COORDINATOR_STATUS, [wire.VERDICT_TOPIC, wire.COMPOSED_TOPIC,
                                 wire.INPUT_TOPIC, wire.SIGNED_INPUT_TOPIC, wire.RUN_TOPIC], self.diagnostic_values,
                                 "waiting for controllers", self.trust.floods)
        self.verdict_pub = self.create_publisher(String, wire.VERDICT_TOPIC, qos_profile(wire.VERDICT_QOS))
        self.composed_pub = self.create_publisher(String, wire.COMPOSED_TOPIC, qos_profile(wire.COMPOSED_QOS))
        self.input_pub = self.create_publisher(Float64MultiArray, wire.INPUT_TOPIC, qos_profile(wire.PLOT_QOS))
        self.signed_input_pub = self.create_publisher(String, wire.SIGNED_INPUT_TOPIC, qos_profile(wire.INPUT_QOS))
        self.margin_pub = self.create_publisher(Float64, wire.MARGIN_TOPIC, qos_profile(wire.PLOT_QOS))
        self.cell_pub = self.create_publisher(Float64MultiArray, wire.CELL_TOPIC, qos_profile(wire.PLOT_QOS))
        inputs = {u: j for j, u in enumerate(self.problem.system.inputs)}
        self.command_pubs = [(self.create_publisher(TwistStamped, command.topic, qos_profile(wire.PLOT_QOS)),
                              inputs[command.linear], inputs[command.angular], command.frame)
                             for command in wire.plant_poses(self.problem.system)[1]]
        self.run_pub = self.create_publisher(String, wire.RUN_TOPIC, qos_profile(wire.RUN_QOS))
        types = service_types()
        if types is None:
            self.get_logger().warning("agrefine_interfaces is not installed: no control_input service")
        else:
            self.create_service(types.ControlInput, wire.COORDINATOR_CONTROL_SERVICE, self.on_control_input)
        self.log, self.started = self.get_logger(), time.monotonic()  # started: for the timeout
        self.state_bytes = 4096 + 64 * self.problem.system.n  # a signed state is well within
        self.announce()
        for name in self.assembly.names:
            self.trust.subscribe(wire.controller_topic(name), lambda msg, name=name: self.on_controller(name, msg),
                                 wire.CONTROLLER_QOS)
        self.trust.subscribe(wire.SIGNED_STATE_TOPIC, self.on_state, wire.STATE_QOS)
        self.trust.subscribe(wire.HELLO_TOPIC, self.on_hello, wire.HELLO_QOS)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        for period, callback in ((1.0, self.status.publish), (0.5, self.check_timeout), (0.05, self.check_gate),
                                 (0.2, self.check_liveness), (0.05, self.collect_certified)):
            self.create_timer(period, callback, clock=wall)
        self.log.info(f"problem {self.problem.name} ({self.problem.hash[:12]}), "
                      f"{'resumed' if self.identity.resumed else 'new'} run {self.identity.run[:12]}: waiting for "
                      f"the controllers of {', '.join(self.assembly.names)} (timeout {self.timeout:g} s)")
        self.status.publish()

    def diagnostic_values(self) -> dict:
        step = self.monitor.last_step
        return {"problem_hash": self.problem.hash, "run": self.identity.run,
                "controllers": ",".join(self.assembly.received), "certifying": self.certifier.busy or "",
                "step": "" if step is None else step, "final": self.verdict.final if self.verdict else ""}

    def on_control_input(self, request, response):
        """ControlInput: the composed controller's input at ``(request.state, request.step)``."""
        composed = self.assembly.composed
        response.states = list(self.problem.system.states)
        if composed is None:
            response.inputs = list(self.problem.system.inputs)
            response.valid = False
            response.reason = f"no composed controller yet (controllers received: {', '.join(self.assembly.received)})"
            return response
        answer = control_input(composed, request.state, int(request.step))
        response.valid, response.input, response.inputs = answer.valid, answer.input, answer.inputs
        response.position, response.reason = answer.position, answer.reason
        return response

    def announce(self) -> None:
        """Publish (latched) the signed announcement of the run, answering the simulator's nonce."""
        self.run_pub.publish(self.trust.sign(wire.RUN_TOPIC, wire.run_document(
            self.problem.hash, self.identity.resumed, self.simulator)))

    def refused(self, topic: str, what: str, why: str) -> None:
        """A refused message: counted; the first few of a window logged and reported on diagnostics."""
        if self.trust.refused(topic, why):
            self.status.refused(what, why)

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
        """Report a stale state, end the run ``stalled`` past the deadline (agrefine.liveness); the
        simulator is seen while a node named ``simulator`` of this namespace publishes its signed
        state (a name anyone may take: the deadline is then at most doubled, never lifted)."""
        now = time.monotonic()
        ns = self.get_namespace()
        if any(p.node_name == "simulator" and p.node_namespace == ns
               for p in self.get_publishers_info_by_topic(self.resolve_topic_name(wire.SIGNED_STATE_TOPIC))):
            self.liveness.seen(now)
        sim_now = self.get_clock().now().nanoseconds * 1e-9 if self.get_parameter("use_sim_time").value else None
        late = self.liveness.check(now, sim_now) if self.exit_code is None else None
        if late is not None and late.kind == "stalled":
            self.finish(PlanVerdict("stalled", late.reason))
        elif late is not None:
            self.status.set("WARN", late.reason)
            self.log.warning(late.reason)

    def on_hello(self, msg: String) -> None:
        """The simulator's nonce (a fresh one at each start): the run announcement answers it."""
        topic = self.resolve_topic_name(wire.HELLO_TOPIC)
        try:
            signed = self.trust.verify(msg, topic, SIMULATOR, run=ANY_RUN, max_bytes=_HELLO_BYTES)
            hello = wire.decode_hello(signed.body)
        except DuplicateMessage:
            return
        except MessageFormatError as exc:  # AuthenticationError too
            return self.refused(topic, f"hello on {topic}", str(exc))
        if hello.nonce != self.simulator:
            self.simulator = hello.nonce
            self.log.info(f"simulator {hello.nonce[:8]} (run {(hello.run or 'none')[:12]}, step "
                          f"{'none' if hello.k is None else hello.k}): announcing run {self.identity.run[:12]} to it")
            self.announce()

    def on_controller(self, name: str, msg: String) -> None:
        if self.exit_code is not None:
            return
        topic = self.resolve_topic_name(wire.controller_topic(name))
        try:  # also once composed: what is refused is counted (a flood is reported all along)
            body = self.trust.verify(msg, topic, name).body
        except DuplicateMessage:
            return
        except MessageFormatError as exc:  # AuthenticationError too
            return self.refused(topic, f"controller on {topic}", str(self.assembly.refuse(name, str(exc))))
        if self.assembly.composed is not None:
            return
        try:
            ctrl = self.assembly.prepare(name, body)
        except IgnoredController as exc:
            return self.refused(topic, f"controller on {topic}", str(exc))
        self.certifier.submit(name, ctrl)  # its result: collect_certified

    def collect_certified(self) -> None:
        """Record the controllers the certifier finished (here, on the executor: the assembly is its)."""
        for name, ctrl, error in self.certifier.results():
            if self.exit_code is not None or self.assembly.composed is not None:
                continue
            topic = self.resolve_topic_name(wire.controller_topic(name))
            if error is not None:
                self.refused(topic, f"controller on {topic}", str(self.assembly.refuse(name, error)))
                continue
            refusal = self.assembly.accept(name, ctrl)
            self.log.info(f"controller of {name}: {self.assembly.controllers[name].status} "
                          f"({len(self.assembly.controllers)}/{len(self.assembly.names)})")
            if refusal is not None:
                return self.finish(PlanVerdict("refused", refusal))
            if self.assembly.composed is not None:
                self.gate.start()
                return self.check_gate()

    def check_gate(self) -> None:
        """Start the loop once ``wait_for_node`` subscribes to the loop's topics (or times out)."""
        if not self.running and self.exit_code is None and self.gate.opens():
            self.start_loop()

    def start_loop(self) -> None:
        self.running = True
        names, region = self.assembly.names, self.assembly.region
        self.composed_pub.publish(self.trust.sign(wire.COMPOSED_TOPIC,
                                                  wire.composed_document(self.problem.hash, names, region)))
        self.log.info(f"composed {', '.join(names)}: guaranteed region {region_phrase(self.assembly.composed)}")
        if region["count"] == 0:
            return self.finish(PlanVerdict("refused", "the guaranteed region V_1^0 ⋒ … ⋒ V_m^0 is empty"))
        self.status.set("OK", "running the closed loop")
        if self.plot:  # matplotlib imported while the loop waits on the plant: a stop then only draws the plots
            threading.Thread(target=preload, name="preload-plots", daemon=True).start()
        self.run_info = (self.assembly.summaries(), region)  # what every summary.json of the run repeats
        self.liveness.expect(0, time.monotonic())
        if self.pending_state is not None:
            state, self.pending_state = self.pending_state, None
            self.handle_state(*state)

    def on_state(self, msg: String) -> None:
        if self.exit_code is not None:
            return
        topic = self.resolve_topic_name(wire.SIGNED_STATE_TOPIC)
        try:
            body = self.trust.verify(msg, topic, SIMULATOR, max_bytes=self.state_bytes).body
            t, k, x = wire.decode_state(body, self.problem.system.n)
        except DuplicateMessage:
            return self.answer_again(msg.data)
        except MessageFormatError as exc:  # AuthenticationError too
            return self.refused(topic, f"state on {topic}", str(exc))
        r = self.monitor.r
        if r is not None and k > r:
            return self.refused(topic, f"state of step {k}",
                                f"the plan has steps 0..{r}" if r == self.problem.plan.horizon
                                else f"the run ends at step {r} (parameter steps)")
        if self.monitor.first_step is None and self.identity.first_state(k) is not None:
            return self.refused(topic, f"state of step {k}", self.identity.first_state(k))
        state = (t, k, x, wire.state_digest(body), msg.data)
        if self.running:
            return self.handle_state(*state)
        self.pending_state = state  # the loop has not started: only the newest matters

    def answer_again(self, state_text: str) -> None:
        """The state answered last came again (the simulator sends it again while no input reached
        it): send that input's envelope again, at most every half :data:`agrefine.wire.RESEND_PERIOD`
        (a replay of the state cannot make the coordinator flood the plant's input topic)."""
        if self.answered is None or self.exit_code is not None or state_text != self.answered[0]:
            return
        now = time.monotonic()
        if now - self.answered[2] >= wire.RESEND_PERIOD / 2:
            self.signed_input_pub.publish(self.answered[1])
            self.answered = (state_text, self.answered[1], now)

    def handle_state(self, t: float, k: int, x: List[float], digest: str, text: str) -> None:
        out = self.monitor.step(k, x, t, self.assembly.composed, self.run_dir / wire.TRAJECTORY_FILE)
        if out.check is not None:
            if self.liveness.arrived():  # it had been reported stale
                self.status.set("OK", "running the closed loop")
            if out.resumed:
                self.log.info(f"resuming run {self.identity.run[:12]} at step {k} (t={t:g} s)")
            check = out.check
            self.verdict_pub.publish(self.trust.sign(wire.VERDICT_TOPIC, wire.step_verdict_document(check)))
            self.margin_pub.publish(Float64(data=float(check.margin)))
            cell = self.problem.plan.cell_at(k)
            self.cell_pub.publish(messages.cell_msg(cell.lo, cell.hi))
            log = self.step_log(k)
            at = "" if check.position is None else f" (position {check.position})"
            log(f"step {k}: x {'in' if check.in_cell else 'NOT in'} σ^{k}{at} (margin {check.margin:.4f})")
        if out.verdict is not None:
            return self.finish(out.verdict)
        if out.input is not None:
            u = out.input
            self.write_current_summary()  # before the input: a run killed once it is out has a summary of step k
            signed = self.trust.sign(wire.SIGNED_INPUT_TOPIC, wire.input_document(k, u, digest))
            self.signed_input_pub.publish(signed)
            self.answered = (text, signed, time.monotonic())
            self.input_pub.publish(messages.to_msg(messages.pack_input(k, u, self.problem.system.inputs)))
            for pub, iv, iom, frame in self.command_pubs:  # for people and tools (the simulator: signed input only)
                pub.publish(messages.twist_msg(t, u[iv], u[iom], frame))
            self.liveness.expect(k + 1, time.monotonic())
            self.step_log(k)(f"step {k}: input u={np.round(u, 4).tolist()}")

    def step_log(self, k: int):
        """The logger call for the lines of step ``k`` (:class:`~agrefine_ros.step_log.StepLog`); the
        first step of each period also gets a line on the run so far."""
        log = self.step_logs(k)
        if not self.step_logs.new_period:
            return log
        p = self.monitor.progress()
        self.log.info(f"run so far: {p['steps_checked']} steps checked (steps {p['first_step']}..{p['last_step']}), "
                      f"worst margin {p['worst_margin']:.4f}, {p['steps_outside']} outside their cell; each step "
                      f"is logged at DEBUG, one every {PROGRESS_PERIOD:g} s at INFO")
        return self.log.info

    def write_current_summary(self) -> None:
        """``summary.json`` of the run so far (final ``null``); a failure is logged once per reason."""
        try:
            write_summary(self.run_dir, self.problem, self.monitor, self.run_info[0], self.run_info[1])
            self.summary_error = None
        except OSError as exc:
            if str(exc) != self.summary_error:
                self.summary_error = str(exc)
                self.log.error(f"cannot write {wire.SUMMARY_FILE}: {exc}")

    def interrupt(self, signum: int) -> None:
        """Stopped by signal ``signum``: the end of a lasso run without a last step (its final verdict,
        :meth:`finish`), else before the end: summary.json with final ``interrupted``."""
        verdict = self.monitor.stopped(signum, self.run_dir / wire.TRAJECTORY_FILE)
        if verdict.final != "interrupted" and self.running:
            return self.finish(verdict)
        self.verdict = verdict
        self.log.warning(f"interrupted: {self.verdict.reason}")
        write_run_files(self.run_dir, self.problem, self.monitor, self.assembly,
                        wire.final_verdict_document(self.problem.hash, self.verdict), self.log, plot=False)


def _run(coord: CoordinatorNode, stop: StopFlag) -> int:
    spin_until(coord, lambda: coord.exit_code is not None, None, stop)
    pubs = [coord.input_pub, coord.signed_input_pub, coord.composed_pub]
    if coord.exit_code is None and stop.signum is not None:
        coord.interrupt(stop.signum)
        if coord.exit_code is None:
            return stop.exit_code(0)
        # A lasso run ended by the stop: its files are written; the other nodes are stopping too.
        drain(coord, coord.verdict_pub, coord.status, pubs, None, coord.exit_code, budget=1.0)
        return coord.exit_code
    drain(coord, coord.verdict_pub, coord.status, pubs, stop, coord.exit_code)
    return coord.exit_code


def main(argv: Optional[list] = None) -> int:
    """``agrefine node coordinator``: run the node until it ends; its exit status (the module docstring)."""
    return run_node(CoordinatorNode, argv, "coordinator", __doc__, PARAMETERS, _run, sim_time=True)

if __name__ == "__main__":
    sys.exit(main())
