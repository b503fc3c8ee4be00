"""``rcs-plan``: plan one scenario from the command line.

    rcs-plan --scenario FILE [--weight A] [--mode none|rcs|constraint_sensitivity|doc]
             [--relevance NAME] [--constraint-power L] [--obstacle-weights uniform|crossing_time]
             [--track-relevance | --no-track-relevance] [--relevance-spread K] [--track-width W]
             [--samples N] [--seed S] [--intervals K] [--max-starts M]
             [--transcription multiple_shooting|collocation] [--solver auto|sqp|ipopt]
             [--max-time S] [--workers W] [--codegen]
             [--time-budget F | --risk-budget P] [--max-solves N] [--max-search-time S]
             [--json OUT] [--plot OUT.png]

Exit status: 0 when solved, 1 when not solved (or the risk budget is unattainable), 2 for a bad
scenario or bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rcs_planner.core.relevance import RELEVANCE
from rcs_planner.core.sensitivity import PENALTY_MODES
from rcs_planner.core.solver import SolverOptions, Status
from rcs_planner.core.sqp import SqpOptions
from rcs_planner.planning.budget import (
    MAX_SOLVES,
    RISK_UNATTAINABLE,
    check_risk_budget,
    check_time_budget,
    plan_within_budget,
)
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import PlannerSettings, ScenePlanner, constraint_form_of, method_of
from rcs_planner.planning.scene import OBSTACLE_WEIGHTS, Scene, SceneError, load_scene, resolve_scenario

EXIT_SOLVED, EXIT_NOT_SOLVED, EXIT_BAD_INPUT = 0, 1, 2


def _non_negative_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value < 0.0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def _solve_bound(text: str) -> int:
    value = int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be an integer >= 2 (the nominal plan and one more), got {text}")
    return value


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rcs-plan``."""
    p = argparse.ArgumentParser(prog="rcs-plan", description="Plan a desensitized path for one scenario file.")
    p.add_argument("--scenario", required=True, help="scenario YAML file, or the name of a reference scenario")
    p.add_argument("--weight", type=_non_negative_float, help="risk weight alpha (Q = alpha I)")
    p.add_argument("--mode", choices=PENALTY_MODES, help="penalty mode")
    p.add_argument("--relevance", choices=sorted(RELEVANCE), help="relevance function")
    p.add_argument("--constraint-power", type=_positive_float, help="lambda in g = r^lambda - d^lambda")
    p.add_argument("--obstacle-weights", choices=OBSTACLE_WEIGHTS,
                   help="per-obstacle weights of the penalty: uniform (Q = alpha I) or crossing_time")
    p.add_argument("--track-relevance", action=argparse.BooleanOptionalAction, default=None,
                   help="weight each obstacle's relevance by the nearness to its track, the line its uncertain "
                        "velocity component moves it along (an RCS variant)")
    p.add_argument("--relevance-spread", type=_non_negative_float, metavar="K",
                   help="take each obstacle's relevance of g / s, s = sqrt(1 + (K sigma t)^2), sigma t the spread "
                        "of its predicted position (an RCS variant; 0: the paper's)")
    p.add_argument("--track-width", type=_positive_float, metavar="W",
                   help="the track relevance's width in safe distances r: its weight is exp(-(d / (W r))^4) at a "
                        "distance d from the track (default 2)")
    p.add_argument("--samples", type=_positive_int, help="Monte Carlo samples")
    p.add_argument("--seed", type=_non_negative_int, help="Monte Carlo seed")
    p.add_argument("--intervals", type=_positive_int, default=40, help="control intervals (default 40)")
    p.add_argument("--max-starts", type=_positive_int, default=PlannerSettings.max_starts,
                   help=f"most initial guesses (default {PlannerSettings.max_starts})")
    p.add_argument("--transcription", choices=("multiple_shooting", "collocation"), default="multiple_shooting")
    p.add_argument("--solver", choices=("auto", "sqp", "ipopt"), default="auto",
                   help="auto (default): the SQP solver for multiple shooting with the distance constraint, "
                        "Ipopt otherwise")
    p.add_argument("--max-time", type=_positive_float, help="wall-time limit per start, seconds")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="processes for the starts (default: 1 with the SQP solver, whose starts take "
                        "milliseconds; 2 with Ipopt where there are 2 cores)")
    p.add_argument("--codegen", action="store_true",
                   help="use compiled solver functions (built once per problem structure and cached on disk)")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--time-budget", type=float, metavar="F",
                        help="the lowest-risk plan with t_f <= F x the nominal travel time (F >= 1), a bound "
                             "of the problem; searches the weight alpha and a weight factor per obstacle")
    budget.add_argument("--risk-budget", type=float, metavar="P",
                        help="the fastest plan with collision probability <= P (0 < P < 1); searches alpha")
    p.add_argument("--max-solves", type=_solve_bound, metavar="N",
                   help=f"bound on a budget search's solves (default {MAX_SOLVES}); fewer are faster and may find "
                        "a riskier or slower plan")
    p.add_argument("--max-search-time", type=_positive_float, metavar="S",
                   help="bound on a budget search's wall time, s (checked before each solve and each path "
                        "priced): the best plan found by then is the result, reported as time-limited "
                        "(default: none)")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the plan as JSON")
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="draw the plan and the obstacles' spread")
    return p


def apply_overrides(scene: Scene, args: argparse.Namespace) -> Scene:
    """The scene with the command-line risk and Monte Carlo settings applied."""
    risk = scene.risk
    changes = {k: v for k, v in (("weight", args.weight), ("mode", args.mode), ("relevance", args.relevance),
                                 ("constraint_power", args.constraint_power),
                                 ("obstacle_weights", args.obstacle_weights),
                                 ("track_relevance", args.track_relevance),
                                 ("relevance_spread", args.relevance_spread),
                                 ("track_width", args.track_width)) if v is not None}
    mc = scene.monte_carlo
    mc_changes = {k: v for k, v in (("samples", args.samples), ("seed", args.seed)) if v is not None}
    return scene.with_(risk=replace(risk, **changes), monte_carlo=replace(mc, **mc_changes))


def plan_to_dict(scene: Scene, plan: Plan, build_time: float | None = None) -> dict:
    """The JSON object of a plan; ``build_time``: the part of its solve time spent building the NLP."""
    def floats(a) -> list[float]:
        return [float(v) for v in np.asarray(a, dtype=float)]

    out = {
        "scenario": scene.name,
        "status": _status_word(plan.status),
        "travel_time": float(plan.travel_time),
        "t": floats(plan.t),
        "x": floats(plan.x),
        "y": floats(plan.y),
    }
    if plan.heading is not None:
        out["heading"] = floats(plan.heading)
    if plan.speed is not None:
        out["speed"] = floats(plan.speed)
    out.update(
        collision_probability=None if plan.collision_probability is None else float(plan.collision_probability),
        collision_probability_method=plan.collision_probability_method or None,
        collision_probability_se=(None if plan.collision_probability_se is None
                                  else float(plan.collision_probability_se)),
        min_clearance=float(plan.min_clearance) if math.isfinite(plan.min_clearance) else None,
        solve_time_s=float(plan.solve_time),
        build_time_s=None if build_time is None else float(build_time),
        iterations=int(plan.iterations),
        starts=int(plan.starts),
        risk_cost=float(plan.risk_cost),
        nominal_cost=float(plan.nominal_cost),
        settings=plan.settings,
    )
    return out


def _status_word(status: Status) -> str:
    if status is Status.SOLVED:
        return "solved"
    if status is Status.INFEASIBLE:
        return "infeasible"
    return "failed"


def _weight_of(scene: Scene, plan: Plan) -> float:
    """The weight alpha the plan was made with (a budget search chooses its own)."""
    return float((plan.settings or {}).get("risk", {}).get("weight", scene.risk.weight))


def summary(scene: Scene, plan: Plan, build_time: float | None = None) -> str:
    """A short human summary of a plan (``build_time``: as in :func:`plan_to_dict`)."""
    if plan.collision_probability is None:
        pc = "n/a"
    elif plan.collision_probability_method == "monte_carlo":
        pc = (f"{plan.collision_probability:.3f} +- {plan.collision_probability_se or 0.0:.3f} (Monte Carlo, "
              f"{scene.monte_carlo.samples} samples, seed {scene.monte_carlo.seed})")
    else:
        pc = f"{plan.collision_probability:.4f} (exact)"
    build = "" if build_time is None else f" (NLP build {build_time * 1000:.0f} ms)"
    return (
        f"{scene.name}: {_status_word(plan.status)} ({plan.status.value})\n"
        f"  travel time      {plan.travel_time:.3f} s\n"
        f"  collision prob.  {pc}\n"
        f"  min clearance    {plan.min_clearance:.3f} m\n"
        f"  solve time       {plan.solve_time * 1000:.1f} ms{build}, {plan.iterations} iterations, "
        f"{plan.starts} starts\n"
        f"  cost             {plan.nominal_cost:.3f} nominal + {plan.risk_cost:.3f} risk "
        f"({scene.risk.mode}, alpha = {_weight_of(scene, plan):g})"
    )


def plot_plan(scene: Scene, plan: Plan, path: Path) -> None:
    """Draw the plan, the obstacles' nominal tracks and their 1- and 2-sigma spread at crossing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Ellipse

    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(plan.x, plan.y, "-o", ms=2.5, color="tab:blue", label=f"plan, t_f = {plan.travel_time:.2f} s")
    ax.plot(*scene.agent.start, "ks", label="start")
    ax.plot(*scene.agent.goal, "k*", ms=10, label="goal")
    t_end = plan.travel_time
    for i, ob in enumerate(scene.obstacles):
        track = ob.position_at(np.linspace(0.0, t_end, 50))
        ax.plot(track[:, 0], track[:, 1], "--", color="gray", lw=0.8, label="obstacle tracks" if i == 0 else None)
        tc = plan.closest_approach_time([ob])
        c = ob.position_at(tc)
        r = scene.safe_distance_of(ob)
        sx, sy = (math.sqrt(v) * tc for v in ob.velocity_variance)
        for n_sigma, alpha in ((2, 0.15), (1, 0.3)):
            ax.add_patch(Ellipse(c, 2 * (r + n_sigma * sx), 2 * (r + n_sigma * sy), color="tab:red", alpha=alpha,
                                 lw=0, label=f"{n_sigma}-sigma spread at crossing" if i == 0 else None))
        ax.add_patch(Circle(c, r, fill=False, color="tab:red", lw=1.2))
        ax.plot(*plan.position_at(tc), "o", color="tab:blue", mfc="white")
        ax.annotate(ob.id, c, fontsize=8, ha="center", va="center")
    pc = "" if plan.collision_probability is None else f", P_c = {plan.collision_probability:.3f}"
    ax.set_title(f"{scene.name}: {scene.risk.mode}, alpha = {_weight_of(scene, plan):g}{pc}")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rcs-plan``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        scene = apply_overrides(load_scene(resolve_scenario(args.scenario)), args)
        settings = PlannerSettings(intervals=args.intervals, max_starts=args.max_starts,
                                   transcription=args.transcription, method=args.solver,
                                   solver=SolverOptions(max_time_s=args.max_time, codegen=args.codegen),
                                   sqp=SqpOptions(max_time_s=args.max_time, codegen=args.codegen))
        if args.workers is not None:
            settings = replace(settings, workers=args.workers)
        elif method_of(settings, constraint_form_of(scene, settings.constraint_form)) == "ipopt":
            settings = replace(settings, workers=min(2, os.cpu_count() or 1))
        if args.time_budget is not None:
            check_time_budget(args.time_budget, "--time-budget")
        if args.risk_budget is not None:
            check_risk_budget(args.risk_budget, "--risk-budget")
        for option, value in (("--max-solves", args.max_solves), ("--max-search-time", args.max_search_time)):
            if value is not None and args.time_budget is None and args.risk_budget is None:
                raise ValueError(f"{option}: bounds a budget search; give --time-budget or --risk-budget too")
    except (SceneError, ValueError) as exc:
        print(f"rcs-plan: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    planner = ScenePlanner(settings)
    clock = time.perf_counter()
    problem = planner.problem(scene)  # the NLP of this structure, built in this process
    build_time = time.perf_counter() - clock
    if args.codegen:
        # the first run of a structure compiles the library (not counted); later runs load it from the cache
        problem.solver.wait_for_codegen()
    budgeted = None
    if args.time_budget is not None or args.risk_budget is not None:
        clock = time.perf_counter()
        budgeted = plan_within_budget(planner, scene, time_budget=args.time_budget, risk_budget=args.risk_budget,
                                      max_solves=MAX_SOLVES if args.max_solves is None else args.max_solves,
                                      max_time_s=args.max_search_time)
        plan = budgeted.plan
        plan.solve_time = time.perf_counter() - clock  # the whole search
    else:
        plan = planner.plan(scene)
    plan.solve_time += build_time  # planning wall time: the NLP build and the plan
    print(summary(scene, plan, build_time))
    if budgeted is not None:
        b = budgeted.budget
        print(f"  budget           {b['kind']} {b['value']:g}: {budgeted.status}, alpha {budgeted.weight_used:.4g}, "
              f"{budgeted.obstacle_weights} obstacle weights"
              f"{f', track relevance (width {budgeted.track_width:g} r)' if budgeted.track_relevance else ''}"
              f"{f', spread relevance {budgeted.relevance_spread:g}' if budgeted.relevance_spread else ''}, "
              f"nominal t_f {budgeted.nominal_travel_time:.3f} s, "
              f"{budgeted.solves} solves{' (time-limited)' if budgeted.time_limited else ''}")
        factors = budgeted.obstacle_weight_factors
        if factors is not None:
            print("  weight factors   " + ", ".join(f"{oid or i} {f:.3g}" for i, (oid, f)
                                                    in enumerate(zip(budgeted.obstacle_ids, factors))))
        if budgeted.time_weights:
            print(f"  time weights     fitted to a path: {len(budgeted.time_weights[0])} per obstacle, "
                  f"every {budgeted.time_weight_step:.3g} s")
    if args.json is not None:
        data = plan_to_dict(scene, plan, build_time)
        if budgeted is not None:
            data.update(status=budgeted.status if budgeted.status == RISK_UNATTAINABLE else data["status"],
                        weight_used=budgeted.weight_used, nominal_travel_time=budgeted.nominal_travel_time,
                        budget=budgeted.report())
        args.json.write_text(json.dumps(data, indent=2) + "\n")
    if args.plot is not None:
        plot_plan(scene, plan, args.plot)
    if budgeted is not None and budgeted.status == RISK_UNATTAINABLE:
        return EXIT_NOT_SOLVED
    return EXIT_SOLVED if plan.solved else EXIT_NOT_SOLVED


if __name__ == "__main__":
    sys.exit(main())
