"""The one conversion of results to JSON types, used by the store, the baselines and the bench.

``toolanalogy_envs`` keeps its own small copy (``rollout._jsonable``) because the envs package
never imports the reasoner.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["finite_or_none", "jsonable"]


def jsonable(value: Any, *, strict: bool = False, finite: bool = False) -> Any:
    """``value`` with JSON types only: mappings become dicts with string keys, tuples and lists
    lists, numpy arrays nested lists, numpy scalars Python numbers and dataclasses dicts.

    Args:
        value: What to convert.
        strict: Raise TypeError for anything that is not JSON after the conversion (the store
            refuses such metrics); otherwise leave it as it is (dataclasses are then converted).
        finite: Turn NaN and infinite floats into None (``json.dumps(allow_nan=False)`` then
            accepts the result).

    Raises:
        TypeError: ``strict`` and a value of another type.
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v, strict=strict, finite=finite) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v, strict=strict, finite=finite) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist(), strict=strict, finite=finite)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and finite and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if strict:
        raise TypeError(f"{type(value).__name__} value {value!r} is not JSON-serialisable")
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return jsonable(dataclasses.asdict(value), finite=finite)
    return value


def finite_or_none(value: float) -> float | None:
    """``float(value)``, or None when it is NaN or infinite."""
    return float(value) if math.isfinite(value) else None
