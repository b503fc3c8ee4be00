"""``make demo``: the planner node and the fake obstacle publisher over DDS, watched for a while.

Both executables start as separate processes on a private ROS domain. The fake publisher
plays a scenario (default ``multi_n3.yaml``), publishes the goal and a robot that follows
the latest plan open loop; the planner replans from the topics. This process listens,
prints one line per published plan (solve time, t_f, P_c, obstacles), and after about
``--duration`` seconds of replanning writes the latest plan to ``demo.png``, stops both
nodes with SIGINT (:func:`rcs_planner.ros.processes.stop_processes`) and exits 0 if plans
arrived and both nodes exited cleanly.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rcs_planner.planning.scene import Obstacle, Scene, load_scene, resolve_scenario, scenario_dir
from rcs_planner.ros.processes import (
    ClientNode,
    environment_variables,
    init_context,
    node_command,
    ros_environment,
    start_process,
    status_values,
    stop_processes,
)


def _config_file() -> Path:
    return scenario_dir().parent / "rcs_planner.yaml"


def _environment(home: str) -> dict[str, str]:
    """The environment of the demo's nodes: a private domain (``ROS_DOMAIN_ID`` if set), on this machine."""
    env = ros_environment(home)
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return env


def main(argv: list[str] | None = None) -> int:
    """Run the demonstration; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m rcs_planner.tools.demo", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="multi_n3.yaml")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds of replanning to watch")
    parser.add_argument("--timeout", type=float, default=120.0, help="longest wait for the first plan, s")
    parser.add_argument("--out", type=Path, default=Path("demo.png"))
    args = parser.parse_args(argv)
    scenario = resolve_scenario(args.scenario)
    scene = load_scene(scenario)
    home = tempfile.mkdtemp(prefix="rcs_demo_")
    env = _environment(home)
    # this process joins the nodes' domain with the same settings (its own folders stay the nodes')
    with environment_variables({k: env.get(k) for k in ("ROS_DOMAIN_ID", "ROS_HOME", "ROS_LOG_DIR",
                                                        "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION")}):
        return _watch(args, scenario, scene, env)


def _watch(args: argparse.Namespace, scenario: Path, scene: Scene, env: dict[str, str]) -> int:
    """Start the planner and the fake publisher, print their plans, stop them and draw the latest plan."""
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMsg
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from msg_adapters import obstacle_from_odometry, plan_arrays_from_path, stamp_to_seconds

    safe = scene.safe_distance
    planner_cmd = node_command("rcs_planner.ros.node", [
        "--params-file", str(_config_file()), "-p", f"safe_distance:={float(safe)}",
        "-p", f"max_speed:={float(scene.agent.max_speed)}",
        "-p", f"start:=[{scene.agent.start[0]:.6f}, {scene.agent.start[1]:.6f}]",
        "-p", f"risk.weight:={float(scene.risk.weight)}"])
    fake_cmd = node_command("rcs_planner.ros.fake_obstacles", ["-p", f"scenario:={scenario}"])
    print(f"demo: {scene.name} on ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}, watching {args.duration:g} s of replanning")
    procs = [start_process(cmd, env) for cmd in (planner_cmd, fake_cmd)]
    context = init_context()
    state = {"plans": 0, "first": None, "path": None, "obstacles": {}, "last_count": None}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name != "rcs_planner":
                continue
            values = status_values(status)
            count = values.get("published_plans")
            if count is None or count == state["last_count"] or values.get("status") is None:
                continue
            state["last_count"] = count
            if values.get("travel_time_s", "nan") == "nan":
                continue
            state["plans"] += 1
            if state["first"] is None:
                state["first"] = time.monotonic()
            print(f"plan {state['plans']:3d}: solve {float(values['solve_time_ms']):7.1f} ms, "
                  f"t_f {float(values['travel_time_s']):6.2f} s, P_c {float(values['collision_probability']):.3f}, "
                  f"obstacles {values['obstacles']}, {values['status']} ({values.get('trigger', '')})", flush=True)

    def on_path(msg: PathMsg) -> None:
        if msg.poses:
            state["path"] = msg

    def on_obstacle(msg: Odometry) -> None:
        try:
            ob, stamp = obstacle_from_odometry(msg, 0.1)
        except ValueError:
            return
        state["obstacles"][ob.id] = (ob, stamp)

    node = ClientNode(context, "rcs_demo_probe", on_plan=on_path, on_diagnostics=on_diagnostics,
                      plan_qos=QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                          durability=DurabilityPolicy.TRANSIENT_LOCAL),
                      diagnostics_qos=20, publishers=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.create_subscription(Odometry, "obstacles", on_obstacle,
                             QoSProfile(depth=20, reliability=ReliabilityPolicy.BEST_EFFORT))
    start = time.monotonic()
    try:
        while True:
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if state["first"] is None and now - start > args.timeout:
                break
            if state["first"] is not None and now - state["first"] >= args.duration:
                break
            if any(p.poll() is not None for p in procs):
                break
    except KeyboardInterrupt:
        pass
    finally:
        codes = stop_processes(procs)
        path, obstacles = state["path"], dict(state["obstacles"])
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    if state["plans"] == 0 or path is None:
        print(f"demo: no plan arrived (node exit codes {codes})", file=sys.stderr)
        return 1
    _draw(scene, path, obstacles, args.out, plan_arrays_from_path, stamp_to_seconds)
    print(f"demo: {state['plans']} plans; latest plan drawn in {args.out}; nodes exited with {codes} "
          "(None: stopped by force)")
    return 0 if all(c == 0 for c in codes) else 1


def _draw(scene, path, obstacles: dict, out: Path, plan_arrays_from_path, stamp_to_seconds) -> None:
    """Draw the latest plan with the obstacles, as estimated, propagated to the plan start."""
    from dataclasses import replace

    from rcs_planner.core.solver import Status
    from rcs_planner.planning.plan import Plan
    from rcs_planner.planning.risk import collision_probability, min_clearance
    from rcs_planner.tools.cli import plot_plan

    t, x, y, yaw = plan_arrays_from_path(path)
    t0 = stamp_to_seconds(path.header.stamp)
    obs: list[Obstacle] = [ob.propagated(t0 - stamp) for ob, stamp in obstacles.values()]
    radii = [scene.safe_distance_of(o) for o in obs]
    pc = collision_probability(t, np.column_stack([x, y]), obs, radii, samples=1000, seed=0) if obs else 0.0
    plan = Plan(status=Status.SOLVED, t=t, x=x, y=y, heading=yaw, speed=None, travel_time=float(t[-1]),
                min_clearance=min_clearance(t, np.column_stack([x, y]), obs, radii) if obs else math.inf,
                solve_time=0.0, iterations=0, starts=0, risk_cost=0.0, nominal_cost=float(t[-1]),
                sensitivity=np.zeros_like(t), collision_probability=pc)
    shown = replace(scene, name=f"{scene.name} (latest plan)", obstacles=tuple(obs),
                    agent=replace(scene.agent, start=(float(x[0]), float(y[0]))))
    plot_plan(shown, plan, out)


if __name__ == "__main__":
    sys.exit(main())
