"""Tests for tool.py's mesh import (up axis, fast readers) and collision.py's face budget."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import trimesh

from toolanalogy_envs import collision
from toolanalogy_envs.errors import ToolError
from toolanalogy_envs.objects.registry import load_tool_file
from toolanalogy_envs.tool import Tool, load_mesh, surface_distances

HOOK_KEYPOINTS = {"grasp": (0.05, 0.0, 0.0), "contact": (0.48, 0.1, 0.0)}
Y_UP_FILE = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # tool frame -> Y-up file


def _hook_mesh() -> trimesh.Trimesh:
    """An L-hook [m]: a 50 cm bar along x and a 15 cm blade along +y at its end."""
    shaft = trimesh.creation.box(extents=(0.5, 0.025, 0.025))
    shaft.apply_translation((0.25, 0, 0))
    blade = trimesh.creation.box(extents=(0.025, 0.15, 0.025))
    blade.apply_translation((0.4875, 0.0625, 0))
    if trimesh.boolean.engines_available:
        return trimesh.boolean.union([shaft, blade], engine="manifold")
    return trimesh.util.concatenate([shaft, blade])


def _scanned_hook(rng: np.random.Generator, subdivisions: int = 5) -> trimesh.Trimesh:
    """The hook as a scan: dense, 1 mm noise along the normals, two holes, not watertight."""
    vertices, faces = _hook_mesh().vertices, _hook_mesh().faces
    for _ in range(subdivisions):
        vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    dense = trimesh.Trimesh(vertices, faces)  # merges the subdivision's shared midpoints
    noisy = dense.vertices + rng.normal(0, 0.001, (len(dense.vertices), 1)) * dense.vertex_normals
    centres = noisy[dense.faces].mean(axis=1)
    kept = np.ones(len(centres), dtype=bool)
    for hole in ((0.25, 0.0, 0.0125), (0.3, -0.0125, 0.0)):  # top and side of the bar
        kept &= np.linalg.norm(centres - hole, axis=1) > 0.005
    scan = trimesh.Trimesh(noisy, dense.faces[kept], process=False)
    scan.remove_unreferenced_vertices()
    return scan


@pytest.fixture()
def hull_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TOOLANALOGY_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "hulls"


@pytest.fixture(scope="module")
def scan() -> trimesh.Trimesh:
    return _scanned_hook(np.random.default_rng(0))


# ------------------------------------------------------------------------------ up axis
@pytest.mark.parametrize(("suffix", "units"), [(".stl", 1.0), (".ply", 1000.0), (".obj", 1000.0)])
def test_a_y_up_file_gives_the_same_tool_as_a_z_up_file(tmp_path, suffix, units):
    mesh = _hook_mesh()
    tools = {}
    for up, to_file in (("z", np.eye(3)), ("y", Y_UP_FILE)):
        exported = trimesh.Trimesh(mesh.vertices @ to_file.T * units, mesh.faces)
        path = tmp_path / f"hook_{up}{suffix}"
        exported.export(path)
        kps = {k: np.asarray(v) @ to_file.T * units for k, v in HOOK_KEYPOINTS.items()}
        tools[up] = Tool.from_file(path, mass=0.3, keypoints=kps, scale=1 / units, up=up)
    z, y = tools["z"], tools["y"]
    np.testing.assert_allclose(y.mesh.bounds, z.mesh.bounds, atol=1e-9)
    np.testing.assert_allclose(z.mesh.bounds, mesh.bounds, atol=1e-6)  # float32 STL, mm scale
    np.testing.assert_allclose(y.mesh.vertices, z.mesh.vertices, atol=1e-9)
    for name, point in HOOK_KEYPOINTS.items():
        np.testing.assert_allclose(y.keypoints[name], z.keypoints[name], atol=1e-9)
        np.testing.assert_allclose(z.keypoints[name], point, atol=1e-9)
    assert y.rest_height() == pytest.approx(z.rest_height(), abs=1e-9)


def test_from_trimesh_turns_y_up_meshes_and_their_parts():
    mesh = _hook_mesh()
    y_up = trimesh.Trimesh(mesh.vertices @ Y_UP_FILE.T, mesh.faces)
    kps = {k: np.asarray(v) @ Y_UP_FILE.T for k, v in HOOK_KEYPOINTS.items()}
    tool = Tool.from_trimesh(y_up, mass=0.3, keypoints=kps, parts={"all": y_up}, up="Y")
    np.testing.assert_allclose(tool.mesh.vertices, mesh.vertices, atol=1e-12)
    np.testing.assert_allclose(tool.parts["all"].vertices, mesh.vertices, atol=1e-12)
    np.testing.assert_allclose(tool.keypoints["contact"], HOOK_KEYPOINTS["contact"], atol=1e-12)


@pytest.mark.parametrize("up", ["x", "-y", "", None, 2])
def test_an_unknown_up_axis_names_the_valid_ones(tmp_path, up):
    with pytest.raises(ToolError, match="up must be one of 'z', 'y'"):
        Tool.from_trimesh(_hook_mesh(), mass=0.3, keypoints=HOOK_KEYPOINTS, up=up)
    with pytest.raises(ToolError, match="up must be one of 'z', 'y'"):
        Tool.from_file(tmp_path / "not_read.stl", mass=0.3, keypoints=HOOK_KEYPOINTS, up=up)


def test_a_tool_file_can_say_its_mesh_is_y_up_and_in_millimetres(tmp_path):
    mesh = _hook_mesh()
    trimesh.Trimesh(mesh.vertices @ Y_UP_FILE.T * 1000, mesh.faces).export(tmp_path / "hook.stl")
    kps = {k: (np.asarray(v) @ Y_UP_FILE.T * 1000).tolist() for k, v in HOOK_KEYPOINTS.items()}
    spec = {"mesh": "hook.stl", "mass": 0.3, "scale": 0.001, "up": "y", "keypoints": kps}
    (tmp_path / "hook.json").write_text(json.dumps(spec))
    tool = load_tool_file(tmp_path / "hook.json")
    np.testing.assert_allclose(tool.mesh.bounds, mesh.bounds, atol=1e-6)
    np.testing.assert_allclose(tool.keypoints["contact"], HOOK_KEYPOINTS["contact"], atol=1e-9)
    (tmp_path / "hook.json").write_text(json.dumps({**spec, "up": "x"}))
    with pytest.raises(ToolError, match="up must be one of"):
        load_tool_file(tmp_path / "hook.json")


# ------------------------------------------------------------------------------ reading files
@pytest.mark.parametrize("suffix", [".ply", ".stl", ".obj", ".off", ".glb"])
def test_load_mesh_reads_the_same_mesh_as_trimesh_processing(tmp_path, scan, suffix):
    path = tmp_path / f"scan{suffix}"
    scan.export(path)
    expected = trimesh.load(path, force="mesh", process=True)
    got = load_mesh(path)
    np.testing.assert_array_equal(got.vertices, expected.vertices)
    np.testing.assert_array_equal(got.faces, expected.faces)


def test_obj_files_the_fast_reader_does_not_cover_go_to_trimesh(tmp_path):
    quads = (
        "# a unit square as one quad, and one triangle\n"
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4\nf 1 2 5\n"
    )
    (tmp_path / "quads.obj").write_text(quads)
    expected = trimesh.load(tmp_path / "quads.obj", force="mesh", process=True)
    got = load_mesh(tmp_path / "quads.obj")
    np.testing.assert_array_equal(got.faces, expected.faces)
    np.testing.assert_array_equal(got.vertices, expected.vertices)


def test_non_finite_vertices_in_a_file_are_dropped_with_their_faces(tmp_path):
    mesh = _hook_mesh()
    vertices = mesh.vertices.copy()
    vertices[0] = np.nan
    path = tmp_path / "bad.ply"
    trimesh.Trimesh(vertices, mesh.faces, process=False).export(path)
    expected = trimesh.load(path, force="mesh", process=True)
    got = load_mesh(path)
    assert np.isfinite(got.vertices).all() and len(got.faces) < len(mesh.faces)
    np.testing.assert_array_equal(got.vertices, expected.vertices)
    np.testing.assert_array_equal(got.faces, expected.faces)


def test_keypoint_distances_are_exact(scan):
    rng = np.random.default_rng(1)
    points = np.vstack(
        [
            scan.vertices[rng.choice(len(scan.vertices), 20)] + rng.normal(0, 0.01, (20, 3)),
            [[2.0, 1.0, -1.0], [0.3, 0.1, 0.0]],
        ]
    )
    corners = scan.triangles
    for point, got in zip(points, surface_distances(scan, points), strict=True):
        closest = trimesh.triangles.closest_point(corners, np.tile(point, (len(corners), 1)))
        assert got == pytest.approx(np.min(np.linalg.norm(closest - point, axis=1)), abs=1e-12)


# ------------------------------------------------------------------------------ face budget
def test_only_the_collision_input_of_a_large_mesh_is_decimated(hull_cache, monkeypatch, scan):
    seen = []

    def fake_coacd(mesh, settings):
        seen.append(len(mesh.faces))
        return [np.asarray(mesh.convex_hull.vertices)]

    monkeypatch.setattr(collision, "_run_coacd", fake_coacd)
    tool = Tool.from_trimesh(scan, mass=0.4, keypoints=HOOK_KEYPOINTS)
    tool.collision_shapes()
    budget = collision.DecompositionSettings().max_faces
    assert len(scan.faces) > 2 * budget
    assert len(seen) == 1 and 0.95 * budget <= seen[0] <= budget
    assert len(tool.mesh.faces) == len(scan.faces)  # rendering and the skills see every face


def test_the_cache_key_changes_with_the_face_budget_and_settings(scan):
    settings = collision.DecompositionSettings()
    key = collision.cache_key(scan, settings)
    assert collision.cache_key(scan.copy(), settings) == key
    for change in ({"max_faces": 2 * settings.max_faces}, {"max_faces": 0}, {"mcts_nodes": 20}):
        assert collision.cache_key(scan, dataclasses.replace(settings, **change)) != key


def test_decimation_keeps_a_closed_mesh_closed():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.05)  # 20480 faces
    source = collision.collision_input(sphere, 5000)
    assert len(source.faces) <= 4 * 5000 and source.is_watertight
    assert collision.collision_input(sphere, 0) is sphere


def test_a_decimated_scan_decomposes_deterministically_close_to_the_full_mesh(
    tmp_path, monkeypatch, scan
):
    runs = []
    for name in ("first", "second"):
        monkeypatch.setenv("TOOLANALOGY_CACHE_DIR", str(tmp_path / name))
        runs.append(collision.convex_hulls(scan))
    first, second = runs
    assert len(first) == len(second) >= 2
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)  # bit for bit, from two empty caches
    # Every hull corner lies within a few mm of the full scan's surface ...
    corners = np.vstack(first)
    assert np.max(surface_distances(scan, corners)) < 0.006
    # ... the scan's surface lies inside the hulls (or within 1.5 mm of them) ...
    points, _ = trimesh.sample.sample_surface(scan, 2000, seed=0)
    outside = np.min(
        [-trimesh.proximity.signed_distance(trimesh.convex.convex_hull(h), points) for h in first],
        axis=0,
    )
    assert np.percentile(outside, 99) < 0.0015
    # ... and the inner corner of the hook stays empty.
    corner = np.array([[0.4, 0.07, 0.0]])
    assert not any(trimesh.convex.convex_hull(h).contains(corner)[0] for h in first)


def test_the_warm_path_reads_the_cache_without_decimating_or_decomposing(
    tmp_path, hull_cache, monkeypatch, scan
):
    path = tmp_path / "scan.ply"
    scan.export(path)
    monkeypatch.setattr(
        collision, "_run_coacd", lambda mesh, settings: [np.asarray(mesh.convex_hull.vertices)]
    )
    first = Tool.from_file(path, mass=0.4, keypoints=HOOK_KEYPOINTS).collision_shapes()

    def fail(*_args, **_kwargs):
        raise AssertionError("the hull cache holds this mesh")

    monkeypatch.setattr(collision, "_run_coacd", fail)
    monkeypatch.setattr(collision, "collision_input", fail)
    again = Tool.from_file(path, mass=0.4, keypoints=HOOK_KEYPOINTS).collision_shapes()
    assert len(again) == len(first)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.vertices, b.vertices)
