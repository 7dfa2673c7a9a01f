"""Execution: run the selected candidates with their transferred keypoints, best first."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

from toolanalogy_reasoner.candidates import candidate_scene
from toolanalogy_reasoner.pipeline.results import ExecutionAttempt, Selection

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
    tool, through its scene handle (:meth:`~toolanalogy_reasoner.perception.CandidateScene.
    run_task`). In simulation the candidate's true mesh and mass stand in for the real object;
    its own keypoints and labels are not used (they are replaced by the transferred ones). A
    selection without handles (built by hand) looks its candidates up by name.

    Args:
        selection: The result of :func:`select`.
        seeds: Rollout seeds per candidate; default the seed it was observed with (the same
            scene the robot looked at).
        max_attempts: Try at most this many candidates (default all suitable ones).
        log: Called with one line per attempt.

    Returns:
        The selection with :attr:`Selection.executions` filled in.
    """
    attempts = []
    for report in selection.suitable[:max_attempts]:
        scene = selection.scenes.get(report.name) or candidate_scene(report.name,
                                                                     selection.task)
        local = scene.transferred_keypoints(report.observation_seed, report.keypoints)
        run_seeds = tuple(seeds) if seeds is not None else (report.observation_seed,)
        results = [scene.run_task(report.observation_seed, report.keypoints, rollout_seed=s)
                   for s in run_seeds]
        scene.close()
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
