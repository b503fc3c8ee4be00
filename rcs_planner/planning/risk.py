"""Risk of an open-loop plan: Monte Carlo collision probability and exact clearance.

The collision probability is the Monte Carlo check of the scenario files (README, "Command
line"; ``monte_carlo`` in ``config/scenarios/*.yaml``): draw
velocity samples per obstacle (nominal + N(0, diag(velocity_variance))), move every
obstacle with its drawn velocity, follow the plan open loop (linear interpolation
between knots) and count a sample as a collision when any obstacle comes closer than
its safe distance at any time of a check grid that holds every knot and has a step no
longer than ``min(safe_distance) / (4 * relative speed bound)``.

Plans are given as knots ``t_knots`` (K,) and ``xy_knots`` (K, 2); obstacles as a
sequence of :class:`~rcs_planner.planning.scene.Obstacle` (position at time 0 of the scene,
constant velocity) with one safe distance each (or one for all). Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the wrappers only read attributes; avoid importing the solver stack
    from rcs_planner.planning.plan import Plan
    from rcs_planner.planning.scene import Obstacle, Scene

#: default cap on the number of check times (a finer grid raises rather than coarsens)
MAX_CHECK_POINTS = 200_000
#: elements of one (samples, obstacles, times) work array: 2**18 float64 = 2 MiB, so the
#: few temporaries of one chunk stay far below 32 MB and mostly in cache
_CHUNK_ELEMENTS = 1 << 18

__all__ = [
    "MAX_CHECK_POINTS",
    "check_times",
    "clearance_profile",
    "collision_probability",
    "collision_probability_loop",
    "clearances",
    "min_clearance",
    "plan_min_clearance",
    "sample_velocities",
    "segment_clearances",
]


# ----------------------------------------------------------------------------- validation
def _knots(t_knots, xy_knots) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_knots, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"t_knots: expected a 1-D array of at least one time, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t_knots: times must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError("t_knots: times must be strictly increasing")
    xy = np.asarray(xy_knots, dtype=float)
    if xy.shape != (t.size, 2):
        raise ValueError(f"xy_knots: expected shape ({t.size}, 2) to match t_knots, got {xy.shape}")
    if not np.all(np.isfinite(xy)):
        raise ValueError("xy_knots: positions must be finite")
    return t, xy


def _pairs(obstacles: Sequence[Obstacle], attribute: str) -> np.ndarray:
    if not obstacles:
        return np.zeros((0, 2))
    try:
        values = np.array([getattr(ob, attribute) for ob in obstacles], dtype=float)
    except (TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"obstacles: cannot read every {attribute} as a pair (x, y): {exc}") from exc
    if values.shape != (len(obstacles), 2):
        raise ValueError(f"obstacles: every {attribute} must be a pair (x, y)")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"obstacles: every {attribute} must be finite")
    return values


def _obstacles(obstacles: Sequence[Obstacle], safe_distances) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions (N, 2), velocities (N, 2), safe distances (N,)) after checks."""
    obstacles = tuple(obstacles)
    n = len(obstacles)
    p0 = _pairs(obstacles, "position")
    v = _pairs(obstacles, "velocity")
    r = np.asarray(safe_distances, dtype=float)
    if r.ndim == 0:
        r = np.full(n, float(r))
    if r.shape != (n,):
        raise ValueError(f"safe_distances: expected one value per obstacle ({n}) or a scalar, got shape {r.shape}")
    if not np.all(np.isfinite(r)) or np.any(r <= 0.0):
        raise ValueError(f"safe_distances: must be finite and positive, got {r.tolist()}")
    return p0, v, r


def _variances(obstacles: Sequence[Obstacle]) -> np.ndarray:
    var = _pairs(obstacles, "velocity_variance")
    if np.any(var < 0.0):
        raise ValueError("obstacles: velocity_variance must be non-negative")
    return var


def _samples(samples, name: str = "samples") -> int:
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)):
        raise TypeError(f"{name}: expected an integer, got {samples!r}")
    if samples < 1:
        raise ValueError(f"{name}: must be >= 1, got {samples}")
    return int(samples)


def _velocity_array(velocities, n_obstacles: int, name: str) -> np.ndarray:
    vel = np.asarray(velocities, dtype=float)
    if vel.ndim != 3 or vel.shape[1:] != (n_obstacles, 2) or vel.shape[0] < 1:
        raise ValueError(f"{name}: expected shape (samples >= 1, {n_obstacles}, 2), got {vel.shape}")
    if not np.all(np.isfinite(vel)):
        raise ValueError(f"{name}: velocities must be finite")
    return vel


# ----------------------------------------------------------------------------- sampling and grid
def sample_velocities(obstacles: Sequence[Obstacle], samples: int, seed: int | None) -> np.ndarray:
    """Velocity samples, shape (samples, n_obstacles, 2): nominal + N(0, diag(velocity_variance)).

    Drawn with ``np.random.default_rng(seed)``: one standard normal per sample, obstacle
    and component (always all of them, so the stream does not depend on which components
    are uncertain). Components with zero variance are exactly nominal.
    """
    samples = _samples(samples)
    obstacles = tuple(obstacles)
    nominal = _pairs(obstacles, "velocity")
    var = _variances(obstacles)
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((samples, len(obstacles), 2))
    return np.where(var > 0.0, nominal + np.sqrt(var) * z, nominal)


def _check_times(t: np.ndarray, xy: np.ndarray, v: np.ndarray, r: np.ndarray, max_points: int) -> np.ndarray:
    if t.size == 1 or r.size == 0:
        return t.copy()
    dt = np.diff(t)
    agent_speed = float(np.max(np.hypot(*np.diff(xy, axis=0).T) / dt))
    obstacle_speed = float(np.max(np.hypot(v[..., 0], v[..., 1])))
    bound = agent_speed + obstacle_speed
    if bound <= 0.0:  # nothing moves: the distances are constant
        return t.copy()
    step = float(np.min(r)) / (4.0 * bound)
    pieces = np.ceil(dt / step)
    total = float(np.sum(np.maximum(pieces, 1.0))) + 1.0
    if total > max_points:
        raise ValueError(
            f"max_points: the check grid needs {total:.0f} times (step {step:.3g} s over "
            f"{t[-1] - t[0]:.3g} s) but max_points is {max_points}; raise it or check the inputs"
        )
    pieces = np.maximum(pieces, 1.0).astype(np.int64)
    seg = np.repeat(np.arange(dt.size), pieces)
    first = np.concatenate(([0], np.cumsum(pieces)[:-1]))
    frac = (np.arange(seg.size) - first[seg]) / pieces[seg]
    grid = np.empty(seg.size + 1)
    grid[:-1] = t[seg] + dt[seg] * frac
    grid[-1] = t[-1]
    return grid


def check_times(
    t_knots,
    xy_knots,
    obstacles: Sequence[Obstacle],
    safe_distances,
    velocity_samples=None,
    *,
    max_points: int = MAX_CHECK_POINTS,
) -> np.ndarray:
    """The Monte Carlo check grid over the plan's time span [t_knots[0], t_knots[-1]].

    Holds every knot; each segment is split evenly so that the step is at most
    ``min(safe_distances) / (4 * bound)``, with ``bound`` = the largest agent speed over
    the plan segments + the largest obstacle speed (nominal and, if given, of the drawn
    ``velocity_samples`` (S, N, 2)). Only the knots when nothing moves or there are no
    obstacles. Raises ValueError when more than ``max_points`` times would be needed.
    """
    t, xy = _knots(t_knots, xy_knots)
    _, v, r = _obstacles(obstacles, safe_distances)
    if velocity_samples is not None:
        v = np.concatenate([v, _velocity_array(velocity_samples, r.size, "velocity_samples").reshape(-1, 2)])
    return _check_times(t, xy, v, r, int(max_points))


# ----------------------------------------------------------------------------- collision probability
def _prepare(t_knots, xy_knots, obstacles, safe_distances, samples, seed, velocities, max_points):
    """Shared set-up of the vectorised and the loop check: grid, agent on it, obstacles, velocities."""
    t, xy = _knots(t_knots, xy_knots)
    obstacles = tuple(obstacles)
    p0, v_nom, r = _obstacles(obstacles, safe_distances)
    if velocities is None:
        vel = sample_velocities(obstacles, _samples(samples), seed)
    else:
        vel = _velocity_array(velocities, r.size, "velocities")
    grid = _check_times(t, xy, np.concatenate([v_nom, vel.reshape(-1, 2)]), r, int(max_points))
    agent = np.column_stack([np.interp(grid, t, xy[:, 0]), np.interp(grid, t, xy[:, 1])])
    return grid, agent, p0, r, vel


def _hits(grid: np.ndarray, agent: np.ndarray, p0: np.ndarray, r: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Per sample: does any obstacle come closer than its safe distance at any grid time."""
    n_samples, n_obs = vel.shape[:2]
    hit = np.zeros(n_samples, dtype=bool)
    if n_obs == 0:
        return hit
    # relative offset at t = 0 of each grid time: c = p0 - agent(t), shape (N, T)
    cx = p0[:, 0, None] - agent[None, :, 0]
    cy = p0[:, 1, None] - agent[None, :, 1]
    r2 = (r * r)[None, :, None]
    block = max(1, min(n_samples, _CHUNK_ELEMENTS // n_obs))
    for s0 in range(0, n_samples, block):
        alive = np.arange(s0, min(s0 + block, n_samples))
        vx = vel[alive, :, 0, None]
        vy = vel[alive, :, 1, None]
        width = max(1, _CHUNK_ELEMENTS // (alive.size * n_obs))
        for k0 in range(0, grid.size, width):
            tt = grid[k0:k0 + width]
            dx = vx * tt
            dx += cx[:, k0:k0 + width]
            dy = vy * tt
            dy += cy[:, k0:k0 + width]
            dx *= dx
            dy *= dy
            dx += dy
            now = (dx < r2).any(axis=(1, 2))
            if now.any():
                hit[alive[now]] = True
                keep = ~now
                alive = alive[keep]
                if alive.size == 0:
                    break
                vx = vx[keep]
                vy = vy[keep]
    return hit


def collision_probability(
    t_knots,
    xy_knots,
    obstacles: Sequence[Obstacle],
    safe_distances,
    samples: int = 1000,
    seed: int | None = 0,
    *,
    velocities=None,
    max_points: int = MAX_CHECK_POINTS,
) -> float:
    """Monte Carlo collision probability P_c of the open-loop plan (vectorised).

    Draws ``samples`` velocities per obstacle with :func:`sample_velocities` (or uses the
    given ``velocities`` (S, N, 2), then ``samples`` and ``seed`` are ignored), checks the
    plan on :func:`check_times` built from the nominal and drawn speeds and returns the
    fraction of samples in which some obstacle comes closer than its safe distance.
    """
    grid, agent, p0, r, vel = _prepare(t_knots, xy_knots, obstacles, safe_distances, samples, seed, velocities,
                                       max_points)
    return float(np.mean(_hits(grid, agent, p0, r, vel)))


def collision_probability_loop(
    t_knots,
    xy_knots,
    obstacles: Sequence[Obstacle],
    safe_distances,
    samples: int = 1000,
    seed: int | None = 0,
    *,
    velocities=None,
    max_points: int = MAX_CHECK_POINTS,
) -> float:
    """Reference P_c with plain Python loops over samples, obstacles and times (slow).

    Same inputs, grid, agent positions and sampled velocities as
    :func:`collision_probability` and the same float arithmetic, so both give exactly the
    same figure; stops checking a sample at its first collision.
    """
    grid, agent, p0, r, vel = _prepare(t_knots, xy_knots, obstacles, safe_distances, samples, seed, velocities,
                                       max_points)
    times = grid.tolist()
    ax, ay = agent[:, 0].tolist(), agent[:, 1].tolist()
    obs = [(float(p[0]), float(p[1]), float(rj) * float(rj)) for p, rj in zip(p0, r)]
    collisions = 0
    for sample in vel.tolist():
        hit = False
        for (px, py, r2), (vx, vy) in zip(obs, sample):
            for k, tk in enumerate(times):
                dx = vx * tk + (px - ax[k])
                dy = vy * tk + (py - ay[k])
                if dx * dx + dy * dy < r2:
                    hit = True
                    break
            if hit:
                break
        collisions += hit
    return collisions / len(vel)


# ----------------------------------------------------------------------------- clearance
def segment_clearances(t_knots, xy_knots, positions, velocities, safe_distances) -> np.ndarray:
    """Exact minimum on each segment of the plan of (distance to each nominal obstacle centre - its safe
    distance), shape (K - 1, N) for K knots.

    ``positions`` and ``velocities`` are (N, 2) arrays at the plan's time 0. On each segment
    agent and obstacle move linearly, so the relative position is ``a + b s`` for s in [0, dt];
    its smallest norm is taken in closed form, for every obstacle and segment at once.
    """
    t, xy = _knots(t_knots, xy_knots)
    p0, v, r = _motion(positions, velocities, safe_distances)
    if p0.shape[0] == 0 or t.size == 1:
        return np.zeros((max(t.size - 1, 0), p0.shape[0]))
    rel = _relative(t, xy, p0, v)
    end = np.hypot(rel[-1, :, 0], rel[-1, :, 1])  # the last knot, for round-off at s = dt
    dt = np.diff(t)[:, None, None]
    a = rel[:-1]                                  # (K-1, N, 2)
    b = (rel[1:] - rel[:-1]) / dt                 # relative velocity on each segment
    bb = np.einsum("knd,knd->kn", b, b)
    ab = np.einsum("knd,knd->kn", a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(bb > 0.0, -ab / bb, 0.0)
    s = np.clip(s, 0.0, dt[..., 0])
    closest = a + b * s[..., None]
    dist = np.hypot(closest[..., 0], closest[..., 1])
    dist[-1] = np.minimum(dist[-1], end)
    return dist - r


def clearances(t_knots, xy_knots, positions, velocities, safe_distances) -> np.ndarray:
    """Exact minimum over the plan of (distance to each nominal obstacle centre - its safe distance), shape (N,):
    the least of :func:`segment_clearances` (at the single knot of a plan of one)."""
    t, xy = _knots(t_knots, xy_knots)
    p0, v, r = _motion(positions, velocities, safe_distances)
    if p0.shape[0] == 0:
        return np.zeros(0)
    if t.size == 1:
        rel = _relative(t, xy, p0, v)[0]
        return np.hypot(rel[:, 0], rel[:, 1]) - r
    return np.min(segment_clearances(t, xy, p0, v, r), axis=0)


def _motion(positions, velocities, safe_distances) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Obstacle positions and velocities at the plan's time 0 as (N, 2) arrays, and safe distances (N,)."""
    p0 = np.asarray(positions, dtype=float).reshape(-1, 2)
    v = np.asarray(velocities, dtype=float).reshape(-1, 2)
    return p0, v, np.broadcast_to(np.asarray(safe_distances, dtype=float), (p0.shape[0],))


def _relative(t: np.ndarray, xy: np.ndarray, p0: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Relative position obstacle - agent at every time of ``t``: (K, N, 2)."""
    return p0[None] + t[:, None, None] * v[None] - xy[:, None, :]


def min_clearance(t_knots, xy_knots, obstacles: Sequence[Obstacle], safe_distances) -> float:
    """Exact minimum over the plan of (distance to a nominal obstacle centre - its safe distance).

    See :func:`clearances`; ``inf`` without obstacles.
    """
    t, xy = _knots(t_knots, xy_knots)
    p0, v, r = _obstacles(obstacles, safe_distances)
    if r.size == 0:
        return math.inf
    return float(np.min(clearances(t, xy, p0, v, r)))


def clearance_profile(t, t_knots, xy_knots, obstacles: Sequence[Obstacle], safe_distances) -> np.ndarray:
    """Distance to each nominal obstacle minus its safe distance at times ``t``: (len(t), N).

    The agent is interpolated linearly between knots and held at the end knots outside
    the plan; obstacles move with their nominal velocity.
    """
    tk, xy = _knots(t_knots, xy_knots)
    p0, v, r = _obstacles(obstacles, safe_distances)
    times = np.atleast_1d(np.asarray(t, dtype=float))
    if times.ndim != 1:
        raise ValueError(f"t: expected a 1-D array of times, got shape {times.shape}")
    agent = np.column_stack([np.interp(times, tk, xy[:, 0]), np.interp(times, tk, xy[:, 1])])
    rel = _relative(times, agent, p0, v)
    return np.hypot(rel[..., 0], rel[..., 1]) - r[None]


# ----------------------------------------------------------------------------- Scene / Plan wrappers
def _scene_safe_distances(scene: Scene) -> list[float]:
    return [scene.safe_distance_of(ob) for ob in scene.obstacles]


def plan_min_clearance(scene: Scene, plan: Plan) -> float:
    """Exact minimum clearance of ``plan`` to the nominal obstacles of ``scene``."""
    xy = np.column_stack([np.asarray(plan.x, dtype=float), np.asarray(plan.y, dtype=float)])
    return min_clearance(plan.t, xy, scene.obstacles, _scene_safe_distances(scene))
