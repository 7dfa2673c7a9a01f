"""The causal model file ``model.json``: what discovery found, for the classifier to use.

Layout (``schema_version`` 1)::

    {
      "schema_version": 1,
      "task": "pull",
      "source_tool": "hockey_stick",
      "suggester": "offline",
      "features": [
        {"name": "shaft_length", "kind": "geometric", "unit": "m", "causal": true,
         "effect": 0.9, "p_value": 0.0002, "working_range": [0.26, 0.8],
         "boundary_tools": {"low": {"value": 0.26, "slider": -0.5},
                            "high": {"value": 0.8, "slider": 1.0}}},
        ...
      ],
      ... any other top-level keys (test settings, seeds, timings) are kept in ``meta``
    }

``working_range`` is ``[lo, hi]`` in the feature's unit, or null (a non-causal feature, or a
causal one whose source value did not work). Extra keys of a feature are kept in its
``extra``. :func:`read_model` validates everything and names the bad field; asked for a task,
it refuses a model trained for another one.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import tempfile
from collections.abc import Mapping, Sequence
from typing import Any

from toolanalogy_reasoner.errors import ReasonerError

__all__ = [
    "KINDS",
    "SCHEMA_VERSION",
    "CausalModel",
    "FeatureRecord",
    "ModelFileError",
    "ModelTaskMismatchError",
    "feature_record",
    "read_model",
    "write_model",
]

SCHEMA_VERSION = 1
KINDS = ("geometric", "physical")
_FEATURE_KEYS = ("name", "kind", "unit", "causal", "effect", "p_value", "working_range",
                 "boundary_tools")
_TOP_KEYS = ("schema_version", "task", "source_tool", "suggester", "features")


class ModelFileError(ReasonerError, ValueError):
    """A causal model file is missing, unreadable or malformed."""


class ModelTaskMismatchError(ModelFileError):
    """A causal model file was trained for another task (or source tool)."""


def _finite(x: Any) -> float | None:
    if x is None:
        return None
    value = float(x)
    return value if math.isfinite(value) else None


@dataclasses.dataclass(frozen=True)
class FeatureRecord:
    """One feature's discovery result.

    Attributes:
        name: Feature name.
        kind: ``"geometric"`` or ``"physical"``.
        unit: Its unit (``"m"``, ``"rad"``, ``"m^2"``, ``"kg"``).
        causal: Whether discovery found it causal.
        effect: Largest change of success rate against the source (None if not tested).
        p_value: The causal test's p-value (None if not tested).
        working_range: ``(lo, hi)`` [unit] or None.
        boundary_tools: ``{"low": {"value", "slider"}, "high": {...}}`` or None.
        extra: Any other fields (kept on a round trip).
    """

    name: str
    kind: str
    unit: str
    causal: bool
    effect: float | None = None
    p_value: float | None = None
    working_range: tuple[float, float] | None = None
    boundary_tools: dict[str, Any] | None = None
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The record as written to the file."""
        out: dict[str, Any] = {
            "name": self.name, "kind": self.kind, "unit": self.unit, "causal": self.causal,
            "effect": _finite(self.effect), "p_value": _finite(self.p_value),
            "working_range": None if self.working_range is None else [
                float(self.working_range[0]), float(self.working_range[1])],
            "boundary_tools": _clean(self.boundary_tools),
        }
        for key, value in self.extra.items():
            if key not in out:
                out[key] = _clean(value)
        return out


@dataclasses.dataclass(frozen=True)
class CausalModel:
    """A task's causal model.

    Attributes:
        task: Task name (``"pull"``, ``"scoop"``, ``"reach"``).
        source_tool: The source tool's name.
        suggester: Which feature suggester proposed the features (``"offline"``, ``"vlm"``).
        features: The features' records, in the order they were tested.
        meta: Other top-level fields (test settings, seeds, timings).
    """

    task: str
    source_tool: str
    suggester: str
    features: tuple[FeatureRecord, ...]
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "features", tuple(self.features))
        names = [f.name for f in self.features]
        if len(set(names)) != len(names):
            raise ModelFileError(f"feature names repeat in the model: {names}")

    def feature(self, name: str) -> FeatureRecord:
        """The record of ``name``."""
        for rec in self.features:
            if rec.name == name:
                return rec
        raise ModelFileError(f"the model has no feature {name!r}; it has: "
                             f"{', '.join(f.name for f in self.features)}")

    @property
    def causal_features(self) -> tuple[FeatureRecord, ...]:
        """The causal features' records."""
        return tuple(f for f in self.features if f.causal)

    def working_ranges(self) -> dict[str, tuple[float, float] | None]:
        """``{causal feature: (lo, hi) or None}``."""
        return {f.name: f.working_range for f in self.causal_features}

    def to_json(self) -> dict[str, Any]:
        """The model as written to the file."""
        out: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "task": self.task,
                               "source_tool": self.source_tool, "suggester": self.suggester,
                               "features": [f.to_json() for f in self.features]}
        for key, value in self.meta.items():
            if key not in out:
                out[key] = _clean(value)
        return out

    @classmethod
    def from_json(cls, data: Any, *, origin: str = "the model") -> CausalModel:
        """Validate and build a model from parsed JSON (see the module docstring)."""
        if not isinstance(data, Mapping):
            raise ModelFileError(f"{origin} must be a JSON object, got "
                                 f"{type(data).__name__}")
        missing = [k for k in _TOP_KEYS if k not in data]
        if missing:
            raise ModelFileError(f"{origin} lacks the field(s) {missing}; write it with "
                                 "toolanalogy_reasoner.discovery.write_model or "
                                 "`toolanalogy train`")
        version = data["schema_version"]
        if version != SCHEMA_VERSION:
            raise ModelFileError(f"{origin} has schema_version {version!r}; this version "
                                 f"reads {SCHEMA_VERSION}. Retrain it with `toolanalogy train`")
        for key in ("task", "source_tool", "suggester"):
            if not isinstance(data[key], str) or not data[key]:
                raise ModelFileError(f"{origin}: {key!r} must be a non-empty string, got "
                                     f"{data[key]!r}")
        if not isinstance(data["features"], list):
            raise ModelFileError(f"{origin}: 'features' must be a list")
        records = [_record(f, i, origin) for i, f in enumerate(data["features"])]
        meta = {k: v for k, v in data.items() if k not in _TOP_KEYS}
        return cls(data["task"], data["source_tool"], data["suggester"], tuple(records), meta)


def _clean(value: Any) -> Any:
    """JSON-safe copy: tuples to lists, numpy scalars to Python, non-finite floats to None."""
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return _clean(value.tolist())
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    raise ModelFileError(f"cannot write {type(value).__name__} value {value!r} to a model "
                         "file; use numbers, strings, lists and dicts")


def _number(value: Any, where: str, *, nullable: bool = True) -> float | None:
    if value is None and nullable:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelFileError(f"{where} must be a number{' or null' if nullable else ''}, got "
                             f"{value!r}")
    if not math.isfinite(float(value)):
        raise ModelFileError(f"{where} must be finite, got {value!r}")
    return float(value)


def _record(data: Any, index: int, origin: str) -> FeatureRecord:
    where = f"{origin}: features[{index}]"
    if not isinstance(data, Mapping):
        raise ModelFileError(f"{where} must be an object")
    missing = [k for k in _FEATURE_KEYS if k not in data]
    if missing:
        raise ModelFileError(f"{where} ({data.get('name', '?')!r}) lacks {missing}")
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise ModelFileError(f"{where}: 'name' must be a non-empty string")
    where = f"{origin}: feature {name!r}"
    if data["kind"] not in KINDS:
        raise ModelFileError(f"{where}: kind must be one of {', '.join(KINDS)}, got "
                             f"{data['kind']!r}")
    if not isinstance(data["unit"], str):
        raise ModelFileError(f"{where}: unit must be a string, got {data['unit']!r}")
    if not isinstance(data["causal"], bool):
        raise ModelFileError(f"{where}: causal must be true or false, got {data['causal']!r}")
    effect = _number(data["effect"], f"{where}: effect")
    p_value = _number(data["p_value"], f"{where}: p_value")
    if p_value is not None and not 0.0 <= p_value <= 1.0:
        raise ModelFileError(f"{where}: p_value must be in [0, 1], got {p_value}")
    rng = data["working_range"]
    working: tuple[float, float] | None = None
    if rng is not None:
        if not isinstance(rng, Sequence) or isinstance(rng, str) or len(rng) != 2:
            raise ModelFileError(f"{where}: working_range must be [lo, hi] or null, got "
                                 f"{rng!r}")
        lo = _number(rng[0], f"{where}: working_range[0]", nullable=False)
        hi = _number(rng[1], f"{where}: working_range[1]", nullable=False)
        assert lo is not None and hi is not None
        if lo > hi:
            raise ModelFileError(f"{where}: working_range [{lo}, {hi}] has lo > hi")
        working = (lo, hi)
    boundary = data["boundary_tools"]
    if boundary is not None and not isinstance(boundary, Mapping):
        raise ModelFileError(f"{where}: boundary_tools must be an object or null")
    extra = {k: v for k, v in data.items() if k not in _FEATURE_KEYS}
    return FeatureRecord(name, data["kind"], data["unit"], data["causal"], effect, p_value,
                         working, None if boundary is None else dict(boundary), extra)


def feature_record(curve: Any, test: Any = None, wrange: Any = None, *,
                   extra: Mapping[str, Any] | None = None) -> FeatureRecord:
    """The record of one feature from its curve, causal test and working range.

    Args:
        curve: The feature's :class:`~toolanalogy_reasoner.discovery.SuccessCurve`.
        test: Its :class:`~toolanalogy_reasoner.discovery.CausalTest` (None: not tested, so
            not causal).
        wrange: Its :class:`~toolanalogy_reasoner.discovery.WorkingRange` or None. Only
            causal features get one in the record.
        extra: More fields to keep (e.g. ``{"source_value": ..., "range": [...]}``).
    """
    causal = bool(test.causal) if test is not None else False
    fields: dict[str, Any] = {"source_value": float(curve.source_value),
                              "values": [float(v) for v in curve.values],
                              "success_rates": [None if math.isnan(r) else float(r)
                                                for r in curve.rates]}
    if wrange is not None and causal:
        fields["range_open"] = [bool(wrange.low_open), bool(wrange.high_open)]
    fields.update(dict(extra or {}))
    return FeatureRecord(
        name=curve.feature, kind=curve.kind, unit=curve.unit, causal=causal,
        effect=None if test is None else float(test.effect),
        p_value=None if test is None else float(test.p_value),
        working_range=(float(wrange.lo), float(wrange.hi)) if (wrange is not None and causal)
        else None,
        boundary_tools=wrange.boundary_tools if (wrange is not None and causal) else None,
        extra=fields)


def write_model(model: CausalModel, path: str | os.PathLike[str]) -> pathlib.Path:
    """Write ``model`` to ``path`` atomically (a temporary file, then a rename)."""
    target = pathlib.Path(path)
    text = json.dumps(model.to_json(), indent=2, allow_nan=False) + "\n"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, target)
    except OSError as exc:
        raise ModelFileError(f"cannot write the model to {target}: {exc}; check the directory "
                             "exists and is writable") from exc
    return target


def read_model(path: str | os.PathLike[str], *, task: str | None = None,
               source_tool: str | None = None) -> CausalModel:
    """Read and validate a model file.

    Args:
        path: The ``model.json``.
        task: If given, the task the model must be for.
        source_tool: If given, the source tool it must be for.

    Raises:
        ModelFileError: The file is missing, not JSON, or malformed (the message names the
            field).
        ModelTaskMismatchError: It was trained for another task or source tool; the message
            names both and the command that makes the right one.
    """
    p = pathlib.Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        hint = f" --task {task}" if task else ""
        raise ModelFileError(f"no model file at {p}; make one with `toolanalogy train{hint} "
                             f"--out {p}`") from None
    except OSError as exc:
        raise ModelFileError(f"cannot read the model file {p}: {exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{p} is not valid JSON (line {exc.lineno}, column {exc.colno}: "
                             f"{exc.msg}); retrain it with `toolanalogy train`") from None
    model = CausalModel.from_json(data, origin=str(p))
    if task is not None and model.task != task:
        raise ModelTaskMismatchError(
            f"{p} is a causal model for task {model.task!r}, not {task!r}; pass a model "
            f"trained for {task!r} (`toolanalogy train --task {task} --out model_{task}.json`)"
            f" or select with --task {model.task}")
    if source_tool is not None and model.source_tool != source_tool:
        raise ModelTaskMismatchError(
            f"{p} was discovered with source tool {model.source_tool!r}, not "
            f"{source_tool!r}; retrain with the source tool you mean to use")
    return model
