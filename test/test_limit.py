"""The risk limit: against its bounds, its candidates and, for the strip crossings, every polyline."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from rcs_planner.planning import limit as limit_module
from rcs_planner.planning.crossings import crossing_corners, crossing_path
from rcs_planner.planning.exact_risk import PathPricer, exact_collision_probability
from rcs_planner.planning.limit import reduction_share, risk_limit, risk_lower_bound
from rcs_planner.planning.scene import Agent, Obstacle, Scene, load_scene, scenario_dir


def _assert_keeps_budget_at_full_speed(limit, budget: float, scene: Scene) -> None:
    """The limit's path ends within ``budget`` and no step of it is faster than the agent's speed."""
    assert limit.t[-1] <= budget * (1 + 1e-9)
    assert np.all(np.hypot(*np.diff(limit.xy, axis=0).T) <= np.diff(limit.t) * scene.agent.max_speed * (1 + 1e-9))


@pytest.mark.parametrize("name", ["multi_n2", "multi_n3"])
def test_the_limit_is_between_the_lower_bound_and_the_straight_line(name: str):
    scene = load_scene(scenario_dir() / f"{name}.yaml")
    budget = 1.1 * 30.0
    limit = risk_limit(scene, budget, offsets=11, fractions=5)
    radii = [scene.safe_distance_of(o) for o in scene.obstacles]
    # the path found keeps the budget at full speed and its P_c is what it reports
    _assert_keeps_budget_at_full_speed(limit, budget, scene)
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
    fine = risk_limit(scene, budget, offsets=11, fractions=5, crossings=None, trials=0)
    # an edited copy of the fine path: worse than it, and not where a coarse scan starts
    seed_xy = fine.xy + np.column_stack([np.zeros(fine.t.size), 0.3 * np.sin(np.linspace(0, np.pi, fine.t.size))])
    seed_t = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(seed_xy, axis=0).T))]) / scene.agent.max_speed
    radii = [scene.safe_distance_of(o) for o in scene.obstacles]
    seed_p = exact_collision_probability(seed_t, seed_xy, scene.obstacles, radii)
    seeded = risk_limit(scene, max(budget, seed_t[-1]), offsets=3, fractions=2, seeds=[(seed_t, seed_xy)],
                        crossings=None, trials=0)
    assert seeded.collision_probability <= seed_p
    # too slow for the budget: not a candidate as it is, and the path returned keeps the budget
    tight = risk_limit(scene, 30.5, offsets=3, fractions=2, seeds=[(seed_t, seed_xy)], crossings=None, trials=0)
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


def test_a_memo_prices_each_path_once_and_changes_nothing(limit_prices):
    """With a memo shared by two searches of one scene, the second prices only paths the first did not
    (none when it repeats it), and both answers are the ones without a memo."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    quick = {"offsets": 5, "fractions": 3, "waypoints": (5,), "refine": 3, "trials": 200}
    plain = risk_limit(scene, 33.0, **quick)
    calls = limit_prices
    calls.clear()  # count from here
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


def test_a_check_is_called_before_each_pricing_and_can_end_the_search(limit_prices):
    """``check`` is called once before each path the search prices (not for a price the memo has);
    one that returns changes nothing, and an exception it raises ends the search."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    quick = {"offsets": 5, "fractions": 3, "waypoints": (5,), "refine": 3, "trials": 200}
    plain = risk_limit(scene, 33.0, **quick)
    calls, checks = limit_prices, []
    calls.clear()  # count from here
    memo: dict = {}
    checked = risk_limit(scene, 33.0, memo=memo, check=lambda: checks.append(1), **quick)
    assert len(checks) == len(calls) == len(memo) > 0
    assert checked.collision_probability == plain.collision_probability
    np.testing.assert_array_equal(checked.xy, plain.xy)
    risk_limit(scene, 33.0, memo=memo, check=lambda: checks.append(1), **quick)
    assert len(checks) == len(calls)  # all from the memo: nothing priced, nothing checked

    class Late(Exception):
        pass

    def deadline() -> None:
        if len(calls) >= 3:
            raise Late

    calls.clear()
    with pytest.raises(Late):
        risk_limit(scene, 33.0, check=deadline, **quick)
    assert len(calls) == 3


def test_the_floor_skips_pricings_but_not_a_step_of_the_search(monkeypatch, limit_prices):
    """A path whose floor is above the P_c it must beat is not priced: the search then prices fewer
    paths than with a floor that skips none, and takes the same steps to the same answer."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    quick = {"offsets": 9, "fractions": 3, "waypoints": (5,), "refine": 5, "trials": 200}
    found = risk_limit(scene, 33.0, **quick)
    priced = len(limit_prices)
    monkeypatch.setattr(PathPricer, "floor", lambda self, t, xy: 0.0)
    limit_prices.clear()
    every = risk_limit(scene, 33.0, **quick)
    assert 0 < priced < len(limit_prices)
    assert found.collision_probability == every.collision_probability
    np.testing.assert_array_equal(found.xy, every.xy)
    np.testing.assert_array_equal(found.t, every.t)


def _plain_bisection(fits, *_args) -> float:
    """The scale bisection that :func:`rcs_planner.planning.limit._bisected_scale` reproduces: every scale
    tested with ``fits``."""
    return limit_module._bisect(fits)


def _length_test(base: np.ndarray, normal: np.ndarray, shape: np.ndarray, room: float, calls: list[int]):
    """Whether the polyline through ``base`` moved by a scale of ``shape`` along ``normal`` is no longer
    than ``room``, computed as the limit search does; each call counted in ``calls[0]``."""
    offsets = np.zeros(base.shape[0])

    def fits(scale: float) -> bool:
        calls[0] += 1
        offsets[1:-1] = scale * shape
        pts = base + offsets[:, None] * normal
        step = pts[1:] - pts[:-1]
        return float(np.add.reduce(np.hypot(step[:, 0], step[:, 1]))) <= room

    return fits


def test_the_scale_to_the_budget_is_the_plain_bisections_to_the_last_bit():
    """On polylines of 1 to 120 corners anywhere in the plane, moved sideways by random profiles, with
    rooms from below the straight line's length (nothing fits) to three times it: the same scale as the
    plain bisection, from fewer than half the length tests."""
    rng = np.random.default_rng(7)
    tests, plain_tests = [0], [0]
    for case in range(400):
        corners = int(rng.integers(1, 121))
        start = rng.uniform(-1e3, 1e3, 2) * (case % 2)
        axis = rng.normal(size=2) * rng.uniform(1.0, 100.0)
        length = float(np.hypot(*axis))
        normal = np.array([-axis[1], axis[0]]) / length
        fractions = np.sort(rng.uniform(0.0, 1.0, corners))
        shape = rng.normal(size=corners) * (rng.random(corners) < 0.7)
        if not np.any(shape):
            continue
        shape /= np.max(np.abs(shape))
        base = np.vstack([start, start + fractions[:, None] * axis, start + axis])
        room = length * rng.choice([0.999, 1.0 + 1e-9, 1.001, 1.1, 3.0])
        along = np.diff(np.concatenate(([0.0], fractions, [1.0]))) * length
        rise = np.diff(np.concatenate(([0.0], shape, [0.0])))
        found = limit_module._bisected_scale(_length_test(base, normal, shape, room, tests), along, rise, room,
                                             limit_module._length_rounding(base, room))
        assert found == _plain_bisection(_length_test(base, normal, shape, room, plain_tests)), case
    assert tests[0] < plain_tests[0] / 2


def test_the_limit_search_takes_the_same_steps_as_with_the_plain_bisection(monkeypatch):
    """The scale bisection's shortcut changes nothing of the search: the same path, to the last bit."""
    scene = load_scene(scenario_dir() / "multi_n3.yaml")
    quick = {"offsets": 9, "fractions": 3, "waypoints": (5, 9), "refine": 5, "trials": 300}
    found = risk_limit(scene, 33.0, **quick)
    monkeypatch.setattr(limit_module, "_bisected_scale", _plain_bisection)
    plain = risk_limit(scene, 33.0, **quick)
    assert found.collision_probability == plain.collision_probability
    np.testing.assert_array_equal(found.xy, plain.xy)
    np.testing.assert_array_equal(found.t, plain.t)


def crossing_scene() -> Scene:
    """Obstacles crossing the axis from (0, 0) to (20, 0) on tracks across it, as in the reference
    layouts: the strip-crossing search applies."""
    obstacles = [Obstacle((7.0, 4.0), (0.0, -0.4), (0.0, 0.05), id="a"),
                 Obstacle((13.0, -4.0), (0.0, 0.3), (0.0, 0.08), id="b")]
    return Scene(agent=Agent(start=(0.0, 0.0), goal=(20.0, 0.0), max_speed=1.0), obstacles=obstacles, safe_distance=1.0)


def test_the_strip_crossing_search_finds_the_best_polyline_on_its_grid():
    """On a coarse grid the dynamic programme's path is as safe as the best of all polylines through
    the same corners, each priced exactly (with the rounding of the slack, a little time over)."""
    scene = crossing_scene()
    budget, step = 23.0, 1.0
    along, lateral = crossing_corners(scene, budget, lateral_step=step, slack_steps=60)
    t, xy = crossing_path(scene, budget, lateral_step=step, slack_steps=60)
    radii = [1.0, 1.0]
    found = exact_collision_probability(t, xy, scene.obstacles, radii)
    assert along[0] == 0.0 and along[-1] == 20.0 and lateral[0] == lateral[-1] == 0.0
    assert t[-1] <= budget * 1.01
    # every polyline with corners at the bands' ends on the same lateral grid, within the budget
    ends = [6.0, 8.0, 12.0, 14.0]
    reach = 0.5 * math.sqrt(budget**2 - 20.0**2)
    grid = step * np.arange(-math.floor(reach / step), math.floor(reach / step) + 1)
    best = math.inf
    for ys in itertools.product(grid, repeat=len(ends)):
        pts = np.column_stack([[0.0, *ends, 20.0], [0.0, *ys, 0.0]])
        seg = np.hypot(*np.diff(pts, axis=0).T)
        if seg.sum() > budget:
            continue
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        s = np.linspace(0.0, cum[-1], 161)
        path = np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
        best = min(best, exact_collision_probability(s, path, scene.obstacles, radii))
    straight = exact_collision_probability([0.0, 20.0], [(0.0, 0.0), (20.0, 0.0)], scene.obstacles, radii)
    assert best < 0.5 * straight  # the case is not trivial
    assert found <= 1.01 * best


def test_the_strip_crossing_search_applies_only_to_tracks_across_the_axis():
    scene = crossing_scene()
    diagonal = scene.with_(obstacles=(*scene.obstacles[:1], Obstacle((13.0, -4.0), (0.1, 0.3), (0.0, 0.08), id="b")))
    assert crossing_corners(diagonal, 23.0) is None
    along_axis = scene.with_(obstacles=(Obstacle((13.0, -4.0), (0.0, 0.3), (0.08, 0.0), id="b"),))
    assert crossing_corners(along_axis, 23.0) is None
    assert crossing_corners(scene, 20.0) is None  # no slack: nothing to search
    assert crossing_corners(scene, 23.0) is not None


def test_the_limit_searches_are_extra_candidates_and_deterministic():
    """The strip crossings and the stochastic polish only add candidates: the limit with them is never
    worse than without, and the same on every run. On the five-obstacle reference layout at +20% the
    crossings find a safer path than a quick swing search; on three obstacles the polish does."""
    quick = {"offsets": 5, "fractions": 3, "waypoints": (5,), "refine": 5}
    five = load_scene(scenario_dir() / "multi_n5.yaml")
    plain = risk_limit(five, 36.0, crossings=None, trials=0, **quick)
    crossed = risk_limit(five, 36.0, trials=0, **quick)
    assert crossed.collision_probability < 0.9 * plain.collision_probability
    three = load_scene(scenario_dir() / "multi_n3.yaml")
    crossed = risk_limit(three, 36.0, trials=0, **quick)
    full = risk_limit(three, 36.0, trials=300, **quick)
    again = risk_limit(three, 36.0, trials=300, **quick)
    assert full.collision_probability < crossed.collision_probability
    assert full.collision_probability == again.collision_probability
    np.testing.assert_array_equal(full.xy, again.xy)
    _assert_keeps_budget_at_full_speed(full, 36.0, three)


def test_the_fine_polish_stage_finds_safer_paths_than_the_coarse_one_alone(monkeypatch):
    """The stochastic polish ends on a fine profile (119 free waypoints), which can cross each strip
    level and move sideways between the strips. With the same trials, on the five-obstacle reference
    layout at +20%, the staged polish finds a safer path than the coarse stage alone, and its knots
    keep the budget at full speed."""
    quick = {"offsets": 5, "fractions": 3, "waypoints": (5,), "refine": 5, "trials": 900}
    five = load_scene(scenario_dir() / "multi_n5.yaml")
    staged = risk_limit(five, 36.0, **quick)
    monkeypatch.setattr(limit_module, "POLISH_STAGES", limit_module.POLISH_STAGES[:1])
    coarse = risk_limit(five, 36.0, **quick)
    assert staged.collision_probability < 0.99 * coarse.collision_probability
    assert staged.collision_probability == pytest.approx(
        exact_collision_probability(staged.t, staged.xy, five.obstacles, [1.0] * len(five.obstacles)), rel=1e-12)
    _assert_keeps_budget_at_full_speed(staged, 36.0, five)


def test_the_share_of_the_limits_reduction():
    """1 at the limit, 0 at the nominal P_c, linear between, beyond 1 past the limit; NaN when the limit
    reduces nothing."""
    assert reduction_share(0.4, 0.1, 0.1) == pytest.approx(1.0)
    assert reduction_share(0.4, 0.4, 0.1) == 0.0
    assert reduction_share(0.4, 0.25, 0.1) == pytest.approx(0.5)
    assert reduction_share(0.4, 0.05, 0.1) > 1.0
    assert math.isnan(reduction_share(0.2, 0.1, 0.2))
    assert math.isnan(reduction_share(0.2, 0.1, 0.3))

