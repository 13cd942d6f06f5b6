import numpy as np

from agrefine.problem import problem_from_dict
from agrefine.refinement import Refiner, refine
from toy_models import doubling_problem


def test_doubling_map_refines_exactly_as_derived_by_hand():
    """x+ = 2x + u, inputs {-1, 0, 1}, plan [0,1] -> [1,2] -> [2,3].

    Step 1: [1,2] maps to [2+u, 4+u] (width 2 > 1): invalid, so split; [1,1.5] -> [2,3] with
    u=0 and [1.5,2] -> [3+u,4+u] = [2,3] with u=-1. Step 0: [0,1] maps to a width-2 set:
    split; [0,0.5] -> [1,2] with u=1 and [0.5,1] -> [1,2] with u=0. Refinement sequence
    [1, 0]; 3 + 6 evaluations per step (1 symbol, then 2 children, x 3 inputs).
    """
    prob = problem_from_dict(doubling_problem([[0, 1], [1, 2], [2, 3]]))
    res = refine(prob, "A")
    assert res.status == "solved" and res.reason is None
    assert res.refinement_sequence == [1, 0]
    assert res.evaluations == 18
    inputs = prob.subsystem("A").input_values[:, 0]
    step0, step1 = res.steps
    assert step1.lo[:, 0].tolist() == [1.0, 1.5] and inputs[step1.choice].tolist() == [0.0, -1.0]
    assert step0.lo[:, 0].tolist() == [0.0, 0.5] and inputs[step0.choice].tolist() == [1.0, 0.0]
    assert res.valid_symbols == {0: 2, 1: 2} and res.symbols == {0: 2, 1: 2}
    # The ordered search makes the same choices and skips inputs ruled out by monotonicity.
    ordered = refine(problem_from_dict(doubling_problem([[0, 1], [1, 2], [2, 3]], search="ordered")), "A")
    assert [p.choice.tolist() for p in ordered.steps] == [p.choice.tolist() for p in res.steps]
    assert ordered.evaluations < res.evaluations


def test_unsolvable_plan_fails_with_a_reason_at_max_depth():
    """With u = 0 only, [0,1] never reaches [2,3]: the loop stops at max_depth, status failed."""
    prob = problem_from_dict(doubling_problem([[0, 1], [2, 3]], inputs=(0.0,), max_depth=3))
    res = refine(prob, "A")
    assert res.status == "failed"
    assert "step 0" in res.reason and "max_depth 3" in res.reason
    assert res.refinement_sequence == [0, 0, 0]
    assert res.steps[0].level.max() == 3


def test_disturbance_forces_deeper_refinement():
    """With w in [0, 0.25] each symbol's image widens by 0.25: halves no longer fit, quarters do."""
    prob = problem_from_dict(doubling_problem([[0, 1], [1, 2]], inputs=np.linspace(-1, 1, 9), w=(0.0, 0.25)))
    res = refine(prob, "A")
    assert res.status == "solved"
    assert res.refinement_sequence == [0, 0]
    assert res.steps[0].size == 4 and res.valid_symbols[0] == 4


def test_repeated_cells_are_refined_independently(solved8):
    """S1's cell [28,30]^2 is σ^0, σ^1 and σ^2 of the plan; each step has its own partition."""
    s1 = next(r for r in solved8["results"] if r.name == "S1")
    cells = [tuple(map(tuple, p.cell.as_list())) for p in s1.steps]
    assert cells[0] == cells[1] == cells[2]
    sizes = [p.size for p in s1.steps[:3]]
    assert len(set(sizes)) > 1  # refined differently


def test_queue_refines_the_coarsest_candidate_first(building8):
    """Coarsest-oldest: a cell is refined for the (d+1)-th time only after every candidate got d."""
    ref = Refiner(building8, building8.subsystem("S2"))
    res = ref.run()
    counts = {}
    for k in res.refinement_sequence:
        counts[k] = counts.get(k, 0) + 1
    assert res.status == "solved"
    assert all(p.refinements == counts.get(p.k, 0) for p in res.steps)


def test_valid_sets_are_sound_targets(solved8, building8):
    """Every valid symbol's reach set (recomputed from scratch) lies in the next valid set."""
    from agrefine.boxes import BoxUnion
    from agrefine.obligations import reach_ag2
    from agrefine.obligations import make_reach

    for res in solved8["results"]:
        sub = res.subsystem
        reach = make_reach(building8, sub)
        for part in res.steps:
            v = part.valid
            if not v.any():
                continue
            lo, hi = reach(building8.plan[part.k], part.lo[v], part.hi[v], sub.input_values[part.choice[v]])
            l2, h2, empty = reach_ag2(sub, building8.plan[part.k + 1], lo, hi)
            if part.k + 1 < building8.r:
                nxt = res.steps[part.k + 1]
                target = BoxUnion(nxt.lo[nxt.valid], nxt.hi[nxt.valid])
            else:
                cell = building8.plan[-1].project(sub.modelled)
                target = BoxUnion(cell.lo[None], cell.hi[None])
            assert not empty.any() and target.contains(l2, h2).all()


def test_both_building_configs_give_the_documented_results(solved8, building8_paper):
    """building8: all solved. building8_paper: S2 (5 inputs per dimension) fails, the rest solve."""
    assert all(r.status == "solved" for r in solved8["results"])
    paper = {s.name: refine(building8_paper, s.name) for s in building8_paper.subsystems}
    assert {n: r.status for n, r in paper.items()} == {
        "S1": "solved", "S2": "failed", "S3": "solved", "S4": "solved", "S5": "solved"}
    assert "step 0" in paper["S2"].reason
