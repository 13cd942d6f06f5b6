"""The four packages built with colcon into a temporary workspace, run from the install space.

As a ROS user would (issue 9 §1): with the venv active (``. .venv/bin/activate``: its python,
cmake and the ament_cmake/rosidl wheels first on PATH), ``colcon build --base-paths src`` (colcon,
``ros-jazzy-ament-package`` and requirements-build.txt from PyPI, installed by ``./run setup``),
the installed layout (executables in ``lib/<pkg>/``, the launch file and the problem files in
``share/<pkg>/``, the message types of ``agrefine_interfaces``, the ament index entries), then
the types and the demo from another working directory with nothing sourced but the workspace's
own ``install/setup.sh``.
"""
import filecmp
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
COLCON = Path(sys.executable).parent / "colcon"
PACKAGES = {"agrefine": "ros2_pkgs/agrefine", "agrefine_ros": "ros2_pkgs/agrefine_ros",
            "agrefine_sim": "sim", "agrefine_interfaces": "ros2_pkgs/agrefine_interfaces"}
VENV_BIN = Path(sys.executable).parent
NODES = ["coordinator_node", "recorder_node", "simulator_node", "subsystem_node"]
#: One worker builds the workspace once for every test of the module (``./run test``: ``--dist loadgroup``).
pytestmark = pytest.mark.xdist_group("colcon_install")


def _exec_depends(pkg_dir):
    root = ET.parse(REPO / pkg_dir / "package.xml").getroot()
    return {e.text for e in root.iter("exec_depend")}


def test_package_xml_lists_runtime_dependencies_with_rosdep_keys():
    deps = _exec_depends(PACKAGES["agrefine_ros"])
    assert {"agrefine", "agrefine_sim", "rclpy", "std_msgs", "sensor_msgs", "diagnostic_msgs",
            "rosgraph_msgs", "rcl_interfaces", "python3-numpy", "python3-scipy", "python3-yaml",
            "python3-matplotlib", "python3-rosbags-pip"} <= deps
    assert {"python3-numpy", "python3-yaml", "python3-matplotlib"} <= _exec_depends(PACKAGES["agrefine"])
    launch = REPO / PACKAGES["agrefine_ros"] / "launch" / "building8.launch.yaml"
    assert launch.is_file() and not launch.is_symlink()


@pytest.fixture(scope="module")
def install(tmp_path_factory):
    if not COLCON.exists():
        pytest.fail(f"{COLCON} missing: run ./run setup")
    ws = tmp_path_factory.mktemp("ws")
    src = ws / "src" / "agrefine"
    for d in [*PACKAGES.values(), "config"]:
        shutil.copytree(REPO / d, src / d, symlinks=True,
                        ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "*.so"))  # as cloned
    # What `. .venv/bin/activate` sets; nothing of a ROS install is sourced.
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH")}
    env.update(VIRTUAL_ENV=str(VENV_BIN.parent), PATH=f"{VENV_BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    build = subprocess.run([str(COLCON), "build", "--base-paths", "src"], cwd=ws, env=env,
                           capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert "4 packages finished" in build.stdout
    return ws / "install"


def test_installed_layout(install):
    for pkg in PACKAGES:
        assert (install / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file()
        assert (install / pkg / "share" / pkg / "package.xml").is_file()
    for node in NODES:
        exe = install / "agrefine_ros" / "lib" / "agrefine_ros" / node
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    share = install / "agrefine_ros" / "share" / "agrefine_ros"
    launch = share / "launch" / "building8.launch.yaml"
    assert launch.is_file() and not launch.is_symlink()
    assert filecmp.cmp(launch, REPO / "ros2_pkgs/agrefine_ros/launch/building8.launch.yaml", shallow=False)
    for name in ("building8.yaml", "building8_paper.yaml"):
        assert filecmp.cmp(share / "config" / name, REPO / "config" / name, shallow=False)
    assert (install / "agrefine" / "bin" / "agrefine").is_file()  # on PATH after install/setup.sh
    for pkg in PACKAGES:  # each package ships its license (package.xml: Apache-2.0)
        assert "Apache License\n                           Version 2.0" in (
            install / pkg / "share" / pkg / "LICENSE").read_text()
    # The building model's compiled RK4 (an optional extension: built here, gcc being on the machine).
    assert len(list((install / "agrefine_sim").glob("lib/python*/site-packages/agrefine_sim/_rk4*.so"))) == 1
    # The input search's compiled bookkeeping (optional too, agrefine/search/_pairs.c).
    assert len(list((install / "agrefine").glob("lib/python*/site-packages/agrefine/search/_pairs*.so"))) == 1
    # The message types: definitions, C/C++ typesupport libraries, the Python package.
    idl = install / "agrefine_interfaces"
    msgs = sorted(p.name for p in (REPO / PACKAGES["agrefine_interfaces"] / "msg").glob("*.msg"))
    assert len(msgs) == 12
    assert sorted(p.name for p in (idl / "share" / "agrefine_interfaces" / "msg").glob("*.msg")) == msgs
    assert (idl / "share" / "ament_index" / "resource_index" / "rosidl_interfaces" / "agrefine_interfaces").is_file()
    for ts in ("rosidl_typesupport_c", "rosidl_typesupport_fastrtps_c", "rosidl_typesupport_cpp",
               "rosidl_generator_py"):
        assert (idl / "lib" / f"libagrefine_interfaces__{ts}.so").is_file(), ts
    assert len(list(idl.glob("lib/python*/site-packages/agrefine_interfaces/msg/_signed_envelope.py"))) == 1


def test_the_message_types_from_the_install_space(install, tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "AMENT_PREFIX_PATH"}
    check = ("import agrefine_interfaces.msg as m; from rclpy.serialization import serialize_message as s, "
             "deserialize_message as d; v = m.Verdict(final=m.Verdict.FINAL_SATISFIED, steps_checked=[0, 4]); "
             "print(m.__file__); print(d(s(v), m.Verdict) == v)")
    out = subprocess.run(["bash", "-c", f'. "{install}/setup.sh" && exec "{sys.executable}" -c "{check}"'],
                         env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-3000:]
    python = f"python{sys.version_info[0]}.{sys.version_info[1]}"
    site = install / "agrefine_interfaces" / "lib" / python / "site-packages"
    assert out.stdout.splitlines() == [str(site / "agrefine_interfaces" / "msg" / "__init__.py"), "True"]


def test_demo_from_the_install_space_in_another_directory(install, procs, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    run_dir = tmp_path / "run"
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "AGREFINE_RUN_DIR")}
    py = sys.executable
    # As docs/ros.md says: source the install's setup.sh, then `agrefine` is on PATH.
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if Path(p) != Path(py).parent)  # not the checkout's venv
    script = (f'. "{install}/setup.sh" && '
              f'"{py}" -c "import agrefine_ros; print(agrefine_ros.__file__)" && '
              f'command -v agrefine && exec agrefine demo --run-dir "{run_dir}"')
    proc = procs.spawn(["bash", "-c", script], env=env, cwd=str(elsewhere))
    assert proc.wait(180) == 0, proc.stdout[-4000:] + proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert lines[0].startswith(str(install / "agrefine_ros" / "lib"))  # the installed code runs
    assert lines[1] == str(install / "agrefine" / "bin" / "agrefine")
    launch = install / "agrefine_ros" / "share" / "agrefine_ros" / "launch" / "building8.launch.yaml"
    assert f"[demo] {launch} " in lines
    assert "[demo] verdict: satisfied — x^k in σ^k for every checked step k=0..4 (worst margin 0.0000)" in lines
    assert lines[-1] == "[demo] exit status 0"
    for name in ("summary.json", "trajectory.csv", "trajectory.png", "bag/metadata.yaml",
                 "controllers/S1.json"):
        assert (run_dir / name).is_file(), name
    assert not any(elsewhere.iterdir())  # nothing written into the working directory
