import numpy as np
from hypothesis import given, settings, strategies as st

from agrefine.boxes import Box, BoxUnion, contains, intersect, is_empty, project, split_boxes, volume


def test_box_project_and_lists():
    b = Box([0, 1, 2], [1, 3, 5])
    assert b.project([2, 0]) == Box([2, 0], [5, 1])
    assert Box.from_list(b.as_list()) == b
    assert b.volume() == 1 * 2 * 3
    assert b.contains_point([0, 3, 2]) and not b.contains_point([0, 3.1, 2])


def test_batched_projection_intersection_and_containment():
    lo, hi = np.array([[0.0, 1, 2], [1, 1, 1]]), np.array([[1.0, 3, 5], [2, 2, 2]])
    p_lo, p_hi = project(lo, hi, [2, 0])
    assert p_lo.tolist() == [[2, 0], [1, 1]] and p_hi.tolist() == [[5, 1], [2, 2]]
    i_lo, i_hi = intersect(lo[0], hi[0], lo[1], hi[1])
    assert i_lo.tolist() == [1, 1, 2] and i_hi.tolist() == [1, 2, 2]
    assert not is_empty(i_lo, i_hi)  # a closed box may be degenerate and still non-empty
    assert is_empty(*intersect(np.array([0.0]), np.array([1.0]), np.array([1.5]), np.array([2.0])))
    assert contains(lo[0], hi[0], i_lo, i_hi) and not contains(i_lo, i_hi, lo[0], hi[0])


def test_split_covers_parent_exactly():
    lo, hi = split_boxes([[0, 0]], [[2, 1]], 2)
    assert lo.shape == (4, 2)
    assert np.isclose(volume(lo, hi).sum(), 2.0)
    assert lo.min(axis=0).tolist() == [0, 0] and hi.max(axis=0).tolist() == [2, 1]


def test_union_containment_exact_on_faces():
    u = BoxUnion([[0, 0], [1, 0]], [[1, 1], [2, 1]])  # two unit squares side by side
    assert u.contains([[0, 0]], [[2, 1]])[0]  # the union itself
    assert u.contains([[0.5, 0.5]], [[1.5, 0.5]])[0]  # degenerate box across the shared face
    assert u.contains([[1, 0]], [[1, 1]])[0]  # a segment on the shared face
    assert not u.contains([[0, 0]], [[2, 1.0000001]])[0]
    assert not u.contains([[-1e-12, 0]], [[1, 1]])[0]
    assert not BoxUnion(np.zeros((0, 2)), np.zeros((0, 2))).contains([[0, 0]], [[0, 0]])[0]


def test_union_with_hole_rejects_boxes_over_the_hole():
    # An L-shape: the unit square [1,2]x[1,2] is missing.
    u = BoxUnion([[0, 0], [1, 0], [0, 1]], [[1, 1], [2, 1], [1, 2]])
    assert not u.contains([[0.5, 0.5]], [[1.5, 1.5]])[0]
    assert u.contains([[0.5, 0.5]], [[1.5, 1.0]])[0]
    assert u.contains([[0.5, 0.5]], [[1.0, 1.5]])[0]


boxes = st.lists(st.tuples(st.integers(0, 7), st.integers(1, 3), st.integers(0, 7), st.integers(1, 3)),
                 min_size=0, max_size=6)


@settings(max_examples=150, deadline=None)
@given(boxes, st.tuples(st.floats(0, 10), st.floats(0, 3), st.floats(0, 10), st.floats(0, 3)))
def test_union_containment_agrees_with_dense_sampling(parts, query):
    lo = np.array([[a, c] for a, _, c, _ in parts], dtype=float).reshape(-1, 2)
    hi = np.array([[a + w, c + h] for a, w, c, h in parts], dtype=float).reshape(-1, 2)
    u = BoxUnion(lo, hi)
    q_lo = np.array([query[0], query[2]])
    q_hi = q_lo + np.array([query[1], query[3]])
    got = bool(u.contains(q_lo[None], q_hi[None])[0])
    # Reference: a fine grid of points of the query box (boxes have integer corners, so a
    # 1/8-spaced grid plus the query's own corners decides containment exactly for these inputs).
    xs = np.unique(np.concatenate([np.arange(np.ceil(q_lo[0] * 8), np.floor(q_hi[0] * 8) + 1) / 8, [q_lo[0], q_hi[0]]]))
    ys = np.unique(np.concatenate([np.arange(np.ceil(q_lo[1] * 8), np.floor(q_hi[1] * 8) + 1) / 8, [q_lo[1], q_hi[1]]]))
    mids_x = (xs[:-1] + xs[1:]) / 2 if xs.size > 1 else xs
    mids_y = (ys[:-1] + ys[1:]) / 2 if ys.size > 1 else ys
    pts = np.array([[x, y] for x in np.concatenate([xs, mids_x]) for y in np.concatenate([ys, mids_y])])
    covered = np.zeros(len(pts), dtype=bool)
    for a, b in zip(lo, hi):
        covered |= np.all((pts >= a) & (pts <= b), axis=1)
    assert got == bool(covered.all())
