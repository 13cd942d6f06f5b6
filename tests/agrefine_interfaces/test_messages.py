"""The agrefine_interfaces types as ``./run setup`` builds them into the venv.

The installed types are the package's ``msg/*.msg`` (field by field: a stale build fails), every
field is commented, every message round-trips through rclpy's CDR serialization, and a
SignedEnvelope carries another message's serialized bytes exactly (the signed bytes are made
of the fields and of those bytes: re-serializing is not reproducible, CDR padding is unset).
"""
import math
import re
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

import agrefine_interfaces.msg as idl
from agrefine import wire

PKG = Path(__file__).resolve().parents[2] / "ros2_pkgs" / "agrefine_interfaces"
MSG_FILES = sorted((PKG / "msg").glob("*.msg"))
NAMES = [p.stem for p in MSG_FILES]
#: The messages a topic carries (the others are parts of them), with the topic's name.
TOPIC_MESSAGES = {
    "ValidSets": wire.valid_sets_topic("S1"), "Controller": wire.controller_topic("S1"),
    "ComposedRegion": wire.COMPOSED_TOPIC, "Verdict": wire.VERDICT_TOPIC,
    "Progress": wire.progress_topic("S1"), "PlantState": wire.SIGNED_STATE_TOPIC,
    "PlantInput": wire.SIGNED_INPUT_TOPIC, "PlantLayout": wire.LAYOUT_TOPIC,
    "SignedEnvelope": None,
}
PRIMITIVES = {"float64": "double", "float32": "float", "bool": "boolean", "string": "string",
              **{t: t for t in ("uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64")}}
LINE = re.compile(r"^(?P<type>[\w/]+)(?P<array>\[\d*\])?\s+(?P<name>\w+)\s*(?P<const>=.*)?$")


def parse_msg(path):
    """``(fields {name: rosidl type}, constants {name}, uncommented lines)`` of a .msg file."""
    fields, constants, bare = {}, set(), []
    for line in path.read_text().splitlines():
        code, _, comment = line.partition("#")
        if not code.strip():
            continue
        if not comment.strip():
            bare.append(line)
        m = LINE.match(code.strip())
        assert m, f"{path.name}: cannot parse {line!r}"
        base = PRIMITIVES.get(m["type"]) or (m["type"] if "/" in m["type"] else f"agrefine_interfaces/{m['type']}")
        if m["const"]:
            constants.add(m["name"])
        elif m["array"] == "[]":
            fields[m["name"]] = f"sequence<{base}>"
        else:
            fields[m["name"]] = base + (m["array"] or "")
    return fields, constants, bare


def test_the_installed_types_are_the_package_sources():
    assert len(NAMES) == 12 and set(TOPIC_MESSAGES) <= set(NAMES)
    for path in MSG_FILES:
        cls = getattr(idl, path.stem)
        fields, constants, _ = parse_msg(path)
        assert cls.get_fields_and_field_types() == fields, path.name
        assert constants <= set(dir(cls)), path.name
    assert idl.SignedEnvelope.VERSION == 2 and idl.Verdict.FINAL_SATISFIED == "satisfied"
    assert idl.ComposedRegion.MAX_LISTED == 10_000


def test_every_field_and_constant_is_commented_and_every_file_says_what_it_is():
    for path in MSG_FILES:
        _, _, bare = parse_msg(path)
        assert bare == [], f"{path.name}: uncommented {bare}"
        assert path.read_text().startswith("# "), path.name


def test_every_message_on_a_topic_is_stamped_in_its_header():
    for name in TOPIC_MESSAGES:
        fields = getattr(idl, name).get_fields_and_field_types()
        if name == "SignedEnvelope":  # its body's header is the stamp
            assert "header" not in fields
        else:
            assert fields["header"] == "std_msgs/Header", name


def test_the_readme_lists_every_message_and_its_topic():
    readme = (PKG / "README.md").read_text()
    for name in NAMES:
        assert f"`{name}`" in readme, name
    for name, topic in TOPIC_MESSAGES.items():
        if topic is not None:
            shown = topic.replace("S1", "<subsystem>")
            assert re.search(rf"`{name}`.*`{re.escape(shown)}`", readme), (name, shown)


# --- round trips ---------------------------------------------------------------------------

def _class(typ):
    pkg, name = typ.split("/")
    return getattr(__import__(f"{pkg}.msg", fromlist=[name]), name)


def _value(typ, s):
    """A value of rosidl type ``typ`` that differs with ``s`` (and from the default)."""
    seq = re.fullmatch(r"sequence<(.+)>", typ)
    fixed = re.fullmatch(r"(\w+)\[(\d+)\]", typ)
    if seq:
        return [_value(seq[1], s + j) for j in range(3)]
    if fixed:
        return [_value(fixed[1], s + j) for j in range(int(fixed[2]))]
    if typ == "double":
        return (-1) ** s * (s + 0.1) * 1e-3 ** (s % 3)
    if typ == "boolean":
        return s % 2 == 0
    if typ == "string":
        return f"T{s} °C"  # UTF-8
    if typ == "uint8":
        return (37 * s + 1) % 256
    if typ in ("uint32", "uint64"):
        return 2 ** (31 if typ == "uint32" else 63) + s
    if typ == "int32":
        return -(2 ** 31) + s
    if "/" in typ:
        return sample(_class(typ), s)
    raise AssertionError(f"no sample value for {typ}")


def sample(cls, s=1):
    """An instance of ``cls`` with every field set, recursively."""
    msg = cls()
    for i, (name, typ) in enumerate(cls.get_fields_and_field_types().items()):
        setattr(msg, name, _value(typ, s + i))
    return msg


@pytest.mark.parametrize("name", NAMES)
def test_every_message_round_trips_through_cdr(name):
    cls = getattr(idl, name)
    msg = sample(cls)
    assert msg != cls()
    data = serialize_message(msg)
    back = deserialize_message(data, cls)
    assert back == msg
    assert deserialize_message(serialize_message(back), cls) == msg


def test_nan_and_extreme_floats_survive():
    step = idl.ControllerStep(k=0, lo=[0.0, 1.0], hi=[1.0, 2.0], level=[0, 3], valid=[True, False],
                              input=[-0.25, 5e-324, math.nan, math.inf])
    back = deserialize_message(serialize_message(step), idl.ControllerStep)
    assert list(back.input[:2]) == [-0.25, 5e-324] and math.isnan(back.input[2]) and back.input[3] == math.inf
    assert back.valid == [True, False] and list(back.level) == [0, 3]


def signed_bytes(env) -> bytes:
    """The bytes the envelope's signature covers, as SignedEnvelope.msg defines them."""
    def text(s):
        data = s.encode("utf-8")
        return len(data).to_bytes(4, "little") + data
    body = bytes(env.body)
    return (b"agrefine-signed-v2\n" + bytes([env.version]) + b"".join(map(text, (env.signer, env.topic,
            env.problem_hash, env.run_id))) + env.seq.to_bytes(8, "little") + text(env.type)
            + len(body).to_bytes(4, "little") + body)


def test_a_signed_envelope_carries_the_serialized_bytes_of_another_message():
    verdict = sample(idl.Verdict)
    body = serialize_message(verdict)
    env = idl.SignedEnvelope(version=idl.SignedEnvelope.VERSION, signer="coordinator",
                             topic="/" + wire.VERDICT_TOPIC, problem_hash="ab" * 32, run_id="",
                             seq=1_766_000_000_000_000_000, type="agrefine_interfaces/msg/Verdict",
                             body=body, signature=np.arange(64, dtype=np.uint8))
    received = [deserialize_message(serialize_message(env), idl.SignedEnvelope) for _ in range(200)]
    back = received[0]
    assert back == env and bytes(back.body) == body
    assert {signed_bytes(r) for r in received} == {signed_bytes(env)}  # what the receiver checks is what was signed
    assert deserialize_message(bytes(back.body), idl.Verdict) == verdict
    assert back.signature.dtype == np.uint8 and back.signature.shape == (64,)
    checked = idl.SignedEnvelope(check_fields=True)  # rosidl checks a field's shape only when asked
    with pytest.raises(AssertionError, match="size of 64"):
        checked.signature = np.zeros(63, dtype=np.uint8)
