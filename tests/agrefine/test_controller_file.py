import copy
import json

import numpy as np
import pytest

from agrefine.certify import certify_controller
from agrefine.composition import ComposedController
from agrefine.controller import LocalController, read_controller, write_controller
from agrefine.errors import ControllerFileError
from agrefine.wire import VALID_SETS_SCHEMA, controller_document, valid_sets_document


@pytest.fixture()
def written(tmp_path, solved8):
    for r in solved8["results"]:
        write_controller(tmp_path / f"{r.name}.json", r)
    return tmp_path


def test_files_round_trip_and_compose_alone(written, building8, solved8):
    ctrls = [read_controller(written / f"{s.name}.json", building8.hash) for s in building8.subsystems]
    composed = ComposedController(ctrls)
    region, frac = composed.guaranteed_region()
    ref_region, ref_frac = solved8["composed"].guaranteed_region()
    assert frac == ref_frac and len(region) == len(ref_region)
    x = (region.lo[0] + region.hi[0]) / 2
    assert np.array_equal(composed.input(x, 0), solved8["composed"].input(x, 0))


def test_certify_passes_on_solver_output(written, building8):
    for s in building8.subsystems:
        cert = certify_controller(building8, read_controller(written / f"{s.name}.json"))
        assert cert.ok, cert.failures
        assert cert.checked > 0 and cert.evaluations == cert.checked


def test_certify_fails_on_a_tampered_input(written, building8):
    path = written / "S3.json"
    doc = json.loads(path.read_text())
    step = doc["steps"][0]
    sym = next(s for s in step["symbols"] if s["input"] is not None)
    sym["input"] = [0.0, 0.0]  # no cooling: T7, T8 cannot leave [28, 30]
    path.write_text(json.dumps(doc))
    cert = certify_controller(building8, read_controller(path))
    assert not cert.ok and "step 0" in cert.failures[0] and "not inside" in cert.failures[0]


def test_certify_fails_on_an_enlarged_symbol(written, building8):
    path = written / "S2.json"
    doc = json.loads(path.read_text())
    sym = next(s for s in doc["steps"][0]["symbols"] if s["input"] is not None)
    sym["box"][0][0] = 28.0  # grow the valid symbol to the left edge of the cell
    path.write_text(json.dumps(doc))
    assert not certify_controller(building8, read_controller(path)).ok


def test_reader_rejects_other_problems_and_bad_files(written, building8_paper, tmp_path):
    with pytest.raises(ControllerFileError, match="not of this problem"):
        read_controller(written / "S1.json", building8_paper.hash)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ControllerFileError, match="not JSON"):
        read_controller(bad)
    bad.write_text(json.dumps({"schema": "agrefine.controller/0"}))
    with pytest.raises(ControllerFileError, match="schema"):
        read_controller(bad)


def test_valid_sets_document_lists_valid_boxes(solved8):
    doc = solved8["controllers"][2].doc
    msg = valid_sets_document(doc)
    assert msg["schema"] == VALID_SETS_SCHEMA and msg["subsystem"] == "S3" and msg["dims"] == ["T7", "T8"]
    assert [len(s["valid"]) for s in msg["steps"]] == [solved8["results"][2].valid_symbols[k] for k in range(4)]


def test_step_decoding_fast_path_is_the_checked_one(solved8, monkeypatch):
    """decode_controller's one-conversion step decoder gives the checked decoder's arrays, and a step
    it does not take plainly (an input one value short, which numpy would broadcast; a box of 3
    values) goes to the checked decoder and its message."""
    import copy

    import agrefine.wire.controller as wc
    from agrefine.wire import controller_document, decode_controller

    for res in solved8["results"]:
        doc = controller_document(res)
        fast = decode_controller(doc).steps
        with monkeypatch.context() as mp:
            mp.setattr(wc, "_fast_step", lambda *a: None)
            checked = decode_controller(doc).steps
        for a, b in zip(fast, checked):
            assert all(x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes() for x, y in zip(a, b))
    doc = controller_document(solved8["results"][0])
    valid = next(i for i, s in enumerate(doc["steps"][0]["symbols"]) if s["input"] is not None)
    short = copy.deepcopy(doc)
    short["steps"][0]["symbols"][valid]["input"] = short["steps"][0]["symbols"][valid]["input"][:1]
    p = len(doc["steps"][0]["symbols"][valid]["input"])
    with pytest.raises(ControllerFileError, match=f"symbols\\[{valid}\\]: input has 1 values, expected {p}"):
        decode_controller(short)
    wide = copy.deepcopy(doc)
    wide["steps"][0]["symbols"][0]["box"][0].append(1.0)
    with pytest.raises(ControllerFileError, match=r"steps\[0\].symbols\[0\]: box is not"):
        decode_controller(wide)


def test_the_controller_documents_of_a_plan_share_its_document_which_a_change_to_a_copy_leaves(solved8, building8):
    """Every controller document embeds the plan's document, made once (at 1 000 rooms, 625 copies of the plan
    were most of the solve's memory); a deep copy changed does not change it."""
    docs = [controller_document(r) for r in solved8["results"]]
    assert all(d["plan"] is docs[0]["plan"] for d in docs) and docs[0]["plan"] is building8.plan.document()
    before = json.dumps(docs[0]["plan"])
    changed = copy.deepcopy(docs[0])
    changed["plan"][-1][0] = [24.0, 26.0]
    assert json.dumps(controller_document(solved8["results"][0])["plan"]) == before
    assert "plan differs" in certify_controller(building8, LocalController(changed)).failures[0]
    # In process the controllers decode to the problem's plan itself, not one copy each (10 000 rooms: 5 GB),
    # and the documents' name lists are one list each per problem (a copy per subsystem: 3 GB there).
    ctrls = [LocalController.from_result(r) for r in solved8["results"]]
    assert all(c.plan is building8.plan for c in ctrls)
    assert all(d[key] is docs[0][key] for d in docs for key in ("states", "inputs", "subsystems"))
    assert all(c.states is ctrls[0].states and c.all_subsystems is ctrls[0].all_subsystems for c in ctrls)
    assert LocalController(copy.deepcopy(docs[0])).plan == building8.plan  # a copy of the lists: decoded
