"""generate_scenario: random, reproducible, connected, satisfiable scenarios (issue 5)."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp import Polytope, decompose, load_scenario
from stldecomp.generate import HOPS, PHASES, communication_edges, generate_scenario
from stldecomp.graphs import communication_graph
from stldecomp.satisfiability import joint_satisfiability

SEED = 3
#: Small teams keep the decomposition tests fast.
SMALL = 24


def _hops(scenario, i, j) -> int:
    return nx.shortest_path_length(communication_graph(scenario), i, j)


def test_the_same_seed_gives_the_same_scenario_and_the_same_file_bytes(tmp_path) -> None:
    a = generate_scenario(60, seed=SEED, cycles=True)
    b = generate_scenario(60, seed=SEED, cycles=True)
    assert a == b
    a.save(tmp_path / "a.yaml")
    b.save(tmp_path / "b.yaml")
    assert (tmp_path / "a.yaml").read_bytes() == (tmp_path / "b.yaml").read_bytes()


def test_a_saved_scenario_loads_back_equal(tmp_path) -> None:
    s = generate_scenario(40, dim=3, seed=SEED)
    s.save(tmp_path / "s.yaml")
    assert load_scenario(tmp_path / "s.yaml") == s


def test_different_seeds_give_different_scenarios() -> None:
    a, b = generate_scenario(30, seed=1), generate_scenario(30, seed=2)
    assert a.agents != b.agents
    assert a.tasks != b.tasks


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("agents", [2, 7, 50, 400])
def test_the_communication_graph_is_connected(agents: int, dim: int) -> None:
    s = generate_scenario(agents, dim=dim, seed=SEED)
    assert nx.is_connected(communication_graph(s))


def test_far_apart_clusters_are_joined_by_their_closest_pair() -> None:
    """A radius below the clusters' distance leaves three components; the join connects them."""
    rng = np.random.default_rng(SEED)
    clusters = [rng.random((20, 2)) + offset for offset in ([0, 0], [50, 0], [0, 80])]
    points = np.vstack(clusters)
    edges = communication_edges(points, radius=0.5)
    g = nx.Graph()
    g.add_nodes_from(range(len(points)))
    g.add_edges_from(map(tuple, edges))
    assert nx.is_connected(g)
    long = [(i, j) for i, j in edges if np.linalg.norm(points[i] - points[j]) > 0.5]
    assert len(long) == 2  # a spanning tree of the three clusters
    # every pair closer than the radius is an edge
    close = {(i, j) for i in range(len(points)) for j in range(i + 1, len(points))
             if np.linalg.norm(points[i] - points[j]) <= 0.5}
    assert close <= {tuple(e) for e in edges.tolist()}


def test_communication_edges_are_the_geometric_graph_when_it_is_connected() -> None:
    points = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    assert communication_edges(points, radius=1.01).tolist() == [[0, 1], [1, 2], [2, 3]]


@pytest.mark.parametrize("dim", [2, 3])
def test_multi_hop_tasks_need_decomposition_and_join_agents_two_to_four_hops_apart(dim: int) -> None:
    s = generate_scenario(200, dim=dim, seed=SEED)
    to_decompose = s.tasks_to_decompose()
    assert len(to_decompose) >= 0.3 * len(s.tasks)
    for task in to_decompose:
        assert not s.communicates(*task.edge)
        assert 2 <= _hops(s, *task.edge) <= max(HOPS)
        assert task.predicate.is_bounded  # an unbounded set would make eq. 12 unbounded


def test_the_tasks_mix_operators_predicates_conjunctions_and_kinds_of_task() -> None:
    s = generate_scenario(200, seed=SEED)
    kinds = {t.predicate.kind for t in s.tasks}
    assert kinds == {"ball", "box", "halfspaces"}
    assert any(t.is_always for t in s.tasks) and any(t.is_eventually for t in s.tasks)
    assert any(t.is_eventually and t.operator.at is not None for t in s.tasks)
    assert any(t.is_eventually and t.operator.at is None for t in s.tasks)
    assert any(t.edge is None for t in s.tasks)
    assert any(t.edge is not None and s.communicates(*t.edge) for t in s.tasks)
    per_pair: dict[frozenset, int] = {}
    for t in s.tasks:
        if t.edge is not None:
            per_pair[frozenset(t.edge)] = per_pair.get(frozenset(t.edge), 0) + 1
    assert max(per_pair.values()) >= 2  # conjunctions on an edge (Remark 1)
    half_planes = [t for t in s.tasks if isinstance(t.predicate, Polytope) and not t.predicate.is_bounded]
    assert half_planes and all(t.edge is None for t in half_planes)
    assert any(isinstance(t.predicate, Polytope) and t.predicate.is_bounded for t in s.tasks)


def test_every_interval_lies_in_one_phase_within_the_horizon() -> None:
    s = generate_scenario(150, seed=SEED, cycles=True)
    for t in s.tasks:
        a, b = t.interval
        assert a < b
        assert any(lo <= a and b <= hi for lo, hi in PHASES)
    assert s.horizon <= PHASES[-1][1]
    assert len({s.task(t.id).id for t in s.tasks}) == len(s.tasks)


@pytest.mark.parametrize("dim,cycles", [(2, False), (2, True), (3, False), (3, True)])
def test_a_generated_task_is_satisfiable_with_room(dim: int, cycles: bool) -> None:
    """The hidden formation satisfies every task with room: ψ is jointly satisfiable, depth > 0."""
    s = generate_scenario(SMALL, dim=dim, seed=SEED, cycles=cycles)
    sat = joint_satisfiability(s)
    assert sat.satisfiable and not sat.degenerate
    assert sat.depth > 0


@pytest.mark.parametrize("dim,cycles", [(2, False), (2, True), (3, False)])
def test_a_generated_scenario_decomposes_and_verifies(dim: int, cycles: bool) -> None:
    s = generate_scenario(SMALL, dim=dim, seed=SEED, cycles=cycles)
    d = decompose(s)
    assert d.verdict.ok, d.verdict.format()
    assert set(d.paths) == {t.id for t in s.tasks_to_decompose()}
    assert all(s.communicates(*t.edge) for t in d.scenario.tasks if t.edge is not None)


def test_cycles_add_triangles_of_always_tasks_with_a_common_instant() -> None:
    s = generate_scenario(80, seed=SEED, cycles=True)
    plain = generate_scenario(80, seed=SEED)
    assert len(s.tasks) > len(plain.tasks)
    g_tasks = [t for t in s.tasks if t.edge is not None and t.is_always]
    by_pair: dict[frozenset, list] = {}
    for t in g_tasks:
        by_pair.setdefault(frozenset(t.edge), []).append(t)
    triangles = 0
    for pair, tasks in by_pair.items():
        i, j = tuple(pair)
        for k in s.agents:
            if k in pair:
                continue
            rest = by_pair.get(frozenset((j, k)), []), by_pair.get(frozenset((k, i)), [])
            for t in tasks:
                for u in rest[0]:
                    for v in rest[1]:
                        if max(t.interval[0], u.interval[0], v.interval[0]) <= min(
                                t.interval[1], u.interval[1], v.interval[1]):
                            triangles += 1
    assert triangles > 0


def test_a_single_agent_gets_independent_tasks_only() -> None:
    s = generate_scenario(1, seed=SEED)
    assert s.communication == ()
    assert s.tasks and all(t.edge is None for t in s.tasks)


def test_two_agents_have_nothing_to_decompose() -> None:
    s = generate_scenario(2, seed=SEED, tasks=10)
    assert len(s.tasks) == 10
    assert s.tasks_to_decompose() == ()


def test_the_task_count_is_respected() -> None:
    assert len(generate_scenario(50, seed=SEED, tasks=17).tasks) == 17
    assert len(generate_scenario(50, seed=SEED, tasks=0).tasks) == 0


@pytest.mark.parametrize("kwargs", [{"agents": 0}, {"agents": 5, "dim": 0}, {"agents": 5, "tasks": -1}])
def test_invalid_arguments_are_rejected(kwargs) -> None:
    with pytest.raises(ValueError):
        generate_scenario(**kwargs)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), agents=st.integers(3, 40), dim=st.sampled_from([2, 3]))
def test_any_seed_gives_a_connected_valid_scenario(seed: int, agents: int, dim: int) -> None:
    s = generate_scenario(agents, dim=dim, seed=seed)
    assert nx.is_connected(communication_graph(s))
    assert len(s.tasks) == 2 * agents
    assert s.max_speed is not None and s.max_speed > 0


def test_a_translated_or_flipped_polytope_equals_the_one_built_from_its_inequalities() -> None:
    """The generator places polytope shapes by translation; the cached facts must carry over."""
    shape = Polytope([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0]], [1, 1, 1, 1, 1.5])
    shape.vertices()
    offset = np.array([3.0, -4.0])
    moved = shape.translated(offset)
    rebuilt = Polytope(shape.A, np.asarray(shape.b) + np.asarray(shape.A) @ offset)
    assert moved == rebuilt
    np.testing.assert_allclose(moved.vertices(), rebuilt.vertices())
    assert moved.is_bounded and np.all(moved.h(moved.interior_point) > 0)
    flipped = shape.flip()
    assert flipped == Polytope(-np.asarray(shape.A), shape.b)
    np.testing.assert_allclose(flipped.vertices(), Polytope(-np.asarray(shape.A), shape.b).vertices())
    assert np.all(flipped.h(flipped.interior_point) > 0)
    half_plane = Polytope([[0.0, -1.0]], [0.0])
    assert not half_plane.translated([1.0, 2.0]).is_bounded
    assert half_plane.translated([1.0, 2.0]).contains([0.0, 2.5])  # y >= 0 moved up by 2
    assert not half_plane.translated([1.0, 2.0]).contains([0.0, 1.5])


def test_a_one_dimensional_polytope_has_its_interval_ends_as_vertices() -> None:
    assert Polytope([[1.0], [-2.0]], [3.0, 4.0]).vertices().tolist() == [[-2.0], [3.0]]


def test_the_generate_command_writes_the_scenario_of_its_seed(tmp_path) -> None:
    from stldecomp.cli import main

    out = tmp_path / "g.yaml"
    assert main(["generate", "--agents", "30", "--dim", "3", "--seed", "5", "--cycles", "-o", str(out)]) == 0
    assert load_scenario(out) == generate_scenario(30, dim=3, seed=5, cycles=True)
    assert main(["generate", "--agents", "0", "-o", str(tmp_path / "none.yaml")]) == 2
    assert not (tmp_path / "none.yaml").exists()
