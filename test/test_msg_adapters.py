"""Round trips and rejections of msg_adapters; messages are built directly, no rclpy.init."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
from sensor_msgs.msg import PointCloud2, PointField
from visualization_msgs.msg import Marker

from msg_adapters import (
    arrays_from_trajectory,
    crossing_time,
    diagnostics_from_plan,
    diagnostics_status,
    markers_from_plan,
    obstacle_arrays_from_pointcloud,
    obstacle_from_odometry,
    obstacles_from_pointcloud,
    odometry_from_obstacle,
    path_from_plan,
    plan_arrays_from_path,
    pointcloud_from_obstacles,
    quaternion_from_yaw,
    robot_state_from_odometry,
    seconds_to_duration,
    seconds_to_stamp,
    stamp_to_seconds,
    trajectory_from_plan,
)
from rcs_planner.core.solver import Status
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.scene import Obstacle

PACKAGE_DIR = Path(__file__).resolve().parent.parent / "msg_adapters"
ALLOWED_IMPORTS = {"__future__", "math", "numbers", "array", "collections", "numpy", "rcs_planner", "nav_msgs",
                   "sensor_msgs", "geometry_msgs", "trajectory_msgs", "visualization_msgs", "diagnostic_msgs",
                   "std_msgs", "builtin_interfaces"}
DIAG_KEYS = ["status", "solve_time_ms", "iterations", "starts", "travel_time_s", "collision_probability",
             "collision_probability_method", "collision_probability_se", "obstacles", "mode", "weight"]


def wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def make_plan(k: int = 11, heading: bool = False, status: Status = Status.SOLVED, **changes) -> Plan:
    t = np.linspace(0.0, 10.0, k)
    x = 1.0 * t
    y = 0.5 * np.sin(t / 3.0)
    fields = dict(
        status=status, t=t, x=x, y=y,
        heading=np.arctan2(np.gradient(y), np.gradient(x)) if heading else None,
        speed=None, travel_time=10.0, min_clearance=0.4, solve_time=0.0123, iterations=42, starts=3,
        risk_cost=0.1, nominal_cost=10.0, sensitivity=np.linspace(0.0, 2.0, k) ** 2,
        collision_probability=0.0125,
    )
    fields.update(changes)
    return Plan(**fields)


# ----------------------------------------------------------------------------- package hygiene
def test_adapters_import_only_message_packages():
    for path in PACKAGE_DIR.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                tops = [alias.name.split(".")[0] for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                tops = [node.module.split(".")[0]]
            else:
                continue
            for top in tops:
                assert top in ALLOWED_IMPORTS, f"{path.name} imports {top}"


# ----------------------------------------------------------------------------- stamps
def test_stamp_round_trip_and_carry():
    for t in (0.0, 1.5, 1_700_000_000.123456, 3.000000000):
        s = seconds_to_stamp(t)
        assert isinstance(s, Time) and 0 <= s.nanosec < 1_000_000_000
        assert stamp_to_seconds(s) == pytest.approx(t, abs=1e-6)
    s = seconds_to_stamp(1.9999999999)
    assert (s.sec, s.nanosec) == (2, 0)
    d = seconds_to_duration(-0.25)
    assert isinstance(d, Duration) and (d.sec, d.nanosec) == (-1, 750_000_000)
    assert stamp_to_seconds(d) == -0.25
    assert stamp_to_seconds(2.5) == 2.5


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_stamp_rejects(bad):
    with pytest.raises(ValueError, match="stamp"):
        seconds_to_stamp(bad)


# ----------------------------------------------------------------------------- odometry
def odom(track="o1", frame="odom", pos=(1.0, 2.0), yaw=0.0, v_body=(0.0, 0.0), cov=(0.0, 0.0, 0.0, 0.0),
         stamp=(12, 500_000_000)) -> Odometry:
    msg = Odometry()
    msg.header.frame_id = frame
    msg.header.stamp = Time(sec=stamp[0], nanosec=stamp[1])
    msg.child_frame_id = track
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pos[0]), float(pos[1])
    msg.pose.pose.orientation.z = math.sin(yaw / 2.0)
    msg.pose.pose.orientation.w = math.cos(yaw / 2.0)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(v_body[0]), float(v_body[1])
    c = np.zeros(36)
    c[0], c[1], c[6], c[7] = cov
    msg.twist.covariance = c
    return msg


def test_odometry_rep105_yaw_90_body_x_is_world_y():
    ob, stamp = obstacle_from_odometry(odom(yaw=math.pi / 2.0, v_body=(1.0, 0.0)), 0.2)
    assert ob.velocity == pytest.approx((0.0, 1.0), abs=1e-12)
    assert ob.position == (1.0, 2.0) and ob.id == "o1" and stamp == 12.5
    assert ob.radius is None and ob.track_half_width is None


def test_odometry_covariance_rotation_hand_computed():
    yaw = 0.7
    a, b, d = 0.5, 0.12, 0.08  # body Sigma = [[a, b], [b, d]]
    ob, _ = obstacle_from_odometry(odom(yaw=yaw, v_body=(2.0, -0.5), cov=(a, b, b, d)), 0.3)
    c, s = math.cos(yaw), math.sin(yaw)
    # R Sigma R^T with R = [[c, -s], [s, c]], written out by hand
    xx = c * c * a - 2.0 * c * s * b + s * s * d
    yy = s * s * a + 2.0 * c * s * b + c * c * d
    assert ob.velocity_variance == pytest.approx((xx, yy), rel=1e-12)
    assert ob.velocity == pytest.approx((c * 2.0 + s * 0.5, s * 2.0 - c * 0.5), rel=1e-12)


def test_odometry_round_trip_nonzero_yaw():
    ob = Obstacle(position=(3.0, -4.0), velocity=(0.8, -1.1), velocity_variance=(0.3, 0.05), id="ped_7")
    yaw = -2.3
    msg = odometry_from_obstacle(ob, 101.25, "odom", yaw=yaw)
    assert msg.child_frame_id == "ped_7" and msg.header.frame_id == "odom"
    # the message is in the body frame: Sigma_body = R^T diag(var) R
    c, s = math.cos(yaw), math.sin(yaw)
    cov = msg.twist.covariance
    assert cov[0] == pytest.approx(c * c * 0.3 + s * s * 0.05)
    assert cov[7] == pytest.approx(s * s * 0.3 + c * c * 0.05)
    assert cov[1] == pytest.approx(cov[6]) and cov[1] == pytest.approx(-c * s * 0.3 + s * c * 0.05)
    assert msg.twist.twist.linear.x == pytest.approx(c * 0.8 + s * -1.1)
    back, stamp = obstacle_from_odometry(msg, 9.0, expected_frame="odom")
    assert stamp == pytest.approx(101.25)
    assert back.id == ob.id and back.position == ob.position
    assert back.velocity == pytest.approx(ob.velocity, abs=1e-12)
    assert back.velocity_variance == pytest.approx(ob.velocity_variance, abs=1e-12)


def test_odometry_zero_covariance_uses_default():
    ob, _ = obstacle_from_odometry(odom(yaw=0.4, v_body=(1.0, 0.0)), 0.25)
    assert ob.velocity_variance == (0.25, 0.25)
    # a non-zero block is kept, even with a zero component
    ob, _ = obstacle_from_odometry(odom(cov=(0.1, 0.0, 0.0, 0.0)), 0.25)
    assert ob.velocity_variance == (0.1, 0.0)


def _with(msg: Odometry, setter) -> Odometry:
    setter(msg)
    return msg


def _cov(i, value):
    def setter(m):
        c = m.twist.covariance.copy()
        c[i] = value
        m.twist.covariance = c
    return setter


REJECTIONS = [
    ("pose.pose.position.x", lambda m: setattr(m.pose.pose.position, "x", float("nan"))),
    ("pose.pose.position.y", lambda m: setattr(m.pose.pose.position, "y", float("inf"))),
    ("pose.pose.orientation.z", lambda m: setattr(m.pose.pose.orientation, "z", float("nan"))),
    ("twist.twist.linear.x", lambda m: setattr(m.twist.twist.linear, "x", float("inf"))),
    ("twist.twist.linear.y", lambda m: setattr(m.twist.twist.linear, "y", float("-inf"))),
    ("twist.covariance[7]", _cov(7, -0.1)),
    ("twist.covariance[0]", _cov(0, -1e-3)),
    ("twist.covariance[1]", _cov(1, float("nan"))),
    ("zero-norm", lambda m: (setattr(m.pose.pose.orientation, "z", 0.0), setattr(m.pose.pose.orientation, "w", 0.0))),
    ("twist.covariance", lambda m: (_cov(0, 0.1)(m), _cov(1, 1.0)(m), _cov(6, 1.0)(m), _cov(7, 0.1)(m))),
]


@pytest.mark.parametrize("field,setter", REJECTIONS, ids=[r[0] for r in REJECTIONS])
def test_odometry_rejections_name_field_and_track(field, setter):
    msg = _with(odom(track="o1", yaw=0.3, v_body=(1.0, 0.5), cov=(0.1, 0.0, 0.0, 0.1)), setter)
    with pytest.raises(ValueError) as err:
        obstacle_from_odometry(msg, 0.1)
    assert field in str(err.value) and "'o1'" in str(err.value)


def test_odometry_foreign_frame_mentions_tf2():
    with pytest.raises(ValueError) as err:
        obstacle_from_odometry(odom(track="o1", frame="map"), 0.1, expected_frame="odom")
    text = str(err.value)
    assert "'o1'" in text and "header.frame_id" in text and "'map'" in text and "'odom'" in text and "tf2" in text
    obstacle_from_odometry(odom(frame="map"), 0.1)  # no expected frame: accepted


def test_odometry_empty_id_rejected():
    with pytest.raises(ValueError, match="child_frame_id"):
        obstacle_from_odometry(odom(track=""), 0.1)
    with pytest.raises(ValueError, match="id"):
        odometry_from_obstacle(Obstacle(position=(0.0, 0.0), velocity=(0.0, 0.0)), 0.0, "odom")


def test_odometry_bad_default_variance():
    with pytest.raises(ValueError, match="default_velocity_variance"):
        obstacle_from_odometry(odom(), -1.0)


def test_robot_state():
    msg = odom(track="base_link", pos=(4.0, -1.0), yaw=2.5, v_body=(0.6, 0.8))
    xy, yaw, speed, stamp = robot_state_from_odometry(msg, expected_frame="odom")
    assert isinstance(xy, np.ndarray) and xy.shape == (2,)
    assert xy.tolist() == [4.0, -1.0] and yaw == pytest.approx(2.5) and speed == pytest.approx(1.0)
    assert stamp == 12.5
    # a non-normalised quaternion gives the same yaw
    msg.pose.pose.orientation.z *= 3.0
    msg.pose.pose.orientation.w *= 3.0
    assert robot_state_from_odometry(msg)[1] == pytest.approx(2.5)
    msg.twist.twist.linear.x = float("nan")
    with pytest.raises(ValueError, match=r"robot 'base_link'.*twist\.twist\.linear\.x"):
        robot_state_from_odometry(msg)
    with pytest.raises(ValueError, match="tf2"):
        robot_state_from_odometry(odom(frame="map"), expected_frame="odom")


# ----------------------------------------------------------------------------- point cloud
def random_obstacles(n: int, seed: int = 0) -> list[Obstacle]:
    rng = np.random.default_rng(seed)
    return [Obstacle(position=(float(rng.normal(0, 20)), float(rng.normal(0, 20))),
                     velocity=(float(rng.normal()), float(rng.normal())),
                     velocity_variance=(float(rng.uniform(0.01, 1.0)), float(rng.uniform(0.01, 1.0))),
                     id=str(i + 100), radius=float(rng.uniform(0.5, 2.0)) if i % 3 else None)
            for i in range(n)]


def f32(v: float) -> float:
    return float(np.float32(v))


def test_pointcloud_round_trip_1000():
    obs = random_obstacles(1000)
    msg = pointcloud_from_obstacles(obs, 55.5, "odom")
    assert msg.width == 1000 and msg.height == 1 and len(msg.data) == msg.row_step == 1000 * msg.point_step
    back, stamp = obstacles_from_pointcloud(msg, 0.2, expected_frame="odom")
    assert stamp == 55.5 and len(back) == 1000
    for a, b in zip(obs, back):
        assert b.id == a.id
        assert b.position == (f32(a.position[0]), f32(a.position[1]))
        assert b.velocity == (f32(a.velocity[0]), f32(a.velocity[1]))
        assert b.velocity_variance == (f32(a.velocity_variance[0]), f32(a.velocity_variance[1]))
        assert b.radius == (None if a.radius is None else f32(a.radius))
        assert all(isinstance(v, float) for v in b.position + b.velocity + b.velocity_variance)
        assert type(b.id) is str


def test_pointcloud_arrays():
    msg = pointcloud_from_obstacles(random_obstacles(5), 0.0, "odom")
    cols = obstacle_arrays_from_pointcloud(msg, 0.2)
    assert set(cols) == {"x", "y", "vx", "vy", "var_vx", "var_vy", "radius", "id"}
    for key in ("x", "y", "vx", "vy", "var_vx", "var_vy", "radius"):
        assert cols[key].dtype == np.float64 and cols[key].shape == (5,)
    assert cols["id"].tolist() == ["100", "101", "102", "103", "104"]
    assert np.isnan(cols["radius"][0]) and cols["radius"][1] > 0


def test_pointcloud_optional_fields_absent_defaults():
    obs = random_obstacles(4)
    msg = pointcloud_from_obstacles(obs, 1.0, "odom", with_variance=False, with_radius=False, with_id=False)
    assert [f.name for f in msg.fields] == ["x", "y", "vx", "vy"]
    back, _ = obstacles_from_pointcloud(msg, 0.3)
    assert [b.id for b in back] == ["cloud_0", "cloud_1", "cloud_2", "cloud_3"]
    assert all(b.velocity_variance == (0.3, 0.3) and b.radius is None for b in back)


def test_pointcloud_zero_variance_and_ids():
    obs = [Obstacle(position=(0.0, 0.0), velocity=(1.0, 0.0), velocity_variance=(0.0, 0.0), id="7"),
           Obstacle(position=(1.0, 0.0), velocity=(1.0, 0.0), velocity_variance=(0.5, 0.0), id="car"),
           Obstacle(position=(2.0, 0.0), velocity=(1.0, 0.0), velocity_variance=(0.0, 0.25), id="-3")]
    back, _ = obstacles_from_pointcloud(pointcloud_from_obstacles(obs, 0.0, "odom"), 0.1)
    assert back[0].velocity_variance == (0.1, 0.1)  # both zero: unknown, default
    assert back[1].velocity_variance == (0.5, 0.0)  # one component certain: kept
    assert back[2].velocity_variance == (0.0, 0.25)
    assert [b.id for b in back] == ["7", "1", "-3"]  # non-numeric id written as its index


def test_pointcloud_float_id_text():
    msg = pointcloud_from_obstacles(random_obstacles(2), 0.0, "odom")
    table = np.frombuffer(msg.data, dtype="<f4").reshape(2, -1).copy()
    table[:, -1] = [3.0, 2.5]
    msg.data = table.tobytes()
    assert [b.id for b in obstacles_from_pointcloud(msg, 0.1)[0]] == ["3", "2.5"]


def test_pointcloud_missing_required_field():
    msg = pointcloud_from_obstacles(random_obstacles(3), 0.0, "odom")
    msg.fields = [f for f in msg.fields if f.name != "vx"]
    with pytest.raises(ValueError, match="'vx'"):
        obstacles_from_pointcloud(msg, 0.1)


def test_pointcloud_one_variance_field_only():
    msg = pointcloud_from_obstacles(random_obstacles(3), 0.0, "odom")
    msg.fields = [f for f in msg.fields if f.name != "var_vy"]
    with pytest.raises(ValueError, match="'var_vy'"):
        obstacles_from_pointcloud(msg, 0.1)


@pytest.mark.parametrize("column,name,value", [(1, "y", np.nan), (2, "vx", np.inf), (5, "var_vy", -0.5),
                                               (6, "radius", -1.0), (7, "id", np.nan)])
def test_pointcloud_bad_row_names_field_index_and_track(column, name, value):
    msg = pointcloud_from_obstacles(random_obstacles(10), 0.0, "odom")
    table = np.frombuffer(msg.data, dtype="<f4").reshape(10, -1).copy()
    table[6, column] = value
    msg.data = table.tobytes()
    with pytest.raises(ValueError) as err:
        obstacles_from_pointcloud(msg, 0.1)
    text = str(err.value)
    track = "'cloud_6'" if name == "id" else "'106'"
    assert f"'{name}'" in text and "point 6" in text and track in text


def test_pointcloud_foreign_frame():
    msg = pointcloud_from_obstacles(random_obstacles(2), 0.0, "map")
    with pytest.raises(ValueError, match=r"header\.frame_id.*'map'.*'odom'.*tf2"):
        obstacles_from_pointcloud(msg, 0.1, expected_frame="odom")


def test_pointcloud_big_endian_decodes_the_same():
    msg = pointcloud_from_obstacles(random_obstacles(50), 3.0, "odom")
    little, _ = obstacles_from_pointcloud(msg, 0.1)
    msg.data = np.frombuffer(msg.data, dtype="<f4").astype(">f4").tobytes()
    msg.is_bigendian = True
    big, _ = obstacles_from_pointcloud(msg, 0.1)
    assert big == little


def test_pointcloud_mixed_types_padding_and_rows():
    """FLOAT64 / FLOAT32 / UINT16 / INT8 fields at odd offsets, point padding, row padding, height 2."""
    dtype = np.dtype({"names": ["id", "x", "y", "vx", "vy", "var_vx", "var_vy"],
                      "formats": ["<u2", "<f8", "<f8", "<f4", "<f4", "i1", "<f4"],
                      "offsets": [0, 2, 10, 18, 22, 26, 27], "itemsize": 36})
    height, width, row_pad = 2, 3, 8
    rows = np.zeros((height, width), dtype=dtype)
    rows["id"] = [[10, 11, 12], [13, 14, 15]]
    rows["x"] = [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]
    rows["y"] = -rows["x"]
    rows["vx"], rows["vy"] = 1.5, -0.25
    rows["var_vx"] = [[0, 1, 2], [3, 4, 0]]
    rows["var_vy"] = [[0.0, 0.5, 0.5], [0.5, 0.5, 0.0]]
    data = b"".join(rows[r].tobytes() + b"\xff" * row_pad for r in range(height))
    msg = PointCloud2(height=height, width=width, point_step=36, row_step=width * 36 + row_pad,
                      is_bigendian=False, data=data,
                      fields=[PointField(name=n, offset=dtype.fields[n][1],
                                         datatype={"<u2": PointField.UINT16, "<f8": PointField.FLOAT64,
                                                   "<f4": PointField.FLOAT32, "|i1": PointField.INT8}[
                                                       dtype.fields[n][0].str], count=1)
                              for n in dtype.names])
    back, _ = obstacles_from_pointcloud(msg, 0.7)
    assert [b.id for b in back] == ["10", "11", "12", "13", "14", "15"]
    assert [b.position[0] for b in back] == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert [b.position[1] for b in back] == [-0.1, -0.2, -0.3, -0.4, -0.5, -0.6]
    assert all(b.velocity == (1.5, -0.25) for b in back)
    assert [b.velocity_variance for b in back] == [(0.7, 0.7), (1.0, 0.5), (2.0, 0.5), (3.0, 0.5), (4.0, 0.5),
                                                   (0.7, 0.7)]


def test_pointcloud_empty_and_short_data():
    msg = pointcloud_from_obstacles([], 0.0, "odom")
    assert obstacles_from_pointcloud(msg, 0.1) == ([], 0.0)
    msg = pointcloud_from_obstacles(random_obstacles(3), 0.0, "odom")
    msg.data = bytes(msg.data)[:-4]
    with pytest.raises(ValueError, match="data"):
        obstacles_from_pointcloud(msg, 0.1)


# ----------------------------------------------------------------------------- path / trajectory
@pytest.mark.parametrize("heading", [False, True])
def test_path_from_plan(heading):
    plan = make_plan(heading=heading)
    start = 1_700_000_000.25
    path = path_from_plan(plan, "odom", start)
    assert path.header.frame_id == "odom" and stamp_to_seconds(path.header.stamp) == pytest.approx(start)
    assert len(path.poses) == plan.t.size
    stamps = np.array([p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec for p in path.poses])
    assert np.all(np.diff(stamps) > 0)
    abs_t = np.array([stamp_to_seconds(p.header.stamp) for p in path.poses])
    assert abs_t == pytest.approx(start + plan.t, abs=1e-6)
    first = path.poses[0].pose.position
    assert (first.x, first.y, first.z) == (plan.x[0], plan.y[0], 0.0)
    assert all(p.header.frame_id == "odom" for p in path.poses)
    t_rel, x, y, yaw = plan_arrays_from_path(path)
    assert t_rel == pytest.approx(plan.t, abs=1e-6)
    assert x.tolist() == plan.x.tolist() and y.tolist() == plan.y.tolist()
    assert wrap(yaw - plan.headings()) == pytest.approx(np.zeros(plan.t.size), abs=1e-12)


def test_path_rejects_nan_knot():
    plan = make_plan()
    plan.x[3] = np.nan
    with pytest.raises(ValueError, match=r"x\[3\]"):
        path_from_plan(plan, "odom", 0.0)
    plan = make_plan(heading=True)
    plan.heading[2] = np.inf
    with pytest.raises(ValueError, match=r"heading\[2\]"):
        trajectory_from_plan(plan, "odom", 0.0)


def test_trajectory_round_trip():
    plan = make_plan(heading=True)
    traj = trajectory_from_plan(plan, "odom", 20.0)
    assert traj.joint_names == ["base_link"] and traj.header.frame_id == "odom"
    assert stamp_to_seconds(traj.header.stamp) == 20.0
    assert all(isinstance(p.time_from_start, Duration) for p in traj.points)
    cols = arrays_from_trajectory(traj)
    assert cols["t"] == pytest.approx(plan.t, abs=1e-9)
    assert cols["x"].tolist() == plan.x.tolist() and cols["y"].tolist() == plan.y.tolist()
    assert wrap(cols["yaw"] - plan.headings()) == pytest.approx(np.zeros(plan.t.size), abs=1e-12)
    v = plan.velocities()
    assert cols["vx"] == pytest.approx(v[:, 0]) and cols["vy"] == pytest.approx(v[:, 1])
    assert cols["yaw_rate"][-1] == 0.0
    assert trajectory_from_plan(plan, "odom", 0.0, joint_name="robot").joint_names == ["robot"]


# ----------------------------------------------------------------------------- markers
def crossing_scene():
    plan = make_plan(k=21)
    plan.y[:] = 0.0  # straight line x = t on y = 0, knots every 0.5 s
    obs = [Obstacle(position=(5.0, -5.0), velocity=(0.0, 1.0), velocity_variance=(0.04, 0.09), id="a"),
           Obstacle(position=(8.0, 3.0), velocity=(0.0, -1.0), velocity_variance=(0.0, 0.25), id="b"),
           Obstacle(position=(2.0, 6.0), velocity=(0.0, -1.0), velocity_variance=(0.16, 0.16), id="c")]
    return plan, obs


def test_crossing_time_on_knots():
    plan, obs = crossing_scene()
    # distance^2 to the line y = 0, x = t: a: 2 (t - 5)^2; b: (t - 8)^2 + (3 - t)^2; c: (t - 2)^2 + (6 - t)^2
    assert [crossing_time(plan, ob) for ob in obs] == [5.0, 5.5, 4.0]


def test_markers_from_plan():
    plan, obs = crossing_scene()
    safe = [1.0, 0.5, 2.0]
    arr = markers_from_plan(plan, obs, safe, "odom", 7.0)
    markers = arr.markers
    assert len(markers) == 2 + 4 * len(obs)
    assert markers[0].action == Marker.DELETEALL
    keys = [(m.ns, m.id) for m in markers]
    assert len(set(keys)) == len(keys) and all(m.ns == "rcs_planner" for m in markers)
    for m in markers:
        assert m.header.frame_id == "odom" and not m.frame_locked
        assert (m.lifetime.sec, m.lifetime.nanosec) == (0, 0)

    line = markers[1]
    assert line.type == Marker.LINE_STRIP and len(line.points) == plan.t.size == len(line.colors)
    assert (line.colors[0].r, line.colors[0].g) == (0.0, 1.0)  # sensitivity 0: green
    assert (line.colors[-1].r, line.colors[-1].g) == (1.0, 0.0)  # maximum: red
    assert [p.x for p in line.points] == plan.x.tolist()

    for i, ob in enumerate(obs):
        disc, one, two, text = markers[2 + 4 * i: 6 + 4 * i]
        tc = crossing_time(plan, ob)
        centre = ob.position_at(tc)
        assert disc.type in (Marker.CYLINDER, Marker.SPHERE)
        assert (disc.pose.position.x, disc.pose.position.y) == pytest.approx(tuple(centre))
        assert disc.scale.x == disc.scale.y == 2.0 * safe[i]
        for k, ell in ((1, one), (2, two)):
            assert ell.type == Marker.LINE_STRIP
            assert (ell.pose.position.x, ell.pose.position.y) == pytest.approx(tuple(centre))
            px = np.array([p.x for p in ell.points])
            py = np.array([p.y for p in ell.points])
            assert np.abs(px).max() == pytest.approx(k * math.sqrt(ob.velocity_variance[0]) * tc)
            assert np.abs(py).max() == pytest.approx(k * math.sqrt(ob.velocity_variance[1]) * tc)
            assert (px[0], py[0]) == (px[-1], py[-1])  # closed
        assert text.type == Marker.TEXT_VIEW_FACING and ob.id in text.text
    # obstacle 'a' meets the path at t = 5, where it is at (5, 0)
    assert (markers[2].pose.position.x, markers[2].pose.position.y) == pytest.approx((5.0, 0.0))


def test_markers_scalar_safe_distance_and_flat_sensitivity():
    plan, obs = crossing_scene()
    plan.sensitivity = np.zeros(plan.t.size)
    arr = markers_from_plan(plan, obs, 1.5, "odom", 0.0, namespace="viz")
    assert all(m.ns == "viz" for m in arr.markers)
    assert all(c.g == 1.0 and c.r == 0.0 for c in arr.markers[1].colors)
    assert arr.markers[2].scale.x == 3.0
    with pytest.raises(ValueError, match="safe_distances"):
        markers_from_plan(plan, obs, [1.0], "odom", 0.0)


# ----------------------------------------------------------------------------- diagnostics
@pytest.mark.parametrize("status,level", [(Status.SOLVED, b"\x00"), (Status.ITERATION_LIMIT, b"\x01"),
                                          (Status.TIME_LIMIT, b"\x01"), (Status.INFEASIBLE, b"\x02"),
                                          (Status.FAILED, b"\x02")])
def test_diagnostics_levels(status, level):
    diag = diagnostics_from_plan(make_plan(status=status))
    (st,) = diag.status
    assert st.level == level and isinstance(st.level, bytes)
    assert st.name == "rcs_planner" and status.value in st.message


def test_diagnostics_keys_and_values():
    diag = diagnostics_from_plan(make_plan(), node_name="planner", obstacles=3, mode="chance", weight=0.33,
                                 stamp_s=42.5, hardware_id="sim")
    (st,) = diag.status
    assert [kv.key for kv in st.values] == DIAG_KEYS
    values = {kv.key: kv.value for kv in st.values}
    assert all(isinstance(v, str) for v in values.values())
    assert values == {"status": "solved", "solve_time_ms": "12.300", "iterations": "42", "starts": "3",
                      "travel_time_s": "10", "collision_probability": "0.0125",
                      "collision_probability_method": "", "collision_probability_se": "nan", "obstacles": "3",
                      "mode": "chance", "weight": "0.33"}
    assert st.name == "planner" and st.hardware_id == "sim" and stamp_to_seconds(diag.header.stamp) == 42.5
    diag = diagnostics_from_plan(make_plan(collision_probability=None), level=DiagnosticStatus.WARN,
                                 message="slow")
    (st,) = diag.status
    assert st.level == DiagnosticStatus.WARN and st.message == "slow"
    assert {kv.key: kv.value for kv in st.values}["collision_probability"] == "nan"


def test_diagnostics_status_helper():
    diag = diagnostics_status("rcs_planner", "ERROR", "no odometry", {"topic": "/odom", "age_s": 2.5})
    (st,) = diag.status
    assert st.level == DiagnosticStatus.ERROR and st.message == "no odometry"
    assert [(kv.key, kv.value) for kv in st.values] == [("topic", "/odom"), ("age_s", "2.5")]
    assert diagnostics_status("n", 1, "m", {}).status[0].level == DiagnosticStatus.WARN
    with pytest.raises(ValueError, match="level"):
        diagnostics_status("n", "LOUD", "m", {})


# ----------------------------------------------------------------------------- wire format
def test_messages_serialize():
    """Every produced message converts to its C type and back unchanged (wrong Python types would not)."""
    serialization = pytest.importorskip("rclpy.serialization")
    plan, obs = crossing_scene()
    msgs = [odometry_from_obstacle(obs[0], 3.5, "odom", yaw=0.4),
            pointcloud_from_obstacles(random_obstacles(20), 3.5, "odom"),
            path_from_plan(plan, "odom", 3.5), trajectory_from_plan(plan, "odom", 3.5),
            markers_from_plan(plan, obs, [1.0, 1.0, 1.0], "odom", 3.5),
            diagnostics_from_plan(plan), quaternion_from_yaw(0.3)]
    for msg in msgs:
        back = serialization.deserialize_message(serialization.serialize_message(msg), type(msg))
        assert back == msg, type(msg).__name__
