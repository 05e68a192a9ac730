"""One measurement in a fresh process: ``python -m benchmarks.worker CASE_JSON BACKEND``.

Prints one JSON object on stdout: the case's timings (one sample per measured run), the
medians, the objective and solver report, sizes, and the process's peak resident set size
(``resource.getrusage(...).ru_maxrss``). Peak RSS is taken in a process of its own so that it
is the peak of this case and backend only; it includes the interpreter and the imported
libraries (``baseline_rss_mib``, measured after the imports and the scenario, says how much).
tracemalloc is not used: it slows every allocation down and does not see the memory that
Clarabel (Rust) and IPOPT (C++) allocate outside Python's allocator.
"""

from __future__ import annotations

import json
import resource
import statistics
import sys
import time
import traceback
from typing import Any

from .cases import BENCH_SEED, PAPER_EXAMPLE, ROUND_PAUSE_S, Case

__all__ = ["build_scenario", "measure", "peak_rss_mib"]

#: The phases reported for a decomposition, as in ``Decomposition.timings``.
PHASES: tuple[str, ...] = ("build", "solve", "result", "plan", "verify", "total", "solver", "wall", "cpu")


def peak_rss_mib() -> float:
    """This process's peak resident set size so far, in MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def build_scenario(case: Case):  # -> Scenario, imported lazily
    """The case's scenario: the shipped paper example or a generated one (seed BENCH_SEED)."""
    if case.agents is None:
        from stldecomp import load_scenario

        return load_scenario(PAPER_EXAMPLE)
    from stldecomp.generate import generate_scenario

    return generate_scenario(case.agents, dim=case.dim, seed=BENCH_SEED, cycles=case.cycles)


def _decompose_once(scenario, case: Case, backend: str) -> tuple[dict[str, float], Any]:
    from stldecomp import decompose

    t0, c0 = time.perf_counter(), time.process_time()
    d = decompose(scenario, backend=backend, conflicts=case.conflicts)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sample = {k: float(v) for k, v in d.timings.items()}
    sample["wall"] = wall
    sample["cpu"] = cpu  # CPU time of this process: less sensitive to other load than wall time
    return sample, d


def _median(samples: list[dict[str, float]]) -> dict[str, float]:
    keys = [k for k in PHASES if all(k in s for s in samples)]
    return {k: statistics.median(s[k] for s in samples) for k in keys}


def _measure_decompose(case: Case, backend: str) -> dict[str, Any]:
    t0 = time.perf_counter()
    scenario = build_scenario(case)
    generate_s = time.perf_counter() - t0
    warmup, repeats = case.runs(backend)
    if warmup == 0:
        from stldecomp import load_scenario

        _decompose_once(load_scenario(PAPER_EXAMPLE), Case("warmup", "decompose"), backend)
    baseline = peak_rss_mib()
    for _ in range(warmup):
        _decompose_once(scenario, case, backend)
    samples, d = [], None
    rounds: list[dict[str, float]] = []
    for r in range(max(case.rounds, 1)):
        if r:
            time.sleep(ROUND_PAUSE_S)
        chunk = []
        for _ in range(repeats):
            sample, d = _decompose_once(scenario, case, backend)
            chunk.append(sample)
        samples += chunk
        rounds.append(_median(chunk))
    assert d is not None
    info = d.info
    # one round: the median of its runs; several: the median of the rounds' medians
    median = rounds[0] if len(rounds) == 1 else {k: statistics.median(rd[k] for rd in rounds) for k in rounds[0]}
    return {
        "samples": samples,
        "median": median,
        "round_medians": rounds,
        "objective": float(d.objective),
        "status": str(d.status),
        "duality_gap": float(info.get("duality_gap", float("nan"))),
        "iterations": int(info.get("iterations", 0)),
        "verified": bool(d.verdict.ok),
        "method": str(info.method),  # coupled, two-stage (unlinked/linked) or its fall-back
        "certified": bool(info.certified),
        "tasks": len(scenario.tasks),
        "tasks_to_decompose": len(d.paths),
        "subtasks": len(d.subtasks),
        "communication_edges": len(scenario.communication),
        "generate_s": generate_s,
        "baseline_rss_mib": baseline,
    }


def _measure_simulate(case: Case, backend: str) -> dict[str, Any]:
    """The closed loop of :func:`stldecomp.simulate` on the decomposed scenario.

    The decomposition is made once, outside the timing. The rate compared with the target is
    the simulator's own agent-steps per second of the control loop (one agent's input at one
    step); the QPs actually solved per second are reported apart (an agent-step whose nominal
    input satisfies every constraint solves none), and the wall-clock rate of the whole call
    (with the robustness evaluation of ψ and ψ̄) next to them.
    """
    import stldecomp
    from stldecomp import decompose

    scenario = build_scenario(case)
    d = decompose(scenario, backend=backend, conflicts=case.conflicts)
    kwargs = {k: v for k, v in (("t_end", case.t_end), ("dt", case.dt)) if v is not None}
    baseline = peak_rss_mib()
    samples = []
    result = None
    for run in range(case.warmup + case.repeats):
        t0 = time.perf_counter()
        result = stldecomp.simulate(scenario, decomposition=d, quiet=True, **kwargs)
        wall = time.perf_counter() - t0
        if run >= case.warmup:
            m = result.metrics
            samples.append({"wall": wall, "control": float(m.control_time),
                            "agent_steps_per_s": float(m.agent_steps_per_second),
                            "qp_solves_per_s": float(m.qp_solves / m.control_time)
                            if m.control_time > 0 else None})
    assert result is not None
    m = result.metrics
    wall = statistics.median(s["wall"] for s in samples)
    return {
        "samples": samples,
        "median": {"wall": wall, "control": statistics.median(s["control"] for s in samples)},
        "steps": int(m.steps),
        "dt": float(m.dt),
        "t_end": float(m.t_end),
        "agents": len(scenario.agents),
        "agent_steps": int(m.agent_steps),
        "qp_solves": int(m.qp_solves),
        "agent_steps_per_s": statistics.median(s["agent_steps_per_s"] for s in samples),
        "qp_solves_per_s": statistics.median(s["qp_solves_per_s"] or 0.0 for s in samples),
        "agent_steps_per_s_wall": m.agent_steps / wall if wall > 0 else None,
        "rho_psi": float(m.rho_psi),
        "max_slack": float(m.max_slack),
        "slack_steps": int(m.slack_steps),
        "qp_failures": int(m.qp_failures),
        "tasks": len(scenario.tasks),
        "subtasks": len(d.subtasks),
        "baseline_rss_mib": baseline,
    }


#: Rounds of the interleaved comparison in :func:`_measure_file_parts`.
FILE_ROUNDS: int = 5


def _measure_file_parts(case: Case) -> dict[str, Any]:
    """What ``stldecomp decompose FILE -o OUT`` spends its CPU time on, and whether a scenario
    read from the file costs more to decompose than the same scenario made in memory.

    First the command's phases in a fresh process, as the command runs them: start-up (the
    interpreter and the worker itself), importing the command's modules, reading the file,
    the decomposition (cold: it imports the solver stack on its first call), writing ψ̄.
    Then :data:`FILE_ROUNDS` rounds, each decomposing a freshly generated scenario (seed
    BENCH_SEED, what the in-process case measures) and the file read afresh, in turns in this
    one process: both first decompositions of new predicate objects, so that what a file's
    sets cost beyond the generator's (which carry facts over from their shapes) shows, under
    the same load. The two alternate which goes first, and the ratio is the median of the
    rounds' ratios (each pair is measured a few seconds apart, so a change of the shared
    host's speed between rounds cancels; a ratio of the medians of 3 rounds read 1.23 once
    where paired runs gave 0.96-1.06). ``case.argv`` is (scenario file, output file).
    """
    phases: dict[str, float] = {"start-up": time.process_time()}
    last = time.process_time()

    def lap(name: str) -> None:
        nonlocal last
        now = time.process_time()
        phases[name] = now - last
        last = now

    import stldecomp.cli  # noqa: F401 - what the command imports before it reads
    from stldecomp import decompose, load_scenario

    lap("import")
    scenario = load_scenario(case.argv[0])
    lap("read")
    result = decompose(scenario)
    lap("decompose (cold)")
    result.save(case.argv[1])
    lap("write")
    generated: list[float] = []
    read: list[float] = []
    pair: list[tuple[Any, list[float]]] = [(build_scenario, generated),
                                           (lambda _: load_scenario(case.argv[0]), read)]
    for r in range(FILE_ROUNDS):
        for source, samples in (pair if r % 2 == 0 else pair[::-1]):
            fresh = source(case)
            c0 = time.process_time()
            decompose(fresh)
            samples.append(time.process_time() - c0)
    return {"cpu": phases, "verified": bool(result.verdict.ok),
            "decompose_generated": generated, "decompose_read": read,
            "read_over_generated": statistics.median(b / a for a, b in zip(generated, read))}


def _plain(value: Any) -> Any:
    try:
        json.dumps(value)
        return value
    except TypeError:
        return str(value)


def measure(case: Case, backend: str) -> dict[str, Any]:
    """Run ``case`` on ``backend`` in this process and return its JSON-ready result."""
    try:
        if case.kind == "decompose":
            out = _measure_decompose(case, backend)
        elif case.kind == "simulate":
            out = _measure_simulate(case, backend)
        elif case.kind == "file-parts":
            out = _measure_file_parts(case)
        else:
            raise ValueError(f"case kind {case.kind!r} is not measured by a worker")
        out["ok"] = True
    except Exception as exc:  # noqa: BLE001 - reported, not hidden: the suite prints it
        out = {"ok": False, "error": f"{type(exc).__name__}: {exc}".strip(),
               "traceback": traceback.format_exc(limit=6)}
    out["peak_rss_mib"] = peak_rss_mib()
    out["case"] = case.name
    out["backend"] = backend
    return out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m benchmarks.worker CASE_JSON BACKEND", file=sys.stderr)
        return 2
    result = measure(Case.from_dict(json.loads(args[0])), args[1])
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
