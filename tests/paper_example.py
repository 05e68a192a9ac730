"""The paper's 8-agent example (Sec. VI) built in code, e_ij = x_j - x_i for edge (i, j)."""

from __future__ import annotations

import math

from stldecomp import Always, Ball, Eventually, Polytope, Scenario, Task

RADIUS_SMALL = math.sqrt(8.0)


def paper_scenario() -> Scenario:
    agents = {1: (0, 0), 2: (-10, 11), 3: (-25, -30), 4: (0, 20), 5: (-15, 15), 6: (15, -30),
              7: (-30, -15), 8: (11, 0)}
    comm = ((1, 2), (1, 3), (1, 4), (1, 5), (4, 6), (5, 6), (6, 7), (6, 8))
    tasks = []
    for edge, centre, r in [((5, 8), (-15, 15), 3), ((5, 2), (-15, -15), 3), ((4, 3), (15, -15), 3),
                            ((4, 7), (15, 15), 3), ((6, 4), (10, -10), 2), ((6, 5), (-10, -10), 2)]:
        tasks.append(Task(Always(10, 15), Ball(centre, r), edge=edge, id=f"phi_{edge[0]}{edge[1]}"))
    tasks += [
        Task(Eventually(10, 15, at=15), Polytope([[0, -1]], [0]), agent=6, id="phi_6_y0"),
        Task(Eventually(25, 28, at=27), Polytope([[-1, 0]], [-5]), agent=6, id="phi_6_x"),
        Task(Eventually(25, 28, at=27), Polytope([[0, -1]], [-5]), agent=6, id="phi_6_y"),
        Task(Eventually(25, 28, at=26), Polytope([[-1, 0]], [-5]), agent=1, id="phi_1_x"),
        Task(Eventually(25, 28, at=26), Polytope([[0, 1]], [-5]), agent=1, id="phi_1_y"),
    ]
    for edge, centre in [((2, 3), (16, 0)), ((8, 7), (16, 0)), ((1, 2), (-8, -8)), ((6, 8), (-8, 8))]:
        tasks.append(Task(Always(25, 28), Ball(centre, RADIUS_SMALL), edge=edge,
                          id=f"phi_{edge[0]}{edge[1]}"))
    return Scenario(name="paper-8-agents", dim=2, agents=agents, communication=comm, tasks=tuple(tasks))
