"""Where a node's keys come from: the user's keystore, or the one made for this run.

A node signs only with a key it got from the user or one made for its run:

* :func:`node_keystore`: the keystore a node opens — its ``keystore`` parameter, else
  ``$AGREFINE_KEYSTORE`` (a keystore of ``agrefine keys init DIR --problem FILE``: the user's);
  else, for a node started by a launcher that makes no keys (``ros2 launch``, a shell script:
  the node is a member of the launcher's process group), the run's :func:`group_keystore`;
  else (a node started on its own, the leader of its process group, has no run to share keys
  with) a :class:`~agrefine.errors.KeystoreError`: ``no keystore: ...``, exit 2.
* :func:`group_keystore`: ``<ROS_HOME>/agrefine/<start>-<pgid>/keystore``, the keystore of this
  process group (the directory beside its default run directory,
  :func:`agrefine_ros.run_dir.group_run_dir`), made by the first node of the group that needs
  it for the principals of its problem: written aside and renamed into place, so the nodes,
  racing, all end up with the one complete keystore; stamped with the group's identity
  (:func:`agrefine_ros.run_dir.group_identity`: pgid and the leader's start time, so a recycled
  pgid is another run) and used only if the stamp is this group's and the directory this
  user's, not a link; private keys 0600 in a 0700 directory.
* :func:`fresh_keystore`: a new keystore for a problem's principals in a directory
  (``agrefine launch``, ``agrefine demo`` and ``agrefine testbed`` make one in ``<run dir>/keystore``
  when the launch argument ``keystore`` is empty).

No rclpy import.
"""
from __future__ import annotations

import os
import shutil
import stat
import tempfile
from pathlib import Path
from typing import Any

from agrefine.errors import KeystoreError

from .run_dir import group_identity, group_run_dir

__all__ = ["KEYSTORE_ENV", "NO_KEYSTORE", "RUN_STAMP", "fresh_keystore", "group_keystore", "node_keystore"]

#: Environment variable read when a node's ``keystore`` parameter is empty.
KEYSTORE_ENV = "AGREFINE_KEYSTORE"
#: The file of a group keystore naming the process group it was made for.
RUN_STAMP = "run"
NO_KEYSTORE = ("no keystore: set -p keystore:=DIR or $AGREFINE_KEYSTORE "
               "(make one with `agrefine keys init DIR --problem FILE`)")


def _principals(problem: Any) -> list:
    from agrefine.trust.signing import keystore_principals

    return keystore_principals(s.name for s in problem.subsystems)


def fresh_keystore(directory: os.PathLike | str, problem: Any) -> Path:
    """A new keystore of ``problem``'s principals (its subsystems, ``coordinator``, ``simulator``)
    in ``directory`` (which must not exist, or be empty); its absolute path."""
    from agrefine.trust.signing import init_keystore

    return init_keystore(directory, _principals(problem)).resolve()


def _check_ours(directory: Path, stamp: str) -> None:
    """Refuse ``directory`` unless it is this user's directory (not a link) stamped for this group."""
    try:
        st = os.lstat(directory)
        found = (directory / RUN_STAMP).read_text()
        private = os.lstat(directory / "private")
    except OSError as exc:
        raise KeystoreError(f"{directory}: not a keystore of this run ({exc.strerror}); "
                            f"{NO_KEYSTORE}") from None
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.geteuid() or st.st_mode & 0o022:
        raise KeystoreError(f"{directory}: not a directory of this user's (or writable by others); "
                            "refusing its keys")
    if not stat.S_ISDIR(private.st_mode) or private.st_mode & 0o077:
        raise KeystoreError(f"{directory}/private: not a 0700 directory; refusing its keys")
    if found != stamp:
        raise KeystoreError(f"{directory} was made for another run (process group {found!r}, this "
                            f"one {stamp!r}); {NO_KEYSTORE}")


def group_keystore(problem: Any) -> Path:
    """The keystore of this process group, made now for ``problem`` if no node of the group made
    it yet (see the module docstring); :class:`KeystoreError` if this process leads its group."""
    stamp = group_identity()
    if os.getpgid(0) == os.getpid() or stamp is None:
        raise KeystoreError(f"{NO_KEYSTORE}; a node started on its own has no launch to share "
                            "keys with")
    directory = group_run_dir() / "keystore"
    if not os.path.lexists(directory):
        directory.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".keystore.", dir=directory.parent))
        try:
            made = fresh_keystore(staging / "keystore", problem)
            fd = os.open(made / RUN_STAMP, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            with os.fdopen(fd, "w") as f:
                f.write(stamp)
            try:
                os.rename(made, directory)   # atomic: the keystore appears complete, or not at all
            except OSError:                  # another node of the group renamed its own first
                pass
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    _check_ours(directory, stamp)
    return directory


def node_keystore(keystore: str, problem: Any) -> str:
    """The keystore directory a node of ``problem`` opens, given its ``keystore`` parameter
    (see the module docstring)."""
    given = keystore or os.environ.get(KEYSTORE_ENV, "")
    return given or str(group_keystore(problem))
