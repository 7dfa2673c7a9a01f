"""Realising an edit on a part tree: shape parameters, rotations, whole-tool extents, the
constraints and the centre-of-mass shell; and the edited surface, from part meshes cached by
shape."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from toolanalogy_envs.assembly import (
    Assembly,
    BowlShell,
    Box,
    Capsule,
    Cylinder,
    MeshShape,
    Part,
    Shape,
    Sphere,
    rpy_to_matrix,
)
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.editing.grammar import _TOOL_AXIS, _WHOLE_TOOL, Constraints, EditError
from toolanalogy_reasoner.editing.measure import (
    _axis_rotation,
    _vec3,
    matrix_to_rpy,
    whole_tool_measure,
)

if TYPE_CHECKING:  # features.py imports this module; the Feature type only annotates _realise
    from toolanalogy_reasoner.editing.features import Feature

__all__ = ["shell_com_range"]

_SHELL_WALL = 0.005  # [m] wall thickness of the shell a center_of_mass edit turns a box into


_FIT_ITERATIONS = 6  # fixed-point steps for whole-tool extent edits


_FIT_TOLERANCE = 1e-7  # [m] or [m^2]


def _whole_mesh(assembly: Assembly) -> trimesh.Trimesh:
    """The tool's surface [m]: its parts' meshes concatenated in part order (the vertices and
    faces ``Tool.from_assembly`` gives), built from the shape cache."""
    vertices, faces, offset = [], [], 0
    for name, moved in _part_vertices(assembly).items():
        vertices.append(moved)
        faces.append(_shape_mesh(assembly.parts[name].shape)[1] + offset)
        offset += len(moved)
    return trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)


def _set_shape(assembly: Assembly, part: str, shape_factory) -> Assembly:
    old = assembly.parts[part].shape
    try:
        shape = shape_factory(old)
    except ToolAnalogyError as exc:
        raise EditError(f"cannot realise the edit on part {part!r}: {exc}") from exc
    return assembly.replace_part(part, shape=shape)


def _scale_mesh_shape(shape: MeshShape, factors: Sequence[float], about: str) -> MeshShape:
    mesh = shape.trimesh_mesh.copy()
    lo, hi = mesh.bounds
    centre = (lo + hi) / 2
    pivot = np.array([lo[0] if about == "start" else centre[0], centre[1], centre[2]])
    mesh.vertices = (mesh.vertices - pivot) * np.asarray(factors, dtype=float) + pivot
    return MeshShape(mesh)


def _with_length(shape: Shape, value: float) -> Shape:
    if isinstance(shape, Box):
        return shape.replace(lx=value)
    if isinstance(shape, (Cylinder, Capsule, BowlShell)):
        return dataclasses.replace(shape, length=value)
    if isinstance(shape, MeshShape):
        return _scale_mesh_shape(shape, (value / shape.trimesh_mesh.extents[0], 1, 1), "start")
    raise EditError(f"a {type(shape).__name__} has no length to scale")


def _with_section(shape: Shape, value: float) -> Shape:
    if isinstance(shape, Box):
        k = value / min(shape.size[1], shape.size[2])
        return shape.replace(ly=shape.size[1] * k, lz=shape.size[2] * k)
    if isinstance(shape, (Cylinder, Capsule, Sphere)):
        return dataclasses.replace(shape, radius=value / 2)
    if isinstance(shape, MeshShape):
        k = value / float(min(shape.trimesh_mesh.extents[1:]))
        return _scale_mesh_shape(shape, (1, k, k), "centre")
    raise EditError(f"a {type(shape).__name__} has no cross-section to scale")


def _with_axis_extent(shape: Shape, axis: int, value: float, operation: str) -> Shape:
    if isinstance(shape, Box):
        return shape.replace(**{"lx ly lz".split()[axis]: value})
    if isinstance(shape, (Cylinder, Capsule)):
        return dataclasses.replace(shape, radius=value / 2)
    if isinstance(shape, BowlShell):
        if operation == "scale_thickness":
            return dataclasses.replace(shape, thickness=value)
        return dataclasses.replace(shape, width=value)
    if isinstance(shape, MeshShape):
        factors = [1.0, 1.0, 1.0]
        factors[axis] = value / float(shape.trimesh_mesh.extents[axis])
        return _scale_mesh_shape(shape, factors, "centre")
    raise EditError(f"a {type(shape).__name__} cannot do {operation!r}")


def _rotate(assembly: Assembly, part: str, target: float, hinge: Sequence[float]) -> Assembly:
    node = assembly.parts[part]
    rel = rpy_to_matrix(node.rpy)
    d = rel[:, 0]
    minus_u = np.array([-1.0, 0.0, 0.0])
    current = float(np.arccos(np.clip(np.dot(minus_u, d), -1.0, 1.0)))
    normal = np.cross(minus_u, d)
    if np.linalg.norm(normal) > 1e-6:
        axis, angle = normal / np.linalg.norm(normal), target - current
    else:  # in line with (or folded onto) the parent: bend about the fallback hinge
        axis = np.asarray(hinge, dtype=float)
        axis = axis - axis[0] * np.array([1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-9:
            raise EditError(f"the hinge {tuple(hinge)} of part {part!r} is along its parent's "
                            "axis; give a hinge perpendicular to it")
        axis = axis / np.linalg.norm(axis)
        angle = (current - target) if current > np.pi / 2 else (target - current)
    new = _axis_rotation(axis, angle) @ rel
    return assembly.replace_part(part, rpy=matrix_to_rpy(new))


def _fit_whole(assembly: Assembly, part: str, operation: str, target: float) -> Assembly:
    """Change ``part`` until the whole tool's footprint, height or top area equals ``target``."""
    for _ in range(_FIT_ITERATIONS):
        current = whole_tool_measure(_whole_mesh(assembly), operation)
        if abs(current - target) <= _FIT_TOLERANCE * max(abs(target), 1.0):
            return assembly
        pose = assembly.world_transforms()[part]
        shape = assembly.parts[part].shape
        factors = [1.0, 1.0, 1.0]
        if operation == "top_area":
            if current <= 0:
                raise EditError(f"the tool has no top surface to scale (part {part!r})")
            for tool_axis in (0, 1):
                factors[int(np.argmax(np.abs(pose[tool_axis, :3])))] = math.sqrt(target / current)
        else:
            local = int(np.argmax(np.abs(pose[_TOOL_AXIS[operation], :3])))
            size = float(_shape_extents(shape)[local])
            new_size = size + (target - current)
            if new_size <= 0:
                raise EditError(f"{operation!r} = {target:.4g} m would give part {part!r} a "
                                "non-positive size; choose a larger value")
            factors[local] = new_size / size
        assembly = assembly.replace_part(part, shape=_scaled_axes(shape, factors, part))
    final = whole_tool_measure(_whole_mesh(assembly), operation)
    if abs(final - target) > 1e-4 * max(abs(target), 1e-3):
        raise EditError(f"editing part {part!r} cannot set the tool's {operation!r} to "
                        f"{target:.4g}: another part defines it; edit that part instead")
    return assembly


def _shape_extents(shape: Shape) -> np.ndarray:
    if isinstance(shape, Box):
        return np.asarray(shape.size, dtype=float)
    if isinstance(shape, MeshShape):
        return np.asarray(shape.trimesh_mesh.extents, dtype=float)
    raise EditError(f"a {type(shape).__name__} cannot do whole-tool extent edits")


def _scaled_axes(shape: Shape, factors: Sequence[float], part: str) -> Shape:
    if isinstance(shape, Box):
        return Box(_vec3([s * f for s, f in zip(shape.size, factors, strict=True)]))
    if isinstance(shape, MeshShape):
        return _scale_mesh_shape(shape, factors, "centre")
    raise EditError(f"part {part!r} is a {type(shape).__name__}; footprint, height and top-area "
                    "edits need a Box or MeshShape")


_SHAPE_MESHES: dict[Shape, tuple[np.ndarray, np.ndarray]] = {}  # shape -> (vertices, faces)


_SHAPE_MESH_CAP = 4096


def _shape_mesh(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """A shape's mesh in its part frame, ``(vertices (v, 3) [m], faces (f, 3))``, cached by
    shape (shapes are frozen dataclasses; one that cannot be hashed is not cached)."""
    try:
        hit = _SHAPE_MESHES.get(shape)
    except TypeError:  # a field that does not hash (an array)
        mesh = shape.mesh()
        return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)
    if hit is None:
        mesh = shape.mesh()
        hit = (np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces))
        if len(_SHAPE_MESHES) >= _SHAPE_MESH_CAP:
            _SHAPE_MESHES.clear()
        _SHAPE_MESHES[shape] = hit
    return hit


def _part_vertices(assembly: Assembly) -> dict[str, np.ndarray]:
    """Every part's mesh vertices (v, 3) [m] in the tool frame, in part order: the vertices
    of ``assembly.to_meshes()``, from the shape cache."""
    out = {}
    for name, pose in assembly.world_transforms().items():
        local, _ = _shape_mesh(assembly.parts[name].shape)
        out[name] = local @ pose[:3, :3].T + pose[:3, 3]
    return out


def _lowest(vertices: np.ndarray) -> float:
    return float(vertices[:, 2].min())


def _apply_constraints(assembly: Assembly, constraints: Constraints,
                       reference: np.ndarray) -> Assembly:
    """Apply the constraints; ``reference`` is the unedited tool's bounds (2, 3) [m]."""
    for child, parent in constraints.level:
        if child not in assembly.parts or parent not in assembly.parts:
            continue
        vertices = _part_vertices(assembly)
        dz = _lowest(vertices[parent]) - _lowest(vertices[child])
        if abs(dz) < 1e-12:
            continue
        parent_rot = assembly.world_transforms()[parent][:3, :3]
        shift = parent_rot.T @ np.array([0.0, 0.0, dz])
        node = assembly.parts[child]
        assembly = assembly.replace_part(child, offset=tuple(np.asarray(node.offset) + shift))
    if constraints.keep_floor or constraints.keep_centre:
        stacked = np.concatenate(list(_part_vertices(assembly).values()))
        bounds = np.stack([stacked.min(axis=0), stacked.max(axis=0)])
        shift = np.zeros(3)
        if constraints.keep_floor:
            shift[2] = reference[0, 2] - bounds[0, 2]
        if constraints.keep_centre:
            shift[:2] = ((reference[0, :2] + reference[1, :2])
                         - (bounds[0, :2] + bounds[1, :2])) / 2
        if np.abs(shift).max() > 1e-12:
            root = assembly.parts[assembly.root]
            assembly = assembly.replace_part(assembly.root,
                                             offset=tuple(np.asarray(root.offset) + shift))
    return assembly


def _shell_plates(size: Sequence[float], q: float) -> list[tuple[str, tuple, tuple]]:
    """Plates ``(suffix, size (3,), centre (3,))`` in the box's local frame for shell parameter q.

    q < 0 thins the lid (mass moves down), q > 0 thins the floor (mass moves up); q = 0 is the
    solid box. The plates tile the box's outer volume without overlapping.
    """
    lx, ly, lz = (float(s) for s in size)
    wall = min(_SHELL_WALL, lx / 8, ly / 8, lz / 8)
    floor_t, lid_t = lz / 2, lz / 2
    if q < 0:
        lid_t = lz / 2 + q * (lz / 2 - wall)
    else:
        floor_t = lz / 2 - q * (lz / 2 - wall)
    plates = [("floor", (lx, ly, floor_t), (lx / 2, 0.0, -lz / 2 + floor_t / 2)),
              ("lid", (lx, ly, lid_t), (lx / 2, 0.0, lz / 2 - lid_t / 2))]
    gap = lz - floor_t - lid_t
    if gap > 1e-9:
        zc = -lz / 2 + floor_t + gap / 2
        plates += [("wall_py", (lx, wall, gap), (lx / 2, ly / 2 - wall / 2, zc)),
                   ("wall_ny", (lx, wall, gap), (lx / 2, -ly / 2 + wall / 2, zc)),
                   ("wall_px", (wall, ly - 2 * wall, gap), (lx - wall / 2, 0.0, zc)),
                   ("wall_nx", (wall, ly - 2 * wall, gap), (wall / 2, 0.0, zc))]
    return plates


def _shell_com(size: Sequence[float], q: float, sign: float) -> float:
    """COM height [m] above the box's bottom face for shell parameter q (uniform density)."""
    lz = float(size[2])
    plates = _shell_plates(size, q)
    vol = np.array([np.prod(s) for _, s, _ in plates])
    z = np.array([c[2] for _, _, c in plates]) * sign
    return float((vol * z).sum() / vol.sum() + lz / 2)


def _shell_q(size: Sequence[float], target: float, sign: float) -> float:
    lo, hi = -1.0, 1.0
    if not _shell_com(size, lo, sign) - 1e-9 <= target <= _shell_com(size, hi, sign) + 1e-9:
        raise EditError(
            f"a centre of mass {target:.4g} m above the floor is out of reach for this box: it "
            f"can go from {_shell_com(size, lo, sign):.4g} to {_shell_com(size, hi, sign):.4g} m")
    for _ in range(60):
        mid = (lo + hi) / 2
        if _shell_com(size, mid, sign) < target:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def shell_com_range(tool: Tool, part: str) -> tuple[float, float]:
    """Reachable COM heights [m] above the floor for a ``center_of_mass`` edit of ``part``."""
    assembly = tool.assembly
    assert assembly is not None
    pose = assembly.world_transforms()[part]
    shape = assembly.parts[part].shape
    sign = float(np.sign(pose[2, 2]))
    bottom = _lowest(_part_vertices(assembly)[part])
    floor = float(tool.mesh.bounds[0, 2])
    if len(assembly.parts) != 1 or not isinstance(shape, Box):
        raise EditError("center_of_mass edits support single-Box tools only; this tool has "
                        f"parts {list(assembly.parts)}")
    low, high = (_shell_com(shape.size, q, sign) + bottom - floor for q in (-1.0, 1.0))
    return low, high


def _realise_com(assembly: Assembly, part: str, target: float, floor: float) -> Assembly:
    if len(assembly.parts) != 1:
        raise EditError("center_of_mass edits support single-part tools only; this tool has "
                        f"parts {list(assembly.parts)}")
    node = assembly.parts[part]
    shape = node.shape
    assert isinstance(shape, Box)
    pose = assembly.world_transforms()[part]
    sign = float(np.sign(pose[2, 2]))
    bottom = _lowest(_part_vertices(assembly)[part])
    q = _shell_q(shape.size, target - (bottom - floor), sign)
    if abs(q) < 1e-12:
        return assembly
    plates = _shell_plates(shape.size, q)
    rel = rpy_to_matrix(node.rpy)

    def origin(size: Sequence[float], centre: Sequence[float]) -> np.ndarray:
        """A plate's frame origin (the centre of its x = 0 face) in the box's local frame."""
        return np.array([centre[0] - size[0] / 2, centre[1], centre[2]])

    origins = {suffix: origin(size, centre) for suffix, size, centre in plates}
    # The floor keeps the part's name and joint; the walls stand on it and the lid rests on a
    # wall, so every plate touches its parent.
    offset = np.asarray(node.offset, dtype=float) + rel @ origins["floor"]
    parts = [dataclasses.replace(node, shape=Box(plates[0][1]), offset=tuple(offset))]
    for suffix, size, _ in plates[1:]:
        parent_suffix = "wall_py" if suffix == "lid" else "floor"
        parent = part if parent_suffix == "floor" else f"{part}_{parent_suffix}"
        local = origins[suffix] - origins[parent_suffix]
        parts.append(Part(f"{part}_{suffix}", Box(size), parent=parent, anchor=(0.0, 0.0, 0.0),
                          offset=tuple(local)))
    # Keypoints: re-anchor each on the plate that holds it, at the same tool-frame position.
    old_points = assembly.keypoints_in_tool_frame()
    draft = Assembly(parts, {})
    poses, shapes = draft.world_transforms(), {p.name: p.shape for p in parts}
    keypoints = {}
    for name, point in old_points.items():
        best, best_d, best_anchor = part, np.inf, (0.0, 0.0, 0.0)
        for pname, pose_p in poses.items():
            local = pose_p[:3, :3].T @ (point - pose_p[:3, 3])
            length, hy, hz = shapes[pname].half_widths
            clamped = np.clip(local, [0, -hy, -hz], [length, hy, hz])
            d = float(np.linalg.norm(local - clamped))
            if d < best_d - 1e-12:
                best, best_d = pname, d
                best_anchor = (float(local[0] / length), float(local[1] / hy),
                               float(local[2] / hz))
        keypoints[name] = (best, best_anchor)
    return Assembly(parts, keypoints)


def _realise(assembly: Assembly, feature: Feature, value: float, floor: float) -> Assembly:
    op, part = feature.operation, feature.part
    assert part is not None
    if op == "scale_length":
        return _set_shape(assembly, part, lambda s: _with_length(s, value))
    if op == "scale_cross_section":
        return _set_shape(assembly, part, lambda s: _with_section(s, value))
    if op in ("scale_thickness", "scale_width"):
        axis = feature.axis if feature.axis is not None else 2
        return _set_shape(assembly, part, lambda s: _with_axis_extent(s, axis, value, op))
    if op == "bowl_depth":
        return _set_shape(assembly, part, lambda s: dataclasses.replace(s, depth=value))
    if op == "rotate":
        return _rotate(assembly, part, value, feature.hinge)
    if op in _WHOLE_TOOL:
        if value <= 0:
            raise EditError(f"feature {feature.name!r}: {op} must be positive, got {value:.4g}")
        return _fit_whole(assembly, part, op, value)
    if op == "center_of_mass":
        return _realise_com(assembly, part, value, floor)
    raise EditError(f"operation {op!r} cannot be realised on a part tree")

