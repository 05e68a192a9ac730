"""Online re-decomposition: what remains of ψ at a time t0, and a new verified ψ̄ for it.

When G_c changes during a mission (a scripted event, or a link leaving range), the tasks
that relied on a lost link are decomposed again from the current time t0 and states x(t0).

**The remaining task** (:func:`remaining_at`). A scenario in its own time frame τ = t - t0
(so that it starts at τ = 0 from x(t0), like any scenario): a task G_[a,b] already over
(b < t0) is dropped, one in progress (a < t0 <= b) becomes G_[0, b - t0] (it must go on
holding), one ahead is shifted; an F_[a,b] task already met (named in ``met``) is dropped, one
whose window is over is dropped (it failed; the caller reports it), one under way becomes
F_[0, b - t0] aiming at max(t̄, t0) - t0. The communication model is the one in force at t0
(events at or before t0 applied, later ones shifted). Shifting keeps every other part of the
pipeline -- decompose, verify, the plan, the controller -- unchanged: they all start at 0.

**Restricted and warm.** :func:`redecompose` keeps the sub-tasks of every decomposed task whose
path still exists as they are (as kept tasks of the new program), and decomposes again only
the affected tasks: those whose path or own link was lost, or whose F sub-tasks' instant has
passed. The program is then small, and the kept boxes are the warm start. The result is
checked by :func:`stldecomp.verify` against the remaining ψ (chains restored to their
parents), exactly as at t = 0.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from .communication import Communication, LinkEvent, pair_key
from .errors import StldecompError
from .scenario import Scenario
from .tasks import TIME_EPS, AgentId, Always, Eventually, Task

if TYPE_CHECKING:
    from .decomposition import Decomposition
    from .verification import Verdict

__all__ = ["Redecomposition", "network_at", "redecompose", "remaining_at", "remaining_task"]


def remaining_task(task: Task, t0: float, met: bool = False) -> Task | None:
    """What remains of ``task`` at t0, in the frame τ = t - t0; None if nothing does."""
    op = task.operator
    if isinstance(op, Always):
        if op.b < t0 - TIME_EPS:
            return None
        return replace(task, operator=Always(max(op.a - t0, 0.0), max(op.b - t0, 0.0)))
    if met or op.b < t0 - TIME_EPS:
        return None
    target = max(op.target, t0) - t0
    b = max(op.b - t0, 0.0)
    return replace(task, operator=Eventually(max(op.a - t0, 0.0), b, at=min(target, b)))


def network_at(model: Communication, states: Mapping[AgentId, Sequence[float]], t0: float) -> Communication:
    """The communication model in force at t0, in the frame τ = t - t0."""
    later = tuple(LinkEvent(e.at - t0, e.drop, e.add) for e in model.events if e.at > t0 + TIME_EPS)
    added, dropped = model._switches(t0)
    if model.edges is None:
        off = tuple(tuple(k) for k in dropped)
        return Communication(None, model.range, later, off=off)  # type: ignore[arg-type]
    listed = [tuple(e) for e in model.edges]
    listed += [tuple(k) for k in added if all(pair_key(*e) != k for e in listed)]
    edges = tuple(e for e in listed if pair_key(*e) not in dropped)
    return Communication(edges, model.range, later)  # type: ignore[arg-type]


def remaining_at(
    scenario: Scenario,
    t0: float,
    states: Mapping[AgentId, Sequence[float]] | None = None,
    met: Iterable[str] = (),
) -> Scenario:
    """ψ at t0: the remaining tasks from states x(t0), in the frame τ = t - t0 (module doc).

    Sub-tasks keep their ``parent`` but lose their ``path`` (a path may use a link lost at t0;
    :func:`redecompose` decides what to keep).
    """
    met_ids = set(met)
    x = dict(scenario.agents) if states is None else {a: tuple(float(v) for v in states[a])
                                                      for a in scenario.agent_ids}
    tasks = []
    for task in scenario.tasks:
        rest = remaining_task(task, t0, task.id in met_ids or (task.parent in met_ids))
        if rest is not None:
            tasks.append(replace(rest, path=None) if rest.parent is not None else rest)
    network = None
    if scenario.network is not None:
        network = network_at(scenario.network, x, t0)
        horizon = max((t.interval[1] for t in tasks), default=0.0)
        network = replace(network, events=tuple(e for e in network.events if e.at <= horizon))
    return replace(scenario, agents=x, tasks=tuple(tasks), network=network, decomposition=None,
                   communication=scenario.communication if network is None else ())


@dataclass(frozen=True)
class Redecomposition:
    """One online re-decomposition: when, what, how long, and whether it verified.

    ``scenario`` is the new ψ̄ in the frame τ = t - ``time`` (None when it failed);
    ``failed`` names the tasks that no decomposition on the new graph can meet, with the
    reason, and ``dropped`` the tasks left out of the new ψ̄ because of that.
    """

    time: float
    tasks: tuple[str, ...]
    solve_ms: float
    verified: bool
    scenario: Scenario | None
    verdict: Verdict | None = None
    reason: str = ""
    failed: tuple[tuple[str, str], ...] = ()
    decomposition: Decomposition | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, object]:
        return {"time": self.time, "tasks": list(self.tasks), "solve_ms": self.solve_ms,
                "verified": self.verified, "reason": self.reason,
                "failed": [{"task": t, "reason": r} for t, r in self.failed]}


def _chains(bar: Scenario) -> dict[str, list[Task]]:
    out: dict[str, list[Task]] = {}
    for t in bar.tasks:
        if t.parent is not None:
            out.setdefault(t.parent, []).append(t)
    return out


def affected_tasks(psi_rest: Scenario, bar: Scenario, t0: float, met: set[str]) -> list[str]:
    """Ids of the remaining tasks of ψ whose form in ψ̄ (absolute time) no longer runs at t0.

    A decomposed task is affected when a link of its chain is not a communication edge at
    t0 (``psi_rest`` holds G_c at t0), or when part of its chain is over while the task is not
    (an F sub-task whose instant has passed); a kept collaborative task when its own link is
    lost.
    """
    chains = _chains(bar)
    kept = {t.id for t in bar.tasks if t.parent is None}
    out = []
    for task in psi_rest.tasks:
        chain = chains.get(task.id)
        if chain is not None:
            lost = any(not psi_rest.communicates(*s.edge) for s in chain)  # type: ignore[misc]
            over = any(remaining_task(s, t0, s.id in met) is None for s in chain)
            if lost or over:
                out.append(task.id)
        elif task.id not in kept or (task.edge is not None and not psi_rest.communicates(*task.edge)):
            out.append(task.id)
    return out


def redecompose(
    original: Scenario,
    bar: Scenario,
    t0: float,
    states: Mapping[AgentId, Sequence[float]],
    met: Iterable[str] = (),
    extra_affected: Iterable[str] = (),
    bar_start: float = 0.0,
) -> Redecomposition:
    """Re-decompose, at t0 from ``states``, the tasks of ``original`` that ``bar`` no longer serves.

    ``bar`` is the ψ̄ the controllers run, in the frame τ = t - ``bar_start`` (0: absolute
    time); ``met`` the F tasks already met.
    Keeps every unaffected chain and kept task, decomposes the affected tasks on G_c at t0,
    and verifies the new ψ̄ exactly against the remaining ψ. Never raises for a task that
    cannot be met: the result names it with the reason, and the new ψ̄ leaves it out (the
    rest still verifies against the remaining ψ without it).
    """
    from .decomposition import decompose
    from .verification import verify

    met = set(met)
    started = time.perf_counter()
    psi_rest = remaining_at(original, t0, states, met)
    remaining = {t.id for t in psi_rest.tasks}
    local = t0 - bar_start  # t0 in the frame of bar
    affected = list(dict.fromkeys([*affected_tasks(psi_rest, bar, local, met),
                                   *(t for t in extra_affected if t in remaining)]))
    rest_of_bar = [rest for t in bar.tasks if (t.parent or t.id) in remaining
                   and (rest := remaining_task(t, local, t.id in met)) is not None]
    failed: list[tuple[str, str]] = []
    for _ in range(len(affected) + 1):
        keep = [t for t in rest_of_bar if (t.parent or t.id) not in affected
                and (t.parent or t.id) not in {f for f, _ in failed}]
        plain = [replace(t, parent=None, path=None) for t in keep]
        todo = [t for t in psi_rest.tasks if t.id in affected and t.id not in {f for f, _ in failed}]
        problem = psi_rest.with_tasks([*plain, *todo])
        try:
            d = decompose(problem)
        except StldecompError as exc:
            named = [(n.split("/")[0] if "/" in n else n) for n in getattr(exc, "tasks", ())]
            names = [n for n in named if n in affected and n not in {f for f, _ in failed}]
            if named and not names:
                # The kept part of ψ̄ itself cannot go on from these states (the agents are
                # behind it): no choice of new paths helps, and every affected task fails.
                why = f"{type(exc).__name__}: {exc}"
                failed.extend((t.id, why) for t in todo)
                return _failure(t0, affected, started, why, failed)
            culprit = names[0] if names else next((t.id for t in todo), None)
            if culprit is None:
                return _failure(t0, affected, started, f"{type(exc).__name__}: {exc}", failed)
            failed.append((culprit, f"{type(exc).__name__}: {exc}"))
            continue
        parents = {t.id: t for t in keep}
        restored = [parents.get(t.id, t) for t in d.scenario.tasks]
        new_bar = d.scenario.with_tasks(restored)
        target = psi_rest if not failed else psi_rest.with_tasks(
            [t for t in psi_rest.tasks if t.id not in {f for f, _ in failed}])
        verdict = verify(target, new_bar, witness=dict(d.witness) if d.witness is not None else None)
        ms = 1000.0 * (time.perf_counter() - started)
        return Redecomposition(t0, tuple(affected), ms, verdict.ok, new_bar if verdict.ok else None,
                               verdict, "" if verdict.ok else "; ".join(verdict.reasons),
                               tuple(failed), d)
    return _failure(t0, affected, started, "no decomposition found", failed)


def _failure(t0: float, affected: list[str], started: float, reason: str,
             failed: list[tuple[str, str]]) -> Redecomposition:
    return Redecomposition(t0, tuple(affected), 1000.0 * (time.perf_counter() - started), False, None,
                           reason=reason, failed=tuple(failed))


def met_eventually(scenario: Scenario, times: Sequence[float], states: object, upto: int) -> set[str]:
    """Ids of the F tasks of ``scenario`` met robustly (h > 0) at a sample t_k, k < ``upto``,
    inside their window; ``states`` is the (K, N, n) array of the run so far."""
    import numpy as np

    x = np.asarray(states)
    t = np.asarray(times[:upto])
    col = {a: k for k, a in enumerate(scenario.agent_ids)}
    out = set()
    for task in scenario.tasks:
        if not task.is_eventually:
            continue
        a, b = task.interval
        window = np.flatnonzero((t >= a - TIME_EPS) & (t <= b + TIME_EPS))
        if window.size == 0:
            continue
        z = x[window, col[task.agents[0]]]
        if task.edge is not None:
            z = x[window, col[task.edge[1]]] - z
        if np.any(task.predicate.h(z) > 0.0):
            out.add(task.id)
    return out


def shifted_task(task: Task, dt: float) -> Task:
    """``task`` with its interval moved by dt (from the frame of a re-decomposition to absolute time)."""
    op = task.operator
    if isinstance(op, Always):
        return replace(task, operator=Always(op.a + dt, op.b + dt))
    return replace(task, operator=Eventually(op.a + dt, op.b + dt,
                                             None if op.at is None else op.at + dt))


def clipped_until(task: Task, t_end: float) -> Task | None:
    """The part of ``task`` required up to t_end (for the robustness of a ψ̄ that ran until then)."""
    op = task.operator
    if isinstance(op, Always):
        if op.a > t_end + TIME_EPS:
            return None
        return replace(task, operator=Always(op.a, min(op.b, t_end)))
    return task if op.target <= t_end + TIME_EPS else None
