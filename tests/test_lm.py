"""Levenberg-Marquardt: recovery of known errors, rank handling, masks, losses, lengths."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.analysis.identify import analyse
from armcal.calib.io.data import ProbeData
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.geometry import aligned_errors
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.models import joint_ranges, nominal_parameters
from armcal.sim.synthetic import DEFAULT_CENTRES, sphere_touches


def _problem(s, model="rpy", **kw):
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), s.radius * 1e3,
                                       kw.pop("fit_radius", False))
    return Problem(get_model(model), s.data, arts, nominal_parameters(model), **kw)


def _heldout_rms(model, params, truth, q):
    pred = get_model(model).tips(params, q)
    true = get_model("rpy").tips(truth, q)
    return float(np.sqrt(np.mean(aligned_errors(pred, true) ** 2)))


def test_exact_data_recovers_truth_to_numerical_precision(exact_set, heldout_joints):
    res = calibrate(_problem(exact_set), "lm")
    assert res.status == "converged"
    assert res.rms < 1e-10
    assert _heldout_rms("rpy", res.params, exact_set.true_params, heldout_joints) < 1e-9
    nominal = _heldout_rms("rpy", nominal_parameters("rpy"), exact_set.true_params,
                           heldout_joints)
    assert nominal > 100e-6  # the errors were worth calibrating


def test_noisy_data_reaches_the_noise_floor(noisy_set, heldout_joints):
    p = _problem(noisy_set)
    res = calibrate(p, "lm")
    held = _heldout_rms("rpy", res.params, noisy_set.true_params, heldout_joints)
    floor = analyse(p, touch_sigma=res.rms, eval_joints=heldout_joints).floor_um * 1e-6
    assert res.rms < 3e-6
    assert held < 3 * floor  # within a small factor of the Cramer-Rao prediction
    assert held < 5e-6


def test_history_is_monotone_and_starts_at_nominal(noisy_set):
    p = _problem(noisy_set)
    res = calibrate(p, "lm")
    f = [h["rms_um"] for h in res.history]
    assert f[0] == pytest.approx(p.sphere_rms(p.initial()) * 1e6)
    assert f[-1] == pytest.approx(res.rms_um)
    assert res.iterations == len(f) - 1
    assert f[0] > 50 and f[-1] < 3


def test_rank_deficiency_is_detected_and_null_directions_do_not_move(exact_set):
    p = _problem(exact_set)
    res = calibrate(p, "lm")
    assert (res.rank, res.n_unknowns) == (21, 36)
    # beta_3 has a structurally zero column at nominal: minimum-norm steps barely move it
    i = get_model("rpy").index("beta_3")
    assert abs(res.params[i] - nominal_parameters("rpy")[i]) < 1e-9
    assert np.all(np.isfinite(res.covariance))


def test_mask_holds_fixed_parameters(noisy_set):
    m = get_model("rpy")
    free = np.zeros(m.n_params, bool)
    free[[m.index(n) for n in ("dx_1", "dz_3", "gamma_1", "gamma_2")]] = True
    res = calibrate(_problem(noisy_set, free=free), "lm")
    x0 = nominal_parameters("rpy")
    np.testing.assert_array_equal(res.params[~free], x0[~free])
    assert np.any(res.params[free] != x0[free])
    assert np.all(res.covariance[~free] == 0)


def test_robust_loss_resists_an_outlier(exact_set, heldout_joints):
    q = exact_set.data.joints.copy()
    q[5, 2] += np.radians(0.5)  # one grossly wrong reading
    bad = ProbeData(exact_set.data.labels, q)
    p = Problem(get_model("rpy"), bad, ArtifactSet.uniform_spheres(bad.label_names(), 12.5),
                nominal_parameters("rpy"))
    lin = calibrate(p, "lm")
    rob = calibrate(p, "lm", loss="soft_l1", f_scale=2e-6, max_iterations=200)
    t = exact_set.true_params
    assert _heldout_rms("rpy", rob.params, t, heldout_joints) < 0.2 * _heldout_rms(
        "rpy", lin.params, t, heldout_joints)


def test_fit_radius_recovers_the_radius(noisy_set):
    arts = ArtifactSet.uniform_spheres(noisy_set.data.label_names(), 13.0, fit_radius=True)
    p = Problem(get_model("rpy"), noisy_set.data, arts, nominal_parameters("rpy"))
    res = calibrate(p, "lm")
    assert all(abs(r - 0.0125) < 2e-6 for r in res.radii.values())


def test_ball_bar_length_pins_column_scale(heldout_joints):
    """rpy+ on spheres + vertical ball bars recovers a column scale error; RPY cannot."""
    plus = get_model("rpy+")
    rng = np.random.default_rng(11)
    truth = nominal_parameters("rpy+").copy()
    truth[plus.index("tilt_x_0")] = np.radians(0.02)
    truth[plus.index("scale_0")] = 2e-4
    jr = joint_ranges()
    centres = np.vstack([DEFAULT_CENTRES[:3], [[0.25, -0.25, 0.05], [0.25, -0.25, 0.35],
                                               [-0.2, 0.3, 0.0], [-0.2, 0.3, 0.3]]])
    s = sphere_touches("rpy+", truth, centres, 0.0125, 30, rng, jr, angle_noise=0.0,
                       d0_noise=0.0)
    labels = s.data.label_names()
    L1 = np.linalg.norm(centres[4] - centres[3])
    L2 = np.linalg.norm(centres[6] - centres[5])
    arts = ArtifactSet({lab: 0.0125 for lab in labels},
                       ((labels[3], labels[4], L1), (labels[5], labels[6], L2)))
    res = calibrate(Problem(plus, s.data, arts, nominal_parameters("rpy+")), "lm")
    assert abs(res.params[plus.index("scale_0")] - 2e-4) < 1e-6
    pred = plus.tips(res.params, heldout_joints)
    err = aligned_errors(pred, plus.tips(truth, heldout_joints))
    assert np.sqrt(np.mean(err**2)) < 1e-8
    # without the lengths the scale is only weakly determined by spheres
    arts0 = ArtifactSet({lab: 0.0125 for lab in labels})
    res_rpy = calibrate(Problem(get_model("rpy"), s.data, arts0, nominal_parameters("rpy")),
                        "lm")
    pred = get_model("rpy").tips(res_rpy.params, heldout_joints)
    err = aligned_errors(pred, plus.tips(truth, heldout_joints))
    assert np.sqrt(np.mean(err**2)) > 5e-6


def test_fixed_point_residual_recovers_truth(truth_rpy, heldout_joints):
    """Single-point articulation (cone seat): many poses, one point; plus spheres."""
    from armcal.sim.synthetic import solve_ik

    rng = np.random.default_rng(5)
    jr = joint_ranges()
    s = sphere_touches("rpy", truth_rpy, DEFAULT_CENTRES[:3], 0.0125, 30, rng, jr,
                       angle_noise=0.0, d0_noise=0.0)
    X = np.array([0.2, 0.15, 0.05])
    q0 = rng.uniform(jr[:, 0], jr[:, 1], size=(200, 4))
    q, ok = solve_ik("rpy", truth_rpy, np.tile(X, (200, 1)), q0, jr)
    q = q[ok][:20]
    data = ProbeData(np.concatenate([s.data.labels, ["cone"] * len(q)]),
                     np.vstack([s.data.joints, q]))
    arts = ArtifactSet({lab: 0.0125 for lab in s.data.label_names()}, (), ("cone",))
    res = calibrate(Problem(get_model("rpy"), data, arts, nominal_parameters("rpy")), "lm")
    assert np.linalg.norm(get_model("rpy").tips(res.params, q) - res.points["cone"],
                          axis=1).max() < 1e-9
    assert _heldout_rms("rpy", res.params, truth_rpy, heldout_joints) < 1e-8


@pytest.mark.parametrize("model", ["dh", "mdh", "poe", "rpy+"])
def test_other_models_calibrate_rpy_truth(model, exact_set, heldout_joints):
    res = calibrate(_problem(exact_set, model), "lm", max_iterations=200)
    held = _heldout_rms(model, res.params, exact_set.true_params, heldout_joints)
    if model == "dh":  # DH cannot represent rotations about y: a residual stays
        assert held > 1e-6
    else:
        assert held < 1e-8


def test_data_that_determine_no_parameter_are_refused(exact_set):
    """Only beta_3 free: its column is zero (the stylus lies on its axis) -> exit 2 path."""
    from armcal.calib.errors import RankDeficientError

    m = get_model("rpy")
    free = np.zeros(m.n_params, bool)
    free[m.index("beta_3")] = True
    with pytest.raises(RankDeficientError, match="determine no kinematic parameter"):
        calibrate(_problem(exact_set, free=free), "lm")


def test_noise_model_weights_follow_the_joint_jacobian(noisy_set, heldout_joints):
    """Weights 1/sigma_i from encoder noise through dP/dq: vary per touch, still recover."""
    from armcal.sim.synthetic import ARCSEC

    js = np.array([1e-6, ARCSEC, ARCSEC, ARCSEC])
    p = _problem(noisy_set, joint_sigma=js)
    sigma = 1.0 / p.weights[: len(p.sphere_rows)]
    assert 0.2e-6 < sigma.min() < sigma.max() < 5e-6 and sigma.max() > 1.3 * sigma.min()
    res = calibrate(p, "lm")
    # whitened residuals: their RMS is about one when the noise model is right
    r = res.residuals[: len(p.sphere_rows)] * p.weights[: len(p.sphere_rows)]
    assert 0.5 < np.sqrt(np.mean(r**2)) < 2.0
    assert _heldout_rms("rpy", res.params, noisy_set.true_params, heldout_joints) < 5e-6


@pytest.mark.parametrize("model", ["rpy", "dh", "poe"])
def test_every_accepted_step_lowers_the_cost(noisy_set, model):
    """LM takes a step only when it does not raise the cost: with the plain loss on sphere
    touches the cost is the RMS of the history, which therefore never rises (DH, whose
    parallel axes make its steps overshoot, would otherwise go up by 2 %)."""
    p = _problem(noisy_set, model)
    f = np.array([h["rms_um"] for h in calibrate(p, "lm", max_iterations=30).history])
    assert np.all(f[1:] <= f[:-1] * (1 + 1e-9)), np.diff(f) / f[:-1]


def test_a_step_never_moves_along_a_direction_the_rank_rule_cuts(exact_set):
    """One LM iteration with a raised cut (rcond 0.2, which cuts directions the data do
    determine): the change of the unknowns, in column units, lies in the span of the
    retained right singular vectors at the start -- the minimum-norm step. Without the rank
    limit it would move along the cut ones too."""
    from armcal.calib.linalg.subspace import scaled_svd

    p = _problem(exact_set)
    u0 = p.initial()
    _, J = p.jacobian(u0)
    _, S, Vt, keep = scaled_svd(p, J, 0.2)
    assert 0 < keep.sum() < np.count_nonzero(S > 1e-7 * S[0])  # the cut removes real ones
    res = calibrate(p, "lm", max_iterations=1, rcond=0.2)
    dz = (res.u - u0) / p.column_scales
    cut = Vt[~keep] @ dz
    assert np.linalg.norm(dz) > 0.01  # it moved (column units: mrad, mm)
    assert np.linalg.norm(cut) < 1e-9 * np.linalg.norm(dz), np.linalg.norm(cut)
