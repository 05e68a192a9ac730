"""decompose: eq. 12 with verified, conflict-free results (Thm. 1, Thm. 2, issue 3 and 6)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from paper_example import paper_scenario
from stldecomp import (
    Always,
    Ball,
    Box,
    ConflictError,
    Eventually,
    InfeasibleError,
    Polytope,
    Scenario,
    Task,
    UnboundedError,
    decompose,
    verify,
)
from stldecomp.satisfiability import joint_satisfiability

SEED = 7


@pytest.fixture(scope="module")
def paper():
    return paper_scenario()


@pytest.fixture(scope="module", params=["witness", "lemmas"])
def paper_decomposed(request, paper):
    return decompose(paper, conflicts=request.param)


def test_the_paper_example_decomposes_into_twelve_verified_subtasks(paper, paper_decomposed) -> None:
    d = paper_decomposed
    assert len(d.subtasks) == 12
    assert d.verdict.ok, d.verdict.format()
    assert all(paper.communicates(*t.edge) for t in d.scenario.tasks if t.edge is not None)
    assert verify(paper, d.scenario).ok


def test_the_paper_decomposition_is_satisfiable_and_conflict_free(paper_decomposed) -> None:
    from stldecomp.conflicts import find_conflicts

    assert not find_conflicts(paper_decomposed.scenario).conflicts
    assert joint_satisfiability(paper_decomposed.scenario).satisfiable


def test_without_conflict_constraints_the_paper_result_has_conflicts(paper) -> None:
    """Sub-tasks on (4,6) and (5,6) clash with the original tasks there (type 1, issue 6)."""
    d = decompose(paper, conflicts="none")
    assert d.verdict.ok  # sound: ψ̄ implies ψ
    assert not joint_satisfiability(d.scenario).satisfiable
    assert any("not required" in note for note in d.verdict.notes)


def test_the_witness_mode_keeps_the_optimum_of_eq_12_on_the_paper_example(paper) -> None:
    """Only the centres must move to avoid the conflicts here, so the volumes stay optimal."""
    free = decompose(paper, conflicts="none").objective
    witness = decompose(paper, conflicts="witness").objective
    assert witness == pytest.approx(free, rel=1e-5)


def test_eventually_subtasks_are_pinned_to_one_instant(paper) -> None:
    s = paper.with_tasks([*paper.tasks,
                          Task(Eventually(20, 24), Ball((0, 30), 4), edge=(3, 4), id="f34"),
                          Task(Eventually(20, 24, at=21), Ball((0, -30), 4), edge=(4, 3), id="f43")])
    d = decompose(s)
    f34 = [t for t in d.subtasks if t.parent == "f34"]
    f43 = [t for t in d.subtasks if t.parent == "f43"]
    assert {t.interval for t in f34} == {(24.0, 24.0)}  # default t̄ = b
    assert {t.interval for t in f43} == {(21.0, 21.0)}
    assert d.verdict.ok


def _line(task: Task, **kw) -> Scenario:
    return Scenario(name="line", dim=2, agents={1: (0, 0), 2: (1, 0), 3: (2, 0)},
                    communication=((1, 2), (2, 3)), tasks=(task,), **kw)


def test_an_unbounded_set_to_decompose_needs_max_distance() -> None:
    # from t = 1: the plan starts at the initial states, x_3 - x_1 = 2 (the speed bound is on)
    half = Task(Always(1, 5), Polytope([[-1, 0]], [-5]), edge=(1, 3), id="half")
    with pytest.raises(UnboundedError, match="half"):
        decompose(_line(half))
    d = decompose(_line(half, max_distance=20.0))
    for t in d.subtasks:
        assert np.all(np.abs(t.predicate.center) + np.asarray(t.predicate.size) / 2 <= 20.0 + 1e-9)


def test_an_infeasible_bound_names_the_task() -> None:
    far = Task(Always(0, 5), Ball((50, 0), 1), edge=(1, 3), id="far")
    with pytest.raises(InfeasibleError, match="far") as info:
        decompose(_line(far, max_distance=5.0))
    assert info.value.exit_code == 1 and "far" in info.value.tasks


def test_a_conflicting_original_task_stops_before_decomposing() -> None:
    tasks = (Task(Always(0, 5), Ball((3, 0), 1), edge=(1, 2), id="a"),
             Task(Always(4, 9), Ball((-3, 0), 1), edge=(1, 2), id="b"))
    s = Scenario(name="clash", dim=2, agents={1: (0, 0), 2: (1, 0)}, communication=((1, 2),), tasks=tasks)
    with pytest.raises(ConflictError) as info:
        decompose(s)
    assert set(info.value.tasks) == {"a", "b"}


def test_boxes_and_polytopes_in_3d_decompose(paper) -> None:
    agents = {k: tuple(np.random.default_rng(k).normal(size=3)) for k in range(1, 6)}
    tasks = (Task(Always(1, 4), Box((3, 1, 0), (2, 2, 1)), edge=(1, 4), id="box"),
             Task(Always(2, 6), Polytope([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 1, 1]],
                                         [4, 0, 4, 0, 4, 0, 6]), edge=(2, 5), id="poly"),
             Task(Eventually(0, 8, at=3), Ball((0, 0, 5), 2), edge=(1, 5), id="ball"))
    s = Scenario(name="3d", dim=3, agents=agents, communication=((1, 2), (2, 3), (3, 4), (4, 5)), tasks=tasks)
    d = decompose(s)
    assert d.verdict.ok and len(d.subtasks) == 3 + 3 + 4


def _tamper(d, task_id: str, **changes):
    tasks = [replace(t, **changes) if t.id == task_id else t for t in d.scenario.tasks]
    return d.scenario.with_tasks(tasks)


def test_verify_rejects_a_box_that_leaves_the_set(paper) -> None:
    d = decompose(paper)
    sub = d.subtasks[0]
    bigger = Box(sub.predicate.center, np.asarray(sub.predicate.size) * 3)
    v = verify(paper, _tamper(d, sub.id, predicate=bigger))
    assert not v.ok and any("Minkowski" in r for r in v.reasons)


def test_verify_rejects_a_changed_interval(paper) -> None:
    d = decompose(paper)
    sub = d.subtasks[0]
    v = verify(paper, _tamper(d, sub.id, operator=Always(11, 15)))
    assert not v.ok and any("eq. 10" in r for r in v.reasons)


def test_verify_rejects_a_missing_task_and_a_task_off_the_graph(paper) -> None:
    d = decompose(paper)
    missing = d.scenario.with_tasks([t for t in d.scenario.tasks if t.id != "phi_64"])
    assert not verify(paper, missing).ok
    v = verify(paper, paper)  # ψ itself is not ready: tasks on edges that cannot talk
    assert not v.ok and any("cannot communicate" in r for r in v.reasons)


def test_decompose_is_deterministic(paper) -> None:
    a, b = decompose(paper), decompose(paper)
    assert a.scenario.tasks == b.scenario.tasks


def test_verify_rejects_a_box_beyond_max_distance() -> None:
    half = Task(Always(1, 5), Polytope([[-1, 0]], [-5]), edge=(1, 3), id="half")
    s = _line(half, max_distance=20.0)
    d = decompose(s)
    sub = d.subtasks[0]
    moved = Box(np.asarray(sub.predicate.center) + np.array([0.0, 25.0]), sub.predicate.size)
    other = d.subtasks[1]
    back = Box(np.asarray(other.predicate.center) - np.array([0.0, 25.0]), other.predicate.size)
    tampered = d.scenario.with_tasks([replace(t, predicate=moved) if t.id == sub.id else
                                      replace(t, predicate=back) if t.id == other.id else t
                                      for t in d.scenario.tasks])
    v = verify(s, tampered)
    assert not v.ok and any("max_distance" in r for r in v.reasons)


def test_a_decomposed_scenario_decomposed_again_makes_no_sub_tasks(paper) -> None:
    """ψ̄ given as ψ: its sub-tasks are on communication edges, so nothing is decomposed, and
    the summary does not count ψ̄'s own sub-tasks as made ("12 sub-tasks for 0 tasks")."""
    first = decompose(paper)
    again = decompose(first.scenario)
    assert again.paths == {} and again.subtasks == ()
    assert "0 sub-tasks for 0 tasks" in again.summary()
    assert [t.id for t in again.scenario.tasks] == [t.id for t in first.scenario.tasks]


def test_an_infeasible_program_under_max_distance_names_max_distance() -> None:
    """x_3 - x_1 >= 3 through boxes bounded by max_distance 1e-9: infeasible, and the error
    names the bound, not only the task."""
    from stldecomp import Always, InfeasibleError, Scenario, Task
    from stldecomp.predicates import Polytope

    s = Scenario(name="tiny", dim=2, agents={1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)},
                 communication=[(1, 2), (2, 3)], max_distance=1e-9,
                 tasks=[Task(Always(5, 10), Polytope([[-1.0, 0.0]], [-3.0]), edge=(1, 3), id="far")])
    with pytest.raises(InfeasibleError, match=r"far \(the scenario's max_distance = 1e-09"):
        decompose(s)
