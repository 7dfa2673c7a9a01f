"""Execution: run the selected candidates with their transferred keypoints, best first."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from toolanalogy_envs import make_tool, rollout
from toolanalogy_reasoner.pipeline.results import ExecutionAttempt, Selection
from toolanalogy_reasoner.pipeline.select import object_pose
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["execute"]


def execute(
    selection: Selection,
    *,
    seeds: Sequence[int] | None = None,
    max_attempts: int | None = None,
    log: Callable[[str], None] | None = None,
) -> Selection:
    """Run the suitable candidates, best first, until one succeeds (the paper's real-robot step).

    Each candidate runs the task's skill with the keypoints transferred from the fitted source
    tool. In simulation the candidate's true mesh and mass stand in for the real object; its
    own keypoints and labels are not used (they are replaced by the transferred ones).

    Args:
        selection: The result of :func:`select`.
        seeds: Rollout seeds per candidate; default the seed it was observed with (the same
            scene the robot looked at).
        max_attempts: Try at most this many candidates (default all suitable ones).
        log: Called with one line per attempt.

    Returns:
        The selection with :attr:`Selection.executions` filled in.
    """
    env_id = lookup_task(selection.task).env_id
    attempts = []
    for report in selection.suitable[:max_attempts]:
        real = make_tool(report.name)
        pos, rot = object_pose(selection.task, real, report.observation_seed)
        local = {k: rot.T @ (np.asarray(v) - pos) for k, v in report.keypoints.items()}
        tool = dataclasses.replace(real, name=f"{report.name}[transferred]", keypoints=local,
                                   assembly=None, metadata={})
        run_seeds = tuple(seeds) if seeds is not None else (report.observation_seed,)
        results = [rollout(env_id, tool, seed=s) for s in run_seeds]
        successes = tuple(bool(r.success) for r in results)
        attempt = ExecutionAttempt(
            name=report.name, success=2 * sum(successes) > len(successes), seeds=run_seeds,
            successes=successes, keypoints={k: v.round(4).tolist() for k, v in local.items()},
            metrics=dict(results[0].metrics) if results else {})
        attempts.append(attempt)
        if log is not None:
            log(f"execute {report.name}: {'success' if attempt.success else 'failure'} "
                f"({sum(successes)}/{len(successes)})")
        if attempt.success:
            break
    return dataclasses.replace(selection, executions=tuple(attempts))
