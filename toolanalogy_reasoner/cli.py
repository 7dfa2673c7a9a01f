"""The ``toolanalogy`` command line.

Subcommands:
    rollout   run a task's skill with a tool on N seeds and print each outcome
    tools     list the built-in tools (source tools, variants, library objects)

Run ``toolanalogy <subcommand> --help`` for the options of each.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

__all__ = ["main"]


def _cmd_rollout(args: argparse.Namespace) -> int:
    import toolanalogy_envs as te

    from toolanalogy_envs.rollout import env_id_for

    env_id = env_id_for(args.task)
    tool = args.tool
    rows = []
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    for seed in seeds:
        result = te.rollout(env_id, tool, seed=seed, mass=args.mass)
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
            print(f"seed {seed:3d}: {verdict:8s} ({result.wall_time:.2f} s) {extra}", flush=True)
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="toolanalogy",
        description="ToolAnalogy Gym: creative robot tool use by counterfactual reasoning, in MuJoCo.",
        epilog="Offline use: export MENAGERIE_ROOT=/path/to/menagerie so robots load from disk.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "rollout",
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
    p.add_argument("--seeds", type=int, default=10, help="number of seeds (default 10)")
    p.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--mass", type=float, default=None, help="override the tool mass [kg]")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_cmd_rollout)

    p = sub.add_parser(
        "tools",
        help="list built-in tools",
        description="List the registered tools with their role and tasks.",
    )
    p.add_argument("--task", default=None, help="only tools for this task")
    p.add_argument(
        "--role",
        default=None,
        choices=["source", "variant", "library"],
        help="only tools of this role",
    )
    p.set_defaults(func=_cmd_tools)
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
