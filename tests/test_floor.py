"""The floor (calib/analysis/floor.py) against Monte Carlo: each term, and the whole on the
simulator.

A floor wrong by 20 % fails these: the Monte Carlo estimates are within a few per cent.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.analysis.floor import (
    floor,
    floor_shares,
    param_covariance,
    reading_sigma,
    reading_term,
    workspace_joints,
)
from armcal.calib.io.data import ProbeData
from armcal.calib.kinematics.parameters import from_file
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.geometry import aligned_errors
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.calib.units import ARCSEC
from armcal.models import joint_ranges, nominal_parameters
from armcal.scenarios.schema import SCENARIO_DIR, scenario_from_dict
from armcal.sim.synthetic import DEFAULT_CENTRES, perturb, sphere_touches

#: very unequal reading noise (column 8 um, angles 0.2 arcsec): residual sigmas span 30x,
#: so the uniform-sigma formula is wrong by about 20 % and only the sandwich form holds
JS = np.array([8e-6, 0.2 * ARCSEC, 0.2 * ARCSEC, 0.2 * ARCSEC])


@pytest.fixture(scope="module")
def sandwich_case():
    model, x0 = get_model("rpy"), nominal_parameters("rpy")
    rng = np.random.default_rng(0)
    truth = perturb("rpy", x0, rng)
    s = sphere_touches("rpy", truth, DEFAULT_CENTRES, 0.0145, 40, rng, joint_ranges(),
                       angle_noise=0.0, d0_noise=0.0)
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), 14.5)
    q_h = workspace_joints(joint_ranges(), 200, np.random.default_rng(1))
    return model, x0, truth, s, arts, q_h


def test_parameter_term_is_the_unweighted_fits_scatter(sandwich_case):
    """LM without weights on non-uniform noise: RMS over 150 noise draws of the aligned
    held-out error (exact held-out readings) equals the sandwich parameter term."""
    model, x0, truth, s, arts, q_h = sandwich_case
    true_tips = model.tips(truth, q_h)
    held, predicted, uniform = [], [], []
    for k in range(150):
        r = np.random.default_rng(100 + k)
        q = s.true_joints + JS * r.normal(size=s.true_joints.shape)
        p = Problem(model, ProbeData(s.data.labels, q, "mc"), arts, x0)
        res = calibrate(p, "lm", max_iterations=100)
        held.append(np.sqrt(np.mean(aligned_errors(model.tips(res.params, q_h),
                                                   true_tips) ** 2)))
        if k < 3:
            fl = floor(p, res.u, q_h, "heldout", joint_sigma=JS, reading=np.zeros(4))
            assert fl.reading_um == 0.0 and fl.total_um == fl.param_um
            predicted.append(fl.param_um)
            sig = p.residual_sigma(JS, 1e-6)
            uniform.append(floor(p, res.u, q_h, "heldout", touch_sigma=float(
                np.sqrt(np.mean(sig**2)))).param_um)
    mc = np.sqrt(np.mean(np.square(held))) * 1e6
    assert mc / np.mean(predicted) == pytest.approx(1.0, abs=0.08)
    assert abs(mc / np.mean(uniform) - 1) > 0.15  # the naive formula is caught
    # the predicted distribution of one calibration's held-out RMS: 5 % and 95 % points
    above = np.mean(np.array(held) * 1e6 > fl.p95_um)
    below = np.mean(np.array(held) * 1e6 < fl.p05_um)
    assert 0.01 <= above <= 0.11 and 0.01 <= below <= 0.11, (above, below)


def test_weighted_fit_reduces_to_the_inverse(sandwich_case):
    """With weights that whiten the noise, the sandwich equals (J'WJ)^+ and is smaller."""
    model, x0, _, s, arts, _ = sandwich_case
    pw = Problem(model, s.data, arts, x0, joint_sigma=JS)
    pu = Problem(model, s.data, arts, x0)
    u = pw.initial()
    sandwich = param_covariance(pw, u, JS)
    inverse = param_covariance(pw, u)  # unit variance of the weighted residuals
    assert np.allclose(sandwich, inverse, rtol=1e-6, atol=1e-6 * np.abs(inverse).max())
    assert np.trace(param_covariance(pu, u, JS)) > np.trace(sandwich)


def test_reading_term_matches_monte_carlo():
    """Reading term: random reading errors propagated to aligned tips."""
    model, x = get_model("rpy"), nominal_parameters("rpy")
    q = workspace_joints(joint_ranges(), 100, np.random.default_rng(3))
    js = np.array([0.5e-6, 0.4 * ARCSEC, 0.4 * ARCSEC, 0.4 * ARCSEC])
    tips = model.tips(x, q)
    rng = np.random.default_rng(4)
    e = [aligned_errors(model.tips(x, q + js * rng.normal(size=q.shape)), tips)
         for _ in range(300)]
    mc = np.sqrt(np.mean(np.square(e)))
    assert mc / reading_term(model, x, q, js) == pytest.approx(1.0, abs=0.03)
    assert reading_term(model, x, q, js, aligned=False) > reading_term(model, x, q, js)


def _dataset(seed: int):
    from armcal.sim import simulate_scenario

    with open(SCENARIO_DIR / "multi-sphere.toml", "rb") as f:
        sc = scenario_from_dict(tomllib.load(f), "multi-sphere")
    return simulate_scenario(sc, seed, workers=1)


def test_at_the_true_parameters_held_out_error_is_the_reading_term():
    """Simulator (rigid, RPY-exact): the true parameters leave only the held-out readings'
    own noise, which the reading term predicts (within 10 %)."""
    from armcal.evaluation.scoring.heldout import heldout_set, reading_sigma_of

    res = _dataset(5)
    q_h, true_h, forces = heldout_set(res.world, 300)
    truth = from_file(get_model("rpy").parameters, res.truth()["parameters"], "truth")
    err = aligned_errors(get_model("rpy").tips(truth, q_h), true_h)
    js = reading_sigma_of(res.world.scenario)
    reading = reading_term(get_model("rpy"), truth, q_h, js)
    assert np.sqrt(np.mean(err**2)) / reading == pytest.approx(1.0, abs=0.1)
    assert forces.shape == (300, 3) and not np.any(forces)  # multi-sphere: force_n = 0


def test_sampler_is_the_true_arms():
    from armcal.sim import TrueArm

    arm = TrueArm(_dataset(1).world)
    a = arm.random_joints(50, np.random.default_rng(9))
    b = workspace_joints(arm.world.arm.joint_ranges, 50, np.random.default_rng(9))
    assert np.array_equal(a, b)


def test_scale_share_flags_a_model_without_a_length_standard(sandwich_case):
    """rpy+ on spheres alone: the column scale carries most of the parameter floor; a
    calibrated length shrinks its share."""
    _, _, _, s, _, q_h = sandwich_case
    model = get_model("rpy+")
    x0 = nominal_parameters("rpy+")
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), 14.5)
    p = Problem(model, s.data, arts, x0)
    u = p.initial()
    share = floor_shares(p, u, q_h, param_covariance(p, u, JS))
    assert share["scale"] > 0.5
    c = [lab for lab in s.data.label_names()]
    centres = {lab: np.mean(model.tips(x0, s.data.joints[s.data.labels == lab]), 0)
               for lab in c}
    length = float(np.linalg.norm(centres[c[0]] - centres[c[2]]))
    bar = ArtifactSet(arts.spheres, ((c[0], c[2], length),), (), False, "bar")
    pb = Problem(model, s.data, bar, x0)
    ub = pb.initial()
    assert floor_shares(pb, ub, q_h, param_covariance(pb, ub, JS))["scale"] < share["scale"]


def test_residual_noise_of_spheres_lengths_and_points():
    """Reading noise through the residuals of sphere, length and fixed-point touches:
    predicted variances and point blocks against 3000 perturbed evaluations."""
    from armcal.calib.analysis.floor import residual_noise
    from armcal.sim.synthetic import solve_ik

    model, x0 = get_model("rpy"), nominal_parameters("rpy")
    rng = np.random.default_rng(11)
    s = sphere_touches("rpy", x0, DEFAULT_CENTRES[:2], 0.0145, 20, rng, joint_ranges(),
                       angle_noise=0.0, d0_noise=0.0)
    point = np.array([0.35, -0.1, 0.1])
    starts = workspace_joints(joint_ranges(), 200, rng)
    q_pt, ok = solve_ik("rpy", x0, np.tile(point, (200, 1)), starts, joint_ranges())
    q = np.vstack([s.true_joints, q_pt[ok][:6]])
    labels = np.array(list(s.data.labels) + ["P"] * 6, dtype=object)
    c = DEFAULT_CENTRES[:2]
    arts = ArtifactSet({"S0": 0.0145, "S1": 0.0145},
                       (("S0", "S1", float(np.linalg.norm(c[0] - c[1]))),), ("P",))
    p = Problem(model, ProbeData(labels, q, "mixed"), arts, x0)
    u = p.initial()
    js = np.array([2e-6, 1.0 * ARCSEC, 0.5 * ARCSEC, 2.0 * ARCSEC])
    var, blocks = residual_noise(p, u, js, length_sigma=1e-6)
    r0 = p.raw_residuals(u)
    draws = []
    for _ in range(3000):
        pq = Problem(model, ProbeData(labels, q + js * rng.normal(size=q.shape), "mc"), arts,
                     x0)
        draws.append(pq.raw_residuals(u) - r0)
    d = np.array(draws)
    k = len(p.sphere_rows)
    assert np.allclose(d[:, :k].var(0), var[:k], rtol=0.15)
    assert var[k] == 1e-12 and np.all(d[:, k] == 0)  # lengths: the artifact's, not the arm's
    pts = d[:, k + 1:].reshape(len(d), 6, 3)
    emp = np.einsum("dpi,dpj->pij", pts, pts) / len(d)
    assert np.allclose(emp, blocks, rtol=0.15, atol=0.05 * np.abs(blocks).max())


def test_weighted_chi_square_points():
    """The floor's distribution (calib/analysis/chisquare.py): exact chi-square and
    noncentral chi-square points, and sampled mixtures of unequal weights."""
    from scipy import stats

    from armcal.calib.analysis.chisquare import weighted_chi2_quantile, weighted_chi2_sf

    # the saddlepoint's upper tail is within 0.5 %; its lower tail within 20 % at one
    # degree of freedom (10 % in the RMS), 3 % at two, 1 % from three
    for k, low in ((1, 0.25), (2, 0.05), (3, 0.01), (10, 0.01)):
        for q, rel in ((0.05, low), (0.95, 0.01)):
            exact = stats.chi2.ppf(q, k)
            assert weighted_chi2_quantile([2.0] * k, q) == pytest.approx(2 * exact, rel=rel)
    assert weighted_chi2_quantile([1.5], 0.95, [2.0]) == pytest.approx(
        1.5 * stats.ncx2.ppf(0.95, 1, 2.0), rel=0.01)
    rng = np.random.default_rng(2)
    for w, b in ((np.array([5.0, 1.0, 0.3, 0.1]), np.zeros(4)),
                 (rng.exponential(size=40) ** 3, rng.normal(size=40)),
                 (np.concatenate([[3.0], np.full(300, 1e-3)]), np.zeros(301))):
        z = ((rng.standard_normal((100000, len(w))) + b) ** 2) @ w
        for q, rel in ((0.05, 0.1), (0.95, 0.02)):
            assert weighted_chi2_quantile(w, q, b**2) == pytest.approx(np.quantile(z, q),
                                                                       rel=rel)
        x = np.quantile(z, 0.9)
        assert weighted_chi2_sf(w, x, b**2) == pytest.approx(0.1, abs=0.01)


@pytest.mark.parametrize("name", ["rpy", "rpy+", "mdh", "dh", "poe"])
def test_truncated_directions_do_not_reach_the_aligned_workspace(name, sandwich_case):
    """Every estimator holds the directions below the rank rule (E = -I there): on sphere
    data they move the aligned workspace points by < 2e-4 um per mrad or mm, so the floor of
    a geometric model needs no bias term for them (docs/calibration.md, "The floor")."""
    from armcal.calib.analysis.floor import _rigid_basis
    from armcal.calib.linalg.subspace import scaled_svd

    _, _, _, s, arts, q_h = sandwich_case
    model = get_model(name)
    x0 = nominal_parameters(name)
    p = Problem(model, s.data, arts, x0)
    u = p.initial()
    _, J = p.jacobian(u)
    _, _, Vt, keep = scaled_svd(p, J)
    N = Vt[~keep].T[: p.n_free]  # held directions of the parameters, column units
    assert N.shape[1] > 0
    tips, Jp = model.jacobian_params(x0, q_h)
    A = Jp[..., p.free] * p.column_scales[: p.n_free]
    Q = _rigid_basis(tips)
    A = (A - np.einsum("nia,ak->nik", Q, np.einsum("nia,nik->ak", Q, A))).reshape(-1, p.n_free)
    per_unit = np.sqrt(np.sum((A @ N) ** 2, axis=0) / len(q_h)) * 1e6
    assert per_unit.max() < 2e-4, per_unit


def test_quantisation_is_a_uniform_error_over_one_count():
    """An encoder without noise rounds to its counts: over many angles the reading error is
    uniform over one count, standard deviation step / sqrt(12) -- the reading term's
    quantisation part (reading_sigma); the linear scale likewise."""
    from armcal.models.encoder import AngleEncoder, LinearScale

    rng = np.random.default_rng(4)
    enc = AngleEncoder(2**12, 0.0)
    theta = rng.uniform(-3.0, 3.0, 20000)
    err = enc.read(theta, None) - theta
    step = 2 * np.pi / 2**12
    assert np.max(np.abs(err)) <= step / 2 * (1 + 1e-9)
    assert np.std(err) == pytest.approx(reading_sigma(0.0, step)[1], rel=0.03)
    scale = LinearScale(5e-6, 0.0)
    d0 = rng.uniform(-0.3, 0.3, 20000)
    assert np.std(scale.read(d0, None) - d0) == pytest.approx(
        reading_sigma(0.0, 0.0, 0.0, 5e-6)[0], rel=0.03)


@pytest.mark.slow
def test_term_floor_against_monte_carlo_with_drawn_sizes():
    """The floor of a term model fitted with empirical-Bayes priors (docs/calibration.md,
    "The floor": every group at the largest size the data cannot exclude, capped at its
    prior range), against 40 calibrations of ``rpy:encoder2`` on 4 spheres x 30 touches
    (0.3 arcsec / 0.3 um reading noise) whose true group sizes are drawn uniformly inside
    the prior ranges (harmonic 1: 0-8 arcsec, harmonic 2: 0-1.5 arcsec, column scale:
    0-200 ppm; each coefficient normal of that size): pooled mean square of the held-out
    error / mean square of the floor within [0.75, 1.25] (0.99 measured; 120 such draws gave
    0.93, 95 % bootstrap interval [0.74, 1.14]) and at most 12.5 % of the calibrations above
    their own predicted 95th percentile (7.5 % measured). About half of the calibrations hold
    a group; the floor with the held groups at zero variance (the definition before issue
    19) fails both: 1.83 and 22.5 %."""
    model = get_model("rpy:encoder2")
    x0 = model.nominal(nominal_parameters("rpy"))
    js = np.array([0.3e-6, 0.3 * ARCSEC, 0.3 * ARCSEC, 0.3 * ARCSEC])
    cap = {"encoder.harmonic1": 8 * ARCSEC, "encoder.harmonic2": 1.5 * ARCSEC,
           "encoder.scale": 200e-6}
    q_h = workspace_joints(joint_ranges(), 200, np.random.default_rng(1))
    angle = np.array([p.kind == "angle" for p in model.parameters[:24]])
    held, h2, f2, above = 0, [], [], []
    for t in range(40):
        rng = np.random.default_rng(1000 + t)
        x = x0.copy()
        x[:24] += np.where(angle, 5e-4, 1e-4) * rng.standard_normal(24)
        tau1, tau2, tau_s = rng.uniform(0, 8.0), rng.uniform(0, 1.5), rng.uniform(0, 200e-6)
        x[model.index("encoder.d0.scale")] = tau_s * rng.standard_normal()
        for i in (1, 2, 3):
            for c in "ab":
                x[model.index(f"encoder.theta{i}.{c}1")] = tau1 * ARCSEC * rng.standard_normal()
                x[model.index(f"encoder.theta{i}.{c}2")] = tau2 * ARCSEC * rng.standard_normal()
        s = sphere_touches("rpy:encoder2", x, DEFAULT_CENTRES, 0.0125, 30, rng, joint_ranges(),
                           angle_noise=0.3 * ARCSEC, d0_noise=0.3e-6)
        arts = ArtifactSet.uniform_spheres(s.data.label_names(), 12.5)
        res = calibrate(Problem(model, s.data, arts, x0), "lm", max_iterations=200)
        err = aligned_errors(model.tips(res.params, q_h), model.tips(x, q_h))
        h = float(np.sqrt(np.mean(err**2))) * 1e6
        fl = floor(res.problem, res.u, q_h, "heldout", joint_sigma=js, reading=np.zeros(4),
                   term_cap=cap)
        held += any(v == 0 for v in res.problem.priors.tau.values())
        h2.append(h**2)
        f2.append(fl.total_um**2)
        above.append(h > fl.p95_um)
    assert 0.75 <= np.mean(h2) / np.mean(f2) <= 1.25, np.mean(h2) / np.mean(f2)
    assert np.mean(above) <= 0.125, np.mean(above)
    assert 10 <= held <= 30, held


def test_mixture_quantile_against_sampling():
    """mixture_chi2_quantile (the floor's 5 % point over the size draws) is the quantile of
    the equally weighted mixture: within 2 % of 6e5 samples at the 95 % point and 5 % at the
    5 % point (the saddlepoint's own accuracy in a lower tail of 2-4 terms), and between the
    components' own quantiles."""
    from armcal.calib.analysis.chisquare import mixture_chi2_quantile, weighted_chi2_quantile

    rng = np.random.default_rng(4)
    comps = [(np.array([1.0, 0.5, 0.2]), np.array([0.0, 1.0, 0.0])),
             (np.array([3.0, 0.1]), np.array([2.0, 0.0])),
             (np.array([0.4, 0.4, 0.4, 0.4]), None)]
    draws = []
    for w, d in comps:
        b = np.zeros_like(w) if d is None else np.sqrt(d)
        z = rng.standard_normal((200_000, len(w)))
        draws.append(((z + b) ** 2) @ w)
    pooled = np.concatenate(draws)
    for q, tol in ((0.05, 0.05), (0.95, 0.02)):
        got = mixture_chi2_quantile(comps, q)
        assert got == pytest.approx(np.quantile(pooled, q), rel=tol)
        own = [weighted_chi2_quantile(w, q, d) for w, d in comps]
        assert min(own) <= got <= max(own)


def test_size_distribution_is_a_cdf_on_the_allowed_sizes():
    """A group's size distribution (the profile likelihood times a uniform prior on [0, cap],
    cut where the deviance reaches 9) is a proper cdf from 0, and its draws stay inside."""
    from armcal.calib.analysis.estimator import DEVIANCE_SUPPORT, _inverse_cdf, size_distribution

    sizes = np.geomspace(1e-3, 10.0, 41)
    deviance = (np.log(sizes / 0.5)) ** 2  # minimum at 0.5, rising both ways
    t, cdf = size_distribution(sizes, deviance, cap=4.0)
    assert t[0] == 0.0 and t[-1] <= 4.0 and cdf[0] == 0.0 and cdf[-1] == pytest.approx(1.0)
    assert np.all(np.diff(cdf) >= 0) and np.all(np.diff(t) > 0)
    end = np.exp(np.sqrt(DEVIANCE_SUPPORT)) * 0.5  # where the deviance reaches the cut
    assert t[-1] == pytest.approx(min(end, 4.0), rel=1e-6)
    draws = _inverse_cdf(t, cdf, (np.arange(16) + 0.5) / 16)
    assert np.all(np.diff(draws) > 0) and 0 < draws[0] and draws[-1] <= t[-1]
