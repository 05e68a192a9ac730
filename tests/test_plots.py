"""Figures of a decomposition and a run (paper Fig. 3): graphs, trajectories, robustness, GIF."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.patches import Circle, Polygon, Rectangle
from PIL import Image

from stldecomp import (
    Always,
    Ball,
    Box,
    Eventually,
    Polytope,
    Scenario,
    Task,
    decompose,
    load_scenario,
    plots,
)
from stldecomp.errors import ScenarioError
from stldecomp.scenario import edge_key
from stldecomp.stl import Trajectory, task_robustness

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_8_agents.yaml"

#: Samples of the synthetic trajectories.
SAMPLES = 57
#: Frames of the test animations (kept small: every frame is a full render).
FRAMES = 4
#: Agreement of a drawn position with the one computed here.
POSITION_TOL = 1e-9

# The paper example's two formations (Sec. VI), solved from the centres of the tasks' balls.
# Star, held on [10, 15]: x_6 = (0, 1) (y_6 >= 0 at t = 15), x_4 = x_6 + (10, -10),
# x_5 = x_6 + (-10, -10), x_8 = x_5 + (-15, 15), x_2 = x_5 + (-15, -15), x_3 = x_4 + (15, -15),
# x_7 = x_4 + (15, 15); x_1 is free.
STAR = {1: (0, -10), 2: (-25, -24), 3: (25, -24), 4: (10, -9), 5: (-10, -9), 6: (0, 1),
        7: (25, 6), 8: (-25, 6)}
# Triangles, held on [25, 28]: x_1 = (8, -8) (x >= 5, y <= -5), x_2 = x_1 + (-8, -8),
# x_3 = x_2 + (16, 0); x_6 = (8, 8) (x >= 5, y >= 5), x_8 = x_6 + (-8, 8), x_7 = x_8 + (16, 0).
TRIANGLES = {**STAR, 1: (8, -8), 2: (0, -16), 3: (16, -16), 6: (8, 8), 7: (16, 16), 8: (0, 16)}


def straight_lines(scenario: Scenario, knots: dict[float, dict], samples: int = SAMPLES) -> Trajectory:
    """Piecewise straight lines from the initial states through the states given at ``knots``."""
    times = np.linspace(0.0, max(knots), samples)
    key_times = [0.0, *knots]
    states = []
    for agent in scenario.agent_ids:
        points = np.array([scenario.agents[agent], *(knots[t][agent] for t in knots)], float)
        states.append(np.stack([np.interp(times, key_times, points[:, k])
                                for k in range(scenario.dim)], axis=1))
    return Trajectory(times, np.stack(states, axis=1), scenario.agent_ids)


# ------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def line_2d():
    """Three agents on a line, 1-2-3; a ball task on (1, 3) must be decomposed."""
    s = Scenario(
        name="line-2d", dim=2,
        agents={1: (0.0, 0.0), 2: (4.0, 0.0), 3: (8.0, 1.0)},
        communication=((1, 2), (2, 3)),
        tasks=(
            Task(Always(2, 4), Ball((6.0, 0.0), 1.5), edge=(1, 3), id="phi_13"),
            Task(Always(1, 3), Box((3.0, 0.5), (2.0, 2.0)), edge=(1, 2), id="phi_12"),
            Task(Eventually(3, 5, at=4), Polytope([[0.0, -1.0]], [-1.0]), agent=2, id="phi_2"),
        ),
    )
    end = {1: (1.0, 0.0), 2: (4.0, 1.5), 3: (7.0, 0.5)}
    return s, decompose(s).scenario, straight_lines(s, {5.0: end})


@pytest.fixture(scope="module")
def space_3d():
    """Three agents in R^3 with a ball and a box task, one to decompose."""
    s = Scenario(
        name="space-3d", dim=3,
        agents={"a": (0.0, 0.0, 0.0), "b": (3.0, 1.0, 0.0), "c": (6.0, 0.0, 2.0)},
        communication=(("a", "b"), ("b", "c")),
        tasks=(
            Task(Always(1, 3), Ball((5.0, 0.0, 1.0), 1.0), edge=("a", "c"), id="phi_ac"),
            Task(Eventually(0, 4), Box((3.0, 0.0, 0.0), (1.0, 1.0, 1.0)), edge=("a", "b")),
            Task(Always(2, 4), Polytope([[0.0, 0.0, -1.0]], [0.0]), agent="c"),
        ),
    )
    end = {"a": (0.5, 0.0, 0.0), "b": (3.0, 0.0, 0.0), "c": (5.5, 0.0, 1.0)}
    return s, decompose(s).scenario, straight_lines(s, {4.0: end})


@pytest.fixture(scope="module")
def line_1d():
    """Two agents on the real line (n = 1): states are plotted over time."""
    s = Scenario(
        name="line-1d", dim=1, agents={1: (0.0,), 2: (1.0,)}, communication=((1, 2),),
        tasks=(Task(Always(2, 3), Ball((2.0,), 0.5), edge=(1, 2)),
               Task(Eventually(1, 3), Polytope([[-1.0]], [-0.5]), agent=1)),
    )
    return s, s, straight_lines(s, {3.0: {1: (0.6,), 2: (2.5,)}})


@pytest.fixture(scope="module")
def paper():
    """The paper's 8-agent example, decomposed, with a run through its two formations."""
    s = load_scenario(EXAMPLE)
    knots = {10.0: STAR, 15.0: STAR, 25.0: TRIANGLES, 28.0: TRIANGLES}
    return s, decompose(s).scenario, straight_lines(s, knots, samples=281)


SCENARIOS = ["line_2d", "space_3d", "line_1d", "paper"]


def assert_image(path: Path, fmt: str) -> Image.Image:
    assert path.stat().st_size > 0
    image = Image.open(path)
    assert image.format == fmt
    assert image.width >= 300 and image.height >= 300
    assert len(image.convert("RGB").getcolors(maxcolors=1 << 20) or ()) > 2, "blank picture"
    return image


def only(directory: Path, *names: str) -> None:
    """The directory holds exactly these files (no temporary file left behind)."""
    assert sorted(p.name for p in directory.iterdir()) == sorted(names)


# ------------------------------------------------------------------------- every figure
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_figure_is_a_valid_picture(name, request, tmp_path):
    original, decomposed, trajectory = request.getfixturevalue(name)
    plots.plot_graphs(original, decomposed, tmp_path / "graphs.png")
    plots.plot_trajectories(original, decomposed, trajectory, tmp_path / "trajectories.png")
    plots.plot_robustness(trajectory, original.tasks, tmp_path / "robustness.png")
    plots.animate(original, decomposed, trajectory, tmp_path / "run.gif", fps=10,
                  max_frames=FRAMES)
    for png in ("graphs.png", "trajectories.png", "robustness.png"):
        assert_image(tmp_path / png, "PNG")
    gif = assert_image(tmp_path / "run.gif", "GIF")
    assert gif.n_frames == FRAMES
    assert gif.info["duration"] == pytest.approx(100, abs=1)  # 10 frames per second
    only(tmp_path, "graphs.png", "trajectories.png", "robustness.png", "run.gif")


def test_the_figures_do_not_touch_pyplot_or_the_global_backend(tmp_path):
    # pyplot owns the global figure manager and switches the backend; it must stay unimported.
    code = f"""
import sys
from stldecomp import Scenario, Task, Always, Ball
from stldecomp.plots import plot_graphs
s = Scenario(name="p", dim=2, agents={{1: (0, 0), 2: (1, 0)}}, communication=((1, 2),),
             tasks=(Task(Always(0, 1), Ball((1, 0), 1), edge=(1, 2)),))
plot_graphs(s, s, {str(tmp_path / "g.png")!r})
assert "matplotlib.pyplot" not in sys.modules
"""
    subprocess.run([sys.executable, "-c", code], check=True)
    assert_image(tmp_path / "g.png", "PNG")


# -------------------------------------------------------------------------------- graphs
def edges_of(ax, pos) -> dict[str, set[frozenset]]:
    """The drawn edges of a graph panel by kind, as unordered agent pairs."""
    where = {tuple(np.round(p, 9)): agent for agent, p in pos.items()}
    found: dict[str, set[frozenset]] = {}
    for kind, segment in plots.graph_panel_edges(ax):
        u, v = (where[tuple(np.round(point, 9))] for point in segment)
        found.setdefault(kind, set()).add(frozenset((u, v)))
    return found


def test_paper_graphs_show_Gc_Gpsi_and_Gpsibar_as_in_fig_3c(paper):
    original, decomposed, _ = paper
    fig = plots.graphs_figure(original, decomposed)
    assert len(fig.axes) == 3
    pos = plots.graph_positions(original)
    gc, gpsi, gbar = (edges_of(ax, pos) for ax in fig.axes)
    comm = {edge_key(*e) for e in original.communication}
    assert gc == {"comm": comm}
    # Fig. 3c: (2,5), (3,2), (3,4), (7,4), (8,5), (7,8) in G_ψ are the edges to decompose.
    caption = {edge_key(*e) for e in [(2, 5), (3, 2), (3, 4), (7, 4), (8, 5), (7, 8)]}
    assert gpsi["missing"] == caption
    assert gpsi["task"] == {edge_key(*e) for e in [(6, 4), (6, 5), (1, 2), (6, 8)]}
    # G_ψ̄ has only communication edges; the new ones carry sub-tasks of the paths.
    assert "missing" not in gbar
    assert gbar["task"] | gbar["new"] <= comm
    assert gbar["new"] == {edge_key(*e) for e in [(1, 5), (1, 3), (1, 4), (6, 7)]}
    # Agents 1 and 6 have independent tasks: self-loops in G_ψ and G_ψ̄ only.
    assert [plots.graph_panel_loops(ax) for ax in fig.axes] == [0, 2, 2]


def test_every_panel_puts_an_agent_at_the_same_place(paper):
    fig = plots.graphs_figure(*paper[:2])
    nodes = [next(c for c in ax.collections if c.get_gid() == "nodes").get_offsets()
             for ax in fig.axes]
    np.testing.assert_array_equal(nodes[0], nodes[1])
    np.testing.assert_array_equal(nodes[0], nodes[2])
    assert len({ax.get_xlim() for ax in fig.axes}) == 1
    assert len({ax.get_ylim() for ax in fig.axes}) == 1


def test_initial_states_are_the_node_positions_when_they_draw_cleanly(line_2d):
    original = line_2d[0]
    pos = plots.graph_positions(original)
    for agent, state in original.agents.items():
        np.testing.assert_array_equal(pos[agent], state)


def test_an_edge_through_a_third_agent_gives_a_deterministic_layout(paper):
    # In the paper example the edge (1, 5) passes 0.7 from agent 2 at (-10, 11).
    original = paper[0]
    first, again = plots.graph_positions(original), plots.graph_positions(original)
    assert any(not np.allclose(first[a], s) for a, s in original.agents.items())
    for agent in original.agent_ids:
        np.testing.assert_array_equal(first[agent], again[agent])
    points = np.array(list(first.values()))
    gaps = np.linalg.norm(points[:, None] - points[None], axis=-1) + np.eye(len(points)) * 1e9
    diameter = np.ptp(points, axis=0).max()
    assert gaps.min() >= plots.MIN_NODE_SEPARATION * diameter


def test_a_3d_scenario_is_laid_out_with_networkx(space_3d):
    original = space_3d[0]
    pos = plots.graph_positions(original)
    assert all(p.shape == (2,) for p in pos.values())
    assert len({tuple(p) for p in pos.values()}) == len(pos)


def test_a_scenario_without_decomposition_has_equal_task_panels(line_1d):
    fig = plots.graphs_figure(line_1d[0], line_1d[1])
    pos = plots.graph_positions(line_1d[0])
    _, gpsi, gbar = (edges_of(ax, pos) for ax in fig.axes)
    assert gpsi == gbar == {"task": {edge_key(1, 2)}}


# -------------------------------------------------------------------------- trajectories
def test_the_paper_run_is_split_at_t_15_as_in_fig_3ab(paper):
    original, decomposed, trajectory = paper
    split = plots.phases(original.tasks, 0.0, 28.0)
    assert [(p.start, p.end) for p in split] == [(0.0, 15.0), (15.0, 28.0)]
    assert {t.id for t in split[0].tasks} == {"phi_58", "phi_52", "phi_43", "phi_47", "phi_64",
                                              "phi_65", "phi_6_y"}
    fig = plots.trajectories_figure(original, decomposed, trajectory)
    assert [ax.get_title() for ax in fig.axes] == [r"$t \in [0, 15]$", r"$t \in (15, 28]$"]


def test_phases_merge_across_the_shortest_gaps():
    ball = Ball((0.0,), 1.0)
    intervals = [(0, 1), (2, 3), (10, 11), (11.5, 12), (30, 31)]
    tasks = [Task(Always(a, b), ball, agent=1, id=f"t{k}") for k, (a, b) in enumerate(intervals)]
    split = plots.phases(tasks, 0.0, 40.0, max_phases=3)
    assert [[t.id for t in p.tasks] for p in split] == [["t0", "t1"], ["t2", "t3"], ["t4"]]
    assert [(p.start, p.end) for p in split] == [(0.0, 3.0), (3.0, 12.0), (12.0, 40.0)]
    assert plots.phases([], 0.0, 5.0) == [plots.Phase(0.0, 5.0, ())]


def test_a_collaborative_set_is_drawn_at_agent_i_in_the_middle_of_its_interval(line_2d):
    original, decomposed, trajectory = line_2d
    fig = plots.trajectories_figure(original, decomposed, trajectory)
    circles = [p for ax in fig.axes for p in ax.patches if isinstance(p, Circle)]
    rectangles = [p for ax in fig.axes for p in ax.patches if isinstance(p, Rectangle)]
    times = trajectory.times
    t_m = times[np.argmin(np.abs(times - 3.0))]  # phi_13 = G[2,4]: middle 3
    x1 = trajectory.state(1)[times == t_m][0]
    assert len(circles) == 1
    np.testing.assert_allclose(circles[0].center, x1 + (6.0, 0.0), atol=POSITION_TOL)
    assert circles[0].radius == 1.5
    t_m = times[np.argmin(np.abs(times - 2.0))]  # phi_12 = G[1,3]: middle 2
    x1 = trajectory.state(1)[times == t_m][0]
    assert len(rectangles) == 1
    np.testing.assert_allclose(rectangles[0].get_xy(), x1 + (2.0, -0.5), atol=POSITION_TOL)


def test_every_path_starts_with_a_diamond_and_ends_with_a_star(paper):
    original, decomposed, trajectory = paper
    fig = plots.trajectories_figure(original, decomposed, trajectory)
    for ax, k_end in zip(fig.axes, (150, 280)):  # t = 15 and t = 28 on the 0.1 grid
        starts = [ln for ln in ax.lines if ln.get_marker() == "D"]
        ends = [ln for ln in ax.lines if ln.get_marker() == "*"]
        assert len(starts) == len(ends) == len(original.agents)
        drawn = sorted(tuple(np.ravel(ln.get_xydata())) for ln in ends)
        assert drawn == sorted(tuple(trajectory.states[k_end, a]) for a in range(8))


def test_a_3d_run_is_projected_and_says_so(space_3d):
    fig = plots.trajectories_figure(*space_3d)
    assert "projection" in fig.get_suptitle()
    paths = [ln for ax in fig.axes for ln in ax.lines if (ln.get_gid() or "").startswith("path")]
    assert paths
    trajectory = space_3d[2]
    first = next(ln for ln in paths if ln.get_gid() == "path:a")
    np.testing.assert_allclose(first.get_xydata()[0], trajectory.state("a")[0, :2])


# ---------------------------------------------------------------------------- predicates
def new_axes():
    from matplotlib.figure import Figure

    return Figure().subplots()


def test_draw_predicate_draws_balls_boxes_and_polytopes():
    ax = new_axes()
    circle = plots.draw_predicate(ax, Ball((1.0, 2.0), 0.5), offset=(1.0, -1.0))
    assert isinstance(circle, Circle) and circle.center == (2.0, 1.0) and circle.radius == 0.5
    rect = plots.draw_predicate(ax, Box((0.0, 0.0), (2.0, 4.0)), offset=(1.0, 1.0))
    assert isinstance(rect, Rectangle)
    assert (rect.get_xy(), rect.get_width(), rect.get_height()) == ((0.0, -1.0), 2.0, 4.0)
    triangle = Polytope([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]], [0.0, 0.0, 1.0])
    poly = plots.draw_predicate(ax, triangle, offset=(2.0, 0.0))
    assert isinstance(poly, Polygon)
    corners = sorted(map(tuple, np.round(poly.get_xy()[:-1], 9)))
    assert corners == [(2.0, 0.0), (2.0, 1.0), (3.0, 0.0)]


def test_an_unbounded_polytope_is_clipped_beyond_the_view():
    ax = new_axes()
    limits = ((0.0, 10.0), (-5.0, 5.0))
    half_plane = plots.draw_predicate(ax, Polytope([[-1.0, 0.0]], [-5.0]), limits=limits)
    xy = half_plane.get_xy()
    assert xy[:, 0].min() == pytest.approx(5.0)  # its own facet x = 5 is drawn
    assert xy[:, 0].max() > 10.0 and xy[:, 1].min() < -5.0 and xy[:, 1].max() > 5.0
    assert plots.draw_predicate(ax, Polytope([[1.0, 0.0]], [-100.0]), limits=limits) is None


def test_a_3d_set_is_drawn_as_its_projection():
    ax = new_axes()
    circle = plots.draw_predicate(ax, Ball((1.0, 2.0, 3.0), 0.5))
    assert circle.center == (1.0, 2.0)
    rect = plots.draw_predicate(ax, Box((1.0, 1.0, 1.0), (2.0, 2.0, 2.0)))
    assert rect.get_xy() == (0.0, 0.0)
    # {z >= 0, x + z <= 1, y in [0, 1]} projects onto the rectangle [-inf, 1] x [0, 1] clipped.
    slab = Polytope([[0, 0, -1], [1, 0, 1], [0, 1, 0], [0, -1, 0]], [0, 1, 1, 0])
    poly = plots.draw_predicate(ax, slab, limits=((-2.0, 2.0), (-2.0, 2.0)))
    xy = poly.get_xy()
    assert xy[:, 0].max() == pytest.approx(1.0)
    assert (xy[:, 1].min(), xy[:, 1].max()) == pytest.approx((0.0, 1.0))


# ---------------------------------------------------------------------------- robustness
def test_robustness_panels_report_each_tasks_rho(paper):
    original, _, trajectory = paper
    fig = plots.robustness_figure(trajectory, original.tasks)
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == len(original.tasks)
    for ax, task in zip(shown, original.tasks):
        assert ax.get_title(loc="left").startswith(task.id)
        rho = task_robustness(task, trajectory)
        assert rho > 0  # the run through the two formations satisfies every task of ψ
        assert float(ax.get_title(loc="right").split("=")[1]) == pytest.approx(rho, rel=1e-2)
        h = task.predicate.h(trajectory.relative(*task.edge) if task.edge else
                             trajectory.state(task.agent))
        np.testing.assert_allclose(ax.lines[-1].get_ydata(), h)


def test_a_failing_task_is_marked_and_too_many_tasks_are_announced(line_2d, monkeypatch):
    _, _, trajectory = line_2d
    far = Task(Always(0, 5), Ball((50.0, 0.0), 1.0), edge=(1, 3), id="far")
    near = Task(Always(0, 5), Ball((7.0, 0.0), 10.0), edge=(1, 3), id="near")
    monkeypatch.setattr(plots, "MAX_ROBUSTNESS_PANELS", 2)
    fig = plots.robustness_figure(trajectory, [far, near, far])
    titles = [ax.get_title(loc="right") for ax in fig.axes if ax.get_visible()]
    assert len(titles) == 2 and float(titles[0].split("=")[1]) < 0 < float(titles[1].split("=")[1])
    fail, ok = (next(p for p in ax.patches if p.get_gid() == "interval").get_facecolor()
                for ax in fig.axes[:2])
    assert fail[0] > fail[1] and ok[1] > ok[0]  # shaded red when ρ <= 0, green when ρ > 0
    assert "first 2 of 3 tasks" in fig.get_suptitle()


# ----------------------------------------------------------------------------- animation
def test_frames_are_subsampled_evenly_with_first_and_last():
    frames = plots._frame_indices(1000, 7)
    assert frames[0] == 0 and frames[-1] == 999 and len(frames) == 7
    assert np.ptp(np.diff(frames)) <= 1
    assert plots._frame_indices(3, 10).tolist() == [0, 1, 2]


def test_a_short_run_gives_one_frame_per_sample(line_1d, tmp_path):
    original, decomposed, trajectory = line_1d
    short = Trajectory(trajectory.times[:3], trajectory.states[:3], trajectory.agents)
    plots.animate(original, decomposed, short, tmp_path / "a.gif", max_frames=FRAMES)
    assert Image.open(tmp_path / "a.gif").n_frames == 3


# -------------------------------------------------------------------------------- errors
def test_a_missing_directory_leaves_no_file(line_2d, tmp_path):
    original, decomposed, trajectory = line_2d
    missing = tmp_path / "nowhere" / "graphs.png"
    # stldecomp.files.atomic_write: an OS error becomes a ScenarioError naming the file
    with pytest.raises(ScenarioError, match="nowhere"):
        plots.plot_graphs(original, decomposed, missing)
    with pytest.raises(ScenarioError, match="nowhere"):
        plots.animate(original, decomposed, trajectory, tmp_path / "nowhere" / "a.gif",
                      max_frames=2)
    only(tmp_path)


def test_a_failed_write_leaves_no_temporary_file(line_2d, tmp_path):
    original, decomposed, trajectory = line_2d
    target = tmp_path / "taken.png"
    target.mkdir()  # a directory where the picture should go: refused before anything is written
    with pytest.raises(ScenarioError, match="is a directory"):
        plots.plot_trajectories(original, decomposed, trajectory, target)
    with pytest.raises(ScenarioError, match="is a directory"):
        plots.plot_robustness(trajectory, original.tasks, target)
    only(tmp_path, "taken.png")
    assert list(target.iterdir()) == []


def test_a_failed_call_keeps_the_previous_file(line_2d, tmp_path):
    original, decomposed, trajectory = line_2d
    path = tmp_path / "run.gif"
    path.write_bytes(b"previous")
    with pytest.raises(ValueError, match="fps"):
        plots.animate(original, decomposed, trajectory, path, fps=0)
    unknown = Task(Always(0, 1), Ball((0.0, 0.0), 1.0), agent=9)
    with pytest.raises(ValueError, match="unknown agent"):
        plots.plot_robustness(trajectory, [unknown], path)
    assert path.read_bytes() == b"previous"
    only(tmp_path, "run.gif")


def test_written_files_are_readable_by_others(line_2d, tmp_path):
    original, decomposed, _ = line_2d
    plots.plot_graphs(original, decomposed, tmp_path / "g.png")
    assert os.stat(tmp_path / "g.png").st_mode & 0o044 == 0o044
