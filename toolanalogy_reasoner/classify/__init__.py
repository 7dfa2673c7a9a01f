"""Classifiers that decide whether a novel object can stand in for the source tool.

* :mod:`~toolanalogy_reasoner.classify.chamfer`: fit the source tool's causal edit sliders to
  the object's point cloud by Chamfer distance, then check the inferred feature values against
  their working ranges (the paper's classifier).

Submodules are imported on first use, so ``import toolanalogy_reasoner.classify`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "ChamferClassifier": "toolanalogy_reasoner.classify.chamfer",
    "Classification": "toolanalogy_reasoner.classify.chamfer",
    "ClassificationError": "toolanalogy_reasoner.classify.chamfer",
    "FitConfig": "toolanalogy_reasoner.classify.chamfer",
    "FitResult": "toolanalogy_reasoner.classify.chamfer",
    "Violation": "toolanalogy_reasoner.classify.chamfer",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


__all__ = sorted(_LAZY)
