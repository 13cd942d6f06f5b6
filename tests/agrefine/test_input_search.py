"""The pruned input searches decide exactly like the exhaustive one (valid sets, refinements)."""
import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from agrefine.search.guided import _centre_pick, lstsq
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


def _numpy_centre_rule(alive, unit):
    """The guided search's centre rule as numpy computes it (the reference of _centre_pick)."""
    with np.errstate(invalid="ignore"):  # a row with no survivor: NaN centre, every distance inf
        centre = (alive[:, :, None] * unit[None]).sum(axis=1) / alive.sum(axis=1)[:, None]
    dist = np.where(alive, ((unit[None] - centre[:, None, :]) ** 2).sum(axis=2), np.inf)
    return dist.argmin(axis=1)


def _lattice(rng, m, nu):
    """m inputs in [0, 1]^nu: a scaled grid with repeats (exact ties) or random values of mixed magnitude."""
    if rng.random() < 0.5:
        grid = np.linspace(0.0, 1.0, int(rng.integers(2, 10)))
        return grid[rng.integers(0, grid.size, size=(m, nu))]
    return rng.random((m, nu)) * 10.0 ** rng.integers(-3, 1, size=(m, nu))


def test_centre_pick_is_numpys_centre_rule_bit_for_bit():
    """Where _guess uses the plain-Python centre rule (nu > 1, or fewer than 8 inputs) it picks what
    numpy's rule picks, and its sums are numpy's bits; the check is sensitive: a pairwise sum (numpy's
    order for nu == 1 from 8 inputs on) differs from the sequential one in many of these cases."""
    rng = np.random.default_rng(7)
    for _ in range(3000):
        nu = int(rng.integers(1, 4))
        m = int(rng.integers(1, 8)) if nu == 1 else int(rng.integers(1, 100))
        s = int(rng.integers(1, 5))
        unit = _lattice(rng, m, nu)
        alive = rng.random((s, m)) < rng.random()
        alive[:, int(rng.integers(0, m))] |= ~alive.any(axis=1)
        units = [tuple(u) for u in unit.tolist()]
        assert [_centre_pick(row, units) for row in alive.tolist()] == _numpy_centre_rule(alive, unit).tolist()
        # the sums themselves: numpy's centre and distances, element by element
        centre = (alive[:, :, None] * unit[None]).sum(axis=1) / alive.sum(axis=1)[:, None]
        dist = ((unit[None] - centre[:, None, :]) ** 2).sum(axis=2)
        for i, row in enumerate(alive.tolist()):
            live = [u for u, a in zip(units, row) if a]
            mine = [sum_seq(u[k] for u in live) / len(live) for k in range(nu)]
            assert mine == centre[i].tolist()
            assert [sum_seq((x - c) * (x - c) for x, c in zip(u, mine)) for u in units] == dist[i].tolist()
    assert _centre_pick([False, False], [(0.0,), (1.0,)]) == 0 == _numpy_centre_rule(
        np.zeros((1, 2), bool), np.array([[0.0], [1.0]]))[0]
    pairwise = 0
    for _ in range(200):  # the sensitivity: numpy's nu == 1 sums of >= 8 inputs are not sequential
        unit = rng.random((int(rng.integers(8, 100)), 1))
        alive = rng.random((1, unit.shape[0])) < 0.7
        alive[0, 0] = True
        centre = (alive[:, :, None] * unit[None]).sum(axis=1)[0, 0]
        pairwise += centre != sum_seq(u for u, a in zip(unit[:, 0].tolist(), alive[0].tolist()) if a)
    assert pairwise > 50


def test_centre_pick_is_used_only_where_numpy_sums_in_its_order():
    """_guess takes the plain-Python centre rule only for shapes where it is numpy's rule bit for bit
    (every input count up to 40, widths 1-10); and the guard matters: from width 8 on, numpy sums a
    distance pairwise and picks otherwise in some of these cases."""
    from agrefine.search.guided import _sequential

    rng = np.random.default_rng(11)
    differ = 0
    for nu in range(1, 11):
        for m in range(1, 41):
            for _ in range(6):
                unit = rng.random((m, nu)) if nu > 2 else _lattice(rng, m, nu)
                alive = rng.random((3, m)) < 0.8
                alive[:, 0] = True
                units = [tuple(u) for u in unit.tolist()]
                same = [_centre_pick(row, units) for row in alive.tolist()] == _numpy_centre_rule(alive, unit).tolist()
                assert same or not _sequential(m, nu), (m, nu)
                if nu >= 8:
                    centre = (alive[:, :, None] * unit[None]).sum(axis=1) / alive.sum(axis=1)[:, None]
                    dist = ((unit[None] - centre[:, None, :]) ** 2).sum(axis=2)
                    seq = [[sum_seq((x - c) * (x - c) for x, c in zip(u, centre[i].tolist())) for u in units]
                           for i in range(3)]
                    differ += seq != dist.tolist()
    assert differ > 20  # pairwise distances from width 8 on: the guard is needed


def sum_seq(values):
    """Left-to-right float sum from 0.0."""
    acc = 0.0
    for v in values:
        acc += v
    return acc


def test_lstsq_is_numpys_bit_for_bit():
    rng = np.random.default_rng(3)
    for _ in range(500):
        e, n, k = int(rng.integers(1, 90)), int(rng.integers(1, 12)), int(rng.integers(1, 9))
        x = rng.normal(size=(e, n)) * 10.0 ** rng.integers(-3, 4)
        if rng.random() < 0.3:  # rank deficient: a repeated column (gelsd's rcond cut)
            x[:, -1] = x[:, 0]
        y = rng.normal(size=(e, k))
        ref = np.linalg.lstsq(x, y, rcond=None)[0]
        got = lstsq(x, y)
        assert got.shape == ref.shape and got.tobytes() == ref.tobytes()
    with pytest.raises(np.linalg.LinAlgError):
        lstsq(np.full((4, 2), np.nan), np.ones((4, 1)))
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.lstsq(np.full((4, 2), np.nan), np.ones((4, 1)), rcond=None)
