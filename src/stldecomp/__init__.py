"""stldecomp: communication-constrained STL task decomposition through convex optimization.

Rewrites every collaborative STL task between agents that cannot communicate into sub-tasks
between 1-hop neighbours of the communication graph (Marchesini, Liu, Lindemann and
Dimarogonas), proves the result sound (ψ̄ ⇒ ψ) and conflict-free, and runs a distributed
controller on it.

Heavy modules (solvers, plotting) are imported on first use, so that ``import stldecomp`` and
the command line start fast.
"""

from __future__ import annotations

import os
import sys
from importlib import import_module
from itertools import pairwise
from typing import Any

#: Environment variables that set the thread count of numpy's BLAS; when the user sets none of
#: them, the command line loads OpenBLAS with one thread (:func:`_load_numpy`).
BLAS_THREAD_VARIABLES: tuple[str, ...] = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "GOTO_NUM_THREADS",
                                          "MKL_NUM_THREADS")


def _command_line() -> bool:
    """Whether this process is the ``stldecomp`` command line (its console script, or
    ``python -m stldecomp.cli``), as opposed to a program that imports the library."""
    argv = getattr(sys, "argv", None) or [""]
    orig = list(getattr(sys, "orig_argv", ()))
    return os.path.basename(argv[0]) == "stldecomp" or any(
        a == "-m" and b == "stldecomp.cli" for a, b in pairwise(orig))


def _load_numpy() -> None:
    """Load numpy, with a one-thread OpenBLAS when this process is the command line.

    OpenBLAS starts a worker per core when it loads, and each spins for a while before it
    sleeps: about 0.1 s of CPU time on 2 cores, a third of ``stldecomp check``, and more after
    every larger BLAS call, for arrays that are small here (docs/performance.md, issue 15). The
    command line owns its process, so it loads OpenBLAS single-threaded unless the user set
    one of BLAS_THREAD_VARIABLES; the variable is removed again at once, so that the processes
    it starts and the library in any other program keep their defaults.
    """
    if "numpy" in sys.modules or not _command_line() or any(v in os.environ for v in BLAS_THREAD_VARIABLES):
        return
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    try:
        import numpy  # noqa: F401 - loaded here, with the variable set
    finally:
        del os.environ["OPENBLAS_NUM_THREADS"]


_load_numpy()

from .check import CheckReport, check
from .errors import (
    ConflictError,
    DecompositionError,
    DisconnectedError,
    InfeasibleError,
    ScenarioError,
    StldecompError,
    UnboundedError,
)
from .predicates import Ball, Box, Polytope, Predicate
from .scenario import Scenario, load_scenario
from .tasks import Always, Eventually, Task

__version__ = "0.1.0"

# name -> module that defines it, imported lazily (PEP 562).
_LAZY = {
    "communication_graph": "stldecomp.graphs",
    "task_graph": "stldecomp.graphs",
    "decompose": "stldecomp.decomposition",
    "Decomposition": "stldecomp.decomposition",
    "verify": "stldecomp.verification",
    "Verdict": "stldecomp.verification",
    "simulate": "stldecomp.simulation",
    "SimulationResult": "stldecomp.simulation",
    "generate_scenario": "stldecomp.generate",
    "Trajectory": "stldecomp.stl",
}

__all__ = [
    "Always",
    "Ball",
    "Box",
    "CheckReport",
    "ConflictError",
    "Decomposition",
    "DecompositionError",
    "DisconnectedError",
    "Eventually",
    "InfeasibleError",
    "Polytope",
    "Predicate",
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "StldecompError",
    "Task",
    "Trajectory",
    "UnboundedError",
    "Verdict",
    "check",
    "communication_graph",
    "decompose",
    "generate_scenario",
    "load_scenario",
    "simulate",
    "task_graph",
    "verify",
    # (every name of _LAZY: imported on first use)
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'stldecomp' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value
