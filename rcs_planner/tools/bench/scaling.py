"""Section 4 (``scaling``): solve time and iterations against N and the number of intervals, with exponents."""

from __future__ import annotations

from rcs_planner.tools.bench.config import SectionOutput
from rcs_planner.tools.bench.measure import Bench, OursResult, median_int
from rcs_planner.tools.bench.stats import exponent, ms, power_law, table


def _fits(xs: list[int], rs: list[OursResult]) -> dict[str, float]:
    return {
        "single": power_law(xs, [r.single.median for r in rs]),
        "cold": power_law(xs, [r.cold.median for r in rs]),
        "warm": power_law(xs, [r.warm.median for r in rs]),
        "iterations": power_law(xs, [r.single_iterations for r in rs]),
        "build": power_law(xs, [r.build_s for r in rs]),
    }


def _growth(fits: dict[str, float], var: str) -> str:
    return (f"the single-start solve time grows about as {var}^{exponent(fits['single'])}, the cold multi-start "
            f"plan as {var}^{exponent(fits['cold'])}, the warm re-solve as {var}^{exponent(fits['warm'])}, the "
            f"iterations as {var}^{exponent(fits['iterations'])} and the NLP build as "
            f"{var}^{exponent(fits['build'])}")


def section_scaling(bench: Bench) -> SectionOutput:
    """Section 4: solve time and iterations against N and against the number of intervals."""
    cfg = bench.cfg
    lines = ["Medians in ms (from section 1, and more runs of the same kind). Exponents are least-squares "
             "slopes on log-log axes."]
    summary = []
    for variant in bench.variants:
        ns = [n for n in cfg.obstacles if bench.ours(n, variant=variant) is not None]
        rs = [bench.ours(n, variant=variant) for n in ns]
        if len(rs) < 2:
            continue
        rows = [[r.n, ms(r.single.median), r.single_iterations, ms(r.cold.median), ms(r.warm.median),
                 median_int(r.warm_iterations), ms(r.build_s, 0)] for r in rs]
        fits = _fits(ns, rs)
        lines += ["", f"### Against the number of obstacles N ({cfg.base_intervals} intervals, {variant})", "",
                  *table(["N", "single start", "iterations", "cold multi-start", "warm", "warm iterations",
                          "build"], rows),
                  "", f"Observed over N = {ns[0]}..{ns[-1]}: {_growth(fits, 'N')}."]
        summary.append([f"growth with N ({variant})", "", "", "", "",
                        f"single solve ~ N^{exponent(fits['single'])}, warm ~ N^{exponent(fits['warm'])}",
                        "scaling"])
    n_k = cfg.scaling_obstacles
    ks = list(cfg.intervals)
    k_variant = "sqp" if "sqp" in bench.variants else bench.primary
    rk = [bench.ours(n_k, k, variant=k_variant) for k in ks]
    rk = [r for r in rk if r is not None]
    if rk:
        ks = [r.intervals for r in rk]
        rows_k = [[r.intervals, ms(r.single.median), r.single_iterations, ms(r.cold.median), ms(r.warm.median),
                   median_int(r.warm_iterations), ms(r.build_s, 0), f"{r.cold_T:.4f}"] for r in rk]
        fits_k = _fits(ks, rk)
        lines += ["", f"### Against the number of intervals K (N = {n_k}, {k_variant})", "",
                  *table(["K", "single start", "iterations", "cold multi-start", "warm", "warm iterations", "build",
                          "t_f [s]"], rows_k),
                  "", f"Observed over K = {ks[0]}..{ks[-1]}: {_growth(fits_k, 'K')}."]
        summary.append([f"growth with intervals K ({k_variant})", "", "", "", "",
                        f"single solve ~ K^{exponent(fits_k['single'])}, warm ~ K^{exponent(fits_k['warm'])}",
                        "scaling"])
    return SectionOutput(lines, summary)
