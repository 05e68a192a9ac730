"""The decomposition program of eq. 12, written once and independently of any solver.

For every task φ_ij on (i, j) ∉ E_c with path π_i^j (Sec. IV-A) and every edge (r, s) of the
path there is one parametric sub-task (eq. 8-10) whose set is the box H(p_rs, ν_rs) on
e_rs = x_s - x_r. The program (eq. 12) is

    minimise   Σ_(i,j) Σ_(r,s) (Π_k ν_rs[k])^-1
    subject to ⊕_(r,s) H(p_rs, ν_rs) = H(Σ p_rs, Σ ν_rs) ⊆ B_ij   for every decomposed task

(Prop. 2 for the Minkowski sum, Prop. 3 for the inclusion). All variables live in one vector
x; each constraint is a :class:`Relation` between affine expressions (:class:`~stldecomp.
geometry.Aff`) of x and a predicate set. A backend (Clarabel, cvxpy, CasADi/IPOPT) turns the
relations into its own constraints; :mod:`stldecomp.decomposition.conflicts` and
:mod:`stldecomp.decomposition.witness` add more relations for conflict-free results (Sec. V).
The witness adds its many relations of one kind as a :data:`RelationBatch` (R relations as
arrays, :class:`PointsInBoxes`, :class:`PointsInSets`): the same relations, in the same order,
without an object per relation; :meth:`Problem.each_relation` gives them one by one to the
backends that write one relation at a time.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Collection
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..geometry import Aff, AffBatch
from ..predicates import Box, Predicate
from ..scenario import Scenario
from ..tasks import AgentId, Always, Eventually, Task, TemporalOperator

__all__ = [
    "SOUNDNESS_MARGIN",
    "BoxInSet",
    "InterleavedBatches",
    "PointInBox",
    "PointInSet",
    "PointsInBoxes",
    "PointsInSets",
    "Problem",
    "Relation",
    "RelationBatch",
    "SubTask",
    "build_problem",
    "objective_scale",
    "subtask_scales",
]

#: Room, relative to the size of each original set, that the Minkowski sum of a path's boxes
#: keeps to the set's boundary in the program. Solvers meet constraints only up to their
#: tolerance (about 1e-8); this margin lets the exact floating-point check of the result hold
#: without shrinking in practice, and costs a negligible 1e-7 of volume.
SOUNDNESS_MARGIN: float = 1e-7


@dataclass(frozen=True)
class SubTask:
    """A parametric sub-task φ̄^{π_i^j}_rs (eq. 9-10): a box on e_rs with variables p, ν."""

    id: str
    parent: str
    edge: tuple[AgentId, AgentId]
    path: tuple[AgentId, ...]
    operator: TemporalOperator
    p: NDArray[np.int64]  # variable indices of the centre p_rs
    nu: NDArray[np.int64]  # variable indices of the side lengths ν_rs


@dataclass(frozen=True)
class BoxInSet:
    """H(center, size) ⊆ {h_pred >= margin} (Prop. 3)."""

    pred: Predicate
    center: Aff
    size: Aff
    margin: float
    tag: str
    tasks: tuple[str, ...] = ()


@dataclass(frozen=True)
class PointInSet:
    """h_pred(z) >= margin."""

    pred: Predicate
    z: Aff
    margin: float
    tag: str
    tasks: tuple[str, ...] = ()


@dataclass(frozen=True)
class PointInBox:
    """|z - center| <= (1 - fraction) size / 2 component-wise: z inside the box with room."""

    z: Aff
    center: Aff
    size: Aff
    fraction: float
    tag: str
    tasks: tuple[str, ...] = ()


Relation = BoxInSet | PointInSet | PointInBox


@dataclass(frozen=True)
class PointsInBoxes:
    """R relations :class:`PointInBox` as arrays: |z_r - center_r| <= (1 - fraction_r) size_r / 2.

    ``z``, ``center`` and ``size`` hold R affine vectors each; ``fraction`` (R,), ``tags`` and
    ``tasks`` one entry per relation. :meth:`relations` gives the relations one by one.
    """

    z: AffBatch
    center: AffBatch
    size: AffBatch
    fraction: NDArray[np.float64]
    tags: tuple[str, ...]
    tasks: tuple[tuple[str, ...], ...]

    def relations(self) -> list[PointInBox]:
        return [PointInBox(self.z.row(r), self.center.row(r), self.size.row(r), float(self.fraction[r]),
                           self.tags[r], self.tasks[r]) for r in range(len(self.tags))]


@dataclass(frozen=True)
class PointsInSets:
    """R relations :class:`PointInSet` as arrays: h_pred_r(z_r) >= margin_r."""

    preds: tuple[Predicate, ...]
    z: AffBatch
    margin: NDArray[np.float64]
    tags: tuple[str, ...]
    tasks: tuple[tuple[str, ...], ...]

    def relations(self) -> list[PointInSet]:
        return [PointInSet(self.preds[r], self.z.row(r), float(self.margin[r]), self.tags[r], self.tasks[r])
                for r in range(len(self.tags))]


@dataclass(frozen=True)
class InterleavedBatches:
    """Relations of several kinds in an order that alternates between them, held as one
    batch per kind: the i-th relation in order is the next one of ``batches[which[i]]``.

    The witness's task relations are so: at each instant the kept tasks' (points in sets),
    then the sub-tasks' (points in boxes). The conic backend writes each batch with its kind
    (the rows of a kind are in the order of its relations either way); :meth:`relations`
    gives the relations one by one in their order, for the backends that take them so."""

    batches: tuple[PointsInBoxes | PointsInSets, ...]
    which: NDArray[np.int64]

    def relations(self) -> list[Relation]:
        each = [iter(batch.relations()) for batch in self.batches]
        return [next(each[k]) for k in self.which.tolist()]


#: Many relations at once (what the witness adds); the same as its ``relations()``.
RelationBatch = PointsInBoxes | PointsInSets | InterleavedBatches


@dataclass
class Problem:
    """Eq. 12 (plus any conflict relations) over one variable vector of length ``num_vars``."""

    scenario: Scenario
    paths: dict[str, tuple[AgentId, ...]]
    subtasks: list[SubTask]
    relations: list[Relation | RelationBatch] = field(default_factory=list)
    num_vars: int = 0
    lower_bounds: dict[int, float] = field(default_factory=dict)  # ν >= 0
    notes: list[str] = field(default_factory=list)

    def each_relation(self) -> list[Relation]:
        """Every relation one by one, in order (a batch as its relations)."""
        out: list[Relation] = []
        for rel in self.relations:
            if isinstance(rel, (PointsInBoxes, PointsInSets, InterleavedBatches)):
                out.extend(rel.relations())
            else:
                out.append(rel)
        return out

    def new_vars(self, *shape: int) -> NDArray[np.int64]:
        count = math.prod(shape)
        idx = np.arange(self.num_vars, self.num_vars + count, dtype=np.int64).reshape(shape)
        self.num_vars += count
        return idx

    @property
    def nu_indices(self) -> NDArray[np.int64]:
        """(K, n) indices of every sub-task's ν: the objective Σ_k (Π ν_k)^-1."""
        if not self.subtasks:
            return np.zeros((0, self.scenario.dim), np.int64)
        return np.array([st.nu for st in self.subtasks], dtype=np.int64)  # np.stack, faster

    def chain(self, parent: str) -> list[SubTask]:
        """The sub-tasks of ``parent`` in path order."""
        # Called once per decomposed task: index the sub-tasks by parent instead of scanning
        # them all each time; rebuilt whenever sub-tasks were added since.
        cached = self.__dict__.get("_chains")
        if cached is None or cached[0] != len(self.subtasks):
            chains: dict[str, list[SubTask]] = {}
            for st in self.subtasks:
                chains.setdefault(st.parent, []).append(st)
            cached = (len(self.subtasks), chains)
            self.__dict__["_chains"] = cached
        return list(cached[1].get(parent, ()))


def subtask_operator(task: Task) -> TemporalOperator:
    """Eq. 10: G_[a,b] keeps [a, b]; F_[a,b] becomes F_[t̄,t̄] with t̄ = the task's target."""
    op = task.operator
    if isinstance(op, Eventually):
        t = op.target
        return Eventually(t, t, at=t)
    return Always(op.a, op.b)


#: Characters of an agent's name that are percent-encoded inside a sub-task id: the
#: separators of the id scheme and the escape character itself.
_ID_ESCAPED = "%-/~'"
_INT_TEXT = re.compile(r"-?[0-9]+")


def agent_label(agent: AgentId) -> str:
    """An agent's name as written in sub-task ids: injective, and free of ``-``, ``/`` and ``~``.

    ``%``, ``-``, ``/``, ``~`` and ``'`` are percent-encoded (``a-b`` -> ``a%2Db``); a string
    name that reads like an integer is put in quotes, so that agent ``"1"`` and agent ``1``
    differ (``'1'`` and ``1``).
    """
    text = "".join(f"%{ord(c):02X}" if c in _ID_ESCAPED else c for c in str(agent))
    if isinstance(agent, str) and _INT_TEXT.fullmatch(agent):
        return f"'{text}'"
    return text


def subtask_id(parent: str, r: AgentId, s: AgentId, taken: Collection[str] = ()) -> str:
    """The id ``<parent>/<r>-<s>`` of the sub-task of ``parent`` on path edge (r, s).

    The scheme cannot collide (docs/reliability.md): r and s are written by
    :func:`agent_label`, which never contains ``-``, ``/`` or ``~``, so ``<r>-<s>`` names one
    edge, and the text after the last ``/`` tells where the parent's id ends. Only an id
    that a user gave to another task can be equal; then ``~2``, ``~3``, ... is appended
    until the id is not in ``taken``.
    """
    return _unique(_id_base(parent, agent_label(r), agent_label(s)), taken)


def _id_base(parent: str, r_label: str, s_label: str) -> str:
    return f"{parent}/{r_label}-{s_label}"


def _unique(base: str, taken: Collection[str]) -> str:
    """``base``, or ``base~2``, ``base~3``, ... : the first not in ``taken`` (:func:`subtask_id`)."""
    candidate, k = base, 2
    while candidate in taken:
        candidate = f"{base}~{k}"
        k += 1
    return candidate


def set_scale(pred: Predicate) -> float:
    """A length that measures the size of a set, for relative margins: its
    :meth:`~stldecomp.predicates.Predicate.width` (1 for an unbounded set)."""
    width = pred.width()
    return 1.0 if width is None else max(float(width), 1e-12)


def build_problem(scenario: Scenario, paths: dict[str, tuple[AgentId, ...]]) -> Problem:
    """Variables and constraints of eq. 12 for every task in ``paths`` (id -> π_i^j)."""
    n = scenario.dim
    problem = Problem(scenario=scenario, paths=paths, subtasks=[])
    taken = {t.id for t in scenario.tasks}  # a user's id equal to a generated one keeps its own
    labels: dict[AgentId, str] = {}
    for task in scenario.tasks:
        path = paths.get(task.id)
        if path is None:
            continue
        op = subtask_operator(task)
        # p_rs then ν_rs of each edge of the path, in path order: L x 2 x n new variables
        L = len(path) - 1
        idx = problem.new_vars(L, 2, n)
        problem.lower_bounds.update(dict.fromkeys(idx[:, 1].ravel().tolist(), 0.0))
        for a in path:
            if a not in labels:
                labels[a] = agent_label(a)
        chain = []
        for m, (r, s) in enumerate(itertools.pairwise(path)):
            # subtask_id, with each agent's label made once
            sub_id = _unique(_id_base(task.id, labels[r], labels[s]), taken)
            taken.add(sub_id)
            chain.append(SubTask(sub_id, task.id, (r, s), path, op, idx[m, 0], idx[m, 1]))
        problem.subtasks.extend(chain)
        center = Aff.sum_of(idx[:, 0])
        size = Aff.sum_of(idx[:, 1])
        problem.relations.append(
            BoxInSet(task.predicate, center, size, SOUNDNESS_MARGIN * set_scale(task.predicate),
                     f"inclusion {task.id}", (task.id,))
        )
        if scenario.max_distance is not None:
            bound = Box(np.zeros(n), np.full(n, 2.0 * scenario.max_distance))
            for st in chain:
                problem.relations.append(
                    # the same relative room as the inclusion: solvers overshoot bounds by ~1e-8
                    BoxInSet(bound, Aff.var(st.p), Aff.var(st.nu), SOUNDNESS_MARGIN * set_scale(bound),
                             f"max_distance {st.id}", (task.id,))
                )
    return problem


def subtask_scales(problem: Problem) -> NDArray[np.float64]:
    """The typical value of every sub-task's term (Π ν)^-1 of eq. 12a, in sub-task order.

    A task whose set has size ℓ (:func:`set_scale`; 2 L D for an unbounded set under
    ``max_distance`` D) and whose path has L edges gets L boxes with sides of about ℓ / L,
    so each term is about (L / ℓ)^n.
    """
    cached = problem.__dict__.get("_scales")  # one value per sub-task, fixed once they exist
    if cached is not None and cached[0] == len(problem.subtasks):
        return cached[1]
    n = problem.scenario.dim
    distance = problem.scenario.max_distance
    typical: dict[str, float] = {}
    for parent, path in problem.paths.items():
        pred = problem.scenario.task(parent).predicate
        L = len(path) - 1
        if pred.is_bounded:
            ell = set_scale(pred)
        elif distance is not None:
            ell = 2.0 * L * distance
        else:
            ell = 1.0
        typical[parent] = (L / ell) ** n
    scales = np.asarray([typical[st.parent] for st in problem.subtasks], dtype=float)
    problem.__dict__["_scales"] = (len(problem.subtasks), scales)
    return scales


def objective_scale(problem: Problem) -> float:
    """A typical value of the objective Σ (Π ν)^-1 of eq. 12, to scale it to about 1: the sum
    of :func:`subtask_scales`.

    Solvers stop on absolute tolerances (about 1e-8): an objective far below 1 (large
    boxes, e.g. a half-space bounded only by ``max_distance``) would otherwise be solved
    only to that absolute accuracy, i.e. not at all relative to its value.
    """
    cached = problem.__dict__.get("_objective_scale")  # as subtask_scales: fixed once they exist
    if cached is not None and cached[0] == len(problem.subtasks):
        return float(cached[1])
    total = float(subtask_scales(problem).sum())
    scale = total if 0.0 < total < float("inf") else 1.0
    problem.__dict__["_objective_scale"] = (len(problem.subtasks), scale)
    return scale
