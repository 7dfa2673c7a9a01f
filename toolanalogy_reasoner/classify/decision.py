"""Deciding whether a candidate can stand in for the source tool, and saying why.

Every classifier of the reasoner ends here. The Chamfer classifier, the Selector (which adds
the weighed mass), the VLM boundary classifier and the benchmark's feature ablation all hand
their values to a :class:`DecisionRule` and get a :class:`Decision` back, with one line of
explanation.

Values come as estimate types:

* :class:`Measured`: a value read off the fitted tool or a measurement that is good as given;
* :class:`LowerBound`: a measurement that only bounds the value from below, e.g. a mass from a
  lift that could not hold the object steadily. A lower bound can show that an object is too
  heavy, never that it is too light: at or above the range's low end it is checked like a
  measurement; below it, it proves nothing, and the feature stays unchecked.

:class:`WorkingRangeRule` is the paper's rule: an object is suitable when every causal value
that can be checked lies inside its working range. Its margin (the ranking score) is the
smallest distance of a checked value to a tested end of its range, in range widths. The
learned alternative, :class:`~toolanalogy_reasoner.classify.success_model.SuccessModelRule`,
predicts the probability of success from the same values;
:func:`~toolanalogy_reasoner.classify.success_model.model_rule` gives the rule a model file
names as its default.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Protocol

__all__ = [
    "Decision",
    "DecisionRule",
    "Estimate",
    "FeatureRange",
    "LowerBound",
    "Measured",
    "Violation",
    "WorkingRangeRule",
    "decide_by_votes",
    "format_range",
    "format_value",
    "second_opinion",
    "second_opinion_skipped",
]


# ----------------------------------------------------------------------------- estimates
@dataclasses.dataclass(frozen=True)
class Measured:
    """A value known as measured [feature unit].

    Attributes:
        value: The value.
        std: Its standard deviation [feature unit] when the measurement has one (0: exact).
            The working-range rule ignores it; the success model averages over it. The
            Chamfer fit gives none today, so its values come with 0.
    """

    value: float
    std: float = 0.0


@dataclasses.dataclass(frozen=True)
class LowerBound:
    """A value known only from below [feature unit].

    Attributes:
        value: The bound: the true value is at least this.
        why: Why only a bound, in words (quoted in the explanation).
        source: What produced it, e.g. ``"weighing"``.
    """

    value: float
    why: str = ""
    source: str = "measurement"


Estimate = Measured | LowerBound


# ----------------------------------------------------------------------------- results
class Violation(tuple):
    """A causal value outside its working range: ``(feature, value, lo, hi)`` [feature unit]."""

    __slots__ = ()

    def __new__(cls, feature: str, value: float, lo: float, hi: float) -> Violation:
        return tuple.__new__(cls, (feature, float(value), float(lo), float(hi)))

    feature = property(lambda self: self[0])
    value = property(lambda self: self[1])
    lo = property(lambda self: self[2])
    hi = property(lambda self: self[3])

    def __getnewargs__(self) -> tuple:
        return tuple(self)

    def __repr__(self) -> str:
        return (f"Violation(feature={self[0]!r}, value={self[1]:.6g}, lo={self[2]:.6g}, "
                f"hi={self[3]:.6g})")


@dataclasses.dataclass(frozen=True)
class Decision:
    """A rule's verdict on one candidate.

    Attributes:
        suitable: The candidate can stand in for the source tool.
        inferred: ``{feature: value}`` [feature unit] of every value the rule was given
            (lower bounds included, checked or not).
        violations: Checked values outside their ranges, worst (most negative margin) first.
        unchecked: Features of the rule that could not be checked (no value, or a lower bound
            below the range's low end).
        deciding_feature: The feature that decided (None when nothing was checked).
        margin: The rule's ranking score, higher is better, negative when rejected. The
            working-range rule: the smallest signed distance of a checked value to its range's
            nearest tested end, in range widths (``inf`` when nothing was checked); the success
            model: the predicted probability of success minus its threshold.
        explanation: One line naming the deciding feature.
        probability: The predicted probability of success (rules that predict one).
        in_support: Whether the values lie inside the training data's support (rules that
            test it; False means the rule abstained and rejected).
    """

    suitable: bool
    inferred: dict[str, float]
    violations: tuple[Violation, ...]
    unchecked: tuple[str, ...]
    deciding_feature: str | None
    margin: float
    explanation: str
    probability: float | None = None
    in_support: bool | None = None


class DecisionRule(Protocol):
    """What turns a candidate's feature values into a :class:`Decision`."""

    name: str

    def decide(self, values: Mapping[str, Estimate]) -> Decision:
        """The verdict on values ``{feature: estimate}``."""
        ...


# ----------------------------------------------------------------------------- the rule
@dataclasses.dataclass(frozen=True)
class FeatureRange:
    """A causal feature's working range.

    Attributes:
        lo, hi: The range [unit].
        unit: The feature's unit (``"m"``, ``"rad"``, ``"kg"``, ...), for the explanation.
        lo_open, hi_open: The end is only the edit scale's end (no edit beyond it was seen to
            fail): the margin ignores it for a value inside the range.
    """

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False


class WorkingRangeRule:
    """The paper's rule: suitable when every checkable causal value lies in its working range.

    Args:
        ranges: ``{causal feature: FeatureRange}``, in the order the explanation lists them.
    """

    name = "working-range"

    def __init__(self, ranges: Mapping[str, FeatureRange]) -> None:
        self.ranges = dict(ranges)

    def checked(self, values: Mapping[str, Estimate]) -> dict[str, float]:
        """The values the rule checks: ``{feature: value}`` of the rule's features that have a
        measurement, or a lower bound at or above the range's low end."""
        out = {}
        for feat, spec in self.ranges.items():
            est = values.get(feat)
            if est is None or (isinstance(est, LowerBound) and est.value < spec.lo):
                continue
            out[feat] = float(est.value)
        return out

    def suitable(self, values: Mapping[str, Estimate]) -> bool:
        """Whether every checked value lies in its range (:meth:`decide` without the rest)."""
        return all(self.ranges[f].lo <= v <= self.ranges[f].hi
                   for f, v in self.checked(values).items())

    def decide(self, values: Mapping[str, Estimate]) -> Decision:
        """The verdict, margin and explanation for values ``{feature: estimate}``."""
        inferred = {f: float(e.value) for f, e in values.items()}
        checked = self.checked(values)
        unchecked = tuple(f for f in self.ranges if f not in checked)
        margins = {f: self._margin(f, v) for f, v in checked.items()}
        violations = sorted((Violation(f, v, self.ranges[f].lo, self.ranges[f].hi)
                             for f, v in checked.items()
                             if not self.ranges[f].lo <= v <= self.ranges[f].hi),
                            key=lambda v: margins[v.feature])
        deciding = violations[0].feature if violations else (
            min(margins, key=lambda f: margins[f]) if margins else None)
        explanation = self._explain(inferred, violations, deciding, n_checked=len(checked),
                                    untested=bool(margins) and min(margins.values()) >= 1.0)
        explanation += self._explain_bounds(values, unchecked)
        return Decision(suitable=not violations, inferred=inferred,
                        violations=tuple(violations), unchecked=unchecked,
                        deciding_feature=deciding,
                        margin=float(min(margins.values())) if margins else math.inf,
                        explanation=explanation)

    def _margin(self, feat: str, value: float) -> float:
        """Signed distance inside the range to each end that edits were seen to fail beyond,
        in range widths. An end that is only the edit scale's end bounds nothing known, so a
        value there is not "close to failing" (a value beyond it still violates the range)."""
        spec = self.ranges[feat]
        lo, hi = spec.lo, spec.hi
        width = max(hi - lo, 1e-12)
        below = value - lo if (value < lo or not spec.lo_open) else width
        above = hi - value if (value > hi or not spec.hi_open) else width
        return min(below, above) / width

    def _explain(self, inferred: Mapping[str, float], violations: Sequence[Violation],
                 deciding: str | None, n_checked: int, untested: bool) -> str:
        if violations:
            text = "rejected: " + _outside(violations[0], self.ranges[violations[0].feature])
            if len(violations) > 1:
                others = ", ".join(_outside(w, self.ranges[w.feature], short=True)
                                   for w in violations[1:])
                text += f"; also outside: {others}"
            return text
        if deciding is None:
            return "suitable: no causal feature could be checked"
        spec = self.ranges[deciding]
        n = n_checked
        lead = "no range end was seen to fail, e.g." if untested else "closest to a tested bound:"
        return (f"suitable: {n} causal feature{'s' if n != 1 else ''} within the working "
                f"ranges; {lead} {deciding} "
                f"{_format_in(inferred[deciding], spec.lo, spec.hi, spec.unit)} (working range "
                f"{format_range(spec.lo, spec.hi, spec.unit)})")

    def _explain_bounds(self, values: Mapping[str, Estimate], unchecked: Sequence[str]) -> str:
        """What was not checked, and which checked values are only lower bounds."""
        text = ""
        if unchecked:
            text += "; not checked: " + ", ".join(
                f"{f} ({_why_unchecked(values.get(f), self.ranges[f].unit)})" for f in unchecked)
        for feat, est in values.items():
            if isinstance(est, LowerBound) and feat in self.ranges and feat not in unchecked:
                text += (f"; {feat} {est.value:.2f} {self.ranges[feat].unit} is only a lower "
                         f"bound ({est.why})")
        return text


def _why_unchecked(est: Estimate | None, unit: str) -> str:
    if isinstance(est, LowerBound):
        return f"the {est.source} gave only a lower bound, {est.value:.2f} {unit}: {est.why}"
    return "no estimate given"


def _outside(v: Violation, spec: FeatureRange, short: bool = False) -> str:
    value = _format_in(v.value, v.lo, v.hi, spec.unit)
    bounds = format_range(v.lo, v.hi, spec.unit)
    if short:
        return f"{v.feature} {value} ({bounds})"
    return f"{v.feature} {value} outside the working range {bounds}"


# ----------------------------------------------------------------------------- votes, opinions
def decide_by_votes(votes: Mapping[str, tuple[int, int]]) -> Decision:
    """The working-range rule on judgements instead of values (the VLM boundary classifier).

    Args:
        votes: ``{feature: (votes within range, votes outside)}``, in the order asked. A
            feature is within range on a strict majority (a tie counts as outside).

    Returns:
        The :class:`Decision`: suitable when every feature is within range; no values, no
        margin (NaN).
    """
    outside = [f for f, (yes, no) in votes.items() if not yes > no]
    total = {f: yes + no for f, (yes, no) in votes.items()}
    if not outside:
        detail = ", ".join(f"{f} {yes}/{total[f]}" for f, (yes, _no) in votes.items())
        explanation = f"suitable: every causal feature judged within range ({detail})"
    else:
        detail = "; ".join(f"{f} judged outside its working range by {votes[f][1]} of "
                           f"{total[f]} votes" for f in outside)
        explanation = f"rejected: {detail}"
    return Decision(suitable=not outside, inferred={}, violations=(), unchecked=(),
                    deciding_feature=outside[0] if outside else None, margin=math.nan,
                    explanation=explanation)


def second_opinion(fit: Decision, opinion: Decision, *, hollow: float,
                   unseen: str | None) -> Decision:
    """Combine the fit's decision with the VLM's for an object that looks hollow.

    The VLM judges the shape, so its verdict replaces the fit's geometric one; a feature a
    picture cannot show (``unseen``, the mass) keeps the fit's verdict.

    Args:
        fit: The decision from the Chamfer fit (and the weighing).
        opinion: The VLM boundary classifier's decision (:func:`decide_by_votes`).
        hollow: Share of observed points inside the fitted solid, in [0, 1].
        unseen: The feature only the fit's decision can reject (None: none).
    """
    unseen_ok = not any(v.feature == unseen for v in fit.violations)
    deciding = fit.deciding_feature
    if not opinion.suitable:
        deciding = opinion.deciding_feature or deciding
    explanation = (f"{opinion.explanation} (VLM second opinion: looks hollow, {hollow:.0%} of "
                   f"points inside the fitted solid; the Chamfer fit said: {fit.explanation})")
    if opinion.suitable and not unseen_ok:
        explanation = f"{fit.explanation}; VLM: {opinion.explanation}"
        deciding = unseen
    return dataclasses.replace(fit, suitable=bool(opinion.suitable and unseen_ok),
                               deciding_feature=deciding, explanation=explanation)


def second_opinion_skipped(fit: Decision, *, hollow: float, why: str) -> Decision:
    """The fit's decision, noting that the object looks hollow and why no VLM was asked."""
    return dataclasses.replace(fit, explanation=(
        f"{fit.explanation}; looks hollow ({hollow:.0%} of its points lie inside the fitted "
        f"solid): VLM second opinion skipped, {why}"))


# ----------------------------------------------------------------------------- formatting
def _unit_scale(unit: str, magnitude: float) -> tuple[float, str, int]:
    if unit == "rad":
        return 180.0 / math.pi, "°", 0
    if unit == "m":
        return (100.0, " cm", 1) if magnitude < 1.0 else (1.0, " m", 2)
    if unit == "m^2":
        return (1e4, " cm²", 0) if magnitude < 1.0 else (1.0, " m²", 2)
    if unit == "kg":
        return (1000.0, " g", 0) if magnitude < 0.1 else (1.0, " kg", 2)
    return 1.0, f" {unit}" if unit else "", 3


def format_value(value: float, unit: str) -> str:
    """A value in readable units: degrees for rad, cm or m for m, g or kg for kg."""
    scale, suffix, digits = _unit_scale(unit, abs(value))
    return f"{value * scale:.{digits}f}{suffix}"


def format_range(lo: float, hi: float, unit: str) -> str:
    """A range with one unit, e.g. ``"35°–110°"`` or ``"30.0–70.0 cm"``."""
    scale, suffix, digits = _unit_scale(unit, max(abs(lo), abs(hi)))
    if suffix == "°":
        return f"{lo * scale:.{digits}f}°–{hi * scale:.{digits}f}°"
    return f"{lo * scale:.{digits}f}–{hi * scale:.{digits}f}{suffix}"


def _format_in(value: float, lo: float, hi: float, unit: str) -> str:
    """The value in the same unit as its range (so 0.95 m next to 30–120 cm reads 95 cm)."""
    scale, suffix, digits = _unit_scale(unit, max(abs(lo), abs(hi)))
    return f"{value * scale:.{digits}f}{suffix}"
