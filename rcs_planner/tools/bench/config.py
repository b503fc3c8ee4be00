"""What the benchmark runs: its sections, solver variants, targets and configuration."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from rcs_planner.planning.planner import PlannerSettings
from rcs_planner.tools.bench.peers import PEERS

SECTIONS = ("ours", "levers", "peers", "scaling", "montecarlo", "node", "hostile", "cli", "profile", "risk")
TITLES = {
    "ours": "1. Our planner: build, cold multi-start plan, warm re-solve",
    "levers": "2. Levers: what was tried, kept and dropped",
    "peers": "3. Peer formulations on the same NLP",
    "scaling": "4. Scaling",
    "montecarlo": "5. Monte Carlo collision probability throughput",
    "node": "6. Node: latency, count cycling, answers during a solve, memory",
    "hostile": "7. Hostile input: the cloud pipeline and the node's responsiveness",
    "cli": "8. rcs-plan command line",
    "profile": "9. Where the time goes",
    "risk": "10. Exact collision probability, time-budget search and risk limit",
}
#: ``sqp``: the condensed SQP solver with CasADi's virtual machine evaluating its functions;
#: ``sqp_compiled``: the same with the functions compiled to C (what the node runs);
#: ``ipopt``: Ipopt on the full multiple-shooting NLP (exact size), the reference
VARIANTS = ("sqp", "sqp_compiled", "ipopt")
VARIANT_TITLES = {"sqp": "SQP solver, interpreted functions (`PlannerSettings()`, the default)",
                  "sqp_compiled": "SQP solver, compiled functions (`SqpOptions(codegen=True)`, as the node runs)",
                  "ipopt": "Ipopt on the full NLP (`PlannerSettings(method='ipopt')`, the reference)"}

#: targets on the reference machine, seconds (``rss``: MiB)
LIMITS = {"warm_2": 0.002, "warm_10": 0.008, "warm_20": 0.020, "cold_2": 0.060, "cold_10": 0.300,
          "cold_20": 1.0, "node_2": 0.008, "node_10": 0.015, "cycle": 0.100, "parameter": 0.050,
          "cli_2": 0.250, "rss": 400.0, "cloud": 0.005, "gap": 0.5}

#: relative difference of t_f under which two solutions count as the same optimum
SAME_OPTIMUM_RTOL = 1e-3

SUMMARY_HEADER = ["quantity", "median [ms]", "p95 [ms]", "target [ms]", "target", "measured as", "section"]


def cli_defaults() -> dict[str, Any]:
    """The defaults of ``rcs-plan`` (intervals, max_starts, workers, whether it has --codegen)."""
    from rcs_planner.tools.cli import build_parser as cli_parser

    parser = cli_parser()
    dests = {a.dest for a in parser._actions}
    return {
        "intervals": parser.get_default("intervals") or 40,
        "max_starts": parser.get_default("max_starts") or PlannerSettings().max_starts,
        "workers": parser.get_default("workers") if "workers" in dests else None,
        "codegen": "codegen" in dests,
    }


def codegen_unavailable() -> str | None:
    """Why compiled solver functions cannot be used here, or None."""
    from rcs_planner.core import codegen

    if codegen.compiler() is None:
        return "no C compiler"
    return None


@dataclass
class BenchConfig:
    """What to run and how often."""

    obstacles: tuple[int, ...] = (1, 2, 3, 5, 10, 20)
    intervals: tuple[int, ...] = (20, 40, 80, 160)
    base_intervals: int = 40
    substeps: int = 4
    #: starts of a cold plan; None: the rcs-plan default
    max_starts: int | None = None
    variants: tuple[str, ...] = VARIANTS
    #: obstacle counts measured with Ipopt on the full NLP (a cold plan takes seconds at N = 20)
    ipopt_obstacles: tuple[int, ...] = (2, 10)
    #: N of the sweep over the number of intervals
    scaling_obstacles: int = 5
    peer_obstacles: tuple[int, ...] = (1, 2, 3, 5, 10, 20)
    peers: tuple[str, ...] = tuple(PEERS)
    #: obstacle counts of the levers section
    lever_obstacles: tuple[int, ...] = (2, 10)
    node_obstacles: tuple[int, ...] = (2, 10)
    node_sources: tuple[str, ...] = ("odometry", "cloud")
    #: obstacle count cycling 1 -> cycle_max -> 1, one update per count
    cycle_max: int = 20
    #: parameter gets while the node plans for this many obstacles
    parameter_obstacles: int = 20
    parameter_rounds: int = 20
    #: updates of the memory run (churning count and uncertainty)
    churn_updates: int = 1000
    #: points of the cloud pipeline measurement, its runs, and the length of the flood case
    hostile_points: int = 5000
    hostile_repeats: int = 20
    hostile_flood_s: float = 5.0
    cli_obstacles: tuple[int, ...] = (2, 10)
    mc_obstacles: tuple[int, ...] = (2, 10)
    profile_obstacles: int = 10
    min_repeats: int = 3
    max_repeats: int = 15
    warm_steps: int = 40
    budget_s: float = 20.0
    codegen_timeout_s: float = 600.0
    peer_cap_s: float = 60.0
    peer_repeats: int = 3
    #: a peer call slower than this is not repeated
    peer_slow_s: float = 15.0
    node_rounds: int = 40
    node_warmup: int = 5
    node_rate_hz: float = 200.0
    cli_repeats: int = 3
    mc_samples: int = 1000
    mc_loop_samples: int = 200
    mc_repeats: int = 5
    #: the risk section: its obstacle counts, runs of each budget search, the bound on their solves
    #: (None: the search's default) and the limit search's polish trials (None: its default)
    risk_obstacles: tuple[int, ...] = (2, 3, 5, 10)
    risk_repeats: int = 1
    risk_max_solves: int | None = None
    risk_limit_trials: int | None = None
    #: the bound on the wall time of one more run of each budget search, s (None: the node's default
    #: ``risk.max_search_time_s``)
    risk_search_time_s: float | None = None
    #: warm re-solve: time between two plans and the velocity perturbation (std, m/s)
    dt: float = 0.1
    velocity_noise: float = 0.01
    seed: int = 0
    quick: bool = False

    @classmethod
    def quick_config(cls) -> BenchConfig:
        """Settings of ``--quick``."""
        return cls(obstacles=(1, 2, 5), intervals=(20, 40), variants=("sqp",), ipopt_obstacles=(2,),
                   scaling_obstacles=2, peer_obstacles=(1, 2), lever_obstacles=(2,), node_obstacles=(2,),
                   node_sources=("odometry",), cycle_max=4, parameter_obstacles=5, parameter_rounds=3,
                   churn_updates=20, hostile_repeats=3, hostile_flood_s=0.5, cli_obstacles=(2,), mc_obstacles=(2,),
                   profile_obstacles=2, min_repeats=2,
                   max_repeats=3, warm_steps=6, budget_s=3.0, peer_repeats=1, node_rounds=10, node_warmup=2,
                   cli_repeats=1, mc_loop_samples=50, mc_repeats=2, risk_obstacles=(2,), risk_max_solves=30,
                   risk_limit_trials=0, risk_search_time_s=2.0, quick=True)

    def with_obstacles(self, ns: tuple[int, ...]) -> BenchConfig:
        """The configuration with every list of obstacle counts replaced by ``ns``."""
        return replace(self, obstacles=ns, peer_obstacles=ns, node_obstacles=ns, cli_obstacles=ns,
                       mc_obstacles=ns, risk_obstacles=ns, lever_obstacles=ns, scaling_obstacles=ns[len(ns) // 2],
                       profile_obstacles=max(ns), ipopt_obstacles=tuple(n for n in self.ipopt_obstacles if n in ns),
                       cycle_max=max(ns), parameter_obstacles=max(ns))


@dataclass
class SectionOutput:
    """The markdown of one section and its rows of the summary table."""

    lines: list[str]
    summary: list[list[str]] = field(default_factory=list)
