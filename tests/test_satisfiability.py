"""Exact joint satisfiability at the end points (issue 6, beyond the paper)."""

from __future__ import annotations

import numpy as np

from paper_example import paper_scenario
from stldecomp import Always, Ball, Box, Eventually, Polytope, Scenario, Task
from stldecomp.satisfiability import certify, joint_satisfiability


# The set-geometry tests ask Def. 2's question (speed=False): the agents start far from sets
# required at t = 0, which the speed-bound plan (always on) would reject for that reason alone.
def _scenario(tasks, comm=((1, 2), (2, 3), (1, 3)), **kw) -> Scenario:
    return Scenario(name="t", dim=2, agents={1: (0, 0), 2: (1, 0), 3: (0, 1)}, communication=comm,
                    tasks=tuple(tasks), **kw)


def test_the_paper_task_is_satisfiable_with_a_certified_witness() -> None:
    s = paper_scenario()
    r = joint_satisfiability(s)
    assert r.satisfiable and r.depth > 0
    assert certify(s, r.witness) is not None


def test_three_sets_on_one_edge_that_meet_pairwise_only_are_unsatisfiable() -> None:
    """No type 1 conflict (every pair meets), yet the conjunction cannot hold."""
    # unit balls on an equilateral triangle of side 1.9: pairwise distance 1.9 < 2, but the
    # circumradius 1.9/sqrt(3) > 1, so no point lies in all three.
    a = Ball((0.0, 0.0), 1.0)
    b = Ball((1.9, 0.0), 1.0)
    c = Ball((0.95, 1.9 * np.sqrt(3) / 2), 1.0)
    tasks = [Task(Always(0, 5), p, edge=(1, 2), id=name) for name, p in zip("abc", (a, b, c))]
    r = joint_satisfiability(_scenario(tasks), speed=False)
    assert not r.satisfiable
    assert r.instant == 0.0 and set(r.tasks) <= {"a", "b", "c"} and len(r.tasks) >= 2


def test_a_cycle_whose_relative_states_cannot_close_is_unsatisfiable() -> None:
    """e_12 + e_23 + e_31 = 0 (eq. 11) is impossible with these sets: a type 3 pattern."""
    tasks = [Task(Always(2, 4), Box((5, 0), (1, 1)), edge=(1, 2), id="a"),
             Task(Always(3, 6), Box((5, 0), (1, 1)), edge=(2, 3), id="b"),
             Task(Always(0, 9), Box((5, 0), (1, 1)), edge=(3, 1), id="c")]
    r = joint_satisfiability(_scenario(tasks), speed=False)
    assert not r.satisfiable and r.instant == 3.0


def test_disjoint_sets_at_different_times_are_fine() -> None:
    tasks = [Task(Always(0, 2), Ball((3, 0), 1), edge=(1, 2)),
             Task(Always(3, 5), Ball((-3, 0), 1), edge=(1, 2))]
    assert joint_satisfiability(_scenario(tasks), speed=False).satisfiable


def test_eventually_is_tested_at_its_aimed_instant() -> None:
    g = Task(Always(0, 10), Ball((3, 0), 1), edge=(1, 2), id="g")
    f_in = Task(Eventually(2, 12, at=5), Ball((-3, 0), 1), edge=(1, 2), id="f")
    f_out = Task(Eventually(2, 12, at=11), Ball((-3, 0), 1), edge=(1, 2), id="f")
    assert not joint_satisfiability(_scenario([g, f_in]), speed=False).satisfiable
    assert joint_satisfiability(_scenario([g, f_out]), speed=False).satisfiable


def test_speed_bound_links_the_instants() -> None:
    # agent 1 must reach x >= 10 by t = 1 from x = 0: impossible at speed 1, fine at speed 20.
    task = Task(Always(1, 2), Polytope([[-1, 0]], [-10]), agent=1, id="far")
    assert not joint_satisfiability(_scenario([task], max_speed=1.0)).satisfiable
    assert joint_satisfiability(_scenario([task], max_speed=20.0)).satisfiable


def test_a_tampered_witness_is_not_certified() -> None:
    s = paper_scenario()
    r = joint_satisfiability(s)
    t0 = min(r.witness)
    bad = {t: dict(pos) for t, pos in r.witness.items()}
    agent = next(iter(bad[t0]))
    bad[t0][agent] = tuple(np.asarray(bad[t0][agent]) + 100.0)
    assert certify(s, bad) is None
