"""The pruned input searches decide exactly like the exhaustive one (valid sets, refinements)."""
import copy
from pathlib import Path

import pytest
import yaml

from agrefine.problem import problem_from_dict
from agrefine.refinement import refine

ROOT = Path(__file__).resolve().parents[2]


def run(config, mode):
    raw = yaml.safe_load((ROOT / "config" / config).read_text())
    raw = copy.deepcopy(raw)
    raw["refinement"]["input_search"] = mode
    prob = problem_from_dict(raw)
    return [refine(prob, s.name) for s in prob.subsystems]


def decisions(results):
    return [(r.status, r.refinement_sequence,
             [(p.lo.tolist(), p.hi.tolist(), p.valid.tolist()) for p in r.steps]) for r in results]


@pytest.mark.parametrize("config", ["building8.yaml", "building8_paper.yaml"])
def test_searches_give_identical_valid_sets_and_refinements(config):
    ref = run(config, "exhaustive")
    ordered = run(config, "ordered")
    guided = run(config, "guided")
    aimed = run(config, "aimed")
    assert decisions(ordered) == decisions(ref)
    assert decisions(guided) == decisions(ref)
    assert decisions(aimed) == decisions(ref)
    # 'ordered' also keeps the choice: the first valid input in the configured order.
    assert [[p.choice.tolist() for p in r.steps] for r in ordered] == [[p.choice.tolist() for p in r.steps] for r in ref]
    evaluations = [sum(r.evaluations for r in res) for res in (aimed, guided, ordered, ref)]
    assert evaluations == sorted(set(evaluations))  # aimed < guided < ordered < exhaustive


def test_aimed_search_on_building8_with_the_papers_split(building8):
    """The same valid sets as the paper's run (495 evaluations with 'guided') in at most 300
    evaluations; every choice certified."""
    import dataclasses

    from agrefine.certify import certify_controller
    from agrefine.solve import solve_problem

    prob = dataclasses.replace(building8, refinement=dataclasses.replace(building8.refinement, input_search="aimed"))
    out = solve_problem(prob)
    assert sum(r.evaluations for r in out["results"]) <= 300
    assert out["guaranteed_region"]["count"] == 32
    for ctrl in out["controllers"]:
        cert = certify_controller(prob, ctrl)
        assert cert.ok and cert.checked > 0


def test_guided_choices_are_valid(solved8):
    """Whatever input 'guided' picks is valid (certify re-checks it independently)."""
    from agrefine.certify import certify_controller

    problem = solved8["results"][0].problem
    assert problem.refinement.input_search == "guided"
    for ctrl in solved8["controllers"]:
        assert certify_controller(problem, ctrl).ok
