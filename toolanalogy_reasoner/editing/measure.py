"""Measures: reading a feature's physical value back from a tool's geometry (or its mass).

Every measure works on any tool: from the part tree's world transforms and shape parameters
when the tool has one, else from a principal-axis fit of each named part mesh.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import trimesh

from toolanalogy_envs.assembly import (
    BowlShell,
    Box,
    MeshShape,
    Shape,
)
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.editing.grammar import _TOOL_AXIS, _WHOLE_TOOL, EditError

__all__ = ["matrix_to_rpy", "measure_operation", "part_frames", "whole_tool_measure"]

_BASE_BAND = 0.02  # [m] vertices this close to the floor form the footprint


_TOP_BAND = 0.005  # [m] vertices this close to the top form the top surface


def matrix_to_rpy(rot: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] with ``rpy_to_matrix(rpy) == rot`` (R = Rz Ry Rx)."""
    rot = np.asarray(rot, dtype=float)
    pitch = math.asin(float(np.clip(-rot[2, 0], -1.0, 1.0)))
    if abs(rot[2, 0]) < 1.0 - 1e-9:
        roll = math.atan2(rot[2, 1], rot[2, 2])
        yaw = math.atan2(rot[1, 0], rot[0, 0])
    else:  # gimbal lock: fold the roll into the yaw
        roll = 0.0
        yaw = math.atan2(-rot[0, 1], rot[1, 1])
    return (roll, pitch, yaw)


def _vec3(values: Sequence[float]) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(angle, axis)[:3, :3]


def _pca_frame(points: np.ndarray) -> np.ndarray:
    """A pose (4, 4) whose x axis is the points' principal axis and origin their centroid."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    rot = vt.T.copy()
    if np.linalg.det(rot) < 0:
        rot[:, 2] *= -1
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = centre
    return pose


def part_frames(tool: Tool) -> dict[str, np.ndarray]:
    """Pose (4, 4) of every part in the tool frame, x along the part's axis.

    From the part tree when the tool has one; otherwise from a principal-axis fit of each
    part's mesh (``tool.parts``), so measures also work on tools given only as named meshes.
    """
    if tool.assembly is not None:
        return tool.assembly.world_transforms()
    if not tool.parts:
        raise EditError(f"tool {tool.name!r} has no parts; segment it first "
                        "(toolanalogy_reasoner.segmentation.segment_tool) or build it from an "
                        "Assembly")
    return {name: _pca_frame(np.asarray(mesh.vertices)) for name, mesh in tool.parts.items()}


def _local_vertices(mesh: trimesh.Trimesh, pose: np.ndarray) -> np.ndarray:
    return (np.asarray(mesh.vertices) - pose[:3, 3]) @ pose[:3, :3]


def _local_extents(mesh: trimesh.Trimesh, pose: np.ndarray) -> np.ndarray:
    return np.ptp(_local_vertices(mesh, pose), axis=0)


def whole_tool_measure(mesh: trimesh.Trimesh, operation: str) -> float:
    """A whole-tool quantity of a mesh resting with z up (the library's ground-truth rules).

    ``footprint_width`` / ``footprint_depth``: y / x extent [m] of the base, the vertices in
    the lowest 2 cm; ``height``: z extent [m]; ``top_area``: x extent times y extent [m^2] of
    the vertices in the topmost 5 mm (an open container's opening counts).
    """
    vertices = np.asarray(mesh.vertices)
    z_min, z_max = vertices[:, 2].min(), vertices[:, 2].max()
    if operation == "height":
        return float(z_max - z_min)
    if operation in ("footprint_width", "footprint_depth"):
        base = vertices[vertices[:, 2] <= z_min + _BASE_BAND]
        return float(np.ptp(base[:, _TOOL_AXIS[operation]]))
    if operation == "top_area":
        top = vertices[vertices[:, 2] >= z_max - _TOP_BAND]
        return float(np.ptp(top[:, 0]) * np.ptp(top[:, 1]))
    raise EditError(f"{operation!r} is not a whole-tool measure")


def _interior_angle(parent_pose: np.ndarray, child_pose: np.ndarray) -> float:
    u, d = parent_pose[:3, 0], child_pose[:3, 0]
    return float(np.arccos(np.clip(np.dot(-u, d) / (np.linalg.norm(u) * np.linalg.norm(d)),
                                   -1.0, 1.0)))


def _section_axes(shape: Shape, extents: np.ndarray | None = None) -> tuple[int, int]:
    """(thickness axis, width axis) of a part: the smaller and larger of local y and z."""
    if isinstance(shape, Box):
        ey, ez = shape.size[1], shape.size[2]
    elif extents is not None:
        ey, ez = float(extents[1]), float(extents[2])
    elif isinstance(shape, MeshShape):
        ey, ez = (float(e) for e in shape.trimesh_mesh.extents[1:])
    else:
        return (2, 1)
    return (1, 2) if ey < ez else (2, 1)


def measure_operation(tool: Tool, operation: str, part: str | None, axis: int | None) -> float:
    """Physical value [unit] of ``operation`` on ``part``, read back from the tool's geometry."""
    if operation == "mass":
        return float(tool.mass)
    if operation in _WHOLE_TOOL:
        return whole_tool_measure(tool.mesh, operation)
    if operation == "center_of_mass":
        com, _ = tool.inertia()
        return float(com[2] - tool.mesh.bounds[0, 2])
    if part is None or part not in tool.parts:
        raise EditError(f"tool {tool.name!r} has no part {part!r} to measure {operation!r} on; "
                        f"its parts are: {', '.join(tool.parts) or '(none)'}")
    frames = part_frames(tool)
    mesh = tool.parts[part]
    if operation == "rotate":
        return _measure_angle(tool, part, frames)
    ext = _local_extents(mesh, frames[part])
    shape = tool.assembly.parts[part].shape if tool.assembly is not None else None
    if operation == "scale_length":
        return float(ext[0])
    if operation == "scale_cross_section":
        return float(min(ext[1], ext[2]))
    if operation in ("scale_thickness", "scale_width"):
        if isinstance(shape, BowlShell) and operation == "scale_thickness":
            return float(shape.thickness)
        if isinstance(shape, BowlShell):
            return float(ext[1])
        if shape is None or axis is None:
            thick, wide = (1, 2) if ext[1] < ext[2] else (2, 1)
            axis = thick if operation == "scale_thickness" else wide
        return float(ext[axis])
    if operation == "bowl_depth":
        if not isinstance(shape, BowlShell):
            raise EditError(f"part {part!r} of {tool.name!r} is not a BowlShell, so it has no "
                            "bowl depth to measure")
        return float(ext[2] - shape.thickness)
    raise EditError(f"cannot measure operation {operation!r}")


def _measure_angle(tool: Tool, part: str, frames: Mapping[str, np.ndarray]) -> float:
    if tool.assembly is not None:
        parent = tool.assembly.parts[part].parent
        if parent is None:
            raise EditError(f"part {part!r} of {tool.name!r} is the root: it has no parent, so "
                            "there is no angle to measure")
        return _interior_angle(frames[parent], frames[part])
    # Named meshes without a tree: the parent is the other part closest to this one; axes are
    # principal axes oriented away from the joint (where the two meshes touch).
    child = tool.parts[part]
    others = [n for n in tool.parts if n != part]
    if not others:
        raise EditError(f"tool {tool.name!r} has only one part; there is no angle to measure")
    gaps = {n: float(trimesh.proximity.closest_point(tool.parts[n], child.vertices)[1].min())
            for n in others}
    parent = min(gaps, key=lambda n: gaps[n])
    dist = trimesh.proximity.closest_point(tool.parts[parent], child.vertices)[1]
    joint = child.vertices[dist <= dist.min() + 0.005].mean(axis=0)
    u = frames[parent][:3, 0] * np.sign(np.dot(frames[parent][:3, 0],
                                               joint - tool.parts[parent].vertices.mean(axis=0)))
    d = frames[part][:3, 0] * np.sign(np.dot(frames[part][:3, 0],
                                             child.vertices.mean(axis=0) - joint))
    return float(np.arccos(np.clip(np.dot(-u, d), -1.0, 1.0)))

