"""Agent dynamics: input-affine models ẋ_i = f(x_i) + g(x_i) u_i (paper eq. 1) with bounded inputs.

The controller needs f and g (to write ḃ in terms of u_i) and the input bounds; the
simulation needs a step of the closed loop with the input held over the step. The paper's
example uses single integrators ẋ_i = u_i (:class:`SingleIntegrator`), for which the step is
exact; any other model satisfying :class:`ControlAffine` can be plugged in.

Examples
--------
>>> import numpy as np
>>> model = SingleIntegrator(dim=2, max_speed=1.0)
>>> model.step(np.zeros((1, 2)), np.array([[1.0, -1.0]]), 0.5).tolist()
[[0.5, -0.5]]
>>> model.input_bounds()[1].tolist()
[1.0, 1.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["DEFAULT_MAX_SPEED", "ControlAffine", "SingleIntegrator", "rk4_step"]

Array = NDArray[np.float64]

#: Input bound ||u_i||_inf <= DEFAULT_MAX_SPEED used when a scenario sets no ``max_speed``.
#: The paper gives no bound; 10 length units per second is about four times the largest
#: relative speed its example needs (40 units in 10 s, shared by two agents), so the bound is
#: real but rarely active.
DEFAULT_MAX_SPEED: float = 10.0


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


def rk4_step(model: ControlAffine, x: Array, u: Array, dt: float) -> Array:
    """One classical Runge-Kutta step of ẋ = f(x) + g(x) u with u held constant."""

    def rhs(z: Array) -> Array:
        return model.f(z) + np.einsum("inm,im->in", model.g(z), u)

    k1 = rhs(x)
    k2 = rhs(x + 0.5 * dt * k1)
    k3 = rhs(x + 0.5 * dt * k2)
    k4 = rhs(x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@dataclass(frozen=True)
class SingleIntegrator:
    """ẋ_i = u_i in R^n with ||u_i||_inf <= max_speed (the model of the paper's Sec. VI)."""

    dim: int
    max_speed: float = DEFAULT_MAX_SPEED

    def __post_init__(self) -> None:
        if not isinstance(self.dim, int) or self.dim < 1:
            raise ValueError(f"dim must be a positive integer, got {self.dim!r}")
        speed = float(self.max_speed)
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"max_speed must be a finite number > 0, got {self.max_speed}")
        object.__setattr__(self, "max_speed", speed)

    @property
    def input_dim(self) -> int:
        return self.dim

    def f(self, x: Array) -> Array:
        return np.zeros_like(np.asarray(x, dtype=float))

    def g(self, x: Array) -> Array:
        x = np.asarray(x, dtype=float)
        return np.broadcast_to(np.eye(self.dim), (*x.shape[:-1], self.dim, self.dim))

    def input_bounds(self) -> tuple[Array, Array]:
        bound = np.full(self.dim, self.max_speed)
        return -bound, bound

    def step(self, x: Array, u: Array, dt: float) -> Array:
        """x + dt·u: exact for an input held over the step."""
        return np.asarray(x, dtype=float) + dt * np.asarray(u, dtype=float)
