"""Convex geometry of predicate sets as conic constraints: containment, intersection, inner boxes.

The decomposition program (eq. 12), the conflict constraints of Lemmas 2-5 and the exact
conflict checks all reduce to a few set relations between boxes and predicate sets B:

* a point in B with margin δ:             h(z) >= δ
* a box H(P, S) in B with margin δ:       h(v) >= δ at the 2^n vertices v (Prop. 3)
* a set B inside a box H(P, S)

For the three predicate kinds these are written exactly and compactly:

* polyhedral B = {A z <= b} (Box, Polytope): the box lies in B iff for every row a_i,
  a_i P + |a_i| S / 2 <= b_i, the largest value of a_i v over the vertices (one row per facet
  instead of 2^n vertex rows; equivalent to Prop. 3 for linear h);
* a ball ||z - c|| <= r: the box lies in it iff its farthest vertex does, i.e.
  || |P - c| + S/2 || <= r, written with w >= |P - c| as one second-order cone and 2n rows
  (again equivalent to the 2^n vertex conditions of Prop. 3);
* a bounded B lies in H(P, S) iff its bounding box does.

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

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .conic import ConicProgram
from .errors import ComputationError
from .predicates import Ball, Box, Polytope, Predicate

__all__ = [
    "GEOMETRY_TOL",
    "Aff",
    "add_box_in",
    "add_point_in",
    "add_set_in_box",
    "bounding_box",
    "enclosing_box",
    "inner_box",
    "intersection_depth",
    "intersects",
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
        i = np.asarray(idx, dtype=np.int64).reshape(-1, np.shape(idx)[-1]).T  # (n, K)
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




def _margin_terms(margin: float | None, margin_var: int | None, m: int):
    """COO extras for '+ δ' on m rows: a constant or a variable δ."""
    if margin_var is None:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), float(margin or 0.0)
    return np.arange(m), np.full(m, margin_var, np.int64), np.ones(m), 0.0


def _polyhedron(pred: Predicate) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    if isinstance(pred, (Box, Polytope)):
        return pred.halfspaces()
    return None


def add_point_in(
    prog: ConicProgram,
    pred: Predicate,
    z: Aff,
    margin: float = 0.0,
    margin_var: int | None = None,
    tag: str = "",
) -> None:
    """Require h(z) >= δ, δ = ``margin`` or the variable ``margin_var``."""
    poly = _polyhedron(pred)
    if poly is not None:
        A, b = poly
        rows, cols, vals, const = z.dot_rows(A)
        mr, mc, mv, mconst = _margin_terms(margin, margin_var, A.shape[0])
        prog.add_le(
            np.concatenate([rows, mr]), np.concatenate([cols, mc]), np.concatenate([vals, mv]),
            b - const - mconst, tag=tag,
        )
        return
    if isinstance(pred, Ball):
        # (r - δ, z - c) in SOC
        n = pred.dim
        K = z.cols.shape[1]
        rows = np.repeat(np.arange(1, n + 1), K)
        cols = z.cols.reshape(-1)
        vals = z.vals.reshape(-1)
        c = np.concatenate([[pred.radius - float(margin or 0.0)], z.const - np.asarray(pred.center)])
        if margin_var is not None:
            rows = np.concatenate([[0], rows])
            cols = np.concatenate([[margin_var], cols])
            vals = np.concatenate([[-1.0], vals])
        prog.add_soc(rows, cols, vals, c, n + 1, tag=tag)
        return
    raise TypeError(f"unsupported predicate {type(pred).__name__}")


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
    poly = _polyhedron(pred)
    if poly is not None:
        A, b = poly
        r1, c1, v1, k1 = center.dot_rows(A)
        r2, c2, v2, k2 = size.dot_rows(np.abs(A) / 2.0)
        mr, mc, mv, mconst = _margin_terms(margin, margin_var, A.shape[0])
        prog.add_le(
            np.concatenate([r1, r2, mr]), np.concatenate([c1, c2, mc]),
            np.concatenate([v1, v2, mv]), b - k1 - k2 - mconst, tag=tag,
        )
        return
    if isinstance(pred, Ball):
        n = pred.dim
        w = prog.variables(n)
        W = Aff.var(w)
        c = np.asarray(pred.center)
        # P - c <= w and c - P <= w
        add_le_aff(prog, center + (-W), c, tag=tag)
        add_le_aff(prog, -center + (-W), -c, tag=tag)
        add_point_in(prog, Ball(np.zeros(n), pred.radius), W + size.scaled(0.5),
                     margin=margin, margin_var=margin_var, tag=tag)
        return
    raise TypeError(f"unsupported predicate {type(pred).__name__}")


def add_le_aff(prog: ConicProgram, z: Aff, d: ArrayLike, tag: str = "") -> None:
    """Require z <= d component-wise."""
    n, K = z.cols.shape
    rows = np.repeat(np.arange(n), K)
    prog.add_le(rows, z.cols.reshape(-1), z.vals.reshape(-1), np.asarray(d, float) - z.const, tag=tag)


def bounding_box(pred: Predicate) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """The smallest axis-aligned box (lower, upper) containing B; None if B is unbounded."""
    return pred.bounds()


def enclosing_box(pred: Predicate) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The bounding box (lower, upper) of B; ValueError for an unbounded B, which no box contains."""
    bb = pred.bounds()
    if bb is None:
        raise ValueError("an unbounded set lies in no box")
    return bb


def add_set_in_box(prog: ConicProgram, pred: Predicate, center: Aff, size: Aff, tag: str = "") -> None:
    """Require B ⊆ H(center, size): exact through the bounding box of B.

    Raises ValueError for an unbounded B, which no box contains.
    """
    lo, hi = enclosing_box(pred)
    half = size.scaled(0.5)
    add_le_aff(prog, center + half.scaled(-1.0), lo, tag=tag)  # P - S/2 <= lo
    add_le_aff(prog, -center + half.scaled(-1.0), -hi, tag=tag)  # hi <= P + S/2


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


def intersects(p: Predicate, q: Predicate, tol: float = GEOMETRY_TOL) -> bool:
    """Whether the super-level sets of ``p`` and ``q`` meet (up to ``tol``)."""
    if isinstance(p, Ball) and isinstance(q, Ball):
        gap = np.linalg.norm(np.asarray(p.center) - np.asarray(q.center)) - p.radius - q.radius
        return bool(gap <= tol)
    depth, _ = intersection_depth([p, q])
    return depth >= -tol


def inner_box(pred: Predicate, bound: float | None = None) -> Box:
    """The largest-volume axis-aligned box inside B (Remark 4), by its own convex program.

    Maximises (prod ν)^(1/n) subject to H(p, ν) ⊆ B. ``bound`` caps every coordinate of the
    box (|p_k| + ν_k/2 <= bound), which an unbounded B needs.
    """
    if isinstance(pred, Box):
        return pred
    if isinstance(pred, Ball):
        side = 2.0 * pred.radius / np.sqrt(pred.dim)
        return Box(pred.center, np.full(pred.dim, side))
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
