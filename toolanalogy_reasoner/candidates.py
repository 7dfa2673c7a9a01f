"""Candidate objects as users name them: library names, tool files, mesh files.

:func:`load_candidate` turns what a user passes to ``toolanalogy select --objects`` (or to
:func:`~toolanalogy_reasoner.pipeline.select`) into a :class:`Candidate`: the
:class:`~toolanalogy_envs.Tool` the simulator puts into the scene, a display label, and the mass
the file states, if any. :func:`candidate_scene` wraps it in the scene handle the reasoner
receives (:class:`~toolanalogy_reasoner.perception.SimulatedScene`); the reasoner never sees
the Tool.

What is accepted:

* a **library name** (``toolanalogy tools`` lists them): the registered object, weighed by the
  robot;
* a **tool file** (``.json`` as in docs/tools.md: ``mesh``, ``mass``, ``keypoints`` and the
  optional ``scale``, ``up``, ``name``, ``friction``): its mass is taken as stated (the reasoner
  does not weigh it) unless ``weigh=True`` (``--weigh``), when the stated mass only drives the
  simulation and the robot weighs it like any object;
* a **mesh file** (``.obj``, ``.stl``, ``.ply``, ``.glb``, ``.gltf``, ``.off``), with or
  without a sidecar ``<stem>.json``. The sidecar may give ``mass``, ``keypoints``, ``scale``,
  ``up``, ``name`` and ``friction``, all optional; ``scale`` and ``up`` default to the
  ``scale=``/``up=`` arguments (``--scale``, ``--up``). A sidecar's mass is used as stated
  (unless ``weigh=True``). Without one, the robot weighs the object, and the simulator needs
  the real object's mass to simulate it: pass ``mass=`` (``--mass``); a real robot would need
  no such figure;
* a :class:`~toolanalogy_envs.Tool` (Python only): weighed, like a library object.

Keypoints. The reasoner transfers its own keypoints onto what it sees, so a candidate needs
none. The simulator, though, lays a tool out by its ``grasp`` keypoint (the pull and scoop
scenes put that point on a drawn spot), so a mesh without keypoints gets stand-in ones for the
layout only: ``grasp`` on the surface nearest the point a tenth of the way along the mesh's
bounding box from its -x end (at the box's middle in y and z), ``contact`` nearest the middle of
its +x end. That follows the tool-frame convention of docs/tools.md (x runs from the grasp end
to the working end), so a stick-like mesh lies in the scene as its file has it. These points
only place the object; nothing reads them afterwards.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
from collections.abc import Sequence

import numpy as np
import trimesh

from toolanalogy_envs import make_tool
from toolanalogy_envs.errors import ToolError
from toolanalogy_envs.objects.registry import load_tool_file
from toolanalogy_envs.tool import SUPPORTED_FORMATS, Tool, load_mesh
from toolanalogy_reasoner.errors import PipelineError
from toolanalogy_reasoner.perception.scene import SimulatedScene
from toolanalogy_reasoner.perception.sensors import REALISTIC, Sensing

__all__ = ["Candidate", "CandidateError", "candidate_scene", "candidate_scenes",
           "load_candidate"]

_GRASP_FRACTION = 0.1  # stand-in grasp: this far along the bounding box from its -x end


class CandidateError(PipelineError, ValueError):
    """A candidate cannot be loaded as given (the message names the fix)."""


@dataclasses.dataclass(frozen=True)
class Candidate:
    """A candidate object before it is put into a scene.

    Attributes:
        tool: What the simulator simulates (mesh, true mass, layout keypoints).
        label: Display name.
        declared_mass: The mass [kg] the file states, used as stated; None: the robot
            weighs it.
        source: ``"library"``, ``"tool file"``, ``"mesh file"`` or ``"tool"``.
    """

    tool: Tool
    label: str
    declared_mass: float | None
    source: str


def _is_path(spec: str) -> bool:
    return any(sep in spec for sep in ("/", "\\")) or pathlib.Path(spec).suffix != ""


def load_candidate(spec: str | pathlib.Path | Tool, *, mass: float | None = None,
                   scale: float = 1.0, up: str = "z", weigh: bool = False) -> Candidate:
    """A candidate from a library name, a tool file, a mesh file or a Tool (module docstring).

    Args:
        spec: The candidate.
        mass: The simulated (true) mass [kg] of a mesh file that states none; for a Tool, a
            mass override. The robot still weighs such objects.
        scale: Factor to metres of a mesh file without a sidecar ``scale``.
        up: Up axis (``"z"`` or ``"y"``) of a mesh file without a sidecar ``up``.
        weigh: Weigh tool files and sidecar meshes too, rather than trust their mass.

    Raises:
        CandidateError: A missing file, an unsupported format, a mesh without a mass for the
            simulator, a mass given twice.
        UnknownNameError: An unknown library name (lists the valid names).
        ToolError: A malformed mesh or tool file (the message names the problem).
    """
    if isinstance(spec, Tool):
        tool = spec if mass is None else spec.with_mass(mass)
        return Candidate(tool, str(tool.name), None, "tool")
    if not isinstance(spec, str | pathlib.Path):
        raise CandidateError(f"a candidate is a library name, a file path or a Tool, got "
                             f"{type(spec).__name__}")
    text = str(spec)
    if isinstance(spec, str) and not _is_path(text):
        if mass is not None:
            raise CandidateError(f"mass= is for mesh files that state none; {text!r} is a "
                                 "library object with its own mass")
        return Candidate(make_tool(text), text, None, "library")
    path = pathlib.Path(spec)
    if not path.exists():
        raise CandidateError(f"candidate file {text!r} does not exist; check the path (or "
                             "pass a library name: `toolanalogy tools` lists them)")
    suffix = path.suffix.lower()
    if suffix == ".json":
        if mass is not None:
            raise CandidateError(f"tool file {text!r} states its mass; drop mass= (--mass), "
                                 "or pass weigh=True (--weigh) to have the robot weigh it")
        tool = load_tool_file(path)
        label = str(tool.name) if "name" in _json_of(path) else path.stem
        return Candidate(tool, label, None if weigh else float(tool.mass), "tool file")
    if suffix not in SUPPORTED_FORMATS:
        raise CandidateError(f"unsupported candidate file {text!r}: give a tool file (.json) "
                             f"or a mesh ({', '.join(SUPPORTED_FORMATS)})")
    return _mesh_candidate(path, mass=mass, scale=scale, up=up, weigh=weigh)


def _mesh_candidate(path: pathlib.Path, *, mass: float | None, scale: float, up: str,
                    weigh: bool) -> Candidate:
    sidecar = path.with_suffix(".json")
    spec: dict = {}
    if sidecar.exists():
        try:
            spec = json.loads(sidecar.read_text())
        except json.JSONDecodeError as exc:
            raise ToolError(f"sidecar {str(sidecar)!r} is not valid JSON: {exc}") from exc
    if "mass" in spec and mass is not None:
        raise CandidateError(f"{str(sidecar)!r} states the mass of {str(path)!r}; drop mass= "
                             "(--mass), or pass weigh=True (--weigh) to have the robot weigh it")
    true_mass = spec.get("mass", mass)
    if true_mass is None:
        raise CandidateError(
            f"the simulator needs the mass of {str(path)!r} to simulate it: pass mass=KG "
            "(--mass KG; the robot still weighs it) or write it into a sidecar "
            f"{sidecar.name!r} ({{\"mass\": 0.4}}; then it is used as stated)")
    name = spec.get("name") or path.stem
    scale, up = float(spec.get("scale", scale)), str(spec.get("up", up))
    friction = float(spec.get("friction", 1.0))
    if "keypoints" in spec:
        tool = Tool.from_file(path, mass=true_mass, keypoints=spec["keypoints"], scale=scale,
                              name=name, friction=friction, up=up)
    else:
        try:
            mesh = load_mesh(path)
        except Exception as exc:  # trimesh raises many types for corrupt files
            raise ToolError(f"could not read mesh {str(path)!r}: {exc}; check the file") \
                from exc
        # in the file's coordinates: x is kept by either up axis, so the points are the same
        tool = Tool.from_trimesh(mesh, mass=true_mass, keypoints=_layout_keypoints(mesh),
                                 name=name, friction=friction, scale=scale, up=up)
    declared = None if (weigh or "mass" not in spec) else float(true_mass)
    return Candidate(tool, str(name), declared, "mesh file")


def _layout_keypoints(mesh: trimesh.Trimesh) -> dict[str, np.ndarray]:
    """Stand-in ``grasp`` and ``contact`` on the mesh, for the simulator's layout only."""
    lo, hi = np.asarray(mesh.bounds, dtype=float)
    mid = 0.5 * (lo + hi)
    targets = np.array([[lo[0] + _GRASP_FRACTION * (hi[0] - lo[0]), mid[1], mid[2]],
                        [hi[0], mid[1], mid[2]]])
    closest, _, _ = trimesh.proximity.closest_point(mesh, targets)
    return {"grasp": closest[0], "contact": closest[1]}


def candidate_scene(spec: str | pathlib.Path | Tool, task: str, *,
                    sensing: Sensing = REALISTIC, mass: float | None = None,
                    scale: float = 1.0, up: str = "z", weigh: bool = False,
                    label: str | None = None) -> SimulatedScene:
    """The scene handle of one candidate (see :func:`load_candidate` for the arguments)."""
    cand = load_candidate(spec, mass=mass, scale=scale, up=up, weigh=weigh)
    return SimulatedScene(cand.tool, task, sensing=sensing, label=label or cand.label,
                          declared_mass=cand.declared_mass)


def candidate_scenes(specs: Sequence[str | pathlib.Path | Tool], task: str, *,
                     sensing: Sensing = REALISTIC, mass: float | None = None,
                     scale: float = 1.0, up: str = "z",
                     weigh: bool = False) -> list[SimulatedScene]:
    """Scene handles of several candidates, labels made unique (``"stick (2)"``).

    ``mass`` applies to the mesh files that state none; it is an error when none does.
    """
    cands, used = [], False
    for spec in specs:
        needs_mass = (isinstance(spec, str | pathlib.Path) and _is_path(str(spec))
                      and pathlib.Path(spec).suffix.lower() in SUPPORTED_FORMATS
                      and "mass" not in _sidecar(pathlib.Path(spec)))
        used |= needs_mass
        cands.append(load_candidate(spec, mass=mass if needs_mass else None, scale=scale,
                                    up=up, weigh=weigh))
    if mass is not None and not used:
        raise CandidateError("mass= (--mass) is the simulated mass of mesh files that state "
                             "none, and no candidate is such a file; drop it")
    seen: dict[str, int] = {}
    scenes = []
    for cand in cands:
        seen[cand.label] = seen.get(cand.label, 0) + 1
        label = cand.label if seen[cand.label] == 1 else f"{cand.label} ({seen[cand.label]})"
        scenes.append(SimulatedScene(cand.tool, task, sensing=sensing, label=label,
                                     declared_mass=cand.declared_mass))
    return scenes


def _sidecar(path: pathlib.Path) -> dict:
    """A mesh's sidecar JSON ({} when there is none or it does not parse)."""
    return _json_of(path.with_suffix(".json"))


def _json_of(path: pathlib.Path) -> dict:
    try:
        return json.loads(path.read_text()) if path.exists() else {}
    except json.JSONDecodeError:
        return {}
