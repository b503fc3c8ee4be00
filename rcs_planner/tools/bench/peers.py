"""Peer formulations of the planner's NLP, for the benchmark (:mod:`rcs_planner.tools.bench`, section ``peers``).

Each peer solves the same optimal control problem on the same discretisation as
:class:`~rcs_planner.planning.planner.ScenePlanner` with the ``multiple_shooting`` transcription,
written independently from the math rather than through :mod:`rcs_planner.core.transcription`:

- free final time T, piecewise-constant unicycle controls (heading theta in [-2 pi, 2 pi],
  speed fraction s in [0, 1]) on ``intervals`` equal intervals, x' = v_max s cos(theta),
  y' = v_max s sin(theta);
- ``substeps`` RK4 steps per interval, the collision constraints
  g_i = r_i^lambda - d_i^lambda <= 0 (d_i the distance to the nominal centre
  o_i(0) + v_i t, plus 1e-12 under the root) at t = 0 and at the end of every sub-step;
- the terminal condition x(T) = goal and the cost T + integral of the relevant constraint
  sensitivity penalty alpha * sum_ij (rho(g_i) dg_i/dp_j)^2, with p the velocity components
  that have a non-zero variance and the integral taken by the composite Simpson rule on the
  sub-step points of each interval (``substeps`` must be even).

The agent's dynamics do not depend on the obstacles' speeds, so the state sensitivity
dx/dp is zero and the constraint sensitivity is just dg/dp; the planner's core finds the same
structurally (it adds no sensitivity states for these problems).

The peers:

- :func:`solve_opti`: the CasADi ``Opti`` model a user would write: MX expressions (no
  expansion to SX), direct multiple shooting with the states at the knots as variables, dg/dp
  from ``casadi.jacobian`` on MX, rebuilt on every call, Ipopt with the planner's options;
- :func:`solve_slsqp`: scipy's SLSQP on single shooting (decision variables T and the
  controls; the states follow by simulation), as Python MPC planners commonly do, with
  either finite-difference gradients (``gradients="fd"``, scipy's ``2-point`` scheme on a
  vectorised numpy model) or exact gradients from CasADi-generated functions
  (``gradients="casadi"``).

Every peer starts from a given :class:`~rcs_planner.core.solver.Guess`, has a wall-time cap and
never raises on solver failure: the :class:`PeerResult` says what happened.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass

import casadi as ca
import numpy as np

from rcs_planner.core.relevance import check_relevance, relevance
from rcs_planner.core.solver import Guess, ipopt_status
from rcs_planner.planning.planner import time_bounds as planner_time_bounds
from rcs_planner.planning.scene import Scene

__all__ = ["PEERS", "PeerProblem", "PeerResult", "simpson_weights", "solve_opti", "solve_peer", "solve_slsqp"]

#: heading bounds of the planner's unicycle model
HEADING_BOUND = 2.0 * math.pi
#: offset under the square root of the distance, as in the planner
_DIST_EPS = 1e-12


# ----------------------------------------------------------------------------- the problem
@dataclass(frozen=True)
class PeerProblem:
    """The benchmark NLP in plain numbers: one unicycle agent, n constant-velocity discs."""

    start: np.ndarray
    goal: np.ndarray
    max_speed: float
    positions: np.ndarray
    velocities: np.ndarray
    uncertain: np.ndarray
    radii: np.ndarray
    weight: float
    relevance: str
    constraint_power: float
    intervals: int
    substeps: int
    time_bounds: tuple[float, float]

    @classmethod
    def from_scene(cls, scene: Scene, intervals: int = 40, substeps: int = 4,
                   time_bounds: tuple[float, float] | None = None) -> PeerProblem:
        """The NLP of ``scene`` (unicycle, ``rcs`` penalty, distance constraints).

        ``time_bounds`` defaults to the planner's rule: [0.999 straight time, max(10, 20 straight time)].
        Raises ValueError for scenes the peers do not model.
        """
        if scene.agent.model != "unicycle":
            raise ValueError(f"agent.model: the peers model the unicycle only, got {scene.agent.model!r}")
        if scene.risk.mode != "rcs":
            raise ValueError(f"risk.mode: the peers model the rcs penalty only, got {scene.risk.mode!r}")
        if any(o.track_half_width is not None for o in scene.obstacles):
            raise ValueError("obstacles: the peers model distance constraints only (no track_half_width)")
        if not isinstance(substeps, int) or substeps < 2 or substeps % 2:
            raise ValueError(f"substeps: the Simpson rule needs an even number >= 2, got {substeps!r}")
        if not isinstance(intervals, int) or intervals < 2:
            raise ValueError(f"intervals: must be an integer >= 2, got {intervals!r}")
        check_relevance(scene.risk.relevance, "risk.relevance")
        ag = scene.agent
        start = np.asarray(ag.start, dtype=float)
        goal = np.asarray(ag.goal, dtype=float)
        if time_bounds is None:
            time_bounds = planner_time_bounds(scene)
        obs = scene.obstacles
        return cls(
            start=start,
            goal=goal,
            max_speed=float(ag.max_speed),
            positions=np.array([o.position for o in obs], dtype=float).reshape(-1, 2),
            velocities=np.array([o.velocity for o in obs], dtype=float).reshape(-1, 2),
            uncertain=np.array([o.velocity_variance for o in obs], dtype=float).reshape(-1, 2) > 0.0,
            radii=np.array([scene.safe_distance_of(o) for o in obs], dtype=float),
            weight=float(scene.risk.weight),
            relevance=scene.risk.relevance,
            constraint_power=float(scene.risk.constraint_power),
            intervals=intervals,
            substeps=substeps,
            time_bounds=(float(time_bounds[0]), float(time_bounds[1])),
        )

    @property
    def n_obstacles(self) -> int:
        """Number of obstacles."""
        return int(self.radii.size)

    @property
    def n_parameters(self) -> int:
        """Number of uncertain parameters (velocity components with a variance)."""
        return int(np.count_nonzero(self.uncertain))

    def parameter_index(self) -> list[tuple[int, int]]:
        """(obstacle, component) of each uncertain parameter, in the planner's order."""
        return [(i, j) for i in range(self.n_obstacles) for j in range(2) if self.uncertain[i, j]]

    def clipped_guess(self, guess: Guess) -> tuple[float, np.ndarray, np.ndarray]:
        """(T, x (N + 1, 2), u (N, 2)) of ``guess`` clipped to the bounds, as the planner does."""
        N = self.intervals
        T = float(np.clip(guess.T, *self.time_bounds))
        x = np.asarray(guess.x, dtype=float).reshape(N + 1, 2)
        u = np.asarray(guess.u, dtype=float).reshape(N, 2).copy()
        u[:, 0] = np.clip(u[:, 0], -HEADING_BOUND, HEADING_BOUND)
        u[:, 1] = np.clip(u[:, 1], 0.0, 1.0)
        return T, x, u


@dataclass
class PeerResult:
    """The outcome of one peer solve (times in seconds)."""

    name: str
    status: str
    T: float
    x: np.ndarray | None
    u: np.ndarray | None
    iterations: int
    #: building the model (the whole Python/CasADi construction before the solver runs)
    build_time: float
    #: the solver call (for Opti this includes CasADi's creation of the Ipopt instance)
    solve_time: float
    message: str = ""
    max_violation: float = math.inf
    function_evaluations: int = 0

    @property
    def success(self) -> bool:
        """True when the solver reported convergence to a feasible point."""
        return self.status == "solved"

    @property
    def total_time(self) -> float:
        """Build plus solve: the cost of one call."""
        return self.build_time + self.solve_time


def simpson_weights(substeps: int) -> np.ndarray:
    """Composite Simpson weights (without the step length) on the ``substeps + 1`` points of an interval."""
    w = np.ones(substeps + 1)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    return w / 3.0


def _rk4(f, x, u, dt):
    k1 = f(x, u)
    k2 = f(x + dt / 2 * k1, u)
    k3 = f(x + dt / 2 * k2, u)
    k4 = f(x + dt * k3, u)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


# ----------------------------------------------------------------------------- CasADi Opti
def _symbolic_constraint(problem: PeerProblem, sym) -> tuple[ca.Function, ca.Function]:
    """g(a, t, p) and the penalty integrand(a, t, p) as Functions of ``sym`` (``ca.MX`` or ``ca.SX``)."""
    a = sym.sym("a", 2)
    t = sym.sym("t")
    p = sym.sym("p", problem.n_parameters)
    index = {ij: k for k, ij in enumerate(problem.parameter_index())}
    lam = problem.constraint_power
    gs = []
    for i in range(problem.n_obstacles):
        vel = [p[index[(i, j)]] if (i, j) in index else problem.velocities[i, j] for j in range(2)]
        centre = ca.vertcat(problem.positions[i, 0] + vel[0] * t, problem.positions[i, 1] + vel[1] * t)
        dist2 = ca.sumsqr(a - centre) + _DIST_EPS
        gs.append(problem.radii[i] ** lam - dist2 ** (lam / 2.0))
    g = ca.vertcat(*gs)
    dgdp = ca.jacobian(g, p)  # the constraint sensitivity (dx/dp is zero for this agent)
    rho = relevance(problem.relevance, g)
    s_r = ca.diag(rho) @ dgdp
    penalty = problem.weight * ca.sumsqr(s_r)
    return ca.Function("g", [a, t, p], [g]), ca.Function("penalty", [a, t, p], [penalty])


def solve_opti(problem: PeerProblem, guess: Guess, time_cap: float = 60.0, tol: float = 1e-8,
               max_iter: int = 500) -> PeerResult:
    """Build the problem with ``casadi.Opti`` (MX, not expanded) and solve it with Ipopt.

    The model is rebuilt on every call, as a script that builds its Opti problem per solve
    does. Ipopt runs with the planner's options (tolerance, iteration limit) and a wall-time
    limit of ``time_cap``.
    """
    clock = time.perf_counter()
    N, M = problem.intervals, problem.substeps
    vmax = problem.max_speed
    p0 = np.array([problem.velocities[i, j] for i, j in problem.parameter_index()])
    g_fun, pen_fun = _symbolic_constraint(problem, ca.MX)
    w_simpson = simpson_weights(M)

    opti = ca.Opti()
    T = opti.variable()
    X = opti.variable(2, N + 1)
    U = opti.variable(2, N)

    def f(x, u):
        return ca.vertcat(vmax * u[1] * ca.cos(u[0]), vmax * u[1] * ca.sin(u[0]))

    h = T / N
    dt = h / M
    penalty = 0
    opti.subject_to(X[:, 0] == problem.start)
    if problem.n_obstacles:
        opti.subject_to(g_fun(X[:, 0], 0.0, p0) <= 0)
    for k in range(N):
        xk, uk, t0 = X[:, k], U[:, k], k * h
        integrand = [pen_fun(xk, t0, p0)] if problem.n_parameters else []
        for j in range(M):
            xk = _rk4(f, xk, uk, dt)
            tj = t0 + (j + 1) * dt
            if problem.n_obstacles:
                opti.subject_to(g_fun(xk, tj, p0) <= 0)
            if problem.n_parameters:
                integrand.append(pen_fun(xk, tj, p0))
        opti.subject_to(X[:, k + 1] == xk)
        if integrand:
            penalty = penalty + dt * sum(w * v for w, v in zip(w_simpson, integrand))
    opti.subject_to(X[:, N] == problem.goal)
    opti.subject_to(opti.bounded(problem.time_bounds[0], T, problem.time_bounds[1]))
    opti.subject_to(opti.bounded(-HEADING_BOUND, U[0, :], HEADING_BOUND))
    opti.subject_to(opti.bounded(0.0, U[1, :], 1.0))
    opti.minimize(T + penalty)
    T0, x0, u0 = problem.clipped_guess(guess)
    opti.set_initial(T, T0)
    opti.set_initial(X, x0.T)
    opti.set_initial(U, u0.T)
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "sb": "yes", "tol": tol, "acceptable_tol": max(1e-6, tol),
                 "max_iter": max_iter, "max_wall_time": float(time_cap)})
    build = time.perf_counter() - clock
    clock = time.perf_counter()
    message = ""
    try:
        sol = opti.solve()
        value = sol.value
    except RuntimeError as exc:  # Opti raises when Ipopt does not converge
        value = opti.debug.value
        message = str(exc).splitlines()[0][:200]
    solve = time.perf_counter() - clock
    stats = opti.stats()
    ret = str(stats.get("return_status", "unknown"))
    status = _ipopt_status(ret)
    try:
        T_val = float(value(T))
        x_val = np.asarray(value(X)).reshape(2, N + 1).T
        u_val = np.asarray(value(U)).reshape(2, N).T
        viol = _violation(problem, T_val, u_val, x_val)
    except RuntimeError as exc:
        T_val, x_val, u_val, viol = math.nan, None, None, math.inf
        message = message or str(exc).splitlines()[0][:200]
    if status == "solved" and viol > 1e-5:
        status = "failed"
    return PeerResult("opti", status, T_val, x_val, u_val, int(stats.get("iter_count", 0)), build, solve,
                      message or ret, viol, int(stats.get("n_call_nlp_f", 0)))


def _ipopt_status(return_status: str) -> str:
    return ipopt_status(return_status).value


# ----------------------------------------------------------------------------- single shooting (numpy)
def _np_logistic(z: np.ndarray) -> np.ndarray:
    e = np.exp(-np.abs(z))  # <= 1: no overflow
    return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


#: the relevance profiles of :mod:`rcs_planner.core.relevance` in numpy, for the numpy model
_NUMPY_RELEVANCE = {
    "logistic_derivative": lambda z: (lambda e: e / (1.0 + e) ** 2)(np.exp(-np.abs(z))),
    "gaussian": lambda z: np.exp(-z**2),
    "hat": lambda z: np.maximum(0.0, 1.0 - np.abs(z)),
    "logistic": _np_logistic,
    "cauchy": lambda z: 1.0 / (1.0 + z**2),
    "inverse_square": lambda z: 1.0 / (1.0 + np.abs(z)) ** 2,
}


class _TimeCap(Exception):
    """Raised inside a callback when the peer's wall-time cap is exceeded."""


class SingleShooting:
    """The NLP in single shooting: z = [T, theta_0..theta_{N-1}, s_0..s_{N-1}], states simulated.

    ``evaluate(z)`` returns (cost, g (K x n) on the K = N * substeps + 1 constraint points,
    terminal defect x(T) - goal); results of the last few points are cached, so the cost,
    the constraints and scipy's finite differences of both share one simulation per point.
    """

    def __init__(self, problem: PeerProblem, cache: int = 512) -> None:
        self.problem = problem
        N, M = problem.intervals, problem.substeps
        self.n_var = 1 + 2 * N
        K = N * M + 1
        # Simpson weight of each constraint point (interval ends belong to two intervals)
        w = np.zeros(K)
        ws = simpson_weights(M)
        for k in range(N):
            w[k * M : k * M + M + 1] += ws
        self._quad = w
        self._frac = np.arange(K) / (N * M)  # t / T of each point
        self._mask = problem.uncertain.astype(float)  # (n, 2)
        self._rho = _NUMPY_RELEVANCE[problem.relevance]
        self._cache: OrderedDict[bytes, tuple] = OrderedDict()
        self._cache_size = cache
        self.evaluations = 0
        self.deadline = math.inf

    def bounds(self) -> list[tuple[float, float]]:
        """Bounds of z."""
        N = self.problem.intervals
        return [self.problem.time_bounds] + [(-HEADING_BOUND, HEADING_BOUND)] * N + [(0.0, 1.0)] * N

    def pack(self, T: float, u: np.ndarray) -> np.ndarray:
        """z of a final time and controls (N, 2)."""
        return np.concatenate([[T], u[:, 0], u[:, 1]])

    def unpack(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """(T, u (N, 2)) of z."""
        N = self.problem.intervals
        return float(z[0]), np.column_stack([z[1 : N + 1], z[N + 1 :]])

    def states(self, z: np.ndarray) -> np.ndarray:
        """Positions at the K constraint points (the sub-step ends and t = 0), (K, 2)."""
        pr = self.problem
        N, M = pr.intervals, pr.substeps
        T, u = self.unpack(z)
        dt = T / (N * M)

        def f(_x, uu):
            return pr.max_speed * uu[:, 1:2] * np.column_stack([np.cos(uu[:, 0]), np.sin(uu[:, 0])])

        # f depends on the control only, so the RK4 stages of every sub-step can be evaluated
        # for all intervals at once; the states are the running sum of the RK4 increments
        step = _rk4(f, np.zeros((N, 2)), u, dt)
        increments = np.repeat(step, M, axis=0)
        pts = np.empty((N * M + 1, 2))
        pts[0] = pr.start
        np.cumsum(increments, axis=0, out=pts[1:])
        pts[1:] += pr.start
        return pts

    def evaluate(self, z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(cost, g (K, n), x(T) - goal) at z."""
        key = z.tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        if time.perf_counter() > self.deadline:
            raise _TimeCap()
        self.evaluations += 1
        pr = self.problem
        T = float(z[0])
        pts = self.states(z)
        t = self._frac * T
        centres = pr.positions[None] + t[:, None, None] * pr.velocities[None]  # (K, n, 2)
        rel = centres - pts[:, None, :]
        dist2 = np.sum(rel * rel, axis=-1) + _DIST_EPS
        lam = pr.constraint_power
        g = pr.radii[None] ** lam - dist2 ** (lam / 2.0)
        # dg_i/dv_ij = -lambda d^(lambda - 2) (c_ij - a_j) t for the uncertain components
        dg = (-lam * dist2 ** (lam / 2.0 - 1.0))[..., None] * rel * t[:, None, None] * self._mask[None]
        rho = self._rho(np.minimum(g, 0.0))
        integrand = pr.weight * np.sum((rho[..., None] * dg) ** 2, axis=(1, 2))
        dt = T / (pr.intervals * pr.substeps)
        cost = T + dt * float(self._quad @ integrand)
        out = (cost, g, pts[-1] - pr.goal)
        self._cache[key] = out
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return out


# ----------------------------------------------------------------------------- single shooting (CasADi)
class CasadiSingleShooting:
    """The single-shooting NLP of :class:`SingleShooting` as CasADi SX functions with exact derivatives."""

    def __init__(self, problem: PeerProblem) -> None:
        self.problem = problem
        N, M = problem.intervals, problem.substeps
        z = ca.SX.sym("z", 1 + 2 * N)
        T = z[0]
        dt = T / (N * M)
        p0 = np.array([problem.velocities[i, j] for i, j in problem.parameter_index()])
        g_fun, pen_fun = _symbolic_constraint(problem, ca.SX)
        ws = simpson_weights(M)
        vmax = problem.max_speed

        def f(_x, u):
            return ca.vertcat(vmax * u[1] * ca.cos(u[0]), vmax * u[1] * ca.sin(u[0]))

        x = ca.DM(problem.start)
        gs = [g_fun(x, 0.0, p0)] if problem.n_obstacles else []
        penalty = 0
        for k in range(N):
            u = ca.vertcat(z[1 + k], z[1 + N + k])
            t0 = k * M * dt
            integrand = [pen_fun(x, t0, p0)] if problem.n_parameters else []
            for j in range(M):
                x = _rk4(f, x, u, dt)
                tj = t0 + (j + 1) * dt
                if problem.n_obstacles:
                    gs.append(g_fun(x, tj, p0))
                if problem.n_parameters:
                    integrand.append(pen_fun(x, tj, p0))
            if integrand:
                penalty = penalty + dt * sum(w * v for w, v in zip(ws, integrand))
        cost = T + penalty
        g = ca.vertcat(*gs) if gs else ca.SX(0, 1)
        term = x - problem.goal
        self.cost = ca.Function("cost", [z], [cost, ca.gradient(cost, z)])
        self.ineq = ca.Function("ineq", [z], [-g, -ca.jacobian(g, z)])
        self.eq = ca.Function("eq", [z], [term, ca.jacobian(term, z)])
        self.evaluations = 0
        self.deadline = math.inf

    def _check(self) -> None:
        if time.perf_counter() > self.deadline:
            raise _TimeCap()
        self.evaluations += 1

    def fun(self, z: np.ndarray) -> float:
        """Cost."""
        self._check()
        return float(self.cost(z)[0])

    def grad(self, z: np.ndarray) -> np.ndarray:
        """Gradient of the cost."""
        self._check()
        return np.asarray(self.cost(z)[1]).reshape(-1)

    def ineq_fun(self, z: np.ndarray) -> np.ndarray:
        """-g (>= 0 when feasible)."""
        self._check()
        return np.asarray(self.ineq(z)[0]).reshape(-1)

    def ineq_jac(self, z: np.ndarray) -> np.ndarray:
        """Jacobian of -g."""
        self._check()
        return np.asarray(ca.densify(self.ineq(z)[1]))

    def eq_fun(self, z: np.ndarray) -> np.ndarray:
        """x(T) - goal."""
        self._check()
        return np.asarray(self.eq(z)[0]).reshape(-1)

    def eq_jac(self, z: np.ndarray) -> np.ndarray:
        """Jacobian of x(T) - goal."""
        self._check()
        return np.asarray(ca.densify(self.eq(z)[1]))


# ----------------------------------------------------------------------------- SLSQP
def solve_slsqp(problem: PeerProblem, guess: Guess, gradients: str = "fd", time_cap: float = 60.0,
                ftol: float = 1e-10, max_iter: int = 500) -> PeerResult:
    """Solve the single-shooting NLP with ``scipy.optimize.minimize(method="SLSQP")``.

    ``gradients="fd"``: scipy's forward differences of a vectorised numpy model (the cost
    and the constraints share a cache of simulations); ``"casadi"``: exact gradients and
    Jacobians from CasADi SX functions. Stops with status ``time_limit`` after ``time_cap``
    seconds.
    """
    from scipy.optimize import minimize

    if gradients not in ("fd", "casadi"):
        raise ValueError(f"gradients: expected 'fd' or 'casadi', got {gradients!r}")
    clock = time.perf_counter()
    shooting = SingleShooting(problem)
    if gradients == "fd":
        model = shooting

        def fun(z):
            return model.evaluate(z)[0]

        constraints = [
            {"type": "ineq", "fun": lambda z: -model.evaluate(z)[1].reshape(-1)},
            {"type": "eq", "fun": lambda z: model.evaluate(z)[2]},
        ]
        jac = None
    else:
        model = CasadiSingleShooting(problem)
        fun, jac = model.fun, model.grad
        constraints = [
            {"type": "ineq", "fun": model.ineq_fun, "jac": model.ineq_jac},
            {"type": "eq", "fun": model.eq_fun, "jac": model.eq_jac},
        ]
    if problem.n_obstacles == 0:
        constraints = constraints[1:]
    T0, _x0, u0 = problem.clipped_guess(guess)
    z0 = shooting.pack(T0, u0)
    build = time.perf_counter() - clock
    clock = time.perf_counter()
    model.deadline = clock + float(time_cap)
    name = f"slsqp_{gradients}"
    try:
        res = minimize(fun, z0, method="SLSQP", jac=jac, bounds=shooting.bounds(), constraints=constraints,
                       options={"maxiter": max_iter, "ftol": ftol})
    except _TimeCap:
        solve = time.perf_counter() - clock
        return PeerResult(name, "time_limit", math.nan, None, None, 0, build, solve,
                          f"stopped after the {time_cap:g} s cap", math.inf, model.evaluations)
    solve = time.perf_counter() - clock
    T, u = shooting.unpack(res.x)
    x = _knots(problem, shooting.states(res.x))
    viol = _violation(problem, T, u, x)
    if res.success:
        status = "solved" if viol <= 1e-5 else "failed"
    else:
        status = "iteration_limit" if res.status == 9 else "failed"
    return PeerResult(name, status, T, x, u, int(res.nit), build, solve, str(res.message), viol, model.evaluations)


def _knots(problem: PeerProblem, pts: np.ndarray) -> np.ndarray:
    return pts[:: problem.substeps]


def _violation(problem: PeerProblem, T: float, u: np.ndarray, x: np.ndarray) -> float:
    """Largest violation of the constraints by the single-shooting simulation of (T, u), and of the knots x."""
    shooting = SingleShooting(problem, cache=1)
    z = shooting.pack(T, u)
    _cost, g, term = shooting.evaluate(z)
    lo, hi = problem.time_bounds
    sim = _knots(problem, shooting.states(z))
    parts = [
        float(np.max(g, initial=0.0)),
        float(np.max(np.abs(term))),
        float(np.max(np.abs(sim - x))),
        max(lo - T, T - hi, 0.0),
        float(np.max(np.abs(u[:, 0]) - HEADING_BOUND, initial=0.0)),
        float(np.max(-u[:, 1], initial=0.0)),
        float(np.max(u[:, 1] - 1.0, initial=0.0)),
    ]
    return max(max(parts), 0.0)


#: the peers by name: solve(problem, guess, time_cap) -> PeerResult
PEERS = {
    "opti": lambda problem, guess, time_cap: solve_opti(problem, guess, time_cap),
    "slsqp_fd": lambda problem, guess, time_cap: solve_slsqp(problem, guess, "fd", time_cap),
    "slsqp_casadi": lambda problem, guess, time_cap: solve_slsqp(problem, guess, "casadi", time_cap),
}


def solve_peer(name: str, problem: PeerProblem, guess: Guess, time_cap: float = 60.0) -> PeerResult:
    """Solve ``problem`` with the peer ``name`` (a key of :data:`PEERS`)."""
    if name not in PEERS:
        raise ValueError(f"peer: unknown name {name!r}; expected one of {sorted(PEERS)}")
    return PEERS[name](problem, guess, time_cap)
