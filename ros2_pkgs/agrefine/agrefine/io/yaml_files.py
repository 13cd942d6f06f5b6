"""Reading YAML files with errors that name the file, line and column.

Shared by the problem loader and by readers of other YAML documents (launch files), so
that reading a YAML file does not need the problem loader.
"""
from __future__ import annotations

from pathlib import Path

import yaml

from ..errors import ProblemError

__all__ = ["read_yaml"]


def read_yaml(path, error=ProblemError, what: str = "problem file"):
    """Parse a YAML file; unreadable or malformed files raise ``error`` naming the line and column."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise error(f"{path}: malformed YAML{where}: {getattr(exc, 'problem', exc)}") from None
