"""Tests for benchmark/assessment_store.py: the table of Ours' finished assessments.

The replay through a real benchmark run is tested in tests/test_bench.py
(``test_a_rerun_reuses_every_stored_rollout_and_assessment``).
"""

from __future__ import annotations

import json
import sqlite3

import pytest

from toolanalogy_reasoner.benchmark.assessment_store import (
    AssessmentStore,
    assessment_key,
    model_digest,
    package_code_version,
)
from toolanalogy_reasoner.discovery import CausalModel, FeatureRecord, write_model
from toolanalogy_reasoner.errors import StoreError

BASE = dict(method="sequential", ideal_sensing=False, model="m" * 16, code="c" * 16)


def test_every_input_of_an_assessment_changes_its_key():
    key = assessment_key("pull", "h" * 64, "crowbar", 3, **BASE)
    assert len(key) == 64 and key == assessment_key("pull", "h" * 64, "crowbar", 3, **BASE)
    others = {
        assessment_key("scoop", "h" * 64, "crowbar", 3, **BASE),
        assessment_key("pull", "g" * 64, "crowbar", 3, **BASE),
        assessment_key("pull", "h" * 64, "crowbar (2)", 3, **BASE),
        assessment_key("pull", "h" * 64, "crowbar", 4, **BASE),
        assessment_key("pull", "h" * 64, "crowbar", 3, **{**BASE, "method": "joint"}),
        assessment_key("pull", "h" * 64, "crowbar", 3, **{**BASE, "ideal_sensing": True}),
        assessment_key("pull", "h" * 64, "crowbar", 3, **{**BASE, "model": "n" * 16}),
        assessment_key("pull", "h" * 64, "crowbar", 3, **{**BASE, "code": "d" * 16}),
    }
    assert key not in others and len(others) == 8


def test_a_finished_assessment_is_committed_at_once_and_kept_first(tmp_path):
    path = tmp_path / "sweeps.sqlite"
    with AssessmentStore(path) as store:
        store.put("k1", "pull", "h1", 0, {"suitable": True, "inferred": {"shaft_length": 0.4}})
        # another connection (a second process, or the run after a kill) sees it already
        other = sqlite3.connect(str(path))
        assert other.execute("SELECT COUNT(*) FROM assessments").fetchone()[0] == 1
        other.close()
        store.put("k1", "pull", "h1", 0, {"suitable": False})  # the first result stays
        assert len(store) == 1
    with AssessmentStore(path) as store:
        got = store.get_many(["k1", "missing"])
    assert got == {"k1": {"suitable": True, "inferred": {"shaft_length": 0.4}}}


def test_the_table_lives_beside_the_rollouts_in_the_sweep_store(tmp_path):
    from toolanalogy_reasoner.sweeps import ResultStore

    path = tmp_path / "sweeps.sqlite"
    ResultStore(path).close()
    with AssessmentStore(path) as store:
        store.put("k", "reach", "h", 1, {"suitable": False})
    tables = {r[0] for r in sqlite3.connect(str(path)).execute(
        "SELECT name FROM sqlite_master WHERE type='table'")}
    assert {"results", "assessments"} <= tables


def test_a_store_that_is_not_a_database_fails_clearly(tmp_path):
    bad = tmp_path / "notes.sqlite"
    bad.write_text("these are notes, not a database\n" * 50)
    with pytest.raises(StoreError, match="SQLite"):
        AssessmentStore(bad).get_many(["k"])


def _model(lo: float) -> CausalModel:
    return CausalModel("pull", "hockey_stick", "offline", (
        FeatureRecord("shaft_length", "geometric", "m", True, 0.9, 0.0002, (lo, 0.7)),
        FeatureRecord("mass", "physical", "kg", True, 0.8, 0.0002, (0.05, 2.0)),
    ), meta={"timings": {"sweep": 18.7}, "rollouts": {"run": 586, "from_store": 0}})


def test_the_model_digest_covers_what_the_selector_reads_not_the_timings(tmp_path):
    cold = write_model(_model(0.3), tmp_path / "cold.json")
    warm_json = json.loads(cold.read_text())
    warm_json["timings"] = {"sweep": 0.01}
    warm_json["rollouts"] = {"run": 0, "from_store": 586}
    warm = tmp_path / "warm.json"
    warm.write_text(json.dumps(warm_json))
    other = write_model(_model(0.35), tmp_path / "other.json")
    assert model_digest(cold) == model_digest(warm)
    assert model_digest(cold) != model_digest(other)


def test_the_code_version_is_a_digest_of_both_packages():
    version = package_code_version()
    assert len(version) == 16 and int(version, 16) >= 0
    assert version == package_code_version()
