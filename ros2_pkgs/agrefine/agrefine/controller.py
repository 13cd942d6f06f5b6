"""Controller files and the local runtime controller ``C_i(s, k)`` of one subsystem.

A file holds everything the runtime needs — the plan, the subsystem's index sets,
every symbol of every plan step with its input ``C_i(s, k)`` (``null`` if invalid),
and the problem hash — so :class:`~agrefine.composition.ComposedController` works
from the files alone. The same document is what a subsystem node publishes; its
schema (``agrefine.controller/1``; ``/2`` with a set of valid inputs per symbol, of which
the runtime applies the cheapest: :class:`LocalController`), encoder and decoder are in :mod:`agrefine.wire`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .composition import SymbolSet
from .errors import ControllerFileError, OutsideGuarantee
from .policies import input_cost
from .wire import WireError, controller_document, decode_controller, loads, write_json

__all__ = ["LocalController", "read_controller", "write_controller", "MAX_CONTROLLER_FILE_BYTES"]

#: Largest controller file :func:`read_controller` reads (a plan step holds at most
#: :data:`agrefine.problem.settings.MAX_SYMBOLS_PER_STEP` symbols).
MAX_CONTROLLER_FILE_BYTES = 256 * 2**20


class LocalController:
    """``C_i(s, k)`` of one subsystem, with its valid sets, from a controller document.

    Attributes are those of :class:`agrefine.wire.ControllerData` (``name``, ``problem_hash``,
    ``plan``, ``modelled`` state indices, ``steps`` …); :class:`ControllerFileError` if the
    document is malformed.
    """

    def __init__(self, doc: dict, plan=None):
        data = decode_controller(doc, plan)  # plan: see decode_controller
        self.data = data
        self.doc = doc
        self.problem_hash, self.problem_name = data.problem_hash, data.problem_name
        self.states, self.input_names = data.states, data.input_names
        self.all_subsystems, self.plan, self.name = data.all_subsystems, data.plan, data.name
        self.controlled, self.observed, self.inputs = data.controlled, data.observed, data.inputs
        self.modelled, self.status, self.reason = data.modelled, data.status, data.reason
        self.input_sets = data.input_sets  # controller/2: every valid input per step and symbol
        self.steps = data.steps if data.input_sets is None else [
            _cheapest(step, sets, data.weights) for step, sets in zip(data.steps, data.input_sets)]

    @classmethod
    def from_result(cls, result) -> "LocalController":
        return cls(controller_document(result), plan=result.problem.plan)

    def position(self, k: int) -> int:
        """The plan position of plan step ``k``; :class:`OutsideGuarantee` if step ``k`` has no controller."""
        if k < 0 or (not self.plan.lasso and k >= len(self.steps)):
            raise OutsideGuarantee(f"{self.name}: no control step {k} (the plan has steps 0 … {len(self.steps) - 1})")
        return self.plan.position(k)

    def symbol_at(self, x, k: int) -> int:
        """``d_i(H(x))``: index of the first valid symbol of step ``k`` containing ``π_{I_i}(x)``, or -1."""
        lo, hi, _, valid = self.steps[self.position(k)]
        xi = np.asarray(x, dtype=float)[self.modelled]
        hit = np.all((lo <= xi) & (xi <= hi), axis=1) & valid
        return int(hit.argmax()) if hit.any() else -1

    def symbols_at(self, xs, k: int) -> np.ndarray:
        """:meth:`symbol_at` of every state of ``xs (R, n)``: ``(R,)`` (the same first valid symbol, or -1)."""
        lo, hi, _, valid = self.steps[self.position(k)]
        lo, hi = lo[valid], hi[valid]
        where = np.flatnonzero(valid)
        xi = np.asarray(xs, dtype=float)[:, self.modelled]
        out = np.full(xi.shape[0], -1, dtype=int)
        step = max(1, 4_000_000 // max(1, lo.shape[0] * lo.shape[1]))  # bounded memory
        for s in range(0, xi.shape[0], step):
            x = xi[s:s + step, None, :]
            hit = np.all((lo[None] <= x) & (x <= hi[None]), axis=2)
            any_hit = hit.any(axis=1)
            out[s:s + step] = np.where(any_hit, where[hit.argmax(axis=1)] if where.size else -1, -1)
        return out

    def inputs_at(self, xs, k: int) -> np.ndarray:
        """:meth:`input` of every state of ``xs (R, n)``: ``(R, |J_i|)``, NaN rows outside every valid symbol."""
        idx = self.symbols_at(xs, k)
        u = np.full((idx.size, self.inputs.size), np.nan)
        inside = idx >= 0
        u[inside] = self.steps[self.position(k)][2][idx[inside]]
        return u

    def input(self, x, k: int) -> np.ndarray:
        """``C_i(d_i(H(x)), k)``: ``(|J_i|,)``; raises :class:`OutsideGuarantee`."""
        idx = self.symbol_at(x, k)
        if idx < 0:
            xi = np.asarray(x, dtype=float)[self.modelled]
            raise OutsideGuarantee(f"{self.name}, step {k}: x_I = {np.round(xi, 4).tolist()} is in no valid symbol")
        return self.steps[self.position(k)][2][idx]

    def valid_mask(self, k: int) -> np.ndarray:
        """``(N,)`` the valid symbols of position ``k``."""
        return self.steps[k][3]

    def valid_set(self, k: int) -> SymbolSet:
        """``V_i^k`` of position ``k`` (``k = r`` of a finite plan: the projected last cell)."""
        if k == len(self.steps):
            cell = self.plan[k].project(self.modelled)
            return SymbolSet(self.modelled, cell.lo[None], cell.hi[None])
        lo, hi, _, m = self.steps[k]
        return SymbolSet(self.modelled, lo[m], hi[m])


def _cheapest(step, sets, weights):
    """``controller/2``: the step ``(lo, hi, u, valid)`` with ``u`` the cheapest input of each valid
    symbol's set by ``Σ_j w_j |u_j|`` (the first of equals), which the runtime applies."""
    lo, hi, u, valid = step
    u = u.copy()
    for i in np.flatnonzero(valid):
        u[i] = sets[i][int(np.argmin(input_cost(sets[i], weights)))]
    return lo, hi, u, valid


def write_controller(path, result_or_doc) -> Path:
    """Write a controller file (from a result or a document); returns the path."""
    doc = result_or_doc if isinstance(result_or_doc, dict) else controller_document(result_or_doc)
    return write_json(path, doc)


def read_controller(path, problem_hash: str = None) -> LocalController:
    """Load a controller file; with ``problem_hash``, reject files of another problem."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_CONTROLLER_FILE_BYTES + 1)
        if len(raw) > MAX_CONTROLLER_FILE_BYTES:
            raise ControllerFileError(f"{path}: larger than {MAX_CONTROLLER_FILE_BYTES} bytes")
        doc = loads(raw)
    except OSError as exc:
        raise ControllerFileError(f"cannot read controller file {path}: {exc.strerror}") from None
    except WireError as exc:
        raise ControllerFileError(f"{path}: {exc}") from None
    try:
        ctrl = LocalController(doc)
    except ControllerFileError as exc:
        raise ControllerFileError(f"{path}: {exc}") from None
    if problem_hash is not None and ctrl.problem_hash != problem_hash:
        raise ControllerFileError(f"{path}: controller of problem {ctrl.problem_hash[:12]}, "
                                  f"not of this problem ({problem_hash[:12]}); solve again")
    return ctrl
