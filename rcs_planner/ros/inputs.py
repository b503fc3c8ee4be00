"""The node's input callbacks: validate, adapt (:mod:`msg_adapters`) and store; never plan.

Each callback rejects a bad message with a warning that names the topic and the field (or
the parameter that refused it), stores a good one in the node's tracks, cloud snapshot, goal
or robot pose, and tells the scheduler what changed.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import PointCloud2

from msg_adapters import (
    obstacle_columns_from_pointcloud,
    obstacle_from_odometry,
    robot_pose_from_pose,
    robot_state_from_odometry,
    yaw_from_quaternion,
)
from rcs_planner.planning.obstacles import ObstacleArrays, implausible
from rcs_planner.ros.parameters import NodeSettings
from rcs_planner.ros.tracks import CloudSnapshot

__all__ = ["InputCallbacks"]


class InputCallbacks:
    """The subscriptions' callbacks of :class:`~rcs_planner.ros.node.RcsPlannerNode` (a mixin: it uses
    the node's ``report``, ``frame_id``, ``_frame_offsets``, ``_settings()``, ``_now()``, the stored
    inputs ``_tracks``, ``_cloud``, ``_goal``, ``_goal_yaw``, ``_robot``, and ``_scheduler``, ``_kick()``)."""

    def _admitted(self, topic: str, convert: Callable[[], tuple], label: Callable[[object], str],
                  s: NodeSettings, whole: str = "") -> tuple | None:
        """``(converted, stamp, now)`` of a message on ``topic`` that ``convert()`` adapts, or None when it
        is rejected (a bad field, a stale or future stamp, an implausible speed or variance), with the
        reason; ``label(converted)`` names it in the stale warning, ``whole`` ends the implausible one.
        An unstamped message (stamp 0) is seen now."""
        try:
            converted, stamp = convert()
        except ValueError as exc:
            self.report.reject(f"{topic}: {exc}")
            return None
        now = self._now()
        if self.report.stale(topic, label(converted), stamp, now, s.timeout, s.max_future):
            return None
        arrays = converted if isinstance(converted, ObstacleArrays) else ObstacleArrays.of([converted])
        why = implausible(arrays, s.max_obstacle_speed, s.max_velocity_variance)
        if why is not None:
            self.report.reject(f"{topic}: {why}{whole}")
            return None
        return converted, stamp if stamp > 0.0 else now, now

    def _on_obstacle(self, msg: Odometry) -> None:
        s = self._settings()
        got = self._admitted("obstacles", lambda: obstacle_from_odometry(msg, s.default_variance, self.frame_id),
                             lambda obstacle: f"obstacles: track {obstacle.id!r}", s)
        if got is not None:
            self._tracks.update(*got)
            self._scheduler.changed("obstacles", obstacles=True)
            self._kick()

    def _on_cloud(self, msg: PointCloud2) -> None:
        s = self._settings()
        points = int(msg.height) * int(msg.width)
        if points > s.max_cloud_points:
            self.report.reject(f"obstacles_cloud: {points} points exceed max_cloud_points = {s.max_cloud_points}; "
                               "the cloud is rejected whole")
            return
        got = self._admitted("obstacles_cloud",
                             lambda: obstacle_columns_from_pointcloud(msg, s.default_variance, self.frame_id),
                             lambda _arrays: f"obstacles_cloud ({points} points)", s,
                             whole="; the cloud is rejected whole")
        if got is not None:
            self._cloud = CloudSnapshot.of(*got)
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
            self.report.reject(why)
            return
        p = msg.pose.position
        goal = (float(p.x), float(p.y))
        yaw = yaw_from_quaternion(msg.pose.orientation, "goal_pose", "pose.orientation")
        if goal != self._goal or yaw != self._goal_yaw:
            # a new goal preempts the old one: the plan running for it is superseded
            self._goal, self._goal_yaw = goal, yaw
            self._aim += 1
            self._scheduler.changed("goal", complete=True)
            self._kick()

    def _robot_in_frame(self, topic: str, xy, frame: str) -> tuple[float, float] | None:
        """A robot position in the planning frame: as given, or through ``robot_frame_offsets``; None
        (rejected, with the reason) for another frame."""
        if frame == self.frame_id:
            return float(xy[0]), float(xy[1])
        offset = self._frame_offsets.get(frame)
        if offset is None:
            self.report.reject(f"{topic}: header.frame_id: frame {frame!r} differs from planning frame "
                               f"{self.frame_id!r} and robot_frame_offsets has no entry for it; this install has "
                               "no tf2")
            return None
        ox, oy, oyaw = offset
        c, s_ = math.cos(oyaw), math.sin(oyaw)
        return ox + c * float(xy[0]) - s_ * float(xy[1]), oy + s_ * float(xy[0]) + c * float(xy[1])

    def _on_odom(self, msg: Odometry) -> None:
        try:
            xy, _yaw, _speed, _stamp = robot_state_from_odometry(msg, None)
        except ValueError as exc:
            self.report.reject(f"odom: {exc}")
            return
        robot = self._robot_in_frame("odom", xy, msg.header.frame_id)
        if robot is not None:
            self._robot = robot

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            xy, _yaw, frame, _stamp = robot_pose_from_pose(msg)
        except ValueError as exc:
            self.report.reject(f"pose: {exc}")
            return
        robot = self._robot_in_frame("pose", xy, frame)
        if robot is not None:
            self._robot = robot
