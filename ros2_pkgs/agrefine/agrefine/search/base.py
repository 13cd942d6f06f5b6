"""The interface every input search implements (``refinement.input_search``).

A search is made once per subsystem and called once per ``ValidSets`` step (Algorithm 2): for the
symbols ``todo`` of plan step ``k`` it finds, per symbol, an input ``u`` whose pair is valid,
``∅ ≠ π_I(RS^AG2(s, u)) ⊆ V_X^{k+1}``, or says there is none. :class:`InputSearch` states that
contract; :class:`PairsSearch` is the base of the strategies that decide from the pairs (symbol,
input) of one call (:class:`~agrefine.search.pairs.Pairs`: alive, known valid, evaluated, with the
step's reach cache and the monotone pruning).
"""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .pairs import Pairs

__all__ = ["InputSearch", "PairsSearch"]


class InputSearch(ABC):
    """An input search of one subsystem.

    reach: the subsystem's ``RS^AG1`` operator (:class:`~agrefine.obligations.AG1Reach`, which counts
    the evaluations); plan: ``σ^0 … σ^r``; ``budget()`` is called after every batch of evaluations (it
    may raise to stop the search).
    """

    def __init__(self, reach, plan, budget=None):
        self.reach, self.plan, self.budget = reach, plan, budget

    @abstractmethod
    def __call__(self, part, todo, target):
        """Choose an input for the symbols ``todo`` (``(t,)`` indices into ``part``, a
        :class:`~agrefine.refinement.StepPartition`) of plan step ``part.k``; ``target``: ``V_X^{k+1}``
        (a :class:`~agrefine.boxes.BoxUnion`). The step's ``part.cache`` is read and grown.

        Returns ``(choice, cache_hits)``: ``choice (t,)`` the index into ``part.inputs`` of a valid
        input of each symbol, ``-1`` where none is valid; ``cache_hits`` the reach boxes reused from
        the cache (not evaluations). A symbol gets ``-1`` only if no input is valid, unless the
        strategy says it is not complete (:class:`~agrefine.search.per_dimension.PerDimension`).
        """


class PairsSearch(InputSearch):
    """A search that decides from the pairs of one call: the step's cache is reused (and, for a
    method whose corners are ordered, prunes by monotonicity), then :meth:`choose` evaluates."""

    #: Cache entries rule out the pairs beyond them (monotonicity), if the operator's method
    #: ``orders_corners``.
    prune = True

    def __call__(self, part, todo, target):
        if todo.size == 0 or target.empty:
            return np.full(todo.size, -1, dtype=int), 0  # nothing can be inside an empty target
        prune = self.prune and self.reach.method.orders_corners
        pairs = Pairs(self.reach, self.plan, part, todo, target, prune, self.budget)
        hits = pairs.reuse(part.cache)
        return self.choose(pairs), hits

    @abstractmethod
    def choose(self, pairs) -> np.ndarray:
        """Evaluate pairs until every symbol of ``pairs.todo`` is decided; ``(t,)`` input index or -1."""
