"""The distance form's obstacle constraint, the RCS penalty of an obstacle in closed form, and
time-varying penalty weights fitted to a path.

:func:`distance_terms` is the constraint g = r^lambda - d^lambda of one obstacle with its relevance
weight and scale, as the scene planner's problem has them. :func:`penalty_terms` is the RCS penalty
||S_r,i||^2_Q of each obstacle as a function of the agent's position and time, with its gradient:
the obstacles' velocities do not enter the agent's dynamics, so the state sensitivity S is 0 and
S_g = dg/dv, and the penalty needs no sensitivity equation.

:func:`fit_time_weights` is inverse optimal control on that penalty: per-obstacle weights that vary
in time (``risk.time_weights``), chosen so that a given full-speed path is as near as they can make
it to a KKT point of the RCS problem with the travel time at its bound. At each inner knot k of the
path (positions p_k, segments of unit directions u_k), the KKT conditions of the problem read

    sum_i sum_j W_ij G_ijk + mu_k-1 u_k-1 - mu_k u_k = 0,

with G_ijk the gradient in p_k of the integral of obstacle i's penalty times the hat function of
time knot j (the points of the two segments at the knot move with it by the hat weights of their
way), W_ij >= 0 the penalty weights at the time knots and mu >= 0 the multipliers of the speed
bound. The fit is the least-squares solution of these equations (a dense QP: daqp, or qrqp if daqp
fails) with the multipliers' sum fixed and each of them bounded below (:data:`TENSION`), and the
time weights are m_ij = sqrt(W_ij). Between the time knots the problem's weight m_i(t)^2 is the
square of a linear function, where the fit takes a linear W: the two agree at the knots. The solve
that follows, from the path, finds the RCS optimum of these weights near it: the fit gives the
penalty the shape the path needs, and the solver keeps the RCS problem's own optimality
(:mod:`rcs_planner.planning.budget` prices what it finds, as every plan).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rcs_planner.core.relevance import relevance
from rcs_planner.planning.obstacles import crossing_weights, spread_rates, track_normals
from rcs_planner.planning.scene import Scene

__all__ = ["POINTS", "TENSION", "TimeWeights", "distance_terms", "fit_time_weights", "knot_gradients",
           "obstacle_weights", "penalty_terms", "precompensated", "time_weight"]

#: the multipliers of the speed bound in a fit: TENSION[0] N / v_max in all over the N segments, so
#: that the bound on the travel time binds, and at least TENSION[1] of their mean on each segment
#: (a segment without tension leaves its knots free). On N = 10 at +20% with the narrow track and
#: spread relevance, sums of 1, 3, 5 and 10 N / v_max gave plans of 35.3, 36.0, 36.3 and 36.3 s of
#: the 36.3 s (P_c 0.509, 0.483, 0.474, 0.474); 10 without the bound on each, 35.3 s and 0.524
TENSION = (10.0, 0.3)
#: points per segment of the integrals by which a knot is pulled (:func:`knot_gradients`)
POINTS = 8
#: the ridge of the fit's least squares (on columns scaled to norm 1), and the share of the largest
#: column norm below which a weight is left out (it moves no knot)
_RIDGE, _NEGLIGIBLE = 1e-6, 1e-8


def distance_terms(agent, centre, radius, lam: float, t, track=None, spread_rate=None) -> tuple:
    """The distance form's constraint of one obstacle, g = r^lambda - d^lambda with d the distance
    from ``agent`` to the obstacle's ``centre`` at time ``t``, with its relevance weight and scale
    (CasADi expressions; None: 1).

    ``track`` (normal, width W) gives the track relevance (``risk.track_relevance``): the weight
    exp(-(d_n / (W r))^4), 1 near the line the uncertain velocity component moves the obstacle
    along and fading off it, d_n the distance from that line (a normal 0 makes it 1 everywhere).
    ``spread_rate`` (k sigma) gives the spread relevance (``risk.relevance_spread``): rho(g / s),
    s = sqrt(1 + (k sigma t)^2)^lambda with sigma t the spread of the obstacle's predicted position.
    """
    dist2 = ca.sumsqr(agent - centre) + 1e-12
    g = radius**lam - dist2 ** (lam / 2.0)
    weight = scale = None
    if track is not None:
        normal, width = track
        ratio2 = ca.dot(agent - centre, normal) ** 2 / (width * radius) ** 2
        weight = ca.exp(-(ratio2**2))
    if spread_rate is not None:
        scale = ca.sqrt(1.0 + (spread_rate * t) ** 2) ** lam
    return g, weight, scale


def penalty_terms(scene: Scene, q_scaling: str = "identity") -> ca.Function:
    """(agent position, t) -> (phi, grad): each obstacle's RCS penalty phi_i = ||S_r,i||^2_Q with
    weight 1 (1, N) and its gradient in the agent's position (2, N), in the distance form of the
    planner with the scene's relevance, constraint power, relevance variant (track and spread
    relevance) and time weights (``risk.time_weights``: phi_i times m_i(t)^2). The obstacles'
    velocities do not enter the agent's dynamics, so S = 0 and S_g = dg/dv; Q holds 1 for each
    uncertain velocity component (``q_scaling`` ``variance``: its variance) and 0 for a certain one."""
    r = scene.risk
    a, t = ca.SX.sym("a", 2), ca.SX.sym("t")
    pos, v, rad, normal, rate, q = (ca.SX.sym(n, k) for n, k in
                                    (("pos", 2), ("v", 2), ("r", 1), ("normal", 2), ("rate", 1), ("q", 2)))
    g, w, s = distance_terms(a, pos + v * t, rad, float(r.constraint_power), t,
                             (normal, float(r.track_width)) if r.track_relevance else None,
                             r.relevance_spread * rate if r.relevance_spread > 0 else None)
    rho = relevance(r.relevance, g if s is None else g / s)
    if w is not None:
        rho = w * rho
    knots = len(r.time_weights[0]) if r.time_weights else 0
    values = ca.SX.sym("m", knots)
    if knots:
        rho = rho * time_weight(t, float(r.time_weight_start), float(r.time_weight_step), values, knots)
    phi = ca.sum1(q * (rho * ca.jacobian(g, v).T) ** 2)
    one = ca.Function("phi", [a, t, pos, v, rad, normal, rate, q, values], [phi, ca.gradient(phi, a)])
    obs = scene.obstacles
    normals, rates = track_normals(obs), spread_rates(obs)
    a_, t_ = ca.MX.sym("a", 2), ca.MX.sym("t")
    terms = [one(a_, t_, ca.DM(o.position), ca.DM(o.velocity), scene.safe_distance_of(o), ca.DM(normals[i]),
                 float(rates[i]), ca.DM([float(x > 0) if q_scaling == "identity" else float(x)
                                         for x in o.velocity_variance]),
                 ca.DM(r.time_weights[i]) if knots else ca.DM(0, 1))
             for i, o in enumerate(obs)]
    return ca.Function("terms", [a_, t_], [ca.horzcat(*[p for p, _ in terms]) if terms else ca.MX(1, 0),
                                           ca.horzcat(*[d for _, d in terms]) if terms else ca.MX(2, 0)])


def knot_gradients(terms: ca.Function, t: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, ...]:
    """The penalty gradients (``terms``: :func:`penalty_terms`) by which each inner knot of the path
    (knot times ``t``, positions ``xy``) is pulled: at :data:`POINTS` points of each of the two
    segments at the knot, a point at s of the way to the neighbour moving with the knot by 1 - s.
    Returns, per point, its knot's index, its time, its weight in the knot's integral
    ((1 - s) times its share of the segment's time) and the gradients, (2, points, obstacles)."""
    N = t.size - 1
    fractions = (np.arange(POINTS) + 0.5) / POINTS
    k, nb, s = (a.ravel() for a in np.meshgrid(np.arange(1, N), [-1, 1], fractions, indexing="ij"))
    nb = k + nb
    ts = t[k] + s * (t[nb] - t[k])
    ps = xy[k] + s[:, None] * (xy[nb] - xy[k])
    n = terms.size2_out(1)
    grads = np.asarray(terms.map(ts.size)(ps.T, ts[None, :])[1]).reshape(2, ts.size, n)
    return k, ts, (1.0 - s) * np.abs(t[nb] - t[k]) / POINTS, grads


def time_weight(t, start, step, values, knots: int):
    """m(t) of ``risk.time_weights`` (CasADi): ``values`` (``knots`` of them) at the times
    ``start + j step``, linear between them and constant beyond."""
    tau = ca.fmin(ca.fmax((t - start) / step, 0.0), knots - 1.0)
    return sum(values[j] * ca.fmax(0.0, 1.0 - ca.fabs(tau - j)) for j in range(knots))


def obstacle_weights(scene: Scene) -> np.ndarray | None:
    """The per-obstacle penalty weights of the scene: its ``risk.obstacle_weights`` times its
    ``risk.obstacle_weight_factors``; None when all are 1 (uniform, no factors)."""
    r, ag = scene.risk, scene.agent
    if r.obstacle_weights == "uniform" and r.obstacle_weight_factors is None:
        return None
    weights = np.ones(len(scene.obstacles)) if r.obstacle_weights == "uniform" \
        else crossing_weights(scene.obstacles, ag.start, ag.goal, ag.max_speed)
    if r.obstacle_weight_factors is not None:
        weights = weights * np.asarray(r.obstacle_weight_factors, float)
    return weights


@dataclass(frozen=True)
class TimeWeights:
    """``risk.time_weights`` fitted to a path, and the residual of the fit relative to the size of its
    terms (0: the path is a KKT point of these weights)."""

    values: tuple[tuple[float, ...], ...]
    start: float
    step: float
    residual: float

    def settings(self) -> dict:
        """The risk settings of these weights, for :meth:`Scene.with_risk`."""
        return {"time_weights": self.values, "time_weight_start": self.start, "time_weight_step": self.step}


def fit_time_weights(scene: Scene, t: np.ndarray, xy: np.ndarray) -> TimeWeights | None:
    """Time weights (one per obstacle and knot of the path) that make the full-speed path through
    ``xy`` at the uniform knot times ``t`` (from 0) as near a KKT point of the RCS problem of
    ``scene``'s relevance variant as they can; see the module docstring. The weights hold the
    penalty's whole weight: solve with ``risk.weight`` 1, uniform obstacle weights and no factors.
    None without obstacles, with fewer than two segments, or when the QP fails."""
    t = np.asarray(t, float)
    xy = np.asarray(xy, float)[:, :2]
    n, N = len(scene.obstacles), t.size - 1
    if n == 0 or N < 2 or t[-1] <= 0.0:
        return None
    step, knots = float(t[-1]) / N, N + 1
    seg = np.diff(xy, axis=0)
    u = seg / np.maximum(np.hypot(seg[:, 0], seg[:, 1]), 1e-12)[:, None]
    k, ts, scale, grads = knot_gradients(penalty_terms(scene), t, xy)
    hats = np.maximum(0.0, 1.0 - np.abs(np.clip(ts / step, 0.0, N)[:, None] - np.arange(knots)[None, :]))
    A = np.zeros((2 * (N - 1), n * knots + N))
    for row, knot in enumerate(range(1, N)):
        mine = k == knot
        block = np.einsum("p,dpi,pj->dij", scale[mine], grads[:, mine, :], hats[mine])
        A[2 * row: 2 * row + 2, : n * knots] = block.reshape(2, -1)
        A[2 * row: 2 * row + 2, n * knots + knot - 1] += u[knot - 1]
        A[2 * row: 2 * row + 2, n * knots + knot] -= u[knot]
    norms = np.linalg.norm(A, axis=0)
    keep = np.ones(A.shape[1], bool)
    keep[: n * knots] = norms[: n * knots] > _NEGLIGIBLE * max(float(np.max(norms[: n * knots])), 1e-300)
    keep &= norms > 0.0
    if keep[n * knots:].sum() < N:  # a segment that moves no knot: the path is too short to fit
        return None
    scaled = A[:, keep] / norms[keep]
    m, free = scaled.shape[1], int(keep[: n * knots].sum())
    total = TENSION[0] * N / scene.agent.max_speed
    lower = np.zeros(m)
    lower[free:] = TENSION[1] * (total / N) * norms[n * knots:]
    sum_mu = np.zeros((1, m))
    sum_mu[0, free:] = 1.0 / norms[n * knots:]
    H = ca.DM(scaled.T @ scaled + _RIDGE * np.eye(m))
    sol = _least_squares_qp(H, sum_mu, total, lower)
    if sol is None:
        return None
    x = np.zeros(A.shape[1])
    x[keep] = sol / norms[keep]
    size = float(np.linalg.norm(np.abs(A) @ np.abs(x)))
    W = np.maximum(x[: n * knots], 0.0).reshape(n, knots)
    values = tuple(tuple(float(v) for v in row) for row in np.sqrt(W))
    return TimeWeights(values, 0.0, step, float(np.linalg.norm(A @ x)) / size if size > 0 else 0.0)


def precompensated(target: np.ndarray, aim: np.ndarray, reached: np.ndarray) -> np.ndarray:
    """The next path to fit time weights to, when the RCS optimum of the weights fitted to ``target``
    lies at ``reached`` instead of at the ``aim`` path (positions at the same knots, (K, 2)):
    ``target`` moved by the miss, ``aim - reached``, with the ends kept where ``aim`` has them. The
    fit is inexact, so a solve from the path drifts; where the drift is the same for a nearby target,
    the optimum of the weights fitted to the moved one is the aim (a step of iterative learning
    control). Where it is not (the solve finds another local optimum), the moved target still gives
    weights of the path's shape that differ from the first."""
    out = np.asarray(target, float) + (np.asarray(aim, float) - np.asarray(reached, float))
    out[[0, -1]] = np.asarray(aim, float)[[0, -1]]
    return out


#: the QP solvers of the fit, in the order tried, with their options: daqp (dense active set) solves the
#: fit's QP of a few hundred variables in tens of ms where qrqp took seconds; qrqp is the fallback
_FIT_QPS = (("daqp", {}), ("qrqp", {"print_iter": False, "print_header": False, "print_info": False}))


def _least_squares_qp(H: ca.DM, sum_mu: np.ndarray, total: float, lower: np.ndarray,
                      solvers: tuple[tuple[str, dict], ...] = _FIT_QPS) -> np.ndarray | None:
    """min x'Hx/2 subject to sum_mu x = total and x >= lower with the first of ``solvers`` (CasADi conic
    plugins and their options) that succeeds; None when none does."""
    for plugin, opts in solvers:
        qp = ca.conic(f"time_weights_{plugin}", plugin, {"h": H.sparsity(), "a": ca.DM(sum_mu).sparsity()},
                      {**opts, "error_on_fail": False})
        sol = qp(h=H, g=np.zeros(H.size1()), a=sum_mu, lba=total, uba=total, lbx=lower, ubx=np.inf)
        if qp.stats().get("success", False):
            return np.asarray(sol["x"]).ravel()
    return None

