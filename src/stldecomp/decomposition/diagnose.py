"""Which tasks make the program infeasible once conflict constraints are added (Sec. V).

Eq. 12 alone is feasible whenever every set to decompose has an interior (tiny boxes at a
point of it). When the program with the relations of Lemmas 2-5 (or of the witness mode)
is infeasible, :func:`diagnose_infeasibility` re-solves it with every *conflict relation*
relaxed by its own slack s >= 0 and the sum of the slacks minimised:

* a box in a set, ``BoxInSet``: h(v) >= margin - s at the vertices (Prop. 3);
* a point in a set, ``PointInSet``: h(z) >= margin - s;
* a point in a box, ``PointInBox``: |z - center| <= (1 - fraction) size / 2 + s.

The relations of eq. 12 itself (tags ``inclusion ...`` and ``max_distance ...``) stay exact:
they are what makes ψ̄ imply ψ. The tasks of the relations left with a slack above
``DIAGNOSE_TOL`` are the ones that force the infeasibility. A minimiser of the total slack
need not be unique, so when several sets of tasks could be blamed the one named is the one
the solver found; each named task does take part in the clash.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..conic import ConicProgram
from ..geometry import add_box_in, add_point_in, add_points_in_boxes
from .problem import BoxInSet, PointInBox, Problem, Relation

__all__ = ["DIAGNOSE_TOL", "EQ12_TAGS", "diagnose_infeasibility", "is_conflict_relation"]

#: A relation whose slack exceeds this (in the units of its predicate function, a length
#: for balls, boxes and unit-normal polytopes) names its tasks.
DIAGNOSE_TOL: float = 1e-6
#: Tag prefixes of the relations of eq. 12 itself, which are never relaxed.
EQ12_TAGS: tuple[str, ...] = ("inclusion", "max_distance")


def is_conflict_relation(rel: Relation) -> bool:
    """Whether ``rel`` was added for conflict prevention (anything but eq. 12's own relations)."""
    return not rel.tag.startswith(EQ12_TAGS)


def _add(prog: ConicProgram, rel: Relation, slack: int | None) -> None:
    """Add ``rel`` to ``prog`` with the writers every program uses, relaxed by the variable
    ``slack`` when one is given."""
    if isinstance(rel, PointInBox):
        add_points_in_boxes(prog, [rel.z], [rel.center], [rel.size], rel.fraction,
                            None if slack is None else [slack], tag=rel.tag)
        return
    margin_var = None
    if slack is not None:
        # δ = margin - s, and the relation asks h >= δ
        margin_var = int(prog.variables(1)[0])
        prog.add_eq([0, 0], [margin_var, slack], [1.0, 1.0], [rel.margin], tag=rel.tag)
    margin = rel.margin if slack is None else 0.0
    if isinstance(rel, BoxInSet):
        add_box_in(prog, rel.pred, rel.center, rel.size, margin=margin, margin_var=margin_var, tag=rel.tag)
    else:
        add_point_in(prog, rel.pred, rel.z, margin=margin, margin_var=margin_var, tag=rel.tag)


def diagnose_infeasibility(
    problem: Problem,
    relax: Callable[[Relation], bool] = is_conflict_relation,
    tol: float = DIAGNOSE_TOL,
) -> tuple[str, ...]:
    """The ids of the tasks whose conflict relations must be violated for the program to be feasible.

    Parameters
    ----------
    problem : eq. 12 with its conflict relations (Lemmas 2-5 or the witness mode).
    relax : which relations get a slack (default: all but eq. 12's own, :data:`EQ12_TAGS`).
    tol : slacks above this name their relation's tasks.

    Returns
    -------
    tuple of str
        The task ids (as in each relation's ``tasks``: ids of ψ, the parent of a sub-task), in
        the order of the relations, without repeats. Empty when the relaxed program is
        infeasible too (then eq. 12 itself is, and the conflict relations are not the cause)
        or when no slack is needed.
    """
    prog = ConicProgram()
    prog.variables(problem.num_vars)
    if problem.lower_bounds:
        idx = np.fromiter(problem.lower_bounds, np.int64)
        lb = np.fromiter(problem.lower_bounds.values(), float)
        prog.add_le(np.arange(idx.size), idx, -1.0, -lb, tag="lower bounds")  # -x <= -lb
    slacks: list[tuple[int, Relation]] = []
    for rel in problem.each_relation():
        slack = None
        if relax(rel):
            slack = int(prog.variables(1)[0])
            prog.add_le([0], [slack], [-1.0], [0.0], tag=f"slack of {rel.tag}")  # s >= 0
            slacks.append((slack, rel))
        _add(prog, rel, slack)
    if not slacks:
        return ()
    prog.minimise([s for s, _ in slacks], 1.0)
    sol = prog.solve()
    if not sol.solved:
        return ()
    names: dict[str, None] = {}
    for s, rel in slacks:
        if sol.x[s] > tol:
            names.update(dict.fromkeys(rel.tasks))
    return tuple(names)
