"""The exact collision probability against Monte Carlo, and the risk limit against its bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rcs_planner.planning import exact_risk
from rcs_planner.planning.exact_risk import (
    exact_collision_probability,
    exactly_computable,
    plan_collision_risk,
    risk_limit,
    risk_lower_bound,
)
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


@pytest.mark.parametrize("name", ["multi_n2", "multi_n3"])
def test_the_limit_is_between_the_lower_bound_and_the_straight_line(name: str):
    scene = load_scene(scenario_dir() / f"{name}.yaml")
    budget = 1.1 * 30.0
    limit = risk_limit(scene, budget, offsets=11, fractions=5)
    radii = [scene.safe_distance_of(o) for o in scene.obstacles]
    # the path found keeps the budget at full speed and its P_c is what it reports
    assert limit.t[-1] <= budget * (1 + 1e-9)
    assert np.all(np.hypot(*np.diff(limit.xy, axis=0).T) <= np.diff(limit.t) * scene.agent.max_speed * (1 + 1e-9))
    np.testing.assert_allclose(limit.xy[[0, -1]], [scene.agent.start, scene.agent.goal], atol=1e-9)
    assert limit.collision_probability == pytest.approx(
        exact_collision_probability(limit.t, limit.xy, scene.obstacles, radii), abs=1e-12)
    assert limit.lower_bound <= limit.collision_probability <= limit.straight
    assert limit.lower_bound == risk_lower_bound(scene, budget)
    # more time can only help the bound
    assert risk_lower_bound(scene, 1.3 * 30.0) <= limit.lower_bound


def test_a_seed_path_is_a_candidate_of_the_limit():
    """A seed within the budget bounds the limit from above; one beyond it is never returned."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    budget = 1.1 * 30.0
    fine = risk_limit(scene, budget, offsets=11, fractions=5)
    # an edited copy of the fine path: worse than it, and not where a coarse scan starts
    seed_xy = fine.xy + np.column_stack([np.zeros(fine.t.size), 0.3 * np.sin(np.linspace(0, np.pi, fine.t.size))])
    seed_t = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(seed_xy, axis=0).T))]) / scene.agent.max_speed
    radii = [scene.safe_distance_of(o) for o in scene.obstacles]
    seed_p = exact_collision_probability(seed_t, seed_xy, scene.obstacles, radii)
    seeded = risk_limit(scene, max(budget, seed_t[-1]), offsets=3, fractions=2, seeds=[(seed_t, seed_xy)])
    assert seeded.collision_probability <= seed_p
    # too slow for the budget: not a candidate as it is, and the path returned keeps the budget
    tight = risk_limit(scene, 30.5, offsets=3, fractions=2, seeds=[(seed_t, seed_xy)])
    assert tight.t[-1] <= 30.5 * (1 + 1e-9) < seed_t[-1]


def test_a_quick_limit_is_priced_on_the_default_grid():
    """Fewer waypoints and a coarse pricing grid make a quick search: its answer is priced again on
    the default grid and is still never worse than the straight line, nor better than the bound."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    budget = 1.1 * 30.0
    quick = risk_limit(scene, budget, offsets=5, fractions=3, waypoints=(5,), refine=3)
    radii = [scene.safe_distance_of(o) for o in scene.obstacles]
    assert quick.t[-1] <= budget * (1 + 1e-9)
    assert quick.collision_probability == pytest.approx(
        exact_collision_probability(quick.t, quick.xy, scene.obstacles, radii), abs=1e-12)
    straight = exact_collision_probability([0.0, 30.0], [scene.agent.start, scene.agent.goal], scene.obstacles, radii)
    assert quick.straight == pytest.approx(straight, abs=1e-6)  # the same line on other knots
    assert quick.lower_bound <= quick.collision_probability <= quick.straight
    # the coarse grid prices close to the default one
    assert exact_collision_probability(quick.t, quick.xy, scene.obstacles, radii, refine=3) == pytest.approx(
        quick.collision_probability, abs=0.01)
    with pytest.raises(ValueError, match="waypoints"):
        risk_limit(scene, budget, waypoints=())


def test_a_memo_prices_each_path_once_and_changes_nothing(monkeypatch):
    """With a memo shared by two searches of one scene, the second prices only paths the first did not
    (none when it repeats it), and both answers are the ones without a memo."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    quick = {"offsets": 5, "fractions": 3, "waypoints": (5,), "refine": 3}
    plain = risk_limit(scene, 33.0, **quick)
    calls = []
    price = exact_risk.exact_collision_probability
    monkeypatch.setattr(exact_risk, "exact_collision_probability", lambda *a, **k: calls.append(1) or price(*a, **k))
    memo: dict = {}
    first = risk_limit(scene, 33.0, memo=memo, **quick)
    priced = len(calls)
    again = risk_limit(scene, 33.0, memo=memo, **quick)
    assert priced == len(memo) > 0 and len(calls) == priced  # the repeat priced nothing
    seeded = risk_limit(scene, 33.0, seeds=[(first.t, first.xy + np.array([0.0, 0.5]))], memo=memo, **quick)
    assert len(calls) > priced
    for found, expected in ((first, plain), (again, plain),
                            (seeded, risk_limit(scene, 33.0, seeds=[(first.t, first.xy + np.array([0.0, 0.5]))],
                                                **quick))):
        assert found.collision_probability == expected.collision_probability
        np.testing.assert_array_equal(found.xy, expected.xy)
