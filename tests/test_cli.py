"""The command line: ``stldecomp check`` and the conventions every command follows."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import stldecomp
from stldecomp import cli

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_8_agents.yaml"

READY = """\
name: ready
dim: 2
agents: {1: [0, 0], 2: [1, 0], 3: [2, 0]}
communication: [[1, 2], [2, 3]]
tasks:
  - {id: near, edge: [1, 2], always: [0, 5], ball: {center: [1, 0], radius: 1}}
  - {id: back, edge: [3, 2], eventually: [0, 5], box: {center: [-1, 0], size: [1, 1]}}
  - {id: right, agent: 3, eventually: [2, 4], at: 3, halfspaces: {A: [[-1, 0]], b: [-5]}}
"""

CONTRADICTORY = READY + """\
  - {id: far, edge: [2, 1], always: [3, 8], ball: {center: [5, 0], radius: 1}}
"""


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_check_on_the_paper_example_exits_1_because_tasks_need_decomposition(capsys):
    code, out, err = run(capsys, "check", str(EXAMPLE))
    assert code == 1 and err == ""
    assert "needs_decomposition: task phi_58 on edge [5, 8]" in out
    assert "ready: no (findings: 6 needs_decomposition)" in out


def test_check_json_parses(capsys):
    code, out, _ = run(capsys, "check", str(EXAMPLE), "--json")
    assert code == 1
    data = json.loads(out)
    assert data["exit_code"] == 1 and data["ready"] is False
    assert len(data["tasks"]) == 15 and len(data["needs_decomposition"]) == 6


def test_a_ready_scenario_exits_0(tmp_path, capsys):
    path = tmp_path / "ready.yaml"
    path.write_text(READY)
    code, out, err = run(capsys, "check", str(path))
    assert code == 0 and err == ""
    assert "ready: yes" in out
    code, out, _ = run(capsys, "check", "--json", str(path))
    assert code == 0 and json.loads(out)["findings"] == []


def test_a_contradictory_gg_pair_is_reported(tmp_path, capsys):
    path = tmp_path / "contra.yaml"
    path.write_text(CONTRADICTORY)
    code, out, _ = run(capsys, "check", str(path))
    assert code == 1
    assert "conflict_type_1: tasks near (G[0,5]) and far (G[3,8]) both require" in out
    code, out, _ = run(capsys, "check", str(path), "--json")
    (finding,) = json.loads(out)["findings"]
    assert finding["kind"] == "conflict_type_1" and finding["tasks"] == ["near", "far"]


def test_invalid_input_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(READY.replace("radius: 1", "radius: -1"))
    code, out, err = run(capsys, "check", str(path))
    assert code == 2 and out == ""
    assert err == (
        f"error: {path}: tasks[0] (id near).ball.radius: expected a radius > 0, got -1.0\n"
    )


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"stldecomp {stldecomp.__version__}"


def test_usage_errors_exit_2(capsys):
    assert run(capsys, "check")[0] == 2
    assert run(capsys, "no-such-command")[0] == 2
    code, _, err = run(capsys)
    assert code == 2 and "check" in err


def test_a_usage_error_is_one_line_naming_the_command_and_the_option(capsys):
    code, out, err = run(capsys, "simulate", "examples/swap.yaml", "--out", "x", "--controller", "foo")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "usage:" not in err
    assert err.startswith("error: stldecomp simulate: argument --controller: invalid choice: 'foo'")
    assert err.rstrip().endswith("see 'stldecomp simulate --help'")
    code, _, err = run(capsys, "check")
    assert code == 2 and err.startswith("error: stldecomp check: the following arguments are required")


def test_simulate_without_tasks_asks_for_t_end_naming_the_file(capsys, tmp_path):
    path = tmp_path / "idle.yaml"
    path.write_text("dim: 2\nagents: {1: [0, 0], 2: [1, 0]}\ncommunication: [[1, 2]]\ntasks: []\n")
    code, out, err = run(capsys, "simulate", str(path), "--out", str(tmp_path / "run"))
    assert code == 2 and out == ""
    assert err == f"error: {path}: tasks: no task, so the horizon of ψ is 0: pass --t-end\n"
    assert not (tmp_path / "run").exists()


def test_help_lists_the_commands(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    for command in cli.COMMANDS:
        assert command.name in out


def test_commands_come_from_one_table():
    names = [c.name for c in cli.COMMANDS]
    assert "check" in names and len(names) == len(set(names))
    parser = cli.build_parser()
    assert parser.parse_args(["check", "x.yaml"]).scenario == "x.yaml"


def test_help_does_not_import_heavy_modules():
    code = (
        "import sys; from stldecomp import cli; cli.build_parser().format_help(); "
        "heavy = [m for m in ('cvxpy', 'matplotlib', 'scipy.optimize', 'clarabel', 'casadi') "
        "if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("flag", [[], ["--json"]])
def test_console_script_runs_without_traceback(tmp_path, flag):
    path = tmp_path / "bad.yaml"
    path.write_text("dim: [2\n")
    done = subprocess.run(
        [sys.executable, "-m", "stldecomp.cli", "check", str(path), *flag],
        check=False, capture_output=True, text=True,
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith("error: ") and "Traceback" not in done.stderr
