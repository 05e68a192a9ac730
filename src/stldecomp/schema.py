"""The scenario file format: a strict YAML schema and its conversion to and from :class:`Scenario`.

The format is documented field by field in ``docs/scenario.md``. Reading goes in three steps,
each of which reports its first fault as a :class:`~stldecomp.errors.ScenarioError` naming the
file, the place (``tasks[3] (id phi_58).ball.radius``) and what was expected:

1. YAML syntax (with duplicate mapping keys rejected, and YAML 1.2 numbers such as ``1e3``
   read as numbers rather than strings);
2. structure and types, checked by the pydantic models of :mod:`stldecomp.schema_models` with
   ``extra="forbid"`` and no coercion (a document in the plain form, :data:`PLAIN_TOP`, is
   checked here without them: the same checks, without their cost at start-up);
3. meaning: vector lengths against ``dim``, intervals, radii, sizes, non-empty polytopes,
   known agents, edges and paths (the last ones by :class:`Scenario` itself).

Writing produces the same schema with every float written by ``repr``, so that loading what
:func:`save_scenario` wrote gives an equal :class:`Scenario`.

Examples
--------
>>> from stldecomp import Always, Ball, Scenario, Task
>>> s = Scenario("two", 2, {1: (0.0, 0.0), 2: (1.0, 0.0)}, ((1, 2),),
...              (Task(Always(0, 5), Ball((1.0, 0.0), 0.5), edge=(1, 2), id="near"),))
>>> scenario_to_dict(s)["tasks"][0]
{'id': 'near', 'edge': [1, 2], 'always': [0.0, 5.0], 'ball': {'center': [1.0, 0.0], 'radius': 0.5}}
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from .communication import Communication, LinkEvent
from .errors import QUOTE_LIMIT, ScenarioError, quote
from .predicates import PREDICATE_KINDS, Predicate
from .tasks import AgentId, Always, Eventually, Task, TemporalOperator

if TYPE_CHECKING:  # only for annotations: scenario.py imports this module, not the reverse
    from .scenario import Scenario
    from .schema_models import CommunicationSpec, DynamicsModelSpec, ScenarioSpec, _TaskFields
    from .stl import Formula

__all__ = [
    "dump_scenario",
    "load_scenario_file",
    "parse_scenario",
    "save_scenario",
    "scenario_to_dict",
    "task_to_dict",
]

#: Keys that select a predicate in a task, in the order they are tried (the registry's).
PREDICATE_KEYS: tuple[str, ...] = tuple(PREDICATE_KINDS)

#: Keys that select a temporal operator in a task.
OPERATOR_KEYS: tuple[str, ...] = ("always", "eventually")


#: Largest magnitude of a number in a scenario file. Lengths and times far beyond it leave no
#: room for the sums and products of the programs in double precision (a box at 1e300 has no
#: finite volume); see docs/reliability.md for the scale range that is tested.
MAX_MAGNITUDE: float = 1e12
#: Deepest nesting of lists and mappings in a scenario file (a scenario needs 6 levels; the
#: limit keeps every recursive step of reading far from Python's recursion limit).
MAX_DEPTH: int = 32
#: Most nodes that YAML aliases may add to a document when expanded (a file without aliases
#: adds none): an "alias bomb" of a few lines is refused instead of expanding to gigabytes.
MAX_ALIAS_EXPANSION: int = 1_000_000


# --------------------------------------------------------------------------- scalar types
class _Refused(ValueError):
    """A value the schema refuses: an error kind, a message template and its values (the
    models of :mod:`stldecomp.schema_models` report it as pydantic's custom error)."""

    def __init__(self, kind: str, template: str, context: dict[str, Any] | None = None) -> None:
        super().__init__(kind)
        self.kind, self.template, self.context = kind, template, context or {}


def _show(value: Any) -> str:
    """A value as the user wrote it in YAML, for messages."""
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    return quote(value)


def _short(text: str) -> str:
    """An id or name as a place in a message: at most QUOTE_LIMIT characters."""
    return text if len(text) <= QUOTE_LIMIT else text[: QUOTE_LIMIT - 3] + "..."


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Refused("number", "expected a number, got {got}", {"got": _show(value)})
    try:
        result = float(value)
    except OverflowError:
        result = math.inf
    if not math.isfinite(result):
        raise _Refused(
            "finite", "expected a finite number, got {got}", {"got": _show(value)}
        )
    if abs(result) > MAX_MAGNITUDE:
        raise _Refused(
            "magnitude", "expected a number of magnitude at most {limit}, got {got}",
            {"got": _show(value), "limit": f"{MAX_MAGNITUDE:g}"},
        )
    return result


def _integer(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _Refused(
            "integer", "expected an integer, got {got}", {"got": _show(value)}
        )
    return value


def _text(value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise _Refused(
            "text", "expected a non-empty string, got {got}", {"got": _show(value)}
        )
    return value


def _agent_id(value: Any) -> AgentId:
    if isinstance(value, bool) or not isinstance(value, (int, str)) or value == "":
        raise _Refused(
            "agent_id",
            "expected an agent id (an integer or a non-empty string), got {got}",
            {"got": _show(value)},
        )
    return value


def _mapping(value: Any) -> dict[Any, Any]:
    if not isinstance(value, Mapping):
        raise _Refused("mapping", "expected a mapping, got {got}", {"got": _show(value)})
    return dict(value)





# --------------------------------------------------------------------------- YAML dialect
# YAML 1.1 (PyYAML) reads 1e3 as a string; YAML 1.2 and every user read it as a number.
_FLOAT_12 = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


def _safe_base() -> type:
    """SafeLoader, with libyaml's scanner and parser (C) when PyYAML was built with libyaml.

    The scanner and parser are where PyYAML spends its time (about 4x faster in C: 0.44 s
    instead of 1.85 s for a 1,000-agent scenario); the composer, the constructor and the
    resolver stay PyYAML's Python ones, so that hooks on composing nodes (aliases, depth)
    and the constructor's checks apply unchanged.
    """
    try:
        from yaml.cyaml import CParser
    except ImportError:
        return yaml.SafeLoader

    class CSafeLoader(yaml.composer.Composer, CParser, yaml.constructor.SafeConstructor,
                      yaml.resolver.Resolver):
        def __init__(self, stream: str) -> None:
            CParser.__init__(self, stream)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.composer.Composer.__init__(self)
            yaml.resolver.Resolver.__init__(self)

    return CSafeLoader


class _Loader(_safe_base()):  # type: ignore[misc]
    """Safe YAML with YAML 1.2 exponent floats and duplicate mapping keys rejected.

    Bounded: nesting at most :data:`MAX_DEPTH` levels (also after alias expansion), aliases
    adding at most :data:`MAX_ALIAS_EXPANSION` nodes, no recursive aliases, strings valid
    Unicode (no lone surrogates) and integers of at most 4300 digits, each refused with the
    line and column where it starts.
    """

    _depth = 0
    #: Whether an alias was met: without one, the tree is as deep as composing saw and has
    #: one node per value, so the expansion check has nothing to find.
    _aliased = False

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f"nested deeper than {MAX_DEPTH} levels", self.peek_event().start_mark)
            if self.check_event(yaml.AliasEvent):
                self._aliased = True
            return super().compose_node(parent, index)  # type: ignore[no-any-return]
        finally:
            self._depth -= 1

    def compose_document(self) -> yaml.Node:
        node = super().compose_document()
        if self._aliased:
            _check_expansion(node)
        return node  # type: ignore[no-any-return]

    def construct_scalar(self, node: yaml.Node) -> Any:
        value = super().construct_scalar(node)  # type: ignore[arg-type]
        if isinstance(value, str):
            try:
                value.encode("utf-8")
            except UnicodeEncodeError:
                raise yaml.constructor.ConstructorError(
                    None, None, "a string holds a lone surrogate (\\ud800-\\udfff), which is "
                    "not valid Unicode", node.start_mark) from None
        return value

    def construct_yaml_int(self, node: yaml.Node) -> int:
        try:
            return super().construct_yaml_int(node)  # type: ignore[arg-type,no-any-return]
        except ValueError:
            raise yaml.constructor.ConstructorError(
                None, None, "an integer with too many digits", node.start_mark) from None

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        self.flatten_mapping(node)
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:
                continue  # unhashable: the base constructor reports it
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {_show(key)}: each key may appear once",
                    key_node.start_mark,
                )
        return super().construct_mapping(node, deep=deep)


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)


def _check_expansion(root: yaml.Node | None) -> None:
    """Refuse a document whose aliases expand it too far or too deep, or refer to themselves.

    Each distinct node is visited once (its expanded size and height are remembered), so the
    cost is linear in the file, whatever the aliases would expand to.
    """
    if root is None:
        return
    memo: dict[int, tuple[int, int]] = {}
    active: set[int] = set()

    def visit(node: yaml.Node, level: int) -> tuple[int, int]:
        key = id(node)
        if key in active:
            raise yaml.composer.ComposerError(None, None, "an alias refers to a node that contains "
                                              "it (a recursive structure)", node.start_mark)
        known = memo.get(key)
        if known is None:
            if level > MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f"aliases nest the document deeper than {MAX_DEPTH} levels",
                    node.start_mark)
            active.add(key)
            size, height = 1, 0
            children: list[yaml.Node] = []
            if isinstance(node, yaml.SequenceNode):
                children = list(node.value)
            elif isinstance(node, yaml.MappingNode):
                children = [part for pair in node.value for part in pair]
            for child in children:
                child_size, child_height = visit(child, level + 1)
                size += child_size
                height = max(height, child_height + 1)
            active.discard(key)
            known = memo[key] = (size, height)
        if level + known[1] > MAX_DEPTH:
            raise yaml.composer.ComposerError(
                None, None, f"aliases nest the document deeper than {MAX_DEPTH} levels",
                node.start_mark)
        if known[0] - len(memo) > MAX_ALIAS_EXPANSION:
            raise yaml.composer.ComposerError(
                None, None, f"aliases expand the document by more than {MAX_ALIAS_EXPANSION} "
                "values (refused, to bound the work of reading it)", node.start_mark)
        return known

    visit(root, 1)


class _Flow(list):  # type: ignore[type-arg]
    """A list written in flow style: ``[1.0, 2.0]``."""


class _FlowMap(dict):  # type: ignore[type-arg]
    """A mapping written in flow style: ``{center: [0.0, 0.0], radius: 1.0}``."""


def _safe_dumper_base() -> type:
    """SafeDumper, with libyaml's emitter (C) when PyYAML was built with libyaml.

    The emitter is where writing spends its time (5x faster in C: 0.7 s instead of 3.6 s
    for a decomposed 1,000-agent scenario). libyaml writes block lists inside a mapping
    without indenting them (``key:`` then ``- item`` in the same column), which reads back
    the same; the Python emitter, without libyaml, indents them.
    """
    try:
        from yaml.cyaml import CSafeDumper
    except ImportError:
        return yaml.SafeDumper
    return CSafeDumper


class _Dumper(_safe_dumper_base()):  # type: ignore[misc]
    """Safe YAML that quotes every string the loader would not read back."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)  # the Python emitter: indented block lists


for _cls in (_Loader, _Dumper):
    _cls.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))
_Dumper.add_representer(
    _Flow, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True)
)
_Dumper.add_representer(
    _FlowMap, lambda d, v: d.represent_mapping("tag:yaml.org,2002:map", v.items(), flow_style=True)
)
del _cls


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    # YAML reads NEL and the Unicode line separators as line breaks even inside plain or
    # single-quoted scalars; double quotes escape them, so the string reads back unchanged.
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        # The loader refuses lone surrogates; writing one would give a file that cannot be read.
        raise ScenarioError(f"cannot write {quote(value)}: a string holds a lone surrogate, "
                            f"which is not valid Unicode") from None
    style = '"' if not value.isprintable() else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_Dumper.add_representer(str, _represent_str)


# --------------------------------------------------------------------------- reading
def load_scenario_file(path: str | Path,
                       monitored: dict[int, tuple[str, Formula]] | None = None) -> dict[str, Any]:
    """Read and validate the scenario file at ``path``: the keyword arguments of
    :class:`~stldecomp.scenario.Scenario` (which :func:`stldecomp.load_scenario` builds).

    ``monitored``: see :func:`parse_scenario`.

    Raises
    ------
    ScenarioError
        For a missing or unreadable file, a YAML syntax error, or any schema violation; the
        message names the file, the place in it and what was expected.
    """
    from .files import gc_paused, read_text

    file = str(path)
    text = read_text(path)  # regular files only, bounded size
    with gc_paused():
        return _load_text(text, file, Path(path).stem, monitored)


def _load_text(text: str, file: str, default_name: str,
               monitored: dict[int, tuple[str, Formula]] | None) -> dict[str, Any]:
    try:
        data = _load_events(text)
    except _NotPlain:
        data = _load_yaml(text, file)
    return parse_scenario(data, file=file, default_name=default_name, monitored=monitored)


def _load_yaml(text: str, file: str) -> Any:
    try:
        return yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = exc.problem or exc.context or "syntax error"
        if "maximum nesting depth" in problem:
            # libyaml's own limit (newer PyYAML builds), far beyond ours: one message either way
            problem = f"nested deeper than {MAX_DEPTH} levels"
        raise ScenarioError(f"invalid YAML: {problem}", where, file) from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"invalid YAML: {exc}", file=file) from None


#: The tags :func:`_load_events` constructs (plain and quoted scalars resolve to them).
_EVENT_TAGS: frozenset[str] = frozenset(
    f"tag:yaml.org,2002:{t}" for t in ("null", "bool", "int", "float", "str"))
_SEQ_TAG, _MAP_TAG = "tag:yaml.org,2002:seq", "tag:yaml.org,2002:map"
_UNSET = object()


def _load_events(text: str) -> Any:
    """What ``yaml.load(text, Loader=_Loader)`` returns, built in one pass from the parser's
    events, for a document of scalars, lists and mappings only.

    The composer's node tree and the constructor's second walk over it cost about twice the
    parsing of a large file; here each collection is built as its events arrive and each
    distinct scalar is resolved and constructed once, by the loader's own resolver and
    constructors (so numbers, booleans, nulls and strings read exactly as there). Anything
    else raises :class:`_NotPlain` and is read by ``yaml.load`` itself, which reports the
    faults: an alias or anchor, an explicit tag, another tag (a timestamp, a merge key), a
    node deeper than :data:`MAX_DEPTH`, a duplicate or unhashable key, more than one document,
    and any error.
    """
    loader = _Loader(text)
    try:
        return _build_from_events(loader)
    except _NotPlain:
        raise
    except Exception:  # noqa: BLE001 - yaml.load reads it again and reports the fault
        raise _NotPlain from None
    finally:
        loader.dispose()


class _Mapping:
    """A mapping being built from events: its items so far and the key awaiting its value."""

    __slots__ = ("items", "key")

    def __init__(self) -> None:
        self.items: dict[Any, Any] = {}
        self.key: Any = _UNSET


def _build_from_events(loader: Any) -> Any:
    get = loader.get_event
    if type(get()) is not yaml.StreamStartEvent:
        raise _NotPlain
    event = get()
    if type(event) is yaml.StreamEndEvent:
        return None  # an empty stream, as yaml.load reads it
    if type(event) is not yaml.DocumentStartEvent:
        raise _NotPlain
    scalars: dict[tuple[str, Any], Any] = {}
    stack: list[list[Any] | _Mapping] = []  # the open collections
    while True:
        event = get()
        kind = type(event)
        if kind is yaml.SequenceEndEvent:
            value: Any = stack.pop()
        elif kind is yaml.MappingEndEvent:
            done = stack.pop()
            value = done.items if isinstance(done, _Mapping) else done
        elif kind is yaml.ScalarEvent or kind is yaml.SequenceStartEvent or kind is yaml.MappingStartEvent:
            # a node: at depth len(stack) + 1, as the composer counts it
            if len(stack) >= MAX_DEPTH or event.anchor is not None:
                raise _NotPlain
            if event.tag is not None and event.tag != "!":
                raise _NotPlain
            if kind is yaml.ScalarEvent:
                key = (event.value, event.implicit)
                value = scalars.get(key, _UNSET)
                if value is _UNSET:
                    tag = loader.resolve(yaml.ScalarNode, event.value, event.implicit)
                    if tag not in _EVENT_TAGS:
                        raise _NotPlain
                    node = yaml.ScalarNode(tag, event.value, event.start_mark, event.end_mark,
                                           event.style)
                    value = scalars[key] = loader.yaml_constructors[tag](loader, node)
            else:
                sequence = kind is yaml.SequenceStartEvent
                node_kind = yaml.SequenceNode if sequence else yaml.MappingNode
                if loader.resolve(node_kind, None, event.implicit) != (_SEQ_TAG if sequence else _MAP_TAG):
                    raise _NotPlain
                stack.append([] if sequence else _Mapping())
                continue
        else:
            raise _NotPlain  # an alias
        if not stack:
            break
        parent = stack[-1]
        if isinstance(parent, list):
            parent.append(value)
        elif parent.key is _UNSET:
            hash(value)  # an unhashable key: TypeError, and yaml.load reports it
            if value in parent.items:
                raise _NotPlain  # a duplicate key, reported by yaml.load
            parent.key = value
        else:
            parent.items[parent.key] = value
            parent.key = _UNSET
    if type(get()) is not yaml.DocumentEndEvent or type(get()) is not yaml.StreamEndEvent:
        raise _NotPlain
    return value


def parse_scenario(data: Any, file: str | None = None, default_name: str = "scenario",
                   monitored: dict[int, tuple[str, Formula]] | None = None) -> dict[str, Any]:
    """Validate plain data (as read from YAML or JSON): the keyword arguments of
    :class:`~stldecomp.scenario.Scenario`, checked as far as the schema goes (the scenario
    checks agents, edges and paths itself).

    ``file`` is only used in error messages; ``default_name`` names a scenario without ``name``.
    A ``spec:`` task outside the fragment of eq. 3 is an error unless ``monitored`` is given:
    then it goes there (position in ``tasks`` -> (id, formula)) instead of into the tasks.
    """
    try:
        if not isinstance(data, Mapping):
            got = "an empty file" if data is None else f"a {_yaml_kind(data)}"
            raise ScenarioError(f"expected a mapping at the top level, got {got}")
        top = dict(data)
        plain = _read_plain(top)
        if plain is not None:
            return _build(plain, default_name, None, monitored)
        from .schema_models import validate

        spec, comm_spec = validate(top, data)
        return _build(spec, default_name, comm_spec, monitored)
    except ScenarioError as exc:
        raise (exc.in_file(file) if file else exc) from None


# ------------------------------------------------------------------------- the plain form
class _Fields:
    """The checked fields of one mapping of the plain form, read as :func:`_build` reads the
    models' specs: by attribute, an absent key reading None like an optional field left out."""

    def __init__(self, values: dict[str, Any]) -> None:
        self.__dict__.update(values)

    def __getattr__(self, name: str) -> Any:  # called only for the keys not given
        if name.startswith("__"):
            raise AttributeError(name)
        return None

    def model_dump(self) -> dict[str, Any]:
        return dict(self.__dict__)


class _NotPlain(Exception):
    """The document is not in the plain form: the models read it (and name any fault)."""


def _given(value: Any) -> Any:
    if value is None:
        raise _NotPlain
    return value


def _list(value: Any, item: Any) -> list[Any]:
    if type(value) is not list:
        raise _NotPlain
    return [item(_given(v)) for v in value]


def _numbers(value: Any) -> list[float]:
    return _list(value, _number)


def _agents(value: Any) -> list[AgentId]:
    return _list(value, _agent_id)


def _matrix(value: Any) -> list[list[float]]:
    return _list(value, _numbers)


#: The plain form of a scenario file: the scalar keys of the top level and the keys of a task
#: (besides one predicate), each with its check. It is what ``generate`` and ``decompose``
#: write and the examples use; :func:`_read_plain` reads it without the pydantic models
#: (whose import and construction cost more than the rest of ``stldecomp check``). Every key
#: here is a field of the models with the same check (tests/test_schema.py); anything else
#: (agents as mappings, ``dynamics``, ``communication`` as a mapping, ``spec`` tasks, a null,
#: an unknown key, a refused value) is read by the models.
PLAIN_TOP: dict[str, Any] = {"name": _text, "dim": _integer, "max_distance": _number,
                             "max_speed": _number, "safety_radius": _number,
                             "sensing_radius": _number, "decomposition": _mapping}
PLAIN_TASK: dict[str, Any] = {"id": _text, "parent": _text, "agent": _agent_id, "edge": _agents,
                              "path": _agents, "always": _numbers, "eventually": _numbers,
                              "at": _number}
#: The checks of a predicate's file fields by their type (``Predicate.FILE_FIELDS``).
_PLAIN_FIELD: dict[str, Any] = {"number": _number, "vector": _numbers, "matrix": _matrix}


def _read_plain(top: dict[Any, Any]) -> _Fields | None:
    """The document as :func:`_build` reads it when it is in the plain form, else None."""
    try:
        return _plain_scenario(top)
    except (_NotPlain, _Refused):
        return None


def _plain_scenario(top: dict[Any, Any]) -> _Fields:
    if "dim" not in top or "agents" not in top:
        raise _NotPlain
    values: dict[str, Any] = {}
    for key, value in top.items():
        if key in PLAIN_TOP:
            values[key] = PLAIN_TOP[key](_given(value))
        elif key not in ("agents", "communication", "tasks"):
            raise _NotPlain
    agents = _given(top["agents"])
    if type(agents) is not dict:
        raise _NotPlain
    values["agents"] = {_agent_id(a): _numbers(p) for a, p in agents.items()}
    values["communication"] = _list(top.get("communication", []), _agents)
    values["tasks"] = _list(top.get("tasks", []), _plain_task)
    return _Fields(values)


def _plain_task(task: Any) -> _Fields:
    if type(task) is not dict:
        raise _NotPlain
    values: dict[str, Any] = {}
    for key, value in task.items():
        if key in PLAIN_TASK:
            values[key] = PLAIN_TASK[key](_given(value))
        elif key in PREDICATE_KINDS:
            fields = PREDICATE_KINDS[key].FILE_FIELDS
            if type(value) is not dict or value.keys() != fields.keys():
                raise _NotPlain
            values[key] = _Fields({name: _PLAIN_FIELD[kind](_given(value[name]))
                                   for name, kind in fields.items()})
        else:
            raise _NotPlain
    return _Fields(values)


def _yaml_kind(value: Any) -> str:
    if isinstance(value, list):
        return "list"
    if isinstance(value, str):
        return "string"
    return "scalar"


def _pairs(pairs: list[list[AgentId]], where: str) -> tuple[tuple[AgentId, AgentId], ...]:
    for k, edge in enumerate(pairs):
        if len(edge) != 2:
            raise ScenarioError(f"expected a pair [i, j] of agent ids, got {list(edge)}", f"{where}[{k}]")
    return tuple((e[0], e[1]) for e in pairs)


def _build_communication(spec: CommunicationSpec) -> Communication:
    if spec.edges is None and spec.range is None:
        raise ScenarioError("expected at least one of 'edges' and 'range'", "communication")
    if spec.range is not None and spec.range <= 0:
        raise ScenarioError(f"expected a number > 0, got {spec.range!r}", "communication.range")
    if spec.edges is not None and not spec.edges:
        raise ScenarioError("expected at least one pair (leave 'edges' out to let every pair "
                            "within range talk)", "communication.edges")
    events = []
    for k, ev in enumerate(spec.events):
        where = f"communication.events[{k}]"
        if not ev.drop and not ev.add:
            raise ScenarioError("expected 'drop' or 'add' (a list of pairs [i, j])", where)
        events.append(LinkEvent(ev.at, _pairs(ev.drop, f"{where}.drop"), _pairs(ev.add, f"{where}.add")))
    if any(b.at < a.at for a, b in itertools.pairwise(events)):
        raise ScenarioError("expected events in the order of their times", "communication.events")
    edges = _pairs(spec.edges, "communication.edges") if spec.edges is not None else None
    return Communication(edges=edges, range=spec.range, events=tuple(events),
                         off=_pairs(spec.off, "communication.off"))


def _build(spec: ScenarioSpec | _Fields, default_name: str, comm: CommunicationSpec | None = None,
           monitored: dict[int, tuple[str, Formula]] | None = None) -> dict[str, Any]:
    for key in ("max_distance", "max_speed", "safety_radius", "sensing_radius"):
        value = getattr(spec, key)
        if value is not None and value <= 0:
            raise ScenarioError(f"expected a number > 0, got {value!r}", key)
    if spec.dim < 1:
        raise ScenarioError(f"expected an integer >= 1, got {spec.dim}", "dim")
    for k, edge in enumerate(spec.communication):
        if len(edge) != 2:
            raise ScenarioError(
                f"expected a pair [i, j] of agent ids, got {quote(list(edge))}", f"communication[{k}]"
            )
    prebuilt = _prebuilt_predicates(spec.tasks)
    tasks: list[Task] = []
    for k, task_spec in enumerate(spec.tasks):
        built = _build_task(task_spec, k, spec.dim, prebuilt.get(k), monitored is not None)
        if isinstance(built, Task):
            tasks.append(built)
            continue
        assert monitored is not None
        from .stl import formula_agents

        where = f"tasks[{k}] (id {_short(task_spec.id)})" if task_spec.id else f"tasks[{k}]"
        for agent in formula_agents(built):
            if agent not in spec.agents:
                raise ScenarioError(f"unknown agent {agent!r}", f"{where}.spec")
        monitored[k] = (task_spec.id or f"tasks[{k}]", built)
    network = _build_communication(comm) if comm is not None else None
    positions, velocities, headings, models = {}, {}, {}, {}
    for agent, entry in spec.agents.items():
        if isinstance(entry, list):
            positions[agent] = tuple(entry)
        else:  # an AgentSpec
            positions[agent] = tuple(entry.position)
            if entry.velocity is not None:
                velocities[agent] = tuple(entry.velocity)
            if entry.heading is not None:
                headings[agent] = entry.heading
            if entry.dynamics is not None:
                models[agent] = _dynamics_spec(entry.dynamics)
    return {
        "name": spec.name if spec.name is not None else default_name,
        "dim": spec.dim,
        "agents": positions,
        "dynamics": _dynamics_spec(spec.dynamics) if spec.dynamics is not None else None,
        "agent_dynamics": models,
        "initial_velocities": velocities,
        "initial_headings": headings,
        "safety_radius": spec.safety_radius,
        "sensing_radius": spec.sensing_radius,
        "communication": network if network is not None else tuple((e[0], e[1]) for e in spec.communication),
        "tasks": tuple(tasks),
        "max_distance": spec.max_distance,
        "max_speed": spec.max_speed,
        "decomposition": spec.decomposition,
    }


def _dynamics_spec(spec: DynamicsModelSpec) -> dict[str, Any]:
    """``{model, parameters...}`` with the keys given (Scenario makes a DynamicsSpec of it)."""
    return {k: v for k, v in spec.model_dump().items() if v is not None}


def _prebuilt_predicates(specs: list[_TaskFields] | list[_Fields]) -> dict[int, Predicate]:
    """The tasks' predicates of kinds that build many at once cheaper than one by one
    (``Predicate.build_many``: the polytopes, with one Chebyshev LP for all).

    Left out when any of a kind is invalid: the tasks are then built one by one, which reports
    the first invalid one with its place in the file. Used only after a task's own checks.
    """
    out: dict[int, Predicate] = {}
    for key, kind in PREDICATE_KINDS.items():
        given = [(k, getattr(t, key)) for k, t in enumerate(specs) if getattr(t, key) is not None]
        if not given:
            continue
        built = kind.build_many([spec.model_dump() for _, spec in given])
        if built is not None:
            out.update({k: pred for (k, _), pred in zip(given, built, strict=True)})
    return out


#: The keys a ``spec:`` task may have besides ``spec`` (the formula gives the rest).
SPEC_KEYS: tuple[str, ...] = ("id", "parent", "path", "at")


def _build_spec_task(spec: _TaskFields | _Fields, where: str, dim: int, monitor: bool) -> Task | Formula:
    """A ``spec:`` task: the formula, as a Task when it is in the fragment of eq. 3."""
    from .schema_models import TaskSpec
    from .stl import FragmentError, as_task
    from .stl_text import FormulaSyntaxError, parse

    extra = [k for k in TaskSpec.model_fields if k not in SPEC_KEYS and k != "spec"
             and getattr(spec, k) is not None]
    if extra:
        raise ScenarioError(
            f"a task written as 'spec' takes its agents, operator and predicate from the "
            f"formula; leave out {', '.join(repr(k) for k in extra)}", where)
    assert spec.spec is not None
    try:
        formula = parse(spec.spec, dim)
    except FormulaSyntaxError as exc:
        raise exc.at(f"{where}.spec") from None
    try:
        task = as_task(formula, spec.id or "", spec.at)
    except FragmentError as exc:
        if monitor and spec.at is None and spec.path is None and spec.parent is None:
            return formula
        raise ScenarioError(
            f"outside the decomposable fragment (eq. 3, Def. 1): {exc}; a task like this can "
            "be monitored (stldecomp monitor) but not decomposed or controlled", f"{where}.spec"
        ) from None
    except ValueError as exc:
        raise ScenarioError(str(exc), f"{where}.at") from None
    if spec.path is not None and task.edge is None:
        raise ScenarioError("only collaborative tasks (on e[i,j]) have a path", f"{where}.path")
    return Task(task.operator, task.predicate, agent=task.agent, edge=task.edge, id=task.id,
                parent=spec.parent, path=tuple(spec.path) if spec.path is not None else None)


def _build_task(spec: _TaskFields | _Fields, position: int, dim: int, prebuilt: Predicate | None = None,
                monitor: bool = False) -> Task | Formula:
    where = f"tasks[{position}] (id {_short(spec.id)})" if spec.id else f"tasks[{position}]"
    if spec.spec is not None:
        return _build_spec_task(spec, where, dim, monitor)

    if (spec.agent is None) == (spec.edge is None):
        got = "both" if spec.agent is not None else "neither"
        raise ScenarioError(
            f"expected exactly one of 'agent' (independent task) and 'edge' "
            f"(collaborative task), got {got}",
            where,
        )
    edge: tuple[AgentId, AgentId] | None = None
    if spec.edge is not None:
        if len(spec.edge) != 2:
            raise ScenarioError(
                f"expected a pair [i, j] of agent ids, got {quote(list(spec.edge))}", f"{where}.edge"
            )
        if spec.edge[0] == spec.edge[1]:
            raise ScenarioError(
                f"edge [{spec.edge[0]}, {spec.edge[1]}] joins an agent to itself; "
                f"write 'agent: {spec.edge[0]}' for an independent task",
                f"{where}.edge",
            )
        edge = (spec.edge[0], spec.edge[1])
    if spec.path is not None and edge is None:
        raise ScenarioError("only collaborative tasks (with 'edge') have a path", f"{where}.path")

    operator = _build_operator(spec, where)
    predicate = _build_predicate(spec, where, dim, prebuilt)
    return Task(
        operator=operator,
        predicate=predicate,
        agent=spec.agent,
        edge=edge,
        id=spec.id or "",
        parent=spec.parent,
        path=tuple(spec.path) if spec.path is not None else None,
    )


def _build_operator(spec: _TaskFields | _Fields, where: str) -> TemporalOperator:
    given = [k for k in OPERATOR_KEYS if getattr(spec, k) is not None]
    if len(given) != 1:
        got = "both" if given else "neither"
        raise ScenarioError(
            f"expected exactly one of 'always: [a, b]' and 'eventually: [a, b]' (or a 'spec' "
            f"formula), got {got}", where
        )
    key = given[0]
    interval = getattr(spec, key)
    field_where = f"{where}.{key}"
    if len(interval) != 2:
        raise ScenarioError(
            f"expected an interval [a, b] of 2 numbers, got {len(interval)}", field_where
        )
    a, b = interval
    if a < 0 or b < 0:
        raise ScenarioError(f"expected times >= 0, got [{a!r}, {b!r}]", field_where)
    if a > b:
        raise ScenarioError(f"expected a <= b in [a, b], got [{a!r}, {b!r}]", field_where)
    if key == "always":
        if spec.at is not None:
            raise ScenarioError(
                "'at' is only allowed with 'eventually' (the instant to aim for)", f"{where}.at"
            )
        return Always(a, b)
    if spec.at is not None and not a <= spec.at <= b:
        raise ScenarioError(
            f"expected an instant in [{a!r}, {b!r}] (the 'eventually' interval), got {spec.at!r}",
            f"{where}.at",
        )
    return Eventually(a, b, spec.at)


def _build_predicate(spec: _TaskFields | _Fields, where: str, dim: int, prebuilt: Predicate | None = None) -> Predicate:
    given = [k for k in PREDICATE_KEYS if getattr(spec, k) is not None]
    if len(given) != 1:
        got = ", ".join(given) if given else "none"
        names = ", ".join(f"'{k}'" for k in PREDICATE_KEYS[:-1]) + f" or '{PREDICATE_KEYS[-1]}'"
        raise ScenarioError(f"expected exactly one predicate ({names}), got {got}", where)
    key = given[0]
    return PREDICATE_KINDS[key].from_file(getattr(spec, key).model_dump(), f"{where}.{key}", dim, prebuilt)


# --------------------------------------------------------------------------- writing
def task_to_dict(task: Task) -> dict[str, Any]:
    """One task as plain data in the file schema (keys in the documented order)."""
    out: dict[str, Any] = {}
    if task.id:
        out["id"] = task.id
    if task.parent is not None:
        out["parent"] = task.parent
    if task.edge is not None:
        out["edge"] = [_agent_out(a) for a in task.edge]
    else:
        out["agent"] = _agent_out(task.agent)
    if task.path is not None:
        out["path"] = [_agent_out(a) for a in task.path]
    op = task.operator
    if isinstance(op, Eventually):
        out["eventually"] = [op.a, op.b]
        if op.at is not None:
            out["at"] = op.at
    else:
        out["always"] = [op.a, op.b]
    out[task.predicate.kind] = _predicate_to_dict(task.predicate)
    return out


def _predicate_to_dict(pred: Predicate) -> dict[str, Any]:
    return pred.to_file()


def _agent_to_dict(scenario: Scenario, agent: AgentId) -> Any:
    """An agent's entry: its position, or a mapping when it has a velocity, heading or model."""
    position = list(scenario.agents[agent])
    extra: dict[str, Any] = {}
    if agent in scenario.initial_velocities:
        extra["velocity"] = list(scenario.initial_velocities[agent])
    if agent in scenario.initial_headings:
        extra["heading"] = scenario.initial_headings[agent]
    if agent in scenario.agent_dynamics:
        extra["dynamics"] = scenario.agent_dynamics[agent].to_dict()
    return {"position": position, **extra} if extra else position


def _agent_out(agent: Any) -> AgentId:
    if hasattr(agent, "item") and not isinstance(agent, (int, str)):
        agent = agent.item()  # numpy integer
    return agent  # type: ignore[no-any-return]


def _plain(value: Any) -> Any:
    """Free-form data (the ``decomposition`` section) as YAML-safe plain data, unchanged."""
    if isinstance(value, Mapping):
        return {_plain(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return _plain(value.tolist())  # numpy array or scalar
    return value


def communication_to_dict(model: Communication) -> dict[str, Any]:
    """The mapping form of ``communication``: ``edges``, ``range``, ``events``."""
    out: dict[str, Any] = {}
    if model.edges is not None:
        out["edges"] = [[_agent_out(i), _agent_out(j)] for i, j in model.edges]
    if model.range is not None:
        out["range"] = model.range
    if model.off:
        out["off"] = [[_agent_out(i), _agent_out(j)] for i, j in model.off]
    if model.events:
        events = []
        for ev in model.events:
            item: dict[str, Any] = {"at": ev.at}
            if ev.drop:
                item["drop"] = [[_agent_out(i), _agent_out(j)] for i, j in ev.drop]
            if ev.add:
                item["add"] = [[_agent_out(i), _agent_out(j)] for i, j in ev.add]
            events.append(item)
        out["events"] = events
    return out


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The scenario as plain data in the file schema (see ``docs/scenario.md``)."""
    out: dict[str, Any] = {"name": scenario.name, "dim": scenario.dim}
    if scenario.max_distance is not None:
        out["max_distance"] = scenario.max_distance
    if scenario.max_speed is not None:
        out["max_speed"] = scenario.max_speed
    for key in ("safety_radius", "sensing_radius"):
        if getattr(scenario, key) is not None:
            out[key] = getattr(scenario, key)
    if scenario.dynamics is not None:
        out["dynamics"] = scenario.dynamics.to_dict()
    out["agents"] = {_agent_out(a): _agent_to_dict(scenario, a) for a in scenario.agents}
    out["communication"] = (communication_to_dict(scenario.network) if scenario.network is not None
                            else [[_agent_out(i), _agent_out(j)] for i, j in scenario.communication])
    out["tasks"] = [task_to_dict(t) for t in scenario.tasks]
    if scenario.decomposition is not None:
        out["decomposition"] = _plain(scenario.decomposition)
    return out


#: Lists of at most this many scalars, and predicates with at most this many numbers, are
#: written on one line.
_FLOW_LIMIT = 8


def _styled(value: Any) -> Any:
    """Mark short lists of scalars (and small predicates) for flow style; what is marked
    already (:class:`_Flow`, :class:`_FlowMap`) stays as it is."""
    if type(value) in (_Flow, _FlowMap):
        return value
    if isinstance(value, dict):
        return {k: _styled(v) for k, v in value.items()}
    if isinstance(value, list):
        items = [_styled(v) for v in value]
        if len(items) <= _FLOW_LIMIT and all(not isinstance(v, (list, dict)) for v in items):
            return _Flow(items)
        return items
    return value


def _count_numbers(value: Any) -> int:
    if isinstance(value, dict):
        return sum(_count_numbers(v) for v in value.values())
    if isinstance(value, list):
        return sum(_count_numbers(v) for v in value)
    return 1


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text in the file schema."""
    # Marked here where the rule of _styled does not say it; styled by that rule as written.
    data = scenario_to_dict(scenario)
    # Communication edges are pairs: one flow pair per line reads best even for many edges.
    comm = data["communication"]
    if isinstance(comm, dict):
        data["communication"] = {**comm}
        if "edges" in comm:
            data["communication"]["edges"] = [_Flow(e) for e in comm["edges"]]
        if "events" in comm:
            data["communication"]["events"] = [
                _FlowMap({k: ([_Flow(p) for p in v] if isinstance(v, list) else v) for k, v in ev.items()})
                for ev in comm["events"]]
    else:
        data["communication"] = [_Flow(e) for e in comm]
    if "dynamics" in data:
        data["dynamics"] = _FlowMap(data["dynamics"])
    for agent, entry in data["agents"].items():
        if isinstance(entry, dict):  # {position: [..], heading: .., dynamics: {..}} on one line
            data["agents"][agent] = _FlowMap({
                k: _Flow(v) if isinstance(v, list) else _FlowMap(v) if isinstance(v, dict) else v
                for k, v in entry.items()})
    for task in data["tasks"]:
        for key in PREDICATE_KEYS:
            pred = task.get(key)
            if pred is not None and _count_numbers(pred) <= _FLOW_LIMIT:
                task[key] = _FlowMap(
                    {k: _Flow(_styled(v)) if isinstance(v, list) else v for k, v in pred.items()}
                )
    try:
        return _dump_events(data, styled=True)
    except _NotPlain:
        return _dump_yaml(_styled(data))


#: How :func:`dump_scenario` writes YAML (``yaml.dump``'s keyword arguments).
_DUMP_OPTIONS: dict[str, Any] = {"sort_keys": False, "default_flow_style": False,
                                 "allow_unicode": True, "width": 100}


def _dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_Dumper, **_DUMP_OPTIONS)  # type: ignore[no-any-return]


def _dump_events(data: Any, styled: bool = False) -> str:
    """What :func:`_dump_yaml` writes for ``data`` (with ``styled``, for ``_styled(data)``),
    emitted from events made in one walk.

    ``yaml.dump`` first represents the data as a node tree and then walks it again (looking
    for shared nodes to write as aliases) to make the emitter's events; here the events are
    made as the data is walked, each distinct scalar represented once by the dumper's own
    representers and resolver, as the serializer does it. Data that is not plain dicts,
    lists (and their flow-style marks) and scalars, or that holds one list or dict twice
    (``yaml.dump`` would write an alias), raises :class:`_NotPlain`. ``styled`` applies the
    rule of :func:`_styled` (short lists of scalars in flow style) as the walk meets each
    list, without copying the data first.
    """
    import io

    stream = io.StringIO()
    dumper = _Dumper(stream, **_DUMP_OPTIONS)
    try:
        events: list[Any] = [yaml.StreamStartEvent(), yaml.DocumentStartEvent()]
        _data_events(dumper, data, events, {}, set(), styled)
        events += [yaml.DocumentEndEvent(), yaml.StreamEndEvent()]
        for event in events:
            dumper.emit(event)
    finally:
        dumper.dispose()
    return stream.getvalue()


_SCALAR_TYPES = (str, int, float, bool, type(None))
_COLLECTIONS: dict[type, tuple[str, bool]] = {
    dict: (_MAP_TAG, False), _FlowMap: (_MAP_TAG, True), list: (_SEQ_TAG, False), _Flow: (_SEQ_TAG, True)}


def _data_events(dumper: Any, value: Any, out: list[Any], scalars: dict[tuple[type, Any], Any],
                 seen: set[int], styled: bool) -> None:
    kind = type(value)
    if kind in _SCALAR_KINDS:
        out.append(_scalar_event(dumper, value, kind, scalars))
        return
    if kind not in _COLLECTIONS or id(value) in seen:
        raise _NotPlain
    seen.add(id(value))
    tag, flow = _COLLECTIONS[kind]
    if styled and kind is list and len(value) <= _FLOW_LIMIT:
        flow = all(type(v) in _SCALAR_KINDS for v in value)
    # Scalars inside a collection are written here, not by a call per scalar (most of a
    # scenario's nodes are numbers in short lists); a mapping's keys and values alternate.
    if tag == _SEQ_TAG:
        out.append(_SEQ_START[flow])
        nodes, end = value, _SEQ_END
    else:
        out.append(_MAP_START[flow])
        nodes, end = itertools.chain.from_iterable(value.items()), _MAP_END
    append, get = out.append, scalars.get
    for item in nodes:
        k = type(item)
        if k in _SCALAR_KINDS:
            event = get((k, repr(item) if k is float else item))
            append(event if event is not None else _scalar_event(dumper, item, k, scalars))
        else:
            _data_events(dumper, item, out, scalars, seen, styled)
    append(end)


_SCALAR_KINDS = frozenset(_SCALAR_TYPES)
# The events of collections carry no anchor and no position: one of each serves every node
# (the emitter only reads them).
_SEQ_START = {flow: yaml.SequenceStartEvent(None, _SEQ_TAG, True, flow_style=flow) for flow in (False, True)}
_MAP_START = {flow: yaml.MappingStartEvent(None, _MAP_TAG, True, flow_style=flow) for flow in (False, True)}
_SEQ_END, _MAP_END = yaml.SequenceEndEvent(), yaml.MappingEndEvent()


_FLOAT_TAG = "tag:yaml.org,2002:float"


def _float_text(value: float) -> str:
    """How SafeDumper writes a float (``SafeRepresenter.represent_float``): ``.nan``, ``.inf``,
    ``-.inf``, else the shortest repr in lower case with a ``.0`` before a bare exponent
    (``1e-05`` reads back as a string in YAML 1.1, ``1.0e-05`` as a float)."""
    if math.isnan(value):
        return ".nan"
    if value in (math.inf, -math.inf):
        return ".inf" if value > 0 else "-.inf"
    text = repr(value).lower()
    if "." not in text and "e" in text:
        text = text.replace("e", ".0e", 1)
    return text


def _scalar_event(dumper: Any, value: Any, kind: type, scalars: dict[tuple[type, Any], Any]) -> Any:
    """The event of a scalar, represented once per distinct (type, value) by the dumper's own
    representer and resolver (a float keyed by its repr: 0.0 == -0.0, but not in YAML).

    A float, most of a scenario's scalars, is written by :func:`_float_text` without a node:
    its text always resolves to the float tag as a plain scalar (implicit ``(True, False)``),
    which a test checks against the dumper on arbitrary floats.
    """
    key = (kind, repr(value) if kind is float else value)
    event = scalars.get(key)
    if event is None and kind is float:
        event = scalars[key] = yaml.ScalarEvent(None, _FLOAT_TAG, (True, False), _float_text(value))
    if event is None:
        node = dumper.represent_data(value)
        implicit = (node.tag == dumper.resolve(yaml.ScalarNode, node.value, (True, False)),
                    node.tag == dumper.resolve(yaml.ScalarNode, node.value, (False, True)))
        event = scalars[key] = yaml.ScalarEvent(None, node.tag, implicit, node.value, style=node.style)
    return event


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write ``scenario`` as YAML to ``path``; :func:`load_scenario_file` reads it back equal.

    The text goes to a temporary file in the same directory, which then replaces ``path`` in
    one step (:func:`stldecomp.files.atomic_write_text`), so no partial file is ever left at
    ``path``; a symbolic link at ``path`` keeps pointing to the new file.
    """
    from .files import atomic_write_text

    atomic_write_text(path, dump_scenario(scenario))
