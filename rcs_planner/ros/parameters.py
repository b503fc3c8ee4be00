"""The parameters of rcs_planner_node and fake_obstacle_publisher: one table each.

:data:`PLANNER_PARAMETERS` and :data:`FAKE_PUBLISHER_PARAMETERS` are the one specification of
every parameter: name, type (the default's), default, range or choices, read-only flag and
description. The nodes declare their parameters from them (:func:`descriptor`), the checks
that a descriptor cannot express come from them (:func:`check_parameter`), and
``config/rcs_planner.yaml`` and the README's parameter table are generated from them::

    python -m rcs_planner.ros.parameters --yaml > config/rcs_planner.yaml
    python -m rcs_planner.ros.parameters --markdown   # the README table

A test checks that both files match the tables.
"""

from __future__ import annotations

import argparse
import array
import math
from collections.abc import Callable
from dataclasses import dataclass

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from rcs_planner.core.relevance import RELEVANCE
from rcs_planner.core.sensitivity import PENALTY_MODES
from rcs_planner.core.sqp import SqpOptions
from rcs_planner.planning.budget import MAX_SOLVES
from rcs_planner.planning.planner import REAL_TIME_FEASIBILITY_TOL, REAL_TIME_TOL, PlannerSettings
from rcs_planner.planning.scene import OBSTACLE_WEIGHTS, RiskConfig

#: agent models the node plans for (the ``line`` model needs obstacle tracks with a width,
#: which neither message carries)
NODE_AGENT_MODELS = ("unicycle", "constant_speed")

#: how the goal pose's orientation is used
GOAL_HEADING_MODES = ("ignore", "respect")

#: the fake publisher's message forms
FAKE_MODES = ("odometry", "pointcloud")

#: the bound of each coordinate of the ``start`` parameter, m
START_LIMIT_M = 1e7


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: its name, default (which fixes the type), summary (README and YAML), and checks."""

    name: str
    default: object
    #: one line for the README table and the YAML comment
    summary: str
    #: the descriptor's text (the summary when empty)
    description: str = ""
    #: an inclusive range of a double or an integer parameter
    floats: tuple[float, float] | None = None
    ints: tuple[int, int] | None = None
    #: the allowed values of a string parameter
    choices: tuple[str, ...] | None = None
    #: fixes the structure of the problem: set at start-up only
    read_only: bool = False
    #: what a change does: "replan" (plan again; a budget's change makes the planning worker search
    #: the budget again, :func:`rcs_planner.ros.worker.budget_of`)
    on_change: str = ""

    @property
    def type_name(self) -> str:
        """The ROS parameter type of the default."""
        d = self.default
        if isinstance(d, bool):
            return "bool"
        if isinstance(d, int):
            return "integer"
        if isinstance(d, float):
            return "double"
        if isinstance(d, str):
            return "string"
        if isinstance(d, list) and d and isinstance(d[0], str):
            return "string[]"
        return "double[]"

    def range_text(self) -> str:
        """The range or the choices, as text (empty when there is neither)."""
        if self.floats is not None:
            return f"[{self.floats[0]:g}, {self.floats[1]:g}]"
        if self.ints is not None:
            return f"[{self.ints[0]}, {self.ints[1]}]"
        if self.choices is not None:
            return " \\| ".join(self.choices)
        return ""


_P = ParameterSpec

#: every parameter of rcs_planner_node; the defaults are those of config/rcs_planner.yaml
PLANNER_PARAMETERS: tuple[ParameterSpec, ...] = (
    _P("autostart", True, "configure and activate at start-up; false: wait for the lifecycle transitions",
       "Configure and activate at start-up (no lifecycle manager needed); false: wait for the lifecycle "
       "transitions.", read_only=True),
    _P("frame_id", "map", "planning frame; obstacles, robot poses and goals in another frame are rejected (no tf2)",
       read_only=True),
    _P("agent_model", "unicycle", "robot model: unicycle (heading and speed controls) or constant_speed (heading)",
       choices=NODE_AGENT_MODELS, read_only=True),
    _P("max_speed", 1.0, "speed limit of the robot, m/s", floats=(0.01, 100.0), on_change="replan"),
    _P("safe_distance", 1.0, "distance to keep from every obstacle centre (unless a cloud point gives its own "
       "radius), m", floats=(0.01, 100.0), on_change="replan"),
    _P("start", [0.0, 0.0], f"robot position [x, y] in frame_id while no odom or pose has arrived, m; each "
       f"coordinate within +-{START_LIMIT_M:g}", on_change="replan"),
    _P("goal_tolerance", 0.2, "the goal counts as reached (no more plans) this close to the robot, m; 0 never",
       floats=(0.0, 100.0), on_change="replan"),
    _P("goal_heading", "ignore", "ignore the goal pose's orientation, or respect it: the plan ends with the goal "
       "yaw within goal_heading_tolerance", choices=GOAL_HEADING_MODES, on_change="replan"),
    _P("goal_heading_tolerance", 0.05, "tolerance of a respected goal heading, rad", floats=(0.001, 3.14),
       on_change="replan"),
    _P("robot_frame_offsets", [""], "fixed planar transforms for robot poses in other frames, one 'frame x y yaw' "
       "each: the pose of that frame's origin in frame_id (m, m, rad); no tf2", read_only=True),
    _P("make_plan.publish", False, "publish the plans made for ~/make_plan on plan as well (they are always "
       "returned)"),
    _P("risk.weight", 0.33, "weight alpha of the sensitivity penalty; 0 plans time-optimally",
       floats=(0.0, 1000.0), on_change="replan"),
    _P("risk.mode", "rcs", "sensitivity penalty", choices=PENALTY_MODES, on_change="replan"),
    _P("risk.relevance", "logistic_derivative", "relevance function of the rcs penalty",
       choices=tuple(RELEVANCE), on_change="replan"),
    _P("risk.obstacle_weights", "uniform", "per-obstacle weights of the penalty: uniform (Q = alpha I) or "
       "crossing_time (obstacle i weighted by (T/2 / t_i)^3, t_i its crossing time on the straight run); a budget "
       "search tries both", choices=OBSTACLE_WEIGHTS, on_change="replan"),
    _P("risk.track_relevance", False, "weight each obstacle's relevance by the robot's nearness to the obstacle's "
       "track, the line its one uncertain velocity component moves it along (an RCS variant; a budget search "
       "tries both)", on_change="replan"),
    _P("risk.relevance_spread", 0.0, "k: take each obstacle's relevance of g / s, s = sqrt(1 + (k sigma t)^2), "
       "sigma t the spread of its predicted position (an RCS variant; 0: the paper's; a budget search also tries "
       "it with the track relevance)", floats=(0.0, 100.0), on_change="replan"),
    _P("risk.track_width", 2.0, "W: the track relevance's width in safe distances r, its weight exp(-(d / (W r))^4) "
       "at a distance d from the obstacle's track (a budget search also tries a narrower one)",
       floats=(0.1, 100.0), on_change="replan"),
    _P("risk.constraint_power", 1.0, "distance power lambda of the collision constraint r^lambda - d^lambda <= 0",
       floats=(0.1, 10.0), read_only=True),
    _P("risk.time_budget", 0.0, "0: plan with risk.weight; a factor F >= 1: the lowest-risk plan with t_f <= F x "
       "the nominal travel time (a cold plan searches the weight and a factor per obstacle, warm re-solves keep "
       "them and the arrival time; a new goal or budget stops a running search)",
       floats=(0.0, 100.0), on_change="replan"),
    _P("risk.max_collision_probability", 0.0, "0: plan with risk.weight; P in (0, 1): the fastest plan with "
       "P_c <= P, or status risk_unattainable with the safest plan found", floats=(0.0, 1.0), on_change="replan"),
    _P("risk.max_solves", MAX_SOLVES, "bound on a budget search's solves (reported as budget_solves); fewer are "
       "faster and may find a riskier or slower plan", ints=(2, 100_000), on_change="replan"),
    _P("risk.max_search_time_s", 10.0, "bound on a budget search's wall time, s (checked before each solve and "
       "each path priced; 0: none): the best plan found by then is published, with budget_time_limited true (a "
       "plan published long after its start is stale for a moving robot)", floats=(0.0, 3600.0), on_change="replan"),
    _P("risk.publish_progress", True, "publish each better plan a budget search finds while it runs (each meets "
       "the budget; the nominal plan first under a time budget), so that a new goal has a plan at once; false: "
       "only the search's chosen plan"),
    _P("intervals", 40, "control intervals of the transcription", ints=(2, 400), read_only=True),
    _P("substeps", 4, "RK4 sub-steps per interval; the collision constraints hold at each", ints=(1, 20),
       read_only=True),
    _P("multistart.max_starts", 4, "most initial guesses (homotopy classes) of a cold plan", ints=(1, 32),
       read_only=True),
    _P("solver.max_time_s", 1.0, "wall-time limit of one solve (one start of a plan), s", floats=(0.01, 600.0),
       read_only=True),
    _P("solver.codegen", True, "compile the solver's functions to C in a background process, cached on disk by "
       "problem structure; interpreted until then, and without a compiler", read_only=True),
    _P("replan_rate_hz", 10.0, "highest planning rate; plans only follow changes, Hz", floats=(0.01, 200.0)),
    _P("replan.settle_s", 0.005, "after a change, wait this long without another message before planning, so "
       "that one update of many tracks makes one plan, s", floats=(0.0, 1.0)),
    _P("replan.drift_tolerance", 0.5, "replan when the robot is farther than this from where the plan puts it "
       "now, m", floats=(0.001, 1000.0)),
    _P("obstacle_timeout_s", 2.0, "a track (or the cloud snapshot) is dropped after this long without an "
       "update, s", floats=(0.01, 86400.0)),
    _P("default_velocity_variance", 0.05, "velocity variance of each component when a message gives none "
       "(all-zero covariance), m^2/s^2", floats=(0.0, 100.0), on_change="replan"),
    _P("max_obstacles", 20, "obstacle slots of the problem built at start-up: the most obstacles per plan (the "
       "most relevant are kept); can be lowered at run time, not raised", ints=(0, 64), on_change="replan"),
    _P("startup.wait_for_obstacles_s", 0.5, "the first plan waits up to this long after start-up for obstacle "
       "data, so that the first (latched) plan sees the obstacles already published, s", floats=(0.0, 60.0)),
    _P("workspace_radius_m", 1000.0, "a goal farther than this from the robot is refused (WARN), m",
       floats=(1.0, 1e6), on_change="replan"),
    _P("max_travel_time_s", 3600.0, "a goal not reachable within this time at max_speed, and a plan that takes "
       "longer, are refused (WARN), s", floats=(1.0, 1e6), on_change="replan"),
    _P("max_future_s", 0.5, "an obstacle estimate stamped more than this ahead of the node's clock is rejected "
       "(as is one older than obstacle_timeout_s), s", floats=(0.0, 60.0)),
    _P("max_obstacle_speed", 20.0, "an obstacle estimate faster than this is rejected as implausible, m/s",
       floats=(0.01, 1000.0)),
    _P("max_velocity_variance", 100.0, "an obstacle velocity variance above this is rejected as implausible, "
       "m^2/s^2", floats=(0.0, 1e6)),
    _P("max_cloud_points", 10000, "a PointCloud2 with more points than this is rejected whole",
       ints=(1, 10_000_000)),
    _P("monte_carlo.samples", 1000, "Monte Carlo samples of the collision probability of each plan when it is "
       "not exact; 0 skips it", ints=(0, 1_000_000), on_change="replan"),
    _P("monte_carlo.seed", 0, "seed of the Monte Carlo samples", ints=(0, 2**31 - 1), on_change="replan"),
)

#: every parameter of fake_obstacle_publisher
FAKE_PUBLISHER_PARAMETERS: tuple[ParameterSpec, ...] = (
    _P("scenario", "multi_n3.yaml", "scenario file, or the name of a reference scenario in config/scenarios",
       read_only=True),
    _P("mode", "odometry", "odometry: one Odometry per obstacle on obstacles; pointcloud: one PointCloud2 on "
       "obstacles_cloud", choices=FAKE_MODES),
    _P("rate_hz", 10.0, "publishing rate, Hz", floats=(0.1, 100.0), read_only=True),
    _P("frame_id", "map", "frame of every message", read_only=True),
    _P("seed", 0, "seed of the true obstacle velocities", read_only=True),
    _P("nominal_only", False, "move the obstacles with their nominal velocities", read_only=True),
    _P("publish_goal", True, "publish the scenario goal on goal_pose", read_only=True),
    _P("goal_period_s", 2.0, "period of goal republishing, s", floats=(0.1, 3600.0), read_only=True),
    _P("publish_robot", True, "publish a robot on odom that follows plan open loop", read_only=True),
    _P("robot_frame_id", "base_link", "child_frame_id of the robot odometry", read_only=True),
)

#: parameters whose change makes the node plan again
REPLAN_PARAMETERS = frozenset(p.name for p in PLANNER_PARAMETERS if p.on_change == "replan")
#: the parameters a budget search is made for (besides the scene): changing one stops a running search,
#: as a new goal does (the worker reuses a search for these values only: ``worker.budget_of``)
BUDGET_PARAMETERS = frozenset({"risk.time_budget", "risk.max_collision_probability", "risk.max_solves",
                               "risk.max_search_time_s"})

_SPECS = {p.name: p for p in PLANNER_PARAMETERS}


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: description, read-only flag, range and choices."""
    d = ParameterDescriptor(description=spec.description or spec.summary[0].upper() + spec.summary[1:] + ".",
                            read_only=spec.read_only)
    if spec.floats is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.floats[0]),
                                                     to_value=float(spec.floats[1]), step=0.0)]
    if spec.ints is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.ints[0]), to_value=int(spec.ints[1]), step=1)]
    if spec.choices is not None:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    return d


#: (name, default, descriptor) of every planner parameter, in declaration order
PARAMETERS: tuple[tuple[str, object, ParameterDescriptor], ...] = tuple(
    (p.name, p.default, descriptor(p)) for p in PLANNER_PARAMETERS)


def check_choice(spec: ParameterSpec, value: object) -> str | None:
    """Why ``value`` is not one of ``spec``'s choices, or None."""
    if spec.choices is not None and value not in spec.choices:
        return f"{spec.name}: unknown value {value!r}; expected one of {list(spec.choices)}"
    return None


def check_parameter(name: str, value: object) -> str | None:
    """Why ``value`` is not valid for planner parameter ``name`` (beyond the descriptor's range), or None."""
    spec = _SPECS.get(name)
    if spec is not None and (why := check_choice(spec, value)):
        return why
    check = _EXTRA_CHECKS.get(name)
    return check(value) if check is not None else None


def _check_frame_id(value: object) -> str | None:
    return None if isinstance(value, str) and value else "frame_id: must not be empty"


def _check_time_budget(value: object) -> str | None:
    if isinstance(value, float) and 0.0 < value < 1.0:
        return f"risk.time_budget: 0 (off) or a factor >= 1 of the nominal travel time, got {value}"
    return None


def _check_risk_budget(value: object) -> str | None:
    if isinstance(value, float) and value >= 1.0:
        return f"risk.max_collision_probability: 0 (off) or a probability in (0, 1), got {value}"
    return None


def _check_offsets(value: object) -> str | None:
    try:
        parse_frame_offsets(value)
    except ValueError as exc:
        return str(exc)
    return None


def _check_start(value: object) -> str | None:
    values = list(value) if isinstance(value, (list, tuple, array.array)) else []
    if len(values) != 2 or not all(isinstance(v, float) and math.isfinite(v) for v in values):
        return f"start: expected two finite numbers [x, y], got {list(values) or value!r}"
    if any(abs(v) > START_LIMIT_M for v in values):
        return f"start: each coordinate must be within +-{START_LIMIT_M:g} m, got {list(values)}"
    return None


#: the checks a descriptor cannot express, by parameter
_EXTRA_CHECKS: dict[str, Callable[[object], str | None]] = {
    "frame_id": _check_frame_id,
    "risk.time_budget": _check_time_budget,
    "risk.max_collision_probability": _check_risk_budget,
    "robot_frame_offsets": _check_offsets,
    "start": _check_start,
}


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


# ----------------------------------------------------------------------------- the values of one plan
@dataclass(frozen=True)
class NodeSettings:
    """The changeable parameters, read once per plan (or per message)."""

    max_speed: float
    safe_distance: float
    start: tuple[float, float]
    goal_tolerance: float
    weight: float
    mode: str
    relevance: str
    constraint_power: float
    obstacle_weights: str
    track_relevance: bool
    relevance_spread: float
    track_width: float
    drift_tolerance: float
    timeout: float
    max_obstacles: int
    samples: int
    seed: int
    workspace_radius: float
    max_travel_time: float
    max_future: float
    max_obstacle_speed: float
    max_velocity_variance: float
    max_cloud_points: int
    default_variance: float
    time_budget: float
    risk_budget: float
    max_solves: int
    max_search_time: float
    publish_progress: bool
    goal_heading: str
    goal_heading_tolerance: float

    @classmethod
    def read(cls, get: Callable[[str], object]) -> NodeSettings:
        """The settings from ``get(name)``, the value of a parameter."""
        return cls(
            max_speed=get("max_speed"), safe_distance=get("safe_distance"), start=tuple(get("start")),
            goal_tolerance=get("goal_tolerance"), weight=get("risk.weight"), mode=get("risk.mode"),
            relevance=get("risk.relevance"), constraint_power=get("risk.constraint_power"),
            obstacle_weights=get("risk.obstacle_weights"), track_relevance=get("risk.track_relevance"),
            relevance_spread=get("risk.relevance_spread"), track_width=get("risk.track_width"),
            drift_tolerance=get("replan.drift_tolerance"),
            timeout=get("obstacle_timeout_s"),
            max_obstacles=get("max_obstacles"), samples=get("monte_carlo.samples"), seed=get("monte_carlo.seed"),
            workspace_radius=get("workspace_radius_m"), max_travel_time=get("max_travel_time_s"),
            max_future=get("max_future_s"), max_obstacle_speed=get("max_obstacle_speed"),
            max_velocity_variance=get("max_velocity_variance"), max_cloud_points=get("max_cloud_points"),
            default_variance=get("default_velocity_variance"),
            time_budget=get("risk.time_budget"), risk_budget=get("risk.max_collision_probability"),
            max_solves=get("risk.max_solves"), max_search_time=get("risk.max_search_time_s"),
            publish_progress=get("risk.publish_progress"),
            goal_heading=get("goal_heading"), goal_heading_tolerance=get("goal_heading_tolerance"),
        )

    def risk(self) -> RiskConfig:
        """The risk settings of the node's scenes (``risk.*`` parameters; the budgets are not part of a scene)."""
        return RiskConfig(weight=self.weight, mode=self.mode, relevance=self.relevance,
                          constraint_power=self.constraint_power, obstacle_weights=self.obstacle_weights,
                          track_relevance=self.track_relevance, relevance_spread=self.relevance_spread,
                          track_width=self.track_width)


class SettingsReader:
    """A node's :class:`NodeSettings`, read from its parameters once after each change."""

    def __init__(self, get: Callable[[str], object]) -> None:
        self._get = get
        self._read: NodeSettings | None = None

    def __call__(self) -> NodeSettings:
        """The settings, read now if a parameter changed since the last read."""
        if self._read is None:
            self._read = NodeSettings.read(self._get)
        return self._read

    def changed(self) -> None:
        """Parameters changed: the next call reads them again."""
        self._read = None


def planner_settings(get: Callable[[str], object]) -> PlannerSettings:
    """The planner of the node's read-only parameters (``get(name)``: a parameter's value): SQP with
    ``max_obstacles`` slots, warm re-solves to real-time tolerances, P_c left to the worker."""
    return PlannerSettings(
        intervals=get("intervals"), substeps=get("substeps"), max_starts=get("multistart.max_starts"),
        monte_carlo=False,  # computed by the worker, with the (changeable) sample count
        method="sqp", slots=int(get("max_obstacles")),
        sqp=SqpOptions(max_time_s=get("solver.max_time_s"), codegen=get("solver.codegen")),
        warm_tol=REAL_TIME_TOL, warm_feasibility_tol=REAL_TIME_FEASIBILITY_TOL,
    )


# ----------------------------------------------------------------------------- generated files
def _yaml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return '""' if not value else value
    return repr(value)


def _yaml_section(key: str, specs: tuple[ParameterSpec, ...]) -> list[str]:
    lines = [f"{key}:", "  ros__parameters:"]
    opened: list[str] = []
    for spec in specs:
        *groups, leaf = spec.name.split(".")
        common = 0
        while common < min(len(groups), len(opened)) and groups[common] == opened[common]:
            common += 1
        opened = opened[:common]
        for g in groups[common:]:
            lines.append("    " + "  " * len(opened) + f"{g}:")
            opened.append(g)
        notes = " ".join((["(ro)"] if spec.read_only else []) + [spec.range_text().replace(" \\| ", " | ")]).strip()
        comment = f"{notes}: {spec.summary}" if notes else spec.summary
        lines.append("    " + "  " * len(opened) + f"{leaf}: {_yaml_value(spec.default)}  # {comment}")
    return lines


def render_yaml() -> str:
    """The text of ``config/rcs_planner.yaml``: every parameter at its default, with its range and summary."""
    head = [
        "# Parameters of rcs_planner_node and fake_obstacle_publisher, generated from their one specification",
        "# (rcs_planner/ros/parameters.py) by: python -m rcs_planner.ros.parameters --yaml",
        "# Loaded with --ros-args --params-file config/rcs_planner.yaml. The `/**:` key applies the planner's",
        "# parameters to the node under any name and namespace. Every value has the type of the parameter:",
        "# write doubles with a decimal point. (ro): read-only, set at start-up only; the others can be",
        "# changed at run time (ros2 param set ...) and the next plan uses them.",
    ]
    return "\n".join(head + _yaml_section("/**", PLANNER_PARAMETERS) + [""]
                     + _yaml_section("/**/fake_obstacle_publisher", FAKE_PUBLISHER_PARAMETERS)) + "\n"


def render_markdown(specs: tuple[ParameterSpec, ...] = PLANNER_PARAMETERS) -> str:
    """The README's table of ``specs``: parameter, type, default, range and meaning."""
    rows = ["| parameter | type | default | range | meaning |", "| --- | --- | --- | --- | --- |"]
    for p in specs:
        name = f"`{p.name}`" + (" (ro)" if p.read_only else "")
        rows.append(f"| {name} | {p.type_name} | `{_yaml_value(p.default)}` | {p.range_text()} | {p.summary} |")
    return "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Print the generated YAML or README tables."""
    parser = argparse.ArgumentParser(prog="python -m rcs_planner.ros.parameters", description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--yaml", action="store_true", help="config/rcs_planner.yaml")
    group.add_argument("--markdown", action="store_true", help="the README table of the planner's parameters")
    group.add_argument("--markdown-fake", action="store_true", help="the README table of the fake publisher's")
    args = parser.parse_args(argv)
    if args.yaml:
        print(render_yaml(), end="")
    else:
        print(render_markdown(PLANNER_PARAMETERS if args.markdown else FAKE_PUBLISHER_PARAMETERS), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
