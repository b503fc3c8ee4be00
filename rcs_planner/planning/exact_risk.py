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
Carlo estimate and its standard error. :class:`PathPricer` prices many paths among the same
obstacles, and bounds a path's P_c from below at a small part of a pricing's cost.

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
    "PathPricer",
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


def _fine_times(coarse: np.ndarray, c0: np.ndarray, c1: np.ndarray, refine: int) -> tuple[np.ndarray, np.ndarray]:
    """The times of the fine grid (every step of ``coarse`` split ``refine`` times) from coarse time
    ``c0[w]`` to coarse time ``c1[w]``, both included, for each window w, end to end; and the index
    where each window starts in them."""
    sizes = (c1 - c0) * refine + 1
    first = np.cumsum(sizes) - sizes
    # the fine grid's indices c * refine + f of each window
    cidx, fidx = np.divmod(np.arange(int(first[-1] + sizes[-1])) + np.repeat(c0 * refine - first, sizes), refine)
    return coarse[cidx] + np.append(np.diff(coarse), 0.0)[cidx] * (np.arange(refine) / refine)[fidx], first


@dataclass(frozen=True)
class _Tracks:
    """The obstacles as arrays: the coordinate ``k`` of each one's uncertain axis, its nominal
    position and velocity across that axis (``p_perp``, ``v_perp``) and along it (``p_e``, ``v_e``),
    and its safe distance."""

    k: np.ndarray
    p_perp: np.ndarray
    v_perp: np.ndarray
    p_e: np.ndarray
    v_e: np.ndarray
    radii: np.ndarray

    @classmethod
    def of(cls, obstacles: Sequence[Obstacle], axes: Sequence[tuple[np.ndarray, float]],
           radii: np.ndarray) -> _Tracks:
        k = np.array([0 if e[0] else 1 for e, _s in axes])
        pos = np.array([ob.position for ob in obstacles], float)
        vel = np.array([ob.velocity for ob in obstacles], float)
        rows = np.arange(k.size)
        return cls(k, pos[rows, 1 - k], vel[rows, 1 - k], pos[rows, k], vel[rows, k], radii)

    def offsets(self, ax: np.ndarray, ay: np.ndarray, times: np.ndarray,
                owner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d_perp, d_e) of the agent at (``ax``, ``ay``) from obstacle ``owner`` at ``times``
        (broadcast together), with perp = (-e_y, e_x)."""
        along_x = self.k[owner] == 0
        d_perp = np.where(along_x, ay, ax) - (self.p_perp[owner] + times * self.v_perp[owner])
        d_e = np.where(along_x, ax, ay) - (self.p_e[owner] + times * self.v_e[owner])
        return np.where(along_x, d_perp, -d_perp), d_e


def _windows(coarse: np.ndarray, ax: np.ndarray, ay: np.ndarray,
             tracks: _Tracks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ranges [c0, c1] of coarse times whose fine grid holds every stay of the agent (at ``ax``,
    ``ay``) in an obstacle's strip, each with a point outside the strip at either end (or the
    grid's end): (obstacle, c0, c1), by obstacle and then in time.

    Between two coarse times d_perp is linear in t, so a step can hold a point of the strip only
    when d_perp changes sign over it or an end is nearer than r, with a margin for the rounding of
    the fine grid's values (a few ulps of the coordinates, the obstacle's offset and its motion);
    each run of such steps is widened by one step on each side, whose points are all outside, so
    every stay lies in one window."""
    rows = np.arange(tracks.k.size)
    if coarse.size == 1:
        return rows, np.zeros_like(rows), np.zeros_like(rows)
    d, _ = tracks.offsets(ax[None, :], ay[None, :], coarse[None, :], rows[:, None])
    size = float(np.max(np.abs(ax)) + np.max(np.abs(ay))) + np.abs(tracks.p_perp) + \
        np.abs(tracks.v_perp) * float(np.max(np.abs(coarse)))
    near = np.abs(d) < (tracks.radii * (1.0 + 1e-9) + 1e-9 + 1e-12 * size)[:, None]
    steps = np.zeros((rows.size, coarse.size + 1), np.int8)
    steps[:, 1:-1] = near[:, :-1] | near[:, 1:] | (np.sign(d[:, :-1]) != np.sign(d[:, 1:]))
    edges = np.diff(steps, axis=1)
    owner, first = np.nonzero(edges == 1)
    last = np.nonzero(edges == -1)[1]  # the run of steps first .. last - 1
    return owner, np.maximum(first - 1, 0), np.minimum(last + 1, coarse.size - 1)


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


def _obstacle_intervals(grid: np.ndarray, d_perp: np.ndarray, d_e: np.ndarray,
                        r: float) -> list[tuple[float, float]]:
    """The intervals of colliding deviations u of one obstacle (one interval per stay in its strip),
    on the times ``grid``, where the agent is ``d_perp`` across the obstacle's uncertain axis and
    ``d_e`` along it from the nominal obstacle (:meth:`_Tracks.offsets`): the whole grid, or a
    stretch of it with a point outside the strip at either end."""
    stays = _stays(d_perp, grid, r)
    if not stays:
        return []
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


def _merged(intervals: list[tuple[float, float]]) -> list[list[float]]:
    """The union of ``intervals`` as disjoint intervals, in order."""
    merged: list[list[float]] = []
    for lo, hi in sorted(intervals):
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return merged


def exact_collision_probability(t_knots, xy_knots, obstacles: Sequence[Obstacle], safe_distances,
                                refine: int = _REFINE) -> float:
    """Exact P_c of the plan (knots ``t_knots``, ``xy_knots``), see the module docstring; obstacles
    may have at most one uncertain velocity component each (ValueError otherwise). ``refine`` is the
    time grid's refinement of the Monte Carlo check grid: a coarser one is cheaper and less precise.
    :class:`PathPricer` prices many paths among the same obstacles."""
    return PathPricer(obstacles, safe_distances).exact(t_knots, xy_knots, refine)


class PathPricer:
    """The exact P_c of paths among one set of obstacles (:func:`exact_collision_probability`), and a
    cheap lower bound of it (:meth:`floor`); the obstacles' arrays are built once, for a search
    that prices thousands of paths. Obstacles may have at most one uncertain velocity component
    each (ValueError otherwise)."""

    def __init__(self, obstacles: Sequence[Obstacle], safe_distances) -> None:
        obstacles = list(obstacles)
        self.size = len(obstacles)
        radii = np.broadcast_to(np.asarray(safe_distances, float), (self.size,)).copy()
        axes = [_uncertain_axis(ob) for ob in obstacles]
        self._radii, self._sigmas = radii, np.array([s for _e, s in axes])
        if obstacles:
            self._tracks = _Tracks.of(obstacles, axes, radii)
            # 6-sigma speeds bound the obstacles' motion on the Monte Carlo check grid
            bounds = [np.asarray(ob.velocity, float) + 6.0 * s * e for ob, (e, s) in zip(obstacles, axes)]
            self._bounds = np.array(bounds).reshape(-1, 2)

    def exact(self, t_knots, xy_knots, refine: int = _REFINE) -> float:
        """Exact P_c of the plan (knots ``t_knots``, ``xy_knots``) on the time grid ``refine``.

        The fine grid is built only where the agent can be in an obstacle's strip (:func:`_windows`),
        and the stays of all obstacles are evaluated together (:func:`_batch_intervals`), with the
        arithmetic of :func:`_obstacle_intervals` on the whole grid."""
        t, xy = _knots(t_knots, xy_knots)
        if not self.size:
            return 0.0
        radii, tracks = self._radii, self._tracks
        coarse = self._coarse(t, xy)
        owner, c0, c1 = _windows(coarse, *_agent_at(coarse, t, xy), tracks)
        intervals: list[list[tuple[float, float]]] = [[] for _ in range(self.size)]
        positive = coarse[c0] > 0.0
        for i, a, b in zip(owner[~positive], c0[~positive], c1[~positive]):
            # a stay may begin at t = 0, where its interval runs off to one side
            grid, _ = _fine_times(coarse, np.array([a]), np.array([b]), refine)
            intervals[i] += _obstacle_intervals(grid, *tracks.offsets(*_agent_at(grid, t, xy), grid, i),
                                                float(radii[i]))
        if positive.any():
            for i, interval in _batch_intervals(owner[positive], c0[positive], c1[positive], coarse, t, xy, tracks,
                                                refine):
                intervals[i].append(interval)
        return _probability(intervals, self._sigmas)

    def _coarse(self, t: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """The Monte Carlo check grid, with 6-sigma speeds bounding the obstacles' motion. It holds
        every knot, so the path is linear between two of its times."""
        return _check_times(t, xy, self._bounds, self._radii, 1 << 40)

    def floor(self, t_knots, xy_knots) -> float:
        """A lower bound of :meth:`exact` on every time grid, from the knots alone, at a small part
        of its cost: a search that only needs to know whether a path is safer than another can skip
        the pricing of one whose floor is already above.

        The knots are points of every time grid of the exact P_c, and the path and the obstacles
        move linearly between two knots, so knots in a row inside a strip (at t > 0) lie in one
        stay, and the extremes of (d_e -+ h) / t over the row lie inside the stay's interval. The
        largest Gaussian mass of one row's interval is at most the obstacle's P_i."""
        t, xy = _knots(t_knots, xy_knots)
        if not self.size:
            return 0.0
        rows = np.arange(self.size)
        d_perp, d_e = self._tracks.offsets(xy[None, :, 0], xy[None, :, 1], t[None, :], rows[:, None])
        inside = (np.abs(d_perp) < self._radii[:, None]) & (t > 0.0)[None, :]
        owner, knot = np.nonzero(inside)  # by obstacle, then in time
        if not owner.size:
            return 0.0
        r, dp, tk = self._radii[owner], d_perp[owner, knot], t[knot]
        h = np.sqrt(np.maximum(r * r - dp * dp, 0.0))
        first = np.flatnonzero(np.concatenate(([True], (owner[1:] != owner[:-1]) | (knot[1:] != knot[:-1] + 1))))
        lo = np.minimum.reduceat((d_e[owner, knot] - h) / tk, first)
        hi = np.maximum.reduceat((d_e[owner, knot] + h) / tk, first)
        sigma = self._sigmas[owner[first]]
        certain = sigma <= 0.0
        scale = np.where(certain, 1.0, sigma)
        mass = np.where(certain, (lo < 0.0) & (0.0 < hi), _phi(hi / scale) - _phi(lo / scale))
        largest = np.zeros(self.size)
        np.maximum.at(largest, owner[first], mass)
        return float(1.0 - np.prod(1.0 - np.minimum(largest, 1.0)))


def _probability(intervals: list[list[tuple[float, float]]], sigmas: np.ndarray) -> float:
    """1 - prod_i (1 - P_i), obstacles being independent; P_i is the Gaussian N(0, sigma_i^2) mass
    of the union of obstacle i's ``intervals`` (sigma 0: whether 0 is inside it), the masses of all
    obstacles taken at once."""
    merged = [_merged(found) for found in intervals]
    gaussian = [i for i, (m, sigma) in enumerate(zip(merged, sigmas)) if m and sigma > 0.0]
    mass = np.array([float(any(lo < 0.0 < hi for lo, hi in m)) for m in merged])
    if gaussian:
        ends = np.concatenate([np.array(merged[i]) / sigmas[i] for i in gaussian])
        parts = _phi(ends[:, 1]) - _phi(ends[:, 0])
        first = np.cumsum([len(merged[i]) for i in gaussian])
        for i, part in zip(gaussian, np.split(parts, first[:-1])):
            mass[i] = float(np.sum(part))
    free = 1.0
    for m in mass:
        free *= 1.0 - min(1.0, float(m))
    return float(1.0 - free)


def _batch_intervals(owner_w: np.ndarray, c0: np.ndarray, c1: np.ndarray, coarse: np.ndarray, t: np.ndarray,
                     xy: np.ndarray, tracks: _Tracks, refine: int) -> list[tuple[int, tuple[float, float]]]:
    """The intervals of colliding deviations of every stay in the windows (obstacle ``owner_w``,
    coarse times ``c0`` to ``c1``, all of them positive) of :func:`_windows`, as (obstacle,
    interval): :func:`_obstacle_intervals` on each window, all windows at once."""
    times, first = _fine_times(coarse, c0, c1, refine)
    ends = np.append(first[1:], times.size)
    owner = np.repeat(owner_w, ends - first)
    d_perp, d_e = tracks.offsets(*_agent_at(times, t, xy), times, owner)
    r = tracks.radii[owner]
    inside = np.abs(d_perp) < r
    is_first = np.zeros(times.size, bool)
    is_first[first] = True
    is_last = np.zeros(times.size, bool)
    is_last[ends - 1] = True
    starts = np.flatnonzero(inside & ~(np.concatenate(([False], inside[:-1])) & ~is_first))
    stops = np.flatnonzero(inside & ~(np.concatenate((inside[1:], [False])) & ~is_last))
    if not starts.size:
        return []
    # the extremes of (d_e -+ h) / t over each stay; the points between stays are outside
    h = np.sqrt(np.maximum(r * r - d_perp * d_perp, 0.0))
    lo = np.minimum.reduceat(np.where(inside, (d_e - h) / times, np.inf), starts)
    hi = np.maximum.reduceat(np.where(inside, (d_e + h) / times, -np.inf), starts)
    # the stays' ends, where |d_perp| = r exactly (h = 0), by linear interpolation on the grid
    for a, b, valid in ((starts - 1, starts, ~is_first[starts]), (stops, stops + 1, ~is_last[stops])):
        a, b = np.where(valid, a, starts), np.where(valid, b, starts)
        ra = r[a]
        fa, fb = np.abs(d_perp[a]) - ra, np.abs(d_perp[b]) - ra
        valid &= fa != fb
        w = np.where(valid, fa, 0.0) / np.where(valid, fa - fb, 1.0)
        t_end = times[a] + w * (times[b] - times[a])
        de_end = d_e[a] + w * (d_e[b] - d_e[a])
        dp_end = np.copysign(ra, d_perp[a] + w * (d_perp[b] - d_perp[a]))
        h_end = np.sqrt(np.maximum(ra * ra - dp_end * dp_end, 0.0))
        lo = np.where(valid, np.minimum(lo, (de_end - h_end) / t_end), lo)
        hi = np.where(valid, np.maximum(hi, (de_end + h_end) / t_end), hi)
    keep = lo < hi
    return [(int(i), (float(a), float(b))) for i, a, b in zip(owner[starts][keep], lo[keep], hi[keep])]


def _agent_at(times: np.ndarray, t: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The agent's x and y at ``times`` on the piecewise-linear path (knots ``t``, ``xy``)."""
    return np.interp(times, t, xy[:, 0]), np.interp(times, t, xy[:, 1])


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
