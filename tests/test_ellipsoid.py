"""The ellipsoid predicate {z | (z - c)^T Q (z - c) <= 1}, end to end: its h, its conic rows
(Prop. 3 exactly), the file format, decomposition, conflicts, verification, check, control
and the figures. The random-scenario properties of the other kinds cover it as well
(``tests/strategies.py`` draws ellipsoids like balls, boxes and polytopes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import (
    Always,
    Ball,
    Box,
    Eventually,
    Scenario,
    Task,
    check,
    decompose,
    load_scenario,
    verify,
)
from stldecomp.conflicts import find_conflicts, intersection_depth
from stldecomp.geometry import inner_box, intersects
from stldecomp.predicates import PREDICATE_KINDS, Ellipsoid, Polytope
from strategies import coordinates, ellipsoids, scenarios

SEED = 4321
#: Random examples per property (each solves a small conic program or two).
EXAMPLES: int = 30


def tilted() -> Ellipsoid:
    """Semi-axes 3 and 1, the long one along (1, 1)."""
    rot = np.array([[1.0, -1.0], [1.0, 1.0]]) / np.sqrt(2.0)
    return Ellipsoid((2.0, -1.0), rot @ np.diag([1 / 9, 1.0]) @ rot.T)


def test_an_ellipsoid_with_q_a_multiple_of_the_identity_is_the_ball() -> None:
    e, b = Ellipsoid((1.0, 2.0, 3.0), np.eye(3) / 4.0), Ball((1.0, 2.0, 3.0), 2.0)
    z = np.random.default_rng(SEED).normal(size=(200, 3)) * 3
    np.testing.assert_allclose(e.h(z), b.h(z), atol=1e-12)
    assert e.closed_depth() == pytest.approx(2.0)


def test_h_is_nonnegative_exactly_on_the_quadratic_set_and_one_lipschitz() -> None:
    e = tilted()
    z = np.random.default_rng(SEED).normal(size=(2000, 2)) * 4
    d = z - np.asarray(e.center)
    quad = np.einsum("ri,ij,rj->r", d, np.asarray(e.Q), d)
    assert np.array_equal(e.h(z) >= 0, quad <= 1.0)
    w = np.random.default_rng(SEED + 1).normal(size=(2000, 2)) * 4
    assert np.all(np.abs(e.h(z) - e.h(w)) <= np.linalg.norm(z - w, axis=1) + 1e-12)
    assert e.closed_depth() == pytest.approx(1.0)  # the smallest semi-axis


def test_bounds_are_tight_and_flip_is_h_of_minus_z() -> None:
    e = tilted()
    _lo, hi = e.bounds()
    half = np.sqrt(np.diag(np.linalg.inv(np.asarray(e.Q))))
    np.testing.assert_allclose(hi - np.asarray(e.center), half)
    z = np.random.default_rng(SEED).normal(size=(50, 2)) * 3
    np.testing.assert_allclose(e.flip().h(z), e.h(-z))
    # the extreme point in z_0 lies on the boundary and at the upper bound
    q_inv = np.linalg.inv(np.asarray(e.Q))
    top = np.asarray(e.center) + q_inv[:, 0] / np.sqrt(q_inv[0, 0])
    assert e.h(top) == pytest.approx(0.0, abs=1e-12) and top[0] == pytest.approx(hi[0])


@pytest.mark.parametrize("Q,match", [
    ([[1.0, 0.0], [0.0, -1.0]], "positive definite"),
    ([[1.0, 0.5], [0.0, 1.0]], "symmetric"),
    ([[1.0, 0.0, 0.0]], "2 x 2"),
])
def test_invalid_ellipsoids_are_rejected(Q, match) -> None:
    with pytest.raises(ValueError, match=match):
        Ellipsoid((0.0, 0.0), Q)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.sampled_from([2, 3]), data=st.data())
def test_the_largest_inner_box_lies_inside_by_prop_3_and_touches_the_boundary(n: int, data) -> None:
    """The box-in-set rows (one cone per vertex for a tilted ellipsoid, the farthest vertex
    for an axis-aligned one) are exact: the optimal box passes the exact vertex check and
    cannot grow."""
    e = data.draw(ellipsoids(data.draw(coordinates(n))))
    box = inner_box(e)
    assert e.contains_box(box)
    grown = Box(box.center, np.asarray(box.size) * (1.0 + 1e-4))
    assert not e.contains_box(grown)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_two_ellipsoids_meet_iff_a_common_point_is_found(data) -> None:
    n = data.draw(st.sampled_from([2, 3]))
    p = data.draw(ellipsoids(data.draw(coordinates(n, 6.0))))
    q = data.draw(ellipsoids(data.draw(coordinates(n, 6.0))))
    depth = intersection_depth(p, q)
    # a sampled common point proves that they meet
    rng = np.random.default_rng(SEED)
    lo, hi = p.bounds()
    pts = lo + rng.random((20000, n)) * (hi - lo)
    common = np.any((p.h(pts) >= 0) & (q.h(pts) >= 0))
    if common:
        assert depth >= -1e-7 and intersects(p, q)
    if depth > 1e-3:
        assert intersects(p, q)


def line_scenario(pred, op=None) -> Scenario:
    return Scenario(name="line", dim=2, agents={1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)},
                    communication=((1, 2), (2, 3)),
                    tasks=(Task(op or Always(1, 5), pred, edge=(1, 3), id="far"),))


@pytest.mark.parametrize("backend", ["clarabel", "cvxpy", "ipopt"])
def test_an_ellipsoid_task_decomposes_on_every_backend_into_boxes_inside_it(backend: str) -> None:
    s = line_scenario(tilted())
    d = decompose(s, backend=backend)
    assert d.verdict.ok, d.verdict.format()
    total = d.subtasks[0].predicate.minkowski_sum(d.subtasks[1].predicate)  # type: ignore[union-attr]
    assert tilted().contains_box(total)
    reference = decompose(s)
    assert d.objective == pytest.approx(reference.objective, rel=1e-4)


def test_the_file_format_round_trips_and_check_reports_the_kind(tmp_path: Path) -> None:
    assert PREDICATE_KINDS["ellipsoid"] is Ellipsoid
    s = line_scenario(tilted(), Eventually(1, 5, at=3))
    s.save(tmp_path / "e.yaml")
    text = (tmp_path / "e.yaml").read_text()
    assert "ellipsoid:" in text and "Q:" in text
    again = load_scenario(tmp_path / "e.yaml")
    assert again == s
    assert "ellipsoid on e(1,3)" in check(again).format()


def test_a_bad_ellipsoid_in_a_file_names_the_field(tmp_path: Path) -> None:
    from stldecomp.errors import ScenarioError

    path = tmp_path / "bad.yaml"
    path.write_text("dim: 2\nagents: {1: [0, 0], 2: [1, 0]}\ncommunication: [[1, 2]]\ntasks:\n"
                    "  - {edge: [1, 2], always: [0, 1], ellipsoid: {center: [0, 0], Q: [[1, 0], [0, -1]]}}\n")
    with pytest.raises(ScenarioError, match=r"tasks\[0\]\.ellipsoid\.Q: .*positive definite"):
        load_scenario(path)


def test_disjoint_ellipsoids_on_one_edge_are_a_type_1_conflict() -> None:
    s = Scenario("pair", 2, {1: (0, 0), 2: (1, 0)}, ((1, 2),), (
        Task(Always(0, 5), Ellipsoid((3.0, 0.0), np.diag([1.0, 0.25])), edge=(1, 2), id="a"),
        Task(Always(4, 9), Ellipsoid((-3.0, 0.0), np.diag([1.0, 0.25])), edge=(2, 1), id="b"),
    ))
    # e_21 = -e_12: b on (2, 1) around -3 is the set around +3 on (1, 2): they agree
    assert find_conflicts(s).ok
    far = s.with_tasks([s.tasks[0], Task(Always(4, 9), Ellipsoid((-3.0, 0.0), np.diag([1.0, 0.25])),
                                         edge=(1, 2), id="b")])
    (c,) = find_conflicts(far).conflicts
    assert c.kind == 1 and c.tasks == ("a", "b")


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=scenarios(kinds=("ellipsoid",)))
def test_scenarios_of_ellipsoids_alone_decompose_and_verify(scenario: Scenario) -> None:
    d = decompose(scenario)
    assert d.verdict.ok, d.verdict.format()
    assert verify(scenario, d.scenario).ok


def test_the_controller_satisfies_an_ellipsoid_task_and_the_figures_draw_it(tmp_path: Path) -> None:
    from matplotlib.figure import Figure
    from matplotlib.patches import Ellipse

    from stldecomp import plots, simulate

    e = Ellipsoid((6.0, 0.0), np.diag([1 / 4, 1.0]))  # semi-axes 2 and 1
    s = Scenario(name="reach", dim=2, agents={1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)},
                 communication=((1, 2), (2, 3)),
                 tasks=(Task(Eventually(4, 6), e, edge=(1, 3), id="far"),
                        Task(Always(2, 6), Ellipsoid((0.0, 3.0), np.diag([1.0, 1 / 4])), agent=2, id="up")),
                 max_speed=3.0)
    run = simulate(s, t_end=6.0, dt=0.05, quiet=True)
    assert run.metrics.satisfied, run.summary()
    ax = Figure().subplots()
    patch = plots.draw_predicate(ax, e, offset=(1.0, 0.0))
    assert isinstance(patch, Ellipse)
    assert patch.center == (7.0, 0.0) and patch.width == pytest.approx(4.0) and patch.height == pytest.approx(2.0)
    run.save(tmp_path / "run")
    assert (tmp_path / "run" / "trajectories.png").stat().st_size > 0


@pytest.mark.parametrize("pred", [Ball((1.0, -2.0), 1.5), Box((1.0, -2.0), (1.0, 3.0)), tilted(),
                                  Polytope([[1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], [3.0, 0.0, 0.0])])
def test_every_kind_rescales_with_its_lengths(pred) -> None:
    """f·B for a change of length unit (decomposition/scaling.py): h_{fB}(f z) = f h_B(z)."""
    z = np.random.default_rng(SEED).normal(size=(100, 2)) * 3
    for f in (0.25, 8.0):
        np.testing.assert_allclose(pred.scaled(f).h(f * z), f * pred.h(z), rtol=1e-12, atol=1e-12)
