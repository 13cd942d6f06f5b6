"""The reference searches: every pair (``exhaustive``), and the first valid input in order (``ordered``)."""
from __future__ import annotations

import numpy as np

from .base import PairsSearch

__all__ = ["Exhaustive", "Ordered"]


class Exhaustive(PairsSearch):
    """Every input of every symbol evaluated (the reference); the first valid one in order."""

    prune = False

    def choose(self, pairs):
        rows, inp = np.nonzero(~pairs.evaluated)
        step = max(1, 2_000_000 // max(1, self.reach.sub.n))  # bounded memory; the budget is checked per chunk
        for start in range(0, rows.size, step):
            pairs.evaluate(rows[start:start + step], inp[start:start + step])
        kv = pairs.known_valid
        return np.where(kv.any(axis=1), kv.argmax(axis=1), -1)


class Ordered(PairsSearch):
    """The first surviving input in the configured order, evaluated one per undecided symbol per round;
    a symbol is decided once that input is known valid or none survives, so the choice is exactly
    "first valid in the configured order"."""

    def choose(self, pairs):
        t = pairs.todo.size
        choice = np.full(t, -1, dtype=int)
        undecided = np.ones(t, dtype=bool)
        while True:
            alive = pairs.alive
            first = np.where(alive.any(axis=1), alive.argmax(axis=1), -1)
            decided = (first < 0) | pairs.known_valid[np.arange(t), np.maximum(first, 0)]
            done = undecided & decided
            choice[done] = first[done]
            undecided &= ~done
            rows = undecided.nonzero()[0]
            if rows.size == 0:
                return choice
            pairs.evaluate(rows, pairs.alive[rows].argmax(axis=1), distinct=True)
