"""The project's exception hierarchy.

Every error the project raises on purpose derives from :class:`ToolAnalogyError`, so callers
can catch the whole family with one clause. Messages name the problem and the fix.
"""

from __future__ import annotations

__all__ = ["ToolAnalogyError", "ToolError", "UnknownNameError", "SimulationError"]


class ToolAnalogyError(Exception):
    """Base class of every error raised on purpose by ToolAnalogy Gym."""


class ToolError(ToolAnalogyError, ValueError):
    """A tool (mesh, mass, keypoints, parts) cannot be used as given."""


class UnknownNameError(ToolError, KeyError):
    """A name (tool, task, env id, part, feature) is not one of the known ones.

    The message lists the valid names.
    """

    def __init__(self, kind: str, name: str, valid: list[str] | tuple[str, ...]) -> None:
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        super().__init__(f"unknown {kind} {name!r}; valid {kind}s are: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


class SimulationError(ToolAnalogyError, RuntimeError):
    """A scene could not be built or simulated."""
