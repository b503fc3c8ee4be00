"""Plan -> nav_msgs/Path, trajectory_msgs/MultiDOFJointTrajectory, visualization markers, diagnostics.

A Plan's knot times ``t`` are relative to the plan start; ``start_time_s`` (float seconds,
the clock of the messages) makes them absolute. Obstacles passed with a plan are those of
the plan's scene, i.e. their positions are at the plan start (t = 0).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Transform, Twist
from nav_msgs.msg import Path
from std_msgs.msg import ColorRGBA
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from rcs_planner.planning.plan import Plan
from rcs_planner.planning.scene import Obstacle

from .odometry import quaternion_from_yaw, yaw_from_quaternion
from .stamps import seconds_to_duration, seconds_to_stamp, stamp_to_seconds

#: the KeyValue keys of :func:`diagnostics_from_plan`, in order
DIAGNOSTIC_KEYS = ("status", "solve_time_ms", "iterations", "starts", "travel_time_s", "collision_probability",
                   "collision_probability_method", "collision_probability_se", "obstacles", "mode", "weight")

#: diagnostic level of each solver status (``Status.value``) when the caller gives none
STATUS_LEVELS = {
    "solved": DiagnosticStatus.OK,
    "iteration_limit": DiagnosticStatus.WARN,
    "time_limit": DiagnosticStatus.WARN,
    "infeasible": DiagnosticStatus.ERROR,
    "failed": DiagnosticStatus.ERROR,
}

_LEVEL_NAMES = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR,
                "STALE": DiagnosticStatus.STALE}

#: marker ids inside the namespace: 0 DELETEALL, 1 the path, then _OBSTACLE_MARKERS per obstacle from 2
_PATH_ID = 1
_FIRST_OBSTACLE_ID = 2
_OBSTACLE_MARKERS = 4  # safe disc, 1-sigma ellipse, 2-sigma ellipse, text
_ELLIPSE_SEGMENTS = 48


# ----------------------------------------------------------------------------- checks
def _knots(plan: Plan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t, x, y = (np.asarray(a, dtype=float).reshape(-1) for a in (plan.t, plan.x, plan.y))
    if not (t.size == x.size == y.size):
        raise ValueError(f"plan: t, x, y have different lengths ({t.size}, {x.size}, {y.size})")
    if t.size == 0:
        raise ValueError("plan: t has no knots")
    for name, a in (("t", t), ("x", x), ("y", y)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ValueError(f"plan: {name}[{bad[0]}] is {a[bad[0]]}")
    dec = np.flatnonzero(np.diff(t) < 0.0)
    if dec.size:
        raise ValueError(f"plan: t decreases at t[{dec[0] + 1}] ({t[dec[0] + 1]} < {t[dec[0]]})")
    return t, x, y


def _headings(plan: Plan, size: int) -> np.ndarray:
    h = np.asarray(plan.headings(), dtype=float).reshape(-1)
    if h.size != size:
        raise ValueError(f"plan: heading has {h.size} values for {size} knots")
    bad = np.flatnonzero(~np.isfinite(h))
    if bad.size:
        raise ValueError(f"plan: heading[{bad[0]}] is {h[bad[0]]}")
    return h


# ----------------------------------------------------------------------------- path / trajectory
def _poses(plan: Plan, goal: tuple[float, float] | None,
           goal_yaw: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Checked knots and headings of ``plan``; ``goal`` and ``goal_yaw`` replace the last pose's position
    and orientation (the plan ends at the goal within the solver's tolerance)."""
    t, x, y = _knots(plan)
    yaw = _headings(plan, t.size)
    if goal is not None:
        x, y = x.copy(), y.copy()
        x[-1], y[-1] = float(goal[0]), float(goal[1])
    if goal_yaw is not None:
        yaw = np.array(yaw, dtype=float)
        yaw[-1] = float(goal_yaw)
    return t, x, y, yaw


def path_from_plan(plan: Plan, frame_id: str, start_time_s: float, goal: tuple[float, float] | None = None,
                   goal_yaw: float | None = None) -> Path:
    """A Path with one pose per knot, stamped ``start_time_s + t_k``, oriented by the plan's heading.

    With ``goal`` the last pose is the goal pose: its position is ``goal`` (the plan ends there
    within the solver's tolerance), and its orientation ``goal_yaw`` when given.
    """
    t, x, y, yaw = _poses(plan, goal, goal_yaw)
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = seconds_to_stamp(start_time_s)
    poses = []
    for tk, xk, yk, hk in zip(t.tolist(), x.tolist(), y.tolist(), yaw.tolist()):
        pose = PoseStamped()
        pose.header.frame_id = frame_id
        pose.header.stamp = seconds_to_stamp(start_time_s + tk)
        pose.pose.position = Point(x=xk, y=yk, z=0.0)
        pose.pose.orientation = quaternion_from_yaw(hk)
        poses.append(pose)
    msg.poses = poses
    return msg


def plan_arrays_from_path(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(t_rel, x, y, yaw)`` of a Path, times relative to ``header.stamp``; the inverse of :func:`path_from_plan`."""
    start = stamp_to_seconds(path.header.stamp)
    t = np.array([stamp_to_seconds(p.header.stamp) - start for p in path.poses], dtype=float)
    x = np.array([p.pose.position.x for p in path.poses], dtype=float)
    y = np.array([p.pose.position.y for p in path.poses], dtype=float)
    yaw = np.array([yaw_from_quaternion(p.pose.orientation, f"path pose {i}", "pose.orientation")
                    for i, p in enumerate(path.poses)], dtype=float)
    return t, x, y, yaw


def trajectory_from_plan(plan: Plan, frame_id: str, start_time_s: float, joint_name: str = "base_link",
                         goal: tuple[float, float] | None = None,
                         goal_yaw: float | None = None) -> MultiDOFJointTrajectory:
    """A MultiDOFJointTrajectory of one joint: per knot ``time_from_start = t_k``, the pose and the velocity.

    The transform is (x_k, y_k, 0) with the heading's yaw; the twist is the plan's velocity
    (``plan.velocities()``, in ``frame_id``) with ``angular.z`` the heading rate of the interval
    that starts at the knot (zero at the last knot). ``goal`` and ``goal_yaw`` make the last point
    the goal pose, as in :func:`path_from_plan`.
    """
    t, x, y, yaw = _poses(plan, goal, goal_yaw)
    vel = np.asarray(plan.velocities(), dtype=float).reshape(t.size, 2)
    rate = np.zeros(t.size)
    if t.size > 1:
        dt = np.diff(t)
        dyaw = np.diff(np.unwrap(yaw))
        rate[:-1] = np.divide(dyaw, dt, out=np.zeros_like(dyaw), where=dt > 0)
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame_id
    msg.header.stamp = seconds_to_stamp(start_time_s)
    msg.joint_names = [joint_name]
    points = []
    for k, (tk, xk, yk, hk) in enumerate(zip(t.tolist(), x.tolist(), y.tolist(), yaw.tolist())):
        tf = Transform()
        tf.translation.x, tf.translation.y, tf.translation.z = xk, yk, 0.0
        tf.rotation = quaternion_from_yaw(hk)
        tw = Twist()
        tw.linear.x, tw.linear.y = float(vel[k, 0]), float(vel[k, 1])
        tw.angular.z = float(rate[k])
        points.append(MultiDOFJointTrajectoryPoint(transforms=[tf], velocities=[tw],
                                                   time_from_start=seconds_to_duration(tk)))
    msg.points = points
    return msg


def arrays_from_trajectory(traj: MultiDOFJointTrajectory) -> dict[str, np.ndarray]:
    """Columns of a one-joint trajectory: ``t`` (time_from_start), ``x``, ``y``, ``yaw``, ``vx``, ``vy``,
    ``yaw_rate``; the inverse of :func:`trajectory_from_plan`."""
    pts = traj.points
    out = {
        "t": np.array([stamp_to_seconds(p.time_from_start) for p in pts], dtype=float),
        "x": np.array([p.transforms[0].translation.x for p in pts], dtype=float),
        "y": np.array([p.transforms[0].translation.y for p in pts], dtype=float),
        "yaw": np.array([yaw_from_quaternion(p.transforms[0].rotation, f"trajectory point {i}", "rotation")
                         for i, p in enumerate(pts)], dtype=float),
    }
    for key, get in (("vx", lambda w: w.linear.x), ("vy", lambda w: w.linear.y), ("yaw_rate", lambda w: w.angular.z)):
        out[key] = np.array([get(p.velocities[0]) if p.velocities else 0.0 for p in pts], dtype=float)
    return out


# ----------------------------------------------------------------------------- markers
def crossing_time(plan: Plan, obstacle: Obstacle) -> float:
    """The knot time at which the plan is closest to the obstacle's nominal (constant-velocity) position."""
    return plan.closest_approach_time([obstacle])


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    """ColorRGBA with the float32 values it has on the wire (so a message equals its deserialised copy)."""
    r, g, b, a = np.array([r, g, b, a], dtype=np.float32).tolist()
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _marker(namespace: str, marker_id: int, kind: int, frame_id: str, stamp_s: float) -> Marker:
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = seconds_to_stamp(stamp_s)
    m.ns = namespace
    m.id = marker_id
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.frame_locked = False  # lifetime stays Duration 0: until replaced
    return m


def sensitivity_colors(sensitivity: np.ndarray | None, size: int) -> list[ColorRGBA]:
    """Per-knot colours: sensitivity normalised to its maximum, green (0) to red (max)."""
    s = np.zeros(size) if sensitivity is None else np.asarray(sensitivity, dtype=float).reshape(-1)
    if s.size == 0:
        s = np.zeros(size)
    if s.size != size:
        raise ValueError(f"plan: sensitivity has {s.size} values for {size} knots")
    s = np.where(np.isfinite(s), np.abs(s), 0.0)
    top = float(s.max()) if size else 0.0
    level = s / top if top > 0.0 else np.zeros(size)
    return [_color(v, 1.0 - v, 0.0) for v in level.tolist()]


def markers_from_plan(plan: Plan, obstacles: Sequence[Obstacle], safe_distances: Sequence[float] | float,
                      frame_id: str, start_time_s: float, namespace: str = "rcs_planner") -> MarkerArray:
    """Markers of a plan and its obstacles, all in ``namespace`` with unique ids.

    In order: a DELETEALL; a LINE_STRIP of the plan (id 1) coloured per knot by sensitivity;
    then for obstacle ``i`` (ids ``2 + 4 i`` ...): at its predicted position at the crossing
    time ``t_c`` (:func:`crossing_time`) a CYLINDER of diameter ``2 * safe_distance``, LINE_STRIP
    ellipses of semi-axes ``k * sqrt(var_v) * t_c`` (k = 1, 2; centred on the marker pose,
    position uncertainty from velocity uncertainty grows as sigma_v * t) and a text with its id.
    ``safe_distances`` is one value per obstacle or a single value for all.
    """
    t, x, y = _knots(plan)
    if isinstance(safe_distances, numbers.Real):
        safe = [float(safe_distances)] * len(obstacles)
    else:
        safe = [float(r) for r in safe_distances]
    if len(safe) != len(obstacles):
        raise ValueError(f"safe_distances: {len(safe)} values for {len(obstacles)} obstacles")
    markers = []
    clear = Marker()
    clear.header.frame_id = frame_id
    clear.header.stamp = seconds_to_stamp(start_time_s)
    clear.ns = namespace
    clear.id = 0
    clear.action = Marker.DELETEALL
    clear.pose.orientation.w = 1.0
    markers.append(clear)

    line = _marker(namespace, _PATH_ID, Marker.LINE_STRIP, frame_id, start_time_s)
    line.scale.x = 0.08
    line.color = _color(0.0, 1.0, 0.0)
    line.points = [Point(x=xk, y=yk, z=0.0) for xk, yk in zip(x.tolist(), y.tolist())]
    line.colors = sensitivity_colors(plan.sensitivity, t.size)
    markers.append(line)

    angle = np.linspace(0.0, 2.0 * np.pi, _ELLIPSE_SEGMENTS + 1)
    unit = np.column_stack([np.cos(angle), np.sin(angle)])
    unit[-1] = unit[0]  # closed exactly
    for i, (ob, radius) in enumerate(zip(obstacles, safe)):
        if not math.isfinite(radius) or radius <= 0.0:
            raise ValueError(f"track {ob.id!r}: safe_distances[{i}] must be finite and > 0, got {radius}")
        tc = crossing_time(plan, ob)
        cx, cy = (float(v) for v in ob.position_at(tc))
        base = _FIRST_OBSTACLE_ID + _OBSTACLE_MARKERS * i

        disc = _marker(namespace, base, Marker.CYLINDER, frame_id, start_time_s)
        disc.pose.position = Point(x=cx, y=cy, z=0.0)
        disc.scale.x = disc.scale.y = 2.0 * radius
        disc.scale.z = 0.05
        disc.color = _color(1.0, 0.3, 0.0, 0.5)
        markers.append(disc)

        sx, sy = (math.sqrt(max(float(v), 0.0)) * tc for v in ob.velocity_variance)
        for k, alpha in ((1, 0.9), (2, 0.5)):
            ell = _marker(namespace, base + k, Marker.LINE_STRIP, frame_id, start_time_s)
            ell.pose.position = Point(x=cx, y=cy, z=0.0)
            ell.scale.x = 0.04
            ell.color = _color(0.2, 0.4, 1.0, alpha)
            ell.points = [Point(x=float(k * sx * u), y=float(k * sy * v), z=0.0) for u, v in unit.tolist()]
            markers.append(ell)

        text = _marker(namespace, base + 3, Marker.TEXT_VIEW_FACING, frame_id, start_time_s)
        text.pose.position = Point(x=cx, y=cy, z=max(radius, 0.5))
        text.scale.z = 0.5
        text.color = _color(1.0, 1.0, 1.0)
        text.text = ob.id or f"#{i}"
        markers.append(text)
    return MarkerArray(markers=markers)


# ----------------------------------------------------------------------------- diagnostics
def _level_bytes(level: bytes | int | str) -> bytes:
    if isinstance(level, (bytes, bytearray)):
        if len(level) != 1 or level[0] > 3:
            raise ValueError(f"level: expected one of b'\\x00'..b'\\x03', got {level!r}")
        return bytes(level)
    if isinstance(level, str):
        if level.upper() not in _LEVEL_NAMES:
            raise ValueError(f"level: expected one of {list(_LEVEL_NAMES)}, got {level!r}")
        return _LEVEL_NAMES[level.upper()]
    if isinstance(level, numbers.Integral) and not isinstance(level, bool) and 0 <= int(level) <= 3:
        return bytes([int(level)])
    raise ValueError(f"level: expected bytes, 0..3 or one of {list(_LEVEL_NAMES)}, got {level!r}")


def _num(value: float | None) -> str:
    return "nan" if value is None else f"{float(value):.6g}"


def diagnostics_status(name: str, level: bytes | int | str, message: str, values: Mapping[str, object],
                       stamp_s: float = 0.0, hardware_id: str = "") -> DiagnosticArray:
    """A DiagnosticArray of one DiagnosticStatus; ``level`` as bytes (DiagnosticStatus.OK ...), 0..3 or
    'OK'/'WARN'/'ERROR'/'STALE'; ``values`` become KeyValues (str of each value), in order."""
    status = DiagnosticStatus(level=_level_bytes(level), name=name, message=message, hardware_id=hardware_id,
                              values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = seconds_to_stamp(stamp_s)
    return msg


def diagnostics_from_plan(plan: Plan, node_name: str = "rcs_planner", level: bytes | int | str | None = None,
                          message: str | None = None, obstacles: int = 0, mode: str = "rcs", weight: float = 0.0,
                          stamp_s: float = 0.0, hardware_id: str = "") -> DiagnosticArray:
    """The planner's DiagnosticArray for one plan.

    Level from the status unless given (solved: OK; iteration/time limit: WARN; infeasible,
    failed: ERROR). KeyValues, in order: status, solve_time_ms, iterations, starts,
    travel_time_s, collision_probability ("nan" when not computed), collision_probability_method
    (``exact`` or ``monte_carlo``; empty when not computed), collision_probability_se (its standard
    error), obstacles, mode, weight.
    """
    status = str(getattr(plan.status, "value", plan.status))
    if level is None:
        if status not in STATUS_LEVELS:
            raise ValueError(f"plan: status {status!r} is not one of {list(STATUS_LEVELS)}")
        level = STATUS_LEVELS[status]
    if message is None:
        message = f"plan {status}"
    values = {
        "status": status,
        "solve_time_ms": f"{float(plan.solve_time) * 1e3:.3f}",
        "iterations": str(int(plan.iterations)),
        "starts": str(int(plan.starts)),
        "travel_time_s": _num(plan.travel_time),
        "collision_probability": _num(plan.collision_probability),
        "collision_probability_method": str(getattr(plan, "collision_probability_method", "") or ""),
        "collision_probability_se": _num(getattr(plan, "collision_probability_se", None)),
        "obstacles": str(int(obstacles)),
        "mode": str(mode),
        "weight": _num(weight),
    }
    return diagnostics_status(node_name, level, message, values, stamp_s, hardware_id)
