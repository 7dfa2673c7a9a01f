"""Part segmentation of unlabelled meshes (SAMPart3D's role) and its evaluation.

:func:`segment_mesh` splits one triangle mesh with no parts into parts named by their role, from
the geometry alone (and the grasp keypoint when one is given):

* **Stick-like objects** (long and thin: sticks, canes, crowbars, spoons, spatulas). Surface
  samples are joined into a k-nearest-neighbour graph and every sample gets its geodesic
  distance ``t`` from the handle end (the end nearer the grasp keypoint, else the end whose
  straight run is longer). Slicing the samples by ``t`` gives a centre line and a cross-section
  radius profile that follow the object round its bends. The handle grows from its end while
  the centre line stays straight and the cross-section does not widen; where it bends (a
  blade, a hook, a crook) or widens (a spoon's bowl, a spatula's blade) the head begins. A bend
  names the parts ``shaft`` / ``blade``, a widening ``handle`` / ``head``; an object that never
  bends or widens is one ``handle`` (a rod).
* **Platforms and containers** (everything else). Horizontal surfaces (normals within 25 deg
  of vertical) that cover much of the footprint at one height are *plates*. The topmost plate
  is the ``top``; a plate on the floor is the ``floor``; a plate in between is a ``shelf``.
  Material between the plates is ``walls`` when it runs round the outline (a crate's sides,
  a stepper's risers) and ``legs`` when it stands in separate posts. A closed box (plates at
  the floor and the top, walls all round) is one ``body``, with a ``top`` (a lid) above an
  internal seam plate when there is one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from toolanalogy_envs.assembly import Assembly, BowlShell, Box, Cylinder, Part
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.editing.measure import matrix_to_rpy
from toolanalogy_reasoner.segmentation.platforms import _platform_split
from toolanalogy_reasoner.segmentation.sticks import (
    _knn_graph,
    _samples,
    _stick_split,
)
from toolanalogy_reasoner.segmentation.types import Segmentation, SegmenterConfig

__all__ = ["segment_mesh", "segment_tool"]


def segment_mesh(mesh: trimesh.Trimesh, *, grasp: Sequence[float] | np.ndarray | None = None,
                 config: SegmenterConfig | None = None) -> Segmentation:
    """Split an unlabelled mesh into parts named by role.

    Args:
        mesh: One triangle mesh [m] resting with z up (the tool frame convention).
        grasp: The grasp keypoint (3,) [m], if known: it marks the handle end of a stick.
        config: Segmenter parameters.

    Returns:
        The :class:`Segmentation`; its ``parts`` are sub-meshes of (a subdivided copy of)
        ``mesh``, and its ``assembly`` a primitive part tree approximating the object.

    Raises:
        SegmentationError: The mesh is empty or not finite.
    """
    config = config or SegmenterConfig()
    points, normals = _samples(mesh, config)
    grasp_arr = None if grasp is None else np.asarray(grasp, dtype=float).reshape(3)
    graph = _knn_graph(points, config.neighbours)
    labels, t, boundary, kind, elongation = _stick_split(points, graph, grasp_arr, config)
    if elongation < config.min_elongation:
        labels, kind = _platform_split(mesh, points, normals, config)
        t, boundary = None, None
    labels = _absorb_small(points, labels, config.min_part_fraction)
    # Canonical order: from the handle end (sticks) or from the floor up (the first is the root).
    key = t if t is not None else points[:, 2]
    order = sorted(set(labels), key=lambda name: float(np.mean(key[labels == name])))
    parts = _part_meshes(mesh, points, labels, order)
    seg = Segmentation(parts=parts, kind=kind, points=points, labels=labels, axis_t=t,
                       boundary_t=boundary)
    try:
        assembly = _approximate_assembly(seg)
    except ToolAnalogyError:  # a degenerate piece has no primitive: no approximation
        assembly = None
    return dataclasses.replace(seg, assembly=assembly)


def _absorb_small(points: np.ndarray, labels: np.ndarray, fraction: float) -> np.ndarray:
    labels = labels.copy()
    while True:
        names, counts = np.unique(labels, return_counts=True)
        if len(names) <= 1:
            return labels
        small = names[counts < fraction * len(labels)]
        if len(small) == 0:
            return labels
        victim = small[np.argmin(counts[np.isin(names, small)])]
        keep = labels != victim
        _, idx = cKDTree(points[keep]).query(points[~keep])
        labels[~keep] = labels[keep][idx]


def _part_meshes(mesh: trimesh.Trimesh, points: np.ndarray, labels: np.ndarray,
                 order: Sequence[str]) -> dict[str, trimesh.Trimesh]:
    # Split long faces (a rod's side) so the cut between two parts can fall inside them.
    max_edge = float(max(mesh.extents)) / 30
    try:
        verts, faces = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge,
                                                        max_iter=6)
        work = trimesh.Trimesh(verts, faces, process=False)
    except ValueError:
        work = mesh
    _, idx = cKDTree(points).query(work.triangles_center)
    face_labels = labels[idx]
    out = {}
    for name in order:
        sel = np.flatnonzero(face_labels == name)
        if len(sel):
            piece = work.submesh([sel], append=True)
            assert isinstance(piece, trimesh.Trimesh)
            out[str(name)] = piece
    return out


def _approximate_assembly(seg: Segmentation) -> Assembly:
    """A coarse primitive part tree for the segmented parts (keypoints are added later).

    Sticks: the handle becomes a Cylinder along its centre line, the head a Box (a blade or a
    flat head) or a BowlShell (a concave head) hanging from the handle's end. Other objects:
    one axis-aligned Box per part, all hanging from the first (exact for a solid box).
    """
    if seg.kind in ("stick", "rod"):
        assert seg.axis_t is not None
        names = list(seg.parts)
        handle = names[0]
        mask = seg.labels == handle
        hpts, ht = seg.points[mask], seg.axis_t[mask]
        start = hpts[ht <= np.quantile(ht, 0.05)].mean(axis=0)
        end = hpts[ht >= np.quantile(ht, 0.95)].mean(axis=0)
        rot = _frame(end - start)
        local = (hpts - start) @ rot
        x0, x1 = float(local[:, 0].min()), float(local[:, 0].max())
        radius = max(float(np.median(np.linalg.norm(local[:, 1:], axis=1))), 1e-3)
        origin = start + x0 * rot[:, 0]
        length = max(x1 - x0, 2e-3)
        parts = [Part(handle, Cylinder(radius, length), rpy=_rpy(rot), offset=_vec3(origin))]
        if len(names) > 1:
            head = names[1]
            mask = seg.labels == head
            pts, tt = seg.points[mask], seg.axis_t[mask]
            joint = origin + length * rot[:, 0]
            tip = pts[tt >= np.quantile(tt, 0.95)].mean(axis=0)
            hrot = _frame(tip - joint)
            hl = (pts - joint) @ hrot
            lo, hi = hl.min(axis=0), hl.max(axis=0)
            ext = np.maximum(hi - lo, 2e-3)
            shape: BowlShell | Box
            if head == "head" and ext[2] > 0.2 * ext[1]:
                thickness = min(0.004, 0.5 * float(ext[2]))
                shape = BowlShell(float(ext[0]), float(ext[1]),
                                  depth=max(float(ext[2]) - thickness, 0.0), thickness=thickness)
                box_origin = np.array([lo[0], (lo[1] + hi[1]) / 2, hi[2]])  # the rim's start
            else:
                shape = Box(_vec3(ext))
                box_origin = np.array([lo[0], (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2])
            offset = rot.T @ (hrot @ box_origin)  # from the handle's end, in the handle frame
            parts.append(Part(head, shape, parent=handle, anchor=(1.0, 0.0, 0.0),
                              rpy=_rpy(rot.T @ hrot), offset=_vec3(offset)))
        return Assembly(parts, {})
    parts, root, root_origin = [], None, np.zeros(3)
    for name, mesh in seg.parts.items():
        lo, hi = mesh.bounds
        size = tuple(float(v) for v in np.maximum(hi - lo, 1e-3))
        origin = np.array([lo[0], (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2])
        if root is None:
            root, root_origin = name, origin
            parts.append(Part(name, Box(_vec3(size)), offset=_vec3(origin)))
        else:
            parts.append(Part(name, Box(_vec3(size)), parent=root, anchor=(0.0, 0.0, 0.0),
                              offset=_vec3(origin - root_origin)))
    return Assembly(parts, {})


def _anchor_keypoints(assembly: Assembly, seg: Segmentation,
                      keypoints) -> Assembly:
    """Re-anchor tool-frame keypoints on the parts of an approximate assembly."""
    poses = assembly.world_transforms()
    anchored = {}
    for name, point in keypoints.items():
        point = np.asarray(point, dtype=float)
        part = str(seg.label_points(point[None])[0])
        pose = poses[part]
        local = pose[:3, :3].T @ (point - pose[:3, 3])
        scales = np.maximum(np.asarray(assembly.parts[part].shape.half_widths, dtype=float), 1e-9)
        anchored[name] = (part, _vec3(local / scales))
    return Assembly(list(assembly.parts.values()), anchored)


def _frame(axis: np.ndarray) -> np.ndarray:
    x = axis / max(np.linalg.norm(axis), 1e-12)
    z = np.array([0.0, 0.0, 1.0]) - x[2] * x
    if np.linalg.norm(z) < 1e-6:
        z = np.array([0.0, 1.0, 0.0]) - x[1] * x
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def _vec3(values) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _rpy(rot: np.ndarray) -> tuple[float, float, float]:
    return matrix_to_rpy(rot)


def segment_tool(tool: Tool, *, use_grasp: bool = True,
                 config: SegmenterConfig | None = None) -> Tool:
    """The tool with its mesh segmented, ready for the editor.

    The result keeps the tool's mesh, mass, keypoints and friction; ``parts`` are the
    segmented pieces of its mesh, and ``assembly`` the coarse primitive tree of
    :attr:`Segmentation.assembly` with the tool's keypoints anchored on it, so features can be
    measured on the real pieces and edits produce the primitive approximation.
    ``metadata["segmentation"]`` records the kind of object and the roles found.
    """
    seg = segment_mesh(tool.mesh, grasp=tool.keypoints.get("grasp") if use_grasp else None,
                       config=config)
    assembly = None if seg.assembly is None else _anchor_keypoints(seg.assembly, seg,
                                                                   tool.keypoints)
    meta = dict(tool.metadata)
    meta["segmentation"] = {"kind": seg.kind, "roles": seg.roles}
    return dataclasses.replace(tool, parts=dict(seg.parts), assembly=assembly, metadata=meta)

