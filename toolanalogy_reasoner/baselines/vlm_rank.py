"""VLM ranking: ask a vision-language model to rank the candidates, ten times, and aggregate.

Two variants, as in the paper's baselines:

* ``mode="rgb"`` (method ``vlm_rgb``): the model sees an image of the task scene with the
  source tool and a captioned lineup of the candidates, the task and how the robot's skill
  uses a tool, and ranks the candidates from most to least likely to work.
* ``mode="tobj"`` (method ``vlm_tobj``): the same plus a geometry summary of the source's and
  every candidate's mesh: bounding-box dimensions in the tool frame and in the scene's world
  frame at the seed's placement, and vertex and face counts.

The prompts are ours (:data:`SYSTEM_PROMPT`, :func:`user_prompt`); they ask what the paper's
ask. The model is sampled ``votes = 10`` times at temperature 1.0. Every reply must hold one
JSON object ``{"tool_ranking": [name, ...]}`` (items may also be ``{"name": ...}``) naming only
listed candidates, each at most once; a reply that breaks this is rejected and asked again by
the client (:class:`~toolanalogy_reasoner.vlm.VLMClient`), never repaired. Candidates a reply
leaves out share the places after the ones it ranks.

Vote aggregation (``aggregation=``):

* ``"borda"`` (default): deterministic Borda count. A ranking of n candidates gives n-1 points
  to its first, n-2 to its second, ... 0 to its last; candidates it leaves out split the
  points of the places left. A candidate's score is its points over the maximum
  (votes x (n-1)), in [0, 1]. Ties go to the candidate ranked first more often, then by name.
  Every vote counts, so the result does not hinge on one repeated ranking.
* ``"mode"``: the ranking returned most often (ties: the earliest of them); candidates it
  leaves out follow in Borda order.
* ``"llm"``: as the paper, a second model call is shown all the votes and asked for the most
  common ranking (our own prompt, :data:`AGGREGATE_SYSTEM_PROMPT`); its reply is checked like
  a vote.

For ``"mode"`` and ``"llm"`` the score of the candidate at place i is (n-1-i)/(n-1). The Borda
scores are always kept in the ranking's details, with every vote and every raw reply.

Without an endpoint (see :mod:`~toolanalogy_reasoner.vlm.client`: ``TOOLANALOGY_VLM_BASE_URL``
and ``TOOLANALOGY_VLM_MODEL``) or if it keeps failing, the ranking is ``"not run"`` with the
reason; no number is made up.
"""

from __future__ import annotations

import collections
import json
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner.baselines.base import (
    Baseline,
    BaselineError,
    BaselineUnavailable,
    Ranking,
)
from toolanalogy_reasoner.baselines.render import (
    lineup_image,
    render_task_image,
    render_tool_views,
)
from toolanalogy_reasoner.suggest.prompts import TASK_PROMPTS
from toolanalogy_reasoner.vlm import (
    EndpointNotConfiguredError,
    VLMClient,
    VLMError,
    chat_messages,
    encode_png,
)

__all__ = [
    "AGGREGATE_SYSTEM_PROMPT",
    "AGGREGATIONS",
    "RANKING_SCHEMA",
    "SYSTEM_PROMPT",
    "VLMRankBaseline",
    "aggregate_prompt",
    "borda_scores",
    "default_images",
    "geometry_summary",
    "modal_ranking",
    "normalise_name",
    "parse_ranking",
    "ranking_problems",
    "user_prompt",
]

AGGREGATIONS = ("borda", "mode", "llm")

#: The JSON every ranking reply must have (checked by the client; see ``json_extract``).
RANKING_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["tool_ranking"],
    "properties": {"tool_ranking": {"type": "array", "min_items": 1,
                                    "items": {"type": ["string", "object"]}}},
}

SYSTEM_PROMPT = (
    "You advise a robot that has to improvise with whatever objects are at hand. It has a "
    "fixed skill that was written for one particular tool. For each object you are shown, "
    "you judge how likely the same skill, run with that object in the tool's place, is to "
    "finish the task, thinking about the robot's gripper and strength as well as the "
    "object's shape. You answer with exactly one fenced ```json block in the requested "
    "format, followed by a short reason for each object."
)

AGGREGATE_SYSTEM_PROMPT = (
    "You count votes. Several answers to the same question each ranked the same set of "
    "objects. You report the single ranking that occurs most often among them, copied "
    "exactly; if no ranking occurs more than once, you report the one that agrees best with "
    "all the others. You answer with exactly one fenced ```json block in the same format as "
    "the answers and nothing else."
)


# ----------------------------------------------------------------------------- names
def normalise_name(name: str) -> str:
    """Lower case, with runs of spaces, hyphens and underscores made one underscore."""
    return re.sub(r"[\s_\-]+", "_", str(name).strip().lower()).strip("_")


def parse_ranking(value: Any, names: Sequence[str]) -> tuple[list[str], list[str]]:
    """The candidate names a reply ranks, and what is wrong with it.

    Args:
        value: The reply's parsed JSON.
        names: The candidates' exact names.

    Returns:
        ``(ranked names, problems)``: names in the reply's order (matched case- and
        separator-insensitively), and problem strings (unknown names, repeats, items
        without a name); the ranking is usable only when there are no problems.
    """
    lookup = {normalise_name(n): n for n in names}
    items = value.get("tool_ranking") if isinstance(value, Mapping) else None
    if not isinstance(items, list) or not items:
        return [], ["'tool_ranking' must be a non-empty list of candidate names"]
    ranked: list[str] = []
    problems: list[str] = []
    for i, item in enumerate(items):
        raw = item.get("name") if isinstance(item, Mapping) else item
        if not isinstance(raw, str) or not raw.strip():
            problems.append(f"tool_ranking[{i}] has no name")
            continue
        name = lookup.get(normalise_name(raw))
        if name is None:
            problems.append(f"tool_ranking[{i}] {raw!r} is not one of the candidates "
                            f"{list(names)}")
        elif name in ranked:
            problems.append(f"tool_ranking[{i}] repeats {name!r}")
        else:
            ranked.append(name)
    return ranked, problems


def ranking_problems(names: Sequence[str]) -> Callable[[Any], list[str]]:
    """A reply check for :meth:`VLMClient.complete` (returns the problems of a reply)."""
    return lambda value: parse_ranking(value, names)[1]


# ----------------------------------------------------------------------------- aggregation
def borda_scores(votes: Sequence[Sequence[str]], names: Sequence[str]) -> dict[str, float]:
    """Normalised Borda scores in [0, 1] (see the module docstring).

    Args:
        votes: Rankings, each a list of distinct candidate names (possibly partial).
        names: All candidates.
    """
    n = len(names)
    if not votes:
        raise BaselineError("Borda count needs at least one vote")
    if n == 1:
        return {names[0]: 1.0}
    points = dict.fromkeys(names, 0.0)
    for vote in votes:
        for place, name in enumerate(vote):
            points[name] += n - 1 - place
        left = [nm for nm in names if nm not in vote]
        if left:
            share = sum(n - 1 - p for p in range(len(vote), n)) / len(left)
            for name in left:
                points[name] += share
    top = len(votes) * (n - 1)
    return {name: points[name] / top for name in names}


def _first_places(votes: Sequence[Sequence[str]]) -> collections.Counter:
    return collections.Counter(v[0] for v in votes if v)


def _complete(order: Sequence[str], names: Sequence[str], borda: Mapping[str, float],
              firsts: Mapping[str, int]) -> list[str]:
    """``order`` followed by the candidates it leaves out, in Borda order."""
    rest = sorted((n for n in names if n not in order),
                  key=lambda n: (-borda[n], -firsts.get(n, 0), n))
    return [*order, *rest]


def modal_ranking(votes: Sequence[Sequence[str]]) -> tuple[list[str], int]:
    """The ranking given most often (the earliest among equals) and how often it was given."""
    if not votes:
        raise BaselineError("the modal ranking needs at least one vote")
    counts = collections.Counter(tuple(v) for v in votes)
    best = max(counts.values())
    for vote in votes:
        if counts[tuple(vote)] == best:
            return list(vote), best
    raise AssertionError("unreachable")


def _positional(order: Sequence[str]) -> dict[str, float]:
    n = len(order)
    return {name: (1.0 if n == 1 else (n - 1 - i) / (n - 1)) for i, name in enumerate(order)}


# ----------------------------------------------------------------------------- prompts
def geometry_summary(tool: Any, position: np.ndarray | None = None,
                     rotation: np.ndarray | None = None) -> str:
    """One line about a tool's mesh: bounding box and vertex/face counts (t-OBJ).

    Args:
        tool: The tool.
        position, rotation: Its pose in the scene (3,) [m] and (3, 3); adds the world-frame
            bounding box when given.
    """
    mesh = tool.mesh
    ext = np.asarray(mesh.bounds[1] - mesh.bounds[0])
    text = (f"{tool.name}: bounding box {ext[0]:.3f} x {ext[1]:.3f} x {ext[2]:.3f} m in its own "
            f"frame (x along the object, z up), {len(mesh.vertices)} vertices, "
            f"{len(mesh.faces)} faces")
    if position is not None and rotation is not None:
        world = np.asarray(mesh.vertices) @ np.asarray(rotation).T + np.asarray(position)
        lo, hi = world.min(axis=0), world.max(axis=0)
        text += (f"; placed in the scene it spans x {lo[0]:.3f} to {hi[0]:.3f} m, y "
                 f"{lo[1]:.3f} to {hi[1]:.3f} m, z {lo[2]:.3f} to {hi[2]:.3f} m (world frame)")
    return text


def user_prompt(task: str, names: Sequence[str], *, source_name: str,
                geometry: Sequence[str] | None = None) -> str:
    """The ranking question (the images follow it in the message).

    Args:
        task: Canonical task name.
        names: The candidates' names, as they are captioned in the lineup.
        source_name: The source tool's name.
        geometry: t-OBJ geometry lines, the source's first; None for the RGB-only variant.
    """
    tp = TASK_PROMPTS[task]
    noun = "object" if tp.kind == "tool" else "platform"
    keypoints = "; ".join(f"{k}: {v}" for k, v in tp.keypoints.items())
    listed = "\n".join(f"- {n}" for n in names)
    lines = [
        f"The robot is {tp.robot}.",
        f"Task: {tp.goal}",
        f"The first image shows the task scene. {tp.tool_role} The source {noun} is "
        f"{source_name!r}.",
        f"How the skill uses the {noun}: {tp.controller}",
        f"Keypoints the skill relies on: {keypoints}.",
        f"The second image shows the candidate objects, each captioned with its name:\n{listed}",
    ]
    if geometry:
        lines.append("Geometry taken from each object's 3-D mesh (the source first):\n"
                     + "\n".join(f"- {g}" for g in geometry))
        lines.append("Use this geometry together with the images, and weigh everything that "
                     "decides whether the skill works with an object, not only how much it "
                     "resembles the source.")
    lines.append(
        "Which candidates could take the source's place in this skill? Rank all the listed "
        "candidates, from the one most likely to succeed to the one least likely. Write each "
        "name exactly as listed, and do not add names that are not listed.")
    lines.append(
        'Reply with one fenced ```json block of the form {"tool_ranking": ["most_likely_name", '
        '"next_name", ...]}, and after it one short sentence per candidate saying why.')
    return "\n\n".join(lines)


def aggregate_prompt(votes: Sequence[Sequence[str]]) -> str:
    """The vote-counting question for ``aggregation="llm"``."""
    body = "\n".join(json.dumps({"tool_ranking": list(v)}) for v in votes)
    return (f"Here are {len(votes)} answers, one JSON object per line:\n{body}\n\nReport the "
            'ranking that occurs most often, as one fenced ```json block {"tool_ranking": '
            '[...]} with the names exactly as they appear above.')


def default_images(task: str, candidates: Sequence[Any], source: Any, seed: int,
                   *, size: int = 224) -> dict[str, Any]:
    """The task image (scene with the source) and the captioned lineup of the candidates.

    Returns:
        ``{"task_png": bytes, "lineup_png": bytes, "poses": {name: (position, rotation)}}``.
    """
    scene = render_task_image(task, source, seed=seed, width=2 * size, height=int(1.5 * size))
    views = {t.name: render_tool_views(task, t, seed=seed, views=("oblique",),
                                       size=size)["oblique"] for t in [source, *candidates]}
    lineup = lineup_image({t.name: views[t.name].rgb for t in candidates}, cell=size)
    return {"task_png": encode_png(scene), "lineup_png": encode_png(lineup),
            "poses": {n: (v.tool_position, v.tool_rotation) for n, v in views.items()}}


# ----------------------------------------------------------------------------- baseline
class VLMRankBaseline(Baseline):
    """Rank candidates by a VLM's votes (see the module docstring).

    Args:
        mode: ``"rgb"`` (images only) or ``"tobj"`` (images and mesh geometry).
        client: A :class:`~toolanalogy_reasoner.vlm.VLMClient`; default one from the
            environment (``TOOLANALOGY_VLM_BASE_URL``, ``TOOLANALOGY_VLM_MODEL``,
            ``TOOLANALOGY_VLM_API_KEY``), and "not run" when they are not set.
        votes: Replies sampled.
        temperature: Sampling temperature of the votes.
        aggregation: ``"borda"``, ``"mode"`` or ``"llm"``.
        aggregation_temperature: Temperature of the ``"llm"`` aggregation call.
        images: ``images(task, candidates, source, seed) -> {"task_png", "lineup_png",
            "poses"?}``; default :func:`default_images` (renders from the env).
        environ: Environment mapping read for the endpoint (tests); default ``os.environ``.
    """

    title = "VLM"
    deterministic = False

    def __init__(self, mode: str = "rgb", *, client: Any = None, votes: int = 10,
                 temperature: float = 1.0, aggregation: str = "borda",
                 aggregation_temperature: float = 1.0,
                 images: Callable[..., Mapping[str, Any]] | None = None,
                 environ: Mapping[str, str] | None = None) -> None:
        if mode not in ("rgb", "tobj"):
            raise BaselineError(f"mode must be 'rgb' or 'tobj', got {mode!r}")
        if aggregation not in AGGREGATIONS:
            raise BaselineError(f"aggregation must be one of {AGGREGATIONS}, got "
                                f"{aggregation!r}")
        if isinstance(votes, bool) or not isinstance(votes, int) or votes < 1:
            raise BaselineError(f"votes must be a positive int, got {votes!r}")
        self.mode = mode
        self.method = "vlm_rgb" if mode == "rgb" else "vlm_tobj"
        self.title = "VLM (RGB)" if mode == "rgb" else "VLM (t-OBJ)"
        self._client = client
        self.votes = votes
        self.temperature = float(temperature)
        self.aggregation = aggregation
        self.aggregation_temperature = float(aggregation_temperature)
        self._images = images or default_images
        self._environ = environ

    def client(self) -> Any:
        """The VLM client; raises :class:`BaselineUnavailable` when no endpoint is set."""
        if self._client is None:
            try:
                self._client = VLMClient.from_env(self._environ)
            except EndpointNotConfiguredError as exc:
                raise BaselineUnavailable(str(exc), label=self._label("no model")) from exc
        return self._client

    def _label(self, model: str) -> str:
        what = "RGB only" if self.mode == "rgb" else "RGB + mesh geometry (t-OBJ)"
        return (f"VLM ranking, {what} ({model}, {self.votes} votes at T={self.temperature:g}, "
                f"{self.aggregation} aggregation)")

    def _rank(self, task: str, candidates: list[Any], source: Any, *, seed: int) -> Ranking:
        client = self.client()
        model = str(getattr(client, "model", "model"))
        names = [t.name for t in candidates]
        images = self._images(task, candidates, source, seed)
        geometry = None
        if self.mode == "tobj":
            poses = images.get("poses") or {}
            geometry = [geometry_summary(t, *poses.get(t.name, (None, None)))
                        for t in [source, *candidates]]
        prompt = user_prompt(task, names, source_name=source.name, geometry=geometry)
        messages = chat_messages(SYSTEM_PROMPT, [prompt, images["task_png"],
                                                 images["lineup_png"]])
        try:
            completion = client.complete(messages, n=self.votes, temperature=self.temperature,
                                         schema=RANKING_SCHEMA, check=ranking_problems(names))
        except VLMError as exc:
            raise BaselineUnavailable(f"the VLM endpoint did not deliver {self.votes} valid "
                                      f"rankings: {exc}", label=self._label(model)) from exc
        votes = [parse_ranking(v, names)[0] for v in completion.values]
        borda = borda_scores(votes, names)
        firsts = _first_places(votes)
        details: dict[str, Any] = {
            "votes": votes, "borda": borda, "first_places": dict(firsts),
            "aggregation": self.aggregation, "model": model, "prompt": prompt,
            "replies": [{"text": r.text, "ok": r.ok, "error": r.error}
                        for r in completion.records],
        }
        if self.aggregation == "borda":
            return Ranking.from_scores(self.method, borda, label=self._label(model),
                                       details=details, tie_break=lambda n: -firsts.get(n, 0))
        if self.aggregation == "mode":
            modal, count = modal_ranking(votes)
            details["modal_count"] = count
            order = _complete(modal, names, borda, firsts)
        else:
            agg_messages = chat_messages(AGGREGATE_SYSTEM_PROMPT, aggregate_prompt(votes))
            try:
                agg = client.complete(agg_messages, n=1,
                                      temperature=self.aggregation_temperature,
                                      schema=RANKING_SCHEMA, check=ranking_problems(names))
            except VLMError as exc:
                raise BaselineUnavailable(f"the VLM aggregation call failed: {exc}",
                                          label=self._label(model)) from exc
            chosen = parse_ranking(agg.values[0], names)[0]
            details["aggregator_reply"] = agg.texts[0]
            order = _complete(chosen, names, borda, firsts)
        scores = _positional(order)
        return Ranking(method=self.method, scores=scores, order=tuple(order),
                       label=self._label(model), details=details)
