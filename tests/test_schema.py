"""The scenario file schema: every invalid input is named precisely and exits 2; saving round-trips."""

from __future__ import annotations

import math
import os
import re
import textwrap
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import Always, Ball, Box, Eventually, Polytope, Scenario, ScenarioError, Task, cli
from stldecomp.scenario import load_scenario
from stldecomp.schema import MAX_MAGNITUDE, dump_scenario, save_scenario, scenario_to_dict

HEADER = """\
name: t
dim: 2
agents:
  1: [0, 0]
  2: [1, 0]
  3: [2, 0]
communication: [[1, 2], [2, 3]]
"""


def tasks(body: str) -> str:
    return HEADER + "tasks:\n" + textwrap.indent(textwrap.dedent(body), "  ")


VALID_TASK = """\
- id: phi_a
  edge: [1, 2]
  always: [0, 5]
  ball: {center: [1, 0], radius: 1}
"""

# (case, file text, the place named in the message, a phrase of what was expected)
INVALID = [
    # --- file and YAML level
    ("yaml syntax", "name: t\ndim: [2\n", "line 3", "invalid YAML"),
    ("yaml tab", "name: t\n\tdim: 2\n", "line 2", "invalid YAML"),
    ("top-level list", "- 1\n- 2\n", "", "expected a mapping at the top level, got a list"),
    ("top-level scalar", "hello\n", "", "expected a mapping at the top level"),
    ("empty file", "", "", "got an empty file"),
    ("duplicate agent id", "name: t\ndim: 2\nagents:\n  1: [0, 0]\n  1: [1, 1]\n", "line 5",
     "duplicate key 1"),
    ("python tag", "name: !!python/object:os.system ls\ndim: 2\nagents: {1: [0, 0]}\n", "line 1",
     "invalid YAML"),
    # --- top level
    ("unknown top-level key", HEADER + "colour: red\n", "", "unknown key 'colour'; expected one of"),
    ("missing dim", "agents: {1: [0, 0]}\n", "", "missing required key 'dim'"),
    ("missing agents", "dim: 2\n", "", "missing required key 'agents'"),
    ("dim not an integer", "dim: 2.0\nagents: {1: [0, 0]}\n", "dim", "expected an integer"),
    ("dim bool", "dim: true\nagents: {1: [0, 0]}\n", "dim", "expected an integer, got true"),
    ("dim zero", "dim: 0\nagents: {1: [0, 0]}\n", "dim", "expected an integer >= 1"),
    ("no agents", "dim: 2\nagents: {}\n", "agents", "at least one agent"),
    ("agents not a mapping", "dim: 2\nagents: [1, 2]\n", "agents", "expected a mapping"),
    ("agent id float", "dim: 2\nagents: {1.5: [0, 0]}\n", "agents", "invalid key: expected an agent id (an integer or a non-empty string), got 1.5"),
    ("agent id bool", "dim: 2\nagents: {true: [0, 0]}\n", "agents", "expected an agent id"),
    ("agent state length", "dim: 2\nagents: {1: [0, 0, 0]}\n", "agents.1",
     "expected 2 numbers (dim), got 3"),
    ("agent state string", "dim: 2\nagents: {1: [0, '0']}\n", "agents.1[1]",
     "expected a number, got '0'"),
    ("agent state nan", "dim: 2\nagents: {1: [0, .nan]}\n", "agents.1[1]",
     "expected a finite number, got .nan"),
    ("agent state inf", "dim: 2\nagents: {1: [-.inf, 0]}\n", "agents.1[0]",
     "expected a finite number, got -.inf"),
    ("name empty", "name: ''\ndim: 2\nagents: {1: [0, 0]}\n", "name", "expected a non-empty string"),
    ("max_distance zero", HEADER + "max_distance: 0\n", "max_distance", "expected a number > 0"),
    ("max_speed negative", HEADER + "max_speed: -1\n", "max_speed", "expected a number > 0"),
    ("max_speed inf", HEADER + "max_speed: .inf\n", "max_speed", "expected a finite number"),
    ("decomposition not mapping", HEADER + "decomposition: [1]\n", "decomposition",
     "expected a mapping"),
    # --- communication
    ("self-loop", HEADER.replace("[2, 3]]", "[2, 3], [3, 3]]"), "communication[2]", "self-loop"),
    ("repeated edge", HEADER.replace("[2, 3]]", "[2, 3], [1, 2]]"), "communication[2]",
     "listed twice"),
    ("repeated reversed edge", HEADER.replace("[2, 3]]", "[2, 3], [2, 1]]"), "communication[2]",
     "listed twice"),
    ("edge unknown agent", HEADER.replace("[2, 3]]", "[2, 9]]"), "communication[1]",
     "unknown agent 9"),
    ("edge agent of the wrong type", HEADER.replace("[2, 3]]", "[2, '3']]"), "communication[1]",
     "unknown agent '3'"),
    ("edge of three agents", HEADER.replace("[2, 3]]", "[1, 2, 3]]"), "communication[1]",
     "expected a pair [i, j]"),
    ("communication neither a list nor its mapping", HEADER.replace("[[1, 2], [2, 3]]", "{1: 2}"),
     "communication", "expected a list of edges or a mapping"),
    # --- task keys and ids
    ("unknown task key", tasks(VALID_TASK + "  colour: red\n"), "tasks[0] (id phi_a)",
     "unknown key 'colour'; expected one of: id, parent, agent, edge"),
    ("unknown predicate key", tasks("""\
        - id: phi_58
          edge: [1, 2]
          always: [0, 5]
          ball: {center: [1, 0], radious: 1}
        """), "tasks[0] (id phi_58).ball", "unknown key 'radious'; expected one of: center, radius"),
    ("missing predicate key", tasks("""\
        - edge: [1, 2]
          always: [0, 5]
          box: {center: [1, 0]}
        """), "tasks[0].box", "missing required key 'size'"),
    ("duplicate task id", tasks(VALID_TASK + VALID_TASK.replace("[1, 2]", "[2, 3]")), "tasks[1].id",
     "duplicate task id 'phi_a'"),
    ("empty task id", tasks(VALID_TASK.replace("phi_a", "''")), "tasks[0].id",
     "expected a non-empty string"),
    ("null task id", tasks(VALID_TASK.replace("phi_a", "null")), "tasks[0].id",
     "expected a value, got null"),
    ("null max_speed", HEADER + "max_speed: null\n", "max_speed", "expected a value, got null"),
    ("null radius", tasks(VALID_TASK.replace("radius: 1", "radius: ~")),
     "tasks[0] (id phi_a).ball.radius", "expected a value, got null"),
    ("integer task id", tasks(VALID_TASK.replace("phi_a", "7")), "tasks[0].id",
     "expected a non-empty string, got 7"),
    ("task not a mapping", tasks("- 3\n"), "tasks[0]", "expected a mapping"),
    ("neither agent nor edge", tasks("""\
        - always: [0, 5]
          ball: {center: [1, 0], radius: 1}
        """), "tasks[0]", "expected exactly one of 'agent' (independent task) and 'edge'"),
    ("both agent and edge", tasks(VALID_TASK + "  agent: 1\n"), "tasks[0] (id phi_a)",
     "got both"),
    ("unknown task agent", tasks(VALID_TASK.replace("edge: [1, 2]", "agent: 8")),
     "tasks[0] (id phi_a).agent", "unknown agent 8"),
    ("unknown edge agent", tasks(VALID_TASK.replace("[1, 2]", "[1, 5]")),
     "tasks[0] (id phi_a).edge", "unknown agent 5"),
    ("task self-loop", tasks(VALID_TASK.replace("[1, 2]", "[2, 2]")), "tasks[0] (id phi_a).edge",
     "joins an agent to itself"),
    ("task edge length", tasks(VALID_TASK.replace("[1, 2]", "[1, 2, 3]")),
     "tasks[0] (id phi_a).edge", "expected a pair [i, j]"),
    # --- temporal operators
    ("both always and eventually", tasks(VALID_TASK + "  eventually: [0, 5]\n"),
     "tasks[0] (id phi_a)", "expected exactly one of 'always: [a, b]' and 'eventually: [a, b]'"),
    ("neither always nor eventually", tasks(VALID_TASK.replace("  always: [0, 5]\n", "")),
     "tasks[0] (id phi_a)", "got neither"),
    ("a > b", tasks(VALID_TASK.replace("[0, 5]", "[6, 5]")), "tasks[0] (id phi_a).always",
     "expected a <= b"),
    ("negative time", tasks(VALID_TASK.replace("[0, 5]", "[-1, 5]")), "tasks[0] (id phi_a).always",
     "expected times >= 0"),
    ("interval length", tasks(VALID_TASK.replace("[0, 5]", "[0, 5, 7]")),
     "tasks[0] (id phi_a).always", "expected an interval [a, b] of 2 numbers, got 3"),
    ("interval nan", tasks(VALID_TASK.replace("[0, 5]", "[0, .nan]")),
     "tasks[0] (id phi_a).always[1]", "expected a finite number, got .nan"),
    ("interval inf", tasks(VALID_TASK.replace("[0, 5]", "[0, .inf]")),
     "tasks[0] (id phi_a).always[1]", "expected a finite number, got .inf"),
    ("at with always", tasks(VALID_TASK + "  at: 3\n"), "tasks[0] (id phi_a).at",
     "only allowed with 'eventually'"),
    ("at outside [a, b]", tasks(VALID_TASK.replace("always", "eventually") + "  at: 7\n"),
     "tasks[0] (id phi_a).at", "expected an instant in [0.0, 5.0]"),
    ("at before a", tasks(VALID_TASK.replace("always: [0, 5]", "eventually: [2, 5]")
                          + "  at: 1\n"), "tasks[0] (id phi_a).at", "got 1.0"),
    # --- predicates
    ("no predicate", tasks(VALID_TASK.replace("  ball: {center: [1, 0], radius: 1}\n", "")),
     "tasks[0] (id phi_a)", "expected exactly one predicate"),
    ("two predicates", tasks(VALID_TASK + "  box: {center: [1, 0], size: [1, 1]}\n"),
     "tasks[0] (id phi_a)", "got ball, box"),
    ("radius zero", tasks(VALID_TASK.replace("radius: 1", "radius: 0")),
     "tasks[0] (id phi_a).ball.radius", "expected a radius > 0, got 0.0"),
    ("radius negative", tasks(VALID_TASK.replace("radius: 1", "radius: -2")),
     "tasks[0] (id phi_a).ball.radius", "expected a radius > 0"),
    ("radius nan", tasks(VALID_TASK.replace("radius: 1", "radius: .nan")),
     "tasks[0] (id phi_a).ball.radius", "expected a finite number, got .nan"),
    ("radius string", tasks(VALID_TASK.replace("radius: 1", "radius: big")),
     "tasks[0] (id phi_a).ball.radius", "expected a number, got 'big'"),
    ("ball center length", tasks(VALID_TASK.replace("[1, 0]", "[1, 0, 0]")),
     "tasks[0] (id phi_a).ball.center", "expected 2 numbers (dim), got 3"),
    ("box size zero", tasks("""\
        - id: b
          edge: [1, 2]
          always: [0, 5]
          box: {center: [1, 0], size: [1, 0]}
        """), "tasks[0] (id b).box.size[1]", "expected a side length > 0"),
    ("box size negative", tasks("""\
        - id: b
          edge: [1, 2]
          always: [0, 5]
          box: {center: [1, 0], size: [-1, 1]}
        """), "tasks[0] (id b).box.size[0]", "expected a side length > 0"),
    ("box size length", tasks("""\
        - id: b
          edge: [1, 2]
          always: [0, 5]
          box: {center: [1, 0], size: [1]}
        """), "tasks[0] (id b).box.size", "expected 2 numbers (dim), got 1"),
    ("polytope row length", tasks("""\
        - id: p
          agent: 1
          always: [0, 5]
          halfspaces: {A: [[1, 0], [1]], b: [1, 1]}
        """), "tasks[0] (id p).halfspaces.A[1]", "expected 2 numbers (dim), got 1"),
    ("polytope b length", tasks("""\
        - id: p
          agent: 1
          always: [0, 5]
          halfspaces: {A: [[1, 0]], b: [1, 2]}
        """), "tasks[0] (id p).halfspaces.b", "expected 1 numbers (one per row of A), got 2"),
    ("polytope no rows", tasks("""\
        - id: p
          agent: 1
          always: [0, 5]
          halfspaces: {A: [], b: []}
        """), "tasks[0] (id p).halfspaces.A", "expected at least one row"),
    ("polytope zero row", tasks("""\
        - id: p
          agent: 1
          always: [0, 5]
          halfspaces: {A: [[0, 0]], b: [1]}
        """), "tasks[0] (id p).halfspaces.A[0]", "non-zero entry"),
    ("polytope empty", tasks("""\
        - id: p
          agent: 1
          always: [0, 5]
          halfspaces: {A: [[1, 0], [-1, 0]], b: [0, -1]}
        """), "tasks[0] (id p).halfspaces", "is empty; expected a set with a non-empty interior"),
    ("polytope empty interior", tasks("""\
        - id: p
          agent: 1
          always: [0, 5]
          halfspaces: {A: [[1, 0], [-1, 0]], b: [1, -1]}
        """), "tasks[0] (id p).halfspaces", "empty interior"),
    ("polytope empty among several", tasks("""\
        - id: p
          agent: 1
          always: [0, 5]
          halfspaces: {A: [[1, 0], [-1, 0], [0, 1], [0, -1]], b: [1, 1, 1, 1]}
        - id: q
          agent: 2
          always: [0, 5]
          halfspaces: {A: [[1, 0], [-1, 0], [0, 1], [0, -1]], b: [1, -2, 1, 1]}
        - id: r
          agent: 2
          always: [0, 5]
          halfspaces: {A: [[1, 0], [-1, 0], [0, 1], [0, -1]], b: [1, 1, 1, 1]}
        """), "tasks[1] (id q).halfspaces", "is empty; expected a set with a non-empty interior"),
    ("polytope inf", tasks("""\
        - id: p
          agent: 1
          always: [0, 5]
          halfspaces: {A: [[1, 0]], b: [.inf]}
        """), "tasks[0] (id p).halfspaces.b[0]", "expected a finite number, got .inf"),
    # --- paths
    ("path on an independent task", tasks(VALID_TASK.replace("edge: [1, 2]", "agent: 1")
                                          + "  path: [1, 2]\n"), "tasks[0] (id phi_a).path",
     "only collaborative tasks"),
    ("path with wrong ends", tasks(VALID_TASK.replace("[1, 2]", "[1, 3]") + "  path: [1, 2]\n"),
     "tasks[0] (id phi_a).path", "a path must run from agent 1 to agent 3"),
    ("path off G_c", tasks(VALID_TASK.replace("[1, 2]", "[1, 3]") + "  path: [1, 3]\n"),
     "tasks[0] (id phi_a).path", "not a communication edge"),
    ("path repeats", tasks(VALID_TASK.replace("[1, 2]", "[1, 3]") + "  path: [1, 2, 1, 2, 3]\n"),
     "tasks[0] (id phi_a).path", "must not repeat agents"),
    ("path unknown agent", tasks(VALID_TASK.replace("[1, 2]", "[1, 3]") + "  path: [1, 7, 3]\n"),
     "tasks[0] (id phi_a).path", "unknown agent"),
    ("path not a list", tasks(VALID_TASK.replace("[1, 2]", "[1, 3]") + "  path: 1\n"),
     "tasks[0] (id phi_a).path", "expected a list"),
]


@pytest.mark.parametrize(("case", "text", "where", "expected"), INVALID, ids=[c[0] for c in INVALID])
def test_invalid_input_is_named_and_exits_2(tmp_path, capsys, case, text, where, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")

    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.file == str(path)
    assert info.value.where.startswith(where), info.value.where
    assert expected in info.value.message

    assert cli.main(["check", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert str(path) in err and expected in err and where in err
    assert "Traceback" not in err


def test_missing_file_exits_2(tmp_path, capsys):
    path = tmp_path / "nowhere.yaml"
    assert cli.main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {path}: no such file\n"


def test_directory_is_not_a_scenario(tmp_path, capsys):
    assert cli.main(["check", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_not_utf8(tmp_path, capsys):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"name: caf\xe9\n")
    assert cli.main(["check", str(path)]) == 2
    assert "not a UTF-8 text file" in capsys.readouterr().err


def test_several_errors_are_counted(tmp_path):
    path = tmp_path / "two.yaml"
    path.write_text("dim: x\nagents: {1: [0, 'a']}\n")
    with pytest.raises(ScenarioError, match=r"expected an integer, got 'x' \(and 1 more error\)"):
        load_scenario(path)


# ----------------------------------------------------------------------------- valid input
def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "ok.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_issue_example_loads(tmp_path):
    s = load_scenario(write(tmp_path, tasks("""\
        - id: phi_13
          edge: [1, 3]
          always: [10, 15]
          ball: {center: [-15, 15], radius: 3}
        - id: phi_2x
          agent: 2
          eventually: [25, 28]
          at: 27
          halfspaces: {A: [[-1, 0]], b: [-5]}
        - edge: [3, 1]
          always: [10, 15]
          box: {center: [-10, -4], size: [1, 1]}
        """)))
    assert s.name == "t" and s.dim == 2
    assert s.agents == {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)}
    assert s.communication == ((1, 2), (2, 3))
    first, second, third = s.tasks
    assert first == Task(Always(10, 15), Ball((-15, 15), 3), edge=(1, 3), id="phi_13")
    assert second.operator == Eventually(25, 28, at=27)
    assert isinstance(second.predicate, Polytope) and not second.predicate.is_bounded
    assert third.id == "phi_3_1" and isinstance(third.predicate, Box)


def test_agent_ids_keep_their_type(tmp_path):
    s = load_scenario(write(tmp_path, """\
        dim: 1
        agents: {1: [0], '1': [1], a: [2]}
        communication: [[1, '1'], ['1', a]]
        tasks:
          - {edge: [1, a], always: [0, 1], ball: {center: [2], radius: 1}}
        """.replace("        ", "")))
    assert list(s.agents) == [1, "1", "a"]
    assert s.communication == ((1, "1"), ("1", "a"))
    assert s.tasks[0].edge == (1, "a")
    assert load_scenario(_saved(tmp_path, s)) == s
    assert "'1': [1.0]" in dump_scenario(s)


def test_yaml12_exponents_are_numbers(tmp_path):
    s = load_scenario(write(tmp_path, "dim: 1\nagents: {1: [1e3], 2: [-2.5E-1]}\nname: '1e3'\n"))
    assert s.agents == {1: (1000.0,), 2: (-0.25,)}
    assert s.name == "1e3"
    assert load_scenario(_saved(tmp_path, s)).name == "1e3"


@pytest.mark.parametrize("text", ["\x85", "a\u2028b", "x\ny", "\r\n", "tab\t", "\ufeff", "é ü"])
def test_strings_with_line_breaks_round_trip(tmp_path, text):
    s = Scenario(text, 1, {text: (0.0,), 1: (1.0,)},
                 tasks=(Task(Always(0, 1), Ball((1.0,), 1.0), edge=(text, 1), id=text),))
    again = load_scenario(_saved(tmp_path, s))
    assert again == s and again.name == text and text in again.agents


def test_name_defaults_to_the_file_stem(tmp_path):
    path = tmp_path / "my-team.yaml"
    path.write_text("dim: 1\nagents: {1: [0]}\n")
    assert load_scenario(path).name == "my-team"


def test_unbounded_polytope_is_valid(tmp_path):
    s = load_scenario(write(tmp_path, tasks("""\
        - agent: 1
          always: [0, 1]
          halfspaces: {A: [[-1, 0]], b: [-5]}
        """)))
    assert not s.tasks[0].predicate.is_bounded


def test_decomposition_section_round_trips_verbatim(tmp_path):
    text = HEADER + textwrap.dedent("""\
        decomposition:
          status: optimal
          objective: 0.123456789012345
          solver: {name: clarabel, duality_gap: 1.0e-09}
          volumes: {phi_13: [1.5, 2.5]}
          empty: null
        """)
    s = load_scenario(write(tmp_path, text))
    assert s.decomposition == {
        "status": "optimal",
        "objective": 0.123456789012345,
        "solver": {"name": "clarabel", "duality_gap": 1e-9},
        "volumes": {"phi_13": [1.5, 2.5]},
        "empty": None,
    }
    again = load_scenario(_saved(tmp_path, s))
    assert again.decomposition == s.decomposition


def test_sub_task_fields_round_trip(tmp_path):
    s = Scenario(
        "sub", 2, {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)}, ((1, 2), (2, 3)),
        (
            Task(Always(0, 5), Box((1.0, 0.0), (0.5, 0.5)), edge=(1, 2), id="phi_13_1",
                 parent="phi_13", path=(1, 2, 3)),
            Task(Always(0, 5), Box((1.0, 0.0), (0.5, 0.5)), edge=(2, 3), id="phi_13_2",
                 parent="phi_13", path=(1, 2, 3)),
        ),
        max_distance=40.0, max_speed=2.5,
    )
    again = load_scenario(_saved(tmp_path, s))
    assert again == s
    assert again.tasks[0].parent == "phi_13" and again.tasks[0].path == (1, 2, 3)
    assert again.max_distance == 40.0 and again.max_speed == 2.5


def test_saved_file_is_readable():
    s = Scenario("r", 2, {1: (0.0, 0.0), 2: (1.0, 0.1)}, ((1, 2),),
                 (Task(Eventually(1, 2, at=1.5), Ball((0.1, 0.2), 0.3), edge=(1, 2), id="x"),))
    text = dump_scenario(s)
    # libyaml's emitter does not indent a block list under its key; the Python one does.
    assert "  1: [0.0, 0.0]\n" in text
    assert re.search(r"^communication:\n( *)- \[1, 2\]\ntasks:\n\1- id: x\n", text, re.MULTILINE)
    assert "ball: {center: [0.1, 0.2], radius: 0.3}" in text
    assert re.search(r"eventually: \[1.0, 2.0\]\n *at: 1.5\n", text)


def test_save_writes_atomically(tmp_path, monkeypatch):
    s = Scenario("a", 1, {1: (0.0,)})
    target = tmp_path / "out.yaml"
    target.write_text("old contents\n")

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(ScenarioError, match="cannot write: No space left on device"):
        save_scenario(s, target)
    assert target.read_text() == "old contents\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.yaml"]  # no temp file left
    monkeypatch.undo()

    save_scenario(s, target)
    assert load_scenario(target) == s
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.yaml"]


def test_save_into_a_missing_directory(tmp_path):
    with pytest.raises(ScenarioError, match="cannot write"):
        save_scenario(Scenario("a", 1, {1: (0.0,)}), tmp_path / "no" / "out.yaml")


def test_scenario_methods_delegate_to_the_schema(tmp_path):
    s = Scenario("m", 1, {1: (0.5,)})
    s.save(tmp_path / "m.yaml")
    assert load_scenario(tmp_path / "m.yaml") == s
    assert s.to_dict() == scenario_to_dict(s) == {
        "name": "m", "dim": 1, "agents": {1: [0.5]}, "communication": [], "tasks": []
    }


def test_the_shipped_example_round_trips(tmp_path):
    example = Path(__file__).resolve().parents[1] / "examples" / "paper_8_agents.yaml"
    s = load_scenario(example)
    assert len(s.agents) == 8 and len(s.communication) == 8 and len(s.tasks) == 15
    assert s.task("phi_23").predicate.radius == math.sqrt(8)
    assert load_scenario(_saved(tmp_path, s)) == s


def _saved(tmp_path: Path, scenario: Scenario) -> Path:
    path = tmp_path / "saved.yaml"
    save_scenario(scenario, path)
    return path


# ----------------------------------------------------------------------------- round trip
finite = st.floats(-MAX_MAGNITUDE, MAX_MAGNITUDE, allow_nan=False)
moderate = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
positive = st.floats(min_value=1e-300, max_value=MAX_MAGNITUDE, allow_nan=False)
agent_ids = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63),
    st.sampled_from(["a", "1", "1e3", "yes", "null", "~", ".nan", "0x10", "- x", "é", "a: b"]),
    st.text(min_size=1, max_size=8),
)
names = st.text(max_size=12).filter(bool)


@st.composite
def scenarios(draw: st.DrawFn) -> Scenario:
    n = draw(st.integers(1, 3))
    agents = draw(st.lists(agent_ids, min_size=2, max_size=5, unique=True))
    states = {a: tuple(draw(st.lists(finite, min_size=n, max_size=n))) for a in agents}
    pairs = [(i, j) for k, i in enumerate(agents) for j in agents[k + 1:]]
    comm = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs)))
    comm = [tuple(reversed(e)) if draw(st.booleans()) else e for e in comm]
    task_list = []
    for k in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(["ball", "box", "halfspaces"]))
        if kind == "ball":
            pred = Ball(draw(st.lists(finite, min_size=n, max_size=n)), draw(positive))
        elif kind == "box":
            pred = Box(draw(st.lists(finite, min_size=n, max_size=n)),
                       draw(st.lists(positive, min_size=n, max_size=n)))
        else:
            m = draw(st.integers(1, 4))
            coefficient = st.floats(-10, 10)
            rows = [draw(st.lists(coefficient, min_size=n, max_size=n).filter(
                lambda r: max(abs(v) for v in r) > 0.1)) for _ in range(m)]
            point = draw(st.lists(moderate, min_size=n, max_size=n))
            slack = draw(st.lists(st.floats(1.0, 1e3), min_size=m, max_size=m))
            b = [sum(r * p for r, p in zip(row, point)) + s for row, s in zip(rows, slack)]
            pred = Polytope(rows, b)
        a = draw(st.floats(0, 1e4))
        b_ = a + draw(st.floats(0, 1e4))
        if draw(st.booleans()):
            op = Always(a, b_)
        else:
            at = draw(st.none() | st.floats(a, b_))
            op = Eventually(a, b_, at)
        task_id = draw(st.none() | names)
        task_id = f"{task_id}{k}" if task_id else ""
        if draw(st.booleans()):
            task = Task(op, pred, agent=draw(st.sampled_from(agents)), id=task_id)
        else:
            edge = draw(st.sampled_from(pairs))
            task = Task(op, pred, edge=edge, id=task_id)
        task_list.append(task)
    return Scenario(
        name=draw(names), dim=n, agents=states, communication=tuple(comm), tasks=tuple(task_list),
        max_distance=draw(st.none() | positive), max_speed=draw(st.none() | positive),
        decomposition=draw(st.none() | st.just({"status": "optimal", "objective": 1.5})),
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(scenarios())
def test_loading_what_was_saved_gives_an_equal_scenario(tmp_path, scenario):
    path = _saved(tmp_path, scenario)
    again = load_scenario(path)
    assert again == scenario
    assert again.decomposition == scenario.decomposition
    assert [type(a) for a in again.agents] == [type(a) for a in scenario.agents]
    assert scenario_to_dict(again) == scenario_to_dict(scenario)
    # The file is plain YAML any reader can parse into the same data (agent types included).
    assert yaml.safe_load(path.read_text(encoding="utf-8"))["dim"] == scenario.dim


# ----------------------------------------------------------------- the plain form (issue 15)
def _both_readings(top: dict) -> tuple[object, object]:
    """What the plain reader and the models make of one document: None for the plain reader
    when it leaves the document to the models, else the scenario data (or the error) each
    reading builds."""
    from stldecomp import schema
    from stldecomp.schema_models import validate

    def built(read):
        try:
            spec, comm = read()
            return scenario_to_dict(Scenario(**schema._build(spec, "doc", comm)))
        except ScenarioError as exc:
            return ("error", str(exc))

    plain = schema._read_plain(dict(top))
    fast = None if plain is None else built(lambda: (plain, None))
    try:
        models = built(lambda: validate(dict(top), top))
    except ScenarioError as exc:
        models = ("refused by the models", str(exc))
    return fast, models


def _documents() -> list[dict]:
    root = Path(__file__).resolve().parent.parent
    files = sorted((root / "examples").glob("*.yaml")) + sorted((root / "tests" / "data").glob("*.yaml"))
    docs = [yaml.safe_load(f.read_text()) for f in files]
    from stldecomp.generate import generate_scenario

    docs += [scenario_to_dict(generate_scenario(6, dim=d, seed=1, cycles=True)) for d in (2, 3)]
    return docs


def test_the_plain_form_fields_are_fields_of_the_models() -> None:
    from stldecomp.schema import PLAIN_TASK, PLAIN_TOP
    from stldecomp.schema_models import ScenarioSpec, TaskSpec

    assert set(PLAIN_TOP) <= set(ScenarioSpec.model_fields)
    assert set(PLAIN_TASK) <= set(TaskSpec.model_fields)


def test_the_examples_are_read_alike_with_and_without_the_models() -> None:
    plain = 0
    for doc in _documents():
        fast, models = _both_readings(doc)
        if fast is not None:
            plain += 1
            assert fast == models
    assert plain >= 4  # the paper example, the generated ones and more take the plain path


_ODD_VALUES = st.sampled_from([None, True, False, 0, -1, 3, 2.5, 1e13, math.nan, math.inf, "",
                               "x", "1e3", [], [1], [1.0, "a"], [[1, 2]], {}, {"radius": 1},
                               {"center": [0, 0], "radius": 1}, (1, 2)])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_a_changed_document_is_read_by_the_plain_form_only_as_the_models_read_it(data) -> None:
    """Replace, drop or add one value anywhere: when the plain reader takes the document, the
    models accept it too and both build the same scenario (or refuse it with the same message)."""
    import copy

    docs = _documents()
    doc = copy.deepcopy(docs[data.draw(st.integers(0, len(docs) - 1))])
    node, key = doc, None
    for _ in range(data.draw(st.integers(0, 5))):  # walk down a random path
        keys = list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []
        if not keys:
            break
        key = data.draw(st.sampled_from(keys))
        if not isinstance(node[key], (dict, list)) or data.draw(st.booleans()):
            break
        node, key = node[key], None
    action = data.draw(st.sampled_from(["replace", "drop", "add"]))
    if isinstance(node, dict) and action == "add":
        node[data.draw(st.sampled_from(["extra", "radius", "id", "at", 7, "ball", "spec"]))] = data.draw(_ODD_VALUES)
    elif key is not None and action == "drop" and isinstance(node, dict):
        del node[key]
    elif key is not None:
        node[key] = data.draw(_ODD_VALUES)
    fast, models = _both_readings(doc)
    if fast is not None:
        assert fast == models


# ------------------------------------------------------------- reading YAML from its events
def _read_both_ways(text: str) -> tuple[object, object]:
    """(the one-pass reading or None when it leaves the text to yaml.load, yaml.load's result
    or ('error', message))."""
    from stldecomp import schema

    try:
        fast = repr(schema._load_events(text))
    except schema._NotPlain:
        fast = None
    try:
        slow = repr(yaml.load(text, Loader=schema._Loader))
    except yaml.YAMLError as exc:
        slow = ("error", str(exc))
    return fast, slow


def test_files_are_read_from_events_as_yaml_load_reads_them() -> None:
    root = Path(__file__).resolve().parent.parent
    from stldecomp.generate import generate_scenario

    texts = [f.read_text() for f in sorted((root / "examples").glob("*.yaml"))]
    texts += [dump_scenario(generate_scenario(8, dim=d, seed=2, cycles=True)) for d in (2, 3)]
    for text in texts:
        fast, slow = _read_both_ways(text)
        assert fast is not None and fast == slow


_TOKENS = ["1", "-2", "0x1F", "0o17", "0b11", "1_000", "1.5", "1e3", "-1E-3", "1.", ".5", ".inf",
           "-.inf", ".nan", "yes", "No", "true", "False", "on", "~", "null", "", "abc", "'q'",
           '"d\\u00e9"', '"\\ud800"', "2001-12-14", "<<", "=", "!!str 5", "!!int 3", "!x 1",
           "&a 1", "*a", "1:20", "x y", "'it''s'", "+12", "0", "-0.0", "12e", "!", "? a"]


def _yaml_texts() -> st.SearchStrategy[str]:
    scalar = st.sampled_from(_TOKENS)
    node = st.recursive(scalar, lambda inner: st.one_of(
        st.lists(inner, max_size=4).map(lambda xs: "[" + ", ".join(xs) + "]"),
        st.lists(st.tuples(scalar, inner), max_size=4).map(
            lambda kv: "{" + ", ".join(f"{k}: {v}" for k, v in kv) + "}")), max_leaves=12)
    block = st.lists(st.tuples(scalar, node), min_size=1, max_size=5).map(
        lambda kv: "".join(f"{k}: {v}\n" for k, v in kv))
    deep = st.integers(25, 40).map(lambda d: "a: " + "[" * d + "1" + "]" * d + "\n")
    return st.one_of(block, node, deep, st.just(""), st.just("--- 1\n--- 2\n"), st.just("# c\n"))


@settings(max_examples=300, deadline=None)
@given(_yaml_texts())
def test_a_document_read_from_events_reads_as_yaml_load_reads_it(text: str) -> None:
    """Whatever the one-pass reading accepts, yaml.load accepts and reads alike; what it does
    not accept (aliases, tags, timestamps, duplicates, depth, errors) yaml.load reads."""
    fast, slow = _read_both_ways(text)
    if fast is not None:
        assert fast == slow


# ------------------------------------------------------------- writing YAML as events
def test_a_scenario_is_written_from_events_as_yaml_dump_writes_it(monkeypatch) -> None:
    from stldecomp import decompose, schema
    from stldecomp.generate import generate_scenario

    root = Path(__file__).resolve().parent.parent
    scenarios = [load_scenario(f) for f in sorted((root / "examples").glob("*.yaml"))]
    result = decompose(generate_scenario(12, dim=2, seed=4, cycles=True))
    scenarios += [result.scenario, generate_scenario(9, dim=3, seed=5)]
    texts = [dump_scenario(s) for s in scenarios]
    for s in scenarios:
        data = scenario_to_dict(s)
        assert schema._dump_events(data) == schema._dump_yaml(data)
        # the rule of _styled applied during the walk writes what yaml.dump writes for a copy
        assert schema._dump_events(data, styled=True) == schema._dump_yaml(schema._styled(data))

    def refuse(data, styled=False):
        raise schema._NotPlain

    monkeypatch.setattr(schema, "_dump_events", refuse)  # dump_scenario through yaml.dump
    assert [dump_scenario(s) for s in scenarios] == texts


def _yaml_data() -> st.SearchStrategy[object]:
    from stldecomp import schema

    scalar = st.one_of(
        st.sampled_from(["", "1e3", "yes", "null", "~", "a: b", "- x", "'", '"', "\x85", "é",
                         "#c", "0x1F", "1_0", "  pad", "true", "1:20", "<<", "="]),
        st.text(max_size=6), st.integers(-10**20, 10**20), st.booleans(), st.none(),
        st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.0, 1e17, 1e-7]))
    keys = st.one_of(st.text(max_size=4), st.integers(-5, 5))
    return st.recursive(scalar, lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.lists(inner, max_size=4).map(schema._Flow),
        st.dictionaries(keys, inner, max_size=4),
        st.dictionaries(keys, inner, max_size=4).map(schema._FlowMap)), max_leaves=15)


@settings(max_examples=200, deadline=None)
@given(_yaml_data())
def test_any_data_is_written_from_events_as_yaml_dump_writes_it(data) -> None:
    from stldecomp import schema

    try:
        fast = schema._dump_events(data)
    except schema._NotPlain:
        return
    assert fast == schema._dump_yaml(data)


@settings(max_examples=200, deadline=None)
@given(_yaml_data())
def test_the_styled_walk_writes_what_yaml_dump_writes_for_the_styled_copy(data) -> None:
    from stldecomp import schema

    try:
        fast = schema._dump_events(data, styled=True)
    except schema._NotPlain:
        return
    assert fast == schema._dump_yaml(schema._styled(data))


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True))
def test_a_float_event_is_the_one_the_dumper_makes(value: float) -> None:
    import io

    import yaml

    from stldecomp import schema

    dumper = schema._Dumper(io.StringIO(), **schema._DUMP_OPTIONS)
    node = dumper.represent_data(value)
    fast = schema._scalar_event(dumper, value, float, {})
    assert (fast.tag, fast.value, fast.style) == (node.tag, node.value, node.style)
    assert fast.implicit == (node.tag == dumper.resolve(yaml.ScalarNode, node.value, (True, False)),
                             node.tag == dumper.resolve(yaml.ScalarNode, node.value, (False, True)))
    dumper.dispose()


def test_a_list_held_twice_is_left_to_yaml_dump() -> None:
    from stldecomp import schema

    shared = [1.0, 2.0]
    with pytest.raises(schema._NotPlain):
        schema._dump_events({"a": shared, "b": shared})
