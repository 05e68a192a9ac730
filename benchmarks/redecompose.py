"""Re-decomposition after one link loss vs a full decomposition (issue 11, docs/communication.md).

For generated teams of 100 and 1,000 agents (2-D, seed 0): decompose ψ fully, drop the
relied-on link that carries the most sub-tasks at the start of the first decomposed task's
interval, and re-decompose from there (:func:`stldecomp.replanning.redecompose`: the affected
tasks only, the other chains kept, verified against the remaining ψ). The states at the loss
are the decomposition's witness at that instant (where the witness has a point) or the
initial states. Both times are medians of ``--repeat`` runs (default 3) after one warm-up.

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

import numpy as np

from stldecomp import decompose
from stldecomp.communication import Communication, LinkEvent
from stldecomp.generate import generate_scenario
from stldecomp.replanning import redecompose
from stldecomp.scenario import edge_key

from .suite import machine_info

RESULTS = Path(__file__).resolve().parent / "results" / "redecompose.json"


def _witness_states(s, witness, t0: float) -> dict:  # type: ignore[no-untyped-def]
    """Every agent's position at t0 on the witness trajectory (straight lines from x(0))."""
    out = {}
    for a in s.agent_ids:
        points = [(0.0, np.asarray(s.agents[a], float))]
        points += [(t, np.asarray(pos[a], float)) for t, pos in sorted(witness.items()) if a in pos]
        times = [p[0] for p in points]
        k = int(np.searchsorted(times, t0, side="right"))
        if k >= len(points):
            out[a] = tuple(points[-1][1])
            continue
        (ta, xa), (tb, xb) = points[k - 1], points[k]
        w = (t0 - ta) / (tb - ta) if tb > ta else 1.0
        out[a] = tuple(xa + w * (xb - xa))
    return out


def _case(agents: int, repeat: int) -> dict[str, Any]:
    s = generate_scenario(agents, dim=2, seed=0)
    full = []
    for k in range(repeat + 1):
        started = time.perf_counter()
        d = decompose(s)
        if k:
            full.append(time.perf_counter() - started)
    load = Counter(edge_key(*t.edge) for t in d.subtasks)
    link, carried = load.most_common(1)[0]
    t0 = min(t.interval[0] for t in d.subtasks if edge_key(*t.edge) == link)
    t0 = max(t0, 1e-3)
    i, j = tuple(link)
    lossy = replace(s, network=Communication(edges=s.communication, events=(LinkEvent(t0, drop=((i, j),)),)))
    x = _witness_states(s, d.witness or {}, t0)
    redo = []
    for k in range(repeat + 1):
        started = time.perf_counter()
        red = redecompose(lossy, d.scenario, t0, x)
        if k:
            redo.append(time.perf_counter() - started)
    full_s, redo_s = statistics.median(full), statistics.median(redo)
    return {
        "agents": agents, "tasks": len(s.tasks), "subtasks": len(d.subtasks),
        "link": [i, j], "subtasks_on_link": carried, "t0": t0,
        "affected": list(red.tasks), "verified": red.verified,
        "failed": [list(f) for f in red.failed], "reason": red.reason,
        "full_s": full_s, "redecompose_s": redo_s, "ratio": redo_s / full_s,
        "target_ratio": 0.10, "target_s_at_1000": 0.2,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.redecompose", description=__doc__)
    parser.add_argument("--agents", type=int, nargs="+", default=[100, 1000])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("-o", "--output", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    cases = []
    for n in args.agents:
        case = _case(n, args.repeat)
        cases.append(case)
        print(f"{n:>6} agents: full {case['full_s']:.3f} s, re-decomposition {case['redecompose_s']:.3f} s "
              f"({100 * case['ratio']:.1f} %), affected {len(case['affected'])} task(s), "
              f"verified {case['verified']}")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    machine = {**machine_info(), "load_average": list(os.getloadavg())}
    args.output.write_text(json.dumps({"machine": machine, "cases": cases}, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
