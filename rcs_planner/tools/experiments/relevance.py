"""Experiment 3: the six relevance functions, rho(z) and their plans on the single obstacle."""

from __future__ import annotations

import math

import numpy as np

from rcs_planner.core.relevance import RELEVANCE, relevance_numpy
from rcs_planner.tools.experiments.common import (
    PLAN_HEADERS,
    Context,
    Progress,
    closest_time,
    plan_row,
    scenario,
    write_table,
)
from rcs_planner.tools.experiments.plotting import colors, draw_obstacle, obstacle_paths, pyplot, save

TITLE = "3. Relevance functions"
#: the RCS weight of every relevance function's plan
WEIGHT = 10.0


# ----------------------------------------------------------------------------- sweep
def sweep(ctx: Context) -> dict:
    """The nominal plan, then one RCS plan per relevance function at :data:`WEIGHT`."""
    base = scenario("single_obstacle")
    samples = ctx.samples(base)
    names = list(RELEVANCE)
    planner = ctx.planner()
    progress = Progress("relevance", len(names) + 1)
    nominal = planner.plan(base.with_risk(mode="none", weight=0.0))
    rows = [plan_row(base, nominal, samples, relevance="(nominal, no penalty)", rho0=math.nan)]
    progress.step("nominal")
    plans = {}
    for name in names:
        plan = planner.plan(base.with_risk(mode="rcs", relevance=name, weight=WEIGHT))
        plans[name] = plan
        rho = relevance_numpy(name, np.array([0.0, -0.5, -1.0, -2.0]))
        rows.append(plan_row(base, plan, samples, relevance=name, rho0=float(rho[0]), rho_m1=float(rho[2]),
                             rho_m2=float(rho[3])))
        progress.step(f"{name} T={plan.travel_time:.2f}")
    return {"scene": base, "samples": samples, "names": names, "nominal": nominal, "plans": plans, "rows": rows}


# ----------------------------------------------------------------------------- figure
def plot(ctx: Context, data: dict) -> str:
    """rho(z) of each function beside its plan; returns the figure's file name."""
    plt = pyplot()
    base, names, nominal, plans = data["scene"], data["names"], data["nominal"], data["plans"]
    palette = colors(len(names), "tab10")
    fig, (ax_rho, ax_xy) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1, 1.5]})
    z = np.linspace(-4.0, 2.0, 601)
    for name, c in zip(names, palette):
        ax_rho.plot(z, relevance_numpy(name, z), color=c, label=name)
        p = plans[name]
        ax_xy.plot(p.x, p.y, color=c, label=name)
    ax_xy.plot(nominal.x, nominal.y, "k--", lw=1, label="nominal")
    ax_rho.axvline(0.0, color="k", lw=0.5)
    ax_rho.set_xlabel("constraint value z = g (g <= 0 is safe)")
    ax_rho.set_ylabel(r"$\rho(z)$")
    ax_rho.set_title(r"relevance functions ($\rho(z) = \rho(0)$ for z > 0)")
    ax_rho.legend(fontsize=8)
    ax_rho.grid(alpha=0.3)
    t_star = closest_time(base, nominal)
    obstacle_paths(ax_xy, base, max(p.travel_time for p in plans.values()))
    draw_obstacle(ax_xy, base, t_star, label=f"obstacle at t = {t_star:.1f} s")
    ax_xy.set_aspect("equal")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.set_title(rf"single obstacle, RCS with $\alpha$ = {WEIGHT:g}")
    ax_xy.legend(fontsize=8, loc="lower left")
    return save(fig, ctx.figures / "relevance_functions.png")


# ----------------------------------------------------------------------------- experiment
def run(ctx: Context) -> dict:
    """The six relevance functions: rho(z), and their plans on the single obstacle at one weight."""
    data = sweep(ctx)
    figure = plot(ctx, data)
    rows = data["rows"]
    columns = ["relevance", "rho0", "rho_m1", "rho_m2", "status", "T", "min_clearance", "P_c", "int_Sr2",
               "int_Sg2"]
    headers = {**PLAN_HEADERS, "rho0": "rho(0)", "rho_m1": "rho(-1)", "rho_m2": "rho(-2)"}
    table = write_table(ctx, "relevance_functions", rows, columns, headers)
    return {"figures": [figure], "tables": {"relevance_functions": table}, "rows": rows, "weight": WEIGHT,
            "samples": data["samples"]}


# ----------------------------------------------------------------------------- prose
def prose(h: dict) -> str:
    """The RESULTS.md text of the relevance functions, from their headline numbers."""
    rows = [r for r in h["rows"] if not r["relevance"].startswith("(")]
    nom = h["rows"][0]
    if not rows:
        return ""
    order = sorted(rows, key=lambda r: r["T"])
    ranking = ", ".join(f"{r['relevance']} {r['T']:.2f} s (P_c {r['P_c']:.3f})" for r in order)
    low = min(r["P_c"] for r in rows)
    tied = [r["relevance"] for r in rows if r["P_c"] == low]
    rho0 = {name: float(relevance_numpy(name, np.array([0.0]))[0]) for name in RELEVANCE}
    spread = max(rho0.values()) / min(rho0.values())
    text = (
        f"All six relevance functions, RCS with alpha = {h['weight']:g} on the single obstacle (nominal: "
        f"T = {nom['T']:.2f} s, P_c = {nom['P_c']:.3f}). They differ in scale as well as in shape: rho(0) is "
        + ", ".join(f"{v:.3g} for {k}" for k, v in sorted(rho0.items(), key=lambda kv: kv[1]))
        + f", so at one alpha the penalties differ by up to a factor {spread ** 2:.3g} near the obstacle (rho "
        f"enters squared). By travel time: {ranking}. The lowest P_c, {low:.3f}, is reached by "
        f"{', '.join(tied)}. "
    )
    hat = next((r for r in rows if r["relevance"] == "hat"), None)
    if hat is not None:
        text += ("The hat is zero for g <= -1, so its penalty vanishes once the plan is 1 m outside the safe "
                 "distance: " + ("its plan stops there" if abs(hat["min_clearance"] - 1.0) < 0.05 else "its plan")
                 + f" (clearance {hat['min_clearance']:.2f} m). ")
    text += (f"At this one weight, the choice of relevance function spans T = {order[0]['T']:.2f}-"
             f"{order[-1]['T']:.2f} s and P_c = {low:.3f}-{max(r['P_c'] for r in rows):.3f}.")
    return text
