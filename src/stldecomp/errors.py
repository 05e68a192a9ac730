"""Exceptions with messages a user can act on; the CLI turns each into one line and an exit code.

Exit codes: 2 for invalid input (:class:`ScenarioError`, :class:`DisconnectedError`), 1 for a
valid scenario that cannot be decomposed (:class:`DecompositionError` and its subclasses).
"""

from __future__ import annotations

__all__ = [
    "StldecompError",
    "ScenarioError",
    "DisconnectedError",
    "DecompositionError",
    "InfeasibleError",
    "UnboundedError",
    "ConflictError",
    "ComputationError",
]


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
