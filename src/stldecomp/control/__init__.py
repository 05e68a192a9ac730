"""Distributed control of ψ̄ (Sec. VI): dynamics, time-varying barrier functions, per-agent QPs.

* :mod:`.dynamics` -- input-affine agent models (eq. 1); single integrators by default.
* :mod:`.barriers` -- the barrier rows b = h̃ - ℓ(t) of every task, their schedule and gains.
* :mod:`.tracking` -- the witness controller's parts: plan reference, plan tubes, tracking input.
* :mod:`.controller` -- one QP per agent on its 1-hop :class:`LocalView`, and the vectorised
  :class:`TeamController` that runs them all.

See ``docs/control.md`` for the construction and the choice of every gain.
"""

from __future__ import annotations

from .barriers import Gains, Pieces, Rows, TaskSchedule, smooth_pieces, task_margin, task_schedule
from .controller import (
    CONTROLLERS,
    AgentController,
    AgentPlan,
    Conditions,
    ControllerKind,
    LocalInput,
    LocalView,
    QPStatus,
    TeamController,
    TeamInput,
    agent_reference,
    default_dynamics,
    plan_agent,
)
from .dynamics import DEFAULT_MAX_SPEED, ControlAffine, SingleIntegrator
from .tracking import Reference, reference_for, tracking_input, tube_rows

__all__ = [
    "CONTROLLERS",
    "DEFAULT_MAX_SPEED",
    "AgentController",
    "AgentPlan",
    "Conditions",
    "ControlAffine",
    "ControllerKind",
    "Gains",
    "LocalInput",
    "LocalView",
    "Pieces",
    "QPStatus",
    "Reference",
    "Rows",
    "SingleIntegrator",
    "TaskSchedule",
    "TeamController",
    "TeamInput",
    "agent_reference",
    "default_dynamics",
    "plan_agent",
    "reference_for",
    "smooth_pieces",
    "task_margin",
    "task_schedule",
    "tracking_input",
    "tube_rows",
]
