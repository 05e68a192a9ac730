"""The solver contract: one status vocabulary and one result record for every solver.

Every program this package solves -- eq. 12 on any backend, and the small programs of
:mod:`stldecomp.geometry`, :mod:`stldecomp.conflicts` and :mod:`stldecomp.satisfiability` --
reports a :class:`SolverStatus` (Clarabel's vocabulary, the most detailed of the three
solvers) and, for eq. 12, a :class:`SolverResult`. A solver's own words ("Solve_Succeeded",
"optimal_inaccurate") are mapped once, in the module of that solver, and kept as
``raw_status`` for the report. Callers decide by ``status.solved`` and
``status.infeasible``, never by matching text.

>>> SolverStatus.from_clarabel("PrimalInfeasible").infeasible
True
>>> SolverStatus.ALMOST_SOLVED.solved
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

__all__ = ["SolverResult", "SolverStatus"]


class SolverStatus(Enum):
    """How a solve ended; the values are the words written to a decomposition's info."""

    SOLVED = "Solved"
    ALMOST_SOLVED = "AlmostSolved"
    INFEASIBLE = "Infeasible"
    ALMOST_INFEASIBLE = "AlmostInfeasible"
    UNBOUNDED = "Unbounded"
    ALMOST_UNBOUNDED = "AlmostUnbounded"
    MAX_ITERATIONS = "MaxIterations"
    MAX_TIME = "MaxTime"
    NUMERICAL_ERROR = "NumericalError"
    INSUFFICIENT_PROGRESS = "InsufficientProgress"
    FAILED = "Failed"

    @property
    def solved(self) -> bool:
        """An optimal point was found (to the solver's tolerance, or nearly)."""
        return self in (SolverStatus.SOLVED, SolverStatus.ALMOST_SOLVED)

    @property
    def infeasible(self) -> bool:
        """The solver proved (or nearly proved) that no point satisfies the constraints."""
        return self in (SolverStatus.INFEASIBLE, SolverStatus.ALMOST_INFEASIBLE)

    @property
    def stalled(self) -> bool:
        """Stopped with neither an answer nor a certificate: worth another formulation."""
        return self in (SolverStatus.MAX_ITERATIONS, SolverStatus.NUMERICAL_ERROR,
                        SolverStatus.INSUFFICIENT_PROGRESS)

    @staticmethod
    def from_clarabel(word: str) -> SolverStatus:
        """Clarabel's ``SolverStatus`` name as a status (Clarabel's "dual infeasible" is an
        unbounded primal)."""
        return _CLARABEL.get(word, SolverStatus.FAILED)


_CLARABEL: dict[str, SolverStatus] = {
    "Solved": SolverStatus.SOLVED,
    "AlmostSolved": SolverStatus.ALMOST_SOLVED,
    "PrimalInfeasible": SolverStatus.INFEASIBLE,
    "AlmostPrimalInfeasible": SolverStatus.ALMOST_INFEASIBLE,
    "DualInfeasible": SolverStatus.UNBOUNDED,
    "AlmostDualInfeasible": SolverStatus.ALMOST_UNBOUNDED,
    "MaxIterations": SolverStatus.MAX_ITERATIONS,
    "MaxTime": SolverStatus.MAX_TIME,
    "NumericalError": SolverStatus.NUMERICAL_ERROR,
    "InsufficientProgress": SolverStatus.INSUFFICIENT_PROGRESS,
}


@dataclass(frozen=True)
class SolverResult:
    """What a backend returns for eq. 12: the status, the point and the certificate.

    Parameters
    ----------
    status : the common status.
    raw_status : the solver's own word for it (for reports).
    x : values of the problem's variables (length ``Problem.num_vars``; NaN if none).
    objective : Σ (Π ν)^-1 of eq. 12a at ``x`` (unscaled; NaN without a point).
    dual_objective : the dual bound (NaN when the solver gives no certificate).
    iterations : solver iterations (of every attempt).
    solve_time : the solver's own time in seconds (of every attempt; building excluded).
    """

    status: SolverStatus
    raw_status: str
    x: NDArray[np.float64] = field(repr=False)
    objective: float
    dual_objective: float
    iterations: int
    solve_time: float

    @property
    def solved(self) -> bool:
        return self.status.solved

    @property
    def duality_gap(self) -> float:
        """|primal - dual objective| relative to max(1, |primal|); NaN without a certificate."""
        if math.isnan(self.dual_objective) or math.isnan(self.objective):
            return float("nan")
        return abs(self.objective - self.dual_objective) / max(1.0, abs(self.objective))

    @staticmethod
    def empty() -> SolverResult:
        """The result of a program without variables (nothing to decompose)."""
        return SolverResult(SolverStatus.SOLVED, "Solved", np.zeros(0), 0.0, 0.0, 0, 0.0)
