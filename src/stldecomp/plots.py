"""Figures of a decomposition and a run: graphs, trajectories, robustness, an animation.

The pictures follow Fig. 3 of the paper:

* :func:`plot_graphs` -- G_c, G_ψ and G_ψ̄ side by side (Fig. 3c). Every panel puts an agent
  at the same place: its initial state x_i(0) when n = 2 and the agents are well apart, else a
  spring layout with the fixed seed :data:`LAYOUT_SEED`. In G_ψ an edge (i, j) ∉ E_c -- a task
  between agents that cannot communicate, which the decomposition must replace -- is dashed
  red; in G_ψ̄ the edges that are new (not in E_ψ; made to carry the sub-tasks of the paths
  π_i^j, eq. 7) are blue. Independent tasks are self-loops (a small loop on the node, in the
  widest gap between its edges), as in Fig. 1.
* :func:`plot_trajectories` -- the agents' paths with a green diamond at the start and a black
  star at the end of every panel and arrows for the direction of motion (Fig. 3a-b). Time is
  split into *phases*: the active intervals of the tasks (:attr:`Task.active_interval`: [a, b]
  for G, t̄ for F) that overlap or touch are merged, and each panel runs from the end of the
  previous phase to the end of its own (the last panel to the end of the trajectory). On the
  paper's example this is the split of Fig. 3 at t = 15. A panel draws the sets of its phase:
  for a collaborative task φ_ij of ψ the set B_ij of e_ij = x_j - x_i placed at agent i's
  position at the middle t_m of the task's active interval, x_i(t_m) + B_ij, with a small
  circle at x_i(t_m) and a dot at x_j(t_m), so the task holds at t_m iff the dot lies in the
  set; for the independent tasks of an agent active at the same time, the intersection of
  their sets. Unbounded polytopes are clipped to the view. For n >= 3 the figures show the
  projection onto the first two coordinates (and say so); an independent set whose projection
  covers the whole view (z_2 >= 0, say) is left out. For n = 1 the state is plotted over time.
* :func:`plot_robustness` -- one small panel per task: the predicate value h(x_i(t)) or
  h(e_ij(t)) over time, with the task's interval shaded and the robustness ρ^φ(x, 0) of the
  task (:func:`stldecomp.stl.task_robustness`) written in the panel. h is plotted rather than
  the trace ρ^φ(x, t_k): a reader sees *when* the state enters and leaves the set, and G holds
  iff h >= 0 on the whole shaded interval, F iff h >= 0 somewhere on it.
* :func:`animate` -- an animated GIF of the run: trails, the agents with their communication
  links, and the sets of the tasks of ψ active at each instant, placed at x_i(t).

Figures are built on :class:`matplotlib.figure.Figure` with an Agg canvas (no pyplot, no global
backend), and every file is written to a temporary name in its directory and moved into place,
so a failed call leaves no file behind. The ``*_figure`` functions return the figure itself.

Examples
--------
>>> import numpy as np
>>> from stldecomp import Always, Ball, Scenario, Task
>>> s = Scenario(name="pair", dim=2, agents={1: (0.0, 0.0), 2: (4.0, 0.0)},
...              communication=((1, 2),),
...              tasks=(Task(Always(1, 2), Ball((2.0, 0.0), 1.0), edge=(1, 2)),))
>>> fig = graphs_figure(s, s)
>>> [len(graph_panel_edges(ax)) for ax in fig.axes]
[1, 1, 1]
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.markers import MarkerStyle
from matplotlib.patches import Circle, Ellipse, FancyArrowPatch, Patch, Polygon, Rectangle
from matplotlib.path import Path as MplPath
from numpy.typing import ArrayLike, NDArray

from .predicates import Polytope, Predicate
from .scenario import Scenario, edge_key
from .stl import Trajectory, task_robustness
from .tasks import AgentId, Task

__all__ = [
    "ANIMATION_DPI",
    "DPI",
    "LAYOUT_SEED",
    "MAX_FRAMES",
    "MAX_PHASES",
    "MAX_ROBUSTNESS_PANELS",
    "animate",
    "draw_predicate",
    "graph_panel_edges",
    "graph_panel_loops",
    "graph_positions",
    "graphs_figure",
    "phases",
    "plot_graphs",
    "plot_robustness",
    "plot_trajectories",
    "robustness_figure",
    "trajectories_figure",
]

#: Resolution of the PNG files.
DPI: int = 150
#: Resolution of the animation frames (lower than :data:`DPI` to keep the GIF small).
ANIMATION_DPI: int = 80
#: Seed of the spring layout used for the graph panels when the initial states cannot serve.
LAYOUT_SEED: int = 7
#: Initial states serve as node positions only if every pair of agents is at least this
#: fraction of the team's diameter apart (closer nodes would overlap in the picture).
MIN_NODE_SEPARATION: float = 0.06
#: Half-width of a graph panel, in half-diameters of the team's layout.
GRAPH_MARGIN: float = 1.25
#: Most frames an animation holds; longer trajectories are subsampled evenly.
MAX_FRAMES: int = 100
#: Most trajectory panels; more phases are merged across their shortest gaps.
MAX_PHASES: int = 4
#: Most panels of the robustness figure; further tasks are left out and the title says so.
MAX_ROBUSTNESS_PANELS: int = 48
#: The robustness panels show h down to (and up to) this many times the largest |h| on the
#: task's interval: the part of the run that decides the task stays readable.
ROBUSTNESS_CONTEXT: float = 4.0
#: Columns of the robustness figure's grid.
ROBUSTNESS_COLUMNS: int = 4
#: Direction arrows drawn on each agent's path in each trajectory panel.
ARROWS_PER_PATH: int = 2
#: Margin around the data in trajectory views, as a fraction of the larger span.
VIEW_MARGIN: float = 0.08
#: Unbounded sets are clipped to the view grown by this fraction on every side, so that the
#: clipping edges lie outside the visible area and only the set's own facets show.
CLIP_MARGIN: float = 0.5

_START: dict[str, Any] = {"marker": "D", "color": "#2ca02c", "markersize": 7, "markeredgecolor": "black",
              "markeredgewidth": 0.6, "linestyle": "none"}
_END: dict[str, Any] = {"marker": "*", "color": "black", "markersize": 11, "linestyle": "none"}
_COMM_COLOR = "#4d4d4d"
_MISSING_COLOR = "#d62728"
_NEW_COLOR = "#1f77b4"
_NODE_SIZE = 330.0  # scatter area of a graph node, points^2


# ------------------------------------------------------------------------------ output
def _write_atomically(path: str | os.PathLike[str], write: Callable[[str], None]) -> None:
    """Call ``write(tmp)`` for a temporary file next to ``path``, then move it onto ``path``.

    :func:`stldecomp.files.atomic_write`: the temporary name keeps the suffix of ``path``
    (Pillow picks the GIF format from it); on any error ``path`` is untouched.
    """
    from .files import atomic_write

    atomic_write(path, write)


def _save_png(fig: Figure, path: str | os.PathLike[str]) -> None:
    _write_atomically(path, lambda tmp: fig.savefig(tmp, format="png", dpi=DPI))


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


# ------------------------------------------------------------------------------ colours
def _agent_colors(agents: Sequence[AgentId]) -> dict[AgentId, Any]:
    """One colour per agent: tab10 up to 10 agents, tab20 up to 20, an even hue wheel beyond."""
    from matplotlib import colormaps

    n = len(agents)
    if n <= 10:
        colors = [colormaps["tab10"](k) for k in range(n)]
    elif n <= 20:
        colors = [colormaps["tab20"](k) for k in range(n)]
    else:
        colors = [colormaps["hsv"](k / n) for k in range(n)]
    return dict(zip(agents, colors))


# ------------------------------------------------------------------------------ graphs
def graph_positions(scenario: Scenario) -> dict[AgentId, NDArray[np.float64]]:
    """Node positions shared by the three graph panels.

    The initial states x_i(0) when n = 2 and they make a clean drawing: no two agents closer
    than :data:`MIN_NODE_SEPARATION` times the team's diameter and no edge of G_c or G_ψ
    passing that close to a third agent. Otherwise a Kamada-Kawai layout of G_c ∪ G_ψ (started
    from the initial states when n = 2, so that the picture keeps their rough arrangement), or,
    when that graph is not connected, a spring layout with seed :data:`LAYOUT_SEED`. Both are
    deterministic.
    """
    import networkx as nx

    ids = scenario.agent_ids
    points = np.array([scenario.agents[a] for a in ids], dtype=float)
    g = nx.Graph()
    g.add_nodes_from(ids)
    g.add_edges_from(scenario.communication)
    g.add_edges_from(t.edge for t in scenario.tasks if t.edge is not None)
    if scenario.dim == 2:
        pos = {a: points[k] for k, a in enumerate(ids)}
        if _clean_drawing(pos, list(g.edges)):
            return pos
    if len(ids) > 1 and nx.is_connected(g):
        start = None
        if scenario.dim == 2 and float(np.ptp(points, axis=0).max()) > 0:
            start = {a: points[k] for k, a in enumerate(ids)}
        layout = nx.kamada_kawai_layout(g, pos=start)
    else:
        layout = nx.spring_layout(g, seed=LAYOUT_SEED)
    return {a: np.asarray(layout[a], dtype=float) for a in ids}


def _clean_drawing(pos: dict[AgentId, NDArray[np.float64]], edges: Sequence[tuple[Any, Any]]) -> bool:
    """Whether nodes at ``pos`` are well apart and no edge runs through a third node."""
    points = np.array(list(pos.values()))
    if len(points) < 2:
        return True
    gaps = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    diameter = float(gaps.max())
    np.fill_diagonal(gaps, np.inf)
    room = MIN_NODE_SEPARATION * diameter
    if diameter == 0 or float(gaps.min()) < room:
        return False
    for u, v in edges:
        if u == v:
            continue
        p, q = pos[u], pos[v]
        d = q - p
        for w, r in pos.items():
            if w in (u, v):
                continue
            s = float(np.clip(np.dot(r - p, d) / np.dot(d, d), 0.0, 1.0))
            if np.linalg.norm(p + s * d - r) < room:
                return False
    return True


@dataclass(frozen=True)
class _GraphEdge:
    u: AgentId
    v: AgentId
    kind: str  # "comm", "task", "missing" (not in E_c) or "new" (in E_ψ̄ but not in E_ψ)


def _task_edges(scenario: Scenario, original: Scenario) -> tuple[list[_GraphEdge], list[AgentId]]:
    """The undirected task edges of ``scenario`` with their kind, and the agents with
    self-loops (independent tasks).

    ``original`` gives E_c (the same for ψ and ψ̄) and E_ψ: an edge of ψ̄ not in E_ψ was made
    by the decomposition, to carry sub-tasks of a path π_i^j (eq. 7).
    """
    known = {edge_key(*t.edge) for t in original.tasks if t.edge is not None}
    seen: dict[frozenset[AgentId], tuple[AgentId, AgentId]] = {}
    loops: list[AgentId] = []
    for task in scenario.tasks:
        if task.edge is None:
            if task.agent is not None and task.agent not in loops:
                loops.append(task.agent)
        else:
            seen.setdefault(edge_key(*task.edge), task.edge)
    edges = []
    for key, (u, v) in seen.items():
        if not original.communicates(u, v):
            kind = "missing"
        elif key not in known:
            kind = "new"
        else:
            kind = "task"
        edges.append(_GraphEdge(u, v, kind))
    return edges, loops


def _loop_marker(angle: float) -> MarkerStyle:
    """A self-loop on a node of unit radius, turned to ``angle`` (radians from +x).

    Matplotlib scales a path marker by its largest coordinate, so two invisible MOVETO corners
    at ±_LOOP_REACH keep the scale the same whatever the angle.
    """
    circle = MplPath.circle(center=(_LOOP_OFFSET, 0.0), radius=_LOOP_RADIUS)
    c, s = np.cos(angle), np.sin(angle)
    verts = circle.vertices @ np.array([[c, s], [-s, c]])
    corners = np.array([[_LOOP_REACH, _LOOP_REACH], [-_LOOP_REACH, -_LOOP_REACH]])
    codes = np.concatenate([[MplPath.MOVETO, MplPath.MOVETO], circle.codes])
    return MarkerStyle(MplPath(np.vstack([corners, verts]), codes))


# A loop of radius 0.75 node radii whose centre sits 1.45 node radii from the node's centre.
_LOOP_RADIUS = 0.75
_LOOP_OFFSET = 1.45
_LOOP_REACH = _LOOP_OFFSET + _LOOP_RADIUS


def _free_direction(agent: AgentId, pos: dict[AgentId, NDArray[np.float64]],
                    edges: Sequence[_GraphEdge]) -> float:
    """The direction (radians) for a self-loop: the middle of the widest gap between the
    node's edges, or away from the team's centre for a node without edges."""
    here = pos[agent]
    angles = sorted(
        float(np.arctan2(*(pos[e.v if e.u == agent else e.u] - here)[::-1]))
        for e in edges if agent in (e.u, e.v) and e.u != e.v
    )
    if not angles:
        away = here - np.mean(list(pos.values()), axis=0)
        return float(np.arctan2(away[1], away[0])) if np.linalg.norm(away) > 0 else np.pi / 2
    gaps = np.diff(angles + [angles[0] + 2.0 * np.pi])
    k = int(np.argmax(gaps))
    return angles[k] + gaps[k] / 2.0


def _draw_graph(
    ax: Axes,
    pos: dict[AgentId, NDArray[np.float64]],
    edges: Sequence[_GraphEdge],
    loops: Sequence[AgentId],
    colors: dict[AgentId, Any],
    title: str,
) -> None:
    styles = {
        "comm": {"colors": _COMM_COLOR, "linewidths": 1.6, "linestyles": "solid"},
        "task": {"colors": "black", "linewidths": 1.6, "linestyles": "solid"},
        "new": {"colors": _NEW_COLOR, "linewidths": 2.0, "linestyles": "solid"},
        "missing": {"colors": _MISSING_COLOR, "linewidths": 1.6, "linestyles": (0, (4, 2.5))},
    }
    for kind, style in styles.items():
        segments = [(pos[e.u], pos[e.v]) for e in edges if e.kind == kind]
        if segments:
            ax.add_collection(LineCollection(segments, zorder=1, gid=f"edges:{kind}", **style))
    points = np.array(list(pos.values()))
    node_radius = np.sqrt(_NODE_SIZE) / 2.0  # points
    for agent in loops:
        angle = _free_direction(agent, pos, edges)
        size = (2.0 * _LOOP_REACH * node_radius) ** 2
        ax.scatter(pos[agent][0], pos[agent][1], s=size, marker=_loop_marker(angle),
                   facecolors="none",
                   edgecolors="black", linewidths=1.3, zorder=1.5, gid="self-loop")
    ids = list(pos)
    ax.scatter(points[:, 0], points[:, 1], s=_NODE_SIZE, c=[colors[a] for a in ids],
               edgecolors="black", linewidths=0.8, zorder=3, gid="nodes")
    for agent in ids:
        ax.text(pos[agent][0], pos[agent][1], str(agent), ha="center", va="center", fontsize=8,
                fontweight="bold", color="white", zorder=4)
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def graph_panel_edges(ax: Axes) -> list[tuple[str, NDArray[np.float64]]]:
    """The edges drawn on a graph panel of :func:`graphs_figure`: (kind, segment) pairs."""
    found: list[tuple[str, NDArray[np.float64]]] = []
    for coll in ax.collections:
        gid = coll.get_gid() or ""
        if gid.startswith("edges:") and isinstance(coll, LineCollection):
            found.extend((gid[6:], np.asarray(seg)) for seg in coll.get_segments())
    return found


def graph_panel_loops(ax: Axes) -> int:
    """How many self-loops (agents with independent tasks) a graph panel draws."""
    return sum(1 for coll in ax.collections if coll.get_gid() == "self-loop")


def graphs_figure(original: Scenario, decomposed: Scenario) -> Figure:
    """The figure of :func:`plot_graphs`: three axes, G_c, G_ψ and G_ψ̄ (Fig. 3c)."""
    pos = graph_positions(original)
    colors = _agent_colors(original.agent_ids)
    fig = _new_figure(11.0, 4.0)
    axes = fig.subplots(1, 3)
    comm = [_GraphEdge(u, v, "comm") for u, v in original.communication]
    _draw_graph(axes[0], pos, comm, [], colors, r"$\mathcal{G}_c$: communication")
    edges, loops = _task_edges(original, original)
    _draw_graph(axes[1], pos, edges, loops, colors, r"$\mathcal{G}_\psi$: tasks of $\psi$")
    edges_bar, loops_bar = _task_edges(decomposed, original)
    _draw_graph(axes[2], pos, edges_bar, loops_bar, colors,
                r"$\mathcal{G}_{\bar\psi}$: tasks of $\bar\psi$")
    # The same square limits in all panels, so that an agent sits at the same place in each,
    # with room for the nodes and loops around the outermost agents.
    points = np.array(list(pos.values()))
    centre = (points.min(axis=0) + points.max(axis=0)) / 2.0
    half = float(np.ptp(points, axis=0).max()) / 2.0 or 1.0
    for ax in axes:
        ax.set_xlim(centre[0] - GRAPH_MARGIN * half, centre[0] + GRAPH_MARGIN * half)
        ax.set_ylim(centre[1] - GRAPH_MARGIN * half, centre[1] + GRAPH_MARGIN * half)
    handles = [
        Line2D([], [], color=_COMM_COLOR, lw=1.6, label="communication edge"),
        Line2D([], [], color="black", lw=1.6, label="task edge in $\\mathcal{E}_c$"),
        Line2D([], [], color=_MISSING_COLOR, lw=1.6, ls=(0, (4, 2.5)),
               label="task edge not in $\\mathcal{E}_c$ (no communication)"),
        Line2D([], [], color=_NEW_COLOR, lw=2.0,
               label="new edge: sub-tasks of paths $\\pi_i^j$"),
        Line2D([], [], marker="o", color="black", markersize=9, markerfacecolor="none",
               linestyle="none", label="self-loop: independent task"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=8, frameon=False,
               handlelength=2.2, columnspacing=1.5)
    return fig


def plot_graphs(original: Scenario, decomposed: Scenario, path: str | os.PathLike[str]) -> None:
    """Write G_c, G_ψ and G_ψ̄ side by side as a PNG (Fig. 3c).

    Parameters
    ----------
    original : the scenario with ψ (its communication graph is G_c).
    decomposed : the scenario with ψ̄, as made by :func:`stldecomp.decompose`.
    path : the PNG file to write; its directory must exist.
    """
    _save_png(graphs_figure(original, decomposed), path)


# ---------------------------------------------------------------------------- predicates
Limits = tuple[tuple[float, float], tuple[float, float]]




def _reference_point(predicate: Predicate) -> NDArray[np.float64]:
    """A point inside B to draw connectors to: the centre, or the Chebyshev centre."""
    return predicate.reference_point()


def _halfspaces(predicate: Predicate) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    hs = predicate.polyhedron()
    if hs is None:
        return None
    return np.asarray(hs[0], dtype=float), np.asarray(hs[1], dtype=float)


def _polygon_2d(
    A: NDArray[np.float64], b: NDArray[np.float64], limits: Limits | None,
    margin: float = CLIP_MARGIN,
) -> NDArray[np.float64] | None:
    """The vertices, in order, of the projection of {z | A z <= b} on (z_0, z_1).

    The set is first clipped to ``limits`` (grown by ``margin`` times their span) in z_0, z_1
    and, for n > 2, to a wide box in the other coordinates. None when the clipped set has no
    interior.
    """
    from scipy.spatial import ConvexHull, QhullError

    n = A.shape[1]
    rows, rhs = [A], [b]
    if limits is not None:
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        for k, (a0, a1) in enumerate(limits[: min(2, n)]):
            grow = margin * (a1 - a0)
            lo[k], hi[k] = a0 - grow, a1 + grow
        wide = 10.0 * max(float(np.max(np.abs(b))), *(abs(v) for lim in limits for v in lim), 1.0)
        lo[2:], hi[2:] = -wide, wide
        rows += [np.eye(n), -np.eye(n)]
        rhs += [hi, -lo]
    try:
        clipped = Polytope(np.vstack(rows), np.concatenate(rhs))
    except ValueError:
        return None
    vertices = clipped.vertices()
    if vertices is None:
        return None
    points = vertices[:, :2] if n >= 2 else np.c_[vertices[:, 0], np.zeros(len(vertices))]
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return None
    return points[hull.vertices]


def draw_predicate(
    ax: Axes,
    predicate: Predicate,
    offset: ArrayLike | None = None,
    *,
    limits: Limits | None = None,
    **style: Any,
) -> Artist | None:
    """Draw the set B = {z | h(z) >= 0} shifted by ``offset``, projected on (z_0, z_1).

    A ball is a circle (the projection of an n-ball is a disc of the same radius), an
    ellipsoid an ellipse (the projection of its shape), a box a
    rectangle, a polytope a polygon; an unbounded polytope (a half-plane, say) is clipped to
    ``limits`` grown by :data:`CLIP_MARGIN`, so pass the view's limits and set them on ``ax``
    afterwards. ``style`` goes to the matplotlib patch. Returns the patch, or None when the
    set does not reach into ``limits``.

    >>> from matplotlib.figure import Figure
    >>> from stldecomp.predicates import Ball
    >>> ax = Figure().subplots()
    >>> draw_predicate(ax, Ball((1.0, 2.0), 0.5), offset=(1.0, 0.0)).center
    (2.0, 2.0)
    >>> patch = draw_predicate(ax, Polytope([[-1.0, 0.0]], [-5.0]), limits=((0, 10), (0, 10)))
    >>> sorted({float(x) for x, _ in patch.get_xy()})
    [5.0, 15.0]
    """
    n = predicate.dim
    shift = np.zeros(n) if offset is None else np.asarray(offset, dtype=float).reshape(n)
    style = {"zorder": 1, **style}
    patch: Artist
    outline = predicate.outline()
    if outline.shape == "circle":
        c = np.asarray(outline.center) + _pad(shift)[:2]
        patch = Circle((float(c[0]), float(c[1])), outline.width / 2.0, **style)
    elif outline.shape == "rectangle" and n >= 2:
        lower = np.asarray(outline.center) + shift[:2]
        patch = Rectangle((float(lower[0]), float(lower[1])), outline.width, outline.height, **style)
    elif outline.shape == "ellipse" and n >= 2:
        c = np.asarray(outline.center) + shift[:2]
        patch = Ellipse((float(c[0]), float(c[1])), outline.width, outline.height,
                        angle=outline.angle, **style)
    else:
        hs = _halfspaces(predicate)
        if hs is None:
            raise TypeError(f"cannot draw a predicate of kind {predicate.kind!r}")
        A, b = hs
        polygon = _polygon_2d(A, b + A @ shift, limits)
        if polygon is None:
            return None
        patch = Polygon(polygon, closed=True, **style)
    ax.add_patch(patch)
    return patch


def _intersection(predicates: Sequence[Predicate]) -> Predicate | None:
    """One predicate for the intersection of polytopes and boxes (None if another kind is
    present or the intersection has no interior)."""
    if len(predicates) == 1:
        return predicates[0]
    parts = [hs for hs in map(_halfspaces, predicates) if hs is not None]
    if len(parts) < len(predicates):
        return None
    try:
        return Polytope(np.vstack([p[0] for p in parts]), np.concatenate([p[1] for p in parts]))
    except ValueError:
        return None


# ------------------------------------------------------------------------------ phases
@dataclass(frozen=True)
class Phase:
    """A panel of the trajectory figure: the time window [start, end] and its tasks."""

    start: float
    end: float
    tasks: tuple[Task, ...]


def phases(tasks: Sequence[Task], t_start: float, t_end: float,
           max_phases: int = MAX_PHASES) -> list[Phase]:
    """Split [t_start, t_end] into the phases of the trajectory figure.

    Active intervals (``[a, b]`` for G, ``[t̄, t̄]`` for F) that overlap or touch form one
    phase; while there are more than ``max_phases``, the two phases with the shortest gap
    between them merge. Phase k runs from the end of phase k-1 (or ``t_start``) to its own end;
    the last one to ``t_end``.

    >>> from stldecomp import Always, Ball, Eventually, Task
    >>> ball = Ball((0.0, 0.0), 1.0)
    >>> ts = [Task(Always(10, 15), ball, agent=1), Task(Eventually(10, 15, at=15), ball, agent=2),
    ...       Task(Always(25, 28), ball, agent=1)]
    >>> [(p.start, p.end, len(p.tasks)) for p in phases(ts, 0.0, 28.0)]
    [(0.0, 15.0, 2), (15.0, 28.0, 1)]
    """
    if max_phases < 1:
        raise ValueError(f"max_phases must be >= 1, got {max_phases}")
    ordered = sorted(tasks, key=lambda t: t.active_interval)
    groups: list[list[Any]] = []  # [start, end, tasks]
    for task in ordered:
        a, b = task.active_interval
        if groups and a <= groups[-1][1]:
            groups[-1][1] = max(groups[-1][1], b)
            groups[-1][2].append(task)
        else:
            groups.append([a, b, [task]])
    while len(groups) > max_phases:
        gaps = [groups[k + 1][0] - groups[k][1] for k in range(len(groups) - 1)]
        k = int(np.argmin(gaps))
        groups[k] = [groups[k][0], groups[k + 1][1], groups[k][2] + groups[k + 1][2]]
        del groups[k + 1]
    if not groups:
        return [Phase(t_start, t_end, ())]
    result: list[Phase] = []
    start = t_start
    for k, (_, b, members) in enumerate(groups):
        end = t_end if k == len(groups) - 1 else min(max(b, start), t_end)
        if end <= start and result:
            # A phase after the trajectory's end: its sets are drawn in the last panel.
            last = result[-1]
            result[-1] = Phase(last.start, last.end, last.tasks + tuple(members))
            continue
        result.append(Phase(start, max(end, start), tuple(members)))
        start = end
    return result


# -------------------------------------------------------------------------- trajectories
def _nearest(times: NDArray[np.float64], t: float) -> int:
    k = int(np.searchsorted(times, t))
    if k <= 0:
        return 0
    if k >= len(times):
        return len(times) - 1
    return k if times[k] - t < t - times[k - 1] else k - 1


def _planar(states: NDArray[np.float64]) -> NDArray[np.float64]:
    """The coordinates shown in a planar view: (z_0, z_1), or (z_0, 0) when n = 1."""
    if states.shape[-1] >= 2:
        return states[..., :2]
    return np.concatenate([states, np.zeros_like(states)], axis=-1)


def _owner(task: Task) -> AgentId:
    """The agent whose colour a task's set takes: i of φ_i, j of φ_ij (x_j ∈ x_i + B_ij)."""
    if task.edge is not None:
        return task.edge[1]
    assert task.agent is not None
    return task.agent


def _middle(task: Task) -> float:
    a, b = task.active_interval
    return 0.5 * (a + b)


@dataclass(frozen=True)
class _Placed:
    """A set to draw in a planar view: B shifted by ``offset``, in the colour of ``owner``."""

    predicate: Predicate
    offset: NDArray[np.float64]
    owner: AgentId
    label: str
    anchor: NDArray[np.float64] | None = None  # x_i(t_m) of a collaborative task
    member: NDArray[np.float64] | None = None  # x_j(t_m) of a collaborative task


def _placed_sets(tasks: Iterable[Task], trajectory: Trajectory,
                 at: Callable[[Task], float] = _middle) -> list[_Placed]:
    """The sets of ``tasks`` placed for a planar view at the instants ``at(task)``.

    A collaborative set B_ij goes to x_i(t) + B_ij; the independent tasks of one agent with the
    same active interval are drawn as one set, their intersection, when it can be formed.
    """
    tasks = list(tasks)
    return (_collaborative_sets([t for t in tasks if t.edge is not None], trajectory, at)
            + _independent_sets([t for t in tasks if t.edge is None]))


def _collaborative_sets(tasks: Iterable[Task], trajectory: Trajectory,
                        at: Callable[[Task], float]) -> list[_Placed]:
    placed = []
    for task in tasks:
        assert task.edge is not None
        i, j = task.edge
        k = _nearest(trajectory.times, at(task))
        xi = trajectory.state(i)[k]
        xj = trajectory.state(j)[k]
        placed.append(_Placed(task.predicate, xi, j, task.id, anchor=xi, member=xj))
    return placed


def _independent_groups(tasks: Iterable[Task]) -> dict[tuple[AgentId, tuple[float, float]],
                                                         list[Task]]:
    """Independent tasks grouped by agent and active interval (they are drawn together)."""
    groups: dict[tuple[AgentId, tuple[float, float]], list[Task]] = {}
    for task in tasks:
        if task.edge is None:
            groups.setdefault((_owner(task), task.active_interval), []).append(task)
    return groups


def _independent_sets(tasks: Iterable[Task]) -> list[_Placed]:
    placed: list[_Placed] = []
    for (agent, _), group in _independent_groups(tasks).items():
        zero = np.zeros(group[0].predicate.dim)
        joint = _intersection([t.predicate for t in group])
        if joint is not None:
            placed.append(_Placed(joint, zero, agent, " ∧ ".join(t.id for t in group)))
        else:
            placed.extend(_Placed(t.predicate, zero, agent, t.id) for t in group)
    return placed


def _view_limits(points: NDArray[np.float64], placed: Iterable[_Placed]) -> Limits:
    """Square-ish limits around the trajectory points and the bounded sets, with a margin."""
    lo = points.min(axis=0)
    hi = points.max(axis=0)
    for item in placed:
        bounds = item.predicate.bounds()
        if bounds is None:
            continue
        b_lo = _planar(bounds[0] + item.offset)
        b_hi = _planar(bounds[1] + item.offset)
        lo = np.minimum(lo, b_lo)
        hi = np.maximum(hi, b_hi)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-9))
    pad = VIEW_MARGIN * span
    if hi[0] - lo[0] < 1e-9 * span or hi[1] - lo[1] < 1e-9 * span:
        pad = max(pad, 0.5 * span)
    return ((float(lo[0] - pad), float(hi[0] + pad)), (float(lo[1] - pad), float(hi[1] + pad)))


def _set_style(item: _Placed, colors: dict[AgentId, Any]) -> dict[str, Any]:
    color = colors[item.owner]
    if item.anchor is not None:
        return {"facecolor": (*color[:3], 0.18), "edgecolor": color, "linewidth": 1.2}
    return {"facecolor": (*color[:3], 0.07), "edgecolor": color, "linewidth": 1.0,
                "linestyle": (0, (5, 3))}


def _draw_placed(ax: Axes, item: _Placed, colors: dict[AgentId, Any], limits: Limits,
                 *, label: bool = True) -> list[Artist]:
    """Draw a placed set (and, for a collaborative task, x_i(t_m), x_j(t_m) and a connector);
    return the artists made."""
    color = colors[item.owner]
    predicate = _embed(item.predicate)
    offset = _pad(item.offset)
    artists: list[Artist] = []
    if item.anchor is None and _covers_view(predicate, offset, limits):
        return artists  # it does not constrain the coordinates shown (z >= 0 seen from above)
    patch = draw_predicate(ax, predicate, offset, limits=limits, **_set_style(item, colors))
    if patch is not None:
        artists.append(patch)
    if item.anchor is not None and item.member is not None:
        anchor = _planar(item.anchor)
        member = _planar(item.member)
        ref = _planar(_reference_point(item.predicate) + item.offset)
        artists += ax.plot(*np.c_[anchor, ref], color=color, lw=0.7, ls=":", zorder=2)
        artists += ax.plot(*anchor, marker="o", ms=5, mfc="white", mec=color, mew=1.2, zorder=4)
        artists += ax.plot(*member, marker="o", ms=3.5, color=color, zorder=4)
    if label and patch is not None:
        where, toward = _label_point(predicate, offset, limits)
        if where is not None:
            sx, sy = np.sign(toward)
            artists.append(ax.annotate(
                item.label, (float(where[0]), float(where[1])), xytext=(3.0 * sx, 3.0 * sy),
                textcoords="offset points",
                fontsize=6, color="0.15", zorder=5, annotation_clip=True,
                bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7},
                ha={1.0: "left", -1.0: "right"}.get(sx, "center"),
                va={1.0: "bottom", -1.0: "top"}.get(sy, "center")))
    return artists


def _covers_view(predicate: Predicate, offset: NDArray[np.float64], limits: Limits) -> bool:
    """Whether the projection of an unbounded set covers the whole view."""
    hs = _halfspaces(predicate)
    if hs is None or predicate.bounds() is not None:
        return False
    A, b = hs
    visible = _polygon_2d(A, b + A @ offset, limits, margin=0.0)
    if visible is None:
        return False
    x, y = visible[:, 0], visible[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))
    (x0, x1), (y0, y1) = limits
    return area >= (1.0 - 1e-9) * (x1 - x0) * (y1 - y0)


def _label_point(predicate: Predicate, offset: NDArray[np.float64],
                 limits: Limits) -> tuple[NDArray[np.float64] | None, NDArray[np.float64]]:
    """Where a set's label goes, and the direction it extends to from there: just above a
    bounded set; for an unbounded one, the corner of its visible part nearest the middle of
    the view (x >= 5 ∧ y <= -5 is labelled at (5, -5)), extending into the set."""
    bounds = predicate.bounds()
    if bounds is not None:
        lo, hi = _planar(bounds[0] + offset), _planar(bounds[1] + offset)
        return np.array([(lo[0] + hi[0]) / 2.0, hi[1]]), np.array([0.0, 1.0])
    hs = _halfspaces(predicate)
    if hs is None:
        return None, np.zeros(2)
    A, b = hs
    visible = _polygon_2d(A, b + A @ offset, limits, margin=-VIEW_MARGIN)
    if visible is None:
        return None, np.zeros(2)
    middle = np.array([sum(limits[0]), sum(limits[1])]) / 2.0
    corner = visible[int(np.argmin(np.linalg.norm(visible - middle, axis=1)))]
    return corner, visible.mean(axis=0) - corner


def _embed(predicate: Predicate) -> Predicate:
    """A 1-D predicate as a 2-D one for a planar view: a slab, unbounded in the second
    coordinate (the planar view of n = 1 puts every state on the line y = 0)."""
    if predicate.dim >= 2:
        return predicate
    hs = _halfspaces(predicate)
    if hs is None:  # a round set: its interval [lo, hi]
        lo, hi = _bounds_of(predicate)
        return Polytope([[1.0, 0.0], [-1.0, 0.0]], [hi[0], -lo[0]])
    A, b = hs
    return Polytope(np.c_[A, np.zeros(len(A))], b)


def _bounds_of(predicate: Predicate) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    bb = predicate.bounds()
    if bb is None:
        raise TypeError(f"cannot draw a predicate of kind {predicate.kind!r}")
    return bb


def _pad(offset: NDArray[np.float64]) -> NDArray[np.float64]:
    return offset if offset.size >= 2 else np.r_[offset, 0.0]


def _draw_arrows(ax: Axes, xy: NDArray[np.float64], color: Any, span: float) -> None:
    """:data:`ARROWS_PER_PATH` arrow heads along a path, evenly spaced by arc length."""
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    length = float(steps.sum())
    if length < 0.02 * span:
        return
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    half = 0.012 * span
    for k in range(ARROWS_PER_PATH):
        s = length * (k + 1) / (ARROWS_PER_PATH + 1)
        p0 = np.array([np.interp(s - half, arc, xy[:, d]) for d in range(2)])
        p1 = np.array([np.interp(s + half, arc, xy[:, d]) for d in range(2)])
        if np.linalg.norm(p1 - p0) < 1e-12:
            continue
        ax.add_patch(FancyArrowPatch(tuple(p0), tuple(p1), arrowstyle="-|>", mutation_scale=11, color=color,
                                     lw=0, shrinkA=0, shrinkB=0, zorder=3))


def _window(times: NDArray[np.float64], start: float, end: float) -> NDArray[np.intp]:
    """Sample indices of [start, end], including the samples at both ends (the panels join)."""
    lo = _nearest(times, start)
    hi = _nearest(times, end)
    return np.arange(lo, max(hi, lo) + 1)


def _dim_note(dim: int) -> str:
    return f" (projection of $\\mathbb{{R}}^{dim}$ onto $(x, y)$)" if dim > 2 else ""


#: Heading marks (unicycles) drawn along each path in each trajectory panel, and their length
#: as a fraction of the view's span.
HEADING_MARKS: int = 8
HEADING_LENGTH: float = 0.035


def _draw_headings(ax: Axes, xy: NDArray[np.float64], theta: NDArray[np.float64], color: Any,
                   span: float, agent: Any) -> None:
    """Short segments from the position in the direction of the heading θ, evenly in time."""
    picks = np.unique(np.linspace(0, len(xy) - 1, HEADING_MARKS).round().astype(int))
    length = HEADING_LENGTH * span
    u, v = np.cos(theta[picks]) * length, np.sin(theta[picks]) * length
    ax.quiver(xy[picks, 0], xy[picks, 1], u, v, color=color, angles="xy", scale_units="xy",
              scale=1.0, width=0.004, headwidth=3.0, headlength=3.5, zorder=4,
              gid=f"heading:{agent}")


def trajectories_figure(original: Scenario, decomposed: Scenario,
                        trajectory: Trajectory,
                        headings: Mapping[Any, NDArray[np.float64]] | None = None) -> Figure:
    """The figure of :func:`plot_trajectories`: one axis per phase (:func:`phases`).

    ``headings`` maps agents (unicycles) to their heading θ(t_k) at the trajectory's samples;
    they are drawn as short arrows along the path."""
    del decomposed  # the sets drawn are those of ψ, the task the run must satisfy
    times = trajectory.times
    split = phases(original.tasks, float(times[0]), float(times[-1]))
    colors = _agent_colors(trajectory.agents)
    if trajectory.dim == 1:
        return _trajectories_figure_1d(original, trajectory, split, colors)
    planar = _planar(trajectory.states)  # (T, N, 2)
    placed = [_placed_sets(p.tasks, trajectory) for p in split]
    limits = _view_limits(planar.reshape(-1, 2), [s for group in placed for s in group])
    span = max(limits[0][1] - limits[0][0], limits[1][1] - limits[1][0])
    # Panels as wide as the view asks, side by side, at least wide enough for the legend.
    width = max(4.3 * len(split), 7.0)
    aspect = (limits[1][1] - limits[1][0]) / (limits[0][1] - limits[0][0])
    height = float(np.clip(min(width / len(split), 5.0) * aspect + 1.3, 3.2, 7.5))
    fig = _new_figure(width, height)
    axes = np.atleast_1d(fig.subplots(1, len(split), sharex=True, sharey=True))
    for ax, phase, sets in zip(axes, split, placed):
        window = _window(times, phase.start, phase.end)
        for item in sets:
            _draw_placed(ax, item, colors, limits)
        for a, agent in enumerate(trajectory.agents):
            xy = planar[window, a]
            color = colors[agent]
            ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.5, zorder=2, gid=f"path:{agent}")
            if headings is not None and agent in headings:
                _draw_headings(ax, xy, np.asarray(headings[agent])[window], color, span, agent)
            else:
                _draw_arrows(ax, xy, color, span)
            ax.plot(*xy[0], zorder=5, **_START)
            ax.plot(*xy[-1], zorder=5, **_END)
            ax.annotate(str(agent), xy[0], xytext=(5, 4), textcoords="offset points",
                        fontsize=8, color=color, fontweight="bold", zorder=6)
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(_window_title(times[window[0]], times[window[-1]], first=phase is split[0]),
                     fontsize=10)
        ax.set_xlabel("$x$")
        ax.grid(True, lw=0.4, alpha=0.4)
    axes[0].set_ylabel("$y$")
    handles = [
        Line2D([], [], label="start of the panel", **_START),
        Line2D([], [], label="end of the panel", **_END),
        Patch(facecolor=(0.5, 0.5, 0.5, 0.25), edgecolor="0.3",
              label=r"set of $e_{ij}$ placed at $x_i(t_m)$, colour of $j$"),
        Line2D([], [], marker="o", ms=5, mfc="white", mec="0.3", ls="none",
               label=r"$x_i(t_m)$"),
        Line2D([], [], marker="o", ms=3.5, color="0.3", ls="none", label=r"$x_j(t_m)$"),
        Patch(facecolor=(0.5, 0.5, 0.5, 0.1), edgecolor="0.3", ls=(0, (5, 3)),
              label="set of an independent task"),
    ]
    if headings:
        handles.append(Line2D([], [], marker=r"$\rightarrow$", ms=9, color="0.3", ls="none",
                              label=r"heading $\theta$ (unicycle)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    fig.suptitle(f"{original.name}: trajectories{_dim_note(trajectory.dim)}; "
                 "$t_m$ = middle of a task's active interval", fontsize=10)
    return fig


def _window_title(t0: float, t1: float, first: bool) -> str:
    left = "[" if first else "("
    return f"$t \\in {left}{t0:g}, {t1:g}]$"


def _band_1d(predicate: Predicate, shift: float) -> tuple[float, float]:
    """The interval shift + B of a 1-D set (end points may be infinite)."""
    hs = _halfspaces(predicate)
    if hs is None:  # a round set: its interval
        low, high = _bounds_of(predicate)
        return float(low[0]) + shift, float(high[0]) + shift
    lo, hi = -np.inf, np.inf
    for row, rhs in zip(hs[0][:, 0], hs[1]):  # row * (z - shift) <= rhs
        bound = rhs / row + shift
        if row > 0:
            hi = min(hi, bound)
        else:
            lo = max(lo, bound)
    return float(lo), float(hi)


def _trajectories_figure_1d(original: Scenario, trajectory: Trajectory, split: list[Phase],
                            colors: dict[AgentId, Any]) -> Figure:
    """n = 1: the states over time; a task's set is a band over its active interval (a
    collaborative set B_ij placed at x_i(t_m))."""
    times = trajectory.times
    duration = float(times[-1] - times[0]) or 1.0
    states = trajectory.states[:, :, 0]
    bands = []
    for task in (t for phase in split for t in phase.tasks):
        a, b = task.active_interval
        if b - a < 0.01 * duration:  # an F task's instant t̄: a narrow band
            a, b = a - 0.005 * duration, b + 0.005 * duration
        k = _nearest(times, _middle(task))
        shift = 0.0 if task.edge is None else float(trajectory.state(task.edge[0])[k, 0])
        owner = _owner(task)
        bands.append((a, b, *_band_1d(task.predicate, shift), owner))
    finite = [states.min(), states.max()] + [v for band in bands for v in band[2:4]
                                             if np.isfinite(v)]
    lo, hi = float(min(finite)), float(max(finite))
    pad = 0.1 * max(hi - lo, 1.0)
    lo, hi = lo - pad, hi + pad
    fig = _new_figure(8.0, 4.2)
    ax = fig.subplots()
    for a, b, z0, z1, owner in bands:
        z0, z1 = max(z0, lo - pad), min(z1, hi + pad)
        ax.add_patch(Rectangle((a, z0), b - a, z1 - z0, facecolor=(*colors[owner][:3], 0.18),
                               edgecolor=colors[owner], lw=1.0, zorder=1))
    for a, agent in enumerate(trajectory.agents):
        ax.plot(times, states[:, a], color=colors[agent], lw=1.5, label=f"agent {agent}")
        ax.plot(times[0], states[0, a], zorder=5, **_START)
        ax.plot(times[-1], states[-1, a], zorder=5, **_END)
    for phase in split[1:]:
        ax.axvline(phase.start, color="0.5", lw=0.8, ls="--")
    ax.set_ylim(lo, hi)
    ax.set_xlabel("$t$")
    ax.set_ylabel("$x$")
    ax.grid(True, lw=0.4, alpha=0.4)
    ax.legend(fontsize=8, ncol=4, loc="upper left")
    ax.set_title(f"{original.name}: states over time; bands: the tasks' sets over their active "
                 r"intervals, $e_{ij}$ placed at $x_i(t_m)$", fontsize=9)
    return fig


def plot_trajectories(original: Scenario, decomposed: Scenario, trajectory: Trajectory,
                      path: str | os.PathLike[str],
                      headings: Mapping[Any, NDArray[np.float64]] | None = None) -> None:
    """Write the agents' paths and the target sets of ψ as a PNG (Fig. 3a-b).

    One panel per phase (:func:`phases`); see the module docstring for what is drawn. For
    n >= 3 the view is the projection onto the first two coordinates, for n = 1 the state over
    time.

    Parameters
    ----------
    original : the scenario with ψ; its tasks' sets are drawn.
    decomposed : the scenario with ψ̄ (kept for a uniform signature; its sub-task boxes are not
        drawn, ψ is what the run must satisfy).
    trajectory : the sampled run.
    path : the PNG file to write; its directory must exist.
    headings : optional, agent -> heading θ at every sample (unicycles), drawn as arrows.
    """
    _save_png(trajectories_figure(original, decomposed, trajectory, headings), path)


# ---------------------------------------------------------------------------- robustness
def _signal(task: Task, trajectory: Trajectory) -> NDArray[np.float64]:
    """x_i(t_k) or e_ij(t_k), the argument of the task's h."""
    if task.edge is None:
        return trajectory.state(_owner(task))
    return trajectory.relative(*task.edge)


def _short_description(task: Task) -> str:
    """``G[10,15] e(5,8)`` or ``F[25,28] t̄=27 x_6``: operator, interval, t̄ and signal."""
    a, b = task.interval
    where = f"x_{task.agent}" if task.edge is None else f"e({task.edge[0]},{task.edge[1]})"
    at = ""
    if task.is_eventually and getattr(task.operator, "at", None) is not None:
        at = f" t̄={task.active_interval[0]:g}"
    return f"{task.operator.symbol}[{a:g},{b:g}]{at} {where}"


def _robustness_ylim(h: NDArray[np.float64], times: NDArray[np.float64],
                     task: Task) -> tuple[float, float]:
    """y-limits that keep the task's interval readable: h from its lowest value, but not
    below :data:`ROBUSTNESS_CONTEXT` times the largest |h| on the interval (and the zero line
    always in view)."""
    a, b = task.interval
    window = _window(times, a, b)
    scale = max(float(np.max(np.abs(h[window]))), 1e-9)
    lo = max(float(h.min()), -ROBUSTNESS_CONTEXT * scale)
    hi = min(float(h.max()), ROBUSTNESS_CONTEXT * scale)
    lo, hi = min(lo, 0.0), max(hi, 0.0)
    pad = 0.08 * max(hi - lo, 1e-9)
    return lo - pad, hi + pad


def robustness_figure(trajectory: Trajectory, tasks: Sequence[Task]) -> Figure:
    """The figure of :func:`plot_robustness`: one axis per task (at most
    :data:`MAX_ROBUSTNESS_PANELS`)."""
    shown = list(tasks)[:MAX_ROBUSTNESS_PANELS]
    columns = max(1, min(ROBUSTNESS_COLUMNS, len(shown)))
    rows = max(1, -(-len(shown) // columns))
    fig = _new_figure(max(2.8 * columns, 7.0), 1.9 * rows + 0.8)
    axes = np.atleast_1d(fig.subplots(rows, columns, sharex=True, squeeze=False)).ravel()
    times = trajectory.times
    for ax, task in zip(axes, shown):
        h = task.predicate.h(_signal(task, trajectory))
        rho = task_robustness(task, trajectory)
        ok = rho > 0
        a, b = task.interval
        shade = "#2ca02c" if ok else "#d62728"
        if b > a:
            ax.axvspan(a, b, color=shade, alpha=0.13, lw=0, gid="interval")
        else:
            ax.axvline(a, color=shade, alpha=0.5, lw=3, gid="interval")
        if task.is_eventually:
            ax.axvline(task.active_interval[0], color=shade, lw=0.9, ls=":")
        ax.axhline(0.0, color="0.3", lw=0.7, ls="--")
        ax.plot(times, h, color="#1f77b4", lw=1.3)
        ax.set_title(f"{task.id}  {_short_description(task)}", fontsize=7, loc="left")
        ax.set_title(f"ρ = {rho:.3g}", fontsize=7, loc="right", color=shade, fontweight="bold")
        ax.set_ylim(*_robustness_ylim(h, times, task))
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.4)
    for ax in axes[len(shown):]:
        ax.set_visible(False)
    # The lowest visible panel of each column carries the time axis.
    for column in range(columns):
        panels = axes[column:len(shown):columns]
        if len(panels) == 0:  # fewer tasks than columns, or none at all
            continue
        lowest = panels[-1]
        lowest.xaxis.set_tick_params(labelbottom=True)
        lowest.set_xlabel("$t$", fontsize=8)
    for ax in axes[::columns]:
        ax.set_ylabel("$h$", fontsize=8)
    title = ("predicate value $h$ of each task over time; shaded: the task's interval "
             "(green: $\\rho^\\phi(x,0) > 0$, red: not)\n"
             f"dotted: $\\bar t$ of F; $h$ axes clipped at {ROBUSTNESS_CONTEXT:g}× the largest "
             "$|h|$ on the interval")
    if len(shown) < len(tasks):
        title += f"\nfirst {len(shown)} of {len(tasks)} tasks"
    fig.suptitle(title, fontsize=9)
    return fig


def plot_robustness(trajectory: Trajectory, tasks: Sequence[Task],
                    path: str | os.PathLike[str]) -> None:
    """Write how each task is doing over the run as a PNG.

    One panel per task: the predicate value h(x_i(t)) or h(e_ij(t)) (the robustness ρ^μ of
    the predicate at t, Sec. II-A), the zero line, the task's interval shaded green when the
    task's robustness ρ^φ(x, 0) > 0 and red otherwise, and ρ^φ(x, 0) itself. At most
    :data:`MAX_ROBUSTNESS_PANELS` tasks are shown; the title says when some were left out.

    Parameters
    ----------
    trajectory : the sampled run.
    tasks : the tasks to show, e.g. those of ψ (``original.tasks``) or of ψ̄.
    path : the PNG file to write; its directory must exist.
    """
    _save_png(robustness_figure(trajectory, tasks), path)


# ----------------------------------------------------------------------------- animation
def _frame_indices(n_samples: int, max_frames: int) -> NDArray[np.intp]:
    """At most ``max_frames`` sample indices, evenly spread, always with the first and last."""
    count = max(1, min(n_samples, max_frames))
    return np.unique(np.round(np.linspace(0, n_samples - 1, count)).astype(np.intp))


def _at_sample(times: NDArray[np.float64], k: int) -> Callable[[Task], float]:
    """The instant rule 'every task at sample k' for :func:`_collaborative_sets`."""
    return lambda _task: float(times[k])


def _active(task: Task, t: float) -> bool:
    a, b = task.interval
    return a <= t <= b


def animate(original: Scenario, decomposed: Scenario, trajectory: Trajectory,
            path: str | os.PathLike[str], fps: int = 20, *, max_frames: int = MAX_FRAMES) -> None:
    """Write an animated GIF of the run.

    Each frame shows the trails so far, the agents (with their ids) and their communication
    links (edges of G_c, grey; under a communication model the links of that instant, and in
    dashed red those lost since the previous frame), and the sets of the tasks of ψ whose interval [a, b] contains
    t: a collaborative set B_ij placed at x_i(t), an independent set in place. The trajectory
    is subsampled evenly to at most ``max_frames`` frames (first and last sample included).
    For n >= 3 the frames show the projection onto the first two coordinates, for n = 1 the
    line of the states.

    Parameters
    ----------
    original : the scenario with ψ and G_c.
    decomposed : the scenario with ψ̄ (kept for a uniform signature).
    trajectory : the sampled run.
    path : the GIF file to write; its directory must exist.
    fps : frames per second.
    max_frames : the largest number of frames.
    """
    from matplotlib.animation import PillowWriter

    del decomposed
    if fps < 1:
        raise ValueError(f"fps must be >= 1, got {fps}")
    if max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    times = trajectory.times
    planar = _planar(trajectory.states)
    colors = _agent_colors(trajectory.agents)
    frames = _frame_indices(len(times), max_frames)
    collaborative = [t for t in original.tasks if t.edge is not None]
    moving = [item for task in collaborative for k in _window(times, *task.interval)
              for item in _collaborative_sets([task], trajectory, _at_sample(times, int(k)))]
    limits = _view_limits(planar.reshape(-1, 2), moving)

    # A fixed layout (no layout engine): every frame must have the same size.
    fig = Figure(figsize=(5.6, 5.6))
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.08, top=0.93)
    ax = fig.subplots()
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, lw=0.4, alpha=0.4)
    # A fixed title position: the automatic one measures every tick label on every frame.
    title = ax.set_title("", fontsize=10, y=1.01)
    # Independent sets do not move: draw each group once and show it while it is active.
    regions = []
    for group in _independent_groups(original.tasks).values():
        artists = [artist for item in _independent_sets(group)
                   for artist in _draw_placed(ax, item, colors, limits)]
        regions.append((group, artists))
    links = LineCollection([], colors="0.6", linewidths=0.8, zorder=1.5)
    ax.add_collection(links)
    comm = [(trajectory.index(u), trajectory.index(v)) for u, v in original.communication]
    shown = list(comm)
    broken = LineCollection([], colors="tab:red", linewidths=1.6, linestyles="--", zorder=1.6)
    ax.add_collection(broken)
    trails, dots, names = [], [], []
    for a, agent in enumerate(trajectory.agents):
        color = colors[agent]
        ax.plot(*planar[0, a], zorder=3, **{**_START, "markersize": 5})
        trails += ax.plot([], [], color=color, lw=1.2, alpha=0.5, zorder=2)
        dots += ax.plot([], [], marker="o", ms=8, color=color, mec="black", mew=0.6,
                        ls="none", zorder=4)
        names.append(ax.annotate(str(agent), planar[0, a], xytext=(5, 4),
                                 textcoords="offset points", fontsize=8, color=color,
                                 fontweight="bold", zorder=5))
    moving_artists: list[Artist] = []

    def draw(k: int) -> None:
        t = float(times[k])
        for group, artists in regions:
            visible = any(_active(task, t) for task in group)
            for artist in artists:
                artist.set_visible(visible)
        for artist in moving_artists:
            artist.remove()
        moving_artists.clear()
        active = [task for task in collaborative if _active(task, t)]
        for item in _collaborative_sets(active, trajectory, lambda _task: t):
            moving_artists.extend(_draw_placed(ax, item, colors, limits))
        if original.network is not None:
            # G_c changes with range and events: the links of this frame, and in red the
            # links lost since the previous frame.
            from .graphs import links_at

            now = [(trajectory.index(u), trajectory.index(v)) for u, v in links_at(
                original, t, {a: trajectory.states[k, n] for n, a in enumerate(trajectory.agents)})]
            lost = [e for e in shown if e not in now and e[::-1] not in now]
            shown[:] = now
            comm[:] = now
            broken.set_segments([(planar[k, u], planar[k, v]) for u, v in lost])
        links.set_segments([(planar[k, u], planar[k, v]) for u, v in comm])
        for a in range(len(trajectory.agents)):
            trails[a].set_data(planar[: k + 1, a, 0], planar[: k + 1, a, 1])
            dots[a].set_data([planar[k, a, 0]], [planar[k, a, 1]])
            names[a].xy = tuple(planar[k, a])
        title.set_text(f"{original.name}: $t$ = {t:.2f}{_dim_note(trajectory.dim)}")

    def write(tmp: str) -> None:
        writer = PillowWriter(fps=fps)
        with writer.saving(fig, tmp, dpi=ANIMATION_DPI):
            for k in frames:
                draw(int(k))
                writer.grab_frame()

    _write_atomically(path, write)
