"""Random but realistic scenarios for studies and benchmarks, satisfiable by construction.

:func:`generate_scenario` builds a team of ``agents`` agents in 2-D or 3-D:

* **Initial states** uniform in a square (cube) whose side grows as N^(1/n), so that the
  density, and with it the neighbourhood of an agent, does not depend on N.
* **Communication graph G_c**: the random geometric graph on the initial states (agents
  closer than a radius talk to each other), with the radius chosen for a mean degree of
  :data:`MEAN_DEGREE`; any remaining components are joined deterministically by their
  closest pairs of agents (Borůvka rounds), so G_c is connected (Assumption 1). Built with a
  k-d tree, O(N log N).
* **A hidden feasible formation**: for each of the phases in :data:`PHASES` every agent gets a
  target position w_i (the initial state plus a bounded displacement). Every task's set is
  centred near the target relative state w_j - w_i (or the target w_i of an independent task)
  and contains it with room to spare. So ψ is satisfiable (stay at the formation during each
  phase; the moves between phases fit in the time between them at :data:`MAX_SPEED`), every
  decomposition program has a feasible point (boxes around the formation's relative states),
  and the formation is a witness that the conflict constraints of Sec. V can be met.
* **Tasks**, in the proportions of :data:`TASK_MIX`: collaborative tasks between agents 2 to
  4 hops apart in G_c (they need decomposition), collaborative tasks on communication edges,
  independent tasks, and second conjuncts on edges that already have a task (conjunctions,
  Remark 1). G and F operators are mixed, F sometimes with ``at``; predicates are balls,
  boxes and bounded polytopes, and for independent tasks also half-planes (unbounded sets are
  never given to a task that needs decomposition, which would make eq. 12 unbounded).
* With ``cycles=True``, also structures that exercise the conflict constraints of Sec. V:
  triangles of tasks whose paths close a cycle in G_ψ̄ with a common instant (type 3), and
  G tasks on the communication edges of other tasks' paths with overlapping intervals
  (shared edges, types 1 and 2). Without it such structures still appear by chance in large
  scenarios, because paths of random tasks share edges.

The same arguments give the same scenario, and the same saved file byte for byte: all
randomness comes from one ``numpy.random.Generator`` seeded with ``seed``.

>>> from stldecomp.generate import generate_scenario
>>> s = generate_scenario(20, seed=1)
>>> s.dim, len(s.agents), len(s.tasks)
(2, 20, 40)
>>> len(s.tasks_to_decompose()) > 0
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .predicates import Ball, Box, Polytope, Predicate
from .scenario import DEFAULT_MAX_SPEED, Scenario
from .tasks import Always, Eventually, Task, TemporalOperator

__all__ = [
    "FEASIBLE_MOVE",
    "FEASIBLE_SPEED",
    "MAX_SPEED",
    "MEAN_DEGREE",
    "MOVE",
    "PHASES",
    "SPACING",
    "TASKS_PER_AGENT",
    "TASK_MIX",
    "TIME_STEP",
    "check_fits_in_memory",
    "communication_edges",
    "generate_scenario",
]

#: Mean distance between an agent and its nearest neighbours at the start: the initial
#: states fill a square (cube) of side SPACING * N^(1/n).
SPACING: float = 10.0
#: Expected number of communication neighbours of an agent in the random geometric graph.
MEAN_DEGREE: float = 6.0
#: The time windows [A, B] of the hidden formations; every task's interval lies in one.
PHASES: tuple[tuple[float, float], ...] = ((10.0, 20.0), (30.0, 40.0))
#: Interval end points and ``at`` instants are multiples of this (within each phase window).
TIME_STEP: float = 1.0
#: Largest displacement of an agent's target from its initial state, and between the
#: targets of two consecutive phases.
MOVE: float = 0.3 * SPACING
#: The input bound written to the scenario: four times the speed needed to follow the hidden
#: formation (MOVE over the 10 time units before and between the phases).
MAX_SPEED: float = 4.0 * MOVE / 10.0
#: ``feasible=True``: the input bound written to the scenario (the controller's default).
FEASIBLE_SPEED: float = DEFAULT_MAX_SPEED
#: ``feasible=True``: largest displacement of an agent's formation from its initial state and
#: between consecutive formations (the agents start anywhere near, not at, the formation).
FEASIBLE_MOVE: float = 2.0 * SPACING
#: Number of tasks per agent when ``tasks`` is not given.
TASKS_PER_AGENT: int = 2
#: Fractions of the tasks: multi-hop collaborative (to decompose), on communication edges,
#: independent, and second conjuncts on an edge that already has a task.
TASK_MIX: dict[str, float] = {"far": 0.4, "edge": 0.2, "independent": 0.3, "conjunction": 0.1}
#: Hop counts of the random walks that choose the agents of a multi-hop task.
HOPS: tuple[int, ...] = (2, 3, 4)
#: Fraction of extra tasks (relative to the task count) in cycle and shared-edge structures
#: when ``cycles=True``.
CYCLE_SHARE: float = 0.15
#: Number of polytope shapes (and half-plane directions) drawn per scenario; each polytope
#: task uses one of them, translated to its place.
SHAPES: int = 16
#: Coordinates are rounded to this many decimals, so that files stay readable.
DECIMALS: int = 3

_PREDICATE_WEIGHTS = {"ball": 0.4, "box": 0.35, "halfspaces": 0.25}
_INDEPENDENT_WEIGHTS = {"ball": 0.3, "box": 0.25, "halfspaces": 0.2, "halfplane": 0.25}


def _graph_radius(dim: int) -> float:
    """The radius of the geometric graph for a mean degree MEAN_DEGREE at unit density."""
    unit_ball = math.pi ** (dim / 2) / math.gamma(dim / 2 + 1)
    return SPACING * (MEAN_DEGREE / unit_ball) ** (1.0 / dim)


def communication_edges(positions: NDArray[np.float64], radius: float) -> NDArray[np.int64]:
    """Edges (i, j), i < j, of a connected random geometric graph on ``positions``.

    All pairs closer than ``radius``, then, while the graph has several components, every
    component is joined to its nearest other component by its closest pair of points
    (Borůvka rounds on the minimum spanning forest of the components; each round at least
    halves their number). Rows are sorted; indices are positions in ``positions``.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n_points = positions.shape[0]
    tree = cKDTree(positions)
    edges = tree.query_pairs(radius, output_type="ndarray").astype(np.int64)
    extra: list[NDArray[np.int64]] = []
    while n_points > 1:
        all_edges = np.vstack([edges, *extra]) if extra else edges
        graph = coo_matrix(
            (np.ones(len(all_edges)), (all_edges[:, 0], all_edges[:, 1])), shape=(n_points, n_points)
        )
        count, labels = connected_components(graph, directed=False)
        if count == 1:
            break
        extra.append(_join_components(tree, positions, labels, count))
    result = np.vstack([edges, *extra]) if extra else edges
    result = np.sort(result, axis=1)
    result = np.unique(result, axis=0)
    return result


def _join_components(tree, positions, labels, count) -> NDArray[np.int64]:  # type: ignore[no-untyped-def]
    """One Borůvka round: for each component but the largest, its shortest edge out."""
    sizes = np.bincount(labels, minlength=count)
    largest = int(np.argmax(sizes))
    links = []
    for comp in range(count):
        if comp == largest:
            continue
        members = np.flatnonzero(labels == comp)
        k = min(len(positions), len(members) + 1)
        best: tuple[float, int, int] | None = None
        while best is None:
            dist, idx = tree.query(positions[members], k=k)
            dist, idx = dist.reshape(len(members), -1), idx.reshape(len(members), -1)
            outside = labels[idx] != comp
            if outside.any():
                d = np.where(outside, dist, np.inf)
                flat = int(np.argmin(d))
                row, col = divmod(flat, d.shape[1])
                best = (float(d[row, col]), int(members[row]), int(idx[row, col]))
            else:
                k = min(len(positions), 2 * k)
        links.append((best[1], best[2]))
    return np.asarray(links, dtype=np.int64).reshape(-1, 2)


@dataclass(frozen=True)
class _Team:
    """The geometry a scenario is drawn from: states, G_c in CSR form, hidden formations."""

    x0: NDArray[np.float64]  # (N, n) initial states
    edges: NDArray[np.int64]  # (E, 2), i < j
    indptr: NDArray[np.int64]
    neighbours: NDArray[np.int64]
    formations: NDArray[np.float64]  # (phases, N, n) target positions w_i per phase
    windows: tuple[tuple[float, float], ...] = PHASES  # [A, B] of each phase

    @property
    def degree(self) -> NDArray[np.int64]:
        return np.diff(self.indptr)

    def adjacent(self, i: NDArray[np.int64], j: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Whether (i, j) is a communication edge, vectorised."""
        n = self.x0.shape[0]
        keys = self.edges[:, 0] * n + self.edges[:, 1]
        query = np.minimum(i, j) * n + np.maximum(i, j)
        pos = np.searchsorted(keys, query)
        pos = np.minimum(pos, max(len(keys) - 1, 0))
        return (len(keys) > 0) & (keys[pos] == query) if len(keys) else np.zeros(len(i), bool)


def _csr(n: int, edges: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    both = np.vstack([edges, edges[:, ::-1]]) if len(edges) else np.zeros((0, 2), np.int64)
    order = np.lexsort((both[:, 1], both[:, 0]))
    both = both[order]
    indptr = np.zeros(n + 1, np.int64)
    np.add.at(indptr, both[:, 0] + 1, 1)
    return np.cumsum(indptr), both[:, 1].copy()


def _random_unit(rng: np.random.Generator, count: int, dim: int) -> NDArray[np.float64]:
    v = rng.normal(size=(count, dim))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _in_ball(rng: np.random.Generator, count: int, dim: int, radius: float) -> NDArray[np.float64]:
    """Points uniform in the ball of ``radius`` around 0."""
    r = radius * rng.random(count) ** (1.0 / dim)
    return _random_unit(rng, count, dim) * r[:, None]


def _team(rng: np.random.Generator, agents: int, dim: int, feasible: bool = False) -> _Team:
    side = SPACING * agents ** (1.0 / dim)
    x0 = np.round(rng.random((agents, dim)) * side, DECIMALS)
    edges = communication_edges(x0, _graph_radius(dim)) if agents > 1 else np.zeros((0, 2), np.int64)
    indptr, neighbours = _csr(agents, edges)
    move = FEASIBLE_MOVE if feasible else MOVE
    steps = np.stack([_in_ball(rng, agents, dim, move) for _ in PHASES])
    formations = x0[None, :, :] + np.cumsum(steps, axis=0)
    if not feasible:
        return _Team(x0, edges, indptr, neighbours, formations)
    return _Team(x0, edges, indptr, neighbours, formations, _feasible_windows(x0, formations))


def _feasible_windows(x0: NDArray[np.float64], formations: NDArray[np.float64]) -> tuple[tuple[float, float], ...]:
    """Phase windows that begin after every agent can reach its formation at half speed.

    Window p starts TIME_STEP after the end of the previous one (or after 0) plus the time the
    slowest agent needs at FEASIBLE_SPEED / 2 (∞-norm, the input bound's norm) to go from its
    previous formation (or its initial state) to formation p, rounded up to TIME_STEP; it
    lasts as long as the corresponding window of PHASES.
    """
    windows = []
    end, before = 0.0, x0
    for (lo, hi), target in zip(PHASES, formations):
        travel = float(np.max(np.abs(target - before))) / (0.5 * FEASIBLE_SPEED)
        start = end + TIME_STEP * (math.ceil(travel / TIME_STEP) + 1)
        windows.append((start, start + (hi - lo)))
        end, before = start + (hi - lo), target
    return tuple(windows)


def _far_pairs(
    rng: np.random.Generator, team: _Team, count: int, source: int | None = None
) -> NDArray[np.int64]:
    """``count`` pairs (i, j) joined by a random walk of 2-4 hops but not by an edge of G_c.

    The walks start at random agents, or all at ``source``; a walk does not step straight
    back where it came from when it has another way. Fewer pairs come back when 20 rounds of
    walks do not find enough (in graphs of diameter 1).
    """
    n = team.x0.shape[0]
    deg = team.degree
    found: list[NDArray[np.int64]] = []
    missing = count
    for _ in range(20):
        if missing <= 0:
            break
        tries = 2 * missing + 8
        src = rng.integers(0, n, tries) if source is None else np.full(tries, source, np.int64)
        hops = rng.choice(np.asarray(HOPS), tries)
        node = src.copy()
        prev = np.full(tries, -1)
        for step in range(max(HOPS)):
            walking = hops > step
            d = deg[node]
            pick = team.indptr[node] + np.floor(rng.random(tries) * np.maximum(d, 1)).astype(np.int64)
            nxt = team.neighbours[np.minimum(pick, len(team.neighbours) - 1)] if len(team.neighbours) else node
            # Do not step straight back where the walk came from when there is another way.
            back = (nxt == prev) & (d > 1)
            pick2 = team.indptr[node] + (pick - team.indptr[node] + 1) % np.maximum(d, 1)
            nxt = np.where(back, team.neighbours[np.minimum(pick2, len(team.neighbours) - 1)]
                           if len(team.neighbours) else node, nxt)
            moved = walking & (d > 0)
            prev = np.where(moved, node, prev)
            node = np.where(moved, nxt, node)
        ok = (node != src) & ~team.adjacent(src, node)
        pairs = np.stack([src[ok], node[ok]], axis=1)[:missing]
        found.append(pairs)
        missing -= len(pairs)
    return np.vstack(found) if found else np.zeros((0, 2), np.int64)


def _edge_pairs(rng: np.random.Generator, team: _Team, count: int) -> NDArray[np.int64]:
    """``count`` communication edges in a random direction."""
    if len(team.edges) == 0 or count <= 0:
        return np.zeros((0, 2), np.int64)
    pick = team.edges[rng.integers(0, len(team.edges), count)]
    flip = rng.random(count) < 0.5
    return np.where(flip[:, None], pick[:, ::-1], pick)


class _Shapes:
    """Polytope shapes around the origin and half-plane directions, drawn once per scenario.

    A bounded shape is a randomly rotated box with one or two corners cut off, written with
    unit normals; the origin lies inside it with ``margin`` to every facet. Tasks translate a
    shape to their place (b + A c), so the expensive checks of :class:`Polytope` (interior,
    boundedness, vertices) are done once per shape.
    """

    def __init__(self, rng: np.random.Generator, dim: int) -> None:
        self.polytopes: list[tuple[Polytope, float]] = []
        for _ in range(SHAPES):
            rot, _r = np.linalg.qr(rng.normal(size=(dim, dim)))
            half = SPACING * rng.uniform(0.2, 0.5, dim)
            normals = np.vstack([rot.T, -rot.T])
            offsets = np.concatenate([half, half])
            cuts = _random_unit(rng, int(rng.integers(1, 3)), dim)
            support = np.abs(cuts @ rot) @ half  # support of the rotated box in each cut direction
            cut_at = support * rng.uniform(0.55, 0.9, len(cuts))
            A = np.round(np.vstack([normals, cuts]), DECIMALS)
            A /= np.linalg.norm(A, axis=1, keepdims=True)
            b = np.concatenate([offsets, cut_at])
            shape = Polytope(A, b)
            shape.vertices()  # computed once here, carried over to every translated copy
            self.polytopes.append((shape, float(np.min(b))))
        directions = np.round(_random_unit(rng, SHAPES, dim), DECIMALS)
        self.halfplanes = [Polytope(a[None, :], [0.0]) for a in directions]
        for plane in self.halfplanes:
            assert not plane.is_bounded  # likewise cached for the copies


def _round(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.round(v, DECIMALS) + 0.0  # + 0.0 turns -0.0 into 0.0


def _predicate(rng: np.random.Generator, kind: str, target: NDArray[np.float64], shapes: _Shapes) -> Predicate:
    """A set of ``kind`` that contains ``target`` with room, sized like inter-agent distances."""
    dim = target.size
    if kind == "ball":
        radius = round(SPACING * rng.uniform(0.2, 0.5), DECIMALS)
        return Ball(_round(target + _in_ball(rng, 1, dim, 0.5 * radius)[0]), radius)
    if kind == "box":
        size = _round(SPACING * rng.uniform(0.4, 1.0, dim))
        return Box(_round(target + rng.uniform(-0.25, 0.25, dim) * size), size)
    if kind == "halfspaces":
        shape, margin = shapes.polytopes[int(rng.integers(0, len(shapes.polytopes)))]
        return shape.translated(_round(target + _in_ball(rng, 1, dim, 0.3 * margin)[0]))
    if kind == "halfplane":
        # {a z <= a c}, c = target + room * a: the target has room ~ |a|^2 room to the line.
        plane = shapes.halfplanes[int(rng.integers(0, len(shapes.halfplanes)))]
        a = np.asarray(plane.A[0])
        return plane.translated(_round(target + SPACING * rng.uniform(0.2, 1.0) * a))
    raise ValueError(kind)


def _operator(rng: np.random.Generator, phase: int, always: bool,
              windows: tuple[tuple[float, float], ...] = PHASES) -> TemporalOperator:
    """G_[a,b] or F_[a,b] (``at`` half of the time) inside the window of ``phase``.

    End points and ``at`` are whole multiples of TIME_STEP, as in mission specifications
    (and as in the paper's example); a starts in the first half of the window and the
    interval is at least TIME_STEP long.
    """
    lo, hi = windows[phase]
    steps = round((hi - lo) / TIME_STEP)
    first = int(rng.integers(0, steps // 2 + 1))
    last = int(rng.integers(first + 1, steps + 1))
    a, b = lo + first * TIME_STEP, lo + last * TIME_STEP
    if always:
        return Always(a, b)
    if rng.random() < 0.5:
        return Eventually(a, b, at=lo + int(rng.integers(first, last + 1)) * TIME_STEP)
    return Eventually(a, b)


def _choose(rng: np.random.Generator, weights: dict[str, float]) -> str:
    keys = list(weights)
    p = np.asarray([weights[k] for k in keys])
    return keys[int(rng.choice(len(keys), p=p / p.sum()))]


class _TaskMaker:
    """Makes tasks whose sets contain the hidden formation's target states, with unique ids."""

    def __init__(self, rng: np.random.Generator, team: _Team, ids: list[int], shapes: _Shapes) -> None:
        self.rng, self.team, self.ids, self.shapes = rng, team, ids, shapes
        self.counts: dict[tuple[int, ...], int] = {}
        self.tasks: list[Task] = []
        self.edge_of: list[tuple[int, int]] = []  # pairs of the collaborative tasks made so far

    def _id(self, agents: tuple[int, ...]) -> str:
        k = self.counts.get(agents, 0) + 1
        self.counts[agents] = k
        base = "phi_" + "_".join(str(a) for a in agents)
        # "_c<k>" for the k-th conjunct: "phi_43_9_3" would be ambiguous with agents 43, 9, 3.
        return base if k == 1 else f"{base}_c{k}"

    def edge_task(self, i: int, j: int, phase: int | None = None,
                  operator: TemporalOperator | None = None) -> Task:
        """A task on e_ij whose set contains w_j - w_i of ``phase`` (random when None)."""
        rng = self.rng
        phase = int(rng.integers(0, len(PHASES))) if phase is None else phase
        op = _operator(rng, phase, bool(rng.random() < 0.6), self.team.windows) if operator is None else operator
        w = self.team.formations[phase]
        pred = _predicate(rng, _choose(rng, _PREDICATE_WEIGHTS), w[j] - w[i], self.shapes)
        a, b = self.ids[i], self.ids[j]
        task = Task(op, pred, edge=(a, b), id=self._id((a, b)))
        self.tasks.append(task)
        self.edge_of.append((i, j))
        return task

    def independent_task(self, i: int) -> Task:
        rng = self.rng
        phase = int(rng.integers(0, len(PHASES)))
        always = bool(rng.random() < 0.4)
        pred = _predicate(rng, _choose(rng, _INDEPENDENT_WEIGHTS), self.team.formations[phase][i],
                          self.shapes)
        a = self.ids[i]
        task = Task(_operator(rng, phase, always, self.team.windows), pred, agent=a, id=self._id((a,)))
        self.tasks.append(task)
        return task


def _counts(total: int, can_far: bool, can_edge: bool) -> dict[str, int]:
    mix = dict(TASK_MIX)
    if not can_far:
        mix["edge"] += mix.pop("far")
    if not can_edge:
        mix = {"independent": 1.0}
    keys = list(mix)
    raw = np.asarray([mix[k] for k in keys]) / sum(mix.values()) * total
    counts = np.floor(raw).astype(int)
    for k in np.argsort(-(raw - counts), kind="stable")[: total - counts.sum()]:
        counts[k] += 1
    out = {k: int(c) for k, c in zip(keys, counts)}
    return {k: out.get(k, 0) for k in ("far", "edge", "independent", "conjunction")}


def _cycle_structures(maker: _TaskMaker, team: _Team, count: int) -> None:
    """Triangles of G tasks with a common instant (type 3) and G/F tasks on path edges (types 1, 2).

    A triangle is i -> j (a multi-hop walk), j -> k (another walk from j) and k -> i, all
    G over one interval, so the sub-tasks of the three close a cycle of G_ψ̄ at every instant
    of it. A shared edge is a multi-hop task from i with a G or F task on a communication
    edge (i, r) next to it, over an overlapping interval: after decomposition the path of
    the first task often runs over (i, r) as well.
    """
    rng = maker.rng
    made, attempts = 0, 0
    while made < count and attempts < 20 * count:
        attempts += 1
        phase = int(rng.integers(0, len(PHASES)))
        shared = _operator(rng, phase, True, team.windows)
        first = _far_pairs(rng, team, 1)
        if len(first) == 0:
            return
        i, j = int(first[0, 0]), int(first[0, 1])
        if rng.random() < 0.5:
            second = _far_pairs(rng, team, 1, source=j)
            if len(second) == 0 or int(second[0, 1]) == i:
                continue
            k = int(second[0, 1])
            for u, v in ((i, j), (j, k), (k, i)):
                maker.edge_task(u, v, phase=phase, operator=shared)
            made += 3
        else:
            nbrs = team.neighbours[team.indptr[i]:team.indptr[i + 1]]
            r = int(nbrs[int(rng.integers(0, len(nbrs)))])
            maker.edge_task(i, j, phase=phase, operator=shared)
            a, b = shared.a, shared.b
            other = Always(a, b) if rng.random() < 0.6 else Eventually(a, b, at=b)
            maker.edge_task(i, r, phase=phase, operator=other)
            made += 2


#: Memory one agent and one task take at most while a scenario is generated and written
#: (measured with tracemalloc: about 10 KB per task and 4 KB per agent, peak, at 2,000 agents).
BYTES_PER_AGENT: int = 4096
BYTES_PER_TASK: int = 12288


def _available_memory() -> int | None:
    """Bytes of memory available to this process now (MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        import os

        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def check_fits_in_memory(agents: int, tasks: int, available: int | None = None) -> None:
    """Refuse a size whose generation would not fit in the memory available (ValueError).

    The need is estimated as ``BYTES_PER_AGENT * agents + BYTES_PER_TASK * tasks`` and
    compared with half the available memory (``available``, default: MemAvailable now), so
    that ``generate --agents 100000000`` stops at once with the numbers instead of swapping.
    """
    need = BYTES_PER_AGENT * agents + BYTES_PER_TASK * tasks
    have = _available_memory() if available is None else available
    if have is not None and need > have // 2:
        raise ValueError(f"{agents} agents and {tasks} tasks need about {need / 2**30:.3g} GiB "
                         f"of memory, more than half of the {have / 2**30:.3g} GiB available; "
                         f"generate fewer")


def generate_scenario(
    agents: int,
    dim: int = 2,
    seed: int = 0,
    tasks: int | None = None,
    cycles: bool = False,
    feasible: bool = False,
) -> Scenario:
    """A random connected team of ``agents`` agents in ``dim`` dimensions with a satisfiable ψ.

    Parameters
    ----------
    agents : number of agents N >= 1, named 1..N.
    dim : state dimension n (2 or 3 are the intended cases; any n >= 1 works).
    seed : seed of the ``numpy.random.Generator`` all randomness comes from.
    tasks : number of tasks M; default ``TASKS_PER_AGENT * agents``. With ``cycles=True``
        about ``CYCLE_SHARE * M`` more tasks are added in cycle and shared-edge structures.
    cycles : add task triangles that close cycles in G_ψ̄ and tasks on the edges of other
        tasks' paths (the conflicting-conjunction patterns of Sec. V, types 1-3).
    feasible : satisfiable at the speed bound by construction, with room: ``max_speed`` is
        FEASIBLE_SPEED, the hidden formations lie up to FEASIBLE_MOVE from the initial states
        (and from each other), and every phase window begins after the slowest agent can
        reach its formation at half the speed bound (:func:`_feasible_windows`). Then
        moving straight at <= v/2 to each formation and holding it satisfies ψ; the name
        gets ``-feasible``.

    Returns
    -------
    Scenario
        Named ``generated-<N>-<n>d-s<seed>`` (``-cycles`` appended when set), with
        ``max_speed = MAX_SPEED``. Its tasks are satisfiable by construction (see the module
        docstring), so its decomposition program is feasible.

    Raises
    ------
    ValueError
        If ``agents < 1``, ``dim < 1`` or ``tasks < 0``, or if the scenario would not fit in
        the memory available (:func:`check_fits_in_memory`).
    """
    if agents < 1:
        raise ValueError(f"a scenario needs at least one agent, got {agents}")
    if dim < 1:
        raise ValueError(f"dim must be >= 1, got {dim}")
    total = TASKS_PER_AGENT * agents if tasks is None else int(tasks)
    if total < 0:
        raise ValueError(f"tasks must be >= 0, got {tasks}")
    check_fits_in_memory(agents, total)
    if seed < 0:  # numpy said only "expected non-negative integer"
        raise ValueError(f"seed must be >= 0, got {seed}")
    rng = np.random.default_rng(seed)
    team = _team(rng, agents, dim, feasible)
    shapes = _Shapes(rng, dim)
    ids = list(range(1, agents + 1))
    maker = _TaskMaker(rng, team, ids, shapes)

    far = _far_pairs(rng, team, max(1, int(TASK_MIX["far"] * total))) if len(team.edges) else np.zeros((0, 2), np.int64)
    counts = _counts(total, can_far=len(far) > 0, can_edge=len(team.edges) > 0)
    for i, j in far[: counts["far"]]:
        maker.edge_task(int(i), int(j))
    for i, j in _edge_pairs(rng, team, counts["edge"] + max(0, counts["far"] - len(far))):
        maker.edge_task(int(i), int(j))
    for i in rng.integers(0, agents, counts["independent"]):
        maker.independent_task(int(i))
    for _ in range(counts["conjunction"]):
        if not maker.edge_of:
            break
        i, j = maker.edge_of[int(rng.integers(0, len(maker.edge_of)))]
        maker.edge_task(i, j)
    if cycles and len(team.edges) and agents >= 3:
        _cycle_structures(maker, team, math.ceil(CYCLE_SHARE * max(total, 1)))

    name = f"generated-{agents}-{dim}d-s{seed}" + ("-cycles" if cycles else "") + \
        ("-feasible" if feasible else "")
    return Scenario(
        name=name,
        dim=dim,
        agents={a: tuple(float(v) for v in team.x0[k]) for k, a in enumerate(ids)},
        communication=tuple((ids[int(i)], ids[int(j)]) for i, j in team.edges),
        tasks=tuple(maker.tasks),
        max_speed=FEASIBLE_SPEED if feasible else MAX_SPEED,
    )
