"""Bounded JSON and YAML decoding: hostile documents are refused fast, with project errors."""
import json
import tracemalloc
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from agrefine.io.bounded import MAX_DEPTH_LIMIT, load_yaml_bounded, loads_json, nesting_depth, read_yaml_bounded
from agrefine.errors import ControllerFileError, MessageFormatError, ProblemError

ROOT = Path(__file__).resolve().parents[2]


def refusal(fn, data, error, match):
    """The peak of Python allocations (tracemalloc) while refusing ``data``: bounded work.

    (No wall-clock assertion: the test machine is shared; memory is the deterministic bound.)
    """
    tracemalloc.start()
    try:
        with pytest.raises(error, match=match):
            fn(data)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return peak


# --- JSON ------------------------------------------------------------------------------------

def test_json_valid_documents_decode_as_json_loads():
    text = json.dumps({"a": [1, 2.5, None, True, "é\"[{"], "b": {"c": []}})
    assert loads_json(text) == json.loads(text)
    assert loads_json(text.encode()) == json.loads(text)


def test_json_oversize_refused_before_parsing():
    junk = b"\xff" * 1001                  # not UTF-8, not JSON: only the size is looked at
    with pytest.raises(MessageFormatError, match="1001 bytes, larger than 1000"):
        loads_json(junk, max_bytes=1000)
    with pytest.raises(MessageFormatError, match="larger than 1000"):
        loads_json("x" * 1001, max_bytes=1000)
    with pytest.raises(MessageFormatError, match="larger than 1000"):
        loads_json('"' + "é" * 500 + '"', max_bytes=1000)     # 1002 bytes in UTF-8
    assert loads_json("[" + "0," * 499 + "0]", max_bytes=1001) == [0] * 500


def test_json_200kb_deep_nesting_refused_fast_without_recursion_error():
    text = "[" * 100_000 + "]" * 100_000
    peak = refusal(loads_json, text, MessageFormatError, "nested 100000 deep, more than 32")
    assert peak < 20e6


def test_json_20000_deep_objects_refused():
    text = '{"a":' * 20_000 + "0" + "}" * 20_000
    with pytest.raises(MessageFormatError, match="nested 20000 deep"):
        loads_json(text, max_depth=MAX_DEPTH_LIMIT)


def test_json_depth_limit_is_exact_and_ignores_strings():
    assert loads_json("[" * 5 + "]" * 5, max_depth=5) == [[[[[]]]]]
    with pytest.raises(MessageFormatError, match="nested 6 deep"):
        loads_json("[" * 6 + "]" * 6, max_depth=5)
    quoted = json.dumps(["[[[[[[", '\\"{{{{{{', "\\\\", "[[["])
    assert loads_json(quoted, max_depth=1) == json.loads(quoted)
    assert nesting_depth(b'["\\\\"' + b",[[]]]") == 3        # an escaped backslash ends no string


@pytest.mark.parametrize("text", ["NaN", "[Infinity]", '{"u": -Infinity}', "[1e999]", "-1e400"])
def test_json_non_finite_numbers_refused(text):
    with pytest.raises(MessageFormatError, match="non-finite|infinity"):
        loads_json(text)


def test_json_non_utf8_and_lone_surrogates_refused():
    with pytest.raises(MessageFormatError, match=r"not UTF-8 at line 2 \(byte 4\)"):
        loads_json(b'[1,\n\xff]')
    with pytest.raises(MessageFormatError, match="not UTF-8"):
        loads_json('["\ud800"]')
    with pytest.raises(MessageFormatError, match="lone surrogate"):
        loads_json('["\\ud800"]')
    with pytest.raises(MessageFormatError, match="lone surrogate"):
        loads_json('{"\\udfff": 1}')
    assert loads_json('["\\ud83d\\ude00"]') == ["\U0001F600"]   # a pair is one character


def test_json_duplicate_keys_refused():
    with pytest.raises(MessageFormatError, match="duplicate key 'k'"):
        loads_json('{"k": 1, "j": 2, "k": 3}')
    assert loads_json('[{"k": 1}, {"k": 2}]') == [{"k": 1}, {"k": 2}]


def test_json_item_limit():
    assert loads_json(json.dumps({"a": [1, 2, 3]}), max_items=5) == {"a": [1, 2, 3]}
    with pytest.raises(MessageFormatError, match="more than 4 values"):
        loads_json(json.dumps({"a": [1, 2, 3]}), max_items=4)


def test_json_malformed_and_huge_integers_are_project_errors():
    with pytest.raises(MessageFormatError, match="not JSON at line 1, column 5"):
        loads_json("[1, ]")
    with pytest.raises(MessageFormatError, match="digits"):
        loads_json("1" * 5000)
    with pytest.raises(MessageFormatError, match="not JSON"):
        loads_json("")


def test_json_error_type_and_name_are_the_callers():
    with pytest.raises(ControllerFileError, match="^S1.json: not JSON"):
        loads_json("{", what="S1.json", error=ControllerFileError)
    with pytest.raises(ValueError, match="max_depth"):
        loads_json("[]", max_depth=MAX_DEPTH_LIMIT + 1)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(), inner, max_size=4),
    max_leaves=30)


@settings(max_examples=300, deadline=None)
@given(json_values)
def test_json_fuzz_round_trip(doc):
    text = json.dumps(doc)
    assert loads_json(text) == json.loads(text)


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.binary(max_size=300),
                 st.text(alphabet=st.sampled_from('[]{}",:\\0123456789.eE-+ aNIfinty\ud800é'),
                         max_size=300),
                 st.text(max_size=300)))
def test_json_fuzz_only_project_errors(data):
    try:
        loads_json(data, max_bytes=200, max_depth=8, max_items=50)
    except MessageFormatError:
        pass


# --- YAML ------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["building8.yaml", "building8_paper.yaml", "building8.launch.yaml"])
def test_yaml_project_files_load_as_safe_load(name):
    path = ROOT / "config" / name
    assert read_yaml_bounded(path) == yaml.safe_load(path.read_text())


def test_yaml_small_aliases_and_merge_keys_accepted():
    text = "base: &b {rk4_steps: 10, margin: 1e-5}\nS1: {<<: *b, rk4_steps: 20}\nS2: *b\n"
    assert load_yaml_bounded(text) == yaml.safe_load(text)
    assert load_yaml_bounded(text)["S1"]["rk4_steps"] == 20


def alias_bomb(levels=9, fanout=9):
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, levels):
        refs = ",".join([f"*a{i - 1}"] * fanout)
        lines.append(f"a{i}: &a{i} [{refs}]")
    lines.append(f"name: *a{levels - 1}")
    return "\n".join(lines) + "\n"


def test_yaml_alias_bomb_refused_fast():
    bomb = alias_bomb()                      # 9^9 = 387 M strings once expanded; 81 aliases
    peak = refusal(lambda text: load_yaml_bounded(text, source="p.yaml"), bomb, ProblemError,
                            r"^p.yaml: refused at line 6, column 10: "
                            r"more than 100000 nodes \(aliases expanded\)")
    assert peak < 50e6


def test_yaml_alias_budget():
    text = "a: &a 1\nb: [" + ", ".join(["*a"] * 101) + "]\n"
    with pytest.raises(ProblemError, match="line 2, column .*more than 100 aliases"):
        load_yaml_bounded(text)
    assert load_yaml_bounded(text, max_aliases=101)["b"] == [1] * 101


def test_yaml_recursive_alias_refused():
    with pytest.raises(ProblemError, match="alias \\*a refers to a node that contains it"):
        load_yaml_bounded("a: &a [1, *a]\n")


def test_yaml_50mb_list_refused_before_parsing():
    text = "- 0\n" * 12_500_000
    peak = refusal(load_yaml_bounded, text, ProblemError, "larger than 1048576 bytes")
    assert peak < 1e6
    peak = refusal(load_yaml_bounded, text.encode(), ProblemError,
                            "50000000 bytes, larger than 1048576")
    assert peak < 1e6


def test_yaml_node_limit_within_size_limit():
    text = "[" + "0," * 300_000 + "0]"        # 600 KB, under the size limit
    with pytest.raises(ProblemError, match="column 40000: more than 20000 nodes"):  # stops at the limit
        load_yaml_bounded(text, max_nodes=20_000)


BLOCK_MAPPINGS = "a:\n" + "".join(" " * i + f"b{i}:\n" for i in range(1, 200)) + " " * 200 + "1\n"


@pytest.mark.parametrize("text", ["[" * 20_000 + "]" * 20_000, "- " * 20_000 + "x\n", BLOCK_MAPPINGS])
def test_yaml_deep_nesting_refused_fast(text):
    peak = refusal(load_yaml_bounded, text, ProblemError, "nested more than 32 deep")
    assert peak < 20e6


def test_yaml_depth_limit_is_exact():
    assert load_yaml_bounded("[" * 32 + "]" * 32) is not None
    with pytest.raises(ProblemError, match="nested more than 32 deep"):
        load_yaml_bounded("[" * 33 + "]" * 33)


def test_yaml_non_utf8_and_control_characters_name_source_and_line(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_bytes(b"name: x\nsampling_period: \xe9\n")
    with pytest.raises(ProblemError, match=rf"^{path}: not UTF-8 at line 2 \(byte 25\)$"):
        read_yaml_bounded(path)
    with pytest.raises(ProblemError, match="special characters are not allowed at line 2"):
        load_yaml_bounded("a: 1\nb: \x00\n")
    with pytest.raises(ProblemError, match="cannot read problem file .*missing.yaml"):
        read_yaml_bounded(tmp_path / "missing.yaml", what="problem file")


def test_yaml_file_size_read_is_bounded(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"- 0\n" * 1000)
    with pytest.raises(ProblemError, match="4000 bytes, larger than 100|101 bytes, larger than 100"):
        read_yaml_bounded(path, max_bytes=100)


def test_yaml_duplicate_keys_refused():
    with pytest.raises(ProblemError, match="line 3, column 1: duplicate key 'dt'"):
        load_yaml_bounded("dt: 1\nname: x\ndt: 2\n")
    with pytest.raises(ProblemError, match="duplicate key"):
        load_yaml_bounded("{1: a, 0x1: b}")      # one key once constructed


@pytest.mark.parametrize("text, match", [
    ("when: 2001-13-45\n", "month must be in 1..12"),
    ("n: " + "1" * 5000 + "\n", "digits"),
    ("o: !!python/object:os.system x\n", "could not determine a constructor"),
    ("a: [1\n", "malformed YAML"),
    ("a: 1\n---\nb: 2\n", "but found another document"),
    ("? [1, 2]\n: x\n", "unhashable"),
    ("a: *nowhere\n", "found undefined alias"),
])
def test_yaml_unbuildable_documents_are_project_errors(text, match):
    with pytest.raises(ProblemError, match=match):
        load_yaml_bounded(text)


def test_yaml_escaped_lone_surrogate_refused():
    with pytest.raises(ProblemError, match="lone surrogate"):
        load_yaml_bounded('name: "\\ud800"\n')


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.binary(max_size=300), st.text(max_size=300),
                 st.text(alphabet=st.sampled_from("&*ab: -[]{},!?<>|\n\"'#%@`\\0.9x\t"),
                         max_size=300)))
def test_yaml_fuzz_only_project_errors(data):
    try:
        load_yaml_bounded(data, max_bytes=250, max_aliases=5, max_nodes=100, max_depth=8)
    except ProblemError:
        pass


yaml_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False)
    | st.text(st.characters(blacklist_categories=("Cs", "Cc"))),
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.text(st.characters(blacklist_categories=("Cs", "Cc")), max_size=8),
                      inner, max_size=4),
    max_leaves=30)


@settings(max_examples=200, deadline=None)
@given(yaml_values, st.booleans())
def test_yaml_fuzz_round_trip(doc, flow):
    text = yaml.safe_dump(doc, default_flow_style=flow, allow_unicode=True)
    assert load_yaml_bounded(text) == yaml.safe_load(text)
