"""The stages of ``toolanalogy bench``; the public API is :mod:`toolanalogy_reasoner.bench`.

* :mod:`.config`: :class:`~.config.BenchConfig` and the ``--quick`` counts;
* :mod:`.metrics`: top-n accuracy, seed disagreement, the rollout ceiling;
* :mod:`.rows`: :class:`~.rows.MethodRow`, one method's row of ``results.json``;
* :mod:`.ours`: Ours behind the baselines' interface, its observations on the sweep executor;
* :mod:`.sensitivity`: each feature's effect with bootstrap error bars;
* :mod:`.ablation`: generated objects and the accuracy against the features checked;
* :mod:`.run`: the per-task stages and the one ranking loop over every method;
* :mod:`.report`, :mod:`.plots`: ``results.md`` and the PNGs.
"""
