"""A Problem linearised at u, dense or in blocks: the one seam LM, the covariance, the rank
check and the identifiability analysis go through.

Dense: ``problem.jacobian`` and the SVD of :mod:`calib.linalg.subspace` (cost O(m n^2), memory O(m
n)
with n growing with the artifacts). Blocks: :mod:`calib.problem.blocks` and
:mod:`calib.linalg.schur` (centres and points eliminated per artifact; cost and memory linear in the
artifacts). Both apply the same rank rule and give the same steps, covariance and floor
(``tests/test_blocks.py``). :func:`use_blocks` chooses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..linalg.blocks import BlockJacobian
from ..linalg.schur import ReducedSystem
from ..linalg.subspace import RCOND, scaled_svd
from .blocks import block_jacobian, global_columns, pattern, supports_blocks

#: LM, covariance and rank check go through blocks from this many local (artifact) unknowns
#: (about where block LM overtakes dense LM: 20-30 spheres, measured with 8 touches each)
BLOCK_MIN_LOCAL = 90
#: the identifiability analysis goes through blocks from this many unknowns (below, the dense
#: SVD gives its descriptive fields -- full spectrum, base set over all unknowns)
ANALYSE_BLOCK_MIN_UNKNOWNS = 1500


def n_local(problem) -> int:
    """Artifact unknowns eliminated per block: centres and points."""
    return problem.n_centres + problem.n_points


def use_blocks(problem, *, analysis: bool = False) -> bool:
    """Whether the block path serves this problem (see the two thresholds)."""
    if not supports_blocks(problem):
        return False
    if analysis:
        return problem.n_unknowns >= ANALYSE_BLOCK_MIN_UNKNOWNS
    return n_local(problem) >= BLOCK_MIN_LOCAL


def linearise(problem, u: np.ndarray):
    """Weighted (residuals (m,), Jacobian): an ndarray (m, n) or a BlockJacobian."""
    return block_jacobian(problem, u) if use_blocks(problem) else problem.jacobian(u)


class _DenseSystem:
    """Today's dense LM system: SVD of the column-scaled J, steps on the retained span."""

    def __init__(self, problem, J, r, rcond):
        U, S, Vt, keep = scaled_svd(problem, J, rcond)
        self.Sk, self.Vk = S[keep], Vt[keep]
        self.g = U[:, keep].T @ r
        self.smax, self.rank = float(self.Sk[0]), int(keep.sum())

    def step(self, lam: float) -> np.ndarray:
        return -(self.Vk.T @ (self.Sk / (self.Sk**2 + lam) * self.g))


class _BlockSystem:
    """The same on a BlockJacobian through the reduced system (rows scaled by w)."""

    def __init__(self, problem, J: BlockJacobian, r, w, rcond):
        self.red = ReducedSystem(J.scaled(w, pattern(problem).column_scales), r * w, rcond)
        self.smax, self.rank = self.red.smax, self.red.rank

    def step(self, lam: float) -> np.ndarray:
        return self.red.step(lam)


def restricted_system(problem, J, r: np.ndarray, w: np.ndarray, rcond: float = RCOND):
    """The LM system of residuals r*w and Jacobian rows scaled by w (robust weights):
    ``.smax`` (largest singular value, column-scaled), ``.rank``, ``.step(lam)`` -> dz (n,)
    column-scaled, restricted to the identifiable directions."""
    if isinstance(J, BlockJacobian):
        return _BlockSystem(problem, J, r, w, rcond)
    return _DenseSystem(problem, J * w[:, None], r * w, rcond)


def reduced_system(problem, u: np.ndarray, rcond: float = RCOND) -> ReducedSystem:
    """The column-scaled weighted problem at u with the artifact unknowns eliminated."""
    r, J = block_jacobian(problem, u)
    return ReducedSystem(J.scaled(None, pattern(problem).column_scales), r, rcond)


def block_covariance(problem, u: np.ndarray, rcond: float = RCOND):
    """As :func:`calib.solvers.result.covariance` through blocks: (P, P) covariance, rank."""
    red = reduced_system(problem, u, rcond)
    s = pattern(problem).column_scales[global_columns(problem)]
    cov_g = red.sigma2() * red.covariance() * np.outer(s, s)
    P, nf = problem.model.n_params, problem.n_free
    cov = np.zeros((P, P))
    idx = np.flatnonzero(problem.free)
    cov[np.ix_(idx, idx)] = cov_g[:nf, :nf]
    return cov, red.rank


def rank_at(problem, u: np.ndarray, rcond: float = RCOND) -> int:
    """Rank of the column-scaled Jacobian at u under the rule of :mod:`calib.linalg.subspace`."""
    if use_blocks(problem):
        return reduced_system(problem, u, rcond).rank
    _, J = problem.jacobian(u)
    return int(scaled_svd(problem, J, rcond)[3].sum())


@dataclass(frozen=True)
class Spectrum:
    """What the identifiability analysis reads of the Jacobian at u.

    singular_values (descending) and keep (mask of retained ones, as many as the rank);
    reduced: True when they are those of the eliminated form rather than J's -- the blocks'
    (s) and the reduced system's (omega) of :mod:`calib.linalg.schur`, n values in all whose count
    above tau is J's rank and whose smallest approximate J's; rank; null (n, n - rank) dropped
    directions (column-scaled); column_norms (n,) of the column-scaled J; base: indices of a
    base set (QR with column pivoting); cov_free (n_free, n_free): covariance of the free
    parameters (SI) for unit residual variance on the identifiable part.
    """

    singular_values: np.ndarray
    keep: np.ndarray
    reduced: bool
    rank: int
    null: np.ndarray
    column_norms: np.ndarray
    base: list
    cov_free: np.ndarray


def spectrum(problem, u: np.ndarray, rcond: float = RCOND) -> Spectrum:
    """The Spectrum at u, dense or through blocks (:func:`use_blocks` with analysis=True)."""
    if use_blocks(problem, analysis=True):
        return _block_spectrum(problem, u, rcond, pattern(problem).column_scales)
    s = problem.column_scales
    nf = problem.n_free
    _, J = problem.jacobian(u)
    Js = J * s
    _, S, Vt, keep = scaled_svd(problem, J, rcond)
    rank = int(keep.sum())
    import scipy.linalg  # on use: the light commands (--version, the schema) never load it

    _, _, piv = scipy.linalg.qr(Js, mode="economic", pivoting=True)
    V = Vt[keep].T / S[keep]
    cov_free = ((V @ V.T) * np.outer(s, s))[:nf, :nf]
    return Spectrum(S, keep, False, rank, Vt[~keep].T, np.linalg.norm(Js, axis=0),
                    sorted(piv[:rank].tolist()), cov_free)


def _block_spectrum(problem, u, rcond, s) -> Spectrum:
    r, J = block_jacobian(problem, u)
    Js = J.scaled(None, s)
    red = ReducedSystem(Js, r, rcond)
    g = global_columns(problem)
    sv = np.sort(np.concatenate([red.s, red.reduced_singular_values]))[::-1]
    keep = sv > red.tau
    n_red = int((red.reduced_singular_values > red.tau).sum())
    import scipy.linalg

    _, _, piv = scipy.linalg.qr(red.R, mode="economic", pivoting=True)
    base = sorted(_base_local_columns(red, J).tolist() + g[piv[:n_red]].tolist())
    nf = problem.n_free
    cov_free = (red.covariance() * np.outer(s[g], s[g]))[:nf, :nf]
    return Spectrum(sv, keep, True, red.rank, red.null_basis(), Js.column_norms(), base,
                    cov_free)


def _base_local_columns(red: ReducedSystem, J: BlockJacobian) -> np.ndarray:
    """The local columns of the base set: every block's, less its last columns when the
    block has held (unidentifiable) directions -- one per held direction."""
    out, o = [], 0
    for f in J.families:
        nb, kb = f.cols.shape
        held = (~red.keep_local[o: o + nb * kb]).reshape(nb, kb).sum(axis=1)
        out.append(f.cols[np.arange(kb)[None, :] < (kb - held)[:, None]])
        o += nb * kb
    return np.concatenate(out + [np.zeros(0, int)])
