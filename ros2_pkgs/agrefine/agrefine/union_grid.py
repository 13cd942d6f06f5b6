"""The grid and summed-area table of a small :class:`~agrefine.boxes.BoxUnion`, in plain Python.

For a union of a few boxes the ~20 numpy calls of :meth:`BoxUnion.__init__ <agrefine.boxes.BoxUnion>`
cost more than the work (the refinement builds a target union per ``ValidSets`` step, most of
1–13 boxes). :func:`few_union_tables` computes the same integers: the sorted distinct faces per
dimension, each cell's cover count, the summed-area table of the uncovered cells.
"""
from __future__ import annotations

from bisect import bisect_left

__all__ = ["FEW_BOXES", "FEW_CELLS", "FEW_QUERIES", "few_union_tables"]

#: Unions of at most this many boxes, with at most ``FEW_CELLS`` table entries, are built here.
FEW_BOXES, FEW_CELLS = 16, 1024
#: :meth:`BoxUnion.contains <agrefine.boxes.BoxUnion.contains>` answers up to this many query boxes
#: in plain Python (``contains_few``: for so few, faster than the vectorised test of any number).
FEW_QUERIES = 32


def few_union_tables(los, his):
    """``(coords, sat, strides)`` of the union of the boxes ``[los[i], his[i]]`` (lists of ``d ≥ 1``
    floats, none empty), or ``None`` where this does not apply.

    coords: per dimension the sorted distinct faces (a single face doubled), as lists; sat: the
    summed-area table of the uncovered elementary cells with a zero border, flat in C order
    (shape ``len(coords[j])`` per dimension), as a list of ints; strides: its strides in entries.
    Bit for bit what :class:`~agrefine.boxes.BoxUnion` builds with numpy. ``None`` if there are
    more than :data:`FEW_BOXES` boxes or :data:`FEW_CELLS` entries, or a face is NaN or zero
    (which of ``-0.0`` and ``0.0`` numpy's sort keeps is its own affair).
    """
    if not los or len(los) > FEW_BOXES:
        return None
    d = len(los[0])
    coords = []
    for j in range(d):
        faces = {b[j] for b in los} | {b[j] for b in his}
        if 0.0 in faces or any(f != f for f in faces):
            return None
        c = sorted(faces)
        coords.append(c if len(c) > 1 else [c[0], c[0]])
    size, strides = 1, [0] * d
    for j in range(d - 1, -1, -1):
        strides[j] = size
        size *= len(coords[j])
    if size > FEW_CELLS:
        return None
    cover = [0] * size  # per cell (i_0, …): the boxes covering it, at entry Σ (i_j + 1) strides[j]
    for lo, hi in zip(los, his):
        offsets = [0]
        for c, x, y, stride in zip(coords, lo, hi, strides):
            a, b = bisect_left(c, x), bisect_left(c, y)  # the box spans cells a … b-1 (numpy's searchsorted)
            offsets = [o + (i + 1) * stride for o in offsets for i in range(a, b)]
        for o in offsets:
            cover[o] += 1
    inner = [0]  # the entries of the cells, in increasing order
    for c, stride in zip(coords, strides):
        inner = [o + (i + 1) * stride for o in inner for i in range(len(c) - 1)]
    sat = [0] * size
    for o in inner:
        if cover[o] <= 0:
            sat[o] = 1
    for stride in strides:  # prefix sums along each dimension (the border stays zero)
        for o in inner:
            sat[o] += sat[o - stride]
    return coords, sat, strides
