"""Graphs and paths (Sec. IV-A)."""

from __future__ import annotations

import itertools

import networkx as nx
import pytest

from paper_example import paper_scenario
from stldecomp import Always, Ball, DisconnectedError, Scenario, Task
from stldecomp.graphs import communication_graph, shortest_path, task_graph, task_paths


def test_paper_paths_are_the_papers() -> None:
    paths = task_paths(paper_scenario())
    assert paths == {"phi_58": (5, 6, 8), "phi_52": (5, 1, 2), "phi_43": (4, 1, 3),
                     "phi_47": (4, 6, 7), "phi_23": (2, 1, 3), "phi_87": (8, 6, 7)}


def test_ties_are_broken_by_agent_order_not_edge_order() -> None:
    # 1 -> 4 has two shortest paths, via 2 and via 3; the one via the earlier agent wins.
    for comm in (((1, 2), (2, 4), (1, 3), (3, 4)), ((3, 4), (1, 3), (2, 4), (1, 2))):
        s = Scenario(name="diamond", dim=2, agents={1: (0, 0), 2: (1, 1), 3: (1, -1), 4: (2, 0)},
                     communication=comm)
        assert shortest_path(communication_graph(s), 1, 4, s.agent_ids) == [1, 2, 4]


def test_shortest_path_matches_networkx_length() -> None:
    g = nx.random_geometric_graph(60, 0.25, seed=3)
    g = g.subgraph(max(nx.connected_components(g), key=len)).copy()
    nodes = list(g.nodes)
    for i, j in [(nodes[0], nodes[-1]), (nodes[3], nodes[10])]:
        p = shortest_path(g, i, j, nodes)
        assert len(p) == nx.shortest_path_length(g, i, j) + 1
        assert all(g.has_edge(a, b) for a, b in itertools.pairwise(p))


def test_user_fixed_path_is_used() -> None:
    s = paper_scenario()
    tasks = [Task(t.operator, t.predicate, edge=t.edge, id=t.id, path=(5, 1, 4, 6, 8))
             if t.id == "phi_58" else t for t in s.tasks]
    assert task_paths(s.with_tasks(tasks))["phi_58"] == (5, 1, 4, 6, 8)


def test_disconnected_agents_name_the_task_and_both_agents() -> None:
    s = Scenario(name="split", dim=2, agents={1: (0, 0), 2: (1, 0), 3: (5, 0)},
                 communication=((1, 2),),
                 tasks=(Task(Always(0, 1), Ball((4, 0), 1), edge=(1, 3), id="far"),))
    with pytest.raises(DisconnectedError, match=r"far.*1 and 3") as info:
        task_paths(s)
    assert info.value.exit_code == 2


def test_task_graph_has_self_loops_for_independent_tasks() -> None:
    g = task_graph(paper_scenario())
    assert g.has_edge(6, 6) and g.has_edge(1, 1)
    assert sorted(g.edges[6, 6]["tasks"]) == ["phi_6_x", "phi_6_y", "phi_6_y0"]
