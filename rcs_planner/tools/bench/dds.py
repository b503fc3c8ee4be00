"""The benchmark's side of the DDS link: a private domain, the harness node and a node process.

Nothing here imports rclpy at module level, so the sections that need no ROS run without it;
the environment, client node and process stop are :mod:`rcs_planner.ros.processes`.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import subprocess
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from rcs_planner.planning.scene import Obstacle
from rcs_planner.tools.bench.config import BenchConfig


def node_unavailable() -> str | None:
    """Why the node benchmark cannot run here, or None."""
    if importlib.util.find_spec("rcs_planner.ros.node") is None:
        return "rcs_planner.ros.node does not exist yet"
    try:
        import rclpy  # noqa: F401
        from nav_msgs.msg import Odometry as _Odometry  # noqa: F401
    except ImportError as exc:
        return f"the ROS client library or message packages are missing ({exc})"
    return None


def node_parameters() -> dict[str, tuple[Any, float | None]]:
    """The node's parameters: name -> (default, upper end of a floating-point range or None)."""
    try:
        from rcs_planner.ros import node as node_module
    except ImportError:
        return {}
    out = {}
    for name, value, descriptor in getattr(node_module, "PARAMETERS", ()):
        upper = float(descriptor.floating_point_range[0].to_value) if descriptor.floating_point_range else None
        out[name] = (value, upper)
    return out


def node_rate(cfg: BenchConfig, params: dict[str, tuple[Any, float | None]] | None = None) -> float:
    """The ``replan_rate_hz`` the benchmark gives a node: ``cfg.node_rate_hz``, capped at the upper end of
    the parameter's range (from ``params``, else :func:`node_parameters`)."""
    upper = (node_parameters() if params is None else params).get("replan_rate_hz", (None, None))[1]
    return min(cfg.node_rate_hz, upper) if upper else cfg.node_rate_hz


@contextlib.contextmanager
def private_domain(folder: Path, step: int) -> Iterator[tuple[dict[str, str], Any]]:
    """A ROS domain of this run's own, limited to this machine: (the environment of node processes on it, this
    process's initialised context there); this process's ROS environment is restored and the context shut
    down afterwards.

    The domain is the first of 8 candidate ids (derived from the process id, ``step`` apart) with no other
    node on it. Node processes get ``folder/node_home`` and ``folder/node_log``; this process keeps its
    ``ROS_HOME`` and ``ROS_LOG_DIR``, else ``folder/ros_home`` and ``folder/log``.
    """
    from rcs_planner.ros.processes import environment_variables, ros_environment

    candidates = [1 + (os.getpid() + step * k) % 101 for k in range(8)]
    own = {"ROS_DOMAIN_ID": str(candidates[0]), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "ROS_HOME": os.environ.get("ROS_HOME", str(folder / "ros_home")),
           "ROS_LOG_DIR": os.environ.get("ROS_LOG_DIR", str(folder / "log")),
           "ROS_LOCALHOST_ONLY": None, "ROS_STATIC_PEERS": None}
    with environment_variables(own):
        domain, context = choose_domain(candidates)
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        try:
            yield ros_environment(folder / "node_home", domain, log_dir=folder / "node_log"), context
        finally:
            context.try_shutdown()


class Harness:
    """The benchmark's side of the DDS link: publishes obstacles and goals, receives plans and diagnostics."""

    def __init__(self, context: Any, name: str) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from rcs_planner.ros.processes import ClientNode

        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        #: (arrival, system clock; header stamp) of each plan received
        self.plans: list[tuple[float, float]] = []
        #: plan stamp (microseconds) -> the planning time the node reported, ms
        self.solve_ms: dict[int, float] = {}
        #: plan stamp (microseconds) -> the obstacles the node reported for it
        self.plan_obstacles: dict[int, int] = {}
        #: (arrival, system clock; key-value pairs) of every diagnostic status received
        self.statuses: list[tuple[float, dict[str, str]]] = []
        self.node = ClientNode(context, name, on_plan=self._on_plan, on_diagnostics=self._on_diagnostics,
                               publisher_qos=reliable, plan_qos=latched, diagnostics_qos=reliable)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.obstacles_pub = self.node.obstacles_pub
        self.cloud_pub = self.node.cloud_pub
        self.goal_pub = self.node.goal_pub

    def _on_plan(self, msg: Any) -> None:
        now = time.time()
        self.plans.append((now, msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec))

    def _on_diagnostics(self, msg: Any) -> None:
        from rcs_planner.ros.processes import status_values

        now = time.time()
        for status in msg.status:
            values = status_values(status)
            self.statuses.append((now, values))
            try:
                start = float(values.get("plan_start_s", "nan"))
                solve = float(values.get("solve_time_ms", "nan"))
            except ValueError:
                continue
            if math.isfinite(start) and math.isfinite(solve):
                self.solve_ms[round(start * 1e6)] = solve
                with contextlib.suppress(ValueError):
                    self.plan_obstacles[round(start * 1e6)] = int(values.get("obstacles", "-1"))

    def diagnostics_gap(self, since: float) -> float:
        """The longest time without a /diagnostics message after ``since`` (system clock), s."""
        times = [since] + [t for t, _v in self.statuses if t >= since] + [time.time()]
        return float(max(np.diff(times))) if len(times) > 1 else math.nan

    def status(self) -> str:
        """The ``status`` value of the last diagnostic received."""
        return self.statuses[-1][1].get("status", "") if self.statuses else ""

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        end = time.perf_counter() + seconds
        while (left := end - time.perf_counter()) > 0:
            self.executor.spin_once(timeout_sec=min(left, 0.005))

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Process callbacks until ``condition()`` or ``timeout`` seconds; whether it held."""
        end = time.perf_counter() + timeout
        while not condition():
            if time.perf_counter() > end:
                return False
            self.executor.spin_once(timeout_sec=0.002)
        return True

    def foreign_nodes(self) -> list[str]:
        """Names of the other nodes on this domain."""
        return self.node.other_nodes()

    def publish_obstacles(self, obstacles: list[Obstacle], source: str = "odometry") -> float:
        """Publish the obstacles stamped now, one Odometry per track or one cloud; the system time before
        the first publish."""
        from msg_adapters import odometry_from_obstacle, pointcloud_from_obstacles

        start = time.time()
        if source == "cloud":
            self.cloud_pub.publish(pointcloud_from_obstacles(obstacles, start, "map"))
            return start
        msgs = [odometry_from_obstacle(o, start, "map") for o in obstacles]
        for m in msgs:
            self.obstacles_pub.publish(m)
        return start

    def publish_goal(self, goal: tuple[float, float]) -> None:
        """Publish a goal pose in the map frame."""
        self.node.publish_goal(goal[0], goal[1], "map")

    def close(self) -> None:
        """Destroy the node."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def proc_status(pid: int) -> dict[str, int]:
    """The peak and current resident memory (``VmHWM``, ``VmRSS``, KiB) of process ``pid``, as far as known."""
    out: dict[str, int] = {}
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return out
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key in ("VmHWM", "VmRSS") and value.strip().endswith("kB"):
            out[key] = int(value.split()[0])
    return out


def choose_domain(candidates: list[int]) -> tuple[int, Any]:
    """The first candidate domain with no other node on it: (id, its initialised context)."""
    from rcs_planner.ros.processes import init_context

    last_error = None
    for domain in candidates:
        context = init_context(domain)
        harness = Harness(context, "rcs_bench_probe")
        harness.spin_for(0.7)
        foreign = harness.foreign_nodes()
        harness.close()
        if not foreign:
            return domain, context
        last_error = f"domain {domain} in use by {foreign[:3]}"
        context.try_shutdown()
    raise RuntimeError(f"no free ROS domain id among {candidates}: {last_error}")


#: the ``obstacle_timeout_s`` of a benchmark's node processes: the benchmarks publish some obstacles once
NODE_OBSTACLE_TIMEOUT_S = 86400.0


class NodeProcess:
    """One ``rcs_planner.ros.node`` subprocess and the benchmark's harness node talking to it."""

    def __init__(self, cfg: BenchConfig, name: str, rate: float, context: Any, env: dict, folder: Path,
                 start: tuple[float, float], extra: tuple[str, ...] = ()) -> None:
        from rcs_planner.ros.processes import node_command, start_process

        self.logfile = folder / f"{name}.log"
        cmd = node_command("rcs_planner.ros.node", ["-p", f"replan_rate_hz:={rate}", "-p", f"start:=[{start[0]}, "
                                                    f"{start[1]}]", "-p",
                                                    f"obstacle_timeout_s:={NODE_OBSTACLE_TIMEOUT_S}", *extra,
                                                    "--log-level", "warn"])
        self.harness = Harness(context, f"rcs_bench_{name}")
        with open(self.logfile, "w") as out:
            self.proc = start_process(cmd, env, stdout=out, stderr=subprocess.STDOUT)

    def wait_up(self, source: str, timeout: float = 120.0) -> str:
        """Wait until the node's topics are matched, it reports ``ready`` and its compiled functions are
        built (steady state); an error text or ''."""
        h, proc = self.harness, self.proc
        pub = h.cloud_pub if source == "cloud" else h.obstacles_pub

        def codegen() -> str:
            return h.statuses[-1][1].get("codegen", "") if h.statuses else ""

        up = h.spin_until(lambda: proc.poll() is not None or (
            pub.get_subscription_count() > 0 and h.goal_pub.get_subscription_count() > 0
            and h.node.count_publishers("plan") > 0 and h.status() not in ("", "building")
            and codegen() != "building"), timeout)
        if not up or proc.poll() is not None:
            return "the node did not come up: " + tail(self.logfile)
        return ""

    def first_plan(self, obstacles: list[Obstacle], goal: tuple[float, float], source: str,
                   timeout: float = 300.0) -> tuple[float, str]:
        """Publish obstacles and the goal and wait for the first plan: (seconds, error text or '')."""
        h = self.harness
        t0 = h.publish_obstacles(obstacles, source)
        h.spin_for(0.05)
        h.publish_goal(goal)
        if not h.spin_until(lambda: len(h.plans) > 0 or self.proc.poll() is not None, timeout) or not h.plans:
            return math.nan, "no first plan: " + tail(self.logfile)
        return h.plans[0][0] - t0, ""

    def start_planning(self, obstacles: list[Obstacle], goal: tuple[float, float], source: str) -> tuple[float, str]:
        """:meth:`wait_up`, then :meth:`first_plan`: (seconds to the first plan, error text or '')."""
        error = self.wait_up(source)
        if error:
            return math.nan, error
        return self.first_plan(obstacles, goal, source)

    def await_quiet(self, t_pub: float, rate: float) -> None:
        """Spin until no plan came for a while (a set planned in parts plans again after the rest)."""
        h = self.harness
        quiet = 0.05 + 2.0 / rate + 1.5 * (h.plans[-1][0] - t_pub)
        while True:
            seen = len(h.plans)
            h.spin_for(quiet)
            if len(h.plans) == seen:
                return

    def builds(self) -> str:
        """The node's reported problem builds (from /diagnostics), or '' when it does not report them."""
        for _t, values in reversed(self.harness.statuses):
            if "builds" in values:
                return values["builds"]
        return ""

    def close(self) -> None:
        """Stop the node process and destroy the harness node."""
        from rcs_planner.ros.processes import stop_processes

        self.harness.close()
        stop_processes([self.proc], timeout=10.0)


def tail(path: Path, lines: int = 3) -> str:
    """The last ``lines`` lines of a log file, joined by slashes."""
    try:
        text = path.read_text().strip().splitlines()
    except OSError:
        return "no log"
    return " / ".join(text[-lines:]) if text else "no output"
