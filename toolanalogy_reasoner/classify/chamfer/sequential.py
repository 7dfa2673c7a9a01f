"""The sequential optimiser (``method="sequential"``): the paper's search, our reference.

Three stages, with a better start and a continuous finish than the paper's:

(a) **Multi-start.** The source and every node of a coarse slider lattice (bin centres,
    ``start_levels`` per causal slider, built once per classifier: :func:`start_nodes`) are
    aligned on their own, and the best node starts the search. With nuisance sliders the best
    ``race_starts`` nodes by that cost each first get one short refinement (a race), and the
    best after it starts the search: a node holds the nuisance sliders at the source value, so
    its own cost can rank a node far from the object's sliders above the one nearest them, and
    a few coordinate steps let each node shed that bias. From the source alone, an object
    whose blade is longer than its shaft gets the source's shaft laid along its blade (PCA's
    major axis), and the grid search then ends at a range bound (measured: the gross misfits of
    the held-out sticks, angle at its end and diameter 8-15 steps off, all had this; their true
    sliders scored 3 mm against 16-20 mm for the fit).
(b) **The paper's grid.** For each fitted feature in turn its slider is sampled on a uniform
    grid (``grid_values``, 11 by default); each candidate is edited, sampled, re-aligned with a
    few ICP iterations (from the old pose and from the centroid-matched one, the better) and
    scored, and the best value is kept before moving to the next feature; the whole sweep runs
    twice (``passes``).
(c) **Continuous refinement** (:func:`refine`, ``refine_steps``: coordinate steps with
    parabolic interpolation and Hooke-Jeeves pattern moves, the step halving), run from the
    grid's result and from the start itself; the lower cost wins. The grid's spacing is one
    discovery sweep step, so without (c) a value is only known to half a step.

The fast optimiser ends with the same refinement, with fewer steps.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence

import numpy as np

from toolanalogy_reasoner.classify.chamfer.objective import Candidate, CandidateMaker, Problem
from toolanalogy_reasoner.errors import ClassificationError

__all__ = ["refine", "search_sequential", "start_nodes"]

#: ``(cost [m], candidate, pose (4, 4))`` of a search's best candidate so far.
Scored = tuple[float, Candidate, np.ndarray]


def start_nodes(maker: CandidateMaker, spanned: int | None = None) -> list[Candidate]:
    """The multi-start candidates: the source tool first, then the nodes of a coarse lattice at
    bin centres of each slider's range (``start_levels`` per slider, at most ``start_cap``
    nodes); nodes the editor refuses are left out. The lattice spans the first ``spanned``
    sliders (default all); the others stay at the source value."""
    cfg = maker.config
    k = len(maker.fit_features)
    span = k if spanned is None else max(0, min(int(spanned), k))
    source = maker.candidate((0.0,) * k)
    if source is None:
        raise ClassificationError(
            f"the editor refuses the source tool itself with the sliders {maker.fit_features} "
            "at 0; two of them likely edit the same dimension: fit fewer features "
            "(fit_features=..., nuisance_features=...)")
    nodes = [source]
    per_axis = 0
    if span and cfg.start_levels > 1:
        per_axis = min(cfg.start_levels, int(math.floor(cfg.start_cap ** (1.0 / span) + 1e-9)))
    if per_axis > 1:
        levels = [-1.0 + (2 * i + 1) / per_axis for i in range(per_axis)]
        for head in itertools.product(levels, repeat=span):
            if all(abs(v) < 1e-9 for v in head):
                continue  # the source, already first
            cand = maker.candidate((*head, *(0.0,) * (k - span)))
            if cand is not None:
                nodes.append(cand)
    return nodes


def search_sequential(problem: Problem, maker: CandidateMaker, nodes: Sequence[Candidate],
                      race: bool = False) -> tuple[Candidate, np.ndarray, int]:
    """The sequential search from the start ``nodes``: the best candidate, its pose (4, 4) and
    the live edits made. ``race``: race the best ``race_starts`` nodes before choosing the
    start (for fits with nuisance sliders, which the nodes hold at the source value)."""
    cfg = problem.config
    k = len(maker.fit_features)
    if cfg.start_levels == 0 or not k:
        cost, pose = problem.align(nodes[0])
        starts: list[Scored] = [(cost, nodes[0], pose)]
    else:
        starts = _multistart(problem, maker, nodes, race)[:cfg.start_keep]
    best: Scored = (math.inf, nodes[0], np.eye(4))
    for cost, cand, pose in starts:
        # The paper's grid passes, then the continuous refinement from where they end; and the
        # refinement from the start itself: coordinate-wise grid lines over features that
        # compensate for each other (a shorter shaft with a longer blade folded back along it)
        # can lead from a good start into the wrong valley, which the refinement's small steps
        # and pattern moves do not leave. The lower cost wins.
        grid = _grid_passes(problem, maker, (cost, cand, pose))
        for result in (refine(problem, maker, grid, cfg.refine_steps),
                       refine(problem, maker, (cost, cand, pose),
                              (cfg.start_step, *cfg.refine_steps))):
            if result[0] < best[0]:
                best = result
    return best[1], best[2], problem.edits


def _multistart(problem: Problem, maker: CandidateMaker, nodes: Sequence[Candidate],
                race: bool) -> list[Scored]:
    """Align every node on its own (PCA + a few ICP steps on the coarse points), re-score the
    best few on the search points and, with ``race``, race them (``race_starts``: one short
    refinement each); ``(cost, candidate, pose)`` best first."""
    cfg = problem.config
    racing = cfg.race_starts if race else 0
    coarse = []
    for order, cand in enumerate(nodes):
        cost, pose = problem.align(cand, cfg.coarse_icp_iterations, starts=cfg.coarse_starts,
                                   final=False, coarse=True)
        coarse.append((cost, order, cand, pose))
    coarse.sort(key=lambda item: (item[0], item[1]))
    out = []
    for _, order, cand, pose in coarse[:max(1, cfg.start_keep + 1, racing)]:
        cost, pose = problem.evaluate(cand, pose, cfg.initial_icp_iterations)
        if racing:
            cost, cand, pose = refine(problem, maker, (cost, cand, pose), (cfg.start_step,),
                                      sweeps=cfg.race_sweeps)
        out.append((cost, order, cand, pose))
    out.sort(key=lambda item: (item[0], item[1]))
    return [(c, cand, pose) for c, _, cand, pose in out]


def _grid_passes(problem: Problem, maker: CandidateMaker, start: Scored) -> Scored:
    """The paper's sequential search: per feature a uniform grid over the whole slider range,
    keeping the best value before moving on; ``passes`` sweeps."""
    cfg = problem.config
    k = len(maker.fit_features)
    grid = np.linspace(-1.0, 1.0, cfg.grid_values)
    best_cost, best, best_t = start
    for _ in range(cfg.passes if k else 0):
        for j in range(k):
            line_best = (best_cost, best, best_t)
            for value in grid:
                sliders = list(best.sliders)
                if abs(sliders[j] - value) < 1e-12:
                    continue  # the saved best cloud: already scored
                sliders[j] = float(value)
                cand = maker.live(problem, sliders)
                if cand is None:
                    continue
                cost, pose = problem.evaluate_edit(cand, best, best_t,
                                                   cfg.candidate_icp_iterations)
                if cost < line_best[0]:
                    line_best = (cost, cand, pose)
            best_cost, best, best_t = line_best
    return best_cost, best, best_t


@dataclasses.dataclass
class _Best:
    """The refinement's best candidate so far (updated in place)."""

    cost: float
    cand: Candidate
    pose: np.ndarray


def refine(problem: Problem, maker: CandidateMaker, start: Scored,
           steps: Sequence[float], sweeps: int | None = None) -> Scored:
    """Continuous refinement: a coordinate search with a parabola through each slider's three
    points (the best and one step either side), the step halving through ``steps``.

    Every candidate is a live edit re-aligned from the best pose, so the sliders end at
    sub-grid values. After each sweep that helped, pattern moves (Hooke-Jeeves) repeat the
    sweep's net move while it helps: features that trade off against each other (a longer
    shaft with a shorter blade) form diagonal valleys that single coordinates climb slowly.
    ``sweeps`` caps the sweeps per step (default ``refine_sweeps``).
    """
    cfg = problem.config
    k = len(maker.fit_features)
    best = _Best(*start)
    for h in steps if k else ():
        for _ in range(cfg.refine_sweeps if sweeps is None else sweeps):
            base, base_cost = best.cand.sliders, best.cost
            for j in range(k):
                _coordinate_step(problem, maker, best, j, h)
            if best.cost >= base_cost:
                break  # no coordinate helped at this step: take a smaller one
            _pattern_moves(problem, maker, best, base)
    return best.cost, best.cand, best.pose


def _score(problem: Problem, maker: CandidateMaker, best: _Best,
           sliders: Sequence[float]) -> tuple[float, Candidate | None, np.ndarray]:
    """A live edit re-aligned from the best candidate's pose: its cost, candidate and pose."""
    cand = maker.live(problem, sliders)
    if cand is None:
        return math.inf, None, best.pose
    cost, pose = problem.evaluate_edit(cand, best.cand, best.pose,
                                       problem.config.refine_icp_iterations)
    return cost, cand, pose


def _coordinate_step(problem: Problem, maker: CandidateMaker, best: _Best, j: int,
                     h: float) -> None:
    """Try slider ``j`` one step ``h`` either side and at the parabola's minimum; keep the
    best if it beats the current best."""
    centre = best.cand.sliders[j]
    trial: dict[float, tuple[float, Candidate | None, np.ndarray]] = {}
    for d in (-h, h):
        if -1.0 <= centre + d <= 1.0:
            sliders = list(best.cand.sliders)
            sliders[j] = centre + d
            trial[d] = _score(problem, maker, best, sliders)
    if len(trial) == 2:
        lo, hi = trial[-h][0], trial[h][0]
        curvature = lo - 2.0 * best.cost + hi
        if math.isfinite(curvature) and curvature > 0:
            x = float(np.clip(0.5 * h * (lo - hi) / curvature, -h, h))
            if 0.1 * h < abs(x) < 0.9 * h:
                sliders = list(best.cand.sliders)
                sliders[j] = float(np.clip(centre + x, -1.0, 1.0))
                trial[x] = _score(problem, maker, best, sliders)
    move = min(trial, key=lambda d: trial[d][0], default=None)
    if move is not None and trial[move][0] < best.cost:
        cost, cand, pose = trial[move]
        assert cand is not None
        best.cost, best.cand, best.pose = cost, cand, pose


def _pattern_moves(problem: Problem, maker: CandidateMaker, best: _Best,
                   base: tuple[float, ...]) -> None:
    """Repeat the net move from ``base`` to the best sliders while it lowers the cost."""
    for _ in range(problem.config.refine_sweeps):
        ahead = [float(np.clip(2 * b - a, -1.0, 1.0))
                 for a, b in zip(base, best.cand.sliders, strict=True)]
        cost, cand, pose = _score(problem, maker, best, ahead)
        if cand is None or cost >= best.cost:
            break
        base = best.cand.sliders
        best.cost, best.cand, best.pose = cost, cand, pose
