"""The READMEs' ROS blocks, run as a user types them (tests/readme_blocks.py; the non-ROS ones:
tests/test_readme.py), inside this session's private network namespace (conftest) with its
own ROS_DOMAIN_ID, a fresh HOME/ROS_HOME and working directory, and no keystore in the
environment: each command gets its keys the way a user's does."""
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("readme_blocks",
                                               Path(__file__).resolve().parents[1] / "readme_blocks.py")
rb = sys.modules.setdefault("readme_blocks", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(rb)

RUN = rb.blocks(["ros"])
OUTPUT = rb.blocks(["ros output"])


@pytest.mark.parametrize("block", RUN, ids=[b.where for b in RUN])
def test_ros_command_blocks_run_as_written(block, tmp_path):
    out = rb.run_script(block, tmp_path, timeout=600)
    assert out.returncode == 0, f"{block.where}\n{out.stdout[-4000:]}\n{out.stderr[-4000:]}"


@pytest.mark.parametrize("block", OUTPUT, ids=[b.where for b in OUTPUT])
def test_ros_printed_output_is_what_the_command_prints(block, tmp_path):
    out = subprocess.run(["bash", "-c", block.command], cwd=rb.workdir(tmp_path), env=rb.environment(tmp_path),
                         capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    problem = rb.matches(block.lines, out.stdout.splitlines(), block.vary)
    assert problem is None, f"{block.where}: {block.command}\n{problem}"
