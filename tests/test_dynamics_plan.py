"""The plan is per model (issue 12 item 3): the reach, the rest-to-rest profile, the check."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp import Always, Ball, Scenario, Task, check, simulate
from stldecomp.control.dynamics import DoubleIntegrator, Unicycle
from stldecomp.generate import generate_scenario
from stldecomp.plan import (
    PLAN_SPEED_MARGIN,
    Plan,
    PlanMotion,
    check_plan,
    make_plan,
    plan_motion,
    profile,
    unit_h,
)
from stldecomp.scenario import DynamicsSpec

#: Room for floating point in "within the model's limits".
LIMIT_TOL = 1e-9
DI = DynamicsSpec("double-integrator")


def _far(model: DynamicsSpec | None) -> Scenario:
    """8 units in 1 s: a single integrator at v = 10 reaches it, a double integrator at ā = 5
    does not (rest to rest: (1 - μ) ā/4 = 1.125)."""
    return Scenario(name="far", dim=2, agents={1: (0.0, 0.0)}, max_speed=10.0, dynamics=model,
                    tasks=(Task(Always(1, 2), Ball((8.0, 0.0), 0.5), agent=1, id="dash"),))


def test_check_judges_reachability_with_the_agents_model() -> None:
    assert not any(f.kind == "unreachable" for f in check(_far(None)).findings)
    found = [f for f in check(_far(DI)).findings if f.kind == "unreachable"]
    assert found and "dash" in found[0].message


def test_the_profile_is_monotone_and_its_speed_and_acceleration_are_as_stated() -> None:
    tau = np.linspace(0.0, 1.0, 2001)
    for f in (0.0, 0.1, 0.25, 0.5):
        s, ds, dds = profile(tau, np.full_like(tau, f))
        assert s[0] == 0.0 and s[-1] == pytest.approx(1.0, abs=1e-15)
        assert np.all(np.diff(s) >= 0.0)
        np.testing.assert_allclose(np.gradient(s, tau), ds, atol=5e-3)
        if f > 0:
            assert ds.max() == pytest.approx(1.0 / (1.0 - f))
            assert np.abs(dds).max() == pytest.approx(1.0 / (f * (1.0 - f)))
            assert ds[0] == 0.0 and ds[-1] == pytest.approx(0.0, abs=1e-12)


def _paper_like() -> Scenario:
    return generate_scenario(8, seed=4, feasible=True).with_dynamics(DI)


def test_a_double_integrator_plan_stays_within_its_speed_and_acceleration_and_holds_every_task() -> None:
    s = _paper_like()
    plan = make_plan(s)
    assert plan.profiled and plan.motion == plan_motion(s)
    model = DoubleIntegrator(2, s.speed_bound)
    v, a, _ = model.plan_limits(PLAN_SPEED_MARGIN)
    times = np.linspace(plan.t0, float(plan.times[-1]), 4001)
    for t in times:
        assert np.all(np.abs(plan.velocity(float(t))) <= (1 - PLAN_SPEED_MARGIN) * v + LIMIT_TOL)
        assert np.all(np.abs(plan.acceleration(float(t))) <= (1 - PLAN_SPEED_MARGIN) * a + LIMIT_TOL)
    # rest at every knot: the velocity is continuous and zero there
    for k in range(1, len(plan.times) - 1):
        stops = plan.knots[k]
        assert np.all(np.abs(plan.velocity(float(plan.times[k]))[stops]) <= LIMIT_TOL)
    # every task, sampled densely, holds with the plan's depth (the convexity argument)
    index = {a: i for i, a in enumerate(plan.agents)}
    for task in s.tasks:
        lo, hi = task.active_interval
        for t in np.linspace(lo, hi, 41):
            w = plan.position(float(t))
            z = w[index[task.agents[-1]]] - (w[index[task.edge[0]]] if task.edge else 0.0)
            assert float(unit_h(task.predicate, z)) >= plan.depth - 1e-9


def test_the_saved_plan_keeps_its_motion_and_knots_and_a_faster_motion_is_refused() -> None:
    s = _paper_like()
    plan = make_plan(s)
    back = Plan.from_dict(plan.to_dict(), s)
    assert back.motion == plan.motion
    for t in np.linspace(0.0, float(plan.times[-1]), 97):
        np.testing.assert_array_equal(back.position(float(t)), plan.position(float(t)))
    assert check_plan(s, back).ok
    motion = plan.motion
    assert motion is not None
    faster = replace(motion, accel=tuple(2 * a for a in motion.accel))
    forged = Plan(plan.times, plan.agents, plan.positions, plan.speed, plan.speed_margin, plan.depth,
                  faster, plan.knots)
    result = check_plan(s, forged)
    assert not result.ok and any("motion" in r for r in result.reasons)
    # the same plan is refused for single integrators at v (it is not their constant-speed plan)
    assert not check_plan(replace(s, dynamics=None), plan).ok


def test_a_unicycle_plan_is_bounded_in_the_two_norm() -> None:
    s = generate_scenario(8, seed=5, feasible=True).with_dynamics(DynamicsSpec("unicycle"))
    plan = make_plan(s)
    assert plan.profiled and plan.motion is not None and all(plan.motion.round)
    v = Unicycle(max_speed=s.speed_bound).max_speed
    for t in np.linspace(0.0, float(plan.times[-1]), 2001):
        speeds = np.linalg.norm(plan.velocity(float(t)), axis=1)
        assert np.all(speeds <= (1 - PLAN_SPEED_MARGIN) * v * (1 + 1e-7))


def test_the_motion_of_single_integrators_is_the_constant_speed_plan() -> None:
    s = generate_scenario(6, seed=2, feasible=True)
    plain = make_plan(s)
    named = make_plan(s.with_dynamics(DynamicsSpec("single-integrator")))
    assert plain.motion is None and named.motion is None
    np.testing.assert_array_equal(plain.positions, named.positions)
    assert PlanMotion((1.0,)).is_linear


@pytest.mark.parametrize("seed", [1, 2])
def test_double_integrators_track_their_plan_with_zero_slack_on_generated_scenarios(seed) -> None:
    s = generate_scenario(10, seed=seed, feasible=True).with_dynamics(DI)
    m = simulate(s).metrics
    assert m.controller == "witness" and m.clean and m.satisfied, m.summary()
    assert m.guaranteed and m.max_input_violation == 0.0, m.summary()


# ---------------------------------------------------------------- plan-level collision margins
def _closest(plan: Plan) -> float:
    best = np.inf
    for t in np.linspace(plan.t0, float(plan.times[-1]), 1401):
        P = plan.position(float(t))
        D = np.linalg.norm(P[:, None] - P[None], axis=2)
        np.fill_diagonal(D, np.inf)
        best = min(best, float(D.min()))
    return best


@pytest.mark.parametrize("model", ["single-integrator", "double-integrator"])
def test_with_a_safety_radius_the_plan_keeps_the_swapping_lines_apart_where_the_tasks_allow(model) -> None:
    from pathlib import Path

    from stldecomp import load_scenario
    from stldecomp.plan import SEPARATION_DEPTH_SHARE, separation_distance

    s = load_scenario(Path(__file__).resolve().parent.parent / "examples" / "swap.yaml")
    s = s.with_dynamics(DynamicsSpec(model))
    first = make_plan(s, separate=False)
    apart = make_plan(s)
    assert _closest(first) < 0.5 * s.safety_radius          # straight through each other
    # passing beside, as far as the depth the plan may give up allows (the balls' depth 1, at
    # most 10 % of it: measured 0.30 -> 0.40)
    assert _closest(apart) > _closest(first) + 0.05
    assert apart.depth >= SEPARATION_DEPTH_SHARE * first.depth * (1 - 1e-6)   # solver tolerance
    assert check_plan(s, apart).ok
    # no radius: no separation, the first plan itself
    plain = make_plan(replace(s, safety_radius=None))
    np.testing.assert_array_equal(plain.positions, first.positions)
    assert separation_distance(replace(s, safety_radius=None)) is None


@pytest.mark.parametrize("model", ["single-integrator", "double-integrator", "unicycle"])
def test_the_martian_mission_with_a_safety_radius_holds_and_keeps_the_radius(model) -> None:
    from pathlib import Path

    from stldecomp import load_scenario
    from stldecomp.control.dynamics import team_dynamics
    from stldecomp.control.safety import discretisation_allowance

    radius = 0.1   # the robots start 0.46 apart; they regather within 2 of robot 1
    s = load_scenario(Path(__file__).resolve().parent.parent / "examples" / "martian_mission.yaml")
    s = replace(s, safety_radius=radius).with_dynamics(DynamicsSpec(model))
    result = simulate(s)
    m = result.metrics
    # the plan keeps robots apart where it can, and the collision rows follow the plan's
    # clearance (plan collision tubes): no slack with any model
    assert m.satisfied and m.clean and m.max_safety_slack == 0.0, m.summary()
    allowance = discretisation_allowance(team_dynamics(s).models, m.dt)
    assert m.min_distance >= radius - allowance, m.summary()


# ---------------------------------------------------------------- teams that mix the models
def _mixed(scenario: Scenario, other: str) -> Scenario:
    every_other = {a: DI for a in scenario.agent_ids[::2]}
    return replace(scenario.with_dynamics(DynamicsSpec(other)), agent_dynamics=every_other)


@pytest.mark.parametrize("other", ["single-integrator", "unicycle"])
def test_double_integrators_mixed_with_other_models_each_track_their_own_plan(other) -> None:
    from pathlib import Path

    from stldecomp import load_scenario

    s = _mixed(load_scenario(Path(__file__).resolve().parent.parent / "examples"
                             / "paper_8_agents.yaml"), other)
    result = simulate(s)
    m = result.metrics
    assert m.models == {"double-integrator": 4, other: 4}
    assert m.controller == "witness" and m.satisfied and m.clean, m.summary()
    assert result.decomposition is not None and result.decomposition.plan is not None
    assert result.decomposition.plan.profiled   # the team's profile: the double integrators'
    if other == "single-integrator":
        assert m.guaranteed, m.summary()        # both models track exactly (ε ~ 1e-14)
    lo, hi = result.dynamics.input_bounds()
    assert np.all(result.inputs >= lo - 1e-12) and np.all(result.inputs <= hi + 1e-12)


@pytest.mark.parametrize("other", ["single-integrator", "unicycle"])
def test_the_nominal_and_paper_controllers_run_mixed_teams_and_safety_wins(other) -> None:
    from pathlib import Path

    from stldecomp import load_scenario
    from stldecomp.control.dynamics import team_dynamics
    from stldecomp.control.safety import discretisation_allowance

    radius = 1.0
    s = _mixed(replace(load_scenario(Path(__file__).resolve().parent.parent / "examples"
                                     / "paper_8_agents.yaml"), safety_radius=radius), other)
    allowance = discretisation_allowance(team_dynamics(s).models, 0.05)
    for controller in ("nominal", "paper"):
        result = simulate(s, controller=controller)
        m = result.metrics
        assert m.controller == controller and m.qp_failures == 0, m.summary()
        assert m.min_distance >= radius - allowance, m.summary()
        lo, hi = result.dynamics.input_bounds()
        assert np.all(result.inputs >= lo - LIMIT_TOL) and np.all(result.inputs <= hi + LIMIT_TOL)
        if controller == "nominal":   # the formation law satisfies the paper's example
            assert m.satisfied and m.max_safety_slack == 0.0, m.summary()
        # (the paper's min ||u||² needs slack on the tasks, as for one model; a double
        # integrator rushing at two single integrators may even need it on its own halves of
        # the mixed pairs, which the single integrators' whole conditions then make up for)


@pytest.mark.parametrize("other", ["single-integrator", "unicycle"])
def test_a_mixed_paper_team_keeps_the_safety_radius_and_satisfies_psi(other) -> None:
    from pathlib import Path

    from stldecomp import load_scenario

    radius = 1.0
    s = _mixed(replace(load_scenario(Path(__file__).resolve().parent.parent / "examples"
                                     / "paper_8_agents.yaml"), safety_radius=radius), other)
    result = simulate(s)
    m = result.metrics
    assert m.models == {"double-integrator": 4, other: 4}
    assert m.satisfied and m.clean and m.max_safety_slack == 0.0, m.summary()
    assert m.min_distance >= radius, m.summary()
    lo, hi = result.dynamics.input_bounds()
    assert np.all(result.inputs >= lo - LIMIT_TOL) and np.all(result.inputs <= hi + LIMIT_TOL)


def test_in_a_mixed_pair_the_degree_1_agent_takes_the_whole_condition_when_the_double_integrator_rushes_in() -> None:
    from stldecomp.control.dynamics import SingleIntegrator
    from stldecomp.control.safety import SafetyModel

    team = SafetyModel.of([DoubleIntegrator(2, 10.0, 5.0), SingleIntegrator(2, 10.0)], radius=1.0)
    y = np.array([[0.0, 0.0], [2.0, 0.0]])            # h = 1, û = +x from the DI to the other
    k = team.gain
    for speed, rhs_b in ((0.0, -0.5 * k), (4.0, 4.0 - k)):   # ½κh = 2.5 < 4: its half is not kept
        ydot = np.array([[speed, 0.0], [0.0, 0.0]])
        rows = team.rows(y, ydot)
        by_agent = dict(zip(rows.agent.tolist(), zip(rows.G.tolist(), rows.rhs.tolist())))
        G_b, r_b = by_agent[1]
        assert G_b == [1.0, 0.0] and r_b == pytest.approx(rhs_b)
        # the DI's own half h_a = ½κh - c: -û·u_a >= -½κ²h + 3/2 κ c + ½κ min(s_b, ½κh)
        G_a, r_a = by_agent[0]
        assert G_a == [-1.0, 0.0]
        assert r_a == pytest.approx(-0.5 * k * k + 1.5 * k * speed + 0.5 * k * 0.5 * k)


def test_the_degree_1_agent_of_a_mixed_edge_writes_the_whole_first_order_tube() -> None:
    from stldecomp import decompose
    from stldecomp.control.controller import TeamController
    from stldecomp.control.tracking import _tube, tube_rows_whole

    s = decompose(_mixed(generate_scenario(6, seed=3, feasible=True), "single-integrator")).scenario
    team = TeamController(s)
    ref = team.reference
    assert ref is not None
    rows = team.rows
    t = 0.5 * s.horizon
    _, _, yp, yp_dot = ref.sample(t, None)
    rng = np.random.default_rng(5)
    own = rng.normal(size=yp.shape)                 # any velocity of the writing agent...
    known = yp_dot - rows.sign[:, None] * own       # ...and the rest of ė along the plan
    G, rhs = tube_rows_whole(rows, ref, yp, yp, yp_dot, known, t, team.gains)
    beta, beta_dot, _ = _tube(ref, rows, t, team.gains)
    live = np.isfinite(rhs)
    assert live.any()
    # on the plan (b = β) the whole condition holds with room κβ + β̇ = β(κ - λ), whatever
    # the split of ė between the writing agent and the other
    room = np.einsum("rn,rn->r", G, own) - rhs
    np.testing.assert_allclose(room[live], (team.gains.cbf_gain * beta + beta_dot)[live],
                               rtol=1e-9, atol=1e-9)
    assert np.all(room[live] > 0)


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 10_000), other=st.sampled_from(["single-integrator", "unicycle"]))
def test_random_mixed_teams_with_a_safety_radius_keep_it_up_to_the_allowance(seed, other) -> None:
    from stldecomp.control.dynamics import team_dynamics
    from stldecomp.control.safety import discretisation_allowance, min_pairwise_distance

    s = _mixed(generate_scenario(5, seed=seed, feasible=True), other)
    start = np.array([s.agents[a] for a in s.agent_ids])
    radius = min(1.0, 0.5 * min_pairwise_distance(start[None])[0])
    s = replace(s, safety_radius=radius)
    result = simulate(s, t_end=min(s.horizon, 20.0))
    m = result.metrics
    allowance = discretisation_allowance(team_dynamics(s).models, m.dt)
    assert m.max_safety_slack == 0.0 and m.qp_failures == 0, m.summary()
    assert m.min_distance >= radius * (1 - 1e-6) - allowance, m.summary()
    lo, hi = result.dynamics.input_bounds()
    assert np.all(result.inputs >= lo[None] - LIMIT_TOL) and np.all(result.inputs <= hi[None] + LIMIT_TOL)


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 10_000), other=st.sampled_from(["single-integrator", "unicycle"]))
def test_random_mixed_teams_keep_every_input_in_its_box_and_the_double_integrators_within_their_speed(
        seed, other) -> None:
    s = _mixed(generate_scenario(5, seed=seed, feasible=True), other)
    result = simulate(s, t_end=min(s.horizon, 20.0))
    team = result.dynamics
    lo, hi = team.input_bounds()
    assert np.all(result.inputs >= lo[None] - LIMIT_TOL) and np.all(result.inputs <= hi[None] + LIMIT_TOL)
    for model, idx in team.groups:
        if isinstance(model, DoubleIntegrator):
            speeds = result.states[:, idx, model.dim: 2 * model.dim]
            assert np.all(np.abs(speeds) <= model.max_speed + LIMIT_TOL)
    assert result.metrics.controller == "witness" and result.metrics.qp_failures == 0
