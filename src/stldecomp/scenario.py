"""A scenario: agents with initial states, the communication graph G_c and the global task ψ.

ψ is the conjunction of the scenario's tasks (eq. 5). A scenario is built in Python or loaded
from a YAML file (:func:`load_scenario`); :meth:`Scenario.save` writes the same schema back, and
loading what was saved gives an equal scenario. The schema is documented in ``docs/scenario.md``.

Examples
--------
>>> from stldecomp import Scenario, Task, Always, Ball
>>> s = Scenario(
...     name="two",
...     dim=2,
...     agents={1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0)},
...     communication=((1, 2), (2, 3)),
...     tasks=(Task(Always(1, 5), Ball((4.0, 0.0), 1.0), edge=(1, 3)),),
... )
>>> s.tasks[0].id
'phi_1_3'
>>> [t.id for t in s.tasks_to_decompose()]
['phi_1_3']
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .communication import Communication, pair_key
from .errors import QUOTE_LIMIT, ScenarioError, quote, real_number, unknown_agent
from .tasks import AgentId, Task

__all__ = ["DEFAULT_MAX_SPEED", "DynamicsSpec", "Scenario", "edge_key", "load_scenario", "network_within",
           "parse_scenario"]

#: The input bound ||u_i||_inf <= DEFAULT_MAX_SPEED of every agent when a scenario sets no
#: ``max_speed`` (:attr:`Scenario.speed_bound`). The paper gives no bound; 10 length units per
#: second is about four times the largest relative speed its example needs (40 units in 10 s,
#: shared by two agents), so the bound is real but rarely active. One number for the plan
#: (check, decompose, verify) and for the controller (simulate).
DEFAULT_MAX_SPEED: float = 10.0


@dataclass(frozen=True)
class DynamicsSpec:
    """An agent model as a scenario names it: ``{model: double-integrator, max_acceleration: 5}``.

    ``parameters`` are the keys given, as sorted pairs; the ones left out take the model's
    defaults and ``max_speed`` the scenario's ``max_speed``. The models, their parameters and
    their meaning live in :mod:`stldecomp.control.dynamics` (``build_model``).
    """

    model: str
    parameters: tuple[tuple[str, float], ...] = ()

    @classmethod
    def of(cls, model: str, **parameters: float) -> DynamicsSpec:
        return cls(model, tuple(sorted((k, float(v)) for k, v in parameters.items())))

    @classmethod
    def parse(cls, value: Any, where: str = "dynamics") -> Any:
        """A spec from ``{model: ..., <parameter>: <number>}`` (as a file writes it); a spec or
        None is returned as it is."""
        if value is None or isinstance(value, cls):
            return value
        if isinstance(value, Mapping) and "model" in value:
            # each parameter a number (in code, 'fast' was "could not convert string to float")
            rest = {k: real_number(v, f"{where}.{k}") for k, v in value.items() if k != "model"}
            return cls.of(value["model"], **rest)
        # A bare model name is the CLI's --dynamics, not this field (Scenario.with_dynamics).
        raise ScenarioError(f"expected a DynamicsSpec or a mapping {{model: ..., <parameter>: "
                            f"<number>}}, got {quote(value)}", where)

    def to_dict(self) -> dict[str, Any]:
        return {"model": self.model, **dict(self.parameters)}


def _items(value: Any, where: str) -> Iterable[Any]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
        raise ScenarioError(f"expected a sequence of numbers, got {quote(value)}", where)
    return value


def edge_key(i: AgentId, j: AgentId) -> frozenset[AgentId]:
    """The undirected edge {i, j}."""
    return pair_key(i, j)


def _task_where(position: int, task: Task) -> str:
    name = task.id if len(task.id) <= QUOTE_LIMIT else task.id[: QUOTE_LIMIT - 3] + "..."
    return f"tasks[{position}] (id {name})" if task.id else f"tasks[{position}]"


@dataclass(frozen=True, eq=True)
class Scenario:
    """Agents V with initial states, communication edges E_c and tasks (ψ of eq. 5).

    Parameters
    ----------
    name : a label.
    dim : the state dimension n of every agent.
    agents : agent id -> initial state x_i(0), in the order the agents are listed.
    communication : undirected edges of G_c (every agent talks to itself already); or a
        :class:`~stldecomp.communication.Communication` model (listed pairs or every pair,
        a range R, scripted events), which is then kept in ``network``.
    tasks : the conjuncts of ψ; missing ids get a default ``phi_<i>_<j>`` / ``phi_<i>``.
    max_distance : optional bound D on every component of a sub-task box made by a
        decomposition, |p_k| + ν_k / 2 <= D; it makes eq. 12 bounded when a task to
        decompose has an unbounded set (a real team has a largest inter-agent distance).
    max_speed : optional bound on each agent's input, ||u_i||_inf <= max_speed; when unset,
        :data:`DEFAULT_MAX_SPEED` is the bound (:attr:`speed_bound`), the same number for
        ``check``, ``decompose``, ``verify`` and ``simulate``.
    dynamics : the agents' model (:class:`DynamicsSpec`); None: single integrators.
    agent_dynamics : per-agent models overriding ``dynamics``.
    initial_velocities : agent -> initial velocity (n numbers), for double integrators
        (default 0).
    initial_headings : agent -> initial heading θ(0) [rad], for unicycles (default 0).
    safety_radius : optional; every pair of agents that sense each other keeps
        ||x_i - x_j|| >= safety_radius (collision avoidance, :mod:`stldecomp.control.safety`).
    sensing_radius : optional; the distance within which an agent senses another one's
        position (default: every agent senses every other agent).
    decomposition : metadata written by :func:`stldecomp.decompose` (status, objective,
        solver, timings); None for a scenario that is not a decomposition output.
    network : the communication model when links depend on range or events (None: the
        edges of ``communication`` hold for ever). With a model, ``communication`` is
        derived: the enabled pairs within range at the initial states (E_c at the start),
        and links whose kept task would stretch them beyond range
        (:meth:`stretched_links`) do not count as communication edges for decomposition.
    """

    name: str
    dim: int
    agents: Mapping[AgentId, tuple[float, ...]]
    communication: tuple[tuple[AgentId, AgentId], ...] = ()
    tasks: tuple[Task, ...] = ()
    max_distance: float | None = None
    max_speed: float | None = None
    dynamics: DynamicsSpec | None = None  # a mapping {model: ..., ...} is read as a spec
    agent_dynamics: Mapping[AgentId, DynamicsSpec] = field(default_factory=dict)
    initial_velocities: Mapping[AgentId, tuple[float, ...]] = field(default_factory=dict)
    initial_headings: Mapping[AgentId, float] = field(default_factory=dict)
    safety_radius: float | None = None
    sensing_radius: float | None = None
    decomposition: Mapping[str, Any] | None = field(default=None, compare=False)
    network: Communication | None = None

    __hash__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if not isinstance(self.dim, int) or isinstance(self.dim, bool) or self.dim < 1:
            raise ScenarioError(f"expected a positive integer, got {quote(self.dim)}", "dim")
        agents = _checked_agents(self.agents, self.dim)
        if not agents:
            raise ScenarioError("a scenario needs at least one agent", "agents")
        object.__setattr__(self, "agents", agents)
        if isinstance(self.communication, Communication):
            if self.network is not None:
                raise ScenarioError("give the communication model once", "communication")
            object.__setattr__(self, "network", self.communication)
        if self.network is not None:
            self.network.validate(tuple(agents), 0.0, None)
            object.__setattr__(self, "communication", self._links_at_start(agents))
        object.__setattr__(self, "communication", self._checked_edges(agents))
        # Looked up once per task by decompose and verify: keep the set, not the edge list.
        object.__setattr__(self, "_link_key_set", frozenset(edge_key(*e) for e in self.communication))
        object.__setattr__(self, "_comm_key_set", self._link_key_set)  # type: ignore[attr-defined]
        object.__setattr__(self, "tasks", self._checked_tasks(agents))
        self._check_network_over_tasks()
        for name in ("max_distance", "max_speed", "safety_radius", "sensing_radius"):
            value = getattr(self, name)
            if value is not None:
                value = real_number(value, name)
                if not (math.isfinite(value) and value > 0):
                    raise ScenarioError(f"expected a finite number > 0, got {value}", name)
                object.__setattr__(self, name, value)
        if (self.safety_radius is not None and self.sensing_radius is not None
                and self.sensing_radius <= self.safety_radius):
            raise ScenarioError(
                f"expected a sensing radius larger than safety_radius {self.safety_radius:g}, "
                f"got {self.sensing_radius:g}", "sensing_radius")
        self._check_dynamics(agents)

    def _check_network_over_tasks(self) -> None:
        """What of the communication model depends on the tasks: events within the horizon of
        ψ, and the stretched links (:meth:`stretched_links`), which are no edges for paths."""
        if self.network is None:
            return
        # (the horizon, a pass over the tasks, matters only to events)
        self.network.validate(tuple(self.agents), 0.0, self.horizon if self.network.events else None)
        stretched = frozenset(edge_key(*e) for e in self.stretched_links())
        if stretched:
            object.__setattr__(self, "_comm_key_set", self._comm_keys - stretched)

    def derive(self, *, known: Iterable[Scenario] = (), proven: Iterable[Task] = (), **changes: Any) -> Scenario:
        """``dataclasses.replace(self, **changes)`` for a scenario derived from this validated
        one, re-checking only what changed (online re-decomposition builds a few per event).

        The result has the same fields, E_c and stretched links as ``replace`` would give, and
        raises the same :class:`ScenarioError` where ``replace`` raises (a test compares both on
        random derivations). Handled here: ``name``, ``decomposition``, ``tasks``, ``agents``
        with the same ids in the same order (the states are checked), and ``network`` (a
        model replacing this scenario's model; ``communication`` is then ignored, as in
        ``replace``, and E_c at the start recomputed). Any other change, or agents with other
        ids, is handed to ``replace`` (full validation).

        A task is checked again in full unless it is a task of this scenario or of one in
        ``known`` (validated scenarios with the same agent ids and dimension) up to its
        interval: the same id, agents, predicate object, parent, and the same path or none
        (:func:`stldecomp.replanning.remaining_task` makes such tasks). What Scenario checks
        of such a task besides its path's links (its agents, its predicate's dimension, the
        shape of its path) does not depend on the interval or the states and held where it
        was validated; its path's steps are checked against the new E_c. Ids (unique, the
        defaults of tasks without one), the events against the new horizon and the stretched
        links are always worked out anew.

        ``proven``: tasks of the new ``tasks`` that the caller has proven valid for this
        scenario and its E_c (their agents, the dimension of their sets, the shape of their
        paths and the paths' steps), taken as they are; only their ids are checked, as every
        task's (the sub-tasks of a decomposition: :func:`stldecomp.decomposition._psi_bar`
        says why they are valid).
        """
        if not changes.keys() <= _DERIVABLE:
            return replace(self, **changes)
        agents: Mapping[AgentId, Any] = changes.get("agents", self.agents)
        network = changes.get("network", self.network)
        if (list(agents) != list(self.agents)
                or ("network" in changes and (network is None or self.network is None))
                or ("communication" in changes
                    and (network is None or isinstance(changes["communication"], Communication)))):
            return replace(self, **changes)
        out = object.__new__(Scenario)
        out.__dict__.update({name: self.__dict__[name] for name in _FIELD_NAMES}, **changes)
        if "agents" in changes:
            out.__dict__["agents"] = _checked_agents(agents, self.dim)
        if network is not None and ("agents" in changes or "network" in changes):
            network.validate(tuple(out.agents), 0.0, None)
            # The pairs come from the model just validated (agents known, no self-loops, no
            # pair twice), so Scenario._checked_edges finds nothing in them: not run again.
            links, keys = out._links_and_keys_at_start(out.agents)
            out.__dict__["communication"], out.__dict__["_link_key_set"] = links, keys
        else:
            out.__dict__["communication"] = self.communication
            out.__dict__["_link_key_set"] = self._link_key_set  # type: ignore[attr-defined]
        out.__dict__["_comm_key_set"] = out._link_key_set  # type: ignore[attr-defined]
        if "tasks" in changes:
            out.__dict__["tasks"] = tuple(changes["tasks"])
            sources = [self, *known]
            taken = {t.id: t for t in proven if t.id} or None
            if all(s.dim == self.dim and s.agents.keys() == self.agents.keys() for s in sources):
                index: dict[str, Task] = {}
                for s in reversed(sources):  # this scenario's own tasks win
                    index.update(s._index())
                out.__dict__["tasks"] = out._checked_tasks(out.agents, index, taken)
            else:
                out.__dict__["tasks"] = out._checked_tasks(out.agents, None, taken)
        out._check_network_over_tasks()
        return out

    def _check_dynamics(self, agents: Mapping[AgentId, Any]) -> None:
        """Every agent's model builds; initial velocities and headings fit the models."""
        object.__setattr__(self, "dynamics", DynamicsSpec.parse(self.dynamics))
        object.__setattr__(self, "agent_dynamics",
                           {a: DynamicsSpec.parse(v, f"agents.{a}.dynamics")
                            for a, v in self.agent_dynamics.items()})
        object.__setattr__(self, "initial_velocities",
                           {a: tuple(real_number(c, f"agents.{a}.velocity") for c in _items(v, f"agents.{a}.velocity"))
                            for a, v in self.initial_velocities.items()})
        object.__setattr__(self, "initial_headings",
                           {a: real_number(v, f"agents.{a}.heading") for a, v in self.initial_headings.items()})
        if (self.dynamics is None and not self.agent_dynamics and not self.initial_velocities
                and not self.initial_headings):
            return
        from .control.dynamics import build_model

        built: dict[DynamicsSpec | None, Any] = {}
        for where, spec in [("dynamics", self.dynamics)] + [
                (f"agents.{a}.dynamics", s) for a, s in self.agent_dynamics.items()]:
            if spec in built:
                continue
            try:
                built[spec] = build_model(spec, self.dim, self.max_speed)
            except ValueError as exc:
                raise ScenarioError(str(exc), where) from None
        for agent in self.agent_dynamics:
            if agent not in agents:
                raise ScenarioError(f"unknown agent {agent!r}", f"agents.{agent}.dynamics")
        for agent, velocity in self.initial_velocities.items():
            where = f"agents.{agent}.velocity"
            model = built[self.agent_dynamics.get(agent, self.dynamics)]
            if agent not in agents:
                raise ScenarioError(f"unknown agent {agent!r}", where)
            if "v0" not in model.state_names:
                raise ScenarioError(f"a {model.model} has no velocity state (only "
                                    f"double integrators do)", where)
            if len(velocity) != self.dim or not all(math.isfinite(v) for v in velocity):
                raise ScenarioError(f"expected {self.dim} finite numbers (dim)", where)
            if max(abs(v) for v in velocity) > model.max_speed:
                raise ScenarioError(f"the initial speed exceeds max_speed {model.max_speed:g}",
                                    where)
        for agent, heading in self.initial_headings.items():
            where = f"agents.{agent}.heading"
            if agent not in agents:
                raise ScenarioError(f"unknown agent {agent!r}", where)
            model = built[self.agent_dynamics.get(agent, self.dynamics)]
            if "theta" not in model.state_names:
                raise ScenarioError(f"a {model.model} has no heading (only unicycles do)", where)
            if not math.isfinite(heading):
                raise ScenarioError("expected a finite number [rad]", where)

    def _links_at_start(self, agents: Mapping[AgentId, tuple[float, ...]]) -> tuple[tuple[AgentId, AgentId], ...]:
        """E_c at the initial states: enabled pairs within range, listed order (else agent order)."""
        return self._links_and_keys_at_start(agents)[0]

    def _links_and_keys_at_start(self, agents: Mapping[AgentId, tuple[float, ...]],
                                 ) -> tuple[tuple[tuple[AgentId, AgentId], ...], frozenset[frozenset[AgentId]]]:
        """:meth:`_links_at_start` and the set of its pairs."""
        from .communication import links_at

        assert self.network is not None
        keys = links_at(self.network, agents, 0.0)
        if not self.network.all_pairs:
            # Listed pairs, then pairs added by events (never before the start): the first
            # listing of a pair gives its orientation and its place.
            seen: set[frozenset[AgentId]] = set()
            out = []
            for e in itertools.chain(self.network.edges or (),
                                     (e for ev in self.network.events for e in ev.add)):
                key = frozenset(e)
                if key in keys and key not in seen:
                    seen.add(key)
                    out.append((e[0], e[1]))
            return tuple(out), frozenset(seen)
        rank = {a: k for k, a in enumerate(agents)}
        pairs = sorted((tuple(sorted(k, key=rank.__getitem__)) for k in keys),
                       key=lambda p: (rank[p[0]], rank[p[1]]))
        return tuple((p[0], p[1]) for p in pairs), frozenset(keys)

    def stretched_links(self) -> tuple[tuple[AgentId, AgentId], ...]:
        """Links of E_c whose own task would carry them beyond range (range-limited only).

        A collaborative task on a link within range at the start whose set has no point
        within (1 - RANGE_MARGIN) R (the set of e_ij lies beyond what the radio reaches):
        satisfying it breaks the link, so the task is decomposed along a path instead and
        the link is not used for paths.
        """
        if self.network is None or self.network.range is None:
            return ()
        cached = self.__dict__.get("_stretched")
        if cached is not None:
            return cached  # type: ignore[no-any-return]
        from .communication import RANGE_MARGIN
        from .geometry import GEOMETRY_TOL, distance_from
        from .predicates import Ball

        radius = (1.0 - RANGE_MARGIN) * self.network.range
        reach = Ball([0.0] * self.dim, radius)
        linked = {edge_key(*e): e for e in self.communication}
        out: dict[frozenset[AgentId], tuple[AgentId, AgentId]] = {}
        for task in self.tasks:
            if task.edge is None or task.parent is not None:
                continue
            key = edge_key(*task.edge)
            if key in linked and key not in out:
                gap = task.predicate.gap_to(reach)
                # the distance of the set from e = 0, not intersects(set, reach): a range far
                # above the sets' size made that program fail (range 1e11: "Unbounded")
                if gap is None:
                    gap = distance_from(task.predicate, [0.0] * self.dim) - radius
                if gap > GEOMETRY_TOL:
                    out[key] = linked[key]
        result = tuple(out.values())
        object.__setattr__(self, "_stretched", result)
        return result

    def _checked_edges(self, agents: Mapping[AgentId, Any]) -> tuple[tuple[AgentId, AgentId], ...]:
        seen: set[frozenset[AgentId]] = set()
        edges = []
        for k, raw in enumerate(self.communication):
            edge = tuple(raw)
            where = f"communication[{k}]"
            if len(edge) != 2:
                raise ScenarioError(f"an edge joins two agents, got {quote(list(edge))}", where)
            for agent in edge:
                if agent not in agents:
                    raise ScenarioError(unknown_agent(agent, agents), where)
            if edge[0] == edge[1]:
                raise ScenarioError(
                    f"self-loop [{quote(edge[0])}, {quote(edge[1])}]: every agent talks to itself already", where
                )
            key = edge_key(*edge)
            if key in seen:
                raise ScenarioError(f"edge [{edge[0]}, {edge[1]}] is listed twice", where)
            seen.add(key)
            edges.append((edge[0], edge[1]))
        return tuple(edges)

    def _checked_tasks(self, agents: Mapping[AgentId, Any], known: Mapping[str, Task] | None = None,
                       proven: Mapping[str, Task] | None = None) -> tuple[Task, ...]:
        """The tasks with default ids, or the first fault of the first faulty task.

        ``known``: validated tasks by id (:meth:`derive`); a task equal to one of them up to
        its interval gets only its path's links checked. ``proven``: tasks by id that the
        caller proved valid for this scenario (:meth:`derive`), taken as they are. What a
        path is checked for by itself (:meth:`_path_fault`) is worked out once per distinct
        path: the sub-tasks of one chain share their parent's path. Ids are checked for
        every task.
        """
        comm = self._comm_keys
        given = [t.id for t in self.tasks if t.id]
        ids = set(given)
        if len(ids) != len(given):  # the first repeated id, in task order
            taken = set()
            for position, task in enumerate(self.tasks):
                if task.id and task.id in taken:
                    raise ScenarioError(f"duplicate task id {quote(task.id)}", f"tasks[{position}].id")
                taken.add(task.id)
        result = []
        linked: dict[tuple[AgentId, ...], bool] = {}  # path -> every step in E_c
        faults: dict[tuple[AgentId, ...], str | None] = {}  # path -> _path_fault
        dim = self.dim
        for position, task in enumerate(self.tasks):
            if proven is not None and proven.get(task.id) is task:
                result.append(task)
                continue
            source = None if known is None or not task.id else known.get(task.id)
            if source is not None and (source is task or _same_up_to_interval(source, task)):
                path = task.path
                if path is not None:
                    ok = linked.get(path)
                    if ok is None:
                        ok = linked[path] = all(edge_key(r, s) in comm for r, s in itertools.pairwise(path))
                    if not ok:  # raises the same error as a full check (the only one left)
                        self._check_path(task, comm, agents, f"{_task_where(position, task)}.path")
                result.append(task)
                continue
            for agent in task.agents:
                if agent not in agents:
                    field_name = "edge" if task.is_collaborative else "agent"
                    raise ScenarioError(unknown_agent(agent, agents),
                                        f"{_task_where(position, task)}.{field_name}")
            if task.predicate.dim != dim:
                raise ScenarioError(
                    f"predicate has dimension {task.predicate.dim}, expected {dim} (dim)",
                    f"{_task_where(position, task)}.{task.predicate.kind}",
                )
            if task.path is not None:
                fault = self._task_path_fault(task)
                if fault is None:
                    path = task.path
                    if path not in faults:
                        faults[path] = self._path_fault(path, comm, agents)
                    fault = faults[path]
                if fault is not None:
                    raise ScenarioError(fault, f"{_task_where(position, task)}.path")
            if not task.id:
                task = replace(task, id=_default_id(task, ids))
                ids.add(task.id)
            result.append(task)
        return tuple(result)

    @staticmethod
    def _check_path(
        task: Task, comm: frozenset[frozenset[AgentId]], agents: Mapping[AgentId, Any], where: str
    ) -> None:
        fault = Scenario._task_path_fault(task) or Scenario._path_fault(task.path or (), comm, agents)
        if fault is not None:
            raise ScenarioError(fault, where)

    @staticmethod
    def _task_path_fault(task: Task) -> str | None:
        """What is wrong with a task's path as the path of this task, or None: only a
        collaborative task has one; a task to decompose runs it from i to j, a sub-task's
        edge (r, s) is one of its steps."""
        path = task.path or ()
        if task.edge is None:
            return "only collaborative tasks (edge) have a path"
        if task.parent is None:
            # A user-fixed path π_i^j for the task to decompose.
            if len(path) < 2 or path[0] != task.edge[0] or path[-1] != task.edge[1]:
                return (f"a path must run from agent {task.edge[0]} to agent {task.edge[1]}, "
                        f"got {quote(list(path))}")
        elif task.edge not in itertools.pairwise(path):
            # A sub-task: its edge (r, s) is one step of its parent's path.
            return (f"sub-task edge [{task.edge[0]}, {task.edge[1]}] is not a step of its path "
                    f"{quote(list(path))}")
        return None

    @staticmethod
    def _path_fault(path: tuple[AgentId, ...], comm: frozenset[frozenset[AgentId]],
                    agents: Mapping[AgentId, Any]) -> str | None:
        """What is wrong with a path by itself, or None: repeated agents, unknown agents, a
        step that is not a communication edge (the first of these)."""
        if len(set(path)) != len(path):
            return f"a path must not repeat agents, got {quote(list(path))}"
        for r, s in itertools.pairwise(path):
            if r not in agents or s not in agents:
                return f"unknown agent in path {quote(list(path))}"
            if edge_key(r, s) not in comm:
                return f"path step [{r}, {s}] is not a communication edge"
        return None

    # ------------------------------------------------------------------ queries
    @property
    def agent_ids(self) -> tuple[AgentId, ...]:
        return tuple(self.agents)

    def communicates(self, i: AgentId, j: AgentId) -> bool:
        """Whether (i, j) is in E_c, or i == j (every agent talks to itself).

        (:func:`edge_key` and :attr:`_comm_keys` without their calls: verify asks once per
        task and sub-task.)"""
        return i == j or pair_key(i, j) in self._comm_key_set  # type: ignore[attr-defined]

    @property
    def _comm_keys(self) -> frozenset[frozenset[AgentId]]:
        return self._comm_key_set  # type: ignore[attr-defined,no-any-return]

    def tasks_to_decompose(self) -> tuple[Task, ...]:
        """Collaborative tasks on edges (i, j) not in E_c: the set E_ψ \\ E_c of Problem 1."""
        keys = self._comm_keys
        return tuple(t for t in self.tasks if t.edge is not None and edge_key(*t.edge) not in keys)

    def task(self, task_id: str) -> Task:
        """The task with id ``task_id``."""
        return self._index()[task_id]

    def _index(self) -> dict[str, Task]:
        """Task id -> task (built once: the scenario is immutable)."""
        index = self.__dict__.get("_task_index")
        if index is None:
            index = {}
            for t in self.tasks:
                index.setdefault(t.id, t)
            object.__setattr__(self, "_task_index", index)
        return index  # type: ignore[no-any-return]

    @property
    def speed_bound(self) -> float:
        """v of ||u_i||_inf <= v: ``max_speed``, or :data:`DEFAULT_MAX_SPEED` when unset."""
        return DEFAULT_MAX_SPEED if self.max_speed is None else float(self.max_speed)

    @property
    def horizon(self) -> float:
        """The latest interval end point of ψ (0 when there are no tasks)."""
        return max((t.interval[1] for t in self.tasks), default=0.0)

    def agent_dynamics_spec(self, agent: AgentId) -> DynamicsSpec | None:
        """The model of ``agent``: its override, else the scenario's ``dynamics`` (None: single
        integrator)."""
        return self.agent_dynamics.get(agent, self.dynamics)

    def with_dynamics(self, spec: DynamicsSpec | None) -> Scenario:
        """A copy with ``spec`` as the global model (the CLI's ``--dynamics``).

        Parameters of the file's global model are kept when ``spec`` names the same model
        without parameters; per-agent overrides are kept; initial velocities and headings
        that the new models do not use are dropped.
        """
        if (spec is not None and self.dynamics is not None and not spec.parameters
                and spec.model == self.dynamics.model):
            spec = self.dynamics
        def model_of(a: AgentId) -> str:
            s = self.agent_dynamics.get(a, spec)
            return "single-integrator" if s is None else s.model
        return replace(
            self, dynamics=spec,
            initial_velocities={a: v for a, v in self.initial_velocities.items()
                                if model_of(a) == "double-integrator"},
            initial_headings={a: h for a, h in self.initial_headings.items()
                              if model_of(a) == "unicycle"},
        )

    def with_tasks(self, tasks: Iterable[Task], **changes: Any) -> Scenario:
        """A copy of this scenario with other tasks (and other fields in ``changes``)."""
        return replace(self, tasks=tuple(tasks), **changes)

    # ---------------------------------------------------------------------- I/O
    def to_dict(self) -> dict[str, Any]:
        """The scenario as plain data in the file schema (see ``docs/scenario.md``)."""
        from .schema import scenario_to_dict

        return scenario_to_dict(self)

    def save(self, path: str | Path) -> None:
        """Write the scenario as YAML; :func:`load_scenario` reads it back equal."""
        from .schema import save_scenario

        save_scenario(self, path)


#: The changes :meth:`Scenario.derive` re-checks itself (others go through ``replace``).
#: The names of Scenario's fields (what :meth:`Scenario.derive` copies).
_FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in fields(Scenario))
_DERIVABLE = frozenset({"name", "decomposition", "tasks", "agents", "network", "communication"})


def _checked_agents(agents: Mapping[AgentId, Any], dim: int) -> dict[AgentId, tuple[float, ...]]:
    """agent -> initial state as floats; every state has ``dim`` finite numbers."""
    states = dict(agents)
    try:  # all at once (the states of a team at each re-decomposition); else one by one
        table = np.asarray(list(states.values()), dtype=float)
    except (TypeError, ValueError):
        table = None
    if table is not None and table.shape == (len(states), dim) and bool(np.isfinite(table).all()):
        return dict(zip(states, map(tuple, table.tolist()), strict=True))
    out: dict[AgentId, tuple[float, ...]] = {}
    for agent, state in states.items():
        values = tuple(float(v) for v in state)
        if len(values) != dim:
            raise ScenarioError(f"expected {dim} numbers (dim), got {len(values)}", f"agents.{agent}")
        if not all(math.isfinite(v) for v in values):
            raise ScenarioError("initial state must be finite", f"agents.{agent}")
        out[agent] = values
    return out


def _same_up_to_interval(known: Task, task: Task) -> bool:
    """Whether ``task`` is ``known`` with another interval and perhaps without its path."""
    return (task.predicate is known.predicate and task.edge == known.edge
            and task.agent == known.agent and task.parent == known.parent
            and (task.path is None or task.path == known.path))


def _default_id(task: Task, taken: set[str]) -> str:
    base = "phi_" + "_".join(str(a) for a in task.agents)
    candidate, k = base, 2
    while candidate in taken:
        candidate = f"{base}_{k}"
        k += 1
    return candidate


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file; a :class:`ScenarioError` names file, field and fault."""
    from .schema import load_scenario_file

    fields = load_scenario_file(path)
    try:
        return _check_start_separation(Scenario(**fields))
    except ScenarioError as exc:
        raise exc.in_file(str(path)) from None


def parse_scenario(data: Any, file: str | None = None, default_name: str = "scenario") -> Scenario:
    """Validate plain data (as read from YAML or JSON) and build the :class:`Scenario`.

    ``file`` is only used in error messages; ``default_name`` names a scenario without ``name``.
    """
    from .schema import parse_scenario as parse_fields

    fields = parse_fields(data, file=file, default_name=default_name)
    try:
        return _check_start_separation(Scenario(**fields))
    except ScenarioError as exc:
        raise (exc.in_file(file) if file else exc) from None


#: Above this many agents the closest pairs are found with a k-d tree, not a distance matrix.
SEPARATION_TREE_AGENTS: int = 256


def _check_start_separation(scenario: Scenario) -> Scenario:
    """``scenario``, if no two agents start closer than its ``safety_radius``.

    Read from a file, such a start is refused like a velocity above ``max_speed``: collision
    avoidance keeps ||x_i - x_j|| >= safety_radius for every pair that senses each other from
    t = 0 (docs/dynamics.md), and a pair closer than the radius senses each other whatever the
    ``sensing_radius`` (which is larger). A simulation would report ψ satisfied while the
    pair starts inside the radius. Scenarios built in code (re-decompositions from the states
    of a run, which may lie within the discretisation allowance of the radius) are not checked.
    """
    radius = scenario.safety_radius
    if radius is None or len(scenario.agents) < 2:
        return scenario
    ids = scenario.agent_ids
    points = np.asarray([scenario.agents[a] for a in ids], dtype=float)
    if len(ids) <= SEPARATION_TREE_AGENTS:
        i, j = np.triu_indices(len(ids), k=1)
    else:
        from scipy.spatial import cKDTree

        pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(points[j] - points[i], axis=1)
    close = np.flatnonzero(dist < radius)
    if close.size:
        k = int(close[np.argmin(dist[close])])
        a, b = ids[int(i[k])], ids[int(j[k])]
        raise ScenarioError(f"starts {dist[k]:.6g} from agent {a!r}, closer than safety_radius "
                            f"{radius:g} (every pair keeps its distance >= safety_radius from t = 0)",
                            f"agents.{b}")
    return scenario


def network_within(scenario: Scenario, tasks: Sequence[Task]) -> dict[str, Any]:
    """``{"network": ...}`` for a scenario of ``tasks`` derived from ``scenario`` (``derive``,
    ``with_tasks``): its model without the events after the horizon of ``tasks``, when it has
    such events; else ``{}``. For a ψ of fewer tasks (those left out cannot be served, or are
    done, or only the changed part of a ψ̄ is checked): no task relies on a link after its
    horizon, and a scenario refuses events beyond it, as
    :func:`stldecomp.replanning.network_at` leaves them out."""
    model = scenario.network
    if model is None or not model.events:
        return {}
    horizon = max((t.interval[1] for t in tasks), default=0.0)
    if model.events[-1].at <= horizon:
        return {}
    clipped = replace(model, events=tuple(e for e in model.events if e.at <= horizon))
    # The events left are the first ones of a checked model: checked for the same agents.
    clipped.__dict__["_passed"] = set(model.__dict__.get("_passed", ()))
    return {"network": clipped}
