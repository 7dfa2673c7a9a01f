"""Tests for the docs: the README example runs, and docs/envs.md matches the env docstrings."""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_readme_python_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "the README has no python example"
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {"__name__": "__readme__"})


def test_readme_first_screen_has_install_and_test_commands():
    first_screen = "\n".join((ROOT / "README.md").read_text().splitlines()[:40])
    assert "pip install" in first_screen and "toolanalogy rollout pull" in first_screen
    test_lines = [ln.strip() for ln in first_screen.splitlines()
                  if ln.strip().startswith("python -m pytest")]
    assert len(test_lines) == 1, test_lines
    ci_lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_lines[0] in ci_lines  # CI runs exactly the README's test command


def test_env_docs_are_generated_from_the_docstrings():
    result = subprocess.run([sys.executable, str(ROOT / "docs" / "gen_env_docs.py"), "--check"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_cli_help_explains_every_subcommand():
    from toolanalogy_reasoner.cli import build_parser

    parser = build_parser()
    help_text = parser.format_help()
    for command in ("rollout", "tools"):
        assert command in help_text


def test_every_env_states_the_rules_that_stand_in_for_physics():
    import inspect

    import gymnasium as gym

    import toolanalogy_envs as te

    envs_md = (ROOT / "docs" / "envs.md").read_text()
    assert "## Rules that stand in for physics" in envs_md
    for env_id in te.ALL_ENV_IDS:
        doc = inspect.getdoc(_entry(gym.spec(env_id).entry_point))
        assert "\n## Stand-in rules\n" in doc, env_id
        assert f"### {env_id}" in envs_md.split("## Rules that stand in for physics")[1]


def _entry(entry_point: str):
    import importlib

    module, name = entry_point.split(":")
    return getattr(importlib.import_module(module), name)
