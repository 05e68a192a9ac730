"""Bad input of the newer features (issues 11, 12, 15) through the command line, as a user meets it.

Charter: "Bad input never yields a traceback, a hang or a silently wrong answer: it yields a
clear error that names the file, the field and what is wrong, a non-zero exit code, and no
partial output file." Each case below is one fault found by driving the CLI with a damaged
scenario; each asserts the exit code 2, the one line ``error: <file>: <where>: <what>`` and
that the command wrote nothing.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import Always, Ball, Scenario, Task, cli
from stldecomp.errors import ScenarioError
from test_error_boundary import VALID

#: A valid three-agent line (the task on [1, 3] needs decomposition along 1-2-3), as the
#: command line's error boundary tests have it.
LINE: dict[str, Any] = VALID


def _scenario(tmp_path: Path, **changes: Any) -> Path:
    data = copy.deepcopy(LINE)
    data.update(changes)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _refused(capsys: Any, argv: list[str], file: Path, where: str, what: str,
             output: Path | None = None) -> None:
    """``argv`` exits 2 with the one line ``error: <file>: <where>: ...<what>...`` and no output."""
    code = cli.main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {file}: {where}: "), err
    assert what in lines[0], err
    if output is not None:
        assert not output.exists()


def _refused_by_check_and_decompose(tmp_path: Path, capsys: Any, path: Path, where: str, what: str) -> None:
    _refused(capsys, ["check", str(path)], path, where, what)
    out = tmp_path / "out.yaml"
    _refused(capsys, ["decompose", str(path), "-o", str(out), "--quiet"], path, where, what, out)


E = [[1, 2], [2, 3]]

#: A link switched twice at one instant left G_c to the order of the lists: ``check`` said the
#: link "is dropped at t=2: simulate re-decomposes", while the model kept it.
SWITCHED_TWICE = [
    ({"edges": E, "events": [{"at": 2, "drop": [[1, 2]], "add": [[1, 2]]}]},
     "communication.events[0].add[0]", "link [1, 2] is switched twice at t=2"),
    ({"edges": E, "events": [{"at": 2, "drop": [[1, 2]]}, {"at": 2, "add": [[2, 1]]}]},
     "communication.events[1].add[0]", "link [2, 1] is switched twice at t=2"),
    ({"range": 5, "events": [{"at": 2, "drop": [[1, 2], [2, 1]]}]},
     "communication.events[0].drop[1]", "switched twice"),
    # 'off' took a repeated pair that 'edges' refuses.
    ({"range": 5, "off": [[1, 2], [2, 1]]}, "communication.off[1]", "pair [2, 1] is listed twice"),
]


@pytest.mark.parametrize("communication, where, what", SWITCHED_TWICE, ids=[c[1] for c in SWITCHED_TWICE])
def test_a_link_switched_twice_at_one_time_is_refused(tmp_path: Path, capsys: Any, communication: Any,
                                                      where: str, what: str) -> None:
    path = _scenario(tmp_path, communication=communication)
    _refused_by_check_and_decompose(tmp_path, capsys, path, where, what)


def test_a_link_dropped_and_added_at_different_times_is_still_valid(tmp_path: Path, capsys: Any) -> None:
    path = _scenario(tmp_path, communication={"edges": E, "events": [{"at": 2, "drop": [[1, 2]]},
                                                                      {"at": 3, "add": [[1, 2]]}]})
    assert cli.main(["check", str(path)]) in (0, 1)
    assert "error" not in capsys.readouterr().err


# ------------------------------------------------------------ a ψ̄ file edited by hand
@pytest.fixture(scope="module")
def decomposed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """The line's original file and its ψ̄ (with the saved plan) as data."""
    folder = tmp_path_factory.mktemp("decomposed")
    original = folder / "line.yaml"
    original.write_text(yaml.safe_dump(LINE, sort_keys=False))
    out = folder / "line_dec.yaml"
    assert cli.main(["decompose", str(original), "-o", str(out), "--quiet"]) == 0
    data = yaml.safe_load(out.read_text())
    assert "plan" in data["decomposition"]
    return original, data


def _positions(data: dict[str, Any]) -> dict[str, Any]:
    return data["decomposition"]["plan"]["points"]["instants"][-1]


def _nan_position(data: dict[str, Any]) -> None:
    entry = _positions(data)
    numbers = entry["positions"].split()
    numbers[1] = "nan"
    entry["positions"] = " ".join(numbers)


#: Edits of the saved plan, the place and the words of the error. Before: a missing key or a
#: plan that is no mapping reached the boundary as an internal error (exit 3), the other
#: malformed plans gave ``error: <what>`` without the file or the field, and a NaN in the
#: plan passed verify's exact check ("the plan saved with ψ̄ holds exactly ... speed <= nan v").
PLAN_EDITS = {
    "points missing": (lambda d: d["decomposition"]["plan"].pop("points"), "missing key 'points'"),
    "speed missing": (lambda d: d["decomposition"]["plan"].pop("speed"), "missing key 'speed'"),
    "a list": (lambda d: d["decomposition"].__setitem__("plan", [1, 2]), "expected a mapping"),
    "depth nan": (lambda d: d["decomposition"]["plan"].__setitem__("depth", float("nan")),
                  "depth: expected a finite number"),
    "a position nan": (_nan_position, "expected finite numbers"),
    "a record cut": (lambda d: _positions(d).__setitem__("positions", _positions(d)["positions"] + " 7"),
                     "expected records"),
}


@pytest.mark.parametrize("edit", list(PLAN_EDITS), ids=list(PLAN_EDITS))
def test_a_malformed_saved_plan_is_named_by_simulate_and_fails_verify(
        tmp_path: Path, capsys: Any, decomposed: tuple[Path, dict[str, Any]], edit: str) -> None:
    original, data = decomposed
    data = copy.deepcopy(data)
    change, what = PLAN_EDITS[edit]
    change(data)
    data["decomposition"].pop("witness", None)  # the plan is then verify's only certificate
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    run = tmp_path / "run"
    _refused(capsys, ["simulate", str(path), "--out", str(run), "--quiet", "--t-end", "0.5"],
             path, "decomposition.plan", what, run)
    assert cli.main(["verify", str(original), str(path)]) == 1
    out = capsys.readouterr().out
    assert "FAIL: the plan saved with ψ̄ is malformed" in out and what in out
    assert "the plan saved with ψ̄ holds exactly" not in out


# ------------------------------------------------------------ agents inside the safety radius
#: Before: two agents 0.5 apart with safety_radius 1 passed check ("ready: yes") and simulate
#: exited 0 with "rho(psi) = 0.5 (satisfied)" and "min pairwise distance = 0.5 ... (safety
#: radius 1)": the start itself breaks the constraint collision avoidance keeps.
CLOSE: dict[str, Any] = {
    "name": "close", "dim": 2, "safety_radius": 1.0,
    "agents": {"a": [0, 0], "b": [0.5, 0]},
    "communication": [["a", "b"]],
    "tasks": [{"id": "apart", "edge": ["a", "b"], "always": [4, 5],
               "ball": {"center": [3, 0], "radius": 0.5}}],
}


def test_agents_starting_inside_the_safety_radius_are_refused(tmp_path: Path, capsys: Any) -> None:
    path = tmp_path / "close.yaml"
    path.write_text(yaml.safe_dump(CLOSE, sort_keys=False))
    what = "starts 0.5 from agent 'a', closer than safety_radius 1"
    _refused_by_check_and_decompose(tmp_path, capsys, path, "agents.b", what)
    run = tmp_path / "run"
    _refused(capsys, ["simulate", str(path), "--out", str(run), "--quiet"], path, "agents.b", what, run)


def test_agents_exactly_at_the_safety_radius_are_valid(tmp_path: Path, capsys: Any) -> None:
    data = copy.deepcopy(CLOSE)
    data["agents"]["b"] = [1.0, 0]
    path = tmp_path / "touching.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    assert cli.main(["check", str(path)]) == 0, capsys.readouterr().err


def test_a_large_team_inside_the_safety_radius_is_refused_by_the_tree_search(tmp_path: Path, capsys: Any) -> None:
    from stldecomp.scenario import SEPARATION_TREE_AGENTS

    side = 18  # 324 agents on a grid of spacing 1: every neighbour exactly at the radius
    assert side * side > SEPARATION_TREE_AGENTS
    agents = {f"r{x}_{y}": [float(x), float(y)] for x in range(side) for y in range(side)}
    data = {"name": "grid", "dim": 2, "safety_radius": 1.0, "agents": agents, "tasks": []}
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    assert cli.main(["check", str(path)]) == 0, capsys.readouterr().err
    agents["r7_9"] = [7.0, 8.75]  # 0.75 from r7_8, 1.25 from r7_10
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    _refused(capsys, ["check", str(path)], path, "agents.r7_9", "starts 0.75 from agent 'r7_8'")


def test_a_model_given_with_dynamics_is_named_as_the_option(tmp_path: Path, capsys: Any) -> None:
    # Before: "error: <file>: dynamics: a unicycle moves in the plane", for a file that has no
    # 'dynamics' at all.
    data = {"name": "d3", "dim": 3, "agents": {1: [0, 0, 0], 2: [1, 0, 0]},
            "communication": [[1, 2]], "tasks": []}
    path = tmp_path / "d3.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    _refused(capsys, ["check", str(path), "--dynamics", "unicycle"], path, "--dynamics unicycle",
             "a unicycle moves in the plane (dim 2), got dim 3")
    run = tmp_path / "run"
    _refused(capsys, ["simulate", str(path), "--out", str(run), "--dynamics", "unicycle"], path,
             "--dynamics unicycle", "moves in the plane", run)


# ------------------------------------------- random damage to the features of issues 11 and 12
#: A scenario with every newer field: a mixed team given as mappings (velocity, heading,
#: per-agent models), a global model, safety and sensing radii, communication as a mapping
#: with a range and link events.
RICH: dict[str, Any] = {
    "name": "rich", "dim": 2, "max_speed": 2.0, "safety_radius": 0.2, "sensing_radius": 3.0,
    "dynamics": {"model": "double-integrator", "max_acceleration": 4},
    "agents": {
        1: {"position": [0, 0], "velocity": [0.1, 0]},
        2: {"position": [1, 0], "dynamics": {"model": "unicycle", "max_turn_rate": 2}, "heading": 0.5},
        3: {"position": [2, 0], "dynamics": {"model": "single-integrator"}},
        4: [2, 1],
    },
    "communication": {"edges": [[1, 2], [2, 3], [3, 4]], "range": 4,
                      "events": [{"at": 2, "drop": [[3, 4]]}, {"at": 3, "add": [[2, 4]]}]},
    "tasks": [
        {"id": "far", "edge": [1, 3], "always": [3, 5], "ball": {"center": [2, 0], "radius": 1}},
        {"id": "near", "edge": [2, 3], "eventually": [1, 4], "at": 2,
         "box": {"center": [1, 0], "size": [1, 1]}},
        {"id": "up", "agent": 4, "always": [4, 5], "halfspaces": {"A": [[0, -1]], "b": [-0.5]}},
    ],
}
EXAMPLES_DIR = Path(__file__).resolve().parents[1] / "examples"
#: Damaged scenarios per test run (each is one in-process ``check``).
DAMAGE_EXAMPLES: int = 40

_junk = st.one_of(
    st.none(), st.booleans(), st.integers(-5, 5),
    st.sampled_from([0.0, -1.0, 1e300, float("nan"), float("inf")]), st.text(max_size=5),
    st.lists(st.integers(-3, 5), max_size=4), st.just({}), st.just([]),
    st.dictionaries(st.sampled_from(["model", "at", "drop", "position"]), st.integers(0, 3), max_size=2),
)


@st.composite
def _damaged(draw: st.DrawFn) -> tuple[dict[str, Any], str]:
    """A base scenario with one field dropped, duplicated or given a value of another type;
    the place is reached by walking down from the top (shallow places are drawn more often)."""
    bases = [RICH, *(yaml.safe_load((EXAMPLES_DIR / name).read_text())
                     for name in ("paper_link_loss.yaml", "swap.yaml"))]
    data = copy.deepcopy(draw(st.sampled_from(bases)))
    parent: Any = None
    key: Any = None
    node: Any = data
    trail: list[Any] = []
    while isinstance(node, (dict, list)) and node and (parent is None or draw(st.booleans())):
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        parent, key = node, draw(st.sampled_from(keys))
        node = parent[key]
        trail.append(key)
    action = draw(st.sampled_from(["drop", "duplicate", "retype"]))
    if action == "drop":
        del parent[key]
    elif action == "duplicate":
        if isinstance(parent, list):
            parent.insert(key, copy.deepcopy(node))
        else:
            parent[key] = [node, copy.deepcopy(node)]
    else:
        parent[key] = draw(_junk)
    return data, f"{action} {trail}"


@settings(max_examples=DAMAGE_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(case=_damaged())
def test_damage_to_the_newer_fields_gives_an_exit_code_and_at_most_one_line(
        tmp_path: Path, capsys: Any, case: tuple[dict[str, Any], str]) -> None:
    data, what = case
    path = tmp_path / "damaged.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    code = cli.main(["check", str(path)])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code in (0, 1, 2), (what, err)
    assert "Traceback" not in err, what
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith(f"error: {path}: "), (what, err)
    else:
        assert not lines, (what, err)


def test_a_task_cut_off_by_a_link_event_is_not_reported_as_re_decomposed(tmp_path: Path, capsys: Any) -> None:
    # Dropping [2, 3] at t = 2 leaves agent 3 alone: task far cannot be served. Before, the
    # summary said "t = 2: re-decomposed far in ... ms, verified" above "UNSERVED: task far".
    path = _scenario(tmp_path, communication={"edges": E, "events": [{"at": 2, "drop": [[2, 3]]}]})
    code = cli.main(["simulate", str(path), "--out", str(tmp_path / "run"), "--quiet"])
    out = capsys.readouterr().out
    assert code == 1  # a relied-on task was left unserved
    line = next(line for line in out.splitlines() if line.startswith("t = 2: "))
    assert line.startswith("t = 2: re-decomposed nothing in ") and line.endswith("; not served: far")
    assert "UNSERVED: task far from t = 2: DisconnectedError" in out


# ------------------------------------------------------------------------ the same in code

_A = {1: (0.0, 0.0), 2: (1.0, 0.0)}
_T = (Task(Always(1, 2), Ball((1.0, 0.0), 0.5), edge=(1, 2), id="t"),)

#: Values of the wrong type given in code: before, ValueError, TypeError or AttributeError
#: ("'str' object has no attribute 'model'") without the field.
API_CASES = [
    ({"safety_radius": "x"}, "safety_radius", "expected a number, got 'x'"),
    ({"sensing_radius": [1]}, "sensing_radius", "expected a number"),
    ({"max_speed": True}, "max_speed", "expected a number, got True"),
    ({"dynamics": "unicycle"}, "dynamics", "expected a DynamicsSpec or a mapping"),
    ({"dynamics": {"max_speed": 1}}, "dynamics", "expected a DynamicsSpec or a mapping"),
    ({"agent_dynamics": {2: "unicycle"}}, "agents.2.dynamics", "expected a DynamicsSpec"),
    ({"dynamics": {"model": "double-integrator"}, "initial_velocities": {1: "fast"}},
     "agents.1.velocity", "expected a sequence of numbers"),
    ({"dynamics": {"model": "double-integrator"}, "initial_velocities": {1: (0.1, "y")}},
     "agents.1.velocity", "expected a number, got 'y'"),
    ({"dynamics": {"model": "unicycle"}, "initial_headings": {1: "north"}},
     "agents.1.heading", "expected a number, got 'north'"),
]


def test_a_communication_model_of_the_wrong_type_in_code_is_a_scenario_error() -> None:
    from stldecomp.communication import Communication, LinkEvent

    with pytest.raises(ScenarioError, match="expected a number, got 'far'") as info:
        Communication(range="far")
    assert info.value.where == "communication.range"
    with pytest.raises(ScenarioError, match="expected a number, got None") as info:
        LinkEvent(None, drop=((1, 2),))  # type: ignore[arg-type]
    assert info.value.where == "communication.events[].at"


@pytest.mark.parametrize("fields, where, what", API_CASES, ids=[c[1] + ":" + c[2][:20] for c in API_CASES])
def test_values_of_the_wrong_type_in_code_are_scenario_errors(fields: dict[str, Any], where: str, what: str) -> None:
    with pytest.raises(ScenarioError) as info:
        Scenario("s", 2, _A, ((1, 2),), _T, **fields)
    assert info.value.where == where and what in info.value.message


@pytest.mark.parametrize("agents, communication, where, what", [
    ({"1": [0, 0], 2: [1, 0], 3: [2, 0]}, [[1, 2], [2, 3]], "communication[0]",
     "unknown agent 1 (there is an agent '1': a number and a string are different ids)"),
    ({1: [0, 0], 2: [1, 0], 3: [2, 0]}, {"edges": [["1", 2], [2, 3]]}, "communication.edges[0]",
     "unknown agent '1' (there is an agent 1:"),
    ({1: [0, 0], 2: [1, 0], 3: [2, 0]}, [[1, 2], [2, 3]], "tasks[0] (id far).edge", None),
])
def test_an_id_of_the_other_type_gets_a_hint(tmp_path: Path, capsys: Any, agents: Any, communication: Any,
                                             where: str, what: str | None) -> None:
    # Before: "unknown agent 1" with an agent '1' in the file, no word on why.
    tasks = copy.deepcopy(LINE["tasks"])
    if what is None:  # the task names agent "3" in quotes
        tasks[0]["edge"] = [1, "3"]
        what = "unknown agent '3' (there is an agent 3: a number and a string are different ids)"
    path = _scenario(tmp_path, agents=agents, communication=communication, tasks=tasks)
    _refused(capsys, ["check", str(path)], path, where, what)


def test_an_unknown_agent_without_a_near_miss_gets_no_hint(tmp_path: Path, capsys: Any) -> None:
    path = _scenario(tmp_path, communication=[[1, 9], [2, 3]])
    assert cli.main(["check", str(path)]) == 2
    assert capsys.readouterr().err == f"error: {path}: communication[0]: unknown agent 9\n"


def test_a_re_decomposition_keeps_going_when_the_tasks_left_end_before_the_next_event(
        tmp_path: Path, capsys: Any) -> None:
    # At t = 1 the drop of [1, 2] cuts task far (path 1-2-3) off; what is left of ψ (tasks
    # near and right, until t = 4) ends before the add at t = 4.5. Before: the valid file gave
    # exit 2, "communication.events[0].at: expected a time within the horizon of ψ (2), got 3.5".
    path = _scenario(tmp_path, communication={"edges": E, "events": [{"at": 1, "drop": [[1, 2]]},
                                                                      {"at": 4.5, "add": [[1, 2]]}]})
    code = cli.main(["simulate", str(path), "--out", str(tmp_path / "run"), "--quiet"])
    captured = capsys.readouterr()
    assert "error" not in captured.err, captured.err
    assert code == 0, captured.out  # far is served again once [1, 2] is back
    assert "t = 1: re-decomposed nothing in" in captured.out and "not served: far" in captured.out
    assert "t = 4.5: re-decomposed far in" in captured.out


def test_the_graph_figure_of_many_events_has_a_bounded_number_of_panels() -> None:
    import numpy as np

    from stldecomp.communication import Communication, LinkEvent
    from stldecomp.link_plots import MAX_GRAPH_PANELS, graph_over_time_figure
    from stldecomp.stl import Trajectory

    # Before: one panel per event (a script of 1,000 events drew for minutes).
    events = tuple(LinkEvent(0.01 * k, drop=((1, 2),)) if k % 2 else LinkEvent(0.01 * k, add=((1, 2),))
                   for k in range(1, 200))
    s = Scenario("toggle", 2, {1: (0.0, 0.0), 2: (1.0, 0.0)}, Communication(((1, 2),), events=events),
                 (Task(Always(0, 2), Ball((1.0, 0.0), 0.5), edge=(1, 2)),))
    traj = Trajectory(np.array([0.0, 2.0]), np.array([[[0, 0], [1, 0]], [[0, 0], [1, 0]]], dtype=float), (1, 2))
    fig = graph_over_time_figure(s, traj)
    titles = [ax.get_title() for ax in fig.axes]
    assert len(titles) == MAX_GRAPH_PANELS
    assert titles[0].endswith("(start)") and "t=0.01:" in titles[1] and "t=1.99:" in titles[-1]
    assert fig.texts[0].get_text().startswith(f"{199 - (MAX_GRAPH_PANELS - 1)} more events not drawn")
