"""``run_sweep``: run many ``(task, tool, mass, seed)`` rollouts, resumably and in parallel.

The runner turns jobs into store keys, skips every key the store already holds, sends the
rest to an executor, and commits each result as it arrives. Kill it at any moment and rerun
it with the same jobs: it loses no stored result and reruns no stored key.

Example::

    from toolanalogy_envs import make_tool
    from toolanalogy_reasoner.sweeps import LocalProcessExecutor, grid, run_sweep

    jobs = grid(["ToolPull-v0"], [make_tool("hockey_stick")], masses=[None, 2.0], seeds=range(10))
    result = run_sweep(jobs, "results/pull.sqlite", LocalProcessExecutor(n_workers=2))
    for row in result.summary():
        print(row.tool_name, row.mass, row.success_rate)
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

import toolanalogy_envs
from toolanalogy_envs import make_tool
from toolanalogy_reasoner.errors import JobFailedError, SweepError
from toolanalogy_reasoner.sweeps.code_version import default_code_version, task_code_version
from toolanalogy_reasoner.sweeps.executors import (
    Executor,
    JobSpec,
    LocalProcessExecutor,
    WorkerContext,
)
from toolanalogy_reasoner.sweeps.store import (
    ResultRow,
    ResultStore,
    canonical_mass,
    result_key,
)
from toolanalogy_reasoner.tasks import lookup_task

__all__ = [
    "Job",
    "JobFailure",
    "SummaryRow",
    "SweepResult",
    "grid",
    "run_sweep",
    "summarize",
]


def _resolve_tool(tool: Any) -> Any:
    if isinstance(tool, str):
        return make_tool(tool)
    missing = [a for a in ("name", "mass", "content_hash") if not hasattr(tool, a)]
    if missing:
        raise SweepError(
            f"a job's tool must be a toolanalogy_envs.Tool (or a tool name), got "
            f"{type(tool).__name__} without {', '.join(missing)}"
        )
    return tool


@dataclass(frozen=True)
class Job:
    """One rollout to run.

    Attributes:
        task: Task or env id given to the rollout function, e.g. ``"ToolPull-v0"``. With the
            default ``toolanalogy_envs.rollout``, task names (``"pull"``) become env ids.
        tool: A ``toolanalogy_envs.Tool``, or a tool name (built with ``make_tool``).
        mass: Mass to simulate [kg]; None means the tool's own mass.
        seed: Rollout seed, an int >= 0.

    Raises:
        SweepError: On an empty task, a seed that is not a non-negative int, a mass that is
            not finite and positive, or something that is not a tool.
    """

    task: str
    tool: Any
    mass: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.task, str) or not self.task:
            raise SweepError(f"a job's task must be a non-empty string, got {self.task!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SweepError(f"a job's seed must be an int >= 0, got {self.seed!r}")
        object.__setattr__(self, "tool", _resolve_tool(self.tool))
        if self.mass is not None:
            canonical_mass(self.mass)  # validates
            object.__setattr__(self, "mass", float(self.mass))

    @property
    def resolved_mass(self) -> float:
        """Mass actually simulated [kg]: ``mass``, or the tool's own mass when None."""
        return float(self.tool.mass if self.mass is None else self.mass)

    def key(self, code_version: str) -> str:
        """The job's store key under ``code_version`` (see :func:`result_key`)."""
        return result_key(
            self.task, self.tool.content_hash, self.resolved_mass, self.seed, code_version
        )

    def describe(self) -> str:
        """Short text naming the job, for messages."""
        return f"{self.task} / {self.tool.name} / {self.resolved_mass!r} kg / seed {self.seed}"


def grid(
    tasks: Iterable[str],
    tools: Iterable[Any],
    *,
    masses: Iterable[float | None] = (None,),
    seeds: Iterable[int] = range(10),
) -> list[Job]:
    """Return the jobs of every combination of task, tool, mass and seed.

    Args:
        tasks: Task or env ids.
        tools: Tools or tool names.
        masses: Masses [kg]; None means each tool's own mass.
        seeds: Seeds.

    Returns:
        Jobs in task-major, then tool, mass and seed order.
    """
    tools = [_resolve_tool(t) for t in tools]
    return [
        Job(task, tool, mass, seed)
        for task, tool, mass, seed in itertools.product(tasks, tools, list(masses), list(seeds))
    ]


@dataclass(frozen=True)
class JobFailure:
    """A job whose rollout raised (or whose worker died); nothing was stored for it.

    Attributes:
        job: The job.
        key: Its store key.
        error: The formatted traceback or crash message.
    """

    job: Job
    key: str
    error: str


@dataclass(frozen=True)
class SummaryRow:
    """Success statistics of one (task, tool, mass) over its seeds.

    Attributes:
        task: Task or env id.
        tool_name: Tool name.
        tool_hash: Tool content hash.
        mass: Mass [kg].
        n: Rollouts.
        n_success: Successful rollouts.
        n_unstable: Rollouts whose simulation went unstable.
    """

    task: str
    tool_name: str
    tool_hash: str
    mass: float
    n: int
    n_success: int
    n_unstable: int

    @property
    def success_rate(self) -> float:
        """Fraction of successful rollouts, in [0, 1]."""
        return self.n_success / self.n


def summarize(rows: Iterable[ResultRow]) -> list[SummaryRow]:
    """Group rows by (task, tool, mass) and count successes, sorted deterministically."""
    groups: dict[tuple[str, str, str, float], list[ResultRow]] = {}
    for row in rows:
        groups.setdefault((row.task, row.tool_name, row.tool_hash, row.mass), []).append(row)
    return [
        SummaryRow(
            task=task,
            tool_name=tool_name,
            tool_hash=tool_hash,
            mass=mass,
            n=len(rs),
            n_success=sum(r.success for r in rs),
            n_unstable=sum(r.unstable for r in rs),
        )
        for (task, tool_name, tool_hash, mass), rs in sorted(groups.items())
    ]


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` returns.

    Attributes:
        rows: One stored row per distinct job, sorted by task, tool, mass and seed (rows from
            earlier runs included).
        n_run: Rollouts run in this call.
        n_skipped: Jobs skipped because the store already had them.
        failures: Jobs whose rollout raised (only when ``on_error="skip"``).
        code_version: The code version the keys were made with (several, joined by ``|``,
            when the sweep spans tasks with different simulator code).
        elapsed: Wall-clock time of this call [s].
    """

    rows: tuple[ResultRow, ...]
    n_run: int
    n_skipped: int
    failures: tuple[JobFailure, ...]
    code_version: str
    elapsed: float

    def summary(self) -> list[SummaryRow]:
        """Success rate per (task, tool, mass), sorted deterministically."""
        return summarize(self.rows)

    def to_markdown(self) -> str:
        """The summary as a Markdown table."""
        lines = [
            "| task | tool | mass [kg] | rollouts | success rate | unstable |",
            "|---|---|---:|---:|---:|---:|",
        ]
        lines += [
            f"| {s.task} | {s.tool_name} | {s.mass:.4g} | {s.n} | {s.success_rate:.2f} | "
            f"{s.n_unstable} |"
            for s in self.summary()
        ]
        return "\n".join(lines)


def _canonical_tasks(jobs: Sequence[Job], rollout_fn: Callable[..., Any]) -> list[Job]:
    """For ``toolanalogy_envs.rollout``, name each task by its env id (``pull`` ->
    ``ToolPull-v0``), so both spellings share keys, and refuse unknown tasks before any worker
    starts. Other rollout functions get their tasks as given."""
    if rollout_fn is not toolanalogy_envs.rollout:
        return list(jobs)
    env_ids = {task: lookup_task(task).env_id for task in {job.task for job in jobs}}
    return [
        job if env_ids[job.task] == job.task else dataclasses.replace(job, task=env_ids[job.task])
        for job in jobs
    ]


def _code_versions(jobs: Sequence[Job], rollout_fn: Callable[..., Any],
                   code_version: str | None) -> dict[str, str]:
    """The code version of each task's keys: ``code_version`` when given; else, for
    ``toolanalogy_envs.rollout``, :func:`task_code_version` of the task (its simulator code);
    else :func:`default_code_version` of the custom ``rollout_fn``."""
    tasks = {job.task for job in jobs}
    if code_version is not None:
        return dict.fromkeys(tasks, code_version)
    if rollout_fn is toolanalogy_envs.rollout:
        return {task: task_code_version(task) for task in tasks}
    return dict.fromkeys(tasks, default_code_version(rollout_fn))


def run_sweep(
    jobs: Sequence[Job],
    store: ResultStore | str | Path,
    executor: Executor | None = None,
    *,
    rollout_fn: Callable[..., Any] | None = None,
    code_version: str | None = None,
    progress: bool = True,
    on_error: str = "raise",
) -> SweepResult:
    """Run every job the store does not hold yet, storing each result as it completes.

    Args:
        jobs: The jobs; duplicates (same key) run once.
        store: A :class:`ResultStore`, or a path to open one at (closed again at the end).
        executor: Where rollouts run; default a :class:`LocalProcessExecutor` over all CPUs
            (created and closed here). A given executor is left open.
        rollout_fn: ``rollout_fn(task, tool, *, seed, mass)`` returning a RolloutResult-like
            object; a module-level function. Default ``toolanalogy_envs.rollout``.
        code_version: Written into every key so results of other code are not reused.
            Default: for ``toolanalogy_envs.rollout``, each task's
            :func:`task_code_version` (a digest of the simulator code the task reaches); for
            another ``rollout_fn``, :func:`default_code_version` of it.
        progress: Show a tqdm progress bar on stderr.
        on_error: ``"raise"``: after all other jobs are done and stored, raise
            :class:`JobFailedError` if any rollout raised. ``"skip"``: report them in
            :attr:`SweepResult.failures`. Failed jobs are never stored, so a rerun retries them.

    Returns:
        The rows of all jobs, sorted, with counts of what ran and what was skipped.

    Raises:
        SweepError: On bad jobs or arguments.
        JobFailedError: If ``on_error="raise"`` and some rollouts raised.
        ExecutorError: If the executor cannot run jobs (e.g. ``rollout_fn`` does not pickle).
    """
    if on_error not in ("raise", "skip"):
        raise SweepError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    started = time.perf_counter()
    rollout_fn = toolanalogy_envs.rollout if rollout_fn is None else rollout_fn

    for job in jobs:
        if not isinstance(job, Job):
            raise SweepError(f"jobs must be Job instances, got {type(job).__name__}")
    jobs = _canonical_tasks(jobs, rollout_fn)
    versions = _code_versions(jobs, rollout_fn, code_version)
    by_key: dict[str, Job] = {}
    tools: dict[str, Any] = {}
    for job in jobs:
        by_key.setdefault(job.key(versions[job.task]), job)
        tools.setdefault(job.tool.content_hash, job.tool)

    with contextlib.ExitStack() as stack:
        if not isinstance(store, ResultStore):
            store = stack.enter_context(ResultStore(store))
        if executor is None:
            executor = stack.enter_context(LocalProcessExecutor())
        done = store.done_keys(by_key)
        specs = [
            JobSpec(key, job.task, job.tool.content_hash, job.mass, job.seed)
            for key, job in by_key.items()
            if key not in done
        ]
        failures: list[JobFailure] = []
        n_success = n_run = 0
        bar = stack.enter_context(
            tqdm(
                total=len(by_key),
                initial=len(done),
                desc="sweep",
                unit="rollout",
                disable=not progress,
                dynamic_ncols=True,
                smoothing=0.05,
            )
        )
        outcomes = stack.enter_context(
            contextlib.closing(executor.run(WorkerContext(rollout_fn, tools), specs))
        )
        for outcome in outcomes:
            job = by_key[outcome.key]
            if outcome.ok:
                store.put(
                    ResultRow(
                        key=outcome.key,
                        task=job.task,
                        tool_name=str(job.tool.name),
                        tool_hash=job.tool.content_hash,
                        mass=job.resolved_mass,
                        seed=job.seed,
                        code_version=versions[job.task],
                        success=bool(outcome.success),
                        unstable=bool(outcome.unstable),
                        sim_time=outcome.sim_time,
                        wall_time=outcome.wall_time,
                        metrics=outcome.metrics,
                    )
                )
                n_run += 1
                n_success += bool(outcome.success)
            else:
                failures.append(JobFailure(job, outcome.key, outcome.error or "unknown error"))
            bar.update(1)
            bar.set_postfix(success=f"{n_success}/{n_run}", failed=len(failures), refresh=False)
        rows = tuple(store.rows(by_key))

    result = SweepResult(
        rows=rows,
        n_run=n_run,
        n_skipped=len(done),
        failures=tuple(failures),
        code_version="|".join(sorted(set(versions.values()))),
        elapsed=time.perf_counter() - started,
    )
    if failures and on_error == "raise":
        first = failures[0]
        raise JobFailedError(
            f"{len(failures)} of {len(specs)} rollouts failed and were not stored (the other "
            f"{n_run} were); fix the cause and rerun, finished jobs are skipped. First failure, "
            f"{first.job.describe()}:\n{first.error}",
            tuple(failures),
        )
    return result
