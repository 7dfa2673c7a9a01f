"""The joint optimiser (``method="joint"``): Gauss-Newton over the pose and the sliders at once.

The sequential search re-aligns every candidate edit from scratch (about 600 ICP runs and 250
edits per four-slider fit). Here the pose and the sliders are one unknown, and every step
moves both, so a fit needs a few tens of edits:

(a) **Multi-start.** The same start nodes as the sequential search (the source and a coarse
    slider lattice, built once per classifier). Each node's PCA poses (the sign / quarter-turn
    ambiguities) are scored on the coarse points without iterating; the best
    ``joint_candidates`` (node, pose) pairs get a few pose-only Gauss-Newton steps, and the
    best ``joint_starts`` nodes after that start (b).
(b) **Joint Gauss-Newton.** Every candidate surface is sampled at fixed faces and barycentric
    coordinates (:class:`~toolanalogy_reasoner.geometry.FixedSampler`), so its samples move
    smoothly with the sliders and their derivatives follow from the vertices'. The vertices'
    derivatives come from finite differences at the start (one edit per slider), then from
    Broyden updates with each accepted step's actual change (no extra edit). A step solves
    the normal equations of the objective's own distances, reweighted so that least squares
    minimises their mean (iteratively reweighted least squares; each observed point's along-
    normal and beyond-the-disc parts of its surfel distance, each visible model sample's
    point distance), with Levenberg-Marquardt damping; it is kept only if the objective, with
    its correspondences and visible samples found again, goes down. The pose is yaw and a
    horizontal translation in ``"se2z"`` mode with a support height (the lowest point stays
    on it, so a slider that moves the lowest vertex moves the whole tool vertically), plus
    the vertical translation without one, or a free rotation and translation in ``"se3"``.
(c) The start with the lowest objective wins; its sliders are rounded to ``1e-6`` (far below
    anything the fit resolves) so that last-bit differences of the linear algebra (a BLAS
    kernel, a thread count) never reach the result.

The objective is :mod:`.objective`'s visibility-aware Chamfer distance, estimated on the fixed
samples with area weights (a face an edit stretches keeps its samples, which then stand for
more surface). The small linear systems are solved in plain Python (a Cholesky
factorisation), which rounds the same everywhere.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from toolanalogy_reasoner.classify.chamfer.objective import Candidate, CandidateMaker, Problem
from toolanalogy_reasoner.geometry.chamfer import facing_weights
from toolanalogy_reasoner.geometry.pca import pca_candidates, xy_axis_angle, yaw_candidates
from toolanalogy_reasoner.geometry.surface import FixedSampler, Surface
from toolanalogy_reasoner.geometry.transforms import rotation_z

__all__ = ["SurfaceModel", "search_joint"]

_SOFT = 0.001  # [m] scale of the pseudo-Huber loss of every distance (see _loss)
_SLACK = 2.5  # in-plane offsets within this many surfel radii (point spacings) make no rows
_MAX_RELAX = 4.0  # largest over-relaxation factor of a Gauss-Newton step
_CENTRE_ROUNDS = 1  # rounds of centring each PCA start on the surface the camera sees
_PROBE_REACH = 0.05  # [m] the multi-start's first scoring caps every distance here
_NO_VIEW = 1e3  # [m] reverse-term cost of a pose that shows the camera no model sample
_SLIDER_DIGITS = 6  # decimals the fitted sliders are rounded to


def _loss(dist: np.ndarray) -> np.ndarray:
    """The robust distance ``sqrt(d^2 + soft^2) - soft`` [m]: ``d`` far off, ``d^2 / 2 soft``
    near zero, so its Gauss-Newton steps (weights ``1 / sqrt(d^2 + soft^2)``) are smooth."""
    return np.sqrt(dist * dist + _SOFT * _SOFT) - _SOFT


@dataclasses.dataclass
class _Node:
    """A start surface: its sliders (k,), samples, and per fixed tilt (3, 3) the xy axis
    angle [rad] and the top [m] of the tilted samples (for the PCA starts)."""

    sliders: tuple[float, ...]
    surface: Surface
    axes: list[tuple[np.ndarray, float, float]]
    jacobian: np.ndarray | None = None  # (v, 3, k) vertex derivative, once first needed


class SurfaceModel:
    """The joint optimiser's per-classifier data: the fixed sampler and the start surfaces.

    Args:
        maker: The classifier's candidate maker (its editor and settings).
        nodes: The multi-start candidates (:func:`~.sequential.start_nodes`), source first.

    Attributes:
        usable: Whether every start node shares the source's faces (the fixed sampling
            needs it); when not, the classifier falls back to the sequential search.
    """

    def __init__(self, maker: CandidateMaker, nodes: Sequence[Candidate]) -> None:
        self.maker = maker
        cfg = maker.config
        source = nodes[0].mesh
        self.sampler = FixedSampler(np.asarray(source.vertices), np.asarray(source.faces),
                                    cfg.model_points, np.random.default_rng(cfg.seed))
        self.usable = all(self.sampler.matches(n.mesh.faces) for n in nodes)
        tilts = [np.eye(3)] + ([np.diag([1.0, -1.0, -1.0])] if cfg.allow_flip else [])
        self.nodes: list[_Node] = []
        for cand in nodes if self.usable else ():
            surf = self.sampler.surface(cand.vertices)
            axes = [(tilt, xy_axis_angle(surf.points @ tilt.T),
                     float((surf.points @ tilt[2]).max())) for tilt in tilts]
            self.nodes.append(_Node(cand.sliders, surf, axes))

    def vertices(self, sliders: Sequence[float]) -> np.ndarray | None:
        """The edited vertices (v, 3) [m] of a slider setting; None if the editor refuses it
        (or makes a mesh with other faces, which the fixed samples cannot follow)."""
        edited = self.maker.surface(sliders)
        if edited is None or not self.sampler.matches(edited[0].faces):
            return None
        return np.asarray(edited[0].vertices, dtype=np.float64)

    def node_jacobian(self, index: int, problem: Problem) -> np.ndarray:
        """A start node's vertex derivative (v, 3, k) by each slider, by finite differences
        (one edit per slider, towards the middle of the range; zero where the editor refuses
        both sides), computed on first use and kept for the classifier's later fits."""
        node = self.nodes[index]
        if node.jacobian is None:
            step = self.maker.config.jacobian_step
            base = node.surface.vertices
            jac = np.zeros((*base.shape, len(node.sliders)))
            for j, value in enumerate(node.sliders):
                for sign in ((-1.0, 1.0) if value > 0 else (1.0, -1.0)):
                    sliders = list(node.sliders)
                    sliders[j] = float(np.clip(value + sign * step, -1.0, 1.0))
                    moved = None if sliders[j] == value else self.vertices(sliders)
                    problem.edits += 1
                    if moved is not None:
                        jac[:, :, j] = (moved - base) / (sliders[j] - value)
                        break
            node.jacobian = jac
        return node.jacobian


@dataclasses.dataclass
class _State:
    """A point of the search: sliders (k,), their surface, the pose (4, 4), its cost [m]."""

    sliders: np.ndarray
    surface: Surface
    transform: np.ndarray
    cost: float


@dataclasses.dataclass(frozen=True)
class _Terms:
    """The objective's correspondences at one pose: forward (observed -> model samples) and
    reverse (visible model samples -> observed), with their distances [m]."""

    idx: np.ndarray  # (n,) nearest sample of each observed point
    local: np.ndarray  # (n, 3) observed points in the model frame
    along: np.ndarray  # (n,) signed distance along the sample's normal
    across: np.ndarray  # (n, 3) the offset's part in the sample's plane
    excess: np.ndarray  # (n,) how far beyond the sample's disc
    forward: np.ndarray  # (n,) surfel distances
    visible: np.ndarray  # (m,) visible samples used
    offset: np.ndarray  # (m, 3) their world positions minus their observed partners
    reverse: np.ndarray  # (m,) their distances
    rev_weights: np.ndarray  # (m,) their weights: area times the camera's sampling of them
    cost: float


def _terms(problem: Problem, surf: Surface, transform: np.ndarray, obs: np.ndarray,
           cap: int) -> _Terms:
    """The objective at one pose, with what its linearisation needs."""
    rot, trans = transform[:3, :3], transform[:3, 3]
    local = np.einsum("ni,ij->nj", obs - trans, rot)
    _, idx = surf.tree.query(local, k=1)
    along, across, excess, forward = _surfel_parts(problem, surf, local, idx)
    total = problem.forward * float(_loss(forward).mean())
    visible = np.zeros(0, dtype=np.int64)
    rev_offset = np.zeros((0, 3))
    reverse = rev_weights = np.zeros(0)
    if problem.reverse > 0:
        pool = min(len(surf.points), 2 * cap)
        world = np.einsum("ij,nj->ni", rot, surf.points[:pool]) + trans
        seen = _seen(problem, world, np.einsum("ij,nj->ni", rot, surf.normals[:pool]))
        visible = np.flatnonzero(seen > 0)
        if len(visible):
            reverse, partner = problem.tree.query(world[visible], k=1)
            rev_offset = world[visible] - problem.tree.data[partner]
            rev_weights = surf.weights[visible] * seen[visible]
            total += problem.reverse * float(rev_weights @ _loss(reverse) / rev_weights.sum())
        else:
            total += problem.reverse * _NO_VIEW
    problem.evaluations += 1
    return _Terms(idx, local, along, across, excess, forward, visible, rev_offset, reverse,
                  rev_weights, total / (problem.forward + problem.reverse))


def _surfel_parts(problem: Problem, surf: Surface, local: np.ndarray, idx: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Observed points (n, 3) in the model frame against their nearest samples ``idx``:
    the offset along the sample's normal (n,), its in-plane part (n, 3), how far that
    reaches beyond the sample's disc (n,) and the surfel distance (n,) [m]."""
    offset = local - surf.points[idx]
    normals = surf.normals[idx]
    along = np.einsum("ij,ij->i", offset, normals)
    across = offset - along[:, None] * normals
    radius = surf.radii[idx] if problem.config.surfels else 0.0
    excess = np.maximum(np.sqrt(np.einsum("ij,ij->i", across, across)) - radius, 0.0)
    return along, across, excess, np.sqrt(along * along + excess * excess)


def _costs(problem: Problem, surf: Surface, transforms: Sequence[np.ndarray],
           obs: np.ndarray, cap: int, reach: float = math.inf) -> np.ndarray:
    """The objective (p,) [m] of one surface at several poses, with one tree query per
    direction for all of them (the multi-start's scoring); with ``reach`` [m] every
    distance is capped there (a cheaper query for poses far off)."""
    poses = np.asarray(transforms, dtype=np.float64)
    rot, trans = poses[:, :3, :3], poses[:, :3, 3]
    local = np.einsum("pni,pij->pnj", obs[None] - trans[:, None], rot)
    flat = local.reshape(-1, 3)
    near, idx = surf.tree.query(flat, k=1, distance_upper_bound=reach)
    found = np.isfinite(near)
    dist = np.full(len(flat), reach)
    dist[found] = _surfel_parts(problem, surf, flat[found], idx[found])[3]
    total = problem.forward * _loss(np.minimum(dist, reach)).reshape(len(poses), -1).mean(axis=1)
    if problem.reverse > 0:
        pool = min(len(surf.points), 2 * cap)
        world = np.einsum("pij,nj->pni", rot, surf.points[:pool]) + trans[:, None]
        normals = np.einsum("pij,nj->pni", rot, surf.normals[:pool])
        seen = _seen(problem, world.reshape(-1, 3), normals.reshape(-1, 3)).reshape(
            len(poses), pool) * surf.weights[:pool]
        where = seen > 0
        dist = np.zeros_like(seen)
        if where.any():
            dist[where] = np.minimum(problem.tree.query(
                world[where], k=1, distance_upper_bound=reach)[0], reach)
        mass = seen.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(mass > 0, (seen * _loss(dist)).sum(axis=1) / np.maximum(mass, 1e-300),
                            _NO_VIEW)
        total = total + problem.reverse * mean
    problem.evaluations += len(poses)
    return total / (problem.forward + problem.reverse)


def _seen(problem: Problem, world: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """How much each model sample counts in the reverse term (n,), from its world position
    and normal (n, 3): the camera's expected sampling of it
    (:func:`~toolanalogy_reasoner.geometry.facing_weights`) times the occlusion test; 1 for
    every sample without a camera."""
    if problem.camera is None:
        return np.ones(len(world))
    seen = facing_weights(world, normals, problem.camera,
                          foreshorten=problem.config.foreshortening)
    if problem.visibility is not None and seen.any():
        where = np.flatnonzero(seen > 0)
        seen[where] *= np.asarray(problem.visibility(world[where]), dtype=bool)
    return seen


class _Unknowns:
    """Which pose components and sliders a step solves for, and how points move with them.

    A step is ``(rotation (1 or 3), translation (2 or 3), sliders (k))``; a world point ``y``
    moves by ``rot x (y - c) + dt + R J ds`` (``c`` the model's centroid, ``J`` its slider
    derivative), plus a vertical shift when the support pins the lowest vertex.
    """

    def __init__(self, problem: Problem, k: int) -> None:
        self.mode = problem.config.mode
        self.pinned = problem.support is not None
        self.n_rot = 1 if self.mode == "se2z" else 3
        self.trans_axes = [0, 1] if self.pinned else [0, 1, 2]
        self.k = k
        self.size = self.n_rot + len(self.trans_axes) + k

    def columns(self, world: np.ndarray, centre: np.ndarray,
                slider_motion: np.ndarray | None) -> np.ndarray:
        """(n, 3, size): how the world points (n, 3) move with each unknown."""
        d = world - centre
        out = np.zeros((len(world), 3, self.size))
        if self.n_rot == 1:  # a yaw about the vertical
            out[:, 0, 0], out[:, 1, 0] = -d[:, 1], d[:, 0]
        else:  # omega x d for omega along x, y, z
            out[:, 1, 0], out[:, 2, 0] = -d[:, 2], d[:, 1]
            out[:, 0, 1], out[:, 2, 1] = d[:, 2], -d[:, 0]
            out[:, 0, 2], out[:, 1, 2] = -d[:, 1], d[:, 0]
        for col, axis in enumerate(self.trans_axes, start=self.n_rot):
            out[:, axis, col] = 1.0
        if self.k and slider_motion is not None:
            out[:, :, self.size - self.k:] = slider_motion
        return out

    def apply(self, transform: np.ndarray, step: np.ndarray, centre: np.ndarray
              ) -> np.ndarray:
        """The pose (4, 4) after a step's pose part (its vertical pin is set by the caller)."""
        if self.n_rot == 1:
            turn = rotation_z(float(step[0]))
        else:
            turn = _rodrigues(step[:3])
        shift = np.zeros(3)
        shift[self.trans_axes] = step[self.n_rot:self.n_rot + len(self.trans_axes)]
        out = np.eye(4)
        out[:3, :3] = turn @ transform[:3, :3]
        out[:3, 3] = turn @ (transform[:3, 3] - centre) + centre + shift
        return out


def _rodrigues(omega: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(omega))
    if angle < 1e-12:
        return np.eye(3)
    k = omega / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def _pin(problem: Problem, vertices: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """``transform`` with its vertical translation putting the lowest vertex on the support
    (unchanged without a support height)."""
    if problem.support is None:
        return transform
    out = transform.copy()
    out[2, 3] = float(problem.support) - float((vertices @ transform[2, :3]).min())
    return out


def _normal_equations(problem: Problem, surf: Surface, transform: np.ndarray, terms: _Terms,
                      unknowns: _Unknowns, vertex_jac: np.ndarray | None,
                      sampler: FixedSampler, spacing: float
                      ) -> tuple[list[list[float]], list[float], np.ndarray]:
    """The reweighted normal equations ``H x = -g`` of the objective at ``terms``, and the
    rotation centre (3,) [m] they use."""
    rot, trans = transform[:3, :3], transform[:3, 3]
    centre = rot @ surf.centroid + trans
    motion_f = motion_r = None
    if vertex_jac is not None and unknowns.k:
        lift = None
        if unknowns.pinned:  # the lowest vertex stays on the support
            low = int(np.argmin(surf.vertices @ transform[2, :3]))
            lift = -np.einsum("j,jk->k", transform[2, :3], vertex_jac[low])
        motion_f = _slider_motion(sampler, vertex_jac, terms.idx, rot, lift)
        motion_r = _slider_motion(sampler, vertex_jac, terms.visible, rot, lift)
    weight = problem.forward + problem.reverse
    # Forward: the observed point's offset from its sample, along the sample's normal and
    # beyond the sample's disc (the surfel distance's two parts); the model moves, so -.
    world_f = np.einsum("ij,nj->ni", rot, surf.points[terms.idx]) + trans
    w_f = problem.forward / (weight * len(terms.forward) * np.hypot(terms.forward, _SOFT))
    hess, grad = _rows(unknowns.columns(world_f, centre, motion_f),
                       np.einsum("ij,nj->ni", rot, surf.normals[terms.idx]),
                       np.einsum("ij,nj->ni", rot, terms.across), terms.along,
                       _beyond(terms.across, _SLACK * surf.radii[terms.idx]),
                       w_f, -1.0)
    if len(terms.visible):
        # Reverse: the sample's offset from its observed partner, split the same way about
        # the sample's normal, with the in-plane part counted beyond the observation's point
        # spacing only (a sample sliding along the observed surface finds a new partner).
        normal_r = np.einsum("ij,nj->ni", rot, surf.normals[terms.visible])
        along_r = np.einsum("ij,ij->i", terms.offset, normal_r)
        across_r = terms.offset - along_r[:, None] * normal_r
        world_r = np.einsum("ij,nj->ni", rot, surf.points[terms.visible]) + trans
        area = terms.rev_weights
        w_r = problem.reverse * area / (weight * float(area.sum())
                                        * np.hypot(terms.reverse, _SOFT))
        h_r, g_r = _rows(unknowns.columns(world_r, centre, motion_r), normal_r, across_r,
                         along_r, _beyond(across_r, _SLACK * spacing), w_r, 1.0)
        hess, grad = hess + h_r, grad + g_r
    return hess.tolist(), grad.tolist(), centre


def _beyond(across: np.ndarray, slack: np.ndarray | float) -> np.ndarray:
    """How far (n,) [m] the in-plane offsets (n, 3) reach beyond ``slack``."""
    return np.maximum(np.sqrt(np.einsum("ij,ij->i", across, across)) - slack, 0.0)


def _rows(cols: np.ndarray, normals: np.ndarray, across: np.ndarray, along: np.ndarray,
          excess: np.ndarray, weights: np.ndarray, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """Normal-equation terms ``(H, g)`` of residuals ``along`` (along ``normals``) and
    ``excess`` (along ``across``, where positive), whose points move with ``cols``
    (n, 3, size); ``sign`` -1 when the residual is the observed point minus the model's."""
    spread = np.sqrt(np.einsum("ij,ij->i", across, across))
    tangent = across / np.maximum(spread, 1e-300)[:, None]
    rows_a = sign * np.einsum("ni,nip->np", normals, cols)
    rows_e = sign * np.einsum("ni,nip->np", tangent, cols) * (excess > 0)[:, None]
    hess = (np.einsum("n,np,nq->pq", weights, rows_a, rows_a)
            + np.einsum("n,np,nq->pq", weights, rows_e, rows_e))
    grad = (np.einsum("n,np,n->p", weights, rows_a, along)
            + np.einsum("n,np,n->p", weights, rows_e, excess))
    return hess, grad


def _slider_motion(sampler: FixedSampler, vertex_jac: np.ndarray, samples: np.ndarray,
                   rot: np.ndarray, lift: np.ndarray | None) -> np.ndarray:
    """(n, 3, k): how the given samples move in the world with each slider."""
    corners = vertex_jac[sampler.corners[samples]]  # (n, 3 corners, 3, k)
    local = np.einsum("nc,ncik->nik", sampler.bary[samples], corners)
    world = np.einsum("ij,njk->nik", rot, local)
    if lift is not None:
        world[:, 2, :] += lift
    return world


def _solve(hess: list[list[float]], grad: list[float], damping: float,
           free: Sequence[bool]) -> list[float]:
    """``-(H + damping diag(H))^-1 g`` over the free unknowns (the rest stay 0), by a
    Cholesky factorisation in Python floats."""
    keep = [i for i, f in enumerate(free) if f]
    n = len(keep)
    a = [[hess[i][j] for j in keep] for i in keep]
    scale = max((a[i][i] for i in range(n)), default=0.0)
    for i in range(n):
        a[i][i] += damping * a[i][i] + 1e-12 * scale + 1e-30
    low = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = a[i][j] - sum(low[i][m] * low[j][m] for m in range(j))
            if i == j:
                low[i][i] = math.sqrt(max(s, 1e-300))
            else:
                low[i][j] = s / low[j][j]
    y = [0.0] * n
    for i in range(n):
        y[i] = (-grad[keep[i]] - sum(low[i][m] * y[m] for m in range(i))) / low[i][i]
    x = [0.0] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(low[m][i] * x[m] for m in range(i + 1, n))) / low[i][i]
    out = [0.0] * len(free)
    for i, value in zip(keep, x, strict=True):
        out[i] = value
    return out


class _Fit:
    """One object's joint fit: the edits it made (cached) and its steps."""

    def __init__(self, problem: Problem, model: SurfaceModel) -> None:
        self.problem = problem
        self.model = model
        self.cache: dict[tuple[float, ...], Surface | None] = {}
        # The observation's point spacing [m]: median distance to the nearest other point.
        tree = problem.tree
        probe = tree.data[:min(len(tree.data), 256)]
        self.spacing = float(np.median(tree.query(probe, k=2)[0][:, 1])) if len(
            tree.data) > 1 else 0.0

    def surface(self, sliders: Sequence[float]) -> Surface | None:
        key = tuple(round(float(np.clip(v, -1.0, 1.0)), 9) for v in sliders)
        if key not in self.cache:
            vertices = self.model.vertices(key)
            self.problem.edits += 1
            self.cache[key] = None if vertices is None else self.model.sampler.surface(vertices)
        return self.cache[key]

    def state(self, sliders: np.ndarray, surf: Surface, transform: np.ndarray, obs: np.ndarray,
              cap: int) -> tuple[_State, _Terms]:
        transform = _pin(self.problem, surf.vertices, transform)
        terms = _terms(self.problem, surf, transform, obs, cap)
        return _State(np.asarray(sliders, dtype=float), surf, transform, terms.cost), terms

    def descend(self, state: _State, terms: _Terms, obs: np.ndarray, cap: int,
                iterations: int, vertex_jac: np.ndarray | None) -> _State:
        """Gauss-Newton steps from ``state``; with ``vertex_jac`` (v, 3, k) the sliders move
        too (and the derivative is updated by Broyden's rule), else only the pose.

        Each step is the reweighted normal equations' solution times an over-relaxation
        factor that doubles after a kept step and shrinks fourfold after a rejected one: the
        reweighted (majorising) steps of a partial view, with correspondences that move, fall
        short of the minimum by a factor of 2-4, so the full step alone converges slowly.
        """
        problem, cfg = self.problem, self.problem.config
        unknowns = _Unknowns(problem, len(state.sliders))
        sampler = self.model.sampler
        relax = 1.0
        for _ in range(max(0, iterations)):
            hess, grad, centre = _normal_equations(problem, state.surface, state.transform,
                                                   terms, unknowns, vertex_jac, sampler,
                                                   self.spacing)
            free = [True] * (unknowns.size - unknowns.k) + [
                vertex_jac is not None and bool(np.any(vertex_jac[:, :, j]))
                for j in range(unknowns.k)]
            step = self._capped(np.asarray(_solve(hess, grad, 1e-4, free)) * relax, unknowns.k)
            sliders = np.clip(state.sliders + step[unknowns.size - unknowns.k:], -1.0, 1.0)
            surf = state.surface if not np.any(sliders != state.sliders) else self.surface(
                sliders)
            trial = None
            if surf is not None:
                trial, trial_terms = self.state(sliders, surf, unknowns.apply(
                    state.transform, step, centre), obs, cap)
            if trial is None or trial.cost >= state.cost:
                relax /= 4.0
                if relax < 1e-3:
                    break
                continue
            gain = state.cost - trial.cost
            if vertex_jac is not None and surf is not state.surface:
                vertex_jac = _broyden(vertex_jac, surf.vertices - state.surface.vertices,
                                      sliders - state.sliders)
            state, terms = trial, trial_terms
            relax = min(relax * 2.0, _MAX_RELAX)
            if gain < cfg.joint_tolerance:
                break
        return state

    def _capped(self, step: np.ndarray, k: int) -> np.ndarray:
        """``step`` scaled down so that no slider moves more than ``joint_max_step``."""
        cap = self.problem.config.joint_max_step
        biggest = float(np.abs(step[len(step) - k:]).max()) if k else 0.0
        return step * (cap / biggest) if biggest > cap else step


def _broyden(jac: np.ndarray, change: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Broyden's rank-one update of the vertex derivative (v, 3, k) with an actual vertex
    change (v, 3) for a slider step (k,)."""
    norm = float(step @ step)
    if norm <= 0.0:
        return jac
    miss = change - np.einsum("vik,k->vi", jac, step)
    return jac + np.einsum("vi,k->vik", miss, step / norm)


def _multistart(fit: _Fit) -> list[tuple[_State, int]]:
    """(a): every start node's PCA poses scored on the coarse points, the best few refined by
    pose-only steps and re-scored on the search points; ``(state, node index)`` per node,
    best first."""
    problem, cfg = fit.problem, fit.problem.config
    coarse_cap = min(cfg.reverse_points, len(problem.coarse))
    probe = problem.coarse[:cfg.joint_probe_points]
    scored = []
    for order, node in enumerate(fit.model.nodes):
        surf = node.surface
        poses = _centre_on_view(problem, surf, _pca_poses(problem, node), probe, len(probe),
                                _CENTRE_ROUNDS)
        costs = _costs(problem, surf, poses, probe, len(probe), _PROBE_REACH)
        scored += [(float(c), order, len(scored) + i, pose)
                   for i, (c, pose) in enumerate(zip(costs, poses, strict=True))]
    scored.sort(key=lambda item: item[:3])
    refined: dict[int, tuple[float, int, _State]] = {}
    for _, order, _, pose in scored[:max(1, cfg.joint_candidates)]:
        node = fit.model.nodes[order]
        state, terms = fit.state(np.asarray(node.sliders), node.surface, pose, problem.coarse,
                                 coarse_cap)
        state = fit.descend(state, terms, problem.coarse, coarse_cap, cfg.coarse_icp_iterations,
                            None)
        if order not in refined or state.cost < refined[order][0]:
            refined[order] = (state.cost, order, state)
    best = sorted(refined.values(), key=lambda item: item[:2])[:max(1, cfg.joint_starts)]
    out = []
    for _, order, state in best:
        state, terms = fit.state(state.sliders, state.surface, state.transform, problem.search,
                                 cfg.reverse_points)
        out.append((fit.descend(state, terms, problem.search, cfg.reverse_points,
                                cfg.coarse_icp_iterations, None), order))
    out.sort(key=lambda item: (item[0].cost, item[1]))
    return out


def _pca_poses(problem: Problem, node: _Node) -> list[np.ndarray]:
    """A start node's PCA starts against the coarse points (:func:`yaw_candidates` from the
    node's precomputed axes in ``"se2z"`` mode, :func:`pca_candidates` in ``"se3"``)."""
    if problem.config.mode == "se3":
        return pca_candidates(node.surface.points, problem.coarse, mode="se3")
    centroid = node.surface.points.mean(axis=0)
    poses = []
    for tilt, angle, top in node.axes:
        pinned = None
        if problem.support is not None:
            pinned = float(problem.support) - float((node.surface.vertices @ tilt[2]).min())
        poses += yaw_candidates(problem.coarse, source_angle=angle, source_centroid=centroid,
                                tilt=tilt, source_top=top, fixed_z=pinned)
    return poses


def _centre_on_view(problem: Problem, surf: Surface, poses: Sequence[np.ndarray],
                    obs: np.ndarray, cap: int, rounds: int = _CENTRE_ROUNDS) -> list[np.ndarray]:
    """The poses (4, 4) shifted (horizontally when the support pins the height) so that the
    centroid of the model surface the camera would see lands on the observed centroid: a
    partial view's centroid lies on its visible side, which the whole model's does not."""
    pool = min(len(surf.points), 2 * cap)
    points, normals, area = surf.points[:pool], surf.normals[:pool], surf.weights[:pool]
    axes = [0, 1] if problem.support is not None else [0, 1, 2]
    target = obs.mean(axis=0)
    out = np.array(poses, dtype=np.float64)
    for _ in range(rounds):
        rot, trans = out[:, :3, :3], out[:, :3, 3]
        world = np.einsum("pij,nj->pni", rot, points) + trans[:, None]
        seen = _seen(problem, world.reshape(-1, 3),
                     np.einsum("pij,nj->pni", rot, normals).reshape(-1, 3)).reshape(
                         len(out), pool) * area
        mass = seen.sum(axis=1)
        centre = np.einsum("pn,pni->pi", seen, world) / np.maximum(mass, 1e-300)[:, None]
        shift = np.where(mass[:, None] > 0, target - centre, 0.0)
        out[:, axes, 3] += shift[:, axes]
    return list(out)


def search_joint(problem: Problem, maker: CandidateMaker,
                 model: SurfaceModel) -> tuple[Candidate, np.ndarray, int]:
    """The joint search: the best candidate, its pose (4, 4) and the live edits made."""
    cfg = problem.config
    fit = _Fit(problem, model)
    k = len(maker.fit_features)
    best: _State | None = None
    for state, order in _multistart(fit):
        terms = _terms(problem, state.surface, state.transform, problem.search,
                       cfg.reverse_points)
        jac = model.node_jacobian(order, problem) if k else None
        result = fit.descend(state, terms, problem.search, cfg.reverse_points,
                             cfg.joint_iterations, jac)
        if best is None or result.cost < best.cost:
            best = result
    assert best is not None
    sliders = tuple(round(float(s), _SLIDER_DIGITS) for s in best.sliders)
    cand = maker.candidate(sliders)
    problem.edits += 1
    if cand is None:  # the rounding crossed into a setting the editor refuses
        sliders = tuple(float(s) for s in best.sliders)
        cand = maker.candidate(sliders)
    assert cand is not None
    return cand, _pin(problem, cand.vertices, best.transform), problem.edits
