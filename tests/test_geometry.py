"""Tests for geometry/ (chamfer.py, align.py, pca.py, surface.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.geometry import (
    CloudBatch,
    DepthVisibility,
    EmptyCloudError,
    FixedSampler,
    GeometryError,
    NonFiniteCloudError,
    align,
    apply_transform,
    as_cloud,
    batch_chamfer,
    chamfer_distance,
    facing_mask,
    facing_weights,
    foreshortened_mask,
    icp,
    invert,
    pca_candidates,
    rigid_fit,
    rotation_z,
    sample_surface,
    synthetic_view,
    visible_mask,
    weighted_chamfer,
)
from toolanalogy_reasoner.geometry.pca import xy_axis_angle, yaw_candidates


def _grid(spacing: float = 0.01, n: int = 8) -> np.ndarray:
    axis = np.arange(n) * spacing
    return np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)


def _l_shape() -> trimesh.Trimesh:
    """An asymmetric L of two boxes (no rotational symmetry), lying on z = 0."""
    long = trimesh.creation.box((0.40, 0.03, 0.03))
    long.apply_translation((0.20, 0.0, 0.015))
    short = trimesh.creation.box((0.03, 0.15, 0.05))
    short.apply_translation((0.385, 0.09, 0.025))
    return trimesh.util.concatenate([long, short])


def _pose(yaw: float, xyz: tuple[float, float, float]) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation_z(yaw)
    t[:3, 3] = xyz
    return t


# ----------------------------------------------------------------------------- Chamfer
def test_chamfer_of_a_cloud_with_itself_is_zero():
    pts = np.random.default_rng(0).random((200, 3))
    assert chamfer_distance(pts, pts) == 0.0


def test_chamfer_is_symmetric():
    rng = np.random.default_rng(1)
    a, b = rng.random((150, 3)), rng.random((90, 3)) + 0.1
    assert chamfer_distance(a, b) == pytest.approx(chamfer_distance(b, a), rel=1e-12)
    assert chamfer_distance(a, b) > 0


def test_chamfer_of_a_grid_and_its_small_shift_equals_the_shift():
    # Every point's nearest neighbour in the shifted grid is its own copy while the shift
    # (3 mm) is below half the spacing (5 mm), so both directed means equal the shift.
    grid = _grid(0.01)
    shift = np.array([0.003, 0.0, 0.0])
    assert chamfer_distance(grid, grid + shift) == pytest.approx(0.003, abs=1e-12)


def test_chamfer_is_the_mean_of_the_two_directed_means():
    a = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 0.0]])
    # a -> b: (0 + 1) / 2 = 0.5 ; b -> a: 0 ; chamfer = (0.5 + 0) / 2
    assert chamfer_distance(a, b) == pytest.approx(0.25)
    assert weighted_chamfer(a, b, a_to_b=1.0, b_to_a=0.0) == pytest.approx(0.5)


def test_batched_chamfer_matches_one_by_one():
    rng = np.random.default_rng(2)
    target = rng.random((120, 3))
    cands = [rng.random((m, 3)) * s for m, s in ((80, 1.0), (150, 1.5), (60, 0.5))]
    batched = batch_chamfer(target, cands)
    single = [chamfer_distance(target, c) for c in cands]
    assert batched == pytest.approx(single, rel=1e-12)
    subset = CloudBatch(cands).score(target, indices=[2, 0])
    assert subset == pytest.approx([single[2], single[0]], rel=1e-12)


def test_cloud_validation_names_the_problem():
    with pytest.raises(EmptyCloudError, match="empty"):
        as_cloud(np.zeros((0, 3)))
    bad = np.zeros((5, 3))
    bad[2, 1] = np.nan
    with pytest.raises(NonFiniteCloudError, match="1 of 5 points"):
        as_cloud(bad)
    with pytest.raises(GeometryError, match=r"shape \(n, 3\)"):
        as_cloud(np.zeros((4, 2)))
    assert issubclass(EmptyCloudError, ReasonerError) and issubclass(EmptyCloudError,
                                                                     ValueError)


# ----------------------------------------------------------------------------- sampling
def test_surface_sampling_is_seeded_and_lies_on_the_mesh():
    mesh = _l_shape()
    a, na = sample_surface(mesh, 500, np.random.default_rng(3))
    b, nb = sample_surface(mesh, 500, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(na, nb)
    _, dist, _ = trimesh.proximity.closest_point(mesh, a[:100])
    assert dist.max() < 1e-9
    np.testing.assert_allclose(np.linalg.norm(na, axis=1), 1.0, atol=1e-9)
    c, _ = sample_surface(mesh, 500, np.random.default_rng(4))
    assert not np.array_equal(a, c)


def test_surface_sampling_refuses_global_randomness():
    with pytest.raises(GeometryError, match="default_rng"):
        sample_surface(_l_shape(), 10, 0)  # type: ignore[arg-type]


def test_visibility_keeps_the_side_that_faces_the_camera():
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    pts, nrm = sample_surface(box, 3000, np.random.default_rng(5))
    above = facing_mask(pts, nrm, np.array([0.0, 0.0, 5.0]))
    assert np.all(nrm[above, 2] > 0.99)  # only the top face
    assert 0.1 < above.mean() < 0.25  # one face of six
    # An oblique camera sees three faces; none of its visible normals points away from it.
    cam = np.array([2.0, -2.0, 2.0])
    seen = visible_mask(pts, nrm, cam, pixel=0.01)
    assert np.all(np.einsum("ij,ij->i", nrm[seen], cam - pts[seen]) > 0)
    assert 0.3 < seen.mean() < 0.55


def test_foreshortening_keeps_facing_points_in_proportion_to_the_cosine():
    # A far camera along (1, 0, 1) sees the box's top and +x faces at 45 deg (cos 0.71) and
    # rotated to (3, 0, 1), the +x face at 18 deg (cos 0.95) and the top at 72 deg (cos 0.32).
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    pts, nrm = sample_surface(box, 20000, np.random.default_rng(7))
    for direction in ([1.0, 0.0, 1.0], [3.0, 0.0, 1.0]):
        d = np.asarray(direction) / np.linalg.norm(direction)
        cam = 1000.0 * d  # far away: the same angle over each face
        kept = foreshortened_mask(pts, nrm, cam)
        assert not np.any(kept & ~facing_mask(pts, nrm, cam))  # never a back face
        for axis in (0, 2):
            face = nrm[:, axis] > 0.99
            assert kept[face].mean() == pytest.approx(d[axis], abs=0.03)
    # Deterministic: the thresholds come from the sample index, not from global randomness.
    assert np.array_equal(foreshortened_mask(pts, nrm, cam), foreshortened_mask(pts, nrm, cam))


def test_synthetic_view_hides_parts_behind_others():
    # A small box right behind a big one, seen along the line through both: occluded.
    big = trimesh.creation.box((0.3, 0.3, 0.3))
    small = trimesh.creation.box((0.05, 0.05, 0.05))
    small.apply_translation((-0.3, 0.0, 0.0))
    scene = trimesh.util.concatenate([big, small])
    cloud = synthetic_view(scene, np.array([3.0, 0.0, 0.0]), 2000, np.random.default_rng(6),
                           pixel=0.01)
    assert cloud[:, 0].min() > 0.14  # only the big box's front face (x = 0.15)


# ----------------------------------------------------------------------------- alignment
def test_rigid_fit_is_exact_for_noiseless_pairs():
    rng = np.random.default_rng(7)
    p = rng.random((50, 3))
    rot = Rotation.from_euler("xyz", [0.3, -0.7, 1.9]).as_matrix()
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, [0.1, -0.2, 0.3]
    np.testing.assert_allclose(rigid_fit(p, apply_transform(t, p)), t, atol=1e-10)
    yaw = _pose(2.5, (0.3, 0.1, -0.05))
    np.testing.assert_allclose(rigid_fit(p, apply_transform(yaw, p), mode="se2z"), yaw,
                               atol=1e-10)


@pytest.mark.parametrize("metric", ["point", "plane"])
def test_pca_and_icp_recover_a_known_rigid_transform(metric):
    mesh = _l_shape()
    src, nrm = sample_surface(mesh, 1500, np.random.default_rng(8))
    tgt_points, _ = sample_surface(mesh, 1500, np.random.default_rng(9))  # other samples
    truth = np.eye(4)
    truth[:3, :3] = Rotation.from_euler("zyx", [2.4, 0.5, -0.8]).as_matrix()
    truth[:3, 3] = [0.4, -0.3, 0.2]
    target = apply_transform(truth, tgt_points)
    result = align(src, target, mode="se3", metric=metric, source_normals=nrm, trim=1.0,
                   max_iterations=60)
    rot_err = Rotation.from_matrix(result.transform[:3, :3] @ truth[:3, :3].T).magnitude()
    assert math.degrees(rot_err) < 1.0
    assert np.linalg.norm(result.transform[:3, 3] - truth[:3, 3]) < 0.003
    assert result.chamfer < 0.006


def test_yaw_only_icp_aligns_a_partial_table_top_view():
    mesh = _l_shape()
    truth = _pose(-2.2, (0.15, -0.1, 0.0))
    placed = mesh.copy()
    placed.apply_transform(truth)
    cam = np.array([1.2, -0.8, 1.0])
    observed = synthetic_view(placed, cam, 800, np.random.default_rng(10), noise=0.001)
    model, nrm = sample_surface(mesh, 1500, np.random.default_rng(11))
    result = align(model, observed, mode="se2z", metric="plane", source_normals=nrm,
                   camera=cam, trim=1.0)
    yaw = math.atan2(result.transform[1, 0], result.transform[0, 0])
    assert abs((yaw - (-2.2) + math.pi) % (2 * math.pi) - math.pi) < math.radians(2.0)
    assert np.linalg.norm(result.transform[:3, 3] - truth[:3, 3]) < 0.01
    np.testing.assert_allclose(result.transform[2, :3], [0.0, 0.0, 1.0], atol=1e-12)


@pytest.mark.parametrize("metric", ["plane", "point"])
def test_an_unscored_last_update_leaves_the_result_as_one_iteration_fewer_scored(metric):
    """Without ``evaluate_final`` ICP returns the best of the poses it scored: with a cap of k
    iterations that is the same pose and cost as a cap of k - 1 with the last update scored
    (the k-th update is never made, since nothing would score it)."""
    mesh = _l_shape()
    placed = mesh.copy()
    placed.apply_transform(_pose(0.4, (0.05, -0.02, 0.0)))
    cam = np.array([1.2, -0.8, 1.0])
    observed = synthetic_view(placed, cam, 300, np.random.default_rng(4), noise=0.001)
    model, nrm = sample_surface(mesh, 600, np.random.default_rng(5))
    start = _pose(0.25, (0.0, 0.0, 0.0))
    kwargs = dict(mode="se2z", metric=metric, source_normals=nrm, camera=cam, trim=1.0,
                  tolerance=0.0)
    for k in (1, 2, 4):
        lazy = icp(model, observed, start, max_iterations=k, evaluate_final=False, **kwargs)
        scored = icp(model, observed, start, max_iterations=max(k - 1, 1),
                     evaluate_final=k > 1, **kwargs)
        np.testing.assert_array_equal(lazy.transform, scored.transform)
        assert lazy.chamfer == scored.chamfer and lazy.iterations == k


def test_pca_candidates_cover_the_sign_ambiguity():
    mesh = _l_shape()
    src, _ = sample_surface(mesh, 800, np.random.default_rng(12))
    flipped = apply_transform(_pose(math.pi, (0.0, 0.0, 0.0)), src)
    cands = pca_candidates(src, flipped, mode="se2z")
    assert len(cands) == 4
    best = min(chamfer_distance(apply_transform(c, src), flipped) for c in cands)
    assert best < 0.005
    assert len(pca_candidates(src, flipped, mode="se3")) == 24


def test_icp_rejects_bad_arguments_clearly():
    pts = np.random.default_rng(13).random((20, 3))
    with pytest.raises(GeometryError, match="source_normals"):
        icp(pts, pts, camera=np.ones(3))
    with pytest.raises(GeometryError, match="metric"):
        icp(pts, pts, metric="plane")
    with pytest.raises(GeometryError, match="mode"):
        icp(pts, pts, mode="se4")


def test_invert_undoes_a_transform():
    t = _pose(0.7, (1.0, 2.0, 3.0))
    np.testing.assert_allclose(invert(t) @ t, np.eye(4), atol=1e-12)


def test_depth_visibility_hides_points_behind_what_the_camera_saw():
    # A pinhole camera at the origin looking down -z (MuJoCo convention) at a wall 1 m away,
    # with an occluder 0.5 m away covering the image's left half.
    k = np.array([[100.0, 0.0, 31.5], [0.0, 100.0, 31.5], [0.0, 0.0, 1.0]])
    depth = np.full((64, 64), 1.0)
    depth[:, :32] = 0.5
    test = DepthVisibility(depth, k, np.zeros(3), np.eye(3), tolerance=0.01)
    points = np.array([
        [0.1, 0.0, -0.8],   # right half, in front of the wall: seen
        [-0.1, 0.0, -0.8],  # left half, behind the occluder: hidden
        [-0.1, 0.0, -0.4],  # left half, in front of the occluder: seen
        [0.1, 0.0, 0.8],    # behind the camera: hidden
        [5.0, 0.0, -0.8],   # outside the image: hidden
        [0.1, 0.0, -1.005],  # on the wall itself, within the tolerance: seen
    ])
    np.testing.assert_array_equal(test(points), [True, False, True, False, False, True])
    with pytest.raises(GeometryError, match=r"\(h, w\)"):
        DepthVisibility(np.zeros(5), k, np.zeros(3), np.eye(3))


def test_a_flipped_object_is_aligned_when_flips_are_allowed():
    mesh = _l_shape()
    flip = np.diag([1.0, -1.0, -1.0])  # upside down (a roll of pi)
    truth = _pose(0.9, (0.1, 0.05, 0.05))
    truth[:3, :3] = truth[:3, :3] @ flip
    src, nrm = sample_surface(mesh, 1500, np.random.default_rng(14))
    target = apply_transform(truth, sample_surface(mesh, 1500, np.random.default_rng(15))[0])
    upright = align(src, target, mode="se2z", metric="plane", source_normals=nrm, trim=1.0)
    both = align(src, target, mode="se2z", metric="plane", source_normals=nrm, trim=1.0,
                 tilts=(np.eye(3), flip))
    assert both.chamfer < 0.005 < upright.chamfer
    np.testing.assert_allclose(both.transform, truth, atol=0.01)


def test_icp_with_a_pinned_height_solves_yaw_and_xy_only():
    rng = np.random.default_rng(5)
    src = rng.uniform([-0.3, -0.05, 0.0], [0.3, 0.05, 0.04], size=(400, 3))
    truth = np.eye(4)
    truth[:3, :3] = rotation_z(0.3)
    truth[:3, 3] = [0.1, -0.2, 0.7]
    tgt = apply_transform(truth, src)
    init = np.eye(4)
    init[:3, :3] = rotation_z(0.2)
    init[:3, 3] = [0.05, -0.15, 0.0]
    out = icp(src, tgt, init, mode="se2z", fixed_z=0.7, trim=1.0, max_iterations=60)
    assert out.transform[2, 3] == pytest.approx(0.7, abs=1e-12)
    np.testing.assert_allclose(out.transform, truth, atol=1e-3)
    with pytest.raises(GeometryError, match="se2z"):
        icp(src, tgt, init, mode="se3", fixed_z=0.7)


def test_facing_weights_are_the_cosine_the_foreshortened_mask_keeps_in_proportion_to():
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    pts, nrm = sample_surface(box, 20000, np.random.default_rng(7))
    d = np.array([3.0, 0.0, 1.0]) / math.sqrt(10.0)
    cam = 1000.0 * d
    weights = facing_weights(pts, nrm, cam)
    kept = foreshortened_mask(pts, nrm, cam)
    assert np.all(weights[~facing_mask(pts, nrm, cam)] == 0.0)
    for axis in (0, 2):
        face = nrm[:, axis] > 0.99
        np.testing.assert_allclose(weights[face], d[axis], atol=1e-3)
        assert kept[face].mean() == pytest.approx(weights[face].mean(), abs=0.03)
    plain = facing_weights(pts, nrm, cam, foreshorten=False)
    np.testing.assert_array_equal(plain, facing_mask(pts, nrm, cam).astype(float))


def test_a_fixed_sampler_gives_sample_surface_on_its_mesh_and_moves_with_the_vertices():
    mesh = _l_shape()
    sampler = FixedSampler(mesh.vertices, mesh.faces, 500, np.random.default_rng(4))
    pts, nrm = sample_surface(mesh, 500, np.random.default_rng(4))
    surf = sampler.surface(mesh.vertices)
    np.testing.assert_allclose(surf.points, pts, atol=1e-12)
    np.testing.assert_allclose(surf.normals, nrm, atol=1e-12)
    np.testing.assert_allclose(surf.weights, 1.0)
    # Stretched along x: every sample keeps its face and barycentric place, and its weight
    # is its face's area ratio.
    stretch = np.diag([2.0, 1.0, 1.0])
    moved = sampler.surface(mesh.vertices @ stretch)
    np.testing.assert_allclose(moved.points, pts @ stretch, atol=1e-12)
    stretched = mesh.copy()
    stretched.apply_transform(np.diag([2.0, 1.0, 1.0, 1.0]))
    ratio = stretched.area_faces / mesh.area_faces
    np.testing.assert_allclose(moved.weights, ratio[sampler.face_of], rtol=1e-9)
    assert moved.area == pytest.approx(stretched.area)
    # The barycentric map carries a vertex derivative to the samples.
    np.testing.assert_allclose(sampler.map(mesh.vertices @ (stretch - np.eye(3))),
                               moved.points - surf.points, atol=1e-12)
    assert sampler.matches(mesh.faces) and not sampler.matches(mesh.faces[:-1])
    with pytest.raises(GeometryError, match="expected vertices"):
        sampler.surface(mesh.vertices[:-1])
    with pytest.raises(GeometryError, match="at least 1"):
        FixedSampler(mesh.vertices, mesh.faces, 0, np.random.default_rng(0))


def test_yaw_candidates_from_a_summary_equal_the_pca_candidates():
    mesh = _l_shape()
    src, _ = sample_surface(mesh, 800, np.random.default_rng(12))
    target = apply_transform(_pose(1.1, (0.3, -0.2, 0.05)), src)[:500]
    tilt = np.diag([1.0, -1.0, -1.0])
    for rot in (np.eye(3), tilt):
        tilted = src @ rot.T
        summary = yaw_candidates(target, source_angle=xy_axis_angle(tilted),
                                 source_centroid=src.mean(axis=0), tilt=rot,
                                 source_top=float(tilted[:, 2].max()))
        full = pca_candidates(src, target, mode="se2z", tilts=(rot,))
        np.testing.assert_allclose(np.asarray(summary), np.asarray(full), atol=1e-12)
    pinned = yaw_candidates(target, source_angle=0.0, source_centroid=np.zeros(3),
                            tilt=np.eye(3), fixed_z=0.25)
    assert all(c[2, 3] == 0.25 for c in pinned)
    with pytest.raises(GeometryError, match="source_top or fixed_z"):
        yaw_candidates(target, source_angle=0.0, source_centroid=np.zeros(3), tilt=np.eye(3))
