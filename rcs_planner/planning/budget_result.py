"""The result of a budget search (:mod:`rcs_planner.planning.budget`): the chosen plan, how it was
found, and the risk settings that solve it again."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rcs_planner.planning.budget_variants import VARIANT_KEYS
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.scene import TRACK_WIDTH, Scene

__all__ = ["BudgetResult", "budget_spec"]


@dataclass
class BudgetResult:
    """The plan chosen for a budget, and how it was found."""

    plan: Plan
    #: ``solved``, ``risk_unattainable`` (risk budget: the safest plan found misses it),
    #: ``interrupted`` (ended early: the best plan so far), or the status of the nominal plan when
    #: that failed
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
    #: the chosen plan's factor of each obstacle's weight, in the scene's obstacle order (time
    #: budgets); None: all 1
    obstacle_weight_factors: tuple[float, ...] | None = None
    #: the ids of the scene's obstacles, in the same order
    obstacle_ids: tuple[str, ...] = ()
    #: the bound of the travel time the chosen plan was solved with (time budgets); None: free
    travel_time_bound: float | None = None
    #: whether the chosen plan's penalty has the track relevance (``risk.track_relevance``)
    track_relevance: bool = False
    #: the chosen plan's spread relevance k (``risk.relevance_spread``; 0: none)
    relevance_spread: float = 0.0
    #: the bound on the search's wall time ended it (``max_time_s``): its best plan so far
    time_limited: bool = False
    #: the width of the chosen plan's track relevance (``risk.track_width``), in safe distances
    track_width: float = TRACK_WIDTH
    #: the chosen plan's time-varying obstacle weights (``risk.time_weights``, rows in the scene's
    #: obstacle order; fitted to a path), with the time of the first and the time between two;
    #: None: none
    time_weights: tuple[tuple[float, ...], ...] | None = None
    time_weight_start: float = 0.0
    time_weight_step: float = 1.0

    def report(self) -> dict:
        """What the search reports with its plan (JSON types): the budget's kind and value, the
        solves (and whether its time ran out), and the chosen plan's penalty variant and travel-time
        bound."""
        return dict(self.budget, solves=self.solves, time_limited=self.time_limited,
                    obstacle_weight_factors=None if self.obstacle_weight_factors is None
                    else list(self.obstacle_weight_factors),
                    time_weights=None if self.time_weights is None else [list(row) for row in self.time_weights],
                    time_weight_start=self.time_weight_start, time_weight_step=self.time_weight_step,
                    travel_time_bound=self.travel_time_bound, **self.variant())

    def variant(self) -> dict:
        """The chosen plan's penalty variant, by its risk settings (:data:`VARIANT_KEYS`)."""
        return {k: getattr(self, k) for k in VARIANT_KEYS}

    def risk_settings(self, scene: Scene) -> dict:
        """The chosen plan's risk settings for :meth:`Scene.with_risk` of ``scene``, a later scene of
        the same obstacles. Factors and rows of time weights follow the obstacle ids when those are
        unique (a new obstacle: factor 1, the mean row of time weights), else the obstacle order when
        the count is the same; else they are dropped. The time weights keep their times: a later scene's caller shifts
        ``time_weight_start`` by the time since (as it does the travel time bound)."""
        return {"weight": self.weight_used, "obstacle_weight_factors": self._for(scene, self.obstacle_weight_factors),
                "time_weights": self._for(scene, self.time_weights), "time_weight_start": self.time_weight_start,
                "time_weight_step": self.time_weight_step, "travel_time_bound": self.travel_time_bound,
                **self.variant()}

    def _for(self, scene: Scene, values: tuple | None) -> tuple | None:
        """Per-obstacle ``values`` (factors, or rows of time weights) for ``scene``'s obstacles: by id
        when ids are unique, else in order when the count is the same; else None. A new obstacle gets
        the factor 1, or the mean row of the time weights (fitted weights have their own scale, which
        a row of 1 would not match)."""
        if values is None:
            return None
        ids = [o.id for o in scene.obstacles]
        if _unique_ids(self.obstacle_ids) and _unique_ids(ids):
            by_id = dict(zip(self.obstacle_ids, values))
            rows = bool(values) and isinstance(values[0], tuple)
            new = tuple(float(v) for v in np.mean(np.asarray(values, float), axis=0)) if rows else 1.0
            return tuple(by_id.get(i, new) for i in ids)
        return tuple(values) if len(ids) == len(values) else None


def _unique_ids(ids) -> bool:
    """Whether obstacle ids are all given and all different."""
    return all(ids) and len(set(ids)) == len(ids)


def budget_spec(time_budget: float | None, risk_budget: float | None) -> dict:
    """A budget as results and reports give it: ``{"kind": "time", "value": F}``, or without a time
    budget ``{"kind": "risk", "value": P}``."""
    if time_budget is not None:
        return {"kind": "time", "value": time_budget}
    return {"kind": "risk", "value": risk_budget}
