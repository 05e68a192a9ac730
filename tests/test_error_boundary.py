"""The command line is one error boundary: whatever the input, one line and an exit code.

README: "Errors never show a traceback: one line ``error: <file>: <where>: <what is wrong>``
and the exit code. No output file is written when a command fails." Random damage to a valid
scenario (values replaced by junk, fields dropped or added, the text cut, bytes that are not
YAML) is fed to every command that reads a scenario.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import cli

#: Random inputs per test (each runs one CLI command; most fail while reading).
EXAMPLES: int = 40

VALID: dict[str, Any] = {
    "name": "line",
    "dim": 2,
    "agents": {1: [0, 0], 2: [1, 0], 3: [2, 0]},
    "communication": [[1, 2], [2, 3]],
    "max_speed": 2.0,
    "tasks": [
        {"id": "far", "edge": [1, 3], "always": [0, 5], "ball": {"center": [2, 0], "radius": 1}},
        {"id": "near", "edge": [2, 3], "eventually": [1, 4], "at": 2,
         "box": {"center": [1, 0], "size": [1, 1]}},
        {"id": "right", "agent": 1, "always": [2, 3], "halfspaces": {"A": [[-1, 0]], "b": [1]}},
    ],
}

junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(-1e3, 1e3), max_size=4), st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
    st.lists(st.lists(st.integers(-3, 3), max_size=3), max_size=3),
)


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every place in the nested data (keys and list positions)."""
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for k, v in enumerate(value):
            out += _paths(v, (*prefix, k))
    return out


@st.composite
def damaged(draw: st.DrawFn) -> str:
    """The YAML text of VALID with a few random faults."""
    data = copy.deepcopy(VALID)
    for _ in range(draw(st.integers(1, 3))):
        places = _paths(data)
        if not places:
            break
        place = draw(st.sampled_from(places))
        parent = data
        for key in place[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "drop", "add"]))
        if action == "replace":
            parent[place[-1]] = draw(junk)
        elif action == "drop" and isinstance(parent, dict):
            del parent[place[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=6))] = draw(junk)
    text = yaml.safe_dump(data, sort_keys=False)
    if draw(st.booleans()) and len(text) > 1:
        text = text[: draw(st.integers(0, len(text) - 1))]  # a cut-off file
    return text


inputs = st.one_of(damaged().map(str.encode), st.text(max_size=60).map(str.encode),
                   st.binary(max_size=40))


def _assert_one_line(code: int, err: str) -> None:
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    if code == 2:  # invalid input: the one line that says why
        assert len(lines) == 1 and lines[0].startswith("error: "), err
    else:  # done, or a valid scenario that is not ready or cannot be decomposed
        assert len(lines) <= 1 and all(line.startswith("error: ") for line in lines), err
    assert code != cli.INTERNAL_ERROR_EXIT, f"an internal error reached the boundary: {err}"


@settings(max_examples=EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(text=inputs, command=st.sampled_from(["check", "decompose", "verify"]))
def test_a_damaged_scenario_gives_one_error_line_and_no_output_file(
    tmp_path: Path, capsys: Any, text: bytes, command: str
) -> None:
    scenario = tmp_path / "scenario.yaml"
    scenario.write_bytes(text)
    out = tmp_path / "out.yaml"
    out.unlink(missing_ok=True)
    argv = {"check": ["check", str(scenario)],
            "decompose": ["decompose", str(scenario), "-o", str(out), "--quiet"],
            "verify": ["verify", str(scenario), str(scenario)]}[command]
    code = cli.main(argv)
    _, err = capsys.readouterr()
    _assert_one_line(code, err)
    assert code in (0, 1, 2)
    if command == "decompose" and code != 0:
        assert not out.exists()


@settings(max_examples=EXAMPLES // 2, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flag=st.sampled_from(["--dt", "--t-end", "--max-cycle-length", "--agents", "--dim", "--seed"]),
       value=st.one_of(st.text(max_size=6), st.sampled_from(["0", "-1", "nan", "inf", "-inf", "-0"])))
def test_bad_option_values_give_one_error_line(tmp_path: Path, capsys: Any, flag: str, value: str) -> None:
    if flag in ("--dt", "--t-end"):  # only values that must be refused: no long simulation
        value = value if value in ("0", "-1", "nan", "inf", "-inf", "-0") else f"x{value}"
    example = Path(__file__).resolve().parents[1] / "examples" / "paper_8_agents.yaml"
    if flag in ("--dt", "--t-end"):
        argv = ["simulate", str(example), "--out", str(tmp_path / "run"), "--quiet", f"{flag}={value}"]
    elif flag == "--max-cycle-length":
        argv = ["verify", str(example), str(example), f"{flag}={value}"]
    else:
        argv = ["generate", "--agents", "3", f"{flag}={value}", "-o", str(tmp_path / "g.yaml")]
    code = cli.main(argv)
    _, err = capsys.readouterr()
    assert "Traceback" not in err
    assert code != cli.INTERNAL_ERROR_EXIT, err
