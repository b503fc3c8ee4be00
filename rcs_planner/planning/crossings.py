"""The full-speed path of lowest collision probability through the strips of obstacles that cross
the start-goal axis, by dynamic programming (:func:`crossing_corners`): one of the paths the risk
limit search (:func:`rcs_planner.planning.limit.risk_limit`) polishes. Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rcs_planner.planning.exact_risk import _phi, _uncertain_axis
from rcs_planner.planning.scene import Scene

__all__ = ["crossing_corners", "crossing_path", "full_speed_path"]

#: the stage cost's samples along each straight segment of the crossing search
_STAGE_SAMPLES = 17
#: the entry times at which a crossing is priced, over the budget's slack
_COST_SLACKS = 25
#: the steepest crossing of a band the search tries, lateral metres per metre of the way
_STEEPEST = 2.0


@dataclass(frozen=True)
class _Track:
    """What a crossing's cost needs of one obstacle: its uncertain direction e and the normal to it,
    the standard deviation of its speed along e, its start, velocity and safe distance."""

    e: np.ndarray
    perp: np.ndarray
    sigma: float
    p0: np.ndarray
    v0: np.ndarray
    r: float


def _axis_tracks(scene: Scene) -> list[tuple[float, _Track]] | None:
    """Where each obstacle's track meets the start-goal axis (its distance along it) and the track,
    when every obstacle keeps to a track across the axis (its uncertain direction and its velocity
    both normal to the axis, so that its strip is a fixed band of the axis); else None."""
    start, goal = np.asarray(scene.agent.start, float), np.asarray(scene.agent.goal, float)
    length = float(np.hypot(*(goal - start)))
    if length <= 0.0:
        return None
    u = (goal - start) / length
    out = []
    for ob in scene.obstacles:
        try:
            e, sigma = _uncertain_axis(ob)
        except ValueError:
            return None
        if abs(float(e @ u)) > 1e-9 or abs(float(np.asarray(ob.velocity, float) @ u)) > 1e-9:
            return None
        xi = float((np.asarray(ob.position, float) - start) @ u)
        out.append((xi, _Track(e, np.array([-e[1], e[0]]), sigma, np.asarray(ob.position, float),
                               np.asarray(ob.velocity, float), scene.safe_distance_of(ob))))
    return out


def crossing_path(scene: Scene, budget_s: float, lateral_step: float = 0.25,
                  slack_steps: int = 120) -> tuple[np.ndarray, np.ndarray] | None:
    """The full-speed path of lowest P_c through the strip crossings (knot times and positions), by
    dynamic programming; see :func:`crossing_corners`, which gives its corners."""
    found = crossing_corners(scene, budget_s, lateral_step, slack_steps)
    if found is None:
        return None
    along, offsets = found
    start, goal = np.asarray(scene.agent.start, float), np.asarray(scene.agent.goal, float)
    u = (goal - start) / float(np.hypot(*(goal - start)))
    pts = start[None, :] + along[:, None] * u + offsets[:, None] * np.array([-u[1], u[0]])
    return full_speed_path(pts, float(scene.agent.max_speed))


def crossing_corners(scene: Scene, budget_s: float, lateral_step: float = 0.25,
                     slack_steps: int = 120) -> tuple[np.ndarray, np.ndarray] | None:
    """The corners of the full-speed path of lowest P_c through the strip crossings, by dynamic
    programming: their distances along the start-goal axis and lateral offsets from it.

    Applies when every obstacle keeps to a track across the start-goal axis
    (:func:`_axis_tracks`): then each obstacle's strip is a band of the axis, every path that goes
    forwards crosses the bands in turn, and an obstacle's collision probability depends only on
    how the path crosses its band. The path is a polyline with a corner at each end of each band
    (overlapping bands merged), at lateral offsets on a grid of ``lateral_step`` within the reach of
    the budget; the state at a corner is its offset and the time the path has spent beyond the
    straight run (on a grid of ``slack_steps`` steps of the budget's slack, rounded to the nearest).
    Between bands the path may also spend time by a detour, a corner halfway that meets no band: a
    full-speed path that crosses the next band later, as waiting would. The corners include one on
    each crossing at the obstacle's track, where a polish may bend the crossing away from it.
    A crossing's cost is -log(1 - P) of the obstacles of its band, priced as
    :func:`exact_collision_probability` does on samples of the straight crossing (on a coarser grid
    of entry times, interpolated); obstacles are independent, so the costs add up and the path of
    least cost is the path of least P_c on this grid. The path runs at full speed and may come out a
    little over the budget by the rounding; None when the method does not apply or the budget
    leaves no slack.
    """
    tracks = _axis_tracks(scene)
    ag = scene.agent
    start, goal = np.asarray(ag.start, float), np.asarray(ag.goal, float)
    length = float(np.hypot(*(goal - start)))
    speed = float(ag.max_speed)
    slack = float(budget_s) - length / speed
    if not tracks or slack <= 0.0 or not lateral_step > 0.0 or slack_steps < 1:
        return None
    u = (goal - start) / length
    n = np.array([-u[1], u[0]])
    # the bands clipped to the way and merged where they overlap: the stages with obstacles
    stages: list[list] = []  # [start, end, [(track's distance along the axis, track)]]
    for xi, track in sorted(tracks, key=lambda along_track: along_track[0]):
        a, b = max(xi - track.r, 0.0), min(xi + track.r, length)
        if b <= a:
            continue
        if stages and a <= stages[-1][1]:
            stages[-1][1] = max(stages[-1][1], b)
            stages[-1][2].append((xi, track))
        else:
            stages.append([a, b, [(xi, track)]])
    reach = 0.5 * math.sqrt(max((speed * budget_s) ** 2 - length**2, 0.0))
    m = int(math.floor(reach / lateral_step))
    ys = lateral_step * np.arange(-m, m + 1)
    ds = slack / slack_steps
    slacks = ds * np.arange(slack_steps + 1)
    ns = slacks.size
    centre = m  # the index of offset 0

    def steps(dx: float) -> np.ndarray:
        """The slack steps each (entry, exit) pair of offsets spends over ``dx`` of the way."""
        extra = (np.hypot(dx, ys[None, :] - ys[:, None]) - dx) / speed
        return np.rint(extra / ds).astype(int)

    def shifted(values: np.ndarray, k: np.ndarray, cost: np.ndarray | float = 0.0) -> np.ndarray:
        """values[i, s - k[i, j]] + cost[i, j, s] for every entry i, exit j and slack s (inf where
        s < k)."""
        out = np.full((values.shape[0], k.shape[1], ns), np.inf)
        for i in range(values.shape[0]):
            for kk in np.unique(k[i]):
                if kk >= ns:
                    continue
                cols = np.flatnonzero(k[i] == kk)
                out[i, cols, kk:] = values[i, None, :ns - kk]
        return out + cost

    value = np.full((ys.size, ns), np.inf)
    value[centre, 0] = 0.0
    corners = [0.0]
    legs: list[tuple] = []  # per leg: its ends, the best entry of each (exit, slack), its steps, its waits

    def leg(value: np.ndarray, a: float, b: float, cost: np.ndarray | None = None,
            centres: Sequence[float] = ()) -> np.ndarray:
        """The least cost at each (exit, slack) after the leg from ``a`` to ``b`` of the way; a leg
        without a band (``cost`` None) may also spend more slack, by a detour that meets no band."""
        k = steps(b - a)
        total = shifted(value, k, 0.0 if cost is None else cost)
        entry = np.argmin(total, axis=0)
        out = np.min(total, axis=0)
        waits = None
        if cost is None:
            # the slack each (exit, slack) is reached from without the detour: the latest cheapest
            least = np.minimum.accumulate(out, axis=1)
            waits = np.maximum.accumulate(np.where(out <= least, np.arange(ns)[None, :], 0), axis=1)
            out = least
        legs.append((a, b, entry, k, waits, centres))
        corners.append(b)
        return out

    tau = np.linspace(0.0, 1.0, _STAGE_SAMPLES)
    # the crossing costs are smooth in the entry time: priced on a coarser grid of it, interpolated
    coarse = np.linspace(0.0, slack, _COST_SLACKS)
    where = np.interp(slacks, coarse, np.arange(coarse.size))
    below = np.minimum(where.astype(int), coarse.size - 2)
    frac = where - below
    for a, b, members in stages:
        if a > corners[-1]:
            value = leg(value, corners[-1], a)
        dx = b - a
        window = max(1, int(math.ceil(_STEEPEST * dx / lateral_step)))  # the exits a crossing may reach
        cost = np.full((ys.size, ys.size, ns), np.inf)
        t_in = a / speed + coarse  # entry time at each coarse slack
        for i in range(ys.size):
            exits = np.arange(max(0, i - window), min(ys.size, i + window + 1))
            seg = np.hypot(dx, ys[exits] - ys[i])
            lat = ys[i] + tau[None, :] * (ys[exits] - ys[i])[:, None]  # (exit, sample)
            pts = start + (a + tau * dx)[None, :, None] * u + lat[..., None] * n  # (exit, sample, 2)
            tt = np.maximum(t_in[None, :, None] + tau[None, None, :] * seg[:, None, None] / speed, 1e-9)
            c = np.zeros((exits.size, coarse.size))
            for _xi, tr in members:
                d = pts[:, None, :, :] - tr.p0 - tt[..., None] * tr.v0  # (exit, slack, sample, 2)
                d_e, d_p = d @ tr.e, d @ tr.perp
                h = np.sqrt(np.maximum(tr.r * tr.r - d_p * d_p, 0.0))
                inside = np.abs(d_p) < tr.r
                lo = np.min(np.where(inside, (d_e - h) / tt, np.inf), axis=-1)
                hi = np.max(np.where(inside, (d_e + h) / tt, -np.inf), axis=-1)
                hit = hi > lo
                if tr.sigma > 0.0:
                    mass = np.where(hit, _phi(np.where(hit, hi, 0.0) / tr.sigma)
                                    - _phi(np.where(hit, lo, 0.0) / tr.sigma), 0.0)
                else:
                    mass = (hit & (lo < 0.0) & (hi > 0.0)).astype(float)
                c += -np.log(np.maximum(1.0 - mass, 1e-300))
            cost[i, exits] = c[:, below] * (1.0 - frac) + c[:, below + 1] * frac
        value = leg(value, a, b, cost, sorted({xi for xi, _tr in members if a < xi < b}))
    if corners[-1] < length:
        value = leg(value, corners[-1], length)
    s_end = int(np.argmin(value[centre]))
    if not np.isfinite(value[centre, s_end]):
        return None
    # back along the legs: each leg's best entry of the exit and slack reached, and its detour
    along, lateral = [length], [0.0]
    j, s = centre, s_end
    for a, b, entry, k, waits, centres in reversed(legs):
        extra = 0
        if waits is not None:
            extra, s = s - int(waits[j, s]), int(waits[j, s])
        i = int(entry[j, s])
        s -= int(k[i, j])
        if extra > 0:
            along.append(0.5 * (a + b))
            lateral.append(_detour(a, b, float(ys[i]), float(ys[j]), extra * ds * speed))
        for c in reversed(centres):  # corners where the crossing may bulge, on the straight crossing
            along.append(c)
            lateral.append(float(ys[i] + (c - a) / (b - a) * (ys[j] - ys[i])))
        along.append(a)
        lateral.append(float(ys[i]))
        j = i
    return np.asarray(along[::-1]), np.asarray(lateral[::-1])


def _detour(a: float, b: float, y_a: float, y_b: float, extra: float) -> float:
    """The lateral offset of a corner halfway from (a, y_a) to (b, y_b) that makes the way through it
    ``extra`` longer than the straight one (away from the axis)."""
    mid, half = 0.5 * (y_a + y_b), 0.5 * (b - a)
    side = 1.0 if mid >= 0.0 else -1.0
    target = math.hypot(b - a, y_b - y_a) + extra

    def way(shift: float) -> float:
        y = mid + side * shift
        return math.hypot(half, y - y_a) + math.hypot(half, y_b - y)

    lo, hi = 0.0, 1.0
    while way(hi) < target:
        lo, hi = hi, 2.0 * hi
    for _ in range(50):
        m = 0.5 * (lo + hi)
        lo, hi = (m, hi) if way(m) < target else (lo, m)
    return mid + side * lo


def full_speed_path(pts: np.ndarray, speed: float, knots: int = 241) -> tuple[np.ndarray, np.ndarray]:
    """Knot times and positions of the polyline ``pts`` run at ``speed``."""
    seg = np.hypot(*np.diff(pts, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0.0, float(np.sum(seg)), knots)
    xy = np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
    return s / speed, xy
