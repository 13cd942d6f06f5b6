"""Tests for agrefine_ros.cli (``agrefine node NAME``) and the command entry points."""

import importlib.metadata
import signal

from agrefine_ros.cli import available_nodes, node_main


def test_entry_points_registered():
    eps = {ep.name: ep.value for ep in importlib.metadata.entry_points(group="agrefine.commands")}
    assert eps["launch"] == "agrefine_ros.launcher.cli:launch_main"
    assert eps["topic"] == "agrefine_ros.topic_tool:topic_main"
    assert eps["node"] == "agrefine_ros.cli:node_main"
    assert eps["demo"] == "agrefine_ros.demo:demo_main"
    nodes = available_nodes()
    assert {"recorder", "subsystem", "coordinator", "simulator"} <= set(nodes)


def test_unknown_node(capsys):
    assert node_main(["nope"]) == 2
    assert "unknown node 'nope'" in capsys.readouterr().err
    assert node_main([]) == 2


def test_node_recorder_gets_ros_args(procs, tmp_path):
    rec = procs.python("-m", "agrefine_ros.cli", "recorder", "--ros-args",
                       "-r", "__node:=rec", "-p", f"rec:run_dir:={tmp_path}")
    rec.wait_for_line(rf"\[rec\]: recording into {tmp_path}/bag", 20, "err")
    rec.signal(signal.SIGTERM)
    assert rec.wait(20) == 0
    assert (tmp_path / "bag" / "metadata.yaml").is_file()


def _node_cli(*args, timeout=60):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "agrefine_ros.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_node_help_lists_parameters_types_defaults():
    """``agrefine node X --help``: every parameter with its type and default, exit 0 (issue 9 §4)."""
    import importlib
    for name in ("subsystem", "coordinator", "simulator", "recorder"):
        out = _node_cli(name, "--help")
        assert out.returncode == 0 and out.stderr == "", out.stderr
        assert out.stdout.startswith(f"usage: {name}_node [--ros-args")
        module = importlib.import_module(f"agrefine_ros.{name}_node")
        rows = {line.split()[0]: line.split()[1:3] for line in out.stdout.splitlines()
                if line.startswith("  ")}
        assert list(rows) == [p.name for p in module.PARAMETERS]
        for p in module.PARAMETERS:
            assert rows[p.name] == [p.type_name, p.default_text]
        if name != "recorder":  # the others sign or check messages (agrefine_ros.trust)
            assert rows["keystore"] == ["string", "''"]
    coordinator = _node_cli("coordinator", "--help").stdout
    assert "  plot                   bool    true  " in coordinator
    assert "  rate                   float   7200.0" in coordinator
    assert "  liveness_grace         float   10.0  " in coordinator
    out = _node_cli("simulator", "--help")
    assert "  seed " in out.stdout and " int " in out.stdout and "  rate " in out.stdout


def test_wrong_parameter_type_is_one_line_exit_2(tmp_path):
    problem = str(__import__("pathlib").Path(__file__).resolve().parents[2] / "config" / "building8.yaml")
    out = _node_cli("simulator", "--ros-args", "-p", f"problem:={problem}", "-p", "seed:=abc",
                    "-p", f"run_dir:={tmp_path}")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "simulator: error: parameter 'seed': expected int (default 0), got 'abc' (string)"]
    out = _node_cli("coordinator", "--ros-args", "-p", "timeout:=soon")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines() == [
        "coordinator: error: parameter 'timeout': expected float (default 300.0), got 'soon' (string)"]


def test_a_specification_is_refused_by_the_graph_in_one_line(tmp_path):
    """The graph runs a written plan: a problem with ``spec:`` is refused at start, exit 2, no traceback."""
    problem = str(__import__("pathlib").Path(__file__).resolve().parents[2] / "config" / "building8_spec.yaml")
    for node in ("simulator", "coordinator"):
        out = _node_cli(node, "--ros-args", "-p", f"problem:={problem}", "-p", f"run_dir:={tmp_path}")
        assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
        assert out.stderr.strip().splitlines() == [
            f"{node}: error: the problem gives a specification (spec:), not a plan: 'agrefine solve --json FILE' "
            "derives one (its \"plan\"), which a problem file can give as plan:"]
