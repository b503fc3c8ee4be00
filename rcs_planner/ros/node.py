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

The executor never waits on a solve. Callbacks only validate, adapt (:mod:`msg_adapters`)
and store (:mod:`rcs_planner.ros.tracks`), and tell the :class:`~rcs_planner.ros.scheduler.ReplanScheduler`
what changed; the scheduler decides when a plan is due (settle time, rate cap, start-up
wait); the node then builds the scene of the newest data and hands it to the
:class:`~rcs_planner.ros.worker.PlanningWorker`, a thread that owns the planner. The worker
publishes each solved path and trajectory at once (rclpy publishers are thread-safe); the
rest of its results (collision probability, markers, diagnostics) come back through a guard
condition to the executor. So subscriptions, parameter services and ``/diagnostics`` are
served while a solve runs.

The problem is built once, in the worker at start-up, for ``max_obstacles`` obstacle slots
(``/diagnostics`` says ``building`` until then): a change in obstacle count, ids or
uncertainty builds nothing. The previous plan, shifted to now, warm-starts each re-solve.
When a warm re-solve fails, the last plan is kept if it still keeps the safe distance to
the new estimates (WARN), and a cold multi-start runs as the next job; its result is
published unless newer data has arrived meanwhile (then it warm-starts the next plan).
Odometry tracks and the latest cloud snapshot are merged at planning time, every estimate
propagated along its nominal velocity from its stamp. A track (or the snapshot) is dropped
after ``obstacle_timeout_s`` without an update. The path and trajectory are published as
soon as the solve ends; the Monte Carlo collision probability follows in the markers and
diagnostics.

Without ``odom``, the parameter ``start`` is the robot position; the drift check is then
off and the previous plan warm-starts the next one unshifted (the robot is not moving).

Failures never stop the node and never replace the last good plan: they are reported on
``/diagnostics`` and in throttled warnings. See :mod:`rcs_planner.ros.parameters` and
``config/rcs_planner.yaml`` for the parameters; those that fix the structure of the
optimisation problem are read-only.
"""

from __future__ import annotations

import os

# The solver's matrices are small (tens to hundreds of rows): BLAS threads only compete with the
# executor and DDS threads, which doubled the solve time on 2 cores. Set before NumPy loads
# OpenBLAS (a value the caller set is kept).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import math
import queue
import sys
from collections import deque
from dataclasses import dataclass

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.logging import get_logger
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import PointCloud2
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from msg_adapters import (
    DIAGNOSTIC_KEYS,
    diagnostics_from_plan,
    diagnostics_status,
    markers_from_plan,
    obstacle_columns_from_pointcloud,
    obstacle_from_odometry,
    path_from_plan,
    robot_pose_from_pose,
    robot_state_from_odometry,
    trajectory_from_plan,
    yaw_from_quaternion,
)
from rcs_planner.core.sqp import SqpOptions
from rcs_planner.planning.obstacles import (
    ObstacleArrays,
    drift,
    implausible,
    inside_safe_distance,
    reference_path,
    select_relevant_index,
)
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import REAL_TIME_FEASIBILITY_TOL, REAL_TIME_TOL, PlannerSettings, ScenePlanner
from rcs_planner.planning.scene import Agent, MonteCarloConfig, RiskConfig, Scene, validate_scene
from rcs_planner.ros.parameters import (
    COLD_PARAMETERS,
    NODE_AGENT_MODELS,
    PARAMETERS,
    REPLAN_PARAMETERS,
    check_parameter,
    parse_frame_offsets,
)
from rcs_planner.ros.scheduler import ReplanScheduler, Ticket
from rcs_planner.ros.tracks import CloudSnapshot, TrackTable
from rcs_planner.ros.worker import PlanEvent, PlanJob, PlanningWorker

__all__ = ["NODE_AGENT_MODELS", "PARAMETERS", "RcsPlannerNode", "check_parameter", "main"]

# ----------------------------------------------------------------------------- QoS
#: queue of the ``obstacles`` subscription: a tracker's burst of this many tracks is kept whole
OBSTACLE_QUEUE_DEPTH = 1000
#: tracked obstacles: best effort (matches reliable and best-effort trackers); deep enough to
#: keep the latest message of every track of a large update
OBSTACLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=OBSTACLE_QUEUE_DEPTH,
                          reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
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

#: seconds between two warnings of one kind
WARN_THROTTLE_S = 2.0
#: the last diagnostic status is republished (with current counters) at this period, s
DIAGNOSTICS_PERIOD_S = 0.25
#: the shortest wake-up of the scheduling timer, s
MIN_WAKE_S = 1e-4

#: what a rejection text names, for throttling its warnings per kind (the rest are bad values)
_REJECTION_KINDS = ("frame_id", "max_obstacle_speed", "max_velocity_variance", "max_cloud_points",
                    "workspace_radius_m", "max_travel_time_s", "pointcloud:")

#: extra diagnostic keys after DIAGNOSTIC_KEYS
EXTRA_DIAGNOSTIC_KEYS = ("dropped_obstacles", "rejected_messages", "published_plans", "plan_start_s",
                         "min_clearance_m", "trigger", "codegen", "builds", "stale_messages", "internal_errors",
                         "last_rejection", "goal", "lifecycle")

_OK, _WARN, _ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


@dataclass(frozen=True)
class _Settings:
    """The changeable parameters, read once per plan."""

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
    workspace_radius: float
    max_travel_time: float
    max_future: float
    max_obstacle_speed: float
    max_velocity_variance: float
    max_cloud_points: int
    default_variance: float
    time_budget: float
    risk_budget: float
    goal_heading: str
    goal_heading_tolerance: float


class RcsPlannerNode(LifecycleNode):
    """The planner node, a managed lifecycle node; see the module docstring for its interface."""

    def __init__(self, node_name: str = "rcs_planner", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        # validation runs for the declared defaults and overrides too, so register it first
        self.add_on_set_parameters_callback(self._validate_parameters)
        name, default, descriptor = next(p for p in PARAMETERS if p[0] == "autostart")
        self.declare_parameter(name, default, descriptor)
        self._guard_change_state()
        self._slots: int | None = None
        self._active = False
        self._configured = False
        self._worker: PlanningWorker | None = None
        self.status_name = self.get_fully_qualified_name().lstrip("/")
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self._reset_state()
        self.configure_error = ""
        #: republishes the last status with current counters (in every lifecycle state)
        self._heartbeat = self.create_timer(DIAGNOSTICS_PERIOD_S, self._guarded("heartbeat", self._on_heartbeat))
        if self.get_parameter("autostart").value:
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()

    def _guard_change_state(self) -> None:
        """rclpy's change_state service raises (and ends the process) for a transition that the current
        state does not have; answer such a request with success false instead."""
        service = getattr(self, "_service_change_state", None)
        if service is None:
            return
        original = service.callback

        def change_state(request, response):
            try:
                return original(request, response)
            except RuntimeError as exc:  # RCLError: the transition is not registered for this state
                self._warn("lifecycle", f"change_state: transition {request.transition.id} "
                                        f"{request.transition.label!r} refused: {exc}")
                response.success = False
                return response

        service.callback = change_state

    def _reset_state(self) -> None:
        """The stored inputs, results and counters, as after start-up."""
        self._tracks = TrackTable()
        self._cloud: CloudSnapshot | None = None
        self._goal: tuple[float, float] | None = None
        self._goal_yaw: float | None = None
        self._robot: tuple[float, float] | None = None  # from odom or pose
        #: results, for introspection (tests, tools): the last published plan, its start time
        #: (node clock, s) and the scene it was planned for (obstacles at the plan start)
        self.last_plan: Plan | None = None
        self.last_plan_start: float = 0.0
        self.last_scene: Scene | None = None
        #: the recent published plans as (start time, plan, scene), newest last
        self.history: deque[tuple[float, Plan, Scene]] = deque(maxlen=64)
        self._plan_goal: tuple[float, float] | None = None
        #: a cold plan superseded by newer data: it warm-starts the next plan, (plan, start, goal)
        self._seed: tuple[Plan, float, tuple[float, float]] | None = None
        self.published_plans = 0
        self.rejected_messages = 0
        #: obstacle estimates rejected for a stamp older than obstacle_timeout_s or too far ahead
        self.stale_messages = 0
        #: exceptions caught in a callback (a bug, never an input's fault): reported, never fatal
        self.internal_errors = 0
        self.last_rejection = ""
        #: the latest rejection texts, newest last
        self.rejections: deque[str] = deque(maxlen=32)
        self.dropped_obstacles = 0
        #: ~/make_plan requests answered with an empty path
        self.refused_requests = 0
        #: robot_frame_offsets, read at configure
        self._frame_offsets: dict[str, tuple[float, float, float]] = {}
        #: the last diagnostic status (level, status key, message)
        self.last_status: tuple[bytes, str, str] = (_OK, "unconfigured", "")
        self._last_values: dict[str, str] = {}
        self._last_trigger = ""
        self._last_clearance: float | None = None
        self._last_state: str | None = None
        self._last_diagnostics_time = -math.inf
        self._loggers: dict[str, RcutilsLogger] = getattr(self, "_loggers", {})
        self.planner: ScenePlanner | None = None

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Declare and read the parameters, create the interfaces and start the background build."""
        try:
            for name, default, descriptor in PARAMETERS:
                if not self.has_parameter(name):
                    self.declare_parameter(name, default, descriptor)
        except ParameterException as exc:  # a bad override (params file, command line): refuse, never crash
            self.configure_error = f"invalid parameters: {exc}"
            self.get_logger().error(f"configure failed: {self.configure_error}")
            self._publish(_ERROR, "unconfigured", f"configure failed: {self.configure_error}",
                          dict.fromkeys(DIAGNOSTIC_KEYS, "nan") | {"status": "unconfigured"}, self._now())
            return TransitionCallbackReturn.FAILURE
        self.configure_error = ""
        self.frame_id: str = self.get_parameter("frame_id").value
        self.agent_model: str = self.get_parameter("agent_model").value
        #: obstacle slots of the one problem structure (max_obstacles at start-up)
        self._slots = int(self.get_parameter("max_obstacles").value)
        self._frame_offsets = parse_frame_offsets(self.get_parameter("robot_frame_offsets").value)
        max_time = self.get_parameter("solver.max_time_s").value
        self.planner = ScenePlanner(PlannerSettings(
            intervals=self.get_parameter("intervals").value,
            substeps=self.get_parameter("substeps").value,
            max_starts=self.get_parameter("multistart.max_starts").value,
            monte_carlo=False,  # computed by the worker, with the (changeable) sample count
            method="sqp",
            slots=self._slots,
            sqp=SqpOptions(max_time_s=max_time, codegen=self.get_parameter("solver.codegen").value),
            warm_tol=REAL_TIME_TOL, warm_feasibility_tol=REAL_TIME_FEASIBILITY_TOL,
        ))
        self._scheduler = ReplanScheduler(
            clock=self._now, settle_s=self.get_parameter("replan.settle_s").value,
            rate_hz=self.get_parameter("replan_rate_hz").value,
            startup_wait_s=self.get_parameter("startup.wait_for_obstacles_s").value)
        self._events: queue.SimpleQueue[PlanEvent | tuple] = queue.SimpleQueue()
        self._requests: dict[int, tuple] = {}
        self._guard = self.create_guard_condition(self._guarded("plan results", self._on_events))
        self._worker = PlanningWorker(self.planner, self._post, lambda: self._scheduler.generation,
                                      publish=self._publish_plan, name=f"{self.get_name()}_planner")
        # every callback is guarded: no input can end the process (see _guarded)
        self._subscriptions_made = [
            self.create_subscription(Odometry, "obstacles", self._guarded("obstacles", self._on_obstacle),
                                     OBSTACLE_QOS),
            self.create_subscription(PointCloud2, "obstacles_cloud", self._guarded("obstacles_cloud", self._on_cloud),
                                     CLOUD_QOS),
            self.create_subscription(PoseStamped, "goal_pose", self._guarded("goal_pose", self._on_goal), GOAL_QOS),
            self.create_subscription(Odometry, "odom", self._guarded("odom", self._on_odom), ODOM_QOS),
            self.create_subscription(PoseWithCovarianceStamped, "pose", self._guarded("pose", self._on_pose),
                                     ODOM_QOS),
        ]
        self._plan_pub = self.create_lifecycle_publisher(Path, "plan", PLAN_QOS)
        self._trajectory_pub = self.create_lifecycle_publisher(MultiDOFJointTrajectory, "plan_trajectory", PLAN_QOS)
        self._markers_pub = self.create_lifecycle_publisher(MarkerArray, "plan_markers", PLAN_QOS)
        # its own callback group: a request awaiting the worker must not hold the default group, which
        # would keep the plan results (and every other callback) from running meanwhile
        self._make_plan = self.create_service(GetPlan, "~/make_plan", self._on_make_plan,
                                              callback_group=ReentrantCallbackGroup())
        #: one-shot: wakes the scheduler when the next plan is due
        self._wake = self.create_timer(MIN_WAKE_S, self._guarded("wake-up", self._on_wake), autostart=False)
        #: periodic: track expiry, drift and goal checks
        self._housekeeping = self.create_timer(1.0 / self.get_parameter("replan_rate_hz").value,
                                               self._guarded("housekeeping", self._on_housekeeping))
        if not self._configured:
            self.add_post_set_parameters_callback(self._after_set_parameters)
        self._configured = True
        self._last_state = None
        self._report_state(_OK, "building", f"building the problem ({self._slots} obstacle slots)", self._now())
        # the problem is built in the worker, off the executor
        self._worker.build(self._template_scene(), lambda error: self._post(("built", error)))
        self.get_logger().info(
            f"planning in frame {self.frame_id!r} for a {self.agent_model} robot "
            f"({self.planner.settings.intervals} intervals, up to {self.planner.settings.max_starts} starts, "
            f"{self._slots} obstacle slots)")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the plan publishers and start planning."""
        result = super().on_activate(state)
        self._active = True
        self._last_state = None
        if self._scheduler.ready_flag:
            self._report_state(_OK, "ready", "active", self._now())
        self._scheduler.changed("activated", complete=True)
        self._kick()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop planning and publishing; the tracks and the last plan are kept."""
        self._active = False
        self._wake.cancel()
        self._last_state = None
        self._report_state(_OK, "inactive", "inactive: not planning", self._now())
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the worker and drop the interfaces, the problem and every stored input and result."""
        self._teardown()
        self._reset_state()
        self._report_state(_OK, "unconfigured", "cleaned up", self._now())
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the worker and drop the interfaces."""
        self._active = False
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _teardown(self) -> None:
        self._active = False
        if self._worker is not None:
            self._worker.stop()
            for prob in list(self.planner._problems.values()) if self.planner is not None else []:
                close = getattr(prob.solver, "close", None)
                if close is not None:
                    close()
            self._worker = None
        if not self._configured:
            return
        for sub in self._subscriptions_made:
            self.destroy_subscription(sub)
        for timer in (self._wake, self._housekeeping):
            self.destroy_timer(timer)
        for pub in (self._plan_pub, self._trajectory_pub, self._markers_pub):
            self.destroy_lifecycle_publisher(pub)
        self.destroy_service(self._make_plan)
        self.destroy_guard_condition(self._guard)
        self._configured = False

    def destroy_node(self) -> None:
        """Stop the planning worker (after its current solve) and destroy the node."""
        self._teardown()
        super().destroy_node()

    # ------------------------------------------------------------------ parameters
    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        reasons = [r for r in (check_parameter(p.name, p.value) for p in parameters) if r]
        for p in parameters:
            if p.name == "max_obstacles" and self._slots is not None and p.value > self._slots:
                reasons.append(f"max_obstacles: at most {self._slots}, the obstacle slots the problem was built "
                               f"with at start-up; start the node with a larger value to raise it")
        return SetParametersResult(successful=not reasons, reason="; ".join(reasons))

    def _after_set_parameters(self, parameters: list[Parameter]) -> None:
        for p in parameters:
            if p.name in COLD_PARAMETERS:
                self._worker.budget_weight = None  # the next plan searches the weight again
                self._scheduler.changed(f"parameter {p.name}", complete=True)
            elif p.name in REPLAN_PARAMETERS:
                self._scheduler.changed(f"parameter {p.name}", complete=True)
            elif p.name == "replan_rate_hz":
                self._scheduler.configure(rate_hz=p.value)
                self._housekeeping.timer_period_ns = int(1e9 / p.value)
                self._housekeeping.reset()
            elif p.name == "replan.settle_s":
                self._scheduler.configure(settle_s=p.value)
            elif p.name == "startup.wait_for_obstacles_s":
                self._scheduler.configure(startup_wait_s=p.value)
        self._kick()

    def _settings(self) -> _Settings:
        def get(name: str):
            return self.get_parameter(name).value

        return _Settings(
            max_speed=get("max_speed"), safe_distance=get("safe_distance"), start=tuple(get("start")),
            goal_tolerance=get("goal_tolerance"), weight=get("risk.weight"), mode=get("risk.mode"),
            relevance=get("risk.relevance"), constraint_power=get("risk.constraint_power"),
            drift_tolerance=get("replan.drift_tolerance"), timeout=get("obstacle_timeout_s"),
            max_obstacles=get("max_obstacles"), samples=get("monte_carlo.samples"), seed=get("monte_carlo.seed"),
            workspace_radius=get("workspace_radius_m"), max_travel_time=get("max_travel_time_s"),
            max_future=get("max_future_s"), max_obstacle_speed=get("max_obstacle_speed"),
            max_velocity_variance=get("max_velocity_variance"), max_cloud_points=get("max_cloud_points"),
            default_variance=get("default_velocity_variance"),
            time_budget=get("risk.time_budget"), risk_budget=get("risk.max_collision_probability"),
            goal_heading=get("goal_heading"), goal_heading_tolerance=get("goal_heading_tolerance"),
        )

    # ------------------------------------------------------------------ callbacks: validate, adapt, store
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _reject(self, text: str) -> None:
        """Count and warn about a rejected message (throttled per topic and kind of reason); the
        text names the topic, the track and the field or the parameter that refused it."""
        self.rejected_messages += 1
        self.last_rejection = text
        self.rejections.append(text)
        topic = text.split(":", 1)[0]
        kind = next((k for k in _REJECTION_KINDS if k in text), "value")
        self._warn(f"rejected_{topic}_{kind}", text)

    def _guarded(self, name: str, callback):
        """``callback`` that reports an exception (throttled warning, ERROR on /diagnostics, the
        ``internal_errors`` counter) instead of raising it into the executor, which would end the
        process; the last good plan stays."""

        def run(*args) -> None:
            try:
                callback(*args)
            except Exception as exc:  # the process must survive any input
                self.internal_errors += 1
                text = f"{name}: {type(exc).__name__}: {exc}"
                self._warn("internal_error", f"{text}; keeping the last plan")
                try:
                    values = dict(self._last_values) or dict.fromkeys(DIAGNOSTIC_KEYS, "nan")
                    values["status"] = "error"
                    self._publish(_ERROR, "error", text, values, self._now())
                except Exception:  # reporting must not raise either
                    pass

        return run

    def _stale(self, who: str, stamp: float, now: float, s: _Settings) -> bool:
        """True (counted, warned) when an estimate's stamp is older than ``obstacle_timeout_s`` or
        more than ``max_future_s`` ahead of the node's clock; an unstamped message (0) is seen now."""
        if stamp <= 0.0:
            return False
        age = now - stamp
        if age > s.timeout:
            why = f"stamped {age:.3f} s ago, more than obstacle_timeout_s = {s.timeout:g} s"
        elif -age > s.max_future:
            why = f"stamped {-age:.3f} s ahead of the node's clock, more than max_future_s = {s.max_future:g} s"
        else:
            return False
        self.stale_messages += 1
        self._warn("stale_stamp", f"{who}: {why}; rejected")
        return True

    def _on_obstacle(self, msg: Odometry) -> None:
        s = self._settings()
        try:
            obstacle, stamp = obstacle_from_odometry(msg, s.default_variance, self.frame_id)
        except ValueError as exc:
            self._reject(f"obstacles: {exc}")
            return
        now = self._now()
        if self._stale(f"obstacles: track {obstacle.id!r}", stamp, now, s):
            return
        why = implausible(ObstacleArrays.of([obstacle]), s.max_obstacle_speed, s.max_velocity_variance)
        if why is not None:
            self._reject(f"obstacles: {why}")
            return
        self._tracks.update(obstacle, stamp if stamp > 0.0 else now, now)  # unstamped: seen now
        self._scheduler.changed("obstacles", obstacles=True)
        self._kick()

    def _on_cloud(self, msg: PointCloud2) -> None:
        s = self._settings()
        points = int(msg.height) * int(msg.width)
        if points > s.max_cloud_points:
            self._reject(f"obstacles_cloud: {points} points exceed max_cloud_points = {s.max_cloud_points}; "
                         "the cloud is rejected whole")
            return
        try:
            arrays, stamp = obstacle_columns_from_pointcloud(msg, s.default_variance, self.frame_id)
        except ValueError as exc:
            self._reject(f"obstacles_cloud: {exc}")
            return
        now = self._now()
        if self._stale(f"obstacles_cloud ({points} points)", stamp, now, s):
            return
        why = implausible(arrays, s.max_obstacle_speed, s.max_velocity_variance)
        if why is not None:
            self._reject(f"obstacles_cloud: {why}; the cloud is rejected whole")
            return
        self._cloud = CloudSnapshot.of(arrays, stamp if stamp > 0.0 else now, now)
        self._scheduler.changed("obstacles", complete=True, obstacles=True)
        self._kick()

    def _goal_problem(self, topic: str, msg: PoseStamped, start: tuple[float, float]) -> str | None:
        """Why the goal pose ``msg`` cannot be planned for from ``start`` (naming the field or the
        parameter), or None."""
        if msg.header.frame_id != self.frame_id:
            return (f"{topic}: header.frame_id: frame {msg.header.frame_id!r} differs from planning frame "
                    f"{self.frame_id!r}; transforming between frames needs tf2, which this install does not have")
        p = msg.pose.position
        goal = (float(p.x), float(p.y))
        for name, value in zip(("x", "y"), goal):
            if not math.isfinite(value):
                return f"{topic}: pose.position.{name} is {value}"
        try:
            yaw_from_quaternion(msg.pose.orientation, topic, "pose.orientation")
        except ValueError as exc:
            return str(exc)
        s = self._settings()
        distance = math.dist(start, goal)
        if distance > s.workspace_radius:
            return (f"{topic}: goal ({goal[0]:.6g}, {goal[1]:.6g}) is {distance:.6g} m from the robot, "
                    f"beyond workspace_radius_m = {s.workspace_radius:g}; refused")
        if distance / s.max_speed > s.max_travel_time:
            return (f"{topic}: goal ({goal[0]:.6g}, {goal[1]:.6g}) needs at least {distance / s.max_speed:.6g} s "
                    f"at max_speed, more than max_travel_time_s = {s.max_travel_time:g}; refused")
        return None

    def _on_goal(self, msg: PoseStamped) -> None:
        why = self._goal_problem("goal_pose", msg, self._robot_position(self._settings()))
        if why is not None:
            self._reject(why)
            return
        p = msg.pose.position
        goal = (float(p.x), float(p.y))
        yaw = yaw_from_quaternion(msg.pose.orientation, "goal_pose", "pose.orientation")
        if goal != self._goal or yaw != self._goal_yaw:
            # a new goal preempts the old one: the plan running for it is superseded
            self._goal, self._goal_yaw = goal, yaw
            self._scheduler.changed("goal", complete=True)
            self._kick()

    def _robot_in_frame(self, topic: str, xy, frame: str) -> tuple[float, float] | None:
        """A robot position in the planning frame: as given, or through ``robot_frame_offsets``; None
        (rejected, with the reason) for another frame."""
        if frame == self.frame_id:
            return float(xy[0]), float(xy[1])
        offset = self._frame_offsets.get(frame)
        if offset is None:
            self._reject(f"{topic}: header.frame_id: frame {frame!r} differs from planning frame {self.frame_id!r} "
                         "and robot_frame_offsets has no entry for it; this install has no tf2")
            return None
        ox, oy, oyaw = offset
        c, s_ = math.cos(oyaw), math.sin(oyaw)
        return ox + c * float(xy[0]) - s_ * float(xy[1]), oy + s_ * float(xy[0]) + c * float(xy[1])

    def _on_odom(self, msg: Odometry) -> None:
        try:
            xy, _yaw, _speed, _stamp = robot_state_from_odometry(msg, None)
        except ValueError as exc:
            self._reject(f"odom: {exc}")
            return
        robot = self._robot_in_frame("odom", xy, msg.header.frame_id)
        if robot is not None:
            self._robot = robot

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            xy, _yaw, frame, _stamp = robot_pose_from_pose(msg)
        except ValueError as exc:
            self._reject(f"pose: {exc}")
            return
        robot = self._robot_in_frame("pose", xy, frame)
        if robot is not None:
            self._robot = robot

    # ------------------------------------------------------------------ plans on request
    async def _on_make_plan(self, request: GetPlan.Request, response: GetPlan.Response) -> GetPlan.Response:
        """``~/make_plan``: a plan from the request's start (empty frame: the robot) to its goal with the
        current obstacles, solved by the worker between updates; an empty path and a reason when the
        request cannot be planned."""
        response.plan.header.frame_id = self.frame_id
        response.plan.header.stamp = self.get_clock().now().to_msg()
        now = self._now()
        s = self._settings()
        if request.start.header.frame_id:
            p = request.start.pose.position
            start = (float(p.x), float(p.y))
            if request.start.header.frame_id != self.frame_id:
                return self._request_refused(response, f"make_plan: start: header.frame_id: frame "
                                                       f"{request.start.header.frame_id!r} differs from planning "
                                                       f"frame {self.frame_id!r}")
            if not all(math.isfinite(v) for v in start):
                return self._request_refused(response, f"make_plan: start: pose.position is {start}")
        else:
            start = self._robot_position(s)
        why = self._goal_problem("make_plan: goal", request.goal, start)
        if why is not None:
            return self._request_refused(response, why)
        if self._worker is None or not self._scheduler.ready_flag:
            return self._request_refused(response, "make_plan: the problem is not built yet")
        goal = (float(request.goal.pose.position.x), float(request.goal.pose.position.y))
        yaw = yaw_from_quaternion(request.goal.pose.orientation, "make_plan: goal", "pose.orientation")
        scene, info, problem = self._scene(start, goal, yaw, now, s, "make_plan")
        if scene is None:
            return self._request_refused(response, f"make_plan: {problem[2]}")
        future = Future()
        key = id(future)
        self._requests[key] = future
        self._worker.request(scene, lambda plan, error: self._post(("request", key, plan, error)))
        plan, error = await future
        if error or plan is None or not plan.solved:
            return self._request_refused(response, f"make_plan: {error or ('solve ' + plan.status.value)}")
        path = path_from_plan(plan, self.frame_id, now, goal=goal, goal_yaw=info.get("goal_yaw"))
        response.plan = path
        if self.get_parameter("make_plan.publish").value and self._active:
            self._plan_pub.publish(path)
            self._trajectory_pub.publish(trajectory_from_plan(plan, self.frame_id, now, goal=goal,
                                                              goal_yaw=info.get("goal_yaw")))
        return response

    def _request_refused(self, response: GetPlan.Response, reason: str) -> GetPlan.Response:
        """An empty path for a request that cannot be planned, with the reason logged and on /diagnostics."""
        self.refused_requests += 1
        self.last_rejection = reason
        self._warn("make_plan", reason)
        values = dict(self._last_values) or dict.fromkeys(DIAGNOSTIC_KEYS, "nan")
        self._publish(_WARN, values.get("status", "ready"), reason, values, self._now())
        response.plan.poses = []
        return response

    def _template_scene(self) -> Scene:
        """A scene of the node's problem structure (model, risk settings), for the start-up build."""
        s = self._settings()
        start = (0.0, 0.0)
        return Scene(name=self.status_name, agent=Agent(model=self.agent_model, start=start, goal=(1.0, 0.0),
                                                        max_speed=s.max_speed),
                     safe_distance=s.safe_distance, obstacles=(),
                     risk=RiskConfig(weight=s.weight, mode=s.mode, relevance=s.relevance,
                                     constraint_power=s.constraint_power))

    # ------------------------------------------------------------------ scheduling
    def _kick(self) -> None:
        """Start the due plan, or arm the wake-up timer for when it is due (only while active)."""
        while self._active:
            due = self._scheduler.due()
            if due is None:
                return
            now = self._now()
            if due > now:
                self._wake.timer_period_ns = int(1e9 * max(due - now, MIN_WAKE_S))
                self._wake.reset()
                return
            ticket = self._scheduler.start()
            if ticket is None:
                return
            job = self._job(ticket, now)
            if job is not None:
                self._worker.submit(job)
                if self.last_plan is None:
                    self._report_state(_OK, "planning", f"planning the first plan ({ticket.trigger})", now)
                elif job.warm is None:
                    self._report_state(_OK, "planning", f"cold multi-start ({ticket.trigger})", now)
                return
            self._scheduler.finish(ticket, "skipped")

    def _on_wake(self) -> None:
        self._wake.cancel()
        self._kick()

    def _robot_position(self, s: _Settings) -> tuple[float, float]:
        return self._robot if self._robot is not None else s.start

    def _on_housekeeping(self) -> None:
        """Expire tracks, notice the drift from the plan, and plan when something is due."""
        now = self._now()
        s = self._settings()
        if self._tracks.expire(now, s.timeout):
            self._scheduler.changed("obstacles timed out", complete=True)
        if self._cloud is not None and self._cloud.expired(now, s.timeout):
            self._cloud = None
            self._scheduler.changed("obstacles timed out", complete=True)
        if self._robot is not None and self.last_plan is not None and self._plan_goal == self._goal \
                and not self._scheduler.pending and not self._scheduler.busy:
            off = drift(self.last_plan, self.last_plan_start, now, self._robot)
            if off > s.drift_tolerance:
                self._scheduler.changed(f"drift {off:.2f} m", complete=True)
        self._kick()

    def _warm_start(self, now: float) -> tuple[Plan | None, float]:
        candidates = []
        if self._seed is not None and self._seed[2] == self._goal:
            candidates.append(self._seed[:2])
        if self.last_plan is not None and self._plan_goal == self._goal:
            candidates.append((self.last_plan, self.last_plan_start))
        for plan, start in candidates:
            shift = now - start if self._robot is not None else 0.0
            if shift < plan.travel_time:
                return plan, max(shift, 0.0)
        return None, 0.0

    def _job(self, ticket: Ticket, now: float) -> PlanJob | None:
        """The job of ``ticket``: the scene of the newest data; None (reported) when there is nothing to plan."""
        s = self._settings()
        if self._goal is None:
            self._report_state(_OK, "waiting_for_goal", "waiting for a goal on goal_pose", now, s)
            return None
        robot = self._robot_position(s)
        goal = self._goal
        if s.goal_tolerance > 0.0 and math.dist(robot, goal) <= s.goal_tolerance:
            self._report_state(_OK, "goal_reached", f"goal {goal} reached", now, s)
            return None
        warm, shift = self._warm_start(now)
        scene, info, problem = self._scene(robot, goal, self._goal_yaw, now, s, ticket.trigger, warm, shift)
        if scene is None:
            level, key, text = problem
            self._report_problem(level, key, text, now, info)
            return None
        keep_shift = now - self.last_plan_start if self._robot is not None else 0.0
        keep = self.last_plan if self._plan_goal == goal else None
        return PlanJob(ticket=ticket, scene=scene, warm=warm, shift=shift, keep=keep, keep_shift=keep_shift,
                       samples=s.samples, stamp=now, info=info, max_travel_time=s.max_travel_time,
                       time_budget=s.time_budget if s.time_budget >= 1.0 else None,
                       risk_budget=s.risk_budget if 0.0 < s.risk_budget < 1.0 else None)

    def _scene(self, robot: tuple[float, float], goal: tuple[float, float], yaw: float | None, now: float,
               s: _Settings, trigger: str, warm: Plan | None = None, shift: float = 0.0):
        """The scene to plan from ``robot`` to ``goal`` with the newest obstacle estimates (the most
        relevant ``max_obstacles`` of them): (scene, info, None), or (None, info, (level, key, reason))."""
        parts = [ObstacleArrays.of([e.at(now) for e in self._tracks.estimates()])]
        if self._cloud is not None:
            parts.append(self._cloud.at(now))
        candidates = ObstacleArrays.concat(parts)
        ref_t, ref_xy = reference_path(robot, goal, s.max_speed, warm, shift)
        kept_index, dropped = select_relevant_index(candidates, s.safe_distance, s.max_obstacles, ref_t, ref_xy)
        kept = candidates.take(kept_index).obstacles()
        self.dropped_obstacles = len(dropped)
        if len(dropped):
            self._warn("dropped_obstacles", f"{len(candidates)} obstacles exceed max_obstacles = {s.max_obstacles}: "
                                            f"dropped the {len(dropped)} least relevant "
                                            f"({', '.join(candidates.ids[dropped[:10]].tolist())})")
        respect = s.goal_heading == "respect" and yaw is not None
        info = {"obstacles": len(kept), "mode": s.mode, "weight": s.weight, "trigger": trigger,
                "goal_yaw": yaw if respect else None}
        blocker = inside_safe_distance(robot, kept, s.safe_distance)
        if blocker is not None:
            return None, info, (_ERROR, "robot_in_obstacle",
                                f"robot at ({robot[0]:.2f}, {robot[1]:.2f}) is inside the safe distance of "
                                f"obstacle {blocker.id!r}; no plan")
        blocker = inside_safe_distance(goal, kept, s.safe_distance)
        if blocker is not None:
            return None, info, (_WARN, "goal_in_obstacle",
                                f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is inside the safe distance of obstacle "
                                f"{blocker.id!r} now; no plan until it moves away")
        scene = Scene(
            name=self.status_name,
            agent=Agent(model=self.agent_model, start=robot, goal=goal, max_speed=s.max_speed,
                        goal_heading=yaw if respect else None, goal_heading_tolerance=s.goal_heading_tolerance),
            safe_distance=s.safe_distance,
            obstacles=tuple(kept),
            risk=RiskConfig(weight=s.weight, mode=s.mode, relevance=s.relevance, constraint_power=s.constraint_power),
            monte_carlo=MonteCarloConfig(samples=max(s.samples, 1), seed=s.seed),
        )
        try:
            validate_scene(scene)
        except ValueError as exc:
            return None, info, (_ERROR, "error", f"planning failed: {exc}")
        return scene, info, None

    # ------------------------------------------------------------------ results (from the worker)
    def _publish_plan(self, job: PlanJob, plan: Plan) -> bool:
        """Called by the worker thread with a solved plan: publish it at once (rclpy publishers are
        thread-safe), unless it is a background cold plan that newer data superseded."""
        if not self._active or not self._scheduler.publishable(job.ticket):
            return False
        self._plan_pub.publish(path_from_plan(plan, self.frame_id, job.stamp, goal=job.scene.agent.goal,
                                              goal_yaw=job.info.get("goal_yaw")))
        self._trajectory_pub.publish(trajectory_from_plan(plan, self.frame_id, job.stamp, goal=job.scene.agent.goal,
                                                          goal_yaw=job.info.get("goal_yaw")))
        return True

    def _post(self, event) -> None:
        """Called by the worker thread: queue ``event`` and wake the executor."""
        self._events.put(event)
        try:
            self._guard.trigger()
        except RuntimeError:  # the guard is gone while the node shuts down: nothing to wake
            pass

    def _on_events(self) -> None:
        while True:
            try:
                event = self._events.get_nowait()
            except queue.Empty:
                break
            if not rclpy.ok(context=self.context):
                return
            try:
                if isinstance(event, tuple) and event[0] == "request":
                    future = self._requests.pop(event[1], None)
                    if future is not None and not future.done():
                        future.set_result((event[2], event[3]))
                elif isinstance(event, tuple):
                    self._on_built(event[1])
                else:
                    self._on_plan_event(event)
            except Exception as exc:  # one bad event must not lose the others or leave the plan running
                self.internal_errors += 1
                self._warn("internal_error", f"plan results: {type(exc).__name__}: {exc}; keeping the last plan")
                if isinstance(event, PlanEvent) and event.final:
                    self._scheduler.finish(event.job.ticket, "failed")
        self._kick()

    def _on_built(self, error: str | None) -> None:
        now = self._now()
        if error is not None:
            self._report_state(_ERROR, "build_failed", f"building the problem failed: {error}", now)
            return
        self._scheduler.ready()
        self._report_state(_OK, "ready", f"problem built ({self._slots} obstacle slots)", now)

    def _on_plan_event(self, event: PlanEvent) -> None:
        job, plan = event.job, event.plan
        ticket = job.ticket
        now = job.stamp
        info = job.info
        if event.kind == "path":
            if not event.published:
                # newer data arrived while the cold plan ran: it seeds the next plan instead
                self._seed = (plan, job.stamp, job.scene.agent.goal)
                return
            self._seed = None
            if self._plan_goal != job.scene.agent.goal:
                goal = job.scene.agent.goal
                self.get_logger().info(f"first plan to goal ({goal[0]:.2f}, {goal[1]:.2f}): "
                                       f"{plan.travel_time:.2f} s, {len(job.scene.obstacles)} obstacles, "
                                       f"solved in {plan.solve_time * 1e3:.0f} ms")
            self.last_plan, self.last_plan_start, self.last_scene = plan, now, job.scene
            self.history.append((now, plan, job.scene))
            self._plan_goal = job.scene.agent.goal
            self.published_plans += 1
            return
        if event.kind == "risk":
            if event.message:
                self._warn("risk_failed", event.message)
            published = self.last_plan is plan
            if published:
                scene = job.scene
                self._markers_pub.publish(markers_from_plan(plan, scene.obstacles,
                                                            [scene.safe_distance_of(o) for o in scene.obstacles],
                                                            self.frame_id, now, namespace=self.status_name))
                self._report_plan(plan, _OK, f"plan {plan.travel_time:.2f} s with {info['obstacles']} obstacles",
                                  now, info)
            self._scheduler.finish(ticket, "solved")
            return
        if event.kind == "kept":
            self._report_plan(plan, _WARN, f"warm re-solve {plan.status.value} after {plan.solve_time * 1e3:.0f} ms; "
                                           f"the last plan still keeps the safe distance, a cold plan follows",
                              now, info, status="warm_failed")
            self._warn("solve_failed", f"warm re-solve {plan.status.value} ({ticket.trigger}); keeping the last plan")
            self._scheduler.finish(ticket, "kept")
            return
        if event.kind == "failed":
            keep = "keeping the last good plan" if self.last_plan is not None else "no plan yet"
            self._report_plan(plan, None, f"solve {plan.status.value} after {plan.solve_time * 1e3:.0f} ms; {keep}",
                              now, info)
            self._warn("solve_failed", f"solve {plan.status.value} ({ticket.trigger}); {keep}")
            self._scheduler.finish(ticket, "failed")
            return
        if event.kind == "refused":
            keep = "keeping the last good plan" if self.last_plan is not None else "no plan yet"
            self._report_plan(plan, _WARN, f"{event.message}; {keep}", now, info, status="refused")
            self._warn("plan_refused", f"{event.message} ({ticket.trigger}); {keep}")
            self._scheduler.finish(ticket, "failed")
            return
        self._report_problem(_ERROR, "error", event.message, now, info)
        self._scheduler.finish(ticket, "failed")

    # ------------------------------------------------------------------ reporting
    def _warn(self, kind: str, text: str) -> None:
        """A warning throttled per kind (rejected frame, invalid value, dropped obstacles, ...).

        rclpy throttles per call site and logger object, so each kind logs through its own child
        logger (``rcs_planner.<kind>``).
        """
        if kind not in self._loggers:
            self._loggers[kind] = self.get_logger().get_child(kind)
        self._loggers[kind].warning(text, throttle_duration_sec=WARN_THROTTLE_S)

    def _codegen(self) -> str:
        if self.planner is None:
            return "off"
        statuses = [getattr(p.solver, "codegen_status", "off") for p in self.planner._problems.values()]
        return statuses[-1] if statuses else "off"

    def _extra_values(self) -> dict[str, str]:
        """The counters and the last plan's figures, current at each call."""
        return {
            "dropped_obstacles": str(self.dropped_obstacles),
            "rejected_messages": str(self.rejected_messages),
            "published_plans": str(self.published_plans),
            "plan_start_s": f"{self.last_plan_start:.9f}" if self.last_plan is not None else "nan",
            "min_clearance_m": f"{self._last_clearance:.6g}" if self._last_clearance is not None else "nan",
            "trigger": self._last_trigger,
            "codegen": self._codegen(),
            "builds": str(self.planner.builds if self.planner is not None else 0),
            "goal": "nan nan" if self._plan_goal is None else f"{self._plan_goal[0]:.9g} {self._plan_goal[1]:.9g}",
            "lifecycle": "active" if self._active else ("inactive" if self._configured else "unconfigured"),
            "stale_messages": str(self.stale_messages),
            "internal_errors": str(self.internal_errors),
            "last_rejection": self.last_rejection[:300],
        }

    def _publish(self, level: bytes, key: str, message: str, values: dict[str, str], now: float) -> None:
        values = dict(values)
        values.update(self._extra_values())
        self.last_status = (level, key, message)
        self._last_values = values
        self._diagnostics_pub.publish(diagnostics_status(self.status_name, level, message, values, now,
                                                         hardware_id=self.get_fully_qualified_name()))
        self._last_diagnostics_time = now

    def _report_plan(self, plan: Plan, level: bytes | None, message: str, now: float, info: dict,
                     status: str | None = None) -> None:
        msg = diagnostics_from_plan(plan, self.status_name, level=level, message=message,
                                    obstacles=info["obstacles"], mode=info["mode"], weight=info["weight"],
                                    stamp_s=now)
        first = msg.status[0]
        values = {kv.key: kv.value for kv in first.values}
        if status is not None:
            values["status"] = status
        level_out = first.level
        if plan.budget:
            b = plan.budget
            values.update(weight=f"{b['weight_used']:.6g}", budget=f"{b['kind']} {b['value']:g}",
                          budget_status=b["status"], nominal_travel_time_s=f"{b['nominal_travel_time']:.6g}",
                          budget_solves=str(b["solves"]))
            if b["status"] == "risk_unattainable" and level == _OK:
                values["status"] = "risk_unattainable"
                level_out = _WARN
                message = f"{message}; no plan reaches P_c <= {b['value']:g}: the safest found"
        self._last_trigger = info["trigger"]
        self._last_clearance = plan.min_clearance if level == _OK else self._last_clearance
        self._last_state = None
        self._publish(level_out, values.get("status", plan.status.value), message, values, now)

    def _report_problem(self, level: bytes, key: str, message: str, now: float, info: dict) -> None:
        values = dict.fromkeys(DIAGNOSTIC_KEYS, "nan")
        values.update(status=key, obstacles=str(info["obstacles"]), mode=info["mode"],
                      weight=f"{float(info['weight']):.6g}")
        self._last_trigger = info["trigger"]
        self._last_state = None
        self._publish(level, key, message, values, now)
        self._warn(key, message)

    def _report_state(self, level: bytes, key: str, message: str, now: float, s: _Settings | None = None) -> None:
        """Report an idle state once when it begins (the heartbeat repeats it)."""
        if self._last_state == key:
            return
        self._last_state = key
        s = s or self._settings()
        values = dict.fromkeys(DIAGNOSTIC_KEYS, "nan")
        values.update(status=key, obstacles=str(len(self._tracks) + (len(self._cloud) if self._cloud else 0)),
                      mode=s.mode, weight=f"{s.weight:.6g}")
        self._last_trigger = ""
        self._publish(level, key, message, values, now)

    def _on_heartbeat(self) -> None:
        """Republish the last status, with current counters, when nothing was published for a period."""
        now = self._now()
        if not self._last_values or now - self._last_diagnostics_time < 0.9 * DIAGNOSTICS_PERIOD_S:
            return
        level, key, message = self.last_status
        self._publish(level, key, message, self._last_values, now)


def main(args: list[str] | None = None) -> None:
    """Run the planner node until SIGINT or SIGTERM."""
    rclpy.init(args=args)
    # the planning worker holds the GIL in short compiled calls; switch threads often so that the
    # executor answers within milliseconds while it solves
    sys.setswitchinterval(0.001)
    node = None
    failed = False
    try:
        node = RcsPlannerNode()
        while rclpy.ok():
            try:
                rclpy.spin(node)
            except (KeyboardInterrupt, ExternalShutdownException):
                break
            except RuntimeError:
                # rclpy's signal handler shuts the context down from another thread, at any moment: a
                # publish or the executor's next wait set then raises RCLError (a RuntimeError). That
                # is the shutdown asked for, not a failure.
                if not rclpy.ok():
                    break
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
