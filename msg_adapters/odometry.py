"""nav_msgs/Odometry <-> Obstacle, and the robot's own state from Odometry.

Conventions (REP 105 / the Odometry message definition): the pose is in
``header.frame_id``, the twist in ``child_frame_id``. The planner is planar, so the
linear velocity (x, y) and its 2x2 covariance block are rotated into the header frame by
the yaw of ``pose.pose.orientation`` (roll and pitch are ignored):
``v = R(yaw) v_body`` and ``Sigma = R(yaw) Sigma_body R(yaw)^T``; the obstacle's
``velocity_variance`` is the diagonal of ``Sigma`` (the planner's model has independent
components, so the rotated cross term is dropped).

Every check raises ValueError naming the field and the track (``child_frame_id``).
There is no tf2 here: a message in a frame other than the planning frame is rejected.
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped, Quaternion
from nav_msgs.msg import Odometry

from rcs_planner.planning.scene import Obstacle

from .stamps import seconds_to_stamp, stamp_to_seconds

#: variances below this fraction of the largest one are round-off of a zero
ROUND_OFF = 1e-12

#: indices of the (vx, vy) block in the row-major 6x6 twist covariance
_COV_XX, _COV_XY, _COV_YX, _COV_YY = 0, 1, 6, 7


def yaw_from_quaternion(q: Quaternion, who: str = "message", field: str = "orientation") -> float:
    """Yaw (rotation about z) of a quaternion, which need not be normalised; rejects NaN/inf and zero norm."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    for name, value in (("x", x), ("y", y), ("z", z), ("w", w)):
        _finite(value, f"{field}.{name}", who)
    if x * x + y * y + z * z + w * w < 1e-18:
        raise ValueError(f"{who}: {field} is a zero-norm quaternion")
    # scale invariant form of atan2(2(wz + xy), 1 - 2(y^2 + z^2))
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def quaternion_from_yaw(yaw: float) -> Quaternion:
    """The unit quaternion of a rotation by ``yaw`` about z."""
    half = 0.5 * float(yaw)
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def _finite(value: float, field: str, who: str) -> float:
    if math.isnan(value):
        raise ValueError(f"{who}: {field} is NaN")
    if math.isinf(value):
        raise ValueError(f"{who}: {field} is {'inf' if value > 0 else '-inf'}")
    return value


def _check_frame(frame_id: str, expected_frame: str | None, who: str) -> None:
    if expected_frame is not None and frame_id != expected_frame:
        raise ValueError(
            f"{who}: header.frame_id: frame {frame_id!r} differs from planning frame {expected_frame!r}; "
            "transforming between frames needs tf2, which this install does not have"
        )


def _check_default_variance(value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"default_velocity_variance must be finite and >= 0, got {value}")
    return value


def _rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def obstacle_from_odometry(msg: Odometry, default_velocity_variance: float,
                           expected_frame: str | None = None) -> tuple[Obstacle, float]:
    """An Obstacle (at the message's stamp) and that stamp in seconds, from one tracked obstacle's Odometry.

    ``id`` is ``child_frame_id``; position is ``pose.pose.position`` (x, y); velocity and its
    variance are rotated from the child frame into the header frame. When the whole (vx, vy)
    covariance block is zero (unknown), both components get ``default_velocity_variance``.
    Raises ValueError (naming field and track) on NaN/inf, negative variance, a covariance block
    that is not positive semidefinite, an empty ``child_frame_id``, a zero-norm quaternion, or a
    ``header.frame_id`` other than ``expected_frame`` (when given).
    """
    default_velocity_variance = _check_default_variance(default_velocity_variance)
    track = msg.child_frame_id
    if not track:
        raise ValueError("track '': child_frame_id is empty; it is the track id and must be set")
    who = f"track {track!r}"
    _check_frame(msg.header.frame_id, expected_frame, who)
    pos = msg.pose.pose.position
    px = _finite(float(pos.x), "pose.pose.position.x", who)
    py = _finite(float(pos.y), "pose.pose.position.y", who)
    yaw = yaw_from_quaternion(msg.pose.pose.orientation, who, "pose.pose.orientation")
    lin = msg.twist.twist.linear
    v_body = np.array([_finite(float(lin.x), "twist.twist.linear.x", who),
                       _finite(float(lin.y), "twist.twist.linear.y", who)])
    cov = msg.twist.covariance
    block = [float(cov[i]) for i in (_COV_XX, _COV_XY, _COV_YX, _COV_YY)]
    for i, value in zip((_COV_XX, _COV_XY, _COV_YX, _COV_YY), block):
        _finite(value, f"twist.covariance[{i}]", who)
    for i, value in ((_COV_XX, block[0]), (_COV_YY, block[3])):
        if value < 0.0:
            raise ValueError(f"{who}: twist.covariance[{i}] is a negative variance ({value})")
    rot = _rotation(yaw)
    v = rot @ v_body
    if all(value == 0.0 for value in block):
        variance = (default_velocity_variance, default_velocity_variance)
    else:
        sigma_body = np.array([[block[0], block[1]], [block[2], block[3]]])
        sigma_body = 0.5 * (sigma_body + sigma_body.T)
        if np.linalg.eigvalsh(sigma_body)[0] < -1e-12 * max(1.0, float(np.abs(sigma_body).max())):
            raise ValueError(f"{who}: twist.covariance (vx, vy) block [0], [1], [6], [7] is not positive "
                             "semidefinite")
        diag = np.diag(rot @ sigma_body @ rot.T)
        # clip rounding below zero, and the round-off that rotating leaves on a zero variance
        floor = ROUND_OFF * max(float(diag[0]), float(diag[1]))
        variance = tuple(float(v) if v > floor else 0.0 for v in diag[:2])
    obstacle = Obstacle(position=(px, py), velocity=(float(v[0]), float(v[1])), velocity_variance=variance,
                        id=track)
    return obstacle, stamp_to_seconds(msg.header.stamp)


def odometry_from_obstacle(ob: Obstacle, stamp_s: float, frame_id: str, yaw: float = 0.0) -> Odometry:
    """The Odometry of an obstacle, the inverse of :func:`obstacle_from_odometry`.

    The orientation is ``yaw``; velocity and the (vx, vy) covariance block are expressed in the
    child frame (``v_body = R^T v``, ``Sigma_body = R^T diag(variance) R``). A zero variance
    writes an all-zero block, which the reader maps to its default variance.
    """
    if not ob.id:
        raise ValueError("track '': Obstacle.id is empty; it becomes child_frame_id and must be set")
    rot = _rotation(float(yaw))
    v_body = rot.T @ np.asarray(ob.velocity, dtype=float)
    sigma_body = rot.T @ np.diag(np.asarray(ob.velocity_variance, dtype=float)) @ rot
    msg = Odometry()
    msg.header.frame_id = frame_id
    msg.header.stamp = seconds_to_stamp(stamp_s)
    msg.child_frame_id = ob.id
    msg.pose.pose.position.x = float(ob.position[0])
    msg.pose.pose.position.y = float(ob.position[1])
    msg.pose.pose.position.z = 0.0
    msg.pose.pose.orientation = quaternion_from_yaw(yaw)
    msg.twist.twist.linear.x = float(v_body[0])
    msg.twist.twist.linear.y = float(v_body[1])
    cov = np.zeros(36)
    cov[[_COV_XX, _COV_XY, _COV_YX, _COV_YY]] = sigma_body.reshape(-1)
    msg.twist.covariance = cov
    return msg


def robot_state_from_odometry(msg: Odometry, expected_frame: str | None = None
                              ) -> tuple[np.ndarray, float, float, float]:
    """The robot's ``(xy, yaw, speed, stamp_s)`` from its Odometry.

    ``xy`` is ``pose.pose.position`` (x, y) as a float array of shape (2,), ``yaw`` from the
    orientation, ``speed`` the norm of the linear (x, y) velocity (frame independent) and
    ``stamp_s`` the header stamp in seconds. Raises ValueError on NaN/inf, a zero-norm
    quaternion or a ``header.frame_id`` other than ``expected_frame`` (when given).
    """
    who = f"robot {msg.child_frame_id!r}"
    _check_frame(msg.header.frame_id, expected_frame, who)
    pos = msg.pose.pose.position
    xy = np.array([_finite(float(pos.x), "pose.pose.position.x", who),
                   _finite(float(pos.y), "pose.pose.position.y", who)])
    yaw = yaw_from_quaternion(msg.pose.pose.orientation, who, "pose.pose.orientation")
    lin = msg.twist.twist.linear
    vx = _finite(float(lin.x), "twist.twist.linear.x", who)
    vy = _finite(float(lin.y), "twist.twist.linear.y", who)
    return xy, yaw, math.hypot(vx, vy), stamp_to_seconds(msg.header.stamp)


def robot_pose_from_pose(msg: PoseWithCovarianceStamped) -> tuple[np.ndarray, float, str, float]:
    """The robot's ``(xy, yaw, frame_id, stamp_s)`` from a PoseWithCovarianceStamped (AMCL style).

    Raises ValueError on NaN/inf or a zero-norm quaternion, naming the field.
    """
    who = "pose"
    pos = msg.pose.pose.position
    xy = np.array([_finite(float(pos.x), "pose.pose.position.x", who),
                   _finite(float(pos.y), "pose.pose.position.y", who)])
    yaw = yaw_from_quaternion(msg.pose.pose.orientation, who, "pose.pose.orientation")
    return xy, yaw, msg.header.frame_id, stamp_to_seconds(msg.header.stamp)
