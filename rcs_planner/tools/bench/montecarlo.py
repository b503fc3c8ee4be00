"""Section 5 (``montecarlo``): collision-probability throughput, vectorised against the plain loop."""

from __future__ import annotations

from rcs_planner.planning.risk import check_times, collision_probability, collision_probability_loop, sample_velocities
from rcs_planner.tools.bench.config import SectionOutput
from rcs_planner.tools.bench.measure import Bench
from rcs_planner.tools.bench.stats import Timing, log, ms, ratio, repeat, table, timed


def section_montecarlo(bench: Bench) -> SectionOutput:
    """Section 5: collision-probability throughput, vectorised against the plain loop."""
    cfg = bench.cfg
    rows, summary = [], []
    for n in cfg.mc_obstacles:
        r = bench.ours(n)
        if r is None:
            continue
        log(f"montecarlo: N = {n}")
        scene, plan = r.scene, r.cold_plan
        obstacles = list(scene.obstacles)
        radii = [scene.safe_distance_of(o) for o in obstacles]
        xy = plan.positions
        vel = sample_velocities(obstacles, cfg.mc_samples, scene.monte_carlo.seed)
        grid = check_times(plan.t, xy, obstacles, radii, vel).size
        work = cfg.mc_samples * len(obstacles) * grid
        vec_once = timed(collision_probability, plan.t, xy, obstacles, radii, velocities=vel)
        vec = Timing(repeat(vec_once, cfg.mc_repeats, 4 * cfg.mc_repeats, 0.2 * cfg.budget_s))
        sub = vel[: cfg.mc_loop_samples]
        grid_loop = check_times(plan.t, xy, obstacles, radii, sub).size
        work_loop = sub.shape[0] * len(obstacles) * grid_loop
        loop_once = timed(collision_probability_loop, plan.t, xy, obstacles, radii, velocities=sub)
        loop = Timing(repeat(loop_once, min(3, cfg.mc_repeats), cfg.mc_repeats, 0.5 * cfg.budget_s))
        same = collision_probability(plan.t, xy, obstacles, radii, velocities=sub) == \
            collision_probability_loop(plan.t, xy, obstacles, radii, velocities=sub)
        pc = collision_probability(plan.t, xy, obstacles, radii, velocities=vel)
        rate_vec, rate_loop = work / vec.median, work_loop / loop.median
        rows.append([n, grid, f"{pc:.3f}", cfg.mc_samples, ms(vec.median, 2), ms(vec.p95, 2), f"{rate_vec:.3g}",
                     sub.shape[0], ms(loop.median, 0), f"{rate_loop:.3g}", ratio(rate_vec, rate_loop),
                     "yes" if same else "no"])
        summary.append([f"P_c, {cfg.mc_samples} samples, N = {n}", ms(vec.median, 2), ms(vec.p95, 2), "", "",
                        f"vectorised, {rate_vec:.3g} checks/s, {ratio(rate_vec, rate_loop)} the loop", "montecarlo"])
    lines = [
        "P_c of the cold plan of section 1 (`risk.collision_probability`, vectorised numpy) against the plain "
        "Python reference (`risk.collision_probability_loop`) on the same drawn velocities. Throughput is "
        "samples x obstacles x check times per second, counted on the whole grid (both stop checking a sample "
        "at its first collision, so the work actually done is at most that). Times in ms.",
        "",
        *table(["N", "check times", "P_c", "samples", "vectorised median", "p95", "checks per s", "loop samples",
                "loop median", "loop checks per s", "speed-up", "same P_c"], rows),
    ]
    return SectionOutput(lines, summary)
