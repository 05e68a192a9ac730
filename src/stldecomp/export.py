"""Per-agent monitors: the tasks each agent takes part in, as rtamt specifications or as text.

A decomposed scenario ψ̄ gives every agent the sub-tasks on its own state and on the edges
of G_c it is on (eq. 7-10); :func:`export` writes, for each agent i, the conjunction of the
tasks whose atoms depend on x_i, in one of two formats:

* ``rtamt``: a complete rtamt specification (``input float x5_0`` declarations, one
  ``output`` per task and ``agent_<i>`` for their conjunction). The state x_i is spread over
  scalar variables ``x<i>_<k>`` (coordinate k, the ``<i>:<k>`` column of
  ``trajectory.csv``); e_ij = x_j - x_i is written out per coordinate. A ball's h is
  ``r - sqrt(pow(z_0 - c_0, 2) + ...)``, a box's the conjunction of ``ν_k/2 - abs(z_k - p_k)``
  (eq. 9a), a polytope's the conjunction of its rows ``b_r - a_r z``; the paper's closed until
  φ1 U φ2 is rtamt's ``φ1 until (φ1 and φ2)`` (rtamt's until is half-open). Every sum is
  parenthesised step by step, as rtamt 0.4 reads ``x - 1 + 1`` as ``x - (1 + 1)``. Interval bounds
  are in the trajectory's time unit: a discrete-time rtamt monitor needs them to be multiples
  of its sampling period (``spec.set_sampling_period(dt, 's')``).
* ``text``: ``id = formula`` lines in the syntax of :mod:`stldecomp.stl_text`, which
  :func:`~stldecomp.stl_text.parse_specification` reads back equal.

Both come with ``index.json``: the format, the agents with their file, output, tasks and
variables, and every task's agents and text.

Examples
--------
>>> from stldecomp.stl import parse
>>> rtamt_formula(parse("G[10,15] e[5,8] in ball([-15, 15], 3)"))
'always[10:15]((3 - sqrt((pow((x8_0 - x5_0) + 15, 2) + pow((x8_1 - x5_1) - 15, 2)))) >= 0)'
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ScenarioError
from .predicates import Ball, Box, Ellipsoid, Polytope
from .stl import And, Atom, F, Formula, G, Not, Or, TrueFormula, U, formula_agents
from .stl_text import _num, agent_text, to_text
from .tasks import AgentId

__all__ = ["FORMATS", "Export", "export", "rtamt_formula", "write_export"]

#: The export formats and the file ending of their per-agent files.
FORMATS: Mapping[str, str] = {"rtamt": ".rtamt", "text": ".stl"}

#: Words rtamt's parser reserves (operators, functions, types, time units): never names.
RTAMT_RESERVED: frozenset[str] = frozenset(
    ["always", "eventually", "historically", "once", "since", "until", "unless", "and", "or", "not", "implies", "iff", "xor", "rise", "fall", "prev", "next", "abs", "sqrt", "exp", "pow", "s", "ms", "us", "ns", "ps", "topic", "import", "input", "output", "internal", "const", "real", "float", "long", "complex", "int", "bool", "assertion", "specification", "from", "G", "F", "H", "O", "U", "S", "X", "R", "true", "false"]
)

Variable = Callable[[AgentId, int], str]


# --------------------------------------------------------------------------- rtamt text
def default_variable(agent: AgentId, k: int) -> str:
    """``x<agent>_<k>``: the rtamt variable of coordinate k of agent ``agent``."""
    return f"x{_identifier(str(agent))}_{k}"


def _identifier(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", text)


def rtamt_formula(formula: Formula, variable: Variable = default_variable) -> str:
    """``formula`` in rtamt's STL syntax over scalar variables ``variable(agent, k)``.

    rtamt's robustness of ``lhs >= rhs`` is lhs - rhs, so every atom is written as
    ``h(z) >= 0`` with h as in :mod:`stldecomp.predicates` and ρ is the same (Sec. II-A).
    The constant true has no rtamt form (ValueError).
    """
    return _rt(formula, variable)


def _rt(phi: Formula, var: Variable) -> str:
    if isinstance(phi, Atom):
        writer = _ATOM_WRITERS.get(type(phi.predicate))
        if writer is None:
            raise ValueError(f"no rtamt form for a predicate of kind {phi.predicate.kind!r}")
        return writer(phi.predicate, _coordinates(phi.agents, phi.predicate.dim, var))
    if isinstance(phi, Not):
        return f"not({_rt(phi.child, var)})"
    if isinstance(phi, (And, Or)):
        word = " and " if isinstance(phi, And) else " or "
        return "(" + word.join(f"({_rt(c, var)})" for c in phi.children) + ")"
    if isinstance(phi, (G, F)):
        word = "always" if isinstance(phi, G) else "eventually"
        return f"{word}[{_num(phi.a)}:{_num(phi.b)}]({_rt(phi.child, var)})"
    if isinstance(phi, U):
        left, right = _rt(phi.left, var), _rt(phi.right, var)
        # rtamt holds φ1 on [t, t1); the paper's closed [t, t1] adds φ1 at t1.
        return f"(({left}) until[{_num(phi.a)}:{_num(phi.b)}] (({left}) and ({right})))"
    if isinstance(phi, TrueFormula):
        raise ValueError("rtamt has no constant true")  # noqa: TRY004 - a value, not a type error
    raise TypeError(f"no rtamt form for a formula of type {type(phi).__name__}")


def _coordinates(agents: tuple[AgentId, ...], n: int, var: Variable) -> list[str]:
    if len(agents) == 1:
        return [var(agents[0], k) for k in range(n)]
    i, j = agents
    return [f"({var(j, k)} - {var(i, k)})" for k in range(n)]


def _minus(z: str, c: float) -> str:
    """z - c written without a double sign (rtamt reads ``z - -1`` as an error)."""
    if c == 0:
        return z
    return f"{z} - {_num(c)}" if c > 0 else f"{z} + {_num(-c)}"


def _ball_rt(p: Any, z: list[str]) -> str:
    squares = ""
    for zk, ck in zip(z, p.center):  # nested sums: see _polytope_rt
        square = f"pow({_minus(zk, ck)}, 2)"
        squares = f"({squares} + {square})" if squares else square
    return f"({_num(p.radius)} - sqrt({squares})) >= 0"


def _box_rt(p: Any, z: list[str]) -> str:
    rows = [f"({_num(s / 2.0)} - abs({_minus(zk, ck)})) >= 0"
            for zk, ck, s in zip(z, p.center, p.size)]
    return rows[0] if len(rows) == 1 else " and ".join(f"({r})" for r in rows)


def _polytope_rt(p: Any, z: list[str]) -> str:
    rows = []
    for a, b in zip(p.A, p.b):
        # b - a.z expanded term by term (rtamt has no unary minus on a variable), every step
        # in parentheses: rtamt 0.4 reads x - 1 + 1 as x - (1 + 1).
        text = _num(b)
        for coef, zk in zip(a, z):
            if coef != 0.0:
                term = zk if abs(coef) == 1.0 else f"{_num(abs(coef))} * {zk}"
                text = f"({text} - {term})" if coef > 0 else f"({text} + {term})"
        rows.append(f"{text} >= 0")
    return rows[0] if len(rows) == 1 else " and ".join(f"({r})" for r in rows)


def _ellipsoid_rt(p: Any, z: list[str]) -> str:
    # h = s - ||M (z - c)|| (the ellipsoid's norm form): one pow per row of M
    form = p.conic_form()
    squares = ""
    for row in form.M:
        text = ""
        for coef, zk, ck in zip(row, z, form.c):
            if coef != 0.0:
                d = _minus(zk, float(ck))
                term = f"({d})" if abs(coef) == 1.0 else f"{_num(abs(float(coef)))} * ({d})"
                if not text:
                    text = term if coef > 0 else f"0 - {term}"
                else:
                    text = f"({text} + {term})" if coef > 0 else f"({text} - {term})"
        square = f"pow({text or '0'}, 2)"
        squares = f"({squares} + {square})" if squares else square
    return f"({_num(float(form.s))} - sqrt({squares})) >= 0"


#: The rtamt form of each predicate kind's h (the same functions as in predicates.py).
_ATOM_WRITERS: dict[type, Callable[[Any, list[str]], str]] = {
    Ball: _ball_rt,
    Box: _box_rt,
    Polytope: _polytope_rt,
    Ellipsoid: _ellipsoid_rt,
}


# ------------------------------------------------------------------------ per-agent files
@dataclass(frozen=True)
class Export:
    """The files of an export: name -> text (``index.json`` among them)."""

    format: str
    files: Mapping[str, str]

    @property
    def index(self) -> dict[str, Any]:
        return json.loads(self.files["index.json"])  # type: ignore[no-any-return]


def export(formulas: Mapping[str, Formula], agents: tuple[AgentId, ...], dim: int,
           format: str = "rtamt", name: str = "") -> Export:
    """Per agent, the specification of the formulas (tasks) that depend on its state.

    ``formulas`` is task id -> formula (the tasks of ψ̄, see
    :func:`stldecomp.monitor.load_monitored_file`), ``agents`` every agent of the team (an agent
    without tasks gets no file), ``dim`` the state dimension n, ``name`` the scenario's name
    for the comments.
    """
    if format not in FORMATS:
        raise ValueError(f"unknown export format {format!r}; expected one of {list(FORMATS)}")
    stems = _unique({a: f"agent_{_identifier(str(a))}" for a in agents})
    variables = _unique({a: f"x{_identifier(str(a))}" for a in agents})
    task_names = _unique({t: _rtamt_name(t) for t in formulas}, frozenset(stems.values()))

    def var(agent: AgentId, k: int) -> str:
        return f"{variables[agent]}_{k}"

    involved = {t: formula_agents(phi) for t, phi in formulas.items()}
    tasks_of: dict[AgentId, list[str]] = {a: [] for a in agents}
    for t, team in involved.items():  # one pass: export stays linear in the team size
        for a in team:
            if a not in tasks_of:
                raise ValueError(f"task {t!r} is on agent {a!r}, which is not in the team")
            tasks_of[a].append(t)
    files: dict[str, str] = {}
    index: dict[str, Any] = {"format": format, "scenario": name, "dim": dim, "agents": [],
                             "tasks": {}}
    for t, phi in formulas.items():
        entry: dict[str, Any] = {"agents": list(involved[t]), "text": to_text(phi)}
        if format == "rtamt":
            entry["name"], entry["rtamt"] = task_names[t], rtamt_formula(phi, var)
        index["tasks"][t] = entry
    for agent in agents:
        own = tasks_of[agent]
        record: dict[str, Any] = {"id": agent, "tasks": own, "file": None}
        if own:
            file = stems[agent] + FORMATS[format]
            record["file"] = file
            if format == "rtamt":
                text, record["output"], record["variables"] = _rtamt_file(
                    agent, own, formulas, involved, task_names, stems[agent], var, dim, name)
            else:
                text = _text_file(agent, own, formulas, name)
            files[file] = text
        index["agents"].append(record)
    files["index.json"] = json.dumps(index, indent=2) + "\n"
    return Export(format, files)


def _rtamt_name(task_id: str) -> str:
    name = _identifier(task_id)
    if not name or name[0].isdigit() or name in RTAMT_RESERVED:
        name = f"task_{name}"
    return name


def _unique(names: Mapping[Any, str], reserved: frozenset[str] = frozenset()) -> dict[Any, str]:
    """The same names, with ``_2``, ``_3``, ... where two keys would share one."""
    taken = set(reserved)
    out = {}
    for key, name in names.items():
        candidate, k = name, 2
        while candidate in taken:
            candidate, k = f"{name}_{k}", k + 1
        taken.add(candidate)
        out[key] = candidate
    return out


def _header(agent: AgentId, name: str, comment: str) -> list[str]:
    scenario = f" of scenario {name}" if name else ""
    return [f"{comment} stldecomp export: the tasks agent {agent} takes part in{scenario}"]


def _rtamt_file(agent: AgentId, own: list[str], formulas: Mapping[str, Formula],
                involved: Mapping[str, tuple[AgentId, ...]], names: Mapping[str, str],
                stem: str, var: Variable, n: int, name: str) -> tuple[str, str, dict[str, Any]]:
    team: list[AgentId] = []
    for t in own:
        team.extend(a for a in involved[t] if a not in team)
    lines = _header(agent, name, "//")
    lines.append("// x<agent>_<k> is coordinate k of agent <agent> (trajectory.csv column "
                 "<agent>:<k>); times in the trajectory's unit")
    variables: dict[str, Any] = {}
    for a in team:
        for k in range(n):
            variables[var(a, k)] = {"agent": a, "coordinate": k, "column": f"{a}:{k}"}
            lines.append(f"input float {var(a, k)}")
    for t in own:
        lines.append(f"output float {names[t]}")
    output = names[own[0]]
    if len(own) > 1:
        output = stem
        lines.append(f"output float {output}")
    for t in own:
        lines.append(f"{names[t]} = {rtamt_formula(formulas[t], var)}")
    if len(own) > 1:
        lines.append(f"{output} = " + " and ".join(f"({names[t]})" for t in own))
    return "\n".join(lines) + "\n", output, variables


def _text_file(agent: AgentId, own: list[str], formulas: Mapping[str, Formula], name: str) -> str:
    lines = _header(agent, name, "#")
    lines.append("# syntax: docs/stl_text.md; read with stldecomp.stl_text.parse_specification")
    lines.extend(f"{agent_text(t)} = {to_text(formulas[t])}" for t in own)
    return "\n".join(lines) + "\n"


def write_export(bundle: Export, directory: str | os.PathLike[str]) -> list[Path]:
    """Write the files of ``bundle`` into ``directory`` (created if needed), all or none.

    They are written into a temporary directory beside it first and moved in only when all
    of them are, so an error leaves no partial export. Returns the paths written.
    """
    from .files import atomic_write_text

    out = Path(directory)
    for file in bundle.files:
        if (out / file).is_dir():
            raise ScenarioError(f"{file} in the output directory is a directory", file=str(out))
    try:
        if out.exists() and not out.is_dir():
            raise ScenarioError("exists and is not a directory", file=str(out))
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".export-", dir=out.parent))
        try:
            for file, text in bundle.files.items():
                atomic_write_text(tmp / file, text)
            out.mkdir(exist_ok=True)
            written = []
            for file in bundle.files:
                os.replace(tmp / file, out / file)
                written.append(out / file)
            return written
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    except OSError as exc:
        raise ScenarioError(f"cannot write: {exc.strerror or exc}", file=str(out)) from None
