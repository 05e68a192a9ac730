"""The benchmark entry point runs on its smallest case and writes valid JSON (issue 5).

Only the structure is checked: timings are never pass/fail criteria.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.suite import TARGETS, fit_exponent


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory) -> tuple[dict, list[str], Path]:
    out = tmp_path_factory.mktemp("bench") / "quick.json"
    printed: list[str] = []
    from benchmarks.suite import run_suite

    run_suite(quick=True, out=out, echo=printed.append)
    return json.loads(out.read_text()), printed, out


def test_the_quick_benchmark_writes_strict_json_with_the_expected_keys(quick_report) -> None:
    report, _, out = quick_report
    json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    assert {"machine", "method", "cases", "fit", "targets", "created", "wall_s"} <= set(report)
    machine = report["machine"]
    assert machine["cores"] >= 1 and machine["cpu_model"] and machine["python"]
    assert machine["libraries"]["numpy"] and machine["libraries"]["clarabel"]
    assert [case["case"]["name"] for case in report["cases"]] == ["paper"]


def test_both_backends_decompose_the_paper_example_to_the_same_objective(quick_report) -> None:
    report, _, _ = quick_report
    paper = report["cases"][0]
    clarabel, ipopt = paper["backends"]["clarabel"], paper["backends"]["ipopt"]
    for result in (clarabel, ipopt):
        assert result["ok"], result.get("error")
        assert result["verified"]
        assert result["subtasks"] == 12
        assert len(result["samples"]) == paper["case"]["repeats"]
        assert {"build", "solve", "verify", "total"} <= set(result["median"])
        assert result["peak_rss_mib"] > 0
    assert ipopt["objective"] == pytest.approx(clarabel["objective"], rel=1e-4)
    assert paper["ratio"]["total"] > 0


def test_the_report_compares_the_paper_example_with_its_targets(quick_report) -> None:
    report, printed, _ = quick_report
    keys = {t["key"] for t in report["targets"]}
    assert {"paper_total", "paper_speedup"} <= keys
    for target in report["targets"]:
        assert target["bound"] == TARGETS[target["key"]].bound
        assert target["met"] or target["verdict"].startswith(("missed by", "not measured"))
    text = "\n".join(printed)
    assert "paper" in text and "Targets" in text


def test_the_fitted_exponent_recovers_a_power_law() -> None:
    fit = fit_exponent([(10.0, 2.0 * 10**1.5), (100.0, 2.0 * 100**1.5), (1000.0, 2.0 * 1000**1.5)])
    assert fit["exponent"] == pytest.approx(1.5)
    assert fit["coefficient"] == pytest.approx(2.0)
    assert fit_exponent([(10.0, 1.0)])["exponent"] is None


def test_the_dynamics_tables_have_one_writer_and_a_cell_per_column() -> None:
    from benchmarks.dynamics import COLUMNS, MIXED_COLUMNS, table

    run = {"model": "unicycle", "seed": 1, "safety_radius": None, "controller": "witness",
           "agent_steps_per_s": 12345.6, "qp_solves": 10, "qp_solves_per_s": None, "slack_steps": 0,
           "rho_psi": 0.5, "tracking_error": 0.01, "plan_depth": 1.0, "min_distance": 0.7,
           "load_average_before": [1.5, 1.0, 1.0]}
    mixed = {"agents": 10, "seed": 41, "other": "unicycle", "safety_radius": 0.5, "allowance": 0.01,
             "min_distance": 0.5, "rho_psi": 0.3, "slack_steps": 2, "max_slack": 0.123,
             "max_safety_slack": 0.0, "agent_steps_per_s": 5000.4, "load_average_before": []}
    for columns, row, cells in ((COLUMNS, run, ["unicycle", "1", "-", "witness", "12,346", "10", ""]),
                                (MIXED_COLUMNS, mixed, ["10", "41", "unicycle", "0.5", "0.300", "2 (0.12)"])):
        head, rule, line = table({"runs": [row]}, columns).splitlines()
        assert head.count("|") == rule.count("|") == line.count("|") == len(columns) + 1
        assert [c.strip() for c in line.split("|")[1:-1]][:len(cells)] == cells


def test_a_case_in_rounds_reports_the_median_of_its_rounds_medians(monkeypatch) -> None:
    import statistics

    from benchmarks import worker
    from benchmarks.cases import Case

    monkeypatch.setattr(worker, "ROUND_PAUSE_S", 0.0)
    out = worker.measure(Case("paper", "decompose", repeats=2, warmup=0, rounds=3), "clarabel")
    assert out["ok"], out.get("error")
    assert len(out["samples"]) == 6 and len(out["round_medians"]) == 3
    for r, medians in enumerate(out["round_medians"]):
        assert medians["total"] == statistics.median(s["total"] for s in out["samples"][2 * r:2 * r + 2])
    assert out["median"]["total"] == statistics.median(m["total"] for m in out["round_medians"])
