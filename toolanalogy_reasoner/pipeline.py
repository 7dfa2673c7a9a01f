"""The end-to-end pipeline: train a causal model, select a stand-in tool, execute it.

Three steps, each usable from Python and from the ``toolanalogy`` command line:

:func:`train` (``toolanalogy train``)
    suggest features -> make counterfactual tools -> run every (tool, seed) rollout through the
    resumable sweep runner -> causal discovery (effect, p-value, working range, boundary tools
    per feature) -> refine each causal working range's boundaries by bisection -> sample the
    joint grid over the causal features (capped) and record its conditional success table ->
    write ``model.json`` and the sensitivity plot next to it.

:func:`select` (``toolanalogy select``)
    observe every library candidate of the task (one depth view, and a mass from the joint
    torques of a lift; never its metadata, labels or true mesh), classify it with the Chamfer
    classifier (and, for objects that look hollow, the VLM boundary classifier as a second
    opinion when an endpoint is configured), and rank the candidates with one line of
    explanation each.

:func:`execute` (``toolanalogy select --execute``)
    run the best candidate with the keypoints transferred from the fitted source tool; on
    failure move on to the next suitable candidate, as the paper does on the real robot. In
    simulation the candidate's true mesh stands in for the real object during execution only.

Results of rollouts live in a :class:`~toolanalogy_reasoner.sweeps.ResultStore` keyed by tool
content, mass, seed and a digest of the simulator source files the task can reach
(:func:`task_code_version`), so an interrupted or repeated ``train`` reruns nothing it has
already simulated, and a change to the task's scene, skill or robot never reuses stale
outcomes.

Example::

    from toolanalogy_reasoner.pipeline import execute, select, train

    trained = train("pull", out="pull.json")        # ~15 min fresh on 2 cores, seconds resumed
    ranked = select("pull.json", task="pull")        # observe, weigh, classify, rank
    print(ranked.to_text())
    print(execute(ranked).chosen)                    # first candidate that works in the env
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import pathlib
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.ranking import rank_candidates
from toolanalogy_reasoner.sweeps import executor_for
from toolanalogy_reasoner.sweeps.code_version import task_code_version
from toolanalogy_reasoner.transfer import place_keypoints

__all__ = [
    "DEFAULT_JOINT_CAP",
    "DEFAULT_METHOD",
    "DEFAULT_REFINE_STEPS",
    "CandidateReport",
    "ExecutionAttempt",
    "PipelineError",
    "Selection",
    "Selector",
    "TrainResult",
    "classify_points",
    "default_fit_config",
    "execute",
    "hollow_fraction",
    "load_model",
    "model_summary",
    "plot_path_for",
    "select",
    "task_code_version",
    "train",
]

DEFAULT_REFINE_STEPS = 2  # bisection steps per working-range boundary of a causal feature
DEFAULT_JOINT_CAP = 48  # most joint-grid settings simulated
HOLLOW_FRACTION = 0.10  # share of observed points inside the fitted solid that marks "hollow"
_HOLLOW_DEPTH = 0.01  # [m] how far inside the fitted solid a point must lie to count
_JOINT_OVERSAMPLE = 4  # joint-grid design rows drawn per setting kept (infeasible ones skipped)


class PipelineError(ReasonerError, ValueError):
    """The pipeline was called wrongly: bad task, model file, options or candidates."""


# ============================================================================= model files
def load_model(model: Any, *, task: str | None = None) -> Any:
    """Load a causal model file (or pass a loaded model through) and check its task.

    Args:
        model: A path to a ``model.json`` written by :func:`train`, or a loaded
            :class:`~toolanalogy_reasoner.discovery.CausalModel`.
        task: The task the caller wants (``"pull"``, an env id, ...); None skips the check.

    Returns:
        The :class:`~toolanalogy_reasoner.discovery.CausalModel`.

    Raises:
        ModelFileError: The file is missing, not JSON or malformed (names the field).
        ModelTaskMismatchError: The model was trained for another task.
    """
    from toolanalogy_reasoner.discovery import CausalModel, ModelTaskMismatchError, read_model

    wanted = None if task is None else _task_name(task)
    if not isinstance(model, CausalModel):
        return read_model(model, task=wanted)
    if wanted is not None and model.task != wanted:
        raise ModelTaskMismatchError(
            f"the causal model was trained for task {model.task!r} (source tool "
            f"{model.source_tool!r}), not {wanted!r}; train one with `toolanalogy train --task "
            f"{wanted} --out model_{wanted}.json` or select with --task {model.task}")
    return model


def _task_name(task: str) -> str:
    from toolanalogy_reasoner.suggest.base import resolve_task

    try:
        return resolve_task(task)
    except ReasonerError as exc:
        raise PipelineError(str(exc)) from None


def _env_id(task: str) -> str:
    from toolanalogy_reasoner.suggest.base import TASK_SOURCE_TOOLS

    return TASK_SOURCE_TOOLS[_task_name(task)][0]


def _source_name(task: str) -> str:
    from toolanalogy_reasoner.suggest.base import TASK_SOURCE_TOOLS

    return TASK_SOURCE_TOOLS[_task_name(task)][1]


DEFAULT_METHOD = "sequential"
"""The Chamfer optimiser `select` uses unless told otherwise: the paper's per-feature search
(multi-started and refined), which recovers values far better than the fast lattice."""


# ============================================================================= selection
@dataclasses.dataclass(frozen=True)
class CandidateReport:
    """The reasoner's verdict on one candidate object.

    Attributes:
        name: The object's name (for display only; the reasoner reads nothing else of it).
        suitable: Every causal value lies in its working range (and the VLM second opinion,
            where one was asked, agreed).
        score: Ranking score: the smallest margin of a checked causal value to the nearest
            bound of its working range, as a fraction of the range's width (negative when
            outside). Higher is better.
        explanation: One line naming the feature that decided.
        inferred: ``{feature: value}`` [feature unit]: geometric values measured on the fitted
            source tool, the mass estimated from joint torques.
        deciding_feature: The feature that decided (None if nothing could be checked).
        chamfer: Chamfer distance [m] of the fit.
        hollow_fraction: Share of observed points that lie inside the fitted solid (the camera
            sees into space the fit claims is filled); above :data:`HOLLOW_FRACTION` the object
            looks hollow.
        second_opinion: The VLM boundary classifier's verdict (JSON), ``{"skipped": why}``, or
            None when the object did not look hollow.
        mass: The torque-based mass estimate [kg] and its flags (JSON), or None.
        keypoints: Transferred keypoints ``{name: (3,)}`` [m] in the observation's (world)
            frame.
        classification: The Chamfer classifier's full result.
        observation_seed: Seed of the scene the object was observed in.
        seconds: Wall time per stage [s] (``observe``, ``classify``, ``weigh``, ``vlm``).
    """

    name: str
    suitable: bool
    score: float
    explanation: str
    inferred: Mapping[str, float]
    deciding_feature: str | None
    chamfer: float
    hollow_fraction: float
    second_opinion: Mapping[str, Any] | None
    mass: Mapping[str, Any] | None
    keypoints: Mapping[str, np.ndarray]
    classification: Any
    observation_seed: int
    seconds: Mapping[str, float]

    def to_json(self, *, full: bool = False) -> dict[str, Any]:
        """``{name, suitable, score, explanation, inferred}``; ``full`` adds the details."""
        out: dict[str, Any] = {"name": self.name, "suitable": self.suitable,
                               "score": _finite_or_none(self.score),
                               "explanation": self.explanation,
                               "inferred": {k: float(v) for k, v in self.inferred.items()}}
        if full:
            out.update({"deciding_feature": self.deciding_feature, "chamfer": self.chamfer,
                        "hollow_fraction": self.hollow_fraction,
                        "second_opinion": self.second_opinion, "mass": self.mass,
                        "keypoints": {k: np.asarray(v).round(4).tolist()
                                      for k, v in self.keypoints.items()},
                        "observation_seed": self.observation_seed,
                        "seconds": dict(self.seconds)})
        return out


@dataclasses.dataclass(frozen=True)
class ExecutionAttempt:
    """One candidate run with its transferred keypoints.

    Attributes:
        name: The candidate.
        success: The rollout(s) succeeded (a majority of ``seeds``).
        seeds: Seeds run.
        successes: Outcome per seed.
        keypoints: The transferred keypoints in the object's own frame [m].
        metrics: The first rollout's metrics.
    """

    name: str
    success: bool
    seeds: tuple[int, ...]
    successes: tuple[bool, ...]
    keypoints: Mapping[str, list[float]]
    metrics: Mapping[str, Any]

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"name": self.name, "success": self.success, "seeds": list(self.seeds),
                "successes": list(self.successes), "keypoints": dict(self.keypoints),
                "metrics": dict(self.metrics)}


@dataclasses.dataclass(frozen=True)
class Selection:
    """Every candidate of a task, ranked, and what execution found.

    Attributes:
        task: Task name.
        source_tool: The model's source tool.
        candidates: Reports, best first: suitable ones by score, then the rejected ones.
        executions: Execution attempts in order (empty unless executed).
        notes: Remarks (e.g. the VLM second opinion was skipped, and why).
    """

    task: str
    source_tool: str
    candidates: tuple[CandidateReport, ...]
    executions: tuple[ExecutionAttempt, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def suitable(self) -> tuple[CandidateReport, ...]:
        """The candidates classified suitable, best first."""
        return tuple(c for c in self.candidates if c.suitable)

    @property
    def chosen(self) -> str | None:
        """The first candidate whose execution succeeded (None if none did or none ran)."""
        return next((e.name for e in self.executions if e.success), None)

    def to_json(self, *, full: bool = False) -> list[dict[str, Any]]:
        """``[{name, suitable, score, explanation, inferred}]`` in rank order."""
        return [c.to_json(full=full) for c in self.candidates]

    def to_text(self) -> str:
        """The ranked list, one line per object, then the execution attempts."""
        width = max((len(c.name) for c in self.candidates), default=4)
        lines = [f"{self.task}: {len(self.suitable)} of {len(self.candidates)} candidates "
                 f"suitable (source tool {self.source_tool})"]
        for rank, c in enumerate(self.candidates, start=1):
            lines.append(f"{rank:2d}. {c.name:<{width}s}  {c.explanation}")
        for note in self.notes:
            lines.append(f"note: {note}")
        for e in self.executions:
            outcome = "success" if e.success else "failure"
            lines.append(f"execute {e.name}: {outcome} ({sum(e.successes)}/{len(e.seeds)} "
                         f"seeds {', '.join(map(str, e.seeds))})")
        if self.executions:
            lines.append(f"chosen: {self.chosen}" if self.chosen else
                         "no candidate succeeded in execution")
        return "\n".join(lines)


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def default_fit_config(task: str) -> Any:
    """The Chamfer fit's settings for a task (:class:`~toolanalogy_reasoner.classify.FitConfig`).

    All tasks use the defaults except reach, whose boxes are fitted without foreshortening
    (``foreshortening=False``, back-face culling only). Measured with one depth view each
    (12 edited step boxes and the 8 reach library objects on 2 seeds): with foreshortening
    the footprint's width and depth errors had medians of 7.4 and 6.5 cm, and the fit often
    turned a box a quarter turn (the grey gripper case: +9 to +12 cm of width), against 1.6 and
    2.2 cm without. A box's side faces, seen obliquely, are what pins its yaw and its extents;
    thinning them leaves the top's outline alone to do it. On thin tools the opposite holds
    (the pull held-out sticks: largest error 1.31 -> 0.68 sweep steps with it). Scoop is a
    draw (10 edited spoons: similar medians, one 0.66 rad angle error with it, at most 0.10
    without) and keeps the default.
    """
    from toolanalogy_reasoner.classify import FitConfig

    if _task_name(task) == "reach":
        return FitConfig(foreshortening=False)
    return FitConfig()


def _classifier_for(model: Any, config: Any = None) -> Any:
    from toolanalogy_envs import make_tool
    from toolanalogy_reasoner.classify import ChamferClassifier

    source = make_tool(model.source_tool)
    config = default_fit_config(model.task) if config is None else config
    return ChamferClassifier.from_model(model, source, config=config)


def classify_points(
    model: Any,
    points: Any,
    *,
    mass: float | None = None,
    camera: Sequence[float] | None = None,
    completed: bool = False,
    method: str = "sequential",
    name: str | None = None,
    classifier: Any = None,
    support_height: float | None = None,
    visibility: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Any:
    """Classify one observed point cloud against a causal model.

    Args:
        model: A :class:`~toolanalogy_reasoner.discovery.CausalModel` or a model file path.
        points: The object's cloud (n, 3) [m], z up (e.g. an :class:`Observation`'s points).
        mass: Estimated mass [kg], checked against the mass working range when mass is causal.
        camera: Camera position (3,) [m] in the cloud's frame (visibility-aware fit), or None.
        completed: The cloud was completed (symmetry) and covers the whole object.
        method: ``"sequential"`` (the paper's search, the default) or ``"fast"``.
        name: The object's name, carried into the result.
        classifier: A prepared :class:`~toolanalogy_reasoner.classify.ChamferClassifier` to
            reuse (its lattice is built once); default one built from ``model``.
        support_height: Height [m] of the surface the object rests on (an
            :class:`Observation`'s ``support_height``): the fitted tool's lowest point is
            pinned to it. None: the vertical offset is fitted.
        visibility: Occlusion test against the observed depth image (a
            :class:`~toolanalogy_reasoner.geometry.DepthVisibility`), so model surface hidden
            behind another part or object is not counted as missing; None: back-face culling
            only.

    Returns:
        The :class:`~toolanalogy_reasoner.classify.Classification`.

    Raises:
        EmptyCloudError: The cloud has no points (observe the object again).
        GeometryError: The cloud is malformed or not finite.
    """
    from toolanalogy_reasoner.geometry import as_cloud

    cloud = as_cloud(points, f"point cloud of {name}" if name else "observed point cloud")
    if classifier is None:
        classifier = _classifier_for(load_model(model))
    return classifier.classify(cloud, mass=mass, camera=camera, completed=completed,
                               method=method, name=name, support_height=support_height,
                               visibility=visibility)


def hollow_fraction(fitted_tool: Any, transform: np.ndarray, points: np.ndarray, *,
                    depth: float = _HOLLOW_DEPTH, max_points: int = 600) -> float:
    """Share of observed points lying more than ``depth`` inside the fitted solid.

    A camera cannot see inside a solid, so observed points deep inside the fitted source tool
    mean the fit has filled space the object leaves empty: an upturned crate or a table fitted
    by a box. That is the Chamfer fit's known failure, and the cue for the VLM second opinion.

    Args:
        fitted_tool: The fitted, edited source tool (tool frame); its parts must be closed.
        transform: (4, 4) tool frame -> observation frame.
        points: The observed cloud (n, 3) [m] in the observation frame.
        depth: [m] how deep inside a point must lie to count.
        max_points: Points tested (an even subsample).

    Returns:
        The share in [0, 1].
    """
    import trimesh

    from toolanalogy_reasoner.geometry import invert

    pts = np.asarray(points, dtype=float)
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).round().astype(int)]
    inv = invert(np.asarray(transform, dtype=float))
    local = pts @ inv[:3, :3].T + inv[:3, 3]
    meshes = list(fitted_tool.parts.values()) or [fitted_tool.mesh]
    inside = np.zeros(len(local), dtype=bool)
    for mesh in meshes:
        if not mesh.is_watertight:
            continue
        lo, hi = mesh.bounds
        near = np.all((local > lo + depth) & (local < hi - depth), axis=1) & ~inside
        if not near.any():
            continue
        signed = trimesh.proximity.signed_distance(mesh, local[near])  # > 0 inside
        idx = np.flatnonzero(near)
        inside[idx[signed > depth]] = True
    return float(inside.mean()) if len(inside) else 0.0


def _object_pose(task: str, tool: Any, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Where the task scene put the (real) object at a seed: position (3,) and rotation (3, 3).

    Simulation only: it registers the stand-in mesh with the world, which a real robot never
    needs because it acts on world-frame keypoints directly.
    """
    import gymnasium as gym

    env = gym.make(_env_id(task), tool=tool).unwrapped
    try:
        env.reset(seed=seed)
        return env.tool_pose()
    finally:
        env.close()


def _vlm_client(vlm: Any) -> tuple[Any, str | None]:
    """``(client, None)``, or ``(None, why the second opinion is skipped)``."""
    if vlm is False or vlm is None:
        return None, "the VLM second opinion is disabled"
    if vlm != "auto":
        return vlm, None
    from toolanalogy_reasoner.vlm.client import (
        ENV_BASE_URL,
        ENV_MODEL,
        EndpointNotConfiguredError,
        VLMClient,
    )

    try:
        return VLMClient.from_env(), None
    except EndpointNotConfiguredError:
        return None, (f"no VLM endpoint is configured (set {ENV_BASE_URL} and {ENV_MODEL} to "
                      "ask one)")


def _boundary_clouds(model: Any, task: str, seed: int, features: Sequence[str],
                     n_points: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Observed clouds of each causal feature's smallest and largest working tool."""
    from toolanalogy_envs import make_tool
    from toolanalogy_reasoner.editing import edit
    from toolanalogy_reasoner.perception import observe_object

    source = make_tool(model.source_tool)
    table = _feature_table(source, [f.name for f in model.features])
    out = {}
    for rec in model.features:
        if rec.name not in features or not rec.boundary_tools:
            continue
        clouds = []
        for side in ("low", "high"):
            slider = rec.boundary_tools[side]["slider"]
            tool = edit(source, {table[rec.name]: float(slider)})
            clouds.append(observe_object(task, tool, seed=seed, n_points=n_points).points)
        out[rec.name] = (clouds[0], clouds[1])
    return out




def _feature_table(source: Any, names: Iterable[str]) -> dict[str, Any]:
    """The editor's features of the source tool, completed with generic ones where needed."""
    from toolanalogy_reasoner.editing import features_for, generic_features

    try:
        table = dict(features_for(source))
    except ReasonerError:
        table = {}
    if any(n not in table for n in names):
        table = {**generic_features(source), **table}
    return table


class Selector:
    """Observes, weighs and classifies candidate objects against one causal model.

    Build it once per model (it prepares the classifier's starts, and for ``"fast"`` its
    lattice, once), then call
    :meth:`assess` per object. :func:`select` is the loop over a task's library.

    Args:
        model: A ``model.json`` path or a loaded causal model.
        task: The task to select for; the model must have been trained for it.
        method: Classifier optimiser: ``"sequential"`` (the default, the paper's search) or
            ``"fast"`` (the precomputed lattice, then a short refinement). Sequential is the
            default because it recovers the pull model's four causal geometric features best:
            on the 30 held-out sticks drawn on the docs/results_run model's ranges no value was
            more than a sweep step off (2.2 s CPU per object), against 2 of 30 for the fast
            optimiser (1.2 s); tests/test_pipeline.py says what other draws give.
        complete: Complete each cloud by mirror symmetry before fitting.
        vlm: ``"auto"`` (use the configured endpoint, if any), a ``VLMClient``, or None.
        n_points: Points per observed cloud.
        fit_config: A :class:`~toolanalogy_reasoner.classify.FitConfig` for the classifier;
            default :func:`default_fit_config` of the task.

    Raises:
        ModelTaskMismatchError: The model was trained for another task.
        ModelFileError: A bad model file.
    """

    def __init__(self, model: Any, *, task: str | None = None, method: str = DEFAULT_METHOD,
                 complete: bool = False, vlm: Any = "auto", n_points: int = 2048,
                 fit_config: Any = None) -> None:
        self.model = load_model(model, task=task)
        self.task = self.model.task
        self.method, self.complete, self.n_points = method, bool(complete), int(n_points)
        self.classifier = _classifier_for(self.model, fit_config)
        if self.method == "fast":
            self.classifier.prepare()  # the lattice; the sequential search never uses it
        else:
            self.classifier.start_nodes()
        self.by_name = {f.name: f for f in self.model.features}
        self.mass_feature = next((f.name for f in self.model.features
                                  if f.causal and f.kind == "physical" and f.unit == "kg"), None)
        self.mass_lo = (self.by_name[self.mass_feature].working_range or (0.0, 0.0))[0] \
            if self.mass_feature else 0.0
        self.geometric_causal = [f.name for f in self.model.features
                                 if f.causal and f.kind == "geometric"]
        self.client, self.vlm_skip = _vlm_client(vlm)

    def assess(self, obj: Any, *, seed: int = 0, name: str | None = None) -> CandidateReport:
        """Observe, weigh and classify one object.

        Args:
            obj: The object: a registered name or a ``toolanalogy_envs.Tool``. It only
                populates the simulated scene; the reasoner sees its depth pixels and joint
                torques, nothing else.
            seed: Scene seed (where the task puts the object when it is observed and weighed).
            name: Display name (default the object's name).

        Returns:
            The :class:`CandidateReport`.
        """
        from toolanalogy_envs import make_tool
        from toolanalogy_envs.errors import ToolAnalogyError
        from toolanalogy_reasoner.classify.chamfer import FitResult
        from toolanalogy_reasoner.perception import (
            complete_symmetric,
            estimate_mass,
            observe_object,
        )

        task, model, method, complete = self.task, self.model, self.method, self.complete
        seconds: dict[str, float] = {}
        t0 = time.perf_counter()
        real = make_tool(obj) if isinstance(obj, str) else obj  # the "real" object
        name = name or (obj if isinstance(obj, str) else str(real.name))
        obs = observe_object(task, real, seed=seed, n_points=self.n_points)
        cloud = complete_symmetric(obs).points if complete else obs.points
        seconds["observe"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        # No depth-image occlusion test (visibility=...): measured on the 30 held-out sticks
        # it left 4 values over a sweep step, one 12 steps off: with model surface behind what
        # the camera saw left uncounted, a 4 cm blade folds out of sight behind the shaft and
        # the search stops there although the true tool scores better (against 0 of 30 with
        # back-face culling and foreshortening).
        result = classify_points(model, cloud, camera=obs.camera.position, completed=complete,
                                 method=method, name=name, classifier=self.classifier,
                                 support_height=obs.support_height)
        keypoints = place_keypoints(result.fitted_tool, result.transform, obs.points)
        seconds["classify"] = time.perf_counter() - t0
        mass_json = None
        if self.mass_feature is not None:
            t0 = time.perf_counter()
            pos, rot = _object_pose(task, real, seed)
            grasp_local = rot.T @ (keypoints["grasp"] - pos)
            try:
                weighed = estimate_mass(task, real, seed=seed, grasp_point=grasp_local)
                mass_json = {"kg": weighed.kg, "lower_bound": weighed.lower_bound,
                             "saturated": weighed.saturated, "lifted": weighed.lifted}
            except ToolAnalogyError as exc:  # the grasp point is off the object: no lift
                mass_json = {"kg": 0.0, "lower_bound": True, "saturated": False,
                             "lifted": False, "error": str(exc)}
            seconds["weigh"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            checked: float | None = mass_json["kg"]
            if mass_json["lower_bound"] and mass_json["kg"] < self.mass_lo:
                # A lower bound can show an object is too heavy, never that it is too light:
                # below the range's low end it proves nothing, so mass stays unchecked.
                checked = None
            fit = FitResult(dict(result.sliders), result.fitted_tool, result.transform,
                            result.chamfer, result.seconds, 0, 0, result.method)
            result = self.classifier.decide(fit, mass=checked, name=name)
            seconds["classify"] += time.perf_counter() - t0
        suitable, explanation = result.suitable, result.explanation
        deciding, score = result.deciding_feature, float(result.margin)
        inferred = dict(result.inferred)
        if mass_json is not None and mass_json["lower_bound"]:
            # The weighing could not hold the object steadily (or a joint saturated), so the
            # torques give a lower bound. It is checked as "at least" (a lower bound above the
            # range rejects for certain, one below the range's low end proves nothing) and the
            # explanation says so. It does not reject by itself: a failed weighing lift is
            # weak evidence about the task (measured on held-out sticks that the weighing
            # could not lift and the task could use).
            inferred[self.mass_feature] = mass_json["kg"]
            if "error" in mass_json:
                why = "the transferred grasp point is off the object, so it was not lifted"
            elif mass_json["saturated"]:
                why = "a joint reached its torque limit while lifting it"
            else:
                why = ("the arm could not lift it steadily, neither near the middle of what "
                       "it saw nor at the transferred grasp point")
            if checked is None:
                explanation = explanation.replace(
                    f"{self.mass_feature} (no estimate given)",
                    f"{self.mass_feature} (the weighing gave only a lower bound, "
                    f"{mass_json['kg']:.2f} kg: {why})")
            else:
                explanation += (f"; {self.mass_feature} {mass_json['kg']:.2f} kg is only a "
                                f"lower bound ({why})")
        hollow = hollow_fraction(result.fitted_tool, result.transform, obs.points)
        opinion: dict[str, Any] | None = None
        if hollow > HOLLOW_FRACTION and self.geometric_causal:
            if self.client is None:
                opinion = {"skipped": self.vlm_skip}
                explanation += (f"; looks hollow ({hollow:.0%} of its points lie inside the "
                                f"fitted solid): VLM second opinion skipped, {self.vlm_skip}")
            else:
                from toolanalogy_reasoner.classify.vlm_boundary import VLMBoundaryClassifier

                t0 = time.perf_counter()
                clouds = _boundary_clouds(model, task, seed, self.geometric_causal,
                                          self.n_points)
                ranges = {f: (*self.by_name[f].working_range, self.by_name[f].unit)
                          for f in clouds}
                verdict = VLMBoundaryClassifier(self.client, task=task).classify(
                    obs.points, clouds, ranges=ranges)
                seconds["vlm"] = time.perf_counter() - t0
                opinion = verdict.to_json()
                mass_ok = not any(v.feature == self.mass_feature for v in result.violations)
                suitable = bool(verdict.suitable and mass_ok)
                if not verdict.suitable:
                    deciding = verdict.outside[0] if verdict.outside else deciding
                explanation = (f"{verdict.explanation} (VLM second opinion: looks hollow, "
                               f"{hollow:.0%} of points inside the fitted solid; the Chamfer "
                               f"fit said: {result.explanation})")
                if verdict.suitable and not mass_ok:
                    explanation = result.explanation + f"; VLM: {verdict.explanation}"
                    deciding = self.mass_feature
        return CandidateReport(
            name=name, suitable=suitable, score=score, explanation=explanation,
            inferred=inferred, deciding_feature=deciding, chamfer=result.chamfer,
            hollow_fraction=hollow, second_opinion=opinion, mass=mass_json,
            keypoints=keypoints, classification=result, observation_seed=int(seed),
            seconds=seconds)


def select(
    model: Any,
    *,
    task: str | None = None,
    objects: Sequence[str] | None = None,
    seed: int = 0,
    method: str = DEFAULT_METHOD,
    complete: bool = False,
    vlm: Any = "auto",
    n_points: int = 2048,
    fit_config: Any = None,
    log: Callable[[str], None] | None = None,
) -> Selection:
    """Observe, weigh and classify every candidate object of the model's task, and rank them.

    Per object (:meth:`Selector.assess`): one depth view in the task scene
    (:func:`~toolanalogy_reasoner.perception.observe_object`), optionally completed by
    symmetry; the Chamfer fit of the source tool's causal sliders; the keypoints transferred
    to the observed cloud (:func:`~toolanalogy_reasoner.transfer.transfer_keypoints`); when
    mass is causal, a lift at the transferred grasp point and a mass from the joint torques
    (:func:`~toolanalogy_reasoner.perception.estimate_mass`); the working-range check. An
    object that looks hollow (:func:`hollow_fraction`) gets the VLM boundary classifier's
    verdict when an endpoint is configured; otherwise its explanation says it was skipped.

    Nothing of a candidate but its rendered pixels and its joint torques reaches the
    classifier: its mesh, mass, keypoints and labels only populate the simulated scene.

    Args:
        model: A ``model.json`` path or a loaded causal model.
        task: The task to select for; the model must have been trained for it.
        objects: Candidate names; default every library object of the task.
        seed: Scene seed (where the task puts each object when it is observed).
        method, complete, vlm, n_points, fit_config: See :class:`Selector`.
        log: Called with one line per candidate as it is done (None: silent).

    Returns:
        The :class:`Selection`, candidates ranked: suitable ones first, each group by score.

    Raises:
        ModelTaskMismatchError: The model was trained for another task.
        ModelFileError: A bad model file.
        PipelineError: No candidates.
    """
    from toolanalogy_reasoner.ground_truth import library_objects

    selector = Selector(model, task=task, method=method, complete=complete, vlm=vlm,
                        n_points=n_points, fit_config=fit_config)
    names = list(objects) if objects is not None else library_objects(selector.task)
    if not names:
        raise PipelineError(f"no candidate objects for task {selector.task!r}; pass "
                            "objects=[...] or register library objects for the task")
    reports = []
    for name in names:
        report = selector.assess(name, seed=seed)
        reports.append(report)
        if log is not None:
            log(f"{name}: {report.explanation}")
    notes = []
    if selector.vlm_skip is not None and any(r.second_opinion for r in reports):
        notes.append(f"VLM second opinion skipped for hollow-looking objects: "
                     f"{selector.vlm_skip}")
    ranked = rank_candidates(reports)
    return Selection(task=selector.task, source_tool=selector.model.source_tool,
                     candidates=tuple(ranked), notes=tuple(notes))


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
    import toolanalogy_envs as te
    from toolanalogy_envs import make_tool

    env_id = _env_id(selection.task)
    attempts = []
    for report in selection.suitable[:max_attempts]:
        real = make_tool(report.name)
        pos, rot = _object_pose(selection.task, real, report.observation_seed)
        local = {k: rot.T @ (np.asarray(v) - pos) for k, v in report.keypoints.items()}
        tool = dataclasses.replace(real, name=f"{report.name}[transferred]", keypoints=local,
                                   assembly=None, metadata={})
        run_seeds = tuple(seeds) if seeds is not None else (report.observation_seed,)
        results = [te.rollout(env_id, tool, seed=s) for s in run_seeds]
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


# ============================================================================= training
@dataclasses.dataclass(frozen=True)
class TrainResult:
    """What :func:`train` produced.

    Attributes:
        model: The :class:`~toolanalogy_reasoner.discovery.CausalModel`.
        model_path: Where ``model.json`` was written (None if not written).
        plot_path: Where the sensitivity plot was written (None if not written).
        suggestion: The suggester's :class:`~toolanalogy_reasoner.suggest.Suggestion`.
        counterfactuals: The one-feature-at-a-time counterfactual tools.
        refined: Counterfactuals added by the boundary refinement.
        joint: The joint-grid counterfactuals.
        n_run: Rollouts simulated by this call.
        n_skipped: Rollouts found in the store.
        timings: Wall time per stage [s] (``suggest``, ``counterfactuals``, ``sweep``,
            ``refine``, ``joint``, ``discovery``, ``write``, ``total``).
    """

    model: Any
    model_path: pathlib.Path | None
    plot_path: pathlib.Path | None
    suggestion: Any
    counterfactuals: Any
    refined: tuple[Any, ...]
    joint: tuple[Any, ...]
    n_run: int
    n_skipped: int
    timings: Mapping[str, float]

    @property
    def n_tools(self) -> int:
        """Counterfactual tools simulated (source, sweep, refinement and joint settings)."""
        return 1 + self.counterfactuals.n_tools + len(self.refined) + len(self.joint)


class _Runner:
    """Runs tools on every seed through the sweep runner and keeps their success counts."""

    def __init__(self, env_id: str, seeds: Sequence[int], store: Any, executor: Any,
                 rollout_fn: Callable[..., Any] | None, code_version: str | None,
                 progress: bool) -> None:
        self.env_id, self.seeds, self.store, self.executor = env_id, list(seeds), store, executor
        self.rollout_fn, self.code_version, self.progress = rollout_fn, code_version, progress
        self.outcomes: dict[str, dict[int, bool]] = {}  # tool hash -> {seed: success}
        self.n_run = self.n_skipped = 0
        self.seconds = 0.0

    def run(self, tools: Iterable[Any]) -> None:
        """Simulate every tool not yet known on every seed (the store skips finished ones)."""
        from toolanalogy_reasoner.sweeps import grid, run_sweep

        todo = {t.content_hash: t for t in tools if t.content_hash not in self.outcomes}
        if not todo:
            return
        start = time.perf_counter()
        jobs = grid([self.env_id], list(todo.values()), seeds=self.seeds)
        result = run_sweep(jobs, self.store, self.executor, rollout_fn=self.rollout_fn,
                           code_version=self.code_version, progress=self.progress)
        for row in result.rows:
            self.outcomes.setdefault(row.tool_hash, {})[int(row.seed)] = bool(row.success)
        self.n_run += result.n_run
        self.n_skipped += result.n_skipped
        self.seconds += time.perf_counter() - start

    def row(self, tool: Any) -> np.ndarray:
        """Outcomes (s,) of a tool on the seeds: 1 success, 0 failure, NaN not run."""
        got = self.outcomes.get(tool.content_hash, {})
        return np.array([float(got[s]) if s in got else np.nan for s in self.seeds])


@dataclasses.dataclass
class _FeatureData:
    """One feature's counterfactuals so far (sweep and refinement), ordered by slider."""

    feature: Any
    points: list[Any]  # Counterfactual

    def sorted_points(self) -> list[Any]:
        return sorted(self.points, key=lambda c: c.slider)

    def curve(self, runner: _Runner, source: Any) -> Any:
        from toolanalogy_reasoner.discovery.stats import SuccessCurve

        pts = self.sorted_points()
        f = self.feature
        return SuccessCurve(
            feature=f.name, values=np.array([c.value for c in pts]),
            outcomes=np.array([runner.row(c.tool) for c in pts]), source_value=f.source,
            source_outcomes=runner.row(source), sliders=np.array([c.slider for c in pts]),
            unit=f.unit, kind=f.kind)


def _tested_sliders(data: _FeatureData) -> list[float]:
    """Every slider tested for a feature, the source's 0 included, ascending."""
    return sorted({0.0, *(float(c.slider) for c in data.points)})


def _bisections(data: _FeatureData, rng_: Any) -> list[float]:
    """Sliders halfway between each end of a working range and the first tested setting beyond
    it (which failed); none on a side where the range reaches the last tested setting."""
    if rng_ is None or rng_.lo_slider is None or rng_.hi_slider is None:
        return []
    tested = _tested_sliders(data)
    out = []
    below = [s for s in tested if s < rng_.lo_slider - 1e-12]
    if below and not rng_.low_open:
        out.append(0.5 * (below[-1] + rng_.lo_slider))
    above = [s for s in tested if s > rng_.hi_slider + 1e-12]
    if above and not rng_.high_open:
        out.append(0.5 * (rng_.hi_slider + above[0]))
    return [float(s) for s in out if abs(s) > 1e-9]


def _joint_levels(data: _FeatureData, rng_: Any) -> list[float]:
    """A causal feature's joint-grid sliders: its tested settings inside the working range
    (the source's 0 included) and the first tested setting beyond each end."""
    tested = _tested_sliders(data)
    if rng_ is None or rng_.lo_slider is None or rng_.hi_slider is None:
        return [0.0]
    i = tested.index(min(tested, key=lambda s: abs(s - rng_.lo_slider)))
    j = tested.index(min(tested, key=lambda s: abs(s - rng_.hi_slider)))
    return tested[max(i - 1, 0):j + 2]


def train(
    task: str,
    *,
    suggester: Any = "offline",
    seeds: int = 10,
    out: str | pathlib.Path | None = None,
    store: Any = None,
    executor: Any = None,
    workers: int | None = None,
    n_values: int = 10,
    refine_steps: int = DEFAULT_REFINE_STEPS,
    joint_cap: int = DEFAULT_JOINT_CAP,
    seed: int = 0,
    alpha: float = 0.05,
    threshold: float = 0.5,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
    rollout_fn: Callable[..., Any] | None = None,
) -> TrainResult:
    """Discover which features of the task's source tool cause success, and write the model.

    Stages (each logged through ``log``):

    1. **Suggest** features (``suggester``: ``"offline"``, ``"vlm"`` or a suggester object).
    2. **Counterfactuals**: ``n_values`` edits per feature
       (:func:`~toolanalogy_reasoner.counterfactuals.generate_counterfactuals`).
    3. **Sweep**: the source and every counterfactual on seeds ``0..seeds-1`` through
       :func:`~toolanalogy_reasoner.sweeps.run_sweep` (resumable: finished rollouts come from
       ``store``).
    4. **Discovery**: a seed-stratified permutation test per feature with a Holm correction
       (:func:`~toolanalogy_reasoner.discovery.stats.discover`), then each causal feature's
       working range (:func:`~toolanalogy_reasoner.discovery.ranges.working_range`).
    5. **Refinement**: ``refine_steps`` rounds of bisection between each end of a causal
       working range and the first failing setting beyond it, so the range's ends (and the
       boundary tools) are known to a quarter of a sweep step with the default 2 rounds.
       The curves, tests and ranges are recomputed after every round.
    6. **Joint grid** over the causal geometric and physical features, on their working
       levels plus the first failing level beyond each end, capped at ``joint_cap`` settings
       (:func:`~toolanalogy_reasoner.discovery.ranges.joint_grid`); its conditional success
       table goes into the model.
    7. **Write** ``out`` (``model.json``) and the sensitivity plot next to it
       (``<stem>_sensitivity.png``).

    Args:
        task: ``"pull"``, ``"scoop"``, ``"reach"`` or their env ids.
        suggester: Suggester kind or object.
        seeds: Rollouts per counterfactual (seeds 0..seeds-1).
        out: Path of the model file; None writes nothing.
        store: Result store path or :class:`~toolanalogy_reasoner.sweeps.ResultStore`;
            default ``~/.cache/toolanalogy/sweeps.sqlite``.
        executor: Where rollouts run; default a local process pool of ``workers``.
        workers: Worker processes (default all CPUs; 0 runs in this process).
        n_values: Edit values per feature.
        refine_steps: Bisection rounds per working-range boundary (0: none).
        joint_cap: Most joint-grid settings (0: no joint grid).
        seed: Seed of the permutation test's and the joint-grid sampler's Generators.
        alpha: Family-wise significance level of the causal tests.
        threshold: Success rate at which a counterfactual counts as working.
        progress: Show progress bars.
        log: Called with one line per stage (None: silent).
        rollout_fn: Rollout function for the sweeps (default ``toolanalogy_envs.rollout``).

    Returns:
        The :class:`TrainResult`.

    Raises:
        EndpointNotConfiguredError: ``suggester="vlm"`` without an endpoint (the message names
            the environment variables), before anything is simulated.
        PipelineError: Bad arguments.
    """
    from toolanalogy_envs import make_tool
    from toolanalogy_reasoner.counterfactuals import generate_counterfactuals, make_counterfactual
    from toolanalogy_reasoner.discovery.ranges import joint_grid
    from toolanalogy_reasoner.ground_truth import DEFAULT_STORE
    from toolanalogy_reasoner.suggest import make_suggester

    say = log or (lambda _line: None)
    started = time.perf_counter()
    timings: dict[str, float] = {}
    task = _task_name(task)
    env_id = _env_id(task)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 2:
        raise PipelineError(f"seeds must be an integer >= 2 (the causal test compares seeds), "
                            f"got {seeds!r}")
    if isinstance(joint_cap, bool) or not isinstance(joint_cap, int) or joint_cap < 0:
        raise PipelineError(f"joint_cap must be an integer >= 0, got {joint_cap!r}")
    if isinstance(refine_steps, bool) or not isinstance(refine_steps, int) or refine_steps < 0:
        raise PipelineError(f"refine_steps must be an integer >= 0, got {refine_steps!r}")
    kind = suggester if isinstance(suggester, str) else None
    suggester_obj = make_suggester(kind) if kind is not None else suggester  # fails fast (vlm)

    t0 = time.perf_counter()
    source = make_tool(_source_name(task))
    suggestion = suggester_obj.suggest(task, source)
    timings["suggest"] = time.perf_counter() - t0
    say(f"suggest ({suggestion.suggester}): {', '.join(suggestion.final)}")

    t0 = time.perf_counter()
    cfs = generate_counterfactuals(source, suggestion, n_values=n_values)
    timings["counterfactuals"] = time.perf_counter() - t0
    say(f"counterfactuals: {cfs.n_tools} tools over {len(cfs.features)} features; "
        f"uneditable {len(cfs.uneditable)}/{cfs.n_suggested} ({cfs.uneditable_rate:.0%})")

    store = DEFAULT_STORE if store is None else store
    if not hasattr(store, "done_keys"):
        pathlib.Path(store).expanduser().parent.mkdir(parents=True, exist_ok=True)
    code_version = task_code_version(task) if rollout_fn is None else None
    with contextlib.ExitStack() as stack:
        if executor is None:
            executor = stack.enter_context(executor_for(workers))
        runner = _Runner(env_id, range(seeds), store, executor, rollout_fn, code_version,
                         progress)
        runner.run(cfs.tools())
        timings["sweep"] = runner.seconds
        say(f"sweep: {len(cfs.tools())} tools x {seeds} seeds ({runner.n_run} run, "
            f"{runner.n_skipped} from the store) in {runner.seconds:.1f} s")

        data = {f.name: _FeatureData(f.feature, list(f.counterfactuals)) for f in cfs.features}
        table = {name: d.feature for name, d in data.items()}
        rng_seed = int(seed)

        def analyse() -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
            from toolanalogy_reasoner.discovery.ranges import working_range
            from toolanalogy_reasoner.discovery.stats import discover

            curves = {n: d.curve(runner, source) for n, d in data.items()}
            tests = discover(curves, alpha=alpha, rng=np.random.default_rng(rng_seed))
            ranges = {n: working_range(c, threshold=threshold) for n, c in curves.items()}
            return curves, tests, ranges

        t0 = time.perf_counter()
        curves, tests, ranges = analyse()
        timings["discovery"] = time.perf_counter() - t0

        refined: list[Any] = []
        t_refine = time.perf_counter()
        for step in range(refine_steps):
            new = []
            for name, d in data.items():
                if not tests[name].causal:
                    continue
                for slider in _bisections(d, ranges[name]):
                    try:
                        cf = make_counterfactual(source, {name: slider}, features=table,
                                                 role="refine")
                    except ReasonerError:
                        continue
                    new.append(cf)
            if not new:
                break
            runner.run(cf.tool for cf in new)
            for cf in new:
                data[cf.feature].points.append(cf)
            refined += new
            t0 = time.perf_counter()
            curves, tests, ranges = analyse()
            timings["discovery"] += time.perf_counter() - t0
            say(f"refine {step + 1}/{refine_steps}: {len(new)} boundary tools")
        timings["refine"] = time.perf_counter() - t_refine

        t_joint = time.perf_counter()
        causal = [n for n in data if tests[n].causal and ranges[n] is not None]
        joint: list[Any] = []
        grid = None
        n_refused = 0
        if joint_cap and len(causal) >= 2:
            levels = [_joint_levels(data[n], ranges[n]) for n in causal]
            # Oversample the (randomly ordered) design and keep the first joint_cap settings the
            # editor can realise: some combinations are not (a top-area edit rescales the
            # footprint another feature sets), and they would otherwise shrink the sample.
            grid = joint_grid(causal, levels, cap=_JOINT_OVERSAMPLE * joint_cap + 1,
                              rng=np.random.default_rng(rng_seed + 1), include_source=True)
            for combo in grid.combos():
                if len(joint) >= joint_cap:
                    break
                moved = {k: v for k, v in combo.items() if abs(v) > 1e-12}
                if len(moved) < 2:
                    continue  # the source or a one-feature edit: already simulated
                try:
                    joint.append(make_counterfactual(source, moved, features=table,
                                                     role="joint"))
                except ReasonerError:
                    n_refused += 1
            runner.run(cf.tool for cf in joint)
            say(f"joint grid: {len(joint)} settings over {', '.join(causal)} "
                f"(full grid {grid.full_size}, cap {joint_cap}; {n_refused} combinations the "
                "editor cannot realise skipped)")
        timings["joint"] = time.perf_counter() - t_joint

    t0 = time.perf_counter()
    timings["total"] = time.perf_counter() - started  # updated once the files are written
    model = _build_model(task, source, suggestion, cfs, data, curves, tests, ranges, refined,
                         joint, grid, runner, threshold, timings,
                         {"cap": joint_cap, "n_infeasible": n_refused})
    model_path = plot_path = None
    if out is not None:
        model_path, plot_path = _write_model(model, curves, tests, ranges, out, started)
        say(f"wrote {model_path} and {plot_path}")
    timings.update(model.meta["timings"])
    timings["write"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - started
    model.meta["timings"] = dict(timings)
    return TrainResult(model=model, model_path=model_path, plot_path=plot_path,
                       suggestion=suggestion, counterfactuals=cfs, refined=tuple(refined),
                       joint=tuple(joint), n_run=runner.n_run, n_skipped=runner.n_skipped,
                       timings=dict(timings))


def _joint_table(joint: Sequence[Any], runner: _Runner, ranges: Mapping[str, Any],
                 table: Mapping[str, Any], threshold: float) -> dict[str, Any]:
    """The joint grid's conditional success table and how well the range rule predicts it.

    Returns a JSON-ready dict:

    * ``rows``: per setting its sliders, values [unit], successes, rate, whether every value
      lies in its working range (the classifier's rule) and whether the setting worked;
    * ``conditional``: per causal feature and level, the success rate over the settings at
      that level (``P(success | feature = level)``), and over those whose other features lie
      in their working ranges (``P(success | feature = level, others in range)``), which is
      where interactions show;
    * ``rule``: counts of agreement between the rule and the simulated outcome.
    """
    rows = []
    for cf in joint:
        outcomes = runner.row(cf.tool)
        valid = outcomes[~np.isnan(outcomes)]
        rate = float(valid.mean()) if len(valid) else math.nan
        values = {f: float(table[f].value(s)) for f, s in cf.sliders.items()}
        inside = {f: bool(ranges.get(f) is not None and ranges[f].contains(v))
                  for f, v in values.items()}
        rows.append({"sliders": dict(cf.sliders), "values": values, "tool": cf.tool.name,
                     "n": int(len(valid)), "n_success": int(valid.sum()), "success_rate": rate,
                     "in_range": inside, "predicted_working": all(inside.values()),
                     "working": bool(rate >= threshold)})
    conditional: dict[str, list[dict[str, Any]]] = {}
    features = sorted({f for r in rows for f in r["sliders"]})
    for f in features:
        levels = sorted({r["sliders"][f] for r in rows if f in r["sliders"]})
        entries = []
        for level in levels:
            at = [r for r in rows if f in r["sliders"] and math.isclose(r["sliders"][f], level)]
            others = [r for r in at if all(v for g, v in r["in_range"].items() if g != f)]
            entries.append({
                "slider": level, "value": float(table[f].value(level)),
                "in_range": bool(at[0]["in_range"][f]), "n_settings": len(at),
                "success_rate": _pooled(at), "n_settings_others_in_range": len(others),
                "success_rate_others_in_range": _pooled(others)})
        conditional[f] = entries
    agree = sum(r["predicted_working"] == r["working"] for r in rows)
    rule = {"n_settings": len(rows), "agree": agree,
            "agreement": agree / len(rows) if rows else None,
            "false_accepts": sum(r["predicted_working"] and not r["working"] for r in rows),
            "false_rejects": sum(r["working"] and not r["predicted_working"] for r in rows)}
    return {"rows": rows, "conditional": conditional, "rule": rule}


def _pooled(rows: Sequence[Mapping[str, Any]]) -> float | None:
    n = sum(r["n"] for r in rows)
    return sum(r["n_success"] for r in rows) / n if n else None


def _build_model(task: str, source: Any, suggestion: Any, cfs: Any,
                 data: Mapping[str, _FeatureData], curves: Mapping[str, Any],
                 tests: Mapping[str, Any], ranges: Mapping[str, Any], refined: Sequence[Any],
                 joint: Sequence[Any], grid: Any, runner: _Runner, threshold: float,
                 timings: Mapping[str, float], joint_info: Mapping[str, Any]) -> Any:
    """The :class:`~toolanalogy_reasoner.discovery.CausalModel` of a training run."""
    from toolanalogy_reasoner.discovery import CausalModel, feature_record
    from toolanalogy_reasoner.discovery.stats import TEST_NAME

    table = {name: d.feature for name, d in data.items()}
    by_slider = {name: {round(c.slider, 9): c for c in d.points} for name, d in data.items()}
    records = []
    for name, d in data.items():
        f, test, wrange = d.feature, tests[name], ranges[name]
        extra = {"part": f.part, "operation": f.operation, "description": f.description,
                 "edit_range": [f.lo, f.hi], "sliders": [float(s) for s in curves[name].sliders],
                 "n_seeds": len(runner.seeds), "noise_floor": test.noise_floor,
                 "alpha": test.alpha, "max_drop": test.max_drop, "max_rise": test.max_rise,
                 "source_success_rate": test.source_rate,
                 "suggested_as": cfs.feature(name).suggested_as,
                 "refined_sliders": sorted(c.slider for c in d.points if c.role == "refine")}
        rec = feature_record(curves[name], test, wrange, extra=extra)
        if rec.boundary_tools:
            tools = {}
            for side, bound in rec.boundary_tools.items():
                cf = by_slider[name].get(round(float(bound["slider"]), 9))
                tools[side] = {**bound, "tool": cf.tool.name if cf is not None else source.name}
            rec = dataclasses.replace(rec, boundary_tools=tools)
        records.append(rec)
    joint_json: dict[str, Any] | None = None
    if grid is not None:
        joint_json = {"features": list(grid.features), "full_size": grid.full_size,
                      "sampled": grid.sampled, "n_settings": len(joint), **joint_info,
                      **_joint_table(joint, runner, ranges, table, threshold)}
    meta = {
        "env_id": _env_id(task),
        "source_success_rate": float(np.nanmean(runner.row(source))),
        "seeds": list(runner.seeds), "threshold": threshold,
        "test": TEST_NAME, "correction": "holm",
        "n_permutations": next(iter(tests.values())).n_permutations if tests else None,
        "suggestion": {"suggester": suggestion.suggester, "final": list(suggestion.final),
                       "uses_model": suggestion.uses_model, "notes": list(suggestion.notes)},
        "counterfactuals": {
            "n_values": len(cfs.sliders), "sliders": list(cfs.sliders),
            "n_suggested": cfs.n_suggested, "n_editable": len(cfs.features),
            "n_uneditable": len(cfs.uneditable), "uneditable_rate": cfs.uneditable_rate,
            "uneditable": [u.to_json() for u in cfs.uneditable],
            "n_refused_values": cfs.n_refused_values,
            "n_sweep_tools": cfs.n_tools, "n_refine_tools": len(refined),
            "n_joint_tools": len(joint),
            "n_tools": 1 + cfs.n_tools + len(refined) + len(joint)},
        "joint_grid": joint_json,
        "rollouts": {"run": runner.n_run, "from_store": runner.n_skipped,
                     "code_version": runner.code_version},
        "timings": dict(timings),
    }
    return CausalModel(task=task, source_tool=source.name, suggester=suggestion.suggester,
                       features=tuple(records), meta=meta)


def plot_path_for(model_path: str | pathlib.Path) -> pathlib.Path:
    """Where :func:`train` puts the sensitivity plot of a model file: ``<stem>_sensitivity.png``."""
    path = pathlib.Path(model_path)
    return path.with_name(f"{path.stem}_sensitivity.png")


def _write_model(model: Any, curves: Mapping[str, Any], tests: Mapping[str, Any],
                 ranges: Mapping[str, Any], out: str | pathlib.Path, started: float,
                 ) -> tuple[pathlib.Path, pathlib.Path]:
    """Draw the plot, then write the model with the final timings (total included)."""
    from toolanalogy_reasoner.discovery import plot_sensitivity, write_model

    path = pathlib.Path(out)
    plot = plot_sensitivity(curves, plot_path_for(path), tests=tests, ranges=ranges,
                            threshold=float(model.meta.get("threshold", 0.5)),
                            title=f"{model.task}: success rate per feature edit "
                                  f"({model.source_tool}, {len(model.meta['seeds'])} seeds, "
                                  f"suggester {model.suggester})")
    model.meta["plot"] = plot.name
    timings = dict(model.meta["timings"])
    timings["write"] = time.perf_counter() - started - timings["total"]
    timings["total"] = time.perf_counter() - started
    model.meta["timings"] = timings
    return write_model(model, path), plot


def model_summary(model: Any) -> str:
    """A fixed-width table of a causal model: per feature, causal, effect, p, working range."""
    from toolanalogy_reasoner.classify.chamfer import format_range, format_value

    header = ("feature", "kind", "causal", "effect", "p-value", "working range", "source")
    rows = [header]
    for f in model.features:
        src = f.extra.get("source_value")
        wr = "-"
        if f.working_range is not None:
            wr = format_range(*f.working_range, f.unit)
            opened = f.extra.get("range_open") or [False, False]
            if all(opened):
                wr += " (whole edit range)"
            elif opened[0]:
                wr += " (to the lowest edit)"
            elif opened[1]:
                wr += " (to the highest edit)"
        rows.append((f.name, f.kind, "yes" if f.causal else "no",
                     "-" if f.effect is None else f"{f.effect:.2f}",
                     "-" if f.p_value is None else f"{f.p_value:.2g}", wr,
                     "-" if src is None else format_value(float(src), f.unit)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    n_causal = sum(f.causal for f in model.features)
    head = (f"{model.task}: {n_causal} of {len(model.features)} features causal (source tool "
            f"{model.source_tool}, suggester {model.suggester})")
    meta = model.meta
    tail = []
    cf = meta.get("counterfactuals") or {}
    if cf:
        tail.append(f"counterfactuals: {cf.get('n_tools')} tools ({cf.get('n_sweep_tools')} "
                    f"one-at-a-time, {cf.get('n_refine_tools')} boundary refinements, "
                    f"{cf.get('n_joint_tools')} joint); uneditable features "
                    f"{cf.get('n_uneditable')}/{cf.get('n_suggested')} "
                    f"({(cf.get('uneditable_rate') or 0):.0%})")
    joint = meta.get("joint_grid") or {}
    rule = joint.get("rule") or {}
    if rule.get("n_settings"):
        tail.append(f"joint grid: the working-range rule predicts {rule['agree']}/"
                    f"{rule['n_settings']} settings ({rule['false_accepts']} false accepts, "
                    f"{rule['false_rejects']} false rejects)")
    return "\n".join([head, *lines, *tail])
