"""Controller files: one versioned JSON document per subsystem, and the local runtime controller.

A file holds everything the runtime needs — the plan, the subsystem's index sets,
every symbol of every plan step with its input ``C_i(s, k)`` (``null`` if invalid),
and the problem hash — so :class:`~agrefine.composition.ComposedController` works
from the files alone. The same document is what a subsystem node publishes.

Schema ``agrefine.controller/1``::

    {"schema": "agrefine.controller/1", "problem": {"name", "hash"},
     "states": [...], "inputs": [...], "subsystems": [...], "plan": [[[lo, hi], ...], ...],
     "subsystem": {"name", "controlled", "observed", "inputs", "input_values"},
     "status", "reason", "refinement_sequence", "evaluations", "cache_hits", "seconds",
     "steps": [{"k", "cell", "symbols": [{"box", "level", "input"}]}]}
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .boxes import Box
from .composition import SymbolSet
from .errors import ControllerFileError, OutsideGuarantee

__all__ = ["SCHEMA", "LocalController", "read_controller", "write_controller", "valid_sets_message"]

SCHEMA = "agrefine.controller/1"


class LocalController:
    """``C_i(s, k)`` of one subsystem, with its valid sets, as read from a controller file."""

    def __init__(self, doc: dict):
        self.doc = doc
        try:
            if doc.get("schema") != SCHEMA:
                raise ControllerFileError(f"schema is {doc.get('schema')!r}, expected {SCHEMA!r}")
            self.problem_hash = str(doc["problem"]["hash"])
            self.problem_name = str(doc["problem"]["name"])
            self.states = list(doc["states"])
            self.input_names = list(doc["inputs"])
            self.all_subsystems = list(doc["subsystems"])
            self.plan = [Box.from_list(c) for c in doc["plan"]]
            sub = doc["subsystem"]
            self.name = str(sub["name"])
            self.controlled = self._index(sub["controlled"], self.states, "subsystem.controlled")
            self.observed = self._index(sub.get("observed", []), self.states, "subsystem.observed")
            self.inputs = self._index(sub["inputs"], self.input_names, "subsystem.inputs")
            self.modelled = np.sort(np.concatenate([self.controlled, self.observed]))
            self.status = str(doc["status"])
            self.reason = doc.get("reason")
            self.steps = []
            for k, step in enumerate(doc["steps"]):
                if int(step["k"]) != k:
                    raise ControllerFileError(f"steps[{k}]: k is {step['k']}, expected {k}")
                syms = step["symbols"]
                d = self.modelled.size
                for i, sym in enumerate(syms):
                    if len(sym["box"]) != d or any(len(iv) != 2 for iv in sym["box"]):
                        raise ControllerFileError(f"steps[{k}].symbols[{i}]: box is not {d} [lo, hi] pairs")
                    if sym["input"] is not None and len(sym["input"]) != self.inputs.size:
                        raise ControllerFileError(f"steps[{k}].symbols[{i}]: input has {len(sym['input'])} "
                                                  f"values, expected {self.inputs.size}")
                lo = np.array([[iv[0] for iv in s["box"]] for s in syms], dtype=float).reshape(-1, d)
                hi = np.array([[iv[1] for iv in s["box"]] for s in syms], dtype=float).reshape(-1, d)
                u = np.array([s["input"] if s["input"] is not None else [np.nan] * self.inputs.size for s in syms],
                             dtype=float).reshape(-1, self.inputs.size)
                valid = np.array([s["input"] is not None for s in syms], dtype=bool)
                self.steps.append((lo, hi, u, valid))
        except ControllerFileError:
            raise
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ControllerFileError(f"malformed controller document: {type(exc).__name__}: {exc}") from None
        if len(self.steps) != len(self.plan) - 1:
            raise ControllerFileError(f"{len(self.steps)} steps for a plan of {len(self.plan)} cells")

    @staticmethod
    def _index(names, known, where):
        try:
            return np.array([known.index(s) for s in names], dtype=int)
        except ValueError:
            raise ControllerFileError(f"{where}: {names} not all in {known}") from None

    @classmethod
    def from_result(cls, result) -> "LocalController":
        return cls(controller_document(result))

    def symbol_at(self, x, k: int) -> int:
        """``d_i(H(x))``: index of the first valid symbol of step ``k`` containing ``π_{I_i}(x)``, or -1."""
        if not 0 <= k < len(self.steps):
            raise OutsideGuarantee(f"{self.name}: no control step {k} (the plan has steps 0 … {len(self.steps) - 1})")
        lo, hi, _, valid = self.steps[k]
        xi = np.asarray(x, dtype=float)[self.modelled]
        hit = np.all((lo <= xi) & (xi <= hi), axis=1) & valid
        return int(hit.argmax()) if hit.any() else -1

    def input(self, x, k: int) -> np.ndarray:
        """``C_i(d_i(H(x)), k)``: ``(|J_i|,)``; raises :class:`OutsideGuarantee`."""
        idx = self.symbol_at(x, k)
        if idx < 0:
            xi = np.asarray(x, dtype=float)[self.modelled]
            raise OutsideGuarantee(f"{self.name}, step {k}: x_I = {np.round(xi, 4).tolist()} is in no valid symbol")
        return self.steps[k][2][idx]

    def valid_mask(self, k: int) -> np.ndarray:
        return self.steps[k][3]

    def valid_set(self, k: int) -> SymbolSet:
        """``V_i^k`` (``k = r``: the projected last cell)."""
        if k == len(self.plan) - 1:
            cell = self.plan[k].project(self.modelled)
            return SymbolSet(self.modelled, cell.lo[None], cell.hi[None])
        lo, hi, _, m = self.steps[k]
        return SymbolSet(self.modelled, lo[m], hi[m])


def controller_document(result) -> dict:
    """The ``agrefine.controller/1`` document of a :class:`~agrefine.refinement.RefinementResult`."""
    prob, sub = result.problem, result.subsystem
    steps = []
    for part in result.steps:
        symbols = []
        for i in range(part.size):
            c = int(part.choice[i])
            symbols.append({
                "box": [[float(a), float(b)] for a, b in zip(part.lo[i], part.hi[i])],
                "level": int(part.level[i]),
                "input": sub.input_values[c].tolist() if c >= 0 else None,
            })
        steps.append({"k": part.k, "cell": part.cell.as_list(), "symbols": symbols})
    return {
        "schema": SCHEMA,
        "problem": {"name": prob.name, "hash": prob.hash},
        "states": list(prob.system.states),
        "inputs": list(prob.system.inputs),
        "subsystems": [s.name for s in prob.subsystems],
        "plan": [c.as_list() for c in prob.plan],
        "subsystem": {
            "name": sub.name,
            "controlled": prob.state_names(sub.controlled),
            "observed": prob.state_names(sub.observed),
            "inputs": prob.input_names(sub.inputs),
            "input_values": sub.input_values.tolist(),
        },
        "status": result.status,
        "reason": result.reason,
        "refinement_sequence": list(result.refinement_sequence),
        "evaluations": int(result.evaluations),
        "cache_hits": int(result.cache_hits),
        "seconds": round(float(result.seconds), 4),
        "steps": steps,
    }


def write_controller(path, result_or_doc) -> Path:
    """Write a controller file (from a result or a document); returns the path."""
    doc = result_or_doc if isinstance(result_or_doc, dict) else controller_document(result_or_doc)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(path)  # atomic: a reader never sees half a file
    return path


def read_controller(path, problem_hash: str = None) -> LocalController:
    """Load a controller file; with ``problem_hash``, reject files of another problem."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise ControllerFileError(f"cannot read controller file {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ControllerFileError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None
    try:
        ctrl = LocalController(doc)
    except ControllerFileError as exc:
        raise ControllerFileError(f"{path}: {exc}") from None
    if problem_hash is not None and ctrl.problem_hash != problem_hash:
        raise ControllerFileError(f"{path}: controller of problem {ctrl.problem_hash[:12]}, "
                                  f"not of this problem ({problem_hash[:12]}); solve again")
    return ctrl


def valid_sets_message(doc: dict) -> dict:
    """The ``agrefine.valid_sets/1`` summary of a controller document (what nodes publish)."""
    sub = doc["subsystem"]
    dims = sorted(sub["controlled"] + sub["observed"], key=doc["states"].index)
    return {
        "schema": "agrefine.valid_sets/1",
        "subsystem": sub["name"],
        "problem_hash": doc["problem"]["hash"],
        "status": doc["status"],
        "dims": dims,
        "steps": [{
            "k": st["k"], "cell": st["cell"], "symbols": len(st["symbols"]),
            "valid": [{"box": s["box"], "input": s["input"]} for s in st["symbols"] if s["input"] is not None],
        } for st in doc["steps"]],
    }
