"""Selection: observe, weigh and classify candidate objects against a causal model, then rank.

Per object (:meth:`Selector.assess`): one depth view in the task scene, optionally completed
by symmetry; the Chamfer fit of the source tool's causal sliders; the keypoints transferred to
the observed cloud; when mass is causal, a lift at the transferred grasp point and a mass from
the joint torques (or the mass the candidate's file states); the decision
(:mod:`toolanalogy_reasoner.classify.decision`). An object that looks hollow gets the VLM
boundary classifier's verdict as a second opinion when an endpoint is configured.

The boundary is structural: :meth:`Selector.assess` takes a candidate's scene handle
(:class:`~toolanalogy_reasoner.perception.CandidateScene`), never a Tool, and reads from it only
depth frames, lift logs, its label and a stated mass. :func:`select`, the caller, builds the
handles from library names, tool files, mesh files or Tools
(:func:`~toolanalogy_reasoner.candidates.candidate_scenes`). Sensing is realistic by default
(:mod:`~toolanalogy_reasoner.perception.sensors`); ``ideal_sensing=True`` reproduces the
simulator's exact signals and privileged read-outs used before.
"""

from __future__ import annotations

import pathlib
import time
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np
import trimesh

from toolanalogy_envs import make_tool
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.candidates import candidate_scenes
from toolanalogy_reasoner.classify.chamfer import (
    ChamferClassifier,
    Classification,
    FitConfig,
    FitResult,
)
from toolanalogy_reasoner.classify.decision import (
    Decision,
    Estimate,
    LowerBound,
    Measured,
    second_opinion,
    second_opinion_skipped,
)
from toolanalogy_reasoner.classify.success_model import model_rule
from toolanalogy_reasoner.classify.vlm_boundary import VLMBoundaryClassifier
from toolanalogy_reasoner.discovery import CausalModel
from toolanalogy_reasoner.editing import edit, feature_table
from toolanalogy_reasoner.errors import PipelineError
from toolanalogy_reasoner.geometry import as_cloud, invert
from toolanalogy_reasoner.ground_truth import library_objects
from toolanalogy_reasoner.perception import (
    IDEAL,
    REALISTIC,
    CandidateScene,
    ObjectNotObservedError,
    Observation,
    Sensing,
    complete_symmetric,
    observe,
    observe_object,
)
from toolanalogy_reasoner.perception.lift import weigh
from toolanalogy_reasoner.pipeline.models import load_model
from toolanalogy_reasoner.pipeline.results import CandidateReport, Selection
from toolanalogy_reasoner.ranking import rank_candidates
from toolanalogy_reasoner.tasks import lookup_task
from toolanalogy_reasoner.transfer import place_keypoints
from toolanalogy_reasoner.vlm.client import (
    ENV_BASE_URL,
    ENV_MODEL,
    EndpointNotConfiguredError,
    VLMClient,
)

__all__ = [
    "DEFAULT_METHOD",
    "HOLLOW_FRACTION",
    "Selector",
    "classify_points",
    "default_fit_config",
    "hollow_fraction",
    "select",
]

DEFAULT_METHOD = "sequential"
"""The Chamfer optimiser `select` uses unless told otherwise: the paper's per-feature search
(multi-started and refined), which recovers values far better than the fast lattice."""

HOLLOW_FRACTION = 0.10  # share of observed points inside the fitted solid that marks "hollow"
_HOLLOW_DEPTH = 0.01  # [m] how far inside the fitted solid a point must lie to count

#: The VLM second opinion: ``"auto"`` (the configured endpoint, if any), a client, or None.
VLMChoice = Literal["auto"] | VLMClient | None
ModelLike = CausalModel | str | pathlib.Path


def default_fit_config(task: str) -> FitConfig:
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

    Every task fits the model's non-causal geometric features too, as nuisance sliders
    (``nuisance=True``; reach has none). Measured on development draws of the ablation's
    generator (seed 7001; non-causal sliders uniform over their edit range), from one view
    and a lift each: on 60 scoop objects the median error of the bowl curvature fell from 1.00
    to 0.44 sweep steps and those of the other causal features by a third to a half, verdicts
    right 66.7 -> 70.0 % (CPU per object 5.2 -> 7.7 s); on 40 pull objects the medians fell
    slightly (shaft length 0.22 -> 0.17 steps), verdicts right 90.0 -> 87.5 % (one object;
    5.3 -> 6.2 s).

    Raises:
        UnknownTaskError: An unknown task (a :class:`PipelineError`).
    """
    if lookup_task(task).name == "reach":
        return FitConfig(foreshortening=False, nuisance=True)
    return FitConfig(nuisance=True)


def classifier_for(model: CausalModel, config: FitConfig | None = None) -> ChamferClassifier:
    """The Chamfer classifier of a model, with the task's fit settings unless given, deciding
    with the rule the model file names as its default (:func:`model_rule`)."""
    source = make_tool(model.source_tool)
    config = default_fit_config(model.task) if config is None else config
    return ChamferClassifier.from_model(model, source, config=config, rule=model_rule(model))


def classify_points(
    model: ModelLike,
    points: np.ndarray,
    *,
    mass: float | Estimate | None = None,
    camera: Sequence[float] | None = None,
    completed: bool = False,
    method: str = "sequential",
    name: str | None = None,
    classifier: ChamferClassifier | None = None,
    support_height: float | None = None,
    visibility: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Classification:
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
    cloud = as_cloud(points, f"point cloud of {name}" if name else "observed point cloud")
    if classifier is None:
        classifier = classifier_for(load_model(model))
    return classifier.classify(cloud, mass=mass, camera=camera, completed=completed,
                               method=method, name=name, support_height=support_height,
                               visibility=visibility)


def hollow_fraction(fitted_tool: Tool, transform: np.ndarray, points: np.ndarray, *,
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


def _vlm_client(vlm: VLMChoice | Literal[False]) -> tuple[VLMClient | None, str | None]:
    """``(client, None)``, or ``(None, why the second opinion is skipped)``."""
    if vlm is False or vlm is None:
        return None, "the VLM second opinion is disabled"
    if vlm != "auto":
        return vlm, None
    try:
        return VLMClient.from_env(), None
    except EndpointNotConfiguredError:
        return None, (f"no VLM endpoint is configured (set {ENV_BASE_URL} and {ENV_MODEL} to "
                      "ask one)")


def _boundary_clouds(model: CausalModel, task: str, seed: int, features: Sequence[str],
                     n_points: int, sensing: Sensing
                     ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Observed clouds (n, 3) [m] of each causal feature's smallest and largest working tool."""
    source = make_tool(model.source_tool)
    table = feature_table(source, [f.name for f in model.features])
    out = {}
    for rec in model.features:
        if rec.name not in features or not rec.boundary_tools:
            continue
        clouds = []
        for side in ("low", "high"):
            slider = rec.boundary_tools[side]["slider"]
            tool = edit(source, {table[rec.name]: float(slider)})
            clouds.append(observe_object(task, tool, seed=seed, n_points=n_points,
                                         sensing=sensing).points)
        out[rec.name] = (clouds[0], clouds[1])
    return out


def _mass_estimate(weighed: dict[str, Any]) -> Estimate:
    """What the weighing tells the decision rule.

    A full reading is a measurement. When the lift could not hold the object steadily (or a
    joint saturated, or the grasp missed), the torques give only a lower bound: it is checked
    as "at least" (above the range it rejects for certain, below the range's low end it proves
    nothing, and mass stays unchecked). It never rejects for being too light: a failed weighing
    lift is weak evidence about the task (measured on held-out sticks that the weighing could
    not lift and the task could use).
    """
    if not weighed["lower_bound"]:
        return Measured(float(weighed["kg"]))
    if "error" in weighed:
        why = weighed.get("why", "the transferred grasp point is off the object, so it was "
                                 "not lifted")
    elif weighed["saturated"]:
        why = "a joint reached its torque limit while lifting it"
    else:
        why = ("the arm could not lift it steadily, neither near the middle of what it saw nor "
               "at the transferred grasp point")
    return LowerBound(float(weighed["kg"]), why=why, source="weighing")


class Selector:
    """Observes, weighs and classifies candidate objects against one causal model.

    Build it once per model (it prepares the classifier's starts, and for ``"fast"`` its
    lattice, once), then call :meth:`assess` per object. :func:`select` is the loop over a
    task's library.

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

    def __init__(self, model: ModelLike, *, task: str | None = None,
                 method: str = DEFAULT_METHOD, complete: bool = False, vlm: VLMChoice = "auto",
                 n_points: int = 2048, fit_config: FitConfig | None = None) -> None:
        self.model = load_model(model, task=task)
        self.task = self.model.task
        self.method, self.complete, self.n_points = method, bool(complete), int(n_points)
        self.classifier = classifier_for(self.model, fit_config)
        if self.method == "fast":
            self.classifier.prepare()  # the lattice; the sequential search never uses it
        else:
            self.classifier.start_nodes()
        self.by_name = {f.name: f for f in self.model.features}
        self.mass_feature = next((f.name for f in self.model.features
                                  if f.causal and f.kind == "physical" and f.unit == "kg"), None)
        self.geometric_causal = [f.name for f in self.model.features
                                 if f.causal and f.kind == "geometric"]
        self.client, self.vlm_skip = _vlm_client(vlm)

    def assess(self, scene: CandidateScene, *, seed: int = 0,
               name: str | None = None) -> CandidateReport:
        """Observe, weigh and classify one candidate through its scene handle.

        Args:
            scene: The candidate's :class:`~toolanalogy_reasoner.perception.CandidateScene`
                (build it with :func:`~toolanalogy_reasoner.candidates.candidate_scene`); the
                reasoner sees its depth frames, lift logs, label and stated mass, nothing else.
            seed: Scene seed (where the task puts the object when it is observed and weighed).
            name: Display name (default the handle's label).

        Returns:
            The :class:`CandidateReport`; a candidate the camera did not see is reported as
            not observed (rejected, ranked last) rather than raised.

        Raises:
            PipelineError: ``scene`` is not a scene handle (a Tool or a name: build a handle).
        """
        if not isinstance(scene, CandidateScene):
            raise PipelineError(
                f"Selector.assess takes a candidate's scene handle, not a "
                f"{type(scene).__name__}; build one with toolanalogy_reasoner.candidates."
                "candidate_scene(obj, task) (obj: a library name, a tool or mesh file, a Tool)")
        seconds: dict[str, float] = {}
        t0 = time.perf_counter()
        name = name or scene.label
        try:
            obs = observe(scene, seed=seed, n_points=self.n_points)
        except ObjectNotObservedError as exc:
            seconds["observe"] = time.perf_counter() - t0
            return CandidateReport.not_observed(name, str(exc), seed=seed, seconds=seconds)
        cloud = complete_symmetric(obs).points if self.complete else obs.points
        seconds["observe"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        # No depth-image occlusion test (visibility=...): measured on the 30 held-out sticks
        # it left 4 values over a sweep step, one 12 steps off: with model surface behind what
        # the camera saw left uncounted, a 4 cm blade folds out of sight behind the shaft and
        # the search stops there although the true tool scores better (against 0 of 30 with
        # back-face culling and foreshortening).
        result = classify_points(self.model, cloud, camera=obs.camera.position,
                                 completed=self.complete, method=self.method, name=name,
                                 classifier=self.classifier, support_height=obs.support_height)
        keypoints = place_keypoints(result.fitted_tool, result.transform, obs.points)
        seconds["classify"] = time.perf_counter() - t0
        weighed = None
        if self.mass_feature is not None:
            weighed = self._weigh(scene, seed, keypoints, seconds)
            t0 = time.perf_counter()
            fit = FitResult(dict(result.sliders), result.fitted_tool, result.transform,
                            result.chamfer, result.seconds, 0, 0, result.method)
            result = self.classifier.decide(fit, mass=_mass_estimate(weighed), name=name)
            seconds["classify"] += time.perf_counter() - t0
        hollow = hollow_fraction(result.fitted_tool, result.transform, obs.points)
        decision, opinion = self._second_opinion(result.decision, hollow, obs, seed, seconds,
                                                 scene.sensing)
        return CandidateReport(
            name=name, suitable=decision.suitable, score=float(decision.margin),
            explanation=decision.explanation, inferred=dict(decision.inferred),
            deciding_feature=decision.deciding_feature, chamfer=result.chamfer,
            hollow_fraction=hollow, second_opinion=opinion, mass=weighed,
            keypoints=keypoints, classification=result, observation_seed=int(seed),
            seconds=seconds)

    def _weigh(self, scene: CandidateScene, seed: int, keypoints: dict[str, np.ndarray],
               seconds: dict[str, float]) -> dict[str, Any]:
        """The candidate's mass as JSON (``kg``, ``lower_bound``, ``saturated``, ``lifted``;
        ``declared`` when its file states it; ``error`` when it could not be lifted): the
        stated mass, or a lift at its transferred grasp point."""
        t0 = time.perf_counter()
        if scene.declared_mass is not None:
            seconds["weigh"] = 0.0
            return {"kg": float(scene.declared_mass), "lower_bound": False,
                    "saturated": False, "lifted": False, "declared": True}
        try:
            est = weigh(scene, seed=seed, grasp_point=keypoints["grasp"])
            weighed: dict[str, Any] = {"kg": est.kg, "lower_bound": est.lower_bound,
                                       "saturated": est.saturated, "lifted": est.lifted}
        except ToolAnalogyError as exc:  # the grasp point is off the object: no lift
            weighed = {"kg": 0.0, "lower_bound": True, "saturated": False, "lifted": False,
                       "error": str(exc)}
            if not scene.sensing.ideal:
                weighed["why"] = f"it could not be lifted ({exc})"
        seconds["weigh"] = time.perf_counter() - t0
        return weighed

    def _second_opinion(self, decision: Decision, hollow: float, obs: Observation, seed: int,
                        seconds: dict[str, float], sensing: Sensing
                        ) -> tuple[Decision, dict[str, Any] | None]:
        """The decision after the VLM second opinion on a hollow-looking object, and the
        opinion as JSON (``{"skipped": why}`` without a client; None when not asked)."""
        if hollow <= HOLLOW_FRACTION or not self.geometric_causal:
            return decision, None
        if self.client is None:
            assert self.vlm_skip is not None
            return (second_opinion_skipped(decision, hollow=hollow, why=self.vlm_skip),
                    {"skipped": self.vlm_skip})
        t0 = time.perf_counter()
        clouds = _boundary_clouds(self.model, self.task, seed, self.geometric_causal,
                                  self.n_points, sensing)
        ranges = {f: (*self.by_name[f].working_range, self.by_name[f].unit) for f in clouds}
        verdict = VLMBoundaryClassifier(self.client, task=self.task).classify(
            obs.points, clouds, ranges=ranges)
        seconds["vlm"] = time.perf_counter() - t0
        return (second_opinion(decision, verdict.to_decision(), hollow=hollow,
                               unseen=self.mass_feature), verdict.to_json())


def select(
    model: ModelLike,
    *,
    task: str | None = None,
    objects: Sequence[str | pathlib.Path | Tool | CandidateScene] | None = None,
    seed: int = 0,
    method: str = DEFAULT_METHOD,
    complete: bool = False,
    vlm: VLMChoice = "auto",
    n_points: int = 2048,
    fit_config: FitConfig | None = None,
    ideal_sensing: bool = False,
    mass: float | None = None,
    scale: float = 1.0,
    up: str = "z",
    weigh: bool = False,
    log: Callable[[str], None] | None = None,
) -> Selection:
    """Observe, weigh and classify candidate objects for the model's task, and rank them.

    Per object see :meth:`Selector.assess` (and the module docstring).

    Args:
        model: A ``model.json`` path or a loaded causal model.
        task: The task to select for; the model must have been trained for it.
        objects: Candidates: library names, tool files (``.json``), mesh files (with or without
            a sidecar ``<stem>.json``), Tools, or prepared scene handles
            (:func:`~toolanalogy_reasoner.candidates.load_candidate` says how each is read);
            default every library object of the task.
        seed: Scene seed (where the task puts each object when it is observed).
        method, complete, vlm, n_points, fit_config: See :class:`Selector`.
        ideal_sensing: Exact depth, the simulator's object mask and the privileged weighing of
            before (to reproduce old figures); default realistic sensing
            (:mod:`~toolanalogy_reasoner.perception.sensors`).
        mass: Simulated mass [kg] of the mesh files that state none (the robot weighs them).
        scale, up: Units and up axis of mesh files without a sidecar saying so.
        weigh: Weigh tool files and sidecar meshes too, rather than use their stated mass.
        log: Called with one line per candidate as it is done (None: silent).

    Returns:
        The :class:`Selection`, candidates ranked: suitable ones first, each group by score.

    Raises:
        ModelTaskMismatchError: The model was trained for another task.
        ModelFileError: A bad model file.
        PipelineError: No candidates, or a candidate that cannot be loaded
            (:class:`~toolanalogy_reasoner.candidates.CandidateError`).
    """
    selector = Selector(model, task=task, method=method, complete=complete, vlm=vlm,
                        n_points=n_points, fit_config=fit_config)
    specs = list(objects) if objects is not None else library_objects(selector.task)
    if not specs:
        raise PipelineError(f"no candidate objects for task {selector.task!r}; pass "
                            "objects=[...] or register library objects for the task")
    sensing = IDEAL if ideal_sensing else REALISTIC
    given = [s for s in specs if not isinstance(s, CandidateScene)]
    built = iter(candidate_scenes(given, selector.task, sensing=sensing, mass=mass,
                                  scale=scale, up=up, weigh=weigh) if given else [])
    scenes = [s if isinstance(s, CandidateScene) else next(built) for s in specs]
    reports = []
    try:
        for scene in scenes:
            report = selector.assess(scene, seed=seed)
            reports.append(report)
            scene.close()
            if log is not None:
                log(f"{report.name}: {report.explanation}")
    finally:
        for scene in scenes:
            scene.close()
    notes = [f"sensing: {sensing.name}"]
    if selector.vlm_skip is not None and any(r.second_opinion for r in reports):
        notes.append(f"VLM second opinion skipped for hollow-looking objects: "
                     f"{selector.vlm_skip}")
    ranked = rank_candidates(reports)
    return Selection(task=selector.task, source_tool=selector.model.source_tool,
                     candidates=tuple(ranked), notes=tuple(notes),
                     scenes={r.name: sc for r, sc in zip(reports, scenes, strict=True)})
