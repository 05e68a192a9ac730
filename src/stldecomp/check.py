"""Whether a scenario can run as it is: the report behind ``stldecomp check``.

A distributed controller can run ψ as given when every task lies on one agent or on a
communication edge (E_ψ ⊆ E_c, Problem 1) and no conjunction is plainly conflicting. The
report lists the agents, G_c and its connectivity, the tasks, and :class:`Finding` values
for everything that stands in the way:

* ``needs_decomposition``: a collaborative task on an edge (i, j) ∉ E_c;
* ``no_path``: such a task whose agents lie in different components of G_c, so that no path
  π_i^j exists and it cannot be decomposed either;
* ``conflict_type_1`` ... ``conflict_type_4``: conflicting conjunctions of Sec. V (Facts 1-4),
  found exactly by :func:`stldecomp.conflicts.find_conflicts`;
* ``unsatisfiable``: no conflict pattern, but the exact end-point test shows that no
  trajectory satisfies the tasks together (:mod:`stldecomp.satisfiability`);
* ``unreachable``: some trajectory satisfies them, but none that starts at the initial states
  and moves at most at the plan's speed (1 - μ) v (:mod:`stldecomp.plan`);
* ``link_stretched``, ``link_at_risk`` and ``link_dropped`` (not blocking, range-limited or
  time-varying communication only, ``docs/communication.md``): a kept task whose set lies
  beyond range (it is decomposed along a path instead), a link ψ̄ will rely on that starts
  close to or beyond the range margin, a relied-on link that a scripted event drops;
* ``degenerate`` and ``cycle_limit`` (not blocking): sets that only touch, and cycles longer
  than the search limit that were not examined.

Further checks (conflicts of types 2-4, joint feasibility) add findings with
:meth:`CheckReport.with_findings`.

Examples
--------
>>> from stldecomp import Always, Ball, Scenario, Task, check
>>> s = Scenario("line", 2, {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)}, ((1, 2), (2, 3)),
...              (Task(Always(0, 5), Ball((2.0, 0.0), 1.0), edge=(1, 3), id="far"),))
>>> report = check(s)
>>> report.ready, report.exit_code, report.needs_decomposition
(False, 1, ('far',))
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from .scenario import Scenario, edge_key
from .tasks import AgentId, Task

if TYPE_CHECKING:
    from .graphs import Neighbours

# The schema (pydantic) and the geometry (Clarabel) are imported where they are used:
# ``stldecomp`` imports this module eagerly, so that ``stldecomp.check`` is always the function
# and never this module, and ``import stldecomp`` must stay fast. G_c is handed to the checks
# as neighbour sets (:func:`stldecomp.graphs.neighbours`): no check needs networkx, whose import
# alone cost more than the rest of ``stldecomp check`` (docs/performance.md).

__all__ = ["CheckReport", "Finding", "check"]


@dataclass(frozen=True)
class Finding:
    """One thing a check found about a scenario.

    Parameters
    ----------
    kind : a stable machine name, e.g. ``needs_decomposition`` or ``conflict_type_1``.
    tasks : the ids of the tasks involved.
    where : the edge or agent concerned, e.g. ``edge [5, 8]`` or ``agent 6``.
    message : one sentence for a user.
    blocking : whether it keeps the scenario from being ready to run.
    """

    kind: str
    tasks: tuple[str, ...]
    where: str
    message: str
    blocking: bool = True

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "tasks": list(self.tasks),
            "where": self.where,
            "message": self.message,
            "blocking": self.blocking,
        }


@dataclass(frozen=True)
class CheckReport:
    """What :func:`check` found: the scenario's graphs and tasks, and the findings.

    ``ready`` is True when no finding blocks; ``exit_code`` is 0 then and 1 otherwise (an
    invalid scenario never gets this far: loading it raises a ScenarioError, exit code 2).
    """

    name: str
    dim: int
    agents: tuple[AgentId, ...]
    communication: tuple[tuple[AgentId, AgentId], ...]
    tasks: tuple[Task, ...]
    connected: bool
    components: tuple[tuple[AgentId, ...], ...]
    findings: tuple[Finding, ...] = ()
    #: The communication model in words ("" for a fixed list of edges).
    model: str = ""

    @property
    def ready(self) -> bool:
        return not any(f.blocking for f in self.findings)

    @property
    def exit_code(self) -> int:
        return 0 if self.ready else 1

    @property
    def needs_decomposition(self) -> tuple[str, ...]:
        """Ids of the collaborative tasks on edges that cannot communicate (E_ψ \\ E_c)."""
        return tuple(t for f in self.of_kind("needs_decomposition") for t in f.tasks)

    @property
    def conflicts(self) -> tuple[Finding, ...]:
        """The findings that are conflicting conjunctions (kinds ``conflict_type_*``)."""
        return tuple(f for f in self.findings if f.kind.startswith("conflict"))

    def of_kind(self, kind: str) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.kind == kind)

    def with_findings(self, findings: Iterable[Finding]) -> CheckReport:
        """This report with more findings appended (for further checks)."""
        return replace(self, findings=self.findings + tuple(findings))

    def task_status(self, task: Task) -> str:
        """``independent``, ``communication edge`` or ``needs decomposition``."""
        if task.edge is None:
            return "independent"
        if task.id in self.needs_decomposition:
            return "needs decomposition"
        return "communication edge"

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-ready data (``stldecomp check --json``)."""
        from .schema import task_to_dict

        return {
            "name": self.name,
            "dim": self.dim,
            "agents": list(self.agents),
            "communication": [list(e) for e in self.communication],
            "communication_model": self.model,
            "connected": self.connected,
            "components": [list(c) for c in self.components],
            "tasks": [{**task_to_dict(t), "status": self.task_status(t)} for t in self.tasks],
            "needs_decomposition": list(self.needs_decomposition),
            "findings": [f.to_dict() for f in self.findings],
            "ready": self.ready,
            "exit_code": self.exit_code,
        }

    def format(self) -> str:
        """The report as short human text (``stldecomp check``)."""
        lines = [f"scenario {self.name} (n = {self.dim})"]
        lines.append(f"agents ({len(self.agents)}): {', '.join(str(a) for a in self.agents)}")
        edges = " ".join(f"[{i}, {j}]" for i, j in self.communication) or "none"
        lines.append(f"communication edges ({len(self.communication)}): {edges}")
        if self.model:
            lines.append(f"communication model: {self.model}")
        if self.connected:
            lines.append("G_c connected: yes")
        else:
            parts = ", ".join("{" + ", ".join(str(a) for a in c) + "}" for c in self.components)
            lines.append(f"G_c connected: no, components {parts}")
        lines.append(f"tasks ({len(self.tasks)}):")
        width = max((len(t.id) for t in self.tasks), default=0)
        described = [t.describe() for t in self.tasks]
        dwidth = max((len(d) for d in described), default=0)
        for task, text in zip(self.tasks, described):
            lines.append(f"  {task.id:<{width}}  {text:<{dwidth}}  {self.task_status(task)}")
        if self.findings:
            lines.append(f"findings ({len(self.findings)}):")
            lines.extend(f"  {f.kind}: {f.message}" for f in self.findings)
        if self.ready:
            lines.append("ready: yes, a distributed controller can run the scenario as it is")
        else:
            blocking = [f for f in self.findings if f.blocking]
            counts = ", ".join(
                f"{sum(1 for f in blocking if f.kind == k)} {k}"
                for k in dict.fromkeys(f.kind for f in blocking)
            )
            lines.append(f"ready: no (findings: {counts})")
        return "\n".join(lines)


def check(scenario: Scenario) -> CheckReport:
    """Report whether ``scenario`` can run as it is under its communication constraints.

    Parameters
    ----------
    scenario : a validated scenario.

    Returns
    -------
    CheckReport
        Agents, communication edges, connectivity of G_c, tasks, and the findings of
        :data:`CHECKS` in order. ``ready`` when every task lies on one agent or a
        communication edge and no pair of tasks is plainly conflicting.
    """
    from .graphs import components as connected_components
    from .graphs import neighbours
    from .plan import saved_plan

    saved_plan(scenario)  # a ψ̄ file's saved plan and witness: malformed ones are errors
    graph = neighbours(scenario)
    components = connected_components(graph, scenario.agent_ids)
    report = CheckReport(
        name=scenario.name,
        dim=scenario.dim,
        agents=scenario.agent_ids,
        communication=scenario.communication,
        tasks=scenario.tasks,
        connected=len(components) <= 1,
        components=components,
        model=_describe_model(scenario),
    )
    for find in CHECKS:
        report = report.with_findings(find(scenario, graph))
    if not report.conflicts:
        # The exact test, for what the patterns miss; a found pattern already says why.
        report = report.with_findings(find_unsatisfiable(scenario, graph))
    return report


def _describe_model(scenario: Scenario) -> str:
    model = scenario.network
    if model is None:
        return ""
    parts = ["every pair" if model.all_pairs else f"{len(model.edges or ())} listed pairs"]
    if model.range is not None:
        parts.append(f"range R = {model.range:g} (edges above: within range at the start)")
    parts.extend(f"event {e.describe()}" for e in model.events)
    return "; ".join(parts)


def _edge_name(task: Task) -> str:
    if task.edge is None:
        return f"agent {task.agent}"
    return f"edge [{task.edge[0]}, {task.edge[1]}]"


def find_needs_decomposition(scenario: Scenario, graph: Neighbours) -> Iterator[Finding]:
    """Collaborative tasks on edges (i, j) ∉ E_c, and those no path of G_c can serve."""
    from .graphs import shortest_path

    rank = {a: k for k, a in enumerate(scenario.agent_ids)}
    for task in scenario.tasks_to_decompose():
        i, j = task.edge  # type: ignore[misc]
        yield Finding(
            "needs_decomposition",
            (task.id,),
            _edge_name(task),
            f"task {task.id} on edge [{i}, {j}] (not a communication edge) needs decomposition",
        )
        if shortest_path(graph, i, j, rank) is None:
            yield Finding(
                "no_path",
                (task.id,),
                _edge_name(task),
                f"task {task.id}: no path of G_c joins agents {i} and {j}, "
                "so it cannot be decomposed",
            )


def find_conflicts(scenario: Scenario, graph: Neighbours) -> Iterator[Finding]:
    """Conflicting conjunctions of types 1-4 (Sec. V, Facts 1-4), found exactly.

    Tasks on (j, i) are compared with tasks on (i, j) through their reversed form
    (e_ji = -e_ij). Sets that merely touch are not reported: both tasks can then hold at the
    common point. See :func:`stldecomp.conflicts.find_conflicts`; when its cycle search was
    cut by the length limit, a non-blocking ``cycle_limit`` finding says so.
    """
    from .conflicts import find_conflicts as _find

    report = _find(scenario)
    for conflict in report.conflicts:
        cyc = conflict.edge_or_cycle
        if conflict.kind in (1, 2):
            where = f"agent {cyc[0]}" if len(cyc) == 1 else f"edge [{cyc[0]}, {cyc[1]}]"
        else:
            where = "cycle " + "-".join(str(a) for a in cyc)
        yield Finding(f"conflict_type_{conflict.kind}", conflict.tasks, where, conflict.message)
    for warning in report.warnings:
        yield Finding("cycle_limit", (), "", warning, blocking=False)


def find_unsatisfiable(scenario: Scenario, graph: Neighbours) -> Iterator[Finding]:
    """The exact end-point test of joint satisfiability (:mod:`stldecomp.satisfiability`).

    It catches what the four conflict patterns of Sec. V miss (three sets on one edge that
    meet pairwise only, several cycles sharing edges). :func:`check` runs it only when no
    conflict pattern was found (the scenario is then unsatisfiable for a reason already reported).
    """
    from .plan import joint_satisfiability

    # A plan at the speed bound (the test decompose and simulate rely on) implies Def. 2's
    # satisfiability; only when there is none is the question without speed asked, to tell
    # an unsatisfiable task from one the agents cannot reach in time.
    planned = joint_satisfiability(scenario)
    result = planned if planned.satisfiable else joint_satisfiability(scenario, speed=False)
    if result.degenerate:
        yield Finding("degenerate", (), "", result.message + ": such tasks hold only with zero "
                      "robustness", blocking=False)
    if not result.satisfiable:
        yield Finding(
            "unsatisfiable",
            result.tasks,
            f"t = {result.instant:g}" if result.instant is not None else "",
            result.message + " (exact end-point test, see docs/conflicts.md)",
        )
    elif not planned.satisfiable:
        yield Finding(
            "unreachable",
            planned.tasks,
            f"t = {planned.instant:g}" if planned.instant is not None else "",
            planned.message + " from the initial states (docs/control.md: the plan)",
        )


def find_links_at_risk(scenario: Scenario, graph: Neighbours) -> Iterator[Finding]:
    """Links that a range or a scripted event puts at risk (not blocking: decompose and
    simulate take care of them; see ``docs/communication.md``)."""
    model = scenario.network
    if model is None:
        return
    from .communication import RANGE_MARGIN, distance
    from .graphs import path_chooser, relied_links

    for i, j in scenario.stretched_links():
        tasks = tuple(t.id for t in scenario.tasks if t.edge is not None
                      and edge_key(*t.edge) == edge_key(i, j))
        yield Finding("link_stretched", tasks, f"edge [{i}, {j}]",
                      f"the set of task(s) {', '.join(tasks)} lies beyond (1 - {RANGE_MARGIN:g}) R = "
                      f"{(1 - RANGE_MARGIN) * model.range:g} (range {model.range:g}): satisfying it "  # type: ignore[operator]
                      f"would break link [{i}, {j}], so it is decomposed along a path instead",
                      blocking=False)
    relied = relied_links(scenario)
    # and the links on the paths that the tasks to decompose will use
    choose = path_chooser(scenario, graph)  # the paths decompose will choose
    for task in scenario.tasks_to_decompose():
        path = task.path or choose(task)
        for r, s in zip(path or (), (path or ())[1:]):
            key = edge_key(r, s)
            prev = relied.get(key)
            end = max(task.interval[1], prev[2] if prev else 0.0)
            relied[key] = (r, s, end)
    if model.range is not None:
        limit = (1.0 - RANGE_MARGIN) * model.range
        for i, j, end in relied.values():
            d = distance(scenario.agents, i, j)
            if d > limit:
                yield Finding("link_at_risk", (), f"edge [{i}, {j}]",
                              f"link [{i}, {j}] is relied on until t={end:g} and starts at distance "
                              f"{d:.4g} = {d / model.range:.3f} R, beyond the margin "  # type: ignore[operator]
                              f"(1 - {RANGE_MARGIN:g}) R: it must close in at once", blocking=False)
    for event in model.events:
        for i, j in event.drop:
            hit = relied.get(edge_key(i, j))
            if hit is not None and hit[2] > event.at:
                yield Finding("link_dropped", (), f"edge [{i}, {j}]",
                              f"link [{i}, {j}] is relied on until t={hit[2]:g} but is dropped at "
                              f"t={event.at:g}: simulate re-decomposes the tasks it serves",
                              blocking=False)


#: The checks :func:`check` runs, in order; each maps (scenario, G_c) to findings.
CHECKS: tuple[Callable[[Scenario, Neighbours], Iterable[Finding]], ...] = (
    find_needs_decomposition,
    find_conflicts,
    find_links_at_risk,
)
