"""The sensitivity figure: success rate against feature value, one panel per feature.

Each panel shows the success rate of every tested value with binomial error bars
(``sqrt(p (1 - p) / n)`` over the seeds), the source value (dashed line), the success
threshold (dotted) and, for causal features, the working range (shaded). Causal panels are
highlighted and titled with their effect and p-value. Rendering uses matplotlib's Agg canvas
directly, so no display and no global pyplot state are involved.
"""

from __future__ import annotations

import math
import os
import pathlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from toolanalogy_reasoner.discovery.stats import CausalTest, DiscoveryError, SuccessCurve

__all__ = ["plot_sensitivity"]

_CAUSAL_COLOUR = "#c0392b"
_OTHER_COLOUR = "#5d6d7e"


def _display(unit: str, values: np.ndarray) -> tuple[np.ndarray, str]:
    """Values in readable units and the axis label's unit."""
    if unit == "rad":
        return np.degrees(values), "deg"
    if unit == "m" and np.nanmax(np.abs(values)) < 1.0:
        return values * 100.0, "cm"
    if unit == "m^2" and np.nanmax(np.abs(values)) < 1.0:
        return values * 1e4, "cm²"
    return values, unit or "-"


def plot_sensitivity(
    curves: Sequence[SuccessCurve] | Mapping[str, SuccessCurve],
    path: str | os.PathLike[str],
    *,
    tests: Mapping[str, CausalTest] | None = None,
    ranges: Mapping[str, Any] | None = None,
    threshold: float = 0.5,
    title: str | None = None,
    columns: int = 4,
) -> pathlib.Path:
    """Draw the sensitivity figure and save it as a PNG.

    Args:
        curves: The features' success-rate curves.
        path: Output file (``.png``).
        tests: ``{feature: CausalTest}``; causal features are highlighted.
        ranges: ``{feature: WorkingRange or None}`` to shade.
        threshold: Success threshold of the working ranges (drawn as a line).
        title: Figure title.
        columns: Panels per row.

    Returns:
        The path written.
    """
    items = list(curves.values()) if isinstance(curves, Mapping) else list(curves)
    if not items:
        raise DiscoveryError("nothing to plot: no success-rate curves given")
    tests = dict(tests or {})
    ranges = dict(ranges or {})
    cols = max(1, min(int(columns), len(items)))
    rows = math.ceil(len(items) / cols)
    fig = Figure(figsize=(3.6 * cols, 2.9 * rows), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.flat[len(items):]:
        ax.set_visible(False)
    for ax, curve in zip(axes.flat, items, strict=False):
        test = tests.get(curve.feature)
        causal = bool(test is not None and test.causal)
        colour = _CAUSAL_COLOUR if causal else _OTHER_COLOUR
        order = np.argsort(curve.values)
        x, unit = _display(curve.unit, curve.values[order])
        rates = curve.rates[order]
        err = np.nan_to_num(curve.stderr[order])
        ax.errorbar(x, rates, yerr=err, fmt="o-", color=colour, ms=4, lw=1.4, capsize=2.5,
                    label="edits")
        (src_x,), _ = _display(curve.unit, np.array([curve.source_value]))
        if curve.source_outcomes is not None and np.any(~np.isnan(curve.source_outcomes)):
            ax.plot([src_x], [curve.source_rate], marker="*", ms=11, color="#1f618d",
                    ls="none", label="source")
        ax.axvline(src_x, color="#1f618d", ls="--", lw=1.0)
        ax.axhline(threshold, color="0.5", ls=":", lw=0.9)
        wr = ranges.get(curve.feature)
        if wr is not None and causal:
            (lo, hi), _ = _display(curve.unit, np.array([wr.lo, wr.hi]))
            ax.axvspan(lo, hi, color=colour, alpha=0.12, lw=0)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(f"{curve.feature} [{unit}]", fontsize=8)
        ax.set_ylabel("success rate", fontsize=8)
        ax.tick_params(labelsize=7)
        if test is not None:
            verdict = "causal" if causal else "not causal"
            ax.set_title(f"{curve.feature}: {verdict}\neffect {test.effect:.2f}, "
                         f"p = {test.p_value:.3g}", fontsize=8, color=colour)
        else:
            ax.set_title(curve.feature, fontsize=8)
        if causal:
            ax.set_facecolor("#fdf2f0")
            for spine in ax.spines.values():
                spine.set_edgecolor(colour)
                spine.set_linewidth(1.6)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = pathlib.Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out
