"""Link maintenance, events and online re-decomposition during a run (docs/communication.md)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stldecomp import Always, Ball, Scenario, Task, cli, decompose, simulate, verify
from stldecomp.communication import Communication, LinkEvent
from stldecomp.errors import StldecompError
from stldecomp.graphs import relied_links
from stldecomp.plan import check_plan
from stldecomp.replanning import redecompose, remaining_at, remaining_task
from stldecomp.scenario import load_scenario
from stldecomp.tasks import Eventually
from strategies import scenarios

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_the_remaining_task_is_clipped_to_what_is_left():
    g = Task(Always(10, 15), Ball((0.0, 0.0), 1.0), agent=1)
    f = Task(Eventually(10, 15, at=11), Ball((0.0, 0.0), 1.0), agent=1)
    assert remaining_task(g, 12.0).interval == (0.0, 3.0)  # in progress: from now on
    assert remaining_task(g, 16.0) is None  # over
    assert remaining_task(g, 4.0).interval == (6.0, 11.0)  # ahead: shifted
    assert remaining_task(f, 12.0, met=True) is None  # already met
    rest = remaining_task(f, 12.0)
    assert rest.interval == (0.0, 3.0) and rest.operator.at == 0.0  # its instant passed: now


def test_the_paper_example_recovers_from_losing_link_1_4_inside_its_task():
    s = load_scenario(EXAMPLES / "paper_link_loss.yaml")
    run = simulate(s, dt=0.1)
    m = run.metrics
    assert [e["links"] for e in m.events] == [[[1, 4]]] and m.events[0]["seen_at"] == 12.0
    (red,) = m.redecompositions
    assert red["time"] == 12.0 and red["tasks"] == ["phi_43"] and red["verified"]
    assert red["method"] == "running plan"  # the witness controller's plan is kept
    assert m.rho_psi > 0 and m.communication_ok
    # the new ψ̄ (from t = 12) no longer uses the lost link
    last = run.metrics.subtasks
    assert any(k.startswith("phi_43/") and k.endswith("@12") for k in last)
    assert not any("4-1@12" in k or "1-4@12" in k for k in last)


def test_redecompose_from_the_states_at_the_loss_verifies_against_the_remaining_task():
    s = load_scenario(EXAMPLES / "paper_link_loss.yaml")
    d = decompose(s)
    x = {a: np.asarray(d.witness[10.0][a]) if a in d.witness[10.0] else np.asarray(s.agents[a])
         for a in s.agent_ids}
    red = redecompose(s, d.scenario, 12.0, x)
    assert red.verified and red.tasks == ("phi_43",)
    # the public API says the same
    again = decompose(s, t0=12.0, states=x)
    assert verify(s, again.scenario, t0=12.0, states=x, witness=again.witness).ok
    # and a ψ̄ that still uses the lost link does not verify from t = 12
    stale = remaining_at(d.scenario, 12.0, x)
    assert not verify(s, replace(stale, name="stale"), t0=12.0, states=x, conflicts=False).ok


def _served(s, t, x, red):
    """What remains of ψ at t from x, less the tasks the re-decomposition names as impossible."""
    rest = remaining_at(s, t, x)
    failed = {f for f, _ in red.failed}
    return rest.with_tasks([u for u in rest.tasks if u.id not in failed]) if failed else rest


def _on_plan(d, t):
    return {a: tuple(p) for a, p in zip(d.plan.agents, d.plan.position(t))}


def test_a_loss_is_answered_on_the_running_plan_and_the_whole_verifier_agrees():
    s = load_scenario(EXAMPLES / "paper_link_loss.yaml")
    d = decompose(s)
    x = _on_plan(d, 12.0)
    red = redecompose(s, d.scenario, 12.0, x, plan=d.plan)
    assert red.method == "running plan" and red.verified and red.tasks == ("phi_43",)
    chain = [t for t in red.scenario.tasks if t.parent == "phi_43"]
    assert [t.edge for t in chain] == [(4, 6), (6, 5), (5, 1), (1, 3)]  # around the lost link
    # The same plan, from x(12), satisfies the whole new ψ̄ exactly, and the whole verifier
    # (every task of the remaining ψ, no shortcut) accepts it.
    assert check_plan(red.scenario, red.plan).ok
    assert np.array_equal(red.plan.positions[1:], d.plan.positions[d.plan.times > 12.0])  # bit for bit
    whole = verify(remaining_at(s, 12.0, x), red.scenario, witness=red.plan)
    assert whole.ok, whole.reasons
    # the plan keeps room inside every new box (PLAN_BOX_ROOMS), not just touching it
    assert check_plan(red.scenario.with_tasks(chain), red.plan).depth > 0.1


def test_a_swap_whose_new_tasks_end_before_a_later_event_verifies():
    # A later scripted event (τ = 8) after the end of the changed task φ_43 (τ = 3): the
    # check of the changed part and the program of the new boxes are scenarios of fewer
    # tasks, which leave that event out (a scenario refuses events beyond its horizon).
    s = load_scenario(EXAMPLES / "paper_link_loss.yaml")
    s = replace(s, network=replace(s.network, events=(*s.network.events, LinkEvent(20.0, drop=((6, 7),)))))
    d = decompose(s)
    x = _on_plan(d, 12.0)
    red = redecompose(s, d.scenario, 12.0, x, plan=d.plan)
    assert red.method == "running plan" and red.verified, (red.note, red.reason)
    assert [e.at for e in red.scenario.network.events] == [8.0]  # the new ψ̄ keeps it
    assert verify(remaining_at(s, 12.0, x), red.scenario, witness=red.plan).ok


def test_states_off_the_running_plan_fall_back_to_the_program():
    s = load_scenario(EXAMPLES / "paper_link_loss.yaml")
    d = decompose(s)
    # Agent 6 far off its plan: the running tasks phi_64, phi_65 (G[10,15]) fail at x(12), so
    # the running plan cannot certify anything from these states; nothing is swapped on it.
    bad = dict(_on_plan(d, 12.0))
    bad[6] = (bad[6][0] + 50.0, bad[6][1])
    red = redecompose(s, d.scenario, 12.0, bad, plan=d.plan)
    assert red.method == "program" and "does not hold at the states x(t0)" in red.note
    assert not red.verified and red.failed  # the program cannot undo it either, and says so
    # the whole team 2 off its plan just before the next plan point (t = 15): every running
    # task is on a relative state and still holds, but the plan's next point is out of reach
    # (v = 10 for 0.1 s), so the program decides
    x = _on_plan(d, 14.9)
    far = {a: (p[0] + 2.0, p[1]) for a, p in x.items()}
    red = redecompose(s, d.scenario, 14.9, far, plan=d.plan)
    assert red.method == "program" and "cannot reach the running plan" in red.note, red.note
    # a plan of other agents is not used at all
    other = replace(d.plan, agents=tuple(reversed(d.plan.agents)))
    red = redecompose(s, d.scenario, 12.0, _on_plan(d, 12.0), plan=other)
    assert red.method == "program" and "agents" in red.note and red.verified


def test_the_speed_check_of_a_swap_reads_only_the_new_first_step():
    from stldecomp.replanning import _first_step_ok, plan_from

    s = load_scenario(EXAMPLES / "paper_link_loss.yaml")
    d = decompose(s)
    x = _on_plan(d, 12.0)
    assert _first_step_ok(plan_from(d.plan, 12.0, x)) == ""
    # agent 3 a little off its plan: its first step, to the plan's next point, needs more than v
    running = plan_from(d.plan, 12.0, x)
    reach = running.speed * (running.times[1] - running.times[0])
    off = dict(x)
    off[3] = (x[3][0] - 1.5 * reach, x[3][1])
    why = _first_step_ok(plan_from(d.plan, 12.0, off))
    assert "agent 3 cannot reach the running plan" in why and "τ = 0" in why, why
    # the steps after it are the running plan's own, checked when it was accepted: a later
    # step is not read again (the plan's points after t0 are bit for bit the running plan's)
    later = replace(running, positions=running.positions.copy())
    later.positions[2:, 0] += 1e3
    assert _first_step_ok(later) == ""


def test_the_check_of_the_changed_part_rejects_what_the_whole_verifier_rejects():
    from stldecomp.predicates import Box
    from stldecomp.verification import verify_changed

    s = load_scenario(EXAMPLES / "paper_link_loss.yaml")
    d = decompose(s)
    x = _on_plan(d, 12.0)
    red = redecompose(s, d.scenario, 12.0, x, plan=d.plan)
    rest = remaining_at(s, 12.0, x)
    parent = rest.task("phi_43")
    chain = [t for t in red.scenario.tasks if t.parent == "phi_43"]
    assert verify_changed(rest, red.scenario, [parent], chain, red.plan).ok

    def both(bar, changed, plan=red.plan):
        part = verify_changed(rest, bar, [parent], changed, plan)
        whole = verify(rest, bar, witness=plan)
        assert not part.ok and not whole.ok
        return " ".join(part.reasons)

    # a box moved out: the Minkowski sum leaves the set (Lemma 1)
    box = chain[1].predicate
    moved = replace(chain[1], predicate=Box(np.add(box.center, 50.0), box.size))
    bad = [moved if t is chain[1] else t for t in chain]
    others = [t for t in red.scenario.tasks if t.parent != "phi_43"]
    assert "phi_43" in both(red.scenario.with_tasks([*others, *bad]), bad)
    # a sub-task left out: the chain no longer runs from 4 to 3
    short = chain[:-1]
    assert "path" in both(red.scenario.with_tasks([*others, *short]), short)
    # the plan leaves a new box at an instant after t0: it is no certificate of ψ̄ (the whole
    # plan check says so too; verify would then look for another plan, but the controllers
    # track this one, so a swap needs this one to hold)
    lo, hi = chain[0].interval
    k = int(np.flatnonzero((red.plan.times > lo) & (red.plan.times <= hi))[0])
    off = replace(red.plan, positions=red.plan.positions.copy())
    off.positions[k:, list(red.plan.agents).index(6)] += 5.0
    part = verify_changed(rest, red.scenario, [parent], chain, off)
    assert not part.ok and "plan fails the changed tasks" in part.reasons[0]
    assert not check_plan(red.scenario, off, speed=False).ok
    # a plan that does not start at the states x(t0)
    start = replace(red.plan, positions=red.plan.positions.copy())
    start.positions[0, 0] += 0.5
    assert "initial states" in " ".join(verify_changed(rest, red.scenario, [parent], chain, start).reasons)


def test_a_loss_that_disconnects_a_task_names_it_and_exits_1(tmp_path, capsys):
    text = """\
name: cut
dim: 2
agents: {1: [0, 0], 2: [1, 0], 3: [2, 0]}
communication:
  edges: [[1, 2], [2, 3]]
  events:
    - {at: 2.0, drop: [[2, 3]]}
tasks:
  - {id: far, edge: [1, 3], always: [1, 5], ball: {center: [2, 0], radius: 0.5}}
  - {id: near, edge: [1, 2], always: [1, 5], ball: {center: [1, 0], radius: 0.5}}
"""
    path = tmp_path / "cut.yaml"
    path.write_text(text)
    run = simulate(load_scenario(path), dt=0.1)
    (u,) = run.metrics.unserved
    assert u["task"] == "far" and u["time"] == 2.0 and "path" in u["reason"]
    assert run.metrics.tasks["near"] > 0 and not run.metrics.communication_ok
    assert "UNSERVED: task far" in run.summary()
    assert cli.main(["simulate", str(path), "--out", str(tmp_path / "run"), "--dt", "0.1"]) == 1
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["unserved"][0]["task"] == "far" and metrics["communication_ok"] is False
    assert (tmp_path / "run" / "communication.png").stat().st_size > 0  # G_c after the event
    assert (tmp_path / "run" / "links.png").stat().st_size > 0


@pytest.mark.parametrize("name", ["drones_relay_2d", "drones_ring_2d", "drones_stairs_3d"])
def test_range_limited_drone_missions_keep_every_relied_link_in_range(name):
    s = load_scenario(EXAMPLES / f"{name}.yaml")
    assert len(s.agents) == 10 and s.network is not None and 1.5 <= s.network.range <= 3.0
    run = simulate(s)
    ratios = run.metrics.link_ratios
    assert set(ratios) >= {f"{i}-{j}" for i, j, _ in relied_links(run.scenario).values()}
    assert max(ratios.values()) <= 1.0 and run.metrics.rho_psi > 0
    assert run.metrics.max_slack == 0.0 and run.metrics.qp_failures == 0


@st.composite
def losses(draw):
    scenario = draw(scenarios(max_agents=6))
    d = decompose(scenario)
    relied = sorted(relied_links(d.scenario).values(), key=str)
    if not relied:
        return scenario, d, None, 0.0
    i, j, end = draw(st.sampled_from(relied))
    t = draw(st.floats(0.0, max(end, 0.0)))
    return scenario, d, (i, j), t


def test_a_loss_just_before_an_eventually_task_keeps_its_instant_inside_its_window():
    # Found by the test below: at the loss, t = t̄ - 1.8e-15, the remaining F task's window is
    # [1.8e-15, 1.8e-15] and the plan's first instant 0.0 lies within TIME_EPS of it; the new
    # chain's t̄ was that 0.0, which Eventually refused (an internal error).
    t_bar = 11.08631580507845
    s = Scenario(name="edge", dim=3, agents={i: (0.0, 0.0, 0.0) for i in range(1, 7)},
                 communication=((1, 2), (1, 3), (1, 4), (1, 5), (1, 6), (2, 3), (2, 4), (2, 5), (2, 6)),
                 tasks=(Task(Eventually(t_bar, t_bar, at=t_bar), Ball((0.0, 0.0, 0.0), 1.0), edge=(3, 4)),),
                 max_speed=46.666666666666664)
    d = decompose(s)
    t = 11.086315805078447
    lost = replace(s, network=Communication(edges=s.communication, events=(LinkEvent(t, drop=((1, 4),)),)))
    red = redecompose(lost, d.scenario, t, _on_plan(d, t), plan=d.plan)
    assert red.verified and not red.failed
    assert not any(sub.edge is not None and frozenset(sub.edge) == {1, 4} for sub in red.scenario.tasks)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(losses(), st.booleans())
def test_random_link_losses_verify_or_name_the_impossible_task(case, on_plan):
    scenario, d, pair, t = case
    if pair is None:
        return
    t = max(t, 1e-3)
    model = Communication(edges=scenario.communication, events=(LinkEvent(t, drop=(pair,)),))
    try:
        s = replace(scenario, network=model)
    except StldecompError:
        return  # the event time lies beyond the horizon: nothing to lose
    # from the states on the running plan with that plan, or from the initial states without
    x = _on_plan(d, t) if on_plan else dict(s.agents)
    red = redecompose(s, d.scenario, t, x, plan=d.plan if on_plan else None)
    assert red.verified or red.failed or red.reason
    for task_id, reason in red.failed:
        assert task_id in {u.id for u in s.tasks} and reason
    if red.verified:
        assert not any(sub.edge is not None and frozenset(sub.edge) == frozenset(pair)
                       for sub in red.scenario.tasks)
        # whatever way it was found, the whole verifier accepts it with its certificate
        # (against what remains of ψ without the tasks it names as impossible)
        assert verify(_served(s, t, x, red), red.scenario, witness=red.plan).ok


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), fraction=st.floats(0.05, 0.95))
def test_random_link_losses_during_a_run_never_escape(seed, fraction):
    from stldecomp.generate import generate_scenario

    s = generate_scenario(6, dim=2, seed=seed)
    bar = decompose(s).scenario
    relied = sorted(relied_links(bar).values(), key=str)
    if not relied:
        return
    i, j, end = relied[seed % len(relied)]
    at = max(fraction * min(end, s.horizon), 1e-3)
    lossy = replace(s, network=Communication(edges=s.communication, events=(LinkEvent(at, drop=((i, j),)),)))
    run = simulate(lossy, dt=0.2)  # no exception escapes
    m = run.metrics
    assert [e["links"] for e in m.events] == [[[i, j]]]
    for red in m.redecompositions:
        assert red["verified"] or red["failed"] or red["reason"]
    named = {u["task"] for u in m.unserved}
    assert named <= {t.id for t in s.tasks}
    assert m.communication_ok == (not named and all(r["verified"] for r in m.redecompositions))


def test_a_relied_link_leaving_range_triggers_a_re_decomposition():
    from stldecomp.online import OnlineCommunication

    s = Scenario("line", 2, {1: (0.0, 0.0), 2: (1.2, 0.0), 3: (2.4, 0.0)}, Communication(range=1.5),
                 (Task(Always(5, 10), Ball((2.4, 0.0), 0.3), edge=(1, 3), id="far"),))
    bar = decompose(s).scenario
    online = OnlineCommunication.start(s, bar)
    times = np.array([0.0, 1.0, 2.0])
    states = np.array([[s.agents[a] for a in s.agent_ids]] * 3)
    assert online.update(0, times, states) is None  # nothing changed
    states[1, 2] = (3.0, 0.0)  # agent 3 drifts 1.8 from agent 2: the relied-on link 2-3 is lost
    swapped = online.update(1, times, states)  # no other path: the rest goes on without "far"
    assert swapped is not None and not any(t.parent == "far" for t in swapped.tasks)
    (red,) = online.redecompositions
    assert "relied-on links lost: 2-3" in online.triggers[0] and red.tasks == ("far",)
    assert online.unserved["far"]["time"] == 1.0
    states[2] = states[1]
    assert online.update(2, times, states) is None and len(online.redecompositions) == 1  # not again


def test_a_drone_mission_under_a_range_swaps_on_the_running_plan_and_keeps_its_links():
    s = load_scenario(EXAMPLES / "drones_relay_2d.yaml")
    # link 1-2 carries sub-tasks of spread_top and corner; it fails half a second into them
    lossy = replace(s, network=replace(s.network, events=(LinkEvent(10.5, drop=((1, 2),)),)))
    m = simulate(lossy, dt=0.05).metrics
    (red,) = m.redecompositions
    assert red["method"] == "running plan" and red["verified"] and set(red["tasks"]) == {"spread_top", "corner"}
    assert m.communication_ok and m.rho_psi > 0 and m.max_slack == 0.0
    assert max(m.link_ratios.values()) <= 1.0


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), fraction=st.floats(0.0, 1.0), slack=st.floats(1.05, 2.0))
def test_random_losses_under_a_range_on_the_running_plan_agree_with_the_whole_verifier(
        seed, fraction, slack):
    from stldecomp.generate import generate_scenario

    s = generate_scenario(8, dim=2, seed=seed)
    # a range just above the longest listed edge: every link starts in range, some near its edge
    longest = max(float(np.linalg.norm(np.subtract(s.agents[i], s.agents[j]))) for i, j in s.communication)
    try:
        ranged = replace(s, network=Communication(edges=s.communication, range=slack * longest))
        d = decompose(ranged)
    except StldecompError:
        return  # the range makes this mission infeasible: nothing to lose
    relied = sorted(relied_links(d.scenario).values(), key=str)
    if not relied:
        return
    i, j, end = relied[seed % len(relied)]
    at = max(fraction * min(end, ranged.horizon), 1e-3)
    lossy = replace(ranged, network=replace(ranged.network, events=(LinkEvent(at, drop=((i, j),)),)))
    x = _on_plan(d, at)
    red = redecompose(lossy, d.scenario, at, x, plan=d.plan)
    assert red.verified or red.failed or red.reason
    if red.verified:
        whole = verify(_served(lossy, at, x, red), red.scenario, witness=red.plan)
        assert whole.ok, (red.method, whole.reasons)


def test_the_re_decomposition_benchmark_runs_and_every_result_verifies(tmp_path):
    import sys

    sys.path.insert(0, str(EXAMPLES.parent))
    from benchmarks.redecompose import main

    out = tmp_path / "redecompose.json"
    assert main(["--agents", "12", "--repeat", "1", "-o", str(out)]) == 0
    report = json.loads(out.read_text())
    (case,) = report["cases"]
    assert case["agents"] == 12 and case["verified"] and case["full_verify_ok"]
    assert case["program_verified"] and case["method"] in ("running plan", "program")
    assert {"full_s", "redecompose_s", "ratio", "cpu_ratio", "redecompose_first_s"} <= set(case)
    assert len(report["machine"]["load_average_before"]) == 3
