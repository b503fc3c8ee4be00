"""Exact collision probability of an open-loop plan, and the best any path can reach.

:func:`exact_collision_probability`: obstacles are discs moving with constant velocity
v = v0 + u e, where e is the one velocity component with non-zero variance and u ~ N(0, s^2)
(a certain obstacle has s = 0). With d(t) = a(t) - p0 - v0 t the agent's position relative to
the nominal obstacle, split into d_e along e and d_perp across it, the plan collides at time
t > 0 iff |d_perp(t)| < r and u lies in ((d_e - h) / t, (d_e + h) / t), h = sqrt(r^2 - d_perp^2).
So each *stay* of the agent in the strip |d_perp| < r makes one interval of colliding speeds
(a connected union of intervals over a connected set of times): its ends are the extremes of
(d_e -+ h) / t over the stay. The intervals of all stays are merged and their Gaussian mass is
the obstacle's collision probability; obstacles are independent, so
P_c = 1 - prod_i (1 - P_i). The extremes are taken on a grid 50 times finer than the Monte
Carlo check grid (:func:`rcs_planner.planning.risk.check_times`), with the stays' ends found exactly on
the piecewise-linear path, so the result converges to the probability of the continuous
plan; it follows the plan over [0, T] as the Monte Carlo check does. An obstacle with two
uncertain components has no such closed form: :func:`plan_collision_risk` then uses the Monte
Carlo estimate and its standard error.

The best P_c any path reaches within a time budget is searched in
:mod:`rcs_planner.planning.limit`. Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rcs_planner.planning.risk import _check_times, _knots, collision_probability
from rcs_planner.planning.scene import Obstacle, Scene

__all__ = [
    "RiskEstimate",
    "exact_collision_probability",
    "exactly_computable",
    "plan_collision_risk",
]

#: refinement of the exact method's time grid relative to the Monte Carlo check grid
_REFINE = 50
_SQRT2 = math.sqrt(2.0)


_ERF = np.frompyfunc(math.erf, 1, 1)


def _phi(z) -> np.ndarray:
    """The standard normal distribution function (inf and -inf allowed)."""
    return 0.5 * (1.0 + _ERF(np.asarray(z, dtype=float) / _SQRT2).astype(float))


def exactly_computable(obstacles: Sequence[Obstacle]) -> bool:
    """True when no obstacle has two uncertain velocity components."""
    return all(not (o.velocity_variance[0] > 0.0 and o.velocity_variance[1] > 0.0) for o in obstacles)


def _uncertain_axis(ob: Obstacle) -> tuple[np.ndarray, float]:
    """The unit direction of the uncertain component and its standard deviation (0: certain)."""
    vx, vy = (float(v) for v in ob.velocity_variance)
    if vx > 0.0 and vy > 0.0:
        raise ValueError(f"obstacle {ob.id!r}: two uncertain velocity components have no exact P_c here")
    if vx > 0.0:
        return np.array([1.0, 0.0]), math.sqrt(vx)
    return np.array([0.0, 1.0]), math.sqrt(vy)


def _fine_grid(t: np.ndarray, xy: np.ndarray, obstacles: Sequence[Obstacle],
               axes: Sequence[tuple[np.ndarray, float]], radii: np.ndarray, refine: int = _REFINE) -> np.ndarray:
    """The Monte Carlo check grid with every step split ``refine`` times (6-sigma speeds bound it);
    ``axes`` are the obstacles' :func:`_uncertain_axis`."""
    v = [np.asarray(ob.velocity, float) + 6.0 * s * e for ob, (e, s) in zip(obstacles, axes)]
    coarse = _check_times(t, xy, np.array(v).reshape(-1, 2), radii, 1 << 40)
    frac = np.arange(refine) / refine
    grid = (coarse[:-1, None] + np.diff(coarse)[:, None] * frac[None, :]).ravel()
    return np.append(grid, coarse[-1])


def _stays(dperp: np.ndarray, grid: np.ndarray, r: float) -> list[tuple[int, int]]:
    """Index ranges [i, j] of the grid points inside the strip |d_perp| < r, one per stay."""
    inside = np.abs(dperp) < r
    if not inside.any():
        return []
    edges = np.flatnonzero(inside[1:] != inside[:-1])
    starts = [0] if inside[0] else []
    ends = []
    for k in edges:
        if inside[k + 1]:
            starts.append(k + 1)
        else:
            ends.append(k)
    if inside[-1]:
        ends.append(inside.size - 1)
    return list(zip(starts, ends))


def _obstacle_intervals(grid: np.ndarray, agent: np.ndarray, ob: Obstacle, e: np.ndarray,
                        r: float) -> list[tuple[float, float]]:
    """The intervals of colliding deviations u of one obstacle, whose uncertain direction is the
    coordinate axis ``e`` (one interval per stay in its strip)."""
    # d = a - p0 - v0 t along e and across it (perp = (-e_y, e_x)); e is a coordinate axis
    k = 0 if e[0] else 1
    p0, v0 = ob.position, ob.velocity
    d_perp = agent[:, 1 - k] - (float(p0[1 - k]) + grid * float(v0[1 - k]))
    if k == 1:
        d_perp = -d_perp
    stays = _stays(d_perp, grid, r)
    if not stays:
        return []
    d_e = agent[:, k] - (float(p0[k]) + grid * float(v0[k]))
    out = []
    for i, j in stays:
        # the stay's ends, where |d_perp| = r exactly (h = 0), by linear interpolation on the grid
        lo_i, hi_j = i, j
        ts, des, dps = [grid[i:j + 1]], [d_e[i:j + 1]], [d_perp[i:j + 1]]
        for a, b in ((lo_i - 1, lo_i), (hi_j, hi_j + 1)):
            if 0 <= a and b < grid.size:
                fa, fb = abs(d_perp[a]) - r, abs(d_perp[b]) - r
                if fa != fb:
                    w = fa / (fa - fb)
                    ts.append(np.array([grid[a] + w * (grid[b] - grid[a])]))
                    des.append(np.array([d_e[a] + w * (d_e[b] - d_e[a])]))
                    dps.append(np.array([math.copysign(r, d_perp[a] + w * (d_perp[b] - d_perp[a]))]))
        t_s, de_s, dp_s = np.concatenate(ts), np.concatenate(des), np.concatenate(dps)
        h = np.sqrt(np.maximum(r * r - dp_s * dp_s, 0.0))
        at_start = t_s <= 0.0
        lo, hi = math.inf, -math.inf
        if np.any(~at_start):
            lo = float(np.min((de_s[~at_start] - h[~at_start]) / t_s[~at_start]))
            hi = float(np.max((de_s[~at_start] + h[~at_start]) / t_s[~at_start]))
        if np.any(at_start):
            # the stay begins at t = 0: inside the safe distance there, a collision for every u;
            # otherwise, as t -> 0+, the interval runs off to the side of the nominal offset
            k = int(np.flatnonzero(at_start)[0])
            if abs(de_s[k]) < h[k]:
                return [(-math.inf, math.inf)]
            if de_s[k] > 0.0:
                hi = math.inf
            else:
                lo = -math.inf
        if lo < hi:
            out.append((lo, hi))
    return out


def _merged_mass(intervals: list[tuple[float, float]], sigma: float) -> float:
    """Gaussian N(0, sigma^2) mass of the union of ``intervals`` (sigma 0: whether 0 is inside)."""
    if not intervals:
        return 0.0
    intervals = sorted(intervals)
    merged = [list(intervals[0])]
    for lo, hi in intervals[1:]:
        if lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    if sigma <= 0.0:
        return float(any(lo < 0.0 < hi for lo, hi in merged))
    arr = np.array(merged) / sigma
    return float(np.sum(_phi(arr[:, 1]) - _phi(arr[:, 0])))


def exact_collision_probability(t_knots, xy_knots, obstacles: Sequence[Obstacle], safe_distances,
                                refine: int = _REFINE) -> float:
    """Exact P_c of the plan (knots ``t_knots``, ``xy_knots``), see the module docstring; obstacles
    may have at most one uncertain velocity component each (ValueError otherwise). ``refine`` is the
    time grid's refinement of the Monte Carlo check grid: a coarser one is cheaper and less precise."""
    t, xy = _knots(t_knots, xy_knots)
    obstacles = list(obstacles)
    if not obstacles:
        return 0.0
    radii = np.broadcast_to(np.asarray(safe_distances, float), (len(obstacles),)).copy()
    axes = [_uncertain_axis(ob) for ob in obstacles]
    grid = _fine_grid(t, xy, obstacles, axes, radii, refine)
    agent = np.column_stack([np.interp(grid, t, xy[:, 0]), np.interp(grid, t, xy[:, 1])])
    free = 1.0
    for ob, (e, sigma), r in zip(obstacles, axes, radii):
        free *= 1.0 - min(1.0, _merged_mass(_obstacle_intervals(grid, agent, ob, e, float(r)), sigma))
    return float(1.0 - free)


@dataclass(frozen=True)
class RiskEstimate:
    """A collision probability, how it was computed (``exact`` or ``monte_carlo``) and its standard
    error (0 for the exact method)."""

    value: float
    method: str
    standard_error: float


def plan_collision_risk(scene: Scene, t_knots, xy_knots, samples: int | None = None,
                        seed: int | None = None) -> RiskEstimate:
    """P_c of a plan in ``scene``: exact when every obstacle has at most one uncertain velocity
    component, else the Monte Carlo estimate of ``scene.monte_carlo`` (or ``samples``, ``seed``)."""
    obstacles = list(scene.obstacles)
    radii = [scene.safe_distance_of(o) for o in obstacles]
    if not obstacles:
        return RiskEstimate(0.0, "exact", 0.0)
    if exactly_computable(obstacles):
        return RiskEstimate(exact_collision_probability(t_knots, xy_knots, obstacles, radii), "exact", 0.0)
    n = scene.monte_carlo.samples if samples is None else int(samples)
    p = collision_probability(t_knots, xy_knots, obstacles, radii, samples=n,
                              seed=scene.monte_carlo.seed if seed is None else seed)
    return RiskEstimate(p, "monte_carlo", math.sqrt(max(p * (1.0 - p), 0.0) / n))
