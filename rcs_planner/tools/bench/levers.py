"""Section 2 (``levers``): what was tried to make the solve fast, measured side by side, kept or dropped.

Fatrop and Ipopt on a stage-ordered NLP (:func:`stage_ordered_nlp`), CasADi's ``sqpmethod``, SQP
real-time iterations, row screening, the QP solvers on recorded QPs, Ipopt options and compiled
functions.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import sys
import time
from dataclasses import dataclass, replace
from typing import Any, Iterator

import casadi as ca
import numpy as np

from rcs_planner.planning.guesses import initial_guesses, shifted_guess
from rcs_planner.planning.planner import (
    REAL_TIME_FEASIBILITY_TOL,
    REAL_TIME_TOL,
    ScenePlanner,
    time_bounds,
)
from rcs_planner.tools.bench.config import SectionOutput
from rcs_planner.tools.bench.measure import Bench, stop_build, warm_sequence, warm_step
from rcs_planner.tools.bench.stats import log, ms, ratio, repeat, table, timed
from rcs_planner.tools.experiments.common import span


@dataclass
class StageOrderedNlp:
    """An Ipopt problem's multiple-shooting NLP in stage order, the form Fatrop's structure detection reads.

    Stage k holds the state (z_k, T_k) and the controls u_k: the free final time is a state
    of every stage with T_{k+1} = T_k. Per stage, the dynamics rows come first, then the path
    rows of the stage (at k = 0 the initial condition and the path rows at t = 0); the terminal
    rows close the last stage.
    """

    nlp: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    #: per constraint row, whether it is an equality (Fatrop's ``equality`` option)
    equality: list[bool]
    nz: int
    nu: int
    intervals: int

    def pack(self, T: float, Z: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The decision vector of final time ``T``, states ``Z`` (N + 1, nz) and controls ``U`` (N, nu)."""
        parts = []
        for k in range(self.intervals + 1):
            parts += [Z[k], [T]] + ([U[k]] if k < self.intervals else [])
        return np.concatenate([np.asarray(p, float).ravel() for p in parts])

    def final_time(self, x: np.ndarray) -> float:
        """T of a decision vector."""
        return float(np.asarray(x).ravel()[self.nz])


def stage_ordered_nlp(solver: Any, time_bounds_: tuple[float, float]) -> StageOrderedNlp:
    """The NLP of an Ipopt :class:`~rcs_planner.core.solver.RcsSolver` (multiple shooting) in stage order."""
    from rcs_planner.core.transcription import path_rows

    model, tr, pf, ocp = solver.model, solver.transcription, solver.problem, solver.ocp
    N, nz, nu = tr.intervals, model.nz, pf.nu
    layout = solver.layout
    P = ca.SX.sym("P", layout.size)
    d, p0 = P[: pf.nd], P[pf.nd: pf.nd + pf.np_]
    alpha, qw = P[pf.nd + pf.np_], P[pf.nd + pf.np_ + 1: layout.members_start]
    members = P[layout.members_start:]
    interval = tr._interval_function(model)
    xlb, xub = ocp.bounds("state")
    ulb, uub = ocp.bounds("control")
    lo, hi = time_bounds_
    zlb = np.concatenate([xlb, np.full(model.n_sens, -np.inf), [lo]])
    zub = np.concatenate([xub, np.full(model.n_sens, np.inf), [hi]])
    w, lbx, ubx, g, lbg, ubg = [], [], [], [], [], []

    def rows(expr: ca.SX, low: float, high: float) -> None:
        g.append(expr)
        lbg.extend([low] * expr.numel())
        ubg.extend([high] * expr.numel())

    X = ca.SX.sym("X_0", nz + 1)
    w.append(X)
    lbx.append(zlb)
    ubx.append(zub)
    cost = ca.SX(0)
    for k in range(N):
        u = ca.SX.sym(f"U_{k}", nu)
        w.append(u)
        lbx.append(ulb)
        ubx.append(uub)
        z, T = X[:nz], X[nz]
        h = T / N
        z_end, q_nominal, q_penalty, _defects, g_points = interval(z, u, ca.SX(0, 1), k * h, h, p0, d, alpha, qw,
                                                                   members)
        cost = cost + q_nominal + q_penalty
        nxt = ca.SX.sym(f"X_{k + 1}", nz + 1)
        rows(nxt - ca.vertcat(z_end, T), 0.0, 0.0)
        if k == 0:
            rows(z - model.augment_initial(pf.x0(d)), 0.0, 0.0)
            rows(path_rows(model, z, p0, 0.0, d, members), -np.inf, 0.0)
        rows(g_points, -np.inf, 0.0)
        X = nxt
        w.append(X)
        lbx.append(zlb)
        ubx.append(zub)
    zN, TN = X[:nz], X[nz]
    rows(pf.psi(zN[: pf.nx], TN, d), 0.0, 0.0)
    cost = cost + pf.phi(zN[: pf.nx], TN, d)
    nlp = {"x": ca.vertcat(*w), "p": P, "f": cost, "g": ca.vertcat(*g)}
    lbg_a, ubg_a = np.array(lbg, float), np.array(ubg, float)
    return StageOrderedNlp(nlp, np.concatenate(lbx), np.concatenate(ubx), lbg_a, ubg_a,
                           [bool(a == b) for a, b in zip(lbg_a, ubg_a)], nz, nu, N)


def fatrop_solver(stage: StageOrderedNlp, tol: float = 1e-8, max_iter: int = 500) -> ca.Function:
    """Fatrop on a stage-ordered NLP (structure detection from the sparsity, equality flags)."""
    opts = {"structure_detection": "auto", "equality": stage.equality, "expand": True, "print_time": False,
            "fatrop": {"print_level": 0, "tol": tol, "max_iter": max_iter, "mu_init": 0.1}}
    return ca.nlpsol("fatrop_stage_ordered", "fatrop", stage.nlp, opts)


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Standard output of this process, C libraries included (qpOASES prints a banner), discarded."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _qp_solvers() -> list[str]:
    return [name for name in ("daqp", "qpoases", "qrqp", "osqp", "hpipm", "proxqp", "piqp", "highs")
            if ca.has_conic(name)]


@contextlib.contextmanager
def _recording_qps(store: list[tuple]) -> Iterator[None]:
    """Record the dense QPs the SQP solver solves (H, g, A, lba, uba, lbx, ubx) while active."""
    from rcs_planner.core import sqp as sqp_module

    original = sqp_module._Instance._dense_qp

    def recorded(self, H, g, A, lba, uba, lbx, ubx):
        store.append(tuple(np.array(a, float, copy=True) for a in (H, g, A, lba, uba, lbx, ubx)))
        return original(self, H, g, A, lba, uba, lbx, ubx)

    sqp_module._Instance._dense_qp = recorded
    try:
        yield
    finally:
        sqp_module._Instance._dense_qp = original


def _qp_lever(qps: list[tuple], repeats: int) -> list[list[Any]]:
    """Each available conic plugin on the recorded QPs: median ms per QP and agreement with DAQP."""
    rows = []
    reference: list[np.ndarray | None] = []
    for name in _qp_solvers():
        times, errors, failures = [], [], 0
        for i, (H, g, A, lba, uba, lbx, ubx) in enumerate(qps):
            n, m = H.shape[0], A.shape[0]
            opts: dict[str, Any] = {"error_on_fail": False}
            if name == "qpoases":
                opts["printLevel"] = "none"
            elif name in ("qrqp",):
                opts["print_iter"] = False
                opts["print_header"] = False
            elif name == "osqp":
                opts["osqp"] = {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000}
            elif name == "highs":
                opts["highs"] = {"output_flag": False}
            elif name == "hpipm":  # the dense QP as one stage of states
                opts.update({"N": 0, "nx": [n], "nu": [0], "ng": [m]})
            try:
                with _quiet_stdout():
                    qp = ca.conic("lever_qp", name, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)},
                                  opts)
            except RuntimeError:
                failures += 1
                continue
            args = {"h": H, "g": g, "a": A, "lba": lba, "uba": uba, "lbx": lbx, "ubx": ubx}

            def once(qp: ca.Function = qp, args: dict = args) -> float:
                c = time.perf_counter()
                qp(**args)
                return time.perf_counter() - c

            with _quiet_stdout():
                try:
                    sol = qp(**args)
                    times += [min(once() for _ in range(repeats))]
                except RuntimeError:
                    failures += 1
                    continue
            x = np.asarray(sol["x"]).ravel()
            ok = bool(qp.stats().get("success", True)) and np.all(np.isfinite(x))
            if name == "daqp":
                reference.append(x if ok else None)
            elif i < len(reference) and reference[i] is not None:
                errors.append(float(np.max(np.abs(x - reference[i])) / (1.0 + np.max(np.abs(reference[i])))))
            failures += not ok
        rows.append([name, len(times), ms(float(np.median(times)), 3) if times else "-",
                     ms(float(np.max(times)), 3) if times else "-",
                     f"{max(errors):.1e}" if errors else ("reference" if name == "daqp" else "-"), failures])
    return rows


#: the verdicts of section 2, with the run's figures (:func:`lever_figures`) filled in
LEVER_VERDICTS = (
    "- **Kept: a condensed SQP solver** (`rcs_planner/core/sqp.py`) instead of Ipopt on the full NLP: exact "
    "Hessians of small per-interval and per-obstacle functions, a dense QP per iteration of 1 + N_u x K "
    "variables, warm starts from the previous plan and its multipliers. It reaches Ipopt's t_f (section 1, "
    "and a test to 1e-5) at a fraction of the time per start.",
    "- **Kept: compiled functions** (C, `-O2`, built in a background process, cached on disk by "
    "structure): {compiled}; the on-disk cache is the solver kept across processes (`rcs-plan "
    "--codegen`, and every node start after the first).",
    "- **Kept: fewer inequality rows** by screening: rows far from their bound stay out of the QP (still "
    "evaluated), no structure change; the QPs hold a few percent of the rows.",
    "- **Kept: DAQP** for the dense QPs; the other conic plugins are slower on these QPs or less accurate.",
    "- **Kept: real-time tolerances** for warm updates (a step of 1e-4, a violation of 1e-5 m; the next "
    "update goes on from there). **Dropped: 1-2 SQP iterations per update** (acados-style RTI): fastest, "
    "but the plans then violate the safe distance by millimetres to centimetres, beyond the 1e-3 of r a "
    "published plan may lose.",
    "- **Dropped: Fatrop** on the stage-ordered NLP: it solves every start, faster than Ipopt on the same "
    "NLP, but each iteration evaluates the full NLP's exact Hessian through CasADi and costs {fatrop} "
    "an SQP iteration here; as an interior-point method it cannot use a warm start well either.",
    "- **Dropped: CasADi's `sqpmethod`** with qrqp: it needs a regularised Hessian and then converges "
    "slowly (it stops at its iteration limit, seconds per start).",
    "- **Dropped: HPIPM** as the QP solver: the condensed QP has no stage structure left, and as one dense "
    "stage HPIPM is slower than DAQP; a sparse multiple-shooting QP for HPIPM would mean the sensitivity "
    "states as QP variables, many times the variables of the condensed QP.",
    "- **Ipopt options:** `mu_strategy adaptive` changes Ipopt's {adaptive}; Ipopt now "
    "plans only the collocation and track forms, which keep the default (the monotone strategy the "
    "experiments were run with). A limited-memory Hessian needs more iterations and time.",
    "- **Dropped for the SQP solver: forked workers** for the starts: a start takes milliseconds, a fork "
    "and its result pickling more (`rcs-plan --workers 2` is kept for Ipopt).",
)


def _span(values: list[float], unit: str = "x") -> str:
    """The range of ``values`` as text: ``1.2-3.4x`` (``unit`` ``"%"``: signed changes in percent)."""
    lo, hi = min(values), max(values)
    if unit == "%":
        a, b = (round(100.0 * (v - 1.0)) for v in (lo, hi))
        return f"{a:+d} %" if a == b else f"{a:+d} % to {b:+d} %"
    return f"{span(values, 1)}x"


def lever_figures(compiled: list[tuple[float, float]], fatrop: list[float],
                  adaptive: list[tuple[float, float]]) -> dict[str, str]:
    """The figures of the levers' verdicts, from this run: the speed-ups of compiled functions
    (interpreted over compiled time, warm and cold), Fatrop's time per iteration over the SQP
    solver's, and ``mu_strategy adaptive``'s iterations and time over Ipopt's defaults."""
    missing = "not measured in this run"
    return {
        "compiled": (f"{_span([w for w, _c in compiled])} on warm re-solves and {_span([c for _w, c in compiled])} "
                     f"on cold plans" if compiled else missing),
        "fatrop": f"{_span(fatrop)}" if fatrop else f"({missing})",
        "adaptive": (f"iterations by {_span([i for i, _t in adaptive], '%')} and its time by "
                     f"{_span([t for _i, t in adaptive], '%')}" if adaptive else f"iterations and time ({missing})"),
    }


def section_levers(bench: Bench) -> SectionOutput:
    """Section 2: the levers of the issue measured side by side, kept or dropped."""
    cfg = bench.cfg
    base = bench.primary
    lines = [
        "Each lever measured on the reference scenes (section 1's discretisation) against what the planner "
        f"ships, the {base} variant of section 1. Times in ms; *t_f diff.*: relative to the shipped solve from "
        "the same point.",
        "",
        "What was kept, and what was dropped and why (the tables below are the evidence; the figures in "
        "the verdicts are this run's):",
        "",
    ]
    summary: list[list[str]] = []
    verdict_at = len(lines)  # the verdicts go here, with the run's figures
    per_iteration: dict[tuple[int, str], float] = {}  # (N, solver): s per iteration
    adaptive: list[tuple[float, float]] = []  # mu_strategy adaptive over the defaults: (iterations, time)

    # ---- Fatrop, Ipopt and the SQP solver per start
    rows_f = []
    for n in cfg.lever_obstacles:
        ours = bench.ours(n, variant=base)
        ipopt_planner = bench.planner(cfg.base_intervals, "ipopt")
        if ours is None:
            continue
        scene = ours.scene
        log(f"levers: Fatrop, N = {n}")
        prob = ipopt_planner.problem(scene)
        kwargs = prob.solve_kwargs(scene)
        P = np.asarray(prob.solver.parameters(kwargs["data"], None, None, kwargs["weight"],
                                              kwargs["members"])).ravel()
        bounds = time_bounds(scene)
        stage = stage_ordered_nlp(prob.solver, bounds)
        guesses = initial_guesses(scene, cfg.base_intervals, cfg.max_starts)
        x0s = []
        for g in guesses:
            out = prob.solver.tp.outputs(prob.solver.pack_guess(g, P), P)
            x0s.append(stage.pack(float(out[0]), np.asarray(out[1]).T, np.asarray(out[2]).T))
        ipopt_opts = {"expand": True, "print_time": False,
                      "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 3000}}
        contenders = [("fatrop", lambda st=stage: fatrop_solver(st)),
                      ("ipopt", lambda st=stage, o=ipopt_opts: ca.nlpsol("ipopt_stage_ordered", "ipopt", st.nlp, o))]
        for name, make in contenders:
            clock = time.perf_counter()
            try:
                fn = make()
            except RuntimeError as exc:
                rows_f.append([n, f"{name} (stage-ordered NLP)", f"build failed: {str(exc)[:80]}"] + [""] * 6)
                continue
            build = time.perf_counter() - clock
            secs, its, Ts, ok = [], [], [], 0
            for x0 in x0s:
                c = time.perf_counter()
                sol = fn(x0=x0, p=P, lbx=stage.lbx, ubx=stage.ubx, lbg=stage.lbg, ubg=stage.ubg)
                secs.append(time.perf_counter() - c)
                st = fn.stats()
                its.append(int(st.get("iter_count", 0)))
                Ts.append(stage.final_time(np.asarray(sol["x"])))
                ok += bool(st.get("success", False))
            best = min(Ts)
            per_iteration[(n, name)] = sum(secs) / max(sum(its), 1)
            rows_f.append([n, f"{name} (stage-ordered NLP)", ms(build, 0), f"{ok}/{len(x0s)}",
                           ms(float(np.median(secs))), ms(sum(secs)), sum(its), ms(per_iteration[(n, name)], 2),
                           f"{abs(best - ours.single_T) / ours.single_T:.1e}"])
        solver = bench.planner(cfg.base_intervals, base).problem(scene).solver
        kw = bench.planner(cfg.base_intervals, base).problem(scene).solve_kwargs(scene)
        secs, its, Ts, ok = [], [], [], 0
        for g in guesses:
            c = time.perf_counter()
            r = solver.solve(guess=g, time_bounds=bounds, **kw)
            secs.append(time.perf_counter() - c)
            its.append(r.iterations)
            Ts.append(r.T if r.success else math.inf)
            ok += r.success
        per_iteration[(n, "sqp")] = sum(secs) / max(sum(its), 1)
        rows_f.append([n, f"our SQP ({base}), full tolerance", "see section 1", f"{ok}/{len(guesses)}",
                       ms(float(np.median(secs))), ms(sum(secs)), sum(its), ms(per_iteration[(n, "sqp")], 2),
                       f"{abs(min(Ts) - ours.single_T) / ours.single_T:.1e}"])
        # CasADi's own SQP on the full NLP, from the best start (the smallest N only: it is slow)
        if n != min(cfg.lever_obstacles):
            continue
        log(f"levers: sqpmethod, N = {n}")
        max_iter = 50
        try:
            fn = ca.nlpsol("sqpmethod_full", "sqpmethod", prob.solver.tp.nlp,
                           {"expand": True, "qpsol": "qrqp", "max_iter": max_iter, "print_time": False,
                            "print_header": False, "print_iteration": False, "print_status": False,
                            "error_on_fail": False, "convexify_strategy": "regularize",
                            "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False}})
            w0 = prob.solver.pack_guess(ours.best_guess, P)
            lbw, ubw = prob.solver.tp.lbw.copy(), prob.solver.tp.ubw.copy()
            i_T = prob.solver.tp.index("T")
            lbw[i_T], ubw[i_T] = bounds
            c = time.perf_counter()
            with contextlib.redirect_stdout(io.StringIO()):
                sol = fn(x0=w0, p=P, lbx=lbw, ubx=ubw, lbg=prob.solver.tp.lbg, ubg=prob.solver.tp.ubg)
            sec = time.perf_counter() - c
            try:
                st = fn.stats()
                status = "1/1" if st.get("success") else f"0/1 ({st.get('return_status')})"
                iters = int(st.get("iter_count", 0))
            except RuntimeError:  # sqpmethod's stats fail after some QP failures
                status, iters = "0/1 (no statistics)", 0
            T = float(np.asarray(sol["x"]).ravel()[0])
            rows_f.append([n, f"CasADi sqpmethod + qrqp, regularized Hessian (full NLP, best start, at most "
                              f"{max_iter} iterations)", "-", status, ms(sec), ms(sec), iters,
                           ms(sec / max(iters, 1), 2), f"{abs(T - ours.single_T) / ours.single_T:.1e}"])
        except RuntimeError as exc:
            rows_f.append([n, "CasADi sqpmethod + qrqp", f"failed: {str(exc)[:80]}"] + [""] * 6)
    lines += [
        "",
        "### Fatrop, Ipopt and the SQP solver, per start",
        "",
        "Every start of the cold multi-start solved to 1e-8 by Fatrop and by Ipopt on the stage-ordered NLP "
        "(`rcs_planner.tools.bench.levers.stage_ordered_nlp`: stage k holds (z_k, T_k) and u_k with "
        "T_{k+1} = T_k, dynamics rows first, then the stage's path rows; `structure_detection: 'auto'` and the "
        "`equality` flags), by our SQP solver, and by CasADi's `sqpmethod` (exact Hessian, qrqp) on the full NLP "
        "from the best start. "
        "*t_f diff.*: the best start's t_f against section 1's single start. `sqpmethod` needs a convexified "
        "Hessian: without one qrqp does not return from the first indefinite QP, and `eigen-clip` / "
        "`eigen-reflect` stop at iteration 0 with a failed QP.",
        "",
        *table(["N", "solver", "build", "solved", "per start median", "all starts", "iterations", "ms per iteration",
                "t_f diff."], rows_f),
    ]

    # ---- real-time iterations
    rows_r = []
    for n in cfg.lever_obstacles:
        ours = bench.ours(n, variant=base)
        if ours is None:
            continue
        log(f"levers: real-time iterations, N = {n}")
        planner = bench.planner(cfg.base_intervals, base)
        prob = planner.problem(ours.scene)
        for label, extra in (("converged (1e-8)", {"tol": 1e-8, "feasibility_tol": 1e-7}),
                             (f"real-time tolerances ({REAL_TIME_TOL:g}, shipped)",
                              {"tol": REAL_TIME_TOL, "feasibility_tol": REAL_TIME_FEASIBILITY_TOL}),
                             ("2 iterations", {"max_iter": 2}), ("1 iteration (RTI)", {"max_iter": 1})):
            rng = np.random.default_rng(cfg.seed + n)
            reference = [o.velocity for o in ours.scene.obstacles]
            prev, prev_scene = ours.cold_plan, ours.scene
            secs, errs, viols, iters = [], [], [], []
            for _ in range(cfg.warm_steps):
                scene = warm_step(prev_scene, prev, cfg.dt, reference, cfg.velocity_noise, rng)
                kw = prob.solve_kwargs(scene)
                kw["time_bounds"] = time_bounds(scene)
                guess = shifted_guess(prev, cfg.dt, cfg.base_intervals, prob.model)
                c = time.perf_counter()
                r = prob.solver.solve(guess=guess, warm_start=prev.result, **kw, **extra)
                secs.append(time.perf_counter() - c)
                exact = prob.solver.solve(guess=guess, warm_start=prev.result, **kw)
                errs.append(abs(r.T - exact.T) / exact.T)
                viols.append(r.max_violation)
                iters.append(r.iterations)
                if not np.all(np.isfinite(r.u)):
                    break
                prev = planner._to_plan(scene, prob, r, secs[-1], r.iterations, 1)
                prev_scene = scene
            rows_r.append([n, label, len(secs), ms(float(np.median(secs))), ms(float(np.percentile(secs, 95))),
                           f"{np.median(iters):.0f}", f"{max(errs):.1e}", f"{max(viols):.1e}"])
    lines += [
        "",
        "### SQP real-time iterations",
        "",
        f"Warm updates of section 1's kind ({cfg.dt} s apart) where each update goes on from the previous "
        "update's iterate, solved or not (as acados' RTI does), with at most 1 or 2 SQP iterations, to the "
        "node's real-time tolerances, or to convergence. *t_f diff.* and *violation* (m, the largest over the "
        "constraint points): each update against a converged solve from the same point, worst over the "
        "sequence. A plan that gives up more than 1e-3 of the safe distance cannot be published.",
        "",
        *table(["N", "update", "updates", "median", "p95", "iterations", "worst t_f diff.", "worst violation"],
               rows_r),
    ]

    # ---- fewer inequality rows: screening
    rows_s = []
    for n in cfg.lever_obstacles:
        ours = bench.ours(n, variant=base)
        if ours is None:
            continue
        log(f"levers: screening, N = {n}")
        settings = bench.planner(cfg.base_intervals, base).settings
        for label, screen in (("screened (shipped, 2 gradient lengths)", settings.sqp.screen),
                              ("every row in every QP", 1e9)):
            planner = ScenePlanner(replace(settings, sqp=replace(settings.sqp, screen=screen)))
            prob = planner.problem(ours.scene)
            if settings.sqp.codegen:
                prob.solver.wait_for_codegen(cfg.codegen_timeout_s)
            planner.plan(ours.scene)
            kw = prob.solve_kwargs(ours.scene)
            single = repeat(timed(prob.solver.solve, guess=ours.best_guess, time_bounds=time_bounds(ours.scene),
                                  **kw), cfg.min_repeats, cfg.max_repeats, 0.25 * cfg.budget_s)
            r = prob.solver.solve(guess=ours.best_guess, time_bounds=time_bounds(ours.scene), **kw)
            seq = warm_sequence(planner, ours.scene, planner.plan(ours.scene), cfg.warm_steps, cfg.dt,
                                cfg.velocity_noise, cfg.seed + n, 0.25 * cfg.budget_s, cfg.min_repeats)
            rows_s.append([n, label, r.timing.get("rows", "-"), r.timing.get("qp_rows", "-"),
                           ms(float(np.median(single))), r.iterations, ms(float(np.median([t for *_x, t in seq]))),
                           f"{abs(r.T - ours.single_T) / ours.single_T:.1e}"])
            stop_build(prob.solver)
    lines += [
        "",
        "### Fewer inequality rows",
        "",
        "The SQP solver leaves out of each QP the rows whose value is more than `SqpOptions.screen` gradient "
        "lengths from their bound (obstacle-time pairs that cannot come near within the trust region); they "
        "are still evaluated, so a step that breaks one is rejected. Ipopt's NLP keeps every row. *Rows*: "
        "inequality rows of the solve; *QP rows*: the most any QP held.",
        "",
        *table(["N", "QPs", "inequality rows", "most in one QP", "single start median", "iterations",
                "warm median", "t_f diff."], rows_s),
    ]

    # ---- QP solvers on the SQP solver's QPs
    qps: list[tuple] = []
    n_qp = max(cfg.lever_obstacles) if cfg.lever_obstacles else 2
    ours = bench.ours(n_qp, variant=base)
    if ours is not None:
        log(f"levers: QP solvers, N = {n_qp}")
        planner = bench.planner(cfg.base_intervals, base)
        with _recording_qps(qps):
            plan = planner.plan(ours.scene)
            warm_sequence(planner, ours.scene, plan, 5, cfg.dt, cfg.velocity_noise, cfg.seed)
    rows_q = _qp_lever(qps[:: max(1, len(qps) // 40)], 3) if qps else []
    size = f"{qps[0][0].shape[0]} variables, {min(q[2].shape[0] for q in qps)}-{max(q[2].shape[0] for q in qps)} " \
        "rows" if qps else "-"
    lines += [
        "",
        "### QP solvers",
        "",
        f"The dense condensed QPs of one cold plan and 5 warm updates at N = {n_qp} ({size}), recorded and "
        "solved again by every conic plugin of the CasADi wheel (best of 3 per QP). *Difference*: the largest "
        "relative difference of the solution from DAQP's (the shipped one); HPIPM gets the dense QP as one "
        "stage of states (`N = 0`; the condensed QP has no stage structure left), which is what CasADi's "
        "interface allows for it.",
        "",
        *table(["QP solver", "QPs", "median per QP", "largest", "difference to DAQP", "failures"], rows_q),
    ]

    # ---- Ipopt options
    rows_i = []
    for n in cfg.lever_obstacles:
        ours = bench.ours(n, variant=base)
        ref = bench.ours(n, variant="ipopt")
        if ours is None or ref is None:
            continue
        default = None
        for label, ipopt in (("defaults of the planner", {}), ("mu_strategy adaptive", {"mu_strategy": "adaptive"}),
                             ("limited-memory Hessian", {"hessian_approximation": "limited-memory"})):
            log(f"levers: Ipopt {label}, N = {n}")
            settings = bench.planner(cfg.base_intervals, "ipopt").settings
            planner = ScenePlanner(replace(settings, solver=replace(settings.solver, ipopt=ipopt)))
            prob = planner.problem(ours.scene)
            kw = prob.solve_kwargs(ours.scene)
            runs = [prob.solver.solve(guess=ours.best_guess, time_bounds=time_bounds(ours.scene), **kw)
                    for _ in range(2)]
            r = runs[-1]
            if label == "defaults of the planner":
                default = r
            elif label == "mu_strategy adaptive" and r.success and default is not None and default.success:
                adaptive.append((r.iterations / max(default.iterations, 1), r.solve_time / default.solve_time))
            rows_i.append([n, label, "solved" if r.success else r.return_status, ms(r.solve_time), r.iterations,
                           f"{abs(r.T - ours.single_T) / ours.single_T:.1e}"])
    lines += [
        "",
        "### Ipopt options",
        "",
        "Ipopt on the full NLP from the best start with changed options (MUMPS is the only linear solver in the "
        "wheel).",
        "",
        *table(["N", "options", "status", "solve", "iterations", "t_f diff."], rows_i),
    ]

    # ---- compiled functions
    rows_c = []
    compiled: list[tuple[float, float]] = []  # interpreted over compiled: (warm, cold)
    for n in cfg.obstacles:
        a, b = bench.ours(n, variant="sqp"), bench.ours(n, variant="sqp_compiled")
        if a is None or b is None:
            continue
        compiled.append((a.warm.median / b.warm.median, a.cold.median / b.cold.median))
        rows_c.append([n, ms(a.warm.median), ms(b.warm.median), ratio(a.warm.median, b.warm.median),
                       ms(a.cold.median), ms(b.cold.median), ratio(a.cold.median, b.cold.median),
                       ms(b.compile_s, 0)])
    lines += [
        "",
        "### Compiled functions",
        "",
        "From section 1: the SQP solver with its per-interval and per-member functions interpreted by CasADi's "
        "virtual machine and compiled to C (`-O2`; built in a background process and cached on disk by "
        "structure, so a second process, or `rcs-plan --codegen`, loads them; *compile*: the one-off build "
        "into an empty cache).",
        "",
        *table(["N", "warm, interpreted", "warm, compiled", "speed-up", "cold, interpreted", "cold, compiled",
                "speed-up", "compile"], rows_c),
    ]
    fatrop = [per_iteration[(n, "fatrop")] / per_iteration[(n, "sqp")] for n in cfg.lever_obstacles
              if (n, "fatrop") in per_iteration and (n, "sqp") in per_iteration]
    figures = lever_figures(compiled, fatrop, adaptive)
    lines[verdict_at:verdict_at] = [verdict.format(**figures) for verdict in LEVER_VERDICTS]
    for row in rows_f:
        if row[1].startswith("fatrop") and row[4] not in ("", None):
            summary.append([f"Fatrop per start, N = {row[0]}", row[4], "", "", "",
                            f"stage-ordered NLP; {row[3]} solved, {row[7]} ms per iteration", "levers"])
    return SectionOutput(lines, summary)
