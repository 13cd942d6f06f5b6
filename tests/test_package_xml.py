"""The three package.xml files: every dependency resolves for rosdep, and every import is declared.

No network here (``rosdep resolve`` needs it, on a ROS host), so the test checks against a
small excerpt of ros/rosdistro committed below, taken at commit
8468e88ccd523427f9131e39d2af0938f1c298b2 (2026-08-22): the rosdep keys of
``rosdep/python.yaml`` this project uses, and the Jazzy packages of ``jazzy/distribution.yaml``
(with the repository that releases them). ``ros2_pkgs/agrefine_ros/README.md`` says how it
was verified.
"""
import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {  # package.xml -> the Python package it describes
    ROOT / "ros2_pkgs" / "agrefine" / "package.xml": ROOT / "ros2_pkgs" / "agrefine" / "agrefine",
    ROOT / "sim" / "package.xml": ROOT / "sim" / "agrefine_sim",
    ROOT / "ros2_pkgs" / "agrefine_ros" / "package.xml": ROOT / "ros2_pkgs" / "agrefine_ros" / "agrefine_ros",
}
ROSDISTRO_COMMIT = "8468e88ccd523427f9131e39d2af0938f1c298b2"
#: rosdep/python.yaml at ROSDISTRO_COMMIT: key -> what it installs on Ubuntu/Debian.
ROSDEP_KEYS = {
    "python3-numpy": "apt python3-numpy",
    "python3-scipy": "apt python3-scipy",
    "python3-yaml": "apt python3-yaml",
    "python3-matplotlib": "apt python3-matplotlib",
    "python3-cryptography": "apt python3-cryptography",
    "python3-pytest": "apt python3-pytest",
    "python3-rosbags-pip": "pip rosbags",
}
#: Keys that do not exist there (one would make `rosdep install` fail).
NOT_ROSDEP_KEYS = {"python3-rosbags", "python3-mcap"}
#: jazzy/distribution.yaml at ROSDISTRO_COMMIT: package -> releasing repository.
JAZZY_PACKAGES = {
    "rclpy": "rclpy", "rcl_interfaces": "rcl_interfaces", "rosgraph_msgs": "rcl_interfaces",
    "std_msgs": "common_interfaces", "sensor_msgs": "common_interfaces",
    "diagnostic_msgs": "common_interfaces",
}
#: Top-level module imported -> the dependency that provides it.
MODULE_KEYS = {
    "numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib", "cryptography": "python3-cryptography",
    "rosbags": "python3-rosbags-pip", **{m: m for m in JAZZY_PACKAGES},
    # rosbags' own decompressors (pip installs them with it): lz4, zstd (stdlib compression.zstd from 3.14)
    "lz4": "python3-rosbags-pip", "backports": "python3-rosbags-pip", "compression": "python3-rosbags-pip",
    "agrefine": "agrefine", "agrefine_sim": "agrefine_sim",
}
DEPEND_TAGS = ("depend", "exec_depend", "build_depend", "build_export_depend", "test_depend")


def _depends(xml_path):
    root = ET.parse(xml_path).getroot()
    return root.findtext("name"), {e.text.strip(): e.tag for tag in DEPEND_TAGS for e in root.iter(tag)}


def _imported_modules(package_dir):
    """Top-level modules imported (at any depth) by the package's sources, stdlib left out."""
    mods = set()
    for path in package_dir.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                mods |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                mods.add(node.module.split(".")[0])
    return mods - set(sys.stdlib_module_names) - {package_dir.name}


def test_every_dependency_is_a_workspace_package_a_jazzy_package_or_a_rosdep_key():
    workspace = {_depends(p)[0] for p in PACKAGES}
    assert workspace == {"agrefine", "agrefine_sim", "agrefine_ros"}
    for xml_path in PACKAGES:
        name, deps = _depends(xml_path)
        assert deps, xml_path
        for dep in deps:
            assert dep not in NOT_ROSDEP_KEYS, f"{name}: {dep} is no rosdep key (rosdistro {ROSDISTRO_COMMIT[:7]})"
            assert dep in workspace | set(JAZZY_PACKAGES) | set(ROSDEP_KEYS), \
                f"{name}: {dep} is neither a workspace package, a Jazzy package nor a known rosdep key"


@pytest.mark.parametrize("xml_path", list(PACKAGES), ids=lambda p: p.parent.name)
def test_every_imported_module_is_an_exec_depend(xml_path):
    name, deps = _depends(xml_path)
    run_deps = {d for d, tag in deps.items() if tag in ("depend", "exec_depend")}
    modules = _imported_modules(PACKAGES[xml_path])
    unknown = sorted(m for m in modules if m not in MODULE_KEYS and m != "agrefine_ros")
    assert not unknown, f"{name} imports {unknown}: add them to MODULE_KEYS and package.xml"
    missing = sorted({MODULE_KEYS[m] for m in modules if m in MODULE_KEYS} - run_deps)
    assert not missing, f"{name}/package.xml lacks exec_depend {missing}"
