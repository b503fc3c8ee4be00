"""Nav2-style integration over real DDS: lifecycle, plans on request, goal preemption, sim time,
robot poses in other frames, goal heading. The node runs as a subprocess; every wait is bounded."""

from __future__ import annotations

import math
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from nav_msgs.msg import Odometry
from nav_msgs.srv import GetPlan
from rcl_interfaces.srv import GetParameters
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import (
    PARAMS_FILE,
    Probe,
    call_service,
    goal_message,
    path_xy,
    private_context,
    process_stderr,
    spin_for,
    spin_until,
    start_ros_process,
    status_values,
    stop_ros_process,
)
from rosgraph_msgs.msg import Clock

from msg_adapters import pointcloud_from_obstacles, quaternion_from_yaw, stamp_to_seconds, yaw_from_quaternion
from rcs_planner.planning.scene import Obstacle

#: every test here starts the node as a subprocess
pytestmark = pytest.mark.slow

BASE = ["--params-file", str(PARAMS_FILE), "-p", "intervals:=20", "-p", "multistart.max_starts:=2",
        "-p", "monte_carlo.samples:=100", "-p", "replan_rate_hz:=20.0", "-p", "solver.codegen:=false"]
START_S = 60.0
WAIT_S = 30.0
#: the state each transition this file requests leads to
GOAL_STATES = {Transition.TRANSITION_CONFIGURE: "inactive", Transition.TRANSITION_ACTIVATE: "active",
               Transition.TRANSITION_DEACTIVATE: "inactive", Transition.TRANSITION_CLEANUP: "unconfigured",
               Transition.TRANSITION_INACTIVE_SHUTDOWN: "finalized"}
OBSTACLES = [Obstacle((8.0, 3.0), (0.0, -0.3), (0.0, 0.05), id="1")]


class Client:
    """The probe with service clients of the node ``/rcs_planner``."""

    def __init__(self, executor: SingleThreadedExecutor, probe: Probe) -> None:
        self.executor, self.probe = executor, probe
        self.change = probe.create_client(ChangeState, "/rcs_planner/change_state")
        self.state = probe.create_client(GetState, "/rcs_planner/get_state")
        self.transitions = probe.create_client(GetAvailableTransitions, "/rcs_planner/get_available_transitions")
        self.plan = probe.create_client(GetPlan, "/rcs_planner/make_plan")
        self.params = probe.create_client(GetParameters, "/rcs_planner/get_parameters")
        self.clock_pub = probe.create_publisher(Clock, "/clock", 10)
        self.pose_pub = probe.create_publisher(PoseWithCovarianceStamped, "pose", 10)

    def call(self, client, request, timeout_s: float = WAIT_S, resend_s: float | None = None):
        """The reply of a request that may be served twice (sent again while no reply comes)."""
        assert spin_until(self.executor, client.service_is_ready, START_S), f"{client.srv_name} not ready"
        reply = call_service(self.executor, client, request, timeout_s, resend_s)
        assert reply is not None, f"no answer from {client.srv_name}"
        return reply

    def wait_up(self) -> None:
        """Until the node's subscriptions are matched and it reports its problem built."""
        assert spin_until(self.executor, lambda: self.probe.goal_pub.get_subscription_count() > 0
                          and self.probe.cloud_pub.get_subscription_count() > 0, START_S), "no subscriptions"
        assert self.wait_status(lambda v: v.get("status") not in ("building", "unconfigured", None), START_S)

    def lifecycle(self) -> str:
        return self.call(self.state, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        """Whether the node took the transition. A transition must not be requested twice, so a request
        without a reply is sent again only when the state shows that nothing happened (see call_service)."""
        request = ChangeState.Request(transition=Transition(id=transition_id))
        before = self.lifecycle()
        assert spin_until(self.executor, self.change.service_is_ready, START_S), "change_state not ready"
        for _ in range(3):
            reply = call_service(self.executor, self.change, request, WAIT_S / 3, resend_s=WAIT_S)
            if reply is not None:
                return reply.success
            if (now := self.lifecycle()) != before:  # taken (or failed on the way), the reply lost
                return now == GOAL_STATES[transition_id]
        raise AssertionError("no answer from /rcs_planner/change_state")

    def values(self) -> dict[str, str]:
        statuses = self.probe.statuses("rcs_planner")
        return status_values(statuses[-1]) if statuses else {}

    def wait_status(self, predicate, timeout_s: float = WAIT_S) -> dict[str, str] | None:
        found = spin_until(self.executor, lambda: any(predicate(status_values(s))
                                                      for s in self.probe.statuses("rcs_planner")), timeout_s)
        if not found:
            return None
        return next(status_values(s) for s in reversed(self.probe.statuses("rcs_planner"))
                    if predicate(status_values(s)))

    def make_plan(self, start: PoseStamped, goal: PoseStamped) -> GetPlan.Response:
        return self.call(self.plan, GetPlan.Request(start=start, goal=goal), timeout_s=2 * WAIT_S, resend_s=WAIT_S)


@pytest.fixture
def node_with(ros_env: dict[str, str], tmp_path: Path) -> Iterator:
    """Start the node with extra arguments: ``node_with(*args) -> (client, proc)``; stopped afterwards."""
    procs = []
    with private_context(domain_id=int(ros_env["ROS_DOMAIN_ID"]), discovery="LOCALHOST") as context:
        executor = SingleThreadedExecutor(context=context)
        probe = Probe(context)
        executor.add_node(probe)
        client = Client(executor, probe)

        def start(*args: str):
            proc = start_ros_process("rcs_planner.ros.node", BASE + list(args), ros_env, tmp_path, "planner")
            procs.append(proc)
            return client, proc

        try:
            yield start
        finally:
            codes = [stop_ros_process(p, signal.SIGINT, 20.0) for p in procs]
            executor.shutdown()
            probe.destroy_node()
    for proc, code in zip(procs, codes):
        assert code == 0, process_stderr(proc)[-3000:]
        assert "Traceback" not in process_stderr(proc)


def pose(x: float, y: float, frame: str = "map", yaw: float = 0.0) -> PoseStamped:
    msg = goal_message(x, y, frame_id=frame)
    msg.pose.orientation = quaternion_from_yaw(yaw)
    return msg


def test_every_lifecycle_transition_and_a_refused_one(node_with):
    client, proc = node_with("-p", "autostart:=false")
    assert client.lifecycle() == "unconfigured"
    labels = {t.transition.label for t in client.call(client.transitions,
                                                        GetAvailableTransitions.Request()).available_transitions}
    assert "configure" in labels
    assert not client.transition(Transition.TRANSITION_ACTIVATE)  # refused: not configured
    assert client.lifecycle() == "unconfigured"
    assert client.transition(Transition.TRANSITION_CONFIGURE) and client.lifecycle() == "inactive"
    client.probe.cloud_pub.publish(pointcloud_from_obstacles(OBSTACLES, 0.0, "map"))
    client.probe.goal_pub.publish(pose(16.0, 0.0))
    assert client.wait_status(lambda v: v.get("status") == "ready" or v.get("lifecycle") == "inactive")
    assert not client.probe.plans  # inactive: no planning, no plan
    assert client.transition(Transition.TRANSITION_ACTIVATE) and client.lifecycle() == "active"
    assert spin_until(client.executor, lambda: len(client.probe.plans) > 0, START_S), "no plan once active"
    assert client.transition(Transition.TRANSITION_DEACTIVATE) and client.lifecycle() == "inactive"
    count = len(client.probe.plans)
    client.probe.goal_pub.publish(pose(16.0, 1.0))
    assert client.wait_status(lambda v: v.get("lifecycle") == "inactive")
    assert len(client.probe.plans) == count  # deactivated: nothing published
    assert client.transition(Transition.TRANSITION_ACTIVATE)
    assert spin_until(client.executor, lambda: len(client.probe.plans) > count, START_S)  # the kept goal plans
    assert client.transition(Transition.TRANSITION_DEACTIVATE)
    assert client.transition(Transition.TRANSITION_CLEANUP) and client.lifecycle() == "unconfigured"
    assert client.transition(Transition.TRANSITION_CONFIGURE) and client.lifecycle() == "inactive"
    assert client.transition(Transition.TRANSITION_INACTIVE_SHUTDOWN) and client.lifecycle() == "finalized"
    assert proc.poll() is None


def test_a_bad_start_up_parameter_fails_configure_with_the_reason(node_with):
    client, proc = node_with("-p", "autostart:=false", "-p", "max_speed:=-1.0")
    assert not client.transition(Transition.TRANSITION_CONFIGURE)
    assert client.lifecycle() == "unconfigured" and proc.poll() is None
    assert spin_until(client.executor, lambda: any("max_speed" in w for w in client.probe.warnings()), 10.0), \
        process_stderr(proc)[-3000:]


def test_make_plan_answers_valid_and_bad_requests_and_keeps_the_published_plan(node_with):
    client, proc = node_with()
    client.wait_up()
    client.probe.cloud_pub.publish(pointcloud_from_obstacles(OBSTACLES, 0.0, "map"))
    client.probe.goal_pub.publish(pose(16.0, 0.0))
    assert spin_until(client.executor, lambda: len(client.probe.plans) > 0, START_S)
    published = len(client.probe.plans)
    reply = client.make_plan(PoseStamped(), pose(12.0, -2.0))  # empty start frame: the robot
    t, xy = path_xy(reply.plan)
    assert reply.plan.header.frame_id == "map" and len(reply.plan.poses) > 2
    np.testing.assert_allclose(xy[0], (0.0, 0.0), atol=1e-6)
    np.testing.assert_allclose(xy[-1], (12.0, -2.0), atol=1e-9)
    assert np.all(np.diff(t) > 0.0) and stamp_to_seconds(reply.plan.poses[0].header.stamp) > 0.0
    reply = client.make_plan(pose(1.0, 1.0), pose(14.0, 2.0))
    np.testing.assert_allclose(path_xy(reply.plan)[1][[0, -1]], [(1.0, 1.0), (14.0, 2.0)], atol=1e-6)
    bad = [(pose(1.0, 1.0, frame="odom"), pose(10.0, 0.0), "frame"),
           (PoseStamped(), pose(math.nan, 0.0), "nan"),
           (PoseStamped(), pose(5e5, 0.0), "workspace_radius_m"),
           (PoseStamped(), pose(8.0, 3.0), "inside the safe distance")]
    for start, goal, reason in bad:
        reply = client.make_plan(start, goal)
        assert reply.plan.poses == [], reason
        assert spin_until(client.executor, lambda reason=reason: any(reason in w for w in client.probe.warnings())
                          or reason in client.values().get("last_rejection", ""), 10.0), reason
    assert len(client.probe.plans) >= published
    assert all(path_xy(p)[1][-1].tolist() == [16.0, 0.0] for p in client.probe.plans)  # not replaced


def test_make_plan_is_served_while_the_node_replans(node_with):
    client, _proc = node_with("-p", "replan_rate_hz:=200.0")
    client.wait_up()
    client.probe.goal_pub.publish(pose(16.0, 0.0))
    client.probe.repeat_cloud(lambda now: pointcloud_from_obstacles(OBSTACLES, now, "map"))
    assert spin_until(client.executor, lambda: len(client.probe.plans) > 3, START_S)
    for k in range(3):
        reply = client.make_plan(PoseStamped(), pose(10.0 + k, 1.0))
        assert len(reply.plan.poses) > 2
    count = len(client.probe.plans)
    assert spin_until(client.executor, lambda: len(client.probe.plans) > count, WAIT_S)  # updates go on
    client.probe.repeat_cloud(None)


def test_a_new_goal_preempts_and_plans_say_which_goal_they_answer(node_with):
    client, _proc = node_with()
    client.wait_up()
    client.probe.cloud_pub.publish(pointcloud_from_obstacles(OBSTACLES, 0.0, "map"))
    client.probe.goal_pub.publish(pose(16.0, 0.0))
    assert client.wait_status(lambda v: v.get("goal") == "16 0" and v.get("status") == "solved", START_S)
    client.probe.goal_pub.publish(pose(12.0, 4.0))
    values = client.wait_status(lambda v: v.get("goal") == "12 4" and v.get("status") == "solved")
    assert values is not None
    assert spin_until(client.executor, lambda: path_xy(client.probe.plans[-1])[1][-1].tolist() == [12.0, 4.0],
                      WAIT_S)


def test_sim_time_stamps_plans_and_a_paused_clock_pauses_replanning_and_expiry(node_with):
    """With use_sim_time the node's clock is /clock: plans are stamped in sim time, the rate cap
    counts sim time, and while the clock stands still no track expires."""
    period = 1.0  # the rate cap, s of sim time
    client, _proc = node_with("-p", "use_sim_time:=true", "-p", "obstacle_timeout_s:=5.0",
                              "-p", f"replan_rate_hz:={1.0 / period}")
    sim = [1000.0]

    def tick(step: float = 0.01) -> bool:
        sim[0] += step
        client.clock_pub.publish(Clock(clock=Time(sec=int(sim[0]), nanosec=int(1e9 * (sim[0] % 1.0)))))
        return True

    def last_goal() -> list[float]:
        return path_xy(client.probe.plans[-1])[1][-1].tolist() if client.probe.plans else []

    assert spin_until(client.executor, lambda: client.clock_pub.get_subscription_count() > 0
                      and client.probe.goal_pub.get_subscription_count() > 0
                      and client.probe.cloud_pub.get_subscription_count() > 0, START_S)
    # the clock runs (10 ms of sim time per step): the node builds, then plans in sim time
    assert spin_until(client.executor, lambda: tick() and client.values().get("status") not in (
        None, "building", "unconfigured"), START_S)
    client.probe.cloud_pub.publish(pointcloud_from_obstacles(OBSTACLES, sim[0], "map"))
    client.probe.goal_pub.publish(pose(16.0, 0.0))
    assert spin_until(client.executor, lambda: tick() and len(client.probe.plans) > 0, START_S)
    stamp = stamp_to_seconds(client.probe.plans[-1].header.stamp)
    assert 1000.0 < stamp <= sim[0]  # sim time, not the wall clock
    # past the rate cap (and 0.2 s more, for /clock messages still on their way), then the clock stops
    assert spin_until(client.executor, lambda: tick() and sim[0] > stamp + period + 0.2
                      and client.values().get("obstacles") == "1", WAIT_S)
    paused = sim[0]
    # a goal is planned at once while the clock stands still: the rate cap has passed
    client.probe.goal_pub.publish(pose(14.0, 1.0))
    assert spin_until(client.executor, lambda: last_goal() == [14.0, 1.0], WAIT_S)
    planned = stamp_to_seconds(client.probe.plans[-1].header.stamp)
    assert stamp + period <= planned <= paused
    # the next goal waits for the rate cap in sim time: wall time passes, sim time does not
    count = len(client.probe.plans)
    client.probe.goal_pub.publish(pose(14.0, -1.0))
    spin_for(client.executor, 2.0 * period)
    assert len(client.probe.plans) == count
    assert client.values().get("obstacles") == "1"  # and the cloud (timeout 5 s) has not expired
    # the clock moves on: the goal is planned one period of sim time after the last start, and
    # 5 s of sim time after it was published the cloud expires
    assert spin_until(client.executor, lambda: tick(0.05) and last_goal() == [14.0, -1.0], WAIT_S)
    assert stamp_to_seconds(client.probe.plans[-1].header.stamp) >= planned + period - 1e-6
    assert spin_until(client.executor, lambda: tick(0.05) and client.values().get("obstacles") == "0", WAIT_S)


def test_both_pose_types_and_a_frame_offset_set_the_start(node_with):
    client, _proc = node_with("-p", 'robot_frame_offsets:=["odom 10.0 5.0 1.5707963267948966"]')
    client.wait_up()
    client.probe.goal_pub.publish(pose(20.0, 0.0))
    assert spin_until(client.executor, lambda: len(client.probe.plans) > 0, START_S)
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = "map"
    msg.pose.pose.position.x, msg.pose.pose.position.y = 2.0, 1.0
    msg.pose.pose.orientation.w = 1.0
    client.pose_pub.publish(msg)
    client.probe.goal_pub.publish(pose(20.0, 0.5))  # a change, so that it plans from the new start
    assert spin_until(client.executor, lambda: np.allclose(path_xy(client.probe.plans[-1])[1][0], (2.0, 1.0),
                                                           atol=1e-6), WAIT_S)
    odom = odometry_in("odom", 1.0, 0.0)  # (1, 0) in odom is (10, 6) in map with the offset
    client.probe.odom_pub.publish(odom)
    client.probe.goal_pub.publish(pose(20.0, 0.0))
    assert spin_until(client.executor, lambda: np.allclose(path_xy(client.probe.plans[-1])[1][0], (10.0, 6.0),
                                                           atol=1e-6), WAIT_S)
    rejected = int(client.values().get("rejected_messages", "0"))
    client.probe.odom_pub.publish(odometry_in("base_footprint", 0.0, 0.0))
    assert client.wait_status(lambda v: int(v.get("rejected_messages", "0")) > rejected)


def odometry_in(frame: str, x: float, y: float) -> Odometry:
    """A robot Odometry at (x, y) in ``frame``."""
    msg = Odometry()
    msg.header.frame_id = frame
    msg.child_frame_id = "base_link"
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.w = 1.0
    return msg


def test_a_respected_goal_heading_ends_the_plan_at_the_goal_yaw(node_with):
    client, _proc = node_with("-p", "goal_heading:=respect", "-p", "goal_heading_tolerance:=0.05")
    client.wait_up()
    client.probe.goal_pub.publish(pose(16.0, 0.0, yaw=math.pi / 2))
    assert spin_until(client.executor, lambda: len(client.probe.plans) > 0, START_S)
    path = client.probe.plans[-1]
    assert yaw_from_quaternion(path.poses[-1].pose.orientation) == pytest.approx(math.pi / 2, abs=1e-9)
    # the last segment itself points along the goal yaw, within the tolerance
    _t, xy = path_xy(path)
    d = xy[-1] - xy[-2]
    assert abs(math.atan2(d[1], d[0]) - math.pi / 2) <= 0.05 + 1e-6
