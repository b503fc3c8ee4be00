"""The figures of the multi-obstacle trade-off: Pareto fronts, the paper's Fig. 8 layout (P_c and t_f
against N) and the trajectories."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from rcs_planner.tools.experiments.common import (
    METHOD_LABEL,
    METHODS,
    PAPER_ALPHAS,
    TIME_BUDGET,
    Context,
    pareto_front,
    scenario,
)
from rcs_planner.tools.experiments.plotting import colors, obstacle_paths, pyplot, save

#: (colour, marker) of each method
STYLES = {"rcs": ("tab:blue", "o"), "constraint_sensitivity": ("tab:orange", "s"), "doc": ("tab:green", "D"),
          "inflation": ("tab:purple", "^")}


def plot_pareto(ctx: Context, rows: Sequence[dict], counts: Sequence[int]) -> str:
    """P_c against t_f per N: each method's points and front, the limit, its lower bound and the budget
    plans; returns the file name."""
    plt = pyplot()
    fig_p, axes_p = plt.subplots(1 if len(counts) == 1 else 2, 1 if len(counts) == 1 else 2,
                                 figsize=(6, 4.5) if len(counts) == 1 else (12, 9), squeeze=False)
    for ax, n in zip(axes_p.ravel(), counts):
        nom = next(r for r in rows if r["N"] == n and r["method"] == "nominal")
        for method in METHODS:
            color, marker = STYLES[method]
            pts = [(r["T"], r["P_c"]) for r in rows if r["N"] == n and r["method"] == method
                   and r["status"] == "solved"]
            if not pts:
                continue
            if method == "doc":  # on top of the nominal plan: hollow and larger to stay visible
                ax.scatter(*zip(*pts), edgecolors=color, facecolors="none", marker=marker, s=90, lw=1.5)
            else:
                ax.scatter(*zip(*pts), color=color, marker=marker, alpha=0.6, s=28)
            front = pareto_front(pts + [(nom["T"], nom["P_c"])])
            ax.step(*zip(*front), where="post", color=color, label=METHOD_LABEL[method])
        lim_pts = sorted((r["T"], r["P_c"]) for r in rows if r["N"] == n and r["method"] == "limit")
        lb_pts = sorted((r["T"], r["P_c"]) for r in rows if r["N"] == n and r["method"] == "lower_bound")
        bud_pts = sorted((r["T"], r["P_c"]) for r in rows if r["N"] == n and r["method"] == "rcs_budget"
                         and r["status"] == "solved")
        if lim_pts:
            ax.plot(*zip(*([(nom["T"], nom["P_c"])] + lim_pts)), "k-", lw=1.5, marker="x",
                    label="limit (best path found)")
        if lb_pts:
            ax.plot(*zip(*lb_pts), "k--", lw=1.0, label="lower bound (no path beats it)")
        if bud_pts:
            ax.scatter(*zip(*bud_pts), color="tab:cyan", marker="P", s=60, zorder=5, label="RCS, time budget")
        ax.plot(nom["T"], nom["P_c"], "k*", ms=12, label="nominal")
        ax.axvline((1.0 + TIME_BUDGET) * nom["T"], color="k", ls=":", lw=0.8, label="+10% t_f")
        ax.set_title(f"N = {n}")
        ax.set_xlabel("travel time t_f [s]")
        ax.set_ylabel(r"$P_c$")
        ax.set_ylim(0.0, None)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig_p.suptitle("Trade-off P_c against t_f (Pareto fronts; exact P_c, obstacle speed variance 0.1)")
    fig_p.tight_layout()
    return save(fig_p, ctx.figures / "multi_obstacle_pareto.png")


def plot_trajectories(ctx: Context, plans: dict, counts: Sequence[int], weights: Sequence[float]) -> str:
    """The nominal and RCS plans per N, with the discs where the nominal plan passes them; returns the
    file name."""
    plt = pyplot()
    import matplotlib.patches as mpatches

    fig_t, axes_t = plt.subplots(len(counts), 1, figsize=(12, 3.2 * len(counts)), squeeze=False)
    rcs_colors = colors(len(weights))
    for ax, n in zip(axes_t[:, 0], counts):
        base = scenario(f"multi_n{n}")
        nominal_plan = plans[n, "nominal", 0.0]
        t_end = max(p.travel_time for k, p in plans.items() if k[0] == n)
        obstacle_paths(ax, base, t_end)
        for ob in base.obstacles:  # each disc when the nominal plan passes its x
            t_pass = float(np.interp(ob.position[0], nominal_plan.x, nominal_plan.t))
            ax.add_patch(mpatches.Circle(tuple(ob.position_at(t_pass)), base.safe_distance_of(ob),
                                         color="tab:red", alpha=0.2, lw=0))
        ax.plot(nominal_plan.x, nominal_plan.y, "k--", lw=1.2, label="nominal")
        for w, c in zip(weights, rcs_colors):
            p = plans[n, "rcs", w]
            ax.plot(p.x, p.y, color=c, label=rf"RCS $\alpha$ = {w:g}")
        ax.set_aspect("equal")
        ax.set_title(f"N = {n} (discs: nominal obstacles when the nominal plan passes them)")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig_t.tight_layout()
    return save(fig_t, ctx.figures / "multi_obstacle_trajectories.png")


def plot_by_count(ctx: Context, rows: Sequence[dict]) -> str:
    """The paper's Fig. 8 layout: P_c and t_f against N, one line per alpha; returns the file name."""
    plt = pyplot()
    fig_n, (ax_pc, ax_t) = plt.subplots(1, 2, figsize=(11, 4))
    for alpha in PAPER_ALPHAS:
        sel = [r for r in rows if r["status"] == "solved" and ((alpha == 0.0 and r["method"] == "nominal")
                                                              or (r["method"] == "rcs" and r["param"] == alpha))]
        sel.sort(key=lambda r: r["N"])
        if sel:
            ax_pc.plot([r["N"] for r in sel], [r["P_c"] for r in sel], marker="o", label=rf"$\alpha$ = {alpha:g}")
            ax_t.plot([r["N"] for r in sel], [r["T"] for r in sel], marker="o", label=rf"$\alpha$ = {alpha:g}")
    for ax, label in ((ax_pc, r"$P_c$"), (ax_t, "travel time t_f [s]")):
        ax.set_xlabel("number of obstacles N")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig_n.suptitle("Fig. 8 layout: collision probability and travel time against N")
    fig_n.tight_layout()
    return save(fig_n, ctx.figures / "multi_obstacle_by_count.png")


def plot(ctx: Context, rows: Sequence[dict], plans: dict, counts: Sequence[int], weights: Sequence[float]) -> list[str]:
    """All three figures; returns their file names in the order of RESULTS.md."""
    pareto = plot_pareto(ctx, rows, counts)
    trajectories = plot_trajectories(ctx, plans, counts, weights)
    by_count = plot_by_count(ctx, rows)
    return [pareto, by_count, trajectories]
