"""Tests for pyproject.toml: every declared dependency is used by the code that declares it."""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

import pytest

tomllib = pytest.importorskip("tomllib", reason="needs Python 3.11's tomllib")

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("toolanalogy_envs", "toolanalogy_reasoner")
# Distribution name -> import name, where they differ by more than "-" and "_".
IMPORT_NAMES = {"pin": "pinocchio", "scikit-learn": "sklearn",
                "stable-baselines3": "stable_baselines3"}
# Required dependencies no module imports by name, with what uses them; each is checked below.
INDIRECT = {
    "rtree": "trimesh's spatial index behind trimesh.proximity.closest_point "
             "(objects/keypoint_noise.py, the reasoner's editor) and Mesh.contains (tool.py)",
}
# Optional extras -> where their packages are imported (a folder or file under ROOT).
EXTRA_USERS = {
    "rl": ("docs/examples/train_ppo.py", "tests/test_envs.py"),
    "dm": ("toolanalogy_envs/dm_env_adapter.py", "tests/test_rl_dm_env.py"),
}


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _distribution(requirement: str) -> str:
    return re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0].strip().lower()


def _module(dist: str) -> str:
    return IMPORT_NAMES.get(dist, dist.replace("-", "_"))


def _imports(paths) -> set[str]:
    """Top-level names imported by the Python files under ``paths``."""
    names: set[str] = set()
    pattern = re.compile(r"^\s*(?:from|import)\s+([A-Za-z_][\w]*)", re.MULTILINE)
    for path in paths:
        files = [path] if path.is_file() else path.rglob("*.py")
        for file in files:
            names.update(pattern.findall(file.read_text()))
    return names


def test_every_required_dependency_is_imported_by_the_packages():
    imported = _imports(ROOT / p for p in PACKAGES)
    unused = [dist for dist in map(_distribution, _project()["dependencies"])
              if _module(dist) not in imported and dist not in INDIRECT]
    assert not unused, f"declared but never imported: {unused}; use them or remove them"
    stale = [dist for dist in INDIRECT if _module(dist) in imported]
    assert not stale, f"{stale} are imported directly now; drop them from INDIRECT"


def test_rtree_is_what_trimesh_needs_for_the_proximity_queries():
    # Without rtree, the closest-point query the keypoint noise and the editor run fails.
    code = ("import sys; sys.modules['rtree'] = None\n"
            "import trimesh\n"
            "mesh = trimesh.creation.box()\n"
            "try:\n"
            "    trimesh.proximity.closest_point(mesh, [[2.0, 0.0, 0.0]])\n"
            "except Exception as exc:\n"
            "    print('needs rtree:', type(exc).__name__)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120).stdout
    assert "needs rtree" in out


def test_the_new_extras_are_imported_where_they_are_used():
    extras = _project()["optional-dependencies"]
    for extra, users in EXTRA_USERS.items():
        imported = _imports(ROOT / u for u in users)
        first = _module(_distribution(extras[extra][0]))
        assert first in imported, f"extra {extra!r}: {first} is not imported by {users}"
