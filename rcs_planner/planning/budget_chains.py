"""The bookkeeping of a budget search (:mod:`rcs_planner.planning.budget`): its chains of solves,
the halving of them, the orders in which it ranks plans, and the order in which its factor search
visits obstacles."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from rcs_planner.planning.exact_risk import plan_collision_risk
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.scene import Scene

__all__ = ["Chain", "fastest", "halve", "lowest", "obstacles_by_risk", "other_paths", "risk_first", "same_path",
           "time_first"]


def risk_first(plan: Plan) -> tuple[float, float]:
    """A time budget's order of plans: by P_c, then the faster."""
    return plan.collision_probability, plan.travel_time


def time_first(plan: Plan) -> tuple[float, float]:
    """A risk budget's order of plans: by travel time, then the safer."""
    return plan.travel_time, plan.collision_probability


def lowest(plans: Sequence[Plan]) -> Plan | None:
    """The plan of lowest P_c (then the faster), or None without plans."""
    return min(plans, key=risk_first, default=None)


def lowest_meeting(plans: Sequence[Plan], meets: Callable[[Plan], bool]) -> Plan | None:
    """The :func:`lowest` of the ``plans`` that ``meets`` the budget, or None without one."""
    return lowest([plan for plan in plans if meets(plan)])


def fastest(plans: Sequence[Plan]) -> Plan | None:
    """The fastest plan (then the safer), or None without plans."""
    return min(plans, key=time_first, default=None)


def obstacles_by_risk(scene: Scene, plan: Plan) -> list[int]:
    """The indices of ``scene``'s obstacles by each one's own collision probability along ``plan``
    (the obstacle alone, priced as :func:`~rcs_planner.planning.exact_risk.plan_collision_risk` prices
    a plan), highest first; ties keep the scene's order."""
    own = [plan_collision_risk(scene.with_(obstacles=(ob,)), plan.t, plan.positions).value for ob in scene.obstacles]
    return sorted(range(len(own)), key=lambda i: -own[i])


@dataclass
class Chain:
    """One chain of the search: its penalty variant, the swing guess it starts from (None: the
    planner's multi-start, continued from the nominal plan) and where it has got to."""

    variant: dict
    guess: object
    plan: Plan | None
    met: list[tuple[float, Plan]] = field(default_factory=list)
    missed: list[tuple[float, Plan]] = field(default_factory=list)
    #: it reached the path of another chain of its variant, and would repeat it
    merged: bool = False
    #: it starts from the guide, the safest open-loop path found quickly
    guided: bool = False
    #: it fell into the worse half of a halving (:func:`halve`) and climbs no further
    stopped: bool = False


def halve(chains: list[Chain], meets: Callable[[Plan], bool]) -> None:
    """Stop the worse half of ``chains`` (fewer when their count is odd): the plans that miss the
    budget first, then by exact P_c."""
    ranked = sorted(chains, key=lambda chain: (not meets(chain.plan), chain.plan.collision_probability))
    for chain in ranked[math.ceil(len(ranked) / 2):]:
        chain.stopped = True


def other_paths(plans: Sequence[Plan | None], known: Sequence[Plan]) -> list[Plan]:
    """The ``plans`` (None skipped) that follow no path of ``known`` nor an earlier one of them."""
    out: list[Plan] = []
    for plan in plans:
        if plan is not None and not any(same_path(plan, other) for other in [*known, *out]):
            out.append(plan)
    return out


def same_path(a: Plan, b: Plan, tol: float = 1e-3) -> bool:
    """Whether two plans follow the same path: the same knots to ``tol`` (m, s)."""
    return (a.t.shape == b.t.shape and abs(float(a.travel_time) - float(b.travel_time)) <= tol
            and float(np.max(np.abs(a.positions - b.positions))) <= tol)
