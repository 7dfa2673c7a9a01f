"""Surface samples that move with a mesh's vertices: one sampling for a family of meshes.

The Chamfer fit scores many edits of one tool, and an edit moves the tool's vertices but keeps
its faces (a longer shaft stretches the same triangles). :class:`FixedSampler` draws its
samples once, as faces and barycentric coordinates on a reference mesh, and places them on any
mesh with the same faces from its vertices alone. A sample then moves continuously with the
vertices, so a cost over the samples changes smoothly with an edit (a fresh area-uniform
sample of every edit jitters it by the sampling noise), and the samples' derivatives with
respect to an edit follow from the vertices' by the same barycentric map
(:meth:`FixedSampler.map`).

A face an edit stretches keeps its number of samples, so its samples thin out: each sample
carries a weight, its face's area over that face's reference area (:attr:`Surface.weights`),
and a weighted mean over the samples estimates the area-uniform mean. Each sample's surfel
radius (the disc of surface it stands for, see :func:`~toolanalogy_reasoner.geometry.icp`'s
``surfel_radius``) grows with the square root of that ratio.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial import cKDTree

from toolanalogy_reasoner.geometry.chamfer import GeometryError, _check_rng

__all__ = ["FixedSampler", "Surface", "face_areas"]


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Areas (f,) [m^2] and unit normals (f, 3) of a mesh's triangles (zero normals for
    degenerate ones)."""
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    double = np.sqrt(np.einsum("ij,ij->i", cross, cross))
    normals = cross / np.maximum(double, 1e-300)[:, None]
    return 0.5 * double, normals


@dataclasses.dataclass
class Surface:
    """Samples of one mesh of a :class:`FixedSampler`'s family.

    Attributes:
        vertices: The mesh's vertices (v, 3) [m].
        points: Samples (n, 3) [m].
        normals: Their faces' unit outward normals (n, 3).
        weights: Area weights (n,): the sample's face area over its reference area.
        radii: Surfel radii (n,) [m]: ``sqrt(disc area / pi)`` of the surface each sample
            stands for.
        tree: KD-tree of ``points``.
        area: The mesh's surface area [m^2].
    """

    vertices: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    radii: np.ndarray
    tree: cKDTree
    area: float

    @property
    def centroid(self) -> np.ndarray:
        """Area-weighted mean of the samples (3,) [m]."""
        return (self.weights @ self.points) / float(self.weights.sum())


class FixedSampler:
    """Area-uniform samples of a reference mesh, re-placed on meshes that share its faces.

    The faces and barycentric coordinates are drawn as
    :func:`~toolanalogy_reasoner.geometry.sample_surface` draws them from the same generator,
    so on the reference vertices the samples are the ones it gives.

    Args:
        vertices: The reference mesh's vertices (v, 3) [m].
        faces: Its faces (f, 3), shared by every mesh this sampler places samples on.
        n: Number of samples (>= 1).
        rng: The only source of randomness.

    Raises:
        GeometryError: n < 1, a mesh without area, or ``rng`` not a Generator.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, n: int,
                 rng: np.random.Generator) -> None:
        rng = _check_rng(rng)
        if int(n) < 1:
            raise GeometryError(f"cannot sample {n} points; ask for at least 1")
        self.faces = np.asarray(faces, dtype=np.int64)
        vertices = np.asarray(vertices, dtype=np.float64)
        areas, _ = face_areas(vertices, self.faces)
        total = float(areas.sum())
        if not np.isfinite(total) or total <= 0.0:
            raise GeometryError("the mesh has no surface area to sample (no faces or "
                                "degenerate faces); check that the tool's mesh is valid")
        self.face_of = rng.choice(len(areas), size=int(n), p=areas / total)
        r1 = np.sqrt(rng.random(int(n)))
        r2 = rng.random(int(n))
        self.bary = np.stack([1.0 - r1, r1 * (1.0 - r2), r1 * r2], axis=1)  # (n, 3)
        self.corners = self.faces[self.face_of]  # (n, 3) vertex indices
        self.reference_areas = areas[self.face_of]  # (n,)
        self.reference_total = total
        self.n_vertices = len(vertices)

    def __len__(self) -> int:
        return len(self.face_of)

    def matches(self, faces: np.ndarray) -> bool:
        """Whether a mesh with these faces belongs to the family."""
        faces = np.asarray(faces)
        return faces.shape == self.faces.shape and bool(np.array_equal(faces, self.faces))

    def map(self, per_vertex: np.ndarray) -> np.ndarray:
        """Per-vertex vectors (v, 3, ...) carried to the samples (n, 3, ...) by the
        barycentric map (positions, or their derivatives)."""
        arr = np.asarray(per_vertex, dtype=np.float64)
        corners = arr[self.corners]  # (n, 3 corners, 3, ...)
        return np.einsum("nc,nc...->n...", self.bary, corners)

    def surface(self, vertices: np.ndarray) -> Surface:
        """The samples on the mesh with these vertices (v, 3) [m] and the family's faces.

        Raises:
            GeometryError: The vertex count differs from the reference mesh's.
        """
        vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        if vertices.shape != (self.n_vertices, 3):
            raise GeometryError(f"expected vertices ({self.n_vertices}, 3) of the sampler's "
                                f"mesh family, got {vertices.shape}")
        areas, normals = face_areas(vertices, self.faces)
        points = np.ascontiguousarray(self.map(vertices))
        ratio = areas[self.face_of] / self.reference_areas
        radii = np.sqrt(ratio * self.reference_total / (math.pi * len(self)))
        return Surface(vertices, points, np.ascontiguousarray(normals[self.face_of]), ratio,
                       radii, cKDTree(points), float(areas.sum()))
