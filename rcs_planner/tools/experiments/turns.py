"""Experiment 7: the turns of the limit paths that no weighting of the RCS penalty makes.

A time-budget plan runs at full speed with its travel time at the bound, so its path is a polyline
of segments of one length. Where it is an optimum of the RCS problem with penalty weights
w_i(t) >= 0 for each obstacle i, weights that may vary in time (alpha, the crossing-time weighting
and the budget search's factors are all such weights), its KKT conditions hold at every knot k:

    sum_i w_i(t_k) F_ik = (mu_k + mu_k+1) sin(theta_k / 2)

with theta_k the turn of the path at knot k (positive to the left), F_ik the component, along the
left normal of the path, of the gradient in the agent's position of obstacle i's penalty
||S_r,i||^2_Q, integrated over the two segments at the knot with the weights by which they move
with it, and mu >= 0 the multipliers of the speed bound on the two segments (plus, where a segment
touches an obstacle's safe distance, that constraint's multiplier times its gradient). Where the
speed bound binds on both segments (mu > 0), a turn needs an obstacle whose F_ik has the turn's sign
or a safe distance it touches on that side: a turn without one is made by no weighting of that
penalty (:func:`turn_test`). The test is run on the time-budget
plans with their own weights, which are optima of the solver and must pass it (their mu estimated
from the equation must be positive), and on the limit paths with each relevance the budget search
tries (:data:`rcs_planner.planning.budget_variants.RELEVANCES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from rcs_planner.planning.budget import plan_within_budget
from rcs_planner.planning.budget_variants import RELEVANCES
from rcs_planner.planning.limit import reduction_share, risk_limit
from rcs_planner.planning.penalty import knot_gradients, obstacle_weights, penalty_terms
from rcs_planner.planning.planner import PlannerSettings, ScenePlanner, plan_risk
from rcs_planner.planning.risk import segment_clearances
from rcs_planner.planning.scene import Scene
from rcs_planner.tools.experiments.budget_study import nominal_reference
from rcs_planner.tools.experiments.common import MULTI_MAX_STARTS, Context, Progress, pct, scenario, write_table
from rcs_planner.tools.experiments.plotting import obstacle_paths, pyplot, save
from rcs_planner.tools.experiments.tasks import run_tasks

TITLE = "7. The limit paths and the RCS penalty: the turns that no weighting of it makes"

#: turns smaller than this (rad) are not tested: a straight stretch of the path
MIN_TURN = 1e-3
#: a segment is at full speed from this share of the speed limit on (the speed bound binds)
FULL_SPEED = 0.98
#: a segment whose distance to an obstacle comes within this share of the safe distance r of it
#: touches it (the constraint holds at the solver's points, and a segment may dip a little between them)
TOUCH = 1e-2


@dataclass
class TurnTest:
    """The test of one path: its turning (the sum of |theta_k| over the tested knots, rad), the share
    of that turning (by |theta_k|) that no weighting makes, the share of the latter where the penalty
    is not flat (some obstacle's gradient is not 0, and all point the other way), and, with given
    weights, the share of the turning at knots that touch no safe distance whose multiplier mu
    estimated from the KKT equation is positive."""

    turning: float
    inadmissible: float
    against: float
    tension_positive: float | None
    #: the tested knots: (t_k, theta_k, admissible)
    knots: list[tuple[float, float, bool]]


def turn_test(scene: Scene, t: np.ndarray, xy: np.ndarray, weights: Sequence[float] | None = None,
              q_scaling: str = "identity") -> TurnTest:
    """The KKT sign test of the path (knot times ``t``, positions ``xy``) against the RCS penalty of
    ``scene``'s relevance variant; see the module docstring. ``weights`` (one per obstacle) give the
    multiplier estimate, for a path solved with them."""
    t = np.asarray(t, float)
    xy = np.asarray(xy, float)[:, :2]
    seg = np.diff(xy, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    full = length >= FULL_SPEED * scene.agent.max_speed * np.diff(t)
    u = seg / np.maximum(length, 1e-12)[:, None]
    point_knot, _ts, scale, grads = knot_gradients(penalty_terms(scene, q_scaling), t, xy)
    obs = scene.obstacles
    radii = np.array([scene.safe_distance_of(o) for o in obs])
    gaps = segment_clearances(t, xy, [o.position for o in obs], [o.velocity for o in obs], radii)
    turning = bad = against = free = positive = 0.0
    knots = []
    for k in range(1, len(t) - 1):
        if not (full[k - 1] and full[k]):
            continue
        theta = math.atan2(u[k - 1, 0] * u[k, 1] - u[k - 1, 1] * u[k, 0], float(u[k - 1] @ u[k]))
        if abs(theta) < MIN_TURN:
            continue
        tangent = u[k - 1] + u[k]
        tangent /= np.linalg.norm(tangent)
        normal = np.array([-tangent[1], tangent[0]])
        mine = point_knot == k
        force = np.einsum("p,d,dpi->i", scale[mine], normal, grads[:, mine, :])
        # an obstacle's safe distance, where a segment at the knot touches it, pushes the knot too:
        # its multiplier times dg/dp, toward the obstacle
        touching = [normal @ (np.asarray(o.position_at(float(t[k])), float) - xy[k])
                    for i, o in enumerate(scene.obstacles) if min(gaps[k - 1, i], gaps[k, i]) <= TOUCH * radii[i]]
        ok = bool(np.any(np.sign(force) == np.sign(theta)) or np.any(np.sign(touching) == np.sign(theta)))
        turning += abs(theta)
        if not ok:
            bad += abs(theta)
            if np.any(force != 0.0):  # the penalty is not flat here: every gradient points the other way
                against += abs(theta)
        if weights is not None and not touching:
            free += abs(theta)
            if float(np.asarray(weights, float) @ force) / math.sin(theta / 2.0) > 0.0:
                positive += abs(theta)
        knots.append((float(t[k]), theta, ok))
    share = (lambda x: x / turning) if turning > 0 else (lambda x: math.nan)
    return TurnTest(turning, share(bad), against / bad if bad > 0 else math.nan,
                    None if weights is None else (positive / free if free > 0 else math.nan), knots)


# ----------------------------------------------------------------------------- sweep
def sweep(ctx: Context, progress: Progress | None = None) -> dict:
    """For each reference scene and budget (:func:`turn_case`, the cases in ``ctx``'s worker processes
    with ``--jobs``): the rows and the tested paths."""
    counts = [2] if ctx.quick else [2, 3, 5, 10]
    factors = [1.1] if ctx.quick else [1.1, 1.2]
    planner = ctx.planner(max_starts=MULTI_MAX_STARTS)
    rows, paths = [], {}

    def done(_index: int, result: tuple) -> None:
        case_rows, case_paths, message = result
        rows.extend(case_rows)
        paths.update(case_paths)
        if progress is not None:
            progress.step(message)

    run_tasks(ctx.executor, turn_case, planner, [(n, factor, ctx.quick) for n in counts for factor in factors], done)
    return {"rows": rows, "paths": paths, "counts": counts, "factors": factors}


def turn_case(planner: ScenePlanner, n: int, factor: float, quick: bool) -> tuple[list[dict], dict, str]:
    """One case of :func:`sweep` (a task of :mod:`.tasks`): the time-budget plan of the reference scene of
    ``n`` obstacles within ``factor`` times its nominal travel time, the limit path (seeded with it, as
    in the multi-obstacle experiment) and the limit search's path before its stochastic polish, each
    tested and priced (its share of the limit's reduction of the nominal P_c); its rows, its tested
    paths and a progress line."""
    search = {"trials": 0, "crossings": None} if quick else {}
    q_scaling = PlannerSettings().q_scaling
    rows, paths = [], {}
    base = scenario(f"multi_n{n}")
    p0, _t_nominal = nominal_reference(planner, base)
    found = plan_within_budget(planner, base, time_budget=factor, **({"max_solves": 40} if quick else {}))
    plan = found.plan
    own = base.with_risk(**found.risk_settings(base))
    weights = obstacle_weights(own)
    weights = found.weight_used * (np.ones(len(base.obstacles)) if weights is None else weights)
    budget_s = factor * found.nominal_travel_time
    seeds = [(plan.t, plan.positions)]
    # the search before its stochastic polish repeats the steps of the whole one: from its memo, it
    # prices nothing again
    memo: dict = {}
    lim = risk_limit(base, budget_s, seeds=seeds, memo=memo, **search)
    unpolished = risk_limit(base, budget_s, seeds=seeds, memo=memo, **{**search, "trials": 0})

    def share(p: float) -> float:
        return reduction_share(p0, p, lim.collision_probability)

    common = {"N": n, "budget": factor}
    test = turn_test(own, plan.t, plan.positions, weights, q_scaling)
    p_plan = plan_risk(base, plan)
    rows.append({**common, "path": "budget plan", "relevance": _relevance_name(own), "P_c": p_plan,
                 "share": share(p_plan), **_row(test)})
    paths[n, factor, "plan"] = (plan.t, plan.positions[:, :2], test)
    for label, path in (("limit", lim), ("limit unpolished", unpolished)):
        for track, spread, width in RELEVANCES:
            scene = base.with_risk(track_relevance=track, relevance_spread=spread, track_width=width)
            test = turn_test(scene, path.t, path.xy, None, q_scaling)
            rows.append({**common, "path": label, "relevance": _relevance_name(scene),
                         "P_c": path.collision_probability, "share": share(path.collision_probability),
                         **_row(test)})
            paths[n, factor, label, (track, spread, width)] = (path.t, path.xy, test)
    message = (f"N={n} budget {factor:g}: plan {pct(share(p_plan))} of the limit's reduction, "
               f"unpolished limit {pct(share(unpolished.collision_probability))}")
    return rows, paths, message


def _row(test: TurnTest) -> dict:
    return {"turning": test.turning, "inadmissible": test.inadmissible, "against": test.against,
            "tension_positive": math.nan if test.tension_positive is None else test.tension_positive}


def _relevance_name(scene: Scene) -> str:
    """The relevance variant of ``scene``'s risk settings, by name."""
    r = scene.risk
    if not r.track_relevance:
        return "paper"
    name = f"track W={r.track_width:g}"
    return name + (f", spread k={r.relevance_spread:g}" if r.relevance_spread > 0 else "")


# ----------------------------------------------------------------------------- figure
def plot(ctx: Context, data: dict) -> str:
    """The limit path and the budget plan of the largest scene and budget, the limit's turns that no
    weighting of the paper's relevance makes marked; returns the figure's file name."""
    plt = pyplot()
    n, factor = max(data["counts"]), max(data["factors"])
    base = scenario(f"multi_n{n}")
    fig, ax = plt.subplots(figsize=(9.0, 4.8))
    t_lim, xy_lim, test = data["paths"][n, factor, "limit", RELEVANCES[0]]
    t_plan, xy_plan, _ = data["paths"][n, factor, "plan"]
    obstacle_paths(ax, base, float(t_lim[-1]))
    ax.plot(xy_plan[:, 0], xy_plan[:, 1], color="tab:blue", label="time-budget RCS plan")
    ax.plot(xy_lim[:, 0], xy_lim[:, 1], color="black", lw=1.0, label="limit path")
    bad = [tk for tk, _th, ok in test.knots if not ok]
    pts = np.array([[np.interp(tk, t_lim, xy_lim[:, 0]), np.interp(tk, t_lim, xy_lim[:, 1])] for tk in bad])
    if pts.size:
        ax.plot(pts[:, 0], pts[:, 1], "o", ms=3, color="tab:red",
                label="turns of the limit no weighting makes (paper's relevance)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"N = {n}, time budget +{round((factor - 1) * 100)}%")
    fig.tight_layout()
    return save(fig, ctx.figures / "turns.png")


# ----------------------------------------------------------------------------- experiment
def run(ctx: Context) -> dict:
    """The KKT sign test of the time-budget plans and of the limit paths on the reference scenes."""
    progress = Progress("turns", (1 if ctx.quick else 4) * (1 if ctx.quick else 2))
    data = sweep(ctx, progress)
    figure = plot(ctx, data)
    rows = data["rows"]
    columns = ["N", "budget", "path", "relevance", "P_c", "share", "turning", "inadmissible", "against",
               "tension_positive"]
    headers = {"budget": "time budget (x T_nominal)", "share": "share of the limit's reduction",
               "turning": "turning [rad]",
               "inadmissible": "share of it no weighting makes", "against": "of which against the penalty",
               "tension_positive": "share with mu > 0"}
    table = write_table(ctx, "turns", rows, columns, headers)
    return {"figures": [figure], "tables": {"turns": table}, "rows": rows}


# ----------------------------------------------------------------------------- prose
def prose(h: dict) -> str:
    """The RESULTS.md text of the turn test, from its rows."""
    rows = h["rows"]
    plans = [r for r in rows if r["path"] == "budget plan"]
    if not plans:
        return "No paths were tested."
    cases = sorted({(r["N"], r["budget"]) for r in rows})
    text = (
        "Method: the KKT sign test of the module docstring of `rcs_planner/tools/experiments/turns.py`, on "
        f"{len(cases)} case{'s' if len(cases) != 1 else ''} (each reference scene and time budget). The penalty "
        "weights it allows, w_i(t) >= 0 per obstacle and varying in time, include every weighting the budget "
        "search can choose. "
        "As a check of the test, the time-budget plans, optima of the solver, were tested with their own "
        f"weights: the share of their turning that no weighting makes is {_range([r['inadmissible'] for r in plans])}, "
        "and the multiplier estimated from the KKT equation is positive for "
        f"{_range([r['tension_positive'] for r in plans])} of their turning that touches no safe distance. "
    )
    for label, what in (("limit", "The limit paths"),
                        ("limit unpolished", "Before its stochastic polish, the limit search's paths")):
        sel = [r for r in rows if r["path"] == label]
        if not sel:
            continue
        names = list(dict.fromkeys(r["relevance"] for r in sel))
        parts = [f"{_range([r['inadmissible'] for r in sel if r['relevance'] == name])} with the {name} relevance"
                 for name in names]
        text += f"{what} (P_c at {_range([r['share'] for r in sel])} of the limit's reduction): the share of their " \
                "turning that no weighting makes is " + "; ".join(parts) + ". "
        failed = {(r["N"], r["budget"]) for r in sel}
        failed -= {(r["N"], r["budget"]) for r in sel if r["inadmissible"] == 0.0}
        against = [r["against"] for r in sel if r["inadmissible"] > 0]
        if failed == {(r["N"], r["budget"]) for r in sel}:
            text += ("In every case, for each relevance some turning is made by no weighting, so none of these "
                     "paths is an optimum of the RCS problem. ")
        else:
            met = sorted({(r["N"], r["budget"]) for r in sel} - failed)
            text += (f"{len(met)} of {len(sel) // len(names)} cases pass it for at least one relevance ("
                     + ", ".join(f"N = {n} at +{round((f - 1) * 100)}%" for n, f in met) + "). ")
        if against:
            text += (f"Of the turning no weighting makes, {_range(against)} is at knots where some obstacle's "
                     "penalty gradient is not 0 and all point the other way. ")
    return text


def _range(values: Sequence[float]) -> str:
    """``values`` (shares) as a range of percentages."""
    vals = [v for v in values if not (isinstance(v, float) and math.isnan(v))]
    if not vals:
        return "not measured"
    lo, hi = min(vals), max(vals)
    return pct(lo) if abs(hi - lo) < 5e-4 else f"{pct(lo)} to {pct(hi)}"
