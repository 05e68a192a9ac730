"""The pydantic models of the scenario file schema, and the first fault of an invalid document.

Structure and types of every mapping of a scenario file (``docs/scenario.md``): strict models
with ``extra="forbid"``, no coercion and no nulls, whose values are checked by the scalar
checks of :mod:`stldecomp.schema`; :func:`validate` turns pydantic's first error into a
:class:`~stldecomp.errors.ScenarioError` naming the place (``tasks[3] (id phi_58).ball.radius``)
and what was expected.

:mod:`stldecomp.schema` imports this module only for a document that is not in its plain
form (:data:`stldecomp.schema.PLAIN_TOP`): importing pydantic and building these models cost
more than the rest of ``stldecomp check`` on the paper example (docs/performance.md).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    PlainValidator,
    Tag,
    ValidationError,
    create_model,
    field_validator,
)
from pydantic_core import PydanticCustomError

from .errors import ScenarioError
from .predicates import PREDICATE_KINDS
from .schema import (
    _agent_id,
    _integer,
    _mapping,
    _number,
    _Refused,
    _short,
    _show,
    _text,
)
from .tasks import AgentId

__all__ = [
    "PREDICATE_SPECS",
    "AgentSpec",
    "CommunicationSpec",
    "DynamicsModelSpec",
    "EventSpec",
    "ScenarioSpec",
    "TaskSpec",
    "validate",
]


def _checked(check: Callable[[Any], Any]) -> PlainValidator:
    """The schema's check of a value as a pydantic validator (its refusal as a custom error)."""
    def validate(value: Any) -> Any:
        try:
            return check(value)
        except _Refused as exc:
            raise PydanticCustomError(exc.kind, exc.template, exc.context) from None

    return PlainValidator(validate)


Number = Annotated[float, _checked(_number)]
Integer = Annotated[int, _checked(_integer)]
Text = Annotated[str, _checked(_text)]
AgentIdField = Annotated[AgentId, _checked(_agent_id)]
FreeMapping = Annotated[dict[Any, Any], _checked(_mapping)]


# --------------------------------------------------------------------------- the schema
class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _not_null(cls, value: Any) -> Any:
        # Optional keys are left out, never written as null: a null is most often a value
        # the user forgot to fill in.
        if value is None:
            raise PydanticCustomError("null", "expected a value, got null (leave the key out instead)")
        return value


#: The file types of a predicate kind's fields (``Predicate.FILE_FIELDS``).
_FIELD_TYPES: dict[str, Any] = {"number": Number, "vector": list[Number], "matrix": list[list[Number]]}

#: One strict model per predicate kind, made from the kind's ``FILE_FIELDS`` (file key -> model).
PREDICATE_SPECS: dict[str, type[_Spec]] = {
    key: create_model(  # type: ignore[call-overload]
        f"{kind.__name__}Spec", __base__=_Spec,
        **{name: (_FIELD_TYPES[t], ...) for name, t in kind.FILE_FIELDS.items()},
    )
    for key, kind in PREDICATE_KINDS.items()
}


class _TaskFields(_Spec):
    """One entry of ``tasks``."""

    id: Text | None = None
    parent: Text | None = None
    agent: AgentIdField | None = None
    edge: list[AgentIdField] | None = None
    path: list[AgentIdField] | None = None
    always: list[Number] | None = None
    eventually: list[Number] | None = None
    at: Number | None = None
    spec: Text | None = None


#: One entry of ``tasks``: the fields above and one optional key per predicate kind.
if TYPE_CHECKING:
    TaskSpec = _TaskFields
else:
    TaskSpec = create_model(
        "TaskSpec", __base__=_TaskFields,
        **{key: (spec | None, None) for key, spec in PREDICATE_SPECS.items()},
    )


class EventSpec(_Spec):
    """One entry of ``communication.events``: ``{at: 12.0, drop: [[1, 4]], add: [[2, 3]]}``."""

    at: Number
    drop: list[list[AgentIdField]] = []
    add: list[list[AgentIdField]] = []


class CommunicationSpec(_Spec):
    """``communication`` as a mapping: ``edges``, ``range`` and ``events`` (docs/communication.md)."""

    edges: list[list[AgentIdField]] | None = None
    range: Number | None = None
    events: list[EventSpec] = []
    off: list[list[AgentIdField]] = []


class DynamicsModelSpec(_Spec):
    """``dynamics: {model, ...}``: an agent model and its parameters
    (:mod:`stldecomp.control.dynamics`; which parameters a model takes is checked there)."""

    model: Text
    max_speed: Number | None = None
    max_acceleration: Number | None = None
    max_turn_rate: Number | None = None
    look_ahead: Number | None = None


class AgentSpec(_Spec):
    """An agent written as a mapping: its position and, where its model needs them, more."""

    position: list[Number]
    velocity: list[Number] | None = None
    heading: Number | None = None
    dynamics: DynamicsModelSpec | None = None


def _agent_kind(value: Any) -> str | None:
    if isinstance(value, list):
        return "list"
    if isinstance(value, Mapping):
        return "mapping"
    return None


#: An agent's entry: its initial position as a list, or an :class:`AgentSpec` mapping.
AgentEntry = Annotated[
    Annotated[list[Number], Tag("list")] | Annotated[AgentSpec, Tag("mapping")],
    Discriminator(
        _agent_kind, custom_error_type="agent_entry",
        custom_error_message="expected a position (a list of numbers) or a mapping with "
                             "'position' (and optionally 'velocity', 'heading', 'dynamics')"),
]


class ScenarioSpec(_Spec):
    """The top level of a scenario file."""

    name: Text | None = None
    dim: Integer
    agents: dict[AgentIdField, AgentEntry]
    communication: list[list[AgentIdField]] = []
    tasks: list[TaskSpec] = []
    max_distance: Number | None = None
    max_speed: Number | None = None
    dynamics: DynamicsModelSpec | None = None
    safety_radius: Number | None = None
    sensing_radius: Number | None = None
    decomposition: FreeMapping | None = None


def _spec_at(loc: tuple[Any, ...]) -> type[_Spec] | None:
    """The model that validates the mapping at ``loc`` (for listing its keys)."""
    if len(loc) == 0:
        return ScenarioSpec
    if loc[0] == "tasks" and len(loc) == 2:
        return TaskSpec
    if loc[0] == "communication" and len(loc) == 1:
        return CommunicationSpec
    if loc[0] == "communication" and len(loc) == 3 and loc[1] == "events":
        return EventSpec
    if loc[0] == "dynamics" and len(loc) == 1:
        return DynamicsModelSpec
    if loc[0] == "agents" and len(loc) == 3 and loc[2] == "mapping":
        return AgentSpec
    if loc[0] == "agents" and len(loc) == 4 and loc[3] == "dynamics":
        return DynamicsModelSpec
    if loc[0] == "tasks" and len(loc) == 3:
        return PREDICATE_SPECS.get(loc[2])
    return None




def _first_error(
    exc: ValidationError, data: Mapping[str, Any], prefix: tuple[Any, ...] = ()
) -> ScenarioError:
    errors: list[dict[str, Any]] = [{**e, "loc": prefix + tuple(e["loc"])} for e in exc.errors(include_url=False)]
    err = errors[0]
    if err["type"] == "missing":
        # A missing key next to an unknown one is most often a typo of it: report the typo.
        parent = tuple(err["loc"])[:-1]
        typos = [e for e in errors if e["type"] == "extra_forbidden" and tuple(e["loc"])[:-1] == parent]
        err = typos[0] if typos else err
    loc = tuple(err["loc"])
    kind = err["type"]
    value = err.get("input")
    if kind == "extra_forbidden":
        spec = _spec_at(loc[:-1])
        expected = f"; expected one of: {', '.join(spec.model_fields)}" if spec else ""
        message, loc = f"unknown key {_show(loc[-1])}{expected}", loc[:-1]
    elif kind == "missing":
        message, loc = f"missing required key {_show(loc[-1])}", loc[:-1]
    elif kind in ("model_type", "dict_type"):
        message = f"expected a mapping, got {_show(value)}"
    elif kind == "list_type":
        message = f"expected a list, got {_show(value)}"
    elif kind == "string_type":
        message = f"expected a string, got {_show(value)}"
    else:
        message = err["msg"]
    if loc and loc[-1] == "[key]":
        message, loc = f"invalid key: {message}", loc[:-2]
    if len(errors) > 1:
        more = len(errors) - 1
        message += f" (and {more} more error{'s' if more > 1 else ''})"
    return ScenarioError(message, _where(loc, data))


def _where(loc: tuple[Any, ...], data: Mapping[str, Any]) -> str:
    """``('tasks', 3, 'ball', 'radius')`` -> ``tasks[3] (id phi_58).ball.radius``."""
    text = ""
    for k, part in enumerate(loc):
        if k == 2 and loc[0] == "agents" and part in ("list", "mapping"):
            continue  # the tag of the agent entry's form, not a place in the file
        if isinstance(part, int) and not (k == 1 and loc[0] == "agents"):
            text += f"[{part}]"
            if k == 1 and loc[0] == "tasks":
                text += _id_note(data, part)
        else:
            text += f".{part}" if text else str(part)
    return text


def _id_note(data: Mapping[str, Any], position: int) -> str:
    tasks = data.get("tasks")
    if isinstance(tasks, list) and 0 <= position < len(tasks) and isinstance(tasks[position], dict):
        task_id = tasks[position].get("id")
        if isinstance(task_id, str) and task_id:
            return f" (id {_short(task_id)})"
    return ""



def validate(top: dict[Any, Any], data: Mapping[str, Any]) -> tuple[ScenarioSpec, CommunicationSpec | None]:
    """The top level of a document (``data``, as a dict ``top``) validated by the models, and
    its ``communication`` mapping (validated on its own, so that messages name its keys).

    Raises :class:`~stldecomp.errors.ScenarioError` for the first fault.
    """
    comm = top.get("communication")
    comm_spec = None
    if isinstance(comm, Mapping):
        for key in comm:
            if not isinstance(key, str):
                raise ScenarioError(f"unknown key {_show(key)}; expected a list of edges or a "
                                    f"mapping of: {', '.join(CommunicationSpec.model_fields)}",
                                    "communication")
        try:
            comm_spec = CommunicationSpec.model_validate(dict(comm))
        except ValidationError as exc:
            raise _first_error(exc, data, ("communication",)) from None
        top = {**top, "communication": []}
    try:
        spec = ScenarioSpec.model_validate(top)
    except ValidationError as exc:
        raise _first_error(exc, data) from None
    return spec, comm_spec
