"""agrefine.env: the one parser of boolean environment flags, and the flags it reads."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agrefine.env import EnvFlagError, env_flag, parse_flag
from agrefine.errors import ProblemError

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("value", ["1", "true", "TRUE", " yes ", "On"])
def test_true_values(value):
    assert parse_flag("X", value) is True


@pytest.mark.parametrize("value", ["0", "false", "False", "no", "OFF", "", "  "])
def test_false_values_and_the_empty_string(value):
    assert parse_flag("X", value) is False


@pytest.mark.parametrize("value", ["2", "maybe", "ture", "-1", "y"])
def test_anything_else_is_a_user_error_naming_the_variable(value):
    with pytest.raises(EnvFlagError, match=r"environment variable AGREFINE_X=") as err:
        parse_flag("AGREFINE_X", value)
    assert isinstance(err.value, ProblemError) and "\n" not in str(err.value)


def test_unset_is_the_default_and_a_long_value_is_cut():
    assert env_flag("AGREFINE_X", False, {}) is False
    assert env_flag("AGREFINE_X", True, {}) is True
    assert env_flag("AGREFINE_X", True, {"AGREFINE_X": "0"}) is False
    with pytest.raises(EnvFlagError) as err:
        env_flag("AGREFINE_X", environ={"AGREFINE_X": "x" * 1000})
    assert len(str(err.value)) < 200


def _kernels(value):
    """Which kernels the search and the building model use with AGREFINE_NO_KERNEL=value."""
    code = ("from agrefine.search import pairs; from agrefine_sim import building; "
            "print(pairs._kernel() is not None, building._kernel() is not None)")
    env = {**os.environ, "AGREFINE_NO_KERNEL": value}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)


def test_no_kernel_false_keeps_the_kernels_and_true_disables_them():
    built = _kernels("0").stdout.split()
    assert _kernels("false").stdout.split() == built  # 'false' used to disable them
    assert _kernels("1").stdout.split() == ["False", "False"]
    assert _kernels("yes").stdout.split() == ["False", "False"]


def test_a_bad_flag_value_is_one_line_exit_2_from_the_cli():
    env = {**os.environ, "AGREFINE_NO_KERNEL": "maybe"}
    out = subprocess.run([sys.executable, "-m", "agrefine.cli", "solve", "config/building8.yaml"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr[-2000:]
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("agrefine: error: ")
    assert "environment variable AGREFINE_NO_KERNEL='maybe': expected one of 1, true, yes, on" in last
    assert "Traceback" not in out.stderr
