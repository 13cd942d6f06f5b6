"""Fuzz tests: the problem loader and the wire decoders raise nothing but the project's errors;
the compiled bookkeeping (``agrefine.search._pairs``) refuses every malformed argument.

Problem files: arbitrary text and bytes through the bounded YAML reader, and the parsed
``config/building8.yaml`` with one value replaced, a key removed or an unknown key added, at
any place. Wire documents: arbitrary JSON text through :func:`agrefine.wire.loads`, and valid
documents of the solved building (controller, valid sets, composed region, verdicts, run
summary) mutated the same way, through their decoders. Derandomised, with bounded examples,
so the whole module runs in a few seconds and the same way every time. The compiled kernel is
driven by :mod:`kernel_fuzz` in a child process under the debug allocator.
"""
import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import kernel_fuzz  # tests/agrefine (conftest puts it on sys.path)
from agrefine import wire
from agrefine.io.bounded import load_yaml_bounded
from agrefine.errors import MessageFormatError, ProblemError
from agrefine.plan_monitor import PlanVerdict, StepCheck
from agrefine.problem import Problem, problem_from_dict

ROOT = Path(__file__).resolve().parents[2]
BASE = yaml.safe_load((ROOT / "config" / "building8.yaml").read_text())
PROJECT_ERRORS = (ProblemError, MessageFormatError)
FUZZ = settings(max_examples=120, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# Values a YAML or JSON document can hold, biased to the words the loader knows.
WORDS = st.sampled_from(["auto", "model", "exact", "tube", "monotone", "grid", "fifo", "guided", "T1", "T4",
                         "u1", "u8", "S1", "S2", "agrefine_sim.building:building", "os:system", "1e9", ""])
EDGES = st.sampled_from([math.inf, -math.inf, math.nan, 1e308, -0.0, 10**400, -1, 0, 2**63])
#: Replacements the systematic sweeps put at every place of a document.
HOSTILE = [None, True, -1, 10**400, math.inf, "x", [], {}]
SCALARS = (st.none() | st.booleans() | st.integers(-3, 20) | st.integers() | st.floats() | st.text(max_size=8)
           | WORDS | EDGES)
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=6)
                      | st.dictionaries(st.text(max_size=6) | WORDS | st.integers(-2, 9), inner, max_size=4),
                      max_leaves=12)
JSON_VALUES = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8) | WORDS
                           | EDGES,
                           lambda inner: st.lists(inner, max_size=5)
                           | st.dictionaries(st.text(max_size=6) | WORDS, inner, max_size=4), max_leaves=12)


def paths(doc, prefix=()):
    """The places of a nested document as key/index tuples, the document itself first; of a
    list only the first two items and the last (the others have the same shape)."""
    out = [prefix]
    if isinstance(doc, dict):
        items = doc.items()
    elif isinstance(doc, list):
        items = [(i, doc[i]) for i in sorted({0, 1, len(doc) - 1}) if 0 <= i < len(doc)]
    else:
        items = ()
    for key, value in items:
        out.extend(paths(value, prefix + (key,)))
    return out


def mutated(doc, where, how, value):
    """A copy of ``doc`` with the value at ``where`` replaced (``how`` 0), removed (1) or given an
    extra key/item (2)."""
    doc = copy.deepcopy(doc)
    if not where:
        return value if how == 0 else doc
    parent = doc
    for key in where[:-1]:
        parent = parent[key]
    if how == 0:
        parent[where[-1]] = value
    elif how == 1:
        del parent[where[-1]]
    else:
        target = parent[where[-1]]
        if isinstance(target, dict):
            target["extra"] = value
        elif isinstance(target, list):
            target.append(value)
        else:
            parent[where[-1]] = [target, value]
    return doc


def mutations(doc):
    """``doc`` with one to three places replaced, removed or extended."""
    places = paths(doc)

    def apply(edits):
        out = doc
        for where, how, value in edits:
            try:
                out = mutated(out, where, how, value)
            except (KeyError, IndexError, TypeError):  # an earlier edit removed or replaced the place
                pass
        return out
    return st.lists(st.tuples(st.sampled_from(places), st.integers(0, 2), VALUES), min_size=1, max_size=3).map(apply)


@FUZZ
@given(st.text(max_size=300) | st.binary(max_size=300))
def test_any_text_is_a_problem_or_a_problem_error(text):
    try:
        problem_from_dict(load_yaml_bounded(text, source="fuzz.yaml"), source="fuzz.yaml")
    except PROJECT_ERRORS:
        pass


@FUZZ
@given(mutations(BASE))
def test_a_mutated_problem_loads_or_is_refused_naming_a_key(doc):
    try:
        problem = problem_from_dict(doc)
    except PROJECT_ERRORS as exc:
        assert str(exc) and "\n" not in str(exc)
    else:
        assert isinstance(problem, Problem) and len(problem.hash) == 64


def test_every_place_of_the_problem_with_a_hostile_value():
    """Systematic: each place of ``building8.yaml`` replaced by each of :data:`HOSTILE` (or removed)."""
    for where in paths(BASE)[1:]:
        for how, value in [(1, None)] + [(0, v) for v in HOSTILE]:
            try:
                problem_from_dict(mutated(BASE, where, how, value))
            except PROJECT_ERRORS as exc:
                assert str(exc) and "\n" not in str(exc)


@settings(FUZZ, max_examples=30)
@given(mutations(BASE))
def test_a_mutated_problem_file_round_trips_through_the_yaml_reader(doc):
    text = yaml.safe_dump(doc, allow_unicode=True)
    try:
        problem_from_dict(load_yaml_bounded(text, source="fuzz.yaml"), source="fuzz.yaml")
    except PROJECT_ERRORS:
        pass


@FUZZ
@given(st.text(max_size=300) | st.binary(max_size=300) | JSON_VALUES.map(json.dumps)
       | st.integers(1, 3000).map(lambda n: "[" * n + "]" * n))
def test_any_text_is_a_document_or_a_wire_error(text):
    try:
        doc = wire.loads(text)
    except PROJECT_ERRORS:
        return
    assert isinstance(doc, dict)


def _documents(solved8, building8):
    ctrl = solved8["controllers"][4]  # S5: the smallest document
    region = wire.region_document(solved8["composed"])
    step = wire.step_verdict_document(StepCheck(k=1, t=1800.0, margins=np.array([0.5]), source="S1"))
    final = wire.final_verdict_document(building8.hash, PlanVerdict(final="satisfied", reason="ok"))
    return {
        "controller": (ctrl.doc, wire.decode_controller),
        "valid_sets": (wire.valid_sets_document(ctrl.doc), wire.decode_valid_sets),
        "composed": (wire.composed_document(building8.hash, ["S1", "S2"], region),
                     lambda d: wire.decode_composed(d, building8.system.states)),
        "verdict": (final, wire.decode_verdict),
        "run_summary": (wire.run_summary_document(building8, final, [step], {0: [29.0] * 8},
                                                  {"S1": ctrl.data.summary()}, region), wire.decode_run_summary),
    }


def test_every_place_of_every_wire_document_with_a_hostile_value(solved8, building8):
    """Systematic: each place of each document replaced by each of :data:`HOSTILE` (or removed)."""
    for name, (doc, decode) in _documents(solved8, building8).items():
        for where in paths(doc)[1:]:
            for how, value in [(1, None)] + [(0, v) for v in HOSTILE]:
                try:
                    decode(mutated(doc, where, how, value))
                except PROJECT_ERRORS:
                    pass


def test_mutated_wire_documents_decode_or_are_refused(solved8, building8):
    for name, (doc, decode) in _documents(solved8, building8).items():
        decode(copy.deepcopy(doc))  # the valid document decodes

        @settings(FUZZ, max_examples=40)
        @given(mutations(doc) | JSON_VALUES.filter(lambda v: isinstance(v, dict)))
        def check(mutant):
            if not isinstance(mutant, dict):
                return
            try:
                decode(mutant)
            except PROJECT_ERRORS:
                pass

        check()


def test_the_compiled_bookkeeping_refuses_hostile_arguments():
    """Every argument of ``_pairs.Context``, ``evaluate``, ``reuse``, ``undecided``, ``centre`` and
    ``union_table`` of 50 drawn searches changed in every way :mod:`kernel_fuzz` knows, under the debug
    allocator: refused, or (another memory layout of the same values) the same result."""
    pytest.importorskip("agrefine.search._pairs")
    seen = kernel_fuzz.run_child("pairs", 50)
    refused = {label for label, outcome in seen.items() if outcome.get("refused")}
    same = {label for label, outcome in seen.items() if outcome.get("same")}
    assert {"start 9223372036854775807", "start 4611686018427387904", "top, stride overflow", "index -1",
            "index 9223372036854775807", "dtype float32", "dtype int32", "big-endian", "transposed", "ndim - 1",
            "axis 0 + 1", "read-only", "missing", "unknown keyword", "n 9223372036854775807",
            "missing zkeys", "beyond the grid", "NaN face", "no components"} <= refused
    assert {"Fortran order", "strided", "negative strides", "memoryview", "int64 as 'q'", "read-only"} <= same
    assert sum(sum(outcome.values()) for outcome in seen.values()) > 10_000
