"""Fuzzing the command line in-process (issue 13): mutated scenario files and tampered ψ̄.

Every command (``check``, ``decompose``, ``verify``, ``simulate`` with a tiny horizon,
``generate``) is run through :func:`stldecomp.cli.main` on inputs that hypothesis derives
from valid files by mutation. The properties (docs/reliability.md):

* the exit code is 0, 1 or 2 (never the internal-error code 3, never an exception);
* stderr never holds a traceback; a failure is one ``error:`` line;
* a failed command leaves no output file or directory behind;
* for tampered decompositions: whenever an independent exact check (rational arithmetic
  over all 2^n vertices of the summed box, written here apart from the library) finds a
  chain unsound, ``verify`` rejects.

The examples are few in the suite (about a minute in all); ``python -m tests.fuzz
--minutes 10`` runs the same properties with many more (the ``fuzz-long`` profile).
"""

from __future__ import annotations

import copy
import itertools
import math
import os
from fractions import Fraction
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

settings.register_profile(
    "fuzz-ci", deadline=None, derandomize=True, database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.register_profile(
    "fuzz-long", deadline=None, max_examples=500, database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
#: The profile: ``fuzz-ci`` in the suite; ``python -m tests.fuzz`` sets ``fuzz-long``.
PROFILE = os.environ.get("STLDECOMP_FUZZ_PROFILE", "fuzz-ci")


def _examples(n: int) -> int:
    """``n`` examples in the suite; the long profile's count under ``python -m tests.fuzz``."""
    return n if PROFILE == "fuzz-ci" else settings.get_profile(PROFILE).max_examples


def fuzz(n: int):  # type: ignore[no-untyped-def]
    return settings(settings.get_profile(PROFILE), max_examples=_examples(n))


LINE = {
    "name": "line", "dim": 2, "max_speed": 2.0,
    "agents": {1: [0.0, 0.0], 2: [1.0, 0.0], 3: [2.0, 0.0], 4: [3.0, 0.0]},
    "communication": [[1, 2], [2, 3], [3, 4]],
    "tasks": [
        {"id": "far", "edge": [1, 4], "always": [2.0, 5.0], "ball": {"center": [3.0, 0.0], "radius": 1.0}},
        {"id": "box", "edge": [1, 3], "eventually": [1.0, 4.0], "box": {"center": [2.0, 0.5], "size": [1.0, 1.0]}},
        {"agent": 2, "always": [0.0, 6.0],
         "halfspaces": {"A": [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], "b": [3.0, 1.0, 2.0, 2.0]}},
    ],
}

HOSTILE = st.sampled_from([
    None, True, 0, -1, 1, 2**64, 10**400, 1e308, -1e308, 1e-308, 5e-324, -0.0, float("nan"),
    float("inf"), 1e12, 1e13, "", "x", "a-b", "far/1-2", "\u202e", "1", [], {}, [1], [[1, 2]],
    [0.0, 0.0], [1.0, 2.0, 3.0], {"center": [0, 0], "radius": 1}, "x" * 300, list(range(50)),
])


def _paths(data, prefix=()):  # type: ignore[no-untyped-def]
    """Every place (a tuple of keys and indices) in nested plain data."""
    yield prefix
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(data, list):
        for k, v in enumerate(data):
            yield from _paths(v, (*prefix, k))


def _set(data, path, value):  # type: ignore[no-untyped-def]
    if not path:
        return value
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


@st.composite
def mutated_text(draw, base=LINE):  # type: ignore[no-untyped-def]
    """A scenario file: a valid one with a few places replaced, removed or duplicated, then
    possibly mangled as text (lines dropped or repeated, a prefix cut, aliases added)."""
    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        places = list(_paths(data))
        place = draw(st.sampled_from(places))
        action = draw(st.sampled_from(["replace", "delete", "duplicate", "scale"]))
        parent = data
        for key in place[:-1]:
            parent = parent[key]
        if action == "replace" or not place:
            data = _set(data, place, copy.deepcopy(draw(HOSTILE)))
        elif action == "delete":
            del parent[place[-1]]
        elif action == "duplicate" and isinstance(parent, list):
            parent.append(copy.deepcopy(parent[place[-1]]))
        elif action == "scale" and isinstance(parent[place[-1]], (int, float)) \
                and not isinstance(parent[place[-1]], bool):
            factor = draw(st.sampled_from([1e-12, -1, 1e6, 1e15]))
            try:
                parent[place[-1]] = parent[place[-1]] * factor
            except OverflowError:  # an integer of hundreds of digits times a float
                parent[place[-1]] = -parent[place[-1]]
    try:
        text = yaml.safe_dump(data, allow_unicode=True, sort_keys=False)
    except (yaml.YAMLError, OverflowError, ValueError):
        text = "name: [unfinished\n"
    mangle = draw(st.sampled_from(["none", "none", "cut", "drop_line", "repeat_line", "alias", "tab"]))
    lines = text.splitlines()
    if mangle == "cut":
        text = text[: draw(st.integers(0, len(text)))]
    elif mangle == "drop_line" and lines:
        del lines[draw(st.integers(0, len(lines) - 1))]
        text = "\n".join(lines)
    elif mangle == "repeat_line" and lines:
        k = draw(st.integers(0, len(lines) - 1))
        lines.insert(k, lines[k])
        text = "\n".join(lines)
    elif mangle == "alias":
        text = "x: &x [" + ", ".join(["1"] * 20) + "]\n" + text.replace("name: line", "name: *x")
    elif mangle == "tab":
        text = text.replace("  ", "\t", 1)
    return text


def _no_traceback(code: int, err: str) -> None:
    assert code in (0, 1, 2), err
    assert "Traceback" not in err and "internal error" not in err, err
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("warning")]
    if code == 2 and not any(line.startswith("usage:") for line in lines):
        # invalid input: exactly one error line (argparse's usage errors print the usage first;
        # exit 1 may be a report without error)
        assert len(lines) == 1 and lines[0].startswith("error: "), err


def _main(capsys, *argv) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@fuzz(60)
@given(text=mutated_text())
def test_check_on_mutated_files_exits_cleanly(tmp_path, capsys, text):
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    code, _, err = _main(capsys, "check", path)
    _no_traceback(code, err)


@fuzz(12)
@given(text=mutated_text())
def test_decompose_on_mutated_files_exits_cleanly_and_writes_nothing_on_failure(tmp_path, capsys, text):
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out" / "psi_bar.yaml"
    out.parent.mkdir(exist_ok=True)
    if out.exists():
        out.unlink()
    code, _, err = _main(capsys, "decompose", path, "-o", out, "--quiet")
    _no_traceback(code, err)
    assert out.exists() == (code == 0)
    assert [p.name for p in out.parent.iterdir()] == (["psi_bar.yaml"] if code == 0 else [])


@fuzz(4)
@given(text=mutated_text())
def test_simulate_on_mutated_files_exits_cleanly_and_leaves_no_directory_on_failure(tmp_path, capsys, text):
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / f"run-{abs(hash(text))}"
    code, _, err = _main(capsys, "simulate", path, "--out", out, "--t-end", "0.4", "--dt", "0.2", "--quiet")
    _no_traceback(code, err)
    if code == 2:
        assert not out.exists()


@fuzz(12)
@given(agents=st.sampled_from([-5, 0, 1, 2, 3, 7, 10**12]),
       tasks=st.sampled_from([None, -1, 0, 1, 5, 10**12]),
       dim=st.sampled_from(["2", "3", "4"]), seed=st.integers(-3, 3))
def test_generate_exits_cleanly(tmp_path, capsys, agents, tasks, dim, seed):
    out = tmp_path / f"g-{agents}-{tasks}-{dim}-{seed}.yaml"
    argv = ["generate", "--agents", agents, "--dim", dim, "--seed", seed, "-o", out]
    if tasks is not None:
        argv += ["--tasks", tasks]
    code, _, err = _main(capsys, *argv)
    _no_traceback(code, err)
    assert out.exists() == (code == 0)


# ---------------------------------------------------------------------- tampered decompositions
@pytest.fixture(scope="module")
def decomposed_line(tmp_path_factory):
    """The line scenario and its decomposition ψ̄, as plain data."""
    from stldecomp import decompose
    from stldecomp.scenario import load_scenario
    from stldecomp.schema import dump_scenario

    path = tmp_path_factory.mktemp("line") / "line.yaml"
    path.write_text(yaml.safe_dump(LINE))
    result = decompose(load_scenario(path), conflicts="none")
    return copy.deepcopy(LINE), yaml.safe_load(dump_scenario(result.scenario))


def _exact_vertex_check(original: dict, decomposed: dict) -> bool:
    """Independently: is every chain's summed box inside its set? (Fractions, all 2^n vertices.)

    Only chains that otherwise form the parent's path (edges, in order from i to j) are
    judged; a malformed chain is for verify's other checks. Returns False if some judged
    chain is unsound.
    """
    tasks = {t.get("id"): t for t in original["tasks"]}
    chains: dict[str, list[dict]] = {}
    for sub in decomposed.get("tasks", []):
        if isinstance(sub, dict) and sub.get("parent") is not None and sub["parent"] in tasks:
            chains.setdefault(sub["parent"], []).append(sub)
    for parent, subs in chains.items():
        task = tasks[parent]
        i, j = task["edge"]
        node, centre, size = i, None, None
        pending = list(subs)
        while node != j and pending:
            step = next((s for s in pending if node in s.get("edge", [])), None)
            if step is None or "box" not in step:
                break
            pending.remove(step)
            sign = 1 if step["edge"][0] == node else -1
            node = step["edge"][1] if sign == 1 else step["edge"][0]
            c = [sign * Fraction(v) for v in step["box"]["center"]]
            w = [Fraction(v) for v in step["box"]["size"]]
            centre = c if centre is None else [a + b for a, b in zip(centre, c)]
            size = w if size is None else [a + b for a, b in zip(size, w)]
        if node != j or pending or centre is None:
            continue
        for corner in itertools.product(*[(c - s / 2, c + s / 2) for c, s in zip(centre, size)]):
            if "ball" in task:
                cc, r = task["ball"]["center"], Fraction(task["ball"]["radius"])
                if sum((x - Fraction(y)) ** 2 for x, y in zip(corner, cc)) > r * r:
                    return False
            elif "box" in task:
                cc, ss = task["box"]["center"], task["box"]["size"]
                if any(abs(x - Fraction(y)) > Fraction(s) / 2 for x, y, s in zip(corner, cc, ss)):
                    return False
    return True


TAMPER = st.sampled_from(["shift", "grow", "cancel", "ulp", "swap_edge", "path", "drop", "interval"])


@fuzz(40)
@given(data=st.data())
def test_verify_rejects_every_tampered_chain_that_an_exact_check_finds_unsound(
        tmp_path, capsys, decomposed_line, data):
    original, decomposed = decomposed_line
    psi_bar = copy.deepcopy(decomposed)
    subs = [t for t in psi_bar["tasks"] if "parent" in t]
    for _ in range(data.draw(st.integers(1, 3))):
        sub = data.draw(st.sampled_from(subs))
        kind = data.draw(TAMPER)
        k = data.draw(st.integers(0, 1))
        if kind == "shift":
            sub["box"]["center"][k] += data.draw(st.sampled_from([1e-9, 1e-3, 0.5, 3.0, -2.0]))
        elif kind == "grow":
            sub["box"]["size"][k] *= data.draw(st.sampled_from([1.0000001, 1.01, 2.0, 10.0]))
        elif kind == "cancel":
            big = data.draw(st.sampled_from([1e11, 1e12, 2.0**39]))
            others = [s for s in subs if s is not sub and s["parent"] == sub["parent"]]
            if others:
                sub["box"]["center"][k] += big
                others[0]["box"]["center"][k] -= big
        elif kind == "ulp":
            sub["box"]["size"][k] = math.nextafter(sub["box"]["size"][k], math.inf)
        elif kind == "swap_edge":
            sub["edge"] = sub["edge"][::-1]
        elif kind == "path":
            sub["path"] = sub["path"][:-1] or [1]
        elif kind == "drop" and sub in psi_bar["tasks"]:
            psi_bar["tasks"].remove(sub)
        elif kind == "interval":
            key = "always" if "always" in sub else "eventually"
            sub[key] = [sub[key][0], sub[key][1] + 1.0]
    (tmp_path / "o.yaml").write_text(yaml.safe_dump(original))
    (tmp_path / "d.yaml").write_text(yaml.safe_dump(psi_bar))
    code, out, err = _main(capsys, "verify", tmp_path / "o.yaml", tmp_path / "d.yaml", "--no-conflicts")
    _no_traceback(code, err)
    if not _exact_vertex_check(original, psi_bar):
        assert code != 0, out
