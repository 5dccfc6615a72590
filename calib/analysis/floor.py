"""The floor of a calibration's held-out error, and the one workspace sampler.

Definition (stated once, in ``docs/calibration.md``, "The floor"): the floor is the predicted
RMS 3D probe error, after the best rigid alignment, of the *estimator actually used* at given
evaluation joints, to first order, from the random errors of the readings alone::

    floor^2 = floor_param^2 + floor_reading^2

- ``floor_param``: the covariance of the fitted parameters, propagated to the evaluation
  probe positions. The covariance is that of the fit *as it is weighted*: with residual
  weights W (1 for a plain least-squares fit) and residual noise covariance S, on the
  identifiable subspace (column-scaled SVD, :mod:`calib.linalg.subspace`)::

      cov = (J_w' J_w)^+ J_w' S_w J_w (J_w' J_w)^+,   J_w = W J,  S_w = W S W

  (the sandwich form; it reduces to (J_w' J_w)^+ when the weights whiten the noise).
- ``floor_reading``: the random error the evaluation readings carry themselves (read noise
  and quantisation of each joint, propagated through dP/dq).

Both terms are projected off the six rigid motions the alignment absorbs. Systematic errors
(encoder harmonics, compliance, anything the model cannot represent) are not in the floor:
representing them is the model's job.

The workspace sampler :func:`workspace_joints` draws evaluation joints uniformly inside the
joint ranges; suites, ``armcal identify --floor-at workspace``, the error maps and
experiment design all draw from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .chisquare import mixture_chi2_quantile, weighted_chi2_quantile
from .estimator import (  # noqa: F401  (param_covariance, residual_noise: public here too)
    estimator_map,
    param_covariance,
    residual_noise,
    term_bias,
)

#: fraction of each joint range kept free at both ends by the workspace sampler
WORKSPACE_MARGIN = 0.05
#: evaluation points and seed of ``armcal identify --floor-at workspace``
WORKSPACE_POINTS = 300
WORKSPACE_SEED = 0

#: parameters of each model that carry the column's scale and tilt (by name): the
#: directions a length standard fixes (see :func:`floor_shares`)
WEAK_DIRECTIONS = {
    "rpy+": {"scale": ("scale_0",), "tilt": ("tilt_x_0", "tilt_y_0")},
    "poe": {"scale": ("scale_0",), "tilt": ("axis_a_0", "axis_b_0")},
    "dh": {"tilt": ("alpha_0",)},
    "mdh": {"tilt": ("alpha_0", "beta_0")},
}


def workspace_joints(ranges: np.ndarray, n: int, rng: np.random.Generator,
                     margin: float = WORKSPACE_MARGIN) -> np.ndarray:
    """(n, n_joints) joints drawn uniformly inside ``ranges`` (n_joints, 2) (SI: [m] for a
    prismatic joint, [rad] for a revolute one; the 1P3R arm: d0, theta1..3), ``margin``
    fraction of each range kept free at both ends."""
    r = np.asarray(ranges, dtype=float)
    lo = r[:, 0] + margin * (r[:, 1] - r[:, 0])
    hi = r[:, 1] - margin * (r[:, 1] - r[:, 0])
    return rng.uniform(lo, hi, (n, len(r)))


def reading_sigma(angle_noise: float = 0.0, angle_step: float = 0.0,
                  column_noise: float = 0.0, column_step: float = 0.0) -> np.ndarray:
    """Standard deviation (4,) of one reading's random error (d0 [m], theta1..3 [rad]):
    read noise and quantisation (uniform over one count: step / sqrt(12)) combined."""
    a = np.hypot(angle_noise, angle_step / np.sqrt(12))
    d = np.hypot(column_noise, column_step / np.sqrt(12))
    return np.array([d, a, a, a])


@dataclass(frozen=True)
class Floor:
    """A floor and its terms [um]: ``param_um`` (the readings' noise through the fit),
    ``bias_um`` (directions the estimator holds or shrinks, at the truth's assumed size;
    0 for an unregularised fit), ``reading_um`` (None when the readings' noise is not known:
    then ``total_um`` leaves it out); ``p05_um`` / ``p95_um``: the 5 % and 95 % points of
    the predicted distribution of one calibration's held-out RMS (None where not computed);
    ``at``: where it was evaluated (``workspace``, ``touches``, ``heldout``...),
    ``n_points`` evaluation points."""

    param_um: float
    reading_um: float | None
    at: str
    n_points: int
    bias_um: float = 0.0
    p05_um: float | None = None
    p95_um: float | None = None

    @property
    def total_um(self) -> float:
        return float(np.hypot(np.hypot(self.param_um, self.reading_um or 0.0), self.bias_um))

    def to_json(self) -> dict:
        return {"floor_um": self.total_um, "floor_param_um": self.param_um,
                "floor_bias_um": self.bias_um, "floor_reading_um": self.reading_um,
                "floor_p05_um": self.p05_um, "floor_p95_um": self.p95_um,
                "floor_at": self.at, "floor_points": self.n_points}


def rigid_motion_basis(tips: np.ndarray) -> np.ndarray:
    """Orthonormal basis (3N, 6) of the small rigid motions (translations, rotations) of the
    points ``tips`` (N, 3): what a best rigid alignment absorbs."""
    return _rigid_basis(tips).reshape(3 * len(tips), 6)


def _rigid_basis(tips: np.ndarray) -> np.ndarray:
    """Orthonormal basis (N, 3, 6) of the small rigid motions of points tips (N, 3)."""
    n = len(tips)
    G = np.zeros((n, 3, 6))
    G[:, :, :3] = np.eye(3)
    x, y, z = tips[:, 0], tips[:, 1], tips[:, 2]
    G[:, 0, 4], G[:, 0, 5] = z, -y
    G[:, 1, 3], G[:, 1, 5] = -z, x
    G[:, 2, 3], G[:, 2, 4] = y, -x
    Q = np.linalg.qr(G.reshape(3 * n, 6))[0]
    return Q.reshape(n, 3, 6)


def _mean_square(B: np.ndarray, Q: np.ndarray | None) -> float:
    """|P B|_F^2 / N for the (3N, k) matrix B given as (N, 3, k), P the projector off the
    rigid motions Q (N, 3, 6) (the identity when Q is None)."""
    total = float(np.sum(B**2))
    if Q is not None:
        total -= float(np.sum(np.einsum("nia,nik->ak", Q, B) ** 2))
    return max(total, 0.0) / len(B)


def _tip_jacobian(model, params, joints, forces):
    """(tips (N, 3), dP/dp (N, 3, P)) at ``joints``; ``forces`` (N, 3) [N] on the probe for
    a model with a compliance term (None: gravity only), ignored by the others."""
    if forces is not None and getattr(model, "compliance", False):
        return model.jacobian_params(params, joints, forces)
    return model.jacobian_params(params, joints)


def param_term(model, params: np.ndarray, free: np.ndarray, cov: np.ndarray,
               joints: np.ndarray, aligned: bool = True, forces=None) -> float:
    """RMS 3D tip error [m] at ``joints`` (N, 4) from parameter covariance ``cov``
    (n_free, n_free) of the ``free`` parameters (after alignment when ``aligned``);
    ``forces``: see :func:`_tip_jacobian`."""
    tips, Jp = _tip_jacobian(model, params, joints, forces)
    w, E = np.linalg.eigh(cov)
    A = Jp[..., free] @ (E * np.sqrt(np.maximum(w, 0.0)))  # (N, 3, n_free)
    return float(np.sqrt(_mean_square(A, _rigid_basis(tips) if aligned else None)))


def param_weights(model, params: np.ndarray, free: np.ndarray, cov: np.ndarray,
                  joints: np.ndarray, aligned: bool = True, forces=None,
                  mean: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The held-out mean square [m^2] caused by a parameter error ~ N(``mean``, ``cov``)
    (n_free,) [SI] as ``sum_k w_k (z_k + b_k)^2``, z_k independent standard normal:
    (weights w (r,), noncentralities b^2 (r,)) -- the eigenvalues of the aligned per-point
    tip-error covariance in the whitened parameter error, and the mean's share of each."""
    return _weights(_aligned_gram(model, params, free, joints, aligned, forces), cov, mean)


def _aligned_gram(model, params, free, joints, aligned, forces) -> np.ndarray:
    """H (n_free, n_free) [m^2 per SI^2]: the mean over the points ``joints`` of the aligned
    tip Jacobian's A'A, so that a parameter error dx moves them by dx' H dx in mean square."""
    tips, Jp = _tip_jacobian(model, params, joints, forces)
    A = Jp[..., free]  # (N, 3, n_free)
    if aligned:
        Q = _rigid_basis(tips)
        A = A - np.einsum("nia,ak->nik", Q, np.einsum("nia,nik->ak", Q, A))
    A = A.reshape(-1, A.shape[-1])
    return A.T @ A / len(tips)


def _weights(H: np.ndarray, cov: np.ndarray, mean: np.ndarray | None):
    """:func:`param_weights` given the aligned Gram matrix ``H`` (:func:`_aligned_gram`)."""
    wc, Ec = np.linalg.eigh(cov)
    keep = wc > 1e-12 * max(wc.max(), 1e-300)
    L = Ec[:, keep] * np.sqrt(wc[keep])
    w, U = np.linalg.eigh(L.T @ H @ L)
    if mean is None:
        return np.maximum(w, 0.0), np.zeros_like(w)
    b = U.T @ ((Ec[:, keep].T @ mean) / np.sqrt(wc[keep]))
    return np.maximum(w, 0.0), b**2


def reading_term(model, params: np.ndarray, joints: np.ndarray, joint_sigma: np.ndarray,
                 aligned: bool = True) -> float:
    """RMS 3D tip error [m] at ``joints`` (N, 4) from independent reading errors of
    standard deviation ``joint_sigma`` (4,) at each point (after alignment when
    ``aligned``: the alignment absorbs a little of it)."""
    tips, Jq = model.jacobian_joints(params, joints)
    B = Jq * np.asarray(joint_sigma, float)  # (N, 3, 4), one block per point
    if not aligned:
        return float(np.sqrt(_mean_square(B, None)))
    Q = _rigid_basis(tips)
    # the blocks are independent: |P B|^2 = |B|^2 - sum_a |Q_a' B|^2 over the block diagonal
    n = len(B)
    total = float(np.sum(B**2)) - float(np.sum(np.einsum("nia,nik->ank", Q, B) ** 2))
    return float(np.sqrt(max(total, 0.0) / n))


def reading_weights(model, params: np.ndarray, joints: np.ndarray, joint_sigma: np.ndarray,
                    total: float) -> np.ndarray:
    """Weights (3N,) [m^2] of the reading term's chi-square parts: each point's 3x3
    covariance's eigenvalues / N, scaled to sum to ``total`` [m^2] (the aligned term; the
    alignment's coupling of the points is below 1 % of it and left out of the shape)."""
    _, Jq = model.jacobian_joints(params, joints)
    B = Jq * np.asarray(joint_sigma, float)
    w = np.linalg.eigvalsh(np.einsum("nik,njk->nij", B, B)).ravel() / len(B)
    return w * (total / w.sum()) if w.sum() > 0 else w


def floor(problem, u: np.ndarray, joints: np.ndarray, at: str, *,
          joint_sigma: np.ndarray | None = None, touch_sigma: float | None = None,
          reading: np.ndarray | None = None, length_sigma: float = 0.0,
          aligned: bool = True, cov: np.ndarray | None = None, forces=None,
          term_cap: dict | None = None) -> Floor:
    """The floor of ``problem`` fitted at ``u``, evaluated at ``joints`` (N, 4): the
    expected held-out RMS of the estimator as used (docs/calibration.md, "The floor").

    joint_sigma (4,): random error of one calibration reading (gives the residual noise);
    touch_sigma [m]: a uniform per-residual noise instead; reading (4,): random error of one
    evaluation reading (default ``joint_sigma``; zeros for exact readings; None with
    ``touch_sigma`` alone: reading term unknown); cov: the :func:`param_covariance` of
    these inputs when already computed; forces (N, 3) [N]: the probe forces a compliance
    model predicts the evaluation points with; term_cap {group: SI}: the largest size a term
    group of the truth is given in the bias (a documented prior range; default none beyond
    what the data leave open). The bias of term priors needs ``joint_sigma``."""
    joints = np.asarray(joints, dtype=float)
    M = estimator_map(problem, u) if cov is None or problem.priors is not None else None
    if cov is None:
        cov = param_covariance(problem, u, joint_sigma, touch_sigma, length_sigma, M=M)
    bias = (None if joint_sigma is None else
            term_bias(problem, u, joint_sigma, M, term_cap, length_sigma))
    params = problem.split(u)[0]
    model, free = problem.model, problem.free
    p = param_term(model, params, free, cov, joints, aligned, forces)
    reading = joint_sigma if reading is None else reading
    r = None if reading is None else reading_term(model, params, joints, reading, aligned)
    wr = reading_weights(model, params, joints, reading, r**2) if r else None

    def with_reading(comps):
        if wr is None:
            return comps
        return [(np.concatenate([w, wr]), np.concatenate([nc, np.zeros_like(wr)]))
                for w, nc in comps]

    if bias is None:
        (w, nc), = with_reading([param_weights(model, params, free, cov, joints, aligned,
                                               forces)])
        lo, hi = (np.sqrt(weighted_chi2_quantile(w, q, nc)) * 1e6 for q in (0.05, 0.95))
        return Floor(p * 1e6, None if r is None else r * 1e6, at, len(joints), 0.0,
                     float(lo), float(hi))
    # the bias averaged over the groups' size draws (the centre and the 5 % point), and at
    # the largest sizes the data cannot exclude (the 95 % point)
    draws, (m_up, c_up) = bias
    second = np.mean([c + np.outer(m, m) for m, c in draws], axis=0)
    b = param_term(model, params, free, second, joints, aligned, forces)
    H = _aligned_gram(model, params, free, joints, aligned, forces)
    lo = mixture_chi2_quantile(with_reading([_weights(H, cov + c, m) for m, c in draws]), 0.05)
    (w, nc), = with_reading([_weights(H, cov + c_up, m_up)])
    hi = weighted_chi2_quantile(w, 0.95, nc)
    return Floor(p * 1e6, None if r is None else r * 1e6, at, len(joints), b * 1e6,
                 float(np.sqrt(lo) * 1e6), float(np.sqrt(hi) * 1e6))


def floor_shares(problem, u: np.ndarray, joints: np.ndarray, cov: np.ndarray,
                 aligned: bool = True) -> dict:
    """Share (0..1) of the parameter term's square that would vanish if each weak direction
    group of the model (:data:`WEAK_DIRECTIONS`: column scale, column tilt) were known
    exactly: 1 - floor_param^2(group known) / floor_param^2, with the rest's covariance
    conditioned on the group (Schur complement). {group: share} for the groups the model
    has free."""
    names = [p.name for p, f in zip(problem.model.parameters, problem.free, strict=True) if f]
    params = problem.split(u)[0]
    full = param_term(problem.model, params, problem.free, cov, joints, aligned) ** 2
    out = {}
    for group, members in WEAK_DIRECTIONS.get(problem.model.name, {}).items():
        g = np.isin(names, members)
        if not g.any() or full <= 0:
            continue
        r = ~g
        Cgg = cov[np.ix_(g, g)]
        Crg = cov[np.ix_(r, g)]
        cond = np.zeros_like(cov)
        cond[np.ix_(r, r)] = cov[np.ix_(r, r)] - Crg @ np.linalg.pinv(Cgg) @ Crg.T
        known = param_term(problem.model, params, problem.free, cond, joints, aligned) ** 2
        out[group] = float(min(max(1.0 - known / full, 0.0), 1.0))
    return out
