"""Monitoring: the robustness ρ of STL formulas, written as text or in a scenario file, on a trajectory.

``stldecomp monitor SPEC_OR_SCENARIO TRAJ.csv`` is :func:`load_formulas` then :func:`monitor`.
The formulas may lie outside the fragment of eq. 3 (monitoring needs only the robust
semantics of Sec. II-A, :mod:`stldecomp.stl`). ρ of a set of tasks is the robustness of their
conjunction, ψ of eq. 5: the least task value.

Examples
--------
>>> import numpy as np
>>> from stldecomp.stl import Trajectory
>>> traj = Trajectory.from_mapping([0.0, 1.0, 2.0], {1: [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]})
>>> report = monitor(load_formulas("F[0,2] x[1][0] >= 1.5", dim=2), traj)
>>> report.rho, report.tasks
(0.5, {'phi': 0.5})
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .errors import ScenarioError
from .stl import Formula, Trajectory, formula_agents, not_judged

if TYPE_CHECKING:
    from .scenario import Scenario

__all__ = ["MonitorReport", "load_formulas", "load_monitored_file", "monitor"]

#: File name endings read as scenario files; any other existing file is a text specification.
SCENARIO_SUFFIXES: tuple[str, ...] = (".yaml", ".yml")

#: The id of a formula given on its own (not as ``id = formula``).
SINGLE_ID = "phi"


def load_formulas(spec: str, dim: int | None = None) -> dict[str, Formula]:
    """Task id -> formula from a scenario file, a text file, or formula text itself.

    ``spec`` is a path to a scenario (``.yaml``/``.yml``: every task, also ``spec:`` formulas
    outside the fragment), a path to a text file (one formula, or ``id = formula``
    definitions as ``stldecomp export --format text`` writes them), or else the text of one
    formula (id :data:`SINGLE_ID`). ``dim`` is the state dimension for atoms such as
    ``x[1][0] >= 5`` that do not give it.
    """
    from .stl_text import FormulaSyntaxError, parse

    path = Path(spec)
    is_file = _is_file(path)
    if is_file and path.suffix.lower() in SCENARIO_SUFFIXES:
        _, formulas = load_monitored_file(path)
        if not formulas:
            raise ScenarioError("the scenario has no tasks to monitor", "tasks", str(path))
        return formulas
    if is_file:
        from .files import read_text

        text = read_text(path)
        try:
            return _formulas_of(text, dim)
        except FormulaSyntaxError as exc:
            raise exc.in_file(str(path)) from None
    if path.suffix.lower() in SCENARIO_SUFFIXES:
        raise ScenarioError("no such file", file=spec)
    try:
        return {SINGLE_ID: parse(spec, dim)}
    except FormulaSyntaxError as exc:
        raise exc.at("formula") from None


def load_monitored_file(path: str | Path) -> tuple[Scenario, dict[str, Formula]]:
    """A scenario file read for monitoring: the scenario and the formula of every task.

    Unlike :func:`stldecomp.load_scenario`, ``tasks`` may hold ``spec:`` formulas outside the
    fragment of eq. 3 (``G[0,5] (x[1][0] >= 0 | x[2][0] >= 0)``): they are monitored, never
    decomposed, so they are left out of the returned :class:`~stldecomp.scenario.Scenario` and
    appear only in the mapping task id -> formula (in file order; a task without id is
    ``tasks[k]``).
    """
    from .scenario import Scenario
    from .schema import load_scenario_file
    from .stl import task_formula

    file = str(path)
    monitored: dict[int, tuple[str, Formula]] = {}
    fields = load_scenario_file(path, monitored=monitored)
    try:
        scenario = Scenario(**fields)
    except ScenarioError as exc:
        raise exc.in_file(file) from None
    formulas: dict[str, Formula] = {}
    fragment = iter(scenario.tasks)
    for position in range(len(scenario.tasks) + len(monitored)):
        if position in monitored:
            name, formula = monitored[position]
        else:
            task = next(fragment)
            name, formula = task.id, task_formula(task)
        if name in formulas:
            raise ScenarioError(f"duplicate task id {name!r}", f"tasks[{position}].id", file)
        formulas[name] = formula
    return scenario, formulas


def _is_file(path: Path) -> bool:
    try:
        return path.is_file()
    except (OSError, ValueError):  # a formula too long or odd to be a path
        return False


def _formulas_of(text: str, dim: int | None) -> dict[str, Formula]:
    """One bare formula, or ``id = formula`` definitions (a bare formula holds no '=')."""
    from .stl_text import parse, parse_specification

    if "=" in text.replace("<=", "").replace(">=", ""):
        return parse_specification(text, dim)
    return {SINGLE_ID: parse(text, dim)}


@dataclass(frozen=True)
class MonitorReport:
    """ρ of every task at the first sample t_0, their minimum ρ, and optionally ρ over time.

    ``series`` maps a task id to ρ(x, t_k) at every sample ``times[k]`` (empty unless
    asked for). ``horizon`` is the latest time the values look at (t_0 plus the largest
    formula horizon) and ``end`` the last sample: a trajectory that ends before the horizon
    is :attr:`not_judged` (ρ holds its last state over the rest, :func:`stldecomp.stl.not_judged`).
    """

    rho: float
    tasks: Mapping[str, float]
    t0: float
    times: tuple[float, ...] = ()
    series: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    horizon: float = -math.inf
    end: float = math.inf

    @property
    def not_judged(self) -> str | None:
        """Why the values do not judge the formulas (the trajectory ends too early), or None."""
        return not_judged(self.end, self.horizon, "the formulas", "trajectory")

    @property
    def satisfied(self) -> bool:
        """ρ > 0 on a trajectory that reaches the horizon: it satisfies every formula (Sec. II-A)."""
        return self.rho > 0 and self.not_judged is None

    @property
    def exit_code(self) -> int:
        return 0 if self.satisfied else 1

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"rho": ..., "tasks": {id: value}}`` (+ ``t`` and ``series``).

        ±inf (the robustness of ``true``) is written as null, which JSON can hold. A report
        that is :attr:`not_judged` adds ``"judged": false`` and ``"not_judged"`` (the reason).
        """
        out: dict[str, Any] = {"rho": _finite(self.rho),
                               "tasks": {k: _finite(v) for k, v in self.tasks.items()}}
        if self.not_judged is not None:  # the trajectory ends before the horizon
            out["judged"] = False
            out["not_judged"] = self.not_judged
        if self.series:
            out["t"] = list(self.times)
            out["series"] = {k: [_finite(v) for v in vs] for k, vs in self.series.items()}
        return out

    def format(self) -> str:
        """Lines ``<id>  rho = <value>`` per task, the series table if any, then ``rho = ...``."""
        width = max((len(k) for k in self.tasks), default=0)
        lines = [f"{k:<{width}}  rho = {v:.6g}" for k, v in self.tasks.items()]
        if self.series:
            ids = list(self.series)
            lines.append(",".join(["t", *ids]))
            for k, t in enumerate(self.times):
                lines.append(",".join([repr(t), *(repr(self.series[i][k]) for i in ids)]))
        if self.not_judged is not None:
            lines.append(f"{self.not_judged} (rho holds the last sample over the rest, so it speaks "
                         "for the sampled span only)")
        lines.append(f"rho = {self.rho!r}")
        return "\n".join(lines)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def monitor(formulas: Mapping[str, Formula], trajectory: Trajectory,
            series: bool = False) -> MonitorReport:
    """ρ of each formula at the first sample of ``trajectory`` and ρ of their conjunction.

    Raises
    ------
    ScenarioError
        When a formula names an agent the trajectory does not have or its predicates have
        another dimension than the trajectory's states.
    """
    if not formulas:
        raise ScenarioError("nothing to monitor: no formulas")
    t0 = float(trajectory.times[0])
    values: dict[str, float] = {}
    traces: dict[str, tuple[float, ...]] = {}
    for name, phi in formulas.items():
        _check_agents(name, phi, trajectory)
        try:
            if series:
                trace: NDArray[np.float64] = phi.robustness_trace(trajectory)
                traces[name] = tuple(float(v) for v in trace)
                values[name] = float(trace[0])
            else:
                values[name] = phi.robustness(trajectory, t0)
        except ValueError as exc:
            raise ScenarioError(str(exc), f"task {name}") from None
    rho = min(values.values())
    times = tuple(float(t) for t in trajectory.times) if series else ()
    horizon = t0 + max(phi.horizon for phi in formulas.values())
    return MonitorReport(rho, values, t0, times, traces, horizon, float(trajectory.times[-1]))


def _check_agents(name: str, phi: Formula, trajectory: Trajectory) -> None:
    known = set(trajectory.agents)
    for agent in formula_agents(phi):
        if agent not in known:
            raise ScenarioError(
                f"agent {agent!r} is not in the trajectory (it has {list(trajectory.agents)})",
                f"task {name}")
