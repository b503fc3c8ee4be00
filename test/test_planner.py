"""Scene planner: multi-start, dense clearance, car vs train and the scenario files."""

from __future__ import annotations

import numpy as np
import pytest

from rcs_planner.core.solver import Status
from rcs_planner.planning.guesses import initial_guesses
from rcs_planner.planning.planner import PlannerSettings, ScenePlanner, plan_risk, time_bounds
from rcs_planner.planning.risk import clearance_profile
from rcs_planner.planning.scene import Agent, Obstacle, RiskConfig, Scene, load_scene, scenario_dir


@pytest.fixture(scope="module")
def planner() -> ScenePlanner:
    return ScenePlanner(PlannerSettings(max_starts=6))


def _dense_clearance(scene: Scene, plan) -> float:
    """Smallest distance minus safe distance on a fine grid, relative to the safe distance."""
    t = np.linspace(0.0, plan.travel_time, 20001)
    prof = clearance_profile(t, plan.t, plan.positions, list(scene.obstacles),
                             [scene.safe_distance_of(o) for o in scene.obstacles])
    radii = np.array([scene.safe_distance_of(o) for o in scene.obstacles])
    return float(np.min(prof / radii))


@pytest.mark.parametrize("name", ["single_obstacle", "multi_n2", "multi_n3", "multi_n5"])
def test_reference_scenes_solve_and_keep_safe_distance(planner, name):
    scene = load_scene(scenario_dir() / f"{name}.yaml")
    plan = planner.plan(scene)
    assert plan.status is Status.SOLVED
    assert plan.t[0] == 0.0 and plan.t[-1] == pytest.approx(plan.travel_time)
    assert np.allclose(plan.positions[0], scene.agent.start, atol=1e-6)
    assert np.allclose(plan.positions[-1], scene.agent.goal, atol=1e-6)
    # the nominal plan keeps the safe distance everywhere, within 1 % of it
    assert _dense_clearance(scene, plan) > -0.01
    assert plan.min_clearance > -0.01 * scene.safe_distance
    assert 0.0 <= plan.collision_probability <= 1.0
    straight = np.hypot(*np.subtract(scene.agent.goal, scene.agent.start)) / scene.agent.max_speed
    assert plan.travel_time >= straight * (1 - 1e-6)


def test_multistart_finds_the_better_homotopy_class():
    """From the straight line Ipopt is pushed over the first disc into the long way round."""
    # 'near' sits just below the straight path, so the straight guess is pushed upwards;
    # 'wall' overlaps it from above, so that class must climb over both discs. Passing
    # below 'near' is much shorter.
    scene = Scene(
        name="homotopy",
        agent=Agent(model="unicycle", start=(0.0, 0.0), goal=(20.0, 0.0), max_speed=1.0),
        safe_distance=1.0,
        obstacles=(
            Obstacle(position=(10.0, -0.2), velocity=(0.0, 0.0), velocity_variance=(0.0, 0.05), id="near"),
            Obstacle(position=(10.0, 1.5), velocity=(0.0, 0.0), velocity_variance=(0.0, 0.05), id="wall"),
        ),
        risk=RiskConfig(weight=0.0, mode="none"),
    )
    planner = ScenePlanner(PlannerSettings(max_starts=6, monte_carlo=False))
    prob = planner.problem(scene)
    kwargs = prob.solve_kwargs(scene)
    guesses = initial_guesses(scene, planner.settings.intervals, 6)
    assert len(guesses) > 1
    singles = [prob.solver.solve(guess=g, time_bounds=time_bounds(scene), **kwargs) for g in guesses]
    straight = next(r for r, g in zip(singles, guesses) if np.allclose(g.x[:, 1], 0.0))
    plan = planner.plan(scene)
    assert plan.status is Status.SOLVED
    # the multi-start plan passes below 'near' ...
    assert np.max(plan.y) < 0.1 and np.min(plan.y) < -1.0
    # ... while the straight start ends somewhere worse
    assert not straight.success or plan.travel_time < straight.T - 0.1
    assert plan.travel_time == pytest.approx(min(r.T for r in singles if r.success), rel=1e-9)


def test_car_vs_train_larger_weight_waits_for_the_train(planner):
    scene = load_scene(scenario_dir() / "car_vs_train.yaml")
    train = scene.obstacles[0]

    def margin_on_track(plan) -> float:
        t = np.linspace(0.0, plan.travel_time, 20001)
        x = np.interp(t, plan.t, plan.x)
        on = np.abs(x - train.position[0]) <= train.track_half_width
        y_train = train.position_at(t)[:, 1]
        return float(np.min(np.abs(y_train[on])))

    nominal = planner.plan(scene.with_risk(weight=0.0))
    safe = planner.plan(scene.with_risk(weight=30.0))
    assert nominal.status is Status.SOLVED and safe.status is Status.SOLVED
    r = scene.safe_distance
    # Q = 0: the car crosses with the train barely r away
    assert margin_on_track(nominal) == pytest.approx(r, abs=0.05 * r)
    # large Q: a clearly larger margin at the crossing and a lower collision probability
    assert margin_on_track(safe) > 2.0 * r
    assert safe.collision_probability < 0.5 * nominal.collision_probability
    assert safe.travel_time > nominal.travel_time


def test_weight_is_a_parameter_not_a_rebuild(planner):
    scene = load_scene(scenario_dir() / "multi_n2.yaml")
    a = planner.plan(scene.with_risk(weight=0.0))
    n_problems = len(planner._problems)
    b = planner.plan(scene.with_risk(weight=1.0))
    assert len(planner._problems) == n_problems
    assert b.travel_time > a.travel_time
    assert b.collision_probability < a.collision_probability


def test_warm_replan_uses_fewer_iterations(planner):
    scene = load_scene(scenario_dir() / "multi_n2.yaml")
    first = planner.plan(scene)
    moved = scene.with_(obstacles=tuple(o.propagated(0.5) for o in scene.obstacles),
                        agent=scene.agent.__class__(**{**scene.agent.__dict__,
                                                       "start": tuple(first.position_at(0.5))}))
    warm = planner.plan(moved, warm_start=first, shift=0.5)
    cold = planner.plan(moved)
    assert warm.status is Status.SOLVED
    assert warm.starts == 1
    assert warm.iterations < cold.iterations
    assert warm.travel_time == pytest.approx(cold.travel_time, rel=1e-2)


def test_plan_risk_is_reproducible(planner):
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    plan = planner.plan(scene)
    assert plan_risk(scene, plan) == plan_risk(scene, plan) == plan.collision_probability


# ----------------------------------------------------------------------------- one structure, the fast path
REFERENCE = ["single_obstacle", "multi_n2", "multi_n3", "multi_n5", "multi_n10"]


@pytest.fixture(scope="module")
def padded() -> ScenePlanner:
    return ScenePlanner(PlannerSettings(monte_carlo=False, method="sqp", slots=20))


@pytest.mark.parametrize("name", REFERENCE)
def test_fast_path_reaches_the_ipopt_optimum(padded, name):
    """The SQP solver, on the padded 20-slot problem, and Ipopt on the exact-size NLP, from the same starts."""
    scene = load_scene(scenario_dir() / f"{name}.yaml")
    ipopt = ScenePlanner(PlannerSettings(monte_carlo=False, method="ipopt")).plan(scene)
    fast = padded.plan(scene)
    assert ipopt.solved and fast.solved
    assert fast.travel_time == pytest.approx(ipopt.travel_time, rel=1e-5)
    assert fast.result.cost == pytest.approx(ipopt.result.cost, rel=1e-5)
    assert fast.min_clearance > -0.01 * scene.safe_distance
    # the safe distance holds at every constraint point (every RK4 sub-step) within 1e-3 of it
    assert fast.result.max_violation <= 1e-3 * scene.safe_distance


@pytest.mark.parametrize("name", REFERENCE)
def test_padded_problem_has_the_optimum_of_the_exact_size_one(padded, name):
    scene = load_scene(scenario_dir() / f"{name}.yaml")
    exact = ScenePlanner(PlannerSettings(monte_carlo=False, method="sqp", slots=len(scene.obstacles))).plan(scene)
    pad = padded.plan(scene)
    assert exact.solved and pad.solved
    assert pad.travel_time == pytest.approx(exact.travel_time, rel=1e-6)


def test_count_ids_and_uncertainty_churn_builds_nothing():
    planner = ScenePlanner(PlannerSettings(intervals=20, substeps=4, max_starts=1, monte_carlo=False, slots=20))
    base = load_scene(scenario_dir() / "multi_n10.yaml")
    rng = np.random.default_rng(0)
    for step in range(12):
        n = int(rng.integers(0, 21))
        obstacles = []
        for i in range(n):
            var = tuple(float(v) for v in rng.choice([0.0, 0.05, 0.1], size=2))
            obstacles.append(Obstacle((float(rng.uniform(5, 25)), float(rng.choice([-6.0, 6.0]))),
                                      (0.0, float(rng.uniform(-0.3, 0.3))), var, id=f"t{step}_{i}"))
        planner.plan(base.with_(obstacles=tuple(obstacles)))
    assert planner.builds == 1
