"""The stages of decompose, each called alone (docs/architecture.md): plan -> build -> solve
-> extract -> assemble -> certify give what decompose gives, and each does its one job."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from stldecomp import Always, Ball, DecompositionError, Scenario, Task, decompose
from stldecomp.decomposition import (
    DecompositionInfo,
    assemble,
    build,
    certify,
    extract,
    failure,
    plan,
    solve,
)
from stldecomp.errors import InfeasibleError, UnboundedError
from stldecomp.predicates import Box, Polytope
from stldecomp.solvers import SolverResult, SolverStatus


def test_the_stages_called_one_by_one_give_what_decompose_gives(paper: Scenario) -> None:
    paths = plan(paper, "witness")
    built = build(paper, paths, "witness")
    result = solve(built.problem)
    assert result.status is SolverStatus.SOLVED
    extracted = extract(built.problem, result)
    psi_bar, info = assemble(paper, built.problem, extracted, result, "clarabel", "witness")
    assert built.layout is not None
    verdict = certify(paper, psi_bar, "witness", witness=built.layout.positions(result.x))
    d = decompose(paper)
    assert verdict.ok and paths == d.paths
    assert [t.predicate for t in psi_bar.tasks] == [t.predicate for t in d.scenario.tasks]
    assert info.objective == pytest.approx(d.objective, rel=1e-12) == pytest.approx(25 / 9, rel=1e-5)


def test_plan_chooses_a_path_for_every_task_between_agents_that_cannot_talk(paper: Scenario) -> None:
    paths = plan(paper, "none")
    assert set(paths) == {t.id for t in paper.tasks_to_decompose()}
    for task_id, path in paths.items():
        assert (path[0], path[-1]) == paper.task(task_id).edge
        assert all(paper.communicates(r, s) for r, s in itertools.pairwise(path))


def test_plan_refuses_an_unbounded_set_without_max_distance() -> None:
    s = Scenario("half", 2, {1: (0, 0), 2: (1, 0), 3: (2, 0)}, ((1, 2), (2, 3)),
                 (Task(Always(1, 2), Polytope([[-1.0, 0.0]], [-3.0]), edge=(1, 3), id="far"),))
    with pytest.raises(UnboundedError, match="max_distance"):
        plan(s)


def test_build_adds_the_relations_of_the_mode_only(paper: Scenario) -> None:
    paths = plan(paper, "none")
    none, witness = build(paper, paths, "none"), build(paper, paths, "witness")
    assert {r.tag.split()[0] for r in none.problem.relations} == {"inclusion"}
    assert none.layout is None and witness.layout is not None
    assert len(witness.problem.relations) > len(none.problem.relations)
    assert witness.problem.num_vars > none.problem.num_vars  # the witness positions


def test_extract_shrinks_boxes_that_miss_the_exact_check_until_they_pass() -> None:
    s = Scenario("line", 2, {1: (0, 0), 2: (1, 0), 3: (2, 0)}, ((1, 2), (2, 3)),
                 (Task(Always(1, 2), Ball((4.0, 0.0), 1.0), edge=(1, 3), id="far"),))
    built = build(s, plan(s, "none"), "none")
    good = solve(built.problem)
    # a point a little too large: the sum of the boxes leaves the ball by 1e-8 relative
    x = good.x.copy()
    for st in built.problem.subtasks:
        x[st.nu] *= 1.0 + 1e-6
    extracted = extract(built.problem, SolverResult(SolverStatus.SOLVED, "Solved", x, 0.0, 0.0, 1, 0.0))
    chain = [extracted.boxes[st.id] for st in built.problem.subtasks]
    total = chain[0].minkowski_sum(chain[1])
    assert s.task("far").predicate.contains_box(total)
    assert extracted.notes and "shrunk" in extracted.notes[0]


def test_extract_gives_the_boxes_that_box_checks_would_give(paper: Scenario) -> None:
    built = build(paper, plan(paper, "none"), "none")
    x = solve(built.problem).x.copy()
    first = built.problem.subtasks[0]
    x[first.nu[0]] = -1.0  # a negative size: clipped to the least positive float
    boxes = extract(built.problem, SolverResult(SolverStatus.SOLVED, "Solved", x, 0.0, 0.0, 1, 0.0)).boxes
    for st in built.problem.subtasks:
        expected = Box(x[st.p], np.maximum(x[st.nu], np.finfo(float).tiny))
        assert boxes[st.id] == expected and boxes[st.id].volume == expected.volume
        assert all(type(v) is float for v in (*boxes[st.id].center, *boxes[st.id].size))
    assert boxes[first.id].size[0] == np.finfo(float).tiny
    x[first.p[0]] = np.nan  # Box's own check names what is wrong
    with pytest.raises(ValueError, match="box center must be finite"):
        extract(built.problem, SolverResult(SolverStatus.SOLVED, "Solved", x, 0.0, 0.0, 1, 0.0))


def test_failure_names_the_tasks_of_an_infeasible_program_by_status() -> None:
    s = Scenario("tri", 2, {i: (0.0, 0.0) for i in range(1, 4)}, ((1, 2), (2, 3)), (
        Task(Always(0, 10), Ball((10, 0), 1), edge=(1, 2), id="A"),
        Task(Always(0, 10), Ball((0, 10), 1), edge=(2, 3), id="B"),
        Task(Always(0, 10), Ball((4, 4), 1), edge=(1, 3), id="C"),
    ))
    built = build(s, {"C": (1, 2, 3)}, "lemmas")
    infeasible = SolverResult(SolverStatus.INFEASIBLE, "PrimalInfeasible", np.full(built.problem.num_vars, np.nan),
                              np.nan, np.nan, 3, 0.0)
    err = failure(s, built.problem, infeasible, "none")
    assert isinstance(err, InfeasibleError) and err.tasks == ("C",)
    stalled = SolverResult(SolverStatus.MAX_ITERATIONS, "MaxIterations", infeasible.x, np.nan, np.nan, 200, 0.0)
    err = failure(s, built.problem, stalled, "none")
    assert type(err) is DecompositionError and "MaxIterations" in str(err)


def test_certify_rejects_a_psi_bar_whose_boxes_leave_the_set(paper: Scenario) -> None:
    d = decompose(paper, conflicts="none")
    bad = [t if t.parent is None else Task(t.operator, Box(np.asarray(t.predicate.center) + 5.0,  # type: ignore[attr-defined]
                                                           t.predicate.size),  # type: ignore[attr-defined]
                                           edge=t.edge, id=t.id, parent=t.parent, path=t.path)
           for t in d.scenario.tasks]
    with pytest.raises(DecompositionError, match="independent verification"):
        certify(paper, d.scenario.with_tasks(bad), "none")


def test_the_info_record_is_typed_frozen_and_what_the_file_stores(paper: Scenario) -> None:
    d = decompose(paper)
    assert isinstance(d.info, DecompositionInfo)
    assert d.scenario.decomposition == d.info.to_dict()
    assert d.info["objective"] == d.objective and d.info.timings is not None
    assert d.scenario.decomposition["timings"]["verify"] > 0.0
    with pytest.raises(AttributeError):
        d.info.objective = 0.0  # type: ignore[misc]


def test_decompose_shrinks_the_solvers_boxes_that_miss_and_returns_them_verified(monkeypatch) -> None:
    # decompose first verifies ψ̄ on the solver's boxes as they are; a chain that leaves its
    # set fails that verdict, and the result is then made again from extract's shrunk boxes.
    import dataclasses

    import stldecomp.decomposition as stages

    s = Scenario("line", 2, {1: (0, 0), 2: (1, 0), 3: (2, 0)}, ((1, 2), (2, 3)),
                 (Task(Always(1, 2), Ball((4.0, 0.0), 1.0), edge=(1, 3), id="far"),))
    solve_as_is = stages.solve

    def solve_too_large(problem, backend="clarabel"):  # the sum of the boxes leaves the ball
        result = solve_as_is(problem, backend)
        x = result.x.copy()
        for st in problem.subtasks:
            x[st.nu] *= 1.0 + 1e-6
        return dataclasses.replace(result, x=x)

    monkeypatch.setattr(stages, "solve", solve_too_large)
    d = decompose(s, conflicts="none")
    assert d.verdict.ok and any("shrunk" in note for note in d.info.notes)
    chain = [t.predicate for t in d.scenario.tasks if t.parent == "far"]
    assert s.task("far").predicate.contains_box(chain[0].minkowski_sum(chain[1]))
    monkeypatch.setattr(stages, "solve", solve_as_is)
    assert not any("shrunk" in note for note in decompose(s, conflicts="none").info.notes)
