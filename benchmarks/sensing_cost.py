"""What realistic sensing costs: fitted feature values and weighed masses, realistic vs ideal.

Each task's source tool is edited at random (every slider of the task's causal geometric
features and mass uniform on [-1, 1], the editor's whole range; seed ``--seed``), and every
edit is observed, fitted and weighed twice by the Selector at the same scene seed: with ideal
sensing (exact depth, the simulator's mask, the privileged weighing) and with realistic sensing
(:mod:`toolanalogy_reasoner.perception.sensors`). The edits are the source tools'
counterfactuals, not library or benchmark objects, and no parameter of the sensor models or of
the segmentation was changed after looking at these figures.

Errors are in sweep steps (0.2 of the slider's half-range on the value's side of the source,
as tests/test_pipeline.py counts them); mass errors are relative to the true mass, for full
readings only (lower bounds are counted apart).

Outputs (``--out``, default ``docs/sensing``): ``sensing_cost.json`` (every object) and
``sensing_cost.png`` (error distributions per feature, ideal beside realistic); the summary
table is printed. Finished objects are appended to ``objects.jsonl`` as they finish, so a
killed run resumes where it stopped.

Examples:
    python benchmarks/sensing_cost.py                             # 30 / 20 / 20 objects
    python benchmarks/sensing_cost.py --tasks pull --n 5 --out /tmp/sense
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from toolanalogy_envs import make_tool
from toolanalogy_envs.errors import ToolError
from toolanalogy_reasoner.discovery import CausalModel, FeatureRecord
from toolanalogy_reasoner.editing import edit, features_for
from toolanalogy_reasoner.jsonable import jsonable
from toolanalogy_reasoner.perception import IDEAL, REALISTIC, SimulatedScene
from toolanalogy_reasoner.pipeline import Selector
from toolanalogy_reasoner.tasks import lookup_task

# The causal geometric features of docs/results_run/models (found on the source tools' edits).
FEATURES = {
    "pull": ("shaft_length", "blade_shaft_angle", "blade_length", "shaft_diameter"),
    "scoop": ("head_bowl_curvature", "head_length", "handle_to_head_angle", "handle_length",
              "handle_cross_section_thickness"),
    "reach": ("overall_height", "footprint_width", "footprint_depth", "top_surface_area"),
}
COUNTS = {"pull": 30, "scoop": 20, "reach": 20}


def _model(task: str) -> tuple[CausalModel, dict]:
    """A model whose causal features are the task's, each 'working' over the editor's range
    (nothing is rejected: only the fitted values and the mass are compared)."""
    source = make_tool(lookup_task(task).source_tool)
    table = features_for(source)
    records = []
    for name in (*FEATURES[task], "mass"):
        f = table[name]
        records.append(FeatureRecord(name, f.kind, f.unit, True, 1.0, 0.0, (f.lo, f.hi),
                                     {"low": {"value": f.lo, "slider": -1.0},
                                      "high": {"value": f.hi, "slider": 1.0}}))
    return CausalModel(task, source.name, "offline", tuple(records)), table


def _draws(task: str, table: dict, n: int, rng: np.random.Generator):
    """``n`` edits of the source tool the editor accepts, with their sliders."""
    source = make_tool(lookup_task(task).source_tool)
    out = []
    while len(out) < n:
        sliders = {k: float(rng.uniform(-1.0, 1.0)) for k in (*FEATURES[task], "mass")}
        try:
            out.append((edit(source, {table[k]: v for k, v in sliders.items()}), sliders))
        except ToolError:
            continue
    return out


def _step(feature, value: float) -> float:
    half = feature.hi - feature.source if value >= feature.source else feature.source - feature.lo
    return 0.2 * half


def _assess(selector: Selector, tool, sensing, seed: int) -> dict:
    t0 = time.perf_counter()
    with SimulatedScene(tool, selector.task, sensing=sensing) as scene:
        r = selector.assess(scene, seed=seed)
    return jsonable({"inferred": {k: float(v) for k, v in r.inferred.items()},
                     "mass": r.mass, "seconds": time.perf_counter() - t0})


def run_task(task: str, n: int, seed: int, out: Path, progress: bool) -> list[dict]:
    model, table = _model(task)
    selector = Selector(model, task=task, vlm=None)
    done_path = out / f"objects_{task}.jsonl"
    done = [json.loads(line) for line in done_path.read_text().splitlines()] \
        if done_path.exists() else []
    draws = _draws(task, table, n, np.random.default_rng([seed, sum(map(ord, task))]))
    for i, (tool, sliders) in enumerate(tqdm(draws, desc=f"sensing {task}", unit="object",
                                             disable=not progress)):
        if i < len(done):
            continue
        truth = {k: float(table[k].measure(tool)) for k in FEATURES[task]}
        row = {"task": task, "index": i, "sliders": sliders, "truth": truth,
               "true_mass": float(tool.mass),
               "ideal": _assess(selector, tool, IDEAL, i),
               "realistic": _assess(selector, tool, REALISTIC, i)}
        with done_path.open("a") as fh:
            fh.write(json.dumps(jsonable(row)) + "\n")
        done.append(row)
    return done


def summarise(rows: list[dict]) -> dict:
    """Per task and feature: median / 90th percentile / max error in sweep steps (ideal,
    realistic, and the shift between them); the mass's relative error and bound counts."""
    out: dict = {}
    for task in dict.fromkeys(r["task"] for r in rows):
        mine = [r for r in rows if r["task"] == task]
        table = features_for(make_tool(lookup_task(task).source_tool))
        feats = {}
        for name in FEATURES[task]:
            errs = {mode: [abs(r[mode]["inferred"][name] - r["truth"][name])
                           / _step(table[name], r["truth"][name]) for r in mine]
                    for mode in ("ideal", "realistic")}
            shift = [abs(r["realistic"]["inferred"][name] - r["ideal"]["inferred"][name])
                     / _step(table[name], r["truth"][name]) for r in mine]
            feats[name] = {**{mode: _quantiles(v) for mode, v in errs.items()},
                           "shift": _quantiles(shift),
                           "off_by_more_than_a_step": {m: int(np.sum(np.asarray(v) > 1.0))
                                                       for m, v in errs.items()}}
        mass = {}
        for mode in ("ideal", "realistic"):
            full = [abs(r[mode]["mass"]["kg"] - r["true_mass"]) / r["true_mass"] for r in mine
                    if not r[mode]["mass"]["lower_bound"]]
            bounds = [r for r in mine if r[mode]["mass"]["lower_bound"]]
            mass[mode] = {"full_readings": len(full), "relative_error": _quantiles(full),
                          "lower_bounds": len(bounds),
                          "bounds_above_truth": sum(r[mode]["mass"]["kg"] > r["true_mass"]
                                                    for r in bounds)}
        both = [r for r in mine if not r["ideal"]["mass"]["lower_bound"]
                and not r["realistic"]["mass"]["lower_bound"]]
        mass["shift_kg"] = _quantiles([abs(r["realistic"]["mass"]["kg"]
                                           - r["ideal"]["mass"]["kg"]) for r in both])
        seconds = {m: float(np.mean([r[m]["seconds"] for r in mine]))
                   for m in ("ideal", "realistic")}
        out[task] = {"n": len(mine), "features": feats, "mass": mass, "seconds": seconds}
    return out


def _quantiles(values) -> dict:
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return {"median": None, "p90": None, "max": None}
    return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90)),
            "max": float(v.max())}


def _fmt(q: dict, digits: int = 2) -> str:
    if q["median"] is None:
        return "-"
    return f"{q['median']:.{digits}f} / {q['p90']:.{digits}f} / {q['max']:.{digits}f}"


def table(summary: dict) -> str:
    """The Markdown table of :func:`summarise`."""
    lines = ["| task | feature | ideal error | realistic error | shift | > 1 step (ideal, "
             "realistic) |", "|---|---|---|---|---|---|"]
    for task, s in summary.items():
        for name, f in s["features"].items():
            off = f["off_by_more_than_a_step"]
            lines.append(f"| {task} | {name} | {_fmt(f['ideal'])} | {_fmt(f['realistic'])} | "
                         f"{_fmt(f['shift'])} | {off['ideal']}, {off['realistic']} |")
        m = s["mass"]
        lines.append(f"| {task} | mass (relative) | {_fmt(m['ideal']['relative_error'], 3)} "
                     f"({m['ideal']['full_readings']} full) | "
                     f"{_fmt(m['realistic']['relative_error'], 3)} "
                     f"({m['realistic']['full_readings']} full) | "
                     f"{_fmt(m['shift_kg'], 3)} kg | bounds {m['ideal']['lower_bounds']}, "
                     f"{m['realistic']['lower_bounds']} |")
    return "\n".join(lines)


def plot(rows: list[dict], summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(summary)
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 4), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        mine = [r for r in rows if r["task"] == task]
        tbl = features_for(make_tool(lookup_task(task).source_tool))
        data, labels = [], []
        for name in FEATURES[task]:
            for mode in ("ideal", "realistic"):
                data.append([abs(r[mode]["inferred"][name] - r["truth"][name])
                             / _step(tbl[name], r["truth"][name]) for r in mine])
                labels.append(f"{name}\n{mode}")
        box = ax.boxplot(data, patch_artist=True, showfliers=True)
        for k, patch in enumerate(box["boxes"]):
            patch.set_facecolor("#9ecae1" if k % 2 == 0 else "#fdae6b")
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=70, fontsize=7)
        ax.axhline(1.0, color="grey", lw=0.8, ls="--")
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_ylim(bottom=0.0)
        ax.set_ylabel("|fitted - true| [sweep steps]")
        ax.set_title(f"{task}: {len(mine)} edits (blue ideal, orange realistic)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", default="pull,scoop,reach")
    parser.add_argument("--n", type=int, default=None, help="edits per task (default 30/20/20)")
    parser.add_argument("--seed", type=int, default=20260512, help="seed of the slider draws")
    parser.add_argument("--out", default="docs/sensing", help="output folder")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    rows = []
    for task in [t.strip() for t in args.tasks.split(",") if t.strip()]:
        rows += run_task(task, args.n or COUNTS[task], args.seed, out, not args.no_progress)
    summary = summarise(rows)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    meta = {"date": dt.date.today().isoformat(), "commit": commit,
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
            "load_average": os.getloadavg(), "seconds": time.perf_counter() - started,
            "seed": args.seed}
    (out / "sensing_cost.json").write_text(json.dumps(
        jsonable({"meta": meta, "summary": summary, "objects": rows}), indent=1))
    plot(rows, summary, out / "sensing_cost.png")
    print(table(summary))
    print(f"\n{meta}")


if __name__ == "__main__":
    main()
