"""The residuals of a fit in the whitened metric, with what the model can explain projected out.

Linearise the problem at the fitted unknowns ``u``: residuals ``r`` (m,), Jacobian ``J`` (m, n)
of every free unknown (model parameters with their error terms, sphere centres, fixed points,
external instruments' registrations, the shared radius). Whiten both with the readings'
noise (the joint noise through dP/dq, plus each touch's own sigma when the data give one) --
per sphere touch the standard deviation of ``|P - C| - R``, per fixed-point or
external-instrument touch the Cholesky factor of its 3 x 3 covariance, per calibrated length
its sigma (0: an exact constraint, eliminated) -- or, when no noise is known, with the fit's
own row weights. Then project the whitened residuals off the range of the whitened Jacobian::

    e = (I - P_J) W r

For a linear model with Gaussian noise of that covariance, ``e`` is exactly ``(I - P_J) eps``
with eps ~ N(0, I): ``|e|^2`` is chi-square with ``dof = rows - rank(J)`` degrees of freedom,
whatever estimator produced ``u`` (least squares, weighted or not, with priors, a GA): the
projection removes whatever that estimator left in the model's span. A candidate error the
model lacks enters the same way, as columns ``X`` projected by the same ``P_J`` (see
:mod:`calib.analysis.diagnostics`).

The projection goes artifact by artifact (each artifact group's local unknowns -- a sphere's
centre, a ball bar's two centres, a fixed point, an instrument's registration, linked by
shared rows -- touch only its rows), then off the global columns left over, so the cost is
linear in the artifacts. Rank rule of the global part:
column-scaled singular values below ``RCOND`` x the largest count as zero
(:mod:`calib.linalg.subspace`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from ..linalg.subspace import RCOND
from ..problem.blocks import block_jacobian, global_columns
from ..problem.linearise import use_blocks
from ..problem.residuals import Problem

#: a local block's singular values below this x its largest are zero
LOCAL_RCOND = 1e-9


@dataclass(frozen=True)
class Group:
    """One artifact group: its labels, kept rows (indices into the space's rows), the
    orthonormal basis (rows, k) of what its local unknowns explain there, and its exact
    lengths (the problem's rows eliminated as constraints)."""

    labels: tuple[str, ...]
    rows: np.ndarray
    Q: np.ndarray
    constraints: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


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
    def _layout(self):
        """(sphere rows, length rows, 3-row touches: point then external touch indices)."""
        p = self.problem
        ne = len(getattr(p, "external_rows", ()))
        return len(p.sphere_rows), len(p.length_values), len(p.point_rows), ne

    def _whitening(self, joint_sigma) -> None:
        """Row scales (m,) of the one-row residuals, the 3 x 3 whitening blocks of the 3-row
        touches (fixed points, then external instruments), the kept rows."""
        p = self.problem
        ns, nl, npt, ne = self._layout()
        sigma = getattr(p.data, "sigma", None)
        self.noise_known = joint_sigma is not None or sigma is not None
        if not self.noise_known:
            scale = np.array(p.weights, dtype=float)
            r0 = ns + nl
            blocks = np.array([np.diag(scale[r0 + 3 * k: r0 + 3 * k + 3])
                               for k in range(npt + ne)]).reshape(npt + ne, 3, 3)
            scale[r0:] = 1.0
            constraint = np.zeros(nl, bool)
        else:
            cov = np.zeros((len(p.data), 3, 3))
            if joint_sigma is not None:
                Jq = self.joint_jacobian
                cov = np.einsum("nij,j,nkj->nik", Jq, np.asarray(joint_sigma, float) ** 2, Jq)
            if sigma is not None:  # each residual of a touch has that sigma
                cov = cov + sigma[:, None, None] ** 2 * np.eye(3)
            n = self.normals
            s_sph = np.sqrt(np.einsum("ni,nij,nj->n", n, cov[p.sphere_rows], n))
            s_len = np.array([_length_sigma(p, k, self.length_sigma) for k in range(nl)])
            constraint = s_len <= 0
            scale = np.concatenate([1 / np.maximum(s_sph, 1e-300),
                                    1 / np.where(constraint, 1.0, s_len),
                                    np.ones(3 * (npt + ne))])
            touch_cov = cov[p.point_rows]
            if ne:
                R = self._external_rotations()
                ext = np.einsum("nij,njk,nlk->nil", R, cov[p.external_rows], R)
                touch_cov = np.concatenate([touch_cov, ext])
            blocks = np.linalg.inv(np.linalg.cholesky(touch_cov + 1e-300 * np.eye(3)))
        self.row_scale, self.blocks = scale, blocks
        self.constraint_rows = ns + np.flatnonzero(constraint)
        keep = np.ones(p.n_residuals, bool)
        keep[self.constraint_rows] = False
        self.kept = np.flatnonzero(keep)
        touch = np.full(p.n_residuals, -1)
        touch[:ns] = p.sphere_rows
        touch[ns + nl: ns + nl + 3 * npt] = np.repeat(p.point_rows, 3)
        if ne:
            touch[ns + nl + 3 * npt:] = np.repeat(p.external_rows, 3)
        self.touch = touch[self.kept]

    def _external_rotations(self) -> np.ndarray:
        """(ne, 3, 3) the registration rotation of every external touch."""
        p = self.problem
        R, _ = p.registration_transforms(self.u)
        return R[p.external_of_row]

    def whiten(self, X: np.ndarray) -> np.ndarray:
        """Whitened rows (m', k) of columns ``X`` (m, k) in the problem's residual rows."""
        return self.whiten_rows(np.arange(self.problem.n_residuals), X)[self.kept]

    def whiten_rows(self, rows: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Whitened ``X`` (len(rows), k) on the problem's residual ``rows``; a 3-row touch's
        rows must come together and in order (as they do in an artifact's rows)."""
        ns, nl, _, _ = self._layout()
        W = np.asarray(X, dtype=float) * self.row_scale[rows][:, None]
        tri = rows >= ns + nl
        if tri.any():
            touch = (rows[tri] - ns - nl)[::3] // 3
            pts = W[tri].reshape(len(touch), 3, -1)
            W[tri] = np.einsum("nij,njk->nik", self.blocks[touch], pts).reshape(-1, W.shape[1])
        return W

    def unwhiten(self, e: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Residual units [m] of whitened values ``e`` on kept rows ``rows`` (a 3-row touch's
        three rows together)."""
        p = self.problem
        ns, nl, _, _ = self._layout()
        full = np.zeros(p.n_residuals)
        full[self.kept[rows]] = e
        out = full / np.where(self.row_scale > 0, self.row_scale, 1.0)
        if len(self.blocks):
            tri = full[ns + nl:].reshape(len(self.blocks), 3)
            out[ns + nl:] = np.linalg.solve(self.blocks, tri[..., None])[..., 0].ravel()
        return out[self.kept[rows]]

    # ------------------------------------------------------------------- Jacobian
    def _jacobian(self):
        """(global columns G (m, g) unweighted, [(labels, rows, cols, B) per artifact group]):
        the block path's families for many artifacts, else the groups of local unknowns
        (centres, points, registrations) linked by shared rows in the dense Jacobian."""
        p = self.problem
        names = [k.name for k in p.unknowns]
        if use_blocks(p):
            _, bj = block_jacobian(p, self.u)
            w = np.where(p.weights > 0, p.weights, 1.0)
            G = bj.A / w[:, None]
            blocks = [(_labels(names, f.cols[b]), f.rows[b], f.cols[b],
                       f.B[b] / w[f.rows[b]][:, None])
                      for f in bj.families for b in range(len(f.rows))]
            return G, blocks
        import scipy.sparse.csgraph  # on use: the modules importing this one start faster

        _, J = p._raw(self.u, True)
        gcols = global_columns(p)
        local = np.setdiff1d(np.arange(p.n_unknowns), gcols)
        # local columns are linked by a row group they share (a one-row residual, or the
        # three rows of a 3-row touch) and by their artifact label
        ns, nl, _, _ = self._layout()
        group_of_row = np.arange(p.n_residuals)
        group_of_row[ns + nl:] = ns + nl + (group_of_row[ns + nl:] - ns - nl) // 3
        hit = scipy.sparse.csr_matrix((J[:, local] != 0).astype(float)).tocoo()
        rg = scipy.sparse.csr_matrix((hit.data, (group_of_row[hit.row], hit.col)),
                                     shape=(p.n_residuals, len(local)))
        label = [_labels(names, [c]) for c in local]
        nxt = [k for k in range(len(local) - 1) if label[k] == label[k + 1]]
        same = scipy.sparse.csr_matrix((np.ones(len(nxt)), (nxt, [k + 1 for k in nxt])),
                                       shape=(len(local), len(local)))
        graph = (rg.T @ rg) + same
        n_comp, comp = scipy.sparse.csgraph.connected_components(graph, directed=False)
        blocks = []
        for c in range(n_comp):
            cols = local[comp == c]
            touched = np.any(J[:, cols] != 0, axis=1)
            rows = np.flatnonzero(np.isin(group_of_row, group_of_row[touched]))
            blocks.append((_labels(names, cols), rows, cols, J[np.ix_(rows, cols)]))
        return J[:, gcols], blocks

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
            groups.append(Group(labels, kept_rows[kept_rows >= 0], Q, rows[con]))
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
        sphere normal for sphere touches, all three for fixed points, turned by the
        registration for external instruments, 0 for lengths."""
        p = self.problem
        V = np.asarray(V, dtype=float)
        X = np.zeros((p.n_residuals, V.shape[2]))
        ns, nl, npt, ne = self._layout()
        X[:ns] = np.einsum("ni,nik->nk", self.normals, V[p.sphere_rows])
        X[ns + nl: ns + nl + 3 * npt] = V[p.point_rows].reshape(-1, V.shape[2])
        if ne:
            ext = np.einsum("nij,njk->nik", self._external_rotations(), V[p.external_rows])
            X[ns + nl + 3 * npt:] = ext.reshape(-1, V.shape[2])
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


def _labels(names: list[str], cols) -> tuple[str, ...]:
    """The artifact labels of local unknown columns (``center_x[S1]`` -> S1)."""
    return tuple(sorted({names[c].split("[", 1)[1][:-1] for c in cols}))


def _length_sigma(problem: Problem, k: int, default: float) -> float:
    """The standard deviation [m] of calibrated length k: its own, else ``default``."""
    own = getattr(problem.artifacts, "length_sigma", None)
    value = own(k) if callable(own) else None
    return default if value is None else value


def _orth(B: np.ndarray, rcond: float) -> np.ndarray:
    """Orthonormal basis (rows, rank) of the range of ``B``."""
    if not B.size:
        return np.zeros((B.shape[0], 0))
    U, S, _ = np.linalg.svd(B, full_matrices=False)
    return U[:, S > rcond * max(S.max(), 1e-300)]
