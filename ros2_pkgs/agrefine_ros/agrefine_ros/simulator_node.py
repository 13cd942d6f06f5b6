"""Simulator node: the true plant in lock-step with the coordinator, and the sim clock.

Console script ``simulator_node`` of agrefine_ros (``agrefine node simulator --ros-args -p
problem:=config/building8.yaml -p scenario:=corners``). The plant is integrated by the core
library (:func:`agrefine.systems.simulate_piecewise`) under a disturbance of
:func:`agrefine.disturbances.make_disturbance`; topics, QoS, the composed-region document
and ``trajectory.csv`` are :mod:`agrefine.wire`'s.

Parameters: :data:`PARAMETERS` (``agrefine node simulator --help``); ``keystore``:
:mod:`agrefine_ros.trust`.

Topics (relative, in the node's namespace; ``/clock`` absolute, remapped by a namespaced launch)
  ``/clock`` rosgraph_msgs/Clock, published ~20 Hz (wall). RELIABLE, VOLATILE, KEEP_LAST 1: a
      reliable writer matches both rclpy's TimeSource (``QoSProfile(depth=1, reliability=BEST_EFFORT)``)
      and a default (reliable) subscriber; nothing to replay, the next tick supersedes.
  ``plant/hello`` std_msgs/String (out, latched): the ``agrefine.plant_hello/1`` document signed by
      ``simulator``: a fresh nonce of this process, the run it is in and its step
      (:mod:`agrefine.trust.run`).
  ``agrefine/coordinator/run`` std_msgs/String (in, latched, signed by ``coordinator``): the run
      announcement; the simulator adopts the run of the first one that names its nonce, and
      another one only before it applied an input (then it publishes its state again in it).
  ``plant/state/signed`` std_msgs/String (out): the ``agrefine.state/1`` document in
      an envelope signed by ``simulator`` into its run; ``plant/state`` std_msgs/Float64MultiArray
      (out, the same state in the layout of :mod:`agrefine_ros.messages`, dimension
      ``"states"``, ``data=[t, k, x…]``, for plotters and bags). Nothing is published before the
      run is agreed.
  ``plant/input/signed`` std_msgs/String (in): the ``agrefine.input/2`` document, applied
      only if signed by ``coordinator`` into the simulator's run and naming the digest of the
      state it holds (the simulator does not listen to the unsigned ``plant/input`` array at
      all). The signed ones RELIABLE + TRANSIENT_LOCAL, KEEP_LAST 1 (the readers deeper:
      :func:`agrefine.wire.topics.reader_qos`): lock-step exchange where only the newest value
      matters, and a restarted coordinator must receive the last state (and the simulator a
      latched input); the unsigned array KEEP_LAST 20, as the plotter topics below (a recorder
      matched late still gets the run's first states).
  ``COMPOSED_TOPIC`` std_msgs/String (in, latched, signed by ``coordinator`` into the run; only
      without ``initial_state``).
  ``diagnostics``: status ``agrefine/simulator`` every second, stamped at the sim time it holds (this
      node makes the sim time; its own clock is wall time): run, step, messages refused (and
      the last reason), a flood of refused messages and a second publisher on the simulator's
      topics (ERROR).
  ``plant/layout`` std_msgs/String (out, latched, once): the ``agrefine.plant_layout/2``
      document (:func:`agrefine.wire.layout_document`): the arrays' element names and units.
  For plotters: ``plant/<state>`` per state at each kτ, of the message type the model's
      ``System.state_kinds`` declares (:data:`agrefine_ros.messages.STATE_MESSAGES`: the
      building's rooms sensor_msgs/Temperature stamped in sim time, ``frame_id`` = the room;
      the robots' x, y, θ std_msgs/Float64 in m, m, rad); per robot the model declares
      (:func:`agrefine.wire.plant_poses`) ``<robot>/pose`` geometry_msgs/PoseStamped in its frame
      (``map``), stamped kτ in sim time (:func:`agrefine_ros.messages.pose_msg`); and ``plant/applied_input/<ui>``
      std_msgs/Float64, the (clipped) input applied at kτ. RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 20
      (a late plotter or recorder gets the run's history).

Loop: at t = kτ the state is published and the clock holds at kτ until the input of
step k arrives (inputs of other steps or states, unsigned or wrongly signed ones, of another
run, NaN or of the wrong length are refused, logged and counted on /diagnostics); while it is
unanswered its signed envelope is sent again every :data:`agrefine.wire.RESEND_PERIOD` s
(a reader flooded past its queue loses a sample sent once; ``states_resent`` on /diagnostics). The plant is
then integrated over [kτ, (k+1)τ] with the scenario's piecewise-constant disturbance, the fine
trajectory ``t, x…`` is appended to ``<run_dir>/trajectory.csv`` and the input and disturbance
of each piece to ``<run_dir>/applied.csv``, /clock advances at ``rate`` and the state of step
k+1 is published at (k+1)τ/rate wall s after the input came (a one-shot timer: a step may be far
shorter than the clock's 0.05 s tick). After the state of the run's last step (``steps``, default
r of a finite plan) the clock is held there (still published ~20 Hz) until SIGINT/SIGTERM; a lasso
plan without ``steps`` goes on until then. Exit status 0 (2 on a bad problem or parameter).
With an empty guaranteed region, or without a composed message, it just keeps publishing the
clock at t = 0. Each step is logged (INFO) up to the first pass round a lasso's cycle, then one
step every ``PROGRESS_PERIOD`` s (the others at DEBUG; :mod:`agrefine_ros.step_log`).

Restart: if ``trajectory.csv`` already holds samples (the simulator of this run died), the
node resumes from its last sample at a plan step ``t = kτ`` — the last state it published,
or the one it was about to publish — appends to the file (never truncates it) and publishes
that state again once a run answers its new nonce; the coordinator's latched input of step k,
if any, is then applied (it names that same state). Only the file's last period is read (from
its end): a restart costs the same after any number of steps.
"""

from __future__ import annotations

import sys
import time
from typing import List, Optional

import numpy as np
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Float64, Float64MultiArray, String

from agrefine import wire
from agrefine.closed_loop import sample_region
from agrefine.disturbances import make_disturbance
from agrefine.errors import DuplicateMessage, MessageFormatError
from agrefine.problem import load_problem
from agrefine.systems import simulate_piecewise
from agrefine.trust.run import RunError, SimulatorRun
from agrefine.trust.signing import ANY_RUN, COORDINATOR, SIMULATOR

from . import messages
from .messages import diagnostic_array, qos_profile
from .params import RATE_PARAM, STEPS_PARAM, Param, declare, last_step
from .rosenv import run_node
from .run_dir import RUN_DIR_PARAM, resolve_run_dir
from .run_keys import node_keystore
from .step_log import StepLog
from .trust import KEYSTORE_PARAM, NodeTrust, flag_flood, flag_second_publishers

__all__ = ["PARAMETERS", "SimulatorNode", "main"]

PARAMETERS = (
    Param("problem", "", "path of the problem YAML (required)"),
    Param("scenario", "random", "disturbance: random|corners|switching|low|high|file:PATH"),
    Param("seed", 0, "seed of the disturbance and of the initial-state draw"),
    RATE_PARAM,
    STEPS_PARAM,
    Param("pieces", 12, "disturbance pieces per sampling period"),
    Param("substeps", 10, "RK4 steps per piece"),
    Param("initial_state", None, "x0 (float list); unset: drawn with seed from the composed "
                                 "guaranteed region", type="float[]", dynamic=True),
    RUN_DIR_PARAM,
    KEYSTORE_PARAM,
)

#: Bytes of a signed run announcement beyond which it is refused unread.
_RUN_BYTES = 4096


class SimulatorNode(Node):
    """The plant (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("simulator")
        param = declare(self, PARAMETERS).get  # ParameterError: run_node
        self.log = self.get_logger()
        self.problem = load_problem(param("problem"))  # ProblemError: run_node
        self.problem.require_plan()  # the graph runs a written plan (a specification's: agrefine solve)
        self.scenario = str(param("scenario"))
        self.seed = int(param("seed"))
        self.rate = float(param("rate"))
        self.pieces = int(param("pieces"))
        self.substeps = int(param("substeps"))
        if self.rate <= 0 or self.pieces < 1 or self.substeps < 1:
            raise ValueError("rate must be > 0, pieces and substeps >= 1")
        prob = self.problem
        self.last = last_step(param("steps"), prob.plan)  # the run's last step; None: until stopped
        self.disturbance = make_disturbance(self.scenario, prob.w_lo, prob.w_hi, prob.tau,
                                            self.pieces, seed=self.seed)
        run_dir = resolve_run_dir(param("run_dir"))
        self.trajectory = wire.TrajectoryWriter(run_dir / wire.TRAJECTORY_FILE, prob.system.states)
        self.applied = wire.AppliedWriter(run_dir / wire.APPLIED_FILE, prob.system.inputs,
                                          prob.system.disturbances)
        self.states = list(prob.system.states)
        self.inputs = list(prob.system.inputs)
        self.trust = NodeTrust(self, SIMULATOR, prob, node_keystore(param("keystore"), prob))  # KeystoreError: run_node
        self.agreement = SimulatorRun()  # its nonce; the run it adopts (agrefine.trust.run)
        self.refused, self.last_refusal = 0, ""

        self.clock_pub = self.create_publisher(Clock, wire.CLOCK_TOPIC, qos_profile(wire.CLOCK_QOS))
        self.state_pub = self.create_publisher(Float64MultiArray, wire.STATE_TOPIC, qos_profile(wire.PLOT_QOS))
        self.signed_state_pub = self.create_publisher(String, wire.SIGNED_STATE_TOPIC,
                                                      qos_profile(wire.STATE_QOS))
        self.hello_pub = self.create_publisher(String, wire.HELLO_TOPIC, qos_profile(wire.HELLO_QOS))
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS_TOPIC,
                                              qos_profile(wire.DIAGNOSTICS_QOS))
        plot_qos = qos_profile(wire.PLOT_QOS)
        kinds = prob.system.state_kinds
        self.typed_pubs = [(self.create_publisher(messages.STATE_MESSAGES[kind], wire.state_topic(s), plot_qos),
                            kind, s) for s, kind in zip(self.states, kinds)]
        self.applied_pubs = [self.create_publisher(Float64, wire.applied_input_topic(u), plot_qos)
                             for u in self.inputs]
        index = {s: i for i, s in enumerate(self.states)}
        self.pose_pubs = [(self.create_publisher(PoseStamped, pose.topic, plot_qos),
                           (index[pose.x], index[pose.y], index[pose.theta]), pose.frame)
                          for pose in wire.plant_poses(prob.system)[0]]
        self.layout_pub = self.create_publisher(String, wire.LAYOUT_TOPIC, qos_profile(wire.LAYOUT_QOS))
        self.layout_pub.publish(String(data=wire.dumps(wire.layout_document(prob.hash, prob.system))))

        self.t = 0.0                   # sim time (s)
        self.k: Optional[int] = None   # step whose state was published last (holding there)
        self.x: Optional[np.ndarray] = None
        self.held: Optional[dict] = None      # the state document of step k (what an input must answer)
        self.published = False                # the held state was published (in the run)
        self.held_msg: Optional[String] = None  # its signed envelope as published, and when it was sent last
        self.sent_at = 0.0
        self.resent = 0                       # envelopes of held states sent again (wire.RESEND_PERIOD)
        self.advance: Optional[dict] = None   # {"t0": wall, "x_next": ...} while integrating
        self.done = False
        self.from_region = False              # x0 drawn from a composed region (of the run adopted)
        self.input_sub = self.composed_sub = None  # created once a run is adopted (latched samples then arrive)
        self.step_log = StepLog(self.get_logger(), len(self.problem.plan))  # how loudly each step is logged
        self.arrival = self.create_timer(prob.tau / self.rate, self.arrive,  # one-shot: the end of a period
                                         clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.arrival.cancel()

        x0 = param("initial_state")
        if isinstance(x0, str):
            x0 = [float(v) for v in x0.replace("[", " ").replace("]", " ").replace(",", " ").split()]
        if self.resume():
            pass  # a restart: the state of the resumed step is published once a run is adopted
        elif x0 is not None and len(x0) > 0:
            if len(x0) != prob.system.n:
                raise ValueError(f"initial_state has {len(x0)} values, the problem has "
                                 f"{prob.system.n} states ({', '.join(self.states)})")
            self.start(np.asarray(x0, dtype=float), "parameter initial_state")
        else:
            self.from_region = True
            self.log.info(f"waiting for {wire.COMPOSED_TOPIC} to draw the initial state "
                          f"(seed {self.seed}); clock held at t=0")
        self.say_hello()
        self.trust.subscribe(wire.RUN_TOPIC, self.on_run, wire.RUN_QOS)
        self.create_timer(0.05, self.tick)
        self.create_timer(1.0, self.publish_diagnostics)
        self.log.info(f"scenario {self.scenario}, seed {self.seed}, rate {self.rate:g}x, "
                      f"{self.pieces} pieces x {self.substeps} RK4 steps per period; nonce "
                      f"{self.agreement.nonce[:8]}: waiting for a run that answers it")

    # ----------------------------------------------------------------------------------
    def resume(self) -> bool:
        """Resume from ``trajectory.csv`` of this run if it holds samples (see module docs)."""
        if not self.trajectory.path.exists():
            return False
        tau = self.problem.tau
        last = wire.read_trajectory(self.trajectory.path, self.problem.system.n, since=np.inf)
        data = None if last is None else wire.read_trajectory(self.trajectory.path, self.problem.system.n,
                                                              since=last[0][-1] - tau * (1 + 1e-6))
        if data is None:
            raise ValueError(f"{self.trajectory.path} exists but cannot be read: refusing to "
                             "overwrite it (use a fresh run directory)")
        times, xs = data
        steps = np.rint(times / tau)
        at_step = np.flatnonzero((np.abs(times - steps * tau) <= 1e-6 * tau)
                                 & (steps <= (np.inf if self.last is None else self.last)))
        if at_step.size == 0:
            raise ValueError(f"{self.trajectory.path} has no sample at a plan step: cannot resume")
        i = at_step[-1]
        self.x = xs[i].copy()
        if not self.applied.path.exists():
            self.applied.start()
        self.log.warning(f"restarted: resuming from {self.trajectory.path.name} at step "
                         f"{int(steps[i])} (t={times[i]:g} s; the file is kept and appended)")
        self.publish_state(int(steps[i]))
        return True

    def refuse(self, topic: str, what: str, why: str) -> None:
        """Count a refused message (reported on /diagnostics); the first few of a window are logged."""
        self.refused += 1
        self.last_refusal = f"{what}: {why}"
        if self.trust.refused(topic, why):
            self.log.error(f"{what} refused: {why}")

    def say_hello(self) -> None:
        """Publish (latched) the signed hello: this process's nonce, its run, its step."""
        self.hello_pub.publish(self.trust.sign(wire.HELLO_TOPIC, wire.hello_document(
            self.agreement.nonce, self.agreement.run, self.k)))

    def publish_diagnostics(self) -> None:
        values = {"problem_hash": self.problem.hash, "run": self.agreement.run or "",
                  "step": "" if self.k is None else self.k, "inputs_refused": self.refused,
                  "states_resent": self.resent,
                  "last_refusal": self.last_refusal}
        level, message = "OK", "waiting for the initial state" if self.k is None else f"at step {self.k}"
        if self.agreement.run is None:
            message = "waiting for a run announcement that answers this simulator"
        if self.refused:
            level, message = "WARN", f"{self.refused} message(s) refused; last: {self.last_refusal}"
        level, message = flag_second_publishers(
            self, [wire.STATE_TOPIC, wire.SIGNED_STATE_TOPIC, wire.CLOCK_TOPIC, wire.HELLO_TOPIC], values, level,
            message)
        level, message = flag_flood(self.trust.floods(), values, level, message)
        self.diag_pub.publish(diagnostic_array(self, wire.SIMULATOR_STATUS, level, message, values, t=self.t))

    def on_run(self, msg: String) -> None:
        """A run announcement: adopt its run if it answers this simulator (agrefine.trust.run)."""
        topic = self.resolve_topic_name(wire.RUN_TOPIC)
        try:
            signed = self.trust.verify(msg, topic, COORDINATOR, run=ANY_RUN, max_bytes=_RUN_BYTES)
            announced = wire.decode_run(signed.body)
            if announced.problem_hash != self.problem.hash:
                raise MessageFormatError(f"a run of problem {announced.problem_hash[:12]}, not this one")
            decision = self.agreement.offer(signed.run, announced.simulator)
        except DuplicateMessage:
            return
        except (MessageFormatError, RunError) as exc:
            return self.refuse(topic, "run announcement", str(exc))
        if decision in ("ignore", "same"):
            return
        self.trust.run = signed.run
        self.log.info(f"{'adopted' if decision == 'adopt' else 'switched to'} run {signed.run[:12]} "
                      f"({'resumed' if announced.resumed else 'new'}), which answers nonce {self.agreement.nonce[:8]}")
        for sub in (self.input_sub, self.composed_sub):  # anew: the new run's latched samples arrive
            if sub is not None:
                self.destroy_subscription(sub)
        self.input_sub = self.trust.subscribe(wire.SIGNED_INPUT_TOPIC, self.on_input, wire.INPUT_QOS)
        self.composed_sub = None
        if decision == "switch" and self.from_region:  # x0 came from the last run's region: draw it anew
            self.k, self.x, self.held, self.published = None, None, None, False
        if self.from_region and self.k is None:
            self.composed_sub = self.trust.subscribe(wire.COMPOSED_TOPIC, self.on_composed, wire.COMPOSED_QOS)
        elif self.k is not None:
            self.publish_held()
        self.say_hello()

    def on_composed(self, msg: String) -> None:
        if self.k is not None:
            return
        topic = self.resolve_topic_name(wire.COMPOSED_TOPIC)
        try:
            body = self.trust.verify(msg, topic, COORDINATOR).body
            region = wire.decode_composed(body if isinstance(body, dict) else {}, self.states)
        except DuplicateMessage:
            return
        except (wire.WireError, MessageFormatError) as exc:
            return self.refuse(topic, "composed message", str(exc))
        if region.problem_hash != self.problem.hash:
            return self.refuse(topic, "composed message", f"composed controller of problem "
                               f"{region.problem_hash[:12]}, not of this problem ({self.problem.hash[:12]})")
        if region.empty:
            self.log.warning("the guaranteed region is empty: nothing to simulate; clock held at t=0")
            return
        x0 = sample_region(region.factors, 1, np.random.default_rng(self.seed))[0]
        self.start(x0, f"guaranteed region ({region.count} boxes, seed {self.seed})")

    def start(self, x0: np.ndarray, source: str) -> None:
        self.x = x0
        self.log.info(f"initial state from {source}: {np.round(x0, 4).tolist()}")
        self.trajectory.start(0.0, x0)
        self.applied.start()
        self.publish_state(0)

    def publish_state(self, k: int) -> None:
        """Hold the state of step ``k`` (``self.x`` at ``kτ``) and publish it once a run is agreed."""
        self.k = k
        self.t = k * self.problem.tau
        self.held, self.published = wire.state_document(self.t, k, self.x), False
        self.publish_clock()
        if self.agreement.run is not None:
            self.publish_held()

    def publish_held(self) -> None:
        """Publish the held state, signed into the run, and its arrays and typed copies."""
        k = self.k
        self.published = True
        packed = messages.pack_state(self.t, k, self.x, self.states)
        self.held_msg, self.sent_at = self.trust.sign(wire.SIGNED_STATE_TOPIC, self.held), time.monotonic()
        self.signed_state_pub.publish(self.held_msg)
        self.state_pub.publish(messages.to_msg(packed))
        for (pub, kind, name), value in zip(self.typed_pubs, self.x):
            pub.publish(messages.state_msg(kind, self.t, value, name))
        for pub, (ix, iy, ith), frame in self.pose_pubs:
            pub.publish(messages.pose_msg(self.t, self.x[ix], self.x[iy], self.x[ith], frame))
        if self.last is not None and k >= self.last:
            self.done = True
            what = "last plan step" if self.last == self.problem.plan.horizon else "last step of the run"
            self.log.info(f"published state k={k} ({what}) at t={self.t:g} s; "
                          f"plan finished, /clock held at t={self.t:g} s until shutdown")
        else:
            self.step_log(k)(f"published state k={k} at t={self.t:g} s; waiting for the input of step {k}")


    def on_input(self, msg: String) -> None:
        topic = self.resolve_topic_name(wire.SIGNED_INPUT_TOPIC)
        try:
            k, u, state = wire.decode_input(self.trust.verify(msg, topic, COORDINATOR).body, len(self.inputs))
        except DuplicateMessage:
            return
        except MessageFormatError as exc:  # AuthenticationError too
            return self.refuse(topic, "input", str(exc))
        if self.k is None or self.advance is not None or self.done or k != self.k or not self.published:
            self.log.warning(f"input for step {k} ignored (current step "
                             f"{self.k if self.k is not None else 'none'}"
                             f"{', integrating' if self.advance is not None else ''})")
            return
        if state != wire.state_digest(self.held):
            return self.refuse(topic, "input", f"the input of step {k} answers another state (digest "
                               f"{state[:12]}), not the one this simulator holds")
        self.agreement.committed = True
        prob = self.problem
        u = np.clip(np.asarray(u, dtype=float), prob.u_lo, prob.u_hi)
        w = self.disturbance.values(k)  # (pieces, q)
        x = self.x[None, :]
        dt = prob.tau / self.pieces
        rows = []
        for j in range(self.pieces):
            x = simulate_piecewise(prob.system, x, u[None, :], w[j:j + 1, None, :], dt, self.substeps)
            rows.append((k * prob.tau + (j + 1) * dt, x[0].copy()))
        self.trajectory.append(rows)
        for pub, value in zip(self.applied_pubs, u):
            pub.publish(Float64(data=float(value)))
        self.applied.append([(k * prob.tau + j * dt, k * prob.tau + (j + 1) * dt, u, w[j])
                             for j in range(self.pieces)])
        self.advance = {"t0": time.monotonic(), "x_next": x[0].copy()}
        self.arrival.reset()  # fires once, τ/rate wall s from now
        self.step_log(k)(f"input of step {k} applied: u={np.round(u, 4).tolist()}")

    def publish_clock(self) -> None:
        msg = Clock()
        sec = int(self.t)
        msg.clock.sec = sec
        msg.clock.nanosec = int(round((self.t - sec) * 1e9)) % 1_000_000_000
        self.clock_pub.publish(msg)

    def arrive(self) -> None:
        """The end of the period being integrated: the state of the next step (once)."""
        self.arrival.cancel()
        if self.advance is not None:
            self.x = self.advance["x_next"]
            self.advance = None
            self.publish_state(self.k + 1)

    def tick(self) -> None:
        if self.advance is not None:
            tau = self.problem.tau
            elapsed = (time.monotonic() - self.advance["t0"]) * self.rate
            if elapsed >= tau:
                return self.arrive()
            self.t = self.k * tau + elapsed
        elif self.published and self.held_msg is not None and time.monotonic() - self.sent_at >= wire.RESEND_PERIOD:
            self.resend_held()
        self.publish_clock()

    def resend_held(self) -> None:
        """The held state's envelope again, unanswered for :data:`agrefine.wire.RESEND_PERIOD` s (a
        flooded reader may have lost it; one that has it ignores the copy); the arrays and typed
        copies are not repeated."""
        self.signed_state_pub.publish(self.held_msg)
        self.sent_at = time.monotonic()
        self.resent += 1


def main(argv: Optional[List[str]] = None) -> int:
    """``agrefine node simulator``: run the node until it ends; its exit status (the module docstring)."""
    return run_node(SimulatorNode, argv, "simulator", __doc__, PARAMETERS)

if __name__ == "__main__":
    sys.exit(main())
