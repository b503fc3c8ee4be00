"""Budget searches: the time budget as a bound of the problem, the per-obstacle weight factors, and
how a warm re-solve of the node keeps them."""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np
import pytest

from rcs_planner.planning import budget, budget_chains, budget_variants
from rcs_planner.planning.budget import BudgetResult, plan_within_budget
from rcs_planner.planning.exact_risk import exact_collision_probability
from rcs_planner.planning.guesses import path_guess
from rcs_planner.planning.limit import risk_limit, risk_lower_bound
from rcs_planner.planning.planner import PlannerSettings, ScenePlanner, time_bounds
from rcs_planner.planning.scene import TRACK_WIDTH, Agent, Obstacle, Scene, SceneError, load_scene, scenario_dir
from rcs_planner.ros.scheduler import Ticket
from rcs_planner.ros.worker import PlanJob, PlanningWorker, budget_risk
from rcs_planner.tools.experiments.budget_study import tuning_layouts


@pytest.fixture(scope="module")
def planner() -> ScenePlanner:
    return ScenePlanner(PlannerSettings(max_starts=6))


@pytest.fixture(scope="module")
def scene():
    return load_scene(scenario_dir() / "multi_n2.yaml")


def test_weight_factors_scale_each_obstacles_weight(planner, scene):
    """Factors (2, 2) at alpha 0.3 are alpha 0.6; factors are data, and the plan's settings keep them."""
    a = planner.plan(scene.with_risk(weight=0.3, obstacle_weight_factors=(2.0, 2.0)))
    n_problems = len(planner._problems)
    b = planner.plan(scene.with_risk(weight=0.6))
    assert len(planner._problems) == n_problems
    assert a.travel_time == pytest.approx(b.travel_time, rel=1e-6)
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-4)
    assert a.settings["risk"]["obstacle_weight_factors"] == (2.0, 2.0)
    # one factor moves the trade-off between the two obstacles
    c = planner.plan(scene.with_risk(weight=0.3, obstacle_weight_factors=(10.0, 1.0)))
    assert np.max(np.abs(c.y - planner.plan(scene.with_risk(weight=0.3)).y)) > 0.1


def test_travel_time_bound_is_a_constraint_of_the_problem(planner, scene):
    nominal = planner.plan(scene.with_risk(weight=0.0))
    bound = 1.05 * nominal.travel_time
    free = planner.plan(scene.with_risk(weight=100.0))
    n_problems = len(planner._problems)
    bounded = planner.plan(scene.with_risk(weight=100.0, travel_time_bound=bound))
    assert len(planner._problems) == n_problems
    assert free.travel_time > bound  # so the bound is active, and binding
    assert bounded.solved and bounded.travel_time == pytest.approx(bound, rel=1e-6)
    assert bounded.travel_time <= bound * (1 + 1e-9)
    assert bounded.settings["risk"]["travel_time_bound"] == bound
    lo, hi = time_bounds(scene)
    assert time_bounds(scene.with_risk(travel_time_bound=bound)) == (lo, bound)
    assert time_bounds(scene.with_risk(travel_time_bound=1.0)) == (lo, lo)  # shorter than the line


@pytest.mark.parametrize("changes, key", [({"obstacle_weight_factors": (1.0,)}, "risk.obstacle_weight_factors"),
                                          ({"obstacle_weight_factors": (1.0, -2.0)},
                                           "risk.obstacle_weight_factors[1]"),
                                          ({"obstacle_weight_factors": (1.0, float("nan"))},
                                           "risk.obstacle_weight_factors[1]"),
                                          ({"travel_time_bound": 0.0}, "risk.travel_time_bound"),
                                          ({"travel_time_bound": float("inf")}, "risk.travel_time_bound")])
def test_bad_factors_and_bounds_name_the_key(scene, changes, key):
    with pytest.raises(SceneError, match=key.replace("[", r"\[").replace("]", r"\]")):
        scene.with_risk(**changes)


@pytest.mark.slow  # a whole budget search
def test_time_budget_plan_is_the_rcs_optimum_of_its_settings(planner, scene):
    """The chosen plan meets the budget, prices as the exact P_c of its path, never beats the lower
    bound of any path, and is what the RCS problem of the settings it reports solves to."""
    found = plan_within_budget(planner, scene, time_budget=1.1)
    plan, budget_s = found.plan, 1.1 * found.nominal_travel_time
    assert found.status == "solved" and 1 <= found.solves <= budget.MAX_SOLVES
    assert plan.travel_time <= budget_s
    assert found.travel_time_bound == pytest.approx(budget_s, rel=1e-5)
    radii = [scene.safe_distance_of(o) for o in scene.obstacles]
    assert plan.collision_probability == pytest.approx(
        exact_collision_probability(plan.t, plan.positions, list(scene.obstacles), radii), abs=1e-12)
    assert plan.collision_probability >= risk_lower_bound(scene, budget_s)
    # no plan the search tried within the budget is safer
    assert all(p >= plan.collision_probability for _w, t, p in found.tried if t <= budget_s)
    settings = found.risk_settings(scene)
    assert settings["weight"] == found.weight_used and settings["travel_time_bound"] == found.travel_time_bound
    assert settings["track_relevance"] == found.track_relevance == plan.settings["risk"]["track_relevance"]
    assert settings["relevance_spread"] == found.relevance_spread == plan.settings["risk"]["relevance_spread"]
    assert settings["track_width"] == found.track_width == plan.settings["risk"]["track_width"]
    again = planner.plan(scene.with_risk(**settings), warm_start=plan)
    assert again.solved and again.iterations <= 3
    assert again.travel_time == pytest.approx(plan.travel_time, rel=1e-5)
    np.testing.assert_allclose(again.positions, plan.positions, atol=1e-3)


def test_factors_follow_obstacle_ids(planner):
    obstacles = (Obstacle((10.0, 5.0), (0.0, -0.3), (0.0, 0.1), id="a"),
                 Obstacle((20.0, -5.0), (0.0, 0.3), (0.0, 0.1), id="b"))
    scene = load_scene(scenario_dir() / "multi_n2.yaml").with_(obstacles=obstacles)
    found = BudgetResult(plan=None, status="solved", weight_used=10.0, nominal_travel_time=30.0,
                         budget={"kind": "time", "value": 1.1}, solves=1, obstacle_weights="uniform",
                         obstacle_weight_factors=(2.0, 0.5), obstacle_ids=("a", "b"), travel_time_bound=33.0)
    later = scene.with_(obstacles=(obstacles[1], Obstacle((15.0, 5.0), (0.0, -0.3), (0.0, 0.1), id="c"),
                                   obstacles[0]))
    assert found.risk_settings(later)["obstacle_weight_factors"] == (0.5, 1.0, 2.0)
    # without unique ids the order is all there is: kept for the same count, dropped for another
    unnamed = tuple(dataclasses.replace(o, id="") for o in obstacles)
    assert found.risk_settings(scene.with_(obstacles=unnamed))["obstacle_weight_factors"] == (2.0, 0.5)
    assert found.risk_settings(scene.with_(obstacles=unnamed[:1]))["obstacle_weight_factors"] is None
    # a warm re-solve keeps the arrival time: the bound of the plan it continues less its age
    warm = planner.plan(scene.with_risk(weight=1.0, travel_time_bound=32.0))
    assert warm.solved and warm.travel_time_bound == 32.0
    job = PlanJob(ticket=Ticket("warm", "obstacles", 1, 0.0), scene=later, warm=warm, shift=2.5)
    settings = budget_risk(found, job)
    assert settings["travel_time_bound"] == pytest.approx(29.5)
    assert later.with_risk(**settings).risk.obstacle_weight_factors == (0.5, 1.0, 2.0)


def test_nothing_to_reduce_is_the_nominal_plan(planner, scene):
    """With no uncertain obstacle the nominal plan is the answer, after one solve."""
    empty = scene.with_(obstacles=())
    found = plan_within_budget(planner, empty, time_budget=1.2)
    assert found.status == "solved" and found.solves == 1 and found.weight_used == 0.0
    assert found.plan.collision_probability == 0.0 and found.travel_time_bound is None


def test_a_chain_with_time_unspent_at_the_top_rung_climbs_on(planner, monkeypatch):
    """With the track relevance alone, alpha = 1000 leaves part of the budget unspent on a crossing
    of one obstacle: the chains climb on by factors of 10, the chosen plan spends the budget (or has
    reached the largest weight) and is safer than every plan of the ladder. (The solves with time
    weights fitted to a path, which give the chosen plan here, are left out: this is the ladder's test.)"""
    monkeypatch.setattr(budget_variants, "RELEVANCES", ((True, 0.0, TRACK_WIDTH),))
    monkeypatch.setattr(budget._Search, "fitted", lambda self, guide, bounded: [])
    obstacle = Obstacle((8.0, 13.0), (0.25, 0.0), (0.1, 0.0), id="a")  # a horizontal track, y = 13
    scene = Scene(agent=Agent(start=(0.0, 0.0), goal=(21.0, 21.0)), obstacles=(obstacle,)).with_risk(
        track_relevance=True)
    found = plan_within_budget(planner, scene, time_budget=1.2)
    bound = 1.2 * found.nominal_travel_time
    assert found.status == "solved" and found.track_relevance
    assert found.weight_used > budget.BOUNDED_LADDER[-1]
    above = sorted({w for w, _t, _p in found.tried if w > budget.BOUNDED_LADDER[-1]})
    assert above == [10.0 ** k for k in range(4, 4 + len(above))] and above[-1] <= budget.MAX_WEIGHT
    assert (found.plan.travel_time >= bound * (1.0 - budget.UNSPENT) * (1.0 - 1e-6)
            or found.weight_used == budget.MAX_WEIGHT)
    assert found.plan.collision_probability < min(p for w, _t, p in found.tried if w <= budget.BOUNDED_LADDER[-1])


def test_the_guide_follows_the_quick_limit_path(planner, scene):
    """The guided chains start from the safest open-loop path of a quick limit search, one per penalty
    variant; without an exact P_c (two uncertain components) or for a line agent there is no guide."""
    search = budget._Search(planner, scene, max_solves=10)
    budget_s = 1.1 * 30.0
    guide = search.guide(budget_s)
    safest = risk_limit(scene, budget_s, **budget.GUIDE_SEARCH)
    expected = path_guess(scene, planner.settings.intervals, safest.xy)
    assert guide.T == pytest.approx(expected.T) and guide.T <= budget_s * (1 + 1e-9)
    np.testing.assert_allclose(guide.x, expected.x)
    np.testing.assert_allclose(guide.x[[0, -1], :2], [scene.agent.start, scene.agent.goal], atol=1e-9)
    assert safest.collision_probability < safest.straight  # the guide leaves the line
    chains = search.chains(None, guide)
    guided = [chain for chain in chains if chain.guided]
    assert [chain.variant for chain in guided] == budget_variants.variants(scene)
    assert all(chain.guess is guide and chain.plan is None for chain in guided)
    assert not any(chain.guided for chain in search.chains(None))
    both = scene.with_(obstacles=(Obstacle((10.0, 5.0), (0.0, -0.3), (0.1, 0.1), id="a"),))
    assert budget._Search(planner, both, 10).guide(budget_s) is None
    line = load_scene(scenario_dir() / "car_vs_train.yaml")
    assert line.agent.model == "line" and budget._Search(planner, line, 10).guide(budget_s) is None


@dataclasses.dataclass
class FakePlan:
    """What a climb reads of a plan; ``k`` is the chain it belongs to."""

    k: int
    collision_probability: float
    settings: dict
    solved: bool = True
    travel_time: float = 30.0
    t: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))

    @property
    def positions(self) -> np.ndarray:
        return np.full((2, 2), float(self.k))  # every chain on a path of its own: none merges


def test_halving_climbs_on_with_the_better_half_of_the_unguided_chains():
    """From rung ``halve_from`` on, each rung is climbed only by the better half of the unguided chains
    still climbing: plans that miss the budget rank last, then by exact P_c; guided chains all climb."""
    risk = {k: None for k in budget_variants.VARIANT_KEYS}

    class Search(budget._Search):
        def solve(self, scene, variant, start=None, guess=None):
            """Chain k's plans have P_c 0.1 k, a little lower at each rung."""
            self.solves += 1
            k, weight = (guess if start is None else start.k), scene.risk.weight
            return FakePlan(k, 0.1 * k - 0.01 * np.log10(weight), {"risk": dict(risk, weight=weight)})

    search = Search(None, Scene(agent=Agent(start=(0.0, 0.0), goal=(30.0, 0.0))), max_solves=1000)
    chains = [budget_chains.Chain(dict(risk), k, None, guided=k >= 6) for k in range(8)]
    solves = []
    for weight in (1.0, 10.0, 100.0, 1000.0):  # one rung at a time, to count who climbs each
        before = search.solves
        search.climb(chains, (weight,), search.scene, lambda plan: plan.k != 3, lambda chain: False,
                     halve_from=0 if weight >= 100.0 else None)
        solves.append(search.solves - before)
    # rungs 1, 10: all 8; rung 100: the best 3 of the 6 unguided (0, 1, 2: chain 3 misses the
    # budget) and the 2 guided; rung 1000: the best 2 of those 3 (0, 1) and the 2 guided
    assert solves == [8, 8, 5, 4]
    assert [chain.stopped for chain in chains] == [False, False, True, True, True, True, False, False]
    assert all(chain.plan.settings["risk"]["weight"] == 1000.0 for chain in chains if not chain.stopped)
    assert not any(chain.merged for chain in chains)


@pytest.mark.slow  # a whole budget search
def test_a_second_guide_is_seeded_with_the_best_plan_of_the_ladder(planner, scene, monkeypatch):
    """After the ladder the quick limit search runs again, seeded with the best plan so far, and is
    never worse than it; when it finds a safer path, one more guided chain per variant climbs from it."""
    calls, guides = [], []
    safest_path, guided = budget._Search.safest_path, budget._Search.guided

    def spy_safest(self, budget_s, seeds=(), **search):
        within = [p for p in self.candidates if p.travel_time <= budget_s * (1.0 + 1e-9)]
        calls.append((list(seeds), min(within, key=lambda p: p.collision_probability, default=None),
                      safest_path(self, budget_s, seeds, **search), search))
        return calls[-1][2]

    def spy_guided(self, guide):
        guides.append(guide)
        return guided(self, guide)

    monkeypatch.setattr(budget._Search, "safest_path", spy_safest)
    monkeypatch.setattr(budget._Search, "guided", spy_guided)
    found = plan_within_budget(planner, scene, time_budget=1.1)
    # the first guide, the second one, and the paths the time weights are fitted to (their own search)
    assert found.status == "solved" and len(calls) >= 3 and calls[0][0] == []
    assert calls[0][3] == calls[1][3] == {} and all(call[3] == budget.FIT_SEARCH for call in calls[2:])
    (seed_t, seed_xy), = calls[1][0]
    best, second = calls[1][1], calls[1][2]
    np.testing.assert_array_equal(seed_t, best.t)
    np.testing.assert_array_equal(seed_xy, best.positions)
    # on this layout it finds one (0.105 against 0.109)
    assert second.collision_probability < best.collision_probability * (1.0 - budget.REGUIDE_GAIN)
    assert len(guides) == 2
    np.testing.assert_allclose(guides[1].x, path_guess(scene, planner.settings.intervals, second.xy).x)
    assert found.plan.collision_probability <= best.collision_probability


@pytest.mark.slow  # a whole budget search
def test_time_weights_are_fitted_to_the_limit_path_from_the_best_plan(planner, scene, monkeypatch):
    """After the chains, the limit search without its polish runs from the best plan; time weights fitted
    to its path give up to FIT_PASSES solves per relevance from it, the first fitted to the path and
    each next one to the target moved by the last plan's miss; a factor search from such a plan keeps
    its time weights. So in every round of fits."""
    fits, searches, targets, moves = [], [], [], []
    fitted, factor_search = budget._Search.fitted, budget._Search.factor_search
    fit, precompensated = budget.fit_time_weights, budget.precompensated

    def spy_fit(fit_scene, t, xy):
        targets.append(np.array(xy, float))
        return fit(fit_scene, t, xy)

    def spy_move(target, aim, reached):
        moves.append((np.array(target), np.array(aim), np.array(reached)))
        return precompensated(target, aim, reached)

    def spy_fitted(self, guide, bounded):
        before, moved = len(self.candidates), len(moves)
        plans = fitted(self, guide, bounded)
        # what it returns is what it solved
        assert len(plans) == len(self.candidates) - before
        assert all(a is b for a, b in zip(plans, self.candidates[before:]))
        fits.append((guide, plans, moves[moved:]))
        return plans

    def spy_factors(self, found, bounded, meets, cap):
        before = len(self.candidates)
        got = factor_search(self, found, bounded, meets, cap)
        searches.append((found, self.candidates[before:]))
        return got

    monkeypatch.setattr(budget._Search, "fitted", spy_fitted)
    monkeypatch.setattr(budget._Search, "factor_search", spy_factors)
    monkeypatch.setattr(budget, "fit_time_weights", spy_fit)
    monkeypatch.setattr(budget, "precompensated", spy_move)
    found = plan_within_budget(planner, scene, time_budget=1.1)
    assert found.status == "solved" and fits
    most = 0
    for guide, plans, moved in fits:
        assert 1 <= len(plans) <= budget.FIT_PASSES * len(budget_variants.RELEVANCES)
        # each solved plan moves its relevance's target by its miss, and the next fit is to the moved target
        aim = np.asarray(guide.x)[:, :2]
        t = np.linspace(0.0, float(guide.T), planner.settings.intervals + 1)
        assert len(moved) == len(plans)
        passes: dict = {}
        for plan, (target, to, reached) in zip(plans, moved):
            np.testing.assert_array_equal(to, aim)
            np.testing.assert_allclose(reached, plan.position_at(t * plan.travel_time / t[-1]))
            assert any(np.array_equal(target, fitted_to) for fitted_to in targets)
            done = passes.setdefault(budget_variants.relevance_of(plan), [])
            if not done:  # the first pass of a relevance: the path itself
                np.testing.assert_array_equal(target, aim)
            else:
                expected = done[-1][0] + aim - done[-1][1]
                expected[[0, -1]] = aim[[0, -1]]
                np.testing.assert_allclose(target, expected)
            done.append((target, reached))
        assert set(passes) <= set(budget_variants.RELEVANCES)
        assert all(len(done) <= budget.FIT_PASSES for done in passes.values())
        most = max(most, *(len(done) for done in passes.values()))
        for plan in plans:
            r = plan.settings["risk"]
            assert r["weight"] == 1.0 and r["obstacle_weights"] == "uniform" and r["obstacle_weight_factors"] is None
            assert len(r["time_weights"]) == len(scene.obstacles)
            assert r["time_weight_step"] == pytest.approx(float(guide.T) / planner.settings.intervals)
            assert plan.travel_time <= 1.1 * found.nominal_travel_time
    assert most > 1
    for start, tried in searches:
        for plan in tried:
            assert plan.settings["risk"]["time_weights"] == start.settings["risk"]["time_weights"]
    if found.time_weights is not None:  # the chosen plan's weights are reported, and kept by its settings
        assert found.report()["time_weights"] == [list(row) for row in found.time_weights]
        assert found.risk_settings(scene)["time_weights"] == found.time_weights


@pytest.mark.slow  # a whole budget search
def test_fits_and_factor_searches_run_in_rounds_while_one_finds_a_safer_plan(planner, scene, monkeypatch):
    """The first factor search runs from the best plan after the first fits; then the limit search
    without its polish runs again, seeded with the best plan so far, and a factor search from the best
    plan of that round's fits; such rounds follow while the one before found a plan safer than the best
    before it (or until the bound on solves). Then come the other starts' factor searches."""
    events = []
    safest_path, fitted, factor_search = budget._Search.safest_path, budget._Search.fitted, budget._Search.factor_search

    def best(search):
        within = [p for p in search.candidates if p.travel_time <= 1.2 * search.candidates[0].travel_time]
        return min(within, key=lambda p: (p.collision_probability, p.travel_time))

    def spy_safest(self, budget_s, seeds=(), **search):
        got = safest_path(self, budget_s, seeds, **search)
        if search == budget.FIT_SEARCH:
            events.append(("path", [np.array(xy) for _t, xy in seeds], best(self), got))
        return got

    def spy_fitted(self, guide, bounded):
        plans = fitted(self, guide, bounded)
        events.append(("fit", plans, best(self), guide))
        return plans

    def spy_factors(self, found, bounded, meets, cap):
        got = factor_search(self, found, bounded, meets, cap)
        events.append(("factors", found, best(self), self.spent))
        return got

    monkeypatch.setattr(budget._Search, "safest_path", spy_safest)
    monkeypatch.setattr(budget._Search, "fitted", spy_fitted)
    monkeypatch.setattr(budget._Search, "factor_search", spy_factors)
    found = plan_within_budget(planner, scene, time_budget=1.2)
    assert found.status == "solved"
    kinds = [e[0] for e in events]
    rounds = 0
    while kinds[3 * rounds: 3 * rounds + 3] == ["path", "fit", "factors"]:
        rounds += 1
    assert rounds >= 2  # on this layout at +20% the first rounds find safer plans
    # after the rounds at most one more limit search, whose path is the last round's: no fits follow
    rest = kinds[3 * rounds:]
    assert "fit" not in rest and rest.count("path") == (rest[:1] == ["path"])
    if rest[:1] == ["path"]:
        np.testing.assert_array_equal(events[3 * rounds][3].xy, events[3 * rounds - 3][3].xy)
    for k in range(rounds):
        (_, seeds, before, path), (_, plans, after_fit, guide), (_, start, after, spent) = events[3 * k: 3 * k + 3]
        # seeded with the best plan so far, and fitted to the path it finds, another one each round
        assert len(seeds) == 1
        np.testing.assert_array_equal(seeds[0], before.positions)
        np.testing.assert_allclose(guide.x, path_guess(scene, planner.settings.intervals, path.xy).x)
        if k:
            assert not np.array_equal(path.xy, events[3 * k - 3][3].xy)
        if k == 0:  # from the best plan of all
            assert start is after_fit
        else:  # from the best plan of the round's fits
            assert start is min([p for p in plans if p.travel_time <= 1.2 * found.nominal_travel_time],
                                key=lambda p: (p.collision_probability, p.travel_time))
        if k < rounds - 1:  # a round follows one that found a safer plan
            assert after.collision_probability < before.collision_probability and not spent
    # the last round found none, or spent the solves, or the next limit search found its path again
    final_before = events[3 * (rounds - 1)][2]
    final_after, final_spent = events[3 * rounds - 1][2], events[3 * rounds - 1][3]
    assert final_after is final_before or final_spent or rest[:1] == ["path"]
    assert found.plan.collision_probability <= events[3 * rounds - 1][2].collision_probability


@dataclasses.dataclass
class PathPlan:
    """What a factor search reads of its start plan: a straight path along y = ``y`` at 1 m/s."""

    collision_probability: float
    settings: dict
    solved: bool = True
    travel_time: float = 30.0
    t: np.ndarray = dataclasses.field(default_factory=lambda: np.linspace(0.0, 30.0, 61))
    y: float = 0.0

    @property
    def positions(self) -> np.ndarray:
        return np.column_stack([self.t, np.full_like(self.t, self.y)])


def test_the_rounds_end_when_one_finds_nothing_safer_or_the_limit_search_repeats_its_path():
    """The rounds' loop alone (limit searches, fits and factor searches faked): a round whose factor
    search finds a safer plan is followed by another, seeded with that plan; a round that finds none
    ends them, and so does a limit search that returns the last round's path (its fits and factor
    search would repeat that round's), or none."""
    scene = Scene(agent=Agent(start=(0.0, 0.0), goal=(30.0, 0.0)), obstacles=(Obstacle((15.0, 8.0), (0.0, -0.5),
                                                                                        (0.0, 0.01)),))
    risk = {f.name: getattr(scene.risk, f.name) for f in dataclasses.fields(scene.risk)}
    planner = ScenePlanner(PlannerSettings(intervals=20))

    def run(paths, gains):
        """fit_rounds from a plan of P_c 0.5; the k-th limit search returns ``paths[k]`` (a lateral
        offset of the straight line, or None), each fit one plan 0.01 riskier than the best, and the k-th
        factor search a plan ``gains[k]`` safer than the best. Returns the seeds' P_c, the factor
        searches' starts' P_c, and the count of limit searches."""
        plans = [PathPlan(0.5, {"risk": dict(risk, weight=1.0)})]
        seeded, calls = [], []

        def lowest_pc():
            return min(p.collision_probability for p in plans)

        class Search(budget._Search):
            def safest_path(self, budget_s, seeds=(), **search):
                assert search == budget.FIT_SEARCH
                (t, xy), = seeds
                seeded.append(next(p.collision_probability for p in plans
                                   if np.array_equal(p.t, t) and np.array_equal(p.positions, xy)))
                offset = paths[len(seeded) - 1]
                line = np.column_stack([np.linspace(0.0, 30.0, 21), np.full(21, offset)])
                return None if offset is None else dataclasses.replace(limit, xy=line)

            def fitted(self, guide, bounded):
                plans.append(PathPlan(lowest_pc() + 0.01, {"risk": dict(risk, weight=1.0)}))
                self.solves += 1
                return [plans[-1]]

            def factor_search(self, found, bounded, meets, cap):
                calls.append(found.collision_probability)
                gain = gains[len(calls) - 1]
                if gain:
                    plans.append(PathPlan(lowest_pc() - gain, {"risk": dict(risk, weight=1.0)},
                                          t=np.linspace(0.0, 30.0 + len(calls), 61)))
                self.solves += 1
                return plans[-1]

        search = Search(planner, scene, max_solves=1000)
        search.candidates = plans
        starts = search.fit_rounds(plans[0], 33.0, scene, lambda plan: True)
        assert [p.collision_probability for p in starts] == calls
        return seeded, calls, len(seeded)

    limit = risk_limit(scene, 33.0, offsets=3, fractions=2, waypoints=(3,), refine=1, crossings=None, trials=0)
    # three rounds find safer plans, the fourth none: four rounds, each seeded with the best plan so far
    seeds, calls, searches = run([0.0, 1.0, 2.0, 3.0, 4.0], [0.1, 0.1, 0.1, 0.0])
    assert searches == 4 and seeds == pytest.approx([0.5, 0.4, 0.3, 0.2])
    # the first round from the best plan of all (0.5), each later one from its fit's plan
    assert calls == pytest.approx([0.5, 0.41, 0.31, 0.21])
    # the second limit search finds the first one's path again: one round
    assert run([0.0, 0.0, 1.0], [0.1, 0.1]) == ([0.5, 0.4], [0.5], 2)
    # or none
    assert run([0.0, None, 1.0], [0.1, 0.1]) == ([0.5, 0.4], [0.5], 2)


def test_the_factor_search_visits_obstacles_by_their_own_risk_highest_first():
    """Each pass of the factor search tries the obstacles by their own exact P_c along its start plan,
    highest first (each obstacle's P_c computed alone), the obstacles without risk last in the scene's
    order; each obstacle's factor is multiplied by the step, then divided."""
    obstacles = (Obstacle((10.0, 8.0), (0.0, -1.0), (0.0, 0.04), id="far"),  # at x = 10 at t = 8
                 Obstacle((50.0, 6.0), (0.0, -0.5), (0.0, 0.01), id="never"),  # beyond the goal
                 Obstacle((20.0, 10.0), (0.0, -0.5), (0.0, 0.01), id="on_time"),  # at x = 20 when the agent is
                 Obstacle((60.0, 6.0), (0.0, -0.5), (0.0, 0.01), id="nor_this"),
                 Obstacle((15.0, 8.0), (0.0, -0.5), (0.0, 0.02), id="near"))  # at x = 15 at t = 16
    scene = Scene(agent=Agent(start=(0.0, 0.0), goal=(30.0, 0.0)), obstacles=obstacles)
    risk = {f.name: getattr(scene.risk, f.name) for f in dataclasses.fields(scene.risk)}
    start = PathPlan(0.5, {"risk": dict(risk, weight=1.0)})
    own = [exact_collision_probability(start.t, start.positions, [ob], scene.safe_distance) for ob in obstacles]
    assert own[1] == own[3] == 0.0 and own[2] > own[4] > own[0] > 0.0
    assert budget_chains.obstacles_by_risk(scene, start) == [2, 4, 0, 1, 3]

    tried = []

    class Search(budget._Search):
        def solve(self, scene, variant, start=None, guess=None):
            """No change pays: the search makes whole passes until its step is spent."""
            self.solves += 1
            tried.append(scene.risk.obstacle_weight_factors)
            return PathPlan(0.9, {"risk": dict(risk, weight=1.0)})

    search = Search(None, scene, max_solves=1000)
    assert search.factor_search(start, scene, lambda plan: True, 1000) is start
    step = budget.FACTOR_STEP
    first_pass = [int(np.flatnonzero(np.asarray(f) != 1.0)[0]) for f in tried[:10]]
    assert first_pass == [2, 2, 4, 4, 0, 0, 1, 1, 3, 3]
    assert [tried[k][first_pass[k]] for k in range(2)] == pytest.approx([step, 1.0 / step])


def test_after_a_kept_change_the_passes_visit_obstacles_by_their_risk_along_the_kept_plan():
    """The order of a pass is that of the plan it starts from. Along y = 0, ``down`` (on time at
    x = 20) carries more risk than ``up``; along y = 3, ``up`` is on time at x = 10 and carries more.
    The first pass keeps ``down``'s factor times the step, which moves the plan to y = 3: that pass
    goes on in its own order, but the passes after it visit ``up`` first."""
    obstacles = (Obstacle((10.0, 8.0), (0.0, -0.5), (0.0, 0.03), id="up"),  # at y = 3 at t = 10
                 Obstacle((20.0, -10.0), (0.0, 0.5), (0.0, 0.03), id="down"),  # at y = 0 at t = 20
                 Obstacle((60.0, 6.0), (0.0, -0.5), (0.0, 0.01), id="never"))  # beyond the goal
    scene = Scene(agent=Agent(start=(0.0, 0.0), goal=(30.0, 0.0)), obstacles=obstacles)
    risk = {f.name: getattr(scene.risk, f.name) for f in dataclasses.fields(scene.risk)}
    start = PathPlan(0.5, {"risk": dict(risk, weight=1.0)})
    moved = PathPlan(0.4, {"risk": dict(risk, weight=1.0)}, y=3.0)
    assert budget_chains.obstacles_by_risk(scene, start) == [1, 0, 2]
    assert budget_chains.obstacles_by_risk(scene, moved) == [0, 1, 2]
    step = budget.FACTOR_STEP
    solved = []

    class Search(budget._Search):
        def solve(self, scene, variant, start=None, guess=None):
            """Only ``down``'s factor times the first step, from the start plan, pays."""
            self.solves += 1
            factors = scene.risk.obstacle_weight_factors
            solved.append(factors)
            if start is not moved and factors == (1.0, step, 1.0):
                return moved
            return PathPlan(0.9, {"risk": dict(risk, weight=1.0)})

    search = Search(None, scene, max_solves=1000)
    assert search.factor_search(start, scene, lambda plan: True, 1000) is moved

    def changed(factors):
        return int(np.flatnonzero(np.asarray(factors) != np.array([1.0, step, 1.0]))[0])

    # pass 1 (from the start plan's order): down (kept), then up, up, never, never from the plan kept;
    # pass 2 (up first): only down's trials are new; pass 3, at the next step: up, down, never
    assert [changed(f) for f in solved[1:5]] == [0, 0, 2, 2]
    assert [changed(f) for f in solved[5:7]] == [1, 1]
    assert [changed(f) for f in solved[7:13]] == [0, 0, 1, 1, 2, 2]


def test_the_factor_search_solves_no_trial_twice_from_the_same_plan():
    """After a kept change the next pass starts over, but the trials that followed the change in the
    last pass were solved from the same plan already: they are not solved again. Five obstacles,
    visited 2, 4, 0, 1, 3: the first pass keeps obstacle 0's factor times the step, so the
    trials of obstacles 1 and 3 that follow it are from the plan kept, and the second pass (which
    keeps nothing) solves only those of 2, 4 and 0 again; the passes at the smaller steps solve
    all ten."""
    obstacles = (Obstacle((10.0, 8.0), (0.0, -1.0), (0.0, 0.04), id="far"),
                 Obstacle((50.0, 6.0), (0.0, -0.5), (0.0, 0.01), id="never"),
                 Obstacle((20.0, 10.0), (0.0, -0.5), (0.0, 0.01), id="on_time"),
                 Obstacle((60.0, 6.0), (0.0, -0.5), (0.0, 0.01), id="nor_this"),
                 Obstacle((15.0, 8.0), (0.0, -0.5), (0.0, 0.02), id="near"))
    scene = Scene(agent=Agent(start=(0.0, 0.0), goal=(30.0, 0.0)), obstacles=obstacles)
    risk = {f.name: getattr(scene.risk, f.name) for f in dataclasses.fields(scene.risk)}
    start = PathPlan(0.5, {"risk": dict(risk, weight=1.0)})
    step = budget.FACTOR_STEP
    better = PathPlan(0.4, {"risk": dict(risk, weight=1.0)})
    solved = []

    class Search(budget._Search):
        def solve(self, scene, variant, start=None, guess=None):
            """Only obstacle 0's factor times the first step, from the start plan, pays."""
            self.solves += 1
            factors = scene.risk.obstacle_weight_factors
            solved.append((id(start), factors))
            if start is not better and factors == (step, 1.0, 1.0, 1.0, 1.0):
                return better
            return PathPlan(0.9, {"risk": dict(risk, weight=1.0)})

    search = Search(None, scene, max_solves=1000)
    assert budget_chains.obstacles_by_risk(scene, start) == [2, 4, 0, 1, 3]
    assert search.factor_search(start, scene, lambda plan: True, 1000) is better
    assert len(set(solved)) == len(solved)  # no trial twice from one plan
    steps = [step]
    while math.sqrt(steps[-1]) >= budget.FACTOR_STEP_MIN:
        steps.append(math.sqrt(steps[-1]))
    # pass 1: 2, 2, 4, 4, 0 (kept), 1, 1, 3, 3; pass 2: 2, 2, 4, 4, 0, 0; then 10 a pass
    assert search.solves == len(solved) == 9 + 6 + 10 * (len(steps) - 1)
    second = [factors for _start, factors in solved[9:15]]
    assert [int(np.flatnonzero(np.asarray(f) != np.array([step, 1, 1, 1, 1]))[0]) for f in second] == [2, 2, 4, 4, 0, 0]


@pytest.mark.slow  # a whole budget search
def test_the_factor_search_also_runs_from_each_other_relevance_with_the_solves_left(planner, monkeypatch):
    """After the factor searches from the best plan in rounds of fits (and from the guided chains'
    best), each run until its step is spent, one runs from the best plan of each other relevance
    (track and spread relevance), within its share of the solves left; the best plan of all wins."""
    scene = {layout.name: layout for layout in tuning_layouts()}["fast"]
    calls, rounds = [], []
    factor_search, fit_rounds = budget._Search.factor_search, budget._Search.fit_rounds

    def spy(self, found, bounded, meets, cap):
        calls.append({"start": found, "cap": cap, "before": self.solves,
                      "candidates": [p for p in self.candidates if meets(p) and p.settings["risk"]["weight"] > 0]})
        calls[-1]["got"] = factor_search(self, found, bounded, meets, cap)
        calls[-1]["after"] = self.solves
        return calls[-1]["got"]

    def spy_rounds(self, *args):
        starts = fit_rounds(self, *args)
        rounds.append(len(calls))
        assert [c["start"] for c in calls] == starts
        return starts

    monkeypatch.setattr(budget._Search, "factor_search", spy)
    monkeypatch.setattr(budget._Search, "fit_rounds", spy_rounds)
    found = plan_within_budget(planner, scene, time_budget=1.2)
    (r,) = rounds
    assert found.status == "solved" and r >= 1 and len(calls) >= r + 1
    first, later = calls[0], calls[r:]
    # the first search starts from the best plan of the ladder and its fits
    assert first["start"] is min(first["candidates"], key=lambda p: (p.collision_probability, p.travel_time))
    relevance = budget_variants.relevance_of(first["start"])
    last = calls[-1]
    assert budget_variants.relevance_of(last["start"]) != relevance
    same = [p for p in later[0]["candidates"]
            if budget_variants.relevance_of(p) == budget_variants.relevance_of(last["start"])]
    assert last["start"] is min(same, key=lambda p: (p.collision_probability, p.travel_time))
    # the searches of the rounds may spend every solve left (each runs until its step is spent), each
    # later one keeps to its share of the bound, and the last one takes what the others left
    assert all(c["cap"] == budget.MAX_SOLVES for c in calls[:r])
    assert all(c["after"] <= c["cap"] <= budget.MAX_SOLVES for c in calls)
    assert all(c["before"] >= previous["after"] for previous, c in zip(calls, calls[1:r]))
    assert all(c["before"] == previous["after"] for previous, c in zip(later, later[1:]))
    assert later[0]["before"] >= calls[r - 1]["after"]
    assert last["cap"] == budget.MAX_SOLVES and last["before"] == calls[-2]["after"]
    assert found.solves <= budget.MAX_SOLVES
    assert found.plan.collision_probability == min(c["got"].collision_probability for c in calls)
    winner = calls[int(np.argmin([c["got"].collision_probability for c in calls]))]["got"]
    assert (found.track_relevance, found.relevance_spread, found.track_width) == budget_variants.relevance_of(winner)
    assert found.plan.collision_probability <= first["got"].collision_probability


def test_progress_reports_each_better_plan_and_ends_with_the_chosen_one(planner, scene):
    """``on_progress`` gets, in order, the plans that meet the budget and beat every earlier one: under
    a time budget the nominal plan first, then lower and lower P_c; under a risk budget faster and
    faster plans within it. Its last plan is the search's result."""
    shown: list = []
    found = plan_within_budget(planner, scene, time_budget=1.1, max_solves=40, on_progress=shown.append)
    assert found.status == "solved" and len(shown) >= 2
    assert shown[0].settings["risk"]["weight"] == 0.0 and shown[-1] is found.plan
    assert all(p.travel_time <= 1.1 * found.nominal_travel_time for p in shown)
    ranks = [(p.collision_probability, p.travel_time) for p in shown]
    assert all(b < a for a, b in zip(ranks, ranks[1:]))
    # every plan the search solved within the budget and better than all before it was shown
    best, expected = (float("inf"), float("inf")), 0
    for _w, t, p in found.tried:
        if t <= 1.1 * found.nominal_travel_time and (p, t) < best:
            best, expected = (p, t), expected + 1
    assert len(shown) == expected
    shown.clear()
    found = plan_within_budget(planner, scene, risk_budget=0.25, max_solves=40, on_progress=shown.append)
    assert found.status == "solved" and shown and shown[-1] is found.plan
    assert all(p.collision_probability <= 0.25 for p in shown)
    ranks = [(p.travel_time, p.collision_probability) for p in shown]
    assert all(b < a for a, b in zip(ranks, ranks[1:]))


def _recording_worker(planner: ScenePlanner, publish=None) -> tuple[PlanningWorker, list, threading.Event]:
    """A planning worker whose events are recorded in order; the event is set by each job's last one.
    ``publish``: the worker's publish callable, if any."""
    events: list = []
    finished = threading.Event()

    def post(event) -> None:
        events.append(event)
        if event.final:
            finished.set()

    return PlanningWorker(planner, post, lambda: 0, publish=publish), events, finished


def test_the_worker_reuses_a_budget_search_for_its_own_budget_only(planner, scene):
    """A warm job of the same budget re-solves with the last search's weights; one of another budget
    or bound on solves searches again, also when its warm start comes from the old budget's plan
    (the budget changed while that search ran); a plan without a budget drops the search."""
    worker, events, finished = _recording_worker(planner)

    def run(kind: str, warm, **budget):
        finished.clear()
        worker.submit(PlanJob(ticket=Ticket(kind, "test", 0, 0.0), scene=scene, warm=warm, **budget))
        assert finished.wait(300.0), "the worker did not finish the job"
        assert events[-1].plan is not None and events[-1].plan.solved, events[-1].message
        return events[-1].plan, worker.budget_search

    try:
        first, search = run("cold", None, time_budget=1.1, max_solves=6)
        assert search is not None and first.budget["value"] == 1.1 and first.budget["solves"] <= 6
        same, kept = run("warm", first, time_budget=1.1, max_solves=6)
        assert kept is search and same.budget["value"] == 1.1
        other, again = run("warm", same, time_budget=1.2, max_solves=6)
        assert again is not search and other.budget["value"] == 1.2
        assert other.travel_time <= 1.2 * again.nominal_travel_time * (1 + 1e-9)
        _plan, fewer = run("warm", other, time_budget=1.2, max_solves=4)
        assert fewer is not again and fewer.solves <= 4
        _plan, none = run("warm", other)
        assert none is None
    finally:
        assert worker.stop()


def _counting_solves(monkeypatch, planner: ScenePlanner) -> list[int]:
    """The planner's solves from now on, one entry each (the budget search solves with ``planner.plan``)."""
    solves: list[int] = []
    plan = planner.plan
    monkeypatch.setattr(planner, "plan", lambda *a, **k: solves.append(1) or plan(*a, **k))
    return solves


def test_an_interrupted_search_returns_its_best_plan_so_far(planner, scene, monkeypatch):
    """``interrupt`` ends a search before a solve (never before the nominal one): the result is the
    lowest-risk plan within the budget among the solves made, with the status ``interrupted``."""
    solves = _counting_solves(monkeypatch, planner)
    asked: list[bool] = []

    def interrupt() -> bool:
        asked.append(len(solves) >= 5)
        return asked[-1]

    found = plan_within_budget(planner, scene, time_budget=1.1, interrupt=interrupt)
    assert found.status == budget.INTERRUPTED and found.solves == 5 == len(solves) and len(found.tried) <= 5
    assert asked.count(True) == 1 and asked[-1]  # the first True ends it
    within = [p for _w, t, p in found.tried if t <= 1.1 * found.nominal_travel_time]
    assert found.plan.collision_probability == min(within)
    assert found.plan.travel_time <= 1.1 * found.nominal_travel_time
    # a risk budget: the fastest plan within it so far, else the safest one
    found = plan_within_budget(planner, scene, risk_budget=1e-9, interrupt=lambda: True)
    assert found.status == budget.INTERRUPTED and found.solves == 1 and found.weight_used == 0.0


def test_an_interrupt_ends_the_limit_searches_of_a_search_too(planner, scene, monkeypatch, limit_prices):
    """``interrupt`` is also asked before each path the search's limit searches price and before each
    fit of time weights: one that turns true while the guide is being searched ends the search
    before the next pricing, with the nominal plan as its best."""
    found = plan_within_budget(planner, scene, time_budget=1.1, interrupt=lambda: len(limit_prices) >= 7)
    assert found.status == budget.INTERRUPTED and found.solves == 1 and len(limit_prices) == 7
    assert found.weight_used == 0.0
    # the fits: a search whose interrupt is already true fits nothing
    fits: list[int] = []
    fit = budget.fit_time_weights
    monkeypatch.setattr(budget, "fit_time_weights", lambda *a, **k: fits.append(1) or fit(*a, **k))
    search = budget._Search(planner, scene, max_solves=10, interrupt=lambda: True)
    guess = path_guess(scene, planner.settings.intervals, np.array([scene.agent.start, scene.agent.goal], float))
    with pytest.raises(budget._Interrupted):
        search.fitted(guess, scene.with_risk(travel_time_bound=1.1 * float(guess.T)))
    assert fits == [] and search.solves == 0


def test_the_worker_stops_a_superseded_budget_search(planner, scene, monkeypatch):
    """A job whose ``superseded`` turns true ends its budget search before the next solve, with an
    ``interrupted`` event and no stored search; stopping the worker ends a search the same way."""
    worker, events, finished = _recording_worker(planner)
    solves = _counting_solves(monkeypatch, planner)
    asked: list[bool] = []

    def superseded() -> bool:
        asked.append(len(solves) > 3)
        return asked[-1]

    try:
        worker.submit(PlanJob(ticket=Ticket("cold", "test", 0, 0.0), scene=scene, time_budget=1.1,
                              superseded=superseded))
        assert finished.wait(300.0), "the worker did not finish the job"
        assert [e.kind for e in events] == ["interrupted"] and worker.budget_search is None
        assert "after 4 solves" in events[0].message and asked.count(True) == 1 and asked[-1]
        # stop() during a search: it ends before its next solve, and the thread with it
        finished.clear()
        started = threading.Event()
        worker.submit(PlanJob(ticket=Ticket("cold", "test", 0, 0.0), scene=scene, time_budget=1.2,
                              max_solves=100000, superseded=lambda: started.set() or False))
        assert started.wait(300.0), "the search did not start"
    finally:
        assert worker.stop(300.0)
    assert events[-1].kind == "interrupted" and "the worker stops" in events[-1].message


def test_the_worker_publishes_a_budget_searchs_better_plans_while_it_runs(planner, scene):
    """A job with ``progress`` publishes each better plan of its budget search at once, each with a
    ``path`` event marked ``searching``, and the chosen plan once (it is the last of them); then the
    ``risk`` event. Without ``progress`` only the chosen plan is published. A superseded search
    publishes nothing more."""
    published: list = []

    def publish(job, plan) -> bool:
        published.append(plan)
        return True

    worker, events, finished = _recording_worker(planner, publish)
    try:
        worker.submit(PlanJob(ticket=Ticket("cold", "test", 0, 0.0), scene=scene, time_budget=1.1, max_solves=40,
                              progress=True))
        assert finished.wait(300.0), "the worker did not finish the job"
        kinds = [e.kind for e in events]
        assert kinds[-1] == "risk" and set(kinds[:-1]) == {"path"} and len(kinds) >= 3
        paths = [e.plan for e in events[:-1]]
        assert all(e.published and e.searching for e in events[:-1])
        assert [id(p) for p in paths] == [id(p) for p in published]
        assert events[-1].plan is paths[-1] and paths[-1].budget["status"] == "solved"
        assert paths[0].settings["risk"]["weight"] == 0.0  # the nominal plan first
        assert len({id(p) for p in paths}) == len(paths)  # none twice
        # without progress: the chosen plan alone (the same search, so the same plan)
        events.clear(), published.clear(), finished.clear()
        worker.submit(PlanJob(ticket=Ticket("cold", "test", 0, 0.0), scene=scene, time_budget=1.1, max_solves=40))
        assert finished.wait(300.0), "the worker did not finish the job"
        assert [e.kind for e in events] == ["path", "risk"] and published == [events[0].plan]
        assert not events[0].searching
        np.testing.assert_allclose(events[0].plan.positions, paths[-1].positions, atol=1e-9)
        # superseded after its first solve: the nominal plan is not published, nor anything after it
        events.clear(), published.clear(), finished.clear()
        worker.submit(PlanJob(ticket=Ticket("cold", "test", 0, 0.0), scene=scene, time_budget=1.2, max_solves=40,
                              progress=True, superseded=lambda: True))
        assert finished.wait(300.0), "the worker did not finish the job"
        assert [e.kind for e in events] == ["interrupted"] and published == []
    finally:
        assert worker.stop(300.0)


def test_the_wall_time_bound_ends_a_search_with_its_best_plan(planner, scene, monkeypatch):
    """``max_time_s``: the deadline is checked before each solve after the nominal one (on a clock
    that here advances 1 s per solve); past it, the best plan so far is the result, time-limited
    and solved. A bad bound names the argument."""
    solves = _counting_solves(monkeypatch, planner)
    monkeypatch.setattr(budget, "_clock", lambda: float(len(solves)))
    found = plan_within_budget(planner, scene, time_budget=1.1, max_time_s=5.5)
    # the deadline is 5.5 after the start (0); before solve k the clock reads k - 1: 6 >= 5.5 stops solve 7
    assert found.time_limited and found.status == "solved" and found.solves == 6 == len(solves)
    within = [p for _w, t, p in found.tried if t <= 1.1 * found.nominal_travel_time]
    assert found.plan.collision_probability == min(within) and found.report()["time_limited"] is True
    for bad in (0.0, -1.0, float("nan"), float("inf"), "soon"):
        with pytest.raises(ValueError, match="max_time_s"):
            plan_within_budget(planner, scene, time_budget=1.1, max_time_s=bad)


def test_the_wall_time_bound_ends_a_limit_search_within_one_pricing(planner, scene, monkeypatch, limit_prices):
    """The deadline is checked before each path a limit search prices too (here on a clock that
    advances 1 s per path limit_prices): a quick limit search that would price hundreds of paths ends after
    the one limit_prices past the deadline, and the search with it."""
    monkeypatch.setattr(budget, "_clock", lambda: float(len(limit_prices)))
    found = plan_within_budget(planner, scene, time_budget=1.1, max_time_s=5.5)
    # checks before pricings 1 to 6 read 0 to 5; the one before pricing 7 reads 6 >= 5.5
    assert found.time_limited and found.status == "solved" and len(limit_prices) == 6 and found.solves == 1
    assert found.weight_used == 0.0
    guide = risk_limit(scene, 1.1 * found.nominal_travel_time, **budget.GUIDE_SEARCH)
    assert len(limit_prices) > 100 and guide.collision_probability < found.plan.collision_probability


def test_the_variants_are_each_weighting_with_each_relevance_the_scenes_own_first(scene):
    """The penalty variants of a search: the scene's own, then each obstacle weighting with each of
    the relevances, none twice; the narrower track width only with the track and spread relevance,
    and a variant without the track relevance at the default width (a width there would change nothing)."""
    own = scene.with_risk(obstacle_weights="crossing_time", track_relevance=True, relevance_spread=0.5,
                          track_width=3.0)
    found = budget_variants.variants(own)
    assert found[0] == {"obstacle_weights": "crossing_time", "track_relevance": True, "relevance_spread": 0.5,
                        "track_width": 3.0}
    rest = {(v["obstacle_weights"], v["track_relevance"], v["relevance_spread"], v["track_width"])
            for v in found[1:]}
    assert rest == {(w, track, spread, width) for w in ("uniform", "crossing_time")
                    for track, spread, width in budget_variants.RELEVANCES}
    assert (True, budget_variants.SEARCH_SPREAD, budget_variants.SEARCH_TRACK_WIDTH) in budget_variants.RELEVANCES
    assert budget_variants.SEARCH_TRACK_WIDTH < scene.risk.track_width
    plain = budget_variants.variants(scene.with_risk(track_width=5.0))  # the paper's relevance: the width is moot
    assert plain[0]["track_width"] == scene.risk.track_width and len(plain) == len(found) - 1
    assert len({tuple(sorted(v.items())) for v in found}) == len(found)
