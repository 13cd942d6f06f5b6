"""The reach cache of one plan step: every evaluated pair (symbol, input) and its boxes.

Reach boxes do not depend on the target, so :mod:`agrefine.input_search`'s strategies (and
:mod:`agrefine.policies`, :mod:`agrefine.aimed_search`) read them again at every later check
of the step; the arrays an evaluation adds are derived once here for those reads.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

__all__ = ["ReachCache", "signed_corners"]


class ReachCache:
    """Evaluated pairs of one plan step: symbol id, its signed corners, input index, boxes.

    ``z_up``/``z_low`` are the symbol's ε-upper/ε-lower corners in signed coordinates
    (``ε x``, so the order is componentwise); ``lo``/``hi`` the clipped ``π_I(RS^AG2)``,
    ``raw_lo``/``raw_hi`` the unclipped ``π_I(RS^AG1)``, all ``(E, d)``. Derived per entry, for
    the searches: ``ok`` (E,) the clipped box is bounded and non-empty; ``bounded`` (E,) the raw
    box is; ``keys`` ``(E, 4d)`` ``[hi, -lo, raw_lo, -raw_hi]`` (every failure is a key above a
    threshold, :func:`agrefine.input_search._failures`); ``zkeys`` ``(E, 4, d)`` ``[z_up, -z_low, z_low, -z_up]`` (the
    corner each failure kind prunes beyond, :meth:`agrefine.input_search._Pairs.absorb`).
    """

    FIELDS = ("sym", "z_up", "z_low", "inp", "lo", "hi", "raw_lo", "raw_hi", "empty")
    DERIVED = ("ok", "bounded", "keys", "zkeys")

    def __init__(self, d: int):
        self.sym = np.zeros(0, dtype=np.int64)
        self.inp = np.zeros(0, dtype=np.int64)
        self.empty = np.zeros(0, dtype=bool)
        for name in ("z_up", "z_low", "lo", "hi", "raw_lo", "raw_hi"):
            setattr(self, name, np.zeros((0, d)))
        self.ok, self.bounded = np.zeros(0, dtype=bool), np.zeros(0, dtype=bool)
        self.keys, self.zkeys = np.zeros((0, 4 * d)), np.zeros((0, 4, d))
        self._key_sign = np.repeat([1.0, -1.0, 1.0, -1.0], d)

    def add(self, **fields):
        """Append entries (every name of :attr:`FIELDS`, arrays of equal length); the derived ones follow."""
        keys = np.concatenate([fields["hi"], fields["lo"], fields["raw_lo"], fields["raw_hi"]], axis=1)
        keys *= self._key_sign
        finite = np.isfinite(keys)
        d = finite.shape[1] // 4
        fields["ok"] = finite[:, :2 * d].all(axis=1) & ~np.asarray(fields["empty"], dtype=bool)
        fields["bounded"] = finite[:, 2 * d:].all(axis=1)
        fields["keys"] = keys
        z_up, z_low = fields["z_up"], fields["z_low"]
        fields["zkeys"] = np.stack([z_up, -z_low, z_low, -z_up], axis=1)
        for name in self.FIELDS + self.DERIVED:
            setattr(self, name, np.concatenate([getattr(self, name), fields[name]]))

    def tail(self, start: int) -> SimpleNamespace:
        """The entries from ``start`` on: every field and derived array, as views."""
        return SimpleNamespace(**{name: getattr(self, name)[start:] for name in self.FIELDS + self.DERIVED})

    def __len__(self):
        return self.sym.size


def signed_corners(lo, hi, eps):
    """ε-upper and ε-lower corners in signed coordinates ``ε x``: ``(z_up, z_low)``."""
    pos = eps > 0
    return np.where(pos, hi, -lo), np.where(pos, lo, -hi)
