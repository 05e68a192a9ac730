"""Re-decomposition after one link loss vs a full decomposition (issue 11, docs/communication.md).

For generated teams of 100 and 1,000 agents (2-D, seed 0): decompose ψ fully, drop the
relied-on link that carries the most sub-tasks at the start of its first task's interval,
and re-decompose from there (:func:`stldecomp.replanning.redecompose`: the affected tasks
only, the other chains kept, verified against the remaining ψ). The states at the loss are
the decomposition's plan at that instant: where agents that track the plan are (the witness
controller's tracking error is below the plan's depth; docs/control.md). Two ways are timed:

* ``redecompose_s``: with the running plan (what ``simulate`` passes), so the affected tasks
  get boxes that plan satisfies and it certifies the new ψ̄ (``swap_on_plan``);
* ``program_s``: without it, the restricted program with a witness and a plan of the whole
  remaining ψ̄ (the fallback, and what was measured before).

Times are medians of ``--repeat`` runs (default 3) after one warm-up, wall clock and process
CPU time (the CPU time is less sensitive to other jobs on a shared machine), with the full
decomposition's beside them, the three measured in turn in each round so that a change of
load on a shared machine affects them alike (``redecompose_first_s``: the warm-up itself, the
first call on that ψ̄); the load average is recorded before and after the run; every re-decomposition is checked once more by the whole
verifier (``full_verify_ok``: :func:`stldecomp.verify` of the new ψ̄ against the remaining ψ,
less any task it names as impossible, with its certificate, not timed).

    python -m benchmarks.redecompose [--agents 100 1000] [--repeat 3] [-o FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

from stldecomp import decompose, verify
from stldecomp.communication import Communication, LinkEvent
from stldecomp.generate import generate_scenario
from stldecomp.replanning import redecompose, remaining_at
from stldecomp.scenario import edge_key

from .suite import machine_info

RESULTS = Path(__file__).resolve().parent / "results" / "redecompose.json"


def _timed(call):  # type: ignore[no-untyped-def]
    """(result, wall s, CPU s) of one call."""
    started, started_cpu = time.perf_counter(), time.process_time()
    out = call()
    return out, time.perf_counter() - started, time.process_time() - started_cpu


def _case(agents: int, repeat: int) -> dict[str, Any]:
    s = generate_scenario(agents, dim=2, seed=0)
    d = decompose(s)  # the warm-up; the ψ̄ and plan every re-decomposition starts from
    load = Counter(edge_key(*t.edge) for t in d.subtasks)
    link, carried = load.most_common(1)[0]
    t0 = min(t.interval[0] for t in d.subtasks if edge_key(*t.edge) == link)
    t0 = max(t0, 1e-3)
    i, j = tuple(link)
    lossy = replace(s, network=Communication(edges=s.communication, events=(LinkEvent(t0, drop=((i, j),)),)))
    assert d.plan is not None
    x = {a: tuple(float(v) for v in p) for a, p in zip(d.plan.agents, d.plan.position(t0))}
    red, first_s, _ = _timed(lambda: redecompose(lossy, d.scenario, t0, x, plan=d.plan))  # warm-up
    _timed(lambda: redecompose(lossy, d.scenario, t0, x, plan=None))
    # Interleaved, so that other jobs on a shared machine slow all three alike.
    full, full_cpu, runs, cpu, program = [], [], [], [], []
    for _ in range(repeat):
        _, wall, used = _timed(lambda: decompose(s))
        full.append(wall)
        full_cpu.append(used)
        red, wall, used = _timed(lambda: redecompose(lossy, d.scenario, t0, x, plan=d.plan))
        runs.append(wall)
        cpu.append(used)
        by_program, wall, _ = _timed(lambda: redecompose(lossy, d.scenario, t0, x, plan=None))
        program.append(wall)
    redo_s, redo_cpu_s, program_s = statistics.median(runs), statistics.median(cpu), statistics.median(program)
    full_s = statistics.median(full)
    rest = remaining_at(lossy, t0, x)
    failed = {f for f, _ in red.failed}  # against the remaining ψ less the tasks named impossible
    rest = rest.with_tasks([u for u in rest.tasks if u.id not in failed]) if failed else rest
    whole = verify(rest, red.scenario, witness=red.plan) if red.scenario is not None else None
    return {
        "agents": agents, "tasks": len(s.tasks), "subtasks": len(d.subtasks),
        "link": [i, j], "subtasks_on_link": carried, "t0": t0,
        "affected": list(red.tasks), "method": red.method, "note": red.note,
        "verified": red.verified, "full_verify_ok": bool(whole is not None and whole.ok),
        "failed": [list(f) for f in red.failed], "reason": red.reason,
        "full_s": full_s, "redecompose_s": redo_s, "ratio": redo_s / full_s,
        "full_cpu_s": statistics.median(full_cpu), "redecompose_cpu_s": redo_cpu_s,
        "cpu_ratio": redo_cpu_s / statistics.median(full_cpu), "redecompose_first_s": first_s,
        "program_s": program_s, "program_ratio": program_s / full_s,
        "program_verified": by_program.verified,
        "target_ratio": 0.10, "target_s_at_1000": 0.2,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.redecompose", description=__doc__)
    parser.add_argument("--agents", type=int, nargs="+", default=[100, 1000])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("-o", "--output", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    load_before = list(os.getloadavg())
    cases = []
    for n in args.agents:
        case = _case(n, args.repeat)
        cases.append(case)
        print(f"{n:>6} agents: full {case['full_s']:.3f} s, re-decomposition {case['redecompose_s']:.3f} s "
              f"({100 * case['ratio']:.1f} %, CPU {100 * case['cpu_ratio']:.1f} %, {case['method']}), program {case['program_s']:.3f} s "
              f"({100 * case['program_ratio']:.1f} %), affected {len(case['affected'])} task(s), "
              f"verified {case['verified']} (whole verifier: {case['full_verify_ok']})")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    machine = {**machine_info(), "load_average_before": load_before,
               "load_average": list(os.getloadavg())}
    args.output.write_text(json.dumps({"machine": machine, "cases": cases}, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
