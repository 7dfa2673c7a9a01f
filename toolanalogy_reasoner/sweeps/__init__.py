"""Resumable parallel sweeps of ``(task, tool, mass, seed)`` rollouts.

:func:`run_sweep` runs jobs on an :class:`Executor` (a local process pool by default, or Ray
with the ``distributed`` extra) and commits every result to a :class:`ResultStore`, a SQLite
file in WAL mode keyed by task, tool content hash, mass, seed and code version. Killed at any
moment and rerun, a sweep loses no stored result and runs no stored key again.

Example::

    from toolanalogy_reasoner.sweeps import LocalProcessExecutor, grid, run_sweep

    jobs = grid(["pull"], ["hockey_stick"], masses=[None, 1.5], seeds=range(10))
    result = run_sweep(jobs, "sweeps/pull.sqlite", LocalProcessExecutor(n_workers=2))
    print(result.to_markdown())  # success rate per (task, tool, mass)

Rerunning the same call after a crash, or with more seeds, runs only what is missing.
"""

from toolanalogy_reasoner.sweeps.code_version import default_code_version, task_code_version
from toolanalogy_reasoner.sweeps.executors import (
    EXECUTORS,
    Executor,
    JobOutcome,
    JobSpec,
    LocalProcessExecutor,
    RayExecutor,
    SerialExecutor,
    WorkerContext,
    execute_job,
    executor_for,
)
from toolanalogy_reasoner.sweeps.runner import (
    Job,
    JobFailure,
    SummaryRow,
    SweepResult,
    grid,
    run_sweep,
    summarize,
)
from toolanalogy_reasoner.sweeps.store import (
    ROLLOUT_SCHEMA_VERSION,
    ResultRow,
    ResultStore,
    result_key,
)

__all__ = [
    "EXECUTORS",
    "ROLLOUT_SCHEMA_VERSION",
    "Executor",
    "Job",
    "JobFailure",
    "JobOutcome",
    "JobSpec",
    "LocalProcessExecutor",
    "RayExecutor",
    "ResultRow",
    "ResultStore",
    "SerialExecutor",
    "SummaryRow",
    "SweepResult",
    "WorkerContext",
    "default_code_version",
    "execute_job",
    "executor_for",
    "grid",
    "result_key",
    "run_sweep",
    "summarize",
    "task_code_version",
]
