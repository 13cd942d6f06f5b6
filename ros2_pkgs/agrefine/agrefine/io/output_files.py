"""Writing output files whole or not at all.

Each text goes to a temporary file next to its target (same file system), is flushed to
disk, and only when every one of them is written are they renamed onto their targets. A
failed write (no space, no permission, a path through a regular file) removes the
temporary files (and the directories made for them) and raises
:class:`~agrefine.errors.OutputError`: no target is changed, none is left half written.
"""
from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path
from typing import Mapping

from ..errors import OutputError

__all__ = ["write_files"]


def write_files(texts: Mapping, what: str = "output file") -> list:
    """Write ``{path: text}`` (UTF-8) as described above; returns the paths written."""
    staged, renamed, made = [], 0, []
    path = None
    try:
        for path, text in texts.items():
            path = Path(path)
            missing = [d for d in (path.parent, *path.parent.parents) if not d.exists()]
            if path.parent.exists() and not path.parent.is_dir():
                raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR))
            path.parent.mkdir(parents=True, exist_ok=True)
            made.extend(missing)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            staged.append((Path(tmp), path))
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
        for tmp, target in staged:
            path = target
            os.replace(tmp, target)
            renamed += 1
    except OSError as exc:
        for tmp, _ in staged[renamed:]:
            tmp.unlink(missing_ok=True)
        for d in made if not renamed else ():  # directories made for nothing (deepest first)
            try:
                d.rmdir()
            except OSError:
                pass
        done = "no file was changed" if not renamed else f"{renamed} of {len(staged)} files were replaced whole"
        raise OutputError(f"cannot write {what} {path}: {exc.strerror or exc}; {done}") from None
    return [target for _, target in staged]
