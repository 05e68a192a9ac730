"""One row writer per relation (docs/architecture.md): a batch writes exactly the rows of its
single relations, and every backend's rows for the same relation accept the same points as
the exact predicate check (Prop. 3 for boxes)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stldecomp.conic import ConicProgram
from stldecomp.decomposition import clarabel_backend, cvxpy_backend, ipopt_backend
from stldecomp.decomposition.problem import BoxInSet, PointInBox, PointInSet, Problem
from stldecomp.geometry import Aff, add_box_in, add_boxes_in, add_point_in, add_points_in
from stldecomp.predicates import Ball, Box, Ellipsoid, Polytope, Predicate
from stldecomp.scenario import Scenario
from strategies import coordinates, predicates

#: Random relations per property (each solves one tiny program per backend).
EXAMPLES: int = 25
#: Points this close to the boundary (in h, a length) are left out: solvers decide them only
#: to their tolerance.
BOUNDARY: float = 1e-4

KINDS = ("ball", "box", "halfspaces", "ellipsoid")


def _dense(prog: ConicProgram) -> tuple[np.ndarray, np.ndarray, tuple]:
    form = prog.standard_form()
    return form.A.toarray(), form.b, form.cones


def _sets(n: int) -> list[Predicate]:
    return [Ball(np.arange(n, dtype=float), 2.0), Box(np.ones(n), np.full(n, 3.0)),
            Polytope(np.vstack([np.eye(n), -np.ones((1, n))]), np.ones(n + 1)),
            Ellipsoid(np.zeros(n), np.diag(np.arange(1.0, n + 1.0)))]


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("kind", range(4))
def test_a_batch_writes_the_rows_of_its_relations_one_by_one(n: int, kind: int) -> None:
    pred = _sets(n)[kind]
    preds = [pred, pred.flip(), pred]
    for batched in (True, False):
        prog = ConicProgram()
        P, S, t = prog.variables(3, n), prog.variables(3, n), prog.variables(3)
        if batched:
            add_boxes_in(prog, preds, [Aff.var(p) for p in P], [Aff.var(s) for s in S], [0.1, 0.2, 0.0], t)
            add_points_in(prog, preds, [Aff.var(p) for p in P], [0.0, 0.1, 0.2])
        else:
            for k in range(3):
                add_box_in(prog, preds[k], Aff.var(P[k]), Aff.var(S[k]), [0.1, 0.2, 0.0][k], int(t[k]))
            for k in range(3):
                add_point_in(prog, preds[k], Aff.var(P[k]), [0.0, 0.1, 0.2][k])
        if batched:
            A1, b1, c1 = _dense(prog)
        else:
            A2, b2, c2 = _dense(prog)
    # the same rows (the order of the blocks may differ) and the same cones
    assert c1 == c2
    assert sorted(map(tuple, np.c_[A1, b1].tolist())) == sorted(map(tuple, np.c_[A2, b2].tolist()))


def _one_relation_problem(rel_kind: str, pred: Predicate, n: int) -> Problem:
    """Variables P (n), S (n), z (n) and one relation between them and ``pred``."""
    s = Scenario("rows", n, {1: tuple([0.0] * n)}, (), ())
    problem = Problem(scenario=s, paths={}, subtasks=[], num_vars=3 * n)
    P, S, z = Aff.var(np.arange(n)), Aff.var(np.arange(n, 2 * n)), Aff.var(np.arange(2 * n, 3 * n))
    rel = {"box": BoxInSet(pred, P, S, 0.0, "box"), "point": PointInSet(pred, z, 0.0, "point"),
           "pib": PointInBox(z, P, S, 0.25, "pib")}[rel_kind]
    problem.relations.append(rel)
    return problem


def _clarabel_accepts(problem: Problem, x0: np.ndarray) -> bool:
    prog = ConicProgram()
    prog.variables(problem.num_vars)
    clarabel_backend.add_relations(prog, problem.relations)
    m = problem.num_vars
    prog.add_eq(np.arange(m), np.arange(m), 1.0, x0)  # the point itself; auxiliaries free
    sol = prog.solve()
    assert sol.status.solved or sol.status.infeasible, sol.status
    return sol.status.solved


def _cvxpy_accepts(problem: Problem, x0: np.ndarray) -> bool:
    import cvxpy as cp

    x = cp.Variable(problem.num_vars)
    x.value = x0
    return all(bool(np.all(c.value(tolerance=1e-9))) for c in cvxpy_backend._constraints(problem, x))


def _ipopt_accepts(problem: Problem, x0: np.ndarray) -> bool:
    import casadi as ca

    x = ca.SX.sym("x", problem.num_vars)
    g = ca.vertcat(*ipopt_backend._constraints(problem, x))
    return bool(np.all(np.asarray(ca.Function("g", [x], [g])(x0)) <= 1e-9))


@settings(max_examples=EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(n=st.sampled_from([2, 3]), rel_kind=st.sampled_from(["box", "point", "pib"]), data=st.data())
def test_every_backend_writes_rows_that_accept_exactly_the_points_the_predicate_accepts(
    n: int, rel_kind: str, data
) -> None:
    pred = data.draw(predicates(np.zeros(n), KINDS))
    P = data.draw(coordinates(n, 4.0))
    S = np.abs(data.draw(coordinates(n, 3.0))) + 0.01
    z = data.draw(coordinates(n, 6.0))
    if rel_kind == "box":
        depth = float(np.min(pred.h(Box(P, S).vertices())))  # Prop. 3
    elif rel_kind == "point":
        depth = float(pred.h(z))
    else:
        depth = float(np.min(0.75 * S / 2.0 - np.abs(z - P)))
    assume(abs(depth) > BOUNDARY)
    problem = _one_relation_problem(rel_kind, pred, n)
    x0 = np.concatenate([P, S, z])
    expected = depth > 0
    assert _clarabel_accepts(problem, x0) == expected
    assert _cvxpy_accepts(problem, x0) == expected
    assert _ipopt_accepts(problem, x0) == expected


@pytest.mark.parametrize("dynamics", [None, "unicycle"])
@pytest.mark.parametrize("held", [False, True])
def test_the_witness_batches_write_the_rows_of_their_relations_one_by_one(dynamics: str | None,
                                                                          held: bool) -> None:
    # The witness writes its relations as PointsInBoxes/PointsInSets runs; given one by one
    # (Problem.each_relation, what cvxpy, IPOPT and the diagnosis see) they must make the
    # same program, row for row (unicycles: the speed links as 2-norm balls).
    from pathlib import Path

    from stldecomp import load_scenario
    from stldecomp.decomposition import plan
    from stldecomp.decomposition.problem import (
        InterleavedBatches,
        PointsInBoxes,
        PointsInSets,
        build_problem,
    )
    from stldecomp.decomposition.witness import add_witness_constraints
    from stldecomp.scenario import DynamicsSpec

    s = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "paper_8_agents.yaml")
    if dynamics is not None:
        s = s.with_dynamics(DynamicsSpec(dynamics))
    problem = build_problem(s, plan(s))
    add_witness_constraints(problem, held=held)
    kinds = (PointsInBoxes, PointsInSets, InterleavedBatches)
    batches = [r for r in problem.relations if isinstance(r, kinds)]
    assert any(isinstance(r, InterleavedBatches) for r in batches)
    singles = problem.each_relation()
    assert batches and len(singles) == len(problem.relations) - len(batches) + sum(len(b.relations()) for b in batches)
    assert not any(isinstance(r, kinds) for r in singles)
    progs = []
    for rels in (problem.relations, singles):
        prog = ConicProgram()
        prog.variables(problem.num_vars)
        clarabel_backend.add_relations(prog, rels)
        progs.append(prog.standard_form())
    batched, one_by_one = progs
    assert batched.cones == one_by_one.cones
    assert np.array_equal(batched.b, one_by_one.b)
    assert np.array_equal(batched.A.toarray(), one_by_one.A.toarray())
    # and their tags: every witness relation once; with a point per instant, in the order the
    # witness documents (instant by instant, the kept tasks' before the sub-tasks')
    tags = [r.tag for r in singles if r.tag.startswith("witness")]
    held_tags = [tag for b in batches for part in getattr(b, "batches", (b,)) for tag in part.tags
                 if tag.startswith("witness")]
    assert sorted(tags) == sorted(held_tags) and len(set(tags)) == len(tags)
    if not held:
        keys = [(float(tag.rsplit("t=", 1)[1]), "/" in tag.split()[1]) for tag in tags]
        assert keys == sorted(keys)
