"""Causal discovery: which features cause success, their working ranges, the model file.

* :mod:`~toolanalogy_reasoner.discovery.stats`: a seed-stratified permutation test per
  feature, with effect size and p-value (:func:`causal_test`, :func:`discover`).
* :mod:`~toolanalogy_reasoner.discovery.sequential`: the truncated SPRT that stops an edit's
  seeds once its verdict is clear (:class:`SequentialTest`), with its exact error rates.
* :mod:`~toolanalogy_reasoner.discovery.bisection`: bisection for a working range's ends
  (:class:`EndSearch`, :func:`bisect_end`).
* :mod:`~toolanalogy_reasoner.discovery.ranges`: working ranges and boundary tools
  (:func:`working_range`), and the capped joint grid over causal features
  (:func:`joint_grid`).
* :mod:`~toolanalogy_reasoner.discovery.model_file`: ``model.json``
  (:class:`CausalModel`, :func:`write_model`, :func:`read_model`).
* :mod:`~toolanalogy_reasoner.discovery.plot`: the sensitivity figure
  (:func:`plot_sensitivity`; imports matplotlib on first use).
"""

from toolanalogy_reasoner.discovery.bisection import EndSearch, bisect_end
from toolanalogy_reasoner.discovery.model_file import (
    KINDS,
    SCHEMA_VERSION,
    CausalModel,
    FeatureRecord,
    ModelFileError,
    ModelTaskMismatchError,
    feature_record,
    read_model,
    write_model,
)
from toolanalogy_reasoner.discovery.ranges import JointGrid, WorkingRange, joint_grid, working_range
from toolanalogy_reasoner.discovery.sequential import OperatingCharacteristic, SequentialTest
from toolanalogy_reasoner.discovery.stats import (
    CORRECTIONS,
    TEST_NAME,
    CausalTest,
    DiscoveryError,
    SuccessCurve,
    causal_test,
    discover,
)


def plot_sensitivity(*args, **kwargs):  # type: ignore[no-untyped-def]
    """See :func:`toolanalogy_reasoner.discovery.plot.plot_sensitivity` (lazy import)."""
    # matplotlib loads on the first plot, so reading or checking a model file stays cheap.
    from toolanalogy_reasoner.discovery.plot import plot_sensitivity as _plot

    return _plot(*args, **kwargs)


__all__ = [
    "CORRECTIONS",
    "KINDS",
    "SCHEMA_VERSION",
    "TEST_NAME",
    "CausalModel",
    "CausalTest",
    "DiscoveryError",
    "EndSearch",
    "FeatureRecord",
    "JointGrid",
    "ModelFileError",
    "ModelTaskMismatchError",
    "OperatingCharacteristic",
    "SequentialTest",
    "SuccessCurve",
    "WorkingRange",
    "bisect_end",
    "causal_test",
    "discover",
    "feature_record",
    "joint_grid",
    "plot_sensitivity",
    "read_model",
    "working_range",
    "write_model",
]
