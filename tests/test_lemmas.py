"""Paper mode of conflict prevention: Lemmas 2-5 in eq. 12 give a ψ̄ free of conflicts (Thm. 2)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from paper_example import paper_scenario
from stldecomp import Always, Ball, Box, Eventually, Polytope, Scenario, Task
from stldecomp.conflicts import find_conflicts
from stldecomp.decomposition.clarabel_backend import solve_clarabel
from stldecomp.decomposition.diagnose import diagnose_infeasibility
from stldecomp.decomposition.lemmas import add_lemma_constraints
from stldecomp.decomposition.problem import BoxInSet, PointInBox, Problem, build_problem
from stldecomp.graphs import task_paths
from strategies import predicates

#: The cycle limit used throughout (the scenarios here have short cycles).
CYCLE_LIMIT: int = 6
#: Tiny boxes are kept positive when ψ̄ is built from the solver's values.
MIN_SIZE: float = 1e-12


def lemma_problem(scenario: Scenario, limit: int = CYCLE_LIMIT) -> tuple[Problem, list[str], int]:
    problem = build_problem(scenario, task_paths(scenario))
    start = len(problem.relations)
    notes = add_lemma_constraints(problem, limit)
    return problem, notes, start


def psi_bar(scenario: Scenario, problem: Problem, x: np.ndarray) -> Scenario:
    """ψ̄ as decompose builds it (eq. 6): kept tasks as they are, each decomposed task by its boxes."""
    subs: dict[str, list[Task]] = {}
    for sub in problem.subtasks:
        subs.setdefault(sub.parent, []).append(
            Task(sub.operator, Box(x[sub.p], np.maximum(x[sub.nu], MIN_SIZE)), edge=sub.edge, id=sub.id,
                 parent=sub.parent, path=sub.path))
    return scenario.with_tasks([t for task in scenario.tasks for t in subs.get(task.id, [task])])


def solve(scenario: Scenario, limit: int = CYCLE_LIMIT, lemmas: bool = True) -> tuple[Scenario, Problem]:
    problem = build_problem(scenario, task_paths(scenario))
    if lemmas:
        add_lemma_constraints(problem, limit)
    sol = solve_clarabel(problem)
    x = sol.x
    assert sol.solved, sol.status
    return psi_bar(scenario, problem, x), problem


def line(*tasks: Task, n: int = 4) -> Scenario:
    """Agents 1..n on a line 1-2-...-n: a task on (1, 3) is decomposed along 1-2-3."""
    return Scenario(name="line", dim=2, agents={i: (0.0, 0.0) for i in range(1, n + 1)},
                    communication=tuple((i, i + 1) for i in range(1, n)), tasks=tasks)


def square(*tasks: Task) -> Scenario:
    return Scenario(name="square", dim=2, agents={i: (0.0, 0.0) for i in range(1, 5)},
                    communication=((1, 2), (2, 3), (3, 4), (4, 1)), tasks=tasks)


def lemma_relations(problem: Problem, start: int) -> list:
    return problem.relations[start:]


def box_of(scenario: Scenario, task_id: str, along: tuple[int, int]) -> Box:
    task = scenario.task(task_id)
    task = task if task.edge == along else task.reversed()
    assert isinstance(task.predicate, Box)
    return task.predicate


def set_of(scenario: Scenario, task_id: str, along: tuple[int, int]):
    task = scenario.task(task_id)
    return (task if task.edge == along else task.reversed()).predicate


# ------------------------------------------------------------------------ Lemma 2 (type 1)
def test_a_box_sharing_an_edge_with_a_kept_G_task_lies_inside_its_set() -> None:
    """Eq. 15c: the parametric set inside the non-parametric one; the kept task is on (2, 1)."""
    kept = Task(Always(0, 10), Ball((8, 0), 1), edge=(2, 1), id="kept")  # e_12 in ball((-8, 0), 1)
    far = Task(Always(5, 15), Ball((4, 0), 1), edge=(1, 3), id="far")
    s = line(kept, far)
    unconstrained, _ = solve(s, lemmas=False)
    assert [c.kind for c in find_conflicts(unconstrained).conflicts] == [1]
    problem, notes, start = lemma_problem(s)
    (rel,) = lemma_relations(problem, start)
    assert isinstance(rel, BoxInSet) and rel.tasks == ("far", "kept") and rel.tag.startswith("lemma 2")
    result, _ = solve(s)
    assert set_of(result, "kept", (1, 2)).contains_box(box_of(result, "far/1-2", (1, 2)))
    assert find_conflicts(result).ok
    assert "1 pair(s)" in notes[0]


def test_of_two_boxes_on_one_edge_the_shorter_interval_lies_inside_the_longer() -> None:
    """Eq. 15a-b: two conjuncts on (1, 3) share the path 1-2-3, hence both its edges."""
    s = line(Task(Always(0, 10), Ball((4, 0), 2), edge=(1, 3), id="long"),
             Task(Always(2, 5), Ball((5, 1), 2), edge=(1, 3), id="short"))
    problem, _, start = lemma_problem(s)
    rels = lemma_relations(problem, start)
    assert len(rels) == 4 and all(isinstance(r, PointInBox) for r in rels)  # two corners per edge
    result, _ = solve(s)
    for edge in ((1, 2), (2, 3)):
        r, q = edge
        assert box_of(result, f"long/{r}-{q}", edge).contains_box(box_of(result, f"short/{r}-{q}", edge))
    assert find_conflicts(result).ok


def test_of_two_boxes_with_equal_intervals_the_later_lies_inside_the_earlier() -> None:
    # "second" is on (3, 1), decomposed along 3-2-1; its set is ball((5, 1)) on e_13
    s = line(Task(Always(0, 5), Ball((4, 0), 2), edge=(1, 3), id="first"),
             Task(Always(0, 5), Ball((-5, -1), 2), edge=(3, 1), id="second"))
    result, _ = solve(s)
    for edge in ((1, 2), (2, 3)):
        # "second" runs along 3-2-1; seen along the path of "first" its boxes are flipped
        r, q = edge
        inner = box_of(result, f"second/{q}-{r}", edge)
        assert box_of(result, f"first/{r}-{q}", edge).contains_box(inner)
    assert find_conflicts(result).ok


def test_three_G_tasks_with_unequal_intervals_on_one_edge_are_nested_by_interval_length() -> None:
    """At every instant the smallest active box lies in every active set of the edge."""
    kept = Task(Always(0, 10), Ball((-3, 0), 3), edge=(1, 2), id="kept")
    tasks = [kept, Task(Always(0, 4), Ball((1, 0), 3), edge=(1, 3), id="a"),
             Task(Always(3, 8), Ball((0, 1), 3), edge=(1, 3), id="b"),
             Task(Always(2, 20), Ball((1, 1), 3), edge=(1, 3), id="c")]
    s = line(*tasks)
    result, _ = solve(s)
    boxes = {k: box_of(result, f"{k}/1-2", (1, 2)) for k in "abc"}
    assert boxes["b"].contains_box(boxes["a"]) and boxes["c"].contains_box(boxes["a"])
    assert boxes["c"].contains_box(boxes["b"])
    assert all(kept.predicate.contains_box(b) for b in boxes.values())
    assert find_conflicts(result).ok


# ------------------------------------------------------------------------ Lemma 3 (type 2)
def test_a_G_box_inside_the_interval_of_a_kept_F_task_lies_inside_its_set() -> None:
    """Eq. 16b: the kept F_[2,6] on (1, 2) and the G_[0,10] sub-task there."""
    s = line(Task(Eventually(2, 6), Ball((-3, 0), 1), edge=(1, 2), id="f"),
             Task(Always(0, 10), Ball((4, 0), 2), edge=(1, 3), id="g"))
    problem, _, start = lemma_problem(s)
    (rel,) = lemma_relations(problem, start)
    assert isinstance(rel, BoxInSet) and rel.tag.startswith("lemma 3") and set(rel.tasks) == {"f", "g"}
    result, _ = solve(s)
    assert find_conflicts(result).ok


def test_a_pinned_F_box_inside_a_G_interval_lies_inside_the_G_set_or_box() -> None:
    """Eq. 16a (kept G set) and eq. 16c (G box) for an F sub-task F_[t̄,t̄]."""
    kept_g = Task(Always(0, 10), Ball((-3, 0), 1), edge=(1, 2), id="kept_g")
    f = Task(Eventually(2, 6, at=4), Ball((4, 0), 2), edge=(1, 3), id="f")
    g = Task(Always(3, 9), Ball((3, 1), 2), edge=(1, 3), id="g")
    problem, _, start = lemma_problem(line(kept_g, f, g))
    tags = [r.tag for r in lemma_relations(problem, start)]
    assert any(t.startswith("lemma 3: f/1-2 inside kept_g") for t in tags)
    assert any(t.startswith("lemma 3: f/2-3 inside g/2-3") for t in tags)
    result, _ = solve(line(kept_g, f, g))
    assert box_of(result, "g/2-3", (2, 3)).contains_box(box_of(result, "f/2-3", (2, 3)))
    assert find_conflicts(result).ok


def test_F_tasks_pinned_to_one_instant_on_one_path_are_nested_and_others_are_left_free() -> None:
    same = line(Task(Eventually(0, 9, at=5), Ball((4, 0), 2), edge=(1, 3), id="f1"),
                Task(Eventually(3, 9, at=5), Ball((5, 1), 2), edge=(1, 3), id="f2"))
    problem, _, start = lemma_problem(same)
    assert len(lemma_relations(problem, start)) == 4
    result, _ = solve(same)
    assert box_of(result, "f1/1-2", (1, 2)).contains_box(box_of(result, "f2/1-2", (1, 2)))
    assert find_conflicts(result).ok
    apart = line(same.tasks[0], Task(Eventually(3, 9, at=6), Ball((5, 1), 2), edge=(1, 3), id="f2"))
    problem, _, start = lemma_problem(apart)
    assert lemma_relations(problem, start) == []


# -------------------------------------------------------------------- Lemmas 4-5 (cycles)
def test_a_cycle_with_boxes_and_kept_sets_gets_the_inclusion_of_eq_16() -> None:
    """Square 1-2-3-4: φ_13 runs along 1-2-3; kept tasks on (3, 4) and (4, 1) close the cycle."""
    tasks = (Task(Always(0, 10), Ball((4, 4), 1), edge=(1, 3), id="d"),
             Task(Always(5, 15), Ball((-4, 0), 1), edge=(3, 4), id="k34"),
             Task(Always(0, 6), Ball((0, -4), 1), edge=(4, 1), id="k41"))
    problem, _, start = lemma_problem(square(*tasks))
    (rel,) = lemma_relations(problem, start)
    assert isinstance(rel, BoxInSet) and rel.tag.startswith("lemma 4")
    # the Minkowski sum of the two kept balls enters exactly: a ball of radius 2, flipped
    assert isinstance(rel.pred, Ball) and rel.pred.radius == 2 and rel.pred.center == (4.0, 4.0)
    result, _ = solve(square(*tasks))
    assert find_conflicts(result).ok
    late = (*tasks[:2], Task(Always(12, 16), Ball((0, -4), 1), edge=(4, 1), id="k41"))
    problem, _, start = lemma_problem(square(*late))
    assert lemma_relations(problem, start) == []  # no common instant: Lemma 4 does not apply


def test_a_cycle_of_boxes_only_puts_one_box_inside_minus_the_others() -> None:
    """φ_13 along 1-2-3 and φ_31 along 3-4-1: the cycle 1-2-3-4 carries sub-tasks only."""
    tasks = (Task(Always(0, 10), Ball((4, 4), 1), edge=(1, 3), id="d1"),
             Task(Always(5, 15), Ball((-4, -4), 2), edge=(3, 1), path=(3, 4, 1), id="d2"))
    problem, _, start = lemma_problem(square(*tasks))
    cycle_rels = [r for r in lemma_relations(problem, start) if r.tag.startswith("lemma 4")]
    assert len(cycle_rels) == 2 and all(isinstance(r, PointInBox) for r in cycle_rels)
    assert "d1/" in cycle_rels[0].tag.split(" inside")[0]  # the box of the smaller parent set
    result, _ = solve(square(*tasks))
    report = find_conflicts(result)
    assert report.ok and report.combinations_checked == 1


def test_kept_sets_of_mixed_kinds_enter_eq_16_as_their_inner_boxes() -> None:
    """Remark 4: a ball and a polytope have no simple Minkowski sum."""
    triangle_set = Polytope([[1, 0], [0, 1], [-1, -1]], [1, -3, 4])  # around (0, -4)
    tasks = (Task(Always(0, 10), Ball((4, 4), 1), edge=(1, 3), id="d"),
             Task(Always(5, 15), Ball((-4, 0), 1), edge=(3, 4), id="k34"),
             Task(Always(0, 6), triangle_set, edge=(4, 1), id="k41"))
    problem, notes, start = lemma_problem(square(*tasks))
    (rel,) = lemma_relations(problem, start)
    assert isinstance(rel.pred, Box)
    assert any(note.startswith("Remark 4") and "k34" in note and "k41" in note for note in notes)
    result, _ = solve(square(*tasks))
    assert find_conflicts(result).ok


def test_cycles_beyond_the_limit_are_named_in_the_notes() -> None:
    tasks = (Task(Always(0, 10), Ball((4, 4), 1), edge=(1, 3), id="d"),
             Task(Always(5, 15), Ball((-4, 0), 1), edge=(3, 4), id="k34"),
             Task(Always(0, 6), Ball((0, -4), 1), edge=(4, 1), id="k41"))
    problem, notes, start = lemma_problem(square(*tasks), limit=3)
    assert lemma_relations(problem, start) == []
    assert any("not applied to every cycle" in note and "longer than 3" in note for note in notes)


# --------------------------------------------------------------------------- paper example
def test_the_paper_example_decomposes_free_of_conflicts_with_the_lemmas() -> None:
    s = paper_scenario()
    problem, _, start = lemma_problem(s)
    rels = lemma_relations(problem, start)
    type_1 = [r for r in rels if r.tag.startswith("lemma 2")]
    assert {r.tasks for r in type_1} == {("phi_47", "phi_64"), ("phi_58", "phi_65"), ("phi_23", "phi_12"),
                                         ("phi_87", "phi_68")}
    # 4 combinations around 1-4-6-5: three with kept balls (one BoxInSet each), one of boxes
    # only (two PointInBox corners)
    cycle = [r for r in rels if r.tag.startswith("lemma 4")]
    assert [type(r).__name__ for r in cycle] == ["BoxInSet"] * 3 + ["PointInBox"] * 2
    sol = solve_clarabel(problem)
    x = sol.x
    assert sol.solved
    result = psi_bar(s, problem, x)
    assert find_conflicts(result, CYCLE_LIMIT).ok
    free = build_problem(s, task_paths(s))
    free_sol = solve_clarabel(free)
    assert sol.objective >= free_sol.objective  # the constraints only cut the feasible set


# ----------------------------------------------------------------------------- diagnosis
def test_the_tasks_that_make_the_lemma_program_infeasible_are_named() -> None:
    """A, B and C cannot close around 1-2-3 (ψ has a type 3 conflict); D and E are fine."""
    s = Scenario("tri", 2, {i: (0.0, 0.0) for i in range(1, 7)}, ((1, 2), (2, 3), (4, 5), (5, 6)), (
        Task(Always(0, 10), Ball((10, 0), 1), edge=(1, 2), id="A"),
        Task(Always(0, 10), Ball((0, 10), 1), edge=(2, 3), id="B"),
        Task(Always(0, 10), Ball((-10, -10), 1), edge=(1, 3), id="C"),
        Task(Always(0, 10), Ball((3, 3), 1), edge=(4, 5), id="D"),
        Task(Always(0, 10), Ball((6, 0), 2), edge=(4, 6), id="E"),
    ))
    problem, _, start = lemma_problem(s)
    assert any(set(r.tasks) == {"D", "E"} for r in lemma_relations(problem, start))
    sol = solve_clarabel(problem)
    assert sol.status.infeasible
    named = diagnose_infeasibility(problem)
    assert "C" in named and set(named) <= {"A", "B", "C"}


def test_a_feasible_program_needs_no_slack() -> None:
    problem, _, _ = lemma_problem(paper_scenario())
    assert diagnose_infeasibility(problem) == ()


# --------------------------------------------------------------- random scenarios (Thm. 2)
@st.composite
def cyclic_scenarios(draw: st.DrawFn) -> Scenario:
    """A satisfiable ψ on a ring of 4-5 agents (often with a chord), many tasks sharing edges.

    A formation y is drawn first and every set contains its relative states, so ψ has no
    conflicts. Intervals are drawn from a short window so that they overlap often; kept tasks
    sit on communication edges, tasks to decompose on pairs two or more hops apart.
    """
    n = draw(st.integers(4, 5))
    comm = [(k, k % n + 1) for k in range(1, n + 1)]
    if draw(st.integers(0, 2)):
        comm.append((1, 3))
    y = {i: np.array(draw(st.lists(st.floats(-10, 10), min_size=2, max_size=2))) for i in range(1, n + 1)}
    comm_keys = {frozenset(e) for e in comm}
    far = [(i, j) for i in range(1, n + 1) for j in range(i + 1, n + 1) if frozenset((i, j)) not in comm_keys]

    def operator_() -> Always | Eventually:
        a = draw(st.integers(0, 4))
        b = a + draw(st.integers(0, 5))
        kind = draw(st.sampled_from(["G", "G", "F", "Fat"]))
        if kind == "G":
            return Always(a, b)
        return Eventually(a, b) if kind == "F" else Eventually(a, b, at=draw(st.integers(a, b)))

    def task(i: int, j: int) -> Task:
        return Task(operator_(), draw(predicates(y[j] - y[i])), edge=(i, j))

    tasks = []
    for i, j in draw(st.lists(st.sampled_from(far), min_size=1, max_size=3, unique=True)):
        for _ in range(draw(st.integers(1, 2))):
            tasks.append(task(*((j, i) if draw(st.booleans()) else (i, j))))
    for i, j in draw(st.lists(st.sampled_from(comm), max_size=n, unique=True)):
        for _ in range(draw(st.integers(1, 2))):
            tasks.append(task(*((j, i) if draw(st.booleans()) else (i, j))))
    return Scenario(name="ring", dim=2, agents={i: (0.0, 0.0) for i in y}, communication=tuple(comm),
                    tasks=tuple(tasks))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cyclic_scenarios())
def test_whenever_the_lemma_program_is_feasible_its_result_has_no_conflicts(s: Scenario) -> None:
    """Theorem 2, checked by the exact detection; and without Remark 4 the program is feasible."""
    assert find_conflicts(s, CYCLE_LIMIT).ok  # ψ itself: satisfiable by construction
    problem, notes, start = lemma_problem(s)
    if any(r.tag.startswith("lemma 4") for r in lemma_relations(problem, start)):
        event("eq. 16 on a cycle")
    sol = solve_clarabel(problem)
    x = sol.x
    approximated = any(note.startswith("Remark 4") for note in notes)
    event("Remark 4 used" if approximated else "exact Minkowski sums")
    if not approximated:
        # boxes shrunk onto the formation's relative states meet every Lemma relation
        assert sol.solved, sol.status
    if not sol.solved:
        event("infeasible")
        return
    report = find_conflicts(psi_bar(s, problem, x), CYCLE_LIMIT)
    assert report.ok, report.format()


def test_the_inner_box_of_remark_4_lies_inside_its_set_beyond_the_solver_tolerance() -> None:
    """A triangle on which the solver's optimal box misses the set by about 3e-8 (found by the
    property test above): the box is shrunk until the exact check of Prop. 3 holds."""
    from stldecomp.geometry import inner_box

    triangle_set = Polytope([[1.0, 0.0], [0.0, 1.0], [-0.7071067811865475, -0.7071067811865475]],
                            [0.5, -7.5, 6.15685424949238])
    for pred in (triangle_set, triangle_set.flip()):
        box = inner_box(pred)
        assert pred.contains_box(box) and box.volume > 0.7  # the optimum is 0.8536^2 = 0.729
