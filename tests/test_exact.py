"""Exact membership for the verifier (stldecomp.exact): the stacked evaluation of many sets at
once decides as the one-set test does, and no rounding, NaN or overflow turns a miss into an
accept."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp.exact import points_in_set, points_in_sets, reduce_last, unit_depths, unit_h_each
from stldecomp.plan import unit_h
from stldecomp.predicates import Ball, Box, Polytope

SQUARE = Polytope([[1, 0], [-1, 0], [0, 1], [0, -1]], [1, 1, 1, 1])
TRIANGLE = Polytope([[1, 1], [-1, 0], [0, -1]], [1, 0, 0])
HALF = Polytope([[0, -3]], [-1.5])  # y >= 0.5, a row that is not of unit norm


def _sets() -> list:
    return [Ball((0.0, 0.0), 5.0), Box((1.0, -2.0), (2.0, 0.5)), SQUARE, Ball((3.0, 1.0), 0.25),
            Box((0.0, 0.0), (2.0, 2.0)), TRIANGLE, HALF]


def test_stacked_h_is_the_sets_own_h_bit_for_bit_for_balls_and_boxes():
    rng = np.random.default_rng(7)
    sets = _sets()
    owner = np.sort(rng.integers(0, len(sets), 200))
    z = rng.normal(scale=3.0, size=(200, 2))
    values = unit_h_each(sets, owner, z)
    for k, pred in enumerate(sets):
        mine = owner == k
        if isinstance(pred, (Ball, Box)):
            assert np.array_equal(values[mine], pred.h(z[mine]))
        else:  # unit normals: the signed distance to the nearest face
            A, b = pred.halfspaces()
            expected = np.min((b - z[mine] @ A.T) / np.linalg.norm(A, axis=1), axis=1)
            np.testing.assert_allclose(values[mine], expected, rtol=1e-14, atol=1e-14)
    assert np.array_equal(unit_h(HALF, np.array([[0.0, 2.5]])), [2.0])


def test_a_borderline_point_is_decided_exactly_among_many_clear_ones():
    sets = [Ball((0.0, 0.0), 5.0), Box((0.0, 0.0), (2.0, 2.0)), SQUARE]
    heads = np.array([[3.0, 4.0], [0.1, 0.2], [1e17 + 1.0, 0.0], [0.0, 0.5], [1.0, 1.0], [0.5, 0.0]])
    tails = np.array([[0.0, 0.0], [0.0, 0.0], [1e17, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    owner = np.array([0, 0, 1, 1, 2, 2])
    found = unit_depths(sets, owner, heads, tails)
    assert found.exact.tolist() == [True, True, True]
    assert found.least.tolist() == [0.0, 0.5, 0.0]  # the ball and the square: a point on the boundary
    for bad, k in (([3.0, 4.0 + 2**-50], 0), ([1e17 + 16.0, 0.0], 1), ([1.0, 1.0 + 2**-52], 2)):
        moved = heads.copy()
        moved[2 * k] = bad
        found = unit_depths(sets, owner, moved, tails)
        assert found.exact.tolist() == [j != k for j in range(3)]


def test_nan_and_infinite_points_are_in_no_set():
    # A NaN compares false with every bound: the float test alone would accept it.
    for pred in _sets():
        for point in ([math.nan, 0.0], [0.0, math.inf], [-math.inf, math.nan]):
            assert not points_in_set(pred, np.array([point]), None)
            assert not points_in_sets([(pred, np.array([[0.5, 0.5], point]), None)])
            found = unit_depths([pred], np.array([0, 0]), np.array([[0.5, 0.5], point]), None)
            assert not found.exact[0]


def test_a_set_without_points_holds():
    found = unit_depths([SQUARE, Ball((0.0, 0.0), 1.0)], np.array([1]), np.array([[0.0, 0.0]]), None)
    assert found.exact.tolist() == [True, True] and found.least[0] == math.inf


coordinate = st.floats(min_value=-4.0, max_value=4.0, allow_nan=False, width=64)


@settings(deadline=None, max_examples=60)
@given(points=st.lists(st.tuples(st.integers(0, 6), coordinate, coordinate, coordinate, coordinate),
                       min_size=1, max_size=30),
       nudge=st.sampled_from([0.0, 2**-52, -(2**-52), 1e-17]))
def test_the_stacked_check_decides_every_set_as_the_one_set_check(points, nudge):
    sets = _sets()
    points = sorted(points)
    owner = np.array([p[0] for p in points])
    heads = np.array([[p[1], p[2]] for p in points]) * (1.0 + nudge)
    tails = np.array([[p[3], p[4]] for p in points]) * 0.5
    found = unit_depths(sets, owner, heads, tails)
    for k, pred in enumerate(sets):
        mine = owner == k
        assert found.exact[k] == (not mine.any() or points_in_set(pred, heads[mine], tails[mine]))
    items = [(sets[k], heads[owner == k], tails[owner == k]) for k in sorted(set(owner.tolist()))]
    assert points_in_sets(items) == bool(np.all(found.exact))



def test_reduce_last_gives_numpy_s_reduction_bit_for_bit():
    # The chain of elementwise calls stands in for op.reduce(x, axis=-1) in the plan check: the
    # same values, also for sums (numpy adds fewer than 8 terms of a row left to right).
    rng = np.random.default_rng(3)
    for m in range(1, 11):
        x = rng.normal(size=(300, 4, m)) * 10.0 ** rng.integers(-12, 12, size=(300, 4, m))
        for op in (np.minimum, np.maximum, np.add):
            assert np.array_equal(reduce_last(op, x), op.reduce(x, axis=-1))
            assert np.array_equal(reduce_last(op, x[:, 0]), op.reduce(x[:, 0], axis=-1))
