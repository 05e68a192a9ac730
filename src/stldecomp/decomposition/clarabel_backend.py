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
The relations become the exact cone rows of the batched writers of :mod:`stldecomp.geometry`,
one block per relation kind and dimension (:func:`add_relations`).

If Clarabel still stalls, :func:`solve_clarabel` solves again with the objective written
with power cones, g_k <= (Π_i ν_k[i])^(1/n) and τ_k^(1/(n+1)) g_k^(n/(n+1)) >= 1 (i.e.
τ_k g_k^n >= 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..conic import ConicProgram
from ..geometry import AffBatch, add_boxes_in, add_points_in, add_points_in_boxes
from ..predicates import Predicate
from ..solvers import SolverResult
from .backends import SolverBackend
from .blocks import BlockSolution
from .problem import (
    BoxInSet,
    InterleavedBatches,
    PointInBox,
    PointInSet,
    PointsInBoxes,
    PointsInSets,
    Problem,
    Relation,
    RelationBatch,
    objective_scale,
    subtask_scales,
)

__all__ = ["BACKEND", "add_relations", "solve_clarabel", "solve_clarabel_blocks", "to_conic"]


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
    K, _n = nu.shape
    # ν >= 0 (problem.lower_bounds) is implied by the power cones below.
    tau = prog.variables(K)
    if K and split_objective:
        _add_split_objective(prog, problem, nu, tau)
    elif K:
        _add_soc_objective(prog, problem, nu, tau)
    add_relations(prog, problem.relations)
    return prog, tau


def _add_soc_objective(prog: ConicProgram, problem: Problem, nu: np.ndarray, tau: np.ndarray) -> None:
    """τ_k · Π ν_k >= 1 as a tree of rotated second-order cones (see the module docstring).

    The tree depends on n only (:func:`_cone_tree`); its inner nodes' variables m are
    allocated level by level, node by node, and all its cones written as one block."""
    K, n = nu.shape
    nodes, inner = _cone_tree(n)
    m = prog.variables(inner, K)
    # the K-vectors the nodes name: 0 is τ, 1..n the ν[:, i], n + 1 + j the j-th inner node
    vectors = np.concatenate([tau[None, :], nu.T, m])
    _add_rotated_cones(prog, nodes, vectors, K)
    prog.minimise(tau, 1.0 / objective_scale(problem))


def _cone_tree(n: int) -> tuple[list[tuple[int | None, int | None, int | None]], int]:
    """The nodes (x, y, m) of the tree over (τ, ν_1..ν_n) padded with ones to 2^L leaves, in
    the order written, as numbers of vectors (0 τ, 1..n ν, n + 1 + j the j-th inner node;
    None the constant 1, or no m at the root), and the number of inner nodes."""
    level: list[int | None] = list(range(n + 1))
    width = 1
    while width < len(level):
        width *= 2
    level += [None] * (width - len(level))
    nodes: list[tuple[int | None, int | None, int | None]] = []
    inner = 0
    while len(level) > 2:
        parents: list[int | None] = []
        for x, y in zip(level[0::2], level[1::2]):
            if x is None and y is None:
                parents.append(None)
                continue
            nodes.append((x, y, n + 1 + inner))
            parents.append(n + 1 + inner)
            inner += 1
        level = parents
    nodes.append((level[0], level[1], None))
    return nodes, inner


def _add_rotated_cones(prog: ConicProgram, nodes: Sequence[tuple[int | None, int | None, int | None]],
                       vectors: np.ndarray, K: int) -> None:
    """For every node (x, y, m), K cones m_k² <= x_k y_k (x, y >= 0) as (x + y, 2 m, x - y) in
    SOC, node after node in one block; x, y, m are rows of ``vectors`` (K columns each), None
    the constant 1."""
    picked: list[int] = []  # per term: its vector
    first: list[int] = []  # per term: its first row; its K rows are 3 (j K + k) + row
    coefs: list[float] = []
    const = [[0.0, 0.0, 0.0] for _ in nodes]
    for j, (x, y, m) in enumerate(nodes):
        for item, row, coef in ((x, 0, 1.0), (y, 0, 1.0), (m, 1, 2.0), (x, 2, 1.0), (y, 2, -1.0)):
            if item is None:
                const[j][row] += coef
            else:
                picked.append(item)
                first.append(3 * j * K + row)
                coefs.append(-coef)  # A = -M for the cone on M x + c
    rows = (np.asarray(first)[:, None] + np.arange(0, 3 * K, 3)[None, :]).reshape(-1)
    b = np.asarray(const).repeat(K, axis=0).reshape(-1)  # node j's (3,) for each of its K cones
    prog.add_block(rows, vectors[picked].reshape(-1), np.asarray(coefs).repeat(K), b, "soc",
                   (3,) * (len(nodes) * K), tag="objective")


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


def solve_clarabel_blocks(problem: Problem, previous: BlockSolution | None = None,
                          changed: np.ndarray | None = None, fixed: np.ndarray | None = None,
                          values: np.ndarray | None = None) -> tuple[SolverResult, BlockSolution]:
    """Solve with Clarabel, one batch of independent components at a time (:mod:`.blocks`).

    The same program and answer as :func:`solve_clarabel` (up to the solver's tolerance), for
    programs that split into many independent parts (the stages of :mod:`.twostage`). With
    ``previous`` (the answer of the same problem before relations were added) and
    ``changed`` (the problem's variables that the new relations touch), only the components
    that hold a changed variable are solved again. A batch that stalls is reported as such
    (no second formulation: the caller falls back to the coupled program, which has it).
    ``fixed`` (the problem's variables to hold) with ``values`` (the problem's variables)
    solves with those variables held at their values (:func:`.blocks.solve_in_blocks`).
    Returns the result and the batches' answer (to pass as ``previous``).
    """
    from .blocks import solve_in_blocks

    prog, tau = to_conic(problem)
    form = prog.standard_form()
    typical = np.zeros(form.num_vars)
    if problem.subtasks:
        typical[tau] = subtask_scales(problem)
    mask = None
    if previous is not None and changed is not None and previous.x.size == form.num_vars:
        mask = np.zeros(form.num_vars, dtype=bool)
        mask[np.asarray(changed, dtype=np.int64)] = True
    held = held_values = None
    if fixed is not None and values is not None:
        held = np.zeros(form.num_vars, dtype=bool)
        held[np.asarray(fixed, dtype=np.int64)] = True
        held_values = np.zeros(form.num_vars)
        held_values[: problem.num_vars] = values[: problem.num_vars]
    sol = solve_in_blocks(form, typical, previous=previous if mask is not None else None, changed=mask,
                          fixed=held, values=held_values)
    scale = objective_scale(problem) if problem.subtasks else 1.0
    result = SolverResult(status=sol.status, raw_status=sol.raw_status, x=sol.x[: problem.num_vars],
                          objective=sol.objective * scale, dual_objective=sol.dual_objective * scale,
                          iterations=sol.iterations, solve_time=sol.solve_time)
    return result, sol


BACKEND = SolverBackend("clarabel", "the conic program assembled directly for Clarabel (default)",
                        solve_clarabel)


# ---------------------------------------------------------------------------- relations
def add_relations(prog: ConicProgram, relations: Sequence[Relation | RelationBatch]) -> None:
    """Write the relations as exact cone rows, one batch per relation kind and dimension, in
    the order point in box, point in set, box in set (:mod:`stldecomp.geometry` writers).

    A :data:`~.problem.RelationBatch` joins its kind's batch as the relations it holds, in its
    place: the rows are those of its relations given one by one."""
    groups: dict[tuple[type, int], list[Relation | RelationBatch]] = {}
    for rel in _flat(relations):
        kind = _KIND.get(type(rel)) or _kind_of(rel)
        dim = rel.center.dim if kind is BoxInSet else rel.z.dim  # type: ignore[union-attr]
        group = groups.get((kind, dim))
        if group is None:
            groups[kind, dim] = [rel]
        else:
            group.append(rel)
    for (kind, _), rels in sorted(groups.items(), key=lambda item: _ORDER[item[0][0]]):
        if kind is PointInBox:
            z, center, size, fraction = _joined(rels, ("z", "center", "size"), "fraction")
            add_points_in_boxes(prog, z, center, size, fraction, tag="point in box")
        elif kind is PointInSet:
            (z,), preds, margin = _joined(rels, ("z",), "margin", with_preds=True)
            add_points_in(prog, preds, z, margin, tag="point in set")
        else:
            bis: list[BoxInSet] = rels  # type: ignore[assignment]
            add_boxes_in(prog, [r.pred for r in bis], [r.center for r in bis], [r.size for r in bis],
                         [r.margin for r in bis], tag="box in set")


def _flat(relations: Sequence[Relation | RelationBatch]) -> list[Relation | PointsInBoxes | PointsInSets]:
    """The relations with every :class:`~.problem.InterleavedBatches` as its batches (each
    kind's relations keep their order, which is all the rows of a kind depend on)."""
    out: list[Relation | PointsInBoxes | PointsInSets] = []
    for rel in relations:
        if isinstance(rel, InterleavedBatches):
            out.extend(rel.batches)
        else:
            out.append(rel)
    return out


def _joined(rels: Sequence[Relation | RelationBatch], fields: tuple[str, ...], number: str,
            with_preds: bool = False) -> Any:
    """The affine ``fields`` of a group's relations as one AffBatch each, its ``number`` field
    (fraction or margin) as one array, and with ``with_preds`` its predicates: runs of single
    relations batched (:meth:`AffBatch.of`), batches as they are, in order."""
    parts: list[list[AffBatch]] = [[] for _ in fields]
    numbers: list[np.ndarray] = []
    preds: list[Predicate] = []
    run: list[Any] = []

    def flush() -> None:
        if run:
            for part, name in zip(parts, fields):
                part.append(AffBatch.of([getattr(r, name) for r in run]))
            numbers.append(np.asarray([getattr(r, number) for r in run], dtype=float))
            if with_preds:
                preds.extend(r.pred for r in run)
            run.clear()

    for rel in rels:
        if isinstance(rel, (PointsInBoxes, PointsInSets)):
            flush()
            for part, name in zip(parts, fields):
                part.append(getattr(rel, name))
            numbers.append(getattr(rel, number))  # an array of floats already
            if with_preds:
                preds.extend(rel.preds)  # type: ignore[union-attr]
        else:
            run.append(rel)
    flush()
    joined = tuple(AffBatch.concat(part) for part in parts)
    value = np.asarray(numbers[0] if len(numbers) == 1 else np.concatenate(numbers), dtype=float)
    if with_preds:
        return joined, preds, value
    return (*joined, value)


#: The order in which relation kinds are written (stable within a kind and dimension).
_ORDER: dict[type, int] = {PointInBox: 0, PointInSet: 1, BoxInSet: 2}

#: The kind of each relation type: a batch is of the kind of the relations it holds.
_KIND: dict[type, type] = {PointInBox: PointInBox, PointsInBoxes: PointInBox, PointInSet: PointInSet,
                           PointsInSets: PointInSet, BoxInSet: BoxInSet}


def _kind_of(rel: Relation | RelationBatch) -> type:
    """The kind of a relation whose type is not in _KIND (a subclass of one that is)."""
    for cls, kind in _KIND.items():
        if isinstance(rel, cls):
            return kind
    raise TypeError(f"not a relation of eq. 12: {type(rel).__name__}")
