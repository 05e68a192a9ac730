"""Agent models with outputs: update and output apart, exact steps, Jacobians, degrees, reach."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp import ScenarioError
from stldecomp.control.dynamics import (
    SPEED_BARRIER_GAIN,
    DoubleIntegrator,
    SingleIntegrator,
    TeamDynamics,
    Unicycle,
    build_model,
    rk4_step,
)
from stldecomp.scenario import DynamicsSpec, Scenario, parse_scenario
from stldecomp.schema import dump_scenario

SEED = 12
#: Agreement of an exact step with a fine Runge-Kutta integration of the update function.
STEP_TOL = 1e-9
#: Agreement of a central finite difference with an analytic derivative (step 1e-6).
DIFF_TOL = 1e-6
#: Floating-point room in identities that hold exactly in real arithmetic.
EXACT_TOL = 1e-12

MODELS = [SingleIntegrator(2, 3.0), DoubleIntegrator(2, 3.0, 2.0), Unicycle(2, 3.0, 2.0, 0.2)]


class _Fields:
    """A model seen through ControlAffine only (f, g), for rk4_step."""

    def __init__(self, model):
        self.model = model
        self.dim = model.state_dim
        self.input_dim = model.input_dim

    def f(self, x):
        return self.model.f(x)

    def g(self, x):
        return self.model.g(x)


def _random_state(model, rng, count=5):
    x = rng.uniform(-3, 3, (count, model.state_dim))
    if isinstance(model, DoubleIntegrator):
        x[:, model.dim:] = rng.uniform(-model.max_speed, model.max_speed, (count, model.dim))
    return x


def _random_input(model, rng, x):
    lo, hi = model.input_bounds(x)
    return rng.uniform(lo, hi)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.model)
def test_the_exact_step_agrees_with_integrating_the_update_function(model) -> None:
    rng = np.random.default_rng(SEED)
    x = _random_state(model, rng)
    u = _random_input(model, rng, x)
    fine = x.copy()
    for _ in range(200):
        fine = rk4_step(_Fields(model), fine, u, 0.3 / 200)
    np.testing.assert_allclose(model.step(x, u, 0.3), fine, atol=STEP_TOL)
    np.testing.assert_allclose(model.update(x, u), model.f(x) + np.einsum("inm,im->in", model.g(x), u))


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.model)
def test_the_output_jacobian_maps_the_state_velocity_to_the_output_velocity(model) -> None:
    rng = np.random.default_rng(SEED + 1)
    x = _random_state(model, rng)
    u = _random_input(model, rng, x)
    h = 1e-6
    numeric = (model.output(model.step(x, u, h)) - model.output(model.step(x, u, -h))) / (2 * h)
    analytic = np.einsum("ins,is->in", model.output_jacobian(x), model.update(x, u))
    np.testing.assert_allclose(analytic, numeric, atol=DIFF_TOL)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.model)
def test_the_input_enters_the_output_derivative_of_the_relative_degree(model) -> None:
    """y^(r) = a(x) + B(x) u, checked by finite differences of the simulated output."""
    rng = np.random.default_rng(SEED + 2)
    x = _random_state(model, rng)
    u = _random_input(model, rng, x)
    a, B = model.output_derivative(x)
    predicted = a + np.einsum("inm,im->in", B, u)
    h = 1e-4
    y0, yp, ym = model.output(x), model.output(model.step(x, u, h)), model.output(model.step(x, u, -h))
    if model.relative_degree == 1:
        numeric = (yp - ym) / (2 * h)
        tol = DIFF_TOL
    else:
        numeric = (yp - 2 * y0 + ym) / h**2
        tol = 1e-5
        # and the first derivative carries no input: it is the output velocity in the state
        np.testing.assert_allclose((yp - ym) / (2 * h), model.output_velocity(x), atol=DIFF_TOL)
    np.testing.assert_allclose(predicted, numeric, atol=tol)


def test_the_unicycle_look_ahead_point_is_fully_actuated_and_the_position_trails_it() -> None:
    uni = Unicycle(max_speed=1.0, max_turn_rate=2.0, look_ahead=0.3)
    rng = np.random.default_rng(SEED + 3)
    x = _random_state(uni, rng, 20)
    _, B = uni.output_derivative(x)
    assert np.all(np.abs(np.linalg.det(B) - uni.look_ahead) < EXACT_TOL)
    gap = np.linalg.norm(uni.output(x) - uni.position(x), axis=1)
    np.testing.assert_allclose(gap, uni.look_ahead)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.01, 1.0 / SPEED_BARRIER_GAIN))
def test_the_double_integrator_input_box_keeps_the_speed_bound_for_any_input(seed, dt) -> None:
    model = DoubleIntegrator(2, max_speed=2.0, max_acceleration=3.0)
    rng = np.random.default_rng(seed)
    x = _random_state(model, rng, 8)
    for _ in range(60):
        lo, hi = model.input_bounds(x)
        assert np.all(lo <= hi) and np.all(hi <= model.max_acceleration) and np.all(lo >= -3.0)
        x = model.step(x, rng.choice([0.0, 1.0], size=lo.shape) * (hi - lo) + lo, dt)
        assert np.all(np.abs(x[:, 2:]) <= model.max_speed + EXACT_TOL)


@pytest.mark.parametrize("duration", [0.5, 1.0, 2.0, 7.5])
def test_the_double_integrator_follows_the_plan_profile_over_its_reach_within_the_bounds(duration) -> None:
    from stldecomp.plan import PLAN_SPEED_MARGIN, profile

    model = DoubleIntegrator(1, max_speed=2.0, max_acceleration=3.0)
    v, a, _ = model.plan_limits(PLAN_SPEED_MARGIN)
    assert a == min(model.max_acceleration, SPEED_BARRIER_GAIN * PLAN_SPEED_MARGIN * model.max_speed)
    f = min(0.5, v / (a * duration))
    D = model.plan_reach(duration)
    assert D == pytest.approx((1 - PLAN_SPEED_MARGIN) * min(v * (1 - f) * duration,
                                                            a * f * (1 - f) * duration**2))
    steps = 3000
    dt = duration / steps
    x = np.zeros((1, 2))
    for k in range(steps):
        # the mean acceleration of the profile over the step (exact for the velocity)
        _, ds0, _ = profile(np.array(k / steps), np.array(f))
        _, ds1, _ = profile(np.array((k + 1) / steps), np.array(f))
        u = D * (float(ds1) - float(ds0)) / duration / dt
        lo, hi = model.input_bounds(x)
        assert lo[0, 0] <= u <= hi[0, 0]   # the whole motion is inside the model's input box
        x = model.step(x, np.array([[u]]), dt)
        assert abs(x[0, 1]) <= (1 - PLAN_SPEED_MARGIN) * model.max_speed + EXACT_TOL
    assert abs(x[0, 0] - D) < 1e-3 * max(D, 1.0) and abs(x[0, 1]) < 1e-9


def test_the_unicycle_plan_is_bounded_in_the_two_norm_at_its_speed() -> None:
    from stldecomp.control.dynamics import UNICYCLE_PLAN_RISE

    uni = Unicycle(max_speed=1.0, max_turn_rate=2.0, look_ahead=0.05)
    assert uni.plan_limits() == (1.0, 1.0 / UNICYCLE_PLAN_RISE, True)
    assert uni.plan_reach(5.0) == pytest.approx(0.9 * (5.0 - UNICYCLE_PLAN_RISE))   # v̄ (T - v̄/a)
    x = np.array([[0.0, 0.0, math.pi / 4]])   # along the heading the look-ahead point moves at v
    x = uni.step(x, np.array([[uni.max_speed, 0.0]]), 5.0)
    assert np.linalg.norm(x[0, :2]) >= uni.plan_reach(5.0)


def test_a_fast_unicycles_plan_moves_at_most_k_look_aheads_during_a_quarter_turn() -> None:
    from stldecomp.control.dynamics import UNICYCLE_LAG_LOOK_AHEADS, UNICYCLE_PLAN_RISE

    fast = Unicycle(max_speed=10.0, max_turn_rate=4.0, look_ahead=0.05)
    _, accel, _ = fast.plan_limits()
    quarter = 0.5 * math.pi / fast.max_turn_rate
    assert accel < fast.max_speed / UNICYCLE_PLAN_RISE
    assert 0.5 * accel * quarter**2 == pytest.approx(UNICYCLE_LAG_LOOK_AHEADS * fast.look_ahead)
    # a slow one keeps the rise time: its plan point lags less than K look-aheads anyway
    slow = Unicycle(max_speed=1.8, max_turn_rate=4.0, look_ahead=0.05)
    assert slow.plan_limits()[1] == pytest.approx(1.8 / UNICYCLE_PLAN_RISE)


def test_a_team_of_mixed_models_pads_states_and_inputs_and_steps_each_with_its_own() -> None:
    si, uni = SingleIntegrator(2, 1.0), Unicycle(max_speed=1.0)
    team = TeamDynamics([si, uni, si])
    x = team.initial_state([(0, 0), (1, 1), (2, 2)], headings=[None, math.pi / 2, None])
    assert x.shape == (3, 3) and x[1, 2] == pytest.approx(math.pi / 2)
    u = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    stepped = team.step(x, u, 0.5)
    np.testing.assert_allclose(stepped[0, :2], [0.5, 0.0])
    np.testing.assert_allclose(stepped[1, :2], [1.0, 1.5], atol=EXACT_TOL)
    np.testing.assert_allclose(team.position(stepped)[2], [2.0, 2.5])
    assert team.state_columns() == ((), ("theta",), ())
    assert not team.mixed
    both = TeamDynamics([si, DoubleIntegrator(2)])
    assert both.mixed and both.degrees.tolist() == [1, 2] and both.relative_degree == 2


def test_a_model_is_built_from_its_spec_with_the_scenario_speed_as_default() -> None:
    assert build_model(None, 2, 3.0) == SingleIntegrator(2, 3.0)
    di = build_model(DynamicsSpec.of("double-integrator", max_acceleration=5), 2, 3.0)
    assert di == DoubleIntegrator(2, max_speed=3.0, max_acceleration=5.0)
    uni = build_model(DynamicsSpec.of("unicycle", max_speed=1), 2, 3.0)
    assert uni.max_speed == 1.0 and uni.look_ahead > 0
    with pytest.raises(ValueError, match="unicycle moves in the plane"):
        build_model(DynamicsSpec.of("unicycle"), 3)
    with pytest.raises(ValueError, match="max_acceleration must be a finite number > 0"):
        build_model(DynamicsSpec.of("double-integrator", max_acceleration=0), 2)


# ----------------------------------------------------------------------------- scenario files
BASE = {"dim": 2, "agents": {1: [0, 0], 2: [3, 0]}}


def _parse(**changes):
    return parse_scenario({**BASE, **changes}, file="s.yaml")


def test_a_scenario_file_names_models_globally_and_per_agent_and_reads_back_equal() -> None:
    s = _parse(dynamics={"model": "unicycle", "max_turn_rate": 2},
               agents={1: [0, 0], 2: {"position": [3, 0],
                                      "dynamics": {"model": "single-integrator"}},
                       3: {"position": [1, 1], "heading": -1}},
               safety_radius=0.5, sensing_radius=4)
    assert s.dynamics == DynamicsSpec.of("unicycle", max_turn_rate=2)
    assert s.agent_dynamics_spec(2) == DynamicsSpec("single-integrator")
    assert s.initial_headings == {3: -1.0} and s.agents[3] == (1.0, 1.0)
    assert s.safety_radius == 0.5 and s.sensing_radius == 4.0
    assert parse_scenario(yaml.safe_load(dump_scenario(s))) == s


@pytest.mark.parametrize(("changes", "where", "what"), [
    ({"dynamics": {"model": "car"}}, "dynamics", "unknown model 'car'"),
    ({"dynamics": {"model": "unicycle", "max_acceleration": 1}}, "dynamics",
     "unknown parameter 'max_acceleration' of model unicycle"),
    ({"dynamics": {"model": "double-integrator", "max_speed": -1}}, "dynamics", "max_speed"),
    ({"dynamics": {"max_speed": 1}}, "dynamics", "missing required key 'model'"),
    ({"agents": {1: {"position": [0, 0], "heading": 1}}}, "agents.1.heading",
     "no heading"),
    ({"agents": {1: {"position": [0, 0], "velocity": [1, 0]}}}, "agents.1.velocity",
     "no velocity"),
    ({"dynamics": {"model": "double-integrator"}, "agents": {1: {"position": [0, 0],
                                                                 "velocity": [1]}}},
     "agents.1.velocity", "expected 2 finite numbers"),
    ({"dynamics": {"model": "double-integrator", "max_speed": 1},
      "agents": {1: {"position": [0, 0], "velocity": [2, 0]}}},
     "agents.1.velocity", "exceeds max_speed"),
    ({"agents": {1: {"where": [0, 0]}}}, "agents.1", "unknown key 'where'"),
    ({"agents": {1: "here"}}, "agents.1", "expected a position"),
    ({"agents": {1: {"position": [0, "a"]}}}, "agents.1.position[1]", "expected a number"),
    ({"safety_radius": 0}, "safety_radius", "> 0"),
    ({"safety_radius": 2, "sensing_radius": 1}, "sensing_radius", "larger than safety_radius"),
])
def test_a_wrong_dynamics_or_safety_field_is_named_with_what_is_wrong(changes, where, what) -> None:
    with pytest.raises(ScenarioError) as info:
        _parse(**changes)
    assert info.value.file == "s.yaml"
    assert info.value.where == where, info.value
    assert what in info.value.message


def test_the_cli_model_replaces_the_global_one_and_drops_unused_initial_states() -> None:
    s = Scenario("s", 2, {1: (0, 0), 2: (1, 1)}, dynamics=DynamicsSpec.of("unicycle", look_ahead=0.1),
                 initial_headings={1: 0.5})
    same = s.with_dynamics(DynamicsSpec("unicycle"))
    assert same.dynamics == s.dynamics and same.initial_headings == {1: 0.5}
    other = s.with_dynamics(DynamicsSpec("double-integrator"))
    assert other.dynamics == DynamicsSpec("double-integrator") and other.initial_headings == {}
