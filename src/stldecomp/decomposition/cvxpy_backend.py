"""Eq. 12 written in cvxpy as the paper writes it: an independent cross-check of the default backend.

The default backend (:mod:`~stldecomp.decomposition.clarabel_backend`) uses the compact exact
rows of :mod:`stldecomp.geometry` (one row per facet, one cone per ball). This backend shares
none of that code: it writes every relation of the :class:`~.problem.Problem` literally,

* the objective of eq. 12a as Σ_k ``cp.inv_prod(ν_k)`` = Σ_k (Π_i ν_k[i])^-1;
* H(P, S) ⊆ {h >= δ} (Prop. 3) at each of the 2^n vertices v = P + σ ⊙ S/2, σ ∈ {-1, 1}^n:
  ||M (v - c)|| <= s - δ for a norm ball (a ball: M = I, s = r; an ellipsoid), A v <= b - δ
  for a box or polytope {A z <= b} (the predicate's conic form);
* h(z) >= δ for a point, and |z - P| <= (1 - f) S/2 for a point in a box,

and hands it to Clarabel through cvxpy. Agreement of the two backends' optima checks the
compact rows against the paper's formulation.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import scipy.sparse as sp

from ..geometry import Aff
from ..predicates import NormForm, Predicate
from ..solvers import SolverResult, SolverStatus
from .backends import SolverBackend
from .problem import BoxInSet, PointInBox, PointInSet, Problem, objective_scale

__all__ = ["BACKEND", "CVXPY_STATUS", "solve_cvxpy"]

#: cvxpy's status -> the common status.
CVXPY_STATUS: dict[str, SolverStatus] = {
    "optimal": SolverStatus.SOLVED,
    "optimal_inaccurate": SolverStatus.ALMOST_SOLVED,
    "infeasible": SolverStatus.INFEASIBLE,
    "infeasible_inaccurate": SolverStatus.ALMOST_INFEASIBLE,
    "unbounded": SolverStatus.UNBOUNDED,
    "unbounded_inaccurate": SolverStatus.ALMOST_UNBOUNDED,
    "user_limit": SolverStatus.MAX_TIME,
    "solver_error": SolverStatus.FAILED,
}


def _expr(aff: Aff, x):
    """The cvxpy expression M x + c of an affine vector (padding terms have value 0)."""
    n, K = aff.cols.shape
    if K == 0:
        return aff.const
    rows = np.repeat(np.arange(n), K)
    M = sp.csr_matrix((aff.vals.reshape(-1), (rows, aff.cols.reshape(-1))), shape=(n, x.shape[0]))
    return M @ x + aff.const


def _vertices(center, size, n: int):
    """The (2^n, n) expression of the vertices P + σ ⊙ S/2 of H(P, S) (Prop. 1)."""
    import cvxpy as cp

    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=n)))
    ones = np.ones((signs.shape[0], 1))
    P = ones @ cp.reshape(center, (1, n), order="C")
    S = ones @ cp.reshape(size, (1, n), order="C")
    return P + cp.multiply(signs / 2.0, S)


def _points_in(pred: Predicate, Z, margin: float) -> list:
    """h(z) >= margin for every row z of the (m, n) expression Z, from the set's conic form."""
    import cvxpy as cp

    form = pred.conic_form()
    if isinstance(form, NormForm):  # ||M (z - c)|| <= s - margin
        D = Z - np.ones((Z.shape[0], 1)) @ form.c[None, :]
        return [cp.norm(D if form.identity else D @ form.M.T, 2, axis=1) <= form.s - margin]
    return [Z @ form.A.T <= np.tile(form.b - margin, (Z.shape[0], 1))]


def _constraints(problem: Problem, x) -> list:
    import cvxpy as cp

    cons = []
    for rel in problem.each_relation():
        if isinstance(rel, BoxInSet):
            V = _vertices(_expr(rel.center, x), _expr(rel.size, x), rel.center.dim)
            cons += _points_in(rel.pred, V, rel.margin)
        elif isinstance(rel, PointInSet):
            z = cp.reshape(_expr(rel.z, x), (1, rel.z.dim), order="C")
            cons += _points_in(rel.pred, z, rel.margin)
        elif isinstance(rel, PointInBox):
            z, P, S = _expr(rel.z, x), _expr(rel.center, x), _expr(rel.size, x)
            cons += [cp.abs(z - P) <= (1.0 - rel.fraction) * S / 2.0]
        else:  # pragma: no cover - exhaustive
            raise TypeError(type(rel).__name__)
    if problem.lower_bounds:
        idx = np.fromiter(problem.lower_bounds, np.int64)
        lb = np.fromiter(problem.lower_bounds.values(), float)
        cons.append(x[idx] >= lb)
    return cons


def solve_cvxpy(problem: Problem) -> SolverResult:
    """Solve eq. 12 written literally in cvxpy (solver Clarabel).

    ``x`` is NaN when the solver gives no point; the dual objective is Clarabel's own
    (through cvxpy's documented solve steps), so the duality gap is a real certificate.
    """
    import cvxpy as cp

    x = cp.Variable(problem.num_vars)
    nu = problem.nu_indices
    # Scaled to about 1 so that the solver's absolute tolerances mean relative accuracy
    # (see objective_scale); reported unscaled.
    scale = objective_scale(problem) if len(nu) else 1.0
    objective = cp.sum(cp.hstack([cp.inv_prod(x[k]) for k in nu])) if len(nu) else cp.Constant(0.0)
    prob = cp.Problem(cp.Minimize(objective / scale), _constraints(problem, x))
    # The solve is split into its documented steps so that Clarabel's own report (its dual
    # objective, which cvxpy does not pass on) is available for the duality gap.
    nan = float("nan")
    try:
        data, chain, inverse = prob.get_problem_data(cp.CLARABEL, solver_opts={})
        raw = chain.solver.solve_via_data(data, False, False, {})
        with warnings.catch_warnings():
            # "Solution may be inaccurate": reported as the status AlmostSolved instead
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            prob.unpack_results(raw, chain, inverse)
    except cp.error.SolverError as exc:
        return SolverResult(SolverStatus.FAILED, f"SolverError: {exc}", np.full(problem.num_vars, nan),
                            nan, nan, 0, 0.0)
    word = str(prob.status)
    status = CVXPY_STATUS.get(word, SolverStatus.FAILED)
    if status.solved and x.value is not None:
        primal = float(prob.value) * scale
        offset = float(prob.value) - float(raw.obj_val)  # cvxpy's constant offset
        dual = (float(raw.obj_val_dual) + offset) * scale
        values = np.asarray(x.value, dtype=float)
    else:
        primal = dual = nan
        values = np.full(problem.num_vars, nan)
    return SolverResult(status, word, values, primal, dual, int(raw.iterations), float(raw.solve_time))


BACKEND = SolverBackend("cvxpy", "eq. 12 written literally in cvxpy (vertex constraints), solved by Clarabel",
                        solve_cvxpy)
