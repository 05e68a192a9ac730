"""The plan: where every agent is at every instant, reachable at the speed bound, satisfying ψ.

One program, used three ways: by ``check`` (is ψ satisfiable?), by ``decompose`` (stage 1:
the witness relations inside eq. 12, :mod:`stldecomp.decomposition.witness`; stage 2: the
plan on the decomposed ψ̄) and by ``simulate`` (the reference the distributed controller
tracks). It starts at a time t0 from states x0 (the initial states at t0 = 0 by default), so
the same program serves re-planning from the current state.

**Instants.** Let t0 < t_1 < ... < t_K be t0 and the end points of the tasks after t0 (a and b
for G_[a,b], the aimed-at instant t̄ for F, :func:`stldecomp.tasks.end_points`; a G task
already running at t0 counts from t0). The plan gives agent i a position w_k[i] at every t_k
at which one of its tasks is active, and x0[i] at t0; in between, and before or after, it
moves on straight lines (after its last point it stays).

**Speed.** Consecutive points of an agent are at most (1 - μ) v (t_{k+1} - t_k) apart in the
∞-norm, μ = :data:`PLAN_SPEED_MARGIN`, v = the scenario's ``max_speed`` or
:data:`~stldecomp.scenario.DEFAULT_MAX_SPEED` (:attr:`Scenario.speed_bound`). Straight-line
motion at constant speed between the points is then dynamically feasible with room μ v for
feedback.

**Depth.** Every task active at t_k holds at the plan with depth d: ĥ(w_k[j] - w_k[i]) >= d
(ĥ(w_k[i]) for an independent task), where ĥ is the task's predicate function scaled to be
1-Lipschitz in the Euclidean norm (:func:`unit_h`: r - ||z - c|| for a ball, the smallest
signed distance (b_k - a_k z)/||a_k|| to a face for a box or polytope; same set). The program
maximises the common depth δ = d (capped at :data:`DEPTH_CAP`).

**Whole intervals, by convexity.** Between two consecutive instants t_k, t_{k+1} no task
starts or ends, so both agents of a task active on [t_k, t_{k+1}] have plan points at both
ends, and both move on straight lines: the relative state e(t) = w_j(t) - w_i(t) is a segment
whose end points lie in the task's set with depth >= δ. The set {ĥ >= δ} is convex (ĥ is
concave), so the whole segment lies in it. A G task is active at every instant of its
interval that is a t_k, so it holds with depth >= δ on the whole interval; an F task holds at
t̄. Since ĥ is 1-Lipschitz, any trajectory with ||x_i(t) - w_i(t)|| <= ε for every agent and
2ε < δ satisfies every task with robustness >= δ - 2ε > 0 (docs/control.md).

The answer is trusted only after an exact floating-point check of the plan (:func:`check_plan`:
ĥ >= 0 for every active task at every instant, and the speed bound), so no claim rests on
solver tolerances alone. When no plan exists, the relaxed program (every requirement may give
way by a slack σ >= 0, minimise Σσ) names the tasks and the first instant that make it
impossible.

>>> from stldecomp import Scenario, Task, Always, Ball
>>> s = Scenario(name="pair", dim=2, agents={1: (0, 0), 2: (1, 0)}, communication=((1, 2),),
...              tasks=(Task(Always(1, 5), Ball((3, 0), 1), edge=(1, 2)),
...                     Task(Always(4, 6), Ball((-3, 0), 1), edge=(1, 2))))
>>> r = joint_satisfiability(s)
>>> r.satisfiable, r.instant, r.tasks
(False, 4.0, ('phi_1_2', 'phi_1_2_2'))
>>> s = Scenario(name="one", dim=2, agents={1: (0, 0)}, max_speed=1.0,
...              tasks=(Task(Always(4, 6), Ball((3, 0), 1), agent=1),))
>>> plan = make_plan(s)
>>> plan.depth > 0.5, plan.position(0.0)[0].tolist(), bool(plan.velocity(1.0)[0, 0] <= 0.9)
(True, [0.0, 0.0], True)
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .conic import ConicProgram
from .errors import InfeasibleError
from .exact import points_in_sets
from .geometry import Aff, add_point_in
from .predicates import Ball, Box, Polytope, Predicate
from .scenario import Scenario
from .tasks import TIME_EPS, AgentId, Task

__all__ = [
    "DEPTH_CAP",
    "PLAN_SPEED_MARGIN",
    "SATISFIABILITY_TOL",
    "Plan",
    "PlanCheck",
    "PlanInstants",
    "Satisfiability",
    "certify",
    "check_plan",
    "joint_satisfiability",
    "make_plan",
    "plan_instants",
    "plan_speed",
    "unit_h",
    "unit_predicate",
]

#: μ: the plan moves at most at (1 - μ) v, so an agent that tracks it keeps μ v for feedback.
PLAN_SPEED_MARGIN: float = 0.1
#: A relaxation slack above this names a task as a cause of unsatisfiability.
SATISFIABILITY_TOL: float = 1e-7
#: Cap on the common depth d, so that programs with only unbounded sets stay bounded.
DEPTH_CAP: float = 1e3

Array = NDArray[np.float64]


def plan_speed(scenario: Scenario, speed_margin: float = PLAN_SPEED_MARGIN) -> float:
    """(1 - μ) v: the fastest the plan moves an agent (∞-norm of its velocity)."""
    return (1.0 - speed_margin) * scenario.speed_bound


# ------------------------------------------------------------------------ instants
@dataclass(frozen=True)
class PlanInstants:
    """The instants t_k > ... of a plan from t0, and which items are active at each.

    ``active[k]`` holds the positions (in the item list given to :func:`plan_instants`) of the
    items whose active span contains ``times[k]``; ``points[agent]`` the instants (indices k)
    at which the agent has a plan point, in increasing order.
    """

    t0: float
    times: tuple[float, ...]
    active: tuple[NDArray[np.intp], ...]
    points: Mapping[AgentId, tuple[int, ...]]


def plan_instants(spans: Sequence[tuple[float, float]], agents: Sequence[tuple[AgentId, ...]],
                  t0: float = 0.0) -> PlanInstants:
    """Instants and activity of items with active spans [lo, hi] on ``agents`` (1 or 2 each).

    Spans ending before t0 are dropped; a span running at t0 counts from t0.
    """
    lo = np.asarray([s[0] for s in spans], dtype=float).reshape(-1)
    hi = np.asarray([s[1] for s in spans], dtype=float).reshape(-1)
    alive = hi >= t0 - TIME_EPS
    lo = np.where(alive, np.maximum(lo, t0), np.inf)
    hi = np.where(alive, hi, -np.inf)
    raw = sorted({float(v) for v in np.concatenate([lo[alive], hi[alive]])})
    times: list[float] = []
    for v in raw:
        if not times or v - times[-1] > TIME_EPS:
            times.append(v)
    active = tuple(np.flatnonzero((lo - TIME_EPS <= t) & (t <= hi + TIME_EPS)) for t in times)
    points: dict[AgentId, list[int]] = {}
    for k, items in enumerate(active):
        for item in items:
            for agent in agents[int(item)]:
                ks = points.setdefault(agent, [])
                if not ks or ks[-1] != k:
                    ks.append(k)
    return PlanInstants(t0, tuple(times), active, {a: tuple(ks) for a, ks in points.items()})


def speed_links(instants: PlanInstants) -> Iterable[tuple[AgentId, int | None, int, float]]:
    """(agent, previous instant index or None for (t0, x0), instant index, Δt) of every link."""
    for agent, ks in instants.points.items():
        prev: int | None = None
        prev_t = instants.t0
        for k in ks:
            yield agent, prev, k, instants.times[k] - prev_t
            prev, prev_t = k, instants.times[k]


# ------------------------------------------------------------------------ depth
def unit_predicate(pred: Predicate) -> Predicate:
    """The same set with a 1-Lipschitz predicate function (unit face normals)."""
    if isinstance(pred, Polytope) and not isinstance(pred, Box):
        A, b = pred.halfspaces()
        norms = np.linalg.norm(A, axis=1)
        if np.allclose(norms, 1.0, rtol=0.0, atol=1e-12):
            return pred
        return Polytope(A / norms[:, None], b / norms)
    return pred


def unit_h(pred: Predicate, z: Array) -> Array:
    """ĥ(z): the predicate function scaled to be 1-Lipschitz (Euclidean), same zero set.

    Ball: r - ||z - c||; box: the least distance to a face; polytope: min_k (b_k - a_k z)/||a_k||.
    """
    if isinstance(pred, (Ball, Box)):
        return pred.h(z)
    if isinstance(pred, Polytope):
        A, b = pred.halfspaces()
        norms = np.linalg.norm(A, axis=1)
        return np.min((b - np.asarray(z, dtype=float) @ A.T) / norms, axis=-1)
    return pred.h(z)


# ------------------------------------------------------------------------ the plan
@dataclass(frozen=True, eq=False)
class Plan:
    """Piecewise-linear positions w_i(t) of every agent: the reference of the controller.

    ``times`` (K,) starts at t0; ``positions`` (K, N, n) are the agents' plan positions at
    those instants (agents in ``agents`` order), linear in between, held after the last one.
    ``speed`` is v and ``speed_margin`` μ (the plan moves at most at (1 - μ) v); ``depth`` δ is
    the smallest ĥ over every task at every instant it is active (:func:`check_plan`).
    """

    times: Array
    agents: tuple[AgentId, ...]
    positions: Array
    speed: float
    speed_margin: float
    depth: float

    @property
    def t0(self) -> float:
        return float(self.times[0])

    def index(self, agent: AgentId) -> int:
        return self.agents.index(agent)

    def _segment(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 1))

    def position(self, t: float) -> Array:
        """w(t) of all agents, (N, n)."""
        k = self._segment(t)
        if k + 1 >= len(self.times) or t <= self.times[0]:
            return self.positions[k] if t > self.times[0] else self.positions[0]
        lam = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        return self.positions[k] + lam * (self.positions[k + 1] - self.positions[k])

    def velocity(self, t: float) -> Array:
        """ẇ(t) of all agents (right derivative), (N, n); zero before t0 and after the end."""
        k = self._segment(t)
        if k + 1 >= len(self.times) or t < self.times[0]:
            return np.zeros_like(self.positions[0])
        return (self.positions[k + 1] - self.positions[k]) / (self.times[k + 1] - self.times[k])

    def agent_path(self, agent: AgentId) -> tuple[Array, Array]:
        """Agent i's own plan: its breakpoints (times (M,), positions (M, n)), t0 first.

        The plan of one agent is all it needs to track; instants inside a stretch where it
        stands still are left out.
        """
        k = self.index(agent)
        p = self.positions[:, k, :]
        keep = [0]
        for m in range(1, len(self.times) - 1):
            # Only points inside a stretch where the agent stands still (bit for bit) are left
            # out: interpolation gives them back exactly, whatever the scale.
            if not (np.array_equal(p[m], p[m - 1]) and np.array_equal(p[m], p[m + 1])):
                keep.append(m)
        if len(self.times) > 1:
            keep.append(len(self.times) - 1)
        return self.times[keep].copy(), p[keep].copy()

    def to_dict(self) -> dict[str, Any]:
        """Plain data: t0, v, μ, δ and every agent's breakpoints, in the compact bit-exact form
        of :mod:`stldecomp.certificate` (one string of numbers per instant)."""
        from .certificate import witness_to_data

        points: dict[float, dict[AgentId, tuple[float, ...]]] = {}
        for a in self.agents:
            ts, ps = self.agent_path(a)
            for t, p in zip(ts, ps):
                points.setdefault(float(t), {})[a] = tuple(float(v) for v in p)
        return {"t0": self.t0, "speed": self.speed, "speed_margin": self.speed_margin,
                "depth": self.depth, "points": witness_to_data(points)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], scenario: Scenario) -> Plan:
        """The plan of :meth:`to_dict` on the instants of all agents' breakpoints; ValueError
        (or KeyError) saying what is malformed."""
        from .certificate import witness_from_data

        points = witness_from_data(data["points"], scenario.dim)
        tracks: dict[AgentId, list[tuple[float, tuple[float, ...]]]] = {}
        for t in sorted(points):
            for a, p in points[t].items():
                tracks.setdefault(a, []).append((t, p))
        agents = scenario.agent_ids
        missing = [a for a in agents if a not in tracks]
        if missing:
            raise ValueError(f"the plan has no path for agents {missing[:5]}")
        times = np.asarray(sorted(points), dtype=float)
        positions = np.empty((len(times), len(agents), scenario.dim))
        for k, a in enumerate(agents):
            ts = np.asarray([t for t, _ in tracks[a]])
            ps = np.asarray([p for _, p in tracks[a]], dtype=float)
            exact = np.searchsorted(ts, times)
            for d in range(scenario.dim):
                positions[:, k, d] = np.interp(times, ts, ps[:, d])
            hit = (exact < len(ts)) & (ts[np.minimum(exact, len(ts) - 1)] == times)
            positions[hit, k, :] = ps[exact[hit]]  # breakpoints bit for bit
        return cls(times, agents, positions, float(data["speed"]), float(data["speed_margin"]),
                   float(data["depth"]))


def _dense(instants: PlanInstants, scenario: Scenario, x0: Mapping[AgentId, Sequence[float]],
           own: Mapping[AgentId, Array], anchored: bool = True) -> tuple[Array, Array]:
    """Times (t0 and the instants after it) and every agent's positions at all of them.

    An agent's own points are joined by straight lines from x0 at t0; a point at t0 itself (a
    task active at t0) is x0 (the speed link with Δt = 0 makes them equal in the program).
    Not ``anchored`` (no speed bound: Def. 2's question), an own point at t0 is kept instead.
    """
    t0 = instants.t0
    times = np.asarray([t0, *[t for t in instants.times if t > t0 + TIME_EPS]])
    N, n = len(scenario.agents), scenario.dim
    positions = np.empty((len(times), N, n))
    for i, a in enumerate(scenario.agent_ids):
        start = np.asarray(x0[a], dtype=float)
        pairs = [(instants.times[k], own[a][m]) for m, k in enumerate(instants.points.get(a, ()))
                 if instants.times[k] > t0 + TIME_EPS]
        if not anchored:
            at_t0 = [own[a][m] for m, k in enumerate(instants.points.get(a, ()))
                     if instants.times[k] <= t0 + TIME_EPS]
            if at_t0:
                start = np.asarray(at_t0[0], dtype=float)
        ts = np.asarray([t0, *[t for t, _ in pairs]])
        ps = np.vstack([start[None, :], *[p[None, :] for _, p in pairs]])
        for d in range(n):
            positions[:, i, d] = np.interp(times, ts, ps[:, d])
        positions[0, i] = start
    return times, positions


# ------------------------------------------------------------------------ checks
@dataclass(frozen=True)
class PlanCheck:
    """The exact check of a plan: ``ok``, the depth δ it certifies, and what fails."""

    ok: bool
    depth: float
    reasons: tuple[str, ...] = ()
    speed_used: float = 0.0  # the largest ||Δw||_inf / (v Δt) over all links


def _active_spans(scenario: Scenario, t0: float) -> list[tuple[Task, float, float]]:
    out = []
    for task in scenario.tasks:
        lo, hi = task.active_interval
        if hi < t0 - TIME_EPS:
            continue
        out.append((task, max(lo, t0), hi))
    return out


def check_plan(scenario: Scenario, plan: Plan, speed: bool = True) -> PlanCheck:
    """Check ``plan`` exactly against ``scenario``: every task, at every instant, and the speed.

    Every task active after the plan's t0 must have its end points among the plan's instants
    (then it is checked at every instant of its span, which by convexity covers the span);
    ĥ >= 0 is required everywhere, also in exact arithmetic where floating point is not
    conclusive (:func:`stldecomp.exact.points_in_sets`; the certified depth is the least ĥ), and with ``speed``
    every agent's consecutive positions are at most v Δt apart (∞-norm). No solver is involved.
    """
    reasons: list[str] = []
    if tuple(plan.agents) != scenario.agent_ids or plan.positions.shape[1:] != (len(scenario.agents),
                                                                              scenario.dim):
        return PlanCheck(False, -np.inf, ("the plan's agents or dimension differ from the scenario's",))
    times = plan.times
    if speed and abs(plan.t0) <= TIME_EPS:
        x0 = np.asarray([scenario.agents[a] for a in scenario.agent_ids], dtype=float)
        if not np.array_equal(plan.positions[0], x0):
            reasons.append("the plan does not start at the initial states")
    depth = np.inf
    index = {a: k for k, a in enumerate(plan.agents)}
    exact: list[tuple[Predicate, Array, Array | None]] = []  # checked in one batch
    for task, lo, hi in _active_spans(scenario, plan.t0):
        ks = np.flatnonzero((times >= lo - TIME_EPS) & (times <= hi + TIME_EPS))
        if ks.size == 0 or abs(times[ks[0]] - lo) > TIME_EPS or abs(times[ks[-1]] - hi) > TIME_EPS:
            reasons.append(f"task {task.id}: the plan has no point at the ends of [{lo:g}, {hi:g}]")
            depth = -np.inf
            continue
        first = index[task.agents[0]]
        z = plan.positions[ks, first, :]
        if task.edge is not None:
            z = plan.positions[ks, index[task.edge[1]], :] - z
        values = unit_h(task.predicate, z)
        worst = int(np.argmin(values))
        if values[worst] < 0.0:
            reasons.append(f"task {task.id} fails at the plan at t = {times[ks[worst]]:g} "
                           f"(h = {values[worst]:.3g})")
        else:
            exact.append((task.predicate, plan.positions[ks, index[task.agents[-1]], :],
                          plan.positions[ks, first, :] if task.edge is not None else None))
        depth = min(depth, float(values[worst]))
    if exact and not points_in_sets(exact):
        # h >= 0 in floating point, but not in exact (rational) arithmetic: not trusted.
        reasons.append("some task holds at the plan only up to rounding")
    used = 0.0
    if speed and len(times) > 1:
        step = np.max(np.abs(np.diff(plan.positions, axis=0)), axis=2)  # (K-1, N)
        dt = np.diff(times)[:, None]
        reach = plan.speed * dt
        ratio = np.where(dt > 0, step / np.where(dt > 0, reach, 1.0), np.where(step > 0, np.inf, 0.0))
        used = float(np.max(ratio))
        if np.any(step > reach):
            k, i = np.unravel_index(int(np.argmax(step - reach)), step.shape)
            reasons.append(f"agent {plan.agents[i]} moves faster than v = {plan.speed:g} between "
                           f"t = {times[k]:g} and t = {times[k + 1]:g} in the plan")
    depth = float(depth) if np.isfinite(depth) else (DEPTH_CAP if depth > 0 else depth)
    return PlanCheck(not reasons, depth, tuple(reasons), used)


# ------------------------------------------------------------------------ the program
def _program(
    tasks: Sequence[Task],
    scenario: Scenario,
    t0: float,
    x0: Mapping[AgentId, Sequence[float]],
    speed: float | None,
    relax: bool,
    spans: Sequence[tuple[float, float]] | None = None,
) -> tuple[ConicProgram, PlanInstants, dict[tuple[int, AgentId], NDArray[np.int64]], int | None,
           dict[tuple[int, str], int]]:
    """Plan variables per (instant, agent); maximise the common depth d, or, if ``relax``,
    minimise the slacks σ that let every requirement ĥ >= -σ give way."""
    n = scenario.dim
    if spans is None:
        spans = [t.active_interval for t in tasks]
    instants = plan_instants(spans, [t.agents for t in tasks], t0)
    prog = ConicProgram()
    w: dict[tuple[int, AgentId], NDArray[np.int64]] = {}
    for agent, ks in instants.points.items():
        for k in ks:
            w[(k, agent)] = prog.variables(n)
    depth: int | None = None
    slacks: dict[tuple[int, str], int] = {}
    if not relax:
        depth = int(prog.variables(1)[0])
        prog.add_le([0], [depth], [1.0], [DEPTH_CAP])
        prog.minimise([depth], [-1.0])
    units: dict[int, Predicate] = {}
    for k, items in enumerate(instants.active):
        for item in items:
            task = tasks[item]
            pred = units.get(id(task.predicate))
            if pred is None:
                pred = units[id(task.predicate)] = unit_predicate(task.predicate)
            z = Aff.var(w[(k, task.agents[0])])
            if task.edge is not None:
                z = Aff.var(w[(k, task.edge[1])]) + (-z)
            if relax:
                # s = -σ <= 0: ĥ(z) >= s, and maximising Σ s minimises the total slack Σ σ.
                s = int(prog.variables(1)[0])
                prog.add_le([0], [s], [1.0], [0.0])
                prog.minimise([s], [-1.0])
                slacks[(k, task.id)] = s
                add_point_in(prog, pred, z, margin_var=s)
            else:
                add_point_in(prog, pred, z, margin_var=depth)
    if speed is not None:
        for agent, prev, k, dt in speed_links(instants):
            cur = Aff.var(w[(k, agent)])
            before = Aff.constant(x0[agent]) if prev is None else Aff.var(w[(prev, agent)])
            diff = cur + (-before)
            rows = np.repeat(np.arange(n), diff.cols.shape[1])
            reach = speed * dt
            prog.add_le(rows, diff.cols.reshape(-1), diff.vals.reshape(-1), reach - diff.const)
            prog.add_le(rows, diff.cols.reshape(-1), -diff.vals.reshape(-1), reach + diff.const)
    return prog, instants, w, depth, slacks


@dataclass(frozen=True)
class Satisfiability:
    """Whether some trajectory satisfies every task (G exactly, F at its aimed-at instant).

    ``plan`` is the certified plan when satisfiable; ``witness`` its positions per instant
    (the older form, kept for callers that read it).
    """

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
    plan: Plan | None = field(default=None, repr=False)


def _culprits(tasks: Sequence[Task], scenario: Scenario, t0: float, x0: Mapping,
              speed: float | None) -> tuple[float | None, tuple[str, ...]]:
    """Relax every requirement by σ >= 0 (ĥ >= -σ), minimise Σσ, name those with σ > 0."""
    prog, instants, _, _, slacks = _program(tasks, scenario, t0, x0, speed, relax=True)
    sol = prog.solve()
    if not sol.solved:
        return None, ()
    bad = [(instants.times[k], tid) for (k, tid), s in slacks.items() if -sol.x[s] > SATISFIABILITY_TOL]
    if not bad:
        return None, ()
    first = min(t for t, _ in bad)
    return first, tuple(sorted({tid for t, tid in bad if t == first}))


def _constant_plan(scenario: Scenario, tasks: Sequence[Task], t0: float, x0: Mapping,
                   v: float | None, speed: bool, speed_margin: float) -> Satisfiability | None:
    """A plan that stays put: one position per agent inside every task's set, or None.

    Positions w that satisfy every task at once, reached from x0 by the first instant, satisfy
    every G task on its interval and every F task at its instant. One program with one
    constraint per task instead of one per (instant, active task): linear in the number of
    tasks, which keeps ``check`` and ``verify`` fast on many tasks that share a region
    (docs/reliability.md). None when no such w exists or the exact check fails; the full
    program then decides.
    """
    first = min(max(t.active_interval[0], t0) for t in tasks)
    prog, _, w, depth_idx, _ = _program(tasks, scenario, t0, x0, v, relax=False,
                                               spans=[(first, first)] * len(tasks))
    sol = prog.solve()
    if not sol.solved or depth_idx is None or float(sol.x[depth_idx]) <= SATISFIABILITY_TOL:
        return None
    full = plan_instants([t.active_interval for t in tasks], [t.agents for t in tasks], t0)
    times = np.asarray([t0, *[t for t in full.times if t > t0 + TIME_EPS]])
    positions = np.empty((len(times), len(scenario.agents), scenario.dim))
    for i, a in enumerate(scenario.agent_ids):
        start = np.asarray(x0[a], dtype=float)
        stay = sol.x[w[(0, a)]] if (0, a) in w else start
        positions[:, i] = np.where((times > first - TIME_EPS)[:, None] & (times > t0)[:, None],
                                   stay[None, :], start[None, :])
        if first > t0 + TIME_EPS:  # straight from x0 to w by the first instant
            lam = np.clip((times - t0) / (first - t0), 0.0, 1.0)[:, None]
            positions[:, i] = np.where((times <= first)[:, None], start + lam * (stay - start),
                                       positions[:, i])
    plan = Plan(times, scenario.agent_ids, positions, scenario.speed_bound, speed_margin, 0.0)
    checked = check_plan(scenario, plan, speed=speed)
    if not checked.ok or checked.depth <= SATISFIABILITY_TOL:
        return None
    plan = Plan(times, scenario.agent_ids, positions, scenario.speed_bound, speed_margin, checked.depth)
    return Satisfiability(True, checked.depth, message=f"satisfiable: a plan that stays at one "
                          f"position per agent, common depth {checked.depth:.3g}",
                          witness=_witness(plan), plan=plan)


def joint_satisfiability(
    scenario: Scenario,
    speed: bool = True,
    t0: float = 0.0,
    x0: Mapping[AgentId, Sequence[float]] | None = None,
    speed_margin: float = PLAN_SPEED_MARGIN,
    quick: bool = True,
) -> Satisfiability:
    """Whether a plan exists: positions that satisfy every task and (``speed``) are reachable.

    With ``speed`` (default) the plan starts at (t0, x0) (default: 0 and the initial states)
    and moves at most at (1 - μ) v (:func:`plan_speed`); ``speed=False`` asks only whether some
    trajectory satisfies the tasks, the notion of Def. 2 (conflicting conjunction). With
    ``quick`` a plan that stays at one position per agent is tried first (linear in the tasks;
    :func:`_constant_plan`); :func:`make_plan` asks for the deepest plan instead.
    """
    x0 = dict(scenario.agents) if x0 is None else dict(x0)
    tasks = list(scenario.tasks)
    v = plan_speed(scenario, speed_margin) if speed else None
    if not any(t.active_interval[1] >= t0 - TIME_EPS for t in tasks):
        return Satisfiability(True, DEPTH_CAP, message="no task requires anything",
                              plan=_static_plan(scenario, t0, x0, speed_margin))
    if quick:
        constant = _constant_plan(scenario, [t for t in tasks if t.active_interval[1] >= t0 - TIME_EPS],
                                  t0, x0, v, speed, speed_margin)
        if constant is not None:
            return constant
    prog, instants, w, depth_idx, _ = _program(tasks, scenario, t0, x0, v, relax=False)
    sol = prog.solve()
    d = float(sol.x[depth_idx]) if sol.solved and depth_idx is not None else -np.inf
    plan: Plan | None = None
    if sol.solved:
        own = {a: np.asarray([sol.x[w[(k, a)]] for k in ks]) for a, ks in instants.points.items()}
        times, positions = _dense(instants, scenario, x0, own, anchored=speed)
        plan = Plan(times, scenario.agent_ids, positions, scenario.speed_bound, speed_margin, 0.0)
        checked = check_plan(scenario, plan, speed=speed)
        plan = Plan(times, scenario.agent_ids, positions, scenario.speed_bound, speed_margin,
                    checked.depth)
        if checked.ok and checked.depth > SATISFIABILITY_TOL:
            return Satisfiability(True, checked.depth, message=f"satisfiable: a plan with common "
                                  f"depth {checked.depth:.3g} at every end point",
                                  witness=_witness(plan), plan=plan)
    if plan is not None and d >= -SATISFIABILITY_TOL:
        # |d| within tolerance (or a plan at depth ~0 that rounding pushes out): the sets
        # touch. Satisfiable in the Boolean sense only.
        return Satisfiability(True, d, message="satisfiable only with zero robustness: some "
                              "sets merely touch (degenerate)", witness=_witness(plan),
                              degenerate=True, plan=plan)
    instant, names = _culprits(tasks, scenario, t0, x0, v)
    if instant is None:
        instant = min(instants.times)
        names = tuple(sorted({t.id for t in tasks}))
    return Satisfiability(
        False, d, instant, names,
        f"no positions satisfy tasks {', '.join(names)} together at t = {instant:g}"
        + (f" (within the agents' speed bound {scenario.speed_bound:g}, margin {speed_margin:g})"
           if speed else ""),
    )


def _static_plan(scenario: Scenario, t0: float, x0: Mapping, speed_margin: float) -> Plan:
    positions = np.asarray([x0[a] for a in scenario.agent_ids], dtype=float)[None, :, :]
    return Plan(np.asarray([t0]), scenario.agent_ids, positions, scenario.speed_bound, speed_margin,
                DEPTH_CAP)


def _witness(plan: Plan) -> dict[float, dict[AgentId, tuple[float, ...]]]:
    return {float(t): {a: tuple(float(v) for v in plan.positions[k, i]) for i, a in enumerate(plan.agents)}
            for k, t in enumerate(plan.times)}


def make_plan(
    scenario: Scenario,
    t0: float = 0.0,
    x0: Mapping[AgentId, Sequence[float]] | None = None,
    speed_margin: float = PLAN_SPEED_MARGIN,
) -> Plan:
    """The plan of ``scenario`` from (t0, x0) with the largest common depth, checked exactly.

    Raises :class:`~stldecomp.errors.InfeasibleError` naming the tasks and the first instant
    that make a plan impossible (or only degenerate: the sets merely touch).
    """
    sat = joint_satisfiability(scenario, True, t0, x0, speed_margin, quick=False)
    if not sat.satisfiable or sat.plan is None or sat.degenerate:
        reason = sat.message if not sat.satisfiable else "the tasks hold only with zero depth"
        raise InfeasibleError(f"no plan reaches every task at the speed bound: {reason}",
                              sat.tasks or tuple(t.id for t in scenario.tasks))
    return sat.plan


def certify(scenario: Scenario, witness: Mapping[float, Mapping[AgentId, Sequence[float]]] | Plan,
            ) -> Satisfiability | None:
    """Check a plan (or witness positions per instant) exactly: every task and the speed.

    Returns the verdict, or None if it fails.
    """
    if isinstance(witness, Plan):
        plan = witness
    else:
        start = {a: p for t, pos in witness.items() if abs(t) <= TIME_EPS for a, p in pos.items()}
        if any(not np.allclose(p, scenario.agents[a], rtol=0.0, atol=SATISFIABILITY_TOL)
               for a, p in start.items()):
            return None  # a plan starts at the initial states
        instants = sorted({0.0, *(float(t) for t in witness if t > TIME_EPS)})
        own: dict[AgentId, Array] = {}
        points: dict[AgentId, list[int]] = {}
        for a in scenario.agent_ids:
            ks = [k for k, t in enumerate(instants) if t > TIME_EPS and a in witness.get(t, {})]
            points[a] = ks
            own[a] = np.asarray([witness[instants[k]][a] for k in ks], dtype=float).reshape(len(ks), scenario.dim)
        layout = PlanInstants(0.0, tuple(instants), (), {a: tuple(ks) for a, ks in points.items()})
        times, positions = _dense(layout, scenario, scenario.agents, own)
        plan = Plan(times, scenario.agent_ids, positions, scenario.speed_bound, PLAN_SPEED_MARGIN, 0.0)
    checked = check_plan(scenario, plan)
    if not checked.ok:
        return None
    return Satisfiability(True, checked.depth, message=f"satisfiable: the plan certificate holds "
                          f"exactly (common depth {checked.depth:.3g})", witness=_witness(plan),
                          plan=plan)
