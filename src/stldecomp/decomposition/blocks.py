"""Independent blocks of a conic program, solved one batch at a time (issue 15, item 2).

A program whose constraints split the variables into groups that share no cone is a product
of independent programs: its optimum is the sum of theirs, and its point the union of their
points. The two-stage solve of :mod:`.twostage` builds such programs (eq. 12 alone is
separable per decomposed task; the restricted witness program per block of held-still
witness points), so they are split here on the standard form
(:class:`~stldecomp.conic.StandardForm`) and solved batch by batch:

* a *group* of rows is one row of a linear cone (zero, nonnegative) or all rows of one
  second-order or power cone; variables and groups joined by a nonzero of A form the
  components (a graph search, :func:`components`);
* components are solved in batches of at least :data:`BATCH_MIN_NNZ` nonzeros (consecutive
  in component order), since one Clarabel call costs about 0.3 ms of set-up whatever its size;
* every batch's objective is rescaled to about 1 with the typical values of its boxes
  (:func:`~.problem.subtask_scales`), so that Clarabel's absolute tolerances mean relative
  accuracy per batch, and the sum over batches has the accuracy of one solve.

A process pool over the batches was measured on the 2-core reference machine and did not pay
(``docs/performance.md``): the batches are solved in this process, one after the other.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..conic import Cone, StandardForm, solve_standard_form
from ..solvers import SolverStatus

__all__ = ["BATCH_MIN_NNZ", "BlockSolution", "components", "solve_in_blocks"]

#: Components are gathered into batches of at least this many nonzeros of A before a solve:
#: fewer solver calls, each still small enough that its factorisation stays local. Measured on
#: the 3,000-agent 2-D programs (CPU s, eq. 12 alone / restricted unlinked): one call 1.28 /
#: 2.53, batches of 80,000 nnz 0.95 / 1.82, 20,000 0.61 / 1.28, 5,000 0.56 / 1.21, 2,000
#: 0.72 / 1.11 (docs/performance.md).
BATCH_MIN_NNZ: int = 5_000


@dataclass(frozen=True)
class BlockSolution:
    """The combined answer of the batches: status (the worst one), point, objective (sum of
    the batches' objectives in the form's own scale), dual objective, iterations (the most of
    any batch), solver time (sum), and the number of components and of solver calls."""

    status: SolverStatus
    raw_status: str
    x: NDArray[np.float64]
    objective: float
    dual_objective: float
    iterations: int
    solve_time: float
    components: int
    calls: int
    #: Per variable, the duality gap (primal - dual objective) of its batch, held by the
    #: batch's first variable: what a later partial solve (``changed``) keeps of this one.
    gaps: NDArray[np.float64] | None = None

    @property
    def solved(self) -> bool:
        return self.status.solved


def _coo(form: StandardForm) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    A = form.A
    indptr = np.asarray(A.indptr, dtype=np.int64)
    cols = np.repeat(np.arange(A.shape[1], dtype=np.int64), np.diff(indptr))
    return np.asarray(A.indices, dtype=np.int64), cols, np.asarray(A.data, dtype=float)


def _row_groups(cones: Sequence[Cone]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(group of every row, cone of every row): a linear cone's rows are groups of one."""
    sizes = np.asarray([c.dim for c in cones], dtype=np.int64)
    cone_of_row = np.repeat(np.arange(len(cones), dtype=np.int64), sizes)
    linear = np.asarray([c.kind in ("zero", "nonneg") for c in cones], dtype=bool)
    # A new group starts at every row of a linear cone and at the first row of any other cone.
    first = np.zeros(cone_of_row.size, dtype=bool)
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    first[offsets[sizes > 0]] = True
    starts = linear[cone_of_row] | first
    return np.cumsum(starts) - 1, cone_of_row


def components(form: StandardForm) -> tuple[int, NDArray[np.int64], NDArray[np.int64]]:
    """(count, component of every variable, component of every row) of the program."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rows, cols, _ = _coo(form)
    group, _ = _row_groups(form.cones)
    n = form.num_vars
    groups = int(group[-1]) + 1 if group.size else 0
    graph = coo_matrix((np.ones(rows.size), (cols, n + group[rows])), shape=(n + groups, n + groups))
    count, labels = connected_components(graph, directed=False)
    return int(count), labels[:n].astype(np.int64), labels[n + group].astype(np.int64)


def solve_in_blocks(form: StandardForm, typical: NDArray[np.float64] | None = None,
                    batch_min_nnz: int = BATCH_MIN_NNZ, previous: BlockSolution | None = None,
                    changed: NDArray[np.bool_] | None = None, executor: Any = None,
                    fixed: NDArray[np.bool_] | None = None,
                    values: NDArray[np.float64] | None = None) -> BlockSolution:
    """Solve ``form`` as its independent components, batch by batch (module docstring).

    With ``previous`` (an answer of a program with the same variables whose components are
    parts of this one's) and ``changed`` (per
    variable), only the components that hold a changed variable are solved; the others keep
    ``previous``'s values (the same sub-program has the same answer). Adding constraints
    only merges components, which is how :mod:`.twostage` links blocks.

    ``typical`` (one value per variable, 0 where the objective has no term) is the typical
    value of each objective term; each batch's objective is divided by the sum of its terms'
    typical values over their sum overall, so that the batch's optimum is about as large as
    the whole one's and the solver's absolute tolerance stays relative.

    ``executor`` (anything with ``map``, e.g. a process pool) solves the batches; default one
    after the other in this process (a pool did not pay on 2 cores: docs/performance.md).

    ``fixed`` (per variable) with ``values`` solves the program with those variables held at
    their values: their columns move into the right-hand side, which also splits the
    components they joined (:mod:`.twostage` repairs broken links this way). With
    ``previous`` and ``changed`` too, only the parts with a changed variable are solved: the
    others keep ``previous``'s values, optimal for them if ``previous`` solved a relaxation
    of each (fewer constraints) whose values ``values`` holds.
    """
    import scipy.sparse as sp

    if fixed is not None and values is not None:
        A0 = _scipy_csc(form)
        held = np.asarray(fixed, dtype=bool)
        b_held = form.b - A0 @ np.where(held, values, 0.0)
        per_nnz = np.repeat(np.arange(A0.shape[1]), np.diff(A0.indptr))
        data = np.where(held[per_nnz], 0.0, A0.data)
        A1 = sp.csc_matrix((data, A0.indices.copy(), A0.indptr.copy()), shape=A0.shape)
        A1.eliminate_zeros()
        sol = solve_in_blocks(StandardForm(form.q, A1, b_held, form.cones), typical, batch_min_nnz,
                              previous, changed, executor)
        x = np.where(held, values, sol.x)
        objective = float(form.q @ x)
        return BlockSolution(sol.status, sol.raw_status, x, objective,
                             objective - float(np.sum(sol.gaps)) if sol.gaps is not None else float("nan"),
                             sol.iterations, sol.solve_time, sol.components, sol.calls, sol.gaps)

    count, var_label, row_label = components(form)
    n = form.num_vars
    col_order = np.argsort(var_label, kind="stable")
    row_order = np.argsort(row_label, kind="stable")  # keeps the cones' order within a block
    col_start = np.searchsorted(var_label[col_order], np.arange(count + 1))
    row_start = np.searchsorted(row_label[row_order], np.arange(count + 1))
    A = _scipy_csc(form)[row_order][:, col_order].tocsc()
    nnz_of = np.diff(A.indptr)
    col_nnz = np.concatenate([[0], np.cumsum(nnz_of)])
    _, cone_of_row = _row_groups(form.cones)
    cone_of_row = cone_of_row[row_order]
    b, q = form.b[row_order], form.q[col_order]
    weight = (np.asarray(typical, dtype=float)[col_order] if typical is not None else None)
    total_weight = float(weight.sum()) if weight is not None else 0.0
    x = np.zeros(n)
    gaps = np.zeros(n)
    status, raw = SolverStatus.SOLVED, "Solved"
    solve_time = 0.0
    iterations = calls = 0
    todo = np.ones(count, dtype=bool)
    if previous is not None and changed is not None:
        todo = np.zeros(count, dtype=bool)
        todo[var_label[np.asarray(changed, dtype=bool)]] = True
        keep = ~todo[var_label]
        x[keep] = previous.x[keep]
        if previous.gaps is not None:
            gaps[keep] = previous.gaps[keep]
    jobs: list[tuple[NDArray[np.int64], float, StandardForm]] = []
    wanted = np.flatnonzero(todo)
    sizes = col_nnz[col_start[wanted + 1]] - col_nnz[col_start[wanted]]
    j = 0
    while j < wanted.size:
        # components to solve, up to BATCH_MIN_NNZ nonzeros (at least one), gathered into
        # one program (block-diagonal: their rows and columns in component order)
        e, total = j + 1, int(sizes[j])
        while e < wanted.size and total < batch_min_nnz:
            total += int(sizes[e])
            e += 1
        members = wanted[j:e]
        j = e
        cols = np.concatenate([np.arange(col_start[c], col_start[c + 1]) for c in members])
        rows = np.concatenate([np.arange(row_start[c], row_start[c + 1]) for c in members])
        if not rows.size:
            continue  # variables in no constraint and (here) without cost: 0
        contiguous = bool(cols[-1] - cols[0] + 1 == cols.size and rows[-1] - rows[0] + 1 == rows.size)
        c0, c1, r0, r1 = int(cols[0]), int(cols[-1]) + 1, int(rows[0]), int(rows[-1]) + 1
        if contiguous:
            sub_cones = _cones_of(form.cones, cone_of_row[r0:r1])
            A_sub, b_sub, q_sub, w_sub, col_ids = A[r0:r1, c0:c1], b[r0:r1], q[c0:c1], None, col_order[c0:c1]
            if weight is not None:
                w_sub = weight[c0:c1]
        else:
            sub_cones = _cones_of(form.cones, cone_of_row[rows])
            A_sub, b_sub, q_sub, col_ids = A[rows][:, cols], b[rows], q[cols], col_order[cols]
            w_sub = weight[cols] if weight is not None else None
        scale = 1.0
        if w_sub is not None and total_weight > 0.0:
            share = float(w_sub.sum()) / total_weight
            scale = 1.0 / share if share > 0.0 else 1.0
        sub = StandardForm(q_sub * scale, A_sub.tocsc(), b_sub, tuple(sub_cones))
        jobs.append((col_ids, scale, sub))
    solutions = (executor.map(solve_standard_form, [job[2] for job in jobs]) if executor is not None
                 else map(solve_standard_form, [job[2] for job in jobs]))
    for (cols, scale, _), sol in zip(jobs, solutions):
        calls += 1
        solve_time += sol.solve_time
        iterations = max(iterations, sol.iterations)
        x[cols] = sol.x
        gaps[cols[0]] = (sol.objective - sol.dual_objective) / scale
        status, raw = _worse(status, raw, sol.status, sol.raw_status)
    objective = float(form.q @ x)
    return BlockSolution(status, raw, x, objective, objective - float(gaps.sum()), iterations,
                         solve_time, count, calls, gaps)


def _scipy_csc(form: StandardForm) -> Any:
    import scipy.sparse as sp

    if sp.issparse(form.A):
        return form.A.tocsc()
    return sp.csc_matrix((form.A.data, form.A.indices, form.A.indptr), shape=form.A.shape)


def _cones_of(cones: Sequence[Cone], cone_ids: NDArray[np.int64]) -> list[Cone]:
    """The cones of a batch's rows (given by the cone each row belongs to, in row order):
    the rows of a linear cone become one cone of that kind, others are kept whole."""
    out: list[Cone] = []
    if not cone_ids.size:
        return out
    change = np.flatnonzero(np.diff(cone_ids)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [cone_ids.size]])
    for s, e in zip(starts, ends):
        cone = cones[int(cone_ids[s])]
        if cone.kind in ("zero", "nonneg"):
            if out and out[-1].kind == cone.kind:
                out[-1] = Cone(cone.kind, out[-1].dim + int(e - s))
            else:
                out.append(Cone(cone.kind, int(e - s)))
        else:
            out.append(cone)
    return out


#: How bad a status is when batches are combined (higher: worse).
_RANK: dict[SolverStatus, int] = {SolverStatus.SOLVED: 0, SolverStatus.ALMOST_SOLVED: 1}


def _worse(status: SolverStatus, raw: str, other: SolverStatus, other_raw: str) -> tuple[SolverStatus, str]:
    if _RANK.get(other, 3 if other.infeasible else 2) > _RANK.get(status, 3 if status.infeasible else 2):
        return other, other_raw
    return status, raw
