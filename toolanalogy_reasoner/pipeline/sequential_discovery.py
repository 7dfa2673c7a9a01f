"""Sequential discovery: bisect each working-range end, with sequential seeds, on one pool.

:func:`discover_sequentially` replaces the exhaustive sweep (10 edits per feature on every seed,
then refinement rounds) with one search per side of every feature
(:class:`~toolanalogy_reasoner.discovery.bisection.EndSearch`): the edit scale's end first, then
halvings of the interval between the last working and the first failing slider. Each edit's
seeds run in batches and stop once the truncated SPRT
(:class:`~toolanalogy_reasoner.discovery.sequential.SequentialTest`) gives its verdict. Every
round gathers the next batch of every search, across all features, into one sweep on the one
executor, so the pool stays busy however the features' searches interleave. The edits found go
into the same :class:`~toolanalogy_reasoner.pipeline.run_state.Discovery` as the exhaustive
sweep's, so the permutation test, the Holm correction and the working ranges are computed the
same way from them.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

from toolanalogy_reasoner.counterfactuals import Counterfactual, make_counterfactual
from toolanalogy_reasoner.discovery.bisection import EndSearch
from toolanalogy_reasoner.discovery.sequential import UNDECIDED, WORKS, SequentialTest
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.pipeline.run_state import Discovery

__all__ = ["DEFAULT_RESOLUTION", "SequentialRun", "discover_sequentially"]

DEFAULT_RESOLUTION = 0.125  # [slider] widest interval left between a working and a failing edit


@dataclasses.dataclass(frozen=True)
class SequentialRun:
    """What the sequential search did.

    Attributes:
        test: The sequential test the edits' seeds stopped by.
        rounds: Sweeps submitted (each holds every search's next batch).
        searches: ``{feature: {"low": EndSearch, "high": EndSearch}}``.
        seeds_per_edit: ``{tool hash: seeds run}``.
        refused: ``(feature, slider)`` edits the editor could not make (counted as the end of
            what can be tested on that side).
        seconds: Wall time [s].
    """

    test: SequentialTest
    rounds: int
    searches: dict[str, dict[str, EndSearch]]
    seeds_per_edit: dict[str, int]
    refused: tuple[tuple[str, float], ...]
    seconds: float

    def to_json(self) -> dict:
        """JSON-ready summary (per feature and side: tested sliders and verdicts, the end)."""
        return {"rounds": self.rounds, "refused": [list(r) for r in self.refused],
                "seconds": self.seconds,
                "seeds_per_edit": {"min": min(self.seeds_per_edit.values(), default=0),
                                   "max": max(self.seeds_per_edit.values(), default=0),
                                   "total": sum(self.seeds_per_edit.values()),
                                   "edits": len(self.seeds_per_edit)},
                "searches": {f: {side: {"end": s.working, "open": s.open,
                                        "tested": {f"{k:+.4f}": v for k, v in
                                                   sorted(s.tested.items())}}
                                 for side, s in sides.items()}
                             for f, sides in self.searches.items()}}


def discover_sequentially(found: Discovery, *, test: SequentialTest,
                          resolution: float = DEFAULT_RESOLUTION,
                          say: Callable[[str], None] = lambda _line: None) -> SequentialRun:
    """Search both ends of every feature's working range (see the module docstring).

    ``found`` must hold each feature's end edits (sliders -1 and +1, as
    ``generate_counterfactuals(..., sliders=(-1, 1))`` makes them) and a runner whose seeds are
    ``0 .. test.max_seeds - 1``. The source runs on every seed. New edits are appended to
    ``found.data[feature].points`` (role ``"bisect"``); ``found.analyse()`` is called at the end.
    """
    started = time.perf_counter()
    runner, table = found.runner, found.table
    edits: dict[tuple[str, float], Counterfactual] = {}
    for name, d in found.data.items():
        for cf in d.points:
            edits[(name, round(float(cf.slider), 12))] = cf
    searches = {name: {"low": EndSearch(-1, resolution), "high": EndSearch(1, resolution)}
                for name in found.data}
    asked: dict[str, int] = {}
    refused: list[tuple[str, float]] = []
    requests = [(found.source, list(runner.seeds))]
    rounds = 0
    while True:
        for name, sides in searches.items():
            for search in sides.values():
                request = _advance(name, search, edits, found, test, asked, refused, table)
                if request is not None:
                    requests.append(request)
        if not requests:
            break
        rounds += 1
        runner.run_seeds(requests)
        for tool, seeds in requests:
            asked[tool.content_hash] = max(asked.get(tool.content_hash, 0), max(seeds) + 1)
        requests = []
    found.analyse()
    run = SequentialRun(test, rounds, searches, {h: n for h, n in asked.items()
                                           if h != found.source.content_hash},
                        tuple(refused), time.perf_counter() - started)
    say(f"sequential search: {rounds} rounds, {len(run.seeds_per_edit)} edits, "
        f"{run.to_json()['seeds_per_edit']['total']} edit rollouts")
    return run


def _advance(name: str, search: EndSearch, edits: dict[tuple[str, float], Counterfactual],
             found: Discovery, test: SequentialTest, asked: dict[str, int],
             refused: list[tuple[str, float]], table: dict) -> tuple | None:
    """Move one search on as far as the verdicts known allow; the ``(tool, seeds)`` its
    current edit needs next, or None when the search is done."""
    while (slider := search.next_slider()) is not None:
        key = (name, slider)
        if key not in edits:
            try:
                cf = make_counterfactual(found.source, {name: slider}, features=table,
                                         role="bisect")
            except ReasonerError:
                refused.append(key)
                search.update(slider, False)  # cannot be made, so cannot be shown to work
                continue
            edits[key] = cf
            found.data[name].points.append(cf)
        tool = edits[key].tool
        n = asked.get(tool.content_hash, 0)
        verdict = test.verdict(found.runner.row(tool)[:n]) if n else UNDECIDED
        if verdict == UNDECIDED:
            return tool, list(range(n, test.next_seeds(n)))
        search.update(slider, verdict == WORKS)
    return None
