"""The shape issue 7 asks for, checked on the source tree (one home per concept)."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "ros2_pkgs" / "agrefine" / "agrefine"
WIRE_TOPICS = CORE / "wire" / "topics.py"
SOURCES = sorted(p for d in ("ros2_pkgs", "sim") for p in (ROOT / d).rglob("*.py") if "egg-info" not in str(p))


def test_topic_names_are_spelled_only_in_the_wire_module():
    # Absolute and relative names (the wire's are relative); not the problem file's format tag.
    literal = re.compile(r"""["'](/?(building|plant)/|/?agrefine/(?!problem-\d))""")
    files = SOURCES + sorted((ROOT / "tests").rglob("*.py"))
    offenders = [str(p.relative_to(ROOT)) for p in files
                 if p not in (WIRE_TOPICS, ROOT / "tests" / "agrefine" / "test_wire.py", Path(__file__))
                 and literal.search(p.read_text())]
    assert len(files) > 50 and offenders == []


def test_the_core_and_the_plant_models_import_no_ros():
    ros = re.compile(r"^\s*(from|import)\s+(rclpy|std_msgs|rosgraph_msgs|diagnostic_msgs|sensor_msgs|agrefine_ros)\b",
                     re.M)
    files = [p for p in SOURCES if CORE in p.parents or (ROOT / "sim") in p.parents]
    assert len(files) > 20
    assert [str(p.relative_to(ROOT)) for p in files if ros.search(p.read_text())] == []


def test_the_coordinator_node_is_thin():
    coordinator = ROOT / "ros2_pkgs" / "agrefine_ros" / "agrefine_ros" / "coordinator_node.py"
    assert len(coordinator.read_text().splitlines()) < 250
