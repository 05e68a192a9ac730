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
3. **Speed between blocks.** The speed bound between the consecutive blocks of every agent
   is written into the program or checked on its answer (:func:`~.witness.slow_links`, in
   floating point, to the solver's accuracy), by the ``strategy`` of
   :func:`solve_two_stage`: all links at once, or unlinked first with the broken ones
   repaired. With every link kept, the answer is an answer of the witness program itself
   (the same relations at the same points): a valid certificate.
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
from dataclasses import dataclass, replace

import numpy as np

from ..scenario import Scenario
from ..solvers import SolverResult
from ..tasks import AgentId
from .blocks import BlockSolution
from .links import add_range_relations
from .problem import Problem, build_problem
from .witness import (
    WITNESS_MARGIN,
    BlockLink,
    WitnessLayout,
    add_block_links,
    add_witness_constraints,
    block_links,
    slow_links,
)

__all__ = [
    "LINK_ROUNDS",
    "OPTIMALITY_TOL",
    "REPAIR_MIN_LINKS",
    "STRATEGIES",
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
#: How :func:`solve_two_stage` writes the links between blocks (its ``strategy``).
STRATEGIES: tuple[str, ...] = ("auto", "repair", "linked", "rounds")
#: ``strategy="auto"`` repairs (unlinked first) above this many links between blocks and links
#: them all at once up to it: the linked program's factorisation grows faster than linearly
#: (3,000 agents 3-D, 4,179 links: repair 5.9 s, linked 6.8 s of CPU), while below a few
#: thousand links the one linked solve is as fast or faster (1,000 agents: 1.3-1.6 s both).
REPAIR_MIN_LINKS: int = 3000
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
                    rounds: int = LINK_ROUNDS, strategy: str = "auto") -> TwoStage:
    """Stages 1-4 of the module docstring on ``scenario`` (in the program's units) and ``paths``.

    ``strategy`` says how the links between blocks are written (docs/performance.md has the
    measurements that chose the default):

    * ``"auto"`` (default): ``"linked"`` up to :data:`REPAIR_MIN_LINKS` links between blocks,
      ``"repair"`` above;
    * ``"repair"``: unlinked first; if the answer breaks links, the agents with a
      broken link get all their links and are solved again with every other agent's witness
      held where it was (which splits the program into small parts); if that does not give
      an answer at the bound, everything linked;
    * ``"linked"``: every link written from the start (one solve of the linked program);
    * ``"rounds"``: unlinked first, then the broken links added round by round (up to
      ``rounds``), each round solving the components they join.
    """
    from .clarabel_backend import solve_clarabel_blocks

    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}: expected one of {', '.join(STRATEGIES)}")
    margin = WITNESS_MARGIN if witness_margin is None else witness_margin
    t = time.perf_counter()
    bound_problem = build_problem(scenario, paths)
    link_tasks = add_range_relations(bound_problem)
    restricted = _copy(bound_problem)
    layout = add_witness_constraints(restricted, margin, extra=link_tasks, held=True)
    every = block_links(layout)
    if strategy == "auto":
        strategy = "linked" if len(every) <= REPAIR_MIN_LINKS else "repair"
    written: set[tuple[AgentId, int]] = set()

    def link(chosen: list[BlockLink]) -> np.ndarray:
        new = [lk for lk in chosen if (lk.agent, lk.block) not in written]
        written.update((lk.agent, lk.block) for lk in new)
        return add_block_links(restricted, layout, new)

    if strategy == "linked":
        link(every)
    built = time.perf_counter() - t
    t = time.perf_counter()
    bound, _ = solve_clarabel_blocks(bound_problem)
    solved = time.perf_counter() - t
    solver = bound.solve_time
    if not bound.solved:
        return TwoStage("fallback", float("nan"), float("nan"),
                        f"eq. 12 alone did not solve ({bound.raw_status})", build=built, solve=solved)
    limit = bound.objective * (1.0 + tol)
    answer: BlockSolution | None = None
    changed: np.ndarray | None = None
    fixed: np.ndarray | None = None
    values: np.ndarray | None = None
    round_ = 0
    while True:
        t = time.perf_counter()
        result, answer = solve_clarabel_blocks(restricted, answer, changed, fixed, values)
        solved += time.perf_counter() - t
        solver += result.solve_time
        t = time.perf_counter()
        slow = slow_links(layout, result.x) if result.solved else []
        repairing, fixed, changed, values = fixed is not None, None, None, None
        # Links only add constraints: an infeasible answer, or one above the bound that keeps
        # every link, cannot be mended by linking more.
        done = not result.solved or not slow or len(written) == len(every)
        if strategy == "repair" and repairing and (slow or not result.solved or result.objective > limit):
            link(every)  # the repair gave no answer at the bound: everything linked, once
            answer, done = None, False
        elif done or (strategy == "rounds" and round_ == rounds) or strategy == "linked":
            built += time.perf_counter() - t
            break
        elif strategy == "repair":
            broken = {lk.agent for lk in slow}
            link([lk for lk in every if lk.agent in broken])
            held = [idx for (_, agent), idx in layout.index.items() if agent not in broken]
            free = [idx for (_, agent), idx in layout.index.items() if agent in broken]
            fixed = np.unique(np.concatenate(held)) if held else np.zeros(0, np.int64)
            changed = np.unique(np.concatenate(free))
            values = result.x
        else:
            changed = link(slow)
        round_ += 1
        built += time.perf_counter() - t
    links = len(written)
    if not result.solved:
        return TwoStage("fallback", bound.objective, float("nan"),
                        f"the restricted program did not solve ({result.raw_status})",
                        links=links, rounds=round_, build=built, solve=solved)
    if slow:
        return TwoStage("fallback", bound.objective, result.objective,
                        f"{len(slow)} links between blocks still broken after {round_} rounds",
                        links=links, rounds=round_, build=built, solve=solved)
    if not result.objective <= limit:
        gap = (result.objective - bound.objective) / abs(bound.objective)
        return TwoStage("fallback", bound.objective, result.objective,
                        f"the restricted optimum is {gap:.1e} above the lower bound of eq. 12 "
                        f"(tolerance {tol:g})", links=links, rounds=round_, build=built, solve=solved)
    # the solver's own time of every stage, as the coupled path reports its one solve
    result = replace(result, solve_time=solver)
    return TwoStage("linked" if links else "unlinked", bound.objective, result.objective, links=links,
                    rounds=round_, problem=restricted, layout=layout, result=result, build=built,
                    solve=solved)
