"""Exceptions raised by the reasoner.

All of them derive from :class:`ReasonerError`, which itself derives from the project-wide
:class:`toolanalogy_envs.errors.ToolAnalogyError`, so one ``except ToolAnalogyError`` catches
every error the project raises on purpose. Messages name the problem and the fix.
"""

from __future__ import annotations

from typing import Any

from toolanalogy_envs.errors import ToolAnalogyError, UnknownNameError

__all__ = [
    "BaselineError",
    "BenchError",
    "ClassificationError",
    "ExecutorError",
    "JobFailedError",
    "MissingDependencyError",
    "PipelineError",
    "ReasonerError",
    "StoreError",
    "SuggestError",
    "SweepError",
    "UnknownTaskError",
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


class SuggestError(ReasonerError, ValueError):
    """A suggester was called wrongly: unknown task, a tool without a part tree, bad options."""


class BaselineError(ReasonerError, ValueError):
    """A baseline was called wrongly (unknown task, duplicate candidate names, bad option),
    or broke its own contract."""


class PipelineError(ReasonerError, ValueError):
    """The pipeline was called wrongly: bad task, model file, options or candidates."""


class BenchError(ReasonerError, ValueError):
    """The benchmark was called wrongly (unknown task or method, bad counts)."""


class ClassificationError(ReasonerError, ValueError):
    """The classifier was set up or called wrongly (features, ranges, model, method)."""


class UnknownTaskError(UnknownNameError, SuggestError, BaselineError, PipelineError, BenchError):
    """A task name or env id that is not in the task table.

    The one error the reasoner raises for an unknown task, wherever it looks a task up
    (:func:`toolanalogy_reasoner.tasks.lookup_task`). It is the envs' :class:`UnknownNameError`
    (``except UnknownNameError`` catches an unknown task from either package) and also each
    stage's own error, so code written against a stage (``except BaselineError``) still
    catches it.

    Args:
        name: The name that was looked up.
        valid: The valid task names and env ids.
        lead: The words before the list of valid names in the message.
    """

    def __init__(self, name: str, valid: tuple[str, ...] | list[str],
                 lead: str = "valid tasks are") -> None:
        super().__init__("task", name, valid)
        self.args = (f"unknown task {name!r}; {lead}: {', '.join(self.valid)}",)
