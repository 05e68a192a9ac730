"""The result stage of ``decompose`` (stages 4-5) made cheap without changing its answers (issue 15).

The batched exact test of the chains answers as the one-chain test does, the volume of a box
is numpy's product to the bit, and the witness and ψ̄ come out as they did before.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp import (
    Always,
    Ball,
    Box,
    Polytope,
    Scenario,
    ScenarioError,
    Task,
    decompose,
)
from stldecomp.exact import box_sum_in_set, box_sums_in_sets
from strategies import SCENARIO_KINDS, coordinates, predicates


def _split(draw: st.DrawFn, center: np.ndarray, size: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """m boxes whose Minkowski sum is (about) H(center, size): random shares of both."""
    shares = np.array(draw(st.lists(st.floats(0.1, 1.0), min_size=m, max_size=m)))
    shares = shares / shares.sum()
    offsets = np.array(draw(st.lists(coordinates(len(center), 1e3), min_size=m, max_size=m)))
    offsets[-1] = -offsets[:-1].sum(axis=0)  # cancelling centres, as far as floats allow
    return center * shares[:, None] + offsets, size * shares[:, None]


@st.composite
def chains(draw: st.DrawFn) -> tuple[list, np.ndarray, np.ndarray, np.ndarray]:
    """Sets of every kind (also one decided by its own ``h``) and, for each, a chain of boxes
    whose sum is the set's inner box grown or shrunk by a hair or more: borderline cases."""
    dim = draw(st.sampled_from((2, 3)))
    count = draw(st.integers(1, 5))
    preds, owner, centers, sizes = [], [], [], []
    for k in range(count):
        pred = draw(predicates(draw(coordinates(dim)), SCENARIO_KINDS))
        inner_center, inner_size = pred.inner_cube()
        grow = draw(st.sampled_from((0.0, 1e-15, -1e-15, 1e-9, -1e-9, 0.05, -0.05)))
        c, s = _split(draw, inner_center, inner_size * (1.0 + grow), draw(st.integers(1, 4)))
        preds.append(pred)
        owner += [k] * len(c)
        centers.append(c)
        sizes.append(s)
    order = np.array(draw(st.permutations(range(len(owner)))))  # boxes of a chain need not be adjacent
    return preds, np.array(owner)[order], np.concatenate(centers)[order], np.concatenate(sizes)[order]


def _exactly_inside(pred, centers: np.ndarray, sizes: np.ndarray) -> bool | None:
    """Prop. 3 in rational arithmetic alone, written anew here: the sum's farthest vertex
    against a box, a polytope's rows or a ball (None for other kinds)."""
    P = [sum((Fraction(v) for v in col), Fraction(0)) for col in centers.T.tolist()]
    H = [sum((Fraction(v) for v in col), Fraction(0)) / 2 for col in sizes.T.tolist()]
    if isinstance(pred, Box):
        return all(abs(p - Fraction(c)) + h <= Fraction(s) / 2
                   for p, h, c, s in zip(P, H, pred.center, pred.size))
    if isinstance(pred, Polytope):
        return all(sum(Fraction(a) * p + abs(Fraction(a)) * h for a, p, h in zip(row, P, H)) <= Fraction(b)
                   for row, b in zip(pred.A, pred.b))
    if isinstance(pred, Ball):
        return sum((abs(p - Fraction(c)) + h) ** 2 for p, h, c in zip(P, H, pred.center)) <= Fraction(pred.radius) ** 2
    return None


@settings(deadline=None, max_examples=60)
@given(chains())
def test_the_box_sum_tests_decide_as_rational_arithmetic_does(data) -> None:
    preds, owner, centers, sizes = data
    batched = box_sums_in_sets(preds, owner, centers, sizes)
    for k, pred in enumerate(preds):
        one = box_sum_in_set(pred, centers[owner == k], sizes[owner == k])
        assert batched[k] == one
        expected = _exactly_inside(pred, centers[owner == k], sizes[owner == k])
        assert expected is None or one == expected


def test_the_batched_box_sum_test_is_exact_on_cancelling_and_touching_chains() -> None:
    square = Polytope([[1, 0], [-1, 0], [0, 1], [0, -1]], [1, 1, 1, 1])
    ball, box = Ball((16.0, 0.0), 1.0), Box((10.25, 0.0), (1.0, 1.0))
    preds = [square, square, ball, box]
    # 0.1 + 0.2 - 0.3 > 0 touches the face at 1 exactly; 1e-16 more leaves it; float sums of
    # 1e17, 10.3, -1e17 give 16 (in the ball), the exact sum 10.3 (outside); 2**60 cancels exactly.
    centers = np.array([[0.5, 0.0], [0.0, 0.0], [0.5, 0.0], [1e-16, 0.0], [1e17, 0.0], [10.3, 0.0],
                        [-1e17, 0.0], [2.0**60, 0.0], [10.25, 0.0], [-(2.0**60), 0.0]])
    sizes = np.array([[1.0, 1.0], [0.0, 0.0], [1.0, 1.0], [0.0, 0.0], *[[1e-3, 1e-3]] * 6])
    owner = np.array([0, 0, 1, 1, 2, 2, 2, 3, 3, 3])
    assert box_sums_in_sets(preds, owner, centers, sizes) == [True, False, False, True]
    with pytest.raises(ValueError, match="at least one box"):
        box_sums_in_sets([square, ball], np.array([0]), centers[:1], sizes[:1])
    with pytest.raises(ValueError, match="at least one box"):
        box_sum_in_set(square, np.zeros((0, 2)), np.zeros((0, 2)))


@settings(deadline=None, max_examples=100)
@given(st.lists(st.floats(1e-300, 1e300), min_size=1, max_size=12))
def test_a_box_volume_is_numpys_product_to_the_bit(sides) -> None:
    box = Box.from_checked(tuple(0.0 for _ in sides), tuple(sides))
    with np.errstate(over="ignore", under="ignore"):
        expected = float(np.prod(np.asarray(sides)))
    assert box.volume == expected  # also where it overflows to inf


def test_sub_tasks_are_checked_against_their_path_as_before() -> None:
    line = {"name": "line", "dim": 2, "agents": {1: (0, 0), 2: (1, 0), 3: (2, 0)}, "communication": ((1, 2), (2, 3))}
    parent = Task(Always(1, 5), Ball((4.0, 0.0), 1.0), edge=(1, 3), id="far")
    box = Box((2.0, 0.0), (0.5, 0.5))
    good = [Task(Always(1, 5), box, edge=e, id=f"far/{e[0]}-{e[1]}", parent="far", path=(1, 2, 3))
            for e in ((1, 2), (2, 3))]
    s = Scenario(**line, tasks=tuple(good))
    assert [t.id for t in s.tasks] == ["far/1-2", "far/2-3"]
    # a step that is not a communication edge, the second sub-task of the same path again
    bad = [Task(Always(1, 5), box, edge=e, id=f"far/{e[0]}-{e[1]}", parent="far", path=(1, 3))
           for e in ((1, 3), (1, 3))]
    with pytest.raises(ScenarioError, match=r"tasks\[0\].*path step \[1, 3\] is not a communication edge"):
        Scenario(**line, tasks=(bad[0],))
    with pytest.raises(ScenarioError, match=r"tasks\[1\] \(id x\)\.path.*not a step of its path"):
        Scenario(**line, tasks=(good[0], Task(Always(1, 5), box, edge=(2, 1), id="x", parent="far",
                                              path=(1, 2, 3))))
    with pytest.raises(ScenarioError, match="must not repeat agents"):
        Scenario(**line, tasks=(Task(Always(1, 5), box, edge=(1, 2), id="y", parent="far", path=(1, 2, 1)),))
    derived = Scenario(**line, tasks=(parent,)).derive(tasks=tuple(good))
    assert derived.tasks == tuple(good)


def test_the_decomposed_paper_example_is_the_same_in_its_parts(paper: Scenario) -> None:
    d = decompose(paper)
    section = d.scenario.decomposition
    assert section is not None and section == d.info.to_dict()
    for parent, vols in d.info.volumes.items():
        for sub_id, volume in vols.items():
            assert volume == math.prod(d.scenario.task(sub_id).predicate.size)
        assert parent in d.paths
    assert d.info.objective == sum(1.0 / b.volume for b in (t.predicate for t in d.subtasks))
    assert d.witness is not None
    assert all(type(v) is float for pos in d.witness.values() for x in pos.values() for v in x)


def test_proven_tasks_of_a_derivation_are_taken_as_they_are_and_still_have_their_ids_checked() -> None:
    line = {"name": "line", "dim": 2, "agents": {1: (0, 0), 2: (1, 0), 3: (2, 0)}, "communication": ((1, 2), (2, 3))}
    s = Scenario(**line, tasks=(Task(Always(1, 5), Ball((4.0, 0.0), 1.0), edge=(1, 3), id="far"),))
    box = Box((2.0, 0.0), (0.5, 0.5))
    subs = tuple(Task(Always(1, 5), box, edge=e, id=f"far/{e[0]}-{e[1]}", parent="far", path=(1, 2, 3))
                 for e in ((1, 2), (2, 3)))
    assert s.derive(tasks=subs, proven=subs) == s.derive(tasks=subs)
    twice = (subs[0], subs[0])
    with pytest.raises(ScenarioError, match="duplicate task id"):
        s.derive(tasks=twice, proven=twice)
    # what is not proven is checked as before
    off_graph = (Task(Always(1, 5), box, edge=(1, 3), id="far/1-3", parent="far", path=(1, 3)),)
    with pytest.raises(ScenarioError, match=r"path step \[1, 3\] is not a communication edge"):
        s.derive(tasks=off_graph, proven=subs)


@settings(deadline=None, max_examples=60)
@given(st.sampled_from((2, 3)).flatmap(lambda dim: coordinates(dim).flatmap(
    lambda anchor: predicates(anchor, (*SCENARIO_KINDS, "halfspace")))))
def test_a_sets_width_is_the_largest_side_of_its_bounds_to_the_bit(pred) -> None:
    bounds = pred.bounds()
    if bounds is None:
        assert pred.width() is None
    else:
        assert pred.width() == float(np.max(bounds[1] - bounds[0]))
