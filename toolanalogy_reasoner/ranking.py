"""The one ranking rule of tool selection, shared by ``toolanalogy select`` and the benchmark.

Candidates the classifier calls suitable come first. Within each group the larger working-range
margin comes first (the margin is the classifier's ``score``: how far, in units of each range's
width, the closest inferred causal value sits inside its range; negative outside). An unbounded
margin (``+inf``: nothing was checked against a finite boundary) ranks first in its group; a
missing margin (``NaN``) or ``-inf`` ranks last in its group. Ties go by name, so the order is
deterministic.

:func:`rank_candidates` takes the pipeline's
:class:`~toolanalogy_reasoner.pipeline.CandidateReport` objects or plain mappings with the keys
``suitable``, ``score`` and ``name`` (the benchmark's compact reports), so both sort the same way.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

__all__ = ["rank_candidates", "rank_key"]

R = TypeVar("R")


def rank_key(suitable: bool, score: float, name: str) -> tuple[bool, float, str]:
    """The sort key of one candidate (smaller sorts first).

    Args:
        suitable: The classifier's verdict.
        score: The working-range margin (dimensionless; ``+inf`` unbounded, ``NaN`` unknown).
        name: The candidate's name (the tie-break).

    Returns:
        ``(not suitable, -margin, name)`` with ``+inf`` kept first and ``NaN``/``-inf`` last.
    """
    value = float(score)
    if math.isnan(value):
        value = -math.inf
    return (not bool(suitable), -value, str(name))


def _field(report: Any, key: str) -> Any:
    return report[key] if isinstance(report, Mapping) else getattr(report, key)


def rank_candidates(reports: Iterable[R]) -> list[R]:
    """Sort candidate reports best first (see the module docstring for the rule).

    Args:
        reports: Objects with ``suitable``, ``score`` and ``name`` attributes, or mappings
            with those keys.

    Returns:
        A new list, best candidate first.
    """
    return sorted(reports, key=lambda r: rank_key(_field(r, "suitable"), _field(r, "score"),
                                                  _field(r, "name")))
