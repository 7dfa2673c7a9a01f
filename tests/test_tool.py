"""Tests for tool.py, collision.py and assembly.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

import toolanalogy_envs as te
from toolanalogy_envs import collision
from toolanalogy_envs.assembly import Assembly, BowlShell, Box, Cylinder, Part
from toolanalogy_envs.errors import ToolError, UnknownNameError
from toolanalogy_envs.tool import Tool

KEYPOINTS = {"grasp": (0.05, 0.0, 0.0), "contact": (0.45, 0.0, 0.0)}


def _rod_mesh() -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=0.012, height=0.5, sections=16)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
    mesh.apply_translation((0.25, 0, 0))
    return mesh


def _hook_mesh() -> trimesh.Trimesh:
    """A concave L-shaped hook, as one mesh without parts."""
    shaft = trimesh.creation.box(extents=(0.5, 0.025, 0.025))
    shaft.apply_translation((0.25, 0, 0))
    blade = trimesh.creation.box(extents=(0.025, 0.15, 0.025))
    blade.apply_translation((0.4875, 0.0625, 0))
    return (
        trimesh.boolean.union([shaft, blade], engine="manifold")
        if trimesh.boolean.engines_available
        else trimesh.util.concatenate([shaft, blade])
    )


@pytest.fixture()
def hull_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TOOLANALOGY_CACHE_DIR", str(tmp_path))
    return tmp_path / "hulls"


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".glb", ".off"])
def test_from_file_reads_every_supported_format(tmp_path, hull_cache, suffix):
    path = tmp_path / f"rod{suffix}"
    _rod_mesh().export(path)
    tool = Tool.from_file(path, mass=0.3, keypoints=KEYPOINTS)
    assert tool.name == "rod"
    assert tool.extent[0] == pytest.approx(0.5, abs=1e-3)
    assert tool.mass == 0.3


def test_from_file_scale_converts_millimetres(tmp_path, hull_cache):
    mesh = _rod_mesh()
    mesh.apply_scale(1000.0)
    path = tmp_path / "rod_mm.stl"
    mesh.export(path)
    kps = {k: np.asarray(v) * 1000 for k, v in KEYPOINTS.items()}
    tool = Tool.from_file(path, mass=0.3, keypoints=kps, scale=0.001)
    assert tool.extent[0] == pytest.approx(0.5, abs=1e-3)
    np.testing.assert_allclose(tool.keypoints["contact"], KEYPOINTS["contact"], atol=1e-9)


def test_a_missing_file_names_the_path(tmp_path):
    with pytest.raises(ToolError, match="does not exist"):
        Tool.from_file(tmp_path / "nope.obj", mass=1.0, keypoints=KEYPOINTS)


def test_an_empty_mesh_is_refused():
    with pytest.raises(ToolError, match="empty"):
        Tool.from_trimesh(trimesh.Trimesh(), mass=1.0, keypoints=KEYPOINTS)


def test_nan_vertices_are_refused():
    mesh = _rod_mesh()
    verts = mesh.vertices.copy()
    verts[3] = np.nan
    bad = trimesh.Trimesh(verts, mesh.faces, process=False)
    with pytest.raises(ToolError, match="NaN"):
        Tool.from_trimesh(bad, mass=1.0, keypoints=KEYPOINTS)


@pytest.mark.parametrize("mass", [0.0, -1.0, float("nan"), float("inf")])
def test_a_non_positive_or_non_finite_mass_is_refused(mass):
    with pytest.raises(ToolError, match="mass"):
        Tool.from_trimesh(_rod_mesh(), mass=mass, keypoints=KEYPOINTS)


def test_with_mass_refuses_bad_mass_too():
    tool = Tool.from_trimesh(_rod_mesh(), mass=0.3, keypoints=KEYPOINTS)
    with pytest.raises(ToolError):
        tool.with_mass(-2)
    assert tool.with_mass(6.0).mass == 6.0
    assert tool.with_mass(6.0).content_hash != tool.content_hash


def test_a_mesh_in_millimetres_asks_for_scale():
    mesh = _rod_mesh()
    mesh.apply_scale(1000.0)
    with pytest.raises(ToolError, match="scale=0.001"):
        Tool.from_trimesh(
            mesh, mass=0.3, keypoints={k: np.asarray(v) * 1000 for k, v in KEYPOINTS.items()}
        )


def test_a_keypoint_far_off_the_mesh_is_refused():
    with pytest.raises(ToolError, match="keypoint 'contact'.*cm from the mesh"):
        Tool.from_trimesh(
            _rod_mesh(), mass=0.3, keypoints={"grasp": (0.05, 0, 0), "contact": (0.45, 0.3, 0)}
        )


def test_missing_required_keypoints_are_named():
    with pytest.raises(ToolError, match="contact"):
        Tool.from_trimesh(_rod_mesh(), mass=0.3, keypoints={"grasp": (0.05, 0, 0)})


def test_an_unknown_tool_name_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="valid tools are") as info:
        te.make_tool("no_such_tool")
    assert isinstance(info.value, ValueError)


def test_a_non_watertight_mesh_decomposes_and_simulates(hull_cache):
    mesh = _hook_mesh()
    open_mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[:-4], process=False)
    assert not open_mesh.is_watertight
    tool = Tool.from_trimesh(
        open_mesh, mass=0.4, keypoints={"grasp": (0.05, 0, 0), "contact": (0.48, 0.1, 0)}
    )
    shapes = tool.collision_shapes()
    assert len(shapes) >= 1
    assert all(
        len(s.vertices) <= collision.DecompositionSettings().max_hull_vertices for s in shapes
    )
    com, inertia = tool.inertia()
    assert np.all(np.isfinite(inertia)) and np.all(np.linalg.eigvalsh(inertia) > 0)


def test_concave_meshes_get_several_hulls_that_keep_the_concavity(hull_cache):
    tool = Tool.from_trimesh(
        _hook_mesh(), mass=0.4, keypoints={"grasp": (0.05, 0, 0), "contact": (0.48, 0.1, 0)}
    )
    hulls = tool.collision_shapes()
    assert len(hulls) >= 2
    # The empty corner of the L must stay empty: no hull may contain it.
    corner = np.array([[0.3, 0.1, 0.0]])
    assert not any(trimesh.convex.convex_hull(h.vertices).contains(corner)[0] for h in hulls)


def test_the_hull_cache_is_reused_and_content_addressed(hull_cache, monkeypatch):
    mesh = _hook_mesh()
    first = collision.convex_hulls(mesh)
    assert len(list(hull_cache.glob("*.npz"))) == 1

    def no_coacd(*_args, **_kwargs):
        raise AssertionError("CoACD ran although the cache holds this mesh")

    monkeypatch.setattr(collision, "_run_coacd", no_coacd)
    again = collision.convex_hulls(mesh.copy())
    assert len(again) == len(first)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    other = mesh.copy()
    other.apply_scale(1.1)
    with pytest.raises(AssertionError, match="CoACD ran"):
        collision.convex_hulls(other)


def test_convex_meshes_skip_decomposition(hull_cache, monkeypatch):
    monkeypatch.setattr(
        collision, "_run_coacd", lambda *a, **k: pytest.fail("CoACD on a convex mesh")
    )
    tool = Tool.from_trimesh(_rod_mesh(), mass=0.3, keypoints=KEYPOINTS)
    assert len(tool.collision_shapes()) == 1


def test_inertia_scales_with_mass_and_matches_a_solid_rod():
    tool = Tool.from_assembly(
        Assembly(
            [Part("rod", Cylinder(0.01, 0.5))],
            {"grasp": ("rod", (0.1, 0, 0)), "contact": ("rod", (1, 0, 0))},
        ),
        mass=2.0,
        name="rod",
    )
    com, inertia = tool.inertia()
    np.testing.assert_allclose(com, (0.25, 0, 0), atol=1e-6)
    # Solid cylinder about a transverse axis through its centre: m (3 r^2 + L^2) / 12.
    expected = 2.0 * (3 * 0.01**2 + 0.5**2) / 12
    assert inertia[1, 1] == pytest.approx(expected, rel=0.02)
    _, heavier = tool.with_mass(4.0).inertia()
    np.testing.assert_allclose(heavier, 2 * inertia)


def test_a_tool_seen_before_reads_its_inertia_and_hull_back_exactly(hull_cache, monkeypatch):
    """A warm env build reads what it derives from the geometry (mass properties, the mesh's
    convex hull) from the cache: the same values bit for bit, for any mass; a mesh that differs
    in the 9th decimal (below the hull cache's rounding) gets its own entries."""
    import toolanalogy_envs.tool as tool_module

    first = Tool.from_trimesh(_hook_mesh(), mass=0.3, keypoints=KEYPOINTS)
    com, inertia = first.inertia()
    hull = first.hull_vertices()
    np.testing.assert_array_equal(hull, first.mesh.convex_hull.vertices)
    assert len(list(hull_cache.glob("inertia-*.npz"))) == len(list(hull_cache.glob("hull-*.npz")))
    assert len(list(hull_cache.glob("hull-*.npz"))) == 1

    def recompute(*_args, **_kwargs):
        raise AssertionError("recomputed although the cache holds this geometry")

    monkeypatch.setattr(tool_module, "_unit_inertia", recompute)
    monkeypatch.setattr(trimesh.Trimesh, "convex_hull", property(recompute))
    again = Tool.from_trimesh(_hook_mesh(), mass=0.6, keypoints=KEYPOINTS)
    com2, inertia2 = again.inertia()
    np.testing.assert_array_equal(com2, com)
    np.testing.assert_array_equal(inertia2, 2 * inertia)
    np.testing.assert_array_equal(again.hull_vertices(), hull)
    moved = _hook_mesh()
    moved.vertices[0] += 1e-9  # the same hull-cache key (rounded to 1e-7), another geometry
    other = Tool.from_trimesh(moved, mass=0.3, keypoints=KEYPOINTS)
    with pytest.raises(AssertionError, match="recomputed"):
        other.hull_vertices()


def test_primitive_parts_collide_as_primitives_and_keypoints_follow_edits():
    shaft = Part("shaft", Cylinder(radius=0.0125, length=0.4))
    blade = Part("blade", Box((0.2, 0.05, 0.02)), parent="shaft", anchor=(1, 0, 0), rpy=(0, 0, 1.6))
    asm = Assembly(
        [shaft, blade], {"grasp": ("shaft", (0.1, 0, 0)), "contact": ("blade", (1, 0, 0))}
    )
    tool = Tool.from_assembly(asm, mass=0.33, name="stick")
    assert [s.kind for s in tool.collision_shapes()] == ["cylinder", "box"]
    longer = asm.replace_part("shaft", shape=Cylinder(radius=0.0125, length=0.6))
    kp_old, kp_new = asm.keypoints_in_tool_frame(), longer.keypoints_in_tool_frame()
    np.testing.assert_allclose(kp_new["contact"] - kp_old["contact"], (0.2, 0, 0), atol=1e-9)
    np.testing.assert_allclose(kp_new["grasp"], (0.06, 0, 0), atol=1e-9)  # 10% of the new shaft


def test_bowl_shell_collision_keeps_the_bowl_open():
    head = BowlShell(length=0.07, width=0.05, depth=0.02)
    tool = Tool.from_assembly(
        Assembly(
            [Part("head", head)], {"grasp": ("head", (0, 0, 0)), "contact": ("head", (1, 0, 0))}
        ),
        mass=0.05,
        name="head",
    )
    inside = np.array([[0.035, 0.0, -0.01]])  # inside the bowl, above its floor
    assert not any(
        trimesh.convex.convex_hull(s.vertices).contains(inside)[0] for s in tool.collision_shapes()
    )


@pytest.mark.parametrize("depth", [0.0, 0.004, 0.02, 0.06])
def test_bowl_shell_surface_is_closed_and_wound_outwards(depth):
    """The shell's mesh is built wound outwards without a winding repair: it must be closed,
    consistently wound, enclose about its plate's volume, and face up inside the bowl."""
    head = BowlShell(length=0.07, width=0.05, depth=depth, thickness=0.004)
    mesh = head.mesh()
    assert mesh.is_watertight and mesh.is_winding_consistent
    # The wall is 4 mm thick under an inner surface of at least the ellipse's area.
    ellipse = math.pi * 0.035 * 0.025
    assert 0.004 * ellipse * 0.98 < mesh.volume < 0.004 * ellipse * 3.0
    hit, _, tri = mesh.ray.intersects_location([[0.035, 0.0, 0.5]], [[0.0, 0.0, -1.0]])
    first = tri[np.argmax(hit[:, 2])]  # the inner surface, seen from above the bowl
    assert mesh.face_normals[first][2] > 0.5


def test_tools_pickle_with_their_hash():
    import pickle

    tool = Tool.from_trimesh(_rod_mesh(), mass=0.3, keypoints=KEYPOINTS)
    clone = pickle.loads(pickle.dumps(tool))
    assert clone.content_hash == tool.content_hash
    # A clone must stay fully usable: edits re-validate keypoints against the mesh.
    assert clone.with_mass(1.0).mass == 1.0
    assert pickle.loads(pickle.dumps(clone.with_mass(2.0))).with_mass(3.0).mass == 3.0
