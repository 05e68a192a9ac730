"""Clarabel's iterative refinement on and off: the same decompositions, what it costs.

``python -m benchmarks.refinement [--sizes 10 30 ...] [--seeds ...] [--out FILE]``

:data:`stldecomp.conic.ITERATIVE_REFINEMENT` decides whether Clarabel refines every KKT solve.
For the paper example and generated cases (``generate_scenario(N, dim, seed, cycles=seed
odd)``; seeds 201-203 by default, used for nothing else) this runs ``decompose`` with it on and
off in turns in one process and records, per setting: CPU time (median of the repeats), the
objective, the path (``info.method``), whether the answer was certified optimal, Clarabel's
iterations and whether the result verified (``decompose`` only returns verified results; a
failure is recorded with its error). The JSON goes to ``benchmarks/results/refinement.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .suite import RESULTS_DIR, machine_info

__all__ = ["main", "measure", "run"]

SIZES: tuple[int, ...] = (10, 30, 100, 300, 1000)
DIMS: tuple[int, ...] = (2, 3)
SEEDS: tuple[int, ...] = (201, 202, 203)


def _one(scenario: Any, refine: bool) -> dict[str, Any]:
    import stldecomp as sd
    from stldecomp import conic

    previous = conic.ITERATIVE_REFINEMENT
    conic.ITERATIVE_REFINEMENT = refine  # restored below: one process, one setting at a time
    try:
        start = time.process_time()
        try:
            d = sd.decompose(scenario)
        except sd.StldecompError as exc:
            return {"ok": False, "error": str(exc), "cpu_s": time.process_time() - start}
        cpu = time.process_time() - start
        return {"ok": bool(d.verdict.ok), "cpu_s": cpu, "objective": d.info.objective,
                "method": d.info.method, "certified": d.info.certified,
                "iterations": d.info.iterations}
    finally:
        conic.ITERATIVE_REFINEMENT = previous


def measure(name: str, scenario: Any, repeats: int) -> dict[str, Any]:
    """Both settings on one scenario, ``repeats`` times each in turns (off, on, off, on, ...)."""
    runs: dict[bool, list[dict[str, Any]]] = {False: [], True: []}
    for _ in range(repeats):
        for refine in (False, True):
            runs[refine].append(_one(scenario, refine))
    row: dict[str, Any] = {"case": name}
    for refine, key in ((True, "on"), (False, "off")):
        last = runs[refine][-1]
        row[key] = {**last, "cpu_s": statistics.median(r["cpu_s"] for r in runs[refine])}
    on, off = row["on"], row["off"]
    row["cpu_ratio_off_on"] = off["cpu_s"] / on["cpu_s"] if on["cpu_s"] > 0 else float("nan")
    if on["ok"] and off["ok"]:
        row["objective_rel_diff"] = abs(off["objective"] - on["objective"]) / max(1.0, abs(on["objective"]))
    return row


def run(sizes: Sequence[int] = SIZES, seeds: Sequence[int] = SEEDS) -> dict[str, Any]:
    import stldecomp as sd
    from stldecomp.generate import generate_scenario

    examples = Path(__file__).resolve().parent.parent / "examples"
    rows = [measure("paper", sd.load_scenario(examples / "paper_8_agents.yaml"), 21)]
    print(_line(rows[-1]), flush=True)
    for n in sizes:
        for dim in DIMS:
            for seed in seeds:
                scenario = generate_scenario(n, dim, seed=seed, cycles=bool(seed % 2))
                rows.append(measure(f"generated-{n}-{dim}d-s{seed}", scenario, 5 if n <= 100 else 1))
                print(_line(rows[-1]), flush=True)
    both = [r for r in rows if r["on"]["ok"] and r["off"]["ok"]]
    summary = {
        "cases": len(rows),
        "verified_on": sum(r["on"]["ok"] for r in rows),
        "verified_off": sum(r["off"]["ok"] for r in rows),
        "same_method": sum(r["on"].get("method") == r["off"].get("method") for r in both),
        "certified_on": sum(bool(r["on"].get("certified")) for r in rows),
        "certified_off": sum(bool(r["off"].get("certified")) for r in rows),
        "max_objective_rel_diff": max((r["objective_rel_diff"] for r in both), default=float("nan")),
        "median_cpu_ratio_off_on": statistics.median(r["cpu_ratio_off_on"] for r in rows),
    }
    return {"machine": machine_info(), "summary": summary, "rows": rows}


def _line(row: dict[str, Any]) -> str:
    on, off = row["on"], row["off"]
    return (f"{row['case']:28s} on: {on['cpu_s'] * 1000:9.1f} ms {on.get('method', on.get('error', ''))!s:22.22s}"
            f" off: {off['cpu_s'] * 1000:9.1f} ms {off.get('method', off.get('error', ''))!s:22.22s}"
            f" ratio {row['cpu_ratio_off_on']:.2f}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.refinement", description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--out", type=Path, default=RESULTS_DIR / "refinement.json")
    args = parser.parse_args(argv)
    result = run(args.sizes, args.seeds)
    args.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(result["summary"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
