"""Predicates μ with concave predicate functions h (paper eq. 2-4, Def. 1, Prop. 1-3).

A predicate is true at a point z when h(z) >= 0; its super-level set is
B = {z | h(z) >= 0} (eq. 4). Every predicate here is convex (h concave, Assumption 2),
vectorised over many points: ``h`` takes an array of shape ``(..., n)`` and returns
shape ``(...)``.

Three kinds are provided:

* :class:`Ball`     -- h(z) = r - ||z - c||_2
* :class:`Box`      -- the hyper-rectangle H(p, nu) of Def. 1,
  h(z) = min_k (nu[k]/2 - |z[k] - p[k]|)  (eq. 9a)
* :class:`Polytope` -- {z | A z <= b}, h(z) = min(b - A z); may be unbounded.

Examples
--------
>>> import numpy as np
>>> from stldecomp.predicates import Ball, Box
>>> ball = Ball(center=(0.0, 0.0), radius=2.0)
>>> float(ball.h(np.array([1.0, 0.0])))
1.0
>>> ball.contains_box(Box(center=(0.0, 0.0), size=(2.0, 2.0)))
True
>>> ball.flip().center
(-0.0, -0.0)
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CONTAINMENT_TOL",
    "Ball",
    "Box",
    "Polytope",
    "Predicate",
    "box_vertices",
    "polytopes",
]

#: Tolerance used by :meth:`Predicate.contains_box` and friends when no tolerance is given.
#: Zero: the check of Prop. 3 is exact in floating point.
CONTAINMENT_TOL: float = 0.0


def _vector(values: ArrayLike, name: str) -> tuple[float, ...]:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


def box_vertices(center: ArrayLike, size: ArrayLike) -> NDArray[np.float64]:
    """Return the 2^n vertices P(p, nu) of the hyper-rectangle H(p, nu) (Prop. 1).

    ``center`` and ``size`` may carry leading batch dimensions: shapes ``(..., n)`` give
    vertices of shape ``(..., 2**n, n)``.

    >>> box_vertices([0.0, 0.0], [2.0, 4.0]).tolist()
    [[-1.0, -2.0], [-1.0, 2.0], [1.0, -2.0], [1.0, 2.0]]
    """
    p = np.asarray(center, dtype=float)
    nu = np.asarray(size, dtype=float)
    n = p.shape[-1]
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=n)))  # (2^n, n)
    return p[..., None, :] + signs * (nu[..., None, :] / 2.0)


class Predicate(ABC):
    """A convex predicate μ: true where the concave predicate function h is >= 0."""

    @property
    @abstractmethod
    def dim(self) -> int:
        """The dimension n of the space the predicate lives in."""

    @abstractmethod
    def h(self, z: ArrayLike) -> NDArray[np.float64]:
        """Evaluate the predicate function h at points ``z`` of shape ``(..., n)``."""

    @abstractmethod
    def flip(self) -> Predicate:
        """Return the predicate of the reverse edge direction: h'(z) = h(-z), set -B."""

    @abstractmethod
    def vertices(self) -> NDArray[np.float64] | None:
        """Return the vertices of B as an ``(m, n)`` array, or None if B has none."""

    @property
    @abstractmethod
    def is_bounded(self) -> bool:
        """Whether the super-level set B is bounded."""

    @property
    @abstractmethod
    def kind(self) -> str:
        """The name used for this predicate in scenario files (``ball``, ``box``, ...)."""

    def robustness(self, z: ArrayLike) -> NDArray[np.float64]:
        """Robustness ρ^μ of the predicate at points ``z``: the value of h (paper Sec. II-A)."""
        return self.h(z)

    def contains(self, z: ArrayLike, tol: float = CONTAINMENT_TOL) -> NDArray[np.bool_]:
        """Whether points ``z`` lie in B, that is h(z) >= -tol."""
        return self.h(z) >= -tol

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The smallest axis-aligned box (lower, upper) containing B; None if B is unbounded."""
        verts = self.vertices()
        if verts is None:
            return None
        return verts.min(axis=0), verts.max(axis=0)

    def contains_box(self, box: Box, tol: float = CONTAINMENT_TOL) -> bool:
        """Whether the hyper-rectangle ``box`` lies inside B (Prop. 3: check its 2^n vertices).

        Exact for concave h: a box lies in B iff all of its vertices do.
        """
        self._check_dim(box.dim)
        return bool(np.all(self.h(box.vertices()) >= -tol))

    def _check_dim(self, n: int) -> None:
        if n != self.dim:
            raise ValueError(f"dimension mismatch: predicate has n={self.dim}, got n={n}")


@dataclass(frozen=True)
class Ball(Predicate):
    """The Euclidean ball {z | ||z - c||_2 <= r}, with h(z) = r - ||z - c||_2.

    >>> Ball((1.0, 2.0), 3.0).contains([1.0, 4.0]).item()
    True
    """

    center: tuple[float, ...]
    radius: float

    def __init__(self, center: ArrayLike, radius: float) -> None:
        object.__setattr__(self, "center", _vector(center, "ball center"))
        r = float(radius)
        if not np.isfinite(r) or r <= 0:
            raise ValueError(f"ball radius must be a finite number > 0, got {radius}")
        object.__setattr__(self, "radius", r)

    @property
    def dim(self) -> int:
        return len(self.center)

    @property
    def kind(self) -> str:
        return "ball"

    @cached_property
    def _c(self) -> NDArray[np.float64]:
        return np.asarray(self.center)

    def h(self, z: ArrayLike) -> NDArray[np.float64]:
        z = np.asarray(z, dtype=float)
        return self.radius - np.linalg.norm(z - self._c, axis=-1)

    def flip(self) -> Ball:
        return Ball(tuple(-c for c in self.center), self.radius)

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self._c - self.radius, self._c + self.radius

    def vertices(self) -> None:
        return None

    @property
    def is_bounded(self) -> bool:
        return True


@dataclass(frozen=True)
class Box(Predicate):
    """The axis-aligned hyper-rectangle H(p, nu) = prod_k [p_k - nu_k/2, p_k + nu_k/2] (Def. 1).

    Its predicate function is eq. 9a, h(z) = min_k (nu_k/2 - |z_k - p_k|), and its
    volume is prod_k nu_k.

    >>> Box((0.0, 0.0), (2.0, 1.0)).volume
    2.0
    """

    center: tuple[float, ...]
    size: tuple[float, ...]

    def __init__(self, center: ArrayLike, size: ArrayLike) -> None:
        c = _vector(center, "box center")
        s = _vector(size, "box size")
        if len(c) != len(s):
            raise ValueError(f"box center has {len(c)} entries but size has {len(s)}")
        if any(v <= 0 for v in s):
            raise ValueError(f"box sizes must be > 0, got {list(s)}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "size", s)

    @property
    def dim(self) -> int:
        return len(self.center)

    @property
    def kind(self) -> str:
        return "box"

    @property
    def volume(self) -> float:
        return float(np.prod(self.size))

    @cached_property
    def _p(self) -> NDArray[np.float64]:
        return np.asarray(self.center)

    @cached_property
    def _half(self) -> NDArray[np.float64]:
        return np.asarray(self.size) / 2.0

    @property
    def lower(self) -> NDArray[np.float64]:
        return self._p - self._half

    @property
    def upper(self) -> NDArray[np.float64]:
        return self._p + self._half

    def h(self, z: ArrayLike) -> NDArray[np.float64]:
        z = np.asarray(z, dtype=float)
        return np.min(self._half - np.abs(z - self._p), axis=-1)

    def flip(self) -> Box:
        return Box(tuple(-c for c in self.center), self.size)

    def vertices(self) -> NDArray[np.float64]:
        return box_vertices(self._p, np.asarray(self.size))

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.lower, self.upper

    @property
    def is_bounded(self) -> bool:
        return True

    def halfspaces(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return (A, b) with H(p, nu) = {z | A z <= b}, A = [I; -I] (Def. 1)."""
        n = self.dim
        A = np.vstack([np.eye(n), -np.eye(n)])
        b = np.concatenate([self.upper, -self.lower])
        return A, b

    def minkowski_sum(self, other: Box) -> Box:
        """The Minkowski sum of two boxes: centres add and sizes add (Prop. 2)."""
        self._check_dim(other.dim)
        return Box(self._p + other._p, np.asarray(self.size) + np.asarray(other.size))


@dataclass(frozen=True)
class Polytope(Predicate):
    """The polyhedron {z | A z <= b} with h(z) = min(b - A z); it may be unbounded.

    A half-plane such as x >= 5 is ``Polytope(A=[[-1, 0]], b=[-5])``.

    >>> Polytope([[-1.0, 0.0]], [-5.0]).contains([6.0, 100.0]).item()
    True
    """

    A: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]

    def __init__(self, A: ArrayLike, b: ArrayLike) -> None:
        a, bb = _checked_halfspaces(A, b)
        # Chebyshev centre: an interior point, and the proof that the interior is non-empty.
        self._set(a, bb, *_chebyshev(a, bb))

    def _set(self, a: NDArray[np.float64], bb: NDArray[np.float64], centre: tuple[float, ...],
             radius: float | None) -> None:
        """Fill the fields from checked (A, b) and the Chebyshev LP's answer (centre, radius)."""
        if radius is None:
            raise ValueError("polytope A z <= b is empty")
        if radius <= _INTERIOR_TOL * max(1.0, float(np.max(np.abs(bb)))):
            raise ValueError("polytope A z <= b has an empty interior")
        object.__setattr__(self, "A", tuple(tuple(float(v) for v in row) for row in a))
        object.__setattr__(self, "b", tuple(float(v) for v in bb))
        object.__setattr__(self, "_interior_point", centre)

    @property
    def dim(self) -> int:
        return len(self.A[0])

    @property
    def kind(self) -> str:
        return "halfspaces"

    @cached_property
    def _A(self) -> NDArray[np.float64]:
        return np.asarray(self.A)

    @cached_property
    def _b(self) -> NDArray[np.float64]:
        return np.asarray(self.b)

    def halfspaces(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return (A, b) of {z | A z <= b}."""
        return self._A, self._b

    def h(self, z: ArrayLike) -> NDArray[np.float64]:
        z = np.asarray(z, dtype=float)
        return np.min(self._b - z @ self._A.T, axis=-1)

    def flip(self) -> Polytope:
        # {-z | A z <= b} = {z | -A z <= b}: the interior point, boundedness and vertices
        # of the flipped set are those of this one negated, so no LP is solved again.
        return self._derived(-self._A, self._b, -self.interior_point, -1.0, np.zeros(self.dim))

    def translated(self, offset: ArrayLike) -> Polytope:
        """The polytope moved by ``offset``: {z + offset | A z <= b} = {z | A z <= b + A offset}.

        Same as ``Polytope(A, b + A @ offset)``, without solving the interior and boundedness
        LPs again (they carry over from this polytope), which makes it cheap to place many
        copies of one shape.

        >>> Polytope([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], [1, 1, 1, 1]).translated(
        ...     [5.0, 0.0]).b
        (6.0, -4.0, 1.0, 1.0)
        """
        c = np.asarray(offset, dtype=float).reshape(-1)
        self._check_dim(c.size)
        if not np.all(np.isfinite(c)):
            raise ValueError(f"offset must be finite, got {c.tolist()}")
        return self._derived(self._A, self._b + self._A @ c, self.interior_point + c, 1.0, c)

    def _derived(self, A: NDArray[np.float64], b: NDArray[np.float64], interior: NDArray[np.float64],
                 sign: float, offset: NDArray[np.float64]) -> Polytope:
        """{sign * z + offset | z in self} written as {A z <= b}, with the cached facts mapped."""
        out = object.__new__(Polytope)
        object.__setattr__(out, "A", tuple(tuple(float(v) for v in row) for row in A))
        object.__setattr__(out, "b", tuple(float(v) for v in b))
        object.__setattr__(out, "_interior_point", tuple(float(v) + 0.0 for v in interior))
        if "is_bounded" in self.__dict__:
            out.__dict__["is_bounded"] = self.__dict__["is_bounded"]
        if "_vertices" in self.__dict__:
            out.__dict__["_vertices"] = np.unique(np.round(sign * self.__dict__["_vertices"] + offset, 12),
                                                  axis=0)
        return out

    @cached_property
    def is_bounded(self) -> bool:  # type: ignore[override]
        return _is_bounded(self._A)

    def vertices(self) -> NDArray[np.float64] | None:
        """The vertices of a bounded polytope (None when unbounded)."""
        if not self.is_bounded:
            return None
        return self._vertices

    @cached_property
    def _vertices(self) -> NDArray[np.float64]:
        from scipy.spatial import HalfspaceIntersection

        if self.dim == 1:  # an interval; qhull needs n >= 2
            a, b = self._A[:, 0], self._b
            return np.array([[float(np.max(b[a < 0] / a[a < 0]))], [float(np.min(b[a > 0] / a[a > 0]))]])
        halfspaces = np.hstack([self._A, -self._b[:, None]])
        hs = HalfspaceIntersection(halfspaces, np.asarray(self._interior_point))
        pts = hs.intersections
        # HalfspaceIntersection repeats vertices where more than n facets meet.
        return np.unique(np.round(pts, 12), axis=0)

    @property
    def interior_point(self) -> NDArray[np.float64]:
        """A point strictly inside the polytope (its Chebyshev centre, possibly capped)."""
        return np.asarray(self._interior_point)


#: A polytope whose largest inscribed ball has radius below this (relative to |b|) is
#: treated as having an empty interior.
_INTERIOR_TOL: float = 1e-9

#: Radius cap for the Chebyshev-centre LP, so that unbounded polytopes give a finite answer.
_CHEBYSHEV_CAP: float = 1.0


def _checked_halfspaces(A: ArrayLike, b: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(A, b) as float arrays, or ValueError saying what is wrong with them."""
    a = np.asarray(A, dtype=float)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"polytope A must be a non-empty matrix, got shape {a.shape}")
    bb = np.asarray(b, dtype=float).reshape(-1)
    if bb.shape[0] != a.shape[0]:
        raise ValueError(f"polytope A has {a.shape[0]} rows but b has {bb.shape[0]} entries")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(bb))):
        raise ValueError("polytope A and b must be finite")
    if np.any(np.all(a == 0.0, axis=1)):
        raise ValueError("polytope A has a zero row")
    return a, bb


def polytopes(pairs: Sequence[tuple[ArrayLike, ArrayLike]]) -> list[Polytope]:
    """``[Polytope(A, b) for A, b in pairs]``, with all Chebyshev LPs solved as one.

    The Chebyshev-centre LPs of the polytopes are independent, so they are stacked into one
    block-diagonal LP (each block scaled by its own max(1, |b|), so that the blocks are alike
    to the solver): one solver call instead of one per polytope, which is what reading a
    scenario file with many polytopes costs (1.7 ms per call). The maximum of a separable sum
    is the sum of the blocks' maxima, so every block's part of the answer is its own
    Chebyshev centre. Raises ValueError as ``Polytope(A, b)`` would (then for the first
    polytope, in order, that is invalid).

    >>> [p.b for p in polytopes([([[1.0], [-1.0]], [1.0, 1.0]), ([[1.0, 0.0]], [2.0])])]
    [(1.0, 1.0), (2.0,)]
    """
    checked = [_checked_halfspaces(A, b) for A, b in pairs]
    lp = [k for k, (a, _) in enumerate(checked) if not _closed_form_chebyshev(a)]
    answers: dict[int, tuple[tuple[float, ...], float | None]] = {}
    if len(lp) > 1:
        answers = _chebyshev_many([checked[k] for k in lp], lp)
    out = []
    for k, (a, bb) in enumerate(checked):
        poly = object.__new__(Polytope)
        poly._set(a, bb, *(answers[k] if k in answers else _chebyshev(a, bb)))
        out.append(poly)
    return out


def _chebyshev_many(checked: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
                    keys: list[int]) -> dict[int, tuple[tuple[float, ...], float | None]]:
    """The LPs of :func:`_chebyshev` for many (A, b) as one block-diagonal LP.

    Returns {} when the stacked LP is not solved (one block infeasible): the caller then
    solves them one by one, which names the empty polytope.
    """
    from scipy.optimize import linprog
    from scipy.sparse import block_diag

    blocks, rhs, bounds, cost, starts = [], [], [], [], []
    start = 0
    scales = []
    for a, bb in checked:
        n = a.shape[1]
        scale = max(1.0, float(np.max(np.abs(bb))))
        blocks.append(np.hstack([a, np.linalg.norm(a, axis=1)[:, None]]))
        rhs.append(bb / scale)
        bounds += [(None, None)] * n + [(0.0, _CHEBYSHEV_CAP)]
        cost += [0.0] * n + [-1.0]
        starts.append(start)
        scales.append(scale)
        start += n + 1
    res = linprog(np.array(cost), A_ub=block_diag(blocks, format="csr"), b_ub=np.concatenate(rhs),
                  bounds=bounds, method="highs")
    if res.status != 0:
        return {}
    out: dict[int, tuple[tuple[float, ...], float | None]] = {}
    for key, (a, _), s0, scale in zip(keys, checked, starts, scales, strict=True):
        n = a.shape[1]
        x = res.x[s0:s0 + n + 1] * scale
        out[key] = (tuple(float(v) for v in x[:n]), float(x[n]))
    return out


def _closed_form_chebyshev(A: NDArray[np.float64]) -> bool:
    """Whether :func:`_chebyshev` answers ``A`` without an LP (at most n independent rows)."""
    m, n = A.shape
    return m <= n and int(np.linalg.matrix_rank(A)) == m


def _chebyshev(A: NDArray[np.float64], b: NDArray[np.float64]) -> tuple[tuple[float, ...], float | None]:
    """Solve max r s.t. a_i . c + r ||a_i|| <= b_i, 0 <= r <= cap. None radius: empty.

    With at most n linearly independent rows (a half-plane, a wedge) the answer is closed
    form: such a polytope is never empty, and the cap is reached at the point where every
    constraint has room cap * ||a_i||, the least-norm solution of A c = b - cap ||a||.
    This keeps the common case free of an LP (and of importing scipy.optimize).
    """
    n = A.shape[1]
    norms = np.linalg.norm(A, axis=1)
    scale = max(1.0, float(np.max(np.abs(b))))
    if _closed_form_chebyshev(A):
        r = _CHEBYSHEV_CAP * scale
        c, *_ = np.linalg.lstsq(A, b - r * norms, rcond=None)
        return tuple(float(v) for v in c), r
    from scipy.optimize import linprog

    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    A_ub = np.hstack([A, norms[:, None]])
    bounds = [(None, None)] * n + [(0.0, _CHEBYSHEV_CAP * scale)]
    res = linprog(cost, A_ub=A_ub, b_ub=b, bounds=bounds, method="highs")
    if res.status != 0:
        return tuple([0.0] * n), None
    return tuple(float(v) for v in res.x[:n]), float(res.x[-1])


#: 0 must lie at least this far inside the hull of the unit facet normals for
#: :func:`_is_bounded` to call a polytope bounded (the same margin the LP test uses for a
#: recession direction).
_BOUNDED_TOL: float = 1e-9


def _is_bounded(A: NDArray[np.float64]) -> bool:
    """{z | A z <= b} (non-empty) is bounded iff its recession cone {d | A d <= 0} is {0}.

    Equivalently (Gordan's alternative) the unit facet normals a_i / ||a_i|| positively span
    R^n, that is 0 lies in the interior of their convex hull; if 0 is at distance δ inside,
    then max_i a_i·d / ||a_i|| >= δ ||d|| for every d, so no direction recedes. One convex hull
    of m points (qhull, ~50 µs) replaces the 2n LPs of :func:`_is_bounded_lp`, which remain
    for hulls qhull cannot build robustly (nearly flat sets of normals).
    A bounded polytope needs at least n + 1 facets, so fewer rows answer at once.
    """
    m, n = A.shape
    if m <= n:
        return False
    normals = A / np.linalg.norm(A, axis=1)[:, None]
    if n == 1:
        return bool(np.any(normals[:, 0] > 0) and np.any(normals[:, 0] < 0))
    if np.linalg.matrix_rank(normals) < n:
        return False  # a direction orthogonal to every row recedes
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(normals)
    except QhullError:
        return _is_bounded_lp(A)
    # hull.equations: unit outward normal w and offset o with w·x + o <= 0 inside.
    return bool(np.all(hull.equations[:, -1] < -_BOUNDED_TOL))


def _is_bounded_lp(A: NDArray[np.float64]) -> bool:
    """The LP form of :func:`_is_bounded`: no d in [-1, 1]^n with A d <= 0 and d_k != 0."""
    m, n = A.shape
    from scipy.optimize import linprog

    for k in range(n):
        for sign in (1.0, -1.0):
            cost = np.zeros(n)
            cost[k] = -sign
            res = linprog(cost, A_ub=A, b_ub=np.zeros(m), bounds=[(-1.0, 1.0)] * n, method="highs")
            if res.status == 0 and -res.fun > _BOUNDED_TOL:
                return False
    return True
