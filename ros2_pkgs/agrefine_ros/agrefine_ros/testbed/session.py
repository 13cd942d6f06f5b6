"""One testbed run, inside the sandbox: hosts, nodes, the fault, the report, the teardown.

``python -m agrefine_ros.testbed.session ARGS`` is what ``agrefine testbed`` runs as PID 1 of
fresh PID, network and mount namespaces (:mod:`~agrefine_ros.testbed.cli`); ``ARGS`` are the
already validated options of ``agrefine testbed``. Nothing here works outside that sandbox.

:func:`run_session`:

1. mounts private ``/run`` and ``/dev/shm`` tmpfs and a ``/sys`` of the sandbox's network
   namespace (the real ones are untouched and nothing is left on disk);
2. makes the hosts (:class:`~agrefine_ros.testbed.topology.Topology`) and places the nodes of
   ``building8.launch.yaml`` on them (:func:`~agrefine_ros.testbed.placement.place`);
3. starts the observer (:mod:`~agrefine_ros.testbed.observer`; its events are kept in
   ``log/observer.jsonl``) on the recorder's host, then
   the launch (:class:`~agrefine_ros.launcher.Launcher`, each node wrapped to run on its host),
   with discovery for the private network only: ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
   (multicast on the bridge) or ``LOCALHOST`` + ``ROS_STATIC_PEERS`` = every host's address;
4. when every node is in the observer's graph: the discovery time and the isolation check
   (every process of the sandbox is in one of its namespaces, which have no other
   interfaces than ``lo``, the bridge and the veths);
5. the ``--cut``: when the state of its step is observed the host's bridge port is disabled
   for its seconds, then re-enabled (both verified);
6. when the coordinator exits (or on SIGINT/SIGTERM or ``--timeout``): stops every process,
   deletes the namespaces, and prints the verdict, what was lost (bag and observer vs the
   plan) and the recovery time (link up → first message across it; → next loop step).

Exit status: the launch's (the coordinator's, see ``agrefine launch``); 128 + N on signal N;
:data:`EXIT_TESTBED` if the testbed itself failed (set-up, discovery, the fault not applied,
Fast DDS ``Error]`` lines).
"""

from __future__ import annotations

import json
import os
import queue
import random
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from agrefine import exit_status, wire
from agrefine.problem import load_problem

from ..demo import find_launch_file
from ..launcher import Launcher, plan_for_run
from ..rosenv import ros_environment
from ..run_dir import RUN_DIR_ENV
from .placement import Cut, parse_cut, place
from .topology import BRIDGE, Topology, TopologyError

__all__ = ["EXIT_TESTBED", "build_parser", "run_session", "main"]

#: Exit status when the testbed itself failed (not the loop).
EXIT_TESTBED = exit_status.TESTBED_FAILED  # 6
SHM_ROOT = Path("/dev/shm/agrefine-testbed")


def build_parser():
    """The options of ``agrefine testbed`` (shared with :mod:`~agrefine_ros.testbed.cli`)."""
    import argparse

    p = argparse.ArgumentParser(
        prog="agrefine testbed",
        description="Run the closed loop on N network-namespace hosts on a private bridge.")
    p.add_argument("--hosts", type=int, default=3, help="number of hosts, >= 3 (default 3)")
    p.add_argument("--problem", default=None, help="problem file (default config/building8.yaml)")
    p.add_argument("--cut", type=parse_cut, action="append", default=[], metavar="HOST:SECONDS@STEP",
                   help="cut HOST's link (hN or a node name) for SECONDS when step STEP's state "
                        "is observed; repeatable")
    p.add_argument("--discovery", choices=("subnet", "static"), default="subnet",
                   help="subnet: multicast on the private bridge; static: unicast to every host "
                        "(LOCALHOST + ROS_STATIC_PEERS)")
    p.add_argument("--scenario", default="random", help="disturbance scenario (default random)")
    p.add_argument("--seed", type=int, default=0, help="seed of the disturbance (default 0)")
    p.add_argument("--steps", type=int, default=None,
                   help="the run's last plan step (default: r of a finite plan; a lasso plan runs until "
                        "--timeout or a signal)")
    p.add_argument("--rate", type=float, default=None,
                   help="sim seconds per wall second (default: the launch file's, 7200: 0.25 s per step)")
    p.add_argument("--run-dir", default=None, help="run directory (default: the launcher's, a new "
                   "$ROS_HOME/agrefine/<start>-<pgid>)")
    p.add_argument("--timeout", type=float, default=180.0,
                   help="wall seconds before the run is stopped (default 180)")
    p.add_argument("--verbose", action="store_true", help="stream the nodes' logs")
    return p


def say(text: str) -> None:
    """Print a testbed line ``[testbed] text``."""
    print(f"[testbed] {text}", flush=True)


def _mount_private() -> None:
    for argv in (["mount", "-t", "tmpfs", "-o", "mode=755", "agrefine-testbed-run", "/run"],
                 ["mount", "-t", "tmpfs", "-o", "mode=1777", "agrefine-testbed-shm", "/dev/shm"],
                 ["mount", "-t", "sysfs", "agrefine-testbed-sys", "/sys"]):
        subprocess.run(argv, check=True, stdin=subprocess.DEVNULL)


def host_environment(topo: Topology, discovery: str, domain_id: int) -> dict:
    """The environment of every ROS process of the testbed (see the module docstring)."""
    env = ros_environment()
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.pop("ROS_STATIC_PEERS", None)
    if discovery == "subnet":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    else:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["ROS_STATIC_PEERS"] = ";".join(h.address for h in topo.hosts)
    return env


def process_namespaces(ids: Dict[str, str]) -> Counter:
    """``{namespace name: processes}`` over every process visible in ``/proc``
    (the sandbox's PID namespace); a process elsewhere counts under ``"OTHER <id>"``."""
    names = {v: k for k, v in ids.items()}
    count: Counter = Counter()
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                ns = os.readlink(f"/proc/{pid}/ns/net")
            except OSError:
                continue  # exited meanwhile
            count[names.get(ns, f"OTHER {ns}")] += 1
    return count


def _check_interfaces(topo: Topology) -> List[str]:
    allowed_sandbox = {"lo", BRIDGE} | {h.port for h in topo.hosts}
    problems = []
    for ns, names in topo.interfaces().items():
        allowed = allowed_sandbox if ns == "sandbox" else {"lo", "eth0"}
        extra = sorted(set(names) - allowed)
        if extra:
            problems.append(f"{ns} has {', '.join(extra)}")
    return problems


class _Observer:
    """The observer process and a thread queueing its JSON events."""

    def __init__(self, argv: List[str], env: dict, log: Path) -> None:
        self.events: "queue.Queue[dict]" = queue.Queue()
        self._log = open(log, "w", encoding="utf-8")
        self._events_log = open(log.with_suffix(".jsonl"), "w", encoding="utf-8")
        self.proc = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=self._log, start_new_session=True)
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for raw in iter(self.proc.stdout.readline, b""):
            try:
                self.events.put(json.loads(raw))
                self._events_log.write(raw.decode())
            except ValueError:
                self._log.write(raw.decode("utf-8", "replace"))

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._thread.join(2.0)
        self._log.close()
        self._events_log.close()


@dataclass
class _CutState:
    cut: Cut
    host: str
    down: Optional[float] = None
    up: Optional[float] = None


@dataclass
class _Record:
    t0: float = 0.0
    seen: Dict[str, float] = field(default_factory=dict)
    graph: Optional[float] = None
    states: Dict[int, float] = field(default_factory=dict)
    heard: List[tuple] = field(default_factory=list)


def _lost(run_dir: Path, problem, observed_states: Dict[int, float], complete: bool, r: int) -> List[str]:
    """What the recorder's bag and the observer miss compared with a complete run to step ``r``.

    Only a run that ended ``satisfied`` at its last step (``complete``) sent everything of the run
    (r + 1 states, r inputs, r + 2 verdicts, a controller per subsystem), so only then is a
    missing message a lost one; otherwise (also a lasso run stopped at step ``r``) the counts are
    printed, not judged.
    """
    from ..recorder_node import read_bag

    names = [s.name for s in problem.subsystems]
    lines, missing = [], []
    bag_dir = run_dir / "bag"
    try:
        bag = read_bag(bag_dir)
    except Exception as exc:  # a missing or unreadable bag is itself what was lost
        lines.append(f"bag unreadable ({type(exc).__name__}: {exc})")
        bag = None
    if bag is not None:
        def messages(topic: str) -> list:  # the bag names topics fully qualified; the graph is in /
            return bag.get(wire.resolve(topic), [])

        def steps(topic: str, index: int) -> set:
            return {int(m.data[index]) for _, m in messages(topic) if len(m.data) > index}

        got = {"states": (steps(wire.STATE_TOPIC, 1), set(range(r + 1))),
               "inputs": (steps(wire.INPUT_TOPIC, 0), set(range(r)))}
        verdicts = len(messages(wire.VERDICT_TOPIC))
        controllers = [n for n in names if messages(wire.controller_topic(n))]
        parts = [f"{k} {len(have & want)}/{len(want)}" for k, (have, want) in got.items()]
        parts += [f"verdicts {verdicts}/{r + 2}", f"controllers {len(controllers)}/{len(names)}"]
        lines.append("bag: " + ", ".join(parts))
        for k, (have, want) in got.items():
            if want - have:
                missing.append(f"{k} of steps {sorted(want - have)}")
        if verdicts < r + 2:
            missing.append(f"{r + 2 - verdicts} verdicts")
        missing += [f"controller {n}" for n in names if n not in controllers]
    obs = set(observed_states)
    lines.append(f"observer: states {len(obs & set(range(r + 1)))}/{r + 1}")
    if set(range(r + 1)) - obs:
        missing.append(f"observer missed states {sorted(set(range(r + 1)) - obs)}")
    if not complete:
        head = "not judged (the run did not end satisfied, so not everything was sent)"
    else:
        head = "nothing" if not missing and bag is not None else "; ".join(missing) or "the bag"
    return [f"lost: {head}"] + [f"  {line}" for line in lines]


def _fastdds_errors(run_dir: Path) -> List[str]:
    errors = []
    for log in sorted((run_dir / "log").glob("*.log")):
        for line in log.read_text(errors="replace").splitlines():
            if "Error]" in line:
                errors.append(f"{log.stem}: {line.strip()[:200]}")
    return errors


def run_session(opts) -> int:
    """Run the testbed described by ``opts`` (see :func:`build_parser`); the exit status."""
    stop = threading.Event()
    signum: List[int] = []

    def handler(sig, _frame):
        signum.append(sig)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, handler)

    problem_path = Path(opts.problem)
    problem = load_problem(problem_path)
    run_dir = Path(opts.run_dir)
    launch_args = [f"problem:={problem_path}", f"scenario:={opts.scenario}", f"seed:={opts.seed}"]
    launch_args += [] if opts.rate is None else [f"rate:={opts.rate!r}"]
    launch_args += [] if opts.steps is None else [f"steps:={opts.steps}"]
    plan = plan_for_run(str(find_launch_file()), launch_args, run_dir)  # its keystore too
    where = place([(s.name, s.exec) for s in plan.nodes], opts.hosts)
    _mount_private()
    topo = Topology(opts.hosts, SHM_ROOT)
    obs_host = where[next(s.name for s in plan.nodes if s.exec == "recorder_node")]
    clock_host = where[next(s.name for s in plan.nodes if s.exec == "simulator_node")]
    cuts = [_CutState(c, where.get(c.host, c.host)) for c in opts.cut]

    t_setup = time.monotonic()
    topo.create()
    say(f"{opts.hosts} hosts on bridge {BRIDGE} ({time.monotonic() - t_setup:.2f} s), "
        f"discovery {opts.discovery}:")
    for h in topo.hosts:
        on = [n for n, hn in where.items() if hn == h.name]
        if h.name == obs_host:
            on.append("observer")
        say(f"  {h.name} {h.address}: {', '.join(on) or '-'}")

    env = host_environment(topo, opts.discovery, random.SystemRandom().randint(0, 101))
    env[RUN_DIR_ENV] = str(run_dir.resolve())  # the observer's too (the launcher sets it)
    (run_dir / "log").mkdir(parents=True, exist_ok=True)
    launch_log = open(run_dir / "log" / "launch.log", "w", encoding="utf-8")
    out = None if opts.verbose else launch_log
    launcher = Launcher(plan, run_dir, env=env, stdout=out, stderr=out,
                        wrap=lambda spec, cmd: topo.host_command(topo.host(where[spec.name]), cmd))
    observer: Optional[_Observer] = None
    status: List[int] = []
    thread = threading.Thread(target=lambda: status.append(launcher.run()), daemon=True)
    rec = _Record()
    failures: List[str] = []
    try:
        observer = _Observer(topo.host_command(topo.host(obs_host), [
            sys.executable, "-m", "agrefine_ros.testbed.observer",
            "--expect", ",".join(s.name for s in plan.nodes), "--clock-host", clock_host]),
            env, run_dir / "log" / "observer.log")
        deadline = time.monotonic() + 60.0
        while not stop.is_set():
            try:
                if observer.events.get(timeout=0.1)["event"] == "up":
                    break
            except queue.Empty:
                if observer.proc.poll() is not None or time.monotonic() > deadline:
                    raise TopologyError("the observer did not start (see log/observer.log)")
        rec.t0 = time.time()
        if not stop.is_set():  # a signal before the observer was up: start no node
            thread.start()
        end, stopping = time.monotonic() + opts.timeout, False
        while thread.is_alive():
            if not stopping and (stop.is_set() or time.monotonic() > end):
                if not stop.is_set():
                    failures.append(f"timeout: stopped after {opts.timeout:g} s")
                launcher.request_stop(signum[0] if signum else signal.SIGTERM)
                stopping = True
            try:
                ev = observer.events.get(timeout=0.05)
            except queue.Empty:
                ev = None
            if ev is not None:
                _handle(ev, rec, topo, where, cuts)
            _advance_cuts(cuts, topo, rec)
        if thread.ident is not None:
            thread.join()
    except (TopologyError, OSError) as exc:
        failures.append(str(exc))
        launcher.request_stop(signal.SIGTERM)
        if thread.is_alive():
            thread.join()
    finally:
        for c in cuts:
            if c.down is not None and c.up is None:
                try:
                    topo.set_link(topo.host(c.host), True)
                except TopologyError:
                    pass
        if observer is not None:
            observer.stop()
        launch_log.close()
        t_down = time.monotonic()
        errors = topo.destroy()
        say(f"removed {opts.hosts} hosts and the bridge ({time.monotonic() - t_down:.2f} s)"
            + (f"; errors: {errors}" if errors else ""))
    return _report(opts, problem, run_dir, rec, cuts, where, obs_host, status, signum, failures)


def _handle(ev: dict, rec: _Record, topo: Topology, where: Dict[str, str],
            cuts: List[_CutState]) -> None:
    kind, t = ev.get("event"), float(ev.get("t", time.time()))
    if kind == "seen":
        rec.seen[ev["node"]] = t
    elif kind == "graph" and rec.graph is None:
        rec.graph = t
        hosts = sorted(set(where.values()))
        say(f"discovery: all {len(where)} nodes on {len(hosts)} hosts in the observer's graph "
            f"{t - rec.t0:.2f} s after the launch started")
        ids = topo.namespace_ids()
        procs = process_namespaces(ids)
        strays = [k for k in procs if k.startswith("OTHER")]
        bad = _check_interfaces(topo)
        say(f"isolation: {sum(procs.values())} processes, all in the testbed's namespaces "
            f"({', '.join(f'{k} {v}' for k, v in sorted(procs.items()))})" if not strays and not bad
            else f"isolation: FAILED: processes in {strays}, interfaces {bad}")
        if strays or bad:
            raise TopologyError(f"isolation check failed: {strays} {bad}")
    elif kind == "state":
        rec.states.setdefault(int(ev["k"]), t)
        for c in cuts:
            if c.down is None and int(ev["k"]) == c.cut.step:
                topo.set_link(topo.host(c.host), False)
                c.down = time.time()
                say(f"cut: {c.host} link down at step {c.cut.step} (+{c.down - rec.t0:.2f} s, "
                    f"{c.down - t:.2f} s after its state was observed), for {c.cut.seconds:g} s")
    elif kind == "heard":
        rec.heard.append((ev["host"], t))


def _advance_cuts(cuts: List[_CutState], topo: Topology, rec: _Record) -> None:
    now = time.time()
    for c in cuts:
        if c.down is not None and c.up is None and now >= c.down + c.cut.seconds:
            # [down, up] is when the link was surely down: down once the cut was verified,
            # up when the restore is issued (a message may cross before it is verified).
            topo.set_link(topo.host(c.host), True)
            c.up = now
            say(f"cut: {c.host} link up again (+{c.up - rec.t0:.2f} s)")


def _report(opts, problem, run_dir: Path, rec: _Record, cuts: List[_CutState],
            where: Dict[str, str], obs_host: str, status: List[int], signum: List[int],
            failures: List[str]) -> int:
    if rec.graph is None and not signum:
        missing = sorted(set(where) - set(rec.seen))
        failures.append(f"discovery incomplete: the observer never saw {', '.join(missing)}")
    summary_file = run_dir / wire.SUMMARY_FILE
    final, progress = None, {}
    if summary_file.is_file():
        try:
            summary = wire.decode_run_summary(json.loads(summary_file.read_text()))
            final, progress = summary.final, summary.progress or {}
        except (ValueError, KeyError, TypeError):
            final = None
    say(f"verdict: {final.final} — {final.reason}" if final is not None
        else "verdict: none (no summary.json)")
    bound = progress.get("last_run_step", problem.plan.horizon)  # None: a lasso run until stopped
    reached = bound if bound is not None else (progress.get("last_step") or 0)
    complete = final is not None and final.final == "satisfied" and bound is not None
    for line in _lost(run_dir, problem, rec.states, complete, reached):
        say(line)
    for c in cuts:
        if c.down is None:
            failures.append(f"cut {c.cut} not applied: the state of step {c.cut.step} was never observed")
            continue
        if c.up is None:
            say(f"recovery {c.cut}: the run ended during the cut")
            continue
        across = [t for h, t in rec.heard if t >= c.up and (h == c.host if c.host != obs_host
                                                            else h != obs_host)]
        during = sorted(k for k, t in rec.states.items() if c.down <= t < c.up)
        after = [(k, t) for k, t in sorted(rec.states.items()) if t >= c.up]
        link = (f"first message across the link {min(across) - c.up:.2f} s after it came back"
                if across else "no message across the link after it came back")
        if c.host == obs_host:
            loop = "loop progress during the cut is not observable (the observer is on the cut host)"
        else:
            loop = f"steps {during} went on during the cut" if during else "the loop waited during the cut"
        if after:
            loop += f"; step {after[0][0]} {after[0][1] - c.up:.2f} s after the link came back"
        say(f"recovery {c.cut} ({c.host}): {link}; {loop}")
    errors = _fastdds_errors(run_dir)
    if errors:
        failures.append(f"{len(errors)} Fast DDS error lines, first: {errors[0]}")
    for f in failures:
        say(f"FAILED: {f}")
    code = status[0] if status else (128 + signum[0] if signum else EXIT_TESTBED)
    if failures and code == 0:
        code = EXIT_TESTBED
    say(f"run directory {run_dir}")
    say(f"exit status {code}")
    return code


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry of ``python -m agrefine_ros.testbed.session`` (inside the sandbox only)."""
    opts = build_parser().parse_args(argv)
    return run_session(opts)


if __name__ == "__main__":
    sys.exit(main())
