"""The residuals of a fit in the whitened metric, with what the model can explain projected out.

Linearise the problem at the fitted unknowns ``u``: residuals ``r`` (m,), Jacobian ``J`` (m, n)
of every free unknown (model parameters with their error terms, sphere centres, fixed points,
the shared radius). Whiten both with the readings' noise -- per sphere touch the standard
deviation of ``|P - C| - R`` from the joint noise through dP/dq, per fixed-point touch the
Cholesky factor of its 3 x 3 covariance, per calibrated length its ``length_sigma`` (0: an
exact constraint, eliminated) -- or, when the noise is not known, with the fit's own row
weights. Then project the whitened residuals off the range of the whitened Jacobian::

    e = (I - P_J) W r

For a linear model with Gaussian noise of that covariance, ``e`` is exactly ``(I - P_J) eps``
with eps ~ N(0, I): ``|e|^2`` is chi-square with ``dof = rows - rank(J)`` degrees of freedom,
whatever estimator produced ``u`` (least squares, weighted or not, with priors, a GA): the
projection removes whatever that estimator left in the model's span. A candidate error the
model lacks enters the same way, as columns ``X`` projected by the same ``P_J`` (see
:mod:`calib.analysis.diagnostics`).

The projection goes artifact by artifact (each artifact group's local unknowns -- a sphere's
centre, a ball bar's two centres, a fixed point -- touch only its rows), then off the global
columns left over, so the cost is linear in the artifacts. Rank rule of the global part:
column-scaled singular values below ``RCOND`` x the largest count as zero
(:mod:`calib.linalg.subspace`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from ..linalg.subspace import RCOND
from ..problem.blocks import block_jacobian, global_columns, pattern
from ..problem.linearise import use_blocks
from ..problem.residuals import Problem

#: a local block's singular values below this x its largest are zero
LOCAL_RCOND = 1e-9


@dataclass(frozen=True)
class Group:
    """One artifact group: its labels, kept rows (indices into the space's rows) and the
    orthonormal basis (rows, k) of what its local unknowns explain there."""

    labels: tuple[str, ...]
    rows: np.ndarray
    Q: np.ndarray


class ResidualSpace:
    """Whitened, projected residuals of ``problem`` at ``u`` (module docstring).

    joint_sigma: (4,) random error of one reading (SI) or None (the noise is not known: the
    fit's row weights whiten); length_sigma [m]: of each calibrated length (None: the
    problem's). Attributes: ``e`` (m',) the projected residuals of the kept rows, ``dof``,
    ``noise_known``, ``groups``, ``U`` (m', g) the orthonormal basis of the global columns
    after the local projections, ``touch`` (m',) the touch index (row of the probe data)
    of each kept row, -1 for a length row.
    """

    def __init__(self, problem: Problem, u: np.ndarray, joint_sigma=None,
                 length_sigma: float | None = None):
        self.problem, self.u = problem, np.asarray(u, dtype=float)
        self.noise_known = joint_sigma is not None
        self.length_sigma = problem.length_sigma if length_sigma is None else length_sigma
        params, centres, _, _ = problem.split(self.u)
        self.params = params
        self.tips, self.joint_jacobian = problem._jacobian_joints(params)
        d = self.tips[problem.sphere_rows] - centres[problem.sphere_of_row]
        self.normals = d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]
        self._whitening(joint_sigma)
        r = problem.raw_residuals(self.u)
        G, blocks = self._jacobian()
        self._project(self.whiten(r[:, None])[:, 0], self.whiten(G), blocks)

    # ------------------------------------------------------------------ whitening
    def _whitening(self, joint_sigma) -> None:
        """Row scales (m,) and the point touches' 3 x 3 whitening blocks; the kept rows."""
        p = self.problem
        ns, nl, npt = len(p.sphere_rows), len(p.length_values), len(p.point_rows)
        if joint_sigma is None:
            scale = np.array(p.weights, dtype=float)
            blocks = np.array([np.diag(scale[ns + nl + 3 * k: ns + nl + 3 * k + 3])
                               for k in range(npt)]).reshape(npt, 3, 3)
            constraint = np.zeros(nl, bool)
        else:
            var = np.asarray(joint_sigma, float) ** 2
            Jq = self.joint_jacobian
            cov = np.einsum("nij,j,nkj->nik", Jq, var, Jq)
            n = self.normals
            s_sph = np.sqrt(np.einsum("ni,nij,nj->n", n, cov[p.sphere_rows], n))
            constraint = np.full(nl, self.length_sigma <= 0)
            s_len = np.full(nl, self.length_sigma if self.length_sigma > 0 else 1.0)
            scale = np.concatenate([1 / np.maximum(s_sph, 1e-300), 1 / s_len, np.ones(3 * npt)])
            blocks = np.linalg.inv(np.linalg.cholesky(cov[p.point_rows] + 1e-300 * np.eye(3)))
        self.row_scale, self.point_blocks = scale, blocks
        self.constraint_rows = ns + np.flatnonzero(constraint)
        keep = np.ones(p.n_residuals, bool)
        keep[self.constraint_rows] = False
        self.kept = np.flatnonzero(keep)
        touch = np.full(p.n_residuals, -1)
        touch[:ns] = p.sphere_rows
        touch[ns + nl:] = np.repeat(p.point_rows, 3)
        self.touch = touch[self.kept]

    def whiten(self, X: np.ndarray) -> np.ndarray:
        """Whitened rows (m', k) of columns ``X`` (m, k) in the problem's residual rows."""
        return self.whiten_rows(np.arange(self.problem.n_residuals), X)[self.kept]

    def whiten_rows(self, rows: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Whitened ``X`` (len(rows), k) on the problem's residual ``rows``; a point touch's
        three rows must come together and in order (as they do in an artifact's rows)."""
        p = self.problem
        W = np.asarray(X, dtype=float) * self.row_scale[rows][:, None]
        r0 = len(p.sphere_rows) + len(p.length_values)
        pt = rows >= r0
        if pt.any():
            touch = (rows[pt] - r0)[::3] // 3
            pts = W[pt].reshape(len(touch), 3, -1)
            W[pt] = np.einsum("nij,njk->nik", self.point_blocks[touch], pts).reshape(
                -1, W.shape[1])
        return W

    def unwhiten(self, e: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Residual units [m] of whitened values ``e`` on kept rows ``rows`` (a point touch's
        three rows together)."""
        p = self.problem
        full = np.zeros(p.n_residuals)
        full[self.kept[rows]] = e
        out = full / np.where(self.row_scale > 0, self.row_scale, 1.0)
        r0 = len(p.sphere_rows) + len(p.length_values)
        if len(p.point_rows):
            pts = full[r0:].reshape(len(p.point_rows), 3)
            out[r0:] = np.linalg.solve(self.point_blocks, pts[..., None])[..., 0].ravel()
        return out[self.kept[rows]]

    # ------------------------------------------------------------------- Jacobian
    def _jacobian(self):
        """(global columns G (m, g) unweighted, [(labels, rows, cols, B) per artifact group])."""
        p = self.problem
        pat = pattern(p)
        if use_blocks(p):
            _, bj = block_jacobian(p, self.u)
            w = np.where(p.weights > 0, p.weights, 1.0)
            G = bj.A / w[:, None]
            fams = [(f.rows, f.cols, f.B / w[f.rows][:, :, None]) for f in bj.families]
        else:
            _, J = p._raw(self.u, True)
            G = J[:, global_columns(p)]
            fams = [(f.rows, f.cols, None) for f in pat.families]
            fams = [(rows, cols, np.array([J[np.ix_(r, c)] for r, c in zip(rows, cols,
                                                                         strict=True)]))
                    for rows, cols, _ in fams]
        names = [k.name for k in p.unknowns]
        blocks = []
        for rows, cols, B in fams:
            for b in range(len(rows)):
                labels = tuple(sorted({names[c].split("[", 1)[1][:-1] for c in cols[b]}))
                blocks.append((labels, rows[b], cols[b], B[b]))
        return G, blocks

    # ------------------------------------------------------------------ projection
    def _project(self, rw: np.ndarray, Gw: np.ndarray, blocks) -> None:
        """Local projections per group, then off the global columns: ``e``, ``U``, ``dof``."""
        p = self.problem
        where = np.full(p.n_residuals, -1)
        where[self.kept] = np.arange(len(self.kept))
        groups = []
        for labels, rows, _cols, B in blocks:
            kept_rows = where[rows]
            Bw = self.whiten_rows(rows, B)[kept_rows >= 0]
            con = np.isin(rows, self.constraint_rows)
            if con.any():  # exact lengths: the centres move only along them
                C = B[con] * self.row_scale[rows[con]][:, None]
                _, sc, vt = np.linalg.svd(C)
                rank = int(np.sum(sc > LOCAL_RCOND * max(sc.max(), 1e-300)))
                Bw = Bw @ vt[rank:].T
            Q = _orth(Bw, LOCAL_RCOND)
            groups.append(Group(labels, kept_rows[kept_rows >= 0], Q))
        self.groups = groups
        self.e = self.project_local(rw[:, None])[:, 0]
        Gl = self.project_local(Gw)
        scales = p.column_scales[global_columns(p)]
        U, S, _ = np.linalg.svd(Gl * scales, full_matrices=False)
        keep = S > RCOND * S[0] if S.size else np.zeros(0, bool)
        self.U = U[:, keep]
        self.e = self.e - self.U @ (self.U.T @ self.e)
        self.dof = len(self.kept) - sum(g.Q.shape[1] for g in groups) - self.U.shape[1]

    def project_local(self, Xw: np.ndarray) -> np.ndarray:
        """Whitened columns (m', k) with every group's local span removed."""
        X = np.array(Xw, dtype=float)
        for g in self.groups:
            if g.Q.size:
                X[g.rows] -= g.Q @ (g.Q.T @ X[g.rows])
        return X

    def project(self, X: np.ndarray) -> np.ndarray:
        """Columns ``X`` (m, k) in the problem's rows -> whitened and projected off the
        model's span (m', k)."""
        return self.project_whitened(self.whiten(X))

    def project_whitened(self, Xw: np.ndarray) -> np.ndarray:
        """Whitened columns (m', k) projected off the model's span."""
        Y = self.project_local(Xw)
        return Y - self.U @ (self.U.T @ Y)

    def touch_columns(self, V: np.ndarray) -> np.ndarray:
        """Residual columns (m, k) of probe displacements ``V`` (N, 3, k) per touch: along the
        sphere normal for sphere touches, all three for fixed points, 0 for lengths."""
        p = self.problem
        V = np.asarray(V, dtype=float)
        X = np.zeros((p.n_residuals, V.shape[2]))
        ns, nl = len(p.sphere_rows), len(p.length_values)
        X[:ns] = np.einsum("ni,nik->nk", self.normals, V[p.sphere_rows])
        X[ns + nl:] = V[p.point_rows].reshape(-1, V.shape[2])
        return X

    @property
    def rss(self) -> float:
        return float(self.e @ self.e)

    def augmented(self, Xt: np.ndarray):
        """(a copy of this space whose model also spans the projected columns ``Xt`` (m', k),
        their orthonormal basis Q (m', q)): ``e``, ``U`` and ``dof`` updated."""
        Q = _orth(Xt, 1e-8)
        new = copy.copy(self)
        new.U = np.concatenate([self.U, Q], axis=1)
        new.e = self.e - Q @ (Q.T @ self.e)
        new.dof = self.dof - Q.shape[1]
        return new, Q


def _orth(B: np.ndarray, rcond: float) -> np.ndarray:
    """Orthonormal basis (rows, rank) of the range of ``B``."""
    if not B.size:
        return np.zeros((B.shape[0], 0))
    U, S, _ = np.linalg.svd(B, full_matrices=False)
    return U[:, S > rcond * max(S.max(), 1e-300)]
