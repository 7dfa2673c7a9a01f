"""The objective both optimisers minimise: a visibility-aware Chamfer distance.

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
would otherwise put a floor of ~4 mm under every cost. And with a known support height (the
table or floor under the object) each candidate's lowest point is pinned to it: a free vertical
offset lets a thinner shaft raised up, or a lower box sunk in, fit a single view almost as well
(measured: reach boxes came out 3-7 cm too low).

The reverse term matters: with the forward term alone, any model larger than the object fits
perfectly, so lengths could not be inferred.

Candidates are *surfaces*: with the default editor each slider setting is realised by
:func:`~toolanalogy_reasoner.editing.edited_mesh` (the edited tool's exact vertices and faces,
from cached part meshes, without building the Tool's collision geometry or checking its
keypoints: about a third of a full edit's cost), and only the winner becomes a Tool.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.classify.chamfer.config import FitConfig
from toolanalogy_reasoner.editing import Feature, edit, edited_mesh
from toolanalogy_reasoner.errors import ClassificationError, ReasonerError
from toolanalogy_reasoner.geometry.align import align, icp, invert, visible_source
from toolanalogy_reasoner.geometry.chamfer import sample_surface, subsample, surface_samples

__all__ = ["Candidate", "CandidateMaker", "Editor", "Problem", "shifted"]

#: ``editor(tool, {Feature: slider}) -> Tool`` (like :func:`toolanalogy_reasoner.editing.edit`).
Editor = Callable[..., Tool]


@dataclasses.dataclass
class Candidate:
    """An edited surface with its samples, tree and centroid (tool frame); the edited Tool
    itself is built only when asked for (:meth:`CandidateMaker.tool_of`)."""

    sliders: tuple[float, ...]
    tool: Tool | None  # the edited Tool, or None until built
    mesh: trimesh.Trimesh  # its surface
    points: np.ndarray  # (m, 3) surface samples [m]
    normals: np.ndarray  # (m, 3) their outward normals
    tree: cKDTree
    centroid: np.ndarray  # (3,) [m]
    vertices: np.ndarray  # (v, 3) the mesh's vertices, for its lowest point under a tilt
    radius: float  # [m] radius of the disc of surface each sample stands for

    def lowest(self, rot: np.ndarray) -> float:
        """Height [m] of the lowest vertex after the rotation (3, 3), above the origin."""
        return float((self.vertices @ np.asarray(rot)[2]).min())


class Problem:
    """One observation prepared for scoring: subsampled cloud, its tree, camera and weights.

    Args:
        points: The observed cloud (n, 3) [m].
        camera: Camera position (3,) [m] in the cloud's frame, or None.
        completed: The cloud covers the whole object (no visibility test).
        config: The fit's settings.
        visibility: Optional occlusion test against the observed depth image.
        support: Height [m] of the surface the object rests on (pins each candidate's lowest
            point), or None.
    """

    def __init__(self, points: np.ndarray, camera: np.ndarray | None, completed: bool,
                 config: FitConfig,
                 visibility: Callable[[np.ndarray], np.ndarray] | None = None,
                 support: float | None = None) -> None:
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
        self.support = support
        self.cache: dict[tuple[float, ...], Candidate | None] = {}  # live edits of this fit

    def surfel(self, cand: Candidate) -> float | None:
        """The candidate's surfel radius [m] when the config scores against discs, else None."""
        return cand.radius if self.config.surfels else None

    def pin(self, cand: Candidate) -> Callable[[np.ndarray], float] | None:
        """The z translation that puts the candidate's lowest point on the support, or None.

        A function of the (fixed) tilt, as :func:`~toolanalogy_reasoner.geometry.icp` takes it.
        """
        if self.support is None:
            return None
        support = float(self.support)
        return lambda rot: support - cand.lowest(rot)

    def align(self, cand: Candidate, iterations: int | None = None, starts: int | None = None,
              final: bool = True, coarse: bool = False) -> tuple[float, np.ndarray]:
        """PCA + ICP alignment of one candidate from scratch; with ``coarse``, on fewer points.
        Its cost [m] and pose (4, 4)."""
        cfg = self.config
        tilts: tuple[np.ndarray, ...] = (np.eye(3),)
        if cfg.allow_flip:
            tilts = (np.eye(3), np.diag([1.0, -1.0, -1.0]))
        target = self.coarse if coarse else self.search
        reverse = min(cfg.reverse_points, len(self.coarse)) if coarse else cfg.reverse_points
        result = align(cand.points, target, mode=cfg.mode, tilts=tilts,
                       starts=starts or cfg.initial_starts,
                       max_iterations=iterations or cfg.initial_icp_iterations,
                       trim=cfg.trim,
                       target_to_source=self.forward, source_to_target=self.reverse,
                       source_normals=cand.normals, camera=self.camera,
                       source_tree=cand.tree, target_tree=self.tree,
                       metric=cfg.metric, point_weight=cfg.point_weight,
                       reverse_points=reverse, evaluate_final=final,
                       visibility=self.visibility, fixed_z=self.pin(cand),
                       surfel_radius=self.surfel(cand), foreshorten=cfg.foreshortening)
        self.evaluations += 1
        return result.chamfer, result.transform

    def evaluate(self, cand: Candidate, init: np.ndarray, iterations: int,
                 ) -> tuple[float, np.ndarray]:
        """Re-align a candidate from ``init`` with a few ICP steps; its cost [m] and pose."""
        self.evaluations += 1
        cfg = self.config
        result = icp(cand.points, self.search, init, mode=cfg.mode,
                     max_iterations=max(1, iterations), trim=cfg.trim,
                     target_to_source=self.forward, source_to_target=self.reverse,
                     source_normals=cand.normals, camera=self.camera, source_tree=cand.tree,
                     target_tree=self.tree, evaluate_final=False, metric=cfg.metric,
                     point_weight=cfg.point_weight, reverse_points=cfg.reverse_points,
                     visibility=self.visibility, fixed_z=self.pin(cand),
                     surfel_radius=self.surfel(cand), foreshorten=cfg.foreshortening)
        return result.chamfer, result.transform

    def evaluate_edit(self, cand: Candidate, old: Candidate, transform: np.ndarray,
                      iterations: int) -> tuple[float, np.ndarray]:
        """Re-align an edit of ``old`` (fitted at ``transform``) from two starts; the better.

        An edit moves some parts in the tool frame and leaves others (a longer blade leaves
        the shaft where it was; a longer shaft moves the blade). Neither keeping the pose nor
        keeping the centroid suits every edit, and a few ICP steps from the wrong one can
        leave a correct candidate looking worse than it is, so both are tried.
        """
        kept = self.evaluate(cand, transform, iterations)
        moved = self.evaluate(cand, shifted(transform, old, cand), iterations)
        return kept if kept[0] <= moved[0] else moved

    def final_cost(self, mesh: trimesh.Trimesh, transform: np.ndarray) -> float:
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


def shifted(transform: np.ndarray, old: Candidate, new: Candidate) -> np.ndarray:
    """``transform`` (4, 4) moved so that ``new``'s centroid lands where ``old``'s did."""
    out = transform.copy()
    out[:3, 3] += transform[:3, :3] @ (old.centroid - new.centroid)
    return out


class CandidateMaker:
    """Turns slider settings of the fitted features into scored-ready candidates.

    Args:
        source_tool: The tool whose sliders are fitted.
        features: ``{name: Feature}`` bound to it.
        fit_features: The fitted features, in slider order.
        config: The fit's settings (sample counts, seed).
        editor: ``editor(tool, {Feature: slider}) -> Tool``; None for the default editor,
            whose surfaces alone are scored (no Tool is built until :meth:`tool_of`).
    """

    def __init__(self, source_tool: Tool, features: Mapping[str, Feature],
                 fit_features: Sequence[str], config: FitConfig,
                 editor: Editor | None = None) -> None:
        self.source_tool = source_tool
        self.features = features
        self.fit_features = tuple(fit_features)
        self.config = config
        self._edit: Editor = editor or edit
        # With the default editor the search builds surfaces only, ~3x cheaper than Tools
        # (no collision geometry, inertia or keypoint checks); the winner's Tool is built once.
        self._edit_mesh: Callable[[Tool, Mapping[Feature, float]], trimesh.Trimesh] | None = (
            None if editor is not None
            else (lambda tool, sliders: edited_mesh(tool, list(sliders.items()))))

    def sliders_map(self, sliders: Sequence[float]) -> dict[Feature, float]:
        """``{Feature: slider}`` of a slider setting (k,)."""
        return {self.features[n]: float(s) for n, s in zip(self.fit_features, sliders,
                                                            strict=True)}

    def surface(self, sliders: Sequence[float]) -> tuple[trimesh.Trimesh, Tool | None] | None:
        """The edited surface of one slider setting (k,), and the edited Tool when the editor
        had to build one; None if the editor refuses the setting."""
        if not self.fit_features:
            return self.source_tool.mesh, self.source_tool
        try:
            if self._edit_mesh is not None:
                return self._edit_mesh(self.source_tool, self.sliders_map(sliders)), None
            tool = self._edit(self.source_tool, self.sliders_map(sliders))
        except ReasonerError:
            return None
        return tool.mesh, tool

    def candidate(self, sliders: Sequence[float]) -> Candidate | None:
        """Edit, sample and index one slider setting; None if the editor refuses it."""
        sliders = tuple(float(np.clip(s, -1.0, 1.0)) for s in sliders)
        edited = self.surface(sliders)
        if edited is None:
            return None
        mesh, tool = edited
        pts, nrm, area = surface_samples(mesh, self.config.model_points,
                                         np.random.default_rng(self.config.seed))
        radius = math.sqrt(area / (math.pi * len(pts)))
        return Candidate(sliders, tool, mesh, pts, nrm, cKDTree(pts), pts.mean(axis=0),
                         np.asarray(mesh.vertices, dtype=np.float64), radius)

    def live(self, problem: Problem, sliders: Sequence[float]) -> Candidate | None:
        """A live edit, cached for the rest of the fit (searches revisit settings)."""
        key = tuple(round(float(np.clip(v, -1.0, 1.0)), 9) for v in sliders)
        if key not in problem.cache:
            problem.cache[key] = self.candidate(key)
            problem.edits += 1
        return problem.cache[key]

    def tool_of(self, cand: Candidate) -> Tool:
        """The candidate's edited Tool, built on first use.

        Raises:
            ClassificationError: The editor refuses to build a Tool from a surface it made
                (an edit that only fails the Tool's own checks, e.g. a keypoint off the mesh).
        """
        if cand.tool is None:
            try:
                cand.tool = self._edit(self.source_tool, self.sliders_map(cand.sliders))
            except ReasonerError as exc:
                raise ClassificationError(
                    f"the fitted sliders {cand.sliders} give a surface but no valid tool: "
                    f"{exc}") from exc
        return cand.tool
