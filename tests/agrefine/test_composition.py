import numpy as np
from hypothesis import given, settings, strategies as st

from agrefine.boxes import volume
from agrefine.composition import SymbolSet, compose, compose_all, connected_groups, decompose, region_phrase


def random_partition(draw, dims, depth=3):
    """A random hierarchical partition of [0, 1]^len(dims): boxes split in 2 per dimension."""
    boxes = [(np.zeros(len(dims)), np.ones(len(dims)))]
    for _ in range(depth):
        nxt = []
        for lo, hi in boxes:
            if draw(st.booleans()):
                mid = (lo + hi) / 2
                for corner in np.ndindex(*([2] * len(dims))):
                    c = np.array(corner)
                    nxt.append((np.where(c, mid, lo), np.where(c, hi, mid)))
            else:
                nxt.append((lo, hi))
        boxes = nxt
    return SymbolSet(dims, np.array([b[0] for b in boxes]), np.array([b[1] for b in boxes]))


def assert_partition(s: SymbolSet, total_volume=1.0):
    vol = volume(s.lo, s.hi)
    assert np.all(vol > 0)
    assert np.isclose(vol.sum(), total_volume)  # covers (with disjoint interiors, below)
    lo_i = np.maximum(s.lo[:, None], s.lo[None])
    hi_i = np.minimum(s.hi[:, None], s.hi[None])
    overlap = np.prod(np.clip(hi_i - lo_i, 0, None), axis=-1)
    np.fill_diagonal(overlap, 0)
    assert np.all(overlap == 0)


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_composition_of_partitions_is_a_partition(data):
    a = random_partition(data.draw, [0, 1])  # I_i = {x1, x2}
    b = random_partition(data.draw, [1, 2])  # I_j = {x2, x3}, overlapping on x2
    c = compose(a, b)
    assert c.dims.tolist() == [0, 1, 2]
    assert_partition(c)
    # Every composed box projects into exactly one symbol of each operand (d_i well defined).
    for part in (a, b):
        idx = decompose(c, part)
        assert np.all(idx >= 0)
        pos = np.searchsorted(c.dims, part.dims)
        # The symbol found contains the projection; it is the unique one with positive overlap.
        inside = np.all((c.lo[:, None, pos] >= part.lo[None]) & (c.hi[:, None, pos] <= part.hi[None]), axis=-1)
        assert np.all(inside.sum(axis=1) == 1)


@settings(max_examples=30, deadline=None)
@given(st.data())
def test_composed_boxes_are_the_largest_possible(data):
    a = random_partition(data.draw, [0, 1], depth=2)
    b = random_partition(data.draw, [1, 2], depth=2)
    c = compose(a, b)
    ia, ib = decompose(c, a), decompose(c, b)
    # Each composed box is s_a on x1, s_b on x3 and s_a ∩ s_b on the shared x2: nothing larger
    # projects into both symbols, so no element is strictly contained in another one.
    assert np.array_equal(c.lo[:, 0], a.lo[ia, 0]) and np.array_equal(c.hi[:, 0], a.hi[ia, 0])
    assert np.array_equal(c.lo[:, 2], b.lo[ib, 1]) and np.array_equal(c.hi[:, 2], b.hi[ib, 1])
    assert np.array_equal(c.lo[:, 1], np.maximum(a.lo[ia, 1], b.lo[ib, 0]))
    assert np.array_equal(c.hi[:, 1], np.minimum(a.hi[ia, 1], b.hi[ib, 0]))


def test_disjoint_dimensions_give_the_cartesian_product():
    a = SymbolSet([0], [[0], [0.5]], [[0.5], [1]])
    b = SymbolSet([1], [[0], [0.25]], [[0.25], [1]])
    c = compose(a, b)
    assert len(c) == 4
    assert_partition(c)


def test_composition_of_valid_sets_keeps_only_overlapping_pairs():
    a = SymbolSet([0, 1], [[0, 0]], [[1, 0.5]])  # valid only for x2 in [0, 0.5]
    b = SymbolSet([1, 2], [[0.5, 0], [0.25, 0]], [[1, 1], [0.5, 1]])  # touches at x2 = 0.5, overlaps [0.25, 0.5]
    c = compose_all([a, b])
    assert len(c) == 1
    assert c.lo.tolist() == [[0, 0.25, 0]] and c.hi.tolist() == [[1, 0.5, 1]]


def test_region_as_a_product_of_factors_equals_the_full_composition(solved8):
    """Subsystems sharing no state compose as a Cartesian product: enumerating per group of
    connected subsystems gives the same region as folding ⋒ over all of them."""
    composed = solved8["composed"]
    sets = composed.valid_sets(0)
    full = compose_all(sets)
    region, frac = composed.guaranteed_region()
    assert len(region) == len(full)
    assert np.isclose(frac, volume(full.lo, full.hi).sum() / 2.0 ** 8)
    key = lambda s: sorted(map(tuple, np.concatenate([s.lo, s.hi], axis=1).tolist()))
    assert key(region) == key(full)
    groups = [sorted(composed.controllers[i].name for i in g) for g in connected_groups(sets)]
    assert sorted(groups) == [["S1"], ["S2", "S4", "S5"], ["S3"]]


def test_the_region_phrase_of_building8_is_the_count_and_the_percentage(solved8):
    composed = solved8["composed"]
    assert composed.guaranteed_box_count() == len(composed.guaranteed_region()[0]) == 32
    assert np.isclose(composed.guaranteed_log10_volume_fraction(), np.log10(composed.guaranteed_volume_fraction()))
    assert region_phrase(composed) == "32 boxes, 0.09766% of σ^0 by volume"


def test_a_region_of_hundreds_of_factors_reads_as_powers_of_ten(monkeypatch):
    """Issue 19 §1: the count of a product of factors printed in 190 digits, its share as 0 % (an underflow)."""
    from agrefine.solve import solve_problem
    from agrefine.problem import problem_from_dict
    from agrefine_sim.generate import building_problem

    composed = solve_problem(problem_from_dict(building_problem(64, operator="tube")))["composed"]
    factors = composed.guaranteed_components(0)
    count = composed.guaranteed_box_count()
    assert count == int(np.prod([len(c) for c in factors], dtype=object)) > 10**9  # exact, not a float
    log10 = composed.guaranteed_log10_volume_fraction()
    assert np.isclose(log10, np.log10(composed.guaranteed_volume_fraction()))
    phrase = region_phrase(composed)
    assert phrase == (f"{count / 10 ** int(np.log10(count)):.4g}e+{int(np.log10(count)):02d} boxes (the product of "
                      f"{len(factors)} factors' counts), {100 * composed.guaranteed_volume_fraction():.4g}% of σ^0 "
                      f"by volume")
    # Where the product of the factors' shares underflows (about 600 subsystems of this building), the share
    # is their logarithms' sum, as a power of ten.
    monkeypatch.setattr(composed, "guaranteed_volume_fraction", lambda: 0.0)
    exponent = int(np.floor(log10 + 2))
    assert region_phrase(composed).endswith(f"{10 ** (log10 + 2 - exponent):.4g}e{exponent:+03d}% of σ^0 by volume")


def test_powers_of_ten_carry_a_rounded_mantissa():
    from agrefine.composition import _power_of_ten

    assert [_power_of_ten(x) for x in (0, 2.5, -371.5, 0.99999, 8.999999)] == [
        "1e+00", "3.162e+02", "3.162e-372", "1e+01", "1e+09"]
