"""Witness mode: prevent every conflict by proving ψ̄ satisfiable inside the program.

Beyond the paper (Sec. V gives four sufficient patterns, Lemmas 2-5 four sufficient
constraints): the end-point argument of :mod:`stldecomp.satisfiability` makes joint
satisfiability of the G part exact, and it is convex in the box parameters. So eq. 12 gets
extra variables w_k[i], a witness position of every agent i at every end point t_k of ψ̄,
and for every task of ψ̄ active at t_k

* a kept task (independent on x_i, or collaborative on e_ij): h(w_k[j] - w_k[i]) >= δ_B,
* a parametric sub-task on e_rs: w_k[s] - w_k[r] in H(p_rs, ν_rs) with room
  ``WITNESS_MARGIN`` * ν_rs / 2 on every side (linear in p, ν and w),

and ||w_{k+1}[i] - w_k[i]||_inf <= (1 - μ) v (t_{k+1} - t_k) from the start states (t0, x0),
with the speed bound v of the scenario (its ``max_speed`` or the default, always on) and the
plan's margin μ: the instants, the points and the links are those of the plan program
(:mod:`stldecomp.plan`), written here with the program's boxes instead of fixed sets. A feasible program gives a ψ̄ that is satisfiable (the witness,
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

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..conic import ConicProgram
from ..geometry import Aff, AffBatch, add_point_in, set_depth
from ..plan import PLAN_SPEED_MARGIN, PlanInstants, link_reach, plan_instants, speed_links
from ..predicates import Ball, Predicate
from ..tasks import TIME_EPS, AgentId, Eventually, Task
from .problem import InterleavedBatches, PointsInBoxes, PointsInSets, Problem, SubTask

__all__ = ["LINK_TOL", "WITNESS_MARGIN", "BlockLink", "WitnessLayout", "add_block_links", "add_witness_constraints",
           "block_links", "set_depth", "slow_links", "witness_blocks"]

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
    #: Held-still blocks (:func:`witness_blocks`): agent -> its blocks of instant indices, each
    #: sharing one witness point; empty for the witness program with a point per instant.
    blocks: Mapping[AgentId, tuple[tuple[int, ...], ...]] = field(default_factory=dict)
    #: (agent, Δt) -> (how far the witness may move the agent in Δt, whether in the 2-norm):
    #: :func:`stldecomp.plan.link_reach`, kept for the links between blocks (held blocks only).
    reach: Callable[[AgentId, float], tuple[float, bool]] | None = None

    def positions(self, x: np.ndarray) -> dict[float, dict[AgentId, tuple[float, ...]]]:
        """The witness w_k[i] of the solution ``x``: instant -> agent -> position."""
        out: dict[float, dict[AgentId, tuple[float, ...]]] = {t: {} for t in self.times}
        if not self.index:
            return out
        # One gather and one tolist for all points, instead of numpy calls per point (issue 15).
        values = x[np.concatenate(list(self.index.values()))].tolist()
        times = self.times
        start = 0
        for (k, agent), idx in self.index.items():
            stop = start + len(idx)
            out[times[k]][agent] = tuple(values[start:stop])
            start = stop
        for (k, agent), fixed in self.pinned.items():
            if (k, agent) in self.index:  # in place of the solver's value, in the same order
                out[times[k]][agent] = fixed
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


def _active_interval(obj: Task | SubTask) -> tuple[float, float]:
    """[a, b] for G, [t̄, t̄] for F (a sub-task's F is already pinned to t̄, eq. 10a)."""
    if isinstance(obj, Task):
        return obj.active_interval
    op = obj.operator
    if isinstance(op, Eventually):
        return (op.target, op.target)
    return (op.a, op.b)


def add_witness_constraints(
    problem: Problem,
    margin: float = WITNESS_MARGIN,
    t0: float = 0.0,
    x0: Mapping[AgentId, Sequence[float]] | None = None,
    speed_margin: float = PLAN_SPEED_MARGIN,
    extra: Sequence[Task] = (),
    held: bool = False,
) -> WitnessLayout:
    """Add plan variables and relations for every task of ψ̄ at every instant after t0.

    ``held`` writes the *restricted* program of the two-stage solve (:mod:`.twostage`): one
    witness point per agent and block of :func:`witness_blocks` (the agent holds still
    through the block), each task's relation once per block instead of once per instant,
    and the speed bound from (t0, x0) to each block only, blocks unlinked
    (:func:`add_block_links` links them). Every answer with linked blocks is an answer of
    the program with a point per instant (the same relations at the same points), so it
    is as valid a certificate.

    The instants, the agents that have a point at each, and the speed links from (t0, x0) at
    (1 - μ) v are those of the plan program (:func:`stldecomp.plan.plan_instants`,
    :func:`stldecomp.plan.speed_links`); here the sets of the sub-tasks are the program's
    boxes. Relations are added instant by instant, in the order of the scenario's kept tasks,
    the ``extra`` tasks (requirements that are not part of ψ̄, such as the link requirements
    of :mod:`.links`) and then the sub-tasks; plan variables are allocated on first use in
    that order.
    """
    scenario = problem.scenario
    n = scenario.dim
    decomposed = set(problem.paths)
    kept = [t for t in scenario.tasks if t.id not in decomposed] + list(extra)
    items: list[Task | SubTask] = [*kept, *problem.subtasks]
    ends = [(obj.agents if isinstance(obj, Task) else obj.edge) for obj in items]
    instants = plan_instants([_active_interval(obj) for obj in items], ends, t0)
    times = list(instants.times)
    depths = _kept_depths(kept, len(kept) - len(extra))
    index: dict[tuple[int, AgentId], np.ndarray] = {}
    # At t0 the speed link (Δt = 0) pins the points to x0: the tasks already required then
    # (G tasks in progress when re-decomposing) need h(x0) >= 0, no room beyond it.
    pinned_start = bool(times) and abs(times[0] - t0) <= TIME_EPS
    held_blocks = witness_blocks(instants, ends) if held else {}
    block_vars: dict[tuple[AgentId, int], np.ndarray] = {}
    if held:
        for agent, blocks in held_blocks.items():
            for m, ks in enumerate(blocks):
                idx = np.arange(problem.num_vars, problem.num_vars + n, dtype=np.int64)
                problem.num_vars += n
                block_vars[(agent, m)] = idx
                for k in ks:
                    index[(k, agent)] = idx

    # Every relation as (item, instant, room, label), in the order they are written.
    wanted: list[tuple[int, int, float, str]] = []
    if held:
        # One relation per item: its points are the same at all of its instants.
        first_k: dict[int, int] = {}
        last_k: dict[int, int] = {}
        for k, active in enumerate(instants.active):
            for item in active.tolist():
                first_k.setdefault(item, k)
                last_k[item] = k
        for item, k in first_k.items():
            lo, hi = times[k], times[last_k[item]]
            pinned_only = pinned_start and last_k[item] == 0
            wanted.append((item, k, 0.0 if pinned_only else 1.0, f"on [{lo:g}, {hi:g}]"))
    else:
        for k, t in enumerate(times):
            at = f"at t={t:g}"
            room = 0.0 if (k == 0 and pinned_start) else 1.0
            wanted += [(item, k, room, at) for item in instants.active[k].tolist()]
    _add_task_relations(problem, items, ends, wanted, index, margin, depths)
    start = dict(scenario.agents) if x0 is None else dict(x0)
    reach_of = link_reach(scenario, speed_margin)
    if held:
        _add_speed_links(problem, [(agent, idx, None, reach_of(agent, times[held_blocks[agent][m][0]] - instants.t0),
                                    f"speed of {agent} up to t={times[held_blocks[agent][m][0]]:g} (from t0)")
                                   for (agent, m), idx in block_vars.items()], start)
    else:
        _speed_relations(problem, index, instants, start, reach_of)
    pinned = ({key: tuple(float(v) for v in start[key[1]]) for key in index
               if (held_blocks[key[1]][0][0] == 0 and key[0] in held_blocks[key[1]][0]
                   if held else key[0] == 0)}
              if pinned_start else {})
    return WitnessLayout(tuple(times), index, pinned, held_blocks, reach_of if held else None)


def _add_task_relations(problem: Problem, items: Sequence[Task | SubTask], ends: Sequence[tuple[AgentId, ...]],
                        wanted: Sequence[tuple[int, int, float, str]],
                        index: dict[tuple[int, AgentId], np.ndarray], margin: float,
                        depths: Mapping[int, float]) -> None:
    """The relations of the tasks of ψ̄ at their witness points, for each (item, instant k,
    room, label) of ``wanted`` in that order:

    * a kept task on x_i or e_ij: h(z) >= room · margin · δ_B at z = w_k[i] or w_k[j] - w_k[i]
      (δ_B the depth of its set, ``depths``);
    * a sub-task on e_rs: z = w_k[s] - w_k[r] in H(p_rs, ν_rs) with room · margin · ν_rs / 2.

    Written as arrays: the kept tasks' relations as one :class:`~.problem.PointsInSets`, the
    sub-tasks' as one :class:`~.problem.PointsInBoxes`, joined by an
    :class:`~.problem.InterleavedBatches` that keeps the order of ``wanted``. The points
    w_k[i] not in ``index`` yet get variables here, in the order of first use (the first
    agent before the second), and are added to ``index``.
    """
    n = problem.scenario.dim
    R = len(wanted)
    if not R:
        return
    # The points first, in the order of the relations (the variables' numbering): each point
    # is its first variable (its n variables are consecutive).
    first_var: dict[tuple[int, AgentId], int] = {key: int(idx[0]) for key, idx in index.items()}
    fresh: list[tuple[int, AgentId]] = []
    base = problem.num_vars
    first: list[int] = []
    second: list[int] = []
    for item, k, _room, _at in wanted:
        agents = ends[item]
        for agent in agents:
            key = (k, agent)
            if key not in first_var:
                first_var[key] = base + n * len(fresh)
                fresh.append(key)
        first.append(first_var[(k, agents[0])])
        second.append(first_var[(k, agents[-1])])
    if fresh:
        points = np.arange(base, base + n * len(fresh), dtype=np.int64).reshape(len(fresh), n)
        problem.num_vars += n * len(fresh)
        index.update(zip(fresh, points))
    kept = len(items) - len(problem.subtasks)  # items: the kept tasks, then the sub-tasks
    item_of = np.array([entry[0] for entry in wanted], np.int64)
    two = [len(ends[entry[0]]) == 2 for entry in wanted]
    # z = w_k[j] - w_k[i] (terms w_j, w_i), or w_k[i] (one term, padded with a zero term)
    offsets = np.arange(n, dtype=np.int64)
    cols = np.empty((R, n, 2), np.int64)
    cols[:, :, 0] = np.array(second, np.int64)[:, None] + offsets
    cols[:, :, 1] = np.array(first, np.int64)[:, None] + offsets
    vals = np.empty((R, n, 2))
    vals[:, :, 0] = 1.0
    if all(two):
        vals[:, :, 1] = -1.0
    else:
        single = ~np.array(two)
        cols[single, :, 1] = 0
        vals[:, :, 1] = np.where(single, 0.0, -1.0)[:, None]
    zeros = np.zeros((R, n))
    ones = np.ones((R, n, 1))
    room = np.array([entry[2] for entry in wanted]) * margin
    if problem.subtasks:
        at_sub = np.maximum(item_of - kept, 0)
        P = np.array([st.p for st in problem.subtasks])[at_sub][:, :, None]
        NU = np.array([st.nu for st in problem.subtasks])[at_sub][:, :, None]
    is_task = item_of < kept
    batches: list[PointsInSets | PointsInBoxes] = []
    task_at, sub_at = np.flatnonzero(is_task), np.flatnonzero(~is_task)
    if task_at.size:
        tasks: list[Task] = [items[item] for item in item_of[task_at].tolist()]  # type: ignore[misc]
        batches.append(PointsInSets(
            tuple(t.predicate for t in tasks), AffBatch(cols[task_at], vals[task_at], zeros[task_at]),
            room[task_at] * np.array([depths[id(t.predicate)] for t in tasks]),
            tuple(f"witness {t.id} {wanted[r][3]}" for t, r in zip(tasks, task_at.tolist())),
            tuple((t.id,) for t in tasks)))
    if sub_at.size:
        subs: list[SubTask] = [items[item] for item in item_of[sub_at].tolist()]  # type: ignore[misc]
        batches.append(PointsInBoxes(
            AffBatch(cols[sub_at], vals[sub_at], zeros[sub_at]),
            AffBatch(P[sub_at], ones[sub_at], zeros[sub_at]), AffBatch(NU[sub_at], ones[sub_at], zeros[sub_at]),
            room[sub_at],
            tuple(f"witness {st.id} {wanted[r][3]}" for st, r in zip(subs, sub_at.tolist())),
            tuple((st.parent,) for st in subs)))
    if len(batches) == 1:
        problem.relations.append(batches[0])
    else:  # the kept tasks' relations (batch 0) and the sub-tasks' (batch 1), in their order
        problem.relations.append(InterleavedBatches(tuple(batches), (~is_task).astype(np.int64)))


def witness_blocks(instants: PlanInstants, ends: Sequence[tuple[AgentId, ...]],
                   ) -> dict[AgentId, tuple[tuple[int, ...], ...]]:
    """Each agent's plan points split into blocks: consecutive points joined by one of its
    tasks active across the gap (issue 15, item 1).

    An item active from instant k_lo to k_hi covers all of its agents' points in between
    (they all have a point there); the blocks of an agent are the unions of its items'
    ranges that share an instant. Within a block some task is active across every gap, so
    the witness points of a block are joined by the tasks' relations anyway; between blocks
    nothing but the speed bound joins them.
    """
    lo: dict[int, int] = {}
    hi: dict[int, int] = {}
    for k, active in enumerate(instants.active):
        for item in active.tolist():
            lo.setdefault(item, k)
            hi[item] = k
    spans: dict[AgentId, list[tuple[int, int]]] = {}
    for item, k in lo.items():
        for agent in ends[item]:
            spans.setdefault(agent, []).append((k, hi[item]))
    out: dict[AgentId, tuple[tuple[int, ...], ...]] = {}
    for agent, ks in instants.points.items():
        merged: list[list[int]] = []
        for a, b in sorted(spans.get(agent, ())):
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        blocks: list[tuple[int, ...]] = []
        points = np.asarray(ks, dtype=np.int64)
        for a, b in merged:
            inside = points[(points >= a) & (points <= b)]
            if inside.size:
                blocks.append(tuple(int(v) for v in inside))
        out[agent] = tuple(blocks)
    return out


@dataclass(frozen=True)
class BlockLink:
    """The speed link between block m - 1 and block m of an agent's held-still witness."""

    agent: AgentId
    block: int
    dt: float


def block_links(layout: WitnessLayout) -> list[BlockLink]:
    """Every link between consecutive blocks (the ones the restricted program leaves out)."""
    times = layout.times
    return [BlockLink(agent, m, times[blocks[m][0]] - times[blocks[m - 1][-1]])
            for agent, blocks in layout.blocks.items() for m in range(1, len(blocks))]


#: A link between blocks counts as kept by an answer when ||w_m - w_{m-1}||_inf exceeds
#: (1 - μ) v Δt by at most this much, relative to max(1, (1 - μ) v Δt): the accuracy to which
#: the solver keeps the speed rows of the coupled program (the exact certificate checks the
#: speed at v, μ v above them).
LINK_TOL: float = 1e-7


def slow_links(layout: WitnessLayout, x: np.ndarray) -> list[BlockLink]:
    """The links between blocks that the answer ``x`` breaks: ||w_m - w_{m-1}||_inf above
    (1 - μ) v Δt by more than :data:`LINK_TOL` (such an answer is solved again, linked)."""
    out = []
    for link in block_links(layout):
        blocks = layout.blocks[link.agent]
        cur = x[layout.index[(blocks[link.block][0], link.agent)]]
        prev = x[layout.index[(blocks[link.block - 1][0], link.agent)]]
        assert layout.reach is not None
        reach, round_ = layout.reach(link.agent, link.dt)
        step = float(np.linalg.norm(cur - prev)) if round_ else float(np.max(np.abs(cur - prev)))
        if step > reach + LINK_TOL * max(1.0, reach):
            out.append(link)
    return out


def add_block_links(problem: Problem, layout: WitnessLayout, links: Sequence[BlockLink]) -> np.ndarray:
    """Write the speed bound of ``links`` between consecutive blocks (the linked program);
    returns the variables the new relations touch."""
    touched = []
    written: list[SpeedLink] = []
    assert layout.reach is not None
    for link in links:
        blocks = layout.blocks[link.agent]
        cur = layout.index[(blocks[link.block][0], link.agent)]
        prev = layout.index[(blocks[link.block - 1][0], link.agent)]
        written.append((link.agent, cur, prev, layout.reach(link.agent, link.dt),
                        f"speed of {link.agent} between blocks {link.block - 1} and {link.block}"))
        touched += [cur, prev]
    _add_speed_links(problem, written, {})
    return np.concatenate(touched) if touched else np.zeros(0, np.int64)


def _kept_depths(kept: list[Task], own: int | None = None) -> dict[int, float]:
    """set_depth of every kept set (keyed by id of the predicate), the unbounded ones at the
    largest depth among the bounded sets of the first ``own`` tasks (those of ψ̄; default all),
    or 1.

    The requirements after them (the link requirements ||e_ij|| <= R of :mod:`.links`) do not
    set that reference: a range R far above the tasks' sets asked a half-plane task for a room
    of WITNESS_MARGIN R (a range of 100 on the line of agents 1 apart made x_1 >= -1 a
    requirement x_1 >= 4: "infeasible; tasks that force it: right", feasible without a range).
    """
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

    reference = max((depth(t.predicate, 1e6) for t in kept[:own] if t.predicate.is_bounded), default=1.0)
    return {id(t.predicate): depth(t.predicate, reference) for t in kept}


def _speed_relations(problem: Problem, index: dict, instants: PlanInstants,
                     x0: Mapping[AgentId, Sequence[float]],
                     reach_of: Callable[[AgentId, float], tuple[float, bool]]) -> None:
    """||w_{k+1} - w_k|| <= reach(Δt) from x0 at t0 for every link of the plan program
    (:func:`stldecomp.plan.speed_links`), written by :func:`_add_speed_links`."""
    labels = [f"up to t={t:g}" for t in instants.times]
    _add_speed_links(problem, [(agent, index[(k, agent)], None if prev is None else index[(prev, agent)],
                                reach_of(agent, dt), f"speed of {agent} {labels[k]}")
                               for agent, prev, k, dt in speed_links(instants)], x0)


#: A speed link: (agent, its point's variables, the variables of the point before or None for
#: its start x0, (how far it may move, whether in the 2-norm), tag).
SpeedLink = tuple[AgentId, np.ndarray, np.ndarray | None, tuple[float, bool], str]


def _add_speed_links(problem: Problem, links: Sequence[SpeedLink], x0: Mapping[AgentId, Sequence[float]]) -> None:
    """||w - w_before||_inf <= reach (v Δt for single integrators; the agent's model's reach,
    :func:`stldecomp.plan.link_reach`) as a box of that half-size around the point before (or
    x0); ||w - w_before||_2 <= reach (a ball) where the model's bound is round.

    Written as arrays, one :class:`~.problem.PointsInBoxes` or :class:`~.problem.PointsInSets`
    per run of consecutive links of one kind (the links keep their order)."""
    n = problem.scenario.dim
    balls: dict[float, Ball] = {}
    # A link of Δt = 0 (a task starting at t0) keeps the point: a 2-norm ball of radius 0 is no
    # Ball (radius > 0), and the box of size 0 is the same set.
    round_ = [reach[1] and reach[0] > 0 for _, _, _, reach, _ in links]
    zero_n, zero_idx = np.zeros(n), np.zeros(n, np.int64)
    for part in _runs(round_):
        run = links[part]
        R = len(run)
        cur = np.array([link[1] for link in run])
        has = [link[2] is not None for link in run]
        before = np.array([link[2] if there else zero_idx for link, there in zip(run, has)])
        start = np.array([zero_n if there else x0[link[0]] for link, there in zip(run, has)], dtype=float)
        tags = tuple(link[4] for link in run)
        tasks: tuple[tuple[str, ...], ...] = ((),) * R
        radii = np.array([link[3][0] for link in run], dtype=float)
        sign = np.array(has, dtype=float)[:, None]
        if round_[part.start]:  # z = w - (w_before or x0) in the ball of radius reach around 0
            cols = np.stack([cur, before], axis=2)
            vals = np.stack([np.ones((R, n)), np.broadcast_to(-sign, (R, n))], axis=2)
            if not any(has):
                cols, vals = cols[:, :, :1], vals[:, :, :1]
            preds = []
            for radius in radii.tolist():
                ball = balls.get(radius)
                if ball is None:
                    ball = balls[radius] = Ball(tuple(zero_n), radius)
                preds.append(ball)
            problem.relations.append(PointsInSets(tuple(preds), AffBatch(cols, vals, 0.0 - start), np.zeros(R),
                                                  tags, tasks))
        else:  # w in the box of half-size reach around w_before or x0
            center = AffBatch(before[:, :, None], np.repeat(sign[:, :, None], n, axis=1), start)
            sides = np.empty((R, n))  # the box's size: twice the reach
            sides[:] = 2.0 * radii[:, None]
            size = AffBatch(np.zeros((R, n, 0), np.int64), np.zeros((R, n, 0)), sides)
            problem.relations.append(PointsInBoxes(AffBatch.var(cur), center, size, np.zeros(R), tags, tasks))


def _runs(kinds: Sequence[bool]) -> list[slice]:
    """The runs of consecutive equal values of ``kinds``, as slices, in order."""
    out, start = [], 0
    for i in range(1, len(kinds)):
        if kinds[i] != kinds[i - 1]:
            out.append(slice(start, i))
            start = i
    if len(kinds):
        out.append(slice(start, len(kinds)))
    return out
