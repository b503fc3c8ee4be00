"""The node against hostile input, over real DDS, with the node as a subprocess.

One node process serves every case of this module, in order. After each case three things
hold (:meth:`Hostile.recovers`): the process is alive and answers a parameter request within
2 s; every plan it published since the case began is a valid plan (finite, from the robot to
the current goal, sane stamps), so the last good plan was never replaced by garbage; and the
next valid input gives a new valid plan. Every wait is bounded; nothing is sleep-timed.
"""

from __future__ import annotations

import math
import re
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest
from conftest import free_domain_id
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import (
    PARAMS_FILE,
    Probe,
    call_service,
    goal_message,
    path_xy,
    private_context,
    process_stderr,
    spin_until,
    start_ros_process,
    status_values,
    stop_ros_process,
)
from sensor_msgs.msg import PointCloud2, PointField

from msg_adapters import odometry_from_obstacle, pointcloud_from_obstacles, stamp_to_seconds
from rcs_planner.planning.scene import Obstacle

#: every test here starts the node as a subprocess
pytestmark = pytest.mark.slow

GOAL = (20.0, 0.0)
#: two obstacles crossing the straight start-goal line, as a tracker's cloud would report them
SCENE = (Obstacle((7.0, 4.0), (0.0, -0.3), (0.0, 0.05), id="1"),
         Obstacle((13.0, -4.0), (0.0, 0.3), (0.0, 0.05), id="2"))
ARGS = ["--params-file", str(PARAMS_FILE), "-p", "intervals:=20", "-p", "multistart.max_starts:=2",
        "-p", "monte_carlo.samples:=100", "-p", "replan_rate_hz:=20.0", "-p", "max_travel_time_s:=600.0",
        "-p", "solver.codegen:=false"]
START_S = 60.0
PLAN_S = 30.0
ANSWER_S = 2.0  # the liveness bound: a parameter request is answered within this
#: the flood: messages sent, plans that must come meanwhile, and the bound on its length (s)
FLOOD_MESSAGES = 3000
FLOOD_PLANS = 10
FLOOD_BOUND_S = 120.0


@dataclass
class Hostile:
    """The node process under attack, the probe that talks to it, and the expected state."""

    executor: SingleThreadedExecutor
    probe: Probe
    proc: object
    get: object
    set: object
    goal: tuple[float, float] = GOAL
    mark: int = 0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    # ------------------------------------------------------------ inputs
    def valid_cloud(self) -> PointCloud2:
        """The valid scene, jittered by a centimetre, stamped now."""
        obstacles = [replace(o, position=(o.position[0] + 0.01 * float(self.rng.standard_normal()), o.position[1]))
                     for o in SCENE]
        return pointcloud_from_obstacles(obstacles, self.probe.now_s(), "map")

    def values(self) -> dict[str, str]:
        """The key-values of the node's last diagnostic status."""
        statuses = self.probe.statuses("rcs_planner")
        return status_values(statuses[-1]) if statuses else {}

    def counter(self, key: str) -> int:
        """A counter of the node's diagnostics (the heartbeat brings the current value within 1 s)."""
        return int(self.values().get(key, "0"))

    def wait_counter(self, key: str, at_least: int, timeout_s: float = 5.0) -> bool:
        """Spin until the diagnostics counter ``key`` reaches ``at_least``."""
        return spin_until(self.executor, lambda: self.counter(key) >= at_least, timeout_s)

    def deliver(self, publish: Callable[[], None], delivered: Callable[[], bool], timeout_s: float = 10.0) -> bool:
        """Publish until ``delivered()``: a large best-effort message may be lost on the way, as on any
        network (bounded by ``timeout_s``)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            publish()
            if spin_until(self.executor, delivered, 1.0):
                return True
        return False

    def parameter(self, name: str, timeout_s: float = ANSWER_S) -> ParameterValue | None:
        """The value of one parameter, or None without an answer within ``timeout_s``."""
        reply = call_service(self.executor, self.get, GetParameters.Request(names=[name]), timeout_s)
        return None if reply is None else reply.values[0]

    def set_parameter(self, name: str, value: ParameterValue) -> tuple[bool, str]:
        """Set one parameter: (successful, reason). Setting a value is idempotent, so a request is
        sent again while there is no answer (:func:`call_service`), for up to 20 s."""
        reply = call_service(self.executor, self.set,
                             SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)]), 20.0)
        assert reply is not None, f"no answer to setting {name} within 20 s:\n{self.log()[-3000:]}"
        return reply.results[0].successful, reply.results[0].reason

    def log(self) -> str:
        """Everything the node wrote so far (for the messages of failed checks)."""
        return process_stderr(self.proc)

    def warned(self, *texts: str, timeout_s: float = 10.0) -> bool:
        """Spin until the node's warnings on /rosout hold each of ``texts`` (bounded by ``timeout_s``)."""
        return spin_until(self.executor, lambda: all(any(t in w for w in self.probe.warnings()) for t in texts),
                          timeout_s)

    # ------------------------------------------------------------ checks
    def valid(self, path: PathMsg) -> bool:
        """A path from the robot (at its start parameter, (0, 0)) to the current goal, finite, stamped now-ish."""
        t, xy = path_xy(path)
        stamp = stamp_to_seconds(path.header.stamp)
        now = self.probe.now_s()
        return (path.header.frame_id == "map" and t.size >= 2 and bool(np.all(np.isfinite(xy)))
                and bool(np.all(np.diff(t) > 0.0)) and math.dist(xy[0], (0.0, 0.0)) < 1e-3
                and math.dist(xy[-1], self.goal) < 1e-2 and abs(stamp - now) < 600.0 and t[-1] < 600.0)

    def begin(self) -> None:
        """Mark the start of a case."""
        self.mark = len(self.probe.plans)

    def recovers(self, case: str) -> None:
        """Alive and answering, no garbage since :meth:`begin`, and a valid plan for the next valid input."""
        assert self.proc.poll() is None, f"{case}: the node died:\n{self.log()[-3000:]}"
        assert self.parameter("max_speed") is not None, f"{case}: no parameter answer within {ANSWER_S} s"
        bad = [i for i, p in enumerate(self.probe.plans[self.mark:]) if not self.valid(p)]
        assert not bad, f"{case}: {len(bad)} invalid plans published"
        assert self.probe.plans and self.valid(self.probe.plans[-1]), f"{case}: the last plan is not valid"
        before = len(self.probe.plans)
        self.probe.cloud_pub.publish(self.valid_cloud())
        assert spin_until(self.executor, lambda: any(self.valid(p) for p in self.probe.plans[before:]), PLAN_S), \
            f"{case}: no valid plan for the next valid input"


@pytest.fixture(scope="module")
def hostile(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Hostile]:
    """The node process with a first valid plan, and the probe; SIGTERM at the end."""
    import os

    folder = tmp_path_factory.mktemp("hostile")
    env = dict(os.environ)
    env.update({"ROS_DOMAIN_ID": str(free_domain_id()), "ROS_HOME": str(folder / "ros_home"),
                "ROS_LOG_DIR": str(folder / "ros_log"), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                "PYTHONUNBUFFERED": "1"})
    with private_context(domain_id=int(env["ROS_DOMAIN_ID"]), discovery="LOCALHOST") as context:
        executor = SingleThreadedExecutor(context=context)
        probe = Probe(context)
        executor.add_node(probe)
        proc = start_ros_process("rcs_planner.ros.node", ARGS, env, folder, "planner")
        h = Hostile(executor, probe, proc, probe.create_client(GetParameters, "/rcs_planner/get_parameters"),
                    probe.create_client(SetParameters, "/rcs_planner/set_parameters"))
        try:
            assert spin_until(executor, lambda: (h.get.service_is_ready() and probe.cloud_pub.get_subscription_count()
                                                 and probe.goal_pub.get_subscription_count())
                              or proc.poll() is not None, START_S), "the node did not come up"
            probe.repeat_cloud(lambda now: h.valid_cloud())  # a tracker at 5 Hz
            probe.goal_pub.publish(goal_message(*GOAL))
            assert spin_until(executor, lambda: any(h.valid(p) for p in probe.plans) or proc.poll() is not None,
                              START_S), f"no first plan:\n{h.log()[-3000:]}"
            yield h
        finally:
            probe.repeat_cloud(None)
            stop_ros_process(proc, signal.SIGINT, 20.0)
            executor.shutdown()
            probe.destroy_node()


def odometry(ob: Obstacle, stamp: float, frame: str = "map"):
    return odometry_from_obstacle(ob, stamp, frame)


def far_track(i: int, y: float = 60.0) -> Obstacle:
    """A track far from the start-goal line (never relevant to the plan)."""
    return Obstacle((float(i % 50), y + float(i // 50)), (0.0, 0.0), (0.0, 0.01), id=f"far{i}")


# ----------------------------------------------------------------------------- the cases
def test_non_finite_values_are_rejected(hostile: Hostile):
    h = hostile
    h.begin()
    rejected = h.counter("rejected_messages")
    now = h.probe.now_s()
    cases = []
    msg = odometry(Obstacle((5.0, 5.0), (0.0, 0.0), (0.0, 0.1), id="nan"), now)
    msg.pose.pose.position.x = math.nan
    cases.append(msg)
    msg = odometry(Obstacle((5.0, 5.0), (0.0, 0.0), (0.0, 0.1), id="inf"), now)
    msg.twist.twist.linear.x = math.inf
    cases.append(msg)
    msg = odometry(Obstacle((5.0, 5.0), (0.0, 0.0), (0.0, 0.1), id="cov"), now)
    cov = list(msg.twist.covariance)
    cov[0] = math.nan
    msg.twist.covariance = cov
    cases.append(msg)
    for m in cases:
        h.probe.obstacles_pub.publish(m)
    cloud = pointcloud_from_obstacles([Obstacle((5.0, math.nan), (0.0, 0.0), (0.0, 0.1), id="3")], now, "map")
    h.probe.cloud_pub.publish(cloud)
    goal = goal_message(math.inf, 0.0)
    h.probe.goal_pub.publish(goal)
    assert h.wait_counter("rejected_messages", rejected + 5), h.values()
    assert h.warned("pose.pose.position.x is NaN") or h.warned("twist.twist.linear.x"), h.probe.warnings()
    h.recovers("non-finite values")


def test_wrong_frames_are_rejected(hostile: Hostile):
    h = hostile
    h.begin()
    rejected = h.counter("rejected_messages")
    now = h.probe.now_s()
    h.probe.obstacles_pub.publish(odometry(Obstacle((5.0, 5.0), (0.0, 0.0), (0.0, 0.1), id="odomframe"), now, "odom"))
    h.probe.cloud_pub.publish(pointcloud_from_obstacles(list(SCENE), now, "base_link"))
    h.probe.goal_pub.publish(goal_message(10.0, 3.0, frame_id="odom"))
    assert h.wait_counter("rejected_messages", rejected + 3), h.values()
    assert h.warned("differs from planning frame 'map'"), h.probe.warnings()
    h.recovers("wrong frames")


def _cloud(fields: list[tuple[str, int, int]], point_step: int, data: bytes, width: int) -> PointCloud2:
    msg = PointCloud2()
    msg.header.frame_id = "map"
    msg.height, msg.width = 1, width
    msg.fields = [PointField(name=n, offset=o, datatype=d, count=1) for n, o, d in fields]
    msg.point_step, msg.row_step = point_step, point_step * width
    msg.data = data
    return msg


def test_malformed_clouds_are_rejected(hostile: Hostile):
    h = hostile
    h.begin()
    rejected = h.counter("rejected_messages")
    f32 = PointField.FLOAT32
    xyv = [("x", 0, f32), ("y", 4, f32), ("vx", 8, f32), ("vy", 12, f32)]
    good = np.zeros((3, 4), "<f4").tobytes()
    malformed = [
        (_cloud([("x", 0, 99)] + xyv[1:], 16, good, 3), "unknown datatype"),
        (_cloud(xyv, 16, good[:20], 3), "data has 20 bytes"),
        (_cloud(xyv, 12, good, 3), "does not fit point_step"),
        (_cloud(xyv[:3], 16, good, 3), "required field 'vy' is missing"),
        (_cloud(xyv + [("x", 0, f32)], 16, good, 3), "appears more than once"),
    ]
    for k, (msg, reason) in enumerate(malformed, start=1):
        h.probe.cloud_pub.publish(msg)  # one at a time: the cloud queue keeps the newest two
        assert h.wait_counter("rejected_messages", rejected + k), (reason, h.values())
        assert reason in h.values().get("last_rejection", ""), h.values().get("last_rejection")
    h.recovers("malformed clouds")


def test_oversized_clouds_are_rejected_whole_and_large_ones_are_planned(hostile: Hostile):
    h = hostile
    h.begin()
    rejected = h.counter("rejected_messages")
    now = h.probe.now_s()
    far = [Obstacle((float(i % 100), 30.0 + float(i // 100)), (0.0, 0.0), (0.0, 0.01), id=str(100 + i))
           for i in range(12_000)]  # above max_cloud_points = 10 000
    oversized = pointcloud_from_obstacles(far, now, "map")
    assert h.deliver(lambda: h.probe.cloud_pub.publish(oversized),
                     lambda: h.counter("rejected_messages") > rejected), h.values()
    assert "max_cloud_points" in h.values().get("last_rejection", "")
    # 5 000 points (the two crossing obstacles among them) are converted, selected and planned
    h.probe.repeat_cloud(None)
    before = len(h.probe.plans)
    big = list(SCENE) + far[:4998]
    assert h.deliver(lambda: h.probe.cloud_pub.publish(pointcloud_from_obstacles(big, h.probe.now_s(), "map")),
                     lambda: h.values().get("dropped_obstacles") == str(5000 - 20) and len(h.probe.plans) > before,
                     PLAN_S), h.values()
    h.probe.repeat_cloud(lambda now: h.valid_cloud())
    h.recovers("oversized clouds")


def test_a_burst_of_500_tracks_keeps_every_track(hostile: Hostile):
    """Every track of a burst of 500 is kept. The tracks stay fresh for as long as the check waits
    (obstacle_timeout_s = PLAN_S), so that a node slow to read the burst on a loaded machine rejects
    none as stale: what is checked is that none is lost, not how fast they are read."""
    h = hostile
    h.begin()
    timeout = h.parameter("obstacle_timeout_s", 10.0)
    assert timeout is not None, "no answer to get obstacle_timeout_s"
    assert h.set_parameter("obstacle_timeout_s", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                double_value=PLAN_S))[0]
    try:
        now = h.probe.now_s()
        for i in range(500):
            h.probe.obstacles_pub.publish(odometry(far_track(i), now))

        def counted() -> bool:
            v = h.values()
            return int(v.get("obstacles", "0")) + int(v.get("dropped_obstacles", "0")) == 502

        assert spin_until(h.executor, counted, PLAN_S), h.values()
    finally:
        assert h.set_parameter("obstacle_timeout_s", timeout)[0]
    h.recovers("burst of 500 tracks")


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def test_a_flood_at_1_khz_keeps_plans_coming_and_memory_bounded(hostile: Hostile):
    """A flood of 3 000 track messages at up to 1 kHz, one far track renewed each time, while the
    scene updates at 5 Hz: plans keep coming (at least 10 during the flood) and memory stays bounded.
    Counts only: the flood lasts until both counts are reached, and its time is only a bound."""
    h = hostile
    h.begin()
    rss_before = _rss_kib(h.proc.pid)
    plans_before = len(h.probe.plans)
    track = Obstacle((10.0, 40.0), (0.0, 0.0), (0.0, 0.05), id="flood")
    sent = 0
    deadline = time.monotonic() + FLOOD_BOUND_S
    next_send = time.monotonic()
    while ((sent < FLOOD_MESSAGES or len(h.probe.plans) - plans_before < FLOOD_PLANS)
           and time.monotonic() < deadline):
        if time.monotonic() >= next_send:
            h.probe.obstacles_pub.publish(odometry(replace(track, position=(10.0 + 1e-3 * sent, 40.0)),
                                                   h.probe.now_s()))
            sent += 1
            next_send += 1e-3
        h.executor.spin_once(timeout_sec=0.0)
    assert sent >= FLOOD_MESSAGES
    assert len(h.probe.plans) - plans_before >= FLOOD_PLANS, "plans stopped during the flood"
    assert _rss_kib(h.proc.pid) < 1.5 * rss_before + 50_000
    h.recovers("flood")


def test_stale_and_future_stamps_are_rejected(hostile: Hostile):
    h = hostile
    h.begin()
    h.probe.repeat_cloud(None)
    stale = h.counter("stale_messages")
    now = h.probe.now_s()
    # one at a time, each counted and named (its track and its age: an hour, and however long the
    # message took to be read) in the diagnostics, which no throttled warning hides
    sends = [(h.probe.obstacles_pub, odometry(Obstacle((9.0, 0.5), (0.0, 0.01), (0.0, 0.05), id="old"), now - 3600.0),
              r"obstacles: track 'old': stamped (\d+\.\d+) s ago, more than obstacle_timeout_s", +1),
             (h.probe.obstacles_pub, odometry(Obstacle((9.0, 0.5), (0.0, 0.01), (0.0, 0.05), id="ahead"), now + 3600.0),
              r"obstacles: track 'ahead': stamped (\d+\.\d+) s ahead of the node's clock, more than max_future_s",
              -1),
             (h.probe.cloud_pub, pointcloud_from_obstacles(list(SCENE), now - 3600.0, "map"),
              r"obstacles_cloud \(2 points\): stamped (\d+\.\d+) s ago, more than obstacle_timeout_s", +1)]
    for k, (publisher, message, reason, sign) in enumerate(sends, start=1):
        seen = len(h.probe.statuses("rcs_planner"))
        publisher.publish(message)

        def named(reason: str = reason, seen: int = seen) -> re.Match | None:
            # any status since: a late message of an earlier test may be named after it
            return next((m for st in h.probe.statuses("rcs_planner")[seen:]
                         if (m := re.search(reason, status_values(st).get("last_rejection", "")))), None)

        assert spin_until(h.executor, lambda named=named: named() is not None, 5.0), (reason, h.values())
        match = named()
        late = sign * (float(match.group(1)) - 3600.0)  # how long the message took to be read
        assert -2e-3 <= late < 60.0, (reason, match.group(0))
        assert h.counter("stale_messages") >= stale + k
    h.probe.repeat_cloud(lambda t: h.valid_cloud())
    h.recovers("stale and future stamps")


def test_implausible_speeds_and_variances_are_rejected(hostile: Hostile):
    h = hostile
    h.begin()
    rejected = h.counter("rejected_messages")
    now = h.probe.now_s()
    h.probe.obstacles_pub.publish(odometry(Obstacle((5.0, 5.0), (1e30, 0.0), (0.0, 0.1), id="fast"), now))
    h.probe.obstacles_pub.publish(odometry(Obstacle((5.0, 5.0), (0.0, 0.0), (1e9, 0.1), id="vague"), now))
    h.probe.cloud_pub.publish(pointcloud_from_obstacles([Obstacle((5.0, 5.0), (0.0, 300.0), (0.0, 0.1), id="7")],
                                                        now, "map"))
    assert h.wait_counter("rejected_messages", rejected + 3), h.values()
    assert h.warned("max_obstacle_speed", "max_velocity_variance"), h.probe.warnings()
    h.recovers("implausible speeds and variances")


def test_absurd_goals_are_refused_with_a_reason(hostile: Hostile):
    h = hostile
    h.begin()
    rejected = h.counter("rejected_messages")
    h.probe.goal_pub.publish(goal_message(3e9, 0.0))  # its path stamps would pass 2^31 s
    assert h.wait_counter("rejected_messages", rejected + 1), h.values()
    assert h.warned("workspace_radius_m"), h.probe.warnings()
    h.probe.goal_pub.publish(goal_message(800.0, 0.0))  # inside the workspace, 800 s away: too long
    assert h.warned("max_travel_time_s"), h.probe.warnings()
    assert h.proc.poll() is None
    h.probe.goal_pub.publish(goal_message(*GOAL))
    h.recovers("absurd goals")


@pytest.mark.parametrize("name, value, reason", [
    ("max_speed", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0), "max_speed"),
    ("start", ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1e30, 0.0]), "start"),
    ("risk.mode", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="fast"), "risk.mode"),
    ("replan_rate_hz", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1e6), "replan_rate_hz"),
    ("workspace_radius_m", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.0),
     "workspace_radius_m"),
    ("max_obstacles", ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=1000), "max_obstacles"),
])
def test_out_of_range_parameters_are_refused_with_a_reason(hostile: Hostile, name: str, value: ParameterValue,
                                                           reason: str):
    h = hostile
    h.begin()
    ok, why = h.set_parameter(name, value)
    assert not ok and why, f"{name} accepted"
    assert reason in why or "range" in why, why
    h.recovers(f"parameter {name}")


def test_memory_is_flat_over_1000_updates_that_churn_count_ids_and_uncertainty(hostile: Hostile):
    """1 000 clouds, each after the previous plan, with 1 to 20 obstacles under fresh ids and random
    certain components: no problem is built, and resident memory between updates after the first 100
    stays within 10 %. Counts and memory only; no timing."""
    h = hostile
    h.begin()
    h.probe.repeat_cloud(None)
    builds = h.values().get("builds")
    rng = np.random.default_rng(3)
    rss: list[int] = []
    lost: list[tuple[int, int]] = []
    for k in range(1000):
        count = int(rng.integers(1, 21))
        xs = np.sort(rng.uniform(3.0, 17.0, count))
        obstacles = [Obstacle((float(x), float(rng.choice([-1.0, 1.0]) * rng.uniform(4.0, 8.0))),
                              (0.0, float(rng.uniform(-0.3, 0.3))),
                              tuple(float(0.05 * rng.integers(0, 2)) for _ in range(2)), id=str(1000 * k + i))
                     for i, x in enumerate(xs)]
        before = len(h.probe.plans)
        h.probe.cloud_pub.publish(pointcloud_from_obstacles(obstacles, h.probe.now_s(), "map"))
        if not spin_until(h.executor, lambda before=before: len(h.probe.plans) > before, 10.0, step_s=0.005):
            lost.append((k, count))
            assert len(lost) <= 10, (f"{len(lost)} of {k + 1} updates (number, obstacles) gave no plan: {lost}; "
                                     f"{len(h.probe.plans)} plans received; {len(h.probe.diagnostics)} statuses, "
                                     f"the last: {h.values()}")
        if k >= 99 and k % 50 == 49:
            # between updates: once the plan's final report is in and no cold plan runs, so that a solve's
            # working memory (released when it ends) is not taken for growth; the peak is in the benchmark
            stamp = h.probe.plans[-1].header.stamp if h.probe.plans else None
            if spin_until(h.executor, lambda stamp=stamp: any(
                    status_values(st).get("status") == "solved" and st.values and stamp is not None
                    and abs(float(status_values(st).get("plan_start_s", "nan")) - stamp_to_seconds(stamp)) < 1e-6
                    for st in h.probe.statuses("rcs_planner")[-5:]), 5.0, step_s=0.005):
                rss.append(_rss_kib(h.proc.pid))
    assert len(lost) <= 10, f"{len(lost)} updates gave no plan: {lost}"
    seen = len(h.probe.diagnostics)
    assert spin_until(h.executor, lambda: len(h.probe.diagnostics) > seen, 5.0)  # a status with current counters
    assert h.values().get("builds") == builds == "1"
    assert len(rss) >= 10, f"too few checkpoints between updates: {rss}"
    assert max(rss) <= 1.10 * rss[0], f"VmRSS grew from {rss[0]} to {max(rss)} KiB: {rss}"
    h.probe.repeat_cloud(lambda t: h.valid_cloud())
    h.recovers("memory under churn")


def test_sigterm_exits_0(hostile: Hostile):
    code = stop_ros_process(hostile.proc, signal.SIGTERM, 20.0)
    assert code == 0, hostile.log()[-3000:]
    assert "Traceback" not in hostile.log()
