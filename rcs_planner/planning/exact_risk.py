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

:func:`risk_limit` searches the paths that reach the goal within a time budget for the
lowest exact P_c (one lateral swing at full speed, see its docstring), and
:func:`risk_lower_bound` bounds from below what any path can reach. Pure numpy.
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
    "RiskLimit",
    "exact_collision_probability",
    "exactly_computable",
    "plan_collision_risk",
    "risk_limit",
    "risk_lower_bound",
]

#: refinement of the exact method's time grid relative to the Monte Carlo check grid
_REFINE = 50
#: free waypoints of the limit search's polish: first coarse, then fine
_WAYPOINTS = (9, 17)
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


def _fine_grid(t: np.ndarray, xy: np.ndarray, obstacles: Sequence[Obstacle], radii: np.ndarray,
               refine: int = _REFINE) -> np.ndarray:
    """The Monte Carlo check grid with every step split ``refine`` times (6-sigma speeds bound it)."""
    v = []
    for ob in obstacles:
        e, s = _uncertain_axis(ob)
        v.append(np.asarray(ob.velocity, float) + 6.0 * s * e)
    coarse = _check_times(t, xy, np.array(v).reshape(-1, 2), radii, 1 << 40)
    frac = np.arange(refine) / refine
    grid = (coarse[:-1, None] + np.diff(coarse)[:, None] * frac[None, :]).ravel()
    return np.append(grid, coarse[-1])


def _stays(dperp: np.ndarray, grid: np.ndarray, r: float) -> list[tuple[int, int]]:
    """Index ranges [i, j] of the grid points inside the strip |d_perp| < r, one per stay."""
    inside = np.abs(dperp) < r
    if not inside.any():
        return []
    edges = np.flatnonzero(np.diff(inside.astype(np.int8)))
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


def _obstacle_intervals(grid: np.ndarray, agent: np.ndarray, ob: Obstacle, r: float) -> list[tuple[float, float]]:
    """The intervals of colliding deviations u of one obstacle (one per stay in its strip)."""
    e, _s = _uncertain_axis(ob)
    perp = np.array([-e[1], e[0]])
    d = agent - (np.asarray(ob.position, float)[None, :] + grid[:, None] * np.asarray(ob.velocity, float)[None, :])
    d_e, d_perp = d @ e, d @ perp
    out = []
    for i, j in _stays(d_perp, grid, r):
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
    grid = _fine_grid(t, xy, obstacles, radii, refine)
    agent = np.column_stack([np.interp(grid, t, xy[:, 0]), np.interp(grid, t, xy[:, 1])])
    free = 1.0
    for ob, r in zip(obstacles, radii):
        _e, sigma = _uncertain_axis(ob)
        free *= 1.0 - min(1.0, _merged_mass(_obstacle_intervals(grid, agent, ob, float(r)), sigma))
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


# ----------------------------------------------------------------------------- the limit
@dataclass(frozen=True)
class RiskLimit:
    """The lowest exact P_c found within a time budget, the path that reaches it, and a lower bound
    that no path within the budget can beat."""

    budget_s: float
    collision_probability: float
    t: np.ndarray
    xy: np.ndarray
    lower_bound: float
    straight: float


def _swing_path(start: np.ndarray, goal: np.ndarray, speed: float, offset: float, a: float, b: float,
                budget: float, knots: int = 81) -> tuple[np.ndarray, np.ndarray] | None:
    """A full-speed path that leaves the start-goal line, runs at lateral ``offset`` between the
    fractions ``a`` and ``b`` of the way, and comes back; None when it takes longer than ``budget``."""
    axis = goal - start
    length = float(np.hypot(*axis))
    u = axis / length
    n = np.array([-u[1], u[0]])
    way = [start, start + a * axis + offset * n, start + b * axis + offset * n, goal]
    pts = np.array(way)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    total = float(np.sum(seg))
    if total / speed > budget * (1 + 1e-12):
        return None
    s = np.linspace(0.0, total, knots)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    xy = np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
    return s / speed, xy


def risk_limit(scene: Scene, budget_s: float, offsets: int = 41, fractions: int = 9,
               seeds: Sequence[tuple[np.ndarray, np.ndarray]] = (), waypoints: Sequence[int] = _WAYPOINTS,
               refine: int = _REFINE, memo: dict | None = None) -> RiskLimit:
    """The lowest exact P_c of full-speed paths from start to goal within ``budget_s`` seconds.

    The search follows what the best paths do on crossing-obstacle layouts (waiting never helps:
    the spread of an obstacle's position grows with time): leave the start-goal line, run at one
    lateral offset, return. It scans offsets on both sides and the fractions of the way where
    the swing starts and ends (each candidate priced exactly), then polishes the best by a
    coordinate search, and then frees the path: lateral offsets at 9 evenly spaced fractions of
    the way, improved one at a time by a shrinking step, the profile always scaled to use the
    whole budget at full speed, and then the same at 17 fractions. ``seeds`` are other paths (knot
    times and positions, for example plans): each one within the budget is a candidate as it is,
    and the 17-waypoint path is polished from its lateral profile as well. The straight line and
    the seeds are candidates, so the result is never worse than any of them;
    :func:`risk_lower_bound` is returned with it. ``waypoints`` are the numbers of free waypoints of
    the polish stages, and ``refine`` the time grid of the pricing (see
    :func:`exact_collision_probability`): fewer and coarser make a quick search, whose result is
    priced again on the default grid. ``memo`` keeps the prices of the paths priced, for another
    search of the same scene: a search that repeats part of an earlier one prices nothing twice.
    """
    if not waypoints or any(int(w) < 1 for w in waypoints):
        raise ValueError(f"waypoints: expected numbers >= 1 of free waypoints, got {waypoints!r}")
    ag = scene.agent
    start, goal = np.asarray(ag.start, float), np.asarray(ag.goal, float)
    obstacles = list(scene.obstacles)
    radii = [scene.safe_distance_of(o) for o in obstacles]
    length = float(np.hypot(*(goal - start)))
    speed = float(ag.max_speed)
    memo = {} if memo is None else memo

    def exact(t: np.ndarray, xy: np.ndarray, grid: int = refine) -> float:
        """The exact P_c of one path on the time grid ``grid`` (from ``memo`` when priced before)."""
        key = (grid, t.tobytes(), xy.tobytes())
        if key not in memo:
            memo[key] = exact_collision_probability(t, xy, obstacles, radii, grid)
        return memo[key]

    def price(offset: float, a: float, b: float) -> tuple[float, tuple | None]:
        path = _swing_path(start, goal, speed, offset, a, b, budget_s)
        if path is None:
            return math.inf, None
        return exact(path[0], path[1]), path

    # the largest offset the budget allows with the shortest swing (a = b = 0.5)
    reach = 0.5 * math.sqrt(max((speed * budget_s) ** 2 - length**2, 0.0))
    straight_p, straight_path = price(0.0, 0.5, 0.5)
    best = (straight_p, (0.0, 0.5, 0.5), straight_path)
    for offset in np.linspace(-reach, reach, offsets):
        for a in np.linspace(0.02, 0.5, fractions):
            for b in np.linspace(0.5, 0.98, fractions):
                p, path = price(float(offset), float(a), float(b))
                if p < best[0]:
                    best = (p, (float(offset), float(a), float(b)), path)
    step = np.array([reach / (offsets - 1) if reach > 0 else 0.0, 0.48 / (fractions - 1), 0.48 / (fractions - 1)])
    x = np.array(best[1])
    for _ in range(30):
        improved = False
        for k in range(3):
            for sign in (1.0, -1.0):
                y = x.copy()
                y[k] += sign * step[k]
                if not (0.0 <= y[1] <= y[2] <= 1.0):
                    continue
                p, path = price(*y)
                if p < best[0]:
                    best, x, improved = (p, tuple(y), path), y, True
        if not improved:
            step = step / 2.0
            if np.all(step < np.array([1e-3, 1e-4, 1e-4])):
                break
    # polish: the swing's corners become free waypoints (lateral offsets at fixed fractions of the
    # way), improved by a coordinate search at full speed within the budget
    axis = goal - start
    u = axis / length
    normal = np.array([-u[1], u[0]])

    def corners(fractions_w: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """The polyline through the waypoints, its segment lengths, and whether it keeps the budget
        at full speed."""
        pts = np.vstack([start, start[None, :] + fractions_w[:, None] * axis[None, :] + offsets[:, None] * normal,
                         goal])
        seg = np.hypot(*np.diff(pts, axis=0).T)
        return pts, seg, float(np.sum(seg)) / speed <= budget_s * (1 + 1e-12)

    def waypoint_path(fractions_w: np.ndarray, offsets: np.ndarray) -> tuple | None:
        pts, seg, keeps = corners(fractions_w, offsets)
        if not keeps:
            return None
        s_knots = np.linspace(0.0, float(np.sum(seg)), 121)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        xy = np.column_stack([np.interp(s_knots, cum, pts[:, 0]), np.interp(s_knots, cum, pts[:, 1])])
        return s_knots / speed, xy

    def fitted(fractions_w: np.ndarray, shape: np.ndarray) -> tuple | None:
        """The path of lateral profile ``shape`` scaled to use the whole budget at full speed (the
        scale bisected on the polyline alone, the path built once)."""
        if not np.any(shape):
            return waypoint_path(fractions_w, shape)

        def fits(scale: float) -> bool:
            return corners(fractions_w, scale * shape)[2]

        lo, hi = 0.0, 1.0
        while fits(hi) and hi < 1e6:
            lo, hi = hi, 2.0 * hi
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if fits(mid) else (lo, mid)
        return waypoint_path(fractions_w, lo * shape)

    def lateral(xy: np.ndarray, fractions_w: np.ndarray) -> np.ndarray:
        """The lateral offsets of the path ``xy`` at the fractions of the way."""
        along = xy - start
        return np.interp(fractions_w * length, along @ u, along @ normal)

    def priced(fractions_w: np.ndarray, shape: np.ndarray) -> tuple[float, tuple | None]:
        path = fitted(fractions_w, shape)
        if path is None:
            return math.inf, None
        return exact(path[0], path[1]), path

    def polished(y: np.ndarray, fractions_w: np.ndarray) -> tuple[float, tuple | None]:
        """The free path from lateral offsets ``y``, improved one waypoint at a time."""
        shape = y / (float(np.max(np.abs(y))) or 1.0)
        p_cur, path = priced(fractions_w, shape)
        step_y = 0.25
        while step_y > 2e-3:
            improved = False
            for k in range(shape.size):
                for sign in (1.0, -1.0):
                    trial = shape.copy()
                    trial[k] += sign * step_y
                    p, trial_path = priced(fractions_w, trial)
                    if p < p_cur:
                        p_cur, path, shape, improved = p, trial_path, trial, True
            if not improved:
                step_y /= 2.0
        return p_cur, path

    stages = [np.linspace(0.0, 1.0, int(w) + 2)[1:-1] for w in waypoints]
    seeds = [(np.asarray(t_seed, float), np.asarray(xy_seed, float)) for t_seed, xy_seed in seeds]
    in_budget = [seed for seed in seeds if seed[0][-1] <= budget_s * (1 + 1e-9)]
    # the swing, polished on the first stage's waypoints; the seeds within the budget are candidates
    # as they are, and the last stage is polished from the best path so far and from every seed
    for k, fractions_w in enumerate(stages):
        starts = [best[2][1]]
        if k == len(stages) - 1:
            for seed in in_budget:
                p = exact(seed[0], seed[1])
                if p < best[0]:
                    best = (p, best[1], seed)
            starts += [xy_seed for _t, xy_seed in seeds]
        for xy_start in starts:
            p, path = polished(lateral(xy_start, fractions_w), fractions_w)
            if p < best[0]:
                best = (p, best[1], path)
    p, _params, path = best
    if refine != _REFINE:  # priced again on the default grid, with the candidates it must not be worse than
        straight_p = exact(straight_path[0], straight_path[1], _REFINE)
        priced_paths = [(exact(path[0], path[1], _REFINE), path), (straight_p, straight_path)]
        priced_paths += [(exact(c[0], c[1], _REFINE), c) for c in in_budget]
        p, path = min(priced_paths, key=lambda priced_path: priced_path[0])
    return RiskLimit(budget_s, float(p), path[0], path[1], risk_lower_bound(scene, budget_s), float(straight_p))


def risk_lower_bound(scene: Scene, budget_s: float, grid: int = 400) -> float:
    """A P_c that no path from start to goal within ``budget_s`` at ``max_speed`` can beat.

    An obstacle that moves only along its uncertain direction e stays on its track, the line
    through its start along e. When start and goal lie on opposite sides of the track, every path
    crosses it: at some time t at some point q = p0 + s e, and there the obstacle collides for
    every deviation u in (s / t - v0.e - r / t, s / t - v0.e + r / t). So P_i is at least the
    smallest N(0, sigma^2) mass of that interval over the crossings (q, t) the agent can reach at
    t and still make the goal by the budget (scanned, then refined around the smallest);
    obstacles are independent, so P_c >= 1 - prod_i (1 - bound_i). Other obstacles bound nothing.
    """
    ag = scene.agent
    start, goal = np.asarray(ag.start, float), np.asarray(ag.goal, float)
    speed, budget = float(ag.max_speed), float(budget_s)
    free = 1.0
    for ob in scene.obstacles:
        try:
            e, sigma = _uncertain_axis(ob)
        except ValueError:
            continue
        if sigma <= 0.0:
            continue
        r = scene.safe_distance_of(ob)
        p0, v0 = np.asarray(ob.position, float), np.asarray(ob.velocity, float)
        # the track: the line through p0 along e, moving with the certain part of v0 across it
        perp = np.array([-e[1], e[0]])
        if abs(float(v0 @ perp)) > 1e-12:
            continue  # the track itself moves sideways: no simple crossing argument
        side_s = float((start - p0) @ perp)
        side_g = float((goal - p0) @ perp)
        if side_s * side_g > 0.0 or abs(side_s) < r or abs(side_g) < r:
            continue  # start and goal on the same side: the track need not be crossed
        # crossing points q = p0 + s e on the track, reachable at time t with time left for the goal
        s_vals = np.linspace(-speed * budget, speed * budget, grid) + float((start - p0) @ e)
        q = p0[None, :] + s_vals[:, None] * e[None, :]
        t_min = np.hypot(*(q - start).T) / speed
        t_max = budget - np.hypot(*(q - goal).T) / speed
        ok = t_max >= t_min
        if not ok.any():
            free = 0.0
            break
        along = float(v0 @ e)

        def mass(sq: np.ndarray, ts: np.ndarray, along: float = along, r: float = r,
                 sigma: float = sigma) -> np.ndarray:
            c = sq / ts - along  # the deviation that puts the obstacle centre at the crossing point then
            return _phi((c + r / ts) / sigma) - _phi((c - r / ts) / sigma)

        # a coarse scan of the reachable crossings, then a finer one around the smallest mass (the
        # mass is smooth in both; the finer scan keeps the bound from exceeding the true infimum)
        sq = np.repeat(s_vals[ok], 32)
        frac = np.tile(np.linspace(0.0, 1.0, 32), int(ok.sum()))
        lo_t, hi_t = np.repeat(np.maximum(t_min[ok], 1e-9), 32), np.repeat(t_max[ok], 32)
        ts = lo_t + frac * (hi_t - lo_t)
        m = mass(sq, ts)
        k = int(np.argmin(m))
        ds = 2.0 * (s_vals[1] - s_vals[0])
        fine_s = np.linspace(sq[k] - ds, sq[k] + ds, 41)
        fine_lo = np.maximum(np.hypot(*(p0[None, :] + fine_s[:, None] * e[None, :] - start).T) / speed, 1e-9)
        fine_hi = budget - np.hypot(*(p0[None, :] + fine_s[:, None] * e[None, :] - goal).T) / speed
        keep = fine_hi >= fine_lo
        best = float(m[k])
        if keep.any():
            fs = np.repeat(fine_s[keep], 65)
            ft = np.repeat(fine_lo[keep], 65) + np.tile(np.linspace(0.0, 1.0, 65), int(keep.sum())) * \
                np.repeat(fine_hi[keep] - fine_lo[keep], 65)
            best = min(best, float(np.min(mass(fs, ft))))
        free *= 1.0 - best
    return float(1.0 - free)
