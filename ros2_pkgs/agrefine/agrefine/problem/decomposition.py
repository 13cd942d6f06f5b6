"""Decomposition of the system into subsystems (Sec. 3.1).

Subsystem ``i`` controls the states ``I_i^c`` with its own inputs ``J_i``,
observes ``I_i^o`` and treats the unobserved states ``K_i`` and the foreign
inputs ``L_i`` as disturbances. The ``I_i^c`` must partition the states and
the ``J_i`` the inputs. Indices are 0-based positions in the full vectors.
"""
from __future__ import annotations

from collections import Counter

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import ProblemError
from .input_grid import ProductGrid

__all__ = ["Subsystem", "check_decomposition"]


@dataclass
class Subsystem:
    """One subsystem: index arrays into the state and input vectors, and its input grid.

    controlled (``I^c``), observed (``I^o``), inputs (``J``): int arrays.
    input_values: ``(M, |J|)`` candidate inputs ``U_i`` in the order they are tried (an array, or a
    :class:`~agrefine.problem.input_grid.ProductGrid` for a large grid).
    """

    name: str
    controlled: np.ndarray
    observed: np.ndarray
    inputs: np.ndarray
    input_values: np.ndarray
    n: int
    p: int

    def __post_init__(self):
        self.controlled = np.asarray(self.controlled, dtype=int)
        self.observed = np.asarray(self.observed, dtype=int)
        self.inputs = np.asarray(self.inputs, dtype=int)
        if not isinstance(self.input_values, ProductGrid):
            self.input_values = np.asarray(self.input_values, dtype=float).reshape(-1, self.inputs.size)

    @cached_property
    def modelled(self) -> np.ndarray:
        """``I_i = I_i^c ∪ I_i^o`` in state order: the dimensions of the symbols (read only;
        computed once: the refinement reads it for every batch of reach boxes)."""
        out = np.sort(np.concatenate([self.controlled, self.observed]))
        out.flags.writeable = False
        return out

    @property
    def unobserved(self) -> np.ndarray:
        """``K_i``: states neither controlled nor observed."""
        return np.setdiff1d(np.arange(self.n), self.modelled)

    @property
    def foreign_inputs(self) -> np.ndarray:
        """``L_i``: inputs of other subsystems."""
        return np.setdiff1d(np.arange(self.p), self.inputs)

    @cached_property
    def observed_in_modelled(self) -> np.ndarray:
        """Positions of ``I^o`` within ``I`` (columns of a symbol; read only, computed once)."""
        out = np.searchsorted(self.modelled, self.observed)
        out.flags.writeable = False
        return out


def check_decomposition(subsystems, state_names, input_names):
    """Raise :class:`ProblemError` unless ``I^c`` partition the states and ``J`` the inputs."""
    names = [s.name for s in subsystems]
    counts = Counter(names)
    for name in names:  # the first name that is used more than once
        if counts[name] > 1:
            raise ProblemError(f"subsystems: name {name!r} is used twice")
    for kind, attr, labels in (("state", "controlled", state_names), ("input", "inputs", input_names)):
        owner = {}
        for s in subsystems:
            for idx in getattr(s, attr):
                if idx in owner:
                    raise ProblemError(
                        f"subsystems: {kind} {labels[idx]} is {'controlled' if kind == 'state' else 'used'} by both "
                        f"{owner[idx]} and {s.name}; the {'I^c' if kind == 'state' else 'J'} sets must be a partition")
                owner[idx] = s.name
        missing = [labels[i] for i in range(len(labels)) if i not in owner]
        if missing:
            raise ProblemError(
                f"subsystems: {kind}{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                f"{'are' if len(missing) > 1 else 'is'} {'controlled' if kind == 'state' else 'used'} by no subsystem; "
                f"the {'I^c' if kind == 'state' else 'J'} sets must be a partition")
    for s in subsystems:
        both = np.sort(s.controlled[np.isin(s.controlled, s.observed)])  # not intersect1d: it imports numpy.ma
        if both.size:
            raise ProblemError(f"subsystems.{s.name}: state {state_names[both[0]]} is both controlled and observed")
        if s.controlled.size == 0:
            raise ProblemError(f"subsystems.{s.name}: controls no state")
