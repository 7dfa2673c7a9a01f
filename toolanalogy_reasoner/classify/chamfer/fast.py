"""The fast optimiser (``method="fast"``): the sequential kind of search on a precomputed lattice.

The joint grid of the judged (causal) sliders (at most ``lattice_cap`` nodes: 25 levels per
slider for two sliders, 5 for four; nuisance sliders stay at the source value on it, as on the
sequential search's start lattice) is edited, sampled and indexed once per classifier
(:func:`build_lattice`), so the lattice stages cost only KD-tree queries and ICP steps, no
edits:

(a) a coarse stage aligns each node of a 3-level sub-lattice on its own (PCA + ICP), which
    finds objects whose parts line up differently from the source's (a blade longer than the
    shaft);
(b) from the best two coarse nodes, a coordinate search scans each slider's lattice line in a
    window around the current best node, re-aligning each node with two point-to-plane ICP
    steps from the best node's pose;
(c) the best node's lattice neighbours are re-aligned more carefully, a quadratic is fitted to
    their costs, and its minimum (a sub-grid slider setting) is edited live once and kept if it
    scores better;
(d) a short continuous refinement with live edits (``fast_refine_steps``) of every fitted
    slider, nuisance ones included, as the sequential search ends. With four sliders the
    lattice is too coarse to end on: without (d), 29 of 30 held-out sticks had a value more
    than a sweep step off.

A lattice over the nuisance sliders too would leave too few levels per slider: with six
sliders and the default cap, two levels (the edit range's ends), no node near the source, and
fits of held-out sticks tens of centimetres off.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Mapping

import numpy as np

from toolanalogy_reasoner.classify.chamfer.config import FitConfig
from toolanalogy_reasoner.classify.chamfer.objective import (
    Candidate,
    CandidateMaker,
    Problem,
    shifted,
)
from toolanalogy_reasoner.classify.chamfer.sequential import refine
from toolanalogy_reasoner.errors import ClassificationError

__all__ = ["Lattice", "build_lattice", "lattice_levels", "search_fast"]

Index = tuple[int, ...]


@dataclasses.dataclass(frozen=True)
class Lattice:
    """The fast optimiser's precomputed joint lattice.

    Attributes:
        levels: Slider levels (L,) per lattice slider.
        nodes: ``{level index per lattice slider (k,): candidate}``; None where the editor
            refused.
        seconds: Wall time of the build [s].
        spanned: The lattice's sliders: the first ``spanned`` fitted sliders (the judged
            ones); any later (nuisance) slider is 0, the source value, on every node.
    """

    levels: np.ndarray
    nodes: Mapping[Index, Candidate | None]
    seconds: float
    spanned: int

    def node(self, idx: Index) -> Candidate:
        """A lattice node known to exist."""
        cand = self.nodes.get(idx)
        if cand is None:
            raise ClassificationError(f"lattice node {idx} is missing (the editor refused it)")
        return cand


def lattice_levels(k: int, config: FitConfig) -> np.ndarray:
    """Slider levels (L,) per feature of a lattice over ``k`` sliders (L^k <= cap)."""
    if k == 0:
        return np.zeros(1)
    levels = int(math.floor(config.lattice_cap ** (1.0 / k) + 1e-9))
    levels = max(2, min(config.max_levels, levels))
    return np.linspace(-1.0, 1.0, levels)


def build_lattice(maker: CandidateMaker, spanned: int | None = None) -> Lattice:
    """Edit, sample and index every node of the lattice; nodes the editor refuses are None
    (skipped during the search). As for :func:`~.sequential.start_nodes`, the lattice spans
    the first ``spanned`` fitted sliders (default all); the others stay at the source value."""
    start = time.perf_counter()
    k = len(maker.fit_features)
    span = k if spanned is None else max(0, min(int(spanned), k))
    levels = lattice_levels(span, maker.config)
    nodes = {idx: maker.candidate([*(float(levels[i]) for i in idx), *(0.0,) * (k - span)])
             for idx in itertools.product(range(len(levels)), repeat=span)}
    return Lattice(levels, nodes, time.perf_counter() - start, span)


def search_fast(problem: Problem, maker: CandidateMaker,
                lattice: Lattice) -> tuple[Candidate, np.ndarray, int]:
    """The fast search: the best candidate, its pose (4, 4) and the live edits made."""
    cfg = problem.config
    k = lattice.spanned
    start_idx = tuple([int(np.argmin(np.abs(lattice.levels)))] * k)
    if lattice.nodes[start_idx] is None:
        raise ClassificationError("the editor refused the lattice node nearest the source "
                                  "tool; check the features' ranges")
    # (a), then (b) from the best few coarse nodes; the best result wins.
    scored = _coarse_stage(problem, lattice, k, start_idx)
    best_cost, best_t, best_idx = math.inf, np.eye(4), start_idx
    for _, _, idx, pose in scored[:max(1, cfg.search_starts)]:
        # Re-score on the search points (the coarse cost used fewer).
        cost, pose = problem.evaluate(lattice.node(idx), pose, cfg.node_icp_iterations)
        result = _coordinate_search(problem, lattice, idx, cost, pose)
        if result[1] < best_cost:
            best_idx, best_cost, best_t = result
    best, best_cost, best_t = _polish(problem, maker, lattice, best_idx, best_cost, best_t, k)
    if not k:
        best_cost, best_t = problem.evaluate(best, best_t, cfg.polish_icp_iterations)
    elif cfg.fast_refine_steps:
        # (d) A short continuous refinement with live edits: a lattice node is only known to
        # half a level.
        best_cost, best, best_t = refine(problem, maker, (best_cost, best, best_t),
                                         cfg.fast_refine_steps)
    return best, best_t, problem.edits


def _coarse_stage(problem: Problem, lattice: Lattice, k: int, start_idx: Index
                  ) -> list[tuple[float, int, Index, np.ndarray]]:
    """(a) Every node of a coarse sub-lattice (and the source's) aligned on its own (PCA starts
    and a few ICP steps), so a start whose parts line up differently from the source's (a blade
    longer than the shaft) is still found; ``(cost, order, index, pose)`` best first."""
    cfg = problem.config
    n_levels = len(lattice.levels)
    per_axis = max(2, min(cfg.coarse_levels, n_levels,
                          int(math.floor(cfg.coarse_cap ** (1.0 / max(k, 1)) + 1e-9))))
    # Bin centres of the slider range: levels at 1/6, 1/2, 5/6 of it for 3 per axis.
    coarse = sorted({int(round((i + 0.5) / per_axis * (n_levels - 1))) for i in range(per_axis)})
    starts = list(itertools.product(coarse, repeat=k)) if k else [start_idx]
    if start_idx not in starts:
        starts.append(start_idx)
    scored: list[tuple[float, int, Index, np.ndarray]] = []
    for idx in starts:
        cand = lattice.nodes[idx]
        if cand is None:
            continue
        cost, pose = problem.align(cand, cfg.coarse_icp_iterations, starts=cfg.coarse_starts,
                                   final=False, coarse=True)
        scored.append((cost, len(scored), idx, pose))
    scored.sort(key=lambda item: (item[0], item[1]))
    return scored


def _coordinate_search(problem: Problem, lattice: Lattice, best_idx: Index, best_cost: float,
                       best_t: np.ndarray) -> tuple[Index, float, np.ndarray]:
    """(b) Coordinate search on the lattice in windows around the best node.

    Each node starts from the best node's pose, shifted so that the two clouds' centroids
    coincide, and is re-aligned with a few ICP steps.
    """
    cfg = problem.config
    n_levels = len(lattice.levels)
    for _ in range(cfg.rounds):
        moved = False
        for j in range(len(best_idx)):
            anchor = lattice.node(best_idx)
            costs: dict[int, float] = {best_idx[j]: best_cost}
            poses: dict[int, np.ndarray] = {best_idx[j]: best_t}
            for level in range(max(0, best_idx[j] - cfg.window),
                               min(n_levels - 1, best_idx[j] + cfg.window) + 1):
                idx = best_idx[:j] + (level,) + best_idx[j + 1:]
                cand = lattice.nodes[idx]
                if level == best_idx[j] or cand is None:
                    continue
                costs[level], poses[level] = problem.evaluate(
                    cand, shifted(best_t, anchor, cand), cfg.node_icp_iterations)
            level = min(costs, key=lambda lv: (costs[lv], abs(lv - best_idx[j])))
            if level != best_idx[j]:
                moved = True
                best_idx = best_idx[:j] + (level,) + best_idx[j + 1:]
                best_cost, best_t = costs[level], poses[level]
        if not moved:
            break
    return best_idx, best_cost, best_t


def _polish(problem: Problem, maker: CandidateMaker, lattice: Lattice, best_idx: Index,
            best_cost: float, best_t: np.ndarray, k: int
            ) -> tuple[Candidate, float, np.ndarray]:
    """(c) Re-align the best node's lattice neighbours more carefully, move to the best of
    them, fit a quadratic to their costs and try its minimum (a sub-grid slider setting,
    edited live once)."""
    cfg = problem.config
    best = lattice.node(best_idx)
    for _ in range(2 if k else 0):
        if 3 ** k <= cfg.neighbourhood_cap:
            offsets = list(itertools.product((-1, 0, 1), repeat=k))
        else:  # the centre and its 2k neighbours along the axes
            offsets = [(0,) * k] + [tuple(d if i == j else 0 for i in range(k))
                                    for j in range(k) for d in (-1, 1)]
        table: dict[Index, tuple[float, np.ndarray]] = {}
        for off in offsets:
            idx = tuple(b + o for b, o in zip(best_idx, off, strict=True))
            cand = lattice.nodes.get(idx)
            if cand is None:  # off the lattice, or refused by the editor
                continue
            table[off] = problem.evaluate(cand, shifted(best_t, best, cand),
                                          cfg.polish_icp_iterations)
        winner = min(table, key=lambda o: table[o][0])
        best_idx = tuple(b + o for b, o in zip(best_idx, winner, strict=True))
        best = lattice.node(best_idx)
        best_cost, best_t = table[winner]
        if any(winner):
            continue  # moved: refine again around the new best node
        if cfg.refine:
            x = quadratic_minimum({o: c for o, (c, _) in table.items()}, k)
            if x is not None and np.abs(x).max() > 0.05:
                step = float(lattice.levels[1] - lattice.levels[0])
                sliders = [float(v) for v in best.sliders]  # lattice sliders first
                for j, xi in enumerate(x):
                    sliders[j] = float(np.clip(sliders[j] + xi * step, -1.0, 1.0))
                cand = maker.live(problem, sliders)
                if cand is not None:
                    cost, pose = problem.evaluate(cand, shifted(best_t, best, cand),
                                                  cfg.polish_icp_iterations)
                    if cost < best_cost:
                        best, best_cost, best_t = cand, cost, pose
        break
    return best, best_cost, best_t


def quadratic_minimum(costs: Mapping[Index, float], k: int) -> np.ndarray | None:
    """Minimum (k,) [lattice steps, within +-0.5] of a quadratic fitted to costs at offsets.

    ``costs`` maps lattice offsets in {-1, 0, 1}^k to costs. Returns None when the fit is not
    convex; with too few points for a full quadratic, separable parabolas along each axis.
    """
    pts = [(np.asarray(o, dtype=float), c) for o, c in costs.items() if math.isfinite(c)]
    pairs = [(i, j) for i in range(k) for j in range(i, k)]
    if len(pts) < 1 + k + len(pairs):
        x = np.zeros(k)
        for j in range(k):
            e = tuple(1 if i == j else 0 for i in range(k))
            m = tuple(-1 if i == j else 0 for i in range(k))
            z = (0,) * k
            if not all(o in costs and math.isfinite(costs[o]) for o in (e, m, z)):
                continue
            denom = costs[m] - 2 * costs[z] + costs[e]
            if denom > 0:
                x[j] = 0.5 * (costs[m] - costs[e]) / denom
        return np.clip(x, -0.5, 0.5)
    rows = [[1.0, *o, *(o[i] * o[j] for i, j in pairs)] for o, _ in pts]
    coef, *_ = np.linalg.lstsq(np.asarray(rows), np.asarray([c for _, c in pts]), rcond=None)
    grad = coef[1:1 + k]
    hess = np.zeros((k, k))
    for (i, j), c in zip(pairs, coef[1 + k:], strict=True):
        hess[i, j] += c if i != j else 2 * c
        if i != j:
            hess[j, i] += c
    if np.any(np.linalg.eigvalsh(hess) <= 0):
        return None
    return np.clip(np.linalg.solve(hess, -grad), -0.5, 0.5)
