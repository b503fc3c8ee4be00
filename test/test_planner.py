"""Scene planner: multi-start, dense clearance, car vs train and the scenario files."""

from __future__ import annotations

import math
import multiprocessing

import numpy as np
import pytest

from rcs_planner.core.solver import Guess, Status
from rcs_planner.core.sqp import SqpOptions
from rcs_planner.planning.guesses import initial_guesses
from rcs_planner.planning.obstacles import crossing_weights, spread_rates, track_normals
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


def test_crossing_weights_follow_the_straight_runs_closest_approach():
    """(T/2 / t_i)^3 with t_i the closest approach of the straight run, clamped to [0.1 T, T]."""
    obstacles = [Obstacle((10.0, 5.0), (0.0, -0.5)),   # closest at t = 12.5 / 1.25 = 10 s
                 Obstacle((2.0, 0.0), (0.0, 0.0)),     # at 2 s, below the floor of 3 s
                 Obstacle((-5.0, 0.0), (0.0, 0.0)),    # behind the start: the floor
                 Obstacle((40.0, 0.0), (0.0, 0.0))]    # beyond the goal: T = 30 s
    weights = crossing_weights(obstacles, (0.0, 0.0), (30.0, 0.0), 1.0)
    np.testing.assert_allclose(weights, [1.5**3, 5.0**3, 5.0**3, 0.5**3], rtol=1e-12)
    # at 2 m/s: T = 15 s, and the relative velocity (-2, -0.5) gives t = 22.5 / 4.25 s
    np.testing.assert_allclose(crossing_weights(obstacles[:1], (0.0, 0.0), (30.0, 0.0), 2.0),
                               [(7.5 / (22.5 / 4.25)) ** 3], rtol=1e-12)
    assert crossing_weights([], (0.0, 0.0), (1.0, 0.0), 1.0).shape == (0,)


def test_crossing_time_weights_are_data_and_change_the_plan(planner):
    """risk.obstacle_weights needs no rebuild; at one alpha it trades the obstacles differently, and the
    plan's settings name the weighting."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml").with_risk(weight=0.3)
    a = planner.plan(scene)
    n_problems = len(planner._problems)
    b = planner.plan(scene.with_risk(obstacle_weights="crossing_time"))
    assert len(planner._problems) == n_problems
    assert a.solved and b.solved
    assert a.settings["obstacle_weights"] == "uniform" and b.settings["obstacle_weights"] == "crossing_time"
    assert np.max(np.abs(b.y - a.y)) > 0.1
    # the same plan as uniform weights with the first obstacle's weight folded into alpha
    one = scene.with_(obstacles=scene.obstacles[:1])
    w = crossing_weights(one.obstacles, one.agent.start, one.agent.goal, one.agent.max_speed)[0]
    c = planner.plan(one.with_risk(obstacle_weights="crossing_time"))
    d = planner.plan(one.with_risk(weight=0.3 * w))
    assert c.travel_time == pytest.approx(d.travel_time, rel=1e-6)


def test_track_normals_are_the_normals_of_the_one_uncertain_component():
    obstacles = (Obstacle((5.0, 5.0), (0.0, -0.25), (0.0, 0.1)),   # y uncertain: a vertical track
                 Obstacle((5.0, 5.0), (0.25, 0.0), (0.1, 0.0)),    # x uncertain: a horizontal track
                 Obstacle((5.0, 5.0), (0.25, 0.0), (0.1, 0.1)),    # both: no track, weight 1
                 Obstacle((5.0, 5.0), (0.25, 0.0), (0.0, 0.0)))    # certain: no penalty anyway
    np.testing.assert_array_equal(track_normals(obstacles), [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    assert track_normals(()).shape == (0, 2)


def test_track_relevance_has_its_closed_form_and_changes_the_plan(planner):
    """The member's relevance weight under risk.track_relevance is exp(-(d / (W r))^4) at a distance d
    from the track (1 with the normal 0), W = risk.track_width (2 by default); whether it is on is
    structure (without it the problem has no weight), the tracks and W are data; on multi_n3 it
    changes the plan, and so does another W; with both velocity components uncertain (no track) it
    changes nothing."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml").with_risk(weight=0.3)
    track = scene.with_risk(track_relevance=True)
    a, b = planner.plan(scene), planner.plan(track)
    n_problems = len(planner._problems)
    moved = track.with_(obstacles=tuple(o.propagated(1.0) for o in track.obstacles))
    assert planner.plan(moved.with_risk(weight=0.5)).solved and len(planner._problems) == n_problems
    assert planner.problem(scene) is not planner.problem(track)
    assert planner.problem(scene).ocp.finalize().families[0].w is None
    assert a.solved and b.solved
    assert a.settings["risk"]["track_relevance"] is False and b.settings["risk"]["track_relevance"] is True
    assert np.max(np.abs(b.y - a.y)) > 0.1
    assert track.risk.track_width == 2.0
    narrow = track.with_risk(track_width=1.25)
    c = planner.plan(narrow)
    assert c.solved and planner.problem(narrow) is planner.problem(track) and len(planner._problems) == n_problems
    assert c.settings["risk"]["track_width"] == 1.25 and np.max(np.abs(c.y - b.y)) > 0.01
    # the weight at the agent (3, 2), t = 4 s, of an obstacle from (5, 5) at (0, -0.25) with r = 1.5:
    # its centre (5, 4) is 2 m away in x and in y, so d = 2 for either normal, and W r = 3 or 1.875
    fam = planner.problem(track).ocp.finalize().families[0]
    for width in (2.0, 1.25):
        for normal, expected in (((1.0, 0.0), math.exp(-((2.0 / (width * 1.5)) ** 2) ** 2)),
                                 ((0.0, 1.0), math.exp(-((2.0 / (width * 1.5)) ** 2) ** 2)),
                                 ((0.0, 0.0), 1.0)):
            w = fam.w([3.0, 2.0], [], 4.0, [0.0, 0.0, 30.0, 0.0, 1.0], [5.0, 5.0, 1.5, *normal, width],
                      [0.0, -0.25])
            assert float(w) == pytest.approx(expected, rel=1e-12)
    both = scene.with_(obstacles=tuple(o.__class__(o.position, o.velocity, (0.1, 0.1), id=o.id)
                                       for o in scene.obstacles))
    c, d = planner.plan(both), planner.plan(both.with_risk(track_relevance=True))
    np.testing.assert_array_equal(c.positions, d.positions)


def test_the_spread_relevance_has_its_closed_form_and_changes_the_plan(planner):
    """With risk.relevance_spread k > 0 the member's relevance scale is s = sqrt(1 + (k sigma t)^2),
    sigma the obstacle's speed deviation; k is data (another k needs no rebuild), whether it is on
    is structure (without it the problem has no scale); on multi_n3 with the track relevance it
    changes the plan."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml").with_risk(weight=1.0, track_relevance=True)
    spread = scene.with_risk(relevance_spread=0.25)
    a, b = planner.plan(scene), planner.plan(spread)
    n_problems = len(planner._problems)
    assert planner.plan(scene.with_risk(relevance_spread=0.5)).solved and len(planner._problems) == n_problems
    assert planner.problem(scene) is not planner.problem(spread)
    assert planner.problem(scene).ocp.finalize().families[0].s is None
    assert a.solved and b.solved
    assert a.settings["risk"]["relevance_spread"] == 0.0 and b.settings["risk"]["relevance_spread"] == 0.25
    assert np.max(np.abs(b.y - a.y)) > 0.1
    np.testing.assert_allclose(spread_rates(scene.obstacles), [math.sqrt(0.1)] * 3)
    problem = planner.problem(spread)
    data, members = problem.data(spread)
    np.testing.assert_allclose(members["obstacle"].data["spread_rate"], 0.25 * math.sqrt(0.1) * np.ones((3, 1)))
    fam = problem.ocp.finalize().families[0]
    # at t = 4 s, for the spread rate 0.5: s = sqrt(1 + 2^2)
    md = [5.0, 5.0, 1.5, 0.0, 1.0, 2.0, 0.5]  # position, radius, track normal and width, spread rate
    assert float(fam.s([3.0, 2.0], [], 4.0, [0.0, 0.0, 30.0, 0.0, 1.0], md, [0.0, -0.25])) \
        == pytest.approx(math.sqrt(5.0), rel=1e-12)
    assert float(fam.s([3.0, 2.0], [], 4.0, [0.0, 0.0, 30.0, 0.0, 1.0], md[:-1] + [0.0], [0.0, -0.25])) == 1.0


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


def _colliding_mass(along: np.ndarray, across: np.ndarray, t: np.ndarray, r: float, sigma: float,
                    cells: int = 2001, refine: int = 400, spread: float = 8.0) -> float:
    """Gaussian N(0, sigma^2) mass of the deviations u for which an agent at (``along``, ``across``)
    relative to the nominal disc at times ``t`` comes within ``r`` of the disc moved by u t along the
    first axis: u on a grid over +-``spread`` sigma, refined ``refine`` times in the cells where a
    collision starts or ends."""

    def hits(u: np.ndarray) -> np.ndarray:
        d2 = (along[None, :] - u[:, None] * t[None, :]) ** 2 + across[None, :] ** 2
        return np.any(d2 < r * r, axis=1)

    def cdf(u: np.ndarray) -> np.ndarray:
        return np.array([0.5 * (1.0 + math.erf(v / (sigma * math.sqrt(2.0)))) for v in u])

    edges = np.linspace(-spread, spread, cells + 1) * sigma
    hit = hits(0.5 * (edges[1:] + edges[:-1]))
    mass = np.diff(cdf(edges))
    change = np.flatnonzero(hit[1:] != hit[:-1])
    border = np.union1d(change, change + 1)
    p = float(np.sum(mass[hit])) - float(np.sum(mass[border][hit[border]]))
    for i in border:
        sub = np.linspace(edges[i], edges[i + 1], refine + 1)
        p += float(np.sum(np.diff(cdf(sub))[hits(0.5 * (sub[1:] + sub[:-1]))]))
    return p


def _grid_collision_probability(scene: Scene, plan, times: int = 40001, spread: float = 8.0) -> float:
    """P_c of ``plan`` by brute force, independent of the planner's risk code: for each obstacle the
    mass of the deviations of its uncertain velocity component that bring the disc within the safe
    distance of the linearly interpolated agent at some time of a fine grid; obstacles are
    independent."""
    t = np.linspace(0.0, plan.travel_time, times)
    agent = np.column_stack([np.interp(t, plan.t, plan.x), np.interp(t, plan.t, plan.y)])
    free = 1.0
    for ob in scene.obstacles:
        r = scene.safe_distance_of(ob)
        variance = np.asarray(ob.velocity_variance, float)
        assert np.count_nonzero(variance) == 1, "one uncertain velocity component per obstacle"
        sigma = math.sqrt(float(np.max(variance)))
        e = np.eye(2)[int(np.argmax(variance))]
        offset = agent - (np.asarray(ob.position, float) + t[:, None] * np.asarray(ob.velocity, float))
        along, across = offset @ e, offset @ np.array([-e[1], e[0]])
        # only the times at which a deviation within the spread can bring the disc close enough
        near = (np.abs(across) < r) & (np.abs(along) < r + spread * sigma * t)
        free *= 1.0 - _colliding_mass(along[near], across[near], t[near], r, sigma, spread=spread)
    return 1.0 - free


def test_plan_risk_is_reproducible_and_matches_a_brute_force_count(planner):
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    plan = planner.plan(scene)
    assert plan.collision_probability_method == "exact"
    assert plan_risk(scene, plan) == plan.collision_probability
    # an independent computation of the same probability (the two differ by about 4e-6)
    brute = _grid_collision_probability(scene, plan)
    assert 0.05 < brute < 0.95
    assert plan.collision_probability == pytest.approx(brute, abs=1e-4)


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


# ----------------------------------------------------------------------------- warm starts and workers
def _with_goal(scene: Scene, goal: tuple[float, float]) -> Scene:
    """``scene`` with another goal (same problem structure)."""
    return scene.with_(agent=Agent(**{**scene.agent.__dict__, "goal": goal}))


def test_failed_warm_start_falls_back_to_a_cold_plan():
    """A warm start that fails is followed by the cold multi-start, unless cold_fallback is False."""
    limit = 8  # SQP iterations of a warm start: far too few from a plan to another goal
    planner = ScenePlanner(PlannerSettings(monte_carlo=False, sqp=SqpOptions(max_iter=limit)))
    scene = load_scene(scenario_dir() / "multi_n2.yaml")
    cold = planner.plan(scene)
    assert cold.solved and cold.starts > 1
    elsewhere = planner.plan(_with_goal(scene, (30.0, 12.0)))
    assert elsewhere.solved
    # without the fallback, the failed warm result is the plan
    alone = planner.plan(scene, warm_start=elsewhere, cold_fallback=False)
    assert alone.status is Status.ITERATION_LIMIT
    assert alone.starts == 1 and alone.iterations == limit
    # with it, the cold plan follows the failed warm start
    fallback = planner.plan(scene, warm_start=elsewhere)
    assert fallback.solved
    assert fallback.starts == 1 + cold.starts
    assert fallback.iterations == limit + cold.iterations
    assert fallback.travel_time == pytest.approx(cold.travel_time, rel=1e-9)
    assert np.allclose(fallback.positions, cold.positions, atol=1e-9)


@pytest.mark.parametrize("method", ["sqp", "ipopt"])
def test_warm_start_of_another_interval_count_is_a_cold_plan(method):
    """A plan on 20 intervals cannot start a 40-interval problem: the planner plans cold, with or
    without the cold fallback."""
    scene = load_scene(scenario_dir() / "multi_n2.yaml")
    coarse = ScenePlanner(PlannerSettings(monte_carlo=False, method=method, intervals=20)).plan(scene)
    assert coarse.solved and coarse.t.size == 21
    planner = ScenePlanner(PlannerSettings(monte_carlo=False, method=method, intervals=40))
    cold = planner.plan(scene)
    for shift, cold_fallback in ((0.0, True), (0.0, False), (0.5, False)):
        plan = planner.plan(scene, warm_start=coarse, shift=shift, cold_fallback=cold_fallback)
        assert plan.solved and plan.t.size == 41
        assert plan.starts == cold.starts  # no warm solve was tried
        assert plan.travel_time == pytest.approx(cold.travel_time, rel=1e-9)


@pytest.mark.parametrize("method", ["sqp", "ipopt"])
@pytest.mark.parametrize("counts", [(2, 3), (3, 2)])
def test_warm_start_of_another_obstacle_count_is_handled(method, counts):
    """A plan with another number of obstacles (another problem for Ipopt, other multipliers for
    both solvers) starts the warm solve with its path alone; it reaches the cold plan's optimum."""
    full = load_scene(scenario_dir() / "multi_n3.yaml")
    before, now = (full.with_(obstacles=full.obstacles[:n]) for n in counts)
    planner = ScenePlanner(PlannerSettings(monte_carlo=False, method=method))
    previous = planner.plan(before)
    cold = planner.plan(now)
    assert previous.solved and cold.solved
    warm = planner.plan(now, warm_start=previous, cold_fallback=False)
    assert warm.solved, warm.result.return_status
    assert warm.starts == 1
    assert warm.travel_time == pytest.approx(cold.travel_time, rel=1e-6)
    assert warm.min_clearance > -0.01 * now.safe_distance
    assert warm.result.max_violation <= 1e-3 * now.safe_distance
    # the same as a solve from the previous path (the multipliers of the other problem are not used)
    prob = planner.problem(now)
    same_guess = prob.solver.solve(guess=Guess(T=previous.result.T, x=previous.result.x, u=previous.result.u),
                                   time_bounds=time_bounds(now), **prob.solve_kwargs(now))
    assert warm.travel_time == pytest.approx(same_guess.T, rel=1e-12)


@pytest.mark.slow
@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="needs the fork start method")
@pytest.mark.parametrize("method", ["sqp", "ipopt"])
def test_forked_workers_give_the_one_worker_plan(method, monkeypatch):
    """The starts of a cold plan solved in two forked processes give the plan of one process."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    one = ScenePlanner(PlannerSettings(monte_carlo=False, method=method, workers=1)).plan(scene)
    contexts = []
    get_context = multiprocessing.get_context

    def recording(method_name=None):
        contexts.append(method_name)
        return get_context(method_name)

    monkeypatch.setattr(multiprocessing, "get_context", recording)
    two = ScenePlanner(PlannerSettings(monte_carlo=False, method=method, workers=2)).plan(scene)
    assert contexts == ["fork"]  # the starts ran in forked workers
    assert one.solved and two.solved
    assert one.starts == two.starts > 1
    assert two.iterations == one.iterations
    assert two.travel_time == pytest.approx(one.travel_time, rel=1e-12)
    assert np.allclose(two.positions, one.positions, atol=1e-12)
    assert two.result.cost == pytest.approx(one.result.cost, rel=1e-12)
