"""Conflict-free decomposition (issue 6): scenarios whose plain eq. 12 result conflicts in all
four ways (Facts 1-4) come out free of every conflict in both prevention modes."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import DecompositionError, decompose, load_scenario, verify
from stldecomp.conflicts import find_conflicts
from stldecomp.generate import generate_scenario
from stldecomp.satisfiability import joint_satisfiability

DATA = Path(__file__).parent / "data"
#: Generated scenarios (10 agents, cycles and shared edges) kept as files so the test does not
#: depend on the generator: the plain eq. 12 result of the first has conflicts of all four
#: types, the second has nine conflicts of type 4.
CASES = ("all_conflict_types.yaml", "type_4_cycles.yaml")


@pytest.fixture(scope="module", params=CASES)
def case(request):
    return load_scenario(DATA / request.param)


def test_without_conflict_constraints_every_type_occurs(case) -> None:
    plain = decompose(case, conflicts="none")
    assert plain.verdict.ok  # still sound: ψ̄ implies ψ (Theorem 1)
    kinds = {c.kind for c in find_conflicts(plain.scenario).conflicts}
    assert 4 in kinds
    if case.name.endswith("s3-cycles"):
        assert kinds == {1, 2, 3, 4}
    assert not joint_satisfiability(plain.scenario).satisfiable


def test_the_witness_mode_removes_every_conflict(case) -> None:
    d = decompose(case, conflicts="witness")
    report = find_conflicts(d.scenario)
    assert report.ok, report.format()
    sat = joint_satisfiability(d.scenario)
    assert sat.satisfiable and not sat.degenerate and sat.depth > 0
    # and the file-level verifier (no certificate) agrees
    assert verify(case, d.scenario).ok


def test_the_lemma_mode_returns_conflict_free_results_or_names_the_tasks(case) -> None:
    try:
        d = decompose(case, conflicts="lemmas")
    except DecompositionError as exc:  # Lemmas 2-5 are sufficient, not necessary
        assert exc.tasks, "an infeasible Lemma program must name the tasks that force it"
        return
    assert find_conflicts(d.scenario).ok


def test_the_witness_mode_costs_no_volume_where_only_centres_must_move(case) -> None:
    plain = decompose(case, conflicts="none").objective
    assert decompose(case, conflicts="witness").objective <= plain * (1 + 1e-4)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), dim=st.sampled_from([2, 3]), agents=st.integers(6, 14))
def test_every_witness_result_on_random_scenarios_with_cycles_passes_the_exact_checks(
    seed: int, dim: int, agents: int
) -> None:
    s = generate_scenario(agents, dim=dim, seed=seed, cycles=True)
    d = decompose(s, conflicts="witness")
    assert find_conflicts(d.scenario).ok
    assert joint_satisfiability(d.scenario).satisfiable
