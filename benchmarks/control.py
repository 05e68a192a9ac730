"""Controller benchmark (issue 10): does the distributed controller satisfy ψ without slack?

Scenarios satisfiable at the speed bound *by construction* (``generate_scenario(...,
feasible=True)``: every phase begins after the agents can reach a hidden formation at half
the speed bound), for 10, 30, 100, 300 and 1,000 agents, 2-D and 3-D, seeds 1-3, with and
without ``cycles``; plus the paper's example and the 15-agent mission of the follow-up paper
(``examples/martian_mission.yaml``) with every controller.

For every run: decomposition time (with the plan), ρ(ψ), ρ(ψ̄), slack agent-steps and the
largest slack, QP failures, the realised tracking error ε against the plan's depth δ, the
control loop's wall time, agent-steps per second, and the QP solver calls counted apart from
the agent-steps that ended on the nominal input (solved QPs per second of the time spent in
them). Acceptance (issue 10): >= 95 % of the generated runs satisfied with zero slack, 100 %
satisfied; >= 100,000 agent-steps/s at 100 agents.

Run: ``python -m benchmarks.control [--quick] [--sizes 10 30] [--out FILE] [--markdown FILE]``.
``--markdown FILE`` prints the tables of a result file and runs nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path
from typing import Any

from stldecomp import DecompositionError, decompose, load_scenario, simulate
from stldecomp.generate import generate_scenario

from .suite import machine_info

SIZES: tuple[int, ...] = (10, 30, 100, 300, 1000)
DIMS: tuple[int, ...] = (2, 3)
SEEDS: tuple[int, ...] = (1, 2, 3)
CONTROLLERS: tuple[str, ...] = ("witness", "nominal", "paper")
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
RESULTS = Path(__file__).resolve().parent / "results"
#: The fixed-½ share variant of the witness controller is measured on these sizes only.
HALF_SHARE_SIZES: tuple[int, ...] = (10, 30, 100)


def _run(scenario: Any, label: dict[str, Any], controller: str = "witness",
         shares: str = "plan", decomposition: Any = None) -> dict[str, Any]:
    row: dict[str, Any] = dict(label)
    row.update(controller=controller, shares=shares, agents=len(scenario.agents), dim=scenario.dim,
               tasks=len(scenario.tasks))
    started = time.perf_counter()
    try:
        if decomposition is None and scenario.tasks_to_decompose():
            decomposition = decompose(scenario)
    except DecompositionError as exc:
        row.update(error=f"{type(exc).__name__}: {exc}"[:300])
        return row
    row["decompose_s"] = time.perf_counter() - started
    if decomposition is not None:
        row["decompose_s"] = decomposition.timings.get("total", row["decompose_s"])
        row["plan_s"] = decomposition.timings.get("plan", math.nan)
        row["subtasks"] = len(decomposition.subtasks)
    try:
        started = time.perf_counter()
        result = simulate(scenario, decomposition=decomposition, controller=controller,
                          shares=shares)  # type: ignore[arg-type]
        row["simulate_s"] = time.perf_counter() - started
    except Exception as exc:  # noqa: BLE001  # a benchmark reports every failure plainly
        row.update(error=f"{type(exc).__name__}: {exc}"[:300])
        return row
    m = result.metrics
    row.update(
        satisfied=m.satisfied, clean=m.clean, rho_psi=m.rho_psi, rho_psi_bar=m.rho_psi_bar,
        slack_steps=m.slack_steps, max_slack=m.max_slack, qp_failures=m.qp_failures,
        tracking_error=m.tracking_error, plan_depth=m.plan_depth,
        guaranteed=m.guaranteed if math.isfinite(m.tracking_error) else None,
        control_s=m.control_time, agent_steps=m.agent_steps,
        agent_steps_per_s=m.agent_steps_per_second, qp_solves=m.qp_solves,
        nominal_steps=m.nominal_steps, qp_s=m.qp_time, solved_qps_per_s=m.solved_qps_per_second,
        steps=m.steps, dt=m.dt,
    )
    return row


def run(sizes: tuple[int, ...] = SIZES, dims: tuple[int, ...] = DIMS, seeds: tuple[int, ...] = SEEDS,
        quick: bool = False, log: bool = True, plan: str = "witness") -> dict[str, Any]:
    """``plan``: the plan ``decompose`` returns and the witness controller tracks
    (``"witness"``, the default of decompose, or ``"deepest"``)."""
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []

    def note(row: dict[str, Any]) -> None:
        rows.append(row)
        if log:
            keys = ("case", "controller", "shares", "satisfied", "slack_steps", "rho_psi",
                    "tracking_error", "plan_depth", "agent_steps_per_s", "error")
            print({k: row.get(k) for k in keys}, flush=True)

    for name in ("paper_8_agents", "martian_mission"):
        path = EXAMPLES / f"{name}.yaml"
        if not path.exists():
            continue
        scenario = load_scenario(path)
        d = decompose(scenario, plan=plan) if scenario.tasks_to_decompose() else None  # type: ignore[arg-type]
        for controller in CONTROLLERS:
            note(_run(scenario, {"case": name, "kind": "example"}, controller, decomposition=d))
    if quick:
        sizes, dims, seeds = (10,), (2,), (1,)
    for n in sizes:
        for dim in dims:
            for cycles in (False, True):
                for seed in seeds:
                    scenario = generate_scenario(n, dim=dim, seed=seed, cycles=cycles, feasible=True)
                    label = {"case": scenario.name, "kind": "generated", "seed": seed,
                             "cycles": cycles}
                    try:
                        d = decompose(scenario, plan=plan)  # type: ignore[arg-type]
                    except DecompositionError as exc:
                        note({**label, "agents": n, "dim": dim, "controller": "witness",
                              "error": f"{type(exc).__name__}: {exc}"[:300]})
                        continue
                    note(_run(scenario, label, "witness", decomposition=d))
                    if n in HALF_SHARE_SIZES and not quick:
                        note(_run(scenario, label, "witness", "half", decomposition=d))
    return {"machine": machine_info(), "seconds": time.perf_counter() - started, "plan": plan,
            "rows": rows, "summary": summarise(rows)}


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per (agents, dim) over the generated witness runs (plan shares): the acceptance numbers."""
    out: dict[str, Any] = {}
    generated = [r for r in rows if r.get("kind") == "generated" and r.get("controller") == "witness"]
    for shares in ("plan", "half"):
        mine = [r for r in generated if r.get("shares", "plan") == shares]
        if not mine:
            continue
        total = len(mine)
        ok = [r for r in mine if "error" not in r]
        sat = sum(bool(r.get("satisfied")) for r in ok)
        clean = sum(bool(r.get("satisfied")) and r.get("slack_steps") == 0 and r.get("qp_failures") == 0
                    for r in ok)
        out[shares] = {"runs": total, "errors": total - len(ok), "satisfied": sat,
                       "satisfied_zero_slack": clean,
                       "satisfied_fraction": sat / total if total else math.nan,
                       "zero_slack_fraction": clean / total if total else math.nan}
    at100 = [r["agent_steps_per_s"] for r in generated
             if r.get("agents") == 100 and r.get("shares", "plan") == "plan" and "agent_steps_per_s" in r]
    if at100:
        out["agent_steps_per_s_at_100"] = statistics.median(at100)
    return out


def _f(v: Any, spec: str = ".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, spec)


def format_tables(data: dict[str, Any]) -> str:
    rows = data["rows"]
    lines = [("| case | controller | ρ(ψ) | ρ(ψ̄) | slack steps (max) | QP failures | ε | δ | "
              "agent-steps/s | solved QPs (/s) | nominal steps |"),
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r.get("kind") != "example":
            continue
        if "error" in r:
            lines.append(f"| {r['case']} | {r['controller']} | error: {r['error'][:80]} |||||||||")
            continue
        lines.append(
            f"| {r['case']} | {r['controller']} | {_f(r['rho_psi'], '.4g')} | {_f(r['rho_psi_bar'], '.4g')} "
            f"| {r['slack_steps']} ({_f(r['max_slack'])}) | {r['qp_failures']} | {_f(r['tracking_error'])} "
            f"| {_f(r['plan_depth'])} | {_f(r['agent_steps_per_s'], ',.0f')} | {r['qp_solves']} "
            f"({_f(r['solved_qps_per_s'], ',.0f')}) | {r['nominal_steps']} |")
    lines += ["", ("| agents | dim | shares | runs | satisfied | zero slack | min ρ(ψ) | slack steps "
                   "(max slack) | max ε | min δ | plan s | control loop s | agent-steps/s | solved QPs "
                   "(/s) | nominal steps |"),
              "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    groups: dict[tuple[int, int, str], list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("kind") == "generated" and r.get("controller") == "witness":
            groups.setdefault((r["agents"], r["dim"], r.get("shares", "plan")), []).append(r)
    for (n, dim, shares), rs in sorted(groups.items()):
        ok = [r for r in rs if "error" not in r]
        sat = sum(bool(r["satisfied"]) for r in ok)
        clean = sum(bool(r["satisfied"]) and r["slack_steps"] == 0 and r["qp_failures"] == 0 for r in ok)
        if not ok:
            lines.append(f"| {n} | {dim} | {shares} | {len(rs)} | errors: {rs[0].get('error', '')[:60]} "
                         f"|||||||||||")
            continue
        med = statistics.median
        lines.append(
            f"| {n} | {dim} | {shares} | {len(rs)} | {sat} | {clean} | {_f(min(r['rho_psi'] for r in ok), '.3g')} "
            f"| {sum(r['slack_steps'] for r in ok)} ({_f(max(r['max_slack'] for r in ok))}) "
            f"| {_f(max(r['tracking_error'] for r in ok))} | {_f(min(r['plan_depth'] for r in ok))} "
            f"| {_f(med([r.get('plan_s', math.nan) for r in ok]), '.2f')} | {_f(med([r['control_s'] for r in ok]), '.2f')} "
            f"| {_f(med([r['agent_steps_per_s'] for r in ok]), ',.0f')} "
            f"| {sum(r['qp_solves'] for r in ok)} ({_f(med([r['solved_qps_per_s'] for r in ok if math.isfinite(r['solved_qps_per_s'])] or [math.nan]), ',.0f')}) "
            f"| {sum(r['nominal_steps'] for r in ok)} |")
    s = data.get("summary", {})
    lines.append("")
    for shares, v in s.items():
        if isinstance(v, dict):
            lines.append(f"- shares={shares}: {v['satisfied']}/{v['runs']} satisfied, "
                         f"{v['satisfied_zero_slack']}/{v['runs']} satisfied with zero slack, "
                         f"{v['errors']} errors")
    if "agent_steps_per_s_at_100" in s:
        lines.append(f"- median agent-steps/s at 100 agents: {s['agent_steps_per_s_at_100']:,.0f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.control", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="examples and one 10-agent scenario")
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--dims", type=int, nargs="+", default=list(DIMS))
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--out", type=Path, default=RESULTS / "control.json")
    parser.add_argument("--markdown", type=Path, default=None, help="print the tables of a result file")
    parser.add_argument("--plan", choices=("witness", "deepest"), default="witness",
                        help="the plan decompose returns for the witness controller")
    args = parser.parse_args(argv)
    if args.markdown is not None:
        print(format_tables(json.loads(args.markdown.read_text())))
        return 0
    data = run(tuple(args.sizes), tuple(args.dims), tuple(args.seeds), quick=args.quick, plan=args.plan)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1, default=float) + "\n")
    print(format_tables(data))
    print(f"wrote {args.out} ({data['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
