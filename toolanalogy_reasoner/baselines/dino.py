"""DINO-style visual similarity: rank candidates by how much their renders look like the source.

Each tool is rendered on its own where the task's env places it at the seed (a top-down and an
oblique view, :mod:`~toolanalogy_reasoner.baselines.render`). A backbone turns every image into
one global feature vector (the CLS token, or the mean of the patch tokens); a candidate's
score is the cosine similarity of its features with the source's, averaged over the views.

Backbones:

* :class:`DinoBackbone`: a DINOv2 or DINOv3 vision transformer through ``transformers``
  (the ``vision`` extra), loaded **only from files already on the machine**
  (``from_pretrained(..., local_files_only=True)``): a local directory, or a model id in the
  Hugging Face cache. Set ``TOOLANALOGY_DINO_MODEL`` to either; by default the ids in
  :data:`DEFAULT_MODELS` are tried in turn. Nothing is downloaded.
* :class:`StandInDescriptor`: without weights, a hand-made descriptor (a histogram of oriented
  gradients plus a colour histogram of the tool's pixels) may stand in. Its rankings are
  reported as method ``"visual_stand_in"`` with a label saying so, never as DINO.

Both also give local (per-pixel) features, which the MAGIC-style baseline matches around
keypoints (:meth:`DinoBackbone.point_features`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.ndimage import uniform_filter

from toolanalogy_reasoner.baselines.base import (
    Baseline,
    BaselineError,
    BaselineUnavailable,
    Ranking,
)
from toolanalogy_reasoner.baselines.render import render_tool_views

__all__ = [
    "DEFAULT_MODELS",
    "ENV_DINO_MODEL",
    "DinoBackbone",
    "DinoBaseline",
    "StandInDescriptor",
    "WeightsNotFoundError",
    "cosine_similarity",
    "feature_extractor",
    "load_dino",
]

ENV_DINO_MODEL = "TOOLANALOGY_DINO_MODEL"
#: Model ids tried, in order, when neither an argument nor ``TOOLANALOGY_DINO_MODEL`` names one.
DEFAULT_MODELS = ("facebook/dinov3-vits16-pretrain-lvd1689m", "facebook/dinov2-small",
                  "facebook/dinov2-base")
_KINDS = {"dinov2": "DINOv2", "dinov2_with_registers": "DINOv2 (registers)",
          "dinov3_vit": "DINOv3"}
_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)  # ImageNet statistics, which both
_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)   # DINOv2 and DINOv3 were trained with
STAND_IN_LABEL = "stand-in: colour-histogram+HOG descriptor (no DINO weights on this machine)"
STAND_IN_LOCAL_LABEL = ("stand-in: normalised mask+shading patch templates (no DINO weights on "
                        "this machine)")


class WeightsNotFoundError(BaselineUnavailable):
    """No DINO weights (or no ``transformers``) here; the message says how to add them."""


def _unit(x: np.ndarray, axis: int = -1) -> np.ndarray:
    norm = np.linalg.norm(x, axis=axis, keepdims=True)
    return np.where(norm > 1e-12, x / np.maximum(norm, 1e-12), 0.0)


def cosine_similarity(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cosine similarity of the rows of ``a`` (n, d) and ``b`` (m, d): (n, m) in [-1, 1]."""
    a = _unit(np.atleast_2d(np.asarray(a, dtype=np.float64)))
    b = _unit(np.atleast_2d(np.asarray(b, dtype=np.float64)))
    return np.clip(a @ b.T, -1.0, 1.0)


# ----------------------------------------------------------------------------- DINO
class DinoBackbone:
    """A DINOv2 / DINOv3 ViT (``transformers``) that maps RGB images to features.

    Use :func:`load_dino` (or :meth:`load`) rather than the constructor.

    Attributes:
        model: The ``transformers`` model, in eval mode, on the CPU.
        name: Where it was loaded from (a model id or a directory).
        kind: ``"DINOv2"``, ``"DINOv2 (registers)"`` or ``"DINOv3"``.
        patch_size: ViT patch side [px].
        n_prefix: Tokens before the patch tokens (CLS and register tokens).
    """

    is_dino = True

    def __init__(self, model: Any, name: str, kind: str) -> None:
        self.model = model
        self.name = str(name)
        self.kind = kind
        config = model.config
        self.patch_size = int(config.patch_size)
        self.n_prefix = 1 + int(getattr(config, "num_register_tokens", 0) or 0)

    @property
    def label(self) -> str:
        """E.g. ``"DINOv2 (facebook/dinov2-small)"``."""
        return f"{self.kind} ({self.name})"

    @property
    def local_label(self) -> str:
        """What the local features are: the same backbone's patch tokens."""
        return self.label

    @classmethod
    def load(cls, source: str | os.PathLike) -> DinoBackbone:
        """Load from a local directory or a cached model id, never from the network.

        Raises:
            WeightsNotFoundError: ``transformers`` is missing, or the files are not there, or
                they hold a model that is not DINOv2/DINOv3.
        """
        try:  # torch and transformers are the optional vision extra: imported only here
            import torch  # noqa: F401
            from transformers import AutoConfig, AutoModel
        except ImportError as exc:
            raise WeightsNotFoundError(
                f"the DINO backbone needs torch and transformers ({exc}); install them with "
                "pip install 'toolanalogy[vision]' (or pip install transformers)",
                label="DINO") from exc
        source = str(source)
        try:
            config = AutoConfig.from_pretrained(source, local_files_only=True)
        except (OSError, ValueError) as exc:
            raise WeightsNotFoundError(f"no DINO weights at {source!r} on this machine "
                                       f"({type(exc).__name__})", label="DINO") from exc
        kind = _KINDS.get(getattr(config, "model_type", ""))
        if kind is None:
            raise WeightsNotFoundError(
                f"{source!r} holds a {getattr(config, 'model_type', '?')!r} model, not DINOv2 "
                f"or DINOv3 (model types {sorted(_KINDS)})", label="DINO")
        try:
            model = AutoModel.from_pretrained(source, local_files_only=True)
        except (OSError, ValueError) as exc:
            raise WeightsNotFoundError(f"the DINO weights at {source!r} cannot be loaded: "
                                       f"{exc}", label="DINO") from exc
        model.eval()
        return cls(model, source, kind)

    # ------------------------------------------------------------------ forward
    def _pixels(self, images: Sequence[np.ndarray]) -> Any:
        import torch  # the optional vision extra (see load)

        batch = np.stack([np.asarray(im, dtype=np.float32)[..., :3] / 255.0 for im in images])
        batch = (batch - _MEAN) / _STD
        tensor = torch.from_numpy(batch.transpose(0, 3, 1, 2).copy())
        h, w = tensor.shape[-2:]
        p = self.patch_size
        fit_h, fit_w = max(p, round(h / p) * p), max(p, round(w / p) * p)
        if (fit_h, fit_w) != (h, w):  # the ViT needs whole patches
            tensor = torch.nn.functional.interpolate(tensor, size=(fit_h, fit_w),
                                                     mode="bilinear", align_corners=False)
        return tensor

    def tokens(self, images: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The CLS token (b, d) and the patch-token grid (b, gh, gw, d) of RGB images.

        Args:
            images: (h, w, 3) uint8 images, all the same size.
        """
        import torch  # the optional vision extra (see load)

        pixels = self._pixels(images)
        with torch.no_grad():
            hidden = self.model(pixel_values=pixels).last_hidden_state  # (b, n, d)
        gh, gw = pixels.shape[-2] // self.patch_size, pixels.shape[-1] // self.patch_size
        patches = hidden[:, self.n_prefix:, :]
        if patches.shape[1] != gh * gw:
            raise BaselineError(f"{self.label} returned {patches.shape[1]} patch tokens for a "
                                f"{gh} x {gw} grid; unexpected token layout")
        cls_tok = hidden[:, 0, :].numpy().astype(np.float64)
        grid = patches.reshape(len(images), gh, gw, -1).numpy().astype(np.float64)
        return cls_tok, grid

    def global_features(self, images: Sequence[np.ndarray],
                        masks: Sequence[np.ndarray] | None = None, *,
                        pooling: str = "cls") -> np.ndarray:
        """Unit global features (b, d): the CLS token, or the mean patch token.

        Args:
            images: (h, w, 3) uint8 RGB images.
            masks: Unused (the signature matches :class:`StandInDescriptor`).
            pooling: ``"cls"`` or ``"mean"``.
        """
        if pooling not in ("cls", "mean"):
            raise BaselineError(f"pooling must be 'cls' or 'mean', got {pooling!r}")
        cls_tok, grid = self.tokens(images)
        feats = cls_tok if pooling == "cls" else grid.reshape(len(images), -1,
                                                              grid.shape[-1]).mean(axis=1)
        return _unit(feats)

    def point_features(self, image: np.ndarray, mask: np.ndarray,
                       points: np.ndarray) -> np.ndarray:
        """Unit local features (m, d) at pixels ``points`` (m, 2) (u, v): the patch-token grid
        interpolated bilinearly at each pixel."""
        return self.point_features_many([image], [mask], [points])[0]

    def point_features_many(self, images: Sequence[np.ndarray], masks: Sequence[np.ndarray],
                            points: Sequence[np.ndarray], *, batch: int = 8) -> list[np.ndarray]:
        """:meth:`point_features` of several images, ``batch`` images per forward pass."""
        out: list[np.ndarray] = []
        for start in range(0, len(images), batch):
            _cls, grids = self.tokens(list(images[start:start + batch]))
            for grid, image, pts in zip(grids, images[start:start + batch],
                                        points[start:start + batch], strict=True):
                out.append(_unit(_bilinear(grid, np.asarray(pts, dtype=np.float64),
                                           scale=image.shape[0] / grid.shape[0])))
        return out


def _bilinear(grid: np.ndarray, points: np.ndarray, scale: float) -> np.ndarray:
    """Sample a (gh, gw, d) feature grid at pixel points (m, 2); one cell is ``scale`` px."""
    gh, gw, _d = grid.shape
    x = np.clip((points[:, 0] + 0.5) / scale - 0.5, 0, gw - 1)
    y = np.clip((points[:, 1] + 0.5) / scale - 0.5, 0, gh - 1)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    x1, y1 = np.minimum(x0 + 1, gw - 1), np.minimum(y0 + 1, gh - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    return ((1 - fx) * (1 - fy) * grid[y0, x0] + fx * (1 - fy) * grid[y0, x1]
            + (1 - fx) * fy * grid[y1, x0] + fx * fy * grid[y1, x1])


def load_dino(model: str | os.PathLike | None = None) -> DinoBackbone:
    """The first DINO backbone whose files are on this machine.

    Args:
        model: A directory (``save_pretrained`` output) or a model id in the local Hugging
            Face cache. Default: ``$TOOLANALOGY_DINO_MODEL``, else :data:`DEFAULT_MODELS`.

    Raises:
        WeightsNotFoundError: None could be loaded; the message lists what was tried and how to
            put weights on the machine.
    """
    if model is not None:
        sources = [str(model)]
    elif os.environ.get(ENV_DINO_MODEL):
        sources = [os.environ[ENV_DINO_MODEL]]
    else:
        sources = list(DEFAULT_MODELS)
    problems = []
    for source in sources:
        try:
            return DinoBackbone.load(source)
        except WeightsNotFoundError as exc:
            if "needs torch and transformers" in str(exc):
                raise
            problems.append(str(exc))
    raise WeightsNotFoundError(
        "no DINOv2/DINOv3 weights on this machine (" + "; ".join(problems) + "). Nothing is "
        "downloaded at run time: on a machine with internet run `huggingface-cli download "
        "facebook/dinov2-small` and copy the cache (~/.cache/huggingface) here, or save a model "
        f"with save_pretrained(DIR) and set {ENV_DINO_MODEL}=DIR", label="DINO")


# ----------------------------------------------------------------------------- stand-in
class StandInDescriptor:
    """A hand-made image descriptor that stands in for DINO when no weights are present.

    Global: a histogram of oriented gradients of the grey image (an 8 x 8 grid of cells, 9
    unsigned orientations each) and a 4 x 4 x 4 colour histogram of the tool's pixels, each
    normalised and concatenated. Local: normalised (zero-mean, unit-norm) 6 x 6 block
    averages of the tool mask and of the grey image in a window around the pixel, i.e. a
    normalised cross-correlation template.

    Args:
        window: Side of the local window at a 224-pixel image [px]; it scales with the image.
    """

    is_dino = False
    label = STAND_IN_LABEL  # what the global descriptor is
    local_label = STAND_IN_LOCAL_LABEL  # what the local (patch) descriptor is

    def __init__(self, window: int = 24) -> None:
        if window < 6:
            raise BaselineError(f"window must be >= 6 pixels, got {window}")
        self.window = int(window)

    def global_features(self, images: Sequence[np.ndarray],
                        masks: Sequence[np.ndarray] | None = None, *,
                        pooling: str = "cls") -> np.ndarray:
        """Unit descriptors (b, 640) of (h, w, 3) uint8 images (``pooling`` is ignored)."""
        masks = masks if masks is not None else [None] * len(images)
        return np.stack([self._one(np.asarray(im), m) for im, m in zip(images, masks, strict=True)])

    @staticmethod
    def _one(image: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        rgb = image[..., :3].astype(np.float64) / 255.0
        grey = rgb.mean(axis=2)
        gy, gx = np.gradient(grey)
        magnitude = np.hypot(gx, gy)
        angle = np.mod(np.arctan2(gy, gx), np.pi)
        bins = np.minimum((angle / np.pi * 9).astype(int), 8)
        h, w = grey.shape
        rows = np.minimum(np.arange(h) * 8 // h, 7)
        cols = np.minimum(np.arange(w) * 8 // w, 7)
        cell = rows[:, None] * 8 + cols[None, :]
        hog = np.zeros(8 * 8 * 9)
        np.add.at(hog, (cell * 9 + bins).ravel(), magnitude.ravel())
        hog = _unit(np.sqrt(hog))
        on = np.ones(grey.shape, bool) if mask is None else np.asarray(mask, bool)
        colour = np.zeros(64)
        if on.any():
            q = np.minimum((rgb[on] * 4).astype(int), 3)
            np.add.at(colour, q[:, 0] * 16 + q[:, 1] * 4 + q[:, 2], 1.0)
        colour = _unit(np.sqrt(colour))
        return _unit(np.concatenate([0.8 * hog, 0.6 * colour]))

    def point_features(self, image: np.ndarray, mask: np.ndarray,
                       points: np.ndarray) -> np.ndarray:
        """Unit local descriptors (m, 72) at pixels ``points`` (m, 2) (u, v)."""
        h = image.shape[0]
        window = max(6, round(self.window * h / 224))
        block = max(1, window // 6)
        offsets = (np.arange(6) - 2.5) * block
        grey = np.asarray(image[..., :3], dtype=np.float64).mean(axis=2) / 255.0
        channels = [uniform_filter(np.asarray(mask, dtype=np.float64), size=block,
                                   mode="constant"),
                    uniform_filter(grey, size=block, mode="nearest")]
        pts = np.asarray(points, dtype=np.float64)
        u = np.rint(pts[:, 0][:, None, None] + offsets[None, None, :]).astype(int)
        v = np.rint(pts[:, 1][:, None, None] + offsets[None, :, None]).astype(int)
        u = np.broadcast_to(u, (len(pts), 6, 6))
        v = np.broadcast_to(v, (len(pts), 6, 6))
        inside = (u >= 0) & (u < image.shape[1]) & (v >= 0) & (v < h)
        uc, vc = np.clip(u, 0, image.shape[1] - 1), np.clip(v, 0, h - 1)
        parts = []
        for weight, channel in zip((0.85, 0.5), channels, strict=True):
            patch = np.where(inside, channel[vc, uc], 0.0).reshape(len(pts), 36)
            patch = patch - patch.mean(axis=1, keepdims=True)
            parts.append(weight * _unit(patch))
        return _unit(np.concatenate(parts, axis=1))


def feature_extractor(model: str | os.PathLike | None = None, *, allow_stand_in: bool = True
                      ) -> tuple[DinoBackbone | StandInDescriptor, str]:
    """A DINO backbone if its weights are here, else the stand-in (if allowed).

    Returns:
        ``(extractor, note)``: the note says why the stand-in runs (empty for DINO).

    Raises:
        WeightsNotFoundError: No weights and ``allow_stand_in`` is False.
    """
    try:
        return load_dino(model), ""
    except WeightsNotFoundError as exc:
        if not allow_stand_in:
            raise
        return StandInDescriptor(), str(exc)


# ----------------------------------------------------------------------------- baseline
class DinoBaseline(Baseline):
    """Rank candidates by the visual similarity of their renders to the source's.

    Args:
        model: DINO weights to load (see :func:`load_dino`); ignored if ``backbone`` is given.
        backbone: A ready :class:`DinoBackbone` or :class:`StandInDescriptor`.
        views: Views compared (see :data:`~toolanalogy_reasoner.baselines.render.VIEWS`);
            the score is the mean cosine similarity over them.
        pooling: ``"cls"`` (CLS token) or ``"mean"`` (mean patch token).
        size: Render side [px].
        allow_stand_in: Without DINO weights run the stand-in descriptor (reported as method
            ``"visual_stand_in"``); False reports ``"not run"`` instead.
    """

    method = "dino"
    title = "DINO"
    stand_in_method = "visual_stand_in"

    def __init__(self, model: str | os.PathLike | None = None, *,
                 backbone: DinoBackbone | StandInDescriptor | None = None,
                 views: Sequence[str] = ("top", "oblique"), pooling: str = "cls",
                 size: int = 224, allow_stand_in: bool = True) -> None:
        if pooling not in ("cls", "mean"):
            raise BaselineError(f"pooling must be 'cls' or 'mean', got {pooling!r}")
        if not views:
            raise BaselineError("views must name at least one view")
        self.model = model
        self._backbone = backbone
        self._note = ""
        self.views = tuple(views)
        self.pooling = pooling
        self.size = int(size)
        self.allow_stand_in = bool(allow_stand_in)

    def backbone(self) -> DinoBackbone | StandInDescriptor:
        """The feature extractor (loaded once)."""
        if self._backbone is None:
            self._backbone, self._note = feature_extractor(self.model,
                                                           allow_stand_in=self.allow_stand_in)
        return self._backbone

    def _rank(self, task: str, candidates: list[Any], source: Any, *, seed: int) -> Ranking:
        backbone = self.backbone()
        tools = [source, *candidates]
        renders = [render_tool_views(task, t, seed=seed, views=self.views, size=self.size)
                   for t in tools]
        per_view: dict[str, dict[str, float]] = {}
        for view in self.views:
            feats = backbone.global_features([r[view].rgb for r in renders],
                                             [r[view].mask for r in renders],
                                             pooling=self.pooling)
            sims = cosine_similarity(feats[:1], feats[1:])[0]
            per_view[view] = {t.name: float(s) for t, s in zip(candidates, sims, strict=True)}
        scores = {t.name: float(np.mean([per_view[v][t.name] for v in self.views]))
                  for t in candidates}
        is_dino = bool(getattr(backbone, "is_dino", False))
        label = (f"{backbone.label}, {self.pooling} token, views {'+'.join(self.views)}"
                 if is_dino else f"visual-similarity ({backbone.label})")
        details: dict[str, Any] = {"per_view": per_view, "views": list(self.views),
                                   "pooling": self.pooling, "size": self.size}
        if self._note:
            details["why_stand_in"] = self._note
        return Ranking.from_scores(self.method if is_dino else self.stand_in_method, scores,
                                   label=label, details=details)

