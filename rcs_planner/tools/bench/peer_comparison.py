"""Section 3 (``peers``): the peers of :mod:`rcs_planner.tools.bench.peers` on the same NLP from our best start."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rcs_planner.planning.planner import time_bounds
from rcs_planner.tools.bench.config import SAME_OPTIMUM_RTOL, SectionOutput
from rcs_planner.tools.bench.measure import Bench
from rcs_planner.tools.bench.peers import PeerProblem, PeerResult, solve_peer
from rcs_planner.tools.bench.stats import Timing, log, ms, ratio, table


@dataclass
class PeerRow:
    """The repeated runs of one peer on one N."""

    n: int
    name: str
    runs: list[PeerResult] = field(default_factory=list)

    @property
    def call(self) -> Timing:
        """Per-call time: build + solve for the peers that rebuild per call, solve only for slsqp_casadi
        (its CasADi functions could be built once)."""
        if self.name == "slsqp_casadi":
            return Timing([r.solve_time for r in self.runs])
        return Timing([r.total_time for r in self.runs])


def section_peers(bench: Bench) -> SectionOutput:
    """Section 3: the peers on the same NLP from our best start."""
    cfg = bench.cfg
    variants = [v for v in cfg.variants if v not in bench.unavailable]
    rows, summary = [], []
    warmed = False
    for n in cfg.peer_obstacles:
        ours = bench.ours(n)
        if ours is None:
            continue
        ours_v = {v: bench.ours(n, variant=v) for v in variants}
        problem = PeerProblem.from_scene(ours.scene, cfg.base_intervals, cfg.substeps, time_bounds(ours.scene))
        if not warmed:  # imports and first calls of each peer
            for name in cfg.peers:
                solve_peer(name, problem, ours.best_guess, cfg.peer_cap_s)
            warmed = True
        for name in cfg.peers:
            log(f"peers: {name}, N = {n}")
            row = PeerRow(n, name)
            for _ in range(cfg.peer_repeats):
                res = solve_peer(name, problem, ours.best_guess, cfg.peer_cap_s)
                row.runs.append(res)
                if not res.success or res.total_time > cfg.peer_slow_s:
                    break
            last = row.runs[-1]
            solved = sum(r.success for r in row.runs)
            rel = abs(last.T - ours.single_T) / ours.single_T if math.isfinite(last.T) else math.nan
            same = "yes" if rel <= SAME_OPTIMUM_RTOL and last.success else "no"
            call = row.call
            status = f"{solved}/{len(row.runs)} solved" if solved == len(row.runs) else \
                f"{last.status}: {last.message[:60]}"
            speed = []
            for r in ours_v.values():
                speed += [ratio(call.median, r.single.median) if r else "-",
                          ratio(call.median, r.cold.median) if r else "-"]
            rows.append([n, name, status, last.iterations, last.function_evaluations,
                         ms(float(np.median([r.build_time for r in row.runs])), 0),
                         ms(float(np.median([r.solve_time for r in row.runs])), 0), ms(call.median, 0),
                         f"{last.T:.4f}" if math.isfinite(last.T) else "-",
                         f"{rel:.1e}" if math.isfinite(rel) else "-", same, *speed])
            if n in (2, 10):
                for v, r in ours_v.items():
                    if r is not None:
                        summary.append([f"our speed-up over {name}, N = {n} ({v})",
                                        ratio(call.median, r.single.median), "", "", "",
                                        f"per solve; vs our cold multi-start {ratio(call.median, r.cold.median)}",
                                        "peers"])
    speed_header = []
    for v in variants:
        speed_header += [f"our speed-up per solve ({v})", f"our speed-up vs cold ({v})"]
    lines = [
        f"The same NLP ({cfg.base_intervals} intervals, {cfg.substeps} RK4 sub-steps, constraints at every "
        "sub-step, Simpson quadrature of the penalty) from the same start as our single-start solve (the best "
        "start of our multi-start), written independently in `rcs_planner/tools/bench/peers.py`:",
        "",
        "- `opti`: CasADi `Opti`, MX expressions, not expanded, multiple shooting with the knot states as "
        "variables, dg/dp by `casadi.jacobian` on MX; rebuilt on every call, so a call is build + solve "
        "(the solve includes CasADi's creation of the Ipopt instance). Same Ipopt options as ours.",
        "- `slsqp_fd`: scipy SLSQP on single shooting (variables T and the controls, states by RK4 "
        "simulation), gradients and Jacobians by scipy's forward differences of a vectorised numpy model "
        "(cost and constraints share cached simulations); the usual approach of Python MPC planners.",
        "- `slsqp_casadi`: the same single-shooting SLSQP with exact gradients and Jacobians from CasADi SX "
        "functions; their one-off construction is *build*, a call is the solve only.",
        "",
        f"One warm-up call of each peer, then up to {cfg.peer_repeats} runs, with a {cfg.peer_cap_s:g} s cap (a "
        f"run slower than {cfg.peer_slow_s:g} s is not repeated). *Per solve*: the peer's per-call median over "
        "our single-start median (with interpreted or compiled functions); *vs cold*: over our full cold "
        "multi-start plan (below 1x: our "
        f"multi-start costs more than their single solve). *Same optimum*: t_f within {SAME_OPTIMUM_RTOL:g} "
        "relative of ours. Times in ms; *evals*: objective evaluations (Ipopt) or model evaluations (SLSQP).",
        "",
        *table(["N", "peer", "status", "iterations", "evals", "build", "solve", "per call", "t_f [s]",
                "t_f rel. diff.", "same optimum", *speed_header], rows),
    ]
    return SectionOutput(lines, summary)
