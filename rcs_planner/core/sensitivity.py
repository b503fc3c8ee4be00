"""Sensitivity augmentation: S' = A S + B, S_g = dg/dx S + dg/dp, S_r = diag(rho(g)) S_g.

:class:`SensitivityModel` derives, from a checked problem, the augmented state
z = [x; vec S] and the penalty integrand of each mode:

======================== ===================================
``none``                  0
``doc``                   ||vec S||_Q^2   (desensitized optimal control)
``constraint_sensitivity`` ||vec S_g||_Q^2
``rcs``                   ||vec S_r||_Q^2 (relevant constraint sensitivity)
======================== ===================================

with Q = alpha * diag(q_j) over the entries of column j (parameter j): q = 1 by default,
or the parameter variances. Only the structurally non-zero entries of S become states:
a state whose dynamics do not depend on p, directly or through other states, has an
identically zero sensitivity and costs nothing. A path constraint may carry a relevance weight
w(x, p, t) and a relevance scale s(x, p, t) > 0 per row (``add_path_constraint(...,
relevance_weight=w, relevance_scale=s)``, default 1): S_r = diag(w rho(g / s)) S_g.

A family's member (see :class:`~rcs_planner.core.ocp.Family`) adds its own rows: with member
parameters m, S_g = [dg/dx S + dg/dp, dg/dm] and the penalty weights [q; q_m]. Its terms
are separate functions of one member, so a solver can evaluate only the members that exist.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rcs_planner.core.ocp import FamilyFunctions, ProblemFunctions
from rcs_planner.core.relevance import DEFAULT_RELEVANCE, RELEVANCE, check_relevance, relevance

PENALTY_MODES = ("none", "rcs", "constraint_sensitivity", "doc")


def check_mode(mode: str, field: str = "mode") -> str:
    """Return ``mode`` if it is a known penalty mode, else raise ValueError."""
    if mode not in PENALTY_MODES:
        raise ValueError(f"{field}: unknown penalty mode {mode!r}; expected one of {list(PENALTY_MODES)}")
    return mode


def sensitivity_sparsity(A: ca.Sparsity, B: ca.Sparsity) -> ca.Sparsity:
    """Structural pattern of S solving S' = A S + B, S(0) = 0: the closure of B under A."""
    a = np.array(ca.DM(A, 1).full(), dtype=bool)
    pattern = np.array(ca.DM(B, 1).full(), dtype=bool)
    while True:
        grown = pattern | ((a.astype(int) @ pattern.astype(int)) > 0)
        if np.array_equal(grown, pattern):
            break
        pattern = grown
    rows, cols = np.nonzero(pattern.T)  # column-major order
    return ca.Sparsity.triplet(pattern.shape[0], pattern.shape[1], cols.tolist(), rows.tolist())


@dataclass
class SensitivityModel:
    """Augmented dynamics and penalty integrands for one problem, mode and relevance function.

    Functions (all of stacked vectors; ``qw`` holds the per-parameter weights q_j):

    - ``dyn(z, u, p, t, d) -> zdot``
    - ``integrand(z, u, p, t, d, alpha, qw) -> (L, penalty)``
    - ``path(z, p, t, d) -> g``
    - ``histories(z, p, t, d) -> (S, S_g, S_r)`` as dense matrices
    """

    problem: ProblemFunctions
    mode: str = "rcs"
    relevance: str = DEFAULT_RELEVANCE
    #: the paper's piecewise rule rho(z) = rho~(min(z, 0)); False uses the smooth profile rho~(z)
    #: everywhere, which is the same on the feasible set g <= 0 and has the feasible side's
    #: curvature at g = 0, where the piecewise rule is only once differentiable
    piecewise: bool = True

    def rho(self, g):
        """The relevance of constraint values ``g``."""
        return relevance(self.relevance, g) if self.piecewise else RELEVANCE[self.relevance](g)

    def __post_init__(self) -> None:
        check_mode(self.mode)
        check_relevance(self.relevance)
        pf = self.problem
        x = ca.SX.sym("x", pf.nx)
        u = ca.SX.sym("u", pf.nu)
        p = ca.SX.sym("p", pf.np_)
        t = ca.SX.sym("t")
        d = ca.SX.sym("d", pf.nd)
        f = pf.f(x, u, p, t, d)
        A = ca.jacobian(f, x)
        B = ca.jacobian(f, p)
        self.sparsity = sensitivity_sparsity(A.sparsity(), B.sparsity())
        self.n_sens = self.sparsity.nnz()
        S = ca.SX.sym("S", self.sparsity)
        dS = ca.project(A @ S + B, self.sparsity)
        z = ca.vertcat(x, S.nz[:]) if self.n_sens else x
        zdot = ca.vertcat(f, dS.nz[:]) if self.n_sens else f
        g = pf.g(x, p, t, d)
        Sg = ca.jacobian(g, x) @ S + ca.jacobian(g, p)
        rho = self.rho(g if pf.s is None else g / pf.s(x, p, t, d)) if pf.ng else ca.SX(0, 1)
        if pf.ng and pf.w is not None:
            rho = pf.w(x, p, t, d) * rho
        Sr = ca.diag(rho) @ Sg if pf.ng else ca.SX(0, pf.np_)
        alpha = ca.SX.sym("alpha")
        qw = ca.SX.sym("qw", pf.np_)
        penalty = ca.SX(0)
        if self.mode != "none" and pf.np_:
            target = {"doc": S, "constraint_sensitivity": Sg, "rcs": Sr}[self.mode]
            penalty = _weighted_squares(alpha, qw, target)
        self._symbols = (x, S, p, t, d, alpha, qw)
        self.families = [self._family_terms(ff) for ff in pf.families]
        L = pf.L(x, u, p, t, d)
        self.nz = pf.nx + self.n_sens
        self.dyn = ca.Function("dyn", [z, u, p, t, d], [zdot], ["z", "u", "p", "t", "d"], ["zdot"])
        self.integrand = ca.Function(
            "integrand",
            [z, u, p, t, d, alpha, qw],
            [L, penalty],
            ["z", "u", "p", "t", "d", "alpha", "qw"],
            ["L", "penalty"],
        )
        self.path = ca.Function("path", [z, p, t, d], [g], ["z", "p", "t", "d"], ["g"])
        self.histories = ca.Function(
            "histories",
            [z, p, t, d],
            [ca.densify(S), ca.densify(Sg), ca.densify(Sr)],
            ["z", "p", "t", "d"],
            ["S", "S_g", "S_r"],
        )

    def _family_terms(self, ff: FamilyFunctions) -> "FamilyTerms":
        x, S, p, t, d, alpha, qw = self._symbols
        z = ca.vertcat(x, S.nz[:]) if self.n_sens else x
        md = ca.SX.sym("md", ff.nmd)
        mp = ca.SX.sym("mp", ff.nmp)
        mq = ca.SX.sym("mq", ff.nmp)
        g = ff.g(x, p, t, d, md, mp)
        Sg = ca.horzcat(ca.jacobian(g, x) @ S + ca.jacobian(g, p), ca.jacobian(g, mp))
        rho = self.rho(g if ff.s is None else g / ff.s(x, p, t, d, md, mp))
        if ff.ng and ff.w is not None:
            rho = ff.w(x, p, t, d, md, mp) * rho
        Sr = ca.diag(rho) @ Sg if ff.ng else ca.SX(0, Sg.size2())
        penalty = ca.SX(0)
        if self.mode in ("rcs", "constraint_sensitivity") and Sg.size2() and ff.ng:
            penalty = _weighted_squares(alpha, ca.vertcat(qw, mq), Sr if self.mode == "rcs" else Sg)
        args = [z, p, t, d, md, mp]
        names = ["z", "p", "t", "d", "md", "mp"]
        return FamilyTerms(
            family=ff,
            path=ca.Function(f"path_{ff.name}", args, [g], names, ["g"]),
            integrand=ca.Function(f"integrand_{ff.name}", args + [alpha, qw, mq], [penalty],
                                  names + ["alpha", "qw", "mq"], ["penalty"]),
            histories=ca.Function(f"histories_{ff.name}", args, [ca.densify(Sg), ca.densify(Sr)], names,
                                  ["S_g", "S_r"]),
        )

    def augment_initial(self, x0: ca.SX | np.ndarray) -> ca.SX:
        """Augmented initial state [x0; 0]."""
        return ca.vertcat(x0, ca.SX.zeros(self.n_sens))

    def split(self, z: np.ndarray) -> np.ndarray:
        """The x part of an augmented state (last axis)."""
        return np.asarray(z)[..., : self.problem.nx]


def _weighted_squares(alpha: ca.SX, q: ca.SX, target: ca.SX) -> ca.SX:
    """alpha * sum_ij q_j target_ij^2 (q weights the columns, one per parameter)."""
    if not (target.size1() and target.size2()):
        return ca.SX(0)
    return alpha * ca.sum1(ca.sum2(ca.repmat(q.T, target.size1(), 1) * target**2))


@dataclass
class FamilyTerms:
    """The terms of one member of a family, as functions of the augmented state.

    - ``path(z, p, t, d, md, mp) -> g``
    - ``integrand(z, p, t, d, md, mp, alpha, qw, mq) -> penalty``
    - ``histories(z, p, t, d, md, mp) -> (S_g, S_r)``, with columns [global parameters; member parameters]
    """

    family: FamilyFunctions
    path: ca.Function
    integrand: ca.Function
    histories: ca.Function
