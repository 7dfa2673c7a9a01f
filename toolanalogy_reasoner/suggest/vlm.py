"""The VLM feature suggester: sample a vision-language model 10 times and keep the majority.

One call of :meth:`VLMSuggester.suggest`:

1. renders the task scene with the source tool (or takes the PNG given);
2. sends the instruction prompt and the user prompt of
   :mod:`~toolanalogy_reasoner.suggest.prompts` (task, controller, part tree JSON with the
   editor's operations, the JSON to return) with the image, asking for ``n_samples = 10``
   replies at temperature 1.0;
3. parses every reply strictly (a malformed reply is retried, never repaired; see
   :mod:`~toolanalogy_reasoner.vlm.client`);
4. aggregates the votes with :func:`aggregate_votes`: 12 ranked candidates, the top 6
   selected, and one edit request per selected feature;
5. asks the editor whether each edit request can be realised on the source tool, and
   records the answer (the paper's uneditable-feature rate).

The result is stamped ``"vlm:<model>"`` and keeps the raw text of every reply.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import toolanalogy_envs  # noqa: F401 - registers the envs
from toolanalogy_reasoner.suggest import prompts
from toolanalogy_reasoner.suggest.base import (
    CandidateFeature,
    EditRequest,
    FeatureSuggester,
    SuggestError,
    Suggestion,
    check_editable,
    normalise_feature_name,
    resolve_tool,
    suggest_task,
)
from toolanalogy_reasoner.vlm.client import VLMClient, chat_messages, encode_png

__all__ = ["VLMSuggester", "aggregate_votes", "render_task_image", "reply_problems"]


def render_task_image(task: str, tool: Any, *, seed: int = 0, width: int = 640,
                      height: int = 480) -> bytes:
    """A PNG of the task scene with ``tool`` after ``reset(seed)``, from the env's camera.

    Args:
        task: Task name or env id.
        tool: A :class:`~toolanalogy_envs.Tool` or registered tool name.
        seed: Reset seed (placement randomisation).
        width, height: Image size [px].
    """
    env_id = suggest_task(task).env_id
    env = gym.make(env_id, tool=tool, render_mode="rgb_array", width=width, height=height)
    try:
        env.reset(seed=seed)
        frame = env.render()
    finally:
        env.close()
    if not isinstance(frame, np.ndarray) or frame.ndim != 3:
        raise SuggestError(f"{env_id} rendered no RGB image (got {type(frame).__name__}); "
                           "check MUJOCO_GL (egl or osmesa) for headless rendering")
    return encode_png(frame)


def reply_problems(reply: Mapping[str, Any]) -> list[str]:
    """Semantic checks of a schema-valid reply: final features among the candidates, edit
    requests about final features."""
    candidates = {normalise_feature_name(c["name"]) for c in reply["candidate_features"]}
    final = [normalise_feature_name(f) for f in reply["final_features"]]
    problems = [f"final feature {f!r} is not among the candidate features" for f in final
                if f not in candidates]
    if len(set(final)) != len(final):
        problems.append("final_features repeats a feature (after normalising the names)")
    for i, req in enumerate(reply["shape_edit_requests"]):
        if normalise_feature_name(req["feature"]) not in final:
            problems.append(f"shape_edit_requests[{i}] is about {req['feature']!r}, which is "
                            "not a final feature")
    return problems


def aggregate_votes(
    replies: Sequence[Mapping[str, Any]],
    n_candidates: int = 12,
    n_final: int = 6,
) -> tuple[tuple[CandidateFeature, ...], tuple[str, ...], dict[str, EditRequest]]:
    """Majority vote over suggester replies.

    Each feature (by :func:`~toolanalogy_reasoner.suggest.base.normalise_feature_name`) gets:
    ``votes``, the number of replies whose final list contains it; ``mean_rank``, its mean
    1-based position in those lists; ``mentions``, the number of replies whose candidate
    list contains it; and its mean position in the candidate lists. Features are ranked by
    most votes, then lowest mean final rank, then most mentions, then lowest mean candidate
    rank, then name. The first ``n_candidates`` are the candidates; the first ``n_final`` of
    those with at least one vote are selected.

    A selected feature's edit request is the (part, operation) most replies proposed for it
    (ties: alphabetical), with the rationale of the first reply that proposed it.

    Args:
        replies: Parsed replies, each matching
            :func:`~toolanalogy_reasoner.suggest.prompts.suggestion_schema`.
        n_candidates: Number of ranked candidates to keep.
        n_final: Number of features to select.

    Returns:
        ``(candidates, final names, {final name: EditRequest})``.
    """
    votes: collections.Counter[str] = collections.Counter()
    final_ranks: dict[str, list[int]] = collections.defaultdict(list)
    mentions: collections.Counter[str] = collections.Counter()
    cand_ranks: dict[str, list[int]] = collections.defaultdict(list)
    kinds: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    proposals: dict[str, collections.Counter[tuple[str, str]]] = collections.defaultdict(
        collections.Counter)
    rationale: dict[tuple[str, str, str], str] = {}
    for reply in replies:
        seen_c: set[str] = set()
        for pos, cand in enumerate(reply.get("candidate_features", []), start=1):
            key = normalise_feature_name(cand["name"])
            if key in seen_c:
                continue
            seen_c.add(key)
            mentions[key] += 1
            cand_ranks[key].append(pos)
            if isinstance(cand.get("kind"), str):
                kinds[key][cand["kind"]] += 1
        seen_f: set[str] = set()
        for pos, name in enumerate(reply.get("final_features", []), start=1):
            key = normalise_feature_name(name)
            if key in seen_f:
                continue
            seen_f.add(key)
            votes[key] += 1
            final_ranks[key].append(pos)
        for req in reply.get("shape_edit_requests", []):
            key = normalise_feature_name(req["feature"])
            part = "" if req.get("part") is None else str(req["part"])
            op = str(req["operation"]).strip()
            proposals[key][(part, op)] += 1
            rationale.setdefault((key, part, op), str(req.get("rationale", "")))

    def mean(xs: list[int]) -> float:
        return sum(xs) / len(xs) if xs else math.inf

    names = sorted(set(mentions) | set(votes),
                   key=lambda k: (-votes[k], mean(final_ranks[k]), -mentions[k],
                                  mean(cand_ranks[k]), k))
    candidates = tuple(
        CandidateFeature(name=k, rank=i, votes=votes[k], mentions=mentions[k],
                         mean_rank=mean(final_ranks[k]) if final_ranks[k] else None,
                         kind=(sorted(kinds[k].items(), key=lambda kv: (-kv[1], kv[0]))[0][0]
                               if kinds[k] else None))
        for i, k in enumerate(names[:n_candidates], start=1))
    final = tuple(c.name for c in candidates if c.votes > 0)[:n_final]
    requests: dict[str, EditRequest] = {}
    for name in final:
        if not proposals[name]:
            continue
        (part, op), count = sorted(proposals[name].items(), key=lambda kv: (-kv[1], kv[0]))[0]
        requests[name] = EditRequest(feature=name, part=part or None, operation=op,
                                     rationale=rationale[(name, part, op)], votes=count)
    return candidates, final, requests


class VLMSuggester(FeatureSuggester):
    """Feature suggestions from a vision-language model, by majority vote.

    Args:
        client: The endpoint; None reads it from the environment
            (:meth:`VLMClient.from_env`, raising ``EndpointNotConfiguredError`` naming the
            variables when it is not set).
        n_samples: Replies to sample (the paper: 10).
        temperature: Sampling temperature (the paper: 1.0).
        n_candidates: Candidates asked for and kept (the paper: 12).
        n_final: Features selected (the paper: 6).
        image_size: ``(width, height)`` of the rendered task image [px].
        check_edits: Ask the editor whether each selected feature's edit request can be
            realised, and record it.
    """

    def __init__(
        self,
        client: VLMClient | None = None,
        *,
        n_samples: int = 10,
        temperature: float = 1.0,
        n_candidates: int = 12,
        n_final: int = 6,
        image_size: tuple[int, int] = (640, 480),
        check_edits: bool = True,
    ) -> None:
        for label, value in (("n_samples", n_samples), ("n_candidates", n_candidates),
                             ("n_final", n_final)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise SuggestError(f"{label} must be a positive integer, got {value!r}")
        if n_final > n_candidates:
            raise SuggestError(f"n_final ({n_final}) cannot exceed n_candidates "
                               f"({n_candidates})")
        self.client = client if client is not None else VLMClient.from_env()
        self.n_samples = n_samples
        self.temperature = float(temperature)
        self.n_candidates = n_candidates
        self.n_final = n_final
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.check_edits = check_edits

    @property
    def name(self) -> str:
        return f"vlm:{self.client.model}"

    def messages(self, task: str, tool: Any, image: bytes) -> list[dict[str, Any]]:
        """The chat messages sent for ``task`` and ``tool`` with the task image."""
        system = prompts.suggester_instructions(self.n_candidates, self.n_final)
        try:
            user = prompts.suggester_user_prompt(task, tool)
        except ValueError as exc:
            raise SuggestError(str(exc)) from None
        return chat_messages(system, [user, image], system_role=self.client.config.system_role)

    def suggest(self, task: str, source_tool: Any = None, image: bytes | None = None
                ) -> Suggestion:
        """Ask the model ``n_samples`` times and aggregate (see the module docstring).

        Raises:
            SuggestError: Unknown task or a tool without a part tree.
            MalformedReplyError: Replies stayed malformed after the client's retries.
            VLMError: The endpoint failed (timeouts, HTTP errors) after the retries.
        """
        task = suggest_task(task).name
        tool = resolve_tool(source_tool, task)
        if image is None:
            image = render_task_image(task, tool, width=self.image_size[0],
                                      height=self.image_size[1])
        messages = self.messages(task, tool, image)
        completion = self.client.complete(
            messages, n=self.n_samples, temperature=self.temperature,
            schema=prompts.suggestion_schema(self.n_candidates, self.n_final),
            check=reply_problems)
        candidates, final, requests = aggregate_votes(completion.values, self.n_candidates,
                                                      self.n_final)
        notes = []
        if len(final) < self.n_final:
            notes.append(f"only {len(final)} features received any vote; fewer than "
                         f"{self.n_final} are selected")
        edit_requests = []
        for name in final:
            req = requests.get(name)
            if req is None:
                notes.append(f"no reply gave an edit request for {name!r}")
                continue
            if self.check_edits:
                editable, problem = check_editable(tool, name, req.part, req.operation)
                req = EditRequest(feature=req.feature, part=req.part, operation=req.operation,
                                  rationale=req.rationale, editable=editable, problem=problem,
                                  votes=req.votes)
            edit_requests.append(req)
        rejected = len(completion.rejected)
        if rejected:
            notes.append(f"{rejected} replies or requests were rejected and retried (see "
                         "raw_replies)")
        return Suggestion(task=task, source_tool=tool.name, suggester=self.name,
                          candidates=candidates, final=final,
                          edit_requests=tuple(edit_requests), raw_replies=completion.raw,
                          uses_model=True, notes=tuple(notes))
