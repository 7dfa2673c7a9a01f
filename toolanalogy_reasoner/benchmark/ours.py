"""Ours as one more method of the benchmark, behind the baselines' interface.

:class:`OursMethod` observes, weighs and classifies every candidate with the trained model
(:class:`~toolanalogy_reasoner.pipeline.Selector`, the Chamfer optimiser ``toolanalogy select``
uses) and ranks them with the shared rule of :func:`~toolanalogy_reasoner.ranking.rank_candidates`.
All (seed, candidate) pairs of a task go to the sweep executor at once (:func:`assess_all`), one
job per observation, so Ours and the rollouts share one process pool; the generated objects of
the ablation go through the same function. Each job builds the candidate's scene handle
(:func:`~toolanalogy_reasoner.candidates.candidate_scene`) and hands the Selector only that;
sensing is realistic unless ``ideal_sensing``. An object the scene's camera does not see
(:class:`~toolanalogy_reasoner.perception.ObjectNotObservedError`) is reported by the Selector as
not observed: rejected on that seed and ranked last, as a robot cannot pick what it cannot see;
the row's label counts such observations. Any other failure leaves the row "not run".
"""

from __future__ import annotations

import dataclasses
import itertools
import pathlib
import time
import traceback
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from toolanalogy_envs import make_tool
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.baselines.base import Baseline, Ranking, SeedRankings
from toolanalogy_reasoner.benchmark.assessment_store import (
    AssessmentStore,
    assessment_key,
    model_digest,
    package_code_version,
)
from toolanalogy_reasoner.candidates import candidate_scene
from toolanalogy_reasoner.perception import IDEAL, REALISTIC
from toolanalogy_reasoner.pipeline import CandidateReport, Selector
from toolanalogy_reasoner.pipeline.results import NOT_OBSERVED
from toolanalogy_reasoner.ranking import rank_candidates
from toolanalogy_reasoner.sweeps import (
    Executor,
    JobOutcome,
    JobSpec,
    SerialExecutor,
    WorkerContext,
)
from toolanalogy_reasoner.vlm.client import EndpointNotConfiguredError, VLMClient

__all__ = ["NOT_OBSERVED", "Assessment", "AssessJob", "OursMethod", "assess_all",
           "rank_reports"]


@dataclasses.dataclass(frozen=True)
class Assessment:
    """One candidate's report in the form that crosses the process boundary (JSON types).

    Attributes:
        index: The job's index (seed-major for Ours' rankings).
        name: The candidate's name (None when the observation failed).
        suitable, score, explanation, inferred, deciding_feature, mass, hollow_fraction,
            second_opinion, seconds: As in :class:`~toolanalogy_reasoner.pipeline.CandidateReport`.
        unchecked: Causal features the classifier could not check.
        observed: False when the scene's camera did not see the object (the report's
            ``observed``): then it is rejected, its explanation starts with
            :data:`~toolanalogy_reasoner.pipeline.results.NOT_OBSERVED` and nothing was
            inferred.
        wall: Wall time of the assessment in its worker [s].
        error: ``"Type: message"`` when the observation failed, else None.
        traceback: Its traceback, else None.
        replayed: It was read from the store's assessment table, not computed in this run
            (its ``seconds`` and ``wall`` are those of the run that computed it).
    """

    index: int
    name: str | None = None
    suitable: bool = False
    score: float = float("nan")
    explanation: str = ""
    inferred: Mapping[str, float] = dataclasses.field(default_factory=dict)
    deciding_feature: str | None = None
    mass: Mapping[str, Any] | None = None
    unchecked: tuple[str, ...] = ()
    observed: bool = True
    hollow_fraction: float = 0.0
    second_opinion: Mapping[str, Any] | None = None
    seconds: Mapping[str, float] = dataclasses.field(default_factory=dict)
    wall: float = 0.0
    error: str | None = None
    traceback: str | None = None
    replayed: bool = False

    @classmethod
    def from_report(cls, index: int, report: CandidateReport, wall: float) -> Assessment:
        """The compact form of a Selector's report."""
        return cls(index=index, name=report.name, suitable=bool(report.suitable),
                   score=float(report.score), explanation=report.explanation,
                   inferred={k: float(v) for k, v in report.inferred.items()},
                   deciding_feature=report.deciding_feature, mass=report.mass,
                   unchecked=tuple(str(u) for u in report.classification.unchecked)
                   if report.classification is not None else (),
                   observed=bool(report.observed), hollow_fraction=float(report.hollow_fraction),
                   second_opinion=report.second_opinion,
                   seconds={k: float(v) for k, v in report.seconds.items()}, wall=wall)

    def summary(self) -> dict[str, Any]:
        """What ``details.json`` records per candidate."""
        return {"suitable": self.suitable, "score": self.score,
                "explanation": self.explanation, "inferred": dict(self.inferred),
                "mass": self.mass, "unchecked": list(self.unchecked),
                "seconds": dict(self.seconds)}


# ----------------------------------------------------------------------------- the jobs
_SELECTORS: dict[tuple[str, str, str, bool], Selector] = {}  # one per worker process


class AssessJob:
    """The executor's job function for Ours: ``job(task, obj, *, seed, mass)`` assesses one
    candidate and returns its report as a rollout-like result (``success`` is the verdict,
    ``metrics`` the :class:`Assessment` fields). A picklable instance of a module-level class,
    so worker processes can load it; each worker builds its Selector once.

    Args:
        model_path: The trained model file.
        method: The Chamfer optimiser.
        vlm: Let the Selector ask a configured VLM for a second opinion.
        ideal_sensing: The simulator's exact signals instead of the sensor models.
    """

    def __init__(self, model_path: str, method: str, vlm: bool,
                 ideal_sensing: bool = False) -> None:
        self.model_path, self.method, self.vlm = model_path, method, vlm
        self.ideal_sensing = bool(ideal_sensing)

    def __call__(self, task: str, obj: str | Tool, *, seed: int,
                 mass: float | None = None) -> dict[str, Any]:
        key = (self.model_path, task, self.method, self.vlm)
        if key not in _SELECTORS:
            _SELECTORS[key] = Selector(self.model_path, task=task, method=self.method,
                                       vlm="auto" if self.vlm else None)
        started = time.perf_counter()
        try:
            with candidate_scene(obj, task, sensing=IDEAL if self.ideal_sensing
                                 else REALISTIC) as scene:
                report = _SELECTORS[key].assess(scene, seed=seed)
        except Exception as exc:  # noqa: BLE001 - reported, never turned into a verdict
            fields = {"error": f"{type(exc).__name__}: {exc}",
                      "traceback": traceback.format_exc(),
                      "wall": time.perf_counter() - started}
            return {"success": False, "unstable": False, "metrics": fields}
        fields = dataclasses.asdict(Assessment.from_report(0, report,
                                                           time.perf_counter() - started))
        del fields["index"]
        return {"success": bool(report.suitable), "unstable": False, "metrics": fields}


def _assessment(index: int, outcome: JobOutcome) -> Assessment:
    if outcome.error is not None:  # the job itself failed (a crashed worker, a bad model)
        last = outcome.error.strip().splitlines()[-1] if outcome.error.strip() else "error"
        return Assessment(index=index, error=last, traceback=outcome.error)
    return Assessment(index=index, **_fields(outcome.metrics))


def assess_all(model_path: pathlib.Path | str, task: str,
               jobs: Sequence[tuple[int, str | Tool, int]], *, method: str, vlm: bool,
               executor: Executor, desc: str, progress: bool,
               ideal_sensing: bool = False,
               store: str | pathlib.Path | None = None) -> list[Assessment]:
    """Observe, weigh and classify ``(index, object, seed)`` jobs on the executor (one job in
    this process); the assessments by index. Sensing is realistic unless ``ideal_sensing``.

    With a ``store`` (the sweep store's file), finished assessments are kept in its
    assessment table (:mod:`~toolanalogy_reasoner.benchmark.assessment_store`) and replayed
    for jobs whose key is there, so a killed or repeated run redoes none. While a VLM endpoint
    is configured (``vlm`` and :meth:`VLMClient.from_env` finds one) nothing is kept or
    replayed: an outside model's answer is not the code's.
    """
    cache, keys = _open_cache(store, model_path, task, jobs, method, vlm, ideal_sensing)
    stored = cache.get_many(k for k, _h in keys.values()) if cache is not None else {}
    replayed = {i: stored[key] for i, (key, _h) in keys.items() if key in stored}
    out = [Assessment(index=i, **_fields(fields), replayed=True)
           for i, fields in replayed.items()]
    todo = [job for job in jobs if job[0] not in replayed]
    job = AssessJob(str(model_path), method, vlm, ideal_sensing)
    context = WorkerContext(job, {str(i): obj for i, obj, _seed in todo})
    specs = [JobSpec(key=str(i), task=task, tool_hash=str(i), mass=None, seed=int(seed))
             for i, _obj, seed in todo]
    seeds = {i: int(seed) for i, _obj, seed in todo}
    runner = executor if len(todo) > 1 else SerialExecutor()
    try:
        with tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=desc, unit="object",
                  disable=not progress, dynamic_ncols=True) as bar:
            for outcome in runner.run(context, specs) if todo else ():
                got = _assessment(int(outcome.key), outcome)
                out.append(got)
                if cache is not None and got.error is None:  # the worker's JSON fields
                    key, object_hash = keys[got.index]
                    cache.put(key, task, object_hash, seeds[got.index], outcome.metrics)
                bar.update(1)
    finally:
        if cache is not None:
            cache.close()
    _SELECTORS.clear()  # the ones this process built (serial runs); workers exit with the pool
    return sorted(out, key=lambda a: a.index)


def _fields(stored: Mapping[str, Any]) -> dict[str, Any]:
    """Assessment fields (no index) from their JSON form: a worker's result or a stored one."""
    fields = dict(stored)
    fields["unchecked"] = tuple(fields.get("unchecked", ()))
    fields.pop("replayed", None)  # whoever reads it decides
    return fields


def _hash_of(obj: str | Tool) -> str:
    """The content hash of a candidate given by library name or as a Tool."""
    return (make_tool(obj) if isinstance(obj, str) else obj).content_hash


def _vlm_configured() -> bool:
    """Whether a VLM endpoint is configured (then the Selector may ask it)."""
    try:
        VLMClient.from_env()
    except EndpointNotConfiguredError:
        return False
    return True


def _label_of(obj: str | Tool) -> str:
    return obj if isinstance(obj, str) else str(obj.name)


def _open_cache(store: str | pathlib.Path | None, model_path: pathlib.Path | str, task: str,
                jobs: Sequence[tuple[int, str | Tool, int]], method: str, vlm: bool,
                ideal_sensing: bool
                ) -> tuple[AssessmentStore | None, dict[int, tuple[str, str]]]:
    """The assessment table and every job's ``(key, object hash)``, or (None, {}) when
    nothing is kept."""
    if store is None or not jobs or (vlm and _vlm_configured()):
        return None, {}
    model, code = model_digest(model_path), package_code_version()
    by_name: dict[str, str] = {}  # a library object is built once, not once per seed
    keys = {}
    for i, obj, seed in jobs:
        if not isinstance(obj, str):
            object_hash = _hash_of(obj)
        else:
            if obj not in by_name:
                by_name[obj] = _hash_of(obj)
            object_hash = by_name[obj]
        keys[i] = (assessment_key(task, object_hash, _label_of(obj), seed, method=method,
                                  ideal_sensing=ideal_sensing, model=model, code=code),
                   object_hash)
    return AssessmentStore(store), keys


def rank_reports(reports: Iterable[Assessment | Mapping[str, Any]]) -> list[str]:
    """Names in the shared ranking order (:func:`toolanalogy_reasoner.ranking.rank_candidates`,
    the rule ``toolanalogy select`` uses)."""
    return [r["name"] if isinstance(r, Mapping) else r.name for r in rank_candidates(reports)]


def stage_means(results: Sequence[Assessment]) -> dict[str, float]:
    """Mean wall time per stage (``observe``, ``classify``, ``weigh``, ``vlm``) [s]."""
    stages: dict[str, list[float]] = {}
    for r in results:
        for k, v in r.seconds.items():
            stages.setdefault(k, []).append(v)
    return {k: float(np.mean(v)) for k, v in stages.items()}


# ----------------------------------------------------------------------------- the method
class OursMethod(Baseline):
    """The reasoner behind the baselines' interface.

    Args:
        model_path: The trained model file (``models/<task>.json``).
        label: What ran, in words (the suggester, seeds, optimiser and causal features).
        method: The Chamfer optimiser.
        vlm: Ask the VLM second opinion on hollow-looking objects when an endpoint is set.
        executor: Where the observations run (the benchmark's sweep executor).
        setup_seconds: Training time [s], recorded beside the rankings.
        ideal_sensing: The simulator's exact signals instead of the sensor models (default
            realistic sensing, :mod:`~toolanalogy_reasoner.perception.sensors`).
        store: The sweep store's file, whose assessment table keeps finished assessments
            (:func:`assess_all`); None keeps none.
    """

    method = "ours"
    title = "Ours"

    def __init__(self, model_path: pathlib.Path | str, *, label: str, method: str, vlm: bool,
                 executor: Executor, setup_seconds: float | None = None,
                 ideal_sensing: bool = False,
                 store: str | pathlib.Path | None = None) -> None:
        self.model_path, self.label, self.optimiser = pathlib.Path(model_path), label, method
        self.vlm, self.executor, self.setup_seconds = vlm, executor, setup_seconds
        self.ideal_sensing, self.store = bool(ideal_sensing), store

    def _rank(self, task: str, candidates: list[Any], source: Any, *, seed: int) -> Ranking:
        return self.rank_seeds(task, candidates, source, seeds=[seed]).rankings[-1]

    def rank_seeds(self, task: str, candidates: Sequence[Any], source: Any, *,
                   seeds: Iterable[int], progress: bool = False) -> SeedRankings:
        """Assess every candidate on every seed in one batch, then rank each seed."""
        seeds = list(seeds)
        objects = [_as_object(c) for c in candidates]
        jobs = [(k, obj, seed) for k, (seed, obj) in enumerate(itertools.product(seeds,
                                                                                  objects))]
        t0 = time.perf_counter()
        results = assess_all(self.model_path, task, jobs, method=self.optimiser, vlm=self.vlm,
                             executor=self.executor, desc=f"ours {task}", progress=progress,
                             ideal_sensing=self.ideal_sensing, store=self.store)
        elapsed = time.perf_counter() - t0
        errors = [r for r in results if r.error is not None]
        if errors:
            reason = (f"failed on {len(errors)} of {len(results)} observations; first: "
                      f"{errors[0].error}")
            return SeedRankings(
                (Ranking.not_run(self.method, reason, label=self.label, seconds=elapsed),),
                details={"errors": [{"index": e.index, "error": e.error,
                                     "traceback": e.traceback} for e in errors[:3]]})
        return self._rankings(seeds, len(objects), results, elapsed)

    def _rankings(self, seeds: Sequence[int], n: int, results: Sequence[Assessment],
                  elapsed: float) -> SeedRankings:
        label = (self.label + _vlm_note(results)
                 + f"; {'ideal' if self.ideal_sensing else 'realistic'} sensing")
        unseen = sum(not r.observed for r in results)
        if unseen:
            label += (f"; {unseen} of {len(results)} observations found the object unobservable "
                      "(not visible), counted as rejected")
        rankings, orders, reports, per_object = [], [], [], []
        for i in range(len(seeds)):
            mine = results[i * n:(i + 1) * n]
            order = rank_reports(mine)
            times = [sum(r.seconds.values()) for r in mine]
            # Ranks as scores: the order (suitable first, then by margin) is the result.
            rankings.append(Ranking(self.method, {name: float(n - k) for k, name in
                                                  enumerate(order)}, tuple(order),
                                    seconds=sum(times), label=label))
            orders.append(order)
            reports.append({r.name: r.summary() for r in mine})
            per_object += times
        details = {"orders": orders, "reports": reports, "wall_seconds": elapsed,
                   "setup_seconds": self.setup_seconds, "stage_seconds": stage_means(results),
                   "assessments_replayed": sum(r.replayed for r in results)}
        return SeedRankings(tuple(rankings), tuple(per_object), details)


def _as_object(candidate: str | Tool) -> str | Tool:
    """A registered tool by its name (the worker builds it), any other tool as it is."""
    if isinstance(candidate, str):
        return candidate
    try:
        same = make_tool(candidate.name).content_hash == candidate.content_hash
    except ToolAnalogyError:
        same = False
    return candidate.name if same else candidate


def _vlm_note(results: Sequence[Assessment]) -> str:
    opinions = [r.second_opinion for r in results if r.second_opinion]
    if any("skipped" not in o for o in opinions):
        return "; VLM second opinion on hollow-looking objects"
    if opinions:
        return "; VLM second opinion on hollow-looking objects skipped (no endpoint)"
    return ""
