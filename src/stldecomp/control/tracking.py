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

__all__ = ["Reference", "Shares", "reference_for", "tracking_input", "tube_rows"]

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

    def sample(self, t: float, period: float | None) -> tuple[Array, Array, Array, Array]:
        """(w, ẇ, y_plan, ẏ_plan) at t. With a ``period`` Δ the velocities are the plan's mean
        velocity over [t, t + Δ] (exact feed-forward for an input held over the step)."""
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
    return Reference(times=times, own=P[:, owners, :], rel=rel, beta=beta, t_star=rows.target.copy())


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
    lam = gains.tail_fraction * gains.cbf_gain
    ahead = np.maximum(rows.target - t, 0.0)
    growth = np.exp(np.minimum(lam * ahead, _TUBE_EXPONENT_CAP))
    beta = ref.beta * growth
    beta_dot = np.where((ahead > 0) & (lam * ahead < _TUBE_EXPONENT_CAP), -lam * beta, 0.0)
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


def tracking_input(w: Array, w_dot: Array, x: Array, gains: Gains) -> Array:
    """u_nom = ẇ + k_p (w - x): the plan's velocity plus feedback on the agent's own state."""
    return w_dot + gains.tracking_gain * (w - x)
