"""Tests for discovery/sequential.py and discovery/bisection.py, and the sequential procedure
of pipeline/sequential_discovery.py on synthetic Bernoulli outcomes (no physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolanalogy_reasoner.discovery import (
    DiscoveryError,
    EndSearch,
    SequentialTest,
    SuccessCurve,
    bisect_end,
    discover,
)
from toolanalogy_reasoner.discovery.sequential import FAILS, UNDECIDED, WORKS


def _run(test: SequentialTest, p: float, rng: np.random.Generator) -> tuple[str, int]:
    """One edit's seeds under the test: (verdict, seeds run)."""
    outcomes: list[float] = []
    while True:
        outcomes += list((rng.random(test.next_seeds(len(outcomes)) - len(outcomes)) < p)
                         .astype(float))
        verdict = test.verdict(np.array(outcomes))
        if verdict != UNDECIDED:
            return verdict, len(outcomes)


# ----------------------------------------------------------------------------- the SPRT
def test_a_clean_edit_stops_after_the_first_batch_of_three_seeds():
    test = SequentialTest()
    assert test.checkpoints() == [3, 6, 9, 10]
    assert test.verdict(np.ones(3)) == WORKS and test.verdict(np.zeros(3)) == FAILS
    assert test.verdict(np.array([1, 1, 0])) == UNDECIDED
    assert test.verdict(np.array([1, 0, 1, 0, 1, 0, 1, 0, 1, 0])) == WORKS  # 5/10 at the cap
    assert test.verdict(np.array([1, 0, 1, 0, 1, 0, 0, 0, 1, 0])) == FAILS


@pytest.mark.parametrize("p", [0.05, 0.2, 0.5, 0.8, 0.95])
def test_the_exact_error_rates_match_simulated_bernoulli_edits(p):
    test = SequentialTest()
    oc = test.operating_characteristic(p)
    rng = np.random.default_rng(int(p * 1000))
    runs = [_run(test, p, rng) for _ in range(4000)]
    works = np.mean([v == WORKS for v, _n in runs])
    seeds = np.mean([n for _v, n in runs])
    sd = math.sqrt(oc.p_works * (1 - oc.p_works) / len(runs))
    assert abs(works - oc.p_works) <= 4 * sd + 1e-3
    assert seeds == pytest.approx(oc.expected_seeds, abs=0.1)


def test_the_stated_error_bounds_hold():
    test = SequentialTest()
    assert test.operating_characteristic(0.2).p_works < 0.036  # nominal alpha 0.05
    assert test.operating_characteristic(0.8).p_fails < 0.014
    for p in (0.0, 0.1, 0.2, 0.8, 0.9, 1.0):
        assert test.operating_characteristic(p).p_differs_from_full < 0.0075
    assert max(test.operating_characteristic(p).p_differs_from_full
               for p in np.linspace(0, 1, 41)) < 0.04
    assert test.operating_characteristic(1.0).expected_seeds == pytest.approx(3.0)


def test_bad_settings_are_refused_with_the_reason():
    with pytest.raises(DiscoveryError, match="delta"):
        SequentialTest(threshold=0.9, delta=0.3)
    with pytest.raises(DiscoveryError, match="batch"):
        SequentialTest(batch=0)


# ----------------------------------------------------------------------------- bisection
def test_bisection_finds_the_end_of_a_step_to_its_resolution():
    for edge in (-0.83, -0.31, -0.07):
        search = bisect_end(lambda s, e=edge: s >= e, -1, resolution=0.125)
        assert search.failing is not None and search.failing < edge <= search.working
        assert search.working - search.failing <= 0.125
        assert len(search.tested) == 4  # the end and three halvings


def test_bisection_on_a_noisy_success_curve_with_the_sequential_test():
    """A logistic success curve (50 % at slider +0.42); each verdict from the SPRT on
    Bernoulli seeds: the end lands within one sweep step (0.2) of the true crossing."""
    test = SequentialTest()
    rng = np.random.default_rng(3)
    off = []
    for _ in range(200):
        search = bisect_end(lambda s: _run(test, 1 / (1 + math.exp(25 * (s - 0.42))),
                                           rng)[0] == WORKS, +1)
        off.append(abs(search.working - 0.42))
    assert np.mean(np.array(off) <= 0.2) >= 0.97


def test_an_end_that_works_leaves_the_side_open_after_one_edit():
    search = bisect_end(lambda s: True, +1)
    assert search.open and search.working == 1.0 and list(search.tested) == [1.0]


def test_a_wrong_side_is_refused():
    with pytest.raises(DiscoveryError, match="side"):
        EndSearch(-1).update(0.5, True)


# ----------------------------------------------------------------------------- composition
def _adaptive_curves(p_of, features, rng, test):
    """The sequential procedure's data for synthetic features: the source on 10 seeds, each
    side bisected, each edit's seeds stopped by the SPRT. ``p_of(feature, slider)``."""
    source = (rng.random(test.max_seeds) < p_of(None, 0.0)).astype(float)
    curves = []
    for name in features:
        rows = {}

        def works(s, name=name, rows=rows):
            out: list[float] = []
            while True:
                out += list((rng.random(test.next_seeds(len(out)) - len(out))
                             < p_of(name, s)).astype(float))
                verdict = test.verdict(np.array(out))
                if verdict != UNDECIDED:
                    rows[s] = np.r_[out, np.full(test.max_seeds - len(out), np.nan)]
                    return verdict == WORKS

        for side in (-1, 1):
            bisect_end(works, side)
        sliders = sorted(rows)
        curves.append(SuccessCurve(name, np.array(sliders), np.array([rows[s] for s in
                                                                      sliders]),
                                   0.0, source_outcomes=source))
    return curves


def test_the_family_wise_false_positive_rate_stays_under_alpha_with_no_effect():
    """No feature has an effect (every edit succeeds with the source's rate, 0.7): over 200
    repetitions of the whole adaptive procedure on 5 features, the share of repetitions that
    call any feature causal stays at or under alpha = 0.05 (plus sampling slack)."""
    test = SequentialTest()
    rng = np.random.default_rng(11)
    hits = 0
    for _ in range(200):
        curves = _adaptive_curves(lambda _f, _s: 0.7, "abcde", rng, test)
        tests = discover(curves, rng=rng, n_permutations=499)
        hits += any(t.causal for t in tests.values())
    assert hits / 200 <= 0.05 + 2 * math.sqrt(0.05 * 0.95 / 200)


def test_a_real_effect_is_still_found_from_the_adaptive_data():
    test = SequentialTest()
    rng = np.random.default_rng(5)
    found = 0
    for _ in range(20):
        curves = _adaptive_curves(
            lambda f, s: 0.0 if (f == "a" and s < -0.4) else 0.97, "abcde", rng, test)
        tests = discover(curves, rng=rng, n_permutations=999)
        found += tests["a"].causal and not any(tests[f].causal for f in "bcde")
    assert found >= 18
