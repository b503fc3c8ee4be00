"""Experiment 1 (paper Fig. 2): maps of |S_g| and |S_r| over agent positions around one moving disc."""

from __future__ import annotations

import casadi as ca
import numpy as np

from rcs_planner.core.ocp import OptimalControlProblem
from rcs_planner.core.relevance import relevance_numpy
from rcs_planner.core.sensitivity import SensitivityModel
from rcs_planner.tools.experiments.common import Context, write_table
from rcs_planner.tools.experiments.plotting import pyplot, save

TITLE = "1. Sensitivity maps (paper Fig. 2)"

#: the obstacle centre at the evaluation time, its radius, the evaluation time and the nominal speed
CENTRE, RADIUS, T_EVAL, SPEED = np.array([0.0, 1.0]), 0.6, 1.0, 0.25


def sensitivity_model_single(relevance_name: str = "logistic_derivative") -> tuple[OptimalControlProblem,
                                                                                   SensitivityModel]:
    """The core problem of one agent (x, y) and one disc moving in -y with uncertain speed v.

    The obstacle centre is ``o(t) = o0 + (0, -v) t`` (data ``o0``, ``r``), the constraint
    ``g = r - |a - o(t)|``. The agent's dynamics do not involve v, so S = 0 and
    ``S_g = dg/dv``.
    """
    ocp = OptimalControlProblem(1.0, name="sensitivity_map")
    x = ocp.state("x")
    y = ocp.state("y")
    ux = ocp.control("ux")
    uy = ocp.control("uy")
    v = ocp.parameter("speed", nominal=0.25, variance=0.1)
    o0 = ocp.data("o0", 2)
    r = ocp.data("r")
    ocp.set_der(x, ux)
    ocp.set_der(y, uy)
    ocp.set_initial(x, 0.0)
    ocp.set_initial(y, 0.0)
    ocp.add_terminal_cost(ocp.T)
    centre = o0 + ca.vertcat(0.0, -v) * ocp.t
    ocp.add_path_constraint(r - ca.sqrt(ca.sumsqr(ca.vertcat(x, y) - centre) + 1e-12), name="obstacle")
    return ocp, SensitivityModel(ocp.finalize(), "rcs", relevance_name)


# ----------------------------------------------------------------------------- sweep
def sweep(ctx: Context) -> dict:
    """|S_g| and |S_r| on the mesh, checked against the closed form; the decay with the clearance."""
    centre, radius, t_eval, speed = CENTRE, RADIUS, T_EVAL, SPEED
    n = 60 if ctx.quick else 240  # even: no mesh node on the centre
    xs = np.linspace(-4.0, 4.0, n)
    ys = np.linspace(-3.0, 5.0, n)
    X, Y = np.meshgrid(xs, ys)
    _, model = sensitivity_model_single()
    assert model.n_sens == 0, "the agent's state must not depend on the obstacle speed"
    z = np.vstack([X.ravel(), Y.ravel()])
    d = np.concatenate([centre + np.array([0.0, speed * t_eval]), [radius]])  # o0 so that o(t_eval) = centre
    S, Sg, Sr = model.histories.map(z.shape[1])(z, speed, t_eval, d)
    g = np.asarray(model.path.map(z.shape[1])(z, speed, t_eval, d)).reshape(X.shape)
    Sg = np.asarray(Sg).reshape(X.shape)
    Sr = np.asarray(Sr).reshape(X.shape)
    assert np.asarray(S).size == 0 or np.all(np.asarray(S) == 0.0)
    dist = np.hypot(X - centre[0], Y - centre[1])
    closed = -(Y - centre[1]) * t_eval / dist
    closed_error = float(np.max(np.abs(Sg - closed)))
    assert closed_error < 1e-9, f"S_g differs from -(y_a - y_o) t / d by {closed_error}"
    rho = relevance_numpy("logistic_derivative", g)
    relevance_error = float(np.max(np.abs(Sr - rho * Sg)))
    assert relevance_error < 1e-12
    abs_g, abs_r = np.abs(Sg), np.abs(Sr)
    ratio = float(np.max(abs_r / np.maximum(abs_g, 1e-300)))
    clearance = dist - radius
    decay = []
    for c in [0.0, 0.5, 1.0, 2.0, 3.0]:
        mask = clearance >= c
        decay.append({"clearance_at_least": c, "max_abs_Sg": float(abs_g[mask].max()),
                      "max_abs_Sr": float(abs_r[mask].max())})
    return {"n": n, "X": X, "Y": Y, "abs_g": abs_g, "abs_r": abs_r, "ratio": ratio, "decay": decay,
            "outside": clearance >= 0.0, "closed_error": closed_error, "relevance_error": relevance_error}


# ----------------------------------------------------------------------------- figure
def plot(ctx: Context, data: dict) -> str:
    """The two maps side by side; returns the figure's file name."""
    plt = pyplot()
    import matplotlib.patches as mpatches

    centre, radius, t_eval = CENTRE, RADIUS, T_EVAL
    X, Y = data["X"], data["Y"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), sharey=True)
    for ax, values, title in ((axes[0], data["abs_g"], r"$|S_g| = |\partial g/\partial v|$"),
                              (axes[1], data["abs_r"], r"$|S_r| = \rho(g)\,|S_g|$ (logistic derivative)")):
        mesh = ax.pcolormesh(X, Y, values, shading="auto", cmap="magma")
        fig.colorbar(mesh, ax=ax, shrink=0.9)
        ax.add_patch(mpatches.Circle(tuple(centre), radius, fill=False, ec="cyan", lw=1.5))
        ax.annotate("", xy=(centre[0], centre[1] - 0.9), xytext=tuple(centre),
                    arrowprops={"arrowstyle": "->", "color": "cyan"})
        ax.set_title(title)
        ax.set_xlabel("agent x [m]")
        ax.set_aspect("equal")
    axes[0].set_ylabel("agent y [m]")
    fig.suptitle(f"Constraint sensitivity to the obstacle speed at t = {t_eval:g} s "
                 f"(obstacle at (0, 1), r = {radius}, moving in -y)")
    return save(fig, ctx.figures / "sensitivity_map.png")


# ----------------------------------------------------------------------------- experiment
def run(ctx: Context) -> dict:
    """Fig. 2: |S_g| and |S_r| over agent positions, obstacle at (0, 1) at t = 1, r = 0.6."""
    data = sweep(ctx)
    figure = plot(ctx, data)
    decay = data["decay"]
    table = write_table(ctx, "sensitivity_map", decay,
                        headers={"clearance_at_least": "clearance >= [m]", "max_abs_Sg": "max |S_g|",
                                 "max_abs_Sr": "max |S_r|"})
    abs_g, abs_r, outside, n = data["abs_g"], data["abs_r"], data["outside"], data["n"]
    return {
        "figures": [figure],
        "tables": {"sensitivity_map": table},
        "mesh": [n, n],
        "max_abs_Sg": float(abs_g.max()),
        "max_abs_Sg_outside": float(abs_g[outside].max()),
        "max_abs_Sr": float(abs_r.max()),
        "max_abs_Sr_outside": float(abs_r[outside].max()),
        "max_ratio_Sr_Sg": data["ratio"],
        "closed_form_error": data["closed_error"],
        "relevance_error": data["relevance_error"],
        "decay": decay,
    }


# ----------------------------------------------------------------------------- prose
def prose(h: dict) -> str:
    """The RESULTS.md text of the sensitivity maps, from their headline numbers."""
    rho0 = float(relevance_numpy("logistic_derivative", np.array([0.0]))[0])
    d = {row["clearance_at_least"]: row for row in h["decay"]}
    cuts = [c for c in (1.0, 2.0, 3.0) if c in d]
    sg = ", ".join(f"{d[c]['max_abs_Sg']:.2f} beyond {c:g} m" for c in cuts)
    sr = ", ".join(f"{d[c]['max_abs_Sr']:.3f} beyond {c:g} m" for c in cuts)
    # fades: each cut's largest value below 90% of the one before
    sg_fades = any(d[b]["max_abs_Sg"] < 0.9 * d[a]["max_abs_Sg"] for a, b in zip(cuts, cuts[1:]))
    sr_fades = all(d[b]["max_abs_Sr"] < 0.9 * d[a]["max_abs_Sr"] for a, b in zip(cuts, cuts[1:]))
    return (
        f"Both maps come from the core's `SensitivityModel` (mesh {h['mesh'][0]} x {h['mesh'][1]}); S_g agrees "
        f"with the closed form -(y_a - y_o) t / d to {h['closed_form_error']:.1e} and S_r with rho(g) S_g to "
        f"{h['relevance_error']:.0e}. |S_g| = t |sin(bearing)| "
        f"depends only on the direction from the obstacle, largest above and below it (along its uncertain "
        f"motion) and zero level with it, and it {'fades' if sg_fades else 'does not fade'} with distance: its "
        f"largest value is {sg} of clearance (peak "
        f"{h['max_abs_Sg']:.2f}). |S_r| has the same two lobes but "
        + ("fades with the clearance, with the logistic derivative's slow tail" if sr_fades else
           "does not fade steadily with the clearance")
        + f": {sr} (peak {h['max_abs_Sr']:.3f}). The largest ratio "
        f"|S_r| / |S_g| on the mesh is {h['max_ratio_Sr_Sg']:.4f}"
        + (f", which is rho(0) = {rho0:.4f}, the value the piecewise rule holds rho at inside the disc."
           if abs(h["max_ratio_Sr_Sg"] - rho0) < 1e-3 else f" (rho(0) = {rho0:.4f}).")
    )
