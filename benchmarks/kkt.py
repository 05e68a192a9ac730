"""Clarabel's KKT solvers on the programs of eq. 12: ``python -m benchmarks.kkt [--out FILE]``.

Clarabel factors one sparse KKT system per interior-point iteration; ``direct_solve_method``
picks the factorisation: ``qdldl`` (a sparse LDLᵀ after an AMD ordering), ``faer`` (a
supernodal LDLᵀ, multi-threaded) or ``auto`` (Clarabel chooses). The witness-mode program of
each generated case (seed 0) is assembled once, then solved with each method in turns
(A B C A B C ...) in one process, so that every method sees the same load; the medians of
the solver's own time, the iterations and the objectives are written as JSON. The choice
made from this is :data:`stldecomp.conic.KKT_SOLVER` (docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .cases import BENCH_SEED, PAPER_EXAMPLE
from .suite import RESULTS_DIR, machine_info

__all__ = ["capture_program", "main", "measure_methods"]

METHODS: tuple[str, ...] = ("qdldl", "faer", "auto")


def capture_program(agents: int, dim: int, method: str = "coupled"):  # -> StandardForm
    """The standard form of the largest conic program ``decompose(method=...)`` assembles on
    the case (``agents`` 0: the paper example). On the two-stage path that is the whole
    restricted program, of which Clarabel sees the independent batches (:mod:`stldecomp.
    decomposition.blocks`; the largest batch is most of it)."""
    from stldecomp import conic, decompose, load_scenario
    from stldecomp.generate import generate_scenario

    forms = []
    original = conic.ConicProgram.standard_form

    def keep(self):  # type: ignore[no-untyped-def]
        form = original(self)
        forms.append(form)
        return form

    conic.ConicProgram.standard_form = keep  # type: ignore[method-assign]
    try:
        scenario = (load_scenario(PAPER_EXAMPLE) if agents == 0 else
                    generate_scenario(agents, dim=dim, seed=BENCH_SEED))
        decompose(scenario, method=method)  # type: ignore[arg-type]
    finally:
        conic.ConicProgram.standard_form = original  # type: ignore[method-assign]
    return max(forms, key=lambda f: f.A.nnz)


def measure_methods(form: Any, repeats: int, methods: Sequence[str] = METHODS) -> dict[str, Any]:
    """Solve ``form`` with each KKT method ``repeats`` times, in turns."""
    from stldecomp.conic import solve_standard_form

    samples: dict[str, list[dict[str, float]]] = {m: [] for m in methods}
    for _ in range(repeats):
        for method in methods:
            t0, c0 = time.perf_counter(), time.process_time()
            sol = solve_standard_form(form, kkt=method)
            samples[method].append({"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0,
                                    "solver": float(sol.solve_time), "iterations": int(sol.iterations),
                                    "objective": float(sol.objective), "solved": bool(sol.solved)})
    return {m: {"samples": s, "median_wall": statistics.median(x["wall"] for x in s),
                "median_cpu": statistics.median(x["cpu"] for x in s)} for m, s in samples.items()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.kkt", description=__doc__)
    parser.add_argument("--cases", default="1000x2,1000x3,3000x3",
                        help="comma-separated AGENTSxDIM or 'paper' (default 1000x2,1000x3,3000x3)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--method", choices=("coupled", "two-stage"), default="coupled",
                        help="which path's program to measure (decompose's method)")
    parser.add_argument("--out", default=str(RESULTS_DIR / "kkt_solvers.json"))
    args = parser.parse_args(argv)
    report: dict[str, Any] = {"machine": machine_info(), "cases": []}
    for spec in args.cases.split(","):
        agents, dim = (0, 2) if spec == "paper" else (int(v) for v in spec.split("x"))
        form = capture_program(agents, dim, args.method)
        big = agents >= 3000
        result = measure_methods(form, 1 if big else args.repeats if agents else 20 * args.repeats,
                                 ("qdldl", "auto") if big else METHODS)
        entry = {"agents": agents, "dim": dim, "method": args.method, "rows": int(form.A.shape[0]),
                 "vars": int(form.A.shape[1]),
                 "nnz": int(form.A.nnz), "methods": result}
        report["cases"].append(entry)
        line = ", ".join(f"{m} {r['median_wall']:.2f} s wall / {r['median_cpu']:.2f} s CPU"
                         for m, r in result.items())
        print(f"{agents} agents {dim}-D ({entry['rows']} rows, nnz {entry['nnz']}): {line}", flush=True)
    Path(args.out).write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
