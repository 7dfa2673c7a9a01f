"""CoTDet-style affordance scoring, with an LLM only.

CoTDet (Tang et al. 2023) detects the objects in an image that afford a task: a large language
model reasons, chain-of-thought, about which everyday objects people would use and which
visual features make them usable, and a detector trained on COCO-Tasks uses those rationales
to score the objects it finds. Neither the trained detector nor COCO-Tasks is available here.

So :class:`CoTDetBaseline` is honest about what it can do:

* **Without a VLM endpoint** it reports ``"not run"``, naming what is missing.
* **With one** (``TOOLANALOGY_VLM_BASE_URL`` and ``TOOLANALOGY_VLM_MODEL``) it runs the
  reasoning half alone, labelled ``"CoTDet-style (LLM reasoning only, no detector)"``: one
  prompt (ours) walks the model through the same chain (objects people would use, then the
  visual affordance cues they share, then how well each captioned candidate shows those cues)
  and asks for a confidence in [0, 1] per candidate, which is its score. By default one reply
  at temperature 0 (CoTDet is deterministic); with ``votes > 1`` the confidences are averaged.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner.baselines.base import (
    Baseline,
    BaselineError,
    BaselineUnavailable,
    Ranking,
)
from toolanalogy_reasoner.baselines.vlm_rank import default_images, normalise_name
from toolanalogy_reasoner.suggest.prompts import TASK_PROMPTS
from toolanalogy_reasoner.vlm import (
    EndpointNotConfiguredError,
    VLMClient,
    VLMError,
    chat_messages,
)

__all__ = ["COTDET_SCHEMA", "CoTDetBaseline", "SYSTEM_PROMPT", "confidence_problems",
           "cotdet_prompt", "parse_confidences"]

LABEL = "CoTDet-style (LLM reasoning only, no detector)"

SYSTEM_PROMPT = (
    "You find objects that afford a task. You reason in steps: first which everyday objects "
    "people would pick for the task and why, then which visible features (parts, shapes, "
    "sizes) make those objects work, and last how clearly each object in the picture shows "
    "those features. You answer with exactly one fenced ```json block in the requested "
    "format."
)

COTDET_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["confidence"],
    "properties": {
        "typical_objects": {"type": "array", "items": {"type": "string"}},
        "affordance_cues": {"type": "array", "items": {"type": "string"}},
        "confidence": {"type": "object", "additional": {"type": "number"}},
    },
}


def cotdet_prompt(task: str, names: Sequence[str]) -> str:
    """The chain-of-thought affordance question for a canonical task name."""
    tp = TASK_PROMPTS[task]
    listed = "\n".join(f"- {n}" for n in names)
    return "\n\n".join([
        f"Task for {tp.robot}: {tp.goal}",
        f"How the object is used: {tp.controller}",
        "The first image shows the task scene; the second shows the candidate objects, each "
        f"captioned with its name:\n{listed}",
        "Step 1: name the everyday objects people would normally use for this task, and say "
        "why each works. Step 2: from those reasons, list the visual affordance cues an object "
        "needs for the task. Step 3: for every candidate, rate from 0 to 1 how confidently it "
        "shows those cues, i.e. how likely it affords the task.",
        'Reply with one fenced ```json block {"typical_objects": [...], "affordance_cues": '
        '[...], "confidence": {"<candidate name>": <number from 0 to 1>, ...}} that rates '
        "every listed candidate, with the names exactly as listed.",
    ])


def parse_confidences(value: Any, names: Sequence[str]) -> tuple[dict[str, float], list[str]]:
    """``({name: confidence}, problems)`` of a reply; usable only without problems."""
    lookup = {normalise_name(n): n for n in names}
    raw = value.get("confidence") if isinstance(value, Mapping) else None
    if not isinstance(raw, Mapping):
        return {}, ["'confidence' must be an object mapping candidate names to numbers"]
    out: dict[str, float] = {}
    seen: set[str] = set()
    problems = []
    for key, conf in raw.items():
        name = lookup.get(normalise_name(key))
        if name is None:
            problems.append(f"{key!r} is not one of the candidates {list(names)}")
            continue
        if name in seen:
            problems.append(f"{name!r} is rated twice")
            continue
        seen.add(name)
        if isinstance(conf, bool) or not isinstance(conf, (int, float)) or not (
                0.0 <= conf <= 1.0):
            problems.append(f"the confidence of {name!r} must be a number in [0, 1], got {conf!r}")
        else:
            out[name] = float(conf)
    missing = [n for n in names if n not in seen]
    if missing:
        problems.append(f"no confidence for {missing}")
    return out, problems


def confidence_problems(names: Sequence[str]) -> Callable[[Any], list[str]]:
    """A reply check for :meth:`VLMClient.complete`."""
    return lambda value: parse_confidences(value, names)[1]


class CoTDetBaseline(Baseline):
    """CoTDet-style scores from an LLM's affordance reasoning (see the module docstring).

    Args:
        client: A VLM client; default from the environment ("not run" without one).
        votes: Replies averaged.
        temperature: Sampling temperature.
        images: Image provider, as for
            :class:`~toolanalogy_reasoner.baselines.vlm_rank.VLMRankBaseline`.
        environ: Environment mapping read for the endpoint (tests).
    """

    method = "cotdet"
    title = "CoTDet"

    def __init__(self, *, client: Any = None, votes: int = 1, temperature: float = 0.0,
                 images: Callable[..., Mapping[str, Any]] | None = None,
                 environ: Mapping[str, str] | None = None) -> None:
        if isinstance(votes, bool) or not isinstance(votes, int) or votes < 1:
            raise BaselineError(f"votes must be a positive int, got {votes!r}")
        self._client = client
        self.votes = votes
        self.temperature = float(temperature)
        self._images = images or default_images
        self._environ = environ

    def _rank(self, task: str, candidates: list[Any], source: Any, *, seed: int) -> Ranking:
        client = self._client
        if client is None:
            try:
                client = self._client = VLMClient.from_env(self._environ)
            except EndpointNotConfiguredError as exc:
                raise BaselineUnavailable(
                    "CoTDet needs its detector trained on COCO-Tasks, which is not available "
                    "here, and an LLM for its rationales; no endpoint is configured either, so "
                    f"not even the LLM-only approximation can run ({exc})",
                    label="CoTDet") from exc
        names = [t.name for t in candidates]
        images = self._images(task, candidates, source, seed)
        messages = chat_messages(SYSTEM_PROMPT, [cotdet_prompt(task, names),
                                                 images["task_png"], images["lineup_png"]])
        try:
            completion = client.complete(messages, n=self.votes, temperature=self.temperature,
                                         schema=COTDET_SCHEMA, check=confidence_problems(names))
        except VLMError as exc:
            raise BaselineUnavailable(f"the LLM endpoint did not deliver valid affordance "
                                      f"scores: {exc}", label=LABEL) from exc
        rated = [parse_confidences(v, names)[0] for v in completion.values]
        scores = {n: float(np.mean([r[n] for r in rated])) for n in names}
        model = str(getattr(client, "model", "model"))
        details = {"model": model, "votes": rated,
                   "affordance_cues": [v.get("affordance_cues", []) for v in completion.values],
                   "typical_objects": [v.get("typical_objects", []) for v in completion.values],
                   "replies": [{"text": r.text, "ok": r.ok, "error": r.error}
                               for r in completion.records]}
        return Ranking.from_scores(self.method, scores, label=f"{LABEL}, {model}",
                                   details=details)
