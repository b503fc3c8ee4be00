"""The distance form's obstacle constraint, and the RCS penalty of an obstacle in closed form.

:func:`distance_terms` is the constraint g = r^lambda - d^lambda of one obstacle with its relevance
weight and scale, as the scene planner's problem has them. :func:`penalty_terms` is the RCS penalty
||S_r,i||^2_Q of each obstacle as a function of the agent's position and time, with its gradient:
the obstacles' velocities do not enter the agent's dynamics, so the state sensitivity S is 0 and
S_g = dg/dv, and the penalty needs no sensitivity equation.
"""

from __future__ import annotations

import casadi as ca

from rcs_planner.core.relevance import relevance
from rcs_planner.planning.obstacles import spread_rates, track_normals
from rcs_planner.planning.scene import Scene

__all__ = ["distance_terms", "penalty_terms"]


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
    planner with the scene's relevance, constraint power and relevance variant (track and spread
    relevance). The obstacles' velocities do not enter the agent's dynamics, so S = 0 and
    S_g = dg/dv; Q holds 1 for each uncertain velocity component (``q_scaling`` ``variance``: its
    variance) and 0 for a certain one."""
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
    phi = ca.sum1(q * (rho * ca.jacobian(g, v).T) ** 2)
    one = ca.Function("phi", [a, t, pos, v, rad, normal, rate, q], [phi, ca.gradient(phi, a)])
    obs = scene.obstacles
    normals, rates = track_normals(obs), spread_rates(obs)
    a_, t_ = ca.MX.sym("a", 2), ca.MX.sym("t")
    terms = [one(a_, t_, ca.DM(o.position), ca.DM(o.velocity), scene.safe_distance_of(o), ca.DM(normals[i]),
                 float(rates[i]), ca.DM([float(x > 0) if q_scaling == "identity" else float(x)
                                         for x in o.velocity_variance]))
             for i, o in enumerate(obs)]
    return ca.Function("terms", [a_, t_], [ca.horzcat(*[p for p, _ in terms]) if terms else ca.MX(1, 0),
                                           ca.horzcat(*[d for _, d in terms]) if terms else ca.MX(2, 0)])
