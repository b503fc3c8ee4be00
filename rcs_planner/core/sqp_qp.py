"""The QP subproblem of one SQP iteration: condensing, convexification and the elastic QP step.

:meth:`_Subproblem._linearize` assembles the exact Hessian of the Lagrangian interval by
interval, condenses it onto the decision variables (final time and controls; the states follow
by forward simulation), screens the rows that could become active and convexifies the result
(:func:`_convexify`). :meth:`_Subproblem._step` solves the trust-region QP with an elastic
variable, so that it is always feasible, by DAQP on CasADi's buffers (:meth:`_Subproblem._dense_qp`),
and gives the step, the linearised violation and the new multipliers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rcs_planner.core.sqp_calls import _matrix_out, qp_size


class _Subproblem:
    """The QP model and step of one solve; the base of :class:`~rcs_planner.core.sqp_iteration._Instance`.

    It reads the instance's solver ``s``, bounds ``lb`` and ``ub``, trust-region ``scale``, active
    ``members`` and their maps ``fam_calls``, and ``d``; it keeps the last Hessian shift
    (``_shift``, ``_linearizations``) and sets ``kkt``, the scaled first-order residual of the
    last step.
    """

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
