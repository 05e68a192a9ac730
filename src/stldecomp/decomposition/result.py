"""The result of a decomposition: ψ̄ as a scenario, its paths, solver report and verdict."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..predicates import Box
from ..scenario import Scenario
from ..tasks import AgentId
from ..verification import Verdict

__all__ = ["Decomposition"]


def _fmt(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in values) + "]"


@dataclass(frozen=True)
class Decomposition:
    """ψ̄ (``scenario``), the paths π_i^j, the solver's report (``info``) and the verdict.

    ``scenario`` is an ordinary :class:`~stldecomp.Scenario`: it can be checked, verified,
    saved and simulated. Its ``decomposition`` field holds ``info``. ``witness`` (witness
    mode) holds positions of the agents at every end point of ψ̄ that satisfy every task:
    the certificate that ψ̄ is satisfiable.
    """

    original: Scenario
    scenario: Scenario
    paths: Mapping[str, tuple[AgentId, ...]]
    verdict: Verdict
    info: Mapping[str, Any]
    witness: Mapping[float, Mapping[AgentId, tuple[float, ...]]] | None = None

    @property
    def status(self) -> str:
        return str(self.info["status"])

    @property
    def objective(self) -> float:
        """Σ (Π ν)^-1 over all sub-task boxes of the returned ψ̄ (eq. 12a)."""
        return float(self.info["objective"])

    @property
    def timings(self) -> Mapping[str, float]:
        return self.info.get("timings", {})

    @property
    def subtasks(self) -> tuple:
        return tuple(t for t in self.scenario.tasks if t.parent is not None)

    def save(self, path: str | Path) -> None:
        """Write ψ̄ as a scenario file with its ``decomposition:`` section."""
        self.scenario.save(path)

    def table(self) -> str:
        """The sub-tasks in the manner of the paper's Table I: task, path, edge, p, ν, interval."""
        rows = [("task", "path", "edge", "p", "nu", "interval")]
        for t in self.subtasks:
            box = t.predicate
            assert isinstance(box, Box) and t.edge is not None and t.path is not None
            a, b = t.interval
            rows.append((
                str(t.parent), "-".join(str(v) for v in t.path), f"({t.edge[0]},{t.edge[1]})",
                _fmt(box.center), _fmt(box.size), f"{t.operator.symbol}[{a:g},{b:g}]",
            ))
        widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
        lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        return "\n".join(lines)

    def summary(self) -> str:
        t = self.timings
        return (f"status {self.status}, objective {self.objective:.6g}, "
                f"{len(self.subtasks)} sub-tasks for {len(self.paths)} tasks, solver {self.info['solver']}, "
                f"duality gap {self.info['duality_gap']:.1e}, total {1000 * t.get('total', 0.0):.1f} ms")
