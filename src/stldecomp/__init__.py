"""stldecomp: communication-constrained STL task decomposition through convex optimization.

Rewrites every collaborative STL task between agents that cannot communicate into sub-tasks
between 1-hop neighbours of the communication graph (Marchesini, Liu, Lindemann and
Dimarogonas), proves the result sound (ψ̄ ⇒ ψ) and conflict-free, and runs a distributed
controller on it.

Heavy modules (solvers, plotting) are imported on first use, so that ``import stldecomp`` and
the command line start fast.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from .check import CheckReport, check
from .errors import (
    ConflictError,
    DecompositionError,
    DisconnectedError,
    InfeasibleError,
    ScenarioError,
    StldecompError,
    UnboundedError,
)
from .predicates import Ball, Box, Polytope, Predicate
from .scenario import Scenario, load_scenario
from .tasks import Always, Eventually, Task

__version__ = "0.1.0"

# name -> module that defines it, imported lazily (PEP 562).
_LAZY = {
    "communication_graph": "stldecomp.graphs",
    "task_graph": "stldecomp.graphs",
    "decompose": "stldecomp.decomposition",
    "Decomposition": "stldecomp.decomposition",
    "verify": "stldecomp.verification",
    "Verdict": "stldecomp.verification",
    "simulate": "stldecomp.simulation",
    "SimulationResult": "stldecomp.simulation",
    "generate_scenario": "stldecomp.generate",
    "Trajectory": "stldecomp.stl",
}

__all__ = [
    "Always",
    "Ball",
    "Box",
    "CheckReport",
    "ConflictError",
    "Decomposition",
    "DecompositionError",
    "DisconnectedError",
    "Eventually",
    "InfeasibleError",
    "Polytope",
    "Predicate",
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "StldecompError",
    "Task",
    "Trajectory",
    "UnboundedError",
    "Verdict",
    "check",
    "communication_graph",
    "decompose",
    "generate_scenario",
    "load_scenario",
    "simulate",
    "task_graph",
    "verify",
    # (every name of _LAZY: imported on first use)
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'stldecomp' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value
