"""The default backend: the program assembled directly in Clarabel's conic form.

The objective Σ_k (Π_i ν_k[i])^-1 of eq. 12 is written with one epigraph variable τ_k per
box, τ_k >= (Π_i ν_k[i])^-1, i.e. τ_k · Π_i ν_k[i] >= 1: the geometric mean of the n + 1
numbers (τ_k, ν_k[1], ..., ν_k[n]) is at least 1. That is written with second-order cones
only, as a binary tree of rotated cones over the n + 1 numbers padded with ones to 2^L
leaves: every inner node m with children x, y has m² <= x y (the cone
||(2m, x - y)|| <= x + y, which also gives x, y >= 0), and the root has x y >= 1. Minimising
Σ τ_k gives eq. 12. Second-order cones are symmetric, and Clarabel converges on them in
about half the iterations it needs on one (n+2)-dimensional generalised power cone per box,
which stalls (InsufficientProgress) on many programs with witness constraints
(``docs/performance.md``).
The relations become the exact cone rows of :mod:`stldecomp.geometry`, added kind by kind
as stacked blocks (the same rows, vectorised over all relations of a kind).

If Clarabel still stalls, :func:`solve_clarabel` solves again with the objective written
with power cones, g_k <= (Π_i ν_k[i])^(1/n) and τ_k^(1/(n+1)) g_k^(n/(n+1)) >= 1 (i.e.
τ_k g_k^n >= 1).
"""

from __future__ import annotations

from collections.abc import Sequence
import numpy as np

from ..conic import ConicProgram
from ..geometry import Aff, add_box_in, add_le_aff, add_point_in, add_set_in_box
from ..predicates import Ball, Box, Polytope, Predicate
from ..solvers import SolverResult
from .backends import SolverBackend
from .problem import BoxInSet, PointInBox, PointInSet, Problem, SetInBox, objective_scale

__all__ = ["BACKEND", "solve_clarabel", "to_conic"]


def to_conic(problem: Problem, split_objective: bool = False) -> tuple[ConicProgram, np.ndarray]:
    """The conic program of ``problem``; returns it and the τ indices of the objective.

    ``split_objective`` writes τ_k >= (Π ν_k)^-1 with two smaller cones per box (see above).
    The objective is Σ τ_k divided by :func:`~.problem.objective_scale`, so that it is about
    1 and Clarabel's absolute tolerances mean relative accuracy; :func:`solve_clarabel`
    reports it unscaled.
    """
    prog = ConicProgram()
    prog.variables(problem.num_vars)
    nu = problem.nu_indices
    K, n = nu.shape
    # ν >= 0 (problem.lower_bounds) is implied by the power cones below.
    tau = prog.variables(K)
    if K and split_objective:
        _add_split_objective(prog, problem, nu, tau)
    elif K:
        _add_soc_objective(prog, problem, nu, tau)
    for rel in _add_batched(prog, problem.relations):
        if isinstance(rel, BoxInSet):
            add_box_in(prog, rel.pred, rel.center, rel.size, margin=rel.margin, tag=rel.tag)
        elif isinstance(rel, SetInBox):
            add_set_in_box(prog, rel.pred, rel.center, rel.size, tag=rel.tag)
        elif isinstance(rel, PointInSet):
            add_point_in(prog, rel.pred, rel.z, margin=rel.margin, tag=rel.tag)
        elif isinstance(rel, PointInBox):
            half = rel.size.scaled(0.5 * (1.0 - rel.fraction))
            add_le_aff(prog, rel.z + (-rel.center) + (-half), np.zeros(rel.z.dim), tag=rel.tag)
            add_le_aff(prog, -rel.z + rel.center + (-half), np.zeros(rel.z.dim), tag=rel.tag)
        else:  # pragma: no cover - exhaustive
            raise TypeError(type(rel).__name__)
    return prog, tau


def _add_soc_objective(prog: ConicProgram, problem: Problem, nu: np.ndarray, tau: np.ndarray) -> None:
    """τ_k · Π ν_k >= 1 as a tree of rotated second-order cones (see the module docstring)."""
    K, n = nu.shape
    level: list[np.ndarray | None] = [tau, *(nu[:, i] for i in range(n))]  # None: the constant 1
    width = 1
    while width < len(level):
        width *= 2
    level += [None] * (width - len(level))
    while len(level) > 2:
        parents: list[np.ndarray | None] = []
        for x, y in zip(level[0::2], level[1::2]):
            if x is None and y is None:
                parents.append(None)
                continue
            m = prog.variables(K)
            _add_rotated_cones(prog, x, y, m, K)
            parents.append(m)
        level = parents
    _add_rotated_cones(prog, level[0], level[1], None, K)
    prog.minimise(tau, 1.0 / objective_scale(problem))


def _add_rotated_cones(prog: ConicProgram, x: np.ndarray | None, y: np.ndarray | None,
                       m: np.ndarray | None, K: int) -> None:
    """K cones m_k² <= x_k y_k (x, y >= 0) as (x + y, 2 m, x - y) in SOC; None is the constant 1."""
    rows, cols, vals = [], [], []
    const = np.zeros((K, 3))
    base = np.arange(K) * 3
    for item, row, coef in ((x, 0, 1.0), (y, 0, 1.0), (m, 1, 2.0), (x, 2, 1.0), (y, 2, -1.0)):
        if item is None:
            const[:, row] += coef
        else:
            rows.append(base + row)
            cols.append(item)
            vals.append(np.full(K, coef))
    prog.add_soc(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), const.reshape(-1), 3,
                 tag="objective")


def _add_split_objective(prog: ConicProgram, problem: Problem, nu: np.ndarray, tau: np.ndarray) -> None:
    """τ_k >= (Π ν_k)^-1 as g_k <= (Π ν_k)^(1/n) and τ_k^(1/(n+1)) g_k^(n/(n+1)) >= 1."""
    K, n = nu.shape
    if n == 1:
        g = nu[:, 0]
    else:
        g = prog.variables(K)
        cols = np.hstack([nu, g[:, None]]).reshape(-1)
        prog.add_power(np.arange(K * (n + 1)), cols, 1.0, np.zeros(K * (n + 1)),
                       tuple([1.0 / n] * n), K, tag="objective")
    const = np.zeros((K, 3))
    const[:, 2] = 1.0
    rows = (np.arange(K)[:, None] * 3 + np.arange(2)[None, :]).reshape(-1)
    prog.add_power(rows, np.stack([tau, g], axis=1).reshape(-1), 1.0, const.reshape(-1),
                   (1.0 / (n + 1), n / (n + 1)), K, tag="objective")
    prog.minimise(tau, 1.0 / objective_scale(problem))


def solve_clarabel(problem: Problem) -> SolverResult:
    """Solve with Clarabel: the values of the problem's variables and the certificate.

    If Clarabel stalls (:attr:`~stldecomp.solvers.SolverStatus.stalled`: neither an answer
    nor a certificate of infeasibility), the program is solved once more with the objective
    written with power cones; iterations and solve time are then those of both solves.
    """
    prog, _ = to_conic(problem)
    sol = prog.solve()
    iterations, seconds = sol.iterations, sol.solve_time
    if sol.status.stalled and problem.subtasks:
        prog, _ = to_conic(problem, split_objective=True)
        sol = prog.solve()
        iterations, seconds = iterations + sol.iterations, seconds + sol.solve_time
    scale = objective_scale(problem) if problem.subtasks else 1.0
    return SolverResult(status=sol.status, raw_status=sol.raw_status, x=sol.x[: problem.num_vars],
                        objective=sol.objective * scale, dual_objective=sol.dual_objective * scale,
                        iterations=iterations, solve_time=seconds)


BACKEND = SolverBackend("clarabel", "the conic program assembled directly for Clarabel (default)",
                        solve_clarabel)


# ----------------------------------------------------------------------------- batching
# The relations of a large program are mostly of a few kinds (a witness point in a sub-task
# box, a kept set at a witness, a path's boxes in its set). Adding them one by one costs tens
# of microseconds of numpy overhead each; here every kind is stacked into arrays and added as
# one block, with exactly the rows the per-relation functions of :mod:`stldecomp.geometry`
# write (same coefficients, zeros dropped).


def _stack(affs: Sequence[Aff]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Affine vectors of one dimension n as padded arrays cols, vals (R, n, K) and const (R, n)."""
    n = affs[0].dim
    width = max(a.cols.shape[1] for a in affs)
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
    return cols, vals, const


def _same_or_stacked(arrays: list[np.ndarray]) -> np.ndarray:
    """The arrays stacked, or the one array when all are the same object (broadcast later).

    Witness relations share their coefficient and constant arrays; not copying them one by
    one saves most of the stacking time on large programs."""
    first = arrays[0]
    if all(a is first for a in arrays):
        return first
    return np.array(arrays)


def _add_rows_le(prog: ConicProgram, cols: np.ndarray, vals: np.ndarray, rhs: np.ndarray, tag: str) -> None:
    """Rows sum_t vals[m, t] x[cols[m, t]] <= rhs[m] (cols, vals of shape (M, T))."""
    M = rhs.size
    cols = cols.reshape(M, -1)
    vals = vals.reshape(M, -1)
    rows = np.broadcast_to(np.arange(M)[:, None], cols.shape)
    keep = vals != 0.0
    prog.add_le(rows[keep], cols[keep], vals[keep], rhs, tag=tag)


def _halfspace_rows(preds: Sequence[Predicate]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All rows (A, b) of the predicates stacked, with the index of the predicate of each row."""
    cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    A_parts, b_parts, owner = [], [], []
    for r, pred in enumerate(preds):
        key = id(pred)
        if key not in cache:
            cache[key] = pred.halfspaces()  # type: ignore[attr-defined]
        A, b = cache[key]
        A_parts.append(A)
        b_parts.append(b)
        owner.append(np.full(len(b), r))
    return np.vstack(A_parts), np.concatenate(b_parts), np.concatenate(owner)


def _times_rows(A: np.ndarray, owner: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Terms of the rows A_m · z_owner(m): cols and vals of shape (M, n * K)."""
    M = A.shape[0]
    return cols[owner].reshape(M, -1), (A[:, :, None] * vals[owner]).reshape(M, -1)


def _point_in_box_rows(prog: ConicProgram, rels: Sequence[PointInBox]) -> None:
    """|z - c| <= (1 - fraction) S / 2 as z - c - h <= 0 and -z + c - h <= 0 (h = (1-f) S/2)."""
    zc, zv, zk = _stack([r.z for r in rels])
    cc, cv, ck = _stack([r.center for r in rels])
    sc, sv, sk = _stack([r.size for r in rels])
    f = np.asarray([0.5 * (1.0 - r.fraction) for r in rels])[:, None]
    cols = np.concatenate([zc, cc, sc], axis=2)
    for sign in (1.0, -1.0):
        vals = np.concatenate([sign * zv, -sign * cv, -f[:, :, None] * sv], axis=2)
        const = sign * zk - sign * ck - f * sk
        _add_rows_le(prog, cols, vals, -const.reshape(-1), "point in box")


def _point_in_set_rows(prog: ConicProgram, rels: Sequence[PointInSet]) -> None:
    """h(z) >= δ: A z <= b - δ for polyhedra, (r - δ, z - c) in SOC for balls."""
    poly = [r for r in rels if not isinstance(r.pred, Ball)]
    balls = [r for r in rels if isinstance(r.pred, Ball)]
    if poly:
        zc, zv, zk = _stack([r.z for r in poly])
        A, b, owner = _halfspace_rows([r.pred for r in poly])
        margin = np.asarray([r.margin for r in poly])
        cols, vals = _times_rows(A, owner, zc, zv)
        _add_rows_le(prog, cols, vals, b - np.einsum("mi,mi->m", A, zk[owner]) - margin[owner], "point in set")
    if balls:
        centers, radii, margins = _ball_params(balls)
        _ball_socs(prog, [r.z for r in balls], centers, radii, margins, "point in ball")


def _ball_socs(prog: ConicProgram, zs: Sequence[Aff], centers: np.ndarray, radii: np.ndarray,
               margins: np.ndarray, tag: str) -> None:
    """(r - δ, z - c) in SOC for every z (centres (R, n), radii and margins (R,))."""
    zc, zv, zk = _stack(zs)
    R, n, K = zc.shape
    const = np.concatenate([(radii - margins)[:, None], zk - centers], axis=1)
    rows = (np.arange(R)[:, None, None] * (n + 1) + 1 + np.arange(n)[None, :, None]) + np.zeros((1, 1, K), np.int64)
    keep = zv != 0.0
    prog.add_soc(rows[keep], zc[keep], zv[keep], const.reshape(-1), n + 1, tag=tag)


def _ball_params(rels: Sequence[BoxInSet | PointInSet]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    centers = np.stack([np.asarray(r.pred.center) for r in rels])  # type: ignore[union-attr]
    radii = np.asarray([r.pred.radius for r in rels])  # type: ignore[union-attr]
    return centers, radii, np.asarray([r.margin for r in rels], dtype=float)


def _box_in_set_rows(prog: ConicProgram, rels: Sequence[BoxInSet]) -> None:
    """H(P, S) ⊆ {h >= δ} exactly, as :func:`~stldecomp.geometry.add_box_in` writes it."""
    poly = [r for r in rels if not isinstance(r.pred, Ball)]
    balls = [r for r in rels if isinstance(r.pred, Ball)]
    if poly:
        pc, pv, pk = _stack([r.center for r in poly])
        sc, sv, sk = _stack([r.size for r in poly])
        A, b, owner = _halfspace_rows([r.pred for r in poly])
        margin = np.asarray([r.margin for r in poly])
        c1, v1 = _times_rows(A, owner, pc, pv)
        half = np.abs(A) / 2.0
        c2, v2 = _times_rows(half, owner, sc, sv)
        rhs = (b - np.einsum("mi,mi->m", A, pk[owner]) - np.einsum("mi,mi->m", half, sk[owner])
               - margin[owner])
        _add_rows_le(prog, np.hstack([c1, c2]), np.hstack([v1, v2]), rhs, "box in set")
    if balls:
        # w >= |P - c| (2n rows), then (r - δ, w + S/2) in SOC: the farthest vertex in the ball.
        R, n = len(balls), balls[0].center.dim
        w = prog.variables(R, n)
        pc, pv, pk = _stack([r.center for r in balls])
        centers, radii, margins = _ball_params(balls)
        for sign in (1.0, -1.0):  # sign (P - c) - w <= 0
            cols = np.concatenate([pc, w[:, :, None]], axis=2)
            vals = np.concatenate([sign * pv, -np.ones((R, n, 1))], axis=2)
            _add_rows_le(prog, cols, vals, (sign * (centers - pk)).reshape(-1), "box in ball")
        tips = [Aff.var(w[k]) + rel.size.scaled(0.5) for k, rel in enumerate(balls)]
        _ball_socs(prog, tips, np.zeros((R, n)), radii, margins, "box in ball")


def _add_batched(prog: ConicProgram, relations: Sequence[object]) -> list[object]:
    """Add the relations that have a batched form; return the others, in order."""
    groups: dict[str, list] = {"pib": [], "pis": [], "bis": []}
    rest: list[object] = []
    for rel in relations:
        if isinstance(rel, PointInBox):
            groups["pib"].append(rel)
        elif isinstance(rel, PointInSet) and isinstance(rel.pred, (Ball, Box, Polytope)):
            groups["pis"].append(rel)
        elif isinstance(rel, BoxInSet) and isinstance(rel.pred, (Ball, Box, Polytope)):
            groups["bis"].append(rel)
        else:
            rest.append(rel)
    by_dim = lambda rels, attr: _by_dim(rels, attr)  # noqa: E731
    for part in by_dim(groups["pib"], "z"):
        _point_in_box_rows(prog, part)
    for part in by_dim(groups["pis"], "z"):
        _point_in_set_rows(prog, part)
    for part in by_dim(groups["bis"], "center"):
        _box_in_set_rows(prog, part)
    return rest


def _by_dim(rels: Sequence, attr: str) -> list[list]:
    parts: dict[int, list] = {}
    for rel in rels:
        parts.setdefault(getattr(rel, attr).dim, []).append(rel)
    return list(parts.values())
