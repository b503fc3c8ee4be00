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
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from rcs_planner.core.codegen import CompiledFunctions
from rcs_planner.core.ocp import FreeTime, MemberValues, OptimalControlProblem
from rcs_planner.core.sensitivity import SensitivityModel
from rcs_planner.core.solver import Guess, Result, RiskSettings, Status, pick_best, solve_parameters
from rcs_planner.core.transcription import MultipleShooting, ParameterLayout, total_rows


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


# ----------------------------------------------------------------------------- buffered calls
class _Call:
    """A CasADi Function evaluated on preallocated numpy buffers (no conversions).

    ``inputs[i]`` and ``outputs[i]`` are flat arrays of the nonzeros of input / output i,
    column-major; a mapped input of n rows and M columns is ``inputs[i].reshape(M, n)``.
    """

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self._buffer, self._run = f.buffer()
        self.inputs = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, arr in enumerate(self.inputs):
            self._buffer.set_arg(i, arr)
        for i, arr in enumerate(self.outputs):
            self._buffer.set_res(i, arr)
        #: inputs and outputs by name
        self.input = {f.name_in(i): arr for i, arr in enumerate(self.inputs)}
        self.output = {f.name_out(i): arr for i, arr in enumerate(self.outputs)}

    def __call__(self) -> None:
        self._run()
        if self._buffer.ret() != 0:
            raise RuntimeError(f"{self.f.name()}: evaluation failed")


def _matrix_out(flat: np.ndarray, m: int, rows: int, cols: int) -> np.ndarray:
    """A mapped dense (rows x cols) output of m columns as an (m, rows, cols) view."""
    return flat.reshape(m, cols, rows).transpose(0, 2, 1)


def qp_size(size: int, least: int) -> int:
    """``size`` rounded up to a grid of four sizes per octave, at least ``least`` (solver sizes)."""
    if size <= least:
        return least
    step = max(least // 4, 1 << max(int(size - 1).bit_length() - 3, 0))
    return -(-size // step) * step


class _Family:
    """The interval functions of one family's member, and their maps by member count."""

    #: maps kept per member slot (the least recently used beyond is dropped): enough for every
    #: member count of each kind, so that a churning count allocates nothing once each count has
    #: been seen, and the memory is bounded by the slots
    MAPS_PER_SLOT = 4

    def __init__(self, name: str, count: int, block: int, nmd: int, nmp: int, ng: int,
                 deriv: ca.Function, val: ca.Function, knot: ca.Function) -> None:
        self.name, self.count, self.block, self.nmd, self.nmp, self.ng = name, count, block, nmd, nmp, ng
        self.deriv, self.val, self.knot = deriv, val, knot
        self._maps: OrderedDict[tuple[str, int], _Call] = OrderedDict()

    def call(self, kind: str, columns: int) -> _Call:
        """The buffered map of ``kind`` (deriv, val, knot) over ``columns`` columns."""
        key = (kind, columns)
        call = self._maps.get(key)
        if call is None:
            call = self._maps[key] = _Call(getattr(self, kind).map(columns))
            while len(self._maps) > self.MAPS_PER_SLOT * self.count + 8:
                self._maps.popitem(last=False)
        self._maps.move_to_end(key)
        return call


class SqpSolver:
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
    @property
    def codegen_status(self) -> str:
        """``off``, ``building``, ``ready``, ``active`` or ``failed: reason`` for the compiled functions."""
        if self._compiled is None:
            return "off"
        if self._compiled_active:
            return "active"
        if self._compiled.ready():
            return "ready"
        return f"failed: {self._compiled.error}" if self._compiled.error else "building"

    def wait_for_codegen(self, timeout: float | None = None) -> bool:
        """Block until the compiled functions are built (or ``timeout``); True when they will be used."""
        return self._compiled is not None and self._compiled.wait(timeout)

    def close(self) -> None:
        """Stop a compiled-code build still running in the background."""
        if self._compiled is not None:
            self._compiled.close()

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


class _Instance:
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

    def _linearize(self, v, cur, lam, nu, radius: float) -> "_Model":
        """The condensed QP model at ``v``: convexified Hessian, gradient, screened rows, terminal rows."""
        s, opt = self.s, self.s.options
        N, nz, nw, nv = s.N, s.nz, s.nw, s.nv
        T, Z, U = cur["T"], cur["Z"], cur["U"]
        # first and second derivatives of the rows and costs (the row multipliers are known),
        # first derivatives of the dynamics
        self._set_point([s._step_jac, s._base_deriv], Z, U, T)
        s._base_deriv.inputs[8][:] = lam[0].reshape(-1)
        s._step_jac()
        s._base_deriv()
        J = _matrix_out(s._step_jac.outputs[1], N, nz, nw)
        out = s._base_deriv.outputs
        JG = [_matrix_out(out[1], N, s.ns * s.ng, nw)[None]]
        grad = out[2].reshape(N, nw).copy()
        H = _matrix_out(out[3], N, nw, nw).copy()
        for (fam, active), calls, lf in zip(self.members, self.fam_calls, lam[1:]):
            n = active.shape[0]
            if calls is None:
                JG.append(np.zeros((0, N, s.ns * fam.ng, nw)))
                continue
            call = calls["deriv"]
            self._set_point([call], Z, U, T, n)
            call.inputs[11][:] = lf.reshape(-1)
            call()
            out = call.outputs
            JG.append(_matrix_out(out[1], n * N, s.ns * fam.ng, nw).reshape(n, N, s.ns * fam.ng, nw))
            grad += out[2].reshape(n, N, nw).sum(axis=0)
            H += _matrix_out(out[3], n * N, nw, nw).reshape(n, N, nw, nw).sum(axis=0)
        s._terminal.inputs[0][:] = Z[-1]
        s._terminal.inputs[1][:] = T
        s._terminal.inputs[2][:] = self.d
        s._terminal()
        grad_N = s._terminal.outputs[1].copy()
        Jpsi = s._terminal.outputs[3].reshape(nz + 1, s.npsi).T.copy()
        # dynamics multipliers: mu_{N-1} = d(phi + nu psi)/dz_N, mu_{k-1} = A_k' mu_k + d(cost_k + lam_k g_k)/dz_k
        gz = grad[:, :nz].copy()
        for jg, lb in zip(JG, [lam[0][None]] + lam[1:]):
            if jg.size:
                gz += np.matmul(lb[:, :, None, :], jg[..., :nz]).sum(axis=0)[:, 0, :]
        mu_end = grad_N[:nz] + Jpsi[:, :nz].T @ nu
        if s._additive:  # A_k = I: mu_{k-1} = mu_k + gz_k
            mu = mu_end + np.concatenate([np.cumsum(gz[:0:-1], axis=0)[::-1], np.zeros((1, nz))])
        else:
            mu = np.zeros((N, nz))
            mu[N - 1] = mu_end
            for k in range(N - 1, 0, -1):
                mu[k - 1] = J[k, :, :nz].T @ mu[k] + gz[k]
        self._set_point([s._step_hess], Z, U, T)
        s._step_hess.inputs[6][:] = mu.reshape(-1)
        s._step_hess()
        H += _matrix_out(s._step_hess.outputs[0], N, nw, nw)
        s._terminal_hess.inputs[0][:] = Z[-1]
        s._terminal_hess.inputs[1][:] = T
        s._terminal_hess.inputs[2][:] = self.d
        s._terminal_hess.inputs[3][:] = nu
        s._terminal_hess()
        HN = s._terminal_hess.outputs[0].reshape(nz + 1, nz + 1)
        # condensing: Phi_k = dz_k/dv, M_k = d(z_k, u_k, T)/dv
        M = s._M0.copy()
        if s._additive:  # Phi_k = sum over m < k of dz_{m+1}/d(u_m, T)
            B = J[:, :, nz:]  # (N, nz, nu + 1)
            off = 1 if s.free_time else 0
            Bu = B[:, :, : s.nu]
            lower = np.tril(np.ones((N, N)), -1)  # lower[k, m] = 1 for m < k
            for i in range(s.nu):
                M[:, :nz, off + i: off + N * s.nu: s.nu] = np.einsum("km,mz->kzm", lower, Bu[:, :, i])
            if s.free_time:
                M[:, :nz, 0] = lower @ B[:, :, s.nu]
            Phi = J[N - 1] @ M[N - 1]
        else:
            Phi = np.zeros((nz, nv))
            for k in range(N):
                M[k, :nz] = Phi
                Phi = J[k] @ M[k]
        MN = np.zeros((nz + 1, nv))
        MN[:nz] = Phi
        if s.free_time:
            MN[nz, 0] = 1.0
        Mf = M.reshape(N * nw, nv)
        Hc = Mf.T @ (H @ M).reshape(N * nw, nv) + MN.T @ (HN @ MN)
        Hc = 0.5 * (Hc + Hc.T)
        c = grad.reshape(-1) @ Mf + MN.T @ grad_N
        # rows that could become active: within reach of the trust region, and at most
        # ``screen`` gradient-lengths from their bound
        reach = np.abs(M) @ (radius * self.scale)  # (N, nw): how far each stage can move
        rows, rhs, where = [], [], []
        outside = 0.0
        for b, (jg, g) in enumerate(zip(JG, [cur["G"][0][None]] + cur["G"][1:])):
            if not g.size:
                continue
            bound = (np.abs(jg) @ reach[None, :, :, None])[..., 0]
            norms = np.sqrt(np.einsum("...i,...i->...", jg, jg))
            near = g > -np.minimum(bound, opt.screen * np.maximum(norms, 1e-12))
            sel = np.argwhere(near)
            if np.any(~near):
                outside += float(np.sum(np.maximum(g[~near], 0.0)))
            if not sel.size:
                continue
            jr = jg[sel[:, 0], sel[:, 1], sel[:, 2]]
            rows.append(np.matmul(jr[:, None, :], M[sel[:, 1]])[:, 0, :])
            rhs.append(-g[sel[:, 0], sel[:, 1], sel[:, 2]])
            where.append((b, sel))
        A_rows = np.concatenate(rows) if rows else np.zeros((0, nv))
        b_rows = np.concatenate(rhs) if rhs else np.zeros(0)
        A_psi = Jpsi @ MN
        # rows active at the last QP solution (positive multipliers), the terminal rows and
        # the bounds at which the variables sit
        blocks = [lam[0][None]] + lam[1:]
        active = [A_psi]
        offset = 0
        for b, sel in where:
            lv = blocks[b][sel[:, 0], sel[:, 1], sel[:, 2]]
            active.append(A_rows[offset: offset + lv.size][lv > 0.0])
            offset += lv.size
        at_bound = ((v - self.lb <= 1e-9 * self.scale) | (self.ub - v <= 1e-9 * self.scale)).astype(float)
        # start the shift ladder one below the last shift needed
        # (H itself is tried when the last one was positive definite, and every third iteration)
        self._linearizations += 1
        Hc, used = _convexify(Hc, np.concatenate(active), at_bound, opt.regularization, opt.eig_floor,
                              self._shift - 1, self._shift < 0 or self._linearizations % 3 == 1)
        self._shift = used
        return _Model(Hc, c, A_rows, b_rows, where, A_psi, cur["psi"].copy(), outside,
                      [np.zeros_like(g) for g in cur["G"]], max(cur["gmax"], cur["psimax"], 0.0))

    def _step(self, model: "_Model", v, radius: float, rho: float, trial: tuple | None = None):
        """The trust-region QP step: (d, linearised max violation, row multipliers, nu) or None.

        With ``trial`` = (values at v + d, d), the second-order correction: the rows' and
        terminal values at the trial point, less their linear change along d.
        """
        s = self.s
        lo = np.maximum(self.lb - v, -radius * self.scale)
        hi = np.minimum(self.ub - v, radius * self.scale)
        b_rows, psi = model.b_rows, model.psi
        if trial is not None:
            values, d0 = trial
            blocks = [values["G"][0][None]] + values["G"][1:]
            b_rows = -np.concatenate([blocks[b][sel[:, 0], sel[:, 1], sel[:, 2]] for b, sel in model.where]) \
                + model.A_rows @ d0 if model.where else b_rows
            psi = values["psi"] - model.A_psi @ d0
        got = None
        # the elastic variable's price must exceed the rows' multipliers (then a consistent QP
        # has sigma = 0); a nearly linear QP (little curvature) can make DAQP cycle: add curvature
        price = 10.0 * max(rho, 1.0)
        for extra in (0.0, 1e-3, 1e-1):
            for elastic in (False, True):
                got = self._solve_qp(model, lo, hi, price, elastic, b_rows, psi, extra)
                if got is not None and got[0][s.nv] > 1e-9 and \
                        float(np.sum(np.maximum(got[1][: model.rows], 0.0))) >= 0.99 * price:
                    again = self._solve_qp(model, lo, hi, 100.0 * price, elastic, b_rows, psi, extra)
                    got = again if again is not None else got
                if got is not None:
                    break
            if got is not None:
                break
        if got is None:
            return None
        x, lam_a, m_used = got
        nv, nr = s.nv, model.A_rows.shape[0]
        d = x[:nv]
        lam_new = [z.copy() for z in model.zeros]
        offset = 0
        for b, sel in model.where:
            count = sel.shape[0]
            vals = np.maximum(lam_a[offset: offset + count], 0.0)
            if b == 0:
                lam_new[0][sel[:, 1], sel[:, 2]] = vals
            else:
                lam_new[b][sel[:, 0], sel[:, 1], sel[:, 2]] = vals
            offset += count
        nu_new = lam_a[nr: nr + s.npsi].copy()
        if m_used > nr + s.npsi:
            nu_new += lam_a[nr + s.npsi: m_used]
        # the l1 violation of the linearised rows (the rows left out keep their current violation)
        lin = float(np.sum(np.maximum(model.A_rows @ d - b_rows, 0.0))) + float(np.sum(np.abs(psi + model.A_psi @ d)))
        lin += model.outside
        # first-order optimality at v with these multipliers: the Lagrangian's gradient, less
        # what the bounds at which variables sit can take up
        r = model.c + model.A_rows.T @ np.maximum(lam_a[:nr], 0.0) + model.A_psi.T @ nu_new
        at_lower, at_upper = v - self.lb <= 1e-9 * self.scale, self.ub - v <= 1e-9 * self.scale
        r = np.where((at_lower & (r > 0.0)) | (at_upper & (r < 0.0)), 0.0, r)
        kkt = float(np.max(np.abs(r) * self.scale, initial=0.0)) / (
            1.0 + float(np.max(np.abs(model.c) * self.scale, initial=0.0)))
        self.kkt = kkt
        return d, lin, lam_new, nu_new, float(np.max(x[nv:]))

    def _solve_qp(self, model: "_Model", lo, hi, price: float, elastic_terminal: bool, b_rows, psi,
                  extra: float = 0.0):
        """The elastic QP: min c'd + d'Hd/2 + price (sigma + sum s), rows + A d <= sigma, terminal
        rows exact (or within sigma when ``elastic_terminal``); (solution [d; sigma; s], row
        multipliers, rows used) or None. Each row violated now has a slack s of its own (the l1
        model of the merit function); the others share sigma.

        Variables at a bound that the gradient pushes against it are left out of the QP (most
        controls sit at a bound, and the dense QP's cost grows with the square of its size);
        their multipliers are checked afterwards, and a variable that would leave its bound is
        put back and the QP solved again.
        """
        s, opt = self.s, self.s.options
        nv, npsi = s.nv, s.npsi
        nr = model.A_rows.shape[0]
        m = nr + (2 if elastic_terminal else 1) * npsi
        violated = np.flatnonzero(b_rows < 0.0)
        k = violated.size
        n = nv + 1 + k
        Hq = np.zeros((n, n))
        Hq[:nv, :nv] = model.H
        if extra:
            Hq[np.diag_indices(nv)] += extra / self.scale ** 2
        # curvature of the elastic variables: their price over the largest violation they may take
        # up; a tiny curvature beside a large price ruins the dual active-set QP's conditioning
        elastic_diag = np.arange(nv, n)
        Hq[elastic_diag, elastic_diag] = price / (1e-3 + model.viol_max)
        gq = np.concatenate([model.c, np.full(1 + k, price)])
        A = np.zeros((m, n))
        lba = np.full(m, -np.inf)
        uba = np.full(m, np.inf)
        A[:nr, :nv] = model.A_rows
        A[:nr, nv] = -1.0
        A[violated, nv] = 0.0
        A[violated, nv + 1 + np.arange(k)] = -1.0
        uba[:nr] = b_rows
        A[nr: nr + npsi, :nv] = model.A_psi
        if elastic_terminal:
            A[nr: nr + npsi, nv] = -1.0
            uba[nr: nr + npsi] = -psi
            A[nr + npsi:, :nv] = model.A_psi
            A[nr + npsi:, nv] = 1.0
            lba[nr + npsi:] = -psi
        else:
            lba[nr: nr + npsi] = uba[nr: nr + npsi] = -psi
        lbx = np.concatenate([lo, np.zeros(1 + k)])
        ubx = np.concatenate([hi, np.full(1 + k, np.inf)])
        # pinned: at the upper bound with a falling cost, or at the lower one with a rising cost
        pinned = np.zeros(n, dtype=bool)
        pinned[:nv] = ((hi <= 0.0) & (model.c < 0.0)) | ((lo >= 0.0) & (model.c > 0.0))
        x = lam_a = None
        for _ in range(4):
            free = ~pinned
            got = self._dense_qp(Hq[np.ix_(free, free)], gq[free], A[:, free], lba, uba, lbx[free], ubx[free])
            if got is None:
                return None
            xf, lam_a = got
            x = np.zeros(n)
            x[free] = xf
            x[pinned] = np.where(ubx[pinned] <= 0.0, ubx[pinned], lbx[pinned])
            # the pinned variables' multipliers: r = c + H x + A' lam must push them onto their bound
            r = gq + Hq @ x + A.T @ lam_a
            tol = 1e-9 * (1.0 + np.abs(gq))
            leave = pinned & (((ubx <= 0.0) & (r > tol)) | ((lbx >= 0.0) & (ubx > 0.0) & (r < -tol)))
            if not np.any(leave):
                break
            pinned &= ~leave
        else:
            return None
        slack = 1e-4 * (1.0 + hi - lo)  # DAQP meets the bounds to its tolerance
        if not np.all(np.isfinite(x)) or np.any(x[:nv] < lo - slack) or np.any(x[:nv] > hi + slack) \
                or x[nv] < -1e-6:
            if opt.verbose:
                print(f"   QP solution rejected: finite={np.all(np.isfinite(x))} "
                      f"below={float(np.max(lo - x[:nv])):.2e} above={float(np.max(x[:nv] - hi)):.2e} "
                      f"sigma={x[nv]:.2e} elastic={elastic_terminal} extra={extra}")
            return None  # not a solution of this QP
        x[:nv] = np.clip(x[:nv], lo, hi)
        if not elastic_terminal:
            residual = np.max(np.abs(psi + model.A_psi @ x[:nv]), initial=0.0)
            if residual > 1e-6 * (1.0 + np.max(np.abs(psi), initial=0.0)):
                if opt.verbose:
                    print(f"   terminal rows not met: residual {residual:.2e}")
                return None  # the terminal rows cannot be met within the trust region
        return x, lam_a, m

    def _dense_qp(self, H, g, A, lba, uba, lbx, ubx):
        """DAQP on one dense QP; (x, row multipliers) or None.

        The rows are padded to the solver's size with free rows.
        """
        n, m = H.shape[0], A.shape[0]
        qp = self.s._qp_call(n, qp_size(m, 16))
        M = qp.f.size1_in("a")
        inputs = qp.input
        inputs["h"][:] = H.reshape(-1, order="F")
        inputs["g"][:] = g
        a = inputs["a"].reshape(n, M).T  # a view of the column-major buffer
        a[:m] = A
        a[m:] = 0.0
        inputs["lba"][:m] = lba
        inputs["uba"][:m] = uba
        inputs["lba"][m:] = -np.inf
        inputs["uba"][m:] = np.inf
        inputs["lbx"][:] = lbx
        inputs["ubx"][:] = ubx
        try:
            qp()
        except RuntimeError:
            return None
        x = qp.output["x"]
        if not np.all(np.isfinite(x)):
            return None
        return x.copy(), qp.output["lam_a"][:m].copy()

    # ------------------------------------------------------------ result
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


@dataclass
class _Model:
    """The condensed QP model of one SQP iteration."""

    H: np.ndarray
    c: np.ndarray
    A_rows: np.ndarray
    b_rows: np.ndarray
    where: list
    A_psi: np.ndarray
    psi: np.ndarray
    #: l1 violation of the rows left out of the QP
    outside: float
    zeros: list
    #: largest violation at the linearisation point
    viol_max: float = 0.0

    @property
    def rows(self) -> int:
        """Inequality rows in the QP."""
        return int(self.A_rows.shape[0])


#: the largest penalty of the violation in the merit function
_MAX_PENALTY = 1e8

#: multiples of the identity (relative to the Hessian's scale) tried in turn by :func:`_convexify`
_SHIFTS = (0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)


def _convexify(H: np.ndarray, A_active: np.ndarray, at_bound: np.ndarray, regularization: float, floor: float,
               first_shift: int = 0, try_plain: bool = True) -> tuple[np.ndarray, int]:
    """A positive definite stand-in for the condensed Hessian ``H`` of the Lagrangian, and the
    index of the shift it needed (-1: ``H`` itself was positive definite).

    ``H`` itself when it is positive definite. Otherwise H + gamma (A'A + E'E) over the active
    constraint rows ``A_active`` and the variables at a bound (``at_bound``, E the unit rows): on
    their null space (where a local minimum's reduced Hessian is positive) the QP sees the exact
    curvature, so the iteration keeps its fast local convergence. Where that is not enough, a
    multiple of the identity is added, the smallest of :data:`_SHIFTS` from ``first_shift`` on
    (consecutive iterations need similar shifts); as a last resort the negative eigenvalues are
    clipped.
    """
    n = H.shape[0]
    # relative to the largest curvature: a dual active-set QP solver loses accuracy when the
    # smallest curvature is many orders below the largest
    diag = np.diag_indices(n)
    regularization = max(regularization, 1e-7 * float(np.max(np.abs(H[diag]), initial=0.0)))
    if try_plain:
        candidate = H.copy()
        candidate[diag] += regularization
        try:
            np.linalg.cholesky(candidate)
            return candidate, -1
        except np.linalg.LinAlgError:
            pass
    scale = max(1.0, float(np.max(np.sum(np.abs(H), axis=1))))
    if A_active.size:
        A = A_active / np.sqrt(np.maximum(np.einsum("ij,ij->i", A_active, A_active), 1e-300))[:, None]
        base = H + (10.0 * scale) * (A.T @ A)
    else:
        base = H.copy()
    base[diag] += 10.0 * scale * at_bound + regularization
    for index in range(max(first_shift, 0), len(_SHIFTS)):
        candidate = base.copy()
        candidate[diag] += _SHIFTS[index] * scale
        try:
            np.linalg.cholesky(candidate)
            return candidate, index
        except np.linalg.LinAlgError:
            continue
    ev, V = np.linalg.eigh(H)
    ev = np.maximum(ev, floor * max(float(np.max(np.abs(ev))), 1e-300))
    candidate = (V * ev) @ V.T
    candidate[diag] += regularization
    return candidate, len(_SHIFTS)
