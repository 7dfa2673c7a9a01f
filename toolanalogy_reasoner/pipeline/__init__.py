"""The end-to-end pipeline: train a causal model, select a stand-in tool, execute it.

Three steps, each usable from Python and from the ``toolanalogy`` command line:

:func:`train` (``toolanalogy train``)
    suggest features -> make counterfactual tools -> simulate them through the resumable sweep
    runner (by default bisecting each working-range end, each edit's seeds stopped by a
    sequential test, all features on one pool; or the exhaustive grid) -> causal discovery
    (effect, p-value, working range, boundary tools per feature) -> active sampling near the
    success model's boundary, the success model and the default decision rule -> write
    ``model.json`` and the sensitivity plot next to it.

:func:`select` (``toolanalogy select``)
    observe every library candidate of the task (one depth view, and a mass from the joint
    torques of a lift; never its metadata, labels or true mesh), classify it with the Chamfer
    classifier (and, for objects that look hollow, the VLM boundary classifier as a second
    opinion when an endpoint is configured), and rank the candidates with one line of
    explanation each.

:func:`execute` (``toolanalogy select --execute``)
    run the best candidate with the keypoints transferred from the fitted source tool; on
    failure move on to the next suitable candidate, as the paper does on the real robot. In
    simulation the candidate's true mesh stands in for the real object during execution only.

One module per stage: :mod:`.train` (with :mod:`.run_state` and :mod:`.model_build`),
:mod:`.select`, :mod:`.execute`; :mod:`.results` holds the result types and :mod:`.models`
the model files.

Results of rollouts live in a :class:`~toolanalogy_reasoner.sweeps.ResultStore` keyed by tool
content, mass, seed and a digest of the simulator source files the task can reach
(:func:`task_code_version`), so an interrupted or repeated ``train`` reruns nothing it has
already simulated, and a change to the task's scene, skill or robot never reuses stale
outcomes.

Example::

    from toolanalogy_reasoner.pipeline import execute, select, train

    trained = train("pull", out="pull.json")        # minutes fresh on 2 cores, seconds resumed
    ranked = select("pull.json", task="pull")        # observe, weigh, classify, rank
    print(ranked.to_text())
    print(execute(ranked).chosen)                    # first candidate that works in the env
"""

from toolanalogy_reasoner.errors import PipelineError
from toolanalogy_reasoner.pipeline.execute import execute
from toolanalogy_reasoner.pipeline.models import load_model, model_summary, plot_path_for
from toolanalogy_reasoner.pipeline.results import (
    CandidateReport,
    ExecutionAttempt,
    Selection,
    TrainResult,
)
from toolanalogy_reasoner.pipeline.select import (
    DEFAULT_METHOD,
    HOLLOW_FRACTION,
    Selector,
    classify_points,
    default_fit_config,
    hollow_fraction,
    select,
)
from toolanalogy_reasoner.pipeline.train import DEFAULT_JOINT_CAP, DEFAULT_REFINE_STEPS, train
from toolanalogy_reasoner.sweeps.code_version import task_code_version

__all__ = [
    "DEFAULT_JOINT_CAP",
    "DEFAULT_METHOD",
    "DEFAULT_REFINE_STEPS",
    "HOLLOW_FRACTION",
    "CandidateReport",
    "ExecutionAttempt",
    "PipelineError",
    "Selection",
    "Selector",
    "TrainResult",
    "classify_points",
    "default_fit_config",
    "execute",
    "hollow_fraction",
    "load_model",
    "model_summary",
    "plot_path_for",
    "select",
    "task_code_version",
    "train",
]
