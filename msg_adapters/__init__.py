"""Pure conversions between planner objects and ROS 2 messages (no rclpy, no node, no tf2).

Every function takes and returns plain message objects and float seconds, so it can be
tested without ``rclpy.init``. Invalid input raises ValueError naming the field (and the
track, for obstacles).
"""

from .odometry import (
    obstacle_from_odometry,
    odometry_from_obstacle,
    quaternion_from_yaw,
    robot_pose_from_pose,
    robot_state_from_odometry,
    yaw_from_quaternion,
)
from .plan import (
    DIAGNOSTIC_KEYS,
    STATUS_LEVELS,
    arrays_from_trajectory,
    crossing_time,
    diagnostics_from_plan,
    diagnostics_status,
    markers_from_plan,
    path_from_plan,
    plan_arrays_from_path,
    sensitivity_colors,
    trajectory_from_plan,
)
from .pointcloud import (
    obstacle_arrays_from_pointcloud,
    obstacle_columns_from_pointcloud,
    obstacles_from_pointcloud,
    pointcloud_from_obstacles,
)
from .stamps import seconds_to_duration, seconds_to_stamp, stamp_to_seconds

__all__ = [
    "DIAGNOSTIC_KEYS",
    "STATUS_LEVELS",
    "arrays_from_trajectory",
    "crossing_time",
    "diagnostics_from_plan",
    "diagnostics_status",
    "markers_from_plan",
    "obstacle_arrays_from_pointcloud",
    "obstacle_columns_from_pointcloud",
    "obstacle_from_odometry",
    "obstacles_from_pointcloud",
    "odometry_from_obstacle",
    "path_from_plan",
    "plan_arrays_from_path",
    "pointcloud_from_obstacles",
    "quaternion_from_yaw",
    "robot_pose_from_pose",
    "robot_state_from_odometry",
    "seconds_to_duration",
    "seconds_to_stamp",
    "sensitivity_colors",
    "stamp_to_seconds",
    "trajectory_from_plan",
    "yaw_from_quaternion",
]
