"""Ground truth by simulation: which objects can do a task, decided by the physics.

Every library object of a task (or, with ``role="heldout"``, every object of the held-out set,
:mod:`toolanalogy_envs.objects.heldout`) runs the task's keypoint skill with its true mesh, mass and
keypoints on N seeds, through the resumable sweep runner; an object whose success rate is at
least :data:`SUITABLE_THRESHOLD` is labelled ``"suitable"``, any other ``"unsuitable"``. These
labels are the reference the reasoner's selection is scored against (the paper's GT-object
baseline). Labels come only from rollouts: nothing here can set or change one by hand.

Results are keyed in the store by the task's simulator code
(:func:`toolanalogy_reasoner.sweeps.task_code_version`, the same key scheme as discovery), so a
change to the task's scene, skill or robot never reuses stale outcomes, while a rerun of
unchanged code skips every finished rollout.

Example::

    from toolanalogy_reasoner.ground_truth import ground_truth, save_ground_truth

    gt = ground_truth("pull", seeds=10, store="results/sweeps.sqlite")
    print(gt.to_markdown())
    save_ground_truth(gt, "results")  # results/gt_pull.json and results/gt_pull.md

or from the shell: ``toolanalogy gt --task pull --seeds 10 --out results``; the held-out set's
tables (``heldout_<task>.json`` / ``.md``) come from ``toolanalogy gt --set heldout``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from toolanalogy_envs.objects import make_tool, tool_names
from toolanalogy_reasoner.errors import SweepError
from toolanalogy_reasoner.sweeps import grid, run_sweep
from toolanalogy_reasoner.tasks import lookup_task

__all__ = [
    "DEFAULT_STORE",
    "MIN_PER_LABEL",
    "SUITABLE_THRESHOLD",
    "GroundTruth",
    "ObjectTruth",
    "ground_truth",
    "OBJECT_SETS",
    "label_for",
    "library_objects",
    "save_ground_truth",
    "task_objects",
]

SUITABLE_THRESHOLD = 0.5  # success rate at or above which an object is "suitable"
MIN_PER_LABEL = 2  # each task must end with at least this many objects of each label
DEFAULT_STORE = pathlib.Path.home() / ".cache" / "toolanalogy" / "sweeps.sqlite"
#: Object sets with ground truth: registry role -> (file prefix, words for the tables).
OBJECT_SETS = {"library": ("gt", "library objects"), "heldout": ("heldout", "held-out objects"),
               "validation": ("validation", "validation objects")}


def label_for(success_rate: float, threshold: float = SUITABLE_THRESHOLD) -> str:
    """The label of a success rate: ``"suitable"`` at ``>= threshold``, else ``"unsuitable"``.

    Args:
        success_rate: Fraction of successful rollouts, in [0, 1].
        threshold: Decision threshold, in (0, 1].

    Raises:
        SweepError: If the rate is not in [0, 1].
    """
    if not 0.0 <= success_rate <= 1.0:
        raise SweepError(f"success rate must be in [0, 1], got {success_rate!r}")
    return "suitable" if success_rate >= threshold else "unsuitable"


def library_objects(task: str) -> list[str]:
    """Names of the library objects registered for a task (a name or env id), sorted.

    Raises:
        UnknownTaskError: An unknown task (lists the valid names).
    """
    return task_objects(task, "library")


def task_objects(task: str, role: str = "library") -> list[str]:
    """Names of a task's objects of one set (a key of :data:`OBJECT_SETS`), sorted.

    Raises:
        UnknownTaskError: An unknown task (lists the valid names).
        SweepError: An unknown set (lists the valid ones).
    """
    if role not in OBJECT_SETS:
        raise SweepError(f"unknown object set {role!r}; valid: {', '.join(OBJECT_SETS)}")
    return tool_names(task=lookup_task(task).name, role=role)


@dataclasses.dataclass(frozen=True)
class ObjectTruth:
    """The simulated ground truth of one object on one task.

    Attributes:
        name: Object name.
        mass: Mass simulated [kg] (the object's true mass).
        seeds: Seeds run, ascending.
        successes: Whether the rollout of each seed succeeded, in ``seeds`` order.
        n_unstable: Rollouts whose simulation went unstable (counted as failures).
        metrics: Mean over seeds of every numeric or boolean rollout metric (booleans give
            the fraction of seeds where they held), to explain an outcome.
        seconds: Wall time of the object's rollouts [s], summed over its seeds (not written
            to the JSON: it is the machine's, not the object's).
    """

    name: str
    mass: float
    seeds: tuple[int, ...]
    successes: tuple[bool, ...]
    n_unstable: int
    metrics: Mapping[str, float]
    seconds: float = 0.0

    @property
    def n(self) -> int:
        """Rollouts."""
        return len(self.seeds)

    @property
    def n_success(self) -> int:
        """Successful rollouts."""
        return sum(self.successes)

    @property
    def success_rate(self) -> float:
        """Fraction of successful rollouts, in [0, 1]."""
        return self.n_success / self.n

    @property
    def label(self) -> str:
        """``"suitable"`` if the success rate is at least 50%, else ``"unsuitable"``."""
        return label_for(self.success_rate)

    def to_dict(self) -> dict[str, Any]:
        """JSON form: success_rate, n, label, seeds, plus counts, per-seed outcomes, metrics."""
        return {
            "success_rate": self.success_rate,
            "n": self.n,
            "label": self.label,
            "seeds": list(self.seeds),
            "n_success": self.n_success,
            "n_unstable": self.n_unstable,
            "successes": list(self.successes),
            "mass": self.mass,
            "metrics": dict(self.metrics),
        }


@dataclasses.dataclass(frozen=True)
class GroundTruth:
    """Ground truth of every object of one set of one task.

    Attributes:
        task: Task name (``"pull"``).
        env_id: Its env id (``"ToolPull-v0"``).
        objects: ``{name: ObjectTruth}``, sorted by name.
        code_version: The store code version the rollouts were keyed with.
        n_run: Rollouts run by the call that produced this (0 when all were in the store).
        n_skipped: Rollouts found in the store.
        role: The object set (a key of :data:`OBJECT_SETS`).
    """

    task: str
    env_id: str
    objects: Mapping[str, ObjectTruth]
    code_version: str
    n_run: int
    n_skipped: int
    role: str = "library"

    def names(self, label: str) -> list[str]:
        """Names of the objects with a label (``"suitable"`` or ``"unsuitable"``)."""
        return [name for name, o in self.objects.items() if o.label == label]

    @property
    def balanced(self) -> bool:
        """True if at least :data:`MIN_PER_LABEL` objects carry each label."""
        return (
            len(self.names("suitable")) >= MIN_PER_LABEL
            and len(self.names("unsuitable")) >= MIN_PER_LABEL
        )

    def balance_message(self) -> str:
        """One line saying whether the task has enough objects of each label."""
        suit, unsuit = self.names("suitable"), self.names("unsuitable")
        text = f"{self.task}: {len(suit)} suitable, {len(unsuit)} unsuitable"
        if self.balanced:
            return text + f" (>= {MIN_PER_LABEL} of each: ok)"
        short = "suitable" if len(suit) < MIN_PER_LABEL else "unsuitable"
        return (
            text + f": fewer than {MIN_PER_LABEL} {short} objects; look at the rollout metrics "
            "for the objects that behave unrealistically, and make the scene or the objects "
            "more realistic (never edit labels)"
        )

    def to_json_dict(self) -> dict[str, dict[str, Any]]:
        """``{object: {success_rate, n, label, seeds, ...}}`` (see :meth:`ObjectTruth.to_dict`)."""
        return {name: o.to_dict() for name, o in self.objects.items()}

    def table_rows(self) -> list[tuple[str, str, str, str, str]]:
        """(object, mass, successes, success rate, label) text cells per object."""
        return [
            (
                name,
                f"{o.mass:.3g}",
                f"{o.n_success}/{o.n}",
                f"{o.success_rate:.0%}",
                o.label + (f" ({o.n_unstable} unstable)" if o.n_unstable else ""),
            )
            for name, o in self.objects.items()
        ]

    def to_text(self) -> str:
        """A fixed-width table for the terminal."""
        header = ("object", "mass [kg]", "successes", "rate", "label")
        rows = [header, *self.table_rows()]
        widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
        lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        return "\n".join(lines)

    def to_markdown(self) -> str:
        """A Markdown table with a title and a balance line."""
        title = f"{self.task} ({self.env_id})"
        if self.role != "library":
            title += f", {OBJECT_SETS[self.role][1]}"
        lines = [
            f"### Ground truth: {title}",
            "",
            "| object | mass [kg] | successes | success rate | label |",
            "|---|---:|---:|---:|---|",
        ]
        lines += [f"| {' | '.join(row)} |" for row in self.table_rows()]
        seeds = sorted({s for o in self.objects.values() for s in o.seeds})
        seed_text = f"{seeds[0]}-{seeds[-1]}" if seeds else "none"
        lines += [
            "",
            f"Suitable at a success rate >= {SUITABLE_THRESHOLD:.0%}; seeds {seed_text}; "
            f"code version `{self.code_version}`.",
            "",
            self.balance_message(),
        ]
        return "\n".join(lines) + "\n"


def _mean_metrics(metric_dicts: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    sums: dict[str, list[float]] = {}
    for metrics in metric_dicts:
        for key, value in metrics.items():
            if isinstance(value, bool | int | float) and math.isfinite(float(value)):
                sums.setdefault(key, []).append(float(value))
    return {k: round(sum(v) / len(v), 6) for k, v in sorted(sums.items())}


def _seed_list(seeds: int | Iterable[int]) -> list[int]:
    if isinstance(seeds, bool):
        raise SweepError(f"seeds must be a count or a list of seeds, got {seeds!r}")
    if isinstance(seeds, int):
        if seeds < 1:
            raise SweepError(f"the number of seeds must be >= 1, got {seeds}")
        return list(range(seeds))
    out = sorted(set(seeds))
    if not out:
        raise SweepError("seeds is empty; give a count (e.g. 10) or a list of seeds")
    return out


def ground_truth(
    task: str,
    *,
    seeds: int | Iterable[int] = 10,
    objects: Sequence[str] | None = None,
    store: Any = None,
    executor: Any = None,
    progress: bool = True,
    rollout_fn: Callable[..., Any] | None = None,
    code_version: str | None = None,
    role: str = "library",
) -> GroundTruth:
    """Simulate every object of a task's set on every seed and label it.

    Args:
        task: Task name (``"pull"``, ``"scoop"``, ``"reach"``) or env id.
        seeds: A count N (seeds 0..N-1) or the seeds themselves.
        objects: Object names to run; default every object of the task's set.
        store: A :class:`~toolanalogy_reasoner.sweeps.ResultStore` or a path; default
            :data:`DEFAULT_STORE` (``~/.cache/toolanalogy/sweeps.sqlite``).
        executor: A sweep executor; default a local process pool over all CPUs.
        progress: Show the sweep runner's progress bar.
        rollout_fn: Rollout function (default ``toolanalogy_envs.rollout``); for tests.
        code_version: Store code version; default: the sweep runner's (the task's
            :func:`~toolanalogy_reasoner.sweeps.task_code_version` for the real rollout).
        role: The object set: ``"library"``, ``"heldout"`` or ``"validation"`` (see
            :data:`OBJECT_SETS`).

    Returns:
        The :class:`GroundTruth` of the task, with how many rollouts ran and were skipped.

    Raises:
        UnknownNameError: On an unknown task or object name.
        SweepError: On bad seeds, an unknown set, or objects that are not in the task's set.
        JobFailedError: If rollouts raised (finished ones stay stored; rerun to retry).
    """
    spec = lookup_task(task)
    name, env_id = spec.name, spec.env_id
    members = task_objects(name, role)
    words = OBJECT_SETS[role][1]
    if objects is None:
        objects = members
    else:
        objects = list(dict.fromkeys(objects))
        stray = [o for o in objects if o not in members]
        if stray:
            make_tool(stray[0])  # an unknown name raises UnknownNameError listing valid ones
            raise SweepError(
                f"{', '.join(stray)} are not {words} of the {name} task; its {words} "
                f"are: {', '.join(members)}"
            )
    if not objects:
        raise SweepError(f"the {name} task has no {words} registered")
    seed_list = _seed_list(seeds)
    tools = [make_tool(o) for o in objects]
    jobs = grid([env_id], tools, seeds=seed_list)
    result = run_sweep(
        jobs,
        DEFAULT_STORE if store is None else store,
        executor,
        rollout_fn=rollout_fn,
        code_version=code_version,
        progress=progress,
    )
    by_hash: dict[str, list[Any]] = {}
    for row in result.rows:
        by_hash.setdefault(row.tool_hash, []).append(row)
    truths: dict[str, ObjectTruth] = {}
    for tool in sorted(tools, key=lambda t: t.name):
        rows = sorted(by_hash.get(tool.content_hash, []), key=lambda r: r.seed)
        rows = [r for r in rows if r.seed in set(seed_list)]
        truths[tool.name] = ObjectTruth(
            name=tool.name,
            mass=float(tool.mass),
            seeds=tuple(r.seed for r in rows),
            successes=tuple(bool(r.success) for r in rows),
            n_unstable=sum(bool(r.unstable) for r in rows),
            metrics=_mean_metrics([r.metrics for r in rows]),
            seconds=float(sum((r.wall_time or 0.0) for r in rows)),
        )
    return GroundTruth(
        task=name,
        env_id=env_id,
        objects=truths,
        code_version=result.code_version,
        n_run=result.n_run,
        n_skipped=result.n_skipped,
        role=role,
    )


def save_ground_truth(gt: GroundTruth, out_dir: str | pathlib.Path) -> tuple[pathlib.Path, ...]:
    """Write ``<out_dir>/gt_<task>.json`` and ``.md`` (``heldout_<task>.*`` for the held-out
    set).

    Returns:
        The two paths (JSON, Markdown).
    """
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prefix = OBJECT_SETS[gt.role][0]
    json_path, md_path = out / f"{prefix}_{gt.task}.json", out / f"{prefix}_{gt.task}.md"
    json_path.write_text(json.dumps(gt.to_json_dict(), indent=2) + "\n")
    md_path.write_text(gt.to_markdown())
    return json_path, md_path
