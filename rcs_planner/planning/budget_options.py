"""Checks of a budget search's options (:mod:`rcs_planner.planning.budget`): the time budget, the risk
budget and the bound on its wall time, each refused with a message that names the option."""

from __future__ import annotations

import math

__all__ = ["check_risk_budget", "check_search_time", "check_time_budget"]


def _checked(value: float, name: str, expected: str, valid, must: str) -> float:
    """``value`` as a float for which ``valid`` holds, or ValueError naming ``name``: ``expected`` what
    a number it must be, ``must`` what it must be when it is a number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {expected}, got {value!r}") from None
    if not valid(x):
        raise ValueError(f"{name}: must be {must}, got {value!r}")
    return x


def check_time_budget(value: float, name: str = "time_budget") -> float:
    """``value`` as a time budget factor F >= 1, or ValueError naming ``name``."""
    return _checked(value, name, "a number >= 1", lambda f: math.isfinite(f) and f >= 1.0,
                    "a finite factor >= 1 of the nominal travel time")


def check_risk_budget(value: float, name: str = "risk_budget") -> float:
    """``value`` as a collision probability budget in (0, 1), or ValueError naming ``name``."""
    return _checked(value, name, "a probability in (0, 1)", lambda p: 0.0 < p < 1.0,
                    "a collision probability in (0, 1)")


def check_search_time(value: float, name: str = "max_time_s") -> float:
    """``value`` as a bound on a search's wall time, s (finite, > 0), or ValueError naming ``name``."""
    return _checked(value, name, "a number of seconds > 0", lambda t: math.isfinite(t) and t > 0.0,
                    "a finite number of seconds > 0")
