"""``agrefine`` and ``agrefine_sim`` install, import and solve without ROS.

A fresh venv in a temporary directory gets ``pip install -e ros2_pkgs/agrefine -e sim``
with the dependencies those two packages declare, pinned by ``constraints.txt`` and taken
offline from ``.venv/wheelhouse`` (``./run setup`` fills it; this session may run in a
private network namespace). No ROS wheel is available to it, so any ROS dependency left in
either package makes the install fail. (``--no-compile``: the wheels' byte code is not what is
tested, and compiling it is half of the install's time.)
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WHEELHOUSE = Path(sys.prefix) / "wheelhouse"


def _clean_env() -> dict:
    """This environment without the dev venv's Python, pip and ROS wheel settings."""
    drop = ("PIP_", "PYTHON", "VIRTUAL_ENV", "LD_LIBRARY_PATH", "_ROS_WHEELS_")
    env = {k: v for k, v in os.environ.items() if not k.startswith(drop)}
    env.update(PIP_CONFIG_FILE=os.devnull, PIP_DISABLE_PIP_VERSION_CHECK="1")
    return env


def test_core_and_building_model_install_and_solve_without_ros(tmp_path):
    if not any(WHEELHOUSE.glob("numpy-*.whl")):
        pytest.fail(f"no wheels in {WHEELHOUSE}: run ./run setup")
    env = _clean_env()
    venv = tmp_path / "venv"

    def run(*args, timeout=120):
        return subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)

    assert run(sys.executable, "-m", "venv", str(venv)).returncode == 0
    py, agrefine = str(venv / "bin" / "python"), str(venv / "bin" / "agrefine")
    pip = run(py, "-m", "pip", "install", "--quiet", "--no-compile", "--no-index", "--find-links", str(WHEELHOUSE),
              "-c", "constraints.txt", "-e", "ros2_pkgs/agrefine", "-e", "sim", timeout=300)
    assert pip.returncode == 0, pip.stdout + pip.stderr

    probe = run(py, "-c", "import importlib.util as u, agrefine_sim.building, agrefine.cli; "
                          "print(u.find_spec('agrefine_ros'), u.find_spec('rclpy'))")
    assert probe.returncode == 0 and probe.stdout.split() == ["None", "None"], probe.stderr
    rclpy = run(py, "-c", "import rclpy")
    assert rclpy.returncode != 0 and "No module named 'rclpy'" in rclpy.stderr

    solve = run(agrefine, "solve", "config/building8.yaml", "--quiet")
    assert solve.returncode == 0, solve.stdout + solve.stderr
    assert "guaranteed region V_1^0 ⋒ … ⋒ V_m^0: 32 boxes, 0.09766% of σ^0 by volume" in solve.stdout
    assert "total: 495 reach evaluations" in solve.stdout

    gen = run(agrefine, "generate", "building", "--rooms", "4", "-o", str(tmp_path / "b4.yaml"))
    assert gen.returncode == 0 and (tmp_path / "b4.yaml").is_file(), gen.stderr
    launch = run(agrefine, "launch", "ros2_pkgs/agrefine_ros/launch/building8.launch.yaml")
    assert launch.returncode == 2 and launch.stdout == ""
    assert launch.stderr == ("agrefine: error: 'launch' comes with the agrefine_ros package, which is not "
                             "installed (from a clone: pip install -e ros2_pkgs/agrefine_ros)\n")
