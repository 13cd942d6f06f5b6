"""The ``agrefine.controller/1`` … ``/3`` and ``agrefine.valid_sets/1`` documents."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, List, Optional, Tuple

import numpy as np

from ..plan import Plan
from ..errors import ControllerFileError
from ..policies import input_cost
from ..problem.input_grid import ProductGrid
from .schema import (CONTROLLER_LASSO_SCHEMA, CONTROLLER_SCHEMA, CONTROLLER_SETS_SCHEMA, SUBSYSTEM_SUMMARY_KEYS,
                     VALID_SETS_SCHEMA, WireError)

__all__ = ["ControllerData", "ValidSets", "ValidSetsStep", "controller_document",
           "decode_controller", "valid_sets_document", "decode_valid_sets"]


def controller_document(result) -> dict:
    """The ``agrefine.controller/1`` document of a :class:`~agrefine.refinement.RefinementResult`.

    ``{"schema", "problem": {"name", "hash"}, "states", "inputs", "subsystems", "plan":
    [[[lo, hi], ...], ...], "subsystem": {"name", "controlled", "observed", "inputs",
    "input_values"}, "status", "reason", "refinement_sequence", "evaluations", "cache_hits",
    "seconds", "steps": [{"k", "cell", "symbols": [{"box", "level", "input"}]}]}``; an invalid
    symbol has ``"input": null``; a step with inputs off the grid (input refinement's midpoints,
    ``min_cost``'s cheaper inputs) also lists them, ``"inputs_added"``.

    With ``controller.choice: min_cost`` the document is ``agrefine.controller/2``: every
    symbol also has ``"inputs"`` (all its valid inputs, cheapest first; ``[]`` if invalid),
    ``"input"`` is the cheapest, and ``"controller": {"choice", "weights"}`` gives the cost
    ``Σ_j w_j |u_j|`` over the subsystem's inputs.

    A lasso plan makes it ``agrefine.controller/3``: ``"plan"`` is ``{"prefix": [cells], "cycle":
    [cells]}`` and ``"steps"`` has one entry per position, the cycle's last included; the sets of
    ``/2`` are there iff ``"controller"`` is.
    """
    prob, sub = result.problem, result.subsystem
    # The name lists, made once per problem and shared by its documents (like the plan's: read them, copy to
    # change them): each was O(n), so a copy per subsystem was O(n²) (3 GB at 10 000 rooms).
    names = prob.shared.setdefault("controller_names", {
        "states": list(prob.system.states), "inputs": list(prob.system.inputs),
        "subsystems": [s.name for s in prob.subsystems]})
    sets = prob.controller.choice == "min_cost"
    weights = prob.controller.weights(prob.system.inputs)[sub.inputs]
    steps = []
    for part in result.steps:
        symbols = []
        cost = input_cost(part.inputs, weights) if sets else None
        for i, (lo, hi, level, c) in enumerate(zip(part.lo.tolist(), part.hi.tolist(), part.level.tolist(),
                                                   part.choice.tolist())):
            sym = {
                "box": [[a, b] for a, b in zip(lo, hi)],
                "level": level,
                "input": part.inputs[c].tolist() if c >= 0 else None,
            }
            if sets:
                idx = np.flatnonzero(part.valid_inputs[i]) if c >= 0 else np.zeros(0, dtype=int)
                sym["inputs"] = part.inputs[idx[np.argsort(cost[idx], kind="stable")]].tolist()
            symbols.append(sym)
        step = {"k": part.k, "cell": part.cell.as_list(), "symbols": symbols}
        if part.inputs_added:  # the inputs added to the grid at this step (midpoints, cheaper off-grid inputs)
            step["inputs_added"] = part.inputs[-part.inputs_added:].tolist()
        steps.append(step)
    doc = {
        "schema": (CONTROLLER_LASSO_SCHEMA if prob.plan.lasso else CONTROLLER_SETS_SCHEMA if sets
                   else CONTROLLER_SCHEMA),
        "problem": {"name": prob.name, "hash": prob.hash},
        "states": names["states"],
        "inputs": names["inputs"],
        "subsystems": names["subsystems"],
        "plan": prob.plan.document(),
        "subsystem": {
            "name": sub.name,
            "controlled": prob.state_names(sub.controlled),
            "observed": prob.state_names(sub.observed),
            "inputs": prob.input_names(sub.inputs),
            "input_values": (sub.input_values.document() if isinstance(sub.input_values, ProductGrid)
                             else sub.input_values.tolist()),
        },
        "status": result.status,
        "reason": result.reason,
        "refinement_sequence": list(result.refinement_sequence),
        "evaluations": int(result.evaluations),
        "cache_hits": int(result.cache_hits),
        "seconds": round(float(result.seconds), 4),
        "steps": steps,
    }
    if sets:
        doc["controller"] = {"choice": prob.controller.choice, "weights": weights.tolist()}
    return doc


@dataclass(frozen=True)
class ControllerData:
    """A decoded controller document.

    ``controlled``, ``observed`` are state indices, ``inputs`` input indices of the
    subsystem; ``modelled`` the sorted union of its state indices (``d`` of them); ``steps``
    one ``(lo (N, d), hi (N, d), u (N, |inputs|) NaN if invalid, valid (N,))`` per controlled position
    of ``plan`` (:attr:`~agrefine.plan.Plan.controlled`): ``u`` is each symbol's ``"input"`` as written
    (:class:`~agrefine.controller.LocalController` decides what the runtime applies).
    ``input_sets``: ``controller/2`` only (else ``None``), per step and symbol the ``(n, |inputs|)``
    valid inputs; ``weights``: the cost weights of ``controller/2`` (else ``None``).
    """

    doc: dict
    problem_name: str
    problem_hash: str
    states: List[str]
    input_names: List[str]
    all_subsystems: List[str]
    plan: Plan
    name: str
    controlled: np.ndarray
    observed: np.ndarray
    inputs: np.ndarray
    modelled: np.ndarray
    status: str
    reason: Optional[str]
    steps: List[Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    input_sets: Optional[List[List[np.ndarray]]] = None
    weights: Optional[np.ndarray] = None

    def summary(self) -> dict:
        """``{status, reason, evaluations, refinement_sequence, seconds}`` (run summaries)."""
        return {key: self.doc.get(key) for key in SUBSYSTEM_SUMMARY_KEYS}


def _index(names, known, where) -> np.ndarray:
    try:
        return np.array([known.index(s) for s in names], dtype=int)
    except ValueError:
        raise ControllerFileError(f"{where}: {names} not all in {known}") from None


def _checked_step(syms, k: int, d: int, p: int):
    """One step's ``(lo, hi, u, valid)`` symbol by symbol, with a message naming what is malformed."""
    for i, sym in enumerate(syms):
        if len(sym["box"]) != d or any(len(iv) != 2 for iv in sym["box"]):
            raise ControllerFileError(f"steps[{k}].symbols[{i}]: box is not {d} [lo, hi] pairs")
        if sym["input"] is not None and len(sym["input"]) != p:
            raise ControllerFileError(f"steps[{k}].symbols[{i}]: input has {len(sym['input'])} "
                                      f"values, expected {p}")
    lo = np.array([[iv[0] for iv in s["box"]] for s in syms], dtype=float).reshape(-1, d)
    hi = np.array([[iv[1] for iv in s["box"]] for s in syms], dtype=float).reshape(-1, d)
    u = np.array([s["input"] if s["input"] is not None else [np.nan] * p for s in syms],
                 dtype=float).reshape(-1, p)
    valid = np.array([s["input"] is not None for s in syms], dtype=bool)
    return lo, hi, u, valid


def _fast_step(syms, d: int, p: int):
    """:func:`_checked_step`'s result with one array conversion per field, or ``None`` where the
    step is not plainly well formed (then the checked decoder runs and names what is wrong): the
    same float conversions of the same numbers."""
    try:
        boxes = np.array([s["box"] for s in syms], dtype=float)
        given = [s["input"] for s in syms]
        valid = np.array([g is not None for g in given], dtype=bool)
        applied = np.array([g for g in given if g is not None], dtype=float)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError):
        return None
    n, nvalid = len(syms), int(valid.sum())
    if (boxes.shape != (n, d, 2) and n) or (applied.shape != (nvalid, p) and nvalid):
        return None
    u = np.full((n, p), np.nan)
    u[valid] = applied.reshape(nvalid, p)
    boxes = boxes.reshape(-1, d, 2)
    return np.ascontiguousarray(boxes[:, :, 0]), np.ascontiguousarray(boxes[:, :, 1]), u, valid


def _decode_steps(doc: dict, d: int, p: int, weights=None):
    """The steps of a controller document; with ``weights`` (``controller/2``) also the input
    sets: ``(steps, input_sets or None)``."""
    steps, input_sets = [], [] if weights is not None else None
    for k, step in enumerate(doc["steps"]):
        if int(step["k"]) != k:
            raise ControllerFileError(f"steps[{k}]: k is {step['k']}, expected {k}")
        syms = step["symbols"]
        fast = _fast_step(syms, d, p)
        if fast is not None:
            lo, hi, u, valid = fast
        else:
            lo, hi, u, valid = _checked_step(syms, k, d, p)
        if not (np.isfinite(lo).all() and np.isfinite(hi).all() and np.isfinite(u[valid]).all()):
            raise ControllerFileError(f"steps[{k}]: a box or an input is not finite")
        if weights is not None:
            sets = [np.array(s["inputs"], dtype=float).reshape(-1, p) for s in syms]
            for i, (v, st) in enumerate(zip(valid, sets)):
                if v != (st.shape[0] > 0):
                    raise ControllerFileError(f"steps[{k}].symbols[{i}]: 'inputs' and 'input' disagree on validity")
                if v and not np.isfinite(st).all():
                    raise ControllerFileError(f"steps[{k}].symbols[{i}]: an input of 'inputs' is not finite")
            input_sets.append(sets)
        steps.append((lo, hi, u, valid))
    return steps, input_sets


def _names(value) -> list:
    """A document's list of names as it is (a list: the document's own, not a copy per controller), else as a
    list (``TypeError`` for what is not a sequence)."""
    return value if type(value) is list else list(value)


def decode_controller(doc: dict, plan: Plan = None) -> ControllerData:
    """Check and decode an ``agrefine.controller/1``, ``/2`` or ``/3`` document; :class:`ControllerFileError`.

    plan: the :class:`Plan` whose :meth:`~Plan.document` the document embeds (that very object), if the caller
    made it: it is the decoded plan, not a copy decoded from its lists (a solve's subsystems share one)."""
    try:
        schema = doc.get("schema")
        if schema not in (CONTROLLER_SCHEMA, CONTROLLER_SETS_SCHEMA, CONTROLLER_LASSO_SCHEMA):
            raise ControllerFileError(f"schema is {schema!r}, expected {CONTROLLER_SCHEMA!r}, "
                                      f"{CONTROLLER_SETS_SCHEMA!r} or {CONTROLLER_LASSO_SCHEMA!r}")
        if schema != CONTROLLER_LASSO_SCHEMA and not isinstance(doc.get("plan"), list):
            raise ControllerFileError(f"plan: a {schema} document has a list of cells")
        states, input_names = _names(doc["states"]), _names(doc["inputs"])
        sub = doc["subsystem"]
        controlled = _index(sub["controlled"], states, "subsystem.controlled")
        observed = _index(sub.get("observed", []), states, "subsystem.observed")
        inputs = _index(sub["inputs"], input_names, "subsystem.inputs")
        modelled = np.sort(np.concatenate([controlled, observed]))
        weights = None
        if schema == CONTROLLER_SETS_SCHEMA or (schema == CONTROLLER_LASSO_SCHEMA and "controller" in doc):
            weights = np.array(doc["controller"]["weights"], dtype=float).reshape(-1)
            if weights.size != inputs.size or not np.all(weights >= 0):
                raise ControllerFileError(f"controller.weights: expected {inputs.size} weights ≥ 0")
        steps, input_sets = _decode_steps(doc, modelled.size, inputs.size, weights)
        data = ControllerData(
            doc=doc, problem_name=str(doc["problem"]["name"]),
            problem_hash=str(doc["problem"]["hash"]), states=states, input_names=input_names,
            all_subsystems=_names(doc["subsystems"]),
            plan=plan if plan is not None and doc["plan"] is plan.document() else Plan.from_document(doc["plan"]),
            name=str(sub["name"]), controlled=controlled, observed=observed, inputs=inputs,
            modelled=modelled, status=str(doc["status"]), reason=doc.get("reason"),
            steps=steps, input_sets=input_sets, weights=weights)
    except ControllerFileError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as exc:
        raise ControllerFileError(f"malformed controller document: {type(exc).__name__}: {exc}") from None
    if len(data.steps) != len(data.plan.controlled):
        raise ControllerFileError(f"{len(data.steps)} steps for a plan of {len(data.plan)} cells "
                                  f"({len(data.plan.controlled)} controlled)")
    return data


# --- valid_sets/1 --------------------------------------------------------------------------

def valid_sets_document(doc: dict) -> dict:
    """The ``agrefine.valid_sets/1`` summary of a controller document (what nodes publish).

    ``{"schema", "subsystem", "problem_hash", "status", "dims", "steps": [{"k", "cell",
    "symbols" (count), "valid": [{"box", "input"}]}]}``.
    """
    sub = doc["subsystem"]
    dims = sorted(sub["controlled"] + sub["observed"], key=doc["states"].index)
    return {
        "schema": VALID_SETS_SCHEMA,
        "subsystem": sub["name"],
        "problem_hash": doc["problem"]["hash"],
        "status": doc["status"],
        "dims": dims,
        "steps": [{
            "k": st["k"], "cell": st["cell"], "symbols": len(st["symbols"]),
            "valid": [{"box": s["box"], "input": s["input"]} for s in st["symbols"] if s["input"] is not None],
        } for st in doc["steps"]],
    }


@dataclass(frozen=True)
class ValidSetsStep:
    """One plan step of a valid-sets document: ``valid`` is ``[(box, input)]``."""

    k: int
    cell: Optional[list]
    symbols: int
    valid: List[Tuple[list, Any]]


@dataclass(frozen=True)
class ValidSets:
    """A decoded ``agrefine.valid_sets/1`` document (``status`` may be absent: ``None``)."""

    schema: str
    subsystem: str
    problem_hash: str
    status: Optional[str]
    dims: List[str]
    steps: List[ValidSetsStep]


def decode_valid_sets(doc: dict) -> ValidSets:
    """Decode a valid-sets document (any ``agrefine.valid_sets/*``); :class:`WireError`."""
    schema = str(doc.get("schema"))
    if not schema.startswith(VALID_SETS_SCHEMA.split("/")[0] + "/"):
        raise WireError(f"schema is {doc.get('schema')!r}, expected {VALID_SETS_SCHEMA!r}")
    try:
        steps = [ValidSetsStep(k=int(st["k"]), cell=st.get("cell"), symbols=int(st["symbols"]),
                               valid=[(list(v["box"]), v["input"]) for v in st["valid"]])
                 for st in doc["steps"]]
        return ValidSets(schema=schema, subsystem=str(doc["subsystem"]),
                         problem_hash=str(doc["problem_hash"]), status=doc.get("status"),
                         dims=[str(d) for d in doc["dims"]], steps=steps)
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise WireError(f"malformed valid sets document: {type(exc).__name__}: {exc}") from None
