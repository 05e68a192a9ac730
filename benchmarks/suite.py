"""The benchmark suite: run the cases, fit the growth exponent, compare with the targets.

:func:`run_suite` runs every case of :func:`~.cases.full_cases` (or only the smallest with
``quick=True``), each backend in a fresh process (:mod:`.worker`), prints a table and a
comparison with the targets of issues 5 and 15, and writes everything as JSON.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from .cases import (
    BENCH_SEED,
    CASE_TIMEOUT,
    IPOPT_MAX_SUBTASKS,
    IPOPT_TIMEOUT,
    PAPER_EXAMPLE,
    ROUND_PAUSE_S,
    Case,
    full_cases,
    quick_cases,
)

__all__ = [
    "RESULTS_DIR",
    "TARGETS",
    "Target",
    "default_output",
    "evaluate_targets",
    "fit_exponent",
    "format_table",
    "machine_info",
    "markdown_report",
    "run_suite",
]

#: Where the committed results live, one JSON file per machine.
RESULTS_DIR: Path = Path(__file__).resolve().parent / "results"
#: The repository root (the worker processes run from here).
ROOT: Path = Path(__file__).resolve().parent.parent
#: Libraries whose versions are recorded with the results.
LIBRARIES: tuple[str, ...] = ("stldecomp", "numpy", "scipy", "clarabel", "casadi", "cvxpy",
                              "networkx", "qpsolvers", "daqp", "quadprog", "pydantic", "pyyaml")
#: Cases whose points enter the fitted growth exponent are the generated ones with at least
#: this many agents (smaller ones are dominated by fixed per-call costs).
FIT_MIN_AGENTS: int = 100


@dataclass(frozen=True)
class Target:
    """A target of issues 5 and 15: ``measured <= bound`` (``upper``) or ``measured >= bound``."""

    name: str
    bound: float
    unit: str
    upper: bool = True


#: The targets of issue 5 (tightened by issue 15: 2-D, `check`), on a 2-core machine, in-process
#: medians unless a whole process is named.
TARGETS: dict[str, Target] = {
    "paper_total": Target("paper example with conflicts (witness), build+solve+verify", 0.005, "s"),
    "paper_speedup": Target("paper example: IPOPT total / default total", 10.0, "x", upper=False),
    "total_1000_2d": Target("1,000 agents 2-D, total", 1.5, "s"),
    "total_1000_3d": Target("1,000 agents 3-D, total", 2.0, "s"),
    "total_10000_2d": Target("10,000 agents 2-D, total", 20.0, "s"),
    "total_10000_3d": Target("10,000 agents 3-D, total", 30.0, "s"),
    "memory_10000_2d": Target("10,000 agents 2-D, peak RSS", 4096.0, "MiB"),
    "memory_10000_3d": Target("10,000 agents 3-D, peak RSS", 4096.0, "MiB"),
    # "close to linearly": an exponent of at most 1.2 on the series of >= 100 agents.
    "exponent_2d": Target("total time vs sub-tasks, fitted exponent, 2-D (>= 100 agents)", 1.2, ""),
    "exponent_3d": Target("total time vs sub-tasks, fitted exponent, 3-D (>= 100 agents)", 1.2, ""),
    "simulation": Target("simulation of the 100-agent scenario, agent-steps per second",
                         100_000.0, "1/s", upper=False),
    "simulation_1000": Target("simulation of the 1,000-agent scenario, agent-steps per second",
                              100_000.0, "1/s", upper=False),
    "cli_help": Target("`stldecomp --help`, whole process", 0.5, "s"),
    # CPU time of the process: at least its wall time on an idle machine (numpy's BLAS threads
    # add theirs), and on a shared one the part of the wall time that is the command's own.
    "cli_check": Target("`stldecomp check` on the paper example, whole process, CPU time", 0.3, "s"),
    # issue 15 item 4: the command line costs what the in-process call costs. What item 4
    # names is the per-polytope work on a scenario read from a file (boundedness, vertices,
    # Chebyshev centres): the decomposition of the file's scenario against the generated one.
    # The whole `stldecomp decompose` process over the in-process call (once a target of 1.5x
    # here) is reported beside it in the file case's rows, with its CPU by phase: what it adds
    # is start-up and reading and writing YAML, which no in-process call does (docs/performance.md).
    "file_scenario_1000_2d": Target("decompose of the 1,000-agent 2-D scenario read from its file / "
                                    "in-process decompose of the generated one, CPU time", 1.1, "x"),
    # CPU time, as for `check`: on a shared machine the wall time is mostly waiting.
    "verify_10000_2d": Target("`stldecomp verify` of a 10,000-agent 2-D result, whole process, "
                              "CPU time", 30.0, "s"),
    "verify_memory_10000_2d": Target("`stldecomp verify` of a 10,000-agent 2-D result, peak RSS",
                                     2048.0, "MiB"),
    "verify_10000_3d": Target("`stldecomp verify` of a 10,000-agent 3-D result, whole process, "
                              "CPU time", 30.0, "s"),
    "verify_memory_10000_3d": Target("`stldecomp verify` of a 10,000-agent 3-D result, peak RSS",
                                     2048.0, "MiB"),
}


# --------------------------------------------------------------------------- machine
def _cpu_model() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or "unknown"
    match = re.search(r"^model name\s*:\s*(.+)$", text, re.MULTILINE)
    return match.group(1).strip() if match else (platform.processor() or "unknown")


def _memory_gib() -> float | None:
    try:
        text = Path("/proc/meminfo").read_text()
    except OSError:
        return None
    match = re.search(r"^MemTotal:\s*(\d+) kB", text, re.MULTILINE)
    return round(int(match.group(1)) / 2**20, 1) if match else None


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def machine_info() -> dict[str, Any]:
    """Cores, CPU model, memory, OS, Python and library versions of this machine."""
    versions = {}
    for lib in LIBRARIES:
        try:
            versions[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            versions[lib] = None
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count()
    return {
        "cpu_model": _cpu_model(),
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "memory_gib": _memory_gib(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "libraries": versions,
        "git_commit": _git_commit(),
    }


def default_output(machine: dict[str, Any] | None = None) -> Path:
    """``benchmarks/results/<cpu-model>-<cores>cores.json`` for this machine."""
    info = machine or machine_info()
    slug = re.sub(r"\(r\)|\(tm\)|cpu|@.*$", "", str(info["cpu_model"]).lower())
    slug = re.sub(r"[^a-z0-9]+", "-", slug).strip("-") or "machine"
    return RESULTS_DIR / f"{slug}-{info['cores']}cores.json"


def _load() -> list[float] | None:
    """The 1, 5 and 15-minute load averages: other work on the machine skews the timings."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover - not available
        return None


# ------------------------------------------------------------------------- running
def _run_worker(case: Case, backend: str, timeout: float) -> dict[str, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    cmd = [sys.executable, "-m", "benchmarks.worker", json.dumps(case.to_dict()), backend]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout,
                              check=False)
    except subprocess.TimeoutExpired:
        return {"ok": False, "case": case.name, "backend": backend, "timeout": True,
                "error": f"timed out after {timeout:.0f} s (warm-up and {case.repeats} repeats)"}
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        return {"ok": False, "case": case.name, "backend": backend,
                "error": f"worker exited with {proc.returncode}: {' | '.join(tail)}"}
    result = json.loads(lines[-1])
    result["process_s"] = time.perf_counter() - t0
    return result


def _skip_reason(case: Case, backend: str, done: dict[str, dict[str, Any]]) -> str | None:
    if backend != "ipopt":
        return None
    reference = done.get("clarabel", {})
    subtasks = reference.get("subtasks")
    if subtasks is not None and subtasks > IPOPT_MAX_SUBTASKS:
        return (f"skipped: {subtasks} sub-tasks > {IPOPT_MAX_SUBTASKS} (IPOPT_MAX_SUBTASKS); "
                f"CasADi/IPOPT would not finish within the suite's time budget")
    return None


def _stldecomp() -> list[str]:
    """The ``stldecomp`` console script of this interpreter's environment (as pip installed
    it), else ``python -m stldecomp.cli``. Not the first ``stldecomp`` on PATH: a version
    manager's shim there (pyenv's is a shell script) adds its own start-up to every run."""
    script = Path(sys.executable).parent / "stldecomp"
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    exe = shutil.which("stldecomp")
    return [exe] if exe else [sys.executable, "-m", "stldecomp.cli"]


def _run_cli(case: Case) -> dict[str, Any]:
    """A whole ``stldecomp`` process, ``warmup + repeats`` times, each in turn with a bare
    interpreter (``python -c pass``: the floor of any Python process under the same load).

    Wall and CPU time and peak RSS of each run (:func:`_run_command`). The processes may write
    bytecode, to a directory of their own (``PYTHONPYCACHEPREFIX``), as an installed package
    has it: a checkout run with ``PYTHONDONTWRITEBYTECODE`` would otherwise compile every
    module of the package at every start, which no user's installation does; the warm-up run
    writes it.
    """
    cmd = [*_stldecomp(), *case.argv]
    runs, floor = [], []
    with tempfile.TemporaryDirectory() as cache:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = cache
        for run in range(max(case.warmup, 1) + case.repeats):
            this = _run_command(cmd, 60.0, env)
            bare = _run_command([sys.executable, "-c", "pass"], 60.0, env)
            if run >= max(case.warmup, 1):
                runs.append(this)
                floor.append(bare)
    code = runs[-1]["exit_code"]
    return {"ok": code in (0, 1), "command": ["stldecomp", *case.argv], "exit_code": code,
            "samples": [{"wall": r["wall"], "cpu": r["cpu"], "peak_rss_mib": r["peak_rss_mib"]}
                        for r in runs],
            "median": {"wall": statistics.median(r["wall"] for r in runs),
                       "cpu": statistics.median(r["cpu"] for r in runs)},
            "floor": {"command": ["python", "-c", "pass"],
                      "wall": statistics.median(r["wall"] for r in floor),
                      "cpu": statistics.median(r["cpu"] for r in floor)}}


def _run_process(argv: Sequence[str], timeout: float = CASE_TIMEOUT) -> dict[str, Any]:
    """One whole ``stldecomp`` process: wall time, exit code and its own peak RSS (wait4)."""
    out = _run_command([*_stldecomp(), *argv], timeout)
    out["command"] = ["stldecomp", *argv]
    return out


def _run_command(cmd: Sequence[str], timeout: float = CASE_TIMEOUT,
                 env: dict[str, str] | None = None) -> dict[str, Any]:
    """One process: wall time, CPU time, exit code and its own peak RSS (wait4)."""
    with tempfile.TemporaryFile() as output:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=output, stderr=subprocess.STDOUT, env=env)
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() - t0 > timeout:
                proc.kill()
                _, status, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(0.005)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        output.seek(0)
        tail = output.read().decode("utf-8", "replace").strip().splitlines()[-2:]
    return {"command": list(cmd), "exit_code": proc.returncode, "wall": wall,
            "cpu": usage.ru_utime + usage.ru_stime, "peak_rss_mib": usage.ru_maxrss / 1024.0,
            "timed_out": wall > timeout, "tail": tail}


def _run_file_case(case: Case) -> dict[str, Any]:
    """The command-line path of a generated scenario, against the in-process call (same run).

    ``stldecomp generate`` writes the scenario, ``stldecomp decompose`` reads it and writes ψ̄,
    ``stldecomp verify`` reads both; every one a whole process (imports, reading, writing
    included). The in-process ``decompose`` of the same scenario runs in a worker next to
    them, so ``cli_over_in_process`` (CPU time of the ``decompose`` process over the CPU time
    of the in-process call) compares two numbers taken under the same load. A ``verify``
    case is the same path without the in-process call: its measurement is ``stldecomp
    verify``.
    """
    assert case.agents is not None
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        scenario, decomposed = str(Path(tmp) / "scenario.yaml"), str(Path(tmp) / "decomposed.yaml")
        out["generate"] = _run_process(["generate", "--agents", str(case.agents), "--dim",
                                        str(case.dim), "--seed", str(BENCH_SEED), "-o", scenario])
        out["decompose"] = _run_process(["decompose", scenario, "-o", decomposed])
        out["verify"] = _run_process(["verify", scenario, decomposed])
        out["file_mib"] = {"scenario": os.path.getsize(scenario) / 2**20,
                           "decomposed": os.path.getsize(decomposed) / 2**20
                           if os.path.exists(decomposed) else None}
        if case.kind == "verify":
            out["ok"] = out["decompose"]["exit_code"] == 0 and out["verify"]["exit_code"] == 0
            return out
        in_process = Case(case.name, "decompose", agents=case.agents, dim=case.dim,
                          repeats=case.repeats, warmup=case.warmup)
        out["in_process"] = _run_worker(in_process, "clarabel", CASE_TIMEOUT)
        parts = Case(case.name, "file-parts", agents=case.agents, dim=case.dim,
                     argv=(scenario, str(Path(tmp) / "parts.yaml")))
        out["parts"] = _run_worker(parts, "clarabel", CASE_TIMEOUT)
    out["ok"] = (out["decompose"]["exit_code"] == 0 and out["verify"]["exit_code"] == 0
                 and bool(out["in_process"].get("ok")) and bool(out["parts"].get("ok")))
    if out["ok"]:
        # CPU time: on a shared machine it is what the two paths cost, wall time what they waited.
        inner = out["in_process"]["median"]
        out["cli_over_in_process"] = out["decompose"]["cpu"] / inner["cpu"]
        out["cli_over_in_process_wall"] = out["decompose"]["wall"] / inner["wall"]
        # The decomposition of the file's scenario over that of the generated one (medians
        # of rounds in turns, one process): what the file path costs beyond reading and writing.
        out["file_scenario_over_in_process"] = out["parts"]["read_over_generated"]
    return out


def _phases(file: dict[str, Any]) -> str:
    """The file path's CPU time by phase (:func:`benchmarks.worker._measure_file_parts`)."""
    parts = file["parts"]
    if not parts.get("ok"):
        return "phases: " + str(parts.get("error", "failed"))[:60]
    cpu = parts["cpu"]
    text = ", ".join(f"{k} {1000 * v:.0f} ms" for k, v in cpu.items())
    ratio = parts.get("read_over_generated")
    return text + (f"; decompose of the file's scenario / of the generated one {ratio:.2f}× "
                   f"(median of {len(parts['decompose_read'])} rounds' ratios, in turns)" if ratio else "")


def run_case(case: Case) -> dict[str, Any]:
    """Measure one case on each of its backends; returns its JSON-ready record."""
    record: dict[str, Any] = {"case": case.to_dict(), "backends": {}}
    if case.kind == "cli":
        record["cli"] = _run_cli(case)
        return record
    if case.kind in ("file", "verify"):
        record["file"] = _run_file_case(case)
        return record
    if case.kind == "throughput":
        record["throughput"] = _run_throughput(case)
        return record
    done: dict[str, dict[str, Any]] = {}
    for backend in case.backends:
        reason = _skip_reason(case, backend, done)
        if reason is not None:
            done[backend] = {"ok": False, "skipped": True, "error": reason}
            continue
        timeout = IPOPT_TIMEOUT if backend == "ipopt" else CASE_TIMEOUT
        done[backend] = _run_worker(case, backend, timeout)
    record["backends"] = done
    a, b = done.get("clarabel", {}), done.get("ipopt", {})
    if a.get("ok") and b.get("ok"):
        record["ratio"] = {k: b["median"][k] / a["median"][k]
                           for k in ("build", "solve", "verify", "total")
                           if a["median"].get(k) and k in b["median"]}
    return record


def _run_throughput(case: Case) -> dict[str, Any]:
    """``python -m benchmarks.throughput`` on ``case.agents`` agents (its own process): the
    agent-steps/s and solved QPs/s of the witness and nominal controllers in one run."""
    assert case.agents is not None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "throughput.json"
        run = _run_command([sys.executable, "-m", "benchmarks.throughput", "--agents",
                            str(case.agents), "--dim", str(case.dim), "--seed", str(BENCH_SEED),
                            "--repeat", str(case.repeats), "--out", str(out)])
        rows = json.loads(out.read_text())["runs"] if out.exists() else []
    return {"ok": run["exit_code"] == 0 and bool(rows), "process": run, "runs": rows}


# -------------------------------------------------------------------------- analysis
def fit_exponent(points: Sequence[tuple[float, float]]) -> dict[str, Any]:
    """Least-squares fit of log(cost) = log(c) + k log(size); returns k, c and the points."""
    pts = [(x, y) for x, y in points if x > 0 and y > 0]
    if len(pts) < 2 or len({x for x, _ in pts}) < 2:
        return {"exponent": None, "points": pts, "note": "fewer than two sizes"}
    lx = [math.log(x) for x, _ in pts]
    ly = [math.log(y) for _, y in pts]
    mx, my = statistics.fmean(lx), statistics.fmean(ly)
    sxx = sum((u - mx) ** 2 for u in lx)
    k = sum((u - mx) * (v - my) for u, v in zip(lx, ly)) / sxx
    c = math.exp(my - k * mx)
    resid = [v - (math.log(c) + k * u) for u, v in zip(lx, ly)]
    return {"exponent": k, "coefficient": c, "points": pts,
            "rms_log_residual": math.sqrt(statistics.fmean(r * r for r in resid))}


def _ok(record: dict[str, Any], backend: str = "clarabel") -> dict[str, Any] | None:
    result = record.get("backends", {}).get(backend)
    return result if result and result.get("ok") else None


def _series(records: Sequence[dict[str, Any]], min_agents: int, dim: int | None = None,
            phase: str = "total") -> list[tuple[float, float]]:
    """(sub-tasks, median seconds) of the generated scaling cases on the default backend.

    ``phase`` is ``total``, ``solver`` (Clarabel's own solve time) or ``rest`` (total minus
    the solver: building, assembling, shrinking and verifying, all in Python).
    """
    pts = []
    for rec in records:
        case = rec["case"]
        res = _ok(rec)
        if not (case["kind"] == "decompose" and case["agents"] and case["agents"] >= min_agents
                and not case["cycles"] and res and res.get("subtasks")):
            continue
        if dim is not None and case["dim"] != dim:
            continue
        m = res["median"]
        value = m["total"] - m["solver"] if phase == "rest" else m[phase]
        pts.append((float(res["subtasks"]), float(value)))
    return pts


def fits(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Exponents of time vs number of sub-tasks on the generated series (>= FIT_MIN_AGENTS).

    ``2d``/``3d``: total time per dimension (the targets); ``all``: both dimensions and all
    sizes; ``solver_2d``/``solver_3d`` and ``rest_2d``/``rest_3d``: the solver's own time and
    everything else, which shows where any growth faster than linear comes from.
    """
    out: dict[str, Any] = {"min_agents_large": FIT_MIN_AGENTS}
    for dim in (2, 3):
        out[f"{dim}d"] = fit_exponent(_series(records, FIT_MIN_AGENTS, dim))
        out[f"solver_{dim}d"] = fit_exponent(_series(records, FIT_MIN_AGENTS, dim, "solver"))
        out[f"rest_{dim}d"] = fit_exponent(_series(records, FIT_MIN_AGENTS, dim, "rest"))
    out["all"] = fit_exponent(_series(records, 1))
    return out


def _find(records: Sequence[dict[str, Any]], name: str) -> dict[str, Any] | None:
    return next((r for r in records if r["case"]["name"] == name), None)


def _steps_per_s(res: dict[str, Any] | None) -> float | None:
    """Agent-steps per second of a simulation record (older files: agent_qp_steps_per_s)."""
    if res is None:
        return None
    value = res.get("agent_steps_per_s", res.get("agent_qp_steps_per_s"))
    return float(value) if value is not None else None


def _rates(res: dict[str, Any]) -> str:
    """'N agent-steps/s, K QPs solved (M/s of the loop)' of a simulation record.

    ``qp_solves_per_s`` is the QPs solved per second of the control loop's time (as
    ``SimulationMetrics.qp_solves_per_second``), not of the solver's own time (which is
    ``solved_qps_per_second``, reported by ``benchmarks.throughput``)."""
    qp = res.get("qp_solves_per_s")
    count = res.get("qp_solves")
    solved = f"{count:,} QPs solved" if count is not None else "QPs solved"
    return (f"{_steps_per_s(res) or 0:,.0f} agent-steps/s"
            + (f", {solved} ({qp:,.0f}/s of the loop)" if qp is not None else ""))


def evaluate_targets(records: Sequence[dict[str, Any]], fit: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target of :data:`TARGETS` that the records measure: value, met, and the gap."""
    measured: dict[str, float | None] = {}
    paper = _find(records, "paper")
    if paper is not None:
        res = _ok(paper)
        measured["paper_total"] = res["median"]["total"] if res else None
        ratio = paper.get("ratio", {}).get("total")
        measured["paper_speedup"] = ratio
    for n in (1000, 10000):
        for dim in (2, 3):
            rec = _find(records, f"generated-{n}-{dim}d")
            if rec is None:
                continue
            res = _ok(rec)
            measured[f"total_{n}_{dim}d"] = res["median"]["total"] if res else None
            if n == 10000:
                measured[f"memory_{n}_{dim}d"] = res["peak_rss_mib"] if res else None
    for dim in (2, 3):
        if fit.get(f"{dim}d", {}).get("exponent") is not None:
            measured[f"exponent_{dim}d"] = fit[f"{dim}d"]["exponent"]
    sim = _find(records, "simulate-generated-100-2d")
    if sim is not None:
        res = _ok(sim)
        measured["simulation"] = _steps_per_s(res)
    sim = _find(records, "simulate-generated-1000-2d")
    if sim is not None:
        measured["simulation_1000"] = _steps_per_s(_ok(sim))
    rec = _find(records, "file-1000-2d")
    if rec is not None:
        measured["file_scenario_1000_2d"] = rec["file"].get("file_scenario_over_in_process")
    for name, dim in (("file-10000-2d", 2), ("verify-10000-3d", 3)):
        rec = _find(records, name)
        if rec is not None:
            ok = rec["file"]["verify"]["exit_code"] == 0
            measured[f"verify_10000_{dim}d"] = rec["file"]["verify"]["cpu"] if ok else None
            measured[f"verify_memory_10000_{dim}d"] = (rec["file"]["verify"]["peak_rss_mib"]
                                                      if ok else None)
    for key, name, clock in (("cli_help", "cli-help", "wall"), ("cli_check", "cli-check-paper", "cpu")):
        rec = _find(records, name)
        if rec is not None and rec.get("cli", {}).get("ok"):
            median = rec["cli"]["median"]
            measured[key] = median.get(clock, median["wall"])  # older files: wall only
    out = []
    for key, value in measured.items():
        target = TARGETS[key]
        entry: dict[str, Any] = {"key": key, "name": target.name, "bound": target.bound,
                                 "unit": target.unit, "upper": target.upper, "measured": value}
        if value is None:
            entry.update(met=False, gap=None, verdict="not measured (the case failed or was skipped)")
        else:
            met = value <= target.bound if target.upper else value >= target.bound
            factor = value / target.bound if target.upper else target.bound / max(value, 1e-300)
            entry.update(met=met, gap=None if met else factor,
                         verdict="met" if met else f"missed by {factor:.2f}x")
        out.append(entry)
    return out


# -------------------------------------------------------------------------- printing
def _ms(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    return f"{1000 * seconds:.1f}" if seconds < 10 else f"{1000 * seconds:.0f}"


def format_table(records: Sequence[dict[str, Any]]) -> str:
    """The results as a plain-text table (times in ms, medians; memory is peak RSS).

    ``total`` is the wall-clock build + solve + verify of ``Decomposition.timings``; ``cpu``
    the CPU time of the whole ``decompose`` call (close to ``total`` on an idle machine)."""
    head = ("case", "backend", "agents", "sub-tasks", "build", "solve", "verify", "total", "cpu",
            "peak MiB", "objective", "ipopt/default")
    rows = [head]
    for rec in records:
        case = rec["case"]
        if case["kind"] == "cli":
            cli = rec["cli"]
            rows.append((case["name"], "process", "-", "-", "-", "-", "-", _ms(cli["median"]["wall"]),
                         _ms(cli["median"].get("cpu")), "-", f"exit {cli['exit_code']}", "-"))
            if "floor" in cli:
                rows.append((case["name"], "python -c pass", "-", "-", "-", "-", "-",
                             _ms(cli["floor"]["wall"]), _ms(cli["floor"]["cpu"]), "-", "-", "-"))
            continue
        if case["kind"] == "throughput":
            for r in rec["throughput"]["runs"]:
                qp = r["solved_qps_per_second"]
                rows.append((case["name"], r["controller"], str(r["agents"]), "-", "-", "-", "-",
                             "-", "-", "-", f"{r['agent_steps_per_second']:,.0f} agent-steps/s, "
                             f"{r['qp_solves']:,} QPs" + (f" ({qp:,.0f}/s)" if qp else ""), "-"))
            continue
        if case["kind"] in ("file", "verify"):
            for step in ("generate", "decompose", "verify"):
                run = rec["file"][step]
                rows.append((case["name"], f"stldecomp {step}", str(case["agents"]), "-", "-", "-",
                             "-", _ms(run["wall"]), _ms(run["cpu"]), f"{run['peak_rss_mib']:.0f}",
                             f"exit {run['exit_code']}", "-"))
            if case["kind"] == "verify":
                continue
            ratio = rec["file"].get("cli_over_in_process")
            rows.append((case["name"], "in-process", str(case["agents"]), "-", "-", "-", "-",
                         _ms(rec["file"]["in_process"].get("median", {}).get("wall")),
                         _ms(rec["file"]["in_process"].get("median", {}).get("cpu")), "-",
                         f"decompose/in-process {ratio:.2f}x CPU" if ratio else "failed", "-"))
            if "parts" in rec["file"]:
                rows.append((case["name"], "phases (CPU)", str(case["agents"]), "-", "-", "-", "-",
                             "-", "-", "-", _phases(rec["file"]), "-"))
            continue
        for backend, res in rec["backends"].items():
            agents = str(case["agents"] or 8)
            if not res.get("ok"):
                why = res.get("error", "failed")
                if res.get("skipped"):
                    why = "skipped: " + why.split(";")[0].removeprefix("skipped: ")
                rows.append((case["name"], backend, agents, "-", "", "", "", "", "", "", why[:48], ""))
                continue
            if case["kind"] == "simulate":
                rows.append((case["name"], backend, agents, str(res.get("subtasks", "-")), "-", "-", "-",
                             _ms(res["median"]["wall"]), "-", f"{res['peak_rss_mib']:.0f}",
                             _rates(res), "-"))
                continue
            m = res["median"]
            ratio = rec.get("ratio", {}).get("total") if backend == "ipopt" else None
            rows.append((case["name"], backend, agents, str(res["subtasks"]), _ms(m["build"]),
                         _ms(m["solve"]), _ms(m["verify"]), _ms(m["total"]), _ms(m.get("cpu")),
                         f"{res['peak_rss_mib']:.0f}",
                         f"{res['objective']:.6g}", f"{ratio:.1f}" if ratio else "-"))
    widths = [max(len(r[k]) for r in rows) for k in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def format_targets(targets: Sequence[dict[str, Any]]) -> str:
    lines = []
    for t in targets:
        sign = "<=" if t["upper"] else ">="
        value = t["measured"]
        shown = "-" if value is None else (f"{value:.4g}")
        lines.append(f"  {'MET   ' if t['met'] else 'MISSED'} {t['name']}: {shown} {t['unit']} "
                     f"(target {sign} {t['bound']:g} {t['unit']}) - {t['verdict']}")
    return "\n".join(lines)


def format_fit(fit: dict[str, Any]) -> str:
    labels = [(f"{d}d", f"{d}-D total, >= {fit['min_agents_large']} agents") for d in (2, 3)]
    labels += [(f"solver_{d}d", f"{d}-D Clarabel's solve alone") for d in (2, 3)]
    labels += [(f"rest_{d}d", f"{d}-D everything but the solver") for d in (2, 3)]
    labels.append(("all", "total, both dimensions, all sizes"))
    parts = []
    for key, label in labels:
        f = fit.get(key, {})
        if f.get("exponent") is None:
            parts.append(f"  {label}: not enough points")
        else:
            parts.append(f"  {label}: ~ {f['coefficient']:.3g} * K^{f['exponent']:.2f} s over "
                         f"{len(f['points'])} cases (rms log residual {f['rms_log_residual']:.2f})")
    return "\n".join(parts)


def _md_ms(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    return f"{1000 * seconds:.1f}" if seconds < 1 else f"{seconds:.2f} s"


def markdown_report(report: dict[str, Any]) -> str:
    """The measured table, the fitted exponents and the targets of a report, as Markdown.

    Times are medians; build/solve/verify/total in ms (s where marked), as in
    ``Decomposition.timings``; memory is the peak RSS of the measuring process.
    """
    m = report["machine"]
    head = (f"Measured on {m['cpu_model']}, {m['usable_cores']} cores, {m['memory_gib']} GiB, "
            f"Python {m['python']}, Clarabel {m['libraries'].get('clarabel')}, "
            f"CasADi {m['libraries'].get('casadi')}; commit {m.get('git_commit')}, "
            f"{report['created']}; the whole run took {report['wall_s'] / 60:.1f} min.")
    columns = ("| case | backend | agents | sub-tasks | build | solve | verify | total | CPU "
               "| peak RSS MiB | objective | IPOPT / default |")
    lines = [head, "", columns, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for rec in report["cases"]:
        case = rec["case"]
        name = case["name"]
        if case["kind"] == "cli":
            cli = rec["cli"]
            lines.append(f"| `stldecomp {' '.join(case['argv'][:1])}` | process | | | | | | "
                         f"{_md_ms(cli['median']['wall'])} | {_md_ms(cli['median'].get('cpu'))} | "
                         f"| exit {cli['exit_code']} | |")
            if "floor" in cli:
                lines.append(f"| `python -c pass` (same turns) | process | | | | | | "
                             f"{_md_ms(cli['floor']['wall'])} | {_md_ms(cli['floor']['cpu'])} | | | |")
            continue
        if case["kind"] == "throughput":
            for r in rec["throughput"]["runs"]:
                qp = r["solved_qps_per_second"]
                lines.append(f"| {name} | {r['controller']} | {r['agents']} | | | | | | | | "
                             f"{r['agent_steps_per_second']:,.0f} agent-steps/s, {r['qp_solves']:,} "
                             f"QPs solved{f' ({qp:,.0f}/s of solver time)' if qp else ''} | |")
            continue
        if case["kind"] in ("file", "verify"):
            file = rec["file"]
            for step in ("generate", "decompose", "verify"):
                run = file[step]
                lines.append(f"| {name} | `stldecomp {step}` | {case['agents']} | | | | | "
                             f"**{_md_ms(run['wall'])}** | {_md_ms(run['cpu'])} | "
                             f"{run['peak_rss_mib']:.0f} | exit {run['exit_code']} | |")
            if case["kind"] == "verify":
                continue
            inner = file["in_process"]
            ratio = file.get("cli_over_in_process")
            lines.append(f"| {name} | in-process decompose | {case['agents']} | "
                         f"{inner.get('subtasks', '')} | | | | "
                         f"**{_md_ms(inner.get('median', {}).get('wall'))}** | "
                         f"{_md_ms(inner.get('median', {}).get('cpu'))} | "
                         f"{inner.get('peak_rss_mib', 0):.0f} | "
                         f"{f'file path / in-process {ratio:.2f}× (CPU)' if ratio else 'failed'} | |")
            if "parts" in file:
                lines.append(f"| {name} | phases (CPU, one process) | {case['agents']} | | | | | | | | "
                             f"{_phases(file)} | |")
            continue
        for backend, res in rec["backends"].items():
            agents = case["agents"] or 8
            if not res.get("ok"):
                why = res.get("error", "failed").split(";")[0]
                lines.append(f"| {name} | {backend} | {agents} | | | | | | | | {why} | |")
                continue
            if case["kind"] == "simulate":
                lines.append(f"| {name} | {backend} | {agents} | {res.get('subtasks')} | | | | "
                             f"{_md_ms(res['median']['wall'])} | | {res['peak_rss_mib']:.0f} | "
                             f"{_rates(res)} (ρ(ψ) = "
                             f"{res['rho_psi']:.3g}, max slack {res['max_slack']:.3g}) | |")
                continue
            med = res["median"]
            ratio = rec.get("ratio", {}).get("total") if backend == "ipopt" else None
            lines.append(
                f"| {name} | {backend} | {agents} | {res['subtasks']} | {_md_ms(med['build'])} | "
                f"{_md_ms(med['solve'])} | {_md_ms(med['verify'])} | **{_md_ms(med['total'])}** | "
                f"{_md_ms(med.get('cpu'))} | {res['peak_rss_mib']:.0f} | {res['objective']:.6g} | "
                f"{f'{ratio:.1f}×' if ratio else ''} |")
    for rec in report["cases"]:
        for backend, res in rec.get("backends", {}).items():
            rounds = res.get("round_medians") or []
            if res.get("ok") and len(rounds) > 1:
                totals = ", ".join(_md_ms(r.get("total")) for r in rounds)
                lines += ["", (f"{rec['case']['name']} on {backend}: the median of {len(rounds)} rounds' "
                               f"medians ({rec['case']['repeats']} runs each, rounds "
                               f"{ROUND_PAUSE_S:g} s apart); the rounds' totals in ms: {totals}.")]
    lines += ["", ("Fitted exponents k of time ≈ c·K^k against the number of sub-tasks K "
                   "(log-log least squares):"), ""]
    lines += ["- " + line.strip() for line in format_fit(report["fit"]).splitlines()]
    lines += ["", "| target | bound | measured | verdict |", "|---|---:|---:|---|"]
    for t in report["targets"]:
        sign = "≤" if t["upper"] else "≥"
        value = "–" if t["measured"] is None else f"{t['measured']:.4g}"
        lines.append(f"| {t['name']} | {sign} {t['bound']:g} {t['unit']} | {value} {t['unit']} | "
                     f"{'met' if t['met'] else t['verdict']} |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- main
def _clean(value: Any) -> Any:
    """NaN and infinities as null, so that the file is strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def run_suite(
    quick: bool = False,
    out: str | Path | None = None,
    cases: Sequence[Case] | None = None,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run the benchmark cases, print the table, the fit and the targets, and write JSON.

    Parameters
    ----------
    quick : run only the smallest case (the paper example on both backends).
    out : the JSON file; default :func:`default_output` (``benchmarks/results/<machine>.json``).
    cases : run these cases instead (overrides ``quick``).
    echo : where progress and the report are printed.

    Returns the report that was written.
    """
    t0 = time.perf_counter()
    machine = machine_info()
    chosen = tuple(cases) if cases is not None else (quick_cases() if quick else full_cases())
    echo(f"stldecomp benchmarks on {machine['cpu_model']} ({machine['usable_cores']} cores), "
         f"Python {machine['python']}: {len(chosen)} case(s)")
    records = []
    for case in chosen:
        start = time.perf_counter()
        load_before = _load()
        rec = run_case(case)
        rec["load_average"] = {"before": load_before, "after": _load()}
        records.append(rec)
        states = ", ".join(f"{b}: {'ok' if r.get('ok') else r.get('error', 'failed')[:70]}"
                           for b, r in rec.get("backends", {}).items()) or "ok"
        echo(f"  {case.name} ({time.perf_counter() - start:.1f} s) {states}")
    fit = fits(records)
    targets = evaluate_targets(records, fit)
    report = {
        "schema": 1,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "quick": bool(quick and cases is None),
        "machine": machine,
        "method": {
            "timings": "seconds; medians over the measured repeats, warm-up runs excluded; "
                       "build/solve/result/verify/total as in Decomposition.timings, wall around "
                       "the decompose call",
            "load_average": "os.getloadavg() before and after each case; values above the "
                            "number of cores mean other processes competed for the CPU",
            "memory": "peak resident set size (resource ru_maxrss) of a fresh process per case "
                      "and backend, interpreter and libraries included (baseline_rss_mib)",
            "ipopt": f"run where a case has at most {IPOPT_MAX_SUBTASKS} sub-tasks, with a "
                     f"{IPOPT_TIMEOUT:.0f} s limit per case",
            "paper_example": str(PAPER_EXAMPLE.relative_to(ROOT)),
        },
        "cases": records,
        "fit": fit,
        "targets": targets,
        "wall_s": time.perf_counter() - t0,
    }
    echo("")
    echo(format_table(records))
    echo("")
    echo("Growth of the time with the number of sub-tasks K (log-log least squares):")
    echo(format_fit(fit))
    echo("")
    echo("Targets (issues 5 and 15):")
    echo(format_targets(targets))
    path = Path(out) if out is not None else default_output(machine)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_clean(report), indent=1, allow_nan=False) + "\n")
    echo("")
    echo(f"wrote {path} ({report['wall_s']:.0f} s)")
    return report
