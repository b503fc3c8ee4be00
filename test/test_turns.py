"""The KKT sign test of paths against the RCS penalty (rcs_planner.tools.experiments.turns): its penalty
is the solver's, a solver's optimum passes it, and a turn against every obstacle's penalty fails it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rcs_planner.planning.penalty import obstacle_weights, penalty_terms
from rcs_planner.planning.planner import PlannerSettings, ScenePlanner
from rcs_planner.planning.scene import Agent, MonteCarloConfig, Obstacle, RiskConfig, Scene
from rcs_planner.tools.experiments.common import scenario
from rcs_planner.tools.experiments.turns import prose, turn_test

VARIANTS = [{"track_relevance": False}, {"track_relevance": True, "relevance_spread": 0.25, "track_width": 1.25},
            {"time_weights": ((0.5, 2.0, 1.0), (1.0, 1.0, 3.0), (2.0, 0.5, 0.25)), "time_weight_start": 2.0,
             "time_weight_step": 12.0}]


@pytest.fixture(scope="module")
def bounded_plans():
    """multi_n3 planned with alpha = 1 and the travel time bounded at +10%, for each relevance variant."""
    base = scenario("multi_n3")
    planner = ScenePlanner(PlannerSettings(max_starts=4, monte_carlo=False))
    nominal = planner.plan(base.with_risk(weight=0.0))
    out = []
    for variant in VARIANTS:
        scene = base.with_risk(weight=1.0, travel_time_bound=1.1 * nominal.travel_time, **variant)
        plan = planner.plan(scene)
        assert plan.solved
        out.append((scene, plan))
    return out


@pytest.mark.parametrize("k", range(len(VARIANTS)))
def test_the_penalty_is_the_solvers(bounded_plans, k):
    """phi_i at the knots of a plan equals the solver's S_r (from the sensitivity equation) squared, in
    the column of the obstacle's uncertain speed."""
    scene, plan = bounded_plans[k]
    S_r = plan.result.S_r
    n = len(scene.obstacles)
    assert S_r.shape[2] == 2 * S_r.shape[1]  # no global parameters: two speed columns per obstacle slot
    terms = penalty_terms(scene)
    phi = np.array([np.asarray(terms(plan.positions[j, :2], plan.t[j])[0]).ravel() for j in range(plan.t.size)])
    solver = np.stack([S_r[:, i, 2 * i + 1] ** 2 for i in range(n)], axis=1)
    assert np.max(solver) > 1e-3
    np.testing.assert_allclose(phi, solver, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("k", range(len(VARIANTS)))
def test_the_gradient_is_the_penaltys(bounded_plans, k):
    scene, plan = bounded_plans[k]
    terms = penalty_terms(scene)
    a, t, h = plan.positions[20, :2] + np.array([0.3, -0.2]), float(plan.t[20]), 1e-6
    grad = np.asarray(terms(a, t)[1])
    for axis in range(2):
        step = np.eye(2)[axis] * h
        fd = (np.asarray(terms(a + step, t)[0]) - np.asarray(terms(a - step, t)[0])).ravel() / (2 * h)
        np.testing.assert_allclose(grad[axis], fd, rtol=1e-5, atol=1e-10)


@pytest.mark.parametrize("k", range(len(VARIANTS)))
def test_a_solved_plan_passes_with_its_own_weights(bounded_plans, k):
    """A KKT point of the solver: every turn has a force of its sign, and the multiplier of the speed
    bound estimated from the KKT equation is positive."""
    scene, plan = bounded_plans[k]
    assert plan.travel_time == pytest.approx(scene.risk.travel_time_bound, rel=1e-6)  # the bound binds
    weights = obstacle_weights(scene)
    weights = np.ones(len(scene.obstacles)) if weights is None else weights
    test = turn_test(scene, plan.t, plan.positions, scene.risk.weight * weights)
    assert test.turning > 0.5 and len(test.knots) >= 10
    assert test.inadmissible == 0.0
    assert test.tension_positive == 1.0


def _one_obstacle() -> Scene:
    """An obstacle crossing the start-goal line upward, 3 m below it when the agent passes x = 15."""
    return Scene(name="one", agent=Agent(model="unicycle", start=(0.0, 0.0), goal=(30.0, 0.0), max_speed=1.0),
                 safe_distance=1.0, obstacles=(Obstacle((15.0, -6.0), (0.0, 0.2), (0.0, 0.1), id="o"),),
                 risk=RiskConfig(weight=1.0), monte_carlo=MonteCarloConfig(samples=100, seed=0))


def _full_speed(xy: np.ndarray, speed: float = 1.0) -> np.ndarray:
    """The knot times of a path run at ``speed``."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]) / speed


@pytest.mark.parametrize("bump", [0.5, -0.5])
def test_a_turn_toward_the_obstacle_is_made_and_one_away_from_it_is_not(bump):
    """A path that turns at x = 15, right above the obstacle: bending over it (a cap, turning right,
    toward the obstacle) its penalty's gradient makes; dipping toward it (turning left, away from the
    obstacle) no weight does, since the penalty only grows toward the obstacle there."""
    x = np.arange(0.0, 31.0)
    y = np.where(np.abs(x - 15.0) < 1.0, bump * (1.0 - np.abs(x - 15.0)), 0.0)
    xy = np.column_stack([x, y])
    t = _full_speed(xy)
    test = turn_test(_one_obstacle(), t, xy)
    at_15 = [(theta, ok) for tk, theta, ok in test.knots if abs(tk - t[15]) < 1e-9]
    assert len(at_15) == 1
    theta, ok = at_15[0]
    assert math.copysign(1.0, theta) == -math.copysign(1.0, bump)
    assert ok == (bump > 0)
    if bump < 0:
        assert test.inadmissible > 0.0 and test.against == 1.0


def test_a_straight_path_has_no_turn_to_test():
    xy = np.column_stack([np.linspace(0.0, 30.0, 31), np.zeros(31)])
    test = turn_test(_one_obstacle(), _full_speed(xy), xy)
    assert test.turning == 0.0 and test.knots == [] and math.isnan(test.inadmissible)


@pytest.mark.parametrize("above", [1.0, 5.0])
def test_a_touched_safe_distance_makes_the_turn_around_it(above):
    """A certain obstacle has no penalty (Q = 0): a dip of the path under it turns by the multiplier of
    its safe distance where the path touches it, and by nothing where the obstacle is far."""
    scene = _one_obstacle().with_(obstacles=(Obstacle((15.0, -0.5 + above), (0.0, 0.0), (0.0, 0.0), id="c"),))
    x = np.arange(0.0, 31.0)
    xy = np.column_stack([x, np.where(x == 15.0, -0.5, 0.0)])
    t = _full_speed(xy)
    test = turn_test(scene, t, xy)
    at_15 = [(theta, ok) for tk, theta, ok in test.knots if abs(tk - t[15]) < 1e-9]
    assert len(at_15) == 1 and at_15[0][0] > 0.0  # a left turn, toward the obstacle above
    assert at_15[0][1] == (above == 1.0)
    if above > 1.0:
        assert test.against == 0.0  # the penalty is flat: nothing pushes either way


def test_the_prose_is_computed_from_the_rows():
    def row(path, relevance, inadmissible, share=0.9, against=1.0, tension=math.nan):
        return {"N": 3, "budget": 1.1, "path": path, "relevance": relevance, "P_c": 0.2, "share": share,
                "turning": 1.0, "inadmissible": inadmissible, "against": against, "tension_positive": tension}

    rows = [row("budget plan", "paper", 0.0, tension=1.0), row("limit", "paper", 0.25, share=1.0),
            row("limit", "track W=2", 0.125, share=1.0),
            row("limit unpolished", "paper", 0.0, share=0.95, against=math.nan),
            row("limit unpolished", "track W=2", 0.5, share=0.95)]
    text = prose({"rows": rows})
    assert "25% with the paper relevance; 12% with the track W=2 relevance" in text
    assert "none of these paths is an optimum" in text
    assert "1 of 1 cases pass it for at least one relevance (N = 3 at +10%)" in text
    assert "95% of the limit's reduction" in text
    assert prose({"rows": []}) == "No paths were tested."


@pytest.mark.slow
def test_a_quick_run_writes_its_section(tmp_path):
    pytest.importorskip("matplotlib")
    from rcs_planner.tools.experiments import main

    assert main(["--out", str(tmp_path), "--quick", "--only", "turns"]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    assert "## 7. " in text and "](figures/turns.png)" in text
    assert (tmp_path / "results" / "turns.csv").is_file()
    import json

    rows = json.loads((tmp_path / "results" / "turns.json").read_text())["rows"]
    plans = [r for r in rows if r["path"] == "budget plan"]
    assert plans and all(r["inadmissible"] == 0.0 and r["tension_positive"] == 1.0 for r in plans)
    assert {r["path"] for r in rows} == {"budget plan", "limit", "limit unpolished"}
    for r in rows:
        assert 0.0 < r["P_c"] < 1.0 and r["share"] <= 1.0 + 1e-12
