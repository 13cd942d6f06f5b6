"""Every valid input of a symbol (``controller.choice: min_cost``), found with the monotone pruning."""
from __future__ import annotations

import numpy as np

from .pairs import Pairs

__all__ = ["all_valid_inputs"]


def all_valid_inputs(reach, plan, part, rows, target, budget=None):
    """Every valid input of the symbols ``rows`` of plan step ``part.k`` (``controller.choice: min_cost``).

    The step's cache decides what it knows and prunes (monotonicity); every surviving pair is
    then evaluated, one per symbol per round in the step's input order, each round's boxes
    pruning the next. Only provably invalid pairs are skipped, so the result is the exact
    set ``{u : ∅ ≠ π_I(RS^AG2(s, u)) ⊆ V_X^{k+1}}`` of each symbol.

    Returns ``(valid (len(rows), M) bool, cache_hits)``.
    """
    if rows.size == 0 or target.empty:
        return np.zeros((rows.size, part.inputs.shape[0]), dtype=bool), 0
    pairs = Pairs(reach, plan, part, rows, target, True, budget)
    hits = pairs.reuse(part.cache)
    while True:
        todo = pairs.alive & ~pairs.evaluated
        undecided = todo.any(axis=1).nonzero()[0]
        if undecided.size == 0:
            return pairs.known_valid.copy(), hits
        pairs.evaluate(undecided, todo[undecided].argmax(axis=1), distinct=True)
