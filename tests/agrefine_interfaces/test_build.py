"""build_in_venv.sh, the step of ``./run setup`` that builds agrefine_interfaces into .venv.

Up to date it does nothing; what it cannot work with it names in one line (exit 1) before it
changes anything; a build that fails leaves the installed types as they were.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "ros2_pkgs" / "agrefine_interfaces"
SCRIPT = PKG / "build_in_venv.sh"
VENV = Path(sys.prefix)
STAMP = VENV / ".agrefine_interfaces"


def build(*args, script=SCRIPT, **env):
    return subprocess.run(["bash", str(script), *map(str, args)], capture_output=True, text=True, timeout=300,
                          env={**os.environ, **env})


def test_up_to_date_it_does_nothing():
    assert VENV.name == ".venv" and STAMP.is_file(), "run ./run setup first"
    before = STAMP.stat().st_mtime_ns
    done = build(VENV)
    assert (done.returncode, done.stdout, done.stderr) == (0, "", ""), "stale: run ./run setup"
    assert STAMP.stat().st_mtime_ns == before


@pytest.mark.parametrize("args, message", [
    ((), "usage: build_in_venv.sh VENV [--force]"),
    (("/nonexistent/venv",), "/nonexistent/venv: no such directory"),
    ((VENV, "--fast"), "unknown option --fast"),
])
def test_bad_arguments_get_one_line(args, message):
    done = build(*args)
    assert done.returncode == 1 and done.stderr.startswith("build_in_venv.sh: error: ")
    assert message in done.stderr and done.stderr.count("\n") == 1


def test_a_directory_that_is_not_a_venv_is_named(tmp_path):
    done = build(tmp_path)
    assert done.returncode == 1
    assert done.stderr == f"build_in_venv.sh: error: {tmp_path}/bin/python missing: {tmp_path} is not a venv\n"


def test_a_missing_compiler_is_named_before_anything_changes():
    stamp = STAMP.read_text()
    done = build(VENV, "--force", CC="/nonexistent/cc")
    assert done.returncode == 1
    assert done.stderr == "build_in_venv.sh: error: no C compiler '/nonexistent/cc' (Debian: apt-get install gcc)\n"
    assert STAMP.read_text() == stamp and not (VENV / "build" / "agrefine_interfaces.new").exists()


def test_a_failed_build_leaves_the_installed_types(tmp_path):
    pkg = tmp_path / "agrefine_interfaces"
    shutil.copytree(PKG, pkg, ignore=shutil.ignore_patterns("README.md"))
    (pkg / "msg" / "Verdict.msg").write_text("# broken\nfloat64[ margin  # no closing bracket\n")
    stamp = STAMP.read_text()
    done = build(VENV, script=pkg / "build_in_venv.sh")
    assert done.returncode == 1
    last = done.stderr.splitlines()[-1]
    assert last == (f"build_in_venv.sh: error: cmake's configure step of agrefine_interfaces failed (its last lines "
                    f"above; the whole log: {VENV}/build/agrefine_interfaces.log)")
    assert "'float64[' is an invalid message" in done.stderr  # the log's tail names what is wrong
    assert STAMP.read_text() == stamp and not (VENV / "build" / "agrefine_interfaces.new").exists()
    check = subprocess.run([sys.executable, "-c", "from agrefine_interfaces.msg import Verdict; "
                            "print(sorted(Verdict.get_fields_and_field_types())[:3])"],
                           capture_output=True, text=True, timeout=60)
    assert check.stdout == "['final', 'header', 'in_cell']\n", check.stderr
