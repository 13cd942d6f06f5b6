"""The marked code blocks of the READMEs and of docs/*.md, for the doc-tests (tests/test_readme.py,
tests/agrefine_ros/test_readme_ros.py).

A fenced block is marked by an HTML comment on the line before its fence (invisible on GitHub):

* ``<!-- doctest: run -->`` / ``<!-- doctest: ros -->``: a shell block whose lines a user types
  in order (``ros``: ROS commands, run in the ROS tests' private network namespace). Each
  command must exit 0, or N where its comment says ``exit N``; a line ending in ``&`` runs in the
  background (``wait $!`` then gives its status, even when it ended first: ``wait %1`` fails with
  "no such job" then, so :func:`script` refuses job specs). ``# ...`` comments are the user's notes.
* ``<!-- doctest: output of CMD; vary REGEX -->`` / ``<!-- doctest: ros output of CMD; vary REGEX -->``:
  the block is what ``CMD`` prints on stdout, line by line; a part of a README line matching
  ``REGEX`` (figures that vary from run to run) matches any text without blanks.
* ``<!-- doctest: usage -->``: the CLI synopsis; every ``agrefine SUB`` line lists exactly the
  options of ``agrefine SUB --help``.

:func:`run_script` runs a command block as ``bash`` would, each command's status checked.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

ROOT = Path(__file__).resolve().parents[1]
#: Every document whose marked blocks are checked: the READMEs and the user documentation in docs/.
READMES = (ROOT / "README.md", ROOT / "ros2_pkgs" / "agrefine_ros" / "README.md", *sorted((ROOT / "docs").glob("*.md")))
_MARK = re.compile(r"^<!-- doctest: (?P<body>.*?) -->\s*$")
_EXIT = re.compile(r"#.*\bexit (\d+)\b")


@dataclass
class Block:
    """A marked block: ``kind`` (run, ros, output, ros output, usage), its lines, where it is."""

    kind: str
    lines: List[str]
    where: str
    command: str = ""
    vary: Optional[str] = None

    @property
    def ros(self) -> bool:
        return self.kind in ("ros", "ros output")


def blocks(kinds=None) -> List[Block]:
    """Every marked block of the documents (of ``kinds``, if given)."""
    found = []
    for path in READMES:
        text = path.read_text().splitlines()
        for i, line in enumerate(text):
            m = _MARK.match(line)
            if not m:
                continue
            assert i + 1 < len(text) and text[i + 1].startswith("```"), f"{path.name}:{i + 1}: no fence after the mark"
            end = next(j for j in range(i + 2, len(text)) if text[j].startswith("```"))
            body, command, vary = m.group("body"), "", None
            if " output of " in f" {body}":
                kind, _, rest = body.partition(" of ")
                command, _, vary_part = rest.partition("; vary ")
                vary = vary_part or None
                command = command.strip().strip("`")
            else:
                kind = body.strip()
            assert kind in ("run", "ros", "output", "ros output", "usage"), f"{path.name}:{i + 1}: {body}"
            found.append(Block(kind, text[i + 2:end], f"{path.relative_to(ROOT)}:{i + 3}", command, vary))
    return [b for b in found if kinds is None or b.kind in kinds]


def environment(home: Path) -> dict:
    """A user's environment: the checkout's venv first on PATH, a fresh HOME and ROS_HOME."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("AGREFINE_KEYSTORE", "AGREFINE_RUN_DIR", "AMENT_PREFIX_PATH")}
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["HOME"] = str(home)
    env["ROS_HOME"] = str(home / ".ros")
    return env


def workdir(tmp: Path) -> Path:
    """A fresh working directory that looks like the checkout's root to the commands (its
    ``config/``), so that nothing is written into the checkout."""
    cwd = tmp / "work"
    cwd.mkdir()
    (cwd / "config").symlink_to(ROOT / "config")
    return cwd


def script(lines: List[str]) -> str:
    """``lines`` as a bash script checking every foreground command's exit status."""
    out = ["set -u", 'check() { local got=$? want=$1 line=$2; if [ "$got" != "$want" ]; then '
           'echo "doctest: line $line exited $got, expected $want" >&2; exit 97; fi; }']
    for n, raw in enumerate(lines, 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        m = _EXIT.search(line)
        want = int(m.group(1)) if m else 0
        command = line.split(" #")[0].rstrip()
        if re.match(r"wait\s+%", command):
            raise ValueError(f"line {n}: {command!r}: a job spec fails once the job ended; wait $! instead")
        if command.endswith("&"):
            out.append(command)
        elif command.startswith("./run "):  # the checkout's own script, run there
            out.append(f'(cd "{ROOT}" && {command}); check {want} {n}')
        else:
            out.append(f"{command}; check {want} {n}")
    return "\n".join(out) + "\n"


def run_script(block: Block, tmp: Path, timeout: float) -> subprocess.CompletedProcess:
    """Run a command block in a fresh working directory (see :func:`script`)."""
    return subprocess.run(["bash", "-c", script(block.lines)], cwd=workdir(tmp), env=environment(tmp),
                          capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def matches(expected: List[str], actual: List[str], vary: Optional[str]) -> Optional[str]:
    """None if ``actual`` is ``expected`` (parts matching ``vary`` matching any non-blank text),
    else the first line that differs."""
    if len(expected) != len(actual):
        return f"{len(actual)} lines, the README shows {len(expected)}:\n" + "\n".join(actual)
    for want, got in zip(expected, actual):
        pattern, last = "", 0
        for m in re.finditer(vary, want) if vary else ():
            pattern += re.escape(want[last:m.start()]) + r"\S+"
            last = m.end()
        pattern += re.escape(want[last:])
        if not re.fullmatch(pattern, got):
            return f"README: {want!r}\nprinted: {got!r}"
    return None
