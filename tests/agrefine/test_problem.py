import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from agrefine.problem.decomposition import Subsystem, check_decomposition
from agrefine.errors import ProblemError
from agrefine.problem import load_problem, problem_from_dict

ROOT = Path(__file__).resolve().parents[2]
RAW = yaml.safe_load((ROOT / "config" / "building8.yaml").read_text())


def variant(edit):
    d = copy.deepcopy(RAW)
    edit(d)
    return d


def test_building8_loads_with_derived_index_sets(building8):
    s4 = building8.subsystem("S4")
    assert building8.state_names(s4.modelled) == ["T2", "T4"]
    assert building8.state_names(s4.unobserved) == ["T1", "T3", "T5", "T6", "T7", "T8"]
    assert building8.input_names(s4.foreign_inputs) == ["u1", "u3", "u4", "u5", "u6", "u7", "u8"]
    assert building8.subsystem("S2").input_values.shape == (81, 2)
    assert len(building8.plan) == 5 and building8.tau == 1800


def test_hash_ignores_comments_but_not_content(tmp_path):
    text = (ROOT / "config" / "building8.yaml").read_text()
    a = tmp_path / "a.yaml"
    a.write_text("# another comment\n" + text)
    assert load_problem(a).hash == load_problem(ROOT / "config" / "building8.yaml").hash
    assert load_problem(ROOT / "config" / "building8_paper.yaml").hash != load_problem(a).hash


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(sampling_perod=3), "unknown key 'sampling_perod'"),
    (lambda d: d["reach"].update(rk4=3), "reach: unknown key 'rk4'"),
    (lambda d: d.pop("plan"), "missing required key 'plan'"),
    (lambda d: d["plan"][2].update(T3=[27, 29]), r"plan\[2\].T3: \[27, 29\] is not a cell of the grid"),
    (lambda d: d["plan"][1].update(T3=[30, 32]), r"plan\[1\].T3: \[30, 32\] is not a cell"),
    (lambda d: d["plan"][0].pop("T8"), r"plan\[0\]: missing interval for T8"),
    (lambda d: d["subsystems"][3].update(controlled=["T2", "T4"]), "state T4 is controlled by both S2 and S4"),
    (lambda d: d["subsystems"][4].update(controlled=[]), "T5 is controlled by no subsystem"),
    (lambda d: d["subsystems"][0].update(inputs=["u1"]), "input u3 is used by no subsystem"),
    (lambda d: d["subsystems"][0].update(controlled=["T1", "T9"]), "unknown state 'T9'"),
    (lambda d: d["subsystems"][0].update(controlled=["T1", "T3", "T1"]), "state 'T1' is listed twice"),
    (lambda d: d["subsystems"][4].update(name="S1"), "subsystems: name 'S1' is used twice"),
    (lambda d: d["plan"][0].update(T9=[28, 30]), r"plan\[0\]: unknown key 'T9'"),
    (lambda d: d["disturbances"].update(lower=[15, 26, 28]), "disturbances.lower: expected 4 values, got 3"),
    (lambda d: d["state_space"].update(cells=[5, 5]), "state_space.cells: expected 8 values, got 2"),
    (lambda d: d["system"].update(model="agrefine_sim.building:nope"), "has no attribute 'nope'"),
    (lambda d: d["system"].update(model="no_such_module:f"), "cannot import module 'no_such_module'"),
    (lambda d: d["system"]["params"].update(doors=[[1, 9]]), "unknown room 9"),
    (lambda d: d.update(sampling_period="soon"), "sampling_period: expected a number"),
    (lambda d: d["refinement"].update(input_order="random"), "refinement.input_order"),
])
def test_bad_problems_name_the_key(edit, message):
    with pytest.raises(ProblemError, match=message):
        problem_from_dict(variant(edit))


def test_model_returning_nan_is_reported():
    d = {"system": {"model": "toy_models:nan_model"}, "sampling_period": 1,
         "state_space": {"lower": 0, "upper": 1, "cells": 2}, "inputs": {"lower": 0, "upper": 1},
         "disturbances": {"lower": 0, "upper": 0}, "plan": [[[0, 0.5]], [[0, 0.5]]],
         "subsystems": [{"name": "A", "controlled": ["x"], "inputs": ["u"], "input_values": 2}]}
    with pytest.raises(ProblemError, match="returned NaN"):
        problem_from_dict(d)


def test_decomposition_check_names_the_index():
    subs = [Subsystem("A", [0], [1], [0], [[0.0]], 2, 2), Subsystem("B", [0], [], [1], [[0.0]], 2, 2)]
    with pytest.raises(ProblemError, match="x1 is controlled by both A and B"):
        check_decomposition(subs, ["x1", "x2"], ["u1", "u2"])


def run_cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "agrefine.cli", *args], cwd=cwd, capture_output=True, text=True)


def test_cli_reports_malformed_yaml_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nplan: [\n  - {T1: [28, 30]\n")
    out = run_cli("solve", str(bad))
    assert out.returncode == 2
    assert "malformed YAML at line" in out.stderr and "Traceback" not in out.stderr


def test_cli_reports_bad_key_with_exit_2(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(variant(lambda d: d["plan"][2].update(T3=[27, 29]))))
    out = run_cli("solve", str(f))
    assert out.returncode == 2
    assert "plan[2].T3" in out.stderr and "Traceback" not in out.stderr


def test_models_declare_units_and_state_kinds(building8):
    """Plain data of the model (issue 9 §2): the building in °C as temperatures, the robots in m, m, rad."""
    import numpy as np

    from agrefine.systems import System
    from agrefine_sim.robots import robots

    system = building8.system
    assert system.units == ["°C"] * 8 and system.state_kinds == ["temperature"] * 8
    assert system.disturbance_units == ["°C"] * 4 and system.unit == "°C" and system.units_text() == "°C"
    team = robots()
    assert team.units == ["m", "m", "rad"] * 3 and team.state_kinds == ["scalar"] * 9
    assert team.input_units == ["m/s", "rad/s"] * 3 and team.unit is None
    assert team.units_text() == "m: x1, y1, x2, y2, x3, y3; rad: th1, th2, th3"

    def model(**kw):
        return System(rhs=lambda x, u, w: x, states=["a", "b"], inputs=["u"], disturbances=["w"], **kw)

    plain = model()
    assert plain.units == ["", ""] and plain.state_kinds == ["scalar", "scalar"] and plain.unit is None
    assert plain.units_text() == "?: a, b" and model(units=["m", "s"]).units_text() == "m: a; s: b"
    with pytest.raises(ValueError, match="units: 1 given for 2 names"):
        model(units=["m"])
    with pytest.raises(ValueError, match="state b: kind 'pressure' is not one of scalar, temperature"):
        model(state_kinds=["scalar", "pressure"])
    with pytest.raises(ValueError, match="state a: a temperature is in °C, not 'K'"):
        model(units=["K", "K"], state_kinds=["temperature", "scalar"])
    assert np.all(model(units=["m", "m"]).domain[0] == -np.inf)


def test_model_capabilities_are_declared_fields(tmp_path, capsys):
    """``bind``, ``flow`` and ``restrict`` are fields of System, callables or None; the default restriction
    evaluates ``rhs`` (and ``bind``) on the chosen states; a ``restrict`` that returns anything but a
    Restriction is a one-line error of the model (``agrefine solve``: exit 2, no traceback)."""
    import numpy as np

    from agrefine.systems import Restriction, System

    def model(**kw):
        return System(rhs=lambda x, u, w: x * [1.0, 2.0] + u, states=["a", "b"], inputs=["u"], disturbances=["w"],
                      **kw)

    for name in ("bind", "flow", "restrict", "plot"):
        with pytest.raises(ValueError, match=f"system {name}: expected a callable or None, got int"):
            model(**{name: 3})
    x, u, w = np.array([[1.0, 3.0], [2.0, 5.0]]), np.array([[0.5], [0.25]]), np.zeros((2, 1))
    plain = model().restricted([1])
    assert isinstance(plain, Restriction) and plain.deps.tolist() == [0, 1] and plain.bind is None
    assert plain.flow is None and plain.rhs(x, u, w).tolist() == [[6.5], [10.25]]
    held = model(bind=lambda u, w: lambda x: x * [1.0, 2.0] + u).restricted([1])
    assert held.bind(u, w)(x).tolist() == [[6.5], [10.25]]
    problem = tmp_path / "p.yaml"
    problem.write_text(yaml.safe_dump({
        "system": {"model": "toy_models:decay_restricting_to_a_tuple"}, "sampling_period": 0.5,
        "state_space": {"lower": -1, "upper": 1, "cells": 2}, "inputs": {"lower": -1, "upper": 1},
        "disturbances": {"lower": 0, "upper": 0}, "plan": [[[-1, 0]], [[-1, 0]]],
        "subsystems": [{"name": "A", "controlled": ["x"], "inputs": ["u"], "input_values": 3}],
        "reach": {"operator": "tube"}}))
    from agrefine.cli import main

    assert main(["solve", str(problem), "--quiet"]) == 2  # in process: toy_models is on this test's path
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "agrefine: error: system.model: restrict returned tuple, not agrefine.systems.Restriction")
