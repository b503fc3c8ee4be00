"""The penalty variants a budget search tries (:mod:`rcs_planner.planning.budget`): each per-obstacle
weighting (``risk.obstacle_weights``) with each of three relevances, and the risk settings that name
a plan's variant."""

from __future__ import annotations

from rcs_planner.planning.plan import Plan
from rcs_planner.planning.scene import OBSTACLE_WEIGHTS, TRACK_WIDTH, Scene

__all__ = ["RELEVANCES", "SEARCH_SPREAD", "SEARCH_TRACK_WIDTH", "TIME_WEIGHT_KEYS", "VARIANT_KEYS", "relevance_of",
           "variant", "variant_of", "variants"]


#: the risk settings of time-varying obstacle weights (``risk.time_weights``), which a factor search keeps
TIME_WEIGHT_KEYS = ("time_weights", "time_weight_start", "time_weight_step")
#: the penalty variants a budget search tries, by the risk settings that make them
VARIANT_KEYS = ("obstacle_weights", "track_relevance", "relevance_spread", "track_width")
#: the spread relevance's k (``risk.relevance_spread``) the search tries, with the track relevance
SEARCH_SPREAD = 0.25
#: the track relevance's width (``risk.track_width``, in safe distances) the search tries with the
#: spread relevance: narrower than the default, it counts an obstacle's sensitivity mostly while
#: the path is in the obstacle's strip, whose collision probability grows with the time spent there
#: (with it, N = 10 at +10% came to 91.5% of the limit's reduction from 89.4%; alone, it lost the
#: layout ``late`` at +10%: 80% against 93%)
SEARCH_TRACK_WIDTH = 1.25
#: the relevances the search tries, as (``risk.track_relevance``, ``risk.relevance_spread``,
#: ``risk.track_width``): the paper's, the track relevance, and the narrower track relevance with
#: the spread relevance
RELEVANCES = ((False, 0.0, TRACK_WIDTH), (True, 0.0, TRACK_WIDTH), (True, SEARCH_SPREAD, SEARCH_TRACK_WIDTH))


def variant(weighting: str, track: bool, spread: float, width: float) -> dict:
    """The risk settings of one penalty variant (a width without the track relevance is moot: the
    default's)."""
    return {"obstacle_weights": weighting, "track_relevance": track, "relevance_spread": spread,
            "track_width": width if track else TRACK_WIDTH}


def variants(scene: Scene) -> list[dict]:
    """The penalty variants of a budget search of ``scene``, its own first: each per-obstacle
    weighting (``risk.obstacle_weights``) with each of :data:`RELEVANCES`."""
    out = [variant(*(getattr(scene.risk, k) for k in VARIANT_KEYS))]
    for track, spread, width in RELEVANCES:
        for weighting in OBSTACLE_WEIGHTS:
            v = variant(weighting, track, spread, width)
            if v not in out:
                out.append(v)
    return out


def relevance_of(plan: Plan) -> tuple[bool, float, float]:
    """The (track relevance, spread relevance, track width) a plan was solved with."""
    r = plan.settings["risk"]
    v = variant(r["obstacle_weights"], r["track_relevance"], r["relevance_spread"], r["track_width"])
    return v["track_relevance"], v["relevance_spread"], v["track_width"]


def variant_of(plan: Plan) -> dict:
    """The penalty variant a plan was solved with, from its risk settings."""
    r = plan.settings["risk"]
    return {k: r[k] for k in VARIANT_KEYS}
