"""The solver backends of eq. 12: one contract, one registry.

A backend is a module of this package that defines ``BACKEND``, a :class:`SolverBackend`: a
name, a line of description and ``solve(problem) -> SolverResult``
(:class:`~stldecomp.solvers.SolverResult`, with the common :class:`~stldecomp.solvers.
SolverStatus`). :data:`BACKEND_MODULES` maps each name to its module; the module is imported
on first use, so that listing the backends (``stldecomp decompose --help``) imports no solver.
The CLI, the tests and the benchmarks read the names from here.

Adding a backend: write ``decomposition/<name>_backend.py`` with ``BACKEND = SolverBackend(...)``
whose ``solve`` turns the :class:`~.problem.Problem` (variables, ``relations``,
``lower_bounds``, the objective Σ (Π ν)^-1 over ``nu_indices``) into the solver's program and
maps the solver's statuses to :class:`~stldecomp.solvers.SolverStatus`; add its name to
:data:`BACKEND_MODULES`. ``tests/test_backends.py`` then runs it against the others.

>>> backend_names()
('clarabel', 'cvxpy', 'ipopt')
>>> get_backend("clarabel").name
'clarabel'
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from typing import TYPE_CHECKING

from ..solvers import SolverResult

if TYPE_CHECKING:
    from .problem import Problem

__all__ = ["BACKEND_MODULES", "DEFAULT_BACKEND", "SolverBackend", "backend_names", "get_backend"]


@dataclass(frozen=True)
class SolverBackend:
    """A solver stack for eq. 12: ``solve`` maps a :class:`~.problem.Problem` to a result."""

    name: str
    description: str
    solve: Callable[[Problem], SolverResult]


#: Backend name -> the module (in this package) that defines its ``BACKEND``.
BACKEND_MODULES: dict[str, str] = {
    "clarabel": "clarabel_backend",
    "cvxpy": "cvxpy_backend",
    "ipopt": "ipopt_backend",
}

#: The backend used when none is named.
DEFAULT_BACKEND: str = "clarabel"


def backend_names() -> tuple[str, ...]:
    """The names of the registered backends, default first."""
    return tuple(BACKEND_MODULES)


def get_backend(name: str) -> SolverBackend:
    """The backend called ``name``; ValueError naming the known ones otherwise."""
    module = BACKEND_MODULES.get(name)
    if module is None:
        known = ", ".join(repr(n) for n in BACKEND_MODULES)
        raise ValueError(f"unknown backend {name!r}: expected one of {known}")
    qualified = f"{__package__}.{module}"
    # the module once imported is in sys.modules: a dict lookup instead of importlib's machinery
    # (which is a noticeable part of a small program's solve stage)
    backend: SolverBackend = (sys.modules.get(qualified) or import_module(qualified)).BACKEND
    return backend
