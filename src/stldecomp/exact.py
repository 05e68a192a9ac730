"""Exact set membership for the verifier: no rounding can turn a miss into an accept.

The verifier's two geometric questions are decided on the float inputs *exactly*, as if in
real arithmetic:

* :func:`box_sum_in_set`: does the Minkowski sum of a chain's boxes H(p_k, ν_k) (Prop. 2:
  centre Σ p_k, size Σ ν_k) lie in the set B (Prop. 3)?
* :func:`points_in_set`: do the relative states z = w_j - w_i of a witness lie in B?

Both come batched for many sets at once (:func:`box_sums_in_sets`; :func:`unit_depths`, which
also gives the float depth ĥ of every point that the plan check reports, and decides
exactness from those same values with one threshold per set). A non-finite coordinate is in
no set.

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
from dataclasses import dataclass
from fractions import Fraction
from itertools import pairwise
from typing import cast

import numpy as np
from numpy.typing import NDArray

from .predicates import Ball, Box, Polytope, Predicate

__all__ = [
    "CHAIN_BELOW",
    "ERROR_FACTOR",
    "EXACT_KINDS",
    "SetDepths",
    "box_sum_in_set",
    "box_sums_in_sets",
    "group_key",
    "grouped",
    "points_in_set",
    "points_in_sets",
    "reduce_last",
    "unit_depths",
    "unit_h_each",
]

#: Safety factor on the rounding-error bound of the float evaluation (the analysis gives 1).
ERROR_FACTOR: float = 8.0
#: Predicate kinds decided exactly.
EXACT_KINDS: tuple[str, ...] = ("ball", "box", "halfspaces")

#: Below this many terms :func:`reduce_last` is a chain of elementwise calls (numpy adds fewer
#: than 8 terms of a row left to right; from 8 on it sums in blocks, in another order).
CHAIN_BELOW: int = 8

_U = float(np.finfo(float).eps)
_BOX: float = ERROR_FACTOR * 4 * _U  # the box's bound per unit of magnitude


def reduce_last(op: np.ufunc, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``op.reduce(x, axis=-1)`` for ``op`` np.minimum, np.maximum or np.add, with the same values.

    On a short last axis (the coordinates of points, the rows of a small polytope) it is a
    chain of elementwise calls from the left, a fraction of the cost of numpy's row-by-row
    reduction loop on small arrays (issue 15). Min and max are exact in any order; numpy
    adds fewer than :data:`CHAIN_BELOW` terms of a row left to right, as the chain does (a
    test compares the bits). With one term the result is a view of ``x``.
    """
    m = x.shape[-1]
    if m == 0 or m >= CHAIN_BELOW:
        return op.reduce(x, axis=-1)  # type: ignore[no-any-return]
    out = x[..., 0]
    for j in range(1, m):
        out = op(out, x[..., j])
    return out


def _fr(values: Sequence[float] | NDArray[np.float64]) -> list[Fraction]:
    return [Fraction(float(v)) for v in values]


def _exact_sum(rows: Sequence[Sequence[float]]) -> list[Fraction]:
    """Σ_k rows[k] per column, exactly."""
    return [sum((Fraction(float(v)) for v in col), Fraction(0)) for col in zip(*rows, strict=True)]


def _box_rows(values: NDArray[np.float64] | Sequence[Sequence[float]]) -> list[list[float]]:
    """Centres or sizes as rows of n numbers (a list of equally long rows is taken as it is)."""
    if isinstance(values, list) and values and all(len(row) == len(values[0]) for row in values):
        return values
    if isinstance(values, np.ndarray) and values.ndim == 2:
        return values.astype(float, copy=False).tolist()  # type: ignore[no-any-return]
    return np.atleast_2d(np.asarray(values, dtype=float)).tolist()  # type: ignore[no-any-return]


def _box_sum_margins(pred: Predicate, C: list[list[float]], Z: list[list[float]],
                     ) -> tuple[list[float], list[float]] | None:
    """The float evaluation of Prop. 3 for the chain with centre rows C and size rows Z:
    (value, bound) per condition of B (a coordinate of a box, a row of a polytope, the one
    condition of a ball), where the chain's sum lies in B iff every exact value is >= 0 and a
    float value is within its bound of the exact one; None for a kind without such a rule.

    In Python floats, with plain loops: a chain is a few boxes, and a few numbers are cheaper
    without numpy's call overhead (issue 15). The sums are taken in row order; the bound
    holds for any order.
    """
    m, n = len(C), len(C[0])
    if len(Z) != m or pred.dim != n:
        raise ValueError(f"a chain of {m} centres in R^{n} needs {m} sizes and a set in R^{n}, "
                         f"got {len(Z)} sizes and a set in R^{pred.dim}")
    # per coordinate: P = Σ p, S = Σ ν, mag = Σ |p| + S / 2 (the magnitude of the box's corners)
    P, S, mag = [], [], []
    for column, widths in zip(zip(*C), zip(*Z), strict=True):  # coordinate by coordinate
        p = a = s = 0.0
        for v in column:
            p += v
            a += abs(v)
        for v in widths:
            s += v
        P.append(p)
        S.append(s)
        mag.append(a + s / 2.0)
    ops = m + n + 4
    kind = _kind_of(pred)
    if kind == "box":
        box = cast(Box, pred)
        values, bounds = [], []
        for p, s, g, c, side in zip(P, S, mag, box.center, box.size):
            values.append(side / 2.0 - (abs(p - c) + s / 2.0))
            bounds.append(ERROR_FACTOR * ops * _U * (g + abs(c) + side))
        return values, bounds
    if kind == "halfspaces":
        poly = cast(Polytope, pred)
        values, bounds = [], []
        for normal, offset in zip(poly.A, poly.b):
            value, size = offset, abs(offset)
            for a, p, s, g in zip(normal, P, S, mag):
                value -= a * p + abs(a) * s / 2.0
                size += abs(a) * g
            values.append(value)
            bounds.append(ERROR_FACTOR * ops * _U * size)
        return values, bounds
    if kind == "ball":
        ball = cast(Ball, pred)
        r = float(ball.radius)
        far: list[float] = []
        extent: list[float] = []
        for p, s, g, c in zip(P, S, mag, ball.center):
            far.append(abs(p - c) + s / 2.0)
            extent.append(g + abs(c))
        # math.hypot: the 2-norm within an ulp and without overflow (the bound allows ops + n)
        value = r - math.hypot(*far)
        bound = ERROR_FACTOR * (ops + n) * _U * (r + math.hypot(*extent))
        return [value], [bound]
    return None


def box_sum_in_set(pred: Predicate, centers: NDArray[np.float64], sizes: NDArray[np.float64]) -> bool:
    """Whether H(Σ_k p_k, Σ_k ν_k) ⊆ B, decided exactly (``centers``, ``sizes``: (m, n)).

    Box B = H(c, s): |P - c| + S/2 <= s/2 componentwise; polytope {A z <= b}: a_i·P +
    |a_i|·S/2 <= b_i for every row (the largest value over the box's vertices); ball:
    ‖|P - c| + S/2‖² <= r² (the farthest vertex).
    """
    return _box_sum_in_set(pred, _box_rows(centers), _box_rows(sizes))


def _box_sum_in_set(pred: Predicate, C: list[list[float]], Z: list[list[float]]) -> bool:
    """:func:`box_sum_in_set` on rows of Python floats."""
    if not C:
        raise ValueError("a chain has at least one box")
    margins = _box_sum_margins(pred, C, Z)
    if margins is None:
        # Another kind: its own vertex test on exactly rounded sums.
        P = np.array([math.fsum(col) for col in zip(*C, strict=True)])
        S = np.array([math.fsum(col) for col in zip(*Z, strict=True)])
        return bool(pred.contains_box(Box(P, np.maximum(S, np.finfo(float).tiny)), tol=0.0))
    values, bounds = margins
    clear = True  # every value beyond its bound (bounds are >= 0: a value is not both)
    for v, b in zip(values, bounds, strict=True):
        if v < -b:
            return False
        clear = clear and v > b
    if clear:
        return True
    # Not conclusive in floating point: decided in rational arithmetic.
    Pe, Se = _exact_sum(C), _exact_sum(Z)
    kind = _kind_of(pred)
    if kind == "box":
        box = cast(Box, pred)
        return all(abs(p - cc) + ss / 2 <= half / 2
                   for p, ss, cc, half in zip(Pe, Se, _fr(box.center), _fr(box.size), strict=True))
    if kind == "halfspaces":
        poly = cast(Polytope, pred)
        for row, b, v, bound in zip(poly.A, poly.b, values, bounds, strict=True):
            if v > bound:  # this row holds already
                continue
            total = sum((a * p + abs(a) * ss / 2 for a, p, ss in zip(_fr(row), Pe, Se, strict=True)),
                        Fraction(0))
            if total > Fraction(float(b)):
                return False
        return True
    ball = cast(Ball, pred)
    squared = sum(((abs(p - cc) + ss / 2) ** 2 for p, ss, cc in zip(Pe, Se, _fr(ball.center), strict=True)),
                  Fraction(0))
    return squared <= Fraction(float(ball.radius)) ** 2


def box_sums_in_sets(preds: Sequence[Predicate], owner: NDArray[np.intp] | Sequence[int],
                     centers: NDArray[np.float64] | Sequence[Sequence[float]],
                     sizes: NDArray[np.float64] | Sequence[Sequence[float]]) -> list[bool]:
    """Per set k: whether H(Σ p_r, Σ ν_r) ⊆ ``preds[k]`` over the boxes r with ``owner[r] ==
    k``, in their order (:func:`box_sum_in_set` for many chains, with one conversion of the
    (R, n) arrays, or rows of floats, for all of them); every set owns at least one box."""
    C, Z = _box_rows(centers), _box_rows(sizes)
    owners = owner.tolist() if isinstance(owner, np.ndarray) else list(owner)
    if len(owners) != len(C) or len(Z) != len(C):
        raise ValueError(f"{len(owners)} owners for {len(C)} centres and {len(Z)} sizes")
    rows: list[list[int]] = [[] for _ in preds]
    for r, k in enumerate(owners):
        rows[k].append(r)
    if not all(rows):
        raise ValueError("every set needs at least one box")
    return [_box_sum_in_set(pred, [C[r] for r in mine], [Z[r] for r in mine])
            for pred, mine in zip(preds, rows, strict=True)]


def points_in_set(pred: Predicate, heads: NDArray[np.float64], tails: NDArray[np.float64] | None) -> bool:
    """Whether every z_k = heads[k] - tails[k] (or heads[k] without tails) lies in B, exactly.

    A non-finite coordinate is in no set (a NaN compares false with every bound, and the
    float test alone would pass it); a value whose float test is not conclusive (within its
    error bound, or NaN from an overflow) is decided in rational arithmetic.
    """
    heads = np.atleast_2d(np.asarray(heads, dtype=float))
    tails_arr = None if tails is None else np.atleast_2d(np.asarray(tails, dtype=float))
    z = heads if tails_arr is None else heads - tails_arr
    mag = np.abs(heads) + (0.0 if tails_arr is None else np.abs(tails_arr))
    if not np.all(np.isfinite(mag)):
        return False
    n = z.shape[1]

    def exact_points(rows: NDArray[np.intp]) -> list[list[Fraction]]:
        if tails_arr is None:
            return [_fr(heads[k]) for k in rows]
        return [[h - t for h, t in zip(_fr(heads[k]), _fr(tails_arr[k]), strict=True)] for k in rows]

    kind = _kind_of(pred)
    if kind == "box":
        box = cast(Box, pred)
        c, s = np.asarray(box.center, dtype=float), np.asarray(box.size, dtype=float)
        value = s / 2.0 - np.abs(z - c)
        bound = ERROR_FACTOR * 4 * _U * (mag + np.abs(c) + s)
        if np.any(value < -bound):
            return False
        unsure = np.flatnonzero(np.any(~(value > bound), axis=1))
        ce, he = _fr(c), [v / 2 for v in _fr(s)]
        return all(abs(zz - cc) <= hh for point in exact_points(unsure)
                   for zz, cc, hh in zip(point, ce, he, strict=True))
    if kind == "halfspaces":
        A, b = cast(Polytope, pred).halfspaces()
        value = b - z @ A.T
        bound = ERROR_FACTOR * (n + 3) * _U * (np.abs(b) + mag @ np.abs(A).T)
        if np.any(value < -bound):
            return False
        unsure = np.flatnonzero(np.any(~(value > bound), axis=1))
        if len(unsure) == 0:
            return True
        rows = [_fr(a) for a in A]
        be = _fr(b)
        return all(sum((a * zz for a, zz in zip(row, point, strict=True)), Fraction(0)) <= bb
                   for point in exact_points(unsure) for row, bb in zip(rows, be, strict=True))
    if kind == "ball":
        ball = cast(Ball, pred)
        c, r = np.asarray(ball.center, dtype=float), float(ball.radius)
        value = r - np.linalg.norm(z - c, axis=1)
        bound = ERROR_FACTOR * (2 * n + 4) * _U * (r + np.linalg.norm(mag + np.abs(c), axis=1))
        if np.any(value < -bound):
            return False
        unsure = np.flatnonzero(~(value > bound))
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
    """:func:`points_in_set` for many (set, heads, tails) at once: True iff all hold, exactly
    (:func:`unit_depths` on the items' points stacked)."""
    if not items:
        return True
    heads = [_rows(h) for _, h, _ in items]
    if len({h.shape[1] for h in heads}) > 1:
        return all(points_in_set(*item) for item in items)
    tails = [np.zeros_like(h) if t is None else _rows(t) for h, (_, _, t) in zip(heads, items, strict=True)]
    owner = np.repeat(np.arange(len(items)), [len(h) for h in heads])
    found = unit_depths([p for p, _, _ in items], owner, np.concatenate(heads), np.concatenate(tails))
    return bool(np.all(found.exact))


@dataclass(frozen=True)
class SetDepths:
    """What :func:`unit_depths` finds: ĥ at every point, its least per set, and per set
    whether all of its points lie in it exactly."""

    values: NDArray[np.float64]
    least: NDArray[np.float64]
    exact: NDArray[np.bool_]


def group_key(pred: Predicate) -> tuple[str, int]:
    """The group of a set in the batched evaluation: its kind (:func:`_kind_of`) and, for a
    polytope, its number of rows; one vectorised evaluation per group."""
    key = _FIXED_KEYS.get(type(pred))  # a box or a ball, by its exact class
    if key is not None:
        return key
    kind = _kind_of(pred)
    return kind, (pred.halfspaces()[0].shape[0] if kind == "halfspaces" else 0)  # type: ignore[attr-defined]


_FIXED_KEYS: dict[type, tuple[str, int]] = {Box: ("box", 0), Ball: ("ball", 0)}


def _groups(preds: Sequence[Predicate], keys: Sequence[tuple[str, int]] | None = None,
            ) -> dict[tuple[str, int], list[int]]:
    """The sets by :func:`group_key` (``keys``, when the caller has them), in order of first
    appearance."""
    groups: dict[tuple[str, int], list[int]] = {}
    for k, key in enumerate(map(group_key, preds) if keys is None else keys):
        groups.setdefault(key, []).append(k)
    return groups


_KINDS: dict[type, str] = {Box: "box", Polytope: "halfspaces", Ball: "ball"}


def _kind_of(pred: Predicate) -> str:
    """"box", "halfspaces", "ball" (the kinds decided exactly here) or "other"."""
    kind = _KINDS.get(type(pred))  # the exact class (isinstance on the ABC is slow)
    if kind is None:
        kind = "box" if isinstance(pred, Box) else "halfspaces" if isinstance(pred, Polytope) \
            else "ball" if isinstance(pred, Ball) else "other"
    return kind


def grouped(preds: Sequence[Predicate]) -> list[int]:
    """An order of the sets in which each kind's sets are consecutive: given to
    :func:`unit_depths` in that order, each kind's points are one slice."""
    return [k for members in _groups(preds).values() for k in members]


def _evaluate(preds: Sequence[Predicate], owner: NDArray[np.intp], z: NDArray[np.float64],
              scale: NDArray[np.float64] | None, starts: NDArray[np.intp] | None = None,
              keys: Sequence[tuple[str, int]] | None = None,
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """ĥ at every point and, with ``scale`` (per set, the largest |heads| + |tails| of its
    points), the threshold τ per set above which ĥ decides membership exactly (inf: never).
    ``starts`` (T + 1,): where each set's points begin when ``owner`` is non-decreasing; a
    group of consecutive sets is then one slice of the points (:func:`grouped`); ``keys``: the
    sets' :func:`group_key`, when the caller has them."""
    T = len(preds)
    values = np.empty(len(z))
    tau = np.full(T, np.inf)
    if len(z) == 0:
        return values, tau
    n = z.shape[1]
    groups = _groups(preds, keys)
    point_group: NDArray[np.intp] | None = None
    for g, ((kind, _), members) in enumerate(groups.items()):
        if kind == "other":
            for k in members:
                own = owner == k
                values[own] = preds[k].h(z[own])
            continue
        mine: slice | NDArray[np.bool_]
        sets: slice | list[int]
        first, last = members[0], members[-1]
        if starts is not None and last - first == len(members) - 1:
            # consecutive sets, so their points are consecutive too (owner non-decreasing)
            mine = slice(int(starts[first]), int(starts[last + 1]))
            sets = slice(first, last + 1)
            at = owner[mine] - first
        else:
            if point_group is None:
                group_of = np.empty(T, dtype=np.intp)
                for h, grouped_sets in enumerate(groups.values()):
                    group_of[grouped_sets] = h
                point_group = group_of[owner]
            mine, sets = point_group == g, members
            slot = np.zeros(T, dtype=np.intp)
            slot[members] = np.arange(len(members))
            at = slot[owner[mine]]
        zg = z[mine]
        if kind == "box":
            c = np.array([preds[k].center for k in members], dtype=np.float64)  # type: ignore[attr-defined]
            s = np.array([preds[k].size for k in members], dtype=np.float64)  # type: ignore[attr-defined]
            # Box.h's operations: min over the coordinates of ν/2 - |z - p|
            d = zg - c[at]
            values[mine] = reduce_last(np.minimum, (s / 2.0)[at] - np.abs(d, out=d))
            if scale is not None:
                tau[sets] = _BOX * (scale[sets] + reduce_last(np.maximum, np.abs(c) + s))
        elif kind == "ball":
            c = np.array([preds[k].center for k in members], dtype=np.float64)  # type: ignore[attr-defined]
            r = np.array([preds[k].radius for k in members], dtype=np.float64)  # type: ignore[attr-defined]
            # Ball.h's operations: r - ||z - c|| (np.linalg.norm's: the root of Σ d_i d_i)
            d = zg - c[at]
            values[mine] = r[at] - np.sqrt(reduce_last(np.add, d * d))
            if scale is not None:
                tau[sets] = ERROR_FACTOR * (2 * n + 4) * _U * (
                    r + math.sqrt(n) * (scale[sets] + reduce_last(np.maximum, np.abs(c))))
        else:
            A = np.array([preds[k].halfspaces()[0] for k in members], dtype=np.float64)  # type: ignore[attr-defined]
            b = np.array([preds[k].halfspaces()[1] for k in members], dtype=np.float64)  # type: ignore[attr-defined]
            norms = np.sqrt(reduce_last(np.add, A * A))
            values[mine] = reduce_last(np.minimum, (b[at] - np.einsum("pmn,pn->pm", A[at], zg)) / norms[at])
            if scale is not None:
                rows = ERROR_FACTOR * (n + 3) * _U * (np.abs(b) + reduce_last(np.add, np.abs(A)) * scale[sets, None])
                tau[sets] = (1.0 + _U) * reduce_last(np.maximum, rows / norms)
    return values, tau


def unit_h_each(preds: Sequence[Predicate], owner: NDArray[np.intp], z: NDArray[np.float64]) -> NDArray[np.float64]:
    """ĥ of every point z_p (rows of ``z``, (P, n)) against its own set ``preds[owner[p]]``: h
    scaled to be 1-Lipschitz (:func:`stldecomp.plan.unit_h`), in floating point.

    One vectorised evaluation per kind (and number of rows, for polytopes) over all the points
    of the sets of that kind: for balls and boxes the operations of their own ``h``
    (:mod:`stldecomp.predicates`) on stacked centres, radii and sizes, so the values are
    those of ``h`` bit for bit; polytopes divide b - A z by the row norms ||a_k||; another kind
    is evaluated by its own ``h``, set by set.
    """
    return _evaluate(preds, np.asarray(owner, dtype=np.intp), _rows(z), None)[0]


def unit_depths(preds: Sequence[Predicate], owner: NDArray[np.intp], heads: NDArray[np.float64],
                tails: NDArray[np.float64] | None, *, starts: Sequence[int] | None = None,
                keys: Sequence[tuple[str, int]] | None = None) -> SetDepths:
    """ĥ at every z_p = heads[p] - tails[p] against its set ``preds[owner[p]]`` (:func:`unit_h_each`),
    its least per set, and per set whether all of its points lie in it, exactly.

    ``owner`` is non-decreasing (each set's points are one run; a set without points holds,
    with least ĥ = inf); ``tails`` None means z_p = heads[p], and a row of zeros in ``tails``
    is the same (z = heads - 0 and its magnitude are exact).

    Exactness from the float values, per set k with M_k = the largest |heads| + |tails| over
    the coordinates of its points: ĥ > τ_k at all of its points decides, where τ_k is at
    least every error bound of :func:`points_in_set` for those points --
    box: ĥ is the least of the per-coordinate values ν/2 - |z - p| that :func:`points_in_set`
    evaluates (the same operations), each within 8·4u (mag + |p| + ν) <= 8·4u (M_k +
    max(|p| + ν)) = τ_k of its exact value; ball: r - ||z - c|| within 8(2n + 4)u (r + ||mag +
    |c|||) <= 8(2n + 4)u (r + √n (M_k + max |c|)) = τ_k; polytope: ĥ = min_i fl(N_i / ν_i) with
    N_i = b_i - a_i z within β_i = 8(n + 3)u (|b_i| + |a_i|·mag) <= 8(n + 3)u (|b_i| +
    ||a_i||_1 M_k) of its exact value, and fl(N_i/ν_i) > τ_k gives N_i > τ_k ν_i / (1 + u) >= β_i
    for τ_k = (1 + u) max_i β_i / ν_i. The sets left inconclusive (a point at or below τ_k, a
    NaN, another kind) go through :func:`points_in_set` on their own points (its bound per
    point, then rational arithmetic); a non-finite coordinate is in no set.

    A caller that has them may give ``starts`` (T + 1 numbers: where each set's points begin,
    and the end) and ``keys`` (the sets' :func:`group_key`).
    """
    owner = np.asarray(owner, dtype=np.intp)
    T = len(preds)
    h = _rows(heads)
    t = None if tails is None else _rows(tails)
    z = h if t is None else h - t
    if starts is None:
        counts = np.bincount(owner, minlength=T) if len(owner) else np.zeros(T, dtype=np.intp)
        begin = np.zeros(T + 1, dtype=np.intp)
        np.cumsum(counts, out=begin[1:])
        full = bool(counts.all())  # every set has points
    else:
        full = all(a < b for a, b in pairwise(starts))  # (plain Python: a few numbers)
        begin = np.asarray(starts, dtype=np.intp)
        counts = begin[1:] - begin[:-1]
    if full and len(h):
        mag = reduce_last(np.maximum, np.abs(h) if t is None else np.abs(h) + np.abs(t))
        scale = np.maximum.reduceat(mag, begin[:-1])
        values, tau = _evaluate(preds, owner, z, scale, begin, keys)
        least = np.minimum.reduceat(values, begin[:-1])
    else:
        present = np.flatnonzero(counts)
        scale = np.zeros(T)
        least = np.full(T, np.inf)
        if len(h):
            mag = reduce_last(np.maximum, np.abs(h) if t is None else np.abs(h) + np.abs(t))
            scale[present] = np.maximum.reduceat(mag, begin[present])
        values, tau = _evaluate(preds, owner, z, scale, begin, keys)
        if len(h):
            least[present] = np.minimum.reduceat(values, begin[present])
    exact = least > tau
    if exact.all():
        return SetDepths(values, least, exact)
    for k in np.flatnonzero(~exact).tolist():
        if counts[k] == 0:
            exact[k] = True
            continue
        mine = slice(int(begin[k]), int(begin[k + 1]))
        # a NaN scale (a non-finite coordinate) also lands here: points_in_set refuses it
        exact[k] = points_in_set(preds[k], h[mine], None if t is None else t[mine])
    return SetDepths(values, least, exact)

