"""Tasks of the STL fragment of eq. 3: ``G_[a,b] μ`` and ``F_[a,b] μ`` on one agent or one edge.

An *independent* task φ_i constrains the state x_i of one agent; a *collaborative* task φ_ij
constrains the relative state e_ij = x_j - x_i of two agents (eq. 2 and 3). A conjunction of
tasks on one edge is a set of tasks on that edge; the global task ψ (eq. 5) is the conjunction
of all tasks of a scenario.

Examples
--------
>>> from stldecomp import Always, Ball, Task
>>> t = Task(Always(10, 15), Ball((-15, 15), 3), edge=(5, 8), id="phi_58")
>>> t.is_collaborative, t.edge, t.interval
(True, (5, 8), (10.0, 15.0))
>>> t.reversed().edge, t.reversed().predicate.center
((8, 5), (15.0, -15.0))
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

from .predicates import Predicate

__all__ = [
    "TIME_EPS",
    "AgentId",
    "Always",
    "Eventually",
    "Task",
    "TemporalOperator",
    "check_interval",
    "end_points",
]

#: Two instants closer than this are the same instant: the one time tolerance of the package
#: (interval end points here; ``stl.TIME_TOL`` and ``control.barriers.TIME_TOL`` are this value).
TIME_EPS: float = 1e-9

#: Agents are named by integers or strings, as in scenario files.
AgentId = int | str


def check_interval(a: float, b: float) -> tuple[float, float]:
    """[a, b] as floats, or ValueError unless 0 <= a <= b < inf (the intervals of eq. 2)."""
    a, b = float(a), float(b)
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"interval end points must be finite, got [{a}, {b}]")
    if a < 0:
        raise ValueError(f"interval start must be >= 0, got {a}")
    if a > b:
        raise ValueError(f"interval start must not exceed its end, got [{a}, {b}]")
    return a, b


@dataclass(frozen=True)
class Always:
    """The temporal operator G_[a,b]: the predicate holds at every t in [a, b]."""

    a: float
    b: float

    def __post_init__(self) -> None:
        a, b = check_interval(self.a, self.b)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)

    @property
    def keyword(self) -> str:
        return "always"

    @property
    def symbol(self) -> str:
        return "G"


@dataclass(frozen=True)
class Eventually:
    """The temporal operator F_[a,b]: the predicate holds at some t in [a, b].

    ``at`` is the instant t̄ in [a, b] a controller or a decomposition aims for (eq. 10a);
    None leaves the choice to the tool (see :attr:`target`).
    """

    a: float
    b: float
    at: float | None = None

    def __post_init__(self) -> None:
        a, b = check_interval(self.a, self.b)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        if self.at is not None:
            at = float(self.at)
            if not (a <= at <= b):
                raise ValueError(f"'at' must lie in [{a}, {b}], got {at}")
            object.__setattr__(self, "at", at)

    @property
    def keyword(self) -> str:
        return "eventually"

    @property
    def symbol(self) -> str:
        return "F"

    @property
    def target(self) -> float:
        """The instant t̄ to aim for: ``at`` when given, else the end b of the interval.

        Aiming at b leaves the controller the most time to reach the set; it is the default
        t̄ of eq. 10a used by :func:`stldecomp.decompose`.
        """
        return self.b if self.at is None else self.at


TemporalOperator = Always | Eventually


@dataclass(frozen=True)
class Task:
    """One task of the fragment (eq. 3): a temporal operator over a predicate.

    Exactly one of ``agent`` (independent task, predicate on x_i) and ``edge``
    (collaborative task, predicate on e_ij = x_j - x_i for ``edge=(i, j)``) is given.
    ``parent`` and ``path`` are set on sub-tasks made by a decomposition (eq. 7-10):
    the id of the original task and its path π_i^j in the communication graph.
    """

    operator: TemporalOperator
    predicate: Predicate
    agent: AgentId | None = None
    edge: tuple[AgentId, AgentId] | None = None
    id: str = ""
    parent: str | None = None
    path: tuple[AgentId, ...] | None = None

    def __post_init__(self) -> None:
        if (self.agent is None) == (self.edge is None):
            raise ValueError("a task needs exactly one of 'agent' and 'edge'")
        if self.edge is not None:
            edge = tuple(self.edge)
            if len(edge) != 2:
                raise ValueError(f"an edge joins two agents, got {list(edge)}")
            if edge[0] == edge[1]:
                raise ValueError(f"an edge joins two different agents, got {list(edge)}")
            object.__setattr__(self, "edge", edge)
        if self.path is not None:
            object.__setattr__(self, "path", tuple(self.path))

    @classmethod
    def from_checked(cls, operator: TemporalOperator, predicate: Predicate, *, edge: tuple[AgentId, AgentId],
                     id: str, parent: str | None = None, path: tuple[AgentId, ...] | None = None) -> Task:
        """``Task(operator, predicate, edge=edge, id=id, parent=parent, path=path)`` for an
        edge that is a tuple of two different agents and a path that is a tuple or None, as
        :meth:`__post_init__` would make them, without running its checks again (the
        sub-tasks of a decomposition, whose edges are steps of a path without repeats; the
        caller vouches for them)."""
        task = object.__new__(cls)
        task.__dict__.update(operator=operator, predicate=predicate, agent=None, edge=edge, id=id,
                             parent=parent, path=path)
        return task

    @property
    def is_collaborative(self) -> bool:
        return self.edge is not None

    @property
    def agents(self) -> tuple[AgentId, ...]:
        """The agents the task depends on: (i,) or (i, j)."""
        return (self.agent,) if self.edge is None else self.edge  # type: ignore[return-value]

    @property
    def interval(self) -> tuple[float, float]:
        return (self.operator.a, self.operator.b)

    @property
    def is_always(self) -> bool:
        return isinstance(self.operator, Always)

    @property
    def is_eventually(self) -> bool:
        return isinstance(self.operator, Eventually)

    @property
    def active_interval(self) -> tuple[float, float]:
        """The instants at which the predicate is required: [a, b] for G, [t̄, t̄] for F."""
        if isinstance(self.operator, Eventually):
            t = self.operator.target
            return (t, t)
        return self.interval

    def is_active_at(self, t: float) -> bool:
        """Whether the predicate is required at instant t: t in [a, b] for G, t = t̄ for F."""
        lo, hi = self.active_interval
        return lo - TIME_EPS <= t <= hi + TIME_EPS

    def reversed(self) -> Task:
        """The same task seen from the other end of its edge: e_ji = -e_ij, set -B (Asm. 3)."""
        if self.edge is None:
            return self
        return replace(self, edge=(self.edge[1], self.edge[0]), predicate=self.predicate.flip())

    def describe(self) -> str:
        """A one-line human description such as ``G[10,15] ball on e(5,8)``."""
        a, b = self.interval
        where = f"x_{self.agent}" if self.edge is None else f"e({self.edge[0]},{self.edge[1]})"
        at = ""
        if isinstance(self.operator, Eventually) and self.operator.at is not None:
            at = f" at {self.operator.at:g}"
        return f"{self.operator.symbol}[{a:g},{b:g}]{at} {self.predicate.kind} on {where}"


def end_points(tasks: Iterable[Task]) -> list[float]:
    """The sorted instants t_1 < ... < t_K at which some task's requirement starts or ends.

    For G_[a,b] these are a and b, for F the instant t̄ it aims at (``operator.target``).
    Between two consecutive end points the set of required G tasks does not change, which is
    what makes the end-point test of joint satisfiability exact (see ``docs/conflicts.md``).
    """
    times = sorted({v for t in tasks for v in t.active_interval})
    merged: list[float] = []
    for v in times:
        if not merged or v - merged[-1] > TIME_EPS:
            merged.append(v)
    return merged
