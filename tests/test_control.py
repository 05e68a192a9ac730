"""The distributed controller of Sec. VI: barrier rows, half shares, schedules, the 1-hop rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from paper_example import paper_scenario
from stldecomp import (
    Always,
    Ball,
    Box,
    Eventually,
    Polytope,
    Scenario,
    ScenarioError,
    Task,
    decompose,
)
from stldecomp.control import (
    AgentController,
    Gains,
    LocalView,
    QPStatus,
    Rows,
    SingleIntegrator,
    TeamController,
    plan_agent,
    smooth_pieces,
    task_schedule,
)
from stldecomp.control.barriers import initial_level, ramp, ramp_parameters
from stldecomp.simulation import simulate
from stldecomp.stl import task_robustness

SEED = 11
#: Agreement between the vectorised team controller and one controller per agent.
AGREE_TOL = 1e-9
#: Floating-point room in identities that hold exactly in real arithmetic.
EXACT_TOL = 1e-12
#: Coarse step for closed-loop tests (the default is 0.05 s).
COARSE_DT = 0.1


def one_agent(task: Task, start=(0.0, 0.0), **kw) -> Scenario:
    return Scenario(name="one", dim=len(start), agents={1: start}, tasks=(task,), **kw)


def pair(task: Task, starts=((0.0, 0.0), (1.0, 0.0))) -> Scenario:
    return Scenario(name="pair", dim=2, agents={1: starts[0], 2: starts[1]},
                    communication=((1, 2),), tasks=(task,))


# ------------------------------------------------------------------------ barrier pieces
@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=2, max_size=2),
       st.floats(0.1, 5.0), st.lists(st.floats(-20, 20), min_size=2, max_size=2))
def test_the_smooth_ball_barrier_has_the_ball_as_its_zero_superlevel_set(centre, radius, z) -> None:
    """h̃ = sqrt(r² + ε²) - sqrt(||z - c||² + ε²): h̃ >= 0 iff h >= 0, h̃ <= h inside, |h̃ - h| < ε."""
    ball = Ball(centre, radius)
    gains = Gains()
    pieces = smooth_pieces(ball, gains.ball_smoothing)
    h_tilde, grad = Rows.evaluate_pieces(pieces, np.array([z], dtype=float))
    h = float(ball.h(np.array(z)))
    eps = gains.ball_smoothing * radius
    assert (h_tilde[0] >= 0) == (h >= 0) or abs(h) < EXACT_TOL * 100
    assert abs(h_tilde[0] - h) < eps
    if h >= 0:
        assert h_tilde[0] <= h + EXACT_TOL
    assert np.linalg.norm(grad[0]) < 1.0


def test_a_box_enters_face_by_face_and_every_face_above_m_means_the_box_h_is_above_m() -> None:
    box = Box((1.0, -2.0), (4.0, 2.0))
    pieces = smooth_pieces(box)
    assert pieces.count == 4 and pieces.depth == 1.0
    rng = np.random.default_rng(SEED)
    z = rng.uniform(-5, 5, size=(500, 2))
    faces = np.stack([Rows.evaluate_pieces(pieces, np.broadcast_to(p, (4, 2)))[0] for p in z])
    np.testing.assert_allclose(faces.min(axis=1), box.h(z), atol=EXACT_TOL)


def test_polytope_faces_are_scaled_to_signed_distances() -> None:
    half_plane = Polytope([[0.0, -3.0]], [-6.0])  # y >= 2
    pieces = smooth_pieces(half_plane)
    assert math.isinf(pieces.depth)
    h, grad = Rows.evaluate_pieces(pieces, np.array([[7.0, 5.0]]))
    assert h[0] == pytest.approx(3.0) and grad[0].tolist() == [0.0, 1.0]


# ------------------------------------------------------------------------------- ramps
@settings(max_examples=200, deadline=None)
@given(st.floats(-200, 0.2), st.floats(0.05, 0.5), st.floats(0.01, 30.0), st.floats(0.1, 5.0))
def test_the_ramp_reaches_the_margin_exactly_at_the_target_and_never_falls(ell0, margin, duration,
                                                                           kappa) -> None:
    aim = 2.0 * margin
    ell0 = min(ell0, margin - 1e-3)
    args = [np.array([v]) for v in (ell0, margin, aim, duration)]
    slope, lam = ramp_parameters(*args, tail_rate=0.5 * kappa)
    times = np.linspace(0.0, duration, 400)
    values = np.array([ramp(args[0], args[1], args[2], slope, lam, np.zeros(1), args[3], t)[0][0]
                       for t in times])
    assert values[0] == pytest.approx(ell0, abs=1e-9)
    assert values[-1] == pytest.approx(margin, abs=1e-9)
    assert np.all(np.diff(values) >= -1e-9)
    end = ramp(args[0], args[1], args[2], slope, lam, np.zeros(1), args[3], duration * (1 - 1e-12))
    assert end[0][0] == pytest.approx(margin, abs=1e-6 * max(1.0, abs(ell0)))


def test_a_row_at_the_nominal_depth_asks_for_nothing_in_the_ramps_tail() -> None:
    """dℓ/dt - κ(m̂ - ℓ) < 0 once the ramp bends towards m̂ with λ = κ/2."""
    gains = Gains()
    ell0, margin, aim, duration = (np.array([v]) for v in (-40.0, 0.3, 0.6, 10.0))
    lam = gains.tail_fraction * gains.cbf_gain
    slope, lam_used = ramp_parameters(ell0, margin, aim, duration, lam)
    assert lam_used[0] == lam
    bend = (aim - ell0 - slope / lam) / slope
    for t in np.linspace(bend[0], duration[0] - 1e-6, 50):
        ell, ell_dot = ramp(ell0, margin, aim, slope, lam_used, np.zeros(1), duration, float(t))
        assert ell_dot[0] - gains.cbf_gain * (aim[0] - ell[0]) < 0


def test_initialisation_gives_room_in_proportion_to_the_way_still_to_go() -> None:
    gains = Gains(clearance_fraction=1.0, initial_clearance=0.1)
    h0, margin = np.array([-10.0, 5.0]), np.array([0.3, 0.3])
    ell0 = initial_level(h0, margin, gains)
    np.testing.assert_allclose(h0 - ell0, [1.0 * 10.3 + 0.1, 5.0 - 0.3 + 0.1])


# --------------------------------------------------------------------------- schedules
def test_a_later_task_is_activated_when_the_earlier_tasks_of_its_agents_are_released() -> None:
    first = Task(Always(0, 2), Ball((0.0, 0.0), 1.0), agent=1, id="first")
    reach = Task(Eventually(3, 4, at=4), Ball((5.0, 0.0), 1.0), agent=1, id="reach")
    other = Task(Always(0, 3.5), Ball((0.0, 0.0), 1.0), agent=2, id="other")  # not agent 1's
    second = Task(Always(5, 7), Ball((9.0, 0.0), 1.0), agent=1, id="second")
    tasks = [first, reach, other, second]
    assert task_schedule(first, tasks).activation == 0.0
    assert task_schedule(reach, tasks).activation == 2.0
    assert task_schedule(second, tasks).activation == 4.0  # the F task is released at t̄ = 4
    assert (task_schedule(second, tasks).target, task_schedule(second, tasks).release) == (5.0, 7.0)


def test_release_and_reinitialisation_take_the_agent_from_one_set_to_the_next() -> None:
    first = Task(Always(0, 2), Ball((0.0, 0.0), 1.0), agent=1, id="first")
    second = Task(Always(6, 8), Ball((12.0, 0.0), 1.0), agent=1, id="second")
    s = Scenario(name="two-phases", dim=2, agents={1: (0.0, 0.0)}, tasks=(first, second))
    gains = Gains()
    controller = AgentController(plan_agent(s, 1, gains), SingleIntegrator(2), gains,
                                 controller="nominal")
    rows = controller.plan.rows
    second_rows = np.array([rows.tasks[k].id == "second" for k in rows.task])
    margin = float(rows.margin[second_rows][0])
    x, dt = np.zeros(2), COARSE_DT
    reinitialised_at = None
    for k in range(round(8.0 / dt) + 1):
        t = k * dt
        view = LocalView(1, t, {1: x})
        c = controller.conditions(view)
        first_active = c.active[~second_rows].any()
        second_active = c.active[second_rows].any()
        assert first_active == (t < 2.0 - 1e-9)  # released at its end point b = 2
        if second_active and reinitialised_at is None:
            reinitialised_at = t
            # γ is fixed by the state now: b = c D + δ0 with D the way the task still has to go.
            h_now = Rows.evaluate_pieces(smooth_pieces(second.predicate), x[None, :])[0][0]
            way = margin - h_now
            assert c.b[second_rows][0] == pytest.approx(
                gains.clearance_fraction * way + gains.initial_clearance)
        x = x + dt * controller.control(view).u
    assert reinitialised_at == pytest.approx(2.0)  # the release of "first" activates "second"
    result = simulate(s, dt=dt, gains=gains, controller="nominal")
    assert result.metrics.tasks["first"] > 0 and result.metrics.tasks["second"] > 0
    assert result.metrics.clean
    # The agent leaves the first ball once released: it could not reach the second one otherwise.
    assert first.predicate.h(result.trajectory.state(1)[-1]) < 0


# ---------------------------------------------------------------------- closed loops
def test_one_agent_with_G_on_a_ball_reaches_it_in_time_and_stays_inside() -> None:
    task = Task(Always(4, 6), Ball((8.0, -3.0), 1.5), agent=1, id="stay")
    result = simulate(one_agent(task), dt=COARSE_DT)
    m = result.metrics
    assert m.rho_psi > 0 and m.clean
    inside = task.predicate.h(result.trajectory.state(1))
    window = (result.trajectory.times >= 4 - 1e-9) & (result.trajectory.times <= 6 + 1e-9)
    assert np.all(inside[window] > 0)
    assert np.all(np.abs(result.inputs) <= SingleIntegrator(2).max_speed + EXACT_TOL)


def test_an_eventually_task_is_met_at_its_instant_t_bar() -> None:
    task = Task(Eventually(2, 9, at=5), Polytope([[-1.0, 0.0]], [-6.0]), agent=1, id="x>=6")
    result = simulate(one_agent(task), dt=COARSE_DT)
    k = int(np.argmin(np.abs(result.trajectory.times - 5.0)))
    assert result.trajectory.states[k, 0, 0] > 6.0
    assert result.metrics.rho_psi > 0 and result.metrics.clean


def test_the_two_agents_shares_of_an_edge_add_up_to_the_centralised_condition() -> None:
    """Agent j's row σ∇h̃·u_j >= ½(dℓ/dt - κb) plus agent i's is ∇h̃·(u_j - u_i) >= dℓ/dt - κb."""
    box = Box((6.0, 2.0), (2.0, 1.0))
    task = Task(Always(3, 5), box, edge=(1, 2), id="rel")
    s = pair(task)
    gains = Gains()
    controllers = {a: AgentController(plan_agent(s, a, gains), SingleIntegrator(2), gains,
                                      controller="nominal") for a in (1, 2)}
    rng = np.random.default_rng(SEED)
    x = {1: np.array([0.0, 0.0]), 2: np.array([1.0, 0.0])}
    pieces = smooth_pieces(box)
    for t in (0.0, 1.0, 2.5):
        c1 = controllers[1].conditions(LocalView(1, t, {1: x[1], 2: x[2]}))
        c2 = controllers[2].conditions(LocalView(2, t, {1: x[1], 2: x[2]}))
        e = x[2] - x[1]
        _, grad = Rows.evaluate_pieces(pieces, np.broadcast_to(e, (pieces.count, 2)))
        np.testing.assert_allclose(c1.rhs, c2.rhs, atol=EXACT_TOL)  # half each
        for _ in range(20):
            u1, u2 = rng.normal(size=2), rng.normal(size=2)
            np.testing.assert_allclose(c1.G @ u1 + c2.G @ u2, grad @ (u2 - u1), atol=EXACT_TOL)
        x = {1: x[1] + rng.normal(size=2), 2: x[2] + rng.normal(size=2)}
    result = simulate(s, dt=COARSE_DT, controller="nominal")
    assert result.metrics.rho_psi > 0 and result.metrics.clean


def test_a_conjunction_on_one_edge_and_on_one_agent_is_satisfied_as_a_whole() -> None:
    """Remark 1: several tasks on the same edge (and on the same agent) all hold."""
    tasks = (
        Task(Always(4, 8), Ball((5.0, 0.0), 2.0), edge=(1, 2), id="near"),
        Task(Always(2, 9), Polytope([[0.0, -1.0]], [-0.5]), edge=(1, 2), id="above"),  # e_y >= 0.5
        Task(Eventually(5, 9, at=6), Box((-3.0, 3.0), (2.0, 2.0)), agent=1, id="visit"),
        Task(Always(7, 9), Polytope([[1.0, 0.0]], [0.0]), agent=1, id="left"),  # x_1 <= 0
    )
    s = Scenario(name="conj", dim=2, agents={1: (0.0, 0.0), 2: (0.0, -4.0)},
                 communication=((1, 2),), tasks=tasks)
    result = simulate(s, dt=COARSE_DT)
    assert all(v > 0 for v in result.metrics.tasks.values()), result.metrics.tasks
    assert result.metrics.clean


def test_slack_is_used_and_reported_when_the_input_bound_makes_a_task_impossible() -> None:
    task = Task(Always(1, 2), Ball((30.0, 0.0), 1.0), agent=1, id="too-far")
    s = one_agent(task, max_speed=2.0)
    result = simulate(s, dt=COARSE_DT, controller="nominal")
    m = result.metrics
    assert m.max_slack > 0 and m.slack_steps > 0 and not m.clean
    assert np.any(result.status == QPStatus.SLACK)
    assert m.rho_psi < 0
    assert "warning" in m.summary()


def test_an_input_affine_model_with_drift_is_controlled_through_f_and_g() -> None:
    """ẋ = f(x) + g(x) u with a drift pulling to the origin and a gain 2 on the input."""

    class Drifting:
        dim = 2
        input_dim = 2

        def f(self, x):
            return -0.2 * np.asarray(x)

        def g(self, x):
            x = np.asarray(x)
            return np.broadcast_to(2.0 * np.eye(2), (*x.shape[:-1], 2, 2))

        def input_bounds(self):
            return -np.full(2, 5.0), np.full(2, 5.0)

        def step(self, x, u, dt):
            from stldecomp.control.dynamics import rk4_step

            return rk4_step(self, x, u, dt)

    task = Task(Always(3, 6), Ball((6.0, 2.0), 1.0), agent=1, id="hold")
    result = simulate(one_agent(task), dt=COARSE_DT, dynamics=Drifting())
    assert result.metrics.rho_psi > 0 and result.metrics.clean


# ------------------------------------------------------------------------- 1-hop rule
@pytest.fixture(scope="module")
def paper_bar():
    s = paper_scenario()
    return s, decompose(s).scenario


def test_a_view_shows_only_the_agent_and_its_communication_neighbours(paper_bar) -> None:
    s, _ = paper_bar
    x = np.array([s.agents[a] for a in s.agent_ids], dtype=float)
    view = LocalView.of(s, 5, 0.0, x)
    assert set(view.states) == {5, 1, 6}
    with pytest.raises(KeyError, match="cannot see agent 8"):
        view.state(8)
    assert not view.state(1).flags.writeable


def test_a_task_between_agents_that_cannot_communicate_is_refused_until_decomposed(paper_bar) -> None:
    s, bar = paper_bar
    with pytest.raises(ScenarioError, match="phi_58.*decompose"):
        plan_agent(s, 5)
    for agent in bar.agent_ids:  # ψ̄ needs nothing beyond 1-hop neighbours
        plan = plan_agent(bar, agent)
        assert all(bar.communicates(agent, j) for j in plan.slots)


def test_the_team_controller_reads_each_agent_from_its_local_view_only(paper_bar) -> None:
    _, bar = paper_bar
    team = TeamController(bar)
    ids = bar.agent_ids
    x = np.array([bar.agents[a] for a in ids], dtype=float)
    views = team.local_views(x)
    for k, agent in enumerate(ids):
        seen = {ids[int(np.argmin(np.linalg.norm(x - v, axis=1)))] for v in views[k]}
        assert seen <= {j for j in ids if bar.communicates(agent, j)}


def test_moving_an_agent_no_neighbour_can_see_leaves_every_other_input_unchanged(paper_bar) -> None:
    _, bar = paper_bar
    ids = bar.agent_ids
    x = np.array([bar.agents[a] for a in ids], dtype=float)
    rng = np.random.default_rng(SEED)
    for moved in ids:
        k = ids.index(moved)
        y = x.copy()
        y[k] += rng.normal(scale=5.0, size=2)
        u_before = TeamController(bar).control(x, 1.0).u
        u_after = TeamController(bar).control(y, 1.0).u
        blind = [i for i, a in enumerate(ids) if not bar.communicates(a, moved)]
        np.testing.assert_array_equal(u_before[blind], u_after[blind])


def test_the_vectorised_team_controller_equals_one_controller_per_agent(paper_bar) -> None:
    _, bar = paper_bar
    gains = Gains()
    # the paper's controller (no nominal input): the barrier rows bind, daqp is called
    team = TeamController(bar, gains=gains, controller="paper")
    agents = {a: AgentController(plan, team.dynamics, gains, controller="paper")
              for a, plan in zip(bar.agent_ids, team.plans)}
    ids = bar.agent_ids
    x = np.array([bar.agents[a] for a in ids], dtype=float)
    dt = COARSE_DT
    solved = 0
    for k in range(120):
        t = k * dt
        joint = team.control(x, t)
        for i, a in enumerate(ids):
            local = agents[a].control(LocalView.of(bar, a, t, x))
            np.testing.assert_allclose(joint.u[i], local.u, atol=AGREE_TOL)
            assert joint.status[i] == local.status
            solved += local.status == QPStatus.SOLVED
        x = team.dynamics.step(x, joint.u, dt)
    assert solved > 0  # the comparison covered steps where daqp was called


# ---------------------------------------------------------------------- the paper
def test_the_paper_example_satisfies_psi_with_one_hop_information_and_no_slack() -> None:
    """Sec. VI: the distributed controller on ψ̄ satisfies the original ψ (t = 0 ... 28)."""
    s = paper_scenario()
    result = simulate(s, dt=COARSE_DT)
    m = result.metrics
    assert m.decomposed and m.t_end == 28.0
    assert m.rho_psi > 0, m.tasks
    assert m.rho_psi_bar > 0
    assert m.max_slack == 0.0 and m.slack_steps == 0 and m.qp_failures == 0
    for pair_id in ("phi_58", "phi_52", "phi_43", "phi_47", "phi_23", "phi_87"):
        task = s.task(pair_id)
        assert not s.communicates(*task.edge)
        assert task_robustness(task, result.trajectory) > 0


def test_gains_are_validated() -> None:
    with pytest.raises(ValueError, match="cbf_gain"):
        Gains(cbf_gain=0.0)
    with pytest.raises(ValueError, match="nominal depth"):
        Gains(nominal_fraction=0.2, margin_fraction=0.3)
    assert Gains(nominal_gain=0.0).nominal_gain == 0.0
