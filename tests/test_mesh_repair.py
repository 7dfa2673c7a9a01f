"""Tests for mesh_repair.py: patching a scan's holes so it decomposes as the solid it is."""

from __future__ import annotations

import numpy as np
import trimesh

from toolanalogy_envs.mesh_repair import boundary_loops, close_holes
from toolanalogy_envs.objects import meshing as mk


def _with_holes(mesh: trimesh.Trimesh, rng: np.random.Generator, holes: int) -> trimesh.Trimesh:
    return mk.scan(mesh, rng, faces=4000, noise=0.0, holes=holes, hole_radius=0.01)


def test_a_box_with_holes_is_closed_again_with_its_volume():
    box = mk.box((0.2, 0.1, 0.05), center=(0, 0, 0.025))
    holed = _with_holes(box, np.random.default_rng(0), holes=3)
    assert not holed.is_watertight and len(boundary_loops(holed.faces)) >= 3  # a hole can pinch
    closed = close_holes(holed)
    assert closed is not None and closed.is_watertight and closed.is_winding_consistent
    np.testing.assert_allclose(closed.volume, box.volume, rtol=0.02)
    np.testing.assert_array_equal(closed.vertices[:len(holed.vertices)], holed.vertices)


def test_an_open_underside_with_a_concave_outline_is_patched_without_spanning_the_crook():
    # An L-shaped bar with its underside missing: the patch must follow the L, not fill the
    # crook between its arms.
    bar = mk.fuse(mk.box((0.3, 0.03, 0.03), center=(0.15, 0, 0.015)),
                  mk.box((0.03, 0.15, 0.03), center=(0.285, 0.075, 0.015)))
    open_bar = mk.scan(bar, np.random.default_rng(1), faces=6000, noise=0.0, open_bottom=True)
    closed = close_holes(open_bar)
    assert closed is not None and closed.is_watertight
    np.testing.assert_allclose(closed.volume, bar.volume, rtol=0.02)
    assert not closed.contains([[0.2, 0.08, 0.015]])[0]  # the crook stays empty


def test_closed_meshes_come_back_unchanged_and_islands_are_dropped():
    box = mk.box((0.1, 0.1, 0.1))
    assert close_holes(box) is box
    crumb = mk.box((0.002, 0.002, 0.002), center=(0.3, 0, 0))
    crumb.faces = crumb.faces[:-1]  # an open speck a scan left floating
    holed = _with_holes(box, np.random.default_rng(2), holes=1)
    closed = close_holes(trimesh.util.concatenate([holed, crumb]))
    assert closed is not None and closed.body_count == 1


def test_a_surface_that_cannot_be_closed_is_refused():
    sheet = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]])
    # Its one boundary loop patched gives a zero-volume double sheet: not a solid.
    assert close_holes(sheet) is None
