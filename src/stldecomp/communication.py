"""Range-limited and time-varying communication: which pairs can talk, when, and where.

The paper takes G_c = (V, E_c) fixed (Sec. II). Real radios reach a few metres, and links
fail. A :class:`Communication` model says how G_c changes:

* ``edges``: the pairs that may talk (None: every pair);
* ``range`` R: a pair talks only while ||x_i - x_j|| <= R (None: at any distance);
* ``events``: scripted changes (:class:`LinkEvent`), a link dropped or added at a time.

G_c at a time t and states x is :func:`links_at`: the pairs enabled at t (``edges`` after the
events at or before t) that are within range. A scenario given with today's list of edges
has no model (``Scenario.network`` is None) and its G_c never changes.

A link that ψ̄ relies on (it carries a task or a sub-task) must stay within range for as
long as it is relied on. Decompositions keep it within ``(1 - RANGE_MARGIN) R`` at every
witness/plan instant, the sub-task boxes on it inside that ball, and the controller keeps
it within ``(1 - LINK_BARRIER_MARGIN) R`` (``docs/communication.md``).

>>> c = Communication(edges=((1, 2), (2, 3)), range=2.0,
...                   events=(LinkEvent(5.0, drop=((2, 3),)),))
>>> x = {1: (0.0, 0.0), 2: (1.5, 0.0), 3: (4.0, 0.0)}
>>> sorted(tuple(sorted(p)) for p in links_at(c, x, 0.0))
[(1, 2)]
>>> sorted(tuple(sorted(p)) for p in c.enabled(x, 6.0))
[(1, 2)]
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import ScenarioError, quote, real_number, unknown_agent
from .tasks import AgentId

__all__ = [
    "LINK_BARRIER_MARGIN",
    "RANGE_MARGIN",
    "Communication",
    "LinkEvent",
    "Pair",
    "in_range",
    "links_at",
    "pair_key",
]

#: Room kept to the range R by the decomposition: relied-on links stay within
#: (1 - RANGE_MARGIN) R at the witness/plan instants, and their sub-task boxes inside that ball.
RANGE_MARGIN: float = 0.05
#: Room kept to R by the controller's link barrier ||x_j - x_i|| <= (1 - LINK_BARRIER_MARGIN) R;
#: looser than RANGE_MARGIN, so that it binds only when an agent falls behind its plan.
LINK_BARRIER_MARGIN: float = 0.025

Pair = tuple[AgentId, AgentId]


def pair_key(i: AgentId, j: AgentId) -> frozenset[AgentId]:
    """The undirected pair {i, j}."""
    return frozenset((i, j))


@dataclass(frozen=True)
class LinkEvent:
    """A scripted change of G_c at time ``at``: links dropped, links added (``- {at, drop, add}``)."""

    at: float
    drop: tuple[Pair, ...] = ()
    add: tuple[Pair, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "at", real_number(self.at, "communication.events[].at"))
        object.__setattr__(self, "drop", _pairs(self.drop, "communication.events[].drop"))
        object.__setattr__(self, "add", _pairs(self.add, "communication.events[].add"))

    def describe(self) -> str:
        parts = [f"drop {[list(p) for p in self.drop]}" if self.drop else "",
                 f"add {[list(p) for p in self.add]}" if self.add else ""]
        return f"t={self.at:g}: " + ", ".join(p for p in parts if p)


@dataclass(frozen=True)
class Communication:
    """The communication model: candidate pairs, a range and scripted events.

    Parameters
    ----------
    edges : pairs that may talk; None for every pair (then ``range`` must be given).
    range : R, a pair talks only while ||x_i - x_j|| <= R; None for no range limit.
    events : scripted drops and adds, applied at their time (for t >= at).
    off : for every-pair models, pairs that cannot talk at the start even within range (a
        model in force after a drop, :func:`stldecomp.replanning.network_at`).
    """

    edges: tuple[Pair, ...] | None = None
    range: float | None = None
    events: tuple[LinkEvent, ...] = field(default=())
    off: tuple[Pair, ...] = ()

    def __post_init__(self) -> None:
        if self.edges is not None:
            object.__setattr__(self, "edges", _pairs(self.edges, "communication.edges"))
        # Kept in time order; an error about an event names its place in the order given
        # (a model built in code may list events in any order; a file's are in order already).
        given = tuple(self.events)
        order = sorted(range(len(given)), key=lambda k: given[k].at)
        object.__setattr__(self, "events", tuple(given[k] for k in order))
        if order != list(range(len(given))):
            self.__dict__["_given_index"] = tuple(order)
        object.__setattr__(self, "off", _pairs(self.off, "communication.off"))
        if self.range is not None:
            object.__setattr__(self, "range", real_number(self.range, "communication.range"))

    @property
    def all_pairs(self) -> bool:
        return self.edges is None

    @property
    def limited(self) -> bool:
        """Whether a range applies (links come and go with the agents' positions)."""
        return self.range is not None

    def validate(self, agents: Sequence[AgentId], start: float, horizon: float | None) -> None:
        """Check agents, pairs and events; raise :class:`ScenarioError` naming the field.

        The model is immutable: a check that passed is remembered (per agents, start and
        horizon), so that the copies of a scenario that share its model are not checked again
        edge by edge (re-decompositions build several).
        """
        key = (tuple(agents), start)
        passed = self.__dict__.setdefault("_passed", set())
        if key not in passed:
            self._validate(agents, start)
            passed.add(key)
        if horizon is not None:
            for k, event in enumerate(self.events):
                if event.at > horizon:
                    raise ScenarioError(f"expected a time within the horizon of ψ ({horizon:g}), got "
                                        f"{event.at:g}", f"{self._event_where(k)}.at")

    def _validate(self, agents: Sequence[AgentId], start: float) -> None:
        known = set(agents)
        if self.range is not None and not (math.isfinite(self.range) and self.range > 0):
            raise ScenarioError(f"expected a finite number > 0, got {self.range!r}", "communication.range")
        if self.edges is None and self.range is None:
            raise ScenarioError("expected at least one of 'edges' and 'range'", "communication")
        enabled: set[frozenset[AgentId]] | None = None
        if self.edges is not None:
            enabled = set()
            for k, edge in enumerate(self.edges):
                key = _checked_pair(edge, known, f"communication.edges[{k}]")
                if key in enabled:
                    raise ScenarioError(f"edge {list(edge)} is listed twice", f"communication.edges[{k}]")
                enabled.add(key)
        dropped: set[frozenset[AgentId]] = set()  # for every-pair models: the pairs switched off
        if self.off and self.edges is not None:
            raise ScenarioError("'off' is only for every-pair models (without 'edges')", "communication.off")
        for k, pair in enumerate(self.off):
            key = _checked_pair(pair, known, f"communication.off[{k}]")
            if key in dropped:
                raise ScenarioError(f"pair {list(pair)} is listed twice", f"communication.off[{k}]")
            dropped.add(key)
        # The pairs switched by the events of one time: a pair switched twice at one instant
        # (dropped and added again) would leave G_c at that instant to the order of the lists.
        switched: dict[frozenset[AgentId], str] = {}
        switched_at: float | None = None
        for k, event in enumerate(self.events):
            where = self._event_where(k)
            if not math.isfinite(event.at):
                raise ScenarioError(f"expected a finite time, got {event.at!r}", f"{where}.at")
            if event.at <= start:
                raise ScenarioError(f"expected a time after the start {start:g} (write the initial "
                                    f"graph in 'edges' instead), got {event.at:g}", f"{where}.at")
            if not event.drop and not event.add:
                raise ScenarioError("expected 'drop' or 'add' (a list of pairs)", where)
            if event.at != switched_at:
                switched, switched_at = {}, event.at
            # A drop needs the link to exist at that time, an add needs it absent.
            for kind, pairs, must_exist in (("drop", event.drop, True), ("add", event.add, False)):
                for n, pair in enumerate(pairs):
                    at = f"{where}.{kind}[{n}]"
                    key = _checked_pair(pair, known, at)
                    if key in switched:
                        raise ScenarioError(f"link {list(pair)} is switched twice at t={event.at:g} "
                                            f"(first at {switched[key]}): give one change per link "
                                            "and time", at)
                    switched[key] = at
                    present = key in enabled if enabled is not None else key not in dropped
                    if present != must_exist:
                        state = "does not exist" if must_exist else "exists already"
                        raise ScenarioError(f"cannot {kind} link {list(pair)}: it {state} at "
                                            f"t={event.at:g}", at)
                    switched_on = not must_exist
                    if enabled is not None:
                        (enabled.add if switched_on else enabled.discard)(key)
                    else:
                        (dropped.discard if switched_on else dropped.add)(key)

    def _event_where(self, k: int) -> str:
        """The place of the ``k``-th event in time order, as the user listed it."""
        given = self.__dict__.get("_given_index")
        return f"communication.events[{k if given is None else given[k]}]"

    def changes_at(self, t: float) -> tuple[LinkEvent, ...]:
        """The events with time exactly ``t``."""
        return tuple(e for e in self.events if e.at == t)

    def event_times(self) -> tuple[float, ...]:
        return tuple(sorted({e.at for e in self.events}))

    def _switches(self, t: float) -> tuple[set[frozenset[AgentId]], set[frozenset[AgentId]]]:
        """Pairs added and dropped by the events at or before ``t`` (the last word wins)."""
        added: set[frozenset[AgentId]] = set()
        dropped: set[frozenset[AgentId]] = {pair_key(*p) for p in self.off}
        for event in self.events:
            if event.at > t:
                break
            for pair in event.drop:
                key = pair_key(*pair)
                added.discard(key)
                dropped.add(key)
            for pair in event.add:
                key = pair_key(*pair)
                dropped.discard(key)
                added.add(key)
        return added, dropped

    def enabled(self, states: Mapping[AgentId, Sequence[float]], t: float) -> set[frozenset[AgentId]]:
        """The pairs switched on at ``t`` (listed or every pair, after the events), ignoring range.

        For every-pair models only the pairs within range are listed (all others are off
        anyway), so that the set stays small for large teams.
        """
        if self.edges is not None:
            # Listed pairs do not depend on the states, only on the events applied by t: kept
            # per number of events applied (the model is immutable; at most one per event).
            cache = self.__dict__.setdefault("_enabled", {})
            applied = sum(1 for e in self.events if e.at <= t)
            if applied not in cache:
                added, dropped = self._switches(t)
                cache[applied] = frozenset(({pair_key(*e) for e in self.edges} | added) - dropped)
            return set(cache[applied])
        added, dropped = self._switches(t)
        return (in_range(states, self.range) | added) - dropped  # type: ignore[arg-type]


def _pairs(pairs: Iterable[Sequence[AgentId]], where: str) -> tuple[Pair, ...]:
    """``pairs`` as tuples, for a model built in code: a list of pairs, each a list or tuple
    (a string or number is no pair: ``drop=5`` raised TypeError, ``drop=("12",)`` read the
    pair ('1', '2')); the ids and the length are :func:`_checked_pair`'s."""
    if isinstance(pairs, (str, bytes)) or not isinstance(pairs, Iterable):
        raise ScenarioError(f"expected a list of pairs [i, j], got {quote(pairs)}", where)
    out = []
    for k, pair in enumerate(pairs):
        if isinstance(pair, (str, bytes)) or not isinstance(pair, Iterable):
            raise ScenarioError(f"expected a pair [i, j] of agent ids, got {quote(pair)}", f"{where}[{k}]")
        out.append(tuple(pair))
    return tuple(out)  # type: ignore[arg-type]


def _checked_pair(pair: Sequence[AgentId], known: set[AgentId], where: str) -> frozenset[AgentId]:
    if len(pair) != 2:
        raise ScenarioError(f"expected a pair [i, j] of agent ids, got {list(pair)}", where)
    for agent in pair:
        if agent not in known:
            raise ScenarioError(unknown_agent(agent, known), where)
    if pair[0] == pair[1]:
        raise ScenarioError(f"self-loop {list(pair)}: every agent talks to itself already", where)
    return pair_key(*pair)


def distance(states: Mapping[AgentId, Sequence[float]], i: AgentId, j: AgentId) -> float:
    """||x_j - x_i||_2."""
    return float(np.linalg.norm(np.asarray(states[j], float) - np.asarray(states[i], float)))


def in_range(states: Mapping[AgentId, Sequence[float]], radius: float) -> set[frozenset[AgentId]]:
    """Every pair {i, j} with ||x_i - x_j|| <= radius (a k-d tree: fast for large teams)."""
    ids = list(states)
    if len(ids) < 2:
        return set()
    points = np.asarray([states[a] for a in ids], dtype=float)
    if len(ids) <= 64:
        pairs: Iterable[tuple[int, int]] = (
            (a, b) for a, b in itertools.combinations(range(len(ids)), 2)
            if np.linalg.norm(points[a] - points[b]) <= radius)
    else:
        from scipy.spatial import cKDTree

        pairs = cKDTree(points).query_pairs(radius)
    return {pair_key(ids[a], ids[b]) for a, b in pairs}


def links_at(
    model: Communication, states: Mapping[AgentId, Sequence[float]], t: float
) -> set[frozenset[AgentId]]:
    """E_c at time ``t`` for the agents at ``states``: enabled pairs within range."""
    enabled = model.enabled(states, t)
    if model.range is None:
        return enabled
    R = model.range
    return {key for key in enabled if distance(states, *tuple(key)) <= R}
