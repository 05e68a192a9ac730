"""Communication during a run: link maintenance, events, online re-decomposition (``simulate``).

:func:`stldecomp.simulate` uses one :class:`OnlineCommunication` when the scenario has a
communication model (``docs/communication.md``):

* **Link maintenance.** Under a range R the controllers run ψ̄ together with one *link
  barrier* per relied-on link, the task G_[0, t_last] ||x_j - x_i|| <= (1 - LINK_BARRIER_MARGIN) R
  on that link: a collaborative task on a communication edge, so both agents share its
  barrier (the controller's usual half shares), active from the start of ψ̄ until the last
  task on the link ends -- not only inside the task intervals.
* **Events and re-decomposition.** At the first control step at or after an event, or when
  a relied-on link is found beyond range, or when a task is unserved and G_c has gained a
  link, the tasks affected are re-decomposed from the current time and states
  (:func:`stldecomp.replanning.redecompose`: restricted to the affected tasks, the other
  chains kept, verified exactly against the remaining ψ), and the controllers continue on
  the new ψ̄ from the same states, in the frame τ = t - t0 of the re-decomposition (no
  restart: the run's states and time go on). A task that no decomposition on the new graph
  can meet is named with the time and reason; the run continues with the rest.
* **Reports.** Events, re-decompositions (time, tasks, solve ms, verified) and, per relied-on
  link, the worst distance / range ratio over the time it was relied on (> 1: a failure).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .communication import LINK_BARRIER_MARGIN
from .graphs import links_at, relied_links, with_link_requirements
from .plan import Plan
from .replanning import Redecomposition, clipped_until, met_eventually, redecompose, shifted_task
from .scenario import Scenario, edge_key
from .tasks import AgentId, Task

__all__ = ["OnlineCommunication", "Segment", "with_link_barriers"]


def with_link_barriers(bar: Scenario) -> Scenario:
    """ψ̄ plus one link barrier task per relied-on link, from 0 (range-limited models only)."""
    return with_link_requirements(bar, LINK_BARRIER_MARGIN, start=0.0)


@dataclass(frozen=True)
class Segment:
    """A span of the run driven by one ψ̄ (``scenario``, in the frame τ = t - ``start``)."""

    start: float
    scenario: Scenario
    end: float = math.inf


@dataclass
class OnlineCommunication:
    """The communication side of one run (module doc); updated once per control step."""

    original: Scenario
    segments: list[Segment]
    events: list[dict[str, Any]] = field(default_factory=list)
    redecompositions: list[Redecomposition] = field(default_factory=list)
    unserved: dict[str, dict[str, Any]] = field(default_factory=dict)
    triggers: list[str] = field(default_factory=list)
    _next_event: int = 0
    _links: frozenset[frozenset[AgentId]] = frozenset()
    _out_of_range: frozenset[frozenset[AgentId]] = frozenset()

    @classmethod
    def start(cls, original: Scenario, bar: Scenario) -> OnlineCommunication:
        online = cls(original, [Segment(0.0, bar)])
        online._links = frozenset(edge_key(*e) for e in links_at(original, 0.0))
        return online

    @property
    def offset(self) -> float:
        """t0 of the ψ̄ in charge: the controllers see τ = t - offset."""
        return self.segments[-1].start

    @property
    def control_scenario(self) -> Scenario:
        return with_link_barriers(self.segments[-1].scenario)

    @property
    def kept_plan(self) -> Plan | None:
        """The plan the controllers can go on tracking after the last swap, or None (they make
        their own): the running plan, from x(t0), when the swap kept it and the controllers run
        ψ̄ alone (under a range they also run link barriers, which that plan was not made for)."""
        if not self.redecompositions or len(self.segments) < 2:
            return None
        red = self.redecompositions[-1]
        if red.method != "running plan" or self.segments[-1].scenario is not red.scenario:
            return None
        model = self.original.network
        return red.plan if model is None or model.range is None else None

    def update(self, k: int, times: Sequence[float] | np.ndarray, states: np.ndarray,
               plan: Plan | None = None) -> Scenario | None:
        """Check G_c at step k; return the new scenario for the controllers after a re-decomposition.

        ``plan`` is the plan the controllers track (of :attr:`control_scenario`, in the frame
        of the ψ̄ in charge; None for controllers without one): a re-decomposition first
        tries to keep it (:func:`stldecomp.replanning.swap_on_plan`).
        """
        t = float(times[k])
        model = self.original.network
        assert model is not None
        x = {a: tuple(float(v) for v in states[k, n]) for n, a in enumerate(self.original.agent_ids)}
        while self._next_event < len(model.events) and model.events[self._next_event].at <= t + 1e-12:
            event = model.events[self._next_event]
            self._next_event += 1
            for kind, pairs in (("drop", event.drop), ("add", event.add)):
                if pairs:
                    self.events.append({"time": event.at, "seen_at": t, "kind": kind,
                                        "links": [list(p) for p in pairs]})
        links = frozenset(edge_key(*e) for e in links_at(self.original, t, x))
        seg = self.segments[-1]
        relied = {key for key, (_, _, end) in relied_links(seg.scenario).items() if end + seg.start >= t}
        lost = frozenset(relied - links)
        reasons = []
        if lost and lost != self._out_of_range:
            reasons.append("relied-on links lost: " + ", ".join(
                "-".join(str(a) for a in sorted(key, key=str)) for key in lost))
        if self.unserved and links - self._links:
            reasons.append("G_c gained links while tasks are unserved")
        self._out_of_range, self._links = lost, links
        if not reasons:
            # G_c changed nowhere ψ̄ relies on (an event or range change of an unused link):
            # re-decomposing would give the same ψ̄.
            return None
        met = met_eventually(self.original, list(times), states, k + 1)
        red = redecompose(self.original, seg.scenario, t, x, met, bar_start=seg.start, plan=plan)
        self.redecompositions.append(red)
        self.triggers.append("; ".join(reasons))
        for task_id, why in red.failed:
            self.unserved.setdefault(task_id, {"task": task_id, "time": t, "reason": why})
        if red.scenario is None:
            for task_id in red.tasks:
                self.unserved.setdefault(task_id, {"task": task_id, "time": t, "reason": red.reason})
            return None
        for task_id in list(self.unserved):
            if task_id in red.tasks and task_id not in {f for f, _ in red.failed}:
                del self.unserved[task_id]  # served again on the new graph
        self.segments[-1] = Segment(seg.start, seg.scenario, t)
        self.segments.append(Segment(t, red.scenario))
        return self.control_scenario

    # ---------------------------------------------------------------- after the run
    def bar_tasks(self) -> list[Task]:
        """Every ψ̄ of the run in absolute time, each clipped to the span it was in charge."""
        out = []
        for n, seg in enumerate(self.segments):
            for task in seg.scenario.tasks:
                moved = shifted_task(task, seg.start) if seg.start else task
                if n + 1 < len(self.segments):
                    moved = clipped_until(moved, seg.end)  # type: ignore[assignment]
                if moved is None:
                    continue
                if seg.start:
                    moved = replace(moved, id=f"{moved.id}@{seg.start:g}", path=None,
                                    parent=None)
                out.append(moved)
        return out

    def relied_spans(self, t_end: float) -> list[tuple[AgentId, AgentId, float, float]]:
        """(i, j, from, to) for every relied-on link of every segment, in absolute time."""
        out = []
        for seg in self.segments:
            for i, j, end in relied_links(seg.scenario).values():
                hi = min(seg.end, seg.start + end, t_end)
                if hi >= seg.start:
                    out.append((i, j, seg.start, hi))
        return out

    def link_ratios(self, times: np.ndarray, states: np.ndarray) -> dict[str, float]:
        """Worst ||x_j - x_i|| / R of every relied-on link over the time it was relied on."""
        model = self.original.network
        if model is None or model.range is None:
            return {}
        col = {a: n for n, a in enumerate(self.original.agent_ids)}
        worst: dict[str, float] = {}
        for i, j, lo, hi in self.relied_spans(float(times[-1])):
            mask = (times >= lo - 1e-12) & (times <= hi + 1e-12)
            if not mask.any():
                continue
            d = np.linalg.norm(states[mask, col[j]] - states[mask, col[i]], axis=1)
            name = f"{i}-{j}"
            worst[name] = max(worst.get(name, 0.0), float(d.max()) / model.range)
        return worst
