"""Is a feature causal? A permutation test on its success-rate curve.

Each counterfactual tool (the source with one feature edited to one value) runs on the same
seeds, giving an outcome matrix ``(values, seeds)`` of successes and failures. Seed ``j`` draws
the same scene (puck position, tool placement) for every value, so seeds are blocks.

The test (:func:`causal_test`)
------------------------------
*Null hypothesis:* the outcome does not depend on the edit value; within a seed, the outcomes
of the different values are exchangeable.

*Statistic:* the between-value sum of squares of the success rates,
``T = sum_v n_v (p_v - p_bar)^2`` (``n_v`` valid seeds of value v, ``p_v`` its success rate,
``p_bar`` the pooled rate). It is the numerator of Pearson's chi-square test of homogeneity;
the pooled rate is fixed under the permutations, so ranking by T is ranking by chi-square.
The unedited source tool, when its outcomes are given, is one more group.

*Reference distribution:* ``n_permutations`` seed-stratified permutations, each shuffling the
outcomes across values within every seed (so an easy seed stays easy), drawn from an explicit
Generator. ``p = (1 + #{T_perm >= T_obs}) / (1 + n_permutations)``, which is never 0 and is
a valid p-value for any number of permutations.

*Effect size:* the largest drop and the largest rise of a value's success rate against the
source's (``source_outcomes`` if given, else the value nearest the source value).

*Decision:* causal iff ``p < alpha_feature`` **and** ``effect > noise_floor``. The seed-noise
floor is ``max(min_effect, noise_z * sqrt(2 p_s (1 - p_s) / n_s))``: ``noise_z`` (2) standard
deviations of the difference between two ``n_s``-seed estimates of the source's success rate
``p_s``, i.e. how far a rate moves by chance when the tool does not change; ``min_effect``
(0.2, two seeds in ten) keeps a deterministic source (``p_s = 1``) from calling one stray
failure an effect. With
several features (:func:`discover`) ``alpha_feature`` comes from a Holm step-down correction
(the default; a uniformly more powerful form of Bonferroni that also controls the
family-wise error rate), plain Bonferroni (``alpha / m``), or none.

Missing outcomes (an edit the editor refused, a rollout that crashed) are NaN: they are left
out of their value's rate and never permuted.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner.errors import ReasonerError

__all__ = [
    "CORRECTIONS",
    "TEST_NAME",
    "CausalTest",
    "DiscoveryError",
    "SuccessCurve",
    "causal_test",
    "discover",
]

TEST_NAME = "seed-stratified permutation test of homogeneity (between-value sum of squares)"
CORRECTIONS = ("holm", "bonferroni", "none")


class DiscoveryError(ReasonerError, ValueError):
    """Causal discovery got bad input: a malformed curve, alpha or generator."""


def _check_rng(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise DiscoveryError(f"rng must be a numpy Generator, got {type(rng).__name__}; pass "
                             "np.random.default_rng(seed) so the test is reproducible")
    return rng


@dataclasses.dataclass(frozen=True)
class SuccessCurve:
    """One feature's counterfactual outcomes.

    Attributes:
        feature: Feature name.
        values: Physical edit values (v,) [unit].
        outcomes: (v, s) outcomes: 1 success, 0 failure, NaN missing. Column j is seed j.
        source_value: The source tool's value [unit].
        source_outcomes: Optional (s,) outcomes of the unedited source on the same seeds.
        sliders: Optional (v,) editor sliders of the values.
        unit: The feature's unit (``"m"``, ``"rad"``, ``"kg"``, ...).
        kind: ``"geometric"`` or ``"physical"``.
    """

    feature: str
    values: np.ndarray
    outcomes: np.ndarray
    source_value: float
    source_outcomes: np.ndarray | None = None
    sliders: np.ndarray | None = None
    unit: str = ""
    kind: str = "geometric"

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=np.float64).reshape(-1)
        try:
            outcomes = np.asarray(self.outcomes, dtype=np.float64)
        except (TypeError, ValueError):
            raise DiscoveryError(f"feature {self.feature!r}: outcomes must be numbers (1 "
                                 "success, 0 failure, NaN missing)") from None
        if outcomes.ndim == 1:
            outcomes = outcomes[:, None]
        if outcomes.ndim != 2 or outcomes.shape[0] != len(values):
            raise DiscoveryError(f"feature {self.feature!r}: outcomes must have shape (values, "
                                 f"seeds) = ({len(values)}, s), got {outcomes.shape}")
        if len(values) == 0:
            raise DiscoveryError(f"feature {self.feature!r} has no edit values; generate its "
                                 "counterfactuals first")
        if not np.isfinite(values).all() or not math.isfinite(float(self.source_value)):
            raise DiscoveryError(f"feature {self.feature!r}: edit values and the source value "
                                 "must be finite")
        ok = np.isnan(outcomes) | (outcomes == 0) | (outcomes == 1)
        if not ok.all():
            raise DiscoveryError(f"feature {self.feature!r}: outcomes must be 0, 1 or NaN; "
                                 f"got {np.unique(outcomes[~ok])[:5]}")
        src = None
        if self.source_outcomes is not None:
            src = np.asarray(self.source_outcomes, dtype=np.float64).reshape(-1)
            if len(src) != outcomes.shape[1]:
                raise DiscoveryError(f"feature {self.feature!r}: {len(src)} source outcomes "
                                     f"for {outcomes.shape[1]} seeds; run the source on the "
                                     "same seeds")
            if not (np.isnan(src) | (src == 0) | (src == 1)).all():
                raise DiscoveryError(f"feature {self.feature!r}: source outcomes must be 0, 1 "
                                     "or NaN")
        sliders = None
        if self.sliders is not None:
            sliders = np.asarray(self.sliders, dtype=np.float64).reshape(-1)
            if len(sliders) != len(values):
                raise DiscoveryError(f"feature {self.feature!r}: {len(sliders)} sliders for "
                                     f"{len(values)} values")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "outcomes", outcomes)
        object.__setattr__(self, "source_value", float(self.source_value))
        object.__setattr__(self, "source_outcomes", src)
        object.__setattr__(self, "sliders", sliders)

    @property
    def n_seeds(self) -> int:
        """Seeds per value (columns)."""
        return int(self.outcomes.shape[1])

    @property
    def counts(self) -> np.ndarray:
        """Valid (non-missing) seeds per value (v,)."""
        return np.sum(~np.isnan(self.outcomes), axis=1)

    @property
    def rates(self) -> np.ndarray:
        """Success rate per value (v,); NaN where every seed is missing."""
        with np.errstate(invalid="ignore"):
            return np.nansum(self.outcomes, axis=1) / np.where(self.counts > 0, self.counts,
                                                               np.nan)

    @property
    def stderr(self) -> np.ndarray:
        """Binomial standard error sqrt(p (1 - p) / n) of each rate (v,)."""
        p = self.rates
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(p * (1 - p) / self.counts)

    @property
    def source_rate(self) -> float:
        """The source's success rate: from ``source_outcomes``, else the nearest value's."""
        if self.source_outcomes is not None and np.any(~np.isnan(self.source_outcomes)):
            return float(np.nanmean(self.source_outcomes))
        return float(self.rates[self.source_index])

    @property
    def source_index(self) -> int:
        """Index of the edit value nearest the source value."""
        return int(np.argmin(np.abs(self.values - self.source_value)))

    def groups(self) -> np.ndarray:
        """The outcome matrix with the source outcomes (if any) as an extra first row."""
        if self.source_outcomes is None:
            return self.outcomes
        return np.vstack([self.source_outcomes[None, :], self.outcomes])


@dataclasses.dataclass(frozen=True)
class CausalTest:
    """The result of :func:`causal_test` for one feature.

    Attributes:
        feature: Feature name.
        statistic: The between-value sum of squares T.
        p_value: Permutation p-value.
        effect: ``max(max_drop, max_rise)``: the largest change of success rate vs the source.
        max_drop: Source rate minus the lowest rate (may be negative).
        max_rise: Highest rate minus the source rate (may be negative).
        source_rate: The source's success rate.
        noise_floor: The effect seed noise alone reaches (see the module docstring).
        alpha: The significance level this feature was judged at (after correction).
        causal: ``p_value < alpha and effect > noise_floor``.
        n_permutations: Permutations drawn.
        test: The test's name.
    """

    feature: str
    statistic: float
    p_value: float
    effect: float
    max_drop: float
    max_rise: float
    source_rate: float
    noise_floor: float
    alpha: float
    causal: bool
    n_permutations: int
    test: str = TEST_NAME

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict of the fields."""
        return dataclasses.asdict(self)


def _permuted_sums(groups: np.ndarray, n_perm: int, rng: np.random.Generator,
                   stratify: bool) -> np.ndarray:
    """Successes per group (n_perm, g) under outcome permutations."""
    n_groups = groups.shape[0]
    sums = np.zeros((n_perm, n_groups))
    valid = ~np.isnan(groups)
    if stratify:
        for col in range(groups.shape[1]):
            rows = np.flatnonzero(valid[:, col])
            if len(rows) < 2:
                if len(rows) == 1:
                    sums[:, rows[0]] += groups[rows[0], col]
                continue
            vals = groups[rows, col]
            order = np.argsort(rng.random((n_perm, len(rows))), axis=1)
            sums[:, rows] += vals[order]
        return sums
    rows, cols = np.nonzero(valid)
    vals = groups[rows, cols]
    order = np.argsort(rng.random((n_perm, len(vals))), axis=1)
    permuted = vals[order]
    for g in range(n_groups):
        sums[:, g] = permuted[:, rows == g].sum(axis=1)
    return sums


def causal_test(
    curve: SuccessCurve,
    *,
    alpha: float = 0.05,
    n_permutations: int = 4999,
    rng: np.random.Generator,
    stratify: bool = True,
    min_effect: float = 0.2,
    noise_z: float = 2.0,
) -> CausalTest:
    """Test whether a feature's edits change the success rate (see the module docstring).

    Args:
        curve: The feature's outcomes.
        alpha: Significance level for this feature (already corrected for multiple features).
        n_permutations: Permutations of the reference distribution.
        rng: The only source of randomness.
        stratify: Permute within seeds (True) or across all outcomes (False).
        min_effect: Smallest effect ever called causal (a success-rate difference).
        noise_z: Multiple of the seed-noise standard deviation that sets the floor.

    Returns:
        The :class:`CausalTest`.
    """
    rng = _check_rng(rng)
    if not 0.0 < alpha < 1.0:
        raise DiscoveryError(f"alpha must be in (0, 1), got {alpha}")
    if int(n_permutations) < 1:
        raise DiscoveryError(f"n_permutations must be >= 1, got {n_permutations}")
    groups = curve.groups()
    counts = np.sum(~np.isnan(groups), axis=1).astype(float)
    if counts.sum() == 0:
        raise DiscoveryError(f"feature {curve.feature!r} has no outcomes (all missing); run "
                             "its rollouts first")
    obs_sums = np.nansum(groups, axis=1)
    has = counts > 0
    pooled = float(obs_sums.sum() / counts.sum())

    def statistic(sums: np.ndarray) -> np.ndarray:
        rates = np.where(has, sums / np.where(has, counts, 1.0), pooled)
        return np.sum(counts * (rates - pooled) ** 2, axis=-1)

    ref = 0 if curve.source_outcomes is not None else curve.source_index

    def effects(sums: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(largest drop, largest rise) of a value's rate against the reference group's."""
        rates = np.where(has, sums / np.where(has, counts, 1.0), np.nan)
        base = rates[..., ref]
        others = np.delete(rates, ref, axis=-1)
        if others.shape[-1] == 0:
            zero = np.zeros(np.shape(base))
            return zero, zero
        diff = others - base[..., None]
        valid = ~np.isnan(diff)
        rise = np.where(valid, diff, -np.inf).max(axis=-1)
        drop = np.where(valid, -diff, -np.inf).max(axis=-1)
        return np.where(np.isfinite(drop), drop, 0.0), np.where(np.isfinite(rise), rise, 0.0)

    t_obs = float(statistic(obs_sums))
    perm = _permuted_sums(groups, int(n_permutations), rng, stratify)
    t_perm = statistic(perm)
    p_value = float((1 + np.sum(t_perm >= t_obs - 1e-12)) / (1 + int(n_permutations)))
    drop, rise = effects(obs_sums)
    drop_f, rise_f = float(drop), float(rise)
    effect = max(drop_f, rise_f)
    n_ref = float(counts[ref])
    p_ref = float(obs_sums[ref] / n_ref) if n_ref > 0 else pooled
    noise = max(float(min_effect),
                noise_z * math.sqrt(2.0 * p_ref * (1.0 - p_ref) / max(n_ref, 1.0)))
    causal = bool(p_value < alpha and effect > noise)
    source_rate = float(obs_sums[ref] / counts[ref]) if counts[ref] > 0 else float("nan")
    return CausalTest(curve.feature, t_obs, p_value, effect, drop_f, rise_f, source_rate,
                      noise, float(alpha), causal, int(n_permutations))


def discover(
    curves: Sequence[SuccessCurve] | Mapping[str, SuccessCurve],
    *,
    alpha: float = 0.05,
    correction: str = "holm",
    n_permutations: int = 4999,
    rng: np.random.Generator,
    stratify: bool = True,
    min_effect: float = 0.2,
    noise_z: float = 2.0,
) -> dict[str, CausalTest]:
    """Test every feature, correcting for the number of features.

    Args:
        curves: The features' curves (a sequence or ``{name: curve}``).
        alpha: Family-wise significance level.
        correction: ``"holm"`` (step-down Bonferroni, the default), ``"bonferroni"`` or
            ``"none"``.
        n_permutations, rng, stratify, min_effect, noise_z: As in
            :func:`causal_test`; the features are tested in order with the one generator, so
            the results are reproducible.

    Returns:
        ``{feature: CausalTest}`` in input order; each ``alpha`` field is the level the
        feature was judged at.
    """
    rng = _check_rng(rng)
    if correction not in CORRECTIONS:
        raise DiscoveryError(f"unknown correction {correction!r}; use one of "
                             f"{', '.join(CORRECTIONS)}")
    if not 0.0 < alpha < 1.0:
        raise DiscoveryError(f"alpha must be in (0, 1), got {alpha}")
    items = list(curves.values()) if isinstance(curves, Mapping) else list(curves)
    names = [c.feature for c in items]
    if len(set(names)) != len(names):
        raise DiscoveryError(f"feature names repeat: {names}")
    m = max(len(items), 1)
    raw = [causal_test(c, alpha=alpha, n_permutations=n_permutations, rng=rng,
                       stratify=stratify, min_effect=min_effect, noise_z=noise_z)
           for c in items]
    levels: dict[str, float] = {}
    significant: dict[str, bool] = {}
    if correction == "holm":
        still = True
        for rank, t in enumerate(sorted(raw, key=lambda t: (t.p_value, names.index(t.feature)))):
            levels[t.feature] = alpha / (m - rank)
            still = still and t.p_value < levels[t.feature]  # step-down: stop at the first miss
            significant[t.feature] = still
    else:
        for t in raw:
            levels[t.feature] = alpha / m if correction == "bonferroni" else alpha
            significant[t.feature] = t.p_value < levels[t.feature]
    return {t.feature: dataclasses.replace(
        t, alpha=float(levels[t.feature]),
        causal=bool(significant[t.feature] and t.effect > t.noise_floor)) for t in raw}
