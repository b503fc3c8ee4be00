"""The paper's experiments, rerun on the reference scenarios: figures, tables and RESULTS.md.

``rcs-experiments [--out DIR] [--only NAME ...] [--quick] [--codegen] [--jobs J]`` (or ``python -m
rcs_planner.tools.experiments``) runs the experiments of
:data:`~rcs_planner.tools.experiments.runner.EXPERIMENTS` (all by default) and writes, under
``DIR`` (default ``docs``):

- ``figures/*.png``: the figures;
- ``results/*.csv`` and ``results/*.md``: the tables, ``results/*.json``: each
  experiment's headline numbers, settings and run time;
- ``RESULTS.md``: figures, tables and a comparison with the paper, generated from every
  ``results/*.json`` present (so ``--only`` refreshes one section and keeps the others).

``--quick`` runs reduced sweeps (fewer weights, obstacles and Monte Carlo samples) for a
smoke test; its numbers are not the reported ones.

``--jobs J`` runs the independent budget searches, and the turn test's cases, in J worker processes
(:mod:`.tasks`); the results are the same as with one.

Every collision probability P_c here is that of :func:`rcs_planner.planning.planner.plan_risk`
(exact where every obstacle has at most one uncertain velocity component, else the Monte Carlo
figure of the scenario schema) evaluated in the scene as given in its file, so a plan made with an
inflated safe distance is scored with the original one.

Modules:

- :mod:`.common`: settings, the progress bar, the output context, scenario loading, tables,
  plan rows, Pareto fronts, the P_c reduction within a time budget, number formatting;
- :mod:`.plotting`: plot helpers the figures share;
- one module per experiment, each with its sweep (computation), its figure and its prose (the
  computed text of RESULTS.md) as separate functions: :mod:`.sensitivity_map`,
  :mod:`.single_obstacle`, :mod:`.relevance`, :mod:`.constraint_forms`, :mod:`.car_vs_train`,
  and the multi-obstacle trade-off in :mod:`.multi_obstacle` (sweep), :mod:`.multi_obstacle_plots`,
  :mod:`.multi_obstacle_prose` and :mod:`.budget_study` (time budgets on other readings and layouts);
- :mod:`.tasks`: the budget searches as tasks, here or in worker processes;
- :mod:`.results`: RESULTS.md;
- :mod:`.runner`: the registry of experiments, results/NAME.json and the command line.
"""

from __future__ import annotations

from typing import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point ``rcs-experiments``; returns the exit status."""
    from rcs_planner.tools.experiments.runner import main as run_main

    return run_main(argv)
