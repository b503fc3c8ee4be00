"""Shared helpers of the node tests: bounded spinning, a recording probe node, logged subprocesses.

The environment, context, client node and process-stop code are the package's
(:mod:`rcs_planner.ros.processes`); this is the tests' thin layer on them.

Nothing here sleeps for a fixed time: waits spin an executor (or poll a process) until a
condition holds or a deadline passes.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import Log
from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from msg_adapters import plan_arrays_from_path, seconds_to_stamp, stamp_to_seconds
from rcs_planner.ros.processes import (
    LATCHED,
    RELIABLE,
    ClientNode,
    goal_message,
    node_command,
    private_context,
    start_process,
    status_values,
    stop_processes,
)

__all__ = ["LATCHED", "PARAMS_FILE", "RELIABLE", "REPO", "Probe", "call_service", "finite", "goal_message", "path_xy",
           "private_context", "process_stderr", "repo_env", "spin_for", "spin_until", "start_ros_process",
           "status_values", "stop_ros_process"]

REPO = Path(__file__).resolve().parent.parent
PARAMS_FILE = REPO / "config" / "rcs_planner.yaml"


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


def call_service(executor: Executor, client: Client, request: object, timeout_s: float,
                 resend_s: float | None = None) -> object | None:
    """The first reply to ``request``, or None when none came within ``timeout_s``.

    Without a reply the request is sent again every ``resend_s`` (a third of ``timeout_s`` unless
    given). A Fast DDS server drops a reply when it has not yet matched the client's reply reader
    100 ms after the request came ("client will not receive response"): on a loaded machine that
    can happen to the first call of a client that was just discovered, and a copy sent later gets
    through. Only for requests that may be served more than once.
    """
    resend_s = timeout_s / 3.0 if resend_s is None else resend_s
    deadline = time.monotonic() + timeout_s
    futures, answered = [], None
    while (left := deadline - time.monotonic()) > 0.0:
        futures.append(client.call_async(request))
        spin_until(executor, lambda: any(f.done() for f in futures), min(resend_s, left))
        answered = next((f for f in futures if f.done()), None)
        if answered is not None:
            break
    for future in futures:
        if not future.done():
            client.remove_pending_request(future)
    return None if answered is None else answered.result()


def path_xy(path: PathMsg) -> tuple[np.ndarray, np.ndarray]:
    """Times relative to the header stamp and positions (K, 2) of a Path."""
    t, x, y, _yaw = plan_arrays_from_path(path)
    return t, np.column_stack([x, y])


#: the QoS of /rosout's publishers
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Probe(ClientNode):
    """Records what a planner publishes and publishes test inputs, on relative topics of its namespace."""

    def __init__(self, context: Context, namespace: str = "", name: str = "probe") -> None:
        self.plans: list[PathMsg] = []
        self.diagnostics: list[DiagnosticStatus] = []
        super().__init__(context, name, namespace, on_plan=self.plans.append,
                         on_diagnostics=lambda m: self.diagnostics.extend(m.status))
        self.odometry: list[Odometry] = []
        self.trajectories: list[MultiDOFJointTrajectory] = []
        self.markers: list[MarkerArray] = []
        self.create_subscription(MultiDOFJointTrajectory, "plan_trajectory", self.trajectories.append, LATCHED)
        self.create_subscription(MarkerArray, "plan_markers", self.markers.append, LATCHED)
        self.create_subscription(Odometry, "odom", self.odometry.append, 200)
        #: what every node logged to /rosout (the log's own QoS: reliable, transient local)
        self.log: list[Log] = []
        self.create_subscription(Log, "/rosout", self.log.append, ROSOUT_QOS)
        self.odom_pub = self.create_publisher(Odometry, "odom", RELIABLE)
        self._cloud_factory: Callable[[float], PointCloud2] | None = None
        self.create_timer(0.2, self._repeat_cloud)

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

    def warnings(self, node: str = "rcs_planner") -> list[str]:
        """The texts that the node ``node`` and its child loggers logged to /rosout at WARN or above."""
        return [m.msg for m in self.log
                if m.level >= Log.WARN and (m.name == node or m.name.startswith(node + "."))]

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
def repo_env(env: dict[str, str]) -> dict[str, str]:
    """A copy of ``env`` whose PYTHONPATH starts with the repository, so a subprocess imports this checkout."""
    return dict(env, PYTHONPATH=os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep)
                                                                if p]))


def start_ros_process(module: str, ros_args: list[str], env: dict[str, str], log_dir: Path,
                      name: str) -> subprocess.Popen:
    """``python -m module --ros-args ...`` from the repository, in a process group of its own, with
    stdout/stderr in ``log_dir/name.{out,err}``."""
    env = repo_env(env)
    log_dir.mkdir(parents=True, exist_ok=True)
    out = open(log_dir / f"{name}.out", "wb")
    err = open(log_dir / f"{name}.err", "wb")
    proc = start_process(node_command(module, ros_args), env, stdout=out, stderr=err, cwd=REPO)
    proc.log_files = (out, err)  # type: ignore[attr-defined]
    proc.log_paths = (log_dir / f"{name}.out", log_dir / f"{name}.err")  # type: ignore[attr-defined]
    return proc


def stop_ros_process(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout_s: float = 20.0) -> int | None:
    """Send ``sig`` and wait up to ``timeout_s``; the exit code, or None if it had to be forced.

    A process that ignores ``sig`` gets SIGTERM, then (only after another bounded wait) SIGKILL to
    its process group, which leaves Fast DDS shared-memory segments behind and is therefore the last
    resort (:func:`rcs_planner.ros.processes.stop_processes`).
    """
    try:
        return stop_processes([proc], timeout_s, sig)[0]
    finally:
        for f in getattr(proc, "log_files", ()):
            f.close()


def process_stderr(proc: subprocess.Popen) -> str:
    """What the process wrote to stderr (its log)."""
    return Path(proc.log_paths[1]).read_text(errors="replace")  # type: ignore[attr-defined]


def finite(value: str) -> bool:
    """True when a diagnostic value is a finite number."""
    try:
        return math.isfinite(float(value))
    except ValueError:
        return False
