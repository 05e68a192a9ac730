"""Figures of the communication during a run: G_c at the start and after each event, and
distance / range of every relied-on link over time (``docs/communication.md``).

>>> import numpy as np
>>> from stldecomp import Always, Ball, Scenario, Task
>>> from stldecomp.communication import Communication
>>> from stldecomp.stl import Trajectory
>>> s = Scenario("pair", 2, {1: (0.0, 0.0), 2: (1.0, 0.0)}, Communication(range=2.0),
...              (Task(Always(0, 1), Ball((1.0, 0.0), 0.5), edge=(1, 2)),))
>>> traj = Trajectory(np.array([0.0, 1.0]), np.array([[[0, 0], [1, 0]], [[0, 0], [1.5, 0]]]), (1, 2))
>>> fig = link_ratio_figure(s, traj, [(1, 2, 0.0, 1.0)])
>>> [round(float(y), 2) for y in fig.axes[0].lines[0].get_ydata()]
[0.5, 0.75]
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from .graphs import links_at
from .plots import _agent_colors, _new_figure, _planar, _save_png
from .scenario import Scenario, edge_key
from .stl import Trajectory
from .tasks import AgentId

__all__ = ["graph_over_time_figure", "link_ratio_figure", "plot_graph_over_time", "plot_link_ratios"]

Span = tuple[AgentId, AgentId, float, float]

#: Most panels of :func:`graph_over_time_figure` (the start and events spread over the run, the
#: first and the last event among them): a script of a thousand events drew a thousand panels
#: for minutes (metrics.json lists every event).
MAX_GRAPH_PANELS: int = 8


def _moments(scenario: Scenario, trajectory: Trajectory) -> tuple[list[tuple[str, float]], int]:
    """The moments drawn (the start, then events) and how many events were left out."""
    model = scenario.network
    events = [e for e in model.events if e.at <= trajectory.times[-1]] if model is not None else []
    shown = events
    if len(events) > MAX_GRAPH_PANELS - 1:
        picks = np.unique(np.round(np.linspace(0, len(events) - 1, MAX_GRAPH_PANELS - 1)).astype(int))
        shown = [events[int(k)] for k in picks]
    out = [("start", float(trajectory.times[0]))]
    out += [(f"after {event.describe()}", event.at) for event in shown]
    return out, len(events) - len(shown)


def graph_over_time_figure(scenario: Scenario, trajectory: Trajectory,
                           relied: Sequence[Span] = ()):  # type: ignore[no-untyped-def]
    """One panel per moment (the start, then each event; at most :data:`MAX_GRAPH_PANELS`):
    agents at their positions, G_c then.

    Links that ψ̄ relies on at that moment are drawn thick; links lost since the previous
    panel dashed red. For n >= 3 the panels show the first two coordinates.
    """
    moments, left_out = _moments(scenario, trajectory)
    planar = _planar(trajectory.states)
    colors = _agent_colors(trajectory.agents)
    fig = _new_figure(4.2 * len(moments), 4.2)
    axes = fig.subplots(1, len(moments), squeeze=False)[0]
    before: set[frozenset[AgentId]] = set()
    for ax, (label, t) in zip(axes, moments):
        k = int(np.searchsorted(trajectory.times, t - 1e-12))
        k = min(k, len(trajectory.times) - 1)
        x = {a: trajectory.states[k, n] for n, a in enumerate(trajectory.agents)}
        links = links_at(scenario, t, x)
        keys = {edge_key(*e) for e in links}
        used = {edge_key(i, j) for i, j, lo, hi in relied if lo <= t + 1e-12 and t <= hi + 1e-12}
        for i, j in links:
            a, b = planar[k, trajectory.index(i)], planar[k, trajectory.index(j)]
            heavy = edge_key(i, j) in used
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.2" if heavy else "0.65",
                    lw=2.2 if heavy else 0.8, zorder=1)
        for key in before - keys:
            i, j = tuple(key)
            a, b = planar[k, trajectory.index(i)], planar[k, trajectory.index(j)]
            ax.plot([a[0], b[0]], [a[1], b[1]], color="tab:red", lw=1.5, ls="--", zorder=1)
        before = keys
        for n, agent in enumerate(trajectory.agents):
            ax.plot(*planar[k, n], marker="o", ms=8, color=colors[agent], mec="black", mew=0.6, zorder=3)
            ax.annotate(str(agent), planar[k, n], xytext=(5, 4), textcoords="offset points", fontsize=8)
        ax.set_title(f"G_c at t = {t:g} ({label})", fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, lw=0.4, alpha=0.4)
    if left_out:
        fig.suptitle(f"{left_out} more events not drawn (metrics.json lists every event)", fontsize=9)
    return fig


def plot_graph_over_time(scenario: Scenario, trajectory: Trajectory, relied: Sequence[Span],
                         path: str | os.PathLike[str]) -> None:
    """Write :func:`graph_over_time_figure` as PNG."""
    _save_png(graph_over_time_figure(scenario, trajectory, relied), path)


def link_ratio_figure(scenario: Scenario, trajectory: Trajectory, relied: Sequence[Span]):  # type: ignore[no-untyped-def]
    """||x_j - x_i|| / R over time of every relied-on link, on the time it was relied on.

    The line at 1 is the range; a curve above it is a link lost while ψ̄ relied on it. Without
    a range the distance itself is drawn.
    """
    model = scenario.network
    R = model.range if model is not None and model.range is not None else None
    fig = _new_figure(7.0, 3.6)
    ax = fig.subplots()
    times = trajectory.times
    color: dict[frozenset[AgentId], object] = {}  # one colour and one label per link
    for i, j, lo, hi in relied:
        mask = (times >= lo - 1e-12) & (times <= hi + 1e-12)
        if not mask.any():
            continue
        d = np.linalg.norm(trajectory.states[mask, trajectory.index(j)]
                           - trajectory.states[mask, trajectory.index(i)], axis=1)
        key = edge_key(i, j)
        first = key not in color
        line = ax.plot(times[mask], d / R if R else d, lw=1.0, color=color.get(key),
                       label=f"{i}-{j}" if first else None)[0]
        color.setdefault(key, line.get_color())
    if R:
        ax.axhline(1.0, color="tab:red", lw=1.2, ls="--", label="range R")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance / range" if R else "distance")
    ax.set_title("relied-on links", fontsize=10)
    ax.grid(True, lw=0.4, alpha=0.4)
    if 0 < len(color) <= 16:
        ax.legend(fontsize=7, ncol=4, loc="lower right")
    return fig


def plot_link_ratios(scenario: Scenario, trajectory: Trajectory, relied: Sequence[Span],
                     path: str | os.PathLike[str]) -> None:
    """Write :func:`link_ratio_figure` as PNG."""
    _save_png(link_ratio_figure(scenario, trajectory, relied), path)
