import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def agrefine(*args):
    return subprocess.run([sys.executable, "-m", "agrefine.cli", *args], cwd=ROOT, capture_output=True, text=True)


def test_solve_writes_json_controllers_and_plots_then_certify_and_simulate(tmp_path):
    out = agrefine("solve", "config/building8.yaml", "--json", str(tmp_path / "s.json"),
                   "--controllers", str(tmp_path / "c"), "--plots", str(tmp_path / "p"))
    assert out.returncode == 0, out.stderr
    assert "refine plan step" in out.stderr  # progress is shown
    assert "guaranteed region" in out.stdout and "S5" in out.stdout
    doc = json.loads((tmp_path / "s.json").read_text())
    assert {"subsystems", "total_evaluations", "seconds", "guaranteed_region"} <= set(doc)
    sub = doc["subsystems"][0]
    assert {"name", "status", "reason", "refinement_sequence", "evaluations", "valid_symbols", "symbols",
            "seconds"} <= set(sub)
    assert doc["total_evaluations"] == sum(s["evaluations"] for s in doc["subsystems"])
    assert doc["guaranteed_region"]["volume_fraction"] > 0 and doc["guaranteed_region"]["boxes"]
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == [f"S{i}.json" for i in range(1, 6)]
    assert all((tmp_path / "p" / f"partition_S{i}.png").stat().st_size > 1000 for i in range(1, 6))

    cert = agrefine("certify", "config/building8.yaml", "--controllers", str(tmp_path / "c"))
    assert cert.returncode == 0 and "all controller entries certified" in cert.stdout

    sim = agrefine("simulate", "config/building8.yaml", "--runs", "50", "--seed", "3", "--controllers",
                   str(tmp_path / "c"), "--json", str(tmp_path / "sim.json"), "--plots", str(tmp_path / "p"))
    assert sim.returncode == 0, sim.stdout + sim.stderr
    res = json.loads((tmp_path / "sim.json").read_text())
    assert res["runs"] == 50 and res["violations"] == 0
    assert set(res["violations_per_step"]) == {"0", "1", "2", "3", "4"}
    assert (tmp_path / "p" / "closed_loop.png").stat().st_size > 1000
    assert "worst margin °C " in sim.stdout and "°  " not in sim.stdout  # issue 9 §5


def test_solve_paper_config_exits_1_with_a_reason(tmp_path):
    out = agrefine("solve", "config/building8_paper.yaml", "--json", str(tmp_path / "s.json"), "--quiet")
    assert out.returncode == 1
    doc = json.loads((tmp_path / "s.json").read_text())
    s2 = next(s for s in doc["subsystems"] if s["name"] == "S2")
    assert s2["status"] == "failed" and "step 0" in s2["reason"]
    assert doc["guaranteed_region"] is None and "S2" in doc["composition_error"]


def test_certify_exits_nonzero_on_a_tampered_file(tmp_path):
    assert agrefine("solve", "config/building8.yaml", "--controllers", str(tmp_path), "--quiet").returncode == 0
    doc = json.loads((tmp_path / "S1.json").read_text())
    for step in doc["steps"]:
        for s in step["symbols"]:
            if s["input"] is not None:
                s["input"] = [0.0, 0.0]
    (tmp_path / "S1.json").write_text(json.dumps(doc))
    out = agrefine("certify", "config/building8.yaml", "--controllers", str(tmp_path))
    assert out.returncode == 1 and "S1" in out.stdout and "NOT certified" in out.stdout


def test_missing_controller_file_is_a_user_error(tmp_path):
    out = agrefine("certify", "config/building8.yaml", "--controllers", str(tmp_path))
    assert out.returncode == 2 and "cannot read controller file" in out.stderr


def test_solve_profile_splits_the_time():
    out = agrefine("solve", "config/building8.yaml", "--quiet", "--profile")
    assert out.returncode == 0
    line = next(l for l in out.stdout.splitlines() if l.startswith("where the time went"))
    assert "reach" in line and "containment" in line and "bookkeeping" in line


def test_commands_of_a_missing_package_are_a_one_line_user_error(monkeypatch, capsys):
    from agrefine import cli

    monkeypatch.setattr(cli, "_plugins", dict)  # neither agrefine_ros nor agrefine_sim installed
    for command, dist in [("launch", "agrefine_ros"), ("node", "agrefine_ros"), ("topic", "agrefine_ros"),
                          ("demo", "agrefine_ros"), ("generate", "agrefine_sim")]:
        assert cli.main([command, "x"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"'{command}' comes with the {dist} package" in err, err


def test_a_ros_command_without_rclpy_is_a_one_line_user_error(monkeypatch, capsys):
    from agrefine import cli

    class EntryPoint:
        value = "agrefine_ros.topic_tool:topic_main"

        def __init__(self, missing):
            self.missing = missing

        def load(self):
            def command(argv):
                raise ModuleNotFoundError(f"No module named {self.missing!r}", name=self.missing)
            return command

    monkeypatch.setattr(cli, "_plugins", lambda: {"topic": EntryPoint("rclpy")})
    assert cli.main(["topic", "list"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'topic' needs rclpy" in err, err
    monkeypatch.setattr(cli, "_plugins", lambda: {"topic": EntryPoint("numpy_typo")})
    with pytest.raises(ModuleNotFoundError):  # any other missing module is a bug, not hidden
        cli.main(["topic", "list"])


def test_simulate_reports_the_closed_loop_cost(tmp_path):
    sim = agrefine("simulate", "config/building8.yaml", "--runs", "20", "--seed", "1",
                   "--json", str(tmp_path / "s.json"))
    assert sim.returncode == 0, sim.stdout + sim.stderr
    assert "closed-loop cost" in sim.stdout and "controller.choice: first" in sim.stdout
    cost = json.loads((tmp_path / "s.json").read_text())["cost"]
    assert len(cost["per_run"]) == 20 and all(c > 0 for c in cost["per_run"])
    assert abs(sum(cost["per_run"]) - cost["total"]) < 1e-9


def test_simulate_labels_margins_with_the_models_units(tmp_path):
    """The robots' states are in m and rad (issue 9 §4): no °C, the units per state instead."""
    sim = agrefine("simulate", "config/robots3.yaml", "--runs", "8", "--seed", "0")
    assert sim.returncode == 0, sim.stdout + sim.stderr
    assert "°C" not in sim.stdout
    row = next(line for line in sim.stdout.splitlines() if line.startswith("worst margin"))
    assert row.startswith("worst margin *  ") and len(row.split()) == 3 + 4  # steps 0..3
    assert "* margins in model units (m: x1, y1, x2, y2, x3, y3; rad: th1, th2, th3)" in sim.stdout
