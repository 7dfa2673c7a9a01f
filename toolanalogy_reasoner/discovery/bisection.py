"""Bisection for the ends of a working range, in slider units.

The exhaustive procedure tests a fixed grid of sliders per feature and then refines each end
of the working range. Here each side of the source (slider 0, which works) is searched on its
own (:class:`EndSearch`): first the edit scale's end (slider -1 or +1); if it works, that side
of the range is open (it reaches the end of what the editor can make); if it fails, the
interval between the last working slider and the first failing one is halved until it is at
most ``resolution`` wide. The range's end is the last working slider, a tested edit, like the
exhaustive procedure's boundary tools.

With ``resolution = 0.125`` a closed side costs 4 edits (the end and 3 halvings) and an open
side 1, against 5 grid edits and 2 refinements per side before. Bisection assumes the success
rate changes once between the source and the end; a working island beyond a failing slider is
not found (the exhaustive grid's contiguous range does not join one either).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from toolanalogy_reasoner.discovery.stats import DiscoveryError

__all__ = ["EndSearch", "bisect_end"]


@dataclasses.dataclass
class EndSearch:
    """The search for one end of a working range (one side of the source).

    Attributes:
        side: -1 (the low end) or +1 (the high end).
        resolution: Widest final interval between the last working and the first failing
            slider.
        working: The outermost slider known to work (starts at the source, 0).
        failing: The innermost slider known to fail beyond it (None until one fails).
        tested: ``{slider: works}`` of every slider this search asked about.
    """

    side: int
    resolution: float = 0.125
    working: float = 0.0
    failing: float | None = None
    tested: dict[float, bool] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.side not in (-1, 1):
            raise DiscoveryError(f"side must be -1 or +1, got {self.side!r}")
        if not 0.0 < self.resolution < 1.0:
            raise DiscoveryError(f"resolution must be in (0, 1) slider units, got "
                                 f"{self.resolution}")

    @property
    def done(self) -> bool:
        """The end is known: the edit scale's end works, or the interval is narrow enough."""
        if self.failing is None:
            return float(self.side) in self.tested
        return abs(self.failing - self.working) <= self.resolution + 1e-12

    @property
    def open(self) -> bool:
        """No failing slider was found on this side: the range reaches the edit scale's end."""
        return self.failing is None

    def next_slider(self) -> float | None:
        """The slider to test next (None when :attr:`done`)."""
        if self.done:
            return None
        if self.failing is None:
            return float(self.side)
        return round(0.5 * (self.working + self.failing), 12)

    def update(self, slider: float, works: bool) -> None:
        """Record the verdict on ``slider`` (a slider this search asked for, or any slider on
        its side: a working one beyond the last known failure is kept out of the interval,
        since the range stays contiguous)."""
        s = float(slider)
        if s * self.side <= 0.0:
            raise DiscoveryError(f"slider {s} is not on side {self.side:+d} of the source")
        self.tested[s] = bool(works)
        beyond_failure = self.failing is not None and s * self.side >= self.failing * self.side
        if works and not beyond_failure and s * self.side > self.working * self.side:
            self.working = s
        elif not works and (self.failing is None or s * self.side < self.failing * self.side):
            self.failing = s
            if self.working * self.side >= s * self.side:  # an inner working value was wrong
                self.working = max((t for t, ok in self.tested.items()
                                    if ok and t * self.side < s * self.side),
                                   key=lambda t: t * self.side, default=0.0)


def bisect_end(works: Callable[[float], bool], side: int, *,
               resolution: float = 0.125) -> EndSearch:
    """Search one end with a verdict function ``works(slider) -> bool`` (one call per edit).

    Returns:
        The finished :class:`EndSearch`; ``working`` is the range's end on that side.
    """
    search = EndSearch(side, resolution)
    while (slider := search.next_slider()) is not None:
        search.update(slider, works(slider))
    return search
