"""Shared helpers of the node tests: private contexts, bounded spinning, a probe node, subprocesses.

Nothing here sleeps for a fixed time: waits spin an executor (or poll a process) until a
condition holds or a deadline passes.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from msg_adapters import plan_arrays_from_path, seconds_to_stamp, stamp_to_seconds

REPO = Path(__file__).resolve().parent.parent
PARAMS_FILE = REPO / "config" / "rcs_planner.yaml"

#: what the probe's publishers offer: reliable, so best-effort subscriptions must match them
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: what the probe asks of the planner's latched outputs: the latched one, and a deep queue so that
#: no plan is lost while the executor is busy
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


@contextlib.contextmanager
def private_context(domain_id: int | None = None, discovery: str = "OFF") -> Iterator[Context]:
    """An initialised rclpy Context of its own, shut down on exit.

    ``discovery`` is the ROS_AUTOMATIC_DISCOVERY_RANGE the context's participant is created
    with (OFF: this process only; LOCALHOST: to talk to subprocesses on ``domain_id``).
    """
    previous = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery
    context = Context()
    try:
        rclpy.init(context=context, domain_id=domain_id)
    finally:
        if previous is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = previous
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def spin_until(executor: Executor, predicate: Callable[[], bool], timeout_s: float, step_s: float = 0.05) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout_s`` passed; the last value of predicate."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        # run every callback that gets ready within one step before asking again: spin_once runs
        # one callback, and a predicate between each would starve the nodes under load
        step_end = min(time.monotonic() + step_s, deadline)
        while (left := step_end - time.monotonic()) > 0.0:
            executor.spin_once(timeout_sec=left)
    return bool(predicate())


def spin_for(executor: Executor, duration_s: float, step_s: float = 0.05) -> None:
    """Keep spinning ``executor`` for ``duration_s`` (to show that something does NOT happen)."""
    spin_until(executor, lambda: False, duration_s, step_s)


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """The KeyValues of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in status.values}


def path_xy(path: PathMsg) -> tuple[np.ndarray, np.ndarray]:
    """Times relative to the header stamp and positions (K, 2) of a Path."""
    t, x, y, _yaw = plan_arrays_from_path(path)
    return t, np.column_stack([x, y])


def goal_message(x: float, y: float, frame_id: str = "map", stamp_s: float = 0.0) -> PoseStamped:
    """A goal pose."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = seconds_to_stamp(stamp_s)
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation.w = 1.0
    return msg


class Probe(Node):
    """Records what a planner publishes and publishes test inputs, on relative topics of its namespace."""

    def __init__(self, context: Context, namespace: str = "", name: str = "probe") -> None:
        super().__init__(name, namespace=namespace, context=context)
        self.plans: list[PathMsg] = []
        self.diagnostics: list[DiagnosticStatus] = []
        self.odometry: list[Odometry] = []
        self.trajectories: list[MultiDOFJointTrajectory] = []
        self.markers: list[MarkerArray] = []
        self.create_subscription(PathMsg, "plan", self.plans.append, LATCHED)
        self.create_subscription(MultiDOFJointTrajectory, "plan_trajectory", self.trajectories.append, LATCHED)
        self.create_subscription(MarkerArray, "plan_markers", self.markers.append, LATCHED)
        self.create_subscription(Odometry, "odom", self.odometry.append, 200)
        self.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self.diagnostics.extend(m.status), 100)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", RELIABLE)
        self.obstacles_pub = self.create_publisher(Odometry, "obstacles", RELIABLE)
        self.cloud_pub = self.create_publisher(PointCloud2, "obstacles_cloud", RELIABLE)
        self.odom_pub = self.create_publisher(Odometry, "odom", RELIABLE)
        self._cloud_factory: Callable[[float], PointCloud2] | None = None
        self.create_timer(0.2, self._repeat_cloud)

    def now_s(self) -> float:
        """The probe's clock, s."""
        return self.get_clock().now().nanoseconds * 1e-9

    def repeat_cloud(self, factory: Callable[[float], PointCloud2] | None) -> None:
        """Publish ``factory(now)`` now and every 0.2 s, as a tracker would; None stops."""
        self._cloud_factory = factory
        self._repeat_cloud()

    def _repeat_cloud(self) -> None:
        if self._cloud_factory is not None:
            self.cloud_pub.publish(self._cloud_factory(self.now_s()))

    def statuses(self, name: str) -> list[DiagnosticStatus]:
        """The diagnostic statuses received from the status ``name``."""
        return [s for s in self.diagnostics if s.name == name]

    def plans_after(self, t: float) -> list[PathMsg]:
        """The plans whose start stamp is later than ``t`` (s)."""
        return [p for p in self.plans if stamp_to_seconds(p.header.stamp) > t]

    def plan_stamped(self, t: float) -> PathMsg | None:
        """The plan received with start stamp ``t`` (the node clock float the node used), or None."""
        stamp = seconds_to_stamp(t)
        for p in reversed(self.plans):
            if p.header.stamp == stamp:
                return p
        return None


# ----------------------------------------------------------------------------- subprocesses
def start_ros_process(module: str, ros_args: list[str], env: dict[str, str], log_dir: Path,
                      name: str) -> subprocess.Popen:
    """``python -m module --ros-args ...`` with stdout/stderr in ``log_dir/name.{out,err}``."""
    env = dict(env)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    log_dir.mkdir(parents=True, exist_ok=True)
    out = open(log_dir / f"{name}.out", "wb")
    err = open(log_dir / f"{name}.err", "wb")
    proc = subprocess.Popen([sys.executable, "-m", module, "--ros-args", *ros_args], cwd=REPO, env=env,
                            stdout=out, stderr=err)
    proc.log_files = (out, err)  # type: ignore[attr-defined]
    proc.log_paths = (log_dir / f"{name}.out", log_dir / f"{name}.err")  # type: ignore[attr-defined]
    return proc


def stop_ros_process(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout_s: float = 20.0) -> int | None:
    """Send ``sig`` and wait up to ``timeout_s``; the exit code, or None if it had to be forced.

    A process that ignores ``sig`` gets SIGTERM, then (only after another bounded wait) SIGKILL,
    which leaves Fast DDS shared-memory segments behind and is therefore the last resort.
    """
    rc: int | None = None
    try:
        if proc.poll() is None:
            proc.send_signal(sig)
        try:
            rc = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10.0)
    finally:
        for f in getattr(proc, "log_files", ()):
            f.close()
    return rc


def process_stderr(proc: subprocess.Popen) -> str:
    """What the process wrote to stderr (its log)."""
    return Path(proc.log_paths[1]).read_text(errors="replace")  # type: ignore[attr-defined]


def finite(value: str) -> bool:
    """True when a diagnostic value is a finite number."""
    try:
        return math.isfinite(float(value))
    except ValueError:
        return False
