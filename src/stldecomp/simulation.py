"""Closed-loop simulation of the distributed controller on ψ̄, and its evaluation on ψ (Sec. VI).

:func:`simulate` decomposes the scenario when some collaborative task lies on an edge that
cannot communicate (:func:`stldecomp.decompose`), runs one QP per agent on its 1-hop view
(:class:`~stldecomp.control.TeamController`) with a fixed step, and evaluates the robustness
ρ(x, 0) of the original ψ -- every task with its own predicate, including the pairs that never
talk to each other -- of ψ̄ and of every task on the sampled trajectory.

Integration: t_k = k·dt' for k = 0, ..., K with K = ceil(t_end / dt) and dt' = t_end / K <= dt
(so the last sample is t_end); the input u(t_k) is held over [t_k, t_k+1) and the state is
advanced by the dynamics' ``step`` (exact for single integrators).

Examples
--------
>>> from stldecomp import Always, Ball, Scenario, Task, simulate
>>> s = Scenario(name="one", dim=2, agents={1: (0.0, 0.0)},
...              tasks=(Task(Always(4, 5), Ball((4.0, 0.0), 1.0), agent=1, id="reach"),))
>>> result = simulate(s, dt=0.1)
>>> result.metrics.rho_psi > 0, result.metrics.max_slack, result.metrics.qp_failures
(True, 0.0, 0)
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .control import ControlAffine, ControllerKind, Gains, QPStatus, TeamController
from .control.dynamics import TeamDynamics, Unicycle, initial_team_state
from .control.safety import min_pairwise_distance
from .control.tracking import Shares
from .scenario import Scenario
from .stl import Trajectory, not_judged, task_robustness
from .tasks import Task

if TYPE_CHECKING:
    from .decomposition import Decomposition
    from .plan import Plan

__all__ = [
    "DEFAULT_DT",
    "MAX_AGENT_STEPS",
    "SimulationMetrics",
    "SimulationResult",
    "read_trajectory_csv",
    "simulate",
    "trajectory_csv",
]

#: Default integration step [s]: 20 QP steps per second, small against the tasks' intervals
#: (seconds) and with κ·dt = 0.25 for the default barrier gain κ = 5.
DEFAULT_DT: float = 0.05

#: A run with more agent-steps than this (about a second or more) shows a progress bar, when
#: not quiet and on a terminal.
PROGRESS_MIN_AGENT_STEPS: int = 100_000

#: The most agent-steps (steps × agents) one run may take. A run keeps every step's states,
#: inputs, bounds and slacks in memory, about 200 bytes per agent-step: 2e7 is some 4 GB and,
#: at the measured 10^4-10^5 agent-steps/s, minutes to half an hour. Beyond it ``simulate``
#: refuses the ``t_end``/``dt`` up front (``--t-end 1e300`` said "Maximum allowed size
#: exceeded", ``--t-end 1e7`` ran for days, ``--t-end 1e300 --dt 1e-300`` was an internal
#: OverflowError). The largest runs measured here (1,000 agents, about 600 steps) are 30 times
#: below it.
MAX_AGENT_STEPS: int = 20_000_000


@dataclass(frozen=True)
class SimulationMetrics:
    """What a run achieved, honestly: robustness, slack and QP failures, step and span.

    ``rho_psi`` is ρ^ψ(x, 0) of the original ψ, ``rho_psi_bar`` that of the ψ̄ the controller
    ran on (equal to ψ when nothing was decomposed); ``tasks`` and ``subtasks`` hold ρ(x, 0) of
    every task of ψ and of ψ̄. ``max_slack`` is the largest slack any agent's QP used,
    ``slack_steps`` how many agent-steps used one, ``qp_failures`` how many agent-steps had
    both QPs fail. Every agent-step either keeps the nominal input (``nominal_steps``: it
    meets every condition, no solver call) or calls the QP solver (``qp_solves``: solved,
    with slack, or failed); ``agent_steps`` counts both.
    """

    rho_psi: float
    rho_psi_bar: float
    tasks: Mapping[str, float]
    subtasks: Mapping[str, float]
    max_slack: float
    slack_steps: int
    qp_failures: int
    qp_solves: int
    agent_steps: int
    dt: float
    t_end: float
    steps: int
    decomposed: bool
    control_time: float
    gains: Mapping[str, float] = field(default_factory=dict)
    max_speed: float = math.nan
    models: Mapping[str, int] = field(default_factory=dict)
    min_distance: float = math.inf
    min_distance_pair: tuple[str, str] | None = None
    min_distance_time: float | None = None
    safety_radius: float | None = None
    max_safety_slack: float = 0.0
    saturation_fraction: float = 0.0
    max_input_violation: float = 0.0
    #: Communication (docs/communication.md): scripted events seen, online re-decompositions
    #: (time, tasks, solve ms, verified), the worst distance / range of every relied-on link,
    #: and the tasks no decomposition could serve any more (task, time, reason).
    events: tuple[Mapping[str, Any], ...] = ()
    redecompositions: tuple[Mapping[str, Any], ...] = ()
    link_ratios: Mapping[str, float] = field(default_factory=dict)
    unserved: tuple[Mapping[str, Any], ...] = ()
    controller: str = "witness"
    tracking_error: float = math.nan
    plan_depth: float = math.nan
    nominal_steps: int = 0
    qp_time: float = 0.0
    #: The largest look-ahead distance ℓ of the team's unicycles (0 without unicycles): the
    #: tubes on the look-ahead points carry over to the real positions only for 2ℓ < δ
    #: (docs/dynamics.md), which :meth:`summary` points out when it fails.
    look_ahead: float = 0.0
    #: The horizon T of ψ (its latest interval end). A run that ends before it (``t_end < T``)
    #: is *not judged*: ρ holds the last state over the rest, so ρ > 0 would speak for the
    #: simulated span only; such a run is not :attr:`satisfied` (docs/semantics.md).
    horizon: float = 0.0
    #: What the run did otherwise than asked, in words (a saved plan not tracked), each printed
    #: as a ``note:`` line by :meth:`summary`.
    notes: tuple[str, ...] = ()

    @property
    def not_judged(self) -> str | None:
        """Why the run does not judge ψ (it ends before the horizon T), or None."""
        return not_judged(self.t_end, self.horizon)

    @property
    def satisfied(self) -> bool:
        """Whether the run reaches the horizon of ψ and ρ^ψ(x, 0) > 0, which implies that the
        trajectory satisfies ψ (False for a run that is :attr:`not_judged`)."""
        return self.not_judged is None and self.rho_psi > 0.0

    @property
    def communication_ok(self) -> bool:
        """Every relied-on link stayed within range, every re-decomposition verified and no task
        was left unserved."""
        return (all(r <= 1.0 for r in self.link_ratios.values()) and not self.unserved
                and all(bool(r.get("verified")) for r in self.redecompositions))

    @property
    def clean(self) -> bool:
        """No slack used and no QP failed."""
        return self.max_slack == 0.0 and self.qp_failures == 0

    @property
    def agent_steps_per_second(self) -> float:
        """Agent-steps (one agent's input at one step, QP or not) per second of wall-clock
        time in the control loop (a measurement)."""
        return self.agent_steps / self.control_time if self.control_time > 0 else math.inf

    @property
    def qp_solves_per_second(self) -> float:
        """QPs actually solved per second of the control loop: agent-steps where the nominal
        input already satisfied every constraint solve none, so this rate is reported apart
        from :attr:`agent_steps_per_second` (issue 15)."""
        return self.qp_solves / self.control_time if self.control_time > 0 else math.inf

    @property
    def solved_qps_per_second(self) -> float:
        """QP solver calls per second of the time spent in them (a measurement)."""
        return self.qp_solves / self.qp_time if self.qp_time > 0 else math.nan

    @property
    def guaranteed(self) -> bool:
        """2ε < δ: the realised tracking error is within the plan's margin (witness controller)."""
        return bool(2.0 * self.tracking_error < self.plan_depth)

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["tasks"] = dict(self.tasks)
        data["subtasks"] = dict(self.subtasks)
        data["gains"] = dict(self.gains)
        data["models"] = dict(self.models)
        data["link_ratios"] = dict(self.link_ratios)
        data["communication_ok"] = self.communication_ok
        # A run that ends before the horizon says neither yes nor no: null, and why.
        data["satisfied"] = self.satisfied if self.not_judged is None else None
        data["judged"] = self.not_judged is None
        if self.not_judged is not None:
            data["not_judged"] = self.not_judged
        data["agent_steps_per_second"] = self.agent_steps_per_second
        data["qp_solves_per_second"] = self.qp_solves_per_second
        data["solved_qps_per_second"] = self.solved_qps_per_second
        data["guaranteed"] = self.guaranteed
        return data

    def summary(self) -> str:
        lines = [
            f"rho(psi) = {self.rho_psi:.4g}  ("
            + (f"{self.not_judged}: rho holds the last state over the rest, so it speaks for the "
               f"simulated span only" if self.not_judged is not None
               else 'satisfied' if self.satisfied else 'NOT satisfied') + ")",
            f"rho(psi_bar) = {self.rho_psi_bar:.4g}"
            + ("" if self.decomposed else "  (nothing to decompose: psi_bar = psi)"),
            (f"max slack = {self.max_slack:.3g} ({self.slack_steps} agent-steps used slack), "
             f"QP failures = {self.qp_failures}"),
            (f"dt = {self.dt:g} s, t_end = {self.t_end:g} s, {self.steps} steps, "
             f"{self.agent_steps_per_second:,.0f} agent-steps/s, {self.qp_solves:,} QPs solved "
             f"({self.qp_solves_per_second:,.0f}/s of the loop, {self.solved_qps_per_second:,.0f}/s "
             f"of solver time), {self.nominal_steps} agent-steps on the nominal input"),
            (f"models: {', '.join(f'{k} x{v}' for k, v in self.models.items())}; "
             f"inputs saturated in {100 * self.saturation_fraction:.1f}% of agent-steps"),
        ]
        if math.isfinite(self.tracking_error):
            lines.insert(3, f"controller {self.controller}: tracking error eps = {self.tracking_error:.3g}, "
                            f"plan depth delta = {self.plan_depth:.3g} "
                            f"({'2 eps < delta: guaranteed' if self.guaranteed else '2 eps >= delta: not guaranteed'})")
        else:
            lines.insert(3, f"controller {self.controller}")
        if self.min_distance_pair is not None:
            radius = ("" if self.safety_radius is None
                      else f" (safety radius {self.safety_radius:g})")
            lines.append(f"min pairwise distance = {self.min_distance:.4g} between "
                         f"{self.min_distance_pair[0]} and {self.min_distance_pair[1]} at "
                         f"t = {self.min_distance_time:g}{radius}")
        if self.look_ahead > 0 and math.isfinite(self.plan_depth) and 2 * self.look_ahead >= self.plan_depth:
            lines.append(f"note: the unicycles' look-ahead 2 l = {2 * self.look_ahead:.3g} >= plan depth "
                         f"delta = {self.plan_depth:.3g}: the tasks on the real positions are not "
                         f"guaranteed by the tubes (choose look_ahead < delta / 2; docs/dynamics.md)")
        lines += [f"note: {note}" for note in self.notes]
        if not self.clean:
            lines.append("warning: the controller needed slack or a QP failed; see metrics.json")
        for r in self.redecompositions:
            # The tasks it could not serve are not "re-decomposed" (UNSERVED below says why).
            failed = {f["task"] for f in r.get("failed", ())}
            done = [t for t in r["tasks"] if t not in failed]
            lines.append(f"t = {r['time']:g}: re-decomposed {', '.join(done) or 'nothing'} in "
                         f"{r['solve_ms']:.1f} ms, {'verified' if r['verified'] else 'NOT verified'}"
                         + (f" ({r['trigger']})" if r.get("trigger") else "")
                         + (f"; not served: {', '.join(sorted(failed))}" if failed else ""))
        if self.link_ratios:
            name, worst = max(self.link_ratios.items(), key=lambda kv: kv[1])
            beyond = [k for k, v in self.link_ratios.items() if v > 1.0]
            lines.append(f"relied-on links: worst distance/range {worst:.3f} (link {name})"
                         + (f"; BEYOND RANGE: {', '.join(beyond)}" if beyond else ""))
        for u in self.unserved:
            lines.append(f"UNSERVED: task {u['task']} from t = {u['time']:g}: {u['reason']}")
        return "\n".join(lines)


def trajectory_csv(trajectory: Trajectory, states: NDArray[np.float64] | None = None,
                   names: tuple[tuple[str, ...], ...] | None = None) -> str:
    """The trajectory as CSV: ``t``, then per agent ``<agent>:<k>`` for its real position
    components k < n and ``<agent>:<name>`` for its other state components (``v0``, ``theta``;
    ``states`` (T, N, S) with the position first and ``names`` per agent), full precision."""
    _T, _N, n = trajectory.states.shape
    header = ["t"]
    columns = [trajectory.times[:, None]]
    for k, a in enumerate(trajectory.agents):
        header += [f"{a}:{c}" for c in range(n)]
        columns.append(trajectory.states[:, k, :])
        extra = names[k] if names is not None else ()
        if extra and states is not None:
            header += [f"{a}:{name}" for name in extra]
            columns.append(states[:, k, n: n + len(extra)])
    data = np.hstack(columns)
    lines = [",".join(header)]
    lines.extend(",".join(repr(float(v)) for v in row) for row in data)
    return "\n".join(lines) + "\n"


def read_trajectory_csv(path: str | os.PathLike[str]) -> Trajectory:
    """The trajectory in a file written by :func:`trajectory_csv` (``stldecomp simulate``).

    Columns ``t`` then ``<agent>:<k>`` for every agent and position component k = 0 .. n-1
    (the output tasks constrain); columns ``<agent>:<name>`` of other state components
    (``v0``, ``theta``) are skipped. An agent name made of digits is the integer agent id
    (as in scenario files).

    Raises
    ------
    ScenarioError
        Naming the file, and the line or column at fault.
    """
    from .errors import ScenarioError
    from .files import read_text

    file = str(path)
    text = read_text(path)
    lines = [line for line in text.splitlines() if line.strip()]
    if not lines:
        raise ScenarioError("empty file, expected a trajectory.csv header", file=file)
    header = [h.strip() for h in lines[0].split(",")]
    if header[0] != "t" or len(header) < 2:
        raise ScenarioError("expected a header 't,<agent>:<k>,...' (stldecomp simulate's "
                            "trajectory.csv)", "line 1", file)
    columns: dict[Any, list[int]] = {}
    for col, name in enumerate(header[1:], start=1):
        agent, sep, k = name.rpartition(":")
        if not sep or not agent or not k:
            raise ScenarioError(f"column {col + 1} is {name!r}, expected '<agent>:<k>'",
                                "line 1", file)
        if not k.isdigit():
            continue  # another state component (velocity, heading): not a position
        key: Any = int(agent) if agent.lstrip("-").isdigit() else agent
        if int(k) != len(columns.setdefault(key, [])):
            raise ScenarioError(f"column {name!r}: coordinates of agent {agent} must come "
                                f"in order 0, 1, ...", "line 1", file)
        columns[key].append(col)
    if not columns:
        raise ScenarioError("no position columns '<agent>:<k>'", "line 1", file)
    dims = {len(c) for c in columns.values()}
    if len(dims) != 1:
        raise ScenarioError("every agent needs the same number of coordinates", "line 1", file)
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        if len(cells) != len(header):
            raise ScenarioError(f"expected {len(header)} values, got {len(cells)}",
                                f"line {number}", file)
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise ScenarioError("expected numbers", f"line {number}", file) from None
    if not rows:
        raise ScenarioError("no samples after the header", file=file)
    data = np.asarray(rows)
    try:
        return Trajectory.from_mapping(data[:, 0], {a: data[:, c] for a, c in columns.items()})
    except ValueError as exc:
        raise ScenarioError(str(exc), file=file) from None


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A run: the trajectory, the inputs, the QP record, the decomposition used and the metrics.

    ``scenario`` is what the controller ran on (ψ̄, or the original when nothing needed
    decomposing); ``decomposition`` is None in that case. ``inputs`` has shape (K, N, m),
    ``slack`` and ``status`` (K, N), one row per step t_0 ... t_{K-1}.
    """

    original: Scenario
    scenario: Scenario
    decomposition: Decomposition | None
    trajectory: Trajectory
    inputs: NDArray[np.float64]
    slack: NDArray[np.float64]
    status: NDArray[np.int8]
    metrics: SimulationMetrics
    states: NDArray[np.float64] | None = None
    dynamics: TeamDynamics | None = None
    #: (i, j, from, to): every link a ψ̄ of the run relied on, and when (communication models).
    relied: tuple[tuple[Any, Any, float, float], ...] = ()

    def summary(self) -> str:
        return self.metrics.summary()

    def headings(self) -> dict[Any, NDArray[np.float64]] | None:
        """The unicycles' headings θ(t_k) (agent -> array over the samples), or None."""
        if self.dynamics is None or self.states is None:
            return None
        out = {}
        for k, (agent, names) in enumerate(zip(self.scenario.agent_ids,
                                               self.dynamics.state_columns())):
            if "theta" in names:
                out[agent] = self.states[:, k, self.scenario.dim + names.index("theta")]
        return out or None

    def save(self, directory: str | os.PathLike[str], animate: bool = False) -> list[Path]:
        """Write ``trajectory.csv``, ``metrics.json`` and the figures into ``directory``.

        Figures: ``trajectories.png``, ``graphs.png``, ``robustness.png``, for a communication
        model ``communication.png`` (G_c at the start and after each event) and ``links.png``
        (distance / range of the relied-on links over time), and, with
        ``animate``, ``animation.gif``; with a decomposition also ``decomposed.yaml`` (ψ̄).
        Everything is written into a temporary directory first and moved into place only when
        all of it succeeded, so an error leaves no partial files. ``directory`` must be new,
        empty, or written by an earlier run (it lists its files in
        :data:`stldecomp.files.MANIFEST`): the earlier run's files are removed, nothing
        else is touched, and any other non-empty directory is refused
        (:func:`stldecomp.files.prepare_run_directory`). Returns the paths written.
        """
        from . import plots
        from .files import atomic_write_text, commit_run_directory, prepare_run_directory

        files = ["trajectory.csv", "metrics.json", "trajectories.png", "graphs.png", "robustness.png"]
        files += ["decomposed.yaml"] if self.decomposition is not None else []
        files += ["animation.gif"] if animate else []
        out = prepare_run_directory(directory, files)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=".simulate-", dir=out.parent))
        except OSError as exc:
            from .errors import ScenarioError

            raise ScenarioError(f"cannot write: {exc.strerror or exc}", file=os.fspath(directory)) from None
        try:
            names = self.dynamics.state_columns() if self.dynamics is not None else None
            atomic_write_text(tmp / "trajectory.csv", trajectory_csv(self.trajectory, self.states, names))
            atomic_write_text(tmp / "metrics.json",
                              json.dumps(_json_safe(self.metrics.to_dict()), indent=2) + "\n")
            if self.decomposition is not None:
                self.scenario.save(tmp / "decomposed.yaml")
            plots.plot_trajectories(self.original, self.scenario, self.trajectory,
                                    tmp / "trajectories.png", self.headings())
            plots.plot_graphs(self.original, self.scenario, tmp / "graphs.png")
            if self.original.network is not None:
                from . import link_plots

                link_plots.plot_graph_over_time(self.original, self.trajectory, self.relied,
                                                tmp / "communication.png")
                link_plots.plot_link_ratios(self.original, self.trajectory, self.relied,
                                            tmp / "links.png")
            plots.plot_robustness(self.trajectory, _tasks_to_plot(self), tmp / "robustness.png")
            if animate:
                plots.animate(self.original, self.scenario, self.trajectory, tmp / "animation.gif")
            return commit_run_directory(out, tmp)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def _communication_metrics(online: Any, times: NDArray[np.float64], states: NDArray[np.float64]) -> dict[str, Any]:
    return {
        "events": tuple(online.events),
        "redecompositions": tuple({**r.to_dict(), "trigger": why}
                                  for r, why in zip(online.redecompositions, online.triggers)),
        "link_ratios": online.link_ratios(times, states),
        "unserved": tuple(online.unserved.values()),
    }


def _tasks_to_plot(result: SimulationResult) -> list[Task]:
    """The original tasks, then the sub-tasks of ψ̄ that replace some of them."""
    tasks = list(result.original.tasks)
    tasks.extend(t for t in result.scenario.tasks if t.parent is not None)
    return tasks


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _plan_of(controlled: Scenario, decomposition: Decomposition | None, dynamics: Any = None,
             saved: Plan | None = None, notes: list[str] | None = None) -> Plan | None:
    """The plan to track: the decomposition's, the one ``saved`` with ψ̄, or a new one, for the
    agents' models (a model given to :func:`simulate` apart from the scenario's ``dynamics``
    gets a plan of its own motion); with a ``safety_radius`` always a new one, kept apart by
    separation rows. None when the models are not valid (the controller says why). A saved
    plan that fails its exact check is not tracked, and ``notes`` says why (it was replaced in
    silence: an edited plan of speed 100 in a file of max_speed 2)."""
    from .control.dynamics import as_team
    from .plan import check_plan, make_plan, plan_motion, same_motion

    try:
        team = as_team(dynamics, controlled)
    except ValueError:
        return None
    motion = plan_motion(controlled, models=team.models)
    if controlled.safety_radius is not None:
        # The deepest plan with separation rows around it (plan.make_plan): the witness of the
        # decomposition joined by straight lines does not keep the robots apart.
        return make_plan(controlled, motion=motion)
    candidates: list[Plan] = []
    if decomposition is not None and decomposition.plan is not None:
        candidates.append(decomposition.plan)
    if saved is not None:
        checked = check_plan(controlled, saved, motion=motion)
        if checked.ok:
            candidates.append(saved)
        elif notes is not None:
            notes.append(f"the plan saved with ψ̄ is not tracked, a new one is: it fails its exact "
                         f"check ({'; '.join(checked.reasons[:2])})")
    for plan in candidates:
        if same_motion(plan, motion, controlled):
            return plan
    return make_plan(controlled, motion=motion)


def _robustness(tasks: tuple[Task, ...], trajectory: Trajectory) -> tuple[float, dict[str, float]]:
    values = {t.id: task_robustness(t, trajectory) for t in tasks}
    return (min(values.values()) if values else math.inf), values


def _progress(steps: int, agents: int, quiet: bool) -> Any:
    from tqdm import tqdm

    disable = quiet or steps * agents < PROGRESS_MIN_AGENT_STEPS or not sys.stderr.isatty()
    return tqdm(total=steps, disable=disable, unit="step", desc="simulate", leave=False)


def simulate(
    scenario: Scenario,
    t_end: float | None = None,
    dt: float = DEFAULT_DT,
    quiet: bool = True,
    *,
    gains: Gains | None = None,
    dynamics: ControlAffine | str | None = None,
    decomposition: Decomposition | None = None,
    controller: ControllerKind = "witness",
    plan: Plan | None = None,
    shares: Shares = "plan",
) -> SimulationResult:
    """Run the distributed controller from the scenario's initial states and evaluate ψ.

    Parameters
    ----------
    scenario : the original ψ. If some collaborative task lies on an edge that cannot
        communicate, it is decomposed first (``decomposition`` may give one already made).
    t_end : the end of the simulated span; default ``scenario.horizon``, which covers every task.
    dt : the largest integration step [s] (the step used is t_end / ceil(t_end / dt)).
    quiet : no progress bar (it is shown only for long runs on a terminal anyway).
    gains : barrier and QP gains (:class:`~stldecomp.control.Gains`).
    dynamics : the agents' model (one for all, a :class:`~stldecomp.control.dynamics.TeamDynamics`
        or a plain ``ControlAffine`` whose state is the position); default the scenario's
        ``dynamics`` (single integrators bounded by ``max_speed`` when it names none). A
        model name (``"double-integrator"``, as the CLI's ``--dynamics``) replaces the
        scenario's global model, as :meth:`Scenario.with_dynamics` does.
    controller : ``"witness"`` (default: track the plan, guarded by plan tubes),
        ``"nominal"`` (formation-gradient nominal input, ramp barriers) or ``"paper"``
        (min ||u||² with the ramp barriers), see ``docs/control.md``.
    plan : the plan the witness controller tracks; default the decomposition's, the one
        saved in a decomposed scenario's file, or :func:`stldecomp.plan.make_plan` of ψ̄.
    shares : how the witness controller splits an edge's barrier condition: ``"plan"``
        (default: each agent its own plan velocity plus half the rest) or ``"half"`` (fixed
        halves, for comparison; :mod:`stldecomp.control.tracking`).

    Raises
    ------
    ValueError
        For a non-positive ``t_end`` or ``dt``, or κ·dt > 1.
    stldecomp.DecompositionError, stldecomp.DisconnectedError
        When the needed decomposition fails.
    """
    if isinstance(dynamics, str):
        from .control.dynamics import MODELS
        from .scenario import DynamicsSpec

        if dynamics not in MODELS:
            raise ValueError(f"dynamics must be one of {', '.join(MODELS)} or a model object, "
                             f"got {dynamics!r}")
        scenario, dynamics = scenario.with_dynamics(DynamicsSpec(dynamics)), None
    from .plan import check_reach, saved_plan

    # Models whose plan cannot move the agents (a parameter near zero) are named here, whatever
    # the controller (plan.check_reach); a model given in code is checked the same way.
    if dynamics is None:
        check_reach(scenario)
    else:
        from .control.dynamics import as_team, check_plan_reach

        try:
            given = as_team(dynamics, scenario)
        except ValueError:
            pass  # the controller names it
        else:
            check_plan_reach(scenario, [(f"dynamics={type(m).__name__}", m) for m, _ in given.groups])
    gains = gains or Gains()
    t_end = float(scenario.horizon if t_end is None else t_end)
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0, got {dt}")
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be a finite number > 0, got {t_end} (a scenario without "
                         f"tasks has horizon 0: pass t_end)")
    ratio = t_end / dt
    agents = len(scenario.agents)
    if not ratio * agents <= MAX_AGENT_STEPS:
        raise ValueError(f"t_end / dt: {t_end:g} / {dt:g} is {ratio:.3g} steps of {agents} agents, "
                         f"more than the {MAX_AGENT_STEPS:.3g} agent-steps a run may take "
                         f"(MAX_AGENT_STEPS: every step is kept in memory): use a larger dt or a smaller t_end")
    steps = max(1, math.ceil(ratio - 1e-9))
    step = t_end / steps
    if gains.cbf_gain * step > 1.0:
        raise ValueError(f"the barrier gain κ = {gains.cbf_gain:g} needs κ·dt <= 1: use dt <= "
                         f"{1.0 / gains.cbf_gain:g}")
    saved = saved_plan(scenario)  # before any work: a malformed one is an error of the file
    notes: list[str] = []
    if decomposition is None and scenario.tasks_to_decompose():
        from .decomposition import decompose

        decomposition = decompose(scenario)
    controlled = decomposition.scenario if decomposition is not None else scenario
    online = None
    if scenario.network is not None:
        from .online import OnlineCommunication

        online = OnlineCommunication.start(scenario, controlled)
    if online is not None:
        plan = None  # the controllers run on ψ̄ plus link barriers: their own plan (below)
    requested = controller
    if online is None and controller == "witness" and plan is None:
        plan = _plan_of(controlled, decomposition, dynamics,  # InfeasibleError names the tasks
                        saved if controlled is scenario else None, notes)

    def make_team(target: Scenario, plan_now: Plan | None) -> TeamController:
        """The team's controllers on ``target``; the witness controller needs a plan of it
        (its own ``make_plan`` when none is given): without one it runs the nominal one."""
        from .errors import InfeasibleError

        try:
            return TeamController(target, dynamics, gains, controller=requested, plan=plan_now,
                                  period=step, shares=shares)
        except InfeasibleError:
            if requested != "witness":
                raise
            return TeamController(target, dynamics, gains, controller="nominal", period=step)

    team = make_team(online.control_scenario if online else controlled, plan)
    model = team.team
    controller = team.controller  # type: ignore[assignment]  # witness falls back for degree 2
    plan = team.plan
    if step > model.max_step() * (1.0 + 1e-9):
        raise ValueError(f"the agents' models need dt <= {model.max_step():g} (a double "
                         f"integrator's speed bound), got {step:g}")

    N, n, m = len(controlled.agents), controlled.dim, model.input_dim
    times: NDArray[np.float64] = np.arange(steps + 1, dtype=float) * step
    times[-1] = t_end
    states = np.empty((steps + 1, N, model.state_dim))
    states[0] = initial_team_state(model, controlled)
    lower = np.empty((steps, N, m))
    upper = np.empty((steps, N, m))
    safety_slack = np.zeros((steps, N))
    inputs = np.empty((steps, N, m))
    slack = np.empty((steps, N))
    status = np.empty((steps, N), dtype=np.int8)
    # The positions so far, for the communication (range, F tasks met) during the run.
    seen = np.empty((steps + 1, N, n)) if online is not None else None
    started = time.perf_counter()
    team.qp_time = 0.0
    qp_time = 0.0  # of the controllers swapped out
    with _progress(steps, N, quiet) as bar:
        for k in range(steps):
            offset = 0.0
            if online is not None and seen is not None:
                seen[k] = model.position(states[k])
                swapped = online.update(k, times, seen, plan=team.plan)
                if swapped is not None:
                    qp_time += team.qp_time
                    # same states, new ψ̄; the running plan if the swap kept it, else its own
                    team = make_team(swapped, online.kept_plan)
                    plan = None  # a new plan in a new frame: ε is not measured across it
                offset = online.offset
            result = team.control(states[k], float(times[k]) - offset)
            inputs[k], slack[k], status[k] = result.u, result.slack, result.status
            if result.lower is not None and result.upper is not None:
                lower[k], upper[k] = result.lower, result.upper
            else:
                lower[k], upper[k] = model.input_bounds(states[k])
            if result.safety_slack is not None:
                safety_slack[k] = result.safety_slack
            states[k + 1] = model.step(states[k], result.u, step)
            bar.update()
    if online is not None and seen is not None and np.all(np.isfinite(states[steps])):
        # The last sample t_end: G_c there too (an event in (t_{K-1}, t_K], or a link out of
        # range at the end, was never seen: a drop at 4.97 of a link relied on until 5 was
        # not reported, while the same drop at 4.9 left its task unserved, exit 1). No input
        # follows, so a new ψ̄ it may bring is not run.
        seen[steps] = model.position(states[steps])
        online.update(steps, times, seen, plan=team.plan)
    control_time = time.perf_counter() - started
    if not np.all(np.isfinite(states)):
        raise FloatingPointError("the simulated states became non-finite")

    positions = np.stack([model.position(states[k]) for k in range(steps + 1)])
    trajectory = Trajectory(times, positions, controlled.agent_ids)
    closest, i, j, at = min_pairwise_distance(positions)
    ids = controlled.agent_ids
    # Saturated: some input component at its bound (the static box of the model; a double
    # integrator's speed-limited box counts too), to within a relative 1e-9.
    tol = 1e-9 * np.maximum(np.abs(upper), 1.0)
    saturated = np.any((inputs >= upper - tol) | (inputs <= lower + tol), axis=2)
    lo_static, hi_static = model.input_bounds()
    violation = np.maximum(inputs - hi_static[None], lo_static[None] - inputs).max(initial=0.0)
    counts: dict[str, int] = {}
    for mdl in model.models:
        counts[mdl.model] = counts.get(mdl.model, 0) + 1
    rho_psi, task_values = _robustness(scenario.tasks, trajectory)
    bar_tasks = tuple(online.bar_tasks()) if online is not None else controlled.tasks
    rho_bar, sub_values = _robustness(bar_tasks, trajectory)
    used = status == QPStatus.SLACK
    failed = status == QPStatus.FAILED
    tracking = math.nan
    if plan is not None and controller == "witness":
        reference = np.stack([plan.position(float(t)) for t in times])
        tracking = float(np.max(np.linalg.norm(positions - reference, axis=2)))
    metrics = SimulationMetrics(
        rho_psi=rho_psi,
        rho_psi_bar=rho_bar,
        tasks=task_values,
        subtasks=sub_values,
        max_slack=float(slack[used].max()) if used.any() else 0.0,
        slack_steps=int(used.sum()),
        qp_failures=int(failed.sum()),
        qp_solves=int(np.isin(status, (QPStatus.SOLVED, QPStatus.SLACK, QPStatus.FAILED)).sum()),
        agent_steps=int(steps * N),
        dt=step,
        t_end=t_end,
        steps=steps,
        decomposed=decomposition is not None,
        control_time=control_time,
        gains=asdict(gains),
        max_speed=model.max_speed,
        models=counts,
        min_distance=closest,
        min_distance_pair=(str(ids[i]), str(ids[j])) if i >= 0 else None,
        min_distance_time=float(times[at]) if at >= 0 else None,
        safety_radius=controlled.safety_radius,
        max_safety_slack=float(safety_slack.max(initial=0.0)),
        saturation_fraction=float(saturated.mean()) if saturated.size else 0.0,
        max_input_violation=max(float(violation), 0.0),
        **(_communication_metrics(online, times, positions) if online is not None else {}),
        controller=controller,
        tracking_error=tracking,
        plan_depth=float(plan.depth) if plan is not None and controller == "witness" else math.nan,
        nominal_steps=int((status == QPStatus.NOMINAL).sum()),
        qp_time=float(qp_time + team.qp_time),
        look_ahead=max((md.look_ahead for md in model.models if isinstance(md, Unicycle)), default=0.0),
        horizon=scenario.horizon,
        notes=tuple(notes),
    )
    return SimulationResult(
        original=scenario, scenario=controlled, decomposition=decomposition,
        trajectory=trajectory, inputs=inputs, slack=slack, status=status, metrics=metrics,
        states=states, dynamics=model,
        relied=tuple(online.relied_spans(t_end)) if online is not None else (),
    )
