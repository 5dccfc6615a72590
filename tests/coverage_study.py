"""Simulated arms for the certificate's coverage: a kinematic truth (Table 3-sized errors),
four spheres, readings with encoder noise, RPY calibrated by LM; the calibration file's
predicted point uncertainty against the true error of fresh measurements over the
workspace (after the best rigid alignment: the calibration frame is defined up to one)."""

from __future__ import annotations

import numpy as np

from armcal.calib import calibrate, get_model
from armcal.calib.analysis.floor import workspace_joints
from armcal.calib.analysis.summary import describe_calibration
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.geometry import aligned_errors
from armcal.calib.problem.residuals import Problem
from armcal.models import joint_ranges, nominal_parameters
from armcal.sim.synthetic import ARCSEC, DEFAULT_CENTRES, perturb, sphere_touches

#: per arm: touches per sphere, held-out measurements, the range of the readings' noise
#: (arcsec per revolute joint; the column the same number of um)
TOUCHES, HELDOUT, NOISE_ARCSEC = 40, 100, (0.5, 2.0)


def simulated_arm(seed: int, truth=None, noise_arcsec: float | None = None):
    """One arm: (its calibration's describe_calibration record, the true errors [um] of
    HELDOUT fresh measurements after the best rigid alignment, the fitted problem and
    result). ``truth``/``noise_arcsec`` fix the arm/the noise (else drawn from ``seed``)."""
    rng = np.random.default_rng(seed)
    rpy, nominal, jr = get_model("rpy"), nominal_parameters("rpy"), joint_ranges()
    truth = perturb("rpy", nominal, rng) if truth is None else truth
    a = rng.uniform(*NOISE_ARCSEC) if noise_arcsec is None else noise_arcsec
    s = sphere_touches("rpy", truth, DEFAULT_CENTRES[:4], 0.0125, TOUCHES, rng, jr,
                       angle_noise=a * ARCSEC, d0_noise=a * 1e-6)
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), 12.5)
    res = calibrate(Problem(rpy, s.data, arts, nominal), "lm")
    rec = describe_calibration(res.problem, res.u, res.covariance, jr)
    q = workspace_joints(jr, HELDOUT, rng)
    sigma = np.array([a * 1e-6, a * ARCSEC, a * ARCSEC, a * ARCSEC])
    measured = rpy.tips(res.params, q + sigma * rng.standard_normal(q.shape))
    err = aligned_errors(measured, rpy.tips(truth, q)) * 1e6
    return rec, err, res


def coverage(seeds) -> tuple[float, list[float]]:
    """(pooled share of held-out errors within the predicted p95, per-arm shares)."""
    shares = []
    for seed in seeds:
        rec, err, _ = simulated_arm(seed)
        shares.append(float(np.mean(err <= rec["point_uncertainty_um"]["p95"])))
    return float(np.mean(shares)), shares
