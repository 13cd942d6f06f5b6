"""Independent re-check of controller files with the sound operator.

For every valid entry ``(s, k, u)`` of every controller file (whose plan must be the
problem's; for ``agrefine.controller/2`` every input of the symbol's set): ``s ⊆ π_{I_i}(σ^k)``,
``u`` within ``U``, and ``∅ ≠ π_{I_i}(RS_i^AG2(s, u)) ⊆ V_{iX}^{k+1}`` where ``k+1`` is the next
position (a lasso's last position is followed by the cycle's first: the closure is checked like
every other step) and ``V^{k+1}`` is read from the same file (``V^r = π_{I_i}(σ^r)`` of a finite plan). Nothing from the
refinement run is trusted; the reach operator is rebuilt from the problem, always the
exact one and with four times the configured RK4 steps.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .boxes import BoxUnion
from .obligations import make_reach, reach_ag2

__all__ = ["Certificate", "certify_controller"]


@dataclass
class Certificate:
    """Outcome for one controller: entries checked, and the failures found."""

    subsystem: str
    checked: int = 0
    evaluations: int = 0
    failures: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures


def certify_controller(problem, ctrl) -> Certificate:
    """Re-check one :class:`~agrefine.controller.LocalController` against ``problem``."""
    cert = Certificate(ctrl.name)
    if ctrl.problem_hash != problem.hash:
        cert.failures.append(f"controller of problem {ctrl.problem_hash[:12]}, not {problem.hash[:12]}")
        return cert
    sub = problem.subsystem(ctrl.name)
    if not np.array_equal(ctrl.modelled, sub.modelled) or not np.array_equal(np.sort(ctrl.inputs), np.sort(sub.inputs)):
        cert.failures.append("index sets differ from the problem's decomposition")
        return cert
    perm = [list(ctrl.inputs).index(j) for j in sub.inputs]  # file's J order -> problem's
    if ctrl.plan != problem.plan:
        cert.failures.append("the file's plan differs from the problem's")
        return cert
    # The exact operator with 4x the RK4 steps: independent of the operator and step count used.
    reach = make_reach(problem, sub, operator="exact", rk4_steps=4 * problem.reach.rk4_steps)
    for k in problem.plan.controlled:
        nxt_k = problem.plan.successor(k)  # a lasso's last position: the cycle's first (the closure)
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
        cell = problem.plan[k].project(sub.modelled)
        inside = np.all((lo[idx] >= cell.lo) & (hi[idx] <= cell.hi), axis=1)
        uu = u[:, perm]
        in_u = np.all((uu >= problem.u_lo[sub.inputs]) & (uu <= problem.u_hi[sub.inputs]), axis=1)
        rl, rh = reach(problem.plan[k], lo[idx], hi[idx], uu)
        l2, h2, empty = reach_ag2(sub, problem.plan[nxt_k], rl, rh)
        nxt = ctrl.valid_set(nxt_k)
        target = BoxUnion(nxt.lo, nxt.hi)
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
            if why:
                box = " x ".join(f"[{a:g}, {b:g}]" for a, b in zip(lo[i], hi[i]))
                cert.failures.append(f"step {k}, symbol {i} ({box}), u={u[j].tolist()}: {'; '.join(why)}")
    cert.evaluations = reach.evaluations
    return cert
