"""fake_obstacle_publisher: plays a scenario file onto the topics a tracker and a robot would use.

At start-up the node draws the obstacles' "true" velocities once, from the scenario's nominal
velocities and variances (parameter ``seed``; ``nominal_only`` uses the nominal velocities).
The obstacles then move with their true velocities from the scenario's positions at the
node's start time, while the messages report what a tracker would estimate: the true
position now, but the NOMINAL velocity with the scenario's variance as its covariance. The
planner therefore faces real uncertainty: its predictions drift from the truth the way the
scenario's variances say they may.

Published (relative names):

- ``mode: odometry``: one nav_msgs/Odometry per obstacle on ``obstacles`` (child_frame_id the
  obstacle id, oriented along its nominal velocity, twist in that child frame as REP 105 says);
- ``mode: pointcloud``: one sensor_msgs/PointCloud2 snapshot on ``obstacles_cloud``;
- ``publish_goal``: the scenario goal on ``goal_pose`` (reliable, transient local), again every
  ``goal_period_s`` so that a planner with a volatile subscription that starts later gets it;
- ``publish_robot``: the robot on ``odom``, from the scenario start, following the latest
  ``plan`` open loop (poses interpolated by their stamps), held at a plan's end.

All messages are in ``frame_id`` and stamped with the node clock, at ``rate_hz``.
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2

from msg_adapters import (
    odometry_from_obstacle,
    plan_arrays_from_path,
    pointcloud_from_obstacles,
    quaternion_from_yaw,
    seconds_to_stamp,
    stamp_to_seconds,
)
from rcs_planner.planning.scene import Obstacle, Scene, load_scene, resolve_scenario
from rcs_planner.ros.parameters import FAKE_PUBLISHER_PARAMETERS, check_choice, descriptor
from rcs_planner.ros.qos import DRIVER_ODOM_QOS, LATCHED_GOAL_QOS, PLAN_QOS, TRACKER_QOS
from rcs_planner.ros.runtime import run_node


def draw_true_velocities(scene: Scene, seed: int, nominal_only: bool = False) -> np.ndarray:
    """One velocity per obstacle, shape (N, 2): nominal + N(0, diag(velocity_variance)), or nominal."""
    nominal = np.array([ob.velocity for ob in scene.obstacles], dtype=float).reshape(-1, 2)
    if nominal_only:
        return nominal
    sigma = np.sqrt(np.array([ob.velocity_variance for ob in scene.obstacles], dtype=float).reshape(-1, 2))
    return nominal + np.random.default_rng(seed).standard_normal(nominal.shape) * sigma



class FakeObstaclePublisher(Node):
    """Publishes a scenario's obstacles (and optionally its goal and an open-loop robot)."""

    def __init__(self, node_name: str = "fake_obstacle_publisher", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.add_on_set_parameters_callback(self._validate_parameters)
        for spec in FAKE_PUBLISHER_PARAMETERS:
            self.declare_parameter(spec.name, spec.default, descriptor(spec))

        self.frame_id: str = self.get_parameter("frame_id").value
        self.robot_frame_id: str = self.get_parameter("robot_frame_id").value
        path = resolve_scenario(self.get_parameter("scenario").value)
        #: the scenario played; obstacle positions at start_time
        self.scene: Scene = load_scene(path)
        #: velocity each obstacle really moves with, (N, 2)
        self.true_velocities = draw_true_velocities(self.scene, self.get_parameter("seed").value,
                                                    self.get_parameter("nominal_only").value)
        #: node clock time (s) at which the obstacles are at the scenario's positions
        self.start_time = self._now()
        self._plan: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

        self._odometry_pub = self.create_publisher(Odometry, "obstacles", TRACKER_QOS)
        self._cloud_pub = self.create_publisher(PointCloud2, "obstacles_cloud", TRACKER_QOS)
        self._robot_pub = None
        if self.get_parameter("publish_robot").value:
            self._robot_pub = self.create_publisher(Odometry, "odom", DRIVER_ODOM_QOS)
            self.create_subscription(Path, "plan", self._on_plan, PLAN_QOS)
        if self.get_parameter("publish_goal").value:
            self._goal_pub = self.create_publisher(PoseStamped, "goal_pose", LATCHED_GOAL_QOS)
            self._publish_goal()
            self.create_timer(self.get_parameter("goal_period_s").value, self._publish_goal)
        self.create_timer(1.0 / self.get_parameter("rate_hz").value, self._on_timer)
        self.get_logger().info(
            f"playing {path.name}: {len(self.scene.obstacles)} obstacles as {self.get_parameter('mode').value} "
            f"in frame {self.frame_id!r}")

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        specs = {spec.name: spec for spec in FAKE_PUBLISHER_PARAMETERS}
        reasons = [why for p in parameters if p.name in specs and (why := check_choice(specs[p.name], p.value))]
        return SetParametersResult(successful=not reasons, reason="; ".join(reasons))

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ obstacles
    def true_obstacles(self, t: float) -> list[Obstacle]:
        """What a tracker reports at node time ``t``: true positions, nominal velocities and variances."""
        dt = float(t) - self.start_time
        return [
            Obstacle(position=(ob.position[0] + v[0] * dt, ob.position[1] + v[1] * dt), velocity=ob.velocity,
                     velocity_variance=ob.velocity_variance, id=ob.id, radius=ob.radius)
            for ob, v in zip(self.scene.obstacles, self.true_velocities.tolist())
        ]

    def _on_timer(self) -> None:
        now = self._now()
        obstacles = self.true_obstacles(now)
        if self.get_parameter("mode").value == "pointcloud":
            self._cloud_pub.publish(pointcloud_from_obstacles(obstacles, now, self.frame_id))
        else:
            for ob in obstacles:
                speed = math.hypot(*ob.velocity)
                yaw = math.atan2(ob.velocity[1], ob.velocity[0]) if speed > 0.0 else 0.0
                self._odometry_pub.publish(odometry_from_obstacle(ob, now, self.frame_id, yaw=yaw))
        if self._robot_pub is not None:
            self._robot_pub.publish(self._robot_odometry(now))

    # ------------------------------------------------------------------ goal and robot
    def _publish_goal(self) -> None:
        msg = PoseStamped()
        msg.header.frame_id = self.frame_id
        msg.header.stamp = seconds_to_stamp(self._now())
        msg.pose.position.x, msg.pose.position.y = (float(v) for v in self.scene.agent.goal)
        msg.pose.orientation.w = 1.0
        self._goal_pub.publish(msg)

    def _on_plan(self, msg: Path) -> None:
        if msg.header.frame_id != self.frame_id or not msg.poses:
            return
        t, x, y, yaw = plan_arrays_from_path(msg)
        self._plan = (t + stamp_to_seconds(msg.header.stamp), x, y, yaw)

    def robot_state(self, t: float) -> tuple[np.ndarray, float, np.ndarray]:
        """The robot's position (2,), yaw and velocity (2,) in ``frame_id`` at node time ``t``."""
        if self._plan is None:
            start, goal = np.asarray(self.scene.agent.start, float), np.asarray(self.scene.agent.goal, float)
            return start, math.atan2(*(goal - start)[::-1]), np.zeros(2)
        ts, x, y, yaw = self._plan
        xy = np.array([np.interp(t, ts, x), np.interp(t, ts, y)])
        k = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 1))
        velocity = np.zeros(2)
        if ts[0] <= t < ts[-1] and k + 1 < ts.size and ts[k + 1] > ts[k]:
            velocity = np.array([x[k + 1] - x[k], y[k + 1] - y[k]]) / (ts[k + 1] - ts[k])
        return xy, float(yaw[k]), velocity

    def _robot_odometry(self, now: float) -> Odometry:
        xy, yaw, v = self.robot_state(now)
        msg = Odometry()
        msg.header.frame_id = self.frame_id
        msg.header.stamp = seconds_to_stamp(now)
        msg.child_frame_id = self.robot_frame_id
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(xy[0]), float(xy[1])
        msg.pose.pose.orientation = quaternion_from_yaw(yaw)
        c, s = math.cos(yaw), math.sin(yaw)  # twist in the child frame (REP 105)
        msg.twist.twist.linear.x = float(c * v[0] + s * v[1])
        msg.twist.twist.linear.y = float(-s * v[0] + c * v[1])
        return msg


def main(args: list[str] | None = None) -> None:
    """Run the fake obstacle publisher until SIGINT or SIGTERM."""
    run_node(FakeObstaclePublisher, "fake_obstacle_publisher", args)


if __name__ == "__main__":
    main()
