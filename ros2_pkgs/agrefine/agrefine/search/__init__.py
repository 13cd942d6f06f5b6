"""The input searches: a valid input for each symbol of a ``ValidSets`` call, with few reach evaluations.

A pair ``(s, u)`` is valid when ``∅ ≠ π_I(RS^AG2(s, u)) ⊆ V_X^{k+1}``. Three strategies,
one class each, registered by name in :data:`SEARCHES` (``refinement.input_search``; the interface:
:class:`~agrefine.search.base.InputSearch`), and a fourth for input grids too large to enumerate,
:class:`~agrefine.search.per_dimension.PerDimension`:

- :class:`Exhaustive`: evaluate every input of every symbol, in bounded batches (the reference);
- :class:`Ordered`: walk the inputs in the configured order, evaluating only the first one
  not yet ruled out — the choice is exactly "first valid in the configured order";
- :class:`Guided`: evaluate, per symbol, the surviving input whose reach box — predicted by
  a least-squares fit, linear in the symbol's corners and the input, of the step's cached
  boxes — overflows the target's bounding box least; while fewer boxes are cached than
  twice the fit's coefficients, the survivor nearest the centre of the survivors. The
  choice may differ from ``ordered``'s, the valid sets do not;
- :class:`~agrefine.search.aimed.Aimed`: ``guided`` with the fit over the boxes of every plan
  step searched so far, and, for a symbol predicted invalid under every surviving input,
  the input whose predicted failures rule out the most survivors (a proof aimed at
  invalidity). Again only the evaluation order differs: the valid sets are the exhaustive
  search's.

Ruling out uses monotonicity, the property the operator itself rests on. A reach box
is spanned by two corner trajectories: the ε-upper one starts at the symbol's ε-upper
corner, the ε-lower one at its ε-lower corner, both under ``u_J`` (the foreign inputs at
their extremes). Each is order-preserving in its initial state *and* in ``u_J`` (along
the input signs ``δ``). So if the ε-upper trajectory of ``(s, u)`` ends above the
bounding box of ``V_X^{k+1}`` in some dimension, so does that of every pair ``(s', u')``
of the same step whose ε-upper corner is above ``s``'s and ``u' ≥_δ u``: all those pairs
are invalid. Likewise below, and for the emptiness of ``RS^AG2`` (an observed state
beyond ``σ^{k+1}``). Entries of split parents keep pruning their children. Only
provably invalid pairs are dropped, so the valid sets equal the exhaustive search's.

Operators whose boxes are not spanned by such trajectories (``mixed_monotone``,
``growth_bound``: bounds from Jacobian bounds over a per-box enclosure, which differ from
box to box) declare ``orders_corners = False``; there no pair is ruled out by another's
box, so ``ordered`` evaluates a symbol's inputs in order up to its first valid one and
``guided`` evaluates the predicted best first and stops at any valid one: both still give
the exhaustive search's valid sets (``ordered`` also its choices), with every invalid symbol
costing all its inputs.

Reach boxes are cached per (symbol, input) — they do not depend on the target — and a
later check against a grown target reuses them (counted as cache hits, not evaluations;
:class:`~agrefine.search.cache.ReachCache`).
"""
from __future__ import annotations

from .aimed import Aimed
from .base import InputSearch, PairsSearch
from .cache import ReachCache
from .exhaustive import Exhaustive, Ordered
from .guided import Guided
from .per_dimension import PerDimension
from .valid_inputs import all_valid_inputs

__all__ = ["InputSearch", "PairsSearch", "Exhaustive", "Ordered", "Guided", "Aimed", "PerDimension", "ReachCache",
           "SEARCHES", "make_search", "all_valid_inputs"]

#: ``refinement.input_search`` -> strategy.
SEARCHES = {"exhaustive": Exhaustive, "ordered": Ordered, "guided": Guided, "aimed": Aimed,
            "per_dimension": PerDimension}


def make_search(name: str, reach, plan, budget=None) -> InputSearch:
    """The strategy ``name`` of :data:`SEARCHES` for the ``RS^AG1`` operator ``reach`` and the plan ``plan``."""
    return SEARCHES[name](reach, plan, budget=budget)
