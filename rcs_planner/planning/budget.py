"""Plans that meet a budget: the lowest-risk plan within a travel time, or the fastest within a risk.

The cost stays the RCS regularizer; a budget only chooses its weight alpha (and the homotopy
class). :func:`plan_within_budget` first plans the nominal path (alpha = 0), then climbs a ladder
of weights in several chains, each solve warm-started from the previous one of its chain
(continuation in alpha): the planner's multi-start, and one chain from each swing to either side
of the start-goal line at 2, 4 and 6 safe distances (:func:`rcs_planner.planning.guesses.swing_guesses`,
the shape of the best open-loop paths on crossing-obstacle layouts: homotopy classes the
multi-start's continuation does not reach). There is one set of chains for each per-obstacle
weighting of the penalty (``risk.obstacle_weights``: the scene's own first, then the other), and a
chain that reaches the path of another of its set is dropped. Every solved plan is priced by its
exact collision probability (:func:`rcs_planner.planning.planner.plan_risk_estimate`).
Between the last rung that meets the budget and the first that does not, each chain's weight is
refined by bisection on a log scale. The number of solves is bounded (``max_solves``) and reported.

- ``time_budget`` F: the plan of lowest P_c with t_f <= F * T_nominal;
- ``risk_budget`` P: the fastest plan with P_c <= P, or the status ``risk_unattainable`` with the
  safest plan found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rcs_planner.planning.guesses import swing_guesses
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import ScenePlanner, attach_risk
from rcs_planner.planning.scene import OBSTACLE_WEIGHTS, Scene

__all__ = ["RISK_UNATTAINABLE", "BudgetResult", "check_risk_budget", "check_time_budget", "plan_within_budget"]

#: the weights tried in turn, after the nominal plan
LADDER = (0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
#: lateral offsets of the swing guesses, in safe distances
SWING_OFFSETS = (2.0, 4.0, 6.0)
#: bisection steps of the weight after the ladder
BISECTIONS = 4


def check_time_budget(value: float, name: str = "time_budget") -> float:
    """``value`` as a time budget factor F >= 1, or ValueError naming ``name``."""
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number >= 1, got {value!r}") from None
    if not math.isfinite(f) or f < 1.0:
        raise ValueError(f"{name}: must be a finite factor >= 1 of the nominal travel time, got {value!r}")
    return f


def check_risk_budget(value: float, name: str = "risk_budget") -> float:
    """``value`` as a collision probability budget in (0, 1), or ValueError naming ``name``."""
    try:
        p = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a probability in (0, 1), got {value!r}") from None
    if not (0.0 < p < 1.0):
        raise ValueError(f"{name}: must be a collision probability in (0, 1), got {value!r}")
    return p


#: the status of a risk budget that no plan found meets (the safest plan is returned)
RISK_UNATTAINABLE = "risk_unattainable"


@dataclass
class BudgetResult:
    """The plan chosen for a budget, and how it was found."""

    plan: Plan
    #: ``solved``, ``risk_unattainable`` (risk budget: the safest plan found misses it), or the
    #: status of the nominal plan when that failed
    status: str
    weight_used: float
    nominal_travel_time: float
    #: ``{"kind": "time" | "risk", "value": F or P}``
    budget: dict
    solves: int
    #: every solved (weight, t_f, P_c) tried, in order
    tried: list[tuple[float, float, float]] = field(default_factory=list)
    #: the per-obstacle weighting of the chosen plan (``risk.obstacle_weights``)
    obstacle_weights: str = "uniform"


def plan_within_budget(planner: ScenePlanner, scene: Scene, *, time_budget: float | None = None,
                       risk_budget: float | None = None, max_solves: int = 200) -> BudgetResult:
    """The plan of ``scene`` that meets one budget; see the module docstring."""
    if (time_budget is None) == (risk_budget is None):
        raise ValueError("budget: give exactly one of time_budget and risk_budget")
    if time_budget is not None:
        time_budget = check_time_budget(time_budget)
        budget = {"kind": "time", "value": time_budget}
    else:
        risk_budget = check_risk_budget(risk_budget)
        budget = {"kind": "risk", "value": risk_budget}
    if not isinstance(max_solves, int) or max_solves < 2:
        raise ValueError(f"max_solves: must be an integer >= 2, got {max_solves!r}")
    solves = 0
    tried: list[tuple[float, float, float]] = []
    candidates: list[tuple[float, str, Plan]] = []

    def priced(plan: Plan, weight: float, weighting: str) -> Plan:
        nonlocal solves
        solves += 1
        if plan.solved:
            attach_risk(scene, plan)
            tried.append((weight, float(plan.travel_time), float(plan.collision_probability)))
            candidates.append((weight, weighting, plan))
        return plan

    own = scene.risk.obstacle_weights
    nominal = priced(planner.plan(scene.with_risk(weight=0.0)), 0.0, own)
    if not nominal.solved:
        return BudgetResult(nominal, nominal.status.value, 0.0, math.nan, budget, solves, tried, own)
    t_nominal = float(nominal.travel_time)

    def meets(plan: Plan) -> bool:
        if time_budget is not None:
            return plan.travel_time <= time_budget * t_nominal * (1.0 + 1e-9)
        return plan.collision_probability <= risk_budget

    def better(a: Plan, b: Plan | None) -> bool:
        """Whether ``a`` is preferable to ``b`` among plans that meet the budget."""
        if b is None:
            return True
        if time_budget is not None:
            return (a.collision_probability, a.travel_time) < (b.collision_probability, b.travel_time)
        return (a.travel_time, a.collision_probability) < (b.travel_time, b.collision_probability)

    # chains continued in the weight, for each per-obstacle weighting: the planner's multi-start, and
    # one from each swing to either side (homotopy classes the multi-start's continuation does not reach)
    intervals = planner.settings.intervals
    swings = [g for d in SWING_OFFSETS for g in swing_guesses(scene, intervals, d * scene.safe_distance)]
    weightings = [own] + [w for w in OBSTACLE_WEIGHTS if w != own]
    chains = [_Chain(w, None if k == 0 else swings[k - 1], nominal if k == 0 else None)
              for w in weightings for k in range(len(swings) + 1)]

    def step(chain: _Chain, weight: float, start: Plan | None) -> Plan:
        s = scene.with_risk(weight=weight, obstacle_weights=chain.weighting)
        if start is not None:
            return priced(planner.plan(s, warm_start=start), weight, chain.weighting)
        return priced(planner.plan(s, guesses=[chain.guess]), weight, chain.weighting)

    for weight in LADDER:
        reached: list[tuple[str, Plan]] = []
        for chain in chains:
            if solves >= max_solves or chain.done(time_budget is not None):
                continue
            plan = step(chain, weight, chain.plan)
            if not plan.solved:
                continue
            chain.plan = plan
            (chain.met if meets(plan) else chain.missed).append((weight, plan))
            # a chain that has joined another of its weighting repeats it from here on
            if any(w == chain.weighting and _same_path(plan, other) for w, other in reached):
                chain.merged = True
            else:
                reached.append((chain.weighting, plan))
    # bisection on a log scale of the weight, between the rungs where each chain switched
    for chain in chains:
        if chain.merged or not chain.met or not chain.missed:
            continue
        if time_budget is not None:  # the largest weight that meets the time budget
            (lo, start), hi = max(chain.met, key=lambda wp: wp[0]), min(w for w, _p in chain.missed)
        else:  # the smallest weight that meets the risk budget
            (lo, start), hi = max(chain.missed, key=lambda wp: wp[0]), min(w for w, _p in chain.met)
        for _ in range(BISECTIONS):
            if solves >= max_solves or not 0.0 < lo < hi:
                break
            mid = math.sqrt(lo * hi)
            plan = step(chain, mid, start)
            if not plan.solved:
                break
            below = meets(plan) if time_budget is not None else not meets(plan)
            lo, hi = (mid, hi) if below else (lo, mid)
            start = plan
    best: Plan | None = None
    best_weight, best_weighting = 0.0, own
    for weight, weighting, plan in candidates:
        if meets(plan) and better(plan, best):
            best, best_weight, best_weighting = plan, weight, weighting
    status = "solved"
    if best is None:  # risk budget missed by every plan: the safest one
        best_weight, best_weighting, best = min(
            candidates, key=lambda wp: (wp[2].collision_probability, wp[2].travel_time))
        status = RISK_UNATTAINABLE
    return BudgetResult(best, status, float(best_weight), t_nominal, budget, solves, tried, best_weighting)


@dataclass
class _Chain:
    """One chain of the search: its per-obstacle weighting, the swing guess it starts from (None:
    the planner's multi-start, continued from the nominal plan) and where it has got to."""

    weighting: str
    guess: object
    plan: Plan | None
    met: list[tuple[float, Plan]] = field(default_factory=list)
    missed: list[tuple[float, Plan]] = field(default_factory=list)
    #: it reached the path of another chain of its weighting, and would repeat it
    merged: bool = False

    def done(self, time_budget: bool) -> bool:
        """More weight buys risk with time: a chain past the time budget, or within the risk budget,
        is done; so is a merged one."""
        return self.merged or bool(self.missed if time_budget else self.met)


def _same_path(a: Plan, b: Plan, tol: float = 1e-3) -> bool:
    """Whether two plans follow the same path: the same knots to ``tol`` (m, s)."""
    return (a.t.shape == b.t.shape and abs(float(a.travel_time) - float(b.travel_time)) <= tol
            and float(np.max(np.abs(a.positions - b.positions))) <= tol)
