"""Exact set membership for the verifier: no rounding can turn a miss into an accept.

The verifier's two geometric questions are decided on the float inputs *exactly*, as if in
real arithmetic:

* :func:`box_sum_in_set`: does the Minkowski sum of a chain's boxes H(p_k, ν_k) (Prop. 2:
  centre Σ p_k, size Σ ν_k) lie in the set B (Prop. 3)?
* :func:`points_in_set`: do the relative states z = w_j - w_i of a witness lie in B?

Each is first evaluated in floating point together with a rigorous bound on its rounding
error (:data:`ERROR_FACTOR` times the number of operations times the unit roundoff times
the magnitudes involved, a bound of the standard form γ_k = k u / (1 - k u) with room to
spare). A value beyond its bound decides; only the inconclusive cases are recomputed in
rational arithmetic (``fractions.Fraction`` of the float inputs), which is exact. So
centres 1e17, 10.3 and -1e17, whose float sum is 0 but whose exact sum is 10.3 + (rounding of
1e17), are judged by the exact sum. Balls, boxes and polytopes are exact; a predicate kind
without an exact rule here is judged by its own ``h`` at exactly rounded sums (``math.fsum``),
and :data:`EXACT_KINDS` says which kinds are exact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction

import numpy as np
from numpy.typing import NDArray

from .predicates import Ball, Box, Polytope, Predicate

__all__ = ["ERROR_FACTOR", "EXACT_KINDS", "box_sum_in_set", "points_in_set", "points_in_sets"]

#: Safety factor on the rounding-error bound of the float evaluation (the analysis gives 1).
ERROR_FACTOR: float = 8.0
#: Predicate kinds decided exactly.
EXACT_KINDS: tuple[str, ...] = ("ball", "box", "halfspaces")

_U = float(np.finfo(float).eps)


def _fr(values: Sequence[float] | NDArray[np.float64]) -> list[Fraction]:
    return [Fraction(float(v)) for v in values]


def _exact_sum(rows: NDArray[np.float64]) -> list[Fraction]:
    """Σ_k rows[k] per column, exactly."""
    return [sum((Fraction(float(v)) for v in col), Fraction(0)) for col in rows.T]


def box_sum_in_set(pred: Predicate, centers: NDArray[np.float64], sizes: NDArray[np.float64]) -> bool:
    """Whether H(Σ_k p_k, Σ_k ν_k) ⊆ B, decided exactly (``centers``, ``sizes``: (m, n)).

    Box B = H(c, s): |P - c| + S/2 <= s/2 componentwise; polytope {A z <= b}: a_i·P +
    |a_i|·S/2 <= b_i for every row (the largest value over the box's vertices); ball:
    ‖|P - c| + S/2‖² <= r² (the farthest vertex).
    """
    centers = np.atleast_2d(np.asarray(centers, dtype=float))
    sizes = np.atleast_2d(np.asarray(sizes, dtype=float))
    m, n = centers.shape
    P, S = centers.sum(axis=0), sizes.sum(axis=0)
    mag = np.abs(centers).sum(axis=0) + sizes.sum(axis=0) / 2.0
    ops = m + n + 4
    if isinstance(pred, Box):
        c, s = np.asarray(pred.center, dtype=float), np.asarray(pred.size, dtype=float)
        value = s / 2.0 - (np.abs(P - c) + S / 2.0)
        bound = ERROR_FACTOR * ops * _U * (mag + np.abs(c) + s)
        if np.all(value > bound):
            return True
        if np.any(value < -bound):
            return False
        Pe, Se = _exact_sum(centers), _exact_sum(sizes)
        return all(abs(p - cc) + ss / 2 <= half / 2
                   for p, ss, cc, half in zip(Pe, Se, _fr(c), _fr(s), strict=True))
    if isinstance(pred, Polytope):
        A, b = pred.halfspaces()
        absA = np.abs(A)
        value = b - A @ P - absA @ S / 2.0
        bound = ERROR_FACTOR * ops * _U * (np.abs(b) + absA @ mag)
        if np.all(value > bound):
            return True
        if np.any(value < -bound):
            return False
        Pe, Se = _exact_sum(centers), _exact_sum(sizes)
        for k in np.flatnonzero(value <= bound):
            row = _fr(A[k])
            total = sum((a * p + abs(a) * ss / 2 for a, p, ss in zip(row, Pe, Se, strict=True)),
                        Fraction(0))
            if total > Fraction(float(b[k])):
                return False
        return True
    if isinstance(pred, Ball):
        c, r = np.asarray(pred.center, dtype=float), float(pred.radius)
        far = np.abs(P - c) + S / 2.0
        value = r - float(np.linalg.norm(far))
        bound = ERROR_FACTOR * (ops + n) * _U * (r + float(np.linalg.norm(mag + np.abs(c))))
        if value > bound:
            return True
        if value < -bound:
            return False
        Pe, Se = _exact_sum(centers), _exact_sum(sizes)
        squared = sum(((abs(p - cc) + ss / 2) ** 2 for p, ss, cc in zip(Pe, Se, _fr(c), strict=True)),
                      Fraction(0))
        return squared <= Fraction(r) ** 2
    # Another kind: its own vertex test on exactly rounded sums.
    P = np.array([math.fsum(col) for col in centers.T])
    S = np.array([math.fsum(col) for col in sizes.T])
    return bool(pred.contains_box(Box(P, np.maximum(S, np.finfo(float).tiny)), tol=0.0))


def points_in_set(pred: Predicate, heads: NDArray[np.float64], tails: NDArray[np.float64] | None) -> bool:
    """Whether every z_k = heads[k] - tails[k] (or heads[k] without tails) lies in B, exactly."""
    heads = np.atleast_2d(np.asarray(heads, dtype=float))
    tails_arr = None if tails is None else np.atleast_2d(np.asarray(tails, dtype=float))
    z = heads if tails_arr is None else heads - tails_arr
    mag = np.abs(heads) + (0.0 if tails_arr is None else np.abs(tails_arr))
    n = z.shape[1]

    def exact_points(rows: NDArray[np.intp]) -> list[list[Fraction]]:
        if tails_arr is None:
            return [_fr(heads[k]) for k in rows]
        return [[h - t for h, t in zip(_fr(heads[k]), _fr(tails_arr[k]), strict=True)] for k in rows]

    if isinstance(pred, Box):
        c, s = np.asarray(pred.center, dtype=float), np.asarray(pred.size, dtype=float)
        value = s / 2.0 - np.abs(z - c)
        bound = ERROR_FACTOR * 4 * _U * (mag + np.abs(c) + s)
        if np.any(value < -bound):
            return False
        unsure = np.flatnonzero(np.any(value <= bound, axis=1))
        ce, he = _fr(c), [v / 2 for v in _fr(s)]
        return all(abs(zz - cc) <= hh for point in exact_points(unsure)
                   for zz, cc, hh in zip(point, ce, he, strict=True))
    if isinstance(pred, Polytope):
        A, b = pred.halfspaces()
        value = b - z @ A.T
        bound = ERROR_FACTOR * (n + 3) * _U * (np.abs(b) + mag @ np.abs(A).T)
        if np.any(value < -bound):
            return False
        unsure = np.flatnonzero(np.any(value <= bound, axis=1))
        if len(unsure) == 0:
            return True
        rows = [_fr(a) for a in A]
        be = _fr(b)
        return all(sum((a * zz for a, zz in zip(row, point, strict=True)), Fraction(0)) <= bb
                   for point in exact_points(unsure) for row, bb in zip(rows, be, strict=True))
    if isinstance(pred, Ball):
        c, r = np.asarray(pred.center, dtype=float), float(pred.radius)
        value = r - np.linalg.norm(z - c, axis=1)
        bound = ERROR_FACTOR * (2 * n + 4) * _U * (r + np.linalg.norm(mag + np.abs(c), axis=1))
        if np.any(value < -bound):
            return False
        unsure = np.flatnonzero(value <= bound)
        ce, r2 = _fr(c), Fraction(r) ** 2
        return all(sum(((zz - cc) ** 2 for zz, cc in zip(point, ce, strict=True)), Fraction(0)) <= r2
                   for point in exact_points(unsure))
    return bool(np.all(pred.h(z) >= 0.0))


def _rows(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Points as a float array of shape (m, n) (``np.atleast_2d``, without its overhead for
    what is one already)."""
    if isinstance(points, np.ndarray) and points.ndim == 2 and points.dtype == np.float64:
        return points
    return np.atleast_2d(np.asarray(points, dtype=float))


def points_in_sets(items: Sequence[tuple[Predicate, NDArray[np.float64], NDArray[np.float64] | None]]) -> bool:
    """:func:`points_in_set` for many (set, heads, tails) at once: True iff all hold, exactly.

    Balls, boxes and polytopes with the same number of rows are stacked and checked with one
    vectorised float evaluation and its error bound; only the items that this leaves
    inconclusive (or other kinds) go through :func:`points_in_set` one by one.
    """
    groups: dict[tuple[str, int], list[int]] = {}
    for k, (pred, _, _) in enumerate(items):
        rows = pred.halfspaces()[0].shape[0] if isinstance(pred, Polytope) else 0
        kind = pred.kind if isinstance(pred, (Ball, Box, Polytope)) else "other"
        groups.setdefault((kind, rows), []).append(k)
    for (kind, _), members in groups.items():
        if kind == "other":
            if not all(points_in_set(*items[k]) for k in members):
                return False
            continue
        counts: list[int] = []
        z_parts, mags = [], []
        for k in members:
            _, heads, tails = items[k]
            h = _rows(heads)
            t = None if tails is None else _rows(tails)
            z_parts.append(h if t is None else h - t)
            mags.append(np.abs(h) if t is None else np.abs(h) + np.abs(t))
            counts.append(len(h))
        z, mag = np.concatenate(z_parts), np.concatenate(mags)
        who = np.repeat(np.asarray(members), counts)
        n = z.shape[1]

        def per_point(values: list[object], counts: list[int] = counts) -> NDArray[np.float64]:
            """One value per member (its set's centre, size, ...) repeated for its points."""
            return np.repeat(np.array(values, dtype=float), counts, axis=0)

        if kind == "box":
            c = per_point([items[k][0].center for k in members])  # type: ignore[attr-defined]
            s = per_point([items[k][0].size for k in members])  # type: ignore[attr-defined]
            value = np.min(s / 2.0 - np.abs(z - c) - ERROR_FACTOR * 4 * _U * (mag + np.abs(c) + s), axis=1)
        elif kind == "ball":
            c = per_point([items[k][0].center for k in members])  # type: ignore[attr-defined]
            r = per_point([items[k][0].radius for k in members])  # type: ignore[attr-defined]
            bound = ERROR_FACTOR * (2 * n + 4) * _U * (r + np.linalg.norm(mag + np.abs(c), axis=1))
            value = r - np.linalg.norm(z - c, axis=1) - bound
        else:
            A = per_point([items[k][0].halfspaces()[0] for k in members])  # type: ignore[attr-defined]
            b = per_point([items[k][0].halfspaces()[1] for k in members])  # type: ignore[attr-defined]
            bound = ERROR_FACTOR * (n + 3) * _U * (np.abs(b) + np.einsum("pn,pmn->pm", mag, np.abs(A)))
            value = np.min(b - np.einsum("pmn,pn->pm", A, z) - bound, axis=1)
        unsure = sorted({int(k) for k in who[value <= 0.0]})
        if not all(points_in_set(*items[k]) for k in unsure):
            return False
    return True
