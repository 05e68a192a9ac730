"""Hypothesis strategies for random scenarios: connected graphs, predicates, tasks, conjunctions.

Every scenario drawn by :func:`scenarios` is satisfiable by construction: a random formation
y (one point per agent) is drawn first, and every set is placed so that it contains the
formation's relative state y_j - y_i (collaborative task on (i, j)) or y_i (independent task)
with room to spare. So ψ has no conflicting conjunctions (Sec. V), every conjunction on one
edge has a common point, and eq. 12 is feasible; a property that fails on a drawn scenario
is a fault of the code, not of the draw. Use::

    @given(scenarios(dims=(3,), unbounded=True))
    def test_something(scenario): ...
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from stldecomp import Always, Ball, Box, Eventually, Polytope, Scenario, Task
from stldecomp.plan import PLAN_SPEED_MARGIN
from stldecomp.predicates import Ellipsoid, Predicate

__all__ = [
    "COORDINATE_RANGE",
    "PREDICATE_KINDS",
    "SCENARIO_KINDS",
    "balls",
    "boxes",
    "connected_graphs",
    "coordinates",
    "ellipsoids",
    "half_spaces",
    "polytopes",
    "predicates",
    "scenarios",
    "temporal_operators",
]

#: The bounded predicate kinds of the original three (as in scenario files); "halfspace"
#: (unbounded) is opt-in.
PREDICATE_KINDS: tuple[str, ...] = ("ball", "box", "halfspaces")
#: The bounded kinds random scenarios (and the formulas of test_stl_text) draw from: those and
#: the ellipsoid.
SCENARIO_KINDS: tuple[str, ...] = (*PREDICATE_KINDS, "ellipsoid")
#: Formation points and initial states lie in [-COORDINATE_RANGE, COORDINATE_RANGE]^n.
COORDINATE_RANGE: float = 20.0
#: Sizes of the drawn sets (radii, half-sides, facet offsets from the anchor point).
SET_SIZE: tuple[float, float] = (0.5, 5.0)
#: Time range of interval starts and largest interval length. Starts are > 0 so that no task
#: constrains the initial states (which are drawn independently of the formation).
TIME_START: tuple[float, float] = (1.0, 20.0)
TIME_LENGTH: float = 10.0
#: The scenarios' max_speed: the formation is reachable from any initial state (2 COORDINATE_RANGE
#: per component) before the first interval starts, at the plan's speed (1 - μ) v, with 5 % room.
REACH_SPEED: float = 1.05 * 2.0 * COORDINATE_RANGE / (TIME_START[0] * (1.0 - PLAN_SPEED_MARGIN))


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def coordinates(dim: int, bound: float = COORDINATE_RANGE) -> st.SearchStrategy[np.ndarray]:
    """Points of [-bound, bound]^dim."""
    return st.lists(_floats(-bound, bound), min_size=dim, max_size=dim).map(np.array)


def _unit_vectors(dim: int) -> st.SearchStrategy[np.ndarray]:
    return (st.lists(_floats(-1.0, 1.0), min_size=dim, max_size=dim).map(np.array)
            .filter(lambda v: np.linalg.norm(v) > 0.1).map(lambda v: v / np.linalg.norm(v)))


@st.composite
def connected_graphs(
    draw: st.DrawFn, min_agents: int = 3, max_agents: int = 7
) -> tuple[list[int], list[tuple[int, int]]]:
    """Agents 1..N and the edges of a connected graph that is not complete (N >= 3).

    A random spanning tree (each agent joins a random earlier one, in a random labelling)
    plus random extra edges, always leaving at least one pair of agents that cannot talk.
    """
    n = draw(st.integers(max(min_agents, 3), max(max_agents, 3)))
    labels = draw(st.permutations(list(range(1, n + 1))))
    edges: set[frozenset[int]] = set()
    for k in range(1, n):
        parent = draw(st.integers(0, k - 1))
        edges.add(frozenset((labels[parent], labels[k])))
    non_edges = sorted(tuple(sorted(p)) for p in _pairs(n) if frozenset(p) not in edges)
    extra = draw(st.lists(st.sampled_from(non_edges), unique=True, max_size=len(non_edges) - 1))
    edges.update(frozenset(e) for e in extra)
    oriented = []
    for e in sorted(tuple(sorted(e)) for e in edges):
        flip = draw(st.booleans())
        oriented.append((e[1], e[0]) if flip else e)
    return list(range(1, n + 1)), oriented


def _pairs(n: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(1, n + 1) for j in range(i + 1, n + 1)]


def _offset(draw: st.DrawFn, dim: int) -> np.ndarray:
    """A shift in [-1/2, 1/2]^n, scaled by the caller to keep the anchor well inside."""
    return np.array(draw(st.lists(_floats(-0.5, 0.5), min_size=dim, max_size=dim)))


@st.composite
def balls(draw: st.DrawFn, anchor: np.ndarray) -> Ball:
    """A ball that contains ``anchor`` at depth >= r/2."""
    r = draw(_floats(*SET_SIZE))
    return Ball(anchor + _offset(draw, anchor.size) * r / np.sqrt(anchor.size), r)


@st.composite
def boxes(draw: st.DrawFn, anchor: np.ndarray) -> Box:
    """A box that contains ``anchor`` at depth >= a quarter of its smallest side."""
    size = 2.0 * np.array(draw(st.lists(_floats(*SET_SIZE), min_size=anchor.size, max_size=anchor.size)))
    return Box(anchor + _offset(draw, anchor.size) * size / 2.0, size)


@st.composite
def polytopes(draw: st.DrawFn, anchor: np.ndarray) -> Polytope:
    """A bounded polytope {A z <= b} that contains ``anchor`` at depth >= 1/4.

    Its unit normals include e_1, ..., e_n and -(1, ..., 1)/√n, which positively span R^n
    (so the polytope is bounded), plus up to three random ones; each facet lies at a distance
    in SET_SIZE from a point near ``anchor``.
    """
    n = anchor.size
    normals = [*np.eye(n), -np.ones(n) / np.sqrt(n)]
    normals += draw(st.lists(_unit_vectors(n), max_size=3))
    A = np.array(normals)
    offsets = np.array(draw(st.lists(_floats(*SET_SIZE), min_size=len(A), max_size=len(A))))
    # |a . shift| <= ||shift||_2 <= √3 / 8 < 1/4 for unit a and n <= 3
    centre = anchor + _offset(draw, n) / 4.0
    return Polytope(A, A @ centre + offsets)


@st.composite
def half_spaces(draw: st.DrawFn, anchor: np.ndarray) -> Polytope:
    """An unbounded half-space {a . z <= b} that contains ``anchor`` at depth in SET_SIZE."""
    a = draw(_unit_vectors(anchor.size))
    return Polytope(a[None, :], [float(a @ anchor) + draw(_floats(*SET_SIZE))])


@st.composite
def rotations(draw: st.DrawFn, dim: int) -> np.ndarray:
    """An orthogonal matrix (the Q of the QR factorisation of a random, well-conditioned matrix)."""
    m = np.array(draw(st.lists(_floats(-1.0, 1.0), min_size=dim * dim, max_size=dim * dim))).reshape(dim, dim)
    m = m + 2.0 * np.eye(dim)  # diagonally dominant: invertible
    q, _ = np.linalg.qr(m)
    return q


@st.composite
def ellipsoids(draw: st.DrawFn, anchor: np.ndarray) -> Ellipsoid:
    """An ellipsoid with random axes (semi-axes in SET_SIZE, tilted at random) that contains
    ``anchor`` at depth >= ρ/2, ρ its smallest semi-axis."""
    n = anchor.size
    axes = np.array(draw(st.lists(_floats(*SET_SIZE), min_size=n, max_size=n)))
    rot = draw(rotations(n)) if draw(st.booleans()) else np.eye(n)  # also axis-aligned ones
    Q = rot @ np.diag(1.0 / axes**2) @ rot.T
    # h is 1-Lipschitz with max ρ at the centre: a centre within ρ/2 of the anchor
    return Ellipsoid(anchor + _offset(draw, n) * float(np.min(axes)) / np.sqrt(n), (Q + Q.T) / 2.0)


_KINDS = {"ball": balls, "box": boxes, "halfspaces": polytopes, "ellipsoid": ellipsoids,
          "halfspace": half_spaces}


def predicates(anchor: np.ndarray, kinds: tuple[str, ...] = PREDICATE_KINDS) -> st.SearchStrategy[Predicate]:
    """A predicate of one of ``kinds`` ("ball", "box", "halfspaces", "ellipsoid", "halfspace")
    containing ``anchor``."""
    return st.one_of(*[_KINDS[k](anchor) for k in kinds])


@st.composite
def temporal_operators(draw: st.DrawFn) -> Always | Eventually:
    """G_[a,b] or F_[a,b], the latter with or without its instant ``at`` in [a, b]."""
    a = draw(_floats(*TIME_START))
    b = a + draw(_floats(0.0, TIME_LENGTH))
    if draw(st.booleans()):
        return Always(a, b)
    if draw(st.booleans()):
        return Eventually(a, b)
    at = min(max(a + draw(_floats(0.0, 1.0)) * (b - a), a), b)
    return Eventually(a, b, at=at)


@st.composite
def scenarios(
    draw: st.DrawFn,
    dims: tuple[int, ...] = (2, 3),
    kinds: tuple[str, ...] = SCENARIO_KINDS,
    max_agents: int = 7,
    max_decomposed_edges: int = 3,
    max_conjuncts: int = 3,
    unbounded: bool = False,
) -> Scenario:
    """A satisfiable scenario with at least one task to decompose.

    Tasks: on 1..``max_decomposed_edges`` pairs that cannot communicate, 1..``max_conjuncts``
    tasks each (conjunctions, Remark 1), in a random direction; up to two tasks on
    communication edges and up to two independent tasks (kept as they are). With
    ``unbounded`` the tasks to decompose may also have half-space sets, and the scenario sets
    a ``max_distance`` large enough for the formation (so eq. 12 is bounded and feasible).
    ``max_speed`` lets every agent reach the formation before any interval starts.
    """
    dim = draw(st.sampled_from(dims))
    agents, edges = draw(connected_graphs(max_agents=max_agents))
    formation = {i: draw(coordinates(dim)) for i in agents}
    initial = {i: tuple(draw(coordinates(dim))) for i in agents}
    comm = {frozenset(e) for e in edges}
    far = [p for p in _pairs(len(agents)) if frozenset(p) not in comm]
    far_kinds = (*kinds, "halfspace") if unbounded else kinds
    tasks: list[Task] = []

    def edge_task(i: int, j: int, kinds_here: tuple[str, ...]) -> Task:
        anchor = formation[j] - formation[i]
        return Task(draw(temporal_operators()), draw(predicates(anchor, kinds_here)), edge=(i, j))

    pairs = draw(st.lists(st.sampled_from(far), min_size=1, max_size=max_decomposed_edges, unique=True))
    for pair in pairs:
        i, j = pair[::-1] if draw(st.booleans()) else pair
        for _ in range(draw(st.integers(1, max_conjuncts))):
            tasks.append(edge_task(i, j, far_kinds))
    for e in draw(st.lists(st.sampled_from(edges), max_size=2, unique=True)):
        tasks.append(edge_task(*e, kinds))
    for i in draw(st.lists(st.sampled_from(agents), max_size=2)):
        tasks.append(Task(draw(temporal_operators()), draw(predicates(formation[i], kinds)), agent=i))
    order = draw(st.permutations(range(len(tasks))))
    # every relative state of the formation is within 2 COORDINATE_RANGE per component
    max_distance = draw(_floats(2.5 * COORDINATE_RANGE, 4.0 * COORDINATE_RANGE)) if unbounded else None
    return Scenario(
        name="random", dim=dim, agents=initial, communication=tuple(edges),
        tasks=tuple(tasks[k] for k in order), max_distance=max_distance, max_speed=REACH_SPEED,
    )
