"""The tool-geometry observation: what a policy is told about the shape of the tool it holds.

With ``gym.make(env_id, tool_points=n)`` (n > 0) the state observation ends with a vector
that depends only on the episode's tool, so a policy trained over a tool distribution can tell
the tools apart. All of it is in the tool frame's axes with the ``grasp`` keypoint as origin
(where the hand holds the tool, wherever the mesh file put its origin):

======  ===============================================================  ====
size    meaning                                                          unit
======  ===============================================================  ====
3       ``contact`` keypoint minus ``grasp``                             m
3       bounding box minimum corner minus ``grasp``                      m
3       bounding box maximum corner minus ``grasp``                      m
3 n     n surface points minus ``grasp``, farthest-point order            m
======  ===============================================================  ====

The points are a farthest-point subset of the skills' deterministic surface samples
(:func:`~toolanalogy_envs.skills.geometry.tool_surface_points`), starting from the sample
nearest ``grasp``: the same tool always gives the same vector, point for point, and the first
points spread over the whole tool (the first 8 of 64 already outline it). The tool pose in the
state observation carries the vector into the world.
"""

from __future__ import annotations

import numpy as np

from toolanalogy_envs.tool import Tool

__all__ = ["TOOL_FEATURE_HEADER", "farthest_points", "tool_geometry"]

TOOL_FEATURE_HEADER = 9  # entries before the points: contact, bounding box min and max
_CACHE: dict[tuple[str, int], np.ndarray] = {}
_CACHE_LIMIT = 256


def farthest_points(points: np.ndarray, n: int, start: int = 0) -> np.ndarray:
    """Indices (n,) of a farthest-point subset of ``points`` (m, 3), beginning at ``start``.

    Each next point is the one farthest from those already chosen (ties: the lowest index),
    so the result is deterministic. With n > m the indices repeat cyclically.
    """
    m = len(points)
    if n >= m:
        return np.resize(np.arange(m), n)
    chosen = np.empty(n, dtype=np.int64)
    chosen[0] = start
    dist = np.sum((points - points[start]) ** 2, axis=1)
    for i in range(1, n):
        chosen[i] = int(np.argmax(dist))
        np.minimum(dist, np.sum((points - points[chosen[i]]) ** 2, axis=1), out=dist)
    return chosen


def tool_geometry(tool: Tool, n_points: int) -> np.ndarray:
    """The tool-geometry vector (9 + 3 n_points,) [m] of ``tool`` (see the module docstring).

    Cached per tool content hash; the returned array is read-only.
    """
    key = (tool.content_hash, int(n_points))
    cached = _CACHE.get(key)
    if cached is not None:
        return cached
    from toolanalogy_envs.skills.geometry import tool_surface_points

    grasp = np.asarray(tool.keypoints["grasp"], dtype=float)
    samples = tool_surface_points(tool)
    start = int(np.argmin(np.sum((samples - grasp) ** 2, axis=1)))
    points = samples[farthest_points(samples, int(n_points), start)] - grasp
    lo, hi = np.asarray(tool.mesh.bounds, dtype=float)
    vector = np.concatenate([tool.keypoints["contact"] - grasp, lo - grasp, hi - grasp,
                             points.ravel()])
    vector.setflags(write=False)
    if len(_CACHE) >= _CACHE_LIMIT:
        _CACHE.clear()
    _CACHE[key] = vector
    return vector
