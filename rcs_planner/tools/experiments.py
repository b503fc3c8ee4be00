"""The paper's experiments, rerun on the reference scenarios: figures, tables and RESULTS.md.

``rcs-experiments [--out DIR] [--only NAME ...] [--quick]`` runs the experiments of
:data:`EXPERIMENTS` (all by default) and writes, under ``DIR`` (default ``docs``):

- ``figures/*.png``: the figures;
- ``results/*.csv`` and ``results/*.md``: the tables, ``results/*.json``: each
  experiment's headline numbers, settings and run time;
- ``RESULTS.md``: figures, tables and a comparison with the paper, generated from every
  ``results/*.json`` present (so ``--only`` refreshes one section and keeps the others).

``--quick`` runs reduced sweeps (fewer weights, obstacles and Monte Carlo samples) for a
smoke test; its numbers are not the reported ones.

Every collision probability P_c here is the Monte Carlo figure of the scenario schema
(:func:`rcs_planner.planning.planner.plan_risk`) evaluated in the scene as given in its file, so
a plan made with an inflated safe distance is scored with the original one.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence, TextIO

import casadi as ca
import numpy as np

from rcs_planner.core.ocp import OptimalControlProblem
from rcs_planner.core.relevance import RELEVANCE, relevance_numpy
from rcs_planner.core.sensitivity import SensitivityModel
from rcs_planner.core.solver import squared_norms
from rcs_planner.planning.budget import plan_within_budget
from rcs_planner.planning.exact_risk import risk_limit
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import PlannerSettings, ScenePlanner, plan_risk
from rcs_planner.planning.risk import plan_min_clearance
from rcs_planner.planning.scene import (
    Agent,
    MonteCarloConfig,
    Obstacle,
    RiskConfig,
    Scene,
    SceneError,
    load_scene,
    scenario_dir,
)

#: Monte Carlo samples of a quick run (a full run uses each scenario's own count)
QUICK_SAMPLES = 200
#: initial guesses per cold plan on the single obstacle and the car (cheap problems)
SINGLE_MAX_STARTS = 8
#: initial guesses per cold plan in the multi-obstacle sweeps (on the reference scenes 8
#: gave the same plans as 4 at two to three times the time)
MULTI_MAX_STARTS = 4
#: allowed travel-time increase over the nominal plan for the headline P_c reduction
TIME_BUDGET = 0.10
#: the P_c reduction the paper reports for N = 2 and 3 within that budget
PAPER_REDUCTION = 0.95
#: time budgets (factors of the nominal travel time) of the budget plans and the risk limit
BUDGET_FACTORS = (1.05, 1.1, 1.2, 1.3)
#: the weights of the paper's Fig. 8 (0: the nominal plan)
PAPER_ALPHAS = (0.0, 0.1, 0.33, 1.0)


# ----------------------------------------------------------------------------- plumbing
class Progress:
    """A text progress bar on a stream (stderr by default), redrawn in place on a terminal.

    On a stream that is not a terminal (a log file) each step prints one line.
    """

    def __init__(self, label: str, total: int, stream: TextIO | None = None, width: int = 24) -> None:
        self.label = label
        self.total = max(int(total), 1)
        self.count = 0
        self.width = width
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.perf_counter()

    def step(self, detail: str = "") -> None:
        """Advance by one and redraw, with a short description of the finished step."""
        self.count = min(self.count + 1, self.total)
        filled = round(self.width * self.count / self.total)
        bar = "#" * filled + "-" * (self.width - filled)
        elapsed = time.perf_counter() - self.start
        text = f"{self.label} [{bar}] {self.count}/{self.total} {elapsed:6.1f}s {detail}"
        if self.tty:
            self.stream.write("\r\033[K" + text)
            if self.count == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(text.rstrip() + "\n")
        self.stream.flush()


@dataclass
class Context:
    """Where an experiment writes, how thorough it is, and the planners it shares."""

    out: Path
    quick: bool = False
    _planners: dict = field(default_factory=dict, repr=False)

    @property
    def figures(self) -> Path:
        """Folder of the figures (created)."""
        path = self.out / "figures"
        path.mkdir(parents=True, exist_ok=True)
        return path

    @property
    def results(self) -> Path:
        """Folder of the tables and headline numbers (created)."""
        path = self.out / "results"
        path.mkdir(parents=True, exist_ok=True)
        return path

    def planner(self, **settings: Any) -> ScenePlanner:
        """A ScenePlanner with these PlannerSettings, shared so that its NLPs are built once.

        The Monte Carlo check of the planner is off: the experiments score each plan
        themselves, in the scene it is evaluated in.
        """
        settings.setdefault("monte_carlo", False)
        settings.setdefault("max_starts", SINGLE_MAX_STARTS)
        key = tuple(sorted(settings.items()))
        if key not in self._planners:
            self._planners[key] = ScenePlanner(PlannerSettings(**settings))
        return self._planners[key]

    def samples(self, scene: Scene) -> int:
        """Monte Carlo samples for ``scene``: the file's count, fewer in a quick run."""
        return min(QUICK_SAMPLES, scene.monte_carlo.samples) if self.quick else scene.monte_carlo.samples


def scenario(name: str) -> Scene:
    """A reference scenario by name (``single_obstacle``, ``multi_n3``, ...)."""
    return load_scene(scenario_dir() / f"{name}.yaml")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> str:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    _pyplot().close(fig)
    return path.name


def _colors(n: int, cmap: str = "viridis") -> list:
    import matplotlib

    colormap = matplotlib.colormaps[cmap]
    return [colormap(0.9 * i / max(n - 1, 1)) for i in range(n)]


def _fmt(value: Any, digits: int = 3) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if math.isnan(value):
            return "-"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        if value != 0.0 and (abs(value) >= 1e4 or abs(value) < 10 ** (-digits)):
            return f"{value:.{digits}g}"
        return f"{value:.{digits}f}"
    return str(value)


def write_table(ctx: Context, name: str, rows: Sequence[dict], columns: Sequence[str] | None = None,
                headers: dict | None = None) -> str:
    """Write ``rows`` as results/NAME.csv (full precision) and results/NAME.md; return the markdown."""
    columns = list(columns or (rows[0].keys() if rows else []))
    headers = headers or {}
    with open(ctx.results / f"{name}.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({c: row.get(c, "") for c in columns})
    lines = ["| " + " | ".join(headers.get(c, c) for c in columns) + " |",
             "|" + "|".join("---" for _ in columns) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(_fmt(row.get(c, "")) for c in columns) + " |")
    text = "\n".join(lines) + "\n"
    (ctx.results / f"{name}.md").write_text(text)
    return text


def _sq_history(values: np.ndarray) -> np.ndarray:
    """Sum of squares over (constraints, parameters) at each knot of a (K, ng, np) history."""
    return squared_norms(values)


def plan_row(scene: Scene, plan: Plan, samples: int, **labels: Any) -> dict:
    """Headline figures of one plan, with P_c and clearance evaluated in ``scene``."""
    res = plan.result
    return {
        **labels,
        "status": plan.status.value,
        "T": float(plan.travel_time),
        "min_clearance": float(plan_min_clearance(scene, plan)) if scene.obstacles else math.inf,
        "P_c": float(plan_risk(scene, plan, samples=samples)),
        "int_Sr2": res.penalty_integral("S_r") if res is not None else math.nan,
        "int_Sg2": res.penalty_integral("S_g") if res is not None else math.nan,
        "solve_s": float(plan.solve_time),
        "starts": int(plan.starts),
    }


_PLAN_HEADERS = {
    "alpha": "alpha", "T": "T [s]", "min_clearance": "min clearance [m]", "P_c": "P_c",
    "int_Sr2": "int S_r^2 dt", "int_Sg2": "int S_g^2 dt", "solve_s": "solve [s]",
}


def _draw_obstacle(ax, scene: Scene, t: float, *, alpha: float = 0.25, label: str | None = None) -> None:
    import matplotlib.patches as mpatches

    for i, ob in enumerate(scene.obstacles):
        c = ob.position_at(t)
        ax.add_patch(mpatches.Circle(tuple(c), scene.safe_distance_of(ob), color="tab:red", alpha=alpha, lw=0,
                                     label=label if i == 0 else None))


def _obstacle_paths(ax, scene: Scene, t_end: float) -> None:
    for ob in scene.obstacles:
        a, b = ob.position_at(0.0), ob.position_at(t_end)
        ax.annotate("", xy=tuple(b), xytext=tuple(a),
                    arrowprops={"arrowstyle": "->", "color": "tab:red", "alpha": 0.5, "ls": "--"})


def _same_limits(axes) -> None:
    """Give all ``axes`` the union of their data limits (equal-aspect panels then match in size)."""
    axes = list(axes)
    xs = [ax.get_xlim() for ax in axes]
    ys = [ax.get_ylim() for ax in axes]
    for ax in axes:
        ax.set_xlim(min(x[0] for x in xs), max(x[1] for x in xs))
        ax.set_ylim(min(y[0] for y in ys), max(y[1] for y in ys))


def _closest_time(scene: Scene, plan: Plan) -> float:
    """Time of the plan's closest approach to any nominal obstacle, less its safe distance."""
    return plan.closest_approach_time(scene.obstacles, [scene.safe_distance_of(o) for o in scene.obstacles], 2001)


# ----------------------------------------------------------------------------- 1. sensitivity maps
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


def sensitivity_map(ctx: Context) -> dict:
    """Fig. 2: |S_g| and |S_r| over agent positions, obstacle at (0, 1) at t = 1, r = 0.6."""
    plt = _pyplot()
    import matplotlib.patches as mpatches

    centre, radius, t_eval, speed = np.array([0.0, 1.0]), 0.6, 1.0, 0.25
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
    peak_r = float(abs_r.max())
    cut = [0.0, 0.5, 1.0, 2.0, 3.0]
    decay = []
    for c in cut:
        mask = clearance >= c
        decay.append({"clearance_at_least": c, "max_abs_Sg": float(abs_g[mask].max()),
                      "max_abs_Sr": float(abs_r[mask].max())})
    outside = clearance >= 0.0

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), sharey=True)
    for ax, values, title in ((axes[0], abs_g, r"$|S_g| = |\partial g/\partial v|$"),
                              (axes[1], abs_r, r"$|S_r| = \rho(g)\,|S_g|$ (logistic derivative)")):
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
    figure = _save(fig, ctx.figures / "sensitivity_map.png")
    table = write_table(ctx, "sensitivity_map", decay,
                        headers={"clearance_at_least": "clearance >= [m]", "max_abs_Sg": "max |S_g|",
                                 "max_abs_Sr": "max |S_r|"})
    return {
        "figures": [figure],
        "tables": {"sensitivity_map": table},
        "mesh": [n, n],
        "max_abs_Sg": float(abs_g.max()),
        "max_abs_Sg_outside": float(abs_g[outside].max()),
        "max_abs_Sr": peak_r,
        "max_abs_Sr_outside": float(abs_r[outside].max()),
        "max_ratio_Sr_Sg": ratio,
        "closed_form_error": closed_error,
        "relevance_error": relevance_error,
        "decay": decay,
    }


# ----------------------------------------------------------------------------- 2. single obstacle
def single_obstacle(ctx: Context) -> dict:
    """Fig. 3: trajectories and sensitivity histories for several Q, RCS against the naive penalty."""
    plt = _pyplot()
    base = scenario("single_obstacle")
    samples = ctx.samples(base)
    weights = [0.0, 10.0] if ctx.quick else [0.0, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0]
    doc_weights = [10.0] if ctx.quick else [1.0, 10.0, 100.0]
    modes = ("rcs", "constraint_sensitivity")
    planner = ctx.planner()
    rows, plans = [], {}
    progress = Progress("single_obstacle", len(weights) * len(modes) + len(doc_weights))
    for mode in modes:
        for w in weights:
            plan = planner.plan(base.with_risk(mode=mode, weight=w))
            plans[mode, w] = plan
            rows.append(plan_row(base, plan, samples, mode=mode, alpha=w))
            progress.step(f"{mode} alpha={w:g} T={plan.travel_time:.2f}")
    for w in doc_weights:
        plan = planner.plan(base.with_risk(mode="doc", weight=w))
        rows.append(plan_row(base, plan, samples, mode="doc", alpha=w))
        progress.step(f"doc alpha={w:g} T={plan.travel_time:.2f}")
    nominal = plans["rcs", 0.0]
    t_star = _closest_time(base, nominal)
    colors = _colors(len(weights))
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    t_max = max(p.travel_time for p in plans.values())
    for i, mode in enumerate(modes):
        ax_xy, ax_r, ax_g = axes[i]
        _obstacle_paths(ax_xy, base, t_max)
        _draw_obstacle(ax_xy, base, t_star, label=f"obstacle at t = {t_star:.1f} s")
        for w, c in zip(weights, colors):
            p = plans[mode, w]
            ax_xy.plot(p.x, p.y, color=c, label=rf"$\alpha$ = {w:g}")
            ax_xy.plot(*p.position_at(t_star), "o", color=c, ms=4)
            ax_r.plot(p.t, _sq_history(p.result.S_r), color=c)
            ax_g.plot(p.t, _sq_history(p.result.S_g), color=c)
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
    _same_limits(axes[:, 0])
    for j in (1, 2):  # the same axes for both modes
        lo = min(axes[0, j].get_ylim()[0], axes[1, j].get_ylim()[0])
        hi = max(axes[0, j].get_ylim()[1], axes[1, j].get_ylim()[1])
        for i in (0, 1):
            axes[i, j].set_ylim(lo, hi)
            axes[i, j].set_xlim(0.0, t_max)
    fig.suptitle("Single obstacle: RCS penalty (top) and the naive constraint-sensitivity penalty (bottom)")
    fig.tight_layout()
    figure = _save(fig, ctx.figures / "single_obstacle.png")
    columns = ["mode", "alpha", "status", "T", "min_clearance", "P_c", "int_Sr2", "int_Sg2", "solve_s"]
    table = write_table(ctx, "single_obstacle", rows, columns, _PLAN_HEADERS)
    return {"figures": [figure], "tables": {"single_obstacle": table}, "rows": rows, "samples": samples,
            "nominal": rows[0]}


# ----------------------------------------------------------------------------- 3. relevance functions
def relevance_functions(ctx: Context) -> dict:
    """The six relevance functions: rho(z), and their plans on the single obstacle at one weight."""
    plt = _pyplot()
    base = scenario("single_obstacle")
    samples = ctx.samples(base)
    weight = 10.0
    names = list(RELEVANCE)
    planner = ctx.planner()
    progress = Progress("relevance", len(names) + 1)
    nominal = planner.plan(base.with_risk(mode="none", weight=0.0))
    rows = [plan_row(base, nominal, samples, relevance="(nominal, no penalty)", rho0=math.nan)]
    progress.step("nominal")
    plans = {}
    for name in names:
        plan = planner.plan(base.with_risk(mode="rcs", relevance=name, weight=weight))
        plans[name] = plan
        rho = relevance_numpy(name, np.array([0.0, -0.5, -1.0, -2.0]))
        rows.append(plan_row(base, plan, samples, relevance=name, rho0=float(rho[0]), rho_m1=float(rho[2]),
                             rho_m2=float(rho[3])))
        progress.step(f"{name} T={plan.travel_time:.2f}")
    colors = _colors(len(names), "tab10")
    fig, (ax_rho, ax_xy) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1, 1.5]})
    z = np.linspace(-4.0, 2.0, 601)
    for name, c in zip(names, colors):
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
    t_star = _closest_time(base, nominal)
    _obstacle_paths(ax_xy, base, max(p.travel_time for p in plans.values()))
    _draw_obstacle(ax_xy, base, t_star, label=f"obstacle at t = {t_star:.1f} s")
    ax_xy.set_aspect("equal")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.set_title(rf"single obstacle, RCS with $\alpha$ = {weight:g}")
    ax_xy.legend(fontsize=8, loc="lower left")
    figure = _save(fig, ctx.figures / "relevance_functions.png")
    columns = ["relevance", "rho0", "rho_m1", "rho_m2", "status", "T", "min_clearance", "P_c", "int_Sr2",
               "int_Sg2"]
    headers = {**_PLAN_HEADERS, "rho0": "rho(0)", "rho_m1": "rho(-1)", "rho_m2": "rho(-2)"}
    table = write_table(ctx, "relevance_functions", rows, columns, headers)
    return {"figures": [figure], "tables": {"relevance_functions": table}, "rows": rows, "weight": weight,
            "samples": samples}


# ----------------------------------------------------------------------------- 4. constraint forms
def constraint_forms(ctx: Context) -> dict:
    """Fig. 4: the constraint r^lambda - d^lambda <= 0 for several lambda; RCS profiles and plans."""
    plt = _pyplot()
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
    colors = _colors(len(weights))
    fig, axes = plt.subplots(2, len(powers), figsize=(4.2 * len(powers), 7.5), squeeze=False)
    t_max = max(p.travel_time for p in plans.values())
    t_star = _closest_time(base, plans[powers[0], 0.0])
    for j, lam in enumerate(powers):
        ax_xy, ax_r = axes[0, j], axes[1, j]
        _obstacle_paths(ax_xy, base, t_max)
        _draw_obstacle(ax_xy, base, t_star)
        for w, c in zip(weights, colors):
            p = plans[lam, w]
            ax_xy.plot(p.x, p.y, color=c, label=rf"$\alpha$ = {w:g}")
            ax_r.semilogy(p.t, np.maximum(_sq_history(p.result.S_r), 1e-12), color=c)
        ax_xy.set_aspect("equal")
        ax_xy.set_title(rf"$g = r^{{{lam:g}}} - d^{{{lam:g}}}$")
        ax_xy.set_xlabel("x [m]")
        ax_r.set_xlabel("t [s]")
        ax_r.set_title(rf"$\|S_r\|^2(t)$, $\lambda$ = {lam:g}")
        ax_r.grid(alpha=0.3)
        ax_r.set_xlim(0.0, t_max)
        ax_r.set_ylim(1e-8, None)
    _same_limits(axes[0])
    axes[0, 0].set_ylabel("y [m]")
    axes[0, 0].legend(fontsize=8, loc="lower left")
    fig.suptitle("Constraint forms on the single obstacle (RCS, logistic-derivative relevance)")
    fig.tight_layout()
    figure = _save(fig, ctx.figures / "constraint_forms.png")
    columns = ["constraint_power", "alpha", "status", "T", "min_clearance", "P_c", "int_Sr2", "int_Sg2"]
    table = write_table(ctx, "constraint_forms", rows, columns, {**_PLAN_HEADERS, "constraint_power": "lambda"})
    return {"figures": [figure], "tables": {"constraint_forms": table}, "rows": rows, "samples": samples}


# ----------------------------------------------------------------------------- 5. car vs train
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


def car_vs_train(ctx: Context) -> dict:
    """Fig. 6: the car crossing the track; super-Gaussian indicator, u(t), P_c and crossing margin vs Q."""
    plt = _pyplot()
    base = scenario("car_vs_train")
    samples = ctx.samples(base)
    ob = base.obstacles[0]
    gamma = base.risk.super_gaussian_order
    weights = [0.0, 10.0] if ctx.quick else [0.0, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0]
    variants = [("rcs", "track"), ("constraint_sensitivity", "track"), ("rcs", "distance")]
    rows, plans = [], {}
    progress = Progress("car_vs_train", len(variants) * len(weights))
    for mode, form in variants:
        planner = ctx.planner(constraint_form=form)
        for w in weights:
            plan = planner.plan(base.with_risk(mode=mode, weight=w))
            plans[mode, form, w] = plan
            dcross = crossing_distance(base, plan)
            rows.append(plan_row(base, plan, samples, mode=mode, constraint=form, alpha=w,
                                 crossing_distance=dcross, crossing_margin=dcross - base.safe_distance))
            progress.step(f"{mode}/{form} alpha={w:g} T={plan.travel_time:.2f}")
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
    colors = _colors(len(weights))
    for w, c in zip(weights, colors):
        p = plans["rcs", "track", w]
        ax_u.step(p.t, p.speed, where="post", color=c, label=rf"$\alpha$ = {w:g}")
    ax_u.set_xlabel("t [s]")
    ax_u.set_ylabel("u = car speed [m/s]")
    ax_u.set_title("control u(t), RCS with the track constraint")
    ax_u.legend(fontsize=8)
    ax_u.grid(alpha=0.3)
    markers = {"rcs/track": "o-", "constraint_sensitivity/track": "s--", "rcs/distance": "^:"}
    for mode, form in variants:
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
    ax_pc.set_title(f"collision probability ({samples} samples)")
    ax_m.set_title("margin at the crossing")
    fig.suptitle(f"Car vs train (gamma = {gamma:g}, v_max = {base.agent.max_speed:g} m/s)")
    fig.tight_layout()
    figure = _save(fig, ctx.figures / "car_vs_train.png")
    columns = ["mode", "constraint", "alpha", "status", "T", "P_c", "crossing_distance", "crossing_margin",
               "int_Sr2", "int_Sg2"]
    headers = {**_PLAN_HEADERS, "crossing_distance": "distance on track [m]", "crossing_margin": "margin [m]"}
    table = write_table(ctx, "car_vs_train", rows, columns, headers)
    return {"figures": [figure], "tables": {"car_vs_train": table}, "rows": rows, "samples": samples,
            "gamma": gamma, "v_max": base.agent.max_speed}


# ----------------------------------------------------------------------------- 6. multi-obstacle
def pareto_front(points: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """The non-dominated (t_f, P_c) points (both minimised), sorted by t_f."""
    front: list[tuple[float, float]] = []
    for t, p in sorted(points):
        if not front or p < front[-1][1]:
            front.append((t, p))
    return front


def best_reduction(rows: Sequence[dict], nominal: dict, budget: float = TIME_BUDGET) -> dict:
    """The solved row of lowest P_c with T <= (1 + budget) T_nominal, and its relative P_c reduction."""
    limit = (1.0 + budget) * nominal["T"]
    ok = [r for r in rows if r["status"] == "solved" and r["T"] <= limit]
    if not ok or nominal["P_c"] <= 0.0:
        return {"reduction": math.nan, "param": math.nan, "T": math.nan, "P_c": math.nan}
    best = min(ok, key=lambda r: (r["P_c"], r["T"]))
    if best["P_c"] >= nominal["P_c"]:
        return {"reduction": 0.0, "param": math.nan, "T": nominal["T"], "P_c": nominal["P_c"]}
    return {"reduction": 1.0 - best["P_c"] / nominal["P_c"], "param": best["param"], "T": best["T"],
            "P_c": best["P_c"]}


def front_dominates(front: Sequence[tuple[float, float]], other: Sequence[tuple[float, float]], t_nominal: float,
                    p_nominal: float, budgets: Sequence[float] = tuple(np.linspace(1.0, 1.3, 31))) -> bool:
    """Whether the (t_f, P_c) points of ``front`` reach a P_c at most that of ``other`` within every time
    budget F x t_nominal of ``budgets`` (the nominal plan counts for both)."""
    for factor in budgets:
        limit = factor * t_nominal * (1.0 + 1e-9)
        mine = min([p for t, p in front if t <= limit] + [p_nominal])
        theirs = min([p for t, p in other if t <= limit] + [p_nominal])
        if mine > theirs + 1e-12:
            return False
    return True


def _budget_study(planner: ScenePlanner, scene: Scene, factors: Sequence[float], label: str) -> list[dict]:
    """The time-budget plan and the limit of ``scene`` at each budget factor (exact P_c)."""
    nominal = planner.plan(scene.with_risk(mode="none", weight=0.0))
    p0 = plan_risk(scene, nominal)
    out = []
    for factor in factors:
        found = plan_within_budget(planner, scene, time_budget=factor)
        p = plan_risk(scene, found.plan)
        lim = risk_limit(scene, factor * nominal.travel_time)
        red = 1.0 - p / p0 if p0 > 0 else math.nan
        lim_red = 1.0 - lim.collision_probability / p0 if p0 > 0 else math.nan
        out.append({"label": label, "budget": factor, "nominal_P_c": p0, "rcs_P_c": p, "rcs_reduction": red,
                    "limit_P_c": lim.collision_probability, "limit_reduction": lim_red,
                    "share": red / lim_red if lim_red and lim_red > 0 else math.nan,
                    "lower_bound": lim.lower_bound, "alpha": found.weight_used, "solves": found.solves})
    return out


def unseen_layouts() -> list[Scene]:
    """Crossing layouts the planner was never tuned on: diagonal motion, faster obstacles, later
    start times, static obstacles, another heading of the robot (one uncertain velocity component
    each, so the exact P_c applies)."""
    agent = Agent(model="unicycle", start=(0.0, 0.0), goal=(30.0, 0.0), max_speed=1.0)
    risk = RiskConfig(weight=0.33)
    out = []

    def layout(name: str, obstacles, agent=agent) -> Scene:
        return Scene(name=name, agent=agent, safe_distance=1.0, obstacles=tuple(obstacles), risk=risk,
                     monte_carlo=MonteCarloConfig(samples=1000, seed=0))

    out.append(layout("diagonal", [Obstacle((8.0 + 7.0 * i, 6.0 * (-1) ** i), (0.15 * (-1) ** i, -0.25 * (-1) ** i),
                                            (0.0, 0.1), id=str(i)) for i in range(3)]))
    out.append(layout("fast", [Obstacle((10.0 * (i + 1) - 2.0, 12.0 * (-1) ** i), (0.0, -0.5 * (-1) ** i),
                                        (0.0, 0.1), id=str(i)) for i in range(3)]))
    out.append(layout("late", [Obstacle((6.0 + 6.0 * i, 8.0 * (-1) ** i), (0.0, -0.25 * (-1) ** i), (0.0, 0.1),
                                        id=str(i)) for i in range(4)]))
    out.append(layout("static", [Obstacle((10.0, 2.5), (0.0, 0.0), (0.0, 0.1), id="s0"),
                                 Obstacle((20.0, -2.5), (0.0, 0.0), (0.0, 0.1), id="s1"),
                                 Obstacle((15.0, 5.0), (0.0, -0.3), (0.0, 0.1), id="c0")]))
    out.append(layout("heading", [Obstacle((8.0 + 7.0 * i, 8.0 + 5.0 * (-1) ** i), (0.25, 0.0), (0.1, 0.0),
                                           id=str(i)) for i in range(3)],
                      agent=Agent(model="unicycle", start=(0.0, 0.0), goal=(21.0, 21.0), max_speed=1.0)))
    return out


METHODS = ("rcs", "constraint_sensitivity", "doc", "inflation")
_METHOD_LABEL = {"rcs": "RCS", "constraint_sensitivity": "naive (S_g)", "doc": "DOC (S)",
                 "inflation": "inflated r"}


def multi_obstacle(ctx: Context) -> dict:
    """Fig. 8: P_c against t_f for N obstacles; RCS against inflation, the naive penalty and DOC."""
    plt = _pyplot()
    import matplotlib.patches as mpatches
    counts = [2] if ctx.quick else [2, 3, 5, 10]
    weights = [0.33] if ctx.quick else [0.03, 0.1, 0.2, 0.33, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0]
    naive_weights = [0.33] if ctx.quick else [0.03, 0.1, 0.33, 1.0, 3.0, 10.0]
    doc_weights = [1.0] if ctx.quick else [0.1, 1.0, 10.0]
    deltas = [1.0] if ctx.quick else [0.25, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0]
    sweeps = {"rcs": weights, "constraint_sensitivity": naive_weights, "doc": doc_weights, "inflation": deltas}
    planner = ctx.planner(max_starts=MULTI_MAX_STARTS)
    budget_factors = [1.1] if ctx.quick else list(BUDGET_FACTORS)
    total = len(counts) * (1 + sum(len(v) for v in sweeps.values()) + len(budget_factors))
    progress = Progress("multi_obstacle", total)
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
        for factor in budget_factors:
            found = plan_within_budget(planner, base, time_budget=factor)
            row = plan_row(base, found.plan, samples, N=n, method="rcs_budget", param=factor)
            row["alpha"], row["solves"] = found.weight_used, found.solves
            rows.append(row)
            lim = risk_limit(base, factor * nominal["T"])
            rows.append({"N": n, "method": "limit", "param": factor, "status": "solved", "T": float(lim.t[-1]),
                         "min_clearance": math.nan, "P_c": lim.collision_probability, "solve_s": math.nan,
                         "starts": 0})
            rows.append({"N": n, "method": "lower_bound", "param": factor, "status": "solved",
                         "T": factor * nominal["T"], "min_clearance": math.nan, "P_c": lim.lower_bound,
                         "solve_s": math.nan, "starts": 0})
            p0 = nominal["P_c"]
            limits[str(factor)] = {"P_c": lim.collision_probability, "reduction": 1.0 - lim.collision_probability / p0,
                                   "lower_bound": lim.lower_bound, "lb_reduction": 1.0 - lim.lower_bound / p0}
            budgeted[str(factor)] = {"P_c": row["P_c"], "T": row["T"], "reduction": 1.0 - row["P_c"] / p0,
                                     "alpha": found.weight_used, "solves": found.solves}
            progress.step(f"N={n} budget {factor:g}: RCS P_c={row['P_c']:.3f}, limit {lim.collision_probability:.3f}, "
                          f"bound {lim.lower_bound:.3f}")
        rcs_points = [(r["T"], r["P_c"]) for r in rows if r["N"] == n and r["method"] in ("rcs", "rcs_budget")
                      and r["status"] == "solved"]
        inflation_points = [(r["T"], r["P_c"]) for r in rows if r["N"] == n and r["method"] == "inflation"
                            and r["status"] == "solved"]
        headline[str(n)] = {"nominal": {k: nominal[k] for k in ("T", "P_c", "min_clearance")},
                            "methods": per_method, "samples": samples, "limit": limits, "rcs_budget": budgeted,
                            "dominates_inflation": front_dominates(rcs_points, inflation_points, nominal["T"],
                                                                   nominal["P_c"])}

    fig_p, axes_p = plt.subplots(1 if len(counts) == 1 else 2, 1 if len(counts) == 1 else 2,
                                 figsize=(6, 4.5) if len(counts) == 1 else (12, 9), squeeze=False)
    styles = {"rcs": ("tab:blue", "o"), "constraint_sensitivity": ("tab:orange", "s"), "doc": ("tab:green", "D"),
              "inflation": ("tab:purple", "^")}
    for ax, n in zip(axes_p.ravel(), counts):
        nom = next(r for r in rows if r["N"] == n and r["method"] == "nominal")
        for method in METHODS:
            color, marker = styles[method]
            pts = [(r["T"], r["P_c"]) for r in rows if r["N"] == n and r["method"] == method
                   and r["status"] == "solved"]
            if not pts:
                continue
            if method == "doc":  # on top of the nominal plan: hollow and larger to stay visible
                ax.scatter(*zip(*pts), edgecolors=color, facecolors="none", marker=marker, s=90, lw=1.5)
            else:
                ax.scatter(*zip(*pts), color=color, marker=marker, alpha=0.6, s=28)
            front = pareto_front(pts + [(nom["T"], nom["P_c"])])
            ax.step(*zip(*front), where="post", color=color, label=_METHOD_LABEL[method])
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
    fig_pareto = _save(fig_p, ctx.figures / "multi_obstacle_pareto.png")

    fig_t, axes_t = plt.subplots(len(counts), 1, figsize=(12, 3.2 * len(counts)), squeeze=False)
    rcs_colors = _colors(len(weights))
    for ax, n in zip(axes_t[:, 0], counts):
        base = scenario(f"multi_n{n}")
        nominal_plan = plans[n, "nominal", 0.0]
        t_end = max(p.travel_time for k, p in plans.items() if k[0] == n)
        _obstacle_paths(ax, base, t_end)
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
    fig_traj = _save(fig_t, ctx.figures / "multi_obstacle_trajectories.png")

    # the paper's Fig. 8 layout: P_c and t_f against N, one line per alpha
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
    fig_counts = _save(fig_n, ctx.figures / "multi_obstacle_by_count.png")

    # the sigma = 0.1 reading of the study, and layouts the planner was never tuned on
    sd01 = []
    for n in counts:
        scene = scenario(f"multi_n{n}_sd01")
        sd01.append(_budget_study(planner, scene, budget_factors, label=f"N = {n}, sigma = 0.1"))
        progress.step(f"sd01 N={n}")
    unseen = []
    for scene in ([] if ctx.quick else unseen_layouts()):
        unseen.append(_budget_study(planner, scene, budget_factors, label=scene.name))
        progress.step(f"unseen {scene.name}")
    study_rows = [dict(r, layout=r["label"]) for rows_ in sd01 + unseen for r in rows_]
    study_table = write_table(ctx, "multi_obstacle_budgets", study_rows,
                              ["layout", "budget", "nominal_P_c", "rcs_P_c", "rcs_reduction", "limit_P_c",
                               "limit_reduction", "share", "lower_bound", "alpha", "solves"],
                              {"budget": "t_f budget [x nominal]", "nominal_P_c": "nominal P_c",
                               "rcs_P_c": "RCS P_c (time budget)", "rcs_reduction": "RCS reduction",
                               "limit_P_c": "limit P_c", "limit_reduction": "limit reduction",
                               "share": "RCS / limit reduction", "lower_bound": "lower bound P_c",
                               "alpha": "alpha chosen", "solves": "solves"})

    columns = ["N", "method", "param", "status", "T", "min_clearance", "P_c", "solve_s", "starts"]
    table = write_table(ctx, "multi_obstacle", rows, columns,
                        {**_PLAN_HEADERS, "param": "alpha or delta [m]"})
    summary_rows = []
    for n in counts:
        h = headline[str(n)]
        row = {"N": n, "T_nominal": h["nominal"]["T"], "P_c_nominal": h["nominal"]["P_c"]}
        for method in METHODS:
            b = h["methods"].get(method)
            if b is None:
                continue
            row[f"{method}_reduction"] = 100.0 * b["reduction"]
            row[f"{method}_at"] = (f"{_fmt(b['param'], 2)} (T {_fmt(b['T'], 2)}, P_c {_fmt(b['P_c'])})"
                                   if not math.isnan(b["param"]) else "-")
        summary_rows.append(row)
    s_columns = ["N", "T_nominal", "P_c_nominal"]
    s_headers = {"T_nominal": "nominal T [s]", "P_c_nominal": "nominal P_c"}
    for method in METHODS:
        s_columns += [f"{method}_reduction", f"{method}_at"]
        s_headers[f"{method}_reduction"] = f"{_METHOD_LABEL[method]}: P_c reduction [%]"
        s_headers[f"{method}_at"] = "at alpha/delta" if method != "inflation" else "at delta [m]"
    summary = write_table(ctx, "multi_obstacle_summary", summary_rows, s_columns, s_headers)
    return {"figures": [fig_pareto, fig_counts, fig_traj],
            "tables": {"multi_obstacle_summary": summary, "multi_obstacle_budgets": study_table,
                       "multi_obstacle": table},
            "sd01": sd01, "unseen": unseen, "budget_factors": budget_factors,
            "headline": headline, "rows": rows, "doc_S_max": doc_S_max, "max_starts": MULTI_MAX_STARTS,
            "weights": weights, "naive_weights": naive_weights, "doc_weights": doc_weights, "deltas": deltas}


#: The experiments by name, in the order of RESULTS.md.
EXPERIMENTS: dict[str, Callable[[Context], dict]] = {
    "sensitivity_map": sensitivity_map,
    "single_obstacle": single_obstacle,
    "relevance": relevance_functions,
    "constraint_forms": constraint_forms,
    "car_vs_train": car_vs_train,
    "multi_obstacle": multi_obstacle,
}


# ----------------------------------------------------------------------------- RESULTS.md
def _pct(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100.0 * x:.0f}%"


def _metres(x: float) -> str:
    """A clearance in metres; round-off violations below half a millimetre print as 0.000."""
    return "0.000" if abs(x) < 5e-4 else f"{x:.3f}"


def _span(values: Sequence[float], digits: int = 3) -> str:
    """``lo-hi`` of the values, or the single value when they are all equal at that precision."""
    lo, hi = f"{min(values):.{digits}f}", f"{max(values):.{digits}f}"
    return lo if lo == hi else f"{lo}-{hi}"


def _rows(h: dict, **match: Any) -> list[dict]:
    return [r for r in h["rows"] if all(r.get(k) == v for k, v in match.items())]


def _prose_sensitivity_map(h: dict) -> str:
    rho0 = float(relevance_numpy("logistic_derivative", np.array([0.0]))[0])
    d = {row["clearance_at_least"]: row for row in h["decay"]}
    cuts = [c for c in (1.0, 2.0, 3.0) if c in d]
    sg = ", ".join(f"{d[c]['max_abs_Sg']:.2f} beyond {c:g} m" for c in cuts)
    sr = ", ".join(f"{d[c]['max_abs_Sr']:.3f} beyond {c:g} m" for c in cuts)
    return (
        f"Both maps come from the core's `SensitivityModel` (mesh {h['mesh'][0]} x {h['mesh'][1]}); S_g agrees "
        f"with the closed form -(y_a - y_o) t / d to {h['closed_form_error']:.1e} and S_r with rho(g) S_g to "
        f"{h['relevance_error']:.0e}. |S_g| = t |sin(bearing)| "
        f"depends only on the direction from the obstacle, largest above and below it (along its uncertain "
        f"motion) and zero level with it, and it does not fade with distance: its largest value is {sg} of "
        f"clearance (peak "
        f"{h['max_abs_Sg']:.2f}). |S_r| has the same two lobes but fades with the clearance, with the logistic "
        f"derivative's slow tail: {sr} (peak {h['max_abs_Sr']:.3f}, on the disc). The largest ratio "
        f"|S_r| / |S_g| on the mesh is {h['max_ratio_Sr_Sg']:.4f}"
        + (f", which is rho(0) = {rho0:.4f}: it is reached inside the disc, where the piecewise rule holds rho at "
           "rho(0)." if abs(h["max_ratio_Sr_Sg"] - rho0) < 1e-3 else f" (rho(0) = {rho0:.4f}).")
    )


def _prose_single_obstacle(h: dict) -> str:
    nom = h["nominal"]
    rcs = [r for r in _rows(h, mode="rcs") if r["alpha"] > 0]
    cs = [r for r in _rows(h, mode="constraint_sensitivity") if r["alpha"] > 0]
    doc = _rows(h, mode="doc")
    if not rcs or not cs:
        return "Quick run: too few weights for a comparison."
    best = min(rcs, key=lambda r: r["P_c"])
    rcs_low = [r for r in rcs if r["min_clearance"] < 0.05]
    cs_best = min(cs, key=lambda r: r["P_c"])
    cs_max = max(cs, key=lambda r: r["alpha"])
    doc_same = all(abs(r["T"] - nom["T"]) < 1e-6 and r["P_c"] == nom["P_c"] for r in doc)
    text = (
        f"The nominal time-optimal path (alpha = 0) is the straight line, T = {nom['T']:.2f} s, passing "
        f"{nom['min_clearance']:.3f} m outside the safe distance, with P_c = {nom['P_c']:.3f} "
        f"({h['samples']} samples). With the RCS penalty the plan moves away from the obstacle as Q grows, as in "
        f"the paper's Fig. 3: the lowest P_c is {best['P_c']:.3f} at alpha = {best['alpha']:g} "
        f"(T = {best['T']:.2f} s, clearance {best['min_clearance']:.2f} m, "
        f"{_pct(1 - best['P_c'] / nom['P_c'])} below nominal), and int S_r^2 drops from {nom['int_Sr2']:.3f} to "
        f"{min(r['int_Sr2'] for r in rcs):.3g}. "
    )
    if rcs_low:
        small = ", ".join(f"{r['alpha']:g}" for r in rcs_low)
        text += (
            f"The change is not gradual: for alpha = {small} the plan stays next to the straight line and touches "
            f"the constraint (clearance {_metres(min(r['min_clearance'] for r in rcs_low))} m, P_c "
            f"{min(r['P_c'] for r in rcs_low):.3f}-{max(r['P_c'] for r in rcs_low):.3f}); its int S_r^2 "
            f"({min(r['int_Sr2'] for r in rcs_low):.2f}-{max(r['int_Sr2'] for r in rcs_low):.2f}) is lower than "
            f"nominal because the sensitivity dies out sooner after the crossing, not because the plan keeps "
            f"away. The larger weights switch to a wide detour. "
        )
    cs_clear = max(r["min_clearance"] for r in cs)
    cs_sorted = sorted(cs, key=lambda r: r["alpha"])
    levels = len(cs_sorted) > 1 and abs(cs_sorted[-1]["T"] - cs_sorted[-2]["T"]) < 0.01 * cs_sorted[-1]["T"]
    cs_gain = 1 - cs_best["P_c"] / nom["P_c"]
    rcs_gain = 1 - best["P_c"] / nom["P_c"]
    text += (
        "The naive penalty on S_g: since |S_g| = t |sin(bearing)| does not shrink with distance, moving away does "
        "not reduce it; "
        + (f"the plan stays on the constraint boundary (clearance at most {_metres(cs_clear)} m for every weight), "
           if cs_clear < 0.05 else f"its clearance reaches {cs_clear:.2f} m, ")
        + f"its T {'levels off' if levels else 'rises'} at {cs_max['T']:.2f} s "
        f"for alpha = {cs_max['alpha']:g}, int S_g^2 falls from {nom['int_Sg2']:.1f} to "
        f"{min(r['int_Sg2'] for r in cs):.1f}, and its best P_c is {cs_best['P_c']:.3f} "
        f"({_pct(cs_gain)} below nominal, against {_pct(rcs_gain)} for RCS). "
        + ("That agrees with the paper, which says this penalty cannot obtain conservative trajectories. "
           if cs_clear < 0.05 and cs_gain < 0.5 * rcs_gain else
           "Here it does move the plan away; see the table for how far. ")
    )
    if doc:
        text += ("DOC (penalising S itself) gives exactly the nominal plan: the agent's dynamics do not involve "
                 "the obstacle speed, so S = 0." if doc_same else
                 "DOC (penalising S) should give the nominal plan here since S = 0; see the table for the "
                 "differences found.")
    return text


def _prose_relevance(h: dict) -> str:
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
        text += (f"The hat is zero for g <= -1, so its penalty vanishes once the plan is 1 m outside the safe "
                 f"distance: its plan stops there (clearance {hat['min_clearance']:.2f} m). ")
    text += "At a fixed weight the choice of relevance function changes the plan as much as the weight does."
    return text


def _prose_constraint_forms(h: dict) -> str:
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
    text = (
        "With g = r^lambda - d^lambda the relevance rho(g) is taken of a quantity whose scale depends on lambda: "
        "for lambda > 1, g falls off faster with distance, so the relevance fades closer to the obstacle, while "
        "S_g = -lambda d^(lambda - 1) dd/dv grows with the distance; for lambda < 1 the opposite. As in the paper's "
        f"Fig. 4, the form changes the desensitized path; at the largest weight, alpha = {top_weight:g}: "
        + "; ".join(lines)
        + (f" (nominal P_c = {nominal[0]['P_c']:.3f})" if nominal else "") + ". "
        + (f"lambda = {farthest['constraint_power']:g} moves the plan farthest; " if farthest else "")
        + "the weight needed for a given detour depends on lambda, so Q has to be re-tuned when the constraint "
        "form changes. "
    )
    for lam, n_bad, n_all in failed:
        text += (f"With lambda = {lam:g}, {n_bad} of {n_all} solves did not converge (see the table for their "
                 "status; the plans shown are the solver's last iterates). ")
    return text


def _prose_car_vs_train(h: dict) -> str:
    nom = _rows(h, mode="rcs", constraint="track", alpha=0.0)
    if not nom:
        return ""
    nom = nom[0]
    rcs = [r for r in _rows(h, mode="rcs", constraint="track") if r["alpha"] > 0]
    cs = [r for r in _rows(h, mode="constraint_sensitivity", constraint="track") if r["alpha"] > 0]
    dist = [r for r in _rows(h, mode="rcs", constraint="distance") if r["alpha"] > 0]
    text = (
        f"Super-Gaussian track indicator with gamma = {h['gamma']:g}, v_max = {h['v_max']:g} m/s. The nominal "
        f"car drives through at full speed (T = {nom['T']:.2f} s) and crosses {nom['crossing_distance']:.3f} m "
        f"from the nominal train centre, P_c = {nom['P_c']:.3f}. "
    )
    if rcs:
        best = min(rcs, key=lambda r: r["P_c"])
        waits = [r for r in rcs if r["T"] > 1.5 * nom["T"]]
        text += (
            f"With RCS the car slows down and lets the train pass: the lowest P_c is {best['P_c']:.3f} at alpha = "
            f"{best['alpha']:g} (T = {best['T']:.2f} s, crossing {best['crossing_distance']:.2f} m from the "
            f"train, {_pct(1 - best['P_c'] / nom['P_c'])} below nominal; compare the paper's Fig. 6). "
        )
        first = min(waits, key=lambda r: r["alpha"]) if waits else None
        goes = [r for r in rcs if first is None or r["alpha"] < first["alpha"]]
        if first is not None and goes:
            text += (f"The switch is abrupt: for alpha < {first['alpha']:g} the car still goes first (T at most "
                     f"{max(r['T'] for r in goes):.2f} s), from alpha = {first['alpha']:g} on it waits "
                     f"(T >= {min(r['T'] for r in waits):.2f} s). ")
    if cs:
        text += (f"The naive penalty with the track constraint barely changes the plan (T "
                 f"{_span([r['T'] for r in cs], 2)} s, P_c {_span([r['P_c'] for r in cs])}). ")
    if dist:
        same = all(abs(r["T"] - nom["T"]) < 1e-3 for r in dist)
        text += (
            "With the plain distance constraint r - d <= 0 and RCS, "
            + ("every weight up to alpha = " + f"{max(r['alpha'] for r in dist):g} gives the nominal plan "
               f"(P_c {_span([r['P_c'] for r in dist])}): no "
               "desensitization, as the paper states." if same else
               f"the plans reach T = {max(r['T'] for r in dist):.2f} s and P_c down to "
               f"{min(r['P_c'] for r in dist):.3f}, unlike the paper's finding of no desensitization.")
        )
    return text


def _prose_multi(h: dict) -> str:
    head = h["headline"]
    parts, beyond = [], []
    for n, v in head.items():
        m = v["methods"]
        parts.append(f"N = {n}: RCS {_pct(m['rcs']['reduction'])}, inflation {_pct(m['inflation']['reduction'])}, "
                     f"naive {_pct(m['constraint_sensitivity']['reduction'])}, DOC {_pct(m['doc']['reduction'])}")
        u = m["rcs"].get("unbounded")
        if u and not math.isnan(u["T"]):
            beyond.append(f"{_pct(u['reduction'])} at +{100 * (u['T'] / v['nominal']['T'] - 1):.1f}% t_f "
                          f"for N = {n}")
    small = {n: v["methods"]["rcs"]["reduction"] for n, v in head.items() if n in ("2", "3")}
    verdict = ""
    if small:
        verdict = (f"For N = 2 and 3 the paper reports a {_pct(PAPER_REDUCTION)} reduction; we measure "
                   + " and ".join(f"{_pct(x)} (N = {n})" for n, x in small.items())
                   + (", well short of it. " if max(small.values()) < PAPER_REDUCTION - 0.05 else ". "))
    if beyond:
        verdict += ("Without the time budget the largest RCS reductions in the sweep are " + "; ".join(beyond)
                    + ". ")
    wins = [n for n, v in head.items() if v["methods"]["rcs"]["reduction"] > v["methods"]["inflation"]["reduction"]]
    losses = [n for n in head if n not in wins]
    if wins and losses:
        compare = (f"Within the budget RCS does better than the constant inflation of the safe distance for "
                   f"N = {', '.join(wins)} and not for N = {', '.join(losses)}. ")
    elif wins:
        compare = "Within the budget RCS does better than the constant inflation of the safe distance for every N. "
    else:
        compare = "Within the budget RCS does not do better than the constant inflation of the safe distance. "
    naive = [r for r in h["rows"] if r["method"] == "constraint_sensitivity" and r["status"] == "solved"]
    naive_text = ""
    if naive:
        above = sum(r["P_c"] > head[str(r["N"])]["nominal"]["P_c"] for r in naive)
        naive_text = (
            f"The naive S_g penalty saturates as on the single obstacle: all its plans touch the constraint "
            f"(largest clearance {_metres(max(r['min_clearance'] for r in naive))} m), and {above} of its "
            f"{len(naive)} plans have a higher P_c than the nominal one. "
        )
    doc_note = ("DOC penalises S, which is identically zero here (the agent's dynamics do not involve the "
                f"obstacle speeds; largest |S| found {h['doc_S_max']:.1g}), so it returns the nominal plan for "
                "every weight and reduces nothing.")
    return (
        "P_c exact (obstacle speed variance 0.1, see below); plans "
        f"with max_starts = {h['max_starts']}; RCS alpha in {{{', '.join(f'{w:g}' for w in h['weights'])}}}, "
        f"naive alpha in {{{', '.join(f'{w:g}' for w in h.get('naive_weights', h['weights']))}}}, inflation delta in "
        f"{{{', '.join(f'{d:g}' for d in h['deltas'])}}} m. Best P_c reduction relative to the nominal plan "
        f"(alpha = 0) among the plans with t_f at most {_pct(TIME_BUDGET)} above nominal: "
        + "; ".join(parts) + ". " + verdict + compare + _prose_limits(h)
        + "The paper's multi-obstacle layout is not available; the reference files are a reconstruction "
        "(obstacle i of N at x = 30 i / (N + 1), 5 m off the axis on alternating sides, moving towards it at "
        "0.25 m/s), so the two set-ups need not be the same. "
        + naive_text + doc_note
    )


def _prose_limits(h: dict) -> str:
    """What the risk limit, the time-budget plans, the sigma = 0.1 reading and the unseen layouts show."""
    head = h["headline"]
    if not all("limit" in v for v in head.values()):
        return ""
    out = [
        "Method: the collision probability is exact (`rcs_planner.planning.exact_risk`): an obstacle with one "
        "uncertain "
        "velocity component u ~ N(0, sigma^2) collides with the plan, during a stay of the agent in the strip "
        "across the obstacle's uncertain direction, for one interval of u; the intervals of all stays are merged "
        "and their Gaussian mass taken, and obstacles are independent. The Monte Carlo check agrees with it within "
        "3 standard errors on random paths (a test). The *limit* is the lowest exact P_c found among full-speed "
        "paths within the time budget: a scan of one-swing paths (lateral offset, where the swing starts and ends) "
        "then a coordinate search on 9 free lateral waypoints, always scaled to use the whole budget; it is the "
        "best path this search finds, so a plan can beat it. The *lower bound* holds for every path within the "
        "budget: every path crosses the track of each obstacle that moves only along its uncertain direction, and "
        "at the crossing (q, t) the obstacle collides for every u in an interval of width 2 r / t; the smallest "
        "Gaussian mass of that interval over the crossings the agent can reach in time bounds the obstacle's "
        "P_c from below.",
    ]
    for key in ("1.1", "1.2"):
        items = []
        for n, v in head.items():
            lim, bud = v["limit"].get(key), v["rcs_budget"].get(key)
            if lim is None or bud is None:
                continue
            share = bud["reduction"] / lim["reduction"] if lim["reduction"] > 0 else math.nan
            items.append(f"N = {n}: RCS {_pct(bud['reduction'])} against the limit's {_pct(lim['reduction'])} "
                         f"({_pct(share)} of it; no path beats {_pct(lim['lb_reduction'])})")
        if items:
            out.append(f"Within +{(float(key) - 1) * 100:.0f}% t_f, the time-budget plans (`--time-budget`) "
                       "reach: " + "; ".join(items) + ".")
    shares = [v["rcs_budget"][k]["reduction"] / v["limit"][k]["reduction"] for v in head.values()
              for k in ("1.1", "1.2") if k in v["limit"] and v["limit"][k]["reduction"] > 0]
    if shares:
        met = sum(x >= 0.9 for x in shares)
        out.append(f"The target of 90% of the limit's reduction is met in {met} of these {len(shares)} cases.")
    dom = [n for n, v in head.items() if v.get("dominates_inflation")]
    rest = [n for n in head if n not in dom]
    if dom:
        out.append("The RCS front (the weight sweep and the budget plans) reaches a P_c at most that of the radius "
                   f"inflation within every budget from +0% to +30% for N = {', '.join(dom)}"
                   + (f", and not for N = {', '.join(rest)}." if rest else "."))
    else:
        out.append("The RCS front (the weight sweep and the budget plans) does not reach the radius inflation's P_c "
                   "within every budget from +0% to +30% for any N.")
    sd = [r for rows in h.get("sd01", []) for r in rows if r["budget"] == 1.1]
    if sd:
        out.append("With the sigma = 0.1 reading (`multi_n*_sd01.yaml`), within +10%: " + "; ".join(
            f"{r['label']}: RCS {_pct(r['rcs_reduction'])} (limit {_pct(r['limit_reduction'])})" for r in sd)
            + ". " + ("The paper's 95% is reached for " + ", ".join(
                r["label"] for r in sd if r["rcs_reduction"] >= PAPER_REDUCTION) if any(
                r["rcs_reduction"] >= PAPER_REDUCTION for r in sd) else "The paper's 95% is not reached") + ".")
    un = [r for rows in h.get("unseen", []) for r in rows]
    if un:
        ok = [r for r in un if r["share"] == r["share"]]
        out.append(f"On {len(h['unseen'])} layouts the planner was never tuned on (diagonal motion, faster "
                   "obstacles, later crossings, static obstacles, another heading), the time-budget plans reach "
                   f"{_span([100 * r['share'] for r in ok], 0)}% of the limit's reduction at +10% and +20% "
                   f"({sum(r['share'] >= 0.9 for r in ok)} of {len(ok)} cases at 90% or more).")
    return " ".join(out) + " "


_SECTIONS = {
    "sensitivity_map": ("1. Sensitivity maps (paper Fig. 2)", _prose_sensitivity_map),
    "single_obstacle": ("2. Single obstacle (paper Fig. 3)", _prose_single_obstacle),
    "relevance": ("3. Relevance functions", _prose_relevance),
    "constraint_forms": ("4. Constraint forms (paper Fig. 4)", _prose_constraint_forms),
    "car_vs_train": ("5. Car vs train (paper Fig. 6)", _prose_car_vs_train),
    "multi_obstacle": ("6. Multi-obstacle trade-off (paper Fig. 8)", _prose_multi),
}


def write_results(out: Path) -> Path:
    """Write OUT/RESULTS.md from every OUT/results/<experiment>.json present."""
    out = Path(out)
    lines = [
        "# Results",
        "",
        "Generated by `rcs-experiments --out docs` (`rcs_planner/tools/experiments.py`) from the reference "
        "scenarios in "
        "`config/scenarios/`; every number below is filled in from the run. Planner: multiple shooting, "
        "40 intervals, 4 RK4 sub-steps, Ipopt; Q = alpha I over the uncertain obstacle speeds; default relevance "
        "the logistic derivative. P_c is the Monte Carlo collision probability of the scenario schema "
        "(1000 samples, seed 0, unless a section says otherwise), always evaluated with the safe distance of the "
        "file. Tables are also in `results/` as CSV.",
        "",
    ]
    timings = []
    for name, (title, prose) in _SECTIONS.items():
        path = out / "results" / f"{name}.json"
        if not path.exists():
            continue
        h = json.loads(path.read_text())
        lines += [f"## {title}", ""]
        if h.get("quick"):
            lines += ["*Quick run (reduced sweeps): not the reported numbers.*", ""]
        for fig in h.get("figures", []):
            lines += [f"![{fig}](figures/{fig})", ""]
        lines += [prose(h), ""]
        for table_name, table in h.get("tables", {}).items():
            if table_name == "multi_obstacle":
                lines += [f"All plans: [results/{table_name}.csv](results/{table_name}.csv).", ""]
                continue
            lines += [table, ""]
        timings.append((name, h.get("elapsed_s", math.nan), h.get("plans", 0)))
    if timings:
        lines += ["## Run time", "", "| experiment | plans | wall time [s] |", "|---|---|---|"]
        lines += [f"| {n} | {p or '-'} | {t:.0f} |" for n, t, p in timings]
        total = sum(t for _, t, _ in timings)
        lines += ["", f"Total {total:.0f} s on a 2-core machine that was running other jobs (timings are noisy).",
                  ""]
    target = out / "RESULTS.md"
    target.write_text("\n".join(lines))
    return target


# ----------------------------------------------------------------------------- entry point
def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def run(name: str, ctx: Context) -> dict:
    """Run one experiment, save its headline numbers as results/NAME.json and return them."""
    start = time.perf_counter()
    headline = EXPERIMENTS[name](ctx)
    headline["elapsed_s"] = time.perf_counter() - start
    headline["quick"] = ctx.quick
    headline["plans"] = len(headline.get("rows", []))
    text = json.dumps(_jsonable(headline), indent=1, allow_nan=True)
    (ctx.results / f"{name}.json").write_text(text)
    return headline


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point ``rcs-experiments``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="rcs-experiments",
        description="Rerun the paper's experiments on the reference scenarios and write figures, tables and "
                    "RESULTS.md.",
    )
    parser.add_argument("--out", type=Path, default=Path("docs"), help="output folder (default: docs)")
    parser.add_argument("--only", nargs="+", choices=list(EXPERIMENTS), metavar="NAME",
                        help=f"run only these experiments: {', '.join(EXPERIMENTS)}")
    parser.add_argument("--quick", action="store_true", help="reduced sweeps for a smoke test")
    args = parser.parse_args(argv)
    ctx = Context(out=args.out, quick=args.quick)
    names = args.only or list(EXPERIMENTS)
    start = time.perf_counter()
    for name in names:
        headline = run(name, ctx)
        print(f"{name}: done in {headline['elapsed_s']:.1f} s, figures {', '.join(headline['figures'])}",
              flush=True)
    results = write_results(args.out)
    print(f"wrote {results} ({time.perf_counter() - start:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
