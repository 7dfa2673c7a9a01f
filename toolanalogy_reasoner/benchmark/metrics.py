"""The benchmark's metrics: top-n accuracy, seed disagreement and the rollout ceiling."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from toolanalogy_reasoner.errors import BenchError

__all__ = ["mean_std", "rollout_ceiling", "seed_disagreement", "top_n_accuracy"]


def top_n_accuracy(order: Sequence[str], suitable: Sequence[str]) -> float:
    """Fraction of the ``n`` suitable objects among the first ``n`` names of ``order``.

    Args:
        order: Candidate names, best first (a method's ranking).
        suitable: The ground truth's suitable names (``n = len(suitable)`` >= 1).

    Raises:
        BenchError: No suitable object (the metric is undefined).
    """
    truth = set(suitable)
    if not truth:
        raise BenchError("top-n accuracy is undefined without suitable objects")
    return len(truth & set(list(order)[:len(truth)])) / len(truth)


def seed_disagreement(outcomes: np.ndarray) -> float:
    """Mean over objects of the share of seed pairs whose outcomes differ.

    Args:
        outcomes: (objects, seeds) of 0/1, at least two seeds.
    """
    arr = np.asarray(outcomes, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 2 or arr.shape[0] == 0:
        raise BenchError(f"outcomes must be (objects, >= 2 seeds), got shape {arr.shape}")
    s = arr.shape[1]
    k = arr.sum(axis=1)
    return float(np.mean(k * (s - k) / (s * (s - 1) / 2)))


def rollout_ceiling(outcomes: np.ndarray) -> float:
    """The best accuracy any one-verdict-per-object classifier can reach on these rollouts.

    An object with ``k`` successes out of ``s`` seeds agrees with at most ``max(k, s - k)`` of
    them whatever the verdict, so the bound is the mean of ``max(k, s - k) / s``. With two
    seeds it is ``1 - d / 2``, where ``d`` is the share of objects whose seeds disagree
    (:func:`seed_disagreement`; the paper's dashed line is ``1 - d``, the agreement of two
    seeds with each other).

    Args:
        outcomes: (objects, seeds) of 0/1, at least one seed.
    """
    arr = np.asarray(outcomes, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 1 or arr.shape[0] == 0:
        raise BenchError(f"outcomes must be (objects, seeds), got shape {arr.shape}")
    rate = arr.mean(axis=1)
    return float(np.mean(np.maximum(rate, 1.0 - rate)))


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and population std (the paper's ±) of values."""
    arr = np.asarray(values, dtype=float)
    return float(arr.mean()), float(arr.std())  # population std, as the paper's ±
