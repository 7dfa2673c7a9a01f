"""Imprecise keypoints: move a tool's ``grasp`` and ``contact`` keypoints the way people and
keypoint-transfer methods get them wrong.

A user clicks a keypoint on the surface somewhere near where it should be; a reasoner that
transfers keypoints from another tool is a centimetre or two off. :func:`perturb_keypoints`
moves each keypoint by a given distance in a random direction along the tool's surface, and
puts the grasp either on the surface or on the handle's centre line. The skills must keep
working under it (see ``benchmarks/keypoint_robustness.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh

from toolanalogy_envs.skills.geometry import grasp_section, handle_axis, tool_surface_points
from toolanalogy_envs.tool import Tool

__all__ = ["perturb_keypoints"]


def _along_surface(mesh: trimesh.Trimesh, point: np.ndarray, distance: float,
                   rng: np.random.Generator) -> np.ndarray:
    """A surface point about ``distance`` [m] from ``point`` in a random tangent direction."""
    closest, _, face = trimesh.proximity.closest_point(mesh, point[None])
    normal = mesh.face_normals[int(face[0])]
    direction = rng.normal(size=3)
    direction -= (direction @ normal) * normal
    direction /= max(float(np.linalg.norm(direction)), 1e-12)
    target = closest[0] + distance * direction
    moved, _, _ = trimesh.proximity.closest_point(mesh, target[None])
    return moved[0]


def perturb_keypoints(tool: Tool, distance: float, rng: np.random.Generator, *,
                      grasp_on: str = "either") -> Tool:
    """The tool with its ``grasp`` and ``contact`` keypoints moved by ``distance`` [m].

    * ``contact`` moves along the surface in a random direction (so it can land anywhere on
      the working part within that distance: its face, its edge, its other side);
    * ``grasp`` moves along the surface too (``grasp_on="surface"``), or along the handle's
      centre line (``"axis"``), or either with equal odds (``"either"``).

    Args:
        tool: The tool.
        distance: How far each keypoint moves [m] (0 keeps them).
        rng: Source of every random choice.
        grasp_on: ``"surface"``, ``"axis"`` or ``"either"``.

    Returns:
        A tool with the same geometry, mass and friction and the moved keypoints (its name
        gains a suffix), whose ``metadata["keypoint_shift"]`` records how far each moved [m].
    """
    if grasp_on not in ("surface", "axis", "either"):
        raise ValueError(f"grasp_on must be 'surface', 'axis' or 'either', got {grasp_on!r}")
    if distance < 0 or not np.isfinite(distance):
        raise ValueError(f"distance must be a finite length >= 0 [m], got {distance!r}")
    keypoints = {k: np.asarray(v, dtype=float).copy() for k, v in tool.keypoints.items()}
    if distance == 0:
        return tool
    mesh = tool.mesh
    contact = _along_surface(mesh, keypoints["contact"], distance, rng)
    mode = grasp_on if grasp_on != "either" else ("surface", "axis")[int(rng.integers(2))]
    if mode == "surface":
        grasp = _along_surface(mesh, keypoints["grasp"], distance, rng)
    else:
        points = tool_surface_points(tool)
        axis = handle_axis(points, keypoints["grasp"])
        centre = grasp_section(points, keypoints["grasp"], axis, mesh=mesh).centre
        grasp = centre + distance * (1.0 if rng.random() < 0.5 else -1.0) * axis
    shift = {"contact": float(np.linalg.norm(contact - keypoints["contact"])),
             "grasp": float(np.linalg.norm(grasp - keypoints["grasp"])), "grasp_on": mode}
    keypoints.update(contact=contact, grasp=grasp)
    metadata = {**tool.metadata, "keypoint_shift": shift}
    return dataclasses.replace(tool, keypoints=keypoints, name=f"{tool.name}~{distance:g}m",
                               metadata=metadata)
