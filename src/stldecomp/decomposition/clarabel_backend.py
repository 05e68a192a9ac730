"""The default backend: the program assembled directly in Clarabel's conic form.

The objective Σ_k (Π_i ν_k[i])^-1 of eq. 12 is written with one epigraph variable τ_k per
box and one generalised power cone per box,

    (ν_k[1], ..., ν_k[n], τ_k) with  (Π_i ν_k[i] · τ_k)^(1/(n+1)) >= 1,

which is Π ν_k · τ_k >= 1, i.e. τ_k >= (Π ν_k)^-1; minimising Σ τ_k gives eq. 12.
The relations become the exact cone rows of :mod:`stldecomp.geometry`.

On badly scaled programs (boxes of very different sizes, e.g. a half-space bounded only by
``max_distance`` next to small balls) Clarabel occasionally stalls on the (n+2)-dimensional
cone (status InsufficientProgress). :func:`solve_clarabel` then solves again with the same
objective split into two smaller cones per box, g_k <= (Π_i ν_k[i])^(1/n) and
τ_k^(1/(n+1)) g_k^(n/(n+1)) >= 1 (i.e. τ_k g_k^n >= 1), which is slower but more robust.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..conic import ConicProgram, ConicSolution
from ..geometry import add_box_in, add_le_aff, add_point_in, add_set_in_box
from .problem import BoxInSet, PointInBox, PointInSet, Problem, SetInBox

__all__ = ["RETRY_STATUSES", "solve_clarabel", "to_conic"]


#: Clarabel statuses after which :func:`solve_clarabel` retries with the split objective
#: cones: the solver stopped without an answer and without a certificate of infeasibility.
RETRY_STATUSES: tuple[str, ...] = ("InsufficientProgress", "NumericalError", "MaxIterations")


def to_conic(problem: Problem, split_objective: bool = False) -> tuple[ConicProgram, np.ndarray]:
    """The conic program of ``problem``; returns it and the τ indices of the objective.

    ``split_objective`` writes τ_k >= (Π ν_k)^-1 with two smaller cones per box (see above).
    """
    prog = ConicProgram()
    prog.variables(problem.num_vars)
    nu = problem.nu_indices
    K, n = nu.shape
    # ν >= 0 (problem.lower_bounds) is implied by the power cones below.
    tau = prog.variables(K)
    if K and split_objective:
        _add_split_objective(prog, nu, tau)
    elif K:
        cols = np.hstack([nu, tau[:, None]]).reshape(-1)
        const = np.zeros((K, n + 2))
        # GenPowerConeT(alpha, dim2=1): K blocks of (n+1 "x" entries, then 1 "z" entry)
        const[:, -1] = 1.0
        full_rows = (np.arange(K)[:, None] * (n + 2) + np.arange(n + 1)[None, :]).reshape(-1)
        prog.add_power(full_rows, cols, 1.0, const.reshape(-1), tuple([1.0 / (n + 1)] * (n + 1)), K,
                       tag="objective")
        prog.minimise(tau, 1.0)
    for rel in problem.relations:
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


def _add_split_objective(prog: ConicProgram, nu: np.ndarray, tau: np.ndarray) -> None:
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
    prog.minimise(tau, 1.0)


def solve_clarabel(problem: Problem) -> tuple[np.ndarray, ConicSolution]:
    """Solve with Clarabel; returns the values of the problem's variables and the solution.

    If Clarabel stalls (``RETRY_STATUSES``), the program is solved once more with the split
    objective cones; the reported solve time is the sum of both solves.
    """
    prog, _ = to_conic(problem)
    sol = prog.solve()
    if sol.status in RETRY_STATUSES and problem.subtasks:
        first = sol.solve_time
        prog, _ = to_conic(problem, split_objective=True)
        sol = prog.solve()
        sol = replace(sol, solve_time=first + sol.solve_time)
    return sol.x[: problem.num_vars], sol

