"""ChamferClassifier: fit the source tool's causal sliders to a cloud, then decide.

The classifier edits the source tool's causal geometric features (through the semantic
editor's sliders) until the edited tool's surface best matches the observed cloud by the
visibility-aware Chamfer distance (:mod:`.objective`), reads each causal feature's value off the
fitted tool with ``Feature.measure``, and hands the values, with the physical estimates given
(the mass), to its decision rule (:mod:`~toolanalogy_reasoner.classify.decision`; by default
the paper's working-range rule).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.classify.chamfer.config import METHODS, FitConfig
from toolanalogy_reasoner.classify.chamfer.fast import (
    Lattice,
    build_lattice,
    lattice_levels,
    search_fast,
)
from toolanalogy_reasoner.classify.chamfer.joint import SurfaceModel, search_joint
from toolanalogy_reasoner.classify.chamfer.objective import (
    Candidate,
    CandidateMaker,
    Editor,
    Problem,
)
from toolanalogy_reasoner.classify.chamfer.sequential import search_sequential, start_nodes
from toolanalogy_reasoner.classify.decision import (
    Decision,
    DecisionRule,
    Estimate,
    FeatureRange,
    LowerBound,
    Measured,
    Violation,
    WorkingRangeRule,
)
from toolanalogy_reasoner.discovery import CausalModel
from toolanalogy_reasoner.editing import Feature, feature_table
from toolanalogy_reasoner.errors import ClassificationError
from toolanalogy_reasoner.geometry.chamfer import GeometryError, as_cloud

__all__ = ["ChamferClassifier", "Classification", "FitResult"]

_DEFAULT_CONFIG = FitConfig()

#: Occlusion test ``visibility(points (m, 3)) -> (m,) bool`` in the cloud's frame.
Visibility = Callable[[np.ndarray], np.ndarray]


@dataclasses.dataclass(frozen=True)
class FitResult:
    """The source tool morphed onto an observation.

    Attributes:
        sliders: ``{feature: slider in [-1, 1]}`` of the fitted features.
        tool: The fitted, edited source tool (tool frame).
        transform: (4, 4) mapping the tool frame into the observation's frame.
        chamfer: Visibility-aware Chamfer distance [m] of the fit, on ``final_points`` points.
        seconds: Wall time of the fit [s] (without a lattice build).
        evaluations: Candidate clouds scored.
        edits: Live edits made during this fit (lattice nodes built earlier not counted).
        method: ``"joint"``, ``"fast"`` or ``"sequential"``.
    """

    sliders: dict[str, float]
    tool: Tool
    transform: np.ndarray
    chamfer: float
    seconds: float
    evaluations: int
    edits: int
    method: str


@dataclasses.dataclass(frozen=True)
class Classification:
    """The classifier's decision on one object.

    Attributes:
        name: The object's name, if given.
        suitable: The decision rule's verdict (by default: every checked causal value lies in
            its working range).
        inferred: ``{feature: physical value}`` [feature unit]: the fitted features' measured
            values, plus the given physical estimates (mass [kg]; lower bounds included).
        violations: The causal values outside their ranges, worst first.
        unchecked: Causal features that could not be checked (no estimate given, or a lower
            bound below the range's low end).
        chamfer: Chamfer distance [m] of the fit.
        seconds: Wall time [s] of the whole classification.
        fitted_tool: The fitted, edited source tool.
        transform: (4, 4) tool frame -> observation frame.
        sliders: The fitted sliders.
        explanation: One line naming the feature that decided, e.g. ``"rejected:
            blade_shaft_angle 3° outside the working range 35°–110°"``.
        deciding_feature: That feature's name (None when nothing was checked).
        margin: Smallest signed distance of a checked value to its range's nearest bound, as
            a fraction of the range width (negative outside); a ranking score. Range ends that
            are only the edit scale's ends (:meth:`ChamferClassifier.open_ends`) do not count
            for a value inside them (at most 1.0 then).
        method: The optimiser used.
    """

    name: str | None
    suitable: bool
    inferred: dict[str, float]
    violations: tuple[Violation, ...]
    unchecked: tuple[str, ...]
    chamfer: float
    seconds: float
    fitted_tool: Tool
    transform: np.ndarray
    sliders: dict[str, float]
    explanation: str
    deciding_feature: str | None
    margin: float
    method: str

    @property
    def decision(self) -> Decision:
        """The verdict alone, as the decision rule gave it."""
        return Decision(suitable=self.suitable, inferred=dict(self.inferred),
                        violations=self.violations, unchecked=self.unchecked,
                        deciding_feature=self.deciding_feature, margin=self.margin,
                        explanation=self.explanation)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready summary (no tool, no transform)."""
        return {
            "name": self.name,
            "suitable": self.suitable,
            "explanation": self.explanation,
            "deciding_feature": self.deciding_feature,
            "margin": None if not math.isfinite(self.margin) else self.margin,
            "inferred": dict(self.inferred),
            "sliders": dict(self.sliders),
            "violations": [list(v) for v in self.violations],
            "unchecked": list(self.unchecked),
            "chamfer": self.chamfer,
            "seconds": self.seconds,
            "method": self.method,
        }


def _is_mass(feature: Feature) -> bool:
    op = getattr(feature, "operation", None)
    if op is not None:
        return op == "mass"
    return feature.kind == "physical" and feature.unit == "kg"


class ChamferClassifier:
    """Classify novel objects by fitting the source tool's causal sliders to their clouds.

    Args:
        source_tool: The source tool (a :class:`~toolanalogy_envs.Tool` with a part tree).
        features: The source tool's features (``Feature`` objects bound to it, as a mapping
            or a sequence), e.g. ``toolanalogy_reasoner.editing.features_for(tool)``.
        working_ranges: ``{causal feature: (lo, hi)}`` physical working ranges [unit]; the
            keys are the causal features.
        fit_features: Geometric features whose sliders are fitted and judged; default the
            causal geometric features.
        nuisance_features: Geometric features fitted too but never judged; default, with
            ``config.nuisance``, every other geometric feature of ``features``, else none
            (they stay at the source value, as in the paper).
        config: :class:`FitConfig`.
        editor: ``editor(tool, {Feature: slider}) -> Tool``; default
            :func:`toolanalogy_reasoner.editing.edit`.
        rule: The decision rule; default the paper's :class:`WorkingRangeRule` over
            ``working_ranges``.

    Raises:
        ClassificationError: A range for an unknown feature, a range with lo > hi or non-finite
            bounds, or a fit feature that is unknown or not geometric.
    """

    def __init__(
        self,
        source_tool: Tool,
        features: Mapping[str, Feature] | Sequence[Feature],
        working_ranges: Mapping[str, Sequence[float] | None],
        *,
        fit_features: Sequence[str] | None = None,
        nuisance_features: Sequence[str] | None = None,
        config: FitConfig = _DEFAULT_CONFIG,
        editor: Editor | None = None,
        rule: DecisionRule | None = None,
    ) -> None:
        table = dict(features) if isinstance(features, Mapping) else {f.name: f for f in features}
        self.source_tool = source_tool
        self.features = table
        self.config = config
        self.working_ranges = self._checked_ranges(working_ranges)
        if fit_features is None:
            fit_features = [n for n in self.working_ranges if table[n].kind == "geometric"]
        judged = tuple(fit_features)
        if nuisance_features is None:
            nuisance_features = ([n for n, f in table.items()
                                  if f.kind == "geometric" and n not in judged]
                                 if config.nuisance else [])
        for name in (*judged, *nuisance_features):
            if name not in table:
                raise ClassificationError(f"fit feature {name!r} is unknown; features are: "
                                          f"{', '.join(table)}")
            if table[name].kind != "geometric":
                raise ClassificationError(
                    f"feature {name!r} is {table[name].kind}, not geometric: a point cloud "
                    "cannot show it; pass its estimate to classify(..., physical={...})")
        #: The fitted features whose values the rule judges.
        self.judged_features: tuple[str, ...] = judged
        #: The fitted features whose values are never judged (after the judged ones).
        self.nuisance_features: tuple[str, ...] = tuple(
            n for n in dict.fromkeys(nuisance_features) if n not in judged)
        #: Every fitted slider, in slider order: the judged features, then the nuisance ones.
        self.fit_features: tuple[str, ...] = judged + self.nuisance_features
        self.rule: DecisionRule = rule or WorkingRangeRule({
            f: FeatureRange(lo, hi, str(table[f].unit), *self.open_ends(f))
            for f, (lo, hi) in self.working_ranges.items()})
        self._maker = CandidateMaker(source_tool, table, self.fit_features, config, editor)
        self._lattice: Lattice | None = None
        self._starts: list[Candidate] | None = None
        self._surfaces: SurfaceModel | None = None
        self.prepare_seconds = 0.0

    def _checked_ranges(self, working_ranges: Mapping[str, Sequence[float] | None]
                        ) -> dict[str, tuple[float, float]]:
        ranges: dict[str, tuple[float, float]] = {}
        for name, rng in working_ranges.items():
            if name not in self.features:
                raise ClassificationError(
                    f"working range given for unknown feature {name!r}; the source tool "
                    f"{getattr(self.source_tool, 'name', '?')!r} has features: "
                    f"{', '.join(self.features)}")
            if rng is None:
                raise ClassificationError(
                    f"causal feature {name!r} has no working range (the source tool itself "
                    "did not succeed in discovery); rerun causal discovery with more seeds or "
                    "check the source tool's rollouts before classifying")
            lo, hi = (float(v) for v in rng)
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                raise ClassificationError(f"working range of {name!r} must be finite with "
                                          f"lo <= hi, got [{lo}, {hi}]")
            ranges[name] = (lo, hi)
        return ranges

    @classmethod
    def from_model(cls, model: CausalModel, source_tool: Tool,
                   features: Mapping[str, Feature] | None = None,
                   **kwargs: Any) -> ChamferClassifier:
        """A classifier for a causal model (:class:`~toolanalogy_reasoner.discovery.CausalModel`).

        ``features`` default to the editor's table for the source tool, completed with its
        generic features for names the table lacks.

        Raises:
            ClassificationError: The model is for another source tool, or names features the
                editor cannot build.
        """
        base = str(getattr(source_tool, "name", "")).split("[", 1)[0]
        if model.source_tool != base:
            raise ClassificationError(
                f"the causal model was discovered for source tool {model.source_tool!r} but the "
                f"classifier was given {base!r}; pass make_tool({model.source_tool!r})")
        if features is None:
            features = feature_table(source_tool, [f.name for f in model.features])
        ranges = {}
        for rec in model.features:
            if not rec.causal:
                continue
            if rec.name not in features:
                raise ClassificationError(
                    f"the model's causal feature {rec.name!r} is not a feature of "
                    f"{base!r} (known: {', '.join(features)}); pass features=... with it")
            ranges[rec.name] = rec.working_range
        config = kwargs.get("config", _DEFAULT_CONFIG)
        if config.nuisance and "nuisance_features" not in kwargs:
            # the model's own non-causal features (the editor's table may hold more, some of
            # them editing the same dimensions as a model feature)
            kwargs["nuisance_features"] = [
                rec.name for rec in model.features if not rec.causal and rec.name in features
                and features[rec.name].kind == "geometric"]
        return cls(source_tool, features, ranges, **kwargs)

    # ------------------------------------------------------------------ preparation
    def lattice_levels(self) -> np.ndarray:
        """Slider levels (L,) per judged feature of the fast optimiser's lattice (L^k <= cap;
        the nuisance sliders stay at the source value on it)."""
        return lattice_levels(len(self.judged_features), self.config)

    def start_nodes(self) -> list[Candidate]:
        """The sequential search's multi-start candidates, built once per classifier
        (:func:`~.sequential.start_nodes`)."""
        if self._starts is None:
            self._starts = start_nodes(self._maker, len(self.judged_features))
        return self._starts

    def surface_model(self) -> SurfaceModel:
        """The joint optimiser's fixed sampler and start surfaces, built once per classifier
        (:class:`~.joint.SurfaceModel`)."""
        if self._surfaces is None:
            self._surfaces = SurfaceModel(self._maker, self.start_nodes())
        return self._surfaces

    def prepare(self) -> float:
        """Build the fast optimiser's lattice and the multi-start nodes (once per classifier);
        the wall time [s].

        Each node is the source tool edited to one combination of lattice sliders, sampled and
        indexed. Nodes the editor refuses are skipped during the search.
        """
        if self._lattice is not None:
            return self.prepare_seconds
        start = time.perf_counter()
        self.start_nodes()
        self._lattice = build_lattice(self._maker, len(self.judged_features))
        self.prepare_seconds = time.perf_counter() - start
        return self.prepare_seconds

    # ------------------------------------------------------------------ fitting
    def fit(self, points: np.ndarray, *, camera: Sequence[float] | None = None,
            completed: bool = False, method: str = "fast",
            visibility: Visibility | None = None,
            support_height: float | None = None) -> FitResult:
        """Fit the sliders of :attr:`fit_features` to an observed cloud.

        Args:
            points: The object's observed cloud (n, 3) [m], segmented from the scene, in any
                frame whose z axis is up (for ``"se2z"``); e.g. the world frame.
            camera: The camera's position (3,) [m] in the same frame, for visibility-aware
                scoring (see :mod:`.objective`); None if unknown.
            completed: The cloud was completed (e.g. by symmetry) and covers the whole object.
            method: ``"fast"`` (precomputed lattice), ``"sequential"`` (the paper's search) or
                ``"joint"`` (Gauss-Newton over pose and sliders at once, :mod:`.joint`; an
                editor whose edits change the mesh's faces falls back to ``"sequential"``).
            visibility: Optional occlusion test ``visibility(points (m, 3)) -> (m,) bool`` in
                the cloud's frame, e.g. a
                :class:`~toolanalogy_reasoner.geometry.DepthVisibility` built from the depth
                image the cloud came from. Model points it rejects (hidden behind the object
                itself or behind other objects, such as a shelf in front of a box) are left out
                of the model-to-observation term, so an occluded part is not mistaken for a
                missing one. Its ``position`` serves as ``camera`` when none is given.
            support_height: Height [m] of the surface the object rests on (the table or the
                floor under it, e.g. ``Observation.support_height``), in the cloud's frame;
                ``"se2z"`` mode only. Each candidate's lowest point is then pinned to it (the
                object lies on it), leaving the yaw and the horizontal position to the
                alignment: the height of what the camera sees above the support then measures
                a part's thickness or height, which a free vertical offset would absorb (a
                thinner shaft lifted up fits a single view's arc almost as well). None: the
                vertical offset is fitted too.

        Raises:
            GeometryError: An empty cloud, non-finite points or a bad shape.
            ClassificationError: An unknown method.
        """
        if method not in METHODS:
            raise ClassificationError(f"unknown method {method!r}; use one of "
                                      f"{', '.join(METHODS)}")
        cloud = as_cloud(points, "observed point cloud")
        cam = self._camera(camera, visibility)
        support = self._support(support_height)
        if method == "joint" and not self.surface_model().usable:
            method = "sequential"  # an editor that changes the faces: no fixed samples
        if method == "fast":
            self.prepare()
        else:
            self.start_nodes()
        start = time.perf_counter()
        problem = Problem(cloud, cam, completed, self.config, visibility, support)
        if method == "joint":
            best, transform, edits = search_joint(problem, self._maker, self.surface_model())
        elif method == "fast":
            assert self._lattice is not None
            best, transform, edits = search_fast(problem, self._maker, self._lattice)
        else:
            best, transform, edits = search_sequential(problem, self._maker, self.start_nodes(),
                                                       race=bool(self.nuisance_features))
        chamfer = problem.final_cost(best.mesh, transform)
        seconds = time.perf_counter() - start
        sliders = {n: float(s) for n, s in zip(self.fit_features, best.sliders, strict=True)}
        return FitResult(sliders, self._maker.tool_of(best), transform, chamfer, seconds,
                         problem.evaluations, edits, method)

    @staticmethod
    def _camera(camera: Sequence[float] | None,
                visibility: Visibility | None) -> np.ndarray | None:
        """The camera position (3,) [m] to score with (the visibility test's when none)."""
        if camera is None and visibility is not None:
            camera = getattr(visibility, "position", None)
            if camera is None:
                raise ClassificationError("visibility given without camera; pass camera=(x, y, "
                                          "z), the camera position in the cloud's frame")
        if camera is None:
            return None
        cam = np.asarray(camera, dtype=np.float64).reshape(-1)
        if cam.shape != (3,) or not np.isfinite(cam).all():
            raise GeometryError(f"camera must be a finite position (3,) [m], got {camera!r}")
        return cam

    def _support(self, support_height: float | None) -> float | None:
        if support_height is None:
            return None
        support = float(support_height)
        if not math.isfinite(support):
            raise GeometryError(f"support_height must be a finite height [m], got {support}")
        if self.config.mode != "se2z":
            raise ClassificationError("support_height pins a table-top object's base; it "
                                      "needs FitConfig(mode='se2z')")
        return support

    # ------------------------------------------------------------------ classification
    def classify(
        self,
        points: np.ndarray,
        *,
        mass: float | Estimate | None = None,
        physical: Mapping[str, float | Estimate] | None = None,
        camera: Sequence[float] | None = None,
        completed: bool = False,
        method: str = "fast",
        name: str | None = None,
        visibility: Visibility | None = None,
        support_height: float | None = None,
    ) -> Classification:
        """Fit, measure and decide whether the observed object can replace the source tool.

        Args:
            points: The object's observed cloud (n, 3) [m] (see :meth:`fit`).
            mass: The object's estimated mass [kg] (a number, or a
                :class:`~toolanalogy_reasoner.classify.decision.LowerBound`), checked against
                the mass working range.
            physical: Estimates of other physical features ``{name: value}`` [unit].
            camera: Camera position (3,) [m] in the cloud's frame, or None.
            completed: The cloud was completed and covers the whole object.
            method: ``"fast"``, ``"sequential"`` or ``"joint"`` (see :meth:`fit`).
            name: The object's name, carried into the result.
            visibility: Optional occlusion test (see :meth:`fit`).
            support_height: Height [m] of the surface under the object (see :meth:`fit`).

        Returns:
            The :class:`Classification`. Causal physical features without an estimate are
            listed in ``unchecked`` (and named in the explanation) and do not reject.

        Raises:
            GeometryError: A bad cloud.
            ClassificationError: An estimate for an unknown feature or a non-finite one.
        """
        start = time.perf_counter()
        estimates = self._estimates(mass, physical)
        fit = self.fit(points, camera=camera, completed=completed, method=method,
                       visibility=visibility, support_height=support_height)
        return self.decide(fit, estimates=estimates, name=name, started=start)

    def _estimates(self, mass: float | Estimate | None,
                   physical: Mapping[str, float | Estimate] | None) -> dict[str, Estimate]:
        estimates: dict[str, Estimate] = {}
        for key, value in dict(physical or {}).items():
            if key not in self.features:
                raise ClassificationError(f"estimate given for unknown feature {key!r}; "
                                          f"features are: {', '.join(self.features)}")
            estimates[key] = _as_estimate(value)
        if mass is not None:
            mass_features = [n for n, f in self.features.items() if _is_mass(f)]
            if not mass_features:
                raise ClassificationError("a mass was given but the source tool has no mass "
                                          "feature")
            estimates[mass_features[0]] = _as_estimate(mass)
        for key, est in estimates.items():
            if not math.isfinite(est.value):
                raise ClassificationError(f"the estimate of {key!r} is not finite "
                                          f"({est.value}); pass a finite number")
        return estimates

    def decide(self, fit: FitResult, *, mass: float | Estimate | None = None,
               physical: Mapping[str, float | Estimate] | None = None,
               name: str | None = None, estimates: Mapping[str, Estimate] | None = None,
               started: float | None = None) -> Classification:
        """Measure a fit's causal values and hand them, with the estimates, to the rule.

        The decision step of :meth:`classify`, for a caller that needs the fit before it has
        every estimate (the pipeline transfers the grasp from the fit, weighs the object there,
        then decides with the mass).

        Args:
            fit: A :class:`FitResult` of this classifier.
            mass: The object's estimated mass [kg] (a number or an estimate type).
            physical: Estimates of other physical features ``{name: value}`` [unit].
            name: The object's name, carried into the result.
            estimates: Already checked estimates (internal; overrides mass and physical).
            started: ``time.perf_counter()`` at the start of the classification (internal).

        Returns:
            The :class:`Classification` (its ``seconds`` count the fit's time when ``started``
            is not given).
        """
        t0 = time.perf_counter()
        if estimates is None:
            estimates = self._estimates(mass, physical)
        values: dict[str, Estimate] = {
            n: Measured(float(self.features[n].measure(fit.tool))) for n in self.judged_features}
        values.update(estimates)
        d = self.rule.decide(values)
        seconds = (time.perf_counter() - started if started is not None
                   else fit.seconds + time.perf_counter() - t0)
        return Classification(name, d.suitable, d.inferred, d.violations, d.unchecked,
                              fit.chamfer, seconds, fit.tool, fit.transform, fit.sliders,
                              d.explanation, d.deciding_feature, float(d.margin), fit.method)

    def open_ends(self, feature: str) -> tuple[bool, bool]:
        """Whether each end of a feature's working range is the end of its edit scale.

        Discovery widens a working range until an edit fails; an end that reaches the editor's
        own limit (``Feature.lo`` / ``Feature.hi``) was never seen to fail, so it bounds what
        was tested, not what works. The margin (the ranking score) ignores such ends; the
        suitability check does not (a value beyond them is untested, and is rejected as the
        paper does).

        Returns:
            ``(low end open, high end open)``; ``(False, False)`` for a feature without an edit
            scale.
        """
        lo, hi = self.working_ranges[feature]
        spec = self.features.get(feature)
        edit_lo, edit_hi = getattr(spec, "lo", None), getattr(spec, "hi", None)

        def same(a: float, b: float | None) -> bool:
            return b is not None and abs(a - float(b)) <= 1e-9 * max(1.0, abs(a))

        return same(lo, edit_lo), same(hi, edit_hi)


def _as_estimate(value: float | Estimate) -> Estimate:
    return value if isinstance(value, (Measured, LowerBound)) else Measured(float(value))
