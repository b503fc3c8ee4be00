"""Section 1 (``ours``): build, cold multi-start plan, single best start and warm re-solve per N and variant."""

from __future__ import annotations

from rcs_planner.planning.planner import REAL_TIME_FEASIBILITY_TOL, REAL_TIME_TOL
from rcs_planner.tools.bench.config import LIMITS, VARIANT_TITLES, SectionOutput
from rcs_planner.tools.bench.measure import Bench, median_int
from rcs_planner.tools.bench.stats import ms, table, target_row


def section_ours(bench: Bench) -> SectionOutput:
    """Section 1: build, cold multi-start, single best start, warm re-solve per N and variant."""
    cfg = bench.cfg
    out = [
        f"A `ScenePlanner` with {cfg.base_intervals} intervals, {cfg.substeps} RK4 sub-steps, up to "
        f"{cfg.max_starts} starts (the `rcs-plan` and node defaults), Monte Carlo check off (section 5); the SQP "
        "problems have 20 obstacle slots (the node's `max_obstacles`), the Ipopt ones are exact-size. Times are "
        "wall times in ms. *Build*: the one-off construction of the problem (and its Ipopt instance); *compile*: "
        "waiting for the compiled functions after that (a background C build, about a second per structure, "
        "cached on disk); *first cold*: the first plan after them; *cold*: repeated cold multi-start plans with "
        "everything built, the starts one after the other (the SQP solver takes each start to a step tolerance "
        "of 1e-4 and then polishes the best one to 1e-8).",
        "",
        "*Starts*: each start alone as the cold plan solves it, and how many solved. *Single start*: a full "
        "solve (1e-8) from the best start, as `solver.solve`. *Warm*: `planner.plan(new_scene, "
        f"warm_start=prev, shift={cfg.dt})` on a sequence of scenes {cfg.dt} s apart (obstacles moved along their "
        f"velocity, velocity perturbed by N(0, {cfg.velocity_noise}^2) m/s per component, start = the previous "
        f"plan at {cfg.dt} s), each from the previous plan, at the node's real-time tolerances for the SQP solver "
        f"(step {REAL_TIME_TOL:g}, violation {REAL_TIME_FEASIBILITY_TOL:g} m); *first warm* (Ipopt) builds the "
        "warm-start instance. *Fallbacks / failures*: warm solves that fell back to a cold multi-start / did not "
        "solve; *warm violation*: the largest constraint violation of a warm plan, m.",
    ]
    summary: list[list[str]] = []
    for variant in cfg.variants:
        out += ["", f"### {VARIANT_TITLES[variant]}", ""]
        if variant in bench.unavailable:
            out.append(f"Not available: {bench.unavailable[variant]}.")
            continue
        rows, rows_w = [], []
        if variant == "ipopt":
            out += [f"Measured for N in {{{', '.join(map(str, bench.obstacles_of(variant)))}}} only: a cold plan "
                    "takes seconds at N = 20.", ""]
        for n in bench.obstacles_of(variant):
            r = bench.ours(n, variant=variant)
            if r is None:
                out.append(f"Not available: {bench.unavailable.get(variant, 'not measured')}.")
                break
            it = sorted(s.iterations for s in r.starts)
            row = [n, ms(r.build_s, 0)]
            if variant == "sqp_compiled":
                row.append(ms(r.compile_s, 0))
            row += [ms(r.first_cold_s, 0), ms(r.cold.median), ms(r.cold.p95), r.cold.n,
                    f"{len(r.starts)} ({sum(s.status == 'solved' for s in r.starts)} solved)",
                    f"{sum(it)} ({it[0]}-{it[-1]})" if it else "-", ms(sum(s.seconds for s in r.starts)),
                    ms(r.guesses.median), f"{r.cold_T:.4f}"]
            rows.append(row)
            rel = abs(r.single_T - r.cold_T) / r.cold_T
            rows_w.append([n, r.best_index, ms(r.single.median), ms(r.single.p95), r.single.n, r.single_iterations,
                           f"{rel:.1e}", ms(r.first_warm_s, 1), ms(r.warm.median), ms(r.warm.p95), r.warm.n,
                           median_int(r.warm_iterations), f"{r.warm_fallbacks} / {r.warm_failures}",
                           f"{r.warm_violation:.1e}"])
        if rows:
            header = ["N", "build"] + (["compile"] if variant == "sqp_compiled" else []) + [
                "first cold", "cold median", "cold p95", "runs", "starts", "iterations (all starts)",
                "sum of starts alone", "guesses", "t_f [s]"]
            out += [*table(header, rows), "",
                    *table(["N", "best start", "single median", "single p95", "runs", "iterations",
                            "t_f rel. diff. to cold", "first warm", "warm median", "warm p95", "runs",
                            "warm iterations", "fallbacks / failures", "warm violation"], rows_w)]
        for n in (2, 10, 20):
            r = bench.ours(n, variant=variant) if n in bench.obstacles_of(variant) else None
            if r is None:
                continue
            summary.append(target_row(f"warm re-solve, N = {n} ({variant})", r.warm.median, r.warm.p95,
                                      LIMITS[f"warm_{n}"], "in process, real-time tolerances"
                                      if variant != "ipopt" else "in process", "ours"))
            solved = sum(s.status == "solved" for s in r.starts)
            cold_met = r.cold.median <= LIMITS[f"cold_{n}"] and r.all_starts_solved
            summary.append(target_row(f"cold plan with multi-start, N = {n} ({variant})", r.cold.median,
                                      r.cold.p95, LIMITS[f"cold_{n}"], f"in process, NLP built; {solved} of "
                                      f"{len(r.starts)} starts solved", "ours", met=cold_met))
    return SectionOutput(out, summary)
