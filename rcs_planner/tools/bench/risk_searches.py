"""Section 10 (``risk``): the exact collision probability, the time-budget search and the risk limit."""

from __future__ import annotations

import time

from rcs_planner.planning.budget import plan_within_budget
from rcs_planner.planning.exact_risk import plan_collision_risk
from rcs_planner.planning.limit import reduction_share, risk_limit
from rcs_planner.ros.parameters import PLANNER_PARAMETERS
from rcs_planner.tools.bench.config import SectionOutput
from rcs_planner.tools.bench.dds import NODE_OBSTACLE_TIMEOUT_S, node_rate
from rcs_planner.tools.bench.measure import Bench
from rcs_planner.tools.bench.node_budget import node_budget_runs
from rcs_planner.tools.bench.scenes import multi_scene
from rcs_planner.tools.bench.stats import Timing, log, ms, repeat, table, timed

#: the time budget measured, times the nominal travel time
BUDGET = 1.1
#: the node's default bound on a budget search's wall time, s
NODE_SEARCH_TIME_S = next(float(p.default) for p in PLANNER_PARAMETERS if p.name == "risk.max_search_time_s")


def section_risk(bench: Bench) -> SectionOutput:
    """Section 10: the exact P_c of a plan, and the time-budget search and the risk limit at +10%."""
    cfg = bench.cfg
    planner = bench.planner(cfg.base_intervals, bench.primary)
    search = {"max_solves": cfg.risk_max_solves} if cfg.risk_max_solves else {}
    limit_search = {"trials": cfg.risk_limit_trials} if cfg.risk_limit_trials is not None else {}
    bound_s = NODE_SEARCH_TIME_S if cfg.risk_search_time_s is None else cfg.risk_search_time_s
    rows, summary, references = [], [], {}
    for n in cfg.risk_obstacles:
        log(f"risk: N = {n}")
        scene = multi_scene(n)
        nominal = planner.plan(scene.with_risk(mode="none", weight=0.0))
        exact = Timing(repeat(timed(plan_collision_risk, scene, nominal.t, nominal.positions),
                              cfg.min_repeats, 10 * cfg.max_repeats, 0.1 * cfg.budget_s))
        p0 = plan_collision_risk(scene, nominal.t, nominal.positions).value
        walls, found = [], None
        for _ in range(cfg.risk_repeats):
            clock = time.perf_counter()
            found = plan_within_budget(planner, scene, time_budget=BUDGET, **search)
            walls.append(time.perf_counter() - clock)
        p = plan_collision_risk(scene, found.plan.t, found.plan.positions).value
        clock = time.perf_counter()
        bounded = plan_within_budget(planner, scene, time_budget=BUDGET, max_time_s=bound_s, **search)
        bounded_s = time.perf_counter() - clock
        p_bounded = plan_collision_risk(scene, bounded.plan.t, bounded.plan.positions).value
        clock = time.perf_counter()
        lim = risk_limit(scene, BUDGET * found.nominal_travel_time, seeds=[(found.plan.t, found.plan.positions)],
                         **limit_search)
        limit_s = time.perf_counter() - clock
        p_limit = lim.collision_probability
        references[n] = (p0, p_limit)
        budget_t = Timing(walls)
        rows.append([n, ms(exact.median, 2), ms(exact.p95, 2), f"{p0:.3f}", budget_t.n, ms(budget_t.median, 0),
                     found.solves, f"{p:.3f}", ms(limit_s, 0), f"{p_limit:.3f}",
                     f"{reduction_share(p0, p, p_limit):.0%}",
                     ms(bounded_s, 0), f"{bounded.solves}{'' if bounded.time_limited else ' (finished)'}",
                     f"{p_bounded:.3f}", f"{reduction_share(p0, p_bounded, p_limit):.0%}"])
        summary.append([f"exact P_c of the nominal plan, N = {n}", ms(exact.median, 2), ms(exact.p95, 2), "", "",
                        "plan_collision_risk", "risk"])
        summary.append([f"time-budget search at +10%, N = {n}", ms(budget_t.median, 0), ms(budget_t.p95, 0), "",
                        "", f"plan_within_budget, {found.solves} solves", "risk"])
        summary.append([f"risk limit at +10%, N = {n}", ms(limit_s, 0), ms(limit_s, 0), "", "",
                        "risk_limit seeded with the budget plan, one run", "risk"])
        summary.append([f"time-budget search at +10% bounded to {bound_s:g} s, N = {n}", ms(bounded_s, 0),
                        ms(bounded_s, 0), "", "", f"max_time_s {bound_s:g}, {bounded.solves} solves, one run", "risk"])
    solve_bound = f"; at most {cfg.risk_max_solves} solves" if cfg.risk_max_solves else ""
    trials = f"; {cfg.risk_limit_trials} polish trials" if cfg.risk_limit_trials is not None else ""
    lines = [
        "On the reference scenes: the exact P_c of the nominal plan "
        "(`rcs_planner.planning.exact_risk.plan_collision_risk`), the time-budget search within +10% of the "
        f"nominal travel time (`plan_within_budget` with the {bench.primary} planner, the search "
        f"`rcs-plan --time-budget 1.1` and the node's `risk.time_budget` run{solve_bound}) and the risk limit at "
        f"that budget (`risk_limit`, seeded with the budget plan as the multi-obstacle study does{trials}). "
        "The share is the budget plan's part of the limit's reduction of the nominal P_c. *Bounded*: one more "
        f"run of the search with its wall time bounded to {bound_s:g} s (`max_time_s`; the node's default "
        f"`risk.max_search_time_s` is {NODE_SEARCH_TIME_S:g} s), checked before each solve and each path priced: "
        "its wall time, its solves ('finished': it ended before the bound) and its plan. Times in ms.",
        "",
        *table(["N", "exact P_c median", "p95", "nominal P_c", "budget runs", "budget search median", "solves",
                "budget plan P_c", "limit search", "limit P_c", "share", "bounded search", "bounded solves",
                "bounded plan P_c", "bounded share"], rows),
        "", "### The node's search over DDS", "",
    ]
    runs = node_budget_runs(cfg, cfg.risk_obstacles, BUDGET, bound_s, cfg.risk_max_solves)
    node_rows = []
    for n, run in runs.items():
        if run.error:
            node_rows.append([n, f"not measured: {run.error[:100]}"] + [""] * 6)
            continue
        p0, p_limit = references[n]
        node_rows.append([n, ms(run.first_plan_s, 0), ms(run.chosen_s, 0), run.plans,
                          f"{run.solves}{' (finished)' if run.time_limited == 'false' else ''}",
                          f"{run.collision_probability:.3f}", run.method,
                          f"{reduction_share(p0, run.collision_probability, p_limit):.0%}"])
        summary.append([f"the node's budget search at +10% over DDS, bounded to {bound_s:g} s, N = {n}",
                        ms(run.chosen_s, 0), ms(run.chosen_s, 0), "", "",
                        f"obstacles published to the chosen plan's diagnostics, {run.solves} solves, one run", "risk"])
    lines += [
        "`python -m rcs_planner.ros.node` in a subprocess per N, on a private ROS domain limited to localhost, "
        f"with `risk.time_budget:={BUDGET:g}` and `risk.max_search_time_s:={bound_s:g}`"
        f"{f' and `risk.max_solves:={cfg.risk_max_solves}`' if cfg.risk_max_solves else ''}, the `start` "
        f"parameter, `replan_rate_hz:={node_rate(cfg):g}` and `obstacle_timeout_s:={NODE_OBSTACLE_TIMEOUT_S:g}` "
        f"(the obstacles are published once), and otherwise its defaults"
        f"{' (but interpreted functions)' if cfg.quick else ''}. The "
        "benchmark process publishes the reference scene's obstacles as one `obstacles_cloud` PointCloud2 and "
        "then the goal. *First plan*: publishing the obstacles to receiving the first plan (the search "
        "publishes the nominal plan at once); *chosen plan*: to the `/diagnostics` status that reports the "
        "plan the search chose (its `budget_status` no longer `searching`), with the plans received by then, "
        "the solves and P_c that status reports (and whether the search 'finished' before its bound), and "
        "that P_c's share of the limit's reduction above (the node plans the same scene, stamped when it "
        "starts). Times in ms.",
        "",
        *table(["N", "first plan", "chosen plan", "plans received", "solves", "P_c", "P_c method", "share"],
               node_rows),
    ]
    return SectionOutput(lines, summary)
