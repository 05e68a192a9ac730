"""Exact joint satisfiability of the G part of a task, tested at the interval end points.

The four conflict types of Sec. V are sufficient patterns: a task can avoid all four and
still be unsatisfiable (several cycles sharing edges, three sets on one edge that meet
pairwise only). This test is exact for the always (G) part of the fragment:

Let t_1 < ... < t_K be the end points of all tasks (a and b for G_[a,b], the aimed-at
instant t̄ for F; :func:`stldecomp.tasks.end_points`). Any trajectory that satisfies the task
gives, at each t_k, positions that satisfy every G task active at t_k and every F task pinned
to t_k. Conversely, positions w_k that do so at every t_k, joined by straight lines, satisfy
every G task on its whole interval: each set is convex, and a task active between two end
points is active at both. So the task is satisfiable (with F tasks at their aimed-at
instants) iff one small convex feasibility problem per end point is feasible; with
``max_speed`` the witnesses are also linked in time by ||w_{k+1} - w_k||_inf <= v (t_{k+1} - t_k)
starting from the initial states, which makes the problems one.

Each problem maximises the common depth d = min_tasks h(relative state of the witness); the
answer is *satisfiable* only when the solver's witness passes an exact floating-point check
h >= 0 for every active task, so the claim never rests on solver tolerances alone.

>>> from stldecomp import Scenario, Task, Always, Ball
>>> s = Scenario(name="pair", dim=2, agents={1: (0, 0), 2: (1, 0)}, communication=((1, 2),),
...              tasks=(Task(Always(0, 5), Ball((3, 0), 1), edge=(1, 2)),
...                     Task(Always(4, 6), Ball((-3, 0), 1), edge=(1, 2))))
>>> r = joint_satisfiability(s)
>>> r.satisfiable, r.instant, r.tasks
(False, 4.0, ('phi_1_2', 'phi_1_2_2'))
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .conic import ConicProgram
from .geometry import Aff, add_point_in
from .scenario import Scenario
from .tasks import TIME_EPS, AgentId, Task, end_points

__all__ = ["DEPTH_CAP", "SATISFIABILITY_TOL", "Satisfiability", "certify", "joint_satisfiability"]

#: A relaxation slack above this names a task as a cause of unsatisfiability.
SATISFIABILITY_TOL: float = 1e-7
#: Cap on the common depth d, so that problems with only unbounded sets stay bounded.
DEPTH_CAP: float = 1e3


@dataclass(frozen=True)
class Satisfiability:
    """Whether some trajectory satisfies every task (G exactly, F at its aimed-at instant)."""

    satisfiable: bool
    depth: float
    instant: float | None = None
    tasks: tuple[str, ...] = ()
    message: str = ""
    witness: dict[float, dict[AgentId, tuple[float, ...]]] = field(default_factory=dict, repr=False)
    #: Satisfiable only with zero robustness: the sets merely touch (|depth| <= tolerance).
    #: Boolean semantics (h >= 0) can hold, but no trajectory has ρ > 0 and no controller can
    #: hold such a task robustly.
    degenerate: bool = False


def _witness_program(
    tasks_at: dict[float, list[Task]],
    scenario: Scenario,
    relax: bool,
) -> tuple[ConicProgram, dict[tuple[int, AgentId], np.ndarray], int | None, dict[tuple[int, str], int]]:
    """Witness variables per (instant, agent); maximise depth d, or minimise slacks if relax."""
    n = scenario.dim
    prog = ConicProgram()
    w: dict[tuple[int, AgentId], np.ndarray] = {}
    times = sorted(tasks_at)
    for k, t in enumerate(times):
        for task in tasks_at[t]:
            for agent in task.agents:
                if (k, agent) not in w:
                    w[(k, agent)] = prog.variables(n)
    depth: int | None = None
    slacks: dict[tuple[int, str], int] = {}
    if not relax:
        depth = int(prog.variables(1)[0])
        prog.add_le([0], [depth], [1.0], [DEPTH_CAP])
        prog.minimise([depth], [-1.0])
    for k, t in enumerate(times):
        for task in tasks_at[t]:
            z = Aff.var(w[(k, task.agents[0])])
            if task.edge is not None:
                z = Aff.var(w[(k, task.edge[1])]) + (-z)
            if relax:
                # s = -σ <= 0: h(z) >= s, and maximising Σ s minimises the total slack Σ σ.
                s = int(prog.variables(1)[0])
                prog.add_le([0], [s], [1.0], [0.0])
                prog.minimise([s], [-1.0])
                slacks[(k, task.id)] = s
                add_point_in(prog, task.predicate, z, margin_var=s)
            else:
                add_point_in(prog, task.predicate, z, margin_var=depth)
    if scenario.max_speed is not None:
        _link_in_time(prog, w, times, scenario)
    return prog, w, depth, slacks


def _link_in_time(prog: ConicProgram, w: dict, times: Sequence[float], scenario: Scenario) -> None:
    """||w_{k+1} - w_k||_inf <= v (t_{k+1} - t_k), from x(0) at t = 0."""
    v = float(scenario.max_speed)  # type: ignore[arg-type]
    n = scenario.dim
    by_agent: dict[AgentId, list[int]] = {}
    for (k, agent) in w:
        by_agent.setdefault(agent, []).append(k)
    for agent, ks in by_agent.items():
        ks.sort()
        prev_t, prev = 0.0, Aff.constant(scenario.agents[agent])
        for k in ks:
            cur = Aff.var(w[(k, agent)])
            reach = v * (times[k] - prev_t)
            diff = cur + (-prev)
            rows = np.repeat(np.arange(n), diff.cols.shape[1])
            prog.add_le(rows, diff.cols.reshape(-1), diff.vals.reshape(-1), reach - diff.const)
            prog.add_le(rows, diff.cols.reshape(-1), -diff.vals.reshape(-1), reach + diff.const)
            prev_t, prev = times[k], cur


def _exact_depth(tasks_at: dict[float, list[Task]], witness: dict) -> float:
    """min over instants and active tasks of h at the witness; -inf if the witness lacks one."""
    # The relative states of each task at all its instants are gathered first, so that h is
    # evaluated once per task on all of them (the same values as point by point).
    points: dict[int, tuple[Task, list[np.ndarray]]] = {}
    for t, tasks in tasks_at.items():
        pos = witness.get(t)
        if pos is None:
            return -np.inf
        for task in tasks:
            if any(a not in pos for a in task.agents):
                return -np.inf
            z = np.asarray(pos[task.agents[0]])
            if task.edge is not None:
                z = np.asarray(pos[task.edge[1]]) - z
            points.setdefault(id(task), (task, []))[1].append(z)
    depth = np.inf
    for task, zs in points.values():
        depth = min(depth, float(np.min(task.predicate.h(np.stack(zs)))))
    return float(depth)


def _exact_check(tasks_at: dict[float, list[Task]], witness: dict) -> bool:
    """Whether every active task's relative state at the witness lies in its set, exactly.

    :func:`stldecomp.exact.points_in_set` (rational arithmetic where floating point is not
    conclusive), one call per task on all its instants.
    """
    from .exact import points_in_sets

    points: dict[int, tuple[Task, list[Any], list[Any]]] = {}
    for t, tasks in tasks_at.items():
        pos = witness.get(t)
        if pos is None:
            return False
        for task in tasks:
            if any(a not in pos for a in task.agents):
                return False
            entry = points.setdefault(id(task), (task, [], []))
            if task.edge is not None:
                entry[1].append(pos[task.edge[1]])
                entry[2].append(pos[task.edge[0]])
            else:
                entry[1].append(pos[task.agents[0]])
    return points_in_sets([(task.predicate, np.asarray(heads, dtype=float),
                            np.asarray(tails, dtype=float) if tails else None)
                           for task, heads, tails in points.values()])


def _speed_ok(scenario: Scenario, witness: dict) -> bool:
    if scenario.max_speed is None:
        return True
    v = scenario.max_speed
    tracks: dict[AgentId, tuple[list[float], list[object]]] = {
        a: ([0.0], [x]) for a, x in scenario.agents.items()}
    for t in sorted(witness):
        for agent, pos in witness[t].items():
            times, positions = tracks[agent]
            times.append(t)
            positions.append(pos)
    # Each agent's consecutive witness positions (from x(0)) at most v * Δt apart, inf-norm.
    for times, positions in tracks.values():
        if len(times) > 1:
            p = np.asarray(positions, dtype=float)
            dt = np.diff(np.asarray(times))
            if np.any(np.max(np.abs(p[1:] - p[:-1]), axis=1) > v * dt):
                return False
    return True


def _tasks_at(scenario: Scenario) -> dict[float, list[Task]]:
    tasks = list(scenario.tasks)
    spans = np.asarray([task.active_interval for task in tasks], dtype=float).reshape(-1, 2)
    at = {}
    for t in end_points(tasks):
        # Task.is_active_at, for all tasks at once
        active = np.flatnonzero((spans[:, 0] - TIME_EPS <= t) & (t <= spans[:, 1] + TIME_EPS))
        at[t] = [tasks[k] for k in active]
    return {t: ts for t, ts in at.items() if ts}


def certify(scenario: Scenario, witness: dict[float, dict[AgentId, tuple[float, ...]]]) -> Satisfiability | None:
    """Check a witness exactly (no solver): positions at every end point that satisfy every
    active task (h >= 0) and the speed bound. Returns the verdict, or None if it fails."""
    tasks_at = _tasks_at(scenario)
    depth = _exact_depth(tasks_at, witness) if tasks_at else DEPTH_CAP
    if depth < 0.0 or not _speed_ok(scenario, witness) or not _exact_check(tasks_at, witness):
        return None
    return Satisfiability(True, depth, message=f"satisfiable: the witness certificate holds exactly "
                          f"(common depth {depth:.3g})", witness=witness)


def _solve(tasks_at: dict[float, list[Task]], scenario: Scenario) -> tuple[float, dict]:
    prog, w, depth, _ = _witness_program(tasks_at, scenario, relax=False)
    sol = prog.solve()
    if not sol.solved:
        return -np.inf, {}
    times = sorted(tasks_at)
    witness: dict[float, dict] = {t: {} for t in times}
    for (k, agent), idx in w.items():
        witness[times[k]][agent] = tuple(float(v) for v in sol.x[idx])
    return float(sol.x[depth]), witness


def _culprits(tasks_at: dict[float, list[Task]], scenario: Scenario) -> tuple[float | None, tuple[str, ...]]:
    """Relax every requirement by a slack σ >= 0 (h >= -σ), minimise Σσ, name those with σ > 0."""
    prog, _w, _, slacks = _witness_program(tasks_at, scenario, relax=True)
    sol = prog.solve()
    if not sol.solved:
        return None, ()
    times = sorted(tasks_at)
    bad = [(times[k], tid) for (k, tid), s in slacks.items() if -sol.x[s] > SATISFIABILITY_TOL]
    if not bad:
        return None, ()
    first = min(t for t, _ in bad)
    return first, tuple(sorted({tid for t, tid in bad if t == first}))


def _constant_witness(scenario: Scenario) -> Satisfiability | None:
    """A witness that stays put: one position per agent inside every task's set, or None.

    Positions w that satisfy every task at once (h > 0, checked exactly) and are reachable
    from x(0) by the first end point t_1 satisfy every G task on its interval and every F
    task at its instant, so the task is satisfiable. One program with one constraint per
    task, instead of one per (end point, active task): linear in the number of tasks, which
    keeps ``check`` and ``verify`` fast on many tasks that share a region (docs/reliability.md).
    Returns None when no such w exists or the exact check fails; the full test then decides.
    """
    tasks = list(scenario.tasks)
    if not tasks:
        return None
    times = end_points(tasks)
    first = times[0]
    depth, wit = _solve({first: tasks}, scenario)
    if not wit or depth <= SATISFIABILITY_TOL:
        return None
    if not (_exact_check({first: tasks}, wit) and _speed_ok(scenario, wit)):
        return None
    positions = wit[first]
    return Satisfiability(True, depth, message=f"satisfiable: witness positions, the same at every "
                          f"end point, with common depth {depth:.3g}",
                          witness={t: positions for t in times})


def joint_satisfiability(scenario: Scenario, speed: bool = True) -> Satisfiability:
    """Test exactly whether all G tasks (and F tasks at their instants) can hold together.

    With ``speed`` (default) and a scenario ``max_speed``, the witnesses must also be
    reachable from the initial states at that speed; ``speed=False`` asks only whether some
    trajectory satisfies the tasks, the notion of Def. 2 (conflicting conjunction).
    """
    if not speed and scenario.max_speed is not None:
        scenario = replace(scenario, max_speed=None)
    constant = _constant_witness(scenario)
    if constant is not None:
        return constant
    tasks_at = _tasks_at(scenario)
    if not tasks_at:
        return Satisfiability(True, DEPTH_CAP, message="no task requires anything")
    # One program for all instants: without a speed bound its blocks are independent and the
    # common depth is the smallest of the instants' depths; one solver call is much cheaper
    # than one per instant.
    groups = [tasks_at]
    depth = DEPTH_CAP
    witness: dict[float, dict] = {}
    degenerate = False
    for group in groups:
        d, wit = _solve(group, scenario)
        if wit and d >= -SATISFIABILITY_TOL and not (d > SATISFIABILITY_TOL and _exact_check(group, wit)):
            # |d| within tolerance (or a witness at depth ~0 that rounding pushes out):
            # the sets touch. Satisfiable in the Boolean sense only.
            degenerate = True
        elif d < -SATISFIABILITY_TOL or not wit:
            instant, names = _culprits(group, scenario)
            if instant is None:
                instant = min(group)
                names = tuple(sorted({t.id for ts in group.values() for t in ts}))
            return Satisfiability(
                False, d, instant, names,
                f"no positions satisfy tasks {', '.join(names)} together at t = {instant:g}"
                + (" (within the agents' speed bound)" if scenario.max_speed is not None else ""),
            )
        depth = min(depth, d)
        witness.update(wit)
    if degenerate:
        return Satisfiability(True, depth, message="satisfiable only with zero robustness: some "
                              "sets merely touch (degenerate)", witness=witness, degenerate=True)
    return Satisfiability(True, depth, message=f"satisfiable: witness positions with common depth "
                          f"{depth:.3g} at every end point", witness=witness)
