"""Tests for objects/zoo.py and objects/meshing.py: real-style tools the skills were not written
for, and how the skills do with them.

The full 10-seed table is ``benchmarks/zoo_table.py`` -> ``docs/zoo.md``; here every zoo tool
runs two seeds, which must both behave as its entry says (rollouts are deterministic, so these
are two rows of that table).
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import toolanalogy_envs as te
from toolanalogy_envs.assembly import Assembly, Box, Part
from toolanalogy_envs.objects import meshing as mk
from toolanalogy_envs.objects.zoo import ZOO, zoo_specs
from toolanalogy_envs.rollout import env_id_for

TASKS = ("pull", "scoop", "reach")


# ----------------------------------------------------------------------------- the meshes
def test_fuse_joins_overlapping_solids_into_one_closed_surface():
    bar = mk.tube(mk.polyline((0, 0, 0), (0.3, 0, 0)), "circle", 0.01)
    arm = mk.tube(mk.polyline((0.3, 0, 0), (0.3, 0.1, 0)), "circle", 0.01)
    fused = mk.fuse(bar, arm)
    assert fused.is_watertight and fused.body_count == 1
    # No faces inside: the union's volume is less than the two tubes' together.
    assert fused.volume < bar.volume + arm.volume


def test_scan_adds_millimetre_noise_and_holes_and_can_drop_the_underside():
    box = mk.box((0.2, 0.2, 0.1), center=(0, 0, 0.05))
    rng = np.random.default_rng(0)
    scanned = mk.scan(box, rng, faces=12000, noise=0.001, holes=4, open_bottom=True)
    assert 12000 * 0.8 < len(scanned.faces) < 50000  # less the underside (a sixth) and holes
    assert not scanned.is_watertight
    _, distance, _ = trimesh.proximity.closest_point(box, scanned.vertices[::20])
    assert 0.0004 < distance.mean() < 0.0015  # [m] ~1 mm Gaussian noise along the normals
    assert not np.any(scanned.face_normals[:, 2] < -0.9)  # no underside left


def test_the_same_seed_gives_the_same_scan():
    box = mk.box((0.2, 0.2, 0.1))
    a = mk.scan(box, np.random.default_rng(3), faces=5000, holes=2)
    b = mk.scan(box, np.random.default_rng(3), faces=5000, holes=2)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)


def test_exported_files_in_millimetres_and_y_up_load_back_as_the_same_tool(tmp_path):
    mesh, _, tip = _l_hook_mesh()
    keypoints = {"grasp": (0.05, 0.0, 0.0125), "contact": tip}
    file_kps = mk.export_tool_file(mesh, keypoints, tmp_path / "hook.stl", units="mm", up="y")
    tool = te.Tool.from_file(tmp_path / "hook.stl", mass=0.33, keypoints=file_kps, scale=0.001,
                             up="y")
    np.testing.assert_allclose(tool.mesh.bounds, mesh.bounds, atol=1e-6)
    for name, point in keypoints.items():
        np.testing.assert_allclose(tool.keypoints[name], point, atol=1e-9)


# ----------------------------------------------------------------------------- the zoo
@pytest.mark.parametrize("task", TASKS)
def test_every_task_has_ten_zoo_tools_that_should_work_and_five_that_should_fail(task):
    assert len(zoo_specs(task, works=True)) >= 10
    assert len(zoo_specs(task, works=False)) >= 5
    assert te.tool_names(task=task, role="zoo") == sorted(s.name for s in zoo_specs(task))


def test_zoo_tools_are_plain_meshes_with_their_collision_from_decomposition():
    for spec in ZOO.values():
        tool = te.make_tool(spec.name)
        assert tool.primitives is None and tool.assembly is None, spec.name
        assert not tool.parts, spec.name  # no part labels: one fused mesh
        assert spec.why, spec.name


def test_the_zoo_has_open_noisy_scans_of_ten_to_fifty_thousand_faces_for_every_task():
    for task in TASKS:
        scans = [te.make_tool(s.name) for s in zoo_specs(task)
                 if "scan" in s.name or "scan" in s.why]
        assert scans, task
        for tool in scans:
            assert 10_000 <= len(tool.mesh.faces) <= 50_000, (tool.name, len(tool.mesh.faces))
            assert not tool.mesh.is_watertight, tool.name


def _expected(spec, rows) -> bool:
    return all(r.success == spec.works for r in rows)


# Zoo tools the skills do not yet handle as their entries say; each is listed, with what
# happens, in docs/zoo.md. Not strict: a fix that makes one pass shows up as XPASS.
KNOWN_LIMITATIONS = {
    "zoo_measuring_scoop": "the loaded cup twists the thin flat handle out of the fingers "
                           "during the scoop on some seeds (grasp slip under load)",
    "zoo_paper_bowl": "held by its 2 mm rim, the bowl full of candy slips out of the fingers "
                      "during the scoop",
    "zoo_wooden_spoon_scan": "the spoon twists in the fingers during the scoop and spills",
    "zoo_upturned_bin": "48 cm at the floor in a 52 cm gap: with the start pose's noise it "
                        "jams against an obstacle on some seeds (a near-miss by design)",
}


def _zoo_params():
    return [pytest.param(name, marks=pytest.mark.xfail(reason=KNOWN_LIMITATIONS[name],
                                                       strict=False))
            if name in KNOWN_LIMITATIONS else name for name in sorted(ZOO)]


@pytest.mark.slow
@pytest.mark.parametrize("name", _zoo_params())
def test_each_zoo_tool_behaves_as_its_entry_says_on_two_seeds(name):
    spec = ZOO[name]
    rows = [te.rollout(env_id_for(spec.task), name, seed=s) for s in (0, 1)]
    assert _expected(spec, rows), [(r.success, r.reason) for r in rows]
    for r in rows:
        assert r.reason  # every rollout says what happened, in one line
        assert "\n" not in r.reason


# ----------------------------------------------------------------------------- the L-hook
def _l_hook_mesh() -> tuple[trimesh.Trimesh, np.ndarray, np.ndarray]:
    """The issue's L-hook: a 0.6 m shaft and a 0.2 m blade at 90 deg, 2.5 cm square bars."""
    s = 0.025
    shaft = mk.box((0.6 + s / 2, s, s), center=((0.6 + s / 2) / 2, 0.0, s / 2))
    blade = mk.box((s, 0.2, s), center=(0.6, 0.1, s / 2))
    end = np.array([0.6, 0.0, s / 2])
    return mk.fuse(shaft, blade), end, np.array([0.6, 0.2, s / 2])


def _l_hook_assembly() -> te.Tool:
    s = 0.025
    shaft = Part("shaft", Box((0.6, s, s)))
    blade = Part("blade", Box((0.2, s, s)), parent="shaft", anchor=(1.0, 0.0, 0.0),
                 rpy=(0.0, 0.0, np.pi / 2))
    assembly = Assembly([shaft, blade], {"grasp": ("shaft", (0.05 / 0.6, 0.0, 0.0)),
                                         "contact": ("blade", (1.0, 0.0, 0.0))})
    return te.Tool.from_assembly(assembly, mass=0.33, name="l_hook_assembly")


@pytest.fixture(scope="module")
def l_hooks(tmp_path_factory):
    mesh, _, tip = _l_hook_mesh()
    path = tmp_path_factory.mktemp("hook") / "l_hook.stl"
    mesh.export(path)
    from_file = te.Tool.from_file(path, mass=0.33, name="l_hook_file",
                                  keypoints={"grasp": (0.05, 0.0, 0.0125), "contact": tip})
    return {"file": from_file, "assembly": _l_hook_assembly()}


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["file", "assembly"])
def test_the_l_hook_pulls_with_its_contact_on_the_blade_tips_centre_line(l_hooks, kind):
    tool = l_hooks[kind]
    tip = tool.keypoints["contact"]
    assert tip[1] > 0.19  # at the blade's far end ...
    assert abs(tip[0] - 0.6) < 1e-6  # ... on its centre line, not on the face that meets the puck
    wins = [te.rollout("ToolPull-v0", tool, seed=s).success for s in range(10)]
    assert sum(wins) >= 8, wins
