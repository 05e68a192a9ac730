"""Paper mode of conflict prevention: the convex constraints of Lemmas 2-5 added to eq. 12.

For ψ̄ (kept tasks of ψ on communication edges, and the parametric sub-tasks of the program,
all seen along one direction per edge) :func:`add_lemma_constraints` appends

* for every pair of tasks on one edge of G_ψ̄ whose intervals meet the conditions of Facts 1-2
  (:func:`stldecomp.conflicts.pair_pattern`):

  - Lemma 2 (type 1: both act as G, overlapping intervals): the set of the task with the
    shorter interval inside the set of the longer (eq. 15a-b; equal lengths: the later task,
    in the order of ψ̄, inside the earlier), and a parametric box always inside a kept set
    (eq. 15c); an F sub-task F_[t̄,t̄] counts as G on its instant, so a G sub-task and an F
    sub-task give the F box inside the G box (Lemma 3, eq. 16c);
  - Lemma 3 (type 2: a G task and an F task whose interval lies inside the G interval): the
    F box inside the G set or box (eq. 16a, 16c), or the G box inside a kept F set (eq. 16b).

  Applied to every pair, the rule orders the boxes active at any instant by inclusion: on an
  edge with three or more G tasks of unequal intervals the smallest active box lies in every
  active set, so the conjunction on the edge holds at every instant at which a box is active.

* for every cycle ω of G_ψ̄ with at most ``max_cycle_length`` agents and every combination of
  its conjuncts (Remark 3) whose intervals meet the conditions of Lemma 4 or 5
  (:func:`stldecomp.conflicts.cycle_pattern`), with at least one parametric box, the
  inclusion of eq. 16 / Lemma 4,

      ⊕_{k in I} B_ω[k,k+1]  ⊆  -⊕_{k in O} B_ω[k,k+1],     I ∪ O = the cycle's edges.

Which sets go on which side (the choice of p and of the orientation in eq. 16):

* the *contained* side I holds every parametric box of the combination: their Minkowski sum
  is the box H(Σ ±p, Σ ν) (Prop. 2; a box traversed against its edge enters as H(-p, ν)), so
  the inclusion is the exact vertex condition of Prop. 3 and stays convex. Boxes can shrink,
  so this side never forces a box to be large;
* the *containing* side O holds every kept set. Their Minkowski sum enters exactly when it is
  a known set: one set, balls only (a ball: centres and radii add) or boxes only (a box).
  Otherwise each kept set is replaced by its largest inscribed box (Remark 4,
  :func:`stldecomp.geometry.inner_box`) and they add as boxes. An inner approximation on the
  containing side keeps eq. 16 true of the real sets (a smaller container only strengthens
  it). (For the conclusion that matters -- 0 ∈ ⊕_k B_k, which rules out the conflict -- an
  inner approximation would be safe on either side, since any point of the smaller sets is
  a point of the real ones; but kept sets on the contained side would force the boxes to be
  large enough to hold a whole kept set, which the eq. 12 inclusions rarely allow.)
* a combination of parametric boxes only has no kept set for O: there I is the single box
  whose parent set is smallest (ties: first along the cycle) and O the other boxes, so that
  H(p_k, ν_k) ⊆ H(-Σ p_o, Σ ν_o) -- the least restrictive split, as p = 1 asks only one box
  to fit in the sum of the others.

Two kept sets that must meet are data: if they do not, ψ itself has the conflict, and
:func:`stldecomp.conflicts.find_conflicts` on ψ reports it before decomposing.

Every relation is convex and of a kind all backends understand: a box inside a kept set is a
:class:`BoxInSet` (polytope rows scaled to unit normals, so that the margin is a length); a
box inside a parametric box H(P_o, S_o) is written exactly as two :class:`PointInBox`
relations, its lowest corner P_i - S_i/2 and its highest corner P_i + S_i/2 inside H(P_o, S_o)
(together they give P_o - S_o/2 <= P_i - S_i/2 and P_i + S_i/2 <= P_o + S_o/2). Each relation
keeps a room of ``LEMMA_MARGIN`` (relative) so that the exact checks of the result pass beyond
the solver's tolerance. Tags start with ``"lemma"`` and ``tasks`` names the tasks of ψ
involved (the parent of a sub-task), for :func:`stldecomp.decomposition.diagnose.diagnose_infeasibility`.
"""

from __future__ import annotations

import functools
import itertools
import operator
from collections.abc import Sequence
from dataclasses import dataclass, replace

from ..conflicts import acts_as_always, bounded_cycles, cycle_pattern, pair_pattern
from ..geometry import Aff, inner_box
from ..predicates import Box, Predicate
from ..scenario import edge_key
from ..tasks import AgentId, Always, TemporalOperator
from .problem import BoxInSet, PointInBox, Problem, Relation, set_scale

__all__ = ["INNER_BOX_BOUND_FACTOR", "LEMMA_MARGIN", "LEMMA_TAG", "add_lemma_constraints"]

#: Room kept by every Lemma relation: a box inside a kept set keeps LEMMA_MARGIN times the
#: set's size to its boundary, a box inside a parametric box LEMMA_MARGIN times the outer
#: box's half-size. Like SOUNDNESS_MARGIN, it only needs to exceed the solver's tolerance.
LEMMA_MARGIN: float = 1e-7
#: Prefix of the tag of every relation added here.
LEMMA_TAG: str = "lemma"
#: An unbounded kept set that must be replaced by an inner box (Remark 4) is first cut to
#: the cube |z_k| <= this factor times the largest coordinate of the scenario's bounded sets
#: (or to ``max_distance`` when the scenario sets one).
INNER_BOX_BOUND_FACTOR: float = 10.0


@dataclass(frozen=True)
class _Item:
    """A task of ψ̄ on an edge as the program sees it: a kept set or a parametric box.

    ``pred`` (kept) or ``center``/``size`` (sub-task) describe the set of e_uv for
    ``edge = (u, v)``; ``task_id`` is the id in ψ (the parent of a sub-task).
    """

    id: str
    task_id: str
    edge: tuple[AgentId, AgentId]
    operator: TemporalOperator
    position: int
    scale: float
    pred: Predicate | None = None
    center: Aff | None = None
    size: Aff | None = None

    @property
    def parametric(self) -> bool:
        return self.pred is None


class _Sets:
    """Items seen along either direction of their edge, with flipped sets and inner boxes cached."""

    def __init__(self, bound: float) -> None:
        self.bound = bound
        self._flip: dict[str, Predicate] = {}
        self._inner: dict[tuple[str, tuple[AgentId, AgentId]], Box] = {}

    def along(self, item: _Item, u: AgentId, v: AgentId) -> _Item:
        if item.edge == (u, v):
            return item
        if item.parametric:
            assert item.center is not None
            return replace(item, edge=(u, v), center=-item.center)
        if item.id not in self._flip:
            self._flip[item.id] = item.pred.flip()  # type: ignore[union-attr]
        return replace(item, edge=(u, v), pred=self._flip[item.id])

    def unit(self, item: _Item) -> Predicate:
        """The item's set with polytope rows scaled to unit normals (margins become lengths)."""
        pred = item.pred
        assert pred is not None
        return pred.unit()

    def inner(self, item: _Item) -> Box:
        """The largest box inside the item's set (Remark 4), cut to the bound if unbounded."""
        key = (item.id, item.edge)
        if key not in self._inner:
            pred = item.pred
            assert pred is not None
            self._inner[key] = inner_box(pred, None if pred.is_bounded else self.bound)
        return self._inner[key]


def _items(problem: Problem) -> list[_Item]:
    scenario = problem.scenario
    decomposed = set(problem.paths)
    items: list[_Item] = []
    for task in scenario.tasks:
        if task.edge is None or task.id in decomposed:
            continue
        items.append(_Item(task.id, task.id, task.edge, task.operator, len(items),
                           set_scale(task.predicate), pred=task.predicate))
    for st in problem.subtasks:
        parent = scenario.task(st.parent)
        items.append(_Item(st.id, st.parent, st.edge, st.operator, len(items),
                           set_scale(parent.predicate), center=Aff.var(st.p), size=Aff.var(st.nu)))
    return items


def _inner_box_bound(problem: Problem) -> float:
    scenario = problem.scenario
    if scenario.max_distance is not None:
        return scenario.max_distance
    largest = 1.0
    for task in scenario.tasks:
        # the largest coordinate of a bounded set; for an unbounded one the distance of its
        # facets from the origin, so that the cube meets the set
        largest = max(largest, task.predicate.extent())
    return INNER_BOX_BOUND_FACTOR * largest


def _box_in_box(
    inner: tuple[Aff, Aff], outer: tuple[Aff, Aff], tag: str, tasks: tuple[str, ...]
) -> list[Relation]:
    """H(P_i, S_i) ⊆ H(P_o, S_o) with room, as its two extreme corners in the outer box."""
    P, S = inner
    low, high = P + S.scaled(-0.5), P + S.scaled(0.5)
    return [PointInBox(low, outer[0], outer[1], LEMMA_MARGIN, f"{tag} (lowest corner)", tasks),
            PointInBox(high, outer[0], outer[1], LEMMA_MARGIN, f"{tag} (highest corner)", tasks)]


def _box_in_set(
    pred: Predicate, box: tuple[Aff, Aff], tag: str, tasks: tuple[str, ...]
) -> Relation:
    return BoxInSet(pred, box[0], box[1], LEMMA_MARGIN * set_scale(pred), tag, tasks)


def _names(*items: _Item) -> tuple[str, ...]:
    return tuple(dict.fromkeys(item.task_id for item in items))


def _pair_relations(sets: _Sets, x: _Item, y: _Item) -> list[Relation]:
    """Lemmas 2-3 for two tasks on one edge, both seen along x.edge."""
    if pair_pattern(x.operator, y.operator) is None or not (x.parametric or y.parametric):
        return []
    u, v = x.edge
    if acts_as_always(x.operator) and acts_as_always(y.operator):
        if x.parametric != y.parametric:
            inner, outer = (x, y) if x.parametric else (y, x)  # eq. 15c
        else:
            # eq. 15a-b: the shorter interval inside the longer; ties: the later inside the earlier
            longer = max((x, y), key=lambda it: (_length(it.operator), -it.position))
            inner, outer = (y, x) if longer is x else (x, y)
        lemma = 2 if (isinstance(x.operator, Always) and isinstance(y.operator, Always)) else 3
    else:
        g, f = (x, y) if isinstance(x.operator, Always) else (y, x)
        if not g.parametric:
            return []  # an F task not pinned to an instant is a kept task: both are data
        inner, outer = g, f  # eq. 16b: the G box inside the kept F set
        lemma = 3
    tag = f"{LEMMA_TAG} {lemma}: {inner.id} inside {outer.id} on e({u},{v})"
    tasks = _names(inner, outer)
    box = (inner.center, inner.size)
    if outer.parametric:
        return _box_in_box(box, (outer.center, outer.size), tag, tasks)  # type: ignore[arg-type]
    return [_box_in_set(sets.unit(outer), box, tag, tasks)]  # type: ignore[arg-type]


def _length(op: TemporalOperator) -> float:
    return op.b - op.a


def _sum(affs: Sequence[Aff]) -> Aff:
    return functools.reduce(operator.add, affs)


def _kept_sum(sets: _Sets, kept: Sequence[_Item]) -> tuple[Predicate, bool]:
    """⊕ of the kept sets of a combination, exact when possible; True if Remark 4 was used."""
    preds = [item.pred for item in kept]
    if len(kept) == 1:
        return sets.unit(kept[0]), False
    exact: Predicate | None = preds[0]
    for pred in preds[1:]:  # a known sum (balls alone, boxes alone), else None
        exact = exact.sum_exact(pred) if exact is not None and pred is not None else None
    if exact is not None:
        return exact, False
    boxes = [sets.inner(item) for item in kept]
    total = functools.reduce(Box.minkowski_sum, boxes)
    return total, True


def _cycle_relations(
    sets: _Sets, combo: Sequence[_Item], closed: tuple[AgentId, ...]
) -> tuple[list[Relation], bool]:
    """Eq. 16 for one combination of tasks around a cycle (all seen along the cycle)."""
    boxes = [item for item in combo if item.parametric]
    kept = [item for item in combo if not item.parametric]
    path = "-".join(str(a) for a in closed)
    tasks = _names(*combo)
    ids = ", ".join(item.id for item in combo)
    if kept:
        total, approximated = _kept_sum(sets, kept)
        centre = _sum([item.center for item in boxes])  # type: ignore[misc]
        size = _sum([item.size for item in boxes])  # type: ignore[misc]
        tag = f"{LEMMA_TAG} 4: boxes inside minus the kept sets around {path} ({ids})"
        return [_box_in_set(total.flip(), (centre, size), tag, tasks)], approximated
    first = min(boxes, key=lambda item: (item.scale, combo.index(item)))
    others = [item for item in boxes if item is not first]
    outer = (-_sum([item.center for item in others]), _sum([item.size for item in others]))  # type: ignore[misc]
    tag = f"{LEMMA_TAG} 4: {first.id} inside minus the other boxes around {path} ({ids})"
    return _box_in_box((first.center, first.size), outer, tag, tasks), False  # type: ignore[arg-type]


def add_lemma_constraints(problem: Problem, max_cycle_length: int) -> list[str]:
    """Append the relations of Lemmas 2-5 to ``problem.relations`` (Theorem 2).

    Parameters
    ----------
    problem : eq. 12 as built by :func:`~stldecomp.decomposition.problem.build_problem`.
    max_cycle_length : the longest cycle (number of agents) of G_ψ̄ given eq. 16 relations.

    Returns
    -------
    list of str
        Notes for the user: how many relations of each lemma were added, which kept sets were
        under-approximated by inner boxes (Remark 4), and a warning for each group of longer
        cycles that the limit left out.
    """
    scenario = problem.scenario
    sets = _Sets(_inner_box_bound(problem))
    groups: dict[frozenset[AgentId], list[_Item]] = {}
    for item in _items(problem):
        groups.setdefault(edge_key(*item.edge), []).append(item)
    start = len(problem.relations)
    # Lemmas 2-3: pairs on one edge, both seen along the first task's direction.
    pair_count = 0
    for items in groups.values():
        u, v = items[0].edge
        along = [sets.along(item, u, v) for item in items]
        for x, y in itertools.combinations(along, 2):
            rels = _pair_relations(sets, x, y)
            pair_count += bool(rels)
            problem.relations.extend(rels)
    # Lemmas 4-5: cycles of G_ψ̄, every combination of conjuncts (Remark 3).
    enum = bounded_cycles((tuple(k) for k in groups), scenario.agent_ids, max_cycle_length)  # type: ignore[misc]
    cycle_count = 0
    approximated: set[str] = set()
    for cycle in enum.cycles:
        closed = (*cycle, cycle[0])
        per_edge = [[sets.along(item, u, v) for item in groups[edge_key(u, v)]]
                    for u, v in itertools.pairwise(closed)]
        for combo in itertools.product(*per_edge):
            if cycle_pattern([item.operator for item in combo]) is None:
                continue
            if not any(item.parametric for item in combo):
                continue  # kept sets only: a cycle of ψ itself
            rels, approx = _cycle_relations(sets, combo, closed)
            problem.relations.extend(rels)
            cycle_count += 1
            if approx:
                approximated.update(item.id for item in combo if not item.parametric)
    notes = [(f"Lemmas 2-3: {pair_count} pair(s) of tasks on one edge constrained; Lemmas 4-5: "
             f"{cycle_count} cycle combination(s) constrained (eq. 16) on {len(enum.cycles)} "
             f"cycle(s) of at most {max_cycle_length} agents; "
             f"{len(problem.relations) - start} relations")]
    if approximated:
        notes.append("Remark 4: the kept sets of " + ", ".join(sorted(approximated))
                     + " enter Minkowski sums of eq. 16 as their largest inscribed boxes")
    notes.extend(f"Lemmas 4-5 not applied to every cycle: {w}" for w in enum.warnings)
    return notes
