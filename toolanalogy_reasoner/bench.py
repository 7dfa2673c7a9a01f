"""The benchmark runner: the paper's Table 1, its sensitivity figure and its feature ablation.

``toolanalogy bench --tasks pull,scoop,reach --seeds 10 --out DIR`` (or :func:`run_benchmark`)
measures, per task, how well each tool-selection method finds the objects that can do the task,
and writes the results next to the paper's numbers.

What one run does, per task
---------------------------
1. **Ground truth.** Every library object runs the task's skill with its true mesh, mass and
   keypoints on ``gt_seeds`` seeds (:func:`~toolanalogy_reasoner.ground_truth.ground_truth`);
   suitable at a success rate of at least 50 %. ``n`` is the number of suitable objects.
2. **Training "Ours".** :func:`~toolanalogy_reasoner.pipeline.train` on the task's source tool
   (suggest, counterfactual edits, sweeps, causal discovery). It only ever simulates the source
   tool and its edits: nothing of a library object reaches it.
3. **Ranking.** For each placement seed ``s`` in ``0 .. seeds-1`` (the seed moves where the
   scene puts each candidate when it is observed, rendered or simulated):

   * *Ours* observes every candidate (one depth view, a mass from the joint torques of a lift),
     classifies it with the trained model (the Chamfer optimiser ``toolanalogy select``
     defaults to) and ranks suitable candidates first, each group by its working-range margin
     (:class:`~toolanalogy_reasoner.pipeline.Selector` and the shared rule
     :func:`~toolanalogy_reasoner.ranking.rank_candidates`);
   * every baseline ranks the candidates
     (:func:`~toolanalogy_reasoner.baselines.make_baseline` ``(name).rank(..., seed=s)``).

   The seed's **top-n accuracy** is the fraction of the ``n`` suitable objects found among the
   method's ``n`` best-ranked candidates (the paper's metric). The table reports its mean and
   standard deviation over the seeds (population standard deviation, as the paper's ±: 90 ± 20
   is eight seeds at 100 % and two at 50 %). A method that cannot run here (no VLM endpoint,
   no keypoints on the reaching task) gets ``status: "not run"``, a reason and null numbers.
4. **Feature sensitivity.** For each suggested feature, the largest change of the success rate
   against the unedited source over its edits (the discovery effect), with its standard
   deviation over bootstrap resamples of the seeds, and the seed-noise floor of the causal
   test.
5. **Ablation on generated objects.** ``generated`` new objects per task (default 1000, the
   paper's count; ``generated_by_task`` overrides it per task): the source tool with every
   suggested feature edited at once. Causal sliders are drawn inside their working ranges for
   half of them and with one causal feature outside its range for the other half; non-causal
   sliders are uniform over the whole edit range. The accepted draws are cached next to the
   store and replayed (drawing is cheap except where coupled features make the editor refuse
   most draws). Each object is simulated on ``generated_seeds`` seeds (default 2, the fewest
   that give a seed disagreement; label: suitable at >= 50 %) through the sweep store, so an
   interrupted run resumes. Two predictions per object: the causal model's check on the editor's
   *measured* feature values (every object; nothing of perception in it), and, for the first
   ``generated_observed`` objects (default 200), Ours' own classification from one depth view
   and a lift, like a library object (the paper's bars; the difference between the two on the
   same objects is what perception and the Chamfer fit cost). Accuracy is computed when only the
   ``k`` most influential causal features (by discovery effect) are checked, ``k = 0 .. K``; ``k
   = 0`` checks nothing and calls every object suitable. A feature the classifier left unchecked
   for an object (a mass the lift only bounded from below, under the range's low end) is skipped
   for it, as the Selector does. The fit itself always uses every causal geometric feature: the
   ablation varies which values are *checked*. Accuracy is counted per rollout: each object
   scores the share of its seeds' outcomes its verdict agrees with, so a suitable verdict on an
   object that succeeded on one seed of two scores 0.5, and ``k = 0`` scores the share of
   successful rollouts. The ceiling (dashed) is then exact: the best any classifier that gives
   each object one verdict could reach on these rollouts, the mean of ``max(k, s - k) / s`` (``1
   - d/2`` with two seeds, ``d`` the share of objects whose seeds disagree). The paper's dashed
   line, one minus the mean pairwise disagreement between seeds (``1 - d``), is drawn dotted; it
   is not a bound on this accuracy. Why not every generated object observed: on 2 cores an
   observation and fit costs about 1.5-3 s, so 3 x 1000 of them alone would take over an hour.
6. **Timing** of classification per object and method: Ours' observation, fit and weighing
   per candidate (its lattice, built once per model, is reported apart); a baseline's
   ``rank`` time divided by the number of candidates (renders included; views rendered for one
   baseline are reused by the next within a process); GT-object's simulation time, the wall
   time of the stored rollouts of an object summed over its seeds.

Everything simulated goes through the resumable sweep store (``store``, by default the one
``toolanalogy gt`` and ``toolanalogy train`` use), so a rerun, or a run after those commands,
simulates only what is missing. ``--quick`` shrinks every count (see :func:`quick_config`) so a
one-task run takes a few minutes on 2 cores, for CI.

The stages live in :mod:`toolanalogy_reasoner.benchmark` (config, metrics, rows, ours,
sensitivity, ablation, run, report, plots); this module is their public face. Every method,
Ours included, ranks through the baselines' interface (``rank_seeds``), so one loop scores them
all, and every simulation and observation runs on one sweep executor.

Outputs in ``DIR``: ``results.json`` (``{task: {method: {top_n_accuracy, std, status,
seconds, label, ...}}}``), ``results.md`` (Table 1 with the paper's numbers beside ours),
``details.json`` (per-seed rankings, ground truth, sensitivity, ablation, timings, settings),
``sensitivity.png``, ``ablation.png``, ``timing.png``, ``models/<task>.json`` (the trained
models and their per-feature plots) and ``gt/gt_<task>.{json,md}``.
"""

from __future__ import annotations

from toolanalogy_reasoner.benchmark.ablation import ablation_accuracy, ablation_summary
from toolanalogy_reasoner.benchmark.config import (
    METHOD_NAMES,
    QUICK,
    TASKS,
    BenchConfig,
    default_classifier,
    quick_config,
)
from toolanalogy_reasoner.benchmark.metrics import (
    mean_std,
    rollout_ceiling,
    seed_disagreement,
    top_n_accuracy,
)
from toolanalogy_reasoner.benchmark.ours import OursMethod
from toolanalogy_reasoner.benchmark.report import METHOD_COLUMNS, PAPER_TABLE, results_markdown
from toolanalogy_reasoner.benchmark.rows import STATUS_NOT_RUN, STATUS_OK, MethodRow
from toolanalogy_reasoner.benchmark.run import run_benchmark, write_report
from toolanalogy_reasoner.errors import BenchError

__all__ = [
    "METHOD_COLUMNS",
    "METHOD_NAMES",
    "PAPER_TABLE",
    "QUICK",
    "STATUS_NOT_RUN",
    "STATUS_OK",
    "TASKS",
    "BenchConfig",
    "BenchError",
    "MethodRow",
    "OursMethod",
    "ablation_accuracy",
    "ablation_summary",
    "default_classifier",
    "mean_std",
    "quick_config",
    "results_markdown",
    "rollout_ceiling",
    "run_benchmark",
    "seed_disagreement",
    "top_n_accuracy",
    "write_report",
]
