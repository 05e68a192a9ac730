"""``check``: tasks on non-communication edges need decomposition; G/G pairs with overlapping
intervals and disjoint sets are conflicts of type 1 (Sec. V, Fact 1)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stldecomp import Always, Ball, Box, Eventually, Polytope, Scenario, Task, check, load_scenario
from stldecomp.check import CheckReport, Finding

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_8_agents.yaml"

AGENTS = {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0), 4: (3.0, 0.0)}
LINE = ((1, 2), (2, 3))


def scenario(*tasks: Task, communication=LINE, agents=AGENTS) -> Scenario:
    return Scenario("s", 2, agents, communication, tasks)


def g(a, b, pred, **where) -> Task:
    return Task(Always(a, b), pred, **where)


def test_the_paper_example_needs_six_decompositions():
    report = check(load_scenario(EXAMPLE))
    assert report.agents == (1, 2, 3, 4, 5, 6, 7, 8)
    assert report.connected and report.components == ((1, 2, 3, 4, 5, 6, 7, 8),)
    assert set(report.needs_decomposition) == {
        "phi_58", "phi_52", "phi_43", "phi_47", "phi_23", "phi_87"
    }
    assert report.conflicts == ()
    assert not report.ready and report.exit_code == 1
    assert report.task_status(report.tasks[4]) == "communication edge"  # phi_64 on [4, 6]
    assert report.task_status(report.tasks[6]) == "independent"


def test_tasks_on_communication_edges_and_agents_are_ready():
    report = check(scenario(
        g(0, 5, Ball((1.0, 0.0), 1.0), edge=(1, 2)),
        g(0, 5, Ball((-1.0, 0.0), 1.0), edge=(3, 2)),  # [3, 2] is the edge [2, 3] reversed
        Task(Eventually(0, 5), Polytope([[-1.0, 0.0]], [-5.0]), agent=4),
    ))
    assert report.ready and report.exit_code == 0
    assert report.findings == () and report.needs_decomposition == ()


def test_a_task_between_two_hops_needs_decomposition():
    report = check(scenario(g(0, 5, Ball((2.0, 0.0), 1.0), edge=(1, 3), id="far")))
    (finding,) = report.findings
    assert finding == Finding(
        "needs_decomposition", ("far",), "edge [1, 3]",
        "task far on edge [1, 3] (not a communication edge) needs decomposition",
    )
    assert report.exit_code == 1


def test_agents_in_different_components_cannot_be_decomposed():
    report = check(scenario(g(0, 5, Ball((3.0, 0.0), 1.0), edge=(1, 4), id="cut")))
    assert not report.connected
    assert report.components == ((1, 2, 3), (4,))
    assert [f.kind for f in report.findings] == ["needs_decomposition", "no_path"]
    assert "no path of G_c joins agents 1 and 4" in report.findings[1].message


def test_disconnected_but_every_task_local_is_ready():
    report = check(scenario(g(0, 5, Ball((1.0, 0.0), 1.0), edge=(1, 2))))
    assert not report.connected and report.ready


@pytest.mark.parametrize(
    ("second", "conflict"),
    [
        # overlapping intervals, disjoint sets: type 1
        (g(4, 9, Ball((5.0, 0.0), 1.0), edge=(1, 2)), True),
        # the same set seen from the other end of the edge (e_21 = -e_12): still disjoint
        (g(4, 9, Ball((-5.0, 0.0), 1.0), edge=(2, 1)), True),
        # reversed edge, and the reversed set meets the first one: no conflict
        (g(4, 9, Ball((-1.5, 0.0), 1.0), edge=(2, 1)), False),
        # intervals touching at one instant are overlapping
        (g(5, 9, Box((5.0, 0.0), (1.0, 1.0)), edge=(1, 2)), True),
        # disjoint intervals: both can hold one after the other
        (g(6, 9, Ball((5.0, 0.0), 1.0), edge=(1, 2)), False),
        # sets that meet
        (g(0, 5, Ball((2.5, 0.0), 1.0), edge=(1, 2)), False),
        # sets that only touch: the common point satisfies both
        (g(0, 5, Box((2.5, 0.0), (1.0, 1.0)), edge=(1, 2)), False),
        # F with G is not a type 1 pair (aimed at t = 7, after the G interval)
        (Task(Eventually(0, 8, at=7), Ball((5.0, 0.0), 1.0), edge=(1, 2)), False),
        # an unbounded half-plane far from the ball
        (g(0, 5, Polytope([[-1.0, 0.0]], [-10.0]), edge=(1, 2)), True),
        (g(0, 5, Polytope([[-1.0, 0.0]], [-1.5]), edge=(1, 2)), False),
    ],
)
def test_a_gg_pair_with_overlapping_intervals_and_disjoint_sets_is_a_type_1_conflict(
    second, conflict
):
    first = g(0, 5, Ball((1.0, 0.0), 1.0), edge=(1, 2), id="first")
    report = check(scenario(first, second))
    assert [f.tasks[0] for f in report.conflicts] == (["first"] if conflict else [])
    # Without a conflict the only thing that can block is the speed bound: the tasks start at
    # t = 0, where the agents are (the plan starts at the initial states).
    blocking = [f.kind for f in report.findings if f.blocking]
    assert report.ready is not conflict or (not conflict and blocking == ["unreachable"])
    if conflict:
        (finding,) = report.conflicts
        assert finding.kind == "conflict_type_1" and finding.where == "edge [1, 2]"
        assert finding.tasks == ("first", report.tasks[1].id)
        assert "disjoint" in finding.message


def test_independent_gg_conflict_on_one_agent():
    report = check(scenario(
        g(0, 5, Polytope([[-1.0, 0.0]], [-5.0]), agent=4, id="right"),
        g(2, 3, Polytope([[1.0, 0.0]], [0.0]), agent=4, id="left"),
    ))
    (finding,) = report.conflicts
    assert finding.where == "agent 4" and finding.tasks == ("right", "left")
    assert "t = 2" in finding.message and "type 1" in finding.message


def test_conflicts_are_found_on_edges_that_need_decomposition_too():
    report = check(scenario(
        g(0, 5, Ball((2.0, 0.0), 0.5), edge=(1, 3), id="a"),
        g(0, 5, Ball((-2.0, 0.0), 0.5), edge=(3, 1), id="b"),  # = ball((2, 0)) on e_13: meets a
        g(0, 5, Ball((9.0, 0.0), 0.5), edge=(1, 3), id="c"),
    ))
    assert [f.tasks for f in report.conflicts] == [("a", "c"), ("b", "c")]
    assert report.needs_decomposition == ("a", "b", "c")


def test_later_checks_add_findings():
    report = check(scenario(g(0, 5, Ball((1.0, 0.0), 1.0), edge=(1, 2), id="x")))
    assert report.ready
    warned = report.with_findings([Finding("note", ("x",), "edge [1, 2]", "fine", blocking=False)])
    assert warned.ready and len(warned.findings) == 1
    blocked = warned.with_findings([Finding("conflict_type_3", ("x",), "cycle 1-2-3", "no")])
    assert not blocked.ready and blocked.exit_code == 1
    assert blocked.conflicts == blocked.of_kind("conflict_type_3")
    assert report.findings == ()  # reports are values


def test_report_as_json_and_text():
    report = check(load_scenario(EXAMPLE))
    data = json.loads(json.dumps(report.to_dict()))
    assert data["name"] == "paper-8-agents" and data["dim"] == 2
    assert data["communication"][0] == [1, 2]
    assert data["connected"] is True and data["ready"] is False and data["exit_code"] == 1
    assert data["tasks"][0] == {
        "id": "phi_58", "edge": [5, 8], "always": [10.0, 15.0],
        "ball": {"center": [-15.0, 15.0], "radius": 3.0}, "status": "needs decomposition",
    }
    assert {f["kind"] for f in data["findings"]} == {"needs_decomposition"}
    assert sorted(data["needs_decomposition"]) == sorted(report.needs_decomposition)

    text = report.format()
    assert "agents (8): 1, 2, 3, 4, 5, 6, 7, 8" in text
    assert "G_c connected: yes" in text
    assert "phi_58" in text and "needs decomposition" in text
    assert "ready: no" in text


def test_report_is_a_frozen_value():
    report = check(scenario())
    assert isinstance(report, CheckReport)
    with pytest.raises(AttributeError):
        report.connected = True  # type: ignore[misc]
    assert "ready: yes" in report.format()


def test_stldecomp_check_is_the_function_even_after_importing_the_module():
    import importlib

    import stldecomp

    module = importlib.import_module("stldecomp.check")
    assert stldecomp.check is module.check and callable(stldecomp.check)
    assert stldecomp.CheckReport is CheckReport
