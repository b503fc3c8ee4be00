"""rcs_planner_node: plans desensitized open-loop paths among tracked moving obstacles.

A managed lifecycle node (``autostart`` configures and activates it at start-up). Topics,
relative to its namespace (``/diagnostics`` is absolute):

====================  ==========================================  ==========================================
``obstacles``         sub nav_msgs/Odometry                       one tracked obstacle per message, best effort
``obstacles_cloud``   sub sensor_msgs/PointCloud2                 a snapshot of all obstacles, best effort
``goal_pose``         sub geometry_msgs/PoseStamped               the goal, reliable
``odom``, ``pose``    sub nav_msgs/Odometry, PoseWithCovarianceStamped  the robot, the start of every plan
``plan``              pub nav_msgs/Path                           reliable, transient local, depth 1
``plan_trajectory``   pub trajectory_msgs/MultiDOFJointTrajectory reliable, transient local, depth 1
``plan_markers``      pub visualization_msgs/MarkerArray          reliable, transient local, depth 1
``~/make_plan``       srv nav_msgs/GetPlan                        a plan on request
``/diagnostics``      pub diagnostic_msgs/DiagnosticArray         reliable, volatile, depth 10
====================  ==========================================  ==========================================

The executor never waits on a solve. The callbacks (:mod:`~rcs_planner.ros.inputs`) only
validate, adapt and store; the planning loop (:mod:`~rcs_planner.ros.planning_loop`) asks the
scheduler when a plan is due and hands the scene of the newest data to the planning worker, a
thread that owns the planner; :mod:`~rcs_planner.ros.reporting` sends the diagnostics. The
problem is built once, in the worker, for ``max_obstacles`` obstacle slots. Parameters:
:mod:`~rcs_planner.ros.parameters` and ``config/rcs_planner.yaml``.
"""

from __future__ import annotations

import os

# The solver's matrices are small (tens to hundreds of rows): BLAS threads only compete with the
# executor and DDS threads, which doubled the solve time on 2 cores. Set before NumPy loads
# OpenBLAS (a value the caller set is kept).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import queue
import sys
from collections import deque

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import ScenePlanner
from rcs_planner.planning.scene import Scene
from rcs_planner.ros.inputs import InputCallbacks
from rcs_planner.ros.make_plan import MakePlanService
from rcs_planner.ros.parameters import (
    BUDGET_PARAMETERS,
    PARAMETERS,
    REPLAN_PARAMETERS,
    SettingsReader,
    check_parameter,
    parse_frame_offsets,
    planner_settings,
)
from rcs_planner.ros.planning_loop import MIN_WAKE_S, PlanningLoop
from rcs_planner.ros.qos import CLOUD_QOS, GOAL_QOS, OBSTACLE_QOS, ODOM_QOS, PLAN_QOS
from rcs_planner.ros.reporting import DIAGNOSTICS_PERIOD_S, OK, NodeStatus, Reporter
from rcs_planner.ros.runtime import guard_change_state, run_node
from rcs_planner.ros.scheduler import ReplanScheduler
from rcs_planner.ros.tracks import CloudSnapshot, TrackTable
from rcs_planner.ros.worker import PlanEvent, PlanningWorker

__all__ = ["PARAMETERS", "RcsPlannerNode", "check_parameter", "main"]


class RcsPlannerNode(InputCallbacks, MakePlanService, PlanningLoop, LifecycleNode):
    """The planner node, a managed lifecycle node; see the module docstring for its interface."""

    def __init__(self, node_name: str = "rcs_planner", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        # validation runs for the declared defaults and overrides too, so register it first
        self.add_on_set_parameters_callback(self._validate_parameters)
        name, default, descriptor = next(p for p in PARAMETERS if p[0] == "autostart")
        self.declare_parameter(name, default, descriptor)
        self._slots: int | None = None
        #: the changeable parameters, read again after each change
        self._settings = SettingsReader(lambda name: self.get_parameter(name).value)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._active = False
        self._configured = False
        self._worker: PlanningWorker | None = None
        self.planner: ScenePlanner | None = None
        self.status_name = self.get_fully_qualified_name().lstrip("/")
        #: diagnostics, warnings and counters
        self.report = Reporter(self, self.status_name, self._state_values, self._now)
        guard_change_state(self, self.report.warn)
        self._reset_state()
        self.configure_error = ""
        #: republishes the last status with current counters (in every state); takes lost-wake-up results
        self._heartbeat = self.create_timer(DIAGNOSTICS_PERIOD_S, self.report.guarded("heartbeat",
                                                                                      self._on_heartbeat))
        if self.get_parameter("autostart").value:
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()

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
        self._aim = 0  # advanced by a new goal, budget or deactivation: a budget search running stops
        self.published_plans = 0
        #: robot_frame_offsets, read at configure
        self._frame_offsets: dict[str, tuple[float, float, float]] = {}
        self.report.reset()
        self.planner = None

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
            self.report.unconfigured(f"configure failed: {self.configure_error}", self._now())
            return TransitionCallbackReturn.FAILURE
        self.configure_error = ""
        self._settings.changed()
        self.frame_id: str = self.get_parameter("frame_id").value
        self.agent_model: str = self.get_parameter("agent_model").value
        #: obstacle slots of the one problem structure (max_obstacles at start-up)
        self._slots = int(self.get_parameter("max_obstacles").value)
        self._frame_offsets = parse_frame_offsets(self.get_parameter("robot_frame_offsets").value)
        self.planner = ScenePlanner(planner_settings(lambda name: self.get_parameter(name).value))
        self._scheduler = ReplanScheduler(
            clock=self._now, settle_s=self.get_parameter("replan.settle_s").value,
            rate_hz=self.get_parameter("replan_rate_hz").value,
            startup_wait_s=self.get_parameter("startup.wait_for_obstacles_s").value)
        self._events: queue.SimpleQueue[PlanEvent | tuple] = queue.SimpleQueue()
        self._requests: dict[int, tuple] = {}
        self._guard = self.create_guard_condition(self.report.guarded("plan results", self._on_events))
        self._worker = PlanningWorker(self.planner, self._post, lambda: self._scheduler.generation,
                                      publish=self._publish_plan, name=f"{self.get_name()}_planner")
        # every callback is guarded: no input can end the process (see _guarded)
        inputs = ((Odometry, "obstacles", self._on_obstacle, OBSTACLE_QOS),
                  (PointCloud2, "obstacles_cloud", self._on_cloud, CLOUD_QOS),
                  (PoseStamped, "goal_pose", self._on_goal, GOAL_QOS),
                  (Odometry, "odom", self._on_odom, ODOM_QOS),
                  (PoseWithCovarianceStamped, "pose", self._on_pose, ODOM_QOS))
        self._subscriptions_made = [self.create_subscription(kind, topic, self.report.guarded(topic, cb), qos)
                                    for kind, topic, cb, qos in inputs]
        self._plan_pub = self.create_lifecycle_publisher(Path, "plan", PLAN_QOS)
        self._trajectory_pub = self.create_lifecycle_publisher(MultiDOFJointTrajectory, "plan_trajectory", PLAN_QOS)
        self._markers_pub = self.create_lifecycle_publisher(MarkerArray, "plan_markers", PLAN_QOS)
        # its own callback group: a request awaiting the worker must not hold the default group, which
        # would keep the plan results (and every other callback) from running meanwhile
        self._make_plan = self.create_service(GetPlan, "~/make_plan", self._on_make_plan,
                                              callback_group=ReentrantCallbackGroup())
        #: one-shot: wakes the scheduler when the next plan is due
        self._wake = self.create_timer(MIN_WAKE_S, self.report.guarded("wake-up", self._on_wake), autostart=False)
        #: periodic: track expiry, drift and goal checks
        self._housekeeping = self.create_timer(1.0 / self.get_parameter("replan_rate_hz").value,
                                               self.report.guarded("housekeeping", self._on_housekeeping))
        self._configured = True
        self.report.last_state = None
        self._report_state(OK, NodeStatus.BUILDING.value, f"building the problem ({self._slots} obstacle slots)",
                           self._now())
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
        self.report.last_state = None
        if self._scheduler.ready_flag:
            self._report_state(OK, NodeStatus.READY.value, "active", self._now())
        self._scheduler.changed("activated", complete=True)
        self._kick()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop planning and publishing; the tracks and the last plan are kept."""
        self._active = False
        self._aim += 1
        self._wake.cancel()
        self.report.last_state = None
        self._report_state(OK, NodeStatus.INACTIVE.value, "inactive: not planning", self._now())
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the worker and drop the interfaces, the problem and every stored input and result."""
        self._teardown()
        self._reset_state()
        self._report_state(OK, NodeStatus.UNCONFIGURED.value, "cleaned up", self._now())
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
            if self.planner is not None:
                self.planner.close()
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
        self._settings.changed()
        if not self._configured:  # nothing to replan or retime; configure reads the new values
            return
        for p in parameters:
            if p.name in REPLAN_PARAMETERS:  # (the worker keeps a budget search for its own budget only)
                self._aim += 1 if p.name in BUDGET_PARAMETERS else 0
                self._scheduler.changed(f"parameter {p.name}", complete=True)
            elif p.name == "replan_rate_hz":
                self._scheduler.configure(rate_hz=p.value)
                self._pace_housekeeping()
            elif p.name == "replan.settle_s":
                self._scheduler.configure(settle_s=p.value)
            elif p.name == "startup.wait_for_obstacles_s":
                self._scheduler.configure(startup_wait_s=p.value)
        self._kick()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _state_values(self) -> dict[str, str]:
        """The node's part of the diagnostics counters (see :class:`~rcs_planner.ros.reporting.Reporter`)."""
        return {
            "published_plans": str(self.published_plans),
            "codegen": self.planner.codegen_status if self.planner is not None else "off",
            "builds": str(self.planner.builds if self.planner is not None else 0),
            "goal": "nan nan" if self._plan_goal is None else f"{self._plan_goal[0]:.9g} {self._plan_goal[1]:.9g}",
            "lifecycle": "active" if self._active else ("inactive" if self._configured else "unconfigured"),
        }


def main(args: list[str] | None = None) -> None:
    """Run the planner node until SIGINT or SIGTERM."""
    # the planning worker holds the GIL in short compiled calls; switch threads often so that the
    # executor answers within milliseconds while it solves
    sys.setswitchinterval(0.001)
    run_node(RcsPlannerNode, "rcs_planner", args)


if __name__ == "__main__":
    main()
