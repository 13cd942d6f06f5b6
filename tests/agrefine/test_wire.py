"""The wire format (agrefine.wire): topic names, QoS specs, every document's encoder and decoder."""
import json

import numpy as np
import pytest

from agrefine import wire
from agrefine.controller import LocalController
from agrefine.errors import ControllerFileError
from agrefine.plan_monitor import PlanMonitor, PlanVerdict


def test_topic_names_and_qos():
    # Relative names: resolved in the node's namespace (issue 9); /clock stays absolute.
    assert wire.controller_topic("S3") == "agrefine/S3/controller"
    assert wire.valid_sets_topic("S3") == "agrefine/S3/valid_sets"
    assert wire.progress_topic("S3") == "agrefine/S3/progress"
    assert wire.STATE_TOPIC == "plant/state" and wire.INPUT_TOPIC == "plant/input"
    assert wire.COMPOSED_TOPIC == "agrefine/coordinator/composed"
    assert wire.VERDICT_TOPIC == "agrefine/coordinator/verdict"
    assert wire.SIGNED_STATE_TOPIC == "plant/state/signed"
    assert wire.SIGNED_INPUT_TOPIC == "plant/input/signed"
    assert wire.LAYOUT_TOPIC == "plant/layout" and wire.LAYOUT_QOS == wire.QosSpec(True, True, 1)
    assert wire.DIAGNOSTICS_TOPIC == "diagnostics" and wire.CLOCK_TOPIC == "/clock"
    assert wire.resolve(wire.STATE_TOPIC) == "/plant/state"
    assert wire.resolve(wire.controller_topic("S3")) == "/agrefine/S3/controller"
    assert wire.resolve(wire.STATE_TOPIC, "/west") == "/west/plant/state"
    assert wire.resolve(wire.SIGNED_INPUT_TOPIC, "/west") == "/west/plant/input/signed"
    assert wire.resolve(wire.CLOCK_TOPIC, "/west") == "/clock"
    assert wire.state_topic("T3") == "plant/T3" and wire.state_topic("th2") == "plant/th2"
    assert wire.applied_input_topic("u3") == "plant/applied_input/u3"
    for reserved in wire.RESERVED_STATE_NAMES:  # plant/state, plant/input, ... are other topics
        with pytest.raises(ValueError, match=f"may not be named '{reserved}'"):
            wire.state_topic(reserved)
    assert wire.MARGIN_TOPIC == "agrefine/coordinator/margin"
    assert wire.PLOT_QOS == wire.QosSpec(True, True, 20)
    assert set(wire.LOOP_TOPICS) == {wire.STATE_TOPIC, wire.INPUT_TOPIC, wire.SIGNED_STATE_TOPIC,
                                     wire.SIGNED_INPUT_TOPIC, wire.VERDICT_TOPIC, wire.COMPOSED_TOPIC}
    latched = wire.QosSpec(reliable=True, transient_local=True, depth=1)
    for spec in (wire.STATE_QOS, wire.INPUT_QOS, wire.CONTROLLER_QOS, wire.VALID_SETS_QOS, wire.COMPOSED_QOS):
        assert spec == latched
    assert wire.VERDICT_QOS == wire.QosSpec(True, True, 20)
    assert wire.PROGRESS_QOS == wire.QosSpec(True, False, 100)
    assert wire.DIAGNOSTICS_QOS == wire.QosSpec(True, False, 10)
    assert wire.CLOCK_QOS == wire.QosSpec(True, False, 1)  # matches best-effort and reliable readers
    assert wire.COORDINATOR_CONTROL_SERVICE == "agrefine/coordinator/control_input"
    assert wire.control_input_service("S2") == "agrefine/S2/control_input"
    assert wire.subsystem_status_service("S2") == "agrefine/S2/status"
    assert wire.status_name("S1") == "agrefine/S1" and wire.status_name("S3") == "agrefine/S3"
    assert wire.COORDINATOR_STATUS == wire.status_name("coordinator")


def test_topic_names_are_plant_neutral():
    """No topic of the graph names a plant (issue 11): both plants run the same node programs."""
    import inspect

    source = inspect.getsource(wire.topics)
    assert "building" not in source.lower() and "temperature" not in source.lower()
    names = [getattr(wire, n) for n in wire.topics.__all__ if n.endswith("_TOPIC")]
    names += [wire.state_topic("x1"), wire.applied_input_topic("v1"), wire.controller_topic("R1")]
    assert all(name.split("/")[0] in ("plant", "agrefine", "diagnostics", "") for name in names), names


def _layout(system, problem_hash="h" * 64):
    return wire.layout_document(problem_hash, system)


def test_layout_document_round_trip_with_the_models_units():
    from agrefine_sim.building import building
    from agrefine_sim.robots import robots

    team = robots()
    doc = _layout(team)
    assert tuple(doc) == wire.LAYOUT_KEYS and doc["schema"] == wire.LAYOUT_SCHEMA
    layout = wire.decode_layout(wire.dumps(doc), team.states, team.inputs)
    assert layout.state_names == ["t", "k", *team.states] and layout.input_names == ["k", *team.inputs]
    assert layout.state_units == ["s", ""] + ["m", "m", "rad"] * 3
    assert layout.input_units == [""] + ["m/s", "rad/s"] * 3
    assert layout.states[2] == {"name": "th1", "unit": "rad", "kind": "scalar", "topic": "plant/th1"}
    # The model's declared robots (System.params poses, commands): one namespace per robot.
    assert layout.poses == [wire.Pose(f"robot{r}", f"x{r}", f"y{r}", f"th{r}", "map", f"robot{r}/pose")
                            for r in "123"]
    assert layout.commands == [wire.Command(f"robot{r}", f"v{r}", f"om{r}", f"robot{r}/base_link",
                                            f"robot{r}/cmd_vel") for r in "123"]
    assert doc["poses"][0] == {"name": "robot1", "x": "x1", "y": "y1", "theta": "th1", "frame": "map",
                               "topic": "robot1/pose"}
    assert layout.problem_hash == "h" * 64
    rooms = building(rooms=["1", "2"], doors=[["1", "2"]], walls=[], exterior_walls={})
    text = wire.dumps(_layout(rooms))
    layout = wire.decode_layout(text)
    assert layout.states[1] == {"name": "T2", "unit": "°C", "kind": "temperature", "topic": "plant/T2"}
    assert layout.poses == [] and layout.commands == []  # the building has no robots
    assert wire.decode_layout(json.loads(text)) == layout  # an already parsed object decodes the same


def _bad(doc, path, value):
    """``doc`` with the value at key path ``path`` replaced (deep copy)."""
    doc = json.loads(json.dumps(doc))
    *head, last = path
    target = doc
    for key in head:
        target = target[key]
    target[last] = value
    return doc


@pytest.mark.parametrize("path, value, match", [
    (("schema",), "agrefine.plant_layout/1", "not an agrefine.plant_layout/2 document"),
    (("poses",), {}, "poses: expected a list"),
    (("poses", 0, "x"), "v1", "x 'v1' is not one of the model's states"),
    (("poses", 0, "y"), "x1", "x1 is declared twice"),
    (("poses", 0, "theta"), "y1", "y1 is declared twice"),
    (("poses", 0, "topic"), "plant/x1", "frame or topic is not the one"),
    (("poses", 0, "frame"), "a frame", "frame 'a frame' is not a frame id"),
    (("poses", 0, "name"), "plant", "robot 'plant' is not a ROS name"),
    (("commands", 0, "angular"), "v1", "v1 is declared twice"),
    (("commands", 0, "linear"), "x1", "linear 'x1' is not one of the model's inputs"),
    (("commands", 0, "name"), "robot9", "commands robot9: no pose declared"),
    (("commands", 0, "frame"), "map", "frame or topic is not the one"),
    (("commands", 0, "extra"), 1, "commands\\[0\\]: expected an object with keys name, linear"),
    (("extra",), 1, "expected an object with keys schema, problem_hash"),
    (("state", "dim"), "t,k,x1,y1,th1", "dim is 't,k,x1,y1,th1', not 'states'"),
    (("input", "dim"), "states", "not 'inputs'"),
    (("state", "names"), ["k", "t", "x1", "y1", "th1"], "must start with t, k"),
    (("state", "names"), ["t", "k", "x1", "x1", "th1"], "be distinct"),
    (("state", "units"), ["s", ""], "expected a list of 5 strings, got 2"),
    (("state", "units"), ["s", "", "m", 1, "rad"], "1 is not a string"),
    (("state", "names"), ["t", "k", "x1", "y1", "x" * 200], "at most 128 characters"),
    (("states",), [], "one entry per state"),
    (("states", 0, "kind"), "pose", "kind 'pose'"),
    (("states", 0, "topic"), "building/temperature/x1", "not plant/x1"),
    (("states", 0, "unit"), "cm", "name and unit differ"),
    (("problem_hash",), None, "problem_hash: not a string"),
])
def test_layout_decoder_refuses_malformed_documents(path, value, match):
    from agrefine.errors import MessageFormatError
    from agrefine_sim.robots import robots

    team = robots(names=("1",), neighbours={"1": []})
    with pytest.raises(MessageFormatError, match=match):
        wire.decode_layout(wire.dumps(_bad(_layout(team), path, value)))


@pytest.mark.parametrize("poses, commands, match", [
    ([], {}, "poses: expected a mapping robot"),
    ({"1": {"x": "x1", "y": "y1", "theta": "th1"}}, {}, "poses: robot '1' is not a ROS name"),
    ({"r": {"x": "x1", "y": "y1"}}, {}, "poses r: expected keys x, y, theta \\(optional frame\\)"),
    ({"r": {"x": "x1", "y": "y1", "theta": "th1", "frame": 3}}, {}, "poses r: frame '3' is not a frame id"),
    ({"r": {"x": "x1", "y": "y1", "theta": "y1"}}, {}, "poses r: y1 is declared twice"),
    ({"r": {"x": "x1", "y": "th1", "theta": "y1"}}, {}, "poses r: y th1 is in 'rad', not m"),
    ({"r": {"x": "x1", "y": "y1", "theta": "th1"}}, {"r": {"linear": "om1", "angular": "v1"}},
     "commands r: linear om1 is in 'rad/s', not m/s"),
    ({"r": {"x": "x1", "y": "y1", "theta": "th1"}}, {"s": {"linear": "v1", "angular": "om1"}},
     "commands s: no pose declared"),
])
def test_a_models_robots_are_checked_when_the_layout_is_made(poses, commands, match):
    from agrefine.errors import ProblemError
    from agrefine_sim.robots import robots

    team = robots(names=("1",), neighbours={"1": []})
    team.params.update(poses=poses, commands=commands)
    with pytest.raises(ProblemError, match="^system.params " + match):
        wire.layout_document("h" * 64, team)


def test_layout_decoder_is_bounded_and_checks_the_problems_names():
    from agrefine.errors import MessageFormatError
    from agrefine_sim.robots import robots

    team = robots()
    text = wire.dumps(_layout(team))
    with pytest.raises(MessageFormatError, match="larger than"):
        wire.decode_layout(text + " " * wire.LAYOUT_MAX_BYTES)
    with pytest.raises(MessageFormatError, match="nested 6 deep, more than 4"):
        wire.decode_layout(text.replace('"units": ["s"', '"units": [[[["s"]]]'))
    for junk in ("[]", "not json", '{"schema": "agrefine.plant_layout/1", "schema": 1}', "NaN"):
        with pytest.raises(MessageFormatError):
            wire.decode_layout(junk)
    with pytest.raises(MessageFormatError, match="are not the problem's"):
        wire.decode_layout(text, states=team.states[::-1])
    with pytest.raises(MessageFormatError, match="input names"):
        wire.decode_layout(text, inputs=team.inputs[:2])


def test_controller_document_keys_and_decoding(solved8, building8):
    result = solved8["results"][2]
    doc = json.loads(wire.dumps(wire.controller_document(result)))
    assert tuple(doc) == wire.CONTROLLER_KEYS and doc["schema"] == wire.CONTROLLER_SCHEMA
    data = wire.decode_controller(doc)
    assert data.name == "S3" and data.problem_hash == building8.hash and data.status == "solved"
    assert [data.states[i] for i in data.modelled] == ["T7", "T8"]
    assert len(data.steps) == building8.r
    assert [int(v.sum()) for *_, v in data.steps] == [result.valid_symbols[k] for k in range(building8.r)]
    assert tuple(data.summary()) == wire.SUBSYSTEM_SUMMARY_KEYS
    assert data.summary()["evaluations"] == result.evaluations
    with pytest.raises(ControllerFileError, match="malformed controller document: KeyError"):
        wire.decode_controller({k: v for k, v in doc.items() if k != "steps"})
    with pytest.raises(ControllerFileError, match="expected 'agrefine.controller/1'"):
        wire.decode_controller({**doc, "schema": "agrefine.controller/0"})


def test_valid_sets_document_round_trip(solved8):
    doc = wire.controller_document(solved8["results"][0])
    sets_doc = wire.valid_sets_document(doc)
    assert tuple(sets_doc) == wire.VALID_SETS_KEYS
    sets = wire.decode_valid_sets(json.loads(wire.dumps(sets_doc)))
    assert sets.subsystem == "S1" and sets.status == "solved" and sets.dims == ["T1", "T3"]
    assert [len(s.valid) for s in sets.steps] == [solved8["results"][0].valid_symbols[k] for k in range(4)]
    with pytest.raises(wire.WireError, match="malformed valid sets"):
        wire.decode_valid_sets({**sets_doc, "steps": [{"k": 0}]})
    with pytest.raises(wire.WireError, match="schema"):
        wire.decode_valid_sets({**sets_doc, "schema": wire.CONTROLLER_SCHEMA})


def test_composed_document_round_trip(solved8, building8):
    region = wire.region_document(solved8["composed"])
    assert tuple(region) == wire.REGION_KEYS and region["count"] == 32
    doc = wire.composed_document(building8.hash, ["S1", "S2", "S3", "S4", "S5"], region)
    assert tuple(doc) == wire.COMPOSED_KEYS
    composed = wire.decode_composed(json.loads(wire.dumps(doc)), building8.system.states)
    assert composed.problem_hash == building8.hash and composed.count == 32 and not composed.empty
    assert composed.volume_fraction == solved8["composed"].guaranteed_volume_fraction()
    ref = solved8["composed"].guaranteed_components(0)
    assert [f.dims.tolist() for f in composed.factors] == [c.dims.tolist() for c in ref]
    assert all(np.array_equal(f.lo, c.lo) and np.array_equal(f.hi, c.hi) for f, c in zip(composed.factors, ref))
    with pytest.raises(wire.WireError, match="malformed composed"):
        wire.decode_composed(doc, ["T1"])  # states the document's factors do not name


def test_verdict_documents(building8):
    monitor = PlanMonitor(building8.plan, building8.tau)
    check = monitor.check(0, building8.plan[0].lo + 0.5)
    step = wire.step_verdict_document(check)
    assert tuple(step) == wire.STEP_VERDICT_KEYS and step["final"] is None
    decoded = wire.decode_verdict(json.loads(wire.dumps(step)))
    assert (decoded.step, decoded.in_cell, decoded.margin, decoded.final) == (0, True, 0.5, None)
    refused = wire.final_verdict_document("abc", PlanVerdict("refused", "no controller"))
    assert tuple(refused) == wire.FINAL_VERDICT_KEYS
    final = wire.final_verdict_document("abc", PlanVerdict("satisfied", "ok", [0], [1], 0.5, 1))
    assert tuple(final) == wire.FINAL_VERDICT_KEYS + wire.FINAL_VERDICT_OPTIONAL_KEYS[:4]  # a finite plan's
    assert wire.decode_verdict(final).resumed_from_step == 1
    lasso = wire.final_verdict_document("abc", PlanVerdict("satisfied", "ok", worst_margin=0.5,
                                                           checked_ranges=[[0, 9]], unverified_ranges=[]))
    assert tuple(lasso) == wire.FINAL_VERDICT_KEYS + ("worst_margin", "checked_ranges", "unverified_ranges")
    assert wire.decode_verdict(lasso).checked_ranges == [[0, 9]]
    with pytest.raises(wire.WireError, match="schema"):
        wire.decode_verdict({"schema": wire.COMPOSED_SCHEMA, "final": None})


def test_run_summary_round_trip(building8, solved8):
    monitor = PlanMonitor(building8.plan, building8.tau)
    for k in range(building8.r + 1):
        monitor.check(k, (building8.plan[k].lo + building8.plan[k].hi) / 2)
    verdict = monitor.final_verdict()
    final = wire.final_verdict_document(building8.hash, verdict)
    subsystems = {c.name: c.data.summary() for c in solved8["controllers"]}
    doc = monitor.summary(building8, final, subsystems, solved8["guaranteed_region"])
    assert tuple(doc) == wire.RUN_SUMMARY_KEYS and doc["schema"] == wire.RUN_SUMMARY_SCHEMA
    summary = wire.decode_run_summary(json.loads(wire.dumps(doc)))
    assert summary.final.final == "satisfied" and [s.step for s in summary.steps] == list(range(5))
    assert sorted(summary.states) == list(range(5)) and len(summary.states[0]) == 8
    assert summary.guaranteed_region == {"count": 32,
                                         "volume_fraction": solved8["guaranteed_region"]["volume_fraction"]}
    assert summary.subsystems["S2"]["refinement_sequence"] == solved8["results"][1].refinement_sequence


def test_trajectory_file_round_trip(tmp_path):
    path = tmp_path / "run" / wire.TRAJECTORY_FILE
    writer = wire.TrajectoryWriter(path, ["T1", "T2"])
    writer.start(0.0, [28.1, 29.0])
    writer.append([(900.0, np.array([28.2, 29.1])), (1800.0, np.array([1 / 3, 29.2]))])
    assert path.read_text().splitlines()[0] == "t,T1,T2"
    times, xs = wire.read_trajectory(path, 2)
    assert times.tolist() == [0.0, 900.0, 1800.0] and xs[2, 0] == 1 / 3  # exact reprs
    assert wire.read_trajectory(path, 3) is None  # another problem's width
    assert wire.read_trajectory(tmp_path / "missing.csv", 2) is None
    path.write_text("t,T1,T2\n0,x,1\n")
    assert wire.read_trajectory(path, 2) is None


def test_a_long_trajectory_is_read_from_its_end_or_in_blocks(tmp_path):
    """since: the rows from the last one at t <= since on, read from the end (as the whole file has
    them); iter_trajectory: every row in blocks, up to a malformed one."""
    path = tmp_path / wire.TRAJECTORY_FILE
    writer = wire.TrajectoryWriter(path, ["a", "b"])
    writer.start(0.0, [0.0, 1.0])
    writer.append([(0.5 * i, np.array([i, 1 / (i + 1)])) for i in range(1, 30_000)])  # ~1.4 MB, 22 blocks
    times, xs = wire.read_trajectory(path, 2)
    for since in (-1.0, 0.0, 0.25, 7.5, 9_999.9, 14_999.0, 14_999.5, 1e9):
        part = wire.read_trajectory(path, 2, since=since)
        first = max([i for i, t in enumerate(times) if t <= since] or [0])
        assert np.array_equal(part[0], times[first:]) and np.array_equal(part[1], xs[first:]), since
    blocks = list(wire.iter_trajectory(path, 2, rows=4096))
    assert [len(b[0]) for b in blocks] == [4096] * 7 + [30_000 - 7 * 4096]
    assert np.array_equal(np.concatenate([b[1] for b in blocks]), xs)
    with open(path, "a") as f:
        f.write("15000.0,1.0\n15000.5,2.0,3.0\n")  # a malformed row, then a good one
    assert wire.read_trajectory(path, 2, since=14_999.0) is None  # a window with a malformed row
    assert sum(len(b[0]) for b in wire.iter_trajectory(path, 2)) == 30_000  # up to it
    assert list(wire.iter_trajectory(tmp_path / "missing.csv", 2)) == []
    applied = tmp_path / wire.APPLIED_FILE
    w = wire.AppliedWriter(applied, ["u"], ["w"])
    w.start()
    w.append([(10.0 * i, 10.0 * (i + 1), [i], [-i]) for i in range(1000)])
    t0, t1, u, _ = wire.read_applied(applied, 1, 1, since=9_955.0)
    assert t0.tolist() == [9_950.0, 9_960.0, 9_970.0, 9_980.0, 9_990.0]
    assert u[:, 0].tolist() == [995, 996, 997, 998, 999]


def test_a_lasso_run_summary_round_trip():
    from agrefine.problem import load_problem
    from pathlib import Path

    comfort = load_problem(Path(__file__).resolve().parents[2] / "config" / "building8_comfort.yaml")
    monitor = PlanMonitor(comfort.plan, comfort.tau)
    for k in range(500):
        cell = comfort.plan.cell_at(k)
        monitor.check(k, (cell.lo + cell.hi) / 2)
    doc = monitor.summary(comfort, None, {}, None)
    assert tuple(doc) == wire.RUN_SUMMARY_KEYS and doc["final"] is None
    assert doc["problem"] == {"name": "building8_comfort", "hash": comfort.hash, "r": None, "tau": 1800.0,
                              "prefix": 5, "cycle": 1}
    assert tuple(doc["progress"]) == wire.RUN_PROGRESS_KEYS and doc["progress"]["last_step"] == 499
    assert [tuple(p) for p in doc["positions"]] == [wire.RUN_POSITION_KEYS] * 6
    summary = wire.decode_run_summary(json.loads(wire.dumps(doc)))
    assert [s.step for s in summary.steps] == list(range(400, 500)) and sorted(summary.states) == list(range(400, 500))
    assert {s.position for s in summary.steps} == {5} and summary.positions[5]["steps"] == 495
    assert summary.progress["steps_checked"] == 500 and len(wire.dumps(doc)) < 40_000
    old = {k: v for k, v in doc.items() if k not in ("progress", "positions")}  # a summary of before: still read
    assert wire.decode_run_summary(old).progress is None


def test_loads_and_schema_of(tmp_path):
    with pytest.raises(wire.WireError, match=r"not JSON \(.* at line 1\)"):
        wire.loads("{nope")
    with pytest.raises(wire.WireError, match="not a JSON object"):
        wire.loads("[1]")
    assert wire.schema_of({"schema": wire.VERDICT_SCHEMA}) == wire.VERDICT_SCHEMA
    assert wire.schema_of({"schema": "other/1"}) is None and wire.schema_of([1]) is None
    path = wire.write_json(tmp_path / "a" / "doc.json", {"schema": wire.VERDICT_SCHEMA})
    assert wire.loads(path.read_text()) == {"schema": wire.VERDICT_SCHEMA}
    assert not list((tmp_path / "a").glob("*.tmp"))


def test_local_controller_is_built_on_the_decoder(solved8):
    ctrl = LocalController(wire.controller_document(solved8["results"][4]))
    assert ctrl.name == ctrl.data.name == "S5" and ctrl.steps is ctrl.data.steps
