"""Exceptions with messages a user can act on; the CLI turns each into one line and an exit code.

Exit codes: 2 for invalid input (:class:`ScenarioError`, :class:`DisconnectedError`), 1 for a
valid scenario that cannot be decomposed (:class:`DecompositionError` and its subclasses).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

__all__ = [
    "QUOTE_LIMIT",
    "ComputationError",
    "ConflictError",
    "DecompositionError",
    "DisconnectedError",
    "InfeasibleError",
    "ScenarioError",
    "StldecompError",
    "UnboundedError",
    "quote",
    "real_number",
    "unknown_agent",
]


#: Characters of a value an error message quotes at most (then "..."): an error about a huge
#: (or alias-expanded) value stays one short line and costs no more than the prefix.
QUOTE_LIMIT: int = 60


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """A short rendering of ``value`` for an error message: at most about ``limit`` characters.

    Lists and mappings are rendered item by item until the budget is spent, so the cost is
    bounded by ``limit`` whatever the size of the value (``str`` of the whole value is never
    computed); huge integers are described by their number of digits.

    >>> quote(list(range(10**6)), 20)
    '[0, 1, 2, 3, 4, 5, 6...'
    >>> quote("x" * 100, 10)
    "'xxxxxxxxxx...'"
    """
    out: list[str] = []
    budget = [limit]

    class _Full(Exception):
        pass

    def emit(text: str) -> None:
        if budget[0] <= 0:
            raise _Full
        out.append(text)
        budget[0] -= len(text)

    def render(v: Any) -> None:
        if isinstance(v, bool) or v is None or isinstance(v, float):
            emit(repr(v))
        elif isinstance(v, int):
            digits = int(v.bit_length() * math.log10(2)) + 1
            emit(repr(v) if digits <= 40 else f"<an integer of about {digits} digits>")
        elif isinstance(v, str):
            room = max(budget[0], 1)
            text = repr(v[:room])
            emit(text if len(v) <= room else text[:-1] + "..." + text[-1])
        elif isinstance(v, (list, tuple)):
            emit("[")
            for k, item in enumerate(v):
                if k:
                    emit(", ")
                render(item)
            emit("]")
        elif isinstance(v, dict):
            emit("{")
            for k, (key, item) in enumerate(v.items()):
                if k:
                    emit(", ")
                render(key)
                emit(": ")
                render(item)
            emit("}")
        else:
            emit(f"<{type(v).__name__}>")

    try:
        render(value)
    except _Full:
        out.append("...")
    except RecursionError:  # a self-referencing list
        out.append("...")
    return "".join(out)


def real_number(value: Any, where: str) -> float:
    """``value`` as a float, if it is a real number (not a bool); else a :class:`ScenarioError`
    at ``where`` (for values given in code: a file's are checked by the schema)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ScenarioError(f"expected a number, got {quote(value)}", where)
    return float(value)


def unknown_agent(agent: Any, known: Any) -> str:
    """The message for an agent id that is not in ``known``, with a hint when the same id of
    the other type is (``1`` and ``'1'`` are different agents, docs/scenario.md)."""
    text = f"unknown agent {quote(agent)}"
    other: Any = None
    if isinstance(agent, int) and not isinstance(agent, bool):
        other = str(agent)
    elif isinstance(agent, str) and agent.strip().lstrip("+-").isdigit() and len(agent) <= 20:
        other = int(agent)
    if other is not None and other in known:
        text += f" (there is an agent {quote(other)}: a number and a string are different ids)"
    return text


class StldecompError(Exception):
    """Base class of every error stldecomp raises on purpose."""

    exit_code: int = 1


class ScenarioError(StldecompError, ValueError):
    """An invalid scenario: names the file (when known), the place in it and what is wrong.

    ``where`` is a location such as ``tasks[2] (id phi_58).ball.radius``.
    """

    exit_code = 2

    def __init__(self, message: str, where: str = "", file: str | None = None) -> None:
        self.message = message
        self.where = where
        self.file = file
        super().__init__(self._text())

    def _text(self) -> str:
        parts = [p for p in (self.file, self.where) if p]
        prefix = ": ".join(parts)
        return f"{prefix}: {self.message}" if prefix else self.message

    def in_file(self, file: str) -> ScenarioError:
        """The same error, naming ``file``."""
        return ScenarioError(self.message, self.where, file)


class DisconnectedError(ScenarioError):
    """A collaborative task joins two agents that no path of G_c connects."""


class DecompositionError(StldecompError):
    """The convex program of eq. 12 could not produce a verified decomposition."""

    exit_code = 1

    def __init__(self, message: str, tasks: tuple[str, ...] = ()) -> None:
        self.tasks = tasks
        super().__init__(message)


class InfeasibleError(DecompositionError):
    """The program is infeasible; ``tasks`` names the tasks that force it."""


class UnboundedError(DecompositionError):
    """A task to decompose has an unbounded set and nothing bounds its sub-task boxes."""


class ConflictError(DecompositionError):
    """The original task ψ already contains a conflicting conjunction (Sec. V)."""


class ComputationError(StldecompError):
    """An internal convex program (a set intersection, a closure test, a largest inner box, a
    set depth) did not solve: ``tasks`` names the tasks it was for, when known.

    Valid input never should cause it; the message says which computation failed and how.
    """

    exit_code = 1

    def __init__(self, message: str, tasks: tuple[str, ...] = ()) -> None:
        self.tasks = tasks
        suffix = f" (tasks {', '.join(tasks)})" if tasks else ""
        super().__init__(message + suffix)

    def for_tasks(self, tasks: tuple[str, ...]) -> ComputationError:
        """The same error, naming ``tasks``."""
        base = str(self).removesuffix(f" (tasks {', '.join(self.tasks)})" if self.tasks else "")
        return ComputationError(base, tasks)
