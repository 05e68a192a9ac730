"""Agent dynamics with outputs: ẋ = f(x) + g(x) u (paper eq. 1), y = position, bounded inputs.

In the manner of python-control's input/output systems, every model keeps its *update*
function ẋ = f(x) + g(x) u apart from its *output* function y = c(x): the tasks of ψ constrain
positions, not states. A model says what the controller needs about the output:

* ``output(x)`` -- the controlled output y (n components, the scenario's ``dim``), its
  ``output_jacobian(x)`` ∂y/∂x and its ``relative_degree`` r: the first derivative y^(r) in
  which the input appears, written ``y^(r) = a(x) + B(x) u`` (``output_derivative``, the Lie
  derivatives L_f^r c and L_g L_f^(r-1) c);
* ``position(x)`` -- the robot's real position, on which the tasks are evaluated (for the
  unicycle it differs from the controlled output, see below);
* ``input_bounds(x)`` -- the input box, which may depend on the state (the double
  integrator's speed bound is a bound on its acceleration near the speed limit);
* ``step(x, u, dt)`` -- the state after ``dt`` with the input held (exact for all three models);
* ``plan_limits(μ)`` -- the speed v, the acceleration a (∞ when any speed profile can be
  followed) and whether the bound is round (2-norm) the plan may use for this model
  (:class:`stldecomp.plan.PlanMotion`: the plan asks for (1 - μ) of them, leaving μ for
  feedback); ``plan_reach(T)`` is how far such a plan moves the output in a time T from rest
  to rest, so that the plan is trackable by the model.

Models (all vectorised over agents: states (N, state_dim), inputs (N, input_dim)):

* :class:`SingleIntegrator` -- ẋ = u, ‖u‖∞ <= max_speed (the model of the paper's Sec. VI);
  y = x, relative degree 1, plan limits (v̄, ∞, per coordinate): reach (1 - μ) v̄ T.
* :class:`DoubleIntegrator` -- x = (p, v), ṗ = v, v̇ = u; ‖u‖∞ <= max_acceleration and
  ‖v‖∞ <= max_speed. y = p, relative degree 2 (ÿ = u). The speed bound is kept by an
  exponential barrier on each velocity component, which turns into a state-dependent input
  box u_k ∈ [-κ_v (v̄ + v_k), κ_v (v̄ - v_k)] ∩ [-ā, ā]; with κ_v·dt <= 1 the held input keeps
  |v_k| <= v̄ exactly (v_k' = v_k + u_k dt). Plan limits (v̄, a = min(ā, κ_v μ v̄), per
  coordinate): at the plan's speeds |v_k| <= (1 - μ) v̄ the speed barrier's box still allows
  κ_v (v̄ - |v_k|) >= a. Rest to rest on the plan's trapezoidal profile (accelerate, cruise,
  brake) at (1 - μ) of them: reach (1 - μ) a T²/4 for T <= 2 v̄/a, else (1 - μ) v̄ (T - v̄/a).
* :class:`Unicycle` -- x = (p, θ), ṗ = v (cos θ, sin θ), θ̇ = ω; |v| <= max_speed (reverse
  allowed), |ω| <= max_turn_rate. The position p has no well-defined relative degree in
  (v, ω) (the lateral direction is not actuated), so the controller drives the *look-ahead
  point* y = p + ℓ (cos θ, sin θ), ℓ = ``look_ahead`` > 0, for which ẏ = R(θ) diag(1, ℓ) (v, ω):
  relative degree 1 with an invertible B(θ). See "look-ahead and margins" below.

Look-ahead and margins (unicycle). The tasks are evaluated on the real position p, and
‖p - y‖ = ℓ at all times. Every predicate function of the fragment is 1-Lipschitz in the
2-norm once its rows are scaled to unit normals (Ball: r - ‖z - c‖; Box faces; scaled
half-spaces), so h(p) >= h(y) - ℓ for an independent task and h(e_ij) >= h(ẽ_ij) - 2ℓ for a
collaborative one (both endpoints move by ℓ). A run that keeps a task's barrier at margin m on
the look-ahead points therefore satisfies the task with robustness >= m - ℓ (resp. m - 2ℓ) on
the real positions: ℓ must be smaller than half the smallest task margin for the guarantee to
carry over, and the robustness reported in ``metrics.json`` is the one on the real positions.
A small ℓ costs lateral agility: the look-ahead point moves sideways at most ℓ·ω̄ until the
robot has turned (the plan does not model the turn: its tubes guard it). Default ℓ = 0.05
length units (``DEFAULT_LOOK_AHEAD``): 2ℓ = 0.1 is below the 0.3 × depth margins of the paper's
sub-tasks for boxes of side >= 0.67 and the turning time at ω̄ = 4 rad/s is under 0.4 s.

Plan limits of the unicycle: (v̄, v̄/τ, round): the look-ahead point moves at up to v̄ in the
2-norm along the heading, so the plan bounds its speed in the 2-norm, (1 - μ) v̄ (a second-order
cone in the plan's program), on the rest-to-rest profile with acceleration
min(v̄/τ, 2Kℓ/t_q²) (:data:`UNICYCLE_PLAN_RISE` τ = 1 s, :data:`UNICYCLE_LAG_LOOK_AHEADS` K = 8,
t_q = π/(2ω̄) a quarter turn). Headings are not in the plan: at a plan corner the robot
turns (at most π/2, it may reverse, in π/(2ω̄)) while its look-ahead point falls behind; the
slow start of the profile keeps that lag small, the witness controller's plan tubes guard the
tasks, and the realised tracking error ε is reported (it exceeds δ/2 on the paper's example).

Examples
--------
>>> import numpy as np
>>> model = SingleIntegrator(dim=2, max_speed=1.0)
>>> model.step(np.zeros((1, 2)), np.array([[1.0, -1.0]]), 0.5).tolist()
[[0.5, -0.5]]
>>> model.input_bounds()[1].tolist()
[1.0, 1.0]
>>> di = DoubleIntegrator(dim=2, max_speed=2.0, max_acceleration=1.0)
>>> di.step(np.zeros((1, 4)), np.array([[1.0, 0.0]]), 2.0).tolist()  # p = a t²/2, v = a t
[[2.0, 0.0, 2.0, 0.0]]
>>> di.plan_limits(0.1)           # a = min(ā, κ_v μ v̄) = min(1, 10 · 0.1 · 2)
(2.0, 1.0, False)
>>> round(di.plan_reach(1.0), 9), round(di.plan_reach(10.0), 9)   # 0.9 a T²/4; 0.9 v̄ (T - v̄/a)
(0.225, 14.4)
>>> uni = Unicycle(max_speed=1.0, max_turn_rate=2.0, look_ahead=0.5)
>>> uni.output(np.array([[0.0, 0.0, np.pi / 2]])).round(12).tolist()
[[0.0, 0.5]]
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from ..scenario import DEFAULT_MAX_SPEED, DynamicsSpec, Scenario

__all__ = [
    "DEFAULT_LOOK_AHEAD",
    "DEFAULT_MAX_ACCELERATION",
    "DEFAULT_MAX_SPEED",
    "DEFAULT_MAX_TURN_RATE",
    "MIN_PLAN_REACH",
    "MODELS",
    "SPEED_BARRIER_GAIN",
    "UNICYCLE_LAG_LOOK_AHEADS",
    "UNICYCLE_PLAN_RISE",
    "AgentDynamics",
    "ControlAffine",
    "DoubleIntegrator",
    "DynamicsSpec",
    "SingleIntegrator",
    "StateOutput",
    "TeamDynamics",
    "Unicycle",
    "as_team",
    "build_model",
    "check_plan_reach",
    "initial_team_state",
    "rk4_step",
    "team_dynamics",
]

Array = NDArray[np.float64]

#: Acceleration bound ā [length/s²] of a double integrator that sets none: the default speed
#: is reached in 2 s, and the paper's 40-unit moves in 10 s stay feasible with room
#: (plan reach in 10 s: 0.9 v̄ (10 - v̄/ā) = 72 at v̄ = 10).
DEFAULT_MAX_ACCELERATION: float = 5.0

#: Turn-rate bound ω̄ [rad/s] of a unicycle that sets none (a small ground robot).
DEFAULT_MAX_TURN_RATE: float = 4.0

#: Look-ahead distance ℓ [length] of a unicycle that sets none (see the module docstring).
DEFAULT_LOOK_AHEAD: float = 0.05

#: κ_v [1/s] of the double integrator's speed barrier v̄ - |v_k| >= 0 (as an input box). The
#: simulation's step must satisfy κ_v·dt <= 1 for the speed bound to hold exactly: 1/κ_v = 0.1 s
#: is twice the default step, and 10 /s lets the agent brake from v̄ within a few steps.
SPEED_BARRIER_GAIN: float = 10.0

#: μ of the plan (:data:`stldecomp.plan.PLAN_SPEED_MARGIN`, the same number; here to avoid an
#: import cycle): the room the plan leaves for feedback, in speed and in acceleration.
PLAN_MARGIN: float = 0.1

#: τ [s] of a unicycle's plan: its plan accelerates at v̄/τ (rest to rest, the double
#: integrator's profile), so that at a corner of the plan the robot has time to turn while its
#: look-ahead point (sideways at only ℓω̄) follows. Measured on the paper's example: tracking
#: error 1.34 at constant speed, 0.58 with τ = 1 s (δ = 1); the martian mission 0.153 -> 0.142.
UNICYCLE_PLAN_RISE: float = 1.0

#: K of a unicycle's plan acceleration a = min(v̄/τ, 2Kℓ/t_q²), t_q = π/(2ω̄) the time of a
#: quarter turn: while the robot turns at the start of a link (the plan is at rest at its knots,
#: the robot may be heading across the new link) the plan point moves ½ a t_q² <= Kℓ ahead,
#: about 5 times the ℓπ/2 the look-ahead point itself moves sideways meanwhile. The lag was
#: the unicycles' tracking error: with v̄ = 10, ω̄ = 4 and v̄/τ = 10 m/s² the plan point is
#: ½·10·0.39² = 0.77 ahead after a quarter turn. Measured (K = 8: a = 5.2 m/s² at the default
#: ℓ = 0.05, ω̄ = 4): ε 0.58 -> 0.36 on the paper's example, 0.61 / 0.67 / 0.55 -> 0.42 / 0.43 /
#: 0.36 on generated 100-agent seeds 1-3, which all satisfy ψ with a safety radius (seed 2
#: had failed: ρ(ψ) -0.298 -> 0.139); the martian mission (v̄ = 1.8) is unchanged. K = 4
#: (a = 2.6) makes seeds 1 and 3 infeasible (the links' reach is too short).
UNICYCLE_LAG_LOOK_AHEADS: float = 8.0


@runtime_checkable
class ControlAffine(Protocol):
    """ẋ = f(x) + g(x) u with u in the box [lower, upper] (eq. 1), vectorised over agents.

    ``f`` maps states (N, n) to drifts (N, n); ``g`` maps states (N, n) to input matrices
    (N, n, m); ``step`` advances states (N, n) by ``dt`` with inputs (N, m) held constant.
    """

    @property
    def dim(self) -> int:
        """The state dimension n."""
        ...

    @property
    def input_dim(self) -> int:
        """The input dimension m."""
        ...

    def f(self, x: Array) -> Array: ...

    def g(self, x: Array) -> Array: ...

    def input_bounds(self) -> tuple[Array, Array]:
        """The lower and upper input bounds, each of shape (m,)."""
        ...

    def step(self, x: Array, u: Array, dt: float) -> Array: ...


@runtime_checkable
class AgentDynamics(Protocol):
    """An agent model with an output: update ẋ = f + g u, output y, its Jacobian and degree.

    ``dim`` is the output (position) dimension n of the scenario, ``state_dim`` that of x.
    ``state_names`` names the state components after the position (``("v0", "v1")``,
    ``("theta",)``), as they appear in ``trajectory.csv``.
    """

    model: ClassVar[str]

    @property
    def dim(self) -> int: ...

    @property
    def max_speed(self) -> float: ...

    @property
    def state_dim(self) -> int: ...

    @property
    def input_dim(self) -> int: ...

    @property
    def relative_degree(self) -> int: ...

    @property
    def state_names(self) -> tuple[str, ...]: ...

    def f(self, x: Array) -> Array: ...

    def g(self, x: Array) -> Array: ...

    def update(self, x: Array, u: Array) -> Array: ...

    def output(self, x: Array) -> Array: ...

    def output_jacobian(self, x: Array) -> Array: ...

    def output_velocity(self, x: Array) -> Array: ...

    def output_derivative(self, x: Array) -> tuple[Array, Array]: ...

    def position(self, x: Array) -> Array: ...

    def input_bounds(self, x: Array | None = None) -> tuple[Array, Array]: ...

    def step(self, x: Array, u: Array, dt: float) -> Array: ...

    def initial_state(self, position: Sequence[float], velocity: Sequence[float] | None = None,
                      heading: float | None = None) -> Array: ...

    def plan_limits(self, speed_margin: float = PLAN_MARGIN) -> tuple[float, float, bool]: ...

    def plan_reach(self, duration: float, speed_margin: float = PLAN_MARGIN) -> float: ...

    def plan_limited_by(self, duration: float, speed_margin: float = PLAN_MARGIN) -> tuple[str, ...]: ...

    def max_step(self) -> float: ...

    def parameters(self) -> dict[str, float]: ...


def rk4_step(model: ControlAffine, x: Array, u: Array, dt: float) -> Array:
    """One classical Runge-Kutta step of ẋ = f(x) + g(x) u with u held constant."""

    def rhs(z: Array) -> Array:
        return model.f(z) + np.einsum("inm,im->in", model.g(z), u)

    k1 = rhs(x)
    k2 = rhs(x + 0.5 * dt * k1)
    k3 = rhs(x + 0.5 * dt * k2)
    k4 = rhs(x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value:g}")
    return value


def _check_dim(dim: int) -> None:
    if not isinstance(dim, int) or isinstance(dim, bool) or dim < 1:
        raise ValueError(f"dim must be a positive integer, got {dim!r}")


class _Model:
    """Shared behaviour: update from f and g, and the parameters as a mapping."""

    model: ClassVar[str]

    def update(self, x: Array, u: Array) -> Array:
        """ẋ = f(x) + g(x) u (python-control's update function)."""
        x = np.asarray(x, dtype=float)
        return self.f(x) + np.einsum("inm,im->in", self.g(x), np.asarray(u, dtype=float))  # type: ignore[attr-defined,no-any-return]

    def plan_reach(self, duration: float, speed_margin: float = PLAN_MARGIN) -> float:
        """How far the plan moves this model in a time T from rest to rest (per coordinate, or
        in the 2-norm for a model with a round bound): (1 - μ) min(v (1 - f) T, a f (1 - f) T²)
        with the fraction f = min(1/2, v/(a T)) of the trapezoidal profile that suits it
        best (f = 0 without an acceleration bound); :func:`stldecomp.plan.PlanMotion`."""
        T = max(float(duration), 0.0)
        v, a, _ = self.plan_limits(speed_margin)  # type: ignore[attr-defined]
        if not math.isfinite(a):
            return (1.0 - speed_margin) * v * T
        if not a > 0:  # an acceleration that underflows: the plan cannot start
            return 0.0
        f = min(0.5, v / (a * T)) if T > 0 else 0.5
        return (1.0 - speed_margin) * min(v * (1.0 - f) * T, a * f * (1.0 - f) * T * T)

    def plan_limited_by(self, duration: float, speed_margin: float = PLAN_MARGIN) -> tuple[str, ...]:
        """The parameters that bound :meth:`plan_reach` over ``duration``: ``max_speed``, or,
        when the plan's profile does not reach its cruise speed (v >= a T / 2), the ones that
        set its acceleration (:meth:`accel_parameters`)."""
        v, a, _ = self.plan_limits(speed_margin)  # type: ignore[attr-defined]
        if math.isfinite(a) and not v < 0.5 * a * max(float(duration), 0.0):
            return self.accel_parameters(speed_margin)
        return ("max_speed",)

    def accel_parameters(self, speed_margin: float = PLAN_MARGIN) -> tuple[str, ...]:
        """The parameters that set the plan's acceleration (``plan_limits``)."""
        return ("max_speed",)

    def parameters(self) -> dict[str, float]:
        """The model's parameters (everything but ``dim``), as written in a scenario file."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "dim"}  # type: ignore[arg-type]


class _PositionState(_Model):
    """Models whose state is the position and y = x (relative degree 1): what they share."""

    dim: int
    max_speed: float

    @property
    def state_dim(self) -> int:
        return self.dim

    @property
    def relative_degree(self) -> int:
        return 1

    @property
    def state_names(self) -> tuple[str, ...]:
        return ()

    def output(self, x: Array) -> Array:
        return np.asarray(x, dtype=float)

    def position(self, x: Array) -> Array:
        return np.asarray(x, dtype=float)

    def output_jacobian(self, x: Array) -> Array:
        x = np.asarray(x, dtype=float)
        return np.broadcast_to(np.eye(self.dim), (*x.shape[:-1], self.dim, self.dim))

    def output_velocity(self, x: Array) -> Array:
        """ẏ is set by the input (relative degree 1): no velocity in the state, zeros."""
        return np.zeros_like(np.asarray(x, dtype=float))

    def initial_state(self, position: Sequence[float], velocity: Sequence[float] | None = None,
                      heading: float | None = None) -> Array:
        return np.asarray(position, dtype=float)

    def plan_limits(self, speed_margin: float = PLAN_MARGIN) -> tuple[float, float, bool]:
        """(v̄, ∞, per coordinate): any speed profile within the ∞-norm input box is followed."""
        return self.max_speed, math.inf, False

    def max_step(self) -> float:
        """The largest integration step the model's own guarantees need (none: ∞)."""
        return math.inf


# --------------------------------------------------------------------------- single integrator
@dataclass(frozen=True)
class SingleIntegrator(_PositionState):
    """ẋ_i = u_i in R^n with ||u_i||_inf <= max_speed (the model of the paper's Sec. VI)."""

    model: ClassVar[str] = "single-integrator"
    dim: int
    max_speed: float = DEFAULT_MAX_SPEED

    def __post_init__(self) -> None:
        _check_dim(self.dim)
        object.__setattr__(self, "max_speed", _positive("max_speed", self.max_speed))

    @property
    def input_dim(self) -> int:
        return self.dim

    def f(self, x: Array) -> Array:
        return np.zeros_like(np.asarray(x, dtype=float))

    def g(self, x: Array) -> Array:
        x = np.asarray(x, dtype=float)
        return np.broadcast_to(np.eye(self.dim), (*x.shape[:-1], self.dim, self.dim))

    def output_derivative(self, x: Array) -> tuple[Array, Array]:
        """ẏ = a + B u with a = 0, B = I."""
        return self.f(x), self.g(x)

    def input_bounds(self, x: Array | None = None) -> tuple[Array, Array]:
        """The box [-v̄, v̄]^n, of shape (n,), or (N, n) when states ``x`` are given."""
        bound = np.full(self.dim, self.max_speed)
        if x is None:
            return -bound, bound
        shape = (np.asarray(x).shape[0], self.dim)
        return np.broadcast_to(-bound, shape), np.broadcast_to(bound, shape)

    def step(self, x: Array, u: Array, dt: float) -> Array:
        """x + dt·u: exact for an input held over the step."""
        return np.asarray(x, dtype=float) + dt * np.asarray(u, dtype=float)


# --------------------------------------------------------------------------- double integrator
@dataclass(frozen=True)
class DoubleIntegrator(_Model):
    """ṗ = v, v̇ = u in R^n; ||u||∞ <= max_acceleration, ||v||∞ <= max_speed (a quadrotor's
    position loop). State x = (p, v), output y = p of relative degree 2."""

    model: ClassVar[str] = "double-integrator"
    dim: int
    max_speed: float = DEFAULT_MAX_SPEED
    max_acceleration: float = DEFAULT_MAX_ACCELERATION

    def __post_init__(self) -> None:
        _check_dim(self.dim)
        object.__setattr__(self, "max_speed", _positive("max_speed", self.max_speed))
        object.__setattr__(self, "max_acceleration",
                           _positive("max_acceleration", self.max_acceleration))

    @property
    def state_dim(self) -> int:
        return 2 * self.dim

    @property
    def input_dim(self) -> int:
        return self.dim

    @property
    def relative_degree(self) -> int:
        return 2

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(f"v{k}" for k in range(self.dim))

    def f(self, x: Array) -> Array:
        x = np.asarray(x, dtype=float)
        out = np.zeros_like(x)
        out[..., : self.dim] = x[..., self.dim:]
        return out

    def g(self, x: Array) -> Array:
        x = np.asarray(x, dtype=float)
        g = np.zeros((2 * self.dim, self.dim))
        g[self.dim:] = np.eye(self.dim)
        return np.broadcast_to(g, (*x.shape[:-1], 2 * self.dim, self.dim))

    def output(self, x: Array) -> Array:
        return np.asarray(x, dtype=float)[..., : self.dim]

    position = output

    def output_jacobian(self, x: Array) -> Array:
        x = np.asarray(x, dtype=float)
        c = np.zeros((self.dim, 2 * self.dim))
        c[:, : self.dim] = np.eye(self.dim)
        return np.broadcast_to(c, (*x.shape[:-1], self.dim, 2 * self.dim))

    def output_velocity(self, x: Array) -> Array:
        """ẏ = v."""
        return np.asarray(x, dtype=float)[..., self.dim:]

    def output_derivative(self, x: Array) -> tuple[Array, Array]:
        """ÿ = a + B u with a = 0, B = I (relative degree 2)."""
        x = np.asarray(x, dtype=float)
        shape = (*x.shape[:-1], self.dim)
        return np.zeros(shape), np.broadcast_to(np.eye(self.dim), (*shape, self.dim))

    def input_bounds(self, x: Array | None = None) -> tuple[Array, Array]:
        """The acceleration box, tightened by the speed barrier when states are given.

        Without ``x``: [-ā, ā]^n. With states (N, 2n): u_k in
        [max(-ā, -κ_v (v̄ + v_k)), min(ā, κ_v (v̄ - v_k))] (:data:`SPEED_BARRIER_GAIN`), never
        empty while |v_k| <= v̄.
        """
        bound = np.full(self.dim, self.max_acceleration)
        if x is None:
            return -bound, bound
        v = np.asarray(x, dtype=float)[..., self.dim:]
        k = SPEED_BARRIER_GAIN
        upper = np.minimum(bound, k * (self.max_speed - v))
        lower = np.maximum(-bound, -k * (self.max_speed + v))
        # Round-off may leave |v_k| a hair above v̄: keep the box non-empty (brake at 0).
        return np.minimum(lower, 0.0), np.maximum(upper, 0.0)

    def step(self, x: Array, u: Array, dt: float) -> Array:
        """Exact for an input held over the step: p + v dt + u dt²/2, v + u dt."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        n = self.dim
        out = np.empty_like(x)
        out[..., :n] = x[..., :n] + dt * x[..., n:] + (0.5 * dt * dt) * u
        out[..., n:] = x[..., n:] + dt * u
        return out

    def initial_state(self, position: Sequence[float], velocity: Sequence[float] | None = None,
                      heading: float | None = None) -> Array:
        v = np.zeros(self.dim) if velocity is None else np.asarray(velocity, dtype=float)
        return np.concatenate([np.asarray(position, dtype=float), v])

    def plan_limits(self, speed_margin: float = PLAN_MARGIN) -> tuple[float, float, bool]:
        """(v̄, a, per coordinate) with a = min(ā, κ_v μ v̄): at the plan's speeds (at most
        (1 - μ) v̄) the speed barrier's box still allows an acceleration κ_v (v̄ - |v_k|) >= a,
        so the plan's rest-to-rest profile at (1 - μ) a leaves μ a and μ v̄ for feedback."""
        if not speed_margin > 0:
            raise ValueError("a double integrator's plan needs a speed margin μ > 0")
        return (self.max_speed,
                min(self.max_acceleration, SPEED_BARRIER_GAIN * speed_margin * self.max_speed), False)

    def accel_parameters(self, speed_margin: float = PLAN_MARGIN) -> tuple[str, ...]:
        """ā, or v̄ when κ_v μ v̄ is the smaller (:meth:`plan_limits`)."""
        if self.max_acceleration <= SPEED_BARRIER_GAIN * speed_margin * self.max_speed:
            return ("max_acceleration",)
        return ("max_speed",)

    def max_step(self) -> float:
        """κ_v·dt <= 1 keeps the speed bound exactly (:data:`SPEED_BARRIER_GAIN`)."""
        return 1.0 / SPEED_BARRIER_GAIN


# ------------------------------------------------------------------------------------ unicycle
@dataclass(frozen=True)
class Unicycle(_Model):
    """ṗ = v (cos θ, sin θ), θ̇ = ω in the plane; |v| <= max_speed, |ω| <= max_turn_rate.

    Controlled through the look-ahead point y = p + ℓ (cos θ, sin θ) (module docstring).
    """

    model: ClassVar[str] = "unicycle"
    dim: int = 2
    max_speed: float = DEFAULT_MAX_SPEED
    max_turn_rate: float = DEFAULT_MAX_TURN_RATE
    look_ahead: float = DEFAULT_LOOK_AHEAD

    def __post_init__(self) -> None:
        if self.dim != 2:
            raise ValueError(f"a unicycle moves in the plane (dim 2), got dim {self.dim!r}")
        for name in ("max_speed", "max_turn_rate", "look_ahead"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))

    @property
    def state_dim(self) -> int:
        return 3

    @property
    def input_dim(self) -> int:
        return 2

    @property
    def relative_degree(self) -> int:
        return 1

    @property
    def state_names(self) -> tuple[str, ...]:
        return ("theta",)

    def f(self, x: Array) -> Array:
        return np.zeros_like(np.asarray(x, dtype=float))

    def g(self, x: Array) -> Array:
        x = np.asarray(x, dtype=float)
        th = x[..., 2]
        g = np.zeros((*x.shape[:-1], 3, 2))
        g[..., 0, 0] = np.cos(th)
        g[..., 1, 0] = np.sin(th)
        g[..., 2, 1] = 1.0
        return g

    def output(self, x: Array) -> Array:
        """The look-ahead point p + ℓ (cos θ, sin θ)."""
        x = np.asarray(x, dtype=float)
        th = x[..., 2]
        return x[..., :2] + self.look_ahead * np.stack([np.cos(th), np.sin(th)], axis=-1)

    def position(self, x: Array) -> Array:
        return np.asarray(x, dtype=float)[..., :2]

    def output_jacobian(self, x: Array) -> Array:
        x = np.asarray(x, dtype=float)
        th = x[..., 2]
        c = np.zeros((*x.shape[:-1], 2, 3))
        c[..., 0, 0] = c[..., 1, 1] = 1.0
        c[..., 0, 2] = -self.look_ahead * np.sin(th)
        c[..., 1, 2] = self.look_ahead * np.cos(th)
        return c

    def output_velocity(self, x: Array) -> Array:
        """Relative degree 1: ẏ is set by the input; no output velocity in the state."""
        return np.zeros(np.asarray(x).shape[:-1] + (2,))

    def output_derivative(self, x: Array) -> tuple[Array, Array]:
        """ẏ = B(θ) u with B = R(θ) diag(1, ℓ) (invertible for ℓ > 0), a = 0."""
        x = np.asarray(x, dtype=float)
        th = x[..., 2]
        c, s = np.cos(th), np.sin(th)
        B = np.empty((*x.shape[:-1], 2, 2))
        B[..., 0, 0], B[..., 0, 1] = c, -self.look_ahead * s
        B[..., 1, 0], B[..., 1, 1] = s, self.look_ahead * c
        return np.zeros((*x.shape[:-1], 2)), B

    def input_bounds(self, x: Array | None = None) -> tuple[Array, Array]:
        bound = np.array([self.max_speed, self.max_turn_rate])
        if x is None:
            return -bound, bound
        shape = (np.asarray(x).shape[0], 2)
        return np.broadcast_to(-bound, shape), np.broadcast_to(bound, shape)

    def step(self, x: Array, u: Array, dt: float) -> Array:
        """Exact for (v, ω) held: an arc of radius v/ω (a straight line for ω = 0)."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        th, v, w = x[..., 2], u[..., 0], u[..., 1]
        half = 0.5 * w * dt
        # Chord of the arc: length v dt sinc(ωdt/2), direction θ + ωdt/2 (exact, also ω -> 0).
        chord = v * dt * np.sinc(half / np.pi)
        mid = th + half
        out = np.empty_like(x)
        out[..., 0] = x[..., 0] + chord * np.cos(mid)
        out[..., 1] = x[..., 1] + chord * np.sin(mid)
        out[..., 2] = th + w * dt
        return out

    def initial_state(self, position: Sequence[float], velocity: Sequence[float] | None = None,
                      heading: float | None = None) -> Array:
        return np.array([*np.asarray(position, dtype=float), 0.0 if heading is None else heading])

    def plan_limits(self, speed_margin: float = PLAN_MARGIN) -> tuple[float, float, bool]:
        """(v̄, a, round): the look-ahead point moves at up to v̄ in the 2-norm along the
        heading; the plan bounds its speed in the 2-norm and starts and ends every link at rest
        with acceleration a = min(v̄/τ, 2Kℓ/t_q²) (:data:`UNICYCLE_PLAN_RISE` τ,
        :data:`UNICYCLE_LAG_LOOK_AHEADS` K, t_q = π/(2ω̄)), which gives the robot time to turn
        at the plan's corners: the plan point moves at most Kℓ ahead during a quarter turn
        (headings are not in the plan; the plan tubes guard the rest)."""
        return self.max_speed, min(self.max_speed / UNICYCLE_PLAN_RISE, self._turn_accel()), True

    def _turn_accel(self) -> float:
        """2Kℓ/t_q² with t_q = π/(2ω̄), written as 2Kℓ (2ω̄/π)², a product (a tiny ω̄ underflows
        to 0 and a huge one overflows to ∞ instead of raising OverflowError)."""
        rate = 2.0 * self.max_turn_rate / math.pi
        return 2.0 * UNICYCLE_LAG_LOOK_AHEADS * self.look_ahead * rate * rate

    def accel_parameters(self, speed_margin: float = PLAN_MARGIN) -> tuple[str, ...]:
        """ω̄ and ℓ (the quarter-turn term), or v̄ when v̄/τ is the smaller (:meth:`plan_limits`)."""
        if self._turn_accel() <= self.max_speed / UNICYCLE_PLAN_RISE:
            return ("max_turn_rate", "look_ahead")
        return ("max_speed",)

    def max_step(self) -> float:
        return math.inf


#: The model names of a scenario file's ``dynamics: {model: ...}`` and their classes.
MODELS: Mapping[str, type[SingleIntegrator | DoubleIntegrator | Unicycle]] = {
    cls.model: cls for cls in (SingleIntegrator, DoubleIntegrator, Unicycle)
}


def model_parameter_names(model: str) -> tuple[str, ...]:
    """The parameter keys a model accepts (its dataclass fields but ``dim``)."""
    return tuple(f.name for f in fields(MODELS[model]) if f.name != "dim")


#: The model parameters that are lengths (or lengths per time): rescaled with the scenario's
#: lengths (:func:`scaled_spec`, the decomposition's unit).
LENGTH_PARAMETERS: tuple[str, ...] = ("max_speed", "max_acceleration", "look_ahead")


def scaled_spec(spec: DynamicsSpec | None, f: float) -> DynamicsSpec | None:
    """The spec with its length parameters times ``f`` (turn rates are not lengths)."""
    if spec is None:
        return None
    return DynamicsSpec(spec.model, tuple((k, v * f if k in LENGTH_PARAMETERS else v)
                                          for k, v in spec.parameters))


def build_model(spec: DynamicsSpec | None, dim: int, max_speed: float | None = None) -> AgentDynamics:
    """The model a spec names, in dimension ``dim``; None is a single integrator.

    ``max_speed`` (the scenario's) applies when the spec sets none. Raises ``ValueError``
    naming the model or the parameter that is wrong.
    """
    speed = {} if max_speed is None else {"max_speed": float(max_speed)}
    if spec is None:
        return SingleIntegrator(dim, **speed)
    if spec.model not in MODELS:
        raise ValueError(f"unknown model {spec.model!r}; expected one of: {', '.join(MODELS)}")
    allowed = model_parameter_names(spec.model)
    params = dict(spec.parameters)
    for key in params:
        if key not in allowed:
            raise ValueError(f"unknown parameter {key!r} of model {spec.model}; expected one of: "
                             f"{', '.join(allowed)}")
    return MODELS[spec.model](dim, **{**speed, **params})  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------- the team
class TeamDynamics:
    """The models of all agents, as one vectorised system on a padded state array.

    Agents are grouped by model; the team state is an array (N, S) with S the largest state
    dimension (unused trailing columns stay 0) and the team input (N, M) likewise. Every
    method applies each group's model to its own rows. Groups of different relative degrees
    (double integrators with single integrators or unicycles) make a ``mixed`` team: every row
    between two agents of different degrees is written by the agent of degree 1, for the whole
    condition (``docs/dynamics.md``).
    """

    def __init__(self, models: Sequence[AgentDynamics]) -> None:
        if not models:
            raise ValueError("a team needs at least one agent")
        self.models = tuple(models)
        self.dim = models[0].dim
        if any(m.dim != self.dim for m in models):
            raise ValueError("all agents' positions must have the same dimension")
        #: Every agent's relative degree; a team mixing degrees 1 and 2 is ``mixed``.
        self.degrees = np.asarray([m.relative_degree for m in models], dtype=np.intp)
        self.mixed = len(set(self.degrees.tolist())) > 1
        self.relative_degree = int(self.degrees.max())
        groups: dict[AgentDynamics, list[int]] = {}
        for k, m in enumerate(models):
            groups.setdefault(m, []).append(k)
        self.groups = tuple((m, np.asarray(idx, dtype=np.intp)) for m, idx in groups.items())
        self.state_dim = max(m.state_dim for m in models)
        self.input_dim = max(m.input_dim for m in models)
        self.uniform = len(self.groups) == 1
        lo = np.zeros((len(models), self.input_dim))
        hi = np.zeros((len(models), self.input_dim))
        for m, idx in self.groups:
            lower, upper = m.input_bounds()
            lo[idx, : m.input_dim] = lower
            hi[idx, : m.input_dim] = upper
        self._lo, self._hi = lo, hi
        self._stateful_bounds = any(isinstance(m, DoubleIntegrator) for m in models)

    def __len__(self) -> int:
        return len(self.models)

    @property
    def max_speed(self) -> float:
        return max(m.max_speed for m in self.models)

    def _apply(self, method: str, x: Array, width: int, *extra: Array) -> Array:
        x = np.asarray(x, dtype=float)
        if self.uniform:
            m = self.models[0]
            return getattr(m, method)(x[:, : m.state_dim], *extra)  # type: ignore[no-any-return]
        out = np.zeros((x.shape[0], width))
        for m, idx in self.groups:
            value = getattr(m, method)(x[idx, : m.state_dim], *(e[idx] for e in extra))
            out[idx, : value.shape[1]] = value
        return out

    def output(self, x: Array) -> Array:
        """The controlled outputs y (N, n)."""
        return self._apply("output", x, self.dim)

    def position(self, x: Array) -> Array:
        """The real positions (N, n), on which tasks are evaluated."""
        return self._apply("position", x, self.dim)

    def output_velocity(self, x: Array) -> Array:
        """ẏ (N, n) for relative degree 2 (zeros for relative degree 1)."""
        return self._apply("output_velocity", x, self.dim)

    def output_derivative(self, x: Array) -> tuple[Array, Array]:
        """y^(r) = a + B u: a (N, n) and B (N, n, M) (zero columns for padded inputs)."""
        x = np.asarray(x, dtype=float)
        if self.uniform:
            m = self.models[0]
            return m.output_derivative(x[:, : m.state_dim])
        a = np.zeros((x.shape[0], self.dim))
        B = np.zeros((x.shape[0], self.dim, self.input_dim))
        for m, idx in self.groups:
            a_g, B_g = m.output_derivative(x[idx, : m.state_dim])
            a[idx], B[idx, :, : m.input_dim] = a_g, B_g
        return a, B

    def input_bounds(self, x: Array | None = None) -> tuple[Array, Array]:
        """Input boxes (N, M); state-dependent for double integrators."""
        if x is None or not self._stateful_bounds:
            return self._lo, self._hi
        lo, hi = self._lo.copy(), self._hi.copy()
        x = np.asarray(x, dtype=float)
        for m, idx in self.groups:
            if isinstance(m, DoubleIntegrator):
                lo[idx, : m.input_dim], hi[idx, : m.input_dim] = m.input_bounds(x[idx, : m.state_dim])
        return lo, hi

    def step(self, x: Array, u: Array, dt: float) -> Array:
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if self.uniform:
            m = self.models[0]
            return m.step(x[:, : m.state_dim], u[:, : m.input_dim], dt)
        out = np.zeros_like(x)
        for m, idx in self.groups:
            out[idx, : m.state_dim] = m.step(x[idx, : m.state_dim], u[idx, : m.input_dim], dt)
        return out

    def initial_state(self, positions: Sequence[Sequence[float]],
                      velocities: Sequence[Sequence[float] | None] | None = None,
                      headings: Sequence[float | None] | None = None) -> Array:
        """The team's initial state (N, S) from positions and optional velocities/headings."""
        x = np.zeros((len(self.models), self.state_dim))
        for k, m in enumerate(self.models):
            v = velocities[k] if velocities is not None else None
            th = headings[k] if headings is not None else None
            x[k, : m.state_dim] = m.initial_state(positions[k], v, th)
        return x

    def max_step(self) -> float:
        return min(m.max_step() for m in self.models)

    def state_columns(self) -> tuple[tuple[str, ...], ...]:
        """Per agent, the names of its state columns beyond the position (``v0``, ``theta``)."""
        return tuple(m.state_names for m in self.models)


# ------------------------------------------------------------------- plain ControlAffine models
class StateOutput(_PositionState):
    """A plain :class:`ControlAffine` model (f, g, box, step) with y = x: relative degree 1,
    ẏ = f(x) + g(x) u. Lets any user model of eq. 1 whose state is the position be simulated."""

    model: ClassVar[str] = "state-output"

    def __init__(self, inner: ControlAffine) -> None:
        self.inner = inner
        self.dim = int(inner.dim)
        self.max_speed = float(np.max(np.abs(np.asarray(inner.input_bounds()[1], dtype=float))))

    @property
    def input_dim(self) -> int:
        return int(self.inner.input_dim)

    def f(self, x: Array) -> Array:
        return np.asarray(self.inner.f(x), dtype=float)

    def g(self, x: Array) -> Array:
        return np.asarray(self.inner.g(x), dtype=float)

    def output_derivative(self, x: Array) -> tuple[Array, Array]:
        return self.f(x), self.g(x)

    def input_bounds(self, x: Array | None = None) -> tuple[Array, Array]:
        lo, hi = (np.asarray(v, dtype=float) for v in self.inner.input_bounds())
        if x is None:
            return lo, hi
        shape = (np.asarray(x).shape[0], lo.shape[0])
        return np.broadcast_to(lo, shape), np.broadcast_to(hi, shape)

    def step(self, x: Array, u: Array, dt: float) -> Array:
        return np.asarray(self.inner.step(x, u, dt), dtype=float)

    def parameters(self) -> dict[str, float]:
        return {}


#: The least distance the plan of an agent's model must be able to move it over the horizon T
#: of ψ (:meth:`plan_reach`), relative to the scenario's size (the largest magnitude of an
#: initial coordinate, :func:`plan_reach_floor`). The plan's programs are solved to about 1e-8
#: of the numbers involved and their answers are checked exactly against the reach: a model
#: that can move less (a speed, acceleration, turn rate or look-ahead near zero) had every
#: plan refused, which ``check`` and ``decompose`` reported far downstream as "satisfiable
#: only with zero robustness: some sets merely touch (degenerate)" (a turn rate of 1e-300
#: overflowed). 1e-6 leaves a factor of about 100 to the solver's precision; such a model is
#: refused where it is read, naming the parameter (docs/dynamics.md).
MIN_PLAN_REACH: float = 1e-6


def plan_reach_floor(scenario: Scenario) -> float:
    """:data:`MIN_PLAN_REACH` times the scenario's size (its largest initial coordinate, in
    magnitude): 0 when every agent starts at the origin (nothing to compare with)."""
    size = max((abs(c) for x in scenario.agents.values() for c in x), default=0.0)
    return MIN_PLAN_REACH * size


def check_plan_reach(scenario: Scenario, models: Sequence[tuple[str, AgentDynamics]] | None = None) -> None:
    """Refuse a model whose plan cannot move its agents by :func:`plan_reach_floor` over the
    horizon of ψ: a :class:`~stldecomp.errors.ScenarioError` naming the parameter that limits
    it (``dynamics.max_turn_rate``, ``agents.<id>.dynamics.max_speed``; the top-level
    ``max_speed`` when the model takes it from there).

    ``models``: (where, model) pairs to check instead of the scenario's own (a model given to
    :func:`stldecomp.simulate` in code), named as ``<where>.<parameter>``.
    """
    from ..errors import ScenarioError

    horizon, floor = scenario.horizon, plan_reach_floor(scenario)
    if not (horizon > 0 and floor > 0):
        return
    # (where, model, the parameters the spec sets itself)
    checked: list[tuple[str, AgentDynamics, frozenset[str] | None]] = []
    if models is None:
        seen: set[DynamicsSpec | None] = set()
        for where, spec in [("dynamics", scenario.dynamics)] + [
                (f"agents.{a}.dynamics", s) for a, s in scenario.agent_dynamics.items()]:
            if spec not in seen:
                seen.add(spec)
                own = frozenset(k for k, _ in spec.parameters) if spec is not None else frozenset()
                checked.append((where, build_model(spec, scenario.dim, scenario.max_speed), own))
    else:
        checked = [(where, model, None) for where, model in models]
    for where, model, given in checked:
        reach = model.plan_reach(horizon)
        if reach >= floor:
            continue
        names = model.plan_limited_by(horizon)
        if given is None:
            at = f"{where}.{names[0]}"
        else:
            field = next((n for n in names if n in given), names[0])
            # a speed the spec does not set is the top-level max_speed (or its default)
            at = "max_speed" if field == "max_speed" and field not in given else f"{where}.{field}"
        raise ScenarioError(
            f"a {model.model} with {', '.join(f'{n} = {getattr(model, n):g}' for n in names)} moves at most "
            f"{reach:.3g} over the horizon T = {horizon:g} of ψ in a plan, less than {floor:.3g} "
            f"({MIN_PLAN_REACH:g} of the scenario's size): too small to plan with (docs/dynamics.md)",
            at)


def team_dynamics(scenario: Scenario) -> TeamDynamics:
    """The models of the scenario's agents (``dynamics`` and per-agent overrides)."""
    built: dict[DynamicsSpec | None, AgentDynamics] = {}
    models = []
    for agent in scenario.agent_ids:
        spec = scenario.agent_dynamics_spec(agent)
        if spec not in built:
            built[spec] = build_model(spec, scenario.dim, scenario.max_speed)
        models.append(built[spec])
    return TeamDynamics(models)


def as_team(dynamics: object, scenario: Scenario) -> TeamDynamics:
    """``dynamics`` as the team's models: None -> the scenario's; one model -> every agent's;
    a plain :class:`ControlAffine` -> wrapped in :class:`StateOutput`."""
    if dynamics is None:
        return team_dynamics(scenario)
    if isinstance(dynamics, TeamDynamics):
        return dynamics
    model = dynamics if isinstance(dynamics, _Model) else StateOutput(dynamics)  # type: ignore[arg-type]
    return TeamDynamics([model] * len(scenario.agents))  # type: ignore[list-item]


def initial_team_state(team: TeamDynamics, scenario: Scenario) -> Array:
    """The team state at t = 0: positions, initial velocities (0) and headings (0)."""
    ids = scenario.agent_ids
    return team.initial_state(
        [scenario.agents[a] for a in ids],
        [scenario.initial_velocities.get(a) for a in ids],
        [scenario.initial_headings.get(a) for a in ids])
