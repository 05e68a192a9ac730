"""Witness-guided control: each agent tracks its own plan, guarded by plan tubes (docs/control.md).

The plan (:class:`stldecomp.plan.Plan`) gives every agent a piecewise-linear path w_i(t),
dynamically feasible at (1 - μ) v, along which every task of ψ̄ holds with depth >= δ over its
whole interval. The witness controller of agent i uses

* the **nominal input** u_nom,i = ẇ_i + k_p (w_i - x_i): feed-forward of its own plan plus
  feedback on its own state (``Gains.tracking_gain`` k_p). Nothing else enters it: not the
  neighbours' plans, not their states;
* the **plan tube** of every task it is part of, as barrier rows of its QP: every smooth piece
  h̃_r of the task's predicate keeps

      b_r(y, t) = h̃_r(y) - h̃_r(y_plan(t)) + β(t) >= 0,

  with y = x_i or e_ij = x_j - x_i and y_plan the task's relative plan state (the part of the
  plan the two agents of an edge agree on; the same data as their sub-task). β(t) = β_req in
  the required interval (t >= t*: a for G, t̄ for F) and β_req e^{λ (t* - t)} before it
  (λ = ``tail_fraction`` κ < κ), so the tube is wide during the approach and closes at t*.
  β_req = ``tube_fraction`` δ̃ with δ̃ the plan's least h̃ of the task over its required
  interval, so b >= 0 there gives h̃(y) >= (1 - tube_fraction) δ̃ > 0: the task holds.

Along the plan every row has b = β > 0 and ḃ = β̇ = -λβ > -κβ: the plan itself meets every
barrier condition strictly, at every instant, from the plan's start. So the rows of a task
can be active from t0, long before the previous task on the agent is released, and they bind
only when an agent is pushed off its plan.

**Shares.** The condition ḃ_r >= -κ b_r of an edge is split between its two agents. With
``shares="plan"`` (default) each agent answers for its own plan velocity and half of what is
missing: agent a (sign σ in ẏ) writes

    σ ∇h̃_r(y)·u_a >= σ ∇h̃_r(y)·ẇ_a + s (ℓ̇_r - ∇h̃_r(y)·ẏ_plan - κ b_r),   ℓ̇_r = ∇h̃_r(y_plan)·ẏ_plan - β̇,

(s = 1/2 on an edge, 1 alone). The two rows add up to the centralised condition, and at the
plan (u_a = ẇ_a, y = y_plan) each holds with room s (κ - λ) β, so an agent whose plan is to stand
still while its neighbour comes to it is not asked to move. ``shares="half"`` is the fixed
split σ ∇h̃·u_a >= s (ℓ̇ - κ b) of the other controllers, kept for comparison (docs/control.md
has the measurement).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..plan import Plan
from .barriers import TIME_TOL, Gains, Rows

__all__ = ["Reference", "Shares", "reference_for", "tracking_acceleration", "tracking_input",
           "tube_rows", "tube_rows_second_order"]

Array = NDArray[np.float64]
Shares = Literal["plan", "half"]

#: Cap on λ (t* - t) in β(t) = β_req e^{λ (t* - t)}: the tube is then wide enough to be inert.
_TUBE_EXPONENT_CAP: float = 30.0


@dataclass(frozen=True, eq=False)
class Reference:
    """The plan as a controller holds it: its owners' own paths and each row's relative plan.

    ``own`` (K, A, n): the plan positions of the A agents this reference is for (one agent, or
    the whole team stacked); ``rel`` (K, R, n): y_plan of every barrier row at the plan's
    instants ``times`` (K,); ``beta`` (R,) β_req and ``t_star`` (R,) t* of every row's task.
    """

    times: Array
    own: Array
    rel: Array
    beta: Array
    t_star: Array
    #: A plan on the rest-to-rest profile (``Plan.profiled``) is sampled through the plan
    #: itself: ``plan``, the plan indices of the owners and of every row's two agents.
    plan: Plan | None = None
    owners: NDArray[np.intp] | None = None
    row_to: NDArray[np.intp] | None = None
    row_from: NDArray[np.intp] | None = None
    from_mask: Array | None = None

    def __post_init__(self) -> None:
        # Velocities of every segment, once: sampling is then one multiply-add per step.
        dt = np.diff(self.times)
        safe = np.where(dt > 0, dt, 1.0)
        for name, data in (("_own_rate", self.own), ("_rel_rate", self.rel)):
            rate = np.zeros_like(data)
            if len(self.times) > 1:
                rate[:-1] = np.diff(data, axis=0) / safe[:, None, None]
            object.__setattr__(self, name, rate)

    @property
    def t0(self) -> float:
        return float(self.times[0])

    def _segment(self, t: float) -> tuple[int, float]:
        """(k, t - t_k) of the segment holding t; the last point (rate 0) after the end."""
        times = self.times
        if t <= times[0]:
            return 0, 0.0
        k = int(np.searchsorted(times, t, side="right") - 1)
        if k >= len(times) - 1:
            return len(times) - 1, 0.0
        return k, t - float(times[k])

    def _gather(self, W: Array) -> tuple[Array, Array]:
        """The owners' rows and every barrier row's relative plan state from all agents' W."""
        assert self.owners is not None and self.row_to is not None and self.row_from is not None
        assert self.from_mask is not None
        return W[self.owners], W[self.row_to] - self.from_mask[:, None] * W[self.row_from]

    def states(self, t: float, period: float | None) -> tuple[Array, ...]:
        """(w, ẇ, ẅ, y_plan, ẏ_plan, ÿ_plan) at t for the second-order tracking law: ẇ is the
        plan's velocity at t and, with a ``period`` Δ, ẅ its mean acceleration over [t, t + Δ]
        (an input held over the step then meets the plan's velocity at t + Δ exactly)."""
        plan = self.plan
        if plan is None or not plan.profiled:
            w, w_dot, y, y_dot = self.sample(t, None)
            zero_w, zero_y = np.zeros_like(w), np.zeros_like(y)
            if period is not None and period > 0:
                _, w_dot2, _, y_dot2 = self.sample(t + period, None)
                return w, w_dot, (w_dot2 - w_dot) / period, y, y_dot, (y_dot2 - y_dot) / period
            return w, w_dot, zero_w, y, y_dot, zero_y
        W, V, A = plan.state(t)
        if period is not None and period > 0:
            A = (plan.state(t + period)[1] - V) / period
        n = W.shape[1]
        own, rel = self._gather(np.concatenate([W, V, A], axis=1))  # one gather for all three
        return own[:, :n], own[:, n:2 * n], own[:, 2 * n:], rel[:, :n], rel[:, n:2 * n], rel[:, 2 * n:]

    def sample(self, t: float, period: float | None) -> tuple[Array, Array, Array, Array]:
        """(w, ẇ, y_plan, ẏ_plan) at t. With a ``period`` Δ the velocities are the plan's mean
        velocity over [t, t + Δ] (exact feed-forward for an input held over the step)."""
        plan = self.plan
        if plan is not None and plan.profiled:
            W, V, _ = plan.state(t)
            if period is not None and period > 0:
                V = (plan.position(t + period) - W) / period
            n = W.shape[1]
            own, rel = self._gather(np.concatenate([W, V], axis=1))
            return own[:, :n], own[:, n:], rel[:, :n], rel[:, n:]
        own_rate: Array = self._own_rate  # type: ignore[attr-defined]
        rel_rate: Array = self._rel_rate  # type: ignore[attr-defined]
        k, s = self._segment(t)
        w = self.own[k] + s * own_rate[k]
        y = self.rel[k] + s * rel_rate[k]
        if t < self.times[0]:
            return w, np.zeros_like(w), y, np.zeros_like(y)
        if period is None or period <= 0:
            return w, own_rate[k], y, rel_rate[k]
        k2, s2 = self._segment(t + period)
        if k2 == k:  # the step stays on one segment: its velocity is the mean
            return w, own_rate[k], y, rel_rate[k]
        w2 = self.own[k2] + s2 * own_rate[k2]
        y2 = self.rel[k2] + s2 * rel_rate[k2]
        return w, (w2 - w) / period, y, (y2 - y) / period


def reference_for(
    plan: Plan,
    rows: Rows,
    owners: NDArray[np.intp],
    row_to: NDArray[np.intp],
    row_from: NDArray[np.intp],
    from_mask: Array,
    gains: Gains,
) -> Reference:
    """The reference of ``owners`` (plan indices of the agents) and of their barrier ``rows``.

    Row r has y_plan = w[row_to[r]] - from_mask[r] w[row_from[r]] (plan indices). β_req of a
    task is ``tube_fraction`` times the least, over the plan's instants in its required
    interval, of h̃ of the task (the least of its pieces); h̃ is concave and y_plan linear
    between instants, so that is its least value over the whole interval.
    """
    P = plan.positions
    rel = P[:, row_to, :] - from_mask[None, :, None] * P[:, row_from, :]
    times = plan.times
    K, R = len(times), rows.count
    h = np.empty((K, R))
    for k in range(K):
        h[k] = rows.values(rel[k])[0]
    ntasks = len(rows.tasks)
    required = (times[:, None] >= rows.target[None, :] - TIME_TOL) & \
        (times[:, None] <= rows.release[None, :] + TIME_TOL)
    masked = np.where(required, h, np.inf)  # (K, R)
    per_row = masked.min(axis=0) if K else np.full(R, np.inf)
    task_min = np.full(ntasks, np.inf)
    np.minimum.at(task_min, rows.task, per_row)
    depth = task_min[rows.task]
    # A task whose required instants fall outside the plan (after its end) gets the margin.
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, gains.initial_clearance)
    beta = gains.tube_fraction * depth
    return Reference(times=times, own=P[:, owners, :], rel=rel, beta=beta, t_star=rows.target.copy(),
                     plan=plan, owners=np.asarray(owners, dtype=np.intp),
                     row_to=np.asarray(row_to, dtype=np.intp), row_from=np.asarray(row_from, dtype=np.intp),
                     from_mask=np.asarray(from_mask, dtype=float))


def tube_rows(
    rows: Rows,
    ref: Reference,
    y: Array,
    y_plan: Array,
    y_plan_dot: Array,
    w_dot_owner: Array,
    t: float,
    gains: Gains,
    shares: Shares = "plan",
) -> tuple[Array, Array, Array]:
    """Rows G (R, n), right-hand sides (R,) of G u >= rhs, and barrier values b (R,).

    Rows of tasks already released (t >= release) or before the plan's start get rhs = -inf.
    ``w_dot_owner`` (R, n) is the plan velocity of each row's agent.
    """
    h, grad = rows.values(y)
    hp, gradp = rows.values(y_plan)
    beta, beta_dot, _ = _tube(ref, rows, t, gains)
    b = h - hp + beta
    ell_dot = np.einsum("rn,rn->r", gradp, y_plan_dot) - beta_dot
    G = rows.sign[:, None] * grad
    if shares == "plan":
        rhs = np.einsum("rn,rn->r", G, w_dot_owner) + rows.share * (
            ell_dot - np.einsum("rn,rn->r", grad, y_plan_dot) - gains.cbf_gain * b)
    else:
        rhs = rows.share * (ell_dot - gains.cbf_gain * b)
    active = (t >= ref.t0 - TIME_TOL) & (t < rows.release - TIME_TOL)
    return G, np.where(active, rhs, -np.inf), b


def tube_rows_whole(
    rows: Rows,
    ref: Reference,
    y: Array,
    y_plan: Array,
    y_plan_dot: Array,
    e_dot_known: Array,
    t: float,
    gains: Gains,
) -> tuple[Array, Array]:
    """First-order plan tubes that one agent answers for alone: the whole condition
    ḃ = ∇h̃(y)·ė - ∇h̃(y_p)·ẏ_p - β̇ >= -κ b, with the part of ė the agent does not set
    (``e_dot_known``: ė with the writing agent's own velocity left out, e.g. a double
    integrator's sensed velocity) moved to the right-hand side:

        σ∇h̃(y)·ẏ_own >= ∇h̃(y_p)·ẏ_p - β̇ - κ b - ∇h̃(y)·e_dot_known.

    Used on an edge between an agent of relative degree 1 and a double integrator (whose half
    would be a condition on its state): along the plan it holds with room β (κ - λ) > 0 before
    t* and κ β_req after. Returns G (R, n) and rhs (R,; -inf for rows not active)."""
    h, grad = rows.values(y)
    hp, gradp = rows.values(y_plan)
    beta, beta_dot, _ = _tube(ref, rows, t, gains)
    b = h - hp + beta
    rhs = (np.einsum("rn,rn->r", gradp, y_plan_dot) - beta_dot - gains.cbf_gain * b
           - np.einsum("rn,rn->r", grad, e_dot_known))
    active = (t >= ref.t0 - TIME_TOL) & (t < rows.release - TIME_TOL)
    return rows.sign[:, None] * grad, np.where(active, rhs, -np.inf)


def _tube(ref: Reference, rows: Rows, t: float, gains: Gains) -> tuple[Array, Array, Array]:
    """β(t), β̇(t), β̈(t) of every row (module docstring)."""
    lam = gains.tail_fraction * gains.cbf_gain
    ahead = np.maximum(rows.target - t, 0.0)
    growth = np.exp(np.minimum(lam * ahead, _TUBE_EXPONENT_CAP))
    beta = ref.beta * growth
    moving = (ahead > 0) & (lam * ahead < _TUBE_EXPONENT_CAP)
    return beta, np.where(moving, -lam * beta, 0.0), np.where(moving, lam * lam * beta, 0.0)


def tube_rows_second_order(
    rows: Rows,
    ref: Reference,
    y: Array,
    y_dot: Array,
    y_plan: Array,
    y_plan_dot: Array,
    y_plan_ddot: Array,
    w_ddot_owner: Array,
    t: float,
    gains: Gains,
    shares: Shares = "plan",
) -> tuple[Array, Array, Array]:
    """The plan tubes for outputs of relative degree 2 (double integrators, ÿ = u).

    The same tube b_r = h̃_r(y) - h̃_r(y_plan) + β(t) >= 0, kept by the exponential CBF with
    poles -κ1, -κ2 (κ1 = ``cbf_gain``, κ2 = ``cbf_gain_2``, as for the ramp barriers):
    b̈ + (κ1 + κ2) ḃ + κ1 κ2 b >= 0, i.e.

        ∇h̃(y)·ÿ >= ∇h̃(y_p)·ÿ_p + ẏ_pᵀ∇²h̃(y_p) ẏ_p - ẏᵀ∇²h̃(y) ẏ - β̈ - (κ1 + κ2) ḃ - κ1 κ2 b.

    Shares "plan": agent a writes σ∇h̃(y)·u_a >= σ∇h̃(y)·ẅ_a + s (R - ∇h̃(y)·ÿ_p), the two rows
    of an edge adding up to the whole. Along the plan (y = y_p, ẏ = ẏ_p, u_a = ẅ_a) every row
    holds with room s β (κ1 - λ)(κ2 - λ) > 0 before t* (β = β_req e^{λ (t* - t)}, λ < κ1 < κ2)
    and s κ1 κ2 β_req after it: the plan meets every condition strictly.
    Returns G (R, n), rhs (R,) of G u >= rhs (-inf for rows not active) and b (R,).
    """
    h, grad, h_dot, quad = rows.second_order(y, y_dot)
    hp, gradp, hp_dot, quad_p = rows.second_order(y_plan, y_plan_dot)
    beta, beta_dot, beta_ddot = _tube(ref, rows, t, gains)
    b = h - hp + beta
    b_dot = h_dot - hp_dot + beta_dot
    k1, k2 = gains.cbf_gain, gains.cbf_gain_2
    total = (np.einsum("rn,rn->r", gradp, y_plan_ddot) + quad_p
             - quad - beta_ddot - (k1 + k2) * b_dot - k1 * k2 * b)
    G = rows.sign[:, None] * grad
    if shares == "plan":
        rhs = np.einsum("rn,rn->r", G, w_ddot_owner) + rows.share * (
            total - np.einsum("rn,rn->r", grad, y_plan_ddot))
    else:
        rhs = rows.share * total
    active = (t >= ref.t0 - TIME_TOL) & (t < rows.release - TIME_TOL)
    return G, np.where(active, rhs, -np.inf), b


def tracking_input(w: Array, w_dot: Array, x: Array, gains: Gains) -> Array:
    """u_nom = ẇ + k_p (w - x): the plan's velocity plus feedback on the agent's own state."""
    return w_dot + gains.tracking_gain * (w - x)


def tracking_acceleration(w: Array, w_dot: Array, w_ddot: Array, y: Array, y_dot: Array,
                          gains: Gains) -> Array:
    """u_nom = ẅ + 2 k_p (ẇ - ẏ) + k_p² (w - y): the plan's acceleration plus PD feedback with
    a double pole at -k_p (critically damped, k_p = ``tracking_gain``), for outputs of relative
    degree 2."""
    k = gains.tracking_gain
    return w_ddot + 2.0 * k * (w_dot - y_dot) + (k * k) * (w - y)
