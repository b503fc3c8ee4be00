"""The parameters of rcs_planner_node: one table of names, defaults, ranges and descriptions.

:data:`PARAMETERS` is the one specification; the node declares its parameters from it and
:func:`check_parameter` adds the checks a descriptor cannot express. ``config/rcs_planner.yaml``
holds the same defaults.
"""

from __future__ import annotations

import array
import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from rcs_planner.core.relevance import RELEVANCE
from rcs_planner.core.sensitivity import PENALTY_MODES

#: agent models the node plans for (the ``line`` model needs obstacle tracks with a width,
#: which neither message carries)
NODE_AGENT_MODELS = ("unicycle", "constant_speed")

#: how the goal pose's orientation is used
GOAL_HEADING_MODES = ("ignore", "respect")

#: the bound of each coordinate of the ``start`` parameter, m
START_LIMIT_M = 1e7

#: parameters whose change makes the node plan again
REPLAN_PARAMETERS = frozenset({
    "max_speed", "safe_distance", "start", "risk.weight", "risk.mode", "risk.relevance", "max_obstacles",
    "default_velocity_variance", "monte_carlo.samples", "monte_carlo.seed", "goal_tolerance",
    "max_travel_time_s", "workspace_radius_m", "goal_heading", "goal_heading_tolerance",
})

#: parameters whose change makes the next plan a cold one (a budget search)
COLD_PARAMETERS = frozenset({"risk.time_budget", "risk.max_collision_probability"})


# ----------------------------------------------------------------------------- parameters
def _float_range(low: float, high: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]


def _int_range(low: int, high: int) -> list[IntegerRange]:
    return [IntegerRange(from_value=int(low), to_value=int(high), step=1)]


def _descriptor(description: str, *, read_only: bool = False, floats: tuple[float, float] | None = None,
                ints: tuple[int, int] | None = None, choices: tuple[str, ...] | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if floats is not None:
        d.floating_point_range = _float_range(*floats)
    if ints is not None:
        d.integer_range = _int_range(*ints)
    if choices is not None:
        d.additional_constraints = "one of: " + ", ".join(choices)
    return d


#: (name, default, descriptor) of every parameter; defaults match config/rcs_planner.yaml
PARAMETERS: tuple[tuple[str, object, ParameterDescriptor], ...] = (
    ("autostart", True, _descriptor(
        "Configure and activate at start-up (no lifecycle manager needed); false: wait for the lifecycle "
        "transitions.", read_only=True)),
    ("frame_id", "map", _descriptor(
        "Planning frame. Obstacles, odometry and goals in another frame are rejected: this install has no tf2.",
        read_only=True)),
    ("agent_model", "unicycle", _descriptor(
        "Robot model: unicycle (heading and speed controls) or constant_speed (heading only).",
        read_only=True, choices=NODE_AGENT_MODELS)),
    ("max_speed", 1.0, _descriptor("Speed limit of the robot, m/s.", floats=(0.01, 100.0))),
    ("safe_distance", 1.0, _descriptor(
        "Distance to keep from every obstacle centre (unless a cloud point gives its own radius), m.",
        floats=(0.01, 100.0))),
    ("start", [0.0, 0.0], _descriptor(
        f"Robot position [x, y] in frame_id used while no odom has arrived, m; each coordinate within "
        f"+-{START_LIMIT_M:g}.")),
    ("goal_heading", "ignore", _descriptor(
        "ignore: the goal pose's orientation is not planned for; respect: the plan ends with the goal yaw "
        "(unicycle and constant_speed), within goal_heading_tolerance.", choices=GOAL_HEADING_MODES)),
    ("goal_heading_tolerance", 0.05, _descriptor("Tolerance of a respected goal heading, rad.",
                                                 floats=(0.001, 3.14))),
    ("robot_frame_offsets", [""], _descriptor(
        "Fixed planar transforms for robot poses (odom, pose) in other frames, one 'frame x y yaw' string "
        "each: the pose of that frame's origin in frame_id (m, m, rad). This install has no tf2.",
        read_only=True)),
    ("make_plan.publish", False, _descriptor(
        "Publish the plans made for ~/make_plan requests on plan as well (they are always returned).")),
    ("goal_tolerance", 0.2, _descriptor(
        "The goal counts as reached (no more plans) when the robot is this close to it, m; 0 never.",
        floats=(0.0, 100.0))),
    ("risk.weight", 0.33, _descriptor("Weight alpha of the sensitivity penalty; 0 plans time-optimally.",
                                      floats=(0.0, 1000.0))),
    ("risk.time_budget", 0.0, _descriptor(
        "0: plan with risk.weight. Else a factor F >= 1: the lowest-risk plan with t_f <= F x the nominal "
        "travel time (a cold plan searches the weight; warm re-solves keep it).", floats=(0.0, 100.0))),
    ("risk.max_collision_probability", 0.0, _descriptor(
        "0: plan with risk.weight. Else P in (0, 1): the fastest plan with collision probability <= P, or "
        "status risk_unattainable with the safest plan found (a cold plan searches the weight).",
        floats=(0.0, 1.0))),
    ("risk.mode", "rcs", _descriptor("Sensitivity penalty.", choices=PENALTY_MODES)),
    ("risk.relevance", "logistic_derivative", _descriptor("Relevance function of the rcs penalty.",
                                                          choices=tuple(RELEVANCE))),
    ("risk.constraint_power", 1.0, _descriptor(
        "Distance power lambda of the collision constraint r^lambda - d^lambda <= 0.",
        read_only=True, floats=(0.1, 10.0))),
    ("intervals", 40, _descriptor("Control intervals of the transcription.", read_only=True, ints=(2, 400))),
    ("substeps", 4, _descriptor("RK4 sub-steps per interval; the collision constraints hold at each.",
                                read_only=True, ints=(1, 20))),
    ("multistart.max_starts", 4, _descriptor(
        "Most initial guesses (homotopy classes) of a cold plan.", read_only=True, ints=(1, 32))),
    ("solver.max_time_s", 1.0, _descriptor("Wall-time limit of one solve (one start of a plan), s.", read_only=True,
                                           floats=(0.01, 600.0))),
    ("solver.codegen", True, _descriptor(
        "Compile the solver's functions to C with the machine's C compiler, in a background process, cached "
        "on disk by problem structure (about a second per structure); plans use the interpreted functions "
        "until the compiled ones are ready, and without a compiler.", read_only=True)),
    ("replan_rate_hz", 10.0, _descriptor("Highest planning rate; plans only follow changes, Hz.",
                                        floats=(0.01, 200.0))),
    ("replan.settle_s", 0.005, _descriptor(
        "After a change, wait this long without another message before planning, so that one update of "
        "many tracks makes one plan, s.", floats=(0.0, 1.0))),
    ("replan.drift_tolerance", 0.5, _descriptor(
        "Replan when the robot is farther than this from where the plan puts it now, m.", floats=(0.001, 1000.0))),
    ("obstacle_timeout_s", 2.0, _descriptor(
        "A track (or the cloud snapshot) is dropped after this long without an update, s.",
        floats=(0.01, 86400.0))),
    ("default_velocity_variance", 0.05, _descriptor(
        "Velocity variance of each component when a message gives none (all-zero covariance), m^2/s^2.",
        floats=(0.0, 100.0))),
    ("max_obstacles", 20, _descriptor(
        "Most obstacles in one plan; the ones closest to the current plan (or to the straight start-goal "
        "segment) are kept. The problem is built once, at start-up, with this many obstacle slots: any count "
        "up to it plans with no new build, and it can be lowered, not raised, at run time.", ints=(0, 64))),
    ("startup.wait_for_obstacles_s", 0.5, _descriptor(
        "The first plan waits up to this long after start-up for obstacle data, so that the first (latched) "
        "plan sees the obstacles already published, s.", floats=(0.0, 60.0))),
    ("workspace_radius_m", 1000.0, _descriptor(
        "A goal farther than this from the robot is refused (WARN), m.", floats=(1.0, 1e6))),
    ("max_travel_time_s", 3600.0, _descriptor(
        "A goal the robot cannot reach within this time at max_speed, and a plan that takes longer, are "
        "refused (WARN), s.", floats=(1.0, 1e6))),
    ("max_future_s", 0.5, _descriptor(
        "An obstacle estimate stamped more than this ahead of the node's clock is rejected (as is one older "
        "than obstacle_timeout_s), s.", floats=(0.0, 60.0))),
    ("max_obstacle_speed", 20.0, _descriptor(
        "An obstacle estimate faster than this is rejected as implausible, m/s.", floats=(0.01, 1000.0))),
    ("max_velocity_variance", 100.0, _descriptor(
        "An obstacle velocity variance above this is rejected as implausible, m^2/s^2.", floats=(0.0, 1e6))),
    ("max_cloud_points", 10000, _descriptor(
        "A PointCloud2 with more points than this is rejected whole.", ints=(1, 10_000_000))),
    ("monte_carlo.samples", 1000, _descriptor(
        "Monte Carlo samples of the collision probability of each plan; 0 skips it.", ints=(0, 1_000_000))),
    ("monte_carlo.seed", 0, _descriptor("Seed of the Monte Carlo samples.", ints=(0, 2**31 - 1))),
)


def check_parameter(name: str, value: object) -> str | None:
    """Why ``value`` is not valid for parameter ``name`` (beyond the descriptor's range), or None."""
    if name == "risk.mode" and value not in PENALTY_MODES:
        return f"risk.mode: unknown penalty mode {value!r}; expected one of {list(PENALTY_MODES)}"
    if name == "risk.relevance" and value not in RELEVANCE:
        return f"risk.relevance: unknown relevance {value!r}; expected one of {list(RELEVANCE)}"
    if name == "agent_model" and value not in NODE_AGENT_MODELS:
        return f"agent_model: unknown model {value!r}; expected one of {list(NODE_AGENT_MODELS)}"
    if name == "frame_id" and not (isinstance(value, str) and value):
        return "frame_id: must not be empty"
    if name == "risk.time_budget" and isinstance(value, float) and 0.0 < value < 1.0:
        return f"risk.time_budget: 0 (off) or a factor >= 1 of the nominal travel time, got {value}"
    if name == "risk.max_collision_probability" and isinstance(value, float) and value >= 1.0:
        return f"risk.max_collision_probability: 0 (off) or a probability in (0, 1), got {value}"
    if name == "goal_heading" and value not in GOAL_HEADING_MODES:
        return f"goal_heading: expected one of {list(GOAL_HEADING_MODES)}, got {value!r}"
    if name == "robot_frame_offsets":
        try:
            parse_frame_offsets(value)
        except ValueError as exc:
            return str(exc)
    if name == "start":
        values = list(value) if isinstance(value, (list, tuple, array.array)) else []
        if len(values) != 2 or not all(isinstance(v, float) and math.isfinite(v) for v in values):
            return f"start: expected two finite numbers [x, y], got {list(values) or value!r}"
        if any(abs(v) > START_LIMIT_M for v in values):
            return f"start: each coordinate must be within +-{START_LIMIT_M:g} m, got {list(values)}"
    return None


def parse_frame_offsets(entries) -> dict[str, tuple[float, float, float]]:
    """``robot_frame_offsets`` as {frame: (x, y, yaw)}; empty strings are ignored. ValueError names the entry."""
    out: dict[str, tuple[float, float, float]] = {}
    for entry in list(entries or []):
        text = str(entry).strip()
        if not text:
            continue
        parts = text.split()
        try:
            if len(parts) != 4:
                raise ValueError
            x, y, yaw = (float(v) for v in parts[1:])
        except ValueError:
            raise ValueError(f"robot_frame_offsets: {text!r}: expected 'frame x y yaw'") from None
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ValueError(f"robot_frame_offsets: {text!r}: values must be finite")
        out[parts[0]] = (x, y, yaw)
    return out
