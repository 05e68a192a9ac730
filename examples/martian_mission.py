"""Writes ``martian_mission.yaml``: the 15-agent mission of the paper's journal follow-up.

Facts taken from ``simulations/publication/martian_mission.py`` of the public repository
gregoriomarchesini/distStlTaskDecomposition (read, not copied): the communication edges, the
tasks (operators, agents, centres, regular polygons), ``max_velocity = 1.8`` and the random
draws. That file seeds NumPy's legacy generator with 100 and then draws one uniform number
per regular polygon (its rotation θ = 2π·u) and one per F operator (the instant it aims at,
a + u (b - a), here rounded to whole seconds), in the order the tasks are written; this
script makes the same draws in the same order. A regular polygon with n faces at distance d from its centre c has unit normals
a_k = (sin(α_k + θ), cos(α_k + θ)), α_k = 360°·k/n, and is {z : a_k·(z - c) <= d}. A
collaborative predicate from ``source`` to ``target`` constrains e = x_target - x_source (so
agent 8 ends up above the crater that agent 1 visits). Units are km. The initial states are
the first 15 rows of ``initial_states.npy`` of that repository, here from
``/work/shared/data/martian_mission_initial_states.csv`` (a copy as text).

Run from the repository root: ``python examples/martian_mission.py [CSV]``.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import numpy as np

from stldecomp import Always, Eventually, Polytope, Scenario, Task

EDGES = [(1, 2), (2, 3), (3, 4), (2, 5), (1, 6), (6, 7), (7, 8), (6, 9), (9, 10), (1, 11),
         (11, 12), (12, 13), (14, 10), (10, 15)]
MAX_SPEED = 1.8
CSV = Path("/work/shared/data/martian_mission_initial_states.csv")


def polygon(rng: np.random.RandomState, faces: int, distance: float, centre: tuple[float, float]) -> Polytope:
    theta = 2.0 * math.pi * rng.rand()
    alphas = np.deg2rad(np.arange(0.0, 360.0, 360.0 / faces))
    A = np.stack([np.sin(alphas + theta), np.cos(alphas + theta)], axis=1)
    c = np.asarray(centre, dtype=float)
    return Polytope(A, distance + A @ c)


#: The F instants drawn by the source are rounded to whole seconds, like every other bound of
#: the mission, so that monitors that need bounds on the sampling grid (rtamt) read the
#: exported tasks at any step that divides a second.
AT_GRID: float = 1.0


def eventually(rng: np.random.RandomState, a: float, b: float) -> Eventually:
    at = a + rng.rand() * (b - a)
    return Eventually(a, b, at=min(max(round(round(at / AT_GRID) * AT_GRID, 9), a), b))


def mission(csv_path: Path = CSV) -> Scenario:
    rng = np.random.RandomState(100)
    tasks: list[Task] = []

    def add(op_of, faces: int, metres: float, centre, *, edge=None, agent=None, name: str) -> None:
        pred = polygon(rng, faces, metres * 1e-3, centre)
        op = op_of()  # drawn after the polygon, as in the source
        tasks.append(Task(op, pred, edge=edge, agent=agent, id=name))

    # Part 1: far from home
    add(lambda: Always(10, 20), 4, 400, (5.0, 0.0), agent=1, name="crater_1")
    add(lambda: eventually(rng, 10, 15), 6, 400, (10.0, 4.0), edge=(1, 8), name="upper_side_8")
    add(lambda: eventually(rng, 10, 15), 6, 400, (10.0, -4.0), edge=(1, 4), name="lower_side_4")
    add(lambda: Always(13, 15), 4, 700, (-12.0, 6.0), edge=(1, 14), name="upper_crater_14")
    add(lambda: eventually(rng, 10, 15), 5, 400, (-6.0, -6.0), edge=(1, 13), name="lower_crater_13")
    add(lambda: eventually(rng, 13, 15), 5, 400, (-3.5, -4.0), edge=(1, 5), name="lower_crater_5")
    add(lambda: Always(10, 15), 5, 400, (0.0, 2.0), edge=(1, 6), name="triangle_6")
    add(lambda: Always(10, 15), 5, 400, (0.0, -2.0), edge=(1, 2), name="triangle_2")
    add(lambda: Always(10, 15), 5, 400, (-4.0, 0.0), edge=(1, 11), name="triangle_11")
    add(lambda: Always(18, 20), 5, 300, (0.0, 0.0), edge=(10, 15), name="together_10_15")
    # Part 2: the come back
    for j in range(2, 16):
        add(lambda: Always(38, 40), 8, 2000, (0.0, 0.0), edge=(1, j), name=f"regather_{j}")
    add(lambda: Always(30, 40), 8, 300, (0.0, 0.0), agent=1, name="home_1")

    states: dict[int, tuple[float, float]] = {}
    with open(csv_path) as f:
        for row in csv.DictReader(line for line in f if not line.startswith("#")):
            agent = int(row["agent"])
            if agent <= 15:
                states[agent] = (float(row["x"]), float(row["y"]))
    return Scenario(name="martian-mission", dim=2, agents=states, communication=tuple(EDGES),
                    tasks=tuple(tasks), max_speed=MAX_SPEED)


if __name__ == "__main__":
    source = Path(sys.argv[1]) if len(sys.argv) > 1 else CSV
    out = Path(__file__).resolve().parent / "martian_mission.yaml"
    mission(source).save(out)
    print(f"wrote {out}")
