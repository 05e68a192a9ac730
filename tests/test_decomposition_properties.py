"""Properties of every decomposition on random scenarios (issue 3, Lemma 1, Thm. 1, eq. 10).

Scenarios come from :mod:`strategies`: random connected communication graphs, 2-D and 3-D,
balls, boxes and bounded polytopes (and half-spaces under ``max_distance``), G and F with and
without ``at``, conjunctions of several tasks on one edge, kept tasks on communication edges
and on single agents. They are satisfiable by construction, so every program is feasible and
a decomposition must be returned.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import Always, Box, Eventually, Scenario, Task, decompose, verify
from stldecomp.decomposition import Decomposition
from strategies import scenarios

#: Random scenarios per property (the Clarabel backend, about 15 ms each).
PROPERTY_EXAMPLES: int = 40
#: Random scenarios for the IPOPT backend (slower to build; its agreement with the others is
#: tested in test_backends.py).
IPOPT_EXAMPLES: int = 4
#: Seed of the generator that draws points from the sub-task boxes.
POINT_SEED: int = 20240603
#: Points drawn per decomposed task: half uniformly inside the boxes, half at their vertices
#: (the extreme points, where a wrong Minkowski sum would show first).
POINTS_PER_TASK: int = 200
CONFLICT_MODES: tuple[str, ...] = ("none", "witness")

_SETTINGS = settings(max_examples=PROPERTY_EXAMPLES, deadline=None,
                     suppress_health_check=[HealthCheck.too_slow])


def oriented_chain(d: Decomposition, task: Task) -> list[Task]:
    """The sub-tasks of ``task`` in the order of its path, each on e_rs with (r, s) a step."""
    path = d.paths[task.id]
    subs = [t for t in d.scenario.tasks if t.parent == task.id]
    assert len(subs) == len(path) - 1
    chain = []
    for r, s in pairwise(path):
        (sub,) = [t for t in subs if t.edge in ((r, s), (s, r))]
        chain.append(sub if sub.edge == (r, s) else sub.reversed())
    return chain


def sample_sums(chain: list[Task], rng: np.random.Generator, count: int) -> np.ndarray:
    """``count`` sums Σ_(r,s) z_rs of points z_rs drawn from the boxes of ``chain``."""
    total = 0.0
    half = count // 2
    for sub in chain:
        box = sub.predicate
        assert isinstance(box, Box)
        c, nu = np.asarray(box.center), np.asarray(box.size)
        inside = c + (rng.random((half, c.size)) - 0.5) * nu
        corner = c + rng.choice([-0.5, 0.5], size=(count - half, c.size)) * nu
        total = total + np.vstack([inside, corner])
    return np.asarray(total)


@_SETTINGS
@given(scenario=scenarios(), conflicts=st.sampled_from(CONFLICT_MODES))
def test_every_returned_decomposition_verifies(scenario: Scenario, conflicts: str) -> None:
    d = decompose(scenario, conflicts=conflicts)  # type: ignore[arg-type]
    assert d.verdict.ok, d.verdict.format()
    again = verify(scenario, d.scenario, conflicts=conflicts != "none")
    assert again.ok, again.format()


@_SETTINGS
@given(scenario=scenarios(), conflicts=st.sampled_from(CONFLICT_MODES))
def test_points_of_the_sub_task_boxes_summed_along_the_path_satisfy_the_original_predicate(
    scenario: Scenario, conflicts: str
) -> None:
    """Lemma 1: e_ij = Σ_(r,s) e_rs along π_i^j, so e_rs ∈ H(p_rs, ν_rs) for all (r, s)
    implies h_ij(e_ij) >= 0."""
    d = decompose(scenario, conflicts=conflicts)  # type: ignore[arg-type]
    rng = np.random.default_rng(POINT_SEED)
    for task in scenario.tasks_to_decompose():
        sums = sample_sums(oriented_chain(d, task), rng, POINTS_PER_TASK)
        h = task.predicate.h(sums)
        assert np.all(h >= 0.0), (task.id, float(h.min()))


@_SETTINGS
@given(scenario=scenarios(), conflicts=st.sampled_from(CONFLICT_MODES))
def test_sub_task_intervals_follow_eq_10(scenario: Scenario, conflicts: str) -> None:
    """G_[a,b] keeps [a, b]; F_[a,b] becomes F_[t̄,t̄] with t̄ = ``at``, or b when not given."""
    d = decompose(scenario, conflicts=conflicts)  # type: ignore[arg-type]
    for task in scenario.tasks_to_decompose():
        op = task.operator
        for sub in oriented_chain(d, task):
            if isinstance(op, Always):
                assert sub.operator == Always(op.a, op.b)
            else:
                t_bar = op.b if op.at is None else op.at
                assert isinstance(sub.operator, Eventually)
                assert sub.operator.a == sub.operator.b == t_bar


@_SETTINGS
@given(scenario=scenarios())
def test_the_task_graph_of_psi_bar_keeps_the_rest_and_replaces_each_far_task_by_its_path(
    scenario: Scenario,
) -> None:
    """G_ψ̄ = add(del(G_ψ, E_ψ \\ E_c), Q): tasks on agents and on communication edges stay
    as they are; each task on (i, j) ∉ E_c becomes one box sub-task per edge of its path."""
    d = decompose(scenario)
    far = {t.id for t in scenario.tasks_to_decompose()}
    kept = [t for t in d.scenario.tasks if t.parent is None]
    assert kept == [t for t in scenario.tasks if t.id not in far]
    for t in d.scenario.tasks:
        assert t.edge is None or scenario.communicates(*t.edge), t.id
    for task_id in far:
        path = d.paths[task_id]
        assert (path[0], path[-1]) == scenario.task(task_id).edge
        subs = [t for t in d.scenario.tasks if t.parent == task_id]
        assert len(subs) == len(path) - 1
        assert all(isinstance(t.predicate, Box) and t.path == path for t in subs)


@_SETTINGS
@given(scenario=scenarios(unbounded=True), conflicts=st.sampled_from(CONFLICT_MODES))
def test_with_max_distance_half_spaces_decompose_and_every_box_stays_within_it(
    scenario: Scenario, conflicts: str
) -> None:
    d = decompose(scenario, conflicts=conflicts)  # type: ignore[arg-type]
    assert d.verdict.ok, d.verdict.format()
    D = scenario.max_distance
    assert D is not None
    rng = np.random.default_rng(POINT_SEED)
    for task in scenario.tasks_to_decompose():
        chain = oriented_chain(d, task)
        for sub in chain:
            box = sub.predicate
            assert np.all(np.abs(np.asarray(box.center)) + np.asarray(box.size) / 2.0 <= D), sub.id
        assert np.all(task.predicate.h(sample_sums(chain, rng, POINTS_PER_TASK)) >= 0.0), task.id


@settings(max_examples=IPOPT_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=st.one_of(scenarios(), scenarios(unbounded=True)),
       conflicts=st.sampled_from(CONFLICT_MODES))
def test_ipopt_decompositions_verify_and_their_boxes_sum_into_the_original_sets(
    scenario: Scenario, conflicts: str
) -> None:
    d = decompose(scenario, backend="ipopt", conflicts=conflicts)  # type: ignore[arg-type]
    assert d.verdict.ok, d.verdict.format()
    rng = np.random.default_rng(POINT_SEED)
    for task in scenario.tasks_to_decompose():
        sums = sample_sums(oriented_chain(d, task), rng, POINTS_PER_TASK)
        assert np.all(task.predicate.h(sums) >= 0.0), task.id
