"""agrefine.control_query: what a controller applies at a state and step, asked from outside."""
from agrefine.composition import ComposedController
from agrefine.control_query import control_input


def test_the_composed_and_local_answers_are_the_runtime_controllers(solved8):
    composed = ComposedController(solved8["controllers"])
    region, _ = composed.guaranteed_region()
    x = (region.lo[0] + region.hi[0]) / 2
    answer = control_input(composed, x.tolist(), 0)
    assert answer.valid and answer.reason == "" and answer.position == 0
    assert answer.inputs == list(composed.input_names) and answer.input == composed.input(x, 0).tolist()
    s2 = composed.controllers[1]
    local = control_input(s2, x.tolist(), 0)
    assert local.valid and local.inputs == [s2.input_names[j] for j in s2.inputs]
    assert local.input == s2.input(x, 0).tolist()


def test_a_bad_request_is_answered_with_its_reason(solved8):
    composed = ComposedController(solved8["controllers"])
    n, r = len(composed.states), composed.steps
    outside = control_input(composed, [35.0] * n, 0)
    assert not outside.valid and outside.input == [] and outside.reason.startswith("outside the guaranteed region: S1")
    assert "the plan has steps 0 … " in control_input(composed, [29.0] * n, r).reason
    assert "the problem has 8 states" in control_input(composed, [29.0] * 3, 0).reason
    assert control_input(composed, [float("nan")] * n, 0).reason == "state: not finite"
    assert control_input(composed, [29.0] * n, -1).reason.startswith("step -1: not a plan step")
    assert control_input(composed, [29.0] * n, True).reason.startswith("step True: not a plan step")
