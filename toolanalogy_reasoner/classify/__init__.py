"""Classifiers that decide whether a novel object can stand in for the source tool.

* :mod:`~toolanalogy_reasoner.classify.chamfer`: fit the source tool's causal edit sliders to
  the object's point cloud by Chamfer distance (the paper's classifier).
* :mod:`~toolanalogy_reasoner.classify.vlm_boundary`: ask a VLM whether the object lies between
  each causal feature's boundary tools (the paper's second opinion for hollow objects).
* :mod:`~toolanalogy_reasoner.classify.decision`: the one place where values become a verdict:
  estimate types, the working-range rule and the explanation text.

Submodules are imported on first use, so ``import toolanalogy_reasoner.classify`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

_CHAMFER = "toolanalogy_reasoner.classify.chamfer"
_DECISION = "toolanalogy_reasoner.classify.decision"
_LAZY = {
    "ChamferClassifier": _CHAMFER,
    "Classification": _CHAMFER,
    "ClassificationError": _CHAMFER,
    "FitConfig": _CHAMFER,
    "FitResult": _CHAMFER,
    "Decision": _DECISION,
    "DecisionRule": _DECISION,
    "LowerBound": _DECISION,
    "Measured": _DECISION,
    "Violation": _DECISION,
    "WorkingRangeRule": _DECISION,
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


__all__ = sorted(_LAZY)
