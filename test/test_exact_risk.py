"""The exact collision probability against Monte Carlo and the evaluator's figures."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rcs_planner.planning import exact_risk
from rcs_planner.planning.exact_risk import exact_collision_probability, exactly_computable, plan_collision_risk
from rcs_planner.planning.risk import collision_probability
from rcs_planner.planning.scene import Agent, Obstacle, RiskConfig, Scene, load_scene, scenario_dir


def random_case(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, list[Obstacle], list[float]]:
    """A random polyline from (0, 0) to (20, 0) at 1 m/s and random obstacles with one uncertain
    velocity component each (along x or y), one of them certain."""
    lateral = rng.uniform(-4.0, 4.0, 4)
    pts = np.column_stack([np.linspace(0.0, 20.0, 6), np.concatenate([[0.0], lateral, [0.0]])])
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.linspace(0.0, float(np.sum(seg)), 41)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    xy = np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
    obstacles, radii = [], []
    for i in range(int(rng.integers(1, 5))):
        along_x = bool(rng.integers(0, 2))
        pos = (float(rng.uniform(3.0, 17.0)), float(rng.choice([-1.0, 1.0]) * rng.uniform(3.0, 8.0)))
        vel = (float(rng.normal(0.0, 0.2)), float(-np.sign(pos[1]) * rng.uniform(0.1, 0.5)))
        var = 0.0 if i == 0 and rng.random() < 0.3 else float(rng.uniform(0.01, 0.2))
        obstacles.append(Obstacle(pos, vel, (var, 0.0) if along_x else (0.0, var), id=str(i)))
        radii.append(float(rng.uniform(0.5, 1.5)))
    return s, xy, obstacles, radii


@pytest.mark.parametrize("seed", range(8))
def test_exact_probability_agrees_with_monte_carlo_on_random_paths(seed: int):
    rng = np.random.default_rng(seed)
    t, xy, obstacles, radii = random_case(rng)
    assert exactly_computable(obstacles)
    exact = exact_collision_probability(t, xy, obstacles, radii)
    n = 40_000
    mc = collision_probability(t, xy, obstacles, radii, samples=n, seed=seed)
    se = math.sqrt(max(exact * (1.0 - exact), 1e-12) / n)
    assert abs(mc - exact) <= 3.0 * se + 1e-4, (exact, mc, se)


def whole_grid_probability(t, xy, obstacles, radii, refine: int = 50) -> float:
    """The exact P_c evaluated obstacle by obstacle on the whole fine grid (what
    exact_collision_probability does only where the agent can be in a strip, all obstacles at once)."""
    axes = [exact_risk._uncertain_axis(ob) for ob in obstacles]
    radii = np.asarray(radii, float)
    tracks = exact_risk._Tracks.of(obstacles, axes, radii)
    coarse = exact_risk.PathPricer(obstacles, radii)._coarse(t, xy)
    grid, _ = exact_risk._fine_times(coarse, np.array([0]), np.array([coarse.size - 1]), refine)
    ax, ay = exact_risk._agent_at(grid, t, xy)
    intervals = [exact_risk._obstacle_intervals(grid, *tracks.offsets(ax, ay, grid, i), float(r))
                 for i, r in enumerate(radii)]
    return exact_risk._probability(intervals, np.array([sigma for _e, sigma in axes]))


def weaving_case(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, list[Obstacle], list[float]]:
    """A path that zigzags across the track of an obstacle moving along x (several stays in its
    strip), one that starts inside the strip of another, and the time axis shifted."""
    t = np.linspace(0.0, 24.0, 25) + float(rng.choice([0.0, 1.5]))
    xy = np.column_stack([np.linspace(0.0, 24.0, 25), 1.5 * np.sin(np.linspace(0.0, 5.0 * math.pi, 25))])
    track = (float(rng.uniform(0.0, 10.0)), float(rng.uniform(-0.3, 0.3)))
    obstacles = [Obstacle(track, (0.5, 0.0), (0.05, 0.0), id="along"),
                 Obstacle((float(rng.uniform(-0.5, 0.5)), -3.0), (0.0, 0.4), (0.0, 0.1), id="at-start"),
                 Obstacle((12.0, 6.0), (0.0, -0.5), (0.0, 0.0), id="certain")]
    return t, xy, obstacles, [1.0, float(rng.uniform(0.5, 3.5)), 0.8]


@pytest.mark.parametrize("seed", range(12))
def test_the_windowed_evaluation_equals_the_whole_grid_bit_for_bit(seed: int):
    rng = np.random.default_rng(100 + seed)
    cases = [random_case(rng) for _ in range(5)] + [weaving_case(rng) for _ in range(3)]
    # far from the origin, where the rounding of the positions is largest
    t, xy, obstacles, radii = weaving_case(rng)
    far = np.array([3.0e6, -2.0e6])
    cases.append((t, xy + far, [dataclasses.replace(ob, position=tuple(np.asarray(ob.position) + far))
                                for ob in obstacles], radii))
    for refine in (10, 50):
        for t, xy, obstacles, radii in cases:
            assert exact_collision_probability(t, xy, obstacles, radii, refine) == \
                whole_grid_probability(t, xy, obstacles, radii, refine)
    t, xy, obstacles, radii = cases[-1]
    one = exact_collision_probability(t[:1], xy[:1], obstacles, radii)  # a plan of one knot
    assert one == whole_grid_probability(t[:1], xy[:1], obstacles, radii)


@pytest.mark.parametrize("seed", range(8))
def test_the_floor_is_below_the_exact_probability_on_every_grid(seed: int):
    """PathPricer.floor, from the knots alone, never exceeds the exact P_c on any time grid, and the
    pricer's exact P_c is exact_collision_probability's."""
    rng = np.random.default_rng(300 + seed)
    for t, xy, obstacles, radii in [random_case(rng) for _ in range(4)] + [weaving_case(rng)]:
        pricer = exact_risk.PathPricer(obstacles, radii)
        floor = pricer.floor(t, xy)
        assert 0.0 <= floor
        for refine in (1, 5, 50):
            assert floor <= pricer.exact(t, xy, refine) + 1e-12
        assert pricer.exact(t, xy) == exact_collision_probability(t, xy, obstacles, radii)


def test_the_floor_of_one_crossing_closes_on_the_closed_form_as_the_knots_get_dense():
    """The agent runs along y = 0 at 1 m/s across the track x = 10 of an obstacle that starts at
    (10, -5) with speed 0.5 + u along y, u ~ N(0, 0.2^2), safe distance 1: it is in the strip for
    9 < t < 11, where the colliding u are (5 - 0.5 t -+ h(t)) / t, h = sqrt(1 - (t - 10)^2). The
    union over the stay (a dense scan of it) gives P_c; the floor of a plan with knots every
    0.01 s is within 1e-3 below it, and a plan whose only knots are its ends has the floor 0."""
    obstacles, radii = [Obstacle((10.0, -5.0), (0.0, 0.5), (0.0, 0.04), id="o")], [1.0]
    stay = np.linspace(9.0, 11.0, 200_001)
    h = np.sqrt(np.maximum(1.0 - (stay - 10.0) ** 2, 0.0))
    lo, hi = float(np.min((5.0 - 0.5 * stay - h) / stay)), float(np.max((5.0 - 0.5 * stay + h) / stay))
    closed = 0.5 * (math.erf(hi / 0.2 / math.sqrt(2.0)) - math.erf(lo / 0.2 / math.sqrt(2.0)))
    pricer = exact_risk.PathPricer(obstacles, radii)
    t = np.linspace(0.0, 20.0, 2001)
    xy = np.column_stack([t, np.zeros_like(t)])
    assert pricer.exact(t, xy) == pytest.approx(closed, abs=1e-6)
    assert closed - 1e-3 <= pricer.floor(t, xy) <= pricer.exact(t, xy)
    assert pricer.floor(t[[0, -1]], xy[[0, -1]]) == 0.0 < pricer.exact(t[[0, -1]], xy[[0, -1]])


def test_exact_probability_of_the_reference_scenes_matches_the_evaluators_figures():
    """The nominal plan of multi_n2 (straight at full speed) has P_c 0.280 (an independent evaluation);
    a path far from every obstacle has P_c 0, one through a certain obstacle 1."""
    scene = load_scene(scenario_dir() / "multi_n2.yaml")
    t = np.linspace(0.0, 30.0, 61)
    straight = np.column_stack([t, np.zeros_like(t)])
    radii = [scene.safe_distance_of(o) for o in scene.obstacles]
    assert exact_collision_probability(t, straight, scene.obstacles, radii) == pytest.approx(0.3067, abs=2e-3)
    far = np.column_stack([t, np.full_like(t, 100.0)])
    assert exact_collision_probability(t, far, scene.obstacles, radii) == 0.0
    wall = [Obstacle((15.0, 0.0), (0.0, 0.0), (0.0, 0.0), id="wall")]
    assert exact_collision_probability(t, straight, wall, [1.0]) == 1.0


def test_two_uncertain_components_fall_back_to_monte_carlo_with_its_error():
    scene = Scene(name="both", agent=Agent(start=(0.0, 0.0), goal=(20.0, 0.0)), safe_distance=1.0,
                  obstacles=(Obstacle((10.0, 4.0), (0.0, -0.4), (0.05, 0.05), id="a"),), risk=RiskConfig())
    t = np.linspace(0.0, 20.0, 41)
    xy = np.column_stack([t, np.zeros_like(t)])
    est = plan_collision_risk(scene, t, xy, samples=2000, seed=1)
    assert est.method == "monte_carlo" and 0.0 < est.value < 1.0
    assert est.standard_error == pytest.approx(math.sqrt(est.value * (1 - est.value) / 2000))
    with pytest.raises(ValueError, match="two uncertain"):
        exact_collision_probability(t, xy, scene.obstacles, [1.0])
