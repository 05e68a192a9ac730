"""The assembly of conic programs (issue 15, the solve stage's Python): compressed columns,
the linear objective, the objective's cone tree and the dual point read on demand."""

from __future__ import annotations

import numpy as np
import pytest

from stldecomp.conic import ConicProgram, CscMatrix
from stldecomp.decomposition.clarabel_backend import _cone_tree


def test_compressed_columns_by_packed_keys_equal_the_stable_argsort_bit_for_bit() -> None:
    # (40, 30) sorts position-packed keys; (2^52, 30) does not fit them into 63 bits and takes
    # the stable argsort: the same entries in the same order, duplicates summed in one order
    rng = np.random.default_rng(11)
    rows, cols = rng.integers(0, 40, 700), rng.integers(0, 30, 700)  # many duplicates
    vals = rng.normal(size=700)
    packed = CscMatrix.from_coo(rows, cols, vals, (40, 30))
    fallback = CscMatrix.from_coo(rows, cols, vals, (2**52, 30))
    assert packed.indptr.tolist() == fallback.indptr.tolist()
    assert packed.indices.tolist() == fallback.indices.tolist()
    assert packed.data.tobytes() == fallback.data.tobytes()
    assert packed.indptr.dtype == packed.indices.dtype == np.int64
    # without duplicates every value is kept as given, in column-major order
    key = np.unique(cols * 40 + rows)
    single = CscMatrix.from_coo(key % 40, key // 40, np.arange(key.size, dtype=float)[::-1].copy(), (40, 30))
    order = np.argsort(key // 40 * 40 + key % 40, kind="stable")
    np.testing.assert_array_equal(single.data, np.arange(key.size, dtype=float)[::-1][order])
    np.testing.assert_array_equal(np.diff(single.indptr), np.bincount(key // 40, minlength=30))


def test_the_linear_objective_adds_its_terms_as_add_at_does() -> None:
    prog = ConicProgram()
    x = prog.variables(6)
    prog.minimise(x[[0, 2, 2]], [0.1, 0.2, 0.7])
    prog.minimise(x[[2, 5]], 1e-17)
    prog.minimise([4], [-0.0])
    prog.add_le([0], [x[0]], [1.0], [1.0])
    ref = np.zeros(6)
    for cols, vals in (([0, 2, 2], [0.1, 0.2, 0.7]), ([2, 5], [1e-17, 1e-17]), ([4], [-0.0])):
        np.add.at(ref, cols, vals)
    q = prog.standard_form().q
    assert q.dtype == np.float64 and q.tobytes() == ref.tobytes()
    assert ConicProgram().standard_form().q.dtype == np.float64


@pytest.mark.parametrize(("n", "nodes", "inner"), [
    (1, [(0, 1, None)], 0),  # tau nu >= 1: the root alone
    (2, [(0, 1, 3), (2, None, 4), (3, 4, None)], 2),  # leaves tau, nu1, nu2, 1
    (3, [(0, 1, 4), (2, 3, 5), (4, 5, None)], 2),
    (4, [(0, 1, 5), (2, 3, 6), (4, None, 7), (5, 6, 8), (7, None, 9), (8, 9, None)], 5),
])
def test_the_objective_cone_tree(n: int, nodes: list[tuple[int | None, ...]], inner: int) -> None:
    assert _cone_tree(n) == (nodes, inner)


def test_the_dual_point_is_read_when_asked() -> None:
    # min x s.t. x >= 1: the dual of the one row is 1
    prog = ConicProgram()
    x = prog.variables(1)
    prog.add_le([0], x, [-1.0], [-1.0])
    prog.minimise(x, [1.0])
    sol = prog.solve()
    assert sol.solved and sol.z.shape == (1,)
    np.testing.assert_allclose(sol.z, [1.0], atol=1e-7)
