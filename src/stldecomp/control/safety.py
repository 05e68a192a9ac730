"""Inter-agent collision avoidance: control barrier functions ‖y_i - y_j‖ >= r between agents
that sense each other.

An agent senses the *positions* of the agents within ``sensing_radius`` of it (every agent when
the scenario sets none). Sensing is not communication: the pairs need not be edges of G_c, and
no task information is exchanged; the controller uses only the sensed positions (and, for
double integrators, the sensed velocities, which a position sensor differentiates). For every
sensed pair (i, j) both agents write half of one barrier condition, as for a collaborative
task (``docs/dynamics.md``), so that when both meet their halves the centralised condition
holds. The safety rows are hard: in the controller's fallback QP only the task rows get slack
(safety wins, the task slack is reported); only if the safety rows and the input box alone are
infeasible do they get slack too, and that is reported separately.

Barriers, with d = y_j - y_i, D = ‖d‖ - r_e, d̂ = d / ‖d‖ and r_e the effective radius:

* relative degree 1 (single integrators, unicycles' look-ahead points): h = ‖d‖ - r_e and
  ḣ >= -κ_s h, i.e. agent j writes d̂·ẏ_j >= -½ κ_s h and agent i writes -d̂·ẏ_i >= -½ κ_s h.
  ‖·‖ is convex, so for a single integrator the held input keeps h >= (1 - κ_s dt) h >= 0
  exactly at the samples (κ_s dt <= 1): no discretisation allowance.
* relative degree 2 (double integrators, accelerations bounded by ā): the braking-distance
  barrier h = d̂·ḋ + φ(D), φ(D) = min(κ_s D, √(2 α D)) (α = ``braking_fraction``·ā, the relative
  deceleration the pair reserves for avoidance; with both agents braking at ā along d̂ the pair
  can decelerate at 2ā, so α <= ā keeps room for the tasks). Far out (D > 2α/κ_s²) h >= 0 means
  the pair can still stop before D = 0; near D = 0, where √ has an unbounded slope, it is the
  exponential CBF ḋ + κ_s D >= 0. h is of relative degree 1 in the accelerations:
  ḣ = d̂·d̈ + (‖ḋ‖² - (d̂·ḋ)²)/‖d‖ + φ'(D) (d̂·ḋ) >= -κ_s h.

The effective radius is r_e = r + ℓ_i + ℓ_j for unicycles controlled at look-ahead distance ℓ
(their real positions are within ℓ of the controlled points) and r_e = r otherwise.

Pairs far apart cannot make their row bind: a row is written only for pairs closer than the
*active range*, beyond which no input in the box violates it (derivation in
``docs/dynamics.md``): r_e + 2 s/κ_s for relative degree 1 (s the largest output speed), and
r_e + (V + α/κ_s)²/(2α) for relative degree 2 (V = 2 v̄ √n the largest relative speed).
Dropping those rows leaves every QP unchanged, so the pruning is exact. For a team of double
integrators the search radius is also capped, at every step, by
:meth:`SafetyModel.braking_range` of the team's current largest speed, beyond which every
input in the box meets the row (at 100 agents: 378 rows a step on average instead of 8,629,
the same inputs, twice the throughput). Mixed pairs (a double integrator and an agent of
relative degree 1) are described at :meth:`SafetyModel._mixed_pairs`.

Discretisation allowance (what a sampled run may lose below r, tested): with the input held
over dt, the output's deviation from its first-order prediction over one step is at most
e = ½ ÿ_max dt², and h_{k+1} >= (1 - κ_s dt) h_k - (e_i + e_j) at worst, so the samples keep
‖p_i - p_j|| >= r - (e_i + e_j)/(κ_s dt) (:func:`discretisation_allowance`): 0 for single
integrators, ½ ω̄ √(v̄² + ℓ² ω̄²) dt² per unicycle, and ā dt² for double integrators (the
braking barrier's square root is evaluated at the sample, a first-order error of the same size).

>>> import numpy as np
>>> from stldecomp.control.dynamics import SingleIntegrator
>>> team = SafetyModel.of([SingleIntegrator(2), SingleIntegrator(2)], radius=1.0)
>>> rows = team.rows(np.array([[0.0, 0.0], [1.5, 0.0]]), np.zeros((2, 2)))
>>> rows.agent.tolist(), (rows.G + 0.0).tolist(), rows.rhs.tolist()
([1, 0], [[1.0, 0.0], [-1.0, 0.0]], [-1.25, -1.25])
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .dynamics import AgentDynamics, DoubleIntegrator, Unicycle

if TYPE_CHECKING:
    from ..plan import Plan

__all__ = [
    "BRAKING_FRACTION",
    "CLEARANCE_SAMPLES",
    "PLAN_TUBE_SHARE",
    "SAFETY_GAIN",
    "SafetyModel",
    "SafetyRows",
    "discretisation_allowance",
    "min_pairwise_distance",
    "plan_clearances",
]

Array = NDArray[np.float64]

#: κ_s [1/s] of ḣ >= -κ_s h for the collision barriers: as fast as the task barriers' κ (the
#: agents may approach each other as briskly as a task boundary), κ_s·dt = 0.25 at the default
#: step.
SAFETY_GAIN: float = 5.0

#: α/ā of the double integrator's braking barrier: the pair reserves the deceleration of one
#: agent's full bound (half of what the two can do together) for avoidance.
BRAKING_FRACTION: float = 1.0

#: Teams up to this size find their close pairs from all N(N-1)/2 distances; larger ones with
#: scipy's cKDTree (measured at 100 agents: the tree is 4x faster than the 4950 distances).
_DENSE_PAIRS: int = 32

#: Below this distance two agents' relative direction is undefined: the barrier uses the
#: direction of their index order instead (a collision already happened).
_COINCIDENT: float = 1e-9


@dataclass(frozen=True, eq=False)
class SafetyRows:
    """Collision rows at one instant: agent index, row G (K, n) on y^(r), right-hand side, pair.

    Agent ``agent[k]`` must keep ``G[k] · y^(r)_agent >= rhs[k]`` (y^(r) = ẏ for relative
    degree 1, ÿ for 2); ``pair[k]`` is (i, j) with ``agent[k]`` one of them.
    """

    agent: NDArray[np.intp]
    G: Array
    rhs: Array
    pair: NDArray[np.intp]
    #: With plan tubes: the plain barrier's right-hand sides of the same rows, the fall-back
    #: when the tubes leave an agent's QP infeasible (either keeps h >= 0; None without tubes).
    rhs_plain: Array | None = None

    @property
    def count(self) -> int:
        return int(self.agent.shape[0])


def _output_speed(model: AgentDynamics) -> float:
    """The largest 2-norm of ẏ the model's input box allows (relative degree 1)."""
    if isinstance(model, Unicycle):
        return math.hypot(model.max_speed, model.look_ahead * model.max_turn_rate)
    return model.max_speed * math.sqrt(model.dim)


#: c of the plan's collision tubes b = h - g_p(t) + c g_min (:meth:`SafetyModel.with_plan`):
#: the tube keeps h >= (1 - c) g_min, half the plan's least clearance of the pair.
PLAN_TUBE_SHARE: float = 0.5
#: Samples per plan segment at which the plan's clearance of a pair is measured (besides the
#: instants; between samples the closest approach of the straight relative segment counts).
CLEARANCE_SAMPLES: int = 8


def plan_clearances(plan: Plan, inflation: Array, radius: float, reach: float) -> dict[tuple[int, int], float]:
    """g_min of every pair (i, j), i < j, that the plan brings within ``reach``: the least over
    the plan of ||w_j - w_i|| - r_e (r_e = radius + inflation_i + inflation_j), measured at the
    instants and :data:`CLEARANCE_SAMPLES` points inside every segment, with the closest
    approach of the straight relative segment between consecutive samples (exact for the
    constant-speed plan)."""
    times = np.concatenate([np.linspace(plan.times[g], plan.times[g + 1], CLEARANCE_SAMPLES + 2)[:-1]
                            for g in range(len(plan.times) - 1)] + [plan.times[-1:]])
    P = np.stack([plan.position(float(t)) for t in times])
    move = float(np.max(np.linalg.norm(np.diff(P, axis=0), axis=2), initial=0.0))
    best: dict[tuple[int, int], float] = {}
    for m in range(len(times)):
        a = P[m]
        b = P[m + 1] if m + 1 < len(times) else a
        pairs = cKDTree(0.5 * (a + b)).query_pairs(reach + move, output_type="ndarray")
        if len(pairs) == 0:
            continue
        i, j = pairs[:, 0], pairs[:, 1]
        d0 = a[j] - a[i]
        delta = (b[j] - b[i]) - d0
        dd = np.einsum("kn,kn->k", delta, delta)
        lam = np.clip(-np.einsum("kn,kn->k", d0, delta) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        closest = np.linalg.norm(d0 + lam[:, None] * delta, axis=1)
        gap = closest - (radius + inflation[i] + inflation[j])
        for ii, jj, g in zip(i.tolist(), j.tolist(), gap.tolist()):
            key = (ii, jj) if ii < jj else (jj, ii)
            if g < best.get(key, math.inf):
                best[key] = g
    return best


@dataclass(frozen=True, eq=False)
class SafetyModel:
    """The collision barriers of a team: radius, sensing radius, gains and per-agent data."""

    radius: float
    sensing_radius: float
    relative_degree: int
    inflation: Array  # per agent ℓ_i (look-ahead) added to the radius
    active_range: float
    gain: float = SAFETY_GAIN
    braking: float = 0.0  # α of the braking barrier (relative degree 2)
    #: g_min of the pairs the plan keeps apart (:meth:`with_plan`), as an (N, N) matrix
    #: (nan: no tube for the pair); None without a plan.
    clearance: Array | None = None
    #: A team mixing relative degrees 1 and 2: every agent's degree, and the active ranges of
    #: the pairs of degrees (1, 1), (2, 2) and (1, 2) (:meth:`of`); None for one degree.
    degrees: NDArray[np.intp] | None = None
    ranges: tuple[float, float, float] | None = None
    #: The largest output speed of the team's agents of relative degree 1 (2-norm): the bound
    #: on the disturbance a degree-1 agent is to a double integrator in a mixed pair.
    first_order_speed: Array | None = None
    #: ā√n of the team's largest acceleration bound (double integrators; 0 without).
    max_acceleration_norm: float = 0.0

    def with_plan(self, plan: Plan) -> SafetyModel:
        """The model with *plan collision tubes* for the pairs the plan keeps apart (relative
        degree 1; docs/dynamics.md). For a pair with plan clearance g_p(t) = ||d_p(t)|| - r_e
        whose least value g_min is positive, the barrier b = h - g_p(t) + c g_min
        (:data:`PLAN_TUBE_SHARE`) replaces h = ||d|| - r_e while b >= 0: b >= 0 implies
        h >= g_p - c g_min >= (1 - c) g_min > 0, and along the plan b = c g_min with ḃ = 0, so
        the row never binds while the pair follows its plan (the plain barrier binds whenever
        the plan passes within a few radii at a speed above κ_s h). Where b < 0 (the pair is
        off its plan) the plain barrier is used, and an agent whose QP the tubes make
        infeasible falls back to the plain rows (``SafetyRows.rhs_plain``) before any slack:
        at each step either condition keeps h >= 0 at the next sample (the plain one directly,
        the tube's through b >= 0), so the switch is safe."""
        if self.relative_degree != 1 and self.degrees is None:
            return self
        N = self.inflation.shape[0]
        C = np.full((N, N), np.nan)
        first = np.ones(N, dtype=bool) if self.degrees is None else self.degrees == 1
        reach = (self.query_radius if self.ranges is None
                 else min(self.sensing_radius, max(self.ranges[0], self.ranges[2])))
        for (i, j), g in plan_clearances(plan, self.inflation, self.radius, reach).items():
            if g > 0 and (first[i] or first[j]):  # no tubes for two double integrators
                C[i, j] = C[j, i] = g
        return replace(self, clearance=C)

    @classmethod
    def of(cls, models: Sequence[AgentDynamics], radius: float,
           sensing_radius: float | None = None, gain: float = SAFETY_GAIN,
           braking_fraction: float = BRAKING_FRACTION) -> SafetyModel:
        degree_of = np.asarray([m.relative_degree for m in models], dtype=np.intp)
        inflation = np.array([m.look_ahead if isinstance(m, Unicycle) else 0.0 for m in models])
        r_e = radius + 2.0 * float(inflation.max(initial=0.0))
        root_n = math.sqrt(models[0].dim)
        first = [m for m in models if m.relative_degree == 1]
        second = [m for m in models if isinstance(m, DoubleIntegrator)]
        if len(first) + len(second) != len(models):
            raise ValueError("collision barriers are written for relative degrees 1 and 2")
        braking = 0.0
        range_1 = range_2 = range_12 = 0.0
        speed_1 = max((_output_speed(m) for m in first), default=0.0)
        if first:
            range_1 = r_e + 2.0 * speed_1 / gain
        if second:
            braking = braking_fraction * min(m.max_acceleration for m in second)
            V = 2.0 * max(m.max_speed for m in second) * root_n
            range_2 = r_e + (V + braking / gain) ** 2 / (2.0 * braking)
        if first and second:
            # Mixed pairs (:meth:`_mixed_pairs`): the degree-1 agent's row holds for any input
            # once κ_s h >= V_a + s_b, the double integrator's once ½κ_s² h >= ½κ_s s_b
            # + 3/2 κ_s V_a + ā √n (its right-hand side below the least -û·u of the box).
            V_a = max(m.max_speed for m in second) * root_n
            a_max = max(m.max_acceleration for m in second) * root_n
            h_di = 2.0 * (0.5 * gain * speed_1 + 1.5 * gain * V_a + a_max) / gain**2
            range_12 = r_e + max((V_a + speed_1) / gain, h_di)
        sensing = math.inf if sensing_radius is None else float(sensing_radius)
        mixed = bool(first and second)
        degree = 2 if second else 1
        active = max(range_1, range_2, range_12)
        return cls(float(radius), sensing, degree, inflation, active, gain, braking,
                   degrees=degree_of if mixed else None,
                   ranges=(range_1, range_2, range_12) if mixed else None,
                   first_order_speed=(np.array([_output_speed(m) if m.relative_degree == 1 else 0.0
                                                for m in models]) if mixed else None),
                   max_acceleration_norm=max((m.max_acceleration for m in second), default=0.0) * root_n)

    @property
    def query_radius(self) -> float:
        """Pairs closer than this get a row: sensed and within the active range."""
        return min(self.sensing_radius, self.active_range)

    def braking_range(self, speed: float) -> float:
        """The range beyond which the braking barrier's row of two double integrators, both
        at most ``speed`` fast (2-norm), is met by every input in the box (relative degree 2).

        The row's right-hand side is at most ½(-κ_s φ + (κ_s + φ') V) with V = 2·``speed``
        (the closing speed's bound; the tangential term only lowers it), and the least of
        ±d̂·u over the box is >= -ā√n: the row holds for every input once
        κ_s φ >= (κ_s + φ') V + 2ā√n, i.e. D >= (2κ_s V + c)/κ_s² where φ = κ_s D and
        φ >= φ* = (κ_s V + c + √((κ_s V + c)² + 4κ_s α V))/(2κ_s) where φ = √(2αD)
        (c = 2ā√n, ā the largest bound). Smaller than :attr:`active_range` (its V is twice the
        speed bound) whenever the team moves below its bound, which is most of the time."""
        k, alpha = self.gain, self.braking
        V = 2.0 * speed
        c = 2.0 * self.max_acceleration_norm
        linear = (2.0 * k * V + c) / (k * k)
        b = k * V + c
        phi = (b + math.sqrt(b * b + 4.0 * k * alpha * V)) / (2.0 * k)
        return self.radius + 2.0 * float(self.inflation.max(initial=0.0)) + max(linear, phi * phi / (2.0 * alpha))

    def pairs(self, positions: Array, speed: float | None = None) -> NDArray[np.intp]:
        """The pairs (i, j), i < j, of agents closer than :attr:`query_radius` (positions);
        for a team of double integrators whose outputs are at most ``speed`` fast, closer
        than :meth:`braking_range` too (the rows of the others hold for every input)."""
        N = positions.shape[0]
        if N < 2:
            return np.zeros((0, 2), dtype=np.intp)
        radius = self.query_radius
        if speed is not None and self.degrees is None and self.relative_degree == 2:
            radius = min(radius, self.braking_range(speed))
        if N <= _DENSE_PAIRS:
            i, j = np.triu_indices(N, 1)
            diff = positions[j] - positions[i]
            close = np.einsum("kn,kn->k", diff, diff) <= radius * radius
            found = np.stack([i[close], j[close]], axis=1).astype(np.intp)
            return found if self.degrees is None else self._within_class_range(positions, found)
        pairs = cKDTree(positions).query_pairs(radius, output_type="ndarray")
        pairs = np.asarray(pairs, dtype=np.intp).reshape(-1, 2)
        return pairs if self.degrees is None else self._within_class_range(positions, pairs)

    def _within_class_range(self, positions: Array, pairs: NDArray[np.intp]) -> NDArray[np.intp]:
        """Of the pairs found within the largest range, those within their own class's."""
        assert self.degrees is not None and self.ranges is not None
        if pairs.shape[0] == 0:
            return pairs
        i, j = pairs[:, 0], pairs[:, 1]
        kind = self.degrees[i] + self.degrees[j] - 2  # 0: (1, 1), 2: (2, 2), 1: mixed
        limit = np.array([self.ranges[0], self.ranges[2], self.ranges[1]])[kind]
        limit = np.minimum(limit, self.sensing_radius)
        diff = positions[j] - positions[i]
        return pairs[np.einsum("kn,kn->k", diff, diff) <= limit * limit]

    def rows(self, y: Array, ydot: Array, positions: Array | None = None,
             plan_y: Array | None = None, plan_v: Array | None = None,
             period: float | None = None) -> SafetyRows:
        """Both halves of every sensed pair's condition, from outputs y (N, n) and, for
        relative degree 2, output velocities ẏ (N, n). ``positions`` (real) decide sensing.
        With :meth:`with_plan` and the plan's outputs ``plan_y`` and velocities ``plan_v`` at
        this instant, pairs within their plan tube get the tube's row instead (each agent
        answering for its own plan velocity and half of the rest, as the task tubes). With a
        ``period`` Δ (``plan_v`` then the plan's mean velocity over [t, t + Δ]) the tube uses
        the mean rate of g_p over the step, (g_p(t + Δ) - g_p(t))/Δ: ||d_p|| is convex along
        the plan's segments, and its tangent would under-estimate how fast the plan's
        clearance changes at a fast close pass (measured: 0.174 against a radius of 0.2)."""
        speed = None
        if self.degrees is None and self.relative_degree == 2 and y.shape[0] > 1:
            # (a double integrator's output is its position: the range applies to either)
            speed = math.sqrt(float(np.einsum("kn,kn->k", ydot, ydot).max()))
        pairs = self.pairs(y if positions is None else positions, speed)
        n = y.shape[1]
        if pairs.shape[0] == 0:
            empty = np.zeros(0, dtype=np.intp)
            return SafetyRows(empty, np.zeros((0, n)), np.zeros(0), np.zeros((0, 2), np.intp))
        i, j = pairs[:, 0], pairs[:, 1]
        d = y[j] - y[i]
        dist = np.sqrt(np.einsum("kn,kn->k", d, d))
        fallback = np.zeros_like(d)
        fallback[:, 0] = 1.0
        unit = np.where(dist[:, None] > _COINCIDENT, d / np.maximum(dist, _COINCIDENT)[:, None],
                        fallback)
        r_e = self.radius + self.inflation[i] + self.inflation[j]
        h = dist - r_e
        K = i.shape[0]
        plain: Array | None = None
        if self.degrees is None and self.relative_degree == 1:
            rhs_j, rhs_i, plain = self._first_order(i, j, h, unit, r_e, plan_y, plan_v, period)
        elif self.degrees is None:
            rhs_j, rhs_i = self._second_order(h, dist, unit, ydot[j] - ydot[i])
        else:
            rhs_j, rhs_i = np.empty(K), np.empty(K)
            filled = np.zeros(2 * K, dtype=bool)
            kind = self.degrees[i] + self.degrees[j] - 2  # 0: (1, 1), 2: (2, 2), 1: mixed
            for c in (0, 1, 2):
                k = np.flatnonzero(kind == c)
                if k.size == 0:
                    continue
                ik, jk = i[k], j[k]
                pl: Array | None = None
                if c == 0:
                    rj, ri, pl = self._first_order(ik, jk, h[k], unit[k], r_e[k], plan_y, plan_v,
                                                   period)
                elif c == 2:
                    rj, ri = self._second_order(h[k], dist[k], unit[k], ydot[jk] - ydot[ik])
                else:
                    rj, ri, pl = self._mixed_pairs(ik, jk, h[k], dist[k], unit[k], ydot, r_e[k],
                                                   plan_y, plan_v, period)
                if pl is not None:  # this class got tubes: its plain rows, j's then i's
                    plain = np.zeros(2 * K) if plain is None else plain
                    plain[k], plain[K + k] = pl[: k.size], pl[k.size:]
                    filled[k] = filled[K + k] = True
                rhs_j[k], rhs_i[k] = rj, ri
            if plain is not None:  # the plain rows of the pairs without tubes are their rows
                plain = np.where(filled, plain, np.concatenate([rhs_j, rhs_i]))
        agent = np.concatenate([j, i])
        G = np.concatenate([unit, -unit])
        rhs = np.concatenate([rhs_j, rhs_i])
        pair = np.concatenate([pairs, pairs])
        return SafetyRows(agent.astype(np.intp), G, rhs, pair, plain)

    def _first_order(self, i: NDArray[np.intp], j: NDArray[np.intp], h: Array, unit: Array,
                     r_e: Array, plan_y: Array | None, plan_v: Array | None,
                     period: float | None) -> tuple[Array, Array, Array | None]:
        """Right-hand sides of agents j and i for pairs of relative degree 1 (ḣ >= -κ_s h,
        half each), with the plan's collision tubes where they apply; and the plain rows'
        right-hand sides (j's then i's) when some pair got a tube, else None."""
        half = -0.5 * self.gain * h
        if self.clearance is None or plan_y is None or plan_v is None:
            return half, half, None
        g_min = self.clearance[i, j]
        dp = plan_y[j] - plan_y[i]
        gp = np.sqrt(np.einsum("kn,kn->k", dp, dp)) - r_e
        b = h - gp + PLAN_TUBE_SHARE * np.where(np.isnan(g_min), 0.0, g_min)
        tube = ~np.isnan(g_min) & (b >= 0.0)
        if not tube.any():
            return half, half, None
        unit_p = dp / np.maximum(gp + r_e, _COINCIDENT)[:, None]
        vj, vi = plan_v[j], plan_v[i]
        if period is not None and period > 0:
            ahead = dp + period * (vj - vi)
            g_dot = (np.sqrt(np.einsum("kn,kn->k", ahead, ahead)) - (gp + r_e)) / period
        else:
            g_dot = np.einsum("kn,kn->k", unit_p, vj - vi)
        along = np.einsum("kn,kn->k", unit, vj - vi)
        # agent j: d̂·u_j >= d̂·ẇ_j + ½(ġ_p - d̂·(ẇ_j - ẇ_i) - κ_s b); agent i mirrored.
        rest = np.where(tube, 0.5 * (g_dot - along - self.gain * b), half)
        rhs_j = rest + np.where(tube, np.einsum("kn,kn->k", unit, vj), 0.0)
        rhs_i = rest + np.where(tube, -np.einsum("kn,kn->k", unit, vi), 0.0)
        return rhs_j, rhs_i, np.concatenate([half, half])

    def _second_order(self, gap: Array, dist: Array, unit: Array, dd: Array) -> tuple[Array, Array]:
        """Right-hand sides (j's, i's) of the braking barrier of two double integrators, from
        the gap D = ||d|| - r_e and the relative velocity ḋ = ``dd``."""
        closing = np.einsum("kn,kn->k", unit, dd)
        # φ(D) = min(κ_s D, √(2αD)): the braking distance far out, linear near D = 0, where
        # √ has an unbounded slope (measured: riding the boundary with it chatters and
        # asks for accelerations of 10³).
        knee = 2.0 * self.braking / self.gain**2
        far = gap > knee
        phi = np.where(far, np.sqrt(2.0 * self.braking * np.maximum(gap, knee)), self.gain * gap)
        slope = np.where(far, self.braking / np.maximum(phi, 1e-300), self.gain)
        h = closing + phi
        tangential = (np.einsum("kn,kn->k", dd, dd) - closing**2) / np.maximum(dist, _COINCIDENT)
        half = 0.5 * (-self.gain * h - tangential - slope * closing)
        return half, half

    def _mixed_pairs(self, i: NDArray[np.intp], j: NDArray[np.intp], h: Array, dist: Array,
                     unit: Array, ydot: Array, r_e: Array, plan_y: Array | None,
                     plan_v: Array | None, period: float | None
                     ) -> tuple[Array, Array, Array | None]:
        """Right-hand sides (j's, i's, on rows ±d̂·y^(r)) of pairs of a double integrator a and
        an agent b of relative degree 1 (module doc, "Mixed pairs"). With û the direction from
        a to b, h = ||y_b - y_a|| - r_e and c = û·v_a the double integrator's closing speed:

        * b keeps its first-order share, or the whole condition when a does not keep its half:
          û·ẏ_b >= max(-½κ_s h, c - κ_s h) (v_a is sensed), so that ḣ >= -κ_s h whenever
          c <= ½κ_s h, and in every case while b's row is met;
        * a keeps its half as a barrier of its own, h_a = ½κ_s h - c >= 0, of relative degree 1
          in its acceleration: ḣ_a >= -κ_s h_a, robust to b's approach (b's closing speed is at
          most min(s_b, ½κ_s h) by b's row and speed bound), exact in the turning of û by a's
          own motion, but not robust to the turning by b's tangential motion, which would add
          s_b||P v_a||/||d|| (measured: with it the paper's example fails, ρ(ψ) = -1.2, the
          double integrators fleeing every close pass at full acceleration):
          -û·u_a >= -½κ_s² h + 3/2 κ_s c + ½κ_s min(s_b, ½κ_s h) - ||P v_a||²/||d||, P = I - ûûᵀ.

        Safety rests on b's row, which alone gives ḣ >= -κ_s h; a's row keeps it no stricter
        than b's share (met by standing still while h >= 0) and b's row is always feasible for
        a single integrator at least as fast per coordinate as a (c <= v̄_a||û||₁ <= v̄_b||û||₁).

        With the plan's collision tubes (:meth:`with_plan`; the pair's plan clearance g_min > 0
        and b_p = h - g_p(t) + ½g_min >= 0) b writes the whole tube instead, reading v_a:
        û·ẏ_b >= c + ġ_p - κ_s b_p, met along the plan with room κ_s b_p, and a writes no row;
        the plain rows (returned third, j's then i's) are the fall-back of an infeasible QP."""
        assert self.degrees is not None and self.first_order_speed is not None
        flip = self.degrees[i] == 1          # i of degree 1: a = j, b = i
        a = np.where(flip, j, i)
        b = np.where(flip, i, j)
        u_ab = np.where(flip[:, None], -unit, unit)
        va = ydot[a]
        closing = np.einsum("kn,kn->k", u_ab, va)
        k = self.gain
        s_b = self.first_order_speed[b]
        tangent = np.sqrt(np.maximum(np.einsum("kn,kn->k", va, va) - closing**2, 0.0))
        rhs_b = np.maximum(-0.5 * k * h, closing - k * h)
        rhs_a = (-0.5 * k * k * h + 1.5 * k * closing + 0.5 * k * np.minimum(s_b, 0.5 * k * h)
                 - tangent**2 / np.maximum(dist, _COINCIDENT))
        # Rows are d̂·y_j^(r) >= rhs_j and -d̂·y_i^(r) >= rhs_i with d̂ from i to j: b = j has
        # û = d̂ and a = i has -û·u_a = -d̂·u_i (no flip); flipped, b = i and a = j likewise.
        plain: Array | None = None
        if self.clearance is not None and plan_y is not None and plan_v is not None:
            g_min = self.clearance[i, j]
            dp = plan_y[b] - plan_y[a]
            gp = np.sqrt(np.einsum("kn,kn->k", dp, dp)) - r_e
            tube_b = h - gp + PLAN_TUBE_SHARE * np.where(np.isnan(g_min), 0.0, g_min)
            tube = ~np.isnan(g_min) & (tube_b >= 0.0)
            if tube.any():
                vb, va_p = plan_v[b], plan_v[a]
                if period is not None and period > 0:
                    ahead = dp + period * (vb - va_p)
                    g_dot = (np.sqrt(np.einsum("kn,kn->k", ahead, ahead)) - (gp + r_e)) / period
                else:
                    g_dot = np.einsum("kn,kn->k", dp / np.maximum(gp + r_e, _COINCIDENT)[:, None],
                                      vb - va_p)
                plain = np.concatenate([np.where(flip, rhs_a, rhs_b), np.where(flip, rhs_b, rhs_a)])
                # b answers for the whole tube, ḃ = û·(ẏ_b - v_a) - ġ_p >= -κ_s b; a writes none.
                rhs_b = np.where(tube, closing + g_dot - k * tube_b, rhs_b)
                rhs_a = np.where(tube, -np.inf, rhs_a)
        rhs_j = np.where(flip, rhs_a, rhs_b)
        rhs_i = np.where(flip, rhs_b, rhs_a)
        return rhs_j, rhs_i, plain


def discretisation_allowance(models: Sequence[AgentDynamics], dt: float,
                             gain: float = SAFETY_GAIN) -> float:
    """How far below the safety radius two sampled agents may come, at worst (module doc)."""
    def error(m: AgentDynamics) -> float:
        if isinstance(m, Unicycle):
            return 0.5 * m.max_turn_rate * math.hypot(m.max_speed,
                                                      m.look_ahead * m.max_turn_rate) * dt * dt
        if isinstance(m, DoubleIntegrator):
            return m.max_acceleration * dt * dt * math.sqrt(m.dim)
        return 0.0

    worst = sorted((error(m) for m in models), reverse=True)[:2]
    return sum(worst) / (gain * dt)


def min_pairwise_distance(positions: Array) -> tuple[float, int, int, int]:
    """The smallest distance between two agents over a trajectory (T, N, n), with the pair
    (indices) and the sample index; (inf, -1, -1, -1) for a single agent."""
    T, N, _ = positions.shape
    if N < 2:
        return math.inf, -1, -1, -1
    best = (math.inf, -1, -1, -1)
    for k in range(T):
        p = positions[k]
        if N <= 256:  # one (N, N) distance matrix per sample
            diff = p[:, None, :] - p[None, :, :]
            dist = np.sqrt(np.einsum("ijn,ijn->ij", diff, diff))
            np.fill_diagonal(dist, np.inf)
            flat = int(np.argmin(dist))
            value = float(dist.flat[flat])
            i, j = divmod(flat, N)
        else:
            value, idx = cKDTree(p).query(p, k=2)
            a = int(np.argmin(value[:, 1]))
            value, i, j = float(value[a, 1]), a, int(idx[a, 1])
        if value < best[0]:
            best = (value, min(i, j), max(i, j), k)
    return best
