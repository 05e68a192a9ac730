"""Range-limited and time-varying communication: the scenario model, G_c over time, check."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
import yaml

from stldecomp import Always, Ball, Scenario, Task, check, cli
from stldecomp.communication import Communication, LinkEvent, links_at
from stldecomp.graphs import communication_graph, relied_links
from stldecomp.graphs import links_at as graph_links_at
from stldecomp.scenario import load_scenario, parse_scenario
from stldecomp.schema import dump_scenario

HEAD = """\
name: c
dim: 2
agents: {1: [0, 0], 2: [1, 0], 3: [2, 0], 4: [5, 0]}
tasks:
  - {id: far, edge: [1, 3], always: [2, 10], ball: {center: [2, 0], radius: 0.5}}
"""


def scenario_text(comm: str) -> str:
    return HEAD + "communication: " + comm + "\n"


def write(tmp_path, text):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


def test_list_form_has_no_model_and_never_changes():
    s = parse_scenario(yaml.safe_load(scenario_text("[[1, 2], [2, 3]]")))
    assert s.network is None
    assert graph_links_at(s, 100.0, {1: (0, 0), 2: (50, 0), 3: (99, 0), 4: (0, 1)}) == [(1, 2), (2, 3)]


def test_range_without_edges_lets_every_pair_in_range_talk():
    s = parse_scenario(yaml.safe_load(scenario_text("{range: 1.5}")))
    assert s.communication == ((1, 2), (2, 3))  # 1-3 is 2 apart, 4 is far from all
    assert [t.id for t in s.tasks_to_decompose()] == ["far"]
    moved = {1: (0, 0), 2: (1, 0), 3: (1.2, 0), 4: (2.5, 0)}
    assert graph_links_at(s, 0.0, moved) == [(1, 2), (1, 3), (2, 3), (2, 4), (3, 4)]


def test_listed_edges_talk_only_in_range():
    s = parse_scenario(yaml.safe_load(scenario_text("{edges: [[1, 2], [1, 3], [3, 4]], range: 1.5}")))
    assert s.communication == ((1, 2),)
    near = {1: (0, 0), 2: (1, 0), 3: (1.4, 0), 4: (2.0, 0)}
    assert graph_links_at(s, 0.0, near) == [(1, 2), (1, 3), (3, 4)]  # 2-3 is in range but not listed


def test_events_drop_and_add_links_at_their_time():
    model = Communication(edges=((1, 2), (2, 3)), events=(
        LinkEvent(4.0, drop=((2, 3),)), LinkEvent(6.0, add=((2, 3), (1, 3)))))
    x = {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)}
    keys = lambda t: sorted(tuple(sorted(k)) for k in links_at(model, x, t))
    assert keys(3.999) == [(1, 2), (2, 3)]
    assert keys(4.0) == [(1, 2)]
    assert keys(6.0) == [(1, 2), (1, 3), (2, 3)]


def test_every_pair_model_scales_with_a_kd_tree():
    x = {k: (0.1 * k, 0.0) for k in range(200)}
    keys = links_at(Communication(range=0.25), x, 0.0)
    # neighbours 1 and 2 apart (0.1, 0.2 <= 0.25), up to rounding of 0.1 k
    assert len(keys) == 199 + 198


def test_the_mapping_round_trips(tmp_path):
    text = scenario_text(textwrap.dedent("""\
        {edges: [[1, 2], [2, 3]], range: 1.5, events: [{at: 4, drop: [[2, 3]]}, {at: 6.5, add: [[2, 3]]}]}"""))
    s = load_scenario(write(tmp_path, text))
    again = parse_scenario(yaml.safe_load(dump_scenario(s)))
    assert again == s and again.network == s.network
    assert again.network.events[1] == LinkEvent(6.5, add=((2, 3),))


BAD = [
    ("{}", "communication", "at least one of 'edges' and 'range'"),
    ("{range: 0}", "communication.range", "expected a number > 0"),
    ("{range: 2, reach: 3}", "communication", "unknown key 'reach'"),
    ("{edges: [[1, 9]]}", "communication.edges[0]", "unknown agent 9"),
    ("{edges: [[1, 1]]}", "communication.edges[0]", "self-loop"),
    ("{edges: [[1, 2], [2, 1]]}", "communication.edges[1]", "listed twice"),
    ("{edges: [[1, 2]], events: [{at: 4, drop: [[2, 3]]}]}", "communication.events[0].drop[0]",
     "cannot drop link [2, 3]: it does not exist at t=4"),
    ("{range: 2, events: [{at: 4, drop: [[1, 2]]}, {at: 5, drop: [[2, 1]]}]}",
     "communication.events[1].drop[0]", "cannot drop link [2, 1]"),
    ("{edges: [[1, 2]], events: [{at: 4, add: [[1, 2]]}]}", "communication.events[0].add[0]",
     "cannot add link [1, 2]: it exists already"),
    ("{range: 2, events: [{at: 11, drop: [[1, 2]]}]}", "communication.events[0].at",
     "within the horizon of ψ (10)"),
    ("{range: 2, events: [{at: 0, drop: [[1, 2]]}]}", "communication.events[0].at", "after the start"),
    ("{range: 2, events: [{at: 3}]}", "communication.events[0]", "expected 'drop' or 'add'"),
    ("{range: 2, events: [{at: 5, drop: [[1, 2]]}, {at: 3, add: [[1, 2]]}]}", "communication.events",
     "in the order of their times"),
    ("{range: 2, events: [{drop: [[1, 2]]}]}", "communication.events[0]", "missing required key 'at'"),
]


@pytest.mark.parametrize("comm, where, expected", BAD, ids=[b[0] for b in BAD])
def test_invalid_communication_is_named_and_exits_2(tmp_path, capsys, comm, where, expected):
    path = write(tmp_path, scenario_text(comm))
    with pytest.raises(Exception) as info:
        load_scenario(path)
    assert info.value.where == where and expected in info.value.message
    assert cli.main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Traceback" not in err


def test_a_kept_task_beyond_range_is_decomposed_and_its_link_not_used():
    # agents 1 and 2 are within range, but their task asks them 3 apart with R = 1.5
    s = Scenario("s", 2, {1: (0, 0), 2: (1, 0), 3: (0.5, 0.8)},
                 Communication(range=1.5),
                 (Task(Always(0, 5), Ball((3.0, 0.0), 0.5), edge=(1, 2), id="stretch"),))
    assert s.communication == ((1, 2), (1, 3), (2, 3))
    assert s.stretched_links() == ((1, 2),)
    assert [t.id for t in s.tasks_to_decompose()] == ["stretch"]
    assert not communication_graph(s).has_edge(1, 2)
    report = check(s)
    assert [f.kind for f in report.findings if not f.blocking] == ["link_stretched"]


def test_relied_links_carry_tasks_until_their_last_end():
    s = Scenario("s", 2, {1: (0, 0), 2: (1, 0), 3: (2, 0)}, ((1, 2), (2, 3)),
                 (Task(Always(0, 5), Ball((1.0, 0.0), 0.5), edge=(1, 2)),
                  Task(Always(6, 9), Ball((1.0, 0.0), 0.5), edge=(2, 1)),
                  Task(Always(0, 5), Ball((2.0, 0.0), 0.5), edge=(1, 3))))
    assert relied_links(s) == {frozenset((1, 2)): (1, 2, 9.0)}


def test_check_names_links_at_risk_and_dropped_links(tmp_path):
    text = HEAD.replace("[1, 0], 3: [2, 0]", "[1.47, 0], 3: [2.4, 0]") + (
        "communication: {range: 1.5, events: [{at: 5, drop: [[2, 3]]}]}\n")
    report = check(load_scenario(write(tmp_path, text)))
    kinds = {f.kind: f for f in report.findings}
    assert "link_at_risk" in kinds and "edge [1, 2]" == kinds["link_at_risk"].where
    assert "dropped at t=5" in kinds["link_dropped"].message
    assert report.to_dict()["communication_model"].startswith("every pair; range R = 1.5")


# ----------------------------------------------------------------- connectivity-aware decomposition
def line_team(comm):
    """Four agents 1.2 apart on a line and a fifth above agent 1; a task 4 apart on [1, 4]."""
    return Scenario("line", 2, {1: (0, 0), 2: (1.2, 0), 3: (2.4, 0), 4: (3.6, 0), 5: (0, 1.2)}, comm,
                    (Task(Always(5, 10), Ball((4.0, 0.0), 0.6), edge=(1, 4), id="far"),
                     Task(Always(5, 10), Ball((0.0, 1.0), 0.3), edge=(1, 5), id="up")),
                    max_speed=1.0)


def test_sub_task_boxes_lie_in_the_range_ball_and_the_witness_keeps_relied_links():
    from stldecomp import decompose
    from stldecomp.communication import RANGE_MARGIN

    R = 1.5
    s = line_team(Communication(range=R))
    d = decompose(s)
    assert d.verdict.ok and any("stay within range" in c for c in d.verdict.checked)
    for sub in d.subtasks:
        corners = sub.predicate.vertices()
        assert max(float(np.linalg.norm(c)) for c in corners) <= (1 - RANGE_MARGIN) * R + 1e-12
    for i, j, end in relied_links(d.scenario).values():
        for t, pos in d.witness.items():
            if t <= end:
                assert np.linalg.norm(np.subtract(pos[j], pos[i])) <= R


def test_without_the_range_the_same_decomposition_stretches_a_link():
    from stldecomp import decompose

    static = line_team(((1, 2), (2, 3), (3, 4), (1, 5)))
    boxes = [sub.predicate for sub in decompose(static).subtasks]
    assert max(float(np.linalg.norm(c)) for b in boxes for c in b.vertices()) > 1.5


def test_verify_rejects_a_sub_task_box_beyond_range():
    from dataclasses import replace

    from stldecomp import Box, decompose, verify

    s = line_team(Communication(range=1.5))
    bar = decompose(s).scenario
    tasks = [replace(t, predicate=Box(np.asarray(t.predicate.center) * 1.2, t.predicate.size))
             if t.parent else t for t in bar.tasks]
    verdict = verify(s, bar.with_tasks(tasks), conflicts=False)
    assert not verdict.ok and any("beyond range" in r for r in verdict.reasons)


def test_a_task_that_cannot_keep_its_links_is_infeasible_and_named():
    from stldecomp import InfeasibleError, decompose

    # 1 and 4 must be 4.4 apart but only two hops of at most 1.5 join them
    s = Scenario("short", 2, {1: (0, 0), 2: (1.2, 0), 4: (2.4, 0)}, Communication(range=1.5),
                 (Task(Always(5, 10), Ball((4.4, 0.0), 0.3), edge=(1, 4), id="too_far"),))
    with pytest.raises(InfeasibleError) as info:
        decompose(s)
    assert "too_far" in str(info.value)


def test_paths_under_a_range_prefer_links_that_are_easy_to_keep():
    from stldecomp import decompose

    # 1-2-3 is the shortest path, over two links at 0.95 of the range a decomposition keeps;
    # 1-4-5-3 has one more link, each well inside it: the cheaper path to keep.
    agents = {1: (0.0, 0.0), 2: (0.9, 0.0), 3: (1.8, 0.0), 4: (0.6, 0.3), 5: (1.2, 0.3)}
    task = Task(Always(5, 10), Ball((1.8, 0.0), 0.3), edge=(1, 3), id="far")
    s = Scenario("keep", 2, agents, Communication(range=1.0), (task,))
    assert communication_graph(s).has_edge(1, 2) and communication_graph(s).has_edge(2, 3)
    d = decompose(s)
    assert d.paths["far"] == (1, 4, 5, 3) and d.verdict.ok
    # without a range the rule is the plain shortest path
    plain = Scenario("plain", 2, agents, tuple(communication_graph(s).edges), (task,))
    assert decompose(plain).paths["far"] == (1, 2, 3)


def test_a_far_task_under_a_range_gets_a_path_with_enough_links():
    from stldecomp import decompose
    from stldecomp.errors import InfeasibleError
    from stldecomp.graphs import min_links

    agents = {1: (0.0, 0.0), 2: (0.5, 0.0), 3: (1.0, 0.0), 4: (0.25, 0.4), 5: (0.75, 0.4)}
    far = Task(Always(5, 10), Ball((1.5, 0.0), 0.1), edge=(1, 3), id="far")
    s = Scenario("reach", 2, agents, Communication(range=0.6), (far,))
    # |e_13| >= 1.4 needs 3 links of at most 0.95 * 0.6 = 0.57
    assert min_links(far, 0.6, 4) == 3
    d = decompose(s)
    assert len(d.paths["far"]) - 1 == 3 and d.verdict.ok
    # the shortest path (2 links) cannot hold it: what paths used to give
    with pytest.raises(InfeasibleError):
        decompose(s.with_tasks([Task(far.operator, far.predicate, edge=(1, 3), id="far", path=(1, 2, 3))]))


def test_the_plan_of_decompose_keeps_relied_links_within_range():
    from stldecomp import decompose
    from stldecomp.communication import LINK_BARRIER_MARGIN
    from stldecomp.plan import check_plan

    # The deepest point of the kept task's set is 1.5 apart, beyond R = 1: a plan of ψ̄ alone
    # would sit there and break the link it relies on; the plan keeps it within the barrier.
    s = Scenario("reach", 2, {1: (0.0, 0.0), 2: (0.9, 0.0)}, Communication(range=1.0),
                 (Task(Always(2, 6), Ball((1.5, 0.0), 0.7), edge=(1, 2), id="wide"),))
    d = decompose(s)
    p = d.plan
    gap = np.linalg.norm(p.positions[:, 1] - p.positions[:, 0], axis=1)
    assert gap.max() <= (1.0 - LINK_BARRIER_MARGIN) * 1.0 + 1e-12
    assert check_plan(d.scenario, p).ok and p.depth > 0.05
    from stldecomp.plan import make_plan

    assert np.linalg.norm(np.diff(make_plan(d.scenario).positions[-1], axis=0)) > 1.0  # ψ̄ alone
