"""Initial guesses for the scene planner, one per homotopy class that matters.

The problem is non-convex: from a straight line, Ipopt stops at whichever local minimum
hugs the obstacles that line meets. The planner therefore starts from several guesses
and keeps the best. They come from two sources:

- a lattice search in space-time: the straight start-goal segment is cut into stages,
  each with a fan of lateral offsets, and dynamic programming finds the quickest
  lattice path that keeps clear of every obstacle's nominal disc, inflated by k sigma
  of its position spread (sigma_v * t). Each k in ``inflations`` gives one guess, so the
  classes range from "slip through" (k = 0) to "give the uncertain obstacles room";
- side flips: the straight line bent around the most critical obstacles on either
  side, near and far.

For speed-controlled line agents (car vs train) the classes are "go now" and "wait for
the obstacle to pass". A warm re-solve starts from the previous plan, shifted
(:func:`shifted_guess`).
"""

from __future__ import annotations

import math

import numpy as np

from rcs_planner.core.solver import Guess
from rcs_planner.planning.obstacles import crossing_times
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.scene import Obstacle, Scene


def initial_guesses(scene: Scene, intervals: int, max_starts: int) -> list[Guess]:
    """Up to ``max_starts`` initial guesses for ``scene``, most promising first.

    Guesses that keep the nominal obstacles at their safe distance come first, in the order
    they are made; one that crosses an obstacle stands for no homotopy class (it lies on the
    boundary between two) and a solver climbs out of it slowly, so such guesses follow,
    least crossing first, and so do detours of more than twice the straight-line time. Those
    are the ones left out when there are more than ``max_starts``.
    """
    ag = scene.agent
    start, goal = np.asarray(ag.start, float), np.asarray(ag.goal, float)
    length = float(np.hypot(*(goal - start)))
    straight = _guess_from_offsets(scene, intervals, np.array([0.0, 1.0]), np.zeros(2))
    if length < 1e-9 or not scene.obstacles:
        return [straight]
    critical = _critical_obstacles(scene)
    if ag.model == "line":
        guesses = [straight]
        if critical:
            guesses.append(_wait_guess(scene, intervals, critical[0]))
        return guesses[:max_starts]
    penalised = scene.risk.mode != "none" and scene.risk.weight > 0.0
    guesses: list[Guess] = []
    seen: list[np.ndarray] = []

    def add(guess: Guess | None) -> None:
        if guess is None:
            return
        sig = guess.x[:, :2]
        if any(np.max(np.abs(sig - s)) < 0.25 for s in seen):
            return
        seen.append(sig)
        guesses.append(guess)

    inflations = (0.25, 0.1, 0.5, 0.0) if penalised else (0.0, 0.1)
    lattice = lattice_guesses(scene, intervals, inflations)
    add(lattice[0])
    add(straight)
    for g in lattice[1:]:
        add(g)
    for combo in _side_combinations(critical, penalised):
        add(_guess_from_sides(scene, intervals, critical, combo))
    crossing = [_guess_crossing(scene, g) for g in guesses]
    detour = [float(g.T) > 2.0 * float(straight.T) for g in guesses]
    order = sorted(range(len(guesses)), key=lambda i: (crossing[i] > 0.0 or detour[i], crossing[i], detour[i]))
    return [guesses[i] for i in order[:max_starts]]


def swing_guesses(scene: Scene, intervals: int, offset: float | None = None) -> list[Guess]:
    """Two guesses that swing once to each side of the start-goal line and pass every obstacle on
    that side, at full speed: out over the first 15 % of the way, ``offset`` to the side (default
    three safe distances), back over the last 15 %. The shape of the safest open-loop paths when
    obstacles cross the line: waiting never helps, since an obstacle's spread grows with time."""
    d = 3.0 * float(scene.safe_distance) if offset is None else float(offset)
    knots = np.array([0.0, 0.15, 0.85, 1.0])
    return [_guess_from_offsets(scene, intervals, knots, np.array([0.0, side * d, side * d, 0.0]))
            for side in (1.0, -1.0)]


def path_guess(scene: Scene, intervals: int, xy: np.ndarray) -> Guess:
    """A guess that follows the path through the points ``xy`` (start to goal) at full speed, for
    example the safest open-loop path of :func:`rcs_planner.planning.limit.risk_limit`."""
    return _guess_from_polyline(scene, intervals, np.asarray(xy, float))


def _guess_crossing(scene: Scene, guess: Guess) -> float:
    """How deep a guess enters the safe distance of the nominal obstacles (0: not at all), at its
    knots and the midpoints between them."""
    t = np.linspace(0.0, float(guess.T), guess.x.shape[0])
    xy = guess.x[:, :2] if guess.x.shape[1] >= 2 else np.column_stack([guess.x[:, 0], np.zeros(t.size)])
    t = np.concatenate([t, 0.5 * (t[1:] + t[:-1])])
    xy = np.vstack([xy, 0.5 * (xy[1:] + xy[:-1])])
    pos = np.array([o.position for o in scene.obstacles])
    vel = np.array([o.velocity for o in scene.obstacles])
    radius = np.array([scene.safe_distance_of(o) for o in scene.obstacles])
    centres = pos[None, :, :] + t[:, None, None] * vel[None, :, :]
    depth = radius[None, :] - np.hypot(*np.moveaxis(xy[:, None, :] - centres, -1, 0))
    return float(max(np.max(depth), 0.0))


# ----------------------------------------------------------------------------- geometry
def _frame(scene: Scene):
    ag = scene.agent
    start, goal = np.asarray(ag.start, float), np.asarray(ag.goal, float)
    delta = goal - start
    length = float(np.hypot(*delta))
    e = delta / length if length > 1e-9 else np.array([1.0, 0.0])
    n = np.array([-e[1], e[0]])
    return start, goal, length, e, n


def _critical_obstacles(scene: Scene) -> list[tuple]:
    """Obstacles near the straight path: (clearance, along fraction, lateral, radius, obstacle, time)."""
    start, goal, length, e, n = _frame(scene)
    vmax = scene.agent.max_speed
    out = []
    times = crossing_times(scene.obstacles, start, goal, vmax)
    for ob, t_c in zip(scene.obstacles, times):
        t_c = float(t_c)
        pos = np.asarray(ob.position) + t_c * np.asarray(ob.velocity)
        agent = start + e * vmax * t_c
        radius = scene.safe_distance_of(ob)
        clearance = float(np.hypot(*(pos - agent))) - radius
        spread = 2.0 * math.sqrt(max(ob.velocity_variance)) * t_c
        if clearance < radius + spread + 1.0:
            out.append((clearance, float(e @ (pos - start)) / length, float(n @ (pos - start)), radius, ob, t_c))
    out.sort(key=lambda c: c[0])
    return out


def _side_combinations(critical: list[tuple], penalised: bool) -> list[tuple[list[float], float]]:
    margins = (0.3, 2.5) if penalised else (0.3,)
    natural = [(-1.0 if c[2] > 0 else 1.0) for c in critical]
    combos = [(list(natural), m) for m in margins]
    for k in range(len(critical)):
        for m in margins:
            flipped = list(natural)
            flipped[k] = -flipped[k]
            combos.append((flipped, m))
    if len(critical) > 1:
        combos.extend(([-s for s in natural], m) for m in margins)
    return combos


def _guess_from_sides(scene: Scene, intervals: int, critical: list[tuple], combo) -> Guess:
    sides, margin = combo
    knots = [(0.0, 0.0), (1.0, 0.0)]
    for side, c in zip(sides, critical):
        knots.append((min(max(c[1], 0.05), 0.95), c[2] + side * (c[3] + margin)))
    knots.sort(key=lambda k: k[0])
    return _guess_from_offsets(scene, intervals, np.array([k[0] for k in knots]), np.array([k[1] for k in knots]))


def _guess_from_offsets(scene: Scene, intervals: int, s_knots: np.ndarray, offsets: np.ndarray) -> Guess:
    """The straight path with lateral offsets interpolated at path fractions, at full speed."""
    start, _goal, length, e, n = _frame(scene)
    s_dense = np.linspace(0.0, 1.0, 400)
    lat = np.interp(s_dense, s_knots, offsets)
    pts = start + np.outer(s_dense * length, e) + np.outer(lat, n)
    return _guess_from_polyline(scene, intervals, pts)


def _guess_from_polyline(scene: Scene, intervals: int, pts: np.ndarray) -> Guess:
    """A guess that follows a polyline at the maximum speed, resampled onto the knots."""
    ag = scene.agent
    seg = np.hypot(*np.diff(pts, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = max(float(arc[-1]), 1e-6)
    s_res = np.linspace(0.0, total, intervals + 1)
    xy = np.column_stack([np.interp(s_res, arc, pts[:, 0]), np.interp(s_res, arc, pts[:, 1])])
    T = total / ag.max_speed
    d = np.diff(xy, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    if ag.model == "unicycle":
        return Guess(T=T, x=xy, u=np.column_stack([heading, np.ones(intervals)]))
    if ag.model == "constant_speed":
        return Guess(T=T, x=xy, u=heading[:, None])
    return Guess(T=T, x=xy[:, :1], u=np.ones((intervals, 1)))


# ----------------------------------------------------------------------------- lattice search
def lattice_guesses(scene: Scene, intervals: int, inflations: tuple[float, ...], stages: int = 24,
                    lanes: int = 41, margin: float = 0.25, max_slope: float = 4.0) -> list[Guess | None]:
    """For each inflation k, the quickest space-time lattice path clear of the obstacles inflated by
    k sigma (None when no lattice path is clear); the searches run side by side in one array pass."""
    start, _goal, length, e, n = _frame(scene)
    vmax = scene.agent.max_speed
    obstacles = list(scene.obstacles)
    pos0 = np.array([o.position for o in obstacles])  # (N, 2)
    vel = np.array([o.velocity for o in obstacles])
    sigma = np.sqrt(np.array([max(o.velocity_variance) for o in obstacles]))
    radius = np.array([scene.safe_distance_of(o) for o in obstacles])
    infl = np.asarray(inflations, dtype=float)[:, None, None, None]  # (K, 1, 1, 1)
    K = infl.shape[0]
    half_width = max(4.0 * float(np.max(radius)) + 2.0, 0.35 * length)
    lateral = np.linspace(-half_width, half_width, lanes)
    step = length / stages
    centre = lanes // 2
    INF = math.inf
    cost = np.full((K, lanes), INF)
    time_at = np.full((K, lanes), INF)
    cost[:, centre] = 0.0
    time_at[:, centre] = 0.0
    parent = np.zeros((stages, K, lanes), dtype=int)
    # an edge climbs at most max_slope lateral metres per metre along the path (76 degrees): the
    # steeper ones are never quick, and leaving them out makes the search several times cheaper
    spacing = lateral[1] - lateral[0]
    reach = min(lanes - 1, max(1, int(math.floor(max_slope * step / spacing + 1e-9))))
    offsets = np.arange(-reach, reach + 1)
    to = np.arange(lanes)
    frm = to[:, None] - offsets[None, :]  # (to, J): the lane each edge comes from
    valid = (frm >= 0) & (frm < lanes)
    frm = np.clip(frm, 0, lanes - 1)
    dl = lateral[to][:, None] - lateral[frm]  # (to, J)
    ds = np.hypot(step, dl)
    for k in range(stages):
        t_from = time_at[:, frm]  # (K, to, J)
        t_end = t_from + ds / vmax
        edge_ok = np.isfinite(t_end) & valid
        bad = np.zeros(t_end.shape, dtype=bool)
        extra = np.zeros(t_end.shape)
        for frac in (0.5, 1.0):
            a = (k + frac) * step
            # positions along the edges (to, J), the same for every inflation
            px = start[0] + a * e[0] + (lateral[frm] + frac * dl) * n[0]
            py = start[1] + a * e[1] + (lateral[frm] + frac * dl) * n[1]
            tt = t_from + frac * ds / vmax
            tt = np.where(np.isfinite(tt), tt, 0.0)[..., None]  # (K, to, J, 1); unreachable: masked
            dist = np.hypot(px[None, :, :, None] - (pos0[:, 0] + tt * vel[:, 0]),
                            py[None, :, :, None] - (pos0[:, 1] + tt * vel[:, 1]))  # (K, to, J, N)
            need = radius + margin + infl * sigma * tt
            bad |= np.any(dist < need, axis=-1)
            extra += 0.05 * np.sum(np.exp(-(dist - need)), axis=-1)
        total = np.where(edge_ok & ~bad, cost[:, frm] + ds / vmax + extra, INF)
        if k == stages - 1:
            total[:, to != centre, :] = INF
        best = np.argmin(total, axis=2)  # (K, to)
        new_cost = np.take_along_axis(total, best[:, :, None], axis=2)[:, :, 0]
        new_time = np.where(np.isfinite(new_cost), np.take_along_axis(t_end, best[:, :, None], axis=2)[:, :, 0], INF)
        parent[k] = frm[to[None, :], best]
        cost, time_at = new_cost, new_time
    out: list[Guess | None] = []
    for i in range(K):
        if not math.isfinite(cost[i, centre]):
            out.append(None)
            continue
        path = [centre]
        for k in range(stages - 1, -1, -1):
            path.append(parent[k, i, path[-1]])
        path = path[::-1]
        pts = np.array([start + (k * step) * e + lateral[j] * n for k, j in enumerate(path)])
        out.append(_guess_from_polyline(scene, intervals, pts))
    return out


def _wait_guess(scene: Scene, intervals: int, critical: tuple) -> Guess:
    """Line model: reach the crossing just after the critical obstacle has passed."""
    ag = scene.agent
    ob: Obstacle = critical[4]
    radius = critical[3]
    start, goal = ag.start[0], ag.goal[0]
    direction = 1.0 if goal >= start else -1.0
    length = abs(goal - start)
    vy = ob.velocity[1]
    if abs(vy) < 1e-9:
        return _guess_from_offsets(scene, intervals, np.array([0.0, 1.0]), np.zeros(2))
    t_clear = (-ob.position[1] + math.copysign(radius + 0.5, vy)) / vy
    w = ob.track_half_width or radius
    to_track = max(abs(ob.position[0] - start) - w, 0.0)
    T = max(t_clear + (length - to_track) / ag.max_speed, 1.05 * length / ag.max_speed)
    t = np.linspace(0.0, T, intervals + 1)
    t_edge = T - (length - to_track) / ag.max_speed
    x = np.where(t < t_edge, start + direction * to_track * t / max(t_edge, 1e-6),
                 start + direction * (to_track + ag.max_speed * (t - t_edge)))
    x = np.clip(x, min(start, goal), max(start, goal))
    u = np.clip(np.abs(np.diff(x)) / (T / intervals) / ag.max_speed, 0.0, 1.0)
    return Guess(T=T, x=x[:, None], u=u[:, None])


def shifted_guess(plan: Plan, shift: float, intervals: int, model: str) -> Guess:
    """The previous plan from ``shift`` seconds on, resampled onto a fresh grid."""
    T_prev = plan.travel_time
    shift = float(np.clip(shift, 0.0, 0.9 * T_prev))
    T = T_prev - shift
    t_new = shift + np.linspace(0.0, T, intervals + 1)
    x = np.interp(t_new, plan.t, plan.x)
    y = np.interp(t_new, plan.t, plan.y)
    tc = shift + np.linspace(0.0, T, intervals + 1)[:-1]
    idx = np.clip(np.searchsorted(plan.t, tc, side="right") - 1, 0, plan.t.size - 2)
    if model == "line":
        s = plan.speed[idx] / max(np.max(plan.speed), 1e-9) if plan.speed is not None else np.ones(intervals)
        return Guess(T=T, x=x[:, None], u=np.clip(s, 0, 1)[:, None])
    heading = plan.heading[idx]
    if model == "constant_speed":
        return Guess(T=T, x=np.column_stack([x, y]), u=heading[:, None])
    vmax = plan.settings.get("max_speed", 1.0) if plan.settings else 1.0
    s = np.clip(plan.speed[idx] / vmax, 0.0, 1.0)
    return Guess(T=T, x=np.column_stack([x, y]), u=np.column_stack([heading, s]))
