"""Section 6 (``node``): ``rcs_planner.ros.node`` over DDS: latency, count cycling, parameter answers during a
solve, memory under churn."""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rcs_planner.planning.scene import Obstacle
from rcs_planner.tools.bench.config import LIMITS, BenchConfig, SectionOutput
from rcs_planner.tools.bench.dds import (
    NodeProcess,
    node_parameters,
    node_rate,
    node_unavailable,
    private_domain,
    proc_status,
)
from rcs_planner.tools.bench.measure import Bench
from rcs_planner.tools.bench.scenes import multi_scene
from rcs_planner.tools.bench.stats import Timing, log, ms, table, target_row


@dataclass
class NodeRun:
    """Latency rounds of one node process."""

    n: int
    #: ``odometry`` (one message per track) or ``cloud`` (one PointCloud2 with all obstacles)
    source: str
    #: publishing the changed set to receiving the next plan
    latency: Timing
    #: publishing the changed set to receiving the last plan it causes (the one with the whole set)
    complete: Timing
    first_plan_s: float
    #: the next plan's stamp minus the publish time (delivery and settle time)
    wait: Timing
    #: the planning time the node reported for the next plan
    planning: Timing
    #: the rest of the next plan's latency
    rest: Timing
    plans_per_round: list[int]
    lost_rounds: int
    vm_hwm_kib: int | None
    vm_rss_kib: int | None
    error: str = ""


@dataclass
class CycleRun:
    """Obstacle count cycling against one node process."""

    counts: list[int] = field(default_factory=list)
    #: publishing each update to receiving its plan, s (nan: no plan)
    latency: list[float] = field(default_factory=list)
    #: the obstacle count the node reported for that plan
    planned: list[int] = field(default_factory=list)
    builds_before: str = ""
    builds_after: str = ""
    error: str = ""


@dataclass
class ParameterRun:
    """Parameter gets sent while the node plans for many obstacles."""

    n: int = 0
    #: request to answer, s
    answers: list[float] = field(default_factory=list)
    #: rounds whose answer came before the plan being solved
    before_plan: int = 0
    rounds: int = 0
    #: the longest silence of /diagnostics over the run, s
    diagnostics_gap: float = math.nan
    #: planning time the node reported for the plans, s
    planning: list[float] = field(default_factory=list)
    error: str = ""


@dataclass
class ChurnRun:
    """Resident memory of one node process over many updates that churn count and uncertainty."""

    updates: int = 0
    #: (update index, VmRSS KiB) checkpoints
    rss: list[tuple[int, int]] = field(default_factory=list)
    vm_hwm_kib: int | None = None
    latency: list[float] = field(default_factory=list)
    lost: int = 0
    builds: str = ""
    error: str = ""


@dataclass
class NodeResults:
    """Everything the node section measured."""

    runs: list[NodeRun] = field(default_factory=list)
    cycle: CycleRun | None = None
    parameters: ParameterRun | None = None
    churn: ChurnRun | None = None
    info: dict[str, Any] = field(default_factory=dict)


def measure_node(cfg: BenchConfig, folder: Path) -> NodeResults:
    """Latency rounds against one node process per obstacle count and input, then the cycling, parameter
    and memory runs (see section 6)."""
    params = node_parameters()
    rate = node_rate(cfg, params)
    out = NodeResults(info={"rate_hz": rate, "parameters": params})
    with private_domain(folder, 17) as (env, context):
        out.info["domain_id"] = int(env["ROS_DOMAIN_ID"])
        for source in cfg.node_sources:
            for n in cfg.node_obstacles:
                log(f"node: N = {n}, {source}")
                out.runs.append(_node_rounds(cfg, n, rate, context, env, folder, source))
        log(f"node: count cycling 1 -> {cfg.cycle_max} -> 1")
        out.cycle = _cycle_run(cfg, rate, context, env, folder)
        log(f"node: parameter gets while planning N = {cfg.parameter_obstacles}")
        out.parameters = _parameter_run(cfg, rate, context, env, folder)
        log(f"node: memory over {cfg.churn_updates} churning updates")
        out.churn = _churn_run(cfg, rate, context, env, folder)
    return out


def _jittered(obstacles: list[Obstacle], rng: np.random.Generator, noise: float) -> list[Obstacle]:
    return [replace(o, position=(o.position[0] + 0.02 * float(rng.standard_normal()),
                                 o.position[1] + 0.02 * float(rng.standard_normal())),
                    velocity=(o.velocity[0] + noise * float(rng.standard_normal()),
                              o.velocity[1] + noise * float(rng.standard_normal())))
            for o in obstacles]


def _node_rounds(cfg: BenchConfig, n: int, rate: float, context: Any, env: dict, folder: Path,
                 source: str) -> NodeRun:
    scene = multi_scene(n)
    rng = np.random.default_rng(cfg.seed + 100 + n)
    node = NodeProcess(cfg, f"node_n{n}_{source}", rate, context, env, folder, scene.agent.start)
    harness = node.harness
    empty = NodeRun(n, source, Timing([]), Timing([]), math.nan, Timing([]), Timing([]), Timing([]), [], 0, None,
                    None)
    try:
        first, error = node.start_planning(_jittered(list(scene.obstacles), rng, cfg.velocity_noise),
                                           scene.agent.goal, source)
        if error:
            return replace(empty, error=error)
        harness.spin_for(0.2)
        latencies, complete, waits, planning, rest, counts = [], [], [], [], [], []
        lost = 0
        for k in range(cfg.node_warmup + cfg.node_rounds):
            harness.plans.clear()
            t_pub = harness.publish_obstacles(_jittered(list(scene.obstacles), rng, cfg.velocity_noise), source)
            if not harness.spin_until(lambda: len(harness.plans) > 0, 30.0):
                lost += 1
                continue
            node.await_quiet(t_pub, rate)
            if k < cfg.node_warmup:
                continue
            arrival, stamp = harness.plans[0]
            counts.append(len(harness.plans))
            latencies.append(arrival - t_pub)
            complete.append(harness.plans[-1][0] - t_pub)
            waits.append(stamp - t_pub)
            solve = harness.solve_ms.get(round(stamp * 1e6))
            if solve is not None:
                planning.append(solve * 1e-3)
                rest.append(arrival - stamp - solve * 1e-3)
        status = proc_status(node.proc.pid)
        return NodeRun(n, source, Timing(latencies), Timing(complete), first, Timing(waits), Timing(planning),
                       Timing(rest), counts, lost, status.get("VmHWM"), status.get("VmRSS"))
    finally:
        node.close()


def _cycle_run(cfg: BenchConfig, rate: float, context: Any, env: dict, folder: Path) -> CycleRun:
    """One update per obstacle count, 1 -> cycle_max -> 1, as one cloud each."""
    scene = multi_scene(cfg.cycle_max)
    rng = np.random.default_rng(cfg.seed + 7)
    run = CycleRun()
    node = NodeProcess(cfg, "node_cycle", rate, context, env, folder, scene.agent.start)
    harness = node.harness
    try:
        _first, run.error = node.start_planning(list(scene.obstacles[:1]), scene.agent.goal, "cloud")
        if run.error:
            return run
        node.await_quiet(harness.plans[0][0], rate)
        run.builds_before = node.builds()
        counts = list(range(2, cfg.cycle_max + 1)) + list(range(cfg.cycle_max - 1, 0, -1))
        for c in counts:
            harness.plans.clear()
            t_pub = harness.publish_obstacles(_jittered(list(scene.obstacles[:c]), rng, cfg.velocity_noise), "cloud")
            run.counts.append(c)
            if not harness.spin_until(lambda: len(harness.plans) > 0, 10.0):
                run.latency.append(math.nan)
                run.planned.append(-1)
                continue
            arrival, stamp = harness.plans[0]
            run.latency.append(arrival - t_pub)
            harness.spin_until(lambda stamp=stamp: round(stamp * 1e6) in harness.plan_obstacles, 2.0)
            run.planned.append(harness.plan_obstacles.get(round(stamp * 1e6), -1))
            node.await_quiet(t_pub, rate)
        harness.spin_for(0.1)
        run.builds_after = node.builds()
        return run
    finally:
        node.close()


def _parameter_run(cfg: BenchConfig, rate: float, context: Any, env: dict, folder: Path) -> ParameterRun:
    """Parameter gets sent while the node solves cold plans for ``parameter_obstacles`` obstacles (each round
    moves the goal, which makes the next plan a cold multi-start)."""
    from rcl_interfaces.srv import GetParameters

    scene = multi_scene(cfg.parameter_obstacles)
    run = ParameterRun(n=cfg.parameter_obstacles)
    node = NodeProcess(cfg, "node_parameters", rate, context, env, folder, scene.agent.start)
    harness = node.harness
    client = harness.node.create_client(GetParameters, "/rcs_planner/get_parameters")
    try:
        run.error = node.wait_up("cloud")
        if run.error:
            return run
        if not harness.spin_until(client.service_is_ready, 30.0):
            run.error = "the parameter service did not come up"
            return run
        _first, run.error = node.first_plan(list(scene.obstacles), scene.agent.goal, "cloud")
        if run.error:
            return run
        node.await_quiet(harness.plans[0][0], rate)
        since = time.time()
        goal_x, goal_y = scene.agent.goal
        for k in range(cfg.parameter_rounds):
            harness.plans.clear()
            mark = len(harness.statuses)
            harness.publish_goal((goal_x, goal_y + (0.5 if k % 2 == 0 else 0.0)))
            planning = harness.spin_until(lambda mark=mark: any(
                v.get("status") == "planning" for _t, v in harness.statuses[mark:]) or harness.plans, 10.0)
            if not planning or harness.plans:
                continue  # the plan came before the planning status was seen: no measurement
            c = time.perf_counter()
            future = client.call_async(GetParameters.Request(names=["max_speed", "max_obstacles"]))
            if not harness.spin_until(future.done, 10.0):
                run.answers.append(math.nan)
                continue
            run.answers.append(time.perf_counter() - c)
            run.rounds += 1
            run.before_plan += not harness.plans
            if harness.spin_until(lambda: len(harness.plans) > 0, 30.0):
                stamp = harness.plans[0][1]
                harness.spin_until(lambda stamp=stamp: round(stamp * 1e6) in harness.solve_ms, 2.0)
                if round(stamp * 1e6) in harness.solve_ms:
                    run.planning.append(harness.solve_ms[round(stamp * 1e6)] * 1e-3)
                node.await_quiet(harness.plans[0][0], rate)
        run.diagnostics_gap = harness.diagnostics_gap(since)
        return run
    finally:
        harness.node.destroy_client(client)
        node.close()


def _churn_run(cfg: BenchConfig, rate: float, context: Any, env: dict, folder: Path) -> ChurnRun:
    """``churn_updates`` clouds, each with a random count (1 to 20) and random certain velocity components."""
    scene = multi_scene(20)
    rng = np.random.default_rng(cfg.seed + 11)
    run = ChurnRun()
    node = NodeProcess(cfg, "node_churn", rate, context, env, folder, scene.agent.start)
    harness = node.harness
    try:
        _first, run.error = node.start_planning(list(scene.obstacles), scene.agent.goal, "cloud")
        if run.error:
            return run
        checkpoint = max(1, cfg.churn_updates // 10)
        for k in range(cfg.churn_updates):
            count = int(rng.integers(1, 21))
            chosen = [scene.obstacles[i] for i in sorted(rng.choice(20, count, replace=False))]
            # each component certain (0) or not (0.1); both 0 reads as "no covariance given" (the default)
            obstacles = [replace(o, velocity_variance=tuple(0.1 * float(rng.integers(0, 2)) for _ in range(2)))
                         for o in _jittered(chosen, rng, cfg.velocity_noise)]
            harness.plans.clear()
            t_pub = harness.publish_obstacles(obstacles, "cloud")
            if harness.spin_until(lambda: len(harness.plans) > 0, 10.0):
                run.latency.append(harness.plans[0][0] - t_pub)
            else:
                run.lost += 1
            run.updates += 1
            if (k + 1) % checkpoint == 0:
                rss = proc_status(node.proc.pid).get("VmRSS")
                if rss is not None:
                    run.rss.append((k + 1, rss))
        harness.spin_for(0.1)
        run.vm_hwm_kib = proc_status(node.proc.pid).get("VmHWM")
        run.builds = node.builds()
        return run
    finally:
        node.close()


def section_node(bench: Bench) -> SectionOutput:
    """Section 6: node latency, count cycling, parameter answers during a solve, memory under churn."""
    cfg = bench.cfg
    reason = node_unavailable()
    res = NodeResults()
    if reason is None:
        folder = Path(tempfile.mkdtemp(prefix="rcs_bench_"))
        try:
            res = measure_node(cfg, folder)
        except Exception as exc:  # report it and keep the other sections
            reason = f"{type(exc).__name__}: {exc}"
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    summary = []
    if reason is not None:
        for n in (2, 10):
            if n in cfg.node_obstacles:
                summary.append([f"node latency, N = {n}, p50", "-", "-", f"<= {LIMITS[f'node_{n}'] * 1e3:g}",
                                "not available", reason[:80], "node"])
        return SectionOutput([f"Not available: {reason}."], summary)
    rate = res.info["rate_hz"]
    params = res.info.get("parameters", {})

    def default(name: str, fallback: Any) -> Any:
        return params.get(name, (fallback, None))[0]

    rows = []
    for r in res.runs:
        where = "one Odometry per track" if r.source == "odometry" else "one PointCloud2"
        if r.error:
            rows.append([r.n, r.source, r.error] + [""] * 11)
            if r.n in (2, 10):
                summary.append([f"node latency, N = {r.n}, p50 ({r.source})", "-", "-",
                                f"<= {LIMITS[f'node_{r.n}'] * 1e3:g}", "not available", r.error[:80], "node"])
            continue
        counts = r.plans_per_round
        rows.append([r.n, r.source, ms(r.latency.median), ms(r.latency.p95), r.latency.n, ms(r.wait.median),
                     ms(r.wait.p95), ms(r.planning.median), ms(r.rest.median), ms(r.complete.median),
                     ms(r.complete.p95), f"{np.median(counts):.0f} / {max(counts)}" if counts else "-",
                     f"{r.lost_rounds}", ms(r.first_plan_s, 0)])
        if r.n in (2, 10):
            limit = LIMITS[f"node_{r.n}"]
            met = r.latency.median <= limit and r.latency.p95 <= 2.0 * r.latency.median
            summary.append(target_row(f"node latency, N = {r.n}, p50 ({r.source})", r.latency.median,
                                      r.latency.p95, limit,
                                      f"{where} to the next plan over DDS, p95 <= 2 p50 too; wait p50 "
                                      f"{ms(r.wait.median)}, planning p50 {ms(r.planning.median)}", "node", met=met))
    lines = [
        "`python -m rcs_planner.ros.node` in a subprocess per run, on a private ROS domain limited to localhost, "
        f"with `replan_rate_hz:={rate:g}` (the highest it accepts, so that the rate cap does not add to the "
        "latency), the `start` parameter, `obstacle_timeout_s` raised (no track expires between rounds) and "
        f"otherwise its defaults: {default('max_obstacles', '?')} obstacle slots built at start-up, compiled "
        f"functions (`solver.codegen`), warm-started real-time re-solves on a planning thread, up to "
        f"{default('multistart.max_starts', '?')} starts when cold, a {default('monte_carlo.samples', '?')}-sample "
        f"P_c of every plan, {default('intervals', '?')} intervals. The benchmark process (rclpy, "
        "`SingleThreadedExecutor`, own context) waits for the node's `ready` status, publishes the goal on "
        "`goal_pose`, then per round the changed obstacle set (positions jittered by 2 cm, velocities perturbed by "
        f"N(0, {cfg.velocity_noise}^2) m/s), as one `obstacles` Odometry per track (*odometry*) or as one "
        "`obstacles_cloud` PointCloud2 (*cloud*), and receives `plan` (nav_msgs/Path, reliable, transient "
        f"local); {cfg.node_warmup} warm-up rounds, then {cfg.node_rounds} rounds, each ending when no plan came "
        "for a while.",
        "",
        "*Next plan*: publishing the set to receiving the next plan. *Wait*: that plan's header stamp (the "
        "node's clock when it starts planning) minus the publish time: DDS delivery, the callback storing the "
        "data, and the settle time: a cloud snapshot plans at once, track messages wait `replan.settle_s` = "
        f"{default('replan.settle_s', '?')} s after the last one for the rest of the update. *Planning*: the "
        "solve time the node reports for it on `/diagnostics`; *rest*: the remainder (the path and trajectory "
        "messages, DDS; the P_c follows with the markers and diagnostics). *Whole set*: to the last plan the set "
        "causes (*plans per update*, median / largest). Times in ms.",
        "",
        *table(["N", "input", "next plan p50", "p95", "rounds", "wait p50", "wait p95", "planning p50",
                "rest p50", "whole set p50", "whole set p95", "plans per update", "lost", "first plan (cold)"],
               rows),
    ]

    cyc = res.cycle
    lines += ["", "### Obstacle count cycling", ""]
    if cyc is None or cyc.error:
        lines.append(f"Not available: {cyc.error if cyc else 'not run'}.")
    else:
        lat = np.array(cyc.latency, float)
        finite = lat[np.isfinite(lat)]
        worst = float(np.max(finite)) if finite.size else math.nan
        right = sum(c == p for c, p in zip(cyc.counts, cyc.planned))
        within = int(np.sum(finite <= LIMITS["cycle"]))
        lines += [
            f"One node; after a first plan with 1 obstacle, one cloud per count 2, 3, ..., {cfg.cycle_max}, "
            f"..., 2, 1 ({len(cyc.counts)} updates), each after the previous plan: every count plans in the same "
            "problem (inactive slots), nothing is built.",
            "",
            *table(["updates", "plans", "with the update's count", "p50", "p95", "largest", "within 100 ms",
                    "problem builds (before / after)"],
                   [[len(cyc.counts), int(finite.size), right, ms(float(np.median(finite)) if finite.size else
                                                                  math.nan), ms(float(np.percentile(finite, 95))
                                                                                if finite.size else math.nan),
                     ms(worst), f"{within} / {len(cyc.counts)}",
                     f"{cyc.builds_before or '-'} / {cyc.builds_after or '-'}"]]),
            "",
            "Per update (count: latency ms): " + ", ".join(f"{c}: {ms(t, 0)}" for c, t in zip(cyc.counts,
                                                                                                cyc.latency)) + ".",
        ]
        summary.append(target_row(f"count cycling 1 -> {cfg.cycle_max} -> 1, slowest plan", worst,
                                  float(np.percentile(finite, 95)) if finite.size else math.nan, LIMITS["cycle"],
                                  f"one cloud per count; {within} of {len(cyc.counts)} within 100 ms, builds "
                                  f"{cyc.builds_before or '-'} -> {cyc.builds_after or '-'}", "node",
                                  met=within == len(cyc.counts) and finite.size == len(cyc.counts)))

    par = res.parameters
    lines += ["", "### Parameter answers during a solve", ""]
    if par is None or par.error:
        lines.append(f"Not available: {par.error if par else 'not run'}.")
    else:
        ans = Timing([a for a in par.answers if math.isfinite(a)])
        plan_t = Timing(par.planning)
        lines += [
            f"One node with {par.n} obstacles (one cloud). Each round moves the goal (which makes the next plan "
            "a cold multi-start), waits for the node's `planning` status and sends `GetParameters` on "
            "`/rcs_planner/get_parameters`; *before the plan*: answers that arrived before the plan being "
            "solved; *diagnostics gap*: the longest silence of `/diagnostics` over the run (its heartbeat is "
            "1 s).",
            "",
            *table(["rounds", "answers", "before the plan", "answer p50", "answer p95", "answer largest",
                    "plan solve p50", "diagnostics gap"],
                   [[cfg.parameter_rounds, ans.n, par.before_plan, ms(ans.median), ms(ans.p95),
                     ms(max(ans.values) if ans.values else math.nan), ms(plan_t.median),
                     ms(par.diagnostics_gap, 0)]]),
        ]
        largest = max(ans.values) if ans.values else math.nan
        summary.append(target_row(f"parameter get while solving N = {par.n}, largest", largest, ans.p95,
                                  LIMITS["parameter"], f"{par.before_plan} of {ans.n} answered before the plan; "
                                  f"plan solve p50 {ms(plan_t.median)}", "node",
                                  met=math.isfinite(largest) and largest <= LIMITS["parameter"]))

    ch = res.churn
    lines += ["", "### Memory under churn", ""]
    if ch is None or ch.error:
        lines.append(f"Not available: {ch.error if ch else 'not run'}.")
    else:
        first_rss = ch.rss[0][1] / 1024 if ch.rss else math.nan
        last_rss = ch.rss[-1][1] / 1024 if ch.rss else math.nan
        peak = ch.vm_hwm_kib / 1024 if ch.vm_hwm_kib else math.nan
        growth = last_rss / first_rss - 1.0 if ch.rss else math.nan
        lat = Timing(ch.latency)
        lines += [
            f"One node, {ch.updates} clouds back to back (each after the previous plan), each with a random "
            "count of 1 to 20 of the N = 20 layout and each velocity component certain (variance 0) or not at "
            "random. Resident memory (`VmRSS`) every "
            f"{max(1, cfg.churn_updates // 10)} updates and the peak (`VmHWM`), MiB.",
            "",
            *table(["updates", "plans", "lost", "latency p50", "latency p95", "VmRSS first checkpoint",
                    "VmRSS last", "growth", "VmHWM", "problem builds"],
                   [[ch.updates, lat.n, ch.lost, ms(lat.median), ms(lat.p95), f"{first_rss:.0f}", f"{last_rss:.0f}",
                     f"{100 * growth:+.1f} %", f"{peak:.0f}", ch.builds or "-"]]),
            "",
            "Checkpoints (update: VmRSS MiB): " + ", ".join(f"{k}: {v / 1024:.0f}" for k, v in ch.rss) + ".",
        ]
        summary.append([f"node peak RSS, 20 slots, {ch.updates} churning updates [MiB]", f"{peak:.0f}", "",
                        f"<= {LIMITS['rss']:g}", "met" if peak <= LIMITS["rss"] and abs(growth) <= 0.10 else
                        "not met", f"VmHWM; VmRSS {first_rss:.0f} -> {last_rss:.0f} ({100 * growth:+.1f} %, "
                        "target within 10 %)", "node"])
    return SectionOutput(lines, summary)
