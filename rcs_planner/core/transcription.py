"""Transcriptions of the augmented optimal control problem into an NLP.

Two swappable methods, in the manner of rockit's ``MultipleShooting``/``DirectCollocation``:

- :class:`MultipleShooting`: direct multiple shooting, RK4 with ``substeps`` steps per
  interval; path constraints at every sub-step, so they hold between knots too.
- :class:`DirectCollocation`: Legendre-Gauss-Radau collocation of ``degree`` points per
  interval; path constraints at every collocation point.

Both take the controls piecewise constant on ``intervals`` equal intervals of [0, T],
with T fixed or a decision variable. Changing data (the problem's data, the nominal
parameters p0, the weight alpha, the per-parameter weights q and the members of each
family) enter as one NLP parameter vector P = [d; p0; alpha; q; members], so the NLP is
built once per structure. A family contributes ``count`` blocks [active; md; mp0; mq] to
P; an inactive member's rows are the constant -1 and its penalty is zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from rcs_planner.core.ocp import FreeTime, OptimalControlProblem
from rcs_planner.core.sensitivity import SensitivityModel


@dataclass
class TranscribedProblem:
    """An NLP with its bounds, parameter layout and output functions."""

    nlp: dict
    lbw: np.ndarray
    ubw: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    intervals: int
    #: (w, P) -> T, Z (nz x N+1), U (nu x N), nominal cost, penalty cost, t_dense, g_dense
    outputs: ca.Function
    #: packs (T, Z (N+1 x nz), U (N x nu)) into a decision vector
    pack: "callable"
    #: (z0, u, T, P) -> Z (nz x N+1) integrating the guess controls interval by interval
    propagate: ca.Function
    path_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    #: indices in the decision vector w of each named variable: ``T`` (free final time only),
    #: ``Z_k`` (augmented state at knot k), ``U_k`` (controls of interval k), ``Zc_k_j``
    #: (collocation states)
    variables: dict[str, np.ndarray] = field(default_factory=dict)

    def index(self, name: str) -> np.ndarray:
        """Indices in the decision vector of the variable ``name`` (KeyError if there is none)."""
        if name not in self.variables:
            raise KeyError(f"{name!r}: not a decision variable of this transcription")
        return self.variables[name]


@dataclass(frozen=True)
class ParameterLayout:
    """Where each part of the NLP parameter vector P = [d; p0; alpha; q; members] lies."""

    nd: int
    np_: int
    #: (name, offset, count, block) of each family's member blocks
    families: tuple[tuple[str, int, int, int], ...]
    size: int

    @classmethod
    def of(cls, pf) -> "ParameterLayout":
        """The layout of a checked problem (:class:`~rcs_planner.core.ocp.ProblemFunctions`)."""
        offset = pf.nd + 2 * pf.np_ + 1
        fams = []
        for ff in pf.families:
            fams.append((ff.name, offset, ff.count, ff.block))
            offset += ff.count * ff.block
        return cls(pf.nd, pf.np_, tuple(fams), offset)

    @property
    def members_start(self) -> int:
        """Index of the first member entry (the end of [d; p0; alpha; q])."""
        return self.nd + 2 * self.np_ + 1


def path_rows(model: SensitivityModel, z, p, t, d, members) -> ca.SX:
    """All path-constraint rows at one point: the problem's, then every member of every family."""
    rows = [model.path(z, p, t, d)]
    offset = 0
    for ft in model.families:
        ff = ft.family
        for _ in range(ff.count):
            b = members[offset: offset + ff.block]
            active, md, mp = b[0], b[1: 1 + ff.nmd], b[1 + ff.nmd: 1 + ff.nmd + ff.nmp]
            # if_else, not a product: an inactive member's values may be anything, even NaN
            rows.append(ca.if_else(active > 0.5, ft.path(z, p, t, d, md, mp), -1.0))
            offset += ff.block
    return ca.vertcat(*rows)


def integrand_terms(model: SensitivityModel, z, u, p, t, d, alpha, qw, members) -> tuple[ca.SX, ca.SX]:
    """Running cost L and the penalty integrand at one point, members included."""
    L, pen = model.integrand(z, u, p, t, d, alpha, qw)
    offset = 0
    for ft in model.families:
        ff = ft.family
        for _ in range(ff.count):
            b = members[offset: offset + ff.block]
            active, md = b[0], b[1: 1 + ff.nmd]
            mp, mq = b[1 + ff.nmd: 1 + ff.nmd + ff.nmp], b[1 + ff.nmd + ff.nmp: ff.block]
            pen = pen + ca.if_else(active > 0.5, ft.integrand(z, p, t, d, md, mp, alpha, qw, mq), 0.0)
            offset += ff.block
    return L, pen


def knot_terms(model: SensitivityModel) -> ca.Function:
    """(z, p, t, d, qw, members) -> (S, S_g, S_r, g) at one point, dense, members included.

    Rows are those of :func:`path_rows`; columns the problem's parameters, then each
    member's parameters in member order. Inactive members' rows are zero (g = -1), and so
    are the columns of certain parameters (weight q = 0).
    """
    pf = model.problem
    layout = ParameterLayout.of(pf)
    z = ca.SX.sym("z", model.nz)
    p = ca.SX.sym("p", pf.np_)
    t = ca.SX.sym("t")
    d = ca.SX.sym("d", pf.nd)
    qw = ca.SX.sym("qw", pf.np_)
    members = ca.SX.sym("members", layout.size - layout.members_start)
    S, Sg, Sr = model.histories(z, p, t, d)
    mask = ca.diag(qw > 0) if pf.np_ else ca.SX(0, 0)
    S, Sg, Sr = S @ mask, Sg @ mask, Sr @ mask
    n_member_params = sum(ft.family.count * ft.family.nmp for ft in model.families)
    S_all = ca.horzcat(S, ca.SX(pf.nx, n_member_params))
    Sg_rows = [ca.horzcat(Sg, ca.SX(pf.ng, n_member_params))]
    Sr_rows = [ca.horzcat(Sr, ca.SX(pf.ng, n_member_params))]
    offset, col = 0, pf.np_
    for ft in model.families:
        ff = ft.family
        for _ in range(ff.count):
            b = members[offset: offset + ff.block]
            active, md, mp = b[0], b[1: 1 + ff.nmd], b[1 + ff.nmd: 1 + ff.nmd + ff.nmp]
            mq = b[1 + ff.nmd + ff.nmp: ff.block]
            sg, sr = ft.histories(z, p, t, d, md, mp)
            sg, sr = sg @ ca.diag(ca.vertcat(qw, mq) > 0), sr @ ca.diag(ca.vertcat(qw, mq) > 0)
            before, after = col - pf.np_, n_member_params - (col - pf.np_) - ff.nmp
            for rows, part in ((Sg_rows, sg), (Sr_rows, sr)):
                rows.append(ca.if_else(active > 0.5, ca.horzcat(part[:, :pf.np_], ca.SX(ff.ng, before),
                                                                part[:, pf.np_:], ca.SX(ff.ng, after)), 0.0))
            offset += ff.block
            col += ff.nmp
    g = path_rows(model, z, p, t, d, members)
    return ca.Function("knot_terms", [z, p, t, d, qw, members],
                       [ca.densify(S_all), ca.densify(ca.vertcat(*Sg_rows)), ca.densify(ca.vertcat(*Sr_rows)),
                        ca.densify(g)],
                       ["z", "p", "t", "d", "qw", "members"], ["S", "S_g", "S_r", "g"])


def total_rows(model: SensitivityModel) -> int:
    """Path-constraint rows at one point, members of every family included."""
    return model.problem.ng + sum(ft.family.count * ft.family.ng for ft in model.families)


class _Stack:
    """Stacks blocks of expressions with their bounds and remembers where each block went."""

    def __init__(self) -> None:
        self.exprs: list[ca.SX] = []
        self.lb: list[np.ndarray] = []
        self.ub: list[np.ndarray] = []
        self.count = 0
        #: indices of each named variable (see :meth:`variable`)
        self.names: dict[str, np.ndarray] = {}

    def add(self, expr: ca.SX, lb, ub) -> np.ndarray:
        """Append ``expr`` with bounds (broadcast); returns its indices in the stack."""
        n = expr.numel()
        idx = np.arange(self.count, self.count + n)
        self.count += n
        self.exprs.append(expr)
        self.lb.append(np.broadcast_to(np.asarray(lb, float), (n,)).copy())
        self.ub.append(np.broadcast_to(np.asarray(ub, float), (n,)).copy())
        return idx

    def variable(self, name: str, n: int, lb, ub) -> tuple[ca.SX, np.ndarray]:
        """Append a new decision variable of ``n`` entries; returns its symbol and indices."""
        if name in self.names:
            raise ValueError(f"decision variable {name!r} declared twice")
        sym = ca.SX.sym(name, n)
        idx = self.add(sym, lb, ub)
        self.names[name] = idx
        return sym, idx

    def vector(self) -> tuple[ca.SX, np.ndarray, np.ndarray]:
        """The stacked expressions and bounds."""
        if not self.exprs:
            return ca.SX(0, 1), np.zeros(0), np.zeros(0)
        return ca.vertcat(*self.exprs), np.concatenate(self.lb), np.concatenate(self.ub)


class _Base:
    """Shared skeleton: time variable, knots, controls, initial/terminal conditions, costs."""

    intervals: int

    def _check(self) -> None:
        if not isinstance(self.intervals, int) or self.intervals < 1:
            raise ValueError(f"intervals must be a positive integer, got {self.intervals!r}")

    def points_per_interval(self) -> int:
        """Number of path-constraint points inside each interval."""
        raise NotImplementedError

    def _interval_function(self, model: SensitivityModel) -> ca.Function:
        raise NotImplementedError

    def _simulation_step(self, model: SensitivityModel) -> ca.Function:
        raise NotImplementedError

    def transcribe(self, ocp: OptimalControlProblem, model: SensitivityModel) -> TranscribedProblem:
        """Build the NLP of ``ocp`` with the sensitivity states and penalty of ``model``."""
        self._check()
        pf = model.problem
        N, nz, nu = self.intervals, model.nz, pf.nu
        d = ca.SX.sym("d", pf.nd)
        p0 = ca.SX.sym("p0", pf.np_)
        alpha = ca.SX.sym("alpha")
        qw = ca.SX.sym("qw", pf.np_)
        layout = ParameterLayout.of(pf)
        members = ca.SX.sym("members", layout.size - layout.members_start)
        P = ca.vertcat(d, p0, alpha, qw, members)
        ng_all = total_rows(model)
        xlb, xub = ocp.bounds("state")
        ulb, uub = ocp.bounds("control")
        zlb = np.concatenate([xlb, np.full(model.n_sens, -np.inf)])
        zub = np.concatenate([xub, np.full(model.n_sens, np.inf)])
        layout, cons = _Stack(), _Stack()
        if isinstance(ocp.final_time, FreeTime):
            T, idx_T = layout.variable("T", 1, ocp.final_time.lower, ocp.final_time.upper)
        else:
            T, idx_T = ca.SX(ocp.final_time), None
        h = T / N
        Z, Zidx, U, Uidx = [], [], [], []
        z, zi = layout.variable("Z_0", nz, zlb, zub)
        Z.append(z)
        Zidx.append(zi)
        cons.add(z - model.augment_initial(pf.x0(d)), 0.0, 0.0)
        g0 = path_rows(model, z, p0, 0.0, d, members)
        path_idx = [cons.add(g0, -np.inf, 0.0)]
        t_dense = [ca.SX(0)]
        g_dense = [g0]
        nominal, penalty = ca.SX(0), ca.SX(0)
        interval = self._interval_function(model)
        extra_idx = []
        for k in range(N):
            u, ui = layout.variable(f"U_{k}", nu, ulb, uub)
            U.append(u)
            Uidx.append(ui)
            inner, inner_idx = self._inner_variables(model, layout, k, zlb, zub)
            extra_idx.append(inner_idx)
            z_next, zi_next = layout.variable(f"Z_{k + 1}", nz, zlb, zub)
            out = interval(Z[k], u, inner, k * h, h, p0, d, alpha, qw, members)
            z_end, qL, qP, defects, g_pts = out[0], out[1], out[2], out[3], out[4]
            if defects.numel():
                cons.add(defects, 0.0, 0.0)
            cons.add(z_end - z_next, 0.0, 0.0)
            path_idx.append(cons.add(g_pts, -np.inf, 0.0))
            t_dense.extend([k * h + tau * h for tau in self.point_times()])
            g_dense.append(g_pts)
            nominal += qL
            penalty += qP
            Z.append(z_next)
            Zidx.append(zi_next)
        xN = Z[N][: pf.nx]
        psi = pf.psi(xN, T, d)
        if psi.numel():
            cons.add(psi, 0.0, 0.0)
        nominal += pf.phi(xN, T, d)
        w, lbw, ubw = layout.vector()
        g, lbg, ubg = cons.vector()
        nlp = {"x": w, "p": P, "f": ca.cse(nominal + penalty), "g": ca.cse(g)}
        outputs = ca.Function(
            "outputs",
            [w, P],
            [T, ca.horzcat(*Z), ca.horzcat(*U) if nu else ca.SX(0, N), nominal, penalty,
             ca.vertcat(*t_dense),
             ca.horzcat(*[ca.reshape(gd, ng_all, -1) for gd in g_dense]) if ng_all else ca.SX(0, len(t_dense))],
            ["w", "P"],
            ["T", "Z", "U", "nominal", "penalty", "t_dense", "g_dense"],
        )
        # Forward propagation of a guess, used to fill the sensitivity states.
        z0s = ca.SX.sym("z0", nz)
        us = ca.SX.sym("u", nu, N)
        Ts = ca.SX.sym("T")
        zs = [z0s]
        step = self._simulation_step(model)
        for k in range(N):
            zs.append(step(zs[-1], us[:, k], k * Ts / N, Ts / N, p0, d))
        propagate = ca.Function("propagate", [z0s, us, Ts, P], [ca.horzcat(*zs)])
        n_w = w.numel()
        idx_T_arr = idx_T
        inner_count = [len(i) for i in extra_idx]

        def pack(T_val: float, Z_val: np.ndarray, U_val: np.ndarray) -> np.ndarray:
            w0 = np.zeros(n_w)
            if idx_T_arr is not None:
                w0[idx_T_arr] = T_val
            for k in range(N + 1):
                w0[Zidx[k]] = Z_val[k]
            for k in range(N):
                w0[Uidx[k]] = U_val[k]
                if inner_count[k]:
                    w0[extra_idx[k]] = self._inner_guess(Z_val[k], Z_val[k + 1])
            return w0

        return TranscribedProblem(
            nlp=nlp,
            lbw=lbw,
            ubw=ubw,
            lbg=lbg,
            ubg=ubg,
            intervals=N,
            outputs=outputs,
            pack=pack,
            propagate=propagate,
            path_index=np.concatenate(path_idx) if path_idx else np.zeros(0, dtype=int),
            variables=dict(layout.names),
        )

    # hooks for subclasses
    def _inner_variables(self, model, layout, k, zlb, zub):
        return ca.SX(0, 1), np.zeros(0, dtype=int)

    def _inner_guess(self, z_start: np.ndarray, z_end: np.ndarray) -> np.ndarray:
        return np.zeros(0)

    def point_times(self) -> list[float]:
        """Normalised times in (0, 1] of the path-constraint points of an interval."""
        raise NotImplementedError


@dataclass
class MultipleShooting(_Base):
    """Direct multiple shooting with ``substeps`` RK4 steps per interval.

    The path constraints are imposed at the end of every RK4 sub-step. The cost
    integrals use the composite Simpson rule on the sub-step points when ``substeps``
    is even, else they are integrated by RK4 as quadrature states.
    """

    intervals: int = 40
    substeps: int = 4

    def _check(self) -> None:
        super()._check()
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {self.substeps!r}")

    def points_per_interval(self) -> int:
        return self.substeps

    def point_times(self) -> list[float]:
        return [(j + 1) / self.substeps for j in range(self.substeps)]

    def nodes(self, model: SensitivityModel, z, u, t0, h, p, d) -> tuple[ca.SX, list, list]:
        """One interval's RK4 sub-steps from state ``z`` at ``t0`` over ``h``.

        Returns the end state, the path-constraint points [(z_j, t_j)] (the sub-step ends)
        and the quadrature nodes [(z, t, weight)] of the cost integrals: the sub-step
        points with Simpson weights when ``substeps`` is even, else the RK4 stages.
        """
        dt = h / self.substeps
        simpson = self.substeps % 2 == 0
        zk, points, quad, knots = z, [], [], [(z, t0)]
        for j in range(self.substeps):
            tj = t0 + j * dt
            k1 = model.dyn(zk, u, p, tj, d)
            s2 = zk + dt / 2 * k1
            k2 = model.dyn(s2, u, p, tj + dt / 2, d)
            s3 = zk + dt / 2 * k2
            k3 = model.dyn(s3, u, p, tj + dt / 2, d)
            s4 = zk + dt * k3
            k4 = model.dyn(s4, u, p, tj + dt, d)
            if not simpson:
                quad.extend([(zk, tj, dt / 6), (s2, tj + dt / 2, dt / 3), (s3, tj + dt / 2, dt / 3),
                             (s4, tj + dt, dt / 6)])
            zk = zk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            points.append((zk, tj + dt))
            knots.append((zk, tj + dt))
        if simpson:
            # composite Simpson rule on the sub-step points: fourth order like RK4, with a
            # quarter of the integrand evaluations
            for j, (zz, tt) in enumerate(knots):
                weight = 1.0 if j in (0, self.substeps) else (4.0 if j % 2 else 2.0)
                quad.append((zz, tt, weight * dt / 3))
        return zk, points, quad

    def _rk4(self, model: SensitivityModel, with_quadrature: bool):
        pf = model.problem
        z = ca.SX.sym("z", model.nz)
        u = ca.SX.sym("u", pf.nu)
        t0 = ca.SX.sym("t0")
        h = ca.SX.sym("h")
        p = ca.SX.sym("p", pf.np_)
        d = ca.SX.sym("d", pf.nd)
        z_end, points, quad = self.nodes(model, z, u, t0, h, p, d)
        if not with_quadrature:
            return ca.Function("rk4_step", [z, u, t0, h, p, d], [z_end], ["z", "u", "t0", "h", "p", "d"], ["z_end"])
        alpha = ca.SX.sym("alpha")
        qw = ca.SX.sym("qw", pf.np_)
        layout = ParameterLayout.of(pf)
        members = ca.SX.sym("members", layout.size - layout.members_start)
        q = ca.SX.zeros(2)
        for zz, tt, weight in quad:
            q = q + weight * ca.vertcat(*integrand_terms(model, zz, u, p, tt, d, alpha, qw, members))
        gpts = [path_rows(model, zz, p, tt, d, members) for zz, tt in points]
        return ca.Function(
            "rk4_interval",
            [z, u, ca.SX.sym("inner", 0), t0, h, p, d, alpha, qw, members],
            [z_end, q[0], q[1], ca.SX(0, 1), ca.vertcat(*gpts)],
            ["z", "u", "inner", "t0", "h", "p", "d", "alpha", "qw", "members"],
            ["z_end", "L", "penalty", "defects", "g"],
        )

    def _interval_function(self, model: SensitivityModel) -> ca.Function:
        return self._rk4(model, True)

    def _simulation_step(self, model: SensitivityModel) -> ca.Function:
        return self._rk4(model, False)


@dataclass
class DirectCollocation(_Base):
    """Legendre-Gauss-Radau direct collocation with ``degree`` points per interval.

    The path constraints are imposed at every collocation point (the last one is the
    interval's end).
    """

    intervals: int = 40
    degree: int = 3

    def _check(self) -> None:
        super()._check()
        if not isinstance(self.degree, int) or not 1 <= self.degree <= 9:
            raise ValueError(f"degree must be an integer in [1, 9], got {self.degree!r}")
        self._coefficients()

    def points_per_interval(self) -> int:
        return self.degree

    def point_times(self) -> list[float]:
        return list(self._tau[1:])

    def _coefficients(self) -> None:
        tau = np.append(0.0, ca.collocation_points(self.degree, "radau"))
        d = self.degree
        C = np.zeros((d + 1, d + 1))  # C[r, j]: derivative of basis r at point j
        D = np.zeros(d + 1)  # basis values at tau = 1
        B = np.zeros(d + 1)  # quadrature weights
        for r in range(d + 1):
            poly = np.poly1d([1.0])
            for s in range(d + 1):
                if s != r:
                    poly *= np.poly1d([1.0, -tau[s]]) / (tau[r] - tau[s])
            D[r] = poly(1.0)
            dpoly = np.polyder(poly)
            for j in range(d + 1):
                C[r, j] = dpoly(tau[j])
            B[r] = np.polyint(poly)(1.0)
        self._tau, self._C, self._D, self._B = tau, C, D, B

    def _inner_variables(self, model, layout, k, zlb, zub):
        syms, idx = [], []
        for j in range(self.degree):
            s, i = layout.variable(f"Zc_{k}_{j}", model.nz, zlb, zub)
            syms.append(s)
            idx.append(i)
        return ca.vertcat(*syms), np.concatenate(idx)

    def _inner_guess(self, z_start: np.ndarray, z_end: np.ndarray) -> np.ndarray:
        return np.concatenate([z_start + tau * (z_end - z_start) for tau in self._tau[1:]])

    def _interval_function(self, model: SensitivityModel) -> ca.Function:
        pf = model.problem
        nz, dg = model.nz, self.degree
        z = ca.SX.sym("z", nz)
        u = ca.SX.sym("u", pf.nu)
        inner = ca.SX.sym("inner", nz * dg)
        t0 = ca.SX.sym("t0")
        h = ca.SX.sym("h")
        p = ca.SX.sym("p", pf.np_)
        d = ca.SX.sym("d", pf.nd)
        alpha = ca.SX.sym("alpha")
        qw = ca.SX.sym("qw", pf.np_)
        layout = ParameterLayout.of(pf)
        members = ca.SX.sym("members", layout.size - layout.members_start)
        pts = [z] + [inner[j * nz : (j + 1) * nz] for j in range(dg)]
        defects, gpts = [], []
        qL, qP = ca.SX(0), ca.SX(0)
        for j in range(1, dg + 1):
            tj = t0 + self._tau[j] * h
            zp = sum((self._C[r, j] * pts[r] for r in range(dg + 1)), ca.SX.zeros(nz))
            defects.append(h * model.dyn(pts[j], u, p, tj, d) - zp)
            L, pen = integrand_terms(model, pts[j], u, p, tj, d, alpha, qw, members)
            qL += self._B[j] * h * L
            qP += self._B[j] * h * pen
            gpts.append(path_rows(model, pts[j], p, tj, d, members))
        z_end = sum((self._D[r] * pts[r] for r in range(dg + 1)), ca.SX.zeros(nz))
        return ca.Function(
            "collocation_interval",
            [z, u, inner, t0, h, p, d, alpha, qw, members],
            [z_end, qL, qP, ca.vertcat(*defects), ca.vertcat(*gpts)],
            ["z", "u", "inner", "t0", "h", "p", "d", "alpha", "qw", "members"],
            ["z_end", "L", "penalty", "defects", "g"],
        )

    def _simulation_step(self, model: SensitivityModel) -> ca.Function:
        return MultipleShooting(self.intervals, 4)._rk4(model, False)
