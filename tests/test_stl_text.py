"""STL as text: the grammar's keywords and atoms, the formulas it builds, errors with a caret,
writing back (parse(to_text(φ)) == φ) and ``spec:`` tasks in scenario files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp import Always, Ball, Box, Eventually, Polytope, ScenarioError, load_scenario
from stldecomp.monitor import load_monitored_file
from stldecomp.predicates import Ellipsoid
from stldecomp.stl import (
    And,
    Atom,
    F,
    FragmentError,
    G,
    Not,
    Or,
    Trajectory,
    TrueFormula,
    U,
    as_task,
    formula_agents,
    parse,
    task_formula,
)
from stldecomp.stl_text import FormulaSyntaxError, parse_specification, to_text
from strategies import SCENARIO_KINDS, predicates

BALL_58 = Atom(Ball((-15.0, 15.0), 3.0), (5, 8))
X6_GE_5 = Atom(Polytope([[-1.0, 0.0]], [-5.0]), (6,))


# ------------------------------------------------------------------ keywords and intervals
@pytest.mark.parametrize("text", [
    "always[10:15] norm(e[5,8] - [-15, 15]) <= 3",
    "G[10,15] norm(e[5,8] - [-15, 15]) <= 3",
    "G [10, 15] (e[5,8] in ball([-15, 15], 3))",
    "always[10.0:15e0] norm(e[5,8] + [15, -15]) < 3",
])
def test_rtamt_and_short_keywords_and_both_interval_forms_give_the_same_formula(text):
    assert parse(text) == G(BALL_58, 10, 15)


@pytest.mark.parametrize("long, short", [
    ("eventually[0:2] x[6][0] >= 5", "F[0,2] x[6][0] >= 5"),
    ("x[6][0] >= 5 and x[6][0] >= 5", "x[6][0] >= 5 & x[6][0] >= 5"),
    ("x[6][0] >= 5 or x[6][0] >= 5", "x[6][0] >= 5 | x[6][0] >= 5"),
    ("not x[6][0] >= 5", "!x[6][0] >= 5"),
    ("x[6][0] >= 5 until[0:3] x[6][0] >= 5", "x[6][0] >= 5 U[0,3] x[6][0] >= 5"),
    ("x[6][0] >= 5 implies x[6][0] >= 5", "x[6][0] >= 5 -> x[6][0] >= 5"),
])
def test_every_keyword_has_its_symbol(long, short):
    assert parse(long, dim=2) == parse(short, dim=2)


def test_operators_build_the_formula_tree_of_stl_py():
    a, b = X6_GE_5, BALL_58
    assert parse("F[0,2] x[6][0] >= 5", dim=2) == F(a, 0, 2)
    assert parse("!x[6][0] >= 5", dim=2) == Not(a)
    assert parse("x[6][0] >= 5 U[1,3] e[5,8] in ball([-15, 15], 3)") == U(a, b, 1, 3)
    # φ → ψ is ¬φ ∨ ψ; implies is right associative
    assert parse("x[6][0] >= 5 implies e[5,8] in ball([-15,15],3)") == Or(Not(a), b)
    assert parse("true -> true -> x[6][0] >= 5", dim=2) == Or(
        Not(TrueFormula()), Or(Not(TrueFormula()), a))
    assert parse("false") == Not(TrueFormula())


def test_precedence_not_binds_tighter_than_and_than_or_than_implies():
    a = "x[6][0] >= 5"
    phi = parse(f"!{a} & {a} | {a} -> {a}", dim=2)
    na = Not(X6_GE_5)
    assert phi == Or(Not(Or(And(na, X6_GE_5), X6_GE_5)), X6_GE_5)
    # G takes the operand next to it, not the whole conjunction
    assert parse(f"G[0,1] {a} & {a}", dim=2) == And(G(X6_GE_5, 0, 1), X6_GE_5)
    assert parse(f"G[0,1] ({a} & {a})", dim=2) == G(And(X6_GE_5, X6_GE_5), 0, 1)


# ------------------------------------------------------------------------------ atoms
def test_linear_atoms_are_polytopes_with_h_equal_to_the_slack():
    assert parse("x[6][0] >= 5", dim=2) == X6_GE_5
    assert parse("x[6][1] <= 5", dim=2) == Atom(Polytope([[0.0, 1.0]], [5.0]), (6,))
    assert parse("[1, -1] @ e[2,3] <= 4") == Atom(Polytope([[1.0, -1.0]], [4.0]), (2, 3))
    assert parse("[[1, 0], [0, 2]] @ x[1] >= [3, 4]") == Atom(
        Polytope([[-1.0, 0.0], [0.0, -2.0]], [-3.0, -4.0]), (1,))
    traj = Trajectory.from_mapping([0.0], {6: [[7.0, 0.0]]})
    assert parse("x[6][0] >= 5", dim=2).robustness(traj) == 2.0
    assert parse("x[6][0] <= 5", dim=2).robustness(traj) == -2.0


def test_ellipsoids_are_written_with_their_matrix():
    phi = parse("e[1,2] in ellipsoid([1, -1], [[0.25, 0], [0, 1]])")
    assert phi == Atom(Ellipsoid((1.0, -1.0), [[0.25, 0.0], [0.0, 1.0]]), (1, 2))
    assert to_text(phi) == "e[1,2] in ellipsoid([1, -1], [[0.25, 0], [0, 1]])"
    error = _error("x[1] in ellipsoid([0, 0], [[1, 0], [0, -1]])")
    assert error.column == 1 and "positive definite" in error.message


def test_sets_and_norms_are_balls_and_boxes():
    assert parse("x[1] in box([0, 1], [2, 4])") == Atom(Box((0.0, 1.0), (2.0, 4.0)), (1,))
    assert parse("x[1] in ball([0, 1], 2)") == Atom(Ball((0.0, 1.0), 2.0), (1,))
    assert parse("norm(x[1]) <= 2", dim=2) == Atom(Ball((0.0, 0.0), 2.0), (1,))
    # outside a ball is not convex: ρ = ||z - c|| - r = -(r - ||z - c||)
    outside = parse("norm(x[1] - [1, 0]) >= 2")
    assert outside == Not(Atom(Ball((1.0, 0.0), 2.0), (1,)))
    traj = Trajectory.from_mapping([0.0], {1: [[5.0, 0.0]]})
    assert outside.robustness(traj) == 2.0


def test_agent_ids_are_integers_names_or_quoted_strings():
    phi = parse('e[a, "agent 2"] in ball([0], 1) & x[7][0] <= 1 & x["7"][0] <= 1 & x[G][0] <= 1')
    assert formula_agents(phi) == ("a", "agent 2", 7, "7", "G")


def test_comments_and_newlines_are_whitespace():
    assert parse("G[10, 15]  # the rendezvous\n  norm(e[5,8] - [-15, 15]) <= 3") == G(BALL_58, 10, 15)


# ------------------------------------------------------------------------------ errors
def _error(text: str, dim: int | None = None) -> FormulaSyntaxError:
    with pytest.raises(FormulaSyntaxError) as info:
        parse(text, dim)
    return info.value


@pytest.mark.parametrize("text, column, words", [
    ("G[0,5] x[1] in ball([0, 0], 1) and", 35, "ends too early"),
    ("G[0,5] x[1] in ball([0, 0], 1) $", 32, "unexpected character '$'"),
    ("always x[1] in ball([0, 0], 1)", 1, "needs an interval"),
    ("x[1] in ball([0,0],1) U x[1] in ball([0,0],1)", 23, "needs an interval"),
    ("G[5,1] x[1] in ball([0, 0], 1)", 2, "a <= b"),
    ("x[1] in ball([0, 0], -1)", 1, "radius must be > 0"),
    ("x[1] in box([0, 0], [1, 0])", 1, "sizes must be > 0"),
    ("x[1] in ball([0, 0], 1) & x[2] in ball([0, 0, 0], 1)", 40, "expected 2 numbers"),
    ("x[1][2] <= 0 & x[1] in ball([0, 0], 1)", 6, "component 2 of a state of dimension 2"),
    ("x[1][0] <= 0", 1, "needs the state dimension"),
    ("e[3,3] in ball([0], 1)", 1, "joins an agent to itself"),
    ("[[0, 0]] @ x[1] <= [1]", 1, "zero row"),
    ("[[1, 0]] @ x[1] <= [1, 2]", 1, "1 rows but the bound has 2"),
    ("x[1][0] <= 1 U[0,1] x[1][0] <= 1 U[0,1] x[1][0] <= 1", 34, "unexpected 'U'"),
])
def test_errors_name_the_column_and_draw_a_caret_under_it(text, column, words):
    error = _error(text)
    assert error.column == column, str(error)
    assert words in error.message
    assert f"column {column}" in str(error)
    source, caret = error.detail.split("\n")
    assert source == "  " + text and caret == "  " + " " * (column - 1) + "^"


def test_errors_on_later_lines_name_the_line():
    error = _error("G[0,5]\n  x[1] in ball([0, 0], 1) &")
    assert (error.line, error.column) == (2, 28) and "line 2, column 28" in str(error)


# --------------------------------------------------------------------------- writing
@st.composite
def formulas(draw, depth: int = 3):
    """Random formula trees over atoms of every kind on agents 1, 2, 'a' in dimension 2."""
    if depth == 0 or draw(st.integers(0, 3)) == 0:
        agents = draw(st.sampled_from([(1,), (2,), ("a",), (1, 2), (2, "a")]))
        predicate = draw(predicates(np.array(draw(st.lists(
            st.floats(-5, 5, allow_nan=False), min_size=2, max_size=2))), SCENARIO_KINDS))
        atom = Atom(predicate, agents)
        return draw(st.sampled_from([atom, Not(atom), atom]))
    sub = formulas(depth - 1)
    kind = draw(st.sampled_from(["and", "or", "not", "G", "F", "U", "true"]))
    a = draw(st.floats(0, 10, allow_nan=False))
    b = a + draw(st.floats(0, 10, allow_nan=False))
    if kind == "and":
        return And(draw(sub), draw(sub))
    if kind == "or":
        return Or(draw(sub), draw(sub), draw(sub))
    if kind == "not":
        return Not(draw(sub))
    if kind == "G":
        return G(draw(sub), a, b)
    if kind == "F":
        return F(draw(sub), a, b)
    if kind == "U":
        return U(draw(sub), draw(sub), a, b)
    return TrueFormula()


@settings(max_examples=120, deadline=None)
@given(formulas())
def test_writing_and_parsing_again_gives_the_same_formula_exactly(phi):
    assert parse(to_text(phi), dim=2) == phi


def test_written_text_uses_the_short_forms():
    phi = G(And(X6_GE_5, Not(BALL_58)), 0.5, 10)
    assert to_text(phi) == "G[0.5,10] (x[6][0] >= 5 & !e[5,8] in ball([-15, 15], 3))"
    assert to_text(Atom(Polytope([[2.0, 0.0], [0.0, -1.0]], [1.0, 1e-300]), ("b c",))) == (
        '[[2, 0], [0, -1]] @ x["b c"] <= [1, 1e-300]')


def test_specifications_are_named_formulas():
    text = 'phi_58 = G[10,15] e[5,8] in ball([-15, 15], 3)\n"phi_58/5-6" = x[6][0] >= 5\n'
    assert parse_specification(text) == {"phi_58": G(BALL_58, 10, 15), "phi_58/5-6": X6_GE_5}
    with pytest.raises(FormulaSyntaxError, match="defined twice"):
        parse_specification("a = true\na = true")


# ------------------------------------------------------------------------- the fragment
def test_a_task_formula_and_its_task_are_each_others_inverse():
    task = as_task(parse("F[2,4] e[1,2] in ball([1, 0], 0.5)"), id="meet", at=3)
    assert task.edge == (1, 2) and task.operator == Eventually(2, 4, 3) and task.id == "meet"
    assert task_formula(task) == F(Atom(Ball((1.0, 0.0), 0.5), (1, 2)), 2, 4)
    assert as_task(parse("G[0,1] x[3][0] >= 5", dim=2)).operator == Always(0, 1)


@pytest.mark.parametrize("text, part, words", [
    ("G[0,5] (x[1][0] >= 0 | x[2][0] >= 0)", "(x[1][0] >= 0 | x[2][0] >= 0)", "a disjunction"),
    ("G[0,5] F[0,1] x[1][0] >= 0", "F[0,1] x[1][0] >= 0", "temporal operator inside"),
    ("G[0,5] !x[1] in ball([0, 0], 1)", "!x[1] in ball([0, 0], 1)", "not convex"),
    ("x[1][0] >= 0", "x[1][0] >= 0", "without G[a,b] or F[a,b]"),
    ("G[0,1] x[1][0] >= 0 & G[0,1] x[2][0] >= 0", "(G[0,1] x[1][0] >= 0 & G[0,1] x[2][0] >= 0)",
     "a conjunction"),
    ("x[1][0] >= 0 U[0,1] x[2][0] >= 0", "(x[1][0] >= 0 U[0,1] x[2][0] >= 0)", "an until"),
])
def test_formulas_outside_the_fragment_name_the_part_outside(text, part, words):
    with pytest.raises(FragmentError) as info:
        as_task(parse(text, dim=2))
    assert to_text(info.value.part) == part and words in str(info.value)


# ---------------------------------------------------------------------- scenario files
SCENARIO = """\
dim: 2
agents: {1: [0, 0], 2: [1, 0], 3: [2, 0]}
communication: [[1, 2], [2, 3]]
tasks:
  - id: near
    spec: "G[10,15] norm(e[1,3] - [-15,15]) <= 3"
  - spec: "F[0,5] x[2] in box([0, 0], [1, 1])"
    at: 3
  - id: far
    edge: [1, 2]
    always: [0, 1]
    ball: {center: [1, 0], radius: 1}
"""


def _write(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_spec_tasks_are_the_tasks_of_the_structured_fields(tmp_path):
    scenario = load_scenario(_write(tmp_path, SCENARIO))
    near, reach, _ = scenario.tasks
    assert (near.id, near.edge, near.operator, near.predicate) == (
        "near", (1, 3), Always(10, 15), Ball((-15.0, 15.0), 3.0))
    assert (reach.id, reach.agent, reach.operator) == ("phi_2", 2, Eventually(0, 5, 3))
    assert [t.id for t in scenario.tasks_to_decompose()] == ["near"]


def test_a_formula_outside_the_fragment_is_monitored_but_never_decomposed(tmp_path):
    path = _write(tmp_path, SCENARIO + '  - id: either\n    spec: "G[0,5] (x[1][0] >= 0 | x[3][0] >= 0)"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "tasks[3] (id either).spec" in message and "a disjunction" in message
    assert "(x[1][0] >= 0 | x[3][0] >= 0)" in message and "monitored" in message
    scenario, formulas = load_monitored_file(path)
    assert [t.id for t in scenario.tasks] == ["near", "phi_2", "far"]
    assert list(formulas) == ["near", "phi_2", "far", "either"]
    assert formulas["either"] == G(Or(Atom(Polytope([[-1.0, 0.0]], [0.0]), (1,)),
                                      Atom(Polytope([[-1.0, 0.0]], [0.0]), (3,))), 0, 5)


@pytest.mark.parametrize("task, where, words", [
    ('spec: "G[0,5] x[1] in ball([0, 0], 1) and"', "tasks[3].spec: column 35", "ends too early"),
    ('spec: "G[0,5] x[1] in ball([0, 0, 0], 1)"', "tasks[3].spec: column 21", "expected 2 numbers (dim)"),
    ('spec: "G[0,5] x[9] in ball([0, 0], 1)"', "tasks[3]", "unknown agent 9"),
    ('spec: "G[0,5] x[1] in ball([0, 0], 1)"\n    always: [0, 5]', "tasks[3]", "leave out 'always'"),
    ('spec: "G[0,5] x[1] in ball([0, 0], 1)"\n    at: 2', "tasks[3].at", "only for eventually"),
    ('spec: 5', "tasks[3].spec", "expected a non-empty string"),
])
def test_bad_spec_tasks_name_file_field_and_column(tmp_path, task, where, words):
    path = _write(tmp_path, SCENARIO + f"  - {task}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {where}"), message
    assert words in message
