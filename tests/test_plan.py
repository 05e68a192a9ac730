"""The plan (issue 10): dynamically feasible positions that satisfy ψ̄ over whole intervals, and
the witness controller that tracks it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from paper_example import paper_scenario
from stldecomp import (
    Always,
    Ball,
    Box,
    Eventually,
    Scenario,
    Task,
    decompose,
    load_scenario,
    simulate,
    verify,
)
from stldecomp.control import AgentController, LocalView, TeamController, agent_reference
from stldecomp.errors import InfeasibleError
from stldecomp.generate import FEASIBLE_SPEED, generate_scenario
from stldecomp.plan import (
    PLAN_SPEED_MARGIN,
    Plan,
    check_plan,
    joint_satisfiability,
    make_plan,
    unit_h,
)
from stldecomp.predicates import Polytope

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: Samples per second when a plan is checked between its instants.
DENSE: int = 50
#: Rounding allowed when a densely sampled plan is compared with its certified depth.
ROUND_TOL: float = 1e-9
COARSE_DT: float = 0.1
SEED: int = 7


@pytest.fixture(scope="module")
def paper_decomposition():
    return decompose(paper_scenario())


def _dense_times(plan: Plan, lo: float, hi: float) -> np.ndarray:
    return np.linspace(lo, hi, max(2, int((hi - lo) * DENSE) + 1))


def test_the_plan_holds_every_task_with_its_depth_over_the_whole_interval(paper_decomposition) -> None:
    """Convexity: straight lines between plan points inside the sets stay inside."""
    plan = paper_decomposition.plan
    psi_bar = paper_decomposition.scenario
    assert plan is not None and plan.depth > 0
    index = {a: k for k, a in enumerate(plan.agents)}
    for task in psi_bar.tasks:
        lo, hi = task.active_interval
        for t in _dense_times(plan, lo, hi):
            w = plan.position(float(t))
            z = w[index[task.agents[0]]] if task.edge is None else \
                w[index[task.edge[1]]] - w[index[task.edge[0]]]
            assert unit_h(task.predicate, z) >= plan.depth - ROUND_TOL, (task.id, t)


def test_check_plan_reads_a_plan_out_of_time_order_in_its_order_and_refuses_it(paper_decomposition) -> None:
    bar, plan = paper_decomposition.scenario, paper_decomposition.plan
    order = np.arange(len(plan.times))
    order[1], order[-1] = order[-1], order[1]  # the last instant second: not sorted
    shuffled = Plan(plan.times[order], plan.agents, plan.positions[order], plan.speed,
                    plan.speed_margin, plan.depth)
    assert check_plan(bar, plan, speed=False).ok
    # a task's first and last instants are read in the plan's order, as for a sorted plan: the
    # tasks running through the second instant now have the last one inside their span
    shuffled_check = check_plan(bar, shuffled, speed=False)
    assert not shuffled_check.ok and shuffled_check.depth == -np.inf
    assert all("has no point at the ends of" in r for r in shuffled_check.reasons)
    assert not check_plan(bar, shuffled).ok


def test_the_plan_starts_at_the_initial_states_and_moves_at_most_at_the_margin_speed(
        paper_decomposition) -> None:
    plan = paper_decomposition.plan
    s = paper_decomposition.scenario
    x0 = np.array([s.agents[a] for a in s.agent_ids])
    np.testing.assert_array_equal(plan.position(0.0), x0)
    step = np.abs(np.diff(plan.positions, axis=0)).max(axis=2)
    reach = (1.0 - PLAN_SPEED_MARGIN) * s.speed_bound * np.diff(plan.times)[:, None]
    assert np.all(step <= reach * (1 + 1e-9) + 1e-12)
    assert check_plan(s, plan).ok


def test_the_plan_is_saved_with_psi_bar_and_verified_exactly(paper_decomposition, tmp_path) -> None:
    path = tmp_path / "bar.yaml"
    paper_decomposition.save(path)
    loaded = load_scenario(path)
    saved = Plan.from_dict(loaded.decomposition["plan"], loaded)
    assert check_plan(loaded, saved).ok
    assert saved.depth == pytest.approx(paper_decomposition.plan.depth)
    verdict = verify(paper_scenario(), loaded, witness=saved)
    assert verdict.ok and any("plan certificate" in c for c in verdict.checked)
    moved = saved.positions.copy()
    moved[3, 0] += 40.0  # agent 1 jumps away at one instant
    tampered = Plan(saved.times, saved.agents, moved, saved.speed, saved.speed_margin, saved.depth)
    result = check_plan(loaded, tampered)
    assert not result.ok and result.reasons


def test_simulate_tracks_the_plan_saved_with_a_decomposed_file(paper_decomposition, tmp_path) -> None:
    path = tmp_path / "bar.yaml"
    paper_decomposition.save(path)
    run = simulate(load_scenario(path), dt=COARSE_DT)
    assert run.metrics.plan_depth == pytest.approx(paper_decomposition.plan.depth)
    assert run.metrics.rho_psi_bar > 0 and run.metrics.clean


def test_no_plan_names_the_task_and_the_instant_that_make_it_impossible() -> None:
    s = Scenario(name="far", dim=2, agents={1: (0.0, 0.0)}, max_speed=1.0,
                 tasks=(Task(Always(0, 1), Ball((0.0, 0.0), 1.0), agent=1, id="home"),
                        Task(Always(2, 3), Ball((30.0, 0.0), 1.0), agent=1, id="far")))
    with pytest.raises(InfeasibleError) as info:
        make_plan(s)
    assert "far" in info.value.tasks and "t = 2" in str(info.value)
    assert joint_satisfiability(s, speed=False).satisfiable  # only the speed makes it impossible


def test_a_plan_can_start_later_from_other_states() -> None:
    """Re-planning: the same program from (t0, x0)."""
    s = Scenario(name="two", dim=2, agents={1: (0.0, 0.0), 2: (1.0, 0.0)}, communication=((1, 2),),
                 tasks=(Task(Always(2, 4), Ball((5.0, 0.0), 1.0), edge=(1, 2), id="apart"),
                        Task(Always(6, 8), Box((0.0, 3.0), (1.0, 1.0)), agent=1, id="up")))
    x0 = {1: (2.0, 2.0), 2: (7.0, 2.0)}
    plan = make_plan(s, t0=3.0, x0=x0)
    assert plan.t0 == 3.0 and plan.position(3.0).tolist() == [[2.0, 2.0], [7.0, 2.0]]
    assert 2.0 not in plan.times  # the part of the task before t0 is gone
    assert check_plan(s, plan).ok and plan.depth > 0


def test_generated_feasible_scenarios_have_a_plan_at_the_speed_bound() -> None:
    for dim, seed in ((2, 1), (3, 2)):
        s = generate_scenario(12, dim=dim, seed=seed, feasible=True)
        assert s.max_speed == FEASIBLE_SPEED and s.name.endswith("-feasible")
        # the hidden formation is reached at half speed: even the plan at (1 - μ) v / 2 exists
        slow = s.with_tasks(s.tasks, max_speed=FEASIBLE_SPEED / 2 / (1 - PLAN_SPEED_MARGIN))
        assert joint_satisfiability(slow).satisfiable, (dim, seed)


def test_the_plan_meets_every_plan_tube_condition_strictly(paper_decomposition) -> None:
    """Along the plan every barrier row has b = β > 0 and the plan's own input satisfies it."""
    bar = paper_decomposition.scenario
    team = TeamController(bar, controller="witness", plan=paper_decomposition.plan)
    plan = paper_decomposition.plan
    for t in np.arange(0.0, 27.0, 0.7):
        x = plan.position(float(t))
        u_plan = plan.velocity(float(t))
        step = team.control(x, float(t))
        # the plan velocity passes every condition, so the nominal input is the optimum
        np.testing.assert_allclose(step.u, u_plan, atol=1e-9)
        assert not np.any(step.status != 0)


def test_the_vectorised_witness_controller_equals_one_controller_per_agent(paper_decomposition) -> None:
    bar, plan = paper_decomposition.scenario, paper_decomposition.plan
    team = TeamController(bar, controller="witness", plan=plan, period=COARSE_DT)
    agents = {a: AgentController(p, team.dynamics, controller="witness", period=COARSE_DT,
                                 reference=agent_reference(plan, p))
              for a, p in zip(bar.agent_ids, team.plans)}
    ids = bar.agent_ids
    rng = np.random.default_rng(SEED)
    x = np.array([bar.agents[a] for a in ids], dtype=float)
    for k in range(60):
        t = k * COARSE_DT
        joint = team.control(x, t)
        for i, a in enumerate(ids):
            local = agents[a].control(LocalView.of(bar, a, t, x))
            np.testing.assert_allclose(joint.u[i], local.u, atol=1e-9)
            assert joint.status[i] == local.status
        # disturbed, so that rows bind and the QP is solved
        x = team.dynamics.step(x, joint.u, COARSE_DT) + rng.normal(scale=0.3, size=x.shape)


def test_the_witness_nominal_input_uses_only_the_agents_own_plan(paper_decomposition) -> None:
    """Agent i's nominal input: ẇ_i + k_p (w_i - x_i), whatever the other agents' plans are."""
    bar, plan = paper_decomposition.scenario, paper_decomposition.plan
    p = TeamController(bar, plan=plan).plans[0]
    other = plan.positions.copy()
    other[:, 1:, :] += 17.0  # every other agent's plan changes; agent 1's does not
    changed = Plan(plan.times, plan.agents, other, plan.speed, plan.speed_margin, plan.depth)
    view = LocalView.of(bar, bar.agent_ids[0], 3.0, plan.position(3.0) + 0.5)
    mine = AgentController(p, TeamController(bar, plan=plan).dynamics, reference=agent_reference(plan, p))
    theirs = AgentController(p, mine.dynamics, reference=agent_reference(changed, p))
    np.testing.assert_array_equal(mine.conditions(view).u_nominal, theirs.conditions(view).u_nominal)


def test_the_martian_mission_satisfies_psi_and_psi_bar_without_slack() -> None:
    """The 15-agent mission of the follow-up paper (max velocity 1.8)."""
    s = load_scenario(EXAMPLES / "martian_mission.yaml")
    assert len(s.agents) == 15 and s.max_speed == 1.8
    assert all(isinstance(t.predicate, Polytope) for t in s.tasks)
    run = simulate(s, dt=COARSE_DT)
    m = run.metrics
    assert m.rho_psi > 0 and m.rho_psi_bar > 0, m.tasks
    assert m.slack_steps == 0 and m.qp_failures == 0
    assert m.guaranteed  # 2 ε < δ


def test_the_paper_example_with_every_controller() -> None:
    s = paper_scenario()
    d = decompose(s)
    witness = simulate(s, dt=COARSE_DT, decomposition=d).metrics
    assert witness.rho_psi > 0 and witness.clean and witness.controller == "witness"
    nominal = simulate(s, dt=COARSE_DT, decomposition=d, controller="nominal").metrics
    assert nominal.controller == "nominal" and np.isnan(nominal.tracking_error)
    paper = simulate(s, dt=COARSE_DT, decomposition=d, controller="paper").metrics
    assert paper.qp_solves > witness.qp_solves  # min ||u||² leaves the work to the barriers
    with pytest.raises(ValueError, match="unknown controller"):
        simulate(s, dt=COARSE_DT, decomposition=d, controller="fast")  # type: ignore[arg-type]


def test_an_eventually_task_of_the_plan_is_met_at_its_instant() -> None:
    s = Scenario(name="f", dim=2, agents={1: (0.0, 0.0)}, max_speed=2.0,
                 tasks=(Task(Eventually(2, 9, at=5), Ball((8.0, 0.0), 1.0), agent=1, id="f"),))
    plan = make_plan(s)
    assert 5.0 in plan.times
    assert unit_h(s.tasks[0].predicate, plan.position(5.0)[0]) >= plan.depth - ROUND_TOL


def test_the_witness_plan_joins_each_agents_points_as_np_interp_does(paper_decomposition) -> None:
    # certify builds the plan of all agents at once; each agent's path is its own witness
    # points joined by straight lines from x0, held after the last, bit for bit as np.interp
    from stldecomp.plan import certify

    d = paper_decomposition
    plan = certify(d.scenario, d.witness).plan
    times = plan.times
    for k, a in enumerate(plan.agents):
        ts = [0.0] + [t for t in sorted(d.witness) if a in d.witness[t]]
        ps = np.array([d.scenario.agents[a]] + [d.witness[t][a] for t in ts[1:]], dtype=float)
        for i in range(d.scenario.dim):
            assert np.array_equal(plan.positions[:, k, i], np.interp(times, ts, ps[:, i]))


def test_a_witness_with_a_gap_between_points_is_joined_as_np_interp_does(paper_decomposition) -> None:
    # without gaps only holds after the last points are filled (one gather); an agent without
    # a point between two of its points takes the straight line there, as np.interp gives it
    from stldecomp.plan import _witness_dense

    d = paper_decomposition
    first = min(d.witness)
    gap = sorted(d.witness)[1]
    agent = next(a for a in d.witness[gap] if all(a in d.witness[t] for t in sorted(d.witness)[:3]))
    for cut in ({}, {gap: agent}, {first: agent}):
        witness = {t: {a: p for a, p in pos.items() if cut.get(t) != a} for t, pos in d.witness.items()}
        times, positions, knots = _witness_dense(d.scenario, witness)
        for k, a in enumerate(d.scenario.agent_ids):
            ts = [0.0] + [t for t in sorted(witness) if a in witness[t]]
            ps = np.array([d.scenario.agents[a]] + [witness[t][a] for t in ts[1:]], dtype=float)
            assert knots[:, k].tolist() == [t in ts for t in times.tolist()]
            for i in range(d.scenario.dim):
                assert np.array_equal(positions[:, k, i], np.interp(times, ts, ps[:, i]))


def test_a_plan_or_witness_with_a_nan_position_certifies_nothing(paper_decomposition) -> None:
    # A NaN compares false with every bound: every check passed it (the witness of the paper
    # example with one NaN coordinate verified, common depth 0.981).
    from stldecomp.plan import certify

    d = paper_decomposition
    last = max(d.witness)
    agent = next(iter(d.witness[last]))
    bad = {t: dict(pos) for t, pos in d.witness.items()}
    bad[last][agent] = (float("nan"), *bad[last][agent][1:])
    assert certify(d.scenario, bad) is None
    verdict = verify(d.original, d.scenario, witness=bad)
    assert "witness certificate" not in verdict.format()
    plan = d.plan
    positions = plan.positions.copy()
    positions[-1, 0, 0] = np.inf
    wrong = Plan(plan.times, plan.agents, positions, plan.speed, plan.speed_margin, 0.0, plan.motion)
    checked = check_plan(d.scenario, wrong)
    assert not checked.ok and "not finite" in checked.reasons[-1]


def test_with_depth_is_the_same_plan_with_another_depth(paper_decomposition) -> None:
    plan = paper_decomposition.plan
    other = plan.with_depth(0.25)
    assert other.depth == 0.25 and plan.depth != 0.25
    assert other.positions is plan.positions and other.times is plan.times
    assert np.array_equal(other.position(12.5), plan.position(12.5))
