"""One method's row of ``results.json``: its accuracy over seeds, or why it did not run."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner.benchmark.metrics import mean_std

__all__ = ["STATUS_NOT_RUN", "STATUS_OK", "MethodRow"]

STATUS_OK, STATUS_NOT_RUN = "ok", "not run"
_NO_SUITABLE = ("the simulated ground truth has no suitable object for this task, so top-n "
                "accuracy is undefined (n = 0)")


@dataclasses.dataclass(frozen=True)
class MethodRow:
    """A method's result on one task.

    Attributes:
        status: ``"ok"`` or ``"not run"``.
        top_n_accuracy: Mean top-n accuracy over the placement seeds (None when not run).
        std: Its population standard deviation over the seeds (None when not run).
        reason: Why it did not run (empty when it did).
        seconds: Mean time of one ranking call [s] (for Ours: its per-object times summed).
        seconds_per_object: Mean classification time per object [s] (None when not run).
        seconds_per_object_std: Its standard deviation [s] (ok rows only).
        label: What ran, in words.
        baseline: The name it was asked for (``"dino"``).
        method: The method that ran (``"visual_stand_in"`` when DINO fell back to it).
        per_seed: Top-n accuracy per seed (None when not run).
        privileged: It used information a deployed robot does not have (ok rows only).
    """

    status: str
    top_n_accuracy: float | None
    std: float | None
    reason: str
    seconds: float
    seconds_per_object: float | None
    label: str
    baseline: str
    method: str
    per_seed: tuple[float, ...] | None
    seconds_per_object_std: float | None = None
    privileged: bool = False

    @classmethod
    def ok(cls, per_seed: Sequence[float], *, label: str, seconds: Sequence[float],
           per_object: Sequence[float], baseline: str, method: str,
           privileged: bool = False) -> MethodRow:
        """A row of a method that ranked on every seed."""
        mean, std = mean_std(per_seed)
        obj_mean, obj_std = mean_std(per_object) if len(per_object) else (None, None)
        return cls(STATUS_OK, mean, std, "", float(np.mean(seconds)) if len(seconds) else 0.0,
                   obj_mean, label, baseline, method, tuple(float(v) for v in per_seed),
                   obj_std, privileged)

    @classmethod
    def not_run(cls, reason: str, *, label: str = "", seconds: float = 0.0, baseline: str,
                method: str) -> MethodRow:
        """A row of a method that could not run; no numbers."""
        return cls(STATUS_NOT_RUN, None, None, reason, seconds, None, label, baseline, method,
                   None)

    @classmethod
    def no_suitable(cls, label: str, baseline: str, method: str,
                    seconds: Sequence[float]) -> MethodRow:
        """A row for a task whose ground truth has no suitable object (n = 0)."""
        return cls.not_run(_NO_SUITABLE, label=label,
                           seconds=float(np.mean(seconds)) if len(seconds) else 0.0,
                           baseline=baseline, method=method)

    def to_json(self) -> dict[str, Any]:
        """The row as ``results.json`` writes it (the same keys in the same order as ever)."""
        if self.status != STATUS_OK:
            return {"top_n_accuracy": None, "std": None, "status": self.status,
                    "reason": self.reason, "seconds": self.seconds, "seconds_per_object": None,
                    "label": self.label, "baseline": self.baseline, "method": self.method,
                    "per_seed": None}
        return {"top_n_accuracy": self.top_n_accuracy, "std": self.std, "status": self.status,
                "reason": "", "seconds": self.seconds,
                "seconds_per_object": self.seconds_per_object,
                "seconds_per_object_std": self.seconds_per_object_std, "label": self.label,
                "baseline": self.baseline, "method": self.method,
                "per_seed": list(self.per_seed or ()), "privileged": self.privileged}
