"""Independent re-check of controller files with the sound operator.

For every valid entry ``(s, k, u)`` of every controller file (whose plan must be the
problem's; for ``agrefine.controller/2`` every input of the symbol's set): ``s ⊆ π_{I_i}(σ^k)``,
``u`` within ``U``, and ``∅ ≠ π_{I_i}(RS_i^AG2(s, u)) ⊆ V_{iX}^{k+1}`` where ``k+1`` is the next
position (a lasso's last position is followed by the cycle's first: the closure is checked like
every other step) and ``V^{k+1}`` is read from the same file (``V^r = π_{I_i}(σ^r)`` of a finite
plan). Nothing from the
refinement run is trusted; the reach operator is rebuilt from the problem, always the
exact one and with four times the configured RK4 steps.

The work and memory of certifying one document are bounded before they are spent
(:func:`certification_bounds`, from the problem's own bounds): a controller whose plan step has
more symbols than the problem's refinement can make (``split^(d·max_depth)``, at most
:data:`~agrefine.problem.settings.MAX_SYMBOLS_PER_STEP`), whose valid set ``V^{k+1}`` has more
distinct faces per dimension than the refinement's lattice (``2·split^max_depth + 1``, twice the
lattice for rounding) or induces a grid of more than :data:`MAX_TARGET_CELLS` cells, is
*refused* (:attr:`Certificate.refused`, with the reason) without building a table; entries are
checked :data:`CHUNK` at a time, and an optional ``deadline`` refuses it when passed. Any failure
of a hostile document (a shape the decoder let by, a numerical error, memory) is a refusal too,
never an exception.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple, Optional

import numpy as np

from .boxes import BoxUnion, UnionTooLarge
from .obligations import make_reach, reach_ag2
from .problem.settings import MAX_SYMBOLS_PER_STEP

__all__ = ["CHUNK", "Certificate", "CertificationBounds", "LISTED", "MAX_TARGET_CELLS", "certification_bounds",
           "certify_controller"]

#: Most elementary cells the grid of one ``V^{k+1}`` may induce (its summed-area table: 8 bytes
#: a cell; about 100 MB with the construction's temporaries).
MAX_TARGET_CELLS = 2 ** 22
#: Entries (symbol, input) checked per reach call: bounds the arrays of one call.
CHUNK = 4096
#: Failures listed in a :class:`Certificate` (all are counted).
LISTED = 1000


class _Refused(Exception):
    """Raised inside :func:`certify_controller` to refuse the document with a reason."""


@dataclass
class Certificate:
    """Outcome for one controller: entries checked, the entries that ``failed`` (the first
    :data:`LISTED` described in ``failures``), or why it was ``refused`` before every entry could
    be checked (too large, too slow, malformed)."""

    subsystem: str
    checked: int = 0
    evaluations: int = 0
    failures: list = field(default_factory=list)
    refused: Optional[str] = None
    failed: int = 0

    @property
    def ok(self) -> bool:
        return not self.failures and not self.failed and self.refused is None


class CertificationBounds(NamedTuple):
    """What one plan step of a subsystem's controller may hold: ``symbols`` per step, distinct
    ``faces`` per dimension of ``V^{k+1}``, ``cells`` of its grid."""

    symbols: int
    faces: int
    cells: int


def certification_bounds(problem, sub) -> CertificationBounds:
    """The bounds of a controller of ``sub`` (a :class:`~agrefine.problem.Subsystem` of ``problem``):
    the refinement splits a plan cell at most ``max_depth`` times into ``split`` parts per
    dimension, so a step has at most ``split^(d·max_depth)`` symbols (and never more than
    :data:`~agrefine.problem.settings.MAX_SYMBOLS_PER_STEP`), all on the lattice of
    ``split^max_depth + 1`` faces per dimension."""
    ref = problem.refinement
    d = int(sub.modelled.size)
    lattice = ref.split ** ref.max_depth
    symbols = min(MAX_SYMBOLS_PER_STEP, lattice ** d)
    return CertificationBounds(symbols, 2 * lattice + 1, min(MAX_TARGET_CELLS, (2 * lattice) ** d))


def certify_controller(problem, ctrl, deadline: Optional[float] = None) -> Certificate:
    """Re-check one :class:`~agrefine.controller.LocalController` against ``problem``.

    ``deadline``: a :func:`time.monotonic` time after which the check stops and the document is
    refused. Never raises for a hostile document: a refusal is :attr:`Certificate.refused`.
    """
    cert = Certificate(ctrl.name)
    try:
        _certify(problem, ctrl, cert, deadline)
    except _Refused as exc:
        cert.refused = str(exc)
    except UnionTooLarge as exc:
        cert.refused = f"V^(k+1) too large: {exc}"
    except (ValueError, TypeError, IndexError, KeyError, AttributeError, ArithmeticError, MemoryError,
            RecursionError) as exc:  # shapes and values the decoder let by
        cert.refused = f"cannot be certified ({type(exc).__name__}: {str(exc)[:200]})"
    return cert


def _certify(problem, ctrl, cert: Certificate, deadline: Optional[float]) -> None:
    def fail(why: str) -> None:
        cert.failed += 1
        cert.failures.append(why)

    if ctrl.problem_hash != problem.hash:
        return fail(f"controller of problem {ctrl.problem_hash[:12]}, not {problem.hash[:12]}")
    sub = problem.subsystem(ctrl.name)
    if not np.array_equal(ctrl.modelled, sub.modelled) or not np.array_equal(np.sort(ctrl.inputs), np.sort(sub.inputs)):
        return fail("index sets differ from the problem's decomposition")
    perm = [list(ctrl.inputs).index(j) for j in sub.inputs]  # file's J order -> problem's
    plan = problem.plan
    if ctrl.plan != plan:
        return fail("the file's plan differs from the problem's")
    bounds = certification_bounds(problem, sub)
    for k in plan.controlled:  # every bound before any table or reach call
        size = ctrl.steps[k][0].shape[0]
        if size > bounds.symbols:
            raise _Refused(f"step {k} has {size} symbols, more than the {bounds.symbols} the problem's "
                           f"refinement can make (split^(d·max_depth))")
    for k in sorted({plan.successor(j) for j in plan.controlled} & set(plan.controlled)):  # the targets
        _check_target(ctrl.steps[k], k, bounds)
    # The exact operator with 4x the RK4 steps: independent of the operator and step count used.
    reach = make_reach(problem, sub, operator="exact", rk4_steps=4 * problem.reach.rk4_steps)
    for k in plan.controlled:
        lo, hi, u, valid = ctrl.steps[k]
        idx = np.flatnonzero(valid)
        if ctrl.input_sets is not None:  # every input of each symbol's set is an entry
            sets = ctrl.input_sets[k]
            u = np.concatenate([sets[i] for i in idx]) if idx.size else u[:0]
            idx = np.repeat(idx, [sets[i].shape[0] for i in idx])
        else:
            u = u[idx]
        if idx.size == 0:
            continue
        cell = plan[k].project(sub.modelled)
        nxt = ctrl.valid_set(plan.successor(k))  # a lasso's last position: the cycle's first (the closure)
        target = BoxUnion(nxt.lo, nxt.hi, max_cells=bounds.cells)
        for start in range(0, idx.size, CHUNK):
            if deadline is not None and time.monotonic() > deadline:
                raise _Refused(f"certification did not finish in time ({cert.checked} entries checked, "
                               f"step {k} of {len(plan.controlled)})")
            _check_chunk(problem, sub, reach, target, cell, perm, k, lo, hi, u[start:start + CHUNK],
                         idx[start:start + CHUNK], cert)
    cert.evaluations = reach.evaluations


def _check_target(step, k: int, bounds: CertificationBounds) -> None:
    """Refuse a ``V^k`` whose grid would exceed ``bounds`` (counted on its faces, no table)."""
    lo, hi, _, valid = step
    lo, hi = lo[valid], hi[valid]
    if lo.shape[0] == 0:
        return
    faces = [np.unique(np.concatenate([lo[:, j], hi[:, j]])).size for j in range(lo.shape[1])]
    if max(faces) > bounds.faces:
        raise _Refused(f"V^{k} has {max(faces)} distinct faces in a dimension, more than the {bounds.faces} "
                       "of the refinement's lattice")
    cells = 1
    for f in faces:
        cells *= max(1, f - 1)
    if cells > bounds.cells:
        raise _Refused(f"V^{k} induces a grid of {cells} cells, more than {bounds.cells}")


def _check_chunk(problem, sub, reach, target, cell, perm, k, lo, hi, u, idx, cert: Certificate) -> None:
    inside = np.all((lo[idx] >= cell.lo) & (hi[idx] <= cell.hi), axis=1)
    uu = u[:, perm]
    in_u = np.all((uu >= problem.u_lo[sub.inputs]) & (uu <= problem.u_hi[sub.inputs]), axis=1)
    nxt_k = problem.plan.successor(k)
    rl, rh = reach(problem.plan[k], lo[idx], hi[idx], uu)
    l2, h2, empty = reach_ag2(sub, problem.plan[nxt_k], rl, rh)
    ok_reach = ~empty & target.contains(l2, h2)
    for j, i in enumerate(idx):
        cert.checked += 1
        why = []
        if not inside[j]:
            why.append("symbol outside the plan cell")
        if not in_u[j]:
            why.append("input outside U")
        if not ok_reach[j]:
            why.append("RS^AG2 empty" if empty[j] else f"RS^AG2 not inside V^{nxt_k}")
        if not why:
            continue
        cert.failed += 1
        if len(cert.failures) < LISTED:
            box = " x ".join(f"[{a:g}, {b:g}]" for a, b in zip(lo[i], hi[i]))
            cert.failures.append(f"step {k}, symbol {i} ({box}), u={u[j].tolist()}: {'; '.join(why)}")
