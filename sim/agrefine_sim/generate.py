"""Generated problem files: N-room buildings of the kind of ``config/building8.yaml``.

The building is a ``2 x N/2`` grid: column ``c = 0 … N/2-1`` holds room ``2c+1`` on
the top row and room ``2c+2`` on the bottom row. Physics and coefficients are those
of ``config/building8.yaml``. The 8-room door/wall pattern is repeated every 4
columns (``c mod 4``)::

    c mod 4:     0     1     2     3        (then the next block of 4 columns)
    top:         o  D  o  D  o  |  o  |
                 |     |     D     D
    bottom:      o  D  o  D  o  |  o  |

i.e. columns ``c mod 4 ∈ {0, 1}`` have a wall between their two rooms and doors to
the right, columns ``c mod 4 ∈ {2, 3}`` an inner door and walls to the right (a
block of 8 rooms is separated from the next one by walls). End columns have 2
exterior walls, the others 1. Room-6-style mixed ventilation (``0.75 u6 + 0.25 u8``)
is dropped by default (``mixing="none"``, for every N, so that all sizes share one
physics; for ``N = 8`` this is the only difference from ``config/building8.yaml``) or
repeated in every complete block of 8 rooms (``mixing="periodic"``: for ``N = 8`` the
system is then exactly that of ``config/building8.yaml``; the column holding room 6 then
sees ``0.25 u8`` as a foreign input and column C3 fails with 5 input values; with 9 it
is solved for N = 8 but C3 and C7 still fail for N = 16).

Plan (``4`` steps from ``[28, 30]^N``): column ``c`` has gradient level
``L = floor(4 c / (N/2)) ∈ {0 … 3}`` (left to right); it stays in ``[28, 30]`` until step
``3 - L`` and then descends one coarse cell (2 °C) per step, ending in
``[26 - 2L, 28 - 2L]``. For ``N = 8`` this is the paper's plan.

Decomposition: one subsystem per column, ``C<c+1>``, controlling its two rooms with
their own two inputs (so the ``I^c`` and ``J`` sets are a partition). Columns whose
rooms are linked by an *inner wall* (``c mod 4 ∈ {0, 1}``: weak vertical coupling,
strong door coupling sideways) also observe the door-connected rooms of the column
to their right, like S4/S5 of the paper observe a door neighbour; the others observe
nothing (``observe="none"``: no subsystem observes anything; also solvable, and
5-10x fewer evaluations for the wall-split columns, whose symbols are then 2-D, not 4-D).
Measured (``max_depth`` 4, 5 inputs per dimension): every subsystem is solved for
``N = 8, 16, 32`` with either ``observe`` setting — but with ``door-right`` the valid
sets of an observer and of the column it observes stop overlapping from ``N = 32`` on,
so the guaranteed region is empty there.

``style="blocks"`` (the default when ``N`` is a multiple of 8) instead repeats the
paper's building block by block: the layout above with ``mixing="periodic"``, the
paper's plan in every block, and the paper's decomposition in every block (``B<b>S1``
… ``B<b>S5``: two-room subsystems plus the single-room S4/S5 observing a door
neighbour; S2-type subsystems with 9 input values per dimension as in
``config/building8.yaml``). For ``N = 8`` it is exactly ``config/building8.yaml``;
measured: every subsystem solved and a non-empty guaranteed region for every ``N``
up to 256, with 515 evaluations per block.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import asdict
from pathlib import Path

import yaml

from agrefine.problem.settings import AG1_OPERATORS, ReachSettings, RefinementSettings

__all__ = ["building_layout", "building_plan", "building_subsystems", "block_plan", "block_subsystems",
           "building_problem", "write_problem", "main"]

COEFFICIENTS = {"a_door": 3.0e-5, "a_wall": 1.0e-5, "a_floor": 1.0e-5, "a_ceiling": 1.0e-5,
                "a_outside": 1.0e-5, "b": 2.0e-4, "c": 1.0e-13, "valid_above": 16.0}
MIXINGS = ("none", "periodic")
OBSERVE = ("door-right", "none")
STYLES = ("blocks", "columns")
# The settings written out in generated files (the others are left to their defaults).
REACH_KEYS = ("method", "operator", "signs", "rk4_steps", "margin")
REFINEMENT_KEYS = ("max_depth", "split", "queue", "input_order")
# The paper's decomposition of one block of 8 rooms (room numbers within the block) and
# its input values per dimension (config/building8.yaml: 9 for the S2 of rooms 4 and 6).
PAPER_BLOCK = [("S1", [1, 3], [], 5), ("S2", [4, 6], [], 9), ("S3", [7, 8], [], 5), ("S4", [2], [4], 5),
               ("S5", [5], [6], 5)]


def _check_rooms(rooms):
    if isinstance(rooms, bool) or not isinstance(rooms, int):
        raise ValueError(f"rooms: expected an integer, got {rooms!r}")
    if rooms < 4 or rooms % 2:
        raise ValueError(f"rooms: need an even number ≥ 4 (a 2 x N/2 grid), got {rooms}")


def _top(c):
    return 2 * c + 1


def _bottom(c):
    return 2 * c + 2


def building_layout(rooms: int, mixing: str = "none") -> dict:
    """``system.params`` of :func:`agrefine_sim.building.building` for an N-room building.

    Returns ``{rooms, doors, walls, exterior_walls, ventilation, a_door, …}`` (rooms are
    the integers ``1 … N``; coefficients in 1/s, ``valid_above`` in °C).
    """
    _check_rooms(rooms)
    if mixing not in MIXINGS:
        raise ValueError(f"mixing: one of {', '.join(MIXINGS)}, not {mixing!r}")
    cols = rooms // 2
    doors, walls = [], []
    for c in range(cols):
        inner_door = c % 4 in (2, 3)
        (doors if inner_door else walls).append([_top(c), _bottom(c)])
        if c + 1 < cols:
            side = doors if c % 4 in (0, 1) else walls
            side.append([_top(c), _top(c + 1)])
            side.append([_bottom(c), _bottom(c + 1)])
    # Same listing order as config/building8.yaml: rows first, then columns.
    doors.sort(key=lambda p: (p[1] - p[0] == 1, p[0] % 2 == 0, p[0]))
    walls.sort(key=lambda p: (p[1] - p[0] != 1, p[0]))
    exterior = {_top(c): (2 if c in (0, cols - 1) else 1) for c in range(cols)}
    exterior.update({_bottom(c): (2 if c in (0, cols - 1) else 1) for c in range(cols)})
    exterior = dict(sorted(exterior.items()))
    ventilation = {}
    if mixing == "periodic":
        for block in range(rooms // 8):
            six, eight = 8 * block + 6, 8 * block + 8
            ventilation[six] = {six: 0.75, eight: 0.25}
    params = {"rooms": list(range(1, rooms + 1)), "doors": doors, "walls": walls, "exterior_walls": exterior}
    if ventilation:
        params["ventilation"] = ventilation
    params.update(COEFFICIENTS)
    return params


def _level(c: int, cols: int) -> int:
    return (4 * c) // cols


def building_plan(rooms: int, steps: int = 4) -> list:
    """The plan ``σ^0 … σ^steps`` as a list of ``{"T<room>": [lo, hi]}`` (°C).

    Column ``c`` descends 2 °C per step from step ``steps - 1 - L`` on, ``L`` its level.
    """
    _check_rooms(rooms)
    cols = rooms // 2
    plan = []
    for k in range(steps + 1):
        cell = {}
        for c in range(cols):
            d = max(0, k - (steps - 1 - _level(c, cols)))
            for room in (_top(c), _bottom(c)):
                cell[f"T{room}"] = [28 - 2 * d, 30 - 2 * d]
        plan.append(dict(sorted(cell.items(), key=lambda kv: int(kv[0][1:]))))
    return plan


def building_subsystems(rooms: int, observe: str = "door-right", input_values: int = 5) -> list:
    """One subsystem per column (``C1 … C<N/2>``), in the problem-file form."""
    _check_rooms(rooms)
    if observe not in OBSERVE:
        raise ValueError(f"observe: one of {', '.join(OBSERVE)}, not {observe!r}")
    cols = rooms // 2
    subs = []
    for c in range(cols):
        mine = [_top(c), _bottom(c)]
        observed = []
        if observe == "door-right" and c % 4 in (0, 1) and c + 1 < cols:
            observed = [_top(c + 1), _bottom(c + 1)]
        subs.append({"name": f"C{c + 1}", "controlled": [f"T{r}" for r in mine],
                     "observed": [f"T{r}" for r in observed], "inputs": [f"u{r}" for r in mine],
                     "input_values": input_values})
    return subs


def block_plan(rooms: int) -> list:
    """The paper's plan repeated in every block of 8 rooms."""
    base = building_plan(8)
    return [{f"T{8 * b + int(name[1:])}": iv for b in range(rooms // 8) for name, iv in cell.items()}
            for cell in base]


def block_subsystems(rooms: int) -> list:
    """The paper's five subsystems in every block of 8 rooms (``B<b>S1`` … ``B<b>S5``)."""
    subs = []
    for b in range(rooms // 8):
        o = 8 * b
        for name, ctrl, obs, values in PAPER_BLOCK:
            subs.append({"name": f"B{b + 1}{name}", "controlled": [f"T{o + r}" for r in ctrl],
                         "observed": [f"T{o + r}" for r in obs], "inputs": [f"u{o + r}" for r in ctrl],
                         "input_values": values})
    return subs


def building_problem(rooms: int, mixing: str = "none", observe: str = "door-right", input_values: int = 5,
                     max_depth: int = RefinementSettings.max_depth, operator: str = ReachSettings.operator,
                     style: str = None) -> dict:
    """A complete problem mapping (schema ``agrefine/problem-1``) for an N-room building.

    ``style``: ``blocks`` (default for N a multiple of 8; ignores mixing, observe and
    input_values) or ``columns``.
    """
    _check_rooms(rooms)
    style = style or ("blocks" if rooms % 8 == 0 else "columns")
    if style not in STYLES:
        raise ValueError(f"style: one of {', '.join(STYLES)}, not {style!r}")
    if style == "blocks":
        if rooms % 8:
            raise ValueError(f"rooms: style 'blocks' needs a multiple of 8, got {rooms}")
        doc = _problem(rooms, building_layout(rooms, "periodic"), block_plan(rooms), block_subsystems(rooms),
                       max_depth, operator, f"generated {rooms}-room building: the paper's 8-room block x {rooms // 8}")
        return doc
    return _problem(rooms, building_layout(rooms, mixing), building_plan(rooms),
                    building_subsystems(rooms, observe, input_values), max_depth, operator,
                    f"generated {rooms}-room building (2 x {rooms // 2}), column subsystems, "
                    f"mixing={mixing}, observe={observe}")


def _problem(rooms, params, plan, subsystems, max_depth, operator, description) -> dict:
    return {
        "format": "agrefine/problem-1",
        "name": f"building{rooms}",
        "description": description,
        "system": {"model": "agrefine_sim.building:building", "params": params},
        "sampling_period": 1800,
        "state_space": {"lower": 20, "upper": 30, "cells": 5},
        "inputs": {"lower": -1, "upper": 0},
        "disturbances": {"lower": [15, 26, 28, 37], "upper": [16, 28, 30, 37]},
        "plan": plan,
        "subsystems": subsystems,
        "reach": _settings(ReachSettings(operator=operator), REACH_KEYS),
        "refinement": _settings(RefinementSettings(max_depth=max_depth), REFINEMENT_KEYS),
    }


def _settings(settings, keys) -> dict:
    """The ``keys`` of a settings object as a problem-file mapping."""
    values = asdict(settings)
    return {key: values[key] for key in keys}


class _FlowList(list):
    """A list dumped in YAML flow style (``[a, b]``)."""


class _FlowDict(dict):
    """A mapping dumped in YAML flow style (``{a: b}``)."""


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(_FlowList, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True))
_Dumper.add_representer(_FlowDict, lambda d, v: d.represent_mapping("tag:yaml.org,2002:map", v.items(),
                                                                     flow_style=True))


def _flowify(doc: dict) -> dict:
    out = dict(doc)
    params = dict(doc["system"]["params"])
    for key in ("rooms", "doors", "walls"):
        params[key] = _FlowList(_FlowList(v) if isinstance(v, list) else v for v in params[key])
    params["exterior_walls"] = _FlowDict(params["exterior_walls"])
    if "ventilation" in params:
        params["ventilation"] = _FlowDict({k: _FlowDict(v) for k, v in params["ventilation"].items()})
    out["system"] = {"model": doc["system"]["model"], "params": params}
    for key in ("state_space", "inputs", "reach", "refinement"):
        out[key] = _FlowDict(doc[key])
    out["disturbances"] = _FlowDict({k: _FlowList(v) for k, v in doc["disturbances"].items()})
    out["plan"] = [_FlowDict({k: _FlowList(v) for k, v in cell.items()}) for cell in doc["plan"]]
    out["subsystems"] = [_FlowDict({k: _FlowList(v) if isinstance(v, list) else v for k, v in s.items()})
                         for s in doc["subsystems"]]
    return out


def dump_problem(doc: dict) -> str:
    """The problem mapping as YAML text, in the layout of ``config/building8.yaml``."""
    header = (f"# Generated by `agrefine generate building --rooms {len(doc['system']['params']['rooms'])}`"
              f" (agrefine_sim.generate); see that module's docstring for the layout, plan and decomposition.\n")
    return header + yaml.dump(_flowify(doc), Dumper=_Dumper, sort_keys=False, width=120, allow_unicode=True)


def write_problem(doc: dict, path) -> Path:
    """Write :func:`dump_problem` of ``doc`` to ``path`` (parents created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dump_problem(doc))
    return path


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="agrefine generate", description="Generate problem files.")
    subs = parser.add_subparsers(dest="kind", metavar="KIND")
    p = subs.add_parser("building", help="N-room building (2 x N/2 grid) of the kind of config/building8.yaml")
    p.add_argument("--rooms", type=int, required=True, metavar="N", help="number of rooms (even, ≥ 4)")
    p.add_argument("-o", "--output", metavar="FILE", help="write here (default: standard output)")
    p.add_argument("--mixing", choices=MIXINGS, default="none",
                   help="room-6-style mixed ventilation in every block of 8 rooms, or none (default: none)")
    p.add_argument("--observe", choices=OBSERVE, default="door-right",
                   help="observed neighbours of wall-split columns (default: door-right)")
    p.add_argument("--input-values", type=int, default=5, metavar="M", help="input values per dimension (default 5)")
    p.add_argument("--max-depth", type=int, default=RefinementSettings.max_depth, metavar="D",
                   help=f"refinement.max_depth (default {RefinementSettings.max_depth})")
    p.add_argument("--style", choices=STYLES, default=None,
                   help="blocks: the paper's building repeated per 8 rooms (default for N %% 8 == 0); "
                        "columns: one subsystem per column")
    p.add_argument("--operator", choices=AG1_OPERATORS, default=ReachSettings.operator,
                   help="reach.operator: exact (whole system) or tube (subsystem against a reach tube)")
    return parser


def main(argv=None) -> int:
    """``agrefine generate building --rooms N [-o FILE]``; exit 0, or 2 on a user error."""
    parser = _parser()
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # argparse exits 2 on bad arguments, 0 on -h
        return int(exc.code or 0)
    if args.kind != "building":
        parser.print_help(sys.stderr)
        return 2
    if args.input_values < 1 or args.max_depth < 0:
        print("agrefine generate: error: --input-values must be ≥ 1 and --max-depth ≥ 0", file=sys.stderr)
        return 2
    try:
        doc = building_problem(args.rooms, args.mixing, args.observe, args.input_values, args.max_depth,
                               args.operator, args.style)
    except ValueError as exc:
        print(f"agrefine generate: error: {exc}", file=sys.stderr)
        return 2
    if args.output:
        path = write_problem(doc, args.output)
        print(f"agrefine generate: wrote {path} ({args.rooms} rooms, {len(doc['subsystems'])} subsystems)",
              file=sys.stderr)
    else:
        sys.stdout.write(dump_problem(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
