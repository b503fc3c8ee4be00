"""The planner's output: an open-loop path with its solve statistics and risk."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rcs_planner.core.solver import Status


@dataclass
class Plan:
    """An open-loop plan in the scene frame, times from 0 at the plan start.

    ``t``, ``x``, ``y`` are the knots; ``heading`` and ``speed`` hold the control of the
    interval that starts at each knot (the last knot repeats the last interval) and
    are None where the model has no such control. ``sensitivity`` is the norm of the
    relevance-weighted constraint sensitivity S_r at each knot.
    """

    status: Status
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray | None
    speed: np.ndarray | None
    travel_time: float
    min_clearance: float
    solve_time: float
    iterations: int
    starts: int
    risk_cost: float
    nominal_cost: float
    sensitivity: np.ndarray
    collision_probability: float | None = None
    #: how ``collision_probability`` was computed: ``exact`` or ``monte_carlo``
    collision_probability_method: str = ""
    #: its standard error (0 for the exact method)
    collision_probability_se: float | None = None
    scene_name: str = ""
    settings: dict = field(default_factory=dict)
    #: the budget search that chose this plan (status, weight_used, obstacle_weights,
    #: obstacle_weight_factors, obstacle_ids, travel_time_bound, nominal_travel_time, solves, kind,
    #: value), None without a budget
    budget: dict | None = None
    #: the core solver's result, for warm starts (None for plans built elsewhere)
    result: object = field(default=None, repr=False)

    @property
    def solved(self) -> bool:
        """True when a feasible optimum was found."""
        return self.status is Status.SOLVED

    @property
    def travel_time_bound(self) -> float | None:
        """The bound of the travel time this plan was solved with (``risk.travel_time_bound`` of its
        settings); None when free or when the plan has no settings."""
        return self.settings["risk"]["travel_time_bound"] if self.settings else None

    @property
    def positions(self) -> np.ndarray:
        """Knot positions, shape (K, 2)."""
        return np.column_stack([self.x, self.y])

    def position_at(self, t) -> np.ndarray:
        """Position at time(s) ``t`` by linear interpolation between knots, clamped to the ends."""
        t = np.asarray(t, dtype=float)
        return np.stack([np.interp(t, self.t, self.x), np.interp(t, self.t, self.y)], axis=-1)

    def velocities(self) -> np.ndarray:
        """Velocity at each knot (the one of the interval it starts; zero at the end), shape (K, 2)."""
        v = np.zeros((self.t.size, 2))
        dt = np.diff(self.t)
        with np.errstate(divide="ignore", invalid="ignore"):
            v[:-1, 0] = np.where(dt > 0, np.diff(self.x) / dt, 0.0)
            v[:-1, 1] = np.where(dt > 0, np.diff(self.y) / dt, 0.0)
        return v

    def headings(self) -> np.ndarray:
        """Heading at each knot: the model's heading if it has one, else the direction of motion."""
        if self.heading is not None:
            return np.asarray(self.heading, dtype=float)
        v = self.velocities()
        h = np.arctan2(v[:, 1], v[:, 0])
        if h.size > 1:
            h[-1] = h[-2]
        return h

    def closest_approach_time(self, obstacles, safe_distances=None, samples: int | None = None) -> float:
        """The time at which the plan comes closest to any of ``obstacles`` (nominal constant-velocity
        motion), less each one's safe distance (zero when not given): among the knots, or among
        ``samples`` equally spaced times when given. The crossing time of one obstacle."""
        obstacles = list(obstacles)
        if not obstacles:
            raise ValueError("obstacles: at least one is needed")
        radii = np.zeros(len(obstacles)) if safe_distances is None else np.asarray(safe_distances, dtype=float)
        t = self.t if samples is None else np.linspace(0.0, self.travel_time, int(samples))
        pos = self.position_at(t)
        best = np.full(t.size, np.inf)
        for ob, r in zip(obstacles, radii):
            best = np.minimum(best, np.hypot(*(pos - ob.position_at(t)).T) - r)
        return float(t[int(np.argmin(best))])
