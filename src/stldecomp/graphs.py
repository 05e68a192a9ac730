"""Communication and task graphs, and the paths π_i^j of Sec. IV-A.

* G_c = (V, E_c): who can talk to whom (:func:`communication_graph`).
* G_ψ = (V, E_ψ): which pairs share a collaborative task; independent tasks are self-loops
  (:func:`task_graph`).
* G_c(t, x): the links at a time and state under a range-limited or time-varying
  communication model (:func:`links_at`), and the links ψ̄ relies on (:func:`relied_links`).
* π_i^j: a path from i to j in G_c for every collaborative task on (i, j) ∉ E_c
  (:func:`shortest_path`, :func:`task_paths`).

Paths are shortest paths with a deterministic tie rule: among all shortest paths the one
whose sequence of agents is smallest, comparing agents by their position in the scenario
(so the result does not depend on hash order or on the order edges were listed).

Under a range R (``docs/communication.md``) paths prefer links that are easy to keep
(:func:`link_weight`): a link costs 1 / (1 - ρ), ρ its length at the start over the range a
decomposition keeps, (1 - RANGE_MARGIN) R, so that a path of short links beats one over links
near the edge of the range; a link that starts beyond that range costs
:data:`AT_RISK_WEIGHT`; a link its own task would stretch is not used at all (as before).
A task whose set lies farther than L (1 - RANGE_MARGIN) R from the origin cannot be met by
L boxes in the range ball, whatever the path: it gets the cheapest path with enough links
(:func:`min_links`) among the :data:`PATH_CANDIDATES` cheapest simple paths.

>>> from stldecomp import Scenario
>>> s = Scenario(name="square", dim=2, agents={1: (0, 0), 2: (1, 0), 3: (1, 1), 4: (0, 1)},
...              communication=((1, 2), (2, 3), (3, 4), (4, 1)))
>>> shortest_path(communication_graph(s), 1, 3, s.agent_ids)
[1, 2, 3]
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Union

from .errors import DisconnectedError
from .scenario import Scenario, edge_key
from .tasks import AgentId, Task

if TYPE_CHECKING:
    import networkx as nx

# networkx is imported by the functions that return its graphs: ``stldecomp check`` needs G_c
# only as neighbour sets (:func:`neighbours`, :func:`components`), and importing networkx
# costs more than the rest of that command (docs/performance.md, start-up).

__all__ = [
    "AT_RISK_WEIGHT",
    "LINK_TASK_PREFIX",
    "PATH_CANDIDATES",
    "Neighbours",
    "cheapest_path",
    "communication_graph",
    "components",
    "is_connected",
    "link_requirements",
    "link_weight",
    "links_at",
    "min_links",
    "neighbours",
    "path_chooser",
    "relied_links",
    "shortest_path",
    "task_graph",
    "task_paths",
    "with_link_requirements",
]

#: Id prefix of the link requirements (they are never part of ψ̄ itself).
LINK_TASK_PREFIX = "link "
#: Cost of a link that starts beyond the range a decomposition keeps, (1 - RANGE_MARGIN) R:
#: used only when no path avoids it (its agents must first close in).
AT_RISK_WEIGHT: float = 1e3
#: How many of the cheapest simple paths are searched for one with enough links for a far
#: task under a range (:func:`min_links`).
PATH_CANDIDATES: int = 64

#: A graph as the neighbours of each node: what :func:`shortest_path` and :func:`components`
#: read (a networkx graph, whose ``graph[u]`` are u's neighbours, or :func:`neighbours`).
Neighbours = Union["nx.Graph", Mapping[AgentId, Collection[AgentId]]]


def _edges_at(
    scenario: Scenario, t: float | None, states: Mapping[AgentId, Sequence[float]] | None
) -> Iterable[tuple[AgentId, AgentId]]:
    if t is None and states is None:
        if not scenario.stretched_links():
            return scenario.communication
        return (e for e in scenario.communication if scenario.communicates(*e))
    return links_at(scenario, 0.0 if t is None else t, states)


def communication_graph(
    scenario: Scenario, t: float | None = None, states: Mapping[AgentId, Sequence[float]] | None = None
) -> nx.Graph:
    """G_c: one node per agent (in scenario order), one edge per communication edge.

    Without ``t``, E_c at the start as decompositions use it: under a range-limited model,
    the links within range at the initial states, less the links a kept task would stretch
    beyond range (:meth:`Scenario.stretched_links`). With ``t`` (and optionally ``states``,
    default the initial states), G_c at that time under the communication model
    (:func:`links_at`).
    """
    import networkx as nx

    g = nx.Graph(name="G_c")
    g.add_nodes_from(scenario.agent_ids)
    g.add_edges_from(_edges_at(scenario, t, states))
    return g


def neighbours(
    scenario: Scenario, t: float | None = None, states: Mapping[AgentId, Sequence[float]] | None = None
) -> dict[AgentId, set[AgentId]]:
    """G_c as the set of neighbours of each agent (agents in scenario order): the same edges
    as :func:`communication_graph`, without building a networkx graph."""
    adj: dict[AgentId, set[AgentId]] = {a: set() for a in scenario.agent_ids}
    for i, j in _edges_at(scenario, t, states):
        if i != j:
            adj[i].add(j)
            adj[j].add(i)
    return adj


def components(graph: Neighbours, order: Sequence[AgentId]) -> tuple[tuple[AgentId, ...], ...]:
    """The connected components of a graph on the agents ``order``: each in agent order,
    ordered by their first agent (a breadth-first search from each agent not yet reached)."""
    rank = {a: k for k, a in enumerate(order)}
    seen: set[AgentId] = set()
    out: list[tuple[AgentId, ...]] = []
    for start in order:
        if start in seen:
            continue
        seen.add(start)
        found, frontier = [start], [start]
        while frontier:
            nxt = []
            for u in frontier:
                for v in graph[u]:
                    if v not in seen:
                        seen.add(v)
                        found.append(v)
                        nxt.append(v)
            frontier = nxt
        out.append(tuple(sorted(found, key=rank.__getitem__)))
    return tuple(out)


def links_at(
    scenario: Scenario, t: float, states: Mapping[AgentId, Sequence[float]] | None = None
) -> list[tuple[AgentId, AgentId]]:
    """E_c at time ``t`` with the agents at ``states`` (default the initial states), in agent order.

    A scenario without a communication model keeps its edges at all times.
    """
    if scenario.network is None:
        return list(scenario.communication)
    from .communication import links_at as model_links

    keys = model_links(scenario.network, scenario.agents if states is None else states, t)
    rank = {a: k for k, a in enumerate(scenario.agent_ids)}
    pairs = [tuple(sorted(k, key=rank.__getitem__)) for k in keys]
    pairs.sort(key=lambda p: (rank[p[0]], rank[p[1]]))
    return [(p[0], p[1]) for p in pairs]


def relied_links(scenario: Scenario) -> dict[frozenset[AgentId], tuple[AgentId, AgentId, float]]:
    """The links ψ̄ relies on: every communication edge that carries a task or sub-task.

    Maps the pair {i, j} to (i, j, t_last): the pair as first written, and the latest end
    of a task on it. A link is relied on from the start until t_last: a controller needs its
    neighbour's state before a task starts, to get there in time.
    """
    out: dict[frozenset[AgentId], tuple[AgentId, AgentId, float]] = {}
    for task in scenario.tasks:
        if task.edge is None or not scenario.communicates(*task.edge):
            continue
        key = edge_key(*task.edge)
        end = task.interval[1]
        prev = out.get(key)
        if prev is None:
            out[key] = (task.edge[0], task.edge[1], end)
        elif end > prev[2]:
            out[key] = (prev[0], prev[1], end)
    return out


def task_graph(scenario: Scenario) -> nx.Graph:
    """G_ψ: an edge (i, j) per pair with collaborative tasks, a self-loop per agent with
    independent tasks; the edge attribute ``tasks`` lists the task ids on it."""
    import networkx as nx

    g = nx.Graph(name="G_psi")
    g.add_nodes_from(scenario.agent_ids)
    for task in scenario.tasks:
        u, v = (task.agent, task.agent) if task.edge is None else task.edge
        if g.has_edge(u, v):
            g.edges[u, v]["tasks"].append(task.id)
        else:
            g.add_edge(u, v, tasks=[task.id])
    return g


def is_connected(graph: nx.Graph) -> bool:
    """Whether G is connected (Assumption 1); a graph of one node is."""
    import networkx as nx

    return graph.number_of_nodes() > 0 and nx.is_connected(graph)


def shortest_path(
    graph: Neighbours, i: AgentId, j: AgentId, order: Sequence[AgentId] | Mapping[AgentId, int]
) -> list[AgentId] | None:
    """The shortest path from i to j, ties broken by agent order; None if there is none.

    A breadth-first search from j stops at the level of i; then the path is walked from i,
    each step to the first neighbour (in ``order``) one level closer to j. The search
    touches only the ball of radius dist(i, j) around j, so it stays cheap in large
    graphs when tasks join agents a few hops apart. ``order`` is the agent order, or a
    mapping agent -> rank (cheaper when many paths are searched).
    """
    if i == j:
        return [i]
    # A Mapping is taken as the rank itself (task_paths builds it once for all tasks).
    rank = order if isinstance(order, Mapping) else {a: k for k, a in enumerate(order)}
    dist = {j: 0}
    frontier = [j]
    found = False
    while frontier and not found:
        nxt = []
        for u in frontier:
            for v in graph[u]:
                if v not in dist:
                    dist[v] = dist[u] + 1
                    nxt.append(v)
                    if v == i:
                        found = True
        frontier = nxt
    if not found:
        return None
    path = [i]
    u = i
    while u != j:
        u = min((v for v in graph[u] if dist.get(v, -1) == dist[u] - 1), key=rank.__getitem__)
        path.append(u)
    return path


def task_paths(scenario: Scenario, graph: Neighbours | None = None) -> dict[str, tuple[AgentId, ...]]:
    """π_i^j for every task to decompose (on (i, j) ∉ E_c), keyed by task id.

    A task's own ``path`` (validated by :class:`Scenario`) is used when given; otherwise the
    path of :func:`path_chooser` (the deterministic shortest path; under a range the cheapest
    one over links easy to keep, module doc). Raises :class:`DisconnectedError` (exit code 2)
    naming the task and both agents when no path exists.
    """
    g = neighbours(scenario) if graph is None else graph
    paths: dict[str, tuple[AgentId, ...]] = {}
    to_decompose = {t.id for t in scenario.tasks_to_decompose()}
    choose = path_chooser(scenario, g)
    for position, task in enumerate(scenario.tasks):
        if task.id not in to_decompose:
            continue
        paths[task.id] = _path_for(task, choose, position)
    return paths


def link_weight(length: float, radius: float) -> float:
    """The cost of a link of ``length`` at the start under range ``radius`` (module doc)."""
    from .communication import RANGE_MARGIN

    rho = length / ((1.0 - RANGE_MARGIN) * radius)
    return AT_RISK_WEIGHT if rho >= 1.0 else min(1.0 / (1.0 - rho), AT_RISK_WEIGHT)


def min_links(task: Task, radius: float, most: int) -> int:
    """The fewest links L (<= ``most``) whose boxes in the range ball can add up into the task's
    set: the set meets the ball of radius L (1 - RANGE_MARGIN) R (``most`` if none does)."""
    from .communication import RANGE_MARGIN
    from .geometry import intersects
    from .predicates import Ball

    zero = [0.0] * task.predicate.dim
    for L in range(1, most + 1):
        if intersects(task.predicate, Ball(zero, L * (1.0 - RANGE_MARGIN) * radius)):
            return L
    return most


def path_chooser(scenario: Scenario, graph: Neighbours) -> Callable[[Task], list[AgentId] | None]:
    """The rule that gives a task on (i, j) its path in ``graph`` (module doc), or None."""
    rank = {a: k for k, a in enumerate(scenario.agent_ids)}
    model = scenario.network
    if model is None or model.range is None:
        # The path depends only on (i, j): worked out once per edge (tasks often share one).
        found: dict[tuple[AgentId, AgentId], list[AgentId] | None] = {}

        def plain(task: Task) -> list[AgentId] | None:
            edge: tuple[AgentId, AgentId] = task.edge  # type: ignore[assignment]
            if edge not in found:
                found[edge] = shortest_path(graph, edge[0], edge[1], rank)
            path = found[edge]
            return None if path is None else list(path)

        return plain
    from .communication import distance

    R = model.range
    weight = {edge_key(u, v): link_weight(distance(scenario.agents, u, v), R)
              for u in scenario.agent_ids for v in graph[u] if rank[u] < rank[v]}
    most = max(len(scenario.agents) - 1, 1)

    def choose(task: Task) -> list[AgentId] | None:
        assert task.edge is not None
        i, j = task.edge
        best = cheapest_path(graph, weight, i, j, rank)
        if best is None:
            return None
        need = min_links(task, R, most)
        if len(best) - 1 >= need:
            return best
        import itertools

        import networkx as nx  # only for a far task: Yen's k cheapest simple paths

        g = nx.Graph()
        g.add_nodes_from(scenario.agent_ids)
        g.add_weighted_edges_from((*sorted(k, key=rank.__getitem__), w) for k, w in weight.items())
        for path in itertools.islice(nx.shortest_simple_paths(g, i, j, weight="weight"), PATH_CANDIDATES):
            if len(path) - 1 >= need:
                return list(path)
        return best

    return choose


def cheapest_path(graph: Neighbours, weight: Mapping[frozenset[AgentId], float], i: AgentId,
                  j: AgentId, rank: Mapping[AgentId, int]) -> list[AgentId] | None:
    """The least-weight path from i to j (Dijkstra, nodes settled in (cost, agent order), so
    the result is deterministic); None if there is none."""
    import heapq

    best = {i: 0.0}
    before: dict[AgentId, AgentId] = {}
    heap = [(0.0, rank[i], i)]
    done: set[AgentId] = set()
    while heap:
        cost, _, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        if u == j:
            path = [j]
            while path[-1] != i:
                path.append(before[path[-1]])
            return path[::-1]
        for v in sorted(graph[u], key=rank.__getitem__):
            c = cost + weight[edge_key(u, v)]
            if v not in done and c < best.get(v, float("inf")):
                best[v], before[v] = c, u
                heapq.heappush(heap, (c, rank[v], v))
    return None


def _path_for(
    task: Task, choose: Callable[[Task], list[AgentId] | None], position: int
) -> tuple[AgentId, ...]:
    assert task.edge is not None
    if task.path is not None:
        return tuple(task.path)
    i, j = task.edge
    path = choose(task)
    if path is None:
        raise DisconnectedError(
            f"task {task.id} joins agents {i} and {j}, but no path of communication edges "
            f"connects them (G_c is not connected, Assumption 1)",
            f"tasks[{position}] (id {task.id}).edge",
        )
    return tuple(path)



def link_requirements(
    dim: int, ends: Iterable[tuple[AgentId, AgentId, float]], start: float, radius: float
) -> list[Task]:
    """One G_[t_1, t_last] (||e_ij|| <= radius) per relied-on link (``docs/communication.md``).

    ``ends`` lists (i, j, end) for every task on a link (a link may appear many times; its
    t_last is the latest end); ``start`` is t_1, the first end point of ψ̄. Holding these at
    every end point, with straight lines between, keeps every link within ``radius`` from
    t_1 to t_last (the norm is convex); before t_1 the line starts at x(0), where the link is
    within range since it is in G_c.
    """
    import numpy as np

    from .predicates import Ball
    from .tasks import Always

    last: dict[frozenset[AgentId], tuple[AgentId, AgentId, float]] = {}
    for i, j, end in ends:
        key = edge_key(i, j)
        prev = last.get(key)
        if prev is None:
            last[key] = (i, j, end)
        elif end > prev[2]:
            last[key] = (prev[0], prev[1], end)
    zero = np.zeros(dim)
    return [Task(Always(min(start, end), end), Ball(zero, radius), edge=(i, j),
                 id=f"{LINK_TASK_PREFIX}{i}-{j}") for i, j, end in last.values()]


def with_link_requirements(bar: Scenario, margin: float, start: float | None = None) -> Scenario:
    """ψ̄ plus one link requirement G_[start, t_last] ||e_ij|| <= (1 - margin) R per relied-on
    link (range-limited models only; ψ̄ itself otherwise, or when nothing is relied on).

    ``start`` defaults to t_1, the first instant at which ψ̄ requires anything (as the
    verifier's link check). The online controllers run ψ̄ with these from 0 (link barriers);
    the plan that ``decompose`` computes keeps them from t_1 (docs/communication.md).
    """
    model = bar.network
    if model is None or model.range is None:
        return bar
    if start is None:
        start = min((t.active_interval[0] for t in bar.tasks), default=0.0)
    needs = link_requirements(bar.dim, relied_links(bar).values(), start, (1.0 - margin) * model.range)
    return bar.with_tasks([*bar.tasks, *needs]) if needs else bar
