"""Bookkeeping of the planner node, free of ROS: obstacle estimates, relevance, drift, conflicts.

The node (:mod:`rcs_planner.node`) stores what its subscriptions receive in these plain
objects and, on its planning timer, asks them for the obstacles to plan with. Times are
float seconds of one clock (the node's); an :class:`Estimate` keeps both the time the
estimate refers to (the message stamp) and the time it was received, which decides when a
track is dropped.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .plan import Plan
from .risk import min_clearance
from .scene import Obstacle

__all__ = [
    "CloudSnapshot",
    "Estimate",
    "TrackTable",
    "drift",
    "inside_safe_distance",
    "reference_path",
    "select_relevant",
]



@dataclass(frozen=True)
class Estimate:
    """One obstacle estimate: the obstacle as it was at ``stamp``, received at ``received``."""

    obstacle: Obstacle
    stamp: float
    received: float

    def at(self, t: float) -> Obstacle:
        """The obstacle propagated along its nominal velocity from its stamp to time ``t``."""
        return self.obstacle.propagated(float(t) - self.stamp)


class TrackTable:
    """The latest estimate of each track, keyed by track id; a track expires without updates."""

    def __init__(self) -> None:
        self._tracks: dict[str, Estimate] = {}

    def update(self, obstacle: Obstacle, stamp: float, received: float) -> None:
        """Store ``obstacle`` (at ``stamp``) as the latest estimate of track ``obstacle.id``."""
        if not obstacle.id:
            raise ValueError("track '': an obstacle needs an id to be tracked")
        self._tracks[obstacle.id] = Estimate(obstacle, float(stamp), float(received))

    def expire(self, now: float, timeout: float) -> list[str]:
        """Drop the tracks not updated for more than ``timeout`` seconds before ``now``; their ids."""
        old = [key for key, est in self._tracks.items() if now - est.received > timeout]
        for key in old:
            del self._tracks[key]
        return old

    def estimates(self) -> list[Estimate]:
        """The current estimates, ordered by track id (a stable order keeps the NLP structure)."""
        return [self._tracks[key] for key in sorted(self._tracks)]

    def __len__(self) -> int:
        return len(self._tracks)

    def __contains__(self, track_id: object) -> bool:
        return track_id in self._tracks


@dataclass(frozen=True)
class CloudSnapshot:
    """All obstacles of one point cloud; a newer snapshot replaces it as a whole."""

    estimates: tuple[Estimate, ...]
    received: float

    @classmethod
    def of(cls, obstacles: Iterable[Obstacle], stamp: float, received: float) -> CloudSnapshot:
        """A snapshot of ``obstacles`` that were observed at ``stamp``."""
        return cls(tuple(Estimate(ob, float(stamp), float(received)) for ob in obstacles), float(received))

    def expired(self, now: float, timeout: float) -> bool:
        """True when the snapshot is older than ``timeout`` seconds at ``now``."""
        return now - self.received > timeout


def reference_path(start: Sequence[float], goal: Sequence[float], max_speed: float,
                   plan: Plan | None = None, shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Knot times (from now) and positions of the path the robot is expected to follow.

    With ``plan`` that is the plan from ``shift`` seconds after its start on; without one (or
    when the plan is over), the straight segment from ``start`` to ``goal`` at ``max_speed``.
    """
    if max_speed <= 0.0 or not math.isfinite(max_speed):
        raise ValueError(f"max_speed: must be finite and > 0, got {max_speed}")
    if plan is not None and shift < float(plan.t[-1]):
        shift = max(float(shift), 0.0)
        later = plan.t > shift
        t = np.concatenate([[0.0], plan.t[later] - shift])
        xy = np.vstack([plan.position_at(shift)[None, :], plan.positions[later]])
        return t, xy
    a = np.asarray(start, dtype=float)
    b = np.asarray(goal, dtype=float)
    duration = max(float(np.hypot(*(b - a))) / max_speed, 1e-6)
    return np.array([0.0, duration]), np.vstack([a, b])


def select_relevant(obstacles: Sequence[Obstacle], safe_distance: float, max_count: int,
                    t: np.ndarray, xy: np.ndarray) -> tuple[list[Obstacle], list[Obstacle]]:
    """Split ``obstacles`` into the ``max_count`` most relevant and the rest.

    Relevance is the closest approach (nominal motion, exact between knots) to the reference
    path ``(t, xy)``, minus the obstacle's safe distance: the smaller, the more relevant. Both
    lists keep the input order.
    """
    if max_count < 0:
        raise ValueError(f"max_obstacles: must be >= 0, got {max_count}")
    if len(obstacles) <= max_count:
        return list(obstacles), []
    gaps = [min_clearance(t, xy, [ob], [safe_distance if ob.radius is None else ob.radius]) for ob in obstacles]
    order = np.argsort(np.asarray(gaps), kind="stable")
    keep = set(order[:max_count].tolist())
    kept = [ob for i, ob in enumerate(obstacles) if i in keep]
    dropped = [ob for i, ob in enumerate(obstacles) if i not in keep]
    return kept, dropped


def inside_safe_distance(point: Sequence[float], obstacles: Sequence[Obstacle],
                         safe_distance: float) -> Obstacle | None:
    """The first obstacle whose safe distance contains ``point`` now, or None."""
    p = np.asarray(point, dtype=float)
    for ob in obstacles:
        radius = safe_distance if ob.radius is None else ob.radius
        if float(np.hypot(*(p - np.asarray(ob.position)))) < radius:
            return ob
    return None


def drift(plan: Plan, plan_start: float, now: float, robot_xy: Sequence[float]) -> float:
    """Distance between the robot and where ``plan`` (started at ``plan_start``) puts it at ``now``."""
    expected = plan.position_at(float(now) - float(plan_start))
    return float(np.hypot(*(np.asarray(robot_xy, dtype=float) - expected)))
