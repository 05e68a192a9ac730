"""The fully distributed controller of Sec. VI: one small QP per agent, 1-hop information only.

Agent i solves, at every sample time t,

    min_u ||u - u_nom||²   subject to
        σ_r ∇h̃_r(y_r)·(f(x_i) + g(x_i) u) >= s_r (dℓ_r/dt - κ b_r(y_r, t))
            for every active barrier row r of its tasks,
        u in the input box of its dynamics,

where y_r is x_i or e_ij = x_j - x_i, σ_r is i's sign in ẏ_r (+1, or -1 for the first agent of
an edge) and s_r its share (1 for an independent task, 1/2 for a collaborative one). The two
agents of an edge write the same row with opposite signs and half the right-hand side each, so
the two shares add up to the centralised condition ∇h̃·ė_ij >= dℓ/dt - κ b. If the QP is
infeasible (conflicting rows, or the input bound), agent i solves it again with a slack
s_r >= 0 on every active row and min ||u - u_nom||² + W Σ s_r²; the slack used and every
failed solve are reported, never hidden.

The nominal input u_nom = k Σ_r max(0, m̂_r - h̃_r) σ_r ∇h̃_r is gradient descent on
Φ_i = ½ Σ_r max(0, m̂_r - h̃_r)² over the active rows (a distributed formation law, from the
same 1-hop information). With u_nom = 0 (``nominal_gain=0``) the QP is min ||u||²; but then an
agent between several neighbours is asked by fixed half shares to move in opposite directions
at once, and the QP needs slack: the nominal input makes the team move ahead of the barriers,
which then only bind when it falls behind (``docs/control.md``).

1-hop rule. The per-agent controller is given a :class:`LocalView`: the time, its own state
and the states of its communication neighbours N_c(i), nothing else (asking the view for any
other agent raises). :func:`plan_agent` refuses a task that needs any other state, so the
decomposed ψ̄ is exactly what makes a fully distributed controller possible. The vectorised
:class:`TeamController` runs all agents' QPs from one array of *local views* gathered through
each agent's neighbour list; it gives the same inputs as one :class:`AgentController` per agent.

Examples
--------
>>> import numpy as np
>>> from stldecomp import Always, Ball, Scenario, Task
>>> s = Scenario(name="one", dim=2, agents={1: (0.0, 0.0)},
...              tasks=(Task(Always(4, 5), Ball((4.0, 0.0), 1.0), agent=1),))
>>> team = TeamController(s)
>>> step = team.control(np.array([[0.0, 0.0]]), 0.0)
>>> bool(step.u[0, 0] > 0), QPStatus(step.status[0]).name   # the nominal input heads there
(True, 'NOMINAL')
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum

import daqp
import numpy as np
from numpy.typing import NDArray

from ..errors import ScenarioError
from ..scenario import Scenario
from ..tasks import AgentId
from .barriers import TIME_TOL, Gains, Rows, initial_level, ramp, ramp_parameters, rows_for
from .dynamics import ControlAffine, SingleIntegrator

__all__ = [
    "AgentController",
    "AgentPlan",
    "Conditions",
    "LocalInput",
    "LocalView",
    "QPStatus",
    "TeamController",
    "TeamInput",
    "default_dynamics",
    "plan_agent",
]

Array = NDArray[np.float64]

_WAITING, _ACTIVE, _RELEASED = 0, 1, 2


class QPStatus(IntEnum):
    """How an agent's input was found at one step."""

    #: The nominal input, clipped to the input box, meets every active condition, so it is
    #: the QP's optimum (no solver call).
    NOMINAL = 0
    #: The hard QP was solved (no slack).
    SOLVED = 1
    #: The hard QP was infeasible; the slack QP was solved and its slack is reported.
    SLACK = 2
    #: Both QPs failed; the input was set to 0 (clipped to the bounds).
    FAILED = 3


def default_dynamics(scenario: Scenario) -> SingleIntegrator:
    """Single integrators in the scenario's dimension, bounded by its ``max_speed`` if set."""
    if scenario.max_speed is None:
        return SingleIntegrator(scenario.dim)
    return SingleIntegrator(scenario.dim, scenario.max_speed)


# ------------------------------------------------------------------------------ views
@dataclass(frozen=True, eq=False)
class LocalView:
    """What agent i may know at time t: its own state and its communication neighbours' states.

    >>> import numpy as np
    >>> v = LocalView(1, 0.0, {1: np.zeros(2), 2: np.ones(2)})
    >>> v.state(2).tolist(), v.neighbours
    ([1.0, 1.0], (2,))
    >>> v.state(3)
    Traceback (most recent call last):
    ...
    KeyError: 'agent 1 cannot see agent 3: not a communication neighbour'
    """

    agent: AgentId
    time: float
    states: Mapping[AgentId, Array]

    def __post_init__(self) -> None:
        if self.agent not in self.states:
            raise ValueError(f"the view of agent {self.agent!r} must hold its own state")
        frozen = {}
        for j, x in self.states.items():
            arr = np.array(x, dtype=float)
            arr.flags.writeable = False
            frozen[j] = arr
        object.__setattr__(self, "states", frozen)

    @property
    def neighbours(self) -> tuple[AgentId, ...]:
        """N_c(i): the other agents in the view."""
        return tuple(j for j in self.states if j != self.agent)

    def state(self, j: AgentId) -> Array:
        """x_j, for j = i or a communication neighbour of i."""
        try:
            return self.states[j]
        except KeyError:
            raise KeyError(
                f"agent {self.agent!r} cannot see agent {j!r}: not a communication neighbour"
            ) from None

    @classmethod
    def of(cls, scenario: Scenario, agent: AgentId, time: float, x: Array) -> LocalView:
        """Agent i's view of the team state ``x`` (N, n), agents in scenario order."""
        ids = scenario.agent_ids
        return cls(agent, float(time), {
            j: x[k] for k, j in enumerate(ids) if scenario.communicates(agent, j)
        })


@dataclass(frozen=True, eq=False)
class LocalInput:
    """One agent's QP result: the input u_i, the slack used (0 without) and the status."""

    u: Array
    slack: float
    status: QPStatus


@dataclass(frozen=True, eq=False)
class Conditions:
    """One agent's QP data at one instant: rows ``G`` (R, m) and ``rhs`` (R,) of G u >= rhs
    (rhs = -inf for rows not active now), the nominal input, each row's task id and its
    barrier value b = h̃ - ℓ (nan for rows not active now)."""

    G: Array
    rhs: Array
    u_nominal: Array
    task_ids: tuple[str, ...]
    b: Array

    @property
    def active(self) -> NDArray[np.bool_]:
        return np.isfinite(self.rhs)


@dataclass(frozen=True, eq=False)
class TeamInput:
    """The QP results of all agents at one step: inputs (N, m), slacks (N,), statuses (N,)."""

    u: Array
    slack: Array
    status: NDArray[np.int8]


# ------------------------------------------------------------------------------ plans
@dataclass(frozen=True, eq=False)
class AgentPlan:
    """Agent i's share of ψ̄, precomputed: its barrier rows and where each row's y comes from.

    ``slots`` is the layout of the agent's view (itself first, then its neighbours in scenario
    order); row r has y_r = V[slot_to[r]] - from_mask[r] · V[slot_from[r]] for the view V.
    """

    agent: AgentId
    slots: tuple[AgentId, ...]
    rows: Rows
    slot_to: NDArray[np.intp]
    slot_from: NDArray[np.intp]
    from_mask: Array


def plan_agent(scenario: Scenario, agent: AgentId, gains: Gains | None = None) -> AgentPlan:
    """The rows of every task of ``scenario`` that involves ``agent``.

    Raises :class:`ScenarioError` when a task needs the state of an agent that ``agent``
    cannot communicate with: such a task must be decomposed first (:func:`stldecomp.decompose`).
    """
    gains = gains or Gains()
    if agent not in scenario.agents:
        raise ValueError(f"unknown agent {agent!r}")
    neighbours = tuple(j for j in scenario.agent_ids if j != agent and scenario.communicates(agent, j))
    slots = (agent, *neighbours)
    where = {j: k for k, j in enumerate(slots)}
    tasks, signs, to, frm, mask = [], [], [], [], []
    for task in scenario.tasks:
        if agent not in task.agents:
            continue
        if task.edge is not None:
            i, j = task.edge
            other = j if agent == i else i
            if other not in where:
                raise ScenarioError(
                    f"task {task.id} on edge ({i}, {j}) needs the state of agent {other}, which "
                    f"agent {agent} cannot communicate with: decompose the scenario first",
                    f"tasks (id {task.id})",
                )
            tasks.append(task)
            signs.append(1.0 if agent == j else -1.0)
            to.append(where[j])
            frm.append(where[i])
            mask.append(1.0)
        else:
            tasks.append(task)
            signs.append(1.0)
            to.append(0)
            frm.append(0)
            mask.append(0.0)
    rows = rows_for(tasks, signs, scenario.tasks, gains, scenario.dim)
    counts = np.bincount(rows.task, minlength=len(tasks)) if tasks else np.zeros(0, np.intp)
    return AgentPlan(
        agent=agent, slots=slots, rows=rows,
        slot_to=np.repeat(np.asarray(to, dtype=np.intp), counts),
        slot_from=np.repeat(np.asarray(frm, dtype=np.intp), counts),
        from_mask=np.repeat(np.asarray(mask, dtype=float), counts),
    )


# ------------------------------------------------------------------- barrier conditions
class _Memory:
    """The controller's only state: when each row was (re)initialised and its ℓ0."""

    def __init__(self, count: int) -> None:
        self.phase = np.full(count, _WAITING, dtype=np.int8)
        self.ell0 = np.zeros(count)
        self.t_init = np.zeros(count)
        self.duration = np.ones(count)
        self.slope = np.ones(count)
        self.tail_rate = np.ones(count)


def _conditions(
    rows: Rows, memory: _Memory, y: Array, t: float, gains: Gains, values: bool = False
) -> tuple[Array, ...]:
    """Rows σ∇h̃ (R, n), right-hand sides s(dℓ/dt - κ b) (R,) and nominal terms (R, n).

    Inactive rows get the right-hand side -inf and a zero nominal term. The nominal term of a
    row is k max(0, m̂ - h̃) σ∇h̃ (minus the gradient of Φ, see ``docs/control.md``).
    Updates ``memory``: rows whose activation time has come are initialised from y
    (:func:`~.barriers.initial_level`), rows past their release are dropped.
    """
    h, grad = rows.values(y)
    phase = memory.phase
    started = (phase == _WAITING) & (t >= rows.activation - TIME_TOL)
    if started.any():
        # One level per task (γ of b = h̃ + γ), from the task's h̃ = min over its pieces.
        task_h = np.full(len(rows.tasks), np.inf)
        np.minimum.at(task_h, rows.task, h)
        memory.ell0[started] = initial_level(task_h[rows.task[started]], rows.margin[started], gains)
        memory.t_init[started] = t
        duration = np.maximum(rows.target[started] - t, gains.min_ramp_time)
        memory.duration[started] = duration
        memory.slope[started], memory.tail_rate[started] = ramp_parameters(
            memory.ell0[started], rows.margin[started], rows.aim[started], duration,
            gains.tail_fraction * gains.cbf_gain)
        phase[started] = _ACTIVE
    # The input at t acts on the state after t: at the release instant itself the task no
    # longer needs it (x(t) is already what it is), and the next tasks may start.
    phase[(phase != _RELEASED) & (t >= rows.release - TIME_TOL)] = _RELEASED
    active = phase == _ACTIVE
    ell, ell_dot = ramp(memory.ell0, rows.margin, rows.aim, memory.slope, memory.tail_rate,
                        memory.t_init, memory.duration, t)
    rhs = rows.share * (ell_dot - gains.cbf_gain * (h - ell))
    rhs = np.where(active, rhs, -np.inf)
    G = rows.sign[:, None] * grad
    push = np.where(active, gains.nominal_gain * np.maximum(rows.aim - h, 0.0), 0.0)
    if values:  # the barrier values b = h̃ - ℓ, for inspection
        return G, rhs, push[:, None] * G, np.where(active, h - ell, np.nan)
    return G, rhs, push[:, None] * G


class _LocalQP:
    """The per-agent QP min ||u - u_nom||² for daqp's low-level ``solve``: buffers made once."""

    def __init__(self, rows: int, lower: Array, upper: Array, slack_weight: float,
                 row_lower: Array | None = None) -> None:
        m = lower.shape[0]
        self.m = m
        self.H = 2.0 * np.eye(m)
        self.f = np.zeros(m)
        self.upper = np.concatenate([upper, np.full(rows, np.inf)])
        self.lower = np.concatenate([lower, np.zeros(rows)]) if row_lower is None else row_lower
        self.sense = np.zeros(m + rows, dtype=np.int32)
        self.bounds = (lower, upper)
        self.slack_weight = slack_weight

    def solve(self, G: Array, u_nom: Array, rhs: Array | None = None) -> LocalInput:
        """Solve with rows ``G`` (R, m) >= the bounds in ``lower[m:]`` (set from ``rhs`` if given)."""
        m = self.m
        if rhs is not None:
            self.lower[m:] = rhs
        lo, hi = self.bounds
        u_clip = np.clip(u_nom, lo, hi)
        if G.shape[0] == 0 or bool(np.all(G @ u_clip >= self.lower[m:])):
            # The projection of u_nom on the input box meets every condition: it is the optimum.
            return LocalInput(u_clip, 0.0, QPStatus.NOMINAL)
        return self.solve_qp(G, u_nom)

    def solve_qp(self, G: Array, u_nom: Array) -> LocalInput:
        """Call daqp: the hard QP, then (if infeasible) the QP with a slack on every row."""
        f = self.f
        np.multiply(u_nom, -2.0, out=f)
        x, _, flag, _ = daqp.solve(self.H, f, G, self.upper, self.lower, self.sense)
        if flag >= 1:
            return LocalInput(np.asarray(x), 0.0, QPStatus.SOLVED)
        return self.solve_slack(G)

    def solve_slack(self, G: Array) -> LocalInput:
        """The QP with a slack s_r >= 0 on every active row, after the hard QP failed.

        min ||u - u_nom||² + W Σ s_r² subject to G_r u + s_r >= rhs_r: each condition gives
        way only as far as it must, so the rows that can still hold (an agent's own task, say)
        are not relaxed with those that cannot. The reported slack is the largest s_r.
        """
        m = self.m
        lo, hi = self.bounds
        rhs = self.lower[m:]
        active = np.flatnonzero(np.isfinite(rhs))
        r = active.size
        A = np.zeros((r, m + r))
        A[:, :m] = G[active]
        A[np.arange(r), m + np.arange(r)] = 1.0
        H = np.diag(np.r_[np.full(m, 2.0), np.full(r, 2.0 * self.slack_weight)])
        f = np.r_[self.f, np.zeros(r)]
        upper = np.r_[hi, np.full(r, np.inf), np.full(r, np.inf)]
        lower = np.r_[lo, np.zeros(r), rhs[active]]
        x, _, flag, _ = daqp.solve(H, f, A, upper, lower, np.zeros(m + 2 * r, dtype=np.int32))
        if flag >= 1:
            z = np.asarray(x)
            return LocalInput(z[:m].copy(), max(float(z[m:].max(initial=0.0)), 0.0), QPStatus.SLACK)
        return LocalInput(np.clip(np.zeros(m), lo, hi), float("nan"), QPStatus.FAILED)


def _input_rows(dynamics: ControlAffine, G: Array, rhs: Array, push: Array,
                x_owner: Array) -> tuple[Array, Array, Array]:
    """σ∇h̃·(f + g u) >= rhs as rows in u: G g(x) u >= rhs - G f(x); the nominal term via gᵀ."""
    if isinstance(dynamics, SingleIntegrator):
        return G, rhs, push
    g = dynamics.g(x_owner)  # (R, n, m)
    drift = np.einsum("rn,rn->r", G, dynamics.f(x_owner))
    return (np.einsum("rn,rnm->rm", G, g), rhs - drift, np.einsum("rn,rnm->rm", push, g))


# ----------------------------------------------------------------------- controllers
class AgentController:
    """The controller of one agent: reads a :class:`LocalView`, returns its input (Sec. VI).

    It keeps the (re)initialisation data of its barrier rows between calls; :meth:`reset`
    forgets them. Calls must come in increasing time.
    """

    def __init__(self, plan: AgentPlan, dynamics: ControlAffine, gains: Gains | None = None) -> None:
        self.plan = plan
        self.dynamics = dynamics
        self.gains = gains or Gains()
        lower, upper = dynamics.input_bounds()
        self._qp = _LocalQP(plan.rows.count, np.asarray(lower, float), np.asarray(upper, float),
                            self.gains.slack_weight)
        self._memory = _Memory(plan.rows.count)

    def reset(self) -> None:
        self._memory = _Memory(self.plan.rows.count)

    def conditions(self, view: LocalView) -> Conditions:
        """The agent's barrier conditions G u >= rhs and nominal input at the view's time.

        (Re)initialises rows whose activation has come, as :meth:`control` does.
        """
        plan = self.plan
        if view.agent != plan.agent:
            raise ValueError(f"controller of agent {plan.agent!r} got the view of {view.agent!r}")
        V = np.stack([view.state(j) for j in plan.slots])
        y = V[plan.slot_to] - plan.from_mask[:, None] * V[plan.slot_from]
        G, rhs, push, b = _conditions(plan.rows, self._memory, y, view.time, self.gains, True)
        G, rhs, push = _input_rows(self.dynamics, G, rhs, push, np.broadcast_to(V[0], y.shape))
        ids = tuple(plan.rows.tasks[k].id for k in plan.rows.task)
        return Conditions(np.ascontiguousarray(G), rhs, push.sum(axis=0), ids, b)

    def control(self, view: LocalView) -> LocalInput:
        """u_i from the view of agent i (its own and its neighbours' states, and the time)."""
        c = self.conditions(view)
        return self._qp.solve(c.G, c.u_nominal, c.rhs)


class TeamController:
    """All agents' controllers, vectorised: same maths and information as :class:`AgentController`.

    The barrier rows of every agent are stacked once; at each step the team state is gathered
    into the agents' local views ``V[i] = x[N̄_c(i)]`` and every row reads its y from its own
    agent's view only. The QPs are then solved agent by agent (daqp), skipping agents whose
    nominal input (clipped to the input box) already meets every condition (then it is the
    optimum).
    """

    def __init__(self, scenario: Scenario, dynamics: ControlAffine | None = None,
                 gains: Gains | None = None) -> None:
        self.scenario = scenario
        self.gains = gains or Gains()
        self.dynamics = dynamics or default_dynamics(scenario)
        if self.dynamics.dim != scenario.dim:
            raise ValueError(f"dynamics have dimension {self.dynamics.dim}, the scenario {scenario.dim}")
        ids = scenario.agent_ids
        index = {a: k for k, a in enumerate(ids)}
        self.plans = tuple(plan_agent(scenario, a, self.gains) for a in ids)
        N = len(ids)
        S = max(len(p.slots) for p in self.plans)
        table = np.empty((N, S), dtype=np.intp)
        for k, plan in enumerate(self.plans):
            slots = [index[j] for j in plan.slots]
            table[k] = slots + [k] * (S - len(slots))  # padding repeats the agent itself
        self._views = table
        self._S = S
        counts = np.array([p.rows.count for p in self.plans], dtype=np.intp)
        self.rows = Rows.concatenate([p.rows for p in self.plans])
        owner = np.repeat(np.arange(N), counts)
        self._owner = owner
        self._flat_to = owner * S + np.concatenate([p.slot_to for p in self.plans]).astype(np.intp)
        self._flat_from = owner * S + np.concatenate([p.slot_from for p in self.plans]).astype(np.intp)
        self._from_mask = np.concatenate([p.from_mask for p in self.plans])[:, None]
        m = self.dynamics.input_dim
        lower, upper = (np.asarray(v, float) for v in self.dynamics.input_bounds())
        self._m = m
        self._G = np.zeros((self.rows.count, m))
        # Every agent's lower-bound vector [input bounds, row bounds] lives in one array, so the
        # row bounds of all agents are written with one scatter per step.
        blocks = m + counts
        starts = np.concatenate([[0], np.cumsum(blocks)[:-1]])
        self._lower = np.zeros(int(blocks.sum()))
        row_start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
        self._rhs_pos = np.concatenate(
            [starts[k] + m + np.arange(counts[k]) for k in range(N)]).astype(np.intp) \
            if self.rows.count else np.zeros(0, np.intp)
        self._qps: list[_LocalQP] = []
        self._A: list[Array] = []
        for k in range(N):
            block = self._lower[starts[k]: starts[k] + blocks[k]]
            block[:m] = lower
            self._qps.append(_LocalQP(int(counts[k]), lower, upper, self.gains.slack_weight, block))
            self._A.append(self._G[row_start[k]: row_start[k] + counts[k]])
        self._with_rows = np.flatnonzero(counts > 0)
        self._row_start = row_start[self._with_rows]
        self._lo, self._hi = lower, upper
        self._u_zero = np.clip(np.zeros(m), lower, upper)
        self._memory = _Memory(self.rows.count)

    @property
    def agents(self) -> tuple[AgentId, ...]:
        return self.scenario.agent_ids

    def reset(self) -> None:
        """Forget every row's (re)initialisation (start a new run)."""
        self._memory = _Memory(self.rows.count)

    def local_views(self, x: Array) -> Array:
        """The agents' views V (N, S, n): V[i] holds x_i and x_j for j in N_c(i), nothing else."""
        return x[self._views]

    def control(self, x: Array, t: float) -> TeamInput:
        """The inputs of all agents at time t from the team state ``x`` (N, n)."""
        x = np.asarray(x, dtype=float)
        N = x.shape[0]
        slack = np.zeros(N)
        status = np.zeros(N, dtype=np.int8)
        if self.rows.count == 0:
            return TeamInput(np.broadcast_to(self._u_zero, (N, self._m)).copy(), slack, status)
        V = self.local_views(x).reshape(-1, x.shape[1])
        y = V[self._flat_to] - self._from_mask * V[self._flat_from]
        G, rhs, push = _conditions(self.rows, self._memory, y, float(t), self.gains)
        G, rhs, push = _input_rows(self.dynamics, G, rhs, push, x[self._owner])
        u_nom = np.stack([np.bincount(self._owner, push[:, k], minlength=N)
                          for k in range(self._m)], axis=1)
        u: Array = np.clip(u_nom, self._lo, self._hi)
        self._G[...] = G
        self._lower[self._rhs_pos] = rhs
        # Agents whose clipped nominal input meets all their conditions are done (optimum).
        margin = np.einsum("rm,rm->r", G, u[self._owner]) - rhs
        worst = np.minimum.reduceat(margin, self._row_start)
        qps, A, solve = self._qps, self._A, daqp.solve
        for k in self._with_rows[worst < 0.0]:
            qp = qps[k]
            np.multiply(u_nom[k], -2.0, out=qp.f)
            x_k, _, flag, _ = solve(qp.H, qp.f, A[k], qp.upper, qp.lower, qp.sense)
            if flag >= 1:
                u[k] = x_k
                status[k] = QPStatus.SOLVED
                continue
            result = qp.solve_slack(A[k])
            u[k] = result.u
            slack[k] = result.slack
            status[k] = result.status
        return TeamInput(u, slack, status)
