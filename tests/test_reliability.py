"""Regression tests for hostile and extreme input (issue 13; guarantees in docs/reliability.md).

Every input class of the issue has a test here with its documented outcome: one ``error:``
line and exit code 2 for invalid input, no traceback, no hang, no output file on failure.
The complexity of ``check`` and ``verify`` is tested by counting work, never by timing
(the timing is in ``benchmarks/reliability.py``).
"""

from __future__ import annotations

import itertools
import os
import stat

import numpy as np
import pytest
from benchmarks.reliability import many_tasks

from stldecomp import Always, Ball, Box, Polytope, Scenario, ScenarioError, Task, cli
from stldecomp import conflicts as conflicts_module
from stldecomp import plan as satisfiability_module  # the plan program (issue 10)
from stldecomp.check import check
from stldecomp.errors import quote
from stldecomp.files import MANIFEST, atomic_write_text, gc_paused, read_text
from stldecomp.schema import MAX_ALIAS_EXPANSION, MAX_DEPTH
from stldecomp.verification import verify


def run(capsys, *argv):
    """``stldecomp argv`` in-process: (exit code, stdout, stderr)."""
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_clean_error(code, err, *needles, exit_code=2):
    assert code == exit_code
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


BASE = "dim: 2\nagents: {1: [0, 0], 2: [1, 0]}\ncommunication: [[1, 2]]\n"


# ------------------------------------------------------------------ bounded work on reading
def test_an_alias_bomb_is_refused_quickly_with_a_short_message(tmp_path, capsys):
    levels = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for k in range(1, 8):  # 10^8 values once expanded
        levels.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]")
    for field in ("name: *a7", "agents: {1: *a7}", "tasks: [{edge: *a7}]"):
        path = write(tmp_path, "bomb.yaml", "x:\n" + "\n".join("  " + line for line in levels)
                     + "\n" + BASE.replace("agents: {1: [0, 0], 2: [1, 0]}\n", "")
                     + ("agents: {1: [0, 0]}\n" if "agents" not in field else "") + field + "\n")
        code, _, err = run(capsys, "check", path)
        assert_clean_error(code, err, "aliases expand")
        assert len(err) < 300


def test_a_moderate_alias_is_still_read_and_its_message_is_short(tmp_path, capsys):
    text = ("x: &big [" + ", ".join(["1"] * 1000) + "]\n" + BASE + "name: *big\n")
    code, _, err = run(capsys, "check", write(tmp_path, "s.yaml", text))
    assert_clean_error(code, err, "name", "expected a non-empty string")
    assert len(err) < 250


def test_deep_nesting_is_refused_without_recursion_error(tmp_path, capsys):
    for depth in (MAX_DEPTH + 1, 1000, 100_000):
        code, _, err = run(capsys, "check", write(tmp_path, "deep.yaml",
                                                  "name: " + "[" * depth + "]" * depth + "\n"))
        assert_clean_error(code, err, "nested deeper")


def test_aliases_that_nest_deeper_than_the_limit_are_refused(tmp_path, capsys):
    lines = ["a0: &a0 [[[[[[[[1]]]]]]]]"]
    for k in range(1, 6):
        lines.append(f"a{k}: &a{k} [[[[[[[[*a{k - 1}]]]]]]]]")
    code, _, err = run(capsys, "check", write(tmp_path, "s.yaml", "\n".join(lines) + "\n" + BASE))
    assert_clean_error(code, err, "deeper than")


def test_a_recursive_alias_is_refused(tmp_path, capsys):
    code, _, err = run(capsys, "check", write(tmp_path, "s.yaml", "x: &a [*a]\n" + BASE))
    assert_clean_error(code, err, "recursive")


def test_reading_holds_the_garbage_collector_and_restores_it_also_after_an_error(tmp_path, capsys):
    import gc

    assert gc.isenabled()
    with pytest.raises(RuntimeError), gc_paused():
        assert not gc.isenabled()
        raise RuntimeError
    assert gc.isenabled()
    gc.disable()
    try:
        with gc_paused():
            pass
        assert not gc.isenabled()  # a caller's own choice is kept
    finally:
        gc.enable()
    code, _, err = run(capsys, "check", write(tmp_path, "s.yaml", "x: &a [*a]\n" + BASE))
    assert code == 2 and "recursive" in err and gc.isenabled()


def test_the_limits_are_documented_constants():
    assert MAX_DEPTH >= 8 and MAX_ALIAS_EXPANSION >= 100_000


def test_a_fifo_is_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    code, _, err = run(capsys, "check", str(fifo))
    assert_clean_error(code, err, "not a regular file")


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/null", "/dev/urandom"])
def test_a_device_is_refused(device, capsys):
    if not os.path.exists(device):
        pytest.skip(f"{device} does not exist on this system")
    code, _, err = run(capsys, "check", device)
    assert_clean_error(code, err, "not a regular file")


def test_read_text_refuses_files_beyond_the_limit(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("x" * 2000)
    with pytest.raises(ScenarioError, match="larger than the limit"):
        read_text(path, limit=1000)
    assert stat.S_ISREG(path.stat().st_mode)


def test_a_lone_surrogate_in_a_string_is_refused(tmp_path, capsys):
    code, _, err = run(capsys, "check", write(tmp_path, "s.yaml", 'name: "\\ud800"\n' + BASE))
    assert_clean_error(code, err, "surrogate")


def test_odd_unicode_in_names_never_crashes_the_output(tmp_path, capsys):
    text = 'name: "r\\u00f6b\\u2028\\U0001F916 \\x85"\n' + BASE.replace("1: [0, 0]", '"\\u202e": [0, 0]') \
        .replace("[[1, 2]]", '[["\\u202e", 2]]')
    code, _out, err = run(capsys, "check", write(tmp_path, "s.yaml", text))
    assert code == 0 and not err


def test_a_surrogate_from_the_api_is_refused_when_saving(tmp_path):
    s = Scenario("\ud800", 1, {1: (0.0,)})
    with pytest.raises(ScenarioError, match="not valid Unicode"):
        s.save(tmp_path / "s.yaml")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["1e308", "18446744073709551616", "-1e300", "1e13"])
def test_numbers_beyond_the_magnitude_limit_are_refused(tmp_path, capsys, value):
    text = BASE + f"tasks: [{{edge: [1, 2], always: [0, 1], ball: {{center: [{value}, 0], radius: 1}}}}]\n"
    code, _, err = run(capsys, "check", write(tmp_path, "s.yaml", text))
    assert_clean_error(code, err, "tasks[0].ball.center[0]", "magnitude")


def test_max_distance_1e308_is_a_clear_error(tmp_path, capsys):
    code, _, err = run(capsys, "check", write(tmp_path, "s.yaml", BASE + "max_distance: 1e308\n"))
    assert_clean_error(code, err, "max_distance", "magnitude")


def test_an_integer_with_thousands_of_digits_is_refused(tmp_path, capsys):
    code, _, err = run(capsys, "check", write(tmp_path, "s.yaml", BASE + "max_speed: 1" + "0" * 5000 + "\n"))
    assert_clean_error(code, err, "too many digits")
    assert len(err) < 200


def test_quote_is_bounded_whatever_the_value():
    assert len(quote(list(range(10**6)))) < 80
    assert len(quote({"k" * 1000: [[1] * 1000] * 1000})) < 80
    assert "digits" in quote(10**10000)
    nested: list = []
    nested.append(nested)
    assert quote(nested).endswith("...")


def test_long_ids_are_shortened_in_error_places(tmp_path, capsys):
    text = BASE + f"tasks: [{{id: {'x' * 5000}, edge: [1, 2], always: [0, 1], ball: {{center: [0, 0], radius: -1}}}}]\n"
    code, _, err = run(capsys, "check", write(tmp_path, "s.yaml", text))
    assert_clean_error(code, err, "radius")
    assert len(err) < 300


# ------------------------------------------------------------- check and verify near-linear
def count_calls(monkeypatch, module, name):
    calls = [0]
    original = getattr(module, name)

    def counted(*args, **kwargs):
        calls[0] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(module, name, counted)
    return calls


@pytest.mark.parametrize("count", [60, 240])
def test_check_examines_no_pair_of_sets_that_share_the_central_point(monkeypatch, count):
    pairs = count_calls(monkeypatch, conflicts_module, "intersection_depth")
    points = count_calls(monkeypatch, satisfiability_module, "add_point_in")
    report = check(many_tasks(count))
    assert report.ready
    assert pairs[0] == 0  # all-pairs would be count (count - 1) / 2
    assert points[0] == count  # one membership constraint per task, not per (instant, task)


def test_check_still_finds_a_pair_conflict_among_many_tasks(monkeypatch):
    s = many_tasks(120)
    odd = Task(Always(0, 20), Ball((-5.0, 0.0), 0.5), edge=(1, 2), id="odd")
    s = s.with_tasks((*s.tasks, odd))
    pairs = count_calls(monkeypatch, conflicts_module, "intersection_depth")
    report = check(s)
    assert any("odd" in f.tasks for f in report.conflicts)
    assert pairs[0] <= 2 * len(s.tasks)  # only the pairs with a set off the central point: linear


def test_verify_is_linear_in_kept_tasks(monkeypatch):
    s = many_tasks(240)
    pairs = count_calls(monkeypatch, conflicts_module, "intersection_depth")
    points = count_calls(monkeypatch, satisfiability_module, "add_point_in")
    assert verify(s, s).ok
    assert pairs[0] == 0 and points[0] == len(s.tasks)


# -------------------------------------------------------------------------------- generate
def test_generate_refuses_sizes_beyond_memory(tmp_path, capsys):
    out = tmp_path / "g.yaml"
    for argv in (["--agents", "100000000"], ["--agents", "10", "--tasks", "1000000000"]):
        code, _, err = run(capsys, "generate", *argv, "-o", str(out))
        assert_clean_error(code, err, "GiB")
    assert not out.exists()


def test_check_fits_in_memory_compares_with_the_available_memory():
    from stldecomp.generate import check_fits_in_memory

    check_fits_in_memory(1000, 2000, available=2**34)
    with pytest.raises(ValueError, match="GiB"):
        check_fits_in_memory(1000, 2000, available=2**20)


# ------------------------------------------------------------------------- exact verification
LINE4 = {"name": "line4", "dim": 2, "agents": {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0), 4: (3.0, 0.0)},
             "communication": ((1, 2), (2, 3), (3, 4))}


def _chain(parent, centers, size, path=(1, 2, 3, 4), interval=(0.0, 5.0)):
    return tuple(Task(Always(*interval), Box((x, 0.0), (size, size)), edge=(r, s),
                      id=f"{parent}/{r}-{s}", parent=parent, path=path)
                 for x, (r, s) in zip(centers, itertools.pairwise(path)))


def test_cancelling_centres_cannot_make_a_false_accept():
    # Float sums of 1e17, 10.3 and -1e17 give 16 (inside the ball around 16); the exact sum
    # is 10.3 + (1e17 rounded) - 1e17 = 10.3, which lies 4.7 - 1 outside it.
    task = Task(Always(0, 5), Ball((16.0, 0.0), 1.0), edge=(1, 4), id="far")
    original = Scenario(**LINE4, tasks=(task,))
    decomposed = Scenario(**LINE4, tasks=_chain("far", (1e17, 10.3, -1e17), 1e-3))
    assert float(np.sum([1e17, 10.3, -1e17])) == 16.0  # the float evaluation would accept
    verdict = verify(original, decomposed, conflicts=False)
    assert not verdict.ok
    assert any("exact arithmetic" in r for r in verdict.reasons)


def test_an_exact_fit_at_large_magnitude_is_accepted():
    # Σ centres = 10.3 exactly representable after cancellation of 2**60: the box sum is
    # H((2**60 + 10.25) - 2**60, ...) = H(10.25, 3e-3) inside the box around 10.25.
    task = Task(Always(0, 5), Box((10.25, 0.0), (1.0, 1.0)), edge=(1, 4), id="far")
    original = Scenario(**LINE4, tasks=(task,))
    decomposed = Scenario(**LINE4, tasks=_chain("far", (2.0**60, 10.25, -(2.0**60)), 1e-3))
    assert verify(original, decomposed, conflicts=False).ok


def test_exact_membership_of_points_and_boxes_decides_borderline_cases():
    from stldecomp.exact import box_sum_in_set, points_in_set

    square = Polytope([[1, 0], [-1, 0], [0, 1], [0, -1]], [1, 1, 1, 1])
    # 0.1 + 0.2 > 0.3 exactly as floats: a box from 0.1 + 0.2 - 0.3 to the face at 1.
    assert box_sum_in_set(square, np.array([[0.5, 0.0], [0.0, 0.0]]), np.array([[1.0, 1.0], [0.0, 0.0]]))
    assert not box_sum_in_set(square, np.array([[0.5, 0.0], [1e-16, 0.0]]),
                              np.array([[1.0, 1.0], [0.0, 0.0]]))
    assert points_in_set(Ball((0.0, 0.0), 5.0), np.array([[3.0, 4.0]]), None)
    assert not points_in_set(Ball((0.0, 0.0), 5.0), np.array([[3.0, 4.0 + 2**-50]]), None)
    assert points_in_set(Box((0.0, 0.0), (2.0, 2.0)), np.array([[1e17 + 1.0, 0.0]]), np.array([[1e17, 0.0]]))


def test_verify_checks_the_path_field_of_every_sub_task():
    task = Task(Always(0, 5), Ball((3.0, 0.0), 1.0), edge=(1, 4), id="far")
    original = Scenario(**LINE4, tasks=(task,))
    good = _chain("far", (1.0, 1.0, 1.0), 0.2)
    assert verify(original, Scenario(**LINE4, tasks=good), conflicts=False).ok
    from dataclasses import replace

    wrong = (replace(good[0], path=(1, 2)), *good[1:])
    verdict = verify(original, Scenario(**LINE4, tasks=wrong), conflicts=False)
    assert not verdict.ok and any("gives the path" in r for r in verdict.reasons)


def test_a_kept_task_written_on_the_mirrored_edge_is_the_same_task():
    task = Task(Always(0, 5), Ball((1.0, 0.0), 0.5), edge=(1, 2), id="near")
    original = Scenario(**LINE4, tasks=(task,))
    mirrored = Scenario(**LINE4, tasks=(task.reversed(),))
    assert mirrored.tasks[0].edge == (2, 1)
    assert verify(original, mirrored).ok


# ------------------------------------------------------------------------------ sub-task ids
def test_sub_task_ids_cannot_collide_whatever_the_agent_names():
    from stldecomp import decompose

    s = Scenario("ids", 2, {"a-b": (0, 0), "a": (1, 0), "b-a": (2, 0), "b": (3, 0)},
                 (("a-b", "a"), ("a", "b-a"), ("b-a", "b")),
                 (Task(Always(0, 5), Ball((3.0, 0.0), 1.0), edge=("a-b", "b"), id="far"),))
    d = decompose(s)
    ids = [t.id for t in d.subtasks]
    assert ids == ["far/a%2Db-a", "far/a-b%2Da", "far/b%2Da-b"]
    assert len(set(ids)) == 3


def test_a_user_id_equal_to_a_generated_one_keeps_its_task():
    from stldecomp import decompose

    s = Scenario(**LINE4, tasks=(Task(Always(0, 5), Ball((3.0, 0.0), 1.0), edge=(1, 4), id="far"),
                                 Task(Always(0, 5), Ball((1.0, 0.0), 0.5), edge=(1, 2), id="far/1-2")))
    d = decompose(s)
    ids = [t.id for t in d.scenario.tasks]
    assert "far/1-2" in ids and "far/1-2~2" in ids
    assert d.scenario.task("far/1-2").parent is None  # the user's task, kept


def test_agent_labels_are_injective():
    from stldecomp.decomposition.problem import agent_label

    names = [1, "1", -1, "-1", "a-b", "a%2Db", "a/b", "a~2", "'1'", "%27", 0, "0"]
    labels = [agent_label(a) for a in names]
    assert len(set(labels)) == len(names)
    assert all("-" not in x and "/" not in x and "~" not in x for x in labels)


# ------------------------------------------------------------------------------ safe outputs
def test_decompose_refuses_to_overwrite_its_input_unless_forced(tmp_path, capsys, paper_file):
    before = paper_file.read_text()
    code, _, err = run(capsys, "decompose", str(paper_file), "-o", str(paper_file))
    assert_clean_error(code, err, "overwrite the input", "--force")
    link = tmp_path / "link.yaml"
    link.symlink_to(paper_file)
    code, _, err = run(capsys, "decompose", str(paper_file), "-o", str(link))
    assert_clean_error(code, err, "overwrite the input")
    assert paper_file.read_text() == before
    code, _, _ = run(capsys, "decompose", str(paper_file), "-o", str(paper_file), "--force", "--quiet")
    assert code == 0 and "decomposition:" in paper_file.read_text()


def test_an_empty_output_name_is_refused(tmp_path, capsys, paper_file):
    code, _, err = run(capsys, "decompose", str(paper_file), "-o", "")
    assert_clean_error(code, err, "empty output")
    code, _, err = run(capsys, "generate", "--agents", "3", "-o", "")
    assert_clean_error(code, err, "empty output")


def test_writing_through_a_symlink_replaces_its_target_and_keeps_the_link(tmp_path):
    target = tmp_path / "real.txt"
    target.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    atomic_write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.txt", "real.txt"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")

    def fail(tmp):
        with open(tmp, "w") as handle:
            handle.write("partial")
        raise RuntimeError("disk on fire")

    from stldecomp.files import atomic_write

    with pytest.raises(RuntimeError):
        atomic_write(target, fail)
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_simulate_refuses_a_file_or_a_foreign_directory(tmp_path, capsys, paper_file):
    existing = tmp_path / "file.txt"
    existing.write_text("x")
    code, _, err = run(capsys, "simulate", str(paper_file), "--out", str(existing), "--t-end", "1")
    assert_clean_error(code, err, "not a directory")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    code, _, err = run(capsys, "simulate", str(paper_file), "--out", str(foreign), "--t-end", "1")
    assert_clean_error(code, err, "not empty")
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]


def test_simulate_replaces_only_the_files_of_its_previous_run(tmp_path, capsys, paper_file):
    out = tmp_path / "run"
    code, _, _ = run(capsys, "simulate", str(paper_file), "--out", str(out), "--t-end", "1",
                     "--dt", "0.1", "--quiet", "--animate")
    assert code in (0, 1)
    assert (out / "animation.gif").exists() and (out / MANIFEST).exists()
    (out / "mine.txt").write_text("a user's file")  # not listed in the manifest: kept
    code, _, _ = run(capsys, "simulate", str(paper_file), "--out", str(out), "--t-end", "1",
                     "--dt", "0.1", "--quiet")
    assert code in (0, 1)
    names = {p.name for p in out.iterdir()}
    assert "animation.gif" not in names  # the previous run's, not written again: removed
    assert {"trajectory.csv", "metrics.json", "mine.txt", MANIFEST} <= names


def test_simulate_refuses_when_an_output_name_is_a_directory(tmp_path, capsys, paper_file):
    out = tmp_path / "run"
    out.mkdir()
    (out / MANIFEST).write_text('{"files": ["trajectory.csv"]}')
    (out / "trajectory.csv").mkdir()
    code, _, err = run(capsys, "simulate", str(paper_file), "--out", str(out), "--t-end", "1",
                       "--dt", "0.1", "--quiet")
    assert_clean_error(code, err, "trajectory.csv")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "trajectory.csv"]


@pytest.fixture
def paper_file(tmp_path):
    from pathlib import Path

    source = Path(__file__).resolve().parents[1] / "examples" / "paper_8_agents.yaml"
    path = tmp_path / "paper.yaml"
    path.write_text(source.read_text())
    return path


def test_simulate_a_scenario_without_tasks(tmp_path, capsys):
    # found by tests/fuzz: the robustness figure had no panel to put the time axis on
    path = write(tmp_path, "s.yaml", BASE)
    code, _, err = run(capsys, "simulate", path, "--out", str(tmp_path / "run"), "--t-end", "0.4",
                       "--dt", "0.2", "--quiet")
    assert code in (0, 1) and "error" not in err
    assert (tmp_path / "run" / "robustness.png").exists()


def test_the_disconnected_graph_error_names_the_file(tmp_path, capsys):
    text = ("dim: 2\nagents: {1: [0, 0], 2: [1, 0], 3: [5, 0]}\ncommunication: [[1, 2]]\n"
            "tasks:\n  - {edge: [1, 3], always: [0, 5], ball: {center: [4, 0], radius: 1}}\n")
    path = write(tmp_path, "disc.yaml", text)
    out = tmp_path / "out.yaml"
    code, _, err = run(capsys, "decompose", path, "-o", str(out))
    assert_clean_error(code, err, "disc.yaml", "no path")
    assert not out.exists()
    code, _, err = run(capsys, "simulate", path, "--out", str(tmp_path / "run"), "--t-end", "1")
    assert_clean_error(code, err, "disc.yaml", "no path")
    assert not (tmp_path / "run").exists()


def test_points_in_sets_agrees_with_one_by_one_on_borderline_points():
    from stldecomp.exact import points_in_set, points_in_sets

    square = Polytope([[1, 0], [-1, 0], [0, 1], [0, -1]], [1, 1, 1, 1])
    ball, box = Ball((0.0, 0.0), 5.0), Box((0.0, 0.0), (2.0, 2.0))
    inside = [(ball, np.array([[3.0, 4.0]]), None), (box, np.array([[1e17 + 1.0, 0.0]]), np.array([[1e17, 0.0]])),
              (square, np.array([[1.0, 1.0], [0.5, 0.0]]), None)]
    assert points_in_sets(inside) and all(points_in_set(*item) for item in inside)
    for bad in [(ball, np.array([[3.0, 4.0 + 2**-50]]), None), (square, np.array([[1.0, 1.0 + 2**-52]]), None),
                (box, np.array([[1e17 + 16.0, 0.0]]), np.array([[1e17, 0.0]]))]:
        assert not points_in_sets([*inside, bad]) and not points_in_set(*bad)
