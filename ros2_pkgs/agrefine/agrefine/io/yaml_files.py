"""Reading YAML files with errors that name the file, line and column.

Shared by the problem loader and by readers of other YAML documents (launch files), so
that reading a YAML file does not need the problem loader. Every file is read with the
bounded loader (:func:`agrefine.io.bounded.read_yaml_bounded`: at most 1 MiB, 32 levels,
100 aliases, 100 000 nodes with aliases expanded), so an alias bomb is refused, not built.
"""
from __future__ import annotations

from ..errors import ProblemError
from .bounded import read_yaml_bounded

__all__ = ["read_yaml"]


def read_yaml(path, error=ProblemError, what: str = "problem file"):
    """Parse a YAML file, bounded; unreadable, malformed or oversized files raise ``error`` naming the line
    and column."""
    return read_yaml_bounded(path, what=what, error=error)
