"""simulate: the closed loop on ψ̄, the metrics on ψ, the files it writes and ``stldecomp simulate``."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from stldecomp import Always, Ball, Box, Eventually, Polytope, Scenario, Task, cli, simulate
from stldecomp.simulation import DEFAULT_DT, SimulationResult, trajectory_csv
from stldecomp.stl import Trajectory, conjunction, task_robustness

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_8_agents.yaml"
#: Coarse step for closed-loop tests (the default is DEFAULT_DT).
COARSE_DT = 0.1
#: CSV values are written with repr, which round-trips floats exactly.
CSV_TOL = 0.0


def line() -> Scenario:
    """Three agents on a line; the task between 1 and 3 needs decomposition over 2."""
    return Scenario(
        name="line", dim=2, agents={1: (0.0, 0.0), 2: (2.0, 1.0), 3: (4.0, -1.0)},
        communication=((1, 2), (2, 3)),
        tasks=(
            Task(Always(4, 6), Ball((6.0, 0.0), 1.5), edge=(1, 3), id="far"),
            Task(Eventually(2, 6, at=3), Box((0.0, 2.0), (2.0, 2.0)), agent=2, id="visit"),
            Task(Always(5, 6), Polytope([[1.0, 0.0]], [1.0]), agent=1, id="left"),  # x_1 <= 1
        ),
    )


@pytest.fixture(scope="module")
def line_result() -> SimulationResult:
    return simulate(line(), dt=COARSE_DT)


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_a_task_on_a_non_communication_edge_is_decomposed_first(line_result) -> None:
    r = line_result
    assert r.decomposition is not None and r.metrics.decomposed
    assert all(r.original.communicates(*t.edge) for t in r.scenario.tasks if t.edge is not None)
    assert {t.parent for t in r.scenario.tasks if t.parent} == {"far"}
    assert r.metrics.rho_psi > 0 and r.metrics.rho_psi_bar > 0 and r.metrics.clean


def test_the_span_covers_every_task_with_a_fixed_step_no_larger_than_asked(line_result) -> None:
    traj = line_result.trajectory
    assert traj.times[0] == 0.0 and traj.times[-1] == line().horizon == 6.0
    steps = np.diff(traj.times)
    np.testing.assert_allclose(steps, steps[0], rtol=1e-9)
    assert steps[0] <= COARSE_DT + 1e-12
    assert traj.states.shape == (61, 3, 2) and line_result.inputs.shape == (60, 3, 2)
    np.testing.assert_array_equal(traj.states[0], [[0, 0], [2, 1], [4, -1]])


def test_a_step_that_does_not_divide_the_span_is_shortened_to_end_on_t_end() -> None:
    s = Scenario(name="one", dim=1, agents={"a": (0.0,)},
                 tasks=(Task(Always(1, 2), Ball((3.0,), 1.0), agent="a"),))
    r = simulate(s, t_end=2.0, dt=0.15)
    assert r.trajectory.times[-1] == 2.0 and r.metrics.dt == pytest.approx(2.0 / 14)
    assert r.metrics.rho_psi > 0


def test_metrics_are_the_robustness_of_psi_and_psi_bar_on_the_trajectory(line_result) -> None:
    r = line_result
    assert r.metrics.rho_psi == conjunction(r.original.tasks).robustness(r.trajectory)
    assert r.metrics.rho_psi_bar == conjunction(r.scenario.tasks).robustness(r.trajectory)
    assert set(r.metrics.tasks) == {"far", "visit", "left"}
    assert set(r.metrics.subtasks) == {t.id for t in r.scenario.tasks}


def test_the_rates_count_what_they_say(line_result) -> None:
    """Every agent-step is on the nominal input or calls the QP solver (issue 15); the rates
    divide those counts by the loop's time (agent-steps, QPs) or the solver's (solved QPs)."""
    m = line_result.metrics
    assert m.agent_steps == m.steps * 3 == m.nominal_steps + m.qp_solves
    assert m.agent_steps_per_second == pytest.approx(m.agent_steps / m.control_time)
    assert m.qp_solves_per_second == pytest.approx(m.qp_solves / m.control_time)
    if m.qp_solves:
        assert 0 < m.qp_time <= m.control_time
        assert m.solved_qps_per_second == pytest.approx(m.qp_solves / m.qp_time)
    assert f"{m.nominal_steps} agent-steps on the nominal input" in m.summary()


def test_save_writes_the_trajectory_metrics_and_figures(line_result, tmp_path) -> None:
    out = tmp_path / "run"
    written = line_result.save(out)
    names = {p.name for p in written}
    assert names == {"trajectory.csv", "metrics.json", "trajectories.png", "graphs.png",
                     "robustness.png", "decomposed.yaml"}
    header, data = read_csv(out / "trajectory.csv")
    assert header == ["t", "1:0", "1:1", "2:0", "2:1", "3:0", "3:1"]
    # ρ of every original task, re-evaluated on the written file, is what metrics.json says,
    # including the task between agents 1 and 3, which never talk to each other.
    traj = Trajectory(data[:, 0], data[:, 1:].reshape(len(data), 3, 2), (1, 2, 3))
    metrics = json.loads((out / "metrics.json").read_text())
    for task in line().tasks:
        assert task_robustness(task, traj) == pytest.approx(metrics["tasks"][task.id], abs=CSV_TOL)
    assert metrics["rho_psi"] > 0 and metrics["satisfied"] is True
    for key in ("rho_psi_bar", "max_slack", "slack_steps", "qp_failures", "dt", "t_end"):
        assert key in metrics
    assert metrics["max_slack"] == 0.0 and metrics["qp_failures"] == 0


def test_a_failing_figure_leaves_no_partial_output(line_result, tmp_path, monkeypatch) -> None:
    from stldecomp import plots

    def broken(*args, **kwargs):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(plots, "plot_robustness", broken)
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="figure failed"):
        line_result.save(out)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_the_csv_has_one_column_per_agent_and_coordinate_in_scenario_order() -> None:
    traj = Trajectory(np.array([0.0, 0.5]), np.arange(12.0).reshape(2, 3, 2), ("b", 7, "a"))
    text = trajectory_csv(traj)
    assert text.splitlines()[0] == "t,b:0,b:1,7:0,7:1,a:0,a:1"
    assert text.splitlines()[2] == "0.5,6.0,7.0,8.0,9.0,10.0,11.0"


def test_invalid_spans_and_steps_are_refused() -> None:
    s = line()
    with pytest.raises(ValueError, match="dt"):
        simulate(s, dt=0.0)
    with pytest.raises(ValueError, match="t_end"):
        simulate(s, t_end=-1.0)
    with pytest.raises(ValueError, match="κ·dt <= 1"):
        simulate(s, dt=1.0)
    assert DEFAULT_DT == 0.05


def test_cli_simulate_writes_the_run_and_prints_the_summary(tmp_path, capsys) -> None:
    path = tmp_path / "line.yaml"
    line().save(path)
    out = tmp_path / "run"
    code = cli.main(["simulate", str(path), "--out", str(out), "--dt", "0.1", "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0
    assert "rho(psi) =" in printed and "rho(psi_bar) =" in printed
    assert "max slack = 0" in printed and "QP failures = 0" in printed
    assert (out / "trajectory.csv").exists() and (out / "metrics.json").exists()


def test_cli_simulate_exits_1_when_psi_is_not_satisfied_and_says_slack_was_used(tmp_path,
                                                                                capsys) -> None:
    s = Scenario(name="slow", dim=2, agents={1: (0.0, 0.0)}, max_speed=1.0,
                 tasks=(Task(Always(1, 2), Ball((30.0, 0.0), 1.0), agent=1, id="too-far"),))
    path = tmp_path / "slow.yaml"
    s.save(path)
    code = cli.main(["simulate", str(path), "--out", str(tmp_path / "run"), "--dt", "0.1",
                     "--quiet", "--controller", "nominal"])
    printed = capsys.readouterr().out
    assert code == 1
    assert "NOT satisfied" in printed and "warning" in printed


def test_cli_simulate_with_the_witness_controller_names_the_task_no_plan_can_reach(tmp_path,
                                                                                  capsys) -> None:
    s = Scenario(name="slow", dim=2, agents={1: (0.0, 0.0)}, max_speed=1.0,
                 tasks=(Task(Always(1, 2), Ball((30.0, 0.0), 1.0), agent=1, id="too-far"),))
    path = tmp_path / "slow.yaml"
    s.save(path)
    code = cli.main(["simulate", str(path), "--out", str(tmp_path / "run"), "--quiet"])
    captured = capsys.readouterr()
    assert code == 1
    assert "too-far" in captured.err and "t = 1" in captured.err
    assert "Traceback" not in captured.err and not (tmp_path / "run").exists()


def test_cli_simulate_runs_the_paper_example(tmp_path, capsys) -> None:
    code = cli.main(["simulate", str(EXAMPLE), "--out", str(tmp_path / "run"), "--dt", "0.1",
                     "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["rho_psi"] > 0 and metrics["max_slack"] == 0.0 and metrics["qp_failures"] == 0
