"""The three backends of eq. 12 (Clarabel, cvxpy, CasADi/IPOPT) give verified decompositions
with the same optimum (issue 3: "the two backends agree on the optimum"; issue 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import (
    Always,
    Ball,
    Box,
    Eventually,
    InfeasibleError,
    Polytope,
    Scenario,
    Task,
    UnboundedError,
    decompose,
    verify,
)
from stldecomp.decomposition import solve
from stldecomp.decomposition.backends import backend_names, get_backend
from stldecomp.decomposition.problem import SOUNDNESS_MARGIN, build_problem
from stldecomp.graphs import task_paths
from stldecomp.solvers import SolverResult, SolverStatus
from strategies import scenarios

BACKENDS = backend_names()

#: Relative agreement of the optimal objective Σ (Π ν)^-1 across backends. Each solver stops
#: at its own tolerance (Clarabel, also under cvxpy: gap and residuals 1e-8 on the objective
#: scaled to about 1; IPOPT: 1e-10 on its KKT error) and meets the constraints only to about
#: 1e-8 in lengths, which moves the objective by about n * 1e-8 / ν relative. The largest
#: disagreement seen on 550 random programs (bounded and unbounded sets, 2-D and 3-D, with and
#: without witness constraints) was 3e-6; 1e-4 leaves a margin of 30 over it, and is still
#: below what a mild modelling error costs: one side of one of the paper's twelve boxes 1 %
#: too short raises the optimum by about 1e-3.
BACKEND_RTOL: float = 1e-4
#: An optimum against its closed form: only the solver's tolerance is left (seen: 2e-8 on the
#: paper example, 5e-8 on the half-plane below; the closed forms include SOUNDNESS_MARGIN).
CLOSED_FORM_RTOL: float = 1e-6
#: Random scenarios per hypothesis test: each runs all three backends.
RANDOM_EXAMPLES: int = 12


def half_plane(a: float, max_distance: float | None) -> Scenario:
    """Agents 1-2-3 on a line; x_3 - x_1 must keep its first component >= a."""
    return Scenario(name="half-plane", dim=2, agents={1: (0, 0), 2: (1, 0), 3: (2, 0)},
                    communication=((1, 2), (2, 3)),
                    tasks=(Task(Always(1, 5), Polytope([[-1.0, 0.0]], [-a]), edge=(1, 3), id="far"),),
                    max_distance=max_distance)


def relative_gap(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def test_the_registry_lists_the_three_backends_and_each_names_itself() -> None:
    assert BACKENDS == ("clarabel", "cvxpy", "ipopt")
    assert all(get_backend(name).name == name for name in BACKENDS)
    with pytest.raises(ValueError, match="unknown backend 'gurobi'"):
        get_backend("gurobi")


@pytest.mark.parametrize("backend", ["cvxpy", "ipopt"])
def test_every_backend_reports_what_the_clarabel_backend_reports(paper: Scenario, backend: str) -> None:
    problem = build_problem(paper, task_paths(paper))
    reference = solve(problem, "clarabel")
    result = solve(problem, backend)
    assert type(result) is type(reference) is SolverResult
    assert result.x.shape == reference.x.shape == (problem.num_vars,)
    assert result.status is reference.status is SolverStatus.SOLVED and result.solved
    assert isinstance(result.raw_status, str) and result.raw_status
    assert isinstance(result.iterations, int) and result.iterations > 0
    assert math.isfinite(result.objective) and math.isfinite(result.solve_time)
    if backend == "cvxpy":  # Clarabel's own certificate, through cvxpy
        assert 0.0 <= result.duality_gap < 1e-6
    else:  # IPOPT gives none
        assert math.isnan(result.duality_gap)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_optimum_of_eq_12_on_the_paper_example_is_the_inscribed_square_split_equally(
    paper: Scenario, backend: str
) -> None:
    """On a path of L edges to a ball of radius r, the Minkowski sum of the best boxes is the
    square inscribed in the ball (side √2 r), split into L equal squares: Σ = L³ / (2 r²),
    with r reduced by the program's margin (SOUNDNESS_MARGIN of the diameter)."""
    d = decompose(paper, backend=backend, conflicts="none")
    assert d.verdict.ok, d.verdict.format()
    expected = 0.0
    for task_id, path in d.paths.items():
        ball = paper.task(task_id).predicate
        assert isinstance(ball, Ball)
        r = ball.radius * (1.0 - 2.0 * SOUNDNESS_MARGIN)
        expected += (len(path) - 1) ** 3 / (2.0 * r**2)
    assert expected == pytest.approx(25.0 / 9.0, rel=1e-6)
    assert d.objective == pytest.approx(expected, rel=CLOSED_FORM_RTOL)


@pytest.mark.parametrize("conflicts", ["none", "witness", "lemmas"])
def test_the_backends_agree_on_the_paper_example_in_every_conflict_mode(
    paper: Scenario, conflicts: str
) -> None:
    results = {b: decompose(paper, backend=b, conflicts=conflicts) for b in BACKENDS}  # type: ignore[arg-type]
    for backend, d in results.items():
        assert d.verdict.ok, (backend, d.verdict.format())
        assert d.info["solver"] == backend
        assert relative_gap(d.objective, results["clarabel"].objective) <= BACKEND_RTOL


@settings(max_examples=RANDOM_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=st.one_of(scenarios(), scenarios(unbounded=True)),
       conflicts=st.sampled_from(["none", "witness"]))
def test_the_backends_agree_on_random_scenarios(scenario: Scenario, conflicts: str) -> None:
    results = {b: decompose(scenario, backend=b, conflicts=conflicts) for b in BACKENDS}  # type: ignore[arg-type]
    for backend, d in results.items():
        assert d.verdict.ok, (backend, d.verdict.format())
        assert verify(scenario, d.scenario, conflicts=conflicts != "none").ok
        assert relative_gap(d.objective, results["clarabel"].objective) <= BACKEND_RTOL, backend


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_task_with_an_unbounded_set_needs_max_distance(backend: str) -> None:
    with pytest.raises(UnboundedError, match="far") as caught:
        decompose(half_plane(5.0, max_distance=None), backend=backend)  # type: ignore[arg-type]
    assert caught.value.tasks == ("far",)


@pytest.mark.parametrize("conflicts", ["none", "witness"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_max_distance_bounds_every_box_and_gives_the_optimum_of_the_half_plane(
    backend: str, conflicts: str
) -> None:
    """x ≥ a along L edges, every box within [-D, D]²: each box spans [a/L, D] in x and
    [-D, D] in y, so Σ = L / (2D (D - a/L)) (D and a moved inwards by the margins)."""
    a, D = 5.0, 10.0
    d = decompose(half_plane(a, max_distance=D), backend=backend, conflicts=conflicts)  # type: ignore[arg-type]
    assert d.verdict.ok, d.verdict.format()
    for sub in d.subtasks:
        box = sub.predicate
        assert np.all(np.abs(np.asarray(box.center)) + np.asarray(box.size) / 2.0 <= D), sub.id
    L = len(d.paths["far"]) - 1
    D_in = D - SOUNDNESS_MARGIN * 2.0 * D
    a_in = a + SOUNDNESS_MARGIN * 1.0  # an unbounded set has size 1 for the margin
    expected = L / (2.0 * D_in * (D_in - a_in / L))
    assert d.objective == pytest.approx(expected, rel=CLOSED_FORM_RTOL)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_half_plane_beyond_the_reach_of_max_distance_is_infeasible(backend: str) -> None:
    """Two boxes within [-10, 10]² sum to at most 20 in x: x ≥ 100 cannot be met."""
    with pytest.raises(InfeasibleError, match="infeasible") as caught:
        decompose(half_plane(100.0, max_distance=10.0), backend=backend, conflicts="none")  # type: ignore[arg-type]
    assert caught.value.tasks == ("far",)


def _lone_far_ball() -> Scenario:
    """Eq. 12 fixes only the sum of the two centres: singular Newton systems for IPOPT."""
    return Scenario(name="lone-ball", dim=2, agents={1: (0, 0), 2: (0, 0), 3: (-2.4, -3.3)},
                    communication=((1, 2), (1, 3)),
                    tasks=(Task(Eventually(1, 1, at=1), Ball((2.4336465605607813, 3.284346054208033), 0.5),
                                edge=(2, 3)),))


def _near_flat_facets() -> Scenario:
    """Facet normals with components 1e-323 and 2e-141: vertices with equal constraints."""
    A = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [-0.5773502691896258] * 3,
         [-0.114495978611556, -0.993423711656704, 1e-323],
         [-0.8799539211643121, -0.4481852389764946, -0.15751535858808777],
         [2.0680941311899883e-141, 0.9999999999972777, 2.333315166403028e-06]]
    b = [-13.5371380551036, 8.623732833853605, 9.964836816037634, 0.6944087533540722,
         -0.18477865824776174, 13.991015342709595, 10.181660763036255]
    return Scenario(name="flat-facets", dim=3, agents={i: (0, 0, 0) for i in range(1, 6)},
                    communication=((2, 1), (3, 1), (4, 1), (1, 5), (3, 2), (4, 2), (2, 5), (4, 3), (4, 5)),
                    tasks=(Task(Always(3.9, 6.2), Polytope(A, b), edge=(3, 5)),))


def _nested_polytope_conjunction() -> Scenario:
    """Three nested sets on one edge (two polytopes with the facets e_k), witness constraints."""
    A = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [-0.5773502691896258] * 3]
    comm = ((1, 2), (1, 3), (1, 4), (1, 5), (2, 3), (2, 4), (2, 5), (3, 4), (3, 5))
    return Scenario(name="nested", dim=3, agents={i: (0, 0, 0) for i in range(1, 6)}, communication=comm,
                    tasks=(Task(Eventually(1, 1, at=1), Box((0, -1.6875, 9.5), (3, 6.75, 2)), edge=(5, 4)),
                           Task(Eventually(1, 3), Polytope(A, [1, 1, 10.53125, -1.5028697532136217]),
                                edge=(5, 4)),
                           Task(Eventually(1, 2, at=2), Polytope(A, [1, 2, 11.53125, -4.502869753213622]),
                                edge=(5, 4)),
                           Task(Always(1, 1), Ball((0, 0, 0), 1), edge=(1, 2))))


@pytest.mark.parametrize("conflicts", ["none", "witness"])
@pytest.mark.parametrize("make", [_lone_far_ball, _near_flat_facets, _nested_polytope_conjunction])
def test_ipopt_solves_the_degenerate_programs_that_once_stopped_it(make, conflicts: str) -> None:
    """Found by the property tests: IPOPT ended in Restoration_Failed or
    Error_In_Step_Computation on these until the backend regularised the centres, wrote each
    facet and vertex row once, and retried with the adaptive barrier update."""
    scenario = make()
    reference = decompose(scenario, conflicts=conflicts)  # type: ignore[arg-type]
    d = decompose(scenario, backend="ipopt", conflicts=conflicts)  # type: ignore[arg-type]
    assert d.verdict.ok, d.verdict.format()
    assert relative_gap(d.objective, reference.objective) <= BACKEND_RTOL
