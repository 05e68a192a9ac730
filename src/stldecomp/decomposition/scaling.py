"""Unit-independent numerics: eq. 12 is solved in units where the sets have about unit size.

Solvers stop on absolute tolerances (about 1e-8) and fixed step rules, so the same program
written in micrometres or in kilometres is not solved alike: the paper example scaled by
1e-12 was declared infeasible and scaled by 1e5 stalled. :func:`decompose` therefore runs
its plan, build, solve and extract stages on the scenario with every length divided by a
unit L (:func:`unit_of`) and writes the result back in the user's units
(:func:`unscale_boxes`, :func:`unscale_result`, :func:`unscale_witness`) before the
independent verification, which is done in the user's units.

L is a power of two, so that dividing and multiplying by it is exact in floating point:
the scaled sets, boxes and witness positions are the user's to the last bit, and every
exact check made in the scaled units (the shrink test of Prop. 3) holds unchanged in the
user's. Times are not scaled (they enter the program only through the speed bound
v · Δt, and v is a length per time). Scenarios whose typical set size already lies within
[:data:`UNIT_BAND_LOW`, :data:`UNIT_BAND_HIGH`] are solved as they are (L = 1), and so are
scenarios with predicate kinds that cannot say how they scale (:meth:`Predicate.scaled`
returns None); see docs/reliability.md. A range-limited communication model is scaled with
the other lengths (its range R; its events and pairs carry no length), so the links in
range are the same pairs in either unit.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import replace

from ..predicates import Box, Predicate
from ..scenario import Scenario
from ..solvers import SolverResult
from ..tasks import AgentId

__all__ = ["UNIT_BAND_HIGH", "UNIT_BAND_LOW", "scale_scenario", "unit_of", "unscale_boxes",
           "unscale_result", "unscale_witness"]

#: Typical set sizes inside [UNIT_BAND_LOW, UNIT_BAND_HIGH] are solved without rescaling.
UNIT_BAND_LOW: float = 2.0**-7
UNIT_BAND_HIGH: float = 2.0**10



def _scalable(pred: Predicate) -> bool:
    """Whether the kind can be rescaled (it implements :meth:`Predicate.scaled`)."""
    return type(pred).scaled is not Predicate.scaled


def unit_of(scenario: Scenario) -> float:
    """The length unit L (a power of two) in which eq. 12 is solved; 1.0 for no rescaling.

    L is the geometric mean of the sizes (largest side of the bounding box) of the sets of
    the tasks to decompose, or ``max_distance`` when none is bounded, rounded to a power of two.
    """
    if not all(_scalable(t.predicate) for t in scenario.tasks):
        return 1.0
    sizes = [s for t in scenario.tasks_to_decompose() if (s := t.predicate.width()) is not None and s > 0]
    if sizes:
        # the geometric mean: sets of very unequal sizes keep the unit between them
        typical = math.exp(statistics.fmean(math.log(v) for v in sizes))
    elif scenario.max_distance is not None:
        typical = scenario.max_distance
    else:
        return 1.0
    if UNIT_BAND_LOW <= typical <= UNIT_BAND_HIGH or not math.isfinite(typical):
        return 1.0
    return 2.0 ** round(math.log2(typical))


def _scaled_predicate(pred: Predicate, f: float) -> Predicate:
    scaled = pred.scaled(f)
    if scaled is None:  # unit_of excludes such a kind
        raise TypeError(f"cannot rescale a {type(pred).__name__}")
    return scaled


def scale_scenario(scenario: Scenario, f: float) -> Scenario:
    """The scenario with every length multiplied by ``f`` (a power of two: exact)."""
    def opt(value: float | None) -> float | None:
        return None if value is None else value * f

    tasks = tuple(replace(t, predicate=_scaled_predicate(t.predicate, f)) for t in scenario.tasks)
    network = scenario.network
    if network is not None and network.range is not None:
        network = replace(network, range=network.range * f)
    from ..control.dynamics import scaled_spec

    return replace(
        scenario,
        dynamics=scaled_spec(scenario.dynamics, f),
        agent_dynamics={a: g for a, d in scenario.agent_dynamics.items()
                        if (g := scaled_spec(d, f)) is not None},
        agents={a: tuple(v * f for v in x) for a, x in scenario.agents.items()},
        tasks=tasks,
        max_distance=opt(scenario.max_distance),
        # the speed bound in force (the default too: the plan's speed links use it)
        max_speed=scenario.speed_bound * f,
        initial_velocities={a: tuple(v * f for v in x) for a, x in scenario.initial_velocities.items()},
        safety_radius=opt(scenario.safety_radius),
        sensing_radius=opt(scenario.sensing_radius),
        network=network,
        decomposition=None,
    )


def unscale_boxes(boxes: dict[str, Box], unit: float) -> dict[str, Box]:
    """Sub-task boxes H(p, ν) found in units of ``unit``, in the user's units (exact)."""
    out = {}
    for k, b in boxes.items():
        center = tuple(c * unit for c in b.center)
        size = tuple(s * unit for s in b.size)
        # Box's checks only where a product left floating point (overflow to inf, a side
        # below the least float): they say which number is wrong
        if all(map(math.isfinite, center)) and all(0.0 < v < math.inf for v in size):
            out[k] = Box.from_checked(center, size)
        else:
            out[k] = Box(center, size)
    return out


def unscale_result(result: SolverResult, unit: float, dim: int) -> SolverResult:
    """The solver's objectives Σ (Π ν)^-1 in the user's units (each ν is ``unit`` times larger)."""
    factor = unit ** (-dim)
    return replace(result, objective=result.objective * factor,
                   dual_objective=result.dual_objective * factor)


def unscale_witness(witness: dict[float, dict[AgentId, tuple[float, ...]]] | None,
                    unit: float) -> dict[float, dict[AgentId, tuple[float, ...]]] | None:
    """Witness positions found in units of ``unit``, in the user's units (exact)."""
    if witness is None:
        return None
    return {t: {a: tuple(v * unit for v in x) for a, x in pos.items()} for t, pos in witness.items()}
