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

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..conic import ConicProgram
from ..geometry import Aff, add_point_in, set_depth
from ..predicates import Predicate
from ..tasks import TIME_EPS, AgentId, Eventually, Task, end_points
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
    #: Witness points that the speed bound pins to the initial state (an instant at t = 0,
    #: as in a re-decomposition from the current state): reported as that state exactly,
    #: not as the solver's value within its tolerance of it.
    pinned: dict[tuple[int, AgentId], tuple[float, ...]] = field(default_factory=dict)

    def positions(self, x: np.ndarray) -> dict[float, dict[AgentId, tuple[float, ...]]]:
        out: dict[float, dict[AgentId, tuple[float, ...]]] = {t: {} for t in self.times}
        for (k, agent), idx in self.index.items():
            fixed = self.pinned.get((k, agent))
            out[self.times[k]][agent] = fixed if fixed is not None else tuple(float(v) for v in x[idx])
        return out


def _polytope_depths(preds: list[Predicate], cap: float) -> list[float]:
    """:func:`set_depth` of many bounded polytopes, as one LP of independent blocks.

    max Σ_k t_k subject to A_k z_k + t_k <= b_k and t_k <= cap: the blocks share no variable,
    so each t_k is the depth of its polytope (one solve instead of one per polytope).
    Falls back to one LP per polytope if the joint solve fails.
    """
    if not preds:
        return []
    prog = ConicProgram()
    ts = []
    for pred in preds:
        z = prog.variables(pred.dim)
        t = int(prog.variables(1)[0])
        add_point_in(prog, pred, Aff.var(z), margin_var=t)
        ts.append(t)
    t_idx = np.asarray(ts)
    prog.add_le(np.arange(len(ts)), t_idx, np.ones(len(ts)), np.full(len(ts), cap))
    prog.minimise(t_idx, -1.0)
    sol = prog.solve()
    if not sol.solved:
        return [set_depth(p, cap) for p in preds]
    return [min(float(v), cap) for v in sol.x[t_idx]]


@dataclass(frozen=True)
class _Span:
    """An item's active interval, all that :func:`end_points` reads."""

    active_interval: tuple[float, float]


def _active_interval(obj: Task | SubTask) -> tuple[float, float]:
    """[a, b] for G, [t̄, t̄] for F (a sub-task's F is already pinned to t̄, eq. 10a)."""
    if isinstance(obj, Task):
        return obj.active_interval
    op = obj.operator
    if isinstance(op, Eventually):
        return (op.target, op.target)
    return (op.a, op.b)


def add_witness_constraints(
    problem: Problem, margin: float = WITNESS_MARGIN, extra: Sequence[Task] = ()
) -> WitnessLayout:
    """Add witness variables and relations for every task of ψ̄ at every end point.

    Relations are added instant by instant, in the order of the scenario's kept tasks, the
    ``extra`` tasks (requirements that are not part of ψ̄, such as the link requirements of
    :mod:`.links`) and then the sub-tasks; witness variables are allocated on first use in
    that order.
    """
    scenario = problem.scenario
    n = scenario.dim
    decomposed = set(problem.paths)
    kept = [t for t in scenario.tasks if t.id not in decomposed] + list(extra)
    items: list[Task | SubTask] = [*kept, *problem.subtasks]
    spans = [_active_interval(obj) for obj in items]
    times = end_points([_Span(span) for span in spans])  # type: ignore[misc]  # duck-typed: reads active_interval
    lo = np.asarray([span[0] for span in spans], dtype=float).reshape(-1)
    hi = np.asarray([span[1] for span in spans], dtype=float).reshape(-1)
    depths = _kept_depths(kept)
    ends = [(obj.agents if isinstance(obj, Task) else obj.edge) for obj in items]
    boxes = {st.id: (Aff.var(st.p), Aff.var(st.nu)) for st in problem.subtasks}
    index: dict[tuple[int, AgentId], np.ndarray] = {}
    ones, pair = np.ones((n, 1)), np.hstack([np.ones((n, 1)), -np.ones((n, 1))])
    zero = np.zeros(n)
    relations = problem.relations

    def w(k: int, agent: AgentId) -> np.ndarray:
        idx = index.get((k, agent))
        if idx is None:
            idx = np.arange(problem.num_vars, problem.num_vars + n, dtype=np.int64)
            problem.num_vars += n
            index[(k, agent)] = idx
        return idx

    pinned_start = scenario.max_speed is not None and bool(times) and abs(times[0]) <= TIME_EPS
    for k, t in enumerate(times):
        at = f"at t={t:g}"
        # At t = 0 the speed bound pins the witness to x(0): the tasks already required then
        # (G tasks in progress when re-decomposing) need h(x(0)) >= 0, no room beyond it.
        room = 0.0 if (k == 0 and pinned_start) else 1.0
        for item in np.flatnonzero((lo - TIME_EPS <= t) & (t <= hi + TIME_EPS)):
            obj = items[item]
            agents = ends[item]
            first = w(k, agents[0])
            if len(agents) == 2:
                # z = w_k[j] - w_k[i], as Aff.var(w_j) + (-Aff.var(w_i))
                z = Aff(np.array((w(k, agents[1]), first)).T, pair, zero)
            else:
                z = Aff(first[:, None], ones, zero)
            if isinstance(obj, Task):
                relations.append(PointInSet(obj.predicate, z, room * margin * depths[id(obj.predicate)],
                                            f"witness {obj.id} {at}", (obj.id,)))
            else:
                center, size = boxes[obj.id]
                relations.append(PointInBox(z, center, size, room * margin,
                                            f"witness {obj.id} {at}", (obj.parent,)))
    if scenario.max_speed is not None:
        _speed_relations(problem, index, times)
    pinned = ({key: tuple(float(v) for v in scenario.agents[key[1]]) for key in index if key[0] == 0}
              if pinned_start else {})
    return WitnessLayout(tuple(times), index, pinned)


def _kept_depths(kept: list[Task]) -> dict[int, float]:
    """set_depth of every kept set (keyed by id of the predicate), the unbounded ones at the
    largest depth among the bounded sets (or 1)."""
    bounded = [t.predicate for t in kept if t.predicate.is_bounded]
    polytopes: dict[int, Predicate] = {}
    for pred in bounded:
        if pred.closed_depth() is None:
            polytopes.setdefault(id(pred), pred)
    uncapped = dict(zip(polytopes, _polytope_depths(list(polytopes.values()), 1e6)))

    def depth(pred: Predicate, cap: float) -> float:
        if pred.closed_depth() is not None:
            return set_depth(pred, cap)
        if not pred.is_bounded:
            return cap
        return min(uncapped[id(pred)], cap)

    reference = max((depth(p, 1e6) for p in bounded), default=1.0)
    return {id(t.predicate): depth(t.predicate, reference) for t in kept}


def _speed_relations(problem: Problem, index: dict, times: list[float]) -> None:
    """||w_{k+1} - w_k||_inf <= v Δt from x(0): a box of half-size v Δt around the last point."""
    scenario = problem.scenario
    v = float(scenario.max_speed)  # type: ignore[arg-type]
    n = scenario.dim
    by_agent: dict[AgentId, list[int]] = {}
    for (k, agent) in index:
        by_agent.setdefault(agent, []).append(k)
    ones, zero, no_cols, no_vals = np.ones((n, 1)), np.zeros(n), np.zeros((n, 0), np.int64), np.zeros((n, 0))
    labels = [f"up to t={t:g}" for t in times]
    reaches: dict[float, Aff] = {}  # the box size for each Δt, made once: Aff.constant(2 v Δt)
    for agent, ks in by_agent.items():
        ks.sort()
        prev_t, prev = 0.0, Aff.constant(scenario.agents[agent])
        for k in ks:
            cur = Aff(index[(k, agent)][:, None], ones, zero)  # Aff.var
            reach = 2.0 * v * (times[k] - prev_t)
            size = reaches.get(reach)
            if size is None:
                size = reaches[reach] = Aff(no_cols, no_vals, np.full(n, reach))
            problem.relations.append(PointInBox(cur, prev, size, 0.0, f"speed of {agent} {labels[k]}", ()))
            prev_t, prev = times[k], cur
