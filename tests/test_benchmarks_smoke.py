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
