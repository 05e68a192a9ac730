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

import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from enum import IntEnum
from typing import TYPE_CHECKING, Literal

import daqp
import numpy as np
from numpy.typing import NDArray

from ..errors import ScenarioError
from ..scenario import Scenario
from ..tasks import AgentId
from .barriers import TIME_TOL, Gains, Rows, initial_level, ramp, ramp_parameters, rows_for
from .dynamics import (
    AgentDynamics,
    ControlAffine,
    DoubleIntegrator,
    SingleIntegrator,
    StateOutput,
    TeamDynamics,
    Unicycle,
    as_team,
)
from .safety import SafetyModel
from .tracking import (
    Reference,
    Shares,
    reference_for,
    tracking_acceleration,
    tracking_input,
    tube_rows,
    tube_rows_second_order,
    tube_rows_whole,
)

if TYPE_CHECKING:
    from ..plan import Plan

__all__ = [
    "CONTROLLERS",
    "AgentController",
    "AgentPlan",
    "Conditions",
    "ControllerKind",
    "LocalInput",
    "LocalView",
    "QPStatus",
    "TeamController",
    "TeamInput",
    "agent_reference",
    "default_dynamics",
    "plan_agent",
]

#: The controllers: ``witness`` (default) tracks the plan, guarded by plan tubes
#: (:mod:`.tracking`); ``nominal`` is the formation-gradient nominal input with the ramp
#: barriers of :mod:`.barriers`; ``paper`` is the paper's min ||u||² with the same barriers.
ControllerKind = Literal["witness", "nominal", "paper"]
CONTROLLERS: tuple[str, ...] = ("witness", "nominal", "paper")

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
    """Single integrators in the scenario's dimension, bounded by its speed bound
    (``max_speed``, or :data:`~stldecomp.scenario.DEFAULT_MAX_SPEED`)."""
    return SingleIntegrator(scenario.dim, scenario.speed_bound)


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
    """The QP results of all agents at one step: inputs (N, m), task-row slacks (N,),
    statuses (N,) and collision-row slacks (N,; nonzero only when even safety had to give)."""

    u: Array
    slack: Array
    status: NDArray[np.int8]
    safety_slack: Array | None = None
    lower: Array | None = None  # the input box of this step (N, m)
    upper: Array | None = None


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


def agent_reference(plan: Plan, agent_plan: AgentPlan, gains: Gains | None = None) -> Reference:
    """Agent i's part of the plan: its own path and the relative plan of each of its tasks.

    That is all of the plan the witness controller of agent i receives (:mod:`.tracking`).
    """
    gains = gains or Gains()
    index = {a: k for k, a in enumerate(plan.agents)}
    slots = np.asarray([index[a] for a in agent_plan.slots], dtype=np.intp)
    return reference_for(plan, agent_plan.rows, slots[:1], slots[agent_plan.slot_to],
                         slots[agent_plan.slot_from], agent_plan.from_mask, gains)


def _resolve(controller: str, gains: Gains) -> Gains:
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}: expected one of {', '.join(CONTROLLERS)}")
    return replace(gains, nominal_gain=0.0) if controller == "paper" else gains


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


@dataclass(frozen=True)
class _Conditions:
    """The ramp barriers' conditions at one instant (:func:`_conditions`), with the values they
    were made from, so that a caller writing some rows in another form (a mixed team's,
    :meth:`TeamController._mixed_ramp`) reads them instead of evaluating them again.

    ``G`` rows σ∇h̃ (R, n), ``rhs`` their right-hand sides (-inf on inactive rows), ``push``
    the nominal terms (R, n); ``h``, ``grad`` the rows' h̃ and ∇h̃, ``ell``, ``ell_dot`` the
    ramp ℓ and dℓ/dt, ``active`` the active rows.
    """

    G: Array
    rhs: Array
    push: Array
    h: Array
    grad: Array
    ell: Array
    ell_dot: Array
    active: NDArray[np.bool_]

    @property
    def barrier(self) -> Array:
        """The barrier values b = h̃ - ℓ of the active rows (NaN elsewhere), for inspection."""
        return np.where(self.active, self.h - self.ell, np.nan)


def _conditions(
    rows: Rows, memory: _Memory, y: Array, t: float, gains: Gains, ydot: Array | None = None,
) -> _Conditions:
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
    if ydot is None:
        rhs = rows.share * (ell_dot - gains.cbf_gain * (h - ell))
    else:
        rhs = _second_order_rhs(rows, memory, y, ydot, h, grad, ell, ell_dot, t, gains)
    rhs = np.where(active, rhs, -np.inf)
    G = rows.sign[:, None] * grad
    push = np.where(active, gains.nominal_gain * np.maximum(rows.aim - h, 0.0), 0.0)
    return _Conditions(G, rhs, push[:, None] * G, h, grad, ell, ell_dot, active)


#: ℓ̇ below this fraction of the ramp's slope ρ means the ramp is in its exponential tail.
_TAIL_TOL: float = 1.0 - 1e-9


def _second_order_rhs(rows: Rows, memory: _Memory, y: Array, ydot: Array, h: Array, grad: Array,
                      ell: Array, ell_dot: Array, t: float, gains: Gains) -> Array:
    """Right-hand sides of the task conditions for outputs of relative degree 2 (ÿ = u).

    The exponential CBF (a higher-order CBF with linear class-K functions) with poles -κ1, -κ2:
    ψ = ḃ + κ1 b >= 0 and ψ̇ >= -κ2 ψ, i.e. b̈ + (κ1 + κ2) ḃ + κ1 κ2 b >= 0, which reads

        ∇h̃·ë >= ℓ̈ - ėᵀ∇²h̃ ė - (κ1 + κ2) ḃ - κ1 κ2 b,

    of which each agent writes its share (σ∇h̃·ÿ_i >= s·(...); the two halves of an edge add
    up to the whole). κ1 = ``cbf_gain`` (the same first-order rate as for single integrators),
    κ2 = ``cbf_gain_2``. Measured on the paper's example with ā = 5, v̄ = 10: κ2 = κ1 = 5 needs
    slack in 10 agent-steps, κ2 = 10 in none; smaller gains (κ1 <= 3) make the barrier lag the
    ramp and need more (docs/dynamics.md).
    """
    # The ramp obeys dℓ/dt = min(ρ, λ (m̂ - ℓ)) (barriers.ramp): ℓ̈ = 0 on the linear part and
    # after the ramp, ℓ̈ = -λ ℓ̇ in the exponential tail.
    tail = (ell_dot > 0.0) & (ell_dot < _TAIL_TOL * memory.slope)
    ell_ddot = np.where(tail, -memory.tail_rate * ell_dot, 0.0)
    quad = rows.curvature(y, ydot)  # ẏᵀ∇²h̃ ẏ
    b = h - ell
    b_dot = np.einsum("rk,rk->r", grad, ydot) - ell_dot
    k1, k2 = gains.cbf_gain, gains.cbf_gain_2
    return rows.share * (ell_ddot - quad - (k1 + k2) * b_dot - k1 * k2 * b)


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
        np.matmul(self.H, u_nom, out=f)
        np.negative(f, out=f)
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
        H = np.diag(np.r_[np.zeros(m), np.full(r, 2.0 * self.slack_weight)])
        H[:m, :m] = self.H
        f = np.r_[self.f, np.zeros(r)]
        upper = np.r_[hi, np.full(r, np.inf), np.full(r, np.inf)]
        lower = np.r_[lo, np.zeros(r), rhs[active]]
        x, _, flag, _ = daqp.solve(H, f, A, upper, lower, np.zeros(m + 2 * r, dtype=np.int32))
        if flag >= 1:
            z = np.asarray(x)
            return LocalInput(z[:m].copy(), max(float(z[m:].max(initial=0.0)), 0.0), QPStatus.SLACK)
        return LocalInput(np.clip(np.zeros(m), lo, hi), float("nan"), QPStatus.FAILED)


def _nominal(v_nom: Array, ydot: Array | None, a: Array | None, B: Array | None, gains: Gains,
             accel: Array | None = None) -> Array:
    """The nominal input from the nominal output velocity v_nom (the single-integrator law):
    y^(r) = a + B u solved for u, with the target ẏ = v_nom (relative degree 1) or
    ÿ = k_v (v_cap - ẏ) (relative degree 2, ``velocity_gain``), where v_cap is v_nom capped at
    the speed √(2 α |v_nom|/k) from which the agent brakes within the way to go
    (α = ``braking_share`` × the acceleration bound ``accel``)."""
    if ydot is None:
        target = v_nom
    else:
        speed = np.linalg.norm(v_nom, axis=-1)
        if accel is not None and gains.nominal_gain > 0:
            cap = np.sqrt(2.0 * gains.braking_share * accel * speed / gains.nominal_gain)
            v_nom = v_nom * np.minimum(1.0, cap / np.maximum(speed, 1e-300))[..., None]
        target = gains.velocity_gain * (v_nom - ydot)
    return _from_output(target, a, B)


def _from_output(target: Array, a: Array | None, B: Array | None) -> Array:
    """The input u with y^(r) = a + B u = ``target`` (least squares for a non-square B)."""
    if B is None:
        return np.asarray(target, dtype=float)
    rhs = target if a is None else target - a
    if B.shape[1] == B.shape[2]:
        return np.asarray(np.linalg.solve(B, rhs[..., None])[..., 0], dtype=float)
    return np.asarray(np.einsum("imn,in->im", np.linalg.pinv(B), rhs), dtype=float)


# ----------------------------------------------------------------------- controllers
class AgentController:
    """The controller of one agent: reads a :class:`LocalView`, returns its input (Sec. VI).

    ``controller="witness"`` (default) needs the agent's part of the plan (``reference``,
    from :func:`agent_reference`). The ramp barriers (of all controllers for outputs of
    relative degree 2, of ``nominal`` and ``paper`` otherwise) keep their (re)initialisation
    data between calls; :meth:`reset` forgets them. Calls must come in increasing time. All
    agents in the view are taken to follow ``dynamics`` (a model with an output, or a plain
    :class:`ControlAffine` whose state is the position).
    """

    def __init__(self, plan: AgentPlan, dynamics: ControlAffine | AgentDynamics,
                 gains: Gains | None = None, *, controller: ControllerKind = "witness",
                 reference: Reference | None = None, period: float | None = None,
                 shares: Shares = "plan") -> None:
        self.plan = plan
        self.dynamics = dynamics
        self.model: AgentDynamics = (dynamics if isinstance(dynamics, AgentDynamics)
                                     else StateOutput(dynamics))  # type: ignore[assignment]
        self.controller = controller
        self.gains = _resolve(controller, gains or Gains())
        if controller == "witness" and reference is None:
            raise ValueError("the witness controller needs the agent's reference (agent_reference)")
        self.reference = reference if controller == "witness" else None
        self.period = period
        self.shares = shares
        lower, upper = self.model.input_bounds()
        self._qp = _LocalQP(plan.rows.count, np.asarray(lower, float), np.asarray(upper, float),
                            self.gains.slack_weight)
        self._memory = _Memory(plan.rows.count)

    def reset(self) -> None:
        self._memory = _Memory(self.plan.rows.count)

    def conditions(self, view: LocalView) -> Conditions:
        """The agent's barrier conditions G u >= rhs and nominal input at the view's time.

        (Re)initialises rows whose activation has come, as :meth:`control` does.
        """
        plan, model = self.plan, self.model
        if view.agent != plan.agent:
            raise ValueError(f"controller of agent {plan.agent!r} got the view of {view.agent!r}")
        X = np.stack([view.state(j) for j in plan.slots])
        Y = model.output(X)
        y = Y[plan.slot_to] - plan.from_mask[:, None] * Y[plan.slot_from]
        ydot = own_velocity = None
        if model.relative_degree == 2:
            Yd = model.output_velocity(X)
            ydot = Yd[plan.slot_to] - plan.from_mask[:, None] * Yd[plan.slot_from]
            own_velocity = Yd[:1]
        ref = self.reference
        acc_nom = None
        if ref is not None and ydot is not None and own_velocity is not None:
            w, w_dot, w_ddot, yp, yp_dot, yp_ddot = ref.states(view.time, self.period)
            acc_nom = tracking_acceleration(w[:1], w_dot[:1], w_ddot[:1], Y[:1], own_velocity,
                                            self.gains)
            G, rhs, b = tube_rows_second_order(
                plan.rows, ref, y, ydot, yp, yp_dot, yp_ddot, np.broadcast_to(w_ddot[0], y.shape),
                view.time, self.gains, self.shares)
            b = np.where(np.isfinite(rhs), b, np.nan)
        elif ref is not None:
            w, w_dot, yp, yp_dot = ref.sample(view.time, self.period)
            v_nom = tracking_input(w[:1], w_dot[:1], Y[:1], self.gains)
            G, rhs, b = tube_rows(plan.rows, ref, y, yp, yp_dot, np.broadcast_to(w_dot[0], y.shape),
                                  view.time, self.gains, self.shares)
            b = np.where(np.isfinite(rhs), b, np.nan)
        else:
            cond = _conditions(plan.rows, self._memory, y, view.time, self.gains, ydot=ydot)
            G, rhs, push, b = cond.G, cond.rhs, cond.push, cond.barrier
            if ref is None:
                v_nom = push.sum(axis=0)[None]
        a, B = model.output_derivative(X[:1])
        lo, hi = model.input_bounds(X[:1])
        m = self._qp.m
        self._qp.lower[:m], self._qp.upper[:m] = lo[0], hi[0]
        self._qp.bounds = (self._qp.lower[:m], self._qp.upper[:m])
        accel = np.array([getattr(model, "max_acceleration", np.inf)])
        u_nom = (_nominal(v_nom, own_velocity, a, B, self.gains, accel)[0] if acc_nom is None
                 else _from_output(acc_nom, a, B)[0])
        self._qp.H = 2.0 * (B[0].T @ B[0])  # min ||B (u - u_nom)||², as the team controller
        ids = tuple(plan.rows.tasks[k].id for k in plan.rows.task)
        return Conditions(np.ascontiguousarray(G @ B[0]), rhs - G @ a[0], u_nom, ids, b)

    def control(self, view: LocalView) -> LocalInput:
        """u_i from the view of agent i (its own and its neighbours' states, and the time)."""
        c = self.conditions(view)
        result = self._qp.solve(c.G, c.u_nominal, c.rhs)
        lo, hi = self._qp.bounds
        return LocalInput(np.clip(result.u, lo, hi), result.slack, result.status)


class TeamController:
    """All agents' controllers, vectorised: same maths and information as :class:`AgentController`.

    The barrier rows of every agent are stacked once; at each step the team's outputs (the
    positions the tasks constrain, :mod:`.dynamics`) are gathered into the agents' local views
    ``V[i] = y[N̄_c(i)]`` and every row reads its y from its own agent's view only. The rows
    are written on the output derivative of the team's relative degree (ẏ, or ÿ with the
    exponential CBF of :func:`_second_order_rhs`) and mapped to inputs through
    y^(r) = a(x) + B(x) u. With a ``safety_radius`` the collision rows of :mod:`.safety` are
    added (hard: only the task rows get slack). The QPs are then solved agent by agent (daqp),
    skipping agents whose nominal input (clipped to the input box) already meets every
    condition (then it is the optimum).
    """

    def __init__(self, scenario: Scenario, dynamics: ControlAffine | TeamDynamics | None = None,
                 gains: Gains | None = None, *, controller: ControllerKind = "witness",
                 plan: Plan | None = None, period: float | None = None,
                 shares: Shares = "plan") -> None:
        self.scenario = scenario
        self.controller = controller
        self.gains = _resolve(controller, gains or Gains())
        self.period = period
        self.shares = shares
        witness_plan = plan
        try:
            self.team = as_team(dynamics, scenario)
        except ValueError as exc:
            raise ScenarioError(str(exc), "dynamics") from None
        self.dynamics = (dynamics if dynamics is not None
                         else self.team.models[0] if self.team.uniform else self.team)
        if self.team.dim != scenario.dim:
            raise ValueError(f"dynamics have dimension {self.team.dim}, the scenario {scenario.dim}")
        self._degree = self.team.relative_degree
        self._accel = np.array([getattr(md, "max_acceleration", np.inf) for md in self.team.models])
        self._identity = self.team.uniform and isinstance(self.team.models[0], SingleIntegrator)
        self._drift_free = all(isinstance(md, (SingleIntegrator, DoubleIntegrator, Unicycle))
                               for md in self.team.models)
        # y^(r) = u exactly (single and double integrators): rows need no mapping to inputs.
        self._direct = self.team.uniform and isinstance(self.team.models[0],
                                                        (SingleIntegrator, DoubleIntegrator))
        self._mixed = self.team.mixed
        self.safety = (SafetyModel.of(self.team.models, scenario.safety_radius,
                                      scenario.sensing_radius)
                       if scenario.safety_radius is not None else None)
        ids = scenario.agent_ids
        index = {a: k for k, a in enumerate(ids)}
        self.plans = tuple(plan_agent(scenario, a, self.gains) for a in ids)
        N = len(ids)
        S = max(len(p.slots) for p in self.plans)
        table = np.empty((N, S), dtype=np.intp)
        for k, agent_plan in enumerate(self.plans):
            slots = [index[j] for j in agent_plan.slots]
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
        m = self.team.input_dim
        lower, upper = self.team.input_bounds()
        self._m = m
        self._G = np.zeros((self.rows.count, m))
        # Every agent's bound vectors [input bounds, row bounds] live in one array each, so
        # the bounds of all agents are written with one scatter per step.
        blocks = m + counts
        starts = np.concatenate([[0], np.cumsum(blocks)[:-1]]).astype(np.intp)
        self._lower = np.zeros(int(blocks.sum()))
        self._upper = np.full(int(blocks.sum()), np.inf)
        row_start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
        self._rhs_pos = np.concatenate(
            [starts[k] + m + np.arange(counts[k]) for k in range(N)]).astype(np.intp) \
            if self.rows.count else np.zeros(0, np.intp)
        self._box_pos = (starts[:, None] + np.arange(m)[None, :]).astype(np.intp)
        self._qps: list[_LocalQP] = []
        self._A: list[Array] = []
        for k in range(N):
            block = self._lower[starts[k]: starts[k] + blocks[k]]
            block[:m] = lower[k]
            qp = _LocalQP(int(counts[k]), lower[k], upper[k], self.gains.slack_weight, block)
            qp.upper = self._upper[starts[k]: starts[k] + blocks[k]]
            qp.upper[:m] = upper[k]
            self._qps.append(qp)
            self._A.append(self._G[row_start[k]: row_start[k] + counts[k]])
        self._with_rows = np.flatnonzero(counts > 0)
        self._row_start = row_start[self._with_rows]
        self._row_count = counts
        self._row_begin = row_start
        self._memory = _Memory(self.rows.count)
        self.plan: Plan | None = None
        self.reference: Reference | None = None
        #: Wall-clock time spent in QP solver calls since construction (a measurement).
        self.qp_time = 0.0
        if controller == "witness":
            if witness_plan is None:
                from ..plan import make_plan

                witness_plan = make_plan(scenario)
            if tuple(witness_plan.agents) != ids:
                raise ValueError("the plan's agents differ from the scenario's")
            self.plan = witness_plan
            if self.safety is not None:
                self.safety = self.safety.with_plan(witness_plan)
            flat = self._views.reshape(-1)
            # Row r's y_plan comes from the same agents as its y (through the owner's view).
            self.reference = reference_for(witness_plan, self.rows, np.arange(N, dtype=np.intp),
                                           flat[self._flat_to], flat[self._flat_from],
                                           self._from_mask[:, 0], self.gains)

    @property
    def agents(self) -> tuple[AgentId, ...]:
        return self.scenario.agent_ids

    def reset(self) -> None:
        """Forget every row's (re)initialisation (start a new run)."""
        self._memory = _Memory(self.rows.count)

    def local_views(self, x: Array) -> Array:
        """The agents' views V (N, S, ·): V[i] holds the rows of x for i and j in N_c(i) only."""
        return x[self._views]

    def _to_inputs(self, G: Array, rhs: Array, agent: NDArray[np.intp], a: Array,
                   B: Array) -> tuple[Array, Array]:
        """Rows G·y^(r) >= rhs of agents ``agent`` as rows in u: (G B) u >= rhs - G a."""
        if self._direct:
            return G, rhs
        GB = np.einsum("rn,rnm->rm", G, B[agent])
        if self._drift_free:  # a = 0 (all built-in models)
            return GB, rhs
        return GB, rhs - np.einsum("rn,rn->r", G, a[agent])

    def control(self, x: Array, t: float) -> TeamInput:
        """The inputs of all agents at time t from the team state ``x`` (N, state dim)."""
        x = np.asarray(x, dtype=float)
        N = x.shape[0]
        slack = np.zeros(N)
        status = np.zeros(N, dtype=np.int8)
        team, n, m = self.team, self.scenario.dim, self._m
        y = x if self._identity else team.output(x)
        a, B = (None, None) if self._direct else team.output_derivative(x)
        ydot = team.output_velocity(x) if self._degree == 2 else None
        lo, hi = team.input_bounds(x)
        sampled = None
        ref = self.reference
        plan_y = plan_v = None
        if self._mixed and ref is not None:
            G, rhs, u_nom, plan_y, plan_v = self._mixed_witness(ref, x, y, a, B, float(t))  # type: ignore[arg-type]
            ydot = team.output_velocity(x)
        elif self._mixed:
            ydot = team.output_velocity(x)
            G, rhs, u_nom = self._mixed_ramp(x, y, ydot, a, B, float(t))  # type: ignore[arg-type]
        elif ref is not None and self._degree == 2:
            sampled = ref.states(float(t), self.period)
        elif ref is not None:
            sampled = ref.sample(float(t), self.period)
        if self._mixed:
            pass  # rows and nominal input above
        elif self.rows.count:
            V = self.local_views(y).reshape(-1, n)
            y_rows = V[self._flat_to] - self._from_mask * V[self._flat_from]
            e_dot = None
            if ydot is not None:
                W = self.local_views(ydot).reshape(-1, n)
                e_dot = W[self._flat_to] - self._from_mask * W[self._flat_from]
            if ref is not None and sampled is not None and e_dot is None:
                # Witness controller, outputs of relative degree 1: plan tubes (.tracking).
                w, w_dot, yp, yp_dot = sampled
                G, rhs, _ = tube_rows(self.rows, ref, y_rows, yp, yp_dot, w_dot[self._owner],
                                      float(t), self.gains, self.shares)
            elif ref is not None and sampled is not None and e_dot is not None:
                # Witness controller, relative degree 2: second-order plan tubes (.tracking).
                w, w_dot, w_ddot, yp, yp_dot, yp_ddot = sampled
                G, rhs, _ = tube_rows_second_order(
                    self.rows, ref, y_rows, e_dot, yp, yp_dot, yp_ddot, w_ddot[self._owner],
                    float(t), self.gains, self.shares)
            else:
                cond = _conditions(self.rows, self._memory, y_rows, float(t), self.gains, ydot=e_dot)
                G, rhs, push = cond.G, cond.rhs, cond.push
            G, rhs = self._to_inputs(G, rhs, self._owner, a, B)  # type: ignore[arg-type]
        else:
            G, rhs = np.zeros((0, m)), np.zeros(0)
        # The nominal output velocity: the own plan's (witness), else the formation gradient.
        acc_nom: Array | None = None
        if self._mixed:
            pass
        elif sampled is not None and ydot is not None:
            w, w_dot, w_ddot = sampled[0], sampled[1], sampled[2]
            acc_nom = tracking_acceleration(w, w_dot, w_ddot, y, ydot, self.gains)
            v_nom: Array = w_dot
        elif sampled is not None:
            w, w_dot = sampled[0], sampled[1]
            v_nom = tracking_input(w, w_dot, y, self.gains)
        elif self.rows.count:
            # Rows are stored agent by agent: one segment sum per agent with rows.
            v_nom = np.zeros((N, n))
            v_nom[self._with_rows] = np.add.reduceat(push, self._row_start, axis=0)
        else:
            v_nom = np.zeros((N, n))
        if not self._mixed:
            u_nom = (self._nominal_input(v_nom, ydot, a, B) if acc_nom is None
                     else _from_output(acc_nom, a, B))
        if sampled is not None and ydot is None:  # witness, relative degree 1: w and ẇ of all
            plan_y, plan_v = sampled[0], sampled[1]
        safe = (self.safety.rows(y, ydot if ydot is not None else np.zeros_like(y),
                                 team.position(x), plan_y, plan_v, self.period)
                if self.safety is not None else None)
        if safe is not None and safe.count:
            Gs, rs = self._to_inputs(safe.G, safe.rhs, safe.agent, a, B)  # type: ignore[arg-type]
            # A collision row that asks for more than the input box can give asks for the most
            # it can (brake as hard as possible): alone it stays feasible.
            best = np.maximum(Gs * lo[safe.agent], Gs * hi[safe.agent]).sum(axis=1)
            rs = np.minimum(rs, best - _SAFETY_ROOM * np.abs(best))
            rs_plain = None
            if safe.rhs_plain is not None:
                rs_plain = np.minimum(self._to_inputs(safe.G, safe.rhs_plain, safe.agent, a, B)[1],  # type: ignore[arg-type]
                                      best - _SAFETY_ROOM * np.abs(best))
        u: Array = np.clip(u_nom, lo, hi)
        if team._stateful_bounds:
            self._lower[self._box_pos] = lo
            self._upper[self._box_pos] = hi
        need = np.zeros(N, dtype=bool)
        if self.rows.count:
            self._G[...] = G
            self._lower[self._rhs_pos] = rhs
            # Agents whose clipped nominal input meets all their conditions are done (optimum).
            margin = np.einsum("rm,rm->r", G, u[self._owner]) - rhs
            worst = np.minimum.reduceat(margin, self._row_start)
            need[self._with_rows[worst < 0.0]] = True
        safety_slack = np.zeros(N)
        guarded = np.zeros(N, dtype=bool)
        if safe is not None and safe.count:
            guarded[safe.agent] = True
            margin_s = np.einsum("rm,rm->r", Gs, u[safe.agent]) - rs
            need[safe.agent[margin_s < 0.0]] = True
        qps, A, solve = self._qps, self._A, daqp.solve
        started = time.perf_counter()
        for k in np.flatnonzero(need):
            qp = qps[k]
            metric = None if B is None else {k: B[k].T @ B[k]}
            if guarded[k]:
                if metric is not None:
                    qp.H = 2.0 * metric[k]
                mine = safe.agent == k  # type: ignore[union-attr]
                result = _solve_guarded(qp, A[k], u_nom[k], Gs[mine], rs[mine],
                                        None if rs_plain is None else rs_plain[mine])
                u[k], slack[k], status[k], safety_slack[k] = result
                continue
            if metric is not None:  # min ||B (u - u_nom)||²: distance in output velocities
                qp.H = 2.0 * metric[k]
            np.matmul(qp.H, u_nom[k], out=qp.f)
            np.negative(qp.f, out=qp.f)
            x_k, _, flag, _ = solve(qp.H, qp.f, A[k], qp.upper, qp.lower, qp.sense)
            if flag >= 1:
                u[k] = x_k
                status[k] = QPStatus.SOLVED
                continue
            result_k = qp.solve_slack(A[k])
            u[k] = result_k.u
            slack[k] = result_k.slack
            status[k] = result_k.status
        if need.any():
            self.qp_time += time.perf_counter() - started
        # daqp meets the bounds to its tolerance (~1e-13): the inputs applied lie in the box.
        np.clip(u, lo, hi, out=u)
        return TeamInput(u, slack, status, safety_slack, lo, hi)

    def _mixed_witness(self, ref: Reference, x: Array, y: Array, a: Array, B: Array,
                       t: float) -> tuple[Array, Array, Array, Array, Array]:
        """Rows (in inputs) and nominal inputs of a team mixing relative degrees 1 and 2.

        Every agent tracks its own plan in its own degree: u_nom from ẏ = ẇ + k_p (w - y)
        (degree 1) or ÿ = ẅ + 2 k_p (ẇ - ẏ) + k_p² (w - y) (degree 2), through y^(r) = a + B u.
        Plan tubes are kept on the rows whose agents share one degree (first- or second-order
        rows); a row on an edge between agents of different degrees has no split of its
        condition into the two agents' halves (one half would be a condition on a state): the
        agent of degree 1 answers for the whole first-order tube, reading the double
        integrator's sensed velocity (:func:`~.tracking.tube_rows_whole`), and the double
        integrator writes none (it tracks its plan). Also
        returns the plan's outputs w and mean velocities over the step (for the collision
        tubes of the pairs of degree 1)."""
        team = self.team
        deg = team.degrees
        ydot = team.output_velocity(x)
        w, w_dot, w_ddot, yp, yp_dot, yp_ddot = ref.states(t, self.period)
        _, w_dot_mean, _, yp_dot_mean = ref.sample(t, self.period)
        second = deg == 2
        target = np.where(second[:, None],
                          tracking_acceleration(w, w_dot, w_ddot, y, ydot, self.gains),
                          tracking_input(w, w_dot_mean, y, self.gains))
        u_nom = _from_output(target, a, B)
        if not self.rows.count:
            return np.zeros((0, self._m)), np.zeros(0), u_nom, w, w_dot_mean
        y_rows, e_dot, first_rows, second_rows, cross = self._mixed_rows(y, ydot)
        G1, rhs1, _ = tube_rows(self.rows, ref, y_rows, yp, yp_dot_mean, w_dot_mean[self._owner],
                                t, self.gains, self.shares)
        G2, rhs2, _ = tube_rows_second_order(self.rows, ref, y_rows, e_dot, yp, yp_dot, yp_ddot,
                                             w_ddot[self._owner], t, self.gains, self.shares)
        # An edge between degrees 1 and 2: the degree-1 agent answers for the whole
        # first-order tube, reading the double integrator's sensed velocity (in e_dot, where
        # its own output velocity is 0); the double integrator writes no row.
        G3, rhs3 = tube_rows_whole(self.rows, ref, y_rows, yp, yp_dot_mean, e_dot, t, self.gains)
        G = np.where(first_rows[:, None], G1, np.where(cross[:, None], G3, G2))
        rhs = np.where(first_rows, rhs1, np.where(second_rows, rhs2,
                                                  np.where(cross, rhs3, -np.inf)))
        G, rhs = self._to_inputs(G, rhs, self._owner, a, B)
        return G, rhs, u_nom, w, w_dot_mean

    def _mixed_rows(self, y: Array, ydot: Array) -> tuple[Array, Array, NDArray[np.bool_],
                                                          NDArray[np.bool_], NDArray[np.bool_]]:
        """A mixed team's rows, read from the owners' views: y_r and ė_r (ė with 0 for the
        output velocity of an agent of degree 1), and which rows are first-order (agents of
        degree 1, or one alone), second-order (double integrators), or on an edge between the
        degrees and owned by its agent of degree 1 (``cross``: it writes the whole condition;
        the double integrator's copy of the row is dropped)."""
        n, deg = self.scenario.dim, self.team.degrees
        V = self.local_views(y).reshape(-1, n)
        y_rows = V[self._flat_to] - self._from_mask * V[self._flat_from]
        Wd = self.local_views(ydot).reshape(-1, n)
        e_dot = Wd[self._flat_to] - self._from_mask * Wd[self._flat_from]
        D = self.local_views(deg[:, None].astype(float)).reshape(-1)
        d_to, d_from = D[self._flat_to], D[self._flat_from]
        alone = self._from_mask[:, 0] == 0.0
        first_rows = (d_to == 1) & ((d_from == 1) | alone)
        second_rows = (d_to == 2) & ((d_from == 2) | alone)
        cross = ~alone & (d_to != d_from) & (deg[self._owner] == 1)
        return y_rows, e_dot, first_rows, second_rows, cross

    def _mixed_ramp(self, x: Array, y: Array, ydot: Array, a: Array, B: Array,
                    t: float) -> tuple[Array, Array, Array]:
        """Rows (in inputs) and nominal inputs of the ``nominal`` and ``paper`` controllers for
        a team mixing relative degrees 1 and 2: the ramp barriers of :func:`_conditions`, each
        row in its agents' degree (first-order rows for two agents of degree 1, or one alone;
        the exponential CBF of :func:`_second_order_rhs` for double integrators). On an edge
        between a double integrator and an agent of degree 1 the agent of degree 1 writes the
        whole first-order condition ∇h̃·ė >= dℓ/dt - κ b, reading the double integrator's
        sensed velocity (the part of ė it does not set), and the double integrator writes none,
        as for the witness controller's tubes (:meth:`_mixed_witness`). Nominal inputs: the
        formation gradient v_nom as the output velocity (degree 1), tracked by the capped
        velocity law of :func:`_nominal` (degree 2)."""
        n, N = self.scenario.dim, x.shape[0]
        u_nom_v = np.zeros((N, n))
        if not self.rows.count:
            return np.zeros((0, self._m)), np.zeros(0), self._mixed_nominal(u_nom_v, ydot, a, B)
        y_rows, e_dot, first_rows, second_rows, cross = self._mixed_rows(y, ydot)
        cond = _conditions(self.rows, self._memory, y_rows, t, self.gains, ydot=e_dot)
        rows = self.rows
        # the first-order condition from the values _conditions read (second-order rows: its rhs)
        whole = cond.ell_dot - self.gains.cbf_gain * (cond.h - cond.ell)
        rhs = np.where(first_rows, rows.share * whole,
                       np.where(second_rows, cond.rhs,
                                np.where(cross, whole - np.einsum("rn,rn->r", cond.grad, e_dot), -np.inf)))
        rhs = np.where(cond.active, rhs, -np.inf)
        u_nom_v[self._with_rows] = np.add.reduceat(cond.push, self._row_start, axis=0)
        G, rhs = self._to_inputs(cond.G, rhs, self._owner, a, B)
        return G, rhs, self._mixed_nominal(u_nom_v, ydot, a, B)

    def _mixed_nominal(self, v_nom: Array, ydot: Array, a: Array, B: Array) -> Array:
        """u_nom of a mixed team from nominal output velocities: ẏ = v_nom for agents of degree
        1, the capped velocity law of :func:`_nominal` for double integrators."""
        second = self.team.degrees == 2
        target = np.where(second[:, None], 0.0, v_nom)
        if second.any():
            acc = _nominal(v_nom[second], ydot[second], None, None, self.gains, self._accel[second])
            target[second] = acc
        return _from_output(target, a, B)

    def _nominal_input(self, v_nom: Array, ydot: Array | None, a: Array | None,
                       B: Array | None) -> Array:
        if self._identity:
            return v_nom
        if self._direct:  # double integrators: ÿ = u
            return _nominal(v_nom, ydot, None, None, self.gains, self._accel)
        return _nominal(v_nom, ydot, a, B, self.gains, self._accel)  # type: ignore[arg-type]


#: Relative room left below the box's best value when a collision row is capped at it, so
#: that the capped row is met strictly (daqp's tolerances).
_SAFETY_ROOM: float = 1e-9


def _solve_guarded(qp: _LocalQP, A_task: Array, u_nom: Array, A_safe: Array,
                   r_safe: Array, r_plain: Array | None = None) -> tuple[Array, float, int, float]:
    """One agent's QP with its collision rows: hard; with plan tubes (``r_plain``), hard with
    the plain collision rows instead; else slack on the task rows only (safety wins); else
    slack on every row (reported as safety slack). Returns u, task slack, status, safety slack."""
    m = qp.m
    lo, hi = qp.lower[:m], qp.upper[:m]
    rhs_t = qp.lower[m:]
    active = np.isfinite(rhs_t)
    At, rt = A_task[active], rhs_t[active]
    k, s = At.shape[0], A_safe.shape[0]
    f = -qp.H @ u_nom
    A = np.vstack([At, A_safe])
    for r_try in (r_safe, r_plain):
        if r_try is None:
            continue
        x, _, flag, _ = daqp.solve(qp.H, f, A, np.r_[hi, np.full(k + s, np.inf)],
                                   np.r_[lo, rt, r_try], np.zeros(m + k + s, dtype=np.int32))
        if flag >= 1:
            return np.asarray(x), 0.0, QPStatus.SOLVED, 0.0
    if r_plain is not None:
        r_safe = r_plain
    W = qp.slack_weight
    for soft_safety in (False, True):
        soft = k + (s if soft_safety else 0)
        Aw = np.zeros((k + s, m + soft))
        Aw[:, :m] = A
        Aw[np.arange(soft), m + np.arange(soft)] = 1.0
        H = np.diag(np.r_[np.zeros(m), np.full(soft, 2.0 * W)])
        H[:m, :m] = qp.H
        x, _, flag, _ = daqp.solve(
            H, np.r_[f, np.zeros(soft)], Aw, np.r_[hi, np.full(soft, np.inf), np.full(k + s, np.inf)],
            np.r_[lo, np.zeros(soft), rt, r_safe], np.zeros(m + soft + k + s, dtype=np.int32))
        if flag >= 1:
            z = np.asarray(x)
            task = max(float(z[m:m + k].max(initial=0.0)), 0.0)
            safety = max(float(z[m + k:].max(initial=0.0)), 0.0) if soft_safety else 0.0
            return z[:m].copy(), task, QPStatus.SLACK, safety
    return np.clip(np.zeros(m), lo, hi), float("nan"), QPStatus.FAILED, 0.0
