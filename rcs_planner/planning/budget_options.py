"""Checks of a budget search's options (:mod:`rcs_planner.planning.budget`): the time budget, the risk
budget and the bound on its wall time, each refused with a message that names the option."""

from __future__ import annotations

import math

__all__ = ["check_risk_budget", "check_search_time", "check_time_budget"]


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


def check_search_time(value: float, name: str = "max_time_s") -> float:
    """``value`` as a bound on a search's wall time, s (finite, > 0), or ValueError naming ``name``."""
    try:
        t = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number of seconds > 0, got {value!r}") from None
    if not (math.isfinite(t) and t > 0.0):
        raise ValueError(f"{name}: must be a finite number of seconds > 0, got {value!r}")
    return t
