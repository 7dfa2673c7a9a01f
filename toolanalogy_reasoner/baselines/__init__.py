"""Tool-selection baselines behind one interface, for the benchmark against the reasoner.

Every baseline ranks a task's candidate objects given the source tool and a placement seed::

    from toolanalogy_reasoner.baselines import make_baseline

    ranking = make_baseline("dino").rank("pull", candidates, source, seed=0)
    ranking.status, ranking.label, ranking.order, ranking.scores, ranking.seconds

========== ================================== =================================================
name       what                               runs without extras?
========== ================================== =================================================
vlm_rgb    VLM ranking from images, 10 votes  "not run" without an endpoint
vlm_tobj   the same plus mesh geometry        "not run" without an endpoint
dino       DINOv2/v3 similarity of renders    stand-in descriptor without weights
                                              (method ``visual_stand_in``)
magic      MAGIC-style keypoint matching at   stand-in patch features without weights
           one metric scale                   (method ``magic_stand_in``); "not run" on
                                              reach (no keypoints)
cotdet     CoTDet-style affordance scores     "not run" without an endpoint (no detector)
gt_object  simulated success rate (privileged) always (runs rollouts)
========== ================================== =================================================

A baseline that cannot run returns ``status="not run"`` with a reason and no numbers; see
:mod:`~toolanalogy_reasoner.baselines.base` for the contract. Renders show every tool in its
own colours and materials (:mod:`toolanalogy_envs.objects.appearance`).
"""

from __future__ import annotations

from typing import Any

from toolanalogy_reasoner.baselines.base import (
    STATUS_NOT_RUN,
    STATUS_OK,
    Baseline,
    BaselineError,
    BaselineUnavailable,
    Ranking,
    baseline_task,
    resolve_candidates,
)
from toolanalogy_reasoner.baselines.cotdet import CoTDetBaseline
from toolanalogy_reasoner.baselines.dino import (
    DinoBackbone,
    DinoBaseline,
    StandInDescriptor,
    WeightsNotFoundError,
    load_dino,
)
from toolanalogy_reasoner.baselines.gt_object import GTObjectBaseline
from toolanalogy_reasoner.baselines.magic import KeypointTransfer, MagicBaseline, TopView
from toolanalogy_reasoner.baselines.render import RenderError
from toolanalogy_reasoner.baselines.vlm_rank import VLMRankBaseline

__all__ = [
    "BASELINE_NAMES",
    "STATUS_NOT_RUN",
    "STATUS_OK",
    "Baseline",
    "BaselineError",
    "BaselineUnavailable",
    "CoTDetBaseline",
    "DinoBackbone",
    "DinoBaseline",
    "GTObjectBaseline",
    "KeypointTransfer",
    "MagicBaseline",
    "Ranking",
    "RenderError",
    "StandInDescriptor",
    "TopView",
    "VLMRankBaseline",
    "WeightsNotFoundError",
    "baseline_task",
    "load_dino",
    "make_baseline",
    "resolve_candidates",
]

#: Names accepted by :func:`make_baseline`, in the column order of the paper's table.
BASELINE_NAMES = ("vlm_rgb", "vlm_tobj", "dino", "magic", "cotdet", "gt_object")


def make_baseline(name: str, **kwargs: Any) -> Baseline:
    """A baseline by name (see :data:`BASELINE_NAMES`), with its constructor's options.

    Raises:
        BaselineError: An unknown name; the message lists the valid ones.
    """
    if name == "vlm_rgb":
        return VLMRankBaseline("rgb", **kwargs)
    if name == "vlm_tobj":
        return VLMRankBaseline("tobj", **kwargs)
    factories = {"dino": DinoBaseline, "magic": MagicBaseline, "cotdet": CoTDetBaseline,
                 "gt_object": GTObjectBaseline}
    if name not in factories:
        raise BaselineError(f"unknown baseline {name!r}; valid: {', '.join(BASELINE_NAMES)}")
    return factories[name](**kwargs)
