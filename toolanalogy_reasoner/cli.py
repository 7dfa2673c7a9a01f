"""The ``toolanalogy`` command line.

Subcommands:
    rollout   run a task's skill with a tool on N seeds and print each outcome
    tools     list the built-in tools (source tools, variants, library objects)
    gt        ground truth by simulation: success rate and label of every library object
    train     discover a task's causal features and write model.json + sensitivity plot
    select    classify and rank a task's candidate objects with a model (--execute runs one)
    bench     every method's top-n accuracy on the tasks, the paper's Table 1 beside ours, plots

Run ``toolanalogy <subcommand> --help`` for the options of each.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from collections.abc import Callable, Sequence

__all__ = ["main"]

# The subcommands import the packages they use inside their functions: importing the envs loads
# MuJoCo and the robots, and ``toolanalogy --help`` (or a typo) should answer at once.

#: ``--set`` choices of ``gt`` and ``bench``: the keys of
#: :data:`toolanalogy_reasoner.ground_truth.OBJECT_SETS`, spelled here so the parser needs no
#: import (a test checks that the two agree).
OBJECT_SET_NAMES = ("library", "heldout", "validation")


def _cmd_rollout(args: argparse.Namespace) -> int:
    import toolanalogy_envs as te
    from toolanalogy_reasoner.tasks import lookup_task

    env_id = lookup_task(args.task).env_id
    tool = args.tool
    rows = []
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    video_dir = pathlib.Path(args.video) if args.video else None
    for seed in seeds:
        video = None
        if video_dir is not None:
            stem = pathlib.Path(str(tool or "source")).stem or "tool"
            video = video_dir / f"{args.task}_{stem}_seed{seed}{args.video_format}"
        result = te.rollout(env_id, tool, seed=seed, mass=args.mass, video=video,
                            camera=args.camera)
        rows.append(result.to_dict())
        if not args.json:
            verdict = (
                "success" if result.success else ("UNSTABLE" if result.unstable else "failure")
            )
            extra = ", ".join(
                f"{k}={_fmt(v)}"
                for k, v in sorted(result.metrics.items())
                if isinstance(v, int | float | bool) and not isinstance(v, str)
            )
            print(f"seed {seed:3d}: {verdict:8s} ({result.wall_time:.2f} s) {result.reason}",
                  flush=True)
            if args.verbose:
                print(f"          {extra}", flush=True)
            if result.video:
                print(f"          video: {result.video} (contact sheet: "
                      f"{pathlib.Path(result.video).with_suffix('.png')})", flush=True)
    rate = sum(r["success"] for r in rows) / max(len(rows), 1)
    if args.json:
        json.dump(
            {
                "task": args.task,
                "tool": rows[0]["tool"] if rows else tool,
                "success_rate": rate,
                "rollouts": rows,
            },
            sys.stdout,
            indent=2,
        )
        print()
    else:
        print(
            f"{env_id} with {rows[0]['tool'] if rows else tool}: success rate "
            f"{rate:.0%} ({sum(r['success'] for r in rows)}/{len(rows)} seeds)"
        )
    return 0


def _positive_int(text: str) -> int:
    """argparse type: an int >= 1, refused with a message that says so."""
    value = _non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _non_negative_int(text: str) -> int:
    """argparse type: an int >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {value}")
    return value


def _fmt(value: object) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def _cmd_tools(args: argparse.Namespace) -> int:
    from toolanalogy_envs.objects import tool_entries

    for entry in tool_entries(task=args.task, role=args.role):
        print(f"{entry.name:28s} {entry.role:8s} {','.join(entry.tasks):12s} {entry.description}")
    return 0


def _cmd_gt(args: argparse.Namespace) -> int:
    from toolanalogy_reasoner.ground_truth import DEFAULT_STORE, ground_truth, save_ground_truth
    from toolanalogy_reasoner.sweeps import executor_for

    out = pathlib.Path(args.out) if args.out else pathlib.Path(".")
    store = args.store or DEFAULT_STORE
    executor = executor_for(args.workers, executor=args.executor, ray_address=args.ray_address)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    with executor:
        gt = ground_truth(args.task, seeds=seeds, objects=args.objects or None, store=store,
                          executor=executor, progress=not args.no_progress, role=args.set)
    json_path, md_path = save_ground_truth(gt, out)
    print(f"{gt.env_id}: {len(gt.objects)} objects x {len(seeds)} seeds "
          f"({gt.n_run} rollouts run, {gt.n_skipped} from the store {store})")
    print(gt.to_text())
    print(gt.balance_message())
    print(f"wrote {json_path} and {md_path}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from toolanalogy_reasoner.pipeline import model_summary, train
    from toolanalogy_reasoner.sweeps import executor_for

    out = pathlib.Path(args.out)
    with executor_for(args.workers, executor=args.executor,
                      ray_address=args.ray_address) as executor:
        result = train(args.task, suggester=args.suggester, seeds=args.seeds, out=out,
                       store=args.store, executor=executor, n_values=args.values,
                       refine_steps=args.refine, joint_cap=args.joint_cap, seed=args.seed,
                       procedure=args.procedure, active_budget=args.active_budget,
                       space_budget=args.space_budget, learner=args.learner,
                       progress=not args.no_progress,
                       log=None if args.json else (lambda line: print(line, flush=True)))
    if args.json:
        json.dump(result.model.to_json(), sys.stdout, indent=2)
        print()
        return 0
    print(model_summary(result.model))
    t = result.timings
    print(f"{result.n_tools} counterfactual tools x {args.seeds} seeds: {result.n_run} rollouts "
          f"run, {result.n_skipped} from the store; {t['total']:.1f} s in all "
          f"(sweeps {t['sweep'] + t['refine'] + t['joint']:.1f} s, active sampling "
          f"{t.get('active', 0.0):.1f} s, success model {t.get('success_model', 0.0):.1f} s)")
    return 0


def _cmd_select(args: argparse.Namespace) -> int:
    from toolanalogy_reasoner.pipeline import DEFAULT_METHOD, execute, select

    log = None if args.json else (lambda line: print(f"  observed {line}", flush=True))
    selection = select(args.model, task=args.task, objects=args.objects or None,
                       seed=args.seed, method=args.method or DEFAULT_METHOD,
                       complete=args.complete,
                       vlm=None if args.no_vlm else "auto", ideal_sensing=args.ideal_sensing,
                       mass=args.mass, scale=args.scale, up=args.up, weigh=args.weigh,
                       log=log)
    if args.execute:
        selection = execute(selection, log=None if args.json else print)
    if args.json:
        rows = selection.to_json(full=args.full)
        if args.execute:
            json.dump({"candidates": rows, "executions": [e.to_json() for e in
                                                          selection.executions],
                       "chosen": selection.chosen}, sys.stdout, indent=2)
        else:
            json.dump(rows, sys.stdout, indent=2)
        print()
    else:
        print(selection.to_text())
    if args.execute and selection.chosen is None:
        return 1
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from toolanalogy_reasoner.bench import BenchConfig, quick_config, run_benchmark, write_report

    if args.report_only:
        print(f"wrote {write_report(args.out)} and the plots")
        return 0
    given = {k: getattr(args, k) for k in ("seeds", "gt_seeds", "train_seeds", "joint_cap",
                                            "space_budget", "active_budget",
                                            "generated_seeds", "generated_observed",
                                            "classifier")
             if getattr(args, k) is not None}
    if args.generated is not None:
        given.update(_parse_generated(args.generated))
    given.update(tasks=tuple(t.strip() for t in args.tasks.split(",") if t.strip()),
                 workers=args.workers, store=args.store, executor=args.executor,
                 ray_address=args.ray_address, ideal_sensing=args.ideal_sensing,
                 object_set=args.set, reuse_assessments=not args.recompute_assessments)
    if args.methods:
        given["methods"] = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    config = quick_config(**given) if args.quick else BenchConfig(**given)
    results = run_benchmark(config, args.out, progress=not args.no_progress,
                            log=lambda line: print(line, flush=True))
    from toolanalogy_reasoner.benchmark.report import method_rows

    for task, rows in results.items():
        cells = []
        for key, row in method_rows(rows).items():  # the ablation entry is not a method
            value = ("not run" if row["status"] != "ok" else
                     f"{100 * row['top_n_accuracy']:.0f} ± {100 * row['std']:.0f} %")
            cells.append(f"{key} {value}")
        print(f"{task}: {', '.join(cells)}")
    return 0


def _parse_generated(text: str) -> dict[str, object]:
    """``--generated``: ``N`` for every task, or ``task=N,...`` (with an optional bare ``N``
    for the tasks not named)."""
    from toolanalogy_reasoner.bench import BenchError

    out: dict[str, object] = {}
    per_task: dict[str, int] = {}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        task, sep, count = item.partition("=")
        try:
            value = int(count if sep else task)
        except ValueError:
            raise BenchError(
                f"--generated {text!r}: expected N or task=N,... (e.g. 1000 or "
                f"pull=1000,scoop=200,reach=1000)") from None
        if sep:
            per_task[task.strip()] = value
        else:
            out["generated"] = value
    if per_task:
        out["generated_by_task"] = per_task
    return out


def _add_sweep_options(p: argparse.ArgumentParser) -> None:
    """The options every simulating command shares: workers, the result store, progress."""
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: all CPUs; 0 runs in this process); with "
                   "--executor ray, Ray actors (default: one per cluster CPU)")
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="where rollouts run: local processes (default) or a Ray cluster "
                   "(needs pip install toolanalogy[distributed]; the store stays on this "
                   "machine, the workers need only the package and the robots)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="with --executor ray: the cluster to join ('auto' for the one `ray "
                   "start` runs here, ray://HOST:10001 for a remote head; default: start a "
                   "local Ray)")
    p.add_argument("--store", default=None, metavar="PATH",
                   help="result store (default ~/.cache/toolanalogy/sweeps.sqlite, shared by "
                   "`gt`, `train` and `bench`, so each reuses the others' rollouts)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")


_TASK_HELP = "task name (pull, scoop, reach) or env id"


def _subcommand(sub: argparse._SubParsersAction, name: str,
                func: Callable[[argparse.Namespace], int], *, help: str,
                description: str) -> argparse.ArgumentParser:
    """A subcommand's parser, run by ``func``."""
    p = sub.add_parser(name, help=help, description=description)
    p.set_defaults(func=func)
    return p


def _add_rollout(sub: argparse._SubParsersAction) -> None:
    """`toolanalogy rollout`: its options."""
    p = _subcommand(
        sub, "rollout", _cmd_rollout,
        help="run a task's skill with a tool on several seeds",
        description="Run the task's keypoint skill with one tool on N seeds and "
        "print each seed's outcome (from the physics) and the success rate.",
    )
    p.add_argument("task", help="task name (pull, scoop, reach) or env id (ToolPull-v0, ...)")
    p.add_argument(
        "--tool",
        default=None,
        help="tool name (see `toolanalogy tools`) or tool JSON / mesh path; "
        "default: the task's source tool",
    )
    p.add_argument("--seeds", type=_positive_int, default=10,
                   help="number of seeds, at least 1 (default 10)")
    p.add_argument("--first-seed", type=_non_negative_int, default=0,
                   help="first seed (default 0)")
    p.add_argument("--mass", type=float, default=None, help="override the tool mass [kg]")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--verbose", action="store_true",
                   help="also print every numeric metric of each rollout")
    p.add_argument("--video", metavar="DIR", default=None,
                   help="write a video of each seed's rollout to DIR "
                        "(<task>_<tool>_seed<N>.gif) and a contact sheet PNG beside it")
    p.add_argument("--video-format", choices=(".gif", ".mp4"), default=".gif",
                   help="video format (default .gif; .mp4 needs the 'video' extra)")
    p.add_argument("--camera", default=None,
                   help="camera to record (default: the task's overview camera)")


def _add_tools(sub: argparse._SubParsersAction) -> None:
    """`toolanalogy tools`: its options."""
    p = _subcommand(
        sub, "tools", _cmd_tools,
        help="list built-in tools",
        description="List the registered tools with their role and tasks.",
    )
    p.add_argument("--task", default=None, help="only tools for this task")
    p.add_argument(
        "--role",
        default=None,
        choices=["source", "variant", "library", "zoo", "heldout", "validation"],
        help="only tools of this role",
    )


def _add_gt(sub: argparse._SubParsersAction) -> None:
    """`toolanalogy gt`: its options."""
    p = _subcommand(
        sub, "gt", _cmd_gt,
        help="ground truth by simulation for a task's library (or held-out) objects",
        description="Run every library object of a task (true mesh, mass and keypoints) "
        "through the task's skill on N seeds with the resumable sweep runner, print each "
        "object's success rate and label (suitable at >= 50%), and save "
        "DIR/gt_<task>.json and DIR/gt_<task>.md (with --set heldout: the held-out set's "
        "objects, saved as DIR/heldout_<task>.json and .md; --set validation likewise). "
        "Finished rollouts are kept in a SQLite store, so an interrupted run resumes and a "
        "rerun only runs what is missing.",
    )
    p.add_argument("--task", required=True, help=_TASK_HELP)
    p.add_argument("--seeds", type=int, default=10, help="number of seeds (default 10)")
    p.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder for gt_<task>.json / .md (default: the current folder)")
    p.add_argument("--objects", nargs="+", default=None, metavar="NAME",
                   help="only these objects of the set (default: all of the task)")
    p.add_argument("--set", default="library", choices=OBJECT_SET_NAMES,
                   help="which objects: the library (default), the held-out set generated "
                   "by toolanalogy_envs.objects.heldout, or that grammar's validation split")
    _add_sweep_options(p)


def _add_train(sub: argparse._SubParsersAction) -> None:
    """`toolanalogy train`: its options."""
    p = _subcommand(
        sub, "train", _cmd_train,
        help="discover a task's causal features and write a causal model file",
        description="Suggest features of the task's source tool, edit it along each, test "
        "which features are causal (seed-stratified permutation test, Holm-corrected) and "
        "find their working ranges, then spend a rollout budget on joint edits near the "
        "boundary and fit the success model, and write the model (JSON) and the sensitivity "
        "plot (<stem>_sensitivity.png) next to it. The default 'sequential' procedure bisects "
        "each end of a working range and stops an edit's seeds once a sequential test "
        "(SPRT) is sure of its verdict; 'exhaustive' runs 10 edits per feature on every seed, "
        "refines the ranges' ends and samples a joint grid, as before. Finished rollouts are "
        "kept in the store, so a rerun only simulates what is missing.",
    )
    p.add_argument("--task", required=True, help=_TASK_HELP)
    p.add_argument("--suggester", default="offline", choices=["offline", "vlm"],
                   help="feature suggester (default offline; vlm needs TOOLANALOGY_VLM_BASE_URL "
                   "and TOOLANALOGY_VLM_MODEL)")
    p.add_argument("--procedure", default="sequential", choices=["sequential", "exhaustive"],
                   help="discovery procedure (default sequential: bisected range ends, "
                   "sequential seeds, one pool; exhaustive: the 10-edit grid on every seed)")
    p.add_argument("--seeds", type=int, default=10,
                   help="seeds per counterfactual (default 10; sequential: the most per edit)")
    p.add_argument("--values", type=int, default=10,
                   help="exhaustive: edit values per feature (default 10)")
    p.add_argument("--refine", type=int, default=2, metavar="N",
                   help="exhaustive: bisection rounds per working-range boundary (default 2)")
    p.add_argument("--joint-cap", type=int, default=None, metavar="N",
                   help="most joint-grid settings of the causal features (default 48 for "
                   "exhaustive, 0 for sequential)")
    p.add_argument("--active-budget", type=int, default=200, metavar="N",
                   help="rollouts of joint edits near the success model's boundary (default "
                   "200; 0: none, and then the working-range rule stays the default)")
    p.add_argument("--space-budget", type=int, default=None, metavar="N",
                   help="rollouts of a space-filling (Sobol) design of joint edits over every "
                   "edited feature, before active sampling (default 128 for pull, 256 for "
                   "scoop and reach; 0: none)")
    p.add_argument("--learner", default="logistic-spline",
                   choices=("logistic-spline", "random-forest", "boosted-trees"),
                   help="the success model's learner (default logistic-spline; random-forest "
                   "was better on development draws with exact feature values, not from "
                   "pixels: docs/discovery.md)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the permutation test and the joint-grid sample (default 0)")
    p.add_argument("--out", required=True, metavar="MODEL_JSON", help="model file to write")
    p.add_argument("--json", action="store_true", help="print the model as JSON")
    _add_sweep_options(p)


def _add_select(sub: argparse._SubParsersAction) -> None:
    """`toolanalogy select`: its options."""
    p = _subcommand(
        sub, "select", _cmd_select,
        help="classify a task's candidate objects with a causal model and rank them",
        description="Observe every candidate (the task's library objects, or --objects: "
        "library names, tool files, mesh files) with one depth view and weigh it from the "
        "joint torques of a lift, fit the source tool's causal sliders to its point cloud, "
        "check each causal value against its working range, and print the ranked candidates "
        "with one line of explanation each. Sensing is realistic (a structured-light depth "
        "model, segmentation from depth alone, torque sensor noise; docs/sensing.md) unless "
        "--ideal-sensing. Objects that look hollow get the VLM boundary classifier as a "
        "second opinion when an endpoint is configured. --execute runs the best candidate "
        "with its transferred keypoints and moves on to the next suitable one on failure.",
    )
    p.add_argument("--task", required=True, help=_TASK_HELP)
    p.add_argument("--model", required=True, metavar="MODEL_JSON",
                   help="causal model file written by `toolanalogy train`")
    p.add_argument("--seed", type=int, default=0,
                   help="scene seed for observing (and executing) the objects (default 0)")
    p.add_argument("--objects", nargs="+", default=None, metavar="NAME_OR_FILE",
                   help="only these candidates (default: the task's library objects): library "
                   "names (`toolanalogy tools`), tool files (.json, docs/tools.md) or mesh "
                   "files (.obj .stl .ply .glb .gltf .off, with an optional sidecar "
                   "<stem>.json); a file's stated mass is used as stated, any other candidate "
                   "is weighed; keypoints are never needed")
    p.add_argument("--mass", type=float, default=None, metavar="KG",
                   help="the real mass of the mesh files that state none, so the simulator "
                   "can simulate them; the robot still weighs them")
    p.add_argument("--scale", type=float, default=1.0,
                   help="factor to metres of mesh files without a sidecar scale (0.001 for "
                   "millimetres; default 1)")
    p.add_argument("--up", default="z", choices=["z", "y"],
                   help="up axis of mesh files without a sidecar up (default z)")
    p.add_argument("--weigh", action="store_true",
                   help="weigh tool files and sidecar meshes too instead of using their mass")
    p.add_argument("--ideal-sensing", action="store_true",
                   help="exact depth, the simulator's object mask and the privileged weighing "
                   "(the behaviour before realistic sensing, to reproduce old figures)")
    p.add_argument("--method", default=None, choices=["sequential", "fast", "joint"],
                   help="classifier optimiser (default sequential, the paper's search; fast is "
                   "a precomputed lattice and a short refinement: about half the time, a little "
                   "less accurate; joint is Gauss-Newton over pose and sliders at once: about a "
                   "tenth of the time)")
    p.add_argument("--complete", action="store_true",
                   help="complete each cloud by mirror symmetry before fitting")
    p.add_argument("--no-vlm", action="store_true",
                   help="never ask the VLM second opinion, even with an endpoint configured")
    p.add_argument("--execute", action="store_true",
                   help="run the suitable candidates, best first, until one succeeds")
    p.add_argument("--json", action="store_true",
                   help="print [{name, suitable, score, explanation, inferred}] as JSON")
    p.add_argument("--full", action="store_true", help="with --json: add every detail")


def _add_bench(sub: argparse._SubParsersAction) -> None:
    """`toolanalogy bench`: its options."""
    p = _subcommand(
        sub, "bench", _cmd_bench,
        help="benchmark every method against the simulated ground truth (the paper's Table 1)",
        description="Per task: simulate the ground truth of the library objects (or, with "
        "--set heldout, of the held-out set), train the "
        "reasoner on the source tool, and rank the candidates with it and with every "
        "baseline on N placement seeds; report each method's top-n accuracy (n = suitable "
        "objects), mean and std over seeds, beside the paper's numbers. Also the feature "
        "sensitivity, the accuracy against the number of causal features on generated "
        "objects (with the seed-disagreement ceiling) and the time per object. Writes "
        "DIR/results.json, DIR/results.md, DIR/details.json and PNG plots. Everything "
        "simulated is kept in the sweep store, so a rerun simulates only what is missing.",
    )
    p.add_argument("--tasks", default="pull,scoop,reach",
                   help="comma-separated tasks (default pull,scoop,reach)")
    p.add_argument("--seeds", type=int, default=None,
                   help="placement seeds per task (default 10; --quick 2)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--quick", action="store_true",
                   help="small counts for CI (2 seeds, 3 ground-truth seeds, 4 training seeds "
                   "x 4 edit values, 6 generated objects); a few minutes per task")
    p.add_argument("--generated", default=None, metavar="N|TASK=N,...",
                   help="generated objects per task for the ablation (default 1000, the "
                   "paper's; --quick 6; 0 skips it); per task: pull=1000,scoop=200,reach=1000")
    p.add_argument("--generated-seeds", type=int, default=None, metavar="N",
                   help="rollouts per generated object, for its label and the ceiling "
                   "(default 2)")
    p.add_argument("--generated-observed", type=int, default=None, metavar="N",
                   help="generated objects Ours also observes and classifies from pixels "
                   "(default 200; every one is checked with its measured values)")
    p.add_argument("--classifier", choices=("sequential", "fast", "joint"), default=None,
                   help="Ours' Chamfer optimiser (default: the one `toolanalogy select` uses)")
    p.add_argument("--gt-seeds", type=int, default=None, metavar="N",
                   help="rollouts per library object for its label (default 10; --quick 3)")
    p.add_argument("--train-seeds", type=int, default=None, metavar="N",
                   help="seeds per counterfactual in training (default 10; --quick 4)")
    p.add_argument("--joint-cap", type=int, default=None, metavar="N",
                   help="joint-grid settings in training (default 0: the grid only fills the "
                   "model's interaction table, not the working ranges; train's default is 48)")
    p.add_argument("--space-budget", type=int, default=None, metavar="N",
                   help="rollouts of the training's space-filling design (default train's: 128 "
                   "for pull, 256 for scoop and reach; --quick 20)")
    p.add_argument("--active-budget", type=int, default=None, metavar="N",
                   help="rollouts of the training's active sampling (default 200; --quick 20)")
    p.add_argument("--methods", default=None,
                   help="comma-separated subset of ours,vlm_rgb,vlm_tobj,dino,magic,cotdet,"
                   "gt_object (default all)")
    p.add_argument("--report-only", action="store_true",
                   help="only rebuild DIR/results.md, the plots and the ablation rows of "
                        "DIR/results.json from DIR's JSON files (nothing is simulated)")
    p.add_argument("--ideal-sensing", action="store_true",
                   help="Ours with exact depth, the simulator's object mask and the privileged "
                   "weighing (default realistic sensing, docs/sensing.md)")
    p.add_argument("--set", default="library", choices=OBJECT_SET_NAMES,
                   help="the candidates: the library objects (default, the paper's Table 1), "
                   "the held-out set (docs/heldout.md; nothing was tuned on it) or its "
                   "validation split (other seeds of the same grammar: choose settings there)")
    p.add_argument("--recompute-assessments", action="store_true",
                   help="redo every observation and fit of Ours (default: replay those the "
                   "store kept from a run with the same code, model, object and seed, so a "
                   "killed run resumes)")
    _add_sweep_options(p)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="toolanalogy",
        description="ToolAnalogy Gym: creative robot tool use by counterfactual reasoning, "
        "in MuJoCo.",
        epilog="Offline use: export MENAGERIE_ROOT=/path/to/menagerie so robots load from disk.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_rollout(sub)
    _add_tools(sub)
    _add_gt(sub)
    _add_train(sub)
    _add_select(sub)
    _add_bench(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``toolanalogy`` console script."""
    from toolanalogy_envs.errors import ToolAnalogyError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ToolAnalogyError as exc:
        print(f"toolanalogy: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("toolanalogy: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
