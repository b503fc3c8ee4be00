"""Experiment 2 (paper Fig. 3): the single obstacle for several weights, RCS against the naive
constraint-sensitivity penalty and DOC."""

from __future__ import annotations

from rcs_planner.tools.experiments.common import (
    PLAN_HEADERS,
    TOUCHING_M,
    Context,
    Progress,
    closest_time,
    metres,
    pc_basis,
    pct,
    plan_row,
    same_as_nominal,
    scenario,
    select_rows,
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

TITLE = "2. Single obstacle (paper Fig. 3)"
MODES = ("rcs", "constraint_sensitivity")


# ----------------------------------------------------------------------------- sweep
def sweep(ctx: Context) -> dict:
    """Plans of the single obstacle over the weights for each penalty, and DOC at a few weights."""
    base = scenario("single_obstacle")
    samples = ctx.samples(base)
    weights = [0.0, 10.0] if ctx.quick else [0.0, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0]
    doc_weights = [10.0] if ctx.quick else [1.0, 10.0, 100.0]
    planner = ctx.planner()
    rows, plans = [], {}
    progress = Progress("single_obstacle", len(weights) * len(MODES) + len(doc_weights))
    for mode in MODES:
        for w in weights:
            plan = planner.plan(base.with_risk(mode=mode, weight=w))
            plans[mode, w] = plan
            rows.append(plan_row(base, plan, samples, mode=mode, alpha=w))
            progress.step(f"{mode} alpha={w:g} T={plan.travel_time:.2f}")
    for w in doc_weights:
        plan = planner.plan(base.with_risk(mode="doc", weight=w))
        rows.append(plan_row(base, plan, samples, mode="doc", alpha=w))
        progress.step(f"doc alpha={w:g} T={plan.travel_time:.2f}")
    return {"scene": base, "samples": samples, "weights": weights, "rows": rows, "plans": plans}


# ----------------------------------------------------------------------------- figure
def plot(ctx: Context, data: dict) -> str:
    """Trajectories and S_r, S_g histories, one row of panels per penalty; returns the file name."""
    plt = pyplot()
    base, weights, plans = data["scene"], data["weights"], data["plans"]
    nominal = plans["rcs", 0.0]
    t_star = closest_time(base, nominal)
    palette = colors(len(weights))
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    t_max = max(p.travel_time for p in plans.values())
    for i, mode in enumerate(MODES):
        ax_xy, ax_r, ax_g = axes[i]
        obstacle_paths(ax_xy, base, t_max)
        draw_obstacle(ax_xy, base, t_star, label=f"obstacle at t = {t_star:.1f} s")
        for w, c in zip(weights, palette):
            p = plans[mode, w]
            ax_xy.plot(p.x, p.y, color=c, label=rf"$\alpha$ = {w:g}")
            ax_xy.plot(*p.position_at(t_star), "o", color=c, ms=4)
            ax_r.plot(p.t, sq_history(p.result.S_r), color=c)
            ax_g.plot(p.t, sq_history(p.result.S_g), color=c)
        ax_xy.set_aspect("equal")
        ax_xy.set_xlabel("x [m]")
        ax_xy.set_ylabel("y [m]")
        ax_xy.set_title(f"{mode}: trajectories (dots: agent at t = {t_star:.1f} s)")
        ax_r.set_title(rf"{mode}: $\|S_r\|^2(t)$")
        ax_g.set_title(rf"{mode}: $\|S_g\|^2(t)$")
        for ax in (ax_r, ax_g):
            ax.set_xlabel("t [s]")
            ax.grid(alpha=0.3)
        ax_xy.legend(fontsize=7, loc="lower left")
    same_limits(axes[:, 0])
    for j in (1, 2):  # the same axes for both modes
        lo = min(axes[0, j].get_ylim()[0], axes[1, j].get_ylim()[0])
        hi = max(axes[0, j].get_ylim()[1], axes[1, j].get_ylim()[1])
        for i in (0, 1):
            axes[i, j].set_ylim(lo, hi)
            axes[i, j].set_xlim(0.0, t_max)
    fig.suptitle("Single obstacle: RCS penalty (top) and the naive constraint-sensitivity penalty (bottom)")
    fig.tight_layout()
    return save(fig, ctx.figures / "single_obstacle.png")


# ----------------------------------------------------------------------------- experiment
def run(ctx: Context) -> dict:
    """Fig. 3: trajectories and sensitivity histories for several Q, RCS against the naive penalty."""
    data = sweep(ctx)
    figure = plot(ctx, data)
    rows = data["rows"]
    columns = ["mode", "alpha", "status", "T", "min_clearance", "P_c", "int_Sr2", "int_Sg2", "solve_s"]
    table = write_table(ctx, "single_obstacle", rows, columns, PLAN_HEADERS)
    return {"figures": [figure], "tables": {"single_obstacle": table}, "rows": rows, "samples": data["samples"],
            "P_c_basis": pc_basis(data["scene"], data["samples"]),
            "nominal": rows[0]}


# ----------------------------------------------------------------------------- prose
def _clearance_trend(nom: dict, rcs: list[dict]) -> str:
    """Whether the RCS plans' clearance grows with the weight (nominal first), as a sentence without its
    full stop: steadily (within 1 mm), or only at the largest weights, with the weights where it falls."""
    rows = sorted(rcs, key=lambda r: r["alpha"])
    last = rows[-1]
    falls = [b["alpha"] for a, b in zip([nom, *rows], rows) if b["min_clearance"] < a["min_clearance"] - 1e-3]
    if not falls:
        return ("With the RCS penalty the plan moves away from the obstacle as Q grows, as in the paper's "
                f"Fig. 3 (clearance {last['min_clearance']:.2f} m at alpha = {last['alpha']:g})")
    return ("With the RCS penalty the largest weights keep the plan away from the obstacle, as in the "
            f"paper's Fig. 3 (clearance {last['min_clearance']:.2f} m at alpha = {last['alpha']:g}), but the "
            "clearance does not grow steadily with Q: it falls at alpha = " + ", ".join(f"{a:g}" for a in falls))


def prose(h: dict) -> str:
    """The RESULTS.md text of the single obstacle, from its headline numbers."""
    nom = h["nominal"]
    rcs = [r for r in select_rows(h, mode="rcs") if r["alpha"] > 0]
    cs = [r for r in select_rows(h, mode="constraint_sensitivity") if r["alpha"] > 0]
    doc = select_rows(h, mode="doc")
    if not rcs or not cs:
        return "Quick run: too few weights for a comparison."
    best = min(rcs, key=lambda r: r["P_c"])
    rcs_low = [r for r in rcs if r["min_clearance"] < TOUCHING_M]
    cs_best = min(cs, key=lambda r: r["P_c"])
    cs_max = max(cs, key=lambda r: r["alpha"])
    doc_same = all(same_as_nominal(r, nom) for r in doc)
    text = (
        f"The nominal time-optimal path (alpha = 0) is the straight line, T = {nom['T']:.2f} s, passing "
        f"{nom['min_clearance']:.3f} m outside the safe distance, with P_c = {nom['P_c']:.3f} "
        f"({h.get('P_c_basis', str(h['samples']) + ' samples')}). {_clearance_trend(nom, rcs)}. "
        f"The lowest P_c is {best['P_c']:.3f} at alpha = {best['alpha']:g} "
        f"(T = {best['T']:.2f} s, clearance {best['min_clearance']:.2f} m, "
        f"{pct(1 - best['P_c'] / nom['P_c'])} below nominal), and int S_r^2 drops from {nom['int_Sr2']:.3f} to "
        f"{min(r['int_Sr2'] for r in rcs):.3g}. "
    )
    if rcs_low:
        small = ", ".join(f"{r['alpha']:g}" for r in rcs_low)
        text += (
            f"The change is not gradual: for alpha = {small} the plan stays next to the straight line and touches "
            f"the constraint (clearance {metres(min(r['min_clearance'] for r in rcs_low))} m, P_c "
            f"{min(r['P_c'] for r in rcs_low):.3f}-{max(r['P_c'] for r in rcs_low):.3f}); its int S_r^2 "
            f"({min(r['int_Sr2'] for r in rcs_low):.2f}-{max(r['int_Sr2'] for r in rcs_low):.2f}) is "
            + ("lower than nominal although the plan does not keep away. "
               if max(r["int_Sr2"] for r in rcs_low) < nom["int_Sr2"] else "not lower than nominal. ")
        )
        wide = [r for r in rcs if r["alpha"] > max(x["alpha"] for x in rcs_low)]
        if wide and all(r["min_clearance"] >= TOUCHING_M for r in wide):
            text += (f"Every larger weight detours: clearance {min(r['min_clearance'] for r in wide):.2f}-"
                     f"{max(r['min_clearance'] for r in wide):.2f} m. ")
    cs_clear = max(r["min_clearance"] for r in cs)
    cs_sorted = sorted(cs, key=lambda r: r["alpha"])
    levels = len(cs_sorted) > 1 and abs(cs_sorted[-1]["T"] - cs_sorted[-2]["T"]) < 0.01 * cs_sorted[-1]["T"]
    cs_gain = 1 - cs_best["P_c"] / nom["P_c"]
    rcs_gain = 1 - best["P_c"] / nom["P_c"]
    text += (
        "The naive penalty on S_g: since |S_g| = t |sin(bearing)| does not shrink with distance, moving away does "
        "not reduce it; "
        + (f"the plan stays on the constraint boundary (clearance at most {metres(cs_clear)} m for every weight), "
           if cs_clear < TOUCHING_M else f"its clearance reaches {cs_clear:.2f} m, ")
        + f"its T {'levels off' if levels else 'rises'} at {cs_max['T']:.2f} s "
        f"for alpha = {cs_max['alpha']:g}, int S_g^2 falls from {nom['int_Sg2']:.1f} to "
        f"{min(r['int_Sg2'] for r in cs):.1f}, and its best P_c is {cs_best['P_c']:.3f} "
        f"({pct(cs_gain)} below nominal, against {pct(rcs_gain)} for RCS). "
        + ("That agrees with the paper, which says this penalty cannot obtain conservative trajectories. "
           if cs_clear < TOUCHING_M and cs_gain < 0.5 * rcs_gain else
           "Here it does move the plan away; see the table for how far. ")
    )
    if doc:
        text += ("DOC (penalising S itself) gives exactly the nominal plan: the agent's dynamics do not involve "
                 "the obstacle speed, so S = 0." if doc_same else
                 "DOC (penalising S) should give the nominal plan here since S = 0; see the table for the "
                 "differences found.")
    return text
