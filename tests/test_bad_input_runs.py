"""Bad input met by runs and their parts: events given in code, dynamics parameters near zero,
runs and trajectories shorter than the horizon, and edited ψ̄ files whatever the options.

Charter: "Bad input never yields a traceback, a hang or a silently wrong answer: it yields a
clear error that names the file, the field and what is wrong, a non-zero exit code, and no
partial output file." Every test names the fault it was written for (the behaviour before).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from stldecomp import Always, Ball, Scenario, Task, cli, simulate
from stldecomp.communication import Communication, LinkEvent
from stldecomp.errors import ScenarioError
from test_bad_input import LINE, _refused, _scenario

_AGENTS = {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)}
E_LINE = [[1, 2], [2, 3]]
_FAR = (Task(Always(0, 5), Ball((2.0, 0.0), 1.0), edge=(1, 3), id="far"),)


# ------------------------------------------------------------ 1. events given in code, out of order
@pytest.mark.parametrize("events, where, what", [
    # Before: "communication.events[0].drop[0]: unknown agent 9", the place in time order.
    ((LinkEvent(3.0, drop=((1, 2),)), LinkEvent(1.0, drop=((1, 9),))),
     "communication.events[1].drop[0]", "unknown agent 9"),
    ((LinkEvent(3.0, drop=((1, 2),)), LinkEvent(1.0, drop=((2, 3),)), LinkEvent(2.0, add=((2, 3),)),
      LinkEvent(2.5, add=((2, 3),))),
     "communication.events[3].add[0]", "cannot add link [2, 3]: it exists already at t=2.5"),
    ((LinkEvent(9.0, drop=((1, 2),)), LinkEvent(1.0, drop=((2, 3),))),
     "communication.events[0].at", "expected a time within the horizon of ψ (5), got 9"),
])
def test_an_event_error_names_the_place_the_user_gave_it(events: Any, where: str, what: str) -> None:
    with pytest.raises(ScenarioError) as info:
        Scenario("s", 2, _AGENTS, Communication(((1, 2), (2, 3)), events=events), _FAR)
    assert info.value.where == where and what in info.value.message


def test_events_given_out_of_order_are_still_applied_in_time_order() -> None:
    c = Communication(((1, 2), (2, 3)), events=(LinkEvent(3.0, add=((2, 3),)), LinkEvent(1.0, drop=((2, 3),))))
    assert [e.at for e in c.events] == [1.0, 3.0]
    assert c == Communication(((1, 2), (2, 3)), events=tuple(reversed(c.events)))
    Scenario("s", 2, _AGENTS, c, _FAR)  # valid: dropped at 1, added again at 3


# ------------------------------------------------------------ 2. dynamics parameters near zero
#: (model parameters, the field named). Before: a turn rate of 1e-9 (and a speed,
#: acceleration or look-ahead near zero) gave "satisfiable only with zero robustness: some sets
#: merely touch (degenerate)" from check and decompose; 1e-300 an internal OverflowError (exit 3).
NEAR_ZERO = [
    ({"dynamics": {"model": "unicycle", "max_turn_rate": 1e-9}}, "dynamics.max_turn_rate"),
    ({"dynamics": {"model": "unicycle", "max_turn_rate": 1e-300}}, "dynamics.max_turn_rate"),
    ({"dynamics": {"model": "unicycle", "look_ahead": 1e-12}}, "dynamics.look_ahead"),
    ({"dynamics": {"model": "unicycle", "max_speed": 1e-12}}, "dynamics.max_speed"),
    ({"dynamics": {"model": "double-integrator", "max_acceleration": 1e-12}}, "dynamics.max_acceleration"),
    ({"max_speed": 1e-12}, "max_speed"),
    ({"max_speed": 1e-12, "dynamics": {"model": "double-integrator"}}, "max_speed"),
    ({"agents": {1: {"position": [0, 0], "dynamics": {"model": "unicycle", "max_turn_rate": 1e-8}},
                 2: [1, 0], 3: [2, 0]}}, "agents.1.dynamics.max_turn_rate"),
]


@pytest.mark.parametrize("changes, where", NEAR_ZERO, ids=[w + str(c)[:30] for c, w in NEAR_ZERO])
def test_a_parameter_near_zero_is_named_where_the_dynamics_are_read(
        tmp_path: Path, capsys: Any, changes: dict[str, Any], where: str) -> None:
    path = _scenario(tmp_path, **changes)
    _refused(capsys, ["check", str(path)], path, where, "too small to plan with")
    out = tmp_path / "out.yaml"
    _refused(capsys, ["decompose", str(path), "-o", str(out), "--quiet"], path, where, "moves at most", out)
    run = tmp_path / "run"
    _refused(capsys, ["simulate", str(path), "--out", str(run), "--quiet", "--controller", "nominal"],
             path, where, "too small to plan with", run)
    # a valid description all the same: it loads and saves; only no plan of it can be made
    from stldecomp import load_scenario

    assert load_scenario(path).agents.keys() == {1, 2, 3}


def test_a_small_but_workable_turn_rate_is_valid(tmp_path: Path, capsys: Any) -> None:
    path = _scenario(tmp_path, dynamics={"model": "unicycle", "max_turn_rate": 1e-2})
    out = tmp_path / "out.yaml"
    assert cli.main(["decompose", str(path), "-o", str(out), "--quiet"]) == 0, capsys.readouterr().err


def test_a_model_given_in_code_is_checked_as_a_files_model() -> None:
    from stldecomp.control.dynamics import Unicycle

    s = Scenario("line", 2, _AGENTS, ((1, 2), (2, 3)), _FAR, max_speed=2.0)
    with pytest.raises(ScenarioError, match="too small to plan with") as info:
        simulate(s, dynamics=Unicycle(max_turn_rate=1e-300))  # was an OverflowError
    assert info.value.where == "dynamics=Unicycle.max_turn_rate"
    assert simulate(s, dynamics=Unicycle(max_turn_rate=1e300), t_end=1.0).metrics.rho_psi > 0


def test_unicycles_with_a_task_from_the_start_decompose(tmp_path: Path, capsys: Any) -> None:
    # Before: every unicycle team with a task active at t = 0 failed with "internal error
    # (ValueError): ball radius must be a finite number > 0, got 0.0" (the plan's link of
    # Δt = 0 written as a 2-norm ball of radius 0).
    path = _scenario(tmp_path, dynamics={"model": "unicycle"})
    out = tmp_path / "out.yaml"
    assert cli.main(["decompose", str(path), "-o", str(out), "--quiet"]) == 0, capsys.readouterr().err
    assert cli.main(["verify", str(path), str(out)]) == 0


# ------------------------------------------------------------ 3, 4. runs shorter than the horizon
def test_a_run_shorter_than_the_horizon_is_not_judged(tmp_path: Path, capsys: Any) -> None:
    # Before: "--t-end 1" on tasks in [0, 5] exited 0 ("rho(psi) = 0.5 (satisfied)" and a note),
    # and metrics.json said "satisfied": true.
    path = _scenario(tmp_path)
    run = tmp_path / "run"
    code = cli.main(["simulate", str(path), "--out", str(run), "--quiet", "--t-end", "1"])
    out = capsys.readouterr().out
    assert code == 1
    assert "(not judged: the run ends at t=1 before the horizon T=5 of ψ" in out
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["satisfied"] is None and metrics["judged"] is False
    assert metrics["not_judged"] == "not judged: the run ends at t=1 before the horizon T=5 of ψ"
    assert metrics["rho_psi"] > 0  # ρ of the simulated span, as before
    # 4. monitor: the same trajectory against the tasks (before: exit 0, no word)
    code = cli.main(["monitor", str(path), str(run / "trajectory.csv")])
    lines = capsys.readouterr().out.splitlines()
    assert code == 1
    assert lines[-2].startswith("not judged: the trajectory ends at t=1 before the horizon T=5 of the formulas")
    assert lines[-1].startswith("rho = ")
    code = cli.main(["monitor", str(path), str(run / "trajectory.csv"), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 1 and report["judged"] is False and "T=5" in report["not_judged"]


def test_a_run_to_the_horizon_is_judged(tmp_path: Path, capsys: Any) -> None:
    path = _scenario(tmp_path)
    run = tmp_path / "run"
    assert cli.main(["simulate", str(path), "--out", str(run), "--quiet"]) == 0
    assert "not judged" not in capsys.readouterr().out
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["satisfied"] is True and metrics["judged"] is True and "not_judged" not in metrics
    assert cli.main(["monitor", str(path), str(run / "trajectory.csv")]) == 0
    assert "not judged" not in capsys.readouterr().out
    # a formula whose horizon is within the run is judged on it
    assert cli.main(["monitor", "G[0,1] x[1][0] >= -1", str(run / "trajectory.csv")]) == 0


def test_the_api_does_not_call_a_short_run_satisfied() -> None:
    s = Scenario("line", 2, _AGENTS, ((1, 2), (2, 3)), _FAR, max_speed=2.0)
    short = simulate(s, t_end=0.5).metrics
    assert short.rho_psi > 0 and not short.satisfied and short.not_judged is not None
    assert simulate(s, t_end=6.0).metrics.satisfied


# ------------------------------------------------------------ 5. a malformed saved plan, any option
@pytest.fixture(scope="module")
def decomposed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp("dec")
    original = folder / "line.yaml"
    original.write_text(yaml.safe_dump(LINE, sort_keys=False))
    out = folder / "line_dec.yaml"
    assert cli.main(["decompose", str(original), "-o", str(out), "--quiet"]) == 0
    return yaml.safe_load(out.read_text())  # type: ignore[no-any-return]


@pytest.mark.parametrize("options, changes", [
    # Before: with safety_radius the run made its own plan and exited 0 without a word.
    ([], {"safety_radius": 0.5}),
    (["--controller", "nominal"], {}),
    (["--dynamics", "double-integrator"], {}),
    ([], {"communication": {"edges": [[1, 2], [2, 3]], "range": 5.0}}),
])
def test_a_malformed_saved_plan_is_an_error_whatever_the_options(
        tmp_path: Path, capsys: Any, decomposed: dict[str, Any], options: list[str],
        changes: dict[str, Any]) -> None:
    data = copy.deepcopy(decomposed)
    data.update(changes)
    data["decomposition"]["plan"]["depth"] = float("nan")
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    run = tmp_path / "run"
    _refused(capsys, ["simulate", str(path), "--out", str(run), "--quiet", "--t-end", "0.5", *options],
             path, "decomposition.plan", "depth: expected a finite number", run)


@pytest.mark.parametrize("section, edit, what", [
    ("plan", lambda d: d["plan"].__setitem__("depth", float("nan")), "depth: expected a finite number"),
    ("witness", lambda d: d["witness"]["instants"].__setitem__(0, "x"), "instants[0]: expected 't'"),
])
def test_check_names_a_malformed_saved_plan_or_witness(
        tmp_path: Path, capsys: Any, decomposed: dict[str, Any], section: str, edit: Any, what: str) -> None:
    # Before: check said "ready: yes, a distributed controller can run the scenario as it is"
    # (exit 0), and simulate ignored a malformed witness.
    data = copy.deepcopy(decomposed)
    edit(data["decomposition"])
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    _refused(capsys, ["check", str(path)], path, f"decomposition.{section}", what)
    run = tmp_path / "run"
    _refused(capsys, ["simulate", str(path), "--out", str(run), "--quiet", "--t-end", "0.5"], path,
             f"decomposition.{section}", what, run)


def test_a_decomposed_file_decomposes_again_to_itself(tmp_path: Path, capsys: Any,
                                                      decomposed: dict[str, Any]) -> None:
    # Before: decompose of a ψ̄ file that decompose wrote exited 1 with "the decomposition failed
    # independent verification: original task far/1-2 is neither kept nor decomposed in ψ̄;
    # ... sub-tasks name parents that ψ does not have: ['far']".
    path = tmp_path / "dec.yaml"
    path.write_text(yaml.safe_dump(decomposed, sort_keys=False))
    out = tmp_path / "again.yaml"
    assert cli.main(["decompose", str(path), "-o", str(out), "--quiet"]) == 0, capsys.readouterr().err
    again = yaml.safe_load(out.read_text())
    assert again["tasks"] == decomposed["tasks"]
    assert cli.main(["verify", str(path), str(out)]) == 0
    # a sub-task changed on the way is still caught
    edited = copy.deepcopy(again)
    edited["tasks"][0]["box"]["size"] = [s * 3 for s in edited["tasks"][0]["box"]["size"]]
    out.write_text(yaml.safe_dump(edited, sort_keys=False))
    capsys.readouterr()
    assert cli.main(["verify", str(path), str(out)]) == 1


def test_a_reader_that_goes_away_is_no_internal_error(tmp_path: Path) -> None:
    # Before: "stldecomp simulate ... | head -2" printed "error: internal error
    # (BrokenPipeError): [Errno 32] Broken pipe; please report it", exit 3, and wrote no run.
    import os
    import subprocess
    import sys

    path = _scenario(tmp_path)
    run = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    child = subprocess.Popen([sys.executable, "-m", "stldecomp.cli", "simulate", str(path), "--out", str(run),
                              "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    assert child.stdout is not None and child.stderr is not None
    child.stdout.close()  # the reader is gone before the child prints anything (it is still importing)
    err = child.stderr.read().decode()
    assert child.wait(timeout=300) == 0, err
    assert "error" not in err and "Broken pipe" not in err
    assert (run / "metrics.json").is_file()


# ------------------------------------------------------------ communication ranges far above the sets
@pytest.mark.parametrize("communication", [
    # Before: "error: set intersection test: the solver stopped with status Unbounded" (exit 1,
    # no file) while loading: the stretched-link test's program was scaled by the range.
    {"range": 1e11},
    # Before: "the decomposition program is infeasible ...; tasks that force it: right" (exit
    # 1; feasible without a range): the link requirement's ball set the witness room of the
    # half-plane task x_1 >= -1 to 0.05 R.
    {"edges": E_LINE, "range": 100.0},
    {"edges": E_LINE, "range": 1e11},
])
def test_a_range_far_above_the_sets_is_no_range_at_all(tmp_path: Path, capsys: Any,
                                                       communication: dict[str, Any]) -> None:
    path = _scenario(tmp_path, communication=communication)
    out = tmp_path / "out.yaml"
    assert cli.main(["check", str(path)]) in (0, 1)
    assert cli.main(["decompose", str(path), "-o", str(out), "--quiet"]) == 0, capsys.readouterr().err
    assert cli.main(["verify", str(path), str(out)]) == 0
    assert "error" not in capsys.readouterr().err


# ------------------------------------------------------------ a saved plan's numbers
@pytest.mark.parametrize("key, value, what", [
    # Before: all accepted; t0 and speed_margin were never read, verify said "the plan saved
    # with ψ̄ holds exactly" for the first two, and "moves faster than v = -1" for the third.
    ("t0", 100.0, "t0: expected the time of the first instant (0), got 100.0"),
    ("speed_margin", 5.0, "speed_margin: expected a number in (0, 1), got 5.0"),
    ("speed", -1.0, "speed: expected a number > 0, got -1.0"),
    ("depth", -0.5, "depth: expected a number >= 0, got -0.5"),
])
def test_a_saved_plan_number_out_of_its_range_is_malformed(
        tmp_path: Path, capsys: Any, decomposed: dict[str, Any], key: str, value: float, what: str) -> None:
    data = copy.deepcopy(decomposed)
    data["decomposition"]["plan"][key] = value
    data["decomposition"].pop("witness")
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    run = tmp_path / "run"
    _refused(capsys, ["simulate", str(path), "--out", str(run), "--quiet"], path, "decomposition.plan", what, run)
    original = tmp_path / "line.yaml"
    original.write_text(yaml.safe_dump(LINE, sort_keys=False))
    assert cli.main(["verify", str(original), str(path)]) == 1
    assert f"FAIL: the plan saved with ψ̄ is malformed: {what}" in capsys.readouterr().out


def test_a_saved_plan_faster_than_the_scenario_is_not_a_certificate(
        tmp_path: Path, capsys: Any, decomposed: dict[str, Any]) -> None:
    # Before: a plan whose 'speed' was edited to 100 and whose points moved 3 units/s (max_speed
    # 2) passed verify ("the plan saved with ψ̄ holds exactly ... speed <= 0.0331 v", "reachable
    # from the initial states at the speed bound 2"), and simulate tracked it with slack 3.3.
    data = copy.deepcopy(decomposed)
    plan = data["decomposition"]["plan"]
    plan["speed"] = 100.0
    for instant in plan["points"]["instants"][1:]:
        numbers = instant["positions"].split()
        for k in range(0, len(numbers), 3):
            numbers[k + 1] = repr(float(numbers[k + 1]) + 6.0)
        instant["positions"] = " ".join(numbers)
    data["decomposition"].pop("witness")
    path = tmp_path / "fast.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    original = tmp_path / "line.yaml"
    original.write_text(yaml.safe_dump(LINE, sort_keys=False))
    assert cli.main(["verify", str(original), str(path)]) == 1
    assert "the plan's speed v = 100 is not the scenario's speed bound 2" in capsys.readouterr().out
    code = cli.main(["simulate", str(path), "--out", str(tmp_path / "run"), "--quiet"])
    out = capsys.readouterr().out
    assert code == 0 and "max slack = 0 " in out
    assert "note: the plan saved with ψ̄ is not tracked, a new one is: it fails its exact check" in out


def test_a_double_integrators_plan_without_a_speed_margin_is_malformed(tmp_path: Path, capsys: Any) -> None:
    # Before: verify of a double integrators' ψ̄ with speed_margin 0 in its plan: "internal
    # error (ValueError): a double integrator's plan needs a speed margin μ > 0" (exit 3).
    original = _scenario(tmp_path, dynamics={"model": "double-integrator"})
    out = tmp_path / "dec.yaml"
    assert cli.main(["decompose", str(original), "-o", str(out), "--quiet"]) == 0
    data = yaml.safe_load(out.read_text())
    data["decomposition"]["plan"]["speed_margin"] = 0.0
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    capsys.readouterr()
    assert cli.main(["verify", str(original), str(out)]) == 1
    assert "speed_margin: expected a number in (0, 1), got 0.0" in capsys.readouterr().out


@pytest.mark.parametrize("options", [
    # Before: ran for days (2e8 steps); "error: ...: Maximum allowed size exceeded"; an
    # internal OverflowError (exit 3).
    ["--t-end", "1e7"], ["--t-end", "1e300"], ["--t-end", "1e300", "--dt", "1e-300"], ["--dt", "1e-300"],
])
def test_a_run_too_long_to_hold_is_refused_up_front(tmp_path: Path, capsys: Any, options: list[str]) -> None:
    from stldecomp.simulation import MAX_AGENT_STEPS

    path = _scenario(tmp_path)
    run = tmp_path / "run"
    _refused(capsys, ["simulate", str(path), "--out", str(run), "--quiet", *options], path,
             "t_end / dt", f"more than the {MAX_AGENT_STEPS:.3g} agent-steps a run may take", run)


def test_a_negative_seed_is_named(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "g.yaml"
    assert cli.main(["generate", "--agents", "3", "--seed", "-5", "-o", str(out)]) == 2
    assert capsys.readouterr().err == "error: seed must be >= 0, got -5\n"  # was "expected non-negative integer"
    assert not out.exists()


def test_monitor_names_the_trajectory_that_lacks_an_agent(tmp_path: Path, capsys: Any) -> None:
    # Before: "error: task far: agent 3 is not in the trajectory (it has [1])", no file.
    path = _scenario(tmp_path)
    csv = tmp_path / "one.csv"
    csv.write_text("t,1:0,1:1\n0,0,0\n6,1,0\n")
    _refused(capsys, ["monitor", str(path), str(csv)], csv, "task far", "agent 3 is not in the trajectory")


def test_an_output_in_a_missing_folder_is_refused_before_the_work(tmp_path: Path, capsys: Any) -> None:
    # Before: decompose solved, printed its status line, then "cannot write: No such file or
    # directory".
    path = _scenario(tmp_path)
    out = tmp_path / "missing" / "out.yaml"
    code = cli.main(["decompose", str(path), "-o", str(out), "--quiet"])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    assert captured.err == f"error: {out}: cannot write: the folder {out.parent} does not exist\n"


@pytest.mark.parametrize("build, where, what", [
    # Before: TypeError ('int' object is not iterable, 'NoneType' ...), a string read as the
    # pair of its characters, and "could not convert string to float: 'fast'" without a field.
    (lambda: Communication(((1, 2),), events=(LinkEvent(1.0, drop=5),)),  # type: ignore[arg-type]
     "communication.events[].drop", "expected a list of pairs [i, j], got 5"),
    (lambda: Communication(((1, 2),), events=(LinkEvent(1.0, drop=("12",)),)),  # type: ignore[arg-type]
     "communication.events[].drop[0]", "expected a pair [i, j] of agent ids, got '12'"),
    (lambda: Communication((None,)),  # type: ignore[arg-type]
     "communication.edges[0]", "expected a pair [i, j] of agent ids, got None"),
    (lambda: Scenario("s", 2, _AGENTS, ((1, 2), (2, 3)), _FAR,
                      dynamics={"model": "unicycle", "max_turn_rate": "fast"}),
     "dynamics.max_turn_rate", "expected a number, got 'fast'"),
    (lambda: Scenario("s", 2, _AGENTS, ((1, 2), (2, 3)), _FAR,
                      agent_dynamics={2: {"model": "unicycle", "look_ahead": None}}),
     "agents.2.dynamics.look_ahead", "expected a number, got None"),
])
def test_communication_and_dynamics_in_code_of_the_wrong_shape_name_the_field(
        build: Any, where: str, what: str) -> None:
    with pytest.raises(ScenarioError) as info:
        build()
    assert info.value.where == where and what in info.value.message


@pytest.mark.parametrize("at", [4.9, 4.97, 5.0])
def test_a_link_dropped_in_the_last_step_is_seen(tmp_path: Path, capsys: Any, at: float) -> None:
    # Before: the drop at 4.9 of the link far relies on until 5 left far unserved (exit 1);
    # the same drop at 4.97 or 5 (after the last control step at 4.95) was never seen:
    # "events": [] in metrics.json and exit 0.
    path = _scenario(tmp_path, communication={"edges": E_LINE, "events": [{"at": at, "drop": [[1, 2]]}]})
    run = tmp_path / "run"
    assert cli.main(["simulate", str(path), "--out", str(run), "--quiet"]) == 1
    assert "UNSERVED: task far" in capsys.readouterr().out
    metrics = json.loads((run / "metrics.json").read_text())
    assert [e["time"] for e in metrics["events"]] == [at]
