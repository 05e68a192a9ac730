"""The three models in closed loop, and collision avoidance: the acceptance runs of issue 12."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from stldecomp import load_scenario, simulate
from stldecomp.cli import main
from stldecomp.control.dynamics import DoubleIntegrator, team_dynamics
from stldecomp.control.safety import SafetyModel, discretisation_allowance, min_pairwise_distance
from stldecomp.generate import generate_scenario
from stldecomp.scenario import DynamicsSpec

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
MODELS = ("single-integrator", "double-integrator", "unicycle")
#: Room for floating point in "inputs within bounds" (the controller clips to the box).
BOUND_TOL = 1e-12
#: Room for the QP solver's feasibility tolerance in "no pair closer than the radius minus the
#: discretisation allowance", relative to the radius: daqp meets a row to ~1e-9 per step, and
#: the barrier's contraction (1 - κ dt) accumulates that to a few 1e-8 (found: 1.6e-7 of a
#: 0.8 radius on seed 700).
SOLVER_ROOM = 1e-6
#: The paper's safety radius (issue 12's acceptance).
PAPER_RADIUS = 1.0


def _within_bounds(result) -> None:
    """Every input in its model's box at every step, every double integrator within v̄."""
    team = result.dynamics
    lo, hi = team.input_bounds()
    assert np.all(result.inputs >= lo[None] - BOUND_TOL)
    assert np.all(result.inputs <= hi[None] + BOUND_TOL)
    for model, idx in team.groups:
        if isinstance(model, DoubleIntegrator):
            speeds = result.states[:, idx, model.dim: 2 * model.dim]
            assert np.all(np.abs(speeds) <= model.max_speed + BOUND_TOL)


@pytest.mark.parametrize("model", MODELS)
def test_the_paper_example_holds_with_every_model_and_agents_keep_the_safety_radius(model) -> None:
    s = replace(load_scenario(EXAMPLES / "paper_8_agents.yaml"), safety_radius=PAPER_RADIUS)
    result = simulate(s.with_dynamics(DynamicsSpec(model)))
    m = result.metrics
    assert m.rho_psi > 0, m.summary()
    assert m.max_safety_slack == 0.0, m.summary()
    # Every model tracks its own plan (the double integrator's on the rest-to-rest profile,
    # with second-order plan tubes), with no slack at all.
    assert m.controller == "witness" and m.clean and m.slack_steps == 0, m.summary()
    _within_bounds(result)
    assert m.min_distance >= PAPER_RADIUS, m.summary()
    assert m.models == {model: 8}


def test_without_a_safety_radius_the_swap_lines_collide_and_with_it_they_do_not() -> None:
    s = load_scenario(EXAMPLES / "swap.yaml")
    radius = s.safety_radius
    assert radius is not None
    unsafe = simulate(replace(s, safety_radius=None))
    assert unsafe.metrics.rho_psi > 0
    assert unsafe.metrics.min_distance < 0.5 * radius   # they pass through each other
    for model in MODELS:
        result = simulate(s.with_dynamics(DynamicsSpec(model)))
        m = result.metrics
        assert m.rho_psi > 0 and m.clean, (model, m.summary())
        assert m.min_distance >= radius, (model, m.summary())
        _within_bounds(result)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), model=st.sampled_from(MODELS), safe=st.booleans())
@example(seed=182, model="double-integrator", safe=True)   # chattered at the radius (fixed)
@example(seed=700, model="single-integrator", safe=True)   # 1.6e-7 below: solver tolerance
def test_random_scenarios_keep_inputs_in_bounds_and_agents_apart_up_to_the_allowance(
        seed, model, safe) -> None:
    s = generate_scenario(5, seed=seed).with_dynamics(DynamicsSpec(model))
    positions = np.array([s.agents[a] for a in s.agent_ids])
    start = min_pairwise_distance(positions[None])[0]
    radius = min(1.0, 0.5 * start)
    if safe:
        s = replace(s, safety_radius=radius)
    dt = 0.05
    result = simulate(s, t_end=min(s.horizon, 20.0), dt=dt)
    _within_bounds(result)
    if safe:
        allowance = discretisation_allowance(team_dynamics(s).models, dt)
        assert result.metrics.max_safety_slack == 0.0
        assert result.metrics.min_distance >= radius * (1 - SOLVER_ROOM) - allowance, \
            result.metrics.summary()


def test_far_pairs_get_no_row_and_sensing_limits_the_pairs() -> None:
    from stldecomp.control.dynamics import SingleIntegrator

    models = [SingleIntegrator(2, 1.0)] * 3
    y = np.array([[0.0, 0.0], [1.5, 0.0], [100.0, 0.0]])
    everyone = SafetyModel.of(models, radius=1.0)
    assert everyone.pairs(y).tolist() == [[0, 1]]          # the third is beyond the active range
    near = SafetyModel.of(models, radius=1.0, sensing_radius=1.2)
    assert near.pairs(y).tolist() == []                    # senses nobody within 1.2
    rows = everyone.rows(y, np.zeros_like(y))
    # both halves of ḣ >= -κ h with h = 0.5: each agent may approach at κ h / 2
    assert rows.rhs.tolist() == pytest.approx([-0.25 * everyone.gain] * 2)


def test_trajectory_csv_keeps_the_position_columns_and_adds_velocity_and_heading(tmp_path) -> None:
    out = tmp_path / "run"
    code = main(["simulate", str(EXAMPLES / "swap.yaml"), "--out", str(out), "--quiet",
                 "--dynamics", "unicycle", "--t-end", "2"])
    assert code in (0, 1)
    with open(out / "trajectory.csv") as handle:
        header = next(csv.reader(handle))
    assert header[:4] == ["t", "L1:0", "L1:1", "L1:theta"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["models"] == {"unicycle": 8}
    assert metrics["min_distance_pair"] is not None and metrics["min_distance"] >= 1.0
    assert 0.0 <= metrics["saturation_fraction"] <= 1.0
    s = load_scenario(EXAMPLES / "swap.yaml").with_dynamics(DynamicsSpec("double-integrator"))
    result = simulate(s, t_end=1.0)
    header = next(csv.reader([_csv_first_line(result)]))
    assert header[1:5] == ["L1:0", "L1:1", "L1:v0", "L1:v1"]


def _csv_first_line(result) -> str:
    from stldecomp.simulation import trajectory_csv

    return trajectory_csv(result.trajectory, result.states, result.dynamics.state_columns()
                          ).splitlines()[0]


def test_the_unicycle_tasks_are_evaluated_on_the_real_position_not_the_look_ahead_point() -> None:
    s = load_scenario(EXAMPLES / "swap.yaml").with_dynamics(
        DynamicsSpec.of("unicycle", look_ahead=0.5))
    result = simulate(s, t_end=3.0)
    team = result.dynamics
    np.testing.assert_allclose(result.trajectory.states, result.states[:, :, :2])
    gap = np.linalg.norm(team.output(result.states[-1]) - result.trajectory.states[-1], axis=1)
    np.testing.assert_allclose(gap, 0.5)
    assert math.isfinite(result.metrics.min_distance)


def test_the_trajectory_figure_shows_headings_for_unicycles() -> None:
    from stldecomp import plots

    s = load_scenario(EXAMPLES / "swap.yaml").with_dynamics(DynamicsSpec("unicycle"))
    result = simulate(s, t_end=2.0)
    headings = result.headings()
    assert set(headings) == set(s.agent_ids)
    fig = plots.trajectories_figure(result.original, result.scenario, result.trajectory, headings)
    gids = {artist.get_gid() for ax in fig.axes for artist in ax.get_children()}
    assert {f"heading:{a}" for a in s.agent_ids} <= gids
    single = simulate(replace(s, dynamics=None), t_end=2.0)
    assert single.headings() is None


def test_simulate_takes_a_model_name_as_the_cli_does() -> None:
    s = load_scenario(EXAMPLES / "swap.yaml")
    by_name = simulate(s, t_end=1.0, dynamics="unicycle")
    by_spec = simulate(s.with_dynamics(DynamicsSpec("unicycle")), t_end=1.0)
    np.testing.assert_array_equal(by_name.trajectory.states, by_spec.trajectory.states)
    with pytest.raises(ValueError, match="dynamics must be one of"):
        simulate(s, t_end=1.0, dynamics="warp-drive")


def test_beyond_the_braking_range_every_input_in_the_box_meets_the_double_integrators_rows() -> None:
    """The pair search of double integrators uses the range of the current speeds
    (SafetyModel.braking_range): the rows it leaves out must hold for every input."""
    model = DoubleIntegrator(2, 3.0, 2.0)
    team = SafetyModel.of([model, model], radius=0.5)
    rng = np.random.default_rng(12)
    for _ in range(400):
        speed = float(rng.uniform(0.0, model.max_speed))
        v = rng.normal(size=(2, 2))
        v *= (speed * rng.uniform(0.0, 1.0, size=(2, 1))) / np.linalg.norm(v, axis=1, keepdims=True)
        v = np.clip(v, -model.max_speed, model.max_speed)
        reach = team.braking_range(float(np.linalg.norm(v, axis=1).max()))
        direction = rng.normal(size=2)
        y = np.array([[0.0, 0.0], (reach * rng.uniform(1.0, 1.5)) * direction / np.linalg.norm(direction)])
        assert team.pairs(y, float(np.linalg.norm(v, axis=1).max())).shape[0] == 0
        # the rows the search leaves out: agent 1 writes d̂·u_1 >= rhs_j, agent 0 -d̂·u_0 >= rhs_i
        d = y[1] - y[0]
        dist = np.linalg.norm(d)
        rhs_j, rhs_i = team._second_order(np.array([dist - 0.5]), np.array([dist]),
                                          (d / dist)[None], (v[1] - v[0])[None])
        lo, hi = model.input_bounds(np.concatenate([y, v], axis=1))
        for agent, G, rhs in ((1, d / dist, rhs_j[0]), (0, -d / dist, rhs_i[0])):
            least = np.minimum(G * lo[agent], G * hi[agent]).sum()
            assert rhs <= least + 1e-12


def test_the_summary_says_when_the_unicycles_look_ahead_is_too_large_for_the_plan_depth() -> None:
    s = load_scenario(EXAMPLES / "swap.yaml")
    small = simulate(s.with_dynamics(DynamicsSpec("unicycle")), t_end=1.0).metrics
    assert small.look_ahead == pytest.approx(0.05) and 2 * small.look_ahead < small.plan_depth
    assert "look-ahead" not in small.summary()
    large = simulate(s.with_dynamics(DynamicsSpec.of("unicycle", look_ahead=0.6)), t_end=1.0).metrics
    assert 2 * large.look_ahead >= large.plan_depth
    assert "look-ahead 2 l = 1.2 >= plan depth" in large.summary()
    assert simulate(s, t_end=1.0).metrics.look_ahead == 0.0
