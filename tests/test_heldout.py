"""Tests for objects/heldout.py: the held-out set's grammar, its objects and its tables.

Building a held-out object makes its mesh only (no collision decomposition), so these tests
build all 90; the simulated labels are read from the committed tables, never asserted.
"""

from __future__ import annotations

import ast
import json
import pathlib

import numpy as np
import pytest

import toolanalogy_envs as te
from toolanalogy_envs.objects import heldout
from toolanalogy_envs.objects._builders import TASK_FEATURES
from toolanalogy_envs.objects.appearance import tool_appearance
from toolanalogy_envs.objects.heldout import (
    GRAMMAR_SEED,
    HELDOUT,
    N_PER_TASK,
    PLAN,
    STOCKS,
    VALIDATION,
    heldout_specs,
    object_rng,
)
from toolanalogy_envs.tool import mesh_digest

TASKS = ("pull", "scoop", "reach")
DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs" / "ground_truth"


@pytest.fixture(scope="module")
def tools() -> dict[str, te.Tool]:
    return {name: te.make_tool(name) for name in HELDOUT}


# ----------------------------------------------------------------------------- the set
@pytest.mark.parametrize("task", TASKS)
def test_each_task_has_thirty_registered_objects_ten_nominal_and_twenty_near_misses(task):
    names = te.tool_names(task=task, role="heldout")
    assert names == [f"heldout_{task}_{i:02d}" for i in range(N_PER_TASK)]
    designs = [s.design for s in heldout_specs(task)]
    assert sorted(designs) == sorted(PLAN[task]) and designs.count("nominal") == 10
    assert len(set(PLAN[task])) >= 6  # at least five boundaries, each crossed several times


def test_the_same_seed_replays_the_same_object_and_another_seed_does_not():
    spec = HELDOUT["heldout_scoop_07"]
    a, b = spec.build(), spec.build()
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    for k in a.keypoints:
        np.testing.assert_array_equal(a.keypoints[k], b.keypoints[k])
    first = object_rng("pull", 3).random(4)
    np.testing.assert_array_equal(first, object_rng("pull", 3).random(4))
    assert not np.array_equal(first, object_rng("pull", 4).random(4))
    assert not np.array_equal(first, object_rng("scoop", 3).random(4))


def test_the_grammar_draws_only_from_its_generator_and_never_from_the_zoo_or_the_editor():
    source = pathlib.Path(heldout.__file__).read_text()
    tree = ast.parse(source)
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any("zoo" in m or "editing" in m or "library_" in m or "_builders" in m
                   for m in imported if m)
    assert "np.random.default_rng(" in source and "np.random.seed" not in source
    assert source.count("default_rng(") == 2  # object_rng and the plan's shuffle, both seeded
    assert GRAMMAR_SEED != 0


def test_no_held_out_mesh_is_a_zoo_library_or_source_mesh(tools):
    others = {mesh_digest(te.make_tool(n).mesh)
              for role in ("zoo", "library", "source", "variant")
              for n in te.tool_names(role=role)}
    mine = {mesh_digest(t.mesh) for t in tools.values()}
    assert len(mine) == len(tools) and not mine & others


def test_held_out_objects_are_single_fused_meshes_without_parts(tools):
    for tool in tools.values():
        assert tool.primitives is None and tool.assembly is None and not tool.parts


# ----------------------------------------------------------------------------- the validation split
def test_the_held_out_seeds_are_the_original_three_numbers():
    """The split's code 0 adds a trailing zero, which leaves a seed sequence as it was: the
    held-out objects are the ones simulated and reported before the split existed."""
    np.testing.assert_array_equal(object_rng("reach", 17).random(5),
                                  np.random.default_rng([GRAMMAR_SEED, 3, 17]).random(5))


@pytest.mark.parametrize("task", TASKS)
def test_the_validation_split_is_the_same_plan_drawn_with_other_seeds(task):
    names = te.tool_names(task=task, role="validation")
    assert names == [f"validation_{task}_{i:02d}" for i in range(N_PER_TASK)]
    val, held = heldout_specs(task, "validation"), heldout_specs(task)
    assert sorted(s.design for s in val) == sorted(PLAN[task])
    assert [s.design for s in val] != [s.design for s in held]  # its own shuffle
    assert all(s.split == "validation" and VALIDATION[s.name] is s for s in val)
    assert not np.array_equal(object_rng(task, 0, "validation").random(4),
                              object_rng(task, 0).random(4))
    assert all(v.params != h.params for v, h in zip(val, held, strict=True))


def test_validation_objects_are_new_meshes_and_say_which_set_they_are(tools):
    names = te.tool_names(task="scoop", role="validation")
    built = {n: te.make_tool(n) for n in names}
    held = {mesh_digest(t.mesh) for t in tools.values()}
    mine = {mesh_digest(t.mesh) for t in built.values()}
    assert len(mine) == len(built) and not mine & held
    assert all(t.metadata["set"] == "validation" for t in built.values())
    assert all(t.metadata["set"] == "heldout" for t in tools.values())


def test_an_unknown_split_is_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match="unknown split 'test'; valid: heldout, validation"):
        heldout_specs("pull", "test")
    with pytest.raises(ValueError, match="unknown split"):
        object_rng("pull", 0, "test")


# ----------------------------------------------------------------------------- each object
def test_every_object_carries_its_tasks_keypoints_features_material_and_colour(tools):
    for name, tool in tools.items():
        task = tool.metadata["task"]
        required = {"grasp", "contact"} | ({"top"} if task == "reach" else set())
        assert required <= set(tool.keypoints), name
        truth = tool.metadata["ground_truth"]
        assert set(truth) == set(TASK_FEATURES[task]), name
        assert all(np.isfinite(v) for v in truth.values()), name
        assert truth["mass"] == pytest.approx(tool.mass) and 0.005 < tool.mass < 200, name
        assert tool.friction == STOCKS[HELDOUT[name].params["stock"]].friction
        look = tool_appearance(tool)
        assert look == tool_appearance(tool.with_name("renamed")), name  # from the grammar
        assert tool.metadata["design"]["near_miss"] == HELDOUT[name].design
        if task == "reach":  # as the library's platforms: the top outline's centre
            np.testing.assert_allclose(tool.metadata["top_center"][2], tool.keypoints["top"][2],
                                       atol=1e-9)


@pytest.mark.parametrize("task, design, feature, low, high", [
    ("pull", "short_shaft", "shaft_length", 0.10, 0.45),
    ("pull", "nominal", "shaft_length", 0.45, 0.81),
    ("pull", "short_hook", "blade_length", 0.0, 0.08),
    ("pull", "thick_grip", "shaft_diameter", 0.06, 0.10),
    ("pull", "heavy", "mass", 0.6, 5.0),
    ("scoop", "shallow", "head_bowl_curvature", 0.0, 0.010),
    ("scoop", "tiny_head", "head_width", 0.0, 0.030),
    ("scoop", "wide_head", "head_width", 0.085, 0.13),
    ("scoop", "thick_handle", "handle_cross_section_thickness", 0.06, 0.10),
    ("reach", "low", "overall_height", 0.0, 0.175),
    ("reach", "high", "overall_height", 0.27, 0.43),
    ("reach", "wide", "footprint_width", 0.46, 0.63),
    ("reach", "heavy", "mass", 15.0, 200.0),
    ("reach", "nominal", "overall_height", 0.165, 0.28),
])
def test_near_misses_land_where_the_grammar_says(tools, task, design, feature, low, high):
    values = [tools[s.name].metadata["ground_truth"][feature] for s in heldout_specs(task)
              if s.design == design]
    assert values and all(low <= v <= high for v in values), values


def test_the_open_hooks_turn_further_from_the_shaft_than_the_nominal_ones(tools):
    def angles(design):
        return [np.degrees(tools[s.name].metadata["ground_truth"]["blade_shaft_angle"])
                for s in heldout_specs("pull") if s.design == design]

    assert min(angles("open_hook")) > 100 and np.median(angles("nominal")) < 110


def test_a_third_of_the_objects_arrive_as_degraded_files(tools):
    degraded = [n for n in tools if HELDOUT[n].file["scan"] or HELDOUT[n].file["units"] != "m"
                or HELDOUT[n].file["up"] != "z"]
    assert 0.3 <= len(degraded) / len(tools) <= 0.8
    scanned = [tools[n] for n in tools if HELDOUT[n].file["scan"]]
    assert scanned and all(len(t.mesh.faces) >= 10_000 for t in scanned)


def test_a_platforms_mass_is_its_materials_density_times_its_volume(tools):
    for spec in heldout_specs("reach"):
        tool = tools[spec.name]
        if spec.file["scan"] or spec.file["units"] != "m":
            continue
        expected = tool.mesh.volume * STOCKS[spec.params["stock"]].density
        assert tool.mass == pytest.approx(expected, rel=1e-6), spec.name


# ----------------------------------------------------------------------------- the tables
@pytest.mark.parametrize("split", ["heldout", "validation"])
@pytest.mark.parametrize("task", TASKS)
def test_the_committed_tables_cover_every_object_with_ten_simulated_seeds(task, split):
    path = DOCS / f"{split}_{task}.json"
    if not path.exists():
        pytest.skip(f"{path.name} not generated yet (toolanalogy gt --set {split})")
    table = json.loads(path.read_text())
    assert sorted(table) == te.tool_names(task=task, role=split)
    for name, entry in table.items():
        assert entry["n"] == 10 and entry["seeds"] == list(range(10)), name
        assert entry["label"] == ("suitable" if entry["n_success"] >= 5 else "unsuitable")
        assert entry["mass"] == pytest.approx(te.make_tool(name).mass)


def test_the_docs_page_is_generated_from_the_grammar_and_the_tables(tools):
    import importlib.util

    script = DOCS.parent / "gen_heldout_docs.py"
    spec = importlib.util.spec_from_file_location("gen_heldout_docs", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    page = DOCS.parent / "heldout.md"
    assert page.read_text() == module.render_page(), "run python docs/gen_heldout_docs.py"
    for task in TASKS:
        assert (DOCS.parent / "heldout" / f"heldout_{task}.png").is_file()
