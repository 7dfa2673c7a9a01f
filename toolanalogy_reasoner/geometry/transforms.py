"""Rigid transforms (4, 4) and the alignment modes (``"se3"``, ``"se2z"``)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from toolanalogy_reasoner.geometry.chamfer import GeometryError

__all__ = ["MODES", "FixedZ", "apply_transform", "invert", "rotation_z"]

MODES = ("se3", "se2z")


def apply_transform(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``R @ p + t`` for each row p of ``points`` (n, 3)."""
    t = np.asarray(transform, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ t[:3, :3].T + t[:3, 3]


def invert(transform: np.ndarray) -> np.ndarray:
    """The inverse of a rigid (4, 4) transform."""
    t = np.asarray(transform, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def rotation_z(yaw: float) -> np.ndarray:
    """Rotation (3, 3) by ``yaw`` [rad] about z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _check_mode(mode: str) -> str:
    if mode not in MODES:
        raise GeometryError(f"unknown alignment mode {mode!r}; use one of {', '.join(MODES)}")
    return mode


FixedZ = float | Callable[[np.ndarray], float] | None
"""A pinned vertical translation [m]: a number, or a function of the rotation (3, 3) (the
lowest point of a tilted model depends on the tilt), or None for a free one."""


def _fixed_z(fixed_z: FixedZ, rot: np.ndarray, mode: str) -> float | None:
    if fixed_z is None:
        return None
    if mode != "se2z":
        raise GeometryError("fixed_z pins the vertical translation of a table-top object; it "
                            "needs mode='se2z'")
    value = float(fixed_z(rot)) if callable(fixed_z) else float(fixed_z)
    if not math.isfinite(value):
        raise GeometryError(f"fixed_z must be finite, got {value}")
    return value


def _homogeneous(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = trans
    return out

