"""Start-up stays light (issue 15): the command line and ``check`` load no solver or plot stack
until a command needs it, and small conic programs reach Clarabel without scipy.sparse.

Only which modules are imported is checked, never a time (timings are in benchmarks/).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stldecomp.conic import NUMPY_CSC_MAX_NNZ, ConicProgram, CscMatrix

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "examples" / "paper_8_agents.yaml"
HEAVY = ("clarabel", "cvxpy", "matplotlib", "casadi", "scipy", "networkx", "pydantic")


def _imported_after(code: str) -> set[str]:
    """Top-level packages in sys.modules after running ``code`` in a fresh interpreter."""
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    env_path = str(ROOT / "src")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": env_path, "PATH": ""}, cwd=ROOT)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("module", ["stldecomp", "stldecomp.cli", "stldecomp.check"])
def test_importing_the_cli_or_check_loads_no_solver_plot_or_schema_stack(module) -> None:
    assert not _imported_after(f"import {module}") & set(HEAVY)


def test_stldecomp_help_loads_no_solver_stack_nor_the_decomposition_package() -> None:
    code = ("from stldecomp import cli\n"
            "try:\n    cli.main(['--help'])\nexcept SystemExit:\n    pass")
    probe = code + "\nimport sys\nprint('decomposition' in str(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT / "src"), "PATH": ""}, cwd=ROOT)
    assert out.stdout.strip().splitlines()[-1] == "False"
    assert not _imported_after(code) & set(HEAVY)


def test_stldecomp_check_on_the_paper_example_loads_no_networkx_pydantic_scipy_or_plots() -> None:
    code = ("import sys\nfrom stldecomp import cli\n"
            f"sys.argv = ['stldecomp', 'check', {str(PAPER)!r}]\n"
            "try:\n    cli.main()\nexcept SystemExit:\n    pass")
    loaded = _imported_after(code)
    assert "clarabel" in loaded  # the exact end-point test did solve its conic program
    # the paper example is in the plain form: read without the pydantic models
    assert not loaded & {"networkx", "pydantic", "pydantic_core", "scipy", "cvxpy", "matplotlib",
                         "casadi"}


def test_a_document_outside_the_plain_form_is_read_by_the_pydantic_models(tmp_path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("dim: 2\nagents: {1: {position: [0, 0]}, 2: [1, 0]}\ncommunication: [[1, 2]]\n")
    code = ("import sys\nfrom stldecomp import cli\n"
            f"sys.argv = ['stldecomp', 'check', {str(path)!r}]\n"
            "try:\n    cli.main()\nexcept SystemExit:\n    pass")
    assert "pydantic" in _imported_after(code)


def test_compressed_columns_from_numpy_equal_scipy_with_duplicates_added() -> None:
    import scipy.sparse as sp

    rng = np.random.default_rng(7)
    rows, cols = rng.integers(0, 40, 500), rng.integers(0, 30, 500)  # many duplicates
    vals = rng.normal(size=500)
    ours = CscMatrix.from_coo(rows, cols, vals, (40, 30))
    ref = sp.csc_matrix((vals, (rows, cols)), shape=(40, 30))
    ref.sum_duplicates()
    np.testing.assert_array_equal(ours.indptr, ref.indptr)
    np.testing.assert_array_equal(ours.indices, ref.indices)
    np.testing.assert_allclose(ours.data, ref.data, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(ours.toarray(), ref.toarray())
    empty = CscMatrix.from_coo(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), (3, 2))
    assert empty.nnz == 0 and empty.indptr.tolist() == [0, 0, 0]


def test_a_small_program_is_solved_through_the_numpy_form() -> None:
    # max x + y  s.t.  ||(x, y)|| <= 1 : optimum sqrt(2) at x = y = 1/sqrt(2)
    prog = ConicProgram()
    x = prog.variables(2)
    prog.add_soc([1, 2], x, [-1.0, -1.0], [1.0, 0.0, 0.0], 3)
    prog.minimise(x, [-1.0, -1.0])
    form = prog.standard_form()
    assert isinstance(form.A, CscMatrix) and form.A.nnz <= NUMPY_CSC_MAX_NNZ
    sol = prog.solve()
    assert sol.solved
    np.testing.assert_allclose(sol.x, [2 ** -0.5, 2 ** -0.5], atol=1e-7)


def _threads_after(argv0: str, module: str, extra_env: dict[str, str]) -> tuple[int, bool]:
    """(threads of the process, whether OPENBLAS_NUM_THREADS is set) after importing ``module``
    in a fresh process whose sys.argv[0] is ``argv0``."""
    code = (f"import sys\nsys.argv = [{argv0!r}]\nimport os, {module}\n"
            "print(len(os.listdir('/proc/self/task')), 'OPENBLAS_NUM_THREADS' in os.environ)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT / "src"), "PATH": "", **extra_env}, cwd=ROOT)
    threads, left = out.stdout.split()
    return int(threads), left == "True"


LINUX_PROC = pytest.mark.skipif(not Path("/proc/self/task").is_dir(),
                                reason="counts a process's threads through Linux's /proc")


@LINUX_PROC
def test_the_command_line_loads_openblas_with_one_thread_and_leaves_the_environment_alone() -> None:
    # the stldecomp console script: OpenBLAS starts no worker thread, and the variable that
    # told it so is gone again (the processes the command starts keep their defaults)
    assert _threads_after("/usr/bin/stldecomp", "stldecomp", {}) == (1, False)
    # a user's own setting wins, and stays
    assert _threads_after("/usr/bin/stldecomp", "stldecomp", {"OPENBLAS_NUM_THREADS": "2"}) == (
        _threads_after("-c", "numpy", {"OPENBLAS_NUM_THREADS": "2"})[0], True)


@LINUX_PROC
def test_a_program_importing_the_library_keeps_numpys_own_blas_threads() -> None:
    assert _threads_after("-c", "stldecomp", {}) == _threads_after("-c", "numpy", {})


def test_reading_a_file_with_polytopes_does_not_import_scipy_optimize(tmp_path) -> None:
    from stldecomp.generate import generate_scenario

    path = tmp_path / "s.yaml"
    scenario = generate_scenario(30, dim=2, seed=4)
    assert any(t.predicate.kind == "halfspaces" for t in scenario.tasks)
    scenario.save(path)
    code = (f"import sys\nfrom stldecomp import load_scenario\ns = load_scenario({str(path)!r})\n"
            "print(len(s.tasks), 'scipy.optimize' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT / "src"), "PATH": ""}, cwd=ROOT)
    count, imported = out.stdout.split()
    assert int(count) == len(scenario.tasks) and imported == "False"


def test_decompose_loads_no_networkx_nor_scipy_optimize() -> None:
    """The paths of eq. 12 come from G_c as neighbour sets (the same shortest paths as on a
    networkx graph), and reading the polytopes needs no scipy.optimize (stldecomp.lp)."""
    code = ("import sys\nfrom stldecomp import cli\n"
            f"sys.argv = ['stldecomp', 'decompose', {str(PAPER)!r}, '-o', sys.argv[1], '--quiet']\n"
            "try:\n    cli.main()\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('networkx', 'scipy.optimize', 'pydantic', 'matplotlib') if m in sys.modules))")
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", code, str(Path(tmp) / "out.yaml")], capture_output=True,
                             text=True, check=True, env={"PYTHONPATH": str(ROOT / "src"), "PATH": ""}, cwd=ROOT)
        assert (Path(tmp) / "out.yaml").is_file()
    assert out.stdout.strip().splitlines()[-1] == "[]"
