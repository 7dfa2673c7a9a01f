"""Working ranges of causal features, their boundary tools, and the capped joint grid.

Working range (:func:`working_range`)
-------------------------------------
The contiguous interval of tested values around the source value whose success rate is at
least ``threshold`` (0.5). It grows outwards from the source and stops at the first value
that fails or was not tested (all seeds missing), so a working island elsewhere in the range
is not joined to it. Its ends are tested values, the *boundary tools*: the smallest and the
largest edits that still worked (the paper's O*_xl and O*_xh). The range does not
extrapolate: when the last tested value still works, the flags ``low_open`` / ``high_open``
say the true range may extend beyond it.

Joint grid (:func:`joint_grid`)
-------------------------------
After the single-feature sweeps, combinations of the causal features are tested together.
The full grid grows as ``levels ** k``, so beyond ``cap`` combinations it is sampled:
a Latin-hypercube-style design in which every level of every feature appears (almost)
equally often, drawn from an explicit Generator, always including the source combination.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner.discovery.stats import DiscoveryError, SuccessCurve, _check_rng

__all__ = ["JointGrid", "WorkingRange", "joint_grid", "working_range"]


@dataclasses.dataclass(frozen=True)
class WorkingRange:
    """The working range of one feature.

    Attributes:
        feature: Feature name.
        lo, hi: The range [unit]: the smallest and largest working tested values.
        lo_slider, hi_slider: Their editor sliders (None if the curve has no sliders; the
            source itself has slider 0).
        source_value: The source's value [unit].
        threshold: Success rate a value needed.
        low_open, high_open: The range reaches the lowest / highest tested value, so it may
            extend beyond what was tested.
    """

    feature: str
    lo: float
    hi: float
    lo_slider: float | None
    hi_slider: float | None
    source_value: float
    threshold: float
    low_open: bool
    high_open: bool

    def contains(self, value: float) -> bool:
        """Whether ``value`` [unit] lies in ``[lo, hi]``."""
        return self.lo <= float(value) <= self.hi

    @property
    def boundary_tools(self) -> dict[str, dict[str, float | None]]:
        """``{"low": {"value", "slider"}, "high": {...}}``: the boundary tools' edits."""
        return {"low": {"value": self.lo, "slider": self.lo_slider},
                "high": {"value": self.hi, "slider": self.hi_slider}}

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {**dataclasses.asdict(self), "boundary_tools": self.boundary_tools}


def working_range(curve: SuccessCurve, *, threshold: float = 0.5) -> WorkingRange | None:
    """The contiguous working interval around the source value (see the module docstring).

    The source's own outcomes, if the curve has them, are a point at the source value (merged
    with an edit value equal to it).

    Returns:
        The :class:`WorkingRange`, or None when the source value itself does not reach the
        threshold (then no interval around it works).
    """
    if not 0.0 < threshold <= 1.0:
        raise DiscoveryError(f"threshold must be in (0, 1], got {threshold}")
    values = list(curve.values)
    outcomes = [row for row in curve.outcomes]
    sliders: list[float | None] = (list(curve.sliders) if curve.sliders is not None
                                   else [None] * len(values))
    if curve.source_outcomes is not None:
        match = [i for i, v in enumerate(values)
                 if math.isclose(v, curve.source_value, rel_tol=1e-9, abs_tol=1e-12)]
        if match:
            i = match[0]
            outcomes[i] = np.concatenate([outcomes[i], curve.source_outcomes])
        else:
            values.append(curve.source_value)
            outcomes.append(curve.source_outcomes)
            sliders.append(0.0)
    order = np.argsort(values, kind="stable")
    vals = np.asarray(values)[order]
    slid = [sliders[i] for i in order]
    rates = []
    for i in order:
        row = np.asarray(outcomes[i], dtype=float)
        rates.append(float(np.nanmean(row)) if np.any(~np.isnan(row)) else math.nan)
    start = int(np.argmin(np.abs(vals - curve.source_value)))
    if not rates[start] >= threshold:  # also False for NaN
        return None
    left = start
    while left - 1 >= 0 and rates[left - 1] >= threshold:
        left -= 1
    right = start
    while right + 1 < len(vals) and rates[right + 1] >= threshold:
        right += 1
    return WorkingRange(
        feature=curve.feature,
        lo=float(vals[left]), hi=float(vals[right]),
        lo_slider=None if slid[left] is None else float(slid[left]),
        hi_slider=None if slid[right] is None else float(slid[right]),
        source_value=curve.source_value, threshold=float(threshold),
        low_open=left == 0, high_open=right == len(vals) - 1)


@dataclasses.dataclass(frozen=True)
class JointGrid:
    """Slider combinations of several features.

    Attributes:
        features: Feature names (k,).
        sliders: (n, k) sliders in [-1, 1]; row 0 is the source (all zeros) when included.
        full_size: Size of the full grid (``prod(levels)``).
        sampled: Whether the grid was sampled down to the cap.
    """

    features: tuple[str, ...]
    sliders: np.ndarray
    full_size: int
    sampled: bool

    def __len__(self) -> int:
        return int(self.sliders.shape[0])

    def combos(self) -> list[dict[str, float]]:
        """Each row as ``{feature: slider}``."""
        return [dict(zip(self.features, (float(v) for v in row), strict=True))
                for row in self.sliders]


def joint_grid(
    features: Sequence[str],
    levels: int | Sequence[Sequence[float]] = 10,
    *,
    cap: int = 256,
    rng: np.random.Generator,
    include_source: bool = True,
) -> JointGrid:
    """The joint grid of slider levels over several features, capped at ``cap`` combinations.

    Args:
        features: Feature names (k,).
        levels: Levels per feature: a count (``linspace(-1, 1, count)`` for each) or one
            sequence of sliders per feature.
        cap: Most combinations returned.
        rng: The only source of randomness (used only when the grid is sampled).
        include_source: Put the source combination (all sliders 0) first.

    Returns:
        The :class:`JointGrid`. When the full grid fits under the cap it is returned whole,
        in lexicographic order; otherwise ``cap`` distinct combinations in which each
        feature's levels appear within one of equally often.
    """
    rng = _check_rng(rng)
    names = tuple(features)
    if len(set(names)) != len(names):
        raise DiscoveryError(f"feature names repeat: {list(names)}")
    if int(cap) < 1:
        raise DiscoveryError(f"cap must be >= 1, got {cap}")
    if isinstance(levels, (int, np.integer)):
        if int(levels) < 1:
            raise DiscoveryError(f"levels must be >= 1, got {levels}")
        axes = [np.linspace(-1.0, 1.0, int(levels)) if int(levels) > 1 else np.zeros(1)
                for _ in names]
    else:
        axes = [np.asarray(a, dtype=float).reshape(-1) for a in levels]
        if len(axes) != len(names):
            raise DiscoveryError(f"{len(axes)} level lists for {len(names)} features")
        for name, a in zip(names, axes, strict=True):
            if len(a) == 0 or not np.isfinite(a).all() or np.abs(a).max() > 1.0:
                raise DiscoveryError(f"levels of {name!r} must be finite sliders in [-1, 1]")
    if not names:
        return JointGrid((), np.zeros((1 if include_source else 0, 0)), 1, False)
    full = int(np.prod([len(a) for a in axes]))
    source = np.zeros(len(names))
    source_in_grid = all(np.any(np.isclose(a, 0.0)) for a in axes)
    extra = 1 if include_source and not source_in_grid else 0
    if full + extra <= cap:
        rows = np.asarray(list(itertools.product(*axes)), dtype=float)
        if include_source:
            rows = rows[~np.all(np.isclose(rows, 0.0), axis=1)]
            rows = np.vstack([source[None], rows])
        return JointGrid(names, rows, full, False)
    n = int(cap) - (1 if include_source else 0)
    seen: set[tuple[int, ...]] = set()
    if include_source and source_in_grid:
        seen.add(tuple(int(np.argmin(np.abs(a))) for a in axes))
    chosen: list[tuple[int, ...]] = []
    for _ in range(50):
        if len(chosen) >= n:
            break
        need = n - len(chosen)
        size = -(-need // max(len(a) for a in axes)) * max(len(a) for a in axes)
        cols = [rng.permutation(np.resize(np.arange(len(a)), size))[:need] for a in axes]
        for row in zip(*cols, strict=True):
            key = tuple(int(i) for i in row)
            if key not in seen and len(chosen) < n:
                seen.add(key)
                chosen.append(key)
    rows = np.asarray([[axes[j][i] for j, i in enumerate(key)] for key in chosen], dtype=float)
    if include_source:
        rows = np.vstack([source[None], rows]) if len(rows) else source[None]
    return JointGrid(names, rows, full, True)
