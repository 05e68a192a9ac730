"""STL as text: a lark grammar for formulas over the vector atoms of this project, and back.

The syntax takes rtamt's keywords and interval forms (``always[10:15]``, ``G[10,15]``,
``eventually``/``F``, ``until``/``U``, ``and``/``&``, ``or``/``|``, ``not``/``!``,
``implies``/``->``) over atoms on the state x_i of one agent (``x[5]``) or the relative state
e_ij = x_j - x_i of two agents (``e[5,8]``, eq. 2):

* ``norm(e[5,8] - [-15, 15]) <= 3``   -- the ball of eq. 4, h = r - ||e - c||;
* ``e[5,8] in ball([-15, 15], 3)``, ``x[1] in box([0, 0], [2, 4])`` -- Ball, Box (Def. 1);
* ``x[1] in ellipsoid([0, 0], [[0.25, 0], [0, 1]])`` -- the Ellipsoid (z - c)^T Q (z - c) <= 1;
* ``x[6][0] >= 5``, ``[1, -1] @ e[2,3] <= 4``, ``[[1, 0], [0, 1]] @ x[1] <= [3, 4]``
  -- linear inequalities, a Polytope {z | A z <= b} with h = min(b - A z).

``norm(...) >= r`` and ``>=`` of a box or ball are not convex; they are written as ``not``
of the convex atom (ρ = -h), which is what ``norm(...) >= r`` means. Strict comparisons
(``<``, ``>``) have the same robustness as ``<=``, ``>=``. The grammar is documented in
``docs/stl_text.md``; :func:`parse` builds :mod:`stldecomp.stl` formulas and
:func:`to_text` writes them back so that ``parse(to_text(phi)) == phi``.

Examples
--------
>>> phi = parse("G[10,15] norm(e[5,8] - [-15, 15]) <= 3")
>>> phi
G(child=Atom(predicate=Ball(center=(-15.0, 15.0), radius=3.0), agents=(5, 8)), a=10.0, b=15.0)
>>> to_text(phi)
'G[10,15] e[5,8] in ball([-15, 15], 3)'
>>> parse(to_text(phi)) == phi
True
>>> to_text(parse("always[0:5] (x[6][0] >= 5 and not x[1] in box([0, 0], [2, 2]))"))
'G[0,5] (x[6][0] >= 5 & !x[1] in box([0, 0], [2, 2]))'
>>> parse("x[6][0] >= 5")
Traceback (most recent call last):
...
stldecomp.stl_text.FormulaSyntaxError: column 1: x[6][0] needs the state dimension: no vector in the formula gives it (pass dim)
  x[6][0] >= 5
  ^
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np
from lark import Lark, Token, Transformer, Tree, v_args
from lark.exceptions import (
    LarkError,
    UnexpectedCharacters,
    UnexpectedEOF,
    UnexpectedInput,
    VisitError,
)

from .errors import ScenarioError
from .predicates import Ball, Box, Ellipsoid, Polytope, Predicate
from .stl import And, Atom, F, Formula, G, Not, Or, TrueFormula, U
from .tasks import AgentId

__all__ = [
    "GRAMMAR",
    "FormulaSyntaxError",
    "agent_text",
    "parse",
    "parse_specification",
    "to_text",
]

#: The grammar (lark, LALR(1)). Precedence from loosest to tightest: implies (right
#: associative), or, and, until (not associative: chains need parentheses), the prefix
#: operators not/G/F, atoms. Whitespace and ``#`` comments are ignored.
GRAMMAR = r"""
?start: formula

specification: definition+
definition: task_id "=" formula
task_id: NAME | STRING

?formula: implication
?implication: disjunction
    | disjunction IMPLIES implication -> implies
?disjunction: conjunction
    | disjunction OR conjunction -> disj
?conjunction: until_expr
    | conjunction AND until_expr -> conj
?until_expr: unary
    | unary UNTIL interval? unary -> until
?unary: NOT unary -> neg
    | ALWAYS interval? unary -> always
    | EVENTUALLY interval? unary -> eventually
    | primary
?primary: "(" formula ")"
    | TRUE -> true
    | FALSE -> false
    | atom

atom: signal "in" BALL "(" vector "," number ")"      -> in_ball
    | signal "in" BOX "(" vector "," vector ")"       -> in_box
    | signal "in" ELLIPSOID "(" vector "," matrix ")" -> in_ellipsoid
    | NORM "(" signal (MINUS vector | PLUS vector)? ")" CMP number -> norm
    | signal "[" INT "]" CMP number                   -> component
    | vector "@" signal CMP number                    -> dot
    | matrix "@" signal CMP bound                     -> matmul

signal: X "[" agent "]"              -> state
    | E "[" agent "," agent "]"      -> relative
agent: INT | NAME | STRING

interval: "[" number (":" | ",") number "]"
vector: "[" number ("," number)* "]"
matrix: "[" vector ("," vector)* "]"
bound: "[" number ("," number)* "]"
number: SIGNED_NUMBER

IMPLIES: "implies" | "->"
OR: "or" | "|"
AND: "and" | "&"
UNTIL: "until" | "U"
NOT: "not" | "!"
ALWAYS: "always" | "G"
EVENTUALLY: "eventually" | "F"
TRUE: "true"
FALSE: "false"
BALL: "ball"
BOX: "box"
ELLIPSOID: "ellipsoid"
NORM: "norm"
X: "x"
E: "e"
MINUS: "-"
PLUS: "+"
CMP: "<=" | ">=" | "<" | ">"
NAME: /[A-Za-z_][A-Za-z0-9_]*/
STRING: /"(?:[^"\\\n]|\\.)*"/
INT: /[0-9]+/
SIGNED_NUMBER: /[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?/

COMMENT: /#[^\n]*/
%import common.WS
%ignore WS
%ignore COMMENT
"""

#: Words the grammar reserves; an agent id or task id spelt like one must be quoted.
KEYWORDS: frozenset[str] = frozenset(
    ["implies", "or", "and", "until", "U", "not", "always", "G", "eventually", "F", "true",
     "false", "ball", "box", "ellipsoid", "norm", "x", "e", "in"]
)

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class FormulaSyntaxError(ScenarioError):
    """A formula that does not parse or does not make sense, with the column and a caret.

    ``line`` and ``column`` are 1-based; ``detail`` is the offending line of the text with a
    caret under the column. ``str(error)`` is the message followed by ``detail``.
    """

    def __init__(self, message: str, text: str, line: int, column: int, where: str = "",
                 file: str | None = None) -> None:
        self.text = text
        self.line = line
        self.column = column
        lines = text.split("\n")
        shown = lines[line - 1] if 0 < line <= len(lines) else ""
        self.detail = f"  {shown}\n  {' ' * max(column - 1, 0)}^"
        position = f"line {line}, column {column}" if len(lines) > 1 else f"column {column}"
        super().__init__(f"{position}: {message}", where, file)

    def __str__(self) -> str:
        return f"{self._text()}\n{self.detail}"

    def in_file(self, file: str) -> FormulaSyntaxError:
        error = FormulaSyntaxError("", self.text, self.line, self.column, self.where, file)
        error.message = self.message
        error.args = (error._text(),)
        return error

    def at(self, where: str) -> FormulaSyntaxError:
        """The same error, located at the field ``where`` (such as ``tasks[2].spec``)."""
        error = FormulaSyntaxError("", self.text, self.line, self.column, where, self.file)
        error.message = self.message
        error.args = (error._text(),)
        return error


@lru_cache(maxsize=2)
def _parser(start: str) -> Lark:
    return Lark(GRAMMAR, start=start, parser="lalr", propagate_positions=True,
                maybe_placeholders=False)


# ----------------------------------------------------------------------------- parsing
def parse(text: str, dim: int | None = None) -> Formula:
    """The :class:`~stldecomp.stl.Formula` written in ``text`` (syntax: module docstring).

    ``dim`` is the state dimension n; without it, n is read from the vectors in the formula
    (all of which must agree), and a formula with none (``x[6][0] >= 5``) needs ``dim``.

    Raises
    ------
    FormulaSyntaxError
        With the column and a caret, for a syntax error or a formula that makes no sense
        (an interval with a > b, a vector of the wrong length, a radius <= 0, ...).
    """
    tree = _parse_tree(text, "start")
    return _build(_Builder(text, _dimension(tree, text, dim)), tree)


def _build(builder: _Builder, tree: Tree[Token]) -> Formula:
    try:
        return builder.transform(tree)  # type: ignore[no-any-return]
    except VisitError as exc:  # lark wraps what the callbacks raise
        raise exc.orig_exc from None


def parse_specification(text: str, dim: int | None = None) -> dict[str, Formula]:
    """Named formulas ``id = formula``, one after the other (the files ``export`` writes).

    Ids are names (``phi_58``) or double-quoted strings; a repeated id is an error.
    """
    tree = _parse_tree(text, "specification")
    n = _dimension(tree, text, dim)
    builder = _Builder(text, n)
    out: dict[str, Formula] = {}
    for definition in tree.children:
        assert isinstance(definition, Tree)
        id_tree, body = definition.children
        assert isinstance(id_tree, Tree) and isinstance(body, Tree)
        token = id_tree.children[0]
        assert isinstance(token, Token)
        name = _unquote(token)
        if name in out:
            raise _error(text, token, f"task id {name!r} is defined twice")
        out[name] = _build(builder, body)
    return out


def _parse_tree(text: str, start: str) -> Tree[Token]:
    if not isinstance(text, str):
        raise TypeError(f"a formula is text, got {type(text).__name__}")
    try:
        return _parser(start).parse(text)
    except UnexpectedInput as exc:
        raise _syntax_error(text, exc) from None
    except LarkError as exc:  # pragma: no cover - lark raises UnexpectedInput for bad text
        raise FormulaSyntaxError(str(exc), text, 1, 1) from None


def _syntax_error(text: str, exc: UnexpectedInput) -> FormulaSyntaxError:
    token = getattr(exc, "token", None)
    if isinstance(exc, UnexpectedEOF) or getattr(token, "type", None) == "$END":
        lines = text.split("\n")
        return FormulaSyntaxError("the formula ends too early" + _expected(exc), text,
                                  len(lines), len(lines[-1]) + 1)
    line, column = exc.line, exc.column
    if isinstance(exc, UnexpectedCharacters):
        got = text[exc.pos_in_stream] if exc.pos_in_stream is not None else "?"
        message = f"unexpected character {got!r}"
    else:
        message = f"unexpected {str(token)!r}" if token is not None else "syntax error"
    return FormulaSyntaxError(message + _expected(exc), text, max(line, 1), max(column, 1))


_READABLE = {
    "LPAR": "'('", "RPAR": "')'", "LSQB": "'['", "RSQB": "']'", "COMMA": "','",
    "COLON": "':'", "SIGNED_NUMBER": "a number", "INT": "an index", "CMP": "a comparison",
    "NAME": "a name", "STRING": "a quoted string", "AT": "'@'", "EQUAL": "'='",
    "NOT": "'not'", "ALWAYS": "'always'/'G'", "EVENTUALLY": "'eventually'/'F'",
    "AND": "'and'", "OR": "'or'", "UNTIL": "'until'", "IMPLIES": "'implies'",
    "X": "'x[i]'", "E": "'e[i,j]'", "NORM": "'norm'", "TRUE": "'true'", "FALSE": "'false'",
    "IN": "'in'", "$END": "the end", "BALL": "'ball'", "BOX": "'box'", "ELLIPSOID": "'ellipsoid'", "MINUS": "'-'", "PLUS": "'+'",
}


def _expected(exc: UnexpectedInput) -> str:
    expected = getattr(exc, "expected", None) or getattr(exc, "allowed", None)
    if not expected:
        return ""
    names = sorted({_READABLE.get(str(e), str(e).lower()) for e in expected})
    if len(names) > 8:
        return ""
    return "; expected " + (names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1])


def _error(text: str, where: Token | Tree[Token] | Any, message: str) -> FormulaSyntaxError:
    line, column = _position(where)
    return FormulaSyntaxError(message, text, line, column)


def _position(item: Any) -> tuple[int, int]:
    if isinstance(item, Token):
        return item.line or 1, item.column or 1
    meta = getattr(item, "meta", item)
    if getattr(meta, "empty", True):
        return 1, 1
    return meta.line, meta.column


def _dimension(tree: Tree[Token], text: str, dim: int | None) -> int | None:
    """n from ``dim`` or the vectors of the formula; an error at the first that disagrees."""
    if dim is not None and (isinstance(dim, bool) or not isinstance(dim, int) or dim < 1):
        raise ValueError(f"dim must be an integer >= 1, got {dim!r}")
    found = dim
    for node in tree.iter_subtrees_topdown():
        if node.data != "vector":
            continue
        length = len(node.children)
        if found is None:
            found = length
        elif length != found:
            source = "dim" if dim is not None else "the first vector of the formula"
            raise _error(text, node, f"expected {found} numbers ({source}), got {length}")
    return found


def _unquote(token: Token) -> str:
    value = str(token)
    if token.type == "STRING":
        import json

        return str(json.loads(value))
    return value


class _Builder(Transformer[Token, Any]):
    """Parse tree -> Formula; every check that fails names the column of its node."""

    def __init__(self, text: str, dim: int | None) -> None:
        super().__init__(visit_tokens=False)
        self.text = text
        self.dim = dim

    def _fail(self, where: Any, message: str) -> FormulaSyntaxError:
        return _error(self.text, where, message)

    # ---------------------------------------------------------------- values
    @v_args(meta=True)
    def number(self, meta: Any, children: list[Token]) -> float:
        value = float(children[0])
        if not math.isfinite(value):
            raise self._fail(meta, f"expected a finite number, got {children[0]}")
        return value

    def vector(self, children: list[float]) -> tuple[float, ...]:
        return tuple(children)

    def bound(self, children: list[float]) -> tuple[float, ...]:
        return tuple(children)

    def matrix(self, children: list[tuple[float, ...]]) -> tuple[tuple[float, ...], ...]:
        return tuple(children)

    def agent(self, children: list[Token]) -> AgentId:
        token = children[0]
        if token.type == "INT":
            return int(token)
        return _unquote(token)

    @v_args(meta=True)
    def state(self, meta: Any, children: list[Any]) -> tuple[tuple[AgentId, ...], Any]:
        return (children[1],), meta

    @v_args(meta=True)
    def relative(self, meta: Any, children: list[Any]) -> tuple[tuple[AgentId, ...], Any]:
        i, j = children[1], children[2]
        if i == j:
            raise self._fail(meta, f"e[{i},{j}] joins an agent to itself; write x[{i}]")
        return (i, j), meta

    @v_args(meta=True)
    def interval(self, meta: Any, children: list[float]) -> tuple[float, float]:
        a, b = children
        if a < 0:
            raise self._fail(meta, f"an interval starts at a time >= 0, got [{a:g}, {b:g}]")
        if a > b:
            raise self._fail(meta, f"an interval [a, b] needs a <= b, got [{a:g}, {b:g}]")
        return a, b

    # ----------------------------------------------------------------- atoms
    def _predicate(self, meta: Any, make: Callable[[], Predicate]) -> Predicate:
        try:
            return make()
        except ValueError as exc:
            raise self._fail(meta, str(exc)) from None

    def _atom(self, meta: Any, predicate: Predicate, signal: Any, negate: bool) -> Formula:
        atom = Atom(predicate, signal[0])
        return Not(atom) if negate else atom

    @v_args(meta=True)
    def in_ball(self, meta: Any, children: list[Any]) -> Formula:
        signal, _, center, radius = children
        if radius <= 0:
            raise self._fail(meta, f"a ball radius must be > 0, got {radius:g}")
        return self._atom(meta, self._predicate(meta, lambda: Ball(center, radius)), signal, False)

    @v_args(meta=True)
    def in_box(self, meta: Any, children: list[Any]) -> Formula:
        signal, _, center, size = children
        if any(v <= 0 for v in size):
            raise self._fail(meta, f"box sizes must be > 0, got {list(size)}")
        return self._atom(meta, self._predicate(meta, lambda: Box(center, size)), signal, False)

    @v_args(meta=True)
    def in_ellipsoid(self, meta: Any, children: list[Any]) -> Formula:
        signal, _, center, Q = children
        ellipsoid = self._predicate(meta, lambda: Ellipsoid(center, Q))
        return self._atom(meta, ellipsoid, signal, False)

    @v_args(meta=True)
    def norm(self, meta: Any, children: list[Any]) -> Formula:
        signal = children[1]
        center: tuple[float, ...]
        if len(children) == 6:
            sign, vector = children[2], children[3]
            center = vector if sign.type == "MINUS" else tuple(-v for v in vector)
        else:
            if self.dim is None:
                raise self._fail(meta, "norm(...) needs the state dimension: no vector in the "
                                       "formula gives it (pass dim)")
            center = (0.0,) * self.dim
        cmp, radius = children[-2], children[-1]
        if radius <= 0:
            raise self._fail(meta, f"the radius of norm(...) {cmp} r must be > 0, got {radius:g}")
        ball = self._predicate(meta, lambda: Ball(center, radius))
        return self._atom(meta, ball, signal, negate=str(cmp) in (">=", ">"))

    def _linear(self, meta: Any, A: Any, b: Any, cmp: Token, signal: Any) -> Formula:
        A, b = np.asarray(A, dtype=float), np.asarray(b, dtype=float)
        if str(cmp) in (">=", ">"):
            A, b = -A + 0.0, -b + 0.0  # a.z >= c is -a.z <= -c: h = a.z - c (no -0.0)
        return self._atom(meta, self._predicate(meta, lambda: Polytope(A, b)), signal, False)

    @v_args(meta=True)
    def component(self, meta: Any, children: list[Any]) -> Formula:
        signal, index, cmp, value = children
        k = int(index)
        if self.dim is None:
            raise self._fail(meta, f"{self.text[meta.start_pos:index.end_pos + 1]} needs the "
                                   "state dimension: no vector in the formula gives it (pass dim)")
        if k >= self.dim:
            raise self._fail(index, f"component {k} of a state of dimension {self.dim} "
                                    f"(components 0 to {self.dim - 1})")
        row = np.zeros(self.dim)
        row[k] = 1.0
        return self._linear(meta, [row], [value], cmp, signal)

    @v_args(meta=True)
    def dot(self, meta: Any, children: list[Any]) -> Formula:
        a, signal, cmp, value = children
        return self._linear(meta, [a], [value], cmp, signal)

    @v_args(meta=True)
    def matmul(self, meta: Any, children: list[Any]) -> Formula:
        A, signal, cmp, b = children
        if len(b) != len(A):
            raise self._fail(meta, f"the matrix has {len(A)} rows but the bound has "
                                   f"{len(b)} numbers")
        return self._linear(meta, A, b, cmp, signal)

    # -------------------------------------------------------------- formulas
    def true(self, children: list[Any]) -> Formula:
        return TrueFormula()

    def false(self, children: list[Any]) -> Formula:
        return Not(TrueFormula())

    def neg(self, children: list[Any]) -> Formula:
        return Not(children[1])

    def conj(self, children: list[Any]) -> Formula:
        return And(children[0], children[2])

    def disj(self, children: list[Any]) -> Formula:
        return Or(children[0], children[2])

    def implies(self, children: list[Any]) -> Formula:
        return Or(Not(children[0]), children[2])  # φ → ψ is ¬φ ∨ ψ

    def _bounded(self, children: list[Any]) -> tuple[float, float]:
        keyword = children[0]
        if len(children) < 3:
            raise self._fail(keyword, f"'{keyword}' needs an interval, as in {keyword}[0:5]: "
                                      "stldecomp's STL has bounded intervals (eq. 2)")
        return children[1]  # type: ignore[no-any-return]

    def always(self, children: list[Any]) -> Formula:
        a, b = self._bounded(children)
        return G(children[-1], a, b)

    def eventually(self, children: list[Any]) -> Formula:
        a, b = self._bounded(children)
        return F(children[-1], a, b)

    def until(self, children: list[Any]) -> Formula:
        left, keyword = children[0], children[1]
        if len(children) < 4:
            raise self._fail(keyword, f"'{keyword}' needs an interval, as in {keyword}[0:5]: "
                                      "stldecomp's STL has bounded intervals (eq. 2)")
        a, b = children[2]
        return U(left, children[3], a, b)


# ----------------------------------------------------------------------------- writing
def _num(value: float) -> str:
    """A float as the shortest text that reads back equal (integers without '.0')."""
    value = float(value)
    if value.is_integer() and abs(value) < 1e15 and not (value == 0 and math.copysign(1, value) < 0):
        return str(int(value))
    return repr(value)


def _vec(values: Any) -> str:
    return "[" + ", ".join(_num(v) for v in values) + "]"


def agent_text(agent: AgentId) -> str:
    """An agent id as the grammar reads it: integers bare, names bare, others quoted."""
    if isinstance(agent, int) and not isinstance(agent, bool):
        return str(agent)
    text = str(agent)
    if _IDENTIFIER.fullmatch(text) and text not in KEYWORDS:
        return text
    import json

    return json.dumps(text)


def _signal(agents: tuple[AgentId, ...]) -> str:
    if len(agents) == 1:
        return f"x[{agent_text(agents[0])}]"
    return f"e[{agent_text(agents[0])},{agent_text(agents[1])}]"


def _predicate_text(predicate: Predicate, signal: str) -> str:
    writer = _PREDICATE_WRITERS.get(type(predicate))
    if writer is None:
        raise ValueError(f"no text form for a predicate of kind {predicate.kind!r}")
    return writer(predicate, signal)


def _ball_text(p: Any, signal: str) -> str:
    return f"{signal} in ball({_vec(p.center)}, {_num(p.radius)})"


def _box_text(p: Any, signal: str) -> str:
    return f"{signal} in box({_vec(p.center)}, {_vec(p.size)})"


def _ellipsoid_text(p: Any, signal: str) -> str:
    Q = "[" + ", ".join(_vec(row) for row in p.Q) + "]"
    return f"{signal} in ellipsoid({_vec(p.center)}, {Q})"


def _polytope_text(p: Any, signal: str) -> str:
    A, b = p.A, p.b
    if len(A) == 1:
        row = A[0]
        nonzero = [k for k, v in enumerate(row) if v != 0.0]
        if len(nonzero) == 1 and abs(row[nonzero[0]]) == 1.0:
            k = nonzero[0]
            if row[k] > 0:
                return f"{signal}[{k}] <= {_num(b[0])}"
            return f"{signal}[{k}] >= {_num(0.0 - b[0])}"
        return f"{_vec(row)} @ {signal} <= {_num(b[0])}"
    return "[" + ", ".join(_vec(row) for row in A) + f"] @ {signal} <= {_vec(b)}"


#: The text form of each predicate kind (the inverse of the atom rules of :data:`GRAMMAR`).
_PREDICATE_WRITERS: dict[type, Callable[[Any, str], str]] = {
    Ball: _ball_text,
    Box: _box_text,
    Polytope: _polytope_text,
    Ellipsoid: _ellipsoid_text,
}


def to_text(formula: Formula) -> str:
    """``formula`` in the syntax of :func:`parse`; ``parse(to_text(phi)) == phi``.

    Binary operators are written in parentheses, so the text needs no precedence rules;
    a G, F, U interval is written with ``,``. And/Or nodes with a single operand have no
    text of their own (they read back as the operand).
    """
    return _write(formula)


def _write(phi: Formula) -> str:
    if isinstance(phi, Atom):
        return _predicate_text(phi.predicate, _signal(phi.agents))
    if isinstance(phi, TrueFormula):
        return "true"
    if isinstance(phi, Not):
        return "!" + _write(phi.child)
    if isinstance(phi, (And, Or)):
        symbol = " & " if isinstance(phi, And) else " | "
        return "(" + symbol.join(_write(c) for c in phi.children) + ")"
    if isinstance(phi, (G, F)):
        return f"{phi._symbol}[{_num(phi.a)},{_num(phi.b)}] {_write(phi.child)}"
    if isinstance(phi, U):
        return f"({_write(phi.left)} U[{_num(phi.a)},{_num(phi.b)}] {_write(phi.right)})"
    raise ValueError(f"no text form for a formula of type {type(phi).__name__}")
