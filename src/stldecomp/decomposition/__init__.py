"""Decomposition of ψ into ψ̄ (Problem 1, Lemma 1, Thm. 1): paths, the program, a verified result.

>>> from stldecomp import Scenario, Task, Always, Ball, decompose
>>> s = Scenario(name="line", dim=2, agents={1: (0, 0), 2: (1, 0), 3: (2, 0)},
...              communication=((1, 2), (2, 3)),
...              tasks=(Task(Always(0, 5), Ball((4.0, 0.0), 1.0), edge=(1, 3)),))
>>> d = decompose(s)
>>> [t.id for t in d.scenario.tasks]
['phi_1_3/1-2', 'phi_1_3/2-3']
>>> d.verdict.ok
True
"""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from ..errors import ConflictError, DecompositionError, InfeasibleError, UnboundedError
from ..graphs import communication_graph, task_paths
from ..predicates import Box
from ..scenario import Scenario
from ..tasks import Task
from ..verification import verify
from .links import add_range_relations
from .problem import Problem, SubTask, build_problem
from .result import Decomposition
from .witness import WITNESS_MARGIN, add_witness_constraints

__all__ = ["decompose", "Decomposition", "Backend", "ConflictMode", "SHRINK_STEP", "SHRINK_TRIES"]

Backend = Literal["clarabel", "cvxpy", "ipopt"]
ConflictMode = Literal["witness", "lemmas", "none"]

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
    sat = joint_satisfiability(scenario)
    if not sat.satisfiable:
        raise ConflictError(f"the original task ψ is unsatisfiable: {sat.message}", sat.tasks)


def _solve(problem: Problem, backend: Backend) -> tuple[np.ndarray, dict[str, object]]:
    if backend == "clarabel":
        from .clarabel_backend import solve_clarabel

        x, sol = solve_clarabel(problem)
        info = {"status": sol.status, "objective": sol.objective, "dual_objective": sol.dual_objective,
                "duality_gap": sol.duality_gap, "iterations": sol.iterations,
                "solver_time": sol.solve_time, "solved": sol.solved}
        return x, info
    if backend == "cvxpy":
        from .cvxpy_backend import solve_cvxpy

        return solve_cvxpy(problem)
    if backend == "ipopt":
        from .ipopt_backend import solve_ipopt

        return solve_ipopt(problem)
    raise ValueError(f"unknown backend {backend!r}: expected 'clarabel', 'cvxpy' or 'ipopt'")


def _boxes(problem: Problem, x: np.ndarray) -> dict[str, Box]:
    boxes = {}
    for st in problem.subtasks:
        p = x[st.p]
        nu = np.maximum(x[st.nu], 0.0)
        boxes[st.id] = _safe_box(p, nu)
    return boxes


def _safe_box(p: np.ndarray, nu: np.ndarray) -> Box:
    return Box(p, np.maximum(nu, np.finfo(float).tiny))


def _shrink_into_sets(problem: Problem, boxes: dict[str, Box]) -> list[str]:
    """Shrink each path's boxes until their Minkowski sum passes the exact check (Prop. 3)."""
    notes = []
    scenario = problem.scenario
    for parent in problem.paths:
        task = scenario.task(parent)
        chain = problem.chain(parent)
        factor = 0.0
        for attempt in range(SHRINK_TRIES + 1):
            # Unshrunk boxes are the solver's boxes themselves (no copies on the common path).
            sized = ({st.id: boxes[st.id] for st in chain} if factor == 0.0 else
                     {st.id: Box(boxes[st.id].center, np.asarray(boxes[st.id].size) * (1.0 - factor))
                      for st in chain})
            total = sized[chain[0].id]
            for st in chain[1:]:
                total = total.minkowski_sum(sized[st.id])
            if task.predicate.contains_box(total):
                boxes.update(sized)
                if factor:
                    notes.append(f"{parent}: boxes shrunk by a factor {factor:.1e} to pass the exact check")
                break
            factor = SHRINK_STEP * 2.0**attempt
        else:
            raise DecompositionError(
                f"the solver's boxes for task {parent} leave its set and shrinking did not help",
                (parent,),
            )
    return notes


def _psi_bar(scenario: Scenario, problem: Problem, boxes: dict[str, Box], meta: dict) -> Scenario:
    """ψ̄ of eq. 6: kept tasks as they are, each decomposed task replaced by its chain."""
    chains: dict[str, list[SubTask]] = {}
    for st in problem.subtasks:
        chains.setdefault(st.parent, []).append(st)
    tasks: list[Task] = []
    for task in scenario.tasks:
        if task.id not in chains:
            tasks.append(task)
            continue
        for st in chains[task.id]:
            tasks.append(Task(st.operator, boxes[st.id], edge=st.edge, id=st.id, parent=st.parent,
                              path=st.path))
    return scenario.with_tasks(tasks, name=f"{scenario.name}-decomposed", decomposition=meta)


def decompose(
    scenario: Scenario,
    backend: Backend = "clarabel",
    conflicts: ConflictMode = "witness",
    max_cycle_length: int | None = None,
    witness_margin: float | None = None,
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

    Returns a :class:`Decomposition` whose ``scenario`` is ψ̄; it has passed
    :func:`stldecomp.verify` (soundness, and for ``"witness"``/``"lemmas"`` freedom from
    conflicts of types 1-4 and joint satisfiability) before it is returned. Raises
    :class:`ConflictError` (ψ itself conflicts), :class:`DisconnectedError` (no path),
    :class:`UnboundedError` (a task to decompose has an unbounded set and the scenario sets
    no ``max_distance``), :class:`InfeasibleError` (naming the tasks that force it) or
    :class:`DecompositionError` (the solver failed, or the result did not verify).
    """
    if conflicts not in ("witness", "lemmas", "none"):
        raise ValueError(f"unknown conflict mode {conflicts!r}: expected 'witness', 'lemmas' or 'none'")
    t0 = time.perf_counter()
    if conflicts != "witness":
        # In witness mode a feasible program proves ψ̄, and so ψ, satisfiable; ψ is examined
        # only if the program turns out infeasible (below), which is where a conflict in ψ
        # would show. The other modes cannot tell, so they check ψ first.
        _check_original(scenario, max_cycle_length)
    paths = task_paths(scenario, communication_graph(scenario))
    for task_id in paths:
        task = scenario.task(task_id)
        if not task.predicate.is_bounded and scenario.max_distance is None:
            raise UnboundedError(
                f"task {task_id} has an unbounded set ({task.predicate.kind}), so eq. 12 is "
                f"unbounded: set 'max_distance' in the scenario to bound the sub-task boxes",
                (task_id,),
            )
    problem = build_problem(scenario, paths)
    link_tasks = add_range_relations(problem)  # [] unless the communication has a range
    layout = None
    if conflicts == "witness":
        layout = add_witness_constraints(problem, WITNESS_MARGIN if witness_margin is None else witness_margin,
                                         extra=link_tasks)
    elif conflicts == "lemmas":
        from .lemmas import add_lemma_constraints

        problem.notes.extend(add_lemma_constraints(problem, _cycle_limit(max_cycle_length)))
    t_build = time.perf_counter()
    if problem.num_vars:
        x, info = _solve(problem, backend)
    else:
        x, info = np.zeros(0), {"status": "Solved", "objective": 0.0, "dual_objective": 0.0,
                                "duality_gap": 0.0, "iterations": 0, "solver_time": 0.0, "solved": True}
    t_solve = time.perf_counter()
    if not info["solved"]:
        names = tuple(paths)
        status = info["status"]
        if "Infeasible" in str(status):
            if conflicts == "witness":
                _check_original(scenario, max_cycle_length)
            if conflicts != "none":
                from .diagnose import diagnose_infeasibility

                names = diagnose_infeasibility(problem) or names
            raise InfeasibleError(f"the decomposition program is infeasible ({status}) with the "
                                  f"{conflicts} conflict constraints; tasks that force it: "
                                  f"{', '.join(names)}", names)
        raise DecompositionError(f"the solver failed ({status}); tasks involved: {', '.join(names)}", names)
    boxes = _boxes(problem, x)
    notes = _shrink_into_sets(problem, boxes)
    volumes = {}
    for parent in paths:
        volumes[parent] = {st.id: boxes[st.id].volume for st in problem.chain(parent)}
    objective = float(sum(1.0 / b.volume for b in boxes.values()))
    meta: dict[str, object] = {
        "status": str(info["status"]),
        "solver": backend,
        "objective": objective,
        "solver_objective": float(info["objective"]),  # type: ignore[arg-type]
        "duality_gap": float(info["duality_gap"]),  # type: ignore[arg-type]
        "iterations": int(info["iterations"]),  # type: ignore[call-overload]
        "paths": {k: list(v) for k, v in paths.items()},
        "volumes": volumes,
        "conflicts": conflicts,
        "notes": [*problem.notes, *notes],
    }
    result_scenario = _psi_bar(scenario, problem, boxes, meta)
    t_result = time.perf_counter()
    witness = layout.positions(x) if layout is not None else None
    verdict = verify(scenario, result_scenario, conflicts=conflicts != "none",
                     max_cycle_length=max_cycle_length, witness=witness)
    t_verify = time.perf_counter()
    if not verdict.ok:
        raise DecompositionError("the decomposition failed independent verification: "
                                 + "; ".join(verdict.reasons), tuple(paths))
    timings = {"build": t_build - t0, "solve": t_solve - t_build, "result": t_result - t_solve,
               "verify": t_verify - t_result, "total": t_verify - t0,
               "solver": float(info["solver_time"])}  # type: ignore[arg-type]
    meta["timings"] = timings
    return Decomposition(original=scenario, scenario=result_scenario, paths=paths, verdict=verdict,
                         info=meta, witness=witness)
