"""The registry of named tools.

A builder is a function returning a :class:`~toolanalogy_envs.Tool`. Builders are registered by
decorating them with :func:`register_tool`; the modules that hold them are imported lazily the
first time a name is looked up, so ``import toolanalogy_envs`` stays cheap.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import json
import pathlib
from collections.abc import Callable

from toolanalogy_envs.errors import ToolError, UnknownNameError
from toolanalogy_envs.objects.appearance import with_appearance
from toolanalogy_envs.tool import Tool

__all__ = [
    "ToolEntry",
    "load_tool_file",
    "make_tool",
    "register_tool",
    "tool_entries",
    "tool_names",
]

# Modules whose import registers tools. Add new object modules here.
_OBJECT_MODULES = (
    "toolanalogy_envs.objects.sources",
    "toolanalogy_envs.objects.library_pull",
    "toolanalogy_envs.objects.library_scoop",
    "toolanalogy_envs.objects.library_reach",
    "toolanalogy_envs.objects.zoo",
    "toolanalogy_envs.objects.heldout",
)


@dataclasses.dataclass(frozen=True)
class ToolEntry:
    """One registered tool.

    Attributes:
        name: Registry name, e.g. ``"hockey_stick"``.
        builder: Zero-argument function returning the Tool.
        tasks: Tasks the object is meant for (``"pull"``, ``"scoop"``, ``"reach"``).
        role: ``"source"`` (a task's source tool), ``"variant"`` (a test counterfactual),
            ``"library"`` (an everyday candidate object), ``"zoo"`` (a real-style mesh the
            skills were not written for), ``"heldout"`` (the held-out set's generated
            objects, :mod:`toolanalogy_envs.objects.heldout`) or ``"validation"`` (the same
            grammar's validation split, for choosing settings).
        description: One line for humans.
    """

    name: str
    builder: Callable[[], Tool]
    tasks: tuple[str, ...]
    role: str
    description: str


_REGISTRY: dict[str, ToolEntry] = {}
#: What a registered tool is for: a task's source tool, a test counterfactual of it, an
#: everyday library object, a real-style zoo mesh (toolanalogy_envs.objects.zoo), a
#: held-out object (toolanalogy_envs.objects.heldout), or one of its validation split.
ROLES = ("source", "variant", "library", "zoo", "heldout", "validation")


def register_tool(name: str, *, tasks: tuple[str, ...], role: str, description: str = ""):
    """Decorator registering a zero-argument tool builder under ``name``."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {', '.join(ROLES)}, got {role!r}")

    def decorator(builder: Callable[[], Tool]) -> Callable[[], Tool]:
        doc = (builder.__doc__ or "").strip().splitlines()
        _REGISTRY[name] = ToolEntry(
            name, builder, tuple(tasks), role, description or (doc[0] if doc else "")
        )
        return builder

    return decorator


@functools.lru_cache(maxsize=1)
def _load_modules() -> None:
    for module in _OBJECT_MODULES:
        importlib.import_module(module)


def tool_entries(*, task: str | None = None, role: str | None = None) -> list[ToolEntry]:
    """Registered tools, optionally filtered by task and role, sorted by name."""
    _load_modules()
    return [
        e
        for _, e in sorted(_REGISTRY.items())
        if (task is None or task in e.tasks) and (role is None or e.role == role)
    ]


def tool_names(*, task: str | None = None, role: str | None = None) -> list[str]:
    """Names of the registered tools, optionally filtered by task and role."""
    return [e.name for e in tool_entries(task=task, role=role)]


@functools.lru_cache(maxsize=128)
def _build(name: str) -> Tool:
    tool = _REGISTRY[name].builder()
    return with_appearance(tool if tool.name == name else tool.with_name(name))


def make_tool(name: str) -> Tool:
    """Build a registered tool by name (cached; Tools are immutable).

    A tool with a named appearance (:mod:`toolanalogy_envs.objects.appearance`) carries it in
    ``metadata["appearance"]``, so a renamed copy renders the same.
    """
    _load_modules()
    if name not in _REGISTRY:
        raise UnknownNameError("tool", name, sorted(_REGISTRY))
    return _build(name)


def load_tool_file(path: str | pathlib.Path) -> Tool:
    """Load a tool from a JSON description, or from a mesh with a ``<stem>.json`` sidecar.

    The JSON holds ``mass`` [kg], ``keypoints`` ({name: [x, y, z]} in the mesh file's
    coordinates and units), and optionally ``mesh`` (path relative to the JSON; required when
    the JSON is given directly), ``scale`` (to metres), ``up`` (the file's up axis, ``"z"`` or
    ``"y"``), ``name`` and ``friction``.
    """
    path = pathlib.Path(path)
    if path.suffix.lower() == ".json":
        spec_path = path
    else:
        spec_path = path.with_suffix(".json")
        if not path.exists():
            raise ToolError(f"mesh file {str(path)!r} does not exist; check the path")
        if not spec_path.exists():
            raise ToolError(
                f"{str(path)!r} has no sidecar {spec_path.name!r} giving its mass and keypoints; "
                'write one ({"mass": 0.3, "keypoints": {"grasp": [...], "contact": [...]}}) '
                "or pass a toolanalogy_envs.Tool built with Tool.from_file(...)"
            )
    if not spec_path.exists():
        raise ToolError(f"tool file {str(spec_path)!r} does not exist; check the path")
    try:
        spec = json.loads(spec_path.read_text())
    except json.JSONDecodeError as exc:
        raise ToolError(f"tool file {str(spec_path)!r} is not valid JSON: {exc}") from exc
    for key in ("mass", "keypoints"):
        if key not in spec:
            raise ToolError(f"tool file {str(spec_path)!r} lacks {key!r}; add it")
    mesh_path = path if spec_path is not path else spec_path.parent / spec.get("mesh", "")
    if spec_path is path and "mesh" not in spec:
        raise ToolError(f"tool file {str(spec_path)!r} lacks 'mesh' (the mesh path); add it")
    return Tool.from_file(
        mesh_path,
        mass=spec["mass"],
        keypoints=spec["keypoints"],
        scale=spec.get("scale", 1.0),
        name=spec.get("name"),
        friction=spec.get("friction", 1.0),
        up=spec.get("up", "z"),
    )
