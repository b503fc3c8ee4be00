"""rcs_planner_node: plans desensitized open-loop paths among tracked moving obstacles.

Topics (relative names, so a namespace moves them all; ``/diagnostics`` is absolute):

====================  =====================================  ==============================================
``obstacles``         sub nav_msgs/Odometry                   one tracked obstacle per message, best effort
``obstacles_cloud``   sub sensor_msgs/PointCloud2             a snapshot of all obstacles, best effort
``goal_pose``         sub geometry_msgs/PoseStamped           the goal (x, y), reliable
``odom``              sub nav_msgs/Odometry                   the robot; the start of every plan, best effort
``plan``              pub nav_msgs/Path                       reliable, transient local, depth 1
``plan_trajectory``   pub trajectory_msgs/MultiDOFJointTrajectory  reliable, transient local, depth 1
``plan_markers``      pub visualization_msgs/MarkerArray      reliable, transient local, depth 1
``/diagnostics``      pub diagnostic_msgs/DiagnosticArray     reliable, volatile, depth 10
====================  =====================================  ==============================================

Callbacks only validate, adapt (:mod:`msg_adapters`) and store
(:mod:`rcs_planner.tracks`). The node plans when something changed since the last plan: a
new goal, new obstacle estimates (or tracks timing out), a parameter that shapes the plan,
or the robot drifting more than ``replan.drift_tolerance`` from where the current plan
puts it now; and at most ``replan_rate_hz`` times a second. A change starts a short one-shot
settle timer: a goal or a cloud snapshot is complete and plans with the next executor
turn; a track waits ``replan.settle_s``, restarted by every track message, so that the
messages of one tracker update (one Odometry per track) make one plan. When it fires and
the last plan began at least one period ago, the node plans at once. Otherwise the
periodic timer, restarted at every plan, plans one period after the last one. The periodic
timer also checks the drift and the track timeouts. Odometry tracks and the latest cloud
snapshot are kept apart and merged at planning time, every estimate propagated along its
nominal velocity from its stamp to the planning time. A track (or the snapshot) is dropped
after ``obstacle_timeout_s`` of node-clock time without an update; time spent planning
does not count, because while a solve blocks the executor the fresh messages wait in the
subscription queue. The previous plan, shifted to now, warm-starts the next solve. The
path and trajectory are published as soon as the solve ends; the Monte Carlo collision
probability follows in the markers and diagnostics. The planning runs in the timer
callback of this (single-threaded) node; subscriptions queue meanwhile.

Without ``odom``, the parameter ``start`` is the robot position; the drift check is then
off and the previous plan warm-starts the next one unshifted (the robot is not moving).

Failures never stop the node and never replace the last good plan: they are reported on
``/diagnostics`` and in throttled warnings. See ``config/rcs_planner.yaml`` for the
parameters; those that fix the structure of the optimisation problem are read-only.
"""

from __future__ import annotations

import array
import math
from collections import deque
from dataclasses import dataclass

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from msg_adapters import (
    DIAGNOSTIC_KEYS,
    diagnostics_from_plan,
    diagnostics_status,
    markers_from_plan,
    obstacle_from_odometry,
    obstacles_from_pointcloud,
    path_from_plan,
    robot_state_from_odometry,
    trajectory_from_plan,
)
from rcs_planner.plan import Plan
from rcs_planner.planner import PlannerSettings, ScenePlanner, plan_risk
from rcs_planner.relevance import RELEVANCE
from rcs_planner.scene import Agent, MonteCarloConfig, RiskConfig, Scene, validate_scene
from rcs_planner.sensitivity import PENALTY_MODES
from rcs_planner.solver import SolverOptions
from rcs_planner.tracks import (
    CloudSnapshot,
    TrackTable,
    drift,
    inside_safe_distance,
    reference_path,
    select_relevant,
)

#: agent models the node plans for (the ``line`` model needs obstacle tracks with a width,
#: which neither message carries)
NODE_AGENT_MODELS = ("unicycle", "constant_speed")

# ----------------------------------------------------------------------------- QoS
#: tracked obstacles: best effort (matches reliable and best-effort trackers); deep enough to
#: keep the latest message of every track while a solve blocks the executor
OBSTACLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
#: obstacle clouds: only the newest snapshot matters
CLOUD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
#: robot odometry: only the newest state matters
ODOM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
#: goals are rare and must not be lost; volatile so that volatile publishers (rviz) match
GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: plan, trajectory and markers: latched, so late subscribers get the current plan
PLAN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: diagnostics as diagnostic_updater publishes them
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)

#: parameters whose change makes the next timer tick replan
REPLAN_PARAMETERS = frozenset({
    "max_speed", "safe_distance", "start", "risk.weight", "risk.mode", "risk.relevance", "max_obstacles",
    "default_velocity_variance", "monte_carlo.samples", "monte_carlo.seed", "goal_tolerance",
})

#: settle time after a complete input (goal, cloud snapshot): plan with the next executor turn, s
SNAPSHOT_SETTLE_S = 1e-4
#: seconds between two warnings of one kind
WARN_THROTTLE_S = 2.0
#: the last diagnostic status is republished when nothing was published for this long
DIAGNOSTICS_PERIOD_S = 1.0

#: extra diagnostic keys after DIAGNOSTIC_KEYS
EXTRA_DIAGNOSTIC_KEYS = ("dropped_obstacles", "rejected_messages", "published_plans", "plan_start_s",
                         "min_clearance_m", "trigger")

_OK, _WARN, _ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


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
    ("start", [0.0, 0.0], _descriptor("Robot position [x, y] in frame_id used while no odom has arrived, m.")),
    ("goal_tolerance", 0.2, _descriptor(
        "The goal counts as reached (no more plans) when the robot is this close to it, m; 0 never.",
        floats=(0.0, 100.0))),
    ("risk.weight", 0.33, _descriptor("Weight alpha of the sensitivity penalty; 0 plans time-optimally.",
                                      floats=(0.0, 1000.0))),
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
    ("solver.max_time_s", 1.0, _descriptor("Ipopt wall-time limit per solve, s.", read_only=True,
                                           floats=(0.01, 600.0))),
    ("solver.codegen", False, _descriptor(
        "Compile the NLP functions to C with the machine's C compiler, in the background and cached on disk "
        "by problem structure; plans use the interpreted functions until the compiled ones are ready. "
        "The build takes minutes, and much memory for many obstacles.", read_only=True)),
    ("replan_rate_hz", 2.0, _descriptor("Highest planning rate; plans only follow changes, Hz.",
                                        floats=(0.01, 50.0))),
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
    ("max_obstacles", 10, _descriptor(
        "Most obstacles in one plan; the ones closest to the current plan (or to the straight start-goal "
        "segment) are kept. Every obstacle count has its own NLP, built on first use.", ints=(0, 64))),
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
    if name == "start":
        values = list(value) if isinstance(value, (list, tuple, array.array)) else []
        if len(values) != 2 or not all(isinstance(v, float) and math.isfinite(v) for v in values):
            return f"start: expected two finite numbers [x, y], got {list(values) or value!r}"
    return None


@dataclass(frozen=True)
class _Settings:
    """The changeable parameters, read once per planning cycle."""

    max_speed: float
    safe_distance: float
    start: tuple[float, float]
    goal_tolerance: float
    weight: float
    mode: str
    relevance: str
    constraint_power: float
    drift_tolerance: float
    timeout: float
    max_obstacles: int
    samples: int
    seed: int


class RcsPlannerNode(Node):
    """The planner node; see the module docstring for its interface."""

    def __init__(self, node_name: str = "rcs_planner", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        # validation runs for the declared defaults and overrides too, so register it first
        self.add_on_set_parameters_callback(self._validate_parameters)
        try:
            for name, default, descriptor in PARAMETERS:
                self.declare_parameter(name, default, descriptor)
        except ParameterException:  # a bad override (params file, command line): no half-made node
            self.destroy_node()
            raise
        self.frame_id: str = self.get_parameter("frame_id").value
        self.agent_model: str = self.get_parameter("agent_model").value
        self.planner = ScenePlanner(PlannerSettings(
            intervals=self.get_parameter("intervals").value,
            substeps=self.get_parameter("substeps").value,
            max_starts=self.get_parameter("multistart.max_starts").value,
            monte_carlo=False,  # computed here, with the (changeable) sample count
            solver=SolverOptions(max_time_s=self.get_parameter("solver.max_time_s").value,
                                 codegen=self.get_parameter("solver.codegen").value),
        ))
        self.status_name = self.get_fully_qualified_name().lstrip("/")

        # stored inputs
        self._tracks = TrackTable()
        self._cloud: CloudSnapshot | None = None
        self._goal: tuple[float, float] | None = None
        self._robot: tuple[float, float] | None = None  # from odom
        self._dirty: set[str] = set()
        #: node-clock seconds spent planning so far; while a solve blocks the executor, fresh
        #: messages wait in the queues, so that time does not count towards obstacle_timeout_s
        self._busy = 0.0

        #: results, for introspection (tests, tools): the last published plan, its start time
        #: (node clock, s) and the scene it was planned for (obstacles at the plan start)
        self.last_plan: Plan | None = None
        self.last_plan_start: float = 0.0
        self.last_scene: Scene | None = None
        #: the recent published plans as (start time, plan, scene), newest last
        self.history: deque[tuple[float, Plan, Scene]] = deque(maxlen=64)
        self._plan_goal: tuple[float, float] | None = None
        self.published_plans = 0
        self.rejected_messages = 0
        self.last_rejection = ""
        #: the latest rejection texts, newest last
        self.rejections: deque[str] = deque(maxlen=32)
        self.dropped_obstacles = 0
        #: the last diagnostic status (level, status key, message)
        self.last_status: tuple[bytes, str, str] = (_OK, "starting", "")
        self._last_state: str | None = None
        self._last_diagnostics: DiagnosticArray | None = None
        self._last_diagnostics_time = -math.inf
        self._loggers: dict[str, RcutilsLogger] = {}

        self.create_subscription(Odometry, "obstacles", self._on_obstacle, OBSTACLE_QOS)
        self.create_subscription(PointCloud2, "obstacles_cloud", self._on_cloud, CLOUD_QOS)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, GOAL_QOS)
        self.create_subscription(Odometry, "odom", self._on_odom, ODOM_QOS)
        self._plan_pub = self.create_publisher(Path, "plan", PLAN_QOS)
        self._trajectory_pub = self.create_publisher(MultiDOFJointTrajectory, "plan_trajectory", PLAN_QOS)
        self._markers_pub = self.create_publisher(MarkerArray, "plan_markers", PLAN_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self._timer = self.create_timer(1.0 / self.get_parameter("replan_rate_hz").value, self._on_timer)
        #: one-shot: restarted by every change, plans when no message came for replan.settle_s
        self._settle = self.create_timer(SNAPSHOT_SETTLE_S, self._on_settle, autostart=False)
        #: node-clock start of the last planning attempt, and of the oldest change not planned for
        self._last_attempt = -math.inf
        self._dirty_since = -math.inf
        self._heartbeat = self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_heartbeat)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self.get_logger().info(
            f"planning in frame {self.frame_id!r} for a {self.agent_model} robot "
            f"({self.planner.settings.intervals} intervals, up to {self.planner.settings.max_starts} starts)")

    # ------------------------------------------------------------------ parameters
    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        reasons = [r for r in (check_parameter(p.name, p.value) for p in parameters) if r]
        return SetParametersResult(successful=not reasons, reason="; ".join(reasons))

    def _after_set_parameters(self, parameters: list[Parameter]) -> None:
        for p in parameters:
            if p.name in REPLAN_PARAMETERS:
                self._changed(f"parameter {p.name}")
            elif p.name == "replan_rate_hz":
                self._timer.timer_period_ns = int(1e9 / p.value)

    def _settings(self) -> _Settings:
        def get(name: str):
            return self.get_parameter(name).value

        return _Settings(
            max_speed=get("max_speed"), safe_distance=get("safe_distance"), start=tuple(get("start")),
            goal_tolerance=get("goal_tolerance"), weight=get("risk.weight"), mode=get("risk.mode"),
            relevance=get("risk.relevance"), constraint_power=get("risk.constraint_power"),
            drift_tolerance=get("replan.drift_tolerance"), timeout=get("obstacle_timeout_s"),
            max_obstacles=get("max_obstacles"), samples=get("monte_carlo.samples"), seed=get("monte_carlo.seed"),
        )

    # ------------------------------------------------------------------ callbacks: validate, adapt, store
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _reject(self, text: str) -> None:
        self.rejected_messages += 1
        self.last_rejection = text
        self.rejections.append(text)
        self._warn("rejected_frame" if "frame_id" in text else "rejected_value", text)

    def _on_obstacle(self, msg: Odometry) -> None:
        try:
            obstacle, stamp = obstacle_from_odometry(
                msg, self.get_parameter("default_velocity_variance").value, self.frame_id)
        except ValueError as exc:
            self._reject(f"obstacles: {exc}")
            return
        now = self._now()
        self._tracks.update(obstacle, stamp if stamp > 0.0 else now, now - self._busy)  # unstamped: seen now
        self._changed("obstacles")

    def _on_cloud(self, msg: PointCloud2) -> None:
        try:
            obstacles, stamp = obstacles_from_pointcloud(
                msg, self.get_parameter("default_velocity_variance").value, self.frame_id)
        except ValueError as exc:
            self._reject(f"obstacles_cloud: {exc}")
            return
        now = self._now()
        self._cloud = CloudSnapshot.of(obstacles, stamp if stamp > 0.0 else now, now - self._busy)
        self._changed("obstacles", complete=True)

    def _on_goal(self, msg: PoseStamped) -> None:
        if msg.header.frame_id != self.frame_id:
            self._reject(f"goal_pose: header.frame_id: frame {msg.header.frame_id!r} differs from planning frame "
                         f"{self.frame_id!r}; transforming between frames needs tf2, which this install does not have")
            return
        p = msg.pose.position
        goal = (float(p.x), float(p.y))
        for name, value in zip(("x", "y"), goal):
            if not math.isfinite(value):
                self._reject(f"goal_pose: pose.position.{name} is {value}")
                return
        if goal != self._goal:
            self._goal = goal
            self._changed("goal", complete=True)

    def _on_odom(self, msg: Odometry) -> None:
        try:
            xy, _yaw, _speed, _stamp = robot_state_from_odometry(msg, self.frame_id)
        except ValueError as exc:
            self._reject(f"odom: {exc}")
            return
        self._robot = (float(xy[0]), float(xy[1]))

    def _changed(self, reason: str, complete: bool = False) -> None:
        """Record a change and (re)start the settle timer; at once for a ``complete`` input (a goal, a
        snapshot), after ``replan.settle_s`` for one that may be part of an update (a track)."""
        if not self._dirty:
            self._dirty_since = self._now()
        self._dirty.add(reason)
        settle = SNAPSHOT_SETTLE_S if complete else self.get_parameter("replan.settle_s").value
        self._settle.timer_period_ns = int(1e9 * max(settle, SNAPSHOT_SETTLE_S))
        self._settle.reset()

    # ------------------------------------------------------------------ planning
    def _on_settle(self) -> None:
        self._settle.cancel()
        period = 1.0 / self.get_parameter("replan_rate_hz").value
        if self._now() - self._last_attempt >= period:
            self._step()
        # else: the periodic timer, restarted at the last plan, plans one period after it

    def _expire(self, now: float, timeout: float) -> None:
        age_clock = now - self._busy  # receive times are on this clock
        if self._tracks.expire(age_clock, timeout):
            self._dirty.add("obstacles")
        if self._cloud is not None and self._cloud.expired(age_clock, timeout):
            self._cloud = None
            self._dirty.add("obstacles")

    def _robot_position(self, s: _Settings) -> tuple[float, float]:
        return self._robot if self._robot is not None else s.start

    def _on_timer(self) -> None:
        # messages of one update are still arriving: the settle timer plans after the last one
        # (unless they keep coming, then this tick plans with what is there)
        settle = self.get_parameter("replan.settle_s").value
        if self._dirty and not self._settle.is_canceled() and self._now() - self._dirty_since < 2.0 * settle:
            return
        self._step()

    def _step(self) -> None:
        """Expire tracks, check the goal and the drift, and plan if something changed."""
        now = self._now()
        s = self._settings()
        self._expire(now, s.timeout)
        if self._goal is None:
            self._report_state(_OK, "waiting_for_goal", "waiting for a goal on goal_pose", now, s)
            return
        robot = self._robot_position(s)
        if s.goal_tolerance > 0.0 and math.dist(robot, self._goal) <= s.goal_tolerance:
            self._dirty.clear()
            self._report_state(_OK, "goal_reached", f"goal {self._goal} reached", now, s)
            return
        if not self._dirty and self._robot is not None and self.last_plan is not None \
                and self._plan_goal == self._goal:
            off = drift(self.last_plan, self.last_plan_start, now, robot)
            if off > s.drift_tolerance:
                self._dirty.add(f"drift {off:.2f} m")
        if not self._dirty:
            return
        trigger = ", ".join(sorted(self._dirty))
        self._dirty.clear()
        self._settle.cancel()
        self._last_attempt = now
        try:
            self._plan(now, s, robot, self._goal, trigger)
        finally:
            self._busy += max(self._now() - now, 0.0)
            self._timer.reset()  # the next periodic check one period after this plan

    def _warm_start(self, now: float) -> tuple[Plan | None, float]:
        plan = self.last_plan
        if plan is None or self._plan_goal != self._goal:
            return None, 0.0
        shift = now - self.last_plan_start if self._robot is not None else 0.0
        if shift >= plan.travel_time:
            return None, 0.0
        return plan, max(shift, 0.0)

    def _plan(self, now: float, s: _Settings, robot: tuple[float, float], goal: tuple[float, float],
              trigger: str) -> None:
        estimates = self._tracks.estimates() + (list(self._cloud.estimates) if self._cloud else [])
        obstacles = [e.at(now) for e in estimates]
        warm, shift = self._warm_start(now)
        ref_t, ref_xy = reference_path(robot, goal, s.max_speed, warm, shift)
        kept, dropped = select_relevant(obstacles, s.safe_distance, s.max_obstacles, ref_t, ref_xy)
        self.dropped_obstacles = len(dropped)
        if dropped:
            self._warn("dropped_obstacles", f"{len(obstacles)} obstacles exceed max_obstacles = {s.max_obstacles}: "
                                  f"dropped the {len(dropped)} least relevant ({', '.join(o.id for o in dropped)})")
        info = {"obstacles": len(kept), "mode": s.mode, "weight": s.weight, "trigger": trigger}
        blocker = inside_safe_distance(robot, kept, s.safe_distance)
        if blocker is not None:
            self._report_problem(_ERROR, "robot_in_obstacle",
                                 f"robot at ({robot[0]:.2f}, {robot[1]:.2f}) is inside the safe distance of "
                                 f"obstacle {blocker.id!r}; no plan", now, info)
            return
        blocker = inside_safe_distance(goal, kept, s.safe_distance)
        if blocker is not None:
            self._report_problem(_WARN, "goal_in_obstacle",
                                 f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is inside the safe distance of obstacle "
                                 f"{blocker.id!r} now; no plan until it moves away", now, info)
            return
        scene = Scene(
            name=self.status_name,
            agent=Agent(model=self.agent_model, start=robot, goal=goal, max_speed=s.max_speed),
            safe_distance=s.safe_distance,
            obstacles=tuple(kept),
            risk=RiskConfig(weight=s.weight, mode=s.mode, relevance=s.relevance, constraint_power=s.constraint_power),
            monte_carlo=MonteCarloConfig(samples=max(s.samples, 1), seed=s.seed),
        )
        try:
            validate_scene(scene)
            plan = self.planner.plan(scene, warm_start=warm, shift=shift)
        except Exception as exc:  # the planner must never take the node down; report and carry on
            self._report_problem(_ERROR, "error", f"planning failed: {type(exc).__name__}: {exc}", now, info)
            return
        if not rclpy.ok(context=self.context):  # shutting down while the solve ran
            return
        if not plan.solved:
            keep = "keeping the last good plan" if self.last_plan is not None else "no plan yet"
            self._report_plan(plan, None, f"solve {plan.status.value} after {plan.solve_time * 1e3:.0f} ms; {keep}",
                              now, info)
            self._warn("solve_failed", f"solve {plan.status.value} ({trigger}); {keep}")
            return
        # the path first; its collision probability (for the markers and diagnostics) after it
        self._plan_pub.publish(path_from_plan(plan, self.frame_id, now))
        self._trajectory_pub.publish(trajectory_from_plan(plan, self.frame_id, now))
        if s.samples > 0:
            try:
                plan.collision_probability = plan_risk(scene, plan)
            except Exception as exc:  # a plan without P_c is still a plan
                self._warn("risk_failed", f"collision probability failed: {type(exc).__name__}: {exc}")
        self._markers_pub.publish(markers_from_plan(plan, scene.obstacles,
                                                    [scene.safe_distance_of(o) for o in scene.obstacles],
                                                    self.frame_id, now, namespace=self.status_name))
        if self._plan_goal != goal:
            self.get_logger().info(f"first plan to goal ({goal[0]:.2f}, {goal[1]:.2f}): {plan.travel_time:.2f} s, "
                                   f"{len(kept)} obstacles, solved in {plan.solve_time * 1e3:.0f} ms")
        self.last_plan, self.last_plan_start, self.last_scene = plan, now, scene
        self.history.append((now, plan, scene))
        self._plan_goal = goal
        self.published_plans += 1
        self._report_plan(plan, _OK, f"plan {plan.travel_time:.2f} s with {len(kept)} obstacles", now, info)

    # ------------------------------------------------------------------ reporting
    def _warn(self, kind: str, text: str) -> None:
        """A warning throttled per kind (rejected frame, invalid value, dropped obstacles, ...).

        rclpy throttles per call site and logger object, so each kind logs through its own child
        logger (``rcs_planner.<kind>``).
        """
        if kind not in self._loggers:
            self._loggers[kind] = self.get_logger().get_child(kind)
        self._loggers[kind].warning(text, throttle_duration_sec=WARN_THROTTLE_S)

    def _extra_values(self, plan: Plan | None, trigger: str) -> dict[str, str]:
        return {
            "dropped_obstacles": str(self.dropped_obstacles),
            "rejected_messages": str(self.rejected_messages),
            "published_plans": str(self.published_plans),
            "plan_start_s": f"{self.last_plan_start:.9f}" if self.last_plan is not None else "nan",
            "min_clearance_m": f"{plan.min_clearance:.6g}" if plan is not None else "nan",
            "trigger": trigger,
        }

    def _publish_diagnostics(self, msg: DiagnosticArray, now: float) -> None:
        self._diagnostics_pub.publish(msg)
        self._last_diagnostics, self._last_diagnostics_time = msg, now

    def _report_plan(self, plan: Plan, level: bytes | None, message: str, now: float, info: dict) -> None:
        msg = diagnostics_from_plan(plan, self.status_name, level=level, message=message,
                                    obstacles=info["obstacles"], mode=info["mode"], weight=info["weight"],
                                    stamp_s=now)
        status = msg.status[0]
        status.values.extend(KeyValue(key=k, value=v) for k, v in self._extra_values(plan, info["trigger"]).items())
        self.last_status = (status.level, plan.status.value, message)
        self._last_state = None
        self._publish_diagnostics(msg, now)

    def _report_problem(self, level: bytes, key: str, message: str, now: float, info: dict) -> None:
        values = dict.fromkeys(DIAGNOSTIC_KEYS, "nan")
        values.update(status=key, obstacles=str(info["obstacles"]), mode=info["mode"],
                      weight=f"{float(info['weight']):.6g}")
        values.update(self._extra_values(None, info["trigger"]))
        self.last_status = (level, key, message)
        self._last_state = None
        self._publish_diagnostics(diagnostics_status(self.status_name, level, message, values, now), now)
        self._warn(key, message)

    def _report_state(self, level: bytes, key: str, message: str, now: float, s: _Settings) -> None:
        """Report an idle state once when it begins (the heartbeat repeats it)."""
        if self._last_state == key:
            return
        self._last_state = key
        values = dict.fromkeys(DIAGNOSTIC_KEYS, "nan")
        values.update(status=key, obstacles=str(len(self._tracks) + len(self._cloud.estimates if self._cloud else ())),
                      mode=s.mode, weight=f"{s.weight:.6g}")
        values.update(self._extra_values(None, ""))
        self.last_status = (level, key, message)
        self._publish_diagnostics(diagnostics_status(self.status_name, level, message, values, now), now)

    def _on_heartbeat(self) -> None:
        now = self._now()
        if self._last_diagnostics is None or now - self._last_diagnostics_time < 0.9 * DIAGNOSTICS_PERIOD_S:
            return
        msg = self._last_diagnostics
        msg.header.stamp = self.get_clock().now().to_msg()
        self._publish_diagnostics(msg, now)


def main(args: list[str] | None = None) -> None:
    """Run the planner node until SIGINT or SIGTERM."""
    rclpy.init(args=args)
    node = None
    failed = False
    try:
        node = RcsPlannerNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # rclpy's signal handler shuts the context down from another thread, at any moment: a
        # publish or the executor's next wait set then raises RCLError (a RuntimeError). That is
        # the shutdown asked for, not a failure.
        if rclpy.ok():
            raise
    except ParameterException as exc:  # bad parameter value at start-up: say which, without a traceback
        get_logger("rcs_planner").fatal(f"invalid parameters: {exc}")
        failed = True
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if failed:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
