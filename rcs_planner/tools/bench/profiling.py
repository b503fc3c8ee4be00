"""Section 9 (``profile``): cProfile of a cold plan and a warm re-solve, and the solvers' timing splits."""

from __future__ import annotations

import cProfile
import io
import pstats
from pathlib import Path
from typing import Any

import numpy as np

from rcs_planner.tools.bench.config import SectionOutput
from rcs_planner.tools.bench.measure import Bench, warm_step
from rcs_planner.tools.bench.stats import log, ms, table


def _profile_table(prof: cProfile.Profile, top: int) -> tuple[list[list[Any]], str]:
    stats = pstats.Stats(prof)
    entries = []
    for (filename, line, func), (_cc, nc, tt, ct, _callers) in stats.stats.items():
        parts = Path(filename).parts
        if "rcs_planner" in parts:
            where = "/".join(parts[parts.index("rcs_planner"):])
        elif "site-packages" in parts:
            where = "/".join(parts[parts.index("site-packages") + 1:])
        else:
            where = Path(filename).name
        entries.append((ct, tt, nc, f"{where}:{line}({func})" if line else func))
    entries.sort(key=lambda e: -e[0])
    rows = [[f"{ct * 1e3:.1f}", f"{tt * 1e3:.1f}", nc, f"`{name}`"] for ct, tt, nc, name in entries[:top]]
    text = io.StringIO()
    text.write(f"{'cumulative ms':>14} {'own ms':>10} {'calls':>7}  function\n")
    for ct, tt, nc, name in entries[:top]:
        text.write(f"{ct * 1e3:14.1f} {tt * 1e3:10.1f} {nc:7d}  {name}\n")
    return rows, text.getvalue()


def _split_rows(split: dict | None) -> list[list[Any]]:
    if not split:
        return [["not available", "", "", ""]]
    total = split["total"]
    rows = []
    if split.get("kind") == "sqp":
        parts = (("linearize", "linearise: derivatives, condensing, convexified Hessian"),
                 ("qp", "QPs (DAQP) and their checks"), ("values", "trial points: rollout and values"),
                 ("rest", "the rest: result, sensitivities, bookkeeping"))
    else:
        parts = (("nlp_f", "nlp_f (objective)"), ("nlp_g", "nlp_g (constraints)"),
                 ("nlp_grad_f", "nlp_grad_f (gradient)"), ("nlp_jac_g", "nlp_jac_g (Jacobian)"),
                 ("nlp_hess_l", "nlp_hess_l (Hessian of the Lagrangian)"),
                 ("ipopt_rest", "Ipopt itself (linear algebra, line search) and call overhead"))
    for key, label in parts:
        value = split[key]
        rows.append([label, ms(value, 2), f"{100 * value / total:.0f} %" if total > 0 else "-",
                     split.get(f"n_{key}", "")])
    rows.append(["total (wall time of the solver call)", ms(total, 2), "100 %", split["iterations"]])
    if split.get("kind") == "sqp":
        rows.append(["inequality rows / most in one QP", f"{split['rows']} / {split['qp_rows']}", "", ""])
    return rows


def section_profile(bench: Bench, echo: bool = False) -> SectionOutput:
    """Section 9: cProfile of a cold plan and a warm re-solve, and the solvers' timing splits."""
    cfg = bench.cfg
    n = cfg.profile_obstacles
    variant = "sqp" if "sqp" in bench.variants else bench.primary
    r = bench.ours(n, variant=variant)
    if r is None:
        return SectionOutput([f"Not available: {bench.unavailable.get(variant, 'unknown')}."])
    planner = bench.planner(cfg.base_intervals, variant)
    scene = r.scene
    log(f"profile: N = {n}")
    prof_cold = cProfile.Profile()
    prof_cold.enable()
    cold = planner.plan(scene)
    prof_cold.disable()
    nxt = warm_step(scene, cold, cfg.dt, [o.velocity for o in scene.obstacles], cfg.velocity_noise,
                    np.random.default_rng(cfg.seed))
    planner.plan(nxt, warm_start=cold, shift=cfg.dt)  # one more warm-up
    prof_warm = cProfile.Profile()
    prof_warm.enable()
    warm = planner.plan(nxt, warm_start=cold, shift=cfg.dt)
    prof_warm.disable()
    rows_cold, text_cold = _profile_table(prof_cold, 15)
    rows_warm, text_warm = _profile_table(prof_warm, 12)
    splits: list[str] = []
    echoed: list[str] = []
    for v in bench.variants:
        for m in sorted(({2} & bench.measured(v)) | ({n} & set(bench.obstacles_of(v)))):
            rm = bench.ours(m, variant=v)
            if rm is None:
                continue
            for label, split in ((f"single-start solve, {rm.single_iterations} iterations", rm.split_single),
                                 ("warm re-solve", rm.split_warm)):
                title = f"N = {m}, {v}: {label}"
                splits += [f"#### {title}", "", *table(["part", "ms", "share", "calls (total: iterations)"],
                                                        _split_rows(split)), ""]
                echoed += [f"split, {title}:"] + ["  " + " | ".join(str(c) for c in row)
                                                  for row in _split_rows(split)]
    if echo:
        print(f"cProfile, cold plan, N = {n} ({cold.solve_time * 1e3:.0f} ms):\n{text_cold}")
        print(f"cProfile, warm re-solve, N = {n} ({warm.solve_time * 1e3:.1f} ms):\n{text_warm}")
        print("\n".join(echoed) + "\n")
    summary = []
    for v in ("sqp_compiled", "ipopt"):
        rm = bench.ours(n, variant=v) if n in bench.obstacles_of(v) and v in bench.variants else None
        split = rm.split_warm if rm is not None else None
        if split and split["total"] > 0:
            if split["kind"] == "sqp":
                how = (f"linearise {100 * split['linearize'] / split['total']:.0f} %, QPs "
                       f"{100 * split['qp'] / split['total']:.0f} %, {split['iterations']} iterations")
            else:
                how = (f"Hessian {100 * split['nlp_hess_l'] / split['total']:.0f} %, Ipopt itself "
                       f"{100 * split['ipopt_rest'] / split['total']:.0f} %")
            summary.append([f"warm re-solve split, N = {n} ({v})", ms(split["total"]), "", "", "", how, "profile"])
    lines = [
        f"`rcs-bench --profile` prints these. cProfile of one cold multi-start plan ({cold.solve_time * 1e3:.0f} "
        f"ms under the profiler) and one warm re-solve ({warm.solve_time * 1e3:.1f} ms) for N = {n} with the "
        f"{variant} variant; the top entries by cumulative time (ms):",
        "",
        "Cold plan:",
        "",
        *table(["cumulative", "own", "calls", "function"], rows_cold),
        "",
        "Warm re-solve:",
        "",
        *table(["cumulative", "own", "calls", "function"], rows_warm),
        "",
        "### Timing splits",
        "",
        "The SQP solver's own split (`Result.timing`) and, for Ipopt, the instance's `stats()` after the solve "
        "(`t_wall_nlp_*` and the call counts) of section 1; *Ipopt itself* is the solver call's wall time minus "
        "the function evaluations.",
        "",
        *splits,
    ]
    return SectionOutput(lines, summary)
