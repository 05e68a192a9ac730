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

import math
from bisect import bisect_left, bisect_right
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from itertools import pairwise
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .conic import ConicProgram
from .errors import InfeasibleError, ScenarioError
from .exact import group_key, reduce_last, unit_depths, unit_h_each
from .geometry import Aff, add_point_in
from .predicates import Box, Polytope, Predicate
from .scenario import Scenario
from .tasks import TIME_EPS, AgentId, Task

__all__ = [
    "DEPTH_CAP",
    "PLAN_SPEED_MARGIN",
    "SATISFIABILITY_TOL",
    "Plan",
    "PlanCheck",
    "PlanInstants",
    "PlanMotion",
    "Satisfiability",
    "certify",
    "check_plan",
    "check_reach",
    "joint_satisfiability",
    "make_plan",
    "plan_instants",
    "plan_motion",
    "plan_speed",
    "profile",
    "same_motion",
    "saved_plan",
    "separation_distance",
    "separations_around",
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

    In plain Python, on each span's bounds as floats: an item is active at the instants from
    the first at or after lo - TIME_EPS to the last at or before hi + TIME_EPS, found by
    bisection (the comparisons of a vectorised test per instant, without its numpy calls per
    instant, issue 15).
    """
    floor = t0 - TIME_EPS
    live: list[tuple[int, float, float]] = []  # (item, lo, hi) of the spans not over before t0
    for m, (lo, hi) in enumerate(spans):
        lo, hi = float(lo), float(hi)
        if hi >= floor:
            live.append((m, max(lo, t0), hi))
    raw = sorted({v for _, lo, hi in live for v in (lo, hi)})
    times: list[float] = []
    for v in raw:
        if not times or v - times[-1] > TIME_EPS:
            times.append(v)
    members: list[list[int]] = [[] for _ in times]
    for m, lo, hi in live:  # in item order, so each instant's items come out increasing
        for k in range(bisect_left(times, lo - TIME_EPS), bisect_right(times, hi + TIME_EPS)):
            members[k].append(m)
    points: dict[AgentId, list[int]] = {}
    for k, items in enumerate(members):
        for item in items:
            for agent in agents[item]:
                ks = points.setdefault(agent, [])
                if not ks or ks[-1] != k:
                    ks.append(k)
    active = tuple(np.array(items, dtype=np.intp) for items in members)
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
    ``z`` has shape (..., n); :func:`stldecomp.exact.unit_h_each` on its points.
    """
    z = np.asarray(z, dtype=float)
    flat = z.reshape(-1, z.shape[-1])
    return unit_h_each((pred,), np.zeros(len(flat), dtype=np.intp), flat).reshape(z.shape[:-1])


# ------------------------------------------------------------------------ motion
def profile(tau: Array, fraction: Array) -> tuple[Array, Array, Array]:
    """The rest-to-rest time profile s(τ) on τ ∈ [0, 1] and its derivatives s', s'' (in τ).

    Trapezoidal in speed: accelerate over [0, f], cruise at 1/(1 - f), brake over [1 - f, 1]
    (acceleration ±1/(f (1 - f))); f = 0 is the constant-speed profile s = τ. s rises
    monotonically from 0 to 1, so a point moving as w_a + s(τ) (w_b - w_a) stays on the segment.

    >>> s, ds, dds = profile(np.array([0.0, 0.25, 0.5, 1.0]), np.array([0.25] * 4))
    >>> s.round(6).tolist(), ds.round(6).tolist()
    ([0.0, 0.166667, 0.5, 1.0], [0.0, 1.333333, 1.333333, 0.0])
    """
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    f = np.asarray(fraction, dtype=float)
    if f.shape != tau.shape:
        f, tau = np.broadcast_arrays(f, tau)
    lin = f <= 0.0
    fs = np.where(lin, 0.5, f)
    peak = 1.0 / (1.0 - fs)
    acc = peak / fs
    back = 1.0 - tau
    rising, falling = tau < fs, back < fs
    ds = np.where(rising, acc * tau, np.where(falling, acc * back, peak))
    s = np.where(rising, 0.5 * ds * tau, np.where(falling, 1.0 - 0.5 * ds * back,
                                                   peak * (tau - 0.5 * fs)))
    dds = np.where(rising, acc, np.where(falling, -acc, 0.0))
    if lin.any():
        s, ds, dds = np.where(lin, tau, s), np.where(lin, 1.0, ds), np.where(lin, 0.0, dds)
    return s, ds, dds


@dataclass(frozen=True)
class PlanMotion:
    """How the plan joins an agent's points, from each agent's model (``docs/dynamics.md``).

    Every agent moves between consecutive points of its own (its *knots*) on the straight
    segment, with the team's rest-to-rest profile :func:`profile` of fraction f(T) =
    min(1/2, ``rise``/T) for a link of duration T (``rise`` = 0: constant speed, the single
    integrator's plan). One profile for the whole team: the two agents of a task active on
    [t_k, t_k+1] both have knots at t_k and t_k+1 and so the same s(τ), and their relative
    position stays on the segment between two points of the task's set (the convexity
    argument of the module docstring). Agent i's link of duration T may move it by at most
    reach_i(T) = min(v_i (1 - f) T, a_i f (1 - f) T²) (peak speed and acceleration of the
    profile at v_i and a_i), per coordinate, or in the 2-norm where ``round`` (the unicycle's
    look-ahead point); the program asks for (1 - μ) reach_i(T), the exact check for reach_i(T).
    The limits come from each model's ``plan_limits`` (:mod:`stldecomp.control.dynamics`).
    """

    speed: tuple[float, ...]
    accel: tuple[float, ...] = ()
    round: tuple[bool, ...] = ()
    rise: float = 0.0

    def fraction(self, duration: Array) -> Array:
        """f(T) of links of durations T."""
        T = np.asarray(duration, dtype=float)
        if self.rise <= 0.0:
            return np.zeros_like(T)
        return np.minimum(0.5, self.rise / np.where(T > 0, T, np.inf))

    def reach(self, agent: int, duration: float, scale: float = 1.0) -> float:
        """scale · reach_i(T) of the agent at plan index ``agent`` (scale = 1 - μ in the program)."""
        v = scale * self.speed[agent]
        f = float(self.fraction(np.asarray(duration)))
        far = v * (1.0 - f) * duration
        a = self.accel[agent] if self.accel else math.inf
        if f <= 0.0 or not math.isfinite(a):
            return far
        return min(far, scale * a * f * (1.0 - f) * duration * duration)

    def is_round(self, agent: int) -> bool:
        return bool(self.round[agent]) if self.round else False

    @property
    def is_linear(self) -> bool:
        """Constant speed between an agent's points, as for single integrators."""
        return self.rise <= 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"rise": self.rise, "speed": list(self.speed), "accel": [
            a if math.isfinite(a) else "inf" for a in self.accel], "round": list(self.round)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PlanMotion:
        return cls(tuple(float(v) for v in data["speed"]), tuple(float(v) for v in data.get("accel", ())),
                   tuple(bool(v) for v in data.get("round", ())), float(data.get("rise", 0.0)))

    def scaled(self, f: float) -> PlanMotion:
        """The motion with every length times ``f`` (speeds and accelerations; τ is a time)."""
        return PlanMotion(tuple(v * f for v in self.speed), tuple(a * f for a in self.accel),
                          self.round, self.rise)


def plan_motion(scenario: Scenario, speed_margin: float = PLAN_SPEED_MARGIN,
                models: Sequence[Any] | None = None) -> PlanMotion:
    """The plan's motion for the scenario's agents and their models (``dynamics``, overrides;
    or ``models``, one per agent, anything with ``plan_limits``).

    ``rise`` is the largest v_i/a_i of the agents with an acceleration bound (the double
    integrator's time to reach its cruise speed), 0 when none has one.
    """
    limits: list[tuple[float, float, bool]] = []
    if models is None:
        from .control.dynamics import build_model

        built: dict[Any, tuple[float, float, bool]] = {}
        for agent in scenario.agent_ids:
            spec = scenario.agent_dynamics_spec(agent)
            if spec not in built:
                model = build_model(spec, scenario.dim, scenario.speed_bound)
                built[spec] = model.plan_limits(speed_margin)
            limits.append(built[spec])
    else:
        cache: dict[int, tuple[float, float, bool]] = {}
        for model in models:
            if id(model) not in cache:
                cache[id(model)] = model.plan_limits(speed_margin) if hasattr(model, "plan_limits") \
                    else (float(model.max_speed), math.inf, False)
            limits.append(cache[id(model)])
    ratios = [v / a for v, a, _ in limits if math.isfinite(a)]
    return PlanMotion(tuple(v for v, _, _ in limits), tuple(a for _, a, _ in limits),
                      tuple(r for _, _, r in limits), max(ratios, default=0.0))


def same_motion(plan: Plan, motion: PlanMotion | None, scenario: Scenario) -> bool:
    """Whether ``plan`` moves the agents as ``motion`` says (None and the single integrators'
    motion at the scenario's speed bound both mean the constant-speed plan)."""
    if motion is not None and _is_single_integrator_motion(motion, scenario.speed_bound):
        motion = None
    return _motion_key(plan.motion) == _motion_key(motion)


def saved_plan(scenario: Scenario) -> Plan | None:
    """The plan saved with ψ̄ in its file (``decomposition.plan``), or None; the saved witness
    (``decomposition.witness``) is read too.

    For the commands that validate or run a ψ̄ file (``check``, ``simulate``): a malformed
    saved plan or witness is an error of the file (:class:`ScenarioError` at the section),
    whatever the run does with it (a ``safety_radius``, a range or link events, another
    controller or model make the run plan anew), never passed over in silence. ``verify``
    reads them itself and fails (exit 1) naming them.
    """
    from .certificate import WITNESS_KEY, witness_from_data

    section = scenario.decomposition or {}
    if section.get(WITNESS_KEY) is not None:
        try:
            witness_from_data(section[WITNESS_KEY], scenario.dim)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ScenarioError(f"malformed saved witness: {exc}", f"decomposition.{WITNESS_KEY}") from None
    data = section.get("plan")
    if data is None:
        return None
    try:
        return Plan.from_dict(data, scenario)
    except ScenarioError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ScenarioError(f"malformed saved plan: {exc}", "decomposition.plan") from None


def check_reach(scenario: Scenario) -> None:
    """Refuse agents' models whose plan cannot move them at all in floating point: a
    :class:`~stldecomp.errors.ScenarioError` naming the parameter (a speed, acceleration, turn
    rate or look-ahead near zero; :func:`stldecomp.control.dynamics.check_plan_reach`).

    Called where a plan of the scenario's own models is made or written as relations
    (:func:`joint_satisfiability` with the speed bound, :func:`link_reach`): such a scenario is
    valid as a file (it loads and saves), but every plan of it was refused and reported as
    "satisfiable only with zero robustness: some sets merely touch (degenerate)".
    """
    if scenario.__dict__.get("_reach_checked"):  # the scenario is immutable: once is enough
        return
    if scenario.dynamics is None and not scenario.agent_dynamics:
        # single integrators: a plan moves them (1 - μ) v T, far above the floor unless v T is
        # below the scenario's size (then the full check, which names max_speed)
        size = max((abs(c) for x in scenario.agents.values() for c in x), default=0.0)
        v = scenario.speed_bound
        # any task's end is at most the horizon T: the first one decides most teams cheaply
        if not (scenario.tasks and v * scenario.tasks[0].interval[1] >= size) and v * scenario.horizon < size:
            from .control.dynamics import check_plan_reach

            check_plan_reach(scenario)
    else:
        from .control.dynamics import check_plan_reach

        check_plan_reach(scenario)
    object.__setattr__(scenario, "_reach_checked", True)


def link_reach(scenario: Scenario, speed_margin: float = PLAN_SPEED_MARGIN
               ) -> Callable[[AgentId, float], tuple[float, bool]]:
    """(agent, Δt) -> (how far the plan may move the agent over a link of Δt, whether in the
    2-norm): ((1 - μ) v Δt, False) for single integrators (per coordinate), (1 - μ) reach_i(Δt)
    of its model otherwise (:class:`PlanMotion`). Used where the plan's speed links are written
    as relations (stage 1 of the decomposition, inside eq. 12)."""
    check_reach(scenario)
    v = plan_speed(scenario, speed_margin)
    motion = _own_motion(scenario, speed_margin, None)
    if motion is None:
        return lambda agent, dt: (v * dt, False)
    where = {a: i for i, a in enumerate(scenario.agent_ids)}

    def reach(agent: AgentId, dt: float) -> tuple[float, bool]:
        i = where[agent]
        return motion.reach(i, dt, 1.0 - speed_margin), motion.is_round(i)

    return reach


def _is_single_integrator_motion(motion: PlanMotion, v: float) -> bool:
    """The motion of a team of single integrators at the one bound v: the plan of issue 10."""
    return motion.is_linear and not any(motion.round) and all(s == v for s in motion.speed)


# ------------------------------------------------------------------------ the plan
@dataclass(frozen=True, eq=False)
class Plan:
    """Piecewise positions w_i(t) of every agent: the reference of the controller.

    ``times`` (K,) starts at t0; ``positions`` (K, N, n) are the agents' plan positions at
    those instants (agents in ``agents`` order), held after the last one. ``speed`` is v and
    ``speed_margin`` μ (the plan moves at most at (1 - μ) v); ``depth`` δ is the smallest ĥ over
    every task at every instant it is active (:func:`check_plan`). ``motion`` says how the
    points are joined (:class:`PlanMotion`; None: straight lines at constant speed, bounded
    by v in the ∞-norm, the single integrators' plan) and ``knots`` (K, N) which instants are
    an agent's own points (default: all); with a rest-to-rest profile an agent stops at its
    knots only, and its positions at the other instants follow from its knots.
    """

    times: Array
    agents: tuple[AgentId, ...]
    positions: Array
    speed: float
    speed_margin: float
    depth: float
    motion: PlanMotion | None = None
    knots: NDArray[np.bool_] | None = None

    def __post_init__(self) -> None:
        K = len(self.times)
        N = len(self.agents)
        if self.knots is None:
            knots = np.ones((K, N), dtype=bool)
        else:
            knots = np.asarray(self.knots, dtype=bool).copy()
            if K:
                knots[0] = True
                knots[-1] = True
        object.__setattr__(self, "knots", knots)
        object.__setattr__(self, "_all", np.arange(N))
        if not self.profiled or K < 2:
            return
        start, seg_end = self._link_start, self._link_end
        # Per segment and agent, the link's start time, duration and profile fraction, once.
        ta = self.times[start]
        T = self.times[seg_end] - ta
        motion = self.motion
        assert motion is not None
        object.__setattr__(self, "_ta", ta)
        object.__setattr__(self, "_T", np.where(T > 0, T, 1.0))
        object.__setattr__(self, "_moving", T > 0)
        object.__setattr__(self, "_f", motion.fraction(T))
        # Positions between knots follow from the knots and the profile (bit-exact at knots).
        cols = np.arange(N)
        P = np.array(self.positions, dtype=float)
        for k in range(1, K - 1):
            off = ~knots[k]
            if off.any():
                P[k, off] = self._at(k, float(self.times[k]), cols[off])[0]
        object.__setattr__(self, "positions", P)

    @cached_property
    def _link_start(self) -> NDArray[np.intp]:
        """(K, N): the last knot of each agent at or before instant k (made when first asked
        for: a constant-speed plan, as the verifier makes it, never needs it)."""
        K = len(self.times)
        assert self.knots is not None  # made in __post_init__
        idx = np.where(self.knots, np.arange(K)[:, None], -1)
        return np.maximum.accumulate(idx, axis=0)

    @cached_property
    def _link_end(self) -> NDArray[np.intp]:
        """(K, N): segment k (t_k, t_k+1) lies on the link from ``_link_start[k]`` to this."""
        K = len(self.times)
        assert self.knots is not None
        rev = np.where(self.knots, np.arange(K)[:, None], K)[::-1]
        end = np.minimum.accumulate(rev, axis=0)[::-1]  # the first knot at or after k
        return np.vstack([end[1:], end[-1:]]) if K else end

    def with_depth(self, depth: float) -> Plan:
        """The same plan with its certified depth δ (a copy that shares the arrays: nothing of
        the plan depends on δ, so nothing is made again)."""
        made = object.__new__(type(self))  # copy.copy's result, without its protocol
        made.__dict__.update(self.__dict__)
        made.__dict__["depth"] = float(depth)
        return made

    @property
    def profiled(self) -> bool:
        """Whether agents move on the rest-to-rest profile (not at constant speed)."""
        return self.motion is not None and not self.motion.is_linear

    @property
    def t0(self) -> float:
        return float(self.times[0])

    def index(self, agent: AgentId) -> int:
        return self.agents.index(agent)

    def _segment(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 1))

    def _at(self, k: int, t: float, cols: NDArray[np.intp] | None = None) -> tuple[Array, Array, Array]:
        """(w, ẇ, ẅ) at t in segment k of the agents ``cols`` (None: all), on their links'
        profiles."""
        if cols is None and hasattr(self, "_f"):
            # all agents, from the per-link data of __post_init__ (the step loop's case)
            start: NDArray[np.intp] = self._link_start[k]
            end: NDArray[np.intp] = self._link_end[k]
            T_k: Array = self._T[k]  # type: ignore[attr-defined]
            s, ds, dds = profile((t - self._ta[k]) / T_k, self._f[k])  # type: ignore[attr-defined]
            a = self.positions[start, self._all]  # type: ignore[attr-defined]
            d = self.positions[end, self._all] - a  # type: ignore[attr-defined]
            moving = self._moving[k][:, None]  # type: ignore[attr-defined]
            return (a + s[:, None] * d, np.where(moving, (ds / T_k)[:, None] * d, 0.0),
                    np.where(moving, (dds / (T_k * T_k))[:, None] * d, 0.0))
        if cols is None:
            start = self._link_start[k]
            end = self._link_end[k]
            cols = self._all  # type: ignore[attr-defined]
        else:
            start = self._link_start[k, cols]
            end = self._link_end[k, cols]
        ta, tb = self.times[start], self.times[end]
        T = tb - ta
        safe = np.where(T > 0, T, 1.0)
        motion = self.motion
        f = motion.fraction(T) if motion is not None else np.zeros_like(T)
        s, ds, dds = profile((t - ta) / safe, f)
        a = self.positions[start, cols]
        d = self.positions[end, cols] - a
        moving = (T > 0)[:, None]
        return (a + s[:, None] * d, np.where(moving, (ds / safe)[:, None] * d, 0.0),
                np.where(moving, (dds / (safe * safe))[:, None] * d, 0.0))

    def state(self, t: float) -> tuple[Array, Array, Array]:
        """(w(t), ẇ(t), ẅ(t)) of all agents, each (N, n), in one evaluation (right derivatives;
        zero velocity and acceleration before t0 and after the end)."""
        k = self._segment(t)
        if k + 1 >= len(self.times) or t < self.times[0]:
            w = self.positions[k] if t > self.times[0] else self.positions[0]
            return w, np.zeros_like(w), np.zeros_like(w)
        if self.profiled:
            return self._at(k, t)
        return self.position(t), self.velocity(t), np.zeros_like(self.positions[0])

    def position(self, t: float) -> Array:
        """w(t) of all agents, (N, n)."""
        k = self._segment(t)
        if k + 1 >= len(self.times) or t <= self.times[0]:
            return self.positions[k] if t > self.times[0] else self.positions[0]
        if self.profiled:
            return self._at(k, t)[0]
        lam = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        return self.positions[k] + lam * (self.positions[k + 1] - self.positions[k])

    def velocity(self, t: float) -> Array:
        """ẇ(t) of all agents (right derivative), (N, n); zero before t0 and after the end."""
        k = self._segment(t)
        if k + 1 >= len(self.times) or t < self.times[0]:
            return np.zeros_like(self.positions[0])
        if self.profiled:
            return self._at(k, t)[1]
        return (self.positions[k + 1] - self.positions[k]) / (self.times[k + 1] - self.times[k])

    def acceleration(self, t: float) -> Array:
        """ẅ(t) of all agents (right derivative), (N, n); zero on constant-speed plans."""
        k = self._segment(t)
        if not self.profiled or k + 1 >= len(self.times) or t < self.times[0]:
            return np.zeros_like(self.positions[0])
        return self._at(k, t)[2]

    def scaled(self, f: float) -> Plan:
        """The same plan with every length times ``f`` (exact for a power of two)."""
        return Plan(self.times, self.agents, self.positions * f, self.speed * f, self.speed_margin,
                    self.depth * f, None if self.motion is None else self.motion.scaled(f), self.knots)

    def agent_path(self, agent: AgentId) -> tuple[Array, Array]:
        """Agent i's own plan: its breakpoints (times (M,), positions (M, n)), t0 first.

        The plan of one agent is all it needs to track; instants inside a stretch where it
        stands still are left out.
        """
        k = self.index(agent)
        p = self.positions[:, k, :]
        own = np.flatnonzero(self.knots[:, k])  # type: ignore[index]
        keep = [0]
        if own.size > 2:
            # Only points inside a stretch where the agent stands still (bit for bit) are left
            # out: interpolation gives them back exactly, whatever the scale.
            mid = own[1:-1]
            still = np.all(p[mid] == p[own[:-2]], axis=1) & np.all(p[mid] == p[own[2:]], axis=1)
            keep.extend(int(m) for m in mid[~still])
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
        data = {"t0": self.t0, "speed": self.speed, "speed_margin": self.speed_margin,
                "depth": self.depth, "points": witness_to_data(points)}
        if self.motion is not None:
            data["motion"] = self.motion.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], scenario: Scenario) -> Plan:
        """The plan of :meth:`to_dict` on the instants of all agents' breakpoints; ValueError
        (or KeyError) saying what is malformed."""
        from .certificate import witness_from_data

        if not isinstance(data, Mapping):
            raise ValueError("expected a mapping")  # noqa: TRY004 - malformed data, reported as a value
        for key in ("points", "speed", "speed_margin", "depth"):
            if key not in data:
                raise ValueError(f"missing key {key!r}")
        for key in ("speed", "speed_margin", "depth"):
            value = data[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{key}: expected a finite number, got {value!r}")
        # The ranges a plan's numbers have (μ < 1 leaves the plan a speed; a double
        # integrator's plan needs μ > 0, and verify of μ = 0 was an internal error).
        for key, ok, expected in (("speed", data["speed"] > 0, "> 0"),
                                  ("speed_margin", 0 < data["speed_margin"] < 1, "in (0, 1)"),
                                  ("depth", data["depth"] >= 0, ">= 0")):
            if not ok:
                raise ValueError(f"{key}: expected a number {expected}, got {data[key]!r}")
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
        t0 = data.get("t0")
        if t0 is not None and not (isinstance(t0, (int, float)) and not isinstance(t0, bool)
                                   and abs(t0 - times[0]) <= TIME_EPS):
            raise ValueError(f"t0: expected the time of the first instant ({times[0]:g}), got {t0!r}")
        positions = np.empty((len(times), len(agents), scenario.dim))
        knots = np.zeros((len(times), len(agents)), dtype=bool)
        for k, a in enumerate(agents):
            ts = np.asarray([t for t, _ in tracks[a]])
            ps = np.asarray([p for _, p in tracks[a]], dtype=float)
            exact = np.searchsorted(ts, times)
            for d in range(scenario.dim):
                positions[:, k, d] = np.interp(times, ts, ps[:, d])
            hit = (exact < len(ts)) & (ts[np.minimum(exact, len(ts) - 1)] == times)
            positions[hit, k, :] = ps[exact[hit]]  # breakpoints bit for bit
            knots[:, k] = hit
        motion = PlanMotion.from_dict(data["motion"]) if data.get("motion") is not None else None
        return cls(times, agents, positions, float(data["speed"]), float(data["speed_margin"]),
                   float(data["depth"]), motion,
                   knots if motion is not None and not motion.is_linear else None)


def _dense(instants: PlanInstants, scenario: Scenario, x0: Mapping[AgentId, Sequence[float]],
           own: Mapping[AgentId, Array], anchored: bool = True) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Times (t0 and the instants after it) and every agent's positions at all of them.

    An agent's own points are joined by straight lines from x0 at t0; a point at t0 itself (a
    task active at t0) is x0 (the speed link with Δt = 0 makes them equal in the program).
    Not ``anchored`` (no speed bound: Def. 2's question), an own point at t0 is kept instead.
    """
    t0 = instants.t0
    later = [t > t0 + TIME_EPS for t in instants.times]
    times = np.asarray([t0, *[t for t, keep in zip(instants.times, later) if keep]])
    slot = np.cumsum(later)  # instant k after t0 is times[slot[k]]
    ids = scenario.agent_ids
    N, n = len(ids), scenario.dim
    positions = np.empty((len(times), N, n))
    positions[0] = np.asarray([x0[a] for a in ids], dtype=float).reshape(N, n)
    knots = np.zeros((len(times), N), dtype=bool)
    rows: list[int] = []
    cols: list[int] = []
    parts: list[Array] = []
    for i, a in enumerate(ids):
        ks = instants.points.get(a, ())
        if not ks:
            continue
        after = [later[k] for k in ks]
        if not anchored and not after[0]:
            positions[0, i] = own[a][0]  # its own point at t0 (the first of its points)
        if all(after):
            rows.extend(slot[k] for k in ks)
            parts.append(own[a])
        elif any(after):
            m = np.flatnonzero(after)
            rows.extend(slot[ks[j]] for j in m)
            parts.append(own[a][m])
        else:
            continue
        cols.extend([i] * (len(rows) - len(cols)))
    if parts:
        positions[rows, cols] = np.concatenate(parts)
        knots[rows, cols] = True
    knots[0] = True
    _join(times, positions, knots)
    return times, positions, knots


def _join(times: Array, positions: Array, knots: NDArray[np.bool_]) -> None:
    """Fill in ``positions`` (K, N, n) between each agent's knots (``knots`` (K, N), all True
    at k = 0) on straight lines, holding the last knot after it: what ``np.interp`` gives on
    each agent's knots, with its formula (slope (p_b - p_a)/(t_b - t_a), then slope (t - t_a)
    + p_a), for all agents at once."""
    K = len(times)
    if K < 2 or knots.all():
        return
    k = np.arange(K)[:, None]
    before = np.maximum.accumulate(np.where(knots, k, 0), axis=0)  # the last knot at or before k
    held = k > before[-1]  # after the agent's last knot
    inner = ~(knots | held)  # between two knots
    if inner.any():
        after = np.minimum.accumulate(np.where(knots, k, K)[::-1], axis=0)[::-1]
        kk, ii = np.nonzero(inner)
        ka, kb = before[kk, ii], after[kk, ii]
        pa = positions[ka, ii]
        slope = (positions[kb, ii] - pa) / (times[kb] - times[ka])[:, None]
        positions[kk, ii] = slope * (times[kk] - times[ka])[:, None] + pa
    kk, ii = np.nonzero(held)
    if kk.size:
        positions[kk, ii] = positions[before[kk, ii], ii]


# ------------------------------------------------------------------------ checks
@dataclass(frozen=True)
class PlanCheck:
    """The exact check of a plan: ``ok``, the depth δ it certifies, and what fails."""

    ok: bool
    depth: float
    reasons: tuple[str, ...] = ()
    speed_used: float = 0.0  # the largest ||Δw||_inf / (v Δt) over all links


def _active_spans(scenario: Scenario, t0: float) -> list[tuple[Task, float, float]]:
    """Every task whose active span [lo, hi] does not end before t0, with the span from t0
    (a task running at t0 counts from t0)."""
    floor = t0 - TIME_EPS
    return [(task, max(lo, t0), hi) for task in scenario.tasks
            for lo, hi in (task.active_interval,) if not hi < floor]


def check_plan(scenario: Scenario, plan: Plan, speed: bool = True,
               motion: PlanMotion | None = None) -> PlanCheck:
    """Check ``plan`` exactly against ``scenario``: every task, at every instant, and the speed.

    Every task active after the plan's t0 must have its end points among the plan's instants
    (then it is checked at every instant of its span, which by convexity covers the span);
    ĥ >= 0 is required everywhere, also in exact arithmetic where floating point is not
    conclusive (:func:`stldecomp.exact.unit_depths`; the certified depth is the least ĥ),
    and with ``speed``
    every agent's consecutive positions are at most v Δt apart (∞-norm), or, for other models,
    within the reach of the plan's motion, which must be that of the agents' models (``motion``,
    default: the scenario's, :func:`plan_motion`). No solver is involved.
    """
    reasons: list[str] = []
    if tuple(plan.agents) != scenario.agent_ids or plan.positions.shape[1:] != (len(scenario.agents),
                                                                              scenario.dim):
        return PlanCheck(False, -np.inf, ("the plan's agents or dimension differ from the scenario's",))
    times = plan.times
    # (the same comparisons as numpy's == on plain floats; shapes: checked above)
    if speed and abs(plan.t0) <= TIME_EPS \
            and plan.positions[0].tolist() != [list(x) for x in scenario.agents.values()]:
        reasons.append("the plan does not start at the initial states")
    tl: list[float] = times.tolist()
    if not (all(map(math.isfinite, tl)) and np.isfinite(plan.positions).all()):
        # a NaN compares false with every bound: no check below could fail on it
        return PlanCheck(False, -np.inf, (*reasons, "the plan has times or positions that are not finite"))
    depth = np.inf
    index = {a: k for k, a in enumerate(plan.agents)}
    spans = _active_spans(scenario, plan.t0)
    why: list[str | None] = [None] * len(spans)  # per task, in task order
    # One pass over the tasks (plain Python: on a few dozen tasks numpy's calls cost more than
    # the work, issue 15): per task that has its ends among the plan's instants, the run of
    # instants it is checked at, its agents j (head) and i (tail; -1: one agent), and its
    # group (exact.group_key), so that each group's tasks come out consecutive.
    ordered = all(a <= b for a, b in pairwise(tl))
    runs: list[range | list[int]] = []
    heads_of: list[int] = []
    tails_of: list[int] = []
    groups: dict[tuple[str, int], list[int]] = {}
    eps = TIME_EPS
    for m, (task, a, b) in enumerate(spans):
        if ordered:
            # a task's instants are one run of the sorted times, found by bisection
            k0, k1 = bisect_left(tl, a - eps), bisect_right(tl, b + eps)
            run: range | list[int] = range(k0, k1)
            found = k1 > k0 and abs(tl[k0] - a) <= eps and abs(tl[k1 - 1] - b) <= eps
        else:  # a plan file's times need not be sorted
            run = np.flatnonzero((times >= a - eps) & (times <= b + eps)).tolist()
            found = bool(run) and abs(tl[run[0]] - a) <= eps and abs(tl[run[-1]] - b) <= eps
        runs.append(run)
        edge = task.edge
        if edge is None:
            heads_of.append(index[task.agent])  # type: ignore[index]  # one agent: not None
            tails_of.append(-1)
        else:
            heads_of.append(index[edge[1]])
            tails_of.append(index[edge[0]])
        if found:
            groups.setdefault(group_key(task.predicate), []).append(m)
        else:
            why[m] = f"task {task.id}: the plan has no point at the ends of [{a:g}, {b:g}]"
            depth = -np.inf
    if groups:
        # Every (task, instant) at once, the tasks of one group together: z = w_j - w_i (w_i
        # alone, less 0, for one agent), ĥ per point with one evaluation per group, the least
        # per task.
        order = [m for members in groups.values() for m in members]
        keys = [key for key, members in groups.items() for _ in members]
        # The points' rows in the positions seen as rows (k N + agent, one gather for heads
        # and tails); a tail of -1 (one agent) is a row of zeros appended after them.
        K, N, n = plan.positions.shape
        flat = plan.positions.reshape(K * N, n)
        at_head: list[int] = []
        at_tail: list[int] = []
        owner: list[int] = []
        starts = [0]
        for slot, m in enumerate(order):
            run = runs[m]
            owner.extend([slot] * len(run))
            j, i = heads_of[m], tails_of[m]
            if isinstance(run, range):
                at_head.extend(range(run.start * N + j, run.stop * N + j, N))
                at_tail.extend(range(run.start * N + i, run.stop * N + i, N) if i >= 0 else [K * N] * len(run))
            else:
                at_head.extend(k * N + j for k in run)
                at_tail.extend(k * N + i if i >= 0 else K * N for k in run)
            starts.append(len(at_head))
        if min(tails_of) < 0:
            flat = np.concatenate((flat, np.zeros((1, n))))
        P = len(at_head)
        picked = flat[at_head + at_tail]
        heads, tails = picked[:P], picked[P:]
        tasks = [spans[m][0] for m in order]
        depths = unit_depths([t.predicate for t in tasks], np.asarray(owner), heads, tails,
                             starts=starts, keys=keys)
        holds = depths.least >= 0.0
        every = bool(holds.all())
        if not every:
            for j in np.flatnonzero(~holds).tolist():
                values = depths.values[starts[j]:starts[j + 1]]
                worst = int(np.argmin(values))
                why[order[j]] = (f"task {tasks[j].id} fails at the plan at t = {tl[at_head[starts[j] + worst] // N]:g} "
                                 f"(h = {values[worst]:.3g})")
        depth = min(depth, float(depths.least.min()))
        # ĥ >= 0 in floating point, and in exact (rational) arithmetic, or it is not trusted.
        if not (depths.exact.all() if every else depths.exact[holds].all()):
            why.append("some task holds at the plan only up to rounding")
    reasons.extend(r for r in why if r is not None)
    used = 0.0
    own = _own_motion(scenario, plan.speed_margin, motion) if speed else None
    if speed and plan.motion is None and own is None and plan.speed != scenario.speed_bound:
        # the speed the moves are checked against is the scenario's, not the one the plan
        # says (an edited plan of speed 100 passed verify: "reachable at the speed bound 2")
        reasons.append(f"the plan's speed v = {plan.speed:g} is not the scenario's speed bound "
                       f"{scenario.speed_bound:g}")
    if speed and _motion_key(plan.motion) != _motion_key(own):
        reasons.append("the plan's motion (speeds, accelerations, profile) is not that of the "
                       "agents' models")
    if speed and len(times) > 1:
        used, moves = _check_motion(plan, times)
        reasons.extend(moves)
        if plan.profiled:
            reasons.extend(_check_links(scenario, plan))
    depth = float(depth) if math.isfinite(depth) else (DEPTH_CAP if depth > 0 else depth)
    return PlanCheck(not reasons, depth, tuple(reasons), used)


def _check_motion(plan: Plan, times: Array) -> tuple[float, list[str]]:
    """The largest ratio of a move to its reach, and the agents that move too far.

    Constant speed (no profile): every agent's step between consecutive instants is at most
    v_i Δt (∞-norm, or 2-norm where the motion is round), which covers its links as well
    (straight lines at constant speed). Rest-to-rest profile: every link between an agent's
    consecutive knots moves it by at most reach_i(T) (:class:`PlanMotion`).
    """
    motion = plan.motion
    N = len(plan.agents)
    if plan.profiled and motion is not None:
        ratios = np.zeros(N)
        worst: list[tuple[float, int, float, float]] = []
        for i in range(N):
            ks = np.flatnonzero(plan.knots[:, i])  # type: ignore[index]
            d = np.diff(plan.positions[ks, i, :], axis=0)
            norm = np.linalg.norm(d, axis=1) if motion.is_round(i) else np.max(np.abs(d), axis=1)
            for m, (step, T) in enumerate(zip(norm, np.diff(times[ks]))):
                reach = motion.reach(i, float(T))
                ratio = step / reach if reach > 0 else (np.inf if step > 0 else 0.0)
                ratios[i] = max(ratios[i], ratio)
                if step > reach:
                    worst.append((float(step - reach), i, float(times[ks[m]]), float(times[ks[m + 1]])))
        why = []
        if worst:
            _, i, ta, tb = max(worst)
            why.append(f"agent {plan.agents[i]} moves farther than its model reaches between "
                       f"t = {ta:g} and t = {tb:g} in the plan")
        return float(ratios.max(initial=0.0)), why
    diff = plan.positions[1:] - plan.positions[:-1]
    moved = reduce_last(np.maximum, np.abs(diff))  # (K-1, N)
    dt = (times[1:] - times[:-1])[:, None]
    limit: Array | None = None  # per agent; None: every agent at the plan's v
    if motion is None:
        allowed = dt * plan.speed  # (K-1, 1), the same products as v_i Δt per agent
    else:
        limit = np.asarray(motion.speed, dtype=float)
        rnd = np.asarray(motion.round, dtype=bool) if motion.round else np.zeros(N, dtype=bool)
        if rnd.any():
            moved = np.where(rnd[None, :], np.linalg.norm(diff, axis=2), moved)
        allowed = limit[None, :] * dt
    if dt.min() > 0:
        ratio = moved / allowed
    else:
        ratio = np.where(dt > 0, moved / np.where(dt > 0, allowed, 1.0), np.where(moved > 0, np.inf, 0.0))
    why = []
    if (moved > allowed).any():
        kk, ii = np.unravel_index(int(np.argmax(moved - allowed)), moved.shape)
        v = plan.speed if limit is None else limit[ii]
        why.append(f"agent {plan.agents[ii]} moves faster than v = {v:g} between "
                   f"t = {times[kk]:g} and t = {times[kk + 1]:g} in the plan")
    return float(ratio.max()), why


def _motion_key(motion: PlanMotion | None) -> tuple[Any, ...] | None:
    if motion is None:
        return None
    return (motion.speed, motion.accel, motion.round, motion.rise)


def _check_links(scenario: Scenario, plan: Plan) -> list[str]:
    """With a rest-to-rest profile the convexity argument needs, for every task active on
    [t_k, t_k+1], each of its agents either on a link from t_k to t_k+1 exactly or standing
    still over its link (then the relative plan state runs along a segment)."""
    times = plan.times
    index = {a: k for k, a in enumerate(plan.agents)}
    start: NDArray[np.intp] = plan._link_start
    end: NDArray[np.intp] = plan._link_end
    why = []
    for task, lo, hi in _active_spans(scenario, plan.t0):
        ks = np.flatnonzero((times >= lo - TIME_EPS) & (times <= hi + TIME_EPS))[:-1]
        for a in task.agents:
            i = index[a]
            exact = (start[ks, i] == ks) & (end[ks, i] == ks + 1)
            still = np.all(plan.positions[start[ks, i], i] == plan.positions[end[ks, i], i], axis=-1)
            bad = ks[~(exact | still)]
            if bad.size:
                why.append(f"task {task.id}: agent {a} has no plan point at t = {times[bad[0]]:g} "
                           f"or t = {times[bad[0] + 1]:g} while the task is active")
                break
    return why


# ------------------------------------------------------------------------ the program
def _program(
    tasks: Sequence[Task],
    scenario: Scenario,
    t0: float,
    x0: Mapping[AgentId, Sequence[float]],
    speed: float | None,
    relax: bool,
    spans: Sequence[tuple[float, float]] | None = None,
    motion: PlanMotion | None = None,
    speed_margin: float = PLAN_SPEED_MARGIN,
    separations: Sequence[Separation] = (),
    depth_floor: float = 0.0,
) -> tuple[ConicProgram, PlanInstants, dict[tuple[int, AgentId], NDArray[np.int64]], int | None,
           dict[tuple[int, str], int]]:
    """Plan variables per (instant, agent); maximise the common depth d, or, if ``relax``,
    minimise the slacks σ that let every requirement ĥ >= -σ give way.

    ``speed`` (None: no speed links) is (1 - μ) v; with a ``motion`` other than the single
    integrators' at v, every link asks for (1 - μ) reach_i(Δt) instead (:class:`PlanMotion`),
    in the 2-norm (a second-order cone) where the motion is round. Further kinds of plan rows
    (``separations``: :func:`_add_separations`) are written after the tasks and the speed."""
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
        legacy = motion is None or _is_single_integrator_motion(motion, scenario.speed_bound)
        where = {a: i for i, a in enumerate(scenario.agent_ids)}
        for agent, prev, k, dt in speed_links(instants):
            cur = Aff.var(w[(k, agent)])
            before = Aff.constant(x0[agent]) if prev is None else Aff.var(w[(prev, agent)])
            diff = cur + (-before)
            rows = np.repeat(np.arange(n), diff.cols.shape[1])
            if legacy:
                reach = speed * dt
            else:
                i = where[agent]
                reach = motion.reach(i, dt, 1.0 - speed_margin)  # type: ignore[union-attr]
                if motion.is_round(i):  # type: ignore[union-attr]
                    # (reach, Δw) in the second-order cone: ||Δw||_2 <= reach
                    prog.add_soc(rows + 1, diff.cols.reshape(-1), diff.vals.reshape(-1),
                                 np.r_[reach, diff.const], n + 1)
                    continue
            prog.add_le(rows, diff.cols.reshape(-1), diff.vals.reshape(-1), reach - diff.const)
            prog.add_le(rows, diff.cols.reshape(-1), -diff.vals.reshape(-1), reach + diff.const)
    if separations:
        _add_separations(prog, separations, instants, w, x0, motion, depth, depth_floor)
    return prog, instants, w, depth, slacks


# ------------------------------------------------------------------------ separation rows
#: The plan keeps pairs this many effective safety radii apart where it can (docs/dynamics.md):
#: room for the collision barrier, which starts to bind only inside the radius's neighbourhood.
SEPARATION_FACTOR: float = 1.25
#: Pairs that come closer than this many separation distances in a first plan get rows.
SEPARATION_REACH: float = 2.0
#: b of the configuration P + b X0 whose directions are the rows' normals at an instant
#: (:func:`separations_around`): small, so that the first plan's directions decide where it
#: keeps agents apart, and the initial configuration where it puts them on one spot.
SEPARATION_BLEND: float = 0.1
#: Rounds of linearisation: rows around the first plan, then rows for the pairs the second
#: plan brings close (the first round moves agents, and new pairs meet).
SEPARATION_ROUNDS: int = 4


@dataclass(frozen=True)
class Separation:
    """A plan row n·(w_j(t_k) - w_i(t_k)) >= distance: agents i and j apart at instant k (index
    into the program's instants), n a unit normal. A half-space inside {||d|| >= distance}:
    linear (convex), conservative, and it cannot let the pair swap sides at t_k."""

    k: int
    i: AgentId
    j: AgentId
    normal: tuple[float, ...]
    distance: float


def _position_aff(instants: PlanInstants, w: Mapping[tuple[int, AgentId], NDArray[np.int64]],
                  x0: Mapping[AgentId, Sequence[float]], agent: AgentId, k: int,
                  motion: PlanMotion | None) -> Aff:
    """w_agent(t_k) as an affine function of the plan variables: its own point at t_k, else
    the point between its neighbouring own points (or x0 at t0) on its link's profile."""
    if (k, agent) in w:
        return Aff.var(w[(k, agent)])
    ks = instants.points.get(agent, ())
    before = [m for m in ks if m < k]
    after = [m for m in ks if m > k]
    t_k = instants.times[k]
    if before:
        prev: Aff = Aff.var(w[(before[-1], agent)])
        t_a = instants.times[before[-1]]
    else:
        prev, t_a = Aff.constant(x0[agent]), instants.t0
    if not after:
        return prev
    t_b = instants.times[after[0]]
    T = t_b - t_a
    f = motion.fraction(np.asarray(T)) if motion is not None else np.asarray(0.0)
    s = float(profile(np.asarray((t_k - t_a) / T if T > 0 else 1.0), f)[0])
    return prev.scaled(1.0 - s) + Aff.var(w[(after[0], agent)]).scaled(s)


def _add_separations(prog: ConicProgram, separations: Sequence[Separation], instants: PlanInstants,
                     w: Mapping[tuple[int, AgentId], NDArray[np.int64]],
                     x0: Mapping[AgentId, Sequence[float]], motion: PlanMotion | None,
                     depth: int | None, depth_floor: float) -> None:
    """Soft rows n·d >= distance - σ, σ >= 0, Σσ weighted by :data:`SEPARATION_WEIGHT` in the
    objective, with the common depth kept >= ``depth_floor``: the plan keeps pairs apart where
    the tasks leave room, never at the cost of a plan (σ > 0 says where it cannot)."""
    if depth is not None:
        prog.add_le([0], [depth], [-1.0], [-depth_floor])
    sigma = prog.variables(len(separations))
    prog.add_le(np.arange(len(separations)), sigma, -np.ones(len(separations)),
                np.zeros(len(separations)))
    prog.minimise(sigma, SEPARATION_WEIGHT)
    for row, s in zip(separations, sigma):
        d = _position_aff(instants, w, x0, row.j, row.k, motion) + (
            -_position_aff(instants, w, x0, row.i, row.k, motion))
        A = -np.asarray(row.normal, dtype=float)[None, :]
        rows, cols, vals, const = d.dot_rows(A)
        prog.add_le(np.r_[rows, 0], np.r_[cols, s], np.r_[vals, -1.0],
                    np.asarray([-row.distance]) - const)


def separation_distance(scenario: Scenario) -> float | None:
    """The distance the plan keeps between agents: :data:`SEPARATION_FACTOR` times the effective
    safety radius r + 2 max ℓ (the plan is on the unicycles' look-ahead points); None without a
    ``safety_radius``."""
    if scenario.safety_radius is None:
        return None
    from .control.dynamics import build_model

    ahead = max((float(getattr(build_model(scenario.agent_dynamics_spec(a), scenario.dim,
                                           scenario.speed_bound), "look_ahead", 0.0))
                 for a in scenario.agent_ids), default=0.0)
    return SEPARATION_FACTOR * (float(scenario.safety_radius) + 2.0 * ahead)


def close_pairs(plan: Plan, distance: float) -> list[tuple[int, int, int, Array, bool]]:
    """(segment g, i, j, d, inside) for every pair of plan indices i < j that comes closer than
    :data:`SEPARATION_REACH` × ``distance`` on segment g (t_g, t_g+1) of the plan: d = w_j - w_i
    at the closest approach of the straight relative segment between the instants (exact for
    the constant-speed plan; on the rest-to-rest profile the agents of a pair may be on links
    of different lengths, and the straight segment is the approximation used), ``inside``
    whether that approach lies strictly inside the segment."""
    from scipy.spatial import cKDTree

    out: list[tuple[int, int, int, Array, bool]] = []
    reach = SEPARATION_REACH * distance
    for g in range(len(plan.times) - 1):
        P0, P1 = plan.positions[g], plan.positions[g + 1]
        move = float(np.max(np.linalg.norm(P1 - P0, axis=1), initial=0.0))
        # a pair that comes within reach is within reach + move at the segment's midpoint
        for i, j in sorted(cKDTree(0.5 * (P0 + P1)).query_pairs(reach + move)):
            d0 = P0[j] - P0[i]
            delta = (P1[j] - P1[i]) - d0
            dd = float(delta @ delta)
            lam = min(1.0, max(0.0, -float(d0 @ delta) / dd)) if dd > 0 else 0.0
            d = d0 + lam * delta
            if float(np.linalg.norm(d)) < reach:
                out.append((g, i, j, d, 0.0 < lam < 1.0))
    return out


def _normal(plan: Plan, i: int, j: int, d: Array, t: float, scale: float) -> Array:
    """The unit direction of d, or, for a pair (nearly) on top of each other, the normal of its
    relative velocity at t (so that the two pass side by side), or the last axis."""
    norm = float(np.linalg.norm(d))
    if norm > 1e-9 * max(scale, 1.0):
        return d / norm
    V = plan.velocity(t)
    rel = V[j] - V[i]
    normal = np.zeros_like(d)
    if rel.size >= 2 and float(np.linalg.norm(rel[:2])) > 0:
        normal[0], normal[1] = -rel[1], rel[0]
        return normal / np.linalg.norm(normal)
    normal[-1] = 1.0
    return normal


#: Weight of the separation slacks Σσ against the depth δ in the plan's objective (both
#: lengths): a unit of separation is worth this many units of depth.
SEPARATION_WEIGHT: float = 10.0
#: The separated plan keeps at least this fraction of the first plan's common depth δ.
SEPARATION_DEPTH_SHARE: float = 0.9
#: cos of the angle beyond which two normals of one pair and instant are taken as opposed.
_OPPOSED: float = -0.5


def _side(v: Array, axis: Array, scale: float) -> Array | None:
    """The unit component of v across the unit ``axis``; where v lies along it, the axis turned
    by 90° in the first two coordinates; None in one dimension."""
    side = v - float(v @ axis) * axis
    if float(np.linalg.norm(side)) <= 1e-12 * max(scale, 1.0):
        if axis.size < 2:
            return None
        side = np.zeros_like(axis)
        side[0], side[1] = -axis[1], axis[0]
    return side / float(np.linalg.norm(side))


def _beside(d0: Array, d1: Array, closest: Array) -> Array:
    """The unit normal of the relative segment from d0 to d1 on the side of its closest point to
    the origin: n·d >= distance at both ends moves the whole segment beside the origin."""
    path = d1 - d0
    length = float(np.linalg.norm(path))
    side = _side(closest, path / length, length) if length > 1e-12 else None
    if side is None:
        return closest / max(float(np.linalg.norm(closest)), 1e-300)
    return side


def _tilted(d0: Array, d1: Array, distance: float) -> Array | None:
    """A unit n with n·d0 = ``distance`` (d0 fixed, at least that far) turned as far as it may
    from d0 towards d1's side: the half-space n·d >= distance that contains d0 and asks d1 to
    move least, so that the relative segment from d0 to d1 passes beside the origin. None when
    d0 itself is closer than ``distance``."""
    r0 = float(np.linalg.norm(d0))
    if r0 < distance * (1 + 1e-9):
        return None
    u = d0 / r0
    side = _side(d1, u, r0)
    if side is None:
        return u
    cos = distance / r0
    return cos * u + math.sqrt(max(0.0, 1.0 - cos * cos)) * side


def separations_around(plan: Plan, instants: PlanInstants, distance: float) -> list[Separation]:
    """The separation rows that keep the pairs a first ``plan`` brings close apart, the
    linearisation of ||d|| >= ``distance`` around it, at the program's instants after t0:

    * at every instant where a pair is within :data:`SEPARATION_REACH` × ``distance``,
      n·d >= distance with n the direction of d there in the configuration P + b X0
      (:data:`SEPARATION_BLEND`; X0 the initial positions);
    * where a pair comes closer than ``distance`` strictly inside a segment (the plan takes
      them through each other between instants), n·d >= distance at both ends of the segment
      with one n, the normal of the relative segment towards its closest point (:func:`_beside`:
      a half-space holds on the whole relative segment when it holds at its ends); on the
      first segment d(t0) is fixed: there n is turned from the direction of d(t0) as far as it
      may while n·d(t0) >= distance still holds (:func:`_tilted`), so the pair passes beside.

    A segment's row gives way to the instant's own one when the two normals are nearly opposed
    (more than 120° apart: both would leave no room); otherwise both are kept (a wedge)."""
    from scipy.spatial import cKDTree

    where = {float(t): k for k, t in enumerate(instants.times)}
    rows: dict[tuple[int, int, int], list[Array]] = {}
    reach = SEPARATION_REACH * distance
    for g, t in enumerate(plan.times):
        k = where.get(float(t))
        if k is None or t <= plan.t0 + TIME_EPS:
            continue
        P = plan.positions[g]
        # The normals of one configuration, P + b X0: the rows of an instant never contradict
        # each other (that configuration, scaled up, meets them all), also where the first
        # plan puts several agents on one spot (their directions in P alone are noise).
        C = P + SEPARATION_BLEND * plan.positions[0]
        for i, j in cKDTree(P).query_pairs(reach):
            i, j = min(i, j), max(i, j)
            rows[(k, i, j)] = [_normal(plan, i, j, C[j] - C[i], float(t), distance)]
    for g, i, j, d, inside in close_pairs(plan, distance):
        if not inside or float(np.linalg.norm(d)) >= distance:
            continue
        ends = [(plan.times[h], plan.positions[h, j] - plan.positions[h, i]) for h in (g, g + 1)]
        fixed = [e for t, e in ends if t <= plan.t0 + TIME_EPS]  # d(t0): the program cannot move it
        if fixed:
            n_fixed = _tilted(fixed[0], ends[1][1], distance)
            if n_fixed is None:
                continue
            n = n_fixed
        else:
            n = _beside(ends[0][1], ends[1][1], d)
        for t, _ in ends:
            k = where.get(float(t))
            if k is None or t <= plan.t0 + TIME_EPS:
                continue
            have = rows.setdefault((k, i, j), [])
            if all(float(n @ m) >= _OPPOSED for m in have):
                have.append(n)
    return [Separation(k, plan.agents[i], plan.agents[j], tuple(float(v) for v in n), distance)
            for (k, i, j), normals in sorted(rows.items()) for n in normals]


@dataclass(frozen=True)
class Satisfiability:
    """Whether some trajectory satisfies every task (G exactly, F at its aimed-at instant).

    ``plan`` is the certified plan when satisfiable; ``witness`` its positions per instant
    (the older form, kept for callers that read it; made from the plan when read, since
    ``verify`` at 1,000 agents spent 0.2 s building it for nobody).
    """

    satisfiable: bool
    depth: float
    instant: float | None = None
    tasks: tuple[str, ...] = ()
    message: str = ""
    #: Satisfiable only with zero robustness: the sets merely touch (|depth| <= tolerance).
    #: Boolean semantics (h >= 0) can hold, but no trajectory has ρ > 0 and no controller can
    #: hold such a task robustly.
    degenerate: bool = False
    plan: Plan | None = field(default=None, repr=False)

    @property
    def witness(self) -> dict[float, dict[AgentId, tuple[float, ...]]]:
        """The plan's positions at every instant ({} without a plan)."""
        return _witness(self.plan) if self.plan is not None else {}


def _culprits(tasks: Sequence[Task], scenario: Scenario, t0: float, x0: Mapping,
              speed: float | None, motion: PlanMotion | None = None,
              speed_margin: float = PLAN_SPEED_MARGIN) -> tuple[float | None, tuple[str, ...]]:
    """Relax every requirement by σ >= 0 (ĥ >= -σ), minimise Σσ, name those with σ > 0."""
    prog, instants, _, _, slacks = _program(tasks, scenario, t0, x0, speed, relax=True,
                                            motion=motion, speed_margin=speed_margin)
    sol = prog.solve()
    if not sol.solved:
        return None, ()
    bad = [(instants.times[k], tid) for (k, tid), s in slacks.items() if -sol.x[s] > SATISFIABILITY_TOL]
    if not bad:
        return None, ()
    first = min(t for t, _ in bad)
    return first, tuple(sorted({tid for t, tid in bad if t == first}))


def _constant_plan(scenario: Scenario, tasks: Sequence[Task], t0: float, x0: Mapping,
                   v: float | None, speed: bool, speed_margin: float,
                   motion: PlanMotion | None = None, requested: PlanMotion | None = None
                   ) -> Satisfiability | None:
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
                                        spans=[(first, first)] * len(tasks), motion=motion,
                                        speed_margin=speed_margin)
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
    knots = None
    if motion is not None and not motion.is_linear:  # from x0 at t0 to w at the first instant
        knots = np.zeros((len(times), len(scenario.agents)), dtype=bool)
        knots[0] = True
        knots[times >= first - TIME_EPS] = True
    plan = Plan(times, scenario.agent_ids, positions, scenario.speed_bound, speed_margin, 0.0,
                motion, knots)
    checked = check_plan(scenario, plan, speed=speed, motion=requested)
    if not checked.ok or checked.depth <= SATISFIABILITY_TOL:
        return None
    plan = Plan(times, scenario.agent_ids, plan.positions, scenario.speed_bound, speed_margin,
                checked.depth, motion, knots)
    return Satisfiability(True, checked.depth, message=f"satisfiable: a plan that stays at one "
                          f"position per agent, common depth {checked.depth:.3g}",
                          plan=plan)


def _own_motion(scenario: Scenario, speed_margin: float, motion: PlanMotion | None) -> PlanMotion | None:
    """The motion to plan with: the given one, else the scenario's models'; None for single
    integrators at the one speed bound (the constant-speed plan, bit for bit as before)."""
    if motion is None:
        if scenario.dynamics is None and not scenario.agent_dynamics:
            return None
        motion = plan_motion(scenario, speed_margin)
    if _is_single_integrator_motion(motion, scenario.speed_bound):
        return None
    return motion


def joint_satisfiability(
    scenario: Scenario,
    speed: bool = True,
    t0: float = 0.0,
    x0: Mapping[AgentId, Sequence[float]] | None = None,
    speed_margin: float = PLAN_SPEED_MARGIN,
    quick: bool = True,
    motion: PlanMotion | None = None,
    separations: Sequence[Separation] = (),
    depth_floor: float = 0.0,
) -> Satisfiability:
    """Whether a plan exists: positions that satisfy every task and (``speed``) are reachable.

    With ``speed`` (default) the plan starts at (t0, x0) (default: 0 and the initial states)
    and moves at most at (1 - μ) v (:func:`plan_speed`); ``speed=False`` asks only whether some
    trajectory satisfies the tasks, the notion of Def. 2 (conflicting conjunction). With
    ``quick`` a plan that stays at one position per agent is tried first (linear in the tasks;
    :func:`_constant_plan`); :func:`make_plan` asks for the deepest plan instead. ``motion``
    is how the agents move (default :func:`plan_motion` of the scenario's models: the plan is
    per model, the same for ``check``, ``decompose``, ``verify`` and ``simulate``).
    """
    if speed and motion is None:
        check_reach(scenario)  # (a motion given is its caller's to check)
    x0 = dict(scenario.agents) if x0 is None else dict(x0)
    tasks = list(scenario.tasks)
    v = plan_speed(scenario, speed_margin) if speed else None
    requested = motion
    motion = _own_motion(scenario, speed_margin, requested) if speed else None
    if not any(t.active_interval[1] >= t0 - TIME_EPS for t in tasks):
        return Satisfiability(True, DEPTH_CAP, message="no task requires anything",
                              plan=_static_plan(scenario, t0, x0, speed_margin))
    if quick and not separations:
        constant = _constant_plan(scenario, [t for t in tasks if t.active_interval[1] >= t0 - TIME_EPS],
                                  t0, x0, v, speed, speed_margin, motion, requested)
        if constant is not None:
            return constant
    prog, instants, w, depth_idx, _ = _program(tasks, scenario, t0, x0, v, relax=False,
                                               motion=motion, speed_margin=speed_margin,
                                               separations=separations, depth_floor=depth_floor)
    sol = prog.solve()
    d = float(sol.x[depth_idx]) if sol.solved and depth_idx is not None else -np.inf
    plan: Plan | None = None
    if sol.solved:
        own = {a: np.asarray([sol.x[w[(k, a)]] for k in ks]) for a, ks in instants.points.items()}
        times, positions, knots = _dense(instants, scenario, x0, own, anchored=speed)
        kept = knots if motion is not None and not motion.is_linear else None
        plan = Plan(times, scenario.agent_ids, positions, scenario.speed_bound, speed_margin, 0.0,
                    motion, kept)
        checked = check_plan(scenario, plan, speed=speed, motion=requested)
        plan = plan.with_depth(checked.depth)
        if checked.ok and checked.depth > SATISFIABILITY_TOL:
            return Satisfiability(True, checked.depth, message=f"satisfiable: a plan with common "
                                  f"depth {checked.depth:.3g} at every end point",
                                  plan=plan)
    if plan is not None and d >= -SATISFIABILITY_TOL:
        # |d| within tolerance (or a plan at depth ~0 that rounding pushes out): the sets
        # touch. Satisfiable in the Boolean sense only.
        return Satisfiability(True, d, message="satisfiable only with zero robustness: some "
                              "sets merely touch (degenerate)",
                              degenerate=True, plan=plan)
    instant, names = _culprits(tasks, scenario, t0, x0, v, motion, speed_margin)
    if instant is None:
        instant = min(instants.times)
        names = tuple(sorted({t.id for t in tasks}))
    return Satisfiability(
        False, d, instant, names,
        f"no positions satisfy tasks {', '.join(names)} together at t = {instant:g}"
        + (f" (within the agents' speed bound {scenario.speed_bound:g}, margin {speed_margin:g}"
           + (", and their models' reach" if motion is not None else "") + ")"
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
    motion: PlanMotion | None = None,
    separate: bool = True,
) -> Plan:
    """The plan of ``scenario`` from (t0, x0) with the largest common depth, checked exactly.

    ``motion``: how the agents move (default: the scenario's models, :func:`plan_motion`).
    With a ``safety_radius`` (and ``separate``) the plan is solved a second time with
    separation rows around the first (:func:`separations_around`): the pairs it brings within
    :data:`SEPARATION_REACH` separation distances are kept :func:`separation_distance` apart at
    the instants, where that still leaves a plan.
    Raises :class:`~stldecomp.errors.InfeasibleError` naming the tasks and the first instant
    that make a plan impossible (or only degenerate: the sets merely touch).
    """
    sat = joint_satisfiability(scenario, True, t0, x0, speed_margin, quick=False, motion=motion)
    if not sat.satisfiable or sat.plan is None or sat.degenerate:
        reason = sat.message if not sat.satisfiable else "the tasks hold only with zero depth"
        raise InfeasibleError(f"no plan reaches every task at the speed bound: {reason}",
                              sat.tasks or tuple(t.id for t in scenario.tasks))
    distance = separation_distance(scenario) if separate else None
    if distance is None:
        return sat.plan
    return _separated(scenario, sat.plan, distance, t0, x0, speed_margin, motion)


def _separated(scenario: Scenario, first: Plan, distance: float, t0: float,
               x0: Mapping[AgentId, Sequence[float]] | None, speed_margin: float,
               motion: PlanMotion | None) -> Plan:
    """The plan again with separation rows around ``first`` (linearised once), if that is still
    a plan with positive depth; else ``first`` (the tasks need the agents closer, or the rows
    cut the plan off: the controller's collision barrier then decides, docs/dynamics.md)."""
    spans = [t.active_interval for t in scenario.tasks]
    instants = plan_instants(spans, [t.agents for t in scenario.tasks], t0)
    plan, rows = first, list[Separation]()
    for _ in range(SEPARATION_ROUNDS):
        have = set(rows)
        more = [r for r in separations_around(plan, instants, distance) if r not in have]
        if not more:
            break
        rows += more
        sat = joint_satisfiability(scenario, True, t0, x0, speed_margin, quick=False, motion=motion,
                                   separations=rows, depth_floor=SEPARATION_DEPTH_SHARE * first.depth)
        if not sat.satisfiable or sat.plan is None or sat.degenerate:
            break
        plan = sat.plan
    return plan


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
        times, positions, knots = _witness_dense(scenario, witness)
        motion = _own_motion(scenario, PLAN_SPEED_MARGIN, None)
        plan = Plan(times, scenario.agent_ids, positions, scenario.speed_bound, PLAN_SPEED_MARGIN, 0.0,
                    motion, knots if motion is not None and not motion.is_linear else None)
    checked = check_plan(scenario, plan)
    if not checked.ok:
        return None
    return Satisfiability(True, checked.depth, message=f"satisfiable: the plan certificate holds "
                          f"exactly (common depth {checked.depth:.3g})",
                          plan=plan)


def _witness_dense(scenario: Scenario, witness: Mapping[float, Mapping[AgentId, Sequence[float]]]
                   ) -> tuple[Array, Array, NDArray[np.bool_]]:
    """:func:`_dense` of witness positions per instant: times 0 and the instants after it,
    every agent's positions there (x0 at 0, its witness points at theirs, straight lines
    between them, held after its last), and which are its own points; read from the witness
    in one pass, not agent by agent. Points of agents the scenario does not have are left out."""
    instants = sorted({0.0, *(float(t) for t in witness if t > TIME_EPS)})
    ids = scenario.agent_ids
    K, N, n = len(instants), len(ids), scenario.dim
    slot = {t: k for k, t in enumerate(instants)}
    col = {a: i for i, a in enumerate(ids)}
    at: list[int] = []  # k N + i of every point: one scatter into the positions seen as rows
    points: list[Sequence[float]] = []
    for t, pos in witness.items():
        if t > TIME_EPS:
            base = slot[float(t)] * N
            if pos.keys() <= col.keys():
                at.extend([base + col[a] for a in pos])
                points.extend(pos.values())
                continue
            for a, p in pos.items():
                i = col.get(a)
                if i is not None:
                    at.append(base + i)
                    points.append(p)
    times = np.asarray(instants)
    positions = np.empty((K, N, n))
    knots = np.zeros((K, N), dtype=bool)
    rows = positions.reshape(K * N, n)  # views: agent i at instant k is row k N + i
    marks = knots.reshape(K * N)
    rows[:N] = np.asarray([scenario.agents[a] for a in ids], dtype=float).reshape(N, n)
    marks[:N] = True
    if points:
        values = np.asarray(points, dtype=float)
        if values.shape != (len(points), n):
            raise ValueError(f"witness positions must have {n} coordinates (dim), got shape "
                             f"{values.shape[1:]}")
        where = np.asarray(at)
        rows[where] = values
        marks[where] = True
    # Each agent's number of points and last instant (x0 at instant 0 counts): when no agent
    # has a gap between two of its points, only the holds after the last points are left of
    # _join's work, done here with one gather (on a few dozen points a plain pass over them
    # costs less than _join's numpy calls).
    count = [1] * N
    last = [0] * N
    for r in at:
        k, i = divmod(r, N)
        count[i] += 1
        last[i] = max(last[i], k)
    if count == [k + 1 for k in last]:
        held_to = [k * N + i for i in range(N) for k in range(last[i] + 1, K)]
        if held_to:
            rows[held_to] = rows[[last[i] * N + i for i in range(N) for _ in range(last[i] + 1, K)]]
    else:
        _join(times, positions, knots)
    return times, positions, knots
