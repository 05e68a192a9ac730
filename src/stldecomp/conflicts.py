"""Conflicting conjunctions of types 1-4 (Sec. V: Def. 2, Facts 1-4, Remark 3), found exactly.

A conjunction of tasks is *conflicting* (Def. 2) when no trajectory satisfies it. Sec. V names
four patterns; :func:`find_conflicts` finds every instance of them in any scenario (the
original ψ or a decomposition output ψ̄):

* type 1 (Fact 1): two G tasks on one edge, overlapping intervals, disjoint sets;
* type 2 (Fact 2): a G task and an F task on one edge, the F interval [a^q, b^q] inside the G
  interval, disjoint sets;
* type 3 (Fact 3): a cycle ω of the task graph, one G task per edge (every combination of the
  conjuncts on each edge, Remark 3), with a common instant, whose sets admit no relative
  states e_k ∈ B_k with Σ_k e_k = 0 -- the closure relation of eq. 11 fails, which is the
  condition ⊕_{k<=p} B_k ∩ (-⊕_{k>p} B_k) = ∅ of eq. 13/14 (for every p alike);
* type 4 (Fact 4): the same with F tasks on the cycle: either exactly one F task whose
  interval lies inside the intersection of the G intervals (condition 1), or F tasks all
  pinned to one instant t̄ = [t̄, t̄] inside it (condition 2; the case of F sub-tasks).
  (The paper's statement of Fact 4 writes "≠ ∅" for the Minkowski condition; its proof, "similar
  to Fact 3", needs "= ∅", which is what is tested here.)

An F task pinned to one instant, F_[t̄,t̄], holds exactly when G_[t̄,t̄] does. So here it counts as
a G task on its one instant: a G task and a pinned F task are a type 2 pair (Fact 2 with
[t̄,t̄] ⊆ [a,b]), and two F tasks pinned to the same instant with disjoint sets, which Sec. V
does not list although they conflict just as surely, are reported as type 1.

The tests are exact: for boxes alone (Prop. 2) and balls alone the largest common depth has a
closed form; otherwise one small convex program (Clarabel) per pair or cycle combination
computes the largest t with h_k(e_k) >= t and Σ e_k = 0, polytope rows scaled to unit normals
so that t is a length. A conflict is reported when t* < -``CONFLICT_TOL`` times the length
scale of the sets: sets that merely touch are not in conflict.

Edges are undirected: tasks on (j, i) are compared with tasks on (i, j) through
:meth:`~stldecomp.tasks.Task.reversed` (e_ji = -e_ij, set -B). Independent tasks are
self-loops of G_ψ: they pair with each other on their agent (types 1 and 2) but form no cycles.

Cycles: the number of simple cycles can grow exponentially with the graph, so only cycles of
at most ``max_cycle_length`` agents are enumerated (a depth-first search bounded by the
length, :func:`bounded_cycles`); when longer cycles exist, or cannot be ruled out within a search budget,
the report says so (``truncated`` and ``warnings``). See ``docs/conflicts.md``.

Examples
--------
>>> from stldecomp import Always, Ball, Scenario, Task
>>> s = Scenario("pair", 2, {1: (0, 0), 2: (1, 0)}, ((1, 2),),
...              (Task(Always(0, 5), Ball((3, 0), 1), edge=(1, 2), id="a"),
...               Task(Always(4, 9), Ball((3, 0), 1), edge=(2, 1), id="b")))
>>> (c,) = find_conflicts(s).conflicts
>>> c.kind, c.tasks, c.edge_or_cycle, c.instant
(1, ('a', 'b'), (1, 2), 4.0)
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .conic import ConicProgram
from .errors import ComputationError
from .geometry import Aff, add_points_in
from .predicates import Predicate
from .scenario import Scenario, edge_key
from .tasks import TIME_EPS, AgentId, Always, Eventually, Task, TemporalOperator

__all__ = [
    "CONFLICT_TOL",
    "CYCLE_SEARCH_BUDGET",
    "DEFAULT_MAX_CYCLE_LENGTH",
    "DEPTH_CAP",
    "Conflict",
    "ConflictReport",
    "CycleEnumeration",
    "acts_as_always",
    "bounded_cycles",
    "closure_depth",
    "cycle_pattern",
    "find_conflicts",
    "intersection_depth",
    "pair_pattern",
]

#: Longest cycle (number of agents) examined by default. Cycles of G_ψ̄ follow the
#: communication graph, whose cycles are short in the teams this tool is made for; the cost
#: grows with the number of cycles (see docs/conflicts.md).
DEFAULT_MAX_CYCLE_LENGTH: int = 8
#: A pair or cycle combination is a conflict when its largest common depth t* is below
#: -CONFLICT_TOL times the length scale of its sets (max(1, largest coordinate of the sets)).
CONFLICT_TOL: float = 1e-7
#: Steps of the search for a cycle longer than the limit, before the report says that
#: longer cycles "may" exist instead of "do" or "do not".
CYCLE_SEARCH_BUDGET: int = 200_000
#: Room, relative to the length scale, that the point used to skip pairs of sets keeps to
#: each set it is inside (so that rounding cannot put it outside).
CENTRAL_MARGIN: float = 1e-6
#: Cap on the common depth, relative to the length scale, so that programs whose sets are
#: all unbounded stay bounded.
DEPTH_CAP: float = 1e3

ConflictKind = Literal[1, 2, 3, 4]


@dataclass(frozen=True)
class Conflict:
    """One conflicting conjunction of Sec. V.

    Parameters
    ----------
    kind : 1, 2, 3 or 4 (Facts 1-4).
    tasks : the ids of the conflicting tasks; for a cycle, one per edge in cycle order.
    edge_or_cycle : the edge (i, j) (in the orientation the sets were compared in), the agent
        (i,) of independent tasks, or the closed cycle ω = (ω[1], ..., ω[l]) with ω[1] = ω[l].
    instant : a time at which the tasks cannot hold together, inside their common interval.
    message : one sentence for a user.
    depth : the largest common depth t* of the sets (< 0: how far they are from meeting).
    """

    kind: ConflictKind
    tasks: tuple[str, ...]
    edge_or_cycle: tuple[AgentId, ...]
    instant: float
    message: str
    depth: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "tasks": list(self.tasks), "edge_or_cycle": list(self.edge_or_cycle),
                "instant": self.instant, "message": self.message, "depth": self.depth}


@dataclass(frozen=True)
class ConflictReport:
    """What :func:`find_conflicts` found, and how far it looked.

    ``truncated`` is True when cycles longer than ``max_cycle_length`` exist (or could not be
    ruled out); those cycles were not examined and ``warnings`` says where they are.
    """

    conflicts: tuple[Conflict, ...]
    max_cycle_length: int
    cycles_checked: int
    combinations_checked: int
    truncated: bool
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """No conflict of types 1-4 was found (among the cycles examined)."""
        return not self.conflicts

    def of_kind(self, kind: int) -> tuple[Conflict, ...]:
        return tuple(c for c in self.conflicts if c.kind == kind)

    def format(self) -> str:
        head = (f"{len(self.conflicts)} conflicting conjunction(s)" if self.conflicts
                else "no conflicting conjunctions of types 1-4")
        lines = [(f"{head} ({self.cycles_checked} cycles of length <= {self.max_cycle_length}, "
                 f"{self.combinations_checked} cycle combinations examined)")]
        lines += [f"  type {c.kind}: {c.message}" for c in self.conflicts]
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"conflicts": [c.to_dict() for c in self.conflicts],
                "max_cycle_length": self.max_cycle_length, "cycles_checked": self.cycles_checked,
                "combinations_checked": self.combinations_checked, "truncated": self.truncated,
                "warnings": list(self.warnings)}


# ----------------------------------------------------------------------------- time patterns
def acts_as_always(op: TemporalOperator) -> bool:
    """G_[a,b], or F_[t̄,t̄] pinned to one instant, which holds exactly when G_[t̄,t̄] does."""
    return isinstance(op, Always) or (isinstance(op, Eventually) and op.a == op.b)


def _length(op: TemporalOperator) -> float:
    return op.b - op.a


def pair_pattern(
    first: TemporalOperator, second: TemporalOperator
) -> tuple[ConflictKind, float] | None:
    """The type (1 or 2) and an instant, if two tasks on one edge clash when their sets are disjoint.

    * both act as G (Fact 1; pinned F tasks count as G on their instant) with overlapping
      intervals: type 1 for two G tasks or two pinned F tasks, type 2 for a G task and a pinned
      F task (Fact 2); the instant is the start of the overlap;
    * a G task and an F task whose interval [a^q, b^q] lies in the G interval (Fact 2): type 2,
      at the F task's aimed-at instant (any instant of [a^q, b^q] would do).

    Returns None when no disjointness of the sets could make them conflict by Facts 1-2.
    """
    if acts_as_always(first) and acts_as_always(second):
        start, end = max(first.a, second.a), min(first.b, second.b)
        if start > end + TIME_EPS:
            return None
        mixed = isinstance(first, Always) != isinstance(second, Always)
        return (2 if mixed else 1), start
    g, f = (first, second) if isinstance(first, Always) else (second, first)
    inside = g.a - TIME_EPS <= f.a and f.b <= g.b + TIME_EPS
    if isinstance(g, Always) and isinstance(f, Eventually) and inside:
        return 2, f.target
    return None


def cycle_pattern(ops: Sequence[TemporalOperator]) -> tuple[ConflictKind, float] | None:
    """The type (3 or 4) and an instant, if tasks around a cycle clash when closure fails.

    * every task acts as G (Fact 3 if all are G; Fact 4 condition 2 if some are F tasks pinned
      to one instant t̄) and the intervals have a common instant: the first common instant;
    * exactly one F task that is not pinned, the others G, and its interval lies inside the
      intersection of the G intervals (Fact 4, condition 1): its aimed-at instant.

    Returns None otherwise (F tasks free to hold at different instants never clash this way).
    """
    free = [op for op in ops if not acts_as_always(op)]
    always = [op for op in ops if acts_as_always(op)]
    if not always:
        return None
    start, end = max(op.a for op in always), min(op.b for op in always)
    if start > end + TIME_EPS:
        return None
    if not free:
        return (3 if all(isinstance(op, Always) for op in ops) else 4), start
    if len(free) == 1:
        f = free[0]
        assert isinstance(f, Eventually)
        if start - TIME_EPS <= f.a and f.b <= end + TIME_EPS:
            return 4, f.target
    return None


# -------------------------------------------------------------------------------- geometry
def _length_scale(preds: Iterable[Predicate]) -> float:
    """max(1, the largest coordinate magnitude of the sets): the unit of the tolerances."""
    return max([1.0, *(pred.extent() for pred in preds)])


def closure_depth(predicates: Sequence[Predicate]) -> float:
    """The largest t such that some e_k with h_k(e_k) >= t for all k sum to zero (eq. 11).

    t* >= 0 iff 0 ∈ B_1 ⊕ ... ⊕ B_K, i.e. the relative states around a cycle can close. Polytope
    rows are scaled to unit normals so that t is a length for every predicate kind. Exact:
    closed forms for boxes alone (Prop. 2: the sum of boxes is a box) and balls alone (the sum
    of balls is a ball), one convex program otherwise. The value is capped at ``DEPTH_CAP``
    times the length scale of the sets.

    >>> from stldecomp.predicates import Box
    >>> closure_depth([Box((1, 0), (2, 2)), Box((-1, 0), (2, 2))])
    1.0
    >>> closure_depth([Box((5, 0), (2, 2)), Box((1, 0), (2, 2))])
    -2.0
    """
    return _closure_depth(list(predicates), [1.0] * len(predicates))


def intersection_depth(p: Predicate, q: Predicate) -> float:
    """max_z min(h_p(z), h_q(z)) with unit-normal polytope rows: < 0 iff the sets are disjoint.

    The closure depth of (B_p, -B_q), computed without building -B_q.
    """
    return _closure_depth([p, q], [1.0, -1.0])


def _closure_depth(preds: list[Predicate], signs: list[float]) -> float:
    """closure_depth of the sets sign_k B_k."""
    if not preds:
        raise ValueError("closure_depth needs at least one set")
    K = len(preds)
    cap = DEPTH_CAP * _length_scale(preds)
    kind = type(preds[0])
    if all(type(p) is kind for p in preds):
        closed = kind.closure_closed_form(preds, signs)  # boxes alone, balls alone
        if closed is not None:
            return min(closed, cap)
    n = preds[0].dim
    prog = ConicProgram()
    e = prog.variables(K, n)
    t = int(prog.variables(1)[0])
    # h_k(e_k) >= t, with h a length for every kind (unit normals): sign_k B_k is B_k flipped
    sets = [(pred if sign > 0 else pred.flip()).unit() for pred, sign in zip(preds, signs)]
    add_points_in(prog, sets, [Aff.var(e[k]) for k in range(K)], 0.0, np.full(K, t))
    prog.add_eq(np.repeat(np.arange(n), K), e.T.reshape(-1), 1.0, np.zeros(n))  # Σ e_k = 0
    prog.add_le([0], [t], [1.0], [cap])
    prog.minimise([t], [-1.0])
    sol = prog.solve()
    if not sol.solved:
        raise ComputationError(f"closure test of {K} sets: the solver stopped with status {sol.status.value}")
    return float(sol.x[t])


def _contain_central_point(preds: Sequence[Predicate]) -> NDArray[np.bool_]:
    """Which sets contain a point z* chosen to lie inside as many of them as it can.

    z* minimises the total shortfall Σ_k σ_k with h_k(z) >= μ - σ_k, σ_k >= 0 (unit normals,
    μ = :data:`CENTRAL_MARGIN` times the length scale): an L1 fit, whose optimum leaves most
    shortfalls exactly 0, so z* lies in every set when they share a region and in all but a
    few outliers otherwise. The answer is only used to skip pairs that certainly meet
    (h_x(z*) >= 0 and h_y(z*) >= 0, evaluated exactly); if the program fails, no set counts
    as containing z* (all pairs are examined).
    """
    none = np.zeros(len(preds), dtype=bool)
    if len(preds) < 3:
        return none
    n = preds[0].dim
    mu = CENTRAL_MARGIN * _length_scale(preds)
    prog = ConicProgram()
    z = prog.variables(n)
    K = len(preds)
    # τ_k = -σ_k <= 0 and h_k(z) >= μ + τ_k; maximising Σ τ_k minimises the total shortfall
    tau = prog.variables(K)
    prog.add_le(np.arange(K), tau, 1.0, np.zeros(K))
    prog.minimise(tau, -1.0)
    add_points_in(prog, [pred.unit() for pred in preds], [Aff.var(z)] * K, mu, tau)
    try:
        sol = prog.solve()
    except Exception:  # noqa: BLE001 - a failed shortcut only costs time
        return none
    if not sol.solved:
        return none
    point = np.asarray(sol.x[z], dtype=float)
    return np.array([float(np.min(p.h(point))) >= 0.0 for p in preds], dtype=bool)


def _pairs_to_examine(inside: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Index pairs (x < y) of which at least one set misses the central point, in order."""
    count = len(inside)
    outside = np.flatnonzero(~inside)
    if len(outside) == count:
        return list(itertools.combinations(range(count), 2))
    pairs = {(min(o, k), max(o, k)) for o in outside.tolist() for k in range(count) if k != o}
    return sorted(pairs)


# ---------------------------------------------------------------------------------- cycles
@dataclass(frozen=True)
class CycleEnumeration:
    """The simple cycles of a graph up to a length, and whether the limit left any out.

    Each cycle is a tuple of distinct agents (ω without its repeated end), rotated to start at
    its first agent in the given order and walked towards the smaller of its two neighbours.
    """

    cycles: tuple[tuple[AgentId, ...], ...]
    max_cycle_length: int
    truncated: bool
    warnings: tuple[str, ...] = ()


def bounded_cycles(
    edges: Iterable[tuple[AgentId, AgentId]],
    order: Sequence[AgentId],
    max_cycle_length: int = DEFAULT_MAX_CYCLE_LENGTH,
    budget: int = CYCLE_SEARCH_BUDGET,
) -> CycleEnumeration:
    """All simple cycles of the undirected graph on ``edges`` with at most ``max_cycle_length`` agents.

    Self-loops are ignored (independent tasks form no cycles). The cycles are enumerated by
    :func:`_short_cycles`, whose cost grows with the number of cycles, which can be exponential
    in the size of the graph. Then every biconnected component with more than L agents is
    searched (depth first, at most ``budget`` steps) for a longer cycle: found, the result is
    ``truncated`` with a warning naming one; not found within the budget, it is ``truncated``
    with a warning that longer cycles may exist. Nothing is cut silently.
    """
    if max_cycle_length < 3:
        raise ValueError(f"max_cycle_length must be at least 3 (a triangle), got {max_cycle_length}")
    rank = {a: k for k, a in enumerate(order)}
    adj: dict[AgentId, set[AgentId]] = {}
    for u, v in edges:
        if u != v:
            adj.setdefault(u, set()).add(v)
            adj.setdefault(v, set()).add(u)
    warnings: list[str] = []
    truncated = False
    cycles: list[tuple[AgentId, ...]] = []
    blocks = sorted(_biconnected_components(adj, rank), key=lambda c: min(rank[a] for a in c))
    for component in blocks:
        if len(component) < 3:
            continue  # a bridge
        sub = {u: adj[u] & component for u in component}
        cycles.extend(_short_cycles(sub, rank, max_cycle_length))
        if len(component) <= max_cycle_length:
            continue
        longer, exhausted = _longer_cycle(sub, max_cycle_length, rank, budget)
        names = ", ".join(str(a) for a in sorted(component, key=rank.__getitem__))
        if longer is not None:
            truncated = True
            example = "-".join(str(a) for a in (*longer, longer[0]))
            warnings.append(f"cycles longer than {max_cycle_length} agents exist among agents "
                            f"{{{names}}} (e.g. {example}) and were not examined; raise "
                            f"max_cycle_length to examine them")
        elif not exhausted:
            truncated = True
            warnings.append(f"cycles longer than {max_cycle_length} agents may exist among agents "
                            f"{{{names}}} (search budget of {budget} steps spent) and were not "
                            f"examined")
    cycles.sort(key=lambda c: (len(c), [rank[a] for a in c]))
    return CycleEnumeration(tuple(cycles), max_cycle_length, truncated, tuple(warnings))


def _biconnected_components(
    adj: dict[AgentId, set[AgentId]], rank: dict[AgentId, int]
) -> list[set[AgentId]]:
    """The biconnected components (as node sets) of the graph ``adj``: Hopcroft and Tarjan's
    depth-first search with a stack of edges, written without recursion. Every simple cycle
    lies in one of them."""
    disc: dict[AgentId, int] = {}
    low: dict[AgentId, int] = {}
    out: list[set[AgentId]] = []
    for root in sorted(adj, key=rank.__getitem__):
        if root in disc:
            continue
        disc[root] = low[root] = 0
        counter = 1
        edge_stack: list[tuple[AgentId, AgentId]] = []
        stack: list[tuple[AgentId, AgentId | None, Iterator[AgentId]]] = [
            (root, None, iter(sorted(adj[root], key=rank.__getitem__)))]
        while stack:
            u, parent, children = stack[-1]
            v = next(children, None)
            if v is None:
                stack.pop()
                if parent is not None:
                    low[parent] = min(low[parent], low[u])
                    if low[u] >= disc[parent]:  # parent separates u's subtree: one component
                        component: set[AgentId] = set()
                        while True:
                            a, b = edge_stack.pop()
                            component.update((a, b))
                            if (a, b) == (parent, u):
                                break
                        out.append(component)
                continue
            if v == parent:
                continue
            if v not in disc:
                disc[v] = low[v] = counter
                counter += 1
                edge_stack.append((u, v))
                stack.append((v, u, iter(sorted(adj[v], key=rank.__getitem__))))
            elif disc[v] < disc[u]:  # a back edge to an ancestor
                low[u] = min(low[u], disc[v])
                edge_stack.append((u, v))
    return out


def _short_cycles(
    adj: dict[AgentId, set[AgentId]], rank: dict[AgentId, int], limit: int
) -> list[tuple[AgentId, ...]]:
    """The simple cycles of 3 to ``limit`` agents of the graph ``adj``, each once, written as
    :class:`CycleEnumeration` writes them (from its first agent, towards the smaller neighbour).

    From each start s, in agent order, a depth-first search walks paths through agents after s
    only (so s is the cycle's first agent) and keeps a path only while it can still close
    within the limit: an agent at distance d from s (breadth first, among those agents) needs d
    more agents to return, and no agent farther than limit // 2 lies on such a cycle.
    """
    out: list[tuple[AgentId, ...]] = []
    for s in sorted(adj, key=rank.__getitem__):
        low = rank[s]
        dist = {s: 0}
        frontier = [s]
        for level in range(1, limit // 2 + 1):
            nxt = []
            for u in frontier:
                for v in adj[u]:
                    if v not in dist and rank[v] > low:
                        dist[v] = level
                        nxt.append(v)
            frontier = nxt
        if len(dist) < 3:
            continue
        path = [s]
        on_path = {s}
        stack: list[Iterator[AgentId]] = [iter([v for v in adj[s] if v in dist and v != s])]
        while stack:
            step = next(stack[-1], None)
            if step is None:
                stack.pop()
                on_path.discard(path.pop())
                continue
            v = step
            if v in on_path or len(path) + dist[v] > limit:
                continue
            path.append(v)
            on_path.add(v)
            if len(path) >= 3 and s in adj[v] and rank[path[1]] < rank[v]:
                out.append(tuple(path))
            if len(path) < limit:
                stack.append(iter([w for w in adj[v] if w in dist and w not in on_path]))
            else:
                stack.append(iter(()))
    return out


def _longer_cycle(
    adj: dict[AgentId, set[AgentId]], limit: int, rank: dict[AgentId, int], budget: int
) -> tuple[tuple[AgentId, ...] | None, bool]:
    """A simple cycle with more than ``limit`` agents, and whether the search was complete."""
    steps = 0
    nodes = sorted(adj, key=rank.__getitem__)
    for start in nodes:
        low = rank[start]
        path = [start]
        on_path = {start}
        stack = [iter(sorted((v for v in adj[start] if rank[v] > low), key=rank.__getitem__))]
        while stack:
            steps += 1
            if steps > budget:
                return None, False
            nxt = next(stack[-1], None)
            if nxt is None:
                stack.pop()
                on_path.discard(path.pop())
                continue
            if nxt in on_path:
                continue
            path.append(nxt)
            on_path.add(nxt)
            if len(path) > limit and start in adj[nxt]:
                return tuple(path), True
            stack.append(iter(sorted((v for v in adj[nxt] if rank[v] > low and v not in on_path),
                                     key=rank.__getitem__)))
    return None, True


# ------------------------------------------------------------------------------ detection
def _where(edge_or_agent: tuple[AgentId, ...]) -> str:
    if len(edge_or_agent) == 1:
        return f"x_{edge_or_agent[0]}"
    return f"e({edge_or_agent[0]},{edge_or_agent[1]})"


def _describe(task: Task) -> str:
    a, b = task.interval
    return f"{task.id} ({task.operator.symbol}[{a:g},{b:g}])"


class _Orienter:
    """Tasks seen along a chosen direction of their edge (Task.reversed, cached per call)."""

    def __init__(self) -> None:
        self._cache: dict[str, Task] = {}

    def along(self, task: Task, u: AgentId, v: AgentId) -> Task:
        if task.edge == (u, v):
            return task
        if task.id not in self._cache:
            self._cache[task.id] = task.reversed()
        return self._cache[task.id]


def find_conflicts(
    scenario: Scenario, max_cycle_length: int = DEFAULT_MAX_CYCLE_LENGTH
) -> ConflictReport:
    """Find every conflicting conjunction of types 1-4 (Facts 1-4, Remark 3) in ``scenario``.

    Parameters
    ----------
    scenario : any scenario: the original ψ or a decomposition output ψ̄.
    max_cycle_length : the longest cycle (number of agents) examined for types 3 and 4.

    Returns
    -------
    ConflictReport
        The conflicts (pairs in task order, then cycles by length), the number of cycles and
        cycle combinations examined, and whether the cycle limit left cycles out.
    """
    tol = CONFLICT_TOL
    orient = _Orienter()
    conflicts: list[Conflict] = []
    groups: dict[frozenset[AgentId], list[Task]] = {}
    positions = {t.id: k for k, t in enumerate(scenario.tasks)}
    for task in scenario.tasks:
        groups.setdefault(frozenset(task.agents), []).append(task)
    # Types 1 and 2: pairs on one edge (or one agent). Two sets that both contain the group's
    # central point meet, so only pairs with a set that misses it are examined: linear work
    # when the sets of an edge share a point (the usual case), all pairs at worst.
    pairs: list[tuple[int, int, Conflict]] = []
    for tasks in groups.values():
        first_task = tasks[0]
        where = tuple(first_task.agents)
        preds = [orient.along(t, *where).predicate if len(where) == 2 else t.predicate
                 for t in tasks]
        inside = _contain_central_point(preds)
        for x_at, y_at in _pairs_to_examine(inside):
            x, y = tasks[x_at], tasks[y_at]
            pattern = pair_pattern(x.operator, y.operator)
            if pattern is None:
                continue
            kind, instant = pattern
            px, py = preds[x_at], preds[y_at]
            depth = intersection_depth(px, py)
            if depth < -tol * _length_scale([px, py]):
                pairs.append((positions[x.id], positions[y.id], Conflict(
                    kind, (x.id, y.id), where, instant,
                    f"tasks {_describe(x)} and {_describe(y)} both require their sets for "
                    f"{_where(where)} at t = {instant:g}, but the sets are disjoint (they miss each "
                    f"other by {-depth:.3g}): conflict of type {kind} (Fact {kind})",
                    depth,
                )))
    conflicts.extend(c for _, _, c in sorted(pairs, key=lambda item: (item[0], item[1])))
    # Types 3 and 4: cycles of collaborative tasks, every combination of conjuncts (Remark 3).
    edges = [k for k in groups if len(k) == 2]
    enum = bounded_cycles((tuple(k) for k in edges), scenario.agent_ids, max_cycle_length)  # type: ignore[misc]
    combinations = 0
    for cycle in enum.cycles:
        closed = (*cycle, cycle[0])
        per_edge = [[orient.along(t, u, v) for t in groups[edge_key(u, v)] if t.edge is not None]
                    for u, v in itertools.pairwise(closed)]
        for combo in itertools.product(*per_edge):
            pattern = cycle_pattern([t.operator for t in combo])
            if pattern is None:
                continue
            combinations += 1
            kind, instant = pattern
            preds = [t.predicate for t in combo]
            depth = closure_depth(preds)
            if depth < -tol * _length_scale(preds):
                path = "-".join(str(a) for a in closed)
                conflicts.append(Conflict(
                    kind, tuple(t.id for t in combo), closed, instant,
                    f"around the cycle {path} the tasks {', '.join(_describe(t) for t in combo)} "
                    f"all hold at t = {instant:g}, but no relative states in their sets sum to zero "
                    f"(eq. 11; the sets miss closure by {-depth:.3g}): conflict of type {kind} "
                    f"(Fact {kind})",
                    depth,
                ))
    return ConflictReport(tuple(conflicts), max_cycle_length, len(enum.cycles), combinations,
                          enum.truncated, enum.warnings)
