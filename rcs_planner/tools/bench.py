"""``rcs-bench``: how fast the planner is, which levers pay, against peers, at scale and behind the node.

    rcs-bench [--quick] [--out DIR] [--only SECTION ...] [--profile]
              [--obstacles N ...] [--intervals K ...] [--variants sqp sqp_compiled ipopt]

Runs, in one process and after a warm-up, on the reference multi-obstacle scenes
(:func:`multi_scene`, N = 1, 2, 3, 5, 10, 20), and reports medians and 95th percentiles:

``ours``        the one-off build, the cold multi-start plan, the single solve from the best
                start and the warm re-solve as the node does it, for the SQP solver with
                interpreted and with compiled functions and for Ipopt on the full NLP;
``levers``      what was tried to make the solve fast, kept or dropped: Fatrop on a
                stage-ordered NLP, CasADi's sqpmethod, SQP real-time iterations, row
                screening, Ipopt options;
``peers``       the same NLP from the same start solved by the peers of :mod:`rcs_planner.tools.peers`
                (CasADi Opti, scipy SLSQP), with speed-ups and a check of the optimum;
``scaling``     solve time and iterations against N and against the number of intervals,
                with power-law exponents;
``montecarlo``  collision probability throughput, vectorised against the plain loop;
``node``        ``rcs_planner.ros.node`` over DDS: obstacle message to plan latency, obstacle
                count cycling, parameter answers during a long solve, memory under churn;
``hostile``     a 5 000-point cloud converted and selected, and the node's largest
                ``/diagnostics`` gap per hostile input;
``hostile``     a 5 000-point cloud converted and selected, and the node's largest
                ``/diagnostics`` gap per hostile input;
``cli``         the ``rcs-plan`` command: process wall time and the planning time it reports;
``profile``     cProfile of a cold plan and a warm re-solve, and the solvers' timing splits.

Prints one summary table (progress goes to stderr) and writes ``BENCHMARKS.md`` to ``--out``
(default ``docs``). A run of some sections (``--only``, ``--profile``) replaces those sections
of an existing ``BENCHMARKS.md`` and keeps the others. ``--quick`` is a smoke run: fewer
repeats, N in {1, 2, 5}, intervals {20, 40}, the interpreted SQP only. ``--profile`` runs the
profile section (alone, unless ``--only`` names others) and prints the cProfile tables.
Compiled functions are built into a fresh temporary cache unless ``RCS_PLANNER_CACHE`` names
one, so their compile time is the one-off cost.
Exit status 0, or 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import importlib.util
import io
import json
import math
import os
import platform
import pstats
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator

import casadi as ca
import numpy as np
import yaml

from rcs_planner.core.solver import Guess, Result
from rcs_planner.core.sqp import SqpOptions
from rcs_planner.planning.guesses import initial_guesses
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import (
    REAL_TIME_FEASIBILITY_TOL,
    REAL_TIME_TOL,
    PlannerSettings,
    ScenePlanner,
    shifted_guess,
    time_bounds,
)
from rcs_planner.planning.risk import check_times, collision_probability, collision_probability_loop, sample_velocities
from rcs_planner.planning.scene import (
    Agent,
    MonteCarloConfig,
    Obstacle,
    RiskConfig,
    Scene,
    scenario_dir,
    validate_scene,
)
from rcs_planner.tools.demo import stop_processes
from rcs_planner.tools.peers import PEERS, PeerProblem, PeerResult, solve_peer

SECTIONS = ("ours", "levers", "peers", "scaling", "montecarlo", "node", "hostile", "cli", "profile")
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


# ----------------------------------------------------------------------------- scenes
def multi_scene(n: int, weight: float = 0.33, *, length: float = 30.0, offset: float = 5.0, speed: float = 0.25,
                variance: float = 0.1, safe_distance: float = 1.0, max_speed: float = 1.0,
                decimals: int | None = 4, samples: int = 1000, seed: int = 0) -> Scene:
    """The reference multi-obstacle scene with ``n`` obstacles (``multi_n{n}``).

    A unicycle goes from (0, 0) to (``length``, 0); obstacle i of n (from 1) starts at
    x = length i / (n + 1) (rounded to ``decimals`` like the reference files; None keeps it
    exact), ``offset`` off the x-axis on alternating sides (odd i above), and moves towards the
    axis at ``speed``, with variance ``variance`` on that velocity component only.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"n: expected an integer >= 0, got {n!r}")
    obstacles = []
    for i in range(1, n + 1):
        x = length * i / (n + 1)
        if decimals is not None:
            x = round(x, decimals)
        side = 1.0 if i % 2 else -1.0
        obstacles.append(Obstacle(position=(x, side * offset), velocity=(0.0, -side * speed),
                                  velocity_variance=(0.0, variance), id=f"o{i}"))
    scene = Scene(
        name=f"multi_n{n}",
        agent=Agent(model="unicycle", start=(0.0, 0.0), goal=(length, 0.0), max_speed=max_speed),
        safe_distance=safe_distance,
        obstacles=tuple(obstacles),
        risk=RiskConfig(weight=weight, mode="rcs", relevance="logistic_derivative", constraint_power=1.0),
        monte_carlo=MonteCarloConfig(samples=samples, seed=seed),
    )
    validate_scene(scene)
    return scene


def scene_to_dict(scene: Scene) -> dict:
    """The scenario-file mapping of a (distance-constraint) scene."""
    ag = scene.agent
    return {
        "name": scene.name,
        "agent": {"model": ag.model, "start": list(ag.start), "goal": list(ag.goal), "max_speed": ag.max_speed},
        "safe_distance": scene.safe_distance,
        "obstacles": [{"id": o.id, "position": list(o.position), "velocity": list(o.velocity),
                       "velocity_variance": list(o.velocity_variance)} for o in scene.obstacles],
        "risk": {"weight": scene.risk.weight, "mode": scene.risk.mode, "relevance": scene.risk.relevance,
                 "constraint_power": scene.risk.constraint_power},
        "monte_carlo": {"samples": scene.monte_carlo.samples, "seed": scene.monte_carlo.seed},
    }


# ----------------------------------------------------------------------------- statistics and text
@dataclass
class Timing:
    """Repeated measurements in seconds."""

    values: list[float]

    @property
    def n(self) -> int:
        """Number of measurements."""
        return len(self.values)

    @property
    def median(self) -> float:
        """Median (nan without values)."""
        return float(np.median(self.values)) if self.values else math.nan

    @property
    def p95(self) -> float:
        """95th percentile, linear interpolation (nan without values)."""
        return float(np.percentile(self.values, 95)) if self.values else math.nan


def repeat(fn: Callable[[], Any], min_n: int, max_n: int, budget_s: float) -> list[Any]:
    """Call ``fn`` at least ``min_n`` and at most ``max_n`` times, stopping once ``budget_s`` is spent."""
    out: list[Any] = []
    start = time.perf_counter()
    while len(out) < max_n:
        out.append(fn())
        if len(out) >= min_n and time.perf_counter() - start > budget_s:
            break
    return out


def timed(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Callable[[], float]:
    """A function that calls ``fn(*args, **kwargs)`` and returns its wall time in seconds."""
    def run() -> float:
        clock = time.perf_counter()
        fn(*args, **kwargs)
        return time.perf_counter() - clock

    return run


def power_law(x: list[float], y: list[float]) -> float:
    """Exponent b of y ~ x^b by a least-squares line through (log x, log y); nan with < 2 points."""
    pts = [(a, b) for a, b in zip(x, y) if a > 0 and b > 0 and math.isfinite(b)]
    if len({a for a, _ in pts}) < 2:
        return math.nan
    lx, ly = np.log([a for a, _ in pts]), np.log([b for _, b in pts])
    return float(np.polyfit(lx, ly, 1)[0])


def ms(seconds: float | None, digits: int = 1) -> str:
    """Seconds as milliseconds text ('-' for None or nan)."""
    if seconds is None or not math.isfinite(seconds):
        return "-"
    value = seconds * 1e3
    if value >= 1000.0:
        return f"{value:,.0f}"
    return f"{value:.{digits}f}" if value >= 1.0 else f"{value:.{max(digits, 2)}f}"


def ratio(a: float, b: float) -> str:
    """a / b as 'x.yx' text ('-' when undefined)."""
    if not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return "-"
    r = a / b
    return f"{r:.1f}x" if r >= 1.0 else f"{r:.2f}x"


def exponent(b: float) -> str:
    """A fitted exponent as text."""
    return f"{b:.2f}" if math.isfinite(b) else "?"


def cell(value: Any) -> str:
    """A table cell: text without pipes or line breaks."""
    return " ".join(str(value).replace("|", "/").split())


def table(header: list[str], rows: list[list[Any]]) -> list[str]:
    """A markdown table."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return out


def log(text: str) -> None:
    """Progress line on stderr."""
    print(f"[rcs-bench {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def target_row(label: str, median: float, p95: float, limit: float, how: str, section: str,
               met: bool | None = None) -> list[str]:
    """A summary row with a target in seconds (``met``: the verdict, when more than the median decides)."""
    if met is None:
        met = median <= limit if math.isfinite(median) else None
    verdict = "-" if met is None else ("met" if met else "not met")
    return [label, ms(median), ms(p95), f"<= {limit * 1e3:g}", verdict, how, section]


# ----------------------------------------------------------------------------- configuration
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
                   cli_repeats=1, mc_loop_samples=50, mc_repeats=2, quick=True)

    def with_obstacles(self, ns: tuple[int, ...]) -> BenchConfig:
        """The configuration with every list of obstacle counts replaced by ``ns``."""
        return replace(self, obstacles=ns, peer_obstacles=ns, node_obstacles=ns, cli_obstacles=ns,
                       mc_obstacles=ns, lever_obstacles=ns, scaling_obstacles=ns[len(ns) // 2],
                       profile_obstacles=max(ns), ipopt_obstacles=tuple(n for n in self.ipopt_obstacles if n in ns),
                       cycle_max=max(ns), parameter_obstacles=max(ns))


@dataclass
class SectionOutput:
    """The markdown of one section and its rows of the summary table."""

    lines: list[str]
    summary: list[list[str]] = field(default_factory=list)


# ----------------------------------------------------------------------------- our planner
@dataclass
class StartRun:
    """One start of the multi-start, solved alone as the cold plan solves it."""

    status: str
    T: float
    cost: float
    iterations: int
    seconds: float


@dataclass
class OursResult:
    """Everything measured for our planner on one scene, discretisation and variant."""

    n: int
    intervals: int
    variant: str
    build_s: float
    compile_s: float
    first_cold_s: float
    cold: Timing
    cold_plan: Plan
    guesses: Timing
    starts: list[StartRun]
    best_index: int
    best_guess: Guess
    single: Timing
    single_iterations: int
    single_T: float
    first_warm_s: float
    warm: Timing
    warm_iterations: list[int]
    warm_fallbacks: int
    warm_failures: int
    #: largest constraint violation of a warm plan (m)
    warm_violation: float
    scene: Scene
    split_single: dict | None = None
    split_warm: dict | None = None

    @property
    def cold_T(self) -> float:
        """t_f of the cold plan."""
        return float(self.cold_plan.travel_time)

    @property
    def all_starts_solved(self) -> bool:
        """Whether every start of the multi-start solved."""
        return all(s.status == "solved" for s in self.starts)


class Unavailable(Exception):
    """A measurement that cannot be made here (the reason is the message)."""


def ipopt_split(rcs_solver: Any, warm: bool, wall_s: float) -> dict | None:
    """Ipopt's timing split of the last solve of ``rcs_solver``'s cold or warm Ipopt instance.

    ``wall_s`` is the measured wall time of that solve; the remainder after the function
    evaluations is Ipopt itself (linear algebra, line search) and the call overhead. None
    when the solver does not expose its Ipopt instances.
    """
    instances = getattr(rcs_solver, "_solvers", None)
    fn = instances.get(warm) if isinstance(instances, dict) else None
    if fn is None or not hasattr(fn, "stats"):
        return None
    stats = fn.stats()
    keys = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")
    out: dict[str, Any] = {k: float(stats.get(f"t_wall_{k}", math.nan)) for k in keys}
    out.update({f"n_{k}": int(stats.get(f"n_call_{k}", 0)) for k in keys})
    out["total"] = float(wall_s)
    out["ipopt_rest"] = float(wall_s) - sum(out[k] for k in keys if math.isfinite(out[k]))
    out["iterations"] = int(stats.get("iter_count", 0))
    out["kind"] = "ipopt"
    return out


def sqp_split(result: Result | None) -> dict | None:
    """The SQP solver's timing split of ``result`` (None for other solvers)."""
    timing = getattr(result, "timing", None) or {}
    if "linearize" not in timing:
        return None
    out = {k: float(timing[k]) for k in ("linearize", "qp", "values")}
    out["total"] = float(result.solve_time)
    out["rest"] = out["total"] - out["linearize"] - out["qp"] - out["values"]
    out["iterations"] = int(result.iterations)
    out["rows"] = int(timing.get("rows", 0))
    out["qp_rows"] = int(timing.get("qp_rows", 0))
    out["kind"] = "sqp"
    return out


def warm_step(scene: Scene, plan: Plan, dt: float, reference: list[tuple[float, float]],
              noise: float, rng: np.random.Generator) -> Scene:
    """The scene ``dt`` later: obstacles moved along their velocity, velocities perturbed
    (reference + N(0, noise^2) per component), the start where ``plan`` is at ``dt``."""
    obstacles = []
    for ob, ref in zip(scene.obstacles, reference):
        moved = ob.propagated(dt)
        vel = (ref[0] + noise * float(rng.standard_normal()), ref[1] + noise * float(rng.standard_normal()))
        obstacles.append(replace(moved, velocity=vel))
    start = tuple(float(v) for v in plan.position_at(dt))
    return replace(scene, agent=replace(scene.agent, start=start), obstacles=tuple(obstacles))


def warm_sequence(planner: ScenePlanner, scene: Scene, plan: Plan, steps: int, dt: float, noise: float,
                  seed: int, budget_s: float = math.inf, min_steps: int = 1,
                  **plan_kwargs: Any) -> list[tuple[Scene, Plan, Plan, float]]:
    """Warm re-solves as the node does them: ``steps`` scenes ``dt`` apart (:func:`warm_step`),
    each planned from the previous plan; (scene, previous plan, plan, seconds) per step."""
    rng = np.random.default_rng(seed)
    reference = [o.velocity for o in scene.obstacles]
    prev_plan, prev_scene = plan, scene
    out = []
    clock = time.perf_counter()
    for step in range(steps):
        new_scene = warm_step(prev_scene, prev_plan, dt, reference, noise, rng)
        c = time.perf_counter()
        p = planner.plan(new_scene, warm_start=prev_plan, shift=dt, **plan_kwargs)
        out.append((new_scene, prev_plan, p, time.perf_counter() - c))
        if p.solved:
            prev_plan, prev_scene = p, new_scene
        if step + 1 >= min_steps and time.perf_counter() - clock > budget_s:
            break
    return out


def _children(pid: int) -> list[int]:
    """Process ids of the descendants of ``pid`` (from /proc)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError, ValueError, IndexError):
                stat = (entry / "stat").read_text()
                parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, todo = [], [pid]
    while todo:
        parent = todo.pop()
        kids = [p for p, pp in parents.items() if pp == parent]
        out += kids
        todo += kids
    return out


def stop_build(solver: Any) -> None:
    """Stop a compiled-code build of ``solver`` that this process started, compiler included."""
    with contextlib.suppress(Exception):  # best effort
        solver.close()


def variant_settings(variant: str, intervals: int, substeps: int, max_starts: int) -> PlannerSettings:
    """The planner settings of a benchmark variant (warm re-solves at the node's real-time tolerances)."""
    if variant == "ipopt":
        return PlannerSettings(intervals=intervals, substeps=substeps, max_starts=max_starts, monte_carlo=False,
                               method="ipopt")
    return PlannerSettings(intervals=intervals, substeps=substeps, max_starts=max_starts, monte_carlo=False,
                           method="sqp", sqp=SqpOptions(codegen=variant == "sqp_compiled"),
                           warm_tol=REAL_TIME_TOL, warm_feasibility_tol=REAL_TIME_FEASIBILITY_TOL)


class Bench:
    """One benchmark run: the configuration, shared planners and cached measurements."""

    def __init__(self, cfg: BenchConfig) -> None:
        defaults = cli_defaults()
        if cfg.max_starts is None:
            cfg = replace(cfg, max_starts=int(defaults["max_starts"]))
        self.cfg = cfg
        self.cli = defaults
        self.unavailable: dict[str, str] = {}
        if "sqp_compiled" in cfg.variants and (reason := codegen_unavailable()):
            self.unavailable["sqp_compiled"] = reason
        self._planners: dict[tuple[int, str], ScenePlanner] = {}
        self._ours: dict[tuple[int, int, str], OursResult | None] = {}
        self._solvers: list[Any] = []
        self.results: dict[str, Any] = {}

    def close(self) -> None:
        """Stop compiled-code builds still running in the background."""
        for solver in self._solvers:
            stop_build(solver)

    @property
    def variants(self) -> list[str]:
        """The variants measured (the unavailable ones left out)."""
        return [v for v in self.cfg.variants if v not in self.unavailable]

    @property
    def primary(self) -> str:
        """The variant the other sections use: the node's (compiled SQP) when measured, else the first."""
        for v in ("sqp_compiled", "sqp", "ipopt"):
            if v in self.variants:
                return v
        return "sqp"

    def planner(self, intervals: int, variant: str = "sqp") -> ScenePlanner:
        """The planner for ``intervals`` and ``variant`` (it keeps its problems)."""
        key = (intervals, variant)
        if key not in self._planners:
            self._planners[key] = ScenePlanner(variant_settings(variant, intervals, self.cfg.substeps,
                                                                self.cfg.max_starts))
        return self._planners[key]

    def obstacles_of(self, variant: str) -> list[int]:
        """The obstacle counts measured for ``variant``."""
        if variant == "ipopt":
            return [n for n in self.cfg.obstacles if n in self.cfg.ipopt_obstacles]
        return list(self.cfg.obstacles)

    def measured(self, variant: str = "sqp") -> set[int]:
        """The obstacle counts measured so far on the base discretisation."""
        return {n for (n, k, v), r in self._ours.items() if k == self.cfg.base_intervals and v == variant and r}

    def ours(self, n: int, intervals: int | None = None, variant: str | None = None) -> OursResult | None:
        """Measurements of our planner for N = ``n`` (cached); None when the variant is unavailable
        or not measured for this N. ``variant`` None: :attr:`primary`."""
        variant = self.primary if variant is None else variant
        intervals = self.cfg.base_intervals if intervals is None else intervals
        key = (n, intervals, variant)
        if variant in self.unavailable or (variant == "ipopt" and (
                n not in self.cfg.ipopt_obstacles or intervals != self.cfg.base_intervals)):
            return None
        if key not in self._ours:
            log(f"ours: N = {n}, {intervals} intervals, {variant}")
            try:
                self._ours[key] = self._measure_ours(n, intervals, variant)
            except Unavailable as exc:
                log(f"ours: {variant} not available: {exc}")
                self.unavailable[variant] = str(exc)
                self._ours[key] = None
        return self._ours[key]

    def _measure_ours(self, n: int, intervals: int, variant: str) -> OursResult:
        cfg = self.cfg
        scene = multi_scene(n)
        planner = self.planner(intervals, variant)
        clock = time.perf_counter()
        prob = planner.problem(scene)
        build = time.perf_counter() - clock
        solver = prob.solver
        compile_s = math.nan
        if variant == "sqp_compiled":
            self._solvers.append(solver)
            clock = time.perf_counter()
            ready = solver.wait_for_codegen(cfg.codegen_timeout_s)
            compile_s = time.perf_counter() - clock
            if not ready:
                status = solver.codegen_status
                stop_build(solver)
                raise Unavailable(f"compiled functions for N = {n} not built within {cfg.codegen_timeout_s:g} s "
                                  f"({status})")
        clock = time.perf_counter()
        first = planner.plan(scene)
        first_cold = time.perf_counter() - clock
        if variant == "sqp_compiled" and solver.codegen_status != "active":
            raise Unavailable(f"compiled functions not in use: {solver.codegen_status}")

        def cold_once() -> tuple[float, Plan]:
            c = time.perf_counter()
            p = planner.plan(scene)
            return time.perf_counter() - c, p

        cold_runs = repeat(cold_once, cfg.min_repeats, cfg.max_repeats, cfg.budget_s)
        cold_plan = cold_runs[-1][1] if cold_runs[-1][1].solved else first
        guess_times = repeat(timed(initial_guesses, scene, intervals, cfg.max_starts), cfg.min_repeats,
                             3 * cfg.max_repeats, 0.2 * cfg.budget_s)
        guesses = initial_guesses(scene, intervals, cfg.max_starts)
        kwargs = prob.solve_kwargs(scene)
        kwargs["time_bounds"] = time_bounds(scene)
        settings = planner.settings
        loose = {}
        if prob.method == "sqp" and settings.start_tol is not None:
            loose = {"tol": settings.start_tol, "max_iter": settings.start_max_iter}

        def solve(g: Guess, **extra: Any) -> tuple[float, Result]:
            c = time.perf_counter()
            r = solver.solve(guess=g, **kwargs, **extra)
            return time.perf_counter() - c, r

        starts = []
        for g in guesses:
            seconds, r = solve(g, **loose)
            starts.append(StartRun(r.status.value, r.T, r.cost, r.iterations, seconds))
        solved = [i for i, s in enumerate(starts) if s.status == "solved"]
        best = min(solved, key=lambda i: starts[i].cost) if solved else 0
        single_runs = repeat(lambda: solve(guesses[best]), cfg.min_repeats, 3 * cfg.max_repeats, cfg.budget_s)
        single_result = single_runs[-1][1]
        split_single = ipopt_split(solver, False, single_result.solve_time) or sqp_split(single_result)

        # warm re-solves as the node does them, starting from the cold plan
        seq = warm_sequence(planner, scene, cold_plan, cfg.warm_steps + 1, cfg.dt, cfg.velocity_noise, cfg.seed + n,
                            cfg.budget_s, cfg.min_repeats + 1)
        first_warm = seq[0][3]  # Ipopt: builds the warm-start instance
        rest = seq[1:]
        warm_plans = [p for _s, _prev, p, _t in rest]
        last = next((p for p in reversed(warm_plans) if p.starts == 1 and p.result is not None), None)
        split_warm = None
        if last is not None:
            split_warm = ipopt_split(solver, True, last.result.solve_time) or sqp_split(last.result)
        viol = max((p.result.max_violation for p in warm_plans if p.solved and p.result is not None), default=math.nan)
        return OursResult(
            n=n, intervals=intervals, variant=variant, build_s=build, compile_s=compile_s, first_cold_s=first_cold,
            cold=Timing([t for t, _ in cold_runs]), cold_plan=cold_plan,
            guesses=Timing(guess_times), starts=starts, best_index=best, best_guess=guesses[best],
            single=Timing([t for t, _ in single_runs]), single_iterations=int(single_result.iterations),
            single_T=float(single_result.T), first_warm_s=first_warm, warm=Timing([t for *_x, t in rest]),
            warm_iterations=[p.iterations for p in warm_plans], warm_fallbacks=sum(p.starts > 1 for p in warm_plans),
            warm_failures=sum(not p.solved for p in warm_plans), warm_violation=float(viol), scene=scene,
            split_single=split_single, split_warm=split_warm,
        )


def _median_int(values: list[int]) -> str:
    return f"{np.median(values):.0f}" if values else "-"


def section_ours(bench: Bench) -> SectionOutput:
    """Section 1: build, cold multi-start, single best start, warm re-solve per N and variant."""
    cfg = bench.cfg
    out = [
        f"A `ScenePlanner` with {cfg.base_intervals} intervals, {cfg.substeps} RK4 sub-steps, up to "
        f"{cfg.max_starts} starts (the `rcs-plan` and node defaults), Monte Carlo check off (section 5); the SQP "
        "problems have 20 obstacle slots (the node's `max_obstacles`), the Ipopt ones are exact-size. Times are "
        "wall times in ms. *Build*: the one-off construction of the problem (and its Ipopt instance); *compile*: "
        "waiting for the compiled functions after that (a background C build, about a second per structure, "
        "cached on disk); *first cold*: the first plan after them; *cold*: repeated cold multi-start plans with "
        "everything built, the starts one after the other (the SQP solver takes each start to a step tolerance "
        "of 1e-4 and then polishes the best one to 1e-8).",
        "",
        "*Starts*: each start alone as the cold plan solves it, and how many solved. *Single start*: a full "
        "solve (1e-8) from the best start, as `solver.solve`. *Warm*: `planner.plan(new_scene, "
        f"warm_start=prev, shift={cfg.dt})` on a sequence of scenes {cfg.dt} s apart (obstacles moved along their "
        f"velocity, velocity perturbed by N(0, {cfg.velocity_noise}^2) m/s per component, start = the previous "
        f"plan at {cfg.dt} s), each from the previous plan, at the node's real-time tolerances for the SQP solver "
        f"(step {REAL_TIME_TOL:g}, violation {REAL_TIME_FEASIBILITY_TOL:g} m); *first warm* (Ipopt) builds the "
        "warm-start instance. *Fallbacks / failures*: warm solves that fell back to a cold multi-start / did not "
        "solve; *warm violation*: the largest constraint violation of a warm plan, m.",
    ]
    summary: list[list[str]] = []
    for variant in cfg.variants:
        out += ["", f"### {VARIANT_TITLES[variant]}", ""]
        if variant in bench.unavailable:
            out.append(f"Not available: {bench.unavailable[variant]}.")
            continue
        rows, rows_w = [], []
        if variant == "ipopt":
            out += [f"Measured for N in {{{', '.join(map(str, bench.obstacles_of(variant)))}}} only: a cold plan "
                    "takes seconds at N = 20.", ""]
        for n in bench.obstacles_of(variant):
            r = bench.ours(n, variant=variant)
            if r is None:
                out.append(f"Not available: {bench.unavailable.get(variant, 'not measured')}.")
                break
            it = sorted(s.iterations for s in r.starts)
            row = [n, ms(r.build_s, 0)]
            if variant == "sqp_compiled":
                row.append(ms(r.compile_s, 0))
            row += [ms(r.first_cold_s, 0), ms(r.cold.median), ms(r.cold.p95), r.cold.n,
                    f"{len(r.starts)} ({sum(s.status == 'solved' for s in r.starts)} solved)",
                    f"{sum(it)} ({it[0]}-{it[-1]})" if it else "-", ms(sum(s.seconds for s in r.starts)),
                    ms(r.guesses.median), f"{r.cold_T:.4f}"]
            rows.append(row)
            rel = abs(r.single_T - r.cold_T) / r.cold_T
            rows_w.append([n, r.best_index, ms(r.single.median), ms(r.single.p95), r.single.n, r.single_iterations,
                           f"{rel:.1e}", ms(r.first_warm_s, 1), ms(r.warm.median), ms(r.warm.p95), r.warm.n,
                           _median_int(r.warm_iterations), f"{r.warm_fallbacks} / {r.warm_failures}",
                           f"{r.warm_violation:.1e}"])
        if rows:
            header = ["N", "build"] + (["compile"] if variant == "sqp_compiled" else []) + [
                "first cold", "cold median", "cold p95", "runs", "starts", "iterations (all starts)",
                "sum of starts alone", "guesses", "t_f [s]"]
            out += [*table(header, rows), "",
                    *table(["N", "best start", "single median", "single p95", "runs", "iterations",
                            "t_f rel. diff. to cold", "first warm", "warm median", "warm p95", "runs",
                            "warm iterations", "fallbacks / failures", "warm violation"], rows_w)]
        for n in (2, 10, 20):
            r = bench.ours(n, variant=variant) if n in bench.obstacles_of(variant) else None
            if r is None:
                continue
            summary.append(target_row(f"warm re-solve, N = {n} ({variant})", r.warm.median, r.warm.p95,
                                      LIMITS[f"warm_{n}"], "in process, real-time tolerances"
                                      if variant != "ipopt" else "in process", "ours"))
            solved = sum(s.status == "solved" for s in r.starts)
            cold_met = r.cold.median <= LIMITS[f"cold_{n}"] and r.all_starts_solved
            summary.append(target_row(f"cold plan with multi-start, N = {n} ({variant})", r.cold.median,
                                      r.cold.p95, LIMITS[f"cold_{n}"], f"in process, NLP built; {solved} of "
                                      f"{len(r.starts)} starts solved", "ours", met=cold_met))
    return SectionOutput(out, summary)


# ----------------------------------------------------------------------------- levers
@dataclass
class StageOrderedNlp:
    """An Ipopt problem's multiple-shooting NLP in stage order, the form Fatrop's structure detection reads.

    Stage k holds the state (z_k, T_k) and the controls u_k: the free final time is a state
    of every stage with T_{k+1} = T_k. Per stage, the dynamics rows come first, then the path
    rows of the stage (at k = 0 the initial condition and the path rows at t = 0); the terminal
    rows close the last stage.
    """

    nlp: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    #: per constraint row, whether it is an equality (Fatrop's ``equality`` option)
    equality: list[bool]
    nz: int
    nu: int
    intervals: int

    def pack(self, T: float, Z: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The decision vector of final time ``T``, states ``Z`` (N + 1, nz) and controls ``U`` (N, nu)."""
        parts = []
        for k in range(self.intervals + 1):
            parts += [Z[k], [T]] + ([U[k]] if k < self.intervals else [])
        return np.concatenate([np.asarray(p, float).ravel() for p in parts])

    def final_time(self, x: np.ndarray) -> float:
        """T of a decision vector."""
        return float(np.asarray(x).ravel()[self.nz])


def stage_ordered_nlp(solver: Any, time_bounds_: tuple[float, float]) -> StageOrderedNlp:
    """The NLP of an Ipopt :class:`~rcs_planner.core.solver.RcsSolver` (multiple shooting) in stage order."""
    from rcs_planner.core.transcription import path_rows

    model, tr, pf, ocp = solver.model, solver.transcription, solver.problem, solver.ocp
    N, nz, nu = tr.intervals, model.nz, pf.nu
    layout = solver.layout
    P = ca.SX.sym("P", layout.size)
    d, p0 = P[: pf.nd], P[pf.nd: pf.nd + pf.np_]
    alpha, qw = P[pf.nd + pf.np_], P[pf.nd + pf.np_ + 1: layout.members_start]
    members = P[layout.members_start:]
    interval = tr._interval_function(model)
    xlb, xub = ocp.bounds("state")
    ulb, uub = ocp.bounds("control")
    lo, hi = time_bounds_
    zlb = np.concatenate([xlb, np.full(model.n_sens, -np.inf), [lo]])
    zub = np.concatenate([xub, np.full(model.n_sens, np.inf), [hi]])
    w, lbx, ubx, g, lbg, ubg = [], [], [], [], [], []

    def rows(expr: ca.SX, low: float, high: float) -> None:
        g.append(expr)
        lbg.extend([low] * expr.numel())
        ubg.extend([high] * expr.numel())

    X = ca.SX.sym("X_0", nz + 1)
    w.append(X)
    lbx.append(zlb)
    ubx.append(zub)
    cost = ca.SX(0)
    for k in range(N):
        u = ca.SX.sym(f"U_{k}", nu)
        w.append(u)
        lbx.append(ulb)
        ubx.append(uub)
        z, T = X[:nz], X[nz]
        h = T / N
        z_end, q_nominal, q_penalty, _defects, g_points = interval(z, u, ca.SX(0, 1), k * h, h, p0, d, alpha, qw,
                                                                   members)
        cost = cost + q_nominal + q_penalty
        nxt = ca.SX.sym(f"X_{k + 1}", nz + 1)
        rows(nxt - ca.vertcat(z_end, T), 0.0, 0.0)
        if k == 0:
            rows(z - model.augment_initial(pf.x0(d)), 0.0, 0.0)
            rows(path_rows(model, z, p0, 0.0, d, members), -np.inf, 0.0)
        rows(g_points, -np.inf, 0.0)
        X = nxt
        w.append(X)
        lbx.append(zlb)
        ubx.append(zub)
    zN, TN = X[:nz], X[nz]
    rows(pf.psi(zN[: pf.nx], TN, d), 0.0, 0.0)
    cost = cost + pf.phi(zN[: pf.nx], TN, d)
    nlp = {"x": ca.vertcat(*w), "p": P, "f": cost, "g": ca.vertcat(*g)}
    lbg_a, ubg_a = np.array(lbg, float), np.array(ubg, float)
    return StageOrderedNlp(nlp, np.concatenate(lbx), np.concatenate(ubx), lbg_a, ubg_a,
                           [bool(a == b) for a, b in zip(lbg_a, ubg_a)], nz, nu, N)


def fatrop_solver(stage: StageOrderedNlp, tol: float = 1e-8, max_iter: int = 500) -> ca.Function:
    """Fatrop on a stage-ordered NLP (structure detection from the sparsity, equality flags)."""
    opts = {"structure_detection": "auto", "equality": stage.equality, "expand": True, "print_time": False,
            "fatrop": {"print_level": 0, "tol": tol, "max_iter": max_iter, "mu_init": 0.1}}
    return ca.nlpsol("fatrop_stage_ordered", "fatrop", stage.nlp, opts)


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Standard output of this process, C libraries included (qpOASES prints a banner), discarded."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _qp_solvers() -> list[str]:
    return [name for name in ("daqp", "qpoases", "qrqp", "osqp", "hpipm", "proxqp", "piqp", "highs")
            if ca.has_conic(name)]


@contextlib.contextmanager
def _recording_qps(store: list[tuple]) -> Iterator[None]:
    """Record the dense QPs the SQP solver solves (H, g, A, lba, uba, lbx, ubx) while active."""
    from rcs_planner.core import sqp as sqp_module

    original = sqp_module._Instance._dense_qp

    def recorded(self, H, g, A, lba, uba, lbx, ubx):
        store.append(tuple(np.array(a, float, copy=True) for a in (H, g, A, lba, uba, lbx, ubx)))
        return original(self, H, g, A, lba, uba, lbx, ubx)

    sqp_module._Instance._dense_qp = recorded
    try:
        yield
    finally:
        sqp_module._Instance._dense_qp = original


def _qp_lever(qps: list[tuple], repeats: int) -> list[list[Any]]:
    """Each available conic plugin on the recorded QPs: median ms per QP and agreement with DAQP."""
    rows = []
    reference: list[np.ndarray | None] = []
    for name in _qp_solvers():
        times, errors, failures = [], [], 0
        for i, (H, g, A, lba, uba, lbx, ubx) in enumerate(qps):
            n, m = H.shape[0], A.shape[0]
            opts: dict[str, Any] = {"error_on_fail": False}
            if name == "qpoases":
                opts["printLevel"] = "none"
            elif name in ("qrqp",):
                opts["print_iter"] = False
                opts["print_header"] = False
            elif name == "osqp":
                opts["osqp"] = {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000}
            elif name == "highs":
                opts["highs"] = {"output_flag": False}
            elif name == "hpipm":  # the dense QP as one stage of states
                opts.update({"N": 0, "nx": [n], "nu": [0], "ng": [m]})
            try:
                with _quiet_stdout():
                    qp = ca.conic("lever_qp", name, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)},
                                  opts)
            except RuntimeError:
                failures += 1
                continue
            args = {"h": H, "g": g, "a": A, "lba": lba, "uba": uba, "lbx": lbx, "ubx": ubx}

            def once(qp: ca.Function = qp, args: dict = args) -> float:
                c = time.perf_counter()
                qp(**args)
                return time.perf_counter() - c

            with _quiet_stdout():
                try:
                    sol = qp(**args)
                    times += [min(once() for _ in range(repeats))]
                except RuntimeError:
                    failures += 1
                    continue
            x = np.asarray(sol["x"]).ravel()
            ok = bool(qp.stats().get("success", True)) and np.all(np.isfinite(x))
            if name == "daqp":
                reference.append(x if ok else None)
            elif i < len(reference) and reference[i] is not None:
                errors.append(float(np.max(np.abs(x - reference[i])) / (1.0 + np.max(np.abs(reference[i])))))
            failures += not ok
        rows.append([name, len(times), ms(float(np.median(times)), 3) if times else "-",
                     ms(float(np.max(times)), 3) if times else "-",
                     f"{max(errors):.1e}" if errors else ("reference" if name == "daqp" else "-"), failures])
    return rows


def section_levers(bench: Bench) -> SectionOutput:
    """Section 2: the levers of the issue measured side by side, kept or dropped."""
    cfg = bench.cfg
    base = bench.primary
    lines = [
        "Each lever measured on the reference scenes (section 1's discretisation) against what the planner "
        f"ships, the {base} variant of section 1. Times in ms; *t_f diff.*: relative to the shipped solve from "
        "the same point.",
        "",
        "What was kept, and what was dropped and why (the tables below are the evidence):",
        "",
        "- **Kept: a condensed SQP solver** (`rcs_planner/core/sqp.py`) instead of Ipopt on the full NLP: exact "
        "Hessians of small per-interval and per-obstacle functions, a dense QP per iteration of 1 + N_u x K "
        "variables, warm starts from the previous plan and its multipliers. It reaches Ipopt's t_f (section 1, "
        "and a test to 1e-5) at a fraction of the time per start.",
        "- **Kept: compiled functions** (C, `-O2`, built in a background process, cached on disk by "
        "structure): 2-4x on every solve; the on-disk cache is the solver kept across processes (`rcs-plan "
        "--codegen`, and every node start after the first).",
        "- **Kept: fewer inequality rows** by screening: rows far from their bound stay out of the QP (still "
        "evaluated), no structure change; the QPs hold a few percent of the rows.",
        "- **Kept: DAQP** for the dense QPs; the other conic plugins are slower on these QPs or less accurate.",
        "- **Kept: real-time tolerances** for warm updates (a step of 1e-4, a violation of 1e-5 m; the next "
        "update goes on from there). **Dropped: 1-2 SQP iterations per update** (acados-style RTI): fastest, "
        "but the plans then violate the safe distance by millimetres to centimetres, beyond the 1e-3 of r a "
        "published plan may lose.",
        "- **Dropped: Fatrop** on the stage-ordered NLP: it solves every start, faster than Ipopt on the same "
        "NLP, but each iteration evaluates the full NLP's exact Hessian through CasADi and costs several times "
        "an SQP iteration here; as an interior-point method it cannot use a warm start well either.",
        "- **Dropped: CasADi's `sqpmethod`** with qrqp: it needs a regularised Hessian and then converges "
        "slowly (it stops at its iteration limit, seconds per start).",
        "- **Dropped: HPIPM** as the QP solver: the condensed QP has no stage structure left, and as one dense "
        "stage HPIPM is slower than DAQP; a sparse multiple-shooting QP for HPIPM would mean the sensitivity "
        "states as QP variables, many times the variables of the condensed QP.",
        "- **Ipopt options:** `mu_strategy adaptive` saves 15-35 % of Ipopt's iterations and time; Ipopt now "
        "plans only the collocation and track forms, which keep the default (the monotone strategy the "
        "experiments were run with). A limited-memory Hessian needs more iterations and time.",
        "- **Dropped for the SQP solver: forked workers** for the starts: a start takes milliseconds, a fork "
        "and its result pickling more (`rcs-plan --workers 2` is kept for Ipopt).",
    ]
    summary: list[list[str]] = []

    # ---- Fatrop, Ipopt and the SQP solver per start
    rows_f = []
    for n in cfg.lever_obstacles:
        ours = bench.ours(n, variant=base)
        ipopt_planner = bench.planner(cfg.base_intervals, "ipopt")
        if ours is None:
            continue
        scene = ours.scene
        log(f"levers: Fatrop, N = {n}")
        prob = ipopt_planner.problem(scene)
        kwargs = prob.solve_kwargs(scene)
        P = np.asarray(prob.solver.parameters(kwargs["data"], None, None, kwargs["weight"],
                                              kwargs["members"])).ravel()
        bounds = time_bounds(scene)
        stage = stage_ordered_nlp(prob.solver, bounds)
        guesses = initial_guesses(scene, cfg.base_intervals, cfg.max_starts)
        x0s = []
        for g in guesses:
            out = prob.solver.tp.outputs(prob.solver.pack_guess(g, P), P)
            x0s.append(stage.pack(float(out[0]), np.asarray(out[1]).T, np.asarray(out[2]).T))
        ipopt_opts = {"expand": True, "print_time": False,
                      "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 3000}}
        contenders = [("fatrop", lambda st=stage: fatrop_solver(st)),
                      ("ipopt", lambda st=stage, o=ipopt_opts: ca.nlpsol("ipopt_stage_ordered", "ipopt", st.nlp, o))]
        for name, make in contenders:
            clock = time.perf_counter()
            try:
                fn = make()
            except RuntimeError as exc:
                rows_f.append([n, f"{name} (stage-ordered NLP)", f"build failed: {str(exc)[:80]}"] + [""] * 6)
                continue
            build = time.perf_counter() - clock
            secs, its, Ts, ok = [], [], [], 0
            for x0 in x0s:
                c = time.perf_counter()
                sol = fn(x0=x0, p=P, lbx=stage.lbx, ubx=stage.ubx, lbg=stage.lbg, ubg=stage.ubg)
                secs.append(time.perf_counter() - c)
                st = fn.stats()
                its.append(int(st.get("iter_count", 0)))
                Ts.append(stage.final_time(np.asarray(sol["x"])))
                ok += bool(st.get("success", False))
            best = min(Ts)
            rows_f.append([n, f"{name} (stage-ordered NLP)", ms(build, 0), f"{ok}/{len(x0s)}",
                           ms(float(np.median(secs))), ms(sum(secs)), sum(its), ms(sum(secs) / max(sum(its), 1), 2),
                           f"{abs(best - ours.single_T) / ours.single_T:.1e}"])
        solver = bench.planner(cfg.base_intervals, base).problem(scene).solver
        kw = bench.planner(cfg.base_intervals, base).problem(scene).solve_kwargs(scene)
        secs, its, Ts, ok = [], [], [], 0
        for g in guesses:
            c = time.perf_counter()
            r = solver.solve(guess=g, time_bounds=bounds, **kw)
            secs.append(time.perf_counter() - c)
            its.append(r.iterations)
            Ts.append(r.T if r.success else math.inf)
            ok += r.success
        rows_f.append([n, f"our SQP ({base}), full tolerance", "see section 1", f"{ok}/{len(guesses)}",
                       ms(float(np.median(secs))), ms(sum(secs)), sum(its), ms(sum(secs) / max(sum(its), 1), 2),
                       f"{abs(min(Ts) - ours.single_T) / ours.single_T:.1e}"])
        # CasADi's own SQP on the full NLP, from the best start (the smallest N only: it is slow)
        if n != min(cfg.lever_obstacles):
            continue
        log(f"levers: sqpmethod, N = {n}")
        max_iter = 50
        try:
            fn = ca.nlpsol("sqpmethod_full", "sqpmethod", prob.solver.tp.nlp,
                           {"expand": True, "qpsol": "qrqp", "max_iter": max_iter, "print_time": False,
                            "print_header": False, "print_iteration": False, "print_status": False,
                            "error_on_fail": False, "convexify_strategy": "regularize",
                            "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False}})
            w0 = prob.solver.pack_guess(ours.best_guess, P)
            lbw, ubw = prob.solver.tp.lbw.copy(), prob.solver.tp.ubw.copy()
            lbw[0], ubw[0] = bounds
            c = time.perf_counter()
            with contextlib.redirect_stdout(io.StringIO()):
                sol = fn(x0=w0, p=P, lbx=lbw, ubx=ubw, lbg=prob.solver.tp.lbg, ubg=prob.solver.tp.ubg)
            sec = time.perf_counter() - c
            try:
                st = fn.stats()
                status = "1/1" if st.get("success") else f"0/1 ({st.get('return_status')})"
                iters = int(st.get("iter_count", 0))
            except RuntimeError:  # sqpmethod's stats fail after some QP failures
                status, iters = "0/1 (no statistics)", 0
            T = float(np.asarray(sol["x"]).ravel()[0])
            rows_f.append([n, f"CasADi sqpmethod + qrqp, regularized Hessian (full NLP, best start, at most "
                              f"{max_iter} iterations)", "-", status, ms(sec), ms(sec), iters,
                           ms(sec / max(iters, 1), 2), f"{abs(T - ours.single_T) / ours.single_T:.1e}"])
        except RuntimeError as exc:
            rows_f.append([n, "CasADi sqpmethod + qrqp", f"failed: {str(exc)[:80]}"] + [""] * 6)
    lines += [
        "",
        "### Fatrop, Ipopt and the SQP solver, per start",
        "",
        "Every start of the cold multi-start solved to 1e-8 by Fatrop and by Ipopt on the stage-ordered NLP "
        "(`rcs_planner.tools.bench.stage_ordered_nlp`: stage k holds (z_k, T_k) and u_k with T_{k+1} = T_k, dynamics "
        "rows first, then the stage's path rows; `structure_detection: 'auto'` and the `equality` flags), by "
        "our SQP solver, and by CasADi's `sqpmethod` (exact Hessian, qrqp) on the full NLP from the best start. "
        "*t_f diff.*: the best start's t_f against section 1's single start. `sqpmethod` needs a convexified "
        "Hessian: without one qrqp does not return from the first indefinite QP, and `eigen-clip` / "
        "`eigen-reflect` stop at iteration 0 with a failed QP.",
        "",
        *table(["N", "solver", "build", "solved", "per start median", "all starts", "iterations", "ms per iteration",
                "t_f diff."], rows_f),
    ]

    # ---- real-time iterations
    rows_r = []
    for n in cfg.lever_obstacles:
        ours = bench.ours(n, variant=base)
        if ours is None:
            continue
        log(f"levers: real-time iterations, N = {n}")
        planner = bench.planner(cfg.base_intervals, base)
        prob = planner.problem(ours.scene)
        for label, extra in (("converged (1e-8)", {"tol": 1e-8, "feasibility_tol": 1e-7}),
                             (f"real-time tolerances ({REAL_TIME_TOL:g}, shipped)",
                              {"tol": REAL_TIME_TOL, "feasibility_tol": REAL_TIME_FEASIBILITY_TOL}),
                             ("2 iterations", {"max_iter": 2}), ("1 iteration (RTI)", {"max_iter": 1})):
            rng = np.random.default_rng(cfg.seed + n)
            reference = [o.velocity for o in ours.scene.obstacles]
            prev, prev_scene = ours.cold_plan, ours.scene
            secs, errs, viols, iters = [], [], [], []
            for _ in range(cfg.warm_steps):
                scene = warm_step(prev_scene, prev, cfg.dt, reference, cfg.velocity_noise, rng)
                kw = prob.solve_kwargs(scene)
                kw["time_bounds"] = time_bounds(scene)
                guess = shifted_guess(prev, cfg.dt, cfg.base_intervals, prob.model)
                c = time.perf_counter()
                r = prob.solver.solve(guess=guess, warm_start=prev.result, **kw, **extra)
                secs.append(time.perf_counter() - c)
                exact = prob.solver.solve(guess=guess, warm_start=prev.result, **kw)
                errs.append(abs(r.T - exact.T) / exact.T)
                viols.append(r.max_violation)
                iters.append(r.iterations)
                if not np.all(np.isfinite(r.u)):
                    break
                prev = planner._to_plan(scene, prob, r, secs[-1], r.iterations, 1)
                prev_scene = scene
            rows_r.append([n, label, len(secs), ms(float(np.median(secs))), ms(float(np.percentile(secs, 95))),
                           f"{np.median(iters):.0f}", f"{max(errs):.1e}", f"{max(viols):.1e}"])
    lines += [
        "",
        "### SQP real-time iterations",
        "",
        f"Warm updates of section 1's kind ({cfg.dt} s apart) where each update goes on from the previous "
        "update's iterate, solved or not (as acados' RTI does), with at most 1 or 2 SQP iterations, to the "
        "node's real-time tolerances, or to convergence. *t_f diff.* and *violation* (m, the largest over the "
        "constraint points): each update against a converged solve from the same point, worst over the "
        "sequence. A plan that gives up more than 1e-3 of the safe distance cannot be published.",
        "",
        *table(["N", "update", "updates", "median", "p95", "iterations", "worst t_f diff.", "worst violation"],
               rows_r),
    ]

    # ---- fewer inequality rows: screening
    rows_s = []
    for n in cfg.lever_obstacles:
        ours = bench.ours(n, variant=base)
        if ours is None:
            continue
        log(f"levers: screening, N = {n}")
        settings = bench.planner(cfg.base_intervals, base).settings
        for label, screen in (("screened (shipped, 2 gradient lengths)", settings.sqp.screen),
                              ("every row in every QP", 1e9)):
            planner = ScenePlanner(replace(settings, sqp=replace(settings.sqp, screen=screen)))
            prob = planner.problem(ours.scene)
            if settings.sqp.codegen:
                prob.solver.wait_for_codegen(cfg.codegen_timeout_s)
            planner.plan(ours.scene)
            kw = prob.solve_kwargs(ours.scene)
            single = repeat(timed(prob.solver.solve, guess=ours.best_guess, time_bounds=time_bounds(ours.scene),
                                  **kw), cfg.min_repeats, cfg.max_repeats, 0.25 * cfg.budget_s)
            r = prob.solver.solve(guess=ours.best_guess, time_bounds=time_bounds(ours.scene), **kw)
            seq = warm_sequence(planner, ours.scene, planner.plan(ours.scene), cfg.warm_steps, cfg.dt,
                                cfg.velocity_noise, cfg.seed + n, 0.25 * cfg.budget_s, cfg.min_repeats)
            rows_s.append([n, label, r.timing.get("rows", "-"), r.timing.get("qp_rows", "-"),
                           ms(float(np.median(single))), r.iterations, ms(float(np.median([t for *_x, t in seq]))),
                           f"{abs(r.T - ours.single_T) / ours.single_T:.1e}"])
            stop_build(prob.solver)
    lines += [
        "",
        "### Fewer inequality rows",
        "",
        "The SQP solver leaves out of each QP the rows whose value is more than `SqpOptions.screen` gradient "
        "lengths from their bound (obstacle-time pairs that cannot come near within the trust region); they "
        "are still evaluated, so a step that breaks one is rejected. Ipopt's NLP keeps every row. *Rows*: "
        "inequality rows of the solve; *QP rows*: the most any QP held.",
        "",
        *table(["N", "QPs", "inequality rows", "most in one QP", "single start median", "iterations",
                "warm median", "t_f diff."], rows_s),
    ]

    # ---- QP solvers on the SQP solver's QPs
    qps: list[tuple] = []
    n_qp = max(cfg.lever_obstacles) if cfg.lever_obstacles else 2
    ours = bench.ours(n_qp, variant=base)
    if ours is not None:
        log(f"levers: QP solvers, N = {n_qp}")
        planner = bench.planner(cfg.base_intervals, base)
        with _recording_qps(qps):
            plan = planner.plan(ours.scene)
            warm_sequence(planner, ours.scene, plan, 5, cfg.dt, cfg.velocity_noise, cfg.seed)
    rows_q = _qp_lever(qps[:: max(1, len(qps) // 40)], 3) if qps else []
    size = f"{qps[0][0].shape[0]} variables, {min(q[2].shape[0] for q in qps)}-{max(q[2].shape[0] for q in qps)} " \
        "rows" if qps else "-"
    lines += [
        "",
        "### QP solvers",
        "",
        f"The dense condensed QPs of one cold plan and 5 warm updates at N = {n_qp} ({size}), recorded and "
        "solved again by every conic plugin of the CasADi wheel (best of 3 per QP). *Difference*: the largest "
        "relative difference of the solution from DAQP's (the shipped one); HPIPM gets the dense QP as one "
        "stage of states (`N = 0`; the condensed QP has no stage structure left), which is what CasADi's "
        "interface allows for it.",
        "",
        *table(["QP solver", "QPs", "median per QP", "largest", "difference to DAQP", "failures"], rows_q),
    ]

    # ---- Ipopt options
    rows_i = []
    for n in cfg.lever_obstacles:
        ours = bench.ours(n, variant=base)
        ref = bench.ours(n, variant="ipopt")
        if ours is None or ref is None:
            continue
        for label, ipopt in (("defaults of the planner", {}), ("mu_strategy adaptive", {"mu_strategy": "adaptive"}),
                             ("limited-memory Hessian", {"hessian_approximation": "limited-memory"})):
            log(f"levers: Ipopt {label}, N = {n}")
            settings = bench.planner(cfg.base_intervals, "ipopt").settings
            planner = ScenePlanner(replace(settings, solver=replace(settings.solver, ipopt=ipopt)))
            prob = planner.problem(ours.scene)
            kw = prob.solve_kwargs(ours.scene)
            runs = [prob.solver.solve(guess=ours.best_guess, time_bounds=time_bounds(ours.scene), **kw)
                    for _ in range(2)]
            r = runs[-1]
            rows_i.append([n, label, "solved" if r.success else r.return_status, ms(r.solve_time), r.iterations,
                           f"{abs(r.T - ours.single_T) / ours.single_T:.1e}"])
    lines += [
        "",
        "### Ipopt options",
        "",
        "Ipopt on the full NLP from the best start with changed options (MUMPS is the only linear solver in the "
        "wheel).",
        "",
        *table(["N", "options", "status", "solve", "iterations", "t_f diff."], rows_i),
    ]

    # ---- compiled functions
    rows_c = []
    for n in cfg.obstacles:
        a, b = bench.ours(n, variant="sqp"), bench.ours(n, variant="sqp_compiled")
        if a is None or b is None:
            continue
        rows_c.append([n, ms(a.warm.median), ms(b.warm.median), ratio(a.warm.median, b.warm.median),
                       ms(a.cold.median), ms(b.cold.median), ratio(a.cold.median, b.cold.median),
                       ms(b.compile_s, 0)])
    lines += [
        "",
        "### Compiled functions",
        "",
        "From section 1: the SQP solver with its per-interval and per-member functions interpreted by CasADi's "
        "virtual machine and compiled to C (`-O2`; built in a background process and cached on disk by "
        "structure, so a second process, or `rcs-plan --codegen`, loads them; *compile*: the one-off build "
        "into an empty cache).",
        "",
        *table(["N", "warm, interpreted", "warm, compiled", "speed-up", "cold, interpreted", "cold, compiled",
                "speed-up", "compile"], rows_c),
    ]
    for row in rows_f:
        if row[1].startswith("fatrop") and row[4] not in ("", None):
            summary.append([f"Fatrop per start, N = {row[0]}", row[4], "", "", "",
                            f"stage-ordered NLP; {row[3]} solved, {row[7]} ms per iteration", "levers"])
    return SectionOutput(lines, summary)


# ----------------------------------------------------------------------------- peers
@dataclass
class PeerRow:
    """The repeated runs of one peer on one N."""

    n: int
    name: str
    runs: list[PeerResult] = field(default_factory=list)

    @property
    def call(self) -> Timing:
        """Per-call time: build + solve for the peers that rebuild per call, solve only for slsqp_casadi
        (its CasADi functions could be built once)."""
        if self.name == "slsqp_casadi":
            return Timing([r.solve_time for r in self.runs])
        return Timing([r.total_time for r in self.runs])


def section_peers(bench: Bench) -> SectionOutput:
    """Section 2: the peers on the same NLP from our best start."""
    cfg = bench.cfg
    variants = [v for v in cfg.variants if v not in bench.unavailable]
    rows, summary = [], []
    warmed = False
    for n in cfg.peer_obstacles:
        ours = bench.ours(n)
        if ours is None:
            continue
        ours_v = {v: bench.ours(n, variant=v) for v in variants}
        problem = PeerProblem.from_scene(ours.scene, cfg.base_intervals, cfg.substeps, time_bounds(ours.scene))
        if not warmed:  # imports and first calls of each peer
            for name in cfg.peers:
                solve_peer(name, problem, ours.best_guess, cfg.peer_cap_s)
            warmed = True
        for name in cfg.peers:
            log(f"peers: {name}, N = {n}")
            row = PeerRow(n, name)
            for _ in range(cfg.peer_repeats):
                res = solve_peer(name, problem, ours.best_guess, cfg.peer_cap_s)
                row.runs.append(res)
                if not res.success or res.total_time > cfg.peer_slow_s:
                    break
            last = row.runs[-1]
            solved = sum(r.success for r in row.runs)
            rel = abs(last.T - ours.single_T) / ours.single_T if math.isfinite(last.T) else math.nan
            same = "yes" if rel <= SAME_OPTIMUM_RTOL and last.success else "no"
            call = row.call
            status = f"{solved}/{len(row.runs)} solved" if solved == len(row.runs) else \
                f"{last.status}: {last.message[:60]}"
            speed = []
            for r in ours_v.values():
                speed += [ratio(call.median, r.single.median) if r else "-",
                          ratio(call.median, r.cold.median) if r else "-"]
            rows.append([n, name, status, last.iterations, last.function_evaluations,
                         ms(float(np.median([r.build_time for r in row.runs])), 0),
                         ms(float(np.median([r.solve_time for r in row.runs])), 0), ms(call.median, 0),
                         f"{last.T:.4f}" if math.isfinite(last.T) else "-",
                         f"{rel:.1e}" if math.isfinite(rel) else "-", same, *speed])
            if n in (2, 10):
                for v, r in ours_v.items():
                    if r is not None:
                        summary.append([f"our speed-up over {name}, N = {n} ({v})",
                                        ratio(call.median, r.single.median), "", "", "",
                                        f"per solve; vs our cold multi-start {ratio(call.median, r.cold.median)}",
                                        "peers"])
    speed_header = []
    for v in variants:
        speed_header += [f"our speed-up per solve ({v})", f"our speed-up vs cold ({v})"]
    lines = [
        f"The same NLP ({cfg.base_intervals} intervals, {cfg.substeps} RK4 sub-steps, constraints at every "
        "sub-step, Simpson quadrature of the penalty) from the same start as our single-start solve (the best "
        "start of our multi-start), written independently in `rcs_planner/tools/peers.py`:",
        "",
        "- `opti`: CasADi `Opti`, MX expressions, not expanded, multiple shooting with the knot states as "
        "variables, dg/dp by `casadi.jacobian` on MX; rebuilt on every call, so a call is build + solve "
        "(the solve includes CasADi's creation of the Ipopt instance). Same Ipopt options as ours.",
        "- `slsqp_fd`: scipy SLSQP on single shooting (variables T and the controls, states by RK4 "
        "simulation), gradients and Jacobians by scipy's forward differences of a vectorised numpy model "
        "(cost and constraints share cached simulations); the usual approach of Python MPC planners.",
        "- `slsqp_casadi`: the same single-shooting SLSQP with exact gradients and Jacobians from CasADi SX "
        "functions; their one-off construction is *build*, a call is the solve only.",
        "",
        f"One warm-up call of each peer, then up to {cfg.peer_repeats} runs, with a {cfg.peer_cap_s:g} s cap (a "
        f"run slower than {cfg.peer_slow_s:g} s is not repeated). *Per solve*: the peer's per-call median over "
        "our single-start median (with interpreted or compiled functions); *vs cold*: over our full cold "
        "multi-start plan (below 1x: our "
        f"multi-start costs more than their single solve). *Same optimum*: t_f within {SAME_OPTIMUM_RTOL:g} "
        "relative of ours. Times in ms; *evals*: objective evaluations (Ipopt) or model evaluations (SLSQP).",
        "",
        *table(["N", "peer", "status", "iterations", "evals", "build", "solve", "per call", "t_f [s]",
                "t_f rel. diff.", "same optimum", *speed_header], rows),
    ]
    return SectionOutput(lines, summary)


# ----------------------------------------------------------------------------- scaling
def _fits(xs: list[int], rs: list[OursResult]) -> dict[str, float]:
    return {
        "single": power_law(xs, [r.single.median for r in rs]),
        "cold": power_law(xs, [r.cold.median for r in rs]),
        "warm": power_law(xs, [r.warm.median for r in rs]),
        "iterations": power_law(xs, [r.single_iterations for r in rs]),
        "build": power_law(xs, [r.build_s for r in rs]),
    }


def _growth(fits: dict[str, float], var: str) -> str:
    return (f"the single-start solve time grows about as {var}^{exponent(fits['single'])}, the cold multi-start "
            f"plan as {var}^{exponent(fits['cold'])}, the warm re-solve as {var}^{exponent(fits['warm'])}, the "
            f"iterations as {var}^{exponent(fits['iterations'])} and the NLP build as "
            f"{var}^{exponent(fits['build'])}")


def section_scaling(bench: Bench) -> SectionOutput:
    """Section 3: solve time and iterations against N and against the number of intervals."""
    cfg = bench.cfg
    lines = ["Medians in ms (from section 1, and more runs of the same kind). Exponents are least-squares "
             "slopes on log-log axes."]
    summary = []
    for variant in bench.variants:
        ns = [n for n in cfg.obstacles if bench.ours(n, variant=variant) is not None]
        rs = [bench.ours(n, variant=variant) for n in ns]
        if len(rs) < 2:
            continue
        rows = [[r.n, ms(r.single.median), r.single_iterations, ms(r.cold.median), ms(r.warm.median),
                 _median_int(r.warm_iterations), ms(r.build_s, 0)] for r in rs]
        fits = _fits(ns, rs)
        lines += ["", f"### Against the number of obstacles N ({cfg.base_intervals} intervals, {variant})", "",
                  *table(["N", "single start", "iterations", "cold multi-start", "warm", "warm iterations",
                          "build"], rows),
                  "", f"Observed over N = {ns[0]}..{ns[-1]}: {_growth(fits, 'N')}."]
        summary.append([f"growth with N ({variant})", "", "", "", "",
                        f"single solve ~ N^{exponent(fits['single'])}, warm ~ N^{exponent(fits['warm'])}",
                        "scaling"])
    n_k = cfg.scaling_obstacles
    ks = list(cfg.intervals)
    k_variant = "sqp" if "sqp" in bench.variants else bench.primary
    rk = [bench.ours(n_k, k, variant=k_variant) for k in ks]
    rk = [r for r in rk if r is not None]
    if rk:
        ks = [r.intervals for r in rk]
        rows_k = [[r.intervals, ms(r.single.median), r.single_iterations, ms(r.cold.median), ms(r.warm.median),
                   _median_int(r.warm_iterations), ms(r.build_s, 0), f"{r.cold_T:.4f}"] for r in rk]
        fits_k = _fits(ks, rk)
        lines += ["", f"### Against the number of intervals K (N = {n_k}, {k_variant})", "",
                  *table(["K", "single start", "iterations", "cold multi-start", "warm", "warm iterations", "build",
                          "t_f [s]"], rows_k),
                  "", f"Observed over K = {ks[0]}..{ks[-1]}: {_growth(fits_k, 'K')}."]
        summary.append([f"growth with intervals K ({k_variant})", "", "", "", "",
                        f"single solve ~ K^{exponent(fits_k['single'])}, warm ~ K^{exponent(fits_k['warm'])}",
                        "scaling"])
    return SectionOutput(lines, summary)


# ----------------------------------------------------------------------------- Monte Carlo
def section_montecarlo(bench: Bench) -> SectionOutput:
    """Section 4: collision-probability throughput, vectorised against the plain loop."""
    cfg = bench.cfg
    rows, summary = [], []
    for n in cfg.mc_obstacles:
        r = bench.ours(n)
        if r is None:
            continue
        log(f"montecarlo: N = {n}")
        scene, plan = r.scene, r.cold_plan
        obstacles = list(scene.obstacles)
        radii = [scene.safe_distance_of(o) for o in obstacles]
        xy = plan.positions
        vel = sample_velocities(obstacles, cfg.mc_samples, scene.monte_carlo.seed)
        grid = check_times(plan.t, xy, obstacles, radii, vel).size
        work = cfg.mc_samples * len(obstacles) * grid
        vec_once = timed(collision_probability, plan.t, xy, obstacles, radii, velocities=vel)
        vec = Timing(repeat(vec_once, cfg.mc_repeats, 4 * cfg.mc_repeats, 0.2 * cfg.budget_s))
        sub = vel[: cfg.mc_loop_samples]
        grid_loop = check_times(plan.t, xy, obstacles, radii, sub).size
        work_loop = sub.shape[0] * len(obstacles) * grid_loop
        loop_once = timed(collision_probability_loop, plan.t, xy, obstacles, radii, velocities=sub)
        loop = Timing(repeat(loop_once, min(3, cfg.mc_repeats), cfg.mc_repeats, 0.5 * cfg.budget_s))
        same = collision_probability(plan.t, xy, obstacles, radii, velocities=sub) == \
            collision_probability_loop(plan.t, xy, obstacles, radii, velocities=sub)
        pc = collision_probability(plan.t, xy, obstacles, radii, velocities=vel)
        rate_vec, rate_loop = work / vec.median, work_loop / loop.median
        rows.append([n, grid, f"{pc:.3f}", cfg.mc_samples, ms(vec.median, 2), ms(vec.p95, 2), f"{rate_vec:.3g}",
                     sub.shape[0], ms(loop.median, 0), f"{rate_loop:.3g}", ratio(rate_vec, rate_loop),
                     "yes" if same else "no"])
        summary.append([f"P_c, {cfg.mc_samples} samples, N = {n}", ms(vec.median, 2), ms(vec.p95, 2), "", "",
                        f"vectorised, {rate_vec:.3g} checks/s, {ratio(rate_vec, rate_loop)} the loop", "montecarlo"])
    lines = [
        "P_c of the cold plan of section 1 (`risk.collision_probability`, vectorised numpy) against the plain "
        "Python reference (`risk.collision_probability_loop`) on the same drawn velocities. Throughput is "
        "samples x obstacles x check times per second, counted on the whole grid (both stop checking a sample "
        "at its first collision, so the work actually done is at most that). Times in ms.",
        "",
        *table(["N", "check times", "P_c", "samples", "vectorised median", "p95", "checks per s", "loop samples",
                "loop median", "loop checks per s", "speed-up", "same P_c"], rows),
    ]
    return SectionOutput(lines, summary)


# ----------------------------------------------------------------------------- ROS node
def node_unavailable() -> str | None:
    """Why the node benchmark cannot run here, or None."""
    if importlib.util.find_spec("rcs_planner.ros.node") is None:
        return "rcs_planner.ros.node does not exist yet"
    try:
        import rclpy  # noqa: F401
        from nav_msgs.msg import Odometry as _Odometry  # noqa: F401
    except ImportError as exc:
        return f"the ROS client library or message packages are missing ({exc})"
    return None


def node_parameters() -> dict[str, tuple[Any, float | None]]:
    """The node's parameters: name -> (default, upper end of a floating-point range or None)."""
    try:
        from rcs_planner.ros import node as node_module
    except ImportError:
        return {}
    out = {}
    for name, value, descriptor in getattr(node_module, "PARAMETERS", ()):
        upper = float(descriptor.floating_point_range[0].to_value) if descriptor.floating_point_range else None
        out[name] = (value, upper)
    return out


@contextlib.contextmanager
def ros_environment(domain_id: int, folder: Path) -> Iterator[dict[str, str]]:
    """This process's ROS environment set to a private domain on localhost (restored afterwards);
    yields the environment for subprocesses."""
    keys = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_HOME", "ROS_LOG_DIR", "ROS_LOCALHOST_ONLY",
            "ROS_STATIC_PEERS")
    saved = {k: os.environ.get(k) for k in keys}
    try:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ.setdefault("ROS_HOME", str(folder / "ros_home"))
        os.environ.setdefault("ROS_LOG_DIR", str(folder / "log"))
        os.environ.pop("ROS_LOCALHOST_ONLY", None)
        os.environ.pop("ROS_STATIC_PEERS", None)
        env = dict(os.environ)
        env["ROS_HOME"] = str(folder / "node_home")
        env["ROS_LOG_DIR"] = str(folder / "node_log")
        env["PYTHONUNBUFFERED"] = "1"
        yield env
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@dataclass
class NodeRun:
    """Latency rounds of one node process."""

    n: int
    #: ``odometry`` (one message per track) or ``cloud`` (one PointCloud2 with all obstacles)
    source: str
    #: publishing the changed set to receiving the next plan
    latency: Timing
    #: publishing the changed set to receiving the last plan it causes (the one with the whole set)
    complete: Timing
    first_plan_s: float
    #: the next plan's stamp minus the publish time (delivery and settle time)
    wait: Timing
    #: the planning time the node reported for the next plan
    planning: Timing
    #: the rest of the next plan's latency
    rest: Timing
    plans_per_round: list[int]
    lost_rounds: int
    vm_hwm_kib: int | None
    vm_rss_kib: int | None
    error: str = ""


class _Harness:
    """The benchmark's side of the DDS link: publishes obstacles and goals, receives plans and diagnostics."""

    def __init__(self, context: Any, name: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from nav_msgs.msg import Path as PathMsg
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import PointCloud2

        self.node = Node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        #: (arrival, system clock; header stamp) of each plan received
        self.plans: list[tuple[float, float]] = []
        #: plan stamp (microseconds) -> the planning time the node reported, ms
        self.solve_ms: dict[int, float] = {}
        #: plan stamp (microseconds) -> the obstacles the node reported for it
        self.plan_obstacles: dict[int, int] = {}
        #: (arrival, system clock; key-value pairs) of every diagnostic status received
        self.statuses: list[tuple[float, dict[str, str]]] = []
        self.obstacle_pub = self.node.create_publisher(Odometry, "obstacles", reliable)
        self.cloud_pub = self.node.create_publisher(PointCloud2, "obstacles_cloud", reliable)
        self.goal_pub = self.node.create_publisher(PoseStamped, "goal_pose", reliable)
        self.node.create_subscription(PathMsg, "plan", self._on_plan, latched)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, reliable)

    def _on_plan(self, msg: Any) -> None:
        now = time.time()
        self.plans.append((now, msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec))

    def _on_diagnostics(self, msg: Any) -> None:
        now = time.time()
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            self.statuses.append((now, values))
            try:
                start = float(values.get("plan_start_s", "nan"))
                solve = float(values.get("solve_time_ms", "nan"))
            except ValueError:
                continue
            if math.isfinite(start) and math.isfinite(solve):
                self.solve_ms[round(start * 1e6)] = solve
                with contextlib.suppress(ValueError):
                    self.plan_obstacles[round(start * 1e6)] = int(values.get("obstacles", "-1"))

    def diagnostics_gap(self, since: float) -> float:
        """The longest time without a /diagnostics message after ``since`` (system clock), s."""
        times = [since] + [t for t, _v in self.statuses if t >= since] + [time.time()]
        return float(max(np.diff(times))) if len(times) > 1 else math.nan

    def status(self) -> str:
        """The ``status`` value of the last diagnostic received."""
        return self.statuses[-1][1].get("status", "") if self.statuses else ""

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        end = time.perf_counter() + seconds
        while (left := end - time.perf_counter()) > 0:
            self.executor.spin_once(timeout_sec=min(left, 0.005))

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Process callbacks until ``condition()`` or ``timeout`` seconds; whether it held."""
        end = time.perf_counter() + timeout
        while not condition():
            if time.perf_counter() > end:
                return False
            self.executor.spin_once(timeout_sec=0.002)
        return True

    def foreign_nodes(self) -> list[str]:
        """Names of the other nodes on this domain."""
        return [name for name, _ns in self.node.get_node_names_and_namespaces() if name != self.node.get_name()]

    def publish_obstacles(self, obstacles: list[Obstacle], source: str = "odometry") -> float:
        """Publish the obstacles stamped now, one Odometry per track or one cloud; the system time before
        the first publish."""
        from msg_adapters import odometry_from_obstacle, pointcloud_from_obstacles

        start = time.time()
        if source == "cloud":
            self.cloud_pub.publish(pointcloud_from_obstacles(obstacles, start, "map"))
            return start
        msgs = [odometry_from_obstacle(o, start, "map") for o in obstacles]
        for m in msgs:
            self.obstacle_pub.publish(m)
        return start

    def publish_goal(self, goal: tuple[float, float]) -> None:
        """Publish a goal pose in the map frame."""
        from geometry_msgs.msg import PoseStamped

        msg = PoseStamped()
        msg.header.frame_id = "map"
        msg.pose.position.x, msg.pose.position.y = float(goal[0]), float(goal[1])
        msg.pose.orientation.w = 1.0
        self.goal_pub.publish(msg)

    def close(self) -> None:
        """Destroy the node."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def _proc_status(pid: int) -> dict[str, int]:
    out = {}
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return out
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key in ("VmHWM", "VmRSS") and value.strip().endswith("kB"):
            out[key] = int(value.split()[0])
    return out


def _choose_domain(context_factory: Callable[[int], Any], candidates: list[int]) -> tuple[int, Any]:
    """The first candidate domain with no other node on it: (id, its initialised context)."""
    last_error = None
    for domain in candidates:
        context = context_factory(domain)
        harness = _Harness(context, "rcs_bench_probe")
        harness.spin_for(0.7)
        foreign = harness.foreign_nodes()
        harness.close()
        if not foreign:
            return domain, context
        last_error = f"domain {domain} in use by {foreign[:3]}"
        context.try_shutdown()
    raise RuntimeError(f"no free ROS domain id among {candidates}: {last_error}")


@dataclass
class CycleRun:
    """Obstacle count cycling against one node process."""

    counts: list[int] = field(default_factory=list)
    #: publishing each update to receiving its plan, s (nan: no plan)
    latency: list[float] = field(default_factory=list)
    #: the obstacle count the node reported for that plan
    planned: list[int] = field(default_factory=list)
    builds_before: str = ""
    builds_after: str = ""
    error: str = ""


@dataclass
class ParameterRun:
    """Parameter gets sent while the node plans for many obstacles."""

    n: int = 0
    #: request to answer, s
    answers: list[float] = field(default_factory=list)
    #: rounds whose answer came before the plan being solved
    before_plan: int = 0
    rounds: int = 0
    #: the longest silence of /diagnostics over the run, s
    diagnostics_gap: float = math.nan
    #: planning time the node reported for the plans, s
    planning: list[float] = field(default_factory=list)
    error: str = ""


@dataclass
class ChurnRun:
    """Resident memory of one node process over many updates that churn count and uncertainty."""

    updates: int = 0
    #: (update index, VmRSS KiB) checkpoints
    rss: list[tuple[int, int]] = field(default_factory=list)
    vm_hwm_kib: int | None = None
    latency: list[float] = field(default_factory=list)
    lost: int = 0
    builds: str = ""
    error: str = ""


@dataclass
class NodeResults:
    """Everything the node section measured."""

    runs: list[NodeRun] = field(default_factory=list)
    cycle: CycleRun | None = None
    parameters: ParameterRun | None = None
    churn: ChurnRun | None = None
    info: dict[str, Any] = field(default_factory=dict)


def measure_node(cfg: BenchConfig, folder: Path) -> NodeResults:
    """Latency rounds against one node process per obstacle count and input, then the cycling, parameter
    and memory runs (see section 6)."""
    import rclpy
    from rclpy.context import Context

    params = node_parameters()
    upper = params.get("replan_rate_hz", (None, None))[1]
    rate = min(cfg.node_rate_hz, upper) if upper else cfg.node_rate_hz
    out = NodeResults(info={"rate_hz": rate, "parameters": params})
    candidates = [1 + (os.getpid() + 17 * k) % 101 for k in range(8)]

    def make_context(domain: int) -> Context:
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        return context

    with ros_environment(candidates[0], folder) as env:
        domain, context = _choose_domain(make_context, candidates)
        env["ROS_DOMAIN_ID"] = str(domain)
        out.info["domain_id"] = domain
        try:
            for source in cfg.node_sources:
                for n in cfg.node_obstacles:
                    log(f"node: N = {n}, {source}")
                    out.runs.append(_node_rounds(cfg, n, rate, context, env, folder, source))
            log(f"node: count cycling 1 -> {cfg.cycle_max} -> 1")
            out.cycle = _cycle_run(cfg, rate, context, env, folder)
            log(f"node: parameter gets while planning N = {cfg.parameter_obstacles}")
            out.parameters = _parameter_run(cfg, rate, context, env, folder)
            log(f"node: memory over {cfg.churn_updates} churning updates")
            out.churn = _churn_run(cfg, rate, context, env, folder)
        finally:
            context.try_shutdown()
    return out


class _NodeProcess:
    """One ``rcs_planner.ros.node`` subprocess and the benchmark's harness node talking to it."""

    def __init__(self, cfg: BenchConfig, name: str, rate: float, context: Any, env: dict, folder: Path,
                 start: tuple[float, float], extra: tuple[str, ...] = ()) -> None:
        self.logfile = folder / f"{name}.log"
        cmd = [sys.executable, "-m", "rcs_planner.ros.node", "--ros-args", "-p", f"replan_rate_hz:={rate}",
               "-p", f"start:=[{start[0]}, {start[1]}]", "-p", "obstacle_timeout_s:=86400.0", *extra,
               "--log-level", "warn"]
        self.harness = _Harness(context, f"rcs_bench_{name}")
        with open(self.logfile, "w") as out:
            self.proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def wait_up(self, source: str, timeout: float = 120.0) -> str:
        """Wait until the node's topics are matched, it reports ``ready`` and its compiled functions are
        built (steady state); an error text or ''."""
        h, proc = self.harness, self.proc
        pub = h.cloud_pub if source == "cloud" else h.obstacle_pub

        def codegen() -> str:
            return h.statuses[-1][1].get("codegen", "") if h.statuses else ""

        up = h.spin_until(lambda: proc.poll() is not None or (
            pub.get_subscription_count() > 0 and h.goal_pub.get_subscription_count() > 0
            and h.node.count_publishers("plan") > 0 and h.status() not in ("", "building")
            and codegen() != "building"), timeout)
        if not up or proc.poll() is not None:
            return "the node did not come up: " + _tail(self.logfile)
        return ""

    def first_plan(self, obstacles: list[Obstacle], goal: tuple[float, float], source: str,
                   timeout: float = 300.0) -> tuple[float, str]:
        """Publish obstacles and the goal and wait for the first plan: (seconds, error text or '')."""
        h = self.harness
        t0 = h.publish_obstacles(obstacles, source)
        h.spin_for(0.05)
        h.publish_goal(goal)
        if not h.spin_until(lambda: len(h.plans) > 0 or self.proc.poll() is not None, timeout) or not h.plans:
            return math.nan, "no first plan: " + _tail(self.logfile)
        return h.plans[0][0] - t0, ""

    def await_quiet(self, t_pub: float, rate: float) -> None:
        """Spin until no plan came for a while (a set planned in parts plans again after the rest)."""
        h = self.harness
        quiet = 0.05 + 2.0 / rate + 1.5 * (h.plans[-1][0] - t_pub)
        while True:
            seen = len(h.plans)
            h.spin_for(quiet)
            if len(h.plans) == seen:
                return

    def builds(self) -> str:
        """The node's reported problem builds (from /diagnostics), or '' when it does not report them."""
        for _t, values in reversed(self.harness.statuses):
            if "builds" in values:
                return values["builds"]
        return ""

    def close(self) -> None:
        """Stop the node process and destroy the harness node."""
        self.harness.close()
        stop_processes([self.proc], timeout=10.0)


def _jittered(obstacles: list[Obstacle], rng: np.random.Generator, noise: float) -> list[Obstacle]:
    return [replace(o, position=(o.position[0] + 0.02 * float(rng.standard_normal()),
                                 o.position[1] + 0.02 * float(rng.standard_normal())),
                    velocity=(o.velocity[0] + noise * float(rng.standard_normal()),
                              o.velocity[1] + noise * float(rng.standard_normal())))
            for o in obstacles]


def _node_rounds(cfg: BenchConfig, n: int, rate: float, context: Any, env: dict, folder: Path,
                 source: str) -> NodeRun:
    scene = multi_scene(n)
    rng = np.random.default_rng(cfg.seed + 100 + n)
    node = _NodeProcess(cfg, f"node_n{n}_{source}", rate, context, env, folder, scene.agent.start)
    harness = node.harness
    empty = NodeRun(n, source, Timing([]), Timing([]), math.nan, Timing([]), Timing([]), Timing([]), [], 0, None,
                    None)
    try:
        error = node.wait_up(source)
        if error:
            return replace(empty, error=error)
        first, error = node.first_plan(_jittered(list(scene.obstacles), rng, cfg.velocity_noise), scene.agent.goal,
                                       source)
        if error:
            return replace(empty, error=error)
        harness.spin_for(0.2)
        latencies, complete, waits, planning, rest, counts = [], [], [], [], [], []
        lost = 0
        for k in range(cfg.node_warmup + cfg.node_rounds):
            harness.plans.clear()
            t_pub = harness.publish_obstacles(_jittered(list(scene.obstacles), rng, cfg.velocity_noise), source)
            if not harness.spin_until(lambda: len(harness.plans) > 0, 30.0):
                lost += 1
                continue
            node.await_quiet(t_pub, rate)
            if k < cfg.node_warmup:
                continue
            arrival, stamp = harness.plans[0]
            counts.append(len(harness.plans))
            latencies.append(arrival - t_pub)
            complete.append(harness.plans[-1][0] - t_pub)
            waits.append(stamp - t_pub)
            solve = harness.solve_ms.get(round(stamp * 1e6))
            if solve is not None:
                planning.append(solve * 1e-3)
                rest.append(arrival - stamp - solve * 1e-3)
        status = _proc_status(node.proc.pid)
        return NodeRun(n, source, Timing(latencies), Timing(complete), first, Timing(waits), Timing(planning),
                       Timing(rest), counts, lost, status.get("VmHWM"), status.get("VmRSS"))
    finally:
        node.close()


def _cycle_run(cfg: BenchConfig, rate: float, context: Any, env: dict, folder: Path) -> CycleRun:
    """One update per obstacle count, 1 -> cycle_max -> 1, as one cloud each."""
    scene = multi_scene(cfg.cycle_max)
    rng = np.random.default_rng(cfg.seed + 7)
    run = CycleRun()
    node = _NodeProcess(cfg, "node_cycle", rate, context, env, folder, scene.agent.start)
    harness = node.harness
    try:
        run.error = node.wait_up("cloud")
        if run.error:
            return run
        _first, run.error = node.first_plan(list(scene.obstacles[:1]), scene.agent.goal, "cloud")
        if run.error:
            return run
        node.await_quiet(harness.plans[0][0], rate)
        run.builds_before = node.builds()
        counts = list(range(2, cfg.cycle_max + 1)) + list(range(cfg.cycle_max - 1, 0, -1))
        for c in counts:
            harness.plans.clear()
            t_pub = harness.publish_obstacles(_jittered(list(scene.obstacles[:c]), rng, cfg.velocity_noise), "cloud")
            run.counts.append(c)
            if not harness.spin_until(lambda: len(harness.plans) > 0, 10.0):
                run.latency.append(math.nan)
                run.planned.append(-1)
                continue
            arrival, stamp = harness.plans[0]
            run.latency.append(arrival - t_pub)
            harness.spin_until(lambda stamp=stamp: round(stamp * 1e6) in harness.plan_obstacles, 2.0)
            run.planned.append(harness.plan_obstacles.get(round(stamp * 1e6), -1))
            node.await_quiet(t_pub, rate)
        harness.spin_for(0.1)
        run.builds_after = node.builds()
        return run
    finally:
        node.close()


def _parameter_run(cfg: BenchConfig, rate: float, context: Any, env: dict, folder: Path) -> ParameterRun:
    """Parameter gets sent while the node solves cold plans for ``parameter_obstacles`` obstacles (each round
    moves the goal, which makes the next plan a cold multi-start)."""
    from rcl_interfaces.srv import GetParameters

    scene = multi_scene(cfg.parameter_obstacles)
    run = ParameterRun(n=cfg.parameter_obstacles)
    node = _NodeProcess(cfg, "node_parameters", rate, context, env, folder, scene.agent.start)
    harness = node.harness
    client = harness.node.create_client(GetParameters, "/rcs_planner/get_parameters")
    try:
        run.error = node.wait_up("cloud")
        if run.error:
            return run
        if not harness.spin_until(client.service_is_ready, 30.0):
            run.error = "the parameter service did not come up"
            return run
        _first, run.error = node.first_plan(list(scene.obstacles), scene.agent.goal, "cloud")
        if run.error:
            return run
        node.await_quiet(harness.plans[0][0], rate)
        since = time.time()
        goal_x, goal_y = scene.agent.goal
        for k in range(cfg.parameter_rounds):
            harness.plans.clear()
            mark = len(harness.statuses)
            harness.publish_goal((goal_x, goal_y + (0.5 if k % 2 == 0 else 0.0)))
            planning = harness.spin_until(lambda mark=mark: any(
                v.get("status") == "planning" for _t, v in harness.statuses[mark:]) or harness.plans, 10.0)
            if not planning or harness.plans:
                continue  # the plan came before the planning status was seen: no measurement
            c = time.perf_counter()
            future = client.call_async(GetParameters.Request(names=["max_speed", "max_obstacles"]))
            if not harness.spin_until(future.done, 10.0):
                run.answers.append(math.nan)
                continue
            run.answers.append(time.perf_counter() - c)
            run.rounds += 1
            run.before_plan += not harness.plans
            if harness.spin_until(lambda: len(harness.plans) > 0, 30.0):
                stamp = harness.plans[0][1]
                harness.spin_until(lambda stamp=stamp: round(stamp * 1e6) in harness.solve_ms, 2.0)
                if round(stamp * 1e6) in harness.solve_ms:
                    run.planning.append(harness.solve_ms[round(stamp * 1e6)] * 1e-3)
                node.await_quiet(harness.plans[0][0], rate)
        run.diagnostics_gap = harness.diagnostics_gap(since)
        return run
    finally:
        harness.node.destroy_client(client)
        node.close()


def _churn_run(cfg: BenchConfig, rate: float, context: Any, env: dict, folder: Path) -> ChurnRun:
    """``churn_updates`` clouds, each with a random count (1 to 20) and random certain velocity components."""
    scene = multi_scene(20)
    rng = np.random.default_rng(cfg.seed + 11)
    run = ChurnRun()
    node = _NodeProcess(cfg, "node_churn", rate, context, env, folder, scene.agent.start)
    harness = node.harness
    try:
        run.error = node.wait_up("cloud")
        if run.error:
            return run
        _first, run.error = node.first_plan(list(scene.obstacles), scene.agent.goal, "cloud")
        if run.error:
            return run
        checkpoint = max(1, cfg.churn_updates // 10)
        for k in range(cfg.churn_updates):
            count = int(rng.integers(1, 21))
            chosen = [scene.obstacles[i] for i in sorted(rng.choice(20, count, replace=False))]
            # each component certain (0) or not (0.1); both 0 reads as "no covariance given" (the default)
            obstacles = [replace(o, velocity_variance=tuple(0.1 * float(rng.integers(0, 2)) for _ in range(2)))
                         for o in _jittered(chosen, rng, cfg.velocity_noise)]
            harness.plans.clear()
            t_pub = harness.publish_obstacles(obstacles, "cloud")
            if harness.spin_until(lambda: len(harness.plans) > 0, 10.0):
                run.latency.append(harness.plans[0][0] - t_pub)
            else:
                run.lost += 1
            run.updates += 1
            if (k + 1) % checkpoint == 0:
                rss = _proc_status(node.proc.pid).get("VmRSS")
                if rss is not None:
                    run.rss.append((k + 1, rss))
        harness.spin_for(0.1)
        run.vm_hwm_kib = _proc_status(node.proc.pid).get("VmHWM")
        run.builds = node.builds()
        return run
    finally:
        node.close()


def _tail(path: Path, lines: int = 3) -> str:
    try:
        text = path.read_text().strip().splitlines()
    except OSError:
        return "no log"
    return " / ".join(text[-lines:]) if text else "no output"


def section_node(bench: Bench) -> SectionOutput:
    """Section 6: node latency, count cycling, parameter answers during a solve, memory under churn."""
    cfg = bench.cfg
    reason = node_unavailable()
    res = NodeResults()
    if reason is None:
        folder = Path(tempfile.mkdtemp(prefix="rcs_bench_"))
        try:
            res = measure_node(cfg, folder)
        except Exception as exc:  # report it and keep the other sections
            reason = f"{type(exc).__name__}: {exc}"
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    summary = []
    if reason is not None:
        for n in (2, 10):
            if n in cfg.node_obstacles:
                summary.append([f"node latency, N = {n}, p50", "-", "-", f"<= {LIMITS[f'node_{n}'] * 1e3:g}",
                                "not available", reason[:80], "node"])
        return SectionOutput([f"Not available: {reason}."], summary)
    rate = res.info["rate_hz"]
    params = res.info.get("parameters", {})

    def default(name: str, fallback: Any) -> Any:
        return params.get(name, (fallback, None))[0]

    rows = []
    for r in res.runs:
        where = "one Odometry per track" if r.source == "odometry" else "one PointCloud2"
        if r.error:
            rows.append([r.n, r.source, r.error] + [""] * 11)
            if r.n in (2, 10):
                summary.append([f"node latency, N = {r.n}, p50 ({r.source})", "-", "-",
                                f"<= {LIMITS[f'node_{r.n}'] * 1e3:g}", "not available", r.error[:80], "node"])
            continue
        counts = r.plans_per_round
        rows.append([r.n, r.source, ms(r.latency.median), ms(r.latency.p95), r.latency.n, ms(r.wait.median),
                     ms(r.wait.p95), ms(r.planning.median), ms(r.rest.median), ms(r.complete.median),
                     ms(r.complete.p95), f"{np.median(counts):.0f} / {max(counts)}" if counts else "-",
                     f"{r.lost_rounds}", ms(r.first_plan_s, 0)])
        if r.n in (2, 10):
            limit = LIMITS[f"node_{r.n}"]
            met = r.latency.median <= limit and r.latency.p95 <= 2.0 * r.latency.median
            summary.append(target_row(f"node latency, N = {r.n}, p50 ({r.source})", r.latency.median,
                                      r.latency.p95, limit,
                                      f"{where} to the next plan over DDS, p95 <= 2 p50 too; wait p50 "
                                      f"{ms(r.wait.median)}, planning p50 {ms(r.planning.median)}", "node", met=met))
    lines = [
        "`python -m rcs_planner.ros.node` in a subprocess per run, on a private ROS domain limited to localhost, "
        f"with `replan_rate_hz:={rate:g}` (the highest it accepts, so that the rate cap does not add to the "
        "latency), the `start` parameter, `obstacle_timeout_s` raised (no track expires between rounds) and "
        f"otherwise its defaults: {default('max_obstacles', '?')} obstacle slots built at start-up, compiled "
        f"functions (`solver.codegen`), warm-started real-time re-solves on a planning thread, up to "
        f"{default('multistart.max_starts', '?')} starts when cold, a {default('monte_carlo.samples', '?')}-sample "
        f"P_c of every plan, {default('intervals', '?')} intervals. The benchmark process (rclpy, "
        "`SingleThreadedExecutor`, own context) waits for the node's `ready` status, publishes the goal on "
        "`goal_pose`, then per round the changed obstacle set (positions jittered by 2 cm, velocities perturbed by "
        f"N(0, {cfg.velocity_noise}^2) m/s), as one `obstacles` Odometry per track (*odometry*) or as one "
        "`obstacles_cloud` PointCloud2 (*cloud*), and receives `plan` (nav_msgs/Path, reliable, transient "
        f"local); {cfg.node_warmup} warm-up rounds, then {cfg.node_rounds} rounds, each ending when no plan came "
        "for a while.",
        "",
        "*Next plan*: publishing the set to receiving the next plan. *Wait*: that plan's header stamp (the "
        "node's clock when it starts planning) minus the publish time: DDS delivery, the callback storing the "
        "data, and the settle time: a cloud snapshot plans at once, track messages wait `replan.settle_s` = "
        f"{default('replan.settle_s', '?')} s after the last one for the rest of the update. *Planning*: the "
        "solve time the node reports for it on `/diagnostics`; *rest*: the remainder (the path and trajectory "
        "messages, DDS; the P_c follows with the markers and diagnostics). *Whole set*: to the last plan the set "
        "causes (*plans per update*, median / largest). Times in ms.",
        "",
        *table(["N", "input", "next plan p50", "p95", "rounds", "wait p50", "wait p95", "planning p50",
                "rest p50", "whole set p50", "whole set p95", "plans per update", "lost", "first plan (cold)"],
               rows),
    ]

    cyc = res.cycle
    lines += ["", "### Obstacle count cycling", ""]
    if cyc is None or cyc.error:
        lines.append(f"Not available: {cyc.error if cyc else 'not run'}.")
    else:
        lat = np.array(cyc.latency, float)
        finite = lat[np.isfinite(lat)]
        worst = float(np.max(finite)) if finite.size else math.nan
        right = sum(c == p for c, p in zip(cyc.counts, cyc.planned))
        within = int(np.sum(finite <= LIMITS["cycle"]))
        lines += [
            f"One node; after a first plan with 1 obstacle, one cloud per count 2, 3, ..., {cfg.cycle_max}, "
            f"..., 2, 1 ({len(cyc.counts)} updates), each after the previous plan: every count plans in the same "
            "problem (inactive slots), nothing is built.",
            "",
            *table(["updates", "plans", "with the update's count", "p50", "p95", "largest", "within 100 ms",
                    "problem builds (before / after)"],
                   [[len(cyc.counts), int(finite.size), right, ms(float(np.median(finite)) if finite.size else
                                                                  math.nan), ms(float(np.percentile(finite, 95))
                                                                                if finite.size else math.nan),
                     ms(worst), f"{within} / {len(cyc.counts)}",
                     f"{cyc.builds_before or '-'} / {cyc.builds_after or '-'}"]]),
            "",
            "Per update (count: latency ms): " + ", ".join(f"{c}: {ms(t, 0)}" for c, t in zip(cyc.counts,
                                                                                                cyc.latency)) + ".",
        ]
        summary.append(target_row(f"count cycling 1 -> {cfg.cycle_max} -> 1, slowest plan", worst,
                                  float(np.percentile(finite, 95)) if finite.size else math.nan, LIMITS["cycle"],
                                  f"one cloud per count; {within} of {len(cyc.counts)} within 100 ms, builds "
                                  f"{cyc.builds_before or '-'} -> {cyc.builds_after or '-'}", "node",
                                  met=within == len(cyc.counts) and finite.size == len(cyc.counts)))

    par = res.parameters
    lines += ["", "### Parameter answers during a solve", ""]
    if par is None or par.error:
        lines.append(f"Not available: {par.error if par else 'not run'}.")
    else:
        ans = Timing([a for a in par.answers if math.isfinite(a)])
        plan_t = Timing(par.planning)
        lines += [
            f"One node with {par.n} obstacles (one cloud). Each round moves the goal (which makes the next plan "
            "a cold multi-start), waits for the node's `planning` status and sends `GetParameters` on "
            "`/rcs_planner/get_parameters`; *before the plan*: answers that arrived before the plan being "
            "solved; *diagnostics gap*: the longest silence of `/diagnostics` over the run (its heartbeat is "
            "1 s).",
            "",
            *table(["rounds", "answers", "before the plan", "answer p50", "answer p95", "answer largest",
                    "plan solve p50", "diagnostics gap"],
                   [[cfg.parameter_rounds, ans.n, par.before_plan, ms(ans.median), ms(ans.p95),
                     ms(max(ans.values) if ans.values else math.nan), ms(plan_t.median),
                     ms(par.diagnostics_gap, 0)]]),
        ]
        largest = max(ans.values) if ans.values else math.nan
        summary.append(target_row(f"parameter get while solving N = {par.n}, largest", largest, ans.p95,
                                  LIMITS["parameter"], f"{par.before_plan} of {ans.n} answered before the plan; "
                                  f"plan solve p50 {ms(plan_t.median)}", "node",
                                  met=math.isfinite(largest) and largest <= LIMITS["parameter"]))

    ch = res.churn
    lines += ["", "### Memory under churn", ""]
    if ch is None or ch.error:
        lines.append(f"Not available: {ch.error if ch else 'not run'}.")
    else:
        first_rss = ch.rss[0][1] / 1024 if ch.rss else math.nan
        last_rss = ch.rss[-1][1] / 1024 if ch.rss else math.nan
        peak = ch.vm_hwm_kib / 1024 if ch.vm_hwm_kib else math.nan
        growth = last_rss / first_rss - 1.0 if ch.rss else math.nan
        lat = Timing(ch.latency)
        lines += [
            f"One node, {ch.updates} clouds back to back (each after the previous plan), each with a random "
            "count of 1 to 20 of the N = 20 layout and each velocity component certain (variance 0) or not at "
            "random. Resident memory (`VmRSS`) every "
            f"{max(1, cfg.churn_updates // 10)} updates and the peak (`VmHWM`), MiB.",
            "",
            *table(["updates", "plans", "lost", "latency p50", "latency p95", "VmRSS first checkpoint",
                    "VmRSS last", "growth", "VmHWM", "problem builds"],
                   [[ch.updates, lat.n, ch.lost, ms(lat.median), ms(lat.p95), f"{first_rss:.0f}", f"{last_rss:.0f}",
                     f"{100 * growth:+.1f} %", f"{peak:.0f}", ch.builds or "-"]]),
            "",
            "Checkpoints (update: VmRSS MiB): " + ", ".join(f"{k}: {v / 1024:.0f}" for k, v in ch.rss) + ".",
        ]
        summary.append([f"node peak RSS, 20 slots, {ch.updates} churning updates [MiB]", f"{peak:.0f}", "",
                        f"<= {LIMITS['rss']:g}", "met" if peak <= LIMITS["rss"] and abs(growth) <= 0.10 else
                        "not met", f"VmHWM; VmRSS {first_rss:.0f} -> {last_rss:.0f} ({100 * growth:+.1f} %, "
                        "target within 10 %)", "node"])
    return SectionOutput(lines, summary)


# ----------------------------------------------------------------------------- hostile input
def _cloud_of(n: int, stamp: float, seed: int = 0) -> Any:
    """A PointCloud2 of ``n`` obstacles scattered over 100 m x 100 m, moving slowly."""
    from msg_adapters import pointcloud_from_obstacles

    rng = np.random.default_rng(seed)
    pos = rng.uniform(-50.0, 50.0, (n, 2))
    vel = rng.normal(0.0, 0.3, (n, 2))
    obstacles = [Obstacle((float(p[0]), float(p[1])), (float(v[0]), float(v[1])), (0.05, 0.05), id=str(i))
                 for i, (p, v) in enumerate(zip(pos, vel))]
    return pointcloud_from_obstacles(obstacles, stamp, "map")


def measure_cloud_pipeline(points: int, repeats: int) -> dict[str, Timing]:
    """In process: a cloud of ``points`` points converted to columns, the 20 most relevant selected
    against a straight reference path, and those 20 made obstacles (what the node does per cloud)."""
    from msg_adapters import obstacle_columns_from_pointcloud
    from rcs_planner.planning.obstacles import reference_path, select_relevant_index

    msg = _cloud_of(points, 100.0)
    t, xy = reference_path((0.0, 0.0), (30.0, 0.0), 1.0)
    conv, sel = [], []
    for _ in range(repeats):
        c = time.perf_counter()
        arrays, _stamp = obstacle_columns_from_pointcloud(msg, 0.05, "map")
        m = time.perf_counter()
        kept, _dropped = select_relevant_index(arrays, 1.0, 20, t, xy)
        arrays.take(kept).obstacles()
        e = time.perf_counter()
        conv.append(m - c)
        sel.append(e - m)
    return {"convert": Timing(conv), "select": Timing(sel), "total": Timing([a + b for a, b in zip(conv, sel)])}


def _hostile_cases(cfg: BenchConfig) -> list[tuple[str, Callable[[_Harness], None]]]:
    """The hostile cases of the benchmark: (name, publish the case through the harness)."""
    from sensor_msgs.msg import PointField

    from msg_adapters import odometry_from_obstacle, pointcloud_from_obstacles

    def nonfinite(h: _Harness) -> None:
        msg = odometry_from_obstacle(Obstacle((5.0, 5.0), (0.0, 0.0), (0.0, 0.1), id="nan"), time.time(), "map")
        msg.pose.pose.position.x = math.nan
        h.obstacle_pub.publish(msg)
        msg = odometry_from_obstacle(Obstacle((5.0, 5.0), (1e30, 0.0), (0.0, 0.1), id="fast"), time.time(), "map")
        h.obstacle_pub.publish(msg)

    def malformed(h: _Harness) -> None:
        from sensor_msgs.msg import PointCloud2

        msg = PointCloud2()
        msg.header.frame_id = "map"
        msg.height, msg.width, msg.point_step, msg.row_step = 1, 1000, 16, 16000
        msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                      for i, n in enumerate(("x", "y", "vx", "vy"))]
        msg.data = bytes(100)  # truncated
        h.cloud_pub.publish(msg)

    def oversized(h: _Harness) -> None:
        h.cloud_pub.publish(_cloud_of(12_000, time.time(), 1))

    def large(h: _Harness) -> None:
        h.cloud_pub.publish(_cloud_of(5_000, time.time(), 2))

    def burst(h: _Harness) -> None:
        now = time.time()
        for i in range(500):
            ob = Obstacle((float(i % 50), 60.0 + float(i // 50)), (0.0, 0.0), (0.0, 0.01), id=f"burst{i}")
            h.obstacle_pub.publish(odometry_from_obstacle(ob, now, "map"))

    def flood(h: _Harness) -> None:
        ob = Obstacle((10.0, 40.0), (0.0, 0.0), (0.0, 0.05), id="flood")
        end = time.perf_counter() + cfg.hostile_flood_s
        nxt = time.perf_counter()
        while time.perf_counter() < end:
            if time.perf_counter() >= nxt:
                h.obstacle_pub.publish(odometry_from_obstacle(ob, time.time(), "map"))
                nxt += 1e-3
            h.executor.spin_once(timeout_sec=0.0)

    def stale(h: _Harness) -> None:
        old = Obstacle((9.0, 0.5), (0.0, 0.0), (0.0, 0.05), id="old")
        h.obstacle_pub.publish(odometry_from_obstacle(old, time.time() - 3600.0, "map"))
        h.cloud_pub.publish(pointcloud_from_obstacles([old], time.time() + 3600.0, "map"))

    def goals(h: _Harness) -> None:
        h.publish_goal((3e9, 0.0))
        h.publish_goal((900.0, 0.0))

    return [("non-finite and implausible values", nonfinite), ("truncated cloud", malformed),
            ("cloud of 12 000 points (rejected whole)", oversized), ("cloud of 5 000 points (planned)", large),
            ("burst of 500 tracks", burst), (f"flood: one track at 1 kHz for {cfg.hostile_flood_s:g} s", flood),
            ("stale and future stamps", stale), ("absurd goals (3e9 m, 900 m)", goals)]


def measure_hostile(cfg: BenchConfig, folder: Path) -> tuple[list[list[Any]], str]:
    """Each hostile case against one node process: the largest /diagnostics gap from the case's start to
    one second after it, whether the node stayed alive and planned again."""
    import rclpy
    from rclpy.context import Context

    scene = multi_scene(2)
    rows: list[list[Any]] = []
    candidates = [1 + (os.getpid() + 23 * k) % 101 for k in range(8)]

    def make_context(domain: int) -> Context:
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        return context

    with ros_environment(candidates[0], folder) as env:
        domain, context = _choose_domain(make_context, candidates)
        env["ROS_DOMAIN_ID"] = str(domain)
        node = _NodeProcess(cfg, "node_hostile", 20.0, context, env, folder, scene.agent.start,
                            ("-p", "max_travel_time_s:=600.0"))
        h = node.harness
        try:
            error = node.wait_up("cloud")
            if not error:
                _t, error = node.first_plan(list(scene.obstacles), scene.agent.goal, "cloud")
            if error:
                return [], error
            for name, case in _hostile_cases(cfg):
                log(f"hostile: {name}")
                since = time.time()
                case(h)
                h.spin_for(1.0)
                gap = h.diagnostics_gap(since)
                before = len(h.plans)
                t_pub = h.publish_obstacles(list(scene.obstacles), "cloud")
                planned = h.spin_until(lambda before=before: len(h.plans) > before, 30.0)
                rows.append([name, ms(gap, 0), "yes" if node.proc.poll() is None else "no",
                             ms(h.plans[-1][0] - t_pub, 0) if planned else "no plan"])
                h.publish_goal(scene.agent.goal)
        finally:
            node.close()
            context.try_shutdown()
    return rows, ""


def section_hostile(bench: Bench) -> SectionOutput:
    """Section 7: the cloud pipeline at 5 000 points, and the largest /diagnostics gap per hostile case."""
    cfg = bench.cfg
    log(f"hostile: cloud pipeline, {cfg.hostile_points} points")
    pipe = measure_cloud_pipeline(cfg.hostile_points, cfg.hostile_repeats)
    summary = [target_row(f"cloud of {cfg.hostile_points} points converted and selected", pipe["total"].median,
                          pipe["total"].p95, LIMITS["cloud"], "in process: PointCloud2 to columns, 20 most relevant "
                          "kept, made obstacles", "hostile")]
    lines = [
        f"In process: a PointCloud2 of {cfg.hostile_points} points (x, y, vx, vy, variances, radius, id) converted "
        "to columns (`msg_adapters.obstacle_columns_from_pointcloud`), the 20 most relevant to a straight "
        "reference path selected (`tracks.select_relevant_index`, closest approach in closed form, every "
        f"obstacle and segment at once) and made obstacles; {pipe['total'].n} runs, ms.",
        "",
        *table(["step", "median", "p95"], [[k, ms(v.median, 2), ms(v.p95, 2)] for k, v in pipe.items()]),
    ]
    reason = node_unavailable()
    rows: list[list[Any]] = []
    if reason is None:
        folder = Path(tempfile.mkdtemp(prefix="rcs_bench_hostile_"))
        try:
            rows, reason = measure_hostile(cfg, folder)
            reason = reason or None
        except Exception as exc:  # report it and keep the other sections
            reason = f"{type(exc).__name__}: {exc}"
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    lines += ["", "### The largest /diagnostics gap per hostile case", ""]
    if reason is not None:
        lines.append(f"Not available: {reason}.")
        return SectionOutput(lines, summary)
    lines += [
        "One node process (its defaults, `max_travel_time_s:=600`, a 2-obstacle cloud and a goal), then each "
        "case in turn: the longest silence of `/diagnostics` (published at least every 0.25 s) from the case's "
        "start to one second after it (the rule: at most 500 ms), whether the process is alive, and the "
        "latency of the plan for the next valid cloud.",
        "",
        *table(["case", "largest diagnostics gap", "alive", "next valid cloud to plan"], rows),
    ]
    gaps = [float(r[1].replace(",", "")) for r in rows if r[1] != "-"]
    worst = max(gaps) * 1e-3 if gaps else math.nan
    summary.append(target_row("largest /diagnostics gap over the hostile cases", worst, worst, LIMITS["gap"],
                              f"{len(rows)} cases, node alive after {sum(r[2] == 'yes' for r in rows)}", "hostile"))
    return SectionOutput(lines, summary)


# ----------------------------------------------------------------------------- command line
def _rcs_plan_command() -> list[str]:
    script = Path(sys.executable).parent / "rcs-plan"
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "rcs_planner.tools.cli"]


def _run_cli(path: Path, out: Path, extra: list[str]) -> tuple[float, float | None, str, float | None]:
    """(process wall time, reported solve_time_s or None, status text, reported build_time_s or None) of one
    rcs-plan run."""
    clock = time.perf_counter()
    proc = subprocess.run(_rcs_plan_command() + ["--scenario", str(path), "--json", str(out), *extra],
                          capture_output=True, text=True, timeout=1800, stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - clock
    if proc.returncode not in (0, 1) or not out.exists():
        return wall, None, f"exit {proc.returncode}: {proc.stderr.strip()[-120:]}", None
    data = json.loads(out.read_text())
    out.unlink()
    build = data.get("build_time_s")
    return wall, float(data["solve_time_s"]), str(data["status"]), None if build is None else float(build)


def section_cli(bench: Bench) -> SectionOutput:
    """Section 6: the cold ``rcs-plan`` command as a subprocess."""
    cfg = bench.cfg
    variants = [("defaults", [])]
    if "sqp_compiled" in bench.variants:
        variants.append(("--codegen", ["--codegen"]))
    variants.append(("--solver ipopt", ["--solver", "ipopt"]))
    rows, summary = [], []
    with tempfile.TemporaryDirectory(prefix="rcs_bench_cli_") as tmp:
        for n in cfg.cli_obstacles:
            path = scenario_dir() / f"multi_n{n}.yaml"
            if not path.exists():
                path = Path(tmp) / f"multi_n{n}.yaml"
                path.write_text(yaml.safe_dump(scene_to_dict(multi_scene(n)), sort_keys=False))
            for label, extra in variants:
                if "ipopt" in extra and n not in cfg.ipopt_obstacles:
                    continue
                log(f"cli: N = {n}, {label}")
                first = ""
                if "--codegen" in extra:  # the first run compiles the functions into the cache
                    wall, _solve, status, _build = _run_cli(path, Path(tmp) / "first.json", extra)
                    first = f"first run {ms(wall, 0)} ms (compiles unless the cache holds the library)"
                walls, solves, builds, status = [], [], [], ""
                for _ in range(cfg.cli_repeats):
                    wall, solve, status, build = _run_cli(path, Path(tmp) / "plan.json", extra)
                    walls.append(wall)
                    if solve is None:
                        break
                    solves.append(solve)
                    if build is not None:
                        builds.append(build)
                wall_t, solve_t, build_t = Timing(walls), Timing(solves), Timing(builds)
                rows.append([n, label, status, len(walls), ms(wall_t.median, 0), ms(wall_t.p95, 0),
                             ms(solve_t.median, 0), ms(solve_t.p95, 0), ms(build_t.median, 0), first])
                if n == 2:
                    summary.append(target_row(f"rcs-plan solve_time_s, N = {n} ({label})", solve_t.median,
                                              solve_t.p95, LIMITS["cli_2"], "fresh process, reported by the "
                                              "command; includes the build", "cli"))
                    summary.append([f"rcs-plan process wall time, N = {n} ({label})", ms(wall_t.median),
                                    ms(wall_t.p95), "", "", "subprocess: interpreter, imports, plan, P_c, JSON",
                                    "cli"])
    lines = [
        f"`rcs-plan --scenario multi_n<N>.yaml --json OUT` ({cfg.cli_repeats} runs each, its defaults: "
        f"{bench.cli['intervals']} intervals, up to {bench.cli['max_starts']} starts, the SQP solver with "
        "interpreted functions, the starts in turn): the process wall time (interpreter start, imports, build, "
        "cold multi-start plan, 1000-sample P_c, JSON) and the planning time the command reports (`solve_time_s`: "
        "building the problem in this fresh process, and the cold multi-start plan; `build_time_s` of it is the "
        "build). With `--codegen` the compiled functions come from the on-disk cache filled by a first run (its "
        "compile is not counted): the solver kept across processes. `--solver ipopt` is Ipopt on the full NLP "
        "with its starts in 2 forked processes. Times in ms.",
        "",
        *table(["N", "options", "status", "runs", "wall median", "wall p95", "solve_time_s median",
                "solve_time_s p95", "of which build_time_s, median", "note"], rows),
    ]
    return SectionOutput(lines, summary)


# ----------------------------------------------------------------------------- profile
def _profile_table(prof: cProfile.Profile, top: int) -> tuple[list[list[Any]], str]:
    stats = pstats.Stats(prof)
    entries = []
    for (filename, line, func), (_cc, nc, tt, ct, _callers) in stats.stats.items():
        parts = Path(filename).parts
        if "rcs_planner" in parts:
            where = "/".join(parts[parts.index("rcs_planner"):])
        elif "site-packages" in parts:
            where = "/".join(parts[parts.index("site-packages") + 1:])
        else:
            where = Path(filename).name
        entries.append((ct, tt, nc, f"{where}:{line}({func})" if line else func))
    entries.sort(key=lambda e: -e[0])
    rows = [[f"{ct * 1e3:.1f}", f"{tt * 1e3:.1f}", nc, f"`{name}`"] for ct, tt, nc, name in entries[:top]]
    text = io.StringIO()
    text.write(f"{'cumulative ms':>14} {'own ms':>10} {'calls':>7}  function\n")
    for ct, tt, nc, name in entries[:top]:
        text.write(f"{ct * 1e3:14.1f} {tt * 1e3:10.1f} {nc:7d}  {name}\n")
    return rows, text.getvalue()


def _split_rows(split: dict | None) -> list[list[Any]]:
    if not split:
        return [["not available", "", "", ""]]
    total = split["total"]
    rows = []
    if split.get("kind") == "sqp":
        parts = (("linearize", "linearise: derivatives, condensing, convexified Hessian"),
                 ("qp", "QPs (DAQP) and their checks"), ("values", "trial points: rollout and values"),
                 ("rest", "the rest: result, sensitivities, bookkeeping"))
    else:
        parts = (("nlp_f", "nlp_f (objective)"), ("nlp_g", "nlp_g (constraints)"),
                 ("nlp_grad_f", "nlp_grad_f (gradient)"), ("nlp_jac_g", "nlp_jac_g (Jacobian)"),
                 ("nlp_hess_l", "nlp_hess_l (Hessian of the Lagrangian)"),
                 ("ipopt_rest", "Ipopt itself (linear algebra, line search) and call overhead"))
    for key, label in parts:
        value = split[key]
        rows.append([label, ms(value, 2), f"{100 * value / total:.0f} %" if total > 0 else "-",
                     split.get(f"n_{key}", "")])
    rows.append(["total (wall time of the solver call)", ms(total, 2), "100 %", split["iterations"]])
    if split.get("kind") == "sqp":
        rows.append(["inequality rows / most in one QP", f"{split['rows']} / {split['qp_rows']}", "", ""])
    return rows


def section_profile(bench: Bench, echo: bool = False) -> SectionOutput:
    """Section 8: cProfile of a cold plan and a warm re-solve, and the solvers' timing splits."""
    cfg = bench.cfg
    n = cfg.profile_obstacles
    variant = "sqp" if "sqp" in bench.variants else bench.primary
    r = bench.ours(n, variant=variant)
    if r is None:
        return SectionOutput([f"Not available: {bench.unavailable.get(variant, 'unknown')}."])
    planner = bench.planner(cfg.base_intervals, variant)
    scene = r.scene
    log(f"profile: N = {n}")
    prof_cold = cProfile.Profile()
    prof_cold.enable()
    cold = planner.plan(scene)
    prof_cold.disable()
    nxt = warm_step(scene, cold, cfg.dt, [o.velocity for o in scene.obstacles], cfg.velocity_noise,
                    np.random.default_rng(cfg.seed))
    planner.plan(nxt, warm_start=cold, shift=cfg.dt)  # one more warm-up
    prof_warm = cProfile.Profile()
    prof_warm.enable()
    warm = planner.plan(nxt, warm_start=cold, shift=cfg.dt)
    prof_warm.disable()
    rows_cold, text_cold = _profile_table(prof_cold, 15)
    rows_warm, text_warm = _profile_table(prof_warm, 12)
    splits: list[str] = []
    echoed: list[str] = []
    for v in bench.variants:
        for m in sorted(({2} & bench.measured(v)) | ({n} & set(bench.obstacles_of(v)))):
            rm = bench.ours(m, variant=v)
            if rm is None:
                continue
            for label, split in ((f"single-start solve, {rm.single_iterations} iterations", rm.split_single),
                                 ("warm re-solve", rm.split_warm)):
                title = f"N = {m}, {v}: {label}"
                splits += [f"#### {title}", "", *table(["part", "ms", "share", "calls (total: iterations)"],
                                                        _split_rows(split)), ""]
                echoed += [f"split, {title}:"] + ["  " + " | ".join(str(c) for c in row)
                                                  for row in _split_rows(split)]
    if echo:
        print(f"cProfile, cold plan, N = {n} ({cold.solve_time * 1e3:.0f} ms):\n{text_cold}")
        print(f"cProfile, warm re-solve, N = {n} ({warm.solve_time * 1e3:.1f} ms):\n{text_warm}")
        print("\n".join(echoed) + "\n")
    summary = []
    for v in ("sqp_compiled", "ipopt"):
        rm = bench.ours(n, variant=v) if n in bench.obstacles_of(v) and v in bench.variants else None
        split = rm.split_warm if rm is not None else None
        if split and split["total"] > 0:
            if split["kind"] == "sqp":
                how = (f"linearise {100 * split['linearize'] / split['total']:.0f} %, QPs "
                       f"{100 * split['qp'] / split['total']:.0f} %, {split['iterations']} iterations")
            else:
                how = (f"Hessian {100 * split['nlp_hess_l'] / split['total']:.0f} %, Ipopt itself "
                       f"{100 * split['ipopt_rest'] / split['total']:.0f} %")
            summary.append([f"warm re-solve split, N = {n} ({v})", ms(split["total"]), "", "", "", how, "profile"])
    lines = [
        f"`rcs-bench --profile` prints these. cProfile of one cold multi-start plan ({cold.solve_time * 1e3:.0f} "
        f"ms under the profiler) and one warm re-solve ({warm.solve_time * 1e3:.1f} ms) for N = {n} with the "
        f"{variant} variant; the top entries by cumulative time (ms):",
        "",
        "Cold plan:",
        "",
        *table(["cumulative", "own", "calls", "function"], rows_cold),
        "",
        "Warm re-solve:",
        "",
        *table(["cumulative", "own", "calls", "function"], rows_warm),
        "",
        "### Timing splits",
        "",
        "The SQP solver's own split (`Result.timing`) and, for Ipopt, the instance's `stats()` after the solve "
        "(`t_wall_nlp_*` and the call counts) of section 1; *Ipopt itself* is the solver call's wall time minus "
        "the function evaluations.",
        "",
        *splits,
    ]
    return SectionOutput(lines, summary)


# ----------------------------------------------------------------------------- report
def environment() -> list[str]:
    """Machine and library versions."""
    import scipy

    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return [
        f"- {cpu}, {os.cpu_count()} logical cores, {platform.system()}; the machine was shared with other work "
        "while this ran, so single figures are noisy (medians and p95 are reported; with few runs the p95 is "
        "close to the largest)",
        f"- Python {platform.python_version()}, CasADi {ca.__version__} (Ipopt with MUMPS), NumPy "
        f"{np.__version__}, SciPy {scipy.__version__}",
    ]


_BEGIN = "<!-- rcs-bench section: {} -->"
_END = "<!-- rcs-bench end: {} -->"


def read_previous(path: Path) -> tuple[dict[str, list[str]], list[list[str]]]:
    """The sections (between the markers) and summary rows of an existing BENCHMARKS.md."""
    if not path.exists():
        return {}, []
    text = path.read_text()
    sections = {}
    for key in SECTIONS:
        m = re.search(re.escape(_BEGIN.format(key)) + r"\n(.*?)\n" + re.escape(_END.format(key)), text, re.S)
        if m:
            sections[key] = m.group(1).split("\n")
    rows = []
    m = re.search(re.escape(_BEGIN.format("summary")) + r"\n(.*?)\n" + re.escape(_END.format("summary")), text, re.S)
    if m:
        for line in m.group(1).split("\n")[2:]:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) == len(SUMMARY_HEADER):
                rows.append(cells)
    return sections, rows


def render(parts: dict[str, SectionOutput], previous: tuple[dict[str, list[str]], list[list[str]]],
           command: str) -> str:
    """The markdown of BENCHMARKS.md: the sections run now, the others from ``previous``."""
    old_sections, old_rows = previous
    rows = [r for r in old_rows if r[-1] not in parts and r[-1] in SECTIONS]
    for key in SECTIONS:
        if key in parts:
            rows += parts[key].summary
    rows.sort(key=lambda r: SECTIONS.index(r[-1]))
    lines = [
        "# Benchmarks",
        "",
        "Written by `rcs-bench` (`make bench`), which prints the summary table; `rcs-bench --only SECTION` "
        "reruns some sections and keeps the others. Scenes: the reference multi-obstacle layout "
        "(`rcs_planner.tools.bench.multi_scene`, identical to `config/scenarios/multi_n{2,3,5,10}.yaml`): obstacle i "
        "of N at x = 30 i / (N + 1), 5 m off the x-axis on alternating sides, moving towards it at 0.25 m/s "
        "with speed variance 0.1; a unicycle from (0, 0) to (30, 0); `rcs` penalty, alpha = 0.33.",
        "",
        *environment(),
        "",
        "## Summary",
        "",
        _BEGIN.format("summary"),
        *table(SUMMARY_HEADER, rows),
        _END.format("summary"),
    ]
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    for key in SECTIONS:
        lines += ["", f"## {TITLES[key]}", "", _BEGIN.format(key)]
        if key in parts:
            lines += [f"*Measured {stamp} by `{command}`.*", "", *parts[key].lines]
        elif key in old_sections:
            lines += old_sections[key]
        else:
            lines += ["Not run yet."]
        lines.append(_END.format(key))
    return "\n".join(lines).rstrip() + "\n"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rcs-bench``."""
    p = argparse.ArgumentParser(prog="rcs-bench", description="Benchmark the planner and write BENCHMARKS.md.")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: fewer repeats, N in {1, 2, 5}, intervals {20, 40}, the interpreted SQP only")
    p.add_argument("--out", type=Path, default=Path("docs"), help="folder of BENCHMARKS.md (default docs)")
    p.add_argument("--only", nargs="+", choices=SECTIONS, metavar="SECTION",
                   help=f"run only these sections ({', '.join(SECTIONS)}); the others are kept from the file")
    p.add_argument("--profile", action="store_true",
                   help="cProfile a cold plan and a warm re-solve (N = 10) and print the top entries and Ipopt's "
                        "timing split (runs only the profile section unless --only names others)")
    p.add_argument("--obstacles", type=int, nargs="+", metavar="N", help="obstacle counts (replaces every N list)")
    p.add_argument("--intervals", type=int, nargs="+", metavar="K", help="interval counts of the scaling sweep")
    p.add_argument("--variants", nargs="+", choices=VARIANTS, metavar="VARIANT",
                   help="solver variants to measure (sqp, sqp_compiled, ipopt)")
    return p


@contextlib.contextmanager
def _codegen_cache(active: bool) -> Iterator[None]:
    """A temporary cache folder for compiled functions while ``active`` (unless RCS_PLANNER_CACHE is set)."""
    if not active or os.environ.get("RCS_PLANNER_CACHE"):
        yield
        return
    saved = os.environ.get("RCS_PLANNER_CACHE")
    folder = tempfile.mkdtemp(prefix="rcs_bench_codegen_")
    os.environ["RCS_PLANNER_CACHE"] = folder
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop("RCS_PLANNER_CACHE", None)
        else:
            os.environ["RCS_PLANNER_CACHE"] = saved
        shutil.rmtree(folder, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rcs-bench``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    cfg = BenchConfig.quick_config() if args.quick else BenchConfig()
    if args.obstacles:
        if any(n < 1 for n in args.obstacles):
            print("rcs-bench: error: --obstacles: counts must be >= 1", file=sys.stderr)
            return 2
        cfg = cfg.with_obstacles(tuple(sorted(set(args.obstacles))))
    if args.intervals:
        if any(k < 2 for k in args.intervals):
            print("rcs-bench: error: --intervals: counts must be >= 2", file=sys.stderr)
            return 2
        cfg = replace(cfg, intervals=tuple(sorted(set(args.intervals))))
    if args.variants:
        cfg = replace(cfg, variants=tuple(v for v in VARIANTS if v in args.variants))
    sections = list(args.only or ([] if args.profile else SECTIONS))
    if args.profile and "profile" not in sections:
        sections.append("profile")
    bench = Bench(cfg)
    runners: dict[str, Callable[[], SectionOutput]] = {
        "ours": lambda: section_ours(bench),
        "levers": lambda: section_levers(bench),
        "peers": lambda: section_peers(bench),
        "scaling": lambda: section_scaling(bench),
        "montecarlo": lambda: section_montecarlo(bench),
        "node": lambda: section_node(bench),
        "hostile": lambda: section_hostile(bench),
        "cli": lambda: section_cli(bench),
        "profile": lambda: section_profile(bench, echo=args.profile),
    }
    clock = time.perf_counter()
    parts: dict[str, SectionOutput] = {}
    with _codegen_cache(True):
        try:
            for key in SECTIONS:
                if key in sections:
                    parts[key] = runners[key]()
        finally:
            bench.close()
    rows = [r for key in SECTIONS if key in parts for r in parts[key].summary]
    widths = [max(len(str(r[i])) for r in [SUMMARY_HEADER, *rows]) for i in range(len(SUMMARY_HEADER))]
    for row in [SUMMARY_HEADER, ["-" * w for w in widths], *rows]:
        print("  ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip())
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / "BENCHMARKS.md"
    shown = [a for i, a in enumerate(argv) if a != "--out" and (i == 0 or argv[i - 1] != "--out")
             and not a.startswith("--out=")]
    command = " ".join(["rcs-bench", *shown])
    target.write_text(render(parts, read_previous(target), command))
    log(f"wrote {target} in {time.perf_counter() - clock:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
