"""Unit-independent numerics (issue 13 item 1): eq. 12 is solved at unit size, results in the user's units."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from paper_example import paper_scenario
from stldecomp import Always, Ball, Box, DecompositionError, Scenario, Task, decompose, verify
from stldecomp.decomposition import scaling
from stldecomp.decomposition.scaling import scale_scenario, unit_of

#: Relative agreement of objectives and boxes across scales (the solver's own accuracy).
SCALE_RTOL = 1e-5
BOX_RTOL = 1e-3


@pytest.fixture(scope="module")
def reference():
    return decompose(paper_scenario())


@settings(deadline=None, max_examples=12, derandomize=True)
@given(exponent=st.floats(-6.0, 6.0))
def test_the_paper_example_decomposes_alike_from_1e_minus6_to_1e6(reference, exponent):
    f = 10.0 ** exponent
    s = scale_scenario(paper_scenario(), f)
    d = decompose(s)
    assert verify(s, d.scenario).ok
    # Σ (Π ν)^-1 scales by f^-n; each box by f.
    assert math.isclose(d.objective * f**2, reference.objective, rel_tol=SCALE_RTOL)
    for ours, ref in zip(d.subtasks, reference.subtasks, strict=True):
        assert ours.id == ref.id
        # (the optimum is flat along some directions: sizes agree less tightly than Σ (Π ν)^-1)
        np.testing.assert_allclose(np.asarray(ours.predicate.size) / f, ref.predicate.size,
                                   rtol=BOX_RTOL)


@pytest.mark.parametrize("f", [1e-12, 1e-9, 1e5])
def test_scales_that_used_to_fail_decompose(f):
    # 1e-12 was declared infeasible, 1e5 and 1e-3 stalled (InsufficientProgress) before.
    s = scale_scenario(paper_scenario(), f)
    d = decompose(s)
    assert d.verdict.ok and verify(s, d.scenario).ok


def test_the_unit_is_a_power_of_two_and_one_within_the_band():
    assert unit_of(paper_scenario()) == 1.0
    for f in (1e-9, 1e-4, 1e4, 1e9):
        unit = unit_of(scale_scenario(paper_scenario(), f))
        assert unit != 1.0 and math.log2(unit) == round(math.log2(unit))


def test_rescaling_by_a_power_of_two_is_exact():
    s = paper_scenario()
    back = scale_scenario(scale_scenario(s, 2.0**-30), 2.0**30)
    assert back.tasks == s.tasks and dict(back.agents) == dict(s.agents)


def test_infeasible_is_still_reported_after_rescaling():
    # two G tasks on one far edge whose sets are disjoint: a conflict of ψ itself, at 1e-9
    from stldecomp.errors import ConflictError, InfeasibleError

    s = Scenario("line", 2, {1: (0.0, 0.0), 2: (1e-9, 0.0), 3: (2e-9, 0.0)}, ((1, 2), (2, 3)), tasks=(Task(Always(0, 5), Ball((4e-9, 0.0), 1e-9), edge=(1, 3), id="a"),
                                Task(Always(0, 5), Ball((-4e-9, 0.0), 1e-9), edge=(1, 3), id="b")))
    with pytest.raises((InfeasibleError, ConflictError)) as caught:
        decompose(s)
    assert set(caught.value.tasks) & {"a", "b"}


def line(pred, dim=2):
    agents = {k: tuple([float(k - 1)] + [0.0] * (dim - 1)) for k in (1, 2, 3)}
    return Scenario("line", dim, agents, ((1, 2), (2, 3)), (Task(Always(0, 5), pred, edge=(1, 3), id="far"),))


def test_a_thin_set_is_refused_with_its_aspect_ratio():
    with pytest.raises(DecompositionError, match="thin") as caught:
        decompose(line(Box((4.0, 0.0), (10.0, 1e-5))))
    assert caught.value.tasks == ("far",)


@pytest.mark.parametrize("dim", [10, 12, 16])
def test_dimensions_up_to_16_work_or_are_refused_clearly(dim):
    for pred in (Box(tuple([2.0] + [0.0] * (dim - 1)), tuple([1.0] * dim)),
                 Ball(tuple([2.0] + [0.0] * (dim - 1)), 1.0)):
        s = line(pred, dim)
        try:
            d = decompose(s)
        except DecompositionError as exc:
            assert exc.tasks == ("far",) and "far" in str(exc)
            assert "certificate" in str(exc) or "thin" in str(exc)
        else:
            assert verify(s, d.scenario).ok


def test_a_solver_panic_becomes_a_decomposition_error_naming_the_task(monkeypatch):
    class PanicException(BaseException):  # what pyo3 raises for a Rust panic
        pass

    class Exploding:
        name = "clarabel"

        @staticmethod
        def solve(problem):
            raise PanicException("assertion failed: ζ > T::zero()")

    from stldecomp import decomposition

    monkeypatch.setattr(decomposition, "get_backend", lambda name: Exploding())
    # method="coupled": with "auto", a failed coupled solve is tried on the two-stage path
    # (which calls Clarabel itself, not the backend), tests/test_twostage.py
    with pytest.raises(DecompositionError, match="PanicException") as caught:
        decompose(line(Ball((2.0, 0.0), 1.0)), method="coupled")
    assert caught.value.tasks == ("far",)


def test_a_clarabel_panic_in_a_small_program_is_a_failed_solve(monkeypatch):
    import clarabel

    from stldecomp.conic import ConicProgram

    class PanicException(BaseException):
        pass

    class Exploding:
        def __init__(self, *args):
            pass

        def solve(self):
            raise PanicException("assertion failed")

    monkeypatch.setattr(clarabel, "DefaultSolver", Exploding)
    prog = ConicProgram()
    x = prog.variables(1)
    prog.add_le([0], x, [1.0], [1.0])
    prog.minimise(x, [-1.0])
    sol = prog.solve()
    assert not sol.solved and "panic" in sol.raw_status


def test_scaling_keeps_unknown_parts_at_unit_one():
    assert scaling.UNIT_BAND_LOW < 1.0 < scaling.UNIT_BAND_HIGH


def test_sets_of_very_unequal_size_exit_cleanly():
    # found by tests/fuzz: a 1e6 x 1 box beside a unit ball made a box of volume 0 (a
    # ZeroDivisionError); now a verified result or a DecompositionError naming the tasks
    s = Scenario("line", 2, {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0), 4: (3.0, 0.0)},
                 ((1, 2), (2, 3), (3, 4)),
                 (Task(Always(2, 5), Ball((3.0, 0.0), 1.0), edge=(1, 4), id="far"),
                  Task(Always(1, 4), Box((2.0, 0.5), (1e6, 1.0)), edge=(1, 3), id="box")))
    try:
        d = decompose(s)
    except DecompositionError as exc:
        assert set(exc.tasks) <= {"far", "box"} and exc.tasks
    else:
        assert verify(s, d.scenario).ok


#: The polytope of docs/reliability.md: every row has room SLACK about OFFSET.
OFFSET = np.array([1e6, 1e6])
SLACK = 5e-4
ROWS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 1.0], [1.0, -2.0]])


def _room_about(c: np.ndarray) -> np.ndarray:
    """b with room SLACK in every row of ROWS about c (so the inscribed radius is >= SLACK)."""
    return SLACK * np.linalg.norm(ROWS, axis=1) + ROWS @ c


@pytest.mark.parametrize("build", ["one", "many"])
def test_a_small_polytope_far_from_the_origin_has_an_interior(build):
    """The interior test is translation-invariant: the same polytope at 1e6 and at 0."""
    from stldecomp.predicates import Polytope, polytopes

    def make(b: np.ndarray) -> Polytope:
        if build == "one":
            return Polytope(ROWS, b)
        # with a second polytope, so that the stacked LP of `polytopes` is used
        return polytopes([(ROWS, b), ([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]],
                                      [2.0, 2.0, 2.0, 2.0])])[0]

    far, near = make(_room_about(OFFSET)), make(_room_about(np.zeros(2)))
    assert far.h(far.interior_point) >= SLACK * (1 - 1e-3)  # strictly inside, by about SLACK
    assert far.h(far.interior_point) == pytest.approx(near.h(near.interior_point), rel=1e-3)
    np.testing.assert_allclose(far.interior_point - OFFSET, near.interior_point, atol=1e-6)


@pytest.mark.parametrize("build", ["one", "many"])
@pytest.mark.parametrize("c", [np.zeros(2), OFFSET])
def test_a_polytope_without_interior_is_still_refused_far_from_the_origin(build, c):
    """A zero-width slab (and a sliver of width 1e-12) about c has no interior, at 0 and at 1e6."""
    from stldecomp.predicates import Polytope, polytopes

    box = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    for width in (0.0, 1e-12):
        b = np.array([width, 0.0, 1.0, 1.0]) + box @ c
        with pytest.raises(ValueError, match="empty interior"):
            if build == "one":
                Polytope(box, b)
            else:
                polytopes([(box, b), (box, np.array([1.0, 1.0, 1.0, 1.0]))])


@pytest.mark.parametrize("example", ["drones_relay_2d", "drones_stairs_3d", "paper_link_loss"])
@pytest.mark.parametrize("exponent", [-20, 20])
def test_range_limited_missions_decompose_alike_in_any_unit(example, exponent):
    # The range R is a length: scaled with the others, the same pairs are in range, so the
    # same paths, the same boxes (times f) and Σ (Π ν)^-1 times f^-n.
    from pathlib import Path

    from stldecomp import load_scenario

    s = load_scenario(Path(__file__).parent.parent / "examples" / f"{example}.yaml")
    reference = decompose(s)
    f = 2.0**exponent
    scaled = scale_scenario(s, f)
    assert scaled.network is not None and s.network is not None
    if s.network.range is not None:  # (the link-loss example has events only)
        assert scaled.network.range == s.network.range * f
    assert unit_of(scaled) != 1.0
    d = decompose(scaled)
    assert d.verdict.ok and verify(scaled, d.scenario).ok
    assert d.paths == reference.paths
    assert math.isclose(d.objective * f**s.dim, reference.objective, rel_tol=SCALE_RTOL)
