"""The reasoner's one way to look a task up in the task table.

The table itself lives with the envs (:data:`toolanalogy_envs.registration.TASKS`); this module
only turns the envs' unknown-name error into the reasoner's :class:`UnknownTaskError`, so every
stage reports an unknown task with the same type.
"""

from __future__ import annotations

from toolanalogy_envs.errors import UnknownNameError
from toolanalogy_envs.registration import TASK_NAMES, TASKS, TaskSpec, task_spec
from toolanalogy_reasoner.errors import UnknownTaskError

__all__ = ["TASKS", "TASK_NAMES", "TaskSpec", "lookup_task"]


def lookup_task(task: str, *, lead: str = "valid tasks are") -> TaskSpec:
    """The :class:`TaskSpec` of a task name (``"pull"``) or env id (``"ToolPull-v0"``).

    Args:
        task: The name or id.
        lead: Words before the valid names in the error message (the suggesters and the
            baselines keep the wording their callers have matched on).

    Raises:
        UnknownTaskError: ``task`` is in the table under neither form; the message lists both.
    """
    try:
        return task_spec(task)
    except UnknownNameError as exc:
        raise UnknownTaskError(task, exc.valid, lead) from None
