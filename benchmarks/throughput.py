"""Control-loop throughput of the distributed controller (issues 10 and 15).

Agent-steps per second and solved QPs per second, counted apart (a step where the nominal
input sufficed solves no QP), for the ``witness`` and ``nominal`` controllers on the same
decomposed ``generate --feasible`` scenario, in the same process, with the machine's
1-minute load average beside every run (the machine is shared: compare the two controllers
within one run, not against another day's numbers)::

    python -m benchmarks.throughput [--agents 100 1000] [--repeat 2] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path
from typing import Any

from stldecomp import decompose
from stldecomp.generate import generate_scenario
from stldecomp.simulation import simulate

RESULTS = Path(__file__).parent / "results"
CONTROLLERS = ("witness", "nominal")


def measure(agents: int, dim: int, seed: int, repeat: int) -> list[dict[str, Any]]:
    """One decomposition, then ``repeat`` closed-loop runs per controller."""
    scenario = decompose(generate_scenario(agents, dim=dim, seed=seed, feasible=True)).scenario
    rows = []
    for controller in CONTROLLERS:
        for k in range(repeat):
            m = simulate(scenario, controller=controller).metrics
            rows.append({
                "agents": agents, "dim": dim, "seed": seed, "controller": controller, "run": k,
                "agent_steps": m.agent_steps,
                "agent_steps_per_second": m.agent_steps_per_second,
                "qp_solves": m.qp_solves,
                "solved_qps_per_second": m.solved_qps_per_second if m.qp_solves else None,
                "max_slack": m.max_slack,
                "rho_psi": m.rho_psi,
                "load_1min": os.getloadavg()[0],
            })
    return rows


def _rate(value: float | None) -> str:
    return "—" if value is None else f"{value:,.0f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.throughput")
    parser.add_argument("--agents", type=int, nargs="+", default=[100])
    parser.add_argument("--dim", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--out", type=Path, default=RESULTS / "throughput.json")
    args = parser.parse_args(argv)
    rows = [r for n in args.agents for r in measure(n, args.dim, args.seed, args.repeat)]
    report = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
              "python": platform.python_version(), "runs": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print("| agents | controller | agent-steps/s | QPs solved | solved QPs/s (of solver time) "
          "| max slack | ρ(ψ) | load |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['agents']} | {r['controller']} | {r['agent_steps_per_second']:,.0f} | "
              f"{r['qp_solves']:,} | {_rate(r['solved_qps_per_second'])} | {r['max_slack']:.3g} | "
              f"{r['rho_psi']:.3g} | {r['load_1min']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
