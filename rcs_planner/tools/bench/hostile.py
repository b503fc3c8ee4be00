"""Section 7 (``hostile``): the cloud pipeline at 5 000 points, and the node's largest ``/diagnostics`` gap per
hostile input."""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rcs_planner.planning.scene import Obstacle
from rcs_planner.tools.bench.config import LIMITS, BenchConfig, SectionOutput
from rcs_planner.tools.bench.dds import Harness, NodeProcess, node_unavailable, private_domain
from rcs_planner.tools.bench.measure import Bench
from rcs_planner.tools.bench.scenes import multi_scene
from rcs_planner.tools.bench.stats import Timing, log, ms, table, target_row


def cloud_of(n: int, stamp: float, seed: int = 0) -> Any:
    """A PointCloud2 of ``n`` obstacles scattered over 100 m x 100 m, moving slowly."""
    from msg_adapters import pointcloud_from_obstacles

    rng = np.random.default_rng(seed)
    pos = rng.uniform(-50.0, 50.0, (n, 2))
    vel = rng.normal(0.0, 0.3, (n, 2))
    obstacles = [Obstacle((float(p[0]), float(p[1])), (float(v[0]), float(v[1])), (0.05, 0.05), id=str(i))
                 for i, (p, v) in enumerate(zip(pos, vel))]
    return pointcloud_from_obstacles(obstacles, stamp, "map")


def measure_cloud_pipeline(points: int, repeats: int) -> dict[str, Timing]:
    """In process: a cloud of ``points`` points converted to columns, the 20 most relevant selected
    against a straight reference path, and those 20 made obstacles (what the node does per cloud)."""
    from msg_adapters import obstacle_columns_from_pointcloud
    from rcs_planner.planning.obstacles import reference_path, select_relevant_index

    msg = cloud_of(points, 100.0)
    t, xy = reference_path((0.0, 0.0), (30.0, 0.0), 1.0)
    conv, sel = [], []
    for _ in range(repeats):
        c = time.perf_counter()
        arrays, _stamp = obstacle_columns_from_pointcloud(msg, 0.05, "map")
        m = time.perf_counter()
        kept, _dropped = select_relevant_index(arrays, 1.0, 20, t, xy)
        arrays.take(kept).obstacles()
        e = time.perf_counter()
        conv.append(m - c)
        sel.append(e - m)
    return {"convert": Timing(conv), "select": Timing(sel), "total": Timing([a + b for a, b in zip(conv, sel)])}


def _hostile_cases(cfg: BenchConfig) -> list[tuple[str, Callable[[Harness], None]]]:
    """The hostile cases of the benchmark: (name, publish the case through the harness)."""
    from sensor_msgs.msg import PointField

    from msg_adapters import odometry_from_obstacle, pointcloud_from_obstacles

    def nonfinite(h: Harness) -> None:
        msg = odometry_from_obstacle(Obstacle((5.0, 5.0), (0.0, 0.0), (0.0, 0.1), id="nan"), time.time(), "map")
        msg.pose.pose.position.x = math.nan
        h.obstacles_pub.publish(msg)
        msg = odometry_from_obstacle(Obstacle((5.0, 5.0), (1e30, 0.0), (0.0, 0.1), id="fast"), time.time(), "map")
        h.obstacles_pub.publish(msg)

    def malformed(h: Harness) -> None:
        from sensor_msgs.msg import PointCloud2

        msg = PointCloud2()
        msg.header.frame_id = "map"
        msg.height, msg.width, msg.point_step, msg.row_step = 1, 1000, 16, 16000
        msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                      for i, n in enumerate(("x", "y", "vx", "vy"))]
        msg.data = bytes(100)  # truncated
        h.cloud_pub.publish(msg)

    def oversized(h: Harness) -> None:
        h.cloud_pub.publish(cloud_of(12_000, time.time(), 1))

    def large(h: Harness) -> None:
        h.cloud_pub.publish(cloud_of(5_000, time.time(), 2))

    def burst(h: Harness) -> None:
        now = time.time()
        for i in range(500):
            ob = Obstacle((float(i % 50), 60.0 + float(i // 50)), (0.0, 0.0), (0.0, 0.01), id=f"burst{i}")
            h.obstacles_pub.publish(odometry_from_obstacle(ob, now, "map"))

    def flood(h: Harness) -> None:
        ob = Obstacle((10.0, 40.0), (0.0, 0.0), (0.0, 0.05), id="flood")
        end = time.perf_counter() + cfg.hostile_flood_s
        nxt = time.perf_counter()
        while time.perf_counter() < end:
            if time.perf_counter() >= nxt:
                h.obstacles_pub.publish(odometry_from_obstacle(ob, time.time(), "map"))
                nxt += 1e-3
            h.executor.spin_once(timeout_sec=0.0)

    def stale(h: Harness) -> None:
        old = Obstacle((9.0, 0.5), (0.0, 0.0), (0.0, 0.05), id="old")
        h.obstacles_pub.publish(odometry_from_obstacle(old, time.time() - 3600.0, "map"))
        h.cloud_pub.publish(pointcloud_from_obstacles([old], time.time() + 3600.0, "map"))

    def goals(h: Harness) -> None:
        h.publish_goal((3e9, 0.0))
        h.publish_goal((900.0, 0.0))

    return [("non-finite and implausible values", nonfinite), ("truncated cloud", malformed),
            ("cloud of 12 000 points (rejected whole)", oversized), ("cloud of 5 000 points (planned)", large),
            ("burst of 500 tracks", burst), (f"flood: one track at 1 kHz for {cfg.hostile_flood_s:g} s", flood),
            ("stale and future stamps", stale), ("absurd goals (3e9 m, 900 m)", goals)]


def measure_hostile(cfg: BenchConfig, folder: Path) -> tuple[list[list[Any]], str]:
    """Each hostile case against one node process: the largest /diagnostics gap from the case's start to
    one second after it, whether the node stayed alive and planned again."""
    scene = multi_scene(2)
    rows: list[list[Any]] = []
    with private_domain(folder, 23) as (env, context):
        node = NodeProcess(cfg, "node_hostile", 20.0, context, env, folder, scene.agent.start,
                           ("-p", "max_travel_time_s:=600.0"))
        h = node.harness
        try:
            _t, error = node.start_planning(list(scene.obstacles), scene.agent.goal, "cloud")
            if error:
                return [], error
            for name, case in _hostile_cases(cfg):
                log(f"hostile: {name}")
                since = time.time()
                case(h)
                h.spin_for(1.0)
                gap = h.diagnostics_gap(since)
                before = len(h.plans)
                t_pub = h.publish_obstacles(list(scene.obstacles), "cloud")
                planned = h.spin_until(lambda before=before: len(h.plans) > before, 30.0)
                rows.append([name, ms(gap, 0), "yes" if node.proc.poll() is None else "no",
                             ms(h.plans[-1][0] - t_pub, 0) if planned else "no plan"])
                h.publish_goal(scene.agent.goal)
        finally:
            node.close()
    return rows, ""


def section_hostile(bench: Bench) -> SectionOutput:
    """Section 7: the cloud pipeline at 5 000 points, and the largest /diagnostics gap per hostile case."""
    cfg = bench.cfg
    log(f"hostile: cloud pipeline, {cfg.hostile_points} points")
    pipe = measure_cloud_pipeline(cfg.hostile_points, cfg.hostile_repeats)
    summary = [target_row(f"cloud of {cfg.hostile_points} points converted and selected", pipe["total"].median,
                          pipe["total"].p95, LIMITS["cloud"], "in process: PointCloud2 to columns, 20 most relevant "
                          "kept, made obstacles", "hostile")]
    lines = [
        f"In process: a PointCloud2 of {cfg.hostile_points} points (x, y, vx, vy, variances, radius, id) converted "
        "to columns (`msg_adapters.obstacle_columns_from_pointcloud`), the 20 most relevant to a straight "
        "reference path selected (`rcs_planner.planning.obstacles.select_relevant_index`, closest approach in "
        f"closed form, every obstacle and segment at once) and made obstacles; {pipe['total'].n} runs, ms.",
        "",
        *table(["step", "median", "p95"], [[k, ms(v.median, 2), ms(v.p95, 2)] for k, v in pipe.items()]),
    ]
    reason = node_unavailable()
    rows: list[list[Any]] = []
    if reason is None:
        folder = Path(tempfile.mkdtemp(prefix="rcs_bench_hostile_"))
        try:
            rows, reason = measure_hostile(cfg, folder)
            reason = reason or None
        except Exception as exc:  # report it and keep the other sections
            reason = f"{type(exc).__name__}: {exc}"
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    lines += ["", "### The largest /diagnostics gap per hostile case", ""]
    if reason is not None:
        lines.append(f"Not available: {reason}.")
        return SectionOutput(lines, summary)
    lines += [
        "One node process (its defaults, `max_travel_time_s:=600`, a 2-obstacle cloud and a goal), then each "
        "case in turn: the longest silence of `/diagnostics` (published at least every 0.25 s) from the case's "
        "start to one second after it (the rule: at most 500 ms), whether the process is alive, and the "
        "latency of the plan for the next valid cloud.",
        "",
        *table(["case", "largest diagnostics gap", "alive", "next valid cloud to plan"], rows),
    ]
    gaps = [float(r[1].replace(",", "")) for r in rows if r[1] != "-"]
    worst = max(gaps) * 1e-3 if gaps else math.nan
    summary.append(target_row("largest /diagnostics gap over the hostile cases", worst, worst, LIMITS["gap"],
                              f"{len(rows)} cases, node alive after {sum(r[2] == 'yes' for r in rows)}", "hostile"))
    return SectionOutput(lines, summary)
