"""Problems shared by the core tests, written directly against the core API."""

from __future__ import annotations

import casadi as ca
import numpy as np

from rcs_planner.core.ocp import FreeTime, MemberValues, OptimalControlProblem
from rcs_planner.core.solver import Guess

# Values of config/scenarios/single_obstacle.yaml (paper IV-A).
START = (0.0, 0.0)
GOAL = (10.0, 0.0)
OBSTACLE = (5.0, 2.0)
OBSTACLE_SPEED = 0.25  # moving towards -y
RADIUS = 0.6
VARIANCE = 0.1


def single_obstacle_problem(obstacle_as_state: bool = False, relevance_weight=None,
                            relevance_scale=None) -> OptimalControlProblem:
    """The paper's single-obstacle problem: constant-speed agent, heading control, free time.

    With ``obstacle_as_state`` the obstacle's y is a state with y_o' = -v_o, so its
    sensitivity is propagated by S' = A S + B; otherwise its motion enters g directly.
    ``relevance_weight(xa, ya, t)`` and ``relevance_scale(xa, ya, t)`` give the constraint's
    relevance weight and scale (None: 1).
    """
    ocp = OptimalControlProblem(FreeTime(guess=12.0, lower=1.0, upper=100.0), name="single_obstacle")
    xa = ocp.state("xa")
    ya = ocp.state("ya")
    theta = ocp.control("theta", lb=-np.pi, ub=np.pi)
    vo = ocp.parameter("vo", nominal=OBSTACLE_SPEED, variance=VARIANCE)
    start = ocp.data("start", 2, default=START)
    goal = ocp.data("goal", 2, default=GOAL)
    ocp.set_der(xa, ca.cos(theta))
    ocp.set_der(ya, ca.sin(theta))
    ocp.set_initial(xa, start[0])
    ocp.set_initial(ya, start[1])
    if obstacle_as_state:
        yo = ocp.state("yo")
        ocp.set_der(yo, -vo)
        ocp.set_initial(yo, OBSTACLE[1])
    else:
        yo = OBSTACLE[1] - vo * ocp.t
    ocp.add_terminal_cost(ocp.T)
    ocp.add_terminal_constraint(ca.vertcat(xa, ya) - goal)
    ocp.add_path_constraint(RADIUS - ca.sqrt((xa - OBSTACLE[0]) ** 2 + (ya - yo) ** 2), "obstacle",
                            relevance_weight=None if relevance_weight is None else relevance_weight(xa, ya, ocp.t),
                            relevance_scale=None if relevance_scale is None else relevance_scale(xa, ya, ocp.t))
    return ocp


def swing_guesses(intervals: int, sides=(0.0, 3.0, -3.0), obstacle_state: bool = False) -> list[Guess]:
    """Guesses along the straight line swung sideways by ``sides`` metres at mid-path."""
    tau = np.linspace(0.0, 1.0, intervals + 1)
    out = []
    for side in sides:
        xy = np.column_stack([GOAL[0] * tau, side * np.sin(np.pi * tau)])
        d = np.diff(xy, axis=0)
        T = float(np.sum(np.hypot(d[:, 0], d[:, 1])))
        x = xy
        if obstacle_state:
            x = np.column_stack([xy, OBSTACLE[1] - OBSTACLE_SPEED * T * tau])
        out.append(Guess(T=T, x=x, u=np.arctan2(d[:, 1], d[:, 0])[:, None]))
    return out


def distance_to_obstacle(result) -> np.ndarray:
    """Distance from the agent to the nominal obstacle at the knots of a result."""
    yo = OBSTACLE[1] - OBSTACLE_SPEED * result.t
    return np.hypot(result.state("xa") - OBSTACLE[0], result.state("ya") - yo)


def family_obstacle_problem(count: int, relevance_weight=None, relevance_scale=None) -> OptimalControlProblem:
    """The single-obstacle problem with the obstacle as a member of a family of ``count`` slots;
    ``relevance_weight(xa, ya, centre, t)`` and ``relevance_scale(xa, ya, centre, t)`` give the
    member's relevance weight and scale (None: 1)."""
    ocp = OptimalControlProblem(FreeTime(guess=12.0, lower=1.0, upper=100.0), name=f"family_{count}")
    xa = ocp.state("xa")
    ya = ocp.state("ya")
    theta = ocp.control("theta", lb=-np.pi, ub=np.pi)
    start = ocp.data("start", 2, default=START)
    goal = ocp.data("goal", 2, default=GOAL)
    ocp.set_der(xa, ca.cos(theta))
    ocp.set_der(ya, ca.sin(theta))
    ocp.set_initial(xa, start[0])
    ocp.set_initial(ya, start[1])
    ocp.add_terminal_cost(ocp.T)
    ocp.add_terminal_constraint(ca.vertcat(xa, ya) - goal)
    obstacle = ocp.family("obstacle", count)
    position = obstacle.data("position", 2)
    radius = obstacle.data("radius")
    velocity = obstacle.parameter("velocity", 2)
    centre = position + velocity * ocp.t
    obstacle.add_path_constraint(radius - ca.sqrt((xa - centre[0]) ** 2 + (ya - centre[1]) ** 2 + 1e-12),
                                 relevance_weight=None if relevance_weight is None
                                 else relevance_weight(xa, ya, centre, ocp.t),
                                 relevance_scale=None if relevance_scale is None
                                 else relevance_scale(xa, ya, centre, ocp.t))
    return ocp


def single_obstacle_members(n: int = 1) -> MemberValues:
    """The single obstacle as ``n`` identical members (only the y speed uncertain)."""
    return MemberValues(
        data={"position": [OBSTACLE] * n, "radius": [RADIUS] * n},
        nominal={"velocity": [[0.0, -OBSTACLE_SPEED]] * n},
        variance={"velocity": [[0.0, VARIANCE]] * n},
    )
