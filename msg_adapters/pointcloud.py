"""sensor_msgs/PointCloud2 <-> obstacles: one point per tracked obstacle.

Fields (looked up by name, any order, offsets and padding as the message says):

* required: ``x``, ``y`` (position), ``vx``, ``vy`` (velocity, in the cloud's frame);
* optional: ``var_vx`` and ``var_vy`` (velocity variances, both or neither), ``radius``
  (the obstacle's safe distance; 0 means "not set": the scene's safe distance applies) and
  ``id`` (a number, turned into text: 3.0 -> "3"; missing -> ``"cloud_<index>"``).

Every field may be any PointField datatype (INT8 ... FLOAT64), little or big endian. The
points are decoded in one go with a numpy structured dtype over ``msg.data`` (strides
``row_step`` and ``point_step``), not point by point.

Validation is all or nothing: a NaN/inf value, a negative variance or radius in any point
rejects the whole snapshot with a ValueError naming the field, the point index and the
track. A point whose two variances are both zero (or a cloud without variance fields) gets
``default_velocity_variance`` for both components.
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from rcs_planner.planning.obstacles import ObstacleArrays
from rcs_planner.planning.scene import Obstacle

from .stamps import seconds_to_stamp, stamp_to_seconds

REQUIRED_FIELDS = ("x", "y", "vx", "vy")
OPTIONAL_FIELDS = ("var_vx", "var_vy", "radius", "id")

_NUMPY_TYPES = {
    PointField.INT8: "i1",
    PointField.UINT8: "u1",
    PointField.INT16: "i2",
    PointField.UINT16: "u2",
    PointField.INT32: "i4",
    PointField.UINT32: "u4",
    PointField.FLOAT32: "f4",
    PointField.FLOAT64: "f8",
}


def _id_text(value: float) -> str:
    """Text of a numeric id: integral values without a fraction (3.0 -> "3")."""
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _ids_text(values: np.ndarray) -> list[str]:
    if values.size and np.all(values == np.floor(values)) and np.all(np.abs(values) < 2.0**53):
        return list(map(str, values.astype(np.int64).tolist()))
    return [_id_text(v) for v in values.tolist()]


def _cloud_who(ids: list[str] | None, index: int) -> str:
    track = ids[index] if ids is not None else f"cloud_{index}"
    return f"track {track!r}"


def _decode_columns(msg: PointCloud2, names: Sequence[str]) -> tuple[dict[str, np.ndarray], int]:
    """The named fields that the cloud has, as float64 arrays (row-major point order), and the point count."""
    by_name: dict[str, PointField] = {}
    for f in msg.fields:
        if f.name in names:
            if f.name in by_name:
                raise ValueError(f"pointcloud: fields: field {f.name!r} appears more than once")
            by_name[f.name] = f
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    n = height * width
    if n == 0:
        return {name: np.zeros(0) for name in by_name}, 0
    if point_step <= 0:
        raise ValueError(f"pointcloud: point_step must be > 0 for {n} points, got {point_step}")
    if height > 1 and row_step < width * point_step:
        raise ValueError(f"pointcloud: row_step {row_step} is less than width * point_step = {width * point_step}")
    if height == 1:
        row_step = max(row_step, width * point_step)
    endian = ">" if msg.is_bigendian else "<"
    formats, offsets = [], []
    for name, f in by_name.items():
        code = _NUMPY_TYPES.get(int(f.datatype))
        if code is None:
            raise ValueError(f"pointcloud: field {name!r} has unknown datatype {f.datatype}")
        if int(f.count) > 1:
            raise ValueError(f"pointcloud: field {name!r} has count {f.count}; one value per point is expected")
        if f.offset + np.dtype(code).itemsize > point_step:
            raise ValueError(f"pointcloud: field {name!r} at offset {f.offset} does not fit point_step {point_step}")
        formats.append(endian + code)
        offsets.append(int(f.offset))
    data = msg.data
    buf = np.frombuffer(data, dtype=np.uint8) if isinstance(data, (bytes, bytearray, memoryview, array.array)) \
        else np.asarray(data, dtype=np.uint8)
    needed = (height - 1) * row_step + width * point_step
    if buf.size < needed:
        raise ValueError(f"pointcloud: data has {buf.size} bytes, {height} x {width} points need {needed}")
    dtype = np.dtype({"names": list(by_name), "formats": formats, "offsets": offsets, "itemsize": point_step})
    points = np.ndarray(shape=(height, width), dtype=dtype, buffer=buf, strides=(row_step, point_step))
    return {name: np.asarray(points[name], dtype=np.float64).reshape(-1) for name in by_name}, n


def _first_bad(mask: np.ndarray) -> int | None:
    return int(np.argmax(mask)) if mask.any() else None


def obstacle_arrays_from_pointcloud(msg: PointCloud2, default_velocity_variance: float,
                                    expected_frame: str | None = None) -> dict[str, np.ndarray]:
    """The obstacles of a cloud as numpy columns, validated, defaults applied.

    Keys: ``x``, ``y``, ``vx``, ``vy``, ``var_vx``, ``var_vy`` (float64, shape (N,)), ``radius``
    (float64, NaN where not set) and ``id`` (str array). Raises ValueError as described in the
    module docstring, and when ``header.frame_id`` differs from ``expected_frame`` (when given).
    """
    default = float(default_velocity_variance)
    if not math.isfinite(default) or default < 0.0:
        raise ValueError(f"default_velocity_variance must be finite and >= 0, got {default}")
    if expected_frame is not None and msg.header.frame_id != expected_frame:
        raise ValueError(
            f"pointcloud: header.frame_id: frame {msg.header.frame_id!r} differs from planning frame "
            f"{expected_frame!r}; transforming between frames needs tf2, which this install does not have"
        )
    cols, n = _decode_columns(msg, REQUIRED_FIELDS + OPTIONAL_FIELDS)
    for name in REQUIRED_FIELDS:
        if name not in cols:
            present = [f.name for f in msg.fields]
            raise ValueError(f"pointcloud: required field {name!r} is missing (fields: {present})")
    if ("var_vx" in cols) != ("var_vy" in cols):
        have, missing = ("var_vx", "var_vy") if "var_vx" in cols else ("var_vy", "var_vx")
        raise ValueError(f"pointcloud: field {missing!r} is missing while {have!r} is present; give both or neither")

    ids: list[str] | None = None
    if "id" in cols:
        bad = _first_bad(~np.isfinite(cols["id"]))
        if bad is not None:
            raise ValueError(f"{_cloud_who(None, bad)}: field 'id' of point {bad} is {cols['id'][bad]}")
        ids = _ids_text(cols["id"])
    for name in ("x", "y", "vx", "vy", "var_vx", "var_vy", "radius"):
        if name not in cols:
            continue
        col = cols[name]
        bad = _first_bad(~np.isfinite(col))
        if bad is not None:
            raise ValueError(f"{_cloud_who(ids, bad)}: field {name!r} of point {bad} is {col[bad]}")
        if name in ("var_vx", "var_vy", "radius"):
            bad = _first_bad(col < 0.0)
            if bad is not None:
                what = "a negative variance" if name != "radius" else "a negative radius"
                raise ValueError(f"{_cloud_who(ids, bad)}: field {name!r} of point {bad} is {what} ({col[bad]})")

    if "var_vx" in cols:
        var_vx, var_vy = cols["var_vx"], cols["var_vy"]
        unknown = (var_vx == 0.0) & (var_vy == 0.0)
        var_vx = np.where(unknown, default, var_vx)
        var_vy = np.where(unknown, default, var_vy)
    else:
        var_vx = np.full(n, default)
        var_vy = np.full(n, default)
    radius = cols["radius"].copy() if "radius" in cols else np.full(n, np.nan)
    radius[radius == 0.0] = np.nan
    id_array = np.array(ids if ids is not None else [f"cloud_{i}" for i in range(n)], dtype=str)
    return {"x": cols["x"], "y": cols["y"], "vx": cols["vx"], "vy": cols["vy"],
            "var_vx": var_vx, "var_vy": var_vy, "radius": radius, "id": id_array.reshape(n)}


def obstacle_columns_from_pointcloud(msg: PointCloud2, default_velocity_variance: float,
                                     expected_frame: str | None = None) -> tuple[ObstacleArrays, float]:
    """The obstacles of a cloud as :class:`~rcs_planner.ros.tracks.ObstacleArrays` (no per-point objects)
    and its stamp in seconds; see :func:`obstacle_arrays_from_pointcloud`."""
    c = obstacle_arrays_from_pointcloud(msg, default_velocity_variance, expected_frame)
    arrays = ObstacleArrays(ids=c["id"], position=np.column_stack([c["x"], c["y"]]),
                            velocity=np.column_stack([c["vx"], c["vy"]]),
                            variance=np.column_stack([c["var_vx"], c["var_vy"]]), radius=c["radius"])
    return arrays, stamp_to_seconds(msg.header.stamp)


def obstacles_from_pointcloud(msg: PointCloud2, default_velocity_variance: float,
                              expected_frame: str | None = None) -> tuple[list[Obstacle], float]:
    """The obstacles of a cloud (see :func:`obstacle_arrays_from_pointcloud`) and its stamp in seconds."""
    c = obstacle_arrays_from_pointcloud(msg, default_velocity_variance, expected_frame)
    obstacles = [
        Obstacle(position=(x, y), velocity=(vx, vy), velocity_variance=(a, b), id=i,
                 radius=None if r != r else r)  # r != r: NaN, radius not set
        for x, y, vx, vy, a, b, r, i in zip(
            c["x"].tolist(), c["y"].tolist(), c["vx"].tolist(), c["vy"].tolist(),
            c["var_vx"].tolist(), c["var_vy"].tolist(), c["radius"].tolist(), c["id"].tolist())
    ]
    return obstacles, stamp_to_seconds(msg.header.stamp)


def _encodable_id(text: str, index: int) -> float:
    """The number that decodes back to ``text`` exactly, else ``index``."""
    try:
        value = float(text)
    except ValueError:
        return float(index)
    if not math.isfinite(value):
        return float(index)
    stored = float(np.float32(value))
    return stored if _id_text(stored) == text else float(index)


def pointcloud_from_obstacles(obstacles: Sequence[Obstacle], stamp_s: float, frame_id: str,
                              with_variance: bool = True, with_radius: bool = True,
                              with_id: bool = True) -> PointCloud2:
    """A little-endian FLOAT32 cloud of obstacles, the inverse of :func:`obstacles_from_pointcloud`.

    Fields x, y, vx, vy, then optionally var_vx, var_vy, radius (None -> 0, "not set") and id
    (an id that does not read back exactly as a number, e.g. "o1", is written as its index).
    """
    names = list(REQUIRED_FIELDS)
    if with_variance:
        names += ["var_vx", "var_vy"]
    if with_radius:
        names.append("radius")
    if with_id:
        names.append("id")
    rows = []
    for i, ob in enumerate(obstacles):
        row = [ob.position[0], ob.position[1], ob.velocity[0], ob.velocity[1]]
        if with_variance:
            row += [ob.velocity_variance[0], ob.velocity_variance[1]]
        if with_radius:
            row.append(0.0 if ob.radius is None else ob.radius)
        if with_id:
            row.append(_encodable_id(ob.id, i))
        rows.append(row)
    table = np.array(rows, dtype="<f4").reshape(len(rows), len(names))
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    msg.header.stamp = seconds_to_stamp(stamp_s)
    msg.height = 1
    msg.width = len(rows)
    msg.fields = [PointField(name=name, offset=4 * j, datatype=PointField.FLOAT32, count=1)
                  for j, name in enumerate(names)]
    msg.is_bigendian = False
    msg.point_step = 4 * len(names)
    msg.row_step = msg.point_step * msg.width
    msg.data = array.array("B", table.tobytes())
    msg.is_dense = True
    return msg

