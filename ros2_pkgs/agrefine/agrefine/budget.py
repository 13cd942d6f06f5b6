"""The budget of a command: the work it may start, and the time and memory it may use.

Every key of a problem file has an upper bound, but their product does not; so before any
work :func:`agrefine.work_estimate.check_work` estimates it and refuses a problem beyond :attr:`Budget.work`, and
while working :func:`running` holds the command to :attr:`Budget.seconds` and
:attr:`Budget.memory`. Either ends with a :class:`~agrefine.errors.BudgetError` of one line
naming the budget and how to raise it (the CLI: ``agrefine: error: ...``, exit status 2).

The work of refining a subsystem is counted in *state-steps*, one RK4 step of one integrated
state in one reach evaluation, at the most the refinement can reach::

    positions × symbols × inputs × states × rk4_steps

positions: the plan's controlled positions; symbols: the most one position can hold,
``min(split^(d·max_depth), 65536)`` for ``d`` modelled states (a split beyond 65 536 ends the
run); inputs: the subsystem's input values (evaluated at most once per symbol: reach boxes are
cached), or the :class:`~agrefine.search.per_dimension.PerDimension` search's rounds + 1 (with
``refine_inputs``: every midpoint down to the grid's spacing / ``2^max_depth``; ``min_cost`` adds ``bisect``
per input dimension);
states: the states one evaluation integrates (``n`` with ``reach.operator: exact``, the
subsystem's ``d`` with ``tube``); the model's sign check adds :func:`model_check_work`. A
closed-loop simulation counts ``runs × steps × pieces × substeps × n``. The budget is the
user's, not the problem file's: a file cannot raise it.
"""
from __future__ import annotations

import math
import os
import resource
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, replace

from .errors import BudgetError, ProblemError
from .io.bounded import YAML_MAX_BYTES, YAML_MAX_NODES

__all__ = ["Budget", "DEFAULT_WORK", "DEFAULT_SECONDS", "DEFAULT_MEMORY", "DEFAULT_FILE", "BUDGET_ENV",
           "budget_from", "file_limits", "round_up", "running", "work_done", "Deadline", "memory_exhausted"]

#: Default work (state-steps): every shipped problem fits (the largest, robots3_hold.yaml, 1.46e9), and so do the
#: generated buildings up to 256 rooms (1.18e10); at the rate measured there (~1e7 state-steps/s) about 2000 s.
DEFAULT_WORK = 2e10
#: Default wall-clock seconds of one command (or one subsystem node's refinement).
DEFAULT_SECONDS = 3600.0
#: Default memory (bytes of address space the work may add): 4 GiB, or three quarters of the physical
#: memory where that is less (the budget must end before the kernel's OOM killer would).
DEFAULT_MEMORY = 4 * 2**30
#: Default bytes of a problem file (the bounded YAML reader's; its expanded nodes scale with it: 100 000 per MiB).
DEFAULT_FILE = YAML_MAX_BYTES
#: The environment variable read where no ``--budget`` is given (the subsystem nodes too: a launcher passes it on).
BUDGET_ENV = "AGREFINE_BUDGET"

_UNITS = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}  # memory=4GiB, 4G, 4096MiB, 4294967296
_MAX_WORK = 1e30  # a number, not a way around the estimate: an infinite budget is refused


def _physical_memory() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):
        return DEFAULT_MEMORY


def _default_memory() -> int:
    return min(DEFAULT_MEMORY, _physical_memory() * 3 // 4)


def _mib(nbytes: float) -> str:
    """``nbytes`` in GiB, MiB or KiB (as ``--budget`` reads it without the space), or bytes."""
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= size:
            return f"{nbytes / size:g} {unit}"
    return f"{int(nbytes)} B"


@dataclass(frozen=True)
class Budget:
    """work: state-steps the estimate may reach; seconds: wall-clock time; memory: bytes of address space
    the work may add to the process; file: bytes of the problem file (and ``file / 1 MiB × 100 000`` YAML
    nodes, aliases expanded)."""

    work: float = DEFAULT_WORK
    seconds: float = DEFAULT_SECONDS
    memory: int = DEFAULT_MEMORY
    file: int = DEFAULT_FILE

    @classmethod
    def parse(cls, text: str, where: str = "--budget", base: "Budget" = None) -> "Budget":
        """``N`` (work) or ``work=N,seconds=S,memory=M,file=F`` (any of them; ``M``, ``F`` in bytes or with
        ``MiB``, ``GiB``) -> :class:`Budget`, the other values from ``base`` (default: the defaults)."""
        budget = base or cls(memory=_default_memory())
        for item in str(text).split(","):
            key, _, value = item.strip().rpartition("=")
            key = key.strip() or "work"
            if key not in ("work", "seconds", "memory", "file"):
                raise ProblemError(f"{where}: unknown budget {key!r} (work=N, seconds=S, memory=M, file=F)")
            value = text_value = value.strip()
            scale = 1
            if key in ("memory", "file"):
                digits = value.rstrip("bBiIkKmMgGtT")
                unit = value[len(digits):].lower().removesuffix("b").removesuffix("i")
                if unit not in _UNITS:
                    raise ProblemError(f"{where}: {key} {text_value!r}: expected bytes or a number of MiB or GiB")
                value, scale = digits, _UNITS[unit]
            try:
                number = float(value) * scale
            except ValueError:
                if scale != 1 or key in ("memory", "file"):
                    raise ProblemError(f"{where}: {key} {text_value!r}: expected bytes or a number of MiB or GiB") \
                        from None
                raise ProblemError(f"{where}: {key} {value!r} is not a number") from None
            if not (math.isfinite(number) and 0 < number <= _MAX_WORK):
                raise ProblemError(f"{where}: {key} must be a positive finite number, got {value!r}")
            budget = replace(budget, **{key: int(number) if key in ("memory", "file") else number})
        return budget


def budget_from(option=None, environ=None) -> Budget:
    """The budget of ``--budget option``, else of ``$AGREFINE_BUDGET``, else the defaults."""
    environ = os.environ if environ is None else environ
    if option:
        return Budget.parse(option)
    if environ.get(BUDGET_ENV):
        return Budget.parse(environ[BUDGET_ENV], BUDGET_ENV)
    return Budget(memory=_default_memory())


def file_limits(budget: Budget) -> dict:
    """The keywords of :func:`agrefine.io.bounded.read_yaml_bounded` for a problem file within ``budget``."""
    hint = (f"; raise it with --budget file={_mib(2 * budget.file).replace(' ', '')} (or {BUDGET_ENV}; "
            "nodes: 100000 per MiB)")
    return {"max_bytes": budget.file, "max_nodes": max(1, YAML_MAX_NODES * budget.file // YAML_MAX_BYTES),
            "hint": hint}


def round_up(x: float) -> str:
    """``x`` rounded up to 2 significant digits, as ``--budget`` reads it."""
    if x < 100:
        return f"{math.ceil(x):d}"
    exp = math.floor(math.log10(x))
    return f"{math.ceil(x / 10 ** (exp - 1)) / 10:g}e{exp}"


class Deadline:
    """The time budget as a check: :meth:`check` raises :class:`BudgetError` once ``seconds`` have passed
    since it was made (any thread; the refinement calls it between batches)."""

    def __init__(self, budget: Budget):
        self.budget = budget
        self.end = time.monotonic() + budget.seconds

    def check(self) -> None:
        if time.monotonic() > self.end:
            raise _time_exhausted(self.budget)


def _time_exhausted(budget: Budget) -> BudgetError:
    more = 2 * budget.seconds
    return BudgetError(f"time budget of {budget.seconds:g} s exhausted; raise it with --budget "
                       f"seconds={math.ceil(more) if more < 1e6 else round_up(more)} (or {BUDGET_ENV})")


def memory_exhausted(budget: Budget, process_limit: int = 0) -> BudgetError:
    """The error of a :class:`MemoryError` under :func:`running`'s limit (``process_limit``: the process's
    own ``RLIMIT_AS``, bytes, where it was lower than the budget's)."""
    if process_limit:
        return BudgetError(f"the process's memory limit (ulimit -v, {_mib(process_limit)}) reached within the "
                           f"memory budget of {_mib(budget.memory)}")
    return BudgetError(f"memory budget of {_mib(budget.memory)} exhausted; raise it with --budget "
                       f"memory={_mib(2 * budget.memory).replace(' ', '')} (or {BUDGET_ENV})")


def _address_space() -> int:
    """Bytes of address space of this process now (``/proc/self/statm``; 0 where there is none)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def work_done() -> None:
    """End :func:`running`'s time budget in the main thread: the work is done, and what follows (output files
    written whole or not at all, :func:`agrefine.io.output_files.write_files`) must not be cut short."""
    if threading.current_thread() is threading.main_thread():
        signal.setitimer(signal.ITIMER_REAL, 0)


@contextmanager
def running(budget: Budget):
    """Hold the enclosed work to ``budget``: the address space may grow by ``budget.memory``
    (``RLIMIT_AS``: an allocation beyond it raises :class:`MemoryError`, turned into a
    :class:`BudgetError`; the kernel's OOM killer is never reached) and, in the main thread,
    ``budget.seconds`` of wall-clock time (``SIGALRM`` raises :class:`BudgetError`). Yields a
    :class:`Deadline` for work in other threads. The limits are restored on leaving."""
    started = time.monotonic()
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = _address_space() + budget.memory
    process = min(v for v in (soft, hard, limit + 1) if v != resource.RLIM_INFINITY)
    process_limit = process if process <= limit else 0
    limit = min(limit, process)
    main = threading.current_thread() is threading.main_thread()
    old_handler = old_timer = None
    if main:
        def expire(signum, frame):
            raise _time_exhausted(budget)
        old_handler = signal.signal(signal.SIGALRM, expire)
        old_timer = signal.setitimer(signal.ITIMER_REAL, budget.seconds)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        yield Deadline(budget)
    except MemoryError:
        raise memory_exhausted(budget, process_limit) from None
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        if main:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, signal.SIG_DFL if old_handler is None else old_handler)
            if old_timer[0]:  # someone else's alarm, as it was (less the time spent here)
                signal.setitimer(signal.ITIMER_REAL, max(old_timer[0] - (time.monotonic() - started), 1e-6),
                                 old_timer[1])
