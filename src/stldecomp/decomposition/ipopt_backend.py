"""Eq. 12 on CasADi with IPOPT, the solver stack of the paper (Sec. VI), as an optional backend.

The program is the smooth nonlinear program

    minimise   Σ_k 1 / Π_i ν_k[i]                                         (eq. 12a)
    subject to ||v - c||² <= (r - δ)²   at every vertex v of H(P, S), for a ball,
               A v <= b - δ             at every vertex v of H(P, S), for {A z <= b}  (Prop. 3;
                                        one row per facet direction, a row's (nearly)
                                        equal values once: _distinct_rows, _vertex_rows)
               and the other relations of :mod:`~.problem` (bounding box, points), linear
               or squared-norm, as in :mod:`~.cvxpy_backend`;
               ν >= NU_LOWER_BOUND.

The squared norm keeps the ball constraints smooth where v = c. IPOPT is a local method; the
program is convex (the objective is convex for ν > 0, the constraints are convex), so its
KKT point is the global optimum and the result can be compared with the conic backends.
IPOPT gives no duality certificate: ``duality_gap`` is NaN.

Eq. 12 only fixes the sum Σ p_rs of a path's centres, not how it is split along the path: the
Newton systems IPOPT solves are singular in those directions, and without help it fails
(Restoration_Failed, Error_In_Step_Computation, ...) on about one random scenario in twenty.
A tiny proximal term (ε/2) Σ x_i² over the variables without bounds (centres, witness
positions; ``IPOPT_REGULARIZATION``) makes them regular; it selects the equal split among the
optimal centres and leaves the optimum of eq. 12 unchanged to far below the solver tolerance.
The reported ``objective`` is that of eq. 12, without the term.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..geometry import Aff
from ..predicates import NormForm, PolyhedralForm, Predicate
from ..solvers import SolverResult, SolverStatus
from .backends import SolverBackend
from .problem import BoxInSet, PointInBox, PointInSet, Problem, objective_scale

__all__ = ["BACKEND", "IPOPT_OPTIONS", "IPOPT_REGULARIZATION", "IPOPT_RETRY_OPTIONS", "IPOPT_STATUS", "IPOPT_TOL", "NU_LOWER_BOUND", "ROW_DIRECTION_DECIMALS", "START_FRACTION", "VERTEX_MERGE_TOL", "initial_point", "solve_ipopt"]

#: Lower bound on every side length ν: the objective (Π ν)^-1 is undefined at ν = 0. It is
#: absolute and well above IPOPT's bound relaxation (1e-8), and far below any box the
#: program chooses for sets of size >= 1e-4 (the optimum is never at this bound there).
NU_LOWER_BOUND: float = 1e-6

#: The initial point: each path's boxes sum to this fraction of a box inside the task's set,
#: centred at the set's centre, and split equally along the path (strictly feasible).
START_FRACTION: float = 0.5

#: Weight of the proximal term on the unbounded variables, relative to the objective (scaled
#: to about 1 by ``objective_scale``) and to the squared length scale of the problem.
IPOPT_REGULARIZATION: float = 1e-8

#: IPOPT's convergence tolerance on its scaled KKT error. Its default, 1e-8, leaves the
#: optimum off by up to 1e-5 (relative) when the objective is small (large boxes, e.g. a
#: half-space bounded by ``max_distance``); 1e-10 brings it to the conic backends' 1e-7 for
#: about 10 % more iterations.
IPOPT_TOL: float = 1e-10

#: Components of a facet normal below this fraction of its largest one count as flat: the
#: vertices that differ only there are written once, at the one that implies the others.
VERTEX_MERGE_TOL: float = 1e-3

#: Facet normals that agree to this many decimals (after normalising) count as one direction.
ROW_DIRECTION_DECIMALS: int = 12

#: Options passed to ``casadi.nlpsol``: no output, IPOPT's own timing recorded. IPOPT's own
#: gradient-based scaling is off: the objective is already scaled to about 1 at the optimum
#: (``objective_scale``), while IPOPT would scale it by its gradient at the initial point,
#: where the boxes are small and the gradient large, and then stop early (seen: 4e-5 off).
IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.tol": IPOPT_TOL,
    "ipopt.nlp_scaling_method": "none",
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "record_time": True,
    "error_on_fail": False,
}

#: Options changed for a second run when the first fails: the adaptive barrier update. On
#: rare degenerate programs (conjunctions of nested polytopes with witness constraints, about
#: one in several thousand random scenarios) the monotone update ends in
#: Error_In_Step_Computation, and the adaptive one converges.
IPOPT_RETRY_OPTIONS: dict[str, Any] = {"ipopt.mu_strategy": "adaptive"}

#: IPOPT's return status -> the common status (any other word: FAILED).
IPOPT_STATUS: dict[str, SolverStatus] = {
    "Solve_Succeeded": SolverStatus.SOLVED,
    "Solved_To_Acceptable_Level": SolverStatus.ALMOST_SOLVED,
    "Infeasible_Problem_Detected": SolverStatus.INFEASIBLE,
    "Diverging_Iterates": SolverStatus.UNBOUNDED,
    "Maximum_Iterations_Exceeded": SolverStatus.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": SolverStatus.MAX_TIME,
    "Maximum_WallTime_Exceeded": SolverStatus.MAX_TIME,
    "Restoration_Failed": SolverStatus.NUMERICAL_ERROR,
    "Error_In_Step_Computation": SolverStatus.NUMERICAL_ERROR,
    "Search_Direction_Becomes_Too_Small": SolverStatus.INSUFFICIENT_PROGRESS,
}


def _expr(aff: Aff, x):
    """The CasADi expression M x + c of an affine vector."""
    import casadi as ca

    n, K = aff.cols.shape
    if K == 0:
        return ca.DM(aff.const)
    rows = np.repeat(np.arange(n), K)
    M = sp.csc_matrix((aff.vals.reshape(-1), (rows, aff.cols.reshape(-1))), shape=(n, x.shape[0]))
    return ca.mtimes(ca.DM(M), x) + ca.DM(aff.const)


def _distinct_rows(form: PolyhedralForm, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The rows a_i z <= b_i - margin of {A z <= b} with one row per facet direction.

    Rows with the same direction (up to ``ROW_DIRECTION_DECIMALS``) give dependent
    constraint gradients, on which IPOPT fails; of each such group only the tightest row
    (smallest (b_i - margin) / ||a_i||) is kept, so the set is the same.
    """
    A, b = form.A, form.b
    norms = np.linalg.norm(A, axis=1)
    offsets = (b - margin) / norms
    keys = np.round(A / norms[:, None], ROW_DIRECTION_DECIMALS)
    best: dict[bytes, int] = {}
    for i, key in enumerate(keys):
        k = key.tobytes()
        if k not in best or offsets[i] < offsets[best[k]]:
            best[k] = i
    keep = np.array(sorted(best.values()))
    return A[keep], b[keep] - margin


def _point_rows(pred: Predicate, z, margin: float) -> list:
    """Expressions g(z) <= 0 meaning h(z) >= margin."""
    import casadi as ca

    form = pred.conic_form()
    if isinstance(form, NormForm):  # ||M (z - c)||² <= (s - margin)²
        d = z - ca.DM(form.c)
        return [ca.sumsqr(d if form.identity else ca.mtimes(ca.DM(form.M), d)) - (form.s - margin) ** 2]
    A, dd = _distinct_rows(form, margin)
    return [ca.mtimes(ca.DM(A), z) - ca.DM(dd)]


def _vertex_rows(A: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """a_i . (P + σ ⊙ S/2) <= d_i at the vertices σ, as rows A_P P + A_S S <= d.

    Two vertices that differ only in components k where row i is (nearly) flat,
    |a_ik| <= VERTEX_MERGE_TOL max_k |a_ik|, give (nearly) the same constraint; only the one
    with σ_k = sign(a_ik) / 2 is written, which implies the other (S >= 0), so the rows stay
    exactly Prop. 3. Duplicated constraints have (nearly) dependent gradients, on which
    IPOPT's step computation fails (Error_In_Step_Computation, seen with facets e_k and with
    normals such as (-0.11, -0.99, 1e-323)).
    """
    rows_P, rows_S, rhs = [], [], []
    for a, di in zip(A, d):
        flat = np.abs(a) <= VERTEX_MERGE_TOL * np.max(np.abs(a))
        choices = [(0.5 * np.sign(ak),) if fk else (-0.5, 0.5) for ak, fk in zip(a, flat)]
        for sigma in itertools.product(*choices):
            rows_P.append(a)
            rows_S.append(a * np.asarray(sigma))
            rhs.append(di)
    return np.array(rows_P), np.array(rows_S), np.array(rhs)



def _constraints(problem: Problem, x) -> list:
    """Every relation as expressions g(x) <= 0."""
    import casadi as ca

    rows = []
    for rel in problem.each_relation():
        if isinstance(rel, BoxInSet):
            P, S = _expr(rel.center, x), _expr(rel.size, x)
            form = rel.pred.conic_form()
            if isinstance(form, NormForm):  # Prop. 3 at every vertex
                for sigma in itertools.product((-0.5, 0.5), repeat=rel.center.dim):
                    rows += _point_rows(rel.pred, P + ca.DM(list(sigma)) * S, rel.margin)
            else:
                A_P, A_S, d = _vertex_rows(*_distinct_rows(form, rel.margin))
                rows += [ca.mtimes(ca.DM(A_P), P) + ca.mtimes(ca.DM(A_S), S) - ca.DM(d)]
        elif isinstance(rel, PointInSet):
            rows += _point_rows(rel.pred, _expr(rel.z, x), rel.margin)
        elif isinstance(rel, PointInBox):
            z, P, S = _expr(rel.z, x), _expr(rel.center, x), _expr(rel.size, x)
            half = (1.0 - rel.fraction) * S / 2
            rows += [z - P - half, P - z - half]
        else:  # pragma: no cover - exhaustive
            raise TypeError(type(rel).__name__)
    return rows


def initial_point(problem: Problem) -> np.ndarray:
    """Small boxes at the centre of each task's set, split equally along its path."""
    x0 = np.zeros(problem.num_vars)
    for parent in problem.paths:
        chain = problem.chain(parent)
        centre, side = problem.scenario.task(parent).predicate.inner_cube()
        nu = START_FRACTION * side / len(chain)
        if problem.scenario.max_distance is not None:
            nu = np.minimum(nu, START_FRACTION * problem.scenario.max_distance)
        for st in chain:
            x0[st.p] = centre / len(chain)
            x0[st.nu] = np.maximum(nu, 2.0 * NU_LOWER_BOUND)
    return x0


def _objective(problem: Problem, x: np.ndarray) -> float:
    """Σ_k (Π ν_k)^-1 of eq. 12a at x."""
    nu = problem.nu_indices
    return float(np.sum(1.0 / np.prod(x[nu], axis=1))) if len(nu) else 0.0


def solve_ipopt(problem: Problem) -> SolverResult:
    """Solve eq. 12 with CasADi and IPOPT.

    The dual objective is NaN (IPOPT gives no certificate, so the duality gap is NaN); the
    solve time is IPOPT's own wall time from ``stats()``, building not counted.
    A failed solve is repeated once with ``IPOPT_RETRY_OPTIONS``; iterations and time are
    then those of both runs, the status that of the second.
    """
    import casadi as ca

    x = ca.SX.sym("x", problem.num_vars)
    nu = problem.nu_indices
    x0 = initial_point(problem)
    f_scale = objective_scale(problem) if len(nu) else 1.0
    f = ca.SX(0)
    if len(nu):
        prod = x[nu[:, 0].tolist()]
        for k in range(1, nu.shape[1]):
            prod = prod * x[nu[:, k].tolist()]
        # scaled to about 1, as in the conic backends (objective_scale); reported unscaled
        f = ca.sum1(1.0 / prod) / f_scale
    lbx = np.full(problem.num_vars, -np.inf)
    nu_set = set(nu.reshape(-1).tolist())
    for k, lb in problem.lower_bounds.items():
        lbx[k] = max(lb, NU_LOWER_BOUND) if k in nu_set else lb
    free = np.flatnonzero(~np.isfinite(lbx))
    if free.size:
        # about IPOPT_REGULARIZATION of the (scaled, about 1) objective at lengths of the
        # problem's size: the initial point's, or the boxes max_distance allows
        length = max(1.0, float(np.max(np.abs(x0))), 2.0 * (problem.scenario.max_distance or 0.0))
        weight = IPOPT_REGULARIZATION / (free.size * length**2)
        f = f + 0.5 * weight * ca.sumsqr(x[free.tolist()])
    rows = _constraints(problem, x)
    g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
    nlp = {"x": x, "f": f, "g": g}
    bounds: dict[str, Any] = {"x0": x0, "lbx": lbx, "ubx": np.inf, "lbg": -np.inf, "ubg": 0.0}
    solver = ca.nlpsol("eq12", "ipopt", nlp, dict(IPOPT_OPTIONS))
    sol = solver(**bounds)
    stats = solver.stats()
    status = str(stats["return_status"])
    iterations, seconds = int(stats["iter_count"]), float(stats["t_wall_total"])
    if not IPOPT_STATUS.get(status, SolverStatus.FAILED).solved:
        solver = ca.nlpsol("eq12", "ipopt", nlp, {**IPOPT_OPTIONS, **IPOPT_RETRY_OPTIONS})
        sol = solver(**bounds)
        stats = solver.stats()
        status = str(stats["return_status"])
        iterations += int(stats["iter_count"])
        seconds += float(stats["t_wall_total"])
    values = np.asarray(sol["x"], dtype=float).reshape(-1)
    return SolverResult(IPOPT_STATUS.get(status, SolverStatus.FAILED), status, values,
                        _objective(problem, values), float("nan"), iterations, seconds)


BACKEND = SolverBackend("ipopt", "CasADi + IPOPT, the paper's stack (needs casadi)", solve_ipopt)
