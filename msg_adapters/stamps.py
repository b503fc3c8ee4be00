"""Conversions between float seconds and builtin_interfaces Time / Duration.

Float seconds are what the planner uses; ``builtin_interfaces`` messages are what goes
on the wire. No rclpy ``Time`` objects are involved, so these work without ``rclpy.init``.
"""

from __future__ import annotations

import math
import numbers

from builtin_interfaces.msg import Duration, Time

_NS = 1_000_000_000
_INT32_MAX = 2**31 - 1


def stamp_to_seconds(stamp: Time | Duration | float | int) -> float:
    """Seconds of a ``builtin_interfaces`` Time or Duration (a plain number is returned as float)."""
    if isinstance(stamp, numbers.Real) and not isinstance(stamp, bool):
        return float(stamp)
    try:
        sec, nanosec = stamp.sec, stamp.nanosec
    except AttributeError:
        raise TypeError(f"expected builtin_interfaces Time/Duration or float seconds, got {type(stamp).__name__}") \
            from None
    return float(sec) + float(nanosec) * 1e-9


def _split(t: float, what: str) -> tuple[int, int]:
    """(sec, nanosec) with 0 <= nanosec < 1e9 and sec = floor(t), without going through t * 1e9."""
    if isinstance(t, bool) or not isinstance(t, numbers.Real):
        raise ValueError(f"{what}: expected float seconds, got {t!r}")
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f"{what}: must be finite, got {t}")
    sec = math.floor(t)
    nanosec = int(round((t - sec) * _NS))  # t - floor(t) is exact in binary floating point
    if nanosec >= _NS:
        sec, nanosec = sec + 1, nanosec - _NS
    if not -_INT32_MAX - 1 <= sec <= _INT32_MAX:
        raise ValueError(f"{what}: {t} s does not fit the int32 sec field")
    return int(sec), nanosec


def seconds_to_stamp(t: float) -> Time:
    """A ``builtin_interfaces/Time`` for ``t`` seconds (t >= 0, finite; rounded to the nanosecond)."""
    if isinstance(t, numbers.Real) and not isinstance(t, bool) and t < 0.0:
        raise ValueError(f"stamp: time must be >= 0, got {t}")
    sec, nanosec = _split(t, "stamp")
    return Time(sec=sec, nanosec=nanosec)


def seconds_to_duration(t: float) -> Duration:
    """A ``builtin_interfaces/Duration`` for ``t`` seconds (negative allowed: sec = floor(t), nanosec >= 0)."""
    sec, nanosec = _split(t, "duration")
    return Duration(sec=sec, nanosec=nanosec)
