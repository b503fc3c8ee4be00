"""The best collision probability an open-loop path can reach within a time budget.

:func:`risk_limit` searches the paths that reach the goal within a time budget for the lowest exact
P_c (:func:`rcs_planner.planning.exact_risk.exact_collision_probability`): one lateral swing at full
speed, the strip crossings of :func:`rcs_planner.planning.crossings.crossing_corners` and a
stochastic polish, see its docstring.
:func:`risk_lower_bound` bounds from below what any path can reach, and :func:`reduction_share` is
the share of the limit's reduction of the nominal P_c that a plan reaches. Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from rcs_planner.planning.crossings import crossing_corners, full_speed_path
from rcs_planner.planning.exact_risk import _REFINE, PathPricer, _phi, _uncertain_axis
from rcs_planner.planning.scene import Scene

__all__ = ["POLISH_STAGES", "POLISH_TRIALS", "RiskLimit", "polish_stages", "reduction_share", "risk_limit",
           "risk_lower_bound"]

#: free waypoints of the limit search's polish: first coarse, then fine
_WAYPOINTS = (9, 17)
#: the lateral grid of the limit search's strip-crossing search, m
_CROSSING_STEP = 0.25
#: the limit search's stochastic polish: its trials in all, first step (m) and the time grid of its
#: pricing
POLISH_TRIALS, _TRIAL_STEP, _TRIAL_REFINE = 4500, 0.1, 10
#: its stages, each from the best path of the one before: the free waypoints, the share of them each
#: trial changes (about nine) and the stage's part of the trials. The fine stage lets the path cross
#: each strip level and move sideways between the strips, which a coarse profile cannot: the limit
#: of multi_n10 at +20% is 0.460 after 1500 trials on 29 waypoints alone, 0.445 after both stages
POLISH_STAGES = ((29, 0.3, 1), (119, 0.075, 2))
#: a path whose floor (:meth:`rcs_planner.planning.exact_risk.PathPricer.floor`) is above the P_c to
#: beat by more than this is not priced: far above the rounding of the two, so the search takes
#: the same steps as when it prices every path
_FLOOR_MARGIN = 1e-9


def polish_stages(trials: int = POLISH_TRIALS) -> list[tuple[int, float, int]]:
    """The stages of the stochastic polish with ``trials`` trials in all: (free waypoints, share of
    them each trial changes, trials of the stage) for each of :data:`POLISH_STAGES`."""
    parts = sum(part for _count, _share, part in POLISH_STAGES)
    return [(count, share, trials * part // parts) for count, share, part in POLISH_STAGES]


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
    if float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) / speed > budget * (1 + 1e-12):
        return None
    return full_speed_path(pts, speed, knots)


def _length_rounding(corners: np.ndarray, room: float) -> float:
    """A bound on the rounding of a polyline's length, as :func:`risk_limit` computes it, through
    ``corners`` moved sideways (no farther than ``room``, the longest length that matters): each
    coordinate of a corner is rounded by at most 4 eps (|coordinate| + room), each segment's length then
    by 12 times that and 3 eps of itself, and their sum by eps per segment of the total; twice that."""
    eps = float(np.finfo(float).eps)
    segments = corners.shape[0] - 1
    return 2.0 * eps * (48.0 * segments * (float(np.max(np.abs(corners))) + room) + (segments + 5) * room)


def _bisected_scale(fits: Callable[[float], bool], along: np.ndarray, rise: np.ndarray, room: float,
                    rounding: float) -> float:
    """The scale that :func:`_bisect` returns for ``fits``, the same to the last bit, at a fraction of the
    calls of ``fits``: the test that a polyline of segments (``along``_i, scale ``rise``_i) is no longer
    than ``room``, on its length rounded within ``rounding``. The length, sum_i hypot(along_i, scale
    rise_i), grows with the scale: a scale whose length in closed form is more than 3 ``rounding`` from
    ``room`` is decided without ``fits``, which runs only on the scales near the root."""
    straight, total = float(np.sum(along)), float(np.sum(np.abs(rise)))

    def root(target: float, scale: float) -> float:
        """The scale of length ``target`` (-1 when even 0 is longer): Newton from ``scale`` above it,
        where the convex length keeps each step above the root."""
        if straight >= target:
            return -1.0
        for _ in range(100):
            lengths = np.hypot(along, scale * rise)
            excess = float(np.sum(lengths)) - target
            if excess <= 0.0:
                break
            step = excess / float(np.sum(scale * rise * rise / lengths))
            scale -= step
            if step <= 1e-15 * scale:
                break
        return scale

    # the length is at least hypot(sum_i along_i, scale sum_i |rise_i|): a start above the root
    never = root(room + 3.0 * rounding, math.sqrt(max((room + 3.0 * rounding) ** 2 - straight**2, 0.0)) / total)
    surely = root(room - 3.0 * rounding, never)

    def decide(scale: float) -> bool:
        if scale < surely:
            return True
        if never >= 0.0 and scale > never:
            return False
        return fits(scale)

    return _bisect(decide)


def _bisect(fits: Callable[[float], bool]) -> float:
    """The largest scale that ``fits``, bisected: hi = 1, doubled while ``fits(hi)`` (up to 2^20), then 40
    halvings of [hi / 2, hi] (of [0, 1] when 1 does not fit)."""
    lo, hi = 0.0, 1.0
    while fits(hi) and hi < 1e6:
        lo, hi = hi, 2.0 * hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def risk_limit(scene: Scene, budget_s: float, offsets: int = 41, fractions: int = 9,
               seeds: Sequence[tuple[np.ndarray, np.ndarray]] = (), waypoints: Sequence[int] = _WAYPOINTS,
               refine: int = _REFINE, memo: dict | None = None,
               crossings: float | None = _CROSSING_STEP, trials: int = POLISH_TRIALS,
               check: Callable[[], None] | None = None) -> RiskLimit:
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
    Where every obstacle keeps to a track across the axis, the search over strip crossings
    (:func:`rcs_planner.planning.crossings.crossing_corners`, on a lateral grid of ``crossings``
    metres; None: not run) gives one more path, polished with its corners as the free waypoints.
    Last, a stochastic polish: a (1+1) evolution strategy from the best path, in the stages of
    :data:`POLISH_STAGES` (29 free waypoints, then 119), ``trials`` random changes of a few
    waypoints each in all (seeded, so the search is deterministic), priced on a coarser grid and the
    result again on ``refine``'s: it leaves the local optima of the coordinate searches, and its
    fine stage finds the paths that cross each strip level and move sideways between the strips.
    ``check``, when given, is called before each path is priced (not when ``memo`` has its price):
    an exception it raises ends the search (a caller's deadline or interruption). A path that
    only matters if it is safer than another is not priced when its floor
    (:meth:`rcs_planner.planning.exact_risk.PathPricer.floor`) shows it is not: the search takes
    the same steps, at a fraction of the pricings.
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
    pricer = PathPricer(obstacles, radii)

    def exact(t: np.ndarray, xy: np.ndarray, grid: int = refine, above: float = math.inf) -> float:
        """The exact P_c of one path on the time grid ``grid`` (from ``memo`` when priced before);
        inf, unpriced, when its floor shows that it is not below ``above``."""
        key = (grid, t.tobytes(), xy.tobytes())
        if key not in memo:
            if above < math.inf and pricer.floor(t, xy) > above + _FLOOR_MARGIN:
                return math.inf
            if check is not None:
                check()
            memo[key] = pricer.exact(t, xy, grid)
        return memo[key]

    def price(offset: float, a: float, b: float, above: float = math.inf) -> tuple[float, tuple | None]:
        path = _swing_path(start, goal, speed, offset, a, b, budget_s)
        if path is None:
            return math.inf, None
        return exact(path[0], path[1], above=above), path

    # the largest offset the budget allows with the shortest swing (a = b = 0.5)
    reach = 0.5 * math.sqrt(max((speed * budget_s) ** 2 - length**2, 0.0))
    straight_p, straight_path = price(0.0, 0.5, 0.5)
    best = (straight_p, (0.0, 0.5, 0.5), straight_path)
    for offset in np.linspace(-reach, reach, offsets):
        for a in np.linspace(0.02, 0.5, fractions):
            for b in np.linspace(0.5, 0.98, fractions):
                p, path = price(float(offset), float(a), float(b), best[0])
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
                p, path = price(*y, above=best[0])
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

    def on_axis(fractions_w: np.ndarray) -> np.ndarray:
        """The polyline's corners before their lateral offsets: start, the waypoints on the axis, goal."""
        base = np.empty((fractions_w.size + 2, 2))
        base[0], base[-1] = start, goal
        base[1:-1] = start[None, :] + fractions_w[:, None] * axis[None, :]
        return base

    def polyline(base: np.ndarray, lateral: np.ndarray) -> tuple[np.ndarray, bool]:
        """The polyline through the corners ``base`` moved by ``lateral`` along the normal (0 at the
        start and goal), and whether it keeps the budget at full speed."""
        pts = base + lateral[:, None] * normal
        step = pts[1:] - pts[:-1]
        return pts, float(np.add.reduce(np.hypot(step[:, 0], step[:, 1]))) / speed <= budget_s * (1 + 1e-12)

    def waypoint_path(fractions_w: np.ndarray, offsets: np.ndarray) -> tuple | None:
        pts, keeps = polyline(on_axis(fractions_w), np.concatenate(([0.0], offsets, [0.0])))
        # two knots a waypoint at least, so that the knots keep the corners of a fine profile
        return full_speed_path(pts, speed, max(121, 2 * fractions_w.size + 3)) if keeps else None

    def fitted(fractions_w: np.ndarray, shape: np.ndarray) -> tuple | None:
        """The path of lateral profile ``shape`` scaled to use the whole budget at full speed (the
        scale bisected on the polyline alone, the path built once)."""
        if not np.any(shape):
            return waypoint_path(fractions_w, shape)
        base = on_axis(fractions_w)
        offsets = np.zeros(base.shape[0])

        def fits(scale: float) -> bool:
            offsets[1:-1] = scale * shape
            return polyline(base, offsets)[1]

        along = np.diff(np.concatenate(([0.0], fractions_w, [1.0]))) * length
        rise = np.diff(np.concatenate(([0.0], shape, [0.0])))
        room = budget_s * (1 + 1e-12) * speed
        return waypoint_path(fractions_w, _bisected_scale(fits, along, rise, room, _length_rounding(base, room))
                             * shape)

    def lateral(xy: np.ndarray, fractions_w: np.ndarray) -> np.ndarray:
        """The lateral offsets of the path ``xy`` at the fractions of the way."""
        along = xy - start
        return np.interp(fractions_w * length, along @ u, along @ normal)

    def priced(fractions_w: np.ndarray, shape: np.ndarray, grid: int = refine,
               above: float = math.inf) -> tuple[float, tuple | None]:
        path = fitted(fractions_w, shape)
        if path is None:
            return math.inf, None
        return exact(path[0], path[1], grid, above), path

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
                    p, trial_path = priced(fractions_w, trial, above=p_cur)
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
                p = exact(seed[0], seed[1], above=best[0])
                if p < best[0]:
                    best = (p, best[1], seed)
            starts += [xy_seed for _t, xy_seed in seeds]
        for xy_start in starts:
            p, path = polished(lateral(xy_start, fractions_w), fractions_w)
            if p < best[0]:
                best = (p, best[1], path)
    found = None if crossings is None else crossing_corners(scene, budget_s, crossings)
    if found is not None:
        along, offsets_c = found
        inner = (along > 1e-9 * length) & (along < length * (1.0 - 1e-9))
        fractions_c, first = np.unique(along[inner] / length, return_index=True)
        if fractions_c.size:
            p, path = polished(offsets_c[inner][first], fractions_c)
            if p < best[0]:
                best = (p, best[1], path)
    for k, (count, share, stage_trials) in enumerate(polish_stages(trials)):
        if stage_trials <= 0:
            continue
        fractions_w = np.linspace(0.0, 1.0, count + 2)[1:-1]
        grid = min(refine, _TRIAL_REFINE)
        shape = lateral(best[2][1], fractions_w)
        p_cur, path = priced(fractions_w, shape, grid)
        rng = np.random.default_rng(k)
        sigma = _TRIAL_STEP
        for _ in range(stage_trials):
            trial = shape + sigma * rng.standard_normal(shape.size) * (rng.random(shape.size) < share)
            p, trial_path = priced(fractions_w, trial, grid, p_cur)
            if p < p_cur:
                p_cur, path, shape, sigma = p, trial_path, trial, sigma * 1.5
            else:
                sigma *= 0.97
                if sigma < _TRIAL_STEP / 20.0:
                    sigma = _TRIAL_STEP  # restart the step: the search has converged locally
        if path is not None:
            p = exact(path[0], path[1], above=best[0])
            if p < best[0]:
                best = (p, best[1], path)
    p, _params, path = best
    if refine != _REFINE:  # priced again on the default grid, with the candidates it must not be worse than
        straight_p = exact(straight_path[0], straight_path[1], _REFINE)
        priced_paths = [(exact(path[0], path[1], _REFINE), path), (straight_p, straight_path)]
        priced_paths += [(exact(c[0], c[1], _REFINE), c) for c in in_budget]
        p, path = min(priced_paths, key=lambda priced_path: priced_path[0])
    return RiskLimit(budget_s, float(p), path[0], path[1], risk_lower_bound(scene, budget_s), float(straight_p))


def reduction_share(p_nominal: float, p: float, p_limit: float) -> float:
    """The share (p_nominal - p) / (p_nominal - p_limit) of the limit's reduction of the nominal P_c
    that a P_c ``p`` reaches: 1 at the limit, 0 at the nominal; NaN when the limit reduces nothing."""
    return (p_nominal - p) / (p_nominal - p_limit) if p_nominal > p_limit else math.nan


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
