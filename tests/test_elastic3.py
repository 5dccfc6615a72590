"""The elastic3 term (three-axis joint compliance under gravity) and per-artifact variance
components: Jacobians against finite differences, one term on every base model, refusals,
recovery of known gains and of known noise levels on a synthetic Panda."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.errors import ArmcalError
from armcal.calib.io.data import ProbeData
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.calib.solvers.variance import calibrate_per_artifact
from armcal.calib.terms.elastic import elastic_basis
from armcal.models.arms import load_arm
from armcal.sim.synthetic import perturb_model, point_touches

SOCKETS = np.array([[0.5, 0.0, 0.2], [0.5, 0.05, 0.2], [0.4, -0.3, 0.1], [0.45, -0.3, 0.1],
                    [0.3, 0.4, 0.3], [0.3, 0.45, 0.3], [0.6, 0.2, 0.05], [0.6, 0.25, 0.05]])


@pytest.fixture(scope="module")
def panda():
    return load_arm("panda")  # the MUKCa geometry with Gaz et al.'s masses


@pytest.mark.parametrize("base", ["rpy", "dh", "mdh", "poe"])
def test_elastic3_jacobians_match_finite_differences(panda, base):
    m = get_model(f"{base}:elastic3", panda)
    assert m.n_params - m.n_base == 21
    rng = np.random.default_rng(3)
    x = m.nominal(m.base.nominal_params)
    x[m.n_base:] = 1e-4 * rng.normal(size=21)
    q = rng.uniform(-1, 1, (6, 7))
    _, Jp = m.jacobian_params(x, q)
    h = 1e-6
    for k in range(m.n_params):
        e = np.zeros(m.n_params)
        e[k] = h
        fd = (m.tips(x + e, q) - m.tips(x - e, q)) / (2 * h)
        scale = max(1.0, np.abs(fd).max())
        assert np.abs(fd - Jp[..., k]).max() < 1e-8 * scale, m.parameters[k].name
    _, Jq = m.jacobian_joints(x, q)
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        fd = (m.tips(x, q + e) - m.tips(x, q - e)) / (2 * h)
        assert np.abs(fd - Jq[..., j]).max() < 1e-8


def test_elastic3_basis_derivative_matches_finite_differences(panda):
    q = np.random.default_rng(1).uniform(-1, 1, (5, 7))
    B, dB = elastic_basis(panda, q, derivative=True, three_axis=True)
    assert B.shape == (5, 21)
    h = 1e-6
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        fd = (elastic_basis(panda, q + e, three_axis=True)[0]
              - elastic_basis(panda, q - e, three_axis=True)[0]) / (2 * h)
        assert np.abs(fd - dB[:, :, j]).max() < 1e-7


def test_elastic3_is_one_physical_term_on_every_base(panda):
    """At the nominal geometry, the same gains move the tips identically whatever the
    base model's frames (the bending is about the arm's joint frame, through its origin);
    the torsion gains act exactly as elastic's."""
    q = np.random.default_rng(2).uniform(-1, 1, (8, 7))
    gains = 1e-4 * np.linspace(0.1, 1.0, 21)
    tips = []
    for base in ("rpy", "dh", "mdh", "poe"):
        m = get_model(f"{base}:elastic3", panda)
        x = m.nominal(m.base.nominal_params)
        x[m.n_base:] = gains
        tips.append(m.tips(x, q))
    for t in tips[1:]:
        assert np.abs(t - tips[0]).max() < 1e-12
    m3, m1 = get_model("rpy:elastic3", panda), get_model("rpy:elastic", panda)
    x3, x1 = m3.nominal(m3.base.nominal_params), m1.nominal(m1.base.nominal_params)
    x3[m3.index("elastic.panda_joint4.gain")] = x1[m1.index("elastic.panda_joint4.gain")] = 5e-5
    assert np.abs(m3.tips(x3, q) - m1.tips(x1, q)).max() < 1e-15
    x3[m3.index("elastic.panda_joint4.bend_a")] = 5e-5  # a bend moves the tips
    assert np.abs(m3.tips(x3, q) - m1.tips(x1, q)).max() > 1e-5


def test_elastic3_is_refused_without_masses_or_beside_elastic(panda):
    from pathlib import Path

    urdf = Path(__file__).resolve().parents[1] / "scenarios/data/mukca/urdf/panda.urdf"
    with pytest.raises(ArmcalError, match="needs every link's mass"):
        get_model("rpy:elastic3", load_arm(str(urdf), "ball_link"))
    with pytest.raises(ArmcalError, match="not both"):
        get_model("rpy:elastic,elastic3", panda)


def _sockets(m, x, rng, per, noise, labels=None):
    s = point_touches(m, x, SOCKETS, per, rng, m.arm.ranges, angle_noise=noise,
                      labels=labels)
    labs = s.labels
    arts = ArtifactSet({}, tuple((labs[2 * i], labs[2 * i + 1], 0.05) for i in range(4)),
                       labs)
    return s, arts


@pytest.mark.slow
def test_elastic3_gains_are_recovered_on_a_synthetic_panda(panda):
    """Noise-free ball-in-socket data of a Panda with geometric errors and three-axis
    compliances of 20-60 urad/(N m) (their effect: ~0.1 mm): rpy:elastic3 predicts the
    workspace to < 2 um, plain rpy does not (> 20 um). (Single gains need not come back: a
    torsion gain trades against geometric combinations the sockets see alike.)"""
    m = get_model("rpy:elastic3", panda)
    rng = np.random.default_rng(7)
    x = m.nominal(perturb_model(m.base, m.base.nominal_params, rng))
    x[m.n_base:] = rng.uniform(20, 60, 21) * 1e-6
    s, arts = _sockets(m, x, rng, 20, 0.0)
    res = calibrate(Problem(m, s.data, arts, m.nominal(m.base.nominal_params)), "lm",
                    term_priors="none", max_iterations=400)
    plain = get_model("rpy", panda)
    res0 = calibrate(Problem(plain, s.data, arts, plain.nominal_params), "lm")
    q = np.random.default_rng(8).uniform(0.7 * panda.ranges[:, 0], 0.7 * panda.ranges[:, 1],
                                         (200, 7))
    # the sockets' frame is free (six null directions): compare the tips' spread in the
    # frame the fit chose, i.e. after removing the best rigid motion
    from armcal.calib.problem.geometry import aligned_errors

    err = aligned_errors(m.tips(res.params, q), m.tips(x, q))
    err0 = aligned_errors(plain.tips(res0.params, q), m.tips(x, q))
    assert np.sqrt(np.mean(err**2)) < 2e-6 < 20e-6 < np.sqrt(np.mean(err0**2))


def test_per_artifact_variance_components_recover_known_noise_levels(panda):
    """Two sockets pairs read with 3 urad noise, two with 12 urad: the estimated sigma of
    each socket's residuals follows its readings' noise (the ratio ~4 recovered within
    20 %), and the lengths are held as near-constraints."""
    m = get_model("rpy", panda)
    rng = np.random.default_rng(5)
    x = perturb_model(m, m.nominal_params, rng)
    parts = []
    for k, noise in enumerate((3e-6, 3e-6, 12e-6, 12e-6)):
        s = point_touches(m, x, SOCKETS[2 * k:2 * k + 2], 40, rng, panda.ranges,
                          angle_noise=noise, labels=[f"p{k}/a", f"p{k}/b"])
        parts.append(s.data)
    data = ProbeData(np.concatenate([p.labels for p in parts]),
                     np.vstack([p.joints for p in parts]), "<two noise levels>")
    labels = tuple(f"p{k}/{s}" for k in range(4) for s in "ab")
    arts = ArtifactSet({}, tuple((f"p{k}/a", f"p{k}/b", 0.05) for k in range(4)), labels)
    res, sigmas, outer = calibrate_per_artifact(Problem(m, data, arts, m.nominal_params))
    low = np.mean([sigmas[f"p{k}/{s}"] for k in (0, 1) for s in "ab"])
    high = np.mean([sigmas[f"p{k}/{s}"] for k in (2, 3) for s in "ab"])
    assert 1 <= outer < 50 and res.status == "converged"
    assert high / low == pytest.approx(4.0, rel=0.2)
    centres = res.points
    for k in range(4):
        d = np.linalg.norm(centres[f"p{k}/a"] - centres[f"p{k}/b"])
        assert abs(d - 0.05) < 0.01 * low
    with pytest.raises(ArmcalError, match="no touch sigma_um"):
        calibrate_per_artifact(Problem(m, ProbeData(data.labels, data.joints, "x",
                                                    np.full(len(data), 1e-5)), arts,
                                       m.nominal_params))
