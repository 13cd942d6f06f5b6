"""Schema strings of the agrefine documents, their JSON keys, and the JSON text helpers."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

from ..errors import ProblemError
from ..io.bounded import JSON_MAX_DEPTH, nesting_depth

__all__ = ["WireError", "SCHEMA_PREFIX", "CONTROLLER_SCHEMA", "CONTROLLER_SETS_SCHEMA", "CONTROLLER_LASSO_SCHEMA",
           "VALID_SETS_SCHEMA",
           "COMPOSED_SCHEMA", "VERDICT_SCHEMA", "RUN_SUMMARY_SCHEMA", "STATE_SCHEMA", "INPUT_SCHEMA",
           "RUN_SCHEMA", "HELLO_SCHEMA", "RUN_KEYS", "HELLO_KEYS", "INPUT_KEYS", "LAYOUT_SCHEMA", "LAYOUT_KEYS",
           "LAYOUT_ARRAY_KEYS", "LAYOUT_STATE_KEYS", "LAYOUT_POSE_KEYS", "LAYOUT_COMMAND_KEYS", "CONTROLLER_KEYS",
           "CONTROLLER_SETS_KEYS",
           "VALID_SETS_KEYS", "REGION_KEYS", "COMPOSED_KEYS", "STEP_VERDICT_KEYS",
           "STEP_VERDICT_OPTIONAL_KEYS", "FINAL_VERDICT_KEYS", "FINAL_VERDICT_OPTIONAL_KEYS",
           "RUN_SUMMARY_KEYS", "RUN_PROGRESS_KEYS", "RUN_POSITION_KEYS", "SUBSYSTEM_SUMMARY_KEYS",
           "TRAJECTORY_FILE", "SUMMARY_FILE",
           "dumps", "loads", "write_json", "schema_of", "expect_schema"]


class WireError(ProblemError):
    """A document that is not JSON, has another schema, or lacks a key."""


SCHEMA_PREFIX = "agrefine."
CONTROLLER_SCHEMA = "agrefine.controller/1"
#: A controller with a set of valid inputs per symbol (``controller.choice: min_cost``).
CONTROLLER_SETS_SCHEMA = "agrefine.controller/2"
#: A controller of a lasso plan (``"plan": {"prefix", "cycle"}``, a step per position), with a set of
#: valid inputs per symbol iff it has the key ``"controller"``.
CONTROLLER_LASSO_SCHEMA = "agrefine.controller/3"
VALID_SETS_SCHEMA = "agrefine.valid_sets/1"
COMPOSED_SCHEMA = "agrefine.composed/1"
VERDICT_SCHEMA = "agrefine.verdict/1"
RUN_SUMMARY_SCHEMA = "agrefine.run_summary/1"
STATE_SCHEMA = "agrefine.state/1"
#: input/2: the input names the digest of the state it answers (input/1 did not).
INPUT_SCHEMA = "agrefine.input/2"
#: The coordinator's announcement of its run (the run id is the envelope's ``run``).
RUN_SCHEMA = "agrefine.run/1"
#: The simulator's nonce (and the run it is in), what a run announcement must answer.
HELLO_SCHEMA = "agrefine.plant_hello/1"
#: plant_layout/2: the robots' poses and commands (``poses``, ``commands``; /1 had neither).
LAYOUT_SCHEMA = "agrefine.plant_layout/2"

CONTROLLER_KEYS = ("schema", "problem", "states", "inputs", "subsystems", "plan", "subsystem",
                   "status", "reason", "refinement_sequence", "evaluations", "cache_hits",
                   "seconds", "steps")
CONTROLLER_SETS_KEYS = CONTROLLER_KEYS + ("controller",)
VALID_SETS_KEYS = ("schema", "subsystem", "problem_hash", "status", "dims", "steps")
REGION_KEYS = ("count", "volume_fraction", "boxes", "factors")
COMPOSED_KEYS = ("schema", "problem_hash", "subsystems", "guaranteed_region")
STEP_VERDICT_KEYS = ("schema", "step", "t", "in_cell", "margin", "final")
#: ``position``: the plan position of the step (a lasso plan's steps only).
STEP_VERDICT_OPTIONAL_KEYS = ("source", "position")
FINAL_VERDICT_KEYS = ("schema", "problem_hash", "final", "reason")
#: A finite plan's verdict lists its steps (``steps_checked``, ``unverified_steps``); a lasso plan's, whose
#: runs may be any length, gives them as inclusive ranges ``[first, last]`` (``checked_ranges``,
#: ``unverified_ranges``) instead.
FINAL_VERDICT_OPTIONAL_KEYS = ("steps_checked", "unverified_steps", "worst_margin",
                               "resumed_from_step", "checked_ranges", "unverified_ranges")
RUN_SUMMARY_KEYS = ("schema", "problem", "final", "steps", "states", "subsystems",
                    "guaranteed_region", "progress", "positions")
#: ``progress`` of a run summary: the steps checked so far, over the whole run.
RUN_PROGRESS_KEYS = ("first_step", "last_step", "last_run_step", "steps_checked", "worst_margin",
                     "steps_outside")
#: An entry of ``positions``: the steps checked at one plan position, over the whole run.
RUN_POSITION_KEYS = ("position", "steps", "violations", "worst_margin", "worst_step")
INPUT_KEYS = ("schema", "k", "u", "state")
RUN_KEYS = ("schema", "problem_hash", "resumed", "simulator")
HELLO_KEYS = ("schema", "nonce", "run", "k")
LAYOUT_KEYS = ("schema", "problem_hash", "state", "input", "states", "poses", "commands")
LAYOUT_ARRAY_KEYS = ("dim", "names", "units")
LAYOUT_STATE_KEYS = ("name", "unit", "kind", "topic")
LAYOUT_POSE_KEYS = ("name", "x", "y", "theta", "frame", "topic")
LAYOUT_COMMAND_KEYS = ("name", "linear", "angular", "frame", "topic")
SUBSYSTEM_SUMMARY_KEYS = ("status", "reason", "evaluations", "refinement_sequence", "seconds")

TRAJECTORY_FILE = "trajectory.csv"
SUMMARY_FILE = "summary.json"


def dumps(doc: dict, indent: Optional[int] = None) -> str:
    """JSON text of a document."""
    return json.dumps(doc, indent=indent)


def write_json(path, doc: dict, indent: Optional[int] = 1) -> Path:
    """Write ``doc`` to ``path`` atomically (a reader never sees half a file); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(dumps(doc, indent=indent))
    tmp.replace(path)
    return path


def loads(text: str) -> dict:
    """The JSON object of ``text``; :class:`WireError` if it is not one, or if it nests deeper
    than :data:`agrefine.io.bounded.JSON_MAX_DEPTH` (checked before parsing: no ``RecursionError``)."""
    raw = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else bytes(text)
    depth = nesting_depth(raw)
    if depth > JSON_MAX_DEPTH:
        raise WireError(f"not accepted: nested {depth} deep, more than {JSON_MAX_DEPTH}")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise WireError(f"not JSON ({exc.msg} at line {exc.lineno})") from None
    except (ValueError, UnicodeDecodeError) as exc:  # an integer of more than 4300 digits, not UTF-8
        raise WireError(f"not accepted: {str(exc)[:200]}") from None
    if not isinstance(doc, dict):
        raise WireError(f"not a JSON object: {type(doc).__name__}")
    return doc


def schema_of(doc: Any) -> Optional[str]:
    """The ``"schema"`` of an agrefine document, or ``None`` if ``doc`` is not one."""
    schema = doc.get("schema") if isinstance(doc, dict) else None
    return schema if isinstance(schema, str) and schema.startswith(SCHEMA_PREFIX) else None


def expect_schema(doc: dict, schema: str) -> None:
    """Raise :class:`WireError` unless ``doc["schema"] == schema``."""
    if doc.get("schema") != schema:
        raise WireError(f"schema is {doc.get('schema')!r}, expected {schema!r}")
