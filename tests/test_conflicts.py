"""Conflicting conjunctions of types 1-4 (Sec. V, Def. 2, Facts 1-4, Remark 3), found exactly."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from paper_example import paper_scenario
from stldecomp import Always, Ball, Box, Eventually, Polytope, Scenario, Task
from stldecomp.conflicts import (
    CONFLICT_TOL,
    DEFAULT_MAX_CYCLE_LENGTH,
    bounded_cycles,
    closure_depth,
    cycle_pattern,
    find_conflicts,
    intersection_depth,
    pair_pattern,
)
from stldecomp.decomposition.clarabel_backend import solve_clarabel
from stldecomp.decomposition.problem import build_problem
from stldecomp.geometry import intersection_depth as solver_intersection_depth
from stldecomp.graphs import task_paths

#: Agreement asked of the closed forms and the convex program (both compute the same depth).
DEPTH_AGREEMENT: float = 1e-6
#: A gap well above CONFLICT_TOL, used to put sets just apart or just together.
GAP: float = 1e-2


def scenario(*tasks: Task, n_agents: int = 6, comm: tuple = ((1, 2), (2, 3), (3, 1))) -> Scenario:
    agents = {i: (0.0, 0.0) for i in range(1, n_agents + 1)}
    return Scenario(name="t", dim=2, agents=agents, communication=comm, tasks=tasks)


def G(a: float, b: float, pred, edge=None, agent=None, id: str = "") -> Task:
    return Task(Always(a, b), pred, edge=edge, agent=agent, id=id)


def F(a: float, b: float, pred, edge=None, agent=None, id: str = "", at=None) -> Task:
    return Task(Eventually(a, b, at=at), pred, edge=edge, agent=agent, id=id)


def halfplane_x_at_least(x0: float, scale: float = 1.0) -> Polytope:
    """{x >= x0}, its row scaled by ``scale`` (the set does not change)."""
    return Polytope([[-scale, 0.0]], [-scale * x0])


# ---------------------------------------------------------------------------------- type 1
def test_a_G_G_pair_with_overlapping_intervals_and_disjoint_sets_is_a_type_1_conflict() -> None:
    s = scenario(G(0, 5, Ball((3, 0), 1), edge=(1, 2), id="a"), G(4, 9, Ball((-3, 0), 1), edge=(1, 2), id="b"))
    report = find_conflicts(s)
    (c,) = report.conflicts
    assert (c.kind, c.tasks, c.edge_or_cycle, c.instant) == (1, ("a", "b"), (1, 2), 4.0)
    assert 4.0 <= c.instant <= 5.0  # inside both intervals
    assert c.depth == pytest.approx(-2.0)  # the balls miss each other by 4: depth -4/2
    assert "a" in c.message and "b" in c.message and "type 1" in c.message
    assert not report.ok and report.of_kind(1) == report.conflicts


@pytest.mark.parametrize(
    ("second", "why"),
    [
        (G(6, 9, Ball((-3, 0), 1), edge=(1, 2), id="b"), "intervals do not overlap"),
        (G(4, 9, Ball((2.5, 0), 1), edge=(1, 2), id="b"), "sets meet"),
        (G(4, 9, Ball((1, 0), 1), edge=(1, 2), id="b"), "sets touch at one point"),
        (G(4, 9, Ball((-3, 0), 1), edge=(2, 1), id="b"), "on (2,1) the set is ball((3,0)) on e_12"),
    ],
)
def test_pairs_that_can_hold_together_are_not_reported(second: Task, why: str) -> None:
    first = G(0, 5, Ball((3, 0), 1) if "touch" not in why else Ball((-1, 0), 1), edge=(1, 2), id="a")
    assert find_conflicts(scenario(first, second)).ok, why


def test_a_task_on_the_reverse_edge_is_compared_through_its_reversed_set() -> None:
    """e_21 = -e_12: ball((3,0)) on e_21 is ball((-3,0)) on e_12, disjoint from ball((3,0))."""
    s = scenario(G(0, 5, Ball((3, 0), 1), edge=(1, 2), id="a"), G(0, 5, Ball((3, 0), 1), edge=(2, 1), id="b"))
    (c,) = find_conflicts(s).conflicts
    assert c.kind == 1 and c.edge_or_cycle == (1, 2) and c.instant == 0.0


@pytest.mark.parametrize("gap", [GAP, -GAP])
@pytest.mark.parametrize("row_scale", [1.0, 1e3, 1e-3])
def test_type_1_is_exact_for_half_planes_and_boxes(gap: float, row_scale: float) -> None:
    """x >= 1 + gap against the box [-1, 1]^2: disjoint iff gap > 0, whatever the row scale."""
    s = scenario(G(0, 5, Box((0, 0), (2, 2)), edge=(1, 2), id="box"),
                 G(1, 2, halfplane_x_at_least(1 + gap, row_scale), edge=(1, 2), id="half"))
    conflicts = find_conflicts(s).conflicts
    assert len(conflicts) == (1 if gap > 0 else 0)
    if conflicts:
        assert conflicts[0].depth == pytest.approx(-gap / 2, rel=1e-4)


def test_independent_tasks_of_one_agent_conflict_like_a_pair_on_an_edge() -> None:
    s = scenario(G(0, 5, Ball((3, 0), 1), agent=4, id="near"), G(2, 9, halfplane_x_at_least(10), agent=4, id="far"))
    (c,) = find_conflicts(s).conflicts
    assert (c.kind, c.tasks, c.edge_or_cycle, c.instant) == (1, ("near", "far"), (4,), 2.0)


# ---------------------------------------------------------------------------------- type 2
def test_a_G_F_pair_with_the_F_interval_inside_and_disjoint_sets_is_a_type_2_conflict() -> None:
    s = scenario(G(0, 10, Ball((3, 0), 1), edge=(1, 2), id="g"), F(2, 5, Ball((-3, 0), 1), edge=(1, 2), id="f"))
    (c,) = find_conflicts(s).conflicts
    assert (c.kind, c.tasks, c.edge_or_cycle) == (2, ("g", "f"), (1, 2))
    assert 2.0 <= c.instant <= 5.0


def test_an_F_task_that_can_hold_outside_the_G_interval_is_no_type_2_conflict() -> None:
    s = scenario(G(0, 10, Ball((3, 0), 1), edge=(1, 2), id="g"), F(8, 12, Ball((-3, 0), 1), edge=(1, 2), id="f"))
    assert find_conflicts(s).ok


def test_an_F_task_pinned_inside_the_G_interval_is_a_type_2_conflict_at_its_instant() -> None:
    s = scenario(G(0, 10, Ball((3, 0), 1), edge=(1, 2), id="g"), F(3, 3, Ball((-3, 0), 1), edge=(2, 1), id="f"))
    assert find_conflicts(s).ok  # on (2, 1) the F set is ball((3, 0)) on e_12: they meet
    s = scenario(G(0, 10, Ball((3, 0), 1), edge=(1, 2), id="g"), F(3, 3, Ball((3, 0), 1), edge=(2, 1), id="f"))
    (c,) = find_conflicts(s).conflicts
    assert (c.kind, c.instant) == (2, 3.0)


def test_two_F_tasks_pinned_to_one_instant_with_disjoint_sets_conflict_and_free_ones_do_not() -> None:
    apart = (Ball((3, 0), 1), Ball((-3, 0), 1))
    pinned = scenario(F(4, 4, apart[0], edge=(1, 2), id="f1"), F(4, 4, apart[1], edge=(1, 2), id="f2"))
    (c,) = find_conflicts(pinned).conflicts
    assert (c.kind, c.tasks, c.instant) == (1, ("f1", "f2"), 4.0)
    assert find_conflicts(scenario(F(4, 4, apart[0], edge=(1, 2)), F(5, 5, apart[1], edge=(1, 2)))).ok
    assert find_conflicts(scenario(F(0, 9, apart[0], edge=(1, 2)), F(0, 9, apart[1], edge=(1, 2)))).ok


def test_pair_patterns_follow_facts_1_and_2() -> None:
    assert pair_pattern(Always(0, 5), Always(5, 9)) == (1, 5.0)  # closed intervals meet at 5
    assert pair_pattern(Always(0, 5), Always(5.5, 9)) is None
    assert pair_pattern(Always(0, 5), Eventually(1, 4)) == (2, 4.0)  # aimed-at b by default
    assert pair_pattern(Eventually(1, 4, at=2), Always(0, 5)) == (2, 2.0)
    assert pair_pattern(Always(0, 5), Eventually(1, 6)) is None
    assert pair_pattern(Eventually(1, 6), Eventually(1, 6)) is None


# ---------------------------------------------------------------------------------- type 3
def triangle(*preds, intervals=((2, 4), (3, 6), (0, 9)), ids="abc", edges=((1, 2), (2, 3), (3, 1))) -> list[Task]:
    return [G(a, b, p, edge=e, id=i) for p, (a, b), e, i in zip(preds, intervals, edges, ids)]


def test_a_cycle_of_G_tasks_whose_relative_states_cannot_close_is_a_type_3_conflict() -> None:
    """e_12 + e_23 + e_31 = 0 (eq. 11) is impossible when every set lies near (5, 0)."""
    report = find_conflicts(scenario(*triangle(*[Box((5, 0), (1, 1))] * 3)))
    (c,) = report.conflicts
    assert (c.kind, c.tasks, c.edge_or_cycle, c.instant) == (3, ("a", "b", "c"), (1, 2, 3, 1), 3.0)
    assert 3.0 <= c.instant <= 4.0  # the common interval [3, 4]
    assert report.cycles_checked == 1 and report.combinations_checked == 1 and not report.truncated


def test_a_cycle_whose_sets_can_close_or_that_has_no_common_instant_is_not_reported() -> None:
    closing = triangle(Box((5, 0), (1, 1)), Box((-2.5, 0), (1, 1)), Box((-2.5, 0), (1, 1)))
    assert find_conflicts(scenario(*closing)).ok
    apart = triangle(*[Box((5, 0), (1, 1))] * 3, intervals=((0, 1), (2, 3), (0, 9)))
    report = find_conflicts(scenario(*apart))
    assert report.ok and report.combinations_checked == 0


def test_a_cycle_is_walked_along_its_edges_whatever_their_direction() -> None:
    # e_13 in ball((10, 0)) is e_31 in ball((-10, 0)); with e_12, e_23 near (5, 0) the cycle closes.
    tasks = triangle(Ball((5, 0), 1), Ball((5, 0), 1), Ball((10, 0), 1), edges=((1, 2), (2, 3), (1, 3)))
    assert find_conflicts(scenario(*tasks)).ok
    tasks = triangle(Ball((5, 0), 1), Ball((5, 0), 1), Ball((-10, 0), 1), edges=((1, 2), (2, 3), (1, 3)))
    (c,) = find_conflicts(scenario(*tasks)).conflicts
    assert c.kind == 3 and c.depth == pytest.approx(-(20 - 3) / 3)


@pytest.mark.parametrize("gap", [GAP, -GAP])
def test_type_3_is_exact_for_mixed_predicate_kinds(gap: float) -> None:
    """ball((5,0),1) ⊕ [-1,1]^2 spans x in [3, 7]; e_31 in {x >= -3 + gap} closes iff gap <= 0."""
    tasks = triangle(Ball((5, 0), 1), Box((0, 0), (2, 2)), halfplane_x_at_least(-3 + gap, 7.0))
    conflicts = find_conflicts(scenario(*tasks)).conflicts
    assert [c.kind for c in conflicts] == ([3] if gap > 0 else [])


def test_every_combination_of_conjuncts_around_a_cycle_is_examined() -> None:
    """Remark 3: two tasks on (1, 2) and two on (3, 1); only the combinations with a2 cannot close."""
    tasks = triangle(Box((5, 0), (1, 4)), Box((-2.5, 0), (1, 1)), Box((-2.5, 0), (1, 1)))
    tasks.append(G(0, 9, Box((5, 3), (1, 3)), edge=(1, 2), id="a2"))  # meets a on e_12
    tasks.append(G(0, 9, Box((-2.5, 0.6), (1, 1)), edge=(3, 1), id="c2"))  # meets c on e_31
    report = find_conflicts(scenario(*tasks))
    assert report.combinations_checked == 4
    assert [c.tasks for c in report.conflicts] == [("a2", "b", "c"), ("a2", "b", "c2")]
    assert [c.depth for c in report.conflicts] == pytest.approx([-0.5 / 3, -1.1 / 3])


# ---------------------------------------------------------------------------------- type 4
def test_a_cycle_with_one_F_task_inside_the_G_intervals_is_a_type_4_conflict() -> None:
    """Fact 4, condition 1: whenever the F task holds, both G tasks hold too."""
    tasks = triangle(*[Box((5, 0), (1, 1))] * 3)
    tasks[0] = F(4, 5, Box((5, 0), (1, 1)), edge=(1, 2), id="a")
    (c,) = find_conflicts(scenario(*tasks)).conflicts
    assert (c.kind, c.tasks, c.instant) == (4, ("a", "b", "c"), 5.0)
    tasks[0] = F(2, 5, Box((5, 0), (1, 1)), edge=(1, 2), id="a")  # may hold at t in [2, 3)
    assert find_conflicts(scenario(*tasks)).ok


def test_a_cycle_with_F_tasks_pinned_to_one_instant_is_a_type_4_conflict() -> None:
    """Fact 4, condition 2: F sub-tasks pinned to t̄ inside the G intervals."""
    tasks = triangle(*[Box((5, 0), (1, 1))] * 3)
    tasks[0] = F(4, 4, Box((5, 0), (1, 1)), edge=(1, 2), id="a")
    tasks[1] = F(4, 4, Box((5, 0), (1, 1)), edge=(2, 3), id="b")
    (c,) = find_conflicts(scenario(*tasks)).conflicts
    assert (c.kind, c.instant) == (4, 4.0)
    tasks[1] = F(5, 5, Box((5, 0), (1, 1)), edge=(2, 3), id="b")
    assert find_conflicts(scenario(*tasks)).ok


def test_cycle_patterns_follow_facts_3_and_4() -> None:
    assert cycle_pattern([Always(0, 5), Always(2, 9), Always(4, 6)]) == (3, 4.0)
    assert cycle_pattern([Always(0, 3), Always(2, 9), Always(4, 6)]) is None
    assert cycle_pattern([Eventually(4, 5), Always(2, 9), Always(4, 6)]) == (4, 5.0)
    assert cycle_pattern([Eventually(1, 5), Always(2, 9), Always(4, 6)]) is None
    assert cycle_pattern([Eventually(5, 5), Eventually(5, 5), Always(4, 6)]) == (4, 5.0)
    assert cycle_pattern([Eventually(4, 5), Eventually(4, 5), Always(0, 9)]) is None  # may hold apart


# ------------------------------------------------------------------------- cycles and limits
def ring(n: int) -> tuple[tuple[int, int], ...]:
    return tuple((k, k % n + 1) for k in range(1, n + 1))


def test_a_cycle_longer_than_the_limit_is_not_examined_and_the_report_says_so() -> None:
    tasks = [G(0, 5, Box((5, 0), (1, 1)), edge=e) for e in ring(6)]
    cut = find_conflicts(scenario(*tasks, comm=ring(6)), max_cycle_length=5)
    assert cut.ok and cut.truncated and cut.cycles_checked == 0
    assert "longer than 5" in cut.warnings[0] and "1-2-3-4-5-6-1" in cut.warnings[0]
    full = find_conflicts(scenario(*tasks, comm=ring(6)), max_cycle_length=6)
    assert [c.kind for c in full.conflicts] == [3] and not full.truncated and full.warnings == ()


def test_a_large_component_without_long_cycles_is_not_reported_as_cut() -> None:
    """K_{2,4}: six agents, but every cycle has four."""
    edges = [(a, k) for a in (1, 2) for k in (3, 4, 5, 6)]
    enum = bounded_cycles(edges, [1, 2, 3, 4, 5, 6], max_cycle_length=4)
    assert len(enum.cycles) == 6 and not enum.truncated
    assert all(len(c) == 4 and c[0] == 1 for c in enum.cycles)


def test_a_search_that_runs_out_of_budget_says_longer_cycles_may_exist() -> None:
    n = 9
    edges = [(i, j) for i in range(1, n + 1) for j in range(i + 1, n + 1)]  # K_9
    enum = bounded_cycles(edges, list(range(1, n + 1)), max_cycle_length=3, budget=2)
    assert enum.truncated and "may exist" in enum.warnings[0]


def _networkx_cycles(edges: list[tuple[int, int]], order: list[int], limit: int) -> list[tuple[int, ...]]:
    """The reference: networkx's length-bounded enumeration, written as bounded_cycles writes them."""
    import networkx as nx

    rank = {a: k for k, a in enumerate(order)}
    g = nx.Graph()
    g.add_edges_from((u, v) for u, v in edges if u != v)
    out = []
    for c in nx.simple_cycles(g, length_bound=limit):
        if len(c) < 3:
            continue
        k = min(range(len(c)), key=lambda i: rank[c[i]])
        c = c[k:] + c[:k]
        if rank[c[-1]] < rank[c[1]]:
            c = [c[0], *reversed(c[1:])]
        out.append(tuple(c))
    return sorted(out, key=lambda c: (len(c), [rank[a] for a in c]))


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 11).flatmap(lambda n: st.tuples(
    st.just(n), st.lists(st.tuples(st.integers(1, n), st.integers(1, n)), max_size=3 * n),
    st.permutations(list(range(1, n + 1))), st.integers(3, 7))))
def test_the_cycle_search_finds_the_cycles_networkx_finds(case) -> None:
    """Every simple cycle of at most L agents, each once and written alike, for any agent order;
    'truncated' exactly when a biconnected component holds a longer cycle."""
    import networkx as nx

    _n, edges, order, limit = case
    enum = bounded_cycles(edges, order, max_cycle_length=limit)
    assert list(enum.cycles) == _networkx_cycles(edges, order, limit)
    g = nx.Graph((u, v) for u, v in edges if u != v)
    longer = any(len(c) > limit for c in nx.simple_cycles(g))
    assert enum.truncated == longer


def test_cycles_in_two_blocks_joined_at_an_agent_and_a_bridge_are_found_apart() -> None:
    # triangles 1-2-3 and 3-4-5 share agent 3; 5-6 is a bridge; 6-7-8-9 a square
    edges = [(1, 2), (2, 3), (3, 1), (3, 4), (4, 5), (5, 3), (5, 6), (6, 7), (7, 8), (8, 9), (9, 6)]
    enum = bounded_cycles(edges, list(range(1, 10)), max_cycle_length=8)
    assert enum.cycles == ((1, 2, 3), (3, 4, 5), (6, 7, 8, 9)) and not enum.truncated


def test_independent_tasks_form_no_cycles_and_cycles_need_tasks_on_every_edge() -> None:
    tasks = [G(0, 5, Box((5, 0), (1, 1)), edge=(1, 2)), G(0, 5, Box((5, 0), (1, 1)), edge=(2, 3)),
             G(0, 5, Box((5, 0), (1, 1)), agent=1), G(0, 5, Box((5, 0), (1, 1)), agent=3)]
    report = find_conflicts(scenario(*tasks))  # (3, 1) communicates but carries no task
    assert report.ok and report.cycles_checked == 0


def test_the_default_cycle_limit_is_at_least_a_triangle() -> None:
    assert DEFAULT_MAX_CYCLE_LENGTH >= 3
    with pytest.raises(ValueError, match="at least 3"):
        bounded_cycles([(1, 2)], [1, 2], max_cycle_length=2)


# ------------------------------------------------------------------------------- exactness
def _boxes(draw: st.DrawFn, k: int) -> list[Box]:
    coords = st.floats(-10, 10, allow_nan=False)
    sizes = st.floats(0.1, 5, allow_nan=False)
    return [Box((draw(coords), draw(coords)), (draw(sizes), draw(sizes))) for _ in range(k)]


@settings(max_examples=40, deadline=None)
@given(st.data(), st.integers(2, 5))
def test_the_closed_form_for_boxes_agrees_with_the_convex_program(data: st.DataObject, k: int) -> None:
    """The same sets as polytopes (rows scaled by 3) go through the solver."""
    boxes = _boxes(data.draw, k)
    as_polytopes = [Polytope(3.0 * box.halfspaces()[0], 3.0 * box.halfspaces()[1]) for box in boxes]
    assert closure_depth(boxes) == pytest.approx(closure_depth(as_polytopes), abs=DEPTH_AGREEMENT)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=4, max_size=4), st.floats(0.1, 5), st.floats(0.1, 5))
def test_the_closed_form_for_two_balls_agrees_with_the_convex_program(c: list[float], r: float, q: float) -> None:
    p1, p2 = Ball(c[:2], r), Ball(c[2:], q)
    expected, _ = solver_intersection_depth([p1, p2])
    assert intersection_depth(p1, p2) == pytest.approx(expected, abs=DEPTH_AGREEMENT)


def test_a_closure_depth_is_a_length_of_the_sets() -> None:
    assert closure_depth([Box((1, 0), (2, 2)), Box((-1, 0), (2, 2))]) == 1.0  # both centres at depth 1
    assert closure_depth([Ball((5, 0), 1), Ball((-3, 0), 1)]) == pytest.approx(0.0)  # they just close
    assert closure_depth([Ball((5, 0), 1), Ball((-5, 0), 0.5), halfplane_x_at_least(-1)]) > 0
    assert CONFLICT_TOL < GAP


# ---------------------------------------------------------------------------- paper example
def _psi_bar(scenario: Scenario, problem, x: np.ndarray) -> Scenario:
    """ψ̄ as decompose builds it: kept tasks as they are, each decomposed task by its boxes."""
    subs = {}
    for sub in problem.subtasks:
        subs.setdefault(sub.parent, []).append(
            Task(sub.operator, Box(x[sub.p], np.maximum(x[sub.nu], 1e-12)), edge=sub.edge, id=sub.id,
                 parent=sub.parent, path=sub.path))
    tasks = [t for task in scenario.tasks for t in subs.get(task.id, [task])]
    return scenario.with_tasks(tasks)


def test_the_paper_task_has_no_conflicts() -> None:
    report = find_conflicts(paper_scenario())
    assert report.ok and not report.truncated and report.cycles_checked > 0


def test_the_paper_decomposition_without_conflict_constraints_has_the_conflicts_of_issue_6() -> None:
    """Sub-tasks on (4,6), (5,6), (1,2), (6,8) clash with the kept tasks there (type 1), and
    the cycle 1-4-6-5 of G tasks over [10, 15] cannot close (type 3)."""
    s = paper_scenario()
    problem = build_problem(s, task_paths(s))
    sol = solve_clarabel(problem)
    x = sol.x
    assert sol.solved
    report = find_conflicts(_psi_bar(s, problem, x))
    type_1 = report.of_kind(1)
    assert {frozenset(c.edge_or_cycle) for c in type_1} == {frozenset(e) for e in [(4, 6), (5, 6), (1, 2), (6, 8)]}
    for c in type_1:
        (lo, hi) = (10, 15) if {4, 5} & set(c.edge_or_cycle) else (25, 28)
        assert lo <= c.instant <= hi
    type_3 = report.of_kind(3)
    assert type_3 and all(set(c.edge_or_cycle) == {1, 4, 5, 6} and 10 <= c.instant <= 15 for c in type_3)
    assert set(report.conflicts) == set(type_1) | set(type_3)


def test_a_report_is_plain_data_and_text() -> None:
    report = find_conflicts(scenario(*triangle(*[Box((5, 0), (1, 1))] * 3)))
    data = json.loads(json.dumps(report.to_dict()))
    assert data["conflicts"][0]["kind"] == 3 and data["conflicts"][0]["edge_or_cycle"] == [1, 2, 3, 1]
    assert data["truncated"] is False and data["max_cycle_length"] == DEFAULT_MAX_CYCLE_LENGTH
    assert "type 3" in report.format() and "1 conflicting" in report.format()
