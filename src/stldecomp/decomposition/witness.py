"""Witness mode: prevent every conflict by proving ψ̄ satisfiable inside the program.

Beyond the paper (Sec. V gives four sufficient patterns, Lemmas 2-5 four sufficient
constraints): the end-point argument of :mod:`stldecomp.satisfiability` makes joint
satisfiability of the G part exact, and it is convex in the box parameters. So eq. 12 gets
extra variables w_k[i], a witness position of every agent i at every end point t_k of ψ̄,
and for every task of ψ̄ active at t_k

* a kept task (independent on x_i, or collaborative on e_ij): h(w_k[j] - w_k[i]) >= δ_B,
* a parametric sub-task on e_rs: w_k[s] - w_k[r] in H(p_rs, ν_rs) with room
  ``WITNESS_MARGIN`` * ν_rs / 2 on every side (linear in p, ν and w),

and, when the scenario sets ``max_speed``, ||w_{k+1}[i] - w_k[i]||_inf <= v (t_{k+1} - t_k)
from the initial states. A feasible program gives a ψ̄ that is satisfiable (the witness,
joined by straight lines, satisfies it with every set containing the relative state with
room to spare), which rules out conflicts of all four types and the ones they miss. The
constraints only ask boxes to contain a point, not to lie inside other sets, so this mode
is less conservative than Lemmas 2-5.

The margin δ_B of a kept set B is ``WITNESS_MARGIN`` times its depth max_z h(z) (r for a
ball, min ν/2 for a box, the Chebyshev depth for a polytope); an unbounded set uses the
largest depth among the bounded sets of the scenario (or 1). Sets that merely touch at the
witness are degenerate: a controller could not hold them, and rounding could break them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import Aff, intersection_depth
from ..predicates import Ball, Box, Predicate
from ..tasks import AgentId, Task, end_points
from .problem import PointInBox, PointInSet, Problem, SubTask

__all__ = ["WITNESS_MARGIN", "WitnessLayout", "add_witness_constraints", "set_depth"]

#: Room δ kept inside every set at the witness, as a fraction of the set's depth (kept sets)
#: or of the half-size of the box (sub-task boxes).
WITNESS_MARGIN: float = 0.05


@dataclass(frozen=True)
class WitnessLayout:
    """Where the witness lives in the variable vector: (instant index, agent) -> indices."""

    times: tuple[float, ...]
    index: dict[tuple[int, AgentId], np.ndarray]

    def positions(self, x: np.ndarray) -> dict[float, dict[AgentId, tuple[float, ...]]]:
        out: dict[float, dict[AgentId, tuple[float, ...]]] = {t: {} for t in self.times}
        for (k, agent), idx in self.index.items():
            out[self.times[k]][agent] = tuple(float(v) for v in x[idx])
        return out


def set_depth(pred: Predicate, cap: float) -> float:
    """max_z h(z): how deep the set is (capped at ``cap`` for unbounded sets)."""
    if isinstance(pred, Ball):
        return pred.radius
    if isinstance(pred, Box):
        return float(min(pred.size)) / 2.0
    if not pred.is_bounded:
        return cap
    depth, _ = intersection_depth([pred], cap=cap)
    return min(depth, cap)


def add_witness_constraints(problem: Problem, margin: float = WITNESS_MARGIN) -> WitnessLayout:
    """Add witness variables and relations for every task of ψ̄ at every end point."""
    scenario = problem.scenario
    n = scenario.dim
    decomposed = set(problem.paths)
    kept = [t for t in scenario.tasks if t.id not in decomposed]
    # Each item: (task-like with agents and activity, kind, payload)
    items: list[tuple[Task | SubTask, str]] = [(t, "kept") for t in kept]
    items += [(st, "sub") for st in problem.subtasks]
    proxies = [_as_task(obj) for obj, _ in items]
    times = end_points(proxies)
    bounded = [t.predicate for t in kept if t.predicate.is_bounded]
    depths: dict[int, float] = {}
    reference = max((set_depth(p, 1e6) for p in bounded), default=1.0)
    index: dict[tuple[int, AgentId], np.ndarray] = {}

    def w(k: int, agent: AgentId) -> np.ndarray:
        key = (k, agent)
        if key not in index:
            index[key] = problem.new_vars(n)
        return index[key]

    for k, t in enumerate(times):
        for (obj, kind), proxy in zip(items, proxies):
            if not proxy.is_active_at(t):
                continue
            agents = proxy.agents
            z = Aff.var(w(k, agents[0]))
            if len(agents) == 2:
                z = Aff.var(w(k, agents[1])) + (-z)
            if kind == "kept":
                task = obj
                assert isinstance(task, Task)
                key = id(task.predicate)
                if key not in depths:
                    depths[key] = set_depth(task.predicate, reference)
                problem.relations.append(PointInSet(task.predicate, z, margin * depths[key],
                                                    f"witness {task.id} at t={t:g}", (task.id,)))
            else:
                st = obj
                assert isinstance(st, SubTask)
                problem.relations.append(PointInBox(z, Aff.var(st.p), Aff.var(st.nu), margin,
                                                    f"witness {st.id} at t={t:g}", (st.parent,)))
    if scenario.max_speed is not None:
        _speed_relations(problem, index, times)
    return WitnessLayout(tuple(times), index)


def _as_task(obj: Task | SubTask) -> Task:
    if isinstance(obj, Task):
        return obj
    return Task(obj.operator, Box(np.zeros(len(obj.p)), np.ones(len(obj.p))), edge=obj.edge, id=obj.id)


def _speed_relations(problem: Problem, index: dict, times: list[float]) -> None:
    """||w_{k+1} - w_k||_inf <= v Δt from x(0): a box of half-size v Δt around the last point."""
    scenario = problem.scenario
    v = float(scenario.max_speed)  # type: ignore[arg-type]
    n = scenario.dim
    by_agent: dict[AgentId, list[int]] = {}
    for (k, agent) in index:
        by_agent.setdefault(agent, []).append(k)
    for agent, ks in by_agent.items():
        ks.sort()
        prev_t, prev = 0.0, Aff.constant(scenario.agents[agent])
        for k in ks:
            cur = Aff.var(index[(k, agent)])
            reach = 2.0 * v * (times[k] - prev_t)
            problem.relations.append(
                PointInBox(cur, prev, Aff.constant(np.full(n, reach)), 0.0,
                           f"speed of {agent} up to t={times[k]:g}", ())
            )
            prev_t, prev = times[k], cur
