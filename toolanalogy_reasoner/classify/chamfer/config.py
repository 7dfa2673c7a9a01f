"""Settings of the Chamfer classifier's slider fit (:class:`FitConfig`) and its optimisers."""

from __future__ import annotations

import dataclasses

from toolanalogy_reasoner.errors import ClassificationError
from toolanalogy_reasoner.geometry.align import MODES

__all__ = ["METHODS", "FitConfig"]

METHODS = ("joint", "fast", "sequential")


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
        race_starts: With nuisance sliders, the multi-start nodes (the best by coarse cost)
            that each get one short refinement (``race_sweeps`` coordinate sweeps at
            ``start_step``) before the start is chosen, by the refined cost; 0 ranks the
            nodes by their aligned cost alone, as fits without nuisance sliders always do.
            A node's own cost misleads when the object also differs in the nuisance sliders,
            which the nodes hold at the source value: on development draws of the ablation's
            generator (seed 7001), the node nearest a misfitted spoon's true sliders ranked
            13th to 25th of 81, and refining from it reached 1.5-2 mm against 4-5.5 mm from
            the top node. With the race (24): scoop verdicts from pixels 70.0 -> 76.7 % of 60
            objects (bowl curvature error p90 3.8 -> 1.8 sweep steps, CPU 7.7 -> 8.7 s per
            object), pull 87.5 -> 90.0 % of 40 (6.2 -> 6.8 s). Reach has no nuisance
            sliders, and racing its boxes' nodes made it worse (78.7 -> 73.8 %; footprint
            error p90 1.2 -> 3.9 steps).
        race_sweeps: Coordinate sweeps of each raced node's short refinement.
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
        joint_probe_points: Observed points (and about as many visible model samples) that
            score every (start node, PCA pose) pair of the joint optimiser's multi-start, with
            each distance capped at 5 cm; a first, coarse ranking.
        joint_candidates: (node, PCA pose) pairs of the joint optimiser's multi-start that
            get pose-only steps on the coarse points (the rest are ranked without iterating).
        joint_starts: Start nodes the joint optimiser's Gauss-Newton search is run from; the
            lowest objective wins.
        joint_iterations: Most Gauss-Newton steps (kept or not) per joint search.
        jacobian_step: Slider step of the finite differences that start the joint search's
            vertex derivatives (one edit per slider).
        joint_max_step: Largest slider change of one joint step.
        joint_scales: Multiples of each Gauss-Newton step tried (on the vertices' linear
            prediction, no edit); the best is edited and kept if it lowers the objective.
        joint_tolerance: A joint search stops once a kept step lowers the objective by less
            than this [m].
        nuisance: Also fit the source tool's other geometric features (the non-causal ones,
            :attr:`ChamferClassifier.nuisance_features`), whose values are fitted but never
            judged. An object differs from the source in those too (a wider spoon head, a
            thicker blade); held at the source value they leave the causal sliders to absorb
            the difference. The multi-start lattice spans the causal sliders only; the nuisance
            sliders start at the source value and join the grid passes and the refinement
            (so a fit costs about ``k_all / k_causal`` times as much). The fast optimiser's
            lattice and the joint optimiser span them all.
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
    race_starts: int = 24
    race_sweeps: int = 1
    refine_steps: tuple[float, ...] = (0.1, 0.05, 0.025)
    refine_icp_iterations: int = 4
    refine_sweeps: int = 8
    start_step: float = 0.2
    fast_refine_steps: tuple[float, ...] = (0.1, 0.04)
    surfels: bool = True
    foreshortening: bool = True
    joint_probe_points: int = 48
    joint_candidates: int = 12
    joint_starts: int = 2
    joint_iterations: int = 16
    jacobian_step: float = 0.05
    joint_max_step: float = 0.25
    joint_scales: tuple[float, ...] = (1.0, 2.0, 4.0)
    joint_tolerance: float = 1e-7
    nuisance: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ClassificationError(f"FitConfig.mode {self.mode!r} is not one of "
                                      f"{', '.join(MODES)}")
        for name in ("model_points", "reverse_points", "observed_points", "coarse_points",
                     "dense_observed_points", "final_points", "grid_values",
                     "passes", "lattice_cap", "max_levels", "rounds", "initial_starts",
                     "joint_candidates", "joint_starts", "joint_probe_points"):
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
        if self.race_starts < 0 or self.race_sweeps < 1:
            raise ClassificationError("FitConfig.race_starts must be >= 0 and race_sweeps "
                                      ">= 1")
        if not (0.0 < self.jacobian_step <= 0.5 and 0.0 < self.joint_max_step <= 2.0):
            raise ClassificationError("FitConfig.jacobian_step must be in (0, 0.5] and "
                                      "joint_max_step in (0, 2] (slider units)")
        for name in ("refine_steps", "fast_refine_steps"):
            steps = tuple(getattr(self, name))
            if any(not (0.0 < float(h) <= 1.0) for h in steps):
                raise ClassificationError(f"FitConfig.{name} must be slider steps in (0, 1], "
                                          f"got {steps}")
