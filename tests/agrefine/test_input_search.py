"""The pruned input searches decide exactly like the exhaustive one (valid sets, refinements)."""
import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from agrefine.search.guided import centre_rule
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
    choices = [[p.choice.tolist() for p in r.steps] for r in ordered]
    assert choices == [[p.choice.tolist() for p in r.steps] for r in ref]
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


def _lattice(rng, m, nu):
    """m inputs in [0, 1]^nu: a scaled grid with repeats (exact ties) or random values of mixed magnitude."""
    if rng.random() < 0.5:
        grid = np.linspace(0.0, 1.0, int(rng.integers(2, 10)))
        return grid[rng.integers(0, grid.size, size=(m, nu))]
    return rng.random((m, nu)) * 10.0 ** rng.integers(-3, 1, size=(m, nu))


def _context(alive):
    """A ``_pairs.Context`` whose ``alive`` is ``alive`` (what the centre rule reads; the rest minimal)."""
    _pairs = pytest.importorskip("agrefine.search._pairs")
    t, m = alive.shape
    z, ids = np.zeros((t, 1)), np.arange(t, dtype=np.int64)
    return _pairs.Context(alive=alive, known_valid=np.zeros((t, m), bool), evaluated=np.zeros((t, m), bool), ids=ids,
                          z_up=z, z_low=z, sorted_ids=ids, order=ids, modelled=np.zeros(1, np.int64),
                          observed=np.zeros(1, bool), clip_lo=np.zeros(1), clip_hi=np.zeros(1),
                          thresholds=np.zeros(4), kinds=np.arange(4, dtype=np.int64)[:, None],
                          zrows=np.zeros((4, t, 1)),
                          su2=np.zeros((2, m, 1)), coords=None, ints=None, sat=None, prune=False)


def _sequential_centre_rule(alive, unit):
    """The centre rule with every sum taken in order (not numpy's): what the test must tell apart."""
    picks = []
    for row in alive:
        live = unit[row]
        centre = [sum_seq(live[:, k]) / max(len(live), 1) for k in range(unit.shape[1])]
        dist = [sum_seq((x - c) * (x - c) for x, c in zip(u, centre)) if a else np.inf for u, a in zip(unit, row)]
        picks.append(int(np.argmin(dist)))
    return picks


def _tie_prone(rng):
    """``(alive (1, m), unit (m, nu))`` whose survivors sit symmetrically on a scaled uniform lattice (width 1),
    or a lattice of 8-10 components: the nearest survivor to their centre is a tie that the last bits of
    the sums decide."""
    nu = int(rng.choice([1, 1, 8, 9, 10]))
    if nu == 1:
        m = int(rng.integers(8, 40))
        unit = np.linspace(0, 1, m)[:, None] * rng.choice([1.0, 0.7, 0.3])
        half = rng.random((1, (m + 1) // 2)) < 0.6
        alive = np.concatenate([half, half[:, ::-1][:, m % 2:]], axis=1)
    else:
        m = int(rng.integers(2, 12))
        unit, alive = rng.choice(np.linspace(0, 1, 7), size=(m, nu)), rng.random((1, m)) < 0.7
    alive[0, 0] = alive[0, -1] = True
    return alive, unit


def test_compiled_centre_rule_picks_what_numpys_picks():
    """``_pairs.centre`` against :func:`centre_rule` (numpy) on 4 000 random lattices and survivor sets (input
    widths 1-10, 1-300 inputs, some 1 000-5 000 of width 1: numpy's pairwise sums split in halves; ties on
    scaled grids; rows with no survivor: pick 0) and 2 000 tie-prone ones: the same pick every time. The
    cases are sensitive: a centre rule summing in order picks otherwise in some 90 of the tie-prone ones
    (numpy sums width 1 and distances of width 8 on pairwise)."""
    _pairs = pytest.importorskip("agrefine.search._pairs")
    rng = np.random.default_rng(7)
    for trial in range(4000):
        nu = 1 if trial % 500 == 0 else int(rng.integers(1, 11))
        m = int(rng.integers(1000, 5000)) if trial % 500 == 0 else int(rng.choice([rng.integers(1, 40),
                                                                                    rng.integers(1, 300)]))
        s = int(rng.integers(1, 5))
        unit = np.ascontiguousarray(_lattice(rng, m, nu))
        alive = rng.random((s, m)) < rng.random()
        if rng.random() < 0.9:
            alive[:, int(rng.integers(0, m))] |= ~alive.any(axis=1)
        rows = rng.permutation(s)[:int(rng.integers(1, s + 1))].astype(np.int64)
        got = np.full(rows.size, -1, np.int64)
        _pairs.centre(_context(alive), rows, unit, got)
        assert got.tolist() == centre_rule(alive[rows], unit).tolist(), (trial, m, nu)
    differ = 0
    for _ in range(2000):
        alive, unit = _tie_prone(rng)
        got, want = np.full(1, -1, np.int64), centre_rule(alive, unit).tolist()
        _pairs.centre(_context(alive), np.zeros(1, np.int64), unit, got)
        assert got.tolist() == want
        differ += _sequential_centre_rule(alive, unit) != want
    assert differ > 30, differ
    none = np.zeros((1, 2), bool)
    got = np.full(1, -1, np.int64)
    _pairs.centre(_context(none), np.zeros(1, np.int64), np.array([[0.0], [1.0]]), got)
    assert got.tolist() == [0] == centre_rule(none, np.array([[0.0], [1.0]])).tolist()


def sum_seq(values):
    """Left-to-right float sum from 0.0."""
    acc = 0.0
    for v in values:
        acc += v
    return acc
