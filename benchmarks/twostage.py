"""The two-stage certified solve on generated cases: how often it certifies, what it costs.

``python -m benchmarks.twostage [--sizes 10 30 ...] [--seeds ...] [--out FILE] [--markdown FILE]``

For every generated case (``generate_scenario(N, dim, seed, cycles=seed odd)``; seeds 101-104
by default, which the method was not tuned on) in one process, in turns:

* ``decompose(method="two-stage")``: the path taken (``info.method``: unlinked, linked or the
  fall-back to the coupled program), CPU time, objective, lower bound, verified;
* ``decompose(method="coupled")``: CPU time and objective (today's program);
* the restricted program with its blocks *unlinked first* (:func:`solve_two_stage` with
  ``strategy="rounds"``): whether the unlinked answer keeps the speed between blocks, how
  many links and rounds it needed and its CPU time;
* the common depth of the plans the controller could get: the two-stage witness, the coupled
  witness and (up to :data:`DEEPEST_MAX_AGENTS` agents) the deepest plan on ψ̄.

``--pool`` also solves the batches of the two stages of the largest case with a 2-process pool
(:class:`concurrent.futures.ProcessPoolExecutor`) against one after the other in this
process (item 2 of issue 15). Results: ``benchmarks/results/twostage.json``.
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

__all__ = ["main", "measure_case", "measure_pool", "run"]

SIZES: tuple[int, ...] = (10, 30, 100, 300, 1000)
DIMS: tuple[int, ...] = (2, 3)
#: Not the seeds the method was developed on (0-5, 11, 21-24).
SEEDS: tuple[int, ...] = (101, 102, 103, 104)
#: The deepest plan (one more program as large as the coupled one) is measured up to here.
DEEPEST_MAX_AGENTS: int = 300


def _cpu(fn: Any) -> tuple[Any, float]:
    t = time.process_time()
    out = fn()
    return out, time.process_time() - t


def measure_case(agents: int, dim: int, seed: int) -> dict[str, Any]:
    """One case: the three solves in turns (module docstring)."""
    from stldecomp import decompose
    from stldecomp.decomposition import plan as paths_of
    from stldecomp.decomposition import reference_plan
    from stldecomp.decomposition.scaling import scale_scenario, unit_of
    from stldecomp.decomposition.twostage import solve_two_stage
    from stldecomp.generate import generate_scenario

    s = generate_scenario(agents, dim=dim, seed=seed, cycles=seed % 2 == 1)
    row: dict[str, Any] = {"case": s.name, "agents": agents, "dim": dim, "seed": seed,
                           "cycles": seed % 2 == 1}
    two, two_cpu = _cpu(lambda: decompose(s, method="two-stage"))
    one, one_cpu = _cpu(lambda: decompose(s, method="coupled"))
    unit = unit_of(s)
    work = s if unit == 1.0 else scale_scenario(s, 1.0 / unit)
    paths = paths_of(work)
    unlinked, unlinked_cpu = _cpu(lambda: solve_two_stage(work, paths, strategy="rounds"))
    row.update(
        subtasks=len(two.subtasks), method=two.info.method, certified=two.info.certified,
        verified=bool(two.verdict.ok), two_stage_cpu_s=two_cpu, coupled_cpu_s=one_cpu,
        cpu_ratio=two_cpu / one_cpu if one_cpu > 0 else None,
        two_stage_solve_s=two.timings["solve"], coupled_solve_s=one.timings["solve"],
        objective=two.objective, coupled_objective=one.objective, lower_bound=two.info.lower_bound,
        objective_rel_diff=(two.objective - one.objective) / abs(one.objective),
        unlinked_path=unlinked.path, unlinked_links=unlinked.links, unlinked_rounds=unlinked.rounds,
        unlinked_reason=unlinked.reason, unlinked_cpu_s=unlinked_cpu,
        two_stage_plan_depth=two.plan.depth if two.plan is not None else None,
        coupled_plan_depth=one.plan.depth if one.plan is not None else None,
    )
    if agents <= DEEPEST_MAX_AGENTS:
        deepest = reference_plan(two.scenario)
        row["deepest_plan_depth"] = deepest.depth if deepest is not None else None
    return row


def measure_pool(agents: int, dim: int, seed: int, repeats: int = 2) -> dict[str, Any]:
    """The batches of both stages solved one after the other and with a 2-process pool."""
    from concurrent.futures import ProcessPoolExecutor

    import numpy as np

    from stldecomp.decomposition import plan as paths_of
    from stldecomp.decomposition.blocks import solve_in_blocks
    from stldecomp.decomposition.clarabel_backend import to_conic
    from stldecomp.decomposition.links import add_range_relations
    from stldecomp.decomposition.problem import build_problem, subtask_scales
    from stldecomp.decomposition.witness import (
        add_block_links,
        add_witness_constraints,
        block_links,
    )
    from stldecomp.generate import generate_scenario

    s = generate_scenario(agents, dim=dim, seed=seed, cycles=seed % 2 == 1)
    paths = paths_of(s)
    bound = build_problem(s, paths)
    add_range_relations(bound)
    restricted = build_problem(s, paths)
    layout = add_witness_constraints(restricted, held=True, extra=add_range_relations(restricted))
    add_block_links(restricted, layout, block_links(layout))
    out: dict[str, Any] = {"case": s.name, "agents": agents, "dim": dim, "seed": seed, "stages": {}}
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(abs, [1, 2]))  # start the workers outside the measurement
        for name, problem in (("lower bound", bound), ("restricted, linked", restricted)):
            prog, tau = to_conic(problem)
            form = prog.standard_form()
            typical = np.zeros(form.num_vars)
            typical[tau] = subtask_scales(problem)
            seq, par = [], []
            for _ in range(repeats):  # in turns
                t = time.perf_counter()
                a = solve_in_blocks(form, typical)
                seq.append(time.perf_counter() - t)
                t = time.perf_counter()
                b = solve_in_blocks(form, typical, executor=pool)
                par.append(time.perf_counter() - t)
            out["stages"][name] = {
                "components": a.components, "batches": a.calls,
                "sequential_s": statistics.median(seq), "pool_s": statistics.median(par),
                "speedup": statistics.median(seq) / statistics.median(par),
                "same_objective": bool(abs(a.objective - b.objective) <= 1e-9 * max(1.0, abs(a.objective))),
            }
    return out


def run(sizes: Sequence[int] = SIZES, dims: Sequence[int] = DIMS, seeds: Sequence[int] = SEEDS,
        pool: bool = False, log: bool = True) -> dict[str, Any]:
    started = time.perf_counter()
    rows = []
    for n in sizes:
        for dim in dims:
            for seed in seeds:
                row = measure_case(n, dim, seed)
                rows.append(row)
                if log:
                    print({k: row[k] for k in ("case", "method", "unlinked_path", "cpu_ratio",
                                               "objective_rel_diff")}, flush=True)
    data: dict[str, Any] = {"machine": machine_info(), "rows": rows, "summary": summarise(rows)}
    if pool:
        data["pool"] = measure_pool(max(sizes), max(dims), seeds[0])
    data["seconds"] = time.perf_counter() - started
    return data


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """How often each path was taken, per (agents, dim) and overall, and what it cost."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(f"{r['agents']}-{r['dim']}d", []).append(r)
    groups["all"] = list(rows)
    out = {}
    for key, rs in groups.items():
        fallback = [r for r in rs if "fall-back" in r["method"]]
        out[key] = {
            "cases": len(rs),
            "certified": sum(bool(r["certified"]) for r in rs),
            "verified": sum(bool(r["verified"]) for r in rs),
            "unlinked_certified": sum(r["unlinked_path"] == "unlinked" for r in rs),
            "unlinked_then_linked": sum(r["unlinked_path"] == "linked" for r in rs),
            "fallback": len(fallback),
            "median_cpu_ratio": statistics.median(r["cpu_ratio"] for r in rs),
            "fallback_median_cpu_ratio": (statistics.median(r["cpu_ratio"] for r in fallback)
                                          if fallback else None),
            "max_objective_rel_diff": max(abs(r["objective_rel_diff"]) for r in rs),
        }
    return out


def format_tables(data: dict[str, Any]) -> str:
    lines = [("| agents | dim | cases | certified (two-stage) | of them unlinked first | fall-back | "
              "verified | two-stage / coupled CPU (median) | fall-back's CPU ratio | max rel. objective diff |"),
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for key, g in data["summary"].items():
        agents, dim = (key.split("-") + [""])[:2] if key != "all" else ("all", "")
        fb = g["fallback_median_cpu_ratio"]
        lines.append(f"| {agents} | {dim} | {g['cases']} | {g['certified']} | {g['unlinked_certified']} | "
                     f"{g['fallback']} | {g['verified']} | {g['median_cpu_ratio']:.2f} | "
                     f"{'' if fb is None else f'{fb:.2f}'} | {g['max_objective_rel_diff']:.1e} |")
    pool = data.get("pool")
    if pool:
        lines += ["", f"Batches solved one after the other vs a 2-process pool ({pool['case']}):", "",
                  "| stage | components | batches | sequential s | pool s | speed-up |", "|---|---:|---:|---:|---:|---:|"]
        for name, st in pool["stages"].items():
            lines.append(f"| {name} | {st['components']} | {st['batches']} | {st['sequential_s']:.3f} | "
                         f"{st['pool_s']:.3f} | {st['speedup']:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.twostage", description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--dims", type=int, nargs="+", default=list(DIMS))
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--pool", action="store_true", help="also measure a 2-process pool")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR / "twostage.json")
    parser.add_argument("--markdown", type=Path, default=None, help="print the tables of a result file")
    args = parser.parse_args(argv)
    if args.markdown is not None:
        print(format_tables(json.loads(args.markdown.read_text())))
        return 0
    data = run(args.sizes, args.dims, args.seeds, pool=args.pool)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1, default=float) + "\n")
    print(format_tables(data))
    print(f"wrote {args.out} ({data['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
