"""Coordinator node: composes the local controllers and closes the loop at τ.

Console script ``coordinator_node`` (``agrefine node coordinator --ros-args -p
problem:=config/building8.yaml``). Composition, inputs and checks are the core library's:
:class:`agrefine.composition.ComposedController`, :func:`agrefine.solve.region_summary`,
:func:`agrefine.closed_loop.cell_margin`, :func:`agrefine.plots.plot_trajectories`.

Parameters
  ``problem`` (str), ``timeout`` (float, wall seconds to wait for every subsystem's
  controller, 300), ``run_dir`` (str, default ``$AGREFINE_RUN_DIR``; where summary.json and
  trajectory.png go), ``use_sim_time`` (default **true** here, overridable with ``-p
  use_sim_time:=false``; message stamps then follow the simulator's /clock). Timers
  (diagnostics, the controller timeout) run on the steady wall clock, because the
  simulator holds /clock while it waits for an input.

Topics
  in ``/agrefine/<S>/controller`` std_msgs/String for every subsystem S of the problem —
      RELIABLE + TRANSIENT_LOCAL, KEEP_LAST 1 (matches the latched publishers; a coordinator
      started or restarted later still gets them).
  in ``/building/state`` Float64MultiArray (label ``t,k,T1,…``, data ``[t, k, x…]``) —
      RELIABLE + TRANSIENT_LOCAL, KEEP_LAST 1: a restarted coordinator gets the last state.
  out ``/building/input`` Float64MultiArray (label ``k,u1,…``, data ``[k, u…]``) — RELIABLE
      + TRANSIENT_LOCAL, KEEP_LAST 1 (lock-step, newest only; see agrefine_ros.messages).
  out ``/agrefine/coordinator/composed`` std_msgs/String JSON ``{"schema":
      "agrefine.composed/1", "problem_hash", "subsystems", "guaranteed_region":
      region_summary(...)}`` — RELIABLE + TRANSIENT_LOCAL, KEEP_LAST 1 (latched snapshot;
      the simulator draws its initial state from it).
  out ``/agrefine/coordinator/verdict`` std_msgs/String JSON ``{"schema":
      "agrefine.verdict/1", "step", "in_cell", "margin", "final": null}`` per step, then one
      final verdict (``final``: satisfied | violated | refused, with ``reason``) — RELIABLE +
      TRANSIENT_LOCAL, KEEP_LAST 20: late joiners see the history of the run.
  out ``/diagnostics`` DiagnosticArray, status ``agrefine/coordinator`` (OK while waiting
      or running, ERROR for a controller of another problem, a refusal or a violation),
      every second and on change — RELIABLE, VOLATILE, KEEP_LAST 10 (ROS convention).

Behaviour: a controller document of another problem hash is reported (ERROR diagnostic
naming the subsystem and both hashes) and ignored. A failed subsystem makes the
coordinator refuse: final verdict ``refused`` naming it, ERROR diagnostic, exit 1 — it
never actuates without a complete composed controller (same for the timeout). When all are
solved it composes, publishes the composed message and, for each state of step k, publishes
the step verdict (``x ∈ σ^k`` and the margin) and, for k < r, the input
``composed.input(x, k)`` (OutsideGuarantee → final ``violated``, exit 1). At k = r it
publishes the final verdict (``satisfied`` iff every step was in its cell), writes
``<run_dir>/summary.json`` and ``<run_dir>/trajectory.png`` (from the simulator's
``trajectory.csv`` if present, else from the sampled states) and exits 0 if satisfied, else 1.
Before exiting it waits (≤ 2 s) for a verdict subscriber such as the recorder to match and
acknowledge. SIGINT/SIGTERM before that: exit ``128 + signal``.

Restart: a coordinator started mid-run gets the latched controllers and the latched last
state and continues from that state's step. Steps before it are checked from the
simulator's ``trajectory.csv`` when available (``"source": "trajectory.csv"`` in the
summary); otherwise they are listed as ``unverified_steps`` in the final verdict.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from .rosenv import init_node_process, spin_until
from .subsystem_node import diagnostic_array

__all__ = ["CoordinatorNode", "main", "read_trajectory_csv"]

VERDICT_SCHEMA = "agrefine.verdict/1"
COMPOSED_SCHEMA = "agrefine.composed/1"


def read_trajectory_csv(path: Path, n: int):
    """``(times (T,), states (T, n))`` of a simulator ``trajectory.csv``, or ``None``."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = [r for r in csv.reader(f) if r]
    except OSError:
        return None
    try:
        data = np.array([[float(v) for v in r] for r in rows[1:]], dtype=float)
    except ValueError:
        return None
    if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] != n + 1:
        return None
    return data[:, 0], data[:, 1:]


class CoordinatorNode:
    """The rclpy node of the coordinator (see the module docstring)."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.clock import Clock, ClockType
        from rclpy.parameter import Parameter
        from std_msgs.msg import Float64MultiArray, String
        from diagnostic_msgs.msg import DiagnosticArray

        from agrefine.problem import load_problem
        from agrefine_ros import messages

        self.messages = messages
        self.node = rclpy.create_node("coordinator")
        node = self.node
        # use_sim_time defaults to true here, unless the command line / a params file set it
        # (constructor parameter_overrides would beat the command line, so set it after).
        if "use_sim_time" not in getattr(node, "_parameter_overrides", {}):
            node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        node.declare_parameter("problem", "")
        node.declare_parameter("timeout", 300.0)
        node.declare_parameter("run_dir", "")
        node.declare_parameter("wait_for_node", "")
        node.declare_parameter("wait_for_node_timeout", 10.0)
        self.log = node.get_logger()
        self.problem = load_problem(node.get_parameter("problem").value)  # ProblemError -> main
        self.timeout = float(node.get_parameter("timeout").value)
        self.wait_for_node = str(node.get_parameter("wait_for_node").value or "")
        self.wait_for_node_timeout = float(node.get_parameter("wait_for_node_timeout").value)
        self.gate_since: Optional[float] = None
        run_dir = node.get_parameter("run_dir").value or os.environ.get("AGREFINE_RUN_DIR", "")
        self.run_dir = Path(run_dir) if run_dir else None
        prob = self.problem
        self.names = [s.name for s in prob.subsystems]
        self.docs: Dict[str, dict] = {}
        self.composed = None      # set when the loop starts
        self.composed_obj = None  # set when composed
        self.region = None
        self.pending_state = None
        self.verdicts: Dict[int, dict] = {}
        self.states_seen: Dict[int, List[float]] = {}
        self.first_step: Optional[int] = None
        self.last_k: Optional[int] = None
        self.exit_code: Optional[int] = None
        self.final: Optional[dict] = None
        self.level, self.message = "OK", "waiting for controllers"
        self.errors: List[str] = []
        self.started = time.monotonic()

        latched = messages.latched_qos
        self.diag_pub = node.create_publisher(DiagnosticArray, "/diagnostics", messages.reliable_qos(10))
        self.verdict_pub = node.create_publisher(String, "/agrefine/coordinator/verdict", latched(20))
        self.composed_pub = node.create_publisher(String, "/agrefine/coordinator/composed", latched())
        self.input_pub = node.create_publisher(Float64MultiArray, messages.INPUT_TOPIC, latched())
        for name in self.names:
            node.create_subscription(String, f"/agrefine/{name}/controller",
                                     lambda msg, name=name: self.on_controller(name, msg), latched())
        node.create_subscription(Float64MultiArray, messages.STATE_TOPIC, self.on_state, latched())
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        node.create_timer(1.0, self.publish_diagnostics, clock=wall)
        node.create_timer(0.5, self.check_timeout, clock=wall)
        node.create_timer(0.05, self.check_gate, clock=wall)
        self.log.info(f"problem {prob.name} ({prob.hash[:12]}): waiting for the controllers of "
                      f"{', '.join(self.names)} (timeout {self.timeout:g} s)")
        self.publish_diagnostics()

    # --- helpers ------------------------------------------------------------------------
    def publish_diagnostics(self) -> None:
        values = {"problem_hash": self.problem.hash,
                  "controllers": ",".join(n for n in self.names if n in self.docs),
                  "step": "" if self.last_k is None else self.last_k,
                  "final": (self.final or {}).get("final") or ""}
        if self.errors:
            values["errors"] = " | ".join(self.errors[-3:])
        self.diag_pub.publish(diagnostic_array(self.node, "agrefine/coordinator", self.level,
                                               self.message, values))

    def set_status(self, level: str, message: str) -> None:
        self.level, self.message = level, message
        self.publish_diagnostics()

    def publish_verdict(self, verdict: dict) -> None:
        from std_msgs.msg import String

        self.verdict_pub.publish(String(data=json.dumps(verdict)))

    def finish(self, final: str, reason: Optional[str], code: int, **extra: Any) -> None:
        verdict = {"schema": VERDICT_SCHEMA, "problem_hash": self.problem.hash, "final": final,
                   "reason": reason, **extra}
        self.final = verdict
        self.publish_verdict(verdict)
        if final == "satisfied":
            self.set_status("OK", "satisfied: every plan step in its cell")
            self.log.info(f"final verdict: satisfied ({reason})")
        else:
            self.set_status("ERROR", f"{final}: {reason}")
            self.log.error(f"final verdict: {final}: {reason}")
        self.write_artifacts()
        self.exit_code = code

    def drain(self, stop: Any) -> None:
        """Before exiting: let a listener (the recorder) match and acknowledge the verdicts.

        Waits up to 2 s (wall) for a subscription on the verdict topic, then up to 2 s for
        every matched subscription to acknowledge, then spins 0.3 s more so they can take
        the samples before the launcher stops them.
        """
        from rclpy.duration import Duration

        spin_until(self.node, lambda: self.verdict_pub.get_subscription_count() > 0, 2.0, stop)
        for pub in (self.verdict_pub, self.input_pub, self.composed_pub):
            try:
                pub.wait_for_all_acked(Duration(seconds=2.0))
            except (AttributeError, TypeError):  # pragma: no cover - older rclpy
                pass
        end = time.monotonic() + 0.3
        spin_until(self.node, lambda: time.monotonic() >= end, 0.5, stop)

    def check_timeout(self) -> None:
        if self.composed_obj is None and self.exit_code is None and \
                time.monotonic() - self.started > self.timeout:
            missing = [n for n in self.names if n not in self.docs]
            self.finish("refused", f"no controller from {', '.join(missing)} within "
                        f"{self.timeout:g} s; no guaranteed composed controller", 1)

    # --- controllers --------------------------------------------------------------------
    def on_controller(self, name: str, msg: Any) -> None:
        if self.exit_code is not None or self.composed_obj is not None:
            return
        try:
            doc = json.loads(msg.data)
            theirs = str(doc["problem"]["hash"])
        except (ValueError, KeyError, TypeError) as exc:
            self.errors.append(f"{name}: malformed controller document ({exc})")
            self.set_status("ERROR", self.errors[-1])
            self.log.error(self.errors[-1])
            return
        if theirs != self.problem.hash:
            text = (f"controller of subsystem {name} is for problem {theirs}, this coordinator "
                    f"runs problem {self.problem.hash}; ignored")
            self.errors.append(text)
            self.set_status("ERROR", text)
            self.log.error(text)
            return
        self.docs[name] = doc
        self.log.info(f"controller of {name}: {doc.get('status')} "
                      f"({len(self.docs)}/{len(self.names)})")
        if doc.get("status") != "solved":
            self.finish("refused", f"subsystem {name} failed: {doc.get('reason')}; "
                        "no guaranteed composed controller", 1)
            return
        if len(self.docs) == len(self.names):
            self.compose()

    def compose(self) -> None:

        from agrefine.composition import ComposedController
        from agrefine.controller_file import LocalController
        from agrefine.errors import ProblemError
        from agrefine.solve import region_summary

        try:
            composed = ComposedController([LocalController(self.docs[n]) for n in self.names])
            region = region_summary(composed)
        except ProblemError as exc:  # CompositionError, ControllerFileError
            self.finish("refused", f"cannot compose: {exc}", 1)
            return
        self.composed_obj, self.region = composed, region
        self.gate_since = time.monotonic()
        self.check_gate()

    GATED_TOPICS = ("/building/state", "/building/input", "/agrefine/coordinator/verdict",
                    "/agrefine/coordinator/composed")

    def check_gate(self) -> None:
        """Start the loop once ``wait_for_node`` subscribes to the loop's topics (or times out)."""
        if self.gate_since is None or self.composed is not None or self.exit_code is not None:
            return
        if self.wait_for_node:
            missing = [t for t in self.GATED_TOPICS
                       if not any(i.node_name == self.wait_for_node
                                  for i in self.node.get_subscriptions_info_by_topic(t))]
            if missing:
                if time.monotonic() - self.gate_since < self.wait_for_node_timeout:
                    return
                self.log.warning(f"node {self.wait_for_node} has not subscribed to "
                                 f"{', '.join(missing)} within {self.wait_for_node_timeout:g} s; "
                                 "starting anyway")
            else:
                self.log.info(f"{self.wait_for_node} subscribed to the loop topics")
        self.gate_since = None
        self.start_loop()

    def start_loop(self) -> None:
        from std_msgs.msg import String

        composed, region = self.composed_obj, self.region
        self.composed = composed
        self.composed_pub.publish(String(data=json.dumps({
            "schema": COMPOSED_SCHEMA, "problem_hash": self.problem.hash,
            "subsystems": self.names, "guaranteed_region": region})))
        self.log.info(f"composed {', '.join(self.names)}: guaranteed region "
                      f"{region['count']} boxes, {100 * region['volume_fraction']:.5f}% of σ^0")
        if region["count"] == 0:
            self.finish("refused", "the guaranteed region V_1^0 ⋒ … ⋒ V_m^0 is empty", 1)
            return
        self.set_status("OK", "running the closed loop")
        if self.pending_state is not None:
            state, self.pending_state = self.pending_state, None
            self.handle_state(*state)

    # --- loop ---------------------------------------------------------------------------
    def on_state(self, msg: Any) -> None:
        if self.exit_code is not None:
            return
        m = self.messages
        try:
            t, k, x = m.unpack_state(m.from_msg(msg), self.problem.system.states)
        except m.MessageFormatError as exc:
            self.log.error(f"malformed state ignored: {exc}")
            return
        if k > self.problem.r:
            self.log.error(f"state of step {k} ignored: the plan has steps 0..{self.problem.r}")
            return
        if self.composed is None:
            self.pending_state = (t, k, x)  # only the newest matters
            return
        self.handle_state(t, k, x)

    def handle_state(self, t: float, k: int, x: List[float]) -> None:
        from agrefine.closed_loop import cell_margin
        from agrefine.errors import OutsideGuarantee

        if k in self.verdicts or (self.last_k is not None and k < self.last_k):
            return  # already handled (duplicate delivery)
        if self.first_step is None:
            self.first_step = k
            if k > 0:
                self.log.info(f"resuming at step {k} (t={t:g} s) from the latched state")
        self.last_k = k
        xa = np.asarray(x, dtype=float)
        margin = float(cell_margin(xa, self.problem.plan[k])[0])
        verdict = {"schema": VERDICT_SCHEMA, "step": k, "t": t, "in_cell": margin >= 0,
                   "margin": margin, "final": None}
        self.verdicts[k] = verdict
        self.states_seen[k] = [float(v) for v in xa]
        self.publish_verdict(verdict)
        self.log.info(f"step {k}: x {'in' if margin >= 0 else 'NOT in'} σ^{k} (margin {margin:.4f})")
        if k < self.problem.r:
            try:
                u = self.composed.input(xa, k)
            except OutsideGuarantee as exc:
                self.finish("violated", f"step {k}: {exc}", 1)
                return
            m = self.messages
            self.input_pub.publish(m.to_msg(m.pack_input(k, u, self.problem.system.inputs)))
            self.log.info(f"step {k}: input u={np.round(u, 4).tolist()}")
            return
        self.final_verdict()

    def earlier_steps(self) -> Dict[int, dict]:
        """Step checks for steps before this coordinator's first state (restart)."""
        from agrefine.closed_loop import cell_margin

        out: Dict[int, dict] = {}
        if not self.first_step or self.run_dir is None:
            return out
        data = read_trajectory_csv(self.run_dir / "trajectory.csv", self.problem.system.n)
        if data is None:
            return out
        times, xs = data
        tau = self.problem.tau
        for k in range(self.first_step):
            hit = np.flatnonzero(np.abs(times - k * tau) <= 1e-6 * tau)
            if hit.size:
                margin = float(cell_margin(xs[hit[0]], self.problem.plan[k])[0])
                out[k] = {"schema": VERDICT_SCHEMA, "step": k, "t": float(times[hit[0]]),
                          "in_cell": margin >= 0, "margin": margin, "final": None,
                          "source": "trajectory.csv"}
        return out

    def final_verdict(self) -> None:
        r = self.problem.r
        steps = {**self.earlier_steps(), **self.verdicts}
        unverified = [k for k in range(r + 1) if k not in steps]
        bad = [k for k in sorted(steps) if not steps[k]["in_cell"]]
        worst = min(v["margin"] for v in steps.values())
        extra = {"steps_checked": sorted(steps), "unverified_steps": unverified,
                 "worst_margin": worst}
        if self.first_step:
            extra["resumed_from_step"] = self.first_step
        self.all_steps = steps
        if bad:
            self.finish("violated", f"x^k outside σ^k at step(s) {bad}", 1, **extra)
        else:
            note = f"; steps {unverified} not observed" if unverified else ""
            self.finish("satisfied", f"x^k in σ^k for every checked step k=0..{r} "
                        f"(worst margin {worst:.4f}){note}", 0, **extra)

    # --- artifacts ----------------------------------------------------------------------
    def write_artifacts(self) -> None:
        if self.run_dir is None:
            return
        prob = self.problem
        steps = getattr(self, "all_steps", None) or dict(self.verdicts)
        summary = {
            "schema": "agrefine.run_summary/1",
            "problem": {"name": prob.name, "hash": prob.hash, "r": prob.r, "tau": prob.tau},
            "final": self.final,
            "steps": [steps[k] for k in sorted(steps)],
            "states": {str(k): v for k, v in sorted(self.states_seen.items())},
            "subsystems": {n: {key: d.get(key) for key in
                               ("status", "reason", "evaluations", "refinement_sequence", "seconds")}
                           for n, d in self.docs.items()},
            "guaranteed_region": None if self.region is None else {
                "count": self.region["count"], "volume_fraction": self.region["volume_fraction"]},
        }
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            tmp = self.run_dir / "summary.json.tmp"
            tmp.write_text(json.dumps(summary, indent=1))
            tmp.replace(self.run_dir / "summary.json")
            self.log.info(f"wrote {self.run_dir / 'summary.json'}")
        except OSError as exc:
            self.log.error(f"cannot write summary.json: {exc}")
        if not self.states_seen:
            return
        from agrefine.plots import plot_trajectories

        data = read_trajectory_csv(self.run_dir / "trajectory.csv", prob.system.n)
        if data is not None:
            times, xs = data
        else:
            ks = sorted(self.states_seen)
            times = np.array([k * prob.tau for k in ks])
            xs = np.array([self.states_seen[k] for k in ks])
        try:
            final = (self.final or {}).get("final")
            path = plot_trajectories(prob, times, xs[None], self.run_dir / "trajectory.png",
                                     title=f"{prob.name}: {final}")
            self.log.info(f"wrote {path}")
        except Exception as exc:  # a plot must never hide the verdict
            self.log.error(f"cannot plot the trajectory: {type(exc).__name__}: {exc}")


def main(argv: Optional[list] = None) -> int:
    import rclpy

    from agrefine.errors import ProblemError

    stop = init_node_process(argv)
    try:
        coord = CoordinatorNode()
    except ProblemError as exc:
        print(f"coordinator: error: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    try:
        spin_until(coord.node, lambda: coord.exit_code is not None, None, stop)
        if coord.exit_code is not None:
            coord.drain(stop)
            return coord.exit_code
        return stop.exit_code(0)
    finally:
        coord.node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
