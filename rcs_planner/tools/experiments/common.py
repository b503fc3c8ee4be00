"""Pieces the experiments share: settings, the progress bar, the output context, scenario loading,
tables, plan rows, Pareto fronts and the P_c reduction within a time budget, and number formatting
for the prose of RESULTS.md."""

from __future__ import annotations

import csv
import math
import sys
import time
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence, TextIO

import numpy as np

from rcs_planner.planning.exact_risk import exactly_computable
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import PlannerSettings, ScenePlanner, plan_risk
from rcs_planner.planning.risk import plan_min_clearance
from rcs_planner.planning.scene import Scene, load_scene, scenario_dir
from rcs_planner.tools.experiments import tasks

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
#: the clearance below which the prose says a plan touches the constraint, m
TOUCHING_M = 0.05
#: time budgets (factors of the nominal travel time) of the budget plans and the risk limit
BUDGET_FACTORS = (1.05, 1.1, 1.2, 1.3)
#: the budgets of the front-against-inflation comparison beyond +0% (the nominal plan): a time-budget plan at each
FRONT_FACTORS = tuple(round(1.0 + 0.02 * k, 2) for k in range(1, 16))
#: the weights of the paper's Fig. 8 (0: the nominal plan)
PAPER_ALPHAS = (0.0, 0.1, 0.33, 1.0)

#: the methods the multi-obstacle trade-off compares, and their labels
METHODS = ("rcs", "constraint_sensitivity", "doc", "inflation")
METHOD_LABEL = {"rcs": "RCS", "constraint_sensitivity": "naive (S_g)", "doc": "DOC (S)",
                "inflation": "inflated r"}

#: column headers of the plan tables
PLAN_HEADERS = {
    "alpha": "alpha", "T": "T [s]", "min_clearance": "min clearance [m]", "P_c": "P_c",
    "int_Sr2": "int S_r^2 dt", "int_Sg2": "int S_g^2 dt", "solve_s": "solve [s]",
}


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
    #: solve with compiled functions (the same plans, sooner; needs a C compiler)
    codegen: bool = False
    #: worker processes for the independent budget searches (1: all in this process)
    jobs: int = 1
    _planners: dict = field(default_factory=dict, repr=False)
    _executor: Executor | None = field(default=None, repr=False)

    @property
    def executor(self) -> Executor | None:
        """The pool of :attr:`jobs` worker processes (made at first use), or None for one job."""
        if self.jobs > 1 and self._executor is None:
            self._executor = tasks.pool(self.jobs)
        return self._executor

    def close(self) -> None:
        """End the worker processes, if any (after their current tasks)."""
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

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
            options = PlannerSettings(**settings)
            if self.codegen:
                options = replace(options, sqp=replace(options.sqp, codegen=True),
                                  solver=replace(options.solver, codegen=True))
            self._planners[key] = ScenePlanner(options)
        return self._planners[key]

    def samples(self, scene: Scene) -> int:
        """Monte Carlo samples for ``scene``: the file's count, fewer in a quick run."""
        return min(QUICK_SAMPLES, scene.monte_carlo.samples) if self.quick else scene.monte_carlo.samples


def scenario(name: str) -> Scene:
    """A reference scenario by name (``single_obstacle``, ``multi_n3``, ...)."""
    return load_scene(scenario_dir() / f"{name}.yaml")


# ----------------------------------------------------------------------------- tables and rows
def fmt(value: Any, digits: int = 3) -> str:
    """A table cell: yes/no, integers as such, floats with ``digits`` decimals (or significant
    digits when very large or small), NaN as ``-``."""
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
        lines.append("| " + " | ".join(fmt(row.get(c, "")) for c in columns) + " |")
    text = "\n".join(lines) + "\n"
    (ctx.results / f"{name}.md").write_text(text)
    return text


def pc_basis(scene: Scene, samples: int) -> str:
    """How P_c is found in ``scene``: ``exact`` (intervals of colliding speeds) or ``N samples``."""
    return "exact" if exactly_computable(list(scene.obstacles)) else f"{samples} samples"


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


def closest_time(scene: Scene, plan: Plan) -> float:
    """Time of the plan's closest approach to any nominal obstacle, less its safe distance."""
    return plan.closest_approach_time(scene.obstacles, [scene.safe_distance_of(o) for o in scene.obstacles], 2001)


# ----------------------------------------------------------------------------- trade-offs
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
                    p_nominal: float, budgets: Sequence[float] = (1.0,) + FRONT_FACTORS) -> bool:
    """Whether the (t_f, P_c) points of ``front`` reach a P_c at most that of ``other`` within every time
    budget F x t_nominal of ``budgets`` (the nominal plan counts for both)."""
    return not front_gaps(front, other, t_nominal, p_nominal, budgets)


def front_gaps(front: Sequence[tuple[float, float]], other: Sequence[tuple[float, float]], t_nominal: float,
               p_nominal: float, budgets: Sequence[float] = (1.0,) + FRONT_FACTORS) -> list[float]:
    """The budgets F of ``budgets`` within which ``front`` reaches a higher P_c than ``other``."""
    out = []
    for factor in budgets:
        limit = factor * t_nominal * (1.0 + 1e-9)
        mine = min([p for t, p in front if t <= limit] + [p_nominal])
        theirs = min([p for t, p in other if t <= limit] + [p_nominal])
        if mine > theirs + 1e-12:
            out.append(float(factor))
    return out


# ----------------------------------------------------------------------------- prose helpers
def pct(x: float | None) -> str:
    """A fraction as a whole percentage, ``-`` for None or NaN."""
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100.0 * x:.0f}%"


def metres(x: float) -> str:
    """A clearance in metres; round-off violations below half a millimetre print as 0.000."""
    return "0.000" if abs(x) < 5e-4 else f"{x:.3f}"


def span(values: Sequence[float], digits: int = 3) -> str:
    """``lo-hi`` of the values, or the single value when they are all equal at that precision."""
    lo, hi = f"{min(values):.{digits}f}", f"{max(values):.{digits}f}"
    return lo if lo == hi else f"{lo}-{hi}"


def select_rows(h: dict, **match: Any) -> list[dict]:
    """The rows of headline ``h`` whose fields equal ``match``."""
    return [r for r in h["rows"] if all(r.get(k) == v for k, v in match.items())]


def same_as_nominal(row: dict, nominal: dict) -> bool:
    """Whether a plan's row has the nominal plan's T (to 1e-6 s) and P_c (to 1e-9)."""
    return abs(row["T"] - nominal["T"]) < 1e-6 and abs(row["P_c"] - nominal["P_c"]) < 1e-9
