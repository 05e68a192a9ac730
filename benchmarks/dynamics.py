"""``python -m benchmarks.dynamics``: control throughput and success per agent model at 100 agents.

For each model (single integrator, double integrator, unicycle), without and with collision
avoidance, generated 100-agent scenarios satisfiable by construction
(``generate_scenario(100, seed=s, feasible=True)``, seeds :data:`SEEDS`) are decomposed with
that model (the plan is per model: ``docs/dynamics.md``) and simulated over their whole
horizon at the default step with the default (witness) controller; the control loop is timed
(``SimulationMetrics.control_time``: every agent's QP, the model's step and the bookkeeping;
the median of :data:`REPEATS` runs on the first seed, one run on the others).
Reported per run: agent-steps per second, QPs solved (agent-steps whose clipped nominal input
did not already meet every row) and QPs solved per second of control loop, slack and QP
failures, ρ(ψ), the tracking error ε against the plan depth δ and the smallest pairwise
distance, with the machine and its load average (other work on a shared machine slows every
number here). Target (issue 12): >= 50,000 agent-steps/s for the double integrator and the
unicycle.

Writes ``benchmarks/results/dynamics-<machine>.json`` (or ``--out``) and prints a table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from .suite import RESULTS_DIR, _load, default_output, machine_info

AGENTS = 100
SEEDS = (1, 2, 3)
MODELS = ("single-integrator", "double-integrator", "unicycle")
#: The safety radius of the runs with collision avoidance, at most half the least initial
#: distance of the scenario's agents (generated scenarios may start pairs closer than 1).
SAFETY_RADIUS = 0.5
#: Issue 12: control throughput of the double integrator and the unicycle at 100 agents.
TARGET_AGENT_STEPS_PER_S = 50_000
#: Runs per configuration on the first seed; the median control time is reported (a shared
#: machine is noisy).
REPEATS = 3


def run(agents: int = AGENTS, seeds: Sequence[int] = SEEDS) -> dict[str, Any]:
    import numpy as np

    from stldecomp import decompose, simulate
    from stldecomp.control.safety import min_pairwise_distance
    from stldecomp.generate import generate_scenario
    from stldecomp.scenario import DynamicsSpec

    rows = []
    for n_seed, seed in enumerate(seeds):
        scenario = generate_scenario(agents, seed=seed, feasible=True)
        start = np.array([scenario.agents[a] for a in scenario.agent_ids], dtype=float)
        radius_here = min(SAFETY_RADIUS, 0.5 * min_pairwise_distance(start[None])[0])
        for model in MODELS:
            for radius in (None, radius_here):
                original = replace(scenario.with_dynamics(DynamicsSpec(model)), safety_radius=radius)
                load = _load()
                started = time.perf_counter()
                decomposition = decompose(original)
                plan_s = time.perf_counter() - started
                runs = [simulate(original, decomposition=decomposition)
                        for _ in range(REPEATS if n_seed == 0 else 1)]
                times = sorted(r.metrics.control_time for r in runs)
                m = replace(runs[0].metrics, control_time=times[len(times) // 2])
                rows.append({
                    "model": model, "seed": seed, "safety_radius": radius, "agents": agents,
                    "controller": m.controller,
                    "steps": m.steps, "agent_steps": m.agent_steps,
                    "control_time_s": m.control_time,
                    "agent_steps_per_s": m.agent_steps_per_second,
                    "qp_solves": m.qp_solves,
                    "qp_solves_per_s": m.qp_solves / m.control_time if m.control_time > 0 else None,
                    "slack_steps": m.slack_steps, "max_slack": m.max_slack,
                    "qp_failures": m.qp_failures,
                    "rho_psi": m.rho_psi, "tracking_error": m.tracking_error,
                    "plan_depth": m.plan_depth, "min_distance": m.min_distance,
                    "max_safety_slack": m.max_safety_slack,
                    "saturation_fraction": m.saturation_fraction,
                    "control_times_s": times,
                    "decompose_s": plan_s,
                    "wall_s": time.perf_counter() - started,
                    "load_average_before": load,
                    "meets_target": (None if model == "single-integrator"
                                     else m.agent_steps_per_second >= TARGET_AGENT_STEPS_PER_S),
                })
    return {"machine": machine_info(), "scenarios": f"generate_scenario({agents}, seed, feasible=True)",
            "seeds": list(seeds), "target_agent_steps_per_s": TARGET_AGENT_STEPS_PER_S, "runs": rows}


#: The mixed-team runs (``--mixed``): every other agent a double integrator, the rest single
#: integrators or unicycles, on seeds not used while developing, with a safety radius.
MIXED_SEEDS = (41, 42)
MIXED_SIZES = (10, 30, 100)


def run_mixed(sizes: Sequence[int] = MIXED_SIZES, seeds: Sequence[int] = MIXED_SEEDS) -> dict[str, Any]:
    """Mixed teams with collision avoidance: ρ(ψ), slack, least distance against the radius
    minus the discretisation allowance (one run each; the loop's time is reported too)."""
    import numpy as np

    from stldecomp import decompose, simulate
    from stldecomp.control.dynamics import team_dynamics
    from stldecomp.control.safety import discretisation_allowance, min_pairwise_distance
    from stldecomp.generate import generate_scenario
    from stldecomp.scenario import DynamicsSpec

    rows = []
    for agents in sizes:
        for seed in seeds:
            scenario = generate_scenario(agents, seed=seed, feasible=True)
            start = np.array([scenario.agents[a] for a in scenario.agent_ids], dtype=float)
            radius = min(SAFETY_RADIUS, 0.5 * min_pairwise_distance(start[None])[0])
            for other in ("single-integrator", "unicycle"):
                mixed = replace(scenario.with_dynamics(DynamicsSpec(other)), safety_radius=radius,
                                agent_dynamics={a: DynamicsSpec("double-integrator")
                                                for a in scenario.agent_ids[::2]})
                load = _load()
                started = time.perf_counter()
                result = simulate(mixed, decomposition=decompose(mixed))
                m = result.metrics
                allowance = discretisation_allowance(team_dynamics(mixed).models, m.dt)
                rows.append({
                    "agents": agents, "seed": seed, "other": other, "safety_radius": radius,
                    "allowance": allowance, "min_distance": m.min_distance,
                    "keeps_radius": m.min_distance >= radius - allowance,
                    "rho_psi": m.rho_psi, "slack_steps": m.slack_steps, "max_slack": m.max_slack,
                    "max_safety_slack": m.max_safety_slack, "qp_failures": m.qp_failures,
                    "tracking_error": m.tracking_error, "plan_depth": m.plan_depth,
                    "agent_steps_per_s": m.agent_steps_per_second,
                    "wall_s": time.perf_counter() - started, "load_average_before": load,
                })
    return {"machine": machine_info(), "scenarios": "generate_scenario(N, seed, feasible=True), "
            "every other agent a double integrator", "runs": rows}


#: A table's column: its header, its Markdown alignment and the cell of a run.
Column = tuple[str, str, Callable[[dict[str, Any]], str]]


def _load_cell(r: dict[str, Any]) -> str:
    return str(r["load_average_before"][0]) if r["load_average_before"] else ""


#: The columns of :func:`run`'s table (per model, seed and radius).
COLUMNS: tuple[Column, ...] = (
    ("model", "---", lambda r: r["model"]),
    ("seed", "---:", lambda r: str(r["seed"])),
    ("safety radius", "---:", lambda r: str(r["safety_radius"] or "-")),
    ("controller", "---", lambda r: r["controller"]),
    ("agent-steps/s", "---:", lambda r: f"{r['agent_steps_per_s']:,.0f}"),
    ("QPs solved", "---:", lambda r: str(r["qp_solves"])),
    ("QPs/s", "---:", lambda r: f"{r['qp_solves_per_s']:,.0f}" if r["qp_solves_per_s"] is not None else ""),
    ("slack steps", "---:", lambda r: str(r["slack_steps"])),
    ("ρ(ψ)", "---:", lambda r: f"{r['rho_psi']:.3f}"),
    ("ε", "---:", lambda r: f"{r['tracking_error']:.3g}"),
    ("δ", "---:", lambda r: f"{r['plan_depth']:.3g}"),
    ("min distance", "---:", lambda r: f"{r['min_distance']:.3f}"),
    ("load (1 min)", "---:", _load_cell),
)

#: The columns of :func:`run_mixed`'s table (per size, seed and the other model).
MIXED_COLUMNS: tuple[Column, ...] = (
    ("agents", "---:", lambda r: str(r["agents"])),
    ("seed", "---:", lambda r: str(r["seed"])),
    ("others", "---", lambda r: r["other"]),
    ("radius", "---:", lambda r: f"{r['safety_radius']:.3g}"),
    ("ρ(ψ)", "---:", lambda r: f"{r['rho_psi']:.3f}"),
    ("slack steps (max)", "---:", lambda r: f"{r['slack_steps']} ({r['max_slack']:.2g})"),
    ("safety slack", "---:", lambda r: f"{r['max_safety_slack']:.2g}"),
    ("min distance", "---:", lambda r: f"{r['min_distance']:.3f}"),
    ("radius - allowance", "---:", lambda r: f"{r['safety_radius'] - r['allowance']:.3f}"),
    ("agent-steps/s", "---:", lambda r: f"{r['agent_steps_per_s']:,.0f}"),
    ("load (1 min)", "---:", _load_cell),
)


def table(report: dict[str, Any], columns: Sequence[Column] = COLUMNS) -> str:
    """The Markdown table of a report's runs, one row per run (the one writer of both tables)."""
    lines = ["| " + " | ".join(c[0] for c in columns) + " |",
             "|" + "|".join(c[1] for c in columns) + "|"]
    lines += ["| " + " | ".join(c[2](r) for c in columns) + " |" for r in report["runs"]]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.dynamics", description=__doc__)
    parser.add_argument("--agents", type=int, default=AGENTS)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--out", default=None, help="JSON output file")
    parser.add_argument("--mixed", action="store_true",
                        help="mixed teams with a safety radius (sizes MIXED_SIZES, seeds MIXED_SEEDS)")
    args = parser.parse_args(argv)
    report = run_mixed() if args.mixed else run(args.agents, args.seeds)
    machine = report["machine"]
    prefix = "dynamics-mixed-" if args.mixed else "dynamics-"
    out = Path(args.out) if args.out else RESULTS_DIR / f"{prefix}{default_output(machine).name}"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(table(report, MIXED_COLUMNS if args.mixed else COLUMNS), end="")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
