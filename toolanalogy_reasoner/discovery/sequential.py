"""Sequential seeds: stop an edit's rollouts once its verdict (working or not) is clear.

An edit *works* when its success rate reaches ``threshold`` (0.5). Rather than running every
edit on all ``max_seeds`` seeds, its seeds run in batches (seeds 0, 1, 2, ... in order, so
seeds stay blocks across edits) and after each batch a truncated sequential probability ratio
test (Wald's SPRT) decides whether to stop.

The test (:class:`SequentialTest`)
----------------------------------
*Hypotheses:* ``H_fail: p = threshold - delta`` against ``H_work: p = threshold + delta``
(``delta`` = 0.3: rates of 0.2 and 0.8 around 0.5). Rates inside the indifference zone
``(threshold - delta, threshold + delta)`` are the marginal edits; for them no error rate is
promised, and they usually run to ``max_seeds``.

*Statistic:* the log likelihood ratio after ``k`` successes in ``n`` seeds,
``L = k log(p1/p0) + (n - k) log((1 - p1)/(1 - p0))``.

*Stopping:* after each batch, stop with "works" when ``L >= log((1 - beta)/alpha)`` and with
"fails" when ``L <= log(beta/(1 - alpha))`` (Wald's bounds, ``alpha = beta = 0.05``), provided
the rate so far is on the same side of ``threshold`` (so the verdict always agrees with the
rate the working range is computed from). At ``max_seeds`` the verdict is the rate's side of
``threshold``: the exhaustive procedure's own rule on the same seeds.

*Error rates:* Wald's bounds guarantee ``P(works | p <= p0) <= alpha`` and
``P(fails | p >= p1) <= beta`` approximately; :meth:`SequentialTest.operating_characteristic`
computes them exactly for the batches and the truncation by dynamic programming over
``(n, k)``, together with the probability that the verdict differs from the one all
``max_seeds`` seeds would give (the exhaustive procedure's). With the defaults (batches of 3,
at most 10 seeds, threshold 0.5): an edit that always succeeds or always fails stops after 3
seeds; P(works) is 0.23 % at ``p = 0.1`` and 3.5 % at ``p = 0.2`` (the 10-seed rule itself:
0.16 % and 3.3 %), P(fails) 0.11 % at ``p = 0.9`` and 1.3 % at ``p = 0.8``; the verdict
differs from the 10-seed verdict with probability at most 0.73 % outside ``0.2 < p < 0.8``
and at most 3.9 % anywhere (at ``p = 0.5``). ``docs/discovery.md`` has the table and how these
rates compose with the permutation test and the Holm correction.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from toolanalogy_reasoner.discovery.stats import DiscoveryError

__all__ = ["FAILS", "UNDECIDED", "WORKS", "OperatingCharacteristic", "SequentialTest"]

WORKS, FAILS, UNDECIDED = "works", "fails", "undecided"


@dataclasses.dataclass(frozen=True)
class OperatingCharacteristic:
    """What the test does at one true success rate ``p``.

    Attributes:
        p: The true success rate.
        p_works: Probability that the verdict is "works".
        p_fails: Probability that the verdict is "fails" (``1 - p_works``).
        expected_seeds: Expected number of seeds run.
        p_differs_from_full: Probability that the verdict differs from the one all
            ``max_seeds`` seeds would give (the exhaustive procedure's).
    """

    p: float
    p_works: float
    p_fails: float
    expected_seeds: float
    p_differs_from_full: float


@dataclasses.dataclass(frozen=True)
class SequentialTest:
    """The truncated SPRT on an edit's seeds (see the module docstring).

    Attributes:
        threshold: Success rate at which an edit works.
        delta: Half-width of the indifference zone around ``threshold``.
        alpha: Nominal P(works) at ``p = threshold - delta``.
        beta: Nominal P(fails) at ``p = threshold + delta``.
        batch: Seeds per batch (the first batch included).
        max_seeds: Most seeds per edit; the verdict there is the rate's side of ``threshold``.
    """

    threshold: float = 0.5
    delta: float = 0.3
    alpha: float = 0.05
    beta: float = 0.05
    batch: int = 3
    max_seeds: int = 10

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold <= 1.0:
            raise DiscoveryError(f"threshold must be in (0, 1], got {self.threshold}")
        p0, p1 = self.threshold - self.delta, self.threshold + self.delta
        if not (0.0 < self.delta and p0 > 0.0 and p1 < 1.0):
            raise DiscoveryError(
                f"delta {self.delta} around threshold {self.threshold} must leave both rates "
                f"inside (0, 1), got {p0:.3g} and {p1:.3g}; use a smaller delta")
        for name in ("alpha", "beta"):
            if not 0.0 < getattr(self, name) < 0.5:
                raise DiscoveryError(f"{name} must be in (0, 0.5), got {getattr(self, name)}")
        for name, low in (("batch", 1), ("max_seeds", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise DiscoveryError(f"{name} must be an integer >= {low}, got {value!r}")

    @property
    def rates(self) -> tuple[float, float]:
        """``(p0, p1)``: the failing and the working rate the test tells apart."""
        return self.threshold - self.delta, self.threshold + self.delta

    def llr(self, successes: int, n: int) -> float:
        """The log likelihood ratio of "works" over "fails" after ``successes`` of ``n``."""
        p0, p1 = self.rates
        return successes * math.log(p1 / p0) + (n - successes) * math.log((1 - p1) / (1 - p0))

    def checkpoints(self) -> list[int]:
        """Seed counts after which the test looks: every ``batch``, and ``max_seeds``."""
        points = list(range(self.batch, self.max_seeds, self.batch))
        return [*points, self.max_seeds]

    def verdict(self, outcomes: np.ndarray) -> str:
        """``"works"``, ``"fails"`` or ``"undecided"`` from an edit's outcomes so far.

        Args:
            outcomes: (n,) outcomes of seeds ``0..n-1`` in order: 1 success, 0 failure, NaN
                missing (a crashed rollout; left out of the counts).
        """
        arr = np.asarray(outcomes, dtype=float).reshape(-1)
        done = arr[~np.isnan(arr)]
        n, k = len(done), int(done.sum())
        if n == 0:
            return UNDECIDED
        rate = k / n
        if len(arr) >= self.max_seeds:
            return WORKS if rate >= self.threshold else FAILS
        upper = math.log((1 - self.beta) / self.alpha)
        lower = math.log(self.beta / (1 - self.alpha))
        score = self.llr(k, n)
        if score >= upper and rate >= self.threshold:
            return WORKS
        if score <= lower and rate < self.threshold:
            return FAILS
        return UNDECIDED

    def next_seeds(self, n_run: int) -> int:
        """How many seeds the edit should have after its next batch (``n_run`` so far)."""
        return next((c for c in self.checkpoints() if c > n_run), self.max_seeds)

    def operating_characteristic(self, p: float) -> OperatingCharacteristic:
        """The exact verdict probabilities and expected seeds at true rate ``p``.

        Dynamic programming over the number of successes at each checkpoint: the mass of the
        paths that are still undecided moves on, the rest is counted as a verdict.
        """
        if not 0.0 <= p <= 1.0:
            raise DiscoveryError(f"p must be in [0, 1], got {p}")
        alive = np.zeros(self.max_seeds + 1)
        alive[0] = 1.0
        works = expected = differs = 0.0
        need = math.ceil(self.threshold * self.max_seeds - 1e-9)  # successes to work at the cap
        n_prev = 0
        for n in self.checkpoints():
            step = n - n_prev
            grown = np.zeros(self.max_seeds + 1)
            binom = np.array([math.comb(step, j) * p ** j * (1 - p) ** (step - j)
                              for j in range(step + 1)])
            for k in np.flatnonzero(alive):
                grown[k:k + step + 1] += alive[k] * binom
            alive = np.zeros_like(grown)
            for k in range(n + 1):
                if grown[k] == 0.0:
                    continue
                outcome = np.r_[np.ones(k), np.zeros(n - k)]
                v = self.verdict(outcome) if n < self.max_seeds else (
                    WORKS if k / n >= self.threshold else FAILS)
                if v == UNDECIDED:
                    alive[k] = grown[k]
                    continue
                expected += grown[k] * n
                rest = self.max_seeds - n
                full_works = sum(math.comb(rest, j) * p ** j * (1 - p) ** (rest - j)
                                 for j in range(max(need - k, 0), rest + 1))
                if v == WORKS:
                    works += grown[k]
                    differs += grown[k] * (1.0 - full_works)
                else:
                    differs += grown[k] * full_works
            n_prev = n
        return OperatingCharacteristic(float(p), float(works), float(1.0 - works),
                                       float(expected), float(differs))
