"""Conflict modes compared on random scenarios (issue 6): objective and satisfiability.

For generated scenarios with cycles and shared edges, each of the three conflict modes of
:func:`stldecomp.decompose` is run:

* ``none``    -- eq. 12 alone (Theorem 1): sound, may conflict;
* ``lemmas``  -- eq. 12 with the constraints of Lemmas 2-5 (Theorem 2);
* ``witness`` -- eq. 12 with witness positions at every end point (provably satisfiable).

The table reports, per mode, how often the program was feasible, how often the returned ψ̄ is
jointly satisfiable (checked afterwards with the exact end-point test, independently of the
mode), and the objective Σ (Π ν)^-1 relative to the unconstrained optimum of ``none`` (1.0 =
as large boxes as without conflict constraints; larger = smaller boxes).

Run: ``python -m benchmarks.modes [--seeds 20] [--agents 12] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from stldecomp import DecompositionError, decompose
from stldecomp.generate import generate_scenario
from stldecomp.satisfiability import joint_satisfiability

MODES = ("none", "lemmas", "witness")
#: Seeds of the generated scenarios: 0, 1, ..., SEEDS - 1.
SEEDS = 20
AGENTS = 12


def run(seeds: int = SEEDS, agents: int = AGENTS, dims: tuple[int, ...] = (2, 3)) -> dict:
    rows = []
    for dim in dims:
        for seed in range(seeds):
            scenario = generate_scenario(agents, dim=dim, seed=seed, cycles=True)
            row: dict = {"dim": dim, "seed": seed, "tasks": len(scenario.tasks),
                         "to_decompose": len(scenario.tasks_to_decompose())}
            for mode in MODES:
                t0 = time.perf_counter()
                try:
                    d = decompose(scenario, conflicts=mode)
                except DecompositionError as exc:
                    row[mode] = {"feasible": False, "error": type(exc).__name__,
                                 "seconds": time.perf_counter() - t0}
                    continue
                seconds = time.perf_counter() - t0
                sat = joint_satisfiability(d.scenario)
                row[mode] = {"feasible": True, "objective": d.objective,
                             "satisfiable": bool(sat.satisfiable and not sat.degenerate),
                             "seconds": seconds}
            rows.append(row)
    summary = {}
    for mode in MODES:
        done = [r[mode] for r in rows if r[mode]["feasible"]]
        ratios = [r[mode]["objective"] / r["none"]["objective"] for r in rows
                  if r[mode]["feasible"] and r["none"]["feasible"] and r["none"]["objective"] > 0]
        summary[mode] = {
            "cases": len(rows),
            "feasible": len(done),
            "satisfiable": sum(1 for r in done if r["satisfiable"]),
            "objective_ratio_median": statistics.median(ratios) if ratios else None,
            "objective_ratio_max": max(ratios) if ratios else None,
            "seconds_median": statistics.median(r["seconds"] for r in done) if done else None,
        }
    return {"agents": agents, "seeds": seeds, "dims": list(dims), "summary": summary, "rows": rows}


def table(result: dict) -> str:
    lines = [(f"conflict modes on {result['seeds']} generated scenarios x dims {result['dims']} "
             f"({result['agents']} agents, cycles and shared edges)"),
             (f"{'mode':8}  {'feasible':>9}  {'satisfiable':>11}  {'objective / none (median, max)':>31}  "
             f"{'time (median)':>13}")]
    for mode, s in result["summary"].items():
        ratio = ("-" if s["objective_ratio_median"] is None
                 else f"{s['objective_ratio_median']:.4f}, {s['objective_ratio_max']:.4f}")
        secs = "-" if s["seconds_median"] is None else f"{1000 * s['seconds_median']:.1f} ms"
        lines.append(f"{mode:8}  {s['feasible']:>4}/{s['cases']:<4}  {s['satisfiable']:>5}/{s['cases']:<5}  "
                     f"{ratio:>31}  {secs:>13}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.modes", description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=SEEDS)
    parser.add_argument("--agents", type=int, default=AGENTS)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "conflict_modes.json")
    args = parser.parse_args(argv)
    result = run(args.seeds, args.agents)
    print(table(result))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
