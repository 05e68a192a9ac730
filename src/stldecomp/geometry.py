"""Convex geometry of predicate sets as conic constraints: containment, intersection, inner boxes.

The decomposition program (eq. 12), the conflict constraints of Lemmas 2-5 and the exact
conflict checks all reduce to a few set relations between boxes and predicate sets B:

* a point in B with margin δ:             h(z) >= δ                     (:func:`add_points_in`)
* a box H(P, S) in B with margin δ:       h(v) >= δ at the 2^n vertices v (Prop. 3; :func:`add_boxes_in`)
* a point in a box H(P, S) with room:     |z - P| <= (1 - f) S / 2        (:func:`add_points_in_boxes`)

Each is written once, batched over many relations, from the predicate's conic form, exactly
and compactly:

* polyhedral B = {A z <= b} (Box, Polytope): the box lies in B iff for every row a_i,
  a_i P + |a_i| S / 2 <= b_i, the largest value of a_i v over the vertices (one row per facet
  instead of 2^n vertex rows; equivalent to Prop. 3 for linear h);
* a norm ball ||M (z - c)|| <= s with diagonal M (a Ball, an axis-aligned Ellipsoid): the box
  lies in it iff its farthest vertex does, i.e. || M (|P - c| + S/2) || <= s, written with
  w >= |P - c| as one second-order cone and 2n rows (again equivalent to Prop. 3);
* any other norm ball: one cone per vertex (Prop. 3 as it stands).

Affine vectors z = M x + c over program variables are :class:`Aff` values.

>>> from stldecomp.predicates import Ball, Box
>>> intersects(Ball((0.0, 0.0), 1.0), Ball((1.5, 0.0), 1.0))
True
>>> intersects(Ball((0.0, 0.0), 1.0), Box((3.0, 0.0), (1.0, 1.0)))
False
>>> box = inner_box(Ball((0.0, 0.0), 1.0))
>>> [round(s, 6) for s in box.size]
[1.414214, 1.414214]
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .conic import ConicProgram
from .errors import ComputationError
from .predicates import Box, NormForm, PolyhedralForm, Predicate

__all__ = [
    "GEOMETRY_TOL",
    "Aff",
    "AffBatch",
    "add_box_in",
    "add_boxes_in",
    "add_point_in",
    "add_points_in",
    "add_points_in_boxes",
    "distance_from",
    "inner_box",
    "intersection_depth",
    "intersects",
    "set_depth",
]

#: Two sets whose deepest common point has depth below -GEOMETRY_TOL are disjoint.
GEOMETRY_TOL: float = 1e-7


@dataclass(frozen=True)
class Aff:
    """An affine vector z = M x + c in R^n with K terms per component.

    ``cols`` and ``vals`` have shape (n, K) (padding terms have value 0), ``const`` shape (n,).
    """

    cols: NDArray[np.int64]
    vals: NDArray[np.float64]
    const: NDArray[np.float64]

    @staticmethod
    def var(idx: ArrayLike) -> Aff:
        """The vector of variables ``idx`` (shape (n,))."""
        i = np.asarray(idx, dtype=np.int64).reshape(-1, 1)
        return Aff(i, np.ones(i.shape), np.zeros(i.shape[0]))

    @staticmethod
    def sum_of(idx: ArrayLike, scale: float = 1.0) -> Aff:
        """``scale`` times the sum of variable vectors; ``idx`` has shape (K, n)."""
        i = np.asarray(idx, dtype=np.int64)
        i = i.reshape(-1, i.shape[-1]).T  # (n, K)
        return Aff(i, np.full(i.shape, float(scale)), np.zeros(i.shape[0]))

    @staticmethod
    def constant(c: ArrayLike) -> Aff:
        c = np.asarray(c, dtype=float).reshape(-1)
        return Aff(np.zeros((c.size, 0), np.int64), np.zeros((c.size, 0)), c)

    @property
    def dim(self) -> int:
        return self.const.size

    def __add__(self, other: Aff) -> Aff:
        return Aff(
            np.hstack([self.cols, other.cols]),
            np.hstack([self.vals, other.vals]),
            self.const + other.const,
        )

    def __neg__(self) -> Aff:
        return Aff(self.cols, -self.vals, -self.const)

    def scaled(self, s: ArrayLike) -> Aff:
        """Component-wise scaling by ``s`` (scalar or shape (n,))."""
        s = np.broadcast_to(np.asarray(s, dtype=float), (self.dim,))
        return Aff(self.cols, self.vals * s[:, None], self.const * s)

    def value(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Evaluate at a solution x."""
        if self.cols.shape[1] == 0:
            return self.const.copy()
        return np.sum(self.vals * x[self.cols], axis=1) + self.const

    def dot_rows(self, A: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """COO triplets and constants of the rows A z (A of shape (m, n))."""
        m, n = A.shape
        K = self.cols.shape[1]
        rows = np.repeat(np.arange(m), n * K)
        cols = np.tile(self.cols.reshape(-1), m)
        vals = (A[:, :, None] * self.vals[None, :, :]).reshape(-1)
        return rows, cols, vals, A @ self.const




# ------------------------------------------------------------------------ row writers
# One writer per relation, batched: every program of the package (eq. 12 on the default
# backend, the diagnosis with its slacks, the witness, the satisfiability test, the conflict
# checks) writes its "point in set", "box in set" and "point in box" rows here, through the
# predicate's conic form (:class:`~stldecomp.predicates.PolyhedralForm` or
# :class:`~stldecomp.predicates.NormForm`). A single relation is a batch of one.


@dataclass(frozen=True)
class AffBatch:
    """R affine vectors of one dimension n as padded arrays: cols, vals (R, n, K), const (R, n)."""

    cols: NDArray[np.int64]
    vals: NDArray[np.float64]
    const: NDArray[np.float64]

    @staticmethod
    def of(affs: Sequence[Aff]) -> AffBatch:
        slot: dict[int, int] = {}
        inverse = [slot.setdefault(id(a), len(slot)) for a in affs]
        if len(slot) < len(affs):
            # one object given many times (witness relations share each sub-task's box): the
            # distinct ones batched once, then repeated
            distinct = AffBatch.of(list({id(a): a for a in affs}.values()))
            at = np.asarray(inverse)
            return AffBatch(distinct.cols[at], distinct.vals[at], distinct.const[at])
        n = affs[0].dim
        widths = [a.cols.shape[1] for a in affs]
        width = max(widths)
        if width and min(widths) == width:
            # one width (the common case: every witness relation has the same terms per
            # component): the stacked arrays are the batch, without padding
            return AffBatch(np.array([a.cols for a in affs], dtype=np.int64),
                            np.array([a.vals for a in affs], dtype=float),
                            np.array([a.const for a in affs], dtype=float))
        cols = np.zeros((len(affs), n, width), np.int64)
        vals = np.zeros((len(affs), n, width))
        by_width: dict[int, list[int]] = {}
        for r, a in enumerate(affs):
            by_width.setdefault(a.cols.shape[1], []).append(r)
        for k, members in by_width.items():
            if k:
                idx = np.asarray(members)
                # np.array of equal-shape arrays is np.stack, about three times faster here
                cols[idx, :, :k] = np.array([affs[r].cols for r in members])
                vals[idx, :, :k] = _same_or_stacked([affs[r].vals for r in members])
        const = np.empty((len(affs), n))
        const[:] = _same_or_stacked([a.const for a in affs])
        return AffBatch(cols, vals, const)

    @staticmethod
    def concat(parts: Sequence[AffBatch]) -> AffBatch:
        """The batches one after the other, padded to the widest (padding terms have value 0,
        at the end of each row's terms, as :meth:`of` pads)."""
        if len(parts) == 1:
            return parts[0]
        widths = [p.cols.shape[2] for p in parts]
        width = max(widths)
        const = np.concatenate([p.const for p in parts])
        if min(widths) == width:
            return AffBatch(np.concatenate([p.cols for p in parts]), np.concatenate([p.vals for p in parts]), const)

        def padded(a: NDArray[Any], k: int) -> NDArray[Any]:
            if k == width:
                return a
            out = np.zeros((*a.shape[:2], width), a.dtype)
            if k:
                out[:, :, :k] = a
            return out

        return AffBatch(np.concatenate([padded(p.cols, k) for p, k in zip(parts, widths)]).astype(np.int64, copy=False),
                        np.concatenate([padded(p.vals, k) for p, k in zip(parts, widths)]).astype(float, copy=False),
                        const)

    def row(self, r: int) -> Aff:
        """The r-th affine vector, without padding terms."""
        terms = np.any(self.vals[r] != 0.0, axis=0)
        return Aff(np.array(self.cols[r][:, terms]), np.array(self.vals[r][:, terms]), np.array(self.const[r]))

    @staticmethod
    def var(idx: NDArray[np.int64]) -> AffBatch:
        """The vectors of variables ``idx`` (shape (R, n))."""
        return AffBatch(idx[:, :, None], np.ones(idx.shape + (1,)), np.zeros(idx.shape))

    @property
    def size(self) -> int:
        return int(self.const.shape[0])

    @property
    def dim(self) -> int:
        return int(self.const.shape[1])

    def __add__(self, other: AffBatch) -> AffBatch:
        return AffBatch(np.concatenate([self.cols, other.cols], axis=2),
                        np.concatenate([self.vals, other.vals], axis=2), self.const + other.const)

    def scaled(self, s: ArrayLike) -> AffBatch:
        """Scaled by ``s``: a scalar or an array that broadcasts to (R, n)."""
        f = np.broadcast_to(np.asarray(s, dtype=float), self.const.shape)
        return AffBatch(self.cols, self.vals * f[..., None], self.const * f)

    def times(self, A: NDArray[np.float64], owner: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """Terms and constants of the rows A_m · z_owner(m): cols, vals (M, n K) and const (M,)."""
        M = A.shape[0]
        return (self.cols[owner].reshape(M, -1), (A[:, :, None] * self.vals[owner]).reshape(M, -1),
                np.einsum("mi,mi->m", A, self.const[owner]))


def _same_or_stacked(arrays: list[NDArray[Any]]) -> NDArray[Any]:
    """The arrays stacked, or the one array when all are the same object (broadcast later).

    Witness relations share their coefficient and constant arrays; not copying them one by
    one saves most of the stacking time on large programs."""
    first = arrays[0]
    if all(a is first for a in arrays):
        return first
    return np.array(arrays)


def _batch(z: Aff | Sequence[Aff] | AffBatch) -> AffBatch:
    if isinstance(z, AffBatch):
        return z
    return AffBatch.of([z] if isinstance(z, Aff) else list(z))


def _add_rows_le(prog: ConicProgram, cols: NDArray[np.int64], vals: NDArray[np.float64],
                 rhs: NDArray[np.float64], tag: str) -> None:
    """Rows sum_t vals[m, t] x[cols[m, t]] <= rhs[m] (cols, vals of shape (M, T)), zeros dropped."""
    M = rhs.size
    cols = cols.reshape(M, -1)
    vals = vals.reshape(M, -1)
    keep = vals != 0.0
    prog.add_block(keep.nonzero()[0], cols[keep].astype(np.int64, copy=False), vals[keep].astype(float, copy=False),
                   np.asarray(rhs, dtype=float).reshape(-1), "nonneg", tag=tag)


def _with_vars(cols: NDArray[np.int64], vals: NDArray[np.float64], var: NDArray[np.int64] | None,
               coef: float) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Append the term coef · x[var[m]] to every row m (nothing when var is None)."""
    if var is None:
        return cols, vals
    return (np.hstack([cols, var.reshape(-1, 1)]),
            np.hstack([vals, np.full((var.size, 1), coef)]))


def _forms(preds: Sequence[Predicate]) -> tuple[list[Any], list[int], list[int]]:
    """The predicates' conic forms, with the indices of the polyhedral and of the norm-form ones."""
    forms = [pred.conic_form() for pred in preds]
    poly = [r for r, form in enumerate(forms) if isinstance(form, PolyhedralForm)]
    if len(poly) == len(forms):
        return forms, poly, []
    return forms, poly, [r for r, form in enumerate(forms) if not isinstance(form, PolyhedralForm)]


def _pick(batch: AffBatch, idx: list[int]) -> AffBatch:
    if len(idx) == batch.size:
        return batch
    i = np.asarray(idx)
    return AffBatch(batch.cols[i], batch.vals[i], batch.const[i])


def _stacked_halfspaces(forms: Sequence[PolyhedralForm]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """All rows (A, b) of polyhedral forms stacked, with the index of the form of each row."""
    counts = [len(form.b) for form in forms]
    return (np.concatenate([form.A for form in forms]), np.concatenate([form.b for form in forms]),
            np.arange(len(forms)).repeat(counts))


def _numbers(value: ArrayLike, count: int) -> NDArray[np.float64]:
    """A number per relation: ``value`` (a scalar, or one per relation) as ``count`` floats."""
    a = np.asarray(value, dtype=float)
    if a.shape == (count,):
        return a
    return np.full(count, a) if a.ndim == 0 else np.broadcast_to(a, (count,))


def _vars(margin_var: ArrayLike | None, count: int) -> NDArray[np.int64] | None:
    if margin_var is None:
        return None
    return np.broadcast_to(np.asarray(margin_var, dtype=np.int64), (count,))


def add_points_in(
    prog: ConicProgram,
    preds: Sequence[Predicate],
    z: Aff | Sequence[Aff] | AffBatch,
    margin: ArrayLike = 0.0,
    margin_var: ArrayLike | None = None,
    tag: str = "point in set",
) -> None:
    """Require h_r(z_r) >= δ_r for every r: δ_r = ``margin[r]`` + the variable ``margin_var[r]``.

    Polyhedral sets: A z + t <= b - δ; norm balls: (s - δ - t, M (z - c)) in a second-order cone.
    """
    zs = _batch(z)
    R = zs.size
    margins = _numbers(margin, R)
    tvars = _vars(margin_var, R)
    forms, poly, norm = _forms(preds)
    if poly:
        A, b, owner = _stacked_halfspaces([forms[r] for r in poly])
        pi = owner if len(poly) == R else np.asarray(poly)[owner]  # the relation of each row
        cols, vals, const = zs.times(A, pi)
        cols, vals = _with_vars(cols, vals, None if tvars is None else tvars[pi], 1.0)
        _add_rows_le(prog, cols, vals, b - const - margins[pi], tag)
    if norm:
        idx = np.asarray(norm)
        _norm_socs(prog, [forms[r] for r in norm], _pick(zs, norm), margins[idx],
                   None if tvars is None else tvars[idx], tag)


def _norm_socs(prog: ConicProgram, forms: Sequence[NormForm], z: AffBatch, margins: NDArray[np.float64],
               tvars: NDArray[np.int64] | None, tag: str, centred: bool = False) -> None:
    """(s - δ - t, M (z - c)) in SOC for every r (``centred``: c = 0)."""
    R, n, K = z.cols.shape
    s = np.array([f.s for f in forms], dtype=float)
    if all(f.identity for f in forms):  # a ball: M = I, the rows of z themselves
        cols, vals = z.cols, z.vals
        mz_const = z.const if centred else z.const - np.array([f.c for f in forms], dtype=float)
    else:
        M = np.array([f.M for f in forms], dtype=float)  # (R, n, n)
        cols = np.broadcast_to(z.cols[:, None, :, :], (R, n, n, K)).reshape(R, n, n * K)
        vals = (M[:, :, :, None] * z.vals[:, None, :, :]).reshape(R, n, n * K)
        mz_const = np.einsum("rij,rj->ri", M, z.const if centred else z.const - np.array([f.c for f in forms], dtype=float))
    const = np.concatenate([(s - margins)[:, None], mz_const], axis=1)
    keep = vals != 0.0
    r_at, i_at, _ = keep.nonzero()
    r_all, c_all, v_all = r_at * (n + 1) + (i_at + 1), cols[keep], vals[keep]  # row 1 + i of cone r
    if tvars is not None:
        r_all = np.concatenate([r_all, np.arange(R) * (n + 1)])
        c_all = np.concatenate([c_all, tvars])
        v_all = np.concatenate([v_all, -np.ones(R)])
    prog.add_block(r_all, c_all.astype(np.int64, copy=False), -v_all, const.reshape(-1), "soc", (n + 1,) * R,
                   tag=tag)


def add_boxes_in(
    prog: ConicProgram,
    preds: Sequence[Predicate],
    center: Aff | Sequence[Aff] | AffBatch,
    size: Aff | Sequence[Aff] | AffBatch,
    margin: ArrayLike = 0.0,
    margin_var: ArrayLike | None = None,
    tag: str = "box in set",
) -> None:
    """Require H(P_r, S_r) ⊆ {h_r >= δ_r} exactly (Prop. 3: h >= δ at every vertex).

    * polyhedral: a_i P + |a_i| S / 2 <= b_i - δ, the largest value of a_i v over the vertices
      (one row per facet instead of 2^n vertex rows);
    * a norm ball with diagonal M (a ball): the farthest vertex, w >= |P - c| and
      (s - δ, M (w + S/2)) in SOC (2n rows and one cone instead of 2^n cones);
    * any other norm ball (an ellipsoid with tilted axes): one cone per vertex P + σ ⊙ S/2.
    """
    P, S = _batch(center), _batch(size)
    R = P.size
    margins = _numbers(margin, R)
    tvars = _vars(margin_var, R)
    forms, poly, norm = _forms(preds)
    if poly:
        A, b, owner = _stacked_halfspaces([forms[r] for r in poly])
        pi = owner if len(poly) == R else np.asarray(poly)[owner]  # the relation of each row
        c1, v1, k1 = P.times(A, pi)
        c2, v2, k2 = S.times(np.abs(A) / 2.0, pi)
        cols, vals = _with_vars(np.hstack([c1, c2]), np.hstack([v1, v2]),
                                None if tvars is None else tvars[pi], 1.0)
        _add_rows_le(prog, cols, vals, b - k1 - k2 - margins[pi], tag)
    diagonal = [r for r in norm if forms[r].diagonal]
    general = [r for r in norm if not forms[r].diagonal]
    if diagonal:
        di = np.asarray(diagonal)
        diag_forms: list[NormForm] = [forms[r] for r in diagonal]
        Pd, Sd = _pick(P, diagonal), _pick(S, diagonal)
        D, n = len(diagonal), P.dim
        w = prog.variables(D, n)
        centres = np.array([f.c for f in diag_forms], dtype=float)
        # sign (P - c) - w <= 0, the rows of sign +1 then those of sign -1 (one block)
        cols = np.concatenate([Pd.cols, w[:, :, None]], axis=2)
        minus_one = np.full((D, n, 1), -1.0)
        vals = np.concatenate([np.concatenate([Pd.vals, minus_one], axis=2),
                               np.concatenate([-Pd.vals, minus_one], axis=2)])
        offset = centres - Pd.const
        _add_rows_le(prog, np.concatenate([cols, cols]), vals, np.concatenate([offset, -offset]).reshape(-1), tag)
        # the tips w + S/2 (AffBatch.var(w) + Sd.scaled(0.5): the constant 0 + S/2, never -0.0)
        tips = AffBatch(np.concatenate([w[:, :, None], Sd.cols], axis=2),
                        np.concatenate([np.ones((D, n, 1)), Sd.vals * 0.5], axis=2), Sd.const * 0.5 + 0.0)
        _norm_socs(prog, diag_forms, tips, margins[di], None if tvars is None else tvars[di], tag, centred=True)
    if general:
        gi = np.asarray(general)
        Pg, Sg = _pick(P, general), _pick(S, general)
        n = P.dim
        for sigma in itertools.product((-0.5, 0.5), repeat=n):
            vertex = Pg + Sg.scaled(np.asarray(sigma)[None, :])
            add_points_in(prog, [preds[r] for r in general], vertex, margins[gi],
                          None if tvars is None else tvars[gi], tag)


def add_points_in_boxes(
    prog: ConicProgram,
    z: Aff | Sequence[Aff] | AffBatch,
    center: Aff | Sequence[Aff] | AffBatch,
    size: Aff | Sequence[Aff] | AffBatch,
    fraction: ArrayLike = 0.0,
    slack_var: ArrayLike | None = None,
    tag: str = "point in box",
) -> None:
    """Require |z_r - P_r| <= (1 - f_r) S_r / 2 + σ_r component-wise (σ_r: the variable
    ``slack_var[r]``, or 0): z - P - h - σ <= 0 and -z + P - h - σ <= 0, h = (1 - f) S / 2."""
    zb, cb, sb = _batch(z), _batch(center), _batch(size)
    R, n = zb.size, zb.dim
    f = (0.5 * (1.0 - _numbers(fraction, R)))[:, None]
    svars = _vars(slack_var, R)
    cols = [zb.cols, cb.cols, sb.cols]
    if svars is not None:
        cols.append(np.broadcast_to(svars[:, None, None], (R, n, 1)))
    # the rows of sign +1 (all r), then those of sign -1: one block
    room = -f[:, :, None] * sb.vals
    plus = [zb.vals, -cb.vals, room]
    minus = [-zb.vals, cb.vals, room]
    if svars is not None:
        plus.append(np.full((R, n, 1), -1.0))
        minus.append(plus[-1])
    sign = np.array([1.0, -1.0])[:, None, None]
    const = sign * zb.const - sign * cb.const - f * sb.const
    joined = np.concatenate(cols, axis=2)
    _add_rows_le(prog, np.concatenate([joined, joined]),
                 np.concatenate([np.concatenate(plus, axis=2), np.concatenate(minus, axis=2)]),
                 -const.reshape(-1), tag)


def add_point_in(
    prog: ConicProgram,
    pred: Predicate,
    z: Aff,
    margin: float = 0.0,
    margin_var: int | None = None,
    tag: str = "",
) -> None:
    """Require h(z) >= δ, δ = ``margin`` + the variable ``margin_var`` (:func:`add_points_in`)."""
    add_points_in(prog, [pred], [z], margin, None if margin_var is None else [margin_var], tag)


def add_box_in(
    prog: ConicProgram,
    pred: Predicate,
    center: Aff,
    size: Aff,
    margin: float = 0.0,
    margin_var: int | None = None,
    tag: str = "",
) -> None:
    """Require H(center, size) ⊆ {h >= δ}: h(v) >= δ at every vertex v (Prop. 3), exactly."""
    add_boxes_in(prog, [pred], [center], [size], margin, None if margin_var is None else [margin_var], tag)


def intersection_depth(predicates: list[Predicate], cap: float = 1e6) -> tuple[float, NDArray[np.float64]]:
    """max over z of min_k h_k(z): positive when the sets share interior, negative if disjoint.

    Returns the depth (capped at ``cap``) and the deepest point z.
    """
    n = predicates[0].dim
    prog = ConicProgram()
    z = prog.variables(n)
    t = int(prog.variables(1)[0])
    for pred in predicates:
        add_point_in(prog, pred, Aff.var(z), margin_var=t)
    prog.add_le([0], [t], [1.0], [cap])
    prog.minimise([t], [-1.0])
    sol = prog.solve()
    if not sol.solved:
        raise ComputationError(f"set intersection test: the solver stopped with status {sol.status.value}")
    return float(sol.x[t]), sol.x[z]


def set_depth(pred: Predicate, cap: float) -> float:
    """max_z h(z): how deep the set is (r for a ball, min ν/2 for a box, the largest inscribed
    ball of a unit-normal polytope, ...), capped at ``cap`` for unbounded sets."""
    closed = pred.closed_depth()
    if closed is not None:
        return closed
    if not pred.is_bounded:
        return cap
    depth, _ = intersection_depth([pred], cap=cap)
    return min(depth, cap)


def distance_from(pred: Predicate, point: Sequence[float]) -> float:
    """min ||z - point||_2 over the set {h >= 0} (0 for a point inside), by a program scaled
    by the set and the distance only.

    ``intersects(pred, Ball(point, r))`` asks the same question for a given r, but its program
    is scaled by r as well: for r many orders of magnitude above the set (a communication
    range of 1e11 against sets of size 1) the solver stopped with status Unbounded.
    """
    n = pred.dim
    prog = ConicProgram()
    z = prog.variables(n)
    s = int(prog.variables(1)[0])
    add_point_in(prog, pred, Aff.var(z))
    prog.add_soc(np.arange(n + 1), np.r_[s, z], np.ones(n + 1),
                 np.r_[0.0, -np.asarray(point, dtype=float)], n + 1)  # ||z - point|| <= s
    prog.minimise([s], [1.0])
    sol = prog.solve()
    if not sol.solved:
        raise ComputationError(f"distance to a set: the solver stopped with status {sol.status.value}")
    return float(sol.x[s])


def intersects(p: Predicate, q: Predicate, tol: float = GEOMETRY_TOL) -> bool:
    """Whether the super-level sets of ``p`` and ``q`` meet (up to ``tol``)."""
    gap = p.gap_to(q)
    if gap is not None:
        return bool(gap <= tol)
    depth, _ = intersection_depth([p, q])
    return depth >= -tol


def inner_box(pred: Predicate, bound: float | None = None) -> Box:
    """The largest-volume axis-aligned box inside B (Remark 4), by its own convex program.

    Maximises (prod ν)^(1/n) subject to H(p, ν) ⊆ B. ``bound`` caps every coordinate of the
    box (|p_k| + ν_k/2 <= bound), which an unbounded B needs.
    """
    closed = pred.largest_inner_box()
    if closed is not None:
        return closed
    n = pred.dim
    if not pred.is_bounded and bound is None:
        raise ValueError("an unbounded set has no largest inner box without a bound")
    prog = ConicProgram()
    p = prog.variables(n)
    nu = prog.variables(n)
    g = int(prog.variables(1)[0])
    P, S = Aff.var(p), Aff.var(nu)
    add_box_in(prog, pred, P, S)
    if bound is not None:
        add_box_in(prog, Box(np.zeros(n), np.full(n, 2.0 * bound)), P, S)
    # (ν_1, ..., ν_n, g) in the power cone: prod ν_k^(1/n) >= |g|
    rows = np.arange(n + 1)
    cols = np.concatenate([nu, [g]])
    prog.add_power(rows, cols, np.ones(n + 1), np.zeros(n + 1), tuple([1.0 / n] * n), 1)
    prog.minimise([g], [-1.0])
    sol = prog.solve()
    if not sol.solved:
        raise ComputationError(f"largest inner box: the solver stopped with status {sol.status.value}")
    optimum = np.maximum(sol.x[nu], 0.0)
    # Shrink into B exactly (the solver is accurate to its tolerance only): relative shrinks
    # of 1e-9, doubling, so that a miss of any size within the solver's tolerance is absorbed.
    box_center = sol.x[p]
    size, shrink = optimum, 1e-9
    for _ in range(60):
        box = Box(box_center, np.maximum(size, 1e-300))
        if pred.contains_box(box):
            return box
        size = optimum * max(1.0 - shrink, 0.0)
        shrink *= 2.0
    raise ComputationError("largest inner box: could not place the box inside the set")
