"""Simulator node: the true plant in lock-step with the coordinator, and the sim clock.

Console script ``simulator_node`` of agrefine_ros (``agrefine node simulator --ros-args -p
problem:=config/building8.yaml -p scenario:=corners``). The plant is integrated by the core
library (:func:`agrefine.systems.simulate_piecewise`) under a disturbance of
:func:`agrefine.disturbances.make_disturbance`; topics, QoS, the composed-region document
and ``trajectory.csv`` are :mod:`agrefine.wire`'s.

Parameters: :data:`PARAMETERS` (``agrefine node simulator --help``); ``keystore``:
:mod:`agrefine_ros.trust`.

Topics (relative, in the node's namespace; ``/clock`` absolute, remapped by a namespaced launch)
  ``/clock`` rosgraph_msgs/Clock, published ~20 Hz (wall). BEST_EFFORT, VOLATILE,
      KEEP_LAST 1 — the ROS convention and exactly what rclpy's TimeSource subscribes with
      (``QoSProfile(depth=1, reliability=BEST_EFFORT)``); a lost tick is superseded by the next.
  ``plant/state/signed`` std_msgs/String (out): the ``agrefine.state/1`` document in
      an envelope signed by ``simulator``; ``plant/state`` std_msgs/Float64MultiArray
      (out, the same state in the layout of :mod:`agrefine_ros.messages`, dimension
      ``"states"``, ``data=[t, k, x…]``, for plotters and bags).
  ``plant/input/signed`` std_msgs/String (in): the ``agrefine.input/1`` document, applied
      only if signed by ``coordinator`` (the simulator does not listen to the unsigned
      ``plant/input`` array at all). All RELIABLE + TRANSIENT_LOCAL, KEEP_LAST 1:
      lock-step exchange where only the newest value matters, and a restarted coordinator
      must receive the last state (and the simulator a latched input).
  ``COMPOSED_TOPIC`` std_msgs/String (in, latched, signed by ``coordinator``; only without
      ``initial_state``).
  ``diagnostics``: status ``agrefine/simulator`` every second: step, inputs refused (and
      the last reason), a second publisher on the simulator's topics (ERROR).
  ``plant/layout`` std_msgs/String (out, latched, once): the ``agrefine.plant_layout/1``
      document (:func:`agrefine.wire.layout_document`): the arrays' element names and units.
  For plotters: ``plant/<state>`` per state at each kτ, of the message type the model's
      ``System.state_kinds`` declares (:data:`agrefine_ros.messages.STATE_MESSAGES`: the
      building's rooms sensor_msgs/Temperature stamped in sim time, ``frame_id`` = the room;
      the robots' x, y, θ std_msgs/Float64 in m, m, rad), and ``plant/applied_input/<ui>``
      std_msgs/Float64, the (clipped) input applied at kτ. RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 20
      (a late plotter or recorder gets the run's history).

Loop: at t = kτ the state is published once and the clock holds at kτ until the input of
step k arrives (inputs of other steps, unsigned or wrongly signed ones, NaN or of the wrong
length are refused, logged and counted on /diagnostics). The plant is then integrated
over [kτ, (k+1)τ] with the scenario's piecewise-constant disturbance, the fine trajectory
``t, x…`` is appended to ``<run_dir>/trajectory.csv`` and the input and disturbance of each
piece to ``<run_dir>/applied.csv``, /clock advances at
``rate`` and the state of step k+1 is published at (k+1)τ. After the last plan step's state
(k = r) the clock is held at rτ (still published ~20 Hz) until SIGINT/SIGTERM; exit status 0 (2 on a bad
problem or parameter). With an empty guaranteed region, or without a composed message, it
just keeps publishing the clock at t = 0.

Restart: if ``trajectory.csv`` already holds samples (the simulator of this run died), the
node resumes from its last sample at a plan step ``t = kτ`` — the last state it published,
or the one it was about to publish — appends to the file (never truncates it) and publishes
that state again; the coordinator's latched input of step k, if any, is then applied.
"""

from __future__ import annotations

import sys
import time
from typing import List, Optional

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64, Float64MultiArray, String

from agrefine import wire
from agrefine.closed_loop import sample_region
from agrefine.disturbances import make_disturbance
from agrefine.problem import load_problem
from agrefine.systems import simulate_piecewise

from agrefine.errors import MessageFormatError
from agrefine.trust.signing import COORDINATOR, SIMULATOR

from . import messages
from .messages import diagnostic_array, qos_profile
from .params import RATE_PARAM, Param, declare
from .rosenv import run_node
from .run_dir import RUN_DIR_PARAM, resolve_run_dir
from .run_keys import node_keystore
from .trust import KEYSTORE_PARAM, NodeTrust, flag_second_publishers

__all__ = ["PARAMETERS", "SimulatorNode", "main"]

PARAMETERS = (
    Param("problem", "", "path of the problem YAML (required)"),
    Param("scenario", "random", "disturbance: random|corners|switching|low|high|file:PATH"),
    Param("seed", 0, "seed of the disturbance and of the initial-state draw"),
    RATE_PARAM,
    Param("pieces", 12, "disturbance pieces per sampling period"),
    Param("substeps", 10, "RK4 steps per piece"),
    Param("initial_state", None, "x0 (float list); unset: drawn with seed from the composed "
                                 "guaranteed region", type="float[]", dynamic=True),
    RUN_DIR_PARAM,
    KEYSTORE_PARAM,
)


class SimulatorNode(Node):
    """The plant (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("simulator")
        param = declare(self, PARAMETERS).get  # ParameterError: run_node
        self.log = self.get_logger()
        self.problem = load_problem(param("problem"))  # ProblemError: run_node
        self.scenario = str(param("scenario"))
        self.seed = int(param("seed"))
        self.rate = float(param("rate"))
        self.pieces = int(param("pieces"))
        self.substeps = int(param("substeps"))
        if self.rate <= 0 or self.pieces < 1 or self.substeps < 1:
            raise ValueError("rate must be > 0, pieces and substeps >= 1")
        prob = self.problem
        self.disturbance = make_disturbance(self.scenario, prob.w_lo, prob.w_hi, prob.tau,
                                            self.pieces, seed=self.seed)
        run_dir = resolve_run_dir(param("run_dir"))
        self.trajectory = wire.TrajectoryWriter(run_dir / wire.TRAJECTORY_FILE, prob.system.states)
        self.applied = wire.AppliedWriter(run_dir / wire.APPLIED_FILE, prob.system.inputs,
                                          prob.system.disturbances)
        self.states = list(prob.system.states)
        self.inputs = list(prob.system.inputs)
        self.trust = NodeTrust(self, SIMULATOR, prob.hash, node_keystore(param("keystore"), prob))  # KeystoreError: run_node
        self.refused, self.last_refusal = 0, ""

        self.clock_pub = self.create_publisher(Clock, wire.CLOCK_TOPIC, qos_profile(wire.CLOCK_QOS))
        self.state_pub = self.create_publisher(Float64MultiArray, wire.STATE_TOPIC, qos_profile(wire.STATE_QOS))
        self.signed_state_pub = self.create_publisher(String, wire.SIGNED_STATE_TOPIC,
                                                      qos_profile(wire.STATE_QOS))
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS_TOPIC,
                                              qos_profile(wire.DIAGNOSTICS_QOS))
        plot_qos = qos_profile(wire.PLOT_QOS)
        kinds = prob.system.state_kinds
        self.typed_pubs = [(self.create_publisher(messages.STATE_MESSAGES[kind], wire.state_topic(s), plot_qos),
                            kind, s) for s, kind in zip(self.states, kinds)]
        self.applied_pubs = [self.create_publisher(Float64, wire.applied_input_topic(u), plot_qos)
                             for u in self.inputs]
        self.layout_pub = self.create_publisher(String, wire.LAYOUT_TOPIC, qos_profile(wire.LAYOUT_QOS))
        self.layout_pub.publish(String(data=wire.dumps(wire.layout_document(prob.hash, prob.system))))

        self.t = 0.0                   # sim time (s)
        self.k: Optional[int] = None   # step whose state was published last (holding there)
        self.x: Optional[np.ndarray] = None
        self.advance: Optional[dict] = None  # {"t0": wall, "x_next": ...} while integrating
        self.done = False

        x0 = param("initial_state")
        if isinstance(x0, str):
            x0 = [float(v) for v in x0.replace("[", " ").replace("]", " ").replace(",", " ").split()]
        if self.resume():
            pass  # a restart: the state of the resumed step is published
        elif x0 is not None and len(x0) > 0:
            if len(x0) != prob.system.n:
                raise ValueError(f"initial_state has {len(x0)} values, the problem has "
                                 f"{prob.system.n} states ({', '.join(self.states)})")
            self.start(np.asarray(x0, dtype=float), "parameter initial_state")
        else:
            self.create_subscription(String, wire.COMPOSED_TOPIC, self.on_composed, qos_profile(wire.COMPOSED_QOS))
            self.log.info(f"waiting for {wire.COMPOSED_TOPIC} to draw the initial state "
                          f"(seed {self.seed}); clock held at t=0")
        # Created after the resumed state is set: a latched input of that step applies.
        self.create_subscription(String, wire.SIGNED_INPUT_TOPIC, self.on_input, qos_profile(wire.INPUT_QOS))
        self.create_timer(0.05, self.tick)
        self.create_timer(1.0, self.publish_diagnostics)
        self.log.info(f"scenario {self.scenario}, seed {self.seed}, rate {self.rate:g}x, "
                      f"{self.pieces} pieces x {self.substeps} RK4 steps per period")

    # ----------------------------------------------------------------------------------
    def resume(self) -> bool:
        """Resume from ``trajectory.csv`` of this run if it holds samples (see module docs)."""
        if not self.trajectory.path.exists():
            return False
        data = wire.read_trajectory(self.trajectory.path, self.problem.system.n)
        if data is None:
            raise ValueError(f"{self.trajectory.path} exists but cannot be read: refusing to "
                             "overwrite it (use a fresh run directory)")
        tau, r = self.problem.tau, self.problem.r
        times, xs = data
        steps = np.rint(times / tau)
        at_step = np.flatnonzero((np.abs(times - steps * tau) <= 1e-6 * tau) & (steps <= r))
        if at_step.size == 0:
            raise ValueError(f"{self.trajectory.path} has no sample at a plan step: cannot resume")
        i = at_step[-1]
        self.x = xs[i].copy()
        if not self.applied.path.exists():
            self.applied.start()
        self.log.warning(f"restarted: resuming from {self.trajectory.path.name} at step "
                         f"{int(steps[i])} (t={times[i]:g} s, {len(times)} samples kept)")
        self.publish_state(int(steps[i]))
        return True

    def refuse(self, what: str, why: str) -> None:
        """Log and count a refused message (reported on /diagnostics)."""
        self.refused += 1
        self.last_refusal = f"{what}: {why}"
        self.log.error(f"{what} refused: {why}")

    def publish_diagnostics(self) -> None:
        values = {"problem_hash": self.problem.hash, "step": "" if self.k is None else self.k,
                  "inputs_refused": self.refused, "last_refusal": self.last_refusal}
        level, message = "OK", "waiting for the initial state" if self.k is None else f"at step {self.k}"
        if self.refused:
            level, message = "WARN", f"{self.refused} message(s) refused; last: {self.last_refusal}"
        level, message = flag_second_publishers(
            self, [wire.STATE_TOPIC, wire.SIGNED_STATE_TOPIC, wire.CLOCK_TOPIC], values, level, message)
        self.diag_pub.publish(diagnostic_array(self, wire.SIMULATOR_STATUS, level, message, values))

    def on_composed(self, msg: String) -> None:
        if self.k is not None:
            return
        try:
            body = self.trust.verify(msg, wire.COMPOSED_TOPIC, COORDINATOR)
            region = wire.decode_composed(body if isinstance(body, dict) else {}, self.states)
        except (wire.WireError, MessageFormatError) as exc:
            return self.refuse("composed message", str(exc))
        if region.problem_hash != self.problem.hash:
            self.log.error(f"composed controller of problem {region.problem_hash[:12]}, "
                           f"not of this problem ({self.problem.hash[:12]}); ignored")
            return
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
        self.k = k
        self.t = k * self.problem.tau
        self.publish_clock()
        packed = messages.pack_state(self.t, k, self.x, self.states)
        self.signed_state_pub.publish(self.trust.sign(wire.SIGNED_STATE_TOPIC,
                                                      wire.state_document(self.t, k, self.x)))
        self.state_pub.publish(messages.to_msg(packed))
        for (pub, kind, name), value in zip(self.typed_pubs, self.x):
            pub.publish(messages.state_msg(kind, self.t, value, name))
        if k >= self.problem.r:
            self.done = True
            self.log.info(f"published state k={k} (last plan step) at t={self.t:g} s; "
                          f"plan finished, /clock held at t={self.t:g} s until shutdown")
        else:
            self.log.info(f"published state k={k} at t={self.t:g} s; waiting for the input of step {k}")

    def on_input(self, msg: String) -> None:
        try:
            body = self.trust.verify(msg, wire.SIGNED_INPUT_TOPIC, COORDINATOR)
            k, u = wire.decode_input(body, len(self.inputs))
        except MessageFormatError as exc:  # AuthenticationError too
            return self.refuse("input", str(exc))
        if self.k is None or self.advance is not None or self.done or k != self.k:
            self.log.warning(f"input for step {k} ignored (current step "
                             f"{self.k if self.k is not None else 'none'}"
                             f"{', integrating' if self.advance is not None else ''})")
            return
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
        self.log.info(f"input of step {k} applied: u={np.round(u, 4).tolist()}")

    def publish_clock(self) -> None:
        msg = Clock()
        sec = int(self.t)
        msg.clock.sec = sec
        msg.clock.nanosec = int(round((self.t - sec) * 1e9)) % 1_000_000_000
        self.clock_pub.publish(msg)

    def tick(self) -> None:
        if self.advance is not None:
            tau = self.problem.tau
            elapsed = (time.monotonic() - self.advance["t0"]) * self.rate
            if elapsed >= tau:
                self.x = self.advance["x_next"]
                self.advance = None
                self.publish_state(self.k + 1)
                return
            self.t = self.k * tau + elapsed
        self.publish_clock()


def main(argv: Optional[List[str]] = None) -> int:
    return run_node(SimulatorNode, argv, "simulator", __doc__, PARAMETERS)

if __name__ == "__main__":
    sys.exit(main())
