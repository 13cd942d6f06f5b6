"""``agrefine testbed --hosts N [--cut HOST:SECONDS@STEP] ...``: the closed loop on N hosts.

Validates the options (exit 2 with ``agrefine: error: ...``), then runs
:mod:`~agrefine_ros.testbed.session` as PID 1 of new PID, network and mount namespaces::

    unshare --pid --fork --kill-child=SIGKILL --net --mount --mount-proc --propagation private \\
        python -m agrefine_ros.testbed.session ...

so the sandbox has no real interface (nothing can leave it) and, when its PID 1 ends, the
kernel kills every process in it: nothing survives even a ``kill -9`` of this command (the
``unshare`` child gets SIGKILL through ``PR_SET_PDEATHSIG``, then ``--kill-child``). SIGINT
and SIGTERM are passed on to the session, which stops its nodes and removes its
namespaces. Meanwhile a :class:`~agrefine_ros.testbed.sniff.LeakCounter` counts RTPS or
testbed-subnet packets on this namespace's real interfaces; the last line before the exit
status says how many (0 expected). Needs root, Linux, ``unshare`` (util-linux) and iproute2.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any, List, Optional, Sequence

from ..forkserver import set_parent_death_signal

__all__ = ["testbed_main"]

_FORBIDDEN = (Path("/run"), Path("/dev"), Path("/sys"), Path("/proc"))


class _Usage(Exception):
    pass


def _kill_with_parent() -> None:  # child side of fork, before exec
    set_parent_death_signal(signal.SIGKILL)


def _validated(argv: List[str]) -> List[str]:
    """The session's argv: ``argv`` with absolute ``--problem``/``--run-dir``; _Usage if bad."""
    from agrefine.errors import ProblemError
    from agrefine.problem import load_problem

    from ..demo import default_problem, find_launch_file
    from ..launcher import LaunchFileError, load_launch_file
    from ..run_dir import make_run_dir
    from .placement import PlacementError, place
    from .session import build_parser

    parser = build_parser()

    def _error(message: str) -> None:
        raise _Usage(message)

    parser.error = _error  # type: ignore[method-assign]
    opts = parser.parse_args(argv)
    if os.geteuid() != 0:
        raise _Usage("agrefine testbed needs root (network, PID and mount namespaces)")
    for tool in ("unshare", "ip", "bridge", "mount", "hostname"):
        if shutil.which(tool) is None:
            raise _Usage(f"agrefine testbed needs '{tool}' (util-linux / iproute2) on PATH")
    if not 3 <= opts.hosts <= 50:
        raise _Usage(f"--hosts {opts.hosts}: expected 3 … 50")
    if (opts.rate is not None and not opts.rate > 0) or not opts.timeout > 0:
        raise _Usage("--rate and --timeout must be positive")
    if opts.steps is not None and opts.steps < 0:
        raise _Usage(f"--steps {opts.steps}: expected a plan step >= 0")
    try:
        problem = Path(opts.problem).resolve() if opts.problem else default_problem()
        prob = load_problem(problem)
        plan = load_launch_file(find_launch_file(), {"problem": str(problem)})
        where = place([(s.name, s.exec) for s in plan.nodes], opts.hosts)
    except (ProblemError, LaunchFileError, PlacementError, FileNotFoundError) as exc:
        raise _Usage(str(exc)) from None
    if opts.steps is not None and not prob.plan.lasso and opts.steps > prob.plan.horizon:
        raise _Usage(f"--steps {opts.steps}: the plan ends at step {prob.plan.horizon}")
    hosts = {f"h{i}" for i in range(1, opts.hosts + 1)}
    for cut in opts.cut:
        if cut.host not in hosts and cut.host not in where:
            raise _Usage(f"--cut {cut}: unknown host or node '{cut.host}' "
                         f"(hosts h1…h{opts.hosts}, nodes {', '.join(where)})")
        last = opts.steps if opts.steps is not None else prob.plan.horizon  # None: a lasso run until stopped
        if last is not None and cut.step > last:
            raise _Usage(f"--cut {cut}: step {cut.step} is beyond the run's last step {last}")
    given = Path(opts.run_dir).resolve() if opts.run_dir else None
    if given and any(given == p or p in given.parents for p in _FORBIDDEN):
        raise _Usage(f"--run-dir {given}: not under /run, /dev, /sys or /proc "
                     "(the sandbox mounts its own there)")
    try:
        run_dir = make_run_dir(opts.run_dir)
    except OSError as exc:
        raise _Usage(f"cannot make the run directory: {exc}") from None
    if any(run_dir == p or p in run_dir.parents for p in _FORBIDDEN):
        raise _Usage(f"run directory {run_dir}: not under /run, /dev, /sys or /proc "
                     "(the sandbox mounts its own there)")
    session = ["--hosts", str(opts.hosts), "--problem", str(problem), "--run-dir", str(run_dir),
               "--discovery", opts.discovery, "--scenario", opts.scenario, "--seed", str(opts.seed),
               "--timeout", repr(opts.timeout)] + ([] if opts.rate is None else ["--rate", repr(opts.rate)])
    session += [] if opts.steps is None else ["--steps", str(opts.steps)]
    for cut in opts.cut:
        session += ["--cut", str(cut)]
    return session + (["--verbose"] if opts.verbose else [])


def testbed_main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI entry of ``agrefine testbed``; the session's exit status (2: usage error)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        from .session import build_parser
        build_parser().print_help()
        return 0
    try:
        session_argv = _validated(argv)
    except _Usage as exc:
        print(f"agrefine: error: {exc}", file=sys.stderr)
        return 2
    from .sniff import LeakCounter

    cmd = ["unshare", "--pid", "--fork", "--kill-child=SIGKILL", "--net", "--mount", "--mount-proc",
           "--propagation", "private", sys.executable, "-m", "agrefine_ros.testbed.session",
           *session_argv]
    with LeakCounter() as leaks:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, preexec_fn=_kill_with_parent)

        def forward(signum: int, _frame: Any) -> None:
            _signal_session(proc.pid, signum)

        old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            status = proc.wait()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
    where = ", ".join(leaks.interfaces) or "none"
    print(f"[testbed] packets of the testbed outside it (RTPS or 10.231.0.0/24 on {where}): "
          f"{leaks.total}", flush=True)
    if leaks.total:
        print(f"[testbed] FAILED: traffic left the testbed: {dict(leaks.counts)}", flush=True)
        return status or 4
    return 128 - status if status < 0 else status


def _signal_session(unshare_pid: int, signum: int) -> None:
    """Send ``signum`` to the session (the child of ``unshare``, which blocks SIGINT/SIGTERM)."""
    try:
        children = Path(f"/proc/{unshare_pid}/task/{unshare_pid}/children").read_text().split()
    except OSError:
        return
    for pid in children:
        try:
            os.kill(int(pid), signum)
        except ProcessLookupError:
            pass
