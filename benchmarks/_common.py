"""Shared helpers of the benchmark scripts: paths, machine description, timing, memory.

Not a test module; every script in ``benchmarks/`` prints its figures and accepts
``--quick``.
"""
from __future__ import annotations

import os
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["ROOT", "CONFIG", "machine", "git_commit", "print_machine", "timed", "spread", "maxrss_mib"]

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"


def machine() -> dict:
    """``{nproc, cpu, python, numpy, scipy}`` of this machine."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import scipy
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__}


def git_commit() -> str:
    """Short hash of ``HEAD`` of the repository (``"?"`` if unknown)."""
    import subprocess
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


def print_machine(stream=sys.stdout):
    m = machine()
    print(f"machine: {m['nproc']} cores, {m['cpu']}; python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(unset)')}; commit {git_commit()}; "
          f"load average {os.getloadavg()[0]:.2f}", file=stream)


def timed(fn, *args, **kwargs):
    """``(result, seconds)`` of one call (``time.perf_counter``)."""
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


def spread(values) -> dict:
    """``{median, min, max, rel}`` of a list of timings (``rel``: (max-min)/median)."""
    med = statistics.median(values)
    return {"median": med, "min": min(values), "max": max(values),
            "rel": (max(values) - min(values)) / med if med else 0.0}


def maxrss_mib() -> float:
    """Peak resident set size of this process so far (MiB; Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
