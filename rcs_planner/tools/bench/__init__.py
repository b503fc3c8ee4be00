"""``rcs-bench``: how fast the planner is, which levers pay, against peers, at scale and behind the node.

    rcs-bench [--quick] [--out DIR] [--only SECTION ...] [--profile]
              [--obstacles N ...] [--intervals K ...] [--variants sqp sqp_compiled ipopt]

Runs, in one process and after a warm-up, on the reference multi-obstacle scenes
(:func:`~rcs_planner.tools.bench.scenes.multi_scene`, N = 1, 2, 3, 5, 10, 20), and reports medians and 95th percentiles:

``ours``        the one-off build, the cold multi-start plan, the single solve from the best
                start and the warm re-solve as the node does it, for the SQP solver with
                interpreted and with compiled functions and for Ipopt on the full NLP;
``levers``      what was tried to make the solve fast, kept or dropped: Fatrop on a
                stage-ordered NLP, CasADi's sqpmethod, SQP real-time iterations, row
                screening, Ipopt options;
``peers``       the same NLP from the same start solved by the peers of :mod:`rcs_planner.tools.bench.peers`
                (CasADi Opti, scipy SLSQP), with speed-ups and a check of the optimum;
``scaling``     solve time and iterations against N and against the number of intervals,
                with power-law exponents;
``montecarlo``  collision probability throughput, vectorised against the plain loop;
``node``        ``rcs_planner.ros.node`` over DDS: obstacle message to plan latency, obstacle
                count cycling, parameter answers during a long solve, memory under churn;
``hostile``     a 5 000-point cloud converted and selected, and the node's largest
                ``/diagnostics`` gap per hostile input;
``cli``         the ``rcs-plan`` command: process wall time and the planning time it reports;
``profile``     cProfile of a cold plan and a warm re-solve, and the solvers' timing splits;
``risk``        the exact collision probability of a plan, the time-budget search and the risk
                limit at +10% of the nominal travel time.

Prints one summary table (progress goes to stderr) and writes ``BENCHMARKS.md`` to ``--out``
(default ``docs``). A run of some sections (``--only``, ``--profile``) replaces those sections
of an existing ``BENCHMARKS.md`` and keeps the others. ``--quick`` is a smoke run: fewer
repeats, N in {1, 2, 5}, intervals {20, 40}, the interpreted SQP only. ``--profile`` runs the
profile section (alone, unless ``--only`` names others) and prints the cProfile tables.
Compiled functions are built into a fresh temporary cache unless ``RCS_PLANNER_CACHE`` names
one, so their compile time is the one-off cost.
Exit status 0, or 2 for bad arguments. ``python -m rcs_planner.tools.bench`` runs the same.

One module per section (:mod:`~rcs_planner.tools.bench.ours`, :mod:`~rcs_planner.tools.bench.levers`,
:mod:`~rcs_planner.tools.bench.peer_comparison`, :mod:`~rcs_planner.tools.bench.scaling`,
:mod:`~rcs_planner.tools.bench.montecarlo`, :mod:`~rcs_planner.tools.bench.node`,
:mod:`~rcs_planner.tools.bench.hostile`, :mod:`~rcs_planner.tools.bench.command_line`,
:mod:`~rcs_planner.tools.bench.profiling`, :mod:`~rcs_planner.tools.bench.risk_searches`), on the shared
pieces: :mod:`~rcs_planner.tools.bench.config`
(sections, variants, targets, :class:`~rcs_planner.tools.bench.config.BenchConfig`),
:mod:`~rcs_planner.tools.bench.scenes` (the reference scenes), :mod:`~rcs_planner.tools.bench.stats`
(timings and text), :mod:`~rcs_planner.tools.bench.measure` (our planner measured once per scene and
variant, :class:`~rcs_planner.tools.bench.measure.Bench`), :mod:`~rcs_planner.tools.bench.dds` (the DDS
harness), :mod:`~rcs_planner.tools.bench.peers` (the peer formulations),
:mod:`~rcs_planner.tools.bench.report` (``BENCHMARKS.md``) and :mod:`~rcs_planner.tools.bench.runner`
(the command).
"""

from __future__ import annotations


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rcs-bench`` (:func:`rcs_planner.tools.bench.runner.main`); the exit status."""
    from rcs_planner.tools.bench.runner import main as run

    return run(argv)
