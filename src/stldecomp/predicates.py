"""Predicates μ with concave predicate functions h (paper eq. 2-4, Def. 1, Prop. 1-3).

A predicate is true at a point z when h(z) >= 0; its super-level set is
B = {z | h(z) >= 0} (eq. 4). Every predicate here is convex (h concave, Assumption 2),
vectorised over many points: ``h`` takes an array of shape ``(..., n)`` and returns
shape ``(...)``.

Four kinds are provided:

* :class:`Ball`      -- h(z) = r - ||z - c||_2
* :class:`Box`       -- the hyper-rectangle H(p, nu) of Def. 1,
  h(z) = min_k (nu[k]/2 - |z[k] - p[k]|)  (eq. 9a)
* :class:`Polytope`  -- {z | A z <= b}, h(z) = min(b - A z); may be unbounded.
* :class:`Ellipsoid` -- {z | (z - c)^T Q (z - c) <= 1}, h(z) = ρ (1 - sqrt((z - c)^T Q (z - c)))
  with ρ = λ_max(Q)^(-1/2), its smallest semi-axis (so that h, like a ball's, is 1-Lipschitz).

One kind, one place: everything the rest of the package needs to know about a kind is a
method of its class -- h, flip, bounds and vertices, the closed-form depth and extent, the
conic form (:class:`PolyhedralForm` or :class:`NormForm`, from which :mod:`stldecomp.geometry`
and every backend write the exact rows of Prop. 3), closed-form inner boxes and closure tests,
the 2-D outline that :mod:`stldecomp.plots` draws, and the file form (``FILE_FIELDS``,
:meth:`Predicate.from_file`, :meth:`Predicate.to_file`) that :mod:`stldecomp.schema` reads and
writes. :data:`PREDICATE_KINDS` maps each file key to its class; a new kind is one class here
(and its tests), registered there.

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
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ScenarioError

__all__ = [
    "CONTAINMENT_TOL",
    "PREDICATE_KINDS",
    "Ball",
    "Box",
    "ConicForm",
    "Ellipsoid",
    "NormForm",
    "Outline",
    "PolyhedralForm",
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


@dataclass(frozen=True, eq=False)
class PolyhedralForm:
    """B = {z | A z <= b} with h(z) = min_i (b_i - a_i z): rows as stored (not normalised)."""

    A: NDArray[np.float64]
    b: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class NormForm:
    """B = {z | ||M (z - c)||_2 <= s} with h(z) = s - ||M (z - c)||_2 (M invertible).

    ``diagonal`` says M is diagonal, which makes the box-in-set rows compact (the farthest
    vertex of a box is then known: |P - c| + S/2 component-wise).
    """

    M: NDArray[np.float64]
    c: NDArray[np.float64]
    s: float
    identity: bool = False
    diagonal: bool = False


ConicForm = PolyhedralForm | NormForm


@dataclass(frozen=True)
class Outline:
    """The projection of B on (z_0, z_1), as one of four shapes :mod:`stldecomp.plots` draws.

    ``shape`` is ``circle`` (centre, radius), ``rectangle`` (lower corner, width, height),
    ``ellipse`` (centre, width, height, angle in degrees) or ``polygon`` (clipped from the
    halfspaces of :meth:`Predicate.polyhedron`).
    """

    shape: str
    center: tuple[float, float] = (0.0, 0.0)
    width: float = 0.0
    height: float = 0.0
    angle: float = 0.0


class Predicate(ABC):
    """A convex predicate μ: true where the concave predicate function h is >= 0."""

    #: The fields of the kind's mapping in scenario files, each "number", "vector" or "matrix".
    FILE_FIELDS: ClassVar[dict[str, str]] = {}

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

    def width(self) -> float | None:
        """The largest side of the bounding box (:meth:`bounds`), max_k (upper_k - lower_k);
        None if B is unbounded."""
        bb = self.bounds()
        if bb is None:
            return None
        lo, hi = bb
        return max(h - l for l, h in zip(np.asarray(lo).tolist(), np.asarray(hi).tolist(), strict=True))

    def contains_box(self, box: Box, tol: float = CONTAINMENT_TOL) -> bool:
        """Whether the hyper-rectangle ``box`` lies inside B (Prop. 3: check its 2^n vertices).

        Exact for concave h: a box lies in B iff all of its vertices do.
        """
        self._check_dim(box.dim)
        return bool(np.all(self.h(box.vertices()) >= -tol))

    def _check_dim(self, n: int) -> None:
        if n != self.dim:
            raise ValueError(f"dimension mismatch: predicate has n={self.dim}, got n={n}")

    # ------------------------------------------------------------------ the kind's facts
    def conic_form(self) -> ConicForm:
        """B as a polyhedron or a norm ball: what every convex program writes (Prop. 3).

        Every kind of this module has one; a predicate without it (say, one made only to be
        evaluated by the STL semantics) can be evaluated but not decomposed."""
        raise NotImplementedError(f"predicate kind {self.kind!r} has no conic form")

    def polyhedron(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """(A, b) with B = {A z <= b} for a polyhedral kind, else None."""
        form = self.conic_form()
        return (form.A, form.b) if isinstance(form, PolyhedralForm) else None

    def closed_depth(self) -> float | None:
        """max_z h(z) when it has a closed form (None: it takes a program, as for a polytope)."""
        form = self.conic_form()
        return float(form.s) if isinstance(form, NormForm) else None

    def extent(self) -> float:
        """The largest coordinate magnitude of B: the length unit of tolerances about it."""
        bb = self.bounds()
        if bb is None:
            raise ValueError("an unbounded set has no extent")
        return float(max(np.max(np.abs(bb[0])), np.max(np.abs(bb[1]))))

    def unit(self) -> Predicate:
        """The same set with an h whose value is a length (polytope rows at unit normals)."""
        return self

    def largest_inner_box(self) -> Box | None:
        """The largest-volume box inside B when it has a closed form (Remark 4), else None."""
        return None

    def inner_cube(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A centre and side lengths of some box inside B, in closed form (no solver)."""
        form = self.conic_form()
        assert isinstance(form, NormForm), "polyhedral kinds override inner_cube"
        # the ball {||z - c|| <= s / σ_max(M)} lies in B; the cube inscribed in it
        radius = form.s / float(np.linalg.norm(form.M, 2))
        return form.c.copy(), np.full(self.dim, 2.0 * radius / np.sqrt(self.dim))

    def reference_point(self) -> NDArray[np.float64]:
        """A point inside B (its centre, or an interior point)."""
        form = self.conic_form()
        if isinstance(form, NormForm):
            return form.c.copy()
        raise NotImplementedError  # polyhedral kinds override

    def outline(self) -> Outline:
        """The 2-D shape of the projection of B on (z_0, z_1) (n >= 2)."""
        return Outline("polygon")

    def sum_exact(self, other: Predicate) -> Predicate | None:
        """The Minkowski sum B ⊕ B' when it is a set of a known kind (else None)."""
        return None

    def scaled(self, f: float) -> Predicate | None:
        """The set f·B = {f z | z in B} for f > 0 (lengths in another unit), or None when the
        kind cannot say (then nothing is rescaled)."""
        return None

    def gap_to(self, other: Predicate) -> float | None:
        """The distance between B and B' (negative: overlap) when closed-form, else None."""
        return None

    @classmethod
    def closure_closed_form(cls, preds: Sequence[Predicate], signs: Sequence[float]) -> float | None:
        """The closure depth of eq. 11 for sets sign_k B_k all of this kind, in closed form
        (max t with e_k, h_k(e_k) >= t, Σ e_k = 0), or None when it takes a program."""
        return None

    # ------------------------------------------------------------------ file form
    def to_file(self) -> dict[str, Any]:
        """The mapping written in scenario files under the key :attr:`kind`."""
        raise ScenarioError(f"cannot write a predicate of type {type(self).__name__}")

    @classmethod
    def from_file(cls, fields: Mapping[str, Any], where: str, dim: int,
                  prebuilt: Predicate | None = None) -> Predicate:
        """Build from the (type-checked) file mapping; ScenarioError names ``where.field``.

        ``prebuilt`` is the predicate :meth:`build_many` made from the same fields: returned
        once the fields have passed the checks that name their place in the file."""
        raise ScenarioError(f"predicate kind {cls.__name__} cannot be read from a file", where)

    @classmethod
    def build_many(cls, fields: Sequence[Mapping[str, Any]]) -> list[Predicate] | None:
        """Many predicates of this kind at once, where that is cheaper than one by one;
        None when it is not (or when one of them is invalid: :meth:`from_file` then says which)."""
        return None


def _file_vector(values: Sequence[float], where: str, dim: int) -> tuple[float, ...]:
    if len(values) != dim:
        raise ScenarioError(f"expected {dim} numbers (dim), got {len(values)}", where)
    return tuple(values)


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

    def width(self) -> float:
        # bounds() in Python floats: the same differences, without numpy's calls on n numbers
        r = self.radius
        return max((c + r) - (c - r) for c in self.center)

    def vertices(self) -> None:
        return None

    @property
    def is_bounded(self) -> bool:
        return True

    FILE_FIELDS: ClassVar[dict[str, str]] = {"center": "vector", "radius": "number"}

    @cached_property
    def _form(self) -> NormForm:
        return NormForm(np.eye(self.dim), self._c, self.radius, identity=True, diagonal=True)

    def conic_form(self) -> NormForm:
        return self._form

    def extent(self) -> float:
        return float(np.max(np.abs(self._c))) + self.radius

    def largest_inner_box(self) -> Box:
        return Box(self.center, np.full(self.dim, 2.0 * self.radius / np.sqrt(self.dim)))

    def outline(self) -> Outline:
        return Outline("circle", (self.center[0], self.center[1] if self.dim > 1 else 0.0),
                       2.0 * self.radius, 2.0 * self.radius)

    def sum_exact(self, other: Predicate) -> Predicate | None:
        if not isinstance(other, Ball):
            return None
        return Ball(self._c + other._c, self.radius + other.radius)

    def gap_to(self, other: Predicate) -> float | None:
        if not isinstance(other, Ball):
            return None
        return float(np.linalg.norm(self._c - other._c)) - self.radius - other.radius

    @classmethod
    def closure_closed_form(cls, preds: Sequence[Predicate], signs: Sequence[float]) -> float | None:
        balls = [p for p in preds if isinstance(p, Ball)]
        if len(balls) < len(preds):
            return None
        centres = np.array([s * b._c for b, s in zip(balls, signs)])
        radii = np.array([b.radius for b in balls])
        # e_k ∈ ball(c_k, r_k - t) with Σ e_k = 0  iff  ||Σ c_k|| <= Σ r_k - K t, and t <= r_k
        closing = (float(radii.sum()) - float(np.linalg.norm(centres.sum(axis=0)))) / len(balls)
        return min(closing, float(radii.min()))

    def scaled(self, f: float) -> Ball:
        return Ball(tuple(c * f for c in self.center), self.radius * f)

    def to_file(self) -> dict[str, Any]:
        return {"center": list(self.center), "radius": self.radius}

    @classmethod
    def from_file(cls, fields: Mapping[str, Any], where: str, dim: int,
                  prebuilt: Predicate | None = None) -> Ball:
        center = _file_vector(fields["center"], f"{where}.center", dim)
        if fields["radius"] <= 0:
            raise ScenarioError(f"expected a radius > 0, got {fields['radius']!r}", f"{where}.radius")
        return Ball(center, fields["radius"])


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

    @classmethod
    def from_checked(cls, center: tuple[float, ...], size: tuple[float, ...]) -> Box:
        """``Box(center, size)`` for tuples of finite floats of one length with every size
        > 0, as :meth:`__init__` would accept them, without running its checks again (the
        solver's boxes, thousands per decomposition; the caller vouches for the numbers)."""
        box = object.__new__(cls)
        fields = box.__dict__
        fields["center"], fields["size"] = center, size
        # the volume at once (what the cached property gives): every solver box is asked for it
        fields["volume"] = float(math.prod(size))
        return box

    @property
    def dim(self) -> int:
        return len(self.center)

    @property
    def kind(self) -> str:
        return "box"

    @cached_property
    def volume(self) -> float:
        """Π_k ν_k, multiplied left to right in floats as ``np.prod`` does (the same bits),
        without numpy's call overhead on a few numbers (issue 15: one per sub-task box)."""
        return float(math.prod(self.size))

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

    def width(self) -> float:
        # bounds() in Python floats: the same differences, without numpy's calls on n numbers
        return max((c + s / 2.0) - (c - s / 2.0) for c, s in zip(self.center, self.size, strict=True))

    @property
    def is_bounded(self) -> bool:
        return True

    def halfspaces(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return (A, b) with H(p, nu) = {z | A z <= b}, A = [I; -I] (Def. 1)."""
        n = self.dim
        A = np.vstack([np.eye(n), -np.eye(n)])
        b = np.concatenate([self.upper, -self.lower])
        return A, b

    FILE_FIELDS: ClassVar[dict[str, str]] = {"center": "vector", "size": "vector"}

    def conic_form(self) -> PolyhedralForm:
        return PolyhedralForm(*self.halfspaces())

    def closed_depth(self) -> float:
        return float(min(self.size)) / 2.0

    def largest_inner_box(self) -> Box:
        return self

    def inner_cube(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self._p.copy(), np.asarray(self.size)

    def reference_point(self) -> NDArray[np.float64]:
        return self._p.copy()

    def outline(self) -> Outline:
        lower = self.lower
        return Outline("rectangle", (float(lower[0]), float(lower[1])), self.size[0], self.size[1])

    def sum_exact(self, other: Predicate) -> Predicate | None:
        return self.minkowski_sum(other) if isinstance(other, Box) else None

    @classmethod
    def closure_closed_form(cls, preds: Sequence[Predicate], signs: Sequence[float]) -> float | None:
        boxes = [p for p in preds if isinstance(p, Box)]
        if len(boxes) < len(preds):
            return None
        centres = np.array([s * b._p for b, s in zip(boxes, signs)])
        sizes = np.array([b.size for b in boxes])
        # e_k ∈ H(p_k, ν_k - 2t) with Σ e_k = 0  iff  |Σ p_k| <= Σ ν_k / 2 - K t,
        # and t <= ν_k / 2
        closing = float(np.min(sizes.sum(axis=0) / 2.0 - np.abs(centres.sum(axis=0)))) / len(boxes)
        return min(closing, float(np.min(sizes)) / 2.0)

    def scaled(self, f: float) -> Box:
        return Box(tuple(c * f for c in self.center), tuple(v * f for v in self.size))

    def to_file(self) -> dict[str, Any]:
        return {"center": list(self.center), "size": list(self.size)}

    @classmethod
    def from_file(cls, fields: Mapping[str, Any], where: str, dim: int,
                  prebuilt: Predicate | None = None) -> Box:
        center = _file_vector(fields["center"], f"{where}.center", dim)
        size = _file_vector(fields["size"], f"{where}.size", dim)
        for k, value in enumerate(size):
            if value <= 0:
                raise ScenarioError(f"expected a side length > 0, got {value!r}", f"{where}.size[{k}]")
        return Box(center, size)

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
    if TYPE_CHECKING:  # set in __init__ and by the builders, not a dataclass field
        _interior_point: tuple[float, ...]

    def __init__(self, A: ArrayLike, b: ArrayLike) -> None:
        a, bb = _checked_halfspaces(A, b)
        # Chebyshev centre: an interior point, and the proof that the interior is non-empty.
        self._set(a, bb, *_chebyshev(a, bb))

    def _set(self, a: NDArray[np.float64], bb: NDArray[np.float64], centre: tuple[float, ...],
             radius: float | None, scale: float) -> None:
        """Fill the fields from checked (A, b) and the Chebyshev LP's answer (centre, radius,
        and the set's own scale that the radius is compared with, see :func:`_anchored`)."""
        if radius is None:
            raise ValueError("polytope A z <= b is empty")
        if radius <= _INTERIOR_TOL * scale:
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
        return self._flipped

    @cached_property
    def _flipped(self) -> Polytope:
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
        if self.dim == 1:  # an interval; qhull needs n >= 2
            a, b = self._A[:, 0], self._b
            return np.array([[float(np.max(b[a < 0] / a[a < 0]))], [float(np.min(b[a > 0] / a[a > 0]))]])
        enumerated = _enumerated_vertices(self._A, self._b)
        if enumerated is not None:
            return enumerated
        from scipy.spatial import HalfspaceIntersection

        halfspaces = np.hstack([self._A, -self._b[:, None]])
        hs = HalfspaceIntersection(halfspaces, np.asarray(self._interior_point))
        pts = hs.intersections
        # HalfspaceIntersection repeats vertices where more than n facets meet.
        return np.unique(np.round(pts, 12), axis=0)

    @property
    def interior_point(self) -> NDArray[np.float64]:
        """A point strictly inside the polytope (its Chebyshev centre, possibly capped)."""
        return np.asarray(self._interior_point)

    FILE_FIELDS: ClassVar[dict[str, str]] = {"A": "matrix", "b": "vector"}

    @cached_property
    def _form(self) -> PolyhedralForm:
        return PolyhedralForm(self._A, self._b)

    def conic_form(self) -> PolyhedralForm:
        return self._form  # one object (its arrays were shared already): the writers read it per relation

    def extent(self) -> float:
        # the distance of its facets from the origin (also for an unbounded polytope)
        return float(np.max(np.abs(self._b) / np.linalg.norm(self._A, axis=1)))

    def unit(self) -> Polytope:
        """The polytope with rows scaled to unit normals (h becomes a signed distance)."""
        return self._unit

    @cached_property
    def _unit(self) -> Polytope:
        norms = np.linalg.norm(self._A, axis=1)
        return self._scaled_rows(1.0 / norms)

    def _scaled_rows(self, scale: NDArray[np.float64]) -> Polytope:
        """The same set with row i multiplied by scale_i > 0 (interior, boundedness and
        vertices carry over)."""
        out = self._derived(self._A * scale[:, None], self._b * scale, self.interior_point, 1.0,
                            np.zeros(self.dim))
        return out

    def inner_cube(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        c = self.interior_point
        # the largest ball at c inside {A z <= b}, and the cube inscribed in it
        radius = float(np.min((self._b - self._A @ c) / np.linalg.norm(self._A, axis=1)))
        return c, np.full(self.dim, 2.0 * radius / np.sqrt(self.dim))

    def reference_point(self) -> NDArray[np.float64]:
        return self.interior_point

    def outline(self) -> Outline:
        return Outline("polygon")

    def scaled(self, f: float) -> Polytope:
        return Polytope(self._A, self._b * f)

    def to_file(self) -> dict[str, Any]:
        return {"A": [list(row) for row in self.A], "b": list(self.b)}

    @classmethod
    def from_file(cls, fields: Mapping[str, Any], where: str, dim: int,
                  prebuilt: Predicate | None = None) -> Polytope:
        A, b = fields["A"], fields["b"]
        if not A:
            raise ScenarioError("expected at least one row (one inequality a z <= b)", f"{where}.A")
        for k, row in enumerate(A):
            if len(row) != dim:
                raise ScenarioError(f"expected {dim} numbers (dim), got {len(row)}", f"{where}.A[{k}]")
            if not any(row):
                raise ScenarioError("expected a row with a non-zero entry, got all zeros", f"{where}.A[{k}]")
        if len(b) != len(A):
            raise ScenarioError(f"expected {len(A)} numbers (one per row of A), got {len(b)}", f"{where}.b")
        if isinstance(prebuilt, Polytope):
            return prebuilt
        try:
            return Polytope(A, b)
        except ValueError as exc:
            raise ScenarioError(f"{exc}; expected a set with a non-empty interior", where) from None

    @classmethod
    def build_many(cls, fields: Sequence[Mapping[str, Any]]) -> list[Predicate] | None:
        try:  # one Chebyshev LP for all (polytopes)
            return list(polytopes([(f["A"], f["b"]) for f in fields]))
        except ValueError:
            return None


@dataclass(frozen=True)
class Ellipsoid(Predicate):
    """The ellipsoid {z | (z - c)^T Q (z - c) <= 1}, Q symmetric positive definite.

    h(z) = ρ (1 - ||L (z - c)||) with Q = L^T L and ρ = λ_max(Q)^(-1/2), the smallest
    semi-axis: the same zero set as 1 - (z - c)^T Q (z - c), concave, 1-Lipschitz (so a
    margin on h is a length, as for the other kinds), and for Q = I / r² exactly the h of
    ``Ball(c, r)``. Its conic form is the norm ball ||ρ L (z - c)|| <= ρ.

    >>> e = Ellipsoid((0.0, 0.0), [[0.25, 0.0], [0.0, 1.0]])   # semi-axes 2 and 1
    >>> e.contains([1.9, 0.0]).item(), e.contains([0.0, 1.1]).item()
    (True, False)
    >>> [float(v) for v in e.bounds()[1]]
    [2.0, 1.0]
    """

    center: tuple[float, ...]
    Q: tuple[tuple[float, ...], ...]

    def __init__(self, center: ArrayLike, Q: ArrayLike) -> None:
        c = _vector(center, "ellipsoid center")
        q = np.asarray(Q, dtype=float)
        n = len(c)
        if q.shape != (n, n):
            raise ValueError(f"ellipsoid Q must be a {n} x {n} matrix, got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("ellipsoid Q must be finite")
        if not np.allclose(q, q.T, rtol=0.0, atol=_SYMMETRY_TOL * max(1.0, float(np.max(np.abs(q))))):
            raise ValueError("ellipsoid Q must be symmetric")
        q = (q + q.T) / 2.0
        eig = np.linalg.eigvalsh(q)
        if eig[0] <= _DEFINITE_TOL * eig[-1] or eig[-1] <= 0:
            raise ValueError("ellipsoid Q must be positive definite")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "Q", tuple(tuple(float(v) for v in row) for row in q))

    FILE_FIELDS: ClassVar[dict[str, str]] = {"center": "vector", "Q": "matrix"}

    @property
    def dim(self) -> int:
        return len(self.center)

    @property
    def kind(self) -> str:
        return "ellipsoid"

    @cached_property
    def _c(self) -> NDArray[np.float64]:
        return np.asarray(self.center)

    @cached_property
    def _q(self) -> NDArray[np.float64]:
        return np.asarray(self.Q)

    @cached_property
    def _form(self) -> NormForm:
        L = np.linalg.cholesky(self._q).T  # upper: Q = L^T L
        rho = 1.0 / float(np.sqrt(np.linalg.eigvalsh(self._q)[-1]))
        M = np.asarray(rho * L, dtype=np.float64)
        return NormForm(M, self._c, rho, diagonal=bool(np.all(M == np.diag(np.diag(M)))))

    def conic_form(self) -> NormForm:
        return self._form

    def h(self, z: ArrayLike) -> NDArray[np.float64]:
        z = np.asarray(z, dtype=float)
        form = self._form
        return form.s - np.linalg.norm((z - self._c) @ form.M.T, axis=-1)

    def flip(self) -> Ellipsoid:
        return Ellipsoid(tuple(-v for v in self.center), self.Q)

    def vertices(self) -> None:
        return None

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        half = np.sqrt(np.diag(np.linalg.inv(self._q)))  # max of z_k over the ellipsoid
        return self._c - half, self._c + half

    @property
    def is_bounded(self) -> bool:
        return True

    def outline(self) -> Outline:
        if self.dim == 1:  # an interval, drawn on the line y = 0
            half = 1.0 / float(np.sqrt(self._q[0, 0]))
            return Outline("circle", (self.center[0], 0.0), 2.0 * half, 2.0 * half)
        # the projection on (z_0, z_1) is the ellipse of the top-left 2 x 2 block of Q^-1
        sigma = np.linalg.inv(self._q)[:2, :2]
        values, vectors = np.linalg.eigh(sigma)
        angle = float(np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1])))
        return Outline("ellipse", (self.center[0], self.center[1]), 2.0 * float(np.sqrt(values[1])),
                       2.0 * float(np.sqrt(values[0])), angle)

    def scaled(self, f: float) -> Ellipsoid:
        return Ellipsoid(tuple(c * f for c in self.center), self._q / (f * f))

    def to_file(self) -> dict[str, Any]:
        return {"center": list(self.center), "Q": [list(row) for row in self.Q]}

    @classmethod
    def from_file(cls, fields: Mapping[str, Any], where: str, dim: int,
                  prebuilt: Predicate | None = None) -> Ellipsoid:
        center = _file_vector(fields["center"], f"{where}.center", dim)
        Q = fields["Q"]
        if len(Q) != dim:
            raise ScenarioError(f"expected {dim} rows (dim), got {len(Q)}", f"{where}.Q")
        for k, row in enumerate(Q):
            if len(row) != dim:
                raise ScenarioError(f"expected {dim} numbers (dim), got {len(row)}", f"{where}.Q[{k}]")
        try:
            return Ellipsoid(center, Q)
        except ValueError as exc:
            raise ScenarioError(f"{exc}", f"{where}.Q") from None


#: An ellipsoid's Q may differ from its transpose by this much (relative to its largest entry).
_SYMMETRY_TOL: float = 1e-12
#: An ellipsoid's Q with λ_min / λ_max at or below this is treated as singular (a flat set).
_DEFINITE_TOL: float = 1e-12

#: The predicate kinds by their key in scenario files (``ball: {...}``), in the order the
#: schema lists them.
PREDICATE_KINDS: dict[str, type[Predicate]] = {
    "ball": Ball,
    "box": Box,
    "halfspaces": Polytope,
    "ellipsoid": Ellipsoid,
}


#: A polytope whose largest inscribed ball has radius below this (relative to the set's own
#: scale max(1, |b - A p|) about its anchor p, see :func:`_anchored`) is treated as having
#: an empty interior.
_INTERIOR_TOL: float = 1e-9

#: Radius cap for the Chebyshev-centre LP, so that unbounded polytopes give a finite answer.
_CHEBYSHEV_CAP: float = 1.0

#: Singular values of A below this fraction of the largest are left out of the anchor
#: p = A⁺ b of :func:`_anchored`. A normal with a tiny component (1e-12) otherwise puts the
#: anchor ~1e12 away, at the apex of a nearly flat wedge, where the LP solver (which drops
#: matrix entries below 1e-9) saw no room and called a set with an interior empty.
_ANCHOR_RCOND: float = 1e-9


def _anchored(A: NDArray[np.float64], b: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                                        NDArray[np.float64], float]:
    """(p, b - A p, scale): the polytope seen from its anchor p = A⁺ b (least-norm solution of
    A p = b), and the scale max(1, |b - A p|) its Chebyshev radius is compared with.

    b - A p = (I - A A⁺) b does not change when the set is moved (b -> b + A c), so the
    interior test and the Chebyshev LP are translation-invariant: a box of half-width 5e-4
    about (1e6, 1e6) is judged as the same box about the origin, not against |b| = 1e6
    (exactly so unless A has singular values below :data:`_ANCHOR_RCOND` of its largest).
    """
    p, *_ = np.linalg.lstsq(A, b, rcond=_ANCHOR_RCOND)
    rest = b - A @ p
    return np.asarray(p, dtype=float), rest, max(1.0, float(np.max(np.abs(rest))))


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
    block-diagonal LP (each block about its own anchor and scaled by its own scale, see
    :func:`_anchored`, so that the blocks are alike to the solver): one solver call instead of one per polytope, which is what reading a
    scenario file with many polytopes costs (1.7 ms per call). The maximum of a separable sum
    is the sum of the blocks' maxima, so every block's part of the answer is its own
    Chebyshev centre. Raises ValueError as ``Polytope(A, b)`` would (then for the first
    polytope, in order, that is invalid).

    >>> [p.b for p in polytopes([([[1.0], [-1.0]], [1.0, 1.0]), ([[1.0, 0.0]], [2.0])])]
    [(1.0, 1.0), (2.0,)]
    """
    checked = [_checked_halfspaces(A, b) for A, b in pairs]
    lp = [k for k, (a, _) in enumerate(checked) if not _closed_form_chebyshev(a)]
    answers: dict[int, tuple[tuple[float, ...], float | None, float]] = {}
    if len(lp) > 1:
        answers = _chebyshev_many([checked[k] for k in lp], lp)
    out = []
    for k, (a, bb) in enumerate(checked):
        poly = object.__new__(Polytope)
        poly._set(a, bb, *(answers[k] if k in answers else _chebyshev(a, bb)))
        out.append(poly)
    return out


def _chebyshev_many(checked: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
                    keys: list[int]) -> dict[int, tuple[tuple[float, ...], float | None, float]]:
    """The LPs of :func:`_chebyshev` for many (A, b) as one block-diagonal LP.

    Returns {} when the stacked LP is not solved (one block infeasible): the caller then
    solves them one by one, which names the empty polytope.
    """
    from .lp import solve_lp

    rows, cols, vals, rhs, lower, upper, cost, starts = [], [], [], [], [], [], [], []
    start = row = 0
    scales = []
    anchors = []
    for a, bb in checked:
        m, n = a.shape
        p, rest, scale = _anchored(a, bb)
        block = np.hstack([a, np.linalg.norm(a, axis=1)[:, None]])
        r, c = np.nonzero(block)  # row by row, as the block-diagonal matrix holds them
        rows.append(r + row)
        cols.append(c + start)
        vals.append(block[r, c])
        rhs.append(rest / scale)
        anchors.append(p)
        lower += [-np.inf] * n + [0.0]
        upper += [np.inf] * n + [_CHEBYSHEV_CAP]
        cost += [0.0] * n + [-1.0]
        starts.append(start)
        scales.append(scale)
        start += n + 1
        row += m
    res = solve_lp(np.array(cost), (np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)),
                   np.concatenate(rhs), np.array(lower), np.array(upper))
    if not res.optimal or res.x is None:
        return {}
    out: dict[int, tuple[tuple[float, ...], float | None, float]] = {}
    for key, (a, _), s0, scale, p in zip(keys, checked, starts, scales, anchors, strict=True):
        n = a.shape[1]
        x = res.x[s0:s0 + n + 1] * scale
        out[key] = (tuple(float(v) for v in x[:n] + p), float(x[n]), scale)
    return out


def _closed_form_chebyshev(A: NDArray[np.float64]) -> bool:
    """Whether :func:`_chebyshev` answers ``A`` without an LP (at most n independent rows)."""
    m, n = A.shape
    return m <= n and int(np.linalg.matrix_rank(A)) == m


def _chebyshev(A: NDArray[np.float64],
               b: NDArray[np.float64]) -> tuple[tuple[float, ...], float | None, float]:
    """Solve max r s.t. a_i . c + r ||a_i|| <= b_i, 0 <= r <= cap · scale. None radius: empty.

    Returns (c, r, scale), solved about the anchor of :func:`_anchored` (c = p + c' with
    a_i . c' + r ||a_i|| <= (b - A p)_i), so that a set far from the origin is solved and
    judged like the same set at the origin.

    With at most n linearly independent rows (a half-plane, a wedge) the answer is closed
    form: such a polytope is never empty, and the cap is reached at the point where every
    constraint has room cap * ||a_i||, the least-norm solution of A c = b - cap ||a||.
    This keeps the common case free of an LP (and of importing scipy.optimize).
    """
    n = A.shape[1]
    norms = np.linalg.norm(A, axis=1)
    p, rest, scale = _anchored(A, b)
    if _closed_form_chebyshev(A):
        r = _CHEBYSHEV_CAP * scale
        c, *_ = np.linalg.lstsq(A, rest - r * norms, rcond=None)
        return tuple(float(v) for v in c + p), r, scale
    from .lp import solve_lp

    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    A_ub = np.hstack([A, norms[:, None]])
    res = solve_lp(cost, A_ub, rest, np.array([-np.inf] * n + [0.0]),
                   np.array([np.inf] * n + [_CHEBYSHEV_CAP * scale]))
    if not res.optimal or res.x is None:
        return tuple([0.0] * n), None, scale
    return tuple(float(v) for v in res.x[:n] + p), float(res.x[-1]), scale


#: 0 must lie at least this far inside the hull of the unit facet normals for
#: :func:`_is_bounded` to call a polytope bounded (the same margin the LP test uses for a
#: recession direction).
_BOUNDED_TOL: float = 1e-9


def _is_bounded(A: NDArray[np.float64]) -> bool:
    """{z | A z <= b} (non-empty) is bounded iff its recession cone {d | A d <= 0} is {0}.

    Equivalently (Gordan's alternative) the unit facet normals a_i / ||a_i|| positively span
    R^n, that is 0 lies in the interior of their convex hull; if 0 is at distance δ inside,
    then max_i a_i·d / ||a_i|| >= δ ||d|| for every d, so no direction recedes. With few
    facets (up to :data:`ENUMERATION_LIMIT` subsets of n - 1 rows) the cone's candidate
    extreme rays are enumerated (:func:`_has_recession_ray`, no qhull); otherwise one convex
    hull of the m normals (qhull, ~50 µs) decides, and the 2n LPs of :func:`_is_bounded_lp`
    remain for hulls qhull cannot build robustly (nearly flat sets of normals).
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
    if math.comb(m, n - 1) <= ENUMERATION_LIMIT:
        return not _has_recession_ray(normals)
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(normals)
    except QhullError:
        return _is_bounded_lp(A)
    # hull.equations: unit outward normal w and offset o with w·x + o <= 0 inside.
    return bool(np.all(hull.equations[:, -1] < -_BOUNDED_TOL))


#: Vertex and recession-ray enumeration (:func:`_enumerated_vertices`,
#: :func:`_has_recession_ray`) examine every n-subset (or (n-1)-subset) of the m facets; above
#: this many subsets qhull does the work instead. The sets of scenario files (a handful of
#: facets in 2-D or 3-D) stay far below it, so reading them needs neither qhull nor importing
#: scipy.spatial (with scipy.linalg and scipy.special about 0.3 s of CPU time).
ENUMERATION_LIMIT: int = 2000

#: A candidate vertex is kept when it violates no facet by more than this, relative
#: to the row's norm and the point's size: a point where n facets meet and the others hold.
_ENUMERATION_TOL: float = 1e-9

#: n facets whose unit normals span a parallelotope of smaller volume than this are taken as
#: dependent (they meet in no single point).
_SINGULAR_TOL: float = 1e-9

#: Rounding (decimal places) that merges the copies of a vertex where more than n facets meet.
_VERTEX_DECIMALS: int = 12


def _enumerated_vertices(A: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The vertices of the bounded polytope {z | A z <= b}, or None above
    :data:`ENUMERATION_LIMIT` subsets.

    A vertex of a polytope in R^n is a point where n facets with linearly independent normals
    meet and every other facet holds; each n-subset of rows with a non-singular matrix is
    solved (all at once) and the feasible solutions are kept, rounded as qhull's are.
    """
    m, n = A.shape
    if math.comb(m, n) > ENUMERATION_LIMIT:
        return None
    subsets = np.array(list(itertools.combinations(range(m), n)), dtype=np.intp)
    norms = np.linalg.norm(A, axis=1)
    M, rhs = A[subsets], b[subsets]
    # scale-free singularity test: the determinant of the unit-normal rows
    with np.errstate(divide="ignore", invalid="ignore"):  # a singular subset: det 0, dropped
        det = np.linalg.det(M / norms[subsets][:, :, None])
    regular = np.abs(det) > _SINGULAR_TOL
    points = np.linalg.solve(M[regular], rhs[regular][:, :, None])[:, :, 0]
    slack = (points @ A.T - b) / norms
    size = 1.0 + np.max(np.abs(points), axis=1)
    kept = np.unique(np.round(points[np.all(slack <= _ENUMERATION_TOL * size[:, None], axis=1)],
                              _VERTEX_DECIMALS), axis=0).astype(float)
    # a bounded polytope with an interior has at least n + 1 vertices; fewer is a numerical
    # failure of the enumeration, left to qhull
    return kept if kept.shape[0] > n else None


def _has_recession_ray(normals: NDArray[np.float64]) -> bool:
    """Whether the cone {d | U d <= 0} of the unit normals U (rank n) has a ray d != 0.

    The cone is pointed (rank n), so it is {0} unless it has an extreme ray, and an extreme
    ray is the null direction of n - 1 rows with linearly independent normals, along which
    (in one of its two senses) every other row holds. A ray that recedes within
    :data:`_BOUNDED_TOL` counts, as in :func:`_is_bounded`.
    """
    m, n = normals.shape
    subsets = np.array(list(itertools.combinations(range(m), n - 1)), dtype=np.intp)
    rows = normals[subsets]  # (k, n - 1, n)
    if n == 2:
        rays = np.stack([-rows[:, 0, 1], rows[:, 0, 0]], axis=1)
    elif n == 3:
        rays = np.cross(rows[:, 0], rows[:, 1])
    else:
        rays = np.linalg.svd(rows)[2][:, -1]  # the right singular vector of the zero value
    # (a subset of dependent rows gives no ray, or some direction of its null space: a
    # direction along which every row holds is a recession direction whichever it is)
    length = np.linalg.norm(rays, axis=1)
    rays = rays[length > _SINGULAR_TOL] / length[length > _SINGULAR_TOL, None]
    reach = rays @ normals.T  # (k, m)
    return bool(np.any(np.all(reach <= _BOUNDED_TOL, axis=1))
                or np.any(np.all(-reach <= _BOUNDED_TOL, axis=1)))


def _is_bounded_lp(A: NDArray[np.float64]) -> bool:
    """The LP form of :func:`_is_bounded`: no d in [-1, 1]^n with A d <= 0 and d_k != 0."""
    m, n = A.shape
    from .lp import solve_lp

    for k in range(n):
        for sign in (1.0, -1.0):
            cost = np.zeros(n)
            cost[k] = -sign
            res = solve_lp(cost, A, np.zeros(m), np.full(n, -1.0), np.full(n, 1.0))
            if res.optimal and -res.objective > _BOUNDED_TOL:
                return False
    return True
