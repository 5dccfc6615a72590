"""Model-adequacy diagnostics: false-alarm rate on in-span data, power on unmodelled effects,
the linearised leave-one-artifact-out against exact refits (kinematic-only touches)."""

import functools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from armcal.calib import get_model
from armcal.calib.analysis.diagnostics import (
    FAMILIES,
    HypothesisTest,
    diagnose,
    f_test_projected,
    holm,
    visible_directions,
)
from armcal.calib.analysis.loao import exact_deleted
from armcal.calib.analysis.residual_space import ResidualSpace
from armcal.calib.io.data import ProbeData
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.lm import levenberg_marquardt
from armcal.calib.terms.compliance import joint_ops, stylus_directions
from armcal.calib.units import ARCSEC
from armcal.models import joint_ranges, nominal_parameters
from armcal.sim.synthetic import DEFAULT_CENTRES, perturb, sphere_touches

SIGMA = np.array([1e-6, ARCSEC, ARCSEC, ARCSEC])  # reading noise: d0 [m], angles [rad]


@functools.cache
def _arm(arm: int, per_sphere: int):
    """A rigid RPY arm (errors drawn from ``arm``) probed on the four default spheres."""
    rng = np.random.default_rng(arm)
    nominal = nominal_parameters("rpy")
    true = perturb("rpy", nominal, rng)
    s = sphere_touches("rpy", true, DEFAULT_CENTRES, 0.0155, per_sphere, rng, joint_ranges(),
                       angle_noise=0.0, d0_noise=0.0)
    return s, nominal


def _touches(seed: int, per_sphere: int = 24, arms: int = 5):
    """Touches of one of ``arms`` true arms, readings with fresh SIGMA noise from ``seed``."""
    s, nominal = _arm(seed % arms, per_sphere)
    q = s.true_joints + SIGMA * np.random.default_rng(10_000 + seed).standard_normal(
        s.true_joints.shape)
    return replace(s, data=ProbeData(s.data.labels, q, "<test>")), nominal


def _fit(s, nominal, measured=None, model: str = "rpy", **kw):
    data = s.data if measured is None else ProbeData(s.data.labels, measured, "<test>")
    arts = ArtifactSet.uniform_spheres(data.label_names(), 15.5)
    p = Problem(get_model(model), data, arts, nominal, **kw)
    return p, levenberg_marquardt(p).u


def test_holm_steps_down():
    ts = [HypothesisTest("x", str(i), 0.0, (1,), p) for i, p in enumerate([0.01, 0.04, 0.03, 0.5])]
    assert [t.significant for t in holm(ts, 0.05)] == [True, False, False, False]
    ts = [HypothesisTest("x", str(i), 0.0, (1,), p) for i, p in enumerate([0.001, 0.02, 0.016])]
    assert [t.significant for t in holm(ts, 0.05)] == [True, True, True]


def test_false_alarms_on_in_span_data_stay_at_the_level():
    """100 seeds of data the model spans: some warning (any family: the families share the
    level, Bonferroni) in <= 5 % of cases in expectation (Binomial(100, 0.05) exceeds 12 with
    probability 0.002), each family at level / 7, and the chi-square p-values uniform."""
    fired = dict.fromkeys(FAMILIES, 0)
    chi2_p = []
    warned = 0
    for seed in range(100):
        s, nominal = _touches(seed, per_sphere=16, arms=4)
        p, u = _fit(s, nominal)
        d = diagnose(p, u, SIGMA, harmonics=12)
        assert d.family_level == pytest.approx(0.05 / 7)
        for f in FAMILIES:
            fired[f] += d.fired(f)
        warned += bool(d.warnings)
        chi2_p.append(d.tests["chi2"][0].p)
        assert d.dof == 64 - 21  # 4 spheres x 16 touches, rank 21 (12 centres + 9 geometry)
    assert warned <= 12 and sum(fired.values()) <= 12, (warned, fired)
    assert stats.kstest(chi2_p, "uniform").pvalue > 0.001


def _with_harmonic(s, joint: int, k: int, amplitude: float, phase: float):
    q = s.data.joints.copy()
    q[:, joint] += amplitude * np.sin(k * s.true_joints[:, joint] + phase)
    return q


def test_an_unmodelled_harmonic_is_found_and_named():
    """A 4-arcsec harmonic 5 on theta2: the family fires on theta2 in >= 19 of 20 cases and
    names harmonic 5 first in most (nearby orders alias on 96 touches); its amplitude is
    estimated to 40 %, and its stated standard deviation is what the seeds show: the errors
    over it have an RMS within [0.6, 1.6] (0.55" stated, 0.56" over 39 seeds of 40)."""
    fired = named = 0
    z = []
    for seed in range(20):
        s, nominal = _touches(100 + seed)
        p, u = _fit(s, nominal, _with_harmonic(s, 2, 5, 4 * ARCSEC, seed))
        d = diagnose(p, u, SIGMA)
        sig = [t for t in d.tests["harmonics"] if t.significant]
        fired += bool(sig) and all(t.detail["joint"] == "theta2" for t in sig)
        best = min(d.tests["harmonics"], key=lambda t: t.p)
        if best.subject == "theta2 harmonic 5":
            named += 1
            assert best.detail["amplitude_arcsec"] == pytest.approx(4.0, rel=0.4)
            if best.significant:
                z.append((best.detail["amplitude_arcsec"] - 4.0)
                         / best.detail["amplitude_sd_arcsec"])
            warning = d.warnings
    assert fired >= 19 and named >= 14
    assert len(z) >= 14 and 0.6 < np.sqrt(np.mean(np.square(z))) < 1.6, z
    assert any("harmonic 5 of theta2" in w and "rpy:encoder5" in w for w in warning)


def test_the_encoder_term_removes_the_harmonic_it_models():
    s, nominal = _touches(7)
    q = _with_harmonic(s, 2, 2, 3 * ARCSEC, 0.3)
    model = "rpy:encoder2"
    m = get_model(model)
    p, u = _fit(s, m.nominal(nominal), q, model=model)
    d = diagnose(p, u, SIGMA, harmonics=8)
    assert {t.detail["harmonic"] for t in d.tests["harmonics"]} == set(range(3, 9))
    assert not d.fired("harmonics")


@pytest.mark.parametrize(("creep_arcsec", "interleaved"), [(10.0, False), (4.0, True)])
def test_a_drift_during_the_session_is_found(creep_arcsec, interleaved):
    """Joint 1's zero creeps linearly over the session. Probed sphere after sphere, each
    sphere's centre absorbs the creep between spheres and only the part within one sphere
    shows (10 arcsec over the session is found); with the spheres' touches interleaved
    4 arcsec is."""
    hits = 0
    for seed in range(20):
        s, nominal = _touches(200 + seed)
        if interleaved:
            o = np.random.default_rng(seed).permutation(len(s.data))
            s = replace(s, data=ProbeData(s.data.labels[o], s.data.joints[o], "<test>"),
                        true_joints=s.true_joints[o])
        q = s.data.joints.copy()
        q[:, 1] += creep_arcsec * ARCSEC * np.linspace(-1, 1, len(q))
        p, u = _fit(s, nominal, q)
        hits += diagnose(p, u, SIGMA, harmonics=4).fired("drift")
    assert hits >= 18


def test_a_column_error_is_found():
    hits = 0
    for seed in range(20):
        s, nominal = _touches(300 + seed)
        q = s.data.joints.copy()
        d0 = s.true_joints[:, 0]
        x = (d0 - 0.2) / 0.2
        q[:, 0] += 15e-6 * (1.5 * x**2 - 0.5)  # a scale error curved along the travel
        p, u = _fit(s, nominal, q)
        hits += diagnose(p, u, SIGMA, harmonics=4).fired("column")
    assert hits >= 18


def test_without_a_stated_noise_only_the_f_tests_run():
    s, nominal = _touches(11)
    p, u = _fit(s, nominal, _with_harmonic(s, 2, 5, 4 * ARCSEC, 1.0))
    d = diagnose(p, u, None)
    assert d.tests["chi2"] == [] and d.rms_ratio is None and d.fired("harmonics")
    assert d.to_json()["warnings"] == d.warnings


def test_linearised_leave_one_out_equals_exact_refits_to_first_order():
    """Exact refits (least squares in the same whitened metric) against the SMW formula."""
    s, nominal = _touches(3, per_sphere=20)
    p, u = _fit(s, nominal)
    p.weights = ResidualSpace(p, u, SIGMA).row_scale.copy()  # fit in the whitened metric
    u = levenberg_marquardt(p, u).u
    space = ResidualSpace(p, u, SIGMA)

    def refit(sub, u0):
        sub.weights = ResidualSpace(sub, u0, SIGMA).row_scale.copy()
        return levenberg_marquardt(sub, u0, ftol=1e-15, xtol=1e-15).u

    deleted = exact_deleted(space, refit)
    lin = diagnose(p, u, SIGMA).tests["artifacts"]
    assert len(deleted) == 4 == len(lin)
    for g, t in zip(space.groups, lin, strict=True):
        e, U = space.e[g.rows], space.U[g.rows]
        smw = e + U @ np.linalg.solve(np.eye(U.shape[1]) - U.T @ U, U.T @ e)
        assert np.linalg.norm(deleted[g.labels] - smw) < 1e-3 * np.linalg.norm(smw)
        assert t.detail["loo_rms_um"] > t.detail["fit_rms_um"]  # deleting costs the fit


def test_a_mount_tilting_under_the_arms_weight_is_found():
    """The arm tilts about its column's foot in proportion to its weight's moment (masses at
    the elbow, the wrist and the probe): readings of the arm that touched the spheres."""
    model = get_model("rpy")
    hits = 0
    for seed in range(20):
        s, nominal = _touches(400 + seed)
        q = s.true_joints
        _, origins, tips = model.chain.poses_after(s.true_params, q, joint_ops(model.chain)[2:])
        moment = sum(m * np.cross(x, [0.0, 0.0, -9.81]) for m, x in
                     zip((0.6, 0.45), origins, strict=True)) + 0.15 * np.cross(
                         tips, [0.0, 0.0, -9.81])
        tilt = moment / 5e4  # [rad]: a soft mount, 5e4 N m/rad (about 40 um at the probe)
        shift = np.cross(tilt, tips - [0.0, 0.0, -0.3])
        _, Jq = model.jacobian_joints(s.true_params, q)
        dq = np.linalg.solve(Jq[:, :, 1:], -shift[..., None])[..., 0]  # the arm that touched
        meas = s.data.joints.copy()
        meas[:, 1:] += dq
        p, u = _fit(s, nominal, meas)
        hits += diagnose(p, u, SIGMA, harmonics=4).fired("mount")
    assert hits >= 18


@functools.cache
def _panda_sockets():
    """A perturbed Panda (rpy of its URDF chain) holding its ball in 6 sockets (three pairs
    50 mm apart), 20 postures each, and 60 postures seen by a laser tracker."""
    from armcal.models.arms import load_arm
    from armcal.sim.synthetic import perturb_model, point_touches

    arm = load_arm(str(Path(__file__).resolve().parents[1]
                       / "scenarios/data/mukca/urdf/panda.urdf"), "ball_link")
    m = get_model("rpy", arm)
    rng = np.random.default_rng(5)
    truth = perturb_model(m, m.nominal_params, rng)
    sockets = np.array([[0.5, 0.0, 0.2], [0.5, 0.05, 0.2], [0.4, -0.3, 0.1],
                        [0.45, -0.3, 0.1], [0.3, 0.4, 0.3], [0.3, 0.45, 0.3]])
    s = point_touches(m, truth, sockets, 20, rng, arm.ranges)
    q_trk = rng.uniform(0.6 * arm.ranges[:, 0], 0.6 * arm.ranges[:, 1], (60, arm.n_joints))
    return m, truth, s, q_trk


def _panda_problem(seed: int, harmonic: float = 0.0):
    """The Panda's touches with fresh noise: 1 arcsec per joint, the tracker 5 um; an
    optional unmodelled harmonic 3 of joint 4 [rad]."""
    m, truth, s, q_trk = _panda_sockets()
    rng = np.random.default_rng(seed)
    q = np.concatenate([s.true_joints, q_trk])
    meas = np.full((len(q), 3), np.nan)
    meas[len(s.true_joints):] = m.tips(truth, q_trk) + 5e-6 * rng.normal(size=(len(q_trk), 3))
    sigma = np.full(len(q), 1e-9)
    sigma[len(s.true_joints):] = 5e-6
    readings = q + ARCSEC * rng.normal(size=q.shape)
    readings[:, 3] += harmonic * np.sin(3 * q[:, 3] + 0.7)
    labels = np.array(list(s.data.labels) + ["tracker"] * len(q_trk), dtype=object)
    labs = s.labels
    arts = ArtifactSet({}, tuple((labs[2 * i], labs[2 * i + 1], 0.05) for i in range(3)),
                       labs, externals=("tracker",))
    data = ProbeData(labels, readings, "<panda>", sigma, meas)
    p = Problem(m, data, arts, m.nominal_params)
    return p, levenberg_marquardt(p).u, np.full(m.n_joints, ARCSEC)


def test_diagnostics_on_a_general_arm_with_points_lengths_and_an_instrument():
    """A 7-joint chain, fixed points with lengths between them and tracker points with their
    registration: groups per socket pair and for the tracker, chi2 calibrated, false alarms
    rare; an unmodelled 20-arcsec harmonic 3 of panda_joint4 is named."""
    p, u, js = _panda_problem(0)
    d = diagnose(p, u, js, harmonics=8)
    names = {t.subject for t in d.tests["artifacts"]}
    assert "tracker" in names and len(names) == 4  # three socket pairs and the tracker
    rss = []
    fired = 0
    for seed in range(12):
        p, u, js = _panda_problem(seed)
        d = diagnose(p, u, js, harmonics=8)
        rss.append(d.tests["chi2"][0].statistic / d.dof)
        fired += bool(d.warnings)
    assert abs(np.mean(rss) - 1) < 0.05 and fired <= 4
    p, u, js = _panda_problem(99, harmonic=20 * ARCSEC)
    d = diagnose(p, u, js, harmonics=8)
    best = min(d.tests["harmonics"], key=lambda t: t.p)
    assert best.significant and best.subject == "panda_joint4 harmonic 3"


def test_artifact_groups_and_the_block_path(monkeypatch):
    """One group per artifact (a fixed point's three rows per touch together), and the same
    projected residuals whether the Jacobian is dense or in blocks."""
    import armcal.calib.analysis.residual_space as rs
    from armcal.sim.synthetic import point_touches

    s, nominal = _touches(5)
    model = get_model("rpy")
    pts = point_touches(model, s.true_params, np.array([[0.3, 0.1, 0.05]]), 12,
                        np.random.default_rng(1), joint_ranges(), labels=["cone"])
    q = np.concatenate([s.data.joints, pts.data.joints])
    labels = np.concatenate([s.data.labels, pts.data.labels])
    arts = ArtifactSet({lab: 0.0155 for lab in s.data.label_names()}, points=("cone",))
    p = Problem(model, ProbeData(labels, q, "<mixed>"), arts, nominal)
    u = levenberg_marquardt(p).u
    space = ResidualSpace(p, u, SIGMA)
    assert sorted(g.labels for g in space.groups) == [("S0",), ("S1",), ("S2",), ("S3",),
                                                      ("cone",)]
    cone = next(g for g in space.groups if g.labels == ("cone",))
    assert len(cone.rows) == 36 and cone.Q.shape[1] == 3
    s2, _ = _touches(6)
    p2, u2 = _fit(s2, nominal)
    dense = ResidualSpace(p2, u2, SIGMA)
    monkeypatch.setattr(rs, "use_blocks", lambda problem: True)
    blocks = ResidualSpace(p2, u2, SIGMA)
    assert blocks.dof == dense.dof
    assert np.allclose(blocks.e, dense.e, rtol=0, atol=1e-9 * np.abs(dense.e).max())


def _displaced(s, displacement):
    """Readings whose rigid-arm probe centre is the true one minus ``displacement(n, st)``
    (N, 3) [m] -- n the true outward normal of each touch, st the true stylus direction --
    what the encoders report when the probe's true centre is held off the rigid arm's (a
    bending stylus, an out-of-round ball); found by Gauss-Newton steps on the readings."""
    chain = get_model("rpy").base.chain
    centres = s.centres[[int(lab[1:]) for lab in s.data.labels]]
    tips = chain.tips(s.true_params, s.true_joints)
    n = (tips - centres) / np.linalg.norm(tips - centres, axis=1)[:, None]
    st = stylus_directions(get_model("rpy").base, s.true_params, s.true_joints)
    target = tips - displacement(n, st)
    q = s.true_joints.copy()
    for _ in range(3):
        _, J = chain.jacobian_joints(s.true_params, q)  # (N, 3, 4)
        r = target - chain.tips(s.true_params, q)
        q = q + np.einsum("nij,nj->ni", np.linalg.pinv(J), r)
    assert np.max(np.abs(chain.tips(s.true_params, q) - target)) < 1e-12
    return q + (s.data.joints - s.true_joints)  # the same reading noise


def test_a_bending_stylus_and_an_out_of_round_ball_are_found():
    """Sphere touches whose probe centre is held off the rigid arm's by a stylus bending
    under a 1 N trigger force (3 um per N across the stylus: n - st (st.n)) or by a ball whose
    radius varies by a degree-3 zonal harmonic of the contact direction about the stylus
    (4 um amplitude; on these 96 touches 2 um is named in 2 of 20, 20 directions against 75 dof):
    the probe family names the effect in >= 18 of 20 cases and not the other one in more
    than 2; on the same arms without it (test above) it is among the families held at the
    level."""
    def stylus(n, st):
        return 3e-6 * (n - st * np.einsum("ni,ni->n", st, n)[:, None])

    def ball(n, st):
        c = -np.einsum("ni,ni->n", st, -n)  # cos of the contact direction from the ball's pole
        return 4e-6 * (2.5 * c**3 - 1.5 * c)[:, None] * n

    for effect, name in ((stylus, "stylus bending"), (ball, "ball form")):
        named = other = 0
        for seed in range(20):
            s, nominal = _touches(300 + seed)
            p, u = _fit(s, nominal, _displaced(s, effect))
            d = diagnose(p, u, SIGMA, harmonics=8)
            named += any(t.significant and t.subject == name for t in d.tests["probe"])
            other += any(t.significant and t.subject != name for t in d.tests["probe"])
        assert named >= 18 and other <= 2, (name, named, other)


def test_only_the_directions_the_probing_sees_well_are_kept():
    """Three candidate columns out of the span, the third 0.05 of the others' norm: at a
    fraction of 0.1 the kept combinations are the two strong directions (0.05^2 < 0.1), their
    projections those of the strong columns (same span, same singular values); at 0.001 all
    three are kept."""
    s, nominal = _touches(300)
    p, u = _fit(s, nominal)
    space = ResidualSpace(p, u, SIGMA, 0.0)
    rng = np.random.default_rng(7)
    raw = rng.standard_normal((space.e.shape[0], 3))
    strong = space.project_whitened(raw[:, :2])
    faint = space.project_whitened(raw[:, 2:])
    faint -= strong @ np.linalg.lstsq(strong, faint, rcond=None)[0]  # across the strong ones
    scale = np.linalg.norm(strong, axis=0).min() / np.linalg.norm(faint) * 0.05
    Xw = np.column_stack([strong, scale * faint])
    kept = visible_directions(space, Xw, 0.1)
    assert kept.shape[1] == 2
    Kt = space.project_whitened(kept)
    assert np.allclose(np.linalg.svd(Kt, compute_uv=False), np.linalg.svd(strong,
                       compute_uv=False)[:2], rtol=1e-2)
    residue = Kt - strong @ np.linalg.lstsq(strong, Kt, rcond=None)[0]
    assert np.linalg.norm(residue) < 1e-2 * np.linalg.norm(Kt)
    assert visible_directions(space, Xw, 1e-3).shape[1] == 3


def test_a_candidate_direction_the_model_nearly_spans_is_not_tested():
    """A candidate of two columns, one out of the span and one in it up to 3e-5 of its norm
    along the fit's residual (what a parameter combination the rank rule left out of the
    model looks like): the near-span direction (below NEAR_SPAN = 1e-3 of the largest column)
    is not tested, so q = 1 and F is that of the other column. Tested, its F would be about
    the residual's whole sum of squares over what is left (a ball form in the monomial basis
    used before gave F = 5e15 this way and fired the column and artifact families)."""
    s, nominal = _touches(300)
    p, u = _fit(s, nominal)
    space = ResidualSpace(p, u, SIGMA, 0.0)
    rng = np.random.default_rng(5)
    out = rng.standard_normal((space.e.shape[0], 1))
    r = rng.standard_normal((space.e.shape[0], 1))
    inside = r - space.project_whitened(r)  # in the model's span
    e = space.e[:, None] / np.linalg.norm(space.e)
    Xw = np.hstack([out, inside + 3e-5 * np.linalg.norm(inside) * e])
    F, q, pv, _ = f_test_projected(space, Xw, space.project_whitened(Xw))
    assert q == 1 and F < 30 and pv > 1e-4


def test_a_ball_form_fires_only_chi2_and_the_probe_family():
    """A 10 um ball form on 96 touches: once its directions join the model, nothing else is
    left to fire (the column, drift and mount candidates' F stay below 1e3)."""
    def ball(n, st):
        c = np.einsum("ni,ni->n", st, n)
        return 1e-5 * (2.5 * c**3 - 1.5 * c)[:, None] * n

    for seed in range(5):
        s, nominal = _touches(300 + seed)
        p, u = _fit(s, nominal, _displaced(s, ball))
        d = diagnose(p, u, SIGMA, harmonics=8)
        assert {f for f in FAMILIES if d.fired(f)} == {"chi2", "probe"}
        assert max(t.statistic for f in ("column", "drift", "mount") for t in d.tests[f]) < 1e3


def test_the_known_mass_mount_columns_are_a_small_tilt_about_a_pivot():
    """A mount of compliance c_x, c_y [rad / N m] about the base's x and y axes tilts the
    arm by omega = (c_x M_x, c_y M_y, 0) about a pivot at height h on the base's z axis; the
    probe moves by R(omega) (tip - h z) + h z - tip. To first order that is tilt_columns'
    columns times (c_x, -c_x h, c_y, -c_y h), and with c_x = c_y the isotropic columns times
    (c, -c h): both within 1e-4 of the exact rotation for tilts of about 1e-5 rad (the
    second-order term)."""
    from scipy.spatial.transform import Rotation

    from armcal.calib.analysis.diagnostics import isotropic_tilt_columns, tilt_columns

    rng = np.random.default_rng(11)
    moment = rng.normal(0.0, 50.0, (30, 3))  # N m
    tips = rng.uniform(-0.8, 0.8, (30, 3))  # m
    h = 0.3
    for cx, cy in ((2e-7, 1e-7), (1.5e-7, 1.5e-7)):
        omega = moment * np.array([cx, cy, 0.0])
        pivot = np.array([0.0, 0.0, h])
        exact = Rotation.from_rotvec(omega).apply(tips - pivot) + pivot - tips
        linear = tilt_columns(moment, tips) @ np.array([cx, -cx * h, cy, -cy * h])
        scale = np.abs(exact).max()
        assert np.abs(linear - exact).max() < 1e-4 * scale
        if cx == cy:
            iso = isotropic_tilt_columns(moment, tips) @ np.array([cx, -cx * h])
            assert np.abs(iso - exact).max() < 1e-4 * scale
