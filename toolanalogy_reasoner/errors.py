"""Exceptions raised by the reasoner.

All of them derive from :class:`ReasonerError`, which itself derives from the project-wide
:class:`toolanalogy_envs.errors.ToolAnalogyError`, so one ``except ToolAnalogyError`` catches
every error the project raises on purpose. Messages name the problem and the fix.
"""

from __future__ import annotations

from typing import Any

from toolanalogy_envs.errors import ToolAnalogyError

__all__ = [
    "ExecutorError",
    "JobFailedError",
    "MissingDependencyError",
    "ReasonerError",
    "StoreError",
    "SweepError",
]


class ReasonerError(ToolAnalogyError):
    """Base class of every error raised on purpose by ``toolanalogy_reasoner``."""


class MissingDependencyError(ReasonerError, ImportError):
    """An optional dependency is not installed; the message names the ``pip install`` to run."""


class SweepError(ReasonerError, ValueError):
    """A sweep was set up wrongly: a bad job, task, tool, mass or seed."""


class StoreError(ReasonerError, RuntimeError):
    """The result store cannot be opened, read or written."""


class ExecutorError(ReasonerError, RuntimeError):
    """An executor could not run jobs: workers crashed, or a job could not be sent to them."""


class JobFailedError(ReasonerError, RuntimeError):
    """One or more rollouts raised an exception; their results were not stored.

    Attributes:
        failures: The failed jobs, each a :class:`toolanalogy_reasoner.sweeps.JobFailure`.
    """

    def __init__(self, message: str, failures: tuple[Any, ...] = ()) -> None:
        super().__init__(message)
        self.failures = tuple(failures)
