"""Experiment 5 (paper Fig. 6): the car crossing the track of a train with uncertain speed."""

from __future__ import annotations

import math

import numpy as np

from rcs_planner.planning.plan import Plan
from rcs_planner.planning.scene import Scene
from rcs_planner.tools.experiments.common import (
    PLAN_HEADERS,
    Context,
    Progress,
    pc_basis,
    pct,
    plan_row,
    scenario,
    select_rows,
    span,
    write_table,
)
from rcs_planner.tools.experiments.plotting import colors, pyplot, save

TITLE = "5. Car vs train (paper Fig. 6)"
#: (penalty mode, constraint form) of each sweep
VARIANTS = (("rcs", "track"), ("constraint_sensitivity", "track"), ("rcs", "distance"))


def crossing_distance(scene: Scene, plan: Plan) -> float:
    """Smallest distance between the car and the nominal train centre while the car is on the track."""
    ob = scene.obstacles[0]
    t = np.linspace(0.0, plan.travel_time, 20001)
    pos = plan.position_at(t)
    train = ob.position_at(t)
    on = np.abs(pos[:, 0] - train[:, 0]) <= ob.track_half_width
    if not on.any():
        return math.nan
    return float(np.min(np.hypot(*(pos[on] - train[on]).T)))


# ----------------------------------------------------------------------------- sweep
def sweep(ctx: Context) -> dict:
    """Plans of the car over the weights for each (penalty, constraint form) variant."""
    base = scenario("car_vs_train")
    samples = ctx.samples(base)
    weights = [0.0, 10.0] if ctx.quick else [0.0, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0]
    rows, plans = [], {}
    progress = Progress("car_vs_train", len(VARIANTS) * len(weights))
    for mode, form in VARIANTS:
        planner = ctx.planner(constraint_form=form)
        for w in weights:
            plan = planner.plan(base.with_risk(mode=mode, weight=w))
            plans[mode, form, w] = plan
            dcross = crossing_distance(base, plan)
            rows.append(plan_row(base, plan, samples, mode=mode, constraint=form, alpha=w,
                                 crossing_distance=dcross, crossing_margin=dcross - base.safe_distance))
            progress.step(f"{mode}/{form} alpha={w:g} T={plan.travel_time:.2f}")
    return {"scene": base, "samples": samples, "weights": weights, "rows": rows, "plans": plans}


# ----------------------------------------------------------------------------- figure
def plot(ctx: Context, data: dict) -> str:
    """Track indicator, car speed, P_c and crossing distance against the weight; returns the file name."""
    plt = pyplot()
    base, samples, weights, rows, plans = (data["scene"], data["samples"], data["weights"], data["rows"],
                                           data["plans"])
    ob = base.obstacles[0]
    gamma = base.risk.super_gaussian_order
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    ax_ind, ax_u, ax_pc, ax_m = axes.ravel()
    xo, w_half = ob.position[0], ob.track_half_width
    xx = np.linspace(xo - 3 * w_half, xo + 3 * w_half, 1201)
    for g_show, style in ((gamma, "-"), (4.0, ":"), (2.0, ":")):
        ax_ind.plot(xx, np.exp(-np.abs((xx - xo) / w_half) ** g_show), style,
                    label=rf"super-Gaussian $\gamma$ = {g_show:g}", lw=2 if g_show == gamma else 1)
    ax_ind.plot(xx, (np.abs(xx - xo) <= w_half).astype(float), "k--", label="boxcar (track)")
    ax_ind.set_xlabel("car x [m]")
    ax_ind.set_title(r"track indicator $\exp(-((x - x_o)/w)^\gamma)$")
    ax_ind.legend(fontsize=8)
    for w, c in zip(weights, colors(len(weights))):
        p = plans["rcs", "track", w]
        ax_u.step(p.t, p.speed, where="post", color=c, label=rf"$\alpha$ = {w:g}")
    ax_u.set_xlabel("t [s]")
    ax_u.set_ylabel("u = car speed [m/s]")
    ax_u.set_title("control u(t), RCS with the track constraint")
    ax_u.legend(fontsize=8)
    ax_u.grid(alpha=0.3)
    markers = {"rcs/track": "o-", "constraint_sensitivity/track": "s--", "rcs/distance": "^:"}
    for mode, form in VARIANTS:
        key = f"{mode}/{form}"
        sel = [r for r in rows if r["mode"] == mode and r["constraint"] == form]
        a = [r["alpha"] for r in sel]
        ax_pc.plot(a, [r["P_c"] for r in sel], markers[key], label=key)
        ax_m.plot(a, [r["crossing_distance"] for r in sel], markers[key], label=key)
    ax_m.axhline(base.safe_distance, color="tab:red", lw=0.8, label=f"safe distance {base.safe_distance:g} m")
    for ax, label in ((ax_pc, r"$P_c$"), (ax_m, "nominal car-train distance on the track [m]")):
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_xlim(left=0.0)
        ax.set_xlabel(r"$\alpha$ (Q = $\alpha$ I)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax_pc.set_title(f"collision probability ({pc_basis(base, samples)})")
    ax_m.set_title("margin at the crossing")
    fig.suptitle(f"Car vs train (gamma = {gamma:g}, v_max = {base.agent.max_speed:g} m/s)")
    fig.tight_layout()
    return save(fig, ctx.figures / "car_vs_train.png")


# ----------------------------------------------------------------------------- experiment
def run(ctx: Context) -> dict:
    """Fig. 6: the car crossing the track; super-Gaussian indicator, u(t), P_c and crossing margin vs Q."""
    data = sweep(ctx)
    figure = plot(ctx, data)
    base, rows = data["scene"], data["rows"]
    columns = ["mode", "constraint", "alpha", "status", "T", "P_c", "crossing_distance", "crossing_margin",
               "int_Sr2", "int_Sg2"]
    headers = {**PLAN_HEADERS, "crossing_distance": "distance on track [m]", "crossing_margin": "margin [m]"}
    table = write_table(ctx, "car_vs_train", rows, columns, headers)
    return {"figures": [figure], "tables": {"car_vs_train": table}, "rows": rows, "samples": data["samples"],
            "P_c_basis": pc_basis(data["scene"], data["samples"]),
            "gamma": base.risk.super_gaussian_order, "v_max": base.agent.max_speed}


# ----------------------------------------------------------------------------- prose
def prose(h: dict) -> str:
    """The RESULTS.md text of the car vs train, from its headline numbers."""
    nom = select_rows(h, mode="rcs", constraint="track", alpha=0.0)
    if not nom:
        return ""
    nom = nom[0]
    rcs = [r for r in select_rows(h, mode="rcs", constraint="track") if r["alpha"] > 0]
    cs = [r for r in select_rows(h, mode="constraint_sensitivity", constraint="track") if r["alpha"] > 0]
    dist = [r for r in select_rows(h, mode="rcs", constraint="distance") if r["alpha"] > 0]
    text = (
        f"Super-Gaussian track indicator with gamma = {h['gamma']:g}, v_max = {h['v_max']:g} m/s. The nominal "
        f"car drives through (T = {nom['T']:.2f} s) and crosses {nom['crossing_distance']:.3f} m "
        f"from the nominal train centre, P_c = {nom['P_c']:.3f}. "
    )
    if rcs:
        best = min(rcs, key=lambda r: r["P_c"])
        waits = [r for r in rcs if r["T"] > 1.5 * nom["T"]]
        text += (
            ("With RCS the car slows down and lets the train pass: " if best in waits else "With RCS ")
            + f"the lowest P_c is {best['P_c']:.3f} at alpha = "
            f"{best['alpha']:g} (T = {best['T']:.2f} s, crossing {best['crossing_distance']:.2f} m from the "
            f"train, {pct(1 - best['P_c'] / nom['P_c'])} below nominal; compare the paper's Fig. 6). "
        )
        first = min(waits, key=lambda r: r["alpha"]) if waits else None
        goes = [r for r in rcs if first is None or r["alpha"] < first["alpha"]]
        # abrupt: every weight from the first that waits also waits
        abrupt = first is not None and all(r in waits for r in rcs if r["alpha"] >= first["alpha"])
        if abrupt and goes:
            text += (f"The switch is abrupt: for alpha < {first['alpha']:g} the car still goes first (T at most "
                     f"{max(r['T'] for r in goes):.2f} s), from alpha = {first['alpha']:g} on it waits "
                     f"(T >= {min(r['T'] for r in waits):.2f} s). ")
        elif first is not None and goes:
            text += ("The car waits (T more than 1.5 times nominal) for alpha = "
                     + ", ".join(f"{r['alpha']:g}" for r in sorted(waits, key=lambda r: r["alpha"]))
                     + " and goes first for the other weights. ")
    if cs:
        barely = all(abs(r["T"] - nom["T"]) < 0.05 * nom["T"] and r["P_c"] > 0.9 * nom["P_c"] for r in cs)
        text += (f"The naive penalty with the track constraint {'barely changes' if barely else 'changes'} the plan "
                 f"(T {span([r['T'] for r in cs], 2)} s, P_c {span([r['P_c'] for r in cs])}). ")
    if dist:
        same = all(abs(r["T"] - nom["T"]) < 1e-3 for r in dist)
        text += (
            "With the plain distance constraint r - d <= 0 and RCS, "
            + ("every weight up to alpha = " + f"{max(r['alpha'] for r in dist):g} gives the nominal plan "
               f"(P_c {span([r['P_c'] for r in dist])}): no "
               "desensitization, as the paper states." if same else
               f"the plans reach T = {max(r['T'] for r in dist):.2f} s and P_c down to "
               f"{min(r['P_c'] for r in dist):.3f}, unlike the paper's finding of no desensitization.")
        )
    return text
