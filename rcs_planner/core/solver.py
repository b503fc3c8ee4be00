"""Ipopt solves of the desensitized problem, built once and re-solved with new data.

:class:`RcsSolver` augments a problem with its sensitivity states, transcribes it and
builds the Ipopt solver once. Every :meth:`RcsSolver.solve` then only sets the NLP
parameters (data, nominal parameters, weight) and the initial guess. Solver failure
never raises: the :class:`Result` carries a :class:`Status`.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np

from rcs_planner.core.codegen import CompiledNlp, UsesCompiled
from rcs_planner.core.ocp import FreeTime, MemberValues, OptimalControlProblem, member_block
from rcs_planner.core.relevance import DEFAULT_RELEVANCE, check_relevance
from rcs_planner.core.sensitivity import SensitivityModel, check_mode
from rcs_planner.core.transcription import MultipleShooting, ParameterLayout, TranscribedProblem, knot_terms, total_rows


class Status(enum.Enum):
    """Outcome of a solve."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    ITERATION_LIMIT = "iteration_limit"
    TIME_LIMIT = "time_limit"
    FAILED = "failed"


_IPOPT_STATUS = {
    "Solve_Succeeded": Status.SOLVED,
    "Solved_To_Acceptable_Level": Status.SOLVED,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
}


def ipopt_status(return_status: str) -> Status:
    """The :class:`Status` of an Ipopt ``return_status`` (anything unlisted is ``FAILED``)."""
    return _IPOPT_STATUS.get(return_status, Status.FAILED)


@dataclass
class RiskSettings:
    """The sensitivity penalty added to the nominal cost."""

    #: penalty mode: ``none``, ``rcs``, ``constraint_sensitivity`` or ``doc``
    mode: str = "rcs"
    #: alpha, Q = alpha * diag(q); changeable per solve without a rebuild
    weight: float = 1.0
    #: relevance function name (see :mod:`rcs_planner.core.relevance`), ``rcs`` mode only
    relevance: str = DEFAULT_RELEVANCE
    #: ``identity`` (q = 1 for an uncertain parameter, 0 for one with variance 0) or ``variance``
    #: (q = the parameter variances)
    q_scaling: str = "identity"

    def __post_init__(self) -> None:
        check_mode(self.mode, "risk.mode")
        check_relevance(self.relevance, "risk.relevance")
        check_weight(self.weight)
        if self.q_scaling not in ("identity", "variance"):
            raise ValueError(f"risk.q_scaling: expected 'identity' or 'variance', got {self.q_scaling!r}")


def check_weight(weight: float, field_name: str = "risk.weight") -> float:
    """Return ``weight`` as float if finite and non-negative, else raise ValueError."""
    try:
        value = float(weight)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{field_name}: expected a number, got {weight!r}") from exc
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{field_name}: must be finite and non-negative, got {weight!r}")
    return value


@dataclass
class SolverOptions:
    """Ipopt settings."""

    #: Ipopt iteration limit
    max_iter: int = 500
    #: wall-time limit per solve in seconds, None for no limit
    max_time_s: float | None = None
    #: convergence tolerance
    tol: float = 1e-8
    #: print Ipopt's output (banner and iterations)
    verbose: bool = False
    #: extra Ipopt options, passed through as ``{"name": value}``
    ipopt: dict = field(default_factory=dict)
    #: compile the NLP functions to C (built in the background, cached on disk by structure)
    codegen: bool = False
    #: C compiler flags of the compiled functions
    codegen_flags: tuple[str, ...] = ("-O1",)

    def __post_init__(self) -> None:
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ValueError(f"solver.max_iter: must be a positive integer, got {self.max_iter!r}")
        if self.max_time_s is not None and not (math.isfinite(self.max_time_s) and self.max_time_s > 0):
            raise ValueError(f"solver.max_time_s: must be positive, got {self.max_time_s!r}")
        if not (math.isfinite(self.tol) and self.tol > 0):
            raise ValueError(f"solver.tol: must be positive, got {self.tol!r}")


@dataclass
class Guess:
    """An initial guess: final time, states at the N + 1 knots and controls on the N intervals.

    ``x`` is (N + 1, nx) and ``u`` is (N, nu); either may be None (the initial state held
    constant, controls at the middle of their bounds). Sensitivity states are filled in by
    integrating along the guess.
    """

    T: float | None = None
    x: np.ndarray | None = None
    u: np.ndarray | None = None


@dataclass
class Result:
    """A solve's outcome, solution, statistics and sensitivity histories."""

    status: Status
    return_status: str
    T: float
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    cost: float
    nominal_cost: float
    penalty_cost: float
    iterations: int
    solve_time: float
    S: np.ndarray
    S_g: np.ndarray
    S_r: np.ndarray
    g: np.ndarray
    t_dense: np.ndarray
    g_dense: np.ndarray
    max_violation: float
    w: np.ndarray = field(repr=False, default=None)
    lam_w: np.ndarray = field(repr=False, default=None)
    lam_g: np.ndarray = field(repr=False, default=None)
    starts: int = 1
    names: dict = field(default_factory=dict, repr=False)
    #: solver-specific data for a warm start (the SQP solver's multipliers)
    solver_state: object = field(default=None, repr=False)
    #: where the time went (the SQP solver: seconds in ``linearize``, ``qp``, ``values``, and the
    #: inequality ``rows`` of the problem and ``qp_rows``, the most any QP held)
    timing: dict = field(default_factory=dict, repr=False)

    @property
    def success(self) -> bool:
        """True when Ipopt converged to a feasible optimum."""
        return self.status is Status.SOLVED

    def state(self, name: str) -> np.ndarray:
        """Knot values of one named state, shape (N + 1,) or (N + 1, size)."""
        sl = self.names["state"][name]
        out = self.x[:, sl]
        return out[:, 0] if out.shape[1] == 1 else out

    def control(self, name: str) -> np.ndarray:
        """Interval values of one named control, shape (N,) or (N, size)."""
        sl = self.names["control"][name]
        out = self.u[:, sl]
        return out[:, 0] if out.shape[1] == 1 else out

    def penalty_integral(self, target: str = "S_r") -> float:
        """Trapezoidal integral over the knots of sum of squares of ``S``, ``S_g`` or ``S_r``."""
        sq = squared_norms(getattr(self, target))
        return float(np.sum(0.5 * (sq[1:] + sq[:-1]) * np.diff(self.t)))


def squared_norms(history: np.ndarray) -> np.ndarray:
    """The squared Frobenius norm at each knot of a (K, rows, cols) history: ||vec S_r(t_k)||^2."""
    history = np.asarray(history, dtype=float)
    return np.sum(history.reshape(history.shape[0], -1) ** 2, axis=1)


_QUIET = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
_WARM = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_bound_frac": 1e-9,
    "ipopt.warm_start_slack_bound_push": 1e-9,
    "ipopt.warm_start_slack_bound_frac": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
    "ipopt.mu_init": 1e-4,
}


#: derivative functions a second Ipopt instance of the same NLP takes from the first:
#: nlpsol option -> the first instance's function
_SHARED_DERIVATIVES = {"grad_f": "nlp_grad_f", "jac_g": "nlp_jac_g", "hess_lag": "nlp_hess_l"}


class RcsSolver(UsesCompiled):
    """Builds the desensitized NLP of a problem once and solves it for changing data.

    ``transcription`` is a :class:`~rcs_planner.core.transcription.MultipleShooting` (default)
    or :class:`~rcs_planner.core.transcription.DirectCollocation`.
    """

    def __init__(
        self,
        ocp: OptimalControlProblem,
        risk: RiskSettings | None = None,
        transcription=None,
        options: SolverOptions | None = None,
    ) -> None:
        self.ocp = ocp
        self.risk = risk or RiskSettings()
        self.options = options or SolverOptions()
        self.transcription = transcription or MultipleShooting()
        self.problem = ocp.finalize()
        self.model = SensitivityModel(self.problem, self.risk.mode, self.risk.relevance)
        self.tp: TranscribedProblem = self.transcription.transcribe(ocp, self.model)
        self._solvers: dict[bool, ca.Function] = {}
        self._names = {"state": ocp.layout("state"), "control": ocp.layout("control")}
        N = self.tp.intervals
        self.layout = ParameterLayout.of(self.problem)
        self._knots = knot_terms(self.model).map(N + 1)
        self._compiled = CompiledNlp(self.tp.nlp, tuple(self.options.codegen_flags)) if self.options.codegen else None
        self._compiled_active = False
        self._solver(warm=False)

    # ---------------------------------------------------------------- internals
    def _solver(self, warm: bool) -> ca.Function:
        if self._compiled is not None and not self._compiled_active and self._compiled.ready():
            self._solvers.clear()  # swap the interpreted functions for the compiled ones
            self._compiled_active = True
        if warm not in self._solvers:
            opts = {"expand": True, "ipopt.max_iter": self.options.max_iter, "ipopt.tol": self.options.tol}
            opts["ipopt.acceptable_tol"] = max(1e-6, self.options.tol)
            if not self.options.verbose:
                opts.update(_QUIET)
            if self.options.max_time_s is not None:
                opts["ipopt.max_wall_time"] = float(self.options.max_time_s)
            if warm:
                opts.update(_WARM)
            opts.update({f"ipopt.{k}" if not k.startswith("ipopt.") else k: v for k, v in self.options.ipopt.items()})
            other = self._solvers.get(not warm)
            if other is not None:
                # the derivative functions of the other instance (same NLP, other Ipopt options):
                # generating them again would take most of the build time
                opts.update({key: other.get_function(name) for key, name in _SHARED_DERIVATIVES.items()})
            name = f"{self.ocp.name}_{'warm' if warm else 'cold'}"
            if self._compiled_active:
                opts.pop("expand")
                self._solvers[warm] = ca.nlpsol(name, "ipopt", str(self._compiled.library), opts)
            else:
                self._solvers[warm] = ca.nlpsol(name, "ipopt", self.tp.nlp, opts)
        return self._solvers[warm]

    def parameters(self, data=None, nominal=None, variance=None, weight=None,
                   members: dict[str, MemberValues] | None = None) -> np.ndarray:
        """The NLP parameter vector P = [d; p0; alpha; q; members] for the given data."""
        return solve_parameters(self.ocp, self.problem, self.risk, data, nominal, variance, weight, members)

    def initial_state(self, P: np.ndarray) -> np.ndarray:
        """Initial state x(0) for the parameter vector P."""
        return np.asarray(self.problem.x0(P[: self.problem.nd])).reshape(-1)

    def pack_guess(self, guess: Guess | None, P: np.ndarray) -> np.ndarray:
        """Decision vector for ``guess``, with sensitivity states integrated along it."""
        guess = guess or Guess()
        N, nx, nu = self.tp.intervals, self.problem.nx, self.problem.nu
        ft = self.ocp.final_time
        T = float(guess.T) if guess.T is not None else (ft.guess if isinstance(ft, FreeTime) else ft)
        if isinstance(ft, FreeTime):
            T = min(max(T, ft.lower), ft.upper)
        x0 = self.initial_state(P)
        X = np.tile(x0, (N + 1, 1)) if guess.x is None else np.asarray(guess.x, float).reshape(N + 1, nx)
        if guess.u is None:
            lb, ub = self.ocp.bounds("control")
            Uv = np.tile(np.clip(0.5 * (np.maximum(lb, -1e6) + np.minimum(ub, 1e6)), lb, ub), (N, 1))
        else:
            Uv = np.asarray(guess.u, float).reshape(N, nu)
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Uv)) and math.isfinite(T)):
            raise ValueError("guess: values must be finite")
        Z = np.zeros((N + 1, self.model.nz))
        Z[:, :nx] = X
        if self.model.n_sens:
            # integrate the sensitivity part interval by interval along the guessed states
            z0 = np.concatenate([x0, np.zeros(self.model.n_sens)])
            sim = np.asarray(self.tp.propagate(z0, Uv.T, T, P)).T
            Z[:, nx:] = sim[:, nx:]
        return self.tp.pack(T, Z, Uv)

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
    ) -> Result:
        """Solve for the given data; with several guesses, return the best solved one.

        ``warm_start`` is a previous :class:`Result` of this solver whose primal and dual
        solution start Ipopt (``warm_start_init_point``); a ``guess`` given with it
        replaces its primal part. A result whose solution does not fit this NLP (another
        problem's rows, another solver's result) starts a cold solve from its final time,
        states and controls when their shapes fit. ``time_bounds`` overrides the free final
        time's bounds for this solve. ``members`` gives the members of each family that exist
        (the rest are inactive). Invalid data raises ValueError; solver failures do not.
        """
        P = self.parameters(data, nominal, variance, weight, members)
        lbw, ubw = self.tp.lbw, self.tp.ubw
        if time_bounds is not None:
            if not isinstance(self.ocp.final_time, FreeTime):
                raise ValueError("time_bounds: the problem has a fixed final time")
            lo, hi = (float(b) for b in time_bounds)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
                raise ValueError(f"time_bounds: need 0 < lower <= upper, got {time_bounds!r}")
            lbw, ubw = lbw.copy(), ubw.copy()
            index_T = self.tp.index("T")
            lbw[index_T], ubw[index_T] = lo, hi
        guesses = list(guess) if isinstance(guess, (list, tuple)) else [guess]
        results = [self._solve_one(P, g, warm_start, lbw, ubw) for g in guesses]
        best = pick_best(results)
        best.starts = len(results)
        return best

    def _warm_fits(self, warm: Result | None) -> bool:
        """True when ``warm`` holds a primal and dual solution of this NLP's sizes."""
        if warm is None or warm.w is None or warm.lam_w is None or warm.lam_g is None:
            return False
        n_w, n_g = self.tp.lbw.size, self.tp.lbg.size
        return warm.w.size == n_w and warm.lam_w.size == n_w and warm.lam_g.size == n_g

    def _primal_guess(self, warm: Result) -> Guess | None:
        """The final time, states and controls of ``warm`` as a guess, when their shapes fit this problem."""
        N, nx, nu = self.tp.intervals, self.problem.nx, self.problem.nu
        T, x, u = warm.T, warm.x, warm.u
        if x is None or u is None or np.shape(x) != (N + 1, nx) or np.shape(u) != (N, nu):
            return None
        if not (math.isfinite(T) and np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
            return None
        return Guess(T=T, x=x, u=u)

    def _solve_one(self, P, guess: Guess | None, warm: Result | None, lbw, ubw) -> Result:
        warm_ok = self._warm_fits(warm)
        if guess is None and warm is not None and not warm_ok:
            # a result of another NLP (other rows or sizes, or another solver's): its multipliers
            # cannot start Ipopt, but its primal part still can
            guess = self._primal_guess(warm)
        w0 = self.pack_guess(guess, P) if guess is not None or not warm_ok else warm.w
        w0 = np.clip(w0, lbw, ubw)
        args = {"x0": w0, "p": P, "lbx": lbw, "ubx": ubw, "lbg": self.tp.lbg, "ubg": self.tp.ubg}
        if warm_ok:
            args["lam_x0"] = warm.lam_w
            args["lam_g0"] = warm.lam_g
        solver = self._solver(warm=warm_ok)
        start = time.perf_counter()
        try:
            sol = solver(**args)
        except RuntimeError as exc:  # CasADi raises on NaN evaluations
            return self._failed(P, w0, str(exc), time.perf_counter() - start)
        elapsed = time.perf_counter() - start
        stats = solver.stats()
        status = ipopt_status(stats.get("return_status", ""))
        return self._result(P, sol, stats, status, elapsed, lbw, ubw)

    def _violation(self, w: np.ndarray, g: np.ndarray, lbw, ubw) -> float:
        tp = self.tp
        return max(
            float(np.max(np.maximum(tp.lbg - g, 0.0), initial=0.0)),
            float(np.max(np.maximum(g - tp.ubg, 0.0), initial=0.0)),
            float(np.max(np.maximum(lbw - w, 0.0), initial=0.0)),
            float(np.max(np.maximum(w - ubw, 0.0), initial=0.0)),
        )

    def _result(self, P, sol, stats, status: Status, elapsed: float, lbw, ubw) -> Result:
        w = np.asarray(sol["x"]).reshape(-1)
        g = np.asarray(sol["g"]).reshape(-1)
        viol = self._violation(w, g, lbw, ubw)
        if status is Status.SOLVED and viol > 1e-5:
            status = Status.FAILED
        return self._unpack(
            P, w, status, stats.get("return_status", "unknown"), int(stats.get("iter_count", 0)), elapsed, viol,
            np.asarray(sol["lam_x"]).reshape(-1), np.asarray(sol["lam_g"]).reshape(-1),
        )

    def _failed(self, P, w0, message: str, elapsed: float) -> Result:
        return self._unpack(P, w0, Status.FAILED, message.splitlines()[0][:200] if message else "error", 0,
                            elapsed, math.inf, None, None)

    def _unpack(self, P, w, status, return_status, iterations, elapsed, viol, lam_w, lam_g) -> Result:
        pf, N = self.problem, self.tp.intervals
        out = self.tp.outputs(w, P)
        T = float(out[0])
        Z = np.asarray(out[1]).T
        U = np.asarray(out[2]).T.reshape(N, pf.nu)
        t = np.linspace(0.0, T, N + 1)
        d = P[: pf.nd]
        p0 = P[pf.nd : pf.nd + pf.np_]
        ng, n_par = total_rows(self.model), pf.np_ + sum(f.count * f.nmp for f in pf.families)
        qw = P[pf.nd + pf.np_ + 1: self.layout.members_start]
        S, Sg, Sr, gk = self._knots(Z.T, p0, t.reshape(1, -1), d, qw, P[self.layout.members_start:])
        S = _stack_maps(S, N + 1, pf.nx, n_par)
        Sg = _stack_maps(Sg, N + 1, ng, n_par)
        Sr = _stack_maps(Sr, N + 1, ng, n_par)
        gk = np.asarray(gk).T.reshape(N + 1, ng)
        g_dense = np.asarray(out[6]).T.reshape(-1, ng) if ng else np.zeros((np.asarray(out[5]).size, 0))
        nominal, penalty = float(out[3]), float(out[4])
        return Result(
            status=status,
            return_status=return_status,
            T=T,
            t=t,
            x=Z[:, : pf.nx],
            u=U,
            cost=nominal + penalty,
            nominal_cost=nominal,
            penalty_cost=penalty,
            iterations=iterations,
            solve_time=elapsed,
            S=S,
            S_g=Sg,
            S_r=Sr,
            g=gk,
            t_dense=np.asarray(out[5]).reshape(-1),
            g_dense=g_dense,
            max_violation=viol,
            w=w,
            lam_w=lam_w,
            lam_g=lam_g,
            names=self._names,
        )


def solve_parameters(ocp: OptimalControlProblem, problem, risk: RiskSettings, data=None, nominal=None,
                     variance=None, weight=None, members: dict[str, MemberValues] | None = None) -> np.ndarray:
    """The parameter vector P = [d; p0; alpha; q; members] of one solve; raises ValueError naming the key."""
    d = ocp.data_vector(data)
    p0 = ocp.parameter_vector(nominal, "nominal")
    alpha = check_weight(risk.weight if weight is None else weight)
    # a parameter without a variance counts as 1; one with variance 0 is certain (weight 0)
    var = ocp.parameter_vector(variance, "variance")
    q = var if risk.q_scaling == "variance" else (var > 0.0).astype(float)
    members = dict(members or {})
    blocks = []
    for ff in problem.families:
        blocks.append(member_block(ff, members.pop(ff.name, None), risk.q_scaling).reshape(-1))
    if members:
        raise ValueError(f"members: unknown famil(ies) {sorted(members)}; known: {[f.name for f in problem.families]}")
    return np.concatenate([d, p0, [alpha], q, *blocks])


def _stack_maps(value, n: int, rows: int, cols: int) -> np.ndarray:
    """Turn a mapped (rows x n*cols) output into an (n, rows, cols) array."""
    if not (rows and cols):
        return np.zeros((n, rows, cols))
    arr = np.asarray(ca.DM(value).full()).reshape(rows, n, cols)
    return np.transpose(arr, (1, 0, 2))


_STATUS_RANK = {
    Status.SOLVED: 0,
    Status.ITERATION_LIMIT: 1,
    Status.TIME_LIMIT: 2,
    Status.INFEASIBLE: 3,
    Status.FAILED: 4,
}


def pick_best(results: Sequence[Result]) -> Result:
    """The solved result of lowest total cost; if none solved, the least violating one."""
    solved = [r for r in results if r.status is Status.SOLVED]
    if solved:
        return min(solved, key=lambda r: r.cost)
    return min(results, key=lambda r: (r.max_violation, _STATUS_RANK[r.status]))
