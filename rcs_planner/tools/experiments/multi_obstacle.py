"""Experiment 6 (paper Fig. 8): the trade-off of P_c against t_f among N crossing obstacles, RCS against
the inflation of the safe distance, the naive penalty and DOC, with the time-budget plans and the risk limit.

The sweep is here; the figures are in :mod:`.multi_obstacle_plots`, the text of RESULTS.md in
:mod:`.multi_obstacle_prose`, and the budget study on other readings and layouts in :mod:`.budget_study`.
"""

from __future__ import annotations

import math

import numpy as np

from rcs_planner.planning.budget import plan_within_budget
from rcs_planner.planning.limit import risk_limit
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import ScenePlanner
from rcs_planner.planning.scene import Scene, SceneError
from rcs_planner.tools.experiments import budget_study, multi_obstacle_plots
from rcs_planner.tools.experiments.common import (
    BUDGET_FACTORS,
    FRONT_FACTORS,
    METHOD_LABEL,
    METHODS,
    MULTI_MAX_STARTS,
    PLAN_HEADERS,
    Context,
    Progress,
    best_reduction,
    fmt,
    front_gaps,
    plan_row,
    scenario,
    write_table,
)
from rcs_planner.tools.experiments.tasks import run_tasks

TITLE = "6. Multi-obstacle trade-off (paper Fig. 8)"


def sweep_settings(quick: bool) -> dict:
    """Obstacle counts, the parameter of each method's sweep, and the time budgets."""
    return {
        "counts": [2] if quick else [2, 3, 5, 10],
        "weights": [0.33] if quick else [0.03, 0.1, 0.2, 0.33, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0],
        "naive_weights": [0.33] if quick else [0.03, 0.1, 0.33, 1.0, 3.0, 10.0],
        "doc_weights": [1.0] if quick else [0.1, 1.0, 10.0],
        "deltas": [1.0] if quick else [0.25, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0],
        "budget_factors": [1.1] if quick else list(BUDGET_FACTORS),
        "front_factors": [] if quick else [f for f in FRONT_FACTORS if f not in BUDGET_FACTORS],
    }


# ----------------------------------------------------------------------------- sweep
def budget_plan(planner: ScenePlanner, base: Scene, samples: int, n: int, factor: float) -> tuple[dict, Plan]:
    """The row of the time-budget plan of ``base`` with the factor ``factor``, with the search's alpha,
    solves, obstacle weighting, track relevance (and its width) and spread relevance, and the plan."""
    found = plan_within_budget(planner, base, time_budget=factor)
    row = plan_row(base, found.plan, samples, N=n, method="rcs_budget", param=factor)
    row["alpha"], row["solves"], row["weights"] = found.weight_used, found.solves, found.obstacle_weights
    row["track"], row["spread"], row["width"] = found.track_relevance, found.relevance_spread, found.track_width
    row["time_weights"] = found.time_weights is not None
    return row, found.plan


def budget_task(planner: ScenePlanner, base: Scene, samples: int, n: int, factor: float,
                t_nominal: float | None) -> tuple[dict, tuple[float, float, float] | None]:
    """A task (:mod:`.tasks`): the row of the time-budget plan, and with ``t_nominal`` the risk limit
    of that budget, polished from the plan too so that it is the best path known: (its travel time,
    its P_c, the lower bound)."""
    row, plan = budget_plan(planner, base, samples, n, factor)
    if t_nominal is None:
        return row, None
    lim = risk_limit(base, factor * t_nominal, seeds=[(plan.t, plan.positions)])
    return row, (float(lim.t[-1]), float(lim.collision_probability), float(lim.lower_bound))


def _budget_detail(n: int, row: dict, lim: tuple[float, float, float] | None) -> str:
    """The progress line of a :func:`budget_task`."""
    if lim is None:
        return f"N={n} front budget {row['param']:g}: RCS P_c={row['P_c']:.3f}"
    return f"N={n} budget {row['param']:g}: RCS P_c={row['P_c']:.3f}, limit {lim[1]:.3f}, bound {lim[2]:.3f}"


def sweep(ctx: Context, planner: ScenePlanner, settings: dict, progress: Progress) -> dict:
    """For each N: the nominal plan, each method's sweep, and the time-budget plans with the risk limit
    and its lower bound; the rows of all plans, the plans, and the headline numbers per N."""
    counts, budget_factors = settings["counts"], settings["budget_factors"]
    sweeps = {"rcs": settings["weights"], "constraint_sensitivity": settings["naive_weights"],
              "doc": settings["doc_weights"], "inflation": settings["deltas"]}
    rows: list[dict] = []
    plans: dict = {}
    headline: dict = {}
    doc_S_max = 0.0
    for n in counts:
        base = scenario(f"multi_n{n}")
        samples = ctx.samples(base)
        nominal_plan = planner.plan(base.with_risk(mode="none", weight=0.0))
        nominal = plan_row(base, nominal_plan, samples, N=n, method="nominal", param=0.0)
        rows.append(nominal)
        plans[n, "nominal", 0.0] = nominal_plan
        progress.step(f"N={n} nominal T={nominal['T']:.2f} P_c={nominal['P_c']:.3f}")
        per_method: dict = {}
        for method, values in sweeps.items():
            mrows = []
            for value in values:
                if method == "inflation":
                    try:
                        scene = base.with_(safe_distance=base.safe_distance + value).with_risk(mode="none",
                                                                                             weight=0.0)
                    except SceneError as exc:  # start or goal inside the inflated distance
                        progress.step(f"N={n} inflation {value:g}: skipped ({exc})")
                        continue
                else:
                    scene = base.with_risk(mode=method, weight=value)
                plan = planner.plan(scene)
                if method == "doc" and plan.result is not None:
                    doc_S_max = max(doc_S_max, float(np.max(np.abs(plan.result.S), initial=0.0)))
                row = plan_row(base, plan, samples, N=n, method=method, param=value)
                mrows.append(row)
                plans[n, method, value] = plan
                progress.step(f"N={n} {method} {value:g} T={row['T']:.2f} P_c={row['P_c']:.3f}")
            rows.extend(mrows)
            per_method[method] = best_reduction(mrows, nominal)
            per_method[method]["unbounded"] = best_reduction(mrows, nominal, budget=math.inf)
        limits, budgeted = {}, {}
        p0 = nominal["P_c"]
        items = [(base, samples, n, factor, nominal["T"]) for factor in budget_factors]
        items += [(base, samples, n, factor, None) for factor in settings["front_factors"]]
        results = run_tasks(ctx.executor, budget_task, planner, items,
                            lambda _index, result, n=n: progress.step(_budget_detail(n, *result)))
        for row, lim in results:
            rows.append(row)
            if lim is None:  # the rest of the front's budgets
                continue
            factor, (t_lim, p_lim, bound) = row["param"], lim
            rows.append({"N": n, "method": "limit", "param": factor, "status": "solved", "T": t_lim,
                         "min_clearance": math.nan, "P_c": p_lim, "solve_s": math.nan, "starts": 0})
            rows.append({"N": n, "method": "lower_bound", "param": factor, "status": "solved",
                         "T": factor * nominal["T"], "min_clearance": math.nan, "P_c": bound,
                         "solve_s": math.nan, "starts": 0})
            limits[str(factor)] = {"P_c": p_lim, "reduction": 1.0 - p_lim / p0,
                                   "lower_bound": bound, "lb_reduction": 1.0 - bound / p0}
            budgeted[str(factor)] = {"P_c": row["P_c"], "T": row["T"], "reduction": 1.0 - row["P_c"] / p0,
                                     "alpha": row["alpha"], "solves": row["solves"], "weights": row["weights"],
                                     "track": row["track"], "spread": row["spread"], "width": row["width"],
                                     "time_weights": row["time_weights"]}
        rcs_points = [(r["T"], r["P_c"]) for r in rows if r["N"] == n and r["method"] in ("rcs", "rcs_budget")
                      and r["status"] == "solved"]
        inflation_points = [(r["T"], r["P_c"]) for r in rows if r["N"] == n and r["method"] == "inflation"
                            and r["status"] == "solved"]
        gaps = front_gaps(rcs_points, inflation_points, nominal["T"], nominal["P_c"])
        headline[str(n)] = {"nominal": {k: nominal[k] for k in ("T", "P_c", "min_clearance")},
                            "methods": per_method, "samples": samples, "limit": limits, "rcs_budget": budgeted,
                            "front_gaps": gaps, "dominates_inflation": not gaps}
    return {"rows": rows, "plans": plans, "headline": headline, "doc_S_max": doc_S_max}


# ----------------------------------------------------------------------------- tables
def summary_table(ctx: Context, counts: list[int], headline: dict) -> str:
    """results/multi_obstacle_summary: each method's best P_c reduction within the time budget, per N."""
    summary_rows = []
    for n in counts:
        h = headline[str(n)]
        row = {"N": n, "T_nominal": h["nominal"]["T"], "P_c_nominal": h["nominal"]["P_c"]}
        for method in METHODS:
            b = h["methods"].get(method)
            if b is None:
                continue
            row[f"{method}_reduction"] = 100.0 * b["reduction"]
            row[f"{method}_at"] = (f"{fmt(b['param'], 2)} (T {fmt(b['T'], 2)}, P_c {fmt(b['P_c'])})"
                                   if not math.isnan(b["param"]) else "-")
        summary_rows.append(row)
    s_columns = ["N", "T_nominal", "P_c_nominal"]
    s_headers = {"T_nominal": "nominal T [s]", "P_c_nominal": "nominal P_c"}
    for method in METHODS:
        s_columns += [f"{method}_reduction", f"{method}_at"]
        s_headers[f"{method}_reduction"] = f"{METHOD_LABEL[method]}: P_c reduction [%]"
        s_headers[f"{method}_at"] = "at alpha/delta" if method != "inflation" else "at delta [m]"
    return write_table(ctx, "multi_obstacle_summary", summary_rows, s_columns, s_headers)


# ----------------------------------------------------------------------------- experiment
def run(ctx: Context) -> dict:
    """Fig. 8: P_c against t_f for N obstacles; RCS against inflation, the naive penalty and DOC."""
    settings = sweep_settings(ctx.quick)
    counts, budget_factors = settings["counts"], settings["budget_factors"]
    planner = ctx.planner(max_starts=MULTI_MAX_STARTS)
    n_sweep = sum(len(settings[k]) for k in ("weights", "naive_weights", "doc_weights", "deltas"))
    progress = Progress("multi_obstacle",
                        len(counts) * (1 + n_sweep + len(budget_factors) + len(settings["front_factors"]))
                        + budget_study.steps(ctx, counts))
    data = sweep(ctx, planner, settings, progress)
    study = budget_study.sweep(ctx, planner, counts, budget_factors, progress)
    rows, headline = data["rows"], data["headline"]
    figures = multi_obstacle_plots.plot(ctx, rows, data["plans"], counts, settings["weights"])
    study_table = budget_study.write_budget_table(ctx, [scene_rows for part in study.values() for scene_rows in part])
    columns = ["N", "method", "param", "status", "T", "min_clearance", "P_c", "solve_s", "starts"]
    table = write_table(ctx, "multi_obstacle", rows, columns,
                        {**PLAN_HEADERS, "param": "alpha or delta [m]"})
    summary = summary_table(ctx, counts, headline)
    return {"figures": figures,
            "tables": {"multi_obstacle_summary": summary, "multi_obstacle_budgets": study_table,
                       "multi_obstacle": table},
            **study, "budget_factors": budget_factors,
            "headline": headline, "rows": rows, "doc_S_max": data["doc_S_max"], "max_starts": MULTI_MAX_STARTS,
            "weights": settings["weights"], "naive_weights": settings["naive_weights"],
            "doc_weights": settings["doc_weights"], "deltas": settings["deltas"]}
