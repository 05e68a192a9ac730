"""``stldecomp monitor``: robustness of text formulas or a scenario's tasks on a trajectory.csv,
per task and over time, the last line ``rho = <value>``, exit 0 / 1 / 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stldecomp.cli import main
from stldecomp.monitor import load_formulas, monitor
from stldecomp.simulation import read_trajectory_csv, trajectory_csv
from stldecomp.stl import Trajectory, parse

#: Agent 1 moves along the x axis at unit speed, agent 2 stays at (5, 0).
TIMES = np.arange(6.0)
TRAJ = Trajectory.from_mapping(TIMES, {1: np.c_[TIMES, np.zeros(6)], 2: np.tile([5.0, 0.0], (6, 1))})

SCENARIO = """\
dim: 2
agents: {1: [0, 0], 2: [5, 0]}
communication: [[1, 2]]
tasks:
  - id: reach
    agent: 1
    eventually: [0, 5]
    ball: {center: [4, 0], radius: 1}
  - id: close
    spec: "F[0,5] norm(e[1,2]) <= 2"
  - id: either
    spec: "G[0,2] (x[1][0] >= 1 | x[2][0] >= 4)"
"""


@pytest.fixture
def files(tmp_path):
    traj = tmp_path / "trajectory.csv"
    traj.write_text(trajectory_csv(TRAJ))
    scenario = tmp_path / "s.yaml"
    scenario.write_text(SCENARIO)
    return traj, scenario


def _run(capsys, *argv):
    code = main(["monitor", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_csv_that_simulate_writes_reads_back_equal(files):
    traj = read_trajectory_csv(files[0])
    assert traj.agents == (1, 2)
    np.testing.assert_array_equal(traj.times, TRAJ.times)
    np.testing.assert_array_equal(traj.states, TRAJ.states)


def test_other_state_components_in_the_csv_are_skipped(tmp_path):
    path = tmp_path / "unicycle.csv"
    path.write_text("t,1:0,1:1,1:theta\n0,1.5,2,0.3\n0.5,2.5,2,0.4\n")
    traj = read_trajectory_csv(path)
    assert traj.agents == (1,) and traj.states.tolist() == [[[1.5, 2.0]], [[2.5, 2.0]]]


def test_a_one_sample_trajectory_is_monitored(tmp_path, capsys):
    path = tmp_path / "one.csv"
    path.write_text("t,1:0\n0,2.0\n")
    code, out, _ = _run(capsys, "G[0,5] x[1][0] >= 1 & F[1,2] x[1][0] <= 3", path)
    lines = out.strip().split("\n")
    # ρ from the one sample, but the formula looks until t = 5: not judged, exit 1
    assert lines[-1] == "rho = 1.0" and code == 1
    assert lines[-2].startswith("not judged: the trajectory ends at t=0 before the horizon T=5 of the formulas")


def test_a_scenario_gives_rho_per_task_and_their_minimum(files, capsys):
    code, out, _ = _run(capsys, files[1], files[0])
    lines = out.strip().split("\n")
    # reach: max over t of 1 - |t - 4| = 1; close: 2 - min |5 - t| = 2; either: x_2 >= 4 by 1
    assert lines[-1] == "rho = 1.0" and code == 0
    assert [line.split()[0] for line in lines[:-1]] == ["reach", "close", "either"]
    assert "rho = 2" in lines[1]


def test_json_prints_rho_and_the_tasks(files, capsys):
    code, out, _ = _run(capsys, files[1], files[0], "--json")
    assert json.loads(out) == {"rho": 1.0, "tasks": {"reach": 1.0, "close": 2.0, "either": 1.0}}
    assert code == 0


def test_series_gives_rho_at_every_sample(files, capsys):
    code, out, _ = _run(capsys, "G[0,1] x[1][0] >= 2", files[0], "--series")
    lines = out.strip().split("\n")
    assert lines[-1] == "rho = -2.0" and code == 1  # x_1(0) = 0 < 2
    header = lines.index("t,phi")
    values = [float(line.split(",")[1]) for line in lines[header + 1:-1]]
    assert values == [-2.0, -1.0, 0.0, 1.0, 2.0, 3.0]
    code, out, _ = _run(capsys, "G[0,1] x[1][0] >= 2", files[0], "--series", "--json")
    data = json.loads(out)
    assert data["t"] == TIMES.tolist() and data["series"]["phi"] == values


def test_a_text_file_of_named_formulas_is_monitored_task_by_task(files, tmp_path, capsys):
    spec = tmp_path / "agent_1.stl"
    spec.write_text("# two tasks\nfar = G[0,5] x[1][1] <= -1\nnear = F[0,5] x[1] in ball([4, 0], 1)\n")
    code, out, _ = _run(capsys, spec, files[0], "--json")
    assert json.loads(out) == {"rho": -1.0, "tasks": {"far": -1.0, "near": 1.0}} and code == 1


def test_robustness_is_taken_at_the_first_sample(tmp_path, capsys):
    k = np.arange(11.0)
    unix = Trajectory.from_mapping(1.7e9 + 0.1 * k, {1: np.c_[k, np.zeros(11)]})
    path = tmp_path / "unix.csv"
    path.write_text(trajectory_csv(unix))
    code, out, _ = _run(capsys, "G[0.3,0.5] x[1][0] >= 0", path)
    # the window [t0 + 0.3, t0 + 0.5] holds the samples k = 3, 4, 5 (x = k)
    assert out.strip().split("\n")[-1] == "rho = 3.0" and code == 0


@pytest.mark.parametrize("spec, words", [
    ("G[0,1] x[1][0] >= 2 and", "formula: column 24: the formula ends too early"),
    ("G[0,1] x[3][0] >= 2", "task phi: agent 3 is not in the trajectory"),
    ("G[0,1] x[1] in ball([0, 0, 0], 1)", "expected 2 numbers (dim)"),
    ("missing.yaml", "missing.yaml: no such file"),
])
def test_bad_formulas_exit_2_with_one_clear_error(files, capsys, spec, words):
    code, out, err = _run(capsys, spec, files[0])
    assert code == 2 and out == ""
    assert err.startswith("error: ") and words in err, err


def test_a_caret_points_at_the_column_of_a_syntax_error(files, capsys):
    code, _, err = _run(capsys, "G[0,1] x[1][0] >= 2 & & x[1][0] >= 2", files[0])
    assert code == 2
    first, source, caret = err.rstrip("\n").split("\n")
    assert "column 23: unexpected '&'" in first
    assert source == "  G[0,1] x[1][0] >= 2 & & x[1][0] >= 2" and caret == "  " + " " * 22 + "^"


@pytest.mark.parametrize("text, words", [
    ("", "empty file"),
    ("time,1:0\n0,1\n", "expected a header"),
    ("t,1:0,1:1\n0,1\n", "line 2: expected 3 values, got 2"),
    ("t,1:0\n0,x\n", "line 2: expected numbers"),
    ("t,1:0\n1,0\n0,0\n", "strictly increasing"),
    ("t,1:1\n0,0\n", "coordinates of agent 1 must come in order"),
])
def test_bad_trajectories_exit_2_naming_file_and_line(tmp_path, capsys, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    code, out, err = _run(capsys, "G[0,1] x[1][0] >= 0", path)
    assert code == 2 and out == "" and str(path) in err and words in err, err


def test_monitor_api_matches_the_formula_robustness():
    formulas = load_formulas("F[0,5] x[1] in ball([4, 0], 1)")
    report = monitor(formulas, TRAJ, series=True)
    assert report.rho == parse("F[0,5] x[1] in ball([4, 0], 1)").robustness(TRAJ) == 1.0
    assert report.series["phi"] == (1.0, 1.0, 1.0, 1.0, 1.0, 0.0)
