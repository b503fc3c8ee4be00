"""Our planner measured on one scene, discretisation and variant, and the :class:`Bench` that caches it.

Every section works from one :class:`Bench`: its configuration, the planners it keeps and the
measurements of section 1 (``ours``), made once and reused.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rcs_planner.core.solver import Guess, Result
from rcs_planner.core.sqp import SqpOptions
from rcs_planner.planning.guesses import initial_guesses
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import (
    REAL_TIME_FEASIBILITY_TOL,
    REAL_TIME_TOL,
    PlannerSettings,
    ScenePlanner,
    time_bounds,
)
from rcs_planner.planning.scene import Scene
from rcs_planner.tools.bench.config import BenchConfig, cli_defaults, codegen_unavailable
from rcs_planner.tools.bench.scenes import multi_scene
from rcs_planner.tools.bench.stats import Timing, log, repeat, timed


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


def median_int(values: list[int]) -> str:
    """The median of counts as whole-number text ('-' without values)."""
    return f"{np.median(values):.0f}" if values else "-"
