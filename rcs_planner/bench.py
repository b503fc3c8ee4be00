"""``rcs-bench``: how fast the planner is, against peers, at scale and behind the ROS node.

    rcs-bench [--quick] [--out DIR] [--only SECTION ...] [--profile]
              [--obstacles N ...] [--intervals K ...] [--variants interpreted codegen]

Runs, in one process and after a warm-up, on the reference multi-obstacle scenes
(:func:`multi_scene`, N = 1, 2, 3, 5, 10, 20), and reports medians and 95th percentiles:

``ours``        the one-off NLP build, the cold multi-start plan, the single solve from the
                best start and the warm re-solve as the node does it, with the interpreted
                NLP functions (the default) and the compiled ones (``SolverOptions.codegen``);
``peers``       the same NLP from the same start solved by the peers of :mod:`rcs_planner.peers`
                (CasADi Opti, scipy SLSQP), with speed-ups and a check of the optimum;
``scaling``     solve time and iterations against N and against the number of intervals,
                with power-law exponents;
``montecarlo``  collision probability throughput, vectorised against the plain loop;
``node``        obstacle message to published plan latency of ``rcs_planner.node`` over DDS,
                and the node's peak memory;
``cli``         the ``rcs-plan`` command: process wall time and the planning time it reports;
``profile``     cProfile of a cold plan and a warm re-solve, and Ipopt's own timing split.

Prints one summary table (progress goes to stderr) and writes ``BENCHMARKS.md`` to ``--out``
(default ``docs``). A run of some sections (``--only``, ``--profile``) replaces those sections
of an existing ``BENCHMARKS.md`` and keeps the others. ``--quick`` is a smoke run: fewer
repeats, N in {1, 2, 5}, intervals {20, 40}, interpreted functions only. ``--profile`` runs the
profile section (alone, unless ``--only`` names others) and prints the cProfile tables.
Compiled functions (for N = 2 only: larger NLPs take gcc many minutes and gigabytes) are built
into a fresh temporary cache unless ``RCS_PLANNER_CACHE`` names one, so their compile time is the
one-off cost.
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
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field, fields, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator

import casadi as ca
import numpy as np
import yaml

from .demo import stop_processes
from .guesses import initial_guesses
from .peers import PEERS, PeerProblem, PeerResult, solve_peer
from .plan import Plan
from .planner import PlannerSettings, ScenePlanner
from .risk import check_times, collision_probability, collision_probability_loop, sample_velocities
from .scene import Agent, MonteCarloConfig, Obstacle, RiskConfig, Scene, scenario_dir, validate_scene
from .solver import Guess, Result, SolverOptions

SECTIONS = ("ours", "peers", "scaling", "montecarlo", "node", "cli", "profile")
TITLES = {
    "ours": "1. Our planner: NLP build, cold multi-start plan, warm re-solve",
    "peers": "2. Peer formulations on the same NLP",
    "scaling": "3. Scaling",
    "montecarlo": "4. Monte Carlo collision probability throughput",
    "node": "5. Node pipeline latency and memory",
    "cli": "6. rcs-plan command line",
    "profile": "7. Where the time goes",
}
#: ``interpreted``: CasADi's virtual machine evaluates the NLP functions (the default);
#: ``codegen``: the functions compiled to C (``SolverOptions.codegen``)
VARIANTS = ("interpreted", "codegen")
VARIANT_TITLES = {"interpreted": "Interpreted NLP functions (the default)",
                  "codegen": "Compiled NLP functions (`SolverOptions(codegen=True)`)"}

#: targets on the reference machine, seconds
LIMITS = {"warm_2": 0.003, "warm_10": 0.020, "cold_2": 0.100, "cold_10": 0.600, "node_2": 0.010,
          "node_10": 0.030}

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


def time_bounds(scene: Scene) -> tuple[float, float]:
    """Bounds of the final time the planner uses for ``scene`` (the peers use the same rule)."""
    return PeerProblem.from_scene(scene).time_bounds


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


def target_row(label: str, median: float, p95: float, limit: float, how: str, section: str) -> list[str]:
    """A summary row with a target in seconds."""
    verdict = "-" if not math.isfinite(median) else ("met" if median < limit else "not met")
    return [label, ms(median), ms(p95), f"< {limit * 1e3:g}", verdict, how, section]


# ----------------------------------------------------------------------------- configuration
def cli_defaults() -> dict[str, Any]:
    """The defaults of ``rcs-plan`` (intervals, max_starts, workers, whether it has --codegen)."""
    from .cli import build_parser as cli_parser

    parser = cli_parser()
    dests = {a.dest for a in parser._actions}
    return {
        "intervals": parser.get_default("intervals") or 40,
        "max_starts": parser.get_default("max_starts") or PlannerSettings().max_starts,
        "workers": parser.get_default("workers") if "workers" in dests else None,
        "codegen": "codegen" in dests,
    }


def codegen_unavailable() -> str | None:
    """Why compiled NLP functions cannot be used here, or None."""
    if "codegen" not in {f.name for f in fields(SolverOptions)}:
        return "the solver has no codegen option"
    if importlib.util.find_spec("rcs_planner.codegen") is None:
        return "rcs_planner.codegen is missing"
    from . import codegen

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
    #: processes for the starts of a cold plan, measured besides 1; None: the rcs-plan default
    workers: int | None = None
    variants: tuple[str, ...] = VARIANTS
    #: obstacle counts measured with compiled functions: gcc needs minutes and (for N = 10) more
    #: than 18 GB of memory to build larger NLPs
    codegen_obstacles: tuple[int, ...] = (2,)
    #: N of the sweep over the number of intervals
    scaling_obstacles: int = 5
    peer_obstacles: tuple[int, ...] = (1, 2, 3, 5, 10, 20)
    peers: tuple[str, ...] = tuple(PEERS)
    node_obstacles: tuple[int, ...] = (2, 5, 10)
    node_sources: tuple[str, ...] = ("odometry", "cloud")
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
    node_rate_hz: float = 50.0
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
        return cls(obstacles=(1, 2, 5), intervals=(20, 40), variants=("interpreted",), scaling_obstacles=2,
                   peer_obstacles=(1, 2), node_obstacles=(2,), node_sources=("odometry",), cli_obstacles=(2,),
                   mc_obstacles=(2,),
                   profile_obstacles=2, min_repeats=2, max_repeats=3, warm_steps=6, budget_s=3.0,
                   peer_repeats=1, node_rounds=10, node_warmup=2, cli_repeats=1, mc_loop_samples=50,
                   mc_repeats=2, quick=True)

    def with_obstacles(self, ns: tuple[int, ...]) -> BenchConfig:
        """The configuration with every list of obstacle counts replaced by ``ns``."""
        return replace(self, obstacles=ns, peer_obstacles=ns, node_obstacles=ns, cli_obstacles=ns,
                       mc_obstacles=ns, scaling_obstacles=ns[len(ns) // 2], profile_obstacles=max(ns),
                       codegen_obstacles=tuple(n for n in self.codegen_obstacles if n in ns))


@dataclass
class SectionOutput:
    """The markdown of one section and its rows of the summary table."""

    lines: list[str]
    summary: list[list[str]] = field(default_factory=list)


# ----------------------------------------------------------------------------- our planner
@dataclass
class StartRun:
    """One start of the multi-start, solved alone."""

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
    cold_workers: Timing | None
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
    scene: Scene
    split_single: dict | None = None
    split_warm: dict | None = None

    @property
    def cold_T(self) -> float:
        """t_f of the cold plan."""
        return float(self.cold_plan.travel_time)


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
    process = getattr(getattr(solver, "_compiled", None), "_process", None)
    kids = _children(process.pid) if process is not None and process.poll() is None else []
    with contextlib.suppress(Exception):  # best effort
        solver.close()
    for pid in kids:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)


class Bench:
    """One benchmark run: the configuration, shared planners and cached measurements."""

    def __init__(self, cfg: BenchConfig) -> None:
        defaults = cli_defaults()
        if cfg.max_starts is None:
            cfg = replace(cfg, max_starts=int(defaults["max_starts"]))
        if cfg.workers is None:
            cfg = replace(cfg, workers=int(defaults["workers"] or 1))
        if "workers" not in {f.name for f in fields(PlannerSettings)}:
            cfg = replace(cfg, workers=1)
        self.cfg = cfg
        self.cli = defaults
        self.unavailable: dict[str, str] = {}
        if "codegen" in cfg.variants and (reason := codegen_unavailable()):
            self.unavailable["codegen"] = reason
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

    def planner(self, intervals: int, variant: str = "interpreted") -> ScenePlanner:
        """The planner for ``intervals`` and ``variant`` (it caches one NLP per N)."""
        key = (intervals, variant)
        if key not in self._planners:
            solver = SolverOptions(codegen=True) if variant == "codegen" else SolverOptions()
            self._planners[key] = ScenePlanner(PlannerSettings(
                intervals=intervals, substeps=self.cfg.substeps, max_starts=self.cfg.max_starts,
                monte_carlo=False, solver=solver))
        return self._planners[key]

    def measured(self, variant: str = "interpreted") -> set[int]:
        """The obstacle counts measured so far on the base discretisation."""
        return {n for (n, k, v), r in self._ours.items() if k == self.cfg.base_intervals and v == variant and r}

    def ours(self, n: int, intervals: int | None = None, variant: str = "interpreted") -> OursResult | None:
        """Measurements of our planner for N = ``n`` (cached); None when the variant is unavailable
        or not measured for this N."""
        intervals = self.cfg.base_intervals if intervals is None else intervals
        key = (n, intervals, variant)
        if variant in self.unavailable or (variant == "codegen" and (
                n not in self.cfg.codegen_obstacles or intervals != self.cfg.base_intervals)):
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
        if variant == "codegen":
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
        if variant == "codegen" and solver.codegen_status != "active":
            raise Unavailable(f"compiled functions not in use: {solver.codegen_status}")

        def cold_once() -> tuple[float, Plan]:
            c = time.perf_counter()
            p = planner.plan(scene)
            return time.perf_counter() - c, p

        cold_runs = repeat(cold_once, cfg.min_repeats, cfg.max_repeats, cfg.budget_s)
        cold_plan = cold_runs[-1][1] if cold_runs[-1][1].solved else first
        cold_workers = None
        if cfg.workers > 1:
            settings = planner.settings
            planner.settings = replace(settings, workers=cfg.workers)
            try:
                cold_workers = Timing([t for t, _ in repeat(cold_once, cfg.min_repeats, cfg.max_repeats,
                                                            cfg.budget_s)])
            finally:
                planner.settings = settings

        guess_times = repeat(timed(initial_guesses, scene, intervals, cfg.max_starts), cfg.min_repeats,
                             3 * cfg.max_repeats, 0.2 * cfg.budget_s)
        guesses = initial_guesses(scene, intervals, cfg.max_starts)
        kwargs = prob.solve_kwargs(scene)
        bounds = time_bounds(scene)

        def solve(g: Guess) -> tuple[float, Result]:
            c = time.perf_counter()
            r = solver.solve(guess=g, time_bounds=bounds, **kwargs)
            return time.perf_counter() - c, r

        starts = []
        for g in guesses:
            seconds, r = solve(g)
            starts.append(StartRun(r.status.value, r.T, r.cost, r.iterations, seconds))
        solved = [i for i, s in enumerate(starts) if s.status == "solved"]
        best = min(solved, key=lambda i: starts[i].cost) if solved else 0
        single_runs = repeat(lambda: solve(guesses[best]), cfg.min_repeats, 3 * cfg.max_repeats, cfg.budget_s)
        split_single = ipopt_split(solver, False, single_runs[-1][1].solve_time)
        single_result = single_runs[-1][1]

        # warm re-solves as the node does them, starting from the cold plan
        rng = np.random.default_rng(cfg.seed + n)
        reference = [o.velocity for o in scene.obstacles]
        prev_plan, prev_scene = cold_plan, scene
        warm_times: list[float] = []
        warm_iters: list[int] = []
        fallbacks = failures = 0
        first_warm = math.nan
        split_warm = None
        clock_all = time.perf_counter()
        for step in range(cfg.warm_steps + 1):
            new_scene = warm_step(prev_scene, prev_plan, cfg.dt, reference, cfg.velocity_noise, rng)
            c = time.perf_counter()
            p = planner.plan(new_scene, warm_start=prev_plan, shift=cfg.dt)
            seconds = time.perf_counter() - c
            if step == 0:
                first_warm = seconds  # builds the warm-start Ipopt instance
            else:
                warm_times.append(seconds)
                warm_iters.append(p.iterations)
                fallbacks += p.starts > 1
                if p.starts == 1 and p.result is not None:
                    split_warm = ipopt_split(solver, True, p.result.solve_time)
            if p.solved:
                prev_plan, prev_scene = p, new_scene
            else:
                failures += 1
            if step >= cfg.min_repeats and time.perf_counter() - clock_all > cfg.budget_s:
                break
        return OursResult(
            n=n, intervals=intervals, variant=variant, build_s=build, compile_s=compile_s, first_cold_s=first_cold,
            cold=Timing([t for t, _ in cold_runs]), cold_workers=cold_workers, cold_plan=cold_plan,
            guesses=Timing(guess_times), starts=starts, best_index=best, best_guess=guesses[best],
            single=Timing([t for t, _ in single_runs]), single_iterations=int(single_result.iterations),
            single_T=float(single_result.T), first_warm_s=first_warm, warm=Timing(warm_times),
            warm_iterations=warm_iters, warm_fallbacks=int(fallbacks), warm_failures=int(failures), scene=scene,
            split_single=split_single, split_warm=split_warm,
        )


def _median_int(values: list[int]) -> str:
    return f"{np.median(values):.0f}" if values else "-"


def section_ours(bench: Bench) -> SectionOutput:
    """Section 1: NLP build, cold multi-start, single best start, warm re-solve per N and variant."""
    cfg = bench.cfg
    workers = cfg.workers
    out = [
        f"A `ScenePlanner` with {cfg.base_intervals} intervals, {cfg.substeps} RK4 sub-steps, up to "
        f"{cfg.max_starts} starts (the `rcs-plan` defaults), Monte Carlo check off (section 4). Times are wall "
        "times in ms. *Build*: the one-off construction of the NLP and its Ipopt instance; *compile*: waiting "
        "for the compiled functions after that (background C build); *first cold*: the first plan after "
        "them; *cold*: repeated cold multi-start plans with everything built, starts one after the other"
        + (f"; *cold, {workers} workers*: the same with the starts in {workers} forked processes (the `rcs-plan` "
           "default; the node cannot fork)" if workers > 1 else "") + ".",
        "",
        "*Single start*: one Ipopt solve from the best start of the multi-start (the one the cold plan's result "
        "comes from), as `RcsSolver.solve`. *Warm*: `planner.plan(new_scene, warm_start=prev, "
        f"shift={cfg.dt})` on a sequence of scenes {cfg.dt} s apart (obstacles moved along their velocity, "
        f"velocity perturbed by N(0, {cfg.velocity_noise}^2) m/s per component, start = the previous plan at "
        f"{cfg.dt} s), each from the previous plan; *first warm* builds the warm-start Ipopt instance. "
        "*Fallbacks / failures*: warm solves that fell back to a cold multi-start / did not solve.",
    ]
    summary: list[list[str]] = []
    for variant in cfg.variants:
        out += ["", f"### {VARIANT_TITLES[variant]}", ""]
        if variant in bench.unavailable:
            out.append(f"Not available: {bench.unavailable[variant]}.")
            continue
        rows, rows_w = [], []
        ns = cfg.obstacles if variant == "interpreted" else [n for n in cfg.obstacles if n in cfg.codegen_obstacles]
        if variant == "codegen":
            out += [f"Measured for N in {{{', '.join(map(str, ns))}}} only: building the C code of larger NLPs "
                    "takes gcc many minutes and, for N = 10, more than 18 GB of memory. *Compile*: waiting for the "
                    "background build into an empty cache, the one-off cost (near 0 when `RCS_PLANNER_CACHE` "
                    "already holds the library).", ""]
        for n in ns:
            r = bench.ours(n, variant=variant)
            if r is None:
                out.append(f"Not available: {bench.unavailable.get(variant, 'not measured')}.")
                break
            it = sorted(s.iterations for s in r.starts)
            row = [n, ms(r.build_s, 0)]
            if variant == "codegen":
                row.append(ms(r.compile_s, 0))
            row += [ms(r.first_cold_s, 0), ms(r.cold.median), ms(r.cold.p95), r.cold.n]
            if workers > 1:
                row += [ms(r.cold_workers.median) if r.cold_workers else "-",
                        ms(r.cold_workers.p95) if r.cold_workers else "-"]
            row += [f"{len(r.starts)} ({sum(s.status == 'solved' for s in r.starts)} solved)",
                    f"{sum(it)} ({it[0]}-{it[-1]})" if it else "-", ms(sum(s.seconds for s in r.starts)),
                    ms(r.guesses.median), f"{r.cold_T:.4f}"]
            rows.append(row)
            rel = abs(r.single_T - r.cold_T) / r.cold_T
            rows_w.append([n, r.best_index, ms(r.single.median), ms(r.single.p95), r.single.n, r.single_iterations,
                           f"{rel:.1e}", ms(r.first_warm_s, 0), ms(r.warm.median), ms(r.warm.p95), r.warm.n,
                           _median_int(r.warm_iterations), f"{r.warm_fallbacks} / {r.warm_failures}"])
        if rows:
            header = ["N", "build"] + (["compile"] if variant == "codegen" else []) + [
                "first cold", "cold median", "cold p95", "runs"]
            if workers > 1:
                header += [f"cold, {workers} workers, median", "p95"]
            header += ["starts", "Ipopt iterations (all starts)", "sum of starts alone", "guesses", "t_f [s]"]
            out += [*table(header, rows), "",
                    *table(["N", "best start", "single median", "single p95", "runs", "iterations",
                            "t_f rel. diff. to cold", "first warm", "warm median", "warm p95", "runs",
                            "warm iterations", "fallbacks / failures"], rows_w)]
        for n in (2, 10):
            r = bench.ours(n, variant=variant) if n in cfg.obstacles else None
            if r is None:
                continue
            summary.append(target_row(f"warm re-solve, N = {n}, median ({variant})", r.warm.median, r.warm.p95,
                                      LIMITS[f"warm_{n}"], "in process", "ours"))
            summary.append(target_row(f"cold plan with multi-start, N = {n}, median ({variant})", r.cold.median,
                                      r.cold.p95, LIMITS[f"cold_{n}"], "in process, NLP built, starts in turn",
                                      "ours"))
            if r.cold_workers is not None:
                summary.append(target_row(f"cold plan with multi-start, N = {n}, median ({variant}, {workers} "
                                          "workers)", r.cold_workers.median, r.cold_workers.p95,
                                          LIMITS[f"cold_{n}"], "in process, NLP built, forked starts", "ours"))
    return SectionOutput(out, summary)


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
        "start of our multi-start), written independently in `rcs_planner/peers.py`:",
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
    rk = [bench.ours(n_k, k) for k in ks]
    rk = [r for r in rk if r is not None]
    if rk:
        ks = [r.intervals for r in rk]
        rows_k = [[r.intervals, ms(r.single.median), r.single_iterations, ms(r.cold.median), ms(r.warm.median),
                   _median_int(r.warm_iterations), ms(r.build_s, 0), f"{r.cold_T:.4f}"] for r in rk]
        fits_k = _fits(ks, rk)
        lines += ["", f"### Against the number of intervals K (N = {n_k}, interpreted)", "",
                  *table(["K", "single start", "iterations", "cold multi-start", "warm", "warm iterations", "build",
                          "t_f [s]"], rows_k),
                  "", f"Observed over K = {ks[0]}..{ks[-1]}: {_growth(fits_k, 'K')}."]
        summary.append(["growth with intervals K (interpreted)", "", "", "", "",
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
    if importlib.util.find_spec("rcs_planner.node") is None:
        return "rcs_planner.node does not exist yet"
    try:
        import rclpy  # noqa: F401
        from nav_msgs.msg import Odometry as _Odometry  # noqa: F401
    except ImportError as exc:
        return f"the ROS client library or message packages are missing ({exc})"
    return None


def node_parameters() -> dict[str, tuple[Any, float | None]]:
    """The node's parameters: name -> (default, upper end of a floating-point range or None)."""
    try:
        from rcs_planner import node as node_module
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
        self.obstacle_pub = self.node.create_publisher(Odometry, "obstacles", reliable)
        self.cloud_pub = self.node.create_publisher(PointCloud2, "obstacles_cloud", reliable)
        self.goal_pub = self.node.create_publisher(PoseStamped, "goal_pose", reliable)
        self.node.create_subscription(PathMsg, "plan", self._on_plan, latched)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, reliable)

    def _on_plan(self, msg: Any) -> None:
        now = time.time()
        self.plans.append((now, msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec))

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            try:
                start = float(values.get("plan_start_s", "nan"))
                solve = float(values.get("solve_time_ms", "nan"))
            except ValueError:
                continue
            if math.isfinite(start) and math.isfinite(solve):
                self.solve_ms[round(start * 1e6)] = solve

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


def measure_node(cfg: BenchConfig, folder: Path) -> tuple[list[NodeRun], dict[str, Any]]:
    """Latency rounds against one node process per obstacle count (see section 5)."""
    import rclpy
    from rclpy.context import Context

    params = node_parameters()
    upper = params.get("replan_rate_hz", (None, None))[1]
    rate = min(cfg.node_rate_hz, upper) if upper else cfg.node_rate_hz
    info: dict[str, Any] = {"rate_hz": rate, "parameters": params}
    candidates = [1 + (os.getpid() + 17 * k) % 101 for k in range(8)]

    def make_context(domain: int) -> Context:
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        return context

    runs = []
    with ros_environment(candidates[0], folder) as env:
        domain, context = _choose_domain(make_context, candidates)
        env["ROS_DOMAIN_ID"] = str(domain)
        info["domain_id"] = domain
        try:
            for source in cfg.node_sources:
                for n in cfg.node_obstacles:
                    log(f"node: N = {n}, {source}")
                    runs.append(_node_rounds(cfg, n, rate, context, env, folder, source))
        finally:
            context.try_shutdown()
    return runs, info


def _node_rounds(cfg: BenchConfig, n: int, rate: float, context: Any, env: dict, folder: Path,
                 source: str) -> NodeRun:
    scene = multi_scene(n)
    rng = np.random.default_rng(cfg.seed + 100 + n)
    logfile = folder / f"node_n{n}_{source}.log"
    cmd = [sys.executable, "-m", "rcs_planner.node", "--ros-args", "-p", f"replan_rate_hz:={rate}",
           "-p", f"start:=[{scene.agent.start[0]}, {scene.agent.start[1]}]",
           "-p", f"max_obstacles:={max(10, n)}", "-p", "obstacle_timeout_s:=86400.0", "--log-level", "warn"]
    harness = _Harness(context, f"rcs_bench_n{n}_{source}")
    empty = NodeRun(n, source, Timing([]), Timing([]), math.nan, Timing([]), Timing([]), Timing([]), [], 0, None,
                    None)
    with open(logfile, "w") as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    try:
        pub = harness.cloud_pub if source == "cloud" else harness.obstacle_pub
        up = harness.spin_until(lambda: proc.poll() is not None or (
            pub.get_subscription_count() > 0 and harness.goal_pub.get_subscription_count() > 0
            and harness.node.count_publishers("plan") > 0), 60.0)
        if not up or proc.poll() is not None:
            return replace(empty, error="the node did not come up: " + _tail(logfile))

        def jittered() -> list[Obstacle]:
            return [replace(o, position=(o.position[0] + 0.02 * float(rng.standard_normal()),
                                         o.position[1] + 0.02 * float(rng.standard_normal())),
                            velocity=(o.velocity[0] + cfg.velocity_noise * float(rng.standard_normal()),
                                      o.velocity[1] + cfg.velocity_noise * float(rng.standard_normal())))
                    for o in scene.obstacles]

        t0 = harness.publish_obstacles(jittered(), source)
        harness.spin_for(0.05)
        harness.publish_goal(scene.agent.goal)
        if not harness.spin_until(lambda: len(harness.plans) > 0 or proc.poll() is not None, 300.0) \
                or not harness.plans:
            return replace(empty, error="no first plan: " + _tail(logfile))
        first = harness.plans[0][0] - t0
        harness.spin_for(0.2)
        latencies, complete, waits, planning, rest, counts = [], [], [], [], [], []
        lost = 0
        for k in range(cfg.node_warmup + cfg.node_rounds):
            harness.plans.clear()
            t_pub = harness.publish_obstacles(jittered(), source)
            if not harness.spin_until(lambda: len(harness.plans) > 0, 30.0):
                lost += 1
                continue
            # a timer tick between two messages of the set plans with part of it, and plans again
            # after the rest: wait until no plan came for a while
            quiet = 0.05 + 2.0 / rate + 1.5 * (harness.plans[-1][0] - t_pub)
            while True:
                seen = len(harness.plans)
                harness.spin_for(quiet)
                if len(harness.plans) == seen:
                    break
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
        status = _proc_status(proc.pid)
        return NodeRun(n, source, Timing(latencies), Timing(complete), first, Timing(waits), Timing(planning),
                       Timing(rest), counts, lost, status.get("VmHWM"), status.get("VmRSS"))
    finally:
        harness.close()
        stop_processes([proc], timeout=10.0)


def _tail(path: Path, lines: int = 3) -> str:
    try:
        text = path.read_text().strip().splitlines()
    except OSError:
        return "no log"
    return " / ".join(text[-lines:]) if text else "no output"


def section_node(bench: Bench) -> SectionOutput:
    """Section 5: node latency and node memory."""
    cfg = bench.cfg
    reason = node_unavailable()
    info: dict[str, Any] = {}
    if reason is None:
        folder = Path(tempfile.mkdtemp(prefix="rcs_bench_"))
        try:
            runs, info = measure_node(cfg, folder)
        except Exception as exc:  # report it and keep the other sections
            reason = f"{type(exc).__name__}: {exc}"
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    summary = []
    if reason is not None:
        for n in (2, 10):
            if n in cfg.node_obstacles:
                summary.append([f"node latency, N = {n}, p50", "-", "-", f"< {LIMITS[f'node_{n}'] * 1e3:g}",
                                "not available", reason[:80], "node"])
        return SectionOutput([f"Not available: {reason}."], summary)
    rate = info["rate_hz"]
    params = info.get("parameters", {})

    def default(name: str, fallback: Any) -> Any:
        return params.get(name, (fallback, None))[0]

    rows, rows_m = [], []
    for r in runs:
        where = "one Odometry per track" if r.source == "odometry" else "one PointCloud2"
        if r.error:
            rows.append([r.n, r.source, r.error] + [""] * 10)
            if r.n in (2, 10) and r.source == "odometry":
                summary.append([f"node latency, N = {r.n}, p50", "-", "-", f"< {LIMITS[f'node_{r.n}'] * 1e3:g}",
                                "not available", r.error[:80], "node"])
            continue
        counts = r.plans_per_round
        rows.append([r.n, r.source, ms(r.latency.median), ms(r.latency.p95), r.latency.n, ms(r.wait.median),
                     ms(r.wait.p95), ms(r.planning.median), ms(r.rest.median), ms(r.complete.median),
                     ms(r.complete.p95), f"{np.median(counts):.0f} / {max(counts)}" if counts else "-",
                     f"{r.lost_rounds}", ms(r.first_plan_s, 0)])
        if r.source == "odometry":
            rows_m.append([r.n, f"{r.vm_hwm_kib / 1024:.0f}" if r.vm_hwm_kib else "-",
                           f"{r.vm_rss_kib / 1024:.0f}" if r.vm_rss_kib else "-"])
        if r.n in (2, 10):
            summary.append(target_row(f"node latency, N = {r.n}, p50, next plan ({r.source})", r.latency.median,
                                      r.latency.p95, LIMITS[f"node_{r.n}"],
                                      f"{where} to the next plan over DDS; wait p50 {ms(r.wait.median)}, "
                                      f"planning p50 {ms(r.planning.median)}", "node"))
            if r.source == "odometry":
                summary.append(target_row(f"node latency, N = {r.n}, p50, plan with the whole set ({r.source})",
                                          r.complete.median, r.complete.p95, LIMITS[f"node_{r.n}"],
                                          f"{where} to the last plan it causes; median "
                                          f"{np.median(counts):.0f} plans per update" if counts else where,
                                          "node"))
        if r.n == 10 and r.vm_hwm_kib and r.source == "odometry":
            summary.append(["node peak RSS, N = 10 [MiB]", f"{r.vm_hwm_kib / 1024:.0f}", "", "", "", "VmHWM",
                            "node"])
    period = 1.0 / rate
    lines = [
        "`python -m rcs_planner.node` in a subprocess (one per N) on a private ROS domain limited to localhost, "
        f"with `replan_rate_hz:={rate:g}` (the highest the node accepts), the `start` parameter, "
        "`obstacle_timeout_s` raised (no track expires between rounds) and otherwise its defaults (warm-started "
        f"re-solves, up to {default('multistart.max_starts', '?')} starts when cold, "
        f"{default('monte_carlo.samples', '?')}-sample P_c of every plan, {default('intervals', '?')} intervals). "
        "The benchmark process (rclpy, `SingleThreadedExecutor`, own context) publishes the goal on `goal_pose`, "
        "then per round the changed obstacle set (positions jittered by 2 cm, velocities perturbed by "
        f"N(0, {cfg.velocity_noise}^2) m/s), as one `obstacles` Odometry per track (*odometry*) or, in another "
        "node process, as one `obstacles_cloud` PointCloud2 (*cloud*), and receives `plan` (nav_msgs/Path, "
        f"reliable, transient local); {cfg.node_warmup} warm-up rounds, then {cfg.node_rounds} rounds, each "
        "ending when no plan came for a while.",
        "",
        "*Next plan*: publishing the set to receiving the next plan. *Wait*: that plan's header stamp (the "
        "node's clock when it starts planning) minus the publish time: DDS delivery, the node taking the "
        "messages, and the settle time: a cloud snapshot plans with the next executor turn, track messages "
        f"wait `replan.settle_s` = {default('replan.settle_s', '?')} s after the last one for the rest of the "
        f"update (the rate limit, one plan per {period * 1e3:.0f} ms at {rate:g} Hz, does not bind here: a round "
        "starts after the previous plan). *Planning*: the solve time the node reports for it on `/diagnostics`; "
        "*rest*: the remainder (building and publishing the path and trajectory, DDS; the P_c follows with the "
        "markers and diagnostics). *Whole set*: to the last plan the set causes, in case the node planned with "
        "part of an update and again after the rest (*plans per update*, median / largest). Times in ms.",
        "",
        *table(["N", "input", "next plan p50", "p95", "rounds", "wait p50", "wait p95", "planning p50",
                "rest p50", "whole set p50", "whole set p95", "plans per update", "lost", "first plan (cold)"],
               rows),
        "",
        "### Memory",
        "",
        "Peak resident memory (`VmHWM` of `/proc/<pid>/status`) of each node process at the end of its rounds, "
        "and its resident memory then, in MiB; each process planned with one N only.",
        "",
        *table(["N", "VmHWM [MiB]", "VmRSS [MiB]"], rows_m),
    ]
    return SectionOutput(lines, summary)


# ----------------------------------------------------------------------------- command line
def _rcs_plan_command() -> list[str]:
    script = Path(sys.executable).parent / "rcs-plan"
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "rcs_planner.cli"]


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
    if bench.cli.get("codegen") and "codegen" in bench.variants:
        variants.append(("--codegen", ["--codegen"]))
    rows, summary = [], []
    with tempfile.TemporaryDirectory(prefix="rcs_bench_cli_") as tmp:
        for n in cfg.cli_obstacles:
            path = scenario_dir() / f"multi_n{n}.yaml"
            if not path.exists():
                path = Path(tmp) / f"multi_n{n}.yaml"
                path.write_text(yaml.safe_dump(scene_to_dict(multi_scene(n)), sort_keys=False))
            for label, extra in variants:
                if extra and n not in cfg.codegen_obstacles:
                    continue
                log(f"cli: N = {n}, {label}")
                first = ""
                if extra:  # the first run compiles the functions into the cache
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
                if n in (2, 10):
                    limit = LIMITS[f"cold_{n}"]
                    summary.append(target_row(f"rcs-plan solve_time_s, N = {n}, median ({label})", solve_t.median,
                                              solve_t.p95, limit, "reported by the command; includes the NLP "
                                              "build", "cli"))
                    summary.append(target_row(f"rcs-plan process wall time, N = {n}, median ({label})",
                                              wall_t.median, wall_t.p95, limit, "subprocess", "cli"))
    workers = bench.cli.get("workers")
    lines = [
        f"`rcs-plan --scenario multi_n<N>.yaml --json OUT` ({cfg.cli_repeats} runs each, its defaults: "
        f"{bench.cli['intervals']} intervals, up to {bench.cli['max_starts']} starts"
        + (f", {workers} worker processes" if workers else "") + "): the process wall time (interpreter start, "
        "imports, NLP build, cold multi-start plan, 1000-sample P_c, JSON) and the planning time the command "
        "reports (`solve_time_s`: building the NLP in this fresh process, and the cold multi-start plan; "
        "`build_time_s` of it is the build). With `--codegen` the compiled functions come from the cache filled "
        "by a first run (its compile is not counted). Times in ms.",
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
    for key, label in (("nlp_f", "nlp_f (objective)"), ("nlp_g", "nlp_g (constraints)"),
                       ("nlp_grad_f", "nlp_grad_f (gradient)"), ("nlp_jac_g", "nlp_jac_g (Jacobian)"),
                       ("nlp_hess_l", "nlp_hess_l (Hessian of the Lagrangian)"),
                       ("ipopt_rest", "Ipopt itself (linear algebra, line search) and call overhead")):
        value = split[key]
        rows.append([label, ms(value, 2), f"{100 * value / total:.0f} %" if total > 0 else "-",
                     split.get(f"n_{key}", "")])
    rows.append(["total (wall time of the solver call)", ms(total, 2), "100 %", split["iterations"]])
    return rows


def section_profile(bench: Bench, echo: bool = False) -> SectionOutput:
    """Section 7: cProfile of a cold plan and a warm re-solve, and Ipopt's timing split."""
    cfg = bench.cfg
    n = cfg.profile_obstacles
    r = bench.ours(n)
    if r is None:
        return SectionOutput([f"Not available: {bench.unavailable.get('interpreted', 'unknown')}."])
    planner = bench.planner(cfg.base_intervals)
    scene = r.scene
    log(f"profile: N = {n}")
    prof_cold = cProfile.Profile()
    prof_cold.enable()
    cold = planner.plan(scene)
    prof_cold.disable()
    nxt = warm_step(scene, cold, cfg.dt, [o.velocity for o in scene.obstacles], cfg.velocity_noise,
                    np.random.default_rng(cfg.seed))
    planner.plan(nxt, warm_start=cold, shift=cfg.dt)  # one more warm-up of the warm instance
    prof_warm = cProfile.Profile()
    prof_warm.enable()
    warm = planner.plan(nxt, warm_start=cold, shift=cfg.dt)
    prof_warm.disable()
    rows_cold, text_cold = _profile_table(prof_cold, 15)
    rows_warm, text_warm = _profile_table(prof_warm, 12)
    splits: list[str] = []
    echoed: list[str] = []
    for variant in bench.variants:
        for m in sorted(({2} & bench.measured(variant)) | {n}):
            rm = bench.ours(m, variant=variant)
            if rm is None:
                continue
            for label, split in ((f"single-start cold solve, {rm.single_iterations} iterations", rm.split_single),
                                 ("warm re-solve", rm.split_warm)):
                title = f"N = {m}, {variant}: {label}"
                splits += [f"#### {title}", "", *table(["part", "ms", "share", "calls (total: iterations)"],
                                                        _split_rows(split)), ""]
                echoed += [f"Ipopt split, {title}:"] + ["  " + " | ".join(str(c) for c in row)
                                                         for row in _split_rows(split)]
    if echo:
        print(f"cProfile, cold plan, N = {n} ({cold.solve_time * 1e3:.0f} ms):\n{text_cold}")
        print(f"cProfile, warm re-solve, N = {n} ({warm.solve_time * 1e3:.1f} ms):\n{text_warm}")
        print("\n".join(echoed) + "\n")
    summary = []
    split = r.split_single
    if split:
        hess = split["nlp_hess_l"] / split["total"] if split["total"] > 0 else math.nan
        rest = split["ipopt_rest"] / split["total"] if split["total"] > 0 else math.nan
        summary.append([f"Ipopt split, N = {n}, single solve (interpreted)", ms(split["total"]), "", "", "",
                        f"Hessian {100 * hess:.0f} %, Ipopt itself {100 * rest:.0f} %", "profile"])
    lines = [
        f"`rcs-bench --profile` prints these. cProfile of one cold multi-start plan ({cold.solve_time * 1e3:.0f} "
        f"ms under the profiler) and one warm re-solve ({warm.solve_time * 1e3:.1f} ms) for N = {n} with the "
        "interpreted functions; the top entries by cumulative time (ms):",
        "",
        "Cold plan:",
        "",
        *table(["cumulative", "own", "calls", "function"], rows_cold),
        "",
        "Warm re-solve:",
        "",
        *table(["cumulative", "own", "calls", "function"], rows_warm),
        "",
        "### Ipopt's timing split",
        "",
        "From the Ipopt instance's `stats()` after the solve (`t_wall_nlp_*` and the call counts) of section 1; "
        "*Ipopt itself* is the solver call's wall time minus the function evaluations.",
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
        "(`rcs_planner.bench.multi_scene`, identical to `config/scenarios/multi_n{2,3,5,10}.yaml`): obstacle i "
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
                   help="smoke run: fewer repeats, N in {1, 2, 5}, intervals {20, 40}, interpreted only")
    p.add_argument("--out", type=Path, default=Path("docs"), help="folder of BENCHMARKS.md (default docs)")
    p.add_argument("--only", nargs="+", choices=SECTIONS, metavar="SECTION",
                   help=f"run only these sections ({', '.join(SECTIONS)}); the others are kept from the file")
    p.add_argument("--profile", action="store_true",
                   help="cProfile a cold plan and a warm re-solve (N = 10) and print the top entries and Ipopt's "
                        "timing split (runs only the profile section unless --only names others)")
    p.add_argument("--obstacles", type=int, nargs="+", metavar="N", help="obstacle counts (replaces every N list)")
    p.add_argument("--intervals", type=int, nargs="+", metavar="K", help="interval counts of the scaling sweep")
    p.add_argument("--variants", nargs="+", choices=VARIANTS, metavar="VARIANT",
                   help="NLP function variants to measure (interpreted, codegen)")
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
        "peers": lambda: section_peers(bench),
        "scaling": lambda: section_scaling(bench),
        "montecarlo": lambda: section_montecarlo(bench),
        "node": lambda: section_node(bench),
        "cli": lambda: section_cli(bench),
        "profile": lambda: section_profile(bench, echo=args.profile),
    }
    clock = time.perf_counter()
    parts: dict[str, SectionOutput] = {}
    with _codegen_cache("codegen" in cfg.variants):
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
