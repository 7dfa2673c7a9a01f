"""Tests for ranking.py."""

from __future__ import annotations

import dataclasses
import math

from toolanalogy_reasoner.ranking import rank_candidates, rank_key


@dataclasses.dataclass
class _Report:  # the attributes of pipeline.CandidateReport the ranking reads
    name: str
    suitable: bool
    score: float


def test_suitable_candidates_come_first_then_the_larger_margin():
    reports = [_Report("low", True, 0.1), _Report("no", False, 0.8), _Report("high", True, 0.6)]
    assert [r.name for r in rank_candidates(reports)] == ["high", "low", "no"]


def test_an_unbounded_margin_ranks_first_and_a_missing_one_last_in_its_group():
    reports = [_Report("nan", True, math.nan), _Report("inf", True, math.inf),
               _Report("mid", True, 0.2), _Report("neg_inf", True, -math.inf)]
    assert [r.name for r in rank_candidates(reports)] == ["inf", "mid", "nan", "neg_inf"]


def test_ties_go_by_name_and_mappings_sort_like_reports():
    dicts = [{"name": n, "suitable": s, "score": v} for n, s, v in
             (("b", True, 0.5), ("a", True, 0.5), ("c", False, 0.5))]
    objects = [_Report(d["name"], d["suitable"], d["score"]) for d in dicts]
    assert [d["name"] for d in rank_candidates(dicts)] == ["a", "b", "c"]
    assert [r.name for r in rank_candidates(objects)] == ["a", "b", "c"]
    assert rank_key(True, 0.5, "a") < rank_key(False, 9.0, "a")
