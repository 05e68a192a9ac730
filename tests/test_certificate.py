"""The satisfiability certificate travels with ψ̄: saved in the file, checked exactly by verify."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import stldecomp as sd
from stldecomp.certificate import WITNESS_KEY, witness_from_data, witness_to_data
from stldecomp.verification import verify

PAPER = Path(__file__).resolve().parent.parent / "examples" / "paper_8_agents.yaml"

finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(st.dictionaries(st.floats(0, 100), st.dictionaries(st.one_of(st.integers(-5, 50), st.text(min_size=1, max_size=4)),
                                                         st.tuples(finite, finite), max_size=6),
                       max_size=5))
def test_the_witness_reads_back_bit_for_bit(witness) -> None:
    again = witness_from_data(witness_to_data(witness), dim=2)
    assert {t: p for t, p in again.items() if p} == {t: dict(p) for t, p in witness.items() if p}
    for t, positions in witness.items():
        for agent, pos in positions.items():
            assert np.array_equal(np.array(again[t][agent]).view(np.int64), np.array(pos).view(np.int64))


@pytest.mark.parametrize("bad", [
    None, {"agents": [1]}, {"agents": [1], "instants": [{"t": 1.0, "positions": "0 1.0"}]},
    {"agents": [1], "instants": [{"t": 1.0, "positions": "3 1.0 2.0"}]},
    {"agents": [1], "instants": [{"t": 1.0, "positions": "0 1.0 2.0 0 1.0 2.0"}]},
    {"agents": [1], "instants": [{"t": "x", "positions": "0 1.0 2.0"}]},
    {"agents": [1], "instants": [{"t": 1.0, "positions": "0 a 2.0"}]},
])
def test_a_malformed_witness_is_refused_with_a_reason(bad) -> None:
    with pytest.raises(ValueError):
        witness_from_data(bad, dim=2)


@pytest.fixture(scope="module")
def paper_files(tmp_path_factory) -> tuple[sd.Scenario, Path]:
    scenario = sd.load_scenario(PAPER)
    out = tmp_path_factory.mktemp("cert") / "out.yaml"
    sd.decompose(scenario).save(out)
    return scenario, out


def test_verify_of_a_saved_result_checks_the_saved_witness_exactly(paper_files) -> None:
    scenario, out = paper_files
    decomposed = sd.load_scenario(out)
    assert WITNESS_KEY in decomposed.decomposition
    verdict = verify(scenario, decomposed)
    assert verdict.ok
    assert any("witness certificate holds exactly" in c for c in verdict.checked)


def test_a_witness_that_does_not_hold_is_not_trusted(paper_files) -> None:
    scenario, out = paper_files
    decomposed = sd.load_scenario(out)
    data = dict(decomposed.decomposition[WITNESS_KEY])
    # every position moved far away: no task holds at the witness any more
    data["instants"] = [{"t": e["t"], "positions": " ".join(
        w if k % 3 == 0 else repr(float(w) + 1e3) for k, w in enumerate(e["positions"].split()))}
        for e in data["instants"]]
    moved = dataclasses.replace(decomposed, decomposition={**decomposed.decomposition, WITNESS_KEY: data})
    verdict = verify(scenario, moved)
    assert not any("witness certificate holds" in c for c in verdict.checked)
    assert verdict.ok  # ψ̄ is still satisfiable: the saved plan (issue 10) proves it instead
    assert any("plan certificate holds exactly" in c for c in verdict.checked)
    without_plan = {k: v for k, v in moved.decomposition.items() if k != "plan"}
    verdict = verify(scenario, dataclasses.replace(moved, decomposition=without_plan))
    assert verdict.ok  # and without the plan the convex test proves it
    assert any("satisfiable: a plan holds exactly" in c or "satisfiable: witness positions hold exactly" in c
               for c in verdict.checked)


def test_a_malformed_saved_witness_is_noted_and_the_convex_test_runs(paper_files) -> None:
    scenario, out = paper_files
    decomposed = sd.load_scenario(out)
    broken = dataclasses.replace(decomposed, decomposition={**decomposed.decomposition,
                                                             WITNESS_KEY: {"agents": "x"}})
    verdict = verify(scenario, broken)
    assert verdict.ok
    assert any("saved witness" in n for n in verdict.notes)


def test_without_a_satisfying_witness_conflicts_are_still_found() -> None:
    s = sd.Scenario("pair", 2, {1: (0.0, 0.0), 2: (1.0, 0.0)}, ((1, 2),),
                    (sd.Task(sd.Always(0, 5), sd.Ball((3, 0), 1), edge=(1, 2), id="a"),
                     sd.Task(sd.Always(4, 6), sd.Ball((-3, 0), 1), edge=(1, 2), id="b")))
    verdict = verify(s, s)
    assert not verdict.ok
    assert any("conflict of type 1" in r for r in verdict.reasons)


def test_the_plan_of_a_decomposition_is_the_witness_plan_the_verification_checked() -> None:
    """Decomposition.plan takes the verifier's checked plan (Verdict.plan) instead of checking
    the same plan again: it is the plan a fresh exact check of the witness gives, same depth."""
    from stldecomp.plan import certify, check_plan

    d = sd.decompose(sd.load_scenario(PAPER))
    assert d.verdict.plan is not None
    fresh = certify(d.scenario, d.witness)
    assert fresh is not None and fresh.plan is not None
    assert d.plan is d.verdict.plan
    np.testing.assert_array_equal(d.plan.times, fresh.plan.times)
    np.testing.assert_array_equal(d.plan.positions, fresh.plan.positions)
    assert d.plan.depth == fresh.depth > 0.0
    assert check_plan(d.scenario, d.plan).ok
    # without a witness certificate (the paper's own modes) there is none to take
    assert sd.decompose(sd.load_scenario(PAPER), conflicts="lemmas").verdict.plan is None
