"""The two-stage certified solve (issue 15, item 1) and the independent blocks (item 2).

Statements: eq. 12 alone bounds the witness program's optimum from below; the restricted
program (held-still blocks) is a restriction, so its answer verifies; an answer that breaks
the speed between blocks is solved again linked; an answer above the bound falls back to the
coupled program; infeasible programs are diagnosed as before.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from stldecomp import Always, Ball, Eventually, InfeasibleError, Scenario, Task, decompose, verify
from stldecomp.conic import ConicProgram, solve_standard_form
from stldecomp.decomposition import plan
from stldecomp.decomposition.blocks import components, solve_in_blocks
from stldecomp.decomposition.twostage import OPTIMALITY_TOL, solve_two_stage
from stldecomp.decomposition.witness import witness_blocks
from stldecomp.generate import generate_scenario
from stldecomp.plan import plan_instants
from strategies import scenarios

LINE: dict = {"agents": {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)}, "communication": ((1, 2), (2, 3))}


def _line(*tasks: Task, **kw) -> Scenario:
    return Scenario(name="line", dim=2, tasks=tasks, **LINE, **kw)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- blocks
def test_a_block_diagonal_program_is_solved_as_its_components() -> None:
    """min Σ t_k s.t. t_k >= |x_k - c_k| (two linear rows each): three independent pieces;
    min u_0 s.t. u_0 >= ||(u_1, 3)||, u_1 >= 1 (a cone joining two variables): a fourth."""
    prog = ConicProgram()
    x, t = prog.variables(3), prog.variables(3)
    c = np.array([1.0, -2.0, 5.0])
    for k in range(3):
        prog.add_le([0, 0], [int(x[k]), int(t[k])], [1.0, -1.0], [c[k]])
        prog.add_le([0, 0], [int(x[k]), int(t[k])], [-1.0, -1.0], [-c[k]])
    u = prog.variables(2)
    prog.add_soc([0, 1, 2], [int(u[0]), int(u[1]), int(u[0])], [1.0, 1.0, 0.0], [0.0, 0.0, 3.0], 3)
    prog.add_le([0], [int(u[1])], [-1.0], [-1.0])  # u1 >= 1
    prog.minimise(t, 1.0)
    prog.minimise([u[0]], 1.0)
    form = prog.standard_form()
    count, var_label, _ = components(form)
    assert count == 4
    assert len({int(var_label[x[k]]) for k in range(3)}) == 3 and var_label[u[0]] == var_label[u[1]]
    whole = solve_standard_form(form)
    parts = solve_in_blocks(form, batch_min_nnz=1)
    assert parts.solved and parts.calls == 4
    assert parts.objective == pytest.approx(whole.objective, rel=1e-7)
    np.testing.assert_allclose(parts.x[x], c, atol=1e-6)
    assert parts.x[u[0]] == pytest.approx(np.sqrt(10.0), rel=1e-6)
    # x_0 held at c_0 + 2: its column moves to the right-hand side, t_0 = 2 follows
    held = np.zeros(form.num_vars, dtype=bool)
    held[x[0]] = True
    values = np.zeros(form.num_vars)
    values[x[0]] = c[0] + 2.0
    fixed = solve_in_blocks(form, batch_min_nnz=1, fixed=held, values=values)
    assert fixed.solved and fixed.x[x[0]] == c[0] + 2.0
    assert fixed.objective == pytest.approx(whole.objective + 2.0, rel=1e-7)


# ---------------------------------------------------------------------- held blocks
def test_the_blocks_of_an_agent_are_joined_by_tasks_active_across_the_gap() -> None:
    # agent 1: G[0,2] and G[2,4] share t = 2 -> one block; F at 6 alone; agent 2 only the G[0,2]
    spans = [(0.0, 2.0), (2.0, 4.0), (6.0, 6.0)]
    ends = [(1, 2), (1,), (1,)]
    instants = plan_instants(spans, ends)
    assert instants.times == (0.0, 2.0, 4.0, 6.0)
    assert witness_blocks(instants, ends) == {1: ((0, 1, 2), (3,)), 2: ((0, 1),)}


def _two_far_visits(**kw) -> Scenario:
    """Agent 1 visits two balls 12 apart (∞-norm) one second apart, at the speed bound 10:
    reachable (their nearest points are 6 apart, 9 allowed), but not from their centres."""
    return _line(Task(Always(1, 3), Ball((4.0, 0.0), 1.0), edge=(1, 3), id="far"),
                 Task(Eventually(5, 5, at=5), Ball((6.0, 0.0), 3.0), agent=1, id="east"),
                 Task(Eventually(6, 6, at=6), Ball((-6.0, 0.0), 3.0), agent=1, id="west"),
                 max_speed=10.0, **kw)


def test_an_answer_that_breaks_the_speed_between_blocks_is_solved_again_linked() -> None:
    s = _two_far_visits()
    for strategy in ("repair", "rounds"):  # unlinked first, then the broken links
        staged = solve_two_stage(s, plan(s), strategy=strategy)
        assert staged.path == "linked" and staged.links >= 1 and staged.rounds >= 1, strategy
        assert staged.objective <= staged.bound * (1 + OPTIMALITY_TOL)
    linked = solve_two_stage(s, plan(s), strategy="linked")
    assert linked.path == "linked" and linked.rounds == 0
    assert linked.objective == pytest.approx(staged.objective, rel=OPTIMALITY_TOL)
    # the same case in decompose: linked blocks, certified, verified
    d = decompose(s, method="two-stage")
    assert d.info.method == "two-stage, linked" and d.info.certified
    assert verify(s, d.scenario).ok


def test_the_restricted_answer_verifies_on_generated_scenarios() -> None:
    s = generate_scenario(60, dim=3, seed=11)
    d = decompose(s, method="two-stage")
    assert d.info.method.startswith("two-stage, ") and d.info.certified
    assert d.info.lower_bound is not None and d.objective <= d.info.lower_bound * (1 + 1e-5)
    verdict = verify(s, d.scenario)
    assert verdict.ok, verdict.format()
    assert "optimal: objective equals the lower bound of eq. 12" in d.summary()


@pytest.mark.parametrize(("agents", "dim", "seed"), [(12, 2, 21), (25, 3, 22), (40, 2, 23), (30, 2, 24)])
def test_the_two_stage_objective_equals_the_coupled_one(agents: int, dim: int, seed: int) -> None:
    s = generate_scenario(agents, dim=dim, seed=seed, cycles=seed % 2 == 0)
    staged = decompose(s, method="two-stage")
    coupled = decompose(s, method="coupled")
    assert coupled.info.method == "coupled" and coupled.info.lower_bound is None
    assert staged.objective == pytest.approx(coupled.objective, rel=10 * OPTIMALITY_TOL)
    assert staged.verdict.ok and coupled.verdict.ok


def test_holding_still_through_a_block_that_needs_motion_falls_back_to_the_coupled_program() -> None:
    """Agent 2 must be near (0, 3) at t = 2 and near (0, -3) at t = 8 while the sub-task
    boxes of "far" (G[2, 8], through agent 2) are active across the whole gap: one block, in
    which no single point serves both visits."""
    s = _line(Task(Always(2, 8), Ball((2.0, 0.0), 6.0), edge=(1, 3), id="far"),
              Task(Eventually(2, 2, at=2), Ball((0.0, 3.0), 0.5), agent=2, id="north"),
              Task(Eventually(8, 8, at=8), Ball((0.0, -3.0), 0.5), agent=2, id="south"))
    d = decompose(s, method="two-stage")
    assert d.info.method == "two-stage fall-back, coupled" and not d.info.certified
    assert any("two-stage solve not accepted" in note for note in d.info.notes)
    coupled = decompose(s, method="coupled")
    assert d.objective == pytest.approx(coupled.objective, rel=1e-9)
    assert verify(s, d.scenario).ok


def test_an_infeasible_program_is_diagnosed_as_on_the_coupled_path() -> None:
    # eq. 12 itself is infeasible (the bound's stage fails), and a witness that cannot reach
    # its set in time (eq. 12 feasible, the witness program not)
    far = _line(Task(Always(0, 5), Ball((50, 0), 1), edge=(1, 3), id="far"), max_distance=5.0)
    late = _line(Task(Eventually(1, 1, at=1), Ball((40.0, 0.0), 1.0), edge=(1, 3), id="late"),
                 max_speed=1.0)
    for s in (far, late):
        with pytest.raises(InfeasibleError) as two:
            decompose(s, method="two-stage")
        with pytest.raises(InfeasibleError) as one:
            decompose(s, method="coupled")
        assert two.value.tasks == one.value.tasks and str(two.value) == str(one.value)


def test_the_paper_example_is_solved_coupled_by_default_and_two_stage_on_request() -> None:
    from tests.paper_example import paper_scenario

    s = paper_scenario()
    assert decompose(s).info.method == "coupled"  # below TWO_STAGE_MIN_SUBTASKS
    d = decompose(s, method="two-stage")
    assert d.info.certified and d.objective == pytest.approx(decompose(s).objective, rel=1e-6)


# --------------------------------------------------------------------------- plans
def test_the_plan_choices_of_decompose() -> None:
    s = generate_scenario(20, dim=2, seed=5)
    witness = decompose(s)
    deepest = decompose(s, plan="deepest")
    assert decompose(s, plan="none").plan is None
    assert witness.plan is not None and deepest.plan is not None
    assert 0.0 < witness.plan.depth <= deepest.plan.depth + 1e-9
    with pytest.raises(ValueError, match="plan"):
        decompose(s, plan="best")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="method"):
        decompose(s, method="fast")  # type: ignore[arg-type]


def test_the_command_line_takes_the_method_and_the_plan(tmp_path, capsys) -> None:
    from stldecomp import cli, load_scenario

    src = tmp_path / "s.yaml"
    generate_scenario(15, dim=2, seed=7).save(src)
    out = tmp_path / "out.yaml"
    assert cli.main(["decompose", str(src), "-o", str(out), "--method", "two-stage", "--plan", "deepest",
                     "--quiet"]) == 0
    line = capsys.readouterr().out
    assert "optimal: objective equals the lower bound of eq. 12 within 1e-06 (two-stage, " in line
    section = load_scenario(out).decomposition or {}
    assert section["method"].startswith("two-stage, ") and section["certified"] is True
    assert section["lower_bound"] <= section["objective"] * (1 + 1e-6)
    assert cli.main(["verify", str(src), str(out)]) == 0


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=scenarios())
def test_every_two_stage_result_verifies_and_is_as_good_as_the_coupled_one(scenario: Scenario) -> None:
    """On random scenarios (all kinds of sets, conjunctions, kept tasks): the two-stage path's
    answer verifies, and when it is certified its objective is the coupled program's."""
    staged = decompose(scenario, method="two-stage")
    assert staged.verdict.ok and verify(scenario, staged.scenario).ok
    if staged.info.certified:
        coupled = decompose(scenario, method="coupled")
        assert staged.objective <= coupled.objective * (1 + 10 * OPTIMALITY_TOL)
    else:  # nothing to decompose, the fall-back, or boxes shrunk beyond the tolerance
        assert (staged.info.method in ("coupled", "two-stage fall-back, coupled")
                or any("shrunk boxes" in note for note in staged.info.notes))


def test_a_stalled_coupled_program_below_the_threshold_is_solved_by_the_two_stage_path() -> None:
    """Clarabel stalls on this scenario's coupled witness program (9 tasks, below the
    two-stage threshold); decompose tries the two-stage path before giving up, says so, and
    the answer is verified and certified like any two-stage one."""
    from pathlib import Path

    from stldecomp import DecompositionError, load_scenario

    scenario = load_scenario(Path(__file__).parent / "data" / "coupled_stall_3d.yaml")
    with pytest.raises(DecompositionError, match="InsufficientProgress"):
        decompose(scenario, method="coupled")  # the stall itself, as the user's choice keeps it
    d = decompose(scenario)
    assert d.verdict.ok
    assert d.info.method.startswith("two-stage")
    assert any("stalled" in note for note in d.info.notes)
    assert d.info.certified
    assert verify(scenario, d.scenario).ok
