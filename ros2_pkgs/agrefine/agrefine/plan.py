"""The plan ``ψ``: the cells ``σ^k`` the sampled system must visit at times ``kτ``.

Two forms (Sec. 2 of the paper). A *finite* plan ``σ^0 σ^1 … σ^r`` (Eq. 4): the controlled steps are
``k = 0 … r-1`` and ``σ^r`` is the last cell, reached at step ``r``. A *lasso* plan
``ψ_pref.(ψ_suff)^ω``: a finite prefix, then a finite cycle repeated forever; invariance (safety) is
the cycle of one cell. Every step of a lasso is controlled, for ever.

A :class:`Plan` is the sequence of its *positions*: the cells of the prefix, then those of the cycle
(``plan[j]``, ``len(plan)``, iteration). Plan step ``k ≥ 0`` is at position :meth:`Plan.position`:
``k`` within the prefix and the first pass of the cycle, then ``p + (k - p) mod L`` (prefix of
``p`` cells, cycle of ``L``). A position's successor (:meth:`Plan.successor`) is the next one, and the
last position of a cycle is followed by the cycle's first. Each position has its own partition and
controller ``C_i(s, j)`` (repeated cells are independent, as the paper treats them).
"""
from __future__ import annotations

from typing import Optional

from .boxes import Box

__all__ = ["Plan"]


class Plan:
    """A finite or a lasso plan over the positions ``cells`` (a sequence of :class:`~agrefine.boxes.Box`).

    cycle_start: the position where the cycle begins (``0 ≤ cycle_start < len(cells)``), ``None`` for a
    finite plan (which needs at least two cells).
    """

    def __init__(self, cells, cycle_start: Optional[int] = None):
        self.cells = tuple(cells)
        self._document = None  # document(), made on first use
        if cycle_start is not None and not 0 <= cycle_start < len(self.cells):
            raise ValueError(f"cycle_start {cycle_start} is not a position of a plan of {len(self.cells)} cells")
        if cycle_start is None and len(self.cells) < 2:
            raise ValueError("a finite plan has at least two cells (σ^0 … σ^r)")
        self.cycle_start = cycle_start

    # -- a sequence of positions ------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.cells)

    def __getitem__(self, j):
        return self.cells[j]

    def __iter__(self):
        return iter(self.cells)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Plan):
            return NotImplemented
        return self.cycle_start == other.cycle_start and len(self) == len(other) and all(
            a == b for a, b in zip(self.cells, other.cells))

    def __hash__(self):
        return hash((self.cycle_start, len(self.cells)))

    # -- its shape ----------------------------------------------------------------------------

    @property
    def lasso(self) -> bool:
        """Whether the plan has a cycle (holds for ever)."""
        return self.cycle_start is not None

    @property
    def prefix(self) -> tuple:
        """The cells before the cycle (all cells of a finite plan)."""
        return self.cells if self.cycle_start is None else self.cells[:self.cycle_start]

    @property
    def cycle(self) -> tuple:
        """The cells of the cycle (empty for a finite plan)."""
        return () if self.cycle_start is None else self.cells[self.cycle_start:]

    @property
    def controlled(self) -> range:
        """The positions with a controller: ``0 … r-1`` (finite), every position (lasso)."""
        return range(len(self.cells) - (0 if self.lasso else 1))

    @property
    def cycle_positions(self) -> range:
        """The positions of the cycle (empty for a finite plan)."""
        return range(self.cycle_start if self.lasso else len(self.cells), len(self.cells))

    @property
    def horizon(self) -> Optional[int]:
        """The last plan step, ``r``, of a finite plan; ``None`` for a lasso (no last step)."""
        return None if self.lasso else len(self.cells) - 1

    def successor(self, j: int) -> int:
        """The position after position ``j`` (the cycle's first after its last)."""
        if j + 1 < len(self.cells):
            return j + 1
        if self.lasso and j == len(self.cells) - 1:
            return self.cycle_start
        raise IndexError(f"position {j} of a finite plan of {len(self.cells)} cells has no successor")

    def next_cell(self, j: int) -> Box:
        """``σ`` of the position after ``j``."""
        return self.cells[self.successor(j)]

    def position(self, k: int) -> int:
        """The position of plan step ``k ≥ 0``; a finite plan has steps ``0 … r`` only."""
        if k < 0:
            raise IndexError(f"plan step {k} < 0")
        if k < len(self.cells):
            return k
        if not self.lasso:
            raise IndexError(f"plan step {k} beyond the last, {len(self.cells) - 1}")
        p, cycle = self.cycle_start, len(self.cells) - self.cycle_start
        return p + (k - p) % cycle

    def cell_at(self, k: int) -> Box:
        """``σ^k``: the cell of plan step ``k``."""
        return self.cells[self.position(k)]

    def steps_for(self, cycles: int) -> int:
        """The last plan step after the prefix and ``cycles`` passes of the cycle (finite: ``r``)."""
        if not self.lasso:
            return len(self.cells) - 1
        return self.cycle_start + cycles * (len(self.cells) - self.cycle_start)

    # -- documents ------------------------------------------------------------------------------

    def document(self):
        """The JSON form: a list of cells (finite) or ``{"prefix": [...], "cycle": [...]}`` (lasso), each cell
        ``[[lo, hi], ...]``. Made once and shared (every controller document of the plan embeds it): read it,
        deep-copy it to change it."""
        if self._document is None:
            if not self.lasso:
                self._document = [c.as_list() for c in self.cells]
            else:
                self._document = {"prefix": [c.as_list() for c in self.prefix],
                                  "cycle": [c.as_list() for c in self.cycle]}
        return self._document

    @classmethod
    def from_document(cls, doc) -> "Plan":
        """The inverse of :meth:`document` (``ValueError``, ``TypeError`` or ``KeyError`` if malformed)."""
        if isinstance(doc, dict):
            if set(doc) - {"prefix", "cycle"} or not isinstance(doc.get("cycle"), list) or not doc["cycle"]:
                raise ValueError("a lasso plan is {prefix: [cells], cycle: [at least one cell]}")
            prefix = doc.get("prefix") or []
            if not isinstance(prefix, list):
                raise ValueError("the prefix of a lasso plan is a list of cells")
            return cls([Box.from_list(c) for c in prefix + doc["cycle"]], cycle_start=len(prefix))
        if not isinstance(doc, list):
            raise ValueError("a plan is a list of cells or {prefix, cycle}")
        return cls([Box.from_list(c) for c in doc])

    def __repr__(self) -> str:
        if not self.lasso:
            return f"Plan(finite, {len(self.cells)} cells)"
        return f"Plan(prefix {self.cycle_start}, cycle {len(self.cells) - self.cycle_start})"
