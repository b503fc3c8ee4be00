"""ROS processes driven from beside them: their environment, a client node on the planner's topics, stopping them.

The demo, the benchmark and the node tests start the planner node (and the fake obstacle
publisher) as child processes and talk to them over DDS. They share:

* :func:`ros_environment`: the environment of a child on a given domain, with its own
  ``ROS_HOME`` and ``ROS_LOG_DIR`` and discovery limited to this machine, and
  :func:`environment_variables` / :func:`init_context` / :func:`private_context` for this
  process's own side of the link;
* :class:`ClientNode`: a node on the far side of the planner's topics (goal, obstacles, clouds
  out; plans and diagnostics in);
* :func:`start_process` and :func:`stop_processes`: a child in a process group of its own, and
  stopping it as Ctrl-C would, then SIGTERM, then SIGKILL to its process group, every wait bounded.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from msg_adapters import seconds_to_stamp

#: what a client's publishers offer: reliable, so best-effort subscriptions match them too
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: what a client asks of the planner's latched outputs: the latched one, and a deep queue so that
#: no plan is lost while the executor is busy
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: variables of the environment that place a ROS participant (domain, folders, discovery)
ROS_VARIABLES = ("ROS_DOMAIN_ID", "ROS_HOME", "ROS_LOG_DIR", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY",
                 "ROS_STATIC_PEERS", "RMW_IMPLEMENTATION")


# ----------------------------------------------------------------------------- environment
def ros_environment(home: Path | str, domain_id: int | None = None, *, log_dir: Path | str | None = None,
                    discovery: str = "LOCALHOST", base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of a ROS child process: a copy of ``base`` (default ``os.environ``) on ``domain_id``
    (None: the one of ``base``), with ``ROS_HOME`` = ``home``, ``ROS_LOG_DIR`` = ``log_dir`` (default
    ``home/log``), ``ROS_AUTOMATIC_DISCOVERY_RANGE`` = ``discovery``, no ``ROS_LOCALHOST_ONLY`` (deprecated,
    it warns next to the range) or ``ROS_STATIC_PEERS``, and unbuffered Python output."""
    env = dict(os.environ if base is None else base)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env["ROS_HOME"] = str(home)
    env["ROS_LOG_DIR"] = str(Path(home) / "log" if log_dir is None else log_dir)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@contextlib.contextmanager
def environment_variables(values: Mapping[str, str | None]) -> Iterator[None]:
    """Set variables of this process's environment (None: remove them) while active; restored on exit."""
    saved = {key: os.environ.get(key) for key in values}
    try:
        for key, value in values.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def init_context(domain_id: int | None = None, discovery: str | None = None) -> Context:
    """An initialised rclpy Context of its own on ``domain_id`` (None: ``ROS_DOMAIN_ID``).

    ``discovery``, when given, is the ROS_AUTOMATIC_DISCOVERY_RANGE its participant is created with
    (OFF: this process only; LOCALHOST: to talk to child processes); the environment is restored after.
    """
    context = Context()
    with environment_variables({} if discovery is None else {"ROS_AUTOMATIC_DISCOVERY_RANGE": discovery}):
        rclpy.init(context=context, domain_id=domain_id)
    return context


@contextlib.contextmanager
def private_context(domain_id: int | None = None, discovery: str | None = "OFF") -> Iterator[Context]:
    """:func:`init_context` as a context manager: the context is shut down on exit."""
    context = init_context(domain_id, discovery)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


# ----------------------------------------------------------------------------- client node
def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """The KeyValues of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in status.values}


def goal_message(x: float, y: float, frame_id: str = "map", stamp_s: float = 0.0) -> PoseStamped:
    """A goal pose at (``x``, ``y``), facing along x."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = seconds_to_stamp(stamp_s)
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation.w = 1.0
    return msg


class ClientNode(Node):
    """The far side of the planner's topics, relative to its namespace.

    It publishes on ``goal_pose``, ``obstacles`` (Odometry) and ``obstacles_cloud`` (PointCloud2)
    unless ``publishers`` is false, and hands every ``plan`` (nav_msgs/Path) and ``/diagnostics``
    message it receives to ``on_plan`` and ``on_diagnostics``.
    """

    def __init__(self, context: Context, name: str = "probe", namespace: str = "", *,
                 on_plan: Callable[[PathMsg], Any] | None = None,
                 on_diagnostics: Callable[[DiagnosticArray], Any] | None = None,
                 publisher_qos: QoSProfile | int = RELIABLE, plan_qos: QoSProfile | int = LATCHED,
                 diagnostics_qos: QoSProfile | int = 100, publishers: bool = True) -> None:
        super().__init__(name, namespace=namespace, context=context)
        if on_plan is not None:
            self.create_subscription(PathMsg, "plan", on_plan, plan_qos)
        if on_diagnostics is not None:
            self.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, diagnostics_qos)
        if publishers:
            self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", publisher_qos)
            self.obstacles_pub = self.create_publisher(Odometry, "obstacles", publisher_qos)
            self.cloud_pub = self.create_publisher(PointCloud2, "obstacles_cloud", publisher_qos)

    def now_s(self) -> float:
        """The node's clock, s."""
        return self.get_clock().now().nanoseconds * 1e-9

    def publish_goal(self, x: float, y: float, frame_id: str = "map", stamp_s: float = 0.0) -> None:
        """Publish a goal pose (:func:`goal_message`)."""
        self.goal_pub.publish(goal_message(x, y, frame_id, stamp_s))

    def other_nodes(self) -> list[str]:
        """Names of the other nodes on this node's domain."""
        return [name for name, _ns in self.get_node_names_and_namespaces() if name != self.get_name()]


# ----------------------------------------------------------------------------- processes
def node_command(module: str, ros_args: Sequence[str] = ()) -> list[str]:
    """``python -m module --ros-args ...`` with this interpreter."""
    return [sys.executable, "-m", module, "--ros-args", *ros_args]


def start_process(cmd: Sequence[str], env: Mapping[str, str], *, stdout: IO[Any] | int | None = None,
                  stderr: IO[Any] | int | None = None, cwd: Path | str | None = None) -> subprocess.Popen:
    """Start ``cmd`` with stdin from /dev/null in a process group of its own, which
    :func:`stop_processes` kills as the last resort (with whatever the process left in it)."""
    return subprocess.Popen(list(cmd), env=dict(env), cwd=cwd, stdout=stdout, stderr=stderr,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def _wait_all(procs: Sequence[subprocess.Popen], seconds: float) -> None:
    """Wait up to ``seconds`` in all for the processes to exit."""
    deadline = time.monotonic() + seconds
    for p in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=max(0.0, deadline - time.monotonic()))


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL to the process group of ``proc`` when it leads one of its own (else to ``proc`` alone)."""
    try:
        group = os.getpgid(proc.pid)
        if group == proc.pid and group != os.getpgrp():
            os.killpg(group, signal.SIGKILL)
        else:
            proc.kill()
    except ProcessLookupError:  # it ended meanwhile
        pass


def stop_processes(procs: Sequence[subprocess.Popen], timeout: float = 20.0, sig: int = signal.SIGINT,
                   grace: float = 10.0) -> list[int | None]:
    """Stop processes as Ctrl-C would: ``sig`` to each that still runs and up to ``timeout`` s in all for
    them to exit; then SIGTERM to those left and up to ``grace`` s; then SIGKILL to their process groups
    (the last resort: it leaves Fast DDS shared memory behind) and up to ``grace`` s.

    Returns the exit code of each process that ended by itself or on ``sig``, None for one that had to
    be terminated or killed.
    """
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(sig)
    _wait_all(procs, timeout)
    codes: list[int | None] = [p.poll() for p in procs]
    left = [p for p in procs if p.poll() is None]
    for p in left:
        with contextlib.suppress(ProcessLookupError):
            p.terminate()
    _wait_all(left, grace)
    for p in left:
        if p.poll() is None:
            _kill_group(p)
    _wait_all(left, grace)
    return codes
