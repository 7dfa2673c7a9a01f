"""The Chamfer classifier: morph the source tool onto an observed object, then check ranges.

Given a single-view point cloud of a novel object, the classifier edits the source tool's
causal geometric features (through the semantic editor's sliders) until the edited tool's
surface best matches the cloud by Chamfer distance, reads each causal feature's physical value
off the fitted tool with ``Feature.measure``, and calls the object suitable only if every
causal value lies inside the working range that causal discovery found. Mass is not visible
in a point cloud: it comes in separately (an estimate in kg, e.g. from lifting the object and
reading joint torques) and is checked against the mass working range.

Fitting, step by step
---------------------
1. **Initial alignment.** PCA of the source tool's surface cloud against the observation,
   with every sign / quarter-turn ambiguity scored by Chamfer distance, then ICP from the best
   starts (:func:`toolanalogy_reasoner.geometry.align`). Table-top objects use the ``"se2z"``
   mode (yaw about the vertical and a translation).
2. **Search over sliders**, with two optimisers sharing one objective:

   * ``method="sequential"``: the paper's procedure, our reference, with a better start and
     a continuous finish. (a) Multi-start: the source and every node of a coarse slider
     lattice (bin centres, ``start_levels`` per slider, built once per classifier) are
     aligned on their own, and the best node starts the search; from the source alone, an
     object whose blade is longer than its shaft gets the source's shaft laid along its
     blade (PCA's major axis), and the grid search then ends at a range bound (measured: the
     gross misfits of the held-out sticks, angle at its end and diameter 8-15 steps off, all
     had this; their true sliders scored 3 mm against 16-20 mm for the fit). (b) The paper's
     grid: for each causal feature in turn its slider is sampled on a uniform grid
     (``grid_values``, 11 by default); each candidate is edited, sampled, re-aligned with a
     few ICP iterations (from the old pose and from the centroid-matched one, the better) and
     scored, and the best value is kept before moving to the next feature; the whole sweep
     runs twice (``passes``). (c) A continuous refinement (``refine_steps``: coordinate
     steps with parabolic interpolation and Hooke-Jeeves pattern moves, the step halving),
     run from the grid's result and from the start itself; the lower cost wins. The grid's
     spacing is one discovery sweep step, so without (c) a value is only known to half a
     step.
   * ``method="fast"``: the same kind of search on a *precomputed lattice*. The joint grid of
     the causal sliders (at most ``lattice_cap`` nodes: 25 levels per slider for two
     sliders, 5 for four) is edited, sampled and indexed once per classifier
     (:meth:`ChamferClassifier.prepare`), so the lattice stages cost only KD-tree queries
     and ICP steps, no edits: (a) a coarse stage aligns each node of a 3-level sub-lattice
     on its own (PCA + ICP), which finds objects whose parts line up differently from the
     source's (a blade longer than the shaft); (b) from the best two coarse nodes, a
     coordinate search scans each slider's lattice line in a window around the current best
     node, re-aligning each node with two point-to-plane ICP steps from the best node's pose;
     (c) the best node's lattice neighbours are re-aligned more carefully, a quadratic is
     fitted to their costs, and its minimum (a sub-grid slider setting) is edited live once
     and kept if it scores better; (d) a short continuous refinement with live edits
     (``fast_refine_steps``), as the sequential search ends. With four sliders the lattice
     is too coarse to end on: without (d), 29 of 30 held-out sticks had a value more than a
     sweep step off.

   Both optimisers score candidate *surfaces*: with the default editor each slider setting
   is realised by :func:`~toolanalogy_reasoner.editing.edited_mesh` (the edited tool's exact
   vertices and faces, from cached part meshes, without building the Tool's collision
   geometry or checking its keypoints: about a third of a full edit's cost), and only the
   winner becomes a Tool.

3. **Measure and decide**: ``measure`` on the fitted tool for each causal geometric feature,
   the given mass for the mass feature; every value is checked against its working range.

The objective: a visibility-aware Chamfer distance
--------------------------------------------------
A depth camera sees only the side of the object that faces it, so the plain symmetric Chamfer
distance would punish a correct model for the surface the camera could not see (and favour
models that shrink to the visible half). The objective is therefore::

    D = ( mean_o d(o -> model) + w * mean_v d(v -> observed) ) / (1 + w)

where ``o`` runs over the observed points and ``v`` over the model points that could be seen:

* **camera known** (the default in the task scenes, whose camera pose is fixed): ``v`` are the
  model points whose outward normals face the camera (back-face culling, computed in the
  model frame through the current alignment), and ``w = 1``, i.e. the paper's symmetric
  Chamfer distance between the observation and the model's visible surface. Culling is exact
  for each convex part's own far side, which is most of what a single view misses on sticks,
  spoons and boxes; the rarer occlusion of one part by another is ignored because a z-buffer
  over a few hundred samples would leak through its gaps and cost more than it corrects.
  The facing points are then thinned by foreshortening (``FitConfig.foreshortening``): each
  is kept with probability ``cos`` of the angle between its normal and the line of sight, as
  a camera's pixels sample a surface, so a face seen edge-on (a blade's 4 cm side) is not
  counted as missing for the few points the observation has on it.
* **camera and depth image known** (``visibility=DepthVisibility(...)``): the model points
  that also pass a test against the observed depth image, i.e. are not behind what the
  camera saw there. This covers self-occlusion exactly and occlusion by other objects (a part
  hidden behind a shelf is not counted as missing). What such an occluder hides stays
  unknown, though: the fit can only measure what some view shows.
* **camera unknown**: all model points, with the reverse term down-weighted to
  ``w = reverse_weight`` (0.25): the forward term (every observed point must lie on the model)
  carries the fit, and the reverse term only keeps the model from growing beyond the object.
* **completed cloud** (``completed=True``, e.g. after the perception module's symmetry-based
  completion): all model points and ``w = 1``, the paper's Chamfer distance unchanged.

Two more choices make few-millimetre differences visible. Each observed point is scored by
its distance to the model's *surface* (each model sample taken as a disc of the area it stands
for, ``FitConfig.surfels``), not to the nearest of 1500 samples about 1 cm apart, whose spacing
would otherwise put a floor of ~4 mm under every cost. And with a known support height
(``fit(..., support_height=z)``, the table or floor under the object) each candidate's lowest
point is pinned to it: a free vertical offset lets a thinner shaft raised up, or a lower box
sunk in, fit a single view almost as well (measured: reach boxes came out 3-7 cm too low).

The reverse term matters: with the forward term alone, any model larger than the object fits
perfectly, so lengths could not be inferred.

Example:
    >>> from toolanalogy_envs import make_tool
    >>> from toolanalogy_reasoner.editing import features_for
    >>> stick = make_tool("hockey_stick")
    >>> clf = ChamferClassifier(stick, features_for(stick),
    ...                         {"shaft_length": (0.3, 0.7), "mass": (0.1, 2.0)})
    >>> result = clf.classify(cloud, camera=camera_xyz, mass=0.4)    # doctest: +SKIP
    >>> result.explanation                                           # doctest: +SKIP
    'suitable: 2 causal features within the working ranges; closest to a tested bound: ...'
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.geometry.align import MODES, align, icp, invert, visible_source
from toolanalogy_reasoner.geometry.chamfer import (
    GeometryError,
    as_cloud,
    sample_surface,
    subsample,
)

__all__ = [
    "METHODS",
    "ChamferClassifier",
    "Classification",
    "ClassificationError",
    "FitConfig",
    "FitResult",
    "Violation",
    "format_range",
    "format_value",
]

METHODS = ("fast", "sequential")


class ClassificationError(ReasonerError, ValueError):
    """The classifier was set up or called wrongly (features, ranges, model, method)."""


# ----------------------------------------------------------------------------- configuration
@dataclasses.dataclass(frozen=True)
class FitConfig:
    """Settings of the slider fit. Point counts trade accuracy for speed.

    Attributes:
        mode: Alignment mode, ``"se2z"`` (table-top: yaw + translation) or ``"se3"``.
        allow_flip: In ``"se2z"`` mode also try the object upside down (roll of pi).
        model_points: Surface points sampled on each candidate tool (its KD-tree, which every
            observed point is matched against).
        reverse_points: Of those, the visible points matched against the observation (a
            random subset; the model-to-observation term only needs its mean).
        observed_points: Observed points matched against the model during the search (a
            seeded subsample).
        dense_observed_points: Observed points in the tree the model points are matched
            against.
        final_points: Points on both sides for the reported final Chamfer distance.
        grid_values: Values per slider in the sequential search (the paper's grid).
        passes: Sweeps over all features in the sequential search (the paper makes 2).
        candidate_icp_iterations: ICP iterations that re-align each sequential candidate.
        initial_icp_iterations: ICP iteration cap of the initial alignment.
        initial_starts: PCA starts refined by ICP in the initial alignment.
        lattice_cap: Most nodes of the fast optimiser's precomputed joint lattice.
        max_levels: Most lattice levels per slider.
        coarse_levels: Levels per slider of the fast optimiser's coarse stage, a sub-lattice
            whose every node gets its own PCA + ICP alignment; the best one starts the search.
        coarse_cap: Most coarse nodes (fewer levels per slider when there are many sliders);
            the source node is always added.
        coarse_icp_iterations: ICP iterations per coarse node.
        coarse_starts: PCA starts (of the sign / quarter-turn ambiguities) refined by ICP per
            coarse node.
        coarse_points: Observed points (and visible model points) the coarse stage matches.
        rounds: Coordinate-search rounds of the fast optimiser after the coarse stage.
        window: Half-width [levels] of the windows the rounds scan around the best node.
        search_starts: Coarse nodes (the best by cost) each searched from; the best result
            wins.
        node_icp_iterations: ICP steps that re-align each lattice node (fast optimiser).
        refine: Let the fast optimiser try one sub-grid slider setting (the minimum of a
            quadratic fitted to the best node's neighbourhood).
        polish_icp_iterations: ICP iterations for the final candidates of the fast optimiser.
        neighbourhood_cap: The refinement re-aligns all 3^k lattice neighbours of the best
            node while 3^k is at most this (k <= 2 by default), else only the 2k along the
            axes (and fits separable parabolas instead of a full quadratic).
        reverse_weight: Weight of the model-to-observation term when the camera is unknown.
        trim: Fraction of point pairs ICP keeps (1.0: none dropped; lower it for clutter).
        metric: ICP metric, ``"plane"`` (point-to-plane, converges in a few steps) or
            ``"point"``.
        point_weight: Weight of the point-to-point term in point-to-plane ICP.
        start_levels: Levels per slider of the multi-start lattice: slider settings at the
            centres of equal bins of [-1, 1] (-2/3, 0, 2/3 for 3), built once per classifier.
            Each node (and the source) gets its own PCA + ICP alignment, so an object whose
            parts line up differently from the source's (a blade longer than the shaft, which
            PCA then takes for the shaft) still gets a start in the right basin. 0: the source
            only (the paper's plain sequential search).
        start_cap: Most multi-start nodes (fewer levels per slider when there are many).
        start_keep: Best starts the sequential search is run from; the best result wins.
        refine_steps: Slider steps of the final continuous refinement (a coordinate search
            with parabolic interpolation, halving the step), after the grid search; empty for
            none. The grid's own spacing (0.2 of a slider for 11 values) is one step of the
            discovery sweep, so without it a value is only known to half a sweep step.
        refine_icp_iterations: ICP iterations per candidate of the continuous refinement.
        start_step: First slider step of the refinement run straight from the best start
            (a start is up to half a node spacing, 1/3 of a slider, from the object).
        refine_sweeps: Most sweeps over the sliders per refinement step (each followed by
            pattern moves along the sweep's net move, at most as many); a step ends early
            once a sweep improves nothing.
        surfels: Score each observed point by its distance to the model's surface, each
            model sample taken as a disc of the surface it stands for (see
            :func:`~toolanalogy_reasoner.geometry.icp`'s ``surfel_radius``), not to the
            nearest sample: a 1500-point model of a 60 cm stick has samples about 1 cm apart,
            and that spacing, not the fit, would dominate the cost.
        foreshortening: With a known camera, thin the model's facing points by
            foreshortening (keep-probability ``cos`` of the angle between normal and line of
            sight, :func:`~toolanalogy_reasoner.geometry.foreshortened_mask`) before the
            model-to-observation term: a camera gives a face seen edge-on few pixels, so the
            observation has few points there, and evenly spread model samples would count that
            face as missing. Measured on the 30 held-out pull sticks: the largest causal error
            fell from 1.31 to 0.68 sweep steps (a second draw of 30: 3.47 to 1.27).
        fast_refine_steps: The same refinement as the last stage of the fast optimiser, with
            fewer steps; empty for none. Measured on the 30 held-out pull sticks (4 causal
            sliders; lattice 625 nodes, coarse 81): without it 29 of 30 had a value more than
            one sweep step off, with it 2 (CPU per object 0.3 -> 1.2 s; the sequential
            search: 0 of 30, 2.2 s).
        seed: Seed of every Generator the fit uses (subsampling and surface sampling).
    """

    mode: str = "se2z"
    allow_flip: bool = False
    model_points: int = 1500
    reverse_points: int = 200
    observed_points: int = 200
    dense_observed_points: int = 1500
    final_points: int = 1000
    grid_values: int = 11
    passes: int = 2
    candidate_icp_iterations: int = 3
    initial_icp_iterations: int = 15
    initial_starts: int = 2
    lattice_cap: int = 625
    max_levels: int = 17
    coarse_levels: int = 3
    coarse_cap: int = 81
    coarse_icp_iterations: int = 4
    coarse_starts: int = 2
    coarse_points: int = 100
    rounds: int = 3
    window: int = 3
    search_starts: int = 2
    node_icp_iterations: int = 2
    refine: bool = True
    polish_icp_iterations: int = 5
    neighbourhood_cap: int = 9
    reverse_weight: float = 0.25
    trim: float = 1.0
    metric: str = "plane"
    point_weight: float = 0.1
    start_levels: int = 3
    start_cap: int = 81
    start_keep: int = 1
    refine_steps: tuple[float, ...] = (0.1, 0.05, 0.025)
    refine_icp_iterations: int = 4
    refine_sweeps: int = 8
    start_step: float = 0.2
    fast_refine_steps: tuple[float, ...] = (0.1, 0.04)
    surfels: bool = True
    foreshortening: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ClassificationError(f"FitConfig.mode {self.mode!r} is not one of "
                                      f"{', '.join(MODES)}")
        for name in ("model_points", "reverse_points", "observed_points", "coarse_points",
                     "dense_observed_points", "final_points", "grid_values",
                     "passes", "lattice_cap", "max_levels", "rounds", "initial_starts"):
            if int(getattr(self, name)) < 1:
                raise ClassificationError(f"FitConfig.{name} must be >= 1, got "
                                          f"{getattr(self, name)}")
        if self.grid_values < 2 or self.max_levels < 2:
            raise ClassificationError("FitConfig.grid_values and max_levels must be >= 2")
        if not 0.0 <= self.reverse_weight:
            raise ClassificationError(f"FitConfig.reverse_weight must be >= 0, got "
                                      f"{self.reverse_weight}")
        if not 0.0 < self.trim <= 1.0:
            raise ClassificationError(f"FitConfig.trim must be in (0, 1], got {self.trim}")
        if self.start_levels < 0 or self.start_keep < 1 or self.start_cap < 1:
            raise ClassificationError("FitConfig.start_levels must be >= 0 and start_keep, "
                                      "start_cap >= 1")
        for name in ("refine_steps", "fast_refine_steps"):
            steps = tuple(getattr(self, name))
            if any(not (0.0 < float(h) <= 1.0) for h in steps):
                raise ClassificationError(f"FitConfig.{name} must be slider steps in (0, 1], "
                                          f"got {steps}")


# ----------------------------------------------------------------------------- results
class Violation(tuple):
    """A causal value outside its working range: ``(feature, value, lo, hi)`` [feature unit]."""

    __slots__ = ()

    def __new__(cls, feature: str, value: float, lo: float, hi: float) -> Violation:
        return tuple.__new__(cls, (feature, float(value), float(lo), float(hi)))

    feature = property(lambda self: self[0])
    value = property(lambda self: self[1])
    lo = property(lambda self: self[2])
    hi = property(lambda self: self[3])

    def __getnewargs__(self) -> tuple:
        return tuple(self)

    def __repr__(self) -> str:
        return (f"Violation(feature={self[0]!r}, value={self[1]:.6g}, lo={self[2]:.6g}, "
                f"hi={self[3]:.6g})")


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
        method: ``"fast"`` or ``"sequential"``.
    """

    sliders: dict[str, float]
    tool: Any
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
        suitable: True iff every checked causal value lies in its working range.
        inferred: ``{feature: physical value}`` [feature unit]: the fitted features' measured
            values, plus the given physical estimates (mass [kg]).
        violations: The causal values outside their ranges, worst first.
        unchecked: Causal features that could not be checked (no estimate given).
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
    fitted_tool: Any
    transform: np.ndarray
    sliders: dict[str, float]
    explanation: str
    deciding_feature: str | None
    margin: float
    method: str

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


# ----------------------------------------------------------------------------- formatting
def _unit_scale(unit: str, magnitude: float) -> tuple[float, str, int]:
    if unit == "rad":
        return 180.0 / math.pi, "°", 0
    if unit == "m":
        return (100.0, " cm", 1) if magnitude < 1.0 else (1.0, " m", 2)
    if unit == "m^2":
        return (1e4, " cm²", 0) if magnitude < 1.0 else (1.0, " m²", 2)
    if unit == "kg":
        return (1000.0, " g", 0) if magnitude < 0.1 else (1.0, " kg", 2)
    return 1.0, f" {unit}" if unit else "", 3


def format_value(value: float, unit: str) -> str:
    """A value in readable units: degrees for rad, cm or m for m, g or kg for kg."""
    scale, suffix, digits = _unit_scale(unit, abs(value))
    if suffix == "°":
        return f"{value * scale:.{digits}f}{suffix}"
    return f"{value * scale:.{digits}f}{suffix}"


def format_range(lo: float, hi: float, unit: str) -> str:
    """A range with one unit, e.g. ``"35°–110°"`` or ``"30.0–70.0 cm"``."""
    scale, suffix, digits = _unit_scale(unit, max(abs(lo), abs(hi)))
    if suffix == "°":
        return f"{lo * scale:.{digits}f}°–{hi * scale:.{digits}f}°"
    return f"{lo * scale:.{digits}f}–{hi * scale:.{digits}f}{suffix}"


def _format_in(value: float, lo: float, hi: float, unit: str) -> str:
    """The value in the same unit as its range (so 0.95 m next to 30–120 cm reads 95 cm)."""
    scale, suffix, digits = _unit_scale(unit, max(abs(lo), abs(hi)))
    if suffix == "°":
        return f"{value * scale:.{digits}f}°"
    return f"{value * scale:.{digits}f}{suffix}"


# ----------------------------------------------------------------------------- internals
@dataclasses.dataclass
class _Candidate:
    """An edited surface with its samples, tree and centroid (tool frame); the edited Tool
    itself is built only when asked for (:meth:`ChamferClassifier._tool_of`)."""

    sliders: tuple[float, ...]
    tool: Any  # the edited Tool, or None until built
    mesh: Any  # its surface (a trimesh.Trimesh)
    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree
    centroid: np.ndarray
    vertices: np.ndarray  # (v, 3) the mesh's vertices, for its lowest point under a tilt
    radius: float  # [m] radius of the disc of surface each sample stands for

    def lowest(self, rot: np.ndarray) -> float:
        """Height [m] of the lowest vertex after the rotation (3, 3), above the origin."""
        return float((self.vertices @ np.asarray(rot)[2]).min())


class _Problem:
    """One observation prepared for scoring: subsampled cloud, its tree, camera and weights."""

    def __init__(self, points: np.ndarray, camera: np.ndarray | None, completed: bool,
                 config: FitConfig,
                 visibility: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        rng = np.random.default_rng(config.seed)
        self.full = points
        self.search = subsample(points, config.observed_points, rng)
        self.coarse = self.search[:config.coarse_points]  # a random subset: search is shuffled
        self.final = subsample(points, config.final_points, rng)
        self.tree = cKDTree(subsample(points, config.dense_observed_points, rng))
        self.camera = None if (camera is None or completed) else camera
        self.visibility = None if self.camera is None else visibility
        self.forward = 1.0  # observed -> model
        self.reverse = config.reverse_weight if (camera is None and not completed) else 1.0
        self.config = config
        self.evaluations = 0
        self.edits = 0
        self.trace: list[tuple[tuple[float, ...], float]] | None = None  # for debugging
        self.support: float | None = None  # [m] height of the surface the object rests on
        self.cache: dict[tuple[float, ...], _Candidate | None] = {}  # live edits of this fit

    def surfel(self, cand: _Candidate) -> float | None:
        """The candidate's surfel radius [m] when the config scores against discs, else None."""
        return cand.radius if self.config.surfels else None

    def pin(self, cand: _Candidate) -> Callable[[np.ndarray], float] | None:
        """The z translation that puts the candidate's lowest point on the support, or None.

        A function of the (fixed) tilt, as :func:`~toolanalogy_reasoner.geometry.icp` takes it.
        """
        if self.support is None:
            return None
        support = float(self.support)
        return lambda rot: support - cand.lowest(rot)

    def evaluate(self, cand: _Candidate, init: np.ndarray, iterations: int,
                 ) -> tuple[float, np.ndarray]:
        """Re-align a candidate from ``init`` with a few ICP steps; its cost [m] and pose."""
        self.evaluations += 1
        result = icp(cand.points, self.search, init, mode=self.config.mode,
                     max_iterations=max(1, iterations), trim=self.config.trim,
                     target_to_source=self.forward, source_to_target=self.reverse,
                     source_normals=cand.normals, camera=self.camera, source_tree=cand.tree,
                     target_tree=self.tree, evaluate_final=False, metric=self.config.metric,
                     point_weight=self.config.point_weight,
                     reverse_points=self.config.reverse_points, visibility=self.visibility,
                     fixed_z=self.pin(cand), surfel_radius=self.surfel(cand),
                     foreshorten=self.config.foreshortening)
        if self.trace is not None:
            self.trace.append((cand.sliders, result.chamfer))
        return result.chamfer, result.transform

    def evaluate_edit(self, cand: _Candidate, old: _Candidate, transform: np.ndarray,
                      iterations: int) -> tuple[float, np.ndarray]:
        """Re-align an edit of ``old`` (fitted at ``transform``) from two starts; the better.

        An edit moves some parts in the tool frame and leaves others (a longer blade leaves
        the shaft where it was; a longer shaft moves the blade). Neither keeping the pose nor
        keeping the centroid suits every edit, and a few ICP steps from the wrong one can
        leave a correct candidate looking worse than it is, so both are tried.
        """
        kept = self.evaluate(cand, transform, iterations)
        moved = self.evaluate(cand, _shifted(transform, old, cand), iterations)
        return kept if kept[0] <= moved[0] else moved

    def final_cost(self, mesh: Any, transform: np.ndarray) -> float:
        """The objective for the surface ``mesh`` at ``transform`` with ``final_points`` on
        both sides."""
        pts, nrm = sample_surface(mesh, self.config.final_points,
                                  np.random.default_rng(self.config.seed + 1))
        inv = invert(transform)
        obs_model = self.final @ inv[:3, :3].T + inv[:3, 3]
        total = self.forward * float(cKDTree(pts).query(obs_model, k=1)[0].mean())
        if self.reverse > 0:
            if self.camera is not None:
                keep = visible_source(transform, pts, nrm, self.camera,
                                      visibility=self.visibility,
                                      foreshorten=self.config.foreshortening)
                pts = pts[keep] if keep.any() else pts
            total += self.reverse * float(cKDTree(obs_model).query(pts, k=1)[0].mean())
        return total / (self.forward + self.reverse)


def _node(lattice: Mapping[tuple[int, ...], _Candidate | None],
          idx: tuple[int, ...]) -> _Candidate:
    """A lattice node known to exist."""
    cand = lattice.get(idx)
    if cand is None:
        raise ClassificationError(f"lattice node {idx} is missing (the editor refused it)")
    return cand


def _quadratic_minimum(costs: Mapping[tuple[int, ...], float], k: int) -> np.ndarray | None:
    """Minimum (k,) [lattice steps, within +-0.5] of a quadratic fitted to costs at offsets.

    ``costs`` maps lattice offsets in {-1, 0, 1}^k to costs. Returns None when the fit is not
    convex or there are too few points.
    """
    pts = [(np.asarray(o, dtype=float), c) for o, c in costs.items() if math.isfinite(c)]
    pairs = [(i, j) for i in range(k) for j in range(i, k)]
    if len(pts) < 1 + k + len(pairs):
        # Too few for a full quadratic: separable parabolas along each axis.
        x = np.zeros(k)
        for j in range(k):
            e = tuple(1 if i == j else 0 for i in range(k))
            m = tuple(-1 if i == j else 0 for i in range(k))
            z = (0,) * k
            if not all(o in costs and math.isfinite(costs[o]) for o in (e, m, z)):
                continue
            denom = costs[m] - 2 * costs[z] + costs[e]
            if denom > 0:
                x[j] = 0.5 * (costs[m] - costs[e]) / denom
        return np.clip(x, -0.5, 0.5)
    rows = [[1.0, *o, *(o[i] * o[j] for i, j in pairs)] for o, _ in pts]
    coef, *_ = np.linalg.lstsq(np.asarray(rows), np.asarray([c for _, c in pts]), rcond=None)
    grad = coef[1:1 + k]
    hess = np.zeros((k, k))
    for (i, j), c in zip(pairs, coef[1 + k:], strict=True):
        hess[i, j] += c if i != j else 2 * c
        if i != j:
            hess[j, i] += c
    if np.any(np.linalg.eigvalsh(hess) <= 0):
        return None
    return np.clip(np.linalg.solve(hess, -grad), -0.5, 0.5)


def _shifted(transform: np.ndarray, old: _Candidate, new: _Candidate) -> np.ndarray:
    """``transform`` moved so that ``new``'s centroid lands where ``old``'s did."""
    out = transform.copy()
    out[:3, 3] += transform[:3, :3] @ (old.centroid - new.centroid)
    return out


def _is_mass(feature: Any) -> bool:
    op = getattr(feature, "operation", None)
    if op is not None:
        return op == "mass"
    return feature.kind == "physical" and feature.unit == "kg"


def _default_editor() -> Callable[[Any, Mapping[Any, float]], Any]:
    from toolanalogy_reasoner.editing import edit

    return edit


def _mesh_editor() -> Callable[[Any, Mapping[Any, float]], Any]:
    """The default editor's surface alone (no Tool built): what the search scores."""
    from toolanalogy_reasoner.editing import edited_mesh

    return lambda tool, sliders: edited_mesh(tool, list(sliders.items()))


# ----------------------------------------------------------------------------- classifier
class ChamferClassifier:
    """Classify novel objects by fitting the source tool's causal sliders to their clouds.

    Args:
        source_tool: The source tool (a :class:`~toolanalogy_envs.Tool` with a part tree).
        features: The source tool's features (``Feature`` objects bound to it, as a mapping
            or a sequence), e.g. ``toolanalogy_reasoner.editing.features_for(tool)``.
        working_ranges: ``{causal feature: (lo, hi)}`` physical working ranges [unit]; the
            keys are the causal features.
        fit_features: Geometric features whose sliders are fitted; default the causal
            geometric features (non-causal ones stay at the source value, as in the paper).
        config: :class:`FitConfig`.
        editor: ``editor(tool, {Feature: slider}) -> Tool``; default
            :func:`toolanalogy_reasoner.editing.edit`.

    Raises:
        ClassificationError: A range for an unknown feature, a range with lo > hi or non-finite
            bounds, or a fit feature that is unknown or not geometric.
    """

    def __init__(
        self,
        source_tool: Any,
        features: Mapping[str, Any] | Sequence[Any],
        working_ranges: Mapping[str, Sequence[float] | None],
        *,
        fit_features: Sequence[str] | None = None,
        config: FitConfig = FitConfig(),
        editor: Callable[[Any, Mapping[Any, float]], Any] | None = None,
    ) -> None:
        table = dict(features) if isinstance(features, Mapping) else {f.name: f for f in features}
        self.source_tool = source_tool
        self.features = table
        self.config = config
        self._edit = editor or _default_editor()
        # With the default editor the search builds surfaces only, ~3x cheaper than Tools
        # (no collision geometry, inertia or keypoint checks); the winner's Tool is built once.
        self._edit_mesh = None if editor is not None else _mesh_editor()
        ranges: dict[str, tuple[float, float]] = {}
        for name, rng in working_ranges.items():
            if name not in table:
                raise ClassificationError(
                    f"working range given for unknown feature {name!r}; the source tool "
                    f"{getattr(source_tool, 'name', '?')!r} has features: {', '.join(table)}")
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
        self.working_ranges = ranges
        if fit_features is None:
            fit_features = [n for n in ranges if table[n].kind == "geometric"]
        for name in fit_features:
            if name not in table:
                raise ClassificationError(f"fit feature {name!r} is unknown; features are: "
                                          f"{', '.join(table)}")
            if table[name].kind != "geometric":
                raise ClassificationError(
                    f"feature {name!r} is {table[name].kind}, not geometric: a point cloud "
                    "cannot show it; pass its estimate to classify(..., physical={...})")
        self.fit_features: tuple[str, ...] = tuple(fit_features)
        self._lattice: dict[tuple[int, ...], _Candidate | None] | None = None
        self._levels: np.ndarray | None = None
        self._trace: list | None = None
        self._starts: list[_Candidate] | None = None
        self.prepare_seconds = 0.0

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_model(cls, model: Any, source_tool: Any, features: Mapping[str, Any] | None = None,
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
            from toolanalogy_reasoner.editing import features_for, generic_features

            try:
                table = dict(features_for(source_tool))
            except ReasonerError:
                table = {}
            missing = [f.name for f in model.features if f.name not in table]
            if missing:
                table = {**generic_features(source_tool), **table}
            features = table
        ranges = {}
        for rec in model.features:
            if not rec.causal:
                continue
            if rec.name not in features:
                raise ClassificationError(
                    f"the model's causal feature {rec.name!r} is not a feature of "
                    f"{base!r} (known: {', '.join(features)}); pass features=... with it")
            ranges[rec.name] = rec.working_range
        return cls(source_tool, features, ranges, **kwargs)

    # ------------------------------------------------------------------ candidates
    def _sliders_map(self, sliders: Sequence[float]) -> dict[Any, float]:
        return {self.features[n]: float(s) for n, s in zip(self.fit_features, sliders,
                                                            strict=True)}

    def _candidate(self, sliders: Sequence[float]) -> _Candidate | None:
        """Edit, sample and index one slider setting; None if the editor refuses it."""
        sliders = tuple(float(np.clip(s, -1.0, 1.0)) for s in sliders)
        tool = None
        if not self.fit_features:
            tool = self.source_tool
            mesh = tool.mesh
        else:
            try:
                if self._edit_mesh is not None:
                    mesh = self._edit_mesh(self.source_tool, self._sliders_map(sliders))
                else:
                    tool = self._edit(self.source_tool, self._sliders_map(sliders))
                    mesh = tool.mesh
            except ReasonerError:
                return None
        pts, nrm = sample_surface(mesh, self.config.model_points,
                                  np.random.default_rng(self.config.seed))
        radius = math.sqrt(float(mesh.area) / (math.pi * len(pts)))
        return _Candidate(sliders, tool, mesh, pts, nrm, cKDTree(pts), pts.mean(axis=0),
                          np.asarray(mesh.vertices, dtype=np.float64), radius)

    def _tool_of(self, cand: _Candidate) -> Any:
        """The candidate's edited Tool, built on first use.

        Raises:
            ClassificationError: The editor refuses to build a Tool from a surface it made
                (an edit that only fails the Tool's own checks, e.g. a keypoint off the mesh).
        """
        if cand.tool is None:
            try:
                cand.tool = self._edit(self.source_tool, self._sliders_map(cand.sliders))
            except ReasonerError as exc:
                raise ClassificationError(
                    f"the fitted sliders {cand.sliders} give a surface but no valid tool: "
                    f"{exc}") from exc
        return cand.tool

    def lattice_levels(self) -> np.ndarray:
        """Slider levels (L,) per feature of the fast optimiser's lattice (L^k <= cap)."""
        k = len(self.fit_features)
        if k == 0:
            return np.zeros(1)
        levels = int(math.floor(self.config.lattice_cap ** (1.0 / k) + 1e-9))
        levels = max(2, min(self.config.max_levels, levels))
        return np.linspace(-1.0, 1.0, levels)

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
        self._levels = self.lattice_levels()
        k = len(self.fit_features)
        lattice: dict[tuple[int, ...], _Candidate | None] = {}
        for idx in itertools.product(range(len(self._levels)), repeat=k):
            lattice[idx] = self._candidate([float(self._levels[i]) for i in idx])
        self._lattice = lattice
        self.prepare_seconds = time.perf_counter() - start
        return self.prepare_seconds

    # ------------------------------------------------------------------ fitting
    def fit(self, points: np.ndarray, *, camera: Sequence[float] | None = None,
            completed: bool = False, method: str = "fast",
            visibility: Callable[[np.ndarray], np.ndarray] | None = None,
            support_height: float | None = None) -> FitResult:
        """Fit the sliders of :attr:`fit_features` to an observed cloud.

        Args:
            points: The object's observed cloud (n, 3) [m], segmented from the scene, in any
                frame whose z axis is up (for ``"se2z"``); e.g. the world frame.
            camera: The camera's position (3,) [m] in the same frame, for visibility-aware
                scoring (see the module docstring); None if unknown.
            completed: The cloud was completed (e.g. by symmetry) and covers the whole object.
            method: ``"fast"`` (precomputed lattice) or ``"sequential"`` (the paper's search).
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
        cam = None
        if camera is None and visibility is not None:
            camera = getattr(visibility, "position", None)
            if camera is None:
                raise ClassificationError("visibility given without camera; pass camera=(x, y, "
                                          "z), the camera position in the cloud's frame")
        if camera is not None:
            cam = np.asarray(camera, dtype=np.float64).reshape(-1)
            if cam.shape != (3,) or not np.isfinite(cam).all():
                raise GeometryError(f"camera must be a finite position (3,) [m], got {camera!r}")
        if support_height is not None:
            support_height = float(support_height)
            if not math.isfinite(support_height):
                raise GeometryError(f"support_height must be a finite height [m], got "
                                    f"{support_height}")
            if self.config.mode != "se2z":
                raise ClassificationError("support_height pins a table-top object's base; it "
                                          "needs FitConfig(mode='se2z')")
        if method == "fast":
            self.prepare()
        else:
            self.start_nodes()
        start = time.perf_counter()
        problem = _Problem(cloud, cam, completed, self.config, visibility)
        problem.trace = self._trace
        problem.support = support_height
        if method == "fast":
            best, transform, edits = self._search_fast(problem)
        else:
            best, transform, edits = self._search_sequential(problem)
        chamfer = problem.final_cost(best.mesh, transform)
        seconds = time.perf_counter() - start
        sliders = {n: float(s) for n, s in zip(self.fit_features, best.sliders, strict=True)}
        return FitResult(sliders, self._tool_of(best), transform, chamfer, seconds,
                         problem.evaluations,
                         edits, method)

    def _initial(self, problem: _Problem, source: _Candidate, iterations: int | None = None,
                 starts: int | None = None, final: bool = True,
                 coarse: bool = False) -> tuple[float, np.ndarray]:
        """PCA + ICP alignment of one candidate; with ``coarse``, on fewer points."""
        tilts: tuple[np.ndarray, ...] = (np.eye(3),)
        if self.config.allow_flip:
            tilts = (np.eye(3), np.diag([1.0, -1.0, -1.0]))
        target = problem.coarse if coarse else problem.search
        reverse = min(self.config.reverse_points, len(problem.coarse)) if coarse else (
            self.config.reverse_points)
        result = align(source.points, target, mode=self.config.mode, tilts=tilts,
                       starts=starts or self.config.initial_starts,
                       max_iterations=iterations or self.config.initial_icp_iterations,
                       trim=self.config.trim,
                       target_to_source=problem.forward, source_to_target=problem.reverse,
                       source_normals=source.normals, camera=problem.camera,
                       source_tree=source.tree, target_tree=problem.tree,
                       metric=self.config.metric, point_weight=self.config.point_weight,
                       reverse_points=reverse, evaluate_final=final,
                       visibility=problem.visibility, fixed_z=problem.pin(source),
                       surfel_radius=problem.surfel(source),
                       foreshorten=self.config.foreshortening)
        problem.evaluations += 1
        return result.chamfer, result.transform

    def _live(self, problem: _Problem, sliders: Sequence[float]) -> _Candidate | None:
        """A live edit, cached for the rest of the fit (searches revisit settings)."""
        key = tuple(round(float(np.clip(v, -1.0, 1.0)), 9) for v in sliders)
        if key not in problem.cache:
            problem.cache[key] = self._candidate(key)
            problem.edits += 1
        return problem.cache[key]

    def start_nodes(self) -> list[_Candidate]:
        """The multi-start candidates (built once per classifier): the source tool first, then
        the nodes of a coarse lattice at bin centres of each slider's range (``start_levels``
        per slider, at most ``start_cap`` nodes); nodes the editor refuses are left out."""
        if self._starts is not None:
            return self._starts
        k = len(self.fit_features)
        source = self._candidate((0.0,) * k)
        assert source is not None
        nodes = [source]
        per_axis = 0
        if k and self.config.start_levels > 1:
            per_axis = min(self.config.start_levels,
                           int(math.floor(self.config.start_cap ** (1.0 / k) + 1e-9)))
        if per_axis > 1:
            levels = [-1.0 + (2 * i + 1) / per_axis for i in range(per_axis)]
            for sliders in itertools.product(levels, repeat=k):
                if all(abs(v) < 1e-9 for v in sliders):
                    continue  # the source, already first
                cand = self._candidate(sliders)
                if cand is not None:
                    nodes.append(cand)
        self._starts = nodes
        return nodes

    def _multistart(self, problem: _Problem, nodes: Sequence[_Candidate]
                    ) -> list[tuple[float, _Candidate, np.ndarray]]:
        """Align every node on its own (PCA + a few ICP steps on the coarse points), re-score
        the best few on the search points; ``(cost, node, pose)`` best first."""
        cfg = self.config
        coarse = []
        for order, cand in enumerate(nodes):
            cost, pose = self._initial(problem, cand, cfg.coarse_icp_iterations,
                                       starts=cfg.coarse_starts, final=False, coarse=True)
            coarse.append((cost, order, cand, pose))
        coarse.sort(key=lambda item: (item[0], item[1]))
        out = []
        for _, order, cand, pose in coarse[:max(1, cfg.start_keep + 1)]:
            cost, pose = problem.evaluate(cand, pose, cfg.initial_icp_iterations)
            out.append((cost, order, cand, pose))
        out.sort(key=lambda item: (item[0], item[1]))
        return [(c, cand, pose) for c, _, cand, pose in out]

    def _grid_passes(self, problem: _Problem, best: _Candidate, best_cost: float,
                     best_t: np.ndarray) -> tuple[float, _Candidate, np.ndarray]:
        """The paper's sequential search: per feature a uniform grid over the whole slider
        range, keeping the best value before moving on; ``passes`` sweeps."""
        cfg = self.config
        k = len(self.fit_features)
        grid = np.linspace(-1.0, 1.0, cfg.grid_values)
        for _ in range(cfg.passes if k else 0):
            for j in range(k):
                line_best = (best_cost, best, best_t)
                for value in grid:
                    sliders = list(best.sliders)
                    if abs(sliders[j] - value) < 1e-12:
                        continue  # the saved best cloud: already scored
                    sliders[j] = float(value)
                    cand = self._live(problem, sliders)
                    if cand is None:
                        continue
                    cost, pose = problem.evaluate_edit(cand, best, best_t,
                                                       cfg.candidate_icp_iterations)
                    if cost < line_best[0]:
                        line_best = (cost, cand, pose)
                best_cost, best, best_t = line_best
        return best_cost, best, best_t

    def _refine(self, problem: _Problem, best: _Candidate, best_cost: float,
                best_t: np.ndarray, steps: Sequence[float]
                ) -> tuple[float, _Candidate, np.ndarray]:
        """Continuous refinement: a coordinate search with a parabola through each slider's
        three points (the best and one step either side), the step halving through ``steps``.

        Every candidate is a live edit re-aligned from the best pose, so the sliders end at
        sub-grid values.
        """
        cfg = self.config
        k = len(self.fit_features)

        def score(sliders: Sequence[float]) -> tuple[float, _Candidate | None, np.ndarray]:
            cand = self._live(problem, sliders)
            if cand is None:
                return math.inf, None, best_t
            cost, pose = problem.evaluate_edit(cand, best, best_t, cfg.refine_icp_iterations)
            return cost, cand, pose

        for h in steps if k else ():
            for _ in range(cfg.refine_sweeps):
                base, base_cost = best.sliders, best_cost
                for j in range(k):
                    centre = best.sliders[j]
                    trial: dict[float, tuple[float, _Candidate | None, np.ndarray]] = {}
                    for d in (-h, h):
                        if -1.0 <= centre + d <= 1.0:
                            sliders = list(best.sliders)
                            sliders[j] = centre + d
                            trial[d] = score(sliders)
                    if len(trial) == 2:
                        lo, hi = trial[-h][0], trial[h][0]
                        curvature = lo - 2.0 * best_cost + hi
                        if math.isfinite(curvature) and curvature > 0:
                            x = float(np.clip(0.5 * h * (lo - hi) / curvature, -h, h))
                            if 0.1 * h < abs(x) < 0.9 * h:
                                sliders = list(best.sliders)
                                sliders[j] = float(np.clip(centre + x, -1.0, 1.0))
                                trial[x] = score(sliders)
                    move = min(trial, key=lambda d: trial[d][0], default=None)
                    if move is not None and trial[move][0] < best_cost:
                        best_cost, cand, best_t = trial[move]
                        assert cand is not None
                        best = cand
                if best_cost >= base_cost:
                    break  # no coordinate helped at this step: take a smaller one
                # Pattern moves (Hooke-Jeeves): features that trade off against each other
                # (a longer shaft with a shorter blade) form diagonal valleys that single
                # coordinates climb slowly; repeat the sweep's net move while it helps.
                for _ in range(cfg.refine_sweeps):
                    ahead = [float(np.clip(2 * b - a, -1.0, 1.0))
                             for a, b in zip(base, best.sliders, strict=True)]
                    cost, cand, pose = score(ahead)
                    if cand is None or cost >= best_cost:
                        break
                    base = best.sliders
                    best_cost, best, best_t = cost, cand, pose
        return best_cost, best, best_t

    def _search_sequential(self, problem: _Problem) -> tuple[_Candidate, np.ndarray, int]:
        cfg = self.config
        k = len(self.fit_features)
        nodes = self.start_nodes()
        if cfg.start_levels == 0 or not k:
            cost, pose = self._initial(problem, nodes[0])
            starts = [(cost, nodes[0], pose)]
        else:
            starts = self._multistart(problem, nodes)[:cfg.start_keep]
        best_cost, best, best_t = math.inf, nodes[0], np.eye(4)
        for cost, cand, pose in starts:
            # The paper's grid passes, then the continuous refinement from where they end;
            # and the refinement from the start itself: coordinate-wise grid lines over
            # features that compensate for each other (a shorter shaft with a longer blade
            # folded back along it) can lead from a good start into the wrong valley, which
            # the refinement's small steps and pattern moves do not leave. The lower cost wins.
            grid_cost, grid_best, grid_t = self._grid_passes(problem, cand, cost, pose)
            for result in (self._refine(problem, grid_best, grid_cost, grid_t,
                                        cfg.refine_steps),
                           self._refine(problem, cand, cost, pose,
                                        (cfg.start_step, *cfg.refine_steps))):
                if result[0] < best_cost:
                    best_cost, best, best_t = result
        return best, best_t, problem.edits

    def _coordinate_search(self, problem: _Problem, best_idx: tuple[int, ...], best_cost: float,
                           best_t: np.ndarray) -> tuple[tuple[int, ...], float, np.ndarray]:
        """Coordinate search on the lattice in windows around the best node.

        Each node starts from the best node's pose, shifted so that the two clouds' centroids
        coincide, and is re-aligned with a few ICP steps.
        """
        cfg = self.config
        lattice, levels = self._lattice, self._levels
        assert lattice is not None and levels is not None
        n_levels = len(levels)
        for _ in range(cfg.rounds):
            moved = False
            for j in range(len(best_idx)):
                anchor = lattice[best_idx]
                assert anchor is not None
                costs: dict[int, float] = {best_idx[j]: best_cost}
                poses: dict[int, np.ndarray] = {best_idx[j]: best_t}
                for level in range(max(0, best_idx[j] - cfg.window),
                                   min(n_levels - 1, best_idx[j] + cfg.window) + 1):
                    idx = best_idx[:j] + (level,) + best_idx[j + 1:]
                    cand = lattice[idx]
                    if level == best_idx[j] or cand is None:
                        continue
                    costs[level], poses[level] = problem.evaluate(
                        cand, _shifted(best_t, anchor, cand), cfg.node_icp_iterations)
                level = min(costs, key=lambda lv: (costs[lv], abs(lv - best_idx[j])))
                if level != best_idx[j]:
                    moved = True
                    best_idx = best_idx[:j] + (level,) + best_idx[j + 1:]
                    best_cost, best_t = costs[level], poses[level]
            if not moved:
                break
        return best_idx, best_cost, best_t

    def _search_fast(self, problem: _Problem) -> tuple[_Candidate, np.ndarray, int]:
        cfg = self.config
        assert self._lattice is not None and self._levels is not None
        lattice, levels = self._lattice, self._levels
        k = len(self.fit_features)
        n_levels = len(levels)
        start_idx = tuple([int(np.argmin(np.abs(levels)))] * k)
        if lattice[start_idx] is None:
            raise ClassificationError("the editor refused the lattice node nearest the source "
                                      "tool; check the features' ranges")
        # 1. Coarse stage: every node of a coarse sub-lattice is aligned on its own (PCA
        #    starts + a few ICP steps), so a start whose parts line up differently from the
        #    source's (a blade longer than the shaft) is still found; the best node wins.
        per_axis = max(2, min(cfg.coarse_levels, n_levels,
                              int(math.floor(cfg.coarse_cap ** (1.0 / max(k, 1)) + 1e-9))))
        # Bin centres of the slider range: levels at 1/6, 1/2, 5/6 of it for 3 per axis.
        coarse = sorted({int(round((i + 0.5) / per_axis * (n_levels - 1)))
                         for i in range(per_axis)})
        starts = list(itertools.product(coarse, repeat=k)) if k else [start_idx]
        if start_idx not in starts:
            starts.append(start_idx)
        scored: list[tuple[float, int, tuple[int, ...], np.ndarray]] = []
        for idx in starts:
            cand = lattice[idx]
            if cand is None:
                continue
            cost, pose = self._initial(problem, cand, cfg.coarse_icp_iterations,
                                       starts=cfg.coarse_starts, final=False, coarse=True)
            scored.append((cost, len(scored), idx, pose))
        scored.sort(key=lambda item: (item[0], item[1]))
        # 2. Coordinate search on the lattice from the best few coarse nodes; the best result
        #    wins.
        best_cost, best_t, best_idx = math.inf, np.eye(4), start_idx
        for _, _, idx, pose in scored[:max(1, cfg.search_starts)]:
            # Re-score on the search points (the coarse cost used fewer).
            cost, pose = problem.evaluate(_node(lattice, idx), pose, cfg.node_icp_iterations)
            result = self._coordinate_search(problem, idx, cost, pose)
            if result[1] < best_cost:
                best_idx, best_cost, best_t = result
        # 3. Local refinement: re-align the best node's lattice neighbours more carefully,
        #    move to the best of them, fit a quadratic to their costs and try its minimum
        #    (a sub-grid slider setting, edited live once).
        best = _node(lattice, best_idx)
        for _ in range(2 if k else 0):
            if 3 ** k <= cfg.neighbourhood_cap:
                offsets = list(itertools.product((-1, 0, 1), repeat=k))
            else:  # the centre and its 2k neighbours along the axes
                offsets = [(0,) * k] + [tuple(d if i == j else 0 for i in range(k))
                                        for j in range(k) for d in (-1, 1)]
            table: dict[tuple[int, ...], tuple[float, np.ndarray]] = {}
            for off in offsets:
                idx = tuple(b + o for b, o in zip(best_idx, off, strict=True))
                cand = lattice.get(idx)
                if cand is None:  # off the lattice, or refused by the editor
                    continue
                table[off] = problem.evaluate(cand, _shifted(best_t, best, cand),
                                              cfg.polish_icp_iterations)
            winner = min(table, key=lambda o: table[o][0])
            best_idx = tuple(b + o for b, o in zip(best_idx, winner, strict=True))
            best = _node(lattice, best_idx)
            best_cost, best_t = table[winner]
            if any(winner):
                continue  # moved: refine again around the new best node
            if cfg.refine:
                x = _quadratic_minimum({o: c for o, (c, _) in table.items()}, k)
                if x is not None and np.abs(x).max() > 0.05:
                    step = float(levels[1] - levels[0])
                    sliders = [float(np.clip(s + xi * step, -1.0, 1.0))
                               for s, xi in zip(best.sliders, x, strict=True)]
                    cand = self._live(problem, sliders)
                    if cand is not None:
                        cost, pose = problem.evaluate(cand, _shifted(best_t, best, cand),
                                                      cfg.polish_icp_iterations)
                        if cost < best_cost:
                            best, best_cost, best_t = cand, cost, pose
            break
        if not k:
            best_cost, best_t = problem.evaluate(best, best_t, cfg.polish_icp_iterations)
        elif cfg.fast_refine_steps:
            # 4. A short continuous refinement with live edits (the sequential search's
            #    finish, fewer steps): a lattice node is only known to half a level.
            best_cost, best, best_t = self._refine(problem, best, best_cost, best_t,
                                                   cfg.fast_refine_steps)
        return best, best_t, problem.edits

    # ------------------------------------------------------------------ classification
    def classify(
        self,
        points: np.ndarray,
        *,
        mass: float | None = None,
        physical: Mapping[str, float] | None = None,
        camera: Sequence[float] | None = None,
        completed: bool = False,
        method: str = "fast",
        name: str | None = None,
        visibility: Callable[[np.ndarray], np.ndarray] | None = None,
        support_height: float | None = None,
    ) -> Classification:
        """Fit, measure and decide whether the observed object can replace the source tool.

        Args:
            points: The object's observed cloud (n, 3) [m] (see :meth:`fit`).
            mass: The object's estimated mass [kg], checked against the mass working range.
            physical: Estimates of other physical features ``{name: value}`` [unit].
            camera: Camera position (3,) [m] in the cloud's frame, or None.
            completed: The cloud was completed and covers the whole object.
            method: ``"fast"`` or ``"sequential"``.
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

    def _estimates(self, mass: float | None,
                   physical: Mapping[str, float] | None) -> dict[str, float]:
        estimates: dict[str, float] = {}
        for key, value in dict(physical or {}).items():
            if key not in self.features:
                raise ClassificationError(f"estimate given for unknown feature {key!r}; "
                                          f"features are: {', '.join(self.features)}")
            estimates[key] = float(value)
        if mass is not None:
            mass_features = [n for n, f in self.features.items() if _is_mass(f)]
            if not mass_features:
                raise ClassificationError("a mass was given but the source tool has no mass "
                                          "feature")
            estimates[mass_features[0]] = float(mass)
        for key, value in estimates.items():
            if not math.isfinite(value):
                raise ClassificationError(f"the estimate of {key!r} is not finite ({value}); "
                                          "pass a finite number")
        return estimates

    def decide(self, fit: FitResult, *, mass: float | None = None,
               physical: Mapping[str, float] | None = None, name: str | None = None,
               estimates: Mapping[str, float] | None = None,
               started: float | None = None) -> Classification:
        """Measure a fit's causal values and check them (and the estimates) against the ranges.

        The decision step of :meth:`classify`, for a caller that needs the fit before it has
        every estimate (the pipeline transfers the grasp from the fit, weighs the object there,
        then decides with the mass).

        Args:
            fit: A :class:`FitResult` of this classifier.
            mass: The object's estimated mass [kg].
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
        inferred = {n: float(self.features[n].measure(fit.tool)) for n in self.fit_features}
        inferred.update(estimates)
        violations: list[Violation] = []
        unchecked: list[str] = []
        margins: dict[str, float] = {}
        for feat, (lo, hi) in self.working_ranges.items():
            if feat not in inferred:
                unchecked.append(feat)
                continue
            value = inferred[feat]
            width = max(hi - lo, 1e-12)
            lo_open, hi_open = self.open_ends(feat)
            # Distance inside the range to each end that edits were seen to fail beyond; an
            # end that is only the edit scale's end bounds nothing known, so a value there is
            # not "close to failing" (a value beyond it still violates the range).
            below = value - lo if (value < lo or not lo_open) else width
            above = hi - value if (value > hi or not hi_open) else width
            margins[feat] = min(below, above) / width
            if value < lo or value > hi:
                violations.append(Violation(feat, value, lo, hi))
        violations.sort(key=lambda v: margins[v.feature])
        suitable = not violations
        deciding = violations[0].feature if violations else (
            min(margins, key=lambda f: margins[f]) if margins else None)
        explanation = self._explain(inferred, violations, unchecked, deciding,
                                    untested=bool(margins) and min(margins.values()) >= 1.0)
        margin = min(margins.values()) if margins else math.inf
        seconds = (time.perf_counter() - started if started is not None
                   else fit.seconds + time.perf_counter() - t0)
        return Classification(name, suitable, inferred, tuple(violations), tuple(unchecked),
                              fit.chamfer, seconds, fit.tool, fit.transform, fit.sliders,
                              explanation, deciding, float(margin), fit.method)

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

    def _explain(self, inferred: Mapping[str, float], violations: Sequence[Violation],
                 unchecked: Sequence[str], deciding: str | None, untested: bool = False) -> str:
        def unit(feat: str) -> str:
            return str(self.features[feat].unit)

        if violations:
            v = violations[0]
            text = (f"rejected: {v.feature} {_format_in(v.value, v.lo, v.hi, unit(v.feature))} "
                    f"outside the working range {format_range(v.lo, v.hi, unit(v.feature))}")
            if len(violations) > 1:
                others = ", ".join(
                    f"{w.feature} {_format_in(w.value, w.lo, w.hi, unit(w.feature))} "
                    f"({format_range(w.lo, w.hi, unit(w.feature))})" for w in violations[1:])
                text += f"; also outside: {others}"
        elif deciding is not None:
            lo, hi = self.working_ranges[deciding]
            n = len(self.working_ranges) - len(unchecked)
            lead = ("no range end was seen to fail, e.g." if untested
                    else "closest to a tested bound:")
            text = (f"suitable: {n} causal feature{'s' if n != 1 else ''} within the working "
                    f"ranges; {lead} {deciding} "
                    f"{_format_in(inferred[deciding], lo, hi, unit(deciding))} (working range "
                    f"{format_range(lo, hi, unit(deciding))})")
        else:
            text = "suitable: no causal feature could be checked"
        if unchecked:
            text += "; not checked: " + ", ".join(f"{u} (no estimate given)" for u in unchecked)
        return text
