"""Experiment 4 (paper Fig. 4): the constraint power, g = r^lambda - d^lambda, on the single obstacle."""

from __future__ import annotations

import numpy as np

from rcs_planner.tools.experiments.common import (
    PLAN_HEADERS,
    Context,
    Progress,
    closest_time,
    plan_row,
    scenario,
    write_table,
)
from rcs_planner.tools.experiments.plotting import (
    colors,
    draw_obstacle,
    obstacle_paths,
    pyplot,
    same_limits,
    save,
    sq_history,
)

TITLE = "4. Constraint forms (paper Fig. 4)"


# ----------------------------------------------------------------------------- sweep
def sweep(ctx: Context) -> dict:
    """RCS plans of the single obstacle for each constraint power lambda and weight."""
    base = scenario("single_obstacle")
    samples = ctx.samples(base)
    powers = [1.0, 2.0] if ctx.quick else [0.5, 1.0, 2.0, 4.0]
    weights = [0.0, 10.0] if ctx.quick else [0.0, 1.0, 10.0, 100.0]
    planner = ctx.planner()
    rows, plans = [], {}
    progress = Progress("constraint_forms", len(powers) * len(weights))
    for lam in powers:
        for w in weights:
            plan = planner.plan(base.with_risk(mode="rcs", constraint_power=lam, weight=w))
            plans[lam, w] = plan
            rows.append(plan_row(base, plan, samples, constraint_power=lam, alpha=w))
            progress.step(f"lambda={lam:g} alpha={w:g} T={plan.travel_time:.2f}")
    return {"scene": base, "samples": samples, "powers": powers, "weights": weights, "rows": rows, "plans": plans}


# ----------------------------------------------------------------------------- figure
def plot(ctx: Context, data: dict) -> str:
    """Plans and S_r histories, one column per lambda; returns the figure's file name."""
    plt = pyplot()
    base, powers, weights, plans = data["scene"], data["powers"], data["weights"], data["plans"]
    palette = colors(len(weights))
    fig, axes = plt.subplots(2, len(powers), figsize=(4.2 * len(powers), 7.5), squeeze=False)
    t_max = max(p.travel_time for p in plans.values())
    t_star = closest_time(base, plans[powers[0], 0.0])
    for j, lam in enumerate(powers):
        ax_xy, ax_r = axes[0, j], axes[1, j]
        obstacle_paths(ax_xy, base, t_max)
        draw_obstacle(ax_xy, base, t_star)
        for w, c in zip(weights, palette):
            p = plans[lam, w]
            ax_xy.plot(p.x, p.y, color=c, label=rf"$\alpha$ = {w:g}")
            ax_r.semilogy(p.t, np.maximum(sq_history(p.result.S_r), 1e-12), color=c)
        ax_xy.set_aspect("equal")
        ax_xy.set_title(rf"$g = r^{{{lam:g}}} - d^{{{lam:g}}}$")
        ax_xy.set_xlabel("x [m]")
        ax_r.set_xlabel("t [s]")
        ax_r.set_title(rf"$\|S_r\|^2(t)$, $\lambda$ = {lam:g}")
        ax_r.grid(alpha=0.3)
        ax_r.set_xlim(0.0, t_max)
        ax_r.set_ylim(1e-8, None)
    same_limits(axes[0])
    axes[0, 0].set_ylabel("y [m]")
    axes[0, 0].legend(fontsize=8, loc="lower left")
    fig.suptitle("Constraint forms on the single obstacle (RCS, logistic-derivative relevance)")
    fig.tight_layout()
    return save(fig, ctx.figures / "constraint_forms.png")


# ----------------------------------------------------------------------------- experiment
def run(ctx: Context) -> dict:
    """Fig. 4: the constraint r^lambda - d^lambda <= 0 for several lambda; RCS profiles and plans."""
    data = sweep(ctx)
    figure = plot(ctx, data)
    rows = data["rows"]
    columns = ["constraint_power", "alpha", "status", "T", "min_clearance", "P_c", "int_Sr2", "int_Sg2"]
    table = write_table(ctx, "constraint_forms", rows, columns, {**PLAN_HEADERS, "constraint_power": "lambda"})
    return {"figures": [figure], "tables": {"constraint_forms": table}, "rows": rows, "samples": data["samples"]}


# ----------------------------------------------------------------------------- prose
def prose(h: dict) -> str:
    """The RESULTS.md text of the constraint forms, from their headline numbers."""
    rows = h["rows"]
    lines, failed = [], []
    for lam in sorted({r["constraint_power"] for r in rows}):
        sel = [r for r in rows if r["constraint_power"] == lam]
        bad = [r for r in sel if r["status"] != "solved"]
        if bad:
            failed.append((lam, len(bad), len(sel)))
        top = max(sel, key=lambda r: r["alpha"])
        if top["alpha"] > 0:
            lines.append(f"lambda = {lam:g}: T = {top['T']:.2f} s, clearance {top['min_clearance']:.2f} m, "
                         f"P_c = {top['P_c']:.3f}" + ("" if top["status"] == "solved" else f" ({top['status']})"))
    nominal = [r for r in rows if r["alpha"] == 0.0 and r["status"] == "solved"]
    top_weight = max(r["alpha"] for r in rows)
    tops = [r for r in rows if r["alpha"] == top_weight and r["status"] == "solved" and top_weight > 0]
    farthest = max(tops, key=lambda r: r["min_clearance"]) if tops else None
    # the forms change the plan when their clearances at the largest weight differ by 5 cm or more
    spread = (farthest["min_clearance"] - min(r["min_clearance"] for r in tops)) if tops else 0.0
    changes = spread >= 0.05
    text = (
        "With g = r^lambda - d^lambda the relevance rho(g) is taken of a quantity whose scale depends on lambda: "
        "for lambda > 1, g falls off faster with distance, so the relevance fades closer to the obstacle, while "
        "S_g = -lambda d^(lambda - 1) dd/dv grows with the distance; for lambda < 1 the opposite. "
        + ("As in the paper's Fig. 4, the form changes the desensitized path" if changes else
           "Unlike the paper's Fig. 4, the form barely changes the desensitized path")
        + f"; at the largest weight, alpha = {top_weight:g}: "
        + "; ".join(lines)
        + (f" (nominal P_c = {nominal[0]['P_c']:.3f})" if nominal else "") + ". "
        + (f"lambda = {farthest['constraint_power']:g} moves the plan farthest, {spread:.2f} m farther than the "
           "nearest form, so the weight needed for a given detour depends on lambda and Q has to be re-tuned "
           "when the constraint form changes. " if changes else "")
    )
    for lam, n_bad, n_all in failed:
        text += (f"With lambda = {lam:g}, {n_bad} of {n_all} solves did not converge (see the table for their "
                 "status; the plans shown are the solver's last iterates). ")
    return text
