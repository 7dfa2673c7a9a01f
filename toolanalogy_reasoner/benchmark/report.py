"""``results.md``: Table 1 with the paper's numbers beside ours, what ran, the checks, the
ground truth, sensitivity and ablation tables, time per stage and the plots."""

from __future__ import annotations

import json
import pathlib
from collections.abc import Mapping
from typing import Any

from toolanalogy_reasoner.benchmark.rows import STATUS_OK
from toolanalogy_reasoner.ground_truth import OBJECT_SETS

__all__ = ["METHOD_COLUMNS", "METHOD_TITLES", "NON_METHOD_KEYS", "PAPER_TABLE", "cell", "checks",
           "column_title", "method_rows", "results_markdown"]

#: Keys of ``results.json[task]`` that are not methods' rows (issue 10's results format; the
#: merged file of :mod:`~toolanalogy_reasoner.benchmark.merge` adds ``ideal_sensing``).
NON_METHOD_KEYS = ("ablation", "held_out", "ideal_sensing")


def method_rows(rows: Mapping[str, Any]) -> dict[str, Any]:
    """A task's ``results.json`` entry without its non-method keys (:data:`NON_METHOD_KEYS`)."""
    return {k: v for k, v in rows.items() if k not in NON_METHOD_KEYS}

#: Table columns in the paper's order: (baseline name, our column title, the paper's title).
#: The title shown is the title of the method that actually ran (:func:`column_title`).
METHOD_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("ours", "Ours", "Ours"),
    ("vlm_rgb", "VLM (RGB)", "GPT-5.2"),
    ("vlm_tobj", "VLM (t-OBJ)", "GPT-5.2 (t-OBJ)"),
    ("dino", "DINO", "DINOv3"),
    ("magic", "MAGIC", "MAGIC"),
    ("cotdet", "CoTDet", "CoTDet"),
    ("gt_object", "GT-object", "GT Obj."),
)

#: Column titles of the methods a baseline may report under: a stand-in never takes the name
#: of the method it replaces. MAGIC's "(metric)" says the source and the candidate were
#: rendered at one metric scale (the paper's per-object photographs lose size).
METHOD_TITLES: dict[str, str] = {
    "dino": "DINO",
    "visual_stand_in": "visual similarity (DINO stand-in)",
    "magic": "MAGIC (metric)",
    "magic_fit": "MAGIC",
    "magic_stand_in": "MAGIC stand-in (metric)",
    "magic_stand_in_fit": "MAGIC stand-in",
}

#: The paper's Table 1 (real robot, 10 seeds) as fractions: (mean, std), std None where the
#: paper gives none (deterministic baselines); None for "N/A".
PAPER_TABLE: dict[str, dict[str, tuple[float, float | None] | None]] = {
    "pull": {"ours": (0.90, 0.20), "vlm_rgb": (0.20, 0.245), "vlm_tobj": (0.15, 0.23),
             "dino": (0.50, None), "magic": (0.50, None), "cotdet": (0.50, None),
             "gt_object": (1.00, None)},
    "scoop": {"ours": (0.40, 0.20), "vlm_rgb": (0.0, 0.0), "vlm_tobj": (0.0, 0.0),
              "dino": (0.0, None), "magic": (0.0, None), "cotdet": (0.0, None),
              "gt_object": (0.50, None)},
    "reach": {"ours": (0.667, 0.258), "vlm_rgb": (0.0, 0.0), "vlm_tobj": (0.0, 0.0),
              "dino": None, "magic": None, "cotdet": (0.667, None), "gt_object": (1.00, None)},
}

Results = Mapping[str, Mapping[str, Mapping[str, Any]]]  # {task: {method: row}}


def _pct(value: float | None) -> str:
    if value is None:
        return "-"
    text = f"{100 * value:.1f}"
    return text[:-2] if text.endswith(".0") else text


def cell(row: Mapping[str, Any] | None) -> str:
    """A row's table cell: ``"90 ± 20 %"``, ``"not run"`` or ``"-"``."""
    if row is None:
        return "-"
    if row["status"] != STATUS_OK:
        return "not run"
    return f"{_pct(row['top_n_accuracy'])} ± {_pct(row['std'])} %"


def _paper_cell(value: tuple[float, float | None] | None) -> str:
    if value is None:
        return "N/A"
    mean, std = value
    return f"{_pct(mean)} %" if std is None else f"{_pct(mean)} ± {_pct(std)} %"


def _row_for(rows: Mapping[str, Any], column: str) -> Mapping[str, Any] | None:
    for row in rows.values():
        if row.get("baseline") == column:
            return row
    return None


def results_markdown(results: Results, details: Mapping[str, Any],
                     plots: Mapping[str, pathlib.Path | None]) -> str:
    """``results.md``: Table 1 with the paper's numbers, labels, reasons, checks and plots."""
    lines = [*_table(results, details), *_what_ran(results), "", "## Checks", ""]
    lines += [f"- {task}: " + checks(method_rows(rows)) for task, rows in results.items()]
    lines += [*_ground_truth(results, details), *_sensitivity(results, details),
              *_ablation(results, details), *_stages(results, details)]
    for name, path in plots.items():
        if path is not None:
            lines.append(f"![{name}]({path.name})")
    lines += ["", "Settings: `" + json.dumps(details["config"], sort_keys=True) + "`", ""]
    return "\n".join(lines)


def column_title(baseline: str, results: Results) -> str:
    """The column title of a baseline: the title of the method(s) that ran under it.

    A baseline that ran as a stand-in on any task (``visual_stand_in``, ``magic_stand_in``)
    gets the stand-in's title; one that ran nowhere keeps its own.
    """
    default = next((t for c, t, _p in METHOD_COLUMNS if c == baseline), baseline)
    ran = list(dict.fromkeys(row.get("method", "") for rows in results.values()
                             for row in rows.values()
                             if row.get("baseline") == baseline and row["status"] == STATUS_OK))
    titles = list(dict.fromkeys(METHOD_TITLES.get(m, default) for m in ran if m))
    return " / ".join(titles) if titles else default


def _set_words(cfg: Mapping[str, Any]) -> str:
    """What the candidates were, in words (``"library objects"``, ``"held-out objects"``)."""
    return OBJECT_SETS[cfg.get("object_set", "library")][1]


def _table(results: Results, details: Mapping[str, Any]) -> list[str]:
    cfg = details["config"]
    lines = ["# ToolAnalogy Gym benchmark", ""]
    lines += [f"Top-n accuracy, mean ± std over {cfg['seeds']} placement seeds, where n is the "
              f"number of {_set_words(cfg)} the simulated ground truth labels suitable "
              f"(>= 50 % of {cfg['gt_seeds']} rollouts with the true object). Our rows are "
              "measured in simulation; the paper's rows are its Table 1 (real robot, real "
              "ground truth)." + (" **Quick run**: reduced counts, not comparable." if
                                  cfg.get("quick") else ""), ""]
    titles = {c: column_title(c, results) for c, _t, _p in METHOD_COLUMNS}
    header = ["task", "n", *titles.values()]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    for task, rows in results.items():
        info = details["tasks"][task]
        n_text = f"{info['n']}/{len(info['candidates'])}"
        cells = [cell(_row_for(rows, c)) for c, _t, _p in METHOD_COLUMNS]
        lines.append(f"| {task} (ours) | {n_text} | " + " | ".join(cells) + " |")
        paper = PAPER_TABLE.get(task, {})
        lines.append(f"| {task} (paper) | | " + " | ".join(
            _paper_cell(paper.get(c)) for c, _t, _p in METHOD_COLUMNS) + " |")
    lines += ["", "Paper column titles: " + ", ".join(f"{titles[c]} = {p}" for c, _t, p in
                                                       METHOD_COLUMNS if titles[c] != p) + ".",
              ""]
    return lines


def _what_ran(results: Results) -> list[str]:
    lines = ["## What ran", ""]
    for task, rows in results.items():
        for key, row in method_rows(rows).items():
            what = row["label"] or key
            if row["status"] == STATUS_OK:
                per_obj = row.get("seconds_per_object")
                timing = f"; {per_obj:.3g} s per object" if per_obj is not None else ""
                commit = f"; commit {row['commit']}" if row.get("commit") else ""
                lines.append(f"- **{task} / {key}**: {what}{timing}{commit}")
            else:
                lines.append(f"- **{task} / {key}**: not run: {row['reason']}")
    return lines


def checks(rows: Mapping[str, Mapping[str, Any]]) -> str:
    """Does Ours beat every non-privileged baseline that ran, and stay <= GT-object?"""
    ours = rows.get("ours")
    if ours is None or ours["status"] != STATUS_OK:
        return "Ours did not run"
    others = {k: r for k, r in rows.items() if k != "ours" and r["status"] == STATUS_OK}
    rivals = {k: r for k, r in others.items() if not r.get("privileged")}
    gt = next((r for r in others.values() if r.get("privileged")), None)
    parts = []
    beaten = [k for k, r in rivals.items() if ours["top_n_accuracy"] > r["top_n_accuracy"]]
    tied = [k for k, r in rivals.items() if ours["top_n_accuracy"] == r["top_n_accuracy"]]
    lost = [k for k, r in rivals.items() if ours["top_n_accuracy"] < r["top_n_accuracy"]]
    if rivals:
        parts.append(f"beats {', '.join(beaten) or 'none'}" + (f"; ties {', '.join(tied)}"
                                                               if tied else "")
                     + (f"; **below** {', '.join(lost)}" if lost else ""))
    if gt is not None:
        rel = "<=" if ours["top_n_accuracy"] <= gt["top_n_accuracy"] else "**above**"
        parts.append(f"Ours {_pct(ours['top_n_accuracy'])} % {rel} GT-object "
                     f"{_pct(gt['top_n_accuracy'])} %")
    return "; ".join(parts) or "no other method ran"


def _ground_truth(results: Results, details: Mapping[str, Any]) -> list[str]:
    lines = ["", "## Ground truth (simulated)", ""]
    for task in results:
        info = details["tasks"][task]
        gt = info["ground_truth"]
        lines.append(f"- **{task}**: suitable " + (", ".join(
            f"{n} ({100 * gt[n]['success_rate']:.0f} %)" for n in info["suitable"]) or "none")
            + "; unsuitable " + ", ".join(f"{n} ({100 * o['success_rate']:.0f} %)"
                                           for n, o in gt.items() if o["label"] != "suitable"))
    return lines


def _sensitivity(results: Results, details: Mapping[str, Any]) -> list[str]:
    lines = ["", "## Feature sensitivity", ""]
    lines += ["| task | feature | causal | effect ± std (bootstrap over seeds) | noise floor | "
              "working range |", "|---|---|---|---|---|---|"]
    for task in results:
        for s in details["tasks"][task].get("sensitivity", []):
            eff = "-" if s["effect"] is None else f"{s['effect'] + 0.0:.2f}"  # no "-0.00"
            std = "" if s["effect_std"] is None else f" ± {s['effect_std']:.2f}"
            floor = "-" if s["noise_floor"] is None else f"{s['noise_floor']:.2f}"
            wr = "-" if s["working_range"] is None else \
                f"[{s['working_range'][0]:.3g}, {s['working_range'][1]:.3g}] {s['unit']}"
            lines.append(f"| {task} | {s['feature']} | {'yes' if s['causal'] else 'no'} | "
                         f"{eff}{std} | {floor} | {wr} |")
    return lines


def _ablation(results: Results, details: Mapping[str, Any]) -> list[str]:
    lines = ["", "## Ablation: accuracy against the number of causal features checked", ""]
    for task in results:
        ab = details["tasks"][task].get("ablation")
        if ab:
            lines += _ablation_task(task, ab)
    return lines


def _ablation_task(task: str, ab: Mapping[str, Any]) -> list[str]:
    lines = [f"**{task}**: {ab['n_objects']} generated objects, "
             f"{len(ab['seeds'])} seeds each: {_pct(ab['suitable_share'])} % suitable "
             f"(>= 50 % of seeds), {_pct(ab.get('success_share'))} % of rollouts "
             f"succeed; ceiling {_pct(ab['ceiling'])} % (the seeds of "
             f"{_pct(ab.get('seed_disagreement'))} % of the objects disagree; the "
             f"paper's 1 - pairwise disagreement: {_pct(ab.get('seed_agreement'))} %). "
             f"Ours observed and classified the first {ab['n_classified']} of them "
             f"({_pct(ab.get('observed_success_share'))} % of rollouts succeed, "
             f"ceiling {_pct(ab.get('ceiling_observed'))} %)"
             + (f"; {ab['n_objects'] - ab['n_classified']} checked with measured "
                "values only" if ab['n_objects'] > ab['n_classified'] else "") + ".", ""]
    lines.append("Accuracy per rollout (each object scores the share of its seeds its "
                 "verdict agrees with), ± its standard error over objects.")
    lines.append("")
    lines.append(f"| k | features checked | Ours, inferred ({ab['n_classified']}) | "
                 f"measured, same {ab['n_classified']} | measured, all "
                 f"{ab['n_objects']} | objects with a checked feature unchecked |")
    lines.append("|---|---|---|---|---|---|")
    meas = {e["k"]: e for e in ab.get("accuracy_by_k_measured") or []}
    meas_obs = {e["k"]: e for e in ab.get("accuracy_by_k_measured_observed") or []}

    def acc(entry: Mapping[str, Any] | None) -> str:
        if entry is None or entry.get("accuracy") is None:
            return "-"
        return f"{_pct(entry['accuracy'])} ± {_pct(entry['stderr'])} %"

    for entry in ab["accuracy_by_k"]:
        k = entry["k"]
        lines.append(f"| {k} | {', '.join(entry['features']) or '(none)'} | {acc(entry)} | "
                     f"{acc(meas_obs.get(k))} | {acc(meas.get(k))} | "
                     f"{entry.get('n_unchecked', 0)} |")
    lines.append("")
    return lines


def _stages(results: Results, details: Mapping[str, Any]) -> list[str]:
    lines = ["## Time per stage [s]", ""]
    stages = sorted({k for t in results for k in details["tasks"][t]["stage_seconds"]})
    lines.append("| task | " + " | ".join(stages) + " |")
    lines.append("|" + "---|" * (len(stages) + 1))
    for task in results:
        st = details["tasks"][task]["stage_seconds"]
        lines.append(f"| {task} | " + " | ".join(
            f"{st[k]:.0f}" if k in st else "-" for k in stages) + " |")
    done = "Whole run" if details.get("complete", True) else \
        f"**Incomplete run** (stopped after {', '.join(results)})"
    lines += ["", f"{done}: {details['seconds']:.0f} s on {details['machine']['cpus']} CPUs.",
              ""]
    return lines
