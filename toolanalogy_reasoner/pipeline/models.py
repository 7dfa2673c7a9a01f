"""Model files: loading one for a task, where its plot goes, and a one-screen summary."""

from __future__ import annotations

import pathlib

from toolanalogy_reasoner.classify.decision import format_range, format_value
from toolanalogy_reasoner.discovery import CausalModel, ModelTaskMismatchError, read_model
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["load_model", "model_summary", "plot_path_for"]


def load_model(model: CausalModel | str | pathlib.Path, *,
               task: str | None = None) -> CausalModel:
    """Load a causal model file (or pass a loaded model through) and check its task.

    Args:
        model: A path to a ``model.json`` written by :func:`train`, or a loaded
            :class:`~toolanalogy_reasoner.discovery.CausalModel`.
        task: The task the caller wants (``"pull"``, an env id, ...); None skips the check.

    Returns:
        The :class:`~toolanalogy_reasoner.discovery.CausalModel`.

    Raises:
        ModelFileError: The file is missing, not JSON or malformed (names the field).
        ModelTaskMismatchError: The model was trained for another task.
    """
    wanted = None if task is None else lookup_task(task).name
    if not isinstance(model, CausalModel):
        return read_model(model, task=wanted)
    if wanted is not None and model.task != wanted:
        raise ModelTaskMismatchError(
            f"the causal model was trained for task {model.task!r} (source tool "
            f"{model.source_tool!r}), not {wanted!r}; train one with `toolanalogy train --task "
            f"{wanted} --out model_{wanted}.json` or select with --task {model.task}")
    return model


def plot_path_for(model_path: str | pathlib.Path) -> pathlib.Path:
    """Where :func:`train` puts the sensitivity plot of a model file: ``<stem>_sensitivity.png``."""
    path = pathlib.Path(model_path)
    return path.with_name(f"{path.stem}_sensitivity.png")


def model_summary(model: CausalModel) -> str:
    """A fixed-width table of a causal model: per feature, causal, effect, p, working range."""
    header = ("feature", "kind", "causal", "effect", "p-value", "working range", "source")
    rows = [header]
    for f in model.features:
        src = f.extra.get("source_value")
        wr = "-"
        if f.working_range is not None:
            wr = format_range(*f.working_range, f.unit)
            opened = f.extra.get("range_open") or [False, False]
            if all(opened):
                wr += " (whole edit range)"
            elif opened[0]:
                wr += " (to the lowest edit)"
            elif opened[1]:
                wr += " (to the highest edit)"
        rows.append((f.name, f.kind, "yes" if f.causal else "no",
                     "-" if f.effect is None else f"{f.effect:.2f}",
                     "-" if f.p_value is None else f"{f.p_value:.2g}", wr,
                     "-" if src is None else format_value(float(src), f.unit)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    n_causal = sum(f.causal for f in model.features)
    head = (f"{model.task}: {n_causal} of {len(model.features)} features causal (source tool "
            f"{model.source_tool}, suggester {model.suggester})")
    meta = model.meta
    tail = []
    cf = meta.get("counterfactuals") or {}
    if cf:
        tail.append(f"counterfactuals: {cf.get('n_tools')} tools ({cf.get('n_sweep_tools')} "
                    f"one-at-a-time, {cf.get('n_refine_tools')} boundary refinements, "
                    f"{cf.get('n_joint_tools')} joint); uneditable features "
                    f"{cf.get('n_uneditable')}/{cf.get('n_suggested')} "
                    f"({(cf.get('uneditable_rate') or 0):.0%})")
    joint = meta.get("joint_grid") or {}
    rule = joint.get("rule") or {}
    if rule.get("n_settings"):
        tail.append(f"joint grid: the working-range rule predicts {rule['agree']}/"
                    f"{rule['n_settings']} settings ({rule['false_accepts']} false accepts, "
                    f"{rule['false_rejects']} false rejects)")
    procedure = (meta.get("procedure") or {}).get("name")
    if procedure == "sequential":
        seeds = meta["procedure"].get("seeds_per_edit") or {}
        tail.append(f"sequential discovery: {seeds.get('edits')} edits, {seeds.get('total')} "
                    f"edit rollouts in {meta['procedure'].get('rounds')} rounds on one pool")
    decision = meta.get("decision") or {}
    if decision:
        tail.append(f"decision rule: {decision.get('default')} ({decision.get('why')})")
    return "\n".join([head, *lines, *tail])
