"""Tests of rcs_planner.planning.risk: Monte Carlo collision probability and exact clearance."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from rcs_planner.planning import risk
from rcs_planner.planning.exact_risk import exact_collision_probability, plan_collision_risk
from rcs_planner.planning.risk import (
    check_times,
    clearance_profile,
    collision_probability,
    collision_probability_loop,
    min_clearance,
    plan_min_clearance,
    sample_velocities,
)
from rcs_planner.planning.scene import MonteCarloConfig, Obstacle, Scene

# ----------------------------------------------------------------------------- the analytic case
# Agent on the x-axis from (0, 0) to (10, 0) at speed 1; one obstacle from (5, 2) moving
# down with speed v ~ N(V0, SIGMA^2) (velocity (0, -v)); safe distance R.
V0 = 0.25
VAR = 0.1
SIGMA = math.sqrt(VAR)
R = 0.6
T_LINE = np.linspace(0.0, 10.0, 41)
XY_LINE = np.column_stack([T_LINE, np.zeros_like(T_LINE)])
CROSSER = Obstacle(position=(5.0, 2.0), velocity=(0.0, -V0), velocity_variance=(0.0, VAR), id="crosser")


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


def _collision_speeds() -> tuple[float, float]:
    """The speeds (v_lo, v_hi) between which the crossing obstacle collides.

    d^2(t) = (t - 5)^2 + (2 - v t)^2 = (1 + v^2) t^2 - (10 + 4 v) t + 29 is smallest at
    t* = (5 + 2 v) / (1 + v^2), where d^2 = (5 v - 2)^2 / (1 + v^2) (the distance from the
    obstacle to the line of relative motion). So the sample collides iff
    (5 v - 2)^2 < R^2 (1 + v^2) (and t* lies in [0, 10]), i.e.
    (25 - R^2) v^2 - 20 v + (4 - R^2) < 0: v strictly between the two roots.
    """
    a, b, c = 25.0 - R * R, -20.0, 4.0 - R * R
    root = math.sqrt(b * b - 4.0 * a * c)
    return (-b - root) / (2.0 * a), (-b + root) / (2.0 * a)


def _min_distance_brute(v: float) -> float:
    t = np.linspace(0.0, 10.0, 200_001)
    return float(np.min(np.hypot(t - 5.0, 2.0 - v * t)))


def test_collision_speeds_are_right():
    v_lo, v_hi = _collision_speeds()
    assert 0.27 < v_lo < 0.28 and 0.53 < v_hi < 0.54
    for v in (v_lo, v_hi):  # the closest approach is inside the plan and grazes the safe distance
        assert 0.0 <= (5.0 + 2.0 * v) / (1.0 + v * v) <= 10.0
        assert _min_distance_brute(v) == pytest.approx(R, abs=1e-6)
    assert _min_distance_brute(0.5 * (v_lo + v_hi)) < R
    assert _min_distance_brute(v_lo - 0.01) > R and _min_distance_brute(v_hi + 0.01) > R


def test_monte_carlo_matches_analytic_probability():
    v_lo, v_hi = _collision_speeds()
    p_exact = _phi((v_hi - V0) / SIGMA) - _phi((v_lo - V0) / SIGMA)
    n = 20_000
    p_mc = collision_probability(T_LINE, XY_LINE, [CROSSER], [R], samples=n, seed=0)
    se = math.sqrt(p_exact * (1.0 - p_exact) / n)
    assert 0.25 < p_exact < 0.32
    assert abs(p_mc - p_exact) < 4.0 * se


def test_monte_carlo_per_sample_agrees_with_geometry():
    """On the drawn speeds, the grid check can differ from the exact set only for grazing samples."""
    v_lo, v_hi = _collision_speeds()
    vel = sample_velocities([CROSSER], 20_000, 1)
    v = -vel[:, 0, 1]
    exact = (v > v_lo) & (v < v_hi)
    p_mc = collision_probability(T_LINE, XY_LINE, [CROSSER], [R], velocities=vel)
    # the grid's minimum distance is never below the true one, and it misses little
    assert p_mc <= exact.mean()
    assert exact.mean() - p_mc < 0.002
    inside = (v > v_lo + 0.01) & (v < v_hi - 0.01)
    outside = (v < v_lo - 0.01) | (v > v_hi + 0.01)
    assert inside.sum() > 1000 and outside.sum() > 1000
    assert collision_probability(T_LINE, XY_LINE, [CROSSER], [R], velocities=vel[inside]) == 1.0
    assert collision_probability(T_LINE, XY_LINE, [CROSSER], [R], velocities=vel[outside]) == 0.0


# ----------------------------------------------------------------------------- sampling and seeds
def test_sample_velocities_shape_and_zero_variance():
    obstacles = [CROSSER, Obstacle(position=(1.0, 1.0), velocity=(0.3, -0.7)),
                 Obstacle(position=(3.0, 1.0), velocity=(1.0, 2.0), velocity_variance=(0.04, 0.0))]
    vel = sample_velocities(obstacles, 5000, 3)
    assert vel.shape == (5000, 3, 2)
    assert np.all(vel[:, 0, 0] == 0.0) and np.all(vel[:, 1] == (0.3, -0.7)) and np.all(vel[:, 2, 1] == 2.0)
    assert np.mean(vel[:, 0, 1]) == pytest.approx(-V0, abs=4 * SIGMA / math.sqrt(5000))
    assert np.std(vel[:, 0, 1]) == pytest.approx(SIGMA, rel=0.05)
    assert np.std(vel[:, 2, 0]) == pytest.approx(0.2, rel=0.05)
    np.testing.assert_array_equal(vel, sample_velocities(obstacles, 5000, 3))


def test_reproducible_under_seed():
    p1 = collision_probability(T_LINE, XY_LINE, [CROSSER], [R], samples=2000, seed=11)
    p2 = collision_probability(T_LINE, XY_LINE, [CROSSER], [R], samples=2000, seed=11)
    p3 = collision_probability(T_LINE, XY_LINE, [CROSSER], [R], samples=2000, seed=12)
    assert p1 == p2
    assert p1 != p3
    assert 0.2 < p1 < 0.4 and 0.2 < p3 < 0.4


# ----------------------------------------------------------------------------- vectorised vs loop
def _weaving_case():
    t = np.linspace(0.0, 12.0, 13)
    xy = np.column_stack([t, 1.2 * np.sin(t / 2.0)])
    obstacles = [
        Obstacle(position=(3.0, 3.0), velocity=(0.0, -0.6), velocity_variance=(0.02, 0.1)),
        Obstacle(position=(7.0, -3.0), velocity=(-0.1, 0.5), velocity_variance=(0.05, 0.05)),
        Obstacle(position=(14.0, 0.0), velocity=(-0.5, 0.0), velocity_variance=(0.1, 0.0)),
    ]
    return t, xy, obstacles, [0.6, 0.8, 0.5]


def test_vectorised_equals_loop_reference():
    t, xy, obstacles, r = _weaving_case()
    p_vec = collision_probability(t, xy, obstacles, r, samples=200, seed=5)
    p_loop = collision_probability_loop(t, xy, obstacles, r, samples=200, seed=5)
    assert 0.05 < p_vec < 0.95  # a case with both outcomes
    assert p_vec == p_loop
    vel = sample_velocities(obstacles, 200, 9)
    assert collision_probability(t, xy, obstacles, r, velocities=vel) == collision_probability_loop(
        t, xy, obstacles, r, velocities=vel)


def test_chunking_does_not_change_the_result(monkeypatch):
    t, xy, obstacles, r = _weaving_case()
    full = collision_probability(t, xy, obstacles, r, samples=300, seed=2)
    for elements in (1, 7, 64, 1000):  # tiny work arrays: many sample blocks and time chunks
        monkeypatch.setattr(risk, "_CHUNK_ELEMENTS", elements)
        assert collision_probability(t, xy, obstacles, r, samples=300, seed=2) == full


def test_no_obstacles_and_single_knot():
    assert collision_probability(T_LINE, XY_LINE, [], [], samples=10) == 0.0
    assert min_clearance(T_LINE, XY_LINE, [], []) == math.inf
    ob = Obstacle(position=(3.0, 4.0), velocity=(1.0, 0.0))
    assert min_clearance([0.0], [[0.0, 0.0]], [ob], 1.0) == pytest.approx(4.0)
    assert collision_probability([0.0], [[0.0, 0.0]], [ob], 1.0, samples=10) == 0.0
    assert collision_probability([0.0], [[0.0, 0.0]], [ob], 5.5, samples=10) == 1.0


# ----------------------------------------------------------------------------- the dense check
def test_dense_check_catches_a_crossing_between_knots():
    r = 0.5
    t = np.array([0.0, 10.0])
    xy = np.array([[0.0, 0.0], [10.0, 0.0]])
    static = Obstacle(position=(5.0, 0.0), velocity=(0.0, 0.0))
    # at the two knots the obstacle is far away ...
    assert np.all(clearance_profile(t, t, xy, [static], [r]) > 4.0)
    # ... but the segment passes straight through it
    assert collision_probability(t, xy, [static], [r], samples=50, seed=0) == 1.0
    assert collision_probability_loop(t, xy, [static], [r], samples=50, seed=0) == 1.0
    assert min_clearance(t, xy, [static], [r]) == pytest.approx(-r, abs=1e-12)
    grid = check_times(t, xy, [static], [r])
    assert grid[0] == 0.0 and grid[-1] == 10.0
    assert np.max(np.diff(grid)) <= r / (4.0 * 1.0) + 1e-12


def test_check_times_holds_knots_and_bounds_the_step():
    t, xy, obstacles, r = _weaving_case()
    grid = check_times(t, xy, obstacles, r)
    assert np.all(np.isin(t, grid))
    assert np.all(np.diff(grid) > 0.0)
    agent_speed = np.max(np.hypot(*np.diff(xy, axis=0).T) / np.diff(t))
    obstacle_speed = max(math.hypot(*ob.velocity) for ob in obstacles)
    assert np.max(np.diff(grid)) <= min(r) / (4.0 * (agent_speed + obstacle_speed)) * (1 + 1e-12)
    # a fast drawn velocity makes the grid finer
    fast = np.zeros((2, 3, 2))
    fast[1, 0] = (20.0, 0.0)
    finer = check_times(t, xy, obstacles, r, fast)
    assert finer.size > grid.size
    assert np.max(np.diff(finer)) <= min(r) / (4.0 * (agent_speed + 20.0)) * (1 + 1e-12)
    # nothing moves: the knots are enough
    still = [Obstacle(position=(0.0, 5.0), velocity=(0.0, 0.0))]
    np.testing.assert_array_equal(check_times([0.0, 1.0, 2.0], np.zeros((3, 2)), still, [1.0]), [0.0, 1.0, 2.0])


# ----------------------------------------------------------------------------- exact clearance
def _random_case():
    rng = np.random.default_rng(7)
    k = 15
    t = np.concatenate(([0.0], np.cumsum(rng.uniform(0.4, 1.2, k - 1))))
    xy = np.cumsum(np.vstack([[0.0, 0.0], rng.normal([0.8, 0.0], 0.6, (k - 1, 2))]), axis=0)
    obstacles = []
    for knot in (3, 7, 11):  # each passes near the path around one knot
        v = rng.normal(0.0, 0.7, 2)
        p0 = xy[knot] + rng.normal(0.0, 0.3, 2) - v * t[knot]
        obstacles.append(Obstacle(position=(float(p0[0]), float(p0[1])), velocity=(float(v[0]), float(v[1]))))
    return t, xy, obstacles, [0.5, 0.7, 0.4]


def test_min_clearance_equals_brute_force():
    t, xy, obstacles, r = _random_case()
    exact = min_clearance(t, xy, obstacles, r)
    tt = np.union1d(np.linspace(t[0], t[-1], 100_001), t)
    agent = np.column_stack([np.interp(tt, t, xy[:, 0]), np.interp(tt, t, xy[:, 1])])
    brute = min(
        float(np.min(np.hypot(*(np.asarray(ob.position) + tt[:, None] * np.asarray(ob.velocity) - agent).T) - rj))
        for ob, rj in zip(obstacles, r)
    )
    assert 0.0 <= brute - exact <= 1e-6
    # the minimum lies between knots: the knots alone overestimate it
    at_knots = float(np.min(clearance_profile(t, t, xy, obstacles, r)))
    assert at_knots > exact + 0.05
    assert float(np.min(clearance_profile(tt, t, xy, obstacles, r))) == pytest.approx(brute, abs=1e-12)


def test_segment_clearances_equal_brute_force_on_each_segment():
    t, xy, obstacles, r = _random_case()
    positions, velocities = [o.position for o in obstacles], [o.velocity for o in obstacles]
    per_segment = risk.segment_clearances(t, xy, positions, velocities, r)
    assert per_segment.shape == (t.size - 1, len(obstacles))
    for k in range(t.size - 1):
        tt = np.linspace(t[k], t[k + 1], 20_001)
        agent = np.column_stack([np.interp(tt, t, xy[:, 0]), np.interp(tt, t, xy[:, 1])])
        for i, (ob, rj) in enumerate(zip(obstacles, r)):
            brute = float(np.min(np.hypot(*(np.asarray(ob.position) + tt[:, None] * np.asarray(ob.velocity)
                                             - agent).T)) - rj)
            assert 0.0 <= brute - per_segment[k, i] <= 1e-6
    np.testing.assert_allclose(np.min(per_segment, axis=0), risk.clearances(t, xy, positions, velocities, r))


def test_clearance_profile_values():
    ob = Obstacle(position=(0.0, 3.0), velocity=(1.0, 0.0))
    prof = clearance_profile([0.0, 4.0, 20.0], [0.0, 4.0], [[0.0, 0.0], [4.0, 0.0]], [ob], [1.0])
    assert prof.shape == (3, 1)
    # agent held at (4, 0) after the plan; the obstacle keeps moving
    np.testing.assert_allclose(prof[:, 0], [2.0, 2.0, math.hypot(16.0, 3.0) - 1.0])


# ----------------------------------------------------------------------------- Scene / Plan wrappers
def test_scene_and_plan_wrappers():
    t, xy, obstacles, r = _weaving_case()
    obstacles = [obstacles[0], Obstacle(position=obstacles[1].position, velocity=obstacles[1].velocity,
                                        velocity_variance=obstacles[1].velocity_variance, radius=0.8), obstacles[2]]
    scene = Scene(safe_distance=0.6, obstacles=tuple(obstacles), monte_carlo=MonteCarloConfig(samples=300, seed=4))
    plan = SimpleNamespace(t=t, x=xy[:, 0], y=xy[:, 1])  # the wrappers read only the knots
    r_scene = [0.6, 0.8, 0.6]
    # the plan's P_c uses each obstacle's own safe distance, and the scene's samples and seed
    for kw, (n, seed) in (({}, (300, 4)), ({"samples": 100, "seed": 1}, (100, 1))):
        est = plan_collision_risk(scene, t, xy, **kw)
        if est.method == "monte_carlo":
            assert est.value == collision_probability(t, xy, obstacles, r_scene, n, seed)
        else:
            assert est.value == pytest.approx(exact_collision_probability(t, xy, obstacles, r_scene), abs=1e-12)
    assert plan_min_clearance(scene, plan) == min_clearance(t, xy, obstacles, r_scene)
    assert plan_min_clearance(scene, plan) != min_clearance(t, xy, obstacles, 0.6)


# ----------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: collision_probability(T_LINE, XY_LINE, [CROSSER], [R], samples=-5), "samples"),
        (lambda: collision_probability(T_LINE, XY_LINE, [CROSSER], [R], samples=0), "samples"),
        (lambda: collision_probability_loop(T_LINE, XY_LINE, [CROSSER], [R], samples=-1), "samples"),
        (lambda: sample_velocities([CROSSER], -3, 0), "samples"),
        (lambda: collision_probability(T_LINE, XY_LINE[:-1], [CROSSER], [R]), "xy_knots"),
        (lambda: min_clearance(T_LINE, XY_LINE[:, :1], [CROSSER], [R]), "xy_knots"),
        (lambda: min_clearance(T_LINE[::-1], XY_LINE, [CROSSER], [R]), "t_knots"),
        (lambda: min_clearance(np.zeros((2, 2)), XY_LINE[:2], [CROSSER], [R]), "t_knots"),
        (lambda: collision_probability(T_LINE, XY_LINE, [CROSSER], [R, R]), "safe_distances"),
        (lambda: min_clearance(T_LINE, XY_LINE, [CROSSER], [-1.0]), "safe_distances"),
        (lambda: collision_probability(T_LINE, XY_LINE, [CROSSER], [R], velocities=np.zeros((10, 2, 2))),
         "velocities"),
        (lambda: check_times(T_LINE, XY_LINE, [CROSSER], [R], np.zeros((10, 2))), "velocity_samples"),
        (lambda: check_times(T_LINE, XY_LINE, [CROSSER], [R], max_points=100), "max_points"),
        (lambda: check_times(T_LINE, XY_LINE, [CROSSER], [1e-9]), "max_points"),
        (lambda: clearance_profile(np.zeros((2, 2)), T_LINE, XY_LINE, [CROSSER], [R]), "t"),
    ],
)
def test_bad_inputs_raise_value_error_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"^{name}:"):
        call()


def test_non_integer_samples_raise_type_error():
    with pytest.raises(TypeError, match="^samples:"):
        collision_probability(T_LINE, XY_LINE, [CROSSER], [R], samples=10.5)
