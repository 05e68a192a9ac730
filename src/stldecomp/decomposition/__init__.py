"""Decomposition of ψ into ψ̄ (Problem 1, Lemma 1, Thm. 1): paths, the program, a verified result.

:func:`decompose` runs six stages, each a function that can be called (and tested) alone:

1. :func:`plan` -- pre-checks of ψ and the paths π_i^j of the tasks to decompose (Sec. IV-A);
2. :func:`build` -- the program: eq. 12 and the conflict relations of the chosen mode;
3. :func:`solve` -- the backend (:mod:`.backends`) returns a :class:`~stldecomp.solvers.SolverResult`;
   :func:`failure` turns a failed solve into the error that explains it;
4. :func:`extract` -- the sub-task boxes, shrunk if needed to pass the exact check (Prop. 3);
5. :func:`assemble` -- ψ̄ (eq. 6) with its typed :class:`DecompositionInfo`;
6. :func:`certify` -- the independent verifier (:func:`stldecomp.verify`).

>>> from stldecomp import Scenario, Task, Always, Ball, decompose
>>> s = Scenario(name="line", dim=2, agents={1: (0, 0), 2: (1, 0), 3: (2, 0)},
...              communication=((1, 2), (2, 3)),
...              tasks=(Task(Always(1, 5), Ball((4.0, 0.0), 1.0), edge=(1, 3)),))
>>> d = decompose(s)
>>> [t.id for t in d.scenario.tasks]
['phi_1_3/1-2', 'phi_1_3/2-3']
>>> d.verdict.ok
True
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from ..errors import ConflictError, DecompositionError, InfeasibleError, UnboundedError
from ..exact import box_sum_in_set, box_sums_in_sets
from ..graphs import neighbours, task_paths
from ..plan import Plan
from ..predicates import Box, Predicate
from ..scenario import Scenario
from ..solvers import SolverResult, SolverStatus
from ..tasks import AgentId, Task
from ..verification import Verdict, verify
from .backends import DEFAULT_BACKEND, backend_names, get_backend
from .links import add_range_relations
from .problem import Problem, SubTask, build_problem
from .result import Decomposition, DecompositionInfo, Timings
from .scaling import scale_scenario, unit_of, unscale_boxes, unscale_result, unscale_witness
from .twostage import TWO_STAGE_MIN_SUBTASKS, TwoStage, solve_two_stage
from .witness import WITNESS_MARGIN, WitnessLayout, add_witness_constraints

__all__ = [
    "SHRINK_STEP",
    "SHRINK_TRIES",
    "Backend",
    "Built",
    "ConflictMode",
    "Decomposition",
    "DecompositionInfo",
    "Extracted",
    "PlanChoice",
    "SolveMethod",
    "assemble",
    "backend_names",
    "build",
    "certify",
    "decompose",
    "extract",
    "failure",
    "plan",
    "reference_plan",
    "solve",
]

#: A backend name (:func:`~.backends.backend_names`).
Backend = str
ConflictMode = Literal["witness", "lemmas", "none"]
CONFLICT_MODES: tuple[str, ...] = ("witness", "lemmas", "none")
#: How the witness program is solved: ``"two-stage"`` (:mod:`.twostage`: a lower bound, the
#: restricted program, the coupled one only as a fall-back), ``"coupled"`` (the witness
#: program as one), or ``"auto"`` (two-stage from TWO_STAGE_MIN_SUBTASKS sub-tasks on, with
#: the Clarabel backend and witness conflicts; coupled otherwise).
SolveMethod = Literal["auto", "two-stage", "coupled"]
SOLVE_METHODS: tuple[str, ...] = ("auto", "two-stage", "coupled")
#: The plan returned with ψ̄ (what the witness controller tracks): ``"witness"`` (the
#: program's own witness joined by straight lines, checked exactly when first used; no
#: further program; in the Lemma and no-conflict modes, which have no witness, the deepest
#: plan when first used), ``"deepest"`` (:func:`reference_plan`: the plan on ψ̄ with the
#: largest common depth, one more program as large as the witness program, made in
#: ``decompose``) or ``"none"``. docs/control.md has what the controller gets from each.
PlanChoice = Literal["witness", "deepest", "none"]
PLAN_CHOICES: tuple[str, ...] = ("witness", "deepest", "none")

#: First relative shrink applied to a path's box sizes when the solver's answer misses the
#: exact containment check by its tolerance; doubled on every further try.
SHRINK_STEP: float = 1e-9
#: How many times the shrink is doubled before the decomposition is declared failed
#: (the last try shrinks by SHRINK_STEP * 2**(SHRINK_TRIES - 1), about 5e-4).
SHRINK_TRIES: int = 20


def _cycle_limit(max_cycle_length: int | None) -> int:
    from ..conflicts import DEFAULT_MAX_CYCLE_LENGTH

    return DEFAULT_MAX_CYCLE_LENGTH if max_cycle_length is None else max_cycle_length


def _check_original(scenario: Scenario, max_cycle_length: int | None) -> None:
    """The paper assumes ψ free of conflicts (Sec. V-A): check it, and stop if it is not."""
    from ..conflicts import find_conflicts
    from ..satisfiability import joint_satisfiability

    report = find_conflicts(scenario, _cycle_limit(max_cycle_length))
    if report.conflicts:
        first = report.conflicts[0]
        raise ConflictError(f"the original task ψ has {len(report.conflicts)} conflicting "
                            f"conjunction(s); first: {first.message}", tuple(first.tasks))
    # Def. 2 (a conflicting conjunction: no trajectory at all satisfies it); the speed bound is
    # the plan's business (witness mode), and its failures are diagnosed there.
    sat = joint_satisfiability(scenario, speed=False)
    if not sat.satisfiable:
        raise ConflictError(f"the original task ψ is unsatisfiable: {sat.message}", sat.tasks)


# ------------------------------------------------------------------------------ stages
def plan(scenario: Scenario, conflicts: ConflictMode = "witness",
         max_cycle_length: int | None = None) -> dict[str, tuple[AgentId, ...]]:
    """Stage 1: check ψ where the mode needs it, and choose the path π_i^j of every task to
    decompose (task id -> agents along the path).

    In witness mode a feasible program proves ψ̄, and so ψ, satisfiable; ψ is examined only
    if the program turns out infeasible (:func:`failure`), which is where a conflict in ψ
    would show. The other modes cannot tell, so they check ψ first. Raises
    :class:`ConflictError`, :class:`DisconnectedError` or :class:`UnboundedError`.
    """
    if conflicts not in CONFLICT_MODES:
        raise ValueError(f"unknown conflict mode {conflicts!r}: expected 'witness', 'lemmas' or 'none'")
    if conflicts != "witness":
        _check_original(scenario, max_cycle_length)
    # G_c as neighbour sets (the same shortest paths as networkx's graph, without importing it)
    paths = task_paths(scenario, neighbours(scenario))
    for task_id in paths:
        task = scenario.task(task_id)
        if not task.predicate.is_bounded and scenario.max_distance is None:
            raise UnboundedError(
                f"task {task_id} has an unbounded set ({task.predicate.kind}), so eq. 12 is "
                f"unbounded: set 'max_distance' in the scenario to bound the sub-task boxes",
                (task_id,),
            )
    return paths


@dataclass(frozen=True)
class Built:
    """Stage 2's output: the program and, in witness mode, where the witness lives."""

    problem: Problem
    layout: WitnessLayout | None = None


def build(scenario: Scenario, paths: dict[str, tuple[AgentId, ...]], conflicts: ConflictMode = "witness",
          max_cycle_length: int | None = None, witness_margin: float | None = None) -> Built:
    """Stage 2: eq. 12 for ``paths`` plus the relations of the conflict mode (Sec. V)."""
    problem = build_problem(scenario, paths)
    link_tasks = add_range_relations(problem)  # [] unless the communication has a range
    layout = None
    if conflicts == "witness":
        layout = add_witness_constraints(problem, WITNESS_MARGIN if witness_margin is None else witness_margin,
                                         extra=link_tasks)
    elif conflicts == "lemmas":
        from .lemmas import add_lemma_constraints

        problem.notes.extend(add_lemma_constraints(problem, _cycle_limit(max_cycle_length)))
    return Built(problem, layout)


def solve(problem: Problem, backend: Backend = DEFAULT_BACKEND) -> SolverResult:
    """Stage 3: solve the program with a registered backend (a program without variables is
    solved at once)."""
    solver = get_backend(backend)
    if not problem.num_vars:
        return SolverResult.empty()
    try:
        return solver.solve(problem)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # noqa: BLE001 - a solver panic (pyo3 PanicException) or crash
        # A failed solve, reported by failure() with the tasks concerned, never a traceback.
        word = " ".join(str(exc).split())[:120] or type(exc).__name__
        return SolverResult(SolverStatus.NUMERICAL_ERROR, f"{type(exc).__name__}: {word}",
                            np.full(problem.num_vars, np.nan), float("nan"), float("nan"), 0, 0.0)


def failure(scenario: Scenario, problem: Problem, result: SolverResult, conflicts: ConflictMode,
            max_cycle_length: int | None = None) -> DecompositionError:
    """The error that explains a failed solve: a conflict in ψ, the tasks that force an
    infeasible program (:func:`~.diagnose.diagnose_infeasibility`), or the solver's failure."""
    names = tuple(problem.paths)
    status = result.raw_status or result.status.value
    if result.status.infeasible:
        if conflicts == "witness":
            _check_original(scenario, max_cycle_length)
        if conflicts != "none":
            from .diagnose import diagnose_infeasibility

            names = diagnose_infeasibility(problem) or names
        bound = ("" if scenario.max_distance is None else
                 f" (the scenario's max_distance = {scenario.max_distance:g} also bounds every "
                 f"sub-task box: a value too small for these tasks' sets makes it infeasible)")
        return InfeasibleError(f"the decomposition program is infeasible ({status}) with the "
                               f"{conflicts} conflict constraints; tasks that force it: "
                               f"{', '.join(names)}{bound}", names)
    if result.status.stalled:
        return DecompositionError(f"the solver stopped without an answer or a certificate "
                                  f"({status}), so nothing is claimed about feasibility; tasks "
                                  f"involved: {', '.join(names)}", names)
    return DecompositionError(f"the solver failed ({status}); tasks involved: {', '.join(names)}", names)


@dataclass(frozen=True)
class Extracted:
    """Stage 4's output: the box of every sub-task (by id) and notes on any shrinking."""

    boxes: dict[str, Box]
    notes: tuple[str, ...] = ()


def extract(problem: Problem, result: SolverResult) -> Extracted:
    """Stage 4: the sub-task boxes H(p, ν) of the solution, each path's boxes shrunk until
    their Minkowski sum passes the exact check of Prop. 3."""
    boxes, centers, sizes = _boxes(problem, result.x)
    notes = _shrink_into_sets(problem, boxes, centers, sizes)
    return Extracted(boxes, tuple(notes))


def assemble(scenario: Scenario, problem: Problem, extracted: Extracted, result: SolverResult,
             backend: Backend, conflicts: ConflictMode, timings: Timings | None = None,
             ) -> tuple[Scenario, DecompositionInfo]:
    """Stage 5: ψ̄ (eq. 6) and its info record (which ψ̄'s ``decomposition:`` section holds)."""
    boxes = extracted.boxes
    # each path's chain in path order (Problem.chain), in one pass over the sub-tasks
    volumes: dict[str, dict[str, float]] = {parent: {} for parent in problem.paths}
    for st in problem.subtasks:
        chain = volumes.get(st.parent)
        if chain is not None:
            chain[st.id] = boxes[st.id].volume
    info = DecompositionInfo(
        status=result.status.value,
        solver=backend,
        objective=float(sum(1.0 / b.volume for b in boxes.values())),
        solver_objective=float(result.objective),
        duality_gap=float(result.duality_gap),
        iterations=int(result.iterations),
        paths=dict(problem.paths),
        volumes=volumes,
        conflicts=conflicts,
        notes=(*problem.notes, *extracted.notes),
        solver_status=result.raw_status,
        timings=timings,
    )
    return _psi_bar(scenario, problem, boxes, info), info


def certify(original: Scenario, psi_bar: Scenario, conflicts: ConflictMode,
            max_cycle_length: int | None = None,
            witness: dict[float, dict[AgentId, tuple[float, ...]]] | Plan | None = None) -> Verdict:
    """Stage 6: the independent verdict on ψ̄; raises :class:`DecompositionError` if it fails."""
    verdict = verify(original, psi_bar, conflicts=conflicts != "none",
                     max_cycle_length=max_cycle_length, witness=witness)
    if not verdict.ok:
        tasks = tuple(t.parent for t in psi_bar.tasks if t.parent is not None)
        raise DecompositionError("the decomposition failed independent verification: "
                                 + "; ".join(verdict.reasons), tuple(dict.fromkeys(tasks)))
    return verdict


def _boxes(problem: Problem, x: np.ndarray) -> tuple[dict[str, Box], list[list[float]], list[list[float]]]:
    """The boxes H(p, ν) of the solution, ν clipped to (0, ∞) (:func:`_safe_box`), by id,
    and their centres and sizes as rows of floats in the order of ``problem.subtasks``."""
    subtasks = problem.subtasks
    if not subtasks:
        return {}, [], []
    # All boxes at once: one gather and one tolist (every p, then every ν), then plain
    # floats, instead of numpy calls per box or on a few numbers (issue 15).
    K, n = len(subtasks), problem.scenario.dim
    values = x[np.concatenate([*(st.p for st in subtasks), *(st.nu for st in subtasks)])].tolist()
    if len(values) != 2 * K * n or not all(map(math.isfinite, values)):
        # Box's own checks say which number is wrong
        boxes = {st.id: _safe_box(x[st.p], np.maximum(x[st.nu], 0.0)) for st in subtasks}
        return boxes, [list(b.center) for b in boxes.values()], [list(b.size) for b in boxes.values()]
    cut = K * n
    if min(values[cut:]) <= _TINY:  # ν clipped to the least positive float, as np.maximum does
        values[cut:] = [max(_TINY, v) for v in values[cut:]]
    centers = [values[k:k + n] for k in range(0, cut, n)]
    sizes = [values[k:k + n] for k in range(cut, 2 * cut, n)]
    boxes = {st.id: Box.from_checked(tuple(c), tuple(s)) for st, c, s in zip(subtasks, centers, sizes)}
    return boxes, centers, sizes


_TINY: float = float(np.finfo(float).tiny)


def _safe_box(p: np.ndarray, nu: np.ndarray) -> Box:
    return Box(p, np.maximum(nu, _TINY))


def _shrink_into_sets(problem: Problem, boxes: dict[str, Box], centers: list[list[float]],
                      sizes: list[list[float]]) -> list[str]:
    """Shrink each path's boxes until their Minkowski sum passes the exact check (Prop. 3).

    ``centers`` and ``sizes`` are the boxes' numbers as rows in the order of
    ``problem.subtasks`` (:func:`_boxes`): a chain's rows are what its boxes hold, bit for
    bit. The verifier's exact test (:mod:`stldecomp.exact`), so that what passes here
    verifies: first on the solver's boxes of all paths at once
    (:func:`~stldecomp.exact.box_sums_in_sets`), then, for a path that fails, on its boxes
    shrunk by SHRINK_STEP, doubled on every try.
    """
    notes: list[str] = []
    if not problem.paths:
        return notes
    scenario = problem.scenario
    parents = list(problem.paths)
    slot = {parent: j for j, parent in enumerate(parents)}
    owner = [slot[st.parent] for st in problem.subtasks]
    preds = [scenario.task(parent).predicate for parent in parents]
    inside = box_sums_in_sets(preds, owner, centers, sizes)
    for j in [j for j, ok in enumerate(inside) if not ok]:
        parent, pred = parents[j], preds[j]
        at = [k for k, o in enumerate(owner) if o == j]
        chain_centers = np.array([centers[k] for k in at])
        chain_sizes = np.array([sizes[k] for k in at])
        for attempt in range(SHRINK_TRIES):
            factor = SHRINK_STEP * 2.0**attempt
            shrunk = chain_sizes * (1.0 - factor)
            if box_sum_in_set(pred, chain_centers, shrunk):
                boxes.update({st.id: Box(boxes[st.id].center, size)
                              for st, size in zip(problem.chain(parent), shrunk, strict=True)})
                notes.append(f"{parent}: boxes shrunk by a factor {factor:.1e} to pass the exact check")
                break
        else:
            raise DecompositionError(
                f"the solver's boxes for task {parent} leave its set and shrinking did not help"
                + _thinness(pred), (parent,),
            )
    return notes


#: Sets whose narrowest side is below this fraction of their widest are called thin in
#: error messages (the solver's accuracy is relative to the widest side).
THIN_ASPECT: float = 1e-4


def _thinness(pred: Predicate) -> str:
    """A note for an error about a set too thin for the solver's accuracy, or ""."""
    bounds = pred.bounds()
    if bounds is None:
        return ""
    sides = np.asarray(bounds[1]) - np.asarray(bounds[0])
    aspect = float(np.min(sides) / np.max(sides)) if np.max(sides) > 0 else 0.0
    if aspect >= THIN_ASPECT:
        return ""
    return (f" (the set is thin: its narrowest side is {aspect:.1e} times its widest, below the "
            f"{THIN_ASPECT:g} the solver resolves; widen it or rotate the task's frame)")


def _psi_bar(scenario: Scenario, problem: Problem, boxes: dict[str, Box],
             info: DecompositionInfo) -> Scenario:
    """ψ̄ of eq. 6: kept tasks as they are, each decomposed task replaced by its chain.

    The kept tasks are ψ's own, validated with it. The sub-tasks are valid by construction,
    and Scenario.derive takes them as proven (their ids are checked, as every task's): the
    path π_i^j of a sub-task is a shortest path of G_c (stage 1,
    :func:`~stldecomp.graphs.task_paths`, on the neighbours that Scenario's E_c gives) or
    the task's own path, which Scenario validated with ψ, so its agents are agents of ψ, it
    repeats none and its steps are edges of E_c; the sub-task's edge (r, s) is one of its
    steps (:func:`~.problem.build_problem`), so r and s differ; its box has the dimension
    of the solution's p and ν, that of ψ. The independent verifier checks each of these
    again on ψ̄ (every task on an agent or an edge of G_c, every chain a path of G_c without
    repeats, every sub-task's path field).
    """
    chains: dict[str, list[SubTask]] = {}
    for st in problem.subtasks:
        chains.setdefault(st.parent, []).append(st)
    tasks: list[Task] = []
    made: list[Task] = []
    for task in scenario.tasks:
        if task.id not in chains:
            tasks.append(task)
            continue
        for st in chains[task.id]:
            sub = Task.from_checked(st.operator, boxes[st.id], edge=st.edge, id=st.id,
                                    parent=st.parent, path=tuple(st.path))
            made.append(sub)
            tasks.append(sub)
    return scenario.derive(tasks=tuple(tasks), proven=made, name=f"{scenario.name}-decomposed",
                           decomposition=info.to_dict())


def decompose(
    scenario: Scenario,
    backend: Backend = DEFAULT_BACKEND,
    conflicts: ConflictMode = "witness",
    max_cycle_length: int | None = None,
    witness_margin: float | None = None,
    *,
    t0: float | None = None,
    states: Mapping[AgentId, Sequence[float]] | None = None,
    met: Iterable[str] = (),
    method: SolveMethod = "auto",
    plan: PlanChoice = "witness",
) -> Decomposition:
    """Decompose every task on an edge that cannot communicate (Problem 1, eq. 6-12).

    Parameters
    ----------
    scenario : the original ψ with its agents and communication graph.
    backend : ``"clarabel"`` (default: the conic program assembled directly), ``"cvxpy"``
        (the same program through cvxpy, written with the paper's vertex constraints) or
        ``"ipopt"`` (CasADi + IPOPT, the paper's stack).
    conflicts : how ψ̄ is kept free of conflicting conjunctions (Sec. V):
        ``"witness"`` (default) adds witness positions at every end point so that ψ̄ is
        provably satisfiable (:mod:`.witness`); ``"lemmas"`` adds the constraints of
        Lemmas 2-5 (Theorem 2); ``"none"`` solves eq. 12 alone (Theorem 1: sound, but ψ̄
        may contain conflicts; they are listed in the verdict's notes).
    max_cycle_length : cycle length limit for the conflict checks and Lemmas 4-5.
    witness_margin : room kept at the witness (default ``WITNESS_MARGIN``).
    t0, states, met : decompose what remains of ψ at time t0 from ``states`` (default the
        initial states), the F tasks named in ``met`` being already met
        (:func:`stldecomp.replanning.remaining_at`); ψ̄ is then in the frame τ = t - t0.
    method : how the witness program is solved (:data:`SolveMethod`): ``"auto"`` (default),
        ``"two-stage"`` or ``"coupled"``; the path taken is ``info.method`` and the summary
        line says when the answer is certified optimal by the lower bound of eq. 12.
    plan : the plan returned as ``Decomposition.plan`` (:data:`PlanChoice`): ``"witness"``
        (default: no further program), ``"deepest"`` (the largest common depth, one more
        program) or ``"none"``; :func:`stldecomp.simulate` tracks the decomposition's plan
        (docs/control.md compares what the controller gets from each).

    Returns a :class:`Decomposition` whose ``scenario`` is ψ̄; it has passed
    :func:`stldecomp.verify` (soundness, and for ``"witness"``/``"lemmas"`` freedom from
    conflicts of types 1-4 and joint satisfiability) before it is returned. Raises
    :class:`ConflictError` (ψ itself conflicts), :class:`DisconnectedError` (no path),
    :class:`UnboundedError` (a task to decompose has an unbounded set and the scenario sets
    no ``max_distance``), :class:`InfeasibleError` (naming the tasks that force it) or
    :class:`DecompositionError` (the solver failed, or the result did not verify).
    """
    if t0 is not None or states is not None:
        from ..replanning import remaining_at

        scenario = remaining_at(scenario, 0.0 if t0 is None else float(t0), states, met)
    if method not in SOLVE_METHODS:
        raise ValueError(f"unknown method {method!r}: expected 'auto', 'two-stage' or 'coupled'")
    if plan not in PLAN_CHOICES:
        raise ValueError(f"unknown plan {plan!r}: expected 'witness', 'deepest' or 'none'")
    started = time.perf_counter()
    # Stages 1-4 in units where the sets have about unit size (.scaling: a power of two,
    # exact), stage 5 and the verification in the user's units.
    unit = unit_of(scenario)
    work = scenario if unit == 1.0 else scale_scenario(scenario, 1.0 / unit)
    paths = _paths(work, conflicts, max_cycle_length)
    staged = None
    if _two_stage_applies(work, paths, conflicts, backend, method):
        staged = solve_two_stage(work, paths, witness_margin)
    if staged is not None and staged.accepted:
        assert staged.problem is not None and staged.result is not None
        built = Built(staged.problem, staged.layout)
        result = staged.result
        t_solve = time.perf_counter()
        t_build = t_solve - staged.solve
    else:
        built = build(work, paths, conflicts, max_cycle_length, witness_margin)
        t_build = time.perf_counter() - (staged.solve if staged is not None else 0.0)
        result = solve(built.problem, backend)
        if not result.solved and result.status.stalled and staged is None and method == "auto" \
                and _two_stage_applies(work, paths, conflicts, backend, "two-stage"):
            # The coupled witness program stalled (a small program below the two-stage
            # threshold): the two-stage path solves other, smaller programs, and its answer
            # is certified and verified the same way, so it is tried before giving up.
            retry = solve_two_stage(work, paths, witness_margin)
            if retry.accepted:
                assert retry.problem is not None and retry.result is not None
                retry.problem.notes.append(
                    f"the coupled witness program stalled ({result.raw_status or result.status.value}); "
                    f"solved by the two-stage path instead")
                staged, built, result = retry, Built(retry.problem, retry.layout), retry.result
        t_solve = time.perf_counter()
    problem = built.problem
    if not result.solved:
        raise failure(scenario, problem, result, conflicts, max_cycle_length)
    witness = built.layout.positions(result.x) if built.layout is not None else None
    if unit != 1.0:
        result = unscale_result(result, unit, scenario.dim)  # x stays in the program's units
        witness = unscale_witness(witness, unit)
    # Stages 4-6 first on the solver's boxes as they are, which almost always pass: the
    # verifier decides every chain with the exact test that extract applies (Prop. 3), so a
    # chain that misses fails the verdict. Only then are they run again on extract's boxes,
    # shrunk where they miss, as they were always run before (the same ψ̄, record and error
    # in every case; the first attempt's time counts as result time). Either way what is
    # returned passed the independent verifier.
    t_boxes = time.perf_counter()
    spent = [t_boxes - t_solve, 0.0, 0.0]  # result, plan, verify
    try:
        psi_bar, draft, reference, verdict, parts = _verified(
            scenario, problem, Extracted(_boxes(problem, result.x)[0]), result, backend, conflicts, staged,
            unit, plan, max_cycle_length, witness)
    except DecompositionError:
        spent[0] += time.perf_counter() - t_boxes
        psi_bar, draft, reference, verdict, parts = _verified(
            scenario, problem, extract(problem, result), result, backend, conflicts, staged, unit, plan,
            max_cycle_length, witness)
    spent = [a + b for a, b in zip(spent, parts)]
    t_verify = time.perf_counter()
    timings = Timings(build=t_build - started, solve=t_solve - t_build, result=spent[0], plan=spent[1],
                      verify=spent[2], total=t_verify - started, solver=result.solve_time)
    # The returned ψ̄ carries the complete record (the timings include its verification):
    # a copy of the verified ψ̄ (same tasks, not validated again) with that record stored.
    # The certificate travels with ψ̄: verify finds it there, in memory or in a file.
    from ..certificate import witness_to_data

    info = replace(draft, timings=timings,
                   plan=reference.to_dict() if reference is not None else None,
                   witness=witness_to_data(witness) if witness is not None else None)
    psi_bar = copy.copy(psi_bar)
    object.__setattr__(psi_bar, "decomposition", info.to_dict())
    return Decomposition(original=scenario, scenario=psi_bar, paths=paths, verdict=verdict,
                         info=info, witness=witness, made_plan=reference,
                         plan_from_witness=plan == "witness")


def _verified(scenario: Scenario, problem: Problem, extracted: Extracted, result: SolverResult, backend: Backend,
              conflicts: ConflictMode, staged: TwoStage | None, unit: float, plan: PlanChoice,
              max_cycle_length: int | None, witness: dict[float, dict[AgentId, tuple[float, ...]]] | None,
              ) -> tuple[Scenario, DecompositionInfo, Plan | None, Verdict, tuple[float, float, float]]:
    """Stages 5-6 of :func:`decompose` on the boxes of ``extracted`` (in the program's units):
    ψ̄ and its draft record, the plan asked for, the verdict (:func:`certify`), and the
    seconds of the result, the plan and the verification. Raises :class:`DecompositionError`
    for boxes without volume and for a ψ̄ that fails the verifier."""
    t0 = time.perf_counter()
    if unit != 1.0:
        extracted = replace(extracted, boxes=unscale_boxes(extracted.boxes, unit))
    flat = [st.parent for st in problem.subtasks
            if not 0.0 < extracted.boxes[st.id].volume < math.inf]
    if flat:
        names = tuple(dict.fromkeys(flat))
        raise DecompositionError(f"the solver returned boxes without volume (a side of 0 or a "
                                 f"product beyond floating point) for tasks {', '.join(names)}; "
                                 f"their sets may be too thin or too unequal in size", names)
    psi_bar, draft = assemble(scenario, problem, extracted, result, backend, conflicts)
    draft = _with_method(draft, staged, unit, scenario.dim)
    t1 = time.perf_counter()
    reference = reference_plan(psi_bar, conflicts, unit) if plan == "deepest" else None
    t2 = time.perf_counter()
    verdict = certify(scenario, psi_bar, conflicts, max_cycle_length, reference if reference is not None else witness)
    return psi_bar, draft, reference, verdict, (t1 - t0, t2 - t1, time.perf_counter() - t2)


#: Stage 1 under another name, for :func:`decompose`, whose ``plan`` argument is the plan choice.
_paths = plan


def _two_stage_applies(work: Scenario, paths: Mapping[str, tuple[AgentId, ...]], conflicts: ConflictMode,
                       backend: Backend, method: SolveMethod) -> bool:
    """Whether :func:`decompose` takes the two-stage path (:data:`SolveMethod`)."""
    if method == "coupled" or conflicts != "witness" or backend != "clarabel" or not paths:
        return False
    if method == "two-stage":
        return True
    subtasks = sum(len(path) - 1 for path in paths.values())
    return subtasks >= TWO_STAGE_MIN_SUBTASKS


def _with_method(info: DecompositionInfo, staged: TwoStage | None, unit: float, dim: int) -> DecompositionInfo:
    """The info record with its account of the solve path (``method``, ``lower_bound``)."""
    if staged is None:
        return info
    # eq. 12a scales as length^-n: the bound in the user's units, as the objective is.
    bound = staged.bound * unit ** (-dim) if math.isfinite(staged.bound) else None
    if staged.accepted:
        # certified on the returned boxes (after any shrink of stage 4), not only the solver's
        from .twostage import OPTIMALITY_TOL

        certified = bound is not None and info.objective <= bound * (1.0 + OPTIMALITY_TOL)
        late = "two-stage: the shrunk boxes' objective is above the lower bound by more than the tolerance"
        notes = info.notes if certified else (*info.notes, late)
        return replace(info, method=f"two-stage, {staged.path}", lower_bound=bound, certified=certified,
                       notes=notes)
    note = f"two-stage solve not accepted ({staged.reason}): the coupled program was solved"
    return replace(info, method="two-stage fall-back, coupled", lower_bound=bound,
                   notes=(*info.notes, note))


def reference_plan(psi_bar: Scenario, conflicts: ConflictMode = "witness", unit: float = 1.0) -> Plan | None:
    """Stage 6a: the plan on ψ̄ (its boxes fixed) with the largest common depth.

    The reference the witness controller tracks (:mod:`stldecomp.plan`), from the initial
    states at t = 0, solved in the program's ``unit`` (:mod:`.scaling`). In witness mode the program's own plan points prove that one exists (at
    the same speed, from the same start), so a failure here is a failure of the
    decomposition; in the other modes ψ̄ may have no plan, and None is returned.
    Under a range the plan also keeps every relied-on link within (1 - LINK_BARRIER_MARGIN) R
    from t_1 on, as the online controllers do (:func:`~stldecomp.graphs.with_link_requirements`);
    if no plan can, the plan of ψ̄ alone is returned (the witness keeps the links within R).
    """
    from ..communication import LINK_BARRIER_MARGIN
    from ..graphs import with_link_requirements
    from ..plan import make_plan

    def planned(target: Scenario) -> Plan:
        if unit == 1.0:
            return make_plan(target)
        # In the program's units (a power of two: exact), back in the user's.
        return make_plan(scale_scenario(target, 1.0 / unit)).scaled(unit)

    linked = with_link_requirements(psi_bar, LINK_BARRIER_MARGIN)
    try:
        try:
            return planned(linked)
        except InfeasibleError:
            if linked is psi_bar:
                raise
            return planned(psi_bar)
    except InfeasibleError as err:
        if conflicts == "witness":
            raise DecompositionError(f"the decomposed ψ̄ has no plan: {err}", err.tasks) from err
        return None
