"""The result of a decomposition: ψ̄ as a scenario, its paths, solver report and verdict."""

from __future__ import annotations

import copy
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..certificate import WITNESS_KEY, witness_to_data
from ..plan import Plan
from ..predicates import Box
from ..scenario import Scenario
from ..tasks import AgentId
from ..verification import Verdict

__all__ = ["Decomposition", "DecompositionInfo", "Timings"]


@dataclass(frozen=True)
class Timings:
    """Wall-clock seconds of the stages of :func:`~stldecomp.decomposition.decompose`.

    ``build``: pre-checks, paths and the program; ``solve``: the backend call; ``result``:
    extraction and ψ̄; ``plan``: the plan on ψ̄ (:func:`~stldecomp.plan.make_plan`); ``verify``:
    the independent check; ``solver``: the solver's own time.
    """

    build: float = 0.0
    solve: float = 0.0
    result: float = 0.0
    verify: float = 0.0
    total: float = 0.0
    solver: float = 0.0
    plan: float = 0.0

    def to_dict(self) -> dict[str, float]:
        return {"build": self.build, "solve": self.solve, "result": self.result,
                "plan": self.plan, "verify": self.verify, "total": self.total, "solver": self.solver}


@dataclass(frozen=True)
class DecompositionInfo(Mapping[str, Any]):
    """The solver's report on a decomposition: what ψ̄'s ``decomposition:`` section holds.

    A typed record, also readable as a mapping (``info["objective"]``) with the keys of
    :meth:`to_dict`, which is what the scenario file stores. Made once, after verification:
    it is never changed after it was stored in ψ̄.

    ``status`` is the common status word (:class:`~stldecomp.solvers.SolverStatus`),
    ``solver_status`` the backend's own; ``objective`` is Σ (Π ν)^-1 of the returned boxes
    (eq. 12a, after any shrinking), ``solver_objective`` the solver's value.
    """

    status: str
    solver: str
    objective: float
    solver_objective: float
    duality_gap: float
    iterations: int
    paths: Mapping[str, tuple[AgentId, ...]]
    volumes: Mapping[str, Mapping[str, float]]
    conflicts: str
    notes: tuple[str, ...] = ()
    solver_status: str = ""
    timings: Timings | None = None
    #: The plan on ψ̄ as plain data (:meth:`stldecomp.plan.Plan.to_dict`), or None.
    plan: Mapping[str, Any] | None = None
    #: How the witness program was solved: ``"coupled"``, ``"two-stage, unlinked"``,
    #: ``"two-stage, linked"`` or ``"two-stage fall-back, coupled"`` (:mod:`.twostage`).
    method: str = "coupled"
    #: The optimum of eq. 12 alone (a lower bound of the objective) when it was solved.
    lower_bound: float | None = None
    #: The objective equals ``lower_bound`` within :data:`~.twostage.OPTIMALITY_TOL`: the
    #: answer is optimal for the witness program within that tolerance.
    certified: bool = False
    #: The witness (the certificate of satisfiability) as plain data
    #: (:func:`stldecomp.certificate.witness_to_data`), stored under ``WITNESS_KEY``.
    witness: Mapping[str, Any] | None = None
    _dict: dict[str, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        data: dict[str, Any] = {
            "status": self.status,
            "solver": self.solver,
            "solver_status": self.solver_status,
            "objective": self.objective,
            "solver_objective": self.solver_objective,
            "duality_gap": self.duality_gap,
            "iterations": self.iterations,
            "paths": {k: list(v) for k, v in self.paths.items()},
            "volumes": {k: dict(v) for k, v in self.volumes.items()},
            "conflicts": self.conflicts,
            "method": self.method,
            "notes": list(self.notes),
        }
        if self.lower_bound is not None:
            data["lower_bound"] = self.lower_bound
            data["certified"] = self.certified
        if self.timings is not None:
            data["timings"] = self.timings.to_dict()
        if self.plan is not None:
            data["plan"] = dict(self.plan)
        if self.witness is not None:
            data[WITNESS_KEY] = self.witness
        object.__setattr__(self, "_dict", data)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for the scenario file (a fresh copy of the top level)."""
        return dict(self._dict)

    def __getitem__(self, key: str) -> Any:
        return self._dict[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._dict)

    def __len__(self) -> int:
        return len(self._dict)


def _fmt(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in values) + "]"


@dataclass(frozen=True)
class Decomposition:
    """ψ̄ (``scenario``), the paths π_i^j, the solver's report (``info``) and the verdict.

    ``scenario`` is an ordinary :class:`~stldecomp.Scenario`: it can be checked, verified,
    saved and simulated. Its ``decomposition`` field holds ``info``. ``witness`` (witness
    mode) holds positions of the agents at every end point of ψ̄ that satisfy every task:
    the certificate that ψ̄ is satisfiable; ``plan`` the same as a plan that starts at the
    initial states, which the witness controller tracks.
    """

    original: Scenario
    scenario: Scenario
    paths: Mapping[str, tuple[AgentId, ...]]
    verdict: Verdict
    info: DecompositionInfo
    witness: Mapping[float, Mapping[AgentId, tuple[float, ...]]] | None = None
    #: The plan on ψ̄ when it was made with the decomposition (``plan="deepest"``); see
    #: :attr:`plan`.
    made_plan: Plan | None = field(default=None, repr=False)
    #: ``plan="witness"``: :attr:`plan` is the witness joined by straight lines, made (and
    #: checked exactly) when first asked for, so that a decomposition nobody tracks does not
    #: pay for it.
    plan_from_witness: bool = False

    @property
    def plan(self) -> Plan | None:
        """The plan on ψ̄ (:class:`stldecomp.plan.Plan`): every agent's path, at (1 - μ) v,
        along which every task holds with depth ``plan.depth``; saved in ``decomposition:
        plan:``. The witness as a plan (``plan="witness"``, made here on first use and kept),
        the deepest plan (``"deepest"``) or None (``"none"``)."""
        if self.made_plan is None and self.plan_from_witness:
            from ..plan import certify
            from . import reference_plan

            made: Plan | None = None
            if self.witness is not None:
                # the verification checked the witness as a plan exactly (Verdict.plan), in
                # decompose; the same check is not run again
                made = self.verdict.plan if isinstance(self.verdict.plan, Plan) else None
                if made is None:
                    checked = certify(self.scenario, self.witness)
                    if checked is not None and checked.plan is not None and checked.depth > 0.0:
                        made = replace(checked.plan, depth=checked.depth)
            if made is None:
                # no witness (the Lemma and no-conflict modes), or one that holds only up to
                # rounding: the deepest plan, if ψ̄ has one
                made = reference_plan(self.scenario, self.info.conflicts)  # type: ignore[arg-type]
            object.__setattr__(self, "made_plan", made)  # a cache of a value fixed at creation
            object.__setattr__(self, "plan_from_witness", False)
        return self.made_plan

    @property
    def status(self) -> str:
        return self.info.status

    @property
    def objective(self) -> float:
        """Σ (Π ν)^-1 over all sub-task boxes of the returned ψ̄ (eq. 12a)."""
        return self.info.objective

    @property
    def timings(self) -> Mapping[str, float]:
        return self.info.timings.to_dict() if self.info.timings is not None else {}

    @property
    def subtasks(self) -> tuple:
        """The sub-tasks this decomposition made (of the tasks in :attr:`paths`); a ψ̄ given
        as ψ keeps its own sub-tasks as they are, and they are not counted here."""
        return tuple(t for t in self.scenario.tasks if t.parent is not None and t.parent in self.paths)

    def save(self, path: str | Path) -> None:
        """Write ψ̄ as a scenario file with its ``decomposition:`` section.

        In the witness mode the section also holds the witness (:mod:`stldecomp.certificate`),
        so that ``stldecomp verify`` checks the same certificate exactly as the in-process
        verification did, and the plan (:attr:`plan`), which ``simulate`` tracks.
        """
        scenario = self.scenario
        section = dict(scenario.decomposition or {})
        if self.witness is not None and WITNESS_KEY not in section:  # decompose stored it
            section[WITNESS_KEY] = witness_to_data(self.witness)
        if "plan" not in section and self.plan is not None:
            section["plan"] = self.plan.to_dict()
        if section != (scenario.decomposition or {}):
            # ψ̄ with the completed section: a copy, not validated again (its tasks and
            # agents are those of the verified ψ̄)
            scenario = copy.copy(scenario)
            object.__setattr__(scenario, "decomposition", section)
        scenario.save(path)

    def table(self) -> str:
        """The sub-tasks in the manner of the paper's Table I: task, path, edge, p, ν, interval."""
        rows = [("task", "path", "edge", "p", "nu", "interval")]
        for t in self.subtasks:
            box = t.predicate
            assert isinstance(box, Box) and t.edge is not None and t.path is not None
            a, b = t.interval
            rows.append((
                str(t.parent), "-".join(str(v) for v in t.path), f"({t.edge[0]},{t.edge[1]})",
                _fmt(box.center), _fmt(box.size), f"{t.operator.symbol}[{a:g},{b:g}]",
            ))
        widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
        lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        return "\n".join(lines)

    def summary(self) -> str:
        t = self.timings
        line = (f"status {self.status}, objective {self.objective:.6g}, "
                f"{len(self.subtasks)} sub-tasks for {len(self.paths)} tasks, solver {self.info.solver}, "
                f"duality gap {self.info.duality_gap:.1e}, total {1000 * t.get('total', 0.0):.1f} ms")
        if self.info.certified:
            from .twostage import OPTIMALITY_TOL

            line += (f"; optimal: objective equals the lower bound of eq. 12 within "
                     f"{OPTIMALITY_TOL:g} ({self.info.method})")
        elif self.info.method != "coupled":
            line += f"; {self.info.method}"
        return line
