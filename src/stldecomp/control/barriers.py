"""Time-varying control barrier functions for the tasks of ψ̄ (Sec. VI; Lindemann and Dimarogonas).

Every task G_[a,b] μ or F_[a,b] μ of ψ̄ is turned into one or more *barrier rows*

    b_k(y, t) = h̃_k(y) - ℓ(t)        (ℓ = -γ in the notation b = h̃ + γ),

one row per smooth piece h̃_k of the predicate, all rows of a task sharing one level ℓ, where y is x_i (independent task) or
e_ij = x_j - x_i (collaborative task, eq. 2). Keeping b_k >= 0 at every instant keeps
h̃_k(y(t)) >= ℓ(t), and the lower bound ℓ rises to a margin m > 0 at the instant t*
the task first needs its predicate (a for G, t̄ for F); for G it stays at m until b. So a
trajectory that keeps every row non-negative satisfies the task with robustness about m.

Smooth pieces (the predicate functions of eq. 4 are concave but not all differentiable):

* :class:`~stldecomp.predicates.Ball` -- h = r - ||y - c|| is not differentiable at the centre.
  The barrier uses h̃(y) = sqrt(r² + ε²) - sqrt(||y - c||² + ε²), ε = ``ball_smoothing`` · r:
  smooth everywhere, concave, the same zero set ||y - c|| = r (so h̃ >= 0 ⇔ h >= 0), h̃ <= h
  inside the ball, |h̃ - h| < ε everywhere, and a gradient of norm < 1 that tends to 1 far
  away, so ℓ moves in length units like h itself. (r² - ||y - c||² has the same zero set but a
  gradient growing with the distance, which makes a linear ramp ask for speed near the end.)
* :class:`~stldecomp.predicates.Box` -- face by face: the 2n affine functions
  ν_k/2 ∓ (y_k - p_k); every face >= m implies the box's h = min over faces >= m (eq. 9a).
* :class:`~stldecomp.predicates.Polytope` -- face by face, rows scaled to unit normals:
  (b_k - A_k y)/||A_k||, the signed distance to face k.
* :class:`~stldecomp.predicates.Ellipsoid` (any set whose conic form is a norm ball
  ||M (y - c)|| <= s) -- the smoothed ball of radius s / σ_max(M) at c, the largest ball at
  the centre (radius ρ, the smallest semi-axis): sound, since it lies in the set and h is
  1-Lipschitz, and conservative for elongated ellipsoids (the controller aims at the inner ball).

All pieces are stored in one row layout, h̃(y) = a·y + β + w (s - sqrt(||y - c||² + ε²)),
with w = 0 for faces and w = 1 (a = 0, β = 0, s = sqrt(r² + ε²)) for balls, so the rows of many
tasks and many agents evaluate in one vectorised call (:meth:`Rows.values`).

Schedule of a task (all instants are data of ψ̄, never of the state):

* t* -- the first instant its predicate is required: a for G, t̄ = ``operator.target`` for F;
* release -- b for G, t̄ for F; after it the task's rows are dropped;
* activation t_act -- the latest release, strictly before t*, of a task of ψ̄ that shares an
  agent with it (0 when there is none).

At the first sample t0 >= t_act the task's rows are (re)initialised from the state
(:func:`initial_level`): with D = max(m - h̃(y(t0)), 0) the way still to go (h̃ of the task,
the least of its pieces), every row starts at ℓ0 = m - (1 + c) D - δ0, so b(t0) >= c D + δ0 > 0.
ℓ then rises to m at t* (:func:`ramp`): linearly with a slope ρ at first, then exponentially
towards the nominal depth m̂ > m, so the speed the barrier asks for is bounded by about the
average speed the task needs, and it asks for nothing from a row that already has h̃ >= m̂.

Gains and their reasons are collected in :class:`Gains` and in ``docs/control.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from ..geometry import set_depth
from ..graphs import LINK_TASK_PREFIX
from ..predicates import NormForm, Predicate
from ..tasks import TIME_EPS, Task

__all__ = [
    "TIME_TOL",
    "Gains",
    "Pieces",
    "Rows",
    "TaskSchedule",
    "initial_level",
    "nominal_margin",
    "ramp",
    "ramp_parameters",
    "smooth_pieces",
    "task_margin",
    "task_schedule",
]

Array = NDArray[np.float64]

#: Two instants closer than this are the same instant (sample times are k·dt in floating point):
#: the package's one time tolerance, :data:`stldecomp.tasks.TIME_EPS`.
TIME_TOL: float = TIME_EPS


_MAY_BE_ZERO = ("nominal_gain", "clearance_fraction", "tracking_gain")


@dataclass(frozen=True)
class Gains:
    """The gains of the barrier functions and of the per-agent QP (see ``docs/control.md``).

    Parameters
    ----------
    cbf_gain : κ [1/s] of the linear class-K function α(b) = κ b in ḃ >= -κ b. It sets how
        fast an agent may approach a barrier's boundary; the simulation requires κ·dt <= 1
        so that the Euler step keeps b >= 0 for affine pieces (b_{k+1} >= (1 - κ dt) b_k).
    margin_fraction : the target margin m of a task is this fraction of the depth of its set
        (the largest value h̃ takes on it), capped by ``max_margin``; aiming inside the set by
        a margin makes the robustness positive despite the time discretisation.
    max_margin : cap [length] on m; it also fixes m for unbounded sets (half-spaces).
    initial_clearance : δ0 [length] and
    clearance_fraction : c, the room the barrier starts with at (re)initialisation:
        b(t0) = c D + δ0 > 0 for a row at distance D = max(m - h̃(y0), 0) from its margin
        (:func:`initial_level`). Room in proportion to D lets the nominal input lead and the
        barrier conditions stay slack; it costs nothing in the guarantee, which only needs
        b >= 0.
    ball_smoothing : ε / r of the smooth ball barrier h̃ (error |h̃ - h| < ε).
    min_ramp_time : [s] the ramp length used when a task is already required at its
        activation (t* <= t0), so that ℓ never jumps.
    tail_fraction : λ/κ, the rate λ of the ramp's exponential tail as a fraction of κ
        (:func:`ramp`); below 1, so that a row at the nominal depth m̂ is strictly slack.
    slack_weight : weight W of the slacks in the fallback QP min ||u - u_nom||² + W Σ s_r² that
        is solved only when the hard QP is infeasible; large, so s is nearly the least possible.
    nominal_gain : k [1/s] of the nominal input u_nom (``docs/control.md``): gradient descent
        on Φ = ½ Σ_r max(0, m̂_r - h̃_r)² over the agent's active rows. 0 gives the plain
        min ||u||² QP.
    nominal_fraction : m̂ of a row is this fraction of its set's depth (capped by
        ``nominal_max``): the nominal input aims deeper than the barrier's margin m, so that
        the barrier conditions are rarely tight.
    nominal_max : cap [length] on m̂; it also fixes m̂ for unbounded sets.
    velocity_gain : k_v [1/s] of a double integrator's nominal acceleration k_v (v_nom - ẏ),
        which tracks the nominal velocity of the single-integrator law.
    cbf_gain_2 : κ2 [1/s], the second pole of the exponential CBF b̈ + (κ + κ2) ḃ + κ κ2 b >= 0
        of the task rows of outputs of relative degree 2 (double integrators; ``docs/dynamics.md``).
    braking_share : α/ā: a double integrator's nominal speed is capped at √(2 α d), d the way
        still to go, so that its nominal input can always brake in time.
    tracking_gain : k_p [1/s] of the witness controller's nominal input
        u_nom = ẇ_i + k_p (w_i - x_i) (plan tracking, ``docs/control.md``); k_p·dt <= 1.
    tube_fraction : β / δ̃ of the witness controller's plan barriers: in a task's required
        interval every piece keeps h̃_r(y) >= h̃_r(y_plan) - β with β = ``tube_fraction`` times
        the plan's least h̃ of the task there (:mod:`.tracking`), so h̃ >= (1 - fraction) δ̃ > 0.
    """

    cbf_gain: float = 5.0
    margin_fraction: float = 0.3
    max_margin: float = 0.5
    initial_clearance: float = 0.1
    clearance_fraction: float = 1.0
    ball_smoothing: float = 0.5
    min_ramp_time: float = 1.0
    tail_fraction: float = 0.5
    slack_weight: float = 1e6
    nominal_gain: float = 5.0
    nominal_fraction: float = 0.6
    nominal_max: float = 1.0
    cbf_gain_2: float = 10.0
    velocity_gain: float = 10.0
    braking_share: float = 0.5
    tracking_gain: float = 5.0
    tube_fraction: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            value = float(getattr(self, f.name))
            if not (math.isfinite(value) and (value > 0 or (f.name in _MAY_BE_ZERO and value == 0))):
                raise ValueError(f"gain {f.name} must be a finite number > 0, got {value}")
            object.__setattr__(self, f.name, value)
        for name in ("margin_fraction", "nominal_fraction", "tail_fraction", "tube_fraction"):
            if getattr(self, name) >= 1.0:
                raise ValueError(f"{name} must be < 1, got {getattr(self, name)}")
        if not (self.nominal_fraction > self.margin_fraction and self.nominal_max > self.max_margin):
            raise ValueError("the nominal depth must exceed the barrier margin: need "
                             "nominal_fraction > margin_fraction and nominal_max > max_margin")


@dataclass(frozen=True, eq=False)
class Pieces:
    """The smooth pieces h̃_k of one predicate in the shared row layout (module docstring).

    Arrays have one entry per piece; ``depth`` is the largest value min_k h̃_k takes on the set
    (inf for an unbounded polytope).
    """

    a: Array  # (R, n)
    beta: Array  # (R,)
    w: Array  # (R,)
    c: Array  # (R, n)
    s: Array  # (R,)
    eps2: Array  # (R,)
    depth: float

    @property
    def count(self) -> int:
        return int(self.beta.shape[0])


def smooth_pieces(predicate: Predicate, ball_smoothing: float = Gains.ball_smoothing) -> Pieces:
    """The smooth pieces of a predicate: a smoothed ball, or the faces of a box or polytope.

    >>> from stldecomp.predicates import Ball, Box
    >>> p = smooth_pieces(Box((0.0, 0.0), (2.0, 4.0)))
    >>> p.count, p.depth
    (4, 1.0)
    >>> q = smooth_pieces(Ball((0.0, 0.0), 2.0))
    >>> round(float(Rows.evaluate_pieces(q, np.array([[2.0, 0.0]]))[0][0]), 12)  # boundary
    0.0
    """
    n = predicate.dim
    form = predicate.conic_form()
    if isinstance(form, NormForm):
        # h = s - ||M (y - c)||: the ball ||y - c|| <= r, r = s / σ_max(M), lies in the set (for
        # a ball it is the set; for an ellipsoid its largest ball at the centre when M = ρ L),
        # and its smoothed h̃ >= m implies h >= m (h is 1-Lipschitz).
        r = form.s / float(np.linalg.norm(form.M, 2))
        eps = ball_smoothing * r
        s = math.sqrt(r * r + eps * eps)
        return Pieces(
            a=np.zeros((1, n)), beta=np.zeros(1), w=np.ones(1),
            c=np.asarray(form.c, dtype=float)[None, :], s=np.array([s]),
            eps2=np.array([eps * eps]), depth=s - eps,
        )
    A, b = form.A, form.b
    closed = predicate.closed_depth()
    if closed is not None:
        depth = closed
    else:
        # the largest inscribed ball: the depth of the unit-normal faces used here
        depth = set_depth(predicate.unit(), math.inf) if predicate.is_bounded else math.inf
    norms = np.linalg.norm(A, axis=1)
    m = A.shape[0]
    return Pieces(
        a=-A / norms[:, None], beta=b / norms, w=np.zeros(m), c=np.zeros((m, n)),
        s=np.zeros(m), eps2=np.ones(m), depth=depth,
    )


def task_margin(pieces: Pieces, gains: Gains) -> float:
    """The margin m a task's rows aim for: ``margin_fraction`` · depth, at most ``max_margin``."""
    return float(min(gains.margin_fraction * pieces.depth, gains.max_margin))


def nominal_margin(pieces: Pieces, gains: Gains) -> float:
    """The depth m̂ >= m the nominal input aims for: ``nominal_fraction`` · depth, capped."""
    m_hat = min(gains.nominal_fraction * pieces.depth, gains.nominal_max)
    return float(max(m_hat, task_margin(pieces, gains)))


@dataclass(frozen=True)
class TaskSchedule:
    """When a task's rows act: activation t_act, first required instant t*, release."""

    activation: float
    target: float
    release: float


def _target_and_release(task: Task) -> tuple[float, float]:
    lo, hi = task.active_interval  # [a, b] for G, [t̄, t̄] for F
    return lo, hi


def task_schedule(task: Task, tasks: Sequence[Task]) -> TaskSchedule:
    """The schedule of ``task`` within ψ̄ (``tasks``), as in the module docstring.

    Activation is the latest release, strictly before t*, of a task sharing an agent with
    ``task``; both agents of a collaborative task compute the same value from ψ̄ alone.

    >>> from stldecomp import Always, Ball, Task
    >>> first = Task(Always(0, 2), Ball((0.0,), 1.0), agent=1, id="first")
    >>> second = Task(Always(5, 7), Ball((9.0,), 1.0), agent=1, id="second")
    >>> task_schedule(second, [first, second])
    TaskSchedule(activation=2.0, target=5.0, release=7.0)
    """
    target, release = _target_and_release(task)
    mine = set(task.agents)
    activation = 0.0
    for other in tasks:
        if other is task or not mine.intersection(other.agents):
            continue
        other_release = _target_and_release(other)[1]
        if other_release < target - TIME_TOL:
            activation = max(activation, other_release)
    return TaskSchedule(activation=activation, target=target, release=release)


def initial_level(h0: Array, margin: Array, gains: Gains) -> Array:
    """ℓ0 from the state at (re)initialisation: ℓ0 = m - (1 + c) D - δ0, D = max(m - h̃(y0), 0).

    So b(t0) = c D + δ0 > 0: the barrier starts with room in proportion to the way still to go
    (c = ``clearance_fraction``, δ0 = ``initial_clearance``).
    """
    distance = np.maximum(margin - h0, 0.0)
    return margin - (1.0 + gains.clearance_fraction) * distance - gains.initial_clearance


#: Bisection steps for the ramp's slope (each halves a bracket in log scale: 2^-60 relative).
_RAMP_BISECTIONS: int = 60


def ramp_parameters(
    ell0: Array, margin: Array, aim: Array, duration: Array, tail_rate: float
) -> tuple[Array, Array]:
    """Slope ρ and tail rate λ of the ramp from ℓ0 that reaches the margin m after ``duration``.

    The ramp obeys dℓ/dt = min(ρ, λ (m̂ - ℓ)) (see :func:`ramp`). Its length as a function of ρ
    is T(ρ) = g0/ρ - 1/λ + ln(ρ / (λ Δ)) / λ with g0 = m̂ - ℓ0 and Δ = m̂ - m for λΔ <= ρ <= λ g0,
    decreasing in ρ; the slope is the ρ with T(ρ) = ``duration``, found by bisection. When the
    straight ramp (m - ℓ0)/duration is at most λΔ it never reaches the exponential part and is
    used as it is. When even the pure exponential (ρ = λ g0) would take longer than
    ``duration``, λ is raised to ln(g0/Δ)/duration (a pure exponential that meets the deadline).
    """
    g0 = aim - ell0
    delta = aim - margin
    lam = np.full(g0.shape, float(tail_rate))
    straight = (margin - ell0) / duration  # the linear ramp
    t_exp = np.log(g0 / delta) / lam
    # Too little time for the tail at rate λ: a faster pure exponential. (A straight ramp would
    # start slower, but would end with slope (m - ℓ0)/duration, and then the two opposite faces
    # of a narrow box can both bind with opposite gradients: an infeasible QP.)
    slow = t_exp >= duration
    lam = np.where(slow, np.log(g0 / delta) / duration, lam)
    lo = np.log(lam * delta)  # T(λΔ) = (m - ℓ0)/(λΔ) >= duration where the straight ramp is not
    hi = np.log(lam * g0)  # T(λ g0) = t_exp <= duration where not slow
    hi = np.maximum(hi, lo)
    for _ in range(_RAMP_BISECTIONS):
        mid = 0.5 * (lo + hi)
        rho = np.exp(mid)
        length = g0 / rho - 1.0 / lam + np.log(rho / (lam * delta)) / lam
        too_long = length > duration
        lo = np.where(too_long, mid, lo)
        hi = np.where(too_long, hi, mid)
    straight_ok = ~slow & (straight <= lam * delta)
    rho = np.where(slow, lam * g0, np.where(straight_ok, straight, np.exp(hi)))
    return rho, lam


def ramp(
    ell0: Array, margin: Array, aim: Array, slope: Array, tail_rate: Array, t_init: Array,
    duration: Array, t: float,
) -> tuple[Array, Array]:
    """ℓ(t) and dℓ/dt of the ramp from ℓ0 at t_init to the margin m at t_init + ``duration``.

    dℓ/dt = min(ρ, λ (m̂ - ℓ)): ℓ first rises linearly with slope ρ, then approaches the
    nominal depth m̂ > m exponentially with rate λ, reaching m exactly at the end (ρ and λ from
    :func:`ramp_parameters`); afterwards ℓ is held at m. With λ <= κ a row whose h̃ is at least
    m̂ (where the nominal input is content) never binds in the exponential part, since
    dℓ/dt - κ (h̃ - ℓ) <= (λ - κ)(m̂ - ℓ) <= 0; the linear part keeps the speed asked for
    bounded by ρ, about the average speed the task needs.
    """
    g0 = aim - ell0
    bend = np.maximum(g0 - slope / tail_rate, 0.0) / slope  # end of the linear part
    elapsed = np.minimum(t - t_init, duration)
    linear = elapsed < bend
    gap = np.where(linear, g0 - slope * elapsed,
                   np.minimum(g0, slope / tail_rate) * np.exp(-tail_rate * np.maximum(elapsed - bend, 0.0)))
    rising = (t - t_init) < duration
    ell = np.where(rising, aim - gap, margin)
    ell_dot = np.where(rising, np.where(linear, slope, tail_rate * gap), 0.0)
    return ell, ell_dot


@dataclass(frozen=True, eq=False)
class Rows:
    """Barrier rows of one agent (or of a whole team, stacked): static data, one entry per row.

    Besides the pieces (``a, beta, w, c, s, eps2``) every row has its task's ``margin`` and
    schedule (``activation, target, release``), and how the row enters its agent's QP: the
    agent's ``sign`` in ẏ (+1 for x_i of an independent task and for agent j of e_ij =
    x_j - x_i, -1 for agent i) and its ``share`` of the condition (1 alone, 1/2 on an edge).
    ``task`` is the position of the row's task in ``tasks``; ``aim`` is the nominal depth m̂.
    """

    tasks: tuple[Task, ...]
    task: NDArray[np.intp]
    a: Array
    beta: Array
    w: Array
    c: Array
    s: Array
    eps2: Array
    margin: Array
    aim: Array
    activation: Array
    target: Array
    release: Array
    sign: Array
    share: Array

    @property
    def count(self) -> int:
        return int(self.beta.shape[0])

    def values(self, y: Array) -> tuple[Array, Array]:
        """h̃ of every row at its own argument ``y[r]`` (shape (R, n)) and its gradient."""
        return self.evaluate_pieces(self, y)

    @staticmethod
    def evaluate_pieces(p: Pieces | Rows, y: Array) -> tuple[Array, Array]:
        """h̃(y) and ∇h̃(y) of pieces in the row layout, row r at ``y[r]``."""
        d = y - p.c
        root = np.sqrt(np.einsum("rk,rk->r", d, d) + p.eps2)
        h = np.einsum("rk,rk->r", p.a, y) + p.beta + p.w * (p.s - root)
        grad = p.a - (p.w / root)[:, None] * d
        return h, grad

    def second_order(self, y: Array, v: Array) -> tuple[Array, Array, Array, Array]:
        """h̃, ∇h̃, ∇h̃·v and vᵀ∇²h̃ v of every row at its own ``y[r]``, ``v[r]``, sharing one
        evaluation of the ball terms (what the second-order rows need, per step)."""
        d = y - self.c
        root = np.sqrt(np.einsum("rk,rk->r", d, d) + self.eps2)
        h = np.einsum("rk,rk->r", self.a, y) + self.beta + self.w * (self.s - root)
        ratio = self.w / root
        grad = self.a - ratio[:, None] * d
        dv = np.einsum("rk,rk->r", d, v)
        slope = np.einsum("rk,rk->r", self.a, v) - ratio * dv
        quad = -ratio * (np.einsum("rk,rk->r", v, v) - dv * dv / (root * root))
        return h, grad, slope, quad

    def curvature(self, y: Array, v: Array) -> Array:
        """vᵀ∇²h̃(y) v of every row at its own ``y[r]`` and ``v[r]`` (only the ball term curves):
        for h̃ = a·y + β + w (s - sqrt(|y - c|² + ε²)) it is -w (|v|²/q - (d·v)²/q³), d = y - c,
        q = sqrt(|d|² + ε²)."""
        d = y - self.c
        root = np.sqrt(np.einsum("rk,rk->r", d, d) + self.eps2)
        return -self.w * (np.einsum("rk,rk->r", v, v) / root
                          - np.einsum("rk,rk->r", d, v) ** 2 / root**3)

    @staticmethod
    def concatenate(parts: Sequence[Rows]) -> Rows:
        """Stack the rows of several agents (task indices refer to the joined ``tasks``)."""
        tasks: list[Task] = []
        index: list[NDArray[np.intp]] = []
        for part in parts:
            index.append(part.task + len(tasks))
            tasks.extend(part.tasks)
        arrays = {
            f.name: np.concatenate([getattr(p, f.name) for p in parts])
            for f in fields(Rows) if f.name not in ("tasks", "task")
        }
        n = parts[0].a.shape[1] if parts else 1
        if not parts or sum(p.count for p in parts) == 0:
            arrays["a"] = np.zeros((0, n))
            arrays["c"] = np.zeros((0, n))
        return Rows(tasks=tuple(tasks), task=np.concatenate(index).astype(np.intp)
                    if index else np.zeros(0, np.intp), **arrays)


#: The nominal depth of a link barrier row, as a fraction of its ball's radius.
LINK_AIM_FRACTION: float = 0.02


def rows_for(tasks: Sequence[Task], signs: Sequence[float], psi_bar: Sequence[Task], gains: Gains,
             dim: int) -> Rows:
    """The barrier rows of ``tasks`` as seen by one agent, with its sign in each task's ẏ."""
    chunks: dict[str, list[Array]] = {k: [] for k in (
        "a", "beta", "w", "c", "s", "eps2", "margin", "aim", "activation", "target", "release", "sign",
        "share")}
    task_index: list[int] = []
    for k, (task, sign) in enumerate(zip(tasks, signs)):
        pieces = smooth_pieces(task.predicate, gains.ball_smoothing)
        sched = task_schedule(task, psi_bar)
        m = pieces.count
        chunks["a"].append(pieces.a)
        chunks["beta"].append(pieces.beta)
        chunks["w"].append(pieces.w)
        chunks["c"].append(pieces.c)
        chunks["s"].append(pieces.s)
        chunks["eps2"].append(pieces.eps2)
        if task.id.startswith(LINK_TASK_PREFIX):
            # A link barrier (docs/communication.md) is a constraint, not a goal: margin 0
            # (its ball is already (1 - LINK_BARRIER_MARGIN) R) and a nominal depth just above
            # it, so the nominal input pulls the two agents together only at the boundary.
            chunks["margin"].append(np.zeros(m))
            chunks["aim"].append(np.full(m, LINK_AIM_FRACTION * pieces.depth))
        else:
            chunks["margin"].append(np.full(m, task_margin(pieces, gains)))
            chunks["aim"].append(np.full(m, nominal_margin(pieces, gains)))
        chunks["activation"].append(np.full(m, sched.activation))
        chunks["target"].append(np.full(m, sched.target))
        chunks["release"].append(np.full(m, sched.release))
        chunks["sign"].append(np.full(m, float(sign)))
        chunks["share"].append(np.full(m, 0.5 if task.is_collaborative else 1.0))
        task_index.extend([k] * m)
    arrays = {}
    for name, parts in chunks.items():
        if parts:
            arrays[name] = np.ascontiguousarray(np.concatenate(parts), dtype=float)
        else:
            arrays[name] = np.zeros((0, dim)) if name in ("a", "c") else np.zeros(0)
    return Rows(tasks=tuple(tasks), task=np.asarray(task_index, dtype=np.intp), **arrays)
