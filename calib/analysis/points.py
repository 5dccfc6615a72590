"""The predicted uncertainty of points, in the frame a calibration's tips are in.

**The calibration frame** (``docs/calibration.md``, "The calibration frame"). Artifacts at
unknown places never fix where the arm stands: a calibration determines the probe positions
only up to one rigid motion of the whole arm (how many of the six motions the data leave
free is computed, :func:`undetermined_motions`). The tips a calibration predicts are in its
*calibration frame*: the arm's nominal base frame, realised by the gauge choice of the fit
-- every direction the data do not determine is held at its nominal value (the minimum-norm
change from the nominal parameters, LM's steps). Relative to the true arm this frame is off
by an unknown rigid motion (the true base error, which no sphere, length or fixed point at
an unknown place reveals), so the uncertainty of a tip is stated *relative*: that of its
error after the best rigid alignment of the calibrated arm onto the true one over the
reference workspace (:func:`reference_joints`: the workspace sampler's 300 configurations,
seed 0). Distances, forms and every ISO figure are free of that motion.

Per point, to first order, with the parameter covariance C (P, P) and A_q = J_q - G_q M
(J: dP/dp; G_q (3, 6): the small rigid motions at the point; M (6, P): the rigid motion the
alignment over the reference takes out of a parameter change, least squares)::

    cov(e_q) = A_q C A_q'  (+ Jq_q S Jq_q' for the point's own reading noise S)

The workspace figures: ``rms`` = sqrt(mean trace cov(e_q)) over the reference points, and
``p95`` the 95th percentile of |e_q| over the points and the noise (seeded Monte Carlo,
:data:`P95_DRAWS` draws per point).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .floor import WORKSPACE_POINTS, WORKSPACE_SEED, rigid_motion_basis, workspace_joints

#: draws per reference point for the p95 (seeded: the same file gives the same figure)
P95_DRAWS = 200
P95_SEED = 0
#: a direction moving the workspace tips by less than this per unit (1 mm or 1 mrad) of the
#: column-scaled unknowns, RMS [m], moves nothing (relative 1e-6 of a typical lever arm)
MOTION_TOL = 1e-9


def reference_joints(ranges: np.ndarray) -> np.ndarray:
    """(300, n_joints) the reference workspace: the workspace sampler's configurations
    (seed 0) inside ``ranges`` (n_joints, 2) SI."""
    return workspace_joints(ranges, WORKSPACE_POINTS, np.random.default_rng(WORKSPACE_SEED))


def rigid_generators(tips: np.ndarray) -> np.ndarray:
    """(N, 3, 6): the displacement of each point ``tips`` (N, 3) [m] under a unit translation
    along x, y, z and a unit small rotation [rad] about x, y, z (through the origin)."""
    n = len(tips)
    G = np.zeros((n, 3, 6))
    G[:, :, :3] = np.eye(3)
    x, y, z = tips[:, 0], tips[:, 1], tips[:, 2]
    G[:, 1, 3], G[:, 2, 3] = -z, y
    G[:, 0, 4], G[:, 2, 4] = z, -x
    G[:, 0, 5], G[:, 1, 5] = -y, x
    return G


def _jacobian(model, params, joints, forces=None):
    """(tips (N, 3), dP/dp (N, 3, P)); a model with a compliance term under the probe
    ``forces`` (N, 3) [N] (None: zero force)."""
    if forces is not None and model.compliance:
        return model.jacobian_params(params, joints, forces=forces)
    return model.jacobian_params(params, joints)


def alignment_map(model, params: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(6, P): the small rigid motion the best alignment over the reference joints ``ref``
    (R, n_joints) removes per unit change of each parameter (least squares)."""
    tips, J = _jacobian(model, params, ref)
    G = rigid_generators(tips).reshape(-1, 6)
    return np.linalg.lstsq(G, J.reshape(-1, J.shape[-1]), rcond=None)[0]


def aligned_covariances(model, params: np.ndarray, cov: np.ndarray, joints: np.ndarray,
                        ref: np.ndarray | None, joint_sigma: np.ndarray | None = None,
                        forces: np.ndarray | None = None) -> np.ndarray:
    """(N, 3, 3) [m^2]: covariance of the error of each tip at ``joints`` (N, n_joints) after
    the best rigid alignment over ``ref`` (None: no alignment, the absolute error), from the
    parameter covariance ``cov`` (P, P) [SI] and, when given, the point's own reading noise
    ``joint_sigma`` (n_joints,) [SI]; under the probe ``forces`` (N, 3) [N] when given."""
    tips, J = _jacobian(model, params, joints, forces)
    A = J if ref is None else J - rigid_generators(tips) @ alignment_map(model, params, ref)
    w, E = np.linalg.eigh(0.5 * (cov + cov.T))
    L = A @ (E * np.sqrt(np.maximum(w, 0.0)))  # (N, 3, P)
    C = np.einsum("nip,njp->nij", L, L)
    if joint_sigma is not None:
        _, Jq = model.jacobian_joints(params, joints)
        B = Jq * np.asarray(joint_sigma, float)
        C = C + np.einsum("nik,njk->nij", B, B)
    return C


@dataclass(frozen=True)
class PointUncertainty:
    """The predicted 3D point error over the reference workspace, relative (after the best
    rigid alignment) [um]: ``rms`` and ``p95`` of all contributions; ``parameters_rms`` the
    calibration's own (its covariance), ``reading_rms`` one reading's (None: not given)."""

    rms: float
    p95: float
    parameters_rms: float
    reading_rms: float | None
    n_points: int

    def to_json(self) -> dict:
        return {"rms": self.rms, "p95": self.p95, "parameters_rms": self.parameters_rms,
                "reading_rms": self.reading_rms, "at": "workspace",
                "points": self.n_points, "frame": "relative (after the best rigid "
                "alignment over the reference workspace)"}


def norm_quantile(covs: np.ndarray, q: float = 0.95, draws: int = P95_DRAWS,
                  seed: int = P95_SEED) -> float:
    """The ``q`` quantile of |e| [m] for e drawn from N(0, covs[i]) with every point i
    (N, 3, 3) equally likely (seeded Monte Carlo, ``draws`` per point)."""
    w, E = np.linalg.eigh(covs)
    z = np.random.default_rng(seed).standard_normal((len(covs), draws, 3))
    r = np.linalg.norm(z * np.sqrt(np.maximum(w, 0.0))[:, None, :], axis=-1)
    return float(np.quantile(r, q))


def point_uncertainty(model, params: np.ndarray, cov: np.ndarray, ranges: np.ndarray,
                      joint_sigma: np.ndarray | None = None) -> PointUncertainty:
    """The relative point uncertainty of a calibration (``params``, covariance ``cov``) over
    the reference workspace of ``ranges``, with the readings' noise ``joint_sigma`` when
    known."""
    ref = reference_joints(ranges)
    Cp = aligned_covariances(model, params, cov, ref, ref)
    C = aligned_covariances(model, params, cov, ref, ref, joint_sigma) if \
        joint_sigma is not None else Cp
    rms = lambda c: float(np.sqrt(np.mean(np.einsum("nii->n", c))) * 1e6)  # noqa: E731
    reading = None if joint_sigma is None else float(np.sqrt(max(rms(C) ** 2 - rms(Cp) ** 2,
                                                                 0.0)))
    return PointUncertainty(rms(C), norm_quantile(C) * 1e6, rms(Cp), reading, len(ref))


def undetermined_motions(model, params: np.ndarray, null_params: np.ndarray,
                         ref: np.ndarray) -> tuple[int, int]:
    """(rigid, other): how many of the six rigid motions of the whole arm, and how many
    further independent motions of the workspace tips, the parameter directions
    ``null_params`` (P, k) [SI per column-scaled unit] the data do not determine produce
    over the reference joints ``ref``. ``other`` > 0 means the data leave the arm's shape
    over the workspace partly undetermined (the point uncertainty does not include it)."""
    if null_params.shape[1] == 0:
        return 0, 0
    tips, J = _jacobian(model, params, ref)
    T = (J @ null_params).reshape(-1, null_params.shape[1])  # (3R, k)
    U, S, _ = np.linalg.svd(T, full_matrices=False)
    U = U[:, S > MOTION_TOL * np.sqrt(len(ref))]  # the span of the tip motions
    if U.shape[1] == 0:
        return 0, 0
    cosines = np.linalg.svd(U.T @ rigid_motion_basis(tips), compute_uv=False)
    rigid = int(np.sum(cosines > 1.0 - 1e-6))  # principal angles ~0: a shared direction
    return rigid, U.shape[1] - rigid
