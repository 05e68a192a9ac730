"""Predicates: h, vertices, box containment (Prop. 3), flip, Minkowski sums (Prop. 2)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp import Ball, Box, Polytope
from stldecomp.predicates import _is_bounded, _is_bounded_lp, box_vertices, polytopes

SEED = 1234


def test_ball_h_is_radius_minus_distance() -> None:
    ball = Ball((1.0, 2.0, 3.0), 2.0)
    z = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 6.0]])
    np.testing.assert_allclose(ball.h(z), [2.0, -1.0])
    assert ball.vertices() is None and ball.is_bounded


def test_box_h_is_eq_9a_and_has_2n_vertices() -> None:
    box = Box((0.0, 0.0, 0.0), (2.0, 4.0, 6.0))
    assert box.vertices().shape == (8, 3)
    np.testing.assert_allclose(box.h(np.zeros(3)), 1.0)
    np.testing.assert_allclose(box.h(np.array([1.0, 0.0, 0.0])), 0.0)
    np.testing.assert_allclose(box.h(box.vertices()), 0.0)
    assert box.volume == pytest.approx(48.0)


def test_polytope_half_plane_is_unbounded_and_valid() -> None:
    half = Polytope([[-1.0, 0.0]], [-5.0])  # x >= 5
    assert not half.is_bounded and half.vertices() is None
    assert half.contains([6.0, -100.0]) and not half.contains([4.0, 0.0])


def test_polytope_triangle_vertices() -> None:
    tri = Polytope([[-1, 0], [0, -1], [1, 1]], [0, 0, 1])
    verts = sorted(map(tuple, np.round(tri.vertices(), 9)))
    assert verts == [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0)]


@pytest.mark.parametrize("A,b,match", [
    ([[1, 0], [-1, 0]], [-1, -1], "empty"),          # x <= -1 and x >= 1
    ([[1, 0], [-1, 0]], [0, 0], "empty interior"),   # x = 0
    ([[0, 0]], [1], "zero row"),
])
def test_invalid_polytopes_are_rejected(A, b, match) -> None:
    with pytest.raises(ValueError, match=match):
        Polytope(A, b)


@pytest.mark.parametrize("bad", [{"radius": 0.0}, {"radius": -1.0}, {"radius": float("nan")}])
def test_ball_radius_must_be_positive(bad) -> None:
    with pytest.raises(ValueError):
        Ball((0.0, 0.0), **bad)


def test_box_sizes_must_be_positive() -> None:
    with pytest.raises(ValueError):
        Box((0.0, 0.0), (1.0, 0.0))


@pytest.mark.parametrize("pred", [Ball((1.0, -2.0), 1.5), Box((1.0, -2.0), (1.0, 3.0)),
                                  Polytope([[1, 1], [-1, 0], [0, -1]], [3, 0, 0])])
def test_flip_is_h_of_minus_z(pred) -> None:
    z = np.random.default_rng(SEED).normal(size=(50, 2)) * 3
    np.testing.assert_allclose(pred.flip().h(z), pred.h(-z))


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 3), st.integers(0, 10_000))
def test_box_containment_agrees_with_dense_sampling(n: int, seed: int) -> None:
    """Prop. 3: a box lies in a concave super-level set iff all its vertices do."""
    rng = np.random.default_rng(seed)
    box = Box(rng.normal(size=n), rng.uniform(0.1, 2.0, size=n))
    ball = Ball(rng.normal(size=n) * 0.5, rng.uniform(0.5, 3.0))
    inside = ball.contains_box(box)
    pts = box.center + (rng.uniform(-0.5, 0.5, size=(2000, n)) * box.size)
    if inside:
        assert np.all(ball.h(pts) >= -1e-12)
    else:
        assert np.any(ball.h(box.vertices()) < 0)


def test_minkowski_sum_of_boxes_adds_centres_and_sizes() -> None:
    a, b = Box((1.0, 2.0), (1.0, 2.0)), Box((-3.0, 0.5), (0.5, 0.5))
    s = a.minkowski_sum(b)
    assert s.center == (-2.0, 2.5) and s.size == (1.5, 2.5)
    # every sum of a point of a and a point of b lies in s
    rng = np.random.default_rng(SEED)
    pa = a.center + (rng.uniform(-0.5, 0.5, (500, 2)) * a.size)
    pb = b.center + (rng.uniform(-0.5, 0.5, (500, 2)) * b.size)
    assert np.all(s.h(pa + pb) >= -1e-12)


def test_box_vertices_batched() -> None:
    v = box_vertices(np.zeros((3, 2)), np.ones((3, 2)))
    assert v.shape == (3, 4, 2)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 4), m=st.integers(1, 9), seed=st.integers(0, 2**32 - 1),
       flat=st.booleans(), dup=st.booleans())
def test_boundedness_from_the_hull_of_normals_agrees_with_the_lp(n, m, seed, flat, dup) -> None:
    """0 inside the hull of the unit facet normals iff no recession direction (Gordan)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n))
    if flat and n > 1:
        A[:, -1] = np.abs(A[:, -1])  # every normal in a half-space: a recession direction -e_n
    if dup:
        A = np.vstack([A, 2.0 * A[:1]])  # a repeated facet direction
    assert _is_bounded(A) == _is_bounded_lp(A)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 4), extra=st.integers(1, 6), seed=st.integers(0, 2**32 - 1),
       rounded=st.booleans())
def test_enumerated_vertices_are_qhulls_and_boundedness_its_hulls(n, extra, seed, rounded) -> None:
    """The enumeration of facet subsets (no qhull) finds the vertices and the recession rays
    that qhull's halfspace intersection and hull of the normals find."""
    from scipy.spatial import ConvexHull, HalfspaceIntersection

    from stldecomp.predicates import _BOUNDED_TOL, _enumerated_vertices, _has_recession_ray

    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n + extra, n))
    if rounded:
        A = np.round(A, 1) + np.where(np.round(A, 1) == 0.0, 0.5, 0.0)  # repeated normals, >n facets at a vertex
    normals = A / np.linalg.norm(A, axis=1)[:, None]
    b = rng.uniform(0.5, 2.0, size=A.shape[0])
    try:
        hull = ConvexHull(normals)
    except Exception:  # noqa: BLE001 - a flat set of normals: the LP decides, tested above
        return
    bounded = bool(np.all(hull.equations[:, -1] < -_BOUNDED_TOL))
    assert (not _has_recession_ray(normals)) == bounded
    if bounded:
        poly = Polytope(A, b)
        hs = HalfspaceIntersection(np.hstack([A, -b[:, None]]), poly.interior_point)
        qhull = np.unique(np.round(hs.intersections, 9), axis=0)
        ours = _enumerated_vertices(A, b)
        assert ours is not None
        ours = np.unique(np.round(ours, 9), axis=0)
        # the same set of vertices to within 1e-8, each way (rounding both to 9 digits and
        # comparing exactly split a vertex on a rounding boundary: ...67 against ...68 for
        # seed 245, n 4, extra 6, rounded)
        gap = np.linalg.norm(ours[:, None, :] - qhull[None, :, :], axis=2)
        assert gap.min(axis=0).max() < 1e-8 and gap.min(axis=1).max() < 1e-8


def test_many_facets_go_to_qhull_and_give_the_same_vertices(monkeypatch) -> None:
    from stldecomp import predicates

    angles = np.linspace(0.0, 2.0 * np.pi, 40, endpoint=False)
    A, b = np.column_stack([np.cos(angles), np.sin(angles)]), np.ones(40)
    enumerated = Polytope(A, b).vertices()
    monkeypatch.setattr(predicates, "ENUMERATION_LIMIT", 10)  # C(40, 2) = 780 > 10
    assert predicates._enumerated_vertices(A, b) is None
    fresh = Polytope(A, b)
    assert fresh.is_bounded
    assert np.allclose(fresh.vertices(), enumerated, atol=1e-9)


def test_a_wedge_opening_by_1e_12_has_an_interior() -> None:
    """A normal with a tiny component put the Chebyshev anchor at the far apex, where the LP
    solver (dropping entries below 1e-9) saw no room: such sets were called empty."""
    for rows in ([[0.0, 1.0], [0.0, 1.0], [1e-12, -1.0]], [[0.0, 1.0], [0.0, 2.0], [1e-12, -1.0]]):
        for poly in (Polytope(rows, [1.0, 1.0, 1.0]), polytopes([(rows, [1.0, 1.0, 1.0])] * 2)[1]):
            assert poly.h(poly.interior_point) > 0.1
            assert not poly.is_bounded


def test_boundedness_of_slabs_wedges_and_simplices() -> None:
    assert not _is_bounded(np.array([[1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]]))   # slab
    assert not _is_bounded(np.array([[1.0, 1.0], [1.0, -1.0], [1.0, 0.0]]))   # wedge
    assert _is_bounded(np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]]))      # triangle
    assert _is_bounded(np.vstack([np.eye(3), -np.eye(3)]))                    # cube
    assert not _is_bounded(np.vstack([np.eye(3), -np.eye(3)[:2]]))           # open in -z


def test_many_polytopes_at_once_are_the_polytopes_one_at_a_time() -> None:
    rng = np.random.default_rng(SEED)
    pairs = []
    for k in range(12):
        n = 2 + k % 2
        A = rng.normal(size=(n + 2 + k % 3, n))
        pairs.append((A, rng.uniform(0.5, 50.0, size=A.shape[0]) * 10.0 ** (k % 4)))
    pairs.append(([[-1.0, 0.0]], [-5.0]))  # a half-plane: closed form, no LP
    together = polytopes(pairs)
    for poly, (A, b) in zip(together, pairs, strict=True):
        alone = Polytope(A, b)
        assert (poly.A, poly.b) == (alone.A, alone.b)
        assert poly.h(poly.interior_point) > 0  # strictly inside
        # both are Chebyshev centres: the same depth (the centre need not be unique)
        assert poly.h(poly.interior_point) == pytest.approx(alone.h(alone.interior_point), rel=1e-6)
        assert poly.is_bounded == alone.is_bounded


def test_many_polytopes_with_an_empty_one_raise_like_one() -> None:
    square = ([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], [1.0, 1.0, 1.0, 1.0])
    empty = ([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]], [0.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="is empty"):
        polytopes([square, empty, square])


def test_an_enumeration_that_keeps_too_few_vertices_leaves_them_to_qhull(monkeypatch) -> None:
    from stldecomp import predicates

    A, b = np.vstack([np.eye(2), -np.eye(2)]), np.ones(4)
    monkeypatch.setattr(predicates, "_ENUMERATION_TOL", -1.0)  # every candidate rejected
    assert predicates._enumerated_vertices(A, b) is None
    assert np.allclose(np.sort(Polytope(A, b).vertices(), axis=0),
                       np.sort(box_vertices([0.0, 0.0], [2.0, 2.0]), axis=0))
