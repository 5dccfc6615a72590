"""The local unknowns of a block Jacobian eliminated: rank, restricted damped steps and the
covariance of the globals, at a cost linear in the number of blocks.

Notation: J (m, n) a :class:`calib.linalg.blocks.BlockJacobian` (column-scaled and weighted by the
caller), r (m,) the residuals. Per block the thin SVD ``B_b = U_b diag(s_b) V_b^T``. The row
rotation ``[U_b, U_b_perp]^T`` and the column rotation ``y_b = V_b^T l_b`` are orthogonal and
turn the least-squares problem ``min |J dz + r|`` exactly into

    K = [[C, diag(s)],    C = U^T A (n_l, ng): the globals as seen by the local directions
         [R, 0      ]]    R (ng, ng): QR factor of the reduced rows (I - U U^T) A

with residual ``[c; rho]`` (c = U^T r; rho from the same QR). K has the singular values and
right singular vectors of J (up to the column rotation) and nothing is approximated; what
follows works on C, s, R only -- O(n_l ng^2) work, O(m ng) memory.

Rank rule (the dense rule of :mod:`calib.linalg.subspace`, exactly). tau = rcond x sigma_max(J),
with
sigma_max from K (Lanczos; dense SVD of K when small). A local direction is kept if s > tau.
By Haynsworth's inertia additivity, the number of singular values of J at or below tau is the
number of local s <= tau plus the number of negative-or-zero eigenvalues of the Schur
complement ``R^T R - tau^2 M``, ``M = I + C^T diag(1 / (s^2 - tau^2)) C`` (kept locals). So the
reduced system is tested with the generalised singular values ``omega`` of R in the metric M
(the SVD of ``R L^-T``, M = L L^T): omega <= tau are dropped. M is the squared length of a
global direction g *together with* the local motion that follows it (l = -B^+ A g): the dense
rule drops a direction when its residual change is below tau times its length in all
unknowns, and so does this one. (Locals with s <= tau -- not seen in calibration data, where a
sphere needs touches spread over its cap -- are held fixed and their rows join the reduced
system; then the count holds up to a perturbation of J of norm <= tau.)

The dropped directions of the full space are ``N = [g; -diag(1/s) C g]`` for the dropped
generalised singular vectors g (exact for exactly null directions). Steps are the damped
least-squares step of the whole problem with its components along N removed, as the dense
path's step in the span of the retained singular vectors; the covariance of the globals is
the global block of the pseudo-inverse of J^T J on the complement of N (formula in
:meth:`ReducedSystem.covariance`).
"""

from __future__ import annotations

import numpy as np

from .blocks import BlockJacobian
from .subspace import RCOND

#: below this many unknowns sigma_max comes from a dense SVD of K, above from Lanczos
DENSE_SIGMA_MAX = 40


def _thin_svd(B: np.ndarray):
    """Batched thin SVD of B (nb, mb, kb) -> U (nb, mb, kb), s (nb, kb), Vt (nb, kb, kb);
    when mb < kb, U and s are padded with zeros (the extra local directions are null)."""
    nb, mb, kb = B.shape
    if mb >= kb:
        return np.linalg.svd(B, full_matrices=False)
    U, s, Vt = np.linalg.svd(B, full_matrices=True)
    return (np.concatenate([U, np.zeros((nb, mb, kb - mb))], axis=2),
            np.concatenate([s, np.zeros((nb, kb - mb))], axis=1), Vt)


def _square_r(X: np.ndarray) -> np.ndarray:
    """R (k, k) of the QR of X (m, k), zero-padded when m < k."""
    R = np.linalg.qr(X, mode="r")
    out = np.zeros((X.shape[1], X.shape[1]))
    out[: R.shape[0]] = R
    return out


class ReducedSystem:
    """J (m, n) block Jacobian and r (m,) residuals with the local unknowns eliminated.

    Attributes: smax (sigma_max of J), tau (rcond x smax), rank (of J under the rule),
    reduced_singular_values (ng,) (omega, descending), n_dropped_reduced (of them <= tau),
    keep_local (n_l,) (block directions kept: s > tau).
    """

    def __init__(self, jac: BlockJacobian, r: np.ndarray, rcond: float = RCOND):
        self.jac, self.r2 = jac, float(r @ r)
        self._eliminate(jac, np.asarray(r, float))
        self.smax = self._sigma_max()
        self.tau = rcond * self.smax
        self._rank_rule()

    # ----------------------------------------------------------------- elimination
    def _eliminate(self, jac: BlockJacobian, r: np.ndarray) -> None:
        ng = jac.A.shape[1]
        A_red, r_red = jac.A.copy(), r.copy()
        C, c, s, self._Vt = [np.zeros((0, ng))], [np.zeros(0)], [np.zeros(0)], []
        for f in jac.families:
            U, sf, Vt = _thin_svd(f.B)
            Ut = U.transpose(0, 2, 1)
            Cf = Ut @ jac.A[f.rows]  # (nb, kb, ng)
            cf = (Ut @ r[f.rows][:, :, None])[:, :, 0]
            A_red[f.rows] -= U @ Cf
            r_red[f.rows] -= (U @ cf[:, :, None])[:, :, 0]
            C.append(Cf.reshape(-1, ng))
            c.append(cf.ravel())
            s.append(sf.ravel())
            self._Vt.append(Vt)
        self.C, self.c, self.s = np.vstack(C), np.concatenate(c), np.concatenate(s)
        Rf = _square_r(np.column_stack([A_red, r_red]))
        self.R, self.rho = Rf[:ng, :ng], Rf[:ng, ng]

    def _sigma_max(self) -> float:
        """Largest singular value of J, from K = [[C, diag(s)], [R, 0]]."""
        C, s, R = self.C, self.s, self.R
        nl, ng = C.shape
        if nl + ng <= DENSE_SIGMA_MAX:
            K = np.block([[C, np.diag(s)], [R, np.zeros((ng, nl))]])
            return float(np.linalg.svd(K, compute_uv=False)[0]) if K.size else 0.0

        def normal(x):
            a = C @ x[:ng] + s * x[ng:]
            return np.concatenate([C.T @ a + R.T @ (R @ x[:ng]), s * a])

        import scipy.sparse.linalg  # on use (imports: see the module docstring)

        op = scipy.sparse.linalg.LinearOperator((nl + ng,) * 2, matvec=normal, dtype=float)
        lam = scipy.sparse.linalg.eigsh(op, k=1, which="LA", v0=np.ones(nl + ng), tol=1e-12,
                                        return_eigenvectors=False)
        return float(np.sqrt(max(lam[0], 0.0)))

    # ------------------------------------------------------------------- rank rule
    def _rank_rule(self) -> None:
        tau, ng = self.tau, self.R.shape[1]
        self.keep_local = self.s > tau
        kl = self.keep_local
        self._Rr = np.vstack([self.R, self.C[~kl]])
        self._rr = np.concatenate([self.rho, self.c[~kl]])
        self._Ck, self._ck, self._sk = self.C[kl], self.c[kl], self.s[kl]
        import scipy.linalg  # on use: only block problems need it

        M = np.eye(ng) + self._Ck.T @ (self._Ck / (self._sk**2 - tau**2)[:, None])
        L = np.linalg.cholesky(M)
        Z = scipy.linalg.solve_triangular(L, self._Rr.T, lower=True).T  # R L^-T
        _, w, Wt = np.linalg.svd(Z, full_matrices=True)
        omega = np.zeros(ng)
        omega[: len(w)] = w
        keep = omega > tau
        self.reduced_singular_values = omega
        self.Ng = scipy.linalg.solve_triangular(L.T, Wt[~keep].T, lower=False)  # (ng, d)
        self._CN = self._Ck @ self.Ng
        self.Ny = -self._CN / self._sk[:, None]
        self._Mn = self.Ng.T @ self.Ng + self.Ny.T @ self.Ny
        self.n_dropped_reduced = int((~keep).sum())
        self.rank = int(kl.sum() + keep.sum())

    # ----------------------------------------------------------------------- steps
    def step(self, lam: float) -> np.ndarray:
        """The damped step dz (n,): argmin |J dz + r|^2 + lam |dz|^2, its components along
        the dropped directions removed (column-scaled units of J)."""
        Ck, sk = self._Ck, self._sk
        ng = self.R.shape[1]
        d = np.sqrt(lam / (sk**2 + lam))
        X = np.vstack([self._Rr, d[:, None] * Ck, np.sqrt(lam) * np.eye(ng)])
        b = np.concatenate([self._rr, d * self._ck, np.zeros(ng)])
        Q, T = np.linalg.qr(X)
        import scipy.linalg

        dg = -scipy.linalg.solve_triangular(T, Q.T @ b)
        y = -sk * (Ck @ dg + self._ck) / (sk**2 + lam)
        if self.n_dropped_reduced:
            coef = np.linalg.solve(self._Mn, self.Ng.T @ dg + self.Ny.T @ y)
            dg, y = dg - self.Ng @ coef, y - self.Ny @ coef
        return self.full(dg, y)

    def full(self, g: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Global part g (ng, ...) and rotated kept-local part y (n_kept, ...) -> unknowns
        (n, ...) in J's column order."""
        y_all = np.zeros((len(self.s),) + g.shape[1:])
        y_all[self.keep_local] = y
        return self._scatter(g, y_all)

    def _scatter(self, g: np.ndarray, y_all: np.ndarray) -> np.ndarray:
        """g (ng, ...) and every rotated local y_all (n_l, ...) -> unknowns (n, ...)."""
        out = np.zeros((self.jac.n,) + g.shape[1:])
        out[self.jac.gcols] = g
        o = 0
        for f, Vt in zip(self.jac.families, self._Vt, strict=True):
            nb, kb = f.cols.shape
            yf = y_all[o: o + nb * kb].reshape((nb, kb) + g.shape[1:])
            out[f.cols] = np.einsum("bkj,bk...->bj...", Vt, yf)  # l = V y
            o += nb * kb
        return out

    # ------------------------------------------------------------------ covariance
    def covariance(self) -> np.ndarray:
        """(J^T J)^+ on the retained directions, its global block (ng, ng), for unit
        residual variance (multiply by sigma^2).

        With N = [Ng; Ny] the dropped directions, P the orthogonal projector off N and H^- the
        generalised inverse of J^T J that inverts the Schur complement R^T R by its
        pseudo-inverse X: (J^T J)^+ = P H^- P, whose global block is
        X - Ng Mn^-1 Yg^T - Yg Mn^-1 Ng^T + Ng Mn^-1 (N^T H^- N) Mn^-1 Ng^T with
        Yg = X M0 Ng, M0 = I + C^T diag(1/s^2) C, Mn = N^T N,
        N^T H^- N = Ng^T M0 X M0 Ng + |diag(1/s^2) C Ng|^2.
        """
        _, t, Vt = np.linalg.svd(self._Rr, full_matrices=False)
        k = t > self.tau
        X = (Vt[k].T / t[k] ** 2) @ Vt[k]
        if not self.n_dropped_reduced:
            return X
        Ng, CS2 = self.Ng, self._CN / (self._sk**2)[:, None]
        M0N = Ng + self._Ck.T @ CS2
        Yg = X @ M0N
        NtY = M0N.T @ Yg + CS2.T @ CS2
        Mi = np.linalg.inv(self._Mn)
        return X - Ng @ Mi @ Yg.T - Yg @ Mi @ Ng.T + Ng @ Mi @ NtY @ Mi @ Ng.T

    def sigma2(self) -> float:
        """|r|^2 / (m - rank) (at least one degree of freedom)."""
        return self.r2 / max(self.jac.shape[0] - self.rank, 1)

    def null_basis(self) -> np.ndarray:
        """Orthonormal basis (n, n - rank) of the dropped directions of all unknowns."""
        cols = [self.full(self.Ng, self.Ny)]
        drop = np.flatnonzero(~self.keep_local)
        if drop.size:  # held local directions
            e = np.zeros((len(self.s), drop.size))
            e[drop, np.arange(drop.size)] = 1.0
            cols.append(self._scatter(np.zeros((self.R.shape[1], drop.size)), e))
        N = np.hstack(cols)
        return np.linalg.qr(N)[0] if N.shape[1] else N
