"""The benchmark's plots: feature sensitivity, the ablation curves and time per object.

Drawn with matplotlib's Agg canvas, without pyplot, so no global state or display is touched.
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter

from toolanalogy_reasoner.benchmark.report import method_rows
from toolanalogy_reasoner.benchmark.rows import STATUS_OK

__all__ = ["plot_ablation", "plot_learning_curve", "plot_sensitivity_bars", "plot_timing"]


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _task_panels(details: Mapping[str, Any], key: str, width: float, height: float
                 ) -> tuple[Figure, list[tuple[Axes, str]]] | None:
    """A figure with one panel per task that has ``details["tasks"][task][key]``: the figure
    and its ``(axes, task)`` pairs, or None when no task has it. Panels are ``width`` [in]
    wide (the figure at least 5 in) and ``height`` [in] tall."""
    tasks = [t for t, info in details["tasks"].items() if info.get(key)]
    if not tasks:
        return None
    fig = _figure(max(width * len(tasks), 5.0), height)
    axes = fig.subplots(1, len(tasks), squeeze=False)[0]
    return fig, list(zip(axes, tasks, strict=True))


_CAUSAL = "#2e6fba"  # the paper's figure: causal blue,
_NON_CAUSAL = "#e3b23c"  # non-causal yellow


def plot_sensitivity_bars(details: Mapping[str, Any], path: pathlib.Path) -> pathlib.Path | None:
    """Per task, each feature's effect on the success rate with its spread over seeds."""
    made = _task_panels(details, "sensitivity", 4.2, 3.8)
    if made is None:
        return None
    fig, panels = made
    for ax, task in panels:
        rows = details["tasks"][task]["sensitivity"]
        x = np.arange(len(rows))
        eff = [r["effect"] or 0.0 for r in rows]
        err = [r["effect_std"] or 0.0 for r in rows]
        colours = [_CAUSAL if r["causal"] else _NON_CAUSAL for r in rows]
        ax.bar(x, eff, yerr=err, color=colours, capsize=3, edgecolor="0.3", lw=0.6)
        floors = [r["noise_floor"] for r in rows]
        if any(f is not None for f in floors):
            ax.scatter(x, [f if f is not None else np.nan for f in floors], marker="_",
                       s=260, color="0.15", zorder=3, label="seed-noise floor")
        ax.set_xticks(x)
        ax.set_xticklabels([r["feature"] for r in rows], rotation=40, ha="right", fontsize=7)
        ax.set_ylim(0, 1.1)
        ax.set_ylabel("largest change of success rate", fontsize=8)
        ax.set_title(f"{task} ({rows[0]['n_seeds']} seeds)", fontsize=9)
        ax.tick_params(axis="y", labelsize=7)
    first = panels[0][0]
    first.legend(handles=[Patch(color=_CAUSAL, label="causal"),
                          Patch(color=_NON_CAUSAL, label="not causal"),
                          *first.get_legend_handles_labels()[0]], fontsize=7, loc="upper right")
    fig.suptitle("Feature sensitivity: one feature edited at a time\n(error bars: bootstrap "
                 "over seeds)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


def plot_ablation(details: Mapping[str, Any], path: pathlib.Path) -> pathlib.Path | None:
    """Per task, accuracy on generated objects against the causal features checked."""
    made = _task_panels(details, "ablation", 4.4, 4.2)
    if made is None:
        return None
    fig, panels = made
    for ax, task in panels:
        ab = details["tasks"][task]["ablation"]
        curve = ab["accuracy_by_k"]
        meas = {e["k"]: e for e in ab.get("accuracy_by_k_measured") or []}
        x = np.arange(len(curve))
        width = 0.4 if meas else 0.8
        acc = [c["accuracy"] if c["accuracy"] is not None else 0.0 for c in curve]
        err = [c["stderr"] or 0.0 for c in curve]
        colours = [_NON_CAUSAL if c["k"] == 0 else _CAUSAL for c in curve]
        ax.bar(x - (width / 2 if meas else 0.0), acc, width, yerr=err, color=colours,
               capsize=3, edgecolor="0.3", lw=0.6,
               label=f"Ours, inferred ({ab['n_classified']} observed)")
        if meas:
            m_acc = [(meas.get(c["k"]) or {}).get("accuracy") or 0.0 for c in curve]
            m_err = [(meas.get(c["k"]) or {}).get("stderr") or 0.0 for c in curve]
            ax.bar(x + width / 2, m_acc, width, yerr=m_err, color="white", hatch="///",
                   capsize=3, edgecolor=_CAUSAL, lw=0.8,
                   label=f"measured values ({ab['n_objects']})")
        if ab.get("ceiling") is not None:
            ax.axhline(ab["ceiling"], color="0.2", ls="--", lw=1.2,
                       label=f"ceiling (seed noise) {100 * ab['ceiling']:.0f} %")
        if ab.get("seed_agreement") is not None:
            ax.axhline(ab["seed_agreement"], color="0.45", ls=":", lw=1.2,
                       label=f"paper's line: 1 - seed disagreement "
                       f"{100 * ab['seed_agreement']:.0f} %")
        ax.set_xticks(x)
        ax.set_xticklabels(["no causal" if c["k"] == 0 else
                            f"{c['k']}: +{c['features'][-1]}" for c in curve],
                           rotation=35, ha="right", fontsize=7)
        ax.set_ylim(0, 1.38)  # the legend sits above the bars
        ax.set_yticks(np.linspace(0.0, 1.0, 6))
        ax.set_ylabel("classification accuracy", fontsize=8)
        ax.set_title(f"{task}: {ab['n_objects']} generated objects, "
                     f"{len(ab['seeds'])} seeds", fontsize=9)
        ax.legend(fontsize=6, loc="upper center", ncol=2, frameon=False)
        ax.tick_params(axis="y", labelsize=7)
    fig.suptitle("Accuracy (per rollout) on generated objects against the causal features "
                 "checked\n(most influential first; solid: Ours from pixels, hatched: measured "
                 "values; dashed: best possible under seed noise)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


def plot_learning_curve(details: Mapping[str, Any], path: pathlib.Path) -> pathlib.Path | None:
    """Per task, the success model's accuracy on the generated objects (measured values)
    against the training rollouts it had, with the working-range rule and the ceiling."""
    tasks = {t: info["ablation"] for t, info in details["tasks"].items()
             if (info.get("ablation") or {}).get("learning_curve")}
    if not tasks:
        return None
    fig = _figure(max(3.6 * len(tasks), 5.0), 3.6)
    axes = fig.subplots(1, len(tasks), squeeze=False)[0]
    for ax, (task, ab) in zip(axes, tasks.items(), strict=True):
        curve = ab["learning_curve"]
        n = [c["rollouts"] for c in curve]
        acc = np.array([c["accuracy"] for c in curve], dtype=float)
        err = np.array([c["stderr"] or 0.0 for c in curve], dtype=float)
        ax.plot(n, acc, "o-", color=_CAUSAL, lw=1.4, ms=3.5, label="success model")
        ax.fill_between(n, acc - err, acc + err, color=_CAUSAL, alpha=0.15, lw=0)
        ranges = (ab.get("rules") or {}).get("working-range") or {}
        if ranges.get("accuracy") is not None:
            ax.axhline(ranges["accuracy"], color=_NON_CAUSAL, lw=1.4,
                       label=f"working ranges {100 * ranges['accuracy']:.1f} %")
        if ab.get("ceiling") is not None:
            ax.axhline(ab["ceiling"], color="0.2", ls="--", lw=1.2,
                       label=f"ceiling {100 * ab['ceiling']:.1f} %")
        ends = [c["rollouts"] for c in curve if c.get("space_design_end")]
        if ends:
            ax.axvline(ends[0], color="0.5", ls=":", lw=1.0,
                       label="end of the space-filling design")
        ax.set_xlabel("training rollouts (discovery, space-filling design, active samples)",
                      fontsize=7)
        ax.set_ylabel("accuracy per rollout (measured values)", fontsize=7)
        ax.set_title(f"{task}: {ab['n_objects']} generated objects", fontsize=9)
        ax.set_ylim(0.4, 1.02)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="lower right", frameon=False)
    fig.suptitle("Success model accuracy against the rollouts it was trained on\n(first point: "
                 "discovery's one-at-a-time edits only; band: standard error over objects)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


def plot_timing(results: Mapping[str, Any], path: pathlib.Path) -> pathlib.Path | None:
    """Classification time per object for each method that ran, per task (log scale)."""
    keys = list(dict.fromkeys(k for rows in results.values()
                              for k, r in method_rows(rows).items() if r["status"] == STATUS_OK))
    if not keys:
        return None
    tasks = list(results)
    fig = _figure(3.0 + 0.45 * len(keys) * len(tasks), 3.6)
    ax = fig.subplots()
    width = 0.8 / max(len(keys), 1)
    palette = ["#2e6fba", "#c0392b", "#27ae60", "#8e44ad", "#e67e22", "#16a085", "#7f8c8d",
               "#34495e"]
    for j, key in enumerate(keys):
        vals, errs = [], []
        for task in tasks:
            row = results[task].get(key)
            ok = row is not None and row["status"] == STATUS_OK and \
                row.get("seconds_per_object") is not None
            vals.append(row["seconds_per_object"] if ok else np.nan)
            errs.append(row.get("seconds_per_object_std") or 0.0 if ok else 0.0)
        x = np.arange(len(tasks)) + (j - (len(keys) - 1) / 2) * width
        ax.bar(x, vals, width, yerr=errs, capsize=2, label=key, color=palette[j % len(palette)])
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.set_xticks(np.arange(len(tasks)))
    ax.set_xticklabels(tasks)
    ax.set_ylabel("seconds per object (wall)", fontsize=8)
    ax.set_title("Classification time per object", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path
