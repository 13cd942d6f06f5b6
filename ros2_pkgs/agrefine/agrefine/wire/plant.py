"""The plant's documents: the loop's ``agrefine.state/1`` and ``agrefine.input/2``, the run's
``agrefine.run/1`` and ``agrefine.plant_hello/1``, and the ``agrefine.plant_layout/2`` that names
the elements of the state and input arrays.

The state and input are the bodies of the signed envelopes (:mod:`agrefine.trust.signing`) on
:data:`~agrefine.wire.topics.SIGNED_STATE_TOPIC` (signer ``simulator``) and
:data:`~agrefine.wire.topics.SIGNED_INPUT_TOPIC` (signer ``coordinator``); the decoders
refuse, with :class:`~agrefine.errors.MessageFormatError`, anything but finite numbers of
the problem's length and a plan step ``k`` that is a non-negative integer. An input names the
state it answers by :func:`state_digest` (``"state"``): the simulator applies it to that state
only. The run documents (:mod:`agrefine.trust.run`): ``{"schema": "agrefine.run/1",
"problem_hash", "resumed": bool, "simulator": nonce answered or null}`` on
:data:`~agrefine.wire.topics.RUN_TOPIC` (signer ``coordinator``; the run id is the envelope's
``run``) and ``{"schema": "agrefine.plant_hello/1", "nonce", "run": run or null, "k": step or
null}`` on :data:`~agrefine.wire.topics.HELLO_TOPIC` (signer ``simulator``).

The layout document (:func:`layout_document`, :func:`decode_layout`), latched on
:data:`~agrefine.wire.topics.LAYOUT_TOPIC` by the simulator, says what the unsigned
``std_msgs/Float64MultiArray`` arrays hold (their one ``MultiArrayDimension`` is only
labelled ``"states"`` / ``"inputs"``) and where each state's typed copy is::

    {"schema": "agrefine.plant_layout/2", "problem_hash": "…",
     "state": {"dim": "states", "names": ["t", "k", "T1", …], "units": ["s", "", "°C", …]},
     "input": {"dim": "inputs", "names": ["k", "u1", …], "units": ["", "", …]},
     "states": [{"name": "T1", "unit": "°C", "kind": "temperature", "topic": …}, …]}

Units and kinds are the model's (``System.units``, ``System.state_kinds``; ``""`` unknown);
``topic`` is the state's typed topic, :func:`~agrefine.wire.topics.state_topic` of its name.

Robots (``agrefine.plant_layout/2``): a model declares which of its states form a planar pose and
which of its inputs a velocity command, as plain data in ``System.params`` (:func:`plant_poses`)::

    poses:    {robot1: {x: x1, y: y1, theta: th1}, …}   # optional per robot: frame (default "map")
    commands: {robot1: {linear: v1, angular: om1}, …}   # forward speed m/s, turn rate rad/s

Each robot is a ROS namespace of its own: the simulator publishes ``<robot>/pose``
(``geometry_msgs/PoseStamped`` in ``frame``, sim time), the coordinator ``<robot>/cmd_vel``
(``geometry_msgs/TwistStamped`` in ``<robot>/base_link``, the answered state's sim time). The
layout lists them::

     "poses": [{"name": "robot1", "x": "x1", "y": "y1", "theta": "th1", "frame": "map",
                "topic": "robot1/pose"}, …],
     "commands": [{"name": "robot1", "linear": "v1", "angular": "om1", "frame": "robot1/base_link",
                   "topic": "robot1/cmd_vel"}, …]

(empty lists for a model without robots, e.g. the building). These typed topics are for people and
tools: the simulator acts only on the signed input.

:func:`unverified_envelope` reads any signed envelope for display tools.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from typing import TYPE_CHECKING, Any, List, NamedTuple, Optional, Sequence, Tuple, Union

from ..errors import MessageFormatError, ProblemError
from ..io.bounded import loads_json
from ..systems import STATE_KINDS
from .schema import (HELLO_KEYS, HELLO_SCHEMA, INPUT_KEYS, INPUT_SCHEMA, LAYOUT_ARRAY_KEYS, LAYOUT_COMMAND_KEYS,
                     LAYOUT_KEYS, LAYOUT_POSE_KEYS, LAYOUT_SCHEMA, LAYOUT_STATE_KEYS, RUN_KEYS, RUN_SCHEMA,
                     STATE_SCHEMA)
from .topics import state_topic

if TYPE_CHECKING:
    from ..trust.signing import Signed

__all__ = ["state_document", "decode_state", "state_digest", "input_document", "decode_input", "Input",
           "run_document", "decode_run", "RunAnnouncement", "hello_document", "decode_hello", "Hello",
           "unverified_envelope", "STATE_DIM", "INPUT_DIM", "LAYOUT_MAX_BYTES", "LAYOUT_MAX_NAME", "PlantLayout",
           "layout_document", "decode_layout", "Pose", "Command", "plant_poses", "pose_topic", "command_topic",
           "POSE_FRAME", "RESERVED_ROBOT_NAMES"]

#: ``MultiArrayDimension.label`` of the state and of the input array.
STATE_DIM, INPUT_DIM = "states", "inputs"
#: Bounds of a layout document: its size (bytes of UTF-8) and the length of a name or unit.
LAYOUT_MAX_BYTES = 2**20
LAYOUT_MAX_NAME = 128
#: The default frame of a robot's pose (REP 105: the world-fixed frame).
POSE_FRAME = "map"
#: Robot names that would put a robot's topics among the graph's own.
RESERVED_ROBOT_NAMES = ("plant", "agrefine", "diagnostics", "clock", "rosout", "parameter_events")
_ROBOT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}\Z")
_FRAME = re.compile(r"[A-Za-z_][A-Za-z0-9_/]{0,127}\Z")


def _finite(values: Any, n: int, what: str) -> List[float]:
    if not isinstance(values, list) or len(values) != n:
        got = len(values) if isinstance(values, list) else type(values).__name__
        raise MessageFormatError(f"{what}: expected a list of {n} numbers, got {got}")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise MessageFormatError(f"{what}: {str(v)[:40]} is not a finite number")
        out.append(float(v))
    return out


def _keys_of(doc: Any, schema: str, keys: Sequence[str]) -> dict:
    if not isinstance(doc, dict) or doc.get("schema") != schema or set(doc) != {"schema", *keys}:
        raise MessageFormatError(f"not an {schema} document (keys schema, {', '.join(keys)})")
    return doc


def _step_value(k: Any, schema: str) -> int:
    if isinstance(k, bool) or not isinstance(k, int) or k < 0:
        raise MessageFormatError(f"{schema}: step k = {str(k)[:40]} is not a non-negative integer")
    return k


def _step(doc: Any, schema: str, keys: Sequence[str]) -> int:
    return _step_value(_keys_of(doc, schema, keys)["k"], schema)


_HEX32 = re.compile(r"[0-9a-f]{32}\Z")
_HEX64 = re.compile(r"[0-9a-f]{64}\Z")


def _hex(value: Any, pattern, what: str, optional: bool = False) -> Optional[str]:
    if value is None and optional:
        return None
    if not isinstance(value, str) or not pattern.match(value):
        raise MessageFormatError(f"{what}: {str(value)[:40]!r} is not {32 if pattern is _HEX32 else 64} "
                                 "lower-case hex digits")
    return value


def state_document(t: float, k: int, x: Sequence[float]) -> dict:
    """``{"schema": "agrefine.state/1", "t": sim s, "k": plan step, "x": [x_1 … x_n]}``."""
    return {"schema": STATE_SCHEMA, "t": float(t), "k": int(k), "x": [float(v) for v in x]}


def decode_state(doc: Any, n: int) -> Tuple[float, int, List[float]]:
    """``(t, k, x (n,))`` of a state document of an ``n``-state problem."""
    k = _step(doc, STATE_SCHEMA, ("t", "k", "x"))
    (t,) = _finite([doc["t"]], 1, f"{STATE_SCHEMA} t")
    return t, k, _finite(doc["x"], n, f"{STATE_SCHEMA} x")


def state_digest(doc: dict) -> str:
    """SHA-256 (hex) of the canonical JSON (sorted keys, no spaces, ASCII) of a state document: what
    an input names to answer that state (floats are written exactly, so the digest of a decoded
    document is that of the one signed)."""
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


class Input(NamedTuple):
    """A decoded input document: step ``k``, input ``u (p,)``, the :func:`state_digest` it answers."""

    k: int
    u: List[float]
    state: str


def input_document(k: int, u: Sequence[float], state: str) -> dict:
    """``{"schema": "agrefine.input/2", "k": plan step, "u": [u_1 … u_p], "state": digest}``: the
    input of step ``k`` for the state whose :func:`state_digest` is ``state``."""
    return {"schema": INPUT_SCHEMA, "k": int(k), "u": [float(v) for v in u], "state": str(state)}


def decode_input(doc: Any, p: int) -> Input:
    """The :class:`Input` of an input document of a problem with ``p`` inputs."""
    k = _step(doc, INPUT_SCHEMA, INPUT_KEYS[1:])
    state = _hex(doc["state"], _HEX64, f"{INPUT_SCHEMA} state")
    return Input(k, _finite(doc["u"], p, f"{INPUT_SCHEMA} u"), state)


class RunAnnouncement(NamedTuple):
    """A decoded ``agrefine.run/1``: whether the coordinator ``resumed`` a recorded run, and the
    ``simulator`` nonce it answers (``None``: none yet)."""

    problem_hash: str
    resumed: bool
    simulator: Optional[str]


def run_document(problem_hash: str, resumed: bool, simulator: Optional[str]) -> dict:
    """The ``agrefine.run/1`` announcement (the run id itself is the envelope's ``run``)."""
    return {"schema": RUN_SCHEMA, "problem_hash": str(problem_hash), "resumed": bool(resumed),
            "simulator": simulator}


def decode_run(doc: Any) -> RunAnnouncement:
    """The :class:`RunAnnouncement` of a run document."""
    doc = _keys_of(doc, RUN_SCHEMA, RUN_KEYS[1:])
    if not isinstance(doc["problem_hash"], str) or len(doc["problem_hash"]) > 128 \
            or not isinstance(doc["resumed"], bool):
        raise MessageFormatError(f"{RUN_SCHEMA}: problem_hash (a string) or resumed (true/false) malformed")
    return RunAnnouncement(doc["problem_hash"], doc["resumed"],
                           _hex(doc["simulator"], _HEX32, f"{RUN_SCHEMA} simulator", optional=True))


class Hello(NamedTuple):
    """A decoded ``agrefine.plant_hello/1``: the simulator's ``nonce``, the ``run`` it is in and
    the step ``k`` it holds (each ``None`` if none yet)."""

    nonce: str
    run: Optional[str]
    k: Optional[int]


def hello_document(nonce: str, run: Optional[str], k: Optional[int]) -> dict:
    """The simulator's ``agrefine.plant_hello/1``."""
    return {"schema": HELLO_SCHEMA, "nonce": str(nonce), "run": run, "k": None if k is None else int(k)}


def decode_hello(doc: Any) -> Hello:
    """The :class:`Hello` of a hello document."""
    doc = _keys_of(doc, HELLO_SCHEMA, HELLO_KEYS[1:])
    return Hello(_hex(doc["nonce"], _HEX32, f"{HELLO_SCHEMA} nonce"),
                 _hex(doc["run"], _HEX32, f"{HELLO_SCHEMA} run", optional=True),
                 None if doc["k"] is None else _step_value(doc["k"], HELLO_SCHEMA))


def unverified_envelope(doc: Any) -> Optional[Signed]:
    """The :class:`~agrefine.trust.signing.Signed` content of a parsed envelope, **signature not
    checked** (``agrefine topic echo``, reading a bag: nothing may act on it); ``None`` if
    ``doc`` is not an envelope. :class:`MessageFormatError` for a malformed payload."""
    # cryptography: slow to import, not for `agrefine solve`
    from ..trust.signing import ENVELOPE_KEYS, PAYLOAD_KEYS, Signed

    if not isinstance(doc, dict) or set(doc) != ENVELOPE_KEYS or not isinstance(doc["payload"], str):
        return None
    payload = loads_json(doc["payload"], what=f"payload of {str(doc['signer'])[:64]!r}")
    if not isinstance(payload, dict) or set(payload) != PAYLOAD_KEYS:
        raise MessageFormatError(f"payload of {str(doc['signer'])[:64]!r} is not a signed payload")
    return Signed(str(payload["signer"]), payload["seq"], payload["body"], str(payload["run"]))


class Pose(NamedTuple):
    """A robot's planar pose: the states ``x``, ``y`` (m) and ``theta`` (rad, the yaw about z) of
    robot ``name``, published in ``frame`` on ``topic``."""

    name: str
    x: str
    y: str
    theta: str
    frame: str
    topic: str


class Command(NamedTuple):
    """A robot's velocity command: the inputs ``linear`` (forward speed, m/s; the Twist's
    ``linear.x``) and ``angular`` (turn rate, rad/s; ``angular.z``), in ``frame`` on ``topic``."""

    name: str
    linear: str
    angular: str
    frame: str
    topic: str


def pose_topic(robot: str) -> str:
    """``<robot>/pose``: geometry_msgs/PoseStamped of the robot at each kτ (relative: in the graph's namespace)."""
    return f"{robot}/pose"


def command_topic(robot: str) -> str:
    """``<robot>/cmd_vel``: geometry_msgs/TwistStamped, the robot's input of step k."""
    return f"{robot}/cmd_vel"


def _robots_of(poses: Any, commands: Any, states: Sequence[str], units: Sequence[str], inputs: Sequence[str],
               input_units: Sequence[str], error: type, where: str) -> Tuple[List[Pose], List[Command]]:
    """The checked poses and commands of the tables ``{robot: {x, y, theta[, frame]}}`` and
    ``{robot: {linear, angular}}`` (see :func:`plant_poses`); ``error(where + reason)`` otherwise."""
    def fail(text: str):
        raise error(f"{where}{text}")

    def table(value: Any, what: str, fields: Sequence[str], optional: Sequence[str], names: Sequence[str],
              name_units: Sequence[str], wanted: Sequence[str]) -> List[Tuple[str, dict]]:
        if not isinstance(value, dict):
            fail(f"{what}: expected a mapping robot -> {{{', '.join(fields)}}}")
        taken, out = set(), []
        for robot, entry in value.items():
            robot = str(robot)
            if not _ROBOT_NAME.match(robot) or robot in RESERVED_ROBOT_NAMES:
                fail(f"{what}: robot {robot[:40]!r} is not a ROS name (a letter, then letters, digits, _; at "
                     f"most 64 characters) or is one of {', '.join(RESERVED_ROBOT_NAMES)}")
            if not isinstance(entry, dict) or not set(fields) <= set(entry) <= {*fields, *optional}:
                fail(f"{what} {robot}: expected keys {', '.join(fields)}"
                     + (f" (optional {', '.join(optional)})" if optional else ""))
            for key, unit in zip(fields, wanted):
                name = entry[key]
                if not isinstance(name, str) or name not in names:
                    fail(f"{what} {robot}: {key} {str(name)[:40]!r} is not one of the model's "
                         f"{'states' if what == 'poses' else 'inputs'}")
                if name in taken:
                    fail(f"{what} {robot}: {name} is declared twice (one {what[:-1]} per state or input)")
                taken.add(name)
                if name_units[list(names).index(name)] not in ("", unit):
                    fail(f"{what} {robot}: {key} {name} is in {name_units[list(names).index(name)]!r}, not {unit}")
            out.append((robot, entry))
        return out

    pose_list = []
    for robot, entry in table(poses, "poses", ("x", "y", "theta"), ("frame",), states, units, ("m", "m", "rad")):
        frame = entry.get("frame", POSE_FRAME)
        if not isinstance(frame, str) or not _FRAME.match(frame):
            fail(f"poses {robot}: frame {str(frame)[:40]!r} is not a frame id")
        pose_list.append(Pose(robot, entry["x"], entry["y"], entry["theta"], frame, pose_topic(robot)))
    command_list = []
    for robot, entry in table(commands, "commands", ("linear", "angular"), (), inputs, input_units,
                              ("m/s", "rad/s")):
        if robot not in {p.name for p in pose_list}:
            fail(f"commands {robot}: no pose declared for this robot")
        command_list.append(Command(robot, entry["linear"], entry["angular"], f"{robot}/base_link",
                                    command_topic(robot)))
    return pose_list, command_list


def plant_poses(system) -> Tuple[List[Pose], List[Command]]:
    """The robots a :class:`~agrefine.systems.System` declares in ``params`` (see the module):
    ``poses`` ``{robot: {x, y, theta[, frame]}}`` of its states (m, m, rad; each state in one pose
    at most) and ``commands`` ``{robot: {linear, angular}}`` of its inputs (m/s, rad/s), for robots
    with a pose. :class:`~agrefine.errors.ProblemError` naming the first problem otherwise."""
    params = system.params or {}
    return _robots_of(params.get("poses", {}), params.get("commands", {}), system.states, system.units,
                      system.inputs, system.input_units, ProblemError, "system.params ")


class PlantLayout(NamedTuple):
    """A decoded layout: the array element names and units, and each state's typed topic.

    state_names, state_units: ``(n + 2,)`` (``t``, ``k``, the states); input_names,
    input_units: ``(p + 1,)`` (``k``, the inputs); states: ``(n,)`` dicts of
    :data:`~agrefine.wire.schema.LAYOUT_STATE_KEYS`; poses, commands: the robots'
    (:class:`Pose`, :class:`Command`; see :func:`plant_poses`).
    """

    problem_hash: str
    state_names: List[str]
    state_units: List[str]
    input_names: List[str]
    input_units: List[str]
    states: List[dict]
    poses: List[Pose]
    commands: List[Command]


def layout_document(problem_hash: str, system) -> dict:
    """The ``agrefine.plant_layout/2`` document of a :class:`~agrefine.systems.System` (see the module)."""
    poses, commands = plant_poses(system)
    return {"schema": LAYOUT_SCHEMA, "problem_hash": str(problem_hash),
            "state": {"dim": STATE_DIM, "names": ["t", "k", *system.states], "units": ["s", "", *system.units]},
            "input": {"dim": INPUT_DIM, "names": ["k", *system.inputs], "units": ["", *system.input_units]},
            "states": [{"name": name, "unit": unit, "kind": kind, "topic": state_topic(name)}
                       for name, unit, kind in zip(system.states, system.units, system.state_kinds)],
            "poses": [p._asdict() for p in poses], "commands": [c._asdict() for c in commands]}


def _keys(doc: Any, keys: Sequence[str], what: str) -> dict:
    if not isinstance(doc, dict) or set(doc) != set(keys):
        raise MessageFormatError(f"{LAYOUT_SCHEMA} {what}: expected an object with keys {', '.join(keys)}")
    return doc


def _names(values: Any, what: str, count: Optional[int] = None) -> List[str]:
    if not isinstance(values, list) or (count is not None and len(values) != count):
        got = len(values) if isinstance(values, list) else type(values).__name__
        raise MessageFormatError(f"{LAYOUT_SCHEMA} {what}: expected a list of {count or 'some'} strings, got {got}")
    for v in values:
        if not isinstance(v, str) or len(v) > LAYOUT_MAX_NAME:
            raise MessageFormatError(f"{LAYOUT_SCHEMA} {what}: {repr(v)[:40]} is not a string of at most "
                                     f"{LAYOUT_MAX_NAME} characters")
    return list(values)


def _array(doc: Any, dim: str, head: Sequence[str], what: str) -> Tuple[List[str], List[str]]:
    doc = _keys(doc, LAYOUT_ARRAY_KEYS, what)
    if doc["dim"] != dim:
        raise MessageFormatError(f"{LAYOUT_SCHEMA} {what}: dim is {str(doc['dim'])[:40]!r}, not {dim!r}")
    names = _names(doc["names"], f"{what} names")
    if names[:len(head)] != list(head) or len(set(names)) != len(names):
        raise MessageFormatError(f"{LAYOUT_SCHEMA} {what} names: must start with {', '.join(head)} and be distinct")
    return names, _names(doc["units"], f"{what} units", len(names))


def decode_layout(text: Union[str, bytes, dict], states: Optional[Sequence[str]] = None,
                  inputs: Optional[Sequence[str]] = None) -> PlantLayout:
    """The :class:`PlantLayout` of a layout document (JSON text, at most :data:`LAYOUT_MAX_BYTES`,
    or an already bounded-parsed object); with ``states`` / ``inputs`` the names must be those.
    :class:`MessageFormatError` for anything else."""
    doc = text if isinstance(text, dict) else loads_json(text, max_bytes=LAYOUT_MAX_BYTES, max_depth=4,
                                                         what=LAYOUT_SCHEMA)
    if not isinstance(doc, dict) or doc.get("schema") != LAYOUT_SCHEMA:
        schema = doc.get("schema") if isinstance(doc, dict) else None
        raise MessageFormatError(f"not an {LAYOUT_SCHEMA} document (schema {str(schema)[:40]!r})")
    _keys(doc, LAYOUT_KEYS, "document")
    if not isinstance(doc["problem_hash"], str) or len(doc["problem_hash"]) > LAYOUT_MAX_NAME:
        raise MessageFormatError(f"{LAYOUT_SCHEMA} problem_hash: not a string of at most {LAYOUT_MAX_NAME} characters")
    state_names, state_units = _array(doc["state"], STATE_DIM, ("t", "k"), "state")
    input_names, input_units = _array(doc["input"], INPUT_DIM, ("k",), "input")
    for given, names, what in ((states, state_names[2:], "state"), (inputs, input_names[1:], "input")):
        if given is not None and names != list(given):
            raise MessageFormatError(f"{LAYOUT_SCHEMA} {what} names {names[:8]} are not the problem's "
                                     f"{list(given)[:8]}")
    typed = doc["states"]
    if not isinstance(typed, list) or len(typed) != len(state_names) - 2:
        raise MessageFormatError(f"{LAYOUT_SCHEMA} states: expected one entry per state ({len(state_names) - 2})")
    entries = []
    for i, entry in enumerate(typed):
        entry = _keys(entry, LAYOUT_STATE_KEYS, f"states[{i}]")
        fields = _names([entry[key] for key in LAYOUT_STATE_KEYS], f"states[{i}]")
        if fields[0] != state_names[2 + i] or fields[1] != state_units[2 + i]:
            raise MessageFormatError(f"{LAYOUT_SCHEMA} states[{i}]: name and unit differ from the state array's")
        try:
            topic = state_topic(fields[0])
        except ValueError as exc:
            raise MessageFormatError(f"{LAYOUT_SCHEMA} states[{i}]: {exc}") from None
        if fields[2] not in STATE_KINDS or fields[3] != topic:
            raise MessageFormatError(f"{LAYOUT_SCHEMA} states[{i}]: kind {fields[2][:40]!r} (one of "
                                     f"{', '.join(STATE_KINDS)}) or topic {fields[3][:40]!r} (not {topic}) wrong")
        entries.append(dict(zip(LAYOUT_STATE_KEYS, fields)))
    return _robots(doc, PlantLayout(doc["problem_hash"], state_names, state_units, input_names, input_units,
                                    entries, [], []))


def _robots(doc: dict, layout: PlantLayout) -> PlantLayout:
    """``layout`` with the document's poses and commands, checked as :func:`plant_poses` checks a model's."""
    tables = {}
    for what, keys in (("poses", LAYOUT_POSE_KEYS), ("commands", LAYOUT_COMMAND_KEYS)):
        entries = doc[what]
        if not isinstance(entries, list) or len(entries) > len(layout.state_names):
            raise MessageFormatError(f"{LAYOUT_SCHEMA} {what}: expected a list of at most "
                                     f"{len(layout.state_names)} entries")
        table = {}
        for i, entry in enumerate(entries):
            entry = _keys(entry, keys, f"{what}[{i}]")
            _names(list(entry.values()), f"{what}[{i}]")
            table[entry["name"]] = {k: entry[k] for k in keys[1:-1] if k != "frame" or what == "poses"}
        if len(table) != len(entries):
            raise MessageFormatError(f"{LAYOUT_SCHEMA} {what}: a robot is listed twice")
        tables[what] = table
    poses, commands = _robots_of(tables["poses"], tables["commands"], layout.state_names[2:],
                                 layout.state_units[2:], layout.input_names[1:], layout.input_units[1:],
                                 MessageFormatError, f"{LAYOUT_SCHEMA} ")
    for what, keys, decoded in (("poses", LAYOUT_POSE_KEYS, poses), ("commands", LAYOUT_COMMAND_KEYS, commands)):
        if [list(e) for e in decoded] != [[e[k] for k in keys] for e in doc[what]]:
            raise MessageFormatError(f"{LAYOUT_SCHEMA} {what}: a frame or topic is not the one its robot's name gives")
    return layout._replace(poses=poses, commands=commands)
