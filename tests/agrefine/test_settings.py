"""Typed reach/refinement settings: defaults in one place, values checked, registries matching the names."""
import copy
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from toy_models import doubling_problem

from agrefine.errors import ProblemError
from agrefine.obligations import FORMS
from agrefine.problem import problem_from_dict
from agrefine.problem.settings import AG1_OPERATORS, INPUT_SEARCHES, REACH_METHODS, ReachSettings, RefinementSettings
from agrefine.reach import METHODS
from agrefine.search import SEARCHES

ROOT = Path(__file__).resolve().parents[2]
RAW = yaml.safe_load((ROOT / "config" / "building8.yaml").read_text())


def test_missing_sections_take_the_defaults():
    raw = doubling_problem([[0, 1], [1, 2]])
    del raw["reach"], raw["refinement"]
    prob = problem_from_dict(raw)
    assert prob.reach == ReachSettings() and prob.refinement == RefinementSettings()
    assert (prob.reach.rk4_steps, prob.reach.margin, prob.refinement.max_depth) == (10, 1e-5, 4)


def test_file_values_are_typed_attributes(building8):
    assert building8.reach.method == "monotone" and building8.reach.rk4_steps == 10
    assert building8.refinement.input_search == "guided" and building8.refinement.split == 2
    with pytest.raises(dataclasses.FrozenInstanceError):
        building8.refinement.max_depth = 5


def test_replace_checks_the_new_value():
    assert dataclasses.replace(RefinementSettings(), input_search="ordered").input_search == "ordered"
    with pytest.raises(ProblemError, match="refinement.input_search: must be one of exhaustive, ordered, guided"):
        dataclasses.replace(RefinementSettings(), input_search="random")
    with pytest.raises(ProblemError, match="reach.rk4_steps: must be a positive integer"):
        dataclasses.replace(ReachSettings(), rk4_steps=0)


@pytest.mark.parametrize("section, edit, message", [
    ("reach", {"operator": "fast"}, "reach.operator: must be 'exact' or 'tube', not 'fast'"),
    ("reach", {"method": "growth"},
     "reach.method: must be auto or one of linear, monotone, mixed_monotone, growth_bound, "
                                   "not 'growth'"),
    ("reach", {"rk4_steps": 2.5}, "reach.rk4_steps: must be a positive integer"),
    ("reach", {"margin": -1}, "reach.margin: must be a non-negative number"),
    ("reach", {"sign_check_samples": 0}, "reach.sign_check_samples: must be 'auto' or a positive integer"),
    ("reach", {"signs": "guess"}, "reach.signs: expected 'model', 'auto' or a mapping"),
    ("reach", {"signs": {"rooms": [1]}}, "reach.signs: unknown key 'rooms'"),
    ("reach", {"signs": {"states": [1, 1]}}, "reach.signs.states: expected 8 values, got 2"),
    ("reach", {"signs": {"inputs": 2}}, r"reach.signs.inputs: entries must be \+1 or -1"),
    ("refinement", {"max_depth": -1}, "refinement.max_depth: must be an integer ≥ 0"),
    ("refinement", {"split": True}, "refinement.split: must be an integer ≥ 2"),
    ("refinement", {"queue": "lifo"}, "refinement.queue: must be 'coarsest-oldest' or 'fifo', not 'lifo'"),
    ("refinement", {"depth": 3}, "refinement: unknown key 'depth'"),
])
def test_bad_settings_name_the_key(section, edit, message):
    raw = copy.deepcopy(RAW)
    raw[section].update(edit)
    with pytest.raises(ProblemError, match=message):
        problem_from_dict(raw)


def test_registries_implement_exactly_the_names_the_loader_accepts():
    assert tuple(METHODS) == REACH_METHODS
    assert tuple(FORMS) == AG1_OPERATORS
    assert tuple(SEARCHES) == INPUT_SEARCHES


def test_the_loader_imports_no_reach_operator_nor_input_search():
    code = ("import sys, agrefine.problem; print(sorted(m for m in sys.modules if m in "
            "('agrefine.reach', 'agrefine.obligations', 'agrefine.search', 'agrefine.refinement')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"



def test_model_checks_rerun_when_the_reach_settings_change():
    from agrefine.reach.checks import check_model

    prob = problem_from_dict(copy.deepcopy(RAW))
    signs = check_model(prob)
    assert check_model(prob) is signs  # once per problem and settings
    prob.reach = dataclasses.replace(prob.reach, rk4_steps=1)
    with pytest.raises(ProblemError, match="rk4_steps 1 is too few"):
        check_model(prob)
