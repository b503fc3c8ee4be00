"""Obstacles as arrays, their plausibility, and which of them matter for a path.

A cloud of thousands of points stays in the column form of :class:`ObstacleArrays` through
conversion, checks and selection; only the obstacles kept for a plan become
:class:`~rcs_planner.planning.scene.Obstacle` objects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from rcs_planner.planning.plan import Plan
from rcs_planner.planning.risk import clearances
from rcs_planner.planning.scene import Obstacle

__all__ = [
    "ObstacleArrays",
    "crossing_times",
    "crossing_weights",
    "drift",
    "implausible",
    "inside_safe_distance",
    "reference_path",
    "relevance_gaps",
    "select_relevant",
    "select_relevant_index",
    "spread_rates",
    "track_normals",
]


@dataclass(frozen=True)
class ObstacleArrays:
    """Obstacles as columns: ids (N,), positions, velocities and velocity variances (N, 2), safe
    distances (N,) with NaN where an obstacle has none of its own (the scene's applies).

    A cloud of thousands of points stays in this form through conversion and selection; only
    the obstacles kept for a plan become :class:`~rcs_planner.planning.scene.Obstacle` objects.
    """

    ids: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    variance: np.ndarray
    radius: np.ndarray

    @classmethod
    def empty(cls) -> ObstacleArrays:
        """No obstacles."""
        return cls(np.zeros(0, dtype=str), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))

    @classmethod
    def of(cls, obstacles: Sequence[Obstacle]) -> ObstacleArrays:
        """The columns of ``obstacles``."""
        if not obstacles:
            return cls.empty()
        return cls(
            ids=np.array([o.id for o in obstacles], dtype=str),
            position=np.array([o.position for o in obstacles], dtype=float).reshape(-1, 2),
            velocity=np.array([o.velocity for o in obstacles], dtype=float).reshape(-1, 2),
            variance=np.array([o.velocity_variance for o in obstacles], dtype=float).reshape(-1, 2),
            radius=np.array([math.nan if o.radius is None else o.radius for o in obstacles], dtype=float),
        )

    @classmethod
    def concat(cls, parts: Sequence[ObstacleArrays]) -> ObstacleArrays:
        """The obstacles of every part, in order."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty()
        if len(parts) == 1:
            return parts[0]
        return cls(np.concatenate([p.ids for p in parts]), np.vstack([p.position for p in parts]),
                   np.vstack([p.velocity for p in parts]), np.vstack([p.variance for p in parts]),
                   np.concatenate([p.radius for p in parts]))

    def __len__(self) -> int:
        return int(self.position.shape[0])

    def propagated(self, dt) -> ObstacleArrays:
        """Positions moved ``dt`` seconds (a number, or one per obstacle) along the velocities."""
        dt = np.asarray(dt, dtype=float).reshape(-1, 1)
        return replace(self, position=self.position + dt * self.velocity)

    def take(self, index) -> ObstacleArrays:
        """The obstacles at ``index`` (an index array or a boolean mask), in that order."""
        return ObstacleArrays(self.ids[index], self.position[index], self.velocity[index], self.variance[index],
                              self.radius[index])

    def safe_distances(self, default: float) -> np.ndarray:
        """Each obstacle's safe distance, ``default`` where it has none."""
        return np.where(np.isnan(self.radius), float(default), self.radius)

    def obstacles(self) -> list[Obstacle]:
        """:class:`~rcs_planner.planning.scene.Obstacle` objects, one per row."""
        return [Obstacle(position=(px, py), velocity=(vx, vy), velocity_variance=(a, b), id=i,
                         radius=None if r != r else r)  # r != r: NaN, no radius of its own
                for (px, py), (vx, vy), (a, b), r, i in zip(self.position.tolist(), self.velocity.tolist(),
                                                            self.variance.tolist(), self.radius.tolist(),
                                                            self.ids.tolist())]


def implausible(arrays: ObstacleArrays, max_speed: float, max_variance: float) -> str | None:
    """Why the first physically implausible obstacle is (a speed above ``max_speed`` or a velocity
    variance above ``max_variance``), naming its track, or None when all are plausible."""
    if not len(arrays):
        return None
    speed = np.hypot(arrays.velocity[:, 0], arrays.velocity[:, 1])
    bad = np.flatnonzero(~(speed <= max_speed))
    if bad.size:
        i = int(bad[0])
        return (f"track {str(arrays.ids[i])!r}: speed {speed[i]:.6g} m/s is above max_obstacle_speed = "
                f"{max_speed:g} m/s")
    worst = np.max(arrays.variance, axis=1)
    bad = np.flatnonzero(~(worst <= max_variance))
    if bad.size:
        i = int(bad[0])
        return (f"track {str(arrays.ids[i])!r}: velocity variance {worst[i]:.6g} m^2/s^2 is above "
                f"max_velocity_variance = {max_variance:g} m^2/s^2")
    return None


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


def relevance_gaps(arrays: ObstacleArrays, safe_distance: float, t: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Each obstacle's closest approach (nominal motion, exact between knots) to the reference path
    ``(t, xy)`` minus its safe distance: the smaller, the more relevant."""
    return clearances(t, xy, arrays.position, arrays.velocity, arrays.safe_distances(safe_distance))


def select_relevant_index(arrays: ObstacleArrays, safe_distance: float, max_count: int,
                          t: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the ``max_count`` most relevant obstacles (see :func:`relevance_gaps`) and of the
    rest, each in input order (ties keep the earlier obstacle)."""
    if max_count < 0:
        raise ValueError(f"max_obstacles: must be >= 0, got {max_count}")
    n = len(arrays)
    if n <= max_count:
        return np.arange(n), np.zeros(0, dtype=int)
    order = np.argsort(relevance_gaps(arrays, safe_distance, t, xy), kind="stable")
    keep = np.zeros(n, dtype=bool)
    keep[order[:max_count]] = True
    return np.flatnonzero(keep), np.flatnonzero(~keep)


def select_relevant(obstacles: Sequence[Obstacle], safe_distance: float, max_count: int,
                    t: np.ndarray, xy: np.ndarray) -> tuple[list[Obstacle], list[Obstacle]]:
    """Split ``obstacles`` into the ``max_count`` most relevant and the rest.

    Relevance is the closest approach (nominal motion, exact between knots) to the reference
    path ``(t, xy)``, minus the obstacle's safe distance: the smaller, the more relevant. Both
    lists keep the input order.
    """
    kept, dropped = select_relevant_index(ObstacleArrays.of(list(obstacles)), safe_distance, max_count, t, xy)
    return [obstacles[i] for i in kept], [obstacles[i] for i in dropped]


def inside_safe_distance(point: Sequence[float], obstacles: Sequence[Obstacle],
                         safe_distance: float) -> Obstacle | None:
    """The first obstacle whose safe distance contains ``point`` now, or None."""
    p = np.asarray(point, dtype=float)
    for ob in obstacles:
        radius = safe_distance if ob.radius is None else ob.radius
        if float(np.hypot(*(p - np.asarray(ob.position)))) < radius:
            return ob
    return None


#: the weight of obstacle i is (T / 2 / t_i)^CROSSING_WEIGHT_POWER; t_i is at least
#: CROSSING_TIME_FLOOR * T
CROSSING_WEIGHT_POWER = 3.0
CROSSING_TIME_FLOOR = 0.1


def crossing_times(obstacles: Sequence[Obstacle], start: Sequence[float], goal: Sequence[float],
                   max_speed: float) -> np.ndarray:
    """When the straight run from ``start`` to ``goal`` at ``max_speed`` comes closest to each
    obstacle's nominal track, within [0, T] (T the run's duration), shape (N,)."""
    s, g = np.asarray(start, float), np.asarray(goal, float)
    length = float(np.hypot(*(g - s)))
    e = (g - s) / length if length > 1e-9 else np.array([1.0, 0.0])
    times = np.zeros(len(obstacles))
    for i, ob in enumerate(obstacles):
        p0 = np.asarray(ob.position, float) - s
        rel_v = np.asarray(ob.velocity, float) - e * max_speed
        vv = float(rel_v @ rel_v)
        times[i] = 0.0 if vv < 1e-12 else float(np.clip(-(p0 @ rel_v) / vv, 0.0, length / max_speed))
    return times


def crossing_weights(obstacles: Sequence[Obstacle], start: Sequence[float], goal: Sequence[float],
                     max_speed: float) -> np.ndarray:
    """Per-obstacle penalty weights (T / 2 / t_i)^3 of the ``crossing_time`` variant, shape (N,).

    t_i is the :func:`crossing_times` of obstacle i, at least 0.1 T (T the straight run's
    duration). Why the cube: the penalty of a passage at time t grows like t^2 (|S_g| =
    t |sin(bearing)|), while its collision probability, the Gaussian mass of an interval of
    speeds of width 2 r / t, falls like 1 / t; weighting by t^-3 prices early and late passages
    alike, where the uniform weight neglects the early ones.
    """
    length = float(np.hypot(*(np.asarray(goal, float) - np.asarray(start, float))))
    if len(obstacles) == 0 or length <= 0.0:
        return np.ones(len(obstacles))
    horizon = length / max_speed
    times = np.maximum(crossing_times(obstacles, start, goal, max_speed), CROSSING_TIME_FLOOR * horizon)
    return (0.5 * horizon / times) ** CROSSING_WEIGHT_POWER


def spread_rates(obstacles: Sequence[Obstacle]) -> np.ndarray:
    """(N,) growth rate sigma (m/s) of each obstacle's predicted position spread sigma t: the
    standard deviation of its most uncertain velocity component (0 for a certain obstacle)."""
    return np.array([math.sqrt(max(o.velocity_variance)) for o in obstacles], float)


def track_normals(obstacles: Sequence[Obstacle]) -> np.ndarray:
    """(N, 2) unit normals of the obstacles' tracks, the lines their one uncertain velocity component
    moves them along (an uncertain x gives a horizontal track, normal y); 0 for an obstacle with
    two uncertain components or none, which has no track."""
    out = np.zeros((len(obstacles), 2))
    for i, o in enumerate(obstacles):
        vx, vy = o.uncertain
        if vx != vy:
            out[i] = (0.0, 1.0) if vx else (1.0, 0.0)
    return out


def drift(plan: Plan, plan_start: float, now: float, robot_xy: Sequence[float]) -> float:
    """Distance between the robot and where ``plan`` (started at ``plan_start``) puts it at ``now``."""
    expected = plan.position_at(float(now) - float(plan_start))
    return float(np.hypot(*(np.asarray(robot_xy, dtype=float) - expected)))
