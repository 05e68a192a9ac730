"""The two-stage certified solve of the witness program (issue 15, item 1).

The witness program (eq. 12 with the relations of :mod:`.witness`) is one program over space
and time: the speed bound links every agent's witness points from instant to instant, and
the tasks link the agents, so its KKT system is a (space x time) mesh whose factorisation
grows faster than linearly (``docs/performance.md``). Its optimum, though, is almost always
the optimum of eq. 12 alone: the witness relations ask boxes to contain a point, which
they rarely constrain. So:

1. **Lower bound.** Eq. 12 alone (with the range relations of :mod:`.links`) is a
   relaxation of the witness program, so its optimum L is a lower bound of the witness
   program's optimum. It is separable per decomposed task.
2. **Restricted program.** The witness program with every agent held still through each
   block of :func:`~.witness.witness_blocks` (one point per block, each relation once) and
   the speed bound from (t0, x0) to each block only. It splits into small independent
   components, solved batch by batch (:mod:`.blocks`).
3. **Speed between blocks.** The answer is checked against the speed bound between the
   consecutive blocks of every agent (:func:`~.witness.slow_links`, in floating point, no
   tolerance); the links it breaks are added and the program is solved again, up to
   :data:`LINK_ROUNDS` times. With every link kept, the answer is an answer of the witness
   program itself (the same relations at the same points): a valid certificate.
4. **Accept or fall back.** If its objective R is within :data:`OPTIMALITY_TOL` (relative)
   of L, then L <= optimum <= R says the answer is optimal for the witness program within
   that tolerance, and it is taken. Otherwise (R above L, the restricted program
   infeasible, a solver failure) the coupled witness program is solved as before, and an
   infeasible program is diagnosed by the same path as before.

The exact certificate and :func:`stldecomp.verify` do not depend on which path was taken:
they check the returned boxes and witness as they check any other.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..scenario import Scenario
from ..solvers import SolverResult
from ..tasks import AgentId
from .blocks import BlockSolution
from .links import add_range_relations
from .problem import Problem, build_problem
from .witness import (
    WITNESS_MARGIN,
    WitnessLayout,
    add_block_links,
    add_witness_constraints,
    block_links,
    slow_links,
)

__all__ = [
    "LINK_ROUNDS",
    "OPTIMALITY_TOL",
    "TWO_STAGE_MIN_SUBTASKS",
    "TwoStage",
    "solve_two_stage",
]

#: The restricted answer is accepted as optimal when its objective exceeds the lower bound of
#: eq. 12 alone by at most this fraction of the bound.
OPTIMALITY_TOL: float = 1e-6
#: How many times the links between blocks that an answer breaks are added and the program
#: solved again before falling back to the coupled program.
LINK_ROUNDS: int = 8
#: ``decompose(method="auto")`` takes the two-stage path from this many sub-tasks on; below
#: it the coupled program is cheaper than three small solves (measured, docs/performance.md).
TWO_STAGE_MIN_SUBTASKS: int = 60


@dataclass(frozen=True)
class TwoStage:
    """What the two-stage solve did.

    ``path`` is ``"unlinked"`` (accepted with blocks unlinked), ``"linked"`` (accepted after
    adding ``links`` links between blocks) or ``"fallback"`` (not accepted: ``reason`` says
    why, and ``problem``/``result``/``layout`` are None). ``bound`` is the optimum of eq. 12
    alone (NaN if it did not solve), ``objective`` the restricted program's (NaN if none),
    ``build``/``solve`` the seconds spent building and solving the stages.
    """

    path: str
    bound: float
    objective: float
    reason: str = ""
    links: int = 0
    rounds: int = 0
    problem: Problem | None = None
    layout: WitnessLayout | None = None
    result: SolverResult | None = None
    build: float = 0.0
    solve: float = 0.0

    @property
    def accepted(self) -> bool:
        return self.path != "fallback"

    @property
    def gap(self) -> float:
        """(R - L) / L: how far the restricted optimum is above the lower bound."""
        return (self.objective - self.bound) / abs(self.bound) if self.bound else self.objective - self.bound


def _copy(problem: Problem) -> Problem:
    return Problem(problem.scenario, problem.paths, list(problem.subtasks), list(problem.relations),
                   problem.num_vars, dict(problem.lower_bounds), list(problem.notes))


def solve_two_stage(scenario: Scenario, paths: dict[str, tuple[AgentId, ...]],
                    witness_margin: float | None = None, tol: float = OPTIMALITY_TOL,
                    rounds: int = LINK_ROUNDS, unlinked_first: bool = False) -> TwoStage:
    """Stages 1-4 of the module docstring on ``scenario`` (in the program's units) and ``paths``.

    ``unlinked_first`` solves the restricted program with its blocks unlinked first and adds
    only the links an answer breaks, round by round; by default every link between blocks is
    written from the start (one solve). Measured on generated scenarios, about a fifth of
    the links break unlinked, and each round then solves most of the program again: linking
    all at once was 1.6-2.5x faster (docs/performance.md).
    """
    from .clarabel_backend import solve_clarabel_blocks

    margin = WITNESS_MARGIN if witness_margin is None else witness_margin
    t = time.perf_counter()
    bound_problem = build_problem(scenario, paths)
    link_tasks = add_range_relations(bound_problem)
    restricted = _copy(bound_problem)
    layout = add_witness_constraints(restricted, margin, extra=link_tasks, held=True)
    links = 0
    if not unlinked_first:
        every = block_links(layout)
        add_block_links(restricted, layout, every)
        links = len(every)
    built = time.perf_counter() - t
    t = time.perf_counter()
    bound, _ = solve_clarabel_blocks(bound_problem)
    solved = time.perf_counter() - t
    if not bound.solved:
        return TwoStage("fallback", float("nan"), float("nan"),
                        f"eq. 12 alone did not solve ({bound.raw_status})", build=built, solve=solved)
    answer: BlockSolution | None = None
    changed: np.ndarray | None = None
    for round_ in range(rounds + 1):
        t = time.perf_counter()
        result, answer = solve_clarabel_blocks(restricted, answer, changed)
        solved += time.perf_counter() - t
        if not result.solved:
            return TwoStage("fallback", bound.objective, float("nan"),
                            f"the restricted program did not solve ({result.raw_status})",
                            links=links, rounds=round_, build=built, solve=solved)
        t = time.perf_counter()
        slow = slow_links(layout, result.x)
        if not slow:
            built += time.perf_counter() - t
            break
        if round_ == rounds:
            built += time.perf_counter() - t
            return TwoStage("fallback", bound.objective, result.objective,
                            f"{len(slow)} links between blocks still broken after {rounds} rounds",
                            links=links, rounds=round_, build=built, solve=solved)
        changed = add_block_links(restricted, layout, slow)
        links += len(slow)
        built += time.perf_counter() - t
    if not result.objective <= bound.objective * (1.0 + tol):
        gap = (result.objective - bound.objective) / abs(bound.objective)
        return TwoStage("fallback", bound.objective, result.objective,
                        f"the restricted optimum is {gap:.1e} above the lower bound of eq. 12 "
                        f"(tolerance {tol:g})", links=links, rounds=round_, build=built, solve=solved)
    return TwoStage("linked" if links else "unlinked", bound.objective, result.objective, links=links,
                    rounds=round_, problem=restricted, layout=layout, result=result, build=built,
                    solve=solved)
