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
path still exists as they are, and decomposes again only the affected tasks: those whose path
or own link was lost, or whose F sub-tasks' instant has passed. Two ways, the first tried first:

* **On the running plan** (:func:`swap_on_plan`, when the caller passes the plan the
  controllers track): the affected tasks get new paths on G_c at t0 and boxes from a tiny
  eq. 12 that also puts the running plan's relative states inside them, with room; the same
  plan, started from x(t0), then certifies the whole new ψ̄, and the controllers go on
  tracking it. Its cost does not grow with the unaffected part of ψ̄ beyond a pass over its
  tasks; the docstring of :func:`swap_on_plan` says why checking the unchanged part
  incrementally is sound.
* **The restricted program**: the kept chains and tasks enter the program as kept tasks (the
  warm start), with a witness and a plan of the whole remaining ψ̄ from x(t0); used when there
  is no running plan or it does not fit (the states are off it, the new paths cannot hold it).

Either result is checked against the remaining ψ (chains restored to their parents), exactly
as at t = 0: by :func:`stldecomp.verify` of the whole for the program, by verify of the
changed part plus the incremental argument for the running plan.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from .communication import Communication, LinkEvent, pair_key
from .errors import StldecompError
from .files import gc_paused
from .plan import Plan
from .scenario import Scenario, edge_key, network_within
from .tasks import TIME_EPS, AgentId, Always, Eventually, Task

if TYPE_CHECKING:
    from .decomposition import Decomposition
    from .verification import Verdict

__all__ = ["PLAN_BOX_ROOMS", "Redecomposition", "network_at", "plan_from", "redecompose",
           "remaining_at", "remaining_task"]

#: Room the running plan keeps inside each new sub-task box on the running-plan path
#: (:func:`swap_on_plan`): the plan's relative state lies in the box shrunk by this fraction
#: of its size, so its depth there is at least fraction * ν/2 in every component. Tried in
#: this order; when none fits, the program path decides.
PLAN_BOX_ROOMS: tuple[float, ...] = (0.25, 0.02)


def remaining_task(task: Task, t0: float, met: bool = False) -> Task | None:
    """What remains of ``task`` at t0, in the frame τ = t - t0; None if nothing does."""
    if _is_over(task, t0, met):
        return None
    return _with_operator(task, _remaining_operator(task.operator, t0))


def _remaining_operator(op: Always | Eventually, t0: float) -> Always | Eventually:
    """G_[a,b] -> G_[max(a - t0, 0), max(b - t0, 0)]; F_[a,b] aiming at t̄ -> F_[a', b'] aiming at
    min(max(t̄, t0) - t0, b'). Built without the operator's checks: a valid interval stays
    valid (0 <= a' <= b', and a' <= t̄' <= b' since a <= t̄), and thousands are made per
    re-decomposition."""
    a, b = max(op.a - t0, 0.0), max(op.b - t0, 0.0)
    out = object.__new__(type(op))
    values = out.__dict__
    values["a"], values["b"] = a, b
    if isinstance(op, Eventually):
        target = max(op.target, t0) - t0
        values["at"] = min(target, b)
    return out


class _Remaining:
    """:func:`remaining_task` at one t0 for many tasks, each task and each operator clipped once.

    Within one re-decomposition the kept tasks of ψ̄ are ψ's own task objects and a chain's
    sub-tasks share their parent's operator: one clipped copy serves all of them (fewer new
    objects, less for the garbage collector). Lives as long as the call that made it (the
    keys are object ids of tasks it holds alive through the scenarios it reads).
    """

    def __init__(self, t0: float) -> None:
        self.t0 = t0
        self._tasks: tuple[dict[int, Task | None], dict[int, Task | None]] = ({}, {})  # by met
        self._operators: dict[int, Always | Eventually] = {}

    def __call__(self, task: Task, met: bool = False) -> Task | None:
        done = self._tasks[met]
        out = done.get(id(task), task)
        if out is not task:
            return out
        out = None
        op = task.operator
        if not (op.b < self.t0 - TIME_EPS or (met and not isinstance(op, Always))):  # _is_over
            clipped = self._operators.get(id(op))
            if clipped is None:
                clipped = self._operators[id(op)] = _remaining_operator(op, self.t0)
            # _with_operator(task, clipped), written out: the one copy per task of ψ and ψ̄
            out = object.__new__(Task)
            values = out.__dict__
            values.update(task.__dict__)
            values["operator"] = clipped
        done[id(task)] = out
        return out


def _is_over(task: Task, t0: float, met: bool = False) -> bool:
    """Whether nothing of ``task`` remains at t0 (:func:`remaining_task` is None)."""
    op = task.operator
    return op.b < t0 - TIME_EPS or (met and not isinstance(op, Always))


def _with_operator(task: Task, op: Always | Eventually) -> Task:
    """``task`` with another (valid) operator: a copy, as ``replace`` would give, without
    running the task's checks again (only the operator changes; thousands of tasks per
    re-decomposition)."""
    return _copied(task, operator=op)


def _copied(task: Task, **values: Any) -> Task:
    """``replace(task, **values)`` for values that Task's checks accept as they are (a valid
    operator, a path as a tuple, a parent id): the same task, without running them again."""
    out = object.__new__(Task)
    out.__dict__.update(task.__dict__)
    out.__dict__.update(values)
    return out


def network_at(model: Communication, states: Mapping[AgentId, Sequence[float]], t0: float,
               horizon: float | None = None) -> Communication:
    """The communication model in force at t0, in the frame τ = t - t0 (events after
    ``horizon``, in that frame, left out).

    If ``model`` passed its checks (:meth:`Communication.validate`) for some agents, so does
    the result, which is not checked again for them: its pairs are ``model``'s, each once;
    its events are the later ones of ``model``, each at a time > 0, and each finds the pairs
    it drops or adds as ``model``'s did (the same switches come before it).
    """
    later = tuple(LinkEvent(e.at - t0, e.drop, e.add) for e in model.events if e.at > t0 + TIME_EPS
                  and (horizon is None or e.at - t0 <= horizon))
    added, dropped = model._switches(t0)
    if model.edges is None:
        off = tuple(tuple(k) for k in dropped)
        out = Communication(None, model.range, later, off=off)  # type: ignore[arg-type]
    else:
        listed = [tuple(e) for e in model.edges]
        if added:
            known = {pair_key(*e) for e in listed}
            listed += [tuple(k) for k in added if k not in known]
        edges = tuple(e for e in listed if pair_key(*e) not in dropped) if dropped else tuple(listed)
        out = Communication(edges, model.range, later)  # type: ignore[arg-type]
    out.__dict__["_passed"] = {(agents, 0.0) for agents, _ in model.__dict__.get("_passed", ())}
    return out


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
    return _remaining_at(scenario, t0, states, set(met), _Remaining(t0))


def _remaining_at(scenario: Scenario, t0: float, states: Mapping[AgentId, Sequence[float]] | None,
                  met_ids: set[str], clip: _Remaining) -> Scenario:
    x = scenario.agents if states is None else {a: states[a] for a in scenario.agent_ids}
    tasks = []
    for task in scenario.tasks:
        rest = clip(task, task.id in met_ids or (task.parent in met_ids))
        if rest is not None:
            tasks.append(_copied(rest, path=None) if rest.parent is not None else rest)
    changes: dict[str, Any] = {}
    if scenario.network is not None:
        horizon = max((t.operator.b for t in tasks), default=0.0) if scenario.network.events else None
        changes["network"] = network_at(scenario.network, x, t0, horizon)
    # Derived from a validated scenario: only the states, the model and the clipped tasks'
    # paths against E_c at t0 are checked again (Scenario.derive).
    return scenario.derive(agents=x, tasks=tuple(tasks), decomposition=None, **changes)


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
    #: ``"running plan"`` (boxes fitted to the plan the controllers track, :func:`swap_on_plan`)
    #: or ``"program"`` (the restricted program with its own witness and plan).
    method: str = "program"
    #: The certificate of the new ψ̄ (in its frame): the running plan from x(t0), or the
    #: program's plan; None when it failed.
    plan: Plan | None = field(default=None, repr=False)
    #: Why the running-plan path did not apply (then the program decided), or "".
    note: str = ""

    def to_dict(self) -> dict[str, object]:
        return {"time": self.time, "tasks": list(self.tasks), "solve_ms": self.solve_ms,
                "verified": self.verified, "reason": self.reason, "method": self.method,
                "failed": [{"task": t, "reason": r} for t, r in self.failed],
                **({"note": self.note} if self.note else {})}


def affected_tasks(psi_rest: Scenario, bar: Scenario, t0: float, met: set[str],
                   clip: _Remaining | None = None) -> tuple[list[str], list[Task]]:
    """Ids of the remaining tasks of ψ whose form in ψ̄ (absolute time) no longer runs at t0,
    and (with ``clip``) what remains of ψ̄ for the remaining tasks, clipped at t0.

    A decomposed task is affected when a link of its chain is not a communication edge at
    t0 (``psi_rest`` holds G_c at t0), or when part of its chain is over while the task is not
    (an F sub-task whose instant has passed); a kept collaborative task when its own link is
    lost. One pass over ψ̄ (the chains that broke, and the clipping) and one over the
    remaining ψ.
    """
    comm = psi_rest._comm_keys  # E_c at t0, as psi_rest.communicates reads it (edges only)
    remaining = psi_rest._index()
    chained: set[str] = set()
    broken: set[str] = set()
    kept: set[str] = set()
    rest: list[Task] = []
    late = t0 - TIME_EPS
    for t in bar.tasks:
        parent = t.parent
        if parent is None:
            kept.add(t.id)
            owner = t.id
        else:
            owner = parent
            chained.add(parent)
            if parent not in broken:
                op = t.operator
                if (frozenset(t.edge) not in comm  # type: ignore[arg-type]
                        or op.b < late or (not isinstance(op, Always) and t.id in met)):  # _is_over
                    broken.add(parent)
        if clip is not None and owner in remaining:
            left = clip(t, t.id in met)
            if left is not None:
                rest.append(left)
    out = []
    for task in psi_rest.tasks:
        tid = task.id
        if tid in chained:
            if tid in broken:
                out.append(tid)
        elif tid not in kept or (task.edge is not None and frozenset(task.edge) not in comm):
            out.append(tid)
    return out, rest


def redecompose(
    original: Scenario,
    bar: Scenario,
    t0: float,
    states: Mapping[AgentId, Sequence[float]],
    met: Iterable[str] = (),
    extra_affected: Iterable[str] = (),
    bar_start: float = 0.0,
    plan: Plan | None = None,
) -> Redecomposition:
    """Re-decompose, at t0 from ``states``, the tasks of ``original`` that ``bar`` no longer serves.

    ``bar`` is the ψ̄ the controllers run, in the frame τ = t - ``bar_start`` (0: absolute
    time); ``met`` the F tasks already met; ``plan`` the plan the controllers track (in the
    frame of ``bar``), which the caller vouches passed :func:`stldecomp.plan.check_plan` on
    ``bar`` (decompose's plan and :func:`~stldecomp.plan.make_plan`'s do).
    Keeps every unaffected chain and kept task, decomposes the affected tasks on G_c at t0,
    and verifies the new ψ̄ exactly against the remaining ψ. With a ``plan`` the affected
    tasks get boxes that the running plan already satisfies and that plan, from x(t0),
    certifies the new ψ̄ (:func:`swap_on_plan`: no witness or plan of the whole remaining ψ̄
    is solved for); when that does not apply (the plan fits no boxes on the new paths, x(t0)
    is too far from it, ...) the restricted program decides, with a witness of the whole
    remaining ψ̄. Never raises for a task that cannot be met: the result names it with the
    reason, and the new ψ̄ leaves it out (the rest still verifies against the remaining ψ
    without it).
    """
    from .decomposition import decompose
    from .verification import verify

    met = set(met)
    started = time.perf_counter()
    # The thousands of small objects made here (clipped tasks, the new ψ̄) triggered about a hundred
    # collections at 1,000 agents (0.03-0.17 s, measured); paused, one follows the block.
    with gc_paused():  # a control step waits for this part (docs/communication.md)
        clip = _Remaining(t0)
        psi_rest = _remaining_at(original, t0, states, met, clip)
        remaining = psi_rest._index()  # the ids of the remaining tasks (kept for psi_rest.task)
        local = t0 - bar_start  # t0 in the frame of bar
        clip_bar = clip if local == t0 else _Remaining(local)
        broken, rest_of_bar = affected_tasks(psi_rest, bar, local, met, clip_bar)
        affected = list(dict.fromkeys([*broken, *(t for t in extra_affected if t in remaining)]))
        note = ""
        if plan is not None and plan.motion is not None:
            # A rest-to-rest profile (double integrators) fixes the motion between an agent's
            # knots from both ends: a new start x(t0) changes it up to the next knot, so the
            # running plan's points after t0 are no longer what was checked.
            note = "the running plan moves on a model's profile, not at constant speed"
        elif plan is not None and (tuple(plan.agents) != psi_rest.agent_ids
                                   or plan.positions.shape[2:] != (psi_rest.dim,)):
            note = "the running plan's agents or dimension differ from the scenario's"
        elif plan is not None:
            running = plan_from(plan, local, states)
            unmet: list[tuple[str, str]] = []
            swapped = swap_on_plan(psi_rest, rest_of_bar, affected, running, unmet, bar=bar)
            if not isinstance(swapped, str) and swapped[1].ok:
                ms = 1000.0 * (time.perf_counter() - started)
                return Redecomposition(t0, tuple(affected), ms, True, swapped[0], swapped[1],
                                       failed=tuple(unmet), method="running plan", plan=running)
            note = swapped if isinstance(swapped, str) else "; ".join(swapped[1].reasons)
    failed: list[tuple[str, str]] = []
    for _ in range(len(affected) + 1):
        keep = [t for t in rest_of_bar if (t.parent or t.id) not in affected
                and (t.parent or t.id) not in {f for f, _ in failed}]
        plain = [replace(t, parent=None, path=None) for t in keep]
        todo = [t for t in psi_rest.tasks if t.id in affected and t.id not in {f for f, _ in failed}]
        problem = psi_rest.with_tasks([*plain, *todo], **network_within(psi_rest, [*plain, *todo]))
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
                return _failure(t0, affected, started, why, failed, note)
            culprit = names[0] if names else next((t.id for t in todo), None)
            if culprit is None:
                return _failure(t0, affected, started, f"{type(exc).__name__}: {exc}", failed, note)
            failed.append((culprit, f"{type(exc).__name__}: {exc}"))
            continue
        parents = {t.id: t for t in keep}
        restored = [parents.get(t.id, t) for t in d.scenario.tasks]
        new_bar = d.scenario.with_tasks(restored)
        served = [t for t in psi_rest.tasks if t.id not in {f for f, _ in failed}]
        target = psi_rest if not failed else psi_rest.with_tasks(served, **network_within(psi_rest, served))
        verdict = verify(target, new_bar, witness=dict(d.witness) if d.witness is not None else None)
        ms = 1000.0 * (time.perf_counter() - started)
        return Redecomposition(t0, tuple(affected), ms, verdict.ok, new_bar if verdict.ok else None,
                               verdict, "" if verdict.ok else "; ".join(verdict.reasons),
                               tuple(failed), d, plan=d.plan if verdict.ok else None, note=note)
    return _failure(t0, affected, started, "no decomposition found", failed, note)


def _failure(t0: float, affected: list[str], started: float, reason: str,
             failed: list[tuple[str, str]], note: str = "") -> Redecomposition:
    return Redecomposition(t0, tuple(affected), 1000.0 * (time.perf_counter() - started), False, None,
                           reason=reason, failed=tuple(failed), note=note)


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


# ------------------------------------------------------------------ on the running plan
def plan_from(plan: Plan, local: float, states: Mapping[AgentId, Sequence[float]]) -> Plan:
    """The running ``plan`` from ``local`` on, in the frame τ = t - local: x(t0) at τ = 0, then
    its own points after t0, bit for bit (the points at or before t0 are left out). For a
    constant-speed plan (``plan.motion`` None: straight lines between points)."""
    keep = plan.times > local + TIME_EPS
    times = np.concatenate([[0.0], plan.times[keep] - local])
    x0 = np.asarray([states[a] for a in plan.agents], dtype=float).reshape(1, len(plan.agents), -1)
    positions = np.concatenate([x0, plan.positions[keep]])
    return Plan(times, plan.agents, positions, plan.speed, plan.speed_margin, plan.depth)


def _grid_index(times: np.ndarray, t: float) -> int | None:
    k = int(np.argmin(np.abs(times - t)))
    return k if abs(float(times[k]) - t) <= TIME_EPS else None


def _span_indices(times: np.ndarray, lo: float, hi: float) -> np.ndarray | None:
    """Indices of the plan instants in [lo, hi], or None if lo or hi is not one of them."""
    if _grid_index(times, lo) is None or _grid_index(times, hi) is None:
        return None
    return np.flatnonzero((times >= lo - TIME_EPS) & (times <= hi + TIME_EPS))


def _new_chains(psi_rest: Scenario, affected: Sequence[str], plan: Plan,
                failed: list[tuple[str, str]]) -> list[Task] | str:
    """New tasks of ψ̄ for the affected tasks, all satisfied by ``plan`` (or why not).

    A task with no path on G_c at t0 is added to ``failed`` with the reason and left out (no
    decomposition on the new graph can meet it).

    A task on a communication edge now is kept as it is. A task to decompose gets the path of
    :func:`stldecomp.graphs.task_paths` on G_c at t0 and one box per path edge from eq. 12
    (the Minkowski sum inside its set, Prop. 3; under a range each box inside the range ball),
    with one more relation per box: the plan's relative states on that edge at every plan
    instant in the task's span lie in the box with the room of :data:`PLAN_BOX_ROOMS` (written
    once, for their bounding box: the same condition component-wise). An F task
    takes as t̄ its aimed-at instant if the plan meets it there, else the plan instant in its
    window where the plan meets it deepest. The program is tiny: no witness, no plan variables.
    """
    from .decomposition import extract, solve
    from .decomposition.links import range_box_relations
    from .decomposition.problem import PointInBox, build_problem
    from .decomposition.scaling import scale_scenario, unit_of, unscale_boxes
    from .errors import DecompositionError
    from .geometry import Aff
    from .graphs import neighbours, path_chooser
    from .plan import unit_h

    times, index = plan.times, {a: k for k, a in enumerate(plan.agents)}
    out: list[Task] = []
    todo: list[Task] = []
    spans: dict[str, np.ndarray] = {}
    choose = None
    paths: dict[str, tuple[AgentId, ...]] = {}
    for task_id in affected:
        task = psi_rest.task(task_id)
        if task.edge is None or psi_rest.communicates(*task.edge):
            out.append(task)  # kept: the plan must meet it (checked with the new chains)
            continue
        if choose is None:
            choose = path_chooser(psi_rest, neighbours(psi_rest))
        path = choose(task)
        if path is None:
            why = (f"DisconnectedError: task {task_id} joins agents {task.edge[0]} and "
                   f"{task.edge[1]}, but no path of communication edges connects them on G_c at t0")
            failed.append((task_id, why))
            continue
        op = task.operator
        if isinstance(op, Eventually):
            window = np.flatnonzero((times >= op.a - TIME_EPS) & (times <= op.b + TIME_EPS))
            if window.size == 0:
                return f"no plan instant in the window of {task_id}"
            i, j = index[task.edge[0]], index[task.edge[1]]
            depth = unit_h(task.predicate, plan.positions[window, j] - plan.positions[window, i])
            aimed = np.flatnonzero(np.abs(times[window] - op.target) <= TIME_EPS)
            best = aimed[0] if aimed.size and depth[aimed[0]] > 0.0 else int(np.argmax(depth))
            pick = int(window[best])
            # the instant picked, within TIME_EPS of the window, kept inside it (an instant
            # 1.8e-15 before a window [a, a] made Eventually refuse at = 0.0)
            task = replace(task, operator=Eventually(op.a, op.b, at=min(max(float(times[pick]), op.a), op.b)))
            ks = np.asarray([pick])
        else:
            found = _span_indices(times, *task.active_interval)
            if found is None:
                return f"the plan has no instant at the ends of {task_id}'s interval"
            ks = found
        spans[task.id] = ks
        paths[task.id] = tuple(path)
        todo.append(_copied(task, path=tuple(path)))
    if not todo:
        return out
    # The tasks to decompose on G_c at t0 (their own edges are no links there; the paths' links
    # are), for the unit of eq. 12 and the program (which read the tasks, dim and max_distance).
    sub = psi_rest.derive(tasks=tuple(todo), name="swap", decomposition=None, **network_within(psi_rest, todo))
    unit = unit_of(sub)
    if unit != 1.0:  # rescaled: only the agents and links of the paths, not the whole team
        agents = list(dict.fromkeys(a for p in paths.values() for a in p))
        edges = list(dict.fromkeys(edge_key(r, s) for p in paths.values() for r, s in itertools.pairwise(p)))
        sub = Scenario(name="swap", dim=psi_rest.dim, agents={a: psi_rest.agents[a] for a in agents},
                       communication=tuple(tuple(e) for e in edges),  # type: ignore[misc]
                       tasks=tuple(todo), max_distance=psi_rest.max_distance)
    work = sub if unit == 1.0 else scale_scenario(sub, 1.0 / unit)
    model = psi_rest.network
    R = None if model is None or model.range is None else model.range
    rooms: dict[str, float] = {}
    bounds: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for task in todo:
        route = paths[task.id]
        at = plan.positions[spans[task.id]]
        # the plan's relative states on each path edge (r, s) at the span's instants
        e = at[:, [index[a] for a in route[1:]]] - at[:, [index[a] for a in route[:-1]]]  # (K, L, n)
        high, low = e.max(axis=0), e.min(axis=0)
        room = _room(task, high, low, R)
        if room is None:
            return f"the running plan fits no boxes on the new path of {task.id}"
        rooms[task.id] = room
        bounds[task.id] = (high, low)
    problem = build_problem(work, paths)
    if R is not None:
        range_box_relations(problem, R / unit)
    # Every plan point in a box with room f: |e - p| <= (1 - f) ν/2 at each of them is,
    # component-wise, |m - p| + w/2 <= (1 - f) ν/2 for their bounding box (centre m, sides w):
    # |m - p| <= (1 - f)(ν - w/(1 - f))/2 per box, written as one relation per room over all
    # the boxes with that room (the same rows, in the same order, as one relation per box).
    by_room: dict[float, list[str]] = {}
    for parent in paths:
        by_room.setdefault(rooms[parent], []).append(parent)
    for room, parents in by_room.items():
        chain = [st for parent in parents for st in problem.chain(parent)]
        highs = np.concatenate([bounds[parent][0] for parent in parents]) / unit  # (boxes, n)
        lows = np.concatenate([bounds[parent][1] for parent in parents]) / unit
        mids, shrink = ((highs + lows) / 2.0).reshape(-1), (-(highs - lows) / (1.0 - room)).reshape(-1)
        dim = mids.size
        p = np.concatenate([st.p for st in chain]).astype(np.int64).reshape(-1, 1)
        nu = np.concatenate([st.nu for st in chain]).astype(np.int64).reshape(-1, 1)
        ones, zeros = np.ones((dim, 1)), np.zeros(dim)
        problem.relations.append(PointInBox(Aff(np.zeros((dim, 0), np.int64), np.zeros((dim, 0)), mids),
                                            Aff(p, ones, zeros), Aff(nu, ones, shrink),  # ν - w/(1 - f)
                                            room, "plan in the new boxes", tuple(parents)))
    result = solve(problem)
    if not result.solved:
        return f"the boxes that hold the running plan were not found ({result.raw_status})"
    try:
        extracted = extract(problem, result)
    except DecompositionError as exc:
        return str(exc)
    boxes = unscale_boxes(extracted.boxes, unit) if unit != 1.0 else extracted.boxes
    chains = [Task(st.operator, boxes[st.id], edge=st.edge, id=st.id, parent=st.parent, path=st.path)
              for st in problem.subtasks]
    return out + chains


#: Extra size, relative to the task's set, of the smallest boxes tested by :func:`_room`
#: (the program needs boxes with volume, strictly inside).
ROOM_SLACK: float = 1e-6


def _room(task: Task, high: np.ndarray, low: np.ndarray, R: float | None) -> float | None:
    """The first room of :data:`PLAN_BOX_ROOMS` with which boxes on the task's new path can
    hold the plan, whose relative states on path edge k (at the instants of the task's span)
    lie between ``low[k]`` and ``high[k]``.

    Those states span a box with centre m_k and sides s_k; a box that holds them with room f
    (|e - p| <= (1 - f) ν/2) contains the box H(m_k, s_k / (1 - f)), so their Minkowski sum
    contains H(Σ m_k, Σ s_k / (1 - f)). Those smallest boxes fit (in the task's set, under a
    range each in the range ball) exactly when some boxes do: an exact test per room, and no
    infeasible program is ever solved.
    """
    from .communication import RANGE_MARGIN
    from .decomposition.problem import set_scale
    from .exact import box_sum_in_set
    from .predicates import Ball

    mid = (high + low) / 2.0
    span = high - low
    slack = ROOM_SLACK * set_scale(task.predicate)
    ball = None if R is None else Ball(np.zeros(mid.shape[1]), (1.0 - RANGE_MARGIN) * R)
    for room in PLAN_BOX_ROOMS:
        sizes = span / (1.0 - room) + slack
        if not box_sum_in_set(task.predicate, mid, sizes):
            continue
        if ball is not None and not all(box_sum_in_set(ball, mid[k:k + 1], sizes[k:k + 1])
                                        for k in range(len(mid))):
            continue
        return room
    return None


def _holds_at_start(tasks: Sequence[Task], plan: Plan) -> tuple[bool, float]:
    """Every task required at τ = 0 holds at x(t0) = the plan's first point, exactly; with the
    least ĥ there when one does not (NaN when all hold: then only the exact test runs)."""
    from .exact import points_in_sets
    from .plan import unit_h

    index = {a: k for k, a in enumerate(plan.agents)}
    x0 = plan.positions[0]
    items = []
    for task in tasks:
        op = task.operator
        # required at 0: G from a = 0, F aiming at t̄ = 0 (a <= t̄, so a > 0 rules out both)
        if op.a > TIME_EPS or (isinstance(op, Eventually) and op.target > TIME_EPS):
            continue
        head = x0[index[task.agents[-1]]][None, :]
        tail = x0[index[task.agents[0]]][None, :] if task.edge is not None else None
        items.append((task.predicate, head, tail))
    if not items or points_in_sets(items):
        return True, float("nan")
    least = min(float(unit_h(pred, head - (0.0 if tail is None else tail))[0])
                for pred, head, tail in items)
    return False, least


def _links_in_range(bar: Scenario, plan: Plan) -> str:
    """Every relied-on link of ``bar`` within R at every plan instant up to its last task; '' if so."""
    from .graphs import relied_links

    model = bar.network
    if model is None or model.range is None:
        return ""
    index = {a: k for k, a in enumerate(plan.agents)}
    relied = list(relied_links(bar).values())
    if not relied:
        return ""
    i = np.asarray([index[r[0]] for r in relied])
    j = np.asarray([index[r[1]] for r in relied])
    last = np.asarray([r[2] for r in relied])
    d = np.linalg.norm(plan.positions[:, j] - plan.positions[:, i], axis=2)  # (K, links)
    due = plan.times[:, None] <= last[None, :] + TIME_EPS
    bad = np.argwhere(due & (d > model.range))
    if bad.size:
        k, m = bad[0]
        return (f"link [{relied[m][0]}, {relied[m][1]}] beyond range R = {model.range:g} at the "
                f"running plan at τ = {plan.times[k]:g}")
    return ""


def swap_on_plan(psi_rest: Scenario, rest_of_bar: Sequence[Task], affected: Sequence[str],
                 plan: Plan, failed: list[tuple[str, str]] | None = None,
                 bar: Scenario | None = None) -> tuple[Scenario, Verdict] | str:
    """The new ψ̄ on the running plan, and its verdict against the remaining ψ; or why not.

    ``plan`` is :func:`plan_from` of the plan the controllers track, which passed
    :func:`stldecomp.plan.check_plan` on the running ψ̄ (ψ̄_old); ``rest_of_bar`` is what
    remains of ψ̄_old (in the frame τ), ``affected`` the tasks to decompose again. The new ψ̄
    keeps ``rest_of_bar`` for every other task and gives the affected ones boxes that the
    plan already satisfies (:func:`_new_chains`), so that the *same* plan, started from
    x(t0), certifies the whole new ψ̄ and the controllers can keep tracking it. An affected
    task without a path on G_c at t0 is named in ``failed`` and left out; the verdict is then
    against the remaining ψ without it, as for the program (:func:`redecompose`). ``bar``,
    when given, is ψ̄_old itself: its tasks, clipped, are not validated again as tasks of the
    new ψ̄ (:meth:`stldecomp.scenario.Scenario.derive`; the result is the same).

    **Why checking less than the whole ψ̄ is sound.** :func:`stldecomp.verify` of the new ψ̄
    against the remaining ψ with this plan as certificate would check (1) soundness of every
    chain (Lemma 1), (2) every remaining task accounted for, (3) the plan: every task of ψ̄
    at every plan instant of its span, exactly, and the speed bound between instants. Here:

    * the affected tasks' new chains, and the affected tasks kept on a link, go through
      :func:`stldecomp.verification.verify_changed`: 1 and 2 for them exactly as verify checks
      them (Lemma 1 per chain), and 3 for them: the plan starts at x(t0) and holds each of
      them at every plan instant of its span, exactly, with depth > 0;
    * every other chain and kept task is a task of ψ̄_old with its interval clipped at t0 the
      same way as its parent (:func:`remaining_task`): the boxes, edges and path are ψ̄_old's,
      which passed (1) against the same parent sets, and clipping parent and chain alike keeps
      eq. 10; (2) is checked here for every remaining task (kept unchanged or with a chain);
    * (3) for those tasks: at every instant τ > 0 the plan's points are ψ̄_old's plan's points
      bit for bit (:func:`plan_from`), at which every such task was checked exactly when that
      plan was accepted (a task's span after t0 is a sub-span of its old span, and its end
      points are plan instants); the only new point is x(t0) at τ = 0, and every task
      required at τ = 0 is checked there exactly (:func:`_holds_at_start`); by convexity of
      each set of the plan's relative states (plan.py), the segment from x(t0) to the next
      point then also holds. So (3) holds for every task of ψ̄.
    * the speed: the plan's steps after its first one join the running plan's own points,
      bit for bit, consecutive there too, over the same spans of time (renamed τ = t - t0);
      the running plan passed check_plan's speed test, every agent at most v Δt per step,
      when it was accepted (the caller vouches: decompose's plan, or the plan of an earlier
      swap, which this argument covered). The only new step is the first, from x(t0) to the
      next point, and it is checked exactly for every agent (:func:`_first_step_ok`). So the
      plan is a certificate of the whole ψ̄: ψ̄ is satisfiable from x(t0) at the speed bound
      and free of conflicts (Def. 2).
    * Under a range, every relied-on link is checked within R at every plan instant up to its
      last task (the plan the controllers track also keeps the links, not only the witness of
      a decomposition) and, since every kept task lies on a link of G_c at t0, within range
      at x(t0); the new boxes lie in the range ball (checked by verify).
    """
    from .verification import Verdict, _same_task, verify_changed

    affected_set = set(affected)
    # One pass over what remains of ψ̄_old: the unchanged tasks by the task they serve, and
    # where (in their order) the block of each affected task goes.
    unchanged: list[Task] = []
    by_parent: dict[str, list[Task]] = {}
    slots: list[tuple[int, str]] = []
    for t in rest_of_bar:
        owner = t.parent or t.id
        if owner in affected_set:
            if not slots or slots[-1][1] != owner:
                slots.append((len(unchanged), owner))
            continue
        unchanged.append(t)
        mine = by_parent.get(owner)
        if mine is None:
            by_parent[owner] = [t]
        else:
            mine.append(t)
    kept_ok, start_depth = _holds_at_start(unchanged, plan)  # the least ĥ if not
    if not kept_ok:
        return f"a task required at t0 does not hold at the states x(t0) (ĥ = {start_depth:.3g})"
    failed = [] if failed is None else failed
    new = _new_chains(psi_rest, affected, plan, failed)
    if isinstance(new, str):
        return new
    lost = {f for f, _ in failed}
    comm = psi_rest._comm_keys  # E_c at t0, as psi_rest.communicates reads it
    for task in psi_rest.tasks:
        if task.id in affected_set:
            continue
        mine = by_parent.get(task.id)
        if not mine:
            return f"{task.id} is not served by the running ψ̄"
        for t in mine:
            if t.edge is not None and frozenset(t.edge) not in comm:
                return f"{task.id} relies on a link lost at t0"
        if len(mine) == 1 and mine[0].parent is None:
            # (the same object when ψ̄ kept ψ's task: both clipped once, by _Remaining)
            if mine[0] is not task and not _same_task(mine[0], task):
                return f"{task.id} differs from its form in the running ψ̄"
            continue
        a, b = task.interval
        for t in mine:
            if t.operator is task.operator and not task.is_eventually and t.parent == task.id:
                continue  # a G chain clipped with its parent (one operator, by _Remaining)
            lo, hi = t.interval
            follows = (t.interval == task.interval if not task.is_eventually
                       else lo == hi and a - TIME_EPS <= lo <= b + TIME_EPS)
            if t.parent != task.id or not follows:
                return f"the chain of {task.id} does not follow its clipped interval"
    fresh: dict[str, list[Task]] = {}
    for t in new:
        fresh.setdefault(t.parent or t.id, []).append(t)
    # ψ̄_old's order, each affected task's new block where its old one was (first place),
    # those that had none (newly served) at the end.
    tasks: list[Task] = []
    placed: set[str] = set()
    start = 0
    for at, owner in slots:
        if owner in placed:
            continue
        tasks += unchanged[start:at]
        start = at
        tasks += fresh.get(owner, ())
        placed.add(owner)
    tasks += unchanged[start:]
    tasks += [t for owner, ts in fresh.items() if owner not in placed for t in ts]
    # The unchanged tasks are ψ̄_old's (``bar``), clipped: not checked again (Scenario.derive).
    new_bar = psi_rest.derive(tasks=tasks, name=f"{psi_rest.name}-decomposed", decomposition=None,
                              known=() if bar is None else (bar,), **network_within(psi_rest, tasks))
    parents = [psi_rest.task(a) for a in affected if a not in lost]
    # The changed tasks, exactly as verify checks them, with the plan as their certificate.
    sub = (verify_changed(psi_rest, new_bar, parents, new, plan) if parents
           else Verdict(True, (), ("no task of ψ̄ changed",)))
    reasons = list(sub.reasons)
    for why in (_first_step_ok(plan), _links_in_range(new_bar, plan)):
        if why:
            reasons.append(why)
    checked = [*sub.checked,
               (f"the {len(unchanged)} unchanged tasks of ψ̄ are the running ψ̄'s, clipped at t0; "
                f"those required at t0 hold at x(t0) exactly; the "
                f"running plan from x(t0) certifies every instant after t0 (swap_on_plan)")]
    return new_bar, Verdict(not reasons, tuple(reasons), tuple(checked), sub.notes)


def _first_step_ok(plan: Plan) -> str:
    """Every agent's first step, from x(t0) to the plan's next point, at most v Δτ (∞-norm), as
    check_plan asks; '' if so.

    The later steps are the running plan's own: the same points, bit for bit, one after
    the other over the same spans of time (only renamed τ = t - t0), which passed
    check_plan's speed test when that plan was accepted (:func:`swap_on_plan`).
    """
    if len(plan.times) < 2:
        return ""
    step = np.max(np.abs(plan.positions[1] - plan.positions[0]), axis=1)  # (N,)
    bad = np.flatnonzero(step > plan.speed * (plan.times[1] - plan.times[0]))
    if bad.size:
        i = int(bad[0])
        return (f"agent {plan.agents[i]} cannot reach the running plan: faster than v = "
                f"{plan.speed:g} between τ = {plan.times[0]:g} and τ = {plan.times[1]:g}")
    return ""
