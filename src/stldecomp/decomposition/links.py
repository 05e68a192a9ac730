"""Connectivity-aware decomposition: ψ̄ keeps every link it relies on within range.

Under a range-limited communication model (``docs/communication.md``) a link (i, j) of G_c
exists only while ||x_j - x_i|| <= R. ψ̄ relies on a link when it carries a kept task or a
sub-task; a 1-hop controller needs it from the start until the last of those tasks ends
(t_last). Two kinds of relations keep it:

* every sub-task box on a link lies inside the ball ||e|| <= (1 - RANGE_MARGIN) R
  (a :class:`~stldecomp.decomposition.problem.BoxInSet` with a ball), so that satisfying the
  sub-task keeps the link in range;
* a *link requirement* G_[t_1, t_last] (||e_ij|| <= R) per relied-on link, t_1 the first end
  point of ψ̄, is added to the witness (it holds at every end point with the witness room
  ``WITNESS_MARGIN`` R, so the witness joined by straight lines keeps the link within range:
  the norm is convex). Before t_1 the straight line runs from x(0), within range since the
  link is in G_c at the start, to a witness point within range.

Paths only use links that can be kept (within range at the start and not stretched by their
own task, :meth:`Scenario.stretched_links`); :func:`stldecomp.verify` checks all of this
exactly.
"""

from __future__ import annotations

import numpy as np

from ..communication import RANGE_MARGIN
from ..geometry import Aff
from ..graphs import link_requirements
from ..predicates import Ball
from ..tasks import AgentId, Task
from .problem import SOUNDNESS_MARGIN, BoxInSet, Problem

__all__ = ["add_range_relations", "first_end_point", "range_box_relations", "relied_ends"]


def relied_ends(problem: Problem) -> list[tuple[AgentId, AgentId, float]]:
    """(i, j, end) of every kept collaborative task on a link and of every sub-task."""
    scenario = problem.scenario
    decomposed = set(problem.paths)
    out = [(t.edge[0], t.edge[1], t.interval[1]) for t in scenario.tasks
           if t.edge is not None and t.id not in decomposed and scenario.communicates(*t.edge)]
    out += [(st.edge[0], st.edge[1], st.operator.b) for st in problem.subtasks]
    return out


def first_end_point(problem: Problem) -> float:
    """t_1: the earliest instant at which some task of ψ̄ is required."""
    decomposed = set(problem.paths)
    starts = [t.active_interval[0] for t in problem.scenario.tasks if t.id not in decomposed]
    starts += [st.operator.a for st in problem.subtasks]
    return min(starts, default=0.0)


def add_range_relations(problem: Problem) -> list[Task]:
    """Boxes of sub-tasks inside the range ball; returns the link requirements for the witness.

    Does nothing (returns []) unless the scenario's communication model has a range.
    """
    scenario = problem.scenario
    model = scenario.network
    if model is None or model.range is None:
        return []
    R = model.range
    range_box_relations(problem, R)
    return link_requirements(scenario.dim, relied_ends(problem), first_end_point(problem), R)


def range_box_relations(problem: Problem, R: float) -> None:
    """Every sub-task box of ``problem`` inside the ball ||e|| <= (1 - RANGE_MARGIN) R."""
    ball = Ball(np.zeros(problem.scenario.dim), (1.0 - RANGE_MARGIN) * R)
    for st in problem.subtasks:
        problem.relations.append(
            BoxInSet(ball, Aff.var(st.p), Aff.var(st.nu), SOUNDNESS_MARGIN * 2.0 * R,
                     f"range {st.id}", (st.parent,)))
