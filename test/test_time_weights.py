"""Time-varying obstacle weights (risk.time_weights): their closed forms, their checks, and the fit
that makes a path an RCS optimum (rcs_planner.planning.penalty.fit_time_weights)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from rcs_planner.planning.budget import BudgetResult
from rcs_planner.planning.guesses import path_guess
from rcs_planner.planning.penalty import (
    _FIT_QPS,
    _least_squares_qp,
    fit_time_weights,
    precompensated,
    time_weight,
)
from rcs_planner.planning.planner import PlannerSettings, ScenePlanner, plan_risk
from rcs_planner.planning.scene import SceneError, validate_scene
from rcs_planner.ros.worker import budget_risk
from rcs_planner.tools.experiments.common import scenario


def test_the_weight_is_linear_between_its_times_and_constant_beyond():
    t = ca.SX.sym("t")
    values = [2.0, 4.0, 0.0]
    f = ca.Function("m", [t], [time_weight(t, 1.0, 2.0, values, 3)])
    for at, expected in ((-5.0, 2.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0), (4.5, 1.0), (5.0, 0.0), (9.0, 0.0)):
        assert float(f(at)) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("changes, key", [
    ({"time_weights": ((1.0, 1.0),)}, "risk.time_weights"),  # one row for three obstacles
    ({"time_weights": ((1.0, 1.0), (1.0, 1.0), (1.0,))}, "risk.time_weights"),  # rows of unequal length
    ({"time_weights": ((1.0,), (1.0,), (1.0,))}, "risk.time_weights"),  # fewer than two factors
    ({"time_weights": ((1.0, 1.0), (1.0, -0.5), (1.0, 1.0))}, "risk.time_weights[1][1]"),
    ({"time_weights": ((1.0, 1.0), (1.0, float("nan")), (1.0, 1.0))}, "risk.time_weights[1][1]"),
    ({"time_weight_step": 0.0}, "risk.time_weight_step"),
    ({"time_weight_start": float("inf")}, "risk.time_weight_start"),
])
def test_bad_time_weights_are_refused_by_name(changes, key):
    with pytest.raises(SceneError) as exc:
        validate_scene(scenario("multi_n3").with_risk(**changes))
    assert str(exc.value).startswith(f"{key}: ")


@pytest.fixture(scope="module")
def planner():
    return ScenePlanner(PlannerSettings(max_starts=4, monte_carlo=False))


@pytest.fixture(scope="module")
def bounded(planner):
    """multi_n3 with alpha = 1 and the travel time bounded at +10%, and its plan."""
    base = scenario("multi_n3")
    nominal = planner.plan(base.with_risk(weight=0.0))
    scene = base.with_risk(weight=1.0, travel_time_bound=1.1 * nominal.travel_time)
    plan = planner.plan(scene)
    assert plan.solved
    return scene, plan


def test_weights_of_one_change_nothing_and_a_factor_is_a_weight_squared(planner, bounded):
    scene, plan = bounded
    n = len(scene.obstacles)
    ones = planner.plan(scene.with_risk(time_weights=((1.0,) * 41,) * n, time_weight_step=plan.travel_time / 40))
    np.testing.assert_allclose(ones.positions, plan.positions, atol=1e-9)
    root2 = planner.plan(scene.with_risk(time_weights=((2.0 ** 0.5,) * 3,) * n, time_weight_step=20.0))
    double = planner.plan(scene.with_risk(weight=2.0))
    np.testing.assert_allclose(root2.positions, double.positions, atol=1e-9)


@pytest.mark.parametrize("variant", [{"track_relevance": False},
                                     {"track_relevance": True, "relevance_spread": 0.25, "track_width": 1.25}])
def test_the_fit_to_a_solved_plan_makes_it_again(planner, bounded, variant):
    """A plan solved with constant weights is a KKT point: the fit finds weights for which it is one
    (the residual is nearly 0), and a solve with them from the plan comes back to it."""
    scene, _ = bounded
    scene = scene.with_risk(**variant)
    plan = planner.plan(scene)
    fit = fit_time_weights(scene, plan.t, plan.positions)
    assert fit is not None and fit.residual < 1e-3
    assert len(fit.values) == len(scene.obstacles) and {len(row) for row in fit.values} == {41}
    assert fit.step == pytest.approx(plan.travel_time / 40) and fit.start == 0.0
    assert min(min(row) for row in fit.values) >= 0.0
    again = planner.plan(scene.with_risk(**fit.settings()), guesses=[path_guess(scene, 40, plan.positions[:, :2])])
    assert again.solved
    assert np.max(np.abs(again.positions[:, :2] - plan.positions[:, :2])) < 0.05
    base = scenario("multi_n3")
    assert plan_risk(base, again) == pytest.approx(plan_risk(base, plan), rel=0.01)


def test_precompensation_moves_the_target_by_the_miss_and_keeps_the_ends():
    """A solve that lands c off the inner knots of whatever path it is fitted to is undone in one
    step: the next target, plus c, is the aim; a solve that lands on the aim leaves the target as it is."""
    rng = np.random.default_rng(3)
    aim = np.cumsum(rng.uniform(0.0, 1.0, (41, 2)), axis=0)
    c = np.array([0.3, -0.2])
    target = aim + rng.normal(0.0, 0.1, aim.shape)
    reached = target + c
    reached[[0, -1]] = aim[[0, -1]]
    moved = precompensated(target, aim, reached)
    np.testing.assert_allclose(moved[1:-1] + c, aim[1:-1])
    np.testing.assert_array_equal(moved[[0, -1]], aim[[0, -1]])
    np.testing.assert_allclose(precompensated(moved, aim, aim), np.vstack([aim[:1], moved[1:-1], aim[-1:]]))
    assert not np.shares_memory(moved, target)


def _fit_qp(seed: int = 0, m: int = 40, tensions: int = 12):
    """A QP of the fit's form: a least-squares Hessian of rank below its size, one equality on the
    multipliers' weighted sum and lower bounds, 0 on the weights and positive on the multipliers."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(m // 2, m))
    H = ca.DM(M.T @ M + 1e-6 * np.eye(m))
    sum_mu = np.zeros((1, m))
    sum_mu[0, m - tensions:] = rng.uniform(0.5, 2.0, tensions)
    lower = np.zeros(m)
    lower[m - tensions:] = 0.05
    return H, sum_mu, 5.0, lower


@pytest.mark.parametrize("solver", _FIT_QPS, ids=[name for name, _ in _FIT_QPS])
def test_each_qp_solver_of_the_fit_meets_the_qps_kkt_conditions(solver):
    """Checked independently of the solver: feasibility, and a multiplier of the equality that makes
    the gradient Hx vanish on the free variables and point into the bounds on the active ones."""
    H, sum_mu, total, lower = _fit_qp()
    x = _least_squares_qp(H, sum_mu, total, lower, solvers=(solver,))
    assert x is not None
    a = sum_mu[0]
    assert a @ x == pytest.approx(total, rel=1e-9)
    assert np.all(x >= lower - 1e-9)
    grad = np.asarray(H).dot(x)
    active = x <= lower + 1e-7
    assert 0 < active.sum() < x.size
    lam = float(np.linalg.lstsq(a[~active, None], grad[~active], rcond=None)[0][0])
    scale = np.max(np.abs(grad))
    np.testing.assert_allclose(grad[~active], lam * a[~active], atol=1e-6 * scale)
    assert np.all(grad[active] - lam * a[active] >= -1e-6 * scale)


def test_the_fit_falls_back_to_the_next_qp_solver_and_gives_none_when_all_fail():
    H, sum_mu, total, lower = _fit_qp(1)
    failing = ("daqp", {"daqp": {"iter_limit": 1}})
    assert _least_squares_qp(H, sum_mu, total, lower, solvers=(failing,)) is None
    fallback = _least_squares_qp(H, sum_mu, total, lower, solvers=(failing, _FIT_QPS[-1]))
    alone = _least_squares_qp(H, sum_mu, total, lower, solvers=(_FIT_QPS[-1],))
    assert fallback is not None
    np.testing.assert_array_equal(fallback, alone)


def test_a_path_too_short_or_without_obstacles_has_no_fit(bounded):
    scene, plan = bounded
    assert fit_time_weights(scene.with_(obstacles=()), plan.t, plan.positions) is None
    assert fit_time_weights(scene, plan.t[:2], plan.positions[:2]) is None


def test_the_budget_keeps_the_rows_by_obstacle_id_and_a_warm_resolve_shifts_their_times(bounded):
    scene, plan = bounded
    rows = tuple((float(i), float(i) + 1.0) for i in range(len(scene.obstacles)))
    found = BudgetResult(plan, "solved", 1.0, 30.0, {"kind": "time", "value": 1.1}, 10,
                         obstacle_ids=tuple(o.id for o in scene.obstacles), time_weights=rows,
                         time_weight_start=0.0, time_weight_step=5.0)
    ids = [o.id for o in scene.obstacles]
    assert len(set(ids)) == len(ids) and all(ids)
    later = scene.with_(obstacles=(scene.obstacles[2], scene.obstacles[0],
                                   scene.obstacles[1].__class__(position=(50.0, 5.0), velocity=(0.0, -0.2),
                                                                velocity_variance=(0.0, 0.1), id="new")))
    settings = found.risk_settings(later)
    mean = tuple(float(v) for v in np.mean(rows, axis=0))  # a new obstacle: the mean row
    assert settings["time_weights"] == (rows[2], rows[0], mean)
    assert settings["time_weight_step"] == 5.0
    assert found.report()["time_weights"] == [list(r) for r in rows]

    class Job:  # the fields of a PlanJob that budget_risk reads
        def __init__(self, warm, shift):
            self.scene, self.warm, self.shift = later, warm, shift

    plan.settings["risk"]["time_weight_start"] = 0.0
    moved = budget_risk(found, Job(plan, 2.5))
    assert moved["time_weight_start"] == -2.5
    assert moved["travel_time_bound"] == pytest.approx(plan.travel_time_bound - 2.5)
