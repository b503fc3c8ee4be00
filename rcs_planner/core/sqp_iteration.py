"""One SQP solve: the trust-region iteration on the l1 merit function, and its result.

:class:`_Instance` holds one solve's data (parameters, bounds, the active members and their maps)
and runs the iteration of :class:`~rcs_planner.core.sqp.SqpSolver`: values of the costs and rows
along a forward simulation, one QP per iteration (from :class:`~rcs_planner.core.sqp_qp._Subproblem`),
the acceptance and trust-radius rules, the penalty update and the convergence tests, then the
:class:`~rcs_planner.core.solver.Result` with the sensitivity histories at the knots.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Sequence

import numpy as np

from rcs_planner.core.solver import Result, Status
from rcs_planner.core.sqp_calls import _Call, _matrix_out
from rcs_planner.core.sqp_qp import _Subproblem

if TYPE_CHECKING:
    from rcs_planner.core.sqp import SqpSolver

#: the largest penalty of the violation in the merit function
_MAX_PENALTY = 1e8


class _Instance(_Subproblem):
    """One solve's data and work arrays (active members, maps, multipliers)."""

    def __init__(self, solver: SqpSolver, P: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> None:
        self.s = solver
        self.P = P
        self.lb, self.ub = lb, ub
        pf = solver.problem
        self.d = P[: pf.nd]
        self.p0 = P[pf.nd: pf.nd + pf.np_]
        self.alpha = float(P[pf.nd + pf.np_])
        self.qw = P[pf.nd + pf.np_ + 1: solver.layout.members_start]
        # trust-region scale of each variable: the final time relative to itself, controls by
        # their range (at most 1)
        urange = np.where(np.isfinite(solver._uub - solver._ulb), solver._uub - solver._ulb, 2.0)
        scale = np.tile(np.minimum(1.0, 0.5 * urange), solver.N)
        self.scale = np.concatenate([[1.0], scale]) if solver.free_time else scale
        #: index of the last shift the Hessian needed (see :func:`_convexify`)
        self._shift = -1
        self._linearizations = 0
        self._g0: float | None = None
        # active members: (family, member data rows)
        self.members = []
        for fam, (_name, offset, count, block) in zip(solver._families, solver.layout.families):
            blocks = P[offset: offset + count * block].reshape(count, block)
            active = blocks[blocks[:, 0] > 0.5]
            self.members.append((fam, active))
        s = solver
        s._initial.inputs[0][:] = self.d
        s._initial()
        self.z0 = s._initial.outputs[0].copy()
        # shared inputs of the base maps
        for call in (s._step_jac, s._step_hess, s._base_deriv, s._base_val):
            call.inputs[4][:] = self.d
            call.inputs[5][:] = self.p0
        for call in (s._base_deriv, s._base_val):
            call.inputs[6][:] = self.alpha
            call.inputs[7][:] = self.qw
        ks = np.arange(s.N, dtype=float)
        for call in (s._step_jac, s._step_hess, s._base_deriv, s._base_val):
            call.inputs[3][:] = ks
        s._rollout.inputs[0][:] = self.z0
        s._rollout.inputs[3][:] = ks
        s._rollout.inputs[4][:] = np.tile(self.d, s.N)
        s._rollout.inputs[5][:] = np.tile(self.p0, s.N)
        # family maps over (interval, member) pairs, member-major
        self.fam_calls = []
        for fam, active in self.members:
            n = active.shape[0]
            if n == 0:
                self.fam_calls.append(None)
                continue
            calls = {kind: fam.call(kind, s.N * n) for kind in ("deriv", "val")}
            md = np.repeat(active[:, 1: 1 + fam.nmd], s.N, axis=0)
            mp = np.repeat(active[:, 1 + fam.nmd: 1 + fam.nmd + fam.nmp], s.N, axis=0)
            mq = np.repeat(active[:, 1 + fam.nmd + fam.nmp:], s.N, axis=0)
            kk = np.tile(ks, n)
            for call in calls.values():
                call.inputs[3][:] = kk
                call.inputs[4][:] = np.tile(self.d, s.N * n)
                call.inputs[5][:] = np.tile(self.p0, s.N * n)
                call.inputs[6][:] = self.alpha
                call.inputs[7][:] = np.tile(self.qw, s.N * n)
                call.inputs[8][:] = md.reshape(-1)
                call.inputs[9][:] = mp.reshape(-1)
                call.inputs[10][:] = mq.reshape(-1)
            self.fam_calls.append(calls)

    @property
    def rows(self) -> int:
        """Inequality rows of this solve: every path constraint of the active members at every sub-step."""
        s = self.s
        per_point = s.problem.ng + sum(fam.ng * active.shape[0] for fam, active in self.members)
        return int(s.N * s.ns * per_point)

    # ------------------------------------------------------------ evaluation
    def _set_point(self, calls: Sequence[_Call], Z: np.ndarray, U: np.ndarray, T: float, repeat: int = 1) -> None:
        zs = Z[:-1].reshape(-1)
        us = U.reshape(-1)
        for call in calls:
            if repeat == 1:
                call.inputs[0][:] = zs
                call.inputs[1][:] = us
            else:
                call.inputs[0].reshape(repeat, -1)[:] = zs
                call.inputs[1].reshape(repeat, -1)[:] = us
            call.inputs[2][:] = T

    def rollout(self, v: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Final time, states (N + 1, nz) and controls (N, nu) of the decision vector ``v``."""
        s = self.s
        T, U = self.split(v)
        s._rollout.inputs[1][:] = U.reshape(-1)
        s._rollout.inputs[2][:] = T
        s._rollout()
        Z = np.empty((s.N + 1, s.nz))
        Z[0] = self.z0
        Z[1:] = s._rollout.outputs[0].reshape(s.N, s.nz)
        return T, Z, U

    def split(self, v: np.ndarray) -> tuple[float, np.ndarray]:
        s = self.s
        if s.free_time:
            return float(v[0]), v[1:].reshape(s.N, s.nu)
        return float(s.ocp.final_time), v.reshape(s.N, s.nu)

    def values(self, v: np.ndarray) -> dict:
        """Costs, row values (per block) and violation at ``v``."""
        s = self.s
        T, Z, U = self.rollout(v)
        if not np.all(np.isfinite(Z)):
            return {"ok": False}
        self._set_point([s._base_val], Z, U, T)
        s._base_val()
        G = [s._base_val.outputs[0].reshape(s.N, -1).copy()]
        Lq = float(s._base_val.outputs[1][0])
        Pq = float(s._base_val.outputs[2][0])
        for (fam, active), calls in zip(self.members, self.fam_calls):
            if calls is None:
                G.append(np.zeros((0, s.N, s.ns * fam.ng)))
                continue
            call = calls["val"]
            self._set_point([call], Z, U, T, active.shape[0])
            call()
            G.append(call.outputs[0].reshape(active.shape[0], s.N, -1).copy())
            Pq += float(np.sum(call.outputs[1]))
        s._terminal.inputs[0][:] = Z[-1]
        s._terminal.inputs[1][:] = T
        s._terminal.inputs[2][:] = self.d
        s._terminal()
        phi = float(s._terminal.outputs[0][0])
        psi = s._terminal.outputs[2].copy()
        viol_rows = sum(float(np.sum(np.maximum(g, 0.0))) for g in G)
        gmax = max((float(np.max(g)) for g in G if g.size), default=-math.inf)
        ok = all(np.all(np.isfinite(g)) for g in G) and math.isfinite(Lq + Pq + phi) and np.all(np.isfinite(psi))
        return {"ok": bool(ok), "T": T, "Z": Z, "U": U, "G": G, "nominal": Lq + phi, "penalty": Pq,
                "f": Lq + Pq + phi, "psi": psi, "viol": viol_rows + float(np.sum(np.abs(psi))),
                "gmax": gmax, "psimax": float(np.max(np.abs(psi), initial=0.0))}

    # ------------------------------------------------------------ one solve
    def solve(self, v: np.ndarray, duals: dict | None = None, tol: float | None = None,
              feasibility_tol: float | None = None, max_iter: int | None = None) -> Result:
        """Trust-region SQP with the l1 merit f + rho * violation, from ``v`` (and the multipliers
        ``duals`` of a previous solve, when they fit), to the step tolerance ``tol`` and the
        violation ``feasibility_tol`` (the options' when None)."""
        s, opt = self.s, self.s.options
        tol = opt.tol if tol is None else tol
        feas = opt.feasibility_tol if feasibility_tol is None else feasibility_tol
        self.feasibility_tol = feas
        clock = time.perf_counter()
        if s.free_time:
            self.scale[0] = max(1.0, abs(float(v[0])))
        g0 = self._initial_rows()
        if g0 > feas:
            return self._result(v, {}, Status.INFEASIBLE, "a path constraint is violated at t = 0", 0, clock, g0)
        cur = self.values(v)
        if not cur["ok"]:
            return self._result(v, cur, Status.FAILED, "non-finite values at the initial guess", 0, clock)
        lam = [np.zeros_like(g) for g in cur["G"]]
        nu = np.zeros(s.npsi)
        radius = opt.trust_radius
        if duals is not None and len(duals.get("lam", ())) == len(lam) \
                and all(np.shape(a) == np.shape(b) for a, b in zip(duals["lam"], lam)):
            lam = [np.array(a, float) for a in duals["lam"]]
            nu = np.array(duals["nu"], float)
            radius = opt.warm_trust_radius
        rho = max(opt.initial_penalty, 1.5 * max([float(np.max(x, initial=0.0)) for x in lam] +
                                                 [float(np.max(np.abs(nu), initial=0.0))]))
        status, message = Status.ITERATION_LIMIT, "iteration limit"
        iterations = 0
        model = None
        spent = {"linearize": 0.0, "qp": 0.0, "values": 0.0}
        qp_rows = 0
        tick = time.perf_counter
        for it in range(opt.max_iter if max_iter is None else max_iter):
            if opt.max_time_s is not None and time.perf_counter() - clock > opt.max_time_s:
                status, message = Status.TIME_LIMIT, "time limit"
                break
            iterations = it + 1
            if model is None:
                t0 = tick()
                model = self._linearize(v, cur, lam, nu, radius)
                spent["linearize"] += tick() - t0
                qp_rows = max(qp_rows, model.rows)
            t0 = tick()
            step = self._step(model, v, radius, rho)
            spent["qp"] += tick() - t0
            if step is None:
                status, message = Status.FAILED, "QP failed"
                break
            d, lin_viol, lam_new, nu_new, sigma = step
            viol = cur["viol"]
            if sigma <= 1e-9:
                # a consistent QP: the l1 merit is exact when the penalty exceeds every multiplier
                need = max([float(np.max(x, initial=0.0)) for x in lam_new] +
                           [float(np.max(np.abs(nu_new), initial=0.0))])
                if need >= rho:
                    rho = max(2.0 * rho, 1.5 * need)
                elif need < 0.25 * rho:
                    # multipliers fall as the iterate leaves the obstacles it started in: a
                    # penalty far above them only slows the steps along the constraints
                    rho = max(opt.initial_penalty, 0.5 * rho, 2.0 * need)
            elif lin_viol > 0.5 * viol:
                # an inconsistent QP (its multipliers are the elastic price, not information) that
                # predicts little progress to feasibility: weigh the violation more
                rho = 10.0 * rho
            rho = min(rho, _MAX_PENALTY)
            scaled = float(np.max(np.abs(d) / self.scale, initial=0.0))
            Hd = model.H @ d
            quad = float(model.c @ d + 0.5 * d @ Hd)
            pred = rho * (viol - lin_viol) - quad
            feasible = max(cur["gmax"], cur["psimax"]) <= feas
            merit0 = cur["f"] + rho * viol
            # converged: feasible, and the step is below tolerance, or the first-order conditions
            # hold to kkt_tol (a flat valley can take many small steps to the step tolerance), or
            # the model predicts a decrease no larger than rounding
            if feasible and sigma <= 1e-9 and (scaled <= tol or self.kkt <= opt.kkt_tol
                                               or 0.0 <= pred <= 1e-11 * (1.0 + abs(merit0))):
                lam, nu = lam_new, nu_new
                status, message = Status.SOLVED, "converged"
                break
            t0 = tick()
            trial = self.values(np.clip(v + d, self.lb, self.ub))
            spent["values"] += tick() - t0
            ratio = self._ratio(merit0, trial, rho, pred)
            if trial["ok"] and ratio < 1e-4 and trial["viol"] > lin_viol + 1e-9:
                # second-order correction: the step broke the constraints that the QP met, by their
                # curvature (the Maratos effect near a solution): the same QP with the constraints
                # evaluated at the trial point
                soc = self._step(model, v, radius, rho, trial=(trial, d))
                if soc is not None:
                    trial2 = self.values(np.clip(v + soc[0], self.lb, self.ub))
                    ratio2 = self._ratio(merit0, trial2, rho, pred)
                    if ratio2 > ratio:
                        d, lam_new, nu_new, trial, ratio = soc[0], soc[2], soc[3], trial2, ratio2
                        scaled = float(np.max(np.abs(d) / self.scale, initial=0.0))
            if opt.verbose:
                print(f"{it:3d} T={cur['T']:.10f} f={cur['f']:.10f} viol={viol:.1e} |d|={scaled:.1e} "
                      f"radius={radius:.2g} ratio={ratio:.3g} rho={rho:.3g} rows={model.rows} pred={pred:.2e} "
                      f"trial f={trial.get('f', math.nan):.6f} viol={trial.get('viol', math.nan):.1e} "
                      f"kkt={self.kkt:.1e}")
            if ratio >= 1e-4:
                v = np.clip(v + d, self.lb, self.ub)
                cur = trial
                lam, nu = lam_new, nu_new
                model = None
                if ratio > 0.5 and scaled >= 0.99 * radius:
                    radius = min(2.0 * radius, opt.max_trust_radius)
            else:
                # a rejected step this small is rounding: the iterate is as good as it gets
                if scaled <= 1e-6:
                    status, message = (Status.SOLVED, "converged") if feasible else \
                        (Status.INFEASIBLE, "no progress at an infeasible point")
                    break
                radius = max(0.25 * scaled, 2.5e-7)
        res = self._result(v, cur, status, message, iterations, clock)
        res.solver_state = {"lam": lam, "nu": nu}
        res.timing = {**spent, "rows": self.rows, "qp_rows": qp_rows}
        return res

    @staticmethod
    def _ratio(merit0: float, trial: dict, rho: float, pred: float) -> float:
        """Actual over predicted merit reduction; within rounding noise a step that does not
        increase the merit counts as a full success."""
        if not trial["ok"]:
            return -math.inf
        ared = merit0 - (trial["f"] + rho * trial["viol"])
        noise = 1e-12 * (1.0 + abs(merit0))
        if pred > noise:
            return ared / pred
        return 1.0 if ared >= -noise else -1.0

    def _initial_rows(self) -> float:
        """Largest path-constraint value at t = 0 (the initial state is fixed by the data); computed
        once per solve call (every start has the same initial state)."""
        if self._g0 is not None:
            return self._g0
        s = self.s
        worst = -math.inf
        if s.ng:
            kb = s._base_knot
            kb.inputs[0][:] = np.tile(self.z0, s.N + 1)
            kb.inputs[1][:] = self.p0
            kb.inputs[2][:] = 0.0  # k = 0 in every column: t = 0
            kb.inputs[3][:] = 1.0
            kb.inputs[4][:] = self.d
            kb()
            worst = max(worst, float(np.max(kb.outputs[3])))
        for fam, active in self.members:
            n = active.shape[0]
            if n == 0 or fam.ng == 0:
                continue
            call = fam.call("knot", n)
            call.inputs[0][:] = np.tile(self.z0, n)
            call.inputs[1][:] = np.tile(self.p0, n)
            call.inputs[2][:] = 0.0
            call.inputs[3][:] = np.tile(self.d, n)
            call.inputs[4][:] = active[:, 1: 1 + fam.nmd].reshape(-1)
            call.inputs[5][:] = active[:, 1 + fam.nmd: 1 + fam.nmd + fam.nmp].reshape(-1)
            call()
            worst = max(worst, float(np.max(call.outputs[2])))
        self._g0 = worst
        return worst

    def _result(self, v, cur, status: Status, message: str, iterations: int, clock: float,
                g0: float | None = None) -> Result:
        s = self.s
        pf = s.problem
        N = s.N
        T, Z, U = cur.get("T"), cur.get("Z"), cur.get("U")
        if Z is None:
            T, U = self.split(v)
            Z = np.tile(self.z0, (N + 1, 1))
        t = np.linspace(0.0, T, N + 1)
        ng, n_par = s.ng_total, s.n_params
        S = np.zeros((N + 1, pf.nx, n_par))
        Sg = np.zeros((N + 1, ng, n_par))
        Sr = np.zeros((N + 1, ng, n_par))
        gk = np.full((N + 1, ng), -1.0)
        mask = self.qw > 0
        if np.all(np.isfinite(Z)):
            kb = s._base_knot
            kb.inputs[0][:] = Z.reshape(-1)
            kb.inputs[1][:] = self.p0
            kb.inputs[2][:] = np.arange(N + 1, dtype=float)
            kb.inputs[3][:] = T
            kb.inputs[4][:] = self.d
            kb()
            S[:, :, : pf.np_] = _matrix_out(kb.outputs[0], N + 1, pf.nx, pf.np_) * mask
            Sg[:, : pf.ng, : pf.np_] = _matrix_out(kb.outputs[1], N + 1, pf.ng, pf.np_) * mask
            Sr[:, : pf.ng, : pf.np_] = _matrix_out(kb.outputs[2], N + 1, pf.ng, pf.np_) * mask
            gk[:, : pf.ng] = kb.outputs[3].reshape(N + 1, pf.ng)
            row, col = pf.ng, pf.np_
            for (fam, active), (_name, _offset, count, _block) in zip(self.members, s.layout.families):
                n = active.shape[0]
                if n:
                    call = fam.call("knot", (N + 1) * n)
                    call.inputs[0][:] = np.tile(Z, (n, 1)).reshape(-1)
                    call.inputs[1][:] = np.tile(self.p0, (N + 1) * n)
                    call.inputs[2][:] = np.tile(t, n)
                    call.inputs[3][:] = np.tile(self.d, (N + 1) * n)
                    call.inputs[4][:] = np.repeat(active[:, 1: 1 + fam.nmd], N + 1, axis=0).reshape(-1)
                    call.inputs[5][:] = np.repeat(active[:, 1 + fam.nmd: 1 + fam.nmd + fam.nmp], N + 1,
                                                  axis=0).reshape(-1)
                    call()
                    width = pf.np_ + fam.nmp
                    sg = _matrix_out(call.outputs[0], n * (N + 1), fam.ng, width).reshape(n, N + 1, fam.ng, width)
                    sr = _matrix_out(call.outputs[1], n * (N + 1), fam.ng, width).reshape(n, N + 1, fam.ng, width)
                    gm = call.outputs[2].reshape(n, N + 1, fam.ng)
                    for j in range(n):
                        mq = active[j, 1 + fam.nmd + fam.nmp:] > 0
                        rows = slice(row + j * fam.ng, row + (j + 1) * fam.ng)
                        cols = slice(col + j * fam.nmp, col + (j + 1) * fam.nmp)
                        Sg[:, rows, : pf.np_] = sg[j][..., : pf.np_] * mask
                        Sr[:, rows, : pf.np_] = sr[j][..., : pf.np_] * mask
                        Sg[:, rows, cols] = sg[j][..., pf.np_:] * mq
                        Sr[:, rows, cols] = sr[j][..., pf.np_:] * mq
                        gk[:, rows] = gm[j]
                row += count * fam.ng
                col += count * fam.nmp
        # every constraint point: t = 0, then the sub-step ends of each interval
        t_dense = np.concatenate([[0.0], (np.arange(N)[:, None] + (np.arange(s.ns) + 1)[None, :] / s.ns).reshape(-1)
                                  * (T / N)])
        g_dense = np.full((t_dense.size, ng), -1.0)
        g_dense[0] = gk[0]
        if "G" in cur:
            G = cur["G"]
            g_dense[1:, : pf.ng] = G[0].reshape(N * s.ns, pf.ng)
            row = pf.ng
            for (fam, active), gf, (_n, _o, count, _b) in zip(self.members, G[1:], s.layout.families):
                n = active.shape[0]
                if n:
                    g_dense[1:, row: row + n * fam.ng] = (gf.reshape(n, N * s.ns, fam.ng).transpose(1, 0, 2)
                                                          .reshape(N * s.ns, n * fam.ng))
                row += count * fam.ng
        viol = max(float(np.max(g_dense, initial=-math.inf)), cur.get("psimax", math.inf), g0 or -math.inf)
        viol = max(viol, 0.0) if math.isfinite(viol) else math.inf
        if status is Status.SOLVED and viol > 10 * getattr(self, "feasibility_tol", s.options.feasibility_tol):
            status = Status.FAILED
        nominal = cur.get("nominal", math.nan)
        penalty = cur.get("penalty", math.nan)
        return Result(
            status=status,
            return_status=message,
            T=float(T),
            t=t,
            x=Z[:, : pf.nx].copy(),
            u=np.asarray(U, float).copy(),
            cost=nominal + penalty,
            nominal_cost=nominal,
            penalty_cost=penalty,
            iterations=iterations,
            solve_time=time.perf_counter() - clock,
            S=S,
            S_g=Sg,
            S_r=Sr,
            g=gk,
            t_dense=t_dense,
            g_dense=g_dense,
            max_violation=viol,
            w=np.asarray(v, float).copy(),
            names=s._names,
        )
