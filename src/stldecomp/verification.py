"""Independent verification that a decomposed task ψ̄ implies the original ψ (Lemma 1, Thm. 1).

:func:`verify` shares no code with the decomposition program: it reads the two scenarios,
and checks in plain floating point (no solver) that

1. both scenarios have the same agents and the same communication graph G_c;
2. every task of ψ̄ lies on one agent or on a communication edge (N_ψ̄(i) ⊆ N_c(i));
3. every original task is either kept unchanged in ψ̄, or is collaborative and replaced by a
   chain of sub-tasks (``parent`` = its id) such that (Lemma 1)
   - the chain's edges form a path π_i^j of G_c from i to j, in order, without repeats,
   - the intervals follow eq. 10: G_[a,b] -> G_[a,b]; F_[a,b] -> F_[t̄,t̄] with one t̄ in
     [a, b] shared along the path,
   - every sub-task predicate is a box and the Minkowski sum of the boxes (Prop. 2) lies in
     the original set B_ij, checked exactly at its 2^n vertices (Prop. 3),
   - with ``max_distance`` D, every box stays within it: |p_k| + ν_k/2 <= D.

Further checks (conflicts of Sec. V, joint satisfiability) add their findings through
``extra_checks``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import quote
from .exact import box_sums_in_sets
from .predicates import Box
from .scenario import Scenario, edge_key, network_within
from .tasks import AgentId, Always, Eventually, Task

__all__ = ["Verdict", "chain_sum", "verify", "verify_changed"]


@dataclass(frozen=True)
class Verdict:
    """The result of :func:`verify`: ``ok`` and the reasons for any failure."""

    ok: bool
    reasons: tuple[str, ...] = ()
    checked: tuple[str, ...] = field(default=())
    notes: tuple[str, ...] = ()
    #: The plan whose exact check proved ψ̄ satisfiable (the witness joined by straight lines,
    #: or the plan given or saved), with its common depth; None when the proof came from
    #: elsewhere. ``Decomposition.plan`` takes it instead of checking the same plan again.
    plan: Any = field(default=None, repr=False, compare=False)

    def __bool__(self) -> bool:
        return self.ok

    @property
    def exit_code(self) -> int:
        return 0 if self.ok else 1

    def format(self) -> str:
        head = "verified: ψ̄ implies ψ" if self.ok else "NOT verified"
        lines = [head]
        lines += [f"  ok: {c}" for c in self.checked]
        lines += [f"  FAIL: {r}" for r in self.reasons]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, object]:
        return {"ok": self.ok, "reasons": list(self.reasons), "checked": list(self.checked),
                "notes": list(self.notes)}


def chain_sum(chain: Iterable[Task]) -> Box:
    """The Minkowski sum of a chain's boxes (Prop. 2): centres add, sizes add."""
    boxes = [t.predicate for t in chain]
    total = boxes[0]
    assert isinstance(total, Box)
    for box in boxes[1:]:
        assert isinstance(box, Box)
        total = total.minkowski_sum(box)
    return total


def _same_task(a: Task, b: Task) -> bool:
    """Equal tasks, or a collaborative task written on [j, i] with the mirrored set (e_ji = -e_ij)."""
    if a is b:  # a task ψ̄ kept as it is (the same object)
        return True
    if a.operator != b.operator or a.agent != b.agent:
        return False
    if a.edge == b.edge and a.predicate == b.predicate:
        return True
    return a.edge is not None and b.edge is not None and a.edge == b.edge[::-1] \
        and a.predicate == b.predicate.flip()


def _oriented_chain(task: Task, chain: list[Task]) -> tuple[list[Task] | None, str]:
    """Order the chain's sub-tasks along a path from i to j (each oriented r -> s)."""
    assert task.edge is not None
    i, j = task.edge
    for sub in chain:
        if sub.edge is None:
            return None, f"sub-task {sub.id} of {task.id} is not on an edge"
    ordered: list[Task] = []
    visited = {i}
    node = i
    used: set[str] = set()
    while node != j:
        # the first sub-task, in chain order, not used yet and at the current agent
        nxt = None
        for t in chain:
            if node in t.edge and t.id not in used:  # type: ignore[operator]
                nxt = t
                break
        if nxt is None:
            return None, f"the sub-tasks of {task.id} do not form a path from {i} to {j}"
        oriented = nxt if nxt.edge[0] == node else nxt.reversed()  # type: ignore[index]
        used.add(nxt.id)
        node = oriented.edge[1]  # type: ignore[index]
        if node in visited:
            return None, f"the path of {task.id} visits agent {node} twice"
        visited.add(node)
        ordered.append(oriented)
    if len(used) != len(chain):
        extra = sorted(t.id for t in chain if t.id not in used)
        return None, f"sub-tasks {extra} of {task.id} are not on its path from {i} to {j}"
    return ordered, ""


def _chain_structure(task: Task, chain: list[Task], decomposed: Scenario) -> tuple[list[Task] | None, list[str]]:
    """Lemma 1 for one chain up to its Minkowski sum: the chain oriented along its path (None
    when a failure leaves nothing to sum: no path, an edge that cannot communicate, a
    sub-task that is no box or not on the intervals of eq. 10) and the reasons it fails."""
    reasons: list[str] = []
    ordered, why = _oriented_chain(task, chain)
    if ordered is None:
        return None, [why]
    for sub in ordered:
        r, s = sub.edge  # type: ignore[misc]
        if not decomposed.communicates(r, s):
            reasons.append(f"sub-task {sub.id} of {task.id} is on ({r}, {s}), not a communication edge")
        if type(sub.predicate) is not Box and not isinstance(sub.predicate, Box):  # the ABC's check is slow
            reasons.append(f"sub-task {sub.id} of {task.id} is not a box predicate (eq. 9)")
    op = task.operator
    if isinstance(op, Always):
        for sub in ordered:
            sop = sub.operator
            if not (isinstance(sop, Always) and sop.a == op.a and sop.b == op.b):  # the same interval
                reasons.append(f"sub-task {sub.id} of {task.id} must be G{list(task.interval)} (eq. 10b)")
    else:
        targets = set()
        for sub in ordered:
            sop = sub.operator
            if not (isinstance(sop, (Eventually, Always)) and sop.a == sop.b and op.a <= sop.a <= op.b):
                reasons.append(f"sub-task {sub.id} of {task.id} must be F[t̄,t̄] with t̄ in "
                               f"{list(task.interval)} (eq. 10a)")
            targets.add(sop.a)
        if len(targets) > 1:
            reasons.append(f"the sub-tasks of {task.id} do not share one instant t̄: {sorted(targets)}")
    if reasons:
        return None, reasons
    bound = decomposed.max_distance
    if bound is not None:
        for sub in ordered:
            box = sub.predicate
            assert isinstance(box, Box)
            reach = float(np.max(np.abs(box.center) + np.asarray(box.size) / 2.0))
            if reach > bound:
                reasons.append(f"sub-task {sub.id} of {task.id} reaches {reach:.6g}, beyond "
                               f"max_distance {bound:g}")
    path = _agents_along(ordered)
    forward, backward = tuple(path), tuple(path[::-1])
    for sub in chain:
        if sub.path is None or (tuple(sub.path) != forward and tuple(sub.path) != backward):
            reasons.append(f"sub-task {sub.id} of {task.id} gives the path "
                           f"{quote(list(sub.path or ()))}, but its chain runs along {quote(path)}")
    return ordered, reasons


def _check_chains(items: Sequence[tuple[Task, list[Task]]], decomposed: Scenario
                  ) -> list[tuple[list[str], list[object]]]:
    """Lemma 1 for every (original task, chain of sub-tasks): per task the reasons it fails
    and the path its chain runs along (empty when it has none).

    The Minkowski sums of all chains that get that far are decided together and exactly
    (:func:`stldecomp.exact.box_sums_in_sets`: :func:`~stldecomp.exact.box_sum_in_set` on the
    boxes' float centres and sizes, exact arithmetic where floating point is not conclusive),
    so no cancellation in the sums (centres 1e17, 10.3, -1e17) can make a miss look like a fit.
    """
    found = [_chain_structure(task, chain, decomposed) for task, chain in items]
    summed = [k for k, (ordered, _) in enumerate(found) if ordered is not None]
    inside: dict[int, bool] = {}
    if summed:
        owner: list[int] = []
        centers: list[tuple[float, ...]] = []
        sizes: list[tuple[float, ...]] = []
        for j, k in enumerate(summed):
            for sub in found[k][0]:  # type: ignore[union-attr]
                box: Box = sub.predicate  # type: ignore[assignment]  # a box: _chain_structure
                owner.append(j)
                centers.append(box.center)
                sizes.append(box.size)
        ok = box_sums_in_sets([items[k][0].predicate for k in summed], owner, centers, sizes)
        inside = dict(zip(summed, ok, strict=True))
    out: list[tuple[list[str], list[object]]] = []
    for k, ((task, _), (ordered, reasons)) in enumerate(zip(items, found, strict=True)):
        if ordered is None:
            out.append((reasons, []))
            continue
        if not inside[k]:
            total = chain_sum(ordered)
            worst = float(np.min(task.predicate.h(total.vertices())))
            reasons.append(f"the Minkowski sum of the boxes of {task.id} leaves its set, decided in "
                           f"exact arithmetic (min h over the 2^n vertices in floating point = "
                           f"{worst:.3g}, Prop. 3)")
        out.append((reasons, _agents_along(ordered)))
    return out


def _agents_along(ordered: Sequence[Task]) -> list[object]:
    """The agents of an oriented chain, from i to j."""
    return [ordered[0].edge[0]] + [t.edge[1] for t in ordered]  # type: ignore[index]


def verify(
    original: Scenario,
    decomposed: Scenario,
    conflicts: bool = True,
    max_cycle_length: int | None = None,
    witness: Any = None,
    extra_checks: Iterable[Callable[[Scenario, Scenario], tuple[list[str], list[str]]]] = (),
    *,
    t0: float | None = None,
    states: Mapping[AgentId, Sequence[float]] | None = None,
    met: Iterable[str] = (),
) -> Verdict:
    """Check independently that ``decomposed`` (ψ̄) implies ``original`` (ψ) (Thm. 1).

    With ``conflicts`` (default) it also proves ψ̄ free of conflicting conjunctions of types
    1-4 (Facts 1-4, Theorem 2) and jointly satisfiable (:mod:`stldecomp.satisfiability`);
    without, those findings are reported as notes only. ``extra_checks`` are functions
    (original, decomposed) -> (failures, passed checks). A ``witness`` (positions per end
    point, as produced by the witness mode of :func:`stldecomp.decompose`) is checked exactly
    as a certificate of satisfiability; without one, the witness saved in ψ̄'s
    ``decomposition:`` section (:mod:`stldecomp.certificate`) is; the plan saved there
    (:mod:`stldecomp.plan`, what simulate tracks) is checked exactly when present and then
    serves as the certificate; without any, or if it fails, the convex test runs, and a ψ̄
    that no plan reaches from the initial states at the speed bound fails, naming the tasks
    and the instant.
    """
    if t0 is not None or states is not None:
        # What remains of ψ at t0 from x(t0), in the frame τ = t - t0 of a re-decomposition.
        from .replanning import remaining_at

        original = remaining_at(original, 0.0 if t0 is None else float(t0), states, met)
    reasons: list[str] = []
    checked: list[str] = []
    notes: list[str] = []
    # (the same object is the same: a ψ̄ derived from ψ shares them, and skips the copies)
    if (original.agents is not decomposed.agents and dict(original.agents) != dict(decomposed.agents)) \
            or original.dim != decomposed.dim:
        reasons.append("the scenarios have different agents, initial states or dimension")
    if (original.communication is not decomposed.communication
            and {edge_key(*e) for e in original.communication} != {edge_key(*e) for e in decomposed.communication}) \
            or (original.network is not decomposed.network and original.network != decomposed.network):
        reasons.append("the scenarios have different communication graphs")
    if reasons:
        return Verdict(False, tuple(reasons))
    checked.append("same agents, initial states and communication graph")

    off_graph = [t.id for t in decomposed.tasks if t.edge is not None and not original.communicates(*t.edge)]
    if off_graph:
        reasons.append(f"tasks {off_graph} of ψ̄ lie on edges that cannot communicate")
    else:
        checked.append("every task of ψ̄ lies on one agent or a communication edge")

    by_id = {t.id: t for t in decomposed.tasks}
    # A task of ψ that ψ̄ has unchanged (its parent too: ψ may itself be a decomposition, e.g.
    # a ψ̄ file decomposed again) is kept; the other tasks of ψ̄ with a parent are sub-tasks.
    accounted = {task.id for task in original.tasks
                 if (kept := by_id.get(task.id)) is not None and kept.parent == task.parent
                 and _same_task(kept, task)}
    children: dict[str, list[Task]] = {}
    for t in decomposed.tasks:
        if t.parent is not None and t.id not in accounted:
            children.setdefault(t.parent, []).append(t)
    # Per original task in order: a reason found here, or its chain, checked with the others.
    slots: list[tuple[str | None, Task | None]] = []
    pending: list[tuple[Task, list[Task]]] = []
    for task in original.tasks:
        if task.id in accounted:
            continue
        chain = children.get(task.id)
        if not chain:
            slots.append((f"original task {task.id} is neither kept nor decomposed in ψ̄", None))
            continue
        if task.edge is None:
            slots.append((f"independent task {task.id} must be kept, not decomposed", None))
            continue
        accounted.update(t.id for t in chain)
        slots.append((None, task))
        pending.append((task, chain))
    results = iter(_check_chains(pending, decomposed))
    for why, chained in slots:
        if chained is None:
            reasons.append(str(why))
            continue
        task_reasons, path = next(results)
        reasons.extend(task_reasons)
        if not task_reasons:
            checked.append(f"{chained.id}: path {'-'.join(map(str, path))}, "
                           f"intervals per eq. 10, Minkowski sum inside its set (Lemma 1)")
    unknown_parents = sorted(set(children) - {t.id for t in original.tasks})
    if unknown_parents:
        reasons.append(f"sub-tasks name parents that ψ does not have: {unknown_parents}")
    extra = [t.id for t in decomposed.tasks if t.id not in accounted and t.parent is None]
    if extra:
        notes.append(f"ψ̄ has tasks that are not in ψ (they only strengthen ψ̄): {extra}")
    if witness is None:
        witness = _saved_witness(decomposed, notes)
    fails, passes, plan = _conflict_checks(decomposed, max_cycle_length, witness)
    if conflicts:
        reasons.extend(fails)
        checked.extend(passes)
    else:
        notes.extend(f"(not required) {f}" for f in fails)
    if decomposed.network is not None and decomposed.network.range is not None:
        fails, passes = _link_checks(decomposed, witness)
        reasons.extend(fails)
        checked.extend(passes)
    for check in extra_checks:
        fails, passes = check(original, decomposed)
        reasons.extend(fails)
        checked.extend(passes)
    return Verdict(not reasons, tuple(reasons), tuple(checked), tuple(notes), plan=plan)


def _link_checks(decomposed: Scenario, witness: dict | None) -> tuple[list[str], list[str]]:
    """Every link ψ̄ relies on stays within range R while it is relied on (docs/communication.md).

    Exactly, in floating point: each relied-on link is within R at the initial states; each
    sub-task box lies in the ball ||e|| <= R (h >= 0 at its 2^n vertices), so satisfying it
    keeps its link; and ψ̄ together with one requirement G_[t_1, t_last] ||e_ij|| <= R per
    relied-on link is satisfiable: the decomposition's witness is checked as a certificate,
    else the exact end-point test runs (with the speed bound, as the witness mode uses it).
    """
    from .communication import distance
    from .graphs import link_requirements, relied_links
    from .satisfiability import certify, joint_satisfiability

    assert decomposed.network is not None and decomposed.network.range is not None
    R = decomposed.network.range
    fails: list[str] = []
    relied = relied_links(decomposed)
    for i, j, end in relied.values():
        d = distance(decomposed.agents, i, j)
        if d > R:
            fails.append(f"link [{i}, {j}] (relied on until t={end:g}) starts out of range: "
                         f"distance {d:.6g} > R = {R:g}")
    fails += _boxes_beyond_range(decomposed.tasks, decomposed.dim, R)
    if fails:
        return fails, []
    starts = [t.active_interval[0] for t in decomposed.tasks]
    needs = link_requirements(decomposed.dim, [(i, j, end) for i, j, end in relied.values()],
                              min(starts, default=0.0), R)
    if not needs:
        return [], ["no link of G_c is relied on"]
    joint = decomposed.with_tasks([*decomposed.tasks, *needs])
    certified = certify(joint, witness) if witness is not None else None
    how = "the witness keeps"
    if certified is None:
        sat = joint_satisfiability(joint)
        if not sat.satisfiable:
            return [(f"the relied-on links cannot all stay within range R = {R:g} while ψ̄ holds: "
                    f"{sat.message}")], []
        how = "positions at every end point keep"
    return [], [(f"{len(relied)} relied-on links stay within range R = {R:g}: sub-task boxes inside "
                f"the range ball, and {how} every link within R from t_1 to its last task "
                f"(straight lines between end points, exact check)")]


def _boxes_beyond_range(tasks: Iterable[Task], dim: int, R: float) -> list[str]:
    """The sub-task boxes among ``tasks`` not inside the ball ||e|| <= R (h >= 0 at their 2^n
    vertices), each named."""
    from .predicates import Ball

    ball = Ball(np.zeros(dim), R)
    fails = []
    for task in tasks:
        if task.parent is not None and isinstance(task.predicate, Box):
            worst = float(np.min(ball.h(task.predicate.vertices())))
            if worst < 0.0:
                fails.append(f"sub-task {task.id} allows link {list(task.edge or ())} beyond range "
                             f"R = {R:g} (a box corner at distance {R - worst:.6g})")
    return fails


def verify_changed(original: Scenario, decomposed: Scenario, parents: Sequence[Task],
                   changed: Sequence[Task], plan: Any) -> Verdict:
    """Check exactly the part of ψ̄ that serves ``parents`` anew, with ``plan`` as certificate.

    For a ψ̄ (``decomposed``) whose other tasks passed :func:`verify` before and are argued
    separately (:func:`stldecomp.replanning.swap_on_plan`, a swap on the running plan).
    ``parents`` are tasks of ``original``, ``changed`` the tasks of ψ̄ that serve them (each
    one kept as it is, or its chain of sub-tasks). Checked, as :func:`verify` checks them:

    * every changed task lies on one agent or a communication edge of ψ (check 2);
    * every parent is kept unchanged or replaced by a chain that passes Lemma 1 (check 3:
      path, eq. 10, boxes, Minkowski sum in its set exactly, ``max_distance``), and no
      changed task serves another parent;
    * the plan starts at ψ̄'s initial states, and every changed task holds at every plan
      instant of its span, exactly and with depth > 0 (:func:`stldecomp.plan.check_plan`
      on those tasks, which by convexity covers the span: the certificate check of verify
      for them);
    * under a range, every changed sub-task box lies in the range ball.

    Not checked here (the caller's part): the unchanged tasks, the speed of the plan and
    the relied-on links at the plan's instants.
    """
    from .plan import check_plan

    reasons: list[str] = []
    checked: list[str] = []
    off = [t.id for t in changed if t.edge is not None and not original.communicates(*t.edge)]
    if off:
        reasons.append(f"tasks {off} of ψ̄ lie on edges that cannot communicate")
    ids = {p.id for p in parents}
    children: dict[str, list[Task]] = {}
    kept: dict[str, Task] = {}
    for t in changed:
        if t.parent is None:
            kept[t.id] = t
        else:
            children.setdefault(t.parent, []).append(t)
    stray = sorted({*kept, *children} - ids)
    if stray:
        reasons.append(f"tasks of ψ̄ {stray} serve no task that changed")
    # Per parent in order: a line for checked or for reasons, or its chain (checked together).
    slots: list[tuple[list[str], str] | Task] = []
    pending: list[tuple[Task, list[Task]]] = []
    for task in parents:
        same = kept.get(task.id)
        chain = children.get(task.id)
        if same is not None and chain is None and _same_task(same, task):
            slots.append((checked, f"{task.id}: kept on its own link"))
        elif same is not None or not chain or task.edge is None:
            slots.append((reasons, f"original task {task.id} is neither kept nor decomposed in ψ̄"))
        else:
            slots.append(task)
            pending.append((task, chain))
    results = iter(_check_chains(pending, decomposed))
    for slot in slots:
        if not isinstance(slot, Task):
            slot[0].append(slot[1])
            continue
        task_reasons, path = next(results)
        reasons.extend(task_reasons)
        if not task_reasons:
            checked.append(f"{slot.id}: path {'-'.join(map(str, path))}, "
                           f"intervals per eq. 10, Minkowski sum inside its set (Lemma 1)")
    x0 = np.asarray([decomposed.agents[a] for a in decomposed.agent_ids], dtype=float)
    if tuple(plan.agents) != decomposed.agent_ids or not np.array_equal(plan.positions[0], x0):
        reasons.append("the plan does not start at the initial states of ψ̄")
    elif changed:
        part = decomposed.derive(tasks=tuple(changed), **network_within(decomposed, changed))
        result = check_plan(part, plan, speed=False)
        if not result.ok or result.depth <= 0.0:
            reasons.append("the plan fails the changed tasks: "
                           + ("; ".join(result.reasons[:3]) or f"depth {result.depth:.3g}"))
        else:
            checked.append(f"the plan holds every changed task exactly at every instant of its "
                           f"span (depth {result.depth:.3g})")
    if decomposed.network is not None and decomposed.network.range is not None:
        beyond = _boxes_beyond_range(changed, decomposed.dim, decomposed.network.range)
        reasons.extend(beyond)
        if not beyond:
            checked.append("the changed sub-task boxes lie inside the range ball")
    return Verdict(not reasons, tuple(reasons), tuple(checked))


def _saved_witness(decomposed: Scenario, notes: list[str]) -> dict | None:
    """The certificate saved with ψ̄, if any (a malformed one is noted and not used)."""
    from .certificate import WITNESS_KEY, witness_from_data

    data = (decomposed.decomposition or {}).get(WITNESS_KEY)
    if data is None:
        return None
    try:
        return witness_from_data(data, decomposed.dim)
    except ValueError as exc:
        notes.append(f"the saved witness (decomposition.{WITNESS_KEY}) is not used: {exc}")
        return None


def _conflict_checks(
    decomposed: Scenario, max_cycle_length: int | None, witness: Any = None
) -> tuple[list[str], list[str], Any]:
    """Theorem 2's conclusion, checked directly: no conflicts of types 1-4, and satisfiable.

    Satisfiable means here what the controller needs: a plan reaches every task from the
    initial states at the speed bound (:mod:`stldecomp.plan`); a ψ̄ that only Def. 2's
    question (some trajectory, any speed) answers yes fails, naming tasks and instant.
    Returns the failures, the checks passed and the certificate's plan (:attr:`Verdict.plan`).
    """
    from .conflicts import DEFAULT_MAX_CYCLE_LENGTH, find_conflicts
    from .plan import Plan, certify, check_plan, joint_satisfiability

    limit = DEFAULT_MAX_CYCLE_LENGTH if max_cycle_length is None else max_cycle_length
    fails: list[str] = []
    passes: list[str] = []
    saved = (decomposed.decomposition or {}).get("plan") if not isinstance(witness, Plan) else None
    if saved is not None:
        # The plan stored with ψ̄ (decompose writes it; simulate tracks it): checked exactly,
        # on its own; it is the certificate only when no witness is given or the witness fails.
        try:
            plan = Plan.from_dict(saved, decomposed)
        except (KeyError, TypeError, ValueError) as exc:
            fails.append(f"the plan saved with ψ̄ is malformed: {exc}")
        else:
            result = check_plan(decomposed, plan)
            if result.ok:
                passes.append(f"the plan saved with ψ̄ holds exactly (common depth {result.depth:.3g}, "
                              f"speed <= {result.speed_used:.3g} v)")
                if witness is None or certify(decomposed, witness) is None:
                    witness = plan
            else:
                fails.append("the plan saved with ψ̄ fails its exact check: "
                             + "; ".join(result.reasons[:3]))
    certified = certify(decomposed, witness) if witness is not None else None
    if certified is not None and certified.depth > 0.0:
        # A trajectory satisfying ψ̄ exists (the plan, straight lines between its points), so
        # no conjunction of ψ̄ is conflicting (Def. 2): Theorem 2's conclusion, and more.
        kind = "plan" if isinstance(witness, Plan) else "witness"
        passes.append(f"satisfiable: the {kind} certificate holds exactly at every end point "
                      f"(common depth {certified.depth:.3g}, reachable from the initial states "
                      f"at the speed bound {decomposed.speed_bound:g}), so no conjunction of ψ̄ "
                      f"conflicts (Def. 2), in particular none of types 1-4")
        shown = None if certified.plan is None else certified.plan.with_depth(certified.depth)
        return fails, passes, shown
    planned = joint_satisfiability(decomposed)  # a plan at the speed bound from x(0)
    if planned.satisfiable and not planned.degenerate and planned.depth > 0.0:
        # Its plan passed the exact check: ψ̄ is satisfiable, so no conjunction conflicts
        # (Def. 2) and the search for the patterns of types 1-4 (cycles up to the limit,
        # most of the time of a large verify) cannot find one.
        passes.append(f"satisfiable: a plan holds exactly at every end point (common depth "
                      f"{planned.depth:.3g}, reachable from the initial states at the speed "
                      f"bound {decomposed.speed_bound:g}), so no conjunction of ψ̄ conflicts "
                      f"(Def. 2), in particular none of types 1-4")
        return fails, passes, None
    sat = joint_satisfiability(decomposed, speed=False)  # Def. 2: does any trajectory satisfy ψ̄?
    if sat.satisfiable and not sat.degenerate and sat.depth > 0.0:
        passes.append(f"satisfiable: witness positions hold exactly at every end point (common "
                      f"depth {sat.depth:.3g}), so no conjunction of ψ̄ conflicts (Def. 2), in "
                      f"particular none of types 1-4")
    else:
        report = find_conflicts(decomposed, limit)
        if report.conflicts:
            fails.extend(f"conflict of type {c.kind}: {c.message}" for c in report.conflicts)
        else:
            passes.append(f"no conflicting conjunctions of types 1-4 (cycles up to length {limit})")
        if sat.satisfiable:
            passes.append(f"jointly satisfiable at every end point (common depth {sat.depth:.3g})")
        else:
            fails.append(sat.message)
            return fails, passes, None
    fails.append(planned.message + " from the initial states")
    return fails, passes, None
