"""The RCS core against closed forms, finite differences and independent re-simulation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from core_problems import (
    OBSTACLE,
    OBSTACLE_SPEED,
    RADIUS,
    distance_to_obstacle,
    single_obstacle_problem,
    swing_guesses,
)
from scipy.integrate import solve_ivp

from rcs_planner.core.ocp import FreeTime, OptimalControlProblem
from rcs_planner.core.solver import Guess, RcsSolver, RiskSettings, SolverOptions, Status
from rcs_planner.core.transcription import DirectCollocation, MultipleShooting

# ----------------------------------------------------------------------------- 1. S vs FD


def _pendulum(length: float, damping: float, T: float = 2.0) -> OptimalControlProblem:
    """A damped pendulum with uncertain length and damping, fixed final time."""
    ocp = OptimalControlProblem(final_time=T, name="pendulum")
    th = ocp.state("th")
    om = ocp.state("om")
    u = ocp.control("u", lb=-3.0, ub=3.0)
    ell = ocp.parameter("ell", nominal=length, variance=0.01)
    c = ocp.parameter("c", nominal=damping, variance=0.01)
    ocp.set_der(th, om)
    ocp.set_der(om, -9.81 / ell * ca.sin(th) - c * om * (1 + 0.3 * th**2) + u)
    ocp.set_initial(th, 0.3)
    ocp.set_initial(om, 0.0)
    ocp.add_running_cost(u**2)
    ocp.add_terminal_cost(10 * (th - 1.2) ** 2 + om**2)
    ocp.add_path_constraint(th - 1.5, "th_max")
    return ocp


def _simulate(u: np.ndarray, T: float, ell: float, c: float, t_out: np.ndarray) -> np.ndarray:
    """Independent re-simulation with scipy (piecewise-constant control, tight tolerances)."""
    N = u.size
    edges = np.linspace(0.0, T, N + 1)
    state = np.array([0.3, 0.0])
    out = [state]
    for k in range(N):
        def rhs(_t, s, uk=u[k]):
            return [s[1], -9.81 / ell * np.sin(s[0]) - c * s[1] * (1 + 0.3 * s[0] ** 2) + uk]

        sol = solve_ivp(rhs, (edges[k], edges[k + 1]), state, method="DOP853", rtol=1e-12, atol=1e-13)
        state = sol.y[:, -1]
        out.append(state)
    assert np.allclose(edges, t_out)
    return np.array(out)


def test_state_sensitivity_matches_finite_differences():
    ell, c = 1.0, 0.4
    solver = RcsSolver(_pendulum(ell, c), RiskSettings(mode="doc", weight=0.1), MultipleShooting(50, 4))
    res = solver.solve()
    assert res.status is Status.SOLVED
    assert solver.model.n_sens == 4  # both states depend on both parameters
    u = res.control("u")
    h = 1e-5
    fd = np.zeros_like(res.S)
    for j, (dl, dc) in enumerate(((h, 0.0), (0.0, h))):
        plus = _simulate(u, 2.0, ell + dl, c + dc, res.t)
        minus = _simulate(u, 2.0, ell - dl, c - dc, res.t)
        fd[:, :, j] = (plus - minus) / (2 * h)
    assert np.max(np.abs(fd)) > 0.1  # a non-trivial sensitivity
    rel = np.max(np.abs(res.S - fd)) / np.max(np.abs(fd))
    assert rel < 1e-4


# ----------------------------------------------------------------------------- 2. S_g closed form


def test_constraint_sensitivity_closed_form_along_solution():
    solver = RcsSolver(single_obstacle_problem(obstacle_as_state=True), RiskSettings(mode="rcs", weight=1.0),
                       MultipleShooting(40, 4))
    res = solver.solve(guess=swing_guesses(40, obstacle_state=True))
    assert res.status is Status.SOLVED
    xa, ya, yo = res.state("xa"), res.state("ya"), res.state("yo")
    # the obstacle state follows y_o' = -v_o and its sensitivity is S_yo = -t
    assert np.allclose(yo, OBSTACLE[1] - OBSTACLE_SPEED * res.t, atol=1e-9)
    assert np.allclose(res.S[:, 2, 0], -res.t, atol=1e-9)
    d = np.hypot(xa - OBSTACLE[0], ya - yo)
    closed = -(ya - yo) * res.t / d
    assert np.max(np.abs(closed)) > 1.0
    assert np.allclose(res.S_g[:, 0, 0], closed, rtol=1e-9, atol=1e-9)
    # S_r applies the relevance of the constraint value
    s = 1.0 / (1.0 + np.exp(-np.minimum(res.g[:, 0], 0.0)))
    assert np.allclose(res.S_r[:, 0, 0], s * (1 - s) * closed, rtol=1e-9, atol=1e-12)
    # with the obstacle motion written into g directly, the same S_g comes from dg/dp
    direct = RcsSolver(single_obstacle_problem(), RiskSettings(mode="rcs", weight=1.0), MultipleShooting(40, 4))
    assert direct.model.n_sens == 0
    res2 = direct.solve(guess=swing_guesses(40))
    d2 = distance_to_obstacle(res2)
    closed2 = -(res2.state("ya") - (OBSTACLE[1] - OBSTACLE_SPEED * res2.t)) * res2.t / d2
    assert np.allclose(res2.S_g[:, 0, 0], closed2, rtol=1e-9, atol=1e-9)
    assert res2.T == pytest.approx(res.T, rel=1e-6)


# ----------------------------------------------------------------------------- 3. straight line


@pytest.mark.parametrize("transcription", [MultipleShooting(20, 2), DirectCollocation(20, 3)])
def test_time_optimal_straight_line(transcription):
    ocp = OptimalControlProblem(FreeTime(guess=5.0, lower=0.1, upper=50.0), name="straight")
    x = ocp.state("x")
    y = ocp.state("y")
    th = ocp.control("theta", lb=-np.pi, ub=np.pi)
    v = ocp.control("v", lb=0.0, ub=1.5)
    vo = ocp.parameter("vo", nominal=0.3, variance=0.1)
    ocp.set_der(x, v * ca.cos(th))
    ocp.set_der(y, v * ca.sin(th))
    ocp.set_initial(x, 0.0)
    ocp.set_initial(y, 0.0)
    ocp.add_terminal_cost(ocp.T)
    ocp.add_terminal_constraint(ca.vertcat(x, y) - ca.vertcat(3.0, 4.0))
    # an obstacle far from the straight path
    ocp.add_path_constraint(1.0 - ca.sqrt((x - 20.0) ** 2 + (y + 20.0 - vo * ocp.t) ** 2))
    res = RcsSolver(ocp, RiskSettings(mode="none"), transcription).solve()
    assert res.status is Status.SOLVED
    assert res.T == pytest.approx(5.0 / 1.5, rel=1e-6)
    assert res.penalty_cost == 0.0
    # the path is the straight segment
    assert np.allclose(res.state("y"), 4.0 / 3.0 * res.state("x"), atol=1e-6)


# ----------------------------------------------------------------------------- 4. Fig. 3 trend


def test_single_obstacle_weight_sweep_trend():
    """Raising alpha lengthens the path, lowers the relevant sensitivity and, from alpha = 1 on, keeps away."""
    solver = RcsSolver(single_obstacle_problem(), RiskSettings(mode="rcs"), MultipleShooting(40, 4))
    guesses = swing_guesses(40, sides=(0.0, 1.0, -1.0, 3.0, -3.0))
    rows = []
    for alpha in (0.0, 1.0, 10.0, 100.0):
        res = solver.solve(guess=guesses, weight=alpha)
        assert res.status is Status.SOLVED
        assert res.starts == len(guesses)
        rows.append((alpha, res.T, distance_to_obstacle(res).min(), res.penalty_integral("S_r")))
    T = [r[1] for r in rows]
    dmin = [r[2] for r in rows]
    sr2 = [r[3] for r in rows]
    assert all(b > a for a, b in zip(T, T[1:])), rows
    assert all(b < a for a, b in zip(sr2, sr2[1:])), rows
    # the distance rises from alpha = 1 on; between 0 and 1 it does not: the nominal straight line
    # passes 0.13 m outside the safe distance, while the alpha = 1 optimum (still the near class,
    # cost 11.9 against at least 13.5 for a detour) touches it level with the obstacle, where
    # dg/dv_o = 0
    assert dmin[1] < dmin[2] < dmin[3], rows
    assert min(dmin[2:]) > dmin[0] + 2.0, rows
    # every plan keeps the safe distance
    assert min(dmin) >= RADIUS - 1e-6
    # alpha = 10 from the swung guesses reaches the far local minimum (cost about 15.2)
    res10 = solver.solve(guess=guesses, weight=10.0)
    assert res10.cost == pytest.approx(15.21, abs=0.05)


# ----------------------------------------------------------------------------- 5. warm start


def test_warm_start_takes_fewer_iterations():
    solver = RcsSolver(single_obstacle_problem(), RiskSettings(mode="rcs", weight=10.0), MultipleShooting(40, 4))
    cold = solver.solve(guess=swing_guesses(40, sides=(-3.0,)))
    assert cold.status is Status.SOLVED
    changed = {"start": [0.05, 0.02]}
    cold2 = solver.solve(data=changed, guess=swing_guesses(40, sides=(-3.0,)))
    warm = solver.solve(data=changed, warm_start=cold)
    assert warm.status is Status.SOLVED
    assert warm.iterations < cold2.iterations
    assert warm.T == pytest.approx(cold2.T, rel=1e-5)


def test_warm_start_from_another_problem_starts_from_its_primal_part():
    """A result of a problem with other rows (one more family slot) has multipliers that do not fit:
    its final time, states and controls still start the solve, as the same guess would."""
    from core_problems import family_obstacle_problem, single_obstacle_members

    guesses = swing_guesses(40, sides=(3.0,))
    small = RcsSolver(family_obstacle_problem(1), RiskSettings(weight=1.0), MultipleShooting(40, 4))
    large = RcsSolver(family_obstacle_problem(2), RiskSettings(weight=1.0), MultipleShooting(40, 4))
    members = {"obstacle": single_obstacle_members()}
    other = small.solve(guess=guesses, members=members, data={"start": [0.1, -0.1]})
    assert other.status is Status.SOLVED
    assert other.w.size == large.tp.lbw.size and other.lam_g.size != large.tp.lbg.size
    warm = large.solve(warm_start=other, members=members)
    same_guess = large.solve(guess=Guess(T=other.T, x=other.x, u=other.u), members=members)
    assert warm.status is Status.SOLVED, warm.return_status
    assert warm.T == pytest.approx(same_guess.T, rel=1e-12)
    assert warm.iterations == same_guess.iterations
    assert warm.T == pytest.approx(large.solve(guess=guesses, members=members).T, rel=1e-6)


@pytest.mark.parametrize("transcription", [MultipleShooting(20, 2), DirectCollocation(20, 3)])
def test_time_bounds_bound_the_final_time_variable(transcription):
    """``time_bounds`` replaces the bounds of the decision variable T, wherever the layout put it."""
    solver = RcsSolver(single_obstacle_problem(), RiskSettings(weight=1.0), transcription)
    index = solver.tp.index("T")
    assert index.size == 1
    assert solver.tp.lbw[index] == 1.0 and solver.tp.ubw[index] == 100.0
    res = solver.solve(guess=swing_guesses(20, sides=(3.0,)), time_bounds=(13.0, 13.0))
    assert res.status is Status.SOLVED
    assert res.T == 13.0 and res.w[index] == 13.0
    assert res.t[-1] == pytest.approx(13.0)
    free = solver.solve(guess=swing_guesses(20, sides=(3.0,)))
    assert free.status is Status.SOLVED and free.T < 13.0
    fixed = RcsSolver(_pendulum(1.0, 0.2), RiskSettings(mode="none"), transcription)
    assert "T" not in fixed.tp.variables
    with pytest.raises(KeyError, match="not a decision variable"):
        fixed.tp.index("T")
    with pytest.raises(ValueError, match="fixed final time"):
        fixed.solve(time_bounds=(1.0, 2.0))


# ----------------------------------------------------------------------------- 6. infeasible


def test_infeasible_problem_returns_status():
    ocp = OptimalControlProblem(final_time=2.0, name="too_far")
    x = ocp.state("x", lb=-10.0, ub=10.0)
    u = ocp.control("u", lb=-1.0, ub=1.0)
    ocp.set_der(x, u)
    ocp.set_initial(x, 0.0)
    ocp.add_running_cost(u**2)
    ocp.add_terminal_constraint(x - 5.0)  # unreachable in 2 s at speed 1
    res = RcsSolver(ocp, RiskSettings(mode="none"), MultipleShooting(10, 1),
                    SolverOptions(max_iter=200)).solve()
    assert res.status is Status.INFEASIBLE
    assert not res.success
    assert res.max_violation > 1.0


def test_time_limit_returns_status():
    solver = RcsSolver(single_obstacle_problem(), RiskSettings(weight=10.0), MultipleShooting(40, 4),
                       SolverOptions(max_time_s=1e-6))
    res = solver.solve(guess=swing_guesses(40, sides=(0.0,)))
    assert res.status is Status.TIME_LIMIT


def test_iteration_limit_returns_status():
    solver = RcsSolver(single_obstacle_problem(), RiskSettings(weight=10.0), MultipleShooting(40, 4),
                       SolverOptions(max_iter=2))
    res = solver.solve(guess=swing_guesses(40, sides=(0.0,)))
    assert res.status is Status.ITERATION_LIMIT
    assert res.iterations == 2


# ----------------------------------------------------------------------------- 7. transcriptions agree


def test_transcriptions_agree_on_final_time():
    guesses = swing_guesses(40)
    ms = RcsSolver(single_obstacle_problem(), RiskSettings(weight=10.0), MultipleShooting(40, 4)).solve(guess=guesses)
    dc = RcsSolver(single_obstacle_problem(), RiskSettings(weight=10.0), DirectCollocation(40, 3)).solve(guess=guesses)
    assert ms.status is Status.SOLVED and dc.status is Status.SOLVED
    assert dc.T == pytest.approx(ms.T, rel=1e-3)


# ----------------------------------------------------------------------------- dense path constraints


def _corner_problem(intervals: int, substeps: int) -> RcsSolver:
    """Go from (0,0) to (10,0) past a static unit disc at (5,0) with few intervals."""
    ocp = OptimalControlProblem(FreeTime(guess=12.0, lower=1.0, upper=50.0), name="corner")
    x = ocp.state("x")
    y = ocp.state("y")
    th = ocp.control("theta", lb=-np.pi, ub=np.pi)
    ocp.set_der(x, ca.cos(th))
    ocp.set_der(y, ca.sin(th))
    ocp.set_initial(x, 0.0)
    ocp.set_initial(y, 0.0)
    ocp.add_terminal_cost(ocp.T)
    ocp.add_terminal_constraint(ca.vertcat(x, y) - ca.vertcat(10.0, 0.0))
    ocp.add_path_constraint(1.0 - ca.sqrt((x - 5.0) ** 2 + y**2))
    return RcsSolver(ocp, RiskSettings(mode="none"), MultipleShooting(intervals, substeps))


def _fine_clearance(res) -> float:
    """Distance to the disc minus its radius, minimised over a fine re-simulation of the controls."""
    n = res.u.shape[0]
    h = res.T / n
    t = np.linspace(0.0, res.T, 6001)
    k = np.minimum((t / h).astype(int), n - 1)
    th = res.control("theta")
    # constant heading on each interval: the motion is exactly linear
    xs = res.state("x")[k] + np.cos(th[k]) * (t - k * h)
    ys = res.state("y")[k] + np.sin(th[k]) * (t - k * h)
    return float(np.min(np.hypot(xs - 5.0, ys)) - 1.0)


def test_constraints_hold_between_knots():
    straight = Guess(T=10.0, x=np.column_stack([np.linspace(0, 10, 4), np.zeros(4)]), u=np.zeros((3, 1)))
    knots_only = _corner_problem(3, 1).solve(guess=straight)
    swung = Guess(T=11.0, x=np.column_stack([np.linspace(0, 10, 4), [0, 1.5, 1.5, 0]]), u=np.zeros((3, 1)))
    dense = _corner_problem(3, 8).solve(guess=swung)
    assert knots_only.status is Status.SOLVED and dense.status is Status.SOLVED
    # constrained at the knots only, the plan meets g <= 0 there but drives through the disc
    assert np.max(knots_only.g) <= 1e-6
    assert knots_only.T == pytest.approx(10.0, rel=1e-6)
    assert _fine_clearance(knots_only) < -0.9
    # constrained at every sub-step, it keeps the safe distance everywhere within 1 %
    assert _fine_clearance(dense) > -0.01
    assert dense.T > 10.0


# ----------------------------------------------------------------------------- misc behaviour


def test_penalty_modes_and_variance_scaling():
    ocp = single_obstacle_problem()
    guesses = swing_guesses(40, sides=(0.0,))
    base = RcsSolver(ocp, RiskSettings(mode="none"), MultipleShooting(40, 4)).solve(guess=guesses)
    assert base.penalty_cost == 0.0
    # at the same trajectory the penalties are alpha times the Simpson integrals of the targets
    for mode, target in (("rcs", "S_r"), ("constraint_sensitivity", "S_g")):
        solver = RcsSolver(single_obstacle_problem(), RiskSettings(mode=mode, weight=2.0), MultipleShooting(40, 4),
                           SolverOptions(max_iter=1))
        P = solver.parameters(weight=2.0)
        w0 = solver.pack_guess(Guess(T=base.T, x=base.x, u=base.u), P)
        out = solver.tp.outputs(w0, P)
        approx = 2.0 * base.penalty_integral(target)
        assert float(out[4]) == pytest.approx(approx, rel=2e-2)
        Pv = RcsSolver(single_obstacle_problem(), RiskSettings(mode=mode, weight=2.0, q_scaling="variance"),
                       MultipleShooting(40, 4)).parameters()
        assert Pv[-1] == pytest.approx(0.1)
    # DOC penalises S, which is zero for the agent: no change from the nominal plan
    doc = RcsSolver(single_obstacle_problem(), RiskSettings(mode="doc", weight=10.0), MultipleShooting(40, 4))
    assert doc.model.n_sens == 0
    res = doc.solve(guess=guesses)
    assert res.T == pytest.approx(base.T, rel=1e-6)


def test_ipopt_is_silent(capfd):
    RcsSolver(single_obstacle_problem(), RiskSettings(weight=1.0), MultipleShooting(10, 2)).solve()
    out, err = capfd.readouterr()
    assert "Ipopt" not in out and "EXIT" not in out and out.strip() == ""


def _simulate_chain(u: np.ndarray, T: float, p0: float) -> np.ndarray:
    """Independent re-simulation of a' = p0 a + u, b' = a, c' = u from (1, 1, 1) with scipy."""
    edges = np.linspace(0.0, T, u.size + 1)
    state = np.ones(3)
    out = [state]
    for k in range(u.size):
        def rhs(_t, s, uk=u[k]):
            return [p0 * s[0] + uk, s[0], uk]

        state = solve_ivp(rhs, (edges[k], edges[k + 1]), state, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        out.append(state)
    return np.array(out)


def test_sensitivity_pruning_keeps_only_reachable_entries():
    ocp = OptimalControlProblem(final_time=1.0)
    a = ocp.state("a")
    b = ocp.state("b")
    c = ocp.state("c")
    u = ocp.control("u")
    p = ocp.parameter("p", nominal=[1.0, 2.0])
    ocp.set_der(a, p[0] * a + u)  # depends on p0
    ocp.set_der(b, a)  # through a
    ocp.set_der(c, u)  # never
    for s in (a, b, c):
        ocp.set_initial(s, 1.0)
    ocp.add_running_cost(u**2 + p[1] * 0)
    solver = RcsSolver(ocp, RiskSettings(mode="doc", weight=1.0), MultipleShooting(10, 2))
    sp = solver.model.sparsity
    dense = np.array(ca.DM(sp, 1).full())
    assert dense.tolist() == [[1, 0], [1, 0], [0, 0]]
    res = solver.solve()
    assert res.S.shape == (11, 3, 2)
    assert np.allclose(res.S[:, 2, :], 0.0) and np.allclose(res.S[:, :, 1], 0.0)
    # S_a solves S' = p S + a with S(0) = 0 under the optimal control (and S_b' = S_a): against central
    # differences of an independent re-simulation with the solved controls and a perturbed p[0]
    h = 1e-5
    u_opt = res.control("u")
    fd = (_simulate_chain(u_opt, res.T, 1.0 + h) - _simulate_chain(u_opt, res.T, 1.0 - h)) / (2 * h)
    assert np.allclose(_simulate_chain(u_opt, res.T, 1.0), res.x, atol=1e-6)
    assert np.max(np.abs(fd[:, 0])) > 1.0 and np.max(np.abs(fd[:, 1])) > 0.5
    assert np.max(np.abs(res.S[:, :, 0] - fd)) < 1e-5 * np.max(np.abs(fd))


# ----------------------------------------------------------------------------- bad descriptions


def test_bad_descriptions_name_the_field():
    ocp = OptimalControlProblem(final_time=1.0)
    x = ocp.state("x", size=2)
    with pytest.raises(ValueError, match="set_der\\(x\\)"):
        ocp.set_der(x, ca.SX.sym("q", 3))
    with pytest.raises(ValueError, match="state x.lb"):
        ocp.set_bounds("x", lb=[0.0, float("nan")])
    with pytest.raises(ValueError, match="unknown state/control 'nope'"):
        ocp.set_bounds("nope", 0.0, 1.0)
    with pytest.raises(ValueError, match="already used"):
        ocp.state("x")
    with pytest.raises(ValueError, match="parameter k.variance"):
        ocp.parameter("k", nominal=1.0, variance=-1.0)
    with pytest.raises(ValueError, match="final_time"):
        OptimalControlProblem(final_time=float("nan"))
    with pytest.raises(ValueError, match="final_time"):
        FreeTime(guess=1.0, lower=2.0, upper=3.0)
    u = ocp.control("u")
    stray = ca.SX.sym("stray")
    ocp.set_der(x, ca.vertcat(u, stray))
    ocp.set_initial(x, [0.0, 0.0])
    with pytest.raises(ValueError, match="dynamics: depends on undeclared symbol"):
        ocp.finalize()
    ocp.set_der(x, ca.vertcat(u, 0.0))
    ocp.add_path_constraint(u - 1.0)
    with pytest.raises(ValueError, match="path constraint: may not depend on"):
        ocp.finalize()


def test_bad_solve_data_names_the_key():
    solver = RcsSolver(single_obstacle_problem(), RiskSettings(weight=1.0), MultipleShooting(10, 2))
    with pytest.raises(ValueError, match="unknown name"):
        solver.solve(data={"goall": [1.0, 2.0]})
    with pytest.raises(ValueError, match="data goal: expected 2"):
        solver.solve(data={"goal": [1.0]})
    with pytest.raises(ValueError, match="data goal: values must be finite"):
        solver.solve(data={"goal": [1.0, float("inf")]})
    with pytest.raises(ValueError, match="risk.weight"):
        solver.solve(weight=-1.0)
    with pytest.raises(ValueError, match="nominal: unknown parameter"):
        solver.solve(nominal={"v0": 1.0})
    with pytest.raises(ValueError, match="risk.mode"):
        RiskSettings(mode="fancy")
    with pytest.raises(ValueError, match="risk.relevance"):
        RiskSettings(relevance="sigmoid")


def _oscillator(from_function: bool) -> OptimalControlProblem:
    """x'' = -p x + u with uncertain p, its dynamics given by a CasADi Function or by set_der."""
    ocp = OptimalControlProblem(final_time=1.0)
    x = ocp.state("x", size=2)
    u = ocp.control("u")
    p = ocp.parameter("p", nominal=0.5)
    if from_function:
        xs, us, ps, ts = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p"), ca.SX.sym("t")
        ocp.set_dynamics(ca.Function("f", [xs, us, ps, ts], [ca.vertcat(xs[1], -ps * xs[0] + us)]))
    else:
        ocp.set_der(x, ca.vertcat(x[1], -p * x[0] + u))
    ocp.set_initial(x, [1.0, 0.0])
    ocp.add_running_cost(u**2 + ca.sumsqr(x))
    return ocp


def test_set_dynamics_from_function_matches_set_der():
    by_function, by_der = _oscillator(True), _oscillator(False)
    # the same right-hand side f(x, u, p, t, d) at random points ...
    f_function, f_der = by_function.finalize().f, by_der.finalize().f
    rng = np.random.default_rng(1)
    for _ in range(5):
        args = [rng.normal(size=2), rng.normal(), rng.normal(), rng.normal(), np.zeros(0)]
        assert np.allclose(np.asarray(f_function(*args)), np.asarray(f_der(*args)), rtol=1e-14, atol=1e-14)
    # ... and the same solution, sensitivities included
    a = RcsSolver(by_function, RiskSettings(mode="doc", weight=1.0), MultipleShooting(10, 2)).solve()
    b = RcsSolver(by_der, RiskSettings(mode="doc", weight=1.0), MultipleShooting(10, 2)).solve()
    assert a.status is Status.SOLVED and b.status is Status.SOLVED
    assert a.cost == pytest.approx(b.cost, rel=1e-12)
    assert np.allclose(a.x, b.x, atol=1e-10) and np.allclose(a.u, b.u, atol=1e-10)
    assert np.max(np.abs(b.S)) > 0.1 and np.allclose(a.S, b.S, atol=1e-10)
    xs = ca.SX.sym("x", 2)
    with pytest.raises(ValueError, match="set_dynamics"):
        by_function.set_dynamics(ca.Function("g", [xs], [xs]))


# ----------------------------------------------------------------------------- families


@pytest.mark.parametrize("count", [1, 3])
def test_family_member_matches_the_plain_constraint(count):
    """One active member of a family of ``count`` slots gives the plain problem's optimum."""
    from core_problems import family_obstacle_problem, single_obstacle_members

    guesses = swing_guesses(40, sides=(3.0,))
    plain = RcsSolver(single_obstacle_problem(), RiskSettings(weight=1.0), MultipleShooting(40, 4)).solve(guess=guesses)
    solver = RcsSolver(family_obstacle_problem(count), RiskSettings(weight=1.0), MultipleShooting(40, 4))
    res = solver.solve(guess=guesses, members={"obstacle": single_obstacle_members()})
    assert res.status is Status.SOLVED and plain.status is Status.SOLVED
    assert res.T == pytest.approx(plain.T, rel=1e-6)
    assert res.penalty_cost == pytest.approx(plain.penalty_cost, rel=1e-6)
    # the certain x speed has weight 0 and no S_r column; inactive members have no rows
    assert res.penalty_integral("S_r") == pytest.approx(plain.penalty_integral("S_r"), rel=1e-6)
    assert res.S_r.shape == (41, count, 2 * count)
    assert np.all(res.g[:, 1:] == -1.0)


def test_a_member_weight_scales_that_members_penalty():
    """A member's weight multiplies its penalty weights: weight 3 at alpha 1 is the problem at alpha 3,
    and one weighted member among two identical ones moves the optimum and its penalty."""
    from core_problems import family_obstacle_problem, single_obstacle_members

    guesses = swing_guesses(40, sides=(3.0,))
    solver = RcsSolver(family_obstacle_problem(2), RiskSettings(weight=1.0), MultipleShooting(40, 4))
    weighted = single_obstacle_members()
    weighted.weight = np.array([3.0])
    a = solver.solve(guess=guesses, members={"obstacle": weighted})
    b = solver.solve(guess=guesses, members={"obstacle": single_obstacle_members()}, weight=3.0)
    assert a.status is Status.SOLVED and b.status is Status.SOLVED
    assert a.T == pytest.approx(b.T, rel=1e-6)
    assert a.penalty_cost == pytest.approx(b.penalty_cost, rel=1e-6)
    # parameters: the member rows carry q * weight
    p_weighted = solver.parameters(members={"obstacle": weighted})
    p_plain = solver.parameters(members={"obstacle": single_obstacle_members()})
    changed = np.nonzero(p_weighted != p_plain)[0]
    assert changed.size == 1 and p_weighted[changed[0]] == 3.0 * p_plain[changed[0]]


def test_bad_member_values_name_the_key():
    from core_problems import family_obstacle_problem, single_obstacle_members

    solver = RcsSolver(family_obstacle_problem(2), RiskSettings(weight=1.0), MultipleShooting(10, 2))
    with pytest.raises(ValueError, match="3 members given, the problem has 2 slots"):
        solver.parameters(members={"obstacle": single_obstacle_members(3)})
    bad = single_obstacle_members()
    bad.data["radius"] = [float("nan")]
    with pytest.raises(ValueError, match="members.obstacle.data.radius: values must be finite"):
        solver.parameters(members={"obstacle": bad})
    bad = single_obstacle_members()
    del bad.nominal["velocity"]
    with pytest.raises(ValueError, match="members.obstacle.nominal.velocity: missing"):
        solver.parameters(members={"obstacle": bad})
    with pytest.raises(ValueError, match="members: unknown famil"):
        solver.parameters(members={"agents": single_obstacle_members()})
    for weight, match in (([-1.0], "values must be finite and non-negative"), ([1.0, 2.0], "one row per member")):
        bad = single_obstacle_members()
        bad.weight = np.array(weight)
        with pytest.raises(ValueError, match=match):
            solver.parameters(members={"obstacle": bad})
    with pytest.raises(ValueError, match="count must be an integer"):
        OptimalControlProblem(final_time=1.0).family("f", -1)


# ----------------------------------------------------------------------------- the SQP solver


@pytest.mark.parametrize("weight", [0.0, 1.0, 10.0])
def test_sqp_agrees_with_ipopt_with_state_sensitivity(weight):
    """The obstacle as a state: S' = A S + B is integrated, and both solvers reach one optimum."""
    from rcs_planner.core.sqp import SqpSolver

    guesses = swing_guesses(40, sides=(3.0,), obstacle_state=True)
    ipopt = RcsSolver(single_obstacle_problem(True), RiskSettings(weight=weight), MultipleShooting(40, 4))
    sqp = SqpSolver(single_obstacle_problem(True), RiskSettings(weight=weight), MultipleShooting(40, 4))
    a, b = ipopt.solve(guess=guesses), sqp.solve(guess=guesses)
    assert a.status is Status.SOLVED and b.status is Status.SOLVED
    assert b.T == pytest.approx(a.T, rel=1e-6)
    assert b.cost == pytest.approx(a.cost, rel=1e-6)
    assert np.max(np.abs(b.S_r - a.S_r)) < 1e-5
    assert b.max_violation < 1e-6


@pytest.mark.parametrize("mode", ["rcs", "doc", "constraint_sensitivity", "none"])
def test_sqp_agrees_with_ipopt_on_fixed_time_problem(mode):
    """Fixed final time, running and terminal costs, a state constraint, two parameters in f."""
    from rcs_planner.core.sqp import SqpSolver

    a = RcsSolver(_pendulum(1.0, 0.2), RiskSettings(mode=mode, weight=1.0), MultipleShooting(20, 4)).solve()
    b = SqpSolver(_pendulum(1.0, 0.2), RiskSettings(mode=mode, weight=1.0), MultipleShooting(20, 4)).solve()
    assert a.status is Status.SOLVED and b.status is Status.SOLVED
    assert b.cost == pytest.approx(a.cost, rel=1e-7)
    assert np.max(np.abs(b.x - a.x)) < 1e-6


def test_sqp_padded_family_is_the_exact_problem():
    """Inactive members cost nothing and change nothing: 1 of 1 and 1 of 20 slots agree exactly."""
    from core_problems import family_obstacle_problem, single_obstacle_members

    from rcs_planner.core.sqp import SqpSolver

    guesses = swing_guesses(40, sides=(3.0,))
    exact = SqpSolver(family_obstacle_problem(1), RiskSettings(weight=1.0), MultipleShooting(40, 4))
    padded = SqpSolver(family_obstacle_problem(20), RiskSettings(weight=1.0), MultipleShooting(40, 4))
    a = exact.solve(guess=guesses, members={"obstacle": single_obstacle_members()})
    b = padded.solve(guess=guesses, members={"obstacle": single_obstacle_members()})
    assert a.status is Status.SOLVED and b.status is Status.SOLVED
    assert b.T == pytest.approx(a.T, rel=1e-12)
    assert b.iterations == a.iterations
    assert b.S_r.shape == (41, 20, 40) and np.all(b.S_r[:, 1:] == 0.0)
    plain = single_obstacle_problem()
    reference = RcsSolver(plain, RiskSettings(weight=1.0), MultipleShooting(40, 4)).solve(guess=guesses)
    assert b.T == pytest.approx(reference.T, rel=1e-6)


def test_sqp_warm_start_takes_fewer_iterations():
    from rcs_planner.core.sqp import SqpSolver

    solver = SqpSolver(single_obstacle_problem(), RiskSettings(weight=10.0), MultipleShooting(40, 4))
    cold = solver.solve(guess=swing_guesses(40, sides=(-3.0,)))
    changed = {"vo": 0.27}  # a new estimate of the obstacle's speed
    cold2 = solver.solve(nominal=changed, guess=swing_guesses(40, sides=(-3.0,)))
    warm = solver.solve(nominal=changed, warm_start=cold)
    assert cold.success and cold2.success and warm.success
    assert warm.T == pytest.approx(cold2.T, rel=1e-6)
    assert warm.iterations < cold2.iterations


def test_sqp_needs_multiple_shooting_and_reports_infeasible_start():
    from rcs_planner.core.sqp import SqpSolver

    with pytest.raises(ValueError, match="MultipleShooting"):
        SqpSolver(single_obstacle_problem(), RiskSettings(), DirectCollocation(10, 3))
    solver = SqpSolver(single_obstacle_problem(), RiskSettings(weight=1.0), MultipleShooting(10, 2))
    res = solver.solve(data={"start": [5.0, 2.0]})  # the start is the obstacle's centre
    assert res.status is Status.INFEASIBLE


# ----------------------------------------------------------------------------- relevance weights


def _logistic_derivative(g: np.ndarray) -> np.ndarray:
    s = 1.0 / (1.0 + np.exp(-np.minimum(g, 0.0)))
    return s * (1.0 - s)


@pytest.mark.parametrize("method", ["ipopt", "sqp"])
def test_a_relevance_weight_multiplies_the_relevance(method):
    """S_r = diag(w rho(g)) S_g with a state-dependent w, for a problem's row and a family member's,
    with both solvers; the plan differs from the unweighted one."""
    from core_problems import family_obstacle_problem, single_obstacle_members

    from rcs_planner.core.sqp import SqpSolver

    def w(xa):
        return 1.0 + 0.1 * xa

    solver_of = SqpSolver if method == "sqp" else RcsSolver
    settings, tr = RiskSettings(weight=1.0), MultipleShooting(40, 4)
    guesses = swing_guesses(40, sides=(3.0,))
    plain = solver_of(single_obstacle_problem(), settings, tr).solve(guess=guesses)
    res = solver_of(single_obstacle_problem(relevance_weight=lambda xa, ya, t: w(xa)), settings, tr).solve(
        guess=guesses)
    assert plain.status is Status.SOLVED and res.status is Status.SOLVED
    expected = w(res.state("xa")) * _logistic_derivative(res.g[:, 0]) * res.S_g[:, 0, 0]
    assert np.max(np.abs(expected)) > 1e-3
    assert np.allclose(res.S_r[:, 0, 0], expected, rtol=1e-9, atol=1e-12)
    assert abs(res.T - plain.T) > 1e-4
    fam = solver_of(family_obstacle_problem(2, relevance_weight=lambda xa, ya, c, t: w(xa)), settings, tr).solve(
        guess=guesses, members={"obstacle": single_obstacle_members()})
    assert fam.status is Status.SOLVED
    assert fam.T == pytest.approx(res.T, rel=1e-6)
    # the member's rows (the first slot; the second is inactive, g = -1 and S_g = 0)
    expected = w(fam.state("xa"))[:, None] * _logistic_derivative(fam.g[:, :1]) * fam.S_g[:, 0, :]
    assert np.allclose(fam.S_r[:, 0, :], expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("method", ["ipopt", "sqp"])
def test_a_relevance_scale_divides_the_constraint_inside_the_relevance(method):
    """S_r = diag(w rho(g / s)) S_g with a time-dependent s, for a problem's row and a family
    member's, with both solvers; the plan differs from the unscaled one, and a scale of 1 is none."""
    from core_problems import family_obstacle_problem, single_obstacle_members

    from rcs_planner.core.sqp import SqpSolver

    def w(xa):
        return 1.0 + 0.1 * xa

    def s(t):
        return 1.0 + 0.2 * t

    solver_of = SqpSolver if method == "sqp" else RcsSolver
    settings, tr = RiskSettings(weight=1.0), MultipleShooting(40, 4)
    guesses = swing_guesses(40, sides=(3.0,))
    plain = solver_of(single_obstacle_problem(relevance_weight=lambda xa, ya, t: w(xa)), settings, tr).solve(
        guess=guesses)
    res = solver_of(single_obstacle_problem(relevance_weight=lambda xa, ya, t: w(xa),
                                            relevance_scale=lambda xa, ya, t: s(t)), settings, tr).solve(guess=guesses)
    assert plain.status is Status.SOLVED and res.status is Status.SOLVED
    expected = w(res.state("xa")) * _logistic_derivative(res.g[:, 0] / s(res.t)) * res.S_g[:, 0, 0]
    assert np.max(np.abs(expected)) > 1e-3
    assert np.allclose(res.S_r[:, 0, 0], expected, rtol=1e-9, atol=1e-12)
    # the constraint itself is not scaled
    assert np.allclose(res.g[:, 0], RADIUS - distance_to_obstacle(res), atol=1e-9)
    assert abs(res.T - plain.T) > 1e-4
    fam = solver_of(family_obstacle_problem(2, relevance_weight=lambda xa, ya, c, t: w(xa),
                                            relevance_scale=lambda xa, ya, c, t: s(t)), settings, tr).solve(
        guess=guesses, members={"obstacle": single_obstacle_members()})
    assert fam.status is Status.SOLVED
    assert fam.T == pytest.approx(res.T, rel=1e-6)
    expected = (w(fam.state("xa")) * _logistic_derivative(fam.g[:, 0] / s(fam.t)))[:, None] * fam.S_g[:, 0, :]
    assert np.allclose(fam.S_r[:, 0, :], expected, rtol=1e-9, atol=1e-12)
    assert single_obstacle_problem(relevance_scale=lambda xa, ya, t: 1.0).finalize().s is None
    assert family_obstacle_problem(1, relevance_scale=lambda xa, ya, c, t: 1.0).finalize().families[0].s is None
    with pytest.raises(ValueError, match="relevance_scale"):
        single_obstacle_problem(relevance_scale=lambda xa, ya, t: ca.vertcat(1.0, 2.0))


def test_a_constant_relevance_weight_is_the_weight_squared():
    """A constant relevance weight c scales S_r by c, so the penalty by c^2: c = 2 at alpha 1 is the
    problem at alpha 4; c = 1 is no weight at all."""
    guesses = swing_guesses(40, sides=(3.0,))
    tr = MultipleShooting(40, 4)
    doubled = RcsSolver(single_obstacle_problem(relevance_weight=lambda xa, ya, t: 2.0), RiskSettings(weight=1.0),
                        tr).solve(guess=guesses)
    heavier = RcsSolver(single_obstacle_problem(), RiskSettings(weight=4.0), tr).solve(guess=guesses)
    assert doubled.status is Status.SOLVED and heavier.status is Status.SOLVED
    assert doubled.T == pytest.approx(heavier.T, rel=1e-6)
    assert doubled.penalty_cost == pytest.approx(heavier.penalty_cost, rel=1e-6)
    assert single_obstacle_problem(relevance_weight=lambda xa, ya, t: 1.0).finalize().w is None
    assert single_obstacle_problem(relevance_weight=lambda xa, ya, t: 2.0).finalize().w is not None


def test_bad_relevance_weights_name_the_field():
    ocp = OptimalControlProblem(final_time=1.0)
    x = ocp.state("x")
    u = ocp.control("u")
    ocp.set_der(x, u)
    ocp.set_initial(x, 0.0)
    with pytest.raises(ValueError, match=r"add_path_constraint\(g\): relevance_weight: expected one row or one "
                                         r"per constraint row \(2\), got 3"):
        ocp.add_path_constraint(ca.vertcat(x - 1.0, -x - 1.0), "g", relevance_weight=ca.vertcat(1.0, 2.0, 3.0))
    ocp.add_path_constraint(x - 1.0, "g", relevance_weight=1.0 + u**2)
    with pytest.raises(ValueError, match="relevance weight: may not depend on"):
        ocp.finalize()
    fam = OptimalControlProblem(final_time=1.0)
    y = fam.state("y")
    fam.set_der(y, 1.0)
    fam.set_initial(y, 0.0)
    members = fam.family("m", 2)
    with pytest.raises(ValueError, match=r"family m: add_path_constraint: relevance_weight: expected one row or "
                                         r"one per constraint row \(1\), got 2"):
        members.add_path_constraint(y - members.data("c"), relevance_weight=ca.vertcat(y, y))
