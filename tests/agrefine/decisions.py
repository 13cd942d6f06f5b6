"""Fingerprints of everything the refinement decides, for bit-for-bit comparisons across versions.

A case is a problem (a config file or the generated 16-room building) with optional setting
overrides; its fingerprint (:func:`fingerprint`) holds, per subsystem, the status, refinement
and input sequences, evaluation and cache-hit counts, valid symbols per step, and a SHA-256 of
every step's symbol bounds, levels, ids, chosen inputs, input values, ``min_cost`` input sets
and reach cache (all arrays' raw bytes), of the composed guaranteed region and of the controller
documents (``seconds`` and the problem hash left out).
``decisions_reference.json`` holds the reference fingerprints: those of the plain numpy code before the
compiled kernels and fast paths, which must reproduce them bit for bit. They were written by

    PYTHONPATH=EXPORT/ros2_pkgs/agrefine:EXPORT/sim python tests/agrefine/decisions.py --write FILE

with ``EXPORT`` a ``git archive`` export of that code (which commit: ``CHANGELOG.md``).
"""
from __future__ import annotations

import copy
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
STORED = Path(__file__).with_name("decisions_reference.json")

#: name -> (config file or "rooms16", {section: {key: value}} overrides)
CASES = {
    "building8": ("building8.yaml", {}),
    "building8_paper": ("building8_paper.yaml", {}),
    "building8_centralized": ("building8_centralized.yaml", {}),
    "robots3": ("robots3.yaml", {}),
    "rooms16": ("rooms16", {}),
    "building8_exhaustive": ("building8.yaml", {"refinement": {"input_search": "exhaustive"}}),
    "building8_ordered": ("building8.yaml", {"refinement": {"input_search": "ordered"}}),
    "building8_aimed": ("building8.yaml", {"refinement": {"input_search": "aimed"}}),
    "building8_paper_aimed": ("building8_paper.yaml", {"refinement": {"input_search": "aimed"}}),
    "building8_min_cost": ("building8.yaml", {"controller": {"choice": "min_cost"}}),
    "building8_tube": ("building8.yaml", {"reach": {"operator": "tube"}}),
    "building8_overshoot": ("building8.yaml", {"refinement": {"split_dims": "overshoot"}}),
    "building8_refine_inputs": ("building8.yaml", {"refinement": {"refine_inputs": True}}),
}


def problem_of(case: str):
    from agrefine.problem import problem_from_dict

    source, overrides = CASES[case]
    if source == "rooms16":
        from agrefine_sim.generate import building_problem

        raw = building_problem(16)
    else:
        raw = yaml.safe_load((ROOT / "config" / source).read_text())
    raw = copy.deepcopy(raw)
    for section, values in overrides.items():
        raw.setdefault(section, {})
        raw[section] = dict(raw[section] or {}, **values)
    return problem_from_dict(raw, source=str(ROOT / "config" / source) if source != "rooms16" else "")


def _digest(arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _document(doc: dict) -> dict:
    """A controller document without ``seconds`` and the problem hash (it digests the model's source
    file, so it changes with any edit of the model's code)."""
    doc = {k: v for k, v in doc.items() if k != "seconds"}
    doc["problem"] = {k: v for k, v in doc["problem"].items() if k != "hash"}
    return doc


def fingerprint(case: str) -> dict:
    """The fingerprint of one case (JSON-able)."""
    from agrefine.solve import solve_problem
    from agrefine.wire.controller import controller_document

    out = solve_problem(problem_of(case))
    subs = []
    for r in out["results"]:
        arrays = []
        for p in r.steps:
            c = p.cache
            arrays += [p.lo, p.hi, p.level, p.ids, p.choice, np.asarray(p.inputs),
                       np.zeros(0, bool) if p.valid_inputs is None else p.valid_inputs]
            arrays += [getattr(c, name) for name in ("sym", "z_up", "z_low", "inp", "lo", "hi", "raw_lo", "raw_hi",
                                                     "empty")]
        subs.append({"name": r.name, "status": r.status, "reason": r.reason,
                     "refinement_sequence": list(r.refinement_sequence), "input_sequence": list(r.input_sequence),
                     "evaluations": r.evaluations, "cache_hits": r.cache_hits, "out_of_domain": r.out_of_domain,
                     "valid_symbols": {str(k): v for k, v in r.valid_symbols.items()}, "arrays": _digest(arrays)})
    region = json.dumps(out["guaranteed_region"], sort_keys=True, default=str)
    docs = json.dumps([_document(controller_document(r)) for r in out["results"]], sort_keys=True)
    return {"subsystems": subs, "composition_error": out["composition_error"],
            "region": hashlib.sha256(region.encode()).hexdigest(),
            "controller_documents": hashlib.sha256(docs.encode()).hexdigest()}


def main(argv) -> int:
    if len(argv) != 2 or argv[0] != "--write":
        print("usage: decisions.py --write FILE", file=sys.stderr)
        return 2
    prints = {case: fingerprint(case) for case in CASES}
    Path(argv[1]).write_text(json.dumps(prints, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
