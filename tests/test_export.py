"""Per-agent monitors: rtamt's robustness of every exported specification equals stldecomp's on
simulated trajectories (shipped examples and generated scenarios), the text export reads back
equal, and the files and index say what each agent monitors."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import rtamt
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp import generate_scenario, load_scenario, simulate
from stldecomp.cli import main
from stldecomp.export import export, rtamt_formula, write_export
from stldecomp.monitor import load_monitored_file
from stldecomp.stl import And, Atom, Formula, Trajectory, task_formula
from stldecomp.stl_text import parse_specification
from test_stl_text import formulas as text_formulas

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.yaml"))

#: rtamt and stldecomp add the same numbers in other orders: equal to this.
AGREEMENT = 1e-9
#: Simulation step of the acceptance runs (coarse: CI time), a divisor of every interval end.
DT = 0.2
#: Generated scenarios in the acceptance test (the issue asks for at least 50).
GENERATED = 50


def _dataset(traj: Trajectory, variables) -> dict[str, list[float]]:
    data = {"time": [float(t) for t in traj.times]}
    for name, var in variables.items():
        data[name] = [float(v) for v in traj.state(var["agent"])[:, var["coordinate"]]]
    return data


def _rtamt_spec(text: str, dt: float, declare=()) -> rtamt.StlDiscreteTimeOfflineSpecification:
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    spec.set_sampling_period(dt, "s", 0.1)
    for name in declare:
        spec.declare_var(name, "float")
    spec.spec = text
    spec.parse()
    return spec


def _rtamt(text: str, data: dict[str, list[float]], dt: float, declare=()) -> np.ndarray:
    """rtamt's offline robustness trace of the (last) output of ``text``."""
    spec = _rtamt_spec(text, dt, declare)
    return np.array([v for _, v in spec.evaluate(data)])


def _rtamt_outputs(text: str, data: dict[str, list[float]], dt: float) -> list[np.ndarray]:
    """The traces of every assignment of a specification file, in order, the last checked
    against rtamt's public ``evaluate`` (rtamt 0.4's interpreter returns them all)."""
    spec = _rtamt_spec(text, dt)
    final = np.array([v for _, v in spec.evaluate(data)])
    traces = [np.asarray(t, dtype=float) for t in
              spec.offline_interpreter.visitAst(spec.ast, len(data["time"]))]
    np.testing.assert_array_equal(traces[-1], final)
    return traces


def _fitting(phi: Formula, traj: Trajectory) -> int:
    """The samples t_k whose windows all lie inside the trajectory (where rtamt pads none)."""
    return int(np.searchsorted(traj.times, traj.times[-1] - phi.horizon + 1e-9, side="right"))


def _agree(theirs: np.ndarray, phi: Formula, traj: Trajectory, what: str) -> None:
    fits = _fitting(phi, traj)
    assert fits >= 1, f"{what} does not fit in the trajectory"
    np.testing.assert_allclose(theirs[:fits], phi.robustness_trace(traj)[:fits], rtol=0,
                               atol=AGREEMENT, err_msg=what)
    assert abs(phi.robustness(traj) - theirs[0]) <= AGREEMENT, what


def _assert_rtamt_agrees(formulas: dict[str, Formula], traj: Trajectory, label: str,
                         each_task_alone: bool = False) -> int:
    """Every agent's exported specification, each of its outputs, against stldecomp.

    With ``each_task_alone`` the task formulas of the index are also monitored one by one.
    Returns the number of traces compared.
    """
    dt = float(traj.times[1] - traj.times[0])
    bundle = export(formulas, traj.agents, traj.dim, "rtamt", label)
    index = bundle.index
    variables = {}
    for agent in index["agents"]:
        variables.update(agent.get("variables", {}))
    data = _dataset(traj, variables)
    compared = 0
    seen = set()
    for agent in index["agents"]:
        if agent["file"] is None:
            continue
        text = bundle.files[agent["file"]]
        own = {k: data[k] for k in ("time", *agent["variables"])}
        traces = _rtamt_outputs(text, own, dt)
        parts = [formulas[t] for t in agent["tasks"]]
        expected = parts + ([And(*parts)] if len(parts) > 1 else [])
        assert len(traces) == len(expected)
        for task_id, theirs, phi in zip(agent["tasks"] + ["agent"], traces, expected):
            _agree(theirs, phi, traj, f"{label}: agent {agent['id']}, {task_id}")
            compared += 1
        seen.update(agent["tasks"])
    assert seen == set(formulas)
    if each_task_alone:
        for task_id, entry in index["tasks"].items():
            used = [v for v in variables if re.search(rf"\b{v}\b", entry["rtamt"])]
            theirs = _rtamt(entry["rtamt"], {k: data[k] for k in ("time", *used)}, dt, used)
            _agree(theirs, formulas[task_id], traj, f"{label}: task {task_id}")
            compared += 1
    return compared


def _formulas(scenario) -> dict[str, Formula]:
    return {t.id: task_formula(t) for t in scenario.tasks}


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_rtamt_agrees_on_the_simulated_runs_of_the_shipped_examples(path):
    result = simulate(load_scenario(path), dt=DT)
    for scenario in (result.original, result.scenario):  # ψ and the decomposed ψ̄
        assert _assert_rtamt_agrees(_formulas(scenario), result.trajectory, scenario.name,
                                    each_task_alone=True) > 0


def test_rtamt_agrees_on_the_simulated_runs_of_generated_scenarios():
    runs = 0
    for seed in range(GENERATED):
        scenario = generate_scenario(3 + seed % 3, dim=2 + seed % 2, seed=seed, tasks=4,
                                     cycles=seed % 4 == 3)
        result = simulate(scenario, dt=DT)
        label = f"generated seed {seed}"
        assert _assert_rtamt_agrees(_formulas(result.scenario), result.trajectory, label) > 0
        runs += 1
    assert runs == GENERATED >= 50


# --------------------------------------------------------- general formulas, any operator
def _has_true(phi: Formula) -> bool:
    from stldecomp.stl import TrueFormula

    if isinstance(phi, TrueFormula):
        return True
    kids = [getattr(phi, k) for k in ("child", "left", "right") if hasattr(phi, k)]
    return any(_has_true(k) for k in kids + list(getattr(phi, "children", ())))


AGENTS = (1, 2, "a")


@settings(max_examples=40, deadline=None)
@given(phi=text_formulas(depth=2).filter(lambda f: not _has_true(f)), data=st.data())
def test_rtamt_form_of_any_formula_has_the_same_robustness(phi, data):
    """Random trees of every operator and predicate kind on unit sampling, windows inside."""
    phi = _integer_intervals(phi)  # rtamt needs bounds that are multiples of the period
    n = int(phi.horizon) + 3
    values = data.draw(st.lists(st.floats(-6, 6, allow_nan=False), min_size=n * 6, max_size=n * 6))
    states = np.asarray(values).reshape(n, 3, 2)
    traj = Trajectory(np.arange(float(n)), states, AGENTS)
    dataset: dict[str, list] = {"time": list(range(n))}
    for position, agent in enumerate(AGENTS):
        for k in range(2):
            dataset[f"x{agent}_{k}"] = [float(v) for v in states[:, position, k]]
    theirs = _rtamt(rtamt_formula(phi), dataset, 1.0, [k for k in dataset if k != "time"])
    fits = _fitting(phi, traj)
    np.testing.assert_allclose(theirs[:fits], phi.robustness_trace(traj)[:fits], atol=AGREEMENT)


def test_true_has_no_rtamt_form():
    from stldecomp.stl import TrueFormula

    with pytest.raises(ValueError, match="no constant true"):
        rtamt_formula(TrueFormula())


def _integer_intervals(phi: Formula) -> Formula:
    import dataclasses

    from stldecomp.stl import F, G, Not, U, _NAry

    if isinstance(phi, (G, F)):
        return type(phi)(_integer_intervals(phi.child), int(phi.a), int(phi.a) + int(phi.b - phi.a))
    if isinstance(phi, U):
        return U(_integer_intervals(phi.left), _integer_intervals(phi.right), int(phi.a),
                 int(phi.a) + int(phi.b - phi.a))
    if isinstance(phi, Not):
        return Not(_integer_intervals(phi.child))
    if isinstance(phi, _NAry):
        return type(phi)(*(_integer_intervals(c) for c in phi.children))
    assert isinstance(phi, Atom)
    return dataclasses.replace(phi)


# ------------------------------------------------------------------------------ files
@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """ψ̄ of the paper's example as ``stldecomp simulate`` writes it (without the figures)."""
    out = tmp_path_factory.mktemp("run")
    result = simulate(load_scenario(ROOT / "examples" / "paper_8_agents.yaml"), dt=DT)
    result.scenario.save(out / "decomposed.yaml")
    return out


def test_export_writes_one_file_per_agent_and_an_index(paper_run, tmp_path, capsys):
    out = tmp_path / "rtamt"
    assert main(["export", str(paper_run / "decomposed.yaml"), "--format", "rtamt", "-o", str(out)]) == 0
    assert "8 agent files (rtamt)" in capsys.readouterr().out
    index = json.loads((out / "index.json").read_text())
    decomposed = load_scenario(paper_run / "decomposed.yaml")
    assert index["format"] == "rtamt" and index["dim"] == 2
    assert set(index["tasks"]) == {t.id for t in decomposed.tasks}
    for agent in index["agents"]:
        mine = [t.id for t in decomposed.tasks if agent["id"] in t.agents]
        assert agent["tasks"] == mine
        text = (out / agent["file"]).read_text()
        for name in agent["variables"]:
            assert f"input float {name}" in text
        assert text.rstrip().split("\n")[-1].startswith(f"{agent['output']} = ")
    agent5 = next(a for a in index["agents"] if a["id"] == 5)
    assert agent5["variables"]["x5_1"] == {"agent": 5, "coordinate": 1, "column": "5:1"}


def test_text_export_reads_back_equal(paper_run, tmp_path):
    out = tmp_path / "text"
    assert main(["export", str(paper_run / "decomposed.yaml"), "--format", "text", "-o", str(out)]) == 0
    index = json.loads((out / "index.json").read_text())
    _, formulas = load_monitored_file(paper_run / "decomposed.yaml")
    for agent in index["agents"]:
        read = parse_specification((out / agent["file"]).read_text(), dim=2)
        assert read == {t: formulas[t] for t in agent["tasks"]}


def test_formulas_outside_the_fragment_are_exported_too(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("dim: 1\nagents: {1: [0], 2: [1]}\ntasks:\n"
                    '  - id: either\n    spec: "G[0,2] (x[1][0] >= 1 | !e[1,2] in ball([0], 1))"\n')
    bundle = export(load_monitored_file(path)[1], (1, 2), 1, "rtamt")
    assert bundle.index["tasks"]["either"]["rtamt"] == (
        "always[0:2]((((-1 + x1_0) >= 0) or (not((1 - sqrt(pow((x2_0 - x1_0), 2))) >= 0))))")


def test_sums_are_parenthesised_step_by_step_for_rtamt():
    from stldecomp.stl import parse

    # rtamt 0.4 reads x - 1 + 1 as x - (1 + 1): every step of b - a.z has its parentheses
    text = rtamt_formula(parse("[1, -1, 2] @ x[1] <= 4"))
    assert text == "(((4 - x1_0) + x1_1) - 2 * x1_2) >= 0"


def test_an_agent_without_tasks_gets_no_file_and_names_stay_distinct(tmp_path):
    from stldecomp.stl import parse

    formulas = {"and": parse('G[0,1] x["a b"][0] >= 0', dim=1),
                "agent_a_b": parse('F[0,1] x["a-b"][0] >= 0', dim=1)}
    bundle = export(formulas, ("a b", "a-b", 3), 1, "rtamt")
    agents = {a["id"]: a for a in bundle.index["agents"]}
    assert agents[3]["file"] is None and agents[3]["tasks"] == []
    assert agents["a b"]["file"] != agents["a-b"]["file"]
    names = {e["name"] for e in bundle.index["tasks"].values()}
    assert len(names) == 2 and "and" not in names  # a reserved word is never a name
    written = write_export(bundle, tmp_path / "out")
    assert sorted(p.name for p in written) == sorted(bundle.files)


def test_export_of_a_bad_file_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("dim: 2\nagents: {1: [0, 0]}\ntasks:\n  - spec: \"G[0,1] x[1] in ball([0], 1)\"\n")
    assert main(["export", str(bad), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "tasks[0].spec: column 21: expected 2 numbers (dim), got 1" in err and "^" in err
    assert not (tmp_path / "out").exists()
