"""Helpers that put tools and simple fixtures into an MjSpec."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from toolanalogy_envs.objects.appearance import add_finishes
from toolanalogy_envs.tool import Tool

__all__ = ["TOOL_BODY", "TOOL_JOINT", "add_box", "add_tool_body", "tool_geom_prefix"]

TOOL_BODY = "tool"
TOOL_JOINT = "tool_free"
_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}


def tool_geom_prefix(body: str = TOOL_BODY) -> str:
    """Prefix of every geom name of the tool body."""
    return f"{body}_geom"


def add_tool_body(
    spec: mujoco.MjSpec,
    tool: Tool,
    *,
    pos: Sequence[float] = (0.0, 0.0, 0.0),
    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    body: str = TOOL_BODY,
    free: bool = True,
    rgba: Sequence[float] | None = None,
    condim: int = 4,
    torsional_friction: float = 0.01,
    solref: Sequence[float] = (0.01, 1.0),
) -> mujoco.MjsBody:
    """Add a tool as a (free) rigid body with its collision geoms and geometric inertia.

    Args:
        spec: The spec to edit.
        tool: The tool; its frame becomes the body frame.
        pos: Body position (3,) [m] in the world.
        quat: Body orientation (4,) (w, x, y, z).
        body: Body name; geoms are named ``f"{body}_geom{i}"``, hull meshes ``f"{body}_hull{i}"``.
        free: Give the body a free joint named ``f"{body}_free"`` (else it is fixed).
        rgba: One colour for every geom; None colours each geom by the tool's appearance
            (:func:`~toolanalogy_envs.objects.appearance.tool_appearance`), with a material.
            Either way only rendering changes, never the physics.
        condim: Contact dimensionality (4 adds torsional friction, which a pinch grasp needs).
        torsional_friction: Torsional friction coefficient [m], about a finger pad's contact radius.
        solref: Contact (time constant [s], damping ratio). Stiffer than MuJoCo's default 0.02 s
            so a 100 N pinch does not sink fingertip pads centimetres into a thin handle.

    Returns:
        The new body.
    """
    b = spec.worldbody.add_body(name=body, pos=list(pos), quat=list(quat))
    if free:
        b.add_freejoint(name=f"{body}_free")
    com, inertia = tool.inertia()
    b.explicitinertial = True
    b.mass = tool.mass
    b.ipos = com
    b.fullinertia = [
        inertia[0, 0],
        inertia[1, 1],
        inertia[2, 2],
        inertia[0, 1],
        inertia[0, 2],
        inertia[1, 2],
    ]
    shapes = tool.collision_shapes()
    looks = (add_finishes(spec, tool, shapes, body) if rgba is None
             else [(list(rgba), "")] * len(shapes))
    for i, (shape, (colour, material)) in enumerate(zip(shapes, looks, strict=True)):
        kwargs = dict(
            name=f"{tool_geom_prefix(body)}{i}",
            type=_GEOM_TYPES[shape.kind],
            rgba=colour,
            material=material,
            friction=[tool.friction, torsional_friction, 0.0001],
            condim=condim,
            pos=list(shape.pos),
            quat=list(shape.quat),
            solref=list(solref),
        )
        if shape.kind == "mesh":
            mesh_name = f"{body}_hull{i}"
            spec.add_mesh(
                name=mesh_name, uservert=np.asarray(shape.vertices, dtype=np.float64).ravel()
            )
            kwargs.update(meshname=mesh_name, pos=[0.0, 0.0, 0.0], quat=[1.0, 0.0, 0.0, 0.0])
        else:
            kwargs["size"] = list(shape.size)
        b.add_geom(**kwargs)
    return b


def add_box(
    parent: mujoco.MjsBody,
    name: str,
    half_size: Sequence[float],
    pos: Sequence[float],
    *,
    rgba: Sequence[float] = (0.7, 0.7, 0.7, 1.0),
    friction: float = 1.0,
    euler: Sequence[float] | None = None,
) -> mujoco.MjsGeom:
    """Add a static or attached box geom (half-sizes [m]) to a body."""
    kwargs = dict(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(half_size),
        pos=list(pos),
        rgba=list(rgba),
        friction=[friction, 0.005, 0.0001],
    )
    geom = parent.add_geom(**kwargs)
    if euler is not None:
        geom.alt.euler = list(euler)
    return geom
