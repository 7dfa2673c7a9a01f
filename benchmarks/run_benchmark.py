"""Run the ToolAnalogy benchmark (the paper's Table 1, sensitivity figure and ablation).

A thin wrapper around :func:`toolanalogy_reasoner.bench.run_benchmark`, with the same options
as ``toolanalogy bench`` (see ``benchmarks/README.md``)::

    python benchmarks/run_benchmark.py --tasks pull,scoop,reach --seeds 10 --out results/
    python benchmarks/run_benchmark.py --quick --tasks reach --out /tmp/bench   # CI-sized
"""

from __future__ import annotations

import sys

from toolanalogy_reasoner.cli import main

if __name__ == "__main__":  # the sweep and observation pools spawn processes
    raise SystemExit(main(["bench", *sys.argv[1:]]))
