"""The LPs of polytope facts through HiGHS directly (stldecomp.lp), against scipy's linprog."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp.lp import solve_lp
from stldecomp.predicates import Polytope


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 4), m=st.integers(1, 10), seed=st.integers(0, 2**32 - 1), box=st.booleans())
def test_solve_lp_finds_linprogs_optimum(n, m, seed, box) -> None:
    from scipy.optimize import linprog

    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n))
    b = rng.normal(size=m)
    c = rng.normal(size=n)
    lo, hi = (np.full(n, -2.0), np.full(n, 3.0)) if box else (np.full(n, -np.inf), np.full(n, np.inf))
    ours = solve_lp(c, A, b, lo, hi)
    ref = linprog(c, A_ub=A, b_ub=b, bounds=list(zip(np.where(np.isfinite(lo), lo, None),
                                                     np.where(np.isfinite(hi), hi, None))), method="highs")
    assert ours.optimal == (ref.status == 0)
    if ours.optimal:
        assert ours.objective == pytest.approx(ref.fun, rel=1e-9, abs=1e-9)
        assert ours.x is not None and np.all(A @ ours.x <= b + 1e-9)
        assert float(c @ ours.x) == pytest.approx(ours.objective, rel=1e-9, abs=1e-9)


def test_solve_lp_takes_coo_triplets_as_the_dense_matrix() -> None:
    A = np.array([[1.0, 0.0, 2.0], [0.0, -1.0, 1.0], [-1.0, -1.0, -1.0]])
    rows, cols = np.nonzero(A)
    order = np.random.default_rng(3).permutation(rows.size)  # in any order
    coo = (rows[order], cols[order], A[rows, cols][order])
    args = (np.array([1.0, 2.0, -1.0]), np.array([4.0, 1.0, 2.0]), np.full(3, -5.0), np.full(3, 5.0))
    dense, sparse = solve_lp(args[0], A, *args[1:]), solve_lp(args[0], coo, *args[1:])
    assert dense.optimal and sparse.optimal
    np.testing.assert_array_equal(dense.x, sparse.x)


def test_an_infeasible_lp_is_reported_not_solved() -> None:
    res = solve_lp([1.0], [[1.0], [-1.0]], [0.0, -1.0], [-np.inf], [np.inf])  # x <= 0 and x >= 1
    assert not res.optimal and res.x is None


def test_highs_prints_nothing(capfd) -> None:
    Polytope([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0]], [1.0, 1.0, 1.0, 1.0, 1.5])
    solve_lp([1.0], [[-1.0]], [0.0], [-np.inf], [np.inf])
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_chebyshev_centres_are_those_of_linprog() -> None:
    """The centre and radius of bounded polytopes as scipy's linprog finds them (the LP of
    predicates._chebyshev, written for linprog here)."""
    from scipy.optimize import linprog

    rng = np.random.default_rng(11)
    for _ in range(30):
        n = int(rng.integers(2, 4))
        A = rng.normal(size=(int(rng.integers(n + 2, 9)), n))
        b = A @ rng.normal(size=n) + rng.uniform(0.1, 2.0, size=A.shape[0])
        poly = Polytope(A, b)
        if not poly.is_bounded:
            continue
        norms = np.linalg.norm(A, axis=1)
        ref = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.hstack([A, norms[:, None]]), b_ub=b,
                      bounds=[(None, None)] * n + [(0.0, None)], method="highs")
        radius = float(np.min((b - A @ poly.interior_point) / norms))
        assert radius == pytest.approx(-ref.fun, rel=1e-9)
