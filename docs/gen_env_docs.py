"""Generate docs/envs.md from the env class docstrings (each env's docstring is its spec).

Usage: python docs/gen_env_docs.py [--check]
With --check it exits 1 when docs/envs.md is out of date (the test suite runs this check).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import pathlib
import sys

HEADER = """# Environments

Generated from the env class docstrings by `python docs/gen_env_docs.py`; do not edit by hand.
Each env is registered by `toolanalogy_envs.registration` and built with
`gym.make(env_id, tool=..., tool_mass=...)`.

"""


RULES_HEADER = """## Rules that stand in for physics

Every outcome above comes from the physics except where one of these rules decides it. Each
env's docstring states its own under "Stand-in rules"; this list is collected from them.

"""


def _section(doc: str, title: str) -> str:
    """The text of the docstring section ``## title`` (up to the next section)."""
    _, found, rest = doc.partition(f"\n## {title}\n")
    return rest.split("\n## ", 1)[0].strip() if found else ""


def render() -> str:
    import gymnasium as gym

    import toolanalogy_envs as te

    parts, rules = [HEADER], [RULES_HEADER]
    for env_id in te.ALL_ENV_IDS:
        module, name = gym.spec(env_id).entry_point.split(":")
        cls = getattr(importlib.import_module(module), name)
        doc = inspect.cleandoc(cls.__doc__ or "")
        title, _, body = doc.partition("\n")
        parts.append(f"## {env_id}\n\n*{title.strip()}* (`{module}.{name}`, "
                     f"max_episode_steps={gym.spec(env_id).max_episode_steps})\n\n")
        parts.append(body.replace("\n## ", "\n### ").strip() + "\n\n")
        rules.append(f"### {env_id}\n\n{_section(doc, 'Stand-in rules')}\n\n")
    return ("".join(parts) + "".join(rules)).rstrip() + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="fail if docs/envs.md is stale")
    args = parser.parse_args()
    path = pathlib.Path(__file__).with_name("envs.md")
    text = render()
    if args.check:
        if not path.exists() or path.read_text() != text:
            print("docs/envs.md is out of date: run python docs/gen_env_docs.py", file=sys.stderr)
            return 1
        return 0
    path.write_text(text)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
