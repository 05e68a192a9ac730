"""Linear programs solved by HiGHS directly (``highspy``), for the facts of polytopes.

``scipy.optimize.linprog(method="highs")`` solves the same LPs with the same solver, but
importing scipy.optimize costs about 0.3 s of CPU time (with scipy.linalg), more than reading
a scenario file with hundreds of polytopes; highspy loads in about 15 ms. Measured on the
generated 1,000-agent scenarios (2-D and 3-D, 955 Chebyshev LPs in two block LPs), the answers
are bit for bit those of ``linprog`` (docs/performance.md, issue 15).

:func:`solve_lp` is the only place this package calls HiGHS.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LinearProgramResult", "solve_lp"]


@dataclass(frozen=True)
class LinearProgramResult:
    """``x`` and the objective of an optimal answer; ``optimal`` False (x None) otherwise."""

    optimal: bool
    x: NDArray[np.float64] | None
    objective: float


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """HiGHS prints its banner on the process's stdout when a solver object is made, before
    any option can silence it: stdout (file descriptor 1) points to the null device meanwhile."""
    try:
        fd = sys.stdout.fileno() if sys.stdout is not None else 1
    except (AttributeError, OSError, ValueError):  # a replaced stream (tests): the real fd 1
        fd = 1
    if sys.stdout is not None:
        sys.stdout.flush()
    try:
        saved = os.dup(fd)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def solve_lp(cost: ArrayLike, A_ub: ArrayLike | tuple[ArrayLike, ArrayLike, ArrayLike], b_ub: ArrayLike,
             lower: ArrayLike, upper: ArrayLike) -> LinearProgramResult:
    """minimise cost · x subject to A_ub x <= b_ub, lower <= x <= upper (±inf: no bound).

    ``A_ub`` is a dense (m, n) array or COO triplets (rows, cols, vals), without duplicates. The solver is HiGHS with its defaults (presolve, its choice of
    method), as ``linprog(method="highs")`` calls it.
    """
    import highspy

    c = np.asarray(cost, dtype=float).reshape(-1)
    b = np.asarray(b_ub, dtype=float).reshape(-1)
    n, m = c.size, b.size
    if isinstance(A_ub, tuple):
        rows = np.asarray(A_ub[0], dtype=np.int64)
        index = np.asarray(A_ub[1], dtype=np.int64)
        value = np.asarray(A_ub[2], dtype=float)
    else:
        dense = np.asarray(A_ub, dtype=float).reshape(m, n)
        rows, index = np.nonzero(dense)
        value = dense[rows, index]
    # column by column, as linprog hands the matrix to HiGHS (the order of the entries decides
    # which optimal vertex a degenerate LP returns)
    order = np.lexsort((rows, index))
    rows, index, value = rows[order], index[order], value[order]
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(index, minlength=n), out=start[1:])
    inf = highspy.kHighsInf
    lo = np.asarray(lower, dtype=float).reshape(-1)
    hi = np.asarray(upper, dtype=float).reshape(-1)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n, m
    lp.col_cost_ = c
    lp.col_lower_ = np.where(np.isfinite(lo), lo, -inf)
    lp.col_upper_ = np.where(np.isfinite(hi), hi, inf)
    lp.row_lower_ = np.full(m, -inf)
    lp.row_upper_ = b
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = n, m
    lp.a_matrix_.start_ = start.astype(np.int32)
    lp.a_matrix_.index_ = rows.astype(np.int32)
    lp.a_matrix_.value_ = value
    with _quiet_stdout():
        solver = highspy.Highs()
    solver.setOptionValue("output_flag", False)
    solver.passModel(lp)
    solver.run()
    if solver.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return LinearProgramResult(False, None, float("nan"))
    x = np.asarray(solver.getSolution().col_value, dtype=float)
    return LinearProgramResult(True, x, float(solver.getInfo().objective_function_value))
