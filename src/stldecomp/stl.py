"""Robust semantics ρ of STL formulas on sampled multi-agent trajectories (paper Sec. II-A).

A :class:`Trajectory` holds the states x_i(t_k) of N agents at T sample times. A formula is
built from atoms μ (a predicate on the state x_i of one agent, or on the relative state
e_ij = x_j - x_i of two agents) with ¬, ∧, ∨ and the temporal operators G_[a,b] (always),
F_[a,b] (eventually) and U_[a,b] (until), and composes with ``&``, ``|``, ``~``,
``.always(a, b)``, ``.eventually(a, b)`` and ``.until(other, a, b)``. Its robustness follows
Sec. II-A of the paper:

* ρ^μ(x, t) = h(x(t)), ρ^True = +inf, ρ^¬φ = -ρ^φ, ρ^(φ1 ∧ φ2) = min(ρ^φ1, ρ^φ2)
  (and max for ∨);
* ρ^(F_[a,b] φ)(x, t) = max over t1 in [t+a, t+b] of ρ^φ(x, t1); G takes the min;
* ρ^(φ1 U_[a,b] φ2)(x, t) = max over t1 in [t+a, t+b] of
  min(ρ^φ2(x, t1), min over t2 in [t, t1] of ρ^φ1(x, t2)).

ρ^φ(x, 0) > 0 implies that x satisfies φ.

Time semantics
--------------
The semantics is discrete-time: every max and min above runs over the *samples* t_k that lie in
the closed window, [t+a-tol, t+b+tol], where the time tolerance tol (:func:`time_tolerance`:
:data:`TIME_TOL`, or :data:`TIME_RTOL` times the magnitude of the times when that is larger)
absorbs float noise in the end points, so a window [0.3, 0.6] on the grid 0.1*k holds the
samples 0.3 and 0.6, and so does the same window at Unix times. Two rules make every window
non-empty:

* a window that contains no sample (a punctual F_[t̄,t̄] between two samples, a short window in
  a gap of the grid) uses the one sample nearest to it; on a tie (distances equal within tol),
  the earlier sample;
* a window running past the end of the trajectory uses the samples that exist, and a window
  lying wholly after the last sample uses the last sample: the signal is held at its final
  value (a window before the first sample likewise uses the first sample).

An atom at a time t that is not a sample uses the sample nearest to t; :meth:`Formula.robustness`
evaluates the windows of the outermost operators from t itself. ``docs/semantics.md`` says more.

Examples
--------
>>> import numpy as np
>>> from stldecomp.predicates import Ball, Box, Polytope
>>> from stldecomp.stl import Atom, Trajectory
>>> times = np.arange(6.0)                              # t_k = 0, 1, ..., 5
>>> x1 = np.c_[times, np.zeros(6)]                      # agent 1 moves along the x axis
>>> traj = Trajectory.from_mapping(times, {1: x1, 2: x1 + [2.0, 0.0]})
>>> near_goal = Atom(Ball((4.0, 0.0), 1.0), (1,))       # h(x_1) = 1 - ||x_1 - (4, 0)||
>>> reach = near_goal.eventually(0, 5)
>>> float(reach.robustness(traj))                       # x_1 = (4, 0) at t = 4
1.0
>>> reach.robustness_trace(traj).tolist()               # at t = 5 the window holds t = 5 only
[1.0, 1.0, 1.0, 1.0, 1.0, 0.0]
>>> apart = Atom(Polytope([[-1.0, 0.0]], [-1.5]), (1, 2))  # e_12[0] >= 1.5
>>> phi = reach & apart.always(0, 5)
>>> float(phi.robustness(traj)), str(phi)
(0.5, '(F[0,5]ball(x_1) & G[0,5]halfspaces(e_1,2))')
>>> corridor = Atom(Box((0.0, 0.0), (100.0, 2.0)), (1,))  # |x_1[1]| <= 1
>>> float(corridor.until(near_goal, 0, 5).robustness(traj))
1.0
>>> float((~corridor | near_goal).robustness(traj, t=3.9))  # an atom at t uses the nearest sample
1.0
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .predicates import Predicate
from .tasks import TIME_EPS, AgentId, Always, Task, check_interval

__all__ = [
    "TIME_RTOL",
    "TIME_TOL",
    "And",
    "Atom",
    "F",
    "Formula",
    "FragmentError",
    "G",
    "Not",
    "Or",
    "Trajectory",
    "TrueFormula",
    "U",
    "as_task",
    "conjunction",
    "formula_agents",
    "not_judged",
    "parse",
    "task_formula",
    "task_robustness",
    "time_tolerance",
]

#: Absolute floor of the time tolerance: a sample within the tolerance of a window end point is
#: in the window, and :meth:`Formula.robustness` at a time within it of a sample evaluates at
#: that sample (see :func:`time_tolerance`). The package's one time tolerance,
#: :data:`stldecomp.tasks.TIME_EPS`.
TIME_TOL: float = TIME_EPS

#: Relative part of the time tolerance: float noise in t + a grows with the magnitude of the
#: times (one unit in the last place of 1.7e9, a Unix time, is 2.4e-7 > TIME_TOL); 64 units of
#: roundoff of the largest time involved.
TIME_RTOL: float = 64 * float(np.finfo(float).eps)


def time_tolerance(times: ArrayLike, *values: float) -> float:
    """The time tolerance for the sample times ``times`` and window offsets ``values``.

    max(TIME_TOL, TIME_RTOL * m) with m the largest magnitude among the first and last
    sample and the values: the absolute TIME_TOL for times of order 1, and a few units of
    roundoff for large times (at t = 1e8 it is 1.4e-6, far below any sampling step).

    >>> time_tolerance([0.0, 1.0]), time_tolerance([1e8, 1e8 + 1.0]) > 1e-9
    (1e-09, True)
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    magnitude = max(abs(float(t[0])), abs(float(t[-1])), *(abs(float(v)) for v in values))
    return max(TIME_TOL, TIME_RTOL * magnitude)


def not_judged(end: float, horizon: float, subject: str = "ψ", signal: str = "run") -> str | None:
    """Why ρ of formulas with latest time ``horizon`` on a trajectory ending at ``end`` does
    not judge them, or None when the trajectory reaches the horizon (within the time tolerance).

    ρ holds the last sample over the rest of a window (docs/semantics.md), so a trajectory that
    ends before the horizon gets a value, but that value speaks for the sampled span only: a
    run of 0.01 s satisfied "G[0,5] ..." by holding its start. ``simulate`` and ``monitor``
    report such a run "not judged" and exit 1 (it is not a pass), docs/semantics.md.

    >>> not_judged(5.0, 5.0) is None
    True
    >>> not_judged(0.01, 5.0)
    'not judged: the run ends at t=0.01 before the horizon T=5 of ψ'
    """
    if end >= horizon - time_tolerance([end], horizon):
        return None
    return f"not judged: the {signal} ends at t={end:g} before the horizon T={horizon:g} of {subject}"


Array = NDArray[np.float64]
Index = NDArray[np.intp]


# --------------------------------------------------------------------------- trajectory
@dataclass(frozen=True, eq=False)
class Trajectory:
    """The sampled states x_i(t_k) of a team of agents, the signal the robustness ρ is taken on.

    Parameters
    ----------
    times : shape ``(T,)``, strictly increasing sample times t_k.
    states : shape ``(T, N, n)``; ``states[k, a]`` is the state of agent ``agents[a]`` at t_k.
    agents : the N agent ids, in the order of axis 1 of ``states``.

    The arrays are stored as read-only views; equality is identity.

    Raises
    ------
    ValueError
        When the shapes disagree, a value is not finite, times do not strictly increase or an
        agent id is repeated.

    Examples
    --------
    >>> import numpy as np
    >>> traj = Trajectory(np.array([0.0, 1.0]), np.zeros((2, 3, 2)), ("a", "b", "c"))
    >>> traj.relative("a", "b").shape, traj.n_samples, traj.dim
    ((2, 2), 2, 2)
    """

    times: Array
    states: Array
    agents: tuple[AgentId, ...]

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        if times.ndim != 1 or times.size == 0:
            raise ValueError(f"times must be a non-empty 1-D array, got shape {times.shape}")
        if not np.all(np.isfinite(times)):
            k = int(np.argmax(~np.isfinite(times)))
            raise ValueError(f"times must be finite, got t[{k}] = {times[k]}")
        if times.size > 1 and not np.all(np.diff(times) > 0):
            k = int(np.argmax(np.diff(times) <= 0))
            raise ValueError(
                f"times must be strictly increasing, got t[{k}] = {times[k]} "
                f"and t[{k + 1}] = {times[k + 1]}"
            )
        states = np.asarray(self.states, dtype=float)
        if states.ndim != 3:
            raise ValueError(
                f"states must have shape (T, N, n), got {states.ndim} dimension(s) {states.shape}"
            )
        if states.shape[0] != times.size:
            raise ValueError(f"states have {states.shape[0]} samples but times has {times.size}")
        if states.shape[2] == 0:
            raise ValueError("states must have a state dimension n >= 1")
        agents = tuple(self.agents)
        if not np.all(np.isfinite(states)):
            k, i, d = (int(v) for v in np.argwhere(~np.isfinite(states))[0])
            who = f"agent {agents[i]}" if len(agents) == states.shape[1] else f"agent column {i}"
            raise ValueError(f"states must be finite, got {states[k, i, d]} for {who}, coordinate "
                             f"{d} at t[{k}] = {times[k]:g}")
        if len(agents) != states.shape[1]:
            raise ValueError(f"states hold {states.shape[1]} agents but {len(agents)} ids are given")
        if len(set(agents)) != len(agents):
            raise ValueError(f"agent ids must be unique, got {list(agents)}")
        object.__setattr__(self, "times", _read_only(times))
        object.__setattr__(self, "states", _read_only(states))
        object.__setattr__(self, "agents", agents)

    @classmethod
    def from_mapping(cls, times: ArrayLike, states: Mapping[AgentId, ArrayLike]) -> Trajectory:
        """Build a trajectory from ``{agent: array of shape (T, n)}``, agents in mapping order.

        A 1-D array of shape ``(T,)`` is the trajectory of a scalar state (n = 1).

        >>> Trajectory.from_mapping([0.0, 1.0], {"x": [1.0, 2.0]}).states.shape
        (2, 1, 1)
        """
        if not states:
            raise ValueError("a trajectory needs at least one agent")
        arrays: list[Array] = []
        for agent, values in states.items():
            arr = np.asarray(values, dtype=float)
            if arr.ndim == 1:
                arr = arr[:, None]
            if arr.ndim != 2:
                raise ValueError(
                    f"the states of agent {agent!r} must have shape (T, n), got {arr.shape}"
                )
            if arrays and arr.shape != arrays[0].shape:
                first = next(iter(states))
                raise ValueError(
                    f"the states of agent {agent!r} have shape {arr.shape}, "
                    f"but those of agent {first!r} have shape {arrays[0].shape}"
                )
            arrays.append(arr)
        return cls(np.asarray(times, dtype=float), np.stack(arrays, axis=1), tuple(states))

    @property
    def n_samples(self) -> int:
        """The number T of samples."""
        return int(self.times.size)

    @property
    def dim(self) -> int:
        """The state dimension n of every agent."""
        return int(self.states.shape[2])

    @cached_property
    def _positions(self) -> dict[AgentId, int]:
        return {agent: k for k, agent in enumerate(self.agents)}

    def index(self, agent: AgentId) -> int:
        """The position of ``agent`` on axis 1 of :attr:`states`."""
        try:
            return self._positions[agent]
        except KeyError:
            raise ValueError(
                f"unknown agent {agent!r}: the trajectory has agents {list(self.agents)}"
            ) from None

    def state(self, agent: AgentId) -> Array:
        """The trajectory x_i of one agent, shape ``(T, n)``."""
        return self.states[:, self.index(agent)]

    def relative(self, i: AgentId, j: AgentId) -> Array:
        """The relative state e_ij = x_j - x_i over time, shape ``(T, n)``."""
        return self.states[:, self.index(j)] - self.states[:, self.index(i)]

    def _signal(self, agents: tuple[AgentId, ...], lo: int, hi: int) -> Array:
        """x_i or e_ij at samples lo..hi-1: the argument of an atom's h."""
        if len(agents) == 1:
            return self.states[lo:hi, self.index(agents[0])]
        i, j = agents
        return self.states[lo:hi, self.index(j)] - self.states[lo:hi, self.index(i)]


def _read_only(arr: Array) -> Array:
    view = arr.view()
    view.flags.writeable = False
    return view


# ------------------------------------------------------------------------------ windows
def _windows(times: Array, s: Array, a: float, b: float) -> tuple[Index, Index]:
    """Index ranges [lo, hi] (inclusive) of the samples in the windows [s+a, s+b].

    Applies the rules of the module docstring: a window without samples takes the nearest one
    (the earlier on a tie), which also covers windows before the first or after the last sample.
    Ends and ties are compared with :func:`time_tolerance`.
    """
    start, end = s + a, s + b
    tol = time_tolerance(times, float(np.max(np.abs(s))) + b)
    lo = np.searchsorted(times, start - tol, side="left")
    hi = np.searchsorted(times, end + tol, side="right") - 1
    empty = lo > hi
    if np.any(empty):
        last = times.size - 1
        before = np.clip(hi[empty], 0, last)  # the sample before the window (or the first)
        after = np.clip(lo[empty], 0, last)  # the sample after the window (or the last)
        # Halfway between two samples the distances differ by float noise only: a tie.
        take_before = (start[empty] - times[before]) <= (times[after] - end[empty]) + tol
        nearest = np.where(take_before, before, after)
        lo, hi = lo.copy(), hi.copy()
        lo[empty] = nearest
        hi[empty] = nearest
    return lo, hi


def _nearest_sample(times: Array, t: float) -> int:
    lo, _ = _windows(times, np.array([t]), 0.0, 0.0)
    k = int(lo[0])
    # A point window may hold several samples closer together than the tolerance: the nearest.
    if k + 1 < times.size and abs(times[k + 1] - t) < abs(times[k] - t):
        k += 1
    return k


class _RangeTable:
    """A sparse table answering min (or max) over many index ranges in O(1) each."""

    def __init__(self, values: Array, op: np.ufunc, max_len: int) -> None:
        self.op = op
        self.levels = [values]
        span = 1
        while 2 * span <= max_len:
            prev = self.levels[-1]
            self.levels.append(op(prev[:-span], prev[span:]))
            span *= 2

    def query(self, lo: Index, hi: Index) -> Array:
        """op over values[lo[q]..hi[q]] (inclusive) for every q."""
        level = np.frexp((hi - lo + 1).astype(float))[1] - 1  # floor(log2(length))
        out = np.empty(lo.shape)
        for k in np.unique(level):
            sel = level == k
            table = self.levels[int(k)]
            out[sel] = self.op(table[lo[sel]], table[hi[sel] - (1 << int(k)) + 1])
        return out


def _reduce_ranges(values: Array, lo: Index, hi: Index, op: np.ufunc) -> Array:
    """op over values[lo[q]..hi[q]] for every q, choosing the cheapest way."""
    length = hi - lo + 1
    if lo.size == 1:
        return np.array([op.reduce(values[lo[0] : hi[0] + 1])])
    max_len = int(length.max())
    if max_len == 1:
        return values[lo]
    return _RangeTable(values, op, max_len).query(lo, hi)




# ----------------------------------------------------------------------------- formulas
class Formula(ABC):
    """An STL formula φ with robust semantics ρ^φ (paper Sec. II-A).

    Compose formulas with ``&`` (∧), ``|`` (∨), ``~`` (¬) and the methods :meth:`always`,
    :meth:`eventually` and :meth:`until`.
    """

    @abstractmethod
    def _trace(self, traj: Trajectory, lo: int, hi: int) -> Array:
        """ρ^φ(x, t_k) for the samples k = lo, ..., hi-1 (hi > lo)."""

    @abstractmethod
    def _at(self, traj: Trajectory, t: float) -> float:
        """ρ^φ(x, t) at one time t, computing only what that value needs."""

    @property
    @abstractmethod
    def horizon(self) -> float:
        """How far past t the value ρ^φ(x, t) looks: the sum of nested interval ends b."""

    def robustness_trace(self, traj: Trajectory) -> Array:
        """ρ^φ(x, t_k) at every sample t_k of ``traj``, shape ``(T,)``."""
        return self._trace(traj, 0, traj.n_samples)

    def robustness(self, traj: Trajectory, t: float = 0.0) -> float:
        """ρ^φ(x, t); ρ^φ(x, 0) > 0 implies that ``traj`` satisfies φ.

        A time within :func:`time_tolerance` of a sample is taken to be that sample, so the
        value equals the entry of :meth:`robustness_trace` there.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"time must be finite, got {t}")
        k = _nearest_sample(traj.times, t)
        if abs(traj.times[k] - t) <= time_tolerance(traj.times, t):
            t = float(traj.times[k])
        return float(self._at(traj, t))

    def __and__(self, other: Formula) -> And:
        return And(self, other)

    def __or__(self, other: Formula) -> Or:
        return Or(self, other)

    def __invert__(self) -> Not:
        return Not(self)

    def always(self, a: float, b: float) -> G:
        """G_[a,b] φ."""
        return G(self, a, b)

    def eventually(self, a: float, b: float) -> F:
        """F_[a,b] φ."""
        return F(self, a, b)

    def until(self, other: Formula, a: float, b: float) -> U:
        """φ U_[a,b] other."""
        return U(self, other, a, b)


def _check_formula(value: object, role: str) -> Formula:
    if not isinstance(value, Formula):
        raise TypeError(f"{role} must be a Formula, got {type(value).__name__}")
    return value


@dataclass(frozen=True)
class TrueFormula(Formula):
    """The formula True, with ρ = +inf at every time."""

    def _trace(self, traj: Trajectory, lo: int, hi: int) -> Array:
        return np.full(hi - lo, np.inf)

    def _at(self, traj: Trajectory, t: float) -> float:
        return math.inf

    @property
    def horizon(self) -> float:
        return 0.0

    def __str__(self) -> str:
        return "True"


@dataclass(frozen=True)
class Atom(Formula):
    """The predicate μ on one agent, ρ = h(x_i(t)), or on an edge, ρ = h(e_ij(t)).

    ``agents`` is ``(i,)`` for h(x_i) and ``(i, j)`` for h(e_ij) with e_ij = x_j - x_i.
    """

    predicate: Predicate
    agents: tuple[AgentId, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.predicate, Predicate):
            raise TypeError(f"predicate must be a Predicate, got {type(self.predicate).__name__}")
        agents = (
            (self.agents,) if isinstance(self.agents, (int, str)) else tuple(self.agents)
        )
        if len(agents) not in (1, 2):
            raise ValueError(f"an atom is on one agent (i,) or one edge (i, j), got {agents}")
        if len(agents) == 2 and agents[0] == agents[1]:
            raise ValueError(f"an edge joins two different agents, got {list(agents)}")
        object.__setattr__(self, "agents", agents)

    def _values(self, traj: Trajectory, lo: int, hi: int) -> Array:
        if self.predicate.dim != traj.dim:
            raise ValueError(
                f"predicate has dimension {self.predicate.dim}, "
                f"but the trajectory has states of dimension {traj.dim}"
            )
        return np.asarray(self.predicate.h(traj._signal(self.agents, lo, hi)), dtype=float)

    def _trace(self, traj: Trajectory, lo: int, hi: int) -> Array:
        return self._values(traj, lo, hi)

    def _at(self, traj: Trajectory, t: float) -> float:
        k = _nearest_sample(traj.times, t)
        return float(self._values(traj, k, k + 1)[0])

    @property
    def horizon(self) -> float:
        return 0.0

    def __str__(self) -> str:
        if len(self.agents) == 1:
            return f"{self.predicate.kind}(x_{self.agents[0]})"
        return f"{self.predicate.kind}(e_{self.agents[0]},{self.agents[1]})"


@dataclass(frozen=True)
class Not(Formula):
    """¬φ, with ρ^¬φ = -ρ^φ."""

    child: Formula

    def __post_init__(self) -> None:
        _check_formula(self.child, "the operand of Not")

    def _trace(self, traj: Trajectory, lo: int, hi: int) -> Array:
        return -self.child._trace(traj, lo, hi)

    def _at(self, traj: Trajectory, t: float) -> float:
        return -self.child._at(traj, t)

    @property
    def horizon(self) -> float:
        return self.child.horizon

    def __str__(self) -> str:
        return f"~{self.child}"


@dataclass(frozen=True, init=False)
class _NAry(Formula):
    children: tuple[Formula, ...]

    _op: ClassVar[np.ufunc]
    _symbol: ClassVar[str]

    def __init__(self, *children: Formula) -> None:
        name = type(self).__name__
        if not children:
            raise ValueError(f"{name} needs at least one operand")
        flat: list[Formula] = []
        for child in children:
            _check_formula(child, f"an operand of {name}")
            # (a & b) & c is And(a, b, c): same ρ, a flatter tree.
            flat.extend(child.children if type(child) is type(self) else (child,))  # type: ignore[attr-defined]
        object.__setattr__(self, "children", tuple(flat))

    def _trace(self, traj: Trajectory, lo: int, hi: int) -> Array:
        values = self.children[0]._trace(traj, lo, hi)
        for child in self.children[1:]:
            values = self._op(values, child._trace(traj, lo, hi))
        return values

    def _at(self, traj: Trajectory, t: float) -> float:
        return float(self._op.reduce([c._at(traj, t) for c in self.children]))  # type: ignore[attr-defined]

    @property
    def horizon(self) -> float:
        return max(c.horizon for c in self.children)

    def __str__(self) -> str:
        return "(" + f" {self._symbol} ".join(str(c) for c in self.children) + ")"


@dataclass(frozen=True, init=False)
class And(_NAry):
    """φ1 ∧ ... ∧ φm, with ρ = min_k ρ^φk."""

    _op = np.minimum
    _symbol = "&"


@dataclass(frozen=True, init=False)
class Or(_NAry):
    """φ1 ∨ ... ∨ φm, with ρ = max_k ρ^φk (∨ is ¬(¬φ1 ∧ ¬φ2))."""

    _op = np.maximum
    _symbol = "|"


class _Temporal(Formula):
    """Shared machinery of G, F and U: windows [t+a, t+b] evaluated at many times at once."""

    a: float
    b: float

    def _check_interval(self) -> None:
        a, b = check_interval(self.a, self.b)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)

    @abstractmethod
    def _eval(self, traj: Trajectory, s: Array) -> Array:
        """ρ at the (sorted) times s."""

    def _trace(self, traj: Trajectory, lo: int, hi: int) -> Array:
        return self._eval(traj, traj.times[lo:hi])

    def _at(self, traj: Trajectory, t: float) -> float:
        return float(self._eval(traj, np.array([t]))[0])


@dataclass(frozen=True)
class _Bounded(_Temporal):
    child: Formula
    a: float
    b: float

    _op: ClassVar[np.ufunc]
    _symbol: ClassVar[str]

    def __post_init__(self) -> None:
        _check_formula(self.child, f"the operand of {type(self).__name__}")
        self._check_interval()

    def _eval(self, traj: Trajectory, s: Array) -> Array:
        lo, hi = _windows(traj.times, s, self.a, self.b)
        base, top = int(lo.min()), int(hi.max())
        values = self.child._trace(traj, base, top + 1)
        return _reduce_ranges(values, lo - base, hi - base, self._op)  # type: ignore[arg-type]

    @property
    def horizon(self) -> float:
        return self.b + self.child.horizon

    def __str__(self) -> str:
        return f"{self._symbol}[{self.a:g},{self.b:g}]{self.child}"


@dataclass(frozen=True)
class G(_Bounded):
    """G_[a,b] φ (always): ρ(x, t) = min over t1 in [t+a, t+b] of ρ^φ(x, t1)."""

    _op = np.minimum
    _symbol = "G"


@dataclass(frozen=True)
class F(_Bounded):
    """F_[a,b] φ (eventually): ρ(x, t) = max over t1 in [t+a, t+b] of ρ^φ(x, t1)."""

    _op = np.maximum
    _symbol = "F"


@dataclass(frozen=True)
class U(_Temporal):
    """φ1 U_[a,b] φ2 (until), as in the paper (Sec. II-A).

    ρ(x, t) = max over t1 in [t+a, t+b] of min(ρ^φ2(x, t1), min over t2 in [t, t1] of
    ρ^φ1(x, t2)): the interval of φ1 is closed, so it includes t1. Cost O(T·W) for T times and
    windows of W samples.
    """

    left: Formula
    right: Formula
    a: float
    b: float

    def __post_init__(self) -> None:
        _check_formula(self.left, "the left operand of U")
        _check_formula(self.right, "the right operand of U")
        self._check_interval()

    def _eval(self, traj: Trajectory, s: Array) -> Array:
        times = traj.times
        lo, hi = _windows(times, s, self.a, self.b)
        # First sample of [t, t1]; a window moved back to its nearest sample may end before t,
        # and then [t, t1] is that sample alone.
        tol = time_tolerance(times, float(np.max(np.abs(s))))
        first = np.minimum(np.searchsorted(times, s - tol, side="left"), lo)
        base, top = int(first.min()), int(hi.max())
        left = self.left._trace(traj, base, top + 1)
        right_base = int(lo.min())
        right = self.right._trace(traj, right_base, top + 1)
        lo_l, hi_l, first_l = lo - base, hi - base, first - base
        # running = min of φ1 over [t, t1) before the first t1 = lo.
        running = np.full(s.shape, np.inf)
        gap = first_l < lo_l
        if np.any(gap):
            running[gap] = _reduce_ranges(left, first_l[gap], lo_l[gap] - 1, np.minimum)
        out = np.full(s.shape, -np.inf)
        for offset in range(int((hi - lo).max()) + 1):
            # Past its window's end a time repeats t1 = hi: min/max are idempotent, no mask.
            m = np.minimum(lo_l + offset, hi_l)
            running = np.minimum(running, left[m])
            out = np.maximum(out, np.minimum(right[m + base - right_base], running))
        return out

    @property
    def horizon(self) -> float:
        return self.b + max(self.left.horizon, self.right.horizon)

    def __str__(self) -> str:
        return f"({self.left} U[{self.a:g},{self.b:g}] {self.right})"


# ------------------------------------------------------------------------- task bridges
def task_formula(task: Task) -> Formula:
    """The STL formula of a task of eq. 3: G_[a,b] μ or F_[a,b] μ over an :class:`Atom`.

    An Eventually task keeps its interval [a, b]; its ``at`` (the t̄ of eq. 10a) is a target
    for controllers, not part of the formula.

    >>> from stldecomp import Ball, Eventually, Task
    >>> str(task_formula(Task(Eventually(2, 4, at=3), Ball((1.0,), 0.5), edge=(1, 2))))
    'F[2,4]ball(e_1,2)'
    """
    atom = Atom(task.predicate, task.agents)
    a, b = task.interval
    return G(atom, a, b) if isinstance(task.operator, Always) else F(atom, a, b)


def conjunction(tasks: Iterable[Task]) -> Formula:
    """ψ of eq. 5: the conjunction of tasks (True for none, the task itself for one).

    ``conjunction(scenario.tasks).robustness(traj)`` is ρ^ψ(x, 0) (proof of Thm. 1).
    """
    formulas = [task_formula(t) for t in tasks]
    if not formulas:
        return TrueFormula()
    if len(formulas) == 1:
        return formulas[0]
    return And(*formulas)


def task_robustness(task: Task, traj: Trajectory, t: float = 0.0) -> float:
    """ρ^φ(x, t) of one task φ: h evaluated only on the samples of its window.

    Equals ``task_formula(task).robustness(traj, t)``.
    """
    return task_formula(task).robustness(traj, t)


def formula_agents(formula: Formula) -> tuple[AgentId, ...]:
    """The agents the atoms of ``formula`` depend on, in the order they first appear.

    >>> formula_agents(parse("G[0,1] (e[3,1] in ball([0], 1) & x[2][0] <= 0)"))
    (3, 1, 2)
    """
    found: dict[AgentId, None] = {}
    stack = [formula]
    while stack:
        phi = stack.pop()
        if isinstance(phi, Atom):
            found.update(dict.fromkeys(phi.agents))
        elif isinstance(phi, (Not, _Bounded)):
            stack.append(phi.child)
        elif isinstance(phi, U):
            stack.extend((phi.right, phi.left))
        elif isinstance(phi, _NAry):
            stack.extend(reversed(phi.children))
    return tuple(found)


class FragmentError(ValueError):
    """A formula outside the fragment of eq. 3 (Def. 1) that a :class:`Task` can hold.

    ``part`` is the sub-formula that is outside, ``reason`` says why; such a formula can be
    monitored (its robustness is defined) but not decomposed.
    """

    def __init__(self, part: Formula, reason: str) -> None:
        self.part = part
        self.reason = reason
        super().__init__(f"{_text_of(part)} is {reason}; a task of the fragment is G[a,b] or "
                         "F[a,b] over one predicate on x[i] or e[i,j]")


def _text_of(phi: Formula) -> str:
    from .stl_text import to_text

    try:
        return to_text(phi)
    except ValueError:
        return str(phi)


def as_task(formula: Formula, id: str = "", at: float | None = None) -> Task:
    """The task of eq. 3 that ``formula`` is: G_[a,b] μ or F_[a,b] μ over one atom.

    The inverse of :func:`task_formula`; ``at`` is the t̄ of an Eventually task (eq. 10a).

    Raises
    ------
    FragmentError
        Naming the part of ``formula`` outside the fragment: a Boolean operator or U at the
        top, a nested temporal operator or a negated predicate under G/F, a predicate
        without a temporal operator.

    >>> from stldecomp.stl import parse
    >>> as_task(parse("F[2,4] e[1,2] in ball([1], 0.5)"), at=3).describe()
    'F[2,4] at 3 ball on e(1,2)'
    >>> as_task(parse("G[0,5] !x[1] in ball([0], 1)"))
    Traceback (most recent call last):
    ...
    stldecomp.stl.FragmentError: !x[1] in ball([0], 1) is a negated predicate, whose set is not convex (Assumption 2); a task of the fragment is G[a,b] or F[a,b] over one predicate on x[i] or e[i,j]
    """
    from .tasks import Eventually

    if not isinstance(formula, (G, F)):
        raise FragmentError(formula, _outside(formula, top=True))
    child = formula.child
    if not isinstance(child, Atom):
        raise FragmentError(child, _outside(child, top=False))
    if isinstance(formula, G):
        if at is not None:
            raise ValueError("'at' is only for eventually (F) tasks")
        operator: Always | Eventually = Always(formula.a, formula.b)
    else:
        operator = Eventually(formula.a, formula.b, at)
    agents = child.agents
    if len(agents) == 1:
        return Task(operator, child.predicate, agent=agents[0], id=id)
    return Task(operator, child.predicate, edge=(agents[0], agents[1]), id=id)


def _outside(phi: Formula, top: bool) -> str:
    if isinstance(phi, Atom):
        return "a predicate without G[a,b] or F[a,b] around it"
    if isinstance(phi, Not):
        if isinstance(phi.child, Atom):
            return "a negated predicate, whose set is not convex (Assumption 2)"
        return "a negation"
    if isinstance(phi, And):
        return "a conjunction (write each conjunct as its own task)"
    if isinstance(phi, Or):
        return "a disjunction"
    if isinstance(phi, U):
        return "an until"
    if isinstance(phi, TrueFormula):
        return "the constant true"
    if not top:
        return "a temporal operator inside G or F"
    return "not a task"  # pragma: no cover - every node kind is named above


def parse(text: str, dim: int | None = None) -> Formula:
    """The formula written in ``text`` in the syntax of ``docs/stl_text.md``.

    Same as :func:`stldecomp.stl_text.parse`; ``dim`` is the state dimension when no vector
    in the formula gives it.

    >>> str(parse("G[10,15] norm(e[5,8] - [-15, 15]) <= 3"))
    'G[10,15]ball(e_5,8)'
    """
    from .stl_text import parse as parse_text

    return parse_text(text, dim)
