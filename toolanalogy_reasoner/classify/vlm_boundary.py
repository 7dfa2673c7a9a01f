"""The VLM boundary classifier: the paper's second opinion for objects the Chamfer fit misjudges.

Hollow objects (an upturned crate, a table) fool the Chamfer fit: the source box is fitted
into their empty space. For those, the paper asks a vision-language model instead. For every
causal feature the robot has two *boundary tools* from causal discovery: the working tools
with the smallest and the largest value of that feature. :func:`render_boundary_panel` draws
the smallest one (blue, left), the candidate (green, middle) and the largest one (red, right)
side by side, at one common scale and from one fixed viewpoint; the model is asked, for each
feature, whether green lies between blue and red.

Voting: ``n_votes = 10`` replies at temperature 1.0, each a strict JSON object
``{"feature_judgements": {feature: {"within_range": bool, "reason": str}},
"overall_suitable": bool, "explanation": str}`` naming exactly the features asked about. A
feature is within range when a strict majority of the votes say so (a tie counts as outside,
the cautious reading). The candidate is suitable only if every feature is within range: the
rule the paper states and the prompt repeats. The votes on ``overall_suitable`` are recorded
beside it.

Example:
    >>> clf = VLMBoundaryClassifier(VLMClient.from_env(), task="reach")   # doctest: +SKIP
    >>> verdict = clf.classify(cloud, {"overall_height": (low_cloud, high_cloud)})  # doctest: +SKIP
    >>> verdict.suitable, verdict.explanation                              # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import io
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from toolanalogy_reasoner.classify.decision import Decision, decide_by_votes
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.suggest import prompts
from toolanalogy_reasoner.tasks import lookup_task
from toolanalogy_reasoner.vlm.client import VLMClient, chat_messages

__all__ = [
    "BoundaryInputError",
    "BoundaryVerdict",
    "FeatureVote",
    "VLMBoundaryClassifier",
    "align_cloud",
    "render_boundary_panel",
]

_COLOURS = (("smallest working", "tab:blue", "blue"), ("candidate", "tab:green", "green"),
            ("largest working", "tab:red", "red"))


class BoundaryInputError(ReasonerError, ValueError):
    """Bad input to the boundary classifier: an empty or malformed cloud, no features."""


def _check_cloud(points: Any, label: str) -> np.ndarray:
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise BoundaryInputError(f"{label} is not a numeric array; pass an (n, 3) array of "
                                 "points [m]") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise BoundaryInputError(f"{label} must have shape (n, 3) [m], got {arr.shape}")
    if arr.shape[0] == 0:
        raise BoundaryInputError(f"{label} is empty (0 points); observe the object again (is "
                                 "it in the camera's view?) or pass its mesh's surface samples")
    if not np.all(np.isfinite(arr)):
        raise BoundaryInputError(f"{label} has NaN or infinite coordinates; drop invalid depth "
                                 "pixels before back-projecting")
    return arr


def align_cloud(points: np.ndarray, mode: str = "pca_xy") -> np.ndarray:
    """Centre a cloud on its bounding box and, optionally, turn it to a canonical yaw.

    Args:
        points: (n, 3) points [m], z up.
        mode: ``"none"`` (only centre) or ``"pca_xy"`` (turn about z so that the main
            horizontal axis is x, the longer arm towards +x; z stays up, as every tool rests
            with its z up in the scenes).

    Returns:
        (n, 3) aligned points [m].
    """
    pts = np.asarray(points, dtype=float)
    if mode not in ("none", "pca_xy"):
        raise BoundaryInputError(f"unknown alignment {mode!r}; use 'none' or 'pca_xy'")
    if mode == "pca_xy" and len(pts) >= 3:
        xy = pts[:, :2] - pts[:, :2].mean(axis=0)
        cov = xy.T @ xy
        if np.ptp(np.linalg.eigvalsh(cov)) > 1e-12 * max(float(np.trace(cov)), 1e-30):
            _, vecs = np.linalg.eigh(cov)
            major = vecs[:, -1]
            rot = np.array([[major[0], major[1]], [-major[1], major[0]]])
            turned = xy @ rot.T
            if turned[:, 0].max() < -turned[:, 0].min():  # longer arm to +x
                turned = -turned
            pts = np.column_stack([turned, pts[:, 2]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return pts - (lo + hi) / 2


def _subsample(points: np.ndarray, max_points: int) -> np.ndarray:
    if len(points) <= max_points:
        return points
    return points[np.linspace(0, len(points) - 1, max_points).round().astype(int)]


def render_boundary_panel(
    feature: str,
    low: np.ndarray,
    candidate: np.ndarray,
    high: np.ndarray,
    *,
    view: tuple[float, float] = (20.0, -60.0),
    max_points: int = 2000,
    size: tuple[float, float] = (10.5, 3.8),
    dpi: int = 100,
    align: str = "pca_xy",
) -> bytes:
    """PNG of three point clouds side by side: low (blue), candidate (green), high (red).

    The three panels share one scale (equal axis limits, equal aspect) and one fixed
    orthographic viewpoint, and each cloud is centred in its panel (see :func:`align_cloud`),
    so their sizes and angles can be compared directly. Drawn with matplotlib's Agg canvas,
    without pyplot, so no global state or display is touched.

    Args:
        feature: Feature name, shown as the title.
        low: (m, 3) points [m] of the working tool with the smallest value.
        candidate: (n, 3) points [m] of the candidate.
        high: (k, 3) points [m] of the working tool with the largest value.
        view: ``(elevation, azimuth)`` of the camera [deg].
        max_points: Points drawn per cloud at most (an even, deterministic subsample).
        size: Figure size [in].
        dpi: Resolution [px/in].
        align: Alignment mode of :func:`align_cloud`.

    Returns:
        PNG file bytes.
    """
    clouds = [_subsample(align_cloud(_check_cloud(c, f"{label} cloud of {feature!r}"), align),
                         max_points)
              for c, (label, _, _) in zip((low, candidate, high), _COLOURS, strict=True)]
    half = max(float(np.abs(c).max()) for c in clouds) * 1.05 or 1e-3
    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    for i, (cloud, (label, colour, word)) in enumerate(zip(clouds, _COLOURS, strict=True)):
        ax = fig.add_subplot(1, 3, i + 1, projection="3d", proj_type="ortho")
        ax.scatter(cloud[:, 0], cloud[:, 1], cloud[:, 2], s=1.5, c=colour, depthshade=False)
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_zlim(-half, half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=view[0], azim=view[1])
        ax.set_title(f"{word.upper()}: {label}", color=colour, fontsize=10)
        ax.tick_params(labelsize=6)
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(4))
        ax.set_xlabel("x [m]", fontsize=7)
        ax.set_ylabel("y [m]", fontsize=7)
        ax.set_zlabel("z [m]", fontsize=7)
    fig.suptitle(f"feature: {feature}", fontsize=12)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


@dataclasses.dataclass(frozen=True)
class FeatureVote:
    """The votes on one feature.

    Attributes:
        feature: The feature name.
        within_range: A strict majority of the votes put the candidate within range.
        yes: Votes for within range.
        no: Votes for outside.
        reasons: Every vote's reason, in vote order.
    """

    feature: str
    within_range: bool
    yes: int
    no: int
    reasons: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class BoundaryVerdict:
    """The classifier's decision on one candidate.

    Attributes:
        suitable: Every feature is within range by majority vote.
        per_feature: ``{feature: FeatureVote}``, in the order asked.
        votes: The parsed replies (one per vote).
        raw: Raw text of every reply received, rejected ones included.
        overall_yes: Votes whose ``overall_suitable`` was true.
        overall_no: Votes whose ``overall_suitable`` was false.
        classifier: ``"vlm-boundary:<model>"``.
        explanation: One line naming the feature(s) that decided it.
    """

    suitable: bool
    per_feature: Mapping[str, FeatureVote]
    votes: tuple[dict[str, Any], ...]
    raw: tuple[str, ...]
    overall_yes: int
    overall_no: int
    classifier: str
    explanation: str

    @property
    def outside(self) -> tuple[str, ...]:
        """Features judged outside their range."""
        return tuple(f for f, v in self.per_feature.items() if not v.within_range)

    def to_decision(self) -> Decision:
        """The verdict as a :class:`~toolanalogy_reasoner.classify.decision.Decision` (the
        deciding feature is the first judged outside)."""
        return decide_by_votes({f: (v.yes, v.no) for f, v in self.per_feature.items()})

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (raw replies included)."""
        return {"suitable": self.suitable, "classifier": self.classifier,
                "explanation": self.explanation,
                "per_feature": {f: dataclasses.asdict(v) for f, v in self.per_feature.items()},
                "overall_votes": {"yes": self.overall_yes, "no": self.overall_no},
                "raw": list(self.raw)}


class VLMBoundaryClassifier:
    """Ask a VLM, by 10 votes, whether a candidate lies between each feature's boundary tools.

    Args:
        client: The endpoint (see :class:`~toolanalogy_reasoner.vlm.VLMClient`).
        task: ``"pull"``, ``"scoop"``, ``"reach"`` or None, for the prompt's wording.
        n_votes: Replies to sample (the paper: 10).
        temperature: Sampling temperature (the paper: 1.0).
        view: ``(elevation, azimuth)`` [deg] of every panel.
        max_points: Points drawn per cloud at most.
        align: Cloud alignment before drawing (see :func:`align_cloud`).
        renderer: Function drawing one feature's panel, with the signature of
            :func:`render_boundary_panel` (default); the clouds it gets are already checked.
    """

    def __init__(self, client: VLMClient, *, task: str | None = None, n_votes: int = 10,
                 temperature: float = 1.0, view: tuple[float, float] = (20.0, -60.0),
                 max_points: int = 2000, align: str = "pca_xy",
                 renderer: Callable[..., bytes] = render_boundary_panel) -> None:
        if not isinstance(client, VLMClient):
            raise BoundaryInputError(f"client must be a VLMClient, got {type(client).__name__};"
                                     " use VLMClient.from_env()")
        if isinstance(n_votes, bool) or not isinstance(n_votes, int) or n_votes < 1:
            raise BoundaryInputError(f"n_votes must be a positive integer, got {n_votes!r}")
        self.client = client
        self.task = None if task is None else lookup_task(task).name
        self.n_votes = n_votes
        self.temperature = float(temperature)
        self.view = view
        self.max_points = int(max_points)
        self.align = align
        self.renderer = renderer

    @property
    def name(self) -> str:
        """``"vlm-boundary:<model>"``."""
        return f"vlm-boundary:{self.client.model}"

    def messages(
        self,
        candidate_cloud: np.ndarray,
        boundary_clouds: Mapping[str, tuple[np.ndarray, np.ndarray]],
        *,
        ranges: Mapping[str, tuple[float, float, str]] | None = None,
    ) -> list[dict[str, Any]]:
        """The chat messages for one candidate: instructions, then a caption and an image per
        feature."""
        features = self._features(boundary_clouds)
        candidate = _check_cloud(candidate_cloud, "candidate cloud")
        images = []
        for feature in features:
            pair = boundary_clouds[feature]
            if not isinstance(pair, Sequence) or len(pair) != 2:
                raise BoundaryInputError(f"boundary_clouds[{feature!r}] must be a pair (low "
                                         "(m, 3), high (k, 3)) of point clouds")
            low = _check_cloud(pair[0], f"smallest working cloud of {feature!r}")
            high = _check_cloud(pair[1], f"largest working cloud of {feature!r}")
            images.append(self.renderer(feature, low, candidate, high, view=self.view,
                                        max_points=self.max_points, align=self.align))
        system = prompts.boundary_instructions(self.task, features, ranges)
        return chat_messages(system, prompts.boundary_user_parts(features, images),
                             system_role=self.client.config.system_role)

    def classify(
        self,
        candidate_cloud: np.ndarray,
        boundary_clouds: Mapping[str, tuple[np.ndarray, np.ndarray]],
        *,
        ranges: Mapping[str, tuple[float, float, str]] | None = None,
    ) -> BoundaryVerdict:
        """Vote on whether the candidate lies within every causal feature's working range.

        Args:
            candidate_cloud: (n, 3) points [m] of the candidate (a partial view is fine).
            boundary_clouds: ``{feature: (low (m, 3), high (k, 3))}``: points of the working
                tools with the smallest and the largest value of each causal feature.
            ranges: Optional ``{feature: (lo, hi, unit)}`` working ranges, quoted in the
                prompt.

        Returns:
            The verdict, with every vote and raw reply.

        Raises:
            BoundaryInputError: An empty or malformed cloud, or no features.
            MalformedReplyError: Votes stayed malformed after the client's retries.
            VLMError: The endpoint failed after the retries.
        """
        features = self._features(boundary_clouds)
        messages = self.messages(candidate_cloud, boundary_clouds, ranges=ranges)
        completion = self.client.complete(messages, n=self.n_votes,
                                          temperature=self.temperature,
                                          schema=prompts.boundary_schema(features))
        return self._aggregate(features, completion.values, completion.raw)

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _features(boundary_clouds: Mapping[str, Any]) -> list[str]:
        if not isinstance(boundary_clouds, Mapping) or not boundary_clouds:
            raise BoundaryInputError("boundary_clouds is empty; pass {feature: (low cloud, "
                                     "high cloud)} for at least one causal feature")
        features = list(boundary_clouds)
        bad = [f for f in features if not isinstance(f, str) or not f]
        if bad:
            raise BoundaryInputError(f"feature names must be non-empty strings, got {bad}")
        return features

    def _aggregate(self, features: list[str], votes: Sequence[dict[str, Any]],
                   raw: tuple[str, ...]) -> BoundaryVerdict:
        per_feature: dict[str, FeatureVote] = {}
        for feature in features:
            judgements = [v["feature_judgements"][feature] for v in votes]
            yes = sum(1 for j in judgements if j["within_range"])
            no = len(judgements) - yes
            per_feature[feature] = FeatureVote(feature=feature, within_range=yes > no,
                                               yes=yes, no=no,
                                               reasons=tuple(j["reason"] for j in judgements))
        overall_yes = sum(1 for v in votes if v["overall_suitable"])
        decision = decide_by_votes({f: (v.yes, v.no) for f, v in per_feature.items()})
        return BoundaryVerdict(suitable=decision.suitable, per_feature=per_feature,
                               votes=tuple(votes), raw=raw, overall_yes=overall_yes,
                               overall_no=len(votes) - overall_yes, classifier=self.name,
                               explanation=decision.explanation)
