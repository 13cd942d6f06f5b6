"""Candidate plans: timed paths of each subsystem on its coarse abstraction, combined into one plan.

A subsystem's :class:`TimedPath` is a path ``n_0 … n_L`` of nodes of its
:class:`~agrefine.spec.coarse.SubsystemAbstraction` (cells of its controlled states) with a dwell per
node: the plan stays ``dwell[q]`` periods in ``n_q`` before it enters ``n_{q+1}`` (the abstraction's
estimate, plus what the search adds). :class:`PathFinder` lists a subsystem's paths from its start to
a target cell fewest periods first (Yen's k shortest loopless paths on the dwell; ties: the smaller
node sequence, so the order is deterministic).

:func:`joint_plan` combines one timed path per subsystem into the plan every subsystem refines along:
all start at step 0 and keep their own timing; one that arrives early stays in its last cell (a target
cell) until the slowest arrives, so every subsystem is on the same plan step at every step (the
composed controller's premise). A reach specification ends there (a finite plan), a stay specification
holds that cell for ever (the cycle of one cell: invariance). Joint cells that meet an obstacle, or more
steps than the horizon, make no plan.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..boxes import Box
from ..plan import Plan

__all__ = ["TimedPath", "PathFinder", "joint_plan"]


@dataclass(frozen=True)
class TimedPath:
    """Nodes ``n_0 … n_L`` and ``dwell[q] ≥ 1`` periods in ``n_q`` (``q < L``); ``n_L`` is a target cell."""

    nodes: tuple
    dwell: tuple

    @property
    def steps(self) -> int:
        """Periods until the last node: ``Σ dwell``."""
        return int(sum(self.dwell))

    def sequence(self) -> list:
        """The node at each step ``0 … steps``."""
        out = []
        for n, d in zip(self.nodes, self.dwell):
            out.extend([n] * d)
        return out + [self.nodes[-1]]

    def node_at(self, k: int) -> int:
        """The path index ``q`` of the node at step ``k`` (``L`` from :attr:`steps` on)."""
        t = 0
        for q, d in enumerate(self.dwell):
            t += d
            if k < t:
                return q
        return len(self.dwell)

    def slower(self, q: int) -> "TimedPath":
        """The same path with one more period in node ``q`` (``q = L``: none; the last node is held anyway)."""
        dwell = list(self.dwell)
        dwell[q] += 1
        return TimedPath(self.nodes, tuple(dwell))


class PathFinder:
    """The timed paths of one abstraction from ``starts`` to ``targets`` (node sets), fewest periods first
    (:meth:`path`); ``max_paths`` bounds how many are computed."""

    def __init__(self, abstraction, starts, targets, max_paths: int = 16):
        self.ab = abstraction
        self.starts = sorted(int(s) for s in starts)
        self.targets = frozenset(int(t) for t in targets)
        self.max_paths = max_paths
        self._found = []       # A: the k shortest so far
        self._pending = []     # B: candidates (cost, nodes, dwell)
        self._seen = set()

    def path(self, k: int) -> Optional[TimedPath]:
        """The ``k``-th shortest timed path (0: the shortest), or ``None`` if there are fewer."""
        while len(self._found) <= k and len(self._found) < self.max_paths:
            if not self._found:
                best = self._dijkstra(self.starts, frozenset(), frozenset())
                if best is None:
                    return None
                self._found.append(best)
                self._seen.add(best.nodes)
                continue
            self._spurs(self._found[-1])
            if not self._pending:
                return None
            _, nodes, dwell = heapq.heappop(self._pending)
            self._found.append(TimedPath(nodes, dwell))
        return self._found[k] if k < len(self._found) else None

    def _spurs(self, last: TimedPath):
        """Yen's step: deviations of ``last`` at each of its nodes."""
        for i in range(len(last.nodes) - 1):
            root, root_dwell = last.nodes[:i + 1], last.dwell[:i]
            banned_edges = {(p.nodes[i], p.nodes[i + 1]) for p in self._found
                            if len(p.nodes) > i + 1 and p.nodes[:i + 1] == root}
            spur = self._dijkstra([root[-1]], frozenset(root[:-1]), frozenset(banned_edges))
            if spur is None:
                continue
            nodes, dwell = root + spur.nodes[1:], root_dwell + spur.dwell
            if nodes in self._seen:
                continue
            self._seen.add(nodes)
            heapq.heappush(self._pending, (sum(dwell), nodes, dwell))

    def _dijkstra(self, sources, banned_nodes, banned_edges) -> Optional[TimedPath]:
        """The path of fewest periods from ``sources`` to a target (ties: the smaller node sequence)."""
        heap = [(0, (s,), ()) for s in sources if s not in banned_nodes]
        heapq.heapify(heap)
        done = set()
        while heap:
            cost, nodes, dwell = heapq.heappop(heap)
            n = nodes[-1]
            if n in done:
                continue
            done.add(n)
            if n in self.targets:
                return TimedPath(nodes, dwell)
            for m, d in self.ab.edges(n):
                if m in done or m in banned_nodes or (n, m) in banned_edges or m in nodes:
                    continue
                heapq.heappush(heap, (cost + d, nodes + (m,), dwell + (d,)))
        return None


def joint_plan(problem, abstractions, paths, spec) -> Optional[Plan]:
    """The plan of one timed path per subsystem (:data:`abstractions`, ``paths`` in the problem's
    subsystem order), or ``None`` if a joint cell meets an obstacle or the target is reached after more
    than the horizon (see module)."""
    steps = max(p.steps for p in paths)
    if not spec.stay:
        steps = max(steps, 1)  # a finite plan has two cells at least
    if steps > spec.steps_bound:
        return None
    lo = np.repeat(problem.x_lo[None], steps + 1, axis=0)
    hi = np.repeat(problem.x_hi[None], steps + 1, axis=0)
    for ab, path in zip(abstractions, paths):
        seq = path.sequence()
        seq = seq + [seq[-1]] * (steps + 1 - len(seq))
        c_lo, c_hi = ab.lo_hi(seq)
        lo[:, ab.dims], hi[:, ab.dims] = c_lo, c_hi
    if not spec.avoids(lo, hi).all():
        return None
    cells = [Box(a, b) for a, b in zip(lo, hi)]
    if spec.stay:
        return Plan(cells, cycle_start=steps)
    return Plan(cells)
