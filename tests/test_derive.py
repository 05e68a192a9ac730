"""Scenario.derive: the derived-scenario path gives what full validation gives (scenario.py).

Online re-decomposition builds its scenarios (the remaining ψ, the new ψ̄) with
:meth:`Scenario.derive`, which re-checks only what changed. These tests compare it with
``dataclasses.replace`` (full validation) on random derivations: equal fields, the same
E_c and stretched links, or the same :class:`ScenarioError`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import Always, Ball, Scenario, Task, decompose
from stldecomp.communication import Communication, LinkEvent, links_at
from stldecomp.errors import ScenarioError, StldecompError
from stldecomp.replanning import network_at, remaining_at, remaining_task
from strategies import scenarios


def _outcome(build):  # type: ignore[no-untyped-def]
    try:
        return build()
    except ScenarioError as exc:
        return exc


def _assert_same(got, expected) -> None:  # type: ignore[no-untyped-def]
    if isinstance(expected, ScenarioError):
        assert isinstance(got, ScenarioError), got
        assert str(got) == str(expected)
        return
    assert not isinstance(got, ScenarioError), got
    assert got == expected
    assert got.communication == expected.communication and got.network == expected.network
    assert got.stretched_links() == expected.stretched_links()
    assert [t.id for t in got.tasks_to_decompose()] == [t.id for t in expected.tasks_to_decompose()]
    for i, j in itertools.combinations(expected.agent_ids, 2):
        assert got.communicates(i, j) == expected.communicates(i, j)


@st.composite
def derivations(draw):  # type: ignore[no-untyped-def]
    """A validated scenario, perhaps its ψ̄, and random changes as a re-decomposition makes them
    (clipped tasks, tasks of ψ̄ with or without their paths, new states, the model at t0),
    plus new tasks, some of them faulty."""
    s = draw(scenarios(max_agents=6))
    model = draw(st.sampled_from(["list", "edges", "range", "edges+range"]))
    if model != "list":
        longest = max([1.0, *(math.dist(s.agents[i], s.agents[j]) for i, j in s.communication)])
        R = draw(st.floats(0.5, 1.5)) * longest if "range" in model else None
        edges = s.communication if "edges" in model else None
        s = replace(s, network=Communication(edges=edges, range=R))
    try:
        bar = decompose(s).scenario
    except StldecompError:
        bar = None  # (a range may make it infeasible)
    used = sorted({st_.edge for st_ in (bar.tasks if bar else ()) if st_.parent}, key=str)
    if s.network is not None and (used or s.communication) and draw(st.booleans()):
        # drop a link, most often one that a path of ψ̄ uses
        pair = draw(st.sampled_from(used or list(s.communication)))
        at = draw(st.floats(0.1, max(s.horizon, 0.2)))
        try:
            s = replace(s, network=replace(s.network, events=(LinkEvent(at, drop=(pair,)),)))
        except ScenarioError:
            pass  # not a link at the start (out of range), or beyond the horizon
    t0 = draw(st.floats(0.0, s.horizon + 1.0))
    x = {a: tuple(v + draw(st.floats(-3.0, 3.0)) for v in s.agents[a]) for a in s.agent_ids}
    if draw(st.sampled_from([False] * 9 + [True])):
        x[s.agent_ids[0]] = (math.nan,) * s.dim  # a fault in the states
    tasks = []
    for task in s.tasks:
        rest = remaining_task(task, t0, draw(st.booleans()))
        if rest is not None and draw(st.integers(0, 4)):
            tasks.append(rest)
    if bar is not None:
        for sub in bar.tasks:
            rest = remaining_task(sub, t0)
            if rest is not None and sub.parent is not None and draw(st.booleans()):
                tasks.append(replace(rest, path=None) if draw(st.booleans()) else rest)
    extra = draw(st.sampled_from(["none"] * 4 + ["fresh", "no id", "duplicate", "bad path", "bad agent"]))
    some = s.tasks[0]
    if extra == "fresh":
        tasks.append(replace(some, predicate=replace(some.predicate), id="fresh"))
    elif extra == "no id":
        tasks.append(replace(some, id=""))
    elif extra == "duplicate" and tasks:
        tasks.append(tasks[0])
    elif extra == "bad path":
        i, j = s.agent_ids[0], s.agent_ids[-1]
        tasks.append(Task(Always(1, 2), Ball((0.0,) * s.dim, 1.0), edge=(i, j), id="far", path=(i, j)))
    elif extra == "bad agent":
        tasks.append(Task(Always(1, 2), Ball((0.0,) * s.dim, 1.0), agent="nobody", id="lost"))
    tasks = draw(st.permutations(tasks))
    changes = {"tasks": tuple(tasks), "decomposition": None}
    if draw(st.booleans()):
        changes["agents"] = x
    if s.network is not None and draw(st.booleans()):
        horizon = max((t.interval[1] for t in tasks), default=0.0)
        changes["network"] = network_at(s.network, x, t0, horizon if draw(st.booleans()) else None)
    if draw(st.booleans()):
        changes["name"] = "derived"
    return s, bar, changes


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(derivations())
def test_a_derived_scenario_equals_the_fully_validated_one(case):
    base, bar, changes = case
    expected = _outcome(lambda: replace(base, **changes))
    got = _outcome(lambda: base.derive(known=() if bar is None else (bar,), **changes))
    _assert_same(got, expected)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(max_agents=6), st.floats(0.0, 30.0), st.integers(0, 2**32 - 1))
def test_the_remaining_task_equals_the_one_built_with_full_validation(s, t0, seed):
    rng = np.random.default_rng(seed)
    x = {a: tuple(float(v) for v in np.asarray(p) + rng.normal(size=s.dim)) for a, p in s.agents.items()}
    lossy = replace(s, network=Communication(edges=s.communication))
    for scenario in (s, lossy):
        got = _outcome(lambda scenario=scenario: remaining_at(scenario, t0, x))
        tasks = tuple(r for t in scenario.tasks if (r := remaining_task(t, t0)) is not None)
        changes = {} if scenario.network is None else {
            "network": network_at(scenario.network, x, t0, max((t.interval[1] for t in tasks), default=0.0)),
            "communication": ()}
        expected = _outcome(lambda scenario=scenario, tasks=tasks, changes=changes: replace(
            scenario, agents=x, tasks=tasks, decomposition=None, **changes))
        _assert_same(got, expected)


def test_derive_hands_other_changes_to_full_validation():
    s = Scenario("two", 2, {1: (0.0, 0.0), 2: (1.0, 0.0)}, ((1, 2),),
                 (Task(Always(1, 2), Ball((1.0, 0.0), 0.5), edge=(1, 2)),))
    assert s.derive(max_speed=3.0) == replace(s, max_speed=3.0)
    with pytest.raises(ScenarioError, match="max_speed"):
        s.derive(max_speed=-1.0)
    with pytest.raises(ScenarioError, match="unknown agent"):
        s.derive(agents={1: (0.0, 0.0), 3: (1.0, 0.0)})  # other ids: full validation


def test_a_clipped_task_whose_path_lost_a_link_is_rejected_as_by_full_validation():
    s = Scenario("line", 2, {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)}, ((1, 2), (2, 3)),
                 (Task(Always(1, 5), Ball((2.0, 0.0), 0.5), edge=(1, 3), path=(1, 2, 3), id="far"),))
    lossy = replace(s, network=Communication(edges=s.communication,
                                             events=(LinkEvent(2.0, drop=((2, 3),)),)))
    clipped = (remaining_task(lossy.tasks[0], 3.0),)
    model = network_at(lossy.network, lossy.agents, 3.0)
    with pytest.raises(ScenarioError, match=r"path step \[2, 3\] is not a communication edge") as full:
        replace(lossy, tasks=clipped, network=model)
    with pytest.raises(ScenarioError) as derived:
        lossy.derive(tasks=clipped, network=model)
    assert str(derived.value) == str(full.value)


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 7), st.booleans(), st.data())
def test_the_model_at_t0_passes_the_checks_it_inherits(n, listed, data):
    # network_at marks its model as checked for the agents the original passed: a fresh copy
    # of it (no remembered checks) passes them in full.
    agents = tuple(range(1, n + 1))
    pairs = list(itertools.combinations(agents, 2))
    edges = tuple(data.draw(st.lists(st.sampled_from(pairs), min_size=1, unique=True))) if listed else None
    events, on = [], set(edges) if listed else set(pairs)
    for k in range(data.draw(st.integers(0, 4))):
        pair = data.draw(st.sampled_from(pairs))
        events.append(LinkEvent(1.0 + k, drop=(pair,)) if pair in on else LinkEvent(1.0 + k, add=(pair,)))
        on ^= {pair}
    model = Communication(edges=edges, range=None if listed else 2.0, events=tuple(events))
    model.validate(agents, 0.0, None)
    x = {a: (float(a), 0.0) for a in agents}
    t0 = data.draw(st.floats(0.0, 6.0))
    horizon = data.draw(st.one_of(st.none(), st.floats(0.0, 6.0)))
    derived = network_at(model, x, t0, horizon)
    fresh = Communication(derived.edges, derived.range, derived.events, off=derived.off)
    assert fresh == derived and "_passed" not in fresh.__dict__
    fresh.validate(agents, 0.0, None)  # raises if the inherited check was wrong
    # and it is the model in force at t0: the same links at every time up to the horizon
    for tau in np.linspace(0.0, 6.0 if horizon is None else horizon, 25):
        assert links_at(derived, x, float(tau)) == links_at(model, x, t0 + float(tau))
