"""Tests for ground_truth.py (and the ``toolanalogy gt`` command)."""

from __future__ import annotations

import json

import pytest

from toolanalogy_reasoner.errors import SweepError
from toolanalogy_reasoner.ground_truth import (
    GroundTruth,
    ObjectTruth,
    ground_truth,
    label_for,
    library_objects,
    save_ground_truth,
    task_objects,
)
from toolanalogy_reasoner.sweeps import SerialExecutor

OBJECTS = ("black_iron_crowbar", "selfie_stick")  # two pull library objects
SEEDS = 2


def _must_not_run(task, tool, *, seed, mass):
    raise AssertionError(f"rollout {task}/{tool.name}/seed {seed} ran although it was stored")


def _half_the_seeds(task, tool, *, seed, mass):
    """A stand-in physics: the selfie stick succeeds on even seeds, everything else fails."""
    return {"success": tool.name == "selfie_stick" and seed % 2 == 0, "unstable": False,
            "metrics": {"seed_metric": float(seed), "flag": seed < 2}}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return tmp_path_factory.mktemp("gt") / "sweeps.sqlite"


@pytest.fixture(scope="module")
def first_run(store):
    return ground_truth(
        "pull", seeds=SEEDS, objects=OBJECTS, store=store, executor=SerialExecutor(),
        progress=False,
    )


def test_the_first_run_simulates_every_object_on_every_seed(first_run):
    assert first_run.n_run == len(OBJECTS) * SEEDS
    assert first_run.n_skipped == 0
    assert first_run.env_id == "ToolPull-v0"
    assert list(first_run.objects) == sorted(OBJECTS)


def test_the_json_has_one_entry_per_object_with_rates_in_0_1(first_run, tmp_path):
    json_path, md_path = save_ground_truth(first_run, tmp_path)
    assert json_path.name == "gt_pull.json" and md_path.name == "gt_pull.md"
    data = json.loads(json_path.read_text())
    assert set(data) == set(OBJECTS)
    for entry in data.values():
        assert {"success_rate", "n", "label", "seeds"} <= set(entry)
        assert 0.0 <= entry["success_rate"] <= 1.0
        assert entry["n"] == SEEDS and entry["seeds"] == list(range(SEEDS))
        assert entry["success_rate"] == sum(entry["successes"]) / entry["n"]
        assert entry["label"] == ("suitable" if entry["success_rate"] >= 0.5 else "unsuitable")
    text = md_path.read_text()
    assert all(f"| {name} |" in text for name in OBJECTS)


def test_a_rerun_is_answered_from_the_store_without_any_rollout(first_run, store):
    again = ground_truth(
        "pull", seeds=SEEDS, objects=OBJECTS, store=store, executor=SerialExecutor(),
        progress=False, rollout_fn=_must_not_run, code_version=first_run.code_version,
    )
    assert again.n_run == 0 and again.n_skipped == len(OBJECTS) * SEEDS
    assert again.to_json_dict() == first_run.to_json_dict()


def test_the_cli_writes_the_table_and_files_and_reuses_the_store(first_run, store, tmp_path,
                                                                 capsys):
    from toolanalogy_reasoner.cli import main

    code = main(["gt", "--task", "pull", "--seeds", str(SEEDS), "--objects", *OBJECTS,
                 "--store", str(store), "--out", str(tmp_path), "--workers", "0",
                 "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0
    assert "0 rollouts run" in out
    for name in OBJECTS:
        assert name in out
    data = json.loads((tmp_path / "gt_pull.json").read_text())
    assert data == first_run.to_json_dict()


def test_the_cli_help_explains_the_command(capsys):
    from toolanalogy_reasoner.cli import main

    with pytest.raises(SystemExit):
        main(["gt", "--help"])
    help_text = capsys.readouterr().out
    assert "suitable at >= 50%" in help_text and "--store" in help_text
    assert "--executor {local,ray}" in help_text and "--ray-address" in help_text


@pytest.mark.distributed
def test_the_cli_runs_on_a_local_ray_and_writes_the_serial_table(first_run, tmp_path, capsys):
    """``gt --executor ray`` starts a local Ray (this machine's CPUs), runs the rollouts on two
    actors and gives the table the serial run gave; Ray is shut down again afterwards."""
    ray = pytest.importorskip("ray", reason="Ray is not installed "
                              "(pip install toolanalogy[distributed])")
    from toolanalogy_reasoner.cli import main

    code = main(["gt", "--task", "pull", "--seeds", str(SEEDS), "--objects", *OBJECTS,
                 "--store", str(tmp_path / "ray.sqlite"), "--out", str(tmp_path),
                 "--executor", "ray", "--workers", "2", "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0
    assert f"{len(OBJECTS) * SEEDS} rollouts run" in out
    assert json.loads((tmp_path / "gt_pull.json").read_text()) == first_run.to_json_dict()
    assert not ray.is_initialized()


def test_a_ray_address_without_the_ray_executor_is_refused(tmp_path, capsys):
    from toolanalogy_reasoner.cli import main

    code = main(["gt", "--task", "pull", "--seeds", "1", "--objects", OBJECTS[0],
                 "--store", str(tmp_path / "s.sqlite"), "--out", str(tmp_path),
                 "--ray-address", "auto", "--no-progress"])
    assert code != 0
    assert "add --executor ray" in capsys.readouterr().err
    assert not (tmp_path / "s.sqlite").exists()  # refused before any rollout


def test_rates_labels_and_metrics_come_from_the_rollouts(tmp_path):
    gt = ground_truth("pull", seeds=4, objects=OBJECTS, store=tmp_path / "s.sqlite",
                      executor=SerialExecutor(), progress=False, rollout_fn=_half_the_seeds,
                      code_version="test-half")
    stick, bar = gt.objects["selfie_stick"], gt.objects["black_iron_crowbar"]
    assert stick.successes == (True, False, True, False) and stick.success_rate == 0.5
    assert stick.label == "suitable" and bar.label == "unsuitable"
    assert stick.metrics == {"flag": 0.5, "seed_metric": 1.5}  # means over the seeds


def test_the_label_is_suitable_from_fifty_percent_on():
    assert label_for(0.5) == "suitable"
    assert label_for(1.0) == "suitable"
    assert label_for(0.49) == "unsuitable"
    with pytest.raises(SweepError, match="in \\[0, 1\\]"):
        label_for(1.2)


def test_balance_needs_two_objects_of_each_label():
    def truth(name, wins):
        return ObjectTruth(name, 1.0, (0, 1), tuple(i < wins for i in range(2)), 0, {})

    objects = {n: truth(n, w) for n, w in (("a", 2), ("b", 1), ("c", 0), ("d", 0))}
    gt = GroundTruth("pull", "ToolPull-v0", objects, "v", 0, 8)
    assert gt.names("suitable") == ["a", "b"] and gt.balanced
    del objects["b"]
    gt = GroundTruth("pull", "ToolPull-v0", objects, "v", 0, 6)
    assert not gt.balanced and "fewer than 2 suitable" in gt.balance_message()


def test_objects_of_another_task_and_bad_seeds_are_refused(store):
    assert "walking_cane" in library_objects("pull")
    with pytest.raises(SweepError, match="not library objects of the pull task"):
        ground_truth("pull", seeds=1, objects=["plastic_cup"], store=store, progress=False)
    with pytest.raises(SweepError, match="seeds"):
        ground_truth("pull", seeds=0, objects=OBJECTS, store=store, progress=False)


def test_the_held_out_set_gets_its_own_tables_and_refuses_library_objects(tmp_path):
    names = task_objects("pull", "heldout")
    assert len(names) == 30 and all(n.startswith("heldout_pull_") for n in names)
    assert not set(names) & set(library_objects("pull"))
    gt = ground_truth("pull", seeds=2, objects=names[:2], store=tmp_path / "s.sqlite",
                      executor=SerialExecutor(), progress=False, rollout_fn=_half_the_seeds,
                      code_version="test-heldout", role="heldout")
    json_path, md_path = save_ground_truth(gt, tmp_path)
    assert (json_path.name, md_path.name) == ("heldout_pull.json", "heldout_pull.md")
    assert "held-out objects" in md_path.read_text().splitlines()[0]
    with pytest.raises(SweepError, match="not held-out objects of the pull task"):
        ground_truth("pull", seeds=1, objects=["walking_cane"], role="heldout",
                     store=tmp_path / "s.sqlite", progress=False)
    with pytest.raises(SweepError,
                       match="unknown object set 'zoo'; valid: library, heldout, validation"):
        task_objects("pull", "zoo")
    val = task_objects("pull", "validation")
    assert len(val) == 30 and not set(val) & set(names)
    gt = ground_truth("pull", seeds=1, objects=val[:1], store=tmp_path / "s.sqlite",
                      executor=SerialExecutor(), progress=False, rollout_fn=_half_the_seeds,
                      code_version="test-heldout", role="validation")
    assert save_ground_truth(gt, tmp_path)[0].name == "validation_pull.json"


def test_the_cli_labels_a_held_out_object_from_its_simulated_rollout(tmp_path, capsys):
    """``gt --set heldout`` on one object and one seed: the table holds the physics' outcome."""
    from toolanalogy_envs import make_tool, rollout
    from toolanalogy_reasoner.cli import main

    name = "heldout_pull_00"
    code = main(["gt", "--task", "pull", "--set", "heldout", "--objects", name, "--seeds", "1",
                 "--store", str(tmp_path / "s.sqlite"), "--out", str(tmp_path), "--workers", "0",
                 "--no-progress"])
    assert code == 0
    assert "1 rollouts run" in capsys.readouterr().out
    assert not (tmp_path / "gt_pull.json").exists()
    entry = json.loads((tmp_path / "heldout_pull.json").read_text())[name]
    direct = rollout("ToolPull-v0", make_tool(name), seed=0)
    assert entry["successes"] == [direct.success] and entry["seeds"] == [0]
    assert entry["label"] == label_for(float(direct.success))
    assert entry["metrics"]["contact_reach"] == pytest.approx(direct.metrics["contact_reach"],
                                                              abs=1e-6)
