"""A small builder of conic programs solved directly by Clarabel.

The programs of this package (eq. 12 with its conflict constraints, the largest inscribed box
of Remark 4, set intersection tests) are assembled here row block by row block, vectorised
with numpy, and handed to Clarabel in its standard form

    minimise q^T x   subject to   A x + s = b,  s in K

without a modelling layer in between: building the problem this way costs microseconds per
row where building it from scalar expressions costs milliseconds (see ``docs/performance.md``).

Constraints are added as affine expressions ``M x + c`` given by COO triplets with block-local
row numbers: :meth:`ConicProgram.add_le` for ``M x <= d``, :meth:`ConicProgram.add_eq` for
``M x = d``, :meth:`ConicProgram.add_soc` for ``(M x + c) in SOC`` and
:meth:`ConicProgram.add_power` for Clarabel's generalised power cone.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .solvers import SolverStatus

__all__ = ["ITERATIVE_REFINEMENT", "KKT_SOLVER", "NUMPY_CSC_MAX_NNZ", "SOLVER_TOL", "Cone", "ConicProgram", "ConicSolution", "CscMatrix",
           "StandardForm", "solve_standard_form"]

#: Clarabel's feasibility and gap tolerances as used here (its defaults are 1e-8).
SOLVER_TOL: float = 1e-8

#: Clarabel's KKT factorisation (``direct_solve_method``), set rather than left to ``auto``:
#: ``auto`` switches to faer for large systems, and on the programs of eq. 12 faer was slower
#: (3,000 agents 3-D: 65.8 s against 21.6 s in total; 10,000 agents 2-D: 37 s against 29 s
#: of solve) and never faster (1,000 agents: equal within 5 %). ``python -m benchmarks.kkt``
#: measures the methods in turns; docs/performance.md has the numbers.
KKT_SOLVER: str = "qdldl"

#: Clarabel's iterative refinement of every KKT solve (its default: on). Off here: on the
#: programs of eq. 12 it cost about a third of Clarabel's time (paper example 2.4 -> 1.55 ms,
#: 100 agents 3-D 172 -> 116 ms, 1,000 agents 2-D 1.60 -> 1.20 s, measured in turns) with the
#: same iterations up to 100 agents (18 instead of 20 at 1,000) and objectives within 1e-7
#: relative; the answer is not trusted on the solver's word anyway (the exact check, the shrink
#: of Prop. 3 and :func:`stldecomp.verify`).
#: ``benchmarks/refinement.py`` compares both settings on generated cases (results JSON).
ITERATIVE_REFINEMENT: bool = False


@dataclass
class _Block:
    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    vals: NDArray[np.float64]
    b: NDArray[np.float64]
    cone: str  # "zero", "nonneg", "soc", "power"
    dims: tuple[int, ...]  # cone dimensions for soc/power, one per cone
    alpha: tuple[float, ...] = ()
    tag: str = ""


#: Programs with at most this many nonzeros are put into compressed-column form by numpy
#: alone (:class:`CscMatrix`), larger ones by scipy.sparse: importing scipy.sparse costs
#: 0.1-0.3 s, more than a small program's whole solve (``stldecomp check`` on the paper
#: example), while its conversion is O(nnz) and 4x faster than numpy's sort beyond ~1e5.
NUMPY_CSC_MAX_NNZ: int = 50_000


@dataclass(frozen=True)
class CscMatrix:
    """A sparse matrix in compressed-column form, as Clarabel reads it (no scipy needed).

    Duplicates summed and row indices sorted per column, like ``scipy.sparse.csc_matrix``
    after ``sum_duplicates`` (Clarabel checks ``has_canonical_format``).
    """

    shape: tuple[int, int]
    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    data: NDArray[np.float64]
    has_canonical_format: bool = True
    has_sorted_indices: bool = True

    @property
    def nnz(self) -> int:
        return int(self.data.size)

    @staticmethod
    def from_coo(rows: NDArray[np.int64], cols: NDArray[np.int64], vals: NDArray[np.float64],
                 shape: tuple[int, int]) -> CscMatrix:
        """The matrix with entries vals at (rows, cols), duplicates added (in the order given).

        The entries are put in column-major order by the key col * m + row, stably: with the
        entry's position packed into the low bits of its key (when it fits into 63 bits),
        one sort of plain integers, about twice as fast as a stable argsort of the keys."""
        m, n = shape
        m = max(m, 1)
        key = np.asarray(cols, dtype=np.int64) * m + rows
        count = key.size
        bits = count.bit_length()
        if m * n < 2 ** (62 - bits):
            packed = (key << bits) | np.arange(count)
            packed.sort()
            order = packed & ((1 << bits) - 1)
            key = packed >> bits
        else:
            order = np.argsort(key, kind="stable")
            key = key[order]
        vals = vals[order]
        if count > 1:
            first = np.empty(count, dtype=bool)
            first[0] = True
            np.not_equal(key[1:], key[:-1], out=first[1:])
            if not first.all():  # duplicates: summed in their order (what reduceat does)
                starts = np.flatnonzero(first)
                vals, key = np.add.reduceat(vals, starts), key[starts]
        indptr = key.searchsorted(np.arange(0, (n + 1) * m, m)).astype(np.int64, copy=False)
        return CscMatrix(shape, indptr, key % m, vals)

    def toarray(self) -> NDArray[np.float64]:
        out = np.zeros(self.shape)
        cols = np.repeat(np.arange(self.shape[1]), np.diff(self.indptr))
        out[self.indices, cols] = self.data
        return out


def _csc(rows: NDArray[np.int64], cols: NDArray[np.int64], vals: NDArray[np.float64],
         shape: tuple[int, int]) -> Any:
    """(rows, cols, vals) in compressed-column form; numpy below NUMPY_CSC_MAX_NNZ, else scipy."""
    if vals.size <= NUMPY_CSC_MAX_NNZ:
        return CscMatrix.from_coo(rows, cols, vals, shape)
    import scipy.sparse as sp

    return sp.csc_matrix((vals, (rows, cols)), shape=shape)


@dataclass(frozen=True)
class ConicSolution:
    """What Clarabel returned: status, primal point, objective and its certificate."""

    status: SolverStatus
    x: NDArray[np.float64]
    objective: float
    dual_objective: float
    iterations: int
    solve_time: float
    build_time: float
    #: Clarabel's dual point z, read when :attr:`z` is asked for: reading it (a list made
    #: from Clarabel's vector, then an array) costs more than the rest of a small program's
    #: reading back, and nothing in the package reads it on the way of a decomposition.
    dual: Callable[[], Any] = field(repr=False)
    raw_status: str = ""

    @property
    def z(self) -> NDArray[np.float64]:
        """The dual point (Clarabel's z, one entry per row of A)."""
        return np.asarray(self.dual(), dtype=float)

    @property
    def solved(self) -> bool:
        return self.status.solved

    @property
    def duality_gap(self) -> float:
        """|primal - dual objective| relative to max(1, |primal|)."""
        return abs(self.objective - self.dual_objective) / max(1.0, abs(self.objective))


@dataclass(frozen=True)
class Cone:
    """One cone of the standard form: ``kind`` zero, nonneg, soc or power, its dimension and,
    for a power cone, the exponents α."""

    kind: str
    dim: int
    alpha: tuple[float, ...] = ()


@dataclass(frozen=True)
class StandardForm:
    """minimise q^T x subject to A x + s = b, s in K = cones[0] x cones[1] x ... (Clarabel's form).

    ``blocks`` names the rows of A block by block as (first row, end row, tag), for tests and
    diagnostics.
    """

    q: NDArray[np.float64]
    A: Any  # (m, n) compressed columns: scipy.sparse.csc_matrix or CscMatrix (small programs)
    b: NDArray[np.float64]
    cones: tuple[Cone, ...]
    blocks: tuple[tuple[int, int, str], ...] = field(repr=False, default=())

    @property
    def num_vars(self) -> int:
        return int(self.q.size)


class ConicProgram:
    """Accumulates variables, a linear objective and conic constraints; solves with Clarabel."""

    def __init__(self) -> None:
        self.n = 0
        self._blocks: list[_Block] = []
        self._q: list[tuple[NDArray[np.int64], NDArray[np.float64]]] = []
        self._t0 = time.perf_counter()

    # ------------------------------------------------------------------ variables
    def variables(self, *shape: int) -> NDArray[np.int64]:
        """Allocate ``prod(shape)`` new variables and return their indices in that shape."""
        count = math.prod(shape)
        idx = np.arange(self.n, self.n + count, dtype=np.int64).reshape(shape)
        self.n += count
        return idx

    def minimise(self, cols: ArrayLike, vals: ArrayLike) -> None:
        """Add ``sum(vals * x[cols])`` to the objective."""
        c = np.asarray(cols, dtype=np.int64).reshape(-1)
        v = np.asarray(vals, dtype=float)
        v = np.full(c.shape, v) if v.ndim == 0 else np.broadcast_to(v, c.shape).copy()
        self._q.append((c, v))

    # ---------------------------------------------------------------- constraints
    def add_le(self, rows: ArrayLike, cols: ArrayLike, vals: ArrayLike, d: ArrayLike, tag: str = "") -> int:
        """Add ``M x <= d`` (M from COO triplets with rows 0..len(d)-1).

        Every ``add_*`` method returns the number of the block it added."""
        return self._add(rows, cols, vals, d, "nonneg", (), sign=1.0, tag=tag)

    def add_eq(self, rows: ArrayLike, cols: ArrayLike, vals: ArrayLike, d: ArrayLike, tag: str = "") -> int:
        """Add ``M x = d``."""
        return self._add(rows, cols, vals, d, "zero", (), sign=1.0, tag=tag)

    def add_soc(
        self, rows: ArrayLike, cols: ArrayLike, vals: ArrayLike, c: ArrayLike, dim: int, tag: str = ""
    ) -> int:
        """Add ``M x + c`` in a product of second-order cones of dimension ``dim`` each.

        Each consecutive group of ``dim`` rows (u_0, u_1..) must satisfy u_0 >= ||u_1..||_2.
        """
        c = np.asarray(c, dtype=float).reshape(-1)
        if c.size % dim:
            raise ValueError("SOC rows must be a multiple of the cone dimension")
        return self._add(rows, cols, vals, c, "soc", (dim,) * (c.size // dim), sign=-1.0, tag=tag)

    def add_power(
        self,
        rows: ArrayLike,
        cols: ArrayLike,
        vals: ArrayLike,
        c: ArrayLike,
        alpha: tuple[float, ...],
        count: int,
        tag: str = "",
    ) -> int:
        """Add ``count`` generalised power cones: for u = M x + c in groups of len(alpha)+1,
        prod_k u_k^alpha_k >= |u_last| with u_k >= 0 (Clarabel's GenPowerConeT, dim2 = 1)."""
        dim = len(alpha) + 1
        return self._add(rows, cols, vals, c, "power", (dim,) * count, sign=-1.0, alpha=alpha, tag=tag)

    def _add(
        self,
        rows: ArrayLike,
        cols: ArrayLike,
        vals: ArrayLike,
        rhs: ArrayLike,
        cone: str,
        dims: tuple[int, ...],
        sign: float,
        alpha: tuple[float, ...] = (),
        tag: str = "",
    ) -> int:
        r = np.asarray(rows, dtype=np.int64).reshape(-1)
        c = np.asarray(cols, dtype=np.int64).reshape(-1)
        v = np.asarray(vals, dtype=float)
        if v.shape != r.shape:  # a scalar (or a broadcastable array) for every entry
            v = np.broadcast_to(v, r.shape)
        v = v.reshape(-1) * sign
        b = np.asarray(rhs, dtype=float).reshape(-1)
        if not (r.shape == c.shape == v.shape):
            raise ValueError("rows, cols and vals must have one shape")
        if r.size and (r.max() >= b.size or r.min() < 0):
            raise ValueError("row index out of range of the right-hand side")
        return self.add_block(r, c, v, b, cone, dims, alpha, tag)

    def add_block(self, rows: NDArray[np.int64], cols: NDArray[np.int64], vals: NDArray[np.float64],
                  b: NDArray[np.float64], cone: str, dims: tuple[int, ...] = (), alpha: tuple[float, ...] = (),
                  tag: str = "") -> int:
        """Add rows ``A x + s = b``, s in the cone, as they are stored: ``rows``, ``cols``
        (int64, 1-D, rows block-local in 0..len(b)-1) and ``vals`` (float, 1-D) are the entries
        of A itself, i.e. already negated for a cone on ``M x + c`` (A = -M, b = c).

        Nothing is converted or checked: this is for the batched writers of
        :mod:`stldecomp.geometry` and of the objective, which make their index arrays by
        construction (their programs are compared row for row with the one-relation-at-a-time
        writers in the tests); the ``add_*`` methods above check what they are given.
        """
        self._blocks.append(_Block(rows, cols, vals, b, cone, dims, alpha, tag))
        return len(self._blocks) - 1

    @property
    def num_rows(self) -> int:
        return sum(block.b.size for block in self._blocks)

    # ---------------------------------------------------------------------- solve
    def standard_form(self) -> StandardForm:
        """The program in Clarabel's standard form: blocks ordered zero, nonneg, soc, power
        (stable within a kind), adjacent linear blocks of one kind merged into one cone."""
        order = {"zero": 0, "nonneg": 1, "soc": 2, "power": 3}
        blocks = sorted(self._blocks, key=lambda blk: order[blk.cone])  # stable within a kind
        cones: list[Cone] = []
        tags: list[tuple[int, int, str]] = []
        starts: list[int] = []  # the first row of each block
        offset = 0
        linear, linear_dim = "", 0  # the linear cone being merged (kind, dimension so far)
        for blk in blocks:
            m = blk.b.size
            starts.append(offset)
            tags.append((offset, offset + m, blk.tag))
            offset += m
            if blk.cone in ("zero", "nonneg"):
                if m == 0:
                    continue
                if blk.cone == linear:
                    linear_dim += m
                    continue
                if linear:
                    cones.append(Cone(linear, linear_dim))
                linear, linear_dim = blk.cone, m
                continue
            if linear:
                cones.append(Cone(linear, linear_dim))
                linear = ""
            dims = blk.dims
            if dims and dims.count(dims[0]) == len(dims):  # one dimension: one Cone object
                cones.extend([Cone(blk.cone, dims[0], blk.alpha)] * len(dims))
            else:
                shared: dict[int, Cone] = {}  # a block's cones mostly share one dimension
                cones.extend(shared.get(d) or shared.setdefault(d, Cone(blk.cone, d, blk.alpha)) for d in dims)
        if linear:
            cones.append(Cone(linear, linear_dim))
        if blocks:
            rows = np.concatenate([blk.rows for blk in blocks])
            rows += np.asarray(starts, dtype=np.int64).repeat([blk.rows.size for blk in blocks])
            A = _csc(rows, np.concatenate([blk.cols for blk in blocks]), np.concatenate([blk.vals for blk in blocks]),
                     (offset, self.n))
            b = np.concatenate([blk.b for blk in blocks])
        else:
            A = _csc(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), (0, self.n))
            b = np.zeros(0)
        if len(self._q) == 1:
            cols, vals = self._q[0]
        else:
            cols = np.concatenate([c for c, _ in self._q]) if self._q else np.zeros(0, np.int64)
            vals = np.concatenate([v for _, v in self._q]) if self._q else np.zeros(0)
        # the terms added in order into zeros, as np.add.at would (bincount is one pass)
        q = np.bincount(cols, weights=vals, minlength=self.n).astype(float, copy=False)
        return StandardForm(q, A, b, tuple(cones), tuple(tags))

    def solve(self, max_iter: int = 200, tol: float = SOLVER_TOL, time_limit: float = float("inf")) -> ConicSolution:
        """Assemble the standard form and run Clarabel on it (:func:`solve_standard_form`)."""
        form = self.standard_form()
        build_time = time.perf_counter() - self._t0
        return solve_standard_form(form, max_iter, tol, time_limit, build_time=build_time)


def solve_standard_form(
    form: StandardForm,
    max_iter: int = 200,
    tol: float = SOLVER_TOL,
    time_limit: float = float("inf"),
    build_time: float = 0.0,
    kkt: str | None = None,
) -> ConicSolution:
    """Run Clarabel on a standard form (the only place this package calls Clarabel).

    ``kkt`` is Clarabel's ``direct_solve_method`` (default :data:`KKT_SOLVER`).
    """
    import clarabel

    cones = _clarabel_cones(clarabel, form.cones)
    n = form.num_vars
    A, q, b = form.A, form.q, form.b
    P: Any
    if isinstance(A, CscMatrix):  # a small program (NUMPY_CSC_MAX_NNZ): handed over as lists
        P, A, q, b = _ListCsc((n, n), [0] * (n + 1), [], []), _as_lists(A), q.tolist(), b.tolist()
    else:
        P = CscMatrix((n, n), np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_iter = max_iter
    settings.tol_feas = tol
    settings.tol_gap_abs = tol
    settings.tol_gap_rel = tol
    if np.isfinite(time_limit):
        settings.time_limit = time_limit
    settings.direct_solve_method = KKT_SOLVER if kkt is None else kkt
    settings.iterative_refinement_enable = ITERATIVE_REFINEMENT
    try:
        solution = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # noqa: BLE001 - Clarabel's Rust panics (pyo3 PanicException)
        # e.g. "assertion failed: ζ > T::zero()" on badly scaled data: a failed solve.
        nan = np.full(n, np.nan)
        return ConicSolution(
            status=SolverStatus.NUMERICAL_ERROR, x=nan, objective=float("nan"),
            dual_objective=float("nan"), iterations=0, solve_time=0.0, build_time=build_time,
            dual=lambda: np.full(len(form.b), np.nan), raw_status=f"panic: {' '.join(str(exc).split())[:120]}",
        )
    raw = str(solution.status)
    return ConicSolution(
        status=SolverStatus.from_clarabel(raw),
        x=np.asarray(solution.x, dtype=float),
        objective=float(solution.obj_val),
        dual_objective=float(solution.obj_val_dual),
        iterations=int(solution.iterations),
        solve_time=float(solution.solve_time),
        build_time=build_time,
        dual=lambda: solution.z,
        raw_status=raw,
    )


@dataclass(frozen=True)
class _ListCsc:
    """A :class:`CscMatrix` with its arrays as lists, as Clarabel's Python interface reads
    them fastest: it reads every entry of a sequence as a Python object, which from a numpy
    array is a new numpy scalar per entry. On the paper example, lists cut Clarabel's set-up
    from 0.42 to 0.36 ms with the same bits of the answer; at 1,000 agents (scipy's matrix,
    beyond NUMPY_CSC_MAX_NNZ) no difference was measured, and lists of every nonzero would
    cost memory, so large programs go as arrays."""

    shape: tuple[int, int]
    indptr: list[int]
    indices: list[int]
    data: list[float]
    has_canonical_format: bool = True
    has_sorted_indices: bool = True


def _as_lists(m: CscMatrix) -> _ListCsc:
    return _ListCsc(m.shape, m.indptr.tolist(), m.indices.tolist(), m.data.tolist())


def _clarabel_cones(clarabel: Any, cones: Sequence[Cone]) -> list[Any]:
    """One Clarabel object per distinct cone (a frozen value), repeated for each of its cones.

    :meth:`ConicProgram.standard_form` gives the cones of one block as one object: each run
    of one object is converted once (the paper example's 55 cones are three runs)."""
    made: dict[Cone, Any] = {}
    out: list[Any] = []
    previous, obj = None, None
    for cone in cones:
        if cone is not previous:
            previous, obj = cone, made.get(cone)
            if obj is None:
                obj = made[cone] = _clarabel_cone(clarabel, cone)
        out.append(obj)
    return out


def _clarabel_cone(clarabel: Any, cone: Cone) -> Any:
    if cone.kind == "zero":
        return clarabel.ZeroConeT(cone.dim)
    if cone.kind == "nonneg":
        return clarabel.NonnegativeConeT(cone.dim)
    if cone.kind == "soc":
        return clarabel.SecondOrderConeT(cone.dim)
    return clarabel.GenPowerConeT(list(cone.alpha), 1)
