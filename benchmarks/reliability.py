"""``check`` and ``verify`` on many tasks on one edge (issue 13: near-linear, 10,000 tasks <= 5 s).

:func:`many_tasks` builds ``count`` tasks on the one communication edge of a two-agent team:
G and F, balls, boxes and polytopes, in both orientations, whose sets share a point; the
number of tasks is the only thing that grows. Each size is timed (median of ``--repeat``
runs after one warm-up) for :func:`stldecomp.check` and for :func:`stldecomp.verify` of the
scenario against itself, and the fitted exponent of time vs tasks is printed.

    python -m benchmarks.reliability [--tasks 1000 3000 10000] [--repeat 3] [-o FILE]

The tests count the work instead (tests/test_reliability.py): no pair of sets is examined,
and one membership constraint per task is written.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from stldecomp import Always, Ball, Box, Eventually, Polytope, Scenario, Task, check, verify

#: The bound of issue 13 for 10,000 tasks on one edge, in seconds (check and verify each).
TARGET_SECONDS: float = 5.0


def many_tasks(count: int, seed: int = 0) -> Scenario:
    """``count`` tasks on edge (1, 2), G and F, balls, boxes and polytopes, a quarter of them
    written on (2, 1) with the mirrored set, all containing the relative state (5, 0)."""
    rng = np.random.default_rng(seed)
    tasks = []
    for k in range(count):
        c = rng.uniform(-1, 1, 2) + np.array([5.0, 0.0])
        a = float(rng.uniform(0, 10))
        b = a + float(rng.uniform(0, 5))
        op = Always(a, b) if k % 2 else Eventually(a, b)
        kind = k % 3
        pred = (Ball(c, 2.0) if kind == 0 else Box(c, (3.0, 3.0)) if kind == 1 else
                Polytope([[1, 0], [-1, 0], [0, 1], [0, -1]],
                         [c[0] + 1.5, -c[0] + 1.5, c[1] + 1.5, -c[1] + 1.5]))
        edge = (1, 2) if k % 4 else (2, 1)
        tasks.append(Task(op, pred if k % 4 else pred.flip(), edge=edge, id=f"t{k}"))
    return Scenario("many", 2, {1: (0, 0), 2: (5, 0)}, ((1, 2),), tuple(tasks))


def _median_time(run: Any, repeat: int) -> float:
    run()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.reliability", description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, nargs="+", default=[1000, 3000, 10000])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("-o", "--out", default=str(Path(__file__).parent / "results" / "reliability.json"))
    args = parser.parse_args(argv)
    rows = []
    for count in args.tasks:
        s = many_tasks(count)
        t_check = _median_time(lambda s=s: check(s), args.repeat)
        t_verify = _median_time(lambda s=s: verify(s, s), args.repeat)
        rows.append({"tasks": count, "check_s": t_check, "verify_s": t_verify})
        print(f"{count:>7} tasks on one edge: check {t_check:7.3f} s, verify {t_verify:7.3f} s", flush=True)
    if len(rows) >= 2:
        x = np.log([r["tasks"] for r in rows])
        for key in ("check_s", "verify_s"):
            slope = float(np.polyfit(x, np.log([r[key] for r in rows]), 1)[0])
            print(f"fitted exponent of {key[:-2]} time vs tasks: {slope:.2f}")
    largest = rows[-1]
    verdict = {k: largest[k] <= TARGET_SECONDS for k in ("check_s", "verify_s")}
    print(f"target (issue 13): {largest['tasks']} tasks <= {TARGET_SECONDS:g} s: "
          + ", ".join(f"{k[:-2]} {'met' if v else 'missed'}" for k, v in verdict.items()))
    report = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
              "cores": __import__("os").cpu_count(), "rows": rows, "target_seconds": TARGET_SECONDS,
              "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0 if all(verdict.values()) and not any(math.isnan(r["check_s"]) for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
