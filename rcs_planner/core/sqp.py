"""SQP solves of the desensitized problem: the fast path for warm re-solves and cold starts.

:class:`SqpSolver` solves the problem that :class:`~rcs_planner.core.solver.RcsSolver` hands
to Ipopt, transcribed by the same :class:`~rcs_planner.core.transcription.MultipleShooting`
(same RK4 sub-steps, constraint points and quadrature), with a structure-exploiting
sequential quadratic programming method in the manner of acados' SQP:

- The decision variables are the final time and the controls; the states follow by
  forward simulation (the QP of multiple shooting, condensed).
- Every iteration evaluates small CasADi functions of one interval, ``(z_k, u_k, T)``,
  mapped over the intervals, and over (interval, member) pairs for each family, so only
  the members that exist cost anything: a padded problem is as fast as an exact one.
- The Hessian is the exact Hessian of the Lagrangian, assembled interval by interval and
  condensed; where it is not positive definite, a multiple of the active constraints'
  Gauss-Newton term is added, which keeps the exact curvature on their null space.
- Only the constraint rows that could become active enter the QP (rows farther than
  ``screen`` from their bound, measured along their gradient, stay out); every row is
  still checked at every iterate.
- The dense QP is solved by DAQP (from the CasADi wheel) through CasADi's zero-copy
  function buffers, with an elastic variable so that it is always feasible; a box trust
  region and the l1 merit function accept or shrink the steps, with a second-order
  correction against the Maratos effect.
- The relevance is the smooth profile rho~(g) in the iteration: on the feasible set it equals
  the paper's rule rho~(min(g, 0)), which is not twice differentiable at active rows.

It supports free or fixed final time, families, every penalty mode and relevance
function. Collocation needs :class:`~rcs_planner.core.solver.RcsSolver`.

This module holds the options and the solver's set-up; the buffered function calls and the
family maps are in :mod:`rcs_planner.core.sqp_calls`, the QP subproblem and its condensing in
:mod:`rcs_planner.core.sqp_qp`, and the iteration of one solve in
:mod:`rcs_planner.core.sqp_iteration`.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from rcs_planner.core.codegen import CompiledFunctions, UsesCompiled
from rcs_planner.core.ocp import FreeTime, MemberValues, OptimalControlProblem
from rcs_planner.core.sensitivity import SensitivityModel
from rcs_planner.core.solver import Guess, Result, RiskSettings, pick_best, solve_parameters
from rcs_planner.core.sqp_calls import _Call, _Family, qp_size
from rcs_planner.core.sqp_iteration import _Instance
from rcs_planner.core.transcription import MultipleShooting, ParameterLayout, total_rows

__all__ = ["SqpOptions", "SqpSolver", "qp_size"]


@dataclass
class SqpOptions:
    """Settings of the SQP solver."""

    #: iteration limit (one QP per iteration)
    max_iter: int = 200
    #: wall-time limit per solve in seconds, None for no limit
    max_time_s: float | None = None
    #: converged when no step entry exceeds tol times its variable's scale and the iterate is
    #: feasible, or when the QP predicts no decrease above rounding
    tol: float = 1e-8
    #: largest constraint violation of a solution
    feasibility_tol: float = 1e-7
    #: converged also when the Lagrangian's gradient (scaled, relative to the cost's) is this small
    kkt_tol: float = 1e-8
    #: rows whose value is below -screen times their gradient norm stay out of the QP
    screen: float = 2.0
    #: smallest eigenvalue kept when the Hessian's negative eigenvalues are clipped (relative to the largest)
    eig_floor: float = 1e-8
    #: Levenberg-Marquardt term added to the condensed Hessian
    regularization: float = 1e-6
    #: first trust radius, relative to each variable's scale (final time: itself; controls: their range)
    trust_radius: float = 0.5
    #: first trust radius of a warm start (with the previous solve's multipliers)
    warm_trust_radius: float = 0.1
    #: largest trust radius
    max_trust_radius: float = 4.0
    #: first penalty of the constraint violation in the merit function
    initial_penalty: float = 10.0
    #: print one line per iteration
    verbose: bool = False
    #: compile the solver's functions to C with the machine's C compiler, in the background and
    #: cached on disk by structure; solves use the interpreted functions until they are ready
    codegen: bool = False
    #: C compiler flags of the compiled functions
    codegen_flags: tuple[str, ...] = ("-O2",)

    def __post_init__(self) -> None:
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ValueError(f"sqp.max_iter: must be a positive integer, got {self.max_iter!r}")
        if self.max_time_s is not None and not (math.isfinite(self.max_time_s) and self.max_time_s > 0):
            raise ValueError(f"sqp.max_time_s: must be positive, got {self.max_time_s!r}")
        for name in ("tol", "feasibility_tol", "kkt_tol", "screen", "eig_floor", "regularization", "trust_radius",
                     "warm_trust_radius", "max_trust_radius", "initial_penalty"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"sqp.{name}: must be a positive number, got {value!r}")


class SqpSolver(UsesCompiled):
    """Builds the interval functions of a problem once and solves it by SQP for changing data.

    The interface is that of :class:`~rcs_planner.core.solver.RcsSolver`: :meth:`solve` takes
    data, guesses, nominal values, variances, the weight, a warm start, time bounds and
    members, and returns a :class:`~rcs_planner.core.solver.Result`.
    """

    def __init__(self, ocp: OptimalControlProblem, risk: RiskSettings | None = None,
                 transcription: MultipleShooting | None = None, options: SqpOptions | None = None) -> None:
        transcription = transcription or MultipleShooting()
        if not isinstance(transcription, MultipleShooting):
            raise ValueError("transcription: the SQP solver needs MultipleShooting; use RcsSolver for collocation")
        transcription._check()
        self.ocp = ocp
        self.risk = risk or RiskSettings()
        self.options = options or SqpOptions()
        self.transcription = transcription
        self.problem = ocp.finalize()
        self.model = SensitivityModel(self.problem, self.risk.mode, self.risk.relevance)
        #: the iteration's model: the smooth relevance profile, equal to the paper's rule where
        #: g <= 0, so the solutions are the same and the Hessian is continuous at active rows
        self._smooth = SensitivityModel(self.problem, self.risk.mode, self.risk.relevance, piecewise=False)
        self.layout = ParameterLayout.of(self.problem)
        self._names = {"state": ocp.layout("state"), "control": ocp.layout("control")}
        pf = self.problem
        self.N = transcription.intervals
        self.ns = transcription.substeps
        self.nz, self.nu = self.model.nz, pf.nu
        self.nw = self.nz + self.nu + 1
        self.free_time = isinstance(ocp.final_time, FreeTime)
        self.nv = (1 if self.free_time else 0) + self.N * self.nu
        self.ng = pf.ng
        self.ng_total = total_rows(self.model)
        self.n_params = pf.np_ + sum(f.count * f.nmp for f in pf.families)
        ulb, uub = ocp.bounds("control")
        self._ulb = np.asarray(ulb, float)
        self._uub = np.asarray(uub, float)
        self._build()
        self._compiled = CompiledFunctions(self._functions, tuple(self.options.codegen_flags)) \
            if self.options.codegen else None
        self._compiled_active = False
        # the fixed part of the condensing matrices: d(u_k, T) / dv
        M = np.zeros((self.N, self.nw, self.nv))
        off = 1 if self.free_time else 0
        for k in range(self.N):
            M[k, self.nz:self.nz + self.nu, off + k * self.nu: off + (k + 1) * self.nu] = np.eye(self.nu)
            if self.free_time:
                M[k, self.nw - 1, 0] = 1.0
        self._M0 = M
        self._qp: OrderedDict[tuple[int, int], _Call] = OrderedDict()

    # ---------------------------------------------------------------- symbolic set-up
    def _build(self) -> None:
        """The symbolic interval, member and terminal functions, by name (see :meth:`_install`)."""
        pf, model, N = self.problem, self._smooth, self.N
        nz, nu, nd, np_ = self.nz, self.nu, pf.nd, pf.np_
        z = ca.SX.sym("z", nz)
        u = ca.SX.sym("u", nu)
        T = ca.SX.sym("T")
        k = ca.SX.sym("k")
        d = ca.SX.sym("d", nd)
        p = ca.SX.sym("p", np_)
        alpha = ca.SX.sym("alpha")
        qw = ca.SX.sym("qw", np_)
        w = ca.vertcat(z, u, T)
        h = T / N
        z_end, points, quad = self.transcription.nodes(model, z, u, k * h, h, p, d)
        funcs: dict[str, ca.Function] = {}

        def add(name: str, inputs: list, outputs: list) -> None:
            funcs[name] = ca.Function(name, inputs, [ca.cse(ca.densify(o)) for o in outputs])

        # dynamics
        mu = ca.SX.sym("mu", nz)
        add("sqp_step", [z, u, T, k, d, p], [z_end])
        add("sqp_step_jac", [z, u, T, k, d, p], [z_end, ca.jacobian(z_end, w)])
        add("sqp_step_hess", [z, u, T, k, d, p, mu], [ca.hessian(ca.dot(mu, z_end), w)[0]])
        # the problem's own rows and costs (running cost and penalty of its rows)
        G = ca.vertcat(*[model.path(zz, p, tt, d) for zz, tt in points]) if pf.ng else ca.SX(0, 1)
        Lq, Pq = ca.SX(0), ca.SX(0)
        for zz, tt, weight in quad:
            L, pen = model.integrand(zz, u, p, tt, d, alpha, qw)
            Lq, Pq = Lq + weight * L, Pq + weight * pen
        lam = ca.SX.sym("lam", G.numel())
        cost = Lq + Pq
        args = [z, u, T, k, d, p, alpha, qw]
        add("sqp_base_deriv", args + [lam], [G, ca.jacobian(G, w), ca.gradient(cost, w),
                                             ca.hessian(cost + ca.dot(lam, G), w)[0]])
        add("sqp_base_val", args, [G, Lq, Pq])
        report = self.model  # results report the paper's rule
        add("sqp_base_knot", [z, p, k, T, d], [*report.histories(z, p, k * h, d), report.path(z, p, k * h, d)])
        # one member of each family
        self._family_specs = []
        for ft, ft_report in zip(model.families, report.families):
            ff = ft.family
            md = ca.SX.sym("md", ff.nmd)
            mp = ca.SX.sym("mp", ff.nmp)
            mq = ca.SX.sym("mq", ff.nmp)
            Gf = ca.vertcat(*[ft.path(zz, p, tt, d, md, mp) for zz, tt in points]) if ff.ng else ca.SX(0, 1)
            Pf = ca.SX(0)
            for zz, tt, weight in quad:
                Pf = Pf + weight * ft.integrand(zz, p, tt, d, md, mp, alpha, qw, mq)
            lam_f = ca.SX.sym("lam", Gf.numel())
            fargs = args + [md, mp, mq]
            add(f"sqp_{ff.name}_deriv", fargs + [lam_f], [Gf, ca.jacobian(Gf, w), ca.gradient(Pf, w),
                                                          ca.hessian(Pf + ca.dot(lam_f, Gf), w)[0]])
            add(f"sqp_{ff.name}_val", fargs, [Gf, Pf])
            tk = ca.SX.sym("tk")
            sg, sr = ft_report.histories(z, p, tk, d, md, mp)
            add(f"sqp_{ff.name}_knot", [z, p, tk, d, md, mp], [sg, sr, ft.path(z, p, tk, d, md, mp)])
            self._family_specs.append(ff)
        # terminal cost and constraint on (z_N, T); the initial state
        zN = ca.SX.sym("zN", nz)
        nu_psi = ca.SX.sym("nu", pf.psi.size1_out(0))
        phi = pf.phi(zN[: pf.nx], T, d)
        psi = pf.psi(zN[: pf.nx], T, d)
        wN = ca.vertcat(zN, T)
        self.npsi = psi.numel()
        # dynamics that do not depend on the state (z_next = z + F(u, T)): the condensing is a sum
        self._additive = bool(ca.is_equal(ca.simplify(ca.jacobian(z_end, z)), ca.SX.eye(nz), 10))
        add("sqp_terminal", [zN, T, d], [phi, ca.gradient(phi, wN), psi, ca.jacobian(psi, wN)])
        add("sqp_terminal_hess", [zN, T, d, nu_psi], [ca.hessian(phi + ca.dot(nu_psi, psi), wN)[0]])
        add("sqp_initial", [d], [model.augment_initial(pf.x0(d))])
        self._functions = funcs
        self._install(funcs)

    def _install(self, funcs: dict[str, ca.Function]) -> None:
        """Buffered calls of ``funcs`` (symbolic or compiled) and their maps over the intervals."""
        N = self.N
        reduce = [False, False, True, False, True, True]  # T, d, p are the same for every interval
        self._step = funcs["sqp_step"]
        self._rollout = _Call(funcs["sqp_step"].mapaccum("sqp_rollout", N, [0], [0]))
        self._step_jac = _Call(funcs["sqp_step_jac"].map(N, reduce, [False, False]))
        self._step_hess = _Call(funcs["sqp_step_hess"].map(N, reduce + [False], [False]))
        reduce = [False, False, True, False, True, True, True, True]
        self._base_deriv = _Call(funcs["sqp_base_deriv"].map(N, reduce + [False], [False] * 4))
        self._base_val = _Call(funcs["sqp_base_val"].map(N, reduce, [False, True, True]))
        self._base_knot = _Call(funcs["sqp_base_knot"].map(N + 1, [False, True, False, True, True], [False] * 4))
        self._families = [
            _Family(ff.name, ff.count, ff.block, ff.nmd, ff.nmp, ff.ng, funcs[f"sqp_{ff.name}_deriv"],
                    funcs[f"sqp_{ff.name}_val"], funcs[f"sqp_{ff.name}_knot"])
            for ff in self._family_specs
        ]
        self._terminal = _Call(funcs["sqp_terminal"])
        self._terminal_hess = _Call(funcs["sqp_terminal_hess"])
        self._initial = _Call(funcs["sqp_initial"])

    # ---------------------------------------------------------------- compiled functions
    def _use_compiled(self) -> None:
        """Swap in the compiled functions once they are built (between solves, never inside one)."""
        if self._compiled is not None and not self._compiled_active and self._compiled.ready():
            try:
                self._install(self._compiled.load())
            except RuntimeError as exc:  # a library that does not load: keep the interpreted functions
                self._compiled.error = f"cannot load {self._compiled.library}: {exc}"
                self._compiled = None
                return
            self._compiled_active = True

    # ---------------------------------------------------------------- data
    def parameters(self, data=None, nominal=None, variance=None, weight=None,
                   members: dict[str, MemberValues] | None = None) -> np.ndarray:
        """The parameter vector P = [d; p0; alpha; q; members], as :class:`RcsSolver` builds it."""
        return solve_parameters(self.ocp, self.problem, self.risk, data, nominal, variance, weight, members)

    def _bounds(self, time_bounds, final_controls: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
        lb = np.tile(self._ulb, self.N)
        ub = np.tile(self._uub, self.N)
        for name, (lo_c, hi_c) in (final_controls or {}).items():
            sl = self._names["control"].get(name)
            if sl is None:
                raise ValueError(f"final_controls: the problem has no control {name!r}")
            last = slice((self.N - 1) * self.nu + sl.start, (self.N - 1) * self.nu + sl.stop)
            lo_c, hi_c = float(lo_c), float(hi_c)
            if not (math.isfinite(lo_c) and math.isfinite(hi_c) and lo_c <= hi_c):
                raise ValueError(f"final_controls: {name}: need finite lower <= upper, got ({lo_c}, {hi_c})")
            lb[last] = np.maximum(lb[last], lo_c)
            ub[last] = np.minimum(ub[last], hi_c)
            if np.any(lb[last] > ub[last]):
                raise ValueError(f"final_controls: {name}: ({lo_c}, {hi_c}) is outside the control's bounds")
        if self.free_time:
            ft = self.ocp.final_time
            lo, hi = ft.lower, ft.upper
            if time_bounds is not None:
                lo, hi = (float(b) for b in time_bounds)
                if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
                    raise ValueError(f"time_bounds: need 0 < lower <= upper, got {time_bounds!r}")
            lb, ub = np.concatenate([[lo], lb]), np.concatenate([[hi], ub])
        elif time_bounds is not None:
            raise ValueError("time_bounds: the problem has a fixed final time")
        return lb, ub

    def _initial_v(self, guess: Guess | None, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
        guess = guess or Guess()
        ft = self.ocp.final_time
        if guess.u is None:
            U = np.tile(np.clip(0.5 * (np.maximum(self._ulb, -1e6) + np.minimum(self._uub, 1e6)),
                                self._ulb, self._uub), (self.N, 1))
        else:
            U = np.asarray(guess.u, float).reshape(self.N, self.nu)
        parts = [U.reshape(-1)]
        if self.free_time:
            T = float(guess.T) if guess.T is not None else ft.guess
            parts.insert(0, [T])
        v = np.concatenate(parts)
        if not np.all(np.isfinite(v)):
            raise ValueError("guess: values must be finite")
        return np.clip(v, lb, ub)

    # ---------------------------------------------------------------- solving
    def solve(
        self,
        data: dict | None = None,
        guess: Guess | Sequence[Guess] | None = None,
        nominal: dict | None = None,
        variance: dict | None = None,
        weight: float | None = None,
        warm_start: Result | None = None,
        time_bounds: tuple[float, float] | None = None,
        members: dict[str, MemberValues] | None = None,
        tol: float | None = None,
        feasibility_tol: float | None = None,
        max_iter: int | None = None,
        final_controls: dict[str, tuple[float, float]] | None = None,
    ) -> Result:
        """Solve for the given data; with several guesses, return the best solved one.

        ``warm_start`` is a previous :class:`Result` whose final time and controls start
        the iteration when no ``guess`` is given (and whose multipliers start the Hessian).
        ``tol``, ``feasibility_tol`` and ``max_iter`` replace the step and violation tolerances
        and the iteration limit of the options for this solve (a real-time update, or a start
        of a multi-start, may stop earlier). ``final_controls`` bounds named controls of the last
        interval for this solve (a goal heading, say). Invalid data raises ValueError; solver
        failures do not.
        """
        P = self.parameters(data, nominal, variance, weight, members)
        lb, ub = self._bounds(time_bounds, final_controls)
        self._use_compiled()
        if guess is None and warm_start is not None and warm_start.u is not None \
                and np.shape(warm_start.u) == (self.N, self.nu):
            guess = Guess(T=warm_start.T, u=warm_start.u)
        guesses = list(guess) if isinstance(guess, (list, tuple)) else [guess]
        problem = _Instance(self, P, lb, ub)
        duals = warm_start.solver_state if warm_start is not None and isinstance(warm_start.solver_state, dict) \
            else None
        results = [problem.solve(self._initial_v(g, lb, ub), duals, tol, feasibility_tol, max_iter) for g in guesses]
        best = pick_best(results)
        best.starts = len(results)
        return best

    def _qp_call(self, n: int, m: int) -> _Call:
        """The DAQP solver of a dense QP with ``n`` variables and ``m`` rows (the recent sizes are kept).

        ``n`` and ``m`` are sizes from :func:`qp_size`, so that a churning row count (screening keeps
        the rows that can be active) reuses a few solvers rather than filling the cache with one per count.
        """
        key = (n, m)
        call = self._qp.get(key)
        if call is None:
            qp = {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)}
            opts = {"error_on_fail": False, "daqp": {"primal_tol": 1e-11, "dual_tol": 1e-12}}
            call = _Call(ca.conic(f"sqp_qp_{n}_{m}", "daqp", qp, opts))
            self._qp[key] = call
            while len(self._qp) > 32:
                self._qp.popitem(last=False)
        self._qp.move_to_end(key)
        return call
