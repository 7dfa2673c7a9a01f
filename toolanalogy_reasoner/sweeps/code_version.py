"""Store code versions: which simulator code produced a stored rollout.

Every key in the sweep store carries a code version, so a result computed by other simulator
code is never reused. One scheme serves discovery, ground truth and the benchmark:
:func:`task_code_version` fingerprints the code of every ``toolanalogy_envs`` module the
task's env can reach (its scene, skill, robot, the shared bases and ``rollout``), read as syntax
trees without docstrings. Reformatting or re-documenting a file keeps stored results; a change to
what the code does retires them; editing another task's files does not touch this task's
results. The tool is not part of the code version: its geometry, mass and keypoints enter every
key through its content hash.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import pathlib
from collections.abc import Callable
from typing import Any

import toolanalogy_envs
from toolanalogy_reasoner.sweeps.store import ROLLOUT_SCHEMA_VERSION
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["default_code_version", "task_code_version"]


def default_code_version(rollout_fn: Callable[..., Any] | None = None) -> str:
    """The package part of every code version: the envs' version and the row schema.

    Args:
        rollout_fn: The sweep's rollout function; a function other than
            ``toolanalogy_envs.rollout`` adds its qualified name.

    Returns:
        E.g. ``"toolanalogy_envs=0.1.0;rollout_schema=1"``.
    """
    version = (
        f"toolanalogy_envs={toolanalogy_envs.__version__};rollout_schema={ROLLOUT_SCHEMA_VERSION}"
    )
    if rollout_fn is not None and rollout_fn is not getattr(toolanalogy_envs, "rollout", None):
        version += f";rollout_fn={rollout_fn.__module__}.{rollout_fn.__qualname__}"
    return version


@functools.cache
def task_code_version(task: str) -> str:
    """The code version of one task's rollouts.

    Args:
        task: A task name (``"pull"``) or its env id (``"ToolPull-v0"``).

    Returns:
        :func:`default_code_version` plus ``;<task>_src=<16 hex digits>``, a digest of the code
        of every ``toolanalogy_envs`` file the task's env entry point (and ``rollout``) imports,
        at module level or inside functions, followed transitively.

    Raises:
        UnknownTaskError: ``task`` is not a registered task (lists the valid names).
    """
    spec = lookup_task(task)
    root = pathlib.Path(toolanalogy_envs.__file__).resolve().parent
    todo = [spec.module, "toolanalogy_envs.rollout", "toolanalogy_envs"]
    seen: dict[str, pathlib.Path] = {}
    while todo:
        module = todo.pop()
        path = _file_of(module, root)
        if path is None or module in seen:
            continue
        seen[module] = path
        todo.extend(_imported_modules(path, root, "toolanalogy_envs") - set(seen))
    digest = hashlib.sha256()
    for path in sorted(set(seen.values())):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(_code_fingerprint(path).encode())
    return f"{default_code_version()};{spec.name}_src={digest.hexdigest()[:16]}"


def _file_of(module: str, root: pathlib.Path) -> pathlib.Path | None:
    """The source file of a ``toolanalogy_envs`` module, or None for a name that is no file."""
    rel = module.split(".")[1:]
    candidate = root.joinpath(*rel).with_suffix(".py") if rel else root / "__init__.py"
    if candidate.is_file():
        return candidate
    package = root.joinpath(*rel, "__init__.py")
    return package if package.is_file() else None


def _imported_modules(path: pathlib.Path, package_root: pathlib.Path, package: str) -> set[str]:
    """Modules of ``package`` one source file imports (module level and inside functions)."""
    rel = path.relative_to(package_root).with_suffix("")
    parts = [package, *rel.parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    here = ".".join(parts[:-1]) if path.name != "__init__.py" else ".".join(parts)
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = here.split(".")[: len(here.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        out.update(n for n in names if n == package or n.startswith(package + "."))
    return out


def _code_fingerprint(path: pathlib.Path) -> str:
    """The code of a source file without its layout, comments and docstrings.

    The abstract syntax tree (no line numbers) with every docstring removed.
    """
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, include_attributes=False)
